# hctsweep calibration overlay: use with --configfile (e.g. snakemake --cores 2 --configfile config/calibrated.yaml)
# made by: snakemake --cores 2 calibrate
# commit c027803a41b1, 2026-12-25 10:46 UTC
# objective: max |Δp/Δp0 / Pries - 1| at Hct 0.1, 0.2, 0.3, 0.4, 0.49, with ε̄_M ratio 0.63 ± 0.05 and ε̄_M > 0
# fitted: inner_viscosity_ratio=0.2 (stage finish, round 1)
# objective max |Δp/Δp0 / Pries(D, H_D) - 1| = 0.0355; per Hct 0.10: +2.1 %, 0.20: +3.5 %, 0.30: +3.5 %, 0.40: +2.2 %, 0.49: -1.7 %
# ε̄_M(0.49) / ε̄_M(0.1) = 0.722 (constraint 0.63 ± 0.05, judged on the finish stage's mean 0.722: NOT met); min ε̄_M = 0.1353
# 9 evaluations (search: 6, finish: 3); wall time of their accepted runs 21.8 min (without the H_D search's earlier iterates)
# stages: search ended at round 3: converged: the surrogate's minimum is within tol = 0.01 decades of an evaluated point; finish ended at round 2: round limit (2) reached
# the ε̄_M ratio does not move with the fitted parameters beyond its standard errors (0.715 … 0.738 over the finish stage's 3 evaluations, weighted mean 0.722), so no point is nearer the band than another: the overlay holds the parachute-shaped point with the smallest objective; these parameters cannot meet the ratio constraint
fluid:
  inner_viscosity_ratio: 0.2
