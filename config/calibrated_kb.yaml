# hctsweep calibration overlay: use with --configfile (e.g. snakemake --cores 2 --configfile config/calibrated.yaml)
# made by: snakemake --cores 2 calibrate --configfile config/calibrate_kb.yaml
# commit fa551278b590, 2026-12-25 12:33 UTC
# objective: max |Δp/Δp0 / Pries - 1| at Hct 0.1, 0.2, 0.3, 0.4, 0.49, with ε̄_M ratio 0.63 ± 0.05 and ε̄_M > 0
# fitted: inner_viscosity_ratio=0.2016,k_b=8.069e-10 (stage finish, round 4)
# objective max |Δp/Δp0 / Pries(D, H_D) - 1| = 0.1315; per Hct 0.10: +4.5 %, 0.20: +9.1 %, 0.30: +13.2 %, 0.40: +12.3 %, 0.49: +8.9 %
# ε̄_M(0.49) / ε̄_M(0.1) = 0.668 (constraint 0.63 ± 0.05, judged on the finish stage's fit 0.681: NOT met); min ε̄_M = 0.0919
# 11 evaluations (finish: 11); wall time of their accepted runs 65.7 min (without the H_D search's earlier iterates)
# stages: finish ended at round 5: round limit (5) reached
# no evaluation of the finish stage (bounds {'fluid.inner_viscosity_ratio': (0.2, 10.0), 'membrane.k_b': (5e-11, 5e-09)}) meets the ε̄_M constraints; the closest fitted ratio is 0.681 at inner_viscosity_ratio=0.2016,k_b=8.069e-10; the overlay holds the least-violating point
# the ε̄_M ratio moves with the fitted parameters: each point is judged on the finish stage's weighted linear fit of it over 11 evaluations in log10 of the parameters (their own runs: 0.630 … 0.759)
fluid:
  inner_viscosity_ratio: 0.2016
membrane:
  k_b: 8.069e-10
