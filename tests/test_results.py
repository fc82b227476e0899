"""One result vocabulary under jit and vmap (issue 13): every solver's solution carries ``result``.

For each model: (a) valid traced inputs give ``RESULTS.successful``; (b) a traced invalid parameter gives
``RESULTS.invalid_parameter`` (never a plausible number marked converged: the issue measured Q 39 % off for a
traced Cross α = 1.5 and D ≈ 0.124 for a traced Ca = −0.1 or w = 1.5, both "converged"); (c) ``throw=True``
raises under ``jit``; (d) in a vmapped batch with one bad point the good points stay successful and equal the
concrete solve. One jitted, vmapped program per model (module-scoped), so the file compiles little.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxprint import pipe, roscoe
from jaxprint.results import RESULTS, fail_if, invalid_if, message
from jaxprint.rheology import CarreauYasuda, Cross, Newtonian, PowerLaw, Tabulated

RADIUS = 1e-4  # [m]
GRADIENT = -1e6  # [Pa/m]
SUCCESSFUL = int(RESULTS.successful._value)
INVALID = int(RESULTS.invalid_parameter._value)
_RATES = np.array([0.1, 1.0, 10.0, 100.0, 1e3])


def _codes(result) -> list[int]:
    return [int(v) for v in np.asarray(result._value).reshape(-1)]


def _code(item) -> int:
    return int(item._value)


# Each ink: (constructor from a parameter vector, [valid, invalid, valid] parameter vectors); the invalid one
# lies outside the range its constructor checks for concrete values.
INKS = {
    "newtonian": (lambda p: Newtonian(p[0]), [[1.0], [-1.0], [0.3]]),
    "power-law": (lambda p: PowerLaw(p[0], p[1]), [[1.0, 0.5], [1.0, -0.5], [2.0, 0.8]]),
    "cross": (
        lambda p: Cross(p[0], p[1], p[2]),
        [[1.0, 0.1, 0.7], [1.0, 0.1, 1.5], [2.0, 0.05, 0.5]],  # α = 1.5: the case
    ),
    "cross-eta-inf": (
        lambda p: Cross(p[0], p[1], p[2], p[3]),
        [[1.0, 0.1, 0.7, 0.01], [1.0, 0.1, 0.7, 2.0], [1.0, 0.1, 0.7, 0.1]],  # η∞ >= η0 is invalid
    ),
    "carreau-yasuda": (
        lambda p: CarreauYasuda(p[0], p[1], p[2], p[3], p[4]),
        # a2 = 1.5 with η∞ = 0: a non-monotone flow curve (the constructor's _check_cy_monotone rejects it)
        [[1.0, 0.0, 0.1, 2.0, 0.6], [1.0, 0.0, 0.1, 2.0, 1.5], [5.0, 0.01, 0.2, 1.0, 0.8]],
    ),
    "tabulated": (
        lambda p: Tabulated(_RATES, p),
        # the bad row has a falling flow curve σ = η γ̇ (0.09·10 < 1·0.95)
        [[1.0, 0.9, 0.5, 0.2, 0.1], [1.0, 0.95, 0.09, 0.05, 0.01], [2.0, 1.5, 0.8, 0.3, 0.1]],
    ),
}


@pytest.fixture(scope="module", params=list(INKS))
def ink_case(request):
    make, rows = INKS[request.param]
    params = jnp.asarray(rows)

    @jax.jit
    @jax.vmap
    def batch(p):
        return pipe.solve(make(p), RADIUS, pressure_gradient=GRADIENT, throw=False)

    return request.param, make, params, batch(params)


@pytest.mark.slow
def test_pipe_batch_marks_only_the_bad_ink(ink_case):
    name, make, params, solution = ink_case
    assert _codes(solution.result) == [SUCCESSFUL, INVALID, SUCCESSFUL], name
    np.testing.assert_array_equal(np.asarray(solution.converged), [True, False, True])
    for i in (0, 2):  # the good points equal the concrete (unbatched, untraced) solve
        concrete = pipe.solve(make(np.asarray(params[i])), RADIUS, pressure_gradient=GRADIENT)
        assert bool(concrete.converged)
        np.testing.assert_allclose(float(solution.flow_rate[i]), float(concrete.flow_rate), rtol=1e-12)
        np.testing.assert_allclose(float(solution.u_max[i]), float(concrete.u_max), rtol=1e-12)


@pytest.mark.slow
def test_pipe_throw_under_jit_raises_for_a_traced_bad_parameter(ink_case):
    name, make, params, _ = ink_case
    flow = jax.jit(lambda p: pipe.solve(make(p), RADIUS, pressure_gradient=GRADIENT, throw=True).flow_rate)
    assert np.isfinite(float(flow(params[0])))
    with pytest.raises(Exception, match="outside its valid range"):
        jax.block_until_ready(flow(params[1]))


def test_ink_valid_is_the_constructor_range():
    # the traced predicate next to each ink agrees with the concrete constructor checks
    for name, (make, rows) in INKS.items():
        assert bool(make(np.asarray(rows[0], float)).valid()), name
        with pytest.raises(ValueError):
            make(np.asarray(rows[1], float))
        assert not bool(jax.jit(lambda p, make=make: make(p).valid())(jnp.asarray(rows[1]))), name
    # boundaries: α in [0, 1], η∞ = 0 allowed, a2 > 1 allowed with an η∞ that keeps σ(γ̇) increasing
    assert bool(Cross(1.0, 0.1, 1.0).valid()) and bool(Cross(1.0, 0.1, 0.0).valid())
    assert bool(CarreauYasuda(1.0, 0.5, 1.0, 2.0, 1.2).valid())
    # the predicate has the parameters' broadcast shape
    assert CarreauYasuda(1.0, 0.0, 0.1, 2.0, 0.6).valid().shape == ()
    assert Cross(jnp.array([1.0, 2.0]), 0.1, jnp.array([0.5, 0.7])).valid().shape == (2,)


def test_pipe_traced_radius_and_drive_signs():
    @jax.jit
    @jax.vmap
    def batch(radius, q):
        return pipe.solve(Cross(1.0, 0.1, 0.7), radius, flow_rate=q, throw=False)

    solution = batch(jnp.array([RADIUS, -RADIUS, RADIUS, RADIUS]), jnp.array([1e-10, 1e-10, -1e-10, 0.0]))
    assert _codes(solution.result) == [SUCCESSFUL, INVALID, INVALID, INVALID]
    concrete = pipe.solve(Cross(1.0, 0.1, 0.7), RADIUS, flow_rate=1e-10)
    np.testing.assert_allclose(
        float(solution.pressure_gradient[0]), float(concrete.pressure_gradient), rtol=1e-12
    )


def test_pipe_stress_limit_is_its_own_reason():
    # Cross α = 1, η∞ = 0 saturates at σ = η0/K = 10 Pa; σ_w = 50 Pa: no steady flow
    solve = jax.jit(lambda a: pipe.solve(Cross(1.0, 0.1, a), RADIUS, pressure_gradient=GRADIENT, throw=False))
    solution = solve(1.0)
    assert _code(solution.result) == _code(RESULTS.stress_limit)
    assert "stress limit" in message(solution.result)


# ================================================================================================ Roscoe

#: (Ca, w, φ) rows: valid, Ca < 0, w > 1 (the issue's cases), valid, φ < 0
SHEAR_ROWS = np.array([[0.1, 1.0, 1.0], [-0.1, 1.0, 1.0], [0.1, 1.5, 1.0], [0.3, 0.5, 1.0], [0.1, 1.0, -1.0]])


@pytest.fixture(scope="module")
def shear_batch():
    @jax.jit
    @jax.vmap
    def batch(row):
        return roscoe.steady_shear(row[0], row[1], row[2], throw=False)

    return batch(jnp.asarray(SHEAR_ROWS))


@pytest.mark.slow
def test_steady_shear_batch(shear_batch):
    state = shear_batch
    assert _codes(state.result) == [SUCCESSFUL, INVALID, INVALID, SUCCESSFUL, INVALID]
    good = np.array([0, 3])
    bad = np.array([1, 2, 4])
    assert np.all(np.isnan(np.asarray(state.taylor_deformation)[bad]))  # not D ≈ 0.124 "converged"
    np.testing.assert_array_equal(np.asarray(state.status)[bad], roscoe.STATUS_INVALID_PARAMETER)
    concrete = roscoe.steady_shear(SHEAR_ROWS[good, 0], SHEAR_ROWS[good, 1], SHEAR_ROWS[good, 2])
    np.testing.assert_allclose(
        np.asarray(state.stretches)[good], np.asarray(concrete.stretches), rtol=1e-12, atol=0
    )
    np.testing.assert_allclose(
        np.asarray(state.inclination)[good], np.asarray(concrete.inclination), rtol=1e-12, atol=0
    )


@pytest.mark.slow
def test_steady_shear_throw_under_jit():
    deformation = jax.jit(lambda ca: roscoe.steady_shear(ca, 1.0, 1.0).taylor_deformation)
    with pytest.raises(Exception, match="outside its valid range"):
        jax.block_until_ready(deformation(-0.1))


@pytest.mark.slow
def test_steady_shear_curve_traced_inputs():
    family = roscoe.shape_family(1.0, 5.0)

    @jax.jit
    def curve(ca, phi):
        return roscoe.steady_shear_curve(ca, viscosity_ratio=phi, family=family, throw=False)

    ca = jnp.array([0.1, -0.1, 0.3, 0.2])
    state = curve(ca, jnp.array([1.0, 1.0, 1.0, -2.0]))
    assert _codes(state.result) == [SUCCESSFUL, INVALID, SUCCESSFUL, INVALID]
    concrete = roscoe.steady_shear(jnp.array([0.1, 0.3]))
    np.testing.assert_allclose(
        np.asarray(state.stretches)[np.array([0, 2])], np.asarray(concrete.stretches), rtol=1e-10
    )


#: (σ̄/µ, w) rows: valid, σ̄/µ < 0, w > 1, beyond the compressive limit 0.4962 (w = 1), valid
ELONGATION_ROWS = np.array([[0.1, 1.0], [-0.1, 1.0], [0.1, 1.5], [0.6, 1.0], [0.3, 0.5]])


@pytest.mark.slow
def test_steady_elongation_batch_and_throw():
    @jax.jit
    @jax.vmap
    def batch(row):
        return roscoe.steady_elongation(row[0], row[1], throw=False)

    state = batch(jnp.asarray(ELONGATION_ROWS))
    assert _codes(state.result) == [SUCCESSFUL, INVALID, INVALID, _code(RESULTS.no_steady_state), SUCCESSFUL]
    np.testing.assert_array_equal(np.asarray(state.status), [0, 3, 3, 1, 0])
    good = np.array([0, 4])
    concrete = roscoe.steady_elongation(ELONGATION_ROWS[good, 0], ELONGATION_ROWS[good, 1])
    np.testing.assert_allclose(
        np.asarray(state.stretches)[good], np.asarray(concrete.stretches), rtol=1e-12, atol=0
    )
    stretch = jax.jit(lambda r: roscoe.steady_elongation(r, 1.0).stretches)
    with pytest.raises(Exception, match="outside its valid range"):
        jax.block_until_ready(stretch(-0.1))


# ================================================================================================ helpers


def test_helpers_take_arrays():
    # equinox's RESULTS.where takes a scalar predicate only; invalid_if/fail_if take any shape
    base = jax.tree_util.tree_map(lambda v: jnp.broadcast_to(v, (3,)), RESULTS.successful)
    result = invalid_if(base, jnp.array([False, True, False]))
    result = fail_if(result, jnp.array([True, True, False]), RESULTS.nonfinite)  # the first reason wins
    assert _codes(result) == [_code(RESULTS.nonfinite), INVALID, SUCCESSFUL]
    assert message(RESULTS.successful) == "successful"


@pytest.mark.slow
def test_float32_failures_blame_the_precision():
    """In float32 (x64 off, a fresh process) a Roscoe state that float64 finds (Ca = 0.1, w = 0) fails; the
    message must name float32 precision, not a fold of the branch."""
    import subprocess
    import sys

    code = (
        "import warnings; warnings.simplefilter('ignore')\n"
        "from jaxprint import roscoe\n"
        "try:\n"
        "    s = roscoe.steady_shear(0.1, w=0.0)\n"
        "    print('CONVERGED' if bool(s.converged) else 'NOT')\n"
        "except ValueError as e:\n"
        "    print('ERROR', e)\n"
    )
    env = {k: v for k, v in __import__("os").environ.items() if k != "JAX_ENABLE_X64"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=env)
    assert out.returncode == 0, out.stderr
    text = out.stdout
    if text.startswith("ERROR"):
        assert "float32" in text and "fold" not in text, text
    else:  # float32 happened to converge on this machine: then nothing is mis-blamed
        assert text.startswith("CONVERGED"), text


def test_nozzle_results_under_jit_with_a_traced_modulus():
    """roscoe.nozzle_shear_profile / exit_elongation under jit: a valid µ is successful and equals the eager
    call; a traced µ <= 0 gives invalid_parameter (never a plausible stress marked converged)."""
    solution = pipe.solve(Newtonian(eta=1.0), 100e-6, pressure_gradient=-1e6)
    r = jnp.linspace(10e-6, 90e-6, 3)

    @jax.jit
    def both(mu):
        profile = roscoe.nozzle_shear_profile(solution, r, mu, 1.0, 1.0, cell_radius=8e-6, throw=False)
        exit_ = roscoe.exit_elongation(solution, mu, 1.0, throw=False)
        return profile, exit_

    profile, exit_ = both(jnp.asarray(1e3))
    assert bool(jnp.all(profile.result == RESULTS.successful)) and bool(exit_.result == RESULTS.successful)
    eager = roscoe.nozzle_shear_profile(solution, r, 1e3, 1.0, 1.0, cell_radius=8e-6)
    np.testing.assert_allclose(profile.von_mises_stress, eager.von_mises_stress, rtol=1e-12)
    bad_profile, bad_exit = both(jnp.asarray(-1e3))
    assert bool(jnp.all(bad_profile.result == RESULTS.invalid_parameter))
    assert bool(bad_exit.result == RESULTS.invalid_parameter)
    assert not bool(jnp.any(bad_profile.converged))
