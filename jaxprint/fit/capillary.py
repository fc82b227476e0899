"""Capillary rheometry on the printer: ink parameters from pressure–flow data (pub1 §3, ``pipe.md`` §4.5).

The lab extrudes the ink through a known needle at several pressures and weighs what comes out. Each point
(Δp_i, Q_i) on a needle (R_i, L_i) is modelled by the exact pipe solver, Q_model = Q(G_i; θ) with
G_i = −Δp_i/(L_i + e R_i) (e: optional Bagley end correction, identifiable with two or more lengths), and the
ink parameters θ are fitted by Levenberg–Marquardt with the Jacobian from autodiff through the solver.

Residuals. ``residuals="log"`` (default) fits ln Q_model − ln Q_i: flow rates span decades over the pressure
range (a doubling of the pressure gave a ~10-fold increase in pub1) and weighing errors are roughly
multiplicative, so every point gets the same relative weight. ``"absolute"`` (the thesis's choice) fits
Q_model − Q_i, which lets the few high-pressure points dominate: with 5 % multiplicative noise the zero-shear
viscosity and corner rate then drift badly because those points only constrain m = η0 K^−α and α
(``pipe.md`` §4.5: absolute (37, 2.4, 0.75) vs log (6.99, 26.2, 0.776) for truth (6.8, 27.9, 0.78)).

Yield-stress inks (Herschel–Bulkley σ_y, m, n; Bingham σ_y, η_p; Casson σ_y, η_c). Below the yield stress an
ink does not flow (Q = 0, ln Q = −∞). Every measured point flows, so σ_y is fitted as the fraction
φ = σ_y/σ_w,min ∈ (0, 1) of the lowest wall shear stress of the data (logit; ``_yield_stress``): no iterate
predicts Q = 0 at a data point, the log residuals stay finite, and φ → 0 reaches σ_y = 0 continuously. The
residuals stay on the flow-rate side, so yield-stress fits rank against Cross/Carreau–Yasuda by AICc. A yield
stress far below the lowest wall stress (or with an interval reaching 0) is reported as not identifiable. The
Bagley correction is not offered with these models (the wall stresses, and so the bound, would depend on e).

Also here: the model-free Rabinowitsch–Mooney evaluation of the same data (:func:`rabinowitsch`) and the
ranking of several models by information criteria (:func:`compare`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike, Float

from .. import pipe, rheology
from .._numerics import check_value
from . import _yield_stress
from ._least_squares import FitResult, FitResultView, Parameter, least_squares, normal_quantile, t_quantile

__all__ = [
    "CapillaryData",
    "CapillaryFit",
    "MODELS",
    "fit",
    "compare",
    "rabinowitsch",
    "initial_guess",
    "check_fluid_data",
    "yield_reference",
    "unconstrained",
]

#: fitted parameters per model name (η∞ = 0 for Cross and Carreau–Yasuda, as in pub1's 3-parameter forms)
MODELS: dict[str, tuple[Parameter, ...]] = {
    "newtonian": (Parameter("eta"),),
    "power-law": (Parameter("m"), Parameter("n", "logit", 0.0, 1.5)),
    "cross": (Parameter("eta0"), Parameter("K"), Parameter("alpha", "logit", 0.0, 1.0)),
    "carreau-yasuda": (
        Parameter("eta0"),
        Parameter("K"),
        Parameter("a1", "logit", 0.05, 10.0),
        Parameter("a2", "logit", 0.0, 1.0),
    ),
    # tau_y is fitted as the fraction σ_y/σ_ref ∈ (0, 1) of a reference stress of the data (``_yield_stress``);
    # the fits report it in Pa
    **_yield_stress.YIELD_STRESS_MODELS,
}
MODEL_ALIASES = {
    "cy": "carreau-yasuda",
    "powerlaw": "power-law",
    "power_law": "power-law",
    "hb": "herschel-bulkley",
    "herschel_bulkley": "herschel-bulkley",
    "herschelbulkley": "herschel-bulkley",
}
BAGLEY = Parameter("bagley_e", "logit", 0.0, 200.0)


class CapillaryData(dict):
    """Arrays of one capillary experiment (SI): pressure_drop [Pa], flow_rate [m³/s], radius [m], length [m],
    and optionally sigma (the standard deviation of each flow rate [m³/s])."""


def _model_key(model: str) -> str:
    key = MODEL_ALIASES.get(model.strip().lower(), model.strip().lower())
    if key not in MODELS:
        raise ValueError(f"fit.capillary: unknown model {model!r}; valid models: {', '.join(MODELS)}")
    return key


def make_ink(model: str, params: dict) -> rheology.AbstractInk:
    """The rheology model of a fit (η∞ = 0 for Cross and Carreau–Yasuda; tau_y in Pa)."""
    key = _model_key(model)
    if key == "herschel-bulkley":
        return rheology.HerschelBulkley(tau_y=params["tau_y"], m=params["m"], n=params["n"])
    if key == "bingham":
        return rheology.Bingham(tau_y=params["tau_y"], eta_p=params["eta_p"])
    if key == "casson":
        return rheology.Casson(tau_y=params["tau_y"], eta_c=params["eta_c"])
    if key == "newtonian":
        return rheology.Newtonian(eta=params["eta"])
    if key == "power-law":
        return rheology.PowerLaw(m=params["m"], n=params["n"])
    if key == "cross":
        return rheology.Cross(eta0=params["eta0"], K=params["K"], alpha=params["alpha"])
    return rheology.CarreauYasuda(
        eta0=params["eta0"], eta_inf=0.0, K=params["K"], a1=params["a1"], a2=params["a2"]
    )


def _traced_ink(key: str, p: dict):
    """Like ``make_ink`` but for traced parameters (no construction checks, which skip tracers anyway)."""
    return make_ink(key, p)


def yield_reference(data) -> float:
    """σ_ref [Pa] of the fitted yield-stress fraction: the lowest wall shear stress Δp R/(2L) of the data."""
    return float(
        np.min(
            np.asarray(data["pressure_drop"]) * np.asarray(data["radius"]) / (2 * np.asarray(data["length"]))
        )
    )


def _predict_flow_rate(key, params, pressure_drop, radius, length, bagley, reference=1.0):
    """Q [m³/s] of each point; ``params["tau_y"]`` (if any) is the fraction of ``reference`` [Pa]."""
    if "tau_y" in params:
        params = dict(params, tau_y=params["tau_y"] * reference)
    ink = _traced_ink(key, params)
    gradient = -pressure_drop / (length + bagley * radius)

    def one(g, a):
        return pipe.solve(ink, a, pressure_gradient=g, throw=False).flow_rate

    return jax.vmap(one)(gradient, radius)


def _prepare(pressure_drop, flow_rate, mass_flow_rate, density, radius, length, sigma) -> CapillaryData:
    owner = "fit.capillary"
    if (flow_rate is None) == (mass_flow_rate is None):
        raise ValueError(
            f"{owner}: give exactly one of 'flow_rate' [m^3/s] or 'mass_flow_rate' [kg/s] (+ 'density')"
        )
    dp = np.atleast_1d(np.asarray(pressure_drop, dtype=float))
    if mass_flow_rate is not None:
        if density is None:
            raise ValueError(f"{owner}: 'mass_flow_rate' needs 'density' [kg/m^3]")
        check_value(owner, "density", density, low=0.0, low_open=True, unit="kg/m^3")
        mass = np.atleast_1d(np.asarray(mass_flow_rate, dtype=float))
        check_value(owner, "mass_flow_rate", mass, low=0.0, low_open=True, unit="kg/s")
        q = mass / float(density)
        if sigma is not None:
            sigma = np.asarray(sigma, dtype=float) / float(density)
    else:
        q = np.atleast_1d(np.asarray(flow_rate, dtype=float))
    if dp.ndim != 1 or q.shape != dp.shape:
        raise ValueError(
            f"{owner}: 'pressure_drop' and the flow rates must be 1-D arrays of equal length, got {dp.shape} "
            f"and {q.shape}"
        )
    check_value(owner, "pressure_drop", dp, low=0.0, low_open=True, unit="Pa")
    check_value(owner, "flow_rate", q, low=0.0, low_open=True, unit="m^3/s")
    radius = np.broadcast_to(np.asarray(radius, dtype=float), dp.shape).copy()
    length = np.broadcast_to(np.asarray(length, dtype=float), dp.shape).copy()
    check_value(owner, "radius", radius, low=0.0, low_open=True, unit="m")
    check_value(owner, "length", length, low=0.0, low_open=True, unit="m")
    data = CapillaryData(pressure_drop=dp, flow_rate=q, radius=radius, length=length)
    if sigma is not None:
        sigma = np.broadcast_to(np.asarray(sigma, dtype=float), dp.shape).copy()
        check_value(owner, "sigma", sigma, low=0.0, low_open=True, unit="m^3/s")
        data["sigma"] = sigma
    return data


#: a fall of ln Q between two rising pressures on one needle larger than this (a factor 2) is not noise: with
#: 30 % scatter 0.5 % of the data sets of the bundled design show one, with 10 % none (without ``sigma``; with
#: it, 3 combined standard deviations of ln Q)
FALL_TOLERANCE = math.log(2.0)


def check_fluid_data(data: CapillaryData, n_parameters: int = 0, flow_column: str = "flow_rate", owner=None):
    """Refuse data that no fluid can produce, before any fitting (raises ``ValueError`` naming rows and columns).

    * all rows identical (the same measurement repeated: a copy-paste or export error);
    * on one needle, the flow rate falling as the pressure rises: between two consecutive distinct pressures by
      more than a factor 2 (``FALL_TOLERANCE`` in ln Q; 3 combined standard deviations of ln Q with
      ``sigma``), or from the lowest to the highest pressure at all — the flow rate of any fluid grows with the
      pressure drop;
    * fewer distinct (pressure, needle) conditions than the model has parameters (``n_parameters``): repeated
      pressures add scatter, not information about the shape of the flow curve.

    Rows are counted from 1 in the order given (the data rows of a CSV file). ``flow_column`` names the flow
    column in the messages (``"mass_flow_rate"`` for data given as mass flow; then ``data["density"]`` holds
    the density to report the values as given).
    """
    owner = owner or "fit.capillary"
    dp, q, a, l = (
        np.asarray(data[k], dtype=float) for k in ("pressure_drop", "flow_rate", "radius", "length")
    )
    n = dp.size
    density = float(data.get("density", 1.0)) if flow_column == "mass_flow_rate" else 1.0
    unit = "kg/s" if flow_column == "mass_flow_rate" else "m^3/s"

    def shown(i):
        return f"pressure_drop = {dp[i]:.6g} Pa, {flow_column} = {q[i] * density:.6g} {unit}"

    if n >= 2 and all(np.all(x == x[0]) for x in (dp, q, a, l)):
        raise ValueError(
            f"{owner}: all {n} rows are identical ({shown(0)}): one measurement repeated cannot determine a flow "
            "curve; give the flow rates measured at different pressures"
        )
    sigma = data.get("sigma")
    relative = None if sigma is None else np.asarray(sigma, dtype=float) / q
    needles = sorted({(float(ai), float(li)) for ai, li in zip(a, l, strict=True)})
    for ai, li in needles:
        rows = np.flatnonzero((a == ai) & (l == li))
        where = "" if len(needles) == 1 else f" on the needle R = {ai:g} m, L = {li:g} m"
        pressures = np.unique(dp[rows])
        if pressures.size < 2:
            continue
        # per distinct pressure: the first row, the mean ln Q and the variance of that mean
        first = [int(rows[np.flatnonzero(dp[rows] == p)[0]]) for p in pressures]
        log_q = np.array([np.mean(np.log(q[rows[dp[rows] == p]])) for p in pressures])
        variance = (
            None
            if relative is None
            else np.array(
                [np.mean(relative[rows[dp[rows] == p]] ** 2) / np.sum(dp[rows] == p) for p in pressures]
            )
        )
        for k in range(pressures.size - 1):
            allowed = FALL_TOLERANCE if variance is None else 3.0 * math.sqrt(variance[k] + variance[k + 1])
            if log_q[k + 1] < log_q[k] - allowed:
                i, j = first[k], first[k + 1]
                raise ValueError(
                    f"{owner}: the flow rate falls as the pressure rises{where}: row {i + 1} ({shown(i)}) and row "
                    f"{j + 1} ({shown(j)}); the flow rate of a fluid grows with the pressure drop — check the "
                    f"columns 'pressure_drop' and '{flow_column}' (swapped, or from different rows?)"
                )
        if log_q[-1] <= log_q[0]:
            i, j = first[0], first[-1]
            raise ValueError(
                f"{owner}: the flow rate does not rise with the pressure{where}: row {i + 1} ({shown(i)}) has the "
                f"lowest and row {j + 1} ({shown(j)}) the highest pressure; the flow rate of a fluid grows with "
                f"the pressure drop — check the columns 'pressure_drop' and '{flow_column}'"
            )
    conditions = {(float(x), float(y), float(z)) for x, y, z in zip(dp, a, l, strict=True)}
    if n_parameters and len(conditions) < n_parameters:
        raise ValueError(
            f"{owner}: the {n} rows hold only {len(conditions)} different pressure drop(s) (column "
            f"'pressure_drop', needles included), fewer than the model's {n_parameters} parameters: repeated "
            f"pressures cannot determine the shape of the flow curve; measure at {n_parameters} or more pressures"
        )


def initial_guess(model: str, data: CapillaryData) -> dict:
    """Automatic starting values from the data alone (no user input needed).

    A power-law fit of the Rabinowitsch variables, ln σ_w against ln γ̇_app = ln(4Q/πR³) over the upper half of
    the wall stresses, gives n and m (γ̇_w = γ̇_app (3n+1)/4n); the largest apparent Newtonian viscosity
    σ_w/γ̇_app of the lowest-stress points bounds η0 from below; K follows from m = η0 K^−α (thesis (2.10)).
    Yield-stress models (tau_y in Pa): the flow curve σ_w(γ̇_w) is extrapolated to zero shear rate — for each
    candidate σ_y (1 … 90 % of the lowest wall stress) the other parameters follow in closed form, and the
    candidate with the smallest error in ln σ_w wins (``_yield_stress.starting_values``).
    """
    key = _model_key(model)
    dp, q, a, l = (np.asarray(data[k]) for k in ("pressure_drop", "flow_rate", "radius", "length"))
    tau = dp * a / (2 * l)
    rate_app = 4 * q / (np.pi * a**3)
    order = np.argsort(tau)
    upper = order[len(order) // 2 :] if len(order) >= 4 else order
    if len(upper) >= 2 and np.ptp(np.log(rate_app[upper])) > 0:
        n = float(np.polyfit(np.log(rate_app[upper]), np.log(tau[upper]), 1)[0])
    else:
        n = 1.0
    n = float(np.clip(n, 0.05, 1.0))
    rate_w = rate_app * (3 * n + 1) / (4 * n)
    m = float(np.exp(np.median(np.log(tau[upper]) - n * np.log(rate_w[upper]))))
    eta_app = tau / rate_app
    eta_low = float(np.max(eta_app))
    if key in _yield_stress.YIELD_STRESS_MODELS:
        return _yield_stress.starting_values(key, tau, rate_w, yield_reference(data))
    if key == "newtonian":
        return {"eta": float(np.exp(np.median(np.log(eta_app))))}
    if key == "power-law":
        return {"m": m, "n": min(n, 1.4)}
    exponent = float(np.clip(1.0 - n, 0.05, 0.95))
    eta0 = 2.0 * eta_low
    K = float((eta0 / m) ** (1.0 / exponent))
    if key == "cross":
        return {"eta0": eta0, "K": K, "alpha": exponent}
    return {"eta0": eta0, "K": K, "a1": 1.0, "a2": exponent}


@dataclasses.dataclass(frozen=True)
class CapillaryFit(FitResultView):
    """A fitted ink from capillary data.

    Attributes:
        model: model name; ink: the fitted ``rheology`` model (ready for ``pipe.solve``).
        result: the statistical :class:`FitResult` (params, stderr, covariance, correlation, intervals,
            residuals, aic/aicc/bic, warnings); its main fields are also properties here.
        data: the data that were fitted (SI); residuals: "log" or "absolute".
        wall_shear_rate: γ̇_w of each data point under the fitted ink [1/s].
    """

    model: str
    ink: rheology.AbstractInk
    result: FitResult
    data: CapillaryData
    residuals_kind: str
    wall_shear_rate: np.ndarray

    def predict(self, pressure_drop, radius=None, length=None, band: float | None = 0.95):
        """Q [m³/s] at pressure drops Δp [Pa] (default needle: the first data point's), with the lower and
        upper limits of a ``band`` confidence band of the fitted curve (delta method in the unconstrained
        parameters, Student t) — or ``None`` limits when ``band`` is None."""
        dp = np.atleast_1d(np.asarray(pressure_drop, dtype=float))
        a = np.broadcast_to(float(self.data["radius"][0]) if radius is None else radius, dp.shape).astype(
            float
        )
        l = np.broadcast_to(float(self.data["length"][0]) if length is None else length, dp.shape).astype(
            float
        )
        key = _model_key(self.model)
        parameters = MODELS[key] + ((BAGLEY,) if "bagley_e" in self.params else ())
        reference = yield_reference(self.data) if "tau_y" in self.params else 1.0
        z, dtheta = unconstrained(parameters, self.params, reference)
        log_value, jac = _prediction_compiled(key, parameters)(
            jnp.asarray(z), jnp.asarray(dp), jnp.asarray(a), jnp.asarray(l), reference
        )
        # a yield-stress ink does not flow below its yield stress: Q = 0 there (and a band of zero width)
        flowing = np.isfinite(np.asarray(log_value))
        value = np.where(flowing, np.exp(np.where(flowing, np.asarray(log_value), 0.0)), 0.0)
        if band is None:
            return value, None, None
        jac = np.where(flowing[:, None], np.asarray(jac), 0.0)
        cov_z = self.result.covariance / np.outer(dtheta, dtheta)
        sd = np.sqrt(np.clip(np.einsum("ij,jk,ik->i", jac, cov_z, jac), 0.0, None))
        if "sigma" in self.data:  # known uncertainties (absolute_sigma): normal quantile, as in the fit
            t = normal_quantile(0.5 + band / 2)
        else:
            t = t_quantile(0.5 + band / 2, max(self.result.dof, 1))
        return value, value * np.exp(-t * sd), value * np.exp(t * sd)

    def summary(self) -> str:
        head = f"model: {self.model} ({self.residuals_kind} residuals, {self.result.n_points} points)"
        rates = f"wall shear rates of the data: {np.min(self.wall_shear_rate):.4g} … {np.max(self.wall_shear_rate):.4g} 1/s"
        return "\n".join([head, self.result.summary(), rates])


@functools.lru_cache(maxsize=64)
def _prediction_compiled(key: str, parameters: tuple):
    """Jitted (ln Q, d ln Q/dz) of a fitted model at given pressures and needles (compiled once per model)."""

    def log_q(z, dp, a, l, reference):
        theta = {p.name: p.to_physical(z[i]) for i, p in enumerate(parameters)}
        e = theta.pop("bagley_e", 0.0)
        return jnp.log(_predict_flow_rate(key, theta, dp, a, l, e, reference))

    return jax.jit(lambda z, dp, a, l, s: (log_q(z, dp, a, l, s), jax.jacfwd(log_q)(z, dp, a, l, s)))


def unconstrained(parameters, params: dict, reference: float = 1.0):
    """(z, dθ/dz) of fitted ``params`` (tau_y in Pa, the fraction of ``reference`` [Pa] inside the fit)."""
    z, dtheta = [], []
    for p in parameters:
        factor = reference if p.name == "tau_y" else 1.0
        z.append(p.to_unconstrained(params[p.name] / factor))
        dtheta.append(p.derivative(z[-1]) * factor)
    return np.asarray(z), np.asarray(dtheta)


@functools.lru_cache(maxsize=64)
def _residual_function(key: str, kind: str, weighted: bool):
    """The residual r(θ, data) of one model and residual kind (cached: a stable function compiles once)."""

    def residual_fn(theta, d):
        theta = dict(theta)
        e = theta.pop("bagley_e", 0.0)
        model_q = _predict_flow_rate(
            key, theta, d["pressure_drop"], d["radius"], d["length"], e, d.get("yield_reference", 1.0)
        )  # yield_reference [Pa]: only the yield-stress models read it (tau_y = fraction * reference)
        if kind == "log":
            r = jnp.log(model_q) - jnp.log(d["flow_rate"])
            return r / (d["sigma"] / d["flow_rate"]) if weighted else r
        r = model_q - d["flow_rate"]
        return r / d["sigma"] if weighted else r / d["scale"]

    return residual_fn


def _identifiability_warnings(key, params: dict, rate) -> list[str]:
    """The design-failure warnings of a Cross/Carreau–Yasuda fit from the wall shear rates ``rate`` of the data
    under the fitted ink."""
    if key not in ("cross", "carreau-yasuda"):
        return []
    corner = 1.0 / params["K"]
    found = []
    if np.min(rate) > 10 * corner:
        found.append(
            f"all wall shear rates ({np.min(rate):.3g}…{np.max(rate):.3g} 1/s) lie more than 10× above the "
            f"corner shear rate 1/K = {corner:.3g} 1/s, in the power-law region: η0 and K trade off there "
            "and only m = η0·K^(−exponent) and the exponent are determined; add low-pressure points or "
            "rotational-rheometer data"
        )
    if np.max(rate) < 0.1 * corner:
        found.append(
            f"all wall shear rates lie below 0.1/K = {0.1 * corner:.3g} 1/s, on the zero-shear plateau: only η0 "
            "is determined; add high-pressure points"
        )
    return found


def _wall_rates(ink, data, bagley):
    gradient = -data["pressure_drop"] / (data["length"] + bagley * data["radius"])
    return np.asarray(_wall_rates_compiled(ink, jnp.asarray(gradient), jnp.asarray(data["radius"])))


@jax.jit
def _wall_rates_compiled(ink, gradient, radius):
    return jax.vmap(lambda g, a: pipe.solve(ink, a, pressure_gradient=g, throw=False).wall_shear_rate)(
        gradient, radius
    )


def fit(
    pressure_drop: Float[ArrayLike, " n"],
    flow_rate: Float[ArrayLike, " n"] | None = None,
    *,
    radius: float,
    length: float,
    mass_flow_rate: Float[ArrayLike, " n"] | None = None,
    density: float | None = None,
    sigma: Float[ArrayLike, " n"] | None = None,
    model: str = "cross",
    residuals: str = "log",
    entrance_correction: bool = False,
    initial: dict | None = None,
    confidence_level: float = 0.95,
    profile: bool | Sequence[str] = "auto",
    throw: bool = False,
) -> CapillaryFit:
    """Fit an ink model to capillary data measured on the printer.

    Args:
        pressure_drop: Δp_i across the needle [Pa] (the cartridge loss neglected, pub1 §3).
        flow_rate: Q_i [m³/s]; or ``mass_flow_rate`` ṁ_i [kg/s] with ``density`` ρ [kg/m³].
        radius, length: needle inner radius R and length L [m]: scalars, or arrays (one per point) to fit
            several needles at once.
        sigma: standard deviation of each Q_i [m³/s] (or of ṁ_i with mass flow); then residuals are weighted
            and the uncertainties are absolute (χ² statistics). Without it the error scale is estimated.
        model: ``"cross"`` (η0, K, α), ``"carreau-yasuda"`` (η0, K, a1, a2), ``"power-law"`` (m, n),
            ``"newtonian"`` (η); η∞ = 0; the yield-stress models ``"herschel-bulkley"`` (tau_y, m, n),
            ``"bingham"`` (tau_y, eta_p), ``"casson"`` (tau_y, eta_c), with 0 < tau_y < the lowest wall stress.
        residuals: ``"log"`` (default; relative errors, see module docs) or ``"absolute"``.
        entrance_correction: also fit a Bagley end correction e (G = −Δp/(L + eR)); needs two or more lengths;
            not with the yield-stress models.
        initial: starting values (default: :func:`initial_guess`; a partial dict replaces only its entries).
        profile: profile-likelihood intervals: ``"auto"`` (for poorly identified parameters), True, False, or
            names.
        throw: raise (``equinox.error_if``) when the fit's ``result.result`` is not ``RESULTS.successful``
            (the optimiser ran out of steps or met non-finite values, or the data do not identify the
            parameters); by default that is reported by ``result.result``/``converged`` and the warnings.

    Returns:
        :class:`CapillaryFit` with params, stderr, covariance, correlation, confidence intervals, residuals,
        AIC/BIC, warnings, and ``ink`` ready for ``pipe.solve``.
    """
    key = _model_key(model)
    if residuals not in ("log", "absolute"):
        raise ValueError(f"fit.capillary: 'residuals' must be 'log' or 'absolute', got {residuals!r}")
    data = _prepare(pressure_drop, flow_rate, mass_flow_rate, density, radius, length, sigma)
    parameters = MODELS[key]
    if entrance_correction:
        if len(np.unique(np.round(data["length"] / np.max(data["length"]), 9))) < 2:
            raise ValueError(
                "fit.capillary: 'entrance_correction' needs needles of at least two different lengths (Bagley); "
                f"got the single length {float(data['length'][0]):g} m"
            )
        if key in _yield_stress.YIELD_STRESS_MODELS:
            raise ValueError(
                f"fit.capillary: 'entrance_correction' is not available for the yield-stress model {key!r} (the "
                "bound tau_y < lowest wall stress would depend on the fitted correction); fit without it"
            )
        parameters = parameters + (BAGLEY,)
    n_points, n_par = data["pressure_drop"].size, len(parameters)
    if n_points <= n_par:
        raise ValueError(
            f"fit.capillary: model {key!r} has {n_par} parameters but only {n_points} data points were given; "
            f"need at least {n_par + 1} (more pressures)"
        )
    checked = CapillaryData(data, density=density) if mass_flow_rate is not None else data
    check_fluid_data(checked, n_par, "mass_flow_rate" if mass_flow_rate is not None else "flow_rate")
    start = initial_guess(key, data)  # a partial ``initial`` overrides only the values it gives
    start.update(initial or {})
    if entrance_correction:
        start.setdefault("bagley_e", 1.0)
    unknown = sorted(set(start) - {p.name for p in parameters})
    if unknown:
        raise ValueError(f"fit.capillary: unknown initial parameter(s) {unknown} for model {key!r}")
    reference = yield_reference(data)
    if "tau_y" in start:
        if not 0.0 < start["tau_y"] < reference:
            raise ValueError(
                f"fit.capillary: initial tau_y = {start['tau_y']!r} Pa must lie in (0, {reference:.6g}) Pa: above 0 "
                "and below the lowest wall shear stress of the data (where every point still flows)"
            )
        start["tau_y"] /= reference  # the fitted fraction
    weighted = "sigma" in data
    arrays = dict(data)  # NumPy arrays: the compiled fit takes them as they are
    # O(1) absolute residuals for the optimiser's tolerances (a constant factor does not change the fit)
    arrays["scale"] = np.asarray(1.0 if weighted else float(np.exp(np.mean(np.log(data["flow_rate"])))))
    arrays["yield_reference"] = np.asarray(reference)
    result = least_squares(
        _residual_function(key, residuals, weighted),
        parameters,
        start,
        arrays,
        absolute_sigma=weighted,
        confidence_level=confidence_level,
        profile=profile,
        throw=throw,
    )
    if "tau_y" in result.params:
        result = _yield_stress.rescale(result, "tau_y", reference)
    ink_params = {k: v for k, v in result.params.items() if k != "bagley_e"}
    ink = make_ink(key, ink_params)
    rates = _wall_rates(ink, data, result.params.get("bagley_e", 0.0))
    # the design warnings come last, after least_squares's own (they need the wall rates, computed once here)
    found = _identifiability_warnings(key, result.params, rates)
    if "tau_y" in result.params:
        found += _yield_stress.identifiability_warnings(result, reference, "wall shear stress", key)
    if found:
        result = dataclasses.replace(result, warnings=result.warnings + tuple(found))
    return CapillaryFit(key, ink, result, data, residuals, rates)


def compare(
    pressure_drop: Float[ArrayLike, " n"],
    flow_rate: Float[ArrayLike, " n"] | None = None,
    *,
    models: Sequence[str] = ("newtonian", "power-law", "cross", "carreau-yasuda"),
    criterion: str = "aicc",
    **options,
) -> tuple[list[CapillaryFit], str]:
    """Fit several models to the same data and rank them by ``criterion`` ("aicc", "aic" or "bic").

    Returns (fits sorted best first, a one-paragraph recommendation). Models with more parameters than the data
    can determine are skipped. A difference below 2 in the criterion is called indistinguishable; then the
    simpler model is recommended.
    """
    if criterion not in ("aicc", "aic", "bic"):
        raise ValueError(
            f"fit.capillary.compare: 'criterion' must be 'aicc', 'aic' or 'bic', got {criterion!r}"
        )
    fits, skipped, no_bagley = [], [], []
    dp = np.atleast_1d(np.asarray(pressure_drop, dtype=float))
    n_points = dp.size
    # distinct (pressure, needle) conditions: a model with more parameters than these is skipped, not refused
    needle = [
        np.broadcast_to(np.asarray(options.get(k, 0.0), dtype=float), dp.shape) for k in ("radius", "length")
    ]
    n_conditions = len(set(zip(dp.tolist(), needle[0].tolist(), needle[1].tolist(), strict=True)))
    for model in models:
        key = _model_key(model)
        n_par = len(MODELS[key]) + (1 if options.get("entrance_correction") else 0)
        if n_par >= n_points or (n_par > n_conditions and n_conditions > 1):
            skipped.append(key)
            continue
        if options.get("entrance_correction") and key in _yield_stress.YIELD_STRESS_MODELS:
            no_bagley.append(key)
            continue
        fits.append(fit(pressure_drop, flow_rate, model=key, **options))
    if not fits:
        raise ValueError(
            f"fit.capillary.compare: too few data points ({n_points}) for any of the models {list(models)}"
        )
    score = {f.model: getattr(f.result, criterion) for f in fits}
    fits.sort(key=lambda f: score[f.model])
    best = fits[0]
    close = [f for f in fits[1:] if score[f.model] - score[best.model] < 2.0]
    simpler = [f for f in close if len(f.params) < len(best.params)]
    choice = min(simpler, key=lambda f: len(f.params)) if simpler else best
    text = (
        f"{choice.model} is recommended ({criterion.upper()} {score[choice.model]:.2f}"
        + (
            f"; {best.model} scores {score[best.model]:.2f} but is not distinguishable (Δ < 2) and has more "
            "parameters"
            if choice is not best
            else ""
        )
        + ")."
    )
    if choice.warnings:
        text += " Note: " + "; ".join(choice.warnings) + "."
    if skipped:
        text += f" Skipped (too few points): {', '.join(skipped)}."
    if no_bagley:
        text += f" Skipped (no entrance correction for yield-stress models): {', '.join(no_bagley)}."
    return fits, text


def rabinowitsch(
    pressure_drop: Float[ArrayLike, " n"], flow_rate: Float[ArrayLike, " n"], *, radius: float, length: float
) -> dict:
    """Model-free Rabinowitsch–Mooney evaluation of capillary data, per needle.

    σ_w = Δp R/(2L), γ̇_app = 4Q/(πR³), b = d ln Q/d ln σ_w (second-order finite differences of the data sorted
    by σ_w), γ̇_w = γ̇_app (3 + b)/4 (the true wall shear rate), η = σ_w/γ̇_w: the measured viscosity curve
    without any model. Returns SI arrays (keys ``wall_shear_stress``, ``apparent_shear_rate``, ``slope``,
    ``wall_shear_rate``, ``viscosity``, ``radius``, ``length``), sorted by needle and stress. Needs at least 3
    points per needle; noisy data give a noisy slope (fit a model for a smooth curve).
    """
    data = _prepare(pressure_drop, flow_rate, None, None, radius, length, None)
    check_fluid_data(data, owner="fit.capillary.rabinowitsch")
    out = {
        k: []
        for k in (
            "wall_shear_stress",
            "apparent_shear_rate",
            "slope",
            "wall_shear_rate",
            "viscosity",
            "radius",
            "length",
        )
    }
    needles = sorted({(float(a), float(l)) for a, l in zip(data["radius"], data["length"], strict=True)})
    for a, l in needles:
        mask = (data["radius"] == a) & (data["length"] == l)
        if mask.sum() < 3:
            raise ValueError(
                f"fit.capillary.rabinowitsch: needle R = {a:g} m, L = {l:g} m has {int(mask.sum())} point(s); "
                "the slope d ln Q/d ln σ_w needs at least 3"
            )
        tau = data["pressure_drop"][mask] * a / (2 * l)
        q = data["flow_rate"][mask]
        order = np.argsort(tau)
        tau, q = tau[order], q[order]
        if np.any(np.diff(tau) <= 0):
            raise ValueError(
                "fit.capillary.rabinowitsch: repeated pressures on one needle; average them first"
            )
        slope = np.gradient(np.log(q), np.log(tau), edge_order=2)
        rate_app = 4 * q / (math.pi * a**3)
        rate_w = rate_app * (3 + slope) / 4
        for k, v in (
            ("wall_shear_stress", tau),
            ("apparent_shear_rate", rate_app),
            ("slope", slope),
            ("wall_shear_rate", rate_w),
            ("viscosity", tau / rate_w),
            ("radius", np.full_like(tau, a)),
            ("length", np.full_like(tau, l)),
        ):
            out[k].append(v)
    return {k: np.concatenate(v) for k, v in out.items()}
