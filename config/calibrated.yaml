# hctsweep calibration overlay: use with --configfile (e.g. snakemake --cores 2 --configfile config/calibrated.yaml)
# made by: snakemake --cores 2 calibrate
# commit cb939f542dea, 2026-12-22 15:53 UTC
# objective: max |Δp/Δp0 / Pries - 1| at Hct 0.1, 0.2, 0.3, 0.4, 0.49, with ε̄_M ratio 0.63 ± 0.05 and ε̄_M > 0
# fitted: inner_viscosity_ratio=0.2203 (stage finish, round 0)
# objective max |Δp/Δp0 / Pries(D, H_D) - 1| = 0.0284; per Hct 0.10: +2.0 %, 0.20: +2.8 %, 0.30: +2.3 %, 0.40: +0.8 %, 0.49: +0.3 %
# ε̄_M(0.49) / ε̄_M(0.1) = 0.660 (constraint 0.63 ± 0.05: met); min ε̄_M = 0.1405
# 10 evaluations (search: 6, finish: 4); wall time of their accepted runs 16.5 min (without the H_D search's earlier iterates)
# stages: search ended at round 3: converged: the surrogate's minimum is within tol = 0.01 decades of an evaluated point; finish ended at round 2: round limit (2) reached
fluid:
  inner_viscosity_ratio: 0.2203
