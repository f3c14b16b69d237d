"""Membrane-fluid coupling of the MPS step: spring forces of Eq. 4 as the external force of
Eq. 7, the two integrators of that force, and the membrane guards.

Paper Sec. 2.1: membrane particles are fluid particles of the MPS solve (viscosity,
pressure) that also carry the spring force ``F_i = -dE/dr_i`` of ``E = E_l + E_b``
(Eqs. 1-4) as an external force, ``Du_i/Dt = -grad p/rho + nu lap u + F_i/m_i`` (Eq. 7),
``m_i = rho d0**2`` (2D, unit depth: kg per metre of depth, treated as kg).

Area term (``membrane.k_area``, not in the paper's Eq. 4): ``E`` also holds
``k_a/2 ((s - s_ref)/s_ref)**2`` per RBC (the form of Eq. 11, ``s_ref`` the initial area).
The paper's scheme keeps the RBC area through the inner fluid's incompressibility, which
its density-only PPE at dt ~ 1e-8 s enforces stiffly; the mixed PPE at dt = 2.5 µs does
not (measured at d0 = 0.25 µm, Hct 0.245, flow from rest: area -3.4 % after 0.05 T0 and
-9 % after 0.1 T0 without it; |drift| < 1e-5 with k_a = 1e-5 N m, the Appendix's k_s).

Integrators (config ``numerics.integrator``, registry :data:`INTEGRATORS`):

``explicit`` (the paper's scheme)
    ``F(r^n)/m`` is added to the predictor with the viscous term (explicit or implicit, as
    ``numerics.viscosity`` says).  Stable only while ``dt`` resolves the spring
    oscillations: :meth:`MembraneCoupling.dt_limits` returns ``spring_safety`` times the
    symplectic-Euler bound ``2/omega_max`` with ``omega_max**2 = 4 (k_l + k_b)/(l0**2 m)``
    (zig-zag mode; plus the area term's eigenvalue), ``l0 sqrt(m/(k_l + k_b))`` = 8.8e-9 s
    at the paper's constants.  Measured (benchmarks/compare_integrators.py --stability,
    flow from rest): stable at 0.92 x, unstable at 1.41 x that bound, with explicit or
    implicit viscosity, at d0 = 0.25 and 0.5 µm (the explicit viscous limit,
    0.49 d0**2/nu = 3.1e-8 s, is not the binding one).
``implicit`` (production)
    Linearised backward Euler for the springs, folded into the implicit viscous solve::

        (I - dt nu L + dt**2/m K) u* = u^n + dt F(r^n)/m - dt grad p^n/rho + dt g

    with ``K`` the Gauss-Newton (SPD) stiffness of the springs at r^n
    (:mod:`hctsweep.kernels.coupling`; the area term adds a rank-1 block per RBC).  ``K``
    couples the x and y velocities of membrane particles only, so the system is 2m x 2m
    with the viscous matrix on both diagonal blocks; it is solved by CG preconditioned with
    Jacobi on fluid rows and the exact inverse of each ring's own block (banded Cholesky of
    viscous + stiffness in a folded node order, Sherman-Morrison for the rank-1 term) on
    membrane rows.  The pressure correction of the membrane particles is then averaged
    1-2-1 along each ring and made area-neutral (:meth:`MembraneCoupling.smooth_correction`):
    with the plain correction an alternating segment strain grows.
    Needs ``numerics.viscosity = implicit``.

Guards (every step, :meth:`MembraneCoupling.check`): segment strain ``|l/l0 - 1|``,
turning angle ``|theta|`` and ring area drift ``|s/s_initial - 1|`` against
``numerics.guard_strain``, ``guard_bend_angle``, ``guard_area_drift``.

Stiffness scale (:attr:`MembraneCoupling.scale`, set by the solver from the channel scene's
:meth:`~hctsweep.scheme.rbc_flow.RBCFlow.stiffness_scale`): a per-ring factor in [0, 1]
on the stretch and bending springs (forces and the stiffness of the coupled solve and the
correction filter; not the area term); the strain and bending guards skip rings below 1.

Periodic channels: membrane coordinates are unwrapped along each ring (minimum image
from node to node) before any membrane computation.  RBC id (``State.rbc``) = ring index.

Units: SI; forces N, stiffness N/m, accelerations m/s², per unit depth.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..config import ConfigError
from ..errors import SimulationError
from ..kernels import coupling as _kc
from ..kernels import membrane as _km
from ..kernels._jit import threaded
from ..linalg.pressure import SolverError, _csr_views

__all__ = ["INTEGRATORS", "MembraneCoupling", "explicit_spring_dt_limit", "unwrapped_rings"]

#: integrator name -> springs treated implicitly
INTEGRATORS = {"explicit": False, "implicit": True}


def explicit_spring_dt_limit(k_l: float, k_b: float, l0: float, mass: float) -> float:
    """Symplectic-Euler bound ``2/omega_max = l0 sqrt(m/(k_l + k_b))`` (s) of explicit springs."""
    return l0 * math.sqrt(mass / (k_l + k_b))


def unwrapped_rings(x, y, rings, period: float = 0.0):
    """Membrane coordinates in ring order without periodic jumps: (xm, ym), m."""
    m = rings.idx.shape[0]
    xm, ym = np.empty(m), np.empty(m)
    _kc.unwrap_rings(x, y, rings.idx, rings.ptr, float(period), xm, ym)
    return xm, ym


class MembraneCoupling:
    """Spring forces, stiffness, coupled solve and guards for the rings of a state."""

    def __init__(self, cfg, state, geo):
        m, num = cfg.membrane, cfg.numerics
        if num.integrator not in INTEGRATORS:
            raise ConfigError(f"numerics.integrator: {num.integrator!r} is not one of {', '.join(INTEGRATORS)}")
        self.implicit = INTEGRATORS[num.integrator]
        if self.implicit and num.viscosity != "implicit":
            raise ConfigError("numerics.integrator: implicit folds the springs into the implicit viscous solve; "
                              "it needs numerics.viscosity = implicit (or use numerics.integrator = explicit)")
        self.name = num.integrator
        self.l0, self.k_l, self.k_b, self.k_area = m.rest_length, m.k_l, m.k_b, m.k_area
        self.mass = cfg.fluid.density * geo.d0**2
        self.period = (geo.x_max - geo.x_min) if geo.periodic else 0.0
        self.rtol = num.visc_rtol
        self.spring_safety = num.spring_safety
        self.guard_strain, self.guard_angle, self.guard_area = num.guard_strain, num.guard_bend_angle, \
            num.guard_area_drift
        self.rings = state.rings
        self._local_ptr = self.rings.ptr.astype(np.int64)
        self._local_idx = np.arange(self.rings.idx.shape[0], dtype=np.int64)
        xm, ym = self.unwrapped(state)
        self.area0 = self._areas(xm, ym)
        self.last_info = {}
        self._gvec = np.zeros((xm.shape[0], 2))
        self.scale = None  # per-ring factor of the stretch and bending springs (None: 1)

    @classmethod
    def for_state(cls, cfg, state, geo):
        """The coupling for a state with rings, None for one without."""
        if state.rings is None or state.rings.n_rings == 0:
            return None
        return cls(cfg, state, geo)

    # ----------------------------------------------------------------- geometry
    def unwrapped(self, s):
        if s.rings is not self.rings:
            raise SimulationError("membrane topology changed under a running simulation (not supported yet)")
        return unwrapped_rings(s.x, s.y, self.rings, self.period)

    def _areas(self, xm, ym):
        out = np.empty(self.rings.n_rings)
        _km.ring_areas(xm, ym, self._local_idx, self._local_ptr, out)
        return out

    def _node_scale(self):
        """:attr:`scale` per membrane node in ring order, or None."""
        if self.scale is None:
            return None
        if self.scale.shape != (self.rings.n_rings,):
            raise SimulationError(f"membrane stiffness scale has {self.scale.shape[0]} entries for "
                                  f"{self.rings.n_rings} RBCs")
        return np.repeat(self.scale, np.diff(self._local_ptr))

    # ------------------------------------------------------------------- forces
    def accelerations(self, s):
        """``F_i/m_i`` (m/s²) of Eq. 7 per particle (zero off the membranes), and E (N·m;
        the springs' energy without :attr:`scale`)."""
        xm, ym = self.unwrapped(s)
        fxm, fym = np.zeros(xm.shape[0]), np.zeros(xm.shape[0])
        e = _km.stretch_forces(xm, ym, self._local_idx, self._local_ptr, self.l0, self.k_l, fxm, fym)
        e += _km.bending_forces(xm, ym, self._local_idx, self._local_ptr, self.k_b, fxm, fym)
        node = self._node_scale()
        if node is not None:
            fxm *= node
            fym *= node
        if self.k_area > 0.0:
            e += _kc.area_penalty_rank1(xm, ym, self._local_ptr, self.area0, self.k_area, fxm, fym, self._gvec)
        ax, ay = np.zeros(s.n), np.zeros(s.n)
        ax[self.rings.idx] = fxm / self.mass
        ay[self.rings.idx] = fym / self.mass
        self._xm, self._ym = xm, ym
        return ax, ay, e

    def dt_limits(self) -> dict:
        """Time-step limits the membrane sets on this integrator (s), by name."""
        if self.implicit:
            return {}
        lim = explicit_spring_dt_limit(self.k_l, self.k_b, self.l0, self.mass)
        if self.k_area > 0.0:
            # the area term adds at most k_a |ds/dr|² / s_ref² to the largest eigenvalue
            g2 = float(np.max(np.add.reduceat((self._gvec ** 2).sum(axis=1), self._local_ptr[:-1])
                              / self.area0 ** 2))
            lam = 4.0 * (self.k_l + self.k_b) / self.l0 ** 2 + self.k_area * g2
            lim = 2.0 * math.sqrt(self.mass / lam)
        return {"springs": self.spring_safety * lim}

    def _rank1(self, dt):
        """Per-ring coefficient of the rank-1 area stiffness dt²/m k_a/s_ref² g g^T (0: off)."""
        if self.k_area <= 0.0:
            return np.zeros(self.rings.n_rings)
        return dt * dt / self.mass * self.k_area / self.area0 ** 2

    def _sherman_morrison(self, mrow, chol, crank, n):
        """h = B^-1 g on the rings' blocks and den = 1 + c g.h (rank-1 preconditioner terms)."""
        gu, gv = np.zeros(n), np.zeros(n)
        gu[mrow], gv[mrow] = self._gvec[:, 0], self._gvec[:, 1]
        hu, hv = np.zeros(n), np.zeros(n)
        _kc.ring_solve(mrow, self._local_ptr, chol, gu, gv, hu, hv, np.empty(chol.shape[0]))
        hvec = np.column_stack([hu[mrow], hv[mrow]])
        gh = np.add.reduceat((self._gvec * hvec).sum(axis=1), self._local_ptr[:-1])
        return np.ascontiguousarray(hvec), 1.0 + crank * gh

    # ------------------------------------------------------------ coupled solve
    def solve_coupled(self, A, unk, ru, rv, dt, x0_u, x0_v):
        """Solve ``(blockdiag(A, A) + dt²/m K) [u; v] = [ru; rv]`` on the viscous unknowns.

        ``A`` the viscous CSR matrix on ``unk`` (particle index per row); the positions of
        the stiffness are those of the last :meth:`accelerations` call (r^n).  Returns
        (u, v, info) with info = {"iterations", "residual", "solve_s", "setup_s"}.
        """
        t0 = time.perf_counter()
        n = max(int(unk.max(initial=-1)), int(self.rings.idx.max())) + 1
        row_of = np.full(n, -1, dtype=np.int64)
        row_of[unk] = np.arange(unk.shape[0])
        mrow = row_of[self.rings.idx]
        if (mrow < 0).any():
            a = int(np.flatnonzero(mrow < 0)[0])
            raise SimulationError(f"membrane particle {int(self.rings.idx[a])} is not a velocity unknown "
                                  "(prescribed membrane particles are not supported by the implicit integrator)")
        band = np.empty((mrow.shape[0], _kc.BAND_OFFSETS, 2, 2))
        _kc.gauss_newton_band(self._xm, self._ym, self._local_ptr, self.l0, self.k_l, self.k_b, dt * dt / self.mass,
                              band)
        node = self._node_scale()
        if node is not None:  # (a ring's band rows hold only its own nodes' springs)
            band *= node[:, None, None, None]
        ptr, ind, data = _csr_views(A)
        chol = np.empty((2 * mrow.shape[0], _kc.HALF_BAND + 1))
        row_pos = np.full(A.shape[0], -1, dtype=np.int64)
        bad = _kc.ring_cholesky(ptr, ind, data, mrow, self._local_ptr, band, row_pos, chol)
        if bad:
            raise SolverError(f"coupled solve: ring {bad - 1}'s block is not positive definite")
        crank = self._rank1(dt)
        hvec, den = self._sherman_morrison(mrow, chol, crank, A.shape[0])
        t1 = time.perf_counter()
        xu = np.array(x0_u, dtype=np.float64)
        xv = np.array(x0_v, dtype=np.float64)
        out = np.zeros(2)
        maxiter = max(1000, 4 * A.shape[0])
        # (threaded: the CG's loops on the threads; the same iterates either way)
        fail = _kc.coupled_pcg(threaded(), ptr, ind, data, mrow, self._local_ptr, band, chol, self._gvec, hvec, crank, den,
                               np.ascontiguousarray(ru, dtype=np.float64), np.ascontiguousarray(rv, dtype=np.float64),
                               xu, xv, self.rtol, maxiter, out)
        self._band, self._mrow, self._crank = band, mrow, crank
        info = {"iterations": int(out[0]), "residual": float(out[1]), "setup_s": t1 - t0,
                "solve_s": time.perf_counter() - t1}
        self.last_info = info
        if fail:
            raise SolverError(f"coupled viscous-spring solve did not converge: relative residual {out[1]:.3e} after "
                              f"{int(out[0])} iterations, tolerance {self.rtol:.1e}")
        return xu, xv, info

    def smooth_correction(self, s, cu, cv):
        """Pressure-correction velocities of the membrane particles (``cu``, ``cv`` per
        particle in m/s, changed in place on the membrane particles of state ``s``): averaged
        1-2-1 along each ring (:func:`hctsweep.kernels.membrane.ring_smooth`), then made
        area-neutral, the ring's component along its area gradient removed
        (:func:`~hctsweep.kernels.membrane.ring_area_neutral`).

        The pressure gradient at the membrane nodes carries a node-to-node alternating part
        (the kernel sum is cut by the membrane line); the implicit springs of the predictor
        cannot answer it within the step, so with the plain correction an alternating segment
        strain grows (the strain guard at step 60 in the coarse periodic box at H_D 0.49).
        The average removes exactly that mode, keeps each ring's momentum, and changes a
        smooth mode of wavelength lambda by ~(pi l0 / lambda)²: second order in l0 and
        independent of dt.  The inner fluid is incompressible, so the membrane's own motion
        holds the enclosed area; a correction that changed it would be the projection's
        error on a line of particles (in tightly packed boxes it shrank an RBC by 5 % within
        7 steps).  docs/decisions.md#membrane-correction.
        """
        _km.ring_smooth(cu, cv, self.rings.idx, self._local_ptr)
        xm, ym = self.unwrapped(s)
        _km.ring_area_neutral(cu, cv, xm, ym, self.rings.idx, self._local_ptr)

    # ------------------------------------------------------------------- guards
    def measures(self, s):
        """Per node strain and turning angle, per ring area and its drift."""
        xm, ym = self.unwrapped(s)
        strain, angle = np.empty(xm.shape[0]), np.empty(xm.shape[0])
        _kc.ring_strain_angle(xm, ym, self._local_ptr, self.l0, strain, angle)
        area = self._areas(xm, ym)
        return strain, angle, area, area / self.area0 - 1.0

    def check(self, s, where: str) -> None:
        """Raise :class:`SimulationError` naming the check, RBC and particle if a guard trips."""
        strain, angle, _, drift = self.measures(s)
        node = self._node_scale()
        if node is not None:  # fading rings: their springs are going, the area guard stays
            fading = node < 1.0
            strain[fading] = 0.0
            angle[fading] = 0.0
        ring_of = np.repeat(np.arange(self.rings.n_rings), np.diff(self.rings.ptr))
        a = int(np.argmax(np.abs(strain)))
        if not abs(strain[a]) <= self.guard_strain:
            raise SimulationError(f"{where}: membrane strain {strain[a]:+.3g} of RBC {ring_of[a]} at segment from "
                                  f"particle {int(self.rings.idx[a])} exceeds numerics.guard_strain = "
                                  f"{self.guard_strain:g} ({self.name} integrator; try a smaller time step)")
        a = int(np.argmax(np.abs(angle)))
        if not abs(angle[a]) <= self.guard_angle:
            raise SimulationError(f"{where}: membrane bending angle {angle[a]:+.3g} rad of RBC {ring_of[a]} at "
                                  f"particle {int(self.rings.idx[a])} exceeds numerics.guard_bend_angle = "
                                  f"{self.guard_angle:g} rad ({self.name} integrator)")
        r = int(np.argmax(np.abs(drift)))
        if not abs(drift[r]) <= self.guard_area:
            raise SimulationError(f"{where}: area of RBC {r} drifted by {drift[r]:+.2%} (numerics.guard_area_drift "
                                  f"= {self.guard_area:g})")
