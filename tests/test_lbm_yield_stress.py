"""Yield-stress inks in the lattice Boltzmann solver (issue 16, part 5; ``docs/lbm.md`` §3.4).

* ``rheology.Regularized``: its viscosity is the ink's ``regularized_viscosity``, its flow curve is strictly
  increasing, ``pipe.solve`` of it converges to the exact plug flow like 1/M (the regularisation error alone);
* the LB relaxation-time solve of a regularised ink: finite at rest, converged in the default 4 Newton steps,
  finite gradient; an unregularised yield-stress ink raises naming what to pass;
* a periodic Bingham pipe (R = 10, plug radius 0.4 R) against ``pipe.solve`` of the regularised ink
  (discretisation error) and of the exact Bingham ink (total error), float32 and float64 (slow).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxprint import lbm, pipe
from jaxprint import rheology as R
from jaxprint._lbm.collision import solve_relaxation_time

# ------------------------------------------------------------------ the lattice-units Bingham pipe case
RADIUS = 10.0
PHI = 0.4  # σ_y/σ_w: plug radius 0.4 R
ETA_P = 1.0 / 6.0  # plastic viscosity: τ = 1 in the yielded ink
FORCE = 0.02 * 4 * ETA_P / (RADIUS**2 * (1 - PHI) ** 2)  # u_max = G R²(1 − φ)²/(4η_p) = 0.02 (Ma 0.035)
TAU_Y = PHI * FORCE * RADIUS / 2
TAU_MAX = 10.0  # the default ceiling
# Papanastasiou M that puts η_reg(0) = η_p + σ_y M at the τ ceiling: η_p/(σ_y M) = 0.056
M = ((TAU_MAX - 0.5) * lbm.CS2 - ETA_P) / TAU_Y


def _inks(dtype=float):
    bingham = R.Bingham(tau_y=jnp.asarray(TAU_Y, dtype), eta_p=jnp.asarray(ETA_P, dtype))
    return bingham, R.Regularized(bingham, "papanastasiou", M=jnp.asarray(M, dtype))


def _fitted_plug_radius(r, rate, wall_rate):
    """Plug radius from the yielded part of the profile: the Bingham shear rate is linear in r,
    γ̇ = G(r − r_p)/(2η_p); fit it on 0.1 γ̇_w < γ̇ < 0.7 γ̇_w (away from the creeping plug edge of the
    regularised ink and from the wall node) and extrapolate to γ̇ = 0."""
    window = (rate > 0.1 * wall_rate) & (rate < 0.7 * wall_rate)
    slope, intercept = np.polyfit(r[window], rate[window], 1)
    return -intercept / slope


# ------------------------------------------------------------------------------ Regularized wrapper


def test_regularized_wrapper_viscosity_and_flow_curve():
    hb = R.HerschelBulkley(tau_y=2.0, m=0.5, n=0.6)
    casson = R.Casson(tau_y=1.0, eta_c=0.2)
    rates = jnp.geomspace(1e-6, 1e4, 200)
    for ink, kw in ((hb, {"M": 30.0}), (casson, {"M": 30.0}), (casson, {"epsilon": 0.01})):
        method = "papanastasiou" if "M" in kw else "bercovier-engelman"
        reg = R.Regularized(ink, method, **kw)
        np.testing.assert_allclose(
            reg.viscosity(rates), ink.regularized_viscosity(rates, method=method, **kw)
        )
        stress = np.asarray(reg.stress(rates))
        assert np.all(np.diff(stress) > 0)  # strictly increasing: the LB implicit solve is well posed
        assert float(reg.yield_stress()) == 0.0
        # the generic inverse flow curve inverts it (bracket of Regularized._log_shear_rate_bracket)
        np.testing.assert_allclose(reg.shear_rate_at_stress(stress[::20]), rates[::20], rtol=1e-9)
    bingham = R.Bingham(tau_y=1.0, eta_p=0.1)
    reg = R.Regularized(bingham, M=100.0)
    assert float(reg.viscosity(0.0)) == pytest.approx(0.1 + 1.0 * 100.0)  # η(0) = η_p + σ_y M
    grad = jax.grad(lambda m: reg.viscosity(0.0) + R.Regularized(bingham, M=m).viscosity(1e-3))(100.0)
    assert np.isfinite(grad)
    with pytest.raises(ValueError, match="needs the stress-growth time 'M'"):
        R.Regularized(bingham)
    with pytest.raises(ValueError, match="yield-stress ink"):
        R.Regularized(R.Newtonian(1.0), M=1.0)
    with pytest.raises(ValueError, match="not both"):
        R.Regularized(bingham, M=1.0, epsilon=1.0)


def test_regularisation_error_of_the_pipe_flow_is_first_order_in_one_over_m():
    # the regularisation error alone: pipe.solve of the regularised ink against the exact plug solution
    bingham, _ = _inks()
    exact = pipe.solve(bingham, RADIUS, pressure_gradient=-FORCE, method="exact")
    assert float(exact.plug_radius) == pytest.approx(PHI * RADIUS, rel=1e-12)
    flow_errors, peak_errors = [], []
    factors = (1.0, 2.0, 4.0, 8.0)
    for factor in factors:
        reg = R.Regularized(bingham, M=factor * M)
        sol = pipe.solve(reg, RADIUS, pressure_gradient=-FORCE, method="exact")
        flow_errors.append(float(sol.flow_rate / exact.flow_rate - 1.0))
        peak_errors.append(float(sol.u_max / exact.u_max - 1.0))
    # measured Q: +0.855 %, +0.396 %, +0.190 %, +0.093 %; plug velocity +4.94 %, 2.47 %, 1.23 %, 0.62 %: the
    # core creeps as a fluid of viscosity ≈ η_p + σ_y M, an O(η_p/(σ_y M)) error (η_p/(σ_y M) = 0.056 at M)
    assert flow_errors[0] == pytest.approx(0.00855, rel=0.01)
    order = np.log(flow_errors[-2] / flow_errors[-1]) / np.log(2.0)  # 1.03 (1.08 between M and 4M)
    assert order == pytest.approx(1.0, abs=0.05)
    np.testing.assert_allclose(np.array(peak_errors) * np.array(factors), 0.0494, rtol=0.01)


# ------------------------------------------------------------------------------ LB relaxation time


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_relaxation_time_of_a_regularised_ink_is_finite_and_converged(dtype):
    _, reg = _inks(dtype)
    measure = jnp.concatenate([jnp.zeros(1, dtype), jnp.geomspace(1e-8, 1e-1, 29).astype(dtype)])
    one, lo, hi = (jnp.asarray(v, dtype) for v in (1.0, 0.51, TAU_MAX))
    rate, tau, free = solve_relaxation_time(reg, measure, one, lo, hi, 4)
    _, tau_ref, _ = solve_relaxation_time(reg, measure, one, lo, hi, 40)
    assert tau.dtype == jnp.dtype(dtype) and bool(jnp.all(jnp.isfinite(tau)))
    # at rest τ = ½ + η_reg(0)/c_s² = the ceiling (M was chosen so), never above it
    assert float(tau[0]) == pytest.approx(TAU_MAX, rel=1e-6)
    # g is convex (the Papanastasiou–Bingham flow curve is concave): the default 4 steps are within 4 ulp of
    # the converged root in float32; in float64 within 3.3e-9 relative (measured; the bracketed solver starts
    # from the lower end, docs/lbm.md §3.2), far below the discretisation error
    tol = 4 * float(jnp.finfo(dtype).eps) * TAU_MAX if dtype == "float32" else 1e-8 * TAU_MAX
    np.testing.assert_allclose(tau, tau_ref, atol=tol, rtol=0)
    # τ γ̇ = P, and the implicit relation τ = ½ + η_reg(γ̇)/c_s² holds at every node
    np.testing.assert_allclose(rate * tau, measure, rtol=10 * float(jnp.finfo(dtype).eps))
    eta = np.asarray(reg.viscosity(rate.astype(jnp.float64) if dtype == "float64" else rate), float)
    np.testing.assert_allclose(np.asarray(tau, float), 0.5 + eta / lbm.CS2, atol=5 * tol, rtol=0)

    def total(m):
        ink = R.Regularized(reg.ink, M=m)
        return solve_relaxation_time(ink, measure, one, lo, jnp.asarray(1e3, dtype), 4)[1].sum()

    assert bool(jnp.isfinite(jax.grad(total)(jnp.asarray(M, dtype))))


def test_an_unregularised_yield_stress_ink_raises_naming_the_regularisation():
    geo = lbm.pipe(3.0)
    cfg = lbm.LBMConfig(geo, collision="trt", newtonian=False, body_force=True)
    for ink in (R.Bingham(tau_y=1e-3, eta_p=0.1), R.HerschelBulkley(1e-3, 0.1, 0.5), R.Casson(1e-3, 0.1)):
        params = lbm.LBMParams(ink=ink, body_force=[0.0, 0.0, 1e-5])
        with pytest.raises(ValueError, match=r"rheology\.Regularized\(ink, 'papanastasiou', M=\.\.\.\)"):
            lbm.run(cfg, lbm.initial_state(cfg), params, 1)


def test_lattice_units_convert_a_regularised_ink():
    units = lbm.LatticeUnits.from_viscosity(
        dx=1e-5, reference_viscosity=1.0, density=1000.0, relaxation_time=1.0
    )
    bingham = R.Bingham(tau_y=50.0, eta_p=1.0)
    for ink in (
        R.Regularized(bingham, M=0.5),
        R.Regularized(R.Casson(50.0, 1.0), "bercovier-engelman", epsilon=3.0),
    ):
        lat = units.ink_to_lattice(ink)
        rates = np.geomspace(1e-2, 1e4, 7)
        # the flow curve is preserved: σ_lattice(γ̇ Δt) = σ/stress unit
        np.testing.assert_allclose(
            units.to_physical(lat.stress(rates * units.dt), "stress"), ink.stress(rates), rtol=1e-12
        )


# ------------------------------------------------------------------------------ pipe validation


def _bingham_pipe(dtype, steps):
    bingham, reg = _inks()
    geo = lbm.pipe(RADIUS)
    cfg = lbm.LBMConfig(
        geo, collision="trt", newtonian=False, body_force=True, dtype=dtype, curved_walls=True
    )
    params = lbm.LBMParams(ink=reg, body_force=[0.0, 0.0, FORCE], relaxation_time_max=TAU_MAX)
    f, _ = lbm.run(cfg, lbm.initial_state(cfg), params, steps - 500)
    _, before = lbm.macroscopic(f, params.body_force)
    f, info = lbm.run(cfg, f, params, 500)
    obs = lbm.observables(cfg, f, params)
    change = float(jnp.max(jnp.abs(obs.velocity - before)) / jnp.max(jnp.abs(obs.velocity)))
    n = geo.shape[0]
    x = np.arange(n) - (n - 1) / 2
    r = np.sqrt(x[:, None] ** 2 + x[None, :] ** 2)[geo.fluid[:, :, 0]]
    u = np.asarray(obs.velocity[2, :, :, 0], float)[geo.fluid[:, :, 0]]
    rate = np.asarray(obs.shear_rate[:, :, 0], float)[geo.fluid[:, :, 0]]
    return r, u, rate, change, info


@pytest.mark.slow
@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_bingham_pipe_flow_matches_the_plug_solution(dtype):
    bingham, reg = _inks()
    r, u, rate, change, info = _bingham_pipe(dtype, 3000)
    assert (
        np.all(np.isfinite(u)) and change < 1e-4
    )  # steady: the yielded annulus relaxes in ~R²/ν_p = 600 steps
    assert float(info.clipped_fraction) == 0.0  # η_reg(0) sits exactly at the ceiling
    exact = pipe.solve(bingham, RADIUS, pressure_gradient=-FORCE, method="exact")
    regular = pipe.solve(reg, RADIUS, pressure_gradient=-FORCE, method="exact")
    u_max = float(exact.u_max)
    u_exact, u_reg = np.asarray(exact.velocity(r)), np.asarray(regular.velocity(r))

    def l2(a, b):
        return np.sqrt(np.mean((a - b) ** 2)) / u_max

    # discretisation error (LB vs the exact flow of the same regularised ink), R = 10: measured 0.29 % (L2)
    # and +0.29 % (flow rate, node sums), the level of the Cross pipe at R = 10 (docs/lbm.md §7)
    assert l2(u, u_reg) < 0.004 and abs(u.sum() / u_reg.sum() - 1) < 0.004
    # regularisation error (regularised vs exact plug flow), η_p/(σ_y M) = 0.056: 1.39 % (L2), +0.86 % (Q),
    # +4.9 % (plug velocity): the core creeps as a fluid of viscosity η_p + σ_y M
    assert l2(u_reg, u_exact) == pytest.approx(0.0139, abs=5e-4)
    # total error against the exact Bingham plug solution: measured 1.56 % (L2), +1.14 % (flow rate)
    assert l2(u, u_exact) < 0.018 and abs(u.sum() / u_exact.sum() - 1) < 0.014
    # plug radius from the yielded profile: measured 3.915 (LB), 3.916 (regularised exact), 4.0 (exact):
    # the −0.085-node shift is the regularisation's, the LB adds < 0.01 node
    wall_rate = float(exact.wall_shear_rate)
    plug_lb = _fitted_plug_radius(r, rate, wall_rate)
    plug_reg = _fitted_plug_radius(r, np.asarray(reg.shear_rate_at_stress(FORCE * r / 2)), wall_rate)
    assert abs(plug_lb - plug_reg) < 0.02
    assert abs(plug_lb - float(exact.plug_radius)) < 0.15


def test_scene_with_a_yield_stress_ink():
    """A yield-stress ink in a scene: without a regularisation the scene is refused with a message naming what
    to add; with one it compiles and runs finite (a smoke test: plane Couette flow is linear for any ink, so
    the profile itself cannot test the rheology; the pipe tests above do)."""
    import jaxprint.scene as sc
    from jaxprint import lbm

    bingham = {"model": "bingham", "tau_y": 2e-5, "eta_p": 1.0 / 6.0}
    with pytest.raises(ValueError, match="regularisation"):
        sc.Scene(geometry="couette", size=dict(width=10, length=4, depth=4), shear_rate=2e-3, ink=bingham)
    scene = sc.Scene(geometry="couette", size=dict(width=10, length=4, depth=4), shear_rate=2e-3,
                     ink={**bingham, "regularization": "papanastasiou", "M": 2000.0})  # fmt: skip
    compiled = sc.compile_scene(scene)
    state = compiled.run(compiled.initial_state(), 200)
    rho, u = lbm.macroscopic(state.f)
    assert np.all(np.isfinite(np.asarray(u))) and np.all(np.isfinite(np.asarray(rho)))


@pytest.mark.slow
def test_pipe_scene_with_a_bingham_ink_against_pipe_solve():
    """The same Bingham pipe as a scene (`jaxprint.scene`, geometry "pipe", body force, TRT, float64) against
    `pipe.solve` of the regularised ink. Scenes have staircase (half-way bounce-back) walls, not the curved
    walls of the test above, so at R = 10 the error is the staircase wall's: measured 3.3 % (L2 of u over
    u_max) and −4.2 % in the flow rate (the Cross pipe shows the same level at this resolution without curved
    walls); bounds 4 % and 5 %."""
    import jaxprint.scene as sc

    scene = sc.Scene(
        geometry="pipe",
        size=dict(radius=RADIUS, length=1),
        body_force=(0.0, 0.0, FORCE),
        collision="trt",
        ink={"model": "bingham", "tau_y": TAU_Y, "eta_p": ETA_P, "regularization": "papanastasiou", "M": M},
        dtype="float64",
    )
    compiled = sc.compile_scene(scene)
    state = compiled.run(compiled.initial_state(), 3000)
    _, u = lbm.macroscopic(state.f)
    geo = lbm.pipe(RADIUS)
    n = geo.shape[0]
    x = np.arange(n) - (n - 1) / 2
    r = np.sqrt(x[:, None] ** 2 + x[None, :] ** 2)[geo.fluid[:, :, 0]]
    uz = np.asarray(u[2, :, :, 0], float)[geo.fluid[:, :, 0]]
    _, reg = _inks()
    solution = pipe.solve(reg, RADIUS, pressure_gradient=-FORCE)
    u_reg = np.asarray(solution.velocity(r))
    assert np.all(np.isfinite(uz))
    assert np.sqrt(np.mean((uz - u_reg) ** 2)) / float(solution.u_max) < 0.04
    assert abs(uz.sum() / u_reg.sum() - 1) < 0.05
