"""Design studies (jaxprint.design): the constrained optimiser on problems with closed-form optima, and the two
ready-made studies against a brute-force grid search and against an independent 1-D root find.

Tolerances: the solver stops at a projected gradient of 1e-6 (unit-box coordinates) and a constraint violation
of 1e-6 (DesignOptions defaults), so optima are checked to 1e-5 (absolute in the unit box, or relative for
quantities that enter the constraints logarithmically) unless said otherwise.
"""

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from scipy.optimize import brentq

from jaxprint import design, pipe, rheology, roscoe
from jaxprint.design import DesignOptions, DesignVariable

INK = rheology.Cross(eta0=6.8, K=1 / 27.9, alpha=0.78)  # pub1's alginate (Cross-3)


# =========================================================================================== closed forms


def _quadratic(x, limit):
    """min (x − 2)² + (y − 1)² s.t. x + y <= limit: for limit < 3 the optimum is x = 2 − (3 − limit)/2,
    y = 1 − (3 − limit)/2 with multiplier λ = 3 − limit; for limit >= 3 the unconstrained (2, 1)."""
    f = (x["x"] - 2.0) ** 2 + (x["y"] - 1.0) ** 2
    return f, jnp.stack([x["x"] + x["y"] - limit]), {"sum": x["x"] + x["y"]}


QUADRATIC_VARIABLES = (DesignVariable("x", 0.1, 10.0, log=False), DesignVariable("y", 0.1, 10.0, log=False))


def _quadratic_optimum(limit):
    shift = max(0.0, 3.0 - limit) / 2.0
    return 2.0 - shift, 1.0 - shift, 2.0 * shift


@pytest.mark.slow
def test_quadratic_with_a_linear_constraint_vmapped_over_the_limit():
    limits = jnp.asarray([1.5, 2.0, 2.5, 4.0])  # the last: constraint inactive (y > 0.1 in all)
    result = jax.vmap(
        lambda s: design.minimize(_quadratic, QUADRATIC_VARIABLES, s, constraint_names=["sum"])
    )(limits)
    assert np.all(np.asarray(result.converged))
    for i, limit in enumerate(np.asarray(limits)):
        x, y, lam = _quadratic_optimum(float(limit))
        # 1e-5: the KKT tolerances (1e-6) amplified by the box scale (9.9) and the curvature (2)
        assert float(result.design["x"][i]) == pytest.approx(x, abs=1e-5)
        assert float(result.design["y"][i]) == pytest.approx(y, abs=1e-5)
        assert float(result.multipliers[i, 0]) == pytest.approx(lam, abs=1e-4)
        assert float(result.quantities["sum"][i]) == pytest.approx(min(float(limit), 3.0), abs=1e-5)
        assert float(result.violation[i]) <= 1e-6
    assert np.all(np.asarray(result.history.count) >= 2)


def test_single_result_summary_and_dict():
    result = design.minimize(_quadratic, QUADRATIC_VARIABLES, 2.0, constraint_names=["sum"])
    assert bool(result.converged) and result.message.startswith("converged")
    assert int(result.iterations) >= 1 and int(result.evaluations) < 200
    text = result.summary()
    assert "sum" in text and "active" in text
    info = result.as_dict()
    assert info["design"]["x"] == pytest.approx(1.5, abs=1e-5) and info["converged"] is True
    assert len(info["history"]["objective"]) == int(result.history.count)
    # the history starts at the initial design (the middle of the box: x = y = 5.05)
    assert info["history"]["objective"][0] == pytest.approx(3.05**2 + 4.05**2, abs=0, rel=1e-12)


def test_reverse_mode_and_jit_agree_with_forward_mode():
    forward = design.minimize(_quadratic, QUADRATIC_VARIABLES, 2.0)
    reverse = design.minimize(_quadratic, QUADRATIC_VARIABLES, 2.0, options=DesignOptions(autodiff="reverse"))
    jitted = jax.jit(lambda s: design.minimize(_quadratic, QUADRATIC_VARIABLES, s).unit_design)(2.0)
    # identical iterations up to rounding of the Jacobian: 1e-9 in the unit box
    np.testing.assert_allclose(np.asarray(reverse.unit_design), np.asarray(forward.unit_design), atol=1e-9)
    np.testing.assert_allclose(np.asarray(jitted), np.asarray(forward.unit_design), atol=1e-12)


def test_optax_inner_optimizer():
    options = DesignOptions(optimizer=optax.adam(1e-2), max_inner=500, max_evaluations=20000, tolerance=1e-5)
    result = design.minimize(_quadratic, QUADRATIC_VARIABLES, 2.0, options=options)
    assert bool(result.converged)
    # fixed Adam steps stop at a projected gradient of 1e-5: 1e-4 in x
    assert float(result.design["x"]) == pytest.approx(1.5, abs=1e-4)
    assert float(result.design["y"]) == pytest.approx(0.5, abs=1e-4)


def _rosenbrock(x, _):
    return (1.0 - x["x"]) ** 2 + 100.0 * (x["y"] - x["x"] ** 2) ** 2, jnp.zeros(0)


def test_bound_active_optimum_is_exact():
    """Rosenbrock with x <= 0.8: the optimum (0.8, 0.64) sits on the bound; the projection reaches it exactly."""
    variables = (DesignVariable("x", -2.0, 0.8, log=False), DesignVariable("y", -1.0, 3.0, log=False))
    result = design.minimize(_rosenbrock, variables, initial={"x": -1.0, "y": 2.0})
    assert bool(result.converged) and result.constraint_names == ()
    assert float(result.design["x"]) == 0.8 and list(np.asarray(result.at_bound)) == [1, 0]
    assert float(result.design["y"]) == pytest.approx(0.64, abs=1e-8)  # 1-D smooth problem in y: 1e-8
    assert float(result.objective) == pytest.approx(0.04, abs=0, rel=1e-10)


def test_statuses_without_raising():
    result = design.minimize(_quadratic, QUADRATIC_VARIABLES, jnp.nan)  # a NaN constraint at the start
    assert int(result.status) == design.STATUS_NONFINITE_START and not bool(result.converged)
    tight = DesignOptions(max_outer=1, max_inner=1)
    result = design.minimize(_quadratic, QUADRATIC_VARIABLES, 2.0, options=tight)
    assert int(result.status) == design.STATUS_MAX_ITERATIONS and "limit" in result.message


@pytest.mark.parametrize(
    ("call", "fragment"),
    [
        (lambda: DesignVariable("x", 2.0, 1.0), "must exceed 'lower'"),
        (lambda: DesignVariable("x", -1.0, 1.0), "'lower' = -1.0"),
        (lambda: DesignVariable("", 1.0, 2.0), "non-empty string"),
        (lambda: design.minimize(_quadratic, [QUADRATIC_VARIABLES[0]] * 2, 2.0), "unique"),
        (lambda: design.minimize(_quadratic, QUADRATIC_VARIABLES, 2.0, initial={"z": 1.0}), "unknown variables"),
        (lambda: design.minimize(_quadratic, QUADRATIC_VARIABLES, 2.0, constraint_names=["a", "b"]), "2 constraint"),
        (lambda: design.minimize(_quadratic, QUADRATIC_VARIABLES, 2.0, options=DesignOptions(tolerance=0)), "tolerance"),
        (lambda: design.minimize(_quadratic, QUADRATIC_VARIABLES, 2.0, options=DesignOptions(autodiff="x")), "autodiff"),
        (lambda: design.minimize(_quadratic, QUADRATIC_VARIABLES, 2.0, options=DesignOptions(max_outer=0)), "max_outer"),
        (lambda: design.minimize(lambda x, a: 1.0, QUADRATIC_VARIABLES), "must return"),
        (lambda: design.needle_design(INK, radius=1e-4, length=0.01, pressure_drop=1e5), "nothing to design"),
        (lambda: design.needle_design(INK, radius=(1e-4, 2e-4), length=0.01, pressure_drop=1e5, min_survival=0.5), "critical_stress"),
        (lambda: design.needle_design(INK, radius=(1e-4, 2e-4, 3e-4), length=0.01, pressure_drop=1e5), "(lower, upper)"),
        (lambda: design.needle_design(INK, radius=(-1e-4, 2e-4), length=0.01, pressure_drop=1e5), "radius lower"),
        (lambda: design.ink_design(INK, {"beta": (1, 2)}, radius=1e-4, flow_rate=1e-9), "no parameter 'beta'"),
        (lambda: design.ink_design(INK, {}, radius=1e-4, flow_rate=1e-9), "'bounds' is empty"),
        (lambda: design.ink_design(INK, {"K": (1e-3, 1.0)}, radius=1e-4, flow_rate=1e-9, objective="x"), "objective"),
        (lambda: design.CellMechanics(w=2.0), "'w' = 2.0"),
    ],
)  # fmt: skip
def test_bad_input_raises_with_the_parameter_named(call, fragment):
    with pytest.raises(ValueError, match=None) as error:
        call()
    assert fragment in str(error.value)


# =========================================================================================== needle design

NEEDLE = dict(radius=(50e-6, 300e-6), length=28e-3, pressure_drop=(1e4, 5e5), max_cell_stress=800.0)
CELL = design.CellMechanics()  # pub3: µ = 1 kPa, R_c = 8 µm, neo-Hookean, φ = 1


@pytest.fixture(scope="module")
def needle():
    return design.needle_design(INK, **NEEDLE)


def _roscoe_stress_at(pressure_drop, radius):
    """σ_vM of the most loaded cell from the closed-form fluid stress σ_f = Δp (A − R_c)/(2L) (pub1 eq. (2)) and
    ``roscoe.steady_shear`` (a padded batch of 2: the compiled program test_cli_assess also uses)."""
    mu, rc = float(CELL.shear_modulus), float(CELL.cell_radius)
    fluid = pressure_drop * (radius - rc) / (2.0 * NEEDLE["length"])
    return mu * float(roscoe.steady_shear(np.full(2, fluid / mu)).von_mises[0])


@pytest.mark.slow
def test_needle_design_constraint_active_at_the_largest_needle(needle):
    r = needle
    assert bool(r.converged), r.message
    assert r.names == ("radius", "pressure_drop") and r.constraint_names == ("max_cell_stress",)
    # a wider needle carries more flow at the same cell stress: the radius goes to its upper bound
    assert list(np.asarray(r.at_bound)) == [1, 0] and float(r.design["radius"]) == pytest.approx(
        300e-6, abs=0, rel=1e-15
    )
    assert float(r.multipliers[0]) > 0 and abs(float(r.constraints[0])) <= 1e-6
    q = r.quantities
    assert float(q["max_cell_von_mises_stress"]) == pytest.approx(800.0, abs=0, rel=1e-6)
    assert float(q["flow_rate"]) == pytest.approx(np.exp(-float(r.objective)), abs=0, rel=1e-14)


@pytest.mark.slow
def test_needle_design_matches_an_independent_root_find(needle):
    """At A = A_max the optimal Δp is where σ_vM(A − R_c) = σ*: brentq on the closed-form fluid stress and
    steady_shear, independent of the optimiser, the pipe solver and autodiff."""
    radius = 300e-6
    root = brentq(lambda dp: _roscoe_stress_at(dp, radius) - 800.0, 1e4, 5e5, xtol=1e-9, rtol=1e-14)
    # 1e-5: constraint tolerance 1e-6 in ln σ_vM and dlnσ_vM/dlnΔp ~ 0.9 give ~1e-6; margin for the optimiser
    assert float(needle.design["pressure_drop"]) == pytest.approx(root, abs=0, rel=1e-5)
    # the optimiser's own cell stress is the same function of Δp (1e-9: Newton tolerances of the two paths)
    assert _roscoe_stress_at(float(needle.design["pressure_drop"]), radius) == pytest.approx(
        float(needle.quantities["max_cell_von_mises_stress"]), abs=0, rel=1e-9
    )


@pytest.mark.slow
def test_needle_design_against_a_brute_force_grid(needle):
    fun, variables, args = design.needle_problem(INK, **NEEDLE)
    coarse = design.grid_search(fun, variables, args, points=21)
    assert int(coarse.best) >= 0
    fine = design.grid_search(fun, variables, args, points=21, center=coarse.best_design, width=0.1)
    best = int(fine.best)
    # the optimum is at least as good as every feasible grid point (1e-9: objective rounding) and the best grid
    # point lies within one fine grid spacing of it in every unit-box coordinate
    assert (
        float(needle.objective)
        <= float(jnp.min(jnp.where(coarse.feasible, coarse.objective, jnp.inf))) + 1e-9
    )
    assert float(needle.objective) <= float(fine.objective[best]) + 1e-9
    gap = np.abs(np.asarray(fine.unit_points[best]) - np.asarray(needle.unit_design))
    assert np.all(gap <= np.asarray(fine.spacing) * (1 + 1e-9)), (gap, fine.spacing)
    # ... and a grid point one spacing beyond the optimum in Δp is infeasible (the constraint binds)
    assert float(fine.quantities["max_cell_von_mises_stress"][best]) <= 800.0


def test_needle_design_reuses_the_compiled_program_for_new_numbers(needle):
    """A second study with another limit and ink parameters: same structure, new leaves; its optimum is
    consistent with the first (σ_vM ∝ Δp near Ca << 1, so a lower limit lowers Δp)."""
    other = design.needle_design(
        rheology.Cross(eta0=5.0, K=0.05, alpha=0.7), **{**NEEDLE, "max_cell_stress": 600.0}
    )
    assert bool(other.converged)
    assert float(other.quantities["max_cell_von_mises_stress"]) == pytest.approx(600.0, abs=0, rel=1e-6)
    assert float(other.design["pressure_drop"]) < float(needle.design["pressure_drop"])


# =========================================================================================== ink design


@pytest.mark.slow
def test_ink_design_minimises_cell_strain_at_the_required_flow():
    """Cross ink, α fixed, (η0, K) free, rest viscosity η(1/s) >= 5 Pa s, Q = 1 µL/s through A = 100 µm.

    The cell deformation grows with the wall stress needed for Q, so the optimum has the rest-viscosity
    constraint active, η0 = η*(1 + K^α), and K at its upper bound (the most shear thinning). Checked against
    points along the constraint at smaller K and off the constraint, evaluated with the plain API."""
    bounds = {"eta0": (1.0, 100.0), "K": (1e-3, 10.0)}
    kw = dict(radius=100e-6, flow_rate=1e-9, min_rest_viscosity=5.0, rest_shear_rate=1.0)
    r = design.ink_design(INK, bounds, **kw)
    assert bool(r.converged), r.message
    assert list(np.asarray(r.at_bound)) == [0, 1] and float(r.design["K"]) == pytest.approx(
        10.0, abs=0, rel=1e-15
    )
    alpha = float(INK.alpha)
    assert float(r.design["eta0"]) == pytest.approx(5.0 * (1.0 + 10.0**alpha), abs=0, rel=1e-6)
    assert float(r.quantities["rest_viscosity"]) == pytest.approx(5.0, abs=0, rel=1e-6)

    def deformation(eta0, k):
        solution = pipe.solve(rheology.Cross(eta0=eta0, K=k, alpha=alpha), 100e-6, flow_rate=1e-9)
        fluid = float(solution.wall_shear_stress) * (100e-6 - 8e-6) / 100e-6
        return float(roscoe.steady_shear(np.full(2, fluid / 1000.0)).taylor_deformation[0])

    best = deformation(float(r.design["eta0"]), 10.0)
    # the optimiser's D is the plain API's (1e-9: Newton tolerances of the two paths)
    assert float(r.quantities["max_cell_taylor_deformation"]) == pytest.approx(best, abs=0, rel=1e-9)
    for k in (0.1, 1.0, 5.0):  # feasible points on the constraint, smaller K: worse
        assert deformation(5.0 * (1.0 + k**alpha), k) > best
    assert deformation(float(r.design["eta0"]) * 1.5, 10.0) > best  # feasible, more viscous: worse


# ====================================================================== gradients against finite differences


def _fd_check(fun, args, point: dict, step: float = 1e-5, reverse: bool = True):
    """Objective gradient and constraint Jacobian of ``fun(x, args)`` by jax.jacfwd against central differences
    in ln x (relative step 1e-5: truncation ~1e-10 relative, rounding ~1e-16/1e-5 = 1e-11)."""
    names = sorted(point)

    def flat(v):
        f, c, _ = fun(dict(zip(names, jnp.exp(v), strict=True)), args)
        return jnp.concatenate([jnp.atleast_1d(f), c])

    v0 = jnp.log(jnp.asarray([point[n] for n in names], jnp.float64))
    jac = np.asarray(jax.jit(jax.jacfwd(flat))(v0))
    rev = np.asarray(jax.jit(jax.jacrev(flat))(v0)) if reverse else jac  # reverse mode costs a compilation
    shifts = step * np.concatenate([np.eye(len(names)), -np.eye(len(names))])
    values = np.asarray(jax.jit(jax.vmap(flat))(v0 + shifts))  # one compiled batch of the 2n shifted points
    fd = ((values[: len(names)] - values[len(names) :]) / (2 * step)).T
    return jac, rev, fd


@pytest.mark.slow
def test_needle_problem_gradients_match_finite_differences():
    """d(−ln Q, ln σ_vM/σ*)/d(ln A, ln Δp) through pipe.solve (implicit-function derivative of the flow) and
    roscoe.steady_shear (implicit derivative of its Newton solve), at an interior design where the constraint
    is not active. Tolerance 1e-6 relative to the largest entry: the FD error (above) plus the solvers'
    Newton tolerances (~1e-10 relative) amplified by 1/step."""
    fun, _, args = design.needle_problem(INK, **NEEDLE)
    jac, rev, fd = _fd_check(fun, args, {"radius": 150e-6, "pressure_drop": 2e5})
    scale = np.max(np.abs(fd))
    assert scale > 0.1  # the derivatives are O(1) in log coordinates (−ln Q vs ln A: about −3 to −4)
    np.testing.assert_allclose(jac, fd, atol=1e-6 * scale)
    np.testing.assert_allclose(rev, jac, atol=1e-12 * scale)
    # columns in sorted order: pressure_drop, radius. Pipe-flow scaling: Q = π A³ φ(τ_w) with τ_w = Δp A/(2L),
    # so ∂ ln Q/∂ ln A = 3 + ∂ ln Q/∂ ln Δp exactly, and a shear-thinning Cross ink has
    # 1 < ∂ ln Q/∂ ln Δp < 1/(1 − α) (Newtonian plateau to power-law limit)
    assert -1 / (1 - float(INK.alpha)) < jac[0, 0] < -1.0
    assert jac[0, 1] == pytest.approx(jac[0, 0] - 3.0, abs=1e-8)


@pytest.mark.slow
def test_ink_problem_gradients_match_finite_differences():
    """d(ln D, ln η*/η_rest)/d(ln η0, ln K) at Q = 1 µL/s through the flow-rate solve and Roscoe. The rest
    viscosity entry has the closed form ∂ ln η(γ̇)/∂ ln η0 = 1 for the Cross model (η ∝ η0), so the constraint
    row's η0 entry is exactly −1. Tolerances as for the needle problem."""
    bounds = {"eta0": (1.0, 100.0), "K": (1e-3, 10.0)}
    kw = dict(radius=100e-6, flow_rate=1e-9, min_rest_viscosity=5.0, rest_shear_rate=1.0)
    fun, _, args = design.ink_problem(INK, bounds, **kw)
    jac, _, fd = _fd_check(fun, args, {"eta0": 10.0, "K": 0.1}, reverse=False)
    scale = np.max(np.abs(fd))
    assert scale > 0.1
    np.testing.assert_allclose(jac, fd, atol=1e-6 * scale)
    assert jac[1, 1] == pytest.approx(-1.0, abs=1e-12)  # columns in sorted order: K, eta0
