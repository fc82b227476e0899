"""Yield-stress inks (Herschel–Bulkley, Bingham, Casson) in the capillary and rotational fits and the CLI.

Oracles: the generating values of synthetic data (``pipe.solve`` of a known ink for the capillary, the closed-form
flow curve for the rotational rheometer; multiplicative noise, fixed seeds), the identifiability warning on
data whose stresses all lie far above σ_y (and its absence on data that resolve it), the AICc ranking, and
finite forward-mode/reverse-mode derivatives of the residuals up to the ends of the yield-stress range.
"""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxprint import pipe, rheology
from jaxprint.cli import main
from jaxprint.fit import capillary, rotational

jax.config.update("jax_enable_x64", True)

#: a 22G-like needle [m] and pressures [Pa]: wall stresses ΔpR/(2L) from 39 Pa to 630 Pa
RADIUS, LENGTH = 0.2e-3, 12.7e-3
PRESSURES = np.geomspace(5e3, 8e4, 8)
#: relative noise of the synthetic data (2–3 % as a balance or a rheometer gives)
NOISE = 0.025
#: a fitted value must lie within this many standard errors of the truth (a 4σ miss has probability 6e-5)
WITHIN = 4.0
INKS = {
    "herschel-bulkley": (rheology.HerschelBulkley(30.0, 20.0, 0.5), {"tau_y": 30.0, "m": 20.0, "n": 0.5}),
    "bingham": (rheology.Bingham(30.0, 0.5), {"tau_y": 30.0, "eta_p": 0.5}),
    "casson": (rheology.Casson(30.0, 0.5), {"tau_y": 30.0, "eta_c": 0.5}),
}
NOT_IDENTIFIABLE = "the data cannot tell it from 0"


@pytest.fixture(autouse=True, scope="module")
def _no_user_cache():
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("JAXPRINT_CACHE_DIR", "off")
        yield


def _flow_rates(ink, pressures, seed):
    gradient = jnp.asarray(-pressures / LENGTH)
    q = np.asarray(jax.vmap(lambda g: pipe.solve(ink, RADIUS, pressure_gradient=g).flow_rate)(gradient))
    return q * np.exp(NOISE * np.random.default_rng(seed).standard_normal(q.size))


def _viscosities(ink, rate, seed):
    eta = np.asarray(ink.viscosity(rate))
    return eta * np.exp(NOISE * np.random.default_rng(seed).standard_normal(eta.size))


def _assert_recovered(fit, truth):
    assert fit.result.converged, fit.result.result
    for name, value in truth.items():
        assert abs(fit.params[name] - value) < WITHIN * fit.stderr[name], (name, fit.params, fit.stderr)


@pytest.fixture(scope="module")
def hb_capillary():
    """Herschel–Bulkley capillary data whose lowest wall stress (39 Pa) lies close to σ_y = 30 Pa."""
    return PRESSURES, _flow_rates(INKS["herschel-bulkley"][0], PRESSURES, seed=3)


@pytest.mark.parametrize("model", list(INKS))
def test_capillary_fit_recovers_the_generating_ink(model):
    ink, truth = INKS[model]
    fit = capillary.fit(
        PRESSURES, _flow_rates(ink, PRESSURES, seed=11), radius=RADIUS, length=LENGTH, model=model
    )
    _assert_recovered(fit, truth)
    assert not any(NOT_IDENTIFIABLE in w for w in fit.warnings), fit.warnings
    assert type(fit.ink) is type(ink)
    # the fit's own wall shear rates: every data point flows under the fitted ink
    assert np.all(fit.wall_shear_rate > 0)
    # below the fitted yield stress the needle does not flow: Q = 0 with a band of zero width, no NaN
    below = 0.5 * fit.params["tau_y"] * 2 * LENGTH / RADIUS
    value, low, high = fit.predict([below, PRESSURES[-1]])
    assert value[0] == low[0] == high[0] == 0.0 and low[1] < value[1] < high[1]


@pytest.mark.parametrize("model", list(INKS))
def test_rotational_fit_recovers_the_generating_ink(model):
    ink, truth = INKS[model]
    rate = np.geomspace(0.01, 100.0, 12)
    fit = rotational.fit(rate, _viscosities(ink, rate, seed=5), model=model)
    _assert_recovered(fit, truth)
    assert not any("tau_y" in w for w in fit.warnings), fit.warnings
    value, low, high = fit.predict(rate[:3])
    assert np.all((low < value) & (value < high))


def test_yield_stress_far_below_the_data_is_reported_not_identifiable():
    ink = rheology.HerschelBulkley(3.0, 20.0, 0.5)
    # capillary: wall stresses 39…630 Pa, 13–210 × σ_y
    fit = capillary.fit(
        PRESSURES, _flow_rates(ink, PRESSURES, seed=7), radius=RADIUS, length=LENGTH, model="herschel-bulkley"
    )
    found = [w for w in fit.warnings if "tau_y" in w and "disguise" in w]
    assert len(found) == 1 and "wall shear stress 39.4 Pa" in found[0], fit.warnings
    # rotational: stresses from 200 Pa
    rate = np.geomspace(100.0, 1e4, 10)
    fit = rotational.fit(rate, _viscosities(ink, rate, seed=7), model="herschel-bulkley")
    found = [w for w in fit.warnings if "tau_y" in w and "disguise" in w]
    assert len(found) == 1 and "lowest measured shear stress 2" in found[0], fit.warnings
    assert fit.confidence_intervals["tau_y"][0] < 2.0  # the interval reaches 0 (below 1 % of 200 Pa)


def test_compare_ranks_herschel_bulkley_first_on_its_own_data(hb_capillary):
    pressures, flow = hb_capillary
    fits, text = capillary.compare(
        pressures,
        flow,
        radius=RADIUS,
        length=LENGTH,
        models=("power-law", "cross", "herschel-bulkley", "bingham", "casson"),
        profile=False,  # the ranking only needs the optima (profiles of the misfitting models cost time)
    )
    assert fits[0].model == "herschel-bulkley" and text.startswith("herschel-bulkley is recommended")
    # the shape near the yield stress rules out every other model: the next is far behind (≥ 10 is decisive)
    assert fits[1].aicc - fits[0].aicc > 10.0, [(f.model, f.aicc) for f in fits]


def test_entrance_correction_and_bad_starts_are_refused(hb_capillary):
    pressures, flow = hb_capillary
    with pytest.raises(ValueError, match="not available for the yield-stress model"):
        capillary.fit(
            pressures,
            flow,
            radius=RADIUS,
            length=np.where(pressures > 2e4, LENGTH, 2 * LENGTH),
            model="bingham",
            entrance_correction=True,
        )
    with pytest.raises(ValueError, match=r"initial tau_y = 50.0 Pa must lie in \(0, 39.37"):
        capillary.fit(pressures, flow, radius=RADIUS, length=LENGTH, model="hb", initial={"tau_y": 50.0})


@pytest.mark.parametrize("model", list(INKS))
@pytest.mark.parametrize("fraction", [1e-9, 0.5, 0.999])
def test_residual_derivatives_are_finite_across_the_yield_stress_range(hb_capillary, model, fraction):
    """ln Q − ln Q_i stays finite as σ_y → 0 (Casson's ∂σ/∂σ_y → ∞ there is tamed by dσ_y/dz → 0) and as
    σ_y → the lowest wall stress (ln Q → −∞ only in the limit)."""
    pressures, flow = hb_capillary
    parameters = capillary.MODELS[model]
    data = {
        "pressure_drop": pressures,
        "flow_rate": flow,
        "radius": np.full_like(pressures, RADIUS),
        "length": np.full_like(pressures, LENGTH),
        "scale": np.asarray(1.0),
        "yield_reference": np.asarray(
            capillary.yield_reference({"pressure_drop": pressures, "radius": RADIUS, "length": LENGTH})
        ),
    }
    truth = dict(INKS[model][1], tau_y=fraction)
    z0 = jnp.asarray([p.to_unconstrained(truth[p.name]) for p in parameters])
    residual_fn = capillary._residual_function(model, "log", False)

    def residual(z):
        return residual_fn({p.name: p.to_physical(z[i]) for i, p in enumerate(parameters)}, data)

    assert np.all(np.isfinite(residual(z0)))
    assert np.all(np.isfinite(jax.jacfwd(residual)(z0)))
    assert np.all(np.isfinite(jax.grad(lambda z: jnp.sum(residual(z) ** 2))(z0)))
    # the rotational residual likewise
    rate = np.geomspace(0.01, 100.0, 6)
    rot_data = {
        "shear_rate": jnp.asarray(rate),
        "viscosity": jnp.asarray(np.asarray(INKS[model][0].viscosity(rate))),
        "scale": jnp.asarray(1.0),
        "yield_reference": jnp.asarray(60.0),
    }
    rot_fn = rotational._residual_function(model, "log", False)

    def rot_residual(z):
        return rot_fn({p.name: p.to_physical(z[i]) for i, p in enumerate(parameters)}, rot_data)

    assert np.all(np.isfinite(jax.jacfwd(rot_residual)(z0)))
    assert np.all(np.isfinite(jax.grad(lambda z: jnp.sum(rot_residual(z) ** 2))(z0)))


def test_cli_fits_yield_stress_inks(tmp_path, capsys, hb_capillary):
    pressures, flow = hb_capillary
    path = tmp_path / "hb.csv"
    rows = "\n".join(f"{p / 1e3:.6g}, {q * 6e10:.6g}" for p, q in zip(pressures, flow, strict=True))
    path.write_text("pressure_drop [kPa], flow_rate [uL/min]\n" + rows + "\n", encoding="utf-8")
    argv = [
        "fit",
        "capillary",
        str(path),
        "--radius",
        "0.2mm",
        "--length",
        "12.7mm",
        "--model",
        "herschel-bulkley",
    ]
    assert main([*argv, "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["model"] == "herschel-bulkley" and result["converged"]
    assert result["units"] == {"tau_y": "Pa", "m": "Pa s^n", "n": "-"}
    reference = capillary.fit(pressures, flow, radius=RADIUS, length=LENGTH, model="herschel-bulkley")
    # the CSV holds 6 significant digits: the fit moves by far less than a standard error
    assert abs(result["params"]["tau_y"] - reference.params["tau_y"]) < 0.01 * reference.stderr["tau_y"]
    assert main(argv) == 0
    assert "yield stress" in capsys.readouterr().out

    rate = np.geomspace(0.01, 100.0, 10)
    eta = _viscosities(INKS["herschel-bulkley"][0], rate, seed=2)
    sweep = tmp_path / "sweep.csv"
    sweep.write_text(
        "shear rate [1/s], viscosity [Pa s]\n"
        + "\n".join(f"{g:.6g}, {e:.6g}" for g, e in zip(rate, eta, strict=True)),
        encoding="utf-8",
    )
    assert main(["fit", "rotational", str(sweep), "--model", "herschel-bulkley", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["model"] == "herschel-bulkley" and result["converged"]
    assert abs(result["params"]["tau_y"] - 30.0) < WITHIN * result["stderr"]["tau_y"]
    assert main(["fit", "rotational", str(sweep), "--model", "herschel-bulkley"]) == 0
    assert "yield stress" in capsys.readouterr().out
