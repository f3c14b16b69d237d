"""Typed, frozen, strict configuration.

Every parameter of the model lives here once: its default, its SI unit, its meaning and
the range it may take. ``config/config.yaml`` (the paper's values, with a comment on every
key) and ``workflow/schemas/config.schema.yaml`` (JSON Schema, used by Snakemake's
``validate``) are written against these definitions; the schema file is generated from
them (``hctsweep schema``) and a test keeps it in sync.

Units are SI throughout.  The model is two-dimensional with unit depth (1 m), so an
"energy" such as k_l or k_b is in N·m (J per metre of depth, as the paper writes it), a
force in N, an area in m², and a particle mass ``rho * d0**2`` is in kg per metre of depth,
treated as kg.

A user error (unknown key, wrong type, non-finite or out-of-range value) raises
:class:`ConfigError` with a one-line message naming the key and what is allowed; the CLI
turns it into that line on stderr and exit status 2.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass, field, fields
from typing import Any, Mapping

import yaml

from .errors import UserError

__all__ = [
    "ConfigError",
    "Config",
    "load_config",
    "config_from_dict",
    "json_schema",
    "apply_overrides",
]


class ConfigError(UserError, ValueError):
    """A configuration value a user supplied is not allowed (one-line message)."""


def param(default, unit: str, doc: str, *, gt=None, ge=None, lt=None, le=None,
          choices=None, min_items: int | None = None, grid: bool = False, bounds: bool = False):
    """A config field: default, unit, one-line meaning and allowed range.

    ``grid``: a mapping ``"section.key" -> list of values`` (the sweep grid), stored as a
    tuple of ``(key, values)`` pairs so that the config stays hashable.
    ``bounds``: a mapping ``"section.key" -> [lower, upper]`` (the fitted parameters of the
    calibration), stored as a tuple of ``(key, (lower, upper))`` pairs.
    """
    meta = dict(unit=unit, doc=doc, gt=gt, ge=ge, lt=lt, le=le, choices=choices,
                min_items=min_items, grid=grid, bounds=bounds)
    if grid:
        return field(default_factory=tuple, metadata=meta)
    if bounds:
        return field(default_factory=lambda d=tuple(default): d, metadata=meta)
    if isinstance(default, (list, tuple)):
        return field(default_factory=lambda d=tuple(default): d, metadata=meta)
    return field(default=default, metadata=meta)


# --------------------------------------------------------------------------- sections
@dataclass(frozen=True)
class Geometry:
    """Channel between parallel plates (paper Sec. 2.2, Fig. 3)."""

    length: float = param(90.0e-6, "m", "channel length L (the paper's inlet to outlet; the period of the plasma and channel scenes)", gt=0.0)
    gap: float = param(9.0e-6, "m", "distance D between the plates", gt=0.0)
    spacing: float = param(0.25e-6, "m", "initial particle spacing d0", gt=0.0)
    wall_layers: int = param(1, "1", "wall particle layers that take part in the pressure solve", ge=1, le=3)
    dummy_layers: int = param(3, "1", "dummy particle layers behind the wall (number density only)", ge=1, le=6)
    rbc_packing_iterations: int = param(100, "1", "RBC scenes: smoothing iterations of the carved lattice near the membranes (0: none)", ge=0)
    rbc_pitches: int = param(1, "1", "periodic RBC scene: fewest RBC pitches d_RBC in the periodic box (one RBC each)", ge=1, le=64)
    rbc_box_length: float = param(1.5, "D", "periodic RBC scene: shortest box; it holds the fewest whole pitches (at least rbc_pitches) that reach this length; docs/decisions.md#box-length", ge=0.0, le=20.0)
    rbc_removal_fade: float = param(4.5e-6, "m", "channel scene: distance before the removal line 5L/6 over which a leaving RBC's stretch and bending springs fade out linearly (0: off; must not reach into the middle part); docs/decisions.md#rbc-removal-fade", ge=0.0)
    rbc_arrangement: str = param("single-file", "", "periodic RBC scene: single-file (the paper: long axis across the flow, on the centre line) or random (random rotation and offset per RBC, geometry.seed)",
                                 choices=("single-file", "random"))
    rbc_offset: float = param(0.0, "d0", "periodic RBC scene: shift of every RBC along x relative to the particle lattice (placement studies); docs/decisions.md#lattice-placement", ge=0.0, le=1.0)
    jitter: float = param(0.0, "d0", "random initial displacement of the lattice fluid particles, uniform in +-jitter*d0 per coordinate (0: none; stress tests)", ge=0.0, le=0.45)
    seed: int = param(0, "1", "seed of the random arrangement and jitter", ge=0)


@dataclass(frozen=True)
class Fluid:
    """Plasma and RBC inner fluid (Sec. 2.2)."""

    density: float = param(1.0e3, "kg m-3", "density rho of plasma and inner fluid", gt=0.0)
    viscosity: float = param(1.0e-3, "Pa s", "dynamic viscosity mu of plasma", gt=0.0)
    inner_viscosity_ratio: float = param(1.0, "1", "inner-fluid viscosity / plasma viscosity (paper gives no value)", gt=0.0)
    inlet_velocity: float = param(1.1e-2, "m s-1", "mean velocity u0 of the flow (the paper's uniform inlet velocity); every scene is driven at the flow rate u0 D", gt=0.0)


@dataclass(frozen=True)
class Membrane:
    """RBC membrane spring network (Eqs. 1-4, Appendix)."""

    n_particles: int = param(76, "1", "membrane particles per RBC (Appendix: N = 76)", ge=8)
    diameter: float = param(6.0e-6, "m", "diameter of the initial circle of the shape relaxation", gt=0.0)
    rest_length: float = param(0.25e-6, "m", "rest length l0 of the stretch springs (Eq. 1)", gt=0.0)
    k_l: float = param(5.0e-8, "N m", "stretch/compression spring constant k_l (Eq. 1)", gt=0.0)
    k_b: float = param(5.0e-10, "N m", "bending spring constant k_b (Eq. 2)", gt=0.0)
    k_area: float = param(1.0e-5, "N m", "flow scenes: area penalty k_a/2 ((s - s_ref)/s_ref)**2 per RBC, s_ref the initial area; not in the paper (0: off); docs/decisions.md#k-area", ge=0.0)


@dataclass(frozen=True)
class Shape:
    """Relaxation of the swollen circle to the biconcave rest shape (Appendix, Eqs. 9-11)."""

    method: str = param("dynamics", "", "dynamics: damped motion Eq. 9 (paper); minimize: L-BFGS on E + Gamma_s (same equilibrium, faster)",
                        choices=("dynamics", "minimize"))
    mass: float = param(2.0e-13, "kg", "representative mass m of Eq. 9 (2.0e-4 ug)", gt=0.0)
    damping: float = param(1.0e-2, "N s m-1", "viscosity gamma of Eq. 9", gt=0.0)
    k_s: float = param(1.0e-5, "N m", "area penalty constant k_s (Eq. 11)", gt=0.0)
    area_ratio: float = param(0.70, "1", "reference area s0 / area of the initial circle", gt=0.0, le=1.0)
    dt: float = param(0.0, "s", "time step of Eq. 9; 0 picks 0.8 x the stability limit 2 gamma / (4 (k_l + k_b) / l0**2)", ge=0.0)
    force_tol: float = param(1.0e-6, "1", "converged when max_i |F_i| < force_tol * k_b / l0 (the bending force scale; 2e-9 N at the paper's constants)", gt=0.0, lt=1.0)
    max_steps: int = param(50_000_000, "1", "step limit of the Eq. 9 integration (error if reached)", ge=1)
    seed_perturbation: float = param(1.0e-3, "1", "relative amplitude of the n=2 mode added to the circle to break its symmetry", ge=0.0, lt=0.1)


@dataclass(frozen=True)
class Sweep:
    """The hematocrit sweep (Sec. 2.2)."""

    hct: tuple = param((0.10, 0.20, 0.30, 0.40, 0.49), "1",
                       "discharge hematocrits H_D of the sweep (docs/method.md#hematocrit)", gt=0.0, lt=1.0, min_items=1)
    grid: tuple = param(None, "", "more sweep axes: 'section.key': [values, ...]; every combination runs with every Hct, and sweep.nc gains one dimension per key",
                        grid=True)


@dataclass(frozen=True)
class Analysis:
    """Time window of the averages (Sec. 3) and measurement regions (docs/method.md#middle-part)."""

    t_start: float = param(1.0, "T0", "start of the averaging window, in units of T0 = L/u0", ge=0.0)
    t_end: float = param(3.0, "T0", "end of the simulated time and of the averaging window, in units of T0", gt=0.0)
    window: str = param("transit", "", "averaging window of the periodic RBC scene: transit (the RBC ages of the paper's middle part; the run stops after it) or time (t/T0 in [t_start, t_end]); docs/method.md#averaging-window",
                        choices=("transit", "time"))
    steady_window: float = param(0.05, "T0", "steady-scene stop test: window over which Δp and flux means are compared, in units of T0", gt=0.0)
    steady_tol: float = param(2.0e-3, "1", "steady when the means over the last two windows differ by less than this (relative)", gt=0.0, lt=1.0)
    slab_width: float = param(2.0, "d0", "width of the slabs at x = L/3 and 2L/3 over which pressure is averaged, in units of d0", gt=0.0)
    hd_tolerance: float = param(5.0e-3, "1", "periodic RBC scene: largest |H_D - requested H_D| of the box-hematocrit search (docs/method.md#hematocrit)", gt=0.0, lt=0.1)


@dataclass(frozen=True)
class MPS:
    """MPS operators (Koshizuka-Oka; Eqs. 5-6)."""

    re_density: float = param(2.75, "d0", "kernel radius for number density, gradient and divergence, in units of d0", gt=1.0, le=5.0)
    re_laplacian: float = param(3.1, "d0", "kernel radius of the viscous Laplacian, in units of d0", gt=1.0, le=5.0)
    re_pressure: float = param(2.1, "d0", "kernel radius of the Laplacian of the pressure Poisson equation, in units of d0", gt=1.0, le=5.0)
    relaxation: float = param(0.01, "1", "weight alpha of the number-density error in the mixed PPE source (velocity form; position form only with mps.relaxation_time = 0)", ge=0.0, le=1.0)
    relaxation_time: float = param(1.25e-5, "s", "density_correction = position: relaxation time tau of the number-density error, alpha = min(1, dt/tau) (0: the fixed mps.relaxation); docs/decisions.md#relaxation-time", ge=0.0)


@dataclass(frozen=True)
class Numerics:
    """Solver and time-step choices (named, so the benchmark can sweep them)."""

    ppe_solver: str = param("amg", "", "pressure Poisson solver: amg (pyamg Ruge-Stueben AMG as the preconditioner of CG), cg (Jacobi-CG), direct (sparse LU)",
                            choices=("amg", "cg", "direct"))
    gradient: str = param("min", "", "pressure gradient (Eq. 5): min (its minimum-pressure variant), difference (as printed) or corrected (renormalised; with divergence = corrected); docs/decisions.md#one-scheme",
                          choices=("corrected", "difference", "min"))
    divergence: str = param("plain", "", "velocity divergence of the mixed PPE source: plain or corrected (renormalised, with gradient = corrected)",
                            choices=("corrected", "plain"))
    pressure: str = param("incremental", "", "projection: incremental (the PPE solves for the increment of p) or full (Koshizuka-Oka: for p^{n+1}); docs/decisions.md#pressure",
                          choices=("incremental", "full"))
    density_correction: str = param("position", "", "where the PPE's density-error term acts: position (moves particles only) or velocity (in the pressure and the velocities); docs/decisions.md#density-correction",
                                    choices=("position", "velocity"))
    density_max_shift: float = param(0.1, "d0", "density_correction = position: largest displacement of the density part per step; a larger one scales the part down (0: no limit)", ge=0.0)
    density_rtol: float = param(1.0e-6, "1", "density_correction = position: relative residual tolerance of the density part's solve", gt=0.0, lt=1.0)
    shift: float = param(0.1, "1", "particle shifting: dr = -shift * C * d0^2 grad n / n0 per step, C = max|u| dt / d0, at most 0.2 d0 (0: off); docs/method.md#particle-shifting", ge=0.0, le=2.0)
    ppe_rtol: float = param(1.0e-6, "1", "relative residual tolerance of the pressure solve (of the increment: 1e-6 and 1e-8 give the same Δp to 4 digits)", gt=0.0, lt=1.0)
    amg_kind: str = param("rs", "", "ppe_solver = amg: pyamg hierarchy: rs (Ruge-Stueben, forward/backward Gauss-Seidel), rs-symmetric (pyamg's defaults) or sa (smoothed aggregation); docs/decisions.md#amg",
                          choices=("rs", "rs-symmetric", "sa"))
    amg_reuse: int = param(10, "1", "steps an AMG hierarchy is reused before it is rebuilt", ge=1)
    viscosity: str = param("implicit", "", "viscous term: explicit (paper) or implicit (SPD solve)", choices=("explicit", "implicit"))
    visc_rtol: float = param(1.0e-8, "1", "relative residual tolerance of the implicit viscous (coupled viscous-spring) solve; docs/decisions.md#visc-rtol", gt=0.0, lt=1.0)
    cfl: float = param(0.2, "1", "Courant number: dt <= cfl * d0 / max|u|", gt=0.0, le=1.0)
    dt_max: float = param(1.0e-5, "s", "upper bound on the time step", gt=0.0)
    visc_safety: float = param(0.5, "1", "explicit viscosity limit: dt <= visc_safety * d0**2 / nu_max", gt=0.0, le=1.0)
    integrator: str = param("implicit", "", "membrane springs: explicit (the paper; dt limited by the springs) or implicit (backward Euler in the viscous solve; needs viscosity = implicit); docs/method.md#rbc-coupling",
                            choices=("explicit", "implicit"))
    initial_pressure: str = param("equilibrium", "", "RBC scenes: pressure at t = 0: zero or equilibrium (the jump that balances the membrane forces at rest); docs/decisions.md#initial-pressure",
                                  choices=("zero", "equilibrium"))
    initial_pressure_iterations: int = param(10, "1", "initial_pressure = equilibrium: defect-correction passes of the pressure solve", ge=1)
    spring_safety: float = param(0.5, "1", "explicit springs: dt <= spring_safety * l0 * sqrt(m / (k_l + k_b)), m = rho d0**2 (the symplectic-Euler bound of the zig-zag mode)", gt=0.0, le=1.0)
    guard_strain: float = param(0.2, "1", "guard: stop when a membrane segment's strain |l/l0 - 1| exceeds this", gt=0.0)
    guard_bend_angle: float = param(1.5, "rad", "guard: stop when a membrane turning angle |theta| exceeds this", gt=0.0, lt=3.14159)
    guard_area_drift: float = param(0.05, "1", "guard: stop when an RBC's area drifts from its initial value by more than this (relative)", gt=0.0, lt=1.0)
    guard_cfl: float = param(0.5, "d0", "guard: stop when a fluid particle moved more than this many d0 in one step (|u^{n+1}| dt; must exceed cfl, which bounds |u^n| dt)", gt=0.0, le=2.0)
    guard_dt_min: float = param(1.0e-10, "s", "guard: stop when the chosen time step falls below this (a velocity blow-up shrinking the CFL step; keeps a diverging run from crawling on)", gt=0.0)


@dataclass(frozen=True)
class Output:
    """What a run writes, and how often."""

    output_interval: float = param(0.01, "T0", "interval of the time series written to the run dataset, in units of T0", gt=0.0)
    snapshot_interval: float = param(0.5, "T0", "interval of full particle snapshots, in units of T0 (0: none)", ge=0.0)
    log_interval: float = param(10.0, "s", "wall-clock seconds between progress lines in the log", gt=0.0)
    align_steps: str = param("on", "", "shorten the last step before an output time to land on it: on or off (record at the first step past it)",
                             choices=("on", "off"))
    checkpoint_interval: float = param(0.25, "T0", "interval of run checkpoints (with --checkpoint; --resume continues from the last), in units of T0 (0: none)", ge=0.0)


@dataclass(frozen=True)
class Workflow:
    """Choices of the Snakemake workflow (which scenes its rules run)."""

    rbc_scene: str = param("periodic", "", "scene of the RBC runs: periodic (the fast path) or channel (the paper's channel, RBCs entering and leaving, config/channel.yaml); docs/decisions.md#rbc-scene",
                           choices=("periodic", "channel"))
    calibration_overlay: str = param("config/calibrated.yaml", "", "calibration overlay (hctsweep calibrate's calibrated.yaml) whose values the default target runs as a second, labelled sweep beside the printed constants, without a sweep.grid ('': none)")


@dataclass(frozen=True)
class Calibration:
    """Fit of the RBC parameters the paper does not print to the in-vitro formula (hctsweep calibrate; docs/calibration.md)."""

    parameters: tuple = param((("fluid.inner_viscosity_ratio", (0.2, 10.0)),), "",
                              "fitted keys 'section.key': [lower, upper] (fluid and membrane keys, one or two; searched in log space from the config's value)",
                              bounds=True)
    hct: tuple = param((0.10, 0.20, 0.30, 0.40, 0.49), "1",
                       "discharge hematocrits of the objective, the largest |Δp/Δp0 / Pries(D, H_D) - 1|", gt=0.0, lt=1.0, min_items=1)
    eps_ratio: float = param(0.63, "1", "constraint: ε̄_M at the largest over ε̄_M at the smallest calibration Hct (the paper: 0.63)", gt=0.0)
    eps_ratio_tol: float = param(0.05, "1", "constraint: allowed |ε̄_M ratio - eps_ratio|", ge=0.0)
    coarse_spacing: float = param(3.5e-7, "m", "spacing of the search stage, membrane rescaled continuum-equivalently (0: no search stage, only the config's resolution)", ge=0.0)
    search_rounds: int = param(6, "1", "largest number of proposal rounds of the search stage", ge=1, le=50)
    finish_rounds: int = param(2, "1", "largest number of proposal rounds at the config's resolution", ge=1, le=50)
    points_per_round: int = param(2, "1", "evaluations proposed per round after the first (run side by side)", ge=1, le=32)
    tol: float = param(0.01, "1", "a stage ends when its surrogate's best point is within tol (log10 units) of an evaluated one", gt=0.0, lt=1.0)
    predict_hct: tuple = param((0.15, 0.25, 0.35, 0.45), "1", "predict target: discharge hematocrits run at the config's gap with the calibrated values (not fitted)", gt=0.0, lt=1.0, min_items=1)
    predict_gaps: tuple = param((8.75e-6, 12.0e-6), "m", "predict target: other plate gaps D, each run at the calibration hematocrits with the calibrated values (not fitted)", gt=0.0)


SECTIONS: dict[str, type] = {
    "geometry": Geometry,
    "fluid": Fluid,
    "membrane": Membrane,
    "shape": Shape,
    "sweep": Sweep,
    "analysis": Analysis,
    "mps": MPS,
    "numerics": Numerics,
    "output": Output,
    "workflow": Workflow,
    "calibration": Calibration,
}


@dataclass(frozen=True)
class Config:
    """The whole configuration: one frozen dataclass per section."""

    geometry: Geometry = field(default_factory=Geometry)
    fluid: Fluid = field(default_factory=Fluid)
    membrane: Membrane = field(default_factory=Membrane)
    shape: Shape = field(default_factory=Shape)
    sweep: Sweep = field(default_factory=Sweep)
    analysis: Analysis = field(default_factory=Analysis)
    mps: MPS = field(default_factory=MPS)
    numerics: Numerics = field(default_factory=Numerics)
    output: Output = field(default_factory=Output)
    workflow: Workflow = field(default_factory=Workflow)
    calibration: Calibration = field(default_factory=Calibration)

    # ------------------------------------------------------------------ derived
    @property
    def T0(self) -> float:
        """Time scale T0 = L / u0 (s)."""
        return self.geometry.length / self.fluid.inlet_velocity

    @property
    def s0(self) -> float:
        """Reference RBC area s0 = area_ratio * pi * (diameter/2)**2 (m²)."""
        return self.shape.area_ratio * math.pi * (0.5 * self.membrane.diameter) ** 2

    def to_dict(self) -> dict[str, Any]:
        out = {}
        for name in SECTIONS:
            sec = dataclasses.asdict(getattr(self, name))
            out[name] = {k: (list(v) if isinstance(v, tuple) else v) for k, v in sec.items()}
            if name == "sweep":
                out[name]["grid"] = {k: list(v) for k, v in self.sweep.grid}
            if name == "calibration":
                out[name]["parameters"] = {k: list(v) for k, v in self.calibration.parameters}
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    def replace(self, **sections) -> "Config":
        return dataclasses.replace(self, **sections)


# ------------------------------------------------------------------------ validation
def _bounds_text(meta) -> str:
    parts = []
    if meta["gt"] is not None:
        parts.append(f"> {meta['gt']:g}")
    if meta["ge"] is not None:
        parts.append(f">= {meta['ge']:g}")
    if meta["lt"] is not None:
        parts.append(f"< {meta['lt']:g}")
    if meta["le"] is not None:
        parts.append(f"<= {meta['le']:g}")
    return " and ".join(parts)


def _check_number(key: str, value, kind: type, meta) -> float | int:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        # YAML reads 1e-6 (no dot) as a string, and Snakemake's --config "section={'key': 1}"
        # passes every nested value as one; accept numeric strings like those
        if isinstance(value, str) and kind is float:
            try:
                value = float(value)
            except ValueError:
                raise ConfigError(f"{key}: expected a number ({meta['unit']}), got {value!r}") from None
        elif isinstance(value, str) and kind is int and value.strip().lstrip("+-").isdigit():
            value = int(value)
        else:
            what = "an integer" if kind is int else "a number"
            raise ConfigError(f"{key}: expected {what}, got {type(value).__name__} {value!r}")
    if kind is int:
        if isinstance(value, float):
            if not math.isfinite(value) or value != int(value):
                raise ConfigError(f"{key}: expected an integer, got {value!r}")
            value = int(value)
    else:
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{key}: must be a finite number, got {value!r}")
    ok = ((meta["gt"] is None or value > meta["gt"]) and (meta["ge"] is None or value >= meta["ge"])
          and (meta["lt"] is None or value < meta["lt"]) and (meta["le"] is None or value <= meta["le"]))
    if not ok:
        raise ConfigError(f"{key}: {value!r} is out of range; allowed: {_bounds_text(meta)}")
    return value


def _section_key(key: str, path, sections) -> tuple[str, str, dataclasses.Field]:
    """(section, name, field) of a 'section.key' entry of the mapping ``key``."""
    parts = str(path).split(".")
    if len(parts) != 2 or parts[0] not in sections:
        raise ConfigError(f"{key}.{path}: expected 'section.key' with a section of {', '.join(sections)}")
    sec, name = parts
    known = {f.name: f for f in fields(SECTIONS[sec])}
    if name not in known:
        raise ConfigError(f"{key}.{path}: unknown key; allowed in '{sec}': {', '.join(known)}")
    return sec, name, known[name]


def _check_grid(key: str, value) -> tuple:
    if value is None:
        return ()
    if not isinstance(value, Mapping):
        raise ConfigError(f"{key}: expected a mapping 'section.key' -> list of values, got {type(value).__name__}")
    out = []
    for path, values in value.items():
        sec, name, f = _section_key(key, path, SECTIONS)
        if sec in ("sweep", "workflow", "output", "calibration"):
            raise ConfigError(f"{key}.{path}: the {sec} section cannot be swept")
        if not isinstance(values, (list, tuple)) or not values:
            raise ConfigError(f"{key}.{path}: expected a non-empty list of values")
        checked = tuple(_check_value(f"{key}.{path}[{i}]", v, f) for i, v in enumerate(values))
        if len(set(checked)) != len(checked):
            raise ConfigError(f"{key}.{path}: values must be distinct, got {list(checked)}")
        out.append((f"{sec}.{name}", checked))
    return tuple(out)


CALIBRATED_SECTIONS = ("fluid", "membrane")  # the RBC's parameters the paper says it determined


def _check_bounds(key: str, value) -> tuple:
    if not isinstance(value, Mapping) or not value:
        raise ConfigError(f"{key}: expected a mapping 'section.key' -> [lower, upper] with one or two keys")
    if len(value) > 2:
        raise ConfigError(f"{key}: at most two fitted parameters, got {len(value)}")
    out = []
    for path, pair in value.items():
        sec, name, f = _section_key(key, path, CALIBRATED_SECTIONS)
        if f.type not in ("float", float):
            allowed = [g.name for g in fields(SECTIONS[sec]) if g.type in ("float", float)]
            raise ConfigError(f"{key}.{path}: not a real-valued key; allowed in '{sec}': {', '.join(allowed)}")
        if not isinstance(pair, (list, tuple)) or len(pair) != 2:
            raise ConfigError(f"{key}.{path}: expected [lower, upper]")
        lo, hi = (_check_value(f"{key}.{path}[{i}]", v, f) for i, v in enumerate(pair))
        if not 0.0 < lo < hi:
            raise ConfigError(f"{key}.{path}: expected 0 < lower < upper (searched in log space), got [{lo:g}, {hi:g}]")
        out.append((f"{sec}.{name}", (lo, hi)))
    return tuple(out)


def _check_value(key: str, value, f: dataclasses.Field):
    meta = f.metadata
    if meta.get("grid"):
        return _check_grid(key, value)
    if meta.get("bounds"):
        return _check_bounds(key, value)
    default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
    if meta["choices"] is not None:
        if isinstance(value, bool) and {"on", "off"} <= set(meta["choices"]):
            value = "on" if value else "off"  # (YAML 1.1 reads a bare on/off as a boolean)
        if not isinstance(value, str) or value not in meta["choices"]:
            raise ConfigError(f"{key}: {value!r} is not one of {', '.join(meta['choices'])}")
        return value
    if isinstance(default, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key}: expected a list of numbers, got {type(value).__name__} {value!r}")
        if meta["min_items"] and len(value) < meta["min_items"]:
            raise ConfigError(f"{key}: needs at least {meta['min_items']} value(s)")
        items = tuple(_check_number(f"{key}[{i}]", v, float, meta) for i, v in enumerate(value))
        if len(set(items)) != len(items):
            raise ConfigError(f"{key}: values must be distinct, got {list(items)}")
        return items
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {value!r}")
        return value
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {type(value).__name__} {value!r}")
        return value
    return _check_number(key, value, type(default), meta)


def _section_from_dict(name: str, cls: type, data) -> Any:
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{name}: expected a mapping of keys to values, got {type(data).__name__}")
    known = {f.name: f for f in fields(cls)}
    kwargs = {}
    for key, value in data.items():
        if key not in known:
            raise ConfigError(f"{name}.{key}: unknown key; allowed in '{name}': {', '.join(known)}")
        kwargs[key] = _check_value(f"{name}.{key}", value, known[key])
    return cls(**kwargs)


def _cross_checks(cfg: Config) -> None:
    g, m = cfg.geometry, cfg.membrane
    if g.spacing * 8 > g.gap:
        raise ConfigError(f"geometry.spacing: {g.spacing:g} m leaves fewer than 8 particles across the gap "
                          f"{g.gap:g} m; allowed: <= {g.gap / 8:g}")
    if g.gap >= g.length:
        raise ConfigError(f"geometry.gap: {g.gap:g} m must be smaller than geometry.length {g.length:g} m")
    n = cfg.numerics
    if n.guard_cfl <= n.cfl:
        raise ConfigError(f"numerics.guard_cfl: {n.guard_cfl:g} d0 per step must exceed numerics.cfl = {n.cfl:g}, "
                          "or the guard stops the first step whose velocity grows; allowed: > numerics.cfl")
    if cfg.analysis.t_start >= cfg.analysis.t_end:
        raise ConfigError(f"analysis.t_start: {cfg.analysis.t_start:g} must be < analysis.t_end {cfg.analysis.t_end:g}")
    circ = math.pi * m.diameter
    seg = circ / m.n_particles
    if not 0.5 < seg / m.rest_length < 2.0:
        raise ConfigError(f"membrane.rest_length: {m.rest_length:g} m is far from the circle's segment length "
                          f"{seg:g} m (pi * diameter / n_particles); allowed: within a factor 2")


def config_from_dict(data: Mapping | None) -> Config:
    """Build and validate a :class:`Config` from a (partial) nested mapping."""
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"config: expected a mapping of sections, got {type(data).__name__}")
    for key in data:
        if key not in SECTIONS:
            raise ConfigError(f"{key}: unknown section; allowed: {', '.join(SECTIONS)}")
    cfg = Config(**{name: _section_from_dict(name, cls, data.get(name)) for name, cls in SECTIONS.items()})
    _cross_checks(cfg)
    return cfg


def with_values(data: Mapping | None, values: Mapping | None) -> dict:
    """A deep copy of the nested config ``data`` with ``{"section.key": value}`` set
    (values already typed, e.g. a sweep-grid combination; validate with config_from_dict)."""
    out = json.loads(json.dumps(dict(data or {})))
    for key, value in (values or {}).items():
        sec, name = str(key).split(".", 1)
        out.setdefault(sec, {})[name] = value
    return out


def value_of(data: Mapping, key: str):
    """The value of ``"section.key"`` in the nested config ``data`` (the inverse of
    :func:`with_values`)."""
    sec, name = str(key).split(".", 1)
    return data[sec][name]


def key_meta(key: str) -> Mapping:
    """Unit, meaning and range of the config key ``"section.key"`` (its field's metadata)."""
    sec, name = str(key).split(".", 1)
    return {f.name: f.metadata for f in fields(SECTIONS[sec])}[name]


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    """Apply ``section.key=value`` overrides (values parsed as YAML) to a nested dict."""
    data = json.loads(json.dumps(data or {}))
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected section.key=value")
        path, raw = item.split("=", 1)
        parts = path.strip().split(".")
        if len(parts) != 2 or not all(parts):
            raise ConfigError(f"--set {item!r}: expected section.key=value")
        try:
            value = yaml.safe_load(raw)
        except yaml.YAMLError:
            raise ConfigError(f"--set {item!r}: value is not valid YAML") from None
        sec = data.setdefault(parts[0], {})
        if not isinstance(sec, dict):
            raise ConfigError(f"{parts[0]}: expected a mapping of keys to values")
        sec[parts[1]] = value
    return data


def load_config(path: str | os.PathLike | None = None, overrides: list[str] | None = None,
                data: Mapping | None = None) -> Config:
    """Load a YAML config file (or a mapping), apply overrides, validate."""
    if path is not None and data is not None:
        raise ValueError("give a path or a mapping, not both")
    if path is not None:
        try:
            with open(path, encoding="utf-8") as fh:
                data = yaml.safe_load(fh)
        except FileNotFoundError:
            raise ConfigError(f"config file {os.fspath(path)!r} not found") from None
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            where = f" (line {mark.line + 1})" if mark is not None else ""
            raise ConfigError(f"config file {os.fspath(path)!r} is not valid YAML{where}") from None
    if overrides:
        data = apply_overrides(dict(data or {}), overrides)
    return config_from_dict(data)


# ----------------------------------------------------------------------- JSON Schema
def json_schema() -> dict:
    """JSON Schema of the config (the source of workflow/schemas/config.schema.yaml;
    :mod:`hctsweep.config_schema`)."""
    from .config_schema import json_schema as schema

    return schema()
