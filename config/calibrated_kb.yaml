# hctsweep calibration overlay: use with --configfile (e.g. snakemake --cores 2 --configfile config/calibrated.yaml)
# made by: snakemake --cores 2 calibrate --configfile config/calibrate_kb.yaml
# commit b4548684f82e, 2026-12-24 22:40 UTC
# objective: max |Δp/Δp0 / Pries - 1| at Hct 0.1, 0.2, 0.3, 0.4, 0.49, with ε̄_M ratio 0.63 ± 0.05 and ε̄_M > 0
# fitted: inner_viscosity_ratio=0.2,k_b=4.627e-10 (stage finish, round 2)
# objective max |Δp/Δp0 / Pries(D, H_D) - 1| = 0.0224; per Hct 0.10: +1.7 %, 0.20: +1.8 %, 0.30: +1.7 %, 0.40: +0.0 %, 0.49: -2.2 %
# ε̄_M(0.49) / ε̄_M(0.1) = 0.649 (constraint 0.63 ± 0.05: met); min ε̄_M = 0.1494
# 11 evaluations (finish: 11); wall time of their accepted runs 27.8 min (without the H_D search's earlier iterates)
# stages: finish ended at round 5: round limit (5) reached
fluid:
  inner_viscosity_ratio: 0.2
membrane:
  k_b: 4.627e-10
