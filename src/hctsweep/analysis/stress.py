"""Numerical-stability stress map: short RBC runs over time-step, stiffness, Hct, jitter and
arrangement axes; each ends "stable", "diverged" (with the time and the guard that caught
it) or "timeout" (a wall-clock limit, so that nothing hangs).

The cases come from a YAML file (``config/stress.yaml``): ``window`` (T0), ``hct``,
``base`` overrides, ``wall_limit`` (s per case) and ``axes``, each with a config ``key``
and ``values`` (set) or ``factors`` (multiply the resolved value), optional ``extra``
overrides and ``hct``.  The Hct axis takes ``values`` with ``max`` for the largest Hct the
periodic geometry holds.  Every guard of the solver (:meth:`hctsweep.scheme.solver.Simulation.
check_guards`, the membrane guards of :mod:`hctsweep.scheme.coupling`, the time-step collapse of
``choose_dt``, the number-density collapse of the pressure assembly, the solver
convergence checks) raises :class:`~hctsweep.errors.SimulationError` with a diagnosis; a
divergence that escaped them (any other exception, or a non-finite value in the final
state) is recorded as ``unguarded`` so that the map shows it.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
import xarray as xr

from ..config import ConfigError, config_from_dict, with_values
from ..errors import SimulationError, UserError

log = logging.getLogger(__name__)

__all__ = ["GUARDS", "classify", "max_hct", "stress_cases", "run_stress", "plot_stability_map"]

#: guard name -> a phrase of its error message
GUARDS = {
    "non-finite": "non-finite",
    "cfl": "CFL exceeded",
    "wall": "crossed a wall",
    "strain": "membrane strain",
    "bend": "bending angle",
    "area": "area of RBC",
    "dt-collapse": "time step collapsed",
    "density-collapse": "number-density collapse",
    "solver": "did not converge",
    "wall-clock": "wall-clock limit",
}


def classify(message: str) -> str:
    for name, phrase in GUARDS.items():
        if phrase in message:
            return name
    return "other"


def max_hct(cfg) -> float:
    """Just inside the largest Hct the periodic geometry holds (:func:`hctsweep.scenes.rbc.max_hct`)."""
    from ..scenes.rbc import max_hct as limit

    return limit(cfg) * (1 - 1e-6)


def stress_cases(spec: dict, base_cfg) -> list[dict]:
    """Expand the YAML spec into cases: dicts with axis, value, hct and the config dict."""
    base = with_values(base_cfg.to_dict(), spec.get("base") or {})
    base_resolved = config_from_dict(base)
    cases = []
    for axis, a in (spec.get("axes") or {}).items():
        hct = float(a.get("hct", spec.get("hct", 0.3)))
        extra = a.get("extra") or {}
        if axis == "hct":
            for v in a["values"]:
                cfg = config_from_dict(with_values(base, extra))
                h = max_hct(cfg) if v == "max" else float(v)
                cases.append(dict(axis=axis, value=h, label=("max" if v == "max" else f"{h:g}"), hct=h,
                                  config=cfg))
            continue
        key = a["key"]
        sec, name = key.split(".")
        if "factors" in a:
            ref = getattr(getattr(base_resolved, sec), name)
            items = [(f, f * ref, f"x{f:g}") for f in a["factors"]]
        else:
            items = [(v, v, f"{v:g}") for v in a["values"]]
        for shown, v, label in items:
            try:
                cfg, refused = config_from_dict(with_values(base, {**extra, key: v})), ""
            except ConfigError as exc:  # a value the configuration itself refuses: on the map as such
                cfg, refused = None, str(exc)
            cases.append(dict(axis=axis, value=float(shown), label=label, hct=hct, config=cfg, refused=refused))
    if not cases:
        raise UserError("stress: no cases (the spec has no axes)")
    return cases


def _run_case(case: dict, window: float, wall_limit: float) -> dict:
    from ..driver.run import SCENES

    cfg = case["config"]
    t0 = time.perf_counter()
    out = dict(status="stable", guard="", message="", t_fail=-1.0, steps=0)
    if case.get("refused"):
        out.update(status="refused", guard="config", message=case["refused"], wall=0.0)
        return out
    sim = None
    try:
        sim, _ = SCENES["periodic"].build(cfg, case["hct"], None)
        t_stop = window * cfg.T0
        while sim.state.t < t_stop * (1 - 1e-12):
            if time.perf_counter() - t0 > wall_limit:
                raise SimulationError(f"t = {sim.state.t:.6g} s: wall-clock limit {wall_limit:g} s reached")
            dt, limit = sim.choose_dt()
            sim.step(min(dt, t_stop - sim.state.t), limit)
        s = sim.state
        if not all(np.isfinite(getattr(s, k)).all() for k in ("x", "y", "u", "v", "p")):
            out.update(status="unguarded", guard="other", message="non-finite values in the final state")
    except SimulationError as exc:
        g = classify(str(exc))
        out.update(status="timeout" if g == "wall-clock" else "diverged", guard=g, message=str(exc))
    except UserError as exc:  # a case the geometry refuses (e.g. Hct beyond the limit)
        out.update(status="refused", guard="config", message=str(exc))
    except Exception as exc:  # noqa: BLE001 - recorded, so that an unguarded failure shows on the map
        out.update(status="unguarded", guard="other", message=f"{type(exc).__name__}: {exc}")
    if sim is not None:
        out["steps"] = int(sim.counters["steps"])
        if out["status"] in ("diverged", "timeout", "unguarded"):
            out["t_fail"] = sim.state.t / cfg.T0
    out["wall"] = time.perf_counter() - t0
    return out


def run_stress(spec: dict, base_cfg) -> xr.Dataset:
    window = float(spec.get("window", 0.1))
    wall_limit = float(spec.get("wall_limit", 600))
    cases = stress_cases(spec, base_cfg)
    rows = []
    for k, case in enumerate(cases):
        r = _run_case(case, window, wall_limit)
        log.info("stress %d/%d: %s = %s (Hct %.3g): %s%s, %d steps, %.1f s", k + 1, len(cases), case["axis"],
                 case["label"], case["hct"], r["status"], f" [{r['guard']}] at t/T0 = {r['t_fail']:.4f}"
                 if r["guard"] else "", r["steps"], r["wall"])
        rows.append({**{k2: case[k2] for k2 in ("axis", "value", "label", "hct")}, **r})
    s = lambda k: np.array([r[k] for r in rows], dtype=object)  # noqa: E731
    f = lambda k: np.array([r[k] for r in rows], dtype=float)  # noqa: E731
    ds = xr.Dataset(dict(
        axis=("case", s("axis"), dict(units="1", long_name="stress axis")),
        value=("case", f("value"), dict(units="1", long_name="value on the axis (factor for stiffness axes)")),
        label=("case", s("label"), dict(units="1", long_name="value as written in the spec")),
        hct=("case", f("hct"), dict(units="1", long_name="hematocrit of the case")),
        status=("case", s("status"), dict(units="1", long_name="stable, diverged, timeout, refused or unguarded")),
        guard=("case", s("guard"), dict(units="1", long_name="the guard that stopped the run (empty: stable)")),
        message=("case", s("message"), dict(units="1", long_name="the guard's diagnosis")),
        t_fail=("case", f("t_fail"), dict(units="T0", long_name="t/T0 when the run stopped (-1: ran through)")),
        steps=("case", np.array([r["steps"] for r in rows], np.int64), dict(units="1", long_name="steps run")),
        wall=("case", f("wall"), dict(units="s", long_name="wall time of the case")),
    ))
    ds.attrs = dict(title="hctsweep stability stress map", window=window, window_units="T0",
                    wall_limit=wall_limit, base_config=base_cfg.to_json())
    return ds


def plot_stability_map(ds: xr.Dataset, out) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..io.netcdf import atomic_path

    axes_names = list(dict.fromkeys(ds.axis.values.tolist()))
    fig, axs = plt.subplots(1, len(axes_names), figsize=(2.6 * len(axes_names), 3.2), squeeze=False)
    colors = {"stable": "#2a2", "diverged": "#d22", "timeout": "#e90", "refused": "#999", "unguarded": "#000"}
    for ax, name in zip(axs[0], axes_names):
        sel = np.flatnonzero(ds.axis.values == name)
        for j, i in enumerate(sel):
            st = str(ds.status.values[i])
            ax.scatter([j], [0], s=160, color=colors.get(st, "k"), marker="o" if st == "stable" else "X")
            txt = st if st == "stable" else f"{ds.guard.values[i]}\nt/T0={ds.t_fail.values[i]:.3f}"
            ax.annotate(txt, (j, 0), xytext=(0, -22), textcoords="offset points", ha="center", fontsize=6)
        ax.set_xticks(range(sel.size), [str(ds.label.values[i]) for i in sel], fontsize=7)
        ax.set_yticks([])
        ax.set_ylim(-1, 0.6)
        ax.set_xlim(-0.6, sel.size - 0.4)
        ax.set_title(name, fontsize=9)
    fig.suptitle(f"stability map: short runs of {ds.attrs['window']:g} T0 from rest "
                 "(green: stable; red: diverged, with the guard that caught it)", fontsize=9)
    fig.tight_layout()
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=130, bbox_inches="tight", format="png")
    plt.close(fig)
