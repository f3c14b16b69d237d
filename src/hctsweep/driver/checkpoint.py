"""Run checkpoints: explicit, versioned arrays (``.npz``, no pickles) from which a killed
run resumes bit-identically (tests/integration/test_checkpoint.py).

:func:`write_checkpoint` stores the records so far, the loop's next output times and the
simulation's own state (:func:`hctsweep.scheme.simstate.export_state`); :func:`read_checkpoint`
refuses a checkpoint of another format, version, scene, Hct or config before anything is
built; :func:`restore_checkpoint` puts it back into a simulation built from the same
config.
"""

from __future__ import annotations

import json

import numpy as np

from .. import __version__
from ..config import Config
from ..errors import UserError
from .records import RunResult
from ..scheme.solver import Simulation

__all__ = ["CHECKPOINT_FORMAT", "write_checkpoint", "read_checkpoint", "restore_checkpoint"]


#: version of the checkpoint layout (write_checkpoint); a checkpoint of another is refused
#: (3: without the open channel's boundary state and PPE roles; 4: with the drive's Δp)
CHECKPOINT_FORMAT = 4

#: RunResult time series stored as one array each (name -> dtype)
_SERIES = {"t": np.float64, "dp": np.float64, "dp_drive": np.float64, "flow": np.float64, "g": np.float64,
           "dt": np.float64, "n_fluid": np.int64, "ppe_it": np.int64}
_SNAP_ARRAYS = ("x", "y", "u", "v", "p", "kind")


def _pack_records(prefix: str, recs: list, arr: dict) -> None:
    """A list of arrays (shapes may differ) as ``prefix.data`` (all raveled, concatenated) and
    ``prefix.shapes`` (one row per record); :func:`_unpack_records` inverts it exactly."""
    ndim = max((np.ndim(r) for r in recs), default=0)
    arr[f"{prefix}.shapes"] = np.array([np.shape(r) for r in recs], np.int64).reshape(len(recs), ndim)
    arr[f"{prefix}.data"] = np.concatenate([np.ravel(r) for r in recs]) if recs else np.zeros(0)


def _unpack_records(prefix: str, arr) -> list:
    data, shapes = arr[f"{prefix}.data"], arr[f"{prefix}.shapes"]
    ends = np.cumsum([int(np.prod(sh)) for sh in shapes]).astype(np.int64)
    return [data[a:b].reshape(tuple(sh)) for a, b, sh in zip(np.concatenate([[0], ends[:-1]]), ends, shapes)]


def write_checkpoint(path, sim: Simulation, res: RunResult, cfg: Config, scene: str, hct, next_out, next_snap,
                     next_ckpt, wall: float) -> None:
    """Everything the loop needs to continue, as explicit arrays in an ``.npz`` file (no
    pickles), written atomically (temp file + rename).

    ``meta`` (a JSON string) holds the format version :data:`CHECKPOINT_FORMAT`, the
    hctsweep version, scene, Hct, the resolved config, the loop's next output, snapshot and
    checkpoint times and the run's scalars; the arrays are the simulation's state
    (:meth:`Simulation.export_state`: particles, solver state such as the pressure
    hierarchy's age and source matrix) and the records so far.  It only reads the run:
    a run writing checkpoints is the run without them, step for step.
    """
    from ..io.netcdf import atomic_path

    sim_scal, arr = sim.export_state()
    arr = {f"sim.{k}": v for k, v in arr.items()}
    for k, dtype in _SERIES.items():
        arr[f"res.{k}"] = np.asarray(getattr(res, k), dtype=dtype)
    _pack_records("res.profile", res.profile, arr)
    arr["res.snap_t"] = np.array([sn["t"] for sn in res.snapshots], np.float64)
    for k in _SNAP_ARRAYS:
        _pack_records(f"res.snap_{k}", [sn[k] for sn in res.snapshots], arr)
    for k, recs in res.rbc.items():
        _pack_records(f"res.rbc.{k}", recs, arr)
    meta = dict(format=CHECKPOINT_FORMAT, version=__version__, scene=scene, hct=hct, config=cfg.to_json(),
                loop=dict(next_out=next_out, next_snap=next_snap, next_ckpt=next_ckpt, wall=wall),
                result=dict(steady_time=res.steady_time, diag_time=res.diag_time, snap_time=res.snap_time,
                            rbc=list(res.rbc)),
                sim=sim_scal)
    arr["meta"] = np.array(json.dumps(meta))
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arr)


def read_checkpoint(path, cfg: Config, scene: str, hct) -> tuple[dict, dict]:
    """Read and check a checkpoint: ``(meta, arrays)`` for :func:`restore_checkpoint`.

    Refuses (:class:`UserError`) a file that is not a readable checkpoint, one of another
    format version or hctsweep version, and one written for another scene, Hct or config.
    """
    try:
        with open(path, "rb") as fh:
            magic = fh.read(4)
        if magic != b"PK\x03\x04":
            raise ValueError(f"not an .npz archive (checkpoints of format {CHECKPOINT_FORMAT} are; older ones "
                             "were pickles)")
        with np.load(path, allow_pickle=False) as z:
            arr = {k: z[k] for k in z.files}
        meta = json.loads(str(arr.pop("meta")))
    except Exception as exc:  # noqa: BLE001 - any unreadable file is the user's to remove
        raise UserError(f"checkpoint {path}: unreadable ({type(exc).__name__}: {exc}); delete it to start over") \
            from None
    fmt = meta.get("format") if isinstance(meta, dict) else None
    if fmt != CHECKPOINT_FORMAT:
        raise UserError(f"checkpoint {path}: format version {fmt}, this hctsweep reads version {CHECKPOINT_FORMAT}; "
                        "delete it to start over")
    if meta.get("version") != __version__:
        raise UserError(f"checkpoint {path}: written by hctsweep {meta.get('version')}, this is {__version__}; "
                        "delete it to start over")
    for key, want in (("scene", scene), ("hct", hct), ("config", cfg.to_json())):
        if meta.get(key) != want:
            raise UserError(f"checkpoint {path}: written for another {key} than this run's; delete it to start over")
    return meta, arr


def restore_checkpoint(saved: tuple[dict, dict], sim: Simulation, info=None):
    """Restore ``sim`` (built from the checkpoint's config and scene) from what
    :func:`read_checkpoint` gave; returns (result, next_out, next_snap, next_ckpt, wall)."""
    try:
        return _restore(saved, sim, info)
    except KeyError as exc:  # (a checkpoint that passed read_checkpoint but lacks an array)
        raise UserError(f"checkpoint: incomplete (no {exc}); delete it to start over") from None


def _restore(saved, sim, info):
    meta, arr = saved
    scene = meta["scene"]
    pre = "sim."
    sim.import_state(meta["sim"], {k[len(pre):]: v for k, v in arr.items() if k.startswith(pre)})
    res = RunResult(scene, sim=sim, info=info)
    for k in _SERIES:
        setattr(res, k, arr[f"res.{k}"].tolist())
    res.profile = _unpack_records("res.profile", arr)
    snaps = {k: _unpack_records(f"res.snap_{k}", arr) for k in _SNAP_ARRAYS}
    res.snapshots = [dict(t=float(t), **{k: snaps[k][i] for k in _SNAP_ARRAYS})
                     for i, t in enumerate(arr["res.snap_t"])]
    res.rbc = {k: _unpack_records(f"res.rbc.{k}", arr) for k in meta["result"]["rbc"]}
    res.steady_time = float(meta["result"]["steady_time"])
    res.diag_time = float(meta["result"]["diag_time"])
    res.snap_time = float(meta["result"]["snap_time"])
    lp = meta["loop"]
    return res, float(lp["next_out"]), float(lp["next_snap"]), float(lp["next_ckpt"]), float(lp["wall"])
