"""Yield-stress inks in the ink fits (Herschel–Bulkley, Bingham, Casson): the scaled yield-stress parameter, the
starting values and the identifiability warning, shared by :mod:`.capillary` and :mod:`.rotational`.

The yield stress is fitted as a fraction of a reference stress of the data, σ_y = φ σ_ref with
φ = logit⁻¹(z) ∈ (0, 1):

* capillary: σ_ref = the lowest wall shear stress Δp R/(2L) of the data. Every point flows (Q > 0 is
  measured), so the true σ_y lies below it, and no iterate can predict Q = 0 (ln Q = −∞) at a data point:
  the residuals stay finite by construction, and the bound is physics, not a guess.
* rotational: σ_ref = ``ROTATIONAL_MARGIN`` × the lowest measured stress η_i γ̇_i (the model stress σ_y + …
  exceeds σ_y, but a noisy lowest point may fall below the true σ_y; the residuals are finite for any σ_y).

φ → 0 (z → −∞) reaches σ_y = 0 continuously, with dσ_y/dz → 0 there: data that cannot resolve σ_y leave z
drifting towards −∞ and the interval reaching 0, which the warning below reports. The scaling keeps the
compiled fit independent of the data (one compilation per model); :func:`rescale` maps the fitted fraction
back to σ_y in Pa (a linear map: values, standard errors, covariance and intervals scale by σ_ref;
correlations and relative errors are unchanged).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ._least_squares import FitResult, Parameter

__all__ = [
    "YIELD_STRESS_MODELS",
    "YIELD_FRACTION",
    "ROTATIONAL_MARGIN",
    "RESOLVED_FRACTION",
    "rescale",
    "fraction_parameter",
    "starting_values",
    "identifiability_warnings",
]

#: the fitted fraction φ = σ_y/σ_ref ∈ (0, 1) (the ``tau_y`` entry of the model tables)
YIELD_FRACTION = Parameter("tau_y", "logit", 0.0, 1.0)
#: the yield-stress models of the fit registry and their parameters (``n`` through its logarithm: n > 0)
YIELD_STRESS_MODELS: dict[str, tuple[Parameter, ...]] = {
    "herschel-bulkley": (YIELD_FRACTION, Parameter("m"), Parameter("n")),
    "bingham": (YIELD_FRACTION, Parameter("eta_p")),
    "casson": (YIELD_FRACTION, Parameter("eta_c")),
}
#: rotational data: σ_ref = this × the lowest measured stress (room for a noisy lowest point)
ROTATIONAL_MARGIN = 2.0
#: a yield stress below this fraction of the lowest measured stress changes the stress at that point by less
#: than 10 % (the few-% scatter of a flow curve hides it): reported as not identifiable
RESOLVED_FRACTION = 0.1
#: the candidate fractions φ of the starting-value search
_CANDIDATES = np.array([0.01, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9])


def fraction_parameter(parameters) -> int | None:
    """The index of ``tau_y`` in ``parameters`` (None when the model has no yield stress)."""
    names = [p.name for p in parameters]
    return names.index("tau_y") if "tau_y" in names else None


def rescale(result: FitResult, name: str, factor: float) -> FitResult:
    """``result`` with parameter ``name`` multiplied by ``factor`` > 0 (fitted fraction → Pa)."""
    i = result.names.index(name)
    scale = np.ones(len(result.names))
    scale[i] = factor

    def times(value):
        return None if value is None else value * factor

    params, stderr = dict(result.params), dict(result.stderr)
    params[name] *= factor
    stderr[name] *= factor
    intervals = dict(result.confidence_intervals)
    intervals[name] = tuple(times(v) for v in intervals[name])
    profiles = dict(result.profile_intervals)
    if name in profiles:
        profiles[name] = tuple(times(v) for v in profiles[name])
    return dataclasses.replace(
        result,
        params=params,
        stderr=stderr,
        covariance=np.asarray(result.covariance) * np.outer(scale, scale),
        confidence_intervals=intervals,
        profile_intervals=profiles,
    )


def starting_values(key: str, stress: np.ndarray, rate: np.ndarray, reference: float) -> dict:
    """Starting values (tau_y in Pa) of a yield-stress model from a flow curve σ_i(γ̇_i): for each candidate
    σ_y = φ × (lowest stress) the remaining parameters follow in closed form (a straight line of
    ln(σ − σ_y) against ln γ̇ for Herschel–Bulkley; the median of (σ − σ_y)/γ̇ for Bingham and of
    (√σ − √σ_y)²/γ̇ for Casson), and the candidate with the smallest squared error of ln σ wins. ``reference``
    is σ_ref of the fitted fraction; the start is kept inside (0, 0.95 σ_ref)."""
    stress, rate = np.asarray(stress, dtype=float), np.asarray(rate, dtype=float)
    lowest = float(np.min(stress))
    best, best_error = None, np.inf
    for phi in _CANDIDATES:
        tau_y = phi * lowest
        excess = np.maximum(stress - tau_y, 1e-12 * lowest)
        if key == "herschel-bulkley":
            slope = np.polyfit(np.log(rate), np.log(excess), 1)[0] if np.ptp(np.log(rate)) > 0 else 1.0
            n = float(np.clip(slope, 0.05, 1.5))
            m = float(np.exp(np.mean(np.log(excess) - n * np.log(rate))))
            model = tau_y + m * rate**n
            candidate = {"tau_y": tau_y, "m": m, "n": n}
        elif key == "bingham":
            eta_p = float(np.median(excess / rate))
            model = tau_y + eta_p * rate
            candidate = {"tau_y": tau_y, "eta_p": eta_p}
        elif key == "casson":
            eta_c = float(np.median((np.sqrt(stress) - np.sqrt(tau_y)) ** 2 / rate))
            eta_c = max(eta_c, 1e-12)
            model = (np.sqrt(tau_y) + np.sqrt(eta_c * rate)) ** 2
            candidate = {"tau_y": tau_y, "eta_c": eta_c}
        else:
            raise ValueError(f"fit: {key!r} is not a yield-stress model")
        error = float(np.sum((np.log(model) - np.log(stress)) ** 2))
        if error < best_error:
            best, best_error = candidate, error
    best["tau_y"] = float(np.clip(best["tau_y"], 1e-3 * reference, 0.95 * reference))
    return best


def identifiability_warnings(result: FitResult, lowest: float, what: str, model: str) -> list[str]:
    """The warning that the data do not determine σ_y: when it lies below ``RESOLVED_FRACTION`` of the lowest
    measured stress ``lowest`` [Pa] (``what`` names it), or when its confidence interval reaches 0: the lower
    end of the reported interval below 1 % of ``lowest``, or σ_y − 2 standard errors <= 0 (the delta-method
    interval in Pa, which the logit interval in z never shows as reaching 0)."""
    tau_y = result.params["tau_y"]
    low = result.confidence_intervals["tau_y"][0]
    se = result.stderr["tau_y"]
    level = f"{100 * result.confidence_level:g} %"
    # σ_y = 0: Herschel–Bulkley is a power law; Bingham and Casson (√σ = √(η_c γ̇)) are Newtonian
    disguise = "power law" if model == "herschel-bulkley" else "Newtonian fluid"
    found = []
    if tau_y < RESOLVED_FRACTION * lowest:
        found.append(
            f"tau_y = {tau_y:.3g} Pa lies below the lowest measured {what} {lowest:.3g} Pa (at "
            f"{100 * tau_y / lowest:.2g} % of it): the data cannot tell it from 0; the fit is a {disguise} in "
            "disguise — measure at stresses closer to the yield stress (lower pressures or shear rates)"
        )
    elif (low is not None and low < 0.01 * lowest) or not np.isfinite(se) or tau_y - 2.0 * se <= 0.0:
        found.append(
            f"the {level} interval of tau_y = {tau_y:.3g} Pa (standard error {se:.3g} Pa) reaches 0: the data "
            f"(lowest {what} {lowest:.3g} Pa) do not show a yield stress; the fit may be a {disguise} in "
            "disguise — measure at stresses closer to the yield stress"
        )
    return found
