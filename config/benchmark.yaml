# Run time against error: the numerical variants of `snakemake --cores 2 benchmark`.
# Each variant is a set of config overrides on top of the workflow's config (validated like
# any config); every variant runs the RBC scene at every `hct` below plus its own plasma run
# ((Δp)0 with the same numerics, from the periodic plasma channel). The scene is
# workflow.rbc_scene: periodic (transit window) unless a variant sets channel (the paper's
# channel to t/T0 = 3, averaged over analysis.t_start..t_end). Errors of every summary
# metric are relative to the `reference` variant, the finest affordable one. Wall times come from Snakemake's benchmark
# files of the RBC runs. The membrane model is the same continuum model at every spacing:
# l0 = d0, N = 19 um / l0 nodes, k_l = 5e-8 * (l0 / 0.25 um) N m, k_b = 5e-10 * (0.25 um / l0) N m.
hct: [0.10, 0.30, 0.49]
reference: d0_0.18_fine
# the validation target's convergence table (each against `production`): spacing, dt, kernel radii, density relaxation time, tolerances
# RBC placements on the lattice per convergence variant and Hct (geometry.rbc_offset, in d0); the table averages over them
placements: [0.0, 0.25, 0.5, 0.75]
convergence: [d0_0.18, cfl_0.1, re_density_0.8, re_density_1.2, re_laplacian_0.8, re_laplacian_1.2, re_pressure_0.8, re_pressure_1.2, tau_x2, tau_x0.5, rtol_x0.01]
variants:
  production: {}  # the defaults: d0 = 0.25 um, implicit integrator, CFL 0.2, ppe_rtol 1e-6, visc_rtol 1e-8, density relaxation time 12.5 us
  d0_0.50:
    geometry.spacing: 5.0e-7
    membrane.n_particles: 38
    membrane.rest_length: 5.0e-7
    membrane.k_l: 1.0e-7
    membrane.k_b: 2.5e-10
  d0_0.50_channel:  # the paper's channel (t/T0 in [1, 3]) at d0 = 0.5 um: against d0_0.50, the scene's own difference
    workflow.rbc_scene: channel
    geometry.spacing: 5.0e-7
    membrane.n_particles: 38
    membrane.rest_length: 5.0e-7
    membrane.k_l: 1.0e-7
    membrane.k_b: 2.5e-10
  d0_0.35:
    geometry.spacing: 3.5e-7
    membrane.n_particles: 54
    membrane.rest_length: 3.5e-7
    membrane.k_l: 7.0e-8
    membrane.k_b: 3.5714e-10
  d0_0.18_fine:  # the reference: finer spacing, half the CFL number, tight tolerances
    geometry.spacing: 1.8e-7
    membrane.n_particles: 106
    membrane.rest_length: 1.8e-7
    membrane.k_l: 3.6e-8
    membrane.k_b: 6.9444e-10
    numerics.cfl: 0.1
    numerics.ppe_rtol: 1.0e-8
    numerics.visc_rtol: 1.0e-8
  cfl_0.1:
    numerics.cfl: 0.1
  # (larger CFL numbers are not stable at every Hct: 0.3 diverges at Hct 0.10, t/T0 = 0.18,
  # 0.4 trips the CFL guard at once; the stress target maps them)
  ppe_rtol_1e-4:
    numerics.ppe_rtol: 1.0e-4
  ppe_rtol_1e-8:
    numerics.ppe_rtol: 1.0e-8
  visc_rtol_1e-5:
    numerics.visc_rtol: 1.0e-5
  visc_rtol_1e-6:  # 30 % fewer coupled iterations
    numerics.visc_rtol: 1.0e-6
  amg_reuse_1:
    numerics.amg_reuse: 1
  amg_reuse_40:
    numerics.amg_reuse: 40
  density_velocity:  # the density term in the pressure and velocities (numerics.density_correction: velocity)
    numerics.density_correction: velocity
  relaxation_alpha_0.01:  # the fixed weight alpha = 0.01 (tau = dt/alpha ~ 250-300 us)
    mps.relaxation_time: 0.0
  relaxation_time_5us:  # a faster density relaxation than the default 12.5 us
    mps.relaxation_time: 5.0e-6
  softened_kl_0.1:  # a labelled approximation: k_l / 10
    membrane.k_l: 5.0e-9
  # the convergence variants (listed under `convergence` above): kernel radii x0.8 / x1.2,
  # density relaxation time x2 / x0.5, solver tolerances x0.01 (dt halved: cfl_0.1 above)
  re_density_0.8:
    mps.re_density: 2.2
  re_density_1.2:
    mps.re_density: 3.3
  re_laplacian_0.8:
    mps.re_laplacian: 2.48
  re_laplacian_1.2:
    mps.re_laplacian: 3.72
  re_pressure_0.8:
    mps.re_pressure: 1.68
  re_pressure_1.2:
    mps.re_pressure: 2.52
  tau_x2:
    mps.relaxation_time: 2.5e-5
  tau_x0.5:
    mps.relaxation_time: 6.25e-6
  rtol_x0.01:
    numerics.ppe_rtol: 1.0e-8
    numerics.visc_rtol: 1.0e-10
    numerics.density_rtol: 1.0e-8
  d0_0.18:  # the finer spacing alone (the continuum-equivalent membrane as in d0_0.18_fine)
    geometry.spacing: 1.8e-7
    membrane.n_particles: 106
    membrane.rest_length: 1.8e-7
    membrane.k_l: 3.6e-8
    membrane.k_b: 6.9444e-10
