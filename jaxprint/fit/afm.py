"""AFM fits: Young's modulus E and Mooney–Rivlin ratio w of a cell from a measured compression curve.

Model (pub2 §4.3, spec §9.5): for parallel-plate compression of a sphere of radius R the force is exactly
``F = E R² f_{w,ν}(δ)`` with δ = (2R − gap)/(2R). The dimensionless master curves f are simulated once
(:mod:`jaxprint._afm.master`, cached in ``jaxprint/data/afm_master_curves.npz``) and interpolated smoothly in
δ, w and ν, so a fit costs milliseconds while the full simulation (:func:`jaxprint.afm.compress`) stays the
reference. Fitted: E (log transform), w (logit over the table's w range, (0.25, 1) for the shipped one) unless
fixed, optionally ν (logit over the table's
ν range, when the table has several) and a contact-point offset δ0 (the model is evaluated at δ + δ0, i.e.
the contact happened 2R δ0 earlier than the data say). At fixed w (and ν, δ0) E is linear least squares,
``E = Σ F_i f_i / (R² Σ f_i²)`` (spec §9.5); a scan over the table's w nodes gives the start.

Residuals are absolute (``F_model − F``, divided by σ when given, else by the largest |F|: the noise of a
force sensor is additive) or ``"relative"`` (``ln F_model − ln F``). Uncertainties: :func:`jaxprint.fit._least_squares.least_squares`.

The Hertz comparison :func:`fit_hertz` uses the two-plate form F = (4/3)/(1 − ν²) E R² δ^(3/2) (spec §5.3).

Colloidal-probe curves (:func:`fit_indentation`) use the same machinery with master curves of the probe
geometry R_p/R simulated on the fly by :func:`jaxprint.afm.indent` on a coarser mesh.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Literal

import jax
import jax.numpy as jnp
import numpy as np

from .._afm import master as _afm_master
from .._numerics import check_value
from ._halfspace import (  # half-space indentation fits of real AFM curves (re-exported)
    IndentationFit,
    IndentationMapFit,
    IndentationQuality,
    fit_indentation_curve,
    fit_indentation_map,
)
from ._least_squares import FitResult, FitResultView, Parameter, least_squares

__all__ = [
    "AFMData",
    "AFMFit",
    "HertzFit",
    "fit",
    "fit_hertz",
    "fit_indentation",
    "scan_w",
    "master_curves",
    "indentation_master_curves",
    "master_force",
    # half-space indentation fits (jaxprint.fit._halfspace)
    "IndentationFit",
    "IndentationMapFit",
    "IndentationQuality",
    "fit_indentation_curve",
    "fit_indentation_map",
]


@functools.lru_cache(maxsize=4)
def _cached_table(path):
    return _afm_master.load(path)


def master_force(deformation, w, nu=0.48, curves=None) -> jax.Array:
    """F/(E R²) [-] of a plate-compressed Mooney–Rivlin cell at relative deformation δ = deformation (any
    shape), weight ``w`` and Poisson ratio ``nu`` (scalars), interpolated smoothly in the master curves
    ``curves`` (default: the cached table, :func:`master_curves`); 0 for δ <= 0. The model the fits use:
    F = E R² f_{w,ν}(δ)."""
    table = _afm_master.interpolant(master_curves() if curves is None else curves)
    return _afm_master.master_force(table, jnp.asarray(deformation), w, nu)


def master_curves(path=None) -> _afm_master.MasterCurves:
    """The compression master curves (default: the cached table shipped in ``jaxprint/data``)."""
    return _cached_table(None if path is None else str(path))


@dataclasses.dataclass(frozen=True)
class AFMData:
    """A measured curve in SI units: ``deformation`` δ [-] (compression) or indentation/R (probe), the
    ``force`` [N], optional ``sigma`` [N], the cell ``radius`` [m] and, for a probe, ``probe_radius`` [m]."""

    deformation: np.ndarray
    force: np.ndarray
    radius: float
    sigma: np.ndarray | None = None
    probe_radius: float | None = None
    description: str = ""

    def __post_init__(self):
        d = np.asarray(self.deformation, np.float64)
        f = np.asarray(self.force, np.float64)
        if d.ndim != 1 or d.shape != f.shape or d.size < 2:
            raise ValueError(
                f"AFMData: 'deformation' and 'force' must be 1-d arrays of the same length >= 2, got "
                f"{d.shape} and {f.shape}"
            )
        check_value("AFMData", "radius", self.radius, low=0.0, low_open=True, unit="m")
        if not np.all(np.isfinite(d)) or not np.all(np.isfinite(f)):
            raise ValueError("AFMData: deformation and force must be finite")
        if self.sigma is not None:
            s = np.asarray(self.sigma, np.float64)
            if s.shape != f.shape:
                raise ValueError(f"AFMData: 'sigma' must have shape {f.shape}, got {s.shape}")
            check_value("AFMData", "sigma", s, low=0.0, low_open=True, unit="N")


@dataclasses.dataclass(frozen=True)
class AFMFit(FitResultView):
    """Result of :func:`fit`: the parameters with uncertainties (``result``), the data and the model.

    ``E`` [Pa], ``w``, ``nu``, ``offset`` (δ0 [-]; ``offset_length`` = 2R δ0 [m] for compression, R δ0 for a
    probe) are the best-fit values (fixed ones included); ``predict(deformation)`` gives the model force [N].
    """

    result: FitResult
    data: AFMData
    E: float
    w: float
    nu: float
    offset: float
    fitted: tuple
    residuals_kind: str
    curves: _afm_master.MasterCurves
    scan: dict

    @property
    def offset_length(self) -> float:
        scale = self.data.radius if self.data.probe_radius is not None else 2.0 * self.data.radius
        return self.offset * scale

    def predict(self, deformation) -> np.ndarray:
        table = _afm_master.interpolant(self.curves)
        f = _afm_master.master_force(
            table, jnp.asarray(deformation, jnp.float64) + self.offset, self.w, self.nu
        )
        return np.asarray(self.E * self.data.radius**2 * f)


@dataclasses.dataclass(frozen=True)
class HertzFit(FitResultView):
    """Result of :func:`fit_hertz`: ``E`` [Pa] of F = (4/3)/(1 − ν²) E R² δ^(3/2) (spec §5.3)."""

    result: FitResult
    data: AFMData
    E: float
    nu: float
    offset: float
    mask: np.ndarray

    def predict(self, deformation) -> np.ndarray:
        d = np.clip(np.asarray(deformation, np.float64) + self.offset, 0.0, None)
        return (4.0 / 3.0) / (1.0 - self.nu**2) * self.E * self.data.radius**2 * d**1.5


# --------------------------------------------------------------------------------------------------------
# residuals (module level so that least_squares compiles each once)
# --------------------------------------------------------------------------------------------------------


def _model(params, data):
    w = params["w"] if "w" in params else data["w"]
    nu = params["nu"] if "nu" in params else data["nu"]
    offset = params["offset"] if "offset" in params else 0.0
    f = _afm_master.master_force(data["table"], data["deformation"] + offset, w, nu)
    return params["E"] * data["radius"] ** 2 * f


def _absolute_residual(params, data):
    return (_model(params, data) - data["force"]) / data["sigma"]


def _relative_residual(params, data):
    model = _model(params, data)
    positive = model > 0
    return jnp.where(positive, jnp.log(jnp.where(positive, model, 1.0)), -50.0) - jnp.log(data["force"])


def _hertz_residual(params, data):
    offset = params["offset"] if "offset" in params else 0.0
    d = data["deformation"] + offset
    positive = d > 0
    power = jnp.where(positive, jnp.where(positive, d, 1.0) ** 1.5, 0.0)
    model = data["prefactor"] * params["E"] * data["radius"] ** 2 * power
    return (model - data["force"]) / data["sigma"]


# --------------------------------------------------------------------------------------------------------
# fits
# --------------------------------------------------------------------------------------------------------


def _prepare(data: AFMData, curves, max_deformation, residuals):
    d = np.asarray(data.deformation, np.float64)
    f = np.asarray(data.force, np.float64)
    keep = np.ones(d.shape, bool)
    if max_deformation is not None:
        keep &= d <= max_deformation
    if residuals == "relative":
        keep &= f > 0
    if np.count_nonzero(keep) < 2:
        raise ValueError("fit.afm: fewer than 2 data points left after the deformation and force filters")
    top = float(np.max(d[keep]))
    if top > curves.max_deformation + 1e-12:
        raise ValueError(
            f"fit.afm: the data reach a deformation of {top:.4g}, beyond the master curves' range "
            f"(up to {curves.max_deformation:g}); pass max_deformation to fit a shorter range"
        )
    sigma = _sigma(data)
    return d[keep], f[keep], sigma[keep], keep


def _sigma(data: AFMData) -> np.ndarray:
    """The residual weights: the given σ, else the largest |F| for every point. A constant does not move the
    optimum or the (estimated-scale) covariance, but it keeps the residuals O(1) for the optimiser's absolute
    tolerances (forces are ~1e-9 N). RSS and residuals are then in units of max|F|."""
    f = np.asarray(data.force, np.float64)
    if data.sigma is not None:
        return np.asarray(data.sigma, np.float64)
    return np.full_like(f, max(float(np.max(np.abs(f))), 1e-300))


def scan_w(data: AFMData, *, nu: float = 0.48, curves=None, w_values=None, max_deformation=None) -> dict:
    """E(w) by linear least squares and the residual sum of squares at each w (default: the table's nodes).

    Returns ``{"w": ..., "E": ..., "rss": ...}`` (SI); the spec's recommended start (§9.5).
    """
    curves = master_curves() if curves is None else curves
    d, f, sigma, _ = _prepare(data, curves, max_deformation, "absolute")
    table = _afm_master.interpolant(curves)
    w_values = np.asarray(curves.w if w_values is None else w_values, np.float64)
    E, rss = [], []
    for w in w_values:
        g = np.asarray(_afm_master.master_force(table, d, w, nu)) * data.radius**2 / sigma
        y = f / sigma
        e = float(g @ y / (g @ g)) if g @ g > 0 else math.nan
        E.append(e)
        rss.append(float(np.sum((e * g - y) ** 2)))
    return {"w": w_values, "E": np.asarray(E), "rss": np.asarray(rss)}


def fit(
    data: AFMData,
    *,
    nu: float = 0.48,
    w: float | None = None,
    fit_nu: bool = False,
    fit_offset: bool = False,
    residuals: Literal["absolute", "relative"] = "absolute",
    max_deformation: float | None = None,
    curves: _afm_master.MasterCurves | None = None,
) -> AFMFit:
    """Fit E (and w unless given, optionally ν and a contact offset) to a compression curve.

    Args:
        data: the measured curve (:class:`AFMData`; ``read_curve_csv`` in :mod:`jaxprint.cli.afm` reads CSV).
        nu: Poisson ratio (fixed unless ``fit_nu``; the start when fitted).
        w: fix the Mooney–Rivlin ratio instead of fitting it.
        fit_nu: fit ν too (needs a master-curve table with several ν).
        fit_offset: fit a contact-point offset δ0 (model at δ + δ0).
        residuals: ``"absolute"`` (default) or ``"relative"``.
        max_deformation: drop data above this δ.
        curves: master curves (default the cached table; :func:`indentation_master_curves` for a probe).
    """
    if residuals not in ("absolute", "relative"):
        raise ValueError(f"fit.afm: residuals must be 'absolute' or 'relative', got {residuals!r}")
    curves = master_curves() if curves is None else curves
    nu_lo, nu_hi = float(curves.nu[0]), float(curves.nu[-1])
    if fit_nu and len(curves.nu) < 2:
        raise ValueError(
            f"fit.afm: fitting nu needs master curves at several nu; this table has only nu = {nu_lo:g} "
            "(make one with 'jaxprint afm master-curves --nu 0.45,0.48,0.49 ...')"
        )
    if not (nu_lo - 1e-9 <= nu <= nu_hi + 1e-9):
        raise ValueError(
            f"fit.afm: parameter 'nu' = {nu!r} is outside the master curves' range [{nu_lo:g}, {nu_hi:g}]"
        )
    if w is not None:
        check_value("fit.afm", "w", w, low=float(curves.w[0]), high=float(curves.w[-1]))
    d, f, sigma, _ = _prepare(data, curves, max_deformation, residuals)
    scan = scan_w(data, nu=nu, curves=curves, max_deformation=max_deformation)
    w_lo, w_hi = float(curves.w[0]), float(curves.w[-1])
    margin = 0.02 * (w_hi - w_lo)
    if w is None:
        best = int(np.nanargmin(scan["rss"]))
        w0 = float(np.clip(scan["w"][best], w_lo + margin, w_hi - margin))
        E0 = float(scan["E"][best])
    else:
        g = np.asarray(_afm_master.master_force(_afm_master.interpolant(curves), d, w, nu)) * data.radius**2
        E0 = float((g / sigma) @ (f / sigma) / ((g / sigma) @ (g / sigma)))
    parameters = [Parameter("E", "log")]
    initial = {"E": E0}
    if w is None:
        parameters.append(Parameter("w", "logit", w_lo, w_hi))
        initial["w"] = w0
    if fit_nu:
        lo, hi = nu_lo - 1e-3, nu_hi + 1e-3
        parameters.append(Parameter("nu", "logit", lo, hi))
        initial["nu"] = float(np.clip(nu, lo + 1e-4, hi - 1e-4))
    if fit_offset:
        parameters.append(Parameter("offset", "identity"))
        initial["offset"] = 0.0
    arrays = {
        "table": _afm_master.interpolant(curves),
        "deformation": jnp.asarray(d),
        "force": jnp.asarray(f),
        "sigma": jnp.asarray(sigma),
        "radius": jnp.asarray(data.radius, jnp.float64),
        "w": jnp.asarray(0.5 if w is None else w, jnp.float64),
        "nu": jnp.asarray(nu, jnp.float64),
    }
    residual_fn = _absolute_residual if residuals == "absolute" else _relative_residual
    result = least_squares(residual_fn, parameters, initial, arrays, absolute_sigma=data.sigma is not None)
    p = result.params
    return AFMFit(
        result=result,
        data=data,
        E=float(p["E"]),
        w=float(p.get("w", w if w is not None else math.nan)),
        nu=float(p.get("nu", nu)),
        offset=float(p.get("offset", 0.0)),
        fitted=result.names,
        residuals_kind=residuals,
        curves=curves,
        scan=scan,
    )


def fit_hertz(
    data: AFMData, *, nu: float = 0.48, fit_offset: bool = False, max_deformation: float | None = None
) -> HertzFit:
    """Fit E of the two-plate Hertz law F = (4/3)/(1 − ν²) E R² δ^(3/2) (spec §5.3) to a compression curve
    (absolute residuals, optionally a contact offset; ``max_deformation`` limits it to small δ)."""
    check_value("fit_hertz", "nu", nu, low=-1.0, high=0.5, low_open=True, high_open=True)
    d = np.asarray(data.deformation, np.float64)
    f = np.asarray(data.force, np.float64)
    mask = np.ones(d.shape, bool) if max_deformation is None else d <= max_deformation
    if np.count_nonzero(mask) < 2:
        raise ValueError("fit_hertz: fewer than 2 data points below max_deformation")
    sigma = _sigma(data)
    prefactor = (4.0 / 3.0) / (1.0 - nu**2)
    g = prefactor * data.radius**2 * np.clip(d[mask], 0.0, None) ** 1.5 / sigma[mask]
    E0 = float(g @ (f[mask] / sigma[mask]) / (g @ g))
    parameters = [Parameter("E", "log")] + ([Parameter("offset", "identity")] if fit_offset else [])
    initial = {"E": E0, "offset": 0.0} if fit_offset else {"E": E0}
    arrays = {
        "deformation": jnp.asarray(d[mask]),
        "force": jnp.asarray(f[mask]),
        "sigma": jnp.asarray(sigma[mask]),
        "radius": jnp.asarray(data.radius, jnp.float64),
        "prefactor": jnp.asarray(prefactor, jnp.float64),
    }
    result = least_squares(
        _hertz_residual, parameters, initial, arrays, absolute_sigma=data.sigma is not None
    )
    return HertzFit(
        result=result,
        data=data,
        E=float(result.params["E"]),
        nu=nu,
        offset=float(result.params.get("offset", 0.0)),
        mask=mask,
    )


# --------------------------------------------------------------------------------------------------------
# colloidal probe
# --------------------------------------------------------------------------------------------------------

_PROBE_CACHE: dict = {}


def indentation_master_curves(
    probe_ratio: float,
    max_indentation: float,
    *,
    nu: float = 0.48,
    w=(0.0, 0.25, 0.5, 0.75, 1.0),
    element_size: float = 0.2,
    points: int = 16,
    progress=None,
) -> _afm_master.MasterCurves:
    """Master curves g_{w,ν}(d/R) = F/(E R²) of colloidal-probe indentation for R_p/R = ``probe_ratio``,
    simulated with :func:`jaxprint.afm.indent` on ``mesh.default_sphere(element_size)`` up to
    ``max_indentation`` (in units of R), ``points`` equally spaced indentations; cached in memory."""
    from .. import afm, hyperelastic, mesh

    check_value("indentation_master_curves", "probe_ratio", probe_ratio, low=0.0, low_open=True)
    check_value(
        "indentation_master_curves", "max_indentation", max_indentation, low=0.0, high=1.5, low_open=True
    )
    key = (
        round(float(probe_ratio), 9),
        round(float(max_indentation), 9),
        float(nu),
        tuple(w),
        element_size,
        points,
    )
    if key in _PROBE_CACHE:
        return _PROBE_CACHE[key]
    cell = mesh.default_sphere(element_size)
    grid = np.linspace(0.0, max_indentation, points + 1)[1:]
    force = np.empty((1, len(w), points))
    stress, taylor, volume = (np.empty_like(force) for _ in range(3))
    for i, w_i in enumerate(w):
        curve = afm.indent(
            cell, hyperelastic.MooneyRivlin(1.0, nu, w_i), probe_ratio, grid, keep_positions=False, throw=True
        )
        force[0, i] = curve.force
        stress[0, i], taylor[0, i], volume[0, i] = (
            curve.cell_stress,
            curve.taylor_deformation,
            curve.volume_ratio,
        )
        if progress is not None:
            progress(f"probe master curve w = {w_i:g}: {curve.seconds:.1f} s")
    curves = _afm_master.MasterCurves(
        nu=np.array([nu]),
        w=np.asarray(w, np.float64),
        deformation=grid,
        force=force,
        cell_stress=stress,
        taylor_deformation=taylor,
        volume_ratio=volume,
        metadata={"kind": "indentation", "probe_ratio": probe_ratio, "element_size": element_size},
    )
    _PROBE_CACHE[key] = curves
    return curves


def fit_indentation(
    indentation,
    force,
    radius: float,
    probe_radius: float,
    *,
    sigma=None,
    nu: float = 0.48,
    w: float | None = None,
    fit_offset: bool = False,
    residuals: Literal["absolute", "relative"] = "absolute",
    element_size: float = 0.2,
    w_grid=(0.0, 0.25, 0.5, 0.75, 1.0),
    points: int = 16,
    progress=None,
) -> AFMFit:
    """Fit E and w to a colloidal-probe curve (indentation [m] = probe displacement since contact, force [N])
    with master curves simulated for this R_p/R (:func:`indentation_master_curves` on
    ``mesh.default_sphere(element_size)`` at the w values ``w_grid``, ``points`` indentations up to the data's
    largest; cached in memory for further fits of the same geometry)."""
    check_value("fit_indentation", "radius", radius, low=0.0, low_open=True, unit="m")
    check_value("fit_indentation", "probe_radius", probe_radius, low=0.0, low_open=True, unit="m")
    d = np.asarray(indentation, np.float64) / radius
    top = float(np.max(d))
    if not 0 < top <= 1.5:
        raise ValueError(
            f"fit_indentation: the largest indentation must lie in (0, 1.5 R], got {top * radius:g} m"
        )
    curves = indentation_master_curves(
        probe_radius / radius,
        top * 1.0001,
        nu=nu,
        w=tuple(w_grid),
        element_size=element_size,
        points=points,
        progress=progress,
    )
    data = AFMData(d, np.asarray(force, np.float64), radius, sigma=sigma, probe_radius=probe_radius)
    return fit(data, nu=nu, w=w, fit_offset=fit_offset, residuals=residuals, curves=curves)
