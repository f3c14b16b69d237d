"""Linear solvers of the MPS step: the pressure Poisson equation (:class:`PressureSolver`)
and the Jacobi-CG kernels that the viscous step shares (:func:`jacobi_cg2`).

Solvers (``PressureSolver``, method by name through :data:`PPE_SOLVERS`):

- ``amg``: pyamg algebraic multigrid as the preconditioner of CG: Ruge-Stueben
  (``amg_kind="rs"``, the default: forward/backward Gauss-Seidel and a 100-unknown coarsest
  level, see ``_amg_builder``; ``"rs-symmetric"``: pyamg's defaults) or smoothed
  aggregation (``"sa"``).  pyamg builds the hierarchy; for ``rs`` and ``rs-symmetric``
  CG and the V-cycle then run in numba (:mod:`hctsweep.kernels.amg`, the iterates of
  scipy's ``cg`` with pyamg's preconditioner to round-off, tested), for ``sa`` in scipy.
  The hierarchy is rebuilt every ``amg_reuse`` calls, and whenever the matrix size
  changes; in between, the hierarchy of an earlier matrix preconditions CG on the current
  one (still SPD, so CG converges; the benchmark measures what the reuse costs).
- ``cg``: Jacobi-preconditioned CG, a numba kernel (:mod:`hctsweep.kernels.assembly`).
- ``direct``: sparse LU (SuperLU, symmetric mode); ``x0`` is accepted and ignored.

``PressureSolver.solve_pair`` solves two right-hand sides with one matrix (the step's
divergence and density parts): with the numba cycle the two AMG-PCG solves run side by
side on numba's threads, each one the serial solve, so the result is that of two calls
bit for bit at any thread count.

Measured on this machine (``benchmarks/bench_solvers.py``: 10:1 channel, 13 644 unknowns,
re = 2.1 d0, rtol 1e-8, one thread).  One solve from scratch: RS-AMG + CG 6 iterations,
14 ms setup + 11 ms solve; SA-AMG + CG 12 iterations, 24 + 25 ms; Jacobi-CG 539
iterations, 50 ms; SuperLU 47 ms factor (symmetric mode, MMD(A'+A) ordering; COLAMD: 97 ms)
+ 3 ms solve.  Over 20 perturbed steps, RS with the hierarchy reused for 10 steps and the
previous pressure as x0: 6.5 iterations, ~14 ms per step; a hierarchy 20 steps old still
needs no more iterations than a fresh one.  A warm start saves only 1.5-3 iterations with
AMG (the tolerance is on the residual, which the rough part of b dominates).
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import SimulationError
from ..kernels import amg as _amg
from ..kernels import assembly as _k
from ..kernels._jit import threaded
from ..mps.neighbors import unsigned_view

__all__ = ["SolverError", "PressureSolver", "PPE_SOLVERS", "DEFAULT_METHOD", "DEFAULT_AMG_KIND", "AMG_KINDS",
           "jacobi_cg", "jacobi_cg2"]

#: the default method and AMG flavour, from the benchmark: RS-AMG-preconditioned CG with a
#: hierarchy reused for 10 steps and a warm start (~14 ms/step) beats SA (~28 ms),
#: Jacobi-CG (~51 ms) and a fresh LU per step (~68 ms).
DEFAULT_METHOD = "amg"
DEFAULT_AMG_KIND = "rs"
AMG_KINDS = ("rs", "rs-symmetric", "sa")


class SolverError(SimulationError):
    """A linear solve did not reach its tolerance (message: residual reached, iterations)."""


# ------------------------------------------------------------------------- solvers
def _rel_residual(A, b, x) -> float:
    nb = float(np.linalg.norm(b))
    if nb == 0.0:
        return 0.0
    return float(np.linalg.norm(b - A @ x)) / nb


def _csr_views(A):
    """CSR arrays with unsigned index types (free ``.view``; faster numba gathers)."""
    A = A.tocsr()
    return unsigned_view(A.indptr), unsigned_view(A.indices), A.data


def jacobi_cg(A, b, x, rtol: float, maxiter: int):
    """Jacobi-CG (numba) for ``A x = b`` from the guess ``x`` (float64, overwritten).

    Returns ``(iterations, true relative residual, converged)``.
    """
    ptr, ind, data = _csr_views(A)
    out = np.zeros(2)
    n_fail = _k.pcg_jacobi(ptr, ind, data, b, x, float(rtol), int(maxiter), out)
    return int(out[0]), float(out[1]), n_fail == 0


def jacobi_cg2(A, bu, bv, xu, xv, rtol: float, maxiter: int):
    """Jacobi-CG for two right-hand sides sharing ``A`` (``xu``, ``xv`` overwritten).

    Returns ``(iterations (u, v), true relative residuals (u, v), n_failed)``.
    """
    ptr, ind, data = _csr_views(A)
    out = np.zeros(4)
    n_fail = _k.pcg_jacobi2(ptr, ind, data, bu, bv, xu, xv, float(rtol), int(maxiter), out)
    return (int(out[0]), int(out[1])), (float(out[2]), float(out[3])), int(n_fail)


class _Backend:
    """One solver method; ``solve(A, b, x0, rtol)`` returns ``(x, iterations, residual, setup_s, rebuilt, ok)``."""

    def __init__(self, rtol, maxiter, amg_reuse, amg_kind):
        self.rtol = rtol
        self.maxiter = maxiter
        self.amg_reuse = amg_reuse
        self.amg_kind = amg_kind

    def reset(self):
        pass

    def export_state(self) -> dict:
        """Arrays from which :meth:`import_state` restores what the next solves depend on."""
        return {}

    def import_state(self, d: dict) -> None:
        pass

    def solve_pair(self, A, b, x0, rtol):
        """Two solves with one matrix (pairs of ``b``, ``x0``, ``rtol``): :meth:`solve` in turn."""
        return [self.solve(A, b[k], x0[k], rtol[k]) for k in range(2)]


class _JacobiCG(_Backend):
    def solve(self, A, b, x0, rtol):
        n = b.shape[0]
        x = np.zeros(n) if x0 is None else np.array(x0, dtype=np.float64)
        maxiter = self.maxiter if self.maxiter is not None else max(1000, 10 * n)
        iters, res, ok = jacobi_cg(A, b, x, rtol, maxiter)
        return x, iters, res, 0.0, False, ok


def _fixed_seed(build, A, **kw):
    """``build(A, **kw)`` with numpy's global random state fixed for the call (and restored
    after): pyamg's smoothed aggregation estimates a spectral radius from a random start
    vector, so that its hierarchy, and a run's round-off, would depend on the process's
    random state (a checkpointed run could not rebuild the same hierarchy)."""
    saved = np.random.get_state()
    np.random.seed(0)
    try:
        return build(A, **kw)
    finally:
        np.random.set_state(saved)


def _amg_builder(kind: str):
    import pyamg

    if kind == "sa":
        # a larger coarsest level (solved by pinv) saved ~3 iterations over pyamg's default
        return lambda A: _fixed_seed(pyamg.smoothed_aggregation_solver, A, symmetry="symmetric", max_coarse=500)
    if kind == "rs":
        # one forward Gauss-Seidel sweep before and one backward sweep after the coarse
        # correction (a symmetric V-cycle, half of pyamg's smoothing work) and a coarsest
        # level of up to 100 unknowns (pinv; 4 levels instead of 7): measured on 10 pressure
        # systems of the plasma channel at d0 = 0.25 um (13 679 unknowns, hierarchy reused,
        # rtol 1e-6): 6.0 iterations, 8.5 ms per solve against 5.9 and 12.8 ms with
        # pyamg's defaults (rs-symmetric); max_coarse 300: 8.8 ms, 1000: 37 ms
        return lambda A: pyamg.ruge_stuben_solver(
            A, presmoother=("gauss_seidel", {"sweep": "forward"}),
            postsmoother=("gauss_seidel", {"sweep": "backward"}), max_coarse=100)
    if kind == "rs-symmetric":
        # pyamg's defaults (classical strength 0.25, RS splitting, symmetric Gauss-Seidel,
        # coarsest 10 unknowns); faster than theta 0.5, CLJP or max_coarse 500 with them
        return lambda A: pyamg.ruge_stuben_solver(A)
    raise ValueError(f"amg_kind {kind!r} is not one of {', '.join(AMG_KINDS)}")


#: Gauss-Seidel sweeps of the hierarchies whose cycle runs in numba (kernels/amg.py), as
#: (pre-smoother, post-smoother) modes: 0 forward, 1 backward, 2 symmetric
_NUMBA_CYCLE = {"rs": (0, 1), "rs-symmetric": (2, 2)}


class _Hierarchy:
    """A pyamg hierarchy flattened for :func:`hctsweep.kernels.amg.amg_pcg`."""

    def __init__(self, ml, pre: int, post: int):
        from scipy.linalg import pinv

        levels = ml.levels
        self.nlev = len(levels)
        sizes = [lv.A.shape[0] for lv in levels]
        self.vo = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self.a = self._pack([lv.A for lv in levels[:-1]])
        self.p = self._pack([lv.P for lv in levels[:-1]])
        self.r = self._pack([lv.R for lv in levels[:-1]])
        # the coarsest level as pyamg's default coarse solver ('pinv') has it
        self.cinv = np.ascontiguousarray(pinv(levels[-1].A.toarray()), dtype=np.float64).ravel()
        self.pre, self.post = int(pre), int(post)

    @staticmethod
    def _pack(mats):
        """(ptr, ind, dat, ptr offsets, entry offsets) of CSR matrices laid end to end."""
        mats = [sp.csr_matrix(m) for m in mats] or [sp.csr_matrix((0, 0))]  # (one level: nothing to pack)
        po = np.cumsum([0] + [m.indptr.shape[0] for m in mats[:-1]]).astype(np.int64)
        eo = np.cumsum([0] + [m.indices.shape[0] for m in mats[:-1]]).astype(np.int64)
        return (np.concatenate([m.indptr for m in mats]).astype(np.uint64),
                np.concatenate([m.indices for m in mats]).astype(np.uint32),
                np.concatenate([m.data for m in mats]).astype(np.float64), po, eo)

    def pcg(self, A, b, x, rtol: float, maxiter: int):
        """CG preconditioned by this hierarchy's V-cycle: ``(iterations, true residual, converged)``."""
        ptr, ind, data = _csr_views(A)
        out = np.zeros(2)
        fail = _amg.amg_pcg(ptr, ind, data, b, x, float(rtol), int(maxiter), self.nlev, self.vo, *self.a, *self.p,
                            *self.r, self.cinv, self.pre, self.post, out)
        return int(out[0]), float(out[1]), not fail

    def pcg_pair(self, A, b2, x2, rtol2, maxiter: int):
        """Two :meth:`pcg` solves with this hierarchy side by side on numba's threads
        (rows of ``b2``, ``x2``; the same iterates as two calls): a list of two
        ``(iterations, true residual, converged)``."""
        ptr, ind, data = _csr_views(A)
        out2 = np.zeros((2, 2))
        fail2 = np.zeros(2, np.int64)
        _amg.amg_pcg_pair(threaded(), ptr, ind, data, b2, x2, np.asarray(rtol2, dtype=np.float64), int(maxiter), self.nlev,
                          self.vo, *self.a, *self.p, *self.r, self.cinv, self.pre, self.post, out2, fail2)
        return [(int(out2[k, 0]), float(out2[k, 1]), not fail2[k]) for k in range(2)]


class _AMGCG(_Backend):
    """pyamg's hierarchy as the preconditioner of CG.  For the Gauss-Seidel hierarchies
    (``rs``, ``rs-symmetric``) CG and the V-cycle run in numba (kernels/amg.py, the same
    iteration as scipy's ``cg`` with pyamg's ``aspreconditioner``); ``sa`` (block
    Gauss-Seidel smoothing) goes through scipy and pyamg."""

    def __init__(self, *args):
        super().__init__(*args)
        self._build = _amg_builder(self.amg_kind)
        self.reset()

    def reset(self):
        self.ml = None
        self.M = None
        self.hier = None
        self.uses = 0
        self.shape = None
        self.source = None  # the matrix the hierarchy was built from

    def _setup(self, A):
        self.ml = self._build(A)
        if self.amg_kind in _NUMBA_CYCLE:
            self.hier = _Hierarchy(self.ml, *_NUMBA_CYCLE[self.amg_kind])
        else:
            self.M = self.ml.aspreconditioner(cycle="V")
        self.uses = 0
        self.shape = A.shape
        self.source = A

    def export_state(self) -> dict:
        """The hierarchy's age and the matrix it was built from (CSR arrays; no hierarchy: none)."""
        if self.ml is None:
            return {"uses": np.array(0, np.int64)}
        A = sp.csr_matrix(self.source)
        return {"uses": np.array(self.uses, np.int64), "indptr": A.indptr, "indices": A.indices, "data": A.data,
                "shape": np.array(A.shape, np.int64)}

    def import_state(self, d: dict) -> None:
        """Rebuild the hierarchy from the stored matrix (the setup is deterministic: the same
        hierarchy as the one exported) and give it the stored age."""
        self.reset()
        if "data" in d:
            shape = tuple(int(n) for n in d["shape"])
            self._setup(sp.csr_matrix((d["data"], d["indices"], d["indptr"]), shape=shape))
            self.uses = int(d["uses"])

    def _stale(self, A) -> bool:
        return self.ml is None or self.uses >= self.amg_reuse or A.shape != self.shape

    def solve_pair(self, A, b, x0, rtol):
        """Two solves with one matrix (``b``, ``x0``, ``rtol``: pairs), side by side on
        numba's threads when the cycle runs in numba and one hierarchy serves both (as two
        calls of :meth:`solve` would use it); otherwise the two calls in turn."""
        if self.amg_kind not in _NUMBA_CYCLE or (not self._stale(A) and self.uses + 1 >= self.amg_reuse):
            return super().solve_pair(A, b, x0, rtol)
        setup_s, rebuilt, maxiter = self._prepare(A, 2)
        n = b[0].shape[0]
        x2 = np.zeros((2, n))
        for k in range(2):
            if x0[k] is not None:
                x2[k] = x0[k]
        b2 = np.ascontiguousarray(np.stack(b), dtype=np.float64)
        out = []
        for k, (iters, res, conv) in enumerate(self.hier.pcg_pair(A, b2, x2, rtol, maxiter)):
            ok = conv and np.isfinite(res) and res <= 10.0 * rtol[k]
            out.append((x2[k], iters, res, setup_s if k == 0 else 0.0, rebuilt and k == 0, ok))
        return out

    def _prepare(self, A, uses: int):
        """Rebuild the hierarchy if it is stale, count ``uses`` solves on it: ``(setup
        seconds, rebuilt, maxiter)``."""
        setup_s = 0.0
        rebuilt = False
        if self._stale(A):
            t = time.perf_counter()
            self._setup(A)
            setup_s = time.perf_counter() - t
            rebuilt = True
        self.uses += uses
        return setup_s, rebuilt, self.maxiter if self.maxiter is not None else 1000

    def solve(self, A, b, x0, rtol):
        setup_s, rebuilt, maxiter = self._prepare(A, 1)
        if self.hier is not None:
            x = np.zeros(b.shape[0]) if x0 is None else np.array(x0, dtype=np.float64)
            iters, res, conv = self.hier.pcg(A, b, x, rtol, maxiter)
            ok = conv and np.isfinite(res) and res <= 10.0 * rtol
            return x, iters, res, setup_s, rebuilt, ok
        count = [0]

        def cb(_xk):
            count[0] += 1

        x, info = spla.cg(A, b, x0=x0, rtol=rtol, atol=0.0, maxiter=maxiter, M=self.M,
                          callback=cb)
        res = _rel_residual(A, b, x)
        ok = info == 0 and np.isfinite(res) and res <= 10.0 * rtol
        return x, count[0], res, setup_s, rebuilt, ok


class _Direct(_Backend):
    def solve(self, A, b, x0, rtol):
        t = time.perf_counter()
        lu = spla.splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                       options=dict(SymmetricMode=True))
        setup_s = time.perf_counter() - t
        x = lu.solve(b)
        res = _rel_residual(A, b, x)
        ok = bool(np.isfinite(res) and res <= max(10.0 * rtol, 1e-10))
        return x, 0, res, setup_s, True, ok


#: registry of the PPE solver methods (config ``numerics.ppe_solver``)
PPE_SOLVERS: dict[str, type] = {"amg": _AMGCG, "cg": _JacobiCG, "direct": _Direct}


class PressureSolver:
    """Solve PPE systems ``A p = b`` step after step with one named method.

    ``method`` is a key of :data:`PPE_SOLVERS`; ``rtol`` the relative residual
    ``||b - A p|| / ||b||`` to reach; ``amg_reuse`` how many calls an AMG hierarchy serves
    before it is rebuilt (1: rebuild every call).  ``maxiter`` defaults to 1000 for amg and
    max(1000, 10 n) for cg; ``amg_kind`` is one of :data:`AMG_KINDS`
    (``"rs"``, the default; see ``_amg_builder``).

    ``solve(A, b, x0=None)`` returns ``(x, info)``, info = {"iterations", "residual"
    (true relative residual), "setup_s", "solve_s", "rebuilt", "method"}, and raises
    :class:`SolverError` if the tolerance is not reached.  Pass the previous step's pressure
    (on the same unknowns) as ``x0``: it cuts the iterations.  Call :meth:`reset` when the
    particle set or its order changes at constant size (the size check cannot see that).
    """

    def __init__(self, method: str = DEFAULT_METHOD, rtol: float = 1e-8, amg_reuse: int = 10, *,
                 maxiter: int | None = None, amg_kind: str = DEFAULT_AMG_KIND):
        if method not in PPE_SOLVERS:
            raise ValueError(f"PPE solver {method!r} is unknown; allowed: {', '.join(PPE_SOLVERS)}")
        if not 0.0 < rtol < 1.0:
            raise ValueError(f"rtol must be in (0, 1), got {rtol!r}")
        if int(amg_reuse) < 1:
            raise ValueError(f"amg_reuse must be >= 1, got {amg_reuse!r}")
        if amg_kind not in AMG_KINDS:
            raise ValueError(f"amg_kind {amg_kind!r} is unknown; allowed: {', '.join(AMG_KINDS)}")
        if maxiter is not None and int(maxiter) < 1:
            raise ValueError(f"maxiter must be >= 1, got {maxiter!r}")
        self.method = method
        self.rtol = float(rtol)
        self._backend = PPE_SOLVERS[method](self.rtol, None if maxiter is None else int(maxiter),
                                            int(amg_reuse), amg_kind)

    def reset(self) -> None:
        """Forget any stored hierarchy (the next call rebuilds)."""
        self._backend.reset()

    def export_state(self) -> dict:
        """Arrays (name -> ndarray) of the state the next solves depend on (amg: the
        hierarchy's age and the matrix it was built from), for checkpoints."""
        return dict(self._backend.export_state())

    def import_state(self, d: dict) -> None:
        """Restore what :meth:`export_state` gave (amg: rebuilds the same hierarchy)."""
        self._backend.import_state(d)

    def _check(self, A, b, x0, rtol):
        """The call's tolerance, right-hand side and guess, validated and as float64."""
        rtol = self.rtol if rtol is None else float(rtol)
        if not 0.0 < rtol < 1.0:
            raise ValueError(f"rtol must be in (0, 1), got {rtol!r}")
        b = np.ascontiguousarray(b, dtype=np.float64)
        if A.shape[0] != A.shape[1] or A.shape[0] != b.shape[0]:
            raise ValueError(f"matrix {A.shape} and right-hand side {b.shape} do not match")
        if x0 is not None:
            x0 = np.asarray(x0, dtype=np.float64)
            if x0.shape != b.shape:
                raise ValueError(f"x0 has shape {x0.shape}, expected {b.shape}")
        return b, x0, rtol

    def _info(self, iters, res, setup_s, solve_s, rebuilt, ok, rtol) -> dict:
        """A solve's info dict; raises :class:`SolverError` if it missed its tolerance."""
        if not ok:
            raise SolverError(f"pressure solve ({self.method}) did not converge: relative residual "
                              f"{res:.3e} after {iters} iterations, tolerance {rtol:.1e}")
        return {"iterations": int(iters), "residual": float(res), "setup_s": float(setup_s),
                "solve_s": float(solve_s), "rebuilt": bool(rebuilt), "method": self.method}

    def solve_pair(self, A, b1, b2, x0=None, rtol2=None):
        """Two solves with one matrix, ``A x1 = b1`` from ``x0`` at the solver's tolerance and
        ``A x2 = b2`` from zero at ``rtol2`` (default the solver's): the results of
        ``solve(A, b1, x0)`` and ``solve(A, b2, rtol=rtol2)`` in turn, bit for bit, but the
        two AMG-PCG solves run side by side on numba's threads.  Returns ``((x1, info1),
        (x2, info2))``."""
        b1, x0, r1 = self._check(A, b1, x0, None)
        b2, _, r2 = self._check(A, b2, None, rtol2)
        rtols = (r1, r2)
        t = time.perf_counter()
        results = self._backend.solve_pair(A, (b1, b2), (x0, None), rtols)
        total = time.perf_counter() - t
        solve_s = (total - sum(r[3] for r in results)) / 2.0
        return tuple((x, self._info(iters, res, setup_s, solve_s, rebuilt, ok, rtols[k]))
                     for k, (x, iters, res, setup_s, rebuilt, ok) in enumerate(results))

    def solve(self, A, b, x0=None, rtol=None):
        """Solve ``A x = b`` from ``x0``; ``rtol`` overrides the solver's tolerance for this call."""
        b, x0, rtol = self._check(A, b, x0, rtol)
        t = time.perf_counter()
        x, iters, res, setup_s, rebuilt, ok = self._backend.solve(A, b, x0, rtol)
        total = time.perf_counter() - t
        return x, self._info(iters, res, setup_s, total - setup_s, rebuilt, ok, rtol)
