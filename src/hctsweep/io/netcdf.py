"""Datasets on disk: atomic netCDF writing, provenance, and the rest-shape contract.

Every file is written to a temporary name in the target directory and renamed into place
(``os.replace``), so an interrupted run never leaves a file that looks complete.  Every
variable carries CF-style ``units`` and ``long_name``.
"""

from __future__ import annotations

import json
import os
import platform
import tempfile
from pathlib import Path

import numpy as np
import xarray as xr

from .. import __version__

__all__ = ["atomic_path", "write_netcdf", "write_csv", "provenance_attrs", "shape_dataset", "read_shape"]


class atomic_path:
    """Context manager yielding a temporary path that is renamed to ``path`` on success.

    On an exception the temporary file is removed and ``path`` is left untouched.
    """

    def __init__(self, path, suffix: str | None = None):
        self.path = Path(path)
        self.suffix = suffix if suffix is not None else self.path.suffix

    def __enter__(self) -> Path:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=f".part{self.suffix}",
                                   dir=self.path.parent)
        os.close(fd)
        self.tmp = Path(tmp)
        return self.tmp

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            os.replace(self.tmp, self.path)
        else:
            self.tmp.unlink(missing_ok=True)
        return False


def write_netcdf(ds: xr.Dataset, path) -> Path:
    """Write ``ds`` to ``path`` atomically (NETCDF4, zlib level 4 for float arrays).

    Every variable needs units and long_name.  NaN is refused (a diverged run must not leave
    a dataset), except in variables with a ``nan_meaning`` attribute (missing data by
    design, e.g. an RBC not in the channel at a record); where the dataset has
    ``rbc_present``, NaN in a (time, rbc, ...) variable must be where that flag is 0.
    """
    present = ds["rbc_present"].values > 0 if "rbc_present" in ds else None
    for name, var in ds.variables.items():
        if name in ds.coords and name in ds.dims and var.dtype.kind in "iu":
            continue
        if "units" not in var.attrs or "long_name" not in var.attrs:
            raise ValueError(f"variable {name!r} lacks units/long_name attributes")
        if var.dtype.kind != "f":
            continue
        bad = ~np.isfinite(var.values)
        if bad.any() and "nan_meaning" in var.attrs:
            bad = np.isinf(var.values)
            if present is not None and var.dims[:2] == ("time", "rbc"):
                pr = present.reshape(present.shape + (1,) * (var.ndim - 2))
                bad |= np.isnan(var.values) & pr
        if bad.any():
            raise ValueError(f"variable {name!r} holds non-finite values; refusing to write {os.fspath(path)!r}")
    enc = {n: {"zlib": True, "complevel": 4} for n, v in ds.data_vars.items() if v.dtype.kind in "fiu" and v.ndim}
    with atomic_path(path) as tmp:
        ds.to_netcdf(tmp, engine="netcdf4", encoding=enc)
    return Path(path)


def write_csv(ds: xr.Dataset, path) -> Path:
    """The CSV twin of a dataset (one row per coordinate combination), written atomically."""
    with atomic_path(path) as tmp:
        ds.to_dataframe().to_csv(tmp, float_format="%.6g")
    return Path(path)


def provenance_attrs(cfg, **extra) -> dict:
    import numba

    attrs = {
        "hctsweep_version": __version__,
        "numba_version": numba.__version__,
        "numpy_version": np.__version__,
        "python_version": platform.python_version(),
        "config": cfg.to_json(),
        "Conventions": "CF-1.10",
        "source": "hctsweep (https://github.com/hctsweep/hctsweep), Tsubota, Wada & Yamaguchi (2006) reproduction",
    }
    for k, v in extra.items():
        attrs[k] = v if isinstance(v, (str, int, float, np.integer, np.floating)) else json.dumps(v)
    return attrs


def shape_dataset(result, cfg) -> xr.Dataset:
    """The rest-shape dataset (contract used by the flow scenes and reviewers).

    Variables ``x``, ``y`` (dim ``node``, m, centroid at the origin, long axis along y);
    global attributes ``h0``, ``w0`` (m), ``area`` (m²), ``perimeter`` (m) and the
    resolved config as JSON.
    """
    meas = result.measures
    n = result.x.shape[0]
    ds = xr.Dataset(
        data_vars=dict(
            x=("node", result.x, dict(units="m", long_name="membrane particle x (across the long axis)")),
            y=("node", result.y, dict(units="m", long_name="membrane particle y (along the long axis)")),
            x_initial=("node", result.x_initial, dict(units="m", long_name="initial swollen circle, x")),
            y_initial=("node", result.y_initial, dict(units="m", long_name="initial swollen circle, y")),
            energy=("record", result.energy, dict(units="N m", long_name="membrane energy E + Gamma_s (Eq. 10)")),
            force_residual=("record", result.force_residual, dict(units="N", long_name="max_i |F_i| (Eq. 10)")),
            record_step=("record", result.history_step.astype(np.int64),
                         dict(units="1", long_name="step (dynamics) or iteration (minimize) at the record")),
        ),
        coords=dict(node=("node", np.arange(n), dict(units="1", long_name="membrane particle index (CCW)"))),
    )
    if result.method == "dynamics":
        ds["record_time"] = ("record", result.history_time, dict(units="s", long_name="time of Eq. 9 at the record"))
    ds.attrs = dict(
        title="RBC rest shape from the Appendix relaxation (Eqs. 9-11)",
        h0=meas["h"], w0=meas["w"], area=meas["area"], perimeter=meas["perimeter"],
        max_width=meas["width"], symmetry_error=meas["symmetry_error"], area_error=meas["area_error"],
        s0=cfg.s0, method=result.method, steps=result.steps, wall_time=result.wall_time,
        dt=result.dt if result.method == "dynamics" else 0.0,
        attrs_units=json.dumps(dict(h0="m", w0="m", area="m2", perimeter="m", max_width="m", symmetry_error="m",
                                    area_error="1", s0="m2", dt="s", wall_time="s")),
        **provenance_attrs(cfg),
    )
    return ds


def read_shape(path) -> tuple[np.ndarray, np.ndarray, dict]:
    """Read a rest-shape file: (x, y, attrs)."""
    try:
        with xr.open_dataset(path) as ds:
            return ds["x"].values.copy(), ds["y"].values.copy(), dict(ds.attrs)
    except FileNotFoundError:
        from ..errors import UserError

        raise UserError(f"rest-shape file {os.fspath(path)!r} not found (run `hctsweep shape` first)") from None
