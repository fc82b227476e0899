"""The lattice Boltzmann step as composable public pieces (re-exported by :mod:`jaxprint.lbm`).

``LBMConfig`` (static) and ``LBMParams`` (a pytree) describe a run; ``step_function(config)`` is the pure,
un-jitted update ``step(f, params, force_field=None) -> (f_new, StepDiagnostics)`` that larger programs
(scenes with cells, the sharded runner, checkpointed gradients) compose into their own jitted loops;
``make_step`` is its jitted form. The step is built from

* ``check_structure(config, params, f, force_field)``: shapes, dtypes and presence (raises before tracing);
* ``collide(config, params, f, force_field)``: moments, local relaxation time, collision at every node
  (``LocalFields``; no streaming);
* ``boundary_links(geometry, lattice, curved)``: the link tables of the walls, inlets and outlets (None for a
  periodic box), and ``stream`` (pull streaming with those links, :mod:`jaxprint._lbm.boundaries`);
* the force hook: ``force_field`` (D, grid), added to the uniform ``params.body_force`` by ``total_force``.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Literal, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..results import RESULTS, fail_if
from ..rheology import AbstractInk, Casson, HerschelBulkley
from . import collision as _col
from .boundaries import LinkTables, link_tables, stream
from .geometry import FLUID, Geometry, box
from .lattice import CS2, Lattice, lattice, lattice_for_dimension, lattice_for_populations
from .lattice import equilibrium as _equilibrium

__all__ = [
    "LBMConfig",
    "LBMParams",
    "StepDiagnostics",
    "Observables",
    "LocalFields",
    "DEFAULT_RELAXATION_TIME_MIN",
    "DEFAULT_RELAXATION_TIME_MAX",
    "check_structure",
    "cast_parameters",
    "total_force",
    "collide",
    "boundary_links",
    "step_function",
    "make_step",
    "merge_diagnostics",
    "run",
    "equilibrium",
    "initial_state",
    "macroscopic",
    "strain_rate",
    "shear_rate",
    "observables",
    "stream",
]

#: The lattice sound speed c_s = 1/sqrt(3) (Mach = |u|/c_s).
SOUND_SPEED = float(np.sqrt(CS2))

#: sqrt(2)/(2 c_s²): P = _SHEAR_FACTOR |Π̃_dev|/ρ
_SHEAR_FACTOR = float(np.sqrt(2.0) / (2.0 * CS2))

Collision = Literal["bgk", "trt", "mrt"]

#: Default τ floor (``docs/lbm.md`` §3.3): ν_min = c_s²(τ_min − ½) = 1/300 in lattice units.
DEFAULT_RELAXATION_TIME_MIN = 0.51
#: Default τ ceiling: bounce-back walls slip by O((τ − ½)²) with BGK; beyond ~10 results are poor.
DEFAULT_RELAXATION_TIME_MAX = 10.0


# ================================================================================================ config


@dataclasses.dataclass(frozen=True)
class LBMConfig:
    """Static configuration of a lattice Boltzmann run (hashable; a new value compiles a new step).

    Fields:
        geometry: a ``Geometry`` (node labels from ``pipe``, ``duct``, …) or a grid shape tuple for a fully
            periodic box.
        lattice: ``"D3Q19"`` (3-D) or ``"D2Q9"`` (2-D).
        collision: ``"bgk"``, ``"trt"`` or ``"mrt"`` (``docs/lbm.md`` §2).
        newtonian: True: constant ``params.relaxation_time``; False: local τ from ``params.ink``.
        body_force: True if ``params.body_force`` (a uniform force density, e.g. −G) is applied.
        force_field: True if ``step`` takes a per-node force density field (the immersed boundary's).
        dtype: ``"float32"`` (default) or ``"float64"``.
        curved_walls: True: interpolated bounce-back (Bouzidi et al. 2001) on ``WALL`` links, with the wall
            fractions of the geometry's exact ``surface`` (pipes, nozzles); False: half-way bounce-back.
        shear_rate_iterations: Newton steps of the implicit shear-rate solve (generalized Newtonian).
        diagnostics: compute ``StepDiagnostics`` (min τ, clipped fraction, max speed); False returns None
            (slightly cheaper).
    """

    geometry: Geometry | tuple[int, ...]
    lattice: Literal["D3Q19", "D2Q9"] = "D3Q19"
    collision: Collision = "bgk"
    newtonian: bool = True
    body_force: bool = False
    force_field: bool = False
    dtype: Literal["float32", "float64"] = "float32"
    curved_walls: bool = False
    shear_rate_iterations: int = 4
    diagnostics: bool = True

    def __post_init__(self):
        geo = self.geometry
        if not isinstance(geo, Geometry):
            geo = box(tuple(geo))
            object.__setattr__(self, "geometry", geo)
        lat = lattice(self.lattice)
        if geo.labels.ndim != lat.dim:
            raise ValueError(
                f"LBMConfig: lattice {self.lattice} is {lat.dim}-D but the geometry has shape {geo.shape}"
            )
        if self.collision not in ("bgk", "trt", "mrt"):
            raise ValueError(
                f"LBMConfig: parameter 'collision' = {self.collision!r}; valid: 'bgk', 'trt', 'mrt'"
            )
        if self.dtype not in ("float32", "float64"):
            raise ValueError(f"LBMConfig: parameter 'dtype' = {self.dtype!r}; valid: 'float32', 'float64'")
        it = self.shear_rate_iterations
        if isinstance(it, bool) or not isinstance(it, int) or it < 1:
            raise ValueError(f"LBMConfig: parameter 'shear_rate_iterations' = {it!r} must be an integer >= 1")
        if self.curved_walls and geo.surface is None:
            raise ValueError(
                "LBMConfig: curved_walls=True needs a geometry with an exact surface (pipe, nozzle_exit)"
            )
        for name in ("newtonian", "body_force", "force_field", "diagnostics", "curved_walls"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"LBMConfig: parameter {name!r} must be True or False")

    @property
    def shape(self) -> tuple[int, ...]:
        return self.geometry.shape

    @property
    def lattice_constants(self) -> Lattice:
        return lattice(self.lattice)


def _as_array(value):
    if value is None or isinstance(value, AbstractInk):
        return value
    return jnp.asarray(value, dtype=jnp.result_type(float))


class LBMParams(eqx.Module):
    """Continuous parameters (pytree leaves, lattice units); ``None`` marks an absent effect.

    Fields:
        relaxation_time: τ of a Newtonian ink, ν = c_s²(τ − ½) (thesis S-89). Ignored by generalized
            Newtonian configurations.
        ink: a ``jaxprint.rheology`` model in lattice units (η in lattice units of ρΔx²/Δt, times in Δt;
            ``LatticeUnits.ink_to_lattice`` converts an SI ink) for ``newtonian=False``.
        body_force: uniform force density F (D,) [lattice], e.g. (0, 0, −G) for a pressure gradient G.
        boundary_velocity: (K, D) velocity of each velocity boundary of the geometry.
        outlet_density: density ρ_out of the pressure outlet (pressure p = c_s² ρ_out).
        magic: TRT magic parameter Λ = (τ⁺ − ½)(τ⁻ − ½) (default 1/4); also MRT's if ``odd_ghost_rate`` is
            None.
        bulk_rate: MRT relaxation rate s_e of the energy moment (bulk viscosity ν_b = (2/9)(1/s_e − ½)
            for D3Q19); default 1.19 (d'Humières et al. 2002).
        ghost_rate: MRT rate s_ε = s_π of the even ghost moments ε, π_xx, π_ww; default 1.4 (ibid.).
        odd_ghost_rate: MRT rate s_q = s_m of the odd moments q and m (energy flux and the third-order
            ghosts); default 1.2 (ibid.). None couples it to τ through ``magic`` (TRT-like wall accuracy, but
            unstable when τ → ½ with the other rates fixed; ``docs/lbm.md`` §3.3).
        relaxation_time_min: τ floor of the generalized Newtonian relaxation (``docs/lbm.md`` §3.3).
        relaxation_time_max: τ ceiling (also bounds the implicit shear-rate solve).
    """

    relaxation_time: jax.Array = eqx.field(default=1.0, converter=_as_array)
    ink: AbstractInk | None = None
    body_force: jax.Array | None = eqx.field(default=None, converter=_as_array)
    boundary_velocity: jax.Array | None = eqx.field(default=None, converter=_as_array)
    outlet_density: jax.Array = eqx.field(default=1.0, converter=_as_array)
    magic: jax.Array = eqx.field(default=0.25, converter=_as_array)
    bulk_rate: jax.Array = eqx.field(default=1.19, converter=_as_array)
    ghost_rate: jax.Array = eqx.field(default=1.4, converter=_as_array)
    odd_ghost_rate: jax.Array | None = eqx.field(default=1.2, converter=_as_array)
    relaxation_time_min: jax.Array = eqx.field(default=DEFAULT_RELAXATION_TIME_MIN, converter=_as_array)
    relaxation_time_max: jax.Array = eqx.field(default=DEFAULT_RELAXATION_TIME_MAX, converter=_as_array)


class StepDiagnostics(NamedTuple):
    """Per-step summary over the fluid nodes of the state entering the step (``run`` reduces it over the
    steps).

    Fields:
        min_relaxation_time: smallest local τ used (after the floor).
        clipped_fraction: fraction of fluid nodes whose τ was clipped to [τ_min, τ_max] (0 for Newtonian).
        max_speed: largest |u| (Mach number = max_speed/c_s); NaN once the run has diverged.

    ``result`` (derived, :class:`jaxprint.results.RESULTS`): ``unstable`` where the speed is non-finite or
    reaches the lattice sound speed c_s (the run has diverged or left the low-Mach regime the scheme models),
    else ``successful``; ``converged`` is ``result == RESULTS.successful``. Both work under ``jit``/``vmap``.
    """

    min_relaxation_time: jax.Array
    clipped_fraction: jax.Array
    max_speed: jax.Array

    @property
    def result(self):
        bad = ~jnp.isfinite(self.max_speed) | (self.max_speed >= SOUND_SPEED)
        bad = bad | jnp.isnan(self.min_relaxation_time)
        return fail_if(RESULTS.successful, bad, RESULTS.unstable)

    @property
    def converged(self):
        return self.result == RESULTS.successful


class Observables(NamedTuple):
    """Local fields of a state (lattice units); values at non-fluid nodes are meaningless.

    Fields:
        density: ρ (grid).
        velocity: Guo velocity u (D, grid).
        shear_rate: γ̇ = sqrt(2 S_dev:S_dev) from the non-equilibrium populations (grid).
        relaxation_time: local τ (after the floor) (grid).
        viscosity: dynamic viscosity η = ρ c_s²(τ − ½) (grid).
        clipped: True where τ was clipped (grid).
    """

    density: jax.Array
    velocity: jax.Array
    shear_rate: jax.Array
    relaxation_time: jax.Array
    viscosity: jax.Array
    clipped: jax.Array


# ============================================================================================ checks


def check_structure(
    config: LBMConfig,
    params: LBMParams,
    f: Float[Array, " q *grid"],
    force_field: Float[Array, " dim *grid"] | None,
) -> None:
    """Structural mistakes raise before (or while) tracing: shapes and presence are static."""
    if not isinstance(params, LBMParams):
        raise ValueError(f"lbm: 'params' must be an LBMParams, got {type(params).__name__}")
    lat = config.lattice_constants
    expected = (lat.q,) + config.shape
    if tuple(f.shape) != expected:
        raise ValueError(f"lbm: populations 'f' must have shape {expected}, got {tuple(f.shape)}")
    if jnp.dtype(f.dtype) != jnp.dtype(config.dtype):
        raise ValueError(
            f"lbm: populations 'f' have dtype {f.dtype} but the configuration says {config.dtype}"
        )
    if config.newtonian and params.ink is not None:
        raise ValueError("lbm: params.ink is set but the configuration is Newtonian (use newtonian=False)")
    if not config.newtonian and not isinstance(params.ink, AbstractInk):
        raise ValueError("lbm: a generalized Newtonian configuration (newtonian=False) needs params.ink")
    if isinstance(params.ink, HerschelBulkley | Casson):
        raise ValueError(
            f"lbm: params.ink is a yield-stress ink ({type(params.ink).__name__}), whose viscosity is infinite at "
            "rest; the lattice Boltzmann solver needs a stated regularisation: pass "
            "rheology.Regularized(ink, 'papanastasiou', M=...) (M in lattice time steps; M = (eta_max - m)/tau_y "
            "with eta_max = c_s^2 (relaxation_time_max - 1/2) puts the plug at the tau ceiling) or "
            "rheology.Regularized(ink, 'bercovier-engelman', epsilon=...) (docs/lbm.md §3.4)"
        )
    if config.body_force:
        if params.body_force is None or tuple(jnp.shape(params.body_force)) != (lat.dim,):
            raise ValueError(
                f"lbm: configuration has body_force=True; params.body_force must have shape ({lat.dim},)"
            )
    elif params.body_force is not None:
        raise ValueError("lbm: params.body_force is set but the configuration has body_force=False")
    if config.force_field:
        want = (lat.dim,) + config.shape
        if force_field is None or tuple(jnp.shape(force_field)) != want:
            raise ValueError(f"lbm: configuration has force_field=True; 'force_field' must have shape {want}")
    elif force_field is not None:
        raise ValueError("lbm: a force field was passed but the configuration has force_field=False")
    k = config.geometry.velocity_boundaries
    if k:
        if params.boundary_velocity is None or tuple(jnp.shape(params.boundary_velocity)) != (k, lat.dim):
            raise ValueError(
                f"lbm: the geometry has {k} velocity boundaries {config.geometry.boundary_names}; "
                f"params.boundary_velocity must have shape ({k}, {lat.dim})"
            )


def cast_parameters(tree, dtype):
    def cast(x):
        if isinstance(x, jax.Array | np.ndarray) and jnp.issubdtype(x.dtype, jnp.floating):
            return x.astype(dtype)
        if isinstance(x, float):
            return jnp.asarray(x, dtype)
        return x

    return jax.tree_util.tree_map(cast, tree)


# ============================================================================================ core


class LocalFields(NamedTuple):
    rho: jax.Array
    u: list
    post: list
    tau: jax.Array
    shear_rate: jax.Array | None
    clipped: jax.Array | None


def total_force(config: LBMConfig, params: LBMParams, force_field, lat: Lattice):
    force = None
    if config.body_force:
        force = [params.body_force[a] for a in range(lat.dim)]
    if config.force_field:
        field = [force_field[a] for a in range(lat.dim)]
        force = field if force is None else [b + fld for b, fld in zip(force, field, strict=True)]
    return force


def collide(
    config: LBMConfig, params: LBMParams, f, force_field, *, need_shear_rate: bool = False
) -> LocalFields:
    """Moments, relaxation and collision at every node (no streaming).

    Structured for XLA's fusion: one small matrix product gives the moments (ρ, j, the second moments for a
    generalized Newtonian ink, the even MRT rows), which are therefore materialised once; the local
    relaxation time (the implicit solve, transcendental functions that XLA does not duplicate) is computed
    once per node; then each direction's post-collision population is an independent elementwise expression
    of f_i, f_ī and those fields, which XLA fuses with that direction's streaming shift.
    """
    lat = config.lattice_constants
    fs = [f[i] for i in range(lat.q)]
    need_pi = (not config.newtonian) or need_shear_rate
    rows = _col.mrt_even_rows(lat) if config.collision == "mrt" else ()
    rho, j, pi_raw, raw_rows = _col.raw_moments(lat, f, second=need_pi, rows=rows)
    force = total_force(config, params, force_field, lat)
    u = _col.velocity(rho, j, force)
    if force is not None and config.force_field:
        force = [jnp.broadcast_to(fa, rho.shape) for fa in force]
    usq = u[0] * u[0]
    for a in range(1, lat.dim):
        usq = usq + u[a] * u[a]
    uf = None
    if force is not None:
        uf = u[0] * force[0]
        for a in range(1, lat.dim):
            uf = uf + u[a] * force[a]
    shear_rate, clipped = None, None
    measure = None
    if need_pi:
        stress = _col.half_force_stress(lat, pi_raw, rho, u, force)
        measure = _col.deviatoric_norm(lat, stress) * _SHEAR_FACTOR / rho
    if config.newtonian:
        tau = params.relaxation_time
        if need_shear_rate:
            shear_rate = measure / tau
    else:
        shear_rate, tau, tau_free = _col.solve_relaxation_time(
            params.ink,
            measure,
            rho,
            params.relaxation_time_min,
            params.relaxation_time_max,
            config.shear_rate_iterations,
        )
        clipped = (tau_free < params.relaxation_time_min) | (tau_free > params.relaxation_time_max)
    rates = {"omega": 1.0 / tau}
    if config.collision == "trt" or (config.collision == "mrt" and params.odd_ghost_rate is None):
        rates["odd"] = _col.odd_rate(tau, params.magic)
    elif config.collision == "mrt":
        rates["odd"] = params.odd_ghost_rate
    if config.collision == "mrt":
        rates["bulk"] = params.bulk_rate
        rates["even_ghost"] = params.ghost_rate
    corrections = None
    if config.collision == "mrt":
        corrections = _col.mrt_corrections(lat, raw_rows, rho, u, usq, force, uf, rates)
        corrections = _col.mrt_direction_corrections(lat, corrections, rho.shape)
    post = [
        _col.collide_direction(lat, config.collision, i, fs, rho, u, usq, force, uf, rates, corrections)
        for i in range(lat.q)
    ]
    return LocalFields(rho, u, post, tau, shear_rate, clipped)


def _shear_measure(lat: Lattice, gs, rho):
    """P = sqrt(2 Π̃_dev:Π̃_dev)/(2ρ c_s²), so that γ̇ = P/τ (``_lbm_collision.solve_relaxation_time``)."""
    pi = _col.second_moment(lat, gs)
    return _col.deviatoric_norm(lat, pi) * _SHEAR_FACTOR / rho


@functools.lru_cache(maxsize=32)
def boundary_links(geometry: Geometry, lattice_name: str, curved: bool) -> LinkTables | None:
    if np.all(geometry.labels == FLUID):
        return None
    return link_tables(lattice(lattice_name), geometry.labels, geometry.surface if curved else None)


def step_function(config: LBMConfig):
    lat = config.lattice_constants
    tables = boundary_links(config.geometry, config.lattice, config.curved_walls)
    fluid = None if tables is None or tables.solid is None else ~tables.solid
    n_fluid = int(np.sum(config.geometry.fluid))
    dtype = jnp.dtype(config.dtype)

    def step(f, params, force_field=None):
        check_structure(config, params, f, force_field)
        params = cast_parameters(params, dtype)
        if force_field is not None:
            force_field = force_field.astype(dtype)
        loc = collide(config, params, f, force_field)
        f_new = stream(lat, tables, loc.post, loc.rho, loc.u, params.boundary_velocity, params.outlet_density)
        if not config.diagnostics:
            return f_new, None
        usq = loc.u[0] * loc.u[0]
        for a in range(1, lat.dim):
            usq = usq + loc.u[a] * loc.u[a]
        if fluid is not None:
            usq = jnp.where(fluid, usq, 0.0)
        max_speed = jnp.sqrt(jnp.max(usq))
        if config.newtonian:
            min_tau = jnp.min(jnp.asarray(loc.tau))
            clipped = jnp.zeros((), dtype)
        else:
            tau = loc.tau if fluid is None else jnp.where(fluid, loc.tau, jnp.inf)
            min_tau = jnp.min(tau)
            clip = loc.clipped if fluid is None else loc.clipped & fluid
            clipped = jnp.sum(clip, dtype=dtype) / n_fluid
        return f_new, StepDiagnostics(min_tau.astype(dtype), clipped, max_speed)

    return step


@functools.lru_cache(maxsize=32)
def _jitted_step(config: LBMConfig):
    return jax.jit(step_function(config))


def make_step(config: LBMConfig):
    """The jitted update ``step(f, params, force_field=None) -> (f_new, diagnostics)`` for ``config``.

    One step is: moments (ρ, Guo velocity u = (Σ c f + F/2)/ρ), equilibrium, Guo source, local relaxation
    time (generalized Newtonian: implicit shear rate from the non-equilibrium stress), collision, pull
    streaming, boundary links, reset of non-fluid nodes. ``diagnostics`` is a ``StepDiagnostics`` (None with
    ``config.diagnostics=False``). ``force_field`` is the (D, grid) force density for
    ``config.force_field=True``. The step can be differentiated with ``jax.grad`` with respect to ``params``,
    ``f`` and ``force_field``, and mapped with ``jax.vmap``.
    """
    if not isinstance(config, LBMConfig):
        raise ValueError(f"make_step: 'config' must be an LBMConfig, got {type(config).__name__}")
    return _jitted_step(config)


def merge_diagnostics(a: StepDiagnostics | None, b: StepDiagnostics | None) -> StepDiagnostics | None:
    """The reduction of two ``StepDiagnostics`` over steps (or slabs): min τ, max clipped fraction, max speed;
    ``a`` = None (nothing accumulated yet, or diagnostics off) gives ``b``."""
    if a is None:
        return b
    return StepDiagnostics(
        jnp.minimum(a.min_relaxation_time, b.min_relaxation_time),
        jnp.maximum(a.clipped_fraction, b.clipped_fraction),
        jnp.maximum(a.max_speed, b.max_speed),
    )


@functools.partial(jax.jit, static_argnums=(0, 1))
def _run_compiled(config: LBMConfig, num_steps: int, f, params, force_field):
    step = step_function(config)
    dtype = jnp.dtype(config.dtype)
    info = None
    if config.diagnostics:  # neutral elements of the reductions, so that one scan holds the only step copy
        info = StepDiagnostics(jnp.asarray(jnp.inf, dtype), jnp.zeros((), dtype), jnp.zeros((), dtype))

    def body(carry, _):
        f, info = carry
        f, d = step(f, params, force_field)
        if info is not None:
            info = merge_diagnostics(info, d)
        return (f, info), None

    (f, info), _ = jax.lax.scan(body, (f, info), None, length=num_steps)
    return f, info


def run(
    config: LBMConfig,
    f: Float[Array, " q *grid"],
    params: LBMParams,
    num_steps: int,
    force_field: Float[Array, " dim *grid"] | None = None,
) -> tuple[Float[Array, " q *grid"], StepDiagnostics | None]:
    """Advance ``num_steps`` steps with ``lax.scan``; returns ``(f, diagnostics)`` where the diagnostics are
    reduced over the steps (min of τ, max of the clipped fraction and of the speed; None with
    ``config.diagnostics=False``). Compiled once per (config, num_steps); differentiable (reverse mode stores
    every step: for long runs, checkpoint blocks of steps)."""
    if not isinstance(config, LBMConfig):
        raise ValueError(f"run: 'config' must be an LBMConfig, got {type(config).__name__}")
    if isinstance(num_steps, bool) or not isinstance(num_steps, int | np.integer) or num_steps < 1:
        raise ValueError(f"run: parameter 'num_steps' = {num_steps!r} must be an integer >= 1")
    check_structure(config, params, f, force_field)
    return _run_compiled(config, int(num_steps), f, params, force_field)


# ============================================================================================ helpers


def equilibrium(
    density: Float[Array, "*grid"] | float, velocity: Float[Array, " dim *grid"]
) -> Float[Array, " q *grid"]:
    """Second-order equilibrium populations (Q, grid) for ρ (grid or scalar) and u (D, grid); the lattice
    follows from D (3 → D3Q19, 2 → D2Q9). Krüger et al. 2017 eq. (3.54)."""
    u = jnp.asarray(velocity)
    lat = lattice_for_dimension(u.shape[0])
    rho = jnp.asarray(density, u.dtype)
    return _equilibrium(rho, u, lat)


def initial_state(
    config: LBMConfig,
    density: Float[Array, "*grid"] | float = 1.0,
    velocity: Float[Array, " dim *grid"] | None = None,
) -> Float[Array, " q *grid"]:
    """Equilibrium populations at ``density`` (scalar or grid) and ``velocity`` ((D,) or (D, grid); default
    rest), in ``config.dtype``; non-fluid nodes at rest with ρ = 1."""
    lat = config.lattice_constants
    dtype = jnp.dtype(config.dtype)
    shape = config.shape
    rho = jnp.broadcast_to(jnp.asarray(density, dtype), shape)
    if velocity is None:
        u = jnp.zeros((lat.dim,) + shape, dtype)
    else:
        u = jnp.asarray(velocity, dtype)
        if u.shape == (lat.dim,):
            u = jnp.broadcast_to(u.reshape((lat.dim,) + (1,) * len(shape)), (lat.dim,) + shape)
        if u.shape != (lat.dim,) + shape:
            raise ValueError(
                f"initial_state: 'velocity' must have shape ({lat.dim},) or {(lat.dim,) + shape}, got {u.shape}"
            )
    f = _equilibrium(rho, u, lat)
    solid = ~config.geometry.fluid
    if np.any(solid):
        rest = jnp.asarray(lat.w, dtype).reshape((lat.q,) + (1,) * len(shape))
        f = jnp.where(solid, rest, f)
    return f


def _force_list(force, dim):
    if force is None:
        return None
    force = jnp.asarray(force)
    return [force[a] for a in range(dim)]


def _moments(f, force):
    """(lattice, populations list, ρ, force as a per-axis list broadcast to the grid or None, Guo velocity u)."""
    lat = lattice_for_populations(f.shape[0])
    fs = [f[i] for i in range(lat.q)]
    rho, j = _col.density_and_momentum(lat, fs)
    force = _force_list(None if force is None else jnp.asarray(force, f.dtype), lat.dim)
    if force is not None:
        force = [jnp.broadcast_to(fa, rho.shape) for fa in force]
    return lat, fs, rho, force, _col.velocity(rho, j, force)


def macroscopic(
    f: Float[Array, " q *grid"], force: Float[Array, " dim *grid"] | None = None
) -> tuple[Float[Array, "*grid"], Float[Array, " dim *grid"]]:
    """(ρ, u) with the Guo velocity u = (Σ c_i f_i + F/2)/ρ (Guo et al. 2002 eq. (19)); ``force`` is the
    total force density, (D,) or (D, grid), or None."""
    _, _, rho, _, u = _moments(f, force)
    return rho, jnp.stack(u)


def _half_force_nonequilibrium(f, force):
    lat, fs, rho, force, u = _moments(f, force)
    feq = _col.equilibrium_list(lat, rho, u)
    gs = [fi - fe for fi, fe in zip(fs, feq, strict=True)]
    if force is not None:
        gs = [g + 0.5 * s for g, s in zip(gs, _col.guo_source(lat, u, force), strict=True)]
    return lat, rho, gs


def strain_rate(
    f: Float[Array, " q *grid"],
    relaxation_time,
    force: Float[Array, " dim *grid"] | None = None,
    bulk_relaxation_time=None,
) -> Float[Array, "dim dim *grid"]:
    """Strain-rate tensor S = (∇u + ∇uᵀ)/2 (D, D, grid) from the non-equilibrium populations, without finite
    differences (Chai et al. 2011 eq. (17), thesis S-90):

        S = −[Π̃_dev/τ + (tr Π̃/D) I/τ_b]/(2ρ c_s²),   Π̃ = Σ c c (f − f^eq + S̄/2),

    with the Guo half-force correction (S̄ the Guo source of ``force``), τ the (local) shear relaxation time and
    τ_b the relaxation time of the trace (= τ for BGK/TRT, 1/s_e for MRT; default τ)."""
    lat, rho, gs = _half_force_nonequilibrium(f, force)
    pi = _col.second_moment(lat, gs)
    tau = jnp.asarray(relaxation_time, f.dtype)
    tau_b = tau if bulk_relaxation_time is None else jnp.asarray(bulk_relaxation_time, f.dtype)
    d = lat.dim
    trace = sum(pi[(a, a)] for a in range(d))
    scale = -1.0 / (2.0 * CS2 * rho)
    rows = []
    for a in range(d):
        row = []
        for b in range(d):
            p = pi[(min(a, b), max(a, b))]
            if a == b:
                row.append(scale * ((p - trace / d) / tau + trace / (d * tau_b)))
            else:
                row.append(scale * p / tau)
        rows.append(jnp.stack(row))
    return jnp.stack(rows)


def shear_rate(
    f: Float[Array, " q *grid"], relaxation_time, force: Float[Array, " dim *grid"] | None = None
) -> Float[Array, "*grid"]:
    """Shear rate γ̇ = sqrt(2 S_dev:S_dev) (thesis (2.6)/S-13 for divergence-free flow) from the
    non-equilibrium populations at the local relaxation time τ (``strain_rate``)."""
    lat, rho, gs = _half_force_nonequilibrium(f, force)
    return _shear_measure(lat, gs, rho) / jnp.asarray(relaxation_time, f.dtype)


def observables(
    config: LBMConfig,
    f: Float[Array, " q *grid"],
    params: LBMParams,
    force_field: Float[Array, " dim *grid"] | None = None,
) -> Observables:
    """Local density, velocity, shear rate, relaxation time and viscosity of state ``f``, computed exactly as
    ``step`` computes them (the generalized Newtonian τ by the same implicit solve)."""
    check_structure(config, params, f, force_field)
    return _observables_compiled(config, f, params, force_field)


@functools.partial(jax.jit, static_argnums=(0,))
def _observables_compiled(config, f, params, force_field):
    dtype = jnp.dtype(config.dtype)
    params = cast_parameters(params, dtype)
    loc = collide(config, params, f, force_field, need_shear_rate=True)
    shape = config.shape
    tau = jnp.broadcast_to(jnp.asarray(loc.tau, dtype), shape)
    clipped = jnp.zeros(shape, bool) if loc.clipped is None else loc.clipped
    return Observables(
        loc.rho,
        jnp.stack(loc.u),
        jnp.broadcast_to(loc.shear_rate, shape),
        tau,
        loc.rho * CS2 * (tau - 0.5),
        clipped,
    )
