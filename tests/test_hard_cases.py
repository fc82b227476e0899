"""Hard cases of every layer in one place: a regression in any solver's stability shows up here.

One class per layer, each running that layer's extreme inputs through the public API in a few jitted, vmapped
calls: the values must be finite (or flagged by a status, never a silent NaN), the gradients finite, and the
qualitative behaviour right (monotone, bounded, the right limit). The accuracy oracles live in the layer's own
test file (test_rheology.py, test_pipe.py, test_printing.py, test_roscoe.py, test_fit_*.py); this module only
checks that nothing breaks at the edges. ``TestHyperelastic`` (cell model and AFM) and ``TestLatticeBoltzmann``
cover the cell and flow layers; the coupled scenes' stops (wall contact, blow-up) are in test_scene.py.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxprint import pipe, printing, rheology, roscoe
from jaxprint.fit import capillary

#: the stiff inks of the issue: extreme shear thinning (n = 0.05), η0/η∞ = 1e9, a nearly saturating CY
INKS = {
    "power_law_n005": rheology.PowerLaw(m=2.0, n=0.05),
    "cross_ratio_1e9": rheology.Cross(eta0=1e3, K=1.0, alpha=0.95, eta_inf=1e-6),
    "cy_a2_095": rheology.CarreauYasuda(eta0=10.0, eta_inf=0.0, K=0.1, a1=2.0, a2=0.95),
}
STRESSES = jnp.logspace(-8, 8, 33)  # Pa
GRADIENTS = -jnp.logspace(-3, 10, 14)  # Pa/m
RADII = jnp.asarray([1e-6, 1e-4, 1e-2])  # m


def _finite(*arrays) -> bool:
    return all(bool(np.all(np.isfinite(np.asarray(a)))) for a in arrays)


# =========================================================================================== rheology


class TestRheology:
    @pytest.mark.slow
    @pytest.mark.parametrize("name", INKS)
    def test_inverse_flow_curve_round_trip_and_gradients(self, name):
        """γ̇(σ) over 16 decades of stress: finite, increasing, σ(γ̇(σ)) = σ, finite dγ̇/dσ and d/dθ."""
        ink = INKS[name]

        def rate(stress, ink):
            return ink.shear_rate_at_stress(stress)

        @jax.jit
        def everything(stresses, ink):  # one compiled program per ink type
            grads = jax.vmap(jax.grad(rate, argnums=(0, 1)), (0, None))(stresses, ink)
            return jax.vmap(rate, (0, None))(stresses, ink), grads

        rates, (d_stress, d_ink) = everything(STRESSES, ink)
        assert _finite(rates) and np.all(np.diff(np.asarray(rates)) > 0)
        # the round trip holds to 1e-10 relative (Newton in log-log space stops at ~1e-14)
        np.testing.assert_allclose(np.asarray(ink.stress(rates)), np.asarray(STRESSES), rtol=1e-10)
        assert _finite(d_stress, *jax.tree_util.tree_leaves(d_ink))
        assert np.all(np.asarray(d_stress) > 0)

    def test_viscosity_at_zero_and_infinite_rate(self):
        cross = INKS["cross_ratio_1e9"]
        values = np.asarray(cross.viscosity(jnp.asarray([0.0, 1e-300, 1e300])))
        np.testing.assert_allclose(values, [1e3, 1e3, 1e-6], rtol=1e-12)  # the two plateaus, exactly
        assert float(INKS["power_law_n005"].viscosity(0.0)) == np.inf  # η(0) = ∞ for n < 1, not NaN


# =========================================================================================== pipe


class TestPipe:
    @pytest.mark.slow
    @pytest.mark.parametrize(
        ("name", "method"),
        [("power_law_n005", "exact"), ("cross_ratio_1e9", "exact"), ("cy_a2_095", "exact"), ("cross_ratio_1e9", "piecewise")],
    )  # fmt: skip
    def test_pressure_driven_over_13_decades_and_4_decades_of_radius(self, name, method):
        ink = INKS[name]
        grid_g, grid_r = (x.ravel() for x in jnp.meshgrid(GRADIENTS, RADII, indexing="ij"))

        def log_q(g, radius):
            return jnp.log(pipe.solve(ink, radius, pressure_gradient=g, method=method, throw=False).flow_rate)

        value, (dg, dr) = jax.jit(jax.vmap(jax.value_and_grad(log_q, argnums=(0, 1))))(grid_g, grid_r)
        value = np.asarray(value).reshape(GRADIENTS.size, RADII.size)
        assert _finite(value, dg, dr)
        assert np.all(np.diff(value, axis=0) > 0)  # Q grows with |G|
        assert np.all(np.asarray(dg) < 0) and np.all(np.asarray(dr) > 0)

    @pytest.mark.slow
    @pytest.mark.parametrize("method", ["exact", "piecewise"])
    def test_flow_rate_driven_from_1e_minus_25_to_1e_minus_3(self, method):
        """Flow-rate input over 22 decades (tiny Q: Newtonian plateau; huge: deep power law), η0/η∞ = 1e9: G
        finite and converged, |G| increasing, finite implicit derivatives in Q and in the ink parameters."""
        ink = INKS["cross_ratio_1e9"]
        flows = jnp.logspace(-25, -3, 12)

        def log_g(q, ink):
            solution = pipe.solve(ink, 1e-4, flow_rate=q, method=method, throw=False)
            return jnp.log(-solution.pressure_gradient), solution.converged

        @jax.jit
        def everything(flows, ink):  # one compiled program
            value, ok = jax.vmap(log_g, (0, None))(flows, ink)
            grads = jax.vmap(jax.grad(lambda q, i: log_g(q, i)[0], argnums=(0, 1)), (0, None))(flows, ink)
            return value, ok, grads

        value, ok, (dq, d_ink) = everything(flows, ink)
        assert np.all(np.asarray(ok)) and _finite(value, dq, *jax.tree_util.tree_leaves(d_ink))
        assert np.all(np.diff(np.asarray(value)) > 0) and np.all(np.asarray(dq) > 0)

    def test_saturating_ink_is_a_status_not_a_nan(self):
        ink = rheology.CarreauYasuda(eta0=100.0, eta_inf=0.0, K=1.0, a1=1.0, a2=1.0)  # σ <= η0/K = 100 Pa
        gs = jnp.asarray([-1e6, -1.99e6, -2.01e6, -1e9])  # σ_w = 50, 99.5, 100.5, 5e4 Pa at A = 100 µm
        ok = jax.vmap(lambda g: pipe.solve(ink, 1e-4, pressure_gradient=g, throw=False).converged)(gs)
        assert list(np.asarray(ok)) == [True, True, False, False]


# =========================================================================================== printing


class TestPrinting:
    @pytest.mark.slow
    def test_survival_at_extreme_thresholds_and_spreads(self):
        """ω̃ in [0, 1], finite gradients, for spreads from 1e-6 to 1e6 of σ_crit and σ_max from 0 to 1e6 σ_crit,
        power-law inks from n = 0.05 to 1 (the closed-form path; the solution path is the same integrand)."""
        max_stress = jnp.asarray([0.0, 1e-3, 1.0, 150.0, 1e4, 1e8])
        spread = jnp.asarray([1e-4, 1.0, 80.0, 1e8])
        n = jnp.asarray([0.05, 0.5, 1.0])
        grid = [x.ravel() for x in jnp.meshgrid(max_stress, spread, n, indexing="ij")]

        def omega(s, nu, k):
            return printing.survival_gaussian_power_law(s, 150.0, nu, k)

        value, grads = jax.jit(jax.vmap(jax.value_and_grad(omega, argnums=(0, 1, 2))))(*grid)
        value = np.asarray(value)
        assert _finite(value, *grads) and np.all((value >= 0) & (value <= 1 + 1e-15))
        sharp = np.asarray(printing.survival_sharp_power_law(grid[0], 150.0, grid[2]))
        assert np.all((sharp >= 0) & (sharp <= 1))
        assert np.all(sharp[np.asarray(grid[0]) <= 150.0] == 1.0)  # the damage-free plateau, exactly

    @pytest.mark.slow
    @pytest.mark.parametrize("name", ["power_law_n005", "cross_ratio_1e9"])
    def test_cell_estimates_of_extreme_solutions(self, name):
        ink = INKS[name]

        @jax.jit
        @jax.vmap
        def estimates(g):
            solution = pipe.solve(ink, 1e-4, pressure_gradient=g, throw=False)
            return (
                printing.exit_elongation_rate(solution),
                printing.exit_elongational_stress(solution),
                printing.survival_sharp(solution, 150.0),
                printing.critical_radius(solution, 150.0),
                printing.mean_residence_time(solution, 0.01),
                printing.residence_time(solution, solution.radius, 0.01),
            )

        *values, wall = estimates(jnp.asarray([-1e-3, -1e10]))
        assert _finite(*values), name
        assert np.all((np.asarray(values[2]) >= 0) & (np.asarray(values[2]) <= 1))
        # the residence time of the wall layer is infinite by definition (thesis (3.20)), not NaN
        assert np.all(np.asarray(wall) == np.inf)


# =========================================================================================== Roscoe


class TestRoscoe:
    def test_steady_shear_from_rest_to_high_capillary_numbers(self):
        """Ca from 0 to 1000 for (w, φ) = (1, 1) and (0.5, 5): always a steady state, finite, D in [0, 1),
        D increasing with Ca, θ in (0, π/4]. 14 points: one padded batch of 16 (shared with the other tests)."""
        ca = jnp.asarray([0.0, 1e-12, 1e-6, 1e-2, 1.0, 10.0, 1e3] * 2)
        w = jnp.repeat(jnp.asarray([1.0, 0.5]), 7)
        phi = jnp.repeat(jnp.asarray([1.0, 5.0]), 7)
        state = roscoe.steady_shear(ca, w, phi, throw=False)
        assert bool(np.all(np.asarray(state.converged)))
        d = np.asarray(state.taylor_deformation)
        assert _finite(d, state.von_mises, state.inclination) and np.all((d >= 0) & (d < 1))
        assert np.all(np.diff(d.reshape(2, 7), axis=1) > 0)
        theta = np.asarray(state.inclination)
        assert np.all((theta > 0) & (theta <= np.pi / 4 + 1e-15))
        # (finite gradients over the same range: test_roscoe.py::test_gradients_finite_over_the_sweep)

    def test_zero_weight_fold_gives_a_status(self):
        """w = 0 (φ = 1): steady states below the fold Ca_max ≈ 0.846 (roscoe.md §4.1), a status with NaN outputs
        (not a wrong number) above it; 2 % margins cover the 3 printed digits."""
        ca = jnp.asarray([0.5, 0.98, 1.02, 2.0]) * 0.846
        state = roscoe.steady_shear(ca, 0.0, throw=False)
        assert list(np.asarray(state.converged)) == [True, True, False, False]
        assert list(np.asarray(state.status)[2:]) == [roscoe.STATUS_NO_STEADY_STATE] * 2
        assert _finite(state.von_mises[:2]) and np.all(np.isnan(np.asarray(state.von_mises[2:])))

    @pytest.mark.slow
    def test_exit_elongation_near_its_existence_limit(self):
        """The compressive branch of pub3 eq. (18) (the nozzle exit), w = 1: steady up to σ̄/µ = 0.4962
        (roscoe.md §7, 4 digits), a status beyond; 0.2 % margins."""
        ratios = jnp.asarray([0.0, 1e-8, 0.25, 0.998 * 0.4962, 1.002 * 0.4962])
        state = roscoe.steady_elongation(ratios, 1.0, throw=False)
        assert list(np.asarray(state.converged)) == [True, True, True, True, False]
        assert _finite(state.stretches[:4])
        assert np.all(np.asarray(state.stretches[:4, 0]) <= 1.0)  # compressed along the axis


# =========================================================================================== fits

# pub1's 21G needle and pressures (tests/test_fit_capillary.py); 10 points: the demo's compiled fit is reused
RADIUS, LENGTH = 275.5e-6, 28e-3
PRESSURES = 20e3 * np.arange(1, 11)


def _cross_flow(params, seed, noise):
    ink = rheology.Cross(**params)
    q = np.array(
        [float(pipe.solve(ink, RADIUS, pressure_drop=p, length=LENGTH).flow_rate) for p in PRESSURES]
    )
    return q * np.exp(noise * np.random.default_rng(seed).standard_normal(q.shape))


class TestFits:
    def test_very_noisy_capillary_data_still_give_a_finite_fit(self):
        q = _cross_flow({"eta0": 6.8, "K": 1 / 27.9, "alpha": 0.78}, seed=1, noise=0.3)  # 30 % scatter
        fit = capillary.fit(PRESSURES, q, radius=RADIUS, length=LENGTH)
        values = [fit.params[k] for k in ("eta0", "K", "alpha")] + [
            fit.stderr[k] for k in ("eta0", "K", "alpha")
        ]
        assert all(np.isfinite(v) for v in values), fit.summary()
        assert 0.0 < fit.params["alpha"] < 1.0

    @pytest.mark.slow
    def test_unidentifiable_capillary_parameters_are_warned_about(self):
        factor = 1e4  # the corner rate 1e4 times lower: every point in the power-law region
        truth = {"eta0": 6.8 * factor**0.78, "K": factor / 27.9, "alpha": 0.78}
        fit = capillary.fit(PRESSURES, _cross_flow(truth, seed=0, noise=0.03), radius=RADIUS, length=LENGTH)
        text = " ".join(fit.warnings)
        assert "power-law region" in text, fit.warnings
        assert np.isfinite(fit.params["alpha"]) and np.isfinite(fit.stderr["alpha"])


# ====================================================================================== hyperelastic / AFM


class TestHyperelastic:
    """Near-incompressibility, large stretch and collapsed elements (accuracy: test_hyperelastic.py)."""

    @pytest.mark.slow
    def test_near_incompressible_large_stretch_is_finite_with_finite_gradients(self):
        from jaxprint import hyperelastic, mesh

        geometry = mesh.reference_geometry(mesh.default_sphere(0.3))
        stretch = jnp.diag(jnp.array([3.0, 3.0**-0.5, 3.0**-0.5]))
        y = geometry.points @ stretch.T
        for w in (0.0, 1.0):
            material = hyperelastic.MooneyRivlin(E=1.0, nu=0.499, w=w)
            energy = hyperelastic.total_energy(y, geometry, material)
            forces = hyperelastic.forces(y, geometry, material)
            hvp = jax.jvp(
                lambda p, m=material: hyperelastic.forces(p, geometry, m), (y,), (jnp.ones_like(y),)
            )[1]
            assert _finite(energy, forces, hvp, hyperelastic.cell_stress(y, geometry, material))
            assert float(energy) > 0

    @pytest.mark.slow
    def test_collapsed_element_is_reported_not_nan(self):
        from jaxprint import hyperelastic, mesh

        geometry = mesh.reference_geometry(mesh.default_sphere(0.3))
        t = np.asarray(geometry.tetrahedra[0])
        y = np.array(geometry.points)
        y[t[3]] = y[t[:3]].mean(axis=0)  # vertex 4 into the plane of the other three: J = 0
        material = hyperelastic.MooneyRivlin(E=1.0, nu=0.48, w=0.5)
        assert not np.isfinite(float(hyperelastic.total_energy(jnp.asarray(y), geometry, material)))
        assert _finite(hyperelastic.forces(jnp.asarray(y), geometry, material))
        state = hyperelastic.check_mesh_state(jnp.asarray(y), geometry)
        assert int(state.n_inverted) >= 1 and bool(state.inverted[0])

    def test_compression_to_75_percent_at_nu_0499(self):
        from jaxprint import afm, hyperelastic, mesh

        curve = afm.compress(
            mesh.default_sphere(0.3), hyperelastic.MooneyRivlin(E=1.0, nu=0.499, w=0.5), [0.3, 0.75]
        )
        force = np.asarray(curve.force)
        assert _finite(force, curve.cell_stress) and np.all(np.asarray(curve.converged))
        assert force[1] > force[0] > 0


# ==================================================================================== lattice Boltzmann


class TestLatticeBoltzmann:
    """τ → ½, extreme shear thinning in float32, and blow-ups that stop with a location (accuracy:
    test_lbm_validation.py)."""

    @pytest.mark.slow
    def test_relaxation_time_near_one_half_and_extreme_thinning_stay_finite(self):
        from jaxprint import lbm

        geometry = lbm.channel(12, 16, normal=1, dim=2)
        newtonian = lbm.LBMConfig(geometry=geometry, lattice="D2Q9", collision="mrt", body_force=True)
        params = lbm.LBMParams(relaxation_time=0.5001, body_force=np.array([1e-6, 0.0]))
        f, diag = lbm.run(newtonian, lbm.initial_state(newtonian), params, 400)
        assert _finite(f) and float(diag.max_speed) < 0.1
        thinning = lbm.LBMConfig(
            geometry=geometry, lattice="D2Q9", collision="trt", newtonian=False, body_force=True
        )
        ink = rheology.Cross(eta0=1.0, K=1e4, alpha=0.95)  # η falls by orders of magnitude across the channel
        params = lbm.LBMParams(ink=ink, body_force=np.array([1e-5, 0.0]))
        f, diag = lbm.run(thinning, lbm.initial_state(thinning), params, 400)
        assert f.dtype == jnp.float32 and _finite(f)
        assert float(diag.min_relaxation_time) >= 0.51 - 1e-6  # the τ floor holds

    @pytest.mark.slow
    def test_blow_up_stops_with_step_and_node(self, tmp_path):
        from jaxprint import lbm

        geometry = lbm.channel(8, 8, normal=1, dim=2)
        config = lbm.LBMConfig(geometry=geometry, lattice="D2Q9", body_force=True)
        params = lbm.LBMParams(relaxation_time=0.5005, body_force=np.array([5e-2, 0.0]))
        with pytest.raises(lbm.LBMBlowUp) as error:
            lbm.run_with_checkpoints(
                config, lbm.initial_state(config), params, 400, interval=50, checkpoint=tmp_path / "x.h5"
            )
        assert error.value.step > 0 and "step" in str(error.value)
