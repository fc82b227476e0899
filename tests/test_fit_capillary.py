"""Tests of jaxprint.fit.capillary: ink parameters from capillary pressure–flow data (pub1 §3, pipe.md §4.5).

Oracles: the forward model itself (noise-free synthetic data from ``pipe.solve`` must be inverted exactly),
the transcribed Q(p) table of pipe.md §4.5 (to check the synthetic setup), the binomial law of interval
coverage over many seeded noisy data sets, closed forms (Newtonian fit = geometric mean; its band; power-law
Rabinowitsch slope b = 1/n), autodiff of the solver for the exact Rabinowitsch slope, and central finite
differences for the gradient of the loss.

Cost: every (model, residual kind, weighting, number of points) compiles the fit once (~5–15 s on 2 cores), so
the Cross tests share 10-point configurations (several needles and the Bagley data use 5 + 5 points); other
point counts are used only with the closed-form Newtonian and power-law inks, which compile in ~1 s.
"""

from __future__ import annotations

import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.stats

from jaxprint import pipe, rheology
from jaxprint.fit import capillary
from jaxprint.results import RESULTS

# pub1 §3 / pipe.md §4.5: 21G blunt cannula, Δp = 20 … 200 kPa in 20 kPa steps, capillary Cross-3 fit
RADIUS = 275.5e-6
LENGTH = 28e-3
PRESSURES = 20e3 * np.arange(1, 11)
CROSS = {"eta0": 6.8, "K": 1 / 27.9, "alpha": 0.78}
# Carreau–Yasuda truth with a1 != a2 and a corner rate 1/K = 100 1/s inside the data's wall shear rates
# (15 … 570 1/s, checked in the test), so that a1 (the sharpness of the transition) is identifiable
CARREAU_YASUDA = {"eta0": 6.8, "K": 1e-2, "a1": 2.0, "a2": 0.78}
# the high-shear power-law limit of the Cross truth (thesis (2.10)–(2.11)): m = η0 K^−α, n = 1 − α
POWER_LAW = {"m": CROSS["eta0"] * CROSS["K"] ** -CROSS["alpha"], "n": 1 - CROSS["alpha"]}
NEWTONIAN = {"eta": 2.0}

# two standard deviations of Binomial(N, p) are not enough for a test that runs on every commit; three
# sigma leave a 0.3 % false-alarm chance per count *for a random seed* (the seeds here are fixed)
COVERAGE_SETS = 200
COVERAGE_LEVEL = 0.95


def _coverage_tolerance(n: int, p: float = COVERAGE_LEVEL) -> float:
    return 3.0 * math.sqrt(n * p * (1 - p))


def make_ink(model: str, params: dict):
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


def flow_rates(ink, pressure_drop, radius=RADIUS, length=LENGTH, bagley=0.0) -> np.ndarray:
    """Exact Q [m³/s] of each point from ``pipe.solve`` (G = −Δp/(L + eR), e the Bagley correction)."""
    dp, a, l = np.broadcast_arrays(
        np.asarray(pressure_drop, float), np.asarray(radius, float), np.asarray(length, float)
    )
    return np.array(
        [
            float(pipe.solve(ink, ai, pressure_gradient=-p / (li + bagley * ai)).flow_rate)
            for p, ai, li in zip(dp, a, l, strict=True)
        ]
    )


def noisy(q, relative, seed):
    """Multiplicative log-normal noise: ln Q_i + relative·N(0, 1) (weighing errors are relative)."""
    return q * np.exp(relative * np.random.default_rng(seed).standard_normal(q.shape))


def relative_errors(params: dict, truth: dict) -> dict:
    return {k: abs(params[k] / truth[k] - 1) for k in truth}


@pytest.fixture(scope="module")
def cross_flow():
    return flow_rates(make_ink("cross", CROSS), PRESSURES)


@pytest.fixture(scope="module")
def cross_noise_free_fit(cross_flow):
    return capillary.fit(PRESSURES, cross_flow, radius=RADIUS, length=LENGTH, model="cross")


# ================================================================================ synthetic setup and recovery


def test_synthetic_data_match_the_pub1_table(cross_flow):
    # pipe.md §4.5 tabulates Q(p) for the capillary parameters from the piecewise method with P = 150 on
    # 1e-6 … 1e8 1/s, to 5–6 significant digits: the same solver settings reproduce it to the printed digits
    # (half a unit of the 5th digit: 5e-5 relative), which pins down the geometry, the units and the ink
    table = np.array(
        [4.2916e-10, 1.5033e-9, 4.1291e-9, 1.02454e-8, 2.32599e-8]
        + [4.83089e-8, 9.24358e-8, 1.64761e-7, 2.76652e-7, 4.41898e-7]
    )
    ink = make_ink("cross", CROSS)
    piecewise = [
        float(
            pipe.solve(
                ink,
                RADIUS,
                pressure_drop=p,
                length=LENGTH,
                method="piecewise",
                intervals=150,
                shear_rate_range=(1e-6, 1e8),
            ).flow_rate
        )
        for p in PRESSURES
    ]
    np.testing.assert_allclose(piecewise, table, rtol=5e-5)
    # the fits use the exact method; the table states the piecewise error as about 1e-3 (observed 1.06e-3 at
    # 40 kPa), so 2e-3
    np.testing.assert_allclose(cross_flow, table, rtol=2e-3)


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
def test_recovers_parameters_from_noise_free_data(model, truth, cross_noise_free_fit):
    if model == "cross":
        q, result = None, cross_noise_free_fit
    else:
        q = flow_rates(make_ink(model, truth), PRESSURES)
        result = capillary.fit(PRESSURES, q, radius=RADIUS, length=LENGTH, model=model)
    # 1e-6: the data are exact to the solver's ~1e-15 and LM stops at rtol 1e-10 in the unconstrained
    # parameters; the Jacobian's conditioning (~1e4 for 3–4 parameters on 10 points) leaves this far inside
    errors = relative_errors(result.params, truth)
    assert max(errors.values()) <= 1e-6, errors
    assert result.result.converged
    assert result.warnings == ()
    # zero residual: the fitted ink reproduces the data to the same 1e-6 (relative residuals)
    assert np.max(np.abs(result.residuals)) <= 1e-6
    if model == "carreau-yasuda":
        # the data span the transition K γ̇_w ≈ 1, where a1 acts (otherwise the test would not test a1)
        kx = truth["K"] * result.wall_shear_rate
        assert kx.min() < 0.3 and kx.max() > 3, kx


def test_recovers_parameters_from_mass_flow_and_density(cross_flow, cross_noise_free_fit):
    density = 1025.0  # kg/m^3, any positive value
    result = capillary.fit(
        PRESSURES, mass_flow_rate=cross_flow * density, density=density, radius=RADIUS, length=LENGTH
    )
    errors = relative_errors(result.params, CROSS)
    assert max(errors.values()) <= 1e-6, errors  # as for volumetric data
    # Q = ṁ/ρ exactly, so the data and the fit are those of the volumetric case (1e-12: rounding of ṁ/ρ)
    np.testing.assert_allclose(result.data["flow_rate"], cross_flow, rtol=1e-12)
    for k in CROSS:
        assert result.params[k] == pytest.approx(cross_noise_free_fit.params[k], abs=0, rel=1e-8)


def test_recovers_parameters_from_several_needles():
    # 21G (pub1) and a 25G-like needle (R = 130 µm, L = 12.7 mm): five pressures each, ten points in all
    radius = np.repeat([RADIUS, 130e-6], 5)
    length = np.repeat([LENGTH, 12.7e-3], 5)
    pressure = np.tile(40e3 * np.arange(1, 6), 2)
    q = flow_rates(make_ink("cross", CROSS), pressure, radius, length)
    # a partial starting point replaces only its own entry of the automatic one
    result = capillary.fit(pressure, q, radius=radius, length=length, initial={"alpha": 0.5})
    errors = relative_errors(result.params, CROSS)
    assert max(errors.values()) <= 1e-6, errors  # as for one needle
    # the two needles really are different experiments: their wall shear rates at equal Δp differ
    assert not np.allclose(result.wall_shear_rate[:5], result.wall_shear_rate[5:], rtol=0.1)


@pytest.mark.slow
def test_converged_flag_is_not_lost_to_a_stalled_optimiser():
    # With a non-zero residual, optimistix's LM stops only after an accepted step below its tolerances, but
    # steps that small change the loss by less than its rounding; with tolerances near machine precision it
    # then rejects steps at the optimum until max_steps. The fit must still call such a point converged (the
    # remaining Gauss–Newton step is ~1e-11) and say nothing about the optimiser.
    # the power law that best fits the pub1 Cross data (m ≈ 37 Pa s^n, n ≈ 0.32)
    from jaxprint.fit import least_squares

    q = flow_rates(make_ink("power-law", {"m": 37.0, "n": 0.32}), PRESSURES)
    rng = np.random.default_rng(1)
    noisy_q = q * np.exp(0.03 * rng.standard_normal(q.shape))
    data = {
        "pressure_drop": jnp.asarray(PRESSURES),
        "flow_rate": jnp.asarray(noisy_q),
        "radius": jnp.full(PRESSURES.shape, RADIUS),
        "length": jnp.full(PRESSURES.shape, LENGTH),
        "scale": jnp.asarray(1.0),
    }
    residual = capillary._residual_function("power-law", "log", False)
    best = least_squares(residual, capillary.MODELS["power-law"], {"m": 30.0, "n": 0.3}, data)
    # restarted at the optimum with a step budget too small for optimistix's own stopping test: judged by the
    # remaining Gauss–Newton step, it is converged and nothing is said about the optimiser
    stalled = least_squares(residual, capillary.MODELS["power-law"], best.params, data, max_steps=1)
    assert stalled.iterations == 1
    assert stalled.converged and stalled.warnings == ()
    # far from the optimum the same budget is really not enough, and the fit says so
    early = least_squares(residual, capillary.MODELS["power-law"], {"m": 5.0, "n": 0.9}, data, max_steps=2)
    assert not early.converged and any("optimiser stopped" in w for w in early.warnings)
    # and with the default settings every fit of such data is converged and silent (some of them do stall)
    for _ in range(20):
        noisy_q = q * np.exp(0.03 * rng.standard_normal(q.shape))
        result = capillary.fit(PRESSURES, noisy_q, radius=RADIUS, length=LENGTH, model="power-law")
        assert result.result.converged and result.warnings == (), result.summary()


# ======================================================================================= calibration


def _coverage(truth, make_data, fit_one, sets=COVERAGE_SETS):
    inside = dict.fromkeys(truth, 0)
    scales, rss = [], []
    for seed in range(sets):
        result = fit_one(make_data(seed))
        for k, value in truth.items():
            lo, hi = result.confidence_intervals[k]
            inside[k] += (lo is None or lo <= value) and (hi is None or value <= hi)
        scales.append(result.result.error_scale)
        rss.append(result.result.rss)
    return inside, np.asarray(scales), np.asarray(rss)


@pytest.mark.slow
def test_confidence_intervals_are_calibrated(cross_flow):
    relative = 0.03
    inside, scales, _ = _coverage(
        CROSS,
        lambda seed: noisy(cross_flow, relative, 1000 + seed),
        lambda q: capillary.fit(PRESSURES, q, radius=RADIUS, length=LENGTH),
    )
    # seeds 1000…1199 give 187 / 190 / 193 of 200 (eta0 / K / alpha; 955 / 950 / 952 of 1000 with other
    # seeds); the tolerance is 3 sigma of Binomial(200, 0.95): 190 ± 9.2
    expected, tolerance = COVERAGE_SETS * COVERAGE_LEVEL, _coverage_tolerance(COVERAGE_SETS)
    for k, count in inside.items():
        assert abs(count - expected) <= tolerance, (k, count, inside)
    # the estimated error scale is unbiased in s²: s²/σ² ~ χ²₇/7 (log-normal noise is Gaussian in the log
    # residuals; the model is close to linear at this noise level), whose mean over 200 sets has standard
    # deviation sqrt(2/7/200) = 0.038; 4 sigma = 0.15 (observed 1.018)
    assert np.mean(scales**2) / relative**2 == pytest.approx(1.0, abs=0.15)


@pytest.mark.slow
def test_confidence_intervals_are_calibrated_with_known_sigma(cross_flow):
    relative = 0.03
    sigma = relative * cross_flow  # the standard deviation of each Q_i [m³/s] (first order in the noise)
    inside, scales, rss = _coverage(
        CROSS,
        lambda seed: noisy(cross_flow, relative, 1000 + seed),  # the same 200 data sets as above
        lambda q: capillary.fit(PRESSURES, q, radius=RADIUS, length=LENGTH, sigma=sigma),
    )
    # 192 / 193 / 193 of 200 (948 / 952 / 942 of 1000 with other seeds); 3 sigma of Binomial(200, 0.95)
    expected, tolerance = COVERAGE_SETS * COVERAGE_LEVEL, _coverage_tolerance(COVERAGE_SETS)
    for k, count in inside.items():
        assert abs(count - expected) <= tolerance, (k, count, inside)
    # absolute_sigma: the error scale is not estimated ...
    np.testing.assert_array_equal(scales, 1.0)
    # ... and χ² = RSS ~ χ²₇ (7 = 10 − 3 dof), whose mean over 200 sets has standard deviation
    # sqrt(2·7/200) = 0.26; 4 sigma = 1.06 (observed 7.12)
    assert np.mean(rss) == pytest.approx(7.0, abs=1.06)


# ================================================================================ identifiability (pub1 §4.5)


@pytest.mark.slow
def test_log_residuals_identify_what_absolute_residuals_do_not(cross_flow):
    # pipe.md §4.5: with 5 % multiplicative noise, absolute residuals let the few high-pressure points
    # dominate, which constrain only m = η0 K^−α and α, so η0 and K drift; log residuals do not. Twelve fixed
    # seeds instead of one so the statement is not a property of one draw.
    log_error, absolute_error, absolute_warned = [], [], 0
    for seed in range(12):
        q = noisy(cross_flow, 0.05, seed)
        by_log = capillary.fit(PRESSURES, q, radius=RADIUS, length=LENGTH, profile=False)
        by_absolute = capillary.fit(
            PRESSURES, q, radius=RADIUS, length=LENGTH, residuals="absolute", profile=False
        )
        # the log fit stays close (observed: within 10.3 % for η0, 1.4 % for α), without warnings
        assert by_log.params["eta0"] == pytest.approx(CROSS["eta0"], abs=0, rel=0.2), seed
        assert by_log.params["alpha"] == pytest.approx(CROSS["alpha"], abs=0, rel=0.05), seed
        assert by_log.warnings == (), (seed, by_log.warnings)
        log_error.append(abs(math.log(by_log.params["eta0"] / CROSS["eta0"])))
        absolute_error.append(abs(math.log(by_absolute.params["eta0"] / CROSS["eta0"])))
        absolute_warned += any(
            "correlated" in w or "poorly constrained" in w or "optimiser stopped" in w
            for w in by_absolute.warnings
        )
    # observed medians of |ln(η0/η0_true)|: 0.042 (log) vs 1.55 (absolute, a factor 4.7 off); a factor 5 is a margin
    # that a fit with no advantage of log residuals (ratio ≈ 1) cannot pass
    assert np.median(absolute_error) > 5 * np.median(log_error), (log_error, absolute_error)
    # and the absolute fit says so itself in most cases (observed 12 of 12)
    assert absolute_warned >= 9, absolute_warned


@pytest.mark.slow
def test_power_law_region_data_give_the_identifiability_warning_and_profile_intervals():
    # K 10^4 times larger (corner rate 0.0036 1/s), η0 scaled to keep m = η0 K^−α: all wall shear rates
    # (≈ 1.5 … 5e4 1/s) lie far inside the power-law region
    factor = 1e4
    truth = {"eta0": CROSS["eta0"] * factor ** CROSS["alpha"], "K": CROSS["K"] * factor, "alpha": 0.78}
    q = noisy(flow_rates(make_ink("cross", truth), PRESSURES), 0.03, seed=0)
    result = capillary.fit(PRESSURES, q, radius=RADIUS, length=LENGTH)
    text = " ".join(result.warnings)
    assert "power-law region" in text and "only m = η0·K^(−exponent)" in text, result.warnings
    assert "eta0 and K are strongly correlated" in text, result.warnings
    # profile-likelihood intervals replace the Wald ones for the flagged parameters ...
    assert set(result.result.profile_intervals) == {"eta0", "K"}
    for k in ("eta0", "K"):
        lo, hi = result.confidence_intervals[k]
        assert (lo, hi) == result.result.profile_intervals[k]
        # ... and are open-ended upwards (the data cannot exclude an arbitrarily late plateau) yet contain the
        # truth
        assert hi is None and lo <= truth[k], (k, lo, hi)
    # what the data do determine: α (to its standard error) and m (observed within 1 %; 5 % = several
    # standard errors of ln m with 3 % noise on 10 points; observed 0.4 %)
    assert abs(result.params["alpha"] - truth["alpha"]) <= 4 * result.stderr["alpha"]
    m = result.params["eta0"] * result.params["K"] ** -result.params["alpha"]
    assert m == pytest.approx(POWER_LAW["m"], abs=0, rel=0.05)
    assert "power-law region" in result.summary()


# ================================================================================ entrance (Bagley) correction


@pytest.mark.slow
def test_entrance_correction_is_recovered_from_two_lengths():
    bagley = 4.0  # extra length e·R of the entrance/exit losses, here 1.1 mm: 4 % of L1, 14 % of L2
    length = np.repeat([LENGTH, 8e-3], 5)
    pressure = np.tile(40e3 * np.arange(1, 6), 2)
    q = flow_rates(make_ink("cross", CROSS), pressure, RADIUS, length, bagley=bagley)
    result = capillary.fit(pressure, q, radius=RADIUS, length=length, entrance_correction=True)
    truth = dict(CROSS, bagley_e=bagley)
    errors = relative_errors(result.params, truth)
    assert max(errors.values()) <= 1e-6, errors  # noise-free data, as in the recovery tests
    assert result.ink.eta0 == pytest.approx(CROSS["eta0"], abs=0, rel=1e-6)  # the ink does not carry e
    # predict() applies the correction: the fitted curve goes through the data of the short needle
    value, _, _ = result.predict(pressure[5:], length=8e-3, band=None)
    np.testing.assert_allclose(value, q[5:], rtol=1e-6)


def test_entrance_correction_needs_two_lengths(cross_flow):
    with pytest.raises(ValueError, match="entrance_correction.*two different lengths"):
        capillary.fit(PRESSURES, cross_flow, radius=RADIUS, length=LENGTH, entrance_correction=True)


# ================================================================================ Rabinowitsch–Mooney


@jax.jit
def _exact_slope(ink, log_pressure):
    """b = d ln Q / d ln σ_w = d ln Q / d ln Δp at fixed needle, by autodiff through the solver."""

    def log_q(x):
        return jnp.log(pipe.solve(ink, RADIUS, pressure_gradient=-jnp.exp(x) / LENGTH, throw=False).flow_rate)

    return jax.vmap(jax.grad(log_q))(log_pressure)


def exact_slope(ink, pressure):
    """``_exact_slope`` at up to 20 pressures, padded to one shape so that it compiles once."""
    padded = np.pad(np.log(pressure), (0, 20 - len(pressure)), mode="edge")
    return np.asarray(_exact_slope(ink, jnp.asarray(padded)))[: len(pressure)]


def _slope_error(ink, pressure):
    out = capillary.rabinowitsch(pressure, flow_rates(ink, pressure), radius=RADIUS, length=LENGTH)
    return out, out["slope"] - exact_slope(ink, pressure)


@pytest.mark.slow
def test_rabinowitsch_slope_error_is_second_order():
    # the slope b is the only approximation (3-point finite differences of ln Q against ln σ_w, one-sided at
    # the ends): halving the step on a geometric grid (h = ln 10/9 → ln 10/18) must divide the error by 4
    # asymptotically; at these steps the observed factors are 3.9–5.1 pointwise and 4.8 for the maximum
    ink = make_ink("cross", CROSS)
    _, coarse = _slope_error(ink, np.geomspace(20e3, 200e3, 10))
    _, fine = _slope_error(ink, np.geomspace(20e3, 200e3, 19))
    ratio = np.max(np.abs(coarse)) / np.max(np.abs(fine[::2]))
    assert 3.0 <= ratio <= 6.0, (ratio, coarse, fine)


def test_rabinowitsch_matches_the_ink_within_the_slope_error(cross_flow):
    ink = make_ink("cross", CROSS)
    out, error_b = _slope_error(ink, PRESSURES)
    np.testing.assert_allclose(out["wall_shear_stress"], PRESSURES * RADIUS / (2 * LENGTH), rtol=1e-14)
    # slope error on the pub1 grid (linear in Δp: ln-steps 0.69 … 0.105): second order in the step, so at
    # most the geometric grid's maximum error times (0.69/0.256)² (10 % margin for the pre-asymptotic
    # factor measured above); observed 0.16 at the one-sided first point
    _, geometric = _slope_error(ink, np.geomspace(20e3, 200e3, 10))
    limit = 1.1 * np.max(np.abs(geometric)) * (math.log(2) / (math.log(10) / 9)) ** 2
    assert np.max(np.abs(error_b)) <= limit, (error_b, limit)
    # Given the slope error, the viscosity error is bounded rigorously: η = σ_w/γ̇_w and the Rabinowitsch
    # rate is off by the factor (3 + b_fd)/(3 + b); since d ln σ/d ln γ̇ = n ∈ (0, 1] for a Cross ink,
    # |ln(η_Rab / η_ink(γ̇_Rab))| = |ln σ(γ̇_Rab) − ln σ_w| <= |ln((3 + b_fd)/(3 + b))| (+ rounding 1e-12)
    exact = out["slope"] - error_b
    bound = np.abs(np.log((3 + out["slope"]) / (3 + exact))) + 1e-12
    error = np.abs(np.log(out["viscosity"] / np.asarray(ink.viscosity(out["wall_shear_rate"]))))
    assert np.all(error <= bound), (error, bound)
    # and with the exact slope the same formulas reproduce the ink to rounding (1e-12: the solver's ~1e-15
    # accuracy times the conditioning of γ̇_w = γ̇_app (3 + b)/4)
    rate = out["apparent_shear_rate"] * (3 + exact) / 4
    np.testing.assert_allclose(out["wall_shear_stress"] / rate, ink.viscosity(rate), rtol=1e-12)


def test_rabinowitsch_is_exact_for_a_power_law_ink():
    ink = make_ink("power-law", POWER_LAW)
    q = flow_rates(ink, PRESSURES)
    out = capillary.rabinowitsch(PRESSURES, q, radius=RADIUS, length=LENGTH)
    # ln Q is exactly linear in ln σ_w with slope 1/n (thesis (3.4)); finite differences of a linear function
    # are exact up to rounding: eps·|ln Q|/h ≈ 1e-16·20/0.1 = 2e-14, so 1e-11 relative
    np.testing.assert_allclose(out["slope"], 1 / POWER_LAW["n"], rtol=1e-11)
    np.testing.assert_allclose(out["viscosity"], ink.viscosity(out["wall_shear_rate"]), rtol=1e-11)


def test_rabinowitsch_per_needle_and_bad_input():
    radius = np.repeat([RADIUS, 130e-6], 5)
    length = np.repeat([LENGTH, 12.7e-3], 5)
    pressure = np.tile(40e3 * np.arange(5, 0, -1), 2)  # descending: the function sorts by stress
    ink = make_ink("power-law", POWER_LAW)
    q = flow_rates(ink, pressure, radius, length)
    out = capillary.rabinowitsch(pressure, q, radius=radius, length=length)
    for a in (RADIUS, 130e-6):
        mask = out["radius"] == a
        assert mask.sum() == 5 and np.all(np.diff(out["wall_shear_stress"][mask]) > 0)
    np.testing.assert_allclose(out["slope"], 1 / POWER_LAW["n"], rtol=1e-11)  # as for one needle
    with pytest.raises(ValueError, match="at least 3"):
        capillary.rabinowitsch(pressure[:2], q[:2], radius=RADIUS, length=LENGTH)
    with pytest.raises(ValueError, match="repeated pressures"):
        capillary.rabinowitsch([1e4, 1e4, 2e4], [1e-9, 1e-9, 3e-9], radius=RADIUS, length=LENGTH)


# ======================================================================================= model comparison


def test_compare_prefers_cross_on_cross_data(cross_flow):
    q = noisy(cross_flow, 0.03, seed=7)
    fits, text = capillary.compare(PRESSURES, q, radius=RADIUS, length=LENGTH, profile=False)
    ranking = [f.model for f in fits]
    assert set(ranking) == {"newtonian", "power-law", "cross", "carreau-yasuda"}
    assert ranking.index("cross") < ranking.index("power-law") < ranking.index("newtonian"), ranking
    # Cross is nested in CY (a1 = a2); with 10 points AICc penalises the extra parameter, so either CY ranks
    # below Cross or it is "not distinguishable" and the simpler Cross is recommended
    assert text.startswith("cross is recommended"), text
    if ranking[0] == "carreau-yasuda":
        assert "not distinguishable" in text


@pytest.mark.slow
def test_compare_recommends_newtonian_on_newtonian_data():
    truth = flow_rates(make_ink("newtonian", NEWTONIAN), PRESSURES)
    q = noisy(truth, 0.03, seed=0)
    fits, text = capillary.compare(PRESSURES, q, radius=RADIUS, length=LENGTH, profile=False)
    assert text.startswith("newtonian is recommended"), text
    best = next(f for f in fits if f.model == "newtonian")
    assert best.params["eta"] == pytest.approx(
        NEWTONIAN["eta"], abs=0, rel=0.05
    )  # ~5 standard errors at 3 %/√10
    # Over many data sets AICc with the Δ < 2 rule picks the power law (n ≠ 1) only when 10 ln(RSS_N/RSS_P)
    # exceeds 2 plus the AICc penalty difference 4.29, i.e. when F(1, 7) > 6.1: probability 0.043. Over 30
    # seeds the count is Binomial(30, 0.043) (mean 1.3; observed 1); more than 5 has probability 0.2 %.
    wrong = 0
    for seed in range(100, 130):
        _, text = capillary.compare(
            PRESSURES,
            noisy(truth, 0.03, seed),
            radius=RADIUS,
            length=LENGTH,
            models=("newtonian", "power-law"),
        )
        wrong += not text.startswith("newtonian is recommended")
    assert wrong <= 5, wrong
    with pytest.raises(ValueError, match="criterion"):
        capillary.compare(PRESSURES, q, radius=RADIUS, length=LENGTH, criterion="r2")
    # models with more parameters than the data can determine are skipped and reported
    fits, text = capillary.compare(PRESSURES[:3], q[:3], radius=RADIUS, length=LENGTH, profile=False)
    assert [f.model for f in fits][0] == "newtonian" and "Skipped (too few points)" in text


# ======================================================================================= gradient


@pytest.mark.slow
@pytest.mark.parametrize(
    "model, kind, params",
    [
        ("cross", "log", {"eta0": 7.5, "K": 0.03, "alpha": 0.7}),
        ("carreau-yasuda", "absolute", {"eta0": 6.0, "K": 0.012, "a1": 1.5, "a2": 0.75, "bagley_e": 3.0}),
    ],
)
def test_loss_gradient_matches_central_differences(model, kind, params, cross_flow):
    residual = capillary._residual_function(model, kind, False)
    data = {
        "pressure_drop": jnp.asarray(PRESSURES),
        "flow_rate": jnp.asarray(noisy(cross_flow, 0.03, seed=3)),
        "radius": jnp.full(PRESSURES.shape, RADIUS),
        "length": jnp.full(PRESSURES.shape, LENGTH),
        "scale": jnp.asarray(float(np.exp(np.mean(np.log(cross_flow))))),
    }

    @jax.jit
    def loss(theta):
        return jnp.sum(residual(theta, data) ** 2)

    grad = jax.jit(jax.grad(loss))({k: jnp.asarray(v) for k, v in params.items()})
    for k, v in params.items():
        h = 1e-5 * v  # central differences: truncation h²|f'''|/6 ~ 1e-10 relative, rounding eps|f|/h ~ 1e-11
        up, down = dict(params), dict(params)
        up[k], down[k] = v + h, v - h
        fd = (float(loss(up)) - float(loss(down))) / (2 * h)
        # 1e-6 relative: four orders above both error terms of the difference quotient
        assert float(grad[k]) == pytest.approx(fd, abs=0, rel=1e-6), (k, float(grad[k]), fd)


# ======================================================================================= predict()


@pytest.mark.slow
def test_predict_band_contains_the_fitted_curve(cross_flow):
    result = capillary.fit(PRESSURES, noisy(cross_flow, 0.03, seed=11), radius=RADIUS, length=LENGTH)
    pressure = np.linspace(10e3, 250e3, 13)  # also beyond the data
    value, lo, hi = result.predict(pressure)
    assert np.all(lo < value) and np.all(value < hi)
    # the central curve is the fitted ink's flow rate (1e-12: same solver, different call path)
    np.testing.assert_allclose(value, flow_rates(result.ink, pressure), rtol=1e-12)
    # the band is narrowest inside the data and widens when extrapolating below the lowest pressure
    width = np.log(hi / lo)
    assert width[0] > np.min(width[1:10])
    assert result.predict(pressure, band=None)[1:] == (None, None)


def test_predict_band_closed_form_for_a_newtonian_fit():
    # Newtonian ink: ln Q = ln(π A⁴ Δp/(8 L)) − ln η, so the log-residual fit is the geometric mean of
    # η_i = π A⁴ Δp_i/(8 L Q_i), with standard error s/√N of ln η; the band on ln Q is ± t s/√N
    q = noisy(flow_rates(make_ink("newtonian", NEWTONIAN), PRESSURES), 0.03, seed=5)
    eta_i = np.pi * RADIUS**4 * PRESSURES / (8 * LENGTH * q)
    n = PRESSURES.size
    result = capillary.fit(PRESSURES, q, radius=RADIUS, length=LENGTH, model="newtonian")
    # 1e-9: the optimum to LM's tolerance (rtol 1e-10 in ln η); the solver's closed form is exact
    assert result.params["eta"] == pytest.approx(np.exp(np.mean(np.log(eta_i))), rel=1e-9)
    s = np.std(np.log(eta_i), ddof=1)
    value, lo, hi = result.predict(PRESSURES)
    half = scipy.stats.t.ppf(0.975, n - 1) * s / math.sqrt(n)
    np.testing.assert_allclose(np.log(hi / value), half, rtol=1e-8)
    np.testing.assert_allclose(np.log(value / lo), half, rtol=1e-8)
    # with known sigma: χ² statistics, normal quantile and the stated (not the estimated) scale
    weighted = capillary.fit(PRESSURES, q, radius=RADIUS, length=LENGTH, model="newtonian", sigma=0.03 * q)
    value, lo, hi = weighted.predict(PRESSURES)
    half = scipy.stats.norm.ppf(0.975) * 0.03 / math.sqrt(n)
    np.testing.assert_allclose(np.log(hi / value), half, rtol=1e-8)
    assert weighted.stderr["eta"] == pytest.approx(
        weighted.params["eta"] * 0.03 / math.sqrt(n), abs=0, rel=1e-8
    )


@pytest.mark.slow
def test_predict_band_narrows_with_more_data():
    # known sigma and noise-free data: the covariance is (JᵀJ)⁻¹ at the truth, so measuring every pressure
    # four times instead of once must halve the band exactly (to LM's tolerance, 1e-8)
    ink = make_ink("power-law", POWER_LAW)
    pressure = 40e3 * np.arange(1, 6)
    q = flow_rates(ink, pressure)
    once = capillary.fit(pressure, q, radius=RADIUS, length=LENGTH, model="power-law", sigma=0.03 * q)
    four = capillary.fit(
        np.tile(pressure, 4),
        np.tile(q, 4),
        radius=RADIUS,
        length=LENGTH,
        model="power-law",
        sigma=0.03 * np.tile(q, 4),
    )
    grid = np.geomspace(10e3, 400e3, 9)
    _, lo1, hi1 = once.predict(grid)
    _, lo4, hi4 = four.predict(grid)
    np.testing.assert_allclose(np.log(hi4 / lo4), 0.5 * np.log(hi1 / lo1), rtol=1e-8)
    assert np.all(np.log(hi4 / lo4) < np.log(hi1 / lo1))


# ======================================================================================= bad data


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"flow_rate": -np.ones(10) * 1e-9}, "'flow_rate'"),
        ({"flow_rate": np.r_[0.0, np.ones(9) * 1e-9]}, "'flow_rate'"),
        ({"flow_rate": np.r_[np.nan, np.ones(9) * 1e-9]}, "'flow_rate'"),
        ({"pressure_drop": np.r_[np.nan, PRESSURES[1:]]}, "'pressure_drop'"),
        ({"pressure_drop": -PRESSURES}, "'pressure_drop'"),
        ({"flow_rate": np.ones(9) * 1e-9}, "'pressure_drop' and the flow rates"),
        ({"pressure_drop": PRESSURES[:3], "flow_rate": np.ones(3) * 1e-9}, "3 parameters but only 3"),
        ({"model": "maxwell"}, "unknown model 'maxwell'"),
        ({"flow_rate": None, "mass_flow_rate": np.ones(10) * 1e-6}, "'density'"),
        ({"flow_rate": None, "mass_flow_rate": np.ones(10) * 1e-6, "density": -1.0}, "'density'"),
        ({"flow_rate": None, "mass_flow_rate": -np.ones(10), "density": 1e3}, "'mass_flow_rate'"),
        ({"mass_flow_rate": np.ones(10) * 1e-6, "density": 1e3}, "exactly one of 'flow_rate'"),
        ({"flow_rate": None}, "exactly one of 'flow_rate'"),
        ({"radius": -RADIUS}, "'radius'"),
        ({"length": 0.0}, "'length'"),
        ({"sigma": -1e-10}, "'sigma'"),
        ({"residuals": "relative"}, "'residuals'"),
        ({"initial": {"eta0": 1.0, "K": 0.1, "alpha": 0.5, "n": 0.5}}, "unknown initial parameter"),
        ({"initial": {"eta0": -1.0, "K": 0.1, "alpha": 0.5}}, "'eta0'"),
    ],
)
def test_bad_input_raises_value_error_naming_the_parameter(kwargs, match):
    arguments = {
        "pressure_drop": PRESSURES,
        "flow_rate": np.geomspace(1e-10, 1e-7, 10),
        "radius": RADIUS,
        "length": LENGTH,
    }
    arguments.update(kwargs)
    dp = arguments.pop("pressure_drop")
    q = arguments.pop("flow_rate")
    with pytest.raises(ValueError, match=match):
        capillary.fit(dp, q, **arguments)


# ======================================================================= optimiser: MINPACK, results, refusals


@pytest.mark.slow
def test_fit_reaches_minpacks_optimum_in_as_few_steps():
    # The bundled data set (the benchmark's problem, docs/benchmarks.md fit_capillary): SciPy's MINPACK LM at
    # tolerances 1e-15 on the same forward model, the same residuals, the same unconstrained variables and the
    # same start, with the jitted autodiff Jacobian, is the reference optimum.
    import scipy.optimize

    from jaxprint import io
    from jaxprint.fit import _least_squares

    table = io.read_capillary_csv(
        Path(__file__).resolve().parents[1] / "examples" / "alginate_capillary_synthetic.csv"
    )
    q = table.mass_flow_rate / 1000.0
    fit = capillary.fit(table.pressure_drop, q, radius=RADIUS, length=LENGTH)
    data = capillary._prepare(table.pressure_drop, q, None, None, RADIUS, LENGTH, None)
    parameters = capillary.MODELS["cross"]
    start = capillary.initial_guess("cross", data)
    z0 = np.array([p.to_unconstrained(start[p.name]) for p in parameters])
    arrays = {k: jnp.asarray(v) for k, v in data.items()} | {"scale": jnp.asarray(1.0)}
    residual_fn = capillary._residual_function("cross", "log", False)

    @jax.jit
    def residual(z):
        return residual_fn(_least_squares._physical(parameters, z), arrays)

    jacobian = jax.jit(jax.jacfwd(residual))
    ref = scipy.optimize.least_squares(
        lambda z: np.asarray(residual(jnp.asarray(z))),
        z0,
        jac=lambda z: np.asarray(jacobian(jnp.asarray(z))),
        method="lm",
        ftol=1e-15,
        xtol=1e-15,
        gtol=1e-15,
    )
    theta = {p.name: p.value(ref.x[i]) for i, p in enumerate(parameters)}
    # the same optimum: 1e-8 relative in the parameters (observed 2e-9; their standard errors are 1e-3…5e-2
    # relative, so this is < 1e-5 standard errors) and the same cost to 1e-11 (observed 2e-13)
    assert max(relative_errors(fit.params, theta).values()) <= 1e-8, (fit.params, theta)
    assert fit.result.rss <= 2 * ref.cost * (1 + 1e-11)
    assert fit.result.converged and fit.result.result == RESULTS.successful
    # and as few steps as MINPACK at its default tolerances (5 Jacobians there; observed 5 steps here,
    # i.e. 6 evaluations of r and J, against optimistix's 17 before)
    assert fit.result.iterations <= 5, fit.result.iterations


def _power_law_data(pressures, seed=1):
    q = flow_rates(make_ink("power-law", {"m": 37.0, "n": 0.32}), pressures)
    return {
        "pressure_drop": jnp.asarray(pressures),
        "flow_rate": jnp.asarray(noisy(q, 0.03, seed)),
        "radius": jnp.full(np.shape(pressures), RADIUS),
        "length": jnp.full(np.shape(pressures), LENGTH),
        "scale": jnp.asarray(1.0),
    }


@pytest.mark.slow
def test_least_squares_core_results_under_jit_and_vmap():
    from jaxprint.fit import _least_squares

    residual = capillary._residual_function("power-law", "log", False)
    parameters = capillary.MODELS["power-law"]
    z0 = jnp.asarray([math.log(30.0), 0.0])
    # three data sets in one vmapped, jitted call: a good one, one with a single pressure (ln m and n trade
    # off exactly: rank-1 Jacobian) and one with negative flow rates (ln Q is NaN: nothing to fit)
    good = _power_law_data(PRESSURES)
    single = _power_law_data(np.full(10, 100e3))
    negative = dict(good, flow_rate=-good["flow_rate"])
    batch = jax.tree_util.tree_map(lambda *x: jnp.stack(x), good, single, negative)

    def core(data, max_steps):
        return _least_squares.least_squares_core(residual, parameters, z0, data, max_steps=max_steps)

    solved = jax.jit(jax.vmap(lambda d: core(d, 200)))(batch)
    np.testing.assert_array_equal(np.asarray(solved.result == RESULTS.successful), [True, False, False])
    np.testing.assert_array_equal(np.asarray(solved.result == RESULTS.not_identifiable), [False, True, False])
    np.testing.assert_array_equal(np.asarray(solved.result == RESULTS.nonfinite), [False, False, True])
    np.testing.assert_array_equal(np.asarray(solved.converged), [True, False, False])
    assert int(solved.steps[2]) == 0  # a non-finite start stops at once
    # the batched fit is the single one (same program, same steps); a budget of one step is not enough
    one = jax.jit(lambda d: core(d, 200))(good)
    np.testing.assert_allclose(solved.z[0], one.z, rtol=1e-12)
    assert int(solved.steps[0]) == int(one.steps)
    short = jax.jit(lambda d: core(d, 1))(good)
    assert bool(short.result == RESULTS.max_steps_reached) and int(short.steps) == 1
    # throw=True raises at run time, inside jit, with the failing item's message
    with pytest.raises(Exception, match="do not determine the parameters"):
        jax.block_until_ready(
            jax.jit(lambda d: _least_squares.least_squares_core(residual, parameters, z0, d, throw=True).z)(
                single
            )
        )
    # and the Python-level fit carries the same vocabulary: result, converged derived from it, throw=
    fitted = _least_squares.least_squares(residual, parameters, {"m": 30.0, "n": 0.5}, single, profile=False)
    assert fitted.result == RESULTS.not_identifiable and not fitted.converged
    assert math.inf in fitted.stderr.values()
    with pytest.raises(Exception, match="do not determine the parameters"):
        _least_squares.least_squares(
            residual, parameters, {"m": 30.0, "n": 0.5}, single, profile=False, throw=True
        )


@pytest.mark.slow
def test_model_evaluation_under_jit_and_vmap(cross_flow):
    # the residual of a capillary fit is a pure function of (parameters, data): vmapped over parameter sets
    # it equals the loop, and the fitted ink reproduces the noise-free data (zero residual)
    residual = capillary._residual_function("cross", "log", False)
    data = {
        "pressure_drop": jnp.asarray(PRESSURES),
        "flow_rate": jnp.asarray(cross_flow),
        "radius": jnp.full(10, RADIUS),
        "length": jnp.full(10, LENGTH),
    }
    sets = {k: jnp.asarray([v, v * 1.1, v * 0.9]) for k, v in CROSS.items()}
    batched = jax.jit(jax.vmap(residual, in_axes=(0, None)))(sets, data)
    for i in range(3):
        single = residual({k: v[i] for k, v in sets.items()}, data)
        # 1e-13 absolute in ln Q (|ln Q| ≈ 20): a few ulps, from the order of operations under jit/vmap
        np.testing.assert_allclose(batched[i], single, rtol=0, atol=1e-13)
    assert float(jnp.max(jnp.abs(batched[0]))) <= 1e-12  # the truth reproduces its own data
    assert float(jnp.min(jnp.abs(batched[1]))) > 1e-3  # and another ink does not


def test_data_no_fluid_can_produce_are_refused_up_front():
    q = flow_rates(make_ink("power-law", POWER_LAW), PRESSURES)
    # all rows identical: one measurement repeated
    with pytest.raises(ValueError, match=r"all 10 rows are identical \(pressure_drop = 100000 Pa, flow_rate"):
        capillary.fit(np.full(10, 100e3), np.full(10, q[4]), radius=RADIUS, length=LENGTH)
    # the flow rate falling as the pressure rises (the columns reversed): the rows and columns are named
    with pytest.raises(
        ValueError,
        match=r"falls as the pressure rises: row \d+ \(pressure_drop = .* and row \d+ .*'pressure_drop' and 'flow_rate'",
    ):
        capillary.fit(PRESSURES, q[::-1], radius=RADIUS, length=LENGTH)
    # ... also as mass flow (then the mass-flow column and its values are named), and with a sigma column
    with pytest.raises(
        ValueError, match=r"row 4 \(pressure_drop = 80000 Pa, mass_flow_rate = .* kg/s\) and row 5"
    ):
        swapped = q.copy()
        swapped[3], swapped[4] = q[4] * 1.2, q[3]  # row 5 below row 4
        capillary.fit(PRESSURES, mass_flow_rate=swapped * 1000, density=1000.0, radius=RADIUS, length=LENGTH)
    # a flow that does not rise overall although no single step falls by more than the noise allowance
    flat = q[0] * np.exp(-0.05 * np.arange(10))
    with pytest.raises(ValueError, match="does not rise with the pressure: row 1 .* row 10"):
        capillary.fit(PRESSURES, flat, radius=RADIUS, length=LENGTH)
    # fewer distinct pressures than parameters: repeated pressures are scatter, not shape
    with pytest.raises(ValueError, match="only 2 different pressure drop"):
        capillary.fit(np.repeat([50e3, 100e3], 5), np.repeat(q[[2, 4]], 5), radius=RADIUS, length=LENGTH)
    # the model-free evaluation refuses the same data
    with pytest.raises(ValueError, match="falls as the pressure rises"):
        capillary.rabinowitsch(PRESSURES, q[::-1], radius=RADIUS, length=LENGTH)
    # what stays allowed: a fall within the noise allowance (a factor 2 without sigma) between close pressures,
    # repeated pressures, and
    # the same pressures on two needles (each needle is checked on its own)
    data = capillary.CapillaryData(
        pressure_drop=np.r_[PRESSURES, 101e3],
        flow_rate=np.r_[q, q[4] * 0.95],
        radius=np.full(11, RADIUS),
        length=np.full(11, LENGTH),
    )
    capillary.check_fluid_data(data, 3)
    with_sigma = capillary.CapillaryData(data, sigma=0.01 * data["flow_rate"])
    with pytest.raises(ValueError, match="row 5 .* row 11"):  # a 5 % fall is 3.5 combined sigma at 1 %
        capillary.check_fluid_data(with_sigma, 3)
    two = capillary.CapillaryData(
        pressure_drop=np.tile(PRESSURES[:5], 2),
        flow_rate=np.r_[q[:5], 3 * q[:5]],
        radius=np.repeat([RADIUS, 1.3 * RADIUS], 5),
        length=np.full(10, LENGTH),
    )
    capillary.check_fluid_data(two, 3)


def test_quantiles_equal_scipy_stats():
    """The intervals' quantiles come from scipy.special (a light import); oracle: scipy.stats' own t, norm and
    chi2, to 1e-12 relative over the levels and degrees of freedom the fits use."""
    import scipy.stats

    from jaxprint.fit._least_squares import chi2_quantile, normal_quantile, t_quantile

    for p in (0.6, 0.8, 0.9, 0.95, 0.975, 0.995):
        assert normal_quantile(p) == pytest.approx(scipy.stats.norm.ppf(p), rel=1e-12, abs=0)
        for dof in (1, 2, 3, 7, 30, 1000):
            assert t_quantile(p, dof) == pytest.approx(scipy.stats.t.ppf(p, dof), rel=1e-12, abs=0)
            assert chi2_quantile(p, dof) == pytest.approx(scipy.stats.chi2.ppf(p, dof), rel=1e-12, abs=0)
