"""Strict configuration: paper values, schema in sync, bad configs rejected in one line."""

import json
import math

import pytest
import yaml

from hctsweep.config import SECTIONS, Config, ConfigError, json_schema, load_config


def test_config_yaml_holds_every_parameter_with_a_comment(root):
    text = (root / "config" / "config.yaml").read_text()
    data = yaml.safe_load(text)
    cfg = load_config(root / "config" / "config.yaml")
    assert set(data) == set(SECTIONS)
    for name, cls in SECTIONS.items():
        assert set(data[name]) == {f for f in cls.__dataclass_fields__}, name
    # every key line carries a comment
    for line in text.splitlines():
        if line.startswith("  ") and ":" in line:
            assert "#" in line, f"no comment on: {line}"
    # it states the paper's values (equal to the built-in defaults)
    assert cfg == Config()
    assert cfg.geometry.length == 90e-6 and cfg.geometry.gap == 9e-6 and cfg.geometry.spacing == 0.25e-6
    assert cfg.membrane.k_l == 5e-8 and cfg.membrane.k_b == 5e-10 and cfg.membrane.n_particles == 76
    assert cfg.shape.mass == pytest.approx(2.0e-4 * 1e-9)  # 2.0e-4 ug in kg
    assert cfg.sweep.hct == (0.10, 0.20, 0.30, 0.40, 0.49)
    assert cfg.T0 == pytest.approx(8.18e-3, rel=1e-3)
    assert cfg.s0 == pytest.approx(19.79e-12, rel=1e-3)


def test_schema_file_is_generated_from_the_code(root):
    on_disk = yaml.safe_load((root / "workflow" / "schemas" / "config.schema.yaml").read_text())
    assert on_disk == json.loads(json.dumps(json_schema())), "run: hctsweep schema --out workflow/schemas/config.schema.yaml"


def test_schema_accepts_defaults_and_rejects_unknown_keys():
    jsonschema = pytest.importorskip("jsonschema")
    schema = json_schema()
    jsonschema.validate(Config().to_dict(), schema)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({"geometry": {"lenght": 1.0}}, schema)


def test_partial_config_and_overrides():
    cfg = load_config(data={"geometry": {"spacing": 0.5e-6}}, overrides=["fluid.viscosity=2e-3"])
    assert cfg.geometry.spacing == 0.5e-6 and cfg.fluid.viscosity == 2e-3 and cfg.geometry.gap == 9e-6
    # YAML-1.1 reads "1e-6" as a string; the loader takes it as the number it means
    assert load_config(data={"geometry": {"spacing": "5e-7"}}).geometry.spacing == 5e-7
    assert load_config(data={"membrane": {"n_particles": 76.0}}).membrane.n_particles == 76
    # (Snakemake's --config "section={'key': 2}" passes nested values as strings)
    assert load_config(data={"calibration": {"finish_rounds": "3"}}).calibration.finish_rounds == 3
    with pytest.raises(Exception):
        Config().geometry.length = 1.0  # frozen


BAD = [
    ({"geometry": {"lenght": 90e-6}}, "geometry.lenght: unknown key"),
    ({"geomtry": {}}, "geomtry: unknown section"),
    ({"geometry": {"spacing": -0.25e-6}}, "geometry.spacing: -2.5e-07 is out of range; allowed: > 0"),
    ({"geometry": {"spacing": 0.0}}, "geometry.spacing: 0.0 is out of range"),
    ({"membrane": {"n_particles": 0}}, "membrane.n_particles: 0 is out of range; allowed: >= 8"),
    ({"membrane": {"n_particles": 7.5}}, "membrane.n_particles: expected an integer"),
    ({"membrane": {"n_particles": "7.5"}}, "membrane.n_particles: expected an integer"),
    ({"workflow": {"calibration_overlay": 3}}, "workflow.calibration_overlay: expected a string"),
    ({"fluid": {"viscosity": float("nan")}}, "fluid.viscosity: must be a finite number"),
    ({"fluid": {"density": float("inf")}}, "fluid.density: must be a finite number"),
    ({"sweep": {"hct": [0.1, 0.0]}}, "sweep.hct[1]: 0.0 is out of range; allowed: > 0 and < 1"),
    ({"sweep": {"hct": [1.0]}}, "sweep.hct[0]: 1.0 is out of range"),
    ({"sweep": {"hct": [-0.2]}}, "sweep.hct[0]: -0.2 is out of range"),
    ({"sweep": {"hct": 0.3}}, "sweep.hct: expected a list of numbers"),
    ({"sweep": {"hct": []}}, "sweep.hct: needs at least 1 value"),
    ({"sweep": {"hct": [0.1, 0.1]}}, "sweep.hct: values must be distinct"),
    ({"fluid": {"viscosity": "thick"}}, "fluid.viscosity: expected a number"),
    ({"fluid": {"viscosity": True}}, "fluid.viscosity: expected a number, got bool"),
    ({"numerics": {"ppe_solver": "gauss"}}, "numerics.ppe_solver: 'gauss' is not one of amg, cg, direct"),
    ({"geometry": [1, 2]}, "geometry: expected a mapping"),
    ({"analysis": {"t_start": 3.0, "t_end": 1.0}}, "analysis.t_start: 3 must be < analysis.t_end 1"),
    ({"geometry": {"spacing": 2e-6}}, "geometry.spacing: 2e-06 m leaves fewer than 8 particles across the gap"),
    ({"membrane": {"rest_length": 1e-6}}, "membrane.rest_length: 1e-06 m is far from"),
    ({"shape": {"area_ratio": 1.2}}, "shape.area_ratio: 1.2 is out of range; allowed: > 0 and <= 1"),
    ({"numerics": {"cfl": 0.6}}, "numerics.guard_cfl: 0.5 d0 per step must exceed numerics.cfl = 0.6"),
    ({"numerics": {"cfl": 0.4, "guard_cfl": 0.4}}, "numerics.guard_cfl: 0.4 d0 per step must exceed"),
]


@pytest.mark.parametrize("section,key,value", [("fluid", "inlet_profile", "uniform"),
                                               ("numerics", "inlet_pressure", "neumann"),
                                               ("workflow", "plasma_scene", "plasma")])
def test_keys_of_the_removed_open_channel_are_refused(section, key, value):
    with pytest.raises(ConfigError) as exc:
        load_config(data={section: {key: value}})
    text = str(exc.value)
    assert text.startswith(f"{section}.{key}: unknown key; allowed in '{section}': ")
    assert key not in text.split("allowed in", 1)[1]


def test_a_guard_above_the_courant_number_is_accepted():
    assert load_config(data={"numerics": {"cfl": 0.6, "guard_cfl": 1.0}}).numerics.guard_cfl == 1.0


@pytest.mark.parametrize("data,message", BAD, ids=[m.split(":")[0] + f"-{i}" for i, (_, m) in enumerate(BAD)])
def test_bad_config_is_rejected_naming_the_key(data, message):
    with pytest.raises(ConfigError) as exc:
        load_config(data=data)
    text = str(exc.value)
    assert message in text
    assert "\n" not in text


def test_failed_write_leaves_no_file(tmp_path):
    import numpy as np
    import xarray as xr

    from hctsweep.io.netcdf import write_netcdf

    ds = xr.Dataset({"a": ("n", np.array([1.0, math.nan]), {"units": "1", "long_name": "a"})})
    with pytest.raises(ValueError, match="non-finite"):
        write_netcdf(ds, tmp_path / "a.nc")
    assert list(tmp_path.iterdir()) == []
