"""A Simulation's state as plain arrays, for checkpoints (:mod:`hctsweep.driver.checkpoint`).

:func:`export_state` gives everything the next steps depend on, and :func:`import_state`
restores it on a simulation built from the same config and scene, so that a resumed run is
the uninterrupted one, bit for bit (tested in ``tests/integration/test_checkpoint.py``).
"""

from __future__ import annotations

import numpy as np

from ..physics.membrane import Rings
from ..state import State

__all__ = ["export_state", "import_state", "ROLE_NAMES"]

#: the per-role arrays of the PPE role cache (Simulation._roles), in order
ROLE_NAMES = ("kind_ppe", "grad")


def export_state(sim) -> tuple[dict, dict]:
    """Everything the next steps depend on, as ``(scalars, arrays)``: JSON-able scalars
    and name -> ndarray, for checkpoints (:func:`import_state` restores them).

    Besides the particle state: the driving acceleration, counters and timers, the
    hierarchy's age and the matrix it was built from (the pressure solver's state), the
    pending rebuild flag, the PPE roles of the last rebuild, the membranes' area
    references and area gradient (the explicit springs' time-step limit reads it before
    the step recomputes it) and the RBC flow's bookkeeping.  The warm starts of the solves are the state's u, v and p.
    """
    s = sim.state
    scal = dict(t=s.t, step=int(s.step), g=sim.g,
                counters=dict(sim.counters), timers=dict(sim.timers), since_rebuild=int(sim._since_rebuild),
                force_rebuild=bool(sim._force_rebuild), rings=s.rings is not None,
                roles=sim._role_cache is not None, membrane=sim.membrane is not None)
    arr = {f"state.{k}": getattr(s, k) for k in State.ARRAYS}
    if s.rings is not None:
        arr["state.rings_idx"], arr["state.rings_ptr"] = s.rings.idx, s.rings.ptr
    if sim._role_cache is not None:
        arr.update({f"roles.{k}": v for k, v in zip(ROLE_NAMES, sim._role_cache)})
    arr.update({f"ppe.{k}": v for k, v in sim.ppe.export_state().items()})
    if sim.membrane is not None:
        arr["membrane.area0"] = sim.membrane.area0
        arr["membrane.gvec"] = sim.membrane._gvec
    if sim.rbc_flow is not None:
        fs, fa = sim.rbc_flow.export_state()
        scal["rbc_flow"] = fs
        arr.update({f"rbc_flow.{k}": v for k, v in fa.items()})
    return scal, {k: np.asarray(v) for k, v in arr.items()}


def import_state(sim, scal: dict, arr: dict) -> None:
    """Restore what :func:`export_state` gave, on a simulation built from the same
    config and scene: the next step is the one the exporting run took."""
    s = sim.state
    for k in State.ARRAYS:
        setattr(s, k, np.array(arr[f"state.{k}"]))
    s.t, s.step = float(scal["t"]), int(scal["step"])
    s.rings = Rings(np.array(arr["state.rings_idx"]), np.array(arr["state.rings_ptr"])) if scal["rings"] else None
    sim.g = float(scal["g"])
    sim.counters.clear()
    sim.counters.update(scal["counters"])
    sim.timers.clear()
    sim.timers.update(scal["timers"])
    if sim.rbc_flow is not None:
        pre = "rbc_flow."
        sim.rbc_flow.import_state(scal["rbc_flow"], {k[len(pre):]: v for k, v in arr.items()
                                                     if k.startswith(pre)})
    sim.sync_membrane()  # (new rings; resets the caches and flags restored below)
    if sim.membrane is not None:
        sim.membrane.area0 = np.array(arr["membrane.area0"])
        gvec = arr.get("membrane.gvec")
        if gvec is not None and gvec.shape == sim.membrane._gvec.shape:
            sim.membrane._gvec = np.array(gvec)
    sim._role_cache = tuple(np.array(arr[f"roles.{k}"]) for k in ROLE_NAMES) if scal["roles"] else None
    pre = "ppe."
    sim.ppe.import_state({k[len(pre):]: v for k, v in arr.items() if k.startswith(pre)})
    sim._since_rebuild = int(scal["since_rebuild"])
    sim._force_rebuild = bool(scal["force_rebuild"])
