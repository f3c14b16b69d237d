# hctsweep configuration: the paper's parameters (Tsubota, Wada & Yamaguchi 2006), SI units.
# Every key: meaning [unit]. Validated by workflow/schemas/config.schema.yaml (Snakemake) and by
# hctsweep.config (the CLI): unknown keys, wrong types and out-of-range values are errors.
# Threads and memory are not set here: they live in the rules and profiles/.

geometry:  # Channel between parallel plates (paper Sec. 2.2, Fig. 3).
  length: 9.0e-5  # channel length L (the paper's inlet to outlet; the period of the plasma and channel scenes) [m]
  gap: 9.0e-6  # distance D between the plates [m]
  spacing: 2.5e-7  # initial particle spacing d0 [m]
  wall_layers: 1  # wall particle layers that take part in the pressure solve [1]
  dummy_layers: 3  # dummy particle layers behind the wall (number density only) [1]
  rbc_packing_iterations: 100  # RBC scenes: smoothing iterations of the carved lattice near the membranes (0: none) [1]
  rbc_pitches: 1  # periodic RBC scene: fewest RBC pitches d_RBC in the periodic box (one RBC each) [1]
  rbc_box_length: 1.5  # periodic RBC scene: shortest box; it holds the fewest whole pitches (at least rbc_pitches) that reach this length; docs/decisions.md#box-length [D]
  rbc_removal_fade: 4.5e-6  # channel scene: distance before the removal line 5L/6 over which a leaving RBC's stretch and bending springs fade out linearly (0: off; must not reach into the middle part); docs/decisions.md#rbc-removal-fade [m]
  rbc_arrangement: single-file  # periodic RBC scene: single-file (the paper: long axis across the flow, on the centre line) or random (random rotation and offset per RBC, geometry.seed)
  rbc_offset: 0.0  # periodic RBC scene: shift of every RBC along x relative to the particle lattice (placement studies); docs/decisions.md#lattice-placement [d0]
  jitter: 0.0  # random initial displacement of the lattice fluid particles, uniform in +-jitter*d0 per coordinate (0: none; stress tests) [d0]
  seed: 0  # seed of the random arrangement and jitter [1]

fluid:  # Plasma and RBC inner fluid (Sec. 2.2).
  density: 1.0e+3  # density rho of plasma and inner fluid [kg m-3]
  viscosity: 1.0e-3  # dynamic viscosity mu of plasma [Pa s]
  inner_viscosity_ratio: 1.0  # inner-fluid viscosity / plasma viscosity (paper gives no value) [1]
  inlet_velocity: 1.1e-2  # mean velocity u0 of the flow (the paper's uniform inlet velocity); every scene is driven at the flow rate u0 D [m s-1]

membrane:  # RBC membrane spring network (Eqs. 1-4, Appendix).
  n_particles: 76  # membrane particles per RBC (Appendix: N = 76) [1]
  diameter: 6.0e-6  # diameter of the initial circle of the shape relaxation [m]
  rest_length: 2.5e-7  # rest length l0 of the stretch springs (Eq. 1) [m]
  k_l: 5.0e-8  # stretch/compression spring constant k_l (Eq. 1) [N m]
  k_b: 5.0e-10  # bending spring constant k_b (Eq. 2) [N m]
  k_area: 1.0e-5  # flow scenes: area penalty k_a/2 ((s - s_ref)/s_ref)**2 per RBC, s_ref the initial area; not in the paper (0: off); docs/decisions.md#k-area [N m]

shape:  # Relaxation of the swollen circle to the biconcave rest shape (Appendix, Eqs. 9-11).
  method: dynamics  # dynamics: damped motion Eq. 9 (paper); minimize: L-BFGS on E + Gamma_s (same equilibrium, faster)
  mass: 2.0e-13  # representative mass m of Eq. 9 (2.0e-4 ug) [kg]
  damping: 1.0e-2  # viscosity gamma of Eq. 9 [N s m-1]
  k_s: 1.0e-5  # area penalty constant k_s (Eq. 11) [N m]
  area_ratio: 0.7  # reference area s0 / area of the initial circle [1]
  dt: 0.0  # time step of Eq. 9; 0 picks 0.8 x the stability limit 2 gamma / (4 (k_l + k_b) / l0**2) [s]
  force_tol: 1.0e-6  # converged when max_i |F_i| < force_tol * k_b / l0 (the bending force scale; 2e-9 N at the paper's constants) [1]
  max_steps: 50000000  # step limit of the Eq. 9 integration (error if reached) [1]
  seed_perturbation: 0.001  # relative amplitude of the n=2 mode added to the circle to break its symmetry [1]

sweep:  # The hematocrit sweep (Sec. 2.2).
  hct: [0.10, 0.20, 0.30, 0.40, 0.49]  # discharge hematocrits H_D (RBC area flux / total flux), 0 < H_D < 1 [1]
  grid: {}  # more sweep axes: 'section.key': [values, ...]; every combination runs with every Hct, and sweep.nc gains one dimension per key

analysis:  # Time window of the averages (Sec. 3) and measurement regions (docs/method.md#middle-part).
  t_start: 1.0  # start of the averaging window, in units of T0 = L/u0 [T0]
  t_end: 3.0  # end of the simulated time and of the averaging window, in units of T0 [T0]
  window: transit  # averaging window of the periodic RBC scene: transit (the RBC ages of the paper's middle part; the run stops after it) or time (t/T0 in [t_start, t_end]); docs/method.md#averaging-window
  steady_window: 0.05  # steady-scene stop test: window over which Δp and flux means are compared, in units of T0 [T0]
  steady_tol: 2.0e-3  # steady when the means over the last two windows differ by less than this (relative) [1]
  slab_width: 2.0  # width of the slabs at x = L/3 and 2L/3 over which pressure is averaged, in units of d0 [d0]
  hd_tolerance: 5.0e-3  # periodic RBC scene: largest |H_D - requested H_D| of the box-hematocrit search [1]

mps:  # MPS operators (Koshizuka-Oka; Eqs. 5-6).
  re_density: 2.75  # kernel radius for number density, gradient and divergence, in units of d0; docs/decisions.md#re-density [d0]
  re_laplacian: 3.1  # kernel radius of the viscous Laplacian, in units of d0; docs/decisions.md#re-laplacian [d0]
  re_pressure: 2.1  # kernel radius of the Laplacian of the pressure Poisson equation, in units of d0 [d0]
  relaxation: 0.01  # weight alpha of the number-density error in the mixed PPE source (velocity form; position form only with mps.relaxation_time = 0) [1]
  relaxation_time: 1.25e-5  # density_correction = position: relaxation time tau of the number-density error, alpha = min(1, dt/tau) (0: the fixed mps.relaxation); docs/decisions.md#relaxation-time [s]

numerics:  # Solver and time-step choices (named, so the benchmark can sweep them).
  ppe_solver: amg  # pressure Poisson solver: amg (pyamg Ruge-Stueben AMG as the preconditioner of CG), cg (Jacobi-CG), direct (sparse LU)
  gradient: min  # pressure gradient (Eq. 5): min (its minimum-pressure variant), difference (as printed) or corrected (renormalised; with divergence = corrected); docs/decisions.md#one-scheme
  divergence: plain  # velocity divergence of the mixed PPE source: plain or corrected (renormalised, with gradient = corrected)
  pressure: incremental  # projection: incremental (the PPE solves for the increment of p) or full (Koshizuka-Oka: for p^{n+1}); docs/decisions.md#pressure
  density_correction: position  # where the PPE's density-error term acts: position (moves particles only) or velocity (in the pressure and the velocities); docs/decisions.md#density-correction
  density_max_shift: 0.1  # density_correction = position: largest displacement of the density part per step; a larger one scales the part down (0: no limit) [d0]
  density_rtol: 1.0e-6  # density_correction = position: relative residual tolerance of the density part's solve [1]
  shift: 0.1  # particle shifting: dr = -shift * C * d0^2 grad n / n0 per step, C = max|u| dt / d0, at most 0.2 d0 (0: off); docs/method.md#particle-shifting [1]
  ppe_rtol: 1.0e-6  # relative residual tolerance of the pressure solve; docs/decisions.md#ppe-rtol [1]
  amg_kind: rs  # ppe_solver = amg: pyamg hierarchy: rs (Ruge-Stueben, forward/backward Gauss-Seidel), rs-symmetric (pyamg's defaults) or sa (smoothed aggregation); docs/decisions.md#amg
  amg_reuse: 10  # steps an AMG hierarchy is reused before it is rebuilt; docs/decisions.md#amg-reuse [1]
  viscosity: implicit  # viscous term: explicit (paper) or implicit (SPD solve)
  visc_rtol: 1.0e-8  # relative residual tolerance of the implicit viscous (coupled viscous-spring) solve; docs/decisions.md#visc-rtol [1]
  cfl: 0.2  # Courant number: dt <= cfl * d0 / max|u|; docs/decisions.md#cfl [1]
  dt_max: 1.0e-5  # upper bound on the time step [s]
  visc_safety: 0.5  # explicit viscosity limit: dt <= visc_safety * d0**2 / nu_max [1]
  integrator: implicit  # membrane springs: explicit (the paper; dt limited by the springs) or implicit (backward Euler in the viscous solve; needs viscosity = implicit); docs/method.md#rbc-coupling
  initial_pressure: equilibrium  # RBC scenes: pressure at t = 0: zero or equilibrium (the jump that balances the membrane forces at rest); docs/decisions.md#initial-pressure
  initial_pressure_iterations: 10  # initial_pressure = equilibrium: defect-correction passes of the pressure solve [1]
  spring_safety: 0.5  # explicit springs: dt <= spring_safety * l0 * sqrt(m / (k_l + k_b)), m = rho d0**2 (the symplectic-Euler bound of the zig-zag mode) [1]
  guard_strain: 0.2  # guard: stop when a membrane segment's strain |l/l0 - 1| exceeds this [1]
  guard_bend_angle: 1.5  # guard: stop when a membrane turning angle |theta| exceeds this [rad]
  guard_area_drift: 0.05  # guard: stop when an RBC's area drifts from its initial value by more than this (relative) [1]
  guard_cfl: 0.5  # guard: stop when a fluid particle moved more than this many d0 in one step (|u^{n+1}| dt; must exceed cfl, which bounds |u^n| dt) [d0]
  guard_dt_min: 1.0e-10  # guard: stop when the chosen time step falls below this (a velocity blow-up shrinking the CFL step; keeps a diverging run from crawling on) [s]

output:  # What a run writes, and how often.
  output_interval: 0.01  # interval of the time series written to the run dataset, in units of T0 [T0]
  snapshot_interval: 0.5  # interval of full particle snapshots, in units of T0 (0: none) [T0]
  log_interval: 10.0  # wall-clock seconds between progress lines in the log [s]
  align_steps: "on"  # shorten the last step before an output time to land on it: on or off (record at the first step past it)
  checkpoint_interval: 0.25  # interval of run checkpoints (with --checkpoint; --resume continues from the last), in units of T0 (0: none) [T0]

workflow:  # Choices of the Snakemake workflow (which scenes its rules run).
  rbc_scene: periodic  # scene of the RBC runs: periodic (the fast path) or channel (the paper's channel, RBCs entering and leaving, config/channel.yaml); docs/decisions.md#rbc-scene
  calibration_overlay: config/calibrated.yaml  # calibration overlay whose values the default target also runs, as a second labelled sweep, without a sweep.grid ('': none)

calibration:  # Fit of the RBC parameters the paper does not print to the Pries formula (snakemake --cores 2 calibrate; docs/calibration.md).
  parameters: {fluid.inner_viscosity_ratio: [0.2, 10.0]}  # fitted keys 'section.key': [lower, upper] (one or two fluid/membrane keys; searched in log space from the value above)
  hct: [0.10, 0.20, 0.30, 0.40, 0.49]  # discharge hematocrits of the objective max |Δp/Δp0 / Pries(D, H_D) - 1| [1]
  eps_ratio: 0.63  # constraint: ε̄_M at the largest over ε̄_M at the smallest calibration Hct [1]
  eps_ratio_tol: 0.05  # constraint: allowed |ε̄_M ratio - eps_ratio| [1]
  coarse_spacing: 3.5e-7  # spacing of the search stage, membrane rescaled continuum-equivalently (0: no search stage) [m]
  search_rounds: 6  # largest number of proposal rounds of the search stage [1]
  finish_rounds: 2  # largest number of proposal rounds at the config's resolution [1]
  points_per_round: 2  # evaluations proposed per round after the first (run side by side) [1]
  tol: 0.01  # a stage ends when its surrogate's best point is within tol of an evaluated one [log10 units]
  predict_hct: [0.15, 0.25, 0.35, 0.45]  # predict target: discharge hematocrits at the config's gap with the calibrated values, not fitted [1]
  predict_gaps: [8.75e-6, 12.0e-6]  # predict target: other plate gaps D, each at the calibration hematocrits with the calibrated values [m]
