# Numerical-stability stress map: `snakemake --cores 2 stress` (or `hctsweep stress`).
# Every case is a short periodic RBC run (window, in T0, from rest) at `hct` with the
# workflow's config plus `base`, plus the case's own change; it is "stable" if no guard
# stops it within the window, else "diverged" with the time and the guard that caught it.
# Axes: `values` set the key; `factors` multiply the key's value in the resolved config.
window: 0.1
hct: 0.30
base: {}           # e.g. the quick config's coarse resolution to map faster
wall_limit: 600    # s per case; a case past it is recorded as "timeout" (never a hang)
axes:
  cfl:             # time-step multipliers (dt = cfl * d0 / max|u|; default 0.2)
    key: numerics.cfl
    values: [0.1, 0.2, 0.4, 0.7, 1.0]
    extra: {numerics.dt_max: 1.0e-4, numerics.guard_cfl: 2.0}   # the displacement guard above the largest cfl
  k_l:
    key: membrane.k_l
    factors: [0.1, 1, 10, 100]
  k_b:
    key: membrane.k_b
    factors: [0.1, 1, 10, 100]
  hct:             # up to the geometric limit ("max": the largest Hct the pitch holds), 2 pitches
    values: [0.10, 0.30, 0.49, 0.52, max]
    extra: {geometry.rbc_pitches: 2}
  jitter:          # random initial displacement of the fluid particles, in d0
    key: geometry.jitter
    values: [0.0, 0.1, 0.2, 0.3]
  arrangement:     # random (non-single-file) RBC arrangements, 3 pitches, one per seed
    key: geometry.seed
    values: [1, 2, 3]
    extra: {geometry.rbc_arrangement: random, geometry.rbc_pitches: 3}
    hct: 0.15
