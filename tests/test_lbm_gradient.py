"""Gradients through lattice Boltzmann runs (``jaxprint._lbm.adjoint``): checkpointed reverse mode against
central finite differences in float64, forward values equal to ``lbm.run``, and memory that stays bounded."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxprint import lbm
from jaxprint._lbm import adjoint as adj
from jaxprint.rheology import Cross

# A body-force-driven plane channel (D2Q9: the checkpointing is lattice-agnostic and the 2-D step compiles
# several times faster than D3Q19, which keeps this file inside its time budget). 8 fluid layers between
# half-way bounce-back walls, periodic along x; flow along x.
GEOMETRY = lbm.channel(8, 4, normal=1, dim=2)
N_STEPS = 60
BLOCK = 8  # 7 checkpointed blocks of 8 steps and a remainder block of 4: both code paths

# Strongly shear-thinning Cross ink in lattice units: with G = 3e-4 the local τ spans about 0.8 … 1.4 after 60
# steps, inside [τ_min, τ_max] = [0.51, 10], so the objective is smooth (no clipping kinks) for the finite
# differences.
X0 = np.array([3e-4, 0.3, 300.0, 0.7])  # body force G, eta0, K, alpha
NAMES = ("body_force", "eta0", "K", "alpha")


def _params(x):
    ink = Cross(eta0=x[1], K=x[2], alpha=x[3], eta_inf=0.01)
    return lbm.LBMParams(ink=ink, body_force=jnp.stack([x[0], jnp.zeros_like(x[0])]))


@pytest.fixture(scope="module")
def setup():
    # one Newton iteration of the implicit shear rate (default 4) and BGK: the gradient is checked against
    # differences of the same discrete map, whatever the iteration count or collision, and the smaller graph
    # compiles about 2x faster (this file's time budget)
    config = lbm.LBMConfig(
        GEOMETRY,
        lattice="D2Q9",
        collision="bgk",
        newtonian=False,
        body_force=True,
        dtype="float64",
        shear_rate_iterations=1,
    )
    return config, lbm.initial_state(config)


def _objective(config, f0, runner):
    def objective(x):
        params = _params(x)
        f, info = runner(config, f0, params, N_STEPS)
        return adj.mean_velocity(config, f, params, 0), (f, info)

    return objective


@pytest.fixture(scope="module")
def gradient(setup):
    config, f0 = setup
    run = lambda *a: adj.differentiable_run(*a, block_size=BLOCK)  # noqa: E731
    grad = jax.jit(jax.value_and_grad(_objective(config, f0, run), has_aux=True))
    (value, (f, info)), g = grad(jnp.asarray(X0))
    return value, f, info, g


@pytest.mark.slow
def test_gradient_matches_central_differences(setup, gradient):
    config, f0 = setup
    value, _, info, g = gradient
    # the finite differences go through plain lbm.run (compiled once; the parameters are array leaves)
    forward = _objective(config, f0, lbm.run)
    assert float(info.clipped_fraction) == 0.0  # smooth objective: no node at the τ bounds
    assert 1e-4 < float(value) < 1e-2
    for k, name in enumerate(NAMES):
        # central differences, relative step 1e-4: truncation O(h²) ~ 1e-8 relative, round-off ~ 1e-16/1e-4
        # = 1e-12 relative in float64; 1e-6 leaves a wide margin and still catches any wrong term
        h = 1e-4 * X0[k]
        up, down = X0.copy(), X0.copy()
        up[k] += h
        down[k] -= h
        fd = (float(forward(jnp.asarray(up))[0]) - float(forward(jnp.asarray(down))[0])) / (2 * h)
        assert abs(float(g[k]) - fd) <= 1e-6 * abs(fd), (name, float(g[k]), fd)
        # every parameter matters: a relative change of x_k changes the objective by > 1e-3 of that change
        assert abs(fd * X0[k]) > 1e-3 * abs(float(value)), (name, fd)


@pytest.mark.slow
def test_forward_equals_lbm_run(setup, gradient):
    config, f0 = setup
    _, f, info, _ = gradient
    ref, ref_info = lbm.run(config, f0, _params(jnp.asarray(X0)), N_STEPS)
    # the same step function in the same order: identical populations and diagnostics (bitwise)
    np.testing.assert_array_equal(np.asarray(f), np.asarray(ref))
    for a, b in zip(info, ref_info, strict=True):
        assert float(a) == float(b)


def _temp_bytes(config, f0, runner, num_steps):
    def objective(g):
        params = lbm.LBMParams(relaxation_time=0.8, body_force=jnp.stack([g, jnp.zeros_like(g)]))
        f, _ = runner(config, f0, params, num_steps)
        return adj.mean_velocity(config, f, params, 0)

    compiled = jax.jit(jax.grad(objective)).lower(jnp.asarray(1e-5)).compile()
    stats = compiled.memory_analysis()
    if stats is None:  # pragma: no cover - backends without memory statistics
        pytest.skip("this backend reports no compiled memory statistics")
    return stats.temp_size_in_bytes


@pytest.mark.slow
def test_memory_is_bounded_by_checkpointing():
    config = lbm.LBMConfig(
        GEOMETRY, lattice="D2Q9", collision="bgk", body_force=True, dtype="float64", diagnostics=False
    )
    f0 = lbm.initial_state(config)
    state = f0.nbytes
    n, block = 240, 16
    plain = _temp_bytes(config, f0, lbm.run, n)
    remat = _temp_bytes(config, f0, lambda *a: adj.differentiable_run(*a, block_size=block), n)
    # plain reverse mode keeps at least one state per step (measured: ~3.3 states per step); two-level
    # checkpointing keeps the N/B block starts and the B states of the block being differentiated, plus the
    # intermediates of one step (measured ~5 states): bound N/B + B + 10
    assert plain >= n * state, (plain, n * state)
    assert remat <= (n // block + block + 10) * state, (remat, state)
    assert remat * 8 < plain


def test_block_size_defaults_and_errors(setup):
    config, f0 = setup
    assert adj.default_block_size(1) == 1
    assert adj.default_block_size(240) == 16
    assert adj.default_block_size(10_000) == 100
    params = _params(jnp.asarray(X0))
    for bad in (0, -3, 2.5, True):
        with pytest.raises(ValueError, match="num_steps"):
            adj.differentiable_run(config, f0, params, bad)
        with pytest.raises(ValueError, match="block_size"):
            adj.differentiable_run(config, f0, params, 10, block_size=bad)
    with pytest.raises(ValueError, match="axis"):
        adj.mean_velocity(config, f0, params, 2)
    with pytest.raises(ValueError, match="config"):
        adj.differentiable_run("D2Q9", f0, params, 10)


def test_flow_rate_of_a_uniform_flow(setup):
    config, _ = setup
    # oracle: an equilibrium at uniform velocity U (no force) has Q = U × (fluid nodes per plane) exactly
    u = jnp.asarray([0.01, 0.0])
    f = lbm.initial_state(config, velocity=u)
    params = lbm.LBMParams(ink=Cross(eta0=0.3, K=300.0, alpha=0.7), body_force=jnp.zeros(2))
    q = adj.flow_rate(config, f, params, 0)
    # the body force (zero here) enters through the Guo half-force velocity; 1e-15: float64 round-off of a sum
    # of 8 velocities, each rounded once
    np.testing.assert_allclose(float(q), 0.01 * 8, rtol=1e-14)
    np.testing.assert_allclose(float(adj.mean_velocity(config, f, params, 0)), 0.01, rtol=1e-14)
