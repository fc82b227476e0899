"""Steady states of a Mooney–Rivlin cell in simple shear: the pointwise solver and the shape-family curve.

Private part of :mod:`jaxprint.roscoe` (which re-exports the public names and documents the theory): the result
types :class:`ShearState` and :class:`DimensionalShearState`, :func:`steady_shear` (pointwise Newton
continuation, ``jaxprint._roscoe.shear``), :func:`steady_shear_dimensional`, :func:`shape_family`,
:func:`steady_shear_curve` and :func:`capillary_number_limit`. Every state carries ``result``
(:class:`jaxprint.results.RESULTS`, one item per point): ``successful``, ``invalid_parameter`` (traced Ca < 0,
w outside [0, 1] or φ < 0, or non-finite; concrete ones raise ``ValueError``), ``no_steady_state`` (above the
fold of the branch) or ``outside_family`` (beyond the largest stretch of a shape family).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike, Float

from .._numerics import check_value, is_concrete, warn_if_float32
from ..results import RESULTS, fail_if, invalid_if, raise_if_failed
from . import shear as _shear
from .jeffery import DUPLICATION_STEPS
from .shear import (
    STATUS_CONVERGED,
    STATUS_INVALID_PARAMETER,
    STATUS_OUTSIDE_FAMILY,
    ShapeFamily,
    padded,
    status_code,
    unpad,
)
from .stress import differences_from_logs, von_mises_from_differences

__all__ = [
    "ShearState",
    "DimensionalShearState",
    "steady_shear",
    "steady_shear_dimensional",
    "steady_shear_curve",
    "shape_family",
    "capillary_number_limit",
    "SPHERE_STRESS_RATIO",
    "LINEAR_SLOPE",
    "LINEAR_CAPILLARY",
    "FAMILY_NODES",
    "FAMILY_FALLBACK_STRETCH",
]

_OWNER = "jaxprint.roscoe"
#: σ_vM/(η0κ) of the sphere limit Ca → 0: (5/2)√3 (thesis (A.110)–(A.112), pub3 L10619).
SPHERE_STRESS_RATIO = 2.5 * float(np.sqrt(3.0))
#: Linear theory (``roscoe.md`` §6.2): α1 ≈ 1 + (5/4) Ca.
LINEAR_SLOPE = _shear.LINEAR_SLOPE
#: Below this Ca the linear theory (exact to O(Ca²) ~ 1e-20 relative) replaces the solve (``roscoe.md`` §2).
LINEAR_CAPILLARY = 1e-10
#: Default Chebyshev nodes of a shape family (error ~1e-13 for α1 up to ~50; docs/benchmarks.md).
FAMILY_NODES = 48
#: Family domain when the largest Ca has no steady state (covers the w = 0 fold at α1 ≈ 12.2).
FAMILY_FALLBACK_STRETCH = 100.0


def _as_float(x) -> jax.Array:
    return jnp.asarray(x, dtype=jnp.result_type(float))


def _result_from_status(status) -> RESULTS:
    """RESULTS item of a scalar integer status of the internal solvers (inside ``vmap``)."""
    return RESULTS.where(
        status == STATUS_CONVERGED,
        RESULTS.successful,
        RESULTS.where(status == STATUS_OUTSIDE_FAMILY, RESULTS.outside_family, RESULTS.no_steady_state),
    )


def _invalid_shear_inputs(ca, w, phi):
    """Traced range checks of (Ca, w, φ): Ca >= 0, w in [0, 1], φ >= 0, all finite (True where invalid)."""
    finite = jnp.isfinite(ca) & jnp.isfinite(w) & jnp.isfinite(phi)
    return ~(finite & (ca >= 0) & (w >= 0) & (w <= 1) & (phi >= 0))


def _check_int(name: str, value, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
        raise ValueError(f"{_OWNER}: parameter '{name}' = {value!r} must be an integer >= {low}")


# ================================================================================================ results


class ShearState(eqx.Module):
    """Steady tank-treading state of a cell in simple shear (dimensionless; arrays broadcast over the inputs).

    Fields:
        capillary_number: Ca = η0κ/µ = σ_f/µ [-] (thesis (3.54)).
        w: Mooney–Rivlin weight of the neo-Hookean term [-] (2.21).
        viscosity_ratio: φ = η1/η0 [-] (A.107).
        stretches: (α1, α2, α3) on the last axis [-]: semi-axes over the undeformed radius, α1α2α3 = 1.
        inclination: θ [rad], major axis from the flow toward the gradient direction, in (0, π/4] ((A.107)).
        tank_treading: ν/κ [-] ((A.78)/(A.109); ν in rad/s, negative for V_X = κY).
        taylor_deformation: (max α − min α)/(max α + min α) [-] of the ellipsoid ((3.39)).
        taylor_deformation_shear_plane: (α1 − α2)/(α1 + α2) [-], the outline seen along the vorticity axis;
            equal to the 3-D value whenever α2 <= α3 <= α1 (every state computed here).
        taylor_deformation_flow_vorticity: D of the outline seen along the gradient direction [-] (semi-axes
            sqrt(α1² cos²θ + α2² sin²θ) and α3).
        principal_stresses: deviatoric elastic Cauchy stresses σ_ii/µ in the body frame [-] (``roscoe.md`` §1).
        von_mises: σ_vM/µ [-] (3.38), the "cell stress".
        von_mises_per_fluid_stress: σ_vM/(η0κ) = σ_vM/σ_f [-]; (5/2)√3 at Ca = 0.
        viscous_shear_stress: σ12 of the interior liquid over the fluid stress, −φ (ν/κ)(α1² − α2²)/(α1α2) [-]
            ((A.90), (S-48)); cos 2θ for φ = 1.
        result: :class:`jaxprint.results.RESULTS` item per point: ``successful``, ``no_steady_state`` (above the
            maximum Ca of the branch, the w → 0 fold; or the iteration did not converge), ``outside_family``
            (shape family only: Ca beyond its largest stretch; or the family itself did not converge) or
            ``invalid_parameter`` (traced Ca < 0, w outside [0, 1], φ < 0 or non-finite). The outputs are NaN
            wherever it is not ``successful``.
        iterations: Newton iterations used.

    Properties: ``converged`` (``result == RESULTS.successful``) and the legacy integer ``status`` (0
    successful, 1 no steady state, 2 outside the family, 3 invalid parameter; STATUS_* constants).
    """

    capillary_number: jax.Array
    w: jax.Array
    viscosity_ratio: jax.Array
    stretches: jax.Array
    inclination: jax.Array
    tank_treading: jax.Array
    taylor_deformation: jax.Array
    taylor_deformation_shear_plane: jax.Array
    taylor_deformation_flow_vorticity: jax.Array
    principal_stresses: jax.Array
    von_mises: jax.Array
    von_mises_per_fluid_stress: jax.Array
    viscous_shear_stress: jax.Array
    result: RESULTS
    iterations: jax.Array

    @property
    def converged(self) -> jax.Array:
        """Boolean array: ``result == RESULTS.successful``."""
        return self.result == RESULTS.successful

    @property
    def status(self) -> jax.Array:
        """Legacy integer status (:func:`status_code`): 0 successful, 1 no steady state, 2 outside the family,
        3 invalid parameter."""
        return status_code(self.result)

    @property
    def inclination_degrees(self) -> jax.Array:
        """θ in degrees."""
        return jnp.degrees(self.inclination)

    @property
    def principal_stresses_per_fluid_stress(self) -> jax.Array:
        """σ_ii/σ_f = σ_ii/(η0κ) [-] (pub3 Fig. 4); (5/2)(1, −1, 0) at Ca → 0."""
        ca = self.capillary_number[..., None]
        positive = ca > 0
        limit = jnp.asarray([2.5, -2.5, 0.0], dtype=self.principal_stresses.dtype)
        return jnp.where(positive, self.principal_stresses / jnp.where(positive, ca, 1.0), limit)

    def elastic_stress_shear_frame(self) -> jax.Array:
        """Deviatoric elastic stress σ/µ in the shear frame (X flow, Y gradient, Z vorticity), shape (..., 3, 3)."""
        c, s = jnp.cos(self.inclination), jnp.sin(self.inclination)
        s1, s2, s3 = jnp.moveaxis(self.principal_stresses, -1, 0)
        xx = s1 * c * c + s2 * s * s
        yy = s1 * s * s + s2 * c * c
        xy = (s1 - s2) * s * c
        zero = jnp.zeros_like(xx)
        return jnp.stack(
            [jnp.stack([xx, xy, zero], -1), jnp.stack([xy, yy, zero], -1), jnp.stack([zero, zero, s3], -1)],
            -2,
        )


class DimensionalShearState(eqx.Module):
    """A :class:`ShearState` with SI stresses and rates (``steady_shear_dimensional``).

    Fields:
        state: the dimensionless state.
        shear_modulus: µ [Pa].
        fluid_stress: σ_f = η0κ [Pa].
        shear_rate: κ [1/s], or ``None`` if only the fluid stress was given.
        principal_stresses: deviatoric elastic principal stresses [Pa] (body frame).
        von_mises_stress: σ_vM [Pa].
        viscous_shear_stress: interior viscous shear stress σ12 [Pa].
        tank_treading_frequency: ν [rad/s] (negative), or ``None`` without a shear rate.
    """

    state: ShearState
    shear_modulus: jax.Array
    fluid_stress: jax.Array
    shear_rate: jax.Array | None
    principal_stresses: jax.Array
    von_mises_stress: jax.Array
    viscous_shear_stress: jax.Array
    tank_treading_frequency: jax.Array | None


# ============================================================================================ shear: states


def _state_from_logs(l1, l2, l3, t, ca, w, phi, result, iterations) -> ShearState:
    """Outputs from ln α and t = ln tan θ; entries whose ``result`` is not successful become NaN (computed on
    the sphere)."""
    ok = result == RESULTS.successful
    zero = jnp.zeros_like(l1)
    l1, l2, l3, t = (jnp.where(ok, v, zero) for v in (l1, l2, l3, t))
    u = l1 - l2
    stretches = jnp.exp(jnp.stack([l1, l2, l3], axis=-1))
    inclination = jnp.arctan(jnp.exp(t))
    cosh_t = jnp.cosh(t)
    tank = -jnp.cosh(u + t) / (2.0 * cosh_t)  # (A.78): −[cosh u − sinh u cos 2θ]/2, cos 2θ = −tanh t
    logs = jnp.stack([l1, l2, l3], axis=-1)
    d_plane = jnp.tanh(0.5 * u)
    ordered = (l3 <= l1) & (l3 >= l2)  # always, in practice; then D is smooth (no max/min kinks at Ca = 0)
    d3 = jnp.where(ordered, d_plane, jnp.tanh(0.5 * (jnp.max(logs, axis=-1) - jnp.min(logs, axis=-1))))
    # outline seen along the gradient: semi-axes sqrt(α1² cos²θ + α2² sin²θ) (flow) and α3 (vorticity)
    log_flow = 0.5 * (jnp.logaddexp(2.0 * l1, 2.0 * l2 + 2.0 * t) - jnp.logaddexp(0.0, 2.0 * t))
    d_view = jnp.abs(jnp.tanh(0.5 * (log_flow - l3)))
    d12, d23, d31 = differences_from_logs(l1, l2, l3, w)
    principal = jnp.stack([(d12 - d31) / 3.0, (d23 - d12) / 3.0, (d31 - d23) / 3.0], axis=-1)
    vm = von_mises_from_differences(d12, d23, d31)
    positive = ca > 0
    vm_fluid = jnp.where(positive, vm / jnp.where(positive, ca, 1.0), SPHERE_STRESS_RATIO)
    viscous = -phi * tank * 2.0 * jnp.sinh(u)  # (α1² − α2²)/(α1α2) = 2 sinh u

    def mask(v):
        return jnp.where(ok[..., None] if v.ndim > ok.ndim else ok, v, jnp.nan)

    return ShearState(
        capillary_number=ca,
        w=w,
        viscosity_ratio=phi,
        stretches=mask(stretches),
        inclination=mask(inclination),
        tank_treading=mask(tank),
        taylor_deformation=mask(d3),
        taylor_deformation_shear_plane=mask(d_plane),
        taylor_deformation_flow_vorticity=mask(d_view),
        principal_stresses=mask(principal),
        von_mises=mask(vm),
        von_mises_per_fluid_stress=mask(vm_fluid),
        viscous_shear_stress=mask(viscous),
        result=result,
        iterations=iterations,
    )


def _linear_logs(ca, phi):
    """Linear theory (``roscoe.md`` §6.2), exact to first order: used below LINEAR_CAPILLARY."""
    return LINEAR_SLOPE * ca, -LINEAR_SLOPE * ca, jnp.zeros_like(ca), -0.5 * (3.0 + 2.0 * phi) * ca


def _pointwise_one(ca, w, phi, config):
    invalid = _invalid_shear_inputs(ca, w, phi)
    # an invalid point is solved at a harmless stand-in (the sphere), so it costs no iterations
    ca = jnp.where(invalid, 0.0, ca)
    w = jnp.where(invalid, 1.0, w)
    phi = jnp.where(invalid, 1.0, phi)
    tiny = ca < LINEAR_CAPILLARY
    log_ca = jnp.log(jnp.where(tiny, 1e-3, ca))
    z, iterations, converged = _shear.solve_pointwise(log_ca, w, phi, config)
    s, x = jnp.exp(z[0]), jnp.exp(z[1])
    l1, l2, l3 = s, -0.5 * s - x, x - 0.5 * s
    lin = _linear_logs(ca, phi)
    l1, l2, l3, t = (jnp.where(tiny, b, a) for a, b in zip((l1, l2, l3, z[2]), lin, strict=True))
    result = RESULTS.where(tiny | converged, RESULTS.successful, RESULTS.no_steady_state)
    result = invalid_if(result, invalid)
    iterations = jnp.where(tiny, 0, iterations)
    return l1, l2, l3, t, result, iterations


@eqx.filter_jit
def _steady_shear_compiled(ca, w, phi, config: _shear.ShearConfig, throw: bool):
    """States for flat (padded) arrays of Ca, w, φ."""
    l1, l2, l3, t, result, iterations = jax.vmap(lambda c, w_, p: _pointwise_one(c, w_, p, config))(
        ca, w, phi
    )
    state = _state_from_logs(l1, l2, l3, t, ca, w, phi, result, iterations)
    return raise_if_failed(state, state.result, throw)


def _check_shear_inputs(name, ca, w, phi):
    check_value(f"{_OWNER}.{name}", "capillary_number", ca, low=0.0)
    check_value(f"{_OWNER}.{name}", "w", w, low=0.0, high=1.0)
    check_value(f"{_OWNER}.{name}", "viscosity_ratio", phi, low=0.0)


def _raise_no_steady_state(name, state: ShearState):
    bad = ~np.asarray(state.converged)
    if not np.any(bad):
        return
    ca, w, phi = (
        np.broadcast_to(np.asarray(v), bad.shape)[bad]
        for v in (state.capillary_number, state.w, state.viscosity_ratio)
    )
    status = np.asarray(state.status)[bad]
    count = int(np.sum(bad))
    where = f"Ca = {ca[0]:g}, w = {w[0]:g}, viscosity_ratio = {phi[0]:g}" + (
        f" (and {count - 1} more)" if count > 1 else ""
    )
    if status[0] == STATUS_OUTSIDE_FAMILY:
        reason = "Ca lies beyond the largest stretch of the shape family; build it with a larger max_stretch"
    elif status[0] == STATUS_INVALID_PARAMETER:
        reason = "parameters outside their valid ranges (Ca >= 0, w in [0, 1], viscosity_ratio >= 0)"
    else:
        reason = (
            "no steady tank-treading state: for small w the branch has a maximum capillary number (a fold, e.g. "
            "Ca ≈ 0.846 for w = 0, viscosity_ratio = 1; see jaxprint.roscoe.capillary_number_limit)"
        )
    if np.asarray(ca).dtype == np.float32 and status[0] != STATUS_INVALID_PARAMETER:
        reason = (
            "no converged state in float32: the Roscoe solver needs float64 precision (enable "
            "jax.config.update('jax_enable_x64', True)); in float32 the Newton iteration stalls where float64 "
            "converges"
        )
    raise ValueError(f"{_OWNER}.{name}: {reason}; at {where}. Pass throw=False to get status fields instead")


def steady_shear(
    capillary_number: Float[ArrayLike, "*batch"],
    w: Float[ArrayLike, "*batch"] = 1.0,
    viscosity_ratio: Float[ArrayLike, "*batch"] = 1.0,
    *,
    tolerance: float = 1e-10,
    max_iterations: int = 50,
    duplication_steps: int = DUPLICATION_STEPS,
    throw: bool = True,
) -> ShearState:
    """Steady state of a Mooney–Rivlin cell in simple shear at capillary number Ca (Roscoe theory).

    Args:
        capillary_number: Ca = η0κ/µ = σ_f/µ >= 0 [-] (thesis (3.54)).
        w: Mooney–Rivlin weight in [0, 1] (1 = neo-Hookean) [-].
        viscosity_ratio: φ = η1/η0 >= 0 [-] (the thesis uses 1: the interior is the same liquid).
        tolerance: Newton stops after a step below this in the shape (relative changes of ln α1, of tan θ and
            of ln(α1^{-1/2}/α2) relative to ln α1); the error after that step is about its square
            (docs/benchmarks.md: 1e-4 still gives ~1e-8).
        max_iterations: cap on Newton iterations (continuation included).
        duplication_steps: Carlson duplication steps of the integrals (8: ~1e-16 for stretches in [1e-4, 1e4]).
        throw: raise ``ValueError`` (concrete inputs) or an ``equinox`` runtime error (under ``jit``, through
            :func:`jaxprint.results.raise_if_failed`) if some point is not successful; with ``throw=False`` read
            ``result`` (or ``converged``; outputs are NaN there).

    Traced inputs outside the ranges above give ``result = RESULTS.invalid_parameter`` (concrete ones raise
    ``ValueError``).

    The three inputs broadcast; each point is solved independently (continuation from the linear theory,
    ``jaxprint._roscoe.shear``). Below Ca = 1e-10 the linear theory is used. Jittable, vmappable,
    differentiable in Ca, w and φ (implicit differentiation). For many Ca at one w, :func:`steady_shear_curve`
    is about ten times faster (docs/benchmarks.md). Needs float64.
    """
    warn_if_float32(f"{_OWNER}.steady_shear")
    _check_shear_inputs("steady_shear", capillary_number, w, viscosity_ratio)
    check_value(f"{_OWNER}.steady_shear", "tolerance", tolerance, low=0.0, low_open=True)
    _check_int("max_iterations", max_iterations, 1)
    _check_int("duplication_steps", duplication_steps, 1)
    config = _shear.ShearConfig(int(duplication_steps), float(tolerance), int(max_iterations))
    ca, w, phi = (_as_float(v) for v in (capillary_number, w, viscosity_ratio))
    concrete = is_concrete(ca, w, phi)
    (ca, w, phi), shape, n = padded(ca, w, phi)
    state = unpad(_steady_shear_compiled(ca, w, phi, config, bool(throw) and not concrete), shape, n)
    if concrete and throw:
        _raise_no_steady_state("steady_shear", state)
    return state


def _fluid_inputs(name, shear_modulus, fluid_stress, viscosity, shear_rate):
    owner = f"{_OWNER}.{name}"
    check_value(owner, "shear_modulus", shear_modulus, low=0.0, low_open=True, unit="Pa")
    if fluid_stress is not None:
        if viscosity is not None:
            raise ValueError(f"{owner}: give 'fluid_stress' or 'viscosity' (with 'shear_rate'), not both")
        check_value(owner, "fluid_stress", fluid_stress, low=0.0, unit="Pa")
        if shear_rate is not None:
            check_value(owner, "shear_rate", shear_rate, low=0.0, unit="1/s")
        return _as_float(fluid_stress), None if shear_rate is None else _as_float(shear_rate)
    if viscosity is None or shear_rate is None:
        raise ValueError(
            f"{owner}: give 'fluid_stress' [Pa], or 'viscosity' [Pa s] together with 'shear_rate' [1/s]"
        )
    check_value(owner, "viscosity", viscosity, low=0.0, low_open=True, unit="Pa s")
    check_value(owner, "shear_rate", shear_rate, low=0.0, unit="1/s")
    return _as_float(viscosity) * _as_float(shear_rate), _as_float(shear_rate)


def _dimensional(state: ShearState, shear_modulus, fluid_stress, shear_rate) -> DimensionalShearState:
    mu = _as_float(shear_modulus)
    return DimensionalShearState(
        state=state,
        shear_modulus=mu,
        fluid_stress=fluid_stress,
        shear_rate=shear_rate,
        principal_stresses=mu[..., None] * state.principal_stresses,
        von_mises_stress=mu * state.von_mises,
        viscous_shear_stress=fluid_stress * state.viscous_shear_stress,
        tank_treading_frequency=None if shear_rate is None else shear_rate * state.tank_treading,
    )


def steady_shear_dimensional(
    shear_modulus,
    *,
    fluid_stress=None,
    viscosity=None,
    shear_rate=None,
    w=1.0,
    viscosity_ratio=1.0,
    **solver,
) -> DimensionalShearState:
    """Steady state from SI inputs: µ [Pa] and the fluid stress σ_f = η0κ [Pa], or η0 [Pa s] with κ [1/s].

    Ca = σ_f/µ (pub3 L10415). A shear rate (with either form) also gives the tank-treading frequency ν [rad/s].
    ``solver`` keywords go to :func:`steady_shear`. All inputs broadcast.
    """
    fluid_stress, shear_rate = _fluid_inputs(
        "steady_shear_dimensional", shear_modulus, fluid_stress, viscosity, shear_rate
    )
    mu = _as_float(shear_modulus)
    state = steady_shear(fluid_stress / mu, w, viscosity_ratio, **solver)
    return _dimensional(state, mu, fluid_stress, shear_rate)


# ============================================================================================= shape family


def shape_family(
    w=1.0,
    max_stretch=None,
    *,
    capillary_number=None,
    viscosity_ratio=1.0,
    nodes: int = FAMILY_NODES,
    duplication_steps: int = DUPLICATION_STEPS,
) -> ShapeFamily:
    """The w-only family of steady shapes α2(α1), α1 in [1, α1_max], as a Chebyshev interpolant.

    Give ``max_stretch`` = α1_max, or ``capillary_number`` (with the smallest ``viscosity_ratio`` it will be
    used with; α1 decreases with φ) to cover states up to that Ca; default: α1_max = 100 (covers the w = 0
    fold). ``nodes`` Chebyshev nodes (static): 48 give ~1e-13 for α1_max <~ 50, more for longer families
    (docs/benchmarks.md). Use with :func:`steady_shear_curve` and :func:`capillary_number_limit`.
    """
    warn_if_float32(f"{_OWNER}.shape_family")
    owner = f"{_OWNER}.shape_family"
    check_value(owner, "w", w, low=0.0, high=1.0)
    if jnp.ndim(w) != 0:
        raise ValueError(f"{owner}: 'w' must be a scalar (a family is one w; use jax.vmap for several)")
    _check_int("nodes", nodes, 4)
    _check_int("duplication_steps", duplication_steps, 1)
    if max_stretch is not None and capillary_number is not None:
        raise ValueError(f"{owner}: give 'max_stretch' or 'capillary_number', not both")
    if max_stretch is not None:
        check_value(owner, "max_stretch", max_stretch, low=1.0, low_open=True)
        s_max = jnp.log(_as_float(max_stretch))
    elif capillary_number is not None:
        check_value(owner, "capillary_number", capillary_number, low=0.0, low_open=True)
        check_value(owner, "viscosity_ratio", viscosity_ratio, low=0.0)
        s_max = _family_domain(
            _as_float(capillary_number), _as_float(w), _as_float(viscosity_ratio), duplication_steps
        )
    else:
        s_max = jnp.log(_as_float(FAMILY_FALLBACK_STRETCH))
    return _build_family_compiled(_as_float(w), s_max, int(nodes), int(duplication_steps))


def _family_domain(ca, w, phi, steps):
    """s_max covering Ca (from one pointwise solve, 2 % margin), or ln 100 where that finds no steady state."""
    state = steady_shear(ca, w, phi, duplication_steps=steps, throw=False)
    s = jnp.log(jnp.where(state.converged, state.stretches[..., 0], 1.0))
    return jax.lax.stop_gradient(
        jnp.where(state.converged, 1.02 * s + 0.01, jnp.log(FAMILY_FALLBACK_STRETCH))
    )


@eqx.filter_jit
def _build_family_compiled(w, s_max, nodes, steps):
    return _shear.build_family(w, s_max, nodes, steps)


@eqx.filter_jit
def _curve_compiled(family: ShapeFamily, ca_flat, phi_flat, tolerance: float, throw: bool):
    def one(c, p):
        invalid = _invalid_shear_inputs(c, family.w, p)
        c = jnp.where(invalid, 0.0, c)
        p = jnp.where(invalid, 1.0, p)
        tiny = c < LINEAR_CAPILLARY
        a, iterations, status = _shear.family_solve(family, jnp.log(jnp.where(tiny, 1e-3, c)), p, tolerance)
        s = jnp.exp(a)
        x = jnp.exp(family.log_x(a))
        t, _, _ = family._state(a, p)
        logs = (s, -0.5 * s - x, x - 0.5 * s, t)
        logs = tuple(jnp.where(tiny, b, v) for v, b in zip(logs, _linear_logs(c, p), strict=True))
        status = jnp.where(tiny, STATUS_CONVERGED, status)
        result = invalid_if(_result_from_status(status), invalid)
        result = fail_if(result, ~family.converged, RESULTS.outside_family)  # the family's shapes failed
        return (*logs, result, jnp.where(tiny, 0, iterations))

    l1, l2, l3, t, result, iterations = jax.vmap(one)(ca_flat, phi_flat)
    w = jnp.broadcast_to(family.w, ca_flat.shape)
    state = _state_from_logs(l1, l2, l3, t, ca_flat, w, phi_flat, result, iterations)
    return raise_if_failed(state, state.result, throw)


def steady_shear_curve(
    capillary_number,
    w=1.0,
    viscosity_ratio=1.0,
    *,
    family: ShapeFamily | None = None,
    nodes: int = FAMILY_NODES,
    tolerance: float = 1e-12,
    duplication_steps: int = DUPLICATION_STEPS,
    throw: bool = True,
) -> ShearState:
    """:func:`steady_shear` for many Ca at one w, through the shape family (a few µs per point).

    ``w`` must be a scalar; ``capillary_number`` and ``viscosity_ratio`` broadcast. Without a ``family`` one is
    built covering max(Ca) at min(φ) (one pointwise solve, then ``nodes`` shape solves). ``tolerance``: of the
    1-D Newton on ln ln α1 against the interpolant; the accuracy is otherwise that of the family (~1e-13 with
    48 nodes up to α1 ~ 50). A Ca above the maximum of the branch (w → 0 fold) gets
    ``RESULTS.no_steady_state``, one beyond the family ``RESULTS.outside_family``; traced Ca < 0, φ < 0 or a
    family with w outside [0, 1] give ``RESULTS.invalid_parameter``.
    """
    warn_if_float32(f"{_OWNER}.steady_shear_curve")
    owner = "steady_shear_curve"
    check_value(f"{_OWNER}.{owner}", "tolerance", tolerance, low=0.0, low_open=True)
    if family is None:
        if jnp.ndim(w) != 0:
            raise ValueError(f"{_OWNER}.{owner}: 'w' must be a scalar (use steady_shear for arrays of w)")
        _check_shear_inputs(owner, capillary_number, w, viscosity_ratio)
        ca, phi = _as_float(capillary_number), _as_float(viscosity_ratio)
        family = shape_family(
            w,
            capillary_number=jnp.maximum(jnp.max(ca), 1e-6),
            viscosity_ratio=jnp.min(phi),
            nodes=nodes,
            duplication_steps=duplication_steps,
        )
    else:
        if not isinstance(family, ShapeFamily):
            raise ValueError(f"{_OWNER}.{owner}: 'family' must come from jaxprint.roscoe.shape_family")
        _check_shear_inputs(owner, capillary_number, family.w, viscosity_ratio)
        ca, phi = _as_float(capillary_number), _as_float(viscosity_ratio)
    concrete = is_concrete(ca, phi, family)
    (ca, phi), shape, n = padded(ca, phi)
    state = unpad(_curve_compiled(family, ca, phi, float(tolerance), bool(throw) and not concrete), shape, n)
    if concrete and throw:
        _raise_no_steady_state(owner, state)
    return state


@eqx.filter_jit
def _limit_compiled(family, phi):
    return jax.vmap(lambda p: _shear.family_limit(family, p)[0])(phi.reshape(-1)).reshape(phi.shape)


def capillary_number_limit(
    w=0.0, viscosity_ratio=1.0, *, family: ShapeFamily | None = None, nodes: int = FAMILY_NODES
):
    """Largest Ca with a steady tank-treading state on the branch from the sphere (the fold), or ``inf``.

    For small w the map α1 → Ca has a maximum, e.g. Ca_max ≈ 0.846 at α1 ≈ 12.2 for w = 0, φ = 1 (``roscoe.md``
    §4.1); for w >~ 0.02 (φ = 1) and for saturating viscosity ratios there is none (``inf``) within the family
    (default α1 <= 100 with ``nodes`` = 48: ~1e-12). ``viscosity_ratio`` may be an array; ``w`` a scalar.
    """
    if family is None:
        family = shape_family(w, FAMILY_FALLBACK_STRETCH, nodes=nodes)
    check_value(f"{_OWNER}.capillary_number_limit", "viscosity_ratio", viscosity_ratio, low=0.0)
    return jnp.exp(_limit_compiled(family, _as_float(viscosity_ratio)))
