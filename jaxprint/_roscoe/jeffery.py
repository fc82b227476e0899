"""Jeffery's ellipsoid integrals g, g′, g″ (thesis (A.36)–(A.44)) by Carlson's symmetric integral R_D.

For an ellipsoid with semi-axes a0·α_i (α1α2α3 = 1) and Δ′(λ) = sqrt((α1²+λ)(α2²+λ)(α3²+λ)), with (i, j, k)
cyclic,

    g_i  = ∫_0^∞ dλ / ((α_i²+λ) Δ′)                      = (2/3) R_D(α_j², α_k², α_i²)
    g′_i = ∫_0^∞ dλ / ((α_j²+λ)(α_k²+λ) Δ′)              = −(4/3) ∂R_D(x, α_k², α_i²)/∂x at x = α_j²
    g″_i = ∫_0^∞ λ dλ / ((α_j²+λ)(α_k²+λ) Δ′)            = g_j − α_k² g′_i = g_k − α_j² g′_i

(``roscoe.md`` §2). The closed forms through divided differences, g′_i = (g_k − g_j)/(α_j² − α_k²), lose all
digits for nearly equal axes (the sphere at Ca → 0; α2 ≈ α3 for w → 0); here g′ is the exact derivative of the
duplication algorithm instead (forward-mode differentiation of the same arithmetic), which is as accurate for
equal axes as for distinct ones (``carlson_rd_with_slope`` carries the derivative through the duplication
steps by hand). Of the two equivalent forms of g″ the one with the smaller α² is used (it
subtracts the smaller term).

R_D uses a fixed number of Carlson duplication steps (DLMF 19.36.2, Carlson 1995) and the fifth-order Taylor
series of the remainder. Each step shrinks the relative spread of the arguments by about 4 (after the first
one or two, which equalise wildly different arguments), and the series error is of the sixth order in the
spread, so the step count sets the accuracy: against mpmath (40 digits), 5 steps give ≤ 2e-15 relative error
for argument ratios up to 1e4 (stretches in [0.1, 10]), 7 steps for ratios up to 1e16 (stretches in
[1e-4, 1e4]); the default 8 leaves a margin (``tests/test_roscoe.py``, ``docs/benchmarks.md``). Needs float64.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = [
    "DUPLICATION_STEPS",
    "carlson_rd",
    "carlson_rd_with_slope",
    "jeffery_integrals",
    "integrals_from_squares",
]

#: Default number of Carlson duplication steps (see the module docstring for the accuracy it buys).
DUPLICATION_STEPS = 8

# Coefficients of the R_D remainder series (DLMF 19.36.2): 1 − 3E2/14 + E3/6 + 9E2²/88 − 3E4/22 − 9E2E3/52
# + 3E5/26, with E_n the elementary symmetric functions of the normalised deviations.
_C_E2 = -3.0 / 14.0
_C_E3 = 1.0 / 6.0
_C_E22 = 9.0 / 88.0
_C_E4 = -3.0 / 22.0
_C_E23 = -9.0 / 52.0
_C_E5 = 3.0 / 26.0


def carlson_rd(x, y, z, steps: int = DUPLICATION_STEPS):
    """Carlson's R_D(x, y, z) = (3/2) ∫_0^∞ dt / ((t+z) sqrt((t+x)(t+y)(t+z))) for x, y, z > 0.

    Symmetric in x and y; z is the distinguished argument. ``steps`` (static) duplication steps, then the
    fifth-order series. Differentiable (forward and reverse mode, to any order) and vmappable.
    """

    def duplicate(_, state):
        x, y, z, total, scale = state
        sx, sy, sz = jnp.sqrt(x), jnp.sqrt(y), jnp.sqrt(z)
        lam = sx * (sy + sz) + sy * sz
        total = total + scale / (sz * (z + lam))
        return 0.25 * (x + lam), 0.25 * (y + lam), 0.25 * (z + lam), total, 0.25 * scale

    x, y, z = jnp.broadcast_arrays(x, y, z)
    zero = jnp.zeros_like(x)
    x, y, z, total, scale = jax.lax.fori_loop(0, steps, duplicate, (x, y, z, zero, zero + 1.0))
    mean = (x + y + 3.0 * z) / 5.0
    dx = (mean - x) / mean
    dy = (mean - y) / mean
    dz = -(dx + dy) / 3.0
    xy, z2 = dx * dy, dz * dz
    e2 = xy - 6.0 * z2
    e3 = (3.0 * xy - 8.0 * z2) * dz
    e4 = 3.0 * (xy - z2) * z2
    e5 = xy * z2 * dz
    series = 1.0 + _C_E2 * e2 + _C_E3 * e3 + _C_E22 * e2 * e2 + _C_E4 * e4 + _C_E23 * e2 * e3 + _C_E5 * e5
    return 3.0 * total + scale * series / (mean * jnp.sqrt(mean))


def carlson_rd_with_slope(x, y, z, steps: int = DUPLICATION_STEPS):
    """(R_D(x, y, z), ∂R_D/∂x): the duplication algorithm differentiated by hand (forward mode in x).

    The same arithmetic as :func:`carlson_rd` with the derivative carried along, so g′ costs no automatic
    differentiation; derivatives of g′ (Newton Jacobians, implicit differentiation) are then first-order AD
    of plain arithmetic, which compiles to much smaller programs than AD of AD.
    """

    def duplicate(_, state):
        x, y, z, total, dx, dy, dz, d_total, scale = state
        sx, sy, sz = jnp.sqrt(x), jnp.sqrt(y), jnp.sqrt(z)
        dsx, dsy, dsz = 0.5 * dx / sx, 0.5 * dy / sy, 0.5 * dz / sz
        lam = sx * (sy + sz) + sy * sz
        d_lam = dsx * (sy + sz) + sx * (dsy + dsz) + dsy * sz + sy * dsz
        denominator = sz * (z + lam)
        total = total + scale / denominator
        d_total = d_total - scale * (dsz * (z + lam) + sz * (dz + d_lam)) / (denominator * denominator)
        return (
            0.25 * (x + lam),
            0.25 * (y + lam),
            0.25 * (z + lam),
            total,
            0.25 * (dx + d_lam),
            0.25 * (dy + d_lam),
            0.25 * (dz + d_lam),
            d_total,
            0.25 * scale,
        )

    x, y, z = jnp.broadcast_arrays(x, y, z)
    zero = jnp.zeros_like(x)
    state = (x, y, z, zero, zero + 1.0, zero, zero, zero, zero + 1.0)
    x, y, z, total, dx, dy, dz, d_total, scale = jax.lax.fori_loop(0, steps, duplicate, state)
    mean = (x + y + 3.0 * z) / 5.0
    d_mean = (dx + dy + 3.0 * dz) / 5.0
    ex, ey = (mean - x) / mean, (mean - y) / mean
    d_ex = (x * d_mean - dx * mean) / (mean * mean)
    d_ey = (y * d_mean - dy * mean) / (mean * mean)
    ez, d_ez = -(ex + ey) / 3.0, -(d_ex + d_ey) / 3.0
    xy, d_xy = ex * ey, d_ex * ey + ex * d_ey
    z2, d_z2 = ez * ez, 2.0 * ez * d_ez
    e2, d_e2 = xy - 6.0 * z2, d_xy - 6.0 * d_z2
    e3 = (3.0 * xy - 8.0 * z2) * ez
    d_e3 = (3.0 * d_xy - 8.0 * d_z2) * ez + (3.0 * xy - 8.0 * z2) * d_ez
    e4 = 3.0 * (xy - z2) * z2
    d_e4 = 3.0 * (d_xy - d_z2) * z2 + 3.0 * (xy - z2) * d_z2
    e5 = xy * z2 * ez
    d_e5 = d_xy * z2 * ez + xy * (d_z2 * ez + z2 * d_ez)
    series = 1.0 + _C_E2 * e2 + _C_E3 * e3 + _C_E22 * e2 * e2 + _C_E4 * e4 + _C_E23 * e2 * e3 + _C_E5 * e5
    d_series = (
        _C_E2 * d_e2
        + _C_E3 * d_e3
        + 2.0 * _C_E22 * e2 * d_e2
        + _C_E4 * d_e4
        + _C_E23 * (d_e2 * e3 + e2 * d_e3)
        + _C_E5 * d_e5
    )
    root = mean * jnp.sqrt(mean)
    value = 3.0 * total + scale * series / root
    slope = 3.0 * d_total + scale * (d_series - 1.5 * series * d_mean / mean) / root
    return value, slope


def integrals_from_squares(x1, x2, x3, steps: int = DUPLICATION_STEPS):
    """(g, g′, g″) as three tuples (index 1, 2, 3) from the squared stretches x_i = α_i² (any shapes).

    All three R_D calls run as one vectorised call that also returns the slope in the first argument: the
    slope of R_D(α_j², α_k², α_i²) in α_j² is −(3/4) g′_k.
    """
    x1, x2, x3 = jnp.broadcast_arrays(x1, x2, x3)
    first = jnp.stack([x2, x3, x1])
    second = jnp.stack([x3, x1, x2])
    third = jnp.stack([x1, x2, x3])
    value, slope = carlson_rd_with_slope(first, second, third, steps)
    g1, g2, g3 = (2.0 / 3.0) * value
    gp3, gp1, gp2 = (-4.0 / 3.0) * slope

    def second_kind(gp, gj, gk, xj, xk):  # g″_i = g_j − x_k g′_i = g_k − x_j g′_i; subtract the smaller term
        return jnp.where(xk <= xj, gj - xk * gp, gk - xj * gp)

    gpp1 = second_kind(gp1, g2, g3, x2, x3)
    gpp2 = second_kind(gp2, g3, g1, x3, x1)
    gpp3 = second_kind(gp3, g1, g2, x1, x2)
    return (g1, g2, g3), (gp1, gp2, gp3), (gpp1, gpp2, gpp3)


def jeffery_integrals(stretches, steps: int = DUPLICATION_STEPS):
    """Jeffery's integrals (g, g′, g″), each with the three components on the last axis.

    ``stretches``: (..., 3) semi-axes over the radius of the volume-equivalent sphere, α_i > 0 (the solver
    uses α1α2α3 = 1; the integrals are defined for any positive axes, scaling as |α|^-3 and |α|^-5). Thesis
    (A.36)–(A.44); for a sphere g = 2/3, g′ = 2/5, g″ = 4/15 (A.110)–(A.112), and g1 + g2 + g3 = 2/(α1α2α3).
    """
    stretches = jnp.asarray(stretches)
    squares = stretches * stretches
    g, gp, gpp = integrals_from_squares(squares[..., 0], squares[..., 1], squares[..., 2], steps)
    return jnp.stack(g, axis=-1), jnp.stack(gp, axis=-1), jnp.stack(gpp, axis=-1)
