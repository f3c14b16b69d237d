"""How much of the divergence of u* one pressure correction removes (the MPS approximate projection).

    OPENBLAS_NUM_THREADS=1 python benchmarks/projection_residual.py coarse|paper DT N K

Periodic scene, Hct 0.49, the defaults with dt fixed at DT (``numerics.dt_max``, CFL 1.0)
and the density-relaxation time tau = 12.5 us held: N steps, then over K steps the ratio
||D(u* + c)|| / ||D u*|| on the fluid particles, with D the PPE source's divergence and c
the velocity correction of the pressure increment (membrane filter included), and the rms
increment. An exact projection gives 0 (one exists on these particles, but solving for it
is unstable: docs/decisions.md#exact-projection).  Measured 2026-12-21
(N = 0.5 ms / DT, K = 20): coarse 0.64 at 2.5 us and 0.87 at 0.625 us; paper resolution
0.50 and 0.74; rms increment 0.084 / 0.071 Pa (coarse) and 0.057 / 0.042 Pa (paper).
Plasma particles alone (rbc < 0, kind PLASMA, a variant of this script): 0.46 / 0.72 at
the paper's resolution.  The correction removes about half of the source's divergence or
less, and less at smaller steps, which fits the increments that do not shrink with dt and
the dt-dependence of Delta p (docs/validation.md#time-step-convergence).  Wraps
``Simulation._div`` and ``Simulation._correction`` to see their arguments.
"""
import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from hctsweep.config import load_config  # noqa: E402
from hctsweep.run import _build_rbc_periodic  # noqa: E402
from hctsweep.state import INTERIOR  # noqa: E402

from dt_convergence import COARSE, fixed_dt_overrides  # noqa: E402  (this script's directory)

if len(sys.argv) != 5 or sys.argv[1] not in ("coarse", "paper"):
    raise SystemExit(__doc__)

res, dt, N, K = sys.argv[1], float(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
ov = (COARSE if res == "coarse" else []) + ["numerics.cfl=1.0", "numerics.guard_cfl=1.5"]
cfg = load_config(overrides=ov + fixed_dt_overrides(dt, 12.5e-6))
sim, _ = _build_rbc_periodic(cfg, 0.49)
cap = {}
orig_div, orig_corr = sim._div, sim._correction


def div_wrap(nl, u, v, mask):
    d = orig_div(nl, u, v, mask)
    if "nl" not in cap:
        cap.update(nl=nl, u=u.copy(), v=v.copy(), mask=mask, div=d.copy())
    return d


def corr_wrap(nl, phi, mask, dt_):
    cu, cv = orig_corr(nl, phi, mask, dt_)
    if "cu" not in cap and "nl" in cap:
        cap.update(cu=cu.copy(), cv=cv.copy(), phi=phi.copy())
    return cu, cv


sim._div, sim._correction = div_wrap, corr_wrap
s = sim.state
for k in range(N):
    sim.step(*sim.choose_dt())
ratios, rms = [], []
for k in range(K):
    cap.clear()
    sim.step(*sim.choose_dt())
    fl = s.fluid.copy()
    if "cu" not in cap or cap["u"].shape[0] != s.n:
        continue
    mob = cap["mask"] & (s.zone == INTERIOR)  # (the particles the correction moves)
    u2, v2 = cap["u"].copy(), cap["v"].copy()
    u2[mob] += cap["cu"][mob]
    v2[mob] += cap["cv"][mob]
    d_after = orig_div(cap["nl"], u2, v2, cap["mask"])
    f = fl & mob
    ratios.append(np.linalg.norm(d_after[f]) / np.linalg.norm(cap["div"][f]))
    rms.append(float(np.sqrt(np.mean(cap["phi"][f] ** 2))))
print(f"{res} dt {dt:.3g}: after {N} steps (t = {s.t*1e3:.3f} ms), over {len(ratios)} steps: "
      f"||D(u*+c)||/||D u*|| mean {np.mean(ratios):.3f} (min {np.min(ratios):.3f}, max {np.max(ratios):.3f}); "
      f"rms increment {np.mean(rms):.4g} Pa")
