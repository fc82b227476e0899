"""Half-space indentation models of AFM tips (jaxprint._afm.halfspace, public in jaxprint.afm) and their fits
to approach curves (jaxprint.fit._halfspace, public in jaxprint.fit.afm).

Oracles: closed-form limits (the exact sphere tends to Hertz with the coefficient −1/10 of δ/R), an independent
high-precision quadrature of Sneddon's general axisymmetric punch formulas (mpmath), values of nanite 4.2.3's
model functions, jax.grad against finite differences; synthetic curves with known parameters and noise (a
Monte Carlo over noise seeds checks the standard errors), the map fit against single fits, and nanite's fits of
real instrument files (tests/data/afm/nanite_reference.json).

Compilation: every model shares one compiled program (the model is a traced index), so the module compiles
the single fit once per curve length and the map once per padded shape (module-scoped fixtures).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import mpmath as mp
import numpy as np
import pytest
from jax.test_util import check_grads

from jaxprint import afm
from jaxprint.fit import afm as fit_afm

DATA = Path(__file__).parent / "data" / "afm"
R = 5e-6  # tip radius of the synthetic curves [m]
ALPHA = 0.35  # half angle of the sharp tips [rad] (20°)
GEOMETRY = {
    "paraboloid": {"tip_radius": R},
    "sneddon_sphere": {"tip_radius": R},
    "cone": {"half_angle": ALPHA},
    "pyramid4": {"half_angle": ALPHA},
    "pyramid3": {"half_angle": ALPHA},
}
E_TRUE, CP_TRUE, BASELINE_TRUE = 2500.0, 0.3e-6, 2e-11  # [Pa], [m], [N]
X = np.linspace(2e-6, -3e-6, 400)  # tip positions of the synthetic approach curves [m] (3.3 µm indentation)
N_SEEDS = 50
NOISE_FRACTION = 0.01  # force noise σ as a fraction of the largest indentation force


def _clean(model, x=X):
    return np.asarray(afm.indentation_force(model, CP_TRUE - x, E_TRUE, **GEOMETRY[model])) + BASELINE_TRUE


def _noisy(model, seed, x=X):
    clean = _clean(model, x)
    sigma = NOISE_FRACTION * (clean.max() - BASELINE_TRUE)
    # RandomState: a frozen bit stream (NumPy's compatibility policy), so the curves never change
    return clean + sigma * np.random.RandomState(seed).standard_normal(x.size), sigma


# --------------------------------------------------------------------------------------------------------
# models
# --------------------------------------------------------------------------------------------------------

# nanite 4.2.3 (+ nanite_model_sneddon_spher 1.0.2) in a scratch venv (pip install nanite==4.2.3
# nanite_model_sneddon_spher), models_available[key].module.model_func(tip, E=..., R=.../alpha=25 [deg],
# nu=..., contact_point=0, baseline=0) at the tip positions below (so δ = −tip); printed with repr().
NANITE_TIP = np.array([-0.1e-6, -0.5e-6, -1.0e-6, -2.0e-6, -4.0e-6, 0.3e-6])
NANITE = {
    ("hertz_para", 3000.0, 10e-6, 0.5): [
        5.333333333333334e-10,
        5.962847939999439e-09,
        1.6865480854231354e-08,
        4.770278351999551e-08,
        1.3492384683385083e-07,
        0.0,
    ],
    ("sneddon_spher", 3000.0, 10e-6, 0.5): [
        5.327999368973616e-10,
        5.933016503627942e-09,
        1.6696637884208145e-08,
        4.674674986057224e-08,
        1.2950821174743386e-07,
        0.0,
    ],
    ("sneddon_spher", 1500.0, 2e-6, 0.3): [
        9.779697533452706e-11,
        1.071360200818252e-09,
        2.9521529979978855e-09,
        7.909969056675085e-09,
        2.0002434553760864e-08,
        0.0,
    ],
    ("hertz_cone", 3000.0, 25.0, 0.5): [
        1.1874427007515806e-11,
        2.9686067518789517e-10,
        1.1874427007515807e-09,
        4.749770803006323e-09,
        1.899908321202529e-08,
        0.0,
    ],
    ("hertz_pyr3s", 3000.0, 25.0, 0.5): [
        1.657630463209389e-11,
        4.1440761580234725e-10,
        1.657630463209389e-09,
        6.630521852837556e-09,
        2.6522087411350224e-08,
        0.0,
    ],
}
# sneddon_spher_approx (the 5-term series of the exact sphere) at the same points, E = 3000, R = 10 µm, ν = 0.5
NANITE_SPHERE_SERIES = [
    5.327999368970315e-10,
    5.933016503586207e-09,
    1.6696637880027882e-08,
    4.6746749491948045e-08,
    1.2950817988609015e-07,
    0.0,
]
OURS = {
    "hertz_para": "paraboloid",
    "sneddon_spher": "sneddon_sphere",
    "hertz_cone": "cone",
    "hertz_pyr3s": "pyramid3",
}


@pytest.mark.parametrize("key", list(NANITE))
def test_models_match_nanite(key):
    name, E, geometry, nu = key
    model = OURS[name]
    kwargs = (
        {"tip_radius": geometry}
        if afm.HALFSPACE_MODELS[model].geometry == "tip_radius"
        else {"half_angle": math.radians(geometry)}
    )
    ours = np.asarray(afm.indentation_force(model, -NANITE_TIP, E, nu=nu, **kwargs))
    # closed forms: rounding only; the sphere: nanite bisects a to a relative δ error of 1e-12 (F: ~1.5e-12)
    rtol = 1e-11 if model == "sneddon_sphere" else 1e-14
    np.testing.assert_allclose(ours, NANITE[key], rtol=rtol, atol=0.0)
    assert afm.HALFSPACE_MODELS[model].nanite_key == name


def test_pyramid_and_cone_prefactors():
    """The sharp tips: F/(E* δ²) = 2/π tan α (cone), tan α/√2 (four-sided), 0.8887 tan α (three-sided)."""
    d, E, nu = 1e-6, 1e3, 0.3
    Es = E / (1 - nu**2)
    for model, factor in (("cone", 2 / math.pi), ("pyramid4", 1 / math.sqrt(2)), ("pyramid3", 0.8887)):
        F = float(afm.indentation_force(model, d, E, nu=nu, half_angle=ALPHA))
        assert F == pytest.approx(factor * math.tan(ALPHA) * Es * d**2, abs=0, rel=1e-15)


def test_sphere_tends_to_hertz():
    """F_sphere/F_Hertz = 1 − δ/(10R) − (δ/R)²/840 + …: the first-order coefficient, and nanite's 5-term
    series of the exact sphere (error ~ (δ/R)^5 · 1e-4 there)."""
    for d in (1e-6, 1e-4, 1e-3):
        ratio = float(afm.sneddon_sphere(d * R, 1.0, tip_radius=R) / afm.paraboloid(d * R, 1.0, tip_radius=R))
        coefficient = (ratio - 1.0) / d
        # the next term shifts the coefficient by −d/840; rounding of the ratio adds ~1e-16/d
        assert coefficient == pytest.approx(-0.1 - d / 840, abs=2e-15 / d + 1e-3 * d**2)
    series = np.asarray(afm.sneddon_sphere(-NANITE_TIP, 3000.0, tip_radius=10e-6))
    # δ/R <= 0.4 here: the truncated series is good to ~3e-7 relative at the deepest point
    np.testing.assert_allclose(series, NANITE_SPHERE_SERIES, rtol=3e-7)


def _sneddon_punch(profile_slope, a, E_star):
    """Sneddon (1965) for an axisymmetric punch of profile f(ρ): δ = ∫₀¹ a f'(a x)/√(1 − x²) dx and
    F = 2 E* a ∫₀¹ x² a f'(a x)/√(1 − x²) dx, computed with x = sin θ (smooth integrands) in mpmath."""
    delta = mp.quad(lambda t: a * profile_slope(a * mp.sin(t)), [0, mp.pi / 2])
    force = (
        2 * E_star * a * mp.quad(lambda t: mp.sin(t) ** 2 * a * profile_slope(a * mp.sin(t)), [0, mp.pi / 2])
    )
    return delta, force


def test_sphere_and_cone_against_sneddon_quadrature():
    mp.mp.dps = 30
    E, nu = 1.7e3, 0.4
    E_star = mp.mpf(E) / (1 - mp.mpf(nu) ** 2)
    R_mp = mp.mpf(R)
    for fraction in ("0.02", "0.3", "0.7", "0.95", "0.999"):
        a = R_mp * mp.mpf(fraction)
        delta, force = _sneddon_punch(lambda rho: rho / mp.sqrt(R_mp**2 - rho**2), a, E_star)
        ours = float(afm.sneddon_sphere(float(delta), E, nu=nu, tip_radius=R))
        assert ours == pytest.approx(float(force), abs=0, rel=1e-13), fraction
        contact = float(afm.sneddon_sphere_contact_radius(float(delta), R))
        assert contact == pytest.approx(float(a), abs=0, rel=1e-13)
        assert float(afm.sneddon_sphere_indentation(float(a), R)) == pytest.approx(
            float(delta), abs=0, rel=1e-14
        )
    cot = 1 / mp.tan(mp.mpf(ALPHA))
    for a in (mp.mpf("1e-7"), mp.mpf("2e-6")):
        delta, force = _sneddon_punch(lambda rho: cot, a, E_star)
        assert float(afm.cone(float(delta), E, nu=nu, half_angle=ALPHA)) == pytest.approx(
            float(force), abs=0, rel=1e-14
        )


def test_sphere_is_accurate_over_the_whole_range():
    """Against the parametric form evaluated in 150-digit arithmetic, δ/R from 1e-12 to 100 (a → R)."""
    mp.mp.dps = 150
    for d in np.logspace(-12, 2, 15):
        u = mp.findroot(lambda u, d=d: u * mp.tanh(u) - mp.mpf(d), mp.sqrt(mp.mpf(d) * (1 + mp.mpf(d))))
        a = mp.tanh(u)  # R = 1
        exact = (a * a + 1) / 2 * mp.log((1 + a) / (1 - a)) - a
        assert float(afm.sneddon_sphere(float(d), 1.0, nu=0.0, tip_radius=1.0)) == pytest.approx(
            float(exact), abs=0, rel=3e-15
        )
    mp.mp.dps = 15


@pytest.mark.parametrize("model", list(GEOMETRY))
def test_model_gradients(model):
    """jax.grad in every argument (δ, E, ν, geometry) against finite differences, in dimensionless multipliers
    around the SI point (check_grads' steps are absolute)."""
    geometry_name = afm.HALFSPACE_MODELS[model].geometry
    scale = np.array([1e-6, 2e3, 0.3, GEOMETRY[model][geometry_name]])

    def f(p):
        d, E, nu, g = p * scale
        return afm.indentation_force(model, d, E, nu=nu, **{geometry_name: g}) / 1e-9

    for depth in (0.05, 1.0, 3.0):
        check_grads(f, (jnp.array([depth, 1.0, 1.0, 1.0]),), order=1, modes=("fwd", "rev"), rtol=1e-6)


@pytest.mark.parametrize("model", list(GEOMETRY))
def test_no_contact_and_large_indentation_are_finite(model):
    """F = 0 with a zero gradient at δ = 0 and δ < 0 (double where); finite value and gradient far beyond the
    tip size (δ = 100 R for the sphere: a → R)."""
    g = GEOMETRY[model]
    d = jnp.array([0.0, -1e-6, -1.0, 100 * R, 1e-3])
    F = afm.indentation_force(model, d, 1e3, **g)
    assert np.all(np.isfinite(F)) and float(F[0]) == 0.0 and float(F[1]) == 0.0
    for argnum in (0, 1):
        grad = jax.grad(lambda *a: jnp.sum(afm.indentation_force(model, a[0], a[1], **g)), argnums=argnum)(
            d, 1e3
        )
        assert np.all(np.isfinite(grad))
    grad_d = jax.grad(lambda d: jnp.sum(afm.indentation_force(model, d, 1e3, **g)))(d)
    assert float(grad_d[0]) == 0.0 and float(grad_d[1]) == 0.0
    if model == "sneddon_sphere":  # flat-punch limit: dF/dδ → 2 E* R
        assert float(grad_d[3]) == pytest.approx(2 * 1e3 / 0.75 * R, abs=0, rel=1e-12)


def test_models_jit_and_vmap():
    E = jnp.array([1e3, 2e3, 4e3])
    radius = jnp.array([1e-6, 5e-6, 2e-5])
    d = jnp.linspace(0.0, 2e-6, 7)
    mapped = jax.jit(jax.vmap(lambda E, r: afm.sneddon_sphere(d, E, tip_radius=r, nu=0.4)))(E, radius)
    for i in range(3):
        eager = afm.sneddon_sphere(d, float(E[i]), tip_radius=float(radius[i]), nu=0.4)
        np.testing.assert_allclose(mapped[i], eager, rtol=1e-15)


def test_model_errors():
    with pytest.raises(ValueError, match=r"'tip_radius' = -1e-06 is outside the valid range \(0, inf\) m"):
        afm.paraboloid(1e-6, 1e3, tip_radius=-1e-6)
    with pytest.raises(ValueError, match=r"'nu' = 0.6 is outside the valid range \[0, 0.5\]"):
        afm.sneddon_sphere(1e-6, 1e3, tip_radius=1e-6, nu=0.6)
    with pytest.raises(ValueError, match="'half_angle' = 1.6"):
        afm.cone(1e-6, 1e3, half_angle=1.6)
    with pytest.raises(ValueError, match="'E' = -5"):
        afm.pyramid3(1e-6, -5.0, half_angle=0.3)
    with pytest.raises(ValueError, match="unknown model 'sphere'"):
        afm.indentation_force("sphere", 1e-6, 1e3, tip_radius=1e-6)
    with pytest.raises(ValueError, match="needs the geometry parameter 'half_angle'"):
        afm.indentation_force("pyramid4", 1e-6, 1e3, tip_radius=1e-6)
    with pytest.raises(ValueError, match="takes 'tip_radius', not 'half_angle'"):
        afm.indentation_force("paraboloid", 1e-6, 1e3, tip_radius=1e-6, half_angle=0.3)
    with pytest.raises(ValueError, match="contact_radius"):
        afm.sneddon_sphere_indentation(2e-6, 1e-6)
    # traced values cannot raise before tracing: equinox.error_if stops the run instead of returning NaN
    with pytest.raises(Exception):  # noqa: B017 (JAX's runtime error type is not public)
        jax.block_until_ready(jax.jit(lambda nu: afm.sneddon_sphere(1e-6, 1e3, tip_radius=1e-6, nu=nu))(0.7))


# --------------------------------------------------------------------------------------------------------
# fits: a Monte Carlo map per model (one compiled program for all), single fits, quality
# --------------------------------------------------------------------------------------------------------


SHORT = X[25:]  # a shorter curve in the same map (padding) [m]


@pytest.fixture(scope="module")
def monte_carlo():
    """Per model: a map of N_SEEDS noisy curves, then a shorter curve and a curve without contact."""
    out = {}
    for model in GEOMETRY:
        curves = [_noisy(model, seed) for seed in range(N_SEEDS)]
        sigma = curves[0][1]
        xs = [X] * N_SEEDS + [SHORT, X]
        flat = BASELINE_TRUE + sigma * np.random.RandomState(99).standard_normal(X.size)
        fs = [c[0] for c in curves] + [_noisy(model, 1000, SHORT)[0], flat]
        fit = fit_afm.fit_indentation_map(xs, fs, model=model, **GEOMETRY[model])
        known = fit_afm.fit_indentation_map(xs, fs, model=model, sigma=sigma, **GEOMETRY[model])
        out[model] = (xs, fs, sigma, fit, known)
    return out


@pytest.mark.parametrize("model", list(GEOMETRY))
def test_map_recovers_parameters_with_honest_errors(monte_carlo, model):
    xs, fs, sigma, fit, known = monte_carlo[model]
    good = slice(0, N_SEEDS)
    assert np.all(fit.converged[good]) and np.all(fit.trustworthy[good]), fit.reasons[:3]
    for value, stderr, truth in (
        (fit.E, fit.E_stderr, E_TRUE),
        (fit.contact_point, fit.contact_point_stderr, CP_TRUE),
        (fit.baseline, fit.baseline_stderr, BASELINE_TRUE),
    ):
        v, s = value[good], stderr[good]
        # unbiased: the mean over 50 seeds within 4 standard errors of the mean of the truth
        assert abs(v.mean() - truth) < 4 * s.mean() / math.sqrt(N_SEEDS)
        # honest: the scatter over seeds agrees with the mean standard error (the sample std of 50 values
        # has a relative uncertainty of 10 %, so 30 % is a 3-sigma band)
        assert np.std(v, ddof=1) / s.mean() == pytest.approx(1.0, abs=0.3)
    # with the true σ (absolute_sigma) the errors agree with the estimated-scale ones within their scatter
    np.testing.assert_allclose(known.E[good], fit.E[good], rtol=1e-9)
    assert known.E_stderr[good].mean() / fit.E_stderr[good].mean() == pytest.approx(1.0, abs=0.05)
    assert fit.trustworthy[N_SEEDS] and fit.E[N_SEEDS] == pytest.approx(E_TRUE, abs=0, rel=0.03)
    # the curve without contact does not stop the map, it is flagged
    assert not fit.trustworthy[-1] and fit.reasons[-1] != "ok"


@pytest.fixture(scope="module")
def single_fits(monte_carlo):
    """Single-curve fits of two curves of each map (a full-length one and the shorter, padded one)."""
    out = {}
    for model in GEOMETRY:
        xs, fs, *_ = monte_carlo[model]
        out[model] = [
            fit_afm.fit_indentation_curve(xs[i], fs[i], model=model, **GEOMETRY[model]) for i in (0, N_SEEDS)
        ]
    return out


@pytest.mark.parametrize("model", list(GEOMETRY))
def test_map_equals_single_fits(monte_carlo, single_fits, model):
    fit = monte_carlo[model][3]
    for single, i in zip(single_fits[model], (0, N_SEEDS), strict=True):
        # the same start, passes and optimiser on padded (map) or unpadded (single) data: equal to the
        # optimiser's tolerance (a last accepted step may differ at the 1e-9 level)
        assert single.E == pytest.approx(fit.E[i], abs=0, rel=1e-7)
        assert single.contact_point == pytest.approx(fit.contact_point[i], abs=0, rel=1e-7)
        assert single.baseline == pytest.approx(fit.baseline[i], rel=1e-6, abs=1e-6 * single.baseline_stderr)
        assert single.E_stderr == pytest.approx(fit.E_stderr[i], abs=0, rel=1e-6)
        assert single.contact_point_stderr == pytest.approx(fit.contact_point_stderr[i], abs=0, rel=1e-6)
        assert single.quality.r_squared == pytest.approx(fit.r_squared[i], abs=0, rel=1e-9)
        assert single.quality.modulus_trend == pytest.approx(fit.modulus_trend[i], rel=1e-5, abs=1e-9)
        assert single.trustworthy == fit.trustworthy[i] and single.reason == fit.reasons[i]
        assert single.quality.residual_runs_z == pytest.approx(fit.residual_runs_z[i], abs=1e-9)


def test_single_fit_result(single_fits):
    fit = single_fits["sneddon_sphere"][0]
    assert fit.converged and fit.trustworthy and fit.reason == "ok"
    assert fit.result.names == ("E", "contact_point", "baseline")
    # the FitResult is in SI: its values, errors and intervals are the fit's
    assert fit.result.params["contact_point"] == fit.contact_point
    assert fit.result.stderr["E"] == fit.E_stderr
    lo, hi = fit.result.confidence_intervals["contact_point"]
    assert lo < fit.contact_point < hi and hi - lo == pytest.approx(
        2 * 1.96 * fit.contact_point_stderr, abs=0, rel=0.01
    )
    np.testing.assert_allclose(fit.residuals, fit.force - fit.predict(fit.tip_position))
    # the error scale is in units of the force span; RMS vs √(RSS/dof): a factor √(397/400)
    assert np.std(fit.residuals) == pytest.approx(fit.result.error_scale * np.ptp(fit.force), abs=0, rel=0.01)
    # the apparent modulus is flat at E (within the noise) and starts above the 5 % threshold
    delta, apparent = fit.apparent_modulus()
    assert np.all(np.diff(delta) >= 0) and delta[0] > 0.05 * delta[-1]
    deep = delta > 0.5 * delta[-1]
    assert np.median(apparent[deep]) == pytest.approx(fit.E, abs=0, rel=0.01)
    assert "trustworthy" in fit.summary()


def test_wrong_tip_shape_shows_in_the_residuals(monte_carlo):
    """Paraboloid data fitted with a cone: the contact point shifts to absorb most of the shape difference
    (E_app(δ) stays within ~10 % flat, E is off by a factor of ~5), but the residuals are systematic: their
    runs statistic is far below N(0, 1), the residual RMS and the AIC exceed the right model's."""
    xs, fs, sigma, right, _ = monte_carlo["paraboloid"]
    wrong = fit_afm.fit_indentation_map(xs, fs, model="cone", half_angle=ALPHA)
    good = slice(0, N_SEEDS)
    assert np.all(wrong.residual_runs_z[good] < -5)
    # right model: about N(0, 1) (P(|z| > 4) = 6e-5 per seed)
    assert np.all(np.abs(right.residual_runs_z[good]) < 4)
    assert np.all(wrong.relative_rms[good] > 1.3 * right.relative_rms[good])
    single_wrong = fit_afm.fit_indentation_curve(xs[0], fs[0], model="cone", half_angle=ALPHA)
    single_right = fit_afm.fit_indentation_curve(xs[0], fs[0], model="paraboloid", tip_radius=R)
    assert single_wrong.result.aic > single_right.result.aic + 100
    assert single_wrong.quality.residual_runs_z == pytest.approx(wrong.residual_runs_z[0], abs=1e-9)


def test_relative_fit_range():
    """max_indentation relative to the fitted contact point (nanite's "relative cp", 1 + 3 passes): the final
    range is δ <= max_indentation from the final contact point; single fit = map."""
    model = "paraboloid"
    curves = [_noisy(model, seed)[0] for seed in range(3)]
    limit = 1.5e-6
    fit = fit_afm.fit_indentation_map([X] * 3, curves, model=model, max_indentation=limit, tip_radius=R)
    single = fit_afm.fit_indentation_curve(X, curves[0], model=model, max_indentation=limit, tip_radius=R)
    expected = CP_TRUE - X <= limit
    assert np.count_nonzero(single.fit_mask != expected) <= 2  # the contact point is known to ~1 sample
    assert np.all(single.contact_point - X[single.fit_mask] <= limit)
    assert fit.n_points[0] == single.quality.n_points
    assert single.E == pytest.approx(fit.E[0], abs=0, rel=1e-7)
    assert single.E == pytest.approx(E_TRUE, abs=4 * single.E_stderr)
    assert np.all(fit.trustworthy)


def test_options_fixed_parameters_tilt_and_weighting():
    model = "cone"
    force, _ = _noisy(model, 7)
    g = GEOMETRY[model]
    fixed = fit_afm.fit_indentation_curve(
        X, force, model=model, contact_point=CP_TRUE, fit_contact_point=False, **g
    )
    assert fixed.result.names == ("E", "baseline") and fixed.contact_point == CP_TRUE
    assert fixed.contact_point_stderr == 0.0 and fixed.E == pytest.approx(E_TRUE, abs=4 * fixed.E_stderr)
    tilt = 2e-5  # [N/m]
    tilted = fit_afm.fit_indentation_curve(
        X, force + tilt * (X - CP_TRUE), model=model, fit_baseline_tilt=True, **g
    )
    assert tilted.baseline_tilt == pytest.approx(tilt, abs=4 * tilted.baseline_tilt_stderr)
    assert tilted.E == pytest.approx(E_TRUE, abs=4 * tilted.E_stderr)
    # nanite's contact-point weights min(|x − x_c|/w, 1): the fit is still unbiased on model data
    weighted = fit_afm.fit_indentation_curve(X, force, model=model, weight_contact_point=0.5e-6, **g)
    assert (
        weighted.E == pytest.approx(E_TRUE, abs=4 * weighted.E_stderr)
        and weighted.weight_contact_point == 0.5e-6
    )


def test_residual_gradients_finite_at_contact():
    """The residual's Jacobian in every parameter is finite with data points exactly at the contact point
    and with the contact-point weighting on (its kink at x = x_c)."""
    from jaxprint._afm.halfspace import MODEL_NAMES
    from jaxprint.fit import _halfspace

    x = np.linspace(1e-6, -1e-6, 21)  # x = 0 is a data point
    ones = jnp.ones(x.size)
    for model in GEOMETRY:
        data = _halfspace._Curve(
            tip_position=jnp.asarray(x),
            force=jnp.asarray(_clean(model, x)),
            valid=ones,
            mask=ones,
            inv_sigma=ones * 1e9,
            nu=jnp.asarray(0.5),
            geometry=jnp.asarray(next(iter(GEOMETRY[model].values()))),
            length_scale=jnp.asarray(2e-6),
            force_scale=jnp.asarray(1e-9),
            contact_point=jnp.asarray(0.0),  # the fitted contact_point = 1 below maps to x_c = 0
            baseline=jnp.asarray(0.0),
            weight_contact_point=jnp.asarray(1e-7),
            min_indentation=jnp.asarray(-np.inf),
            max_indentation=jnp.asarray(np.inf),
            max_force=jnp.asarray(np.inf),
            model_index=jnp.asarray(MODEL_NAMES.index(model)),
        )
        params = {
            k: jnp.asarray(v)
            for k, v in {"E": 1e3, "contact_point": 1.0, "baseline": 1.0, "baseline_tilt": 1.0}.items()
        }
        jac = jax.jacfwd(_halfspace._residual)(params, data)
        assert all(np.all(np.isfinite(v)) for v in jac.values()), model


def test_fit_errors():
    f, _ = _noisy("paraboloid", 3)
    with pytest.raises(ValueError, match="'tip_radius' = -5e-06"):
        fit_afm.fit_indentation_curve(X, f, tip_radius=-R)
    with pytest.raises(ValueError, match=r"'nu' = 0.7 is outside the valid range \[0, 0.5\]"):
        fit_afm.fit_indentation_curve(X, f, tip_radius=R, nu=0.7)
    with pytest.raises(ValueError, match="needs the geometry parameter 'tip_radius'"):
        fit_afm.fit_indentation_curve(X, f)
    bad = f.copy()
    bad[17] = np.nan
    with pytest.raises(ValueError, match=r"'force' has 1 non-finite value\(s\) \(first at index 17"):
        fit_afm.fit_indentation_curve(X, bad, tip_radius=R)
    with pytest.raises(ValueError, match="curve 1: 'force' has 1 non-finite"):
        fit_afm.fit_indentation_map([X, X], [f, bad], tip_radius=R)
    with pytest.raises(ValueError, match="same length"):
        fit_afm.fit_indentation_curve(X, f[:-1], tip_radius=R)
    with pytest.raises(ValueError, match="fit_contact_point=False needs"):
        fit_afm.fit_indentation_curve(X, f, tip_radius=R, fit_contact_point=False)
    with pytest.raises(ValueError, match="'max_indentation' = -1e-06"):
        fit_afm.fit_indentation_curve(X, f, tip_radius=R, max_indentation=-1e-6)
    with pytest.raises(ValueError, match="'sigma' = 0.0"):
        fit_afm.fit_indentation_curve(X, f, tip_radius=R, sigma=0.0)
    with pytest.raises(ValueError, match="the force is constant"):
        fit_afm.fit_indentation_curve(X, np.zeros_like(X), tip_radius=R)
    # a contact point beyond the data: fewer than MIN_CONTACT_POINTS points in contact
    with pytest.raises(
        ValueError, match=r"only 3 of 400 points lie beyond the start contact point .* at least 5"
    ):
        fit_afm.fit_indentation_curve(X, f, tip_radius=R, contact_point=X[-1] + 2.5 * (X[0] - X[1]))


# --------------------------------------------------------------------------------------------------------
# real instrument files: nanite 4.2.3's fits (tests/data/afm/nanite_reference.json)
# --------------------------------------------------------------------------------------------------------

REFERENCE = DATA / "nanite_reference.json"
NANITE_MODELS = {"hertz_para": "paraboloid", "sneddon_spher": "sneddon_sphere"}


@pytest.mark.skipif(not REFERENCE.exists(), reason="tests/data/afm/nanite_reference.json is not there")
def test_real_curves_match_nanite():
    """E within 1 % (and the contact point within 2 nm) of nanite's on every curve of the reference that is
    in the repository, for the paraboloid and the exact sphere, with nanite's contact-point weighting (1 µm)
    and without. nanite: lmfit leastsq on the whole approach segment from E = 3 kPa, x_c = 0, b = 0 after its
    tip/force-offset preprocessing (which shifts x_c and b only; E does not depend on it). The Igor file is
    split into approach/retract differently by nanite (5059 approach points, ours 5064): 0.1 % there."""
    from jaxprint import forcecurves

    reference = json.loads(REFERENCE.read_text())
    xs, fs, expected = [], [], []
    for entry in reference["curves"]:
        if not entry["in_repo"]:
            continue
        curve = forcecurves.read(
            DATA / entry["file"],
            **(
                {"spring_constant": entry["meta_override"]["spring constant"]}
                if entry["meta_override"]
                else {}
            ),
        )
        approach = curve[0].approach()
        xs.append(approach.tip_position)
        fs.append(approach.force)
        expected.append(entry)
    for model_key, model in NANITE_MODELS.items():
        for weight in (1e-6, 0.0):
            fits = [
                [f for f in e["fits"] if f["model"] == model_key and f["weight_cp"] == weight][0]
                for e in expected
            ]
            assert {f["range_type"] for f in fits} == {"absolute"} and all(
                f["range_x"] == [0, 0] for f in fits
            )
            result = fit_afm.fit_indentation_map(
                xs,
                fs,
                model=model,
                nu=fits[0]["nu"],
                tip_radius=fits[0]["R"],
                weight_contact_point=weight or None,
            )
            assert np.all(result.converged)
            for i, f in enumerate(fits):
                assert result.E[i] == pytest.approx(f["E"], abs=0, rel=0.01), (
                    expected[i]["file"],
                    model,
                    weight,
                )
                assert abs(result.contact_point[i] - f["contact_point_raw"]) < 2e-9
    # the 2×2 JPK force map, with nanite's default weighting
    for entry in reference["maps"]:
        curves = forcecurves.read(DATA / entry["file"])
        approaches = [c.approach() for c in curves]
        result = fit_afm.fit_indentation_map(
            [a.tip_position for a in approaches],
            [a.force for a in approaches],
            model=NANITE_MODELS[entry["model"]],
            nu=entry["nu"],
            tip_radius=entry["R"],
            weight_contact_point=entry["weight_cp"],
        )
        np.testing.assert_allclose(result.E, [c["E"] for c in entry["curves"]], rtol=0.01)


def test_large_map_in_chunks_keeps_order_and_values(monkeypatch):
    """A map of more than MAP_CHUNK curves of three lengths in shuffled order is fitted in length-sorted chunks
    (padded to powers of two, the last chunk filled with copies): every curve gets back its own result, equal
    (1e-9: the padding is masked, only the reduction order of the sums changes) to the fit of one batch."""
    from jaxprint.fit import _halfspace

    lengths = (120, 400, 90)
    rng = np.random.RandomState(7)
    xs, fs = [], []
    for i in range(_halfspace.MAP_CHUNK + 9):
        x = np.linspace(2e-6, -3e-6, lengths[i % 3])
        xs.append(x)
        fs.append(_clean("paraboloid", x) * (1 + 0.2 * rng.rand()) + 1e-11 * rng.standard_normal(x.size))
    chunked = fit_afm.fit_indentation_map(xs, fs, model="paraboloid", tip_radius=R)
    monkeypatch.setattr(_halfspace, "MAP_CHUNK", 10_000)
    whole = fit_afm.fit_indentation_map(xs, fs, model="paraboloid", tip_radius=R)
    np.testing.assert_allclose(chunked.E, whole.E, rtol=1e-9)
    np.testing.assert_allclose(chunked.contact_point, whole.contact_point, rtol=0, atol=1e-15)
    assert np.array_equal(chunked.n_points, [x.size for x in xs]) and np.all(chunked.converged)
