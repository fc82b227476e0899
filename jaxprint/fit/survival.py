"""Cell survival after printing: the critical stress and its spread from viability–stress data.

Model: the thesis's Gaussian critical-stress survival (3.28) for a power-law ink (``pipe.md`` §5.2),

    ω̃(σ_max; σ_crit, ν) = ∫_0^∞ ω(σ_max, σ) p(σ) dσ,   p = N(σ_crit, ν²),

with the sharp survival ω of (3.26) (the fraction of the flow inside r_crit = (σ/σ_max) R) and ν the
**standard deviation** of the cells' critical stress. ``max_stress`` σ_max is the wall shear stress of each
print [Pa], ``viability`` the surviving fraction measured after printing (normalised to an unprinted control,
so scatter may put values slightly outside [0, 1]: [−0.5, 1.5] is accepted), ``n`` the ink's flow index (fixed, not fitted).

Fitted: ``critical_stress`` σ_crit [Pa] and ``spread`` ν [Pa] (log transforms: both positive), by
Levenberg–Marquardt on the absolute residuals ω̃(σ_max,i) − viability_i (divided by ``sigma`` when known), with
the uncertainties, intervals and criteria of :func:`jaxprint.fit.least_squares`.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .. import printing
from .._numerics import check_value
from ._least_squares import FitResult, FitResultView, Parameter, least_squares, normal_quantile, t_quantile

__all__ = ["SurvivalFit", "PARAMETERS", "fit", "initial_guess", "model"]

_OWNER = "fit.survival"
#: fitted parameters: σ_crit [Pa] and ν [Pa], both positive
PARAMETERS = (Parameter("critical_stress"), Parameter("spread"))
#: accepted range of a measured viability: a fraction with scatter (background-corrected or normalised to a
#: control, so a little below 0 or above 1); beyond it, the data are not a fraction (percent?)
_VIABILITY_RANGE = (-0.5, 1.5)
#: coarse grid of the automatic start: σ_crit over the data's stress range widened by this factor, ν/σ_crit
_START_WIDEN = 3.0
_START_RELATIVE_SPREADS = (0.03, 0.1, 0.25, 0.5, 1.0)
_START_POINTS = 24


def model(
    max_stress: Float[ArrayLike, " *shape"], critical_stress, spread, n=1.0, renormalize: bool = False
) -> Float[Array, " *shape"]:
    """ω̃(σ_max; σ_crit, ν) of thesis (3.28) for a power-law ink of flow index ``n`` [-]."""
    return printing.survival_gaussian_power_law(
        max_stress, critical_stress, spread, n, renormalize=renormalize
    )


def _prepare(max_stress, viability, n, sigma) -> dict:
    stress = np.atleast_1d(np.asarray(max_stress, dtype=float))
    alive = np.atleast_1d(np.asarray(viability, dtype=float))
    if stress.ndim != 1 or stress.shape != alive.shape:
        raise ValueError(
            f"{_OWNER}: 'max_stress' and 'viability' must be 1-D arrays of equal length, got {stress.shape} and "
            f"{alive.shape}"
        )
    check_value(_OWNER, "max_stress", stress, low=0.0, low_open=True, unit="Pa")
    if np.all(np.isfinite(alive)) and np.max(alive) > _VIABILITY_RANGE[1]:
        raise ValueError(
            f"{_OWNER}: parameter 'viability' = {float(np.max(alive))!r} is outside the valid range "
            f"[{_VIABILITY_RANGE[0]:g}, {_VIABILITY_RANGE[1]:g}]: it is the surviving fraction (divide "
            "percentages by 100)"
        )
    check_value(_OWNER, "viability", alive, low=_VIABILITY_RANGE[0], high=_VIABILITY_RANGE[1])
    n = np.broadcast_to(np.asarray(n, dtype=float), stress.shape).copy()
    check_value(_OWNER, "n", n, low=0.0, low_open=True)
    data = {"max_stress": stress, "viability": alive, "n": n}
    if sigma is not None:
        sigma = np.broadcast_to(np.asarray(sigma, dtype=float), stress.shape).copy()
        check_value(_OWNER, "sigma", sigma, low=0.0, low_open=True)
        data["sigma"] = sigma
    return data


@functools.lru_cache(maxsize=8)
def _residual_function(renormalize: bool, weighted: bool):
    """r(θ, data) (cached: a stable function compiles once per option set)."""

    def residual_fn(theta, d):
        omega = model(d["max_stress"], theta["critical_stress"], theta["spread"], d["n"], renormalize)
        r = omega - d["viability"]
        return r / d["sigma"] if weighted else r

    return residual_fn


@functools.partial(jax.jit, static_argnums=(2,))
def _grid_loss(data, grid, renormalize):
    omega = jax.vmap(
        lambda c, s: model(data["max_stress"], c, s, data["n"], renormalize) - data["viability"]
    )(grid[:, 0], grid[:, 1])
    return jnp.sum(omega**2, axis=-1)


def initial_guess(
    max_stress: Float[ArrayLike, " n"],
    viability: Float[ArrayLike, " n"],
    n: float = 1.0,
    renormalize: bool = False,
) -> dict:
    """Automatic starting values: the best point of a coarse grid of σ_crit (log-spaced over the data's stress
    range widened ×3 both ways) and ν/σ_crit in {0.03, 0.1, 0.25, 0.5, 1}, by the unweighted sum of squares."""
    data = _prepare(max_stress, viability, n, None)
    low, high = np.min(data["max_stress"]), np.max(data["max_stress"])
    critical = np.geomspace(low / _START_WIDEN, high * _START_WIDEN, _START_POINTS)
    relative = np.asarray(_START_RELATIVE_SPREADS)
    grid = np.stack(np.broadcast_arrays(critical[:, None], critical[:, None] * relative[None, :]), -1)
    grid = grid.reshape(-1, 2)
    arrays = {k: jnp.asarray(v) for k, v in data.items()}
    loss = np.asarray(_grid_loss(arrays, jnp.asarray(grid), bool(renormalize)))
    best = grid[int(np.nanargmin(loss))]
    return {"critical_stress": float(best[0]), "spread": float(best[1])}


def _coverage_warnings(max_stress: np.ndarray):
    def check(params: dict) -> list[str]:
        c, s = params["critical_stress"], params["spread"]
        low, high = float(np.min(max_stress)), float(np.max(max_stress))
        found = []
        if high < c - s:
            found.append(
                f"the data do not reach the critical stress: all max stresses ({low:.3g}…{high:.3g} Pa) lie "
                f"below σ_crit − ν = {c - s:.3g} Pa, where hardly any cell is damaged; σ_crit and ν are only "
                "bounded; print at higher stresses"
            )
        if low > c + 2 * s:
            found.append(
                f"the data miss the damage-free range: all max stresses ({low:.3g}…{high:.3g} Pa) lie above "
                f"σ_crit + 2ν = {c + 2 * s:.3g} Pa; the spread ν is poorly determined; print at lower stresses"
            )
        return found

    return check


@dataclasses.dataclass(frozen=True)
class SurvivalFit(FitResultView):
    """Fitted critical-stress distribution.

    Attributes:
        result: the statistical :class:`FitResult` (its main fields are also properties here).
        data: the fitted data (``max_stress`` [Pa], ``viability`` [-], ``n`` [-], optional ``sigma`` [-]).
        renormalize: whether the Gaussian was renormalised to σ > 0 (``pipe.md`` §5.2 [flag]).
    """

    result: FitResult
    data: dict
    renormalize: bool

    critical_stress = property(lambda self: self.result.params["critical_stress"])
    spread = property(lambda self: self.result.params["spread"])

    def predict(self, max_stress, n=None, band: float | None = 0.95):
        """ω̃ at ``max_stress`` [Pa] (flow index ``n``, default the data's first) with the limits of a ``band``
        confidence band (delta method; Student t, or normal with known ``sigma``), or ``None`` limits."""
        stress = np.atleast_1d(np.asarray(max_stress, dtype=float))
        check_value(f"{_OWNER}.predict", "max_stress", stress, low=0.0, unit="Pa")
        index = float(self.data["n"][0]) if n is None else n
        z = jnp.asarray([p.to_unconstrained(self.params[p.name]) for p in PARAMETERS])

        def omega(z_):
            c, s = (p.to_physical(z_[i]) for i, p in enumerate(PARAMETERS))
            return model(jnp.asarray(stress), c, s, index, self.renormalize)

        value = np.asarray(omega(z))
        if band is None:
            return value, None, None
        jac = np.asarray(jax.jacfwd(omega)(z))
        dtheta = np.array([p.derivative(z[i]) for i, p in enumerate(PARAMETERS)])
        cov_z = self.result.covariance / np.outer(dtheta, dtheta)
        sd = np.sqrt(np.clip(np.einsum("ij,jk,ik->i", jac, cov_z, jac), 0.0, None))
        if "sigma" in self.data:
            t = normal_quantile(0.5 + band / 2)
        else:
            t = t_quantile(0.5 + band / 2, max(self.result.dof, 1))
        return value, value - t * sd, value + t * sd

    def summary(self) -> str:
        head = (
            f"Gaussian critical stress, thesis (3.28) ({self.result.n_points} points, n = "
            f"{float(self.data['n'][0]):g}{', renormalised' if self.renormalize else ''})"
        )
        return "\n".join([head, self.result.summary()])


def fit(
    max_stress: Float[ArrayLike, " n"],
    viability: Float[ArrayLike, " n"],
    *,
    n: float = 1.0,
    sigma: Float[ArrayLike, " n"] | None = None,
    renormalize: bool = False,
    initial: dict | None = None,
    confidence_level: float = 0.95,
    profile: bool | Sequence[str] = "auto",
    throw: bool = False,
) -> SurvivalFit:
    """Fit the critical stress σ_crit and its spread ν to viability–stress data.

    Args:
        max_stress: σ_max of each print, the wall shear stress −G R/2 [Pa], > 0.
        viability: surviving fraction [-] (a fraction, not percent; scatter may leave [0, 1]: [−0.5, 1.5]).
        n: flow index of the ink [-] (scalar or one per point); 1 is Newtonian.
        sigma: standard deviation of each viability [-]; then χ² statistics (absolute uncertainties).
        renormalize: renormalise the Gaussian to σ > 0 (default off, as the thesis).
        initial: starting values (default: :func:`initial_guess`; a partial dict replaces only its entries).
        confidence_level, profile, throw: as in :func:`jaxprint.fit.least_squares`.

    Returns:
        :class:`SurvivalFit` with params (``critical_stress``, ``spread`` [Pa]), stderr, covariance, intervals,
        AIC/AICc/BIC, warnings and ``predict``. Needs float64 (``jax_enable_x64``).
    """
    if not isinstance(renormalize, bool):
        raise ValueError(f"{_OWNER}: 'renormalize' must be True or False, got {renormalize!r}")
    data = _prepare(max_stress, viability, n, sigma)
    n_points = data["max_stress"].size
    if n_points <= len(PARAMETERS):
        raise ValueError(
            f"{_OWNER}: the model has {len(PARAMETERS)} parameters but only {n_points} data points were given; "
            f"need at least {len(PARAMETERS) + 1} (more stresses)"
        )
    start = initial_guess(data["max_stress"], data["viability"], data["n"], renormalize)
    start.update(initial or {})
    unknown = sorted(set(start) - {p.name for p in PARAMETERS})
    if unknown:
        raise ValueError(f"{_OWNER}: unknown initial parameter(s) {unknown}")
    weighted = "sigma" in data
    result = least_squares(
        _residual_function(renormalize, weighted),
        PARAMETERS,
        start,
        {k: jnp.asarray(v) for k, v in data.items()},
        absolute_sigma=weighted,
        confidence_level=confidence_level,
        profile=profile,
        extra_warnings=_coverage_warnings(data["max_stress"]),
        throw=throw,
    )
    return SurvivalFit(result, data, renormalize)
