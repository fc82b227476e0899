"""Pipe flow of yield-stress inks in closed form (the internals of ``pipe.solve`` for ``HerschelBulkley``,
``Bingham`` and ``Casson``; ``docs/pipe.md`` "Yield-stress inks").

Every quantity is an integral of the inverse flow curve γ̇(σ) over the yielded stress range [σ_y, σ_w]
(Rabinowitsch–Mooney, ``pipe.md`` §2.11; γ̇ = 0 below σ_y):

    I_p(s) = ∫_{σ_y}^{σ_y + s} σ^p γ̇(σ) dσ,   p = 0, 1, 2,   s = σ − σ_y >= 0 the excess stress,

    Q = π A³ I_2(S)/σ_w³,   u_max = A I_0(S)/σ_w,   γ̄ = 2 I_1(S)/σ_w²,   S = σ_w − σ_y,
    u(r) = A (I_0(S) − I_0(s_r))/σ_w,   ∫_0^r r′² γ̇ dr′ = (A/σ_w)³ I_2(s_r),   s_r = σ_w r/A − σ_y.

For both models I_p is a finite sum of positive terms in the excess stress (no cancellation as σ_w → σ_y):

* Herschel–Bulkley, γ̇ = (s/m)^k with k = 1/n:
  I_p(s) = γ̇(s) s Σ_j C(p, j) σ_y^(p−j) s^j/(j + k + 1).
* Casson, γ̇ = (√σ − √σ_y)²/η_c; with σ = (a + y)², a = √σ_y, y = s/(√(σ_y + s) + a):
  I_p(s) = (2/η_c) Σ_j C(2p+1, j) a^(2p+1−j) y^(j+3)/(j + 3).

The excess stress S is the primary variable: a pressure drive gives S = σ_w − σ_y (S <= 0: no flow), the
flow-rate drive solves ln Q(S) = ln Q* for ln S (Newton; ln Q is close to linear in ln S, slope between k and
k + 3 for Herschel–Bulkley, so the iteration is safe right down to the yield stress), differentiated
implicitly. Every expression masks the plug / no-flow side with a double ``where`` so values and gradients
stay finite at the plug edge.
"""

from __future__ import annotations

from math import comb

import jax
import jax.numpy as jnp
import numpy as np

from .._numerics import safe_pow
from ..rheology import AbstractInk, Casson, HerschelBulkley

__all__ = [
    "YIELD_STRESS_INKS",
    "is_yield_stress_ink",
    "yield_fields",
    "yield_velocity",
    "yield_inner_flow",
    "yield_shear_rate",
    "local_excess",
    "excess_shear_rate",
    "stress_integral",
    "log_excess_for_flow_rate",
]

#: The ink types whose pipe flow has a plug (closed forms below).
YIELD_STRESS_INKS = (HerschelBulkley, Casson)
_MAX_ITERATIONS = 100


def is_yield_stress_ink(ink: AbstractInk) -> bool:
    """True for the ink types handled here (static: decided on the type, at trace time)."""
    return isinstance(ink, YIELD_STRESS_INKS)


def _masked(s):
    """(s > 0, s where positive else 1): the double-``where`` stand-in for the plug side."""
    positive = s > 0
    return positive, jnp.where(positive, s, 1.0)


def _casson_root(ink: Casson, s):
    """y = √(σ_y + s) − √σ_y = s/(√(σ_y + s) + √σ_y) for s > 0 (0 on the plug side)."""
    positive, s_safe = _masked(s)
    y = s_safe / (jnp.sqrt(ink.tau_y + s_safe) + jnp.sqrt(ink.tau_y))
    return positive, jnp.where(positive, y, 0.0)


def excess_shear_rate(ink: AbstractInk, s):
    """γ̇ at the stress σ_y + s [1/s] (0 for s <= 0), computed from the excess stress s [Pa]."""
    if isinstance(ink, HerschelBulkley):
        positive, s_safe = _masked(s)
        return jnp.where(positive, safe_pow(s_safe / ink.m, 1.0 / ink.n), 0.0)
    positive, y = _casson_root(ink, s)
    return jnp.where(positive, y**2 / ink.eta_c, 0.0)


def stress_integral(ink: AbstractInk, s, p: int):
    """I_p(s) = ∫_{σ_y}^{σ_y + s} σ^p γ̇(σ) dσ for the static power p (0 for s <= 0)."""
    tau_y = ink.yield_stress()
    if isinstance(ink, HerschelBulkley):
        k = 1.0 / ink.n
        positive, s_safe = _masked(s)
        total = sum(comb(p, j) * tau_y ** (p - j) * s_safe**j / (j + k + 1.0) for j in range(p + 1))
        value = excess_shear_rate(ink, s_safe) * s_safe * total
        return jnp.where(positive, value, 0.0)
    positive, y = _casson_root(ink, s)
    a = jnp.sqrt(tau_y)
    q = 2 * p + 1
    total = sum(comb(q, j) * a ** (q - j) * y ** (j + 3) / (j + 3.0) for j in range(q + 1))
    return jnp.where(positive, 2.0 * total / ink.eta_c, 0.0)


def yield_fields(ink: AbstractInk, excess, radius):
    """(Q, u_max, γ̇_w, γ̄, η̄, plug radius) for the excess wall stress S = σ_w − σ_y [Pa] (S <= 0: no flow:
    zeros, η̄ = inf, plug radius = A)."""
    tau_y = ink.yield_stress()
    flowing, s = _masked(excess)
    tau_w = tau_y + s
    q = jnp.pi * radius**3 * stress_integral(ink, s, 2) / tau_w**3
    u_max = radius * stress_integral(ink, s, 0) / tau_w
    mean_rate = 2.0 * stress_integral(ink, s, 1) / tau_w**2
    rate_w = excess_shear_rate(ink, s)
    # area average of η: infinite over a plug of positive area; without a yield stress the power law's
    # 2 η_w n/(3n − 1) (inf for n <= 1/3, thesis (3.17) / pipe.md §2.7), resp. η_c for a Casson ink
    if isinstance(ink, HerschelBulkley):
        n = ink.n
        thin = n > 1.0 / 3.0
        eta_w = tau_w / jnp.where(rate_w > 0, rate_w, 1.0)
        without_plug = jnp.where(thin, 2.0 * eta_w * n / jnp.where(thin, 3.0 * n - 1.0, 1.0), jnp.inf)
    else:
        without_plug = ink.eta_c + jnp.zeros_like(tau_w)
    mean_eta = jnp.where(flowing & (tau_y <= 0), without_plug, jnp.inf)
    plug = jnp.where(flowing, radius * tau_y / tau_w, radius)
    zero = jnp.zeros_like(q)
    q, u_max, rate_w, mean_rate = (jnp.where(flowing, v, zero) for v in (q, u_max, rate_w, mean_rate))
    return (q, u_max, rate_w, mean_rate, mean_eta), jnp.minimum(plug, radius)


def local_excess(ink: AbstractInk, beta, radius, r):
    """(S, s_r): the excess wall stress S = βA − σ_y and the local excess s_r = S − β(A − r) [Pa] (<= 0 in the
    plug). Formed as a difference from the wall, s_r is accurate to rounding of S, not of βr ≈ σ_y (which
    would cost a factor σ_y/S next to the yield stress)."""
    excess = beta * radius - ink.yield_stress()
    return excess, excess - beta * (radius - r)


def yield_shear_rate(ink: AbstractInk, beta, radius, r):
    """γ̇(r) [1/s] at radii r [m]: γ̇(β r) in the sheared layer, exactly 0 in the plug."""
    return excess_shear_rate(ink, local_excess(ink, beta, radius, r)[1])


def yield_velocity(ink: AbstractInk, beta, radius, r):
    """u(r) [m/s] = ∫_r^A γ̇(β r′) dr′ at radii r [m] (= u_max in the plug, 0 at the wall), in forms that keep
    full relative precision near the wall: u_max (1 − (s_r/S)^(k+1)) with expm1/log1p for Herschel–Bulkley,
    the factored difference of the quartic in √σ for Casson."""
    tau_y = ink.yield_stress()
    excess, s_r = local_excess(ink, beta, radius, r)
    flowing, excess = _masked(excess)
    tau_w = tau_y + excess  # as in yield_fields, so that the plug moves at exactly its u_max
    drop = beta * (radius - r)  # σ_w − σ(r) >= 0
    if isinstance(ink, HerschelBulkley):
        u_max = radius * stress_integral(ink, excess, 0) / tau_w
        x = drop / excess  # (S − s_r)/S; >= 1 in the plug
        sheared = x < 1.0
        x_safe = jnp.where(sheared, x, 0.0)
        fraction = -jnp.expm1((1.0 / ink.n + 1.0) * jnp.log1p(-x_safe))
        u = u_max * jnp.where(sheared, fraction, 1.0)
    else:
        a = jnp.sqrt(tau_y)
        _, delta = _casson_root(ink, excess)
        sheared, y = _casson_root(ink, s_r)
        sigma_r = tau_y + jnp.where(sheared, s_r, 0.0)
        # δ − y = √σ_w − √σ(r) in the sheared layer, δ in the plug
        gap = jnp.where(sheared, drop / (jnp.sqrt(tau_w) + jnp.sqrt(sigma_r)), delta)
        factor = a * (delta**2 + delta * y + y**2) / 3.0 + (delta + y) * (delta**2 + y**2) / 4.0
        u = 2.0 * gap * factor / (ink.eta_c * beta)
    return jnp.where(flowing, u, 0.0)


def yield_inner_flow(ink: AbstractInk, beta, radius, r):
    """∫_0^r r′² γ̇(β r′) dr′ [m³/s] (0 inside the plug), for the partial flow rate."""
    return stress_integral(ink, local_excess(ink, beta, radius, r)[1], 2) / beta**3


# ---------------------------------------------------------------------------------------- flow-rate drive


def _log_flow_rate_and_slope(ink, log_excess, radius):
    """ln Q(S) and d ln Q/d ln S = (π A³ γ̇_w/Q − 3) S/σ_w (the Rabinowitsch–Mooney slope in ln σ_w times
    d ln σ_w/d ln S)."""
    s = jnp.exp(log_excess)
    (q, _, rate_w, _, _), _ = yield_fields(ink, s, radius)
    tau_w = ink.yield_stress() + s
    return jnp.log(q), (jnp.pi * radius**3 * rate_w / q - 3.0) * s / tau_w


def _solve_log_excess(ink, radius, q_target):
    """Safeguarded Newton on ln Q(S) = ln Q* in x = ln S; returns (ln S, iterations)."""
    log_target = jnp.log(q_target)
    # first guess: the stress excess at the apparent wall shear rate 4Q/(πA³) (a Newtonian-like estimate)
    apparent = 4.0 * q_target / (jnp.pi * radius**3)
    guess = ink._excess_stress(apparent)
    x0 = jnp.log(jnp.where(guess > 0, guess, 1.0))
    x0 = jnp.where(jnp.isfinite(x0), x0, 0.0)

    def body(state):
        x, lo, hi, _, it = state
        f, df = _log_flow_rate_and_slope(ink, x, radius)
        f = f - log_target
        lo = jnp.where(f < 0, x, lo)
        hi = jnp.where(f > 0, x, hi)
        step = jnp.clip(-f / df, -10.0, 10.0)
        candidate = x + step
        inside = (candidate >= lo) & (candidate <= hi) & jnp.isfinite(candidate)
        bisect = 0.5 * (lo + hi)
        x_new = jnp.where(f == 0, x, jnp.where(inside, candidate, bisect))
        return x_new, lo, hi, x_new - x, it + 1

    def cond(state):
        x, _, _, step, it = state
        return jnp.any(jnp.abs(step) > 1e-9 * (1.0 + jnp.abs(x))) & (it < _MAX_ITERATIONS)

    inf = jnp.full_like(x0, jnp.inf)
    x, _, _, _, iterations = jax.lax.while_loop(cond, body, (x0, -inf, inf, inf, 0))
    for _ in range(2):  # quadratic convergence: two plain Newton steps reach machine precision
        f, df = _log_flow_rate_and_slope(ink, x, radius)
        x = jnp.where(jnp.isfinite((f - log_target) / df), x - (f - log_target) / df, x)
    return x, iterations + 2


@jax.custom_jvp
def log_excess_for_flow_rate(ink, radius, q_target):
    """(ln S, iterations) with Q(S) = Q*, S = σ_w − σ_y > 0 the excess wall stress [Pa]; differentiable in
    the ink, the radius and Q* by the implicit function theorem."""
    return _solve_log_excess(ink, radius, q_target)


@log_excess_for_flow_rate.defjvp
def _log_excess_for_flow_rate_jvp(primals, tangents):
    ink, radius, q_target = primals
    d_ink, d_radius, d_q = tangents
    log_excess, iterations = log_excess_for_flow_rate(ink, radius, q_target)

    # F(ln S, θ, A) = ln Q(S; θ, A) − ln Q* = 0  =>  d ln S = (dQ*/Q* − ∂F/∂θ dθ − ∂F/∂A dA)/(∂F/∂ ln S)
    def log_q(ink_, radius_):
        return _log_flow_rate_and_slope(ink_, log_excess, radius_)[0]

    _, d_log_q = jax.jvp(log_q, (ink, radius), (d_ink, d_radius))
    slope = _log_flow_rate_and_slope(ink, log_excess, radius)[1]
    d_log_excess = (d_q / q_target - d_log_q) / slope
    return (log_excess, iterations), (
        d_log_excess,
        np.zeros(np.shape(iterations), dtype=jax.dtypes.float0),
    )
