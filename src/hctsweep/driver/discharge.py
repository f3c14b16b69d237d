"""The periodic box that delivers a requested discharge hematocrit.

The sweep coordinate is the discharge hematocrit H_D (RBC area flux over total flux) in
every scene (docs/method.md#hematocrit).  The paper's channel sets it where the RBCs enter:
RBCs of area s0 enter at pitch s0/(D H_D) with the flow u0.  A periodic box of pitch d_RBC
holds the *tube* hematocrit H_T = s0/(D d_RBC) instead, and delivers

    H_D = H_T u_RBC / ū                                                            (1)

(exact for a steadily translating row; measured by every run, :mod:`hctsweep.analysis.metrics`).
Because u_RBC/ū varies slowly with H_T, the box hematocrit that delivers a requested H_D
is found by the fixed-point iteration

    H_T^(k+1) = H_D^target / (u_RBC/ū)^(k),   H_T^(0) = H_D^target,                (2)

one full run per iterate, until the measured H_D is within ``analysis.hd_tolerance`` of the
target.  A search may start from a related search instead (``start_ratio``: the ratio
H_D / H_box that an earlier search accepted, e.g. at nearby parameters in a calibration):
H_T^(0) = H_D^target / start_ratio, which is usually within the tolerance at once.  A
proposal beyond the largest box hematocrit that fits (the pitch must hold the RBC's width
plus one spacing, the box 8 particle columns) runs at that largest one; if even that
delivers too little, the request is refused naming the largest H_D the box delivered.

:func:`search` is the iteration with the run as a callable (testable without a
simulation); :func:`run_at_discharge` runs it for the ``periodic`` scene, logs every
iterate, records them in the dataset (attribute ``hct_search``) and keeps finished iterates
in a side file so that a killed search resumes where it stopped.
"""

from __future__ import annotations

import json
import logging
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

from ..errors import UserError

log = logging.getLogger(__name__)

__all__ = ["Iterate", "search", "start_ratio_of", "run_at_discharge", "MAX_ITERATIONS"]

#: iterates before a search that has not met its tolerance is an error
MAX_ITERATIONS = 6


@dataclass
class Iterate:
    box_hct: float  # nominal box hematocrit s0 n / (D L_box) of the run (1)
    hct_tube: float  # measured H_T (1)
    hct_discharge: float  # measured H_D (1)
    hct_discharge_sem: float  # its standard error (1)
    n_rbc: int = 0  # RBCs in the box (scenes.rbc.box_pitches; 0: not recorded)

    @property
    def ratio(self) -> float:
        """u_RBC / ū = H_D / H_T of the run."""
        return self.hct_discharge / self.hct_tube


def search(target: float, run: Callable[[float], Iterate], *, h_max: float, tol: float,
           done: list[Iterate] | None = None, max_iterations: int = MAX_ITERATIONS,
           start_ratio: float | None = None) -> list[Iterate]:
    """Iterate Eq. (2) until ``|H_D - target| <= tol``; returns every iterate, the last
    one the accepted run.

    ``run(box_hct)`` makes one run and measures it; ``h_max`` is the largest box hematocrit
    that fits; ``done``: iterates of an interrupted search, reused in order before new runs;
    ``start_ratio``: H_D / H_box of a related accepted run (:func:`start_ratio_of`), the
    first box being ``target / start_ratio`` (default: the box at H_T = H_D).
    Raises :class:`UserError` if the target is out of reach or the iteration does not meet
    the tolerance within ``max_iterations`` runs.
    """
    if not 0.0 < target < 1.0:
        raise UserError(f"hct: {target!r} is out of range; allowed: 0 < hct < 1")
    if not tol > 0:
        raise UserError(f"analysis.hd_tolerance: {tol!r} must be positive")
    if start_ratio is not None and not 0.0 < start_ratio < 1.0 / target:
        raise UserError(f"H_D search: start ratio H_D/H_box {start_ratio!r} must lie in (0, 1/H_D)")
    history: list[Iterate] = []
    done = list(done or [])
    proposal = min(target if start_ratio is None else target / start_ratio, h_max)
    if start_ratio is not None:
        log.info("H_D search: starting from a related search's H_D/H_box = %.4f", start_ratio)
    for k in range(max_iterations):
        if done and abs(done[0].box_hct - proposal) <= 1e-12 * proposal:
            it = done.pop(0)
            log.info("H_D search: iterate %d reused: box Hct %.5f -> H_D %.5f", k, it.box_hct, it.hct_discharge)
        else:
            done = []
            log.info("H_D search: iterate %d: box Hct %.5f (target H_D %.4f)", k, proposal, target)
            it = run(proposal)
        history.append(it)
        err = it.hct_discharge - target
        log.info("H_D search: iterate %d: box Hct %.5f, H_T %.5f, H_D %.5f +- %.5f (target %.4f, error %+.5f), "
                 "u_RBC/u_mean %.4f", k, it.box_hct, it.hct_tube, it.hct_discharge, it.hct_discharge_sem, target, err,
                 it.ratio)
        if abs(err) <= tol:
            return history
        nxt = target / it.ratio * (it.box_hct / it.hct_tube)  # Eq. (2), on the nominal scale of the box
        if nxt > h_max:
            if proposal >= h_max * (1 - 1e-12):
                raise UserError(f"hct: a periodic box cannot deliver H_D = {target:g}: at the largest box hematocrit "
                                f"that fits, {h_max:.4f}, it delivers H_D = {it.hct_discharge:.4f}; request at most "
                                f"that")
            nxt = h_max
        proposal = nxt
    raise UserError(f"hct: the search for H_D = {target:g} did not come within {tol:g} in {max_iterations} runs "
                    f"(last: box Hct {history[-1].box_hct:.5f} -> H_D {history[-1].hct_discharge:.5f}); the measured "
                    "H_D scatters more than the tolerance: lengthen the averaging window or raise analysis.hd_tolerance")


def start_ratio_of(ds) -> float:
    """H_D / H_box of the run that a periodic run dataset's H_D search accepted (its last
    iterate, attribute ``hct_search``): the ``start_ratio`` of a search at nearby
    parameters."""
    raw = ds.attrs.get("hct_search") if ds.attrs.get("scene") == "periodic" else None
    if raw is None:
        raise UserError("not a periodic run of the H_D search (it needs the attribute hct_search)")
    last = json.loads(raw)[-1]
    return float(last["hct_discharge"]) / float(last["box_hct"])


def _sidecar(checkpoint) -> Path | None:
    return None if checkpoint is None else Path(str(checkpoint) + ".search.json")


def run_at_discharge(cfg, target: float, *, t_end=None, shape_path=None, checkpoint=None, resume: bool = False,
                     start_ratio: float | None = None):
    """The ``periodic`` scene at requested discharge hematocrit ``target``: :func:`search`
    over full runs (from ``start_ratio`` if given); returns the accepted run's dataset, whose
    attribute ``hct`` is the target, ``hct_box`` the box hematocrit, ``hct_search`` every
    iterate (JSON) and ``hct_search_start`` the start ratio (0: none)."""
    from .run import run_dataset, run_scene
    from ..scenes.rbc import box_pitches, max_hct, rest_shape
    from ..analysis.summary import averaging_window, hematocrit_summary

    side = _sidecar(checkpoint)
    done = []
    if side is not None and side.exists() and not resume:
        side.unlink()  # a search from the start
    if resume and side is not None and side.exists():
        saved = json.loads(side.read_text())
        if saved.get("target") == target and saved.get("config") == cfg.to_json():
            done = [Iterate(**d) for d in saved["iterates"]]
    kept: dict = {}
    finished = list(done)  # the iterates the side file holds

    def one(box_hct: float) -> Iterate:
        res = run_scene(cfg, "periodic", t_end=t_end, hct=box_hct, shape_path=shape_path, checkpoint=checkpoint,
                        resume=resume)
        ds = run_dataset(res, cfg)
        lo, hi = averaging_window(ds, cfg.analysis.t_start, cfg.analysis.t_end, cfg.analysis.window)
        t_last = float(ds.t_T0.values[-1])
        if t_last < hi - 1e-6:  # a run shorter than its window (a test, --t-end): its second half
            lo, hi = min(lo, 0.5 * t_last), t_last
            log.warning("H_D search: the run ends at t/T0 = %.4g, before its averaging window; H_D measured over "
                        "t/T0 in [%.4g, %.4g]", t_last, lo, hi)
        h = hematocrit_summary(ds, lo, hi)
        it = Iterate(box_hct=box_hct, hct_tube=h["hct_tube"], hct_discharge=h["hct_discharge"],
                     hct_discharge_sem=h["hct_discharge_sem"], n_rbc=int(ds.sizes["rbc"]))
        kept["ds"] = ds
        if checkpoint is not None:  # the next iterate is another box: its run starts afresh
            Path(checkpoint).unlink(missing_ok=True)
        finished.append(it)
        if side is not None:
            side.write_text(json.dumps(dict(target=target, config=cfg.to_json(),
                                            iterates=[asdict(i) for i in finished])))
        return it

    # the builders' own limits (pitch and box), with room for round-off; the box's pitch count
    # (scenes.rbc.box_pitches) only grows with the hematocrit, so its count at the target
    # bounds the box's column limit
    n_pitch = box_pitches(cfg, min(target, 0.999))
    h_max = max_hct(cfg, rest_shape(cfg, shape_path), n_pitch=n_pitch) * (1.0 - 1e-9)
    history = search(target, one, h_max=h_max, tol=cfg.analysis.hd_tolerance, done=done, start_ratio=start_ratio)
    if "ds" not in kept:  # the accepted iterate came from the side file: rerun it for its dataset
        one(history[-1].box_hct)
    ds = kept["ds"]
    ds.attrs.update(hct=float(target), hct_box=float(history[-1].box_hct), hct_meaning="discharge",
                    hct_search=json.dumps([asdict(it) for it in history]),
                    hct_search_start=float(start_ratio or 0.0))
    if side is not None:
        side.unlink(missing_ok=True)
    return ds
