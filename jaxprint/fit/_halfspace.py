"""Fits of the half-space indentation models of :mod:`jaxprint._afm.halfspace` to AFM approach curves.

One curve (:func:`fit_indentation_curve`) or a whole force map (:func:`fit_indentation_map`: every curve in one
jitted, vmapped call). The model of a measured approach segment (tip position x [m] decreasing into the
sample, force F [N]) is

    F_model(x) = F_tip(δ; E, ν, geometry) + b + s (x − x_c),   δ = x_c − x   (δ <= 0: no contact, F_tip = 0),

the convention of nanite (``root = contact_point − tip position``). Fitted: the Young's modulus E (log
transform), the contact point x_c [m] and the baseline force b [N] (the force at the contact point), and on
request a baseline tilt s [N/m]; ν and the tip geometry are fixed. For conditioning, x_c, b and s are fitted
as dimensionless O(1) numbers (x_c = x₀ + L (c − 1), b = b₀ + F_s (β − 1), s = (F_s/L)(σ_s − 1), with x₀, b₀ the
start values, L the span of the tip positions and F_s that of the forces); every reported value is in SI.

Start values. F is linear in E and in b, so at a given contact point (E, b) follow by linear least squares;
without a caller's contact point the start is the best of 32 candidate contact points spread evenly over the
tip positions, refined on 16 candidates around it (a grid search over the one nonlinear parameter, the same for
every curve of a map, so the starts are vectorised too).

Fit range (nanite's conventions): ``tip_position_range`` = (low, high) keeps the points with low <= x <= high
(nanite's "absolute" range); ``max_indentation`` and ``min_indentation`` keep the points with min_indentation <= δ = x_c − x <=
max_indentation (and ``max_force`` those with F − b − s(x − x_c) <= max_force) relative to the *fitted* contact
point and baseline,
so that fit is done in passes as nanite's "relative cp" range: a fit over the whole (absolute) range, then
three refits, each on the points selected with the previous pass's x_c and b (warm-started).

Contact-point weighting (nanite's ``weight_cp``, off by default here; nanite's default is 1 µm in
``IndentationFitter`` and 0.5 µm in its residual helper): ``weight_contact_point`` = w > 0 multiplies each
residual by min(|x − x_c|/w, 1), with x_c the current fit value, so that the points within w of the contact
point (either side), where adhesion, surface roughness and the tip shape make the contact models least
reliable, count less.

Residuals: (F_model − F)/σ with ``sigma`` [N] given (then ``absolute_sigma``), else (F_model − F)/F_s with the
error scale estimated from the residuals. Uncertainties: :func:`jaxprint.fit._least_squares.least_squares` for a
single curve (Gauss–Newton covariance, Student-t intervals, profile likelihood where poorly identified); the
same Gauss–Newton covariance, vmapped, for a map. Its ``warnings`` judge x_c, b and s in units of L and F_s
(their standard error over the data span), not relative to their value (which may be 0).

Quality of a fit (:class:`IndentationQuality`): R² over the fit range, the residual RMS relative to the
indentation force, the trend of the apparent modulus E_app(δ) = (F − b − s(x − x_c))/F_tip(δ; E = 1) over the
indentation range (from a weighted linear fit of F − baseline = E₁ F_tip(δ; 1) + E₂ F_tip(δ; 1)(δ/δ_max − ½):
``modulus_trend`` = E₂/E₁ is the relative change of E_app from δ = 0 to δ_max, 0 for a model that describes
the curve), the number of points in contact, whether x_c lies inside the fitted tip positions, and convergence;
``trustworthy`` is all of them within the limits below, ``reason`` says which is not. A wrong tip shape is
largely absorbed by a shifted contact point (a cone fitted to paraboloid data keeps E_app flat within ~10 %,
with a meaningless E); it shows in the residuals' runs statistic (``residual_runs_z``, reported but not
part of ``trustworthy``, since the correlated noise of real instruments makes it strongly negative too) and in
the information criteria of ``result`` (compare models on the same curve by ``result.aic``).

All of this needs float64 (``jax_enable_x64``; a warning is issued otherwise).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike, Float

from .._afm import halfspace as _models
from .._numerics import check_value, warn_if_float32
from ..results import RESULTS
from ._least_squares import (
    PINV_RCOND,
    UNDETERMINED_SHARE,
    FitResult,
    Parameter,
    least_squares,
    least_squares_core,
)

__all__ = [
    "IndentationQuality",
    "IndentationFit",
    "IndentationMapFit",
    "fit_indentation_curve",
    "fit_indentation_map",
]

_F64 = jnp.float64

#: a curve needs at least this many points in contact (δ > 0 at the start contact point) to be fitted at all
MIN_CONTACT_POINTS = 5
#: quality limits of ``trustworthy``: points in contact, R², |modulus_trend|, relative standard error of E
TRUST_MIN_CONTACT_POINTS = 10
TRUST_MIN_R_SQUARED = 0.9
TRUST_MAX_MODULUS_TREND = 0.25
TRUST_MAX_RELATIVE_STDERR = 0.25
#: candidate contact points of the start's grid search: a coarse grid over the data, then a fine one around
#: the best coarse cell
START_COARSE, START_FINE = 32, 16
#: refits of a relative (contact-point based) fit range after the first fit over the whole range (nanite: 3)
RELATIVE_RANGE_PASSES = 3
#: default lower limit of apparent_modulus(): this fraction of the largest indentation in the fit range
APPARENT_MODULUS_FRACTION = 0.05


# --------------------------------------------------------------------------------------------------------
# the model and its residual (pure JAX, one curve; vmapped for maps)
# --------------------------------------------------------------------------------------------------------


class _Curve(NamedTuple):
    """One curve and everything its residual needs (all arrays, so that a map is a vmap over them)."""

    tip_position: jax.Array  # (n,) [m]
    force: jax.Array  # (n,) [N]
    valid: jax.Array  # (n,) float: 1 = a data point inside the absolute range (0: padding or outside)
    mask: jax.Array  # (n,) float: 1 = used by the fit (valid and inside the relative range)
    inv_sigma: jax.Array  # (n,) [1/N]: 1/σ, or 1/F_s when σ is unknown
    nu: jax.Array
    geometry: jax.Array  # tip radius [m] or half angle [rad]
    length_scale: jax.Array  # L [m]
    force_scale: jax.Array  # F_s [N]
    contact_point: jax.Array  # x₀: start (or fixed) contact point [m]
    baseline: jax.Array  # b₀: start (or fixed) baseline [N]
    weight_contact_point: jax.Array  # w [m]; 0 = no weighting
    min_indentation: jax.Array  # [m]; -inf = no limit
    max_indentation: jax.Array  # [m]; inf = no limit
    max_force: jax.Array  # [N]; inf = no limit
    model_index: jax.Array  # int: the model's index in MODEL_NAMES (not batched in a map)


#: vmap axes of a _Curve in a map: every field per curve but the model
_MAP_AXES = _Curve(*([0] * (len(_Curve._fields) - 1)), model_index=None)


def _shape(indentation, data: _Curve):
    """F_tip(δ; E = 1) [N/Pa] of the model ``data.model_index`` (one compiled program for every model)."""
    kernels = [_models.MODELS[name].kernel for name in _models.MODEL_NAMES]
    return jax.lax.switch(data.model_index, kernels, indentation, data.geometry) / (1.0 - data.nu**2)


def _physical(params, data: _Curve):
    """(E, x_c, b, s) in SI from the fitted (scaled) parameters; fixed ones from ``data``."""
    E = params["E"]
    cp = (
        data.contact_point + data.length_scale * (params["contact_point"] - 1.0)
        if "contact_point" in params
        else data.contact_point
    )
    b = (
        data.baseline + data.force_scale * (params["baseline"] - 1.0)
        if "baseline" in params
        else data.baseline
    )
    if "baseline_tilt" in params:
        s = data.force_scale / data.length_scale * (params["baseline_tilt"] - 1.0)
    else:
        s = jnp.zeros_like(E)
    return E, cp, b, s


def _weights(cp, data: _Curve):
    """nanite's contact-point weights min(|x − x_c|/w, 1), 1 where w = 0 (double where)."""
    w = data.weight_contact_point
    on = w > 0
    ratio = jnp.abs(data.tip_position - cp) / jnp.where(on, w, 1.0)
    return jnp.where(on, jnp.minimum(ratio, 1.0), 1.0)


def _predict(E, cp, b, s, data: _Curve):
    return E * _shape(cp - data.tip_position, data) + b + s * (data.tip_position - cp)


def _residual(params, data: _Curve):
    """The residual r(params, data) (module level, so least_squares compiles it once per parameter set and
    data shape, for every model)."""
    E, cp, b, s = _physical(params, data)
    r = (_predict(E, cp, b, s, data) - data.force) * data.inv_sigma
    return r * _weights(cp, data) * data.mask


def _relative_mask(params_si, data: _Curve):
    """The fit range: the valid points with min_indentation <= δ <= max_indentation and
    F − baseline <= max_force."""
    E, cp, b, s = params_si
    x = data.tip_position
    delta = cp - x
    inside = (delta <= data.max_indentation) & (delta >= data.min_indentation)
    inside &= data.force - b - s * (x - cp) <= data.max_force
    return data.valid * inside.astype(data.valid.dtype)


# --------------------------------------------------------------------------------------------------------
# start values (vectorised: the same code for one curve and, vmapped, for a map)
# --------------------------------------------------------------------------------------------------------


def _linear_fit(cp, data: _Curve, fit_baseline: bool):
    """(E, b, rss) by weighted linear least squares of F on [F_tip(x_c − x; E = 1), 1] (b fixed at data.baseline
    when not fitted); rss = inf where the candidate has < MIN_CONTACT_POINTS points in contact or E <= 0."""
    x = data.tip_position
    w = data.mask * data.inv_sigma**2
    S = _shape(cp - x, data)
    scale = jnp.max(S * data.mask)
    has = scale > 0
    s = S / jnp.where(has, scale, 1.0)
    y = data.force
    sw, ss, s1 = jnp.sum(w), jnp.sum(w * s * s), jnp.sum(w * s)
    if fit_baseline:
        sy, y1 = jnp.sum(w * s * y), jnp.sum(w * y)
        det = ss * sw - s1 * s1
        ok = has & (det > 0)
        det = jnp.where(ok, det, 1.0)
        k = (sy * sw - s1 * y1) / det
        b = (ss * y1 - s1 * sy) / det
    else:
        b = data.baseline
        ok = has & (ss > 0)
        k = jnp.sum(w * s * (y - b)) / jnp.where(ok, ss, 1.0)
    rss = jnp.sum(w * (y - k * s - b) ** 2)
    n_contact = jnp.sum(data.mask * (cp - x > 0))
    ok = ok & (k > 0) & (n_contact >= MIN_CONTACT_POINTS)
    E = k / jnp.where(has, scale, 1.0)
    return jnp.where(ok, E, 0.0), jnp.where(ok, b, data.baseline), jnp.where(ok, rss, jnp.inf)


def _grid_contact_point(data: _Curve, fit_baseline: bool):
    """The best contact point of a coarse and a fine grid of candidates (linear E, b at each)."""
    x = data.tip_position
    big = jnp.finfo(x.dtype).max
    lo = jnp.min(jnp.where(data.mask > 0, x, big))
    hi = jnp.max(jnp.where(data.mask > 0, x, -big))

    def best(candidates):
        rss = jax.lax.map(lambda c: _linear_fit(c, data, fit_baseline)[2], candidates)
        return candidates[jnp.argmin(rss)]

    step = (hi - lo) / START_COARSE
    coarse = best(lo + step * (jnp.arange(START_COARSE, dtype=x.dtype) + 0.5))
    fine = coarse - step + 2.0 * step * (jnp.arange(START_FINE, dtype=x.dtype) + 0.5) / START_FINE
    return best(fine)


class _Options(NamedTuple):
    """The static structure of a fit (hashable: one compiled program per distinct value)."""

    fit_contact_point: bool
    fit_baseline: bool
    fit_baseline_tilt: bool
    contact_point_given: bool
    baseline_given: bool
    passes: int  # 1, or 1 + RELATIVE_RANGE_PASSES for a relative fit range


def _parameters(options: _Options) -> tuple[Parameter, ...]:
    parameters = [Parameter("E", "log")]
    if options.fit_contact_point:
        parameters.append(Parameter("contact_point", "identity"))
    if options.fit_baseline:
        parameters.append(Parameter("baseline", "identity"))
    if options.fit_baseline_tilt:
        parameters.append(Parameter("baseline_tilt", "identity"))
    return tuple(parameters)


def _start(options: _Options, data: _Curve):
    """(data with x₀, b₀ set, z₀): the start of the fit on the absolute range (``data.mask = data.valid``)."""
    if options.contact_point_given:
        cp = data.contact_point
    else:
        cp = _grid_contact_point(data, options.fit_baseline)
    E, b, rss = _linear_fit(cp, data, options.fit_baseline)
    if options.baseline_given:
        b = data.baseline
        E = _linear_fit(cp, data._replace(baseline=b), False)[0]
    # no usable linear start (no point in contact, or E <= 0): E = 1 Pa, so that the fit reports its failure
    E = jnp.where(E > 0, E, 1.0)
    data = data._replace(contact_point=cp, baseline=b)
    z0 = [jnp.log(E)] + [jnp.ones_like(E)] * (len(_parameters(options)) - 1)
    return data, jnp.stack(z0), E > 0


def _to_si(options: _Options, z, data: _Curve):
    params = {p.name: p.to_physical(z[i]) for i, p in enumerate(_parameters(options))}
    return _physical(params, data)


def _prepass(options: _Options, data: _Curve):
    """Start values and the passes before the last one; returns (data with its final mask, z for the last pass,
    the start's contact point count)."""
    data = data._replace(mask=data.valid)
    data, z, _ = _start(options, data)
    n_contact_start = jnp.sum(data.valid * (data.contact_point - data.tip_position > 0))
    if options.passes > 1:
        parameters = _parameters(options)

        def one_pass(k, z):
            mask = jnp.where(k == 0, data.valid, _relative_mask(_to_si(options, z, data), data))
            return least_squares_core(_residual, parameters, z, data._replace(mask=mask)).z

        z = jax.lax.fori_loop(0, options.passes - 1, one_pass, z)
        data = data._replace(mask=_relative_mask(_to_si(options, z, data), data))
    return data, z, n_contact_start


@functools.lru_cache(maxsize=64)
def _compiled_prepass(options: _Options):
    return jax.jit(functools.partial(_prepass, options))


# --------------------------------------------------------------------------------------------------------
# quality (pure JAX, shared by the single and the map fit)
# --------------------------------------------------------------------------------------------------------


def _quality_numbers(params_si, data: _Curve):
    """(n_points, n_contact, R², relative residual RMS, modulus trend, x_c inside the fitted tip positions)."""
    E, cp, b, s = params_si
    x, F, m = data.tip_position, data.force, data.mask
    delta = cp - x
    S = _shape(delta, data)
    baseline = b + s * (x - cp)
    res = F - E * S - baseline
    n = jnp.sum(m)
    contact = m * (delta > 0)
    n_contact = jnp.sum(contact)
    mean = jnp.sum(m * F) / jnp.maximum(n, 1.0)
    tss = jnp.sum(m * (F - mean) ** 2)
    rss = jnp.sum(m * res**2)
    r_squared = 1.0 - rss / jnp.where(tss > 0, tss, 1.0)
    amplitude = jnp.max(m * E * S)
    rel_rms = jnp.sqrt(rss / jnp.maximum(n, 1.0)) / jnp.where(amplitude > 0, amplitude, 1.0)
    # E_app trend: F − baseline = E1 S + E2 S (δ/δmax − 1/2) over the points in contact, weighted by 1/σ²
    delta_max = jnp.max(contact * delta)
    t = delta / jnp.where(delta_max > 0, delta_max, 1.0) - 0.5
    w = contact * data.inv_sigma**2
    scale = jnp.where(amplitude > 0, amplitude / jnp.where(E > 0, E, 1.0), 1.0)
    u = S / scale
    a11, a12, a22 = jnp.sum(w * u * u), jnp.sum(w * u * u * t), jnp.sum(w * u * u * t * t)
    y = (F - baseline) / scale
    c1, c2 = jnp.sum(w * u * y), jnp.sum(w * u * t * y)
    det = a11 * a22 - a12 * a12
    ok = det > 0
    det = jnp.where(ok, det, 1.0)
    e1 = (a22 * c1 - a12 * c2) / det
    e2 = (a11 * c2 - a12 * c1) / det
    trend = jnp.where(ok & (e1 != 0), e2 / jnp.where(e1 != 0, e1, 1.0), jnp.inf)
    big = jnp.finfo(x.dtype).max
    lo = jnp.min(jnp.where(m > 0, x, big))
    hi = jnp.max(jnp.where(m > 0, x, -big))
    inside = (cp > lo) & (cp < hi)
    return n, n_contact, r_squared, rel_rms, trend, inside, _runs_z(x, res, m)


def _runs_z(x, residual, mask):
    """Wald–Wolfowitz runs statistic of the residual signs ordered by tip position over the fit range:
    z = (runs − μ)/√var with μ = 2 n₊n₋/(n₊ + n₋) + 1, var = (μ − 1)(μ − 2)/(n₊ + n₋ − 1) (≈ N(0, 1) for
    independent noise; strongly negative for systematic residuals or correlated noise)."""
    big = jnp.finfo(x.dtype).max
    order = jnp.argsort(jnp.where(mask > 0, x, big))
    sign = jnp.sign(residual[order]) * mask[order]  # 0 for the masked points, which sort last
    used = sign != 0
    runs = jnp.sum(used) - jnp.sum(used[1:] & used[:-1] & (sign[1:] == sign[:-1]))
    n_plus, n_minus = jnp.sum(sign > 0), jnp.sum(sign < 0)
    total = n_plus + n_minus
    mu = 2.0 * n_plus * n_minus / jnp.maximum(total, 1) + 1.0
    var = (mu - 1.0) * (mu - 2.0) / jnp.maximum(total - 1, 1)
    ok = var > 0
    return jnp.where(ok, (runs - mu) / jnp.sqrt(jnp.where(ok, var, 1.0)), 0.0)


_compiled_quality = jax.jit(_quality_numbers)


def _judge(converged, n_contact, r_squared, trend, inside, relative_stderr) -> tuple[bool, str]:
    reasons = []
    if not converged:
        reasons.append("the fit did not converge")
    if not inside:
        reasons.append("the contact point lies outside the fitted tip positions")
    if not n_contact >= TRUST_MIN_CONTACT_POINTS:
        reasons.append(f"only {int(n_contact)} points in contact (< {TRUST_MIN_CONTACT_POINTS})")
    if not r_squared >= TRUST_MIN_R_SQUARED:
        reasons.append(f"R² = {r_squared:.3g} < {TRUST_MIN_R_SQUARED}")
    if not abs(trend) <= TRUST_MAX_MODULUS_TREND:
        reasons.append(
            f"the apparent modulus changes by {100 * trend:+.0f} % over the indentation range (limit "
            f"±{100 * TRUST_MAX_MODULUS_TREND:.0f} %): the model does not describe the curve's shape"
        )
    if not relative_stderr <= TRUST_MAX_RELATIVE_STDERR:
        reasons.append(f"E is poorly determined (relative standard error {relative_stderr:.2g})")
    return (not reasons), ("ok" if not reasons else "; ".join(reasons))


@dataclasses.dataclass(frozen=True)
class IndentationQuality:
    """How far a fitted curve can be trusted (see the module docstring).

    Attributes:
        n_points: points in the fit range; n_contact: of them in contact (δ > 0).
        r_squared: 1 − RSS/TSS of the force over the fit range.
        relative_rms: residual RMS [N] over the largest model indentation force in the range.
        modulus_trend: relative change of the apparent modulus E_app(δ) from δ = 0 to the deepest point
            (0: the model's δ dependence fits; > 0: the sample stiffens with depth or the tip is blunter than
            assumed).
        residual_runs_z: the Wald–Wolfowitz runs statistic of the residual signs along the tip position (about
            N(0, 1) for independent noise around a model that fits; strongly negative for systematic misfit,
            e.g. a wrong tip shape compensated by a shifted contact point, or for correlated noise, which real
            instruments usually have — then the standard errors, which assume independent noise, are too
            small). Reported, not part of ``trustworthy``.
        contact_point_inside: the contact point lies strictly inside the fitted tip positions.
        converged: the optimiser met its tolerance (``result == RESULTS.successful``).
        relative_stderr: standard error of E over E.
        trustworthy: all of the above within the module's TRUST_* limits; reason: ``"ok"`` or what is not.
    """

    n_points: int
    n_contact: int
    r_squared: float
    relative_rms: float
    modulus_trend: float
    residual_runs_z: float
    contact_point_inside: bool
    converged: bool
    relative_stderr: float
    trustworthy: bool
    reason: str


# --------------------------------------------------------------------------------------------------------
# inputs
# --------------------------------------------------------------------------------------------------------


def _curve_arrays(owner, tip_position, force, label=""):
    x = np.asarray(tip_position, np.float64)
    f = np.asarray(force, np.float64)
    if x.ndim != 1 or x.shape != f.shape:
        raise ValueError(
            f"{owner}: {label}'tip_position' and 'force' must be 1-d arrays of the same length, got shapes "
            f"{x.shape} and {f.shape}"
        )
    for name, a in (("tip_position", x), ("force", f)):
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise ValueError(
                f"{owner}: {label}'{name}' has {bad.size} non-finite value(s) (first at index {bad[0]}: "
                f"{a[bad[0]]!r}); remove or interpolate them before fitting"
            )
    return x, f


def _check_options(
    owner,
    model,
    nu,
    tip_radius,
    half_angle,
    min_indentation,
    max_indentation,
    max_force,
    weight_contact_point,
    tip_position_range,
    fit_contact_point,
    contact_point,
):
    entry = _models.check_model_arguments(owner, model, nu=nu, tip_radius=tip_radius, half_angle=half_angle)
    geometry = float(tip_radius if entry.geometry == "tip_radius" else half_angle)
    if max_indentation is not None:
        check_value(owner, "max_indentation", max_indentation, low=0.0, low_open=True, unit="m")
    if min_indentation is not None:
        high = math.inf if max_indentation is None else float(max_indentation)
        check_value(owner, "min_indentation", min_indentation, high=high, high_open=True, unit="m")
    if max_force is not None:
        check_value(owner, "max_force", max_force, low=0.0, low_open=True, unit="N")
    if weight_contact_point is not None:
        check_value(owner, "weight_contact_point", weight_contact_point, low=0.0, unit="m")
    if tip_position_range is not None:
        if len(tip_position_range) != 2:
            raise ValueError(
                f"{owner}: 'tip_position_range' must be (low, high) [m], got {tip_position_range!r}"
            )
        lo, hi = tip_position_range
        if lo is not None and hi is not None and not lo < hi:
            raise ValueError(
                f"{owner}: 'tip_position_range' = {tip_position_range!r} must have low < high [m]"
            )
    if not fit_contact_point and contact_point is None:
        raise ValueError(f"{owner}: fit_contact_point=False needs the (fixed) contact_point= [m]")
    return entry, geometry


def _absolute_range(x, tip_position_range):
    keep = np.ones(x.shape, bool)
    if tip_position_range is not None:
        lo, hi = tip_position_range
        if lo is not None:
            keep &= x >= lo
        if hi is not None:
            keep &= x <= hi
    return keep


def _scales(owner, x, f, keep, label=""):
    if np.count_nonzero(keep) < 2:
        raise ValueError(f"{owner}: {label}fewer than 2 points lie inside tip_position_range")
    span = float(np.ptp(x[keep]))
    force_span = float(np.ptp(f[keep]))
    if not span > 0:
        raise ValueError(f"{owner}: {label}the tip position is constant ({x[keep][0]!r} m): nothing to fit")
    if not force_span > 0:
        raise ValueError(f"{owner}: {label}the force is constant ({f[keep][0]!r} N): nothing to fit")
    return span, force_span


def _inv_sigma(owner, sigma, n, force_span, label=""):
    if sigma is None:
        return np.full(n, 1.0 / force_span), False
    s = (
        np.broadcast_to(np.asarray(sigma, np.float64), (n,))
        if np.ndim(sigma) == 0
        else np.asarray(sigma, np.float64)
    )
    if s.shape != (n,):
        raise ValueError(f"{owner}: {label}'sigma' must be a scalar or have shape ({n},), got {s.shape}")
    check_value(owner, "sigma", s, low=0.0, low_open=True, unit="N")
    return 1.0 / s, True


def _options(fit_contact_point, fit_baseline, fit_baseline_tilt, contact_point, baseline, relative):
    return _Options(
        fit_contact_point=bool(fit_contact_point),
        fit_baseline=bool(fit_baseline),
        fit_baseline_tilt=bool(fit_baseline_tilt),
        contact_point_given=contact_point is not None,
        baseline_given=baseline is not None,
        passes=1 + RELATIVE_RANGE_PASSES if relative else 1,
    )


def _si_scales(options: _Options, data: _Curve):
    """θ_SI = offset + scale (θ − 1) for the identity parameters (E: itself)."""
    scales = {}
    if options.fit_contact_point:
        scales["contact_point"] = (float(data.contact_point), float(data.length_scale))
    if options.fit_baseline:
        scales["baseline"] = (float(data.baseline), float(data.force_scale))
    if options.fit_baseline_tilt:
        scales["baseline_tilt"] = (0.0, float(data.force_scale / data.length_scale))
    return scales


def _result_in_si(fit: FitResult, scales: dict) -> FitResult:
    """``fit`` with the scaled parameters mapped back to SI (values, errors, covariance, intervals)."""
    factor = np.array([scales[n][1] if n in scales else 1.0 for n in fit.names])

    def value(name, v):
        if v is None or name not in scales:
            return v
        offset, scale = scales[name]
        return offset + scale * (v - 1.0)

    def interval(name, pair):
        return tuple(value(name, v) for v in pair)

    return dataclasses.replace(
        fit,
        params={n: value(n, v) for n, v in fit.params.items()},
        stderr={n: (v * scales[n][1] if n in scales else v) for n, v in fit.stderr.items()},
        covariance=fit.covariance * np.outer(factor, factor),
        confidence_intervals={n: interval(n, p) for n, p in fit.confidence_intervals.items()},
        profile_intervals={n: interval(n, p) for n, p in fit.profile_intervals.items()},
    )


# --------------------------------------------------------------------------------------------------------
# one curve
# --------------------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class IndentationFit:
    """Result of :func:`fit_indentation_curve` (SI units).

    Attributes:
        E, E_stderr: Young's modulus [Pa] and its standard error.
        contact_point, contact_point_stderr: x_c [m] (fixed: the given value, error 0).
        baseline, baseline_stderr: the baseline force at the contact point [N] (fixed: error 0).
        baseline_tilt, baseline_tilt_stderr: the baseline's slope [N/m] (0, 0 unless fitted).
        result: the :class:`jaxprint.fit.FitResult` in SI (intervals, correlations, warnings, ``converged``).
        model, nu, geometry: the model, its Poisson ratio and ``{"tip_radius": R}`` or ``{"half_angle": α}``.
        tip_position, force: the data [m], [N]; fit_mask: the points of the final fit range (bool).
        weight_contact_point: w [m] of nanite's contact-point weighting (0: off).
        quality: :class:`IndentationQuality`.
    """

    E: float
    E_stderr: float
    contact_point: float
    contact_point_stderr: float
    baseline: float
    baseline_stderr: float
    baseline_tilt: float
    baseline_tilt_stderr: float
    result: FitResult
    model: str
    nu: float
    geometry: dict
    tip_position: np.ndarray
    force: np.ndarray
    fit_mask: np.ndarray
    weight_contact_point: float
    quality: IndentationQuality

    @property
    def converged(self) -> bool:
        return self.result.converged

    @property
    def trustworthy(self) -> bool:
        return self.quality.trustworthy

    @property
    def reason(self) -> str:
        return self.quality.reason

    def predict(self, tip_position) -> np.ndarray:
        """F_model [N] at the tip positions [m]."""
        x = np.asarray(tip_position, np.float64)
        delta = self.contact_point - x
        F = _models.indentation_force(self.model, delta, self.E, nu=self.nu, **self.geometry)
        return np.asarray(F) + self.baseline + self.baseline_tilt * (x - self.contact_point)

    @property
    def residuals(self) -> np.ndarray:
        """F − F_model [N] at every data point (inside the fit range or not)."""
        return self.force - self.predict(self.tip_position)

    def apparent_modulus(self, threshold: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(δ [m], E_app [Pa]) point by point over the fit range: E_app = (F − baseline)/F_tip(δ; E = 1) with δ
        from the fitted contact point, for δ > ``threshold`` [m] (default: 5 % of the deepest δ). A flat
        E_app(δ) says the model describes the curve (see ``quality.modulus_trend``). Sorted by δ."""
        x, f = self.tip_position[self.fit_mask], self.force[self.fit_mask]
        delta = self.contact_point - x
        if threshold is None:
            threshold = APPARENT_MODULUS_FRACTION * max(float(np.max(delta, initial=0.0)), 0.0)
        keep = delta > threshold
        delta, x, f = delta[keep], x[keep], f[keep]
        unit = np.asarray(_models.indentation_force(self.model, delta, 1.0, nu=self.nu, **self.geometry))
        apparent = (f - self.baseline - self.baseline_tilt * (x - self.contact_point)) / unit
        order = np.argsort(delta)
        return delta[order], apparent[order]

    def summary(self) -> str:
        g = ", ".join(f"{k} = {v:.4g}" for k, v in self.geometry.items())
        return (
            f"{self.model} ({g}, ν = {self.nu:g}): E = {self.E:.5g} ± {self.E_stderr:.2g} Pa, contact point = "
            f"{self.contact_point:.6g} ± {self.contact_point_stderr:.2g} m, baseline = {self.baseline:.4g} N; "
            f"R² = {self.quality.r_squared:.4f}, E_app trend {100 * self.quality.modulus_trend:+.1f} %; "
            f"{'trustworthy' if self.trustworthy else 'NOT trustworthy: ' + self.reason}\n"
            + self.result.summary()
        )


def fit_indentation_curve(
    tip_position: Float[ArrayLike, " n"],
    force: Float[ArrayLike, " n"],
    *,
    model: str = "paraboloid",
    tip_radius: float | None = None,
    half_angle: float | None = None,
    nu: float = 0.5,
    contact_point: float | None = None,
    baseline: float | None = None,
    fit_contact_point: bool = True,
    fit_baseline: bool = True,
    fit_baseline_tilt: bool = False,
    max_indentation: float | None = None,
    min_indentation: float | None = None,
    max_force: float | None = None,
    tip_position_range: tuple | None = None,
    weight_contact_point: float | None = None,
    sigma=None,
    confidence_level: float = 0.95,
    throw: bool = False,
) -> IndentationFit:
    """Fit a half-space indentation model to one AFM approach curve (see the module docstring).

    Args:
        tip_position: x [m], shape (n,), the approach segment (decreasing into the sample; order free).
        force: F [N], shape (n,).
        model: a key of :data:`jaxprint.afm.HALFSPACE_MODELS` (``"paraboloid"``, ``"sneddon_sphere"``,
            ``"cone"``, ``"pyramid4"``, ``"pyramid3"``); tip_radius [m] for the round tips, half_angle [rad] for
            the sharp ones; nu: Poisson ratio in [0, 0.5] (fixed).
        contact_point: start (or, with ``fit_contact_point=False``, fixed) contact point [m]; ``None``: the
            grid-search estimate.
        baseline: start (or, with ``fit_baseline=False``, fixed) baseline force [N]; ``None``: by linear least
            squares together with E at the start contact point (with ``fit_baseline=False`` and no value: 0,
            i.e. baseline-corrected data, as nanite's fixed default).
        fit_baseline_tilt: also fit a baseline slope [N/m].
        max_indentation, min_indentation: keep only min_indentation <= δ <= max_indentation [m], δ measured from
            the fitted contact point (nanite's "relative cp" range_x = [−max_indentation, −min_indentation];
            fitted in passes); min_indentation < 0 keeps that much baseline, 0 only the contact part.
        max_force: keep only F − baseline <= max_force [N] (fitted in passes too).
        tip_position_range: (low, high) [m] absolute range of tip positions (either may be ``None``).
        weight_contact_point: nanite's weight_cp, w [m]: residuals scaled by min(|x − x_c|/w, 1); None/0: off.
        sigma: force uncertainty [N] (scalar or (n,)); ``None``: estimated from the residual scatter.
        confidence_level: of the intervals in ``result``.
        throw: raise when the fit is not successful.

    Returns:
        :class:`IndentationFit`.

    Compilation: every model shares one compiled program per fitted parameter set and number of fitted points
    (the final pass runs on the selected points only, so that N, the degrees of freedom and the intervals are
    right); a new curve length costs one compilation (seconds). For many curves use
    :func:`fit_indentation_map`: one compilation per padded shape.

    Raises:
        ValueError: an unknown model, a missing or invalid geometry, ν outside [0, 0.5], non-finite data,
        mismatched shapes, constant data, or fewer than ``MIN_CONTACT_POINTS`` points in contact at the start.
    """
    owner = "fit_indentation_curve"
    warn_if_float32(owner)
    entry, geometry = _check_options(
        owner,
        model,
        nu,
        tip_radius,
        half_angle,
        min_indentation,
        max_indentation,
        max_force,
        weight_contact_point,
        tip_position_range,
        fit_contact_point,
        contact_point,
    )
    relative = min_indentation is not None or max_indentation is not None or max_force is not None
    if contact_point is not None:
        check_value(owner, "contact_point", contact_point, unit="m")
    if baseline is not None:
        check_value(owner, "baseline", baseline, unit="N")
    x, f = _curve_arrays(owner, tip_position, force)
    keep = _absolute_range(x, tip_position_range)
    span, force_span = _scales(owner, x, f, keep)
    inv_sigma, absolute_sigma = _inv_sigma(owner, sigma, x.size, force_span)
    options = _options(fit_contact_point, fit_baseline, fit_baseline_tilt, contact_point, baseline, relative)
    valid = keep.astype(np.float64)
    size = _bucket(x.size)  # the prepass on a power-of-two length (masked padding): one program per bucket
    data = _Curve(
        tip_position=jnp.asarray(_pad(x, size)),
        force=jnp.asarray(_pad(f, size)),
        valid=jnp.asarray(_pad(valid, size, masked=True)),
        mask=jnp.asarray(_pad(valid, size, masked=True)),
        inv_sigma=jnp.asarray(_pad(np.broadcast_to(inv_sigma, x.shape), size)),
        nu=jnp.asarray(nu, _F64),
        geometry=jnp.asarray(geometry, _F64),
        length_scale=jnp.asarray(span, _F64),
        force_scale=jnp.asarray(force_span, _F64),
        contact_point=jnp.asarray(0.0 if contact_point is None else contact_point, _F64),
        baseline=jnp.asarray(0.0 if baseline is None else baseline, _F64),
        weight_contact_point=jnp.asarray(weight_contact_point or 0.0, _F64),
        min_indentation=jnp.asarray(-math.inf if min_indentation is None else min_indentation, _F64),
        max_indentation=jnp.asarray(math.inf if max_indentation is None else max_indentation, _F64),
        max_force=jnp.asarray(math.inf if max_force is None else max_force, _F64),
        model_index=jnp.asarray(_models.MODEL_NAMES.index(model), jnp.int32),
    )
    data, z, n_contact_start = jax.device_get(_compiled_prepass(options)(data))
    if n_contact_start < MIN_CONTACT_POINTS:
        raise ValueError(
            f"{owner}: only {int(n_contact_start)} of {int(valid.sum())} points lie beyond the start contact point "
            f"({float(data.contact_point):.6g} m); at least {MIN_CONTACT_POINTS} points in contact are needed"
        )
    selected = np.asarray(data.mask) > 0
    parameters = _parameters(options)
    if np.count_nonzero(selected) <= len(parameters):
        raise ValueError(
            f"{owner}: {np.count_nonzero(selected)} points in the fit range cannot determine {len(parameters)} "
            "parameters; widen max_indentation/max_force/tip_position_range"
        )
    # the last pass on the selected points only (so that N, the degrees of freedom and the intervals are
    # right), padded with masked points to a power of two so that curves of similar length share one program
    n_selected = int(np.count_nonzero(selected))
    sub = data._replace(
        **{
            k: jnp.asarray(
                _pad(np.asarray(getattr(data, k))[selected], _bucket(n_selected), masked=k in _MASKS)
            )
            for k in ("tip_position", "force", "valid", "mask", "inv_sigma")
        }
    )
    initial = {p.name: p.value(z[i]) for i, p in enumerate(parameters)}
    fit = least_squares(
        _residual,
        parameters,
        initial,
        sub,
        absolute_sigma=absolute_sigma,
        confidence_level=confidence_level,
        throw=throw,
        n_points=n_selected,
    )
    fit = _result_in_si(fit, _si_scales(options, sub))
    E = fit.params["E"]
    cp = fit.params.get("contact_point", float(data.contact_point))
    b = fit.params.get("baseline", float(data.baseline))
    s = fit.params.get("baseline_tilt", 0.0)
    stderr = {n: fit.stderr.get(n, 0.0) for n in ("E", "contact_point", "baseline", "baseline_tilt")}
    params_si = tuple(jnp.asarray(v, _F64) for v in (E, cp, b, s))
    n, n_contact, r2, rel_rms, trend, inside, runs_z = (
        np.asarray(v).item() for v in jax.device_get(_compiled_quality(params_si, sub))
    )
    relative_stderr = stderr["E"] / E if E > 0 else math.inf
    trustworthy, reason = _judge(fit.converged, n_contact, r2, trend, inside, relative_stderr)
    quality = IndentationQuality(
        n_points=int(n),
        n_contact=int(n_contact),
        r_squared=float(r2),
        relative_rms=float(rel_rms),
        modulus_trend=float(trend),
        residual_runs_z=float(runs_z),
        contact_point_inside=bool(inside),
        converged=fit.converged,
        relative_stderr=float(relative_stderr),
        trustworthy=trustworthy,
        reason=reason,
    )
    return IndentationFit(
        E=float(E),
        E_stderr=float(stderr["E"]),
        contact_point=float(cp),
        contact_point_stderr=float(stderr["contact_point"]),
        baseline=float(b),
        baseline_stderr=float(stderr["baseline"]),
        baseline_tilt=float(s),
        baseline_tilt_stderr=float(stderr["baseline_tilt"]),
        result=fit,
        model=model,
        nu=float(nu),
        geometry={entry.geometry: geometry},
        tip_position=x,
        force=f,
        fit_mask=selected[: x.size],
        weight_contact_point=float(weight_contact_point or 0.0),
        quality=quality,
    )


# --------------------------------------------------------------------------------------------------------
# force maps
# --------------------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class IndentationMapFit:
    """Result of :func:`fit_indentation_map`: one entry per curve (NumPy arrays of shape (n_curves,), SI).

    Attributes:
        E, E_stderr, contact_point, contact_point_stderr, baseline, baseline_stderr, baseline_tilt,
            baseline_tilt_stderr: as in :class:`IndentationFit` (standard errors from the Gauss–Newton
            covariance at each optimum; ``inf`` for a parameter the curve does not determine).
        result: :class:`jaxprint.results.RESULTS` (batched) per curve; converged: ``result == successful``.
        steps: optimiser steps of the last pass.
        n_points, n_contact, r_squared, relative_rms, modulus_trend, residual_runs_z, contact_point_inside,
            trustworthy,
            reasons: the :class:`IndentationQuality` fields per curve (``reasons``: a tuple of strings).
        model, nu, geometry, weight_contact_point: the settings.
    """

    E: np.ndarray
    E_stderr: np.ndarray
    contact_point: np.ndarray
    contact_point_stderr: np.ndarray
    baseline: np.ndarray
    baseline_stderr: np.ndarray
    baseline_tilt: np.ndarray
    baseline_tilt_stderr: np.ndarray
    result: RESULTS
    converged: np.ndarray
    steps: np.ndarray
    n_points: np.ndarray
    n_contact: np.ndarray
    r_squared: np.ndarray
    relative_rms: np.ndarray
    modulus_trend: np.ndarray
    residual_runs_z: np.ndarray
    contact_point_inside: np.ndarray
    trustworthy: np.ndarray
    reasons: tuple
    model: str
    nu: float
    geometry: dict
    weight_contact_point: float

    def predict(self, index: int, tip_position) -> np.ndarray:
        """F_model [N] of curve ``index`` at the tip positions [m]."""
        x = np.asarray(tip_position, np.float64)
        delta = self.contact_point[index] - x
        F = _models.indentation_force(self.model, delta, self.E[index], nu=self.nu, **self.geometry)
        return (
            np.asarray(F) + self.baseline[index] + self.baseline_tilt[index] * (x - self.contact_point[index])
        )


def _map_one(options: _Options, absolute_sigma, data: _Curve):
    """Everything of one curve of a map (vmapped): the passes, the last fit, its covariance and quality."""
    data, z, n_contact_start = _prepass(options, data)
    parameters = _parameters(options)
    core = least_squares_core(_residual, parameters, z, data)
    params_si = _to_si(options, core.z, data)
    # Gauss–Newton covariance as least_squares computes it (pinv of JᵀJ; infinite error along discarded
    # directions), with N = the points in the fit range
    jac, r = core.jacobian, core.residual
    n = jnp.sum(data.mask)
    dof = n - len(parameters)
    rss = jnp.sum(r**2)
    scale2 = jnp.where(absolute_sigma, 1.0, rss / jnp.where(dof > 0, dof, jnp.nan))
    jtj = jac.T @ jac
    eigenvalues, vectors = jnp.linalg.eigh(jtj)
    discarded = eigenvalues <= PINV_RCOND * jnp.maximum(jnp.max(eigenvalues), 0.0)
    inverse = jnp.where(discarded, 0.0, 1.0 / jnp.where(discarded, 1.0, eigenvalues))
    cov_z = scale2 * (vectors * inverse) @ vectors.T
    undetermined = jnp.any((jnp.abs(vectors) > UNDETERMINED_SHARE) & discarded[None, :], axis=1)
    se_z = jnp.where(undetermined, jnp.inf, jnp.sqrt(jnp.clip(jnp.diag(cov_z), 0.0, None)))
    E, cp, b, s = params_si
    factors = {
        "E": E,
        "contact_point": data.length_scale,
        "baseline": data.force_scale,
        "baseline_tilt": data.force_scale / data.length_scale,
    }
    stderr = {p.name: factors[p.name] * se_z[i] for i, p in enumerate(parameters)}
    quality = _quality_numbers(params_si, data)
    return params_si, stderr, core.result, core.steps, quality, n_contact_start


#: the fields of ``_Curve`` that mark padding (0 there); the others repeat their first entry
_MASKS = ("valid", "mask")


def _bucket(n: int) -> int:
    """The padded length of a curve of ``n`` points: the next power of two, at least 256."""
    return 1 << max(int(n - 1).bit_length(), 8)


def _pad(values: np.ndarray, size: int, masked: bool = False) -> np.ndarray:
    """``values`` (1-d) padded to ``size``: with 0 for a mask, else with its first entry (finite, harmless)."""
    values = np.asarray(values, np.float64)
    out = np.zeros(size) if masked else np.full(size, values[0])
    out[: values.size] = values
    return out


#: curves per vmapped batch of :func:`fit_indentation_map` (maps with more curves are fitted in chunks)
MAP_CHUNK = 64


@functools.lru_cache(maxsize=32)
def _compiled_map(options: _Options):
    return jax.jit(jax.vmap(functools.partial(_map_one, options), in_axes=(None, _MAP_AXES)))


def _per_curve(owner, name, value, n_curves, unit):
    """A scalar, None or one value per curve → (array of shape (n_curves,), given)."""
    if value is None:
        return np.zeros(n_curves), False
    arr = (
        np.broadcast_to(np.asarray(value, np.float64), (n_curves,))
        if np.ndim(value) == 0
        else np.asarray(value, np.float64)
    )
    if arr.shape != (n_curves,):
        raise ValueError(
            f"{owner}: '{name}' must be a scalar or have one value per curve ({n_curves}), got {arr.shape}"
        )
    check_value(owner, name, arr, unit=unit)
    return arr, True


def fit_indentation_map(
    curves_tip_position: Sequence,
    curves_force: Sequence,
    *,
    model: str = "paraboloid",
    tip_radius: float | None = None,
    half_angle: float | None = None,
    nu: float = 0.5,
    contact_point=None,
    baseline=None,
    fit_contact_point: bool = True,
    fit_baseline: bool = True,
    fit_baseline_tilt: bool = False,
    max_indentation: float | None = None,
    min_indentation: float | None = None,
    max_force: float | None = None,
    tip_position_range: tuple | None = None,
    weight_contact_point: float | None = None,
    sigma=None,
) -> IndentationMapFit:
    """Fit every curve of a force map with :func:`fit_indentation_curve`'s model and options in one jitted,
    vmapped program (curves padded to one length with a mask; masked residuals are zero).

    Args:
        curves_tip_position, curves_force: sequences of 1-d arrays [m], [N] (one per curve; lengths may differ).
        contact_point, baseline: ``None``, a scalar, or one start (or fixed) value per curve.
        sigma: ``None``, a scalar [N], or one scalar or array per curve.
        The other options as in :func:`fit_indentation_curve` (the same for every curve).

    Returns:
        :class:`IndentationMapFit`. A curve that cannot be fitted (too few points in contact, no convergence)
        does not stop the others: it gets its ``result`` and ``trustworthy = False`` with the reason.

    Raises:
        ValueError: invalid options (as :func:`fit_indentation_curve`), non-finite or constant data (naming the
        curve), mismatched shapes.
    """
    owner = "fit_indentation_map"
    warn_if_float32(owner)
    entry, geometry = _check_options(
        owner,
        model,
        nu,
        tip_radius,
        half_angle,
        min_indentation,
        max_indentation,
        max_force,
        weight_contact_point,
        tip_position_range,
        fit_contact_point,
        contact_point,
    )
    relative = min_indentation is not None or max_indentation is not None or max_force is not None
    xs, fs = list(curves_tip_position), list(curves_force)
    if len(xs) != len(fs) or not xs:
        raise ValueError(
            f"{owner}: need the same number (>= 1) of tip-position and force curves, got {len(xs)} "
            f"and {len(fs)}"
        )
    n_curves = len(xs)
    cps, cp_given = _per_curve(owner, "contact_point", contact_point, n_curves, "m")
    bls, bl_given = _per_curve(owner, "baseline", baseline, n_curves, "N")
    if sigma is None or np.ndim(sigma) == 0:
        sigmas = [sigma] * n_curves
    else:
        sigmas = list(sigma)
        if len(sigmas) != n_curves:
            raise ValueError(f"{owner}: 'sigma' must be None, a scalar or one entry per curve ({n_curves})")
    absolute_sigma = sigma is not None
    checked, spans, force_spans = [], np.zeros(n_curves), np.zeros(n_curves)
    for i, (x, f) in enumerate(zip(xs, fs, strict=True)):
        label = f"curve {i}: "
        x, f = _curve_arrays(owner, x, f, label)
        keep = _absolute_range(x, tip_position_range)
        spans[i], force_spans[i] = _scales(owner, x, f, keep, label)
        inv, _ = _inv_sigma(owner, sigmas[i], x.size, force_spans[i], label)
        checked.append((x, f, keep, inv))
    options = _options(
        fit_contact_point,
        fit_baseline,
        fit_baseline_tilt,
        contact_point if cp_given else None,
        baseline if bl_given else None,
        relative,
    )

    def column(v, rows):
        return jnp.asarray(np.broadcast_to(np.asarray(v, np.float64), (n_curves,))[rows])

    # Chunks of MAP_CHUNK curves of similar length (sorted by length, each chunk padded to its longest curve
    # rounded up to a power of two, the last chunk filled with copies of its last curve): a vmapped
    # Levenberg–Marquardt loop runs until its slowest curve has converged, and every curve costs the padded
    # length, so one batch of all curves spends most of its time on padding and on finished curves (measured:
    # 61 ms per curve for 1000 curves in one batch against 21 ms in a loop, benchmarks/afm_fit.py). Each
    # (chunk, length) shape compiles once.
    order = np.argsort([x.size for x, _, _, _ in checked], kind="stable")
    compiled = _compiled_map(options)
    pieces = []
    for start in range(0, n_curves, MAP_CHUNK):
        rows = order[start : start + MAP_CHUNK]
        rows = (
            np.concatenate([rows, np.full(MAP_CHUNK - rows.size, rows[-1])]) if n_curves > MAP_CHUNK else rows
        )
        length = 1 << max(int(max(checked[i][0].size for i in rows) - 1).bit_length(), 8)
        fields = {k: np.zeros((rows.size, length)) for k in ("tip_position", "force", "valid", "inv_sigma")}
        for j, i in enumerate(rows):
            x, f, keep, inv = checked[i]
            m = x.size
            fields["tip_position"][j, :m], fields["tip_position"][j, m:] = x, x[0]
            fields["force"][j, :m], fields["force"][j, m:] = f, f[0]
            fields["valid"][j, :m] = keep
            fields["inv_sigma"][j, :m], fields["inv_sigma"][j, m:] = inv, inv[0]
        data = _Curve(
            tip_position=jnp.asarray(fields["tip_position"]),
            force=jnp.asarray(fields["force"]),
            valid=jnp.asarray(fields["valid"]),
            mask=jnp.asarray(fields["valid"]),
            inv_sigma=jnp.asarray(fields["inv_sigma"]),
            nu=column(nu, rows),
            geometry=column(geometry, rows),
            length_scale=column(spans, rows),
            force_scale=column(force_spans, rows),
            contact_point=column(cps, rows),
            baseline=column(bls, rows),
            weight_contact_point=column(weight_contact_point or 0.0, rows),
            min_indentation=column(-math.inf if min_indentation is None else min_indentation, rows),
            max_indentation=column(math.inf if max_indentation is None else max_indentation, rows),
            max_force=column(math.inf if max_force is None else max_force, rows),
            model_index=jnp.asarray(_models.MODEL_NAMES.index(model), jnp.int32),
        )
        pieces.append(jax.device_get(compiled(jnp.asarray(absolute_sigma), data)))
    # back to the caller's order (the padding copies dropped)
    place = np.empty(n_curves, int)
    place[order] = np.arange(n_curves)
    out = jax.tree_util.tree_map(
        lambda *leaves: np.concatenate([np.atleast_1d(v) for v in leaves])[place], *pieces
    )
    (E, cp, b, s), stderr, result, steps, quality, n_contact_start = out
    n, n_contact, r2, rel_rms, trend, inside, runs_z = (np.asarray(q) for q in quality)
    E, cp, b, s = (np.asarray(v, np.float64) for v in (E, cp, b, s))
    zeros = np.zeros(n_curves)
    se = {
        k: np.asarray(stderr[k], np.float64) if k in stderr else zeros
        for k in ("E", "contact_point", "baseline", "baseline_tilt")
    }
    converged = np.asarray(result == RESULTS.successful)
    enough = np.asarray(n_contact_start) >= MIN_CONTACT_POINTS
    with np.errstate(divide="ignore", invalid="ignore"):
        relative = np.where(E > 0, se["E"] / E, np.inf)
    trust, reasons = [], []
    for i in range(n_curves):
        ok, why = _judge(bool(converged[i]), n_contact[i], r2[i], trend[i], bool(inside[i]), relative[i])
        if not enough[i]:
            ok = False
            why = (
                f"only {int(n_contact_start[i])} points in contact at the start (< {MIN_CONTACT_POINTS})"
                + ("" if why == "ok" else "; " + why)
            )
        trust.append(ok)
        reasons.append(why)
    return IndentationMapFit(
        E=E,
        E_stderr=se["E"],
        contact_point=cp,
        contact_point_stderr=se["contact_point"],
        baseline=b,
        baseline_stderr=se["baseline"],
        baseline_tilt=s,
        baseline_tilt_stderr=se["baseline_tilt"],
        result=result,
        converged=converged,
        steps=np.asarray(steps),
        n_points=np.asarray(n).astype(int),
        n_contact=np.asarray(n_contact).astype(int),
        r_squared=np.asarray(r2),
        relative_rms=np.asarray(rel_rms),
        modulus_trend=np.asarray(trend),
        residual_runs_z=np.asarray(runs_z),
        contact_point_inside=np.asarray(inside, bool),
        trustworthy=np.asarray(trust, bool),
        reasons=tuple(reasons),
        model=model,
        nu=float(nu),
        geometry={entry.geometry: geometry},
        weight_contact_point=float(weight_contact_point or 0.0),
    )
