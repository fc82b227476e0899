"""Roscoe theory of a Mooney–Rivlin cell in simple shear: residuals, the pointwise solver, shape families.

Private numerics behind :mod:`jaxprint.roscoe` (``roscoe.md`` §3–§6). Notation: Ca = η0κ/µ, w the neo-Hookean
weight of the Mooney–Rivlin law, φ = η1/η0 the viscosity ratio, α1 > 1 > α2 the in-plane stretches, α3 the
vorticity stretch, θ the inclination of the major axis.

**Unknowns.** The canonical branch α1 > 1 > α2, α2 < α3, 0 < θ < π/4 (``roscoe.md`` §4) is mapped onto all of
R³ by

    s = ln α1 = e^a,   x = ln(α1^{-1/2}/α2) = e^b,   tan θ = e^t,

so ln α2 = −s/2 − x, ln α3 = x − s/2, u = ln(α1/α2) = 3s/2 + x. No Newton iterate can leave the branch or
reach its images (α1 ↔ α2, θ + π/2), and the sphere is the smooth limit a, b → −∞, t → 0.

**Equations** (all evaluated without cancellation, in terms of u, c = ln α3 and p = α1α2 = e^{−c}):

    r1 = N2/N1 − (g″1 − g″2)/(g″1 + g″2)                          (A.105): (A.92)/(A.91), θ and Ca eliminated
    r2 = ln(5 Ca) + ln I − ln N1 − ln cosh t                      (A.91)/(A.108), sin 2θ = 1/cosh t
    r3 = 2(t + u) − ln(1+y) + ln(1−y)   (φ <= 2)                   (A.107), rewritten (below)
       = (1+y) e^{−(t+u)} − (1−y) e^{t+u}   (φ > 2, where 1 + y may change sign)

with N1 = (σ1−σ2)/µ = 2 sinh u [w p + (1−w)/p] (A.88), N2 = (σ1+σ2−2σ3)/µ with the corrected sign of the (1−w)
term (A.89, ``roscoe.md`` §3.6), I = 2(g″1+g″2)/(5Σ″) (A.72).

**The inclination, rewritten.** Inserting K = (α1²+α2²)/(5g′3α1²α2²) into (A.107) and using
(α1² − α2²) g′3 = g2 − g1 gives the closed form (derived here; it reproduces every θ of the spec's tables)

    tan²θ = (α2/α1)² (1 + y)/(1 − y),   y = (1 − φ)(g2 − g1)/2,

so 1 ± y are combinations of positive integrals ((φ g1 + (2−φ) g2 + g3)/2 and ((2−φ) g1 + φ g2 + g3)/2, since
g1 + g2 + g3 = 2). For φ = 1, tan θ = α2/α1. A steady state needs |y| < 1. For φ > 1 the bound 1 + y → 0 is
approached as Ca → ∞: the shape saturates (like a viscous drop) while θ → 0, so steady states exist for every
Ca. [This corrects ``roscoe.md`` §4.1, which reads a coarse α1 grid as "no steady state above Ca ≈ 0.35" for
φ = 5: Ca(α1) diverges like (α1* − α1)^{-1/2} at α1* ≈ 1.3707, between the grid points.]

**Solvers.**

* *Pointwise* (any arrays of Ca, w, φ): Newton's method on (a, b, t) with an exact Jacobian (forward mode in
  a and b, the t column in closed form) inside a predictor–corrector continuation in ln Ca. It starts at
  min(Ca, 0.2) from the linear theory (``roscoe.md`` §6.2), below every fold; once the corrector step is below
  0.05 the target advances by at most 1 in ln Ca and at most 0.7 in a along the branch tangent (so the path
  creeps up to a fold instead of jumping to the upper branch), and the Newton step at the new target is the
  Euler predictor plus the corrector (r2 is linear in ln Ca). A step is at most 1 in max norm. The loop stops
  after a step below ``tolerance`` in the shape (relative in ln α1 and tan θ, and for x relative to ln α1; the
  error after it is about its square), or when the steps stop contracting below 1e-7 (the rounding floor of
  extreme shapes). A converged state must lie on the lower branch (α1 grows with Ca). Implicit
  differentiation (``jax.custom_jvp``): dz = −J⁻¹ (∂r/∂ln Ca, ∂r/∂w, ∂r/∂φ)·d(ln Ca, w, φ); zero tangents where
  no state was found.
* *Shape family* (one w, arrays of Ca and φ): the shape α2(α1) depends on w only (``roscoe.md`` §4.1), so it is
  solved once on Chebyshev nodes in s ∈ [0, s_max] (a 1-D safeguarded Newton in b per node) and interpolated:
  ln(x/s), ln((g2 − g1)/(2s)), ln((2g1 + g3)/2) and ln I are analytic functions of s with finite limits at the
  sphere. Then θ and ln Ca(s) are explicit for any φ, and each requested Ca costs a safeguarded 1-D Newton on
  the interpolant. A fold (w → 0: Ca has a maximum along the branch) is found reliably: points where
  d ln Ca/ds <= 0 are treated as lying beyond the root, so the lower branch is taken and a Ca above the maximum
  is reported as "no steady state".

All of it needs float64.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..results import RESULTS
from .jeffery import DUPLICATION_STEPS, integrals_from_squares

#: Status codes of a steady-shear solution.
STATUS_CONVERGED = 0
#: No steady tank-treading state: Ca above the maximum of the branch (the w → 0 fold), or the pointwise
#: iteration did not converge (which, in the tested range, happens only there).
STATUS_NO_STEADY_STATE = 1
#: Shape family only: the requested Ca lies beyond the largest stretch the family covers.
STATUS_OUTSIDE_FAMILY = 2
#: A (traced) parameter outside its valid range. These integer codes are the legacy ``status`` of the Roscoe
#: states; the states carry a :class:`jaxprint.results.RESULTS` item, ``result``, and ``status`` is derived
#: from it by :func:`status_code`.
STATUS_INVALID_PARAMETER = 3

#: The continuation starts at min(Ca, START_CAPILLARY · min(1, 5/(3 + 2φ))) from the linear theory (below every
#: fold; the linear theory holds for (3 + 2φ) Ca <~ 1, so a viscous interior, φ >> 1, starts lower) ...
START_CAPILLARY = 0.2
#: ... and, once the corrector step is below CORRECTOR_TOLERANCE, raises ln Ca by at most CONTINUATION_STEP
#: and at most so much that a = ln ln α1 moves by MAX_BRANCH_STEP along the branch tangent.
CONTINUATION_STEP = 1.0
CORRECTOR_TOLERANCE = 0.05
MAX_BRANCH_STEP = 0.7
#: Largest Newton step (max norm, in the variables a = ln ln α1, b, t = ln tan θ).
MAX_STEP = 1.0
#: Steps that stop contracting below this size are taken as converged at the rounding floor.
STAGNATION_STEP = 1e-7
#: Linear theory (``roscoe.md`` §6.2): α1 ≈ 1 + (5/4) Ca, α2 ≈ 1 − (5/4) Ca.
LINEAR_SLOPE = 1.25
_LOG5 = float(np.log(5.0))
_LOG2 = float(np.log(2.0))


def status_code(result) -> jax.Array:
    """The legacy integer status of a RESULTS item (kept for ``state.status``): 0 successful, 1 no steady state
    (also a non-finite or unconverged solve), 2 outside the shape family, 3 invalid parameter."""
    return jnp.where(
        result == RESULTS.successful,
        STATUS_CONVERGED,
        jnp.where(
            result == RESULTS.outside_family,
            STATUS_OUTSIDE_FAMILY,
            jnp.where(result == RESULTS.invalid_parameter, STATUS_INVALID_PARAMETER, STATUS_NO_STEADY_STATE),
        ),
    )


class ShearConfig(NamedTuple):
    """Static settings of the pointwise solver."""

    steps: int = DUPLICATION_STEPS
    tolerance: float = 1e-10
    max_iterations: int = 50


# ============================================================================================ batching


def _bucket(n: int) -> int:
    """Padded batch size: 1 for one point, else the next power of two >= max(n, 16), so that calls of
    similar sizes share one compiled program (at most 2× the work)."""
    return 1 if n <= 1 else max(16, 1 << (n - 1).bit_length())


def padded(*arrays):
    """Broadcast, flatten and pad (repeating the first entry) to the bucket size; returns (flat, shape, n)."""
    arrays = jnp.broadcast_arrays(*arrays)
    shape = arrays[0].shape
    n = int(np.prod(shape)) if shape else 1
    size = _bucket(n)
    flat = []
    for a in arrays:
        a = a.reshape(-1)
        if n == 0:
            a = jnp.zeros((size,), dtype=a.dtype)
        elif size > n:
            a = jnp.concatenate([a, jnp.broadcast_to(a[:1], (size - n,))])
        flat.append(a)
    return flat, shape, n


def unpad(tree, shape, n):
    return jax.tree_util.tree_map(lambda v: v[:n].reshape(shape + v.shape[1:]), tree)


# ================================================================================================ shapes


def _log_stretches(s, x):
    """(ln α1, ln α2, ln α3, u = ln(α1/α2))."""
    return s, -0.5 * s - x, x - 0.5 * s, 1.5 * s + x


def _log_cosh(t):
    t = jnp.abs(t)
    return t + jnp.log1p(jnp.exp(-2.0 * t)) - _LOG2


class _Terms(NamedTuple):
    """Everything the equations need at one shape (s, x)."""

    u: jax.Array
    n1: jax.Array
    n2: jax.Array
    log_i: jax.Array  # ln I (A.72)
    j_over_i: jax.Array  # (g″1 − g″2)/(g″1 + g″2)
    delta_g: jax.Array  # (g2 − g1)/2 = (α1² − α2²) g′3/2 >= 0
    lower: jax.Array  # (2 g1 + g3)/2 = 1 − delta_g > 0


def _terms(s, x, w, steps):
    l1, l2, l3, u = _log_stretches(s, x)
    (g1, g2, g3), (_, _, gp3), (q1, q2, q3) = integrals_from_squares(
        jnp.exp(2.0 * l1), jnp.exp(2.0 * l2), jnp.exp(2.0 * l3), steps
    )
    c = l3
    p = jnp.exp(-c)  # α1 α2 = 1/α3
    sinh_u = jnp.sinh(u)
    half = 2.0 * jnp.sinh(0.5 * u) ** 2  # cosh u − 1
    n1 = 2.0 * sinh_u * (w * p + (1.0 - w) / p)  # (A.88)
    # (A.89) corrected: w(α1² + α2² − 2α3²) + (1−w)(2α1²α2² − α1⁻² − α2⁻²), both brackets O(Ca²) near the sphere
    n2 = w * 2.0 * p * (half - jnp.expm1(3.0 * c)) + (1.0 - w) * (2.0 / p) * (jnp.expm1(-3.0 * c) - half)
    sigma = q1 * q2 + q2 * q3 + q3 * q1
    log_i = jnp.log(2.0 * (q1 + q2) / (5.0 * sigma))
    j_over_i = (q1 - q2) / (q1 + q2)
    delta_g = p * sinh_u * gp3  # (g2 − g1)/2 without cancellation: g2 − g1 = (α1² − α2²) g′3
    lower = 0.5 * (2.0 * g1 + g3)
    return _Terms(u, n1, n2, log_i, j_over_i, delta_g, lower)


def _one_plus_minus_y(delta_g, lower, phi):
    """(1 + y, 1 − y), y = (1 − φ) Δg, each as a sum of non-negative terms where that is possible."""
    small = phi <= 1.0
    mid = (phi > 1.0) & (phi <= 2.0)
    one_plus = jnp.where(
        small,
        1.0 + (1.0 - phi) * delta_g,
        jnp.where(mid, (2.0 - phi) + (phi - 1.0) * lower, 1.0 - (phi - 1.0) * delta_g),
    )
    one_minus = jnp.where(small, phi + (1.0 - phi) * lower, 1.0 + (phi - 1.0) * delta_g)
    return one_plus, one_minus


# ========================================================================================== pointwise solver


def _residual(z, log_ca, w, phi, steps):
    """(r1, r2, r3) at z = (a, b, t) and the parts of the analytic t column."""
    s, x, t = jnp.exp(z[0]), jnp.exp(z[1]), z[2]
    terms = _terms(s, x, w, steps)
    one_plus, one_minus = _one_plus_minus_y(terms.delta_g, terms.lower, phi)
    r1 = terms.n2 / terms.n1 - terms.j_over_i
    r2 = _LOG5 + log_ca + terms.log_i - jnp.log(terms.n1) - _log_cosh(t)
    # (A.107) as tan²θ = e^{−2u}(1 + y)/(1 − y): in logarithms where 1 ± y > 0 holds identically (φ <= 2; the
    # most linear form in t), else linear in 1 ± y (for φ > 2, 1 + y changes sign beyond the saturated shape)
    log_form = phi <= 2.0
    safe_plus = jnp.where(log_form, one_plus, 1.0)
    r3_log = 2.0 * (t + terms.u) - jnp.log(safe_plus) + jnp.log(one_minus)
    up, down = one_plus * jnp.exp(-(t + terms.u)), one_minus * jnp.exp(t + terms.u)
    r3 = jnp.where(log_form, r3_log, up - down)
    d_r3_dt = jnp.where(log_form, 2.0, -(up + down))
    return jnp.stack([r1, r2, r3]), d_r3_dt


def _jacobian(z, log_ca, w, phi, steps):
    """Residual and exact Jacobian (forward mode in a, b; ∂/∂t in closed form)."""

    def in_ab(ab):
        return _residual(jnp.concatenate([ab, z[2:]]), log_ca, w, phi, steps)

    (r, d_r3_dt), columns = jax.vmap(lambda e: jax.jvp(in_ab, (z[:2],), (e,)), out_axes=(None, 0))(
        jnp.eye(2, dtype=z.dtype)
    )
    d_r, _ = columns  # (2, 3): derivative of r along a and along b
    t_column = jnp.stack([jnp.zeros_like(z[2]), -jnp.tanh(z[2]), d_r3_dt])
    return r, jnp.stack([d_r[0], d_r[1], t_column], axis=1)


def _solve3(matrix, rhs):
    """matrix⁻¹ rhs for one 3×3 system by cofactors (vectorises better than a batched LAPACK call)."""
    (a, b, c), (d, e, f), (g, h, i) = matrix
    cof = jnp.stack(
        [
            jnp.stack([e * i - f * h, c * h - b * i, b * f - c * e]),
            jnp.stack([f * g - d * i, a * i - c * g, c * d - a * f]),
            jnp.stack([d * h - e * g, b * g - a * h, a * e - b * d]),
        ]
    )
    det = a * cof[0, 0] + b * cof[1, 0] + c * cof[2, 0]
    return (cof @ rhs) / det


def linear_guess(log_ca, phi):
    """(a, b, t) of the linear theory: α1 = e^{5Ca/4}, α3 = 1, θ = π/4 − (3 + 2φ)Ca/4 (``roscoe.md`` §6.2)."""
    ca = jnp.exp(log_ca)
    a = jnp.log(LINEAR_SLOPE) + log_ca
    b = a - _LOG2
    t = jnp.maximum(-0.5 * (3.0 + 2.0 * phi) * ca, -2.0)
    return jnp.stack([a, b, t])


def _newton(log_ca, w, phi, config: ShearConfig):
    """Predictor–corrector continuation in ln Ca from the linear theory at min(Ca, Ca_start), Newton at every step.

    Ca_start = START_CAPILLARY · min(1, 5/(3 + 2φ)): the linear theory (``roscoe.md`` §6.2) is accurate for
    (3 + 2φ) Ca <~ 1 (its θ = π/4 − (3 + 2φ)Ca/4), so for a viscous interior (φ >> 1, where the shape
    saturates at D ~ 1.25/φ) the path starts lower; starting at Ca = 0.2 there left Newton ~50× off in ln α1
    and ~3 e-folds off in tan θ, and it ran out of iterations ("no steady state") for φ = 1e3, Ca >= 0.1.
    """
    scale = jnp.minimum(1.0, 5.0 / (3.0 + 2.0 * phi))
    start = jnp.minimum(log_ca, float(np.log(START_CAPILLARY)) + jnp.log(scale))
    z0 = linear_guess(start, phi)
    e2 = jnp.asarray([0.0, 1.0, 0.0], dtype=z0.dtype)

    def cond(state):
        _, i, target, step, previous, _ = state
        at_target = target >= log_ca
        done = at_target & (
            (step <= config.tolerance) | ((step <= STAGNATION_STEP) & (step > 0.5 * previous))
        )
        return ~done & (i < config.max_iterations) & jnp.isfinite(step)

    def body(state):
        z, i, target, step, _, _ = state
        r, jac = _jacobian(z, target, w, phi, config.steps)
        both = _solve3(jac, jnp.stack([r, e2], axis=1))
        correction, tangent = -both[:, 0], -both[:, 1]  # Newton step; dz/d ln Ca along the branch
        # once the corrector has (nearly) converged, advance the target: at most CONTINUATION_STEP in ln Ca and
        # at most MAX_BRANCH_STEP in a, so the path creeps up to a fold instead of jumping to the upper branch
        near = jnp.max(jnp.abs(correction)) < CORRECTOR_TOLERANCE
        by_branch = jnp.where(
            tangent[0] > 0, MAX_BRANCH_STEP / jnp.where(tangent[0] > 0, tangent[0], 1.0), 0.0
        )
        advance = jnp.where(
            near, jnp.minimum(jnp.minimum(log_ca - target, CONTINUATION_STEP), by_branch), 0.0
        )
        dz = correction + tangent * advance  # = the Newton step at the new target (r2 is linear in ln Ca)
        dz = dz * jnp.minimum(1.0, MAX_STEP / jnp.max(jnp.abs(dz)))
        # convergence is judged on the shape: relative in s = ln α1 and t, and for x = ln(α1^{-1/2}/α2) relative
        # to s (when α2 ≈ α3, x << s and ln x is ill-determined but irrelevant)
        weight = jnp.minimum(1.0, jnp.exp(z[1] - z[0]))
        size = jnp.max(jnp.abs(dz * jnp.stack([jnp.ones_like(weight), weight, jnp.ones_like(weight)])))
        # land exactly on the target (target + (log_ca − target) can round below log_ca)
        target = jnp.where(advance >= log_ca - target, log_ca, target + advance)
        return z + dz, i + 1, target, size, step, tangent[0]

    big = jnp.asarray(1e300, dtype=z0.dtype)  # finite: a non-finite step ends the loop
    state = (z0, 0, start, big, big, jnp.ones_like(big))
    z, iterations, target, step, _, slope = jax.lax.while_loop(cond, body, state)
    at_target = target >= log_ca
    converged = (
        at_target
        & ((step <= config.tolerance) | (step <= STAGNATION_STEP))
        & jnp.all(jnp.isfinite(z))
        & (slope > 0)  # on the lower branch: α1 grows with Ca
    )
    return z, iterations, converged


@functools.partial(jax.custom_jvp, nondiff_argnums=(3,))
def solve_pointwise(log_ca, w, phi, config: ShearConfig):
    """(z, iterations, converged) for scalar ln Ca, w, φ; z = (ln ln α1, ln x, ln tan θ)."""
    return _newton(log_ca, w, phi, config)


@solve_pointwise.defjvp
def _solve_pointwise_jvp(config, primals, tangents):
    log_ca, w, phi = primals
    d_log_ca, d_w, d_phi = tangents
    z, iterations, converged = solve_pointwise(log_ca, w, phi, config)
    safe_z = jnp.where(converged, z, linear_guess(jnp.asarray(-3.0, z.dtype), phi))
    _, jac = _jacobian(safe_z, log_ca, w, phi, config.steps)
    _, d_r = jax.jvp(
        lambda lc, w_, p_: _residual(safe_z, lc, w_, p_, config.steps)[0],
        (log_ca, w, phi),
        (d_log_ca, d_w, d_phi),
    )
    dz = jnp.where(converged, -_solve3(jac, d_r), 0.0)
    float0 = jax.dtypes.float0
    return (z, iterations, converged), (
        dz,
        np.zeros(np.shape(iterations), dtype=float0),
        np.zeros(np.shape(converged), dtype=float0),
    )


# ============================================================================================ shape family


def _shape_residual(b, a, w, steps):
    s, x = jnp.exp(a), jnp.exp(b)
    terms = _terms(s, x, w, steps)
    return terms.n2 / terms.n1 - terms.j_over_i


def _shape_newton(a, w, steps):
    """b with r1(a, b) = 0: Newton in b, kept inside the sign bracket (r1 decreases in b)."""
    b0 = a - _LOG2  # α3 = 1

    def f_and_slope(b):
        return jax.jvp(lambda b_: _shape_residual(b_, a, w, steps), (b,), (jnp.ones_like(b),))

    def cond(state):
        _, _, _, step, i = state
        return (jnp.abs(step) > 1e-13) & (i < 80)

    def body(state):
        b, lo, hi, _, i = state
        f, df = f_and_slope(b)
        lo = jnp.where(f > 0, b, lo)  # root lies above
        hi = jnp.where(f < 0, b, hi)
        newton = b - f / df
        inside = (newton >= lo) & (newton <= hi) & jnp.isfinite(newton)  # inclusive: at the root b = lo or hi
        both = jnp.isfinite(lo) & jnp.isfinite(hi)
        fallback = jnp.where(both, 0.5 * (lo + hi), jnp.where(f > 0, b + 2.0, b - 2.0))
        b_new = jnp.where(f == 0, b, jnp.where(inside, jnp.clip(newton, b - 2.0, b + 2.0), fallback))
        return b_new, lo, hi, b_new - b, i + 1

    inf = jnp.asarray(jnp.inf, dtype=b0.dtype)
    b, *_ = jax.lax.while_loop(cond, body, (b0, -inf, inf, inf, 0))
    f, df = f_and_slope(b)
    b = b - f / df  # one more (quadratically convergent) step
    return b


@functools.partial(jax.custom_jvp, nondiff_argnums=(2,))
def _shape_b(a, w, steps):
    return _shape_newton(a, w, steps)


@_shape_b.defjvp
def _shape_b_jvp(steps, primals, tangents):
    a, w = primals
    b = _shape_b(a, w, steps)
    (_, d_r) = jax.jvp(lambda a_, w_: _shape_residual(b, a_, w_, steps), (a, w), tangents)
    (_, d_b) = jax.jvp(lambda b_: _shape_residual(b_, a, w, steps), (b,), (jnp.ones_like(b),))
    return b, -d_r / d_b


@functools.lru_cache(maxsize=16)
def _chebyshev_matrix(nodes: int) -> np.ndarray:
    """C (nodes × nodes) with coefficients = C @ values on first-kind points x_m = −cos((m + ½)π/M)."""
    m = np.arange(nodes)
    k = m[:, None]
    angle = (m[None, :] + 0.5) * np.pi / nodes
    matrix = (2.0 / nodes) * (-1.0) ** k * np.cos(k * angle)
    matrix[0] *= 0.5
    return matrix


def _chebyshev_values(coefficients, x):
    """Σ_k c_k T_k(x) for coefficients (K, M) at x (any shape) -> (..., K), by Clenshaw's recurrence."""
    nodes = coefficients.shape[-1]
    x = x[..., None]

    def step(j, carry):
        b1, b2 = carry
        c = jax.lax.dynamic_index_in_dim(coefficients, nodes - 1 - j, axis=-1, keepdims=False)
        return c + 2.0 * x * b1 - b2, b1

    zero = jnp.zeros(x.shape[:-1] + coefficients.shape[:-1], dtype=coefficients.dtype)
    b1, b2 = jax.lax.fori_loop(0, nodes - 1, step, (zero, zero))
    return coefficients[..., 0] + x * b1 - b2


class ShapeFamily(eqx.Module):
    """The steady shapes α2(α1) of a Mooney–Rivlin cell with parameter w (any Ca, any viscosity ratio).

    Built by :func:`jaxprint.roscoe.shape_family`. Fields:
        w: Mooney–Rivlin weight of the neo-Hookean term [-] (thesis (2.21)).
        max_log_stretch: s_max = ln α1 of the largest shape represented [-].
        coefficients: Chebyshev coefficients (4, nodes) on s ∈ [0, s_max] of ln(x/s), ln((g2 − g1)/(2s)),
            ln((2g1 + g3)/2) and ln I (see the module docstring).
        converged: True if every node's shape equation converged.
        steps: Carlson duplication steps used (static).
    """

    w: jax.Array
    max_log_stretch: jax.Array
    coefficients: jax.Array
    converged: jax.Array
    steps: int = eqx.field(static=True)

    @property
    def nodes(self) -> int:
        return self.coefficients.shape[-1]

    def _parts(self, a):
        """Interpolated (s, x, u, Δg, lower, ln I) at a = ln s."""
        s = jnp.exp(a)
        x_cheb = 2.0 * s / self.max_log_stretch - 1.0
        log_x_rel, log_dg_rel, log_lower, log_i = jnp.moveaxis(
            _chebyshev_values(self.coefficients, x_cheb), -1, 0
        )
        x = s * jnp.exp(log_x_rel)
        return s, x, 1.5 * s + x, s * jnp.exp(log_dg_rel), jnp.exp(log_lower), log_i

    def _state(self, a, phi):
        """(t, ln Ca, valid) at a = ln s for viscosity ratio φ (explicit in the interpolated shape)."""
        s, x, u, delta_g, lower, log_i = self._parts(a)
        one_plus, one_minus = _one_plus_minus_y(delta_g, lower, phi)
        valid = (one_plus > 0) & (one_minus > 0)
        op = jnp.where(valid, one_plus, 1.0)
        om = jnp.where(valid, one_minus, 1.0)
        t = -u + 0.5 * (jnp.log(op) - jnp.log(om))
        p = jnp.exp(0.5 * s - x)
        n1 = 2.0 * jnp.sinh(u) * (self.w * p + (1.0 - self.w) / p)
        log_ca = jnp.log(n1) + _log_cosh(t) - _LOG5 - log_i
        return t, log_ca, valid

    def log_x(self, a):
        s, x, *_ = self._parts(a)
        return jnp.log(x)


def build_family(w, max_log_stretch, nodes: int, steps: int) -> ShapeFamily:
    """Solve the shape equation on ``nodes`` Chebyshev points of s ∈ [0, s_max] and interpolate."""
    s_max = jax.lax.stop_gradient(jnp.asarray(max_log_stretch, dtype=jnp.result_type(float)))
    m = np.arange(nodes)
    fraction = 0.5 * (1.0 - np.cos((m + 0.5) * np.pi / nodes))
    s = s_max * jnp.asarray(fraction, dtype=s_max.dtype)
    a = jnp.log(s)
    b = jax.vmap(lambda a_: _shape_b(a_, w, steps))(a)
    x = jnp.exp(b)
    terms = _terms(s, x, w, steps)
    residual = terms.n2 / terms.n1 - terms.j_over_i
    values = jnp.stack([b - a, jnp.log(terms.delta_g / s), jnp.log(terms.lower), terms.log_i])
    coefficients = values @ jnp.asarray(_chebyshev_matrix(nodes).T, dtype=s_max.dtype)
    converged = jnp.all(jnp.isfinite(values)) & jnp.all(jnp.abs(residual) < 1e-9)
    return ShapeFamily(
        w=jnp.asarray(w), max_log_stretch=s_max, coefficients=coefficients, converged=converged, steps=steps
    )


def _family_log_ca_and_slope(family, a, phi):
    def f(a_):
        _, log_ca, valid = family._state(a_, phi)
        return log_ca, valid

    (log_ca, valid), (slope, _) = jax.jvp(f, (a,), (jnp.ones_like(a),))
    return log_ca, slope, valid


def _family_newton(family, log_ca, phi, tolerance):
    """a = ln s on the lower branch with ln Ca(a) = target: safeguarded Newton in a (bracketed)."""
    top = jnp.log(family.max_log_stretch)
    a0 = jnp.minimum(jnp.log(LINEAR_SLOPE) + log_ca, top - 0.05)

    def cond(state):
        _, _, _, step, i = state
        return (jnp.abs(step) > tolerance) & (i < 100)

    def body(state):
        a, lo, hi, _, i = state
        value, slope, valid = _family_log_ca_and_slope(family, a, phi)
        beyond = ~valid | (slope <= 0) | (value > log_ca) | ~jnp.isfinite(value)  # root lies below a
        lo = jnp.where(beyond, lo, a)
        hi = jnp.where(beyond, a, hi)
        newton = a - (value - log_ca) / slope
        # inclusive bounds: at the root a itself has just become lo or hi
        ok = valid & (slope > 0) & jnp.isfinite(newton) & (newton >= lo) & (newton <= hi)
        fallback = jnp.where(jnp.isfinite(lo), 0.5 * (lo + hi), hi - 2.0)
        a_new = jnp.where(ok, jnp.clip(newton, a - 2.0, a + 2.0), fallback)
        step = jnp.where(hi - lo <= tolerance, 0.0, a_new - a)
        return a_new, lo, hi, step, i + 1

    inf = jnp.asarray(jnp.inf, dtype=a0.dtype)
    a, lo, hi, _, iterations = jax.lax.while_loop(cond, body, (a0, -inf, top, inf, 0))
    value, slope, valid = _family_log_ca_and_slope(family, a, phi)
    near = valid & (slope > 0) & (jnp.abs(value - log_ca) <= 1e-6)
    a = jnp.where(near, a - (value - log_ca) / jnp.where(near, slope, 1.0), a)  # closing Newton step
    value, slope, valid = _family_log_ca_and_slope(family, a, phi)
    found = valid & (slope > 0) & (jnp.abs(value - log_ca) <= 1e-9 * (1.0 + jnp.abs(log_ca)))
    # ends at the top of the family while still rising: the family is too short (else: beyond the fold)
    outside = (a >= top - 1e-9) & valid & (slope > 0)
    status = jnp.where(
        found, STATUS_CONVERGED, jnp.where(outside, STATUS_OUTSIDE_FAMILY, STATUS_NO_STEADY_STATE)
    )
    return a, iterations + 2, status


@functools.partial(jax.custom_jvp, nondiff_argnums=(3,))
def family_solve(family, log_ca, phi, tolerance):
    """(a, iterations, status) for a family, scalar ln Ca and φ."""
    return _family_newton(family, log_ca, phi, tolerance)


@family_solve.defjvp
def _family_solve_jvp(tolerance, primals, tangents):
    family, log_ca, phi = primals
    d_family, d_log_ca, d_phi = tangents
    a, iterations, status = family_solve(family, log_ca, phi, tolerance)
    ok = status == STATUS_CONVERGED
    safe_a = jnp.where(ok, a, jnp.log(0.5 * family.max_log_stretch))
    _, slope, _ = _family_log_ca_and_slope(family, safe_a, phi)
    _, d_value = jax.jvp(lambda f, p: f._state(safe_a, p)[1], (family, phi), (d_family, d_phi))
    d_a = jnp.where(ok, (d_log_ca - d_value) / jnp.where(ok, slope, 1.0), 0.0)
    float0 = jax.dtypes.float0
    return (a, iterations, status), (
        d_a,
        np.zeros(np.shape(iterations), dtype=float0),
        np.zeros(np.shape(status), dtype=float0),
    )


def family_limit(family, phi, samples: int = 400):
    """Largest ln Ca of the lower branch within the family (the fold) and whether the branch turns back.

    Scans ln Ca(s) on ``samples`` points of s ∈ (0, s_max] for the first decrease (or the end of the region
    with a steady state), then refines the maximum by a few Newton steps on d ln Ca/da = 0.
    """
    s_grid = family.max_log_stretch * jnp.linspace(
        1.0 / samples, 1.0, samples, dtype=family.max_log_stretch.dtype
    )
    a_grid = jnp.log(s_grid)
    _, log_ca, valid = jax.vmap(lambda a_: family._state(a_, phi))(a_grid)
    both = valid[:-1] & valid[1:]
    increasing = jnp.concatenate([both & (log_ca[1:] > log_ca[:-1]), jnp.zeros(1, bool)])
    first_bad = jnp.argmin(increasing)  # the first sample after which ln Ca stops increasing (or ends)
    nxt = jnp.minimum(first_bad + 1, samples - 1)
    turns = valid[first_bad] & valid[nxt] & (log_ca[nxt] <= log_ca[first_bad]) & (first_bad < samples - 1)
    a = a_grid[first_bad]

    def slope(a_):
        return _family_log_ca_and_slope(family, a_, phi)[1]

    for _ in range(6):
        value, curvature = jax.jvp(slope, (a,), (jnp.ones_like(a),))
        a = jnp.where(turns & (curvature < 0), jnp.clip(a - value / curvature, a_grid[0], a_grid[-1]), a)
    limit = jnp.where(turns, family._state(a, phi)[1], jnp.inf)
    return limit, turns
