"""Tests of jaxprint.fit.rotational (viscosity curves) and jaxprint.fit.survival (thesis (3.28)).

Oracles: the forward models (noise-free synthetic data must be inverted exactly), the transcribed ω̃ table
of pipe.md §5.2, the binomial law of interval coverage over seeded noisy data sets, and the fitted ink's own
viscosity for ``predict``.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxprint import printing, rheology
from jaxprint.fit import rotational, survival
from jaxprint.results import RESULTS

# pub1 §3 (pipe.md §4.5): cone–plate at γ̇ = 0.01 … 100 1/s; the cone–plate Cross fit (7.9 Pa s, 17.8 1/s, 0.74)
SHEAR_RATES = np.geomspace(0.01, 100.0, 13)
CROSS = {"eta0": 7.9, "K": 1 / 17.8, "alpha": 0.74}
# a1 != a2, corner rate 1/K = 2 1/s in the middle of the data (so that a1 acts)
CARREAU_YASUDA = {"eta0": 7.9, "K": 0.5, "a1": 2.0, "a2": 0.74}
POWER_LAW = {"m": 30.0, "n": 0.35}
NEWTONIAN = {"eta": 1.2}

# pipe.md §5.2 (Ouyang et al. embryonic stem cells by eye, thesis 5.4): σ_crit = 150 Pa, ν = 80 Pa
STRESSES = np.array([10.0, 50.0, 100.0, 150.0, 200.0, 300.0, 400.0, 600.0, 1000.0])
SURVIVAL = {"critical_stress": 150.0, "spread": 80.0}

COVERAGE_SETS = 100
COVERAGE_LEVEL = 0.95
# 3 sigma of Binomial(100, 0.95): 95 ± 6.5 (0.3 % false-alarm chance per count for a random seed)
COVERAGE_TOLERANCE = 3.0 * math.sqrt(COVERAGE_SETS * COVERAGE_LEVEL * (1 - COVERAGE_LEVEL))


def make_ink(model, params):
    """The generating ink, built from ``rheology`` directly (not through the module under test)."""
    if model == "cross":
        return rheology.Cross(eta0=params["eta0"], K=params["K"], alpha=params["alpha"])
    if model == "carreau-yasuda":
        return rheology.CarreauYasuda(
            eta0=params["eta0"], eta_inf=0.0, K=params["K"], a1=params["a1"], a2=params["a2"]
        )
    if model == "power-law":
        return rheology.PowerLaw(m=params["m"], n=params["n"])
    return rheology.Newtonian(eta=params["eta"])


def viscosities(model, params, rate=SHEAR_RATES):
    return np.asarray(make_ink(model, params).viscosity(rate))


def relative_errors(params, truth):
    return {k: abs(params[k] / truth[k] - 1) for k in truth}


def count_inside(result, truth, inside):
    for k, value in truth.items():
        lo, hi = result.confidence_intervals[k]
        inside[k] += (lo is None or lo <= value) and (hi is None or value <= hi)


# ===================================================================================== rotational: recovery


@pytest.mark.slow
@pytest.mark.parametrize(
    "model, truth",
    [
        ("cross", CROSS),
        ("carreau-yasuda", CARREAU_YASUDA),
        ("power-law", POWER_LAW),
        ("newtonian", NEWTONIAN),
    ],
)
def test_rotational_recovers_parameters_from_noise_free_data(model, truth):
    result = rotational.fit(SHEAR_RATES, viscosities(model, truth), model=model)
    # 1e-6: exact data (closed-form viscosities, ~1e-16) and LM's rtol 1e-10 in the unconstrained parameters,
    # with room for the Jacobian's conditioning (< 1e4 here)
    errors = relative_errors(result.params, truth)
    assert max(errors.values()) <= 1e-6, errors
    assert result.result.converged and result.warnings == ()
    assert np.max(np.abs(result.residuals)) <= 1e-6
    # the fitted ink is the model (the same η to the same accuracy)
    np.testing.assert_allclose(result.ink.viscosity(SHEAR_RATES), viscosities(model, truth), rtol=1e-6)


def test_rotational_absolute_residuals_and_initial_values():
    eta = viscosities("cross", CROSS)
    result = rotational.fit(SHEAR_RATES, eta, residuals="absolute")
    assert max(relative_errors(result.params, CROSS).values()) <= 1e-6  # as for log residuals
    # a partial starting point replaces only its own entry; a far start still converges to the truth
    result = rotational.fit(SHEAR_RATES, eta, initial={"K": 1.0})
    assert max(relative_errors(result.params, CROSS).values()) <= 1e-6
    assert "cross" in result.summary() and "shear rates of the data" in result.summary()


# ===================================================================================== rotational: statistics


@pytest.mark.slow
@pytest.mark.parametrize("known_sigma", [False, True])
def test_rotational_confidence_intervals_are_calibrated(known_sigma):
    relative = 0.03
    truth_eta = viscosities("cross", CROSS)
    rng = np.random.default_rng(3000)
    inside = dict.fromkeys(CROSS, 0)
    for _ in range(COVERAGE_SETS):
        eta = truth_eta * np.exp(relative * rng.standard_normal(truth_eta.shape))  # log-normal, 3 %
        sigma = relative * truth_eta if known_sigma else None
        count_inside(rotational.fit(SHEAR_RATES, eta, sigma=sigma), CROSS, inside)
    # observed 95 / 96 / 91 (unknown sigma) and 95 / 95 / 93 (known sigma) of 100; tolerance 95 ± 6.5
    for k, count in inside.items():
        assert abs(count - COVERAGE_SETS * COVERAGE_LEVEL) <= COVERAGE_TOLERANCE, (k, count, inside)


@pytest.mark.slow
def test_rotational_warns_when_the_plateau_is_missing():
    # an ink with its corner rate far below the data (1/K = 1.8e-4 1/s, K γ̇ >= 56): only the power-law end is
    # measured, η0 and K trade off, profile intervals replace the Wald ones
    factor = 1e5
    truth = {"eta0": CROSS["eta0"] * factor ** CROSS["alpha"], "K": CROSS["K"] * factor, "alpha": 0.74}
    eta = viscosities("cross", truth) * np.exp(0.03 * np.random.default_rng(1).standard_normal(13))
    result = rotational.fit(SHEAR_RATES, eta)
    text = " ".join(result.warnings)
    assert "do not reach the zero-shear plateau" in text, result.warnings
    assert {"eta0", "K"} <= set(result.profile_intervals)
    # what is determined: the exponent (to 4 standard errors) and m = η0 K^−α (observed within 0.3 %; 5 %
    # is several standard errors of ln m at 3 % noise on 13 points)
    assert abs(result.params["alpha"] - truth["alpha"]) <= 4 * result.stderr["alpha"]
    m = result.params["eta0"] * result.params["K"] ** -result.params["alpha"]
    assert m == pytest.approx(truth["eta0"] * truth["K"] ** -truth["alpha"], abs=0, rel=0.05)


def test_rotational_warns_when_the_power_law_region_is_missing():
    rate = np.geomspace(1e-4, 1e-3, 13)  # 1/K = 17.8 1/s: K γ̇ <= 6e-5
    eta = viscosities("cross", CROSS, rate) * np.exp(0.03 * np.random.default_rng(2).standard_normal(13))
    result = rotational.fit(rate, eta)
    assert any("do not reach the power-law region" in w for w in result.warnings), result.warnings
    # K and α are not determined at all (the data do not move the fit along them): infinite standard errors,
    # "poorly constrained" warnings and profile intervals that reach the ends of their ranges
    # the result says so too: not identifiable (a singular Jacobian), hence not "converged"
    assert result.result.result == RESULTS.not_identifiable and not result.result.converged
    for k, end in (("K", (0.0, None)), ("alpha", (0.0, 1.0))):
        assert result.stderr[k] == math.inf, result.summary()
        assert any(w.startswith(f"{k} is poorly constrained") for w in result.warnings)
        assert result.confidence_intervals[k] == end
    # what is determined is the plateau viscosity, the geometric mean of the data (3 % / √13 → 4 standard
    # errors ≈ 3.3 %), whichever degenerate fit the optimiser found (K γ̇ → 0, or α → 0 with η0 doubled)
    plateau = np.exp(np.mean(np.log(result.ink.viscosity(rate))))
    assert plateau == pytest.approx(CROSS["eta0"], abs=0, rel=0.04)


@pytest.mark.slow
def test_rotational_predict_band():
    eta = viscosities("cross", CROSS) * np.exp(0.03 * np.random.default_rng(4).standard_normal(13))
    result = rotational.fit(SHEAR_RATES, eta)
    rate = np.geomspace(1e-3, 1e3, 11)
    value, lo, hi = result.predict(rate)
    # the central curve is the fitted ink (1e-12: the same formula through log_stress)
    np.testing.assert_allclose(value, result.ink.viscosity(rate), rtol=1e-12)
    assert np.all(lo < value) and np.all(value < hi)
    # wider outside the data than inside
    width = np.log(hi / lo)
    assert width[0] > np.min(width[2:9]) and width[-1] > np.min(width[2:9])
    assert result.predict(rate, band=None)[1:] == (None, None)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"shear_rate": -SHEAR_RATES}, "'shear_rate'"),
        ({"shear_rate": np.r_[0.0, SHEAR_RATES[1:]]}, "'shear_rate'"),
        ({"viscosity": np.r_[np.nan, np.ones(12)]}, "'viscosity'"),
        ({"viscosity": np.r_[-1.0, np.ones(12)]}, "'viscosity'"),
        ({"viscosity": np.ones(12)}, "'shear_rate' and 'viscosity'"),
        ({"shear_rate": SHEAR_RATES[:3], "viscosity": np.ones(3)}, "3 parameters but only 3"),
        ({"model": "maxwell"}, "unknown model 'maxwell'"),
        ({"residuals": "relative"}, "'residuals'"),
        ({"sigma": 0.0}, "'sigma'"),
        ({"initial": {"n": 0.5}}, "unknown initial parameter"),
    ],
)
def test_rotational_bad_input_raises_value_error_naming_the_parameter(kwargs, match):
    arguments = {"shear_rate": SHEAR_RATES, "viscosity": np.linspace(8.0, 0.5, 13)}
    arguments.update(kwargs)
    rate, eta = arguments.pop("shear_rate"), arguments.pop("viscosity")
    with pytest.raises(ValueError, match=match):
        rotational.fit(rate, eta, **arguments)


# ===================================================================================== survival


@pytest.mark.slow
def test_survival_model_matches_the_thesis_table():
    # pipe.md §5.2, σ_crit = 150 Pa, ν = 80 Pa, n = 1 without and with renormalisation, printed to 6 decimals:
    # half a unit of the last digit
    plain = [0.964669, 0.936646, 0.877888, 0.789993, 0.680514, 0.459773, 0.302301, 0.148743, 0.056201]
    renormalised = [0.994911, 0.966009, 0.905409, 0.814758, 0.701848, 0.474186, 0.311778, 0.153406, 0.057963]
    np.testing.assert_allclose(survival.model(STRESSES, 150.0, 80.0, 1.0), plain, atol=5e-7)
    np.testing.assert_allclose(survival.model(STRESSES, 150.0, 80.0, 1.0, True), renormalised, atol=5e-7)


@pytest.mark.slow
@pytest.mark.parametrize("n, renormalize", [(1.0, False), (0.3, True)])
def test_survival_recovers_parameters_from_noise_free_data(n, renormalize):
    viability = np.asarray(printing.survival_gaussian_power_law(STRESSES, 150.0, 80.0, n, renormalize))
    result = survival.fit(STRESSES, viability, n=n, renormalize=renormalize)
    # 1e-6: exact data (ω̃ accurate to ~1e-15) and LM's rtol 1e-10, with room for the conditioning
    errors = relative_errors(result.params, SURVIVAL)
    assert max(errors.values()) <= 1e-6, errors
    assert result.result.converged and result.warnings == ()
    assert result.critical_stress == result.params["critical_stress"]
    assert "Gaussian critical stress" in result.summary()


def test_survival_recovers_from_the_printed_table():
    # the printed 6-decimal values carry ±5e-7 rounding; with dω̃/d ln θ ≈ 0.1–0.5 over the table that moves
    # the parameters by at most a few 1e-6 (observed 4e-8 relative), so 1e-5
    plain = [0.964669, 0.936646, 0.877888, 0.789993, 0.680514, 0.459773, 0.302301, 0.148743, 0.056201]
    result = survival.fit(STRESSES, plain)
    assert max(relative_errors(result.params, SURVIVAL).values()) <= 1e-5


@pytest.mark.slow
@pytest.mark.parametrize("known_sigma", [False, True])
def test_survival_confidence_intervals_are_calibrated(known_sigma):
    noise = 0.02  # absolute scatter of a viability measurement
    truth = np.asarray(survival.model(STRESSES, 150.0, 80.0))
    rng = np.random.default_rng(4000)
    inside = dict.fromkeys(SURVIVAL, 0)
    for _ in range(COVERAGE_SETS):
        viability = truth + noise * rng.standard_normal(truth.shape)
        count_inside(
            survival.fit(STRESSES, viability, sigma=noise if known_sigma else None), SURVIVAL, inside
        )
    # observed 94 / 96 (unknown sigma) and 94 / 97 (known sigma) of 100; tolerance 95 ± 6.5
    for k, count in inside.items():
        assert abs(count - COVERAGE_SETS * COVERAGE_LEVEL) <= COVERAGE_TOLERANCE, (k, count, inside)


@pytest.mark.slow
def test_survival_warns_when_the_data_do_not_reach_the_critical_stress():
    stress = np.geomspace(5.0, 60.0, 9)  # σ_crit = 400 Pa, ν = 100 Pa: ω̃ > 0.9993 everywhere
    truth = np.asarray(survival.model(stress, 400.0, 100.0))
    viability = truth + 0.01 * np.random.default_rng(5).standard_normal(stress.shape)
    result = survival.fit(stress, viability)
    text = " ".join(result.warnings)
    assert "do not reach the critical stress" in text or "poorly constrained" in text, result.warnings
    assert result.profile_intervals, result.summary()


@pytest.mark.slow
def test_survival_predict_band():
    truth = np.asarray(survival.model(STRESSES, 150.0, 80.0))
    viability = truth + 0.02 * np.random.default_rng(6).standard_normal(truth.shape)
    result = survival.fit(STRESSES, viability)
    grid = np.geomspace(10.0, 2000.0, 12)
    value, lo, hi = result.predict(grid)
    np.testing.assert_allclose(value, survival.model(grid, result.critical_stress, result.spread), rtol=1e-14)
    assert np.all(lo < value) and np.all(value < hi)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"viability": np.full(9, 80.0)}, "'viability'.*percent"),
        ({"viability": np.r_[-0.6, np.full(8, 0.5)]}, "'viability'"),
        ({"viability": np.r_[np.nan, np.full(8, 0.5)]}, "'viability'"),
        ({"max_stress": -STRESSES}, "'max_stress'"),
        ({"max_stress": np.r_[np.inf, STRESSES[1:]]}, "'max_stress'"),
        ({"viability": np.full(8, 0.5)}, "'max_stress' and 'viability'"),
        ({"max_stress": STRESSES[:2], "viability": [0.9, 0.5]}, "2 parameters but only 2"),
        ({"n": 0.0}, "'n'"),
        ({"sigma": -0.01}, "'sigma'"),
        ({"renormalize": "yes"}, "'renormalize'"),
        ({"initial": {"critical_stress": 100.0, "sd": 10.0}}, "unknown initial parameter"),
        ({"initial": {"spread": -5.0}}, "'spread'"),
    ],
)
def test_survival_bad_input_raises_value_error_naming_the_parameter(kwargs, match):
    arguments = {"max_stress": STRESSES, "viability": np.linspace(0.95, 0.1, 9)}
    arguments.update(kwargs)
    stress, viability = arguments.pop("max_stress"), arguments.pop("viability")
    with pytest.raises(ValueError, match=match):
        survival.fit(stress, viability, **arguments)


@pytest.mark.slow
def test_rotational_model_evaluation_and_core_under_jit_and_vmap():
    # the residual of a rotational fit vmapped over parameter sets equals the loop and is zero at the truth
    from jaxprint.fit import _least_squares, capillary

    residual = rotational._residual_function("cross", "log", False)
    data = {"shear_rate": jnp.asarray(SHEAR_RATES), "viscosity": jnp.asarray(viscosities("cross", CROSS))}
    sets = {k: jnp.asarray([v, 1.2 * v, 0.8 * v]) for k, v in CROSS.items()}
    batched = jax.jit(jax.vmap(residual, in_axes=(0, None)))(sets, data)
    for i in range(3):
        # 1e-13 absolute in ln η: a few ulps, from the order of operations under jit/vmap
        np.testing.assert_allclose(
            batched[i], residual({k: v[i] for k, v in sets.items()}, data), rtol=0, atol=1e-13
        )
    assert float(jnp.max(jnp.abs(batched[0]))) <= 1e-13
    # the least-squares core fits two noisy curves in one vmapped call, each with its own result
    noisy = [
        viscosities("cross", CROSS) * np.exp(0.03 * np.random.default_rng(s).standard_normal(13))
        for s in (5, 6)
    ]
    batch = {"shear_rate": jnp.tile(SHEAR_RATES, (2, 1)), "viscosity": jnp.asarray(noisy)}
    parameters = capillary.MODELS["cross"]
    start = rotational.initial_guess("cross", SHEAR_RATES, noisy[0])
    z0 = jnp.asarray([p.to_unconstrained(start[p.name]) for p in parameters])
    solved = jax.jit(jax.vmap(lambda d: _least_squares.least_squares_core(residual, parameters, z0, d)))(
        batch
    )
    assert bool(jnp.all(solved.result == RESULTS.successful))
    for i in range(2):
        one = rotational.fit(SHEAR_RATES, noisy[i], initial=start, profile=False)
        fitted = {p.name: p.value(solved.z[i, j]) for j, p in enumerate(parameters)}
        # the same fit (the Python path runs the same core): 1e-10 relative
        assert max(relative_errors(fitted, one.params).values()) <= 1e-10
