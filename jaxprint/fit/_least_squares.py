"""Weighted nonlinear least squares with autodiff Jacobians, bounded parameters and honest uncertainties.

Shared by every experiment-specific fit in :mod:`jaxprint.fit`. A fit is described by

* named parameters, each with a *transform* that maps an unconstrained value z to the physical θ so that
  bounds always hold (``"log"``: θ = e^z > 0; ``"logit"``: θ = lo + (hi − lo)/(1 + e^−z) in (lo, hi);
  ``"identity"``),
* a residual function r(θ, data) (already divided by the measurement uncertainties when they are known).

The minimisation of ½‖r‖² in z is Levenberg–Marquardt as in MINPACK (:class:`ScaledLevenbergMarquardt`:
scaled trust region, Moré's update, MINPACK's stopping tests), run as an optimistix solver in one compiled
program (Jacobians by forward-mode autodiff through the model; :func:`least_squares_core` is the traceable
part, for ``jit``/``vmap``). Every fit carries a ``result`` from :class:`jaxprint.results.RESULTS`.
Uncertainties come from the Gauss–Newton covariance at the optimum,

    cov_z = s² (JᵀJ)⁻¹,   s² = RSS/(N − p)  (unknown error scale)   or  s² = 1 (``absolute_sigma``),

with Student-t confidence intervals built in z and mapped to θ (so a log-parameter gets the asymmetric
interval that its multiplicative uncertainty implies), the delta-method standard errors/covariance in θ, and —
where the local (Wald) picture is not trustworthy — profile-likelihood intervals: θ_i is fixed on a grid, the
others are refitted, and the interval is where N ln(RSS_profile/RSS_min) stays below the χ²₁ quantile.
Information criteria assume Gaussian residuals: AIC = N ln(RSS/N) + 2k, AICc, BIC with k = p + 1 (the error
scale counts) or χ² + 2p with known uncertainties.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Mapping, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import scipy.special

from ..results import RESULTS, fail_if, raise_if_failed

__all__ = [
    "Parameter",
    "FitResult",
    "CoreSolution",
    "ScaledLevenbergMarquardt",
    "least_squares",
    "least_squares_core",
    "information_criteria",
]

#: correlation above which two parameters are reported as not separately identifiable
CORRELATION_LIMIT = 0.995
#: standard error of z (≈ relative error of a log-parameter) above which a parameter is "not constrained"
RELATIVE_ERROR_LIMIT = 0.5
#: a fit that ran out of steps still counts as converged when the remaining Gauss–Newton step is below this
#: (relative to 1 + |z|): far below any parameter's uncertainty, at the level where rounding of the loss stalls LM
STALLED_STEP_LIMIT = 1e-8
#: default Levenberg–Marquardt tolerances and step budget (see ``least_squares``; MINPACK's ftol/xtol/gtol)
DEFAULT_FTOL, DEFAULT_XTOL, DEFAULT_GTOL, DEFAULT_MAX_STEPS = 1e-10, 1e-10, 1e-10, 200
#: relative eigenvalue cut-off of the pseudo-inverse of JᵀJ, and the eigenvector component above which a
#: parameter takes part in a discarded (unidentifiable) direction and gets an infinite standard error
PINV_RCOND = 1e-13
UNDETERMINED_SHARE = 0.1


def _sigmoid(z: float) -> float:
    return 1.0 / (1.0 + math.exp(-z)) if z >= 0 else math.exp(z) / (1.0 + math.exp(z))


@dataclasses.dataclass(frozen=True)
class Parameter:
    """A fitted parameter: name, transform to its physical range, and (for ``logit``) the bounds."""

    name: str
    transform: str = "log"  # "log" | "logit" | "identity"
    lower: float = 0.0
    upper: float = 1.0

    def to_physical(self, z):
        if self.transform == "log":
            return jnp.exp(z)
        if self.transform == "logit":
            return self.lower + (self.upper - self.lower) * jax.nn.sigmoid(z)
        if self.transform == "identity":
            return z
        raise ValueError(f"parameter {self.name!r}: unknown transform {self.transform!r}")

    def value(self, z: float) -> float:
        """``to_physical`` for a plain float (no JAX dispatch)."""
        z = float(z)
        if self.transform == "log":
            return math.exp(z) if z < 709.0 else math.inf
        if self.transform == "logit":
            return self.lower + (self.upper - self.lower) * _sigmoid(z)
        return z

    def derivative(self, z: float) -> float:
        """dθ/dz at a plain float z."""
        z = float(z)
        if self.transform == "log":
            return math.exp(z) if z < 709.0 else math.inf
        if self.transform == "logit":
            u = _sigmoid(z)
            return (self.upper - self.lower) * u * (1.0 - u)
        return 1.0

    def limit(self, direction: float):
        """The physical end of the range in ``direction`` (−1 or +1); ``None`` for ±∞."""
        if self.transform == "log":
            return 0.0 if direction < 0 else None
        if self.transform == "logit":
            return self.lower if direction < 0 else self.upper
        return None

    def to_unconstrained(self, theta: float) -> float:
        if self.transform == "log":
            if not theta > 0:
                raise ValueError(f"initial value of {self.name!r} = {theta!r} must be > 0")
            return math.log(theta)
        if self.transform == "logit":
            if not self.lower < theta < self.upper:
                raise ValueError(
                    f"initial value of {self.name!r} = {theta!r} must lie in ({self.lower:g}, {self.upper:g})"
                )
            u = (theta - self.lower) / (self.upper - self.lower)
            return math.log(u / (1.0 - u))
        if self.transform == "identity":
            return float(theta)
        raise ValueError(f"parameter {self.name!r}: unknown transform {self.transform!r}")


@dataclasses.dataclass(frozen=True)
class FitResult:
    """Outcome of a least-squares fit (plain Python/NumPy values; SI units of the parameters).

    Attributes:
        params: best-fit value of each parameter.
        stderr: standard error of each parameter (delta method from the unconstrained covariance); ``inf``
            for a parameter that takes part in a direction the data do not constrain at all.
        covariance, correlation: p×p matrices in the order of ``names`` (the pseudo-inverse of JᵀJ: zero
            variance along unconstrained directions, which is right for estimable combinations such as
            predictions inside the data range).
        names: parameter names.
        confidence_intervals: (low, high) per parameter at ``confidence_level`` (Wald in the unconstrained
            variable, mapped back; replaced by the profile-likelihood interval where one was computed).
        profile_intervals: profile-likelihood intervals for the parameters flagged as not identifiable or
            when requested; a bound that the data do not limit is the end of the parameter's range (0 or
            ``None`` = ∞ for a positive parameter).
        residuals: final residual vector (in the units of the residual definition).
        rss: residual sum of squares; n_points, dof: N and N − p.
        error_scale: estimated (or, with absolute_sigma, assumed = 1) standard deviation of a residual.
        aic, aicc, bic: information criteria.
        result: an item of :class:`jaxprint.results.RESULTS`: ``successful``, ``max_steps_reached``,
            ``nonfinite`` or ``not_identifiable`` (JᵀJ numerically singular at the optimum; the parameters in the
            undetermined direction have infinite standard errors).
        converged: ``result == RESULTS.successful`` (a property); iterations: optimiser steps; evaluations:
            evaluations of the residual and its Jacobian (one forward-mode pass each: the start and every step).
        warnings: plain-language statements about identifiability and data quality.
    """

    params: dict
    stderr: dict
    covariance: np.ndarray
    correlation: np.ndarray
    names: tuple
    confidence_intervals: dict
    confidence_level: float
    profile_intervals: dict
    residuals: np.ndarray
    rss: float
    n_points: int
    dof: int
    error_scale: float
    aic: float
    aicc: float
    bic: float
    result: RESULTS
    iterations: int
    evaluations: int
    warnings: tuple

    @property
    def converged(self) -> bool:
        return bool(self.result == RESULTS.successful)

    def summary(self) -> str:
        """A readable table: parameter, value ± standard error, confidence interval."""
        width = max(len(n) for n in self.names)
        pct = f"{100 * self.confidence_level:g} %"
        lines = [f"{'parameter':<{width}}  {'value':>12}  {'std. error':>11}  {pct} interval"]
        for n in self.names:
            lo, hi = self.confidence_intervals[n]
            lo_t = "-inf" if lo is None else f"{lo:.5g}"
            hi_t = "inf" if hi is None else f"{hi:.5g}"
            lines.append(f"{n:<{width}}  {self.params[n]:>12.6g}  {self.stderr[n]:>11.3g}  [{lo_t}, {hi_t}]")
        lines.append(
            f"N = {self.n_points}, dof = {self.dof}, RSS = {self.rss:.4g}, residual scale = {self.error_scale:.3g}, "
            f"AIC = {self.aic:.2f}, BIC = {self.bic:.2f}"
        )
        lines += [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines)


class FitResultView:
    """Mixin for experiment-specific fit results with a ``result: FitResult`` field: exposes its main fields."""

    params = property(lambda self: self.result.params)
    stderr = property(lambda self: self.result.stderr)
    covariance = property(lambda self: self.result.covariance)
    correlation = property(lambda self: self.result.correlation)
    confidence_intervals = property(lambda self: self.result.confidence_intervals)
    profile_intervals = property(lambda self: self.result.profile_intervals)
    aic = property(lambda self: self.result.aic)
    aicc = property(lambda self: self.result.aicc)
    bic = property(lambda self: self.result.bic)
    warnings = property(lambda self: self.result.warnings)
    residuals = property(lambda self: self.result.residuals)


# quantiles through scipy.special (imported in 0.17 s here; scipy.stats takes 0.7 s, which every fit
# command paid at start-up): the same functions scipy.stats' t, norm and chi2 call (tested against them)
def t_quantile(p: float, dof: float) -> float:
    """Quantile of Student's t with ``dof`` degrees of freedom (``scipy.stats.t.ppf(p, dof)``)."""
    return float(scipy.special.stdtrit(dof, p))


def normal_quantile(p: float) -> float:
    """Quantile of the standard normal distribution (``scipy.stats.norm.ppf(p)``)."""
    return float(scipy.special.ndtri(p))


def chi2_quantile(p: float, dof: float) -> float:
    """Quantile of χ² with ``dof`` degrees of freedom (``scipy.stats.chi2.ppf(p, dof)``)."""
    return float(scipy.special.chdtri(dof, 1.0 - p))


def information_criteria(rss: float, n: int, p: int, absolute_sigma: bool) -> tuple[float, float, float]:
    """(AIC, AICc, BIC) for Gaussian residuals (error scale estimated unless ``absolute_sigma``)."""
    if absolute_sigma:
        k = p
        base = rss
    else:
        k = p + 1
        base = n * math.log(max(rss, 1e-300) / n)
    aic = base + 2 * k
    aicc = aic + (2 * k * (k + 1) / (n - k - 1) if n - k - 1 > 0 else math.inf)
    bic = base + k * math.log(n)
    return aic, aicc, bic


def _physical(parameters: Sequence[Parameter], z):
    return {p.name: p.to_physical(z[i]) for i, p in enumerate(parameters)}


class _ScaledLMState(eqx.Module):
    residual: jax.Array  # at the accepted point
    jacobian: jax.Array  # (N, p), at the accepted point
    diag: jax.Array  # MINPACK's scaling D: running maximum of the Jacobian's column norms
    radius: jax.Array  # trust-region radius Δ on the scaled step ‖D p‖
    first: jax.Array  # no step taken yet (the radius is then capped at the first step's length)
    terminate: jax.Array


def _value_and_jacobian(fn, y, args):
    """(r(y), ∂r/∂y) in one forward-mode pass (the primal is computed once, the p tangents batched)."""

    def both(x):
        r = fn(x, args)[0]
        return r, r

    jac, value = jax.jacfwd(both, has_aux=True)(y)
    return value, jac


def _column_norms(jac):
    norms = jnp.sqrt(jnp.sum(jac**2, axis=0))
    return jnp.where(norms > 0, norms, 1.0)


def _gradient_cosine(residual, jac):
    """max_j |J_jᵀ r| / (‖J_j‖ ‖r‖): MINPACK's gtol measure (0 at a stationary point, scale free)."""
    rnorm = jnp.sqrt(jnp.sum(residual**2))
    cosine = jnp.abs(jac.T @ residual) / (_column_norms(jac) * jnp.where(rnorm > 0, rnorm, 1.0))
    return jnp.where(rnorm > 0, jnp.max(cosine), 0.0)


def _trust_region_step(scaled_jac, residual, radius, newton_iterations: int = 12):
    """Moré's Levenberg–Marquardt step: q = −(JsᵀJs + μI)⁻¹ Jsᵀ r with μ = 0 if the Gauss–Newton step fits
    in 1.1·Δ, else the μ > 0 with ‖q(μ)‖ = Δ (Hebden–Moré Newton iteration on 1/Δ − 1/‖q(μ)‖, which is convex
    and decreasing, so it converges monotonically from μ = 0). Through the SVD Js = U S Vᵀ:
    q(μ) = V c/(S² + μ) with c = S Uᵀ(−r) — no normal equations are formed. Returns (q, μ)."""
    u, s, vt = jnp.linalg.svd(scaled_jac, full_matrices=False)
    c = s * (u.T @ -residual)
    lam = s**2

    def coefficients(mu):
        denominator = lam + mu
        return jnp.where(denominator > 0, c / jnp.where(denominator > 0, denominator, 1.0), 0.0)

    gauss_newton = jnp.sqrt(jnp.sum(coefficients(0.0) ** 2))

    def newton(_, mu):
        a = coefficients(mu)
        norm = jnp.sqrt(jnp.sum(a**2))
        denominator = lam + mu
        # d‖q‖/dμ = −Σ c²/(λ+μ)³ / ‖q‖
        slope = -jnp.sum(jnp.where(denominator > 0, a**2 / jnp.where(denominator > 0, denominator, 1.0), 0.0))
        slope = slope / jnp.where(norm > 0, norm, 1.0)
        psi = 1.0 / radius - 1.0 / jnp.where(norm > 0, norm, jnp.inf)
        dpsi = slope / jnp.where(norm > 0, norm**2, 1.0)
        return jnp.maximum(mu - psi / jnp.where(dpsi < 0, dpsi, -jnp.inf), 0.0)

    constrained = gauss_newton > 1.1 * radius
    mu = jnp.where(constrained, jax.lax.fori_loop(0, newton_iterations, newton, jnp.zeros_like(radius)), 0.0)
    return vt.T @ coefficients(mu), mu


class ScaledLevenbergMarquardt(optx.AbstractLeastSquaresSolver):
    """Levenberg–Marquardt as MINPACK's ``lmder`` does it (Moré 1978), for a 1-D array of unknowns.

    optimistix's ``LevenbergMarquardt`` damps with λ·I from λ = 1 in the raw parameters, grows its step only
    after a step whose actual reduction is ≥ 99 % of the predicted one, and stops only after an accepted step
    that changes *every* residual component by less than rtol — on the capillary benchmark 17 steps where
    MINPACK needs 5. This solver follows MINPACK instead:

    * **scaling**: the columns of J are scaled by D = the running maximum of their norms (``lmder`` mode 1),
      so the trust region bounds the scaled step ‖D p‖ and nothing depends on the parameters' units;
    * **trust region** (Moré's update): Δ₀ = 100‖D y₀‖ (capped at the first step's length), each step the
      Gauss–Newton step if it fits in Δ, else the LM step of length Δ (:func:`_trust_region_step`); with ρ
      the ratio of actual to predicted reduction of ‖r‖², Δ ← 2‖D p‖ when ρ ≥ 0.75 (or μ = 0),
      Δ ← t·min(Δ, 10‖D p‖) with t ∈ [0.1, 0.5] (MINPACK's quadratic interpolation) when ρ ≤ 0.25; the
      step is accepted when ρ ≥ 1e-4;
    * **stopping** (MINPACK's tests): ``ftol`` — the relative actual and predicted reductions of ‖r‖² of a
      step are both ≤ ftol (the loss is flat to ftol: a further step would move the parameters by ≲ √ftol
      standard errors); ``xtol`` — Δ ≤ xtol·‖D y‖; ``gtol`` — the cosine between r and every column of J is
      ≤ gtol; or r = 0.

    Every step evaluates r and J at its trial point in one forward-mode pass (a rejected step wastes the
    Jacobian, which is rare); the final state holds r and J at the solution. Wrapped by
    ``optx.least_squares``, so the solution is differentiable by the implicit function theorem.
    """

    ftol: float
    xtol: float
    gtol: float
    factor: float = 100.0
    # optimistix's solver interface asks for these; the stopping rule above does not use them
    rtol: float = 0.0
    atol: float = 0.0
    norm: Callable = optx.max_norm

    def init(self, fn, y, args, options, f_struct, aux_struct, tags):
        residual, jac = _value_and_jacobian(fn, y, args)
        diag = _column_norms(jac)
        xnorm = jnp.sqrt(jnp.sum((diag * y) ** 2))
        return _ScaledLMState(
            residual=residual,
            jacobian=jac,
            diag=diag,
            radius=self.factor * jnp.where(xnorm > 0, xnorm, 1.0),
            first=jnp.array(True),
            # nothing to do at a zero residual; nothing to be done from a non-finite start (result: nonfinite)
            terminate=(jnp.sum(residual**2) == 0) | ~jnp.isfinite(jnp.sum(residual**2)),
        )

    def step(self, fn, y, args, options, state, tags):
        r, jac, diag = state.residual, state.jacobian, state.diag
        scaled = jac / diag
        q, mu = _trust_region_step(scaled, r, state.radius)
        qnorm = jnp.sqrt(jnp.sum(q**2))
        radius = jnp.where(state.first, jnp.minimum(state.radius, qnorm), state.radius)
        trial = y + q / diag
        r_trial, jac_trial = _value_and_jacobian(fn, trial, args)
        fnorm = jnp.sqrt(jnp.sum(r**2))
        fnorm_trial = jnp.sqrt(jnp.sum(r_trial**2))
        finite = jnp.isfinite(fnorm_trial) & jnp.all(jnp.isfinite(jac_trial))
        safe_fnorm = jnp.where(fnorm > 0, fnorm, 1.0)
        # MINPACK's relative reductions of ‖r‖²: actual, predicted (‖Js q‖² + 2μ‖q‖², > 0) and the directional
        # derivative used by the interpolation of the radius
        actual = jnp.where(finite & (0.1 * fnorm_trial < fnorm), 1.0 - (fnorm_trial / safe_fnorm) ** 2, -1.0)
        model = jnp.sum((scaled @ q) ** 2) / safe_fnorm**2
        damping_term = mu * qnorm**2 / safe_fnorm**2
        predicted = model + 2.0 * damping_term
        directional = -(model + damping_term)
        ratio = jnp.where(predicted > 0, actual / jnp.where(predicted > 0, predicted, 1.0), 0.0)
        interpolated = jnp.where(
            actual >= 0, 0.5, 0.5 * directional / jnp.where(actual < 0, directional + 0.5 * actual, 1.0)
        )
        temp = jnp.where(
            (0.1 * fnorm_trial >= fnorm) | ~finite | (interpolated < 0.1), 0.1, jnp.minimum(interpolated, 0.5)
        )
        radius = jnp.where(
            ratio <= 0.25,
            temp * jnp.minimum(radius, qnorm / 0.1),
            jnp.where((mu == 0) | (ratio >= 0.75), qnorm / 0.5, radius),
        )
        accept = finite & (ratio >= 1e-4)
        new_y = jnp.where(accept, trial, y)
        new_r = jnp.where(accept, r_trial, r)
        new_jac = jnp.where(accept, jac_trial, jac)
        new_diag = jnp.where(accept, jnp.maximum(diag, _column_norms(jac_trial)), diag)
        flat = (jnp.abs(actual) <= self.ftol) & (predicted <= self.ftol) & (0.5 * ratio <= 1.0)
        small_radius = radius <= self.xtol * jnp.sqrt(jnp.sum((new_diag * new_y) ** 2))
        stationary = _gradient_cosine(new_r, new_jac) <= self.gtol
        terminate = flat | small_radius | stationary | (jnp.sum(new_r**2) == 0)
        new_state = _ScaledLMState(
            residual=new_r,
            jacobian=new_jac,
            diag=new_diag,
            radius=radius,
            first=jnp.array(False),
            terminate=terminate,
        )
        return new_y, new_state, None

    def terminate(self, fn, y, args, options, state, tags):
        return state.terminate, optx.RESULTS.successful

    def postprocess(self, fn, y, aux, args, options, state, tags, result):
        return y, aux, {}


class CoreSolution(eqx.Module):
    """What the traceable core of a fit returns (all arrays: works under ``jit`` and ``vmap``).

    Attributes:
        z: the optimum in the unconstrained variables (differentiable with respect to the data by the
            implicit function theorem, through ``optx.least_squares``).
        result: an item of :class:`jaxprint.results.RESULTS`: ``successful``, ``max_steps_reached`` (the step
            budget ran out and the remaining Gauss–Newton step is not negligible), ``nonfinite`` or
            ``not_identifiable`` (JᵀJ at the optimum is numerically singular: some parameter combination does
            not change the residuals at all).
        steps: optimiser steps; residual, jacobian: r and ∂r/∂z at ``z`` (from the solver's state: values,
            not differentiable).
    """

    z: jax.Array
    result: RESULTS
    steps: jax.Array
    residual: jax.Array
    jacobian: jax.Array

    @property
    def converged(self):
        return self.result == RESULTS.successful


def _singular(jac):
    """JᵀJ has an eigenvalue ≤ PINV_RCOND × its largest (the rule by which the covariance discards a
    direction)."""
    eigenvalues = jnp.linalg.eigvalsh(jac.T @ jac)
    return jnp.min(eigenvalues) <= PINV_RCOND * jnp.maximum(jnp.max(eigenvalues), 0.0)


def _run(residual, z0, args, ftol, xtol, gtol, max_steps):
    """optx.least_squares with the scaled LM, its outcome mapped to RESULTS (not-identifiable included)."""
    solver = ScaledLevenbergMarquardt(ftol=ftol, xtol=xtol, gtol=gtol)
    sol = optx.least_squares(residual, solver, z0, args=args, max_steps=max_steps, throw=False)
    z, r, jac = sol.value, sol.state.residual, sol.state.jacobian
    # a step budget that ran out at the optimum (the remaining Gauss–Newton step far below any uncertainty)
    # is a converged fit
    remaining = jnp.linalg.lstsq(jac, -r)[0]
    stalled = jnp.all(jnp.abs(remaining) <= STALLED_STEP_LIMIT * (1.0 + jnp.abs(z)))
    finite = jnp.all(jnp.isfinite(z)) & jnp.all(jnp.isfinite(r)) & jnp.all(jnp.isfinite(jac))
    result = RESULTS.where(
        sol.result == optx.RESULTS.successful,
        RESULTS.successful,
        RESULTS.where(
            sol.result == optx.RESULTS.nonlinear_max_steps_reached,
            RESULTS.where(stalled, RESULTS.successful, RESULTS.max_steps_reached),
            RESULTS.nonfinite,
        ),
    )
    result = fail_if(result, ~finite, RESULTS.nonfinite)
    result = fail_if(result, _singular(jac), RESULTS.not_identifiable)
    return CoreSolution(z=z, result=result, steps=sol.stats["num_steps"], residual=r, jacobian=jac)


def least_squares_core(
    residual_fn: Callable[[Mapping[str, jax.Array], object], jax.Array],
    parameters: Sequence[Parameter],
    z0,
    data,
    *,
    ftol: float = DEFAULT_FTOL,
    xtol: float = DEFAULT_XTOL,
    gtol: float = DEFAULT_GTOL,
    max_steps: int = DEFAULT_MAX_STEPS,
    throw: bool = False,
) -> CoreSolution:
    """The traceable core of :func:`least_squares`: minimise ½‖r(θ(z), data)‖² from the unconstrained start
    ``z0`` and return a :class:`CoreSolution` (optimum, ``result``, steps, r and J there). Pure JAX: use it
    under ``jit`` and ``vmap`` (e.g. many data sets at once; each fit gets its own ``result``); the
    statistics of :func:`least_squares` are computed from it in NumPy. ``throw=True`` raises at run time (also
    under ``jit``) when the result is not successful."""
    parameters = tuple(parameters)

    def residual(z, args):
        return residual_fn(_physical(parameters, z), args)

    solution = _run(residual, jnp.asarray(z0), data, ftol, xtol, gtol, max_steps)
    z = raise_if_failed(solution.z, solution.result, throw)
    return dataclasses.replace(solution, z=z) if throw else solution


@jax.jit
def _rss(r):
    return jnp.sum(r**2)


@functools.lru_cache(maxsize=128)
def _compiled(residual_fn, parameters: tuple, ftol: float, xtol: float, gtol: float, max_steps: int):
    """Jitted (fit, residual) of one residual function and parameter set, built once and reused so that
    repeated fits of the same kind of data do not recompile (``residual_fn`` must be a stable, hashable
    function, e.g. defined at module level or returned by a cached factory). The fit is one compiled program
    returning a :class:`CoreSolution` (r and J at the optimum come from the solver's state, so the forward
    model is traced once and not re-evaluated)."""

    def residual(z, args):
        return residual_fn(_physical(parameters, z), args)

    def fit(z0, args):
        return least_squares_core(
            residual_fn, parameters, z0, args, ftol=ftol, xtol=xtol, gtol=gtol, max_steps=max_steps
        )

    return residual, jax.jit(fit), jax.jit(residual)


@functools.lru_cache(maxsize=128)
def _compiled_profile(residual_fn, parameters: tuple, i: int, ftol, xtol, gtol, max_steps: int):
    """Jitted refit of all parameters but i (fixed at z_i) for the profile likelihood."""
    residual = _compiled(residual_fn, parameters, ftol, xtol, gtol, max_steps)[0]
    others = tuple(k for k in range(len(parameters)) if k != i)

    def reduced(y, args):
        zi, data = args
        full = jnp.zeros(len(parameters), dtype=y.dtype).at[jnp.asarray(others)].set(y).at[i].set(zi)
        return residual(full, data)

    solve = jax.jit(lambda y0, zi, data: _run(reduced, y0, (zi, data), ftol, xtol, gtol, max_steps).z)
    rss = jax.jit(lambda y, zi, data: jnp.sum(reduced(y, (zi, data)) ** 2))
    return others, solve, rss


def least_squares(
    residual_fn: Callable[[Mapping[str, jax.Array], object], jax.Array],
    parameters: Sequence[Parameter],
    initial: Mapping[str, float],
    data,
    *,
    absolute_sigma: bool = False,
    confidence_level: float = 0.95,
    profile: bool | Sequence[str] = "auto",
    ftol: float = DEFAULT_FTOL,
    xtol: float = DEFAULT_XTOL,
    gtol: float = DEFAULT_GTOL,
    max_steps: int = DEFAULT_MAX_STEPS,
    extra_warnings: Callable[[dict], list[str]] | None = None,
    throw: bool = False,
    n_points: int | None = None,
) -> FitResult:
    """Fit ``parameters`` so that ``residual_fn(params, data)`` is small in the least-squares sense.

    Args:
        residual_fn: maps a dict of physical parameter values and ``data`` (a PyTree of arrays) to the residual
            vector. It must be jittable and differentiable.
        parameters: the fitted parameters with their transforms.
        initial: starting values (physical units).
        absolute_sigma: residuals are already scaled by known measurement uncertainties (error scale 1).
        confidence_level: of the reported intervals.
        profile: ``"auto"`` computes profile-likelihood intervals for parameters flagged as poorly
            identified; ``True`` for all; ``False`` for none; or a list of names.
        extra_warnings: called with the best-fit params to add experiment-specific warnings.
        ftol, xtol, gtol, max_steps: the stopping rule of :class:`ScaledLevenbergMarquardt` (MINPACK's: relative
            reduction of ‖r‖², scaled step, gradient cosine) and the step budget. These small problems converge
            in 3–10 steps; a fit that used its budget is judged converged when the remaining Gauss–Newton step is
            below ``STALLED_STEP_LIMIT`` (LM can sit at the optimum rejecting steps once the loss no longer
            changes above rounding).
        throw: raise (``equinox.error_if``) instead of returning a result that is not ``RESULTS.successful``.
        n_points: the number of data points when the residual vector is padded (to reuse one compiled program
            for data of several lengths): its first ``n_points`` entries are the data, the rest are zero for
            every parameter value (masked). N, the degrees of freedom, the intervals and the information
            criteria use ``n_points``; ``residuals`` holds the first ``n_points``. Default: all entries.

    Returns:
        :class:`FitResult`; its ``result`` is ``RESULTS.successful``, ``max_steps_reached``, ``nonfinite`` or
        ``not_identifiable`` (JᵀJ numerically singular at the optimum: the parameters with a share in the
        undetermined direction get infinite standard errors), and ``converged`` is ``result == successful``.
    """
    parameters = tuple(parameters)
    names = tuple(p.name for p in parameters)
    n_par = len(parameters)
    z0 = np.asarray([p.to_unconstrained(float(initial[p.name])) for p in parameters], dtype=float)
    _, fit_z, _ = _compiled(residual_fn, parameters, ftol, xtol, gtol, max_steps)
    core = jax.device_get(fit_z(z0, data))  # one transfer of all the (small) outputs
    z, steps, r, jac_z = core.z, core.steps, core.residual, core.jacobian
    n = int(r.shape[0]) if n_points is None else int(n_points)
    if not 0 < n <= r.shape[0]:
        raise ValueError(f"fit: n_points = {n_points} must lie in [1, {r.shape[0]}] (the residual length)")
    dof = n - n_par
    if dof < 0:
        raise ValueError(f"fit: {n} data points cannot determine {n_par} parameters ({', '.join(names)})")
    jac_z = np.asarray(jac_z)
    r = np.asarray(r)
    rss = float(np.sum(r**2))
    scale2 = 1.0 if absolute_sigma else (rss / dof if dof > 0 else math.nan)
    jtj = jac_z.T @ jac_z
    cov_z = scale2 * np.linalg.pinv(jtj, rcond=PINV_RCOND, hermitian=True)
    se_z = np.sqrt(np.clip(np.diag(cov_z), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov_z / np.outer(se_z, se_z)
    # pinv gives zero variance along the directions it discards (where the data do not move the fit at all);
    # that is right for estimable combinations (predictions in the data range) but would report a parameter
    # with a share in such a direction as exactly known: its standard error is infinite instead
    eigenvalues, vectors = np.linalg.eigh(jtj)
    discarded = eigenvalues <= PINV_RCOND * max(float(np.max(eigenvalues)), 0.0)
    undetermined = np.any(np.abs(vectors[:, discarded]) > UNDETERMINED_SHARE, axis=1)
    se_z = np.where(undetermined, np.inf, se_z)
    # the optimiser's outcome decides first; then the same eigenvalue rule as the covariance's (NumPy's eigh,
    # so that an infinite standard error and not_identifiable always go together)
    optimiser_ok = bool(core.result == RESULTS.successful) or bool(core.result == RESULTS.not_identifiable)
    if optimiser_ok:
        result = RESULTS.not_identifiable if bool(np.any(discarded)) else RESULTS.successful
    else:
        result = core.result
    raise_if_failed(jnp.asarray(rss), result, throw)
    z_np = np.asarray(z)
    theta = np.array([p.value(z_np[i]) for i, p in enumerate(parameters)])
    dtheta = np.array([p.derivative(z_np[i]) for i, p in enumerate(parameters)])
    cov = dtheta[:, None] * cov_z * dtheta[None, :]
    se = np.where(undetermined, np.inf, np.abs(dtheta) * np.where(undetermined, 0.0, se_z))
    t = (
        t_quantile(0.5 + confidence_level / 2, max(dof, 1))
        if not absolute_sigma
        else normal_quantile(0.5 + confidence_level / 2)
    )
    intervals = {}
    for i, p in enumerate(parameters):
        lo = p.value(z_np[i] - t * se_z[i]) if np.isfinite(se_z[i]) else p.limit(-1)
        hi = p.value(z_np[i] + t * se_z[i]) if np.isfinite(se_z[i]) else p.limit(+1)
        intervals[p.name] = (lo, hi)

    warnings: list[str] = []
    if not optimiser_ok:
        why = "ran out of steps" if bool(result == RESULTS.max_steps_reached) else "met non-finite values"
        warnings.append(
            f"the optimiser stopped without meeting its tolerance after {int(steps)} steps ({why})"
        )
    flagged: set[str] = set()
    for i in range(n_par):
        for j in range(i + 1, n_par):
            if abs(corr[i, j]) > CORRELATION_LIMIT:
                warnings.append(
                    f"{names[i]} and {names[j]} are strongly correlated (ρ = {corr[i, j]:+.3f}): the data "
                    "determine a combination of them, not each separately"
                )
                flagged.update((names[i], names[j]))
    for i, p in enumerate(parameters):
        relative = se_z[i] if p.transform == "log" else se[i] / max(abs(theta[i]), 1e-300)
        if not np.isfinite(relative) or relative > RELATIVE_ERROR_LIMIT:
            warnings.append(
                f"{p.name} is poorly constrained by the data (relative standard error {relative:.2g}); its "
                "interval comes from the profile likelihood"
            )
            flagged.add(p.name)
    if extra_warnings is not None:
        warnings += extra_warnings(dict(zip(names, theta.tolist(), strict=True)))

    if profile == "auto":
        to_profile = [n_ for n_ in names if n_ in flagged]
    elif profile is True:
        to_profile = list(names)
    elif profile is False:
        to_profile = []
    else:
        to_profile = list(profile)
    profiles = {}
    if to_profile and dof > 0:
        threshold = chi2_quantile(confidence_level, 1)
        for name in to_profile:
            i = names.index(name)
            profiles[name] = _profile_interval(
                residual_fn,
                parameters,
                z_np,
                i,
                se_z[i],
                data,
                rss,
                n,
                threshold,
                absolute_sigma,
                (ftol, xtol, gtol, max_steps),
            )
            intervals[name] = profiles[name]
    aic, aicc, bic = information_criteria(rss, n, n_par, absolute_sigma)
    return FitResult(
        params=dict(zip(names, theta.tolist(), strict=True)),
        stderr=dict(zip(names, se.tolist(), strict=True)),
        covariance=cov,
        correlation=corr,
        names=names,
        confidence_intervals=intervals,
        confidence_level=confidence_level,
        profile_intervals=profiles,
        residuals=r[:n],
        rss=rss,
        n_points=n,
        dof=dof,
        error_scale=math.sqrt(scale2) if np.isfinite(scale2) else math.nan,
        aic=aic,
        aicc=aicc,
        bic=bic,
        result=result,
        iterations=int(steps),
        evaluations=int(steps) + 1,
        warnings=tuple(warnings),
    )


def _profile_interval(
    residual_fn,
    parameters,
    z_best,
    i,
    se_i,
    data,
    rss_min,
    n,
    threshold,
    absolute_sigma,
    settings,
):
    """Profile-likelihood interval of parameter i: walk outwards in z_i, refitting the others, until the
    likelihood-ratio statistic exceeds ``threshold``; the end of the parameter's range where it never does
    within 12 e-folds of z."""

    def statistic(rss):
        return (rss - rss_min) if absolute_sigma else n * math.log(max(rss, 1e-300) / max(rss_min, 1e-300))

    if len(parameters) == 1:
        residual_z = _compiled(residual_fn, parameters, *settings)[2]

        def profile_rss(zi, warm):
            return float(_rss(residual_z(jnp.asarray([zi]), data))), warm

        others = []
    else:
        others, solve, rss_fn = _compiled_profile(residual_fn, parameters, i, *settings)
        others = list(others)

        def profile_rss(zi, warm):
            y = solve(warm, jnp.asarray(zi), data)
            return float(rss_fn(y, jnp.asarray(zi), data)), y

    step = float(np.clip(se_i if np.isfinite(se_i) and se_i > 0 else 1.0, 0.05, 2.0)) / 2
    bounds = []
    for direction in (-1.0, 1.0):
        warm = jnp.asarray(z_best[others]) if others else None
        inside_z, stat_inside = float(z_best[i]), 0.0
        found = None
        for _ in range(60):
            trial = inside_z + direction * step
            if abs(trial - z_best[i]) > 12.0:
                break
            rss, warm_new = profile_rss(trial, warm)
            stat = statistic(rss)
            if stat > threshold:
                # linear interpolation of the statistic between the last inside point and this one
                frac = (threshold - stat_inside) / (stat - stat_inside) if stat > stat_inside else 1.0
                found = inside_z + direction * step * frac
                break
            inside_z, stat_inside, warm = trial, stat, warm_new
            step *= 1.5
        bounds.append(parameters[i].limit(direction) if found is None else parameters[i].value(found))
    return tuple(bounds)
