"""Preprocessing of AFM force curves: a pure pipeline of named, recorded steps (numpy/scipy only).

A step is a :class:`Step`: a callable that takes a :class:`Preprocessed` and returns a new one, with its name,
its parameters and what it found appended to ``steps``. Steps are made by small factories
(:func:`approach_only`, :func:`baseline`, :func:`contact_point`, :func:`smooth`, :func:`fit_range`), so a
pipeline is a list, applied by :func:`preprocess`::

    pre = preprocess(curve, [approach_only(), baseline(tilt=True), contact_point("baseline_fit")])

Nothing is changed in place. The tip position is never shifted: the contact estimate is kept apart, as
``contact_point`` [m] in the same tip-position coordinates, and the indentation is ``contact_point − z``.

The contact point estimated here only *starts* the final fit (``jaxprint.fit.afm``, which takes the arrays
``tip_position`` [m], ``force`` [N] and a start ``contact_point`` [m]): that fit treats the contact point as a
free parameter, as nanite does.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import Literal, NamedTuple

import numpy as np

from .readers import APPROACH, ForceCurve

__all__ = [
    "Preprocessed",
    "Step",
    "preprocess",
    "approach_only",
    "baseline",
    "contact_point",
    "smooth",
    "fit_range",
    "DEFAULT_STEPS",
    "CONTACT_METHODS",
]

CONTACT_METHODS = ("deviation", "variance_ratio", "baseline_fit")
SMOOTH_METHODS = ("savgol", "median")
#: MAD -> standard deviation of a normal distribution.
MAD_TO_SIGMA = 1.482602218505602
#: Tukey's bisquare tuning constant (95 % efficiency at the normal distribution).
BISQUARE_C = 4.685
#: Fewest points a baseline window may hold.
MIN_WINDOW_POINTS = 5
#: Candidate contact points of the coarse scan of "baseline_fit" (refined by a bounded Brent search after).
BASELINE_FIT_GRID = 256


class Preprocessed(NamedTuple):
    """A force curve part-way through preprocessing, and the record of how it got there.

    Attributes:
        curve: the processed :class:`ForceCurve` (force baseline-corrected once a :func:`baseline` step ran).
        contact_point: [m] tip position of the contact estimate (``nan`` until a :func:`contact_point` step).
        baseline: [N] the force offset removed, summed over the baseline steps. The force removed at tip
            position ``z`` is ``baseline + tilt·z``.
        tilt: [N/m] slope of the removed baseline in tip position (0 without tilt correction).
        steps: ``((name, {parameters}, {results}), ...)`` in the order applied.
    """

    curve: ForceCurve
    contact_point: float
    baseline: float
    tilt: float
    steps: tuple

    @classmethod
    def from_curve(cls, curve: ForceCurve) -> Preprocessed:
        """The start of a pipeline: ``curve`` untouched, no contact estimate, nothing removed."""
        _check_curve(curve, "preprocess")
        return cls(curve=curve, contact_point=math.nan, baseline=0.0, tilt=0.0, steps=())

    def indentation(self) -> np.ndarray:
        """δ = contact_point − tip_position [m] (positive in contact; ``nan`` without a contact estimate)."""
        return self.contact_point - self.curve.tip_position


class Step(NamedTuple):
    """One named preprocessing step: ``step(state) -> new state`` (made by the factories of this module).

    ``function(state, **parameters)`` returns ``(new state, results dict)``; calling the step appends
    ``(name, parameters, results)`` to the new state's ``steps``.
    """

    name: str
    parameters: dict
    function: Callable

    def __call__(self, state: Preprocessed) -> Preprocessed:
        if isinstance(state, ForceCurve):
            state = Preprocessed.from_curve(state)
        if not isinstance(state, Preprocessed):
            raise ValueError(
                f"{self.name}: expected a Preprocessed or a ForceCurve, got {type(state).__name__}"
            )
        new, results = self.function(state, **self.parameters)
        return new._replace(steps=state.steps + ((self.name, dict(self.parameters), results),))


# =========================================================================================== checks


def _check_curve(curve, owner: str) -> None:
    if not isinstance(curve, ForceCurve):
        raise ValueError(f"{owner}: expected a ForceCurve, got {type(curve).__name__}")
    n = curve.force.shape
    if curve.force.ndim != 1 or curve.tip_position.shape != n or curve.segment.shape != n:
        raise ValueError(
            f"{owner}: tip_position, force and segment must be 1-D arrays of one length, got shapes "
            f"{curve.tip_position.shape}, {curve.force.shape}, {curve.segment.shape}"
        )
    if not (np.all(np.isfinite(curve.force)) and np.all(np.isfinite(curve.tip_position))):
        raise ValueError(f"{owner}: tip_position and force must be finite")


def _check_range(
    owner: str, name: str, value, low=None, high=None, *, low_open=True, high_open=True, unit=""
):
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ValueError(f"{owner}: parameter '{name}' must be a number, got {value!r}")
    value = float(value)
    ok = math.isfinite(value)
    if low is not None:
        ok &= value > low if low_open else value >= low
    if high is not None:
        ok &= value < high if high_open else value <= high
    if not ok:
        lo = "(" if low_open or low is None else "["
        hi = ")" if high_open or high is None else "]"
        valid = f"{lo}{'-inf' if low is None else f'{low:g}'}, {'inf' if high is None else f'{high:g}'}{hi}"
        raise ValueError(
            f"{owner}: parameter '{name}' = {value!r} is outside the valid range {valid}{' ' + unit if unit else ''}"
        )
    return value


def _check_int(owner: str, name: str, value, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
        raise ValueError(f"{owner}: parameter '{name}' = {value!r} must be an integer >= {low}")
    return int(value)


def _far_window(tip: np.ndarray, fraction: float, owner: str) -> np.ndarray:
    """Boolean mask of the points within ``fraction`` of the tip-position range from the far (top) end."""
    top, bottom = float(np.max(tip)), float(np.min(tip))
    mask = tip >= top - fraction * (top - bottom)
    if int(mask.sum()) < MIN_WINDOW_POINTS:
        raise ValueError(
            f"{owner}: only {int(mask.sum())} points lie in the top {fraction:g} of the tip-position range; "
            f"need at least {MIN_WINDOW_POINTS} (raise 'fraction')"
        )
    return mask


def _robust_fit(x: np.ndarray, y: np.ndarray, with_slope: bool) -> tuple[float, float, float]:
    """Bisquare (Tukey) M-estimate of ``y ≈ a + s·x`` (``s = 0`` unless ``with_slope``) by iteratively
    reweighted least squares from the ordinary fit. Returns ``(a, s, σ)`` with σ = 1.4826·MAD of the
    residuals (the robust noise level)."""
    x0 = float(np.mean(x)) if with_slope else 0.0
    scale_x = float(np.ptp(x)) or 1.0
    design = np.column_stack([np.ones_like(x), (x - x0) / scale_x]) if with_slope else np.ones((x.size, 1))
    weights = np.ones_like(y)
    coefficients = np.zeros(design.shape[1])
    for _ in range(50):
        root = np.sqrt(weights)
        new = np.linalg.lstsq(design * root[:, None], y * root, rcond=None)[0]
        residual = y - design @ new
        sigma = MAD_TO_SIGMA * float(np.median(np.abs(residual - np.median(residual))))
        converged = np.allclose(new, coefficients, rtol=1e-10, atol=1e-12 * (float(np.std(y)) + 1e-300))
        coefficients = new
        if sigma == 0.0 or converged:
            break
        u = residual / (BISQUARE_C * sigma)
        weights = np.where(np.abs(u) < 1.0, (1.0 - u**2) ** 2, 0.0)
    residual = y - design @ coefficients
    sigma = MAD_TO_SIGMA * float(np.median(np.abs(residual - np.median(residual))))
    if sigma == 0.0:  # quantised data: fall back to the standard deviation
        sigma = float(np.std(residual))
    slope = float(coefficients[1]) / scale_x if with_slope else 0.0
    offset = float(coefficients[0]) - slope * x0
    return offset, slope, sigma


def _scan(curve: ForceCurve) -> np.ndarray:
    """Indices of the approach (all points if there is no approach segment), ordered from the far end
    (largest tip position) towards the sample, up to and including the force maximum."""
    idx = np.flatnonzero(curve.segment == APPROACH)
    if idx.size == 0:
        idx = np.arange(curve.size)
    if curve.tip_position[idx[0]] < curve.tip_position[idx[-1]]:
        idx = idx[::-1]
    end = int(np.argmax(curve.force[idx]))
    return idx[: end + 1]


# =========================================================================================== steps


def _approach_only(state: Preprocessed):
    curve = state.curve.approach()
    if curve.size == 0:
        raise ValueError("approach_only: the curve has no approach points (segment 0)")
    return state._replace(curve=curve), {"n_points": curve.size, "n_removed": state.curve.size - curve.size}


def approach_only() -> Step:
    """Keep the approach segment (segment 0) only."""
    return Step("approach_only", {}, _approach_only)


def _baseline(state: Preprocessed, *, fraction: float, tilt: bool):
    curve = state.curve
    window = _far_window(curve.tip_position, fraction, "baseline")
    z, force = curve.tip_position[window], curve.force[window]
    offset, slope, sigma = _robust_fit(z, force, tilt)
    removed = offset + slope * curve.tip_position
    new_curve = curve._replace(force=curve.force - removed)
    z_edge = float(np.min(z))
    results = {
        "offset": offset,
        "tilt": slope,
        "force_at_window_edge": offset + slope * z_edge,
        "noise": sigma,
        "n_points": int(window.sum()),
        "window": (z_edge, float(np.max(z))),
    }
    new = state._replace(curve=new_curve, baseline=state.baseline + offset, tilt=state.tilt + slope)
    return new, results


def baseline(fraction: float = 0.2, tilt: bool = False) -> Step:
    """Remove the force baseline, fitted robustly to the part of the curve far from contact.

    The window is the points whose tip position lies within ``fraction`` of the tip-position range from its
    far (top) end: there the tip touches nothing. A Tukey-bisquare M-estimate (robust to spikes and to a few
    contact points creeping in) gives a constant, or with ``tilt=True`` a line ``offset + tilt·z`` in tip
    position (a virtual deflection, e.g. from the laser's interference), which is subtracted from every
    point (extrapolated into contact). Results: ``offset`` [N], ``tilt`` [N/m], ``noise`` [N] (1.4826·MAD of
    the window's residuals), ``force_at_window_edge`` [N], the window [m] and its number of points.

    Args:
        fraction: share of the tip-position range used, in (0, 1).
        tilt: also fit and remove a slope.
    """
    fraction = _check_range("baseline", "fraction", fraction, 0.0, 1.0)
    if not isinstance(tilt, bool):
        raise ValueError(f"baseline: parameter 'tilt' must be True or False, got {tilt!r}")
    return Step("baseline", {"fraction": fraction, "tilt": tilt}, _baseline)


def _contact_deviation(curve: ForceCurve, idx: np.ndarray, *, fraction: float, threshold: float):
    force = curve.force[idx]
    window = _far_window(curve.tip_position[idx], fraction, "contact_point")
    level, _, sigma = _robust_fit(curve.tip_position[idx][window], force[window], False)
    above = force - level > threshold * sigma
    if not above[-1]:
        raise ValueError(
            f"contact_point: the force never rises {threshold:g}·σ = {threshold * sigma:.3g} N above the baseline "
            "before its maximum: no contact found"
        )
    below = np.flatnonzero(~above)
    first = int(below[-1]) + 1 if below.size else 0
    return int(idx[first]), {"noise": sigma, "level": level, "threshold_force": threshold * sigma}


def _windowed_variance(y: np.ndarray, width: int) -> np.ndarray:
    """Population variance of every run ``y[j : j + width]`` (j = 0 … n − width), from cumulative sums."""
    c1 = np.concatenate([[0.0], np.cumsum(y)])
    c2 = np.concatenate([[0.0], np.cumsum(y * y)])
    s1 = c1[width:] - c1[:-width]
    s2 = c2[width:] - c2[:-width]
    return np.maximum(s2 / width - (s1 / width) ** 2, 0.0)


def _contact_variance_ratio(curve: ForceCurve, idx: np.ndarray, *, window: int | None):
    force = curve.force[idx]
    n = force.size
    width = max(2 * MIN_WINDOW_POINTS, n // 30) if window is None else window
    if n < 2 * width + 1:
        raise ValueError(
            f"contact_point: variance_ratio needs at least 2·window + 1 = {2 * width + 1} approach points up to "
            f"the force maximum, got {n} (lower 'window')"
        )
    y = (force - np.mean(force)) / (np.std(force) or 1.0)
    var = _windowed_variance(y, width)  # var[j] = variance of y[j : j + width]
    candidates = np.arange(width, n - width + 1)  # before: y[i - width : i], after: y[i : i + width]
    before = var[candidates - width]
    after = var[candidates]
    floor = 1e-12 * float(np.max(var))  # a constant (quantised) stretch has zero variance
    ratio = after / np.maximum(before, floor)
    best = int(candidates[int(np.argmax(ratio))])
    return int(idx[best]), {"window": width, "max_ratio": float(np.max(ratio))}


def _piecewise_sse(u: np.ndarray, y: np.ndarray, c: np.ndarray, exponent: float, tilt: bool):
    """Least-squares SSE and coefficients of y ≈ b (+ m·u) + A·max(c − u, 0)^p for each candidate c (A ≥ 0)."""
    g = np.maximum(c[:, None] - u[None, :], 0.0) ** exponent  # (k, n)
    columns = [np.ones_like(g), g] if not tilt else [np.ones_like(g), np.broadcast_to(u, g.shape), g]
    x = np.stack(columns, axis=-1)  # (k, n, q)
    gram = np.einsum("knq,knr->kqr", x, x)
    rhs = np.einsum("knq,n->kq", x, y)
    # constant (+ line) alone, for candidates whose best amplitude is negative or degenerate
    base = np.stack(columns[:-1], axis=-1)
    base_coef = np.linalg.lstsq(base[0], y, rcond=None)[0]
    base_sse = float(np.sum((y - base[0] @ base_coef) ** 2))
    ridge = 1e-12 * np.trace(gram, axis1=1, axis2=2)[:, None, None] * np.eye(gram.shape[-1])
    coef = np.linalg.solve(gram + ridge, rhs[..., None])[..., 0]
    sse = np.sum((y[None, :] - np.einsum("knq,kq->kn", x, coef)) ** 2, axis=1)
    bad = (coef[:, -1] <= 0.0) | ~np.isfinite(sse)
    sse = np.where(bad, base_sse, sse)
    return sse, coef


def _contact_baseline_fit(curve: ForceCurve, idx: np.ndarray, *, exponent: float, tilt: bool):
    from scipy.optimize import minimize_scalar

    z = curve.tip_position[idx]
    force = curve.force[idx]
    if z.size < 8:
        raise ValueError(f"contact_point: baseline_fit needs at least 8 approach points, got {z.size}")
    top, bottom = float(np.max(z)), float(np.min(z))
    span = top - bottom
    if span <= 0:
        raise ValueError("contact_point: the tip position does not change along the approach")
    u = (z - bottom) / span  # 0 at the deepest point, 1 at the far end
    y_scale = float(np.std(force)) or 1.0
    y = (force - float(np.mean(force))) / y_scale
    grid = np.linspace(0.0, 1.0, BASELINE_FIT_GRID)
    chunk = max(1, int(2_000_000 // max(u.size, 1)))
    sse = np.concatenate(
        [_piecewise_sse(u, y, grid[i : i + chunk], exponent, tilt)[0] for i in range(0, grid.size, chunk)]
    )
    k = int(np.argmin(sse))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]

    def objective(c):
        return float(_piecewise_sse(u, y, np.array([c]), exponent, tilt)[0][0])

    refined = minimize_scalar(objective, bounds=(lo, hi), method="bounded", options={"xatol": 1e-6})
    c = float(refined.x) if refined.fun <= sse[k] else float(grid[k])
    best_sse, coef = _piecewise_sse(u, y, np.array([c]), exponent, tilt)
    position = bottom + c * span
    nearest = int(idx[int(np.argmin(np.abs(z - position)))])
    amplitude = float(coef[0, -1]) * y_scale / span**exponent
    results = {
        "exponent": exponent,
        "amplitude": amplitude,
        "rms": math.sqrt(float(best_sse[0]) / z.size) * y_scale,
    }
    return position, nearest, results


def _contact_point(state: Preprocessed, *, method: str, **options):
    curve = state.curve
    idx = _scan(curve)
    if idx.size < 2 * MIN_WINDOW_POINTS:
        raise ValueError(
            f"contact_point: only {idx.size} approach points up to the force maximum; need at least "
            f"{2 * MIN_WINDOW_POINTS}"
        )
    if method == "deviation":
        index, extra = _contact_deviation(curve, idx, **options)
        position = float(curve.tip_position[index])
    elif method == "variance_ratio":
        index, extra = _contact_variance_ratio(curve, idx, **options)
        position = float(curve.tip_position[index])
    elif method == "baseline_fit":
        position, index, extra = _contact_baseline_fit(curve, idx, **options)
    else:  # checked by the factory
        raise ValueError(f"contact_point: method {method!r} is not one of {CONTACT_METHODS}")
    results = {"contact_point": position, "index": index, **extra}
    return state._replace(contact_point=position), results


def contact_point(
    method: Literal["deviation", "variance_ratio", "baseline_fit"] = "deviation",
    *,
    fraction: float | None = None,
    threshold: float | None = None,
    window: int | None = None,
    exponent: float | None = None,
    tilt: bool | None = None,
) -> Step:
    """Estimate the contact point [m] (a tip position) on the approach, scanned from the far end to the force
    maximum. The estimate starts the final fit, which frees it.

    Methods:

    * ``"deviation"`` (default): the first point, scanning from the baseline side, after which the force stays
      more than ``threshold``·σ above the baseline level for good; level and σ (1.4826·MAD) from the top
      ``fraction`` of the tip-position range. Options ``fraction`` (0.2), ``threshold`` (5). It lands
      slightly *inside* contact: where the force has grown to about ``threshold``·σ (for Hertz,
      δ ≈ (threshold·σ / A)^(2/3) past the true contact).
    * ``"variance_ratio"`` (Gavara 2016, Sci. Rep. 6:21267): the point i maximising
      var(F[i : i+N]) / var(F[i−N : i]), the variance just after over that just before. Option ``window`` N
      (points, default max(10, n/30) of the n scanned points; smaller windows let pure noise win).
    * ``"baseline_fit"``: the contact point c of the least-squares two-piece fit F = b (+ m·z) for z ≥ c and
      F = b (+ m·z) + A·(c − z)^p, A ≥ 0, for z < c (flat, or with ``tilt=True`` a line, then a power law; p =
      ``exponent``, 1.5 for a paraboloid/sphere, 2 for a cone or pyramid). b, m and A are solved exactly for
      each c; c is scanned on a grid of 256 and refined by a bounded Brent search. Unlike the others it is
      not limited to data points.

    Results: ``contact_point`` [m], ``index`` (nearest point of the current curve) and the method's
    diagnostics (``noise`` [N], ``max_ratio``, ``amplitude`` [N/m^p], ``rms`` [N], ...).
    """
    if method not in CONTACT_METHODS:
        raise ValueError(f"contact_point: method {method!r} is not one of {CONTACT_METHODS}")
    given = {
        "fraction": fraction,
        "threshold": threshold,
        "window": window,
        "exponent": exponent,
        "tilt": tilt,
    }
    allowed = {
        "deviation": ("fraction", "threshold"),
        "variance_ratio": ("window",),
        "baseline_fit": ("exponent", "tilt"),
    }[method]
    wrong = [name for name, value in given.items() if value is not None and name not in allowed]
    if wrong:
        raise ValueError(
            f"contact_point: option(s) {wrong} do not apply to method {method!r} (its options: {list(allowed)})"
        )
    options = {}
    if method == "deviation":
        options["fraction"] = _check_range(
            "contact_point", "fraction", 0.2 if fraction is None else fraction, 0, 1
        )
        options["threshold"] = _check_range(
            "contact_point", "threshold", 5.0 if threshold is None else threshold, 0
        )
    elif method == "variance_ratio":
        options["window"] = None if window is None else _check_int("contact_point", "window", window, 2)
    else:
        options["exponent"] = _check_range(
            "contact_point", "exponent", 1.5 if exponent is None else exponent, 0.0, 10.0, high_open=False
        )
        tilt = False if tilt is None else tilt
        if not isinstance(tilt, bool):
            raise ValueError(f"contact_point: parameter 'tilt' must be True or False, got {tilt!r}")
        options["tilt"] = tilt
    return Step("contact_point", {"method": method, **options}, _contact_point)


def _smooth(state: Preprocessed, *, window: int, method: str, polyorder: int | None):
    curve = state.curve
    force = curve.force.copy()
    # contiguous runs of one segment: never smooth across the turning point
    edges = np.flatnonzero(np.diff(curve.segment.astype(np.int64))) + 1
    starts = np.concatenate([[0], edges])
    stops = np.concatenate([edges, [curve.size]])
    skipped = 0
    for a, b in zip(starts, stops, strict=True):
        if b - a < window:
            skipped += 1
            continue
        run = force[a:b]
        if method == "savgol":
            from scipy.signal import savgol_filter

            force[a:b] = savgol_filter(run, window, polyorder, mode="interp")
        elif method == "median":
            from scipy.ndimage import median_filter

            force[a:b] = median_filter(run, size=window, mode="nearest")
        else:  # checked by the factory
            raise ValueError(f"smooth: method {method!r} is not one of {SMOOTH_METHODS}")
    return state._replace(curve=curve._replace(force=force)), {"runs": len(starts), "runs_too_short": skipped}


def smooth(
    window: int = 11, method: Literal["savgol", "median"] = "savgol", polyorder: int | None = None
) -> Step:
    """Smooth the force (not the tip position) within each segment.

    ``"savgol"``: Savitzky–Golay filter (scipy.signal.savgol_filter, polynomial order ``polyorder``, default 2);
    ``"median"``: moving median (scipy.ndimage.median_filter). ``window`` is an odd number of points >= 3.
    Segments shorter than the window are left as they are (counted in the results).
    """
    if method not in SMOOTH_METHODS:
        raise ValueError(f"smooth: method {method!r} is not one of {SMOOTH_METHODS}")
    window = _check_int("smooth", "window", window, 3)
    if window % 2 == 0:
        raise ValueError(f"smooth: parameter 'window' = {window} must be odd")
    if method == "savgol":
        polyorder = 2 if polyorder is None else _check_int("smooth", "polyorder", polyorder, 0)
        if polyorder >= window:
            raise ValueError(f"smooth: parameter 'polyorder' = {polyorder} must be below window = {window}")
    elif polyorder is not None:
        raise ValueError("smooth: parameter 'polyorder' applies only to method 'savgol'")
    return Step("smooth", {"window": window, "method": method, "polyorder": polyorder}, _smooth)


def _fit_range(state: Preprocessed, *, max_indentation: float | None, max_force: float | None):
    curve = state.curve
    keep = np.ones(curve.size, dtype=bool)
    if max_indentation is not None:
        if not math.isfinite(state.contact_point):
            raise ValueError(
                "fit_range: max_indentation needs a contact estimate; run contact_point(...) first"
            )
        keep &= state.contact_point - curve.tip_position <= max_indentation
    if max_force is not None:
        keep &= curve.force <= max_force
    if int(keep.sum()) < 2:
        raise ValueError(f"fit_range: only {int(keep.sum())} points are left; widen the range")
    return state._replace(curve=curve.select(keep)), {
        "n_points": int(keep.sum()),
        "n_removed": int(curve.size - keep.sum()),
    }


def fit_range(max_indentation: float | None = None, max_force: float | None = None) -> Step:
    """Keep the points up to an indentation δ = contact_point − z <= ``max_indentation`` [m] and/or with the
    (baseline-corrected) force <= ``max_force`` [N]; the non-contact points (δ < 0) stay."""
    if max_indentation is None and max_force is None:
        raise ValueError("fit_range: give max_indentation [m] and/or max_force [N]")
    if max_indentation is not None:
        max_indentation = _check_range("fit_range", "max_indentation", max_indentation, 0.0, unit="m")
    if max_force is not None:
        max_force = _check_range("fit_range", "max_force", max_force, 0.0, unit="N")
    return Step("fit_range", {"max_indentation": max_indentation, "max_force": max_force}, _fit_range)


#: approach segment, constant baseline from the top 20 % of the tip range, contact point by "deviation".
DEFAULT_STEPS = (approach_only(), baseline(), contact_point("deviation"))


def preprocess(curve: ForceCurve | Preprocessed, steps: Iterable[Callable] = DEFAULT_STEPS) -> Preprocessed:
    """Apply ``steps`` (a list of :class:`Step`, or any callables Preprocessed -> Preprocessed) in order.

    ``curve`` may be a :class:`ForceCurve` (a fresh start) or a :class:`Preprocessed` to continue from.
    Returns the final :class:`Preprocessed`, whose ``steps`` record every step's parameters and results.
    """
    state = curve if isinstance(curve, Preprocessed) else Preprocessed.from_curve(curve)
    if isinstance(steps, Step) or callable(steps):
        raise ValueError("preprocess: 'steps' must be a list of steps, e.g. [approach_only(), baseline()]")
    for number, step in enumerate(steps):
        if not callable(step):
            raise ValueError(f"preprocess: step {number} ({step!r}) is not callable")
        state = step(state)
        if not isinstance(state, Preprocessed):
            raise ValueError(f"preprocess: step {number} returned {type(state).__name__}, not a Preprocessed")
    return state
