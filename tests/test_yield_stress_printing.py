"""Printing predictions, Roscoe profiles, assessment and design with yield-stress inks (issue 16, part 3).

Oracles: the Herschel–Bulkley / Bingham velocity profile written out here in numpy (Buckingham–Reiner form,
independent of ``jaxprint._pipe``), integrated with scipy's adaptive quadrature; the power-law limit σ_y → 0;
the Roscoe steady state at the local Ca = η(γ̇)γ̇/µ built from the Bingham flow curve by hand; central finite
differences for the gradients.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import integrate, optimize

from jaxprint import design, pipe, printing, roscoe
from jaxprint.assess import Cells, assess
from jaxprint.results import RESULTS
from jaxprint.rheology import Bingham, HerschelBulkley, PowerLaw

jax.config.update("jax_enable_x64", True)

TAU_Y, M, N = 200.0, 30.0, 0.5  # Pa, Pa s^n, -  (σ_y/σ_w = 0.4 below)
RADIUS, LENGTH, DROP = 200e-6, 0.02, 1e5  # m, m, Pa: σ_w = Δp A/(2L) = 500 Pa
INK = HerschelBulkley(tau_y=TAU_Y, m=M, n=N)


def hb_velocity(r, tau_y, m, n, radius, wall_stress):
    """Oracle: u(r) = A/(σ_w m^k (k+1)) [(σ_w − σ_y)^(k+1) − (σ(r) − σ_y)_+^(k+1)], k = 1/n."""
    k = 1.0 / n
    beta = wall_stress / radius
    excess = np.maximum(beta * np.asarray(r) - tau_y, 0.0)
    return ((wall_stress - tau_y) ** (k + 1) - excess ** (k + 1)) / (beta * m**k * (k + 1))


def oracle_flux(r_upper, wall_stress=DROP * RADIUS / (2 * LENGTH), tau_y=TAU_Y):
    r_p = RADIUS * tau_y / wall_stress
    f = lambda r: 2 * np.pi * r * hb_velocity(r, tau_y, M, N, RADIUS, wall_stress)  # noqa: E731
    points = [r_p] if 0 < r_p < r_upper else None
    return integrate.quad(f, 0.0, r_upper, points=points, epsabs=0, epsrel=1e-13, limit=200)[0]


@pytest.fixture(scope="module")
def solution():
    return pipe.solve(INK, RADIUS, pressure_drop=DROP, length=LENGTH)


@pytest.fixture(scope="module")
def no_flow():
    return pipe.solve(INK, RADIUS, pressure_drop=1e3, length=LENGTH, throw=False)


# ============================================================================================ residence


def test_residence_times_against_the_hb_profile(solution):
    sigma_w = DROP * RADIUS / (2 * LENGTH)
    u_max = hb_velocity(0.0, TAU_Y, M, N, RADIUS, sigma_w)
    r_p = RADIUS * TAU_Y / sigma_w
    # cells in the plug all spend L/u_max (to rounding of the closed forms: 1e-12)
    r_plug = np.array([0.0, 0.3 * r_p, 0.99 * r_p])
    np.testing.assert_allclose(printing.residence_time(solution, r_plug, LENGTH), LENGTH / u_max, rtol=1e-12)
    np.testing.assert_allclose(printing.minimum_residence_time(solution, LENGTH), LENGTH / u_max, rtol=1e-12)
    r_out = np.array([1.2 * r_p, 0.5 * (r_p + RADIUS), 0.95 * RADIUS])
    expected = LENGTH / hb_velocity(r_out, TAU_Y, M, N, RADIUS, sigma_w)
    np.testing.assert_allclose(printing.residence_time(solution, r_out, LENGTH), expected, rtol=1e-11)
    # flow-weighted mean ∫ τ u dA/∫ u dA by quadrature of the HB profile (quad's 1e-13 relative)
    num = integrate.quad(lambda r: 2 * np.pi * r * LENGTH, 0.0, RADIUS, epsrel=1e-13)[0]
    mean = num / oracle_flux(RADIUS)
    np.testing.assert_allclose(printing.mean_residence_time(solution, LENGTH), mean, rtol=1e-11)
    assert printing.mean_residence_time(solution, LENGTH) > printing.minimum_residence_time(solution, LENGTH)


def test_plug_flux_fraction(solution):
    sigma_w = DROP * RADIUS / (2 * LENGTH)
    r_p = RADIUS * TAU_Y / sigma_w
    expected = np.pi * r_p**2 * hb_velocity(0.0, TAU_Y, M, N, RADIUS, sigma_w) / oracle_flux(RADIUS)
    np.testing.assert_allclose(printing.plug_flux_fraction(solution), expected, rtol=1e-11)
    np.testing.assert_allclose(printing.plug_flux_fraction(solution), solution.flux_fraction(r_p), rtol=1e-12)
    power = pipe.solve(PowerLaw(m=M, n=N), RADIUS, pressure_drop=DROP, length=LENGTH)
    assert float(printing.plug_flux_fraction(power)) == 0.0


# ============================================================================================ survival


@pytest.mark.parametrize("critical", [50.0, 150.0, 200.0, 320.0, 480.0, 600.0])
def test_survival_sharp_against_quadrature(solution, critical):
    """ω(σ_crit) = ∫_0^{r_c} u dA/∫_0^A u dA, r_c = min(σ_crit/σ_w, 1) A; σ_crit < σ_y lies inside the plug."""
    r_c = min(critical / 500.0, 1.0) * RADIUS
    expected = oracle_flux(r_c) / oracle_flux(RADIUS)
    np.testing.assert_allclose(printing.survival_sharp(solution, critical), expected, rtol=1e-11, atol=1e-15)


def test_survival_gaussian_against_double_quadrature(solution):
    critical, spread = 320.0, 60.0
    q = oracle_flux(RADIUS)

    def omega(sigma):
        return oracle_flux(min(sigma / 500.0, 1.0) * RADIUS) / q

    def density(s):
        return np.exp(-0.5 * ((s - critical) / spread) ** 2) / (np.sqrt(2 * np.pi) * spread)

    inner = integrate.quad(lambda s: omega(s) * density(s), 0.0, 500.0, points=[200.0], epsrel=1e-12)[0]
    tail = integrate.quad(density, 500.0, np.inf, epsrel=1e-12)[0]
    np.testing.assert_allclose(
        printing.survival_gaussian(solution, critical, spread), inner + tail, rtol=1e-9
    )


def test_zero_yield_stress_recovers_power_law():
    hb = pipe.solve(HerschelBulkley(tau_y=0.0, m=M, n=N), RADIUS, pressure_drop=DROP, length=LENGTH)
    pl = pipe.solve(PowerLaw(m=M, n=N), RADIUS, pressure_drop=DROP, length=LENGTH)
    for f in (
        lambda s: printing.mean_residence_time(s, LENGTH),
        lambda s: printing.minimum_residence_time(s, LENGTH),
        lambda s: printing.survival_sharp(s, 300.0),
        lambda s: printing.survival_gaussian(s, 300.0, 40.0),
        printing.exit_elongation_rate,
        printing.exit_elongational_stress,
    ):
        np.testing.assert_allclose(f(hb), f(pl), rtol=1e-11)
    np.testing.assert_allclose(
        printing.survival_sharp(hb, 300.0), printing.survival_sharp_power_law(500.0, 300.0, N), rtol=1e-12
    )
    np.testing.assert_allclose(
        printing.exit_elongational_stress(hb),
        printing.exit_elongational_stress_power_law(500.0, N),
        rtol=1e-11,
    )
    # a tiny yield stress is continuous with the power law (first order in σ_y/σ_w = 2e-8)
    tiny = pipe.solve(HerschelBulkley(tau_y=1e-5, m=M, n=N), RADIUS, pressure_drop=DROP, length=LENGTH)
    np.testing.assert_allclose(
        printing.survival_sharp(tiny, 300.0), printing.survival_sharp(pl, 300.0), rtol=1e-6
    )


def test_exit_elongation_with_a_plug(solution):
    """(u_max − ū)/(2A) from the HB profile; the stress is the flow curve σ_y + m Ṡⁿ at Ṡ = √3 ε̇."""
    u_max = hb_velocity(0.0, TAU_Y, M, N, RADIUS, 500.0)
    u_avg = oracle_flux(RADIUS) / (np.pi * RADIUS**2)
    rate = (u_max - u_avg) / (2 * RADIUS)
    np.testing.assert_allclose(printing.exit_elongation_rate(solution), rate, rtol=1e-11)
    stress = TAU_Y + M * (np.sqrt(3) * rate) ** N
    np.testing.assert_allclose(printing.exit_elongational_stress(solution), stress, rtol=1e-11)


def test_no_flow_is_finite_or_infinite_never_nan(no_flow):
    assert no_flow.result == RESULTS.below_yield_stress
    values = [
        printing.mean_residence_time(no_flow, LENGTH),
        printing.minimum_residence_time(no_flow, LENGTH),
        printing.residence_time(no_flow, np.array([0.0, 1e-4]), LENGTH),
        printing.exit_elongation_rate(no_flow),
        printing.exit_elongational_stress(no_flow),
        printing.plug_flux_fraction(no_flow),
        printing.survival_sharp(no_flow, 3.0),
        printing.survival_gaussian(no_flow, 3.0, 1.0),
    ]
    assert not any(np.any(np.isnan(v)) for v in values)
    assert float(printing.exit_elongational_stress(no_flow)) == 0.0
    assert np.isinf(printing.mean_residence_time(no_flow, LENGTH))
    g = jax.grad(
        lambda d: printing.mean_residence_time(
            pipe.solve(INK, RADIUS, pressure_drop=d, length=LENGTH, throw=False), LENGTH
        )
    )(1e3)
    assert np.isfinite(g)


# ============================================================================================ Roscoe


def _all_finite(tree, skip=()):
    for path, leaf in jax.tree_util.tree_leaves_with_path(tree):
        name = jax.tree_util.keystr(path)
        if any(s in name for s in skip) or not jnp.issubdtype(jnp.asarray(leaf).dtype, jnp.floating):
            continue
        assert np.all(np.isfinite(leaf)), name


def test_bingham_profile_is_zero_in_plug_and_local_state_outside():
    tau_y, eta_p, mu = 150.0, 2.0, 1000.0
    ink = Bingham(tau_y=tau_y, eta_p=eta_p)
    sol = pipe.solve(ink, RADIUS, pressure_drop=DROP, length=LENGTH)
    beta = 500.0 / RADIUS
    r_p = tau_y / beta
    r = np.concatenate([np.linspace(0.0, 0.98 * r_p, 4), np.linspace(1.02 * r_p, RADIUS, 6)])
    profile = roscoe.nozzle_shear_profile(sol, r, mu, 1.0, 1.0)
    inside = r < r_p
    np.testing.assert_array_equal(np.asarray(profile.in_plug), inside)
    assert np.all(np.asarray(profile.state.taylor_deformation)[inside] == 0.0)
    assert np.all(np.asarray(profile.von_mises_stress)[inside] == 0.0)
    assert np.all(np.asarray(profile.tank_treading_frequency)[inside] == 0.0)
    # outside: the Newtonian-like local state with η(γ̇) γ̇ of the Bingham flow curve, built by hand
    rate = (beta * r[~inside] - tau_y) / eta_p
    eta = tau_y / rate + eta_p
    reference = roscoe.steady_shear(eta * rate / mu, 1.0, 1.0)
    np.testing.assert_allclose(np.asarray(profile.shear_rate)[~inside], rate, rtol=1e-12)
    np.testing.assert_allclose(
        np.asarray(profile.state.taylor_deformation)[~inside], reference.taylor_deformation, rtol=1e-10
    )
    np.testing.assert_allclose(
        np.asarray(profile.tank_treading_frequency)[~inside], rate * reference.tank_treading, rtol=1e-10
    )
    _all_finite(profile, skip=("viscosity",))
    assert np.all(np.isinf(np.asarray(profile.viscosity)[inside]))
    assert np.all(np.isfinite(np.asarray(profile.viscosity)[~inside]))


def test_assess_hb_ink_has_no_nan(solution, no_flow):
    cells = Cells(critical_stress=320.0, spread=60.0)
    result = assess(solution, cells, length=LENGTH)
    keys = [row[0] for row in result.estimates]
    assert "plug_flux_fraction" in keys
    assert all(np.isfinite(row[2]) for row in result.estimates)
    _all_finite(result.profile, skip=("viscosity",))
    _all_finite(result.peak, skip=("viscosity",))
    _all_finite(result.exit)
    assert np.all(result.profile.converged) and result.peak.converged and result.exit.converged
    # cells from R_c outwards: the plug part is undeformed, D grows outside
    d = np.asarray(result.profile.state.taylor_deformation)
    plug = np.asarray(result.profile.in_plug)
    assert plug.any() and (~plug).any() and np.all(d[plug] == 0) and np.all(d[~plug] > 0)
    # no flow: every cell in the plug, no NaN anywhere (mean residence time inf)
    still = assess(no_flow, Cells(critical_stress=3.0), length=LENGTH)
    for tree in (still.profile, still.peak, still.exit):
        leaves = [
            x for x in jax.tree_util.tree_leaves(tree) if jnp.issubdtype(jnp.asarray(x).dtype, jnp.floating)
        ]
        assert not any(np.any(np.isnan(x)) for x in leaves)
    assert np.all(np.asarray(still.profile.state.taylor_deformation) == 0)


# ============================================================================================ gradients


def _predictions(p):
    """Scalar predictions as functions of (A, Δp, σ_y, m, n)."""
    radius, drop, tau_y, m, n = p
    ink = HerschelBulkley(tau_y=tau_y, m=m, n=n)
    sol = pipe.solve(ink, radius, pressure_drop=drop, length=LENGTH, throw=False)
    peak = roscoe.maximum_cell_stress(sol, 8e-6, 1000.0, throw=False)
    return jnp.stack(
        [
            printing.mean_residence_time(sol, LENGTH),
            printing.minimum_residence_time(sol, LENGTH),
            printing.survival_sharp(sol, 320.0),
            printing.survival_gaussian(sol, 320.0, 60.0),
            printing.plug_flux_fraction(sol),
            printing.exit_elongational_stress(sol),
            peak.von_mises_stress,
        ]
    )


def test_gradients_against_finite_differences():
    p = np.array([RADIUS, DROP, TAU_Y, M, N])
    jac = np.asarray(jax.jit(jax.jacfwd(_predictions))(jnp.asarray(p)))
    f = jax.jit(_predictions)
    fd = np.empty_like(jac)
    for j in range(5):
        h = 1e-5 * p[j]
        up, down = p.copy(), p.copy()
        up[j] += h
        down[j] -= h
        fd[:, j] = (np.asarray(f(up)) - np.asarray(f(down))) / (2 * h)
    # central differences with h = 1e-5 relative: truncation ~1e-10, rounding ~1e-11/1e-5 -> 1e-6 relative
    for i, (exact, approx) in enumerate(zip(jac * p, fd * p, strict=True)):  # one prediction per row
        atol = 1e-7 * np.max(np.abs(exact))
        np.testing.assert_allclose(exact, approx, rtol=1e-5, atol=atol, err_msg=f"prediction {i}")


def test_gradients_finite_next_to_and_below_the_yield_stress():
    f = jax.jit(jax.jacfwd(_predictions))
    for drop in (DROP * TAU_Y / 500.0 * (1 + 1e-6), DROP * TAU_Y / 500.0 * 0.5):
        jac = np.asarray(f(jnp.array([RADIUS, drop, TAU_Y, M, N])))
        # below the yield stress the residence times are inf; their derivatives 0 (double where)
        assert np.all(np.isfinite(jac)), jac


# ============================================================================================ design


@pytest.fixture(scope="module")
def needle_result():
    # the radius box crosses the yield stress (σ_w = σ_y at A = 80 µm): the solver must stay on the flowing side
    return design.needle_design(
        INK,
        radius=(50e-6, 400e-6),
        length=LENGTH,
        pressure_drop=DROP,
        min_survival=0.8,
        critical_stress=320.0,
        initial={"radius": 150e-6},
    )


def test_needle_design_hb_against_root(needle_result):
    def survival(a):
        sol = pipe.solve(INK, a, pressure_drop=DROP, length=LENGTH)
        return float(printing.survival_sharp(sol, 320.0)) - 0.8

    radius = optimize.brentq(survival, 100e-6, 400e-6, xtol=1e-16, rtol=1e-14)
    assert needle_result.converged
    # the augmented Lagrangian's constraint tolerance (1e-8 in survival) gives ~1e-7 relative in A
    np.testing.assert_allclose(needle_result.design["radius"], radius, rtol=1e-6)
    assert bool(needle_result.quantities["flowing"])
    assert 0 < float(needle_result.quantities["plug_radius"]) < radius


def test_needle_design_gradients_finite():
    fun, variables, args = design.needle_problem(
        INK,
        radius=(50e-6, 400e-6),
        length=LENGTH,
        pressure_drop=(1e4, 1e6),
        min_survival=0.8,
        critical_stress=320.0,
        max_cell_stress=500.0,
    )

    def values(x, tau_y):
        args_ = eqx.tree_at(lambda a: a.ink.tau_y, args, tau_y)
        f, c, _ = fun({"radius": x[0], "pressure_drop": x[1]}, args_)
        return jnp.concatenate([f[None], c])

    jacobian = jax.jit(jax.jacfwd(values, argnums=(0, 1)))
    for x in ([150e-6, 1e5], [80e-6 * (1 + 1e-6), 1e5], [300e-6, 1e6]):
        jac = jacobian(jnp.asarray(x), jnp.asarray(TAU_Y))
        assert all(np.all(np.isfinite(j)) for j in jac), (x, jac)


def test_needle_design_errors_below_yield():
    with pytest.raises(ValueError, match="does not flow anywhere"):
        design.needle_design(
            INK, radius=(20e-6, 60e-6), length=LENGTH, pressure_drop=DROP, max_wall_shear_stress=400.0
        )
    with pytest.raises(ValueError, match="at the start"):
        design.needle_design(
            INK,
            radius=(20e-6, 400e-6),
            length=LENGTH,
            pressure_drop=DROP,
            max_wall_shear_stress=400.0,
            initial={"radius": 50e-6},
        )


def test_ink_design_hb_gradients_finite():
    fun, variables, args = design.ink_problem(
        INK,
        {"tau_y": (10.0, 400.0), "m": (1.0, 100.0), "n": (0.3, 1.0)},
        radius=RADIUS,
        flow_rate=1e-10,
        min_rest_viscosity=10.0,
        max_pressure_gradient=1e8,
    )
    x = {"tau_y": jnp.asarray(50.0), "m": jnp.asarray(M), "n": jnp.asarray(N)}
    jac = jax.jacfwd(lambda x: jnp.concatenate([fun(x, args)[0][None], fun(x, args)[1]]))(x)
    assert all(np.all(np.isfinite(v)) for v in jac.values()), jac
