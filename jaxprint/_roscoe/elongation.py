"""Steady elongation of a cell with a rigid boundary (Jeffery/Roscoe): pub3 eq. (18), (S-49)–(S-53).

Undisturbed flow v′ = ξ(x1, −x2/2, −x3/2), particle boundary at rest, α2 = α3 = α1^{-1/2}. The balance of the
normal stress differences (S-53), 2η0ξ/g″2 = σ11 − σ22, with σ̄_elong = √3 η0 |ξ| (pub3 (17) for a Newtonian
liquid; for a shear-thinning ink η at the strain rate √3|ξ|) reads

    (2/√3) σ̄_elong/µ = | N(α1; w) | g″2(α1),    N = (σ1 − σ2)/µ = w(α1² − 1/α1) + (1 − w)(α1 − 1/α1²),

the Mooney–Rivlin generalisation of pub3 (18) (w = 1), where g″2 = ∫ λ dλ/((1/α1 + λ)²(α1² + λ)^{3/2})
(the fluid side does not depend on the constitutive law). Branches: ``"tensile"`` α1 > 1 (ξ > 0, uniaxial
extension, as (18) is printed) and ``"compressive"`` α1 < 1 (ξ < 0: axial compression and radial extension, the
centre-line flow at the nozzle exit, ``nozzle_exit.md`` §4.2).

With q = |ln α1| the right-hand side h(q) rises from 0; where it has a maximum, no steady state exists for a
larger stress (pub3 L12301: "a stable solution can not be found for very high elongational rates"). For w = 1
the limits are σ̄/µ < 0.5774 (tensile, α1 ≈ 4.10) and < 0.4962 (compressive, α1 ≈ 0.259) (``roscoe.md`` §7);
for the compressive branch of a Mooney–Rivlin cell with w <~ 0.95 h grows without bound (the µ2 term stiffens
in compression), so every stress has a steady state there (checked here against mpmath quadrature for
w = 0.9, 0.5, 0 up to α1 = 1e-6). The solution is the root on the rising part, 0 < q < q_max (the branch
connected to the undeformed sphere), within α1 ∈ [1e-4, 1e4].
"""

from __future__ import annotations

import functools
from typing import Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._numerics import check_value, is_concrete, warn_if_float32
from ..results import RESULTS, invalid_if, raise_if_failed
from .jeffery import DUPLICATION_STEPS, integrals_from_squares
from .shear import STATUS_CONVERGED, STATUS_NO_STEADY_STATE, padded, status_code, unpad

__all__ = ["ElongationState", "steady_elongation", "elongation_limit"]

_OWNER = "jaxprint.roscoe"
#: (2/√3): σ̄_elong = √3 η0 |ξ| turns 2η0|ξ| into (2/√3) σ̄_elong.
_TWO_OVER_SQRT3 = 2.0 / float(np.sqrt(3.0))
#: Largest |ln α1| considered (α1 in [1e-4, 1e4]).
MAX_LOG_STRETCH = float(np.log(1e4))
#: Samples of h(q) on (0, MAX_LOG_STRETCH] used to locate its first maximum.
_LIMIT_SAMPLES = 96
Branch = Literal["compressive", "tensile"]
_SIGNS = {"tensile": 1.0, "compressive": -1.0}


class ElongationState(eqx.Module):
    """Steady state of a cell in uniaxial elongational flow with a rigid boundary (pub3 eq. (18)).

    Fields:
        stress_ratio: σ̄_elong/µ [-] (the input; σ̄_elong of pub3 (17)).
        w: Mooney–Rivlin weight [-].
        stretches: (α1, α2, α3) = (α1, α1^{-1/2}, α1^{-1/2}) [-], α1 along the flow axis.
        principal_stresses: deviatoric elastic stresses σ_ii/µ [-]; for w = 1, (2, −1, −1)(α1² − 1/α1)/3 (S-60).
        von_mises: σ_vM/µ = |σ11 − σ22|/µ [-].
        limit: the largest σ̄_elong/µ with a steady state on this branch [-] (``inf`` if h has no maximum for
            α1 in [1e-4, 1e4]).
        result: :class:`jaxprint.results.RESULTS` item per point: ``successful``, ``no_steady_state`` (beyond
            ``limit``) or ``invalid_parameter`` (traced σ̄_elong/µ < 0, w outside [0, 1], or non-finite);
            outputs NaN wherever it is not ``successful``.
        branch: ``"compressive"`` or ``"tensile"`` (static).

    Properties: ``converged`` (``result == RESULTS.successful``) and the legacy integer ``status`` (0, 1 no
    steady state, 3 invalid parameter; ``jaxprint._roscoe.shear.status_code``).
    """

    stress_ratio: jax.Array
    w: jax.Array
    stretches: jax.Array
    principal_stresses: jax.Array
    von_mises: jax.Array
    limit: jax.Array
    result: RESULTS
    branch: str = eqx.field(static=True)

    @property
    def converged(self) -> jax.Array:
        """Boolean array: ``result == RESULTS.successful``."""
        return self.result == RESULTS.successful

    @property
    def status(self) -> jax.Array:
        """Legacy integer status: 0 successful, 1 no steady state, 3 invalid parameter."""
        return status_code(self.result)


def _balance(q, w, sign, steps):
    """h(q) = sign·N(ℓ)·g″2(ℓ), ℓ = sign·q: the right-hand side of (18) (>= 0 on the branch)."""
    ell = sign * q
    x1, x2 = jnp.exp(2.0 * ell), jnp.exp(-ell)
    _, _, (_, gpp2, _) = integrals_from_squares(x1, x2, x2, steps)
    n = 2.0 * jnp.sinh(1.5 * ell) * (w * jnp.exp(0.5 * ell) + (1.0 - w) * jnp.exp(-0.5 * ell))
    return sign * n * gpp2


def _slope(q, w, sign, steps):
    return jax.jvp(lambda q_: _balance(q_, w, sign, steps), (q,), (jnp.ones_like(q),))


def _limit_position(w, sign, steps):
    """(q_max, exists): the first maximum of h on (0, MAX_LOG_STRETCH], by bisection on the sign of h′.

    The samples bracket the maximum within one grid step; 45 bisections on h′ (first derivatives only, which
    keeps the compiled program small) then locate it to ~1e-14 in q.
    """
    grid = jnp.linspace(MAX_LOG_STRETCH / _LIMIT_SAMPLES, MAX_LOG_STRETCH, _LIMIT_SAMPLES)
    values = jax.vmap(lambda q: _balance(q, w, sign, steps))(grid)
    rising = jnp.concatenate([values[1:] > values[:-1], jnp.zeros(1, bool)])
    first = jnp.argmin(rising)
    exists = first < _LIMIT_SAMPLES - 1
    lo = grid[jnp.maximum(first - 1, 0)]
    hi = grid[jnp.minimum(first + 1, _LIMIT_SAMPLES - 1)]

    def bisect(_, bounds):
        lo, hi = bounds
        mid = 0.5 * (lo + hi)
        up = _slope(mid, w, sign, steps)[1] > 0
        return jnp.where(up, mid, lo), jnp.where(up, hi, mid)

    lo, hi = jax.lax.fori_loop(0, 45, bisect, (lo, hi))
    q = 0.5 * (lo + hi)
    return jax.lax.stop_gradient(jnp.where(exists, q, MAX_LOG_STRETCH)), exists


def _root(target, w, sign, steps, top):
    """q in (0, top] with h(q) = target: Newton kept inside the sign bracket (h rises on the branch)."""
    q0 = jnp.clip(1.25 * target, 1e-300, 0.9 * top)  # linear theory: h ≈ 0.8 q

    def cond(state):
        _, _, _, step, i = state
        return (jnp.abs(step) > 1e-14 * (1.0 + state[0])) & (i < 100)

    def body(state):
        q, lo, hi, _, i = state
        value, slope = _slope(q, w, sign, steps)
        f = value - target
        lo = jnp.where(f < 0, q, lo)
        hi = jnp.where(f > 0, q, hi)
        newton = q - f / slope
        ok = (slope > 0) & jnp.isfinite(newton) & (newton >= lo) & (newton <= hi)
        q_new = jnp.where(f == 0, q, jnp.where(ok, newton, 0.5 * (lo + hi)))
        step = jnp.where(hi - lo <= 1e-15 * (1.0 + q), 0.0, q_new - q)
        return q_new, lo, hi, step, i + 1

    zero = jnp.zeros_like(q0)
    q, *_ = jax.lax.while_loop(cond, body, (q0, zero, top + zero, zero + 1.0, 0))
    return q


@functools.partial(jax.custom_jvp, nondiff_argnums=(2, 3))
def _solve(target, w, sign, steps):
    """(q, limit h_max or inf, status, q_max) for one target (2/√3)σ̄/µ."""
    q_top, exists = _limit_position(w, sign, steps)
    h_top = _balance(q_top, w, sign, steps)
    feasible = target < h_top
    q = _root(jnp.where(feasible, target, 0.5 * h_top), w, sign, steps, q_top)
    q = jnp.where(target > 0, q, 0.0)
    limit = jnp.where(exists, h_top, jnp.inf)
    status = jnp.where(feasible, STATUS_CONVERGED, STATUS_NO_STEADY_STATE)
    return q, limit, status, q_top


@_solve.defjvp
def _solve_jvp(sign, steps, primals, tangents):
    target, w = primals
    d_target, d_w = tangents
    q, limit, status, q_top = _solve(target, w, sign, steps)
    ok = (status == STATUS_CONVERGED) & (q > 0)
    _, slope = _slope(q, w, sign, steps)
    _, d_h = jax.jvp(lambda w_: _balance(q, w_, sign, steps), (w,), (d_w,))
    d_q = jnp.where(ok, (d_target - d_h) / jnp.where(ok, slope, 1.0), jnp.where(q > 0, 0.0, 1.25 * d_target))
    # envelope theorem: h′(q_max) = 0, so d h_max/dw = ∂h/∂w at q_max
    _, d_limit = jax.jvp(lambda w_: _balance(q_top, w_, sign, steps), (w,), (d_w,))
    d_limit = jnp.where(jnp.isfinite(limit), d_limit, 0.0)
    float0 = np.zeros(np.shape(status), dtype=jax.dtypes.float0)
    return (q, limit, status, q_top), (d_q, d_limit, float0, jnp.zeros_like(q_top))


@eqx.filter_jit
def _elongation_compiled(ratio, w, sign: float, steps: int, branch: str, throw: bool):
    """States for flat (padded) arrays of σ̄/µ and w."""

    def one(r, w_):
        invalid = ~(jnp.isfinite(r) & jnp.isfinite(w_) & (r >= 0) & (w_ >= 0) & (w_ <= 1))
        # an invalid point is solved at a harmless stand-in (the undeformed neo-Hookean cell)
        q, limit, status, _ = _solve(
            _TWO_OVER_SQRT3 * jnp.where(invalid, 0.0, r), jnp.where(invalid, 1.0, w_), sign, steps
        )
        result = RESULTS.where(status == STATUS_CONVERGED, RESULTS.successful, RESULTS.no_steady_state)
        return q, limit, invalid_if(result, invalid)

    q, limit, result = jax.vmap(one)(ratio, w)
    ok = result == RESULTS.successful
    ell = jnp.where(ok, sign * q, 0.0)
    stretches = jnp.exp(jnp.stack([ell, -0.5 * ell, -0.5 * ell], axis=-1))
    n = 2.0 * jnp.sinh(1.5 * ell) * (w * jnp.exp(0.5 * ell) + (1.0 - w) * jnp.exp(-0.5 * ell))  # σ11 − σ22
    principal = jnp.stack([2.0 * n / 3.0, -n / 3.0, -n / 3.0], axis=-1)
    state = ElongationState(
        stress_ratio=ratio,
        w=w,
        stretches=jnp.where(ok[..., None], stretches, jnp.nan),
        principal_stresses=jnp.where(ok[..., None], principal, jnp.nan),
        von_mises=jnp.where(ok, jnp.abs(n), jnp.nan),
        limit=limit / _TWO_OVER_SQRT3,
        result=result,
        branch=branch,
    )
    return raise_if_failed(state, state.result, throw)


def _check_branch(name, branch):
    if branch not in _SIGNS:
        raise ValueError(f"{_OWNER}.{name}: unknown branch {branch!r}; valid: 'compressive', 'tensile'")
    return _SIGNS[branch]


def steady_elongation(
    stress_ratio,
    w=1.0,
    *,
    branch: Branch = "compressive",
    duplication_steps: int = DUPLICATION_STEPS,
    throw: bool = True,
) -> ElongationState:
    """Steady stretch of a cell in elongational flow: pub3 eq. (18) for σ̄_elong/µ (both branches).

    Args:
        stress_ratio: σ̄_elong/µ >= 0 [-], with σ̄_elong = η(√3|ξ|)·√3|ξ| (pub3 (17)).
        w: Mooney–Rivlin weight in [0, 1] (pub3: 1).
        branch: ``"compressive"`` (α1 < 1, the nozzle exit) or ``"tensile"`` (α1 > 1, (18) as printed).
        throw: raise (``ValueError`` for concrete inputs; an ``equinox`` runtime error under ``jit``, through
            :func:`jaxprint.results.raise_if_failed`) if some point is not successful; with ``throw=False`` read
            ``result`` (the outputs are NaN there). Traced inputs outside their ranges give
            ``RESULTS.invalid_parameter``.

    Broadcasts ``stress_ratio`` and ``w``; jittable, vmappable, differentiable (implicit differentiation).
    Linear regime α1 ≈ 1 ± (5/2)η0|ξ|/µ. Needs float64.
    """
    warn_if_float32(f"{_OWNER}.steady_elongation")
    sign = _check_branch("steady_elongation", branch)
    check_value(f"{_OWNER}.steady_elongation", "stress_ratio", stress_ratio, low=0.0)
    check_value(f"{_OWNER}.steady_elongation", "w", w, low=0.0, high=1.0)
    if (
        isinstance(duplication_steps, bool)
        or not isinstance(duplication_steps, int | np.integer)
        or duplication_steps < 1
    ):
        raise ValueError(
            f"{_OWNER}: parameter 'duplication_steps' = {duplication_steps!r} must be an integer >= 1"
        )
    ratio, w_ = (jnp.asarray(v, dtype=jnp.result_type(float)) for v in (stress_ratio, w))
    concrete = is_concrete(ratio, w_)
    (ratio, w_), shape, n = padded(ratio, w_)
    state = _elongation_compiled(
        ratio, w_, sign, int(duplication_steps), branch, bool(throw) and not concrete
    )
    state = unpad(state, shape, n)
    ratio = ratio[:n].reshape(shape)
    if concrete and throw and not np.all(np.asarray(state.converged)):
        bad = ~np.asarray(state.converged)
        r = np.broadcast_to(np.asarray(ratio), bad.shape)[bad][0]
        lim = np.broadcast_to(np.asarray(state.limit), bad.shape)[bad][0]
        raise ValueError(
            f"{_OWNER}.steady_elongation: no steady {branch} state for stress_ratio = {r:g}: above the existence "
            f"limit {lim:.6g} of pub3 eq. (18) (the stationary theory predicts unbounded strain). Pass "
            "throw=False to get status fields instead"
        )
    return state


def elongation_limit(w=1.0, *, branch: Branch = "compressive", duplication_steps: int = DUPLICATION_STEPS):
    """Largest σ̄_elong/µ with a steady state of pub3 eq. (18) on a branch (``inf`` where h has no maximum).

    w = 1: 0.4962 (compressive, at α1 ≈ 0.259) and 0.5774 (tensile, α1 ≈ 4.10) (``roscoe.md`` §7).
    """
    sign = _check_branch("elongation_limit", branch)
    check_value(f"{_OWNER}.elongation_limit", "w", w, low=0.0, high=1.0)
    w_ = jnp.asarray(w, dtype=jnp.result_type(float))
    return _limit_compiled(w_, sign, int(duplication_steps))


@eqx.filter_jit
def _limit_compiled(w, sign: float, steps: int):
    def one(w_):
        q, exists = _limit_position(w_, sign, steps)
        return jnp.where(exists, _balance(q, w_, sign, steps) / _TWO_OVER_SQRT3, jnp.inf)

    return jax.vmap(one)(w.reshape(-1)).reshape(w.shape)
