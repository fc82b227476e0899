"""What a printing run does to cells: residence time, survival, nozzle-exit elongation, conical nozzles.

Everything here is a pure function of arrays and PyTrees (a :class:`jaxprint.pipe.PipeSolution`, ink models),
so it can be jitted, vmapped and differentiated with respect to every continuous argument, including the ink
parameters inside a pipe solution. Functions that take a ``solution`` work for any ink and either solver
method; they assume one (unbatched) solution, so batch them with ``jax.vmap`` rather than passing a solution
whose fields are arrays. The ``*_power_law`` functions are the thesis's closed forms for a power-law ink
η = m γ̇^(n−1), which depend on the flow index n (and m) only.

Sources (``shared/spec/pipe.md`` §5): thesis eqs (3.7), (3.12), (3.18)–(3.30) and (5.15)–(5.18), pub3 eqs
(16)–(17) and pub1 SI eqs (S-82)/(S-83). Typos of the printed equations that are corrected here:

* (3.7): the denominator has (1 + 2 cos θ0), not (1 + 2 cos θ) (only then is ∫ u_ρ dA = Ω).
* (3.18): G = −2m [(3n+1) Ω / (n π R^(3+1/n))]^n (the printed form lacks π and the sign).
* (5.16): printed as (u_avg − u_max)/2R, i.e. negative; the magnitude is returned.
* (3.26): evaluated with x = min(σ_crit/σ_max, 1), so ω = 1 on the damage-free plateau σ_max <= σ_crit.
* (3.27): ν is the standard deviation of the critical stress (the thesis calls ν² the variance).

Bad concrete inputs (negative stress, spread <= 0, n <= 0, NaN, ...) raise ``ValueError`` naming the
parameter, its value and the valid range; traced inputs are not checked. The quoted accuracies (e.g. ~1e-15
for the Gaussian survival) need float64 (``jax_enable_x64``); the pipe solutions they build on need it too.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import erfc
from jaxtyping import Array, ArrayLike, Float

from ._numerics import check_value, gauss_legendre, is_concrete, safe_pow
from .pipe import PipeSolution

__all__ = [
    # residence time (3.20)
    "residence_time",
    "mean_residence_time",
    "minimum_residence_time",
    "plug_flux_fraction",
    # cell survival (3.21)-(3.28)
    "flux_fraction_power_law",
    "critical_radius",
    "survival_sharp",
    "survival_sharp_power_law",
    "survival_gaussian",
    "survival_gaussian_power_law",
    # nozzle exit (5.15)-(5.18), pub3 (16)-(17)
    "exit_elongation_rate",
    "exit_strain_rate",
    "exit_elongational_stress",
    "exit_elongation_rate_power_law",
    "exit_elongational_stress_power_law",
    "exit_stress_ratio_power_law",
    # conical nozzle (3.7), (3.12), (3.18), (3.29), (3.30)
    "wall_variation_velocity",
    "wall_variation_velocity_field",
    "wall_variation_pressure_gradient",
    "straight_cone_wall",
    "straight_cone_velocity",
    "straight_cone_pressure_drop",
    "newtonian_cone_velocity",
    "newtonian_cone_strain_rate",
    # cell load (S-82), (S-83)
    "cell_force",
    "cell_strain",
]

#: √3: the scalar strain rate of uniaxial elongation, Ṡ = √3 |ε̇| (thesis (5.17), pub3 (S-19)).
SQRT3 = float(np.sqrt(3.0))
#: Standard deviations on either side of σ_crit integrated numerically in (3.28); the Gaussian mass beyond
#: ±10 ν is erfc(10/√2)/2 ≈ 7.6e-24, so truncating there costs nothing at float64 precision.
GAUSSIAN_WINDOW = 10.0
#: Default Gauss–Legendre order for (3.28) on that window: the integrand is the Gaussian (entire) times the
#: smooth survival curve ω, so 96 nodes integrate it to ~1e-15 for any spread (32 nodes: ~2e-9 when the
#: window is a full ±10ν; tests check 1e-12 against mpmath).
GAUSSIAN_ORDER = 96

_OWNER = "jaxprint.printing"


def _as_float(x) -> jax.Array:
    return jnp.asarray(x, dtype=jnp.result_type(float))


def _check_solution(name: str, solution) -> None:
    if not isinstance(solution, PipeSolution):
        raise ValueError(
            f"{_OWNER}.{name}: 'solution' must be a jaxprint.pipe.PipeSolution (from pipe.solve), "
            f"got {type(solution).__name__}"
        )


def _check_order(name: str, order) -> None:
    if not isinstance(order, int | np.integer) or order < 2:
        raise ValueError(f"{_OWNER}.{name}: 'order' must be an integer >= 2, got {order!r}")


def _safe_divide(numerator, denominator, where_zero):
    """numerator/denominator where denominator > 0, else ``where_zero`` (finite gradients: double where)."""
    positive = denominator > 0
    return jnp.where(positive, numerator / jnp.where(positive, denominator, 1.0), where_zero)


# ================================================================================== residence time (3.20)


def residence_time(
    solution: PipeSolution, r: Float[ArrayLike, "*radii"], length: Float[ArrayLike, "*batch"]
) -> Float[Array, "*radii"]:
    """Residence time τ(r) = L/u(r) [s] of a fluid element at radius r [m] in a needle of length L [m].

    Thesis (3.20). Diverges at the wall: ``inf`` at r = A (set explicitly, since the piecewise velocity there
    can be a rounding residue of ~1e-17 u_max instead of 0). ``r`` may be an array of radii in [0, A]. In the
    plug r <= r_p of a yield-stress ink u = u_max, so τ = L/u_max there; ``inf`` everywhere when nothing flows.
    """
    _check_solution("residence_time", solution)
    check_value(f"{_OWNER}.residence_time", "length", length, low=0.0, low_open=True, unit="m")
    u = solution.velocity(r)
    u = jnp.where(_as_float(r) >= solution.radius, 0.0, u)
    return _safe_divide(_as_float(length), u, jnp.inf)


def mean_residence_time(solution: PipeSolution, length: Float[ArrayLike, "*batch"]) -> Float[Array, "*batch"]:
    """Flow-weighted mean residence time ∫ τ u dA / ∫ u dA = L/ū [s] (thesis (3.20), ``pipe.md`` §5.1).

    This is the mean time the extruded material (and a uniformly distributed cell) spends in the needle.
    τ u = L at every radius, so the identity holds for every velocity profile, a plug included; ``inf`` when
    nothing flows (ū = 0).
    """
    _check_solution("mean_residence_time", solution)
    check_value(f"{_OWNER}.mean_residence_time", "length", length, low=0.0, low_open=True, unit="m")
    return _safe_divide(_as_float(length), solution.u_avg, jnp.inf)


def minimum_residence_time(
    solution: PipeSolution, length: Float[ArrayLike, "*batch"]
) -> Float[Array, "*batch"]:
    """Shortest residence time L/u_max [s], on the axis (thesis (3.20) at r = 0).

    For a yield-stress ink this is the residence time of every cell in the plug r <= r_p (which moves rigidly
    at u_max); ``inf`` when the ink does not flow.
    """
    _check_solution("minimum_residence_time", solution)
    check_value(f"{_OWNER}.minimum_residence_time", "length", length, low=0.0, low_open=True, unit="m")
    return _safe_divide(_as_float(length), solution.u_max, jnp.inf)


def plug_flux_fraction(solution: PipeSolution) -> Float[Array, "*batch"]:
    """Fraction of the flow carried by the plug of a yield-stress ink, π r_p² u_max / Q [-] (``printing.md``).

    With uniformly distributed cells (thesis (3.22)) this is the fraction of the cells that cross the needle
    unsheared (γ̇ = 0) and see only the stress σ = β r < σ_y; 0 for inks without a yield stress (and where
    nothing flows). It equals the flux fraction ``solution.flux_fraction(r_p)`` (r_p = ``plug_radius``).
    """
    _check_solution("plug_flux_fraction", solution)
    plug = jnp.pi * solution.plug_radius**2 * solution.u_max
    return jnp.clip(_safe_divide(plug, solution.flow_rate, 0.0), 0.0, 1.0)


# ================================================================================ cell survival (3.21-3.28)


def flux_fraction_power_law(relative_radius, n) -> jax.Array:
    """ω(x) = (3n+1)/(n+1) x² − 2n/(n+1) x^(3+1/n): flow fraction inside r = x R for a power-law ink.

    Thesis (3.24) (uniform cell distribution (3.22) in (3.21)); independent of G and m.
    ``relative_radius`` x = r/R in [0, 1] [-], ``n`` the flow index [-].
    """
    check_value(f"{_OWNER}.flux_fraction_power_law", "relative_radius", relative_radius, low=0.0, high=1.0)
    check_value(f"{_OWNER}.flux_fraction_power_law", "n", n, low=0.0, low_open=True)
    return _flux_fraction_power_law(_as_float(relative_radius), _as_float(n))


def _flux_fraction_power_law(x, n):
    return ((3.0 * n + 1.0) * x**2 - 2.0 * n * safe_pow(x, 3.0 + 1.0 / n)) / (n + 1.0)


def _sharp_power_law(x, n):
    """(3.26) at x = min(σ_crit/σ_max, 1), exactly 1 on the damage-free plateau x = 1."""
    return jnp.where(x < 1.0, _flux_fraction_power_law(x, n), 1.0)


def _relative_critical_radius(max_stress, critical_stress):
    """x = min(σ_crit/σ_max, 1) (thesis (3.25) clipped; 1 when σ_max = 0)."""
    inside = max_stress > critical_stress
    return jnp.where(inside, critical_stress / jnp.where(inside, max_stress, 1.0), 1.0)


def critical_radius(
    solution: PipeSolution, critical_stress: Float[ArrayLike, "*batch"]
) -> Float[Array, "*batch"]:
    """r_crit = min(σ_crit/σ_w, 1)·A [m]: cells inside it never see σ > σ_crit (thesis (3.25)).

    Rheology independent, because σ(r) = −G r/2 is linear for every ink (pub1 eq. (2)).
    """
    _check_solution("critical_radius", solution)
    check_value(f"{_OWNER}.critical_radius", "critical_stress", critical_stress, low=0.0, unit="Pa")
    x = _relative_critical_radius(solution.wall_shear_stress, _as_float(critical_stress))
    return x * solution.radius


def survival_sharp_power_law(max_stress, critical_stress, n) -> jax.Array:
    """Surviving cell fraction ω(σ_max, σ_crit) for a sharp damage threshold, power-law ink [-].

    Thesis (3.26): ω = (3n+1)/(n+1) x² − 2n/(n+1) x^(3+1/n) with x = min(σ_crit/σ_max, 1), so ω = 1 for
    σ_max <= σ_crit (unclipped, the printed formula turns over for x > 1). ``max_stress`` σ_max = −GR/2 [Pa]
    (the wall stress), ``critical_stress`` σ_crit [Pa], ``n`` the flow index [-]; all broadcast.
    """
    name = f"{_OWNER}.survival_sharp_power_law"
    check_value(name, "max_stress", max_stress, low=0.0, unit="Pa")
    check_value(name, "critical_stress", critical_stress, low=0.0, unit="Pa")
    check_value(name, "n", n, low=0.0, low_open=True)
    x = _relative_critical_radius(_as_float(max_stress), _as_float(critical_stress))
    return _sharp_power_law(x, _as_float(n))


def survival_sharp(
    solution: PipeSolution, critical_stress: Float[ArrayLike, "*batch"]
) -> Float[Array, "*batch"]:
    """Surviving cell fraction for a sharp damage threshold σ_crit [Pa], any ink [-].

    The fraction of the flow inside r_crit = min(σ_crit/σ_w, 1)·A, ω = Q(r_crit)/Q (thesis (3.21) with
    uniform cells (3.22) and (3.25)); for a power-law ink this is (3.26). ``critical_stress`` may be an array.
    As a function of σ_crit it is the distribution of the largest stress the cells see (the fraction of the flow
    with σ(r) = βr <= σ_crit). With a yield-stress ink the plug r <= r_p carries the flux π r_p² u_max at
    σ <= σ_y, so σ_crit >= σ_y keeps at least the ``plug_flux_fraction`` alive; Q(r) is the exact partial flow
    of the plug profile.
    """
    _check_solution("survival_sharp", solution)
    check_value(f"{_OWNER}.survival_sharp", "critical_stress", critical_stress, low=0.0, unit="Pa")
    x = _relative_critical_radius(solution.wall_shear_stress, _as_float(critical_stress))
    return _sharp_from_solution(solution, x)


def _sharp_from_solution(solution, x):
    """Q(x A)/Q, exactly 1 on the plateau x = 1 (where the quadrature would give 1 ± a few ulp)."""
    return jnp.where(x < 1.0, solution.flux_fraction(x * solution.radius), 1.0)


def _gaussian_average(sharp, max_stress, critical_stress, spread, renormalize, order):
    """ω̃ = ∫_0^{σ_max} ω(σ) p(σ) dσ + ∫_{σ_max}^∞ p(σ) dσ (thesis (3.28) with ω = 1 for σ >= σ_max).

    The first integral is evaluated by ``order``-point Gauss–Legendre in the standard score z = (σ − σ_c)/ν
    on [−10, 10] ∩ [−σ_c/ν, (σ_max − σ_c)/ν], the only window where p is not negligible, so the rule resolves
    the Gaussian however narrow it is (and z carries no cancellation error when ν << σ_c); the second is the
    Gaussian tail ½ erfc((σ_max − σ_c)/(√2 ν)). ``sharp(σ)`` is ω(σ_max, σ) for σ in [0, σ_max].
    """
    max_stress, critical_stress, spread = jnp.broadcast_arrays(
        _as_float(max_stress), _as_float(critical_stress), _as_float(spread)
    )
    nodes, weights = gauss_legendre(order)
    z_zero = -critical_stress / spread  # σ = 0
    z_max = (max_stress - critical_stress) / spread  # σ = σ_max
    lo = jnp.clip(-GAUSSIAN_WINDOW, z_zero, z_max)
    hi = jnp.clip(GAUSSIAN_WINDOW, z_zero, z_max)
    half = 0.5 * (hi - lo)
    z = (0.5 * (hi + lo))[..., None] + half[..., None] * nodes
    sigma = jnp.clip(critical_stress[..., None] + spread[..., None] * z, 0.0, max_stress[..., None])
    density = jnp.exp(-0.5 * z**2) / np.sqrt(2.0 * np.pi)  # (3.27) in z: p(σ) dσ = φ(z) dz
    inner = half * jnp.sum(weights * sharp(sigma) * density, axis=-1)
    tail = 0.5 * erfc((max_stress - critical_stress) / (np.sqrt(2.0) * spread))
    total = inner + tail
    if renormalize:
        total = total / (0.5 * erfc(-critical_stress / (np.sqrt(2.0) * spread)))  # mass of p above σ = 0
    return total


def _check_gaussian(name, critical_stress, spread, renormalize, order):
    check_value(name, "critical_stress", critical_stress, low=0.0, unit="Pa")
    check_value(name, "spread", spread, low=0.0, low_open=True, unit="Pa")
    if not isinstance(renormalize, bool):
        raise ValueError(f"{name}: 'renormalize' must be True or False, got {renormalize!r}")
    _check_order(name.rsplit(".", 1)[-1], order)


def survival_gaussian_power_law(
    max_stress, critical_stress, spread, n, renormalize: bool = False, order: int = GAUSSIAN_ORDER
) -> jax.Array:
    """Surviving cell fraction ω̃ with a Gaussian spread of the critical stress, power-law ink [-].

    Thesis (3.28): ω̃ = ∫_0^∞ ω(σ_max, σ) p(σ) dσ with ω from (3.26) and p the normal density (3.27) of mean
    ``critical_stress`` σ_crit [Pa] and **standard deviation** ``spread`` ν [Pa]. ``max_stress`` σ_max [Pa],
    ``n`` the flow index [-]. ``renormalize=True`` divides by the Gaussian mass above σ = 0 (the thesis does
    not, so ω̃ → ½ erfc(−σ_crit/(√2ν)) < 1 as σ_max → 0). Accurate to ~1e-15 for any ν/σ_max
    (see ``_gaussian_average``); all array arguments broadcast, ``order`` is static.
    """
    name = f"{_OWNER}.survival_gaussian_power_law"
    check_value(name, "max_stress", max_stress, low=0.0, unit="Pa")
    check_value(name, "n", n, low=0.0, low_open=True)
    _check_gaussian(name, critical_stress, spread, renormalize, order)
    max_stress, critical_stress, spread, n = jnp.broadcast_arrays(
        _as_float(max_stress), _as_float(critical_stress), _as_float(spread), _as_float(n)
    )

    def sharp(sigma):
        x = _relative_critical_radius(max_stress[..., None], sigma)
        return _sharp_power_law(x, n[..., None])

    return _gaussian_average(sharp, max_stress, critical_stress, spread, renormalize, order)


def survival_gaussian(
    solution: PipeSolution, critical_stress, spread, renormalize: bool = False, order: int = GAUSSIAN_ORDER
) -> jax.Array:
    """Surviving cell fraction ω̃ with a Gaussian spread of the critical stress, any ink [-].

    Thesis (3.28) with the sharp survival ω(σ) = Q(min(σ/σ_w, 1)·A)/Q of ``survival_sharp`` in place of
    (3.26); σ_max is the solution's wall stress σ_w. ``critical_stress`` σ_crit [Pa] (mean) and ``spread`` ν
    [Pa] (standard deviation, > 0) broadcast; ``renormalize`` as in ``survival_gaussian_power_law``.
    """
    _check_solution("survival_gaussian", solution)
    _check_gaussian(f"{_OWNER}.survival_gaussian", critical_stress, spread, renormalize, order)
    max_stress = solution.wall_shear_stress

    def sharp(sigma):
        return _sharp_from_solution(solution, _relative_critical_radius(max_stress, sigma))

    return _gaussian_average(sharp, max_stress, critical_stress, spread, renormalize, order)


# ============================================================== nozzle exit (5.15)-(5.18), pub3 (16)-(17)


def exit_elongation_rate(solution: PipeSolution) -> Float[Array, "*batch"]:
    """Mean elongation rate at the nozzle exit |ε̇| ≈ (u_max − ū)/(2R) [1/s] (thesis (5.15), pub3 eq. (16)).

    The plug-flow transition of the free strand takes about one diameter 2R for every rheology (pub3). For a
    yield-stress ink u_max − ū is the velocity the plug has to lose (small when the plug fills the needle:
    → 0 as σ_w → σ_y); 0 when nothing flows.
    """
    _check_solution("exit_elongation_rate", solution)
    return (solution.u_max - solution.u_avg) / (2.0 * solution.radius)


def exit_strain_rate(solution: PipeSolution) -> Float[Array, "*batch"]:
    """Scalar strain rate of the exit elongation Ṡ = √3 |ε̇| [1/s] (thesis (5.17), pub3 (S-19))."""
    return SQRT3 * exit_elongation_rate(solution)


def exit_elongational_stress(solution: PipeSolution) -> Float[Array, "*batch"]:
    """Mean elongational stress at the nozzle exit σ_elong = η(√3 ε̇)·√3 ε̇ [Pa] (pub3 eq. (17)).

    Uses the solution's ink viscosity η(γ̇) at γ̇ = Ṡ = √3 |ε̇| (``exit_strain_rate``). This is pub3's
    η·sqrt(2 Ṡ:Ṡ), not the Trouton stress 3ηε̇. For a power-law ink it equals (5.18). It is evaluated as the
    flow curve σ(Ṡ) (``ink.stress``), which is the same number and stays finite where η = ∞: for a
    yield-stress ink σ(Ṡ) = σ_y + m Ṡⁿ (Herschel–Bulkley) for Ṡ > 0 (the strand yields as it rearranges from
    the plug profile to plug flow) and 0 when nothing flows (Ṡ = 0).
    """
    rate = exit_strain_rate(solution)
    return solution.ink.stress(rate)


def exit_elongation_rate_power_law(max_stress, m, n) -> jax.Array:
    """|ε̇| = n²/((n+1)(3n+1)) · (σ_max/m)^(1/n) [1/s] for a power-law ink (thesis (5.16), magnitude).

    ``max_stress`` σ_max = −GR/2 [Pa], ``m`` consistency [Pa s^n], ``n`` flow index [-].
    """
    name = f"{_OWNER}.exit_elongation_rate_power_law"
    check_value(name, "max_stress", max_stress, low=0.0, unit="Pa")
    check_value(name, "m", m, low=0.0, low_open=True, unit="Pa s^n")
    check_value(name, "n", n, low=0.0, low_open=True)
    max_stress, m, n = _as_float(max_stress), _as_float(m), _as_float(n)
    return n**2 / ((n + 1.0) * (3.0 * n + 1.0)) * safe_pow(max_stress / m, 1.0 / n)


def exit_stress_ratio_power_law(n) -> jax.Array:
    """σ_elong/σ_max = [√3 n²/((n+1)(3n+1))]^n [-] for a power-law ink (thesis (5.18), Fig 5.6).

    Decreases monotonically from 1 (n → 0) to √3/8 (n = 1); independent of m and G.
    """
    check_value(f"{_OWNER}.exit_stress_ratio_power_law", "n", n, low=0.0, low_open=True)
    n = _as_float(n)
    return safe_pow(SQRT3 * n**2 / ((n + 1.0) * (3.0 * n + 1.0)), n)


def exit_elongational_stress_power_law(max_stress, n) -> jax.Array:
    """σ_elong = σ_max [√3 n²/((n+1)(3n+1))]^n [Pa] for a power-law ink (thesis (5.18)).

    ``max_stress`` σ_max = −GR/2 [Pa], ``n`` flow index [-].
    """
    check_value(f"{_OWNER}.exit_elongational_stress_power_law", "max_stress", max_stress, low=0.0, unit="Pa")
    return _as_float(max_stress) * exit_stress_ratio_power_law(n)


# ========================================================= conical nozzle (3.7), (3.12), (3.18), (3.29-30)


def _check_cone_radius(name, r, wall_radius):
    check_value(name, "r", r, low=0.0, unit="m")
    check_value(name, "wall_radius", wall_radius, low=0.0, low_open=True, unit="m")
    if is_concrete(r, wall_radius):
        rr, ww = np.broadcast_arrays(np.asarray(r, dtype=float), np.asarray(wall_radius, dtype=float))
        outside = rr > ww * (1.0 + 1e-12)
        if np.any(outside):
            raise ValueError(
                f"{name}: parameter 'r' = {rr[outside].ravel()[0]!r} m lies outside the channel; valid range "
                f"[0, wall_radius = {ww[outside].ravel()[0]:g}] m"
            )


def wall_variation_velocity(r, wall_radius, wall_slope, n, flow_rate) -> tuple[jax.Array, jax.Array]:
    """Gremmelspacher "wall-variation" velocity (u_z, u_r) [m/s] of a power-law ink in a tapering channel.

    Thesis (3.29)/(3.30): locally the cylinder profile (3.14) with the wall radius R(z),
        u_z = (3n+1)/(n+1) · Ω/(π R²) · [1 − (r/R)^(1+1/n)],      u_r = u_z · (r/R) · dR/dz,
    which satisfies continuity exactly for any R(z). Arguments (all broadcast): ``r`` radial position in
    [0, R] [m], ``wall_radius`` R(z) [m], ``wall_slope`` dR/dz [-] (< 0 for a converging nozzle, giving
    u_r < 0, inward), ``n`` flow index [-], ``flow_rate`` Ω [m³/s]. Accurate for opening angles below ~20°
    (thesis 3.1.2.3).
    """
    name = f"{_OWNER}.wall_variation_velocity"
    _check_cone_radius(name, r, wall_radius)
    check_value(name, "wall_slope", wall_slope)
    check_value(name, "n", n, low=0.0, low_open=True)
    check_value(name, "flow_rate", flow_rate, low=0.0, unit="m^3/s")
    return _wall_variation_velocity(
        _as_float(r), _as_float(wall_radius), _as_float(wall_slope), _as_float(n), _as_float(flow_rate)
    )


def _wall_variation_velocity(r, wall_radius, wall_slope, n, flow_rate):
    x = jnp.clip(r / wall_radius, 0.0, 1.0)
    mean = flow_rate / (jnp.pi * wall_radius**2)
    u_z = (3.0 * n + 1.0) / (n + 1.0) * mean * (1.0 - safe_pow(x, 1.0 + 1.0 / n))
    u_r = u_z * x * wall_slope
    return u_z, u_r


def wall_variation_velocity_field(
    wall_radius: Callable[[jax.Array], jax.Array], z, r, n, flow_rate
) -> tuple[jax.Array, jax.Array]:
    """(u_z, u_r) [m/s] of (3.29)/(3.30) for a wall profile given as a function ``wall_radius(z)`` -> R [m].

    dR/dz is obtained by forward-mode differentiation of ``wall_radius`` (which must be elementwise in z).
    ``z`` [m] and ``r`` [m] broadcast; see ``wall_variation_velocity``.
    """
    z = _as_float(z)
    radius, slope = jax.jvp(wall_radius, (z,), (jnp.ones_like(z),))
    return wall_variation_velocity(r, radius, slope, n, flow_rate)


def wall_variation_pressure_gradient(wall_radius, m, n, flow_rate) -> jax.Array:
    """Local pressure gradient G(z) = −2m [(3n+1) Ω / (n π R^(3+1/n))]^n [Pa/m] in the wall-variation model.

    Thesis (3.18) corrected (π and sign; it inverts (3.17)), with R = R(z) ``wall_radius`` [m], ``m``
    [Pa s^n], ``n`` [-], ``flow_rate`` Ω [m³/s].
    """
    name = f"{_OWNER}.wall_variation_pressure_gradient"
    check_value(name, "wall_radius", wall_radius, low=0.0, low_open=True, unit="m")
    check_value(name, "m", m, low=0.0, low_open=True, unit="Pa s^n")
    check_value(name, "n", n, low=0.0, low_open=True)
    check_value(name, "flow_rate", flow_rate, low=0.0, unit="m^3/s")
    wall_radius, m, n, flow_rate = (_as_float(v) for v in (wall_radius, m, n, flow_rate))
    return -2.0 * m * safe_pow((3.0 * n + 1.0) * flow_rate / (n * jnp.pi * wall_radius ** (3.0 + 1.0 / n)), n)


def _check_half_angle(name, half_angle):
    check_value(
        name, "half_angle", half_angle, low=0.0, high=0.5 * np.pi, low_open=True, high_open=True, unit="rad"
    )


def straight_cone_wall(z, inlet_radius, half_angle) -> tuple[jax.Array, jax.Array]:
    """(R(z), dR/dz) of a straight converging cone: R = R_in − z tan θ0, dR/dz = −tan θ0.

    ``z`` [m] is measured from the inlet along the flow, ``inlet_radius`` R_in [m], ``half_angle`` θ0 [rad]
    in (0, π/2) (the half opening angle; a "5.7° opening angle" nozzle has θ0 = 2.85° if the full angle is
    meant — ``pipe.md`` §5.3 flags this ambiguity). The apex is at z = R_in/tan θ0.
    """
    name = f"{_OWNER}.straight_cone_wall"
    check_value(name, "inlet_radius", inlet_radius, low=0.0, low_open=True, unit="m")
    _check_half_angle(name, half_angle)
    z, inlet_radius, half_angle = _as_float(z), _as_float(inlet_radius), _as_float(half_angle)
    if is_concrete(z, inlet_radius, half_angle):
        apex = np.asarray(inlet_radius) / np.tan(np.asarray(half_angle))
        zz, apex = np.broadcast_arrays(np.asarray(z), apex)
        bad = ~(np.isfinite(zz) & (zz >= 0) & (zz < apex))
        if np.any(bad):
            raise ValueError(
                f"{name}: parameter 'z' = {zz[bad].ravel()[0]!r} m is outside the valid range "
                f"[0, inlet_radius/tan(half_angle) = {apex[bad].ravel()[0]:g}) m"
            )
    slope = -jnp.tan(half_angle)
    return inlet_radius + z * slope, jnp.broadcast_to(slope, jnp.broadcast_shapes(z.shape, slope.shape))


def straight_cone_velocity(z, r, inlet_radius, half_angle, n, flow_rate) -> tuple[jax.Array, jax.Array]:
    """(u_z, u_r) [m/s] of (3.29)/(3.30) in a straight cone (``straight_cone_wall``); u_r < 0 (inward)."""
    radius, slope = straight_cone_wall(z, inlet_radius, half_angle)
    return wall_variation_velocity(r, radius, slope, n, flow_rate)


def straight_cone_pressure_drop(length, inlet_radius, half_angle, m, n, flow_rate) -> jax.Array:
    """Pressure drop Δp = −∫_0^L G(z) dz > 0 [Pa] over a straight cone in the wall-variation model.

    With G(z) from ``wall_variation_pressure_gradient`` and R = R_in − z tan θ0 the integral is closed:
        Δp = 2m [(3n+1)Ω/(nπ)]^n · (R_out^(−3n) − R_in^(−3n)) / (3n tan θ0),   R_out = R_in − L tan θ0,
    evaluated as R_in^(−3n) expm1(−3n log1p(−L tan θ0/R_in))/(3n tan θ0), which tends to the cylinder's
    L/R_in^(3n+1) as θ0 → 0. ``length`` L [m] must end before the apex.
    """
    name = f"{_OWNER}.straight_cone_pressure_drop"
    check_value(name, "length", length, low=0.0, unit="m")
    check_value(name, "inlet_radius", inlet_radius, low=0.0, low_open=True, unit="m")
    check_value(name, "half_angle", half_angle, low=0.0, high=0.5 * np.pi, high_open=True, unit="rad")
    check_value(name, "m", m, low=0.0, low_open=True, unit="Pa s^n")
    check_value(name, "n", n, low=0.0, low_open=True)
    check_value(name, "flow_rate", flow_rate, low=0.0, unit="m^3/s")
    length, inlet_radius, half_angle, m, n, flow_rate = (
        _as_float(v) for v in (length, inlet_radius, half_angle, m, n, flow_rate)
    )
    taper = length * jnp.tan(half_angle) / inlet_radius  # 1 − R_out/R_in
    if is_concrete(taper) and np.any(np.asarray(taper) >= 1.0):
        raise ValueError(
            f"{name}: the cone reaches its apex before 'length' = {float(np.max(length)):g} m; valid range "
            "[0, inlet_radius/tan(half_angle))"
        )
    tangent = jnp.tan(half_angle)
    tapered = tangent > 0
    safe_tangent = jnp.where(tapered, tangent, 1.0)
    integral = jnp.where(
        tapered,
        jnp.expm1(-3.0 * n * jnp.log1p(-taper)) / (3.0 * n * safe_tangent) * inlet_radius ** (-3.0 * n),
        length * inlet_radius ** (-3.0 * n - 1.0),
    )
    return 2.0 * m * safe_pow((3.0 * n + 1.0) * flow_rate / (n * jnp.pi), n) * integral


def _raptis_denominator(half_angle):
    c0 = jnp.cos(half_angle)
    return (1.0 + 2.0 * c0) * (1.0 - c0) ** 2


def _check_raptis(name, radial_distance, polar_angle, half_angle, flow_rate):
    check_value(name, "radial_distance", radial_distance, low=0.0, low_open=True, unit="m")
    _check_half_angle(name, half_angle)
    check_value(name, "flow_rate", flow_rate, low=0.0, unit="m^3/s")
    check_value(name, "polar_angle", polar_angle, low=0.0, unit="rad")
    if is_concrete(polar_angle, half_angle):
        th, th0 = (np.asarray(v, dtype=float) for v in (polar_angle, half_angle))
        th, th0 = np.broadcast_arrays(th, th0)
        outside = th > th0 * (1.0 + 1e-12)
        if np.any(outside):
            raise ValueError(
                f"{name}: parameter 'polar_angle' = {th[outside].ravel()[0]!r} rad lies outside the cone; "
                f"valid range [0, half_angle = {th0[outside].ravel()[0]:g}] rad"
            )


def newtonian_cone_velocity(radial_distance, polar_angle, half_angle, flow_rate) -> jax.Array:
    """Exact creeping Newtonian flow in a cone (Raptis): the only velocity component u_ρ [m/s].

    Thesis (3.7) with the corrected denominator (1 + 2 cos θ0):
        u_ρ(ρ, θ) = (1/ρ²) (3Ω/2π) (cos²θ − cos²θ0) / ((1 + 2 cos θ0)(1 − cos θ0)²),
    in spherical coordinates from the cone apex: ``radial_distance`` ρ > 0 [m], ``polar_angle`` θ in
    [0, θ0] [rad] from the axis, ``half_angle`` θ0 in (0, π/2) [rad], ``flow_rate`` Ω [m³/s] (∫ u_ρ dA = Ω
    over any spherical cap). Positive u_ρ points away from the apex; in a converging nozzle the fluid moves
    towards the apex with speed u_ρ (reverse the sign; the strain rate is the same). Independent of η.
    """
    _check_raptis(f"{_OWNER}.newtonian_cone_velocity", radial_distance, polar_angle, half_angle, flow_rate)
    rho, theta, theta0, q = (_as_float(v) for v in (radial_distance, polar_angle, half_angle, flow_rate))
    shape = 1.5 * q / jnp.pi * (jnp.cos(theta) ** 2 - jnp.cos(theta0) ** 2) / _raptis_denominator(theta0)
    return shape / rho**2


def newtonian_cone_strain_rate(radial_distance, polar_angle, half_angle, flow_rate) -> jax.Array:
    """Scalar strain rate Ṡ = sqrt(2 Ṡ:Ṡ) [1/s] of the Raptis cone flow (thesis (3.12), from (3.7)–(3.11)).

        Ṡ = 3Ω/(2πρ³) · sqrt(12 (cos²θ − cos²θ0)² + 4 cos²θ sin²θ) / ((1 + 2 cos θ0)(1 − cos θ0)²).

    Arguments as in ``newtonian_cone_velocity``. The viscous stress is η Ṡ_ij (3.8).
    """
    _check_raptis(f"{_OWNER}.newtonian_cone_strain_rate", radial_distance, polar_angle, half_angle, flow_rate)
    rho, theta, theta0, q = (_as_float(v) for v in (radial_distance, polar_angle, half_angle, flow_rate))
    c, s = jnp.cos(theta), jnp.sin(theta)
    angular = jnp.sqrt(12.0 * (c**2 - jnp.cos(theta0) ** 2) ** 2 + 4.0 * c**2 * s**2)
    return 1.5 * q / (jnp.pi * rho**3) * angular / _raptis_denominator(theta0)


# ========================================================================== cell load (S-82), (S-83)


def cell_force(
    solution: PipeSolution, r: Float[ArrayLike, "*radii"], cell_radius: Float[ArrayLike, "*batch"]
) -> Float[Array, "*radii"]:
    """Axial hydrodynamic force on a small spherical cell centred at radius r: F_z = 4π R_c² σ(r) [N].

    pub1 SI (S-82), valid for cells much smaller than the channel (σ linear across the cell): the force is
    the cell's surface area times the local shear stress σ(r) = −G r/2. ``r`` [m] in [0, A], ``cell_radius``
    R_c [m].
    """
    _check_solution("cell_force", solution)
    check_value(f"{_OWNER}.cell_force", "cell_radius", cell_radius, low=0.0, low_open=True, unit="m")
    return 4.0 * jnp.pi * _as_float(cell_radius) ** 2 * solution.shear_stress(r)


def cell_strain(
    solution: PipeSolution, r: Float[ArrayLike, "*radii"], youngs_modulus: Float[ArrayLike, "*batch"]
) -> Float[Array, "*radii"]:
    """Linear-elastic estimate of the cell strain ε(r) = σ(r)/E [-] (pub1 SI (S-83)).

    ``r`` [m] in [0, A], ``youngs_modulus`` E [Pa] (cells: 1–10 kPa). A rough bound: real cells strain-harden.
    """
    _check_solution("cell_strain", solution)
    check_value(f"{_OWNER}.cell_strain", "youngs_modulus", youngs_modulus, low=0.0, low_open=True, unit="Pa")
    return solution.shear_stress(r) / _as_float(youngs_modulus)
