"""The step hooks (hctsweep.scheme.hooks) of each scene and the order of the stages in
``Simulation.step`` (the stages one by one: tests/unit/test_step_stages.py)."""

from __future__ import annotations

import numpy as np

from hctsweep.scheme import hooks
from hctsweep.scheme import solver as solver_mod
from hctsweep.config import load_config
from hctsweep.scenes.channel import periodic_channel
from hctsweep.scheme.solver import Simulation

COARSE = ["geometry.spacing=0.5e-6", "membrane.n_particles=38", "membrane.rest_length=0.5e-6",
          "membrane.k_l=1.0e-7", "membrane.k_b=2.5e-10"]


def _plasma_periodic(*extra):
    cfg = load_config(overrides=["geometry.spacing=0.5e-6", *extra])
    st, geo = periodic_channel(cfg, 10e-6, initial="poiseuille")
    return Simulation(cfg, st, geo, drive="flow_rate")


def test_rbc_scenes_plug_in_the_membrane_and_the_ring_topology():
    from hctsweep.scenes.rbc import periodic_rbc_channel

    assert _plasma_periodic().hooks == ()
    cfg = load_config(overrides=COARSE)
    st, geo, _ = periodic_rbc_channel(cfg, 0.3, n_pitch=1)
    sim = Simulation(cfg, st, geo, drive="flow_rate")
    assert [type(h) for h in sim.hooks] == [hooks.MembraneHook, hooks.RingTopologyHook]
    limits = sim.membrane.dt_limits()  # (through the membrane hook)
    assert sim.choose_dt()[0] <= min(limits.values(), default=np.inf)
    first = sim.hooks
    assert sim.hooks is first  # (cached)
    sim.membrane = None  # (e.g. replaced by a checkpoint): the list follows
    assert [type(h) for h in sim.hooks] == [hooks.RingTopologyHook]


def test_periodic_plasma_run_never_enters_membrane_code(monkeypatch):
    def forbidden(*a, **k):
        raise AssertionError("entered")

    for cls in (hooks.MembraneHook, hooks.RBCFlowHook, hooks.RingTopologyHook):
        for name, member in vars(cls).items():
            if callable(member) and not name.startswith("__"):
                monkeypatch.setattr(cls, name, forbidden)
    monkeypatch.setattr(solver_mod.Simulation, "sync_membrane", forbidden)
    monkeypatch.setattr(solver_mod.Simulation, "fade_springs", forbidden)
    monkeypatch.setattr(solver_mod.Simulation, "equilibrium_pressure", forbidden)
    sim = _plasma_periodic()
    for _ in range(3):
        sim.step()
    assert sim.counters["steps"] == 3


class _Recorder(hooks.StepHook):
    """A hook that records the points of the step it is called at."""

    def __init__(self, log):
        self.log = log

    def __getattribute__(self, name):
        attr = object.__getattribute__(self, name)
        if name in vars(hooks.StepHook) and not name.startswith("_"):
            log = object.__getattribute__(self, "log")

            def wrapped(*a, **k):
                log.append(name)
                return attr(*a, **k)
            return wrapped
        return attr


def test_step_runs_the_stages_in_the_order_of_the_scheme(monkeypatch):
    """The recipe of Simulation.step, stage by stage and hook by hook (a periodic plasma
    channel with one recording hook; the membranes' and the RBC flow's hooks run at the
    same points)."""
    log = []
    monkeypatch.setattr(solver_mod, "scene_hooks", lambda sim: (_Recorder(log),))
    for name in ("predictor_pressure_gradient", "predict_velocity", "flow_rate_correction", "advect",
                 "solve_pressure", "correct_velocity", "correct_density", "wrap_x"):
        fn = getattr(solver_mod, name)
        monkeypatch.setattr(solver_mod, name, lambda *a, _f=fn, _n=name, **k: (log.append(_n), _f(*a, **k))[1])
    for name in ("_build", "_star_list", "_shift", "check_guards", "choose_dt"):
        meth = getattr(solver_mod.Simulation, name)
        monkeypatch.setattr(solver_mod.Simulation, name,
                            lambda self, *a, _f=meth, _n=name, **k: (log.append(_n), _f(self, *a, **k))[1])
    sim = _plasma_periodic()
    sim.step()
    log = [e for e in log if e != "min_gradient_mask"]  # (a role query)
    assert log == [
        "begin_step", "choose_dt", "dt_limits",  # start: dt
        "_build",  # neighbours at r^n
        "predictor_pressure_gradient", "predict_velocity", "accelerations", "solve_viscous",  # predictor (Eq. 7)
        "flow_rate_correction",  # (drive flow_rate)
        "advect", "_star_list",  # r* and its neighbours
        "solve_pressure",  # PPE at r*
        "correct_velocity", "filter_correction",  # u^{n+1}, r^{n+1}
        "correct_density", "filter_correction",  # density error by position
        "shift_exclusion", "_shift",  # particle shifting
        "wrap_x",  # periodic channel
        "after_step",  # topology changes
        "check_guards", "check",  # guards
    ], log
