"""Yield-stress inks (issue 16): Herschel–Bulkley, Bingham and Casson models, and pipe flow with a plug.

Oracles: closed forms from the literature (Buckingham–Reiner for Bingham, the Casson pipe formula), evaluated
at 40 digits with mpmath; an independent 40-digit mpmath quadrature of the Rabinowitsch–Mooney integrals over
the stress (tanh-sinh, which copes with the (σ − σ_y)^(1/n) endpoint singularity), not the binomial sums the
solver uses; the power-law / Newtonian solver as σ_y → 0; central finite differences and mpmath derivatives of
the quadrature for gradients.

The radius is 2^-13 m (244 µm diameter) in the reference cases so that σ_w = β A is exact in binary: then the
excess stress σ_w − σ_y is exact too, and the float64 solution can be compared with the reference to ~1e-14
even at φ = σ_y/σ_w = 0.99 (otherwise the rounding of σ_w alone is amplified by the condition number
d ln Q/d ln σ_w ≈ (1/n + 1)/(1 − φ) of the problem, not by the solver).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mpmath as mp
import numpy as np
import pytest
import scipy.optimize

from jaxprint import pipe
from jaxprint import rheology as R
from jaxprint.results import RESULTS, message

RADIUS = 2.0**-13  # [m], exact in binary (see the module docstring)
TAU_W = 100.0  # [Pa] wall stress of the reference cases; β = TAU_W/RADIUS is exact
M = 20.0  # [Pa s^n]
N_VALUES = (0.1, 0.3, 0.5, 1.0, 1.5)
PHI_VALUES = (0.01, 0.5, 0.99)
EPS = np.finfo(float).eps
BELOW = int(RESULTS.below_yield_stress._value)
SUCCESSFUL = int(RESULTS.successful._value)


def _approx(expected, rel=None, abs=0.0):  # noqa: A002 (pytest's name)
    """``pytest.approx`` without its default absolute tolerance of 1e-12, which would make every relative
    check of a flow rate (~1e-14 m³/s here) vacuous."""
    return pytest.approx(expected, rel=rel, abs=abs)


def _codes(result):
    return np.asarray(result._value).reshape(-1).tolist()


# =========================================================================================== mpmath oracles


def _mp_hb_rate(tau_y, m, n):
    """γ̇ as a function of the excess stress t = σ − σ_y >= 0: (t/m)^(1/n)."""
    return lambda t: (t / m) ** (1 / n)


def _mp_casson_rate(tau_y, eta_c):
    """γ̇(σ_y + t) = (√(σ_y + t) − √σ_y)²/η_c, rationalised (the difference would cost digits near t = 0)."""
    return lambda t: (t / (mp.sqrt(tau_y + t) + mp.sqrt(tau_y))) ** 2 / eta_c


def _mp_reference(rate, tau_y, beta, radius, r_values):
    """Q, u_max, γ̄ and u(r) by 40-digit tanh-sinh quadrature of the Rabinowitsch–Mooney integrals
    (pipe.md §2.11) over the yielded stress range, in the excess stress t = σ − σ_y ∈ [0, σ_w − σ_y]
    (integrating in σ itself over [σ_y, σ_w] loses the digits of t at the nodes next to σ_y: 4e-7 at
    φ = 1 − 1e-6, n = 0.1). Parameters are converted from float64 exactly."""
    with mp.workdps(max(40, mp.mp.dps)):  # mp.diff raises the precision: keep it
        tau_y, beta, radius = mp.mpf(tau_y), mp.mpf(beta), mp.mpf(radius)
        tau_w = beta * radius
        excess = tau_w - tau_y

        def integral(p, lower=0):
            # mp.quad stops on an absolute error of ~10^-dps: scale the integrand to O(1) first (Q ~ 1e-72
            # next to the yield stress would otherwise "converge" to a value 4e-7 off), and check the estimate
            width = excess - mp.mpf(lower)
            if width <= 0:
                return mp.mpf(0)
            scale = tau_w**p * rate(excess) * width
            value, error = mp.quad(lambda t: (tau_y + t) ** p * rate(t) / scale, [lower, excess], error=True)
            assert error < mp.mpf(10) ** (-30) * value
            return value * scale

        q = mp.pi * radius**3 / tau_w**3 * integral(2)
        mean_rate = 2 / tau_w**2 * integral(1)
        u_max = integral(0) / beta
        u = [integral(0, max(beta * mp.mpf(r) - tau_y, 0)) / beta for r in r_values]
        return q, u_max, mean_rate, u


def _radii(phi):
    """r/A: centre, inside the plug, the plug edge, three points in the sheared layer, next to the wall, wall."""
    return np.array([0.0, phi / 2, phi, phi + (1 - phi) / 4, (1 + phi) / 2, 1 - (1 - phi) / 100, 1.0])


# ================================================================================================== models


def test_models_flow_curve_and_exact_inverse():
    rate = np.array([1e-6, 1e-2, 1.0, 30.0, 1e4])
    hb = R.HerschelBulkley(tau_y=12.0, m=3.0, n=0.4)
    casson = R.Casson(tau_y=12.0, eta_c=0.2)
    bingham = R.Bingham(tau_y=12.0, eta_p=0.5)
    np.testing.assert_allclose(np.asarray(hb.stress(rate)), 12.0 + 3.0 * rate**0.4, rtol=1e-15)
    np.testing.assert_allclose(np.asarray(bingham.stress(rate)), 12.0 + 0.5 * rate, rtol=1e-15)
    np.testing.assert_allclose(
        np.asarray(casson.stress(rate)), (np.sqrt(12.0) + np.sqrt(0.2 * rate)) ** 2, rtol=1e-15
    )
    for ink in (hb, casson, bingham):
        sigma = np.asarray(ink.stress(rate))
        # exact inverse (no iteration): the round trip is at rounding level; relative to γ̇ it loses the
        # conditioning d ln γ̇/d ln σ = σ/(σ − σ_y)/n at the smallest rate (σ − σ_y ~ 1e-2 of σ_y there)
        back = np.asarray(ink.shear_rate_at_stress(sigma))
        excess = sigma - 12.0
        np.testing.assert_allclose(back, rate, rtol=50 * EPS * np.max(sigma / excess) * 3)
        np.testing.assert_allclose(np.asarray(ink.viscosity(rate)), sigma / rate, rtol=1e-14)
        np.testing.assert_allclose(np.exp(np.asarray(ink.log_stress(np.log(rate)))), sigma, rtol=1e-14)
        # below the yield stress: rigid, exactly 0; odd in σ
        assert np.all(np.asarray(ink.shear_rate_at_stress(np.array([0.0, 5.0, 12.0, -12.0]))) == 0.0)
        np.testing.assert_allclose(
            np.asarray(ink.shear_rate_at_stress(-sigma)), -np.asarray(ink.shear_rate_at_stress(sigma))
        )
        # at rest: η = inf (documented choice), stress 0, never NaN
        assert float(ink.viscosity(0.0)) == np.inf and float(ink.stress(0.0)) == 0.0
        assert float(ink.yield_stress()) == 12.0
    np.testing.assert_allclose(np.asarray(bingham.eta_p), 0.5)
    assert isinstance(bingham, R.HerschelBulkley) and float(bingham.n) == 1.0


def test_casson_inverse_formula():
    ink = R.Casson(tau_y=3.0, eta_c=0.7)
    sigma = np.array([3.0 + 1e-9, 3.5, 40.0, 1e5])
    expected = (np.sqrt(sigma) - np.sqrt(3.0)) ** 2 / 0.7  # the textbook form (cancels next to σ_y)
    np.testing.assert_allclose(np.asarray(ink.shear_rate_at_stress(sigma))[1:], expected[1:], rtol=1e-13)
    # next to the yield stress the solver's form keeps full precision: 40-digit check
    with mp.workdps(40):
        exact = (mp.sqrt(mp.mpf(sigma[0])) - mp.sqrt(3)) ** 2 / mp.mpf(0.7)
    assert float(ink.shear_rate_at_stress(sigma[0])) == _approx(float(exact), rel=1e-14)


def test_zero_yield_stress_is_the_power_law_and_newtonian():
    rate = np.logspace(-3, 3, 7)
    np.testing.assert_allclose(
        np.asarray(R.HerschelBulkley(0.0, 2.0, 0.6).viscosity(rate)),
        np.asarray(R.PowerLaw(2.0, 0.6).viscosity(rate)),
        rtol=1e-15,
    )
    np.testing.assert_allclose(np.asarray(R.Casson(0.0, 0.3).viscosity(rate)), 0.3, rtol=1e-15)
    assert float(R.HerschelBulkley(0.0, 2.0, 1.0).viscosity(0.0)) == 2.0  # no yield stress: finite at rest
    for ink in (
        R.Newtonian(1.0),
        R.PowerLaw(1.0, 0.5),
        R.Cross(1.0, 0.1, 0.5),
        R.Tabulated([1.0, 2.0], [1, 1]),
    ):
        assert float(ink.yield_stress()) == 0.0
    assert R.Cross(jnp.array([1.0, 2.0]), 0.1, 0.5).yield_stress().shape == (2,)


def test_gradients_of_the_models_finite_at_rest_and_at_the_yield_stress():
    def every_gradient(ink_factory, params, x, fn):
        return jax.grad(lambda p, x: fn(ink_factory(*p), x), argnums=(0, 1))(params, x)

    for factory, params in ((R.HerschelBulkley, (2.0, 1.5, 0.5)), (R.Casson, (2.0, 0.4))):
        params = tuple(jnp.asarray(p) for p in params)
        for fn, x in (
            (lambda ink, x: ink.shear_rate_at_stress(x), 2.0),  # exactly at the yield stress
            (lambda ink, x: ink.shear_rate_at_stress(x), 1.0),  # in the plug
            (lambda ink, x: ink.stress(x), 0.0),
            (lambda ink, x: ink.regularized_viscosity(x, M=50.0), 0.0),
            (lambda ink, x: ink.regularized_viscosity(x, method="bercovier-engelman", epsilon=1e-2), 0.0),
        ):
            grads = jax.tree_util.tree_leaves(every_gradient(factory, params, jnp.asarray(x), fn))
            assert all(np.all(np.isfinite(np.asarray(g))) for g in grads), (factory, x)


def test_regularized_viscosity_limits_and_convergence():
    ink = R.Bingham(tau_y=4.0, eta_p=0.5)
    # finite limits at rest: σ_y M + η_p, σ_y/ε + η_p
    assert float(ink.regularized_viscosity(0.0, M=100.0)) == _approx(4.0 * 100.0 + 0.5, rel=1e-15)
    eps = 1e-3
    assert float(ink.regularized_viscosity(0.0, method="bercovier-engelman", epsilon=eps)) == _approx(
        4.0 / eps + 0.5, rel=1e-15
    )
    # Papanastasiou slope at rest: d/dγ̇ σ_y(1 − e^{−Mγ̇})/γ̇ = −σ_y M²/2 (series branch, exact to 1e-12)
    slope = jax.grad(lambda g: ink.regularized_viscosity(g, M=100.0))(0.0)
    assert float(slope) == _approx(-4.0 * 100.0**2 / 2, rel=1e-12)
    # continuity across the series switch at Mγ̇ = 1e-3 (truncation x⁴/120 ~ 1e-14)
    below, above = (float(ink.regularized_viscosity(g, M=100.0)) for g in (1e-5 * (1 - 1e-12), 1e-5))
    assert below == _approx(above, rel=1e-13)
    # away from rest both converge to the exact viscosity: Papanastasiou's error σ_y e^{−Mγ̇}/γ̇ is
    # exponentially small, Bercovier–Engelman's σ_y (ε²/(2γ̇³) − 3ε⁴/(8γ̇⁵) + O(ε⁶)) algebraic
    rate = np.array([0.5, 1.0, 10.0])
    exact = np.asarray(ink.viscosity(rate))
    np.testing.assert_allclose(np.asarray(ink.regularized_viscosity(rate, M=1e3)), exact, rtol=1e-15)
    be = np.asarray(ink.regularized_viscosity(rate, method="bercovier-engelman", epsilon=eps))
    expansion = exact - 4.0 * (eps**2 / (2 * rate**3) - 3 * eps**4 / (8 * rate**5))
    np.testing.assert_allclose(be, expansion, rtol=1e-14)
    casson = R.Casson(tau_y=4.0, eta_c=0.5)
    assert float(casson.regularized_viscosity(0.0, M=100.0)) == _approx(
        (np.sqrt(0.5) + np.sqrt(400.0)) ** 2, rel=1e-14
    )
    np.testing.assert_allclose(
        np.asarray(casson.regularized_viscosity(rate, M=1e5)), np.asarray(casson.viscosity(rate)), rtol=1e-14
    )
    assert float(casson.regularized_viscosity(0.0, method="bercovier-engelman", epsilon=eps)) == _approx(
        (np.sqrt(0.5) + np.sqrt(4.0 / eps)) ** 2, rel=1e-14
    )


def _regularized_pipe_flow_error(ink, tau_w=1.0, radius=1.0, **regularization):
    """Relative error of Q for the regularised flow curve σ(γ̇) = η_reg(γ̇) γ̇ of a Bingham ink, against
    Buckingham–Reiner. Q = (π/β³) ∫ σ² γ̇ σ′ dγ̇ by composite Gauss–Legendre in ln γ̇ (300 panels × 16 nodes
    over 60 e-folds: converged to < 1e-9, far below the 1e-4…1e-3 errors measured), independent of the
    pipe solver."""
    beta = tau_w / radius

    def sigma(g):
        return ink.regularized_viscosity(g, **regularization) * g

    rate_w = scipy.optimize.brentq(lambda g: float(sigma(g)) - tau_w, 1e-12, 10.0, xtol=1e-15, rtol=1e-15)
    nodes, weights = np.polynomial.legendre.leggauss(16)
    edges = np.linspace(np.log(rate_w) - 60.0, np.log(rate_w), 301)
    half = 0.5 * np.diff(edges)
    t = (0.5 * (edges[:-1] + edges[1:]))[:, None] + half[:, None] * nodes[None, :]
    g = jnp.asarray(np.exp(t).ravel())
    slope = jax.vmap(jax.grad(sigma))(g)
    q = (
        np.pi
        / beta**3
        * np.sum((half[:, None] * weights).ravel() * np.asarray(sigma(g) ** 2 * g * slope * g))
    )
    phi = float(ink.tau_y) / tau_w
    exact = np.pi * radius**3 * tau_w / (4 * float(ink.m)) * (1 - 4 * phi / 3 + phi**4 / 3)
    return q / exact - 1.0


def test_regularization_error_is_first_order():
    """The documented scaling: the relative Q error of both regularisations is first order in 1/M (resp. ε),
    (0.86 s)/M and ε·(0.94 s) at φ = 0.5 (σ_w = 1 Pa, η_p = 1 Pa s; the docstring's numbers, to 5 %)."""
    ink = R.Bingham(tau_y=0.5, eta_p=1.0)
    e3, e4 = (_regularized_pipe_flow_error(ink, M=M_) for M_ in (1e3, 1e4))
    assert e3 / e4 == _approx(10.0, rel=0.05)  # first order
    assert e4 * 1e4 == _approx(0.86, rel=0.05)
    b3, b4 = (_regularized_pipe_flow_error(ink, method="bercovier-engelman", epsilon=e) for e in (1e-3, 1e-4))
    assert b3 / b4 == _approx(10.0, rel=0.05)
    assert b4 / 1e-4 == _approx(0.94, rel=0.05)


@pytest.mark.parametrize(
    ("factory", "match"),
    [
        (
            lambda: R.HerschelBulkley(-1.0, 1.0, 0.5),
            r"'tau_y' = -1.0 is outside the valid range \[0, inf\) Pa",
        ),
        (lambda: R.HerschelBulkley(1.0, 0.0, 0.5), r"'m' = 0.0 is outside the valid range \(0, inf\)"),
        (lambda: R.HerschelBulkley(1.0, 1.0, -0.5), r"'n' = -0.5"),
        (lambda: R.HerschelBulkley(float("nan"), 1.0, 0.5), "'tau_y' = nan"),
        (lambda: R.Bingham(1.0, -2.0), r"Bingham: parameter 'eta_p' = -2.0"),
        (lambda: R.Casson(1.0, 0.0), r"Casson: parameter 'eta_c' = 0.0"),
        (lambda: R.Casson(-1.0, 1.0), r"Casson: parameter 'tau_y' = -1.0"),
        (lambda: R.Bingham(1.0, 1.0).regularized_viscosity(1.0), "needs the stress-growth time 'M'"),
        (
            lambda: R.Bingham(1.0, 1.0).regularized_viscosity(1.0, method="bercovier-engelman"),
            "needs the shear-rate scale 'epsilon'",
        ),
        (lambda: R.Bingham(1.0, 1.0).regularized_viscosity(1.0, M=-1.0), "'M' = -1.0"),
        (lambda: R.Casson(1.0, 1.0).regularized_viscosity(1.0, method="bogus"), "unknown method 'bogus'"),
        (lambda: R.make_ink("bingham", tau_y=1.0), r"missing parameter\(s\) \['eta_p'\]"),
        (lambda: R.make_ink("casson", tau_y=1.0, eta_c=1.0, n=1.0), r"unknown parameter\(s\) \['n'\]"),
    ],
)
def test_bad_input(factory, match):
    with pytest.raises(ValueError, match=match):
        factory()


def test_make_ink_valid_and_dtype():
    assert isinstance(R.make_ink("herschel-bulkley", tau_y=1.0, m=2.0, n=0.5), R.HerschelBulkley)
    assert isinstance(R.make_ink("HB", tau_y=1.0, m=2.0, n=0.5), R.HerschelBulkley)
    bingham = R.make_ink("bingham", tau_y=1.0, eta_p=2.0)
    assert isinstance(bingham, R.Bingham) and float(bingham.n) == 1.0
    assert isinstance(R.make_ink("casson", tau_y=1.0, eta_c=2.0), R.Casson)
    for name in ("herschel-bulkley", "bingham", "casson"):
        assert name in R.MODELS
    # the traced predicate is the constructor's range
    valid = jax.jit(lambda p: R.HerschelBulkley(p[0], p[1], p[2]).valid())
    assert bool(valid(jnp.array([0.0, 1.0, 0.5])))
    for bad in ([-1.0, 1.0, 0.5], [1.0, 0.0, 0.5], [1.0, 1.0, 0.0], [np.inf, 1.0, 0.5]):
        assert not bool(valid(jnp.array(bad))), bad
    assert not bool(jax.jit(lambda t: R.Casson(t, 1.0).valid())(-1.0))
    f32 = np.float32
    ink = R.HerschelBulkley(f32(1.0), f32(2.0), 0.5)
    assert ink.m.dtype == jnp.float32 and ink.n.dtype == jnp.float32
    assert ink.viscosity(jnp.asarray([1.0], jnp.float32)).dtype == jnp.float32
    assert R.Casson(f32(1.0), f32(2.0)).yield_stress().dtype == jnp.float32


# ================================================================================================ pipe flow


@pytest.fixture(scope="module")
def hb_batch():
    """All (n, φ) reference cases in one jitted, vmapped solve (one compilation)."""
    cases = [(n, phi) for n in N_VALUES for phi in PHI_VALUES]
    params = jnp.asarray([[phi * TAU_W, M, n] for n, phi in cases])
    radii = jnp.asarray(np.stack([_radii(phi) * RADIUS for _, phi in cases]))

    @jax.jit
    @jax.vmap
    def batch(p, r):
        ink = R.HerschelBulkley(p[0], p[1], p[2])
        sol = pipe.solve(ink, RADIUS, pressure_gradient=-2.0 * TAU_W / RADIUS, throw=False)
        return sol, sol.velocity(r), sol.partial_flow_rate(r), sol.shear_rate(r), sol.viscosity(r)

    return cases, batch(params, radii)


def test_herschel_bulkley_against_mpmath_quadrature(hb_batch):
    cases, (sol, u, partial, rate, eta) = hb_batch
    assert _codes(sol.result) == [SUCCESSFUL] * len(cases)
    worst = 0.0
    for i, (n, phi) in enumerate(cases):
        tau_y = phi * TAU_W
        r = _radii(phi) * RADIUS
        q, u_max, mean_rate, u_ref = _mp_reference(_mp_hb_rate(tau_y, M, n), tau_y, TAU_W / RADIUS, RADIUS, r)
        # 1e-14 relative: the closed form is a sum of positive terms (a few ulp each); the float64 power
        # (S/m)^(1/n) = exp(ln(S/m)/n) carries up to |ln(S/m)|/n ulp (≤ 20 ulp at n = 0.1). Measured: ≤ 2.4e-15
        tol = 1e-14
        for got, ref in ((sol.flow_rate[i], q), (sol.u_max[i], u_max), (sol.mean_shear_rate[i], mean_rate)):
            worst = max(worst, abs(float(got) / float(ref) - 1))
            assert float(got) == _approx(float(ref), rel=tol), (n, phi)
        # u(r): pointwise relative 3e-14, also next to the wall (the expm1/log1p form); exactly 0 at the wall
        ref = np.array([float(v) for v in u_ref])
        np.testing.assert_allclose(np.asarray(u[i])[:-1], ref[:-1], rtol=tol, err_msg=f"n={n} phi={phi}")
        assert float(u[i][-1]) == 0.0
        # the plug: rigid body at u_max, γ̇ = 0, η = inf; plug radius σ_y/β
        assert float(sol.plug_radius[i]) == _approx(phi * RADIUS, rel=1e-15)
        np.testing.assert_array_equal(np.asarray(u[i])[:3], float(u[i][0]))  # one rigid velocity
        assert float(u[i][0]) == _approx(float(sol.u_max[i]), rel=2 * EPS)
        np.testing.assert_array_equal(np.asarray(rate[i])[:2], 0.0)
        assert np.all(np.asarray(eta[i])[:2] == np.inf) and np.all(np.isfinite(np.asarray(eta[i])[3:]))
        # at the plug edge r = φA (rounded) γ̇ is 0 up to the rounding of r: s_r ~ ulp(σ_w) → γ̇ ~ (1e-14)^(1/n)
        assert float(rate[i][2]) <= 1e-9 * float(sol.wall_shear_rate[i])
        assert float(sol.mean_viscosity[i]) == np.inf  # the plug's η = ∞ over a positive area
        # the partial flow rate reaches Q at the wall and is π r² u_max inside the plug
        assert float(partial[i][-1]) == _approx(float(sol.flow_rate[i]), rel=1e-14)
        np.testing.assert_allclose(
            np.asarray(partial[i])[:3], np.pi * (r[:3]) ** 2 * float(sol.u_max[i]), rtol=1e-14
        )
    assert worst < 1e-14


def test_bingham_buckingham_reiner():
    """Buckingham (1921, Proc. ASTM 21:1154) – Reiner (1926): Q = π A⁴ Δp/(8 η_p L) [1 − (4/3)φ + (1/3)φ⁴],
    u_max = A σ_w (1 − φ)²/(2η_p), φ = σ_y/σ_w (e.g. Bird, Dai & Yarusso 1983, Rev. Chem. Eng. 1:1), at 40
    digits; the first drop is below the yield stress."""
    eta_p, length = 0.8, 0.0125
    pressure_drop = np.array([0.3, 1.0, 2.0, 10.0, 100.0]) * 1e5  # [Pa]
    tau_y = 300.0
    sol = pipe.solve(R.Bingham(tau_y, eta_p), RADIUS, pressure_drop=pressure_drop, length=length, throw=False)
    for i, dp in enumerate(pressure_drop):
        with mp.workdps(40):
            dp_, a, L, ty, eta = (mp.mpf(v) for v in (dp, RADIUS, length, tau_y, eta_p))
            tau_w = a * dp_ / (2 * L)
            phi = ty / tau_w
            if phi >= 1:
                assert _codes(sol.result)[i] == BELOW and float(sol.flow_rate[i]) == 0.0
                continue
            q = mp.pi * a**4 * dp_ / (8 * eta * L) * (1 - 4 * phi / 3 + phi**4 / 3)
            u_max = a * tau_w * (1 - phi) ** 2 / (2 * eta)
        # 1e-14: a few ulp (σ_w = AΔp/(2L) is rounded once in float64, amplified by the conditioning
        # d ln Q/d ln σ_w = (1/n + 1)/(1 − φ) + … ≤ 6 here; measured ≤ 4.4e-16 in the binary-exact cases)
        assert float(sol.flow_rate[i]) == _approx(float(q), rel=1e-14)
        assert float(sol.u_max[i]) == _approx(float(u_max), rel=1e-14)
        assert float(sol.plug_velocity[i]) == float(sol.u_max[i])
        assert float(sol.plug_radius[i]) == _approx(float(phi * a), rel=1e-14)


def test_casson_closed_form_and_quadrature():
    """Casson pipe flow: Q = π A⁴ Δp/(8 η_c L) [1 − (16/7)√φ + (4/3)φ − (1/21)φ⁴] (Casson 1959; e.g. Bird,
    Dai & Yarusso 1983). The literature form is checked against the 40-digit quadrature first (an
    independent derivation), then the solver against the quadrature; the solver's own form is a
    cancellation-free sum in √σ_w − √σ_y."""
    eta_c = 0.05
    phis = np.array([0.0, 1e-4, 0.2, 0.5, 0.9, 0.99, 1 - 1e-6])
    tau_y = phis * TAU_W
    beta = TAU_W / RADIUS
    r_over_a = np.array([0.0, 0.995, 0.9999995, 0.999999999, 1.0])

    @jax.jit
    @jax.vmap
    def batch(t):
        sol = pipe.solve(R.Casson(t, eta_c), RADIUS, pressure_gradient=-2.0 * beta, throw=False)
        return sol, sol.velocity(jnp.asarray(r_over_a * RADIUS))

    sol, u = batch(jnp.asarray(tau_y))
    assert _codes(sol.result) == [SUCCESSFUL] * len(phis)
    for i, ty in enumerate(tau_y):
        rate = _mp_casson_rate(mp.mpf(ty), mp.mpf(eta_c))
        r = r_over_a * RADIUS
        q, u_max, mean_rate, u_ref = _mp_reference(rate, ty, beta, RADIUS, r)
        with mp.workdps(60):
            phi = mp.mpf(ty) / TAU_W
            literature = (
                mp.pi
                * mp.mpf(RADIUS) ** 3
                * TAU_W
                / (4 * mp.mpf(eta_c))
                * (1 - mp.mpf(16) / 7 * mp.sqrt(phi) + mp.mpf(4) / 3 * phi - phi**4 / 21)
            )
            # the textbook formula cancels as φ → 1 (its bracket is O((1 − φ)³) = 1e-18 at φ = 1 − 1e-6), so
            # it is evaluated at 60 digits; 1e-30 is then limited by the 40-digit quadrature
            assert abs(literature / q - 1) < 1e-30
        # 1e-14: a sum of positive terms (a few ulp; measured ≤ 4.4e-16 for Q); u near the wall keeps it
        # through the factored difference and the local excess stress formed from the wall
        assert float(sol.flow_rate[i]) == _approx(float(q), rel=1e-14), phis[i]
        assert float(sol.u_max[i]) == _approx(float(u_max), rel=1e-14)
        assert float(sol.mean_shear_rate[i]) == _approx(float(mean_rate), rel=1e-14)
        ref = np.array([float(v) for v in u_ref])
        np.testing.assert_allclose(np.asarray(u[i])[:-1], ref[:-1], rtol=1e-14)
    assert float(sol.mean_viscosity[0]) == _approx(eta_c, rel=1e-15)  # σ_y = 0: Newtonian


@pytest.mark.parametrize("n", [0.1, 0.5, 1.0, 1.5])
def test_vanishing_yield_stress_recovers_the_power_law(n):
    beta = 3e5
    power = pipe.solve(R.PowerLaw(M, n), RADIUS, pressure_gradient=-2 * beta)
    r = np.linspace(0.0, RADIUS, 9)
    for tau_y, tol in ((0.0, 1e-14), (1e-13 * beta * RADIUS, 2e-12)):
        # σ_y = 0: the same closed form to rounding; σ_y = 1e-13 σ_w: Q changes by O(φ/n) = O(1e-12)
        sol = pipe.solve(R.HerschelBulkley(tau_y, M, n), RADIUS, pressure_gradient=-2 * beta)
        for field in ("flow_rate", "u_max", "wall_shear_rate", "mean_shear_rate"):
            assert float(getattr(sol, field)) == _approx(float(getattr(power, field)), rel=tol), field
        np.testing.assert_allclose(
            np.asarray(sol.velocity(r)), np.asarray(power.velocity(r)), rtol=tol, atol=0
        )
        assert float(sol.plug_radius) == _approx(tau_y / beta, abs=1e-30)
    sol = pipe.solve(R.HerschelBulkley(0.0, M, n), RADIUS, pressure_gradient=-2 * beta)
    if n > 1 / 3:
        assert float(sol.mean_viscosity) == _approx(float(power.mean_viscosity), rel=1e-14)
    newtonian = pipe.solve(R.Newtonian(M), RADIUS, pressure_gradient=-2 * beta)
    bingham0 = pipe.solve(R.Bingham(0.0, M), RADIUS, pressure_gradient=-2 * beta)
    assert float(bingham0.flow_rate) == _approx(float(newtonian.flow_rate), rel=1e-15)


# ------------------------------------------------------------------------------------------- no flow


def test_no_flow_below_the_yield_stress():
    ink = R.HerschelBulkley(50.0, 2.0, 0.5)
    beta_yield = 50.0 / RADIUS
    for factor in (0.5, 1.0):  # at the yield stress exactly: no flow either
        sol = pipe.solve(ink, RADIUS, pressure_gradient=-2 * beta_yield * factor, throw=False)
        assert sol.result == RESULTS.below_yield_stress and not bool(sol.converged)
        assert "yield stress" in message(sol.result)
        assert float(sol.flow_rate) == 0.0 and float(sol.u_max) == 0.0 and float(sol.wall_shear_rate) == 0.0
        assert float(sol.plug_radius) == RADIUS and float(sol.mean_viscosity) == np.inf
        r = np.linspace(0.0, RADIUS, 5)
        np.testing.assert_array_equal(np.asarray(sol.velocity(r)), 0.0)
        np.testing.assert_array_equal(np.asarray(sol.shear_rate(r)), 0.0)
        np.testing.assert_array_equal(np.asarray(sol.partial_flow_rate(r)), 0.0)
        np.testing.assert_array_equal(np.asarray(sol.flux_fraction(r)), 0.0)  # not 0/0
    with pytest.raises(
        ValueError,
        match=r"wall shear stress -G·A/2 = 25 Pa does not exceed the ink's yield "
        r"stress tau_y = 50 Pa.*Raise the pressure gradient above 2·tau_y/A = 819200 Pa/m",
    ):
        pipe.solve(ink, RADIUS, pressure_gradient=-beta_yield)
    # under jit with throw=True: the run-time error carries the result's message
    flow = jax.jit(lambda g: pipe.solve(ink, RADIUS, pressure_gradient=g, throw=True).flow_rate)
    assert float(flow(-4 * beta_yield)) > 0
    with pytest.raises(Exception, match="does not exceed the ink's yield stress"):
        jax.block_until_ready(flow(-beta_yield))


def test_piecewise_method_refuses_yield_stress_inks():
    for ink in (R.HerschelBulkley(1.0, 1.0, 0.5), R.Bingham(1.0, 1.0), R.Casson(1.0, 1.0)):
        with pytest.raises(
            ValueError, match="method='piecewise' cannot represent the yield stress.*method='exact'"
        ):
            pipe.solve(ink, RADIUS, pressure_gradient=-1e7, method="piecewise")


def test_jit_vmap_over_pressures_across_the_yield_stress():
    """One vmapped, jitted sweep from below to above the yield stress: no NaN in values or gradients, each
    point flagged by its own result, the flowing points equal to the concrete solve."""
    ink_params = (30.0, 2.0, 0.4)
    beta_yield = 30.0 / RADIUS
    betas = beta_yield * np.array([0.2, 0.999999, 1.0, 1.000001, 1.5, 10.0])

    def q_of(p, beta):
        return pipe.solve(R.HerschelBulkley(*p), RADIUS, pressure_gradient=-2 * beta, throw=False).flow_rate

    sweep = jax.jit(
        jax.vmap(
            lambda b: pipe.solve(
                R.HerschelBulkley(*ink_params), RADIUS, pressure_gradient=-2 * b, throw=False
            )
        )
    )
    grads = jax.jit(jax.vmap(jax.grad(q_of, argnums=(0, 1)), in_axes=(None, 0)))
    sol = sweep(jnp.asarray(betas))
    assert _codes(sol.result) == [BELOW, BELOW, BELOW, SUCCESSFUL, SUCCESSFUL, SUCCESSFUL]
    for v in (sol.flow_rate, sol.u_max, sol.wall_shear_rate, sol.mean_shear_rate, sol.plug_radius):
        assert np.all(np.isfinite(np.asarray(v)))
    np.testing.assert_array_equal(np.asarray(sol.flow_rate)[:3], 0.0)
    np.testing.assert_array_equal(np.asarray(sol.plug_radius)[:3], RADIUS)
    g_params, g_beta = grads(tuple(jnp.asarray(p) for p in ink_params), jnp.asarray(betas))
    for g in (*g_params, g_beta):
        assert np.all(np.isfinite(np.asarray(g)))
        np.testing.assert_array_equal(np.asarray(g)[:3], 0.0)  # Q ≡ 0 below the yield stress
    for i in (3, 4, 5):
        concrete = pipe.solve(R.HerschelBulkley(*ink_params), RADIUS, pressure_gradient=-2 * betas[i])
        assert float(sol.flow_rate[i]) == _approx(float(concrete.flow_rate), rel=1e-15)


# ------------------------------------------------------------------------------------------- gradients


def _central_difference(f, x0, j, h):
    """(f(x0 + h e_j) − f(x0 − h e_j))/(2h) for a jitted f of a parameter vector."""
    e = np.zeros_like(x0)
    e[j] = h
    return (float(f(jnp.asarray(x0 + e))) - float(f(jnp.asarray(x0 - e)))) / (2 * h)


@pytest.mark.parametrize("model", ["herschel-bulkley", "casson"])
def test_gradients_against_finite_differences(model):
    """jax.grad of Q(σ_y, m, n, A, G) and of G(Q) (implicit differentiation of the flow-rate solve) against
    central differences. Steps are 1e-5 of each parameter's own scale (for σ_y and the drive, of the excess
    stress σ_w − σ_y, the scale Q varies on): truncation O(h²) ≈ 1e-10 and rounding ε/h ≈ 1e-11, so 1e-7
    relative leaves a margin of 1000."""
    if model == "herschel-bulkley":
        make = lambda p: R.HerschelBulkley(p[0], p[1], p[2])  # noqa: E731
        base = [(30.0, 2.0, 0.4), (30.0, 2.0, 1.0), (30.0, 2.0, 1.5)]
    else:
        make = lambda p: R.Casson(p[0], p[1])  # noqa: E731
        base = [(30.0, 0.1)]
    radius = 1.3e-4  # not a power of two: gradients in the radius are part of the test
    for params in base:
        for phi in (0.01, 0.5, 0.9):
            beta = params[0] / (phi * radius)
            excess = beta * radius - params[0]
            x0 = np.array([*params, radius, -2 * beta])
            steps = np.array(
                [
                    1e-5 * min(params[0], excess),
                    *(1e-5 * np.array(params[1:])),
                    1e-5 * radius * excess / (beta * radius),
                    1e-5 * 2 * excess / radius,
                ]
            )

            def q_of(x):
                return pipe.solve(make(x[:-2]), x[-2], pressure_gradient=x[-1], throw=False).flow_rate

            grad = np.asarray(jax.jit(jax.grad(q_of))(jnp.asarray(x0)))
            q_jit = jax.jit(q_of)
            for j in range(len(x0)):
                fd = _central_difference(q_jit, x0, j, steps[j])
                assert grad[j] == _approx(fd, rel=1e-7), (model, params, phi, j)

            # flow-rate drive: G(Q) through the implicit function theorem
            q0 = float(q_of(jnp.asarray(x0)))
            y0 = np.array([*params, radius, q0])

            def g_of(y):
                return pipe.solve(make(y[:-2]), y[-2], flow_rate=y[-1], throw=False).pressure_gradient

            grad_g = np.asarray(jax.jit(jax.grad(g_of))(jnp.asarray(y0)))
            g_jit = jax.jit(g_of)
            assert float(g_jit(jnp.asarray(y0))) == _approx(-2 * beta, rel=1e-13)
            steps_g = steps.copy()
            steps_g[-1] = 1e-5 * q0
            for j in range(len(y0)):
                fd = _central_difference(g_jit, y0, j, steps_g[j])
                assert grad_g[j] == _approx(fd, rel=1e-7), (model, params, phi, "G(Q)", j)


def test_gradients_next_to_the_yield_stress_against_mpmath():
    """φ = 1 − 1e-6 (the plug fills all but 1e-6 of the radius) and n = 0.1: Q ~ (σ_w − σ_y)^(1/n + 1) is tiny
    but finite, and so are its gradients; they equal the 40-digit derivatives of the quadrature (mp.diff) to
    1e-13 (the derivatives of the closed form are sums of positive terms too, plus ln(S/m) factors for n)."""
    radius = RADIUS
    tau_w = TAU_W
    for n in (0.1, 0.5, 1.0):
        tau_y = tau_w * (1 - 1e-6)
        x0 = jnp.asarray([tau_y, M, n, tau_w / radius])

        def q_of(x):
            return pipe.solve(
                R.HerschelBulkley(x[0], x[1], x[2]), radius, pressure_gradient=-2 * x[3]
            ).flow_rate

        q = float(q_of(x0))
        grad = np.asarray(jax.grad(q_of)(x0))
        assert q > 0 and np.all(np.isfinite(grad))

        def mp_q(ty, m, n_, beta):
            return _mp_reference(_mp_hb_rate(ty, m, n_), ty, beta, radius, [])[0]

        with mp.workdps(40):
            args = [mp.mpf(float(v)) for v in x0]
            ref_q = mp_q(*args)
            ref = [mp.diff(lambda t, j=j, a=args: mp_q(*a[:j], t, *a[j + 1 :]), args[j]) for j in range(4)]
        # Q: 1e-14 — the excess stress S = σ_w − σ_y ≈ 1e-4 Pa is exact (Sterbenz: σ_w, σ_y within a factor
        # 2), and the power (S/m)^(1/n) = exp(ln(S/m)/n) costs |ln(S/m)|/n ≈ 12 ulp at n = 0.1 (measured
        # 2.8e-15). The reference takes the same float64 inputs, so the problem's conditioning (1/n + 1)/(1 − φ)
        # ≈ 1e7 with respect to σ_w does not enter.
        assert q == _approx(float(ref_q), rel=1e-14)
        # gradients: 1e-13 (the same sums differentiated, plus a ln(S/m) factor for n; measured ≤ 3e-15)
        np.testing.assert_allclose(grad, [float(v) for v in ref], rtol=1e-13)


# ------------------------------------------------------------------------------------------- flow-rate drive


def test_flow_rate_drive_round_trip():
    """Q → G → Q for every model across φ, including the hard cases φ → 1 and n = 0.1, in one vmapped call
    per model; Newton in ln(σ_w − σ_y) converges in a few iterations everywhere."""
    cases = {
        "herschel-bulkley": (
            lambda p: R.HerschelBulkley(p[0], p[1], p[2]),
            [(30.0, 2.0, n) for n in (0.1, 0.5, 1.0, 1.5)],
        ),
        "casson": (lambda p: R.Casson(p[0], p[1]), [(30.0, 0.1, 0.0)]),
    }
    phis = np.array([1e-8, 0.01, 0.5, 0.99, 1 - 1e-6])
    for name, (make, rows) in cases.items():
        for row in rows:
            betas = jnp.asarray(row[0] / (phis * RADIUS))
            forward = jax.jit(
                jax.vmap(
                    lambda b, row=row, make=make: pipe.solve(
                        make(jnp.asarray(row)), RADIUS, pressure_gradient=-2 * b, throw=False
                    )
                )
            )
            backward = jax.jit(
                jax.vmap(
                    lambda q, row=row, make=make: pipe.solve(
                        make(jnp.asarray(row)), RADIUS, flow_rate=q, throw=False
                    )
                )
            )
            q = forward(betas).flow_rate
            sol = backward(q)
            assert _codes(sol.result) == [SUCCESSFUL] * len(phis), (name, row)
            # the flow rate is met to 5e-14 (the fields are computed from the solved excess stress S): ln S is
            # exact to an ulp of |ln S| <= 20, and Q ∝ S^(1/n + 1) turns that into 11·20·1.1e-16 ≈ 2.4e-14
            np.testing.assert_allclose(np.asarray(sol.flow_rate), np.asarray(q), rtol=5e-14)
            # G to the conditioning of G(Q): d ln G/d ln Q = (1 − φ)/(1/n + 1) near the yield, so G is
            # better conditioned than Q; 1e-13 relative leaves a margin for the Newton tolerance
            np.testing.assert_allclose(np.asarray(sol.pressure_gradient), -2 * np.asarray(betas), rtol=1e-13)
            np.testing.assert_allclose(np.asarray(sol.plug_radius), phis * RADIUS, rtol=1e-12)
            assert int(np.max(np.asarray(sol.iterations))) <= 30, (name, row, np.asarray(sol.iterations))


# ------------------------------------------------------------------------------------------- command line
def test_cli_pipe_with_a_yield_stress_ink(capsys, monkeypatch):
    """`jaxprint pipe --model herschel-bulkley --tau-y ...`: the JSON has the plug radius σ_y/β of the
    library's solution (same solver: equal to rounding); below the yield stress exit status 2 with a message
    that names both stresses and the pressure gradient needed."""
    import json

    from jaxprint.cli import main

    monkeypatch.setenv("JAXPRINT_CACHE_DIR", "off")
    argv = ["pipe", "--model", "herschel-bulkley", "--tau-y", "50Pa", "--m", "10", "--n", "0.5",
            "--radius", "255um", "--length", "28mm", "--pressure", "1bar", "--json"]  # fmt: skip
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    beta = 1e5 / 28e-3 / 2  # -G/2 [Pa/m]
    assert out["plug_radius"] == pytest.approx(50.0 / beta, rel=1e-12, abs=0)
    reference = pipe.solve(R.HerschelBulkley(50.0, 10.0, 0.5), 255e-6, pressure_drop=1e5, length=28e-3)
    assert out["flow_rate"] == pytest.approx(float(reference.flow_rate), rel=1e-12, abs=0)
    assert main([*argv[:4], "5kPa", *argv[5:]]) == 2
    err = capsys.readouterr().err
    assert "yield stress 5000 Pa" in err and "does not flow" in err and "Pa/m" in err
