"""Rotational rheometry: ink parameters from a measured viscosity curve η_i(γ̇_i) (cone–plate, plate–plate).

The same models as :mod:`jaxprint.fit.capillary` (``MODELS``: Newtonian η; power law m, n; Cross η0, K, α;
Carreau–Yasuda η0, K, a1, a2; η∞ = 0), fitted by the generic Levenberg–Marquardt least squares of
:mod:`jaxprint.fit._least_squares` with autodiff Jacobians, Student-t (or, with known ``sigma``, normal)
intervals, profile likelihoods for poorly identified parameters and information criteria.

Residuals. ``residuals="log"`` (default) fits ln η_model(γ̇_i) − ln η_i: a flow curve spans decades in η and
rheometer errors are roughly relative, so every point gets the same relative weight. ``"absolute"`` fits
η_model − η_i, dominated by the high-viscosity (low-shear) points.

Identifiability. A Cross or Carreau–Yasuda fit needs both the zero-shear plateau (η0) and the power-law region
(the exponent); where the data lie only beyond the corner shear rate 1/K, η0 and K trade off and only
m = η0 K^−α is determined; where they lie only on the plateau, only η0 is. The fit says so in its warnings.

Yield-stress inks: Herschel–Bulkley η = σ_y/γ̇ + m γ̇^(n−1), Bingham (n = 1, m = η_p) and Casson
η = (√(σ_y/γ̇) + √η_c)². σ_y is fitted as the fraction of ``ROTATIONAL_MARGIN`` × the lowest measured stress
η_i γ̇_i (logit, reaching 0 continuously; ``_yield_stress``) and reported in Pa. A yield stress far below the
lowest measured stress (or with an interval reaching 0) is reported as not identifiable: the fit is then a
power law (Newtonian fluid) in disguise.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike, Float

from .. import rheology
from .._numerics import check_value
from . import _yield_stress
from ._least_squares import FitResult, FitResultView, least_squares, normal_quantile, t_quantile
from .capillary import MODEL_ALIASES, MODELS, make_ink, unconstrained

__all__ = ["RotationalFit", "fit", "initial_guess", "yield_reference"]

_OWNER = "fit.rotational"
#: the data are called "beyond the plateau" when K γ̇ exceeds this everywhere, "on the plateau" when K γ̇ stays
#: below its inverse (the thresholds of ``capillary``'s identifiability warning)
_REGION_FACTOR = 10.0
#: |d ln η/d ln γ̇| below this everywhere in the data counts as "only the plateau" (12 % per decade of γ̇)
_PLATEAU_SLOPE = 0.05


def _model_key(model: str) -> str:
    key = MODEL_ALIASES.get(str(model).strip().lower(), str(model).strip().lower())
    if key not in MODELS:
        raise ValueError(f"{_OWNER}: unknown model {model!r}; valid models: {', '.join(MODELS)}")
    return key


def _prepare(shear_rate, viscosity, sigma) -> dict:
    rate = np.atleast_1d(np.asarray(shear_rate, dtype=float))
    eta = np.atleast_1d(np.asarray(viscosity, dtype=float))
    if rate.ndim != 1 or rate.shape != eta.shape:
        raise ValueError(
            f"{_OWNER}: 'shear_rate' and 'viscosity' must be 1-D arrays of equal length, got {rate.shape} and "
            f"{eta.shape}"
        )
    check_value(_OWNER, "shear_rate", rate, low=0.0, low_open=True, unit="1/s")
    check_value(_OWNER, "viscosity", eta, low=0.0, low_open=True, unit="Pa s")
    data = {"shear_rate": rate, "viscosity": eta}
    if sigma is not None:
        sigma = np.broadcast_to(np.asarray(sigma, dtype=float), rate.shape).copy()
        check_value(_OWNER, "sigma", sigma, low=0.0, low_open=True, unit="Pa s")
        data["sigma"] = sigma
    return data


def initial_guess(model: str, shear_rate: Float[ArrayLike, " n"], viscosity: Float[ArrayLike, " n"]) -> dict:
    """Automatic starting values from the data alone.

    A straight line ln η = ln m + (n − 1) ln γ̇ through the upper half of the shear rates gives the power law;
    the largest viscosity estimates η0; K is 1/γ̇ where the curve falls through η0/2 (interpolated in
    ln γ̇) if it does within the data, else it follows from m = η0 K^−α (thesis (2.10)).
    """
    key = _model_key(model)
    rate = np.asarray(shear_rate, dtype=float)
    eta = np.asarray(viscosity, dtype=float)
    if key in _yield_stress.YIELD_STRESS_MODELS:  # tau_y in Pa, from the flow curve σ = η γ̇
        return _yield_stress.starting_values(key, eta * rate, rate, yield_reference(rate, eta))
    order = np.argsort(rate)
    rate, eta = rate[order], eta[order]
    log_rate, log_eta = np.log(rate), np.log(eta)
    if key == "newtonian":
        return {"eta": float(np.exp(np.mean(log_eta)))}
    upper = slice(len(rate) // 2, None) if len(rate) >= 4 else slice(None)
    slope = float(np.polyfit(log_rate[upper], log_eta[upper], 1)[0]) if np.ptp(log_rate[upper]) > 0 else 0.0
    n = float(np.clip(1.0 + slope, 0.05, 1.4))
    m = float(np.exp(np.mean(log_eta[upper] - (n - 1.0) * log_rate[upper])))
    if key == "power-law":
        return {"m": m, "n": n}
    # a flat curve says nothing about the exponent: start in the middle of its range instead of at its end
    exponent = float(np.clip(1.0 - n, 0.05, 0.95)) if n < 0.95 else 0.5
    eta0 = float(np.max(eta))
    below = np.nonzero(eta < eta0 / 2)[0]
    if below.size and below[0] > 0:
        i = below[0]
        # ln γ̇ at ln η = ln(η0/2), linear between the neighbouring points
        t = (log_eta[i - 1] - np.log(eta0 / 2)) / (log_eta[i - 1] - log_eta[i])
        K = float(np.exp(-(log_rate[i - 1] + t * (log_rate[i] - log_rate[i - 1]))))
    elif below.size:  # already below half at the lowest rate: corner rate below the data
        K = float(max((eta0 / m) ** (1.0 / exponent), 1.0 / rate[0]))
    else:  # never below half: corner rate at or above the highest rate
        K = float(0.5 / rate[-1])
    if key == "cross":
        return {"eta0": eta0, "K": K, "alpha": exponent}
    return {"eta0": eta0, "K": K, "a1": 1.0, "a2": exponent}


def yield_reference(shear_rate, viscosity) -> float:
    """σ_ref [Pa] of the fitted yield-stress fraction: ``ROTATIONAL_MARGIN`` × the lowest stress η_i γ̇_i."""
    stress = np.asarray(viscosity, dtype=float) * np.asarray(shear_rate, dtype=float)
    return _yield_stress.ROTATIONAL_MARGIN * float(np.min(stress))


@functools.lru_cache(maxsize=32)
def _residual_function(key: str, kind: str, weighted: bool):
    """r(θ, data) of one model and residual kind (cached: a stable function compiles once)."""

    def residual_fn(theta, d):
        theta = dict(theta)
        if "tau_y" in theta:  # the fitted fraction of the data's reference stress
            theta["tau_y"] = theta["tau_y"] * d["yield_reference"]
        ink = make_ink(key, theta)
        log_rate = jnp.log(d["shear_rate"])
        if kind == "log":
            # ln η = ln σ(γ̇) − ln γ̇: the model's numerically stable flow curve
            r = ink.log_stress(log_rate) - log_rate - jnp.log(d["viscosity"])
            return r / (d["sigma"] / d["viscosity"]) if weighted else r
        r = ink.viscosity(d["shear_rate"]) - d["viscosity"]
        return r / d["sigma"] if weighted else r / d["scale"]

    return residual_fn


def _region_warnings(key: str, shear_rate: np.ndarray):
    def check(params: dict) -> list[str]:
        if key not in ("cross", "carreau-yasuda"):
            return []
        corner = 1.0 / params["K"]
        low, high = float(np.min(shear_rate)), float(np.max(shear_rate))
        log_rate = jnp.log(jnp.asarray(shear_rate))
        # local slope d ln η / d ln γ̇ of the fitted curve over the data: ≈ 0 on a plateau, whichever of the
        # two degenerate plateau fits (K γ̇ << 1, or exponent → 0 with η0 doubled) the optimiser found
        slope = np.asarray(jax.vmap(jax.grad(make_ink(key, params).log_stress))(log_rate)) - 1.0
        found = []
        if low > _REGION_FACTOR * corner:
            found.append(
                f"the data do not reach the zero-shear plateau: all shear rates ({low:.3g}…{high:.3g} 1/s) lie "
                f"more than {_REGION_FACTOR:g}× above the corner shear rate 1/K = {corner:.3g} 1/s, in the "
                "power-law region; η0 and K trade off there and only m = η0·K^(−exponent) and the exponent are "
                "determined; measure at lower shear rates"
            )
        if high < corner / _REGION_FACTOR or np.max(np.abs(slope)) < _PLATEAU_SLOPE:
            found.append(
                f"the data do not reach the power-law region: over all shear rates ({low:.3g}…{high:.3g} 1/s) "
                f"the fitted viscosity is on the zero-shear plateau (|d ln η/d ln γ̇| <= {np.max(np.abs(slope)):.2g}, "
                f"corner shear rate 1/K = {corner:.3g} 1/s); only the plateau viscosity is determined, not K or "
                "the exponent; measure at higher shear rates"
            )
        return found

    return check


@dataclasses.dataclass(frozen=True)
class RotationalFit(FitResultView):
    """A fitted ink from a rotational-rheometer viscosity curve.

    Attributes:
        model: model name; ink: the fitted ``rheology`` model (ready for ``pipe.solve``).
        result: the statistical :class:`FitResult` (its main fields are also properties here).
        data: the fitted data (SI: ``shear_rate`` [1/s], ``viscosity`` [Pa s], optional ``sigma`` [Pa s]).
        residuals_kind: "log" or "absolute".
    """

    model: str
    ink: rheology.AbstractInk
    result: FitResult
    data: dict
    residuals_kind: str

    def predict(self, shear_rate, band: float | None = 0.95):
        """η [Pa s] at shear rates γ̇ [1/s] with the limits of a ``band`` confidence band of the fitted curve
        (delta method in the unconstrained parameters; Student t, or normal with known ``sigma``), or ``None``
        limits when ``band`` is None."""
        rate = np.atleast_1d(np.asarray(shear_rate, dtype=float))
        check_value(f"{_OWNER}.predict", "shear_rate", rate, low=0.0, low_open=True, unit="1/s")
        parameters = MODELS[self.model]
        reference = (
            yield_reference(self.data["shear_rate"], self.data["viscosity"])
            if "tau_y" in self.params
            else 1.0
        )
        z, dtheta = unconstrained(parameters, self.params, reference)
        z = jnp.asarray(z)
        log_rate = jnp.log(jnp.asarray(rate))

        def log_eta(z_):
            theta = {p.name: p.to_physical(z_[i]) for i, p in enumerate(parameters)}
            if "tau_y" in theta:
                theta["tau_y"] = theta["tau_y"] * reference
            return make_ink(self.model, theta).log_stress(log_rate) - log_rate

        value = np.exp(np.asarray(log_eta(z)))
        if band is None:
            return value, None, None
        jac = np.asarray(jax.jacfwd(log_eta)(z))
        cov_z = self.result.covariance / np.outer(dtheta, dtheta)
        sd = np.sqrt(np.clip(np.einsum("ij,jk,ik->i", jac, cov_z, jac), 0.0, None))
        if "sigma" in self.data:
            t = normal_quantile(0.5 + band / 2)
        else:
            t = t_quantile(0.5 + band / 2, max(self.result.dof, 1))
        return value, value * np.exp(-t * sd), value * np.exp(t * sd)

    def summary(self) -> str:
        head = f"model: {self.model} ({self.residuals_kind} residuals, {self.result.n_points} points)"
        rates = (
            f"shear rates of the data: {np.min(self.data['shear_rate']):.4g} … "
            f"{np.max(self.data['shear_rate']):.4g} 1/s"
        )
        return "\n".join([head, self.result.summary(), rates])


def fit(
    shear_rate: Float[ArrayLike, " n"],
    viscosity: Float[ArrayLike, " n"],
    *,
    model: str = "cross",
    sigma: Float[ArrayLike, " n"] | None = None,
    residuals: str = "log",
    initial: dict | None = None,
    confidence_level: float = 0.95,
    profile: bool | Sequence[str] = "auto",
    throw: bool = False,
) -> RotationalFit:
    """Fit an ink model to a measured viscosity curve.

    Args:
        shear_rate: γ̇_i [1/s], > 0.
        viscosity: η_i [Pa s], > 0.
        model: ``"cross"`` (η0, K, α), ``"carreau-yasuda"`` (η0, K, a1, a2), ``"power-law"`` (m, n),
            ``"newtonian"`` (η); η∞ = 0; the yield-stress models ``"herschel-bulkley"`` (tau_y, m, n),
            ``"bingham"`` (tau_y, eta_p), ``"casson"`` (tau_y, eta_c).
        sigma: standard deviation of each η_i [Pa s]; then the residuals are weighted and the uncertainties
            absolute (χ² statistics). Without it the error scale is estimated from the scatter.
        residuals: ``"log"`` (default; relative errors) or ``"absolute"``.
        initial: starting values (default: :func:`initial_guess`; a partial dict replaces only its entries).
        confidence_level: of the reported intervals.
        profile: profile-likelihood intervals: ``"auto"`` (for poorly identified parameters), True, False, or
            names.
        throw: raise (``equinox.error_if``) when the fit's ``result.result`` is not ``RESULTS.successful``
            (the optimiser ran out of steps or met non-finite values, or the data do not identify the
            parameters); by default that is reported by ``result.result``/``converged`` and the warnings.

    Returns:
        :class:`RotationalFit` with params, stderr, covariance, correlation, confidence intervals, residuals,
        AIC/AICc/BIC, warnings, ``ink`` and ``predict``. Needs float64 (``jax_enable_x64``).
    """
    key = _model_key(model)
    if residuals not in ("log", "absolute"):
        raise ValueError(f"{_OWNER}: 'residuals' must be 'log' or 'absolute', got {residuals!r}")
    data = _prepare(shear_rate, viscosity, sigma)
    parameters = MODELS[key]
    n_points, n_par = data["shear_rate"].size, len(parameters)
    if n_points <= n_par:
        raise ValueError(
            f"{_OWNER}: model {key!r} has {n_par} parameters but only {n_points} data points were given; need "
            f"at least {n_par + 1}"
        )
    start = initial_guess(key, data["shear_rate"], data["viscosity"])
    start.update(initial or {})
    unknown = sorted(set(start) - {p.name for p in parameters})
    if unknown:
        raise ValueError(f"{_OWNER}: unknown initial parameter(s) {unknown} for model {key!r}")
    reference = yield_reference(data["shear_rate"], data["viscosity"])
    if "tau_y" in start:
        if not 0.0 < start["tau_y"] < reference:
            raise ValueError(
                f"{_OWNER}: initial tau_y = {start['tau_y']!r} Pa must lie in (0, {reference:.6g}) Pa (above 0 and "
                f"below {_yield_stress.ROTATIONAL_MARGIN:g} × the lowest measured stress)"
            )
        start["tau_y"] /= reference  # the fitted fraction
    weighted = "sigma" in data
    arrays = {k: jnp.asarray(v) for k, v in data.items()}
    arrays["yield_reference"] = jnp.asarray(reference)
    # O(1) absolute residuals for the optimiser's tolerances (a constant factor does not change the fit)
    arrays["scale"] = jnp.asarray(1.0 if weighted else float(np.exp(np.mean(np.log(data["viscosity"])))))
    result = least_squares(
        _residual_function(key, residuals, weighted),
        MODELS[key],
        start,
        arrays,
        absolute_sigma=weighted,
        confidence_level=confidence_level,
        profile=profile,
        extra_warnings=_region_warnings(key, data["shear_rate"]),
        throw=throw,
    )
    if "tau_y" in result.params:
        result = _yield_stress.rescale(result, "tau_y", reference)
        lowest = reference / _yield_stress.ROTATIONAL_MARGIN
        found = _yield_stress.identifiability_warnings(result, lowest, "shear stress", key)
        result = dataclasses.replace(result, warnings=result.warnings + tuple(found))
    return RotationalFit(key, make_ink(key, result.params), result, data, residuals)
