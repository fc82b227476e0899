"""Viscosity models of bioinks (generalized Newtonian fluids).

Every model is an ``equinox.Module`` whose fields are array leaves, so its parameters can be differentiated
(``jax.grad``) and batched (``jax.vmap``). Each model provides

* ``viscosity(shear_rate)`` η(γ̇) [Pa s],
* ``stress(shear_rate)`` σ(γ̇) = η(γ̇) γ̇ [Pa] (the flow curve),
* ``shear_rate_at_stress(stress)`` the inverse flow curve γ̇(σ) [1/s], exact for the closed-form cases
  (Newtonian, power law, stress-limited Cross/Carreau–Yasuda) and otherwise a safeguarded Newton iteration
  in log–log space, differentiated implicitly (dγ̇ = (dσ − ∂σ/∂θ·dθ)/σ′(γ̇)),
* ``log_stress(log_shear_rate)`` ln σ as a function of ln γ̇, the form the pipe solver integrates.

Yield-stress inks (``HerschelBulkley``, ``Bingham``, ``Casson``; issue 16) are rigid below their yield stress
σ_y (``yield_stress()``, 0 for the other models): their inverse flow curve is exact and 0 for |σ| <= σ_y, their
viscosity is ``inf`` at rest, and ``regularized_viscosity`` gives the Papanastasiou or Bercovier–Engelman
smoothing for solvers that need a finite viscosity (``docs/pipe.md`` "Yield-stress inks").

Shear rates are the scalar strain rate γ̇ = sqrt(2 Ṡ:Ṡ) (thesis (2.6), pub1 (S-13)); in pipe flow γ̇ = |∂u/∂r|.

All models need a strictly increasing flow curve σ(γ̇) for a well-posed pipe flow (``pipe.md`` §1); a model
whose flow curve is not strictly increasing is rejected at construction with an error that names the
parameter. Parameters are checked when they are concrete; under ``jit``/``vmap`` tracing they cannot raise, so
every model has ``valid()``, the same ranges as a traced boolean array (broadcast over the parameters), which
the solvers fold into their ``result`` as ``RESULTS.invalid_parameter`` (:mod:`jaxprint.results`).

Dtypes follow the inputs (the project's policy): parameters given as float32 arrays stay float32 and the
model evaluates in float32; Python numbers and integers become JAX's default float (float64 with
``jax_enable_x64``). ``pipe.solve`` needs float64 and warns otherwise.
"""

from __future__ import annotations

import abc
from typing import Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._numerics import as_float, check_value, is_concrete, safe_log, safe_pow

__all__ = [
    "AbstractInk",
    "Newtonian",
    "PowerLaw",
    "Cross",
    "CarreauYasuda",
    "Tabulated",
    "HerschelBulkley",
    "Bingham",
    "Casson",
    "Regularized",
    "MODELS",
    "make_ink",
]

_LOG2 = float(np.log(2.0))
_MAX_INVERSE_ITERATIONS = 200


def _as_float(value) -> jax.Array:
    """jaxprint's dtype policy (``_numerics.as_float``): floating inputs keep their dtype (a float32 array
    stays float32, so an ink built from float32 data evaluates in float32), Python numbers and integers get
    JAX's default float. The accuracy-critical solvers that use the inks (``pipe.solve``) need float64 and
    say so."""
    return as_float(value)


def _as_floats(*values) -> tuple[jax.Array, ...]:
    """The parameters of one model in one dtype: the promoted dtype of the floating inputs (so a default
    ``eta_inf=0.0`` does not turn a float32 model into float64), JAX's default float if none is floating."""
    floating = [
        v.dtype
        for v in values
        if getattr(v, "dtype", None) is not None and jnp.issubdtype(v.dtype, jnp.floating)
    ]
    dtype = jnp.result_type(*floating) if floating else jnp.result_type(float)
    return tuple(jnp.asarray(v, dtype=dtype) for v in values)


def _positive(x) -> jax.Array:
    """x > 0 and finite (traced check)."""
    return jnp.isfinite(x) & (x > 0)


def _in_range(x, low, high) -> jax.Array:
    """low <= x <= high and finite (traced check)."""
    return jnp.isfinite(x) & (x >= low) & (x <= high)


class AbstractInk(eqx.Module):
    """A generalized Newtonian fluid: viscosity as a function of the scalar shear rate."""

    @abc.abstractmethod
    def viscosity(self, shear_rate: Float[ArrayLike, " *shape"]) -> Float[Array, " *shape"]:
        """Viscosity η(γ̇) [Pa s] for γ̇ >= 0 [1/s]."""

    @abc.abstractmethod
    def log_stress(self, log_shear_rate: Float[ArrayLike, " *shape"]) -> Float[Array, " *shape"]:
        """ln σ(γ̇) as a function of ln γ̇ (σ in Pa, γ̇ in 1/s); the numerically stable flow curve."""

    @abc.abstractmethod
    def stress_limit(self):
        """Supremum of the flow curve σ(γ̇) [Pa]: ``inf`` unless the model saturates (e.g. Cross α = 1)."""

    def yield_stress(self) -> jax.Array:
        """Yield stress σ_y [Pa]: the ink is rigid (γ̇ = 0) wherever |σ| <= σ_y. 0 for the generalized
        Newtonian models; the yield-stress models (``HerschelBulkley``, ``Bingham``, ``Casson``) override it.
        Shape and dtype of ``stress_limit()``."""
        return jnp.zeros_like(jnp.asarray(self.stress_limit()))

    @abc.abstractmethod
    def _shear_rate_at_positive_stress(self, stress):
        """Inverse flow curve for 0 <= σ < stress_limit (no input checks)."""

    def valid(self) -> jax.Array:
        """Boolean array, True where the parameters lie in their valid ranges (the ranges the constructor
        checks for concrete values; works on traced parameters, under ``jit``/``vmap``). Every model of this
        module overrides it; the default (for models defined elsewhere) accepts any parameters."""
        return jnp.asarray(True)

    def _log_shear_rate_bracket(self, log_stress):
        """(lower, upper) bounds of ln γ̇(σ) used to safeguard the Newton inversion."""
        raise NotImplementedError  # only models that use the generic inversion implement it

    def _log_shear_rate_guess(self, log_stress, lo, hi):
        """Starting point of the Newton inversion (default: the lower bound of the bracket)."""
        return lo

    def log_shear_rate_scale(self):
        """A characteristic ln γ̇ of the model's shear-thinning transition (e.g. ln(1/K)), used by the
        exact pipe solver to place its quadrature; ``None`` for scale-free models."""
        return None

    def stress(self, shear_rate: Float[ArrayLike, " *shape"]) -> Float[Array, " *shape"]:
        """Flow curve σ(γ̇) = η(γ̇) γ̇ [Pa] (pub1 eq. (2))."""
        shear_rate = _as_float(shear_rate)
        return self.viscosity(shear_rate) * shear_rate

    def shear_rate_at_stress(self, stress: Float[ArrayLike, " *shape"]) -> Float[Array, " *shape"]:
        """Inverse flow curve γ̇(σ) [1/s] for a shear stress σ [Pa]; odd in σ.

        Raises ``ValueError`` (for concrete input) if |σ| reaches the model's ``stress_limit`` (no shear rate
        produces that stress); under tracing such entries are ``inf``.
        """
        stress = _as_float(stress)
        limit = self.stress_limit()
        if is_concrete(stress, limit):
            s = np.asarray(stress)
            if not np.all(np.isfinite(s)):
                raise ValueError(
                    f"{type(self).__name__}.shear_rate_at_stress: 'stress' must be finite, got {s}"
                )
            lim = np.asarray(limit)
            if np.any(np.abs(s) >= lim):
                raise ValueError(
                    f"{type(self).__name__}.shear_rate_at_stress: 'stress' = {np.max(np.abs(s)):g} Pa is not "
                    f"below the model's stress limit {np.min(lim):g} Pa (its flow curve saturates; valid range "
                    f"[0, {np.min(lim):g}) Pa)"
                )
        magnitude = jnp.abs(stress)
        below = magnitude < limit
        safe_magnitude = jnp.where(below, magnitude, 0.0)
        rate = self._shear_rate_at_positive_stress(safe_magnitude)
        return jnp.sign(stress) * jnp.where(below, rate, jnp.inf)


# --------------------------------------------------------------------------------------------------------
# Generic inverse of a monotone flow curve: safeguarded Newton in log space with implicit differentiation.
# --------------------------------------------------------------------------------------------------------


def _newton_log_inverse(ink: AbstractInk, stress: jax.Array) -> jax.Array:
    """Solve ln σ(e^x) = ln τ for x by Newton's method kept inside a bracket (bisection fallback).

    ln σ is increasing in x with slope d ln σ/d ln γ̇ in (0, ∞); for the shear-thinning models it is close
    to piecewise linear, so Newton converges in a few steps from the Newtonian guess x = ln(τ/η0). The bracket
    comes from viscosity bounds of the model. Iterates to |Δx| <= 1e-9, then takes two more (quadratically
    convergent) steps, which reach machine precision in γ̇.
    """
    y = jnp.log(stress)
    lo, hi = ink._log_shear_rate_bracket(y)
    lo = jnp.broadcast_to(lo, y.shape)
    hi = jnp.broadcast_to(hi, y.shape)

    def residual_and_slope(x):
        f, df = jax.jvp(ink.log_stress, (x,), (jnp.ones_like(x),))
        return f - y, df

    def cond(state):
        _, _, _, step, it = state
        return jnp.any(jnp.abs(step) > 1e-9 * (1.0 + jnp.abs(state[0]))) & (it < _MAX_INVERSE_ITERATIONS)

    def body(state):
        x, lo, hi, _, it = state
        f, df = residual_and_slope(x)
        lo = jnp.where(f < 0, x, lo)
        hi = jnp.where(f > 0, x, hi)
        newton = x - f / df
        inside = (newton >= lo) & (newton <= hi) & jnp.isfinite(newton)  # inclusive: at the root x = lo or hi
        bisect = jnp.where(jnp.isfinite(hi), 0.5 * (lo + hi), x + 10.0)
        x_new = jnp.where(f == 0, x, jnp.where(inside, newton, bisect))
        step = jnp.where(hi - lo < 1e-15 * (1.0 + jnp.abs(x)), 0.0, x_new - x)
        return x_new, lo, hi, step, it + 1

    x0 = jnp.clip(ink._log_shear_rate_guess(y, lo, hi), lo, hi)
    state = (x0, lo, hi, jnp.full_like(y, jnp.inf), 0)
    x, *_ = jax.lax.while_loop(cond, body, state)
    # Newton converges quadratically: once |Δx| <= 1e-9, two plain Newton steps (no bracket logic, which
    # could bisect towards a stale bound) reach machine precision.
    for _ in range(2):
        f, df = residual_and_slope(x)
        x = jnp.where(jnp.isfinite(f / df), x - f / df, x)
    return jnp.exp(x)


@jax.custom_jvp
def invert_flow_curve(ink: AbstractInk, stress: Float[Array, " *shape"]) -> Float[Array, " *shape"]:
    """γ̇ with σ(γ̇) = stress for 0 <= stress < stress_limit, by safeguarded Newton (``_newton_log_inverse``).

    Differentiable in ``stress`` and in every ink parameter by implicit differentiation of σ(γ̇; θ) = τ.
    """
    positive = stress > 0
    rate = _newton_log_inverse(ink, jnp.where(positive, stress, 1.0))
    return jnp.where(positive, rate, 0.0)


@invert_flow_curve.defjvp
def _invert_flow_curve_jvp(primals, tangents):
    ink, stress = primals
    d_ink, d_stress = tangents
    rate = invert_flow_curve(ink, stress)
    # σ(γ̇; θ) = τ  =>  σ'(γ̇) dγ̇ + ∂σ/∂θ·dθ = dτ
    _, d_sigma_d_theta = jax.jvp(lambda m: m.stress(rate), (ink,), (d_ink,))
    _, d_sigma_d_rate = jax.jvp(ink.stress, (rate,), (jnp.ones_like(rate),))
    d_rate = (d_stress - d_sigma_d_theta) / d_sigma_d_rate
    return rate, d_rate


# --------------------------------------------------------------------------------------------------------
# Models
# --------------------------------------------------------------------------------------------------------


class Newtonian(AbstractInk):
    """Newtonian fluid, η = const.

    Fields:
        eta: dynamic viscosity η [Pa s] (thesis (2.4)).
    """

    eta: jax.Array

    def __init__(self, eta):
        check_value("Newtonian", "eta", eta, low=0.0, low_open=True, unit="Pa s")
        self.eta = _as_float(eta)

    def viscosity(self, shear_rate: Float[ArrayLike, " *shape"]) -> Float[Array, " *shape"]:
        shear_rate = _as_float(shear_rate)
        return (
            jnp.broadcast_to(self.eta, jnp.broadcast_shapes(jnp.shape(self.eta), shear_rate.shape))
            + 0.0 * shear_rate
        )

    def log_stress(self, log_shear_rate: Float[ArrayLike, " *shape"]) -> Float[Array, " *shape"]:
        return log_shear_rate + jnp.log(self.eta)

    def stress_limit(self):
        return jnp.full_like(self.eta, jnp.inf)

    def _shear_rate_at_positive_stress(self, stress):
        return stress / self.eta

    def valid(self):
        """η > 0 (finite)."""
        return _positive(self.eta)


class PowerLaw(AbstractInk):
    """Ostwald–de Waele power-law fluid, η = m γ̇^(n−1) (thesis (2.7)).

    Fields:
        m: consistency [Pa s^n].
        n: flow index [-], n > 0 (n < 1 shear thinning, n = 1 Newtonian). η(0) = ∞ for n < 1.
    """

    m: jax.Array
    n: jax.Array

    def __init__(self, m, n):
        check_value("PowerLaw", "m", m, low=0.0, low_open=True, unit="Pa s^n")
        check_value("PowerLaw", "n", n, low=0.0, low_open=True)
        self.m, self.n = _as_floats(m, n)

    def viscosity(self, shear_rate: Float[ArrayLike, " *shape"]) -> Float[Array, " *shape"]:
        shear_rate = _as_float(shear_rate)
        positive = shear_rate > 0
        safe = jnp.where(positive, shear_rate, 1.0)
        value = self.m * jnp.exp((self.n - 1.0) * jnp.log(safe))
        at_zero = jnp.where(self.n < 1, jnp.inf, jnp.where(self.n == 1, self.m, 0.0))
        return jnp.where(positive, value, at_zero)

    def stress(self, shear_rate: Float[ArrayLike, " *shape"]) -> Float[Array, " *shape"]:
        shear_rate = _as_float(shear_rate)
        return self.m * safe_pow(jnp.abs(shear_rate), self.n) * jnp.sign(shear_rate)

    def log_stress(self, log_shear_rate: Float[ArrayLike, " *shape"]) -> Float[Array, " *shape"]:
        return jnp.log(self.m) + self.n * log_shear_rate

    def stress_limit(self):
        return jnp.full_like(self.m * self.n, jnp.inf)

    def _shear_rate_at_positive_stress(self, stress):
        return safe_pow(stress / self.m, 1.0 / self.n)

    def valid(self):
        """m > 0, n > 0 (finite)."""
        return _positive(self.m) & _positive(self.n)


def cross_viscosity(
    eta0, eta_inf, K, alpha, shear_rate: Float[ArrayLike, " *shape"]
) -> Float[Array, " *shape"]:
    """η = η∞ + (η0 − η∞)/(1 + (K γ̇)^α) (thesis (2.8); η∞ = 0 gives (2.9), pub1 eq. (10))."""
    return eta_inf + (eta0 - eta_inf) / (1.0 + safe_pow(K * shear_rate, alpha))


def carreau_yasuda_viscosity(
    eta0, eta_inf, K, a1, a2, shear_rate: Float[ArrayLike, " *shape"]
) -> Float[Array, " *shape"]:
    """η = η∞ + (η0 − η∞)/[1 + (K γ̇)^a1]^(a2/a1) (pub1 eq. (9)/(S-87), thesis (2.12))."""
    x = safe_pow(K * shear_rate, a1)
    return eta_inf + (eta0 - eta_inf) * jnp.exp(-(a2 / a1) * jnp.log1p(x))


class Cross(AbstractInk):
    """Cross model η = η∞ + (η0 − η∞)/(1 + (K γ̇)^α) (thesis (2.8); η∞ = 0 is the 3-parameter form (2.9),
    pub1 eq. (10), pub3 eq. (1), with K = 1/γ̇_c).

    Fields:
        eta0: zero-shear viscosity η0 [Pa s], > 0.
        K: time constant [s], > 0 (inverse corner shear rate γ̇_c = 1/K; η(1/K) = (η0+η∞)/2).
        alpha: rate exponent α [-] in [0, 1] (0 is Newtonian with η = (η0+η∞)/2; high-shear power-law
            index n = 1 − α, thesis (2.11); α = 1 with η∞ = 0 saturates at σ = η0/K).
        eta_inf: infinite-shear viscosity η∞ [Pa s] in [0, η0), default 0.
    """

    eta0: jax.Array
    K: jax.Array
    alpha: jax.Array
    eta_inf: jax.Array

    def __init__(self, eta0, K, alpha, eta_inf=0.0):
        check_value("Cross", "eta0", eta0, low=0.0, low_open=True, unit="Pa s")
        check_value("Cross", "K", K, low=0.0, low_open=True, unit="s")
        check_value("Cross", "alpha", alpha, low=0.0, high=1.0)
        check_value("Cross", "eta_inf", eta_inf, low=0.0, unit="Pa s")
        if is_concrete(eta0, eta_inf) and np.any(np.asarray(eta_inf) >= np.asarray(eta0)):
            raise ValueError(
                f"Cross: parameter 'eta_inf' = {np.max(eta_inf):g} Pa s must be below eta0 = {np.min(eta0):g} "
                f"Pa s (valid range [0, eta0))"
            )
        self.eta0, self.K, self.alpha, self.eta_inf = _as_floats(eta0, K, alpha, eta_inf)

    def viscosity(self, shear_rate: Float[ArrayLike, " *shape"]) -> Float[Array, " *shape"]:
        return cross_viscosity(self.eta0, self.eta_inf, self.K, self.alpha, _as_float(shear_rate))

    def log_stress(self, log_shear_rate: Float[ArrayLike, " *shape"]) -> Float[Array, " *shape"]:
        x = jnp.exp(self.alpha * (jnp.log(self.K) + log_shear_rate))
        eta = self.eta_inf + (self.eta0 - self.eta_inf) / (1.0 + x)
        return log_shear_rate + jnp.log(eta)

    def stress_limit(self):
        saturates = (self.alpha >= 1.0) & (self.eta_inf <= 0.0)
        return jnp.where(saturates, self.eta0 / self.K, jnp.inf)

    def log_shear_rate_scale(self):
        return -jnp.log(self.K)

    def _log_shear_rate_bracket(self, log_stress):
        lo = log_stress - jnp.log(self.eta0)
        # η >= η0 / (2 max(1, (Kγ̇)^α)) when η∞ = 0 and α < 1; η >= η∞ otherwise.
        one_minus_alpha = jnp.where(self.alpha < 1.0, 1.0 - self.alpha, 1.0)
        hi_zero_inf = jnp.maximum(
            log_stress + _LOG2 - jnp.log(self.eta0),
            (log_stress + _LOG2 + self.alpha * jnp.log(self.K) - jnp.log(self.eta0)) / one_minus_alpha,
        )
        eta_inf_safe = jnp.where(self.eta_inf > 0, self.eta_inf, 1.0)
        hi = jnp.where(self.eta_inf > 0, log_stress - jnp.log(eta_inf_safe), hi_zero_inf)
        return lo, hi + 1.0

    def _log_shear_rate_guess(self, log_stress, lo, hi):
        # max(Newtonian plateau, high-shear power-law asymptote): both lower bounds of the root when η∞ = 0
        return _plateau_or_power_law_guess(log_stress, lo, self.eta0 - self.eta_inf, self.K, self.alpha)

    def _shear_rate_at_positive_stress(self, stress):
        saturates = (self.alpha >= 1.0) & (self.eta_inf <= 0.0)
        # α = 1, η∞ = 0: σ = η0 γ̇/(1 + Kγ̇)  =>  γ̇ = σ/(η0 − Kσ) exactly (pub1 eq. (S-79)).
        closed = stress / jnp.where(saturates, self.eta0 - self.K * stress, 1.0)
        generic_ink = eqx.tree_at(lambda m: m.alpha, self, jnp.where(saturates, 0.5, self.alpha))
        generic = invert_flow_curve(generic_ink, stress)
        return jnp.where(saturates, closed, generic)

    def valid(self):
        """η0 > 0, K > 0, α in [0, 1], η∞ in [0, η0) (thesis (2.8); all finite)."""
        return (
            _positive(self.eta0)
            & _positive(self.K)
            & _in_range(self.alpha, 0.0, 1.0)
            & _in_range(self.eta_inf, 0.0, jnp.inf)
            & (self.eta_inf < self.eta0)
        )


class CarreauYasuda(AbstractInk):
    """Carreau–Yasuda model η = η∞ + (η0 − η∞)/[1 + (K γ̇)^a1]^(a2/a1) (pub1 eq. (9)/(S-87), thesis (2.12)).

    The 3-parameter Cross model is the case η∞ = 0, a1 = a2 = α (pub1 eq. (10)); the simplified CY of pub1
    eq. (8) is η∞ = 0, a1 = a2 = 1.

    Fields:
        eta0: zero-shear viscosity η0 [Pa s], > 0.
        eta_inf: infinite-shear viscosity η∞ [Pa s] in [0, η0).
        K: time constant [s], > 0.
        a1: transition exponent [-], > 0.
        a2: thinning exponent [-] in [0, 1] when η∞ = 0 (high-shear power-law index n = 1 − a2); a2 > 1 is
            accepted only if η∞ > 0 keeps the flow curve strictly increasing (checked on construction).
    """

    eta0: jax.Array
    eta_inf: jax.Array
    K: jax.Array
    a1: jax.Array
    a2: jax.Array

    def __init__(self, eta0, eta_inf, K, a1, a2):
        check_value("CarreauYasuda", "eta0", eta0, low=0.0, low_open=True, unit="Pa s")
        check_value("CarreauYasuda", "eta_inf", eta_inf, low=0.0, unit="Pa s")
        check_value("CarreauYasuda", "K", K, low=0.0, low_open=True, unit="s")
        check_value("CarreauYasuda", "a1", a1, low=0.0, low_open=True)
        check_value("CarreauYasuda", "a2", a2, low=0.0)
        if is_concrete(eta0, eta_inf, K, a1, a2):
            e0, ei, a1_, a2_ = (np.asarray(v, dtype=float) for v in (eta0, eta_inf, a1, a2))
            if np.any(ei >= e0):
                raise ValueError(
                    f"CarreauYasuda: parameter 'eta_inf' = {np.max(ei):g} Pa s must be below eta0 = "
                    f"{np.min(e0):g} Pa s (valid range [0, eta0))"
                )
            if np.any(a2_ > 1.0):
                _check_cy_monotone(e0, ei, a1_, a2_)
        self.eta0, self.eta_inf, self.K, self.a1, self.a2 = _as_floats(eta0, eta_inf, K, a1, a2)

    def viscosity(self, shear_rate: Float[ArrayLike, " *shape"]) -> Float[Array, " *shape"]:
        return carreau_yasuda_viscosity(
            self.eta0, self.eta_inf, self.K, self.a1, self.a2, _as_float(shear_rate)
        )

    def log_stress(self, log_shear_rate: Float[ArrayLike, " *shape"]) -> Float[Array, " *shape"]:
        log_x = self.a1 * (jnp.log(self.K) + log_shear_rate)
        log_term = jnp.log(self.eta0 - self.eta_inf) - (self.a2 / self.a1) * jnp.logaddexp(0.0, log_x)
        eta = self.eta_inf + jnp.exp(log_term)
        return log_shear_rate + jnp.log(eta)

    def stress_limit(self):
        saturates = (self.a2 >= 1.0) & (self.eta_inf <= 0.0)
        # a2 = 1: σ → η0/K; a2 > 1 with η∞ = 0 is rejected at construction.
        return jnp.where(saturates, self.eta0 / self.K, jnp.inf)

    def log_shear_rate_scale(self):
        return -jnp.log(self.K)

    def _log_shear_rate_bracket(self, log_stress):
        lo = log_stress - jnp.log(self.eta0)
        c = self.a2 / self.a1
        one_minus_a2 = jnp.where(self.a2 < 1.0, 1.0 - self.a2, 1.0)
        # (1 + X)^c <= 2^c max(1, (Kγ̇)^a2)  =>  upper bound of γ̇ when η∞ = 0, a2 < 1.
        hi_zero_inf = jnp.maximum(
            log_stress + c * _LOG2 - jnp.log(self.eta0),
            (log_stress + c * _LOG2 + self.a2 * jnp.log(self.K) - jnp.log(self.eta0)) / one_minus_a2,
        )
        eta_inf_safe = jnp.where(self.eta_inf > 0, self.eta_inf, 1.0)
        hi = jnp.where(self.eta_inf > 0, log_stress - jnp.log(eta_inf_safe), hi_zero_inf)
        return lo, hi + 1.0

    def _log_shear_rate_guess(self, log_stress, lo, hi):
        return _plateau_or_power_law_guess(log_stress, lo, self.eta0 - self.eta_inf, self.K, self.a2)

    def _shear_rate_at_positive_stress(self, stress):
        saturates = (self.a2 >= 1.0) & (self.eta_inf <= 0.0)
        # a2 = 1, η∞ = 0: σ = (η0/K) s/(1+s^a1)^(1/a1) with s = Kγ̇  =>  s = q/(1 − q^a1)^(1/a1), q = Kσ/η0.
        q = jnp.where(saturates, self.K * stress / self.eta0, 0.5)
        closed = q / self.K * jnp.exp(-jnp.log1p(-safe_pow(q, self.a1)) / self.a1)
        generic_ink = eqx.tree_at(lambda m: m.a2, self, jnp.where(saturates, 0.5, self.a2))
        generic = invert_flow_curve(generic_ink, stress)
        return jnp.where(saturates, closed, generic)

    def valid(self):
        """η0 > 0, η∞ in [0, η0), K > 0, a1 > 0, a2 >= 0 (all finite), and for a2 > 1 a strictly increasing flow
        curve: d ln σ/d ln γ̇ = 1 − a2 X/(1 + X) · τ/(η∞ + τ) > 0 with X = (Kγ̇)^a1, τ = (η0 − η∞)(1 + X)^(−a2/a1)
        (``pipe.md`` §1), checked on ln X in [−40, 40] (801 points; the constructor's concrete check samples
        ln γ̇ in [−40, 40])."""
        basic = (
            _positive(self.eta0)
            & _in_range(self.eta_inf, 0.0, jnp.inf)
            & (self.eta_inf < self.eta0)
            & _positive(self.K)
            & _positive(self.a1)
            & _in_range(self.a2, 0.0, jnp.inf)
        )
        log_x = jnp.asarray(_CY_LOG_X, dtype=jnp.result_type(self.a2))
        shape = jnp.broadcast_shapes(*(jnp.shape(v) for v in (self.eta0, self.eta_inf, self.a1, self.a2)))
        e0, ei, a1, a2 = (
            jnp.broadcast_to(v, shape)[..., None] for v in (self.eta0, self.eta_inf, self.a1, self.a2)
        )
        fraction = jax.nn.sigmoid(log_x)  # X/(1 + X)
        log_term = jnp.log(jnp.where(e0 > ei, e0 - ei, 1.0)) - (
            a2 / jnp.where(a1 > 0, a1, 1.0)
        ) * jnp.logaddexp(0.0, log_x)
        term = jnp.exp(log_term)
        slope = 1.0 - a2 * fraction * term / (ei + term)
        monotone = (self.eta_inf > 0) & jnp.all(slope > 0, axis=-1)
        return basic & ((self.a2 <= 1.0) | monotone)


#: ln X samples of the traced monotonicity check of a Carreau–Yasuda model with a2 > 1 (``CarreauYasuda.valid``).
_CY_LOG_X = np.linspace(-40.0, 40.0, 801)


def _plateau_or_power_law_guess(log_stress, log_rate_plateau, eta_drop, K, exponent):
    """ln γ̇ from the larger of the zero-shear (Newtonian) and the high-shear power-law asymptotes,
    σ ≈ (η0 − η∞) K^-a γ̇^(1−a) (thesis (2.10)/(2.11)); both lie below the root when η∞ = 0, and the
    bracket of the Newton iteration takes care of the η∞ > 0 case."""
    thinning = exponent < 1.0
    one_minus = jnp.where(thinning, 1.0 - exponent, 1.0)
    power_law = (log_stress - jnp.log(eta_drop) + exponent * jnp.log(K)) / one_minus
    return jnp.where(thinning, jnp.maximum(log_rate_plateau, power_law), log_rate_plateau)


def _check_cy_monotone(eta0, eta_inf, a1, a2) -> None:
    """Reject CY parameters with a2 > 1 whose flow curve is not strictly increasing (pipe.md §1)."""
    eta0, eta_inf, a1, a2 = np.broadcast_arrays(eta0, eta_inf, a1, a2)
    log_x = np.linspace(-40.0, 40.0, 4001)
    for e0, ei, b1, b2 in zip(eta0.ravel(), eta_inf.ravel(), a1.ravel(), a2.ravel(), strict=True):
        if b2 <= 1.0:
            continue
        x = np.exp(b1 * log_x)
        term = (e0 - ei) * (1.0 + x) ** (-b2 / b1)
        # d ln σ / d ln γ̇ = 1 + (d ln η / d ln γ̇),  d ln η/d ln γ̇ = −a2 x/(1+x) · term/η
        slope = 1.0 - b2 * x / (1.0 + x) * term / (ei + term)
        if ei <= 0.0 or np.min(slope) <= 0.0:
            raise ValueError(
                f"CarreauYasuda: parameter 'a2' = {b2:g} gives a non-monotone flow curve σ(γ̇) "
                f"(min d ln σ/d ln γ̇ = {np.min(slope):.3g}); valid range [0, 1], or a2 > 1 only with an "
                "eta_inf large enough to keep σ(γ̇) strictly increasing"
            )


class Tabulated(AbstractInk):
    """Measured viscosity points η_i(γ̇_i), interpolated monotonically in log–log space.

    The flow curve ln σ(ln γ̇) is interpolated with a monotone piecewise-cubic Hermite interpolant
    (Fritsch–Carlson/PCHIP slopes), so σ(γ̇) is strictly increasing whenever the data are; outside the measured
    range the ink is Newtonian with the end viscosities (as the piecewise method's end intervals, pub1 eqs
    S-3/S-4). The interpolant is differentiable with respect to the measured viscosities.

    Fields:
        log_shear_rate: ln γ̇_i of the measured points (γ̇ in 1/s), strictly increasing.
        log_stress_points: ln σ_i = ln(η_i γ̇_i) (σ in Pa).
    """

    log_shear_rate: jax.Array
    log_stress_points: jax.Array

    def __init__(self, shear_rate, viscosity):
        if is_concrete(shear_rate, viscosity):
            g = np.asarray(shear_rate, dtype=float)
            e = np.asarray(viscosity, dtype=float)
            if g.ndim != 1 or e.shape != g.shape:
                raise ValueError(
                    f"Tabulated: 'shear_rate' and 'viscosity' must be 1-D arrays of equal length, got shapes "
                    f"{g.shape} and {e.shape}"
                )
            if g.size < 2:
                raise ValueError(f"Tabulated: need at least 2 points, got {g.size}")
            check_value("Tabulated", "shear_rate", g, low=0.0, low_open=True, unit="1/s")
            check_value("Tabulated", "viscosity", e, low=0.0, low_open=True, unit="Pa s")
            if np.any(np.diff(g) <= 0):
                i = int(np.argmax(np.diff(g) <= 0))
                raise ValueError(
                    f"Tabulated: 'shear_rate' must be strictly increasing; point {i + 1} ({g[i + 1]:g} 1/s) "
                    f"follows {g[i]:g} 1/s"
                )
            s = e * g
            if np.any(np.diff(s) <= 0):
                i = int(np.argmax(np.diff(s) <= 0))
                raise ValueError(
                    f"Tabulated: the flow curve σ = η γ̇ must be strictly increasing, but 'viscosity' at "
                    f"{g[i + 1]:g} 1/s ({e[i + 1]:g} Pa s) gives σ = {s[i + 1]:g} Pa <= {s[i]:g} Pa at "
                    f"{g[i]:g} 1/s (valid: η_(i+1) > η_i γ̇_i/γ̇_(i+1))"
                )
        shear_rate, viscosity = _as_floats(shear_rate, viscosity)
        self.log_shear_rate = jnp.log(shear_rate)
        self.log_stress_points = jnp.log(viscosity) + self.log_shear_rate

    def _slopes(self):
        x, y = jnp.asarray(self.log_shear_rate), jnp.asarray(self.log_stress_points)
        h = jnp.diff(x)
        delta = jnp.diff(y) / h
        # Fritsch–Butland weighted harmonic mean at interior knots (all secants are > 0 here)
        w1 = 2.0 * h[1:] + h[:-1]
        w2 = h[1:] + 2.0 * h[:-1]
        interior = (w1 + w2) / (w1 / delta[:-1] + w2 / delta[1:])
        return jnp.concatenate([delta[:1], interior, delta[-1:]]), h, delta

    def log_stress(self, log_shear_rate: Float[ArrayLike, " *shape"]) -> Float[Array, " *shape"]:
        x_k, y_k = jnp.asarray(self.log_shear_rate), jnp.asarray(self.log_stress_points)
        d, h, _ = self._slopes()
        x = jnp.asarray(log_shear_rate)
        i = jnp.clip(jnp.searchsorted(x_k, x, side="right") - 1, 0, x_k.shape[0] - 2)
        t = (x - x_k[i]) / h[i]
        t_in = jnp.clip(t, 0.0, 1.0)
        h00 = (1 + 2 * t_in) * (1 - t_in) ** 2
        h10 = t_in * (1 - t_in) ** 2
        h01 = t_in**2 * (3 - 2 * t_in)
        h11 = t_in**2 * (t_in - 1)
        inside = h00 * y_k[i] + h10 * h[i] * d[i] + h01 * y_k[i + 1] + h11 * h[i] * d[i + 1]
        below = y_k[0] + (x - x_k[0])
        above = y_k[-1] + (x - x_k[-1])
        return jnp.where(x < x_k[0], below, jnp.where(x > x_k[-1], above, inside))

    def viscosity(self, shear_rate: Float[ArrayLike, " *shape"]) -> Float[Array, " *shape"]:
        shear_rate = _as_float(shear_rate)
        log_rate = safe_log(shear_rate)
        finite = jnp.isfinite(log_rate)
        safe_rate = jnp.where(finite, log_rate, self.log_shear_rate[0])
        return jnp.exp(self.log_stress(safe_rate) - safe_rate)

    def stress_limit(self):
        return jnp.asarray(jnp.inf, dtype=self.log_shear_rate.dtype)

    def log_shear_rate_scale(self):
        return 0.5 * (self.log_shear_rate[0] + self.log_shear_rate[-1])

    def _log_shear_rate_bracket(self, log_stress):
        log_eta = self.log_stress_points - self.log_shear_rate
        width = jnp.max(jnp.diff(self.log_shear_rate))
        return log_stress - jnp.max(log_eta) - width - 1.0, log_stress - jnp.min(log_eta) + width + 1.0

    def _shear_rate_at_positive_stress(self, stress):
        return invert_flow_curve(self, stress)

    def valid(self):
        """At least 2 finite points with strictly increasing ln γ̇ and ln σ (the constructor's checks)."""
        x, y = jnp.asarray(self.log_shear_rate), jnp.asarray(self.log_stress_points)
        finite = jnp.all(jnp.isfinite(x), axis=-1) & jnp.all(jnp.isfinite(y), axis=-1)
        return (
            finite & jnp.all(jnp.diff(x, axis=-1) > 0, axis=-1) & jnp.all(jnp.diff(y, axis=-1) > 0, axis=-1)
        )


# --------------------------------------------------------------------------------------------------------
# Yield-stress models (issue 16): rigid below the yield stress σ_y, flowing above it.
# --------------------------------------------------------------------------------------------------------

Regularization = Literal["papanastasiou", "bercovier-engelman"]


def _regularization_parameter(owner: str, method: str, M, epsilon) -> tuple[str, jax.Array]:
    """Check ``method`` and its parameter (M [s] for Papanastasiou, ε [1/s] for Bercovier–Engelman)."""
    if method == "papanastasiou":
        if M is None:
            raise ValueError(
                f"{owner}.regularized_viscosity: method='papanastasiou' needs the stress-growth time 'M' [s] "
                "(M > 0; the regularised viscosity at rest is about tau_y*M, the flow error is O(1/M))"
            )
        check_value(f"{owner}.regularized_viscosity", "M", M, low=0.0, low_open=True, unit="s")
        return method, _as_float(M)
    if method == "bercovier-engelman":
        if epsilon is None:
            raise ValueError(
                f"{owner}.regularized_viscosity: method='bercovier-engelman' needs the shear-rate scale "
                "'epsilon' [1/s] (epsilon > 0; the regularised viscosity at rest is tau_y/epsilon, the flow "
                "error is O(epsilon))"
            )
        check_value(f"{owner}.regularized_viscosity", "epsilon", epsilon, low=0.0, low_open=True, unit="1/s")
        return method, _as_float(epsilon)
    raise ValueError(
        f"{owner}.regularized_viscosity: unknown method {method!r}; valid: 'papanastasiou', 'bercovier-engelman'"
    )


def _inverse_rate_regularized(rate, method: str, parameter):
    """The regularised 1/γ̇ of the yield term (finite at γ̇ = 0, with a finite gradient there):

    * Papanastasiou (1987): (1 − e^{−Mγ̇})/γ̇, → M as γ̇ → 0 (parameter M [s]);
    * Bercovier–Engelman (1980): 1/√(γ̇² + ε²), → 1/ε (parameter ε [1/s]).
    """
    if method == "papanastasiou":
        x = parameter * rate
        small = x < _SERIES_BELOW
        safe = jnp.where(small, 1.0, rate)
        general = -jnp.expm1(-parameter * safe) / safe
        # (1 − e^{−x})/x = 1 − x/2 + x²/6 − x³/24 + O(x⁴): exact value and slope (−M²/2) at rest
        series = parameter * (1.0 - x / 2.0 + x**2 / 6.0 - x**3 / 24.0)
        return jnp.where(small, series, general)
    return jax.lax.rsqrt(rate**2 + parameter**2)


#: M γ̇ below which the Papanastasiou factor uses its series (truncation x⁴/120 < 1e-14 relative).
_SERIES_BELOW = 1e-3


def _power_law_viscosity(m, n, rate):
    """m γ̇^(n−1) for γ̇ >= 0; at γ̇ = 0 the limit: inf (n < 1), m (n = 1), 0 (n > 1) (as ``PowerLaw``)."""
    positive = rate > 0
    safe = jnp.where(positive, rate, 1.0)
    value = m * jnp.exp((n - 1.0) * jnp.log(safe))
    return jnp.where(positive, value, jnp.where(n < 1, jnp.inf, jnp.where(n == 1, m, 0.0)))


class HerschelBulkley(AbstractInk):
    """Herschel–Bulkley yield-stress fluid (Herschel & Bulkley 1926): rigid (γ̇ = 0) while |σ| <= σ_y, and

        σ = σ_y + m γ̇ⁿ   for γ̇ > 0,        η(γ̇) = σ/γ̇ = σ_y/γ̇ + m γ̇^(n−1).

    n = 1 is the Bingham plastic (:class:`Bingham`), σ_y = 0 the power law (thesis (2.7)). Typical bioinks:
    Pluronic F-127, GelMA/alginate with nanocellulose or Laponite, granular microgel inks.

    Conventions at rest (γ̇ = 0), where the constitutive law is set-valued:

    * ``viscosity(0)`` is ``inf`` when σ_y > 0 (the unyielded ink; never NaN), else the power law's limit
      (inf for n < 1, m for n = 1, 0 for n > 1);
    * ``stress(γ̇)`` = sign(γ̇)(σ_y + m|γ̇|ⁿ), so ``stress(0)`` = 0 (the stress at rest can be anything in
      [−σ_y, σ_y]; the flow curve's limit γ̇ → 0⁺ is σ_y);
    * ``shear_rate_at_stress(σ)`` = ((|σ| − σ_y)/m)^(1/n) sign(σ) for |σ| > σ_y and exactly 0 below (exact
      inverse, no iteration).

    Solvers that need a finite viscosity (lattice Boltzmann) use :meth:`regularized_viscosity`.

    Fields:
        tau_y: yield stress σ_y [Pa], >= 0.
        m: consistency m [Pa sⁿ], > 0 (the plastic viscosity η_p for n = 1).
        n: flow index n [-], > 0 (n < 1 shear thinning above the yield stress).
    """

    tau_y: jax.Array
    m: jax.Array
    n: jax.Array

    def __init__(self, tau_y, m, n):
        name = type(self).__name__
        check_value(name, "tau_y", tau_y, low=0.0, unit="Pa")
        check_value(name, "m", m, low=0.0, low_open=True, unit="Pa s^n")
        check_value(name, "n", n, low=0.0, low_open=True)
        self.tau_y, self.m, self.n = _as_floats(tau_y, m, n)

    def viscosity(self, shear_rate: Float[ArrayLike, " *shape"]) -> Float[Array, " *shape"]:
        rate = jnp.abs(_as_float(shear_rate))
        positive = rate > 0
        safe = jnp.where(positive, rate, 1.0)
        plastic = jnp.where(positive, self.tau_y / safe, jnp.where(self.tau_y > 0, jnp.inf, 0.0))
        return _power_law_viscosity(self.m, self.n, rate) + plastic

    def stress(self, shear_rate: Float[ArrayLike, " *shape"]) -> Float[Array, " *shape"]:
        shear_rate = _as_float(shear_rate)
        return jnp.sign(shear_rate) * (self.tau_y + self.m * safe_pow(jnp.abs(shear_rate), self.n))

    def log_stress(self, log_shear_rate: Float[ArrayLike, " *shape"]) -> Float[Array, " *shape"]:
        # ln(σ_y + m e^{n t}): the plain form keeps the exact derivative 1/σ in σ_y, also at σ_y = 0
        return jnp.log(self.tau_y + self.m * jnp.exp(self.n * jnp.asarray(log_shear_rate)))

    def stress_limit(self):
        return jnp.full_like(self.tau_y * self.m * self.n, jnp.inf)

    def yield_stress(self) -> jax.Array:
        return self.tau_y + jnp.zeros_like(self.m * self.n)

    def _shear_rate_at_positive_stress(self, stress):
        return safe_pow(jnp.maximum(stress - self.tau_y, 0.0) / self.m, 1.0 / self.n)

    def _excess_stress(self, shear_rate):
        """σ(γ̇) − σ_y = m γ̇ⁿ [Pa] for γ̇ >= 0, without the cancellation of the difference."""
        return self.m * safe_pow(shear_rate, self.n)

    def regularized_viscosity(
        self,
        shear_rate: Float[ArrayLike, " *shape"],
        *,
        method: Regularization = "papanastasiou",
        M: Float[ArrayLike, ""] | None = None,
        epsilon: Float[ArrayLike, ""] | None = None,
    ) -> Float[Array, " *shape"]:
        """A viscosity [Pa s] that is finite at rest, for solvers that cannot represent a rigid plug (lattice
        Boltzmann, finite elements); the 1/γ̇ of the yield term is smoothed:

        * ``"papanastasiou"`` (Papanastasiou 1987, J. Rheol. 31:385): η = m γ̇^(n−1) + σ_y (1 − e^{−Mγ̇})/γ̇,
          with the stress-growth time ``M`` [s] (> 0). η(0) = σ_y M + m γ̇^(n−1)|₀ (σ_y M + η_p for Bingham);
          the regularised stress differs from the exact one by σ_y e^{−Mγ̇}, exponentially small for
          γ̇ ≫ 1/M.
        * ``"bercovier-engelman"`` (Bercovier & Engelman 1980, J. Comput. Phys. 36:313):
          η = m γ̇^(n−1) + σ_y/√(γ̇² + ε²), with the shear-rate scale ``epsilon`` [1/s] (> 0); η(0) = σ_y/ε +
          m γ̇^(n−1)|₀; the stress error is σ_y(1 − γ̇/√(γ̇²+ε²)) ≈ σ_y ε²/(2γ̇²), algebraic.

        Both are first-order in the parameter: in pipe flow the unyielded core creeps as a fluid of viscosity
        ~σ_y M (or σ_y/ε), and the relative error of Q is ∝ 1/M (∝ ε), with a constant that grows as the
        plug fills the needle (measured for a Bingham ink with σ_w = 1 Pa, η_p = 1 Pa s: relative error of Q
        ≈ (0.86 s)/M and ε·(0.94 s) at φ = σ_y/σ_w = 0.5, (95 s)/M and ε·(104 s) at φ = 0.9; the small
        parameter is η_p/(σ_y M), resp. η_p ε/σ_y; ``docs/pipe.md``, tested). For n < 1 the
        power-law term itself still diverges at γ̇ = 0 (as ``PowerLaw``); an LB solver needs its own
        viscosity cap there. The exact pipe solution (``pipe.solve``) needs no regularisation.
        """
        method_, parameter = _regularization_parameter(type(self).__name__, method, M, epsilon)
        rate = jnp.abs(_as_float(shear_rate))
        return _power_law_viscosity(self.m, self.n, rate) + self.tau_y * _inverse_rate_regularized(
            rate, method_, parameter
        )

    def valid(self):
        """σ_y >= 0, m > 0, n > 0 (all finite)."""
        return _in_range(self.tau_y, 0.0, jnp.inf) & _positive(self.m) & _positive(self.n)


class Bingham(HerschelBulkley):
    """Bingham plastic σ = σ_y + η_p γ̇ above the yield stress (Bingham 1922): ``HerschelBulkley`` with n = 1.

    Fields (as ``HerschelBulkley``): tau_y = σ_y [Pa] >= 0; m = the plastic viscosity η_p [Pa s] > 0 (also
    readable as ``eta_p``); n = 1.
    """

    def __init__(self, tau_y, eta_p):
        check_value("Bingham", "eta_p", eta_p, low=0.0, low_open=True, unit="Pa s")
        super().__init__(tau_y, eta_p, 1.0)

    @property
    def eta_p(self) -> jax.Array:
        """Plastic viscosity η_p = m [Pa s]."""
        return self.m


class Casson(AbstractInk):
    """Casson fluid (Casson 1959): rigid while |σ| <= σ_y, and √σ = √σ_y + √(η_c γ̇) for γ̇ > 0, i.e.

        σ = (√σ_y + √(η_c γ̇))²,   η(γ̇) = (√(σ_y/γ̇) + √η_c)²,   γ̇(σ) = (√σ − √σ_y)²/η_c  (σ > σ_y).

    Conventions at rest as ``HerschelBulkley``: ``viscosity(0)`` = inf for σ_y > 0 (η_c for σ_y = 0),
    ``stress(0)`` = 0, ``shear_rate_at_stress`` exactly 0 below the yield stress. Note ∂σ/∂σ_y =
    1 + √(η_c γ̇/σ_y) diverges as σ_y → 0: derivatives in ``tau_y`` at exactly 0 are infinite.

    Fields:
        tau_y: yield stress σ_y [Pa], >= 0.
        eta_c: Casson viscosity η_c [Pa s], > 0 (the high-shear viscosity).
    """

    tau_y: jax.Array
    eta_c: jax.Array

    def __init__(self, tau_y, eta_c):
        check_value("Casson", "tau_y", tau_y, low=0.0, unit="Pa")
        check_value("Casson", "eta_c", eta_c, low=0.0, low_open=True, unit="Pa s")
        self.tau_y, self.eta_c = _as_floats(tau_y, eta_c)

    def viscosity(self, shear_rate: Float[ArrayLike, " *shape"]) -> Float[Array, " *shape"]:
        rate = jnp.abs(_as_float(shear_rate))
        positive = rate > 0
        safe = jnp.where(positive, rate, 1.0)
        value = (jnp.sqrt(self.tau_y / safe) + jnp.sqrt(self.eta_c)) ** 2
        at_zero = jnp.where(self.tau_y > 0, jnp.inf, self.eta_c)
        return jnp.where(positive, value, at_zero)

    def stress(self, shear_rate: Float[ArrayLike, " *shape"]) -> Float[Array, " *shape"]:
        shear_rate = _as_float(shear_rate)
        rate = jnp.abs(shear_rate)
        return jnp.sign(shear_rate) * (self.tau_y + self._excess_stress(rate))

    def log_stress(self, log_shear_rate: Float[ArrayLike, " *shape"]) -> Float[Array, " *shape"]:
        return 2.0 * jnp.log(
            jnp.sqrt(self.tau_y) + jnp.sqrt(self.eta_c) * jnp.exp(0.5 * jnp.asarray(log_shear_rate))
        )

    def stress_limit(self):
        return jnp.full_like(self.tau_y * self.eta_c, jnp.inf)

    def yield_stress(self) -> jax.Array:
        return self.tau_y + jnp.zeros_like(self.eta_c)

    def _shear_rate_at_positive_stress(self, stress):
        # (√σ − √σ_y)² = ((σ − σ_y)/(√σ + √σ_y))²: no cancellation next to the yield stress
        flowing = stress > self.tau_y
        excess = jnp.where(flowing, stress - self.tau_y, 0.0)
        root_sum = jnp.sqrt(jnp.where(flowing, stress, 1.0)) + jnp.sqrt(self.tau_y)
        return jnp.where(flowing, (excess / root_sum) ** 2 / self.eta_c, 0.0)

    def _excess_stress(self, shear_rate):
        """σ(γ̇) − σ_y = 2√(σ_y η_c γ̇) + η_c γ̇ [Pa] for γ̇ >= 0."""
        viscous = self.eta_c * shear_rate
        positive = (viscous > 0) & (self.tau_y > 0)
        cross = jnp.sqrt(jnp.where(positive, self.tau_y * viscous, 1.0))
        return jnp.where(positive, 2.0 * cross, 0.0) + viscous

    def regularized_viscosity(
        self,
        shear_rate: Float[ArrayLike, " *shape"],
        *,
        method: Regularization = "papanastasiou",
        M: Float[ArrayLike, ""] | None = None,
        epsilon: Float[ArrayLike, ""] | None = None,
    ) -> Float[Array, " *shape"]:
        """A viscosity [Pa s] finite at rest (see ``HerschelBulkley.regularized_viscosity``), smoothing the
        √(σ_y/γ̇) of the Casson law:

        * ``"papanastasiou"``: η = (√η_c + √σ_y (1 − e^{−√(Mγ̇)})/√γ̇)², M [s] > 0; η(0) = (√η_c + √(σ_y M))²
          (the Papanastasiou–Casson form, e.g. Neofytou 2005);
        * ``"bercovier-engelman"``: η = (√η_c + √σ_y (γ̇² + ε²)^(−1/4))², ε [1/s] > 0; η(0) = (√η_c +
          √(σ_y/ε))².

        The stress error decays like e^{−√(Mγ̇)} (resp. algebraically) away from the plug; flow errors are
        first order in 1/M (resp. ε), as for Herschel–Bulkley.
        """
        method_, parameter = _regularization_parameter("Casson", method, M, epsilon)
        rate = jnp.abs(_as_float(shear_rate))
        if method_ == "papanastasiou":
            # (1 − e^{−√M x})/x with x = √γ̇ (→ √M at rest)
            root = jnp.sqrt(jnp.where(rate > 0, rate, 1.0))
            root = jnp.where(rate > 0, root, 0.0)
            factor = _inverse_rate_regularized(root, method_, jnp.sqrt(parameter))
        else:
            factor = jnp.sqrt(_inverse_rate_regularized(rate, method_, parameter))
        return (jnp.sqrt(self.eta_c) + jnp.sqrt(self.tau_y) * factor) ** 2

    def valid(self):
        """σ_y >= 0, η_c > 0 (all finite)."""
        return _in_range(self.tau_y, 0.0, jnp.inf) & _positive(self.eta_c)


class Regularized(AbstractInk):
    """A yield-stress ink with a stated regularisation: ``viscosity`` is the finite
    ``ink.regularized_viscosity(shear_rate, method=…, M=…, epsilon=…)`` (Papanastasiou or Bercovier–Engelman,
    see ``HerschelBulkley.regularized_viscosity``), so solvers that need a finite viscosity at rest (the lattice
    Boltzmann solver, ``docs/lbm.md`` "Yield-stress inks") treat it as a generalized Newtonian ink. Its flow
    curve σ(γ̇) = η_reg(γ̇)γ̇ is strictly increasing (no yield stress: ``yield_stress()`` is 0), and ``pipe.solve``
    of a ``Regularized`` ink is the exact flow of the regularised model (the regularisation error alone is its
    difference from ``pipe.solve`` of ``ink``).

    Fields:
        ink: a ``HerschelBulkley`` (or ``Bingham``) or ``Casson`` ink.
        method: ``"papanastasiou"`` (needs ``M``) or ``"bercovier-engelman"`` (needs ``epsilon``); static.
        M: Papanastasiou stress-growth time [s] (> 0), or None.
        epsilon: Bercovier–Engelman shear-rate scale [1/s] (> 0), or None.
    """

    ink: HerschelBulkley | Casson
    method: Regularization = eqx.field(static=True)
    M: jax.Array | None
    epsilon: jax.Array | None

    def __init__(self, ink, method: Regularization = "papanastasiou", *, M=None, epsilon=None):
        if not isinstance(ink, HerschelBulkley | Casson):
            raise ValueError(
                f"Regularized: 'ink' must be a yield-stress ink (HerschelBulkley, Bingham, Casson), got "
                f"{type(ink).__name__}"
            )
        method_, parameter = _regularization_parameter("Regularized", method, M, epsilon)
        if (M is not None) and (epsilon is not None):
            raise ValueError(
                "Regularized: give 'M' (papanastasiou) or 'epsilon' (bercovier-engelman), not both"
            )
        self.ink, self.method = ink, method_
        self.M = parameter if method_ == "papanastasiou" else None
        self.epsilon = parameter if method_ == "bercovier-engelman" else None

    def viscosity(self, shear_rate: Float[ArrayLike, " *shape"]) -> Float[Array, " *shape"]:
        return self.ink.regularized_viscosity(shear_rate, method=self.method, M=self.M, epsilon=self.epsilon)

    def log_stress(self, log_shear_rate: Float[ArrayLike, " *shape"]) -> Float[Array, " *shape"]:
        t = jnp.asarray(log_shear_rate)
        return jnp.log(self.viscosity(jnp.exp(t))) + t

    def stress_limit(self):
        return self.ink.stress_limit()

    def log_shear_rate_scale(self):
        """ln of the shear rate where the regularisation acts: ln(1/M) or ln ε."""
        return -jnp.log(self.M) if self.method == "papanastasiou" else jnp.log(self.epsilon)

    def _time(self):
        """M (Papanastasiou) or 1/ε (Bercovier–Engelman) [s]: η_reg(0) − η_viscous(0) = σ_y × this."""
        return self.M if self.method == "papanastasiou" else 1.0 / self.epsilon

    def _log_shear_rate_bracket(self, log_stress):
        # σ_reg(γ̇) lies between the viscous part alone and the viscous part plus σ_y γ̇ × time
        # ((1 − e^{−x}) <= x, γ̇/√(γ̇² + ε²) <= γ̇/ε; for Casson √σ_reg <= √γ̇ (√η_c + √(σ_y time)))
        ink, time = self.ink, self._time()
        if isinstance(ink, Casson):
            hi = log_stress - jnp.log(ink.eta_c)
            lo = log_stress - 2.0 * jnp.log(jnp.sqrt(ink.eta_c) + jnp.sqrt(ink.tau_y * time))
            return lo, hi
        hi = (log_stress - jnp.log(ink.m)) / ink.n
        plastic = jnp.where(
            ink.tau_y > 0,
            log_stress - jnp.log(2.0 * jnp.where(ink.tau_y > 0, ink.tau_y, 1.0) * time),
            jnp.inf,
        )
        lo = jnp.minimum(plastic, (log_stress - jnp.log(2.0 * ink.m)) / ink.n)
        return lo, hi

    def _shear_rate_at_positive_stress(self, stress):
        return invert_flow_curve(self, stress)

    def valid(self):
        return self.ink.valid() & _positive(self._time())


MODELS: dict[str, type[AbstractInk]] = {
    "newtonian": Newtonian,
    "power-law": PowerLaw,
    "cross": Cross,
    "carreau-yasuda": CarreauYasuda,
    "herschel-bulkley": HerschelBulkley,
    "bingham": Bingham,
    "casson": Casson,
}
_ALIASES = {
    "powerlaw": "power-law",
    "power_law": "power-law",
    "cy": "carreau-yasuda",
    "carreau_yasuda": "carreau-yasuda",
    "carreauyasuda": "carreau-yasuda",
    "hb": "herschel-bulkley",
    "herschel_bulkley": "herschel-bulkley",
    "herschelbulkley": "herschel-bulkley",
}
_PARAMETERS = {
    "newtonian": ("eta",),
    "power-law": ("m", "n"),
    "cross": ("eta0", "K", "alpha", "eta_inf"),
    "carreau-yasuda": ("eta0", "eta_inf", "K", "a1", "a2"),
    "herschel-bulkley": ("tau_y", "m", "n"),
    "bingham": ("tau_y", "eta_p"),
    "casson": ("tau_y", "eta_c"),
}
_REQUIRED = {
    "newtonian": ("eta",),
    "power-law": ("m", "n"),
    "cross": ("eta0", "K", "alpha"),
    "carreau-yasuda": ("eta0", "eta_inf", "K", "a1", "a2"),
    "herschel-bulkley": ("tau_y", "m", "n"),
    "bingham": ("tau_y", "eta_p"),
    "casson": ("tau_y", "eta_c"),
}


def make_ink(model: str, **parameters) -> AbstractInk:
    """Build a model by name (``newtonian``, ``power-law``, ``cross``, ``carreau-yasuda``, and the yield-stress
    models ``herschel-bulkley`` (alias ``hb``), ``bingham``, ``casson``) from keywords.

    Raises ``ValueError`` naming an unknown model, an unknown parameter or a missing one.
    """
    key = model.strip().lower()
    key = _ALIASES.get(key, key)
    if key not in MODELS:
        raise ValueError(f"unknown ink model {model!r}; valid models: {', '.join(MODELS)}")
    allowed = _PARAMETERS[key]
    unknown = sorted(set(parameters) - set(allowed))
    if unknown:
        raise ValueError(f"model {key!r}: unknown parameter(s) {unknown}; valid parameters: {list(allowed)}")
    missing = [p for p in _REQUIRED[key] if p not in parameters]
    if missing:
        raise ValueError(f"model {key!r}: missing parameter(s) {missing}; it needs {list(_REQUIRED[key])}")
    return MODELS[key](**parameters)
