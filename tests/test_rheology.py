"""Viscosity models against closed forms, identities of pipe.md §1, and an independent root finder."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize
from hypothesis import given, settings
from hypothesis import strategies as st
from jax.test_util import check_grads

from jaxprint import rheology as R

INKS = {
    "newtonian": R.Newtonian(eta=3.0),
    "power_law": R.PowerLaw(m=2.0, n=0.4),
    "power_law_n005": R.PowerLaw(m=2.0, n=0.05),
    "cross3": R.Cross(eta0=10.0, K=0.05, alpha=0.75),
    "cross_ratio_1e9": R.Cross(eta0=1e3, K=1.0, alpha=0.95, eta_inf=1e-6),
    "cross_alpha1": R.Cross(eta0=10.0, K=0.05, alpha=1.0),
    "cy_chitosan": R.CarreauYasuda(eta0=5807.0, eta_inf=0.0, K=5.33, a1=1.35, a2=0.87),
    "cy_tutorial": R.CarreauYasuda(eta0=1e2, eta_inf=1e-3, K=1e-3, a1=0.3, a2=0.9),
    "cy_simplified": R.CarreauYasuda(eta0=100.0, eta_inf=0.0, K=1.0, a1=1.0, a2=1.0),
    "cy_n005": R.CarreauYasuda(eta0=10.0, eta_inf=0.0, K=0.1, a1=2.0, a2=0.95),
    "tabulated": R.Tabulated([1e-2, 1e-1, 1.0, 10.0, 100.0, 1e3], [10.0, 9.5, 7.0, 3.0, 1.0, 0.4]),
}


def _reference_cy(eta0, eta_inf, K, a1, a2, rate):
    """pub1 eq. (9) typed independently in numpy."""
    return eta_inf + (eta0 - eta_inf) / (1.0 + (K * rate) ** a1) ** (a2 / a1)


def test_viscosity_closed_forms():
    rate = np.logspace(-4, 6, 41)
    # rel 1e-13: same formula evaluated by numpy vs jax, a few ulps of exp/log differences
    np.testing.assert_allclose(INKS["power_law"].viscosity(rate), 2.0 * rate ** (0.4 - 1.0), rtol=1e-13)
    np.testing.assert_allclose(
        INKS["cy_chitosan"].viscosity(rate), _reference_cy(5807.0, 0.0, 5.33, 1.35, 0.87, rate), rtol=1e-13
    )
    np.testing.assert_allclose(
        INKS["cross_ratio_1e9"].viscosity(rate), 1e-6 + (1e3 - 1e-6) / (1.0 + rate**0.95), rtol=1e-13
    )
    np.testing.assert_allclose(INKS["newtonian"].viscosity(rate), 3.0, rtol=0)
    # zero shear: plateau values, never NaN
    assert float(INKS["cross3"].viscosity(0.0)) == 10.0
    assert float(INKS["cy_tutorial"].viscosity(0.0)) == 1e2
    assert float(INKS["power_law"].viscosity(0.0)) == np.inf


def test_cross_identities():
    """pipe.md §1: η(1/K) = η0/2 for Cross-3 and any α; CY with a1 = a2 = α and η∞ = 0 is Cross-3."""
    for alpha in (0.0, 0.2, 0.6, 0.95, 1.0):
        ink = R.Cross(eta0=7.0, K=0.3, alpha=alpha)
        assert float(ink.viscosity(1 / 0.3)) == pytest.approx(3.5, abs=0, rel=1e-15)
    rate = np.logspace(-5, 7, 25)
    cross = R.Cross(eta0=6.8, K=1 / 27.9, alpha=0.78)
    cy = R.CarreauYasuda(eta0=6.8, eta_inf=0.0, K=1 / 27.9, a1=0.78, a2=0.78)
    np.testing.assert_allclose(cross.viscosity(rate), cy.viscosity(rate), rtol=1e-14)


def test_high_shear_power_law_limit():
    """Thesis (2.10)/(2.11): m = η0 K^-α, n = 1 − α when (Kγ̇)^α ≫ 1."""
    eta0, K, alpha = 10.0, 0.05, 0.6
    ink = R.Cross(eta0=eta0, K=K, alpha=alpha)
    rate = 1e12  # (Kγ̇)^α ≈ 3e6: relative deviation ≈ (Kγ̇)^-α ≈ 3e-7
    m, n = eta0 * K**-alpha, 1 - alpha
    assert float(ink.viscosity(rate)) == pytest.approx(m * rate ** (n - 1), abs=0, rel=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(INKS))
def test_inverse_flow_curve_round_trip(name):
    ink = INKS[name]
    stress = np.logspace(-6, 8, 57)
    limit = float(ink.stress_limit())
    stress = stress[stress < 0.999 * limit]
    rate = ink.shear_rate_at_stress(stress)
    assert np.all(np.isfinite(rate)) and np.all(np.diff(np.asarray(rate)) > 0)
    # The inversion converges to machine precision in ln γ̇. Re-evaluating σ(γ̇) in floating point has a
    # condition number ~ |ln(Kγ̇)| (the power (Kγ̇)^a is exp(a ln(Kγ̇))), so allow 2e-15·(10 + |ln γ̇|) per point.
    tolerance = 2e-15 * (10.0 + np.abs(np.log(np.asarray(rate))))
    relative = np.abs(np.asarray(ink.stress(rate)) / stress - 1.0)
    assert np.all(relative <= tolerance), (relative / tolerance).max()
    assert float(ink.shear_rate_at_stress(0.0)) == 0.0


def test_inverse_against_brentq():
    """Independent root finder (scipy brentq on σ(γ̇) − τ) for the tutorial CY (pipe.md §4.7)."""
    p = dict(eta0=1e2, eta_inf=1e-3, K=1e-3, a1=0.3, a2=0.9)
    ink = R.CarreauYasuda(**p)
    for tau in (1e-3, 1.0, 50.0, 1e3, 1e5):
        ref = scipy.optimize.brentq(
            lambda lg, tau=tau: np.log(_reference_cy(**p, rate=np.exp(lg)) * np.exp(lg) / tau),
            -60,
            60,
            xtol=1e-15,
        )
        # rel 1e-13: brentq's xtol 1e-15 in ln γ̇ plus numpy/jax rounding
        assert float(ink.shear_rate_at_stress(tau)) == pytest.approx(np.exp(ref), abs=0, rel=1e-13)


@pytest.mark.slow
def test_stress_limited_closed_forms():
    """Cross α = 1 and CY a2 = 1 (η∞ = 0) saturate at η0/K; γ̇ = τ/(η0 − Kτ) (pub1 (S-79))."""
    tau = np.array([1.0, 50.0, 97.5, 99.99])
    expected = tau / (100.0 - tau)
    # the problem's condition number is 1/(1 − Kτ/η0) (cancellation near the limit): allow 10 eps times it
    tolerance = 10 * 2.2e-16 / (1.0 - tau / 100.0)
    for ink in (INKS["cy_simplified"], R.Cross(100.0, 1.0, 1.0)):
        assert np.all(np.abs(np.asarray(ink.shear_rate_at_stress(tau)) / expected - 1) <= tolerance)
    with pytest.raises(ValueError, match="stress limit"):
        INKS["cy_simplified"].shear_rate_at_stress(100.0)


@pytest.mark.slow
@pytest.mark.parametrize(
    "name", ["cross3", "cy_chitosan", "cy_tutorial", "cross_ratio_1e9", "tabulated", "cy_n005"]
)
def test_inverse_gradients(name):
    """Implicit differentiation vs finite differences (check_grads, float64)."""
    ink = INKS[name]
    tau = jnp.asarray(37.0)

    def f(ink_, tau_):
        return jnp.log(ink_.shear_rate_at_stress(tau_))

    # eps 1e-6 on O(1) log-parameters: FD truncation ~1e-10, well inside check_grads' 1e-5 default
    check_grads(f, (ink, tau), order=1, modes=("fwd", "rev"), eps=1e-6)


@pytest.mark.slow
def test_vmap_over_parameters():
    eta0 = jnp.array([1.0, 10.0, 100.0])

    def rate(e0):
        return R.Cross(eta0=e0, K=0.05, alpha=0.6).shear_rate_at_stress(20.0)

    batched = jax.vmap(rate)(eta0)
    looped = np.array([float(rate(e)) for e in eta0])
    np.testing.assert_allclose(batched, looped, rtol=1e-14)


# ---------------------------------------------------------------------------------------------- Tabulated


@pytest.mark.slow
def test_tabulated_power_law_data_is_exact():
    """Monotone cubic interpolation reproduces data that lie on a power law (a straight line in log-log)."""
    rate = np.logspace(-2, 4, 7)
    ink = R.Tabulated(rate, 2.0 * rate ** (0.3 - 1))
    probe = np.logspace(-2, 4, 50)
    np.testing.assert_allclose(ink.viscosity(probe), 2.0 * probe ** (0.3 - 1), rtol=1e-12)
    # Newtonian continuation outside the data (pipe.md §2.2, S-3/S-4)
    assert float(ink.viscosity(1e-5)) == pytest.approx(2.0 * 1e-2 ** (0.3 - 1), abs=0, rel=1e-13)
    assert float(ink.viscosity(1e7)) == pytest.approx(2.0 * 1e4 ** (0.3 - 1), abs=0, rel=1e-13)


@pytest.mark.slow
def test_tabulated_converges_to_model():
    """Sampled Cross data: PCHIP interpolation error falls with sampling density (at least 3rd order)."""
    ink_true = R.Cross(eta0=10.0, K=0.05, alpha=0.6)
    probe = np.logspace(-1, 3, 301)
    errors = []
    for per_decade in (4, 8, 16):
        rate = np.logspace(-2, 4, 6 * per_decade + 1)
        tab = R.Tabulated(rate, np.asarray(ink_true.viscosity(rate)))
        errors.append(
            np.max(np.abs(np.asarray(tab.viscosity(probe)) / np.asarray(ink_true.viscosity(probe)) - 1))
        )
    assert errors[2] < 1e-4
    assert errors[0] / errors[1] > 6 and errors[1] / errors[2] > 6  # order >= ~2.6 (PCHIP is O(h^3)–O(h^4))


@pytest.mark.slow
@settings(max_examples=30, deadline=None)
@given(
    st.lists(st.floats(min_value=-0.95, max_value=0.0), min_size=2, max_size=8),
    st.floats(min_value=-3, max_value=3),
)
def test_tabulated_flow_curve_monotone(slopes, log_eta0):
    """Property: for any data with an increasing flow curve, the interpolated σ(γ̇) is increasing."""
    log_rate = np.arange(len(slopes) + 1, dtype=float)
    log_eta = log_eta0 + np.concatenate([[0.0], np.cumsum(slopes)])
    ink = R.Tabulated(np.exp(log_rate), np.exp(log_eta))
    x = np.linspace(-2, len(slopes) + 2, 400)
    ls = np.asarray(ink.log_stress(jnp.asarray(x)))
    assert np.all(np.diff(ls) > 0)


# ---------------------------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "factory, match",
    [
        (lambda: R.Newtonian(eta=-1.0), "'eta' = -1"),
        (lambda: R.Newtonian(eta=float("nan")), "'eta' = nan"),
        (lambda: R.PowerLaw(m=1.0, n=0.0), "'n' = 0"),
        (lambda: R.PowerLaw(m=float("inf"), n=0.5), "'m' = inf"),
        (lambda: R.Cross(eta0=10.0, K=0.05, alpha=1.2), r"'alpha' = 1.2 is outside the valid range \[0, 1\]"),
        (lambda: R.Cross(eta0=10.0, K=-1.0, alpha=0.5), "'K' = -1"),
        (lambda: R.Cross(eta0=1.0, K=1.0, alpha=0.5, eta_inf=2.0), "'eta_inf'"),
        (lambda: R.CarreauYasuda(10.0, 0.0, 1.0, 2.0, 1.5), "'a2' = 1.5 gives a non-monotone flow curve"),
        (lambda: R.CarreauYasuda(10.0, 0.0, 1.0, 0.0, 0.5), "'a1' = 0"),
        (lambda: R.Tabulated([1.0, 1.0, 2.0], [1.0, 1.0, 1.0]), "strictly increasing"),
        (lambda: R.Tabulated([1.0, 2.0, 3.0], [1.0, 0.2, 0.1]), "flow curve"),
        (lambda: R.Tabulated([1.0], [1.0]), "at least 2"),
        (lambda: R.Tabulated([1.0, -2.0], [1.0, 1.0]), "'shear_rate'"),
        (lambda: R.make_ink("maxwell", tau_y=1.0), "unknown ink model 'maxwell'"),
        (lambda: R.make_ink("cross", eta0=1.0, K=1.0, alpha=0.5, n=2.0), r"unknown parameter\(s\) \['n'\]"),
        (lambda: R.make_ink("cross", eta0=1.0, K=1.0), r"missing parameter\(s\) \['alpha'\]"),
    ],
)
def test_bad_input(factory, match):
    with pytest.raises(ValueError, match=match):
        factory()


def test_cy_a2_above_one_accepted_when_monotone():
    """a2 > 1 with a large enough η∞ keeps σ(γ̇) increasing (checked numerically), so it is accepted."""
    ink = R.CarreauYasuda(eta0=10.0, eta_inf=5.0, K=1.0, a1=2.0, a2=1.5)
    rate = np.logspace(-3, 3, 200)
    assert np.all(np.diff(np.asarray(ink.stress(rate))) > 0)


def test_make_ink_aliases():
    ink = R.make_ink("Carreau-Yasuda", eta0=1.0, eta_inf=0.0, K=1.0, a1=1.0, a2=0.5)
    assert isinstance(ink, R.CarreauYasuda)
    assert isinstance(R.make_ink("power-law", m=1.0, n=0.5), R.PowerLaw)


# ------------------------------------------------------------------------------------------- dtype policy
def test_dtype_follows_the_parameters():
    """Float32 parameters keep float32 (the model evaluates in float32, within float32 rounding of the
    float64 value); Python numbers get the default float (float64 here: conftest enables x64)."""
    f32 = np.float32
    ink32 = R.Cross(eta0=f32(6.8), K=f32(0.0358), alpha=f32(0.78))
    ink64 = R.Cross(eta0=6.8, K=0.0358, alpha=0.78)
    assert ink32.eta0.dtype == jnp.float32 and ink64.eta0.dtype == jnp.float64
    rate32 = jnp.asarray([1.0, 100.0], jnp.float32)
    eta32 = ink32.viscosity(rate32)
    assert eta32.dtype == jnp.float32
    eta64 = ink64.viscosity(jnp.asarray([1.0, 100.0]))
    # float32 rounding of the parameters and the arithmetic: a few ulp of 2^-23 ~ 1.2e-7
    np.testing.assert_allclose(np.asarray(eta32, np.float64), np.asarray(eta64), rtol=2e-6)
    for model in (R.Newtonian(f32(2.0)), R.PowerLaw(f32(3.0), f32(0.5))):
        assert model.viscosity(rate32).dtype == jnp.float32
