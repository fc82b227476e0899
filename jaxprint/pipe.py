"""Steady laminar flow of a generalized Newtonian ink through a straight circular needle.

Conventions (``ARCHITECTURE.md``, ``pipe.md``): flow in +z, pressure gradient G = dp/dz < 0 [Pa/m], β = −G/2,
radius A [m]; the shear stress is linear in r for every ink, σ(r) = β r (pub1 eq. (2)/(S-73)), the wall stress
σ_w = β A, the mean stress σ̄ = 2σ_w/3 (S-74); shear rate γ̇ = −∂u/∂r >= 0.

Two methods:

``method="exact"``
    Integrates over the shear rate. With g the inverse flow curve (γ̇ = g(σ)), the Rabinowitsch–Mooney
    relations (``pipe.md`` §2.11) become, after the substitution σ = σ(γ̇),

        Q     = (π/β³) ∫_0^{γ̇_w} σ² γ̇ σ′ dγ̇,        u(r) = (1/β) ∫_{γ̇(r)}^{γ̇_w} γ̇ σ′ dγ̇,
        γ̄     = 2/(A²β²) ∫_0^{γ̇_w} σ γ̇ σ′ dγ̇,      η̄   = 2/(A²β²) ∫_0^{γ̇_w} σ² σ′/γ̇ dγ̇,

    so only one inversion (γ̇_w = g(σ_w)) is needed and every integrand is an explicit function of γ̇. The
    integrals are evaluated in t = ln γ̇ (where the integrands are smooth and decay like e^{(1…4)t}) by composite
    Gauss–Legendre quadrature on ``panels`` panels of ``quadrature_order`` nodes, from 20 e-folds below
    min(γ̇_w, the model's transition rate) up to γ̇_w. Newtonian and power-law inks use closed forms (thesis
    (3.2)–(3.5), (3.14)–(3.17)).

``method="piecewise"``
    The thesis's piecewise power-law algorithm (pub1 §1, SI S-1.1–S-1.6, ``pipe.md`` §2) with the numerically
    stable anchored forms of ``pipe.md`` §2.5–2.7: ``intervals`` = P log-spaced power-law intervals between
    ``shear_rate_range`` = (Γ̇_first, Γ̇_last) plus a Newtonian interval at each end (the tool's convention).

Yield-stress inks (``HerschelBulkley``, ``Bingham``, ``Casson``; ``docs/pipe.md`` "Yield-stress inks")
    A rigid plug r < r_p = σ_y/β moves at u_max; outside it γ̇ = γ̇(β r). Closed forms (Buckingham–Reiner for
    Bingham, its Herschel–Bulkley and Casson generalisations) written as sums of positive terms in the excess
    wall stress σ_w − σ_y, so they stay accurate and differentiable up to the yield stress (``_pipe/yield_stress.py``).
    ``method="exact"`` only (the piecewise power-law intervals cannot represent a yield stress). A wall stress
    at or below σ_y gives the no-flow solution (Q = 0, plug_radius = A) with ``result = below_yield_stress``.

Flow-rate input solves ln Q(β) = ln Q* for ln β by safeguarded Newton with the exact derivative
d ln Q/d ln β = π A³ γ̇_w/Q − 3 (from the Rabinowitsch–Mooney form), and differentiates the solution
implicitly. Everything is float64-accurate (enable ``jax_enable_x64``), jittable, vmappable and differentiable
with respect to every ink parameter, the radius, G or Q.

Every solution carries ``result`` (:class:`jaxprint.results.RESULTS`, an array leaf of the solution's shape):
``successful``, ``invalid_parameter`` (a traced ink parameter outside ``ink.valid()``, or a radius or drive
<= 0; concrete ones raise ``ValueError`` first), ``stress_limit`` (σ_w at or above the ink's stress limit),
``below_yield_stress`` (σ_w <= σ_y of a yield-stress ink: no flow), ``nonfinite`` or ``max_steps_reached`` (the
flow-rate iteration missed Q* by more than 1e-9 relative).
"""

from __future__ import annotations

import functools
from typing import Literal, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._numerics import (
    check_value,
    gauss_legendre,
    is_concrete,
    one_minus_pow_over_p,
    safe_pow,
    warn_if_float32,
)
from ._pipe.yield_stress import (
    is_yield_stress_ink,
    log_excess_for_flow_rate,
    yield_fields,
    yield_inner_flow,
    yield_shear_rate,
    yield_velocity,
)
from .results import RESULTS, fail_if, invalid_if, raise_if_failed
from .rheology import AbstractInk, Newtonian, PowerLaw, Tabulated

__all__ = ["PipeSolution", "PiecewiseTable", "solve", "flow_rate", "pressure_gradient_for_flow_rate"]

Method = Literal["exact", "piecewise"]

#: e-folds of ln γ̇ integrated below min(γ̇_w, transition rate); every integrand decays at least like e^{2t}
#: there (Newtonian plateau), so the truncated tail is below e^{-40} ≈ 4e-18 of the integrand's scale.
_LOG_TAIL = 20.0
_MAX_FLOW_RATE_ITERATIONS = 100


class _Config(NamedTuple):
    """Static configuration of a solve (hashable; selects code paths at trace time)."""

    method: str
    quadrature_order: int
    panels: int
    intervals: int
    shear_rate_first: float
    shear_rate_last: float


class PiecewiseTable(eqx.Module):
    """The piecewise power-law representation of one solve (pub1 S-1…S-9; indices as the reference tool).

    Fields (P = ``intervals``; interval j = 0 is Newtonian on [0, Γ̇_0), j = 1…P power laws, j = P+1 Newtonian
    on [Γ̇_P, ∞)):
        bound_shear_rate: Γ̇_j, j = 0…P [1/s] (S-5).
        bound_radius: R_j = σ(Γ̇_j)/β, j = 0…P [m] (S-42).
        flow_index: n_j, j = 0…P+1 [-] (S-8; 1 at both ends, S-3/S-4).
        consistency: K_j, j = 0…P+1 [Pa s^n_j] (S-9).
        wall_interval: k, the interval that contains the wall (S-51).
    """

    bound_shear_rate: jax.Array
    bound_radius: jax.Array
    flow_index: jax.Array
    consistency: jax.Array
    wall_interval: jax.Array

    def _anchors(self):
        """(Γ̇_a, R_a) per interval: upper bound for j <= P, lower bound for the last (pipe.md §2.5)."""
        rate = jnp.concatenate([self.bound_shear_rate, self.bound_shear_rate[-1:]], axis=-1)
        radius = jnp.concatenate([self.bound_radius, self.bound_radius[-1:]], axis=-1)
        return rate, radius

    def _limits(self, radius):
        """Interval limits [lo_j, hi_j] clipped to the channel [0, A]."""
        zero = jnp.zeros_like(self.bound_radius[..., :1])
        lo = jnp.concatenate([zero, self.bound_radius], axis=-1)
        hi = jnp.concatenate([self.bound_radius, jnp.full_like(zero, jnp.inf)], axis=-1)
        return jnp.minimum(lo, radius), jnp.minimum(hi, radius)

    def _rate(self, r, j):
        """γ̇_j(r) = Γ̇_a (r/R_a)^(1/n_j) (stable form of pub1 eq. (5)/(S-48))."""
        rate_a, radius_a = self._anchors()
        return rate_a[j] * safe_pow(r / radius_a[j], 1.0 / self.flow_index[j])


class PipeSolution(eqx.Module):
    """Steady pipe flow of one ink in one needle (SI units).

    Fields:
        ink: the ink model.
        radius: channel radius A [m].
        pressure_gradient: G = dp/dz < 0 [Pa/m].
        flow_rate: volumetric flow rate Q [m³/s] (pub1 (S-64)).
        u_max: centre-line velocity [m/s].
        u_avg: mean velocity Q/(πA²) [m/s].
        wall_shear_rate: γ̇_w [1/s].
        wall_shear_stress: σ_w = −G A/2 [Pa].
        mean_shear_rate: area average of γ̇ [1/s] (S-65/S-66).
        mean_viscosity: area average of η [Pa s] (S-67–S-71; ``inf`` for a power law with n <= 1/3, and for a
            yield-stress ink with σ_y > 0, whose plug of positive area has η = ∞).
        mean_shear_stress: area average of σ, −G A/3 [Pa] (S-74).
        plug_radius: radius r_p = σ_y/β = A σ_y/σ_w [m] of the rigid core of a yield-stress ink (moving at
            u_max, γ̇ = 0 inside); 0 for inks without a yield stress; A when σ_w <= σ_y (no flow).
        result: :class:`jaxprint.results.RESULTS` item per solve: ``successful``, ``invalid_parameter``
            (traced ink parameter outside ``ink.valid()``, radius or drive <= 0), ``stress_limit`` (wall stress
            at or above the ink's stress limit), ``below_yield_stress`` (σ_w <= σ_y: the ink does not flow; the
            numbers are then the exact no-flow solution: Q = u = γ̇ = 0, plug_radius = A), ``nonfinite`` (a
            non-finite or non-positive Q, u_max, γ̇_w or mean γ̇), ``max_steps_reached`` (flow-rate iteration
            off Q* by more than 1e-9 relative). Otherwise the numbers of a non-successful solve are not
            meaningful.
        iterations: Newton iterations of the flow-rate solve (0 for pressure input).
        beyond_range: True if γ̇_w lies outside the range where the viscosity is known: ``shear_rate_range``
            for the piecewise method, the measured points for a ``Tabulated`` ink (the ink is then
            extrapolated as Newtonian, pipe.md §2.9; ``solve`` also warns for concrete inputs).
        table: the piecewise representation (piecewise method) or ``None``.
        method, quadrature_order, panels: static configuration.

    The profile methods take an array of radii for one solution; for a batch of solutions (from ``vmap``),
    map them with ``jax.vmap`` as well.
    """

    ink: AbstractInk
    radius: jax.Array
    pressure_gradient: jax.Array
    flow_rate: jax.Array
    u_max: jax.Array
    u_avg: jax.Array
    wall_shear_rate: jax.Array
    wall_shear_stress: jax.Array
    mean_shear_rate: jax.Array
    mean_viscosity: jax.Array
    mean_shear_stress: jax.Array
    plug_radius: jax.Array
    result: RESULTS
    iterations: jax.Array
    beyond_range: jax.Array
    table: PiecewiseTable | None
    method: str = eqx.field(static=True)
    quadrature_order: int = eqx.field(static=True)
    panels: int = eqx.field(static=True)

    @property
    def converged(self) -> jax.Array:
        """Boolean array: ``result == RESULTS.successful``."""
        return self.result == RESULTS.successful

    @property
    def plug_velocity(self) -> jax.Array:
        """Velocity of the rigid core r <= plug_radius [m/s]: u_max (for an ink without a yield stress the
        core shrinks to the centre line)."""
        return self.u_max

    # ---------------------------------------------------------------------------------------- profiles
    def _check_radii(self, r):
        r = jnp.asarray(r, dtype=self.radius.dtype)
        if is_concrete(r, self.radius):
            rr, a = np.asarray(r), np.asarray(self.radius)
            if np.any(~np.isfinite(rr)) or np.any(rr < 0) or np.any(rr > a * (1 + 1e-12)):
                raise ValueError(f"PipeSolution: radial position 'r' must lie in [0, {float(np.max(a)):g}] m")
        return jnp.clip(r, 0.0, self.radius)

    @property
    def _beta(self):
        return -0.5 * self.pressure_gradient

    def _profile(self, kind, r):
        return _profile_compiled(self, kind, self._check_radii(r))

    def shear_stress(self, r: Float[ArrayLike, "*radii"]) -> Float[Array, "*batch *radii"]:
        """σ(r) = −G r/2 [Pa] (pub1 eq. (2)) at radii r [m]."""
        return self._beta * self._check_radii(r)

    def shear_rate(self, r: Float[ArrayLike, "*radii"]) -> Float[Array, "*batch *radii"]:
        """γ̇(r) [1/s] at radii r [m] (pub1 eq. (5) for the piecewise method; γ̇ = g(σ(r)) for the exact)."""
        return self._profile("shear_rate", r)

    def viscosity(self, r: Float[ArrayLike, "*radii"]) -> Float[Array, "*batch *radii"]:
        """η(r) [Pa s] at radii r [m] (η = σ/γ̇; the zero-shear value at r = 0; ``inf`` in the plug
        r <= plug_radius of a yield-stress ink)."""
        return self._profile("viscosity", r)

    def velocity(self, r: Float[ArrayLike, "*radii"]) -> Float[Array, "*batch *radii"]:
        """u(r) [m/s] at radii r [m] (pub1 eq. (6)/(S-58); u(r) = ∫_r^A γ̇ dr′; u_max in a plug)."""
        return self._profile("velocity", r)

    def partial_flow_rate(self, r: Float[ArrayLike, "*radii"]) -> Float[Array, "*batch *radii"]:
        """Q(r) = 2π ∫_0^r u r′ dr′ [m³/s], the flow through the disc of radius r (thesis (3.21))."""
        return self._profile("partial_flow_rate", r)

    def flux_fraction(self, r):
        """ω(r) = Q(r)/Q, the fraction of the flow inside radius r (thesis (3.21)–(3.24)); 0 where nothing
        flows (a yield-stress ink below its yield stress)."""
        flowing = self.flow_rate > 0
        return jnp.where(flowing, self.partial_flow_rate(r) / jnp.where(flowing, self.flow_rate, 1.0), 0.0)


@functools.partial(jax.jit, static_argnums=(1,))
def _profile_compiled(sol: PipeSolution, kind: str, r):
    """Profiles of a solution at radii r (already checked to lie in [0, A])."""
    beta, radius = sol._beta, sol.radius
    closed = isinstance(sol.ink, Newtonian | PowerLaw)
    if kind == "shear_rate":
        if sol.method == "piecewise":
            return _piecewise_shear_rate(sol.table, r)
        if is_yield_stress_ink(sol.ink):
            return yield_shear_rate(sol.ink, beta, radius, r)
        return _exact_shear_rate(sol.ink, beta * r)
    if kind == "viscosity":
        if is_yield_stress_ink(sol.ink):
            return sol.ink.viscosity(yield_shear_rate(sol.ink, beta, radius, r))  # inf in the plug
        if sol.method == "piecewise":
            rate = _piecewise_shear_rate(sol.table, r)
            positive = r > 0
            return jnp.where(positive, beta * r / jnp.where(positive, rate, 1.0), sol.table.consistency[0])
        return sol.ink.viscosity(_exact_shear_rate(sol.ink, beta * r))
    if kind == "velocity":
        if sol.method == "piecewise":
            return _piecewise_velocity(sol.table, radius, r)
        if is_yield_stress_ink(sol.ink):
            return yield_velocity(sol.ink, beta, radius, r)
        if closed:
            return _closed_velocity(sol.ink, beta, radius, r)
        return _exact_velocity(sol.ink, beta, radius, r, sol.quadrature_order, sol.panels)
    if kind == "partial_flow_rate":
        if sol.method == "piecewise":
            return _piecewise_partial_flow(sol.table, radius, r)
        if is_yield_stress_ink(sol.ink):
            # Q(r) = π [r² u(r) + ∫_0^r r′² γ̇ dr′] (integration by parts, as below)
            u = yield_velocity(sol.ink, beta, radius, r)
            return jnp.pi * (r**2 * u + yield_inner_flow(sol.ink, beta, radius, r))
        if closed:
            return sol.flow_rate * _closed_flux_fraction(sol.ink, r / radius)
        return _exact_partial_flow(sol.ink, beta, radius, r, sol.quadrature_order, sol.panels)
    raise ValueError(f"unknown profile {kind!r}")


# ============================================================================================ closed forms


def _power_law_params(ink):
    if isinstance(ink, Newtonian):
        return ink.eta, jnp.ones_like(ink.eta)
    return ink.m, ink.n


def _closed_fields(ink, beta, radius):
    """Newtonian (thesis (3.2)–(3.5)) and power-law (3.14)–(3.17) closed forms."""
    m, n = _power_law_params(ink)
    tau_w = beta * radius
    rate_w = safe_pow(tau_w / m, 1.0 / n)
    u_max = rate_w * radius * n / (n + 1.0)
    q = jnp.pi * radius**3 * rate_w * n / (3.0 * n + 1.0)
    mean_rate = rate_w * 2.0 * n / (2.0 * n + 1.0)
    eta_w = tau_w / rate_w
    finite = n > 1.0 / 3.0
    mean_eta = jnp.where(finite, 2.0 * eta_w * n / jnp.where(finite, 3.0 * n - 1.0, 1.0), jnp.inf)
    return q, u_max, rate_w, mean_rate, mean_eta


def _closed_velocity(ink, beta, radius, r):
    m, n = _power_law_params(ink)
    coefficient = safe_pow(beta / m, 1.0 / n) * n / (n + 1.0)
    p = 1.0 + 1.0 / n
    return coefficient * (safe_pow(radius, p) - safe_pow(r, p))  # (3.14)


def _closed_flux_fraction(ink, x):
    _, n = _power_law_params(ink)
    return (3 * n + 1) / (n + 1) * x**2 - 2 * n / (n + 1) * safe_pow(x, 3.0 + 1.0 / n)  # (3.24)


def _closed_beta_for_flow_rate(ink, radius, q):
    m, n = _power_law_params(ink)
    # corrected thesis (3.18): −G = 2m [(3n+1) Q/(n π A^(3+1/n))]^n, i.e. β = (m/A) [(3n+1)Q/(nπA³)]^n
    return m / radius * safe_pow((3.0 * n + 1.0) * q / (n * jnp.pi * radius**3), n)


# ============================================================================================ exact method


def _exact_shear_rate(ink, stress):
    limit = ink.stress_limit()
    below = stress < limit
    rate = ink._shear_rate_at_positive_stress(jnp.where(below, stress, 0.0))
    return jnp.where(below, rate, jnp.inf)


def _panel_edges(ink, log_rate_w, panels):
    """Edges in t = ln γ̇ of the composite quadrature: uniform from t_low to ln γ̇_w, plus model knots."""
    scale = ink.log_shear_rate_scale()
    top = log_rate_w if scale is None else jnp.minimum(log_rate_w, scale)
    t_low = top - _LOG_TAIL
    if isinstance(ink, Tabulated):
        t_low = jnp.minimum(t_low, ink.log_shear_rate[0] - _LOG_TAIL)
    fraction = jnp.linspace(0.0, 1.0, panels + 1, dtype=jnp.result_type(float))
    edges = t_low + (log_rate_w - t_low) * fraction
    if isinstance(ink, Tabulated):
        # the interpolant is cubic between knots (C¹ across them): put panel edges on the knots
        knots = jnp.clip(ink.log_shear_rate, t_low, log_rate_w)
        edges = jnp.sort(jnp.concatenate([edges, knots]))
    return edges


def _integrate_log(ink, edges, lower, upper, order, integrands):
    """Composite Gauss–Legendre over t in [lower, upper] ∩ panels; returns Σ w f for each integrand.

    ``integrands(rate, stress, slope)`` returns a tuple of arrays; ``slope`` = d ln σ/d ln γ̇.
    """
    xi, wi = gauss_legendre(order)
    lower = jnp.clip(lower, edges[0], edges[-1])  # ±inf limits (r = 0) become empty or full ranges
    upper = jnp.clip(upper, lower, edges[-1])
    a = jnp.clip(edges[:-1], lower, upper)
    b = jnp.clip(edges[1:], lower, upper)
    half = 0.5 * (b - a)
    t = (0.5 * (a + b))[:, None] + half[:, None] * xi[None, :]
    w = half[:, None] * wi[None, :]
    log_stress, slope = jax.jvp(ink.log_stress, (t,), (jnp.ones_like(t),))
    values = integrands(jnp.exp(t), jnp.exp(log_stress), slope)
    return tuple(jnp.sum(w * v) for v in values)


def _exact_fields(ink, beta, radius, order, panels):
    tau_w = beta * radius
    rate_w = _exact_shear_rate(ink, tau_w)
    finite = jnp.isfinite(rate_w)
    log_rate_w = jnp.log(jnp.where(finite, rate_w, 1.0))
    edges = _panel_edges(ink, log_rate_w, panels)

    def integrands(rate, stress, slope):
        base = slope * stress * rate  # γ̇ σ′ dγ̇/dt = s σ γ̇
        return base * stress**2, base, base * stress, base * stress**2 / rate**2

    i_q, i_u, i_rate, i_eta = _integrate_log(ink, edges, -jnp.inf, log_rate_w, order, integrands)
    q = jnp.pi * i_q / beta**3
    u_max = i_u / beta
    mean_rate = 2.0 * i_rate / (radius * beta) ** 2
    mean_eta = 2.0 * i_eta / (radius * beta) ** 2
    return q, u_max, rate_w, mean_rate, mean_eta


def _exact_velocity(ink, beta, radius, r, order, panels):
    tau_w = beta * radius
    rate_w = _exact_shear_rate(ink, tau_w)
    log_rate_w = jnp.log(rate_w)
    edges = _panel_edges(ink, log_rate_w, panels)

    def one(r_):
        rate = _exact_shear_rate(ink, beta * r_)
        lower = jnp.log(jnp.where(rate > 0, rate, 1.0))
        lower = jnp.where(rate > 0, lower, -jnp.inf)
        (i_u,) = _integrate_log(ink, edges, lower, log_rate_w, order, lambda g, s, sl: (sl * s * g,))
        return i_u / beta

    r = jnp.asarray(r)
    return jax.vmap(one)(r.ravel()).reshape(r.shape)


def _exact_partial_flow(ink, beta, radius, r, order, panels):
    tau_w = beta * radius
    log_rate_w = jnp.log(_exact_shear_rate(ink, tau_w))
    edges = _panel_edges(ink, log_rate_w, panels)
    u = _exact_velocity(ink, beta, radius, r, order, panels)

    def one(r_):
        rate = _exact_shear_rate(ink, beta * r_)
        upper = jnp.where(rate > 0, jnp.log(jnp.where(rate > 0, rate, 1.0)), -jnp.inf)
        (i_q,) = _integrate_log(ink, edges, -jnp.inf, upper, order, lambda g, s, sl: (sl * s**3 * g,))
        return i_q / beta**3

    r_flat = jnp.asarray(r).ravel()
    inner = jax.vmap(one)(r_flat).reshape(jnp.shape(r))
    # Q(r) = 2π ∫_0^r r′u dr′ = π [r² u(r) + ∫_0^r r′² γ̇ dr′] (integration by parts)
    return jnp.pi * (r**2 * u + inner)


# ============================================================================================ piecewise


def _piecewise_table(ink, beta, radius, config: _Config) -> PiecewiseTable:
    p = config.intervals
    log_first, log_last = np.log(config.shear_rate_first), np.log(config.shear_rate_last)
    j = jnp.arange(p + 1, dtype=jnp.result_type(float))
    log_bounds = log_first + (log_last - log_first) * j / p  # (S-5), tool indexing
    bounds = jnp.exp(log_bounds)
    eta = ink.viscosity(bounds)
    log_eta = jnp.log(eta)
    n_inner = 1.0 + (log_eta[:-1] - log_eta[1:]) / (log_bounds[:-1] - log_bounds[1:])  # (S-8)
    one = jnp.ones_like(n_inner[:1])
    n = jnp.concatenate([one, n_inner, one])
    k_inner = jnp.exp(
        0.5 * (log_eta[:-1] + log_eta[1:]) + 0.5 * (1.0 - n_inner) * (log_bounds[:-1] + log_bounds[1:])
    )
    consistency = jnp.concatenate([eta[:1], k_inner, eta[-1:]])  # (S-3), (S-9), (S-4)
    bound_radius = eta * bounds / beta  # (S-42)
    k = jnp.sum(bound_radius < radius)  # (S-51)
    return PiecewiseTable(bounds, bound_radius, n, consistency, k)


def _piecewise_fields(table: PiecewiseTable, beta, radius):
    n = table.flow_index
    lo, hi = table._limits(radius)
    j = jnp.arange(n.shape[0])
    active = hi > lo
    rate_hi = table._rate(hi, j)
    rate_lo = table._rate(lo, j)
    k = table.wall_interval
    rate_w = table._rate(radius, k)
    q = jnp.pi * jnp.sum(
        jnp.where(active, (hi**3 * rate_hi - lo**3 * rate_lo) / (3.0 + 1.0 / n), 0.0)
    )  # S-64
    u_max = jnp.sum(jnp.where(active, n / (n + 1.0) * (hi * rate_hi - lo * rate_lo), 0.0))  # S-57
    mean_rate = (
        2.0
        / radius**2
        * jnp.sum(jnp.where(active, (hi**2 * rate_hi - lo**2 * rate_lo) / (2.0 + 1.0 / n), 0.0))
    )  # S-66
    safe_hi = jnp.where(active, hi, 1.0)
    safe_rate_hi = jnp.where(active, rate_hi, 1.0)
    eta_part = (
        beta
        * safe_hi**3
        / safe_rate_hi
        * one_minus_pow_over_p(jnp.where(active, lo / safe_hi, 1.0), 3.0 - 1.0 / n)
    )
    mean_eta = 2.0 / radius**2 * jnp.sum(jnp.where(active, eta_part, 0.0))  # S-69/S-70
    return q, u_max, rate_w, mean_rate, mean_eta


def _piecewise_interval(table, r):
    return jnp.sum(table.bound_radius[None, :] <= jnp.ravel(r)[:, None], axis=-1).reshape(jnp.shape(r))


def _piecewise_shear_rate(table, r):
    return table._rate(r, _piecewise_interval(table, r))


def _piecewise_velocity(table, radius, r):
    n = table.flow_index
    lo, hi = table._limits(radius)
    j = jnp.arange(n.shape[0])
    active = hi > lo
    contribution = jnp.where(active, n / (n + 1.0) * (hi * table._rate(hi, j) - lo * table._rate(lo, j)), 0.0)
    # U_m = Σ_{j>=m} contribution_j (masked reverse cumulative sum of S-56/S-57), U_{P+2} = 0
    tail = jnp.concatenate([jnp.cumsum(contribution[::-1])[::-1], jnp.zeros_like(contribution[:1])])
    i = _piecewise_interval(table, r)
    hi_i = hi[i]
    u = n[i] / (n[i] + 1.0) * (hi_i * table._rate(hi_i, i) - r * table._rate(r, i)) + tail[i + 1]
    return jnp.where(r >= radius, 0.0, u)  # exact no-slip (the difference above can round to ~1e-19)


def _piecewise_partial_flow(table, radius, r):
    n = table.flow_index
    lo, hi = table._limits(radius)
    j = jnp.arange(n.shape[0])
    r_flat = jnp.ravel(r)[:, None]
    lo_r, hi_r = jnp.minimum(lo[None, :], r_flat), jnp.minimum(hi[None, :], r_flat)
    active = hi_r > lo_r
    part = (hi_r**3 * table._rate(hi_r, j) - lo_r**3 * table._rate(lo_r, j)) / (3.0 + 1.0 / n)
    inner = jnp.sum(jnp.where(active, part, 0.0), axis=-1).reshape(jnp.shape(r))
    u = _piecewise_velocity(table, radius, r)
    return jnp.pi * (r**2 * u + inner)


# ============================================================================================ drivers


def _fields(ink, beta, radius, config: _Config):
    """(fields tuple, table) for a pressure-driven solve."""
    if config.method == "piecewise":
        table = _piecewise_table(ink, beta, radius, config)
        return _piecewise_fields(table, beta, radius), table
    if isinstance(ink, Newtonian | PowerLaw):
        return _closed_fields(ink, beta, radius), None
    return _exact_fields(ink, beta, radius, config.quadrature_order, config.panels), None


def _log_flow_rate_and_slope(ink, log_beta, radius, config):
    """ln Q(β) and d ln Q/d ln β = π A³ γ̇_w/Q − 3 (exact for any GN fluid, incl. the piecewise one)."""
    (q, _, rate_w, _, _), _ = _fields(ink, jnp.exp(log_beta), radius, config)
    return jnp.log(q), jnp.pi * radius**3 * rate_w / q - 3.0


def _solve_log_beta(ink, radius, q_target, config):
    """Safeguarded Newton on f(ln β) = ln Q(β) − ln Q*; returns (ln β, iterations)."""
    log_target = jnp.log(q_target)
    # first guess: Newtonian with the viscosity at the apparent wall shear rate 4Q/(πA³)
    apparent = 4.0 * q_target / (jnp.pi * radius**3)
    eta_guess = ink.viscosity(apparent)
    x0 = jnp.log(4.0 * eta_guess * q_target / (jnp.pi * radius**4))
    x0 = jnp.where(jnp.isfinite(x0), x0, 0.0)

    def body(state):
        x, lo, hi, _, it = state
        f, df = _log_flow_rate_and_slope(ink, x, radius, config)
        f = f - log_target
        lo = jnp.where(f < 0, x, lo)
        hi = jnp.where(f > 0, x, hi)
        newton = x - f / df
        step = jnp.clip(newton - x, -10.0, 10.0)
        candidate = x + step
        inside = (
            (candidate >= lo) & (candidate <= hi) & jnp.isfinite(candidate)
        )  # inclusive: at the root x = lo or hi
        bisect = 0.5 * (lo + hi)
        x_new = jnp.where(f == 0, x, jnp.where(inside, candidate, bisect))
        return x_new, lo, hi, x_new - x, it + 1

    def cond(state):
        x, _, _, step, it = state
        return jnp.any(jnp.abs(step) > 1e-9 * (1.0 + jnp.abs(x))) & (it < _MAX_FLOW_RATE_ITERATIONS)

    inf = jnp.full_like(x0, jnp.inf)
    x, _, _, _, iterations = jax.lax.while_loop(cond, body, (x0, -inf, inf, inf, 0))
    for _ in range(2):  # quadratic convergence: two plain Newton steps reach machine precision
        f, df = _log_flow_rate_and_slope(ink, x, radius, config)
        x = jnp.where(jnp.isfinite((f - log_target) / df), x - (f - log_target) / df, x)
    return x, iterations + 2


@functools.partial(jax.custom_jvp, nondiff_argnums=(3,))
def _log_beta_for_flow_rate(ink, radius, q_target, config):
    """(ln β, iterations) with Q(β) = Q*; closed form for Newtonian and power-law inks (exact method)."""
    if config.method != "piecewise" and isinstance(ink, Newtonian | PowerLaw):
        return jnp.log(_closed_beta_for_flow_rate(ink, radius, q_target)), jnp.zeros((), jnp.int32)
    return _solve_log_beta(ink, radius, q_target, config)


@_log_beta_for_flow_rate.defjvp
def _log_beta_for_flow_rate_jvp(config, primals, tangents):
    ink, radius, q_target = primals
    d_ink, d_radius, d_q = tangents
    log_beta, iterations = _log_beta_for_flow_rate(ink, radius, q_target, config)

    # implicit function theorem on F(ln β, θ, A) = ln Q(β; θ, A) − ln Q* = 0
    def log_q(x, ink_, radius_):
        return _log_flow_rate_and_slope(ink_, x, radius_, config)[0]

    _, d_log_q = jax.jvp(lambda i, a: log_q(log_beta, i, a), (ink, radius), (d_ink, d_radius))
    slope = _log_flow_rate_and_slope(ink, log_beta, radius, config)[1]
    d_log_beta = (d_q / q_target - d_log_q) / slope
    return (log_beta, iterations), (d_log_beta, np.zeros(np.shape(iterations), dtype=jax.dtypes.float0))


def _check_inputs(
    radius,
    pressure_gradient,
    pressure_drop,
    length,
    flow_rate,
    method,
    intervals,
    shear_rate_range,
    quadrature_order,
    panels,
):
    check_value("pipe.solve", "radius", radius, low=0.0, low_open=True, unit="m")
    given = [
        pressure_gradient is not None,
        pressure_drop is not None or length is not None,
        flow_rate is not None,
    ]
    if sum(given) != 1:
        raise ValueError(
            "pipe.solve: give exactly one drive: pressure_gradient=G, or pressure_drop=Δp with length=L, "
            "or flow_rate=Q"
        )
    if pressure_gradient is not None:
        check_value(
            "pipe.solve", "pressure_gradient", pressure_gradient, high=0.0, high_open=True, unit="Pa/m"
        )
    if given[1]:
        if pressure_drop is None or length is None:
            raise ValueError("pipe.solve: 'pressure_drop' and 'length' must be given together")
        check_value("pipe.solve", "pressure_drop", pressure_drop, low=0.0, low_open=True, unit="Pa")
        check_value("pipe.solve", "length", length, low=0.0, low_open=True, unit="m")
    if flow_rate is not None:
        check_value("pipe.solve", "flow_rate", flow_rate, low=0.0, low_open=True, unit="m^3/s")
    if method not in ("exact", "piecewise"):
        raise ValueError(f"pipe.solve: unknown method {method!r}; valid: 'exact', 'piecewise'")
    if not isinstance(intervals, int | np.integer) or intervals < 1:
        raise ValueError(f"pipe.solve: 'intervals' must be a positive integer, got {intervals!r}")
    first, last = shear_rate_range
    if not (np.isfinite(first) and np.isfinite(last) and 0 < first < last):
        raise ValueError(
            f"pipe.solve: 'shear_rate_range' must be (first, last) with 0 < first < last, got {shear_rate_range}"
        )
    for name, value in (("quadrature_order", quadrature_order), ("panels", panels)):
        if not isinstance(value, int | np.integer) or value < 1:
            raise ValueError(f"pipe.solve: {name!r} must be a positive integer, got {value!r}")


def solve(
    ink: AbstractInk,
    radius: Float[ArrayLike, "*batch"],
    *,
    pressure_gradient: Float[ArrayLike, "*batch"] | None = None,
    pressure_drop: Float[ArrayLike, "*batch"] | None = None,
    length: Float[ArrayLike, "*batch"] | None = None,
    flow_rate: Float[ArrayLike, "*batch"] | None = None,
    method: Method = "exact",
    intervals: int = 100,
    shear_rate_range: tuple[float, float] = (1e-6, 1e6),
    quadrature_order: int = 20,
    panels: int = 32,
    throw: bool = True,
) -> PipeSolution:
    """Steady flow of ``ink`` through a needle of radius ``radius`` [m].

    Drive: exactly one of ``pressure_gradient`` G = dp/dz < 0 [Pa/m]; ``pressure_drop`` Δp > 0 [Pa] (the drop
    from inlet to outlet) with ``length`` L [m] (G = −Δp/L); or ``flow_rate`` Q > 0 [m³/s].

    Args:
        method: ``"exact"`` (default; machine precision) or ``"piecewise"`` (the thesis's algorithm).
        intervals: piecewise method: number P of power-law intervals (the reference tool's ``Ninterpol``).
        shear_rate_range: piecewise method: (Γ̇_first, Γ̇_last) [1/s] of the interpolation (tool defaults).
        quadrature_order, panels: exact method: Gauss–Legendre nodes per panel and number of panels in ln γ̇
            (the defaults give ~1e-15 relative accuracy on the ``pipe.md`` cases; see docs/benchmarks.md).
        throw: raise if the solve is not successful (e.g. the wall stress exceeds a saturating ink's stress
            limit, or a traced parameter is invalid): ``ValueError`` for concrete inputs, an ``equinox`` runtime
            error (``raise_if_failed``) under ``jit``. With ``throw=False`` read ``solution.result`` (or
            ``solution.converged``) instead (useful inside ``vmap``: each point has its own result).

    Needs float64 (``jax_enable_x64``). Jittable, vmappable, and differentiable in every array argument and
    every ink parameter (the flow-rate solve by implicit differentiation).
    """
    warn_if_float32("jaxprint.pipe.solve")
    if not isinstance(ink, AbstractInk):
        raise ValueError(f"pipe.solve: 'ink' must be a jaxprint.rheology model, got {type(ink).__name__}")
    _check_inputs(
        radius,
        pressure_gradient,
        pressure_drop,
        length,
        flow_rate,
        method,
        intervals,
        shear_rate_range,
        quadrature_order,
        panels,
    )
    if method == "piecewise" and is_yield_stress_ink(ink):
        raise ValueError(
            f"pipe.solve: method='piecewise' cannot represent the yield stress of a {type(ink).__name__} ink "
            "(its power-law intervals have no rigid plug); use method='exact', which solves yield-stress inks "
            "in closed form"
        )
    dtype = jnp.result_type(float)
    config = _Config(
        method,
        int(quadrature_order),
        int(panels),
        int(intervals),
        float(shear_rate_range[0]),
        float(shear_rate_range[1]),
    )
    if flow_rate is not None:
        drive = flow_rate
    elif pressure_gradient is not None:
        drive = -0.5 * pressure_gradient
    else:
        drive = 0.5 * pressure_drop / length
    concrete = is_concrete(ink, radius, drive)
    if concrete:  # plain arrays: the compiled call then takes JAX's fast dispatch path
        radius, drive = np.asarray(radius, dtype=dtype), np.asarray(drive, dtype=dtype)
    # For concrete inputs the checks run here, after the solve, with a precise message; inside a trace they
    # run in the compiled code (equinox.error_if) when throw=True.
    solution = _solve_compiled(
        ink, radius, drive, config, flow_rate is not None, bool(throw) and not concrete
    )
    if concrete and throw and not np.all(np.asarray(solution.converged)):
        _raise_invalid(solution, flow_rate is not None)
    if concrete and np.any(np.asarray(solution.beyond_range)):
        import warnings

        if method == "piecewise":
            where = f"the piecewise interpolation range {shear_rate_range} 1/s"
            advice = "Widen 'shear_rate_range' or use method='exact'."
        else:
            knots = np.exp(np.asarray(ink.log_shear_rate))
            where = f"the measured range [{knots[0]:g}, {knots[-1]:g}] 1/s of the tabulated viscosity"
            advice = "Measure the viscosity up to the wall shear rate or fit a model."
        warnings.warn(
            f"pipe.solve: the wall shear rate {float(np.max(solution.wall_shear_rate)):g} 1/s lies outside "
            f"{where}; the ink is extrapolated as Newtonian there (pipe.md §2.9). {advice}",
            UserWarning,
            stacklevel=2,
        )
    return solution


def _raise_invalid(solution: PipeSolution, by_flow_rate: bool):
    if np.any(np.asarray(solution.result == RESULTS.invalid_parameter)):
        raise ValueError(
            f"pipe.solve: {type(solution.ink).__name__} parameters outside their valid ranges (ink.valid() is "
            f"False; the model was built without its constructor's checks, e.g. by equinox.tree_at): {solution.ink}"
        )
    limit = np.asarray(solution.ink.stress_limit())
    tau_w = np.asarray(solution.wall_shear_stress)
    if np.any(np.asarray(solution.result == RESULTS.below_yield_stress)):
        below = np.asarray(solution.result == RESULTS.below_yield_stress)
        tau_y = np.broadcast_to(np.asarray(solution.ink.yield_stress()), below.shape)
        radius = np.broadcast_to(np.asarray(solution.radius), below.shape)
        i = np.unravel_index(int(np.argmax(below)), below.shape) if below.ndim else ()
        raise ValueError(
            f"pipe.solve: the wall shear stress -G·A/2 = {float(np.broadcast_to(tau_w, below.shape)[i]):g} Pa "
            f"does not exceed the ink's yield stress tau_y = {float(tau_y[i]):g} Pa, so the "
            f"{type(solution.ink).__name__} ink does not flow (a rigid plug fills the needle, Q = 0). Raise the "
            f"pressure gradient above 2·tau_y/A = {2.0 * float(tau_y[i]) / float(radius[i]):g} Pa/m (or widen "
            "the needle, or drive by flow_rate=Q), or pass throw=False to get the no-flow solution "
            "(result = RESULTS.below_yield_stress)"
        )
    if np.any(tau_w >= limit):
        raise ValueError(
            f"pipe.solve: the wall shear stress -G·A/2 = {float(np.max(tau_w)):g} Pa reaches the ink's stress "
            f"limit {float(np.min(limit)):g} Pa (its flow curve saturates, e.g. Cross alpha = 1 or Carreau–Yasuda "
            "a2 = 1 with eta_inf = 0); no steady flow exists. Valid: wall stress below the limit"
        )
    what = "flow-rate iteration did not converge" if by_flow_rate else "non-finite result"
    if np.asarray(solution.wall_shear_stress).dtype == np.float32:
        raise ValueError(
            f"pipe.solve: no valid solution ({what}) in float32: the solver needs float64 precision (enable "
            "jax.config.update('jax_enable_x64', True) before creating arrays)"
        )
    raise ValueError(f"pipe.solve: no valid solution ({what}); inputs out of the representable range?")


@functools.partial(jax.jit, static_argnums=(3, 4, 5))
def _solve_compiled(ink, radius, drive, config: _Config, by_flow_rate: bool, throw: bool) -> PipeSolution:
    """The traced part of ``solve`` (compiled once per ink type, shapes and static configuration)."""
    yield_stress = is_yield_stress_ink(ink)
    if yield_stress:
        # the excess wall stress S = σ_w − σ_y is the primary variable (no cancellation next to the yield)
        tau_y = ink.yield_stress()
        if by_flow_rate:
            log_excess, iterations = log_excess_for_flow_rate(ink, radius, drive)
            excess = jnp.exp(log_excess)
            beta = (tau_y + excess) / radius
        else:
            beta = drive
            excess = beta * radius - tau_y
            iterations = jnp.zeros((), jnp.int32)
        (q, u_max, rate_w, mean_rate, mean_eta), plug = yield_fields(ink, excess, radius)
        table = None
    elif by_flow_rate:
        log_beta, iterations = _log_beta_for_flow_rate(ink, radius, drive, config)
        beta = jnp.exp(log_beta)
    else:
        beta = drive
        iterations = jnp.zeros((), jnp.int32)
    limit = ink.stress_limit()
    if not yield_stress:
        (q, u_max, rate_w, mean_rate, mean_eta), table = _fields(ink, beta, radius, config)
    tau_w = beta * radius
    values = (q, u_max, rate_w, mean_rate)
    shape = jnp.broadcast_shapes(*(jnp.shape(v) for v in (q, tau_w, limit)))
    # the first failing reason wins: parameters, the stress limit, the yield stress, the numbers, the iteration
    result = jax.tree_util.tree_map(lambda v: jnp.broadcast_to(v, shape), RESULTS.successful)
    valid_drive = jnp.isfinite(radius) & (radius > 0) & jnp.isfinite(drive) & (drive > 0)
    result = invalid_if(result, ~(ink.valid() & valid_drive))
    result = fail_if(result, tau_w >= limit, RESULTS.stress_limit)
    if yield_stress:
        result = fail_if(result, ~(excess > 0), RESULTS.below_yield_stress)
    else:
        plug = jnp.zeros_like(tau_w)
    finite = jnp.all(jnp.stack([jnp.broadcast_to(jnp.isfinite(v) & (v > 0), shape) for v in values]), axis=0)
    result = fail_if(result, ~finite, RESULTS.nonfinite)
    if by_flow_rate:
        result = fail_if(result, ~(jnp.abs(q / drive - 1.0) < 1e-9), RESULTS.max_steps_reached)
    converged = result == RESULTS.successful
    if table is not None:
        beyond = (rate_w > config.shear_rate_last) | (rate_w < config.shear_rate_first)
    elif isinstance(ink, Tabulated):
        knots = jnp.asarray(ink.log_shear_rate)
        log_rate_w = jnp.log(rate_w)
        beyond = (log_rate_w > knots[-1]) | (log_rate_w < knots[0])
    else:
        beyond = jnp.zeros_like(converged)
    q = raise_if_failed(q, result, throw)
    return PipeSolution(
        ink=ink,
        radius=radius,
        pressure_gradient=-2.0 * beta,
        flow_rate=q,
        u_max=u_max,
        u_avg=q / (jnp.pi * radius**2),
        wall_shear_rate=rate_w,
        wall_shear_stress=tau_w,
        mean_shear_rate=mean_rate,
        mean_viscosity=mean_eta,
        mean_shear_stress=2.0 * tau_w / 3.0,
        plug_radius=jnp.broadcast_to(plug, shape),
        result=result,
        iterations=iterations,
        beyond_range=beyond,
        table=table,
        method=config.method,
        quadrature_order=config.quadrature_order,
        panels=config.panels,
    )


def flow_rate(ink: AbstractInk, radius, pressure_gradient, **options):
    """Q(G) [m³/s]: shorthand for ``solve(ink, radius, pressure_gradient=G, **options).flow_rate``."""
    return solve(ink, radius, pressure_gradient=pressure_gradient, **options).flow_rate


def pressure_gradient_for_flow_rate(ink: AbstractInk, radius, flow_rate, **options):
    """G(Q) [Pa/m]: shorthand for ``solve(ink, radius, flow_rate=Q, **options).pressure_gradient``."""
    return solve(ink, radius, flow_rate=flow_rate, **options).pressure_gradient
