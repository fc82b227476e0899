"""Immersed-boundary kernels, interpolation and spreading (jaxprint.ibm) against exact identities."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

from jaxprint import ibm

KERNELS = list(ibm.KERNELS)
SHAPE = (12, 10, 9)


def _random_positions(n, seed=0, margin=0.0):
    rng = np.random.default_rng(seed)
    return jnp.asarray(rng.uniform(margin, 1.0 - margin, (n, 3)) * (np.array(SHAPE) - 1), jnp.float64)


@pytest.mark.slow
@pytest.mark.parametrize("kernel", KERNELS)
def test_partition_of_unity_and_first_moment(kernel):
    # exact identities of all three kernels (Peskin 2002 §6): Σ φ(r − j) = 1, Σ (r − j) φ(r − j) = 0
    r = jnp.linspace(-3.0, 3.0, 2001)
    j = jnp.arange(-6, 7)
    phi = ibm.kernel_weights(r[:, None] - j, kernel)
    np.testing.assert_allclose(phi.sum(axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(((r[:, None] - j) * phi).sum(axis=1), 0.0, atol=1e-14)
    assert float(phi.min()) >= 0.0
    # support: zero beyond half the width
    half = ibm.support_width(kernel) / 2
    assert float(jnp.abs(ibm.kernel_weights(jnp.array([half, half + 0.3]), kernel)).max()) < 1e-15


def test_peskin4_second_moment_condition():
    # Peskin's extra condition Σ φ(r − j)² = 3/8 for every r (what makes the 4-point kernel translation invariant)
    r = jnp.linspace(-1.0, 1.0, 401)
    phi = ibm.kernel_weights(r[:, None] - jnp.arange(-4, 5), "peskin4")
    np.testing.assert_allclose((phi**2).sum(axis=1), 3.0 / 8.0, atol=1e-14)


@pytest.mark.slow
@pytest.mark.parametrize("kernel", KERNELS)
def test_stencil_weights_sum_to_one(kernel):
    index, weight = ibm.stencil(_random_positions(50), SHAPE, kernel)
    assert index.shape == weight.shape == (50, ibm.support_width(kernel) ** 3)
    np.testing.assert_allclose(weight.sum(axis=1), 1.0, atol=1e-14)
    assert int(index.min()) >= 0 and int(index.max()) < np.prod(SHAPE)


@pytest.mark.slow
@pytest.mark.parametrize("kernel", KERNELS)
def test_linear_field_interpolated_exactly(kernel):
    # u = a + B x is reproduced exactly away from the periodic seam (first-moment property)
    x, y, z = np.meshgrid(*(np.arange(n) for n in SHAPE), indexing="ij")
    a = np.array([0.3, -0.1, 0.05])
    b = np.array([[0.01, 0.02, -0.03], [0.0, -0.02, 0.01], [0.04, 0.0, 0.02]])
    field = a[:, None, None, None] + np.einsum("ij,jxyz->ixyz", b, np.stack([x, y, z]))
    positions = _random_positions(40, seed=1, margin=0.25)
    u = ibm.interpolate(jnp.asarray(field), positions, kernel)
    expected = a + positions @ b.T
    np.testing.assert_allclose(u, expected, atol=1e-13)


@pytest.mark.parametrize("kernel", KERNELS)
def test_spreading_conserves_force_and_torque(kernel):
    positions = _random_positions(30, seed=2, margin=0.25)
    forces = jnp.asarray(np.random.default_rng(3).normal(size=(30, 3)))
    density = jax.jit(ibm.spread, static_argnums=(2, 3))(forces, positions, SHAPE, kernel)
    np.testing.assert_allclose(density.reshape(3, -1).sum(axis=1), forces.sum(axis=0), rtol=1e-13, atol=1e-13)
    nodes = np.stack(np.meshgrid(*(np.arange(n) for n in SHAPE), indexing="ij")).reshape(3, -1)
    torque_grid = np.cross(nodes.T, np.asarray(density).reshape(3, -1).T).sum(axis=0)
    torque_vertices = np.cross(np.asarray(positions), np.asarray(forces)).sum(axis=0)
    np.testing.assert_allclose(torque_grid, torque_vertices, atol=1e-11)


@pytest.mark.parametrize("kernel", KERNELS)
def test_spread_is_adjoint_of_interpolate(kernel):
    # <spread(f), u>_grid = <f, interpolate(u)>_vertices: the coupling neither creates nor destroys power
    rng = np.random.default_rng(4)
    positions = _random_positions(20, seed=5)
    forces = jnp.asarray(rng.normal(size=(20, 3)))
    field = jnp.asarray(rng.normal(size=(3, *SHAPE)))
    lhs = jnp.vdot(jax.jit(ibm.spread, static_argnums=(2, 3))(forces, positions, SHAPE, kernel), field)
    rhs = jnp.vdot(forces, jax.jit(ibm.interpolate, static_argnums=2)(field, positions, kernel))
    np.testing.assert_allclose(lhs, rhs, rtol=1e-12)


def test_periodic_wrap():
    # a vertex at the seam spreads onto both ends; total force unchanged
    density = ibm.spread(jnp.array([[1.0, 0.0, 0.0]]), jnp.array([[11.5, 0.0, 0.0]]), SHAPE, "trilinear")
    np.testing.assert_allclose(density[0, 11, 0, 0], 0.5)
    np.testing.assert_allclose(density[0, 0, 0, 0], 0.5)


def test_tracer_follows_couette_flow():
    # a passive tracer in the exact plane Couette field u_x = γ̇ y: x(t) = x0 + γ̇ y0 t (Euler is exact here
    # because u does not change along the path); shape (16, 12, 6), γ̇ = 1e-3 per step
    shape = (16, 12, 6)
    shear = 1e-3
    y = jnp.arange(shape[1], dtype=jnp.float64)
    field = jnp.zeros((3, *shape)).at[0].set(shear * y[None, :, None])
    start = jnp.array([[3.2, 4.7, 2.5], [5.0, 7.25, 1.0]])
    advance = jax.jit(lambda p: jax.lax.fori_loop(0, 400, lambda _, q: ibm.advect(q, field, "roma3"), p))
    end = advance(start)
    expected = start.at[:, 0].add(shear * start[:, 1] * 400)
    np.testing.assert_allclose(end, expected, atol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("kernel", KERNELS)
def test_gradients_are_finite_and_match_finite_differences(kernel):
    field = jnp.asarray(np.random.default_rng(6).normal(size=(3, *SHAPE)))
    positions = _random_positions(5, seed=7, margin=0.2) + 0.013  # away from the trilinear kinks at nodes

    @jax.jit
    def objective(p):
        return jnp.sum(ibm.interpolate(field, p, kernel) ** 2)

    grad = jax.grad(objective)(positions)
    assert bool(jnp.all(jnp.isfinite(grad)))
    if kernel != "trilinear":  # trilinear is only piecewise smooth; FD still fine away from kinks
        check_grads(objective, (positions,), order=1, modes=["rev"], eps=1e-6, atol=1e-6, rtol=1e-6)
    # gradient at exact node positions / support edges (kinks, branch switches) stays finite
    on_nodes = jnp.array([[2.0, 3.0, 4.0], [2.5, 3.5, 1.5]])
    assert bool(jnp.all(jnp.isfinite(jax.grad(objective)(on_nodes))))


def test_bad_kernel_and_field():
    with pytest.raises(ValueError, match="kernel"):
        ibm.support_width("gauss")
    with pytest.raises(ValueError, match="field"):
        ibm.interpolate(jnp.zeros((3, 4, 4)), jnp.zeros((1, 3)))


@pytest.mark.slow
def test_solid_weight():
    solid = np.zeros((10, 10, 10), bool)
    solid[:, 0, :] = True  # a wall layer at y = 0 (half-way wall at y = 0.5)
    p = jnp.array([[5.0, 3.0, 3.0], [5.0, 1.2, 3.0]])
    # peskin4 at y = 3 reaches y = 1..5 (weight at distance 2 is zero): clear; at y = 1.2 it reaches y = 0
    w = ibm.solid_weight(p, jnp.asarray(solid), "peskin4")
    assert float(w[0]) == 0.0
    np.testing.assert_allclose(w[1], ibm.kernel_weights(jnp.asarray(1.2), "peskin4"), rtol=1e-14)
    assert float(ibm.solid_weight(p, jnp.asarray(solid), "trilinear")[1]) == 0.0
