# hctsweep configuration: the paper's parameters (Tsubota, Wada & Yamaguchi 2006), SI units.
# Every key: meaning [unit]. Validated by workflow/schemas/config.schema.yaml (Snakemake) and by
# hctsweep.config (the CLI): unknown keys, wrong types and out-of-range values are errors.
# Threads and memory are not set here: they live in the rules and profiles/.

geometry:  # Channel between parallel plates (paper Sec. 2.2, Fig. 3).
  length: 9.0e-5  # channel length L (inlet to outlet) [m]
  gap: 9.0e-6  # distance D between the plates [m]
  spacing: 2.5e-7  # initial particle spacing d0 [m]
  wall_layers: 1  # wall particle layers that take part in the pressure solve [1]
  dummy_layers: 3  # dummy particle layers behind the wall (number density only) [1]
  rbc_carving: area  # RBC scenes: which lattice particles the membranes displace: area (nearest to a membrane, inside and outside separately, until the counts match the RBC and channel areas) or clearance (closer than rbc_clearance)
  rbc_clearance: 0.6  # RBC scenes, rbc_carving = clearance: removal distance from a membrane segment, in units of d0 [d0]
  rbc_packing_iterations: 100  # RBC scenes: smoothing iterations of the carved lattice near the membranes (0: none) [1]
  rbc_pitches: 1  # periodic RBC scene: number of RBC pitches d_RBC in the periodic channel (one RBC each; the channel is rbc_pitches * d_RBC long) [1]
  rbc_removal_fade: 4.5e-6  # channel scene: an RBC's stretch and bending springs fade out linearly over this distance before its foremost membrane particle reaches the removal line 5L/6, so that the spring force does not vanish at once when it is turned into plasma (the area term stays; its strain and bending guards are off while it fades); 0: off (the springs vanish at the line). The channel scene refuses a fade that reaches into the middle part (>= L/6) [m]
  rbc_arrangement: single-file  # periodic RBC scene: single-file (the paper: long axis across the flow, centroids on the centre line) or random (per RBC a random rotation and y/x offset that keep it one spacing from the plates and inside its pitch; geometry.seed)
  jitter: 0.0  # random initial displacement of the lattice fluid particles, uniform in +-jitter*d0 per coordinate (0: none; stress tests) [d0]
  seed: 0  # seed of the random arrangement and jitter [1]

fluid:  # Plasma and RBC inner fluid (Sec. 2.2).
  density: 1.0e+3  # density rho of plasma and inner fluid [kg m-3]
  viscosity: 1.0e-3  # dynamic viscosity mu of plasma [Pa s]
  inner_viscosity_ratio: 1.0  # inner-fluid viscosity / plasma viscosity (paper gives no value) [1]
  inlet_profile: poiseuille  # inlet velocity profile of the open channel: poiseuille (same flux, the developed flow; the default) or uniform (the paper's; runs with numerics.inlet_pressure and density_correction on auto: at d0 = 0.5 um, and at 0.25 um with numerics.cfl = 0.1 (at 0.2 the inlet corner stops it at t/T0 0.37), see README)
  inlet_velocity: 1.1e-2  # uniform inlet velocity u0 (also the mean velocity of the periodic scene) [m s-1]

membrane:  # RBC membrane spring network (Eqs. 1-4, Appendix).
  n_particles: 76  # membrane particles per RBC (Appendix: N = 76) [1]
  diameter: 6.0e-6  # diameter of the initial circle of the shape relaxation [m]
  rest_length: 2.5e-7  # rest length l0 of the stretch springs (Eq. 1) [m]
  k_l: 5.0e-8  # stretch/compression spring constant k_l (Eq. 1) [N m]
  k_b: 5.0e-10  # bending spring constant k_b (Eq. 2) [N m]
  k_area: 1.0e-5  # flow scenes: area penalty k_a/2 ((s - s_ref)/s_ref)**2 per RBC (Eq. 11 form, s_ref the initial area) -- not in the paper's Eq. 4; 0: off (the paper's model) [N m]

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
  grid: {}  # more sweep axes: 'section.key': [values, ...] (e.g. membrane.k_b: [2.5e-10, 5.0e-10]); every combination runs with every Hct under readable paths, and sweep.nc gains one dimension per key

analysis:  # Time window of the averages (Sec. 3) and measurement regions (DESIGN.md Sec. 2).
  t_start: 1.0  # start of the averaging window, in units of T0 = L/u0 [T0]
  t_end: 3.0  # end of the simulated time and of the averaging window, in units of T0 [T0]
  window: transit  # averaging window of the periodic RBC scene: transit (the RBC ages at which an RBC of the paper's open channel is inside its middle part, L/(3 u_RBC) to 2L/(3 u_RBC); the run stops just after it) or time (t/T0 in [t_start, t_end], the long-time state of the periodic channel)
  steady_window: 0.05  # steady-scene stop test: window over which Δp and flux means are compared, in units of T0 [T0]
  steady_tol: 2.0e-3  # steady when the means over the last two windows differ by less than this (relative) [1]
  slab_width: 2.0  # width of the slabs at x = L/3 and 2L/3 over which pressure is averaged, in units of d0 [d0]
  hd_tolerance: 5.0e-3  # periodic RBC scene: largest |H_D - requested H_D| of the box-hematocrit search [1]

mps:  # MPS operators (Koshizuka-Oka; Eqs. 5-6).
  re_density: 2.1  # kernel radius for number density and gradient, in units of d0 [d0]
  re_laplacian: 3.1  # kernel radius of the viscous Laplacian, in units of d0 (3.1: measured Poiseuille flux error 0.7 % at d0 = 0.25 um, 2.1: 1.6 %) [d0]
  re_pressure: 2.1  # kernel radius of the Laplacian of the pressure Poisson equation, in units of d0 [d0]
  relaxation: 0.01  # weight alpha of the number-density error in the mixed source term of the pressure Poisson equation (numerics.ppe_source = mixed); with numerics.density_correction = position only when relaxation_time = 0 [1]
  relaxation_time: 1.25e-5  # density_correction = position: relaxation time tau of the number-density error, alpha = min(1, dt/tau) at every step (0: the fixed alpha above); the velocity form (plasma runs under auto) uses relaxation [s]

numerics:  # Solver and time-step choices (named, so the benchmark can sweep them).
  ppe_solver: amg  # pressure Poisson solver: amg (pyamg Ruge-Stueben AMG as the preconditioner of CG), cg (Jacobi-CG), direct (sparse LU)
  ppe_source: mixed  # source term of the pressure Poisson equation: density (Koshizuka-Oka, (n* - n0)/n0) or mixed (velocity divergence plus alpha x density error)
  gradient: auto  # pressure gradient of Eq. 5: auto (corrected in the open channel without RBCs, min in every RBC scene and periodic ones; the default), corrected (renormalised by the inverse moment matrix, exact for linear fields; blows up with RBCs), difference (p_j - p_i) or min (p_j - min p, the usual stability variant)
  divergence: auto  # velocity divergence of the mixed PPE source: auto (corrected in the open channel or with the corrected gradient, plain otherwise), corrected (renormalised; removes the open channel's flow-rate swings with the min gradient) or plain
  pressure: incremental  # pressure of the projection: incremental (predictor with grad p^n, the PPE solves for the increment; the default) or full (Koshizuka-Oka: the PPE solves for p^{n+1}; dt-converged in eps and dp and the only form the explicit reference runs in, but with implicit springs the area term, not an inner pressure jump, holds the RBC: README, Numerics)
  pressure_passes: 1  # projections per step: with 2 the PPE is solved again (same matrix) for the divergence the first correction left, and the particles are corrected once more (PISO's second corrector; not within 12 d0 of the outlet). Experimental: in the open channel with RBCs it stops the start-up particle loss of one pass (paper resolution, Hct 0.49: 5 % lost with 1, 1-2 % with 2), but Δp falls by 15 % and the run stops on the displacement guard at the outlet at t/T0 2.0; see README [1]
  pass_rtol: 1.0e-2  # relative residual tolerance of the extra projection passes' pressure solves (pressure_passes > 1): at the paper's resolution, Hct 0.49, over the first 500 steps 1e-2 and 1e-6 give the same particle loss to 0.1 % and flow rates within their step-to-step scatter, with 18.9 instead of 27.2 PPE iterations a step [1]
  density_correction: auto  # where the density-error term of the mixed PPE source acts: auto (position in the periodic RBC scene and in the open plasma channel with the uniform inlet, velocity in the other plasma runs and in the open channel with RBCs; the default), position (a second solve with the same matrix: moves the particles only, kept out of p and u; dt-converged where velocity is not, README, Numerics) or velocity (in p, where it grows as 1/dt, and in the velocities; in effect the default until 2026-12-16)
  inlet_pressure: auto  # open channel: the pressure step at the inflow buffer: auto (neumann with the uniform inlet, continuation with the Poiseuille one), continuation (the buffer solved for like the walls, the interior pressure continued into it) or neumann (the buffer out of the solve: zero flux of the increment at x = 0)
  density_max_shift: 0.1  # density_correction = position: largest displacement of the density part per step; a larger one scales the whole correction down for that step (0: no limit) [d0]
  density_rtol: 1.0e-6  # density_correction = position: relative residual tolerance of the density part's solve [1]
  shift: 0.1  # particle shifting of the interior plasma and inner fluid: dr = -shift * C * d0^2 grad n / n0 per step, C = max|u| dt / d0, at most 0.2 d0 (0: off; keeps particles from pairing in shear) [1]
  ppe_rtol: 1.0e-6  # relative residual tolerance of the pressure solve (of the increment: 1e-6 and 1e-8 give the same Δp to 4 digits) [1]
  amg_kind: rs  # ppe_solver = amg: hierarchy of pyamg: rs (Ruge-Stueben, forward/backward Gauss-Seidel, coarsest level <= 100 unknowns; the default), rs-symmetric (pyamg's defaults: symmetric Gauss-Seidel, coarsest <= 10) or sa (smoothed aggregation)
  amg_reuse: 10  # steps an AMG hierarchy is reused before it is rebuilt [1]
  viscosity: implicit  # viscous term: explicit (paper) or implicit (SPD solve)
  visc_rtol: 1.0e-8  # relative residual tolerance of the implicit viscous (and coupled viscous-spring) solve (1e-6 takes 30 % fewer coupled iterations but trips the CFL guard in the coarse open channel at Hct 0.49, README) [1]
  cfl: 0.2  # Courant number: dt <= cfl * d0 / max|u| [1]
  dt_max: 1.0e-5  # upper bound on the time step [s]
  visc_safety: 0.5  # explicit viscosity limit: dt <= visc_safety * d0**2 / nu_max [1]
  integrator: implicit  # membrane springs (Eq. 7 external force): explicit (paper; dt limited by the springs) or implicit (backward-Euler springs folded into the implicit viscous solve; needs viscosity = implicit)
  initial_pressure: equilibrium  # RBC scenes: pressure at t = 0: zero, or equilibrium (solve lap p = rho div(F/m) once, the pressure jump that balances the membrane forces at rest)
  initial_pressure_iterations: 10  # initial_pressure = equilibrium: defect-correction passes of the pressure solve [1]
  membrane_correction: filtered  # implicit integrator: pressure-correction velocity of membrane particles: plain (as any fluid particle) or filtered (through (I + theta dt**2/m K)^-1, theta = membrane_filter_scale: the springs' resistance)
  membrane_filter_scale: 1.0e-3  # membrane_correction = filtered: scale theta of the stiffness in the filter, (I + theta dt**2/m K)^-1 (1: the backward-Euler step's own stiffness; smaller passes more of the pressure correction to the membrane's smooth modes while still damping its stretch zig-zag; 1e-3 chosen against the paper's scheme at the paper's resolution, README) [1]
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
  align_steps: auto  # shorten the last steps before an output time so that records fall on it: on, off (record at the first step past it) or auto (off in the channel scene, where the shortened steps bias the recorded state: flow rate 0.80 instead of 1.02 u0 D, dp 74 instead of 96 Pa at Hct 0.49, d0 0.5 um; on elsewhere)
  checkpoint_interval: 0.25  # interval of run checkpoints (with --checkpoint; --resume continues from the last), in units of T0 (0: none) [T0]

workflow:  # Choices of the Snakemake workflow (which scenes its rules run).
  plasma_scene: plasma-periodic  # scene of the plasma run: plasma-periodic (periodic, fixed flow rate; the validated default) or plasma (the paper's open channel, stable with the Poiseuille inlet profile; it resolves numerics.gradient = auto to corrected, so hctsweep summarize refuses it as (Δp)0 for the periodic RBC runs)
  rbc_scene: periodic  # scene of the RBC runs: periodic (RBCs in a periodic channel of geometry.rbc_pitches pitches, fixed flow rate; the fast path, agreeing with the channel at Hct 0.10 only: README) or channel (the paper's open channel with a new RBC every d_RBC/u0; config/channel.yaml)
