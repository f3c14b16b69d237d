"""The configuration through the CLI: bad configs rejected in one line without a traceback
or an output file, ``--set`` and ``--config-json``."""

import json

import pytest
import yaml

from conftest import run_cli


@pytest.mark.parametrize("content,message", [
    ("geometry:\n  spacing: -1.0e-6\n", "geometry.spacing: -1e-06 is out of range"),
    ("fluid:\n  viscosity: .nan\n", "fluid.viscosity: must be a finite number"),
    ("sweep:\n  hct: [0.1, 1.5]\n", "sweep.hct[1]: 1.5 is out of range"),
    ("membrane:\n  n_particles: 0\n", "membrane.n_particles: 0 is out of range"),
    ("bogus: 1\n", "bogus: unknown section"),
    ("geometry: {spacing: [\n", "is not valid YAML"),
])
def test_cli_rejects_bad_config_without_traceback_and_output(tmp_path, content, message):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(content)
    out = tmp_path / "out" / "rbc_shape.nc"
    proc = run_cli("shape", "--config", cfg, "--out", out)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert lines[-1].startswith("hctsweep: error: ") and message in lines[-1], proc.stderr
    assert not out.exists() and (not out.parent.exists() or not any(out.parent.iterdir()))


def test_cli_set_and_config_json(tmp_path):
    proc = run_cli("config", "--set", "geometry.spacing=0.5e-6", check=True)
    assert yaml.safe_load(proc.stdout)["geometry"]["spacing"] == 0.5e-6
    proc = run_cli("config", "--config-json", json.dumps({"sweep": {"hct": [0.2]}}), check=True)
    assert yaml.safe_load(proc.stdout)["sweep"]["hct"] == [0.2]
    proc = run_cli("config", "--config-json", "{not json")
    assert proc.returncode == 2 and "--config-json is not valid JSON" in proc.stderr
    proc = run_cli("config", "--set", "geometry.spacing")
    assert proc.returncode == 2 and "expected section.key=value" in proc.stderr
    proc = run_cli("config", "--config", tmp_path / "missing.yaml")
    assert proc.returncode == 2 and "not found" in proc.stderr
