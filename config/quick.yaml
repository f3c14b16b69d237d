# Quick configuration: exercises every rule of the workflow in a few minutes (CI regression).
#   snakemake --cores 2 --configfile config/quick.yaml
# Overlaid on config/config.yaml (only the keys below change). Coarse: d0 = l0 = 0.5 um with
# a 38-node membrane and the continuum-equivalent spring constants (same stretch modulus
# k_l/l0 and bending modulus k_b*l0/4 as the paper's 76-node model at l0 = 0.25 um), three
# hematocrits, a short window. Numbers from it are for regression, not for the paper.
geometry:
  spacing: 5.0e-7  # d0 [m]
membrane:
  n_particles: 38  # membrane particles per RBC [1]
  rest_length: 5.0e-7  # l0 = d0 [m]
  k_l: 1.0e-7  # 2 x the paper's k_l (same k_l/l0) [N m]
  k_b: 2.5e-10  # the paper's k_b / 2 (same k_b*l0) [N m]
shape:
  method: minimize  # L-BFGS route: same rest shape as Eq. 9, seconds instead of ~30 s
sweep:
  hct: [0.10, 0.30, 0.49]  # [1]
analysis:
  t_start: 0.5  # window = time only [T0]
  t_end: 1.0  # cap on the simulated time (the transit window ends at ~0.6 T0) [T0]
output:
  snapshot_interval: 0.5  # [T0]
