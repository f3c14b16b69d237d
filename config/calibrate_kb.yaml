# Two-parameter calibration, the inner viscosity and the bending constant, started from the
# one-parameter fit of config/calibrated.yaml (docs/calibration.md#current-result says how
# config/calibrated_kb.yaml was made):
#   snakemake --cores 2 calibrate --configfile config/calibrate_kb.yaml
fluid:
  inner_viscosity_ratio: 0.2  # start of the fit: the one-parameter fit with the defaults of config/config.yaml [1]
calibration:
  parameters: {fluid.inner_viscosity_ratio: [0.2, 10.0], membrane.k_b: [5.0e-11, 5.0e-9]}  # fitted keys and bounds (k_b x 0.1 ... 10 of the paper's) [1], [N m]
  coarse_spacing: 0.0  # no search stage: at low inner viscosity the coarse spacing disagrees with the paper's [m]
  finish_rounds: 5  # proposal rounds at the paper's resolution [1]
