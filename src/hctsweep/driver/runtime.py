"""Process-level runtime settings: numba threads and kernel warm-up.

The workflow passes Snakemake's ``{threads}`` to ``--threads``, which lands here; nothing
else in the package changes numba's thread count.
"""

from __future__ import annotations

import logging

import numpy as np

log = logging.getLogger(__name__)

__all__ = ["set_threads", "warm_up"]


def set_threads(n: int | None) -> int:
    """Use ``n`` numba threads (0 or None: numba's default); returns the count in force."""
    import numba

    if n:
        if n < 0:
            raise ValueError("threads must be >= 0")
        n = min(int(n), numba.config.NUMBA_NUM_THREADS)
        numba.set_num_threads(n)
    return numba.get_num_threads()


def warm_up() -> list[str]:
    """Call every numba kernel once on a tiny input so it is compiled into the cache."""
    from ..kernels import membrane as km

    names = []
    n = 8
    phi = 2 * np.pi * np.arange(n) / n
    x, y = np.cos(phi) * 1e-6, np.sin(phi) * 1e-6
    idx = np.arange(n, dtype=np.int64)
    ptr = np.array([0, n], dtype=np.int64)
    fx, fy = np.zeros(n), np.zeros(n)
    km.stretch_forces(x, y, idx, ptr, 1e-6, 1.0, fx, fy)
    km.bending_forces(x, y, idx, ptr, 1.0, fx, fy)
    km.area_penalty_forces(x, y, idx, ptr, 1e-12, 1.0, fx, fy)
    km.ring_areas(x, y, idx, ptr, np.zeros(1))
    km.segment_lengths(x, y, idx, ptr, np.zeros(n))
    e, f = np.zeros(4), np.zeros(4)
    km.relax_dynamics(x.copy(), y.copy(), idx, ptr, 1e-6, 1.0, 1.0, 1e-12, 1.0, 1.0, 1.0, 1e-9, 0.0, 2, 1, e, f)
    names += ["membrane." + s for s in ("stretch_forces", "bending_forces", "area_penalty_forces", "ring_areas",
                                        "segment_lengths", "relax_dynamics")]
    names += _warm_fluid()
    return names


def _warm_fluid() -> list[str]:
    """A few steps of tiny fluid scenes: compiles neighbour, operator, assembly and CG kernels."""
    from ..config import load_config
    from ..scenes.channel import periodic_channel
    from ..scheme.solver import Simulation

    for visc in ("implicit", "explicit"):
        c = load_config(overrides=["geometry.spacing=1.0e-6", "geometry.length=20.0e-6", "numerics.dt_max=1e-7",
                                   f"numerics.viscosity={visc}"])
        st, geo = periodic_channel(c, 20e-6, initial="poiseuille")
        sim = Simulation(c, st, geo, drive="flow_rate")
        sim.step()
    # RBC coupling kernels (kernels/coupling.py): one step of a coarse RBC scene per integrator
    from ..scenes.rbc import periodic_rbc_channel

    for integ, visc in (("implicit", "implicit"), ("explicit", "explicit")):
        c = load_config(overrides=["geometry.spacing=0.5e-6", "membrane.n_particles=38", "membrane.rest_length=0.5e-6",
                                   "geometry.rbc_packing_iterations=2", f"numerics.integrator={integ}",
                                   f"numerics.viscosity={visc}"])
        st, geo, _ = periodic_rbc_channel(c, 0.3)
        sim = Simulation(c, st, geo, drive="flow_rate")
        sim.step(1e-8)
    return ["neighbors.*", "mps.*", "assembly.*", "walls.*", "coupling.*"]
