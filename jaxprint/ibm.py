"""Immersed-boundary coupling between Lagrangian cell vertices and the lattice Boltzmann grid.

The thesis couples its tetrahedral cells to the fluid with an immersed-boundary method (thesis §4.1.2;
pub2 §3 after Devendran & Peskin 2012; pub3 L10303–L10312; spec ``lbm_ibm.md`` §3): every tetrahedron vertex is
a Lagrangian point that

1. carries the elastic force ``f = −∂W/∂y`` of the cell model (:mod:`jaxprint.hyperelastic`),
2. spreads it onto the surrounding lattice nodes as a force density, which enters the lattice Boltzmann
   collision through the Guo forcing term (:mod:`jaxprint.lbm`), and
3. moves with the fluid velocity interpolated to its position, including the Guo half-force correction
   ``u = (Σ f_i c_i + F/2)/ρ`` (explicit Euler, ``y ← y + u Δt``; massless, inertia-free vertices).

Interpolation and spreading use the same discrete delta function ``δ_h(x) = φ(x)φ(y)φ(z)`` (the adjoint pair,
so the power ``Σ f·u`` is the same on both sides). Kernels, in lattice units (node spacing 1):

* ``"trilinear"`` — 2-point, ``φ(r) = 1 − |r|`` for ``|r| < 1``: the kernel of the thesis's ESPResSo engine
  (spec §3.2). Support 2×2×2 nodes. Continuous, with a kink at the nodes.
* ``"roma3"`` — 3-point kernel of Roma, Peskin & Berger (J. Comput. Phys. 153, 509, 1999):
  ``φ = (1 + √(1 − 3r²))/3`` for ``|r| ≤ ½`` and ``(5 − 3|r| − √(1 − 3(1 − |r|)²))/6`` for ``½ ≤ |r| ≤ 3/2``.
* ``"peskin4"`` — Peskin's 4-point kernel (Acta Numerica 11, 479, 2002, eq. 6.27):
  ``φ = (3 − 2|r| + √(1 + 4|r| − 4r²))/8`` for ``|r| ≤ 1`` and ``(5 − 2|r| − √(−7 + 12|r| − 4r²))/8`` for
  ``1 ≤ |r| ≤ 2``. Smoother (continuous first derivative), less grid-locked forces, wider support.

All three satisfy the partition of unity ``Σ_j φ(r − j) = 1`` and the first-moment condition
``Σ_j (r − j) φ(r − j) = 0`` for every shift ``r``: spreading conserves the total force and torque, and
interpolation reproduces linear velocity fields exactly (tested in ``tests/test_ibm.py``).

Conventions: lattice node ``(i, j, k)`` sits at position ``(i, j, k)`` in lattice units; vertex positions
are in lattice units too; indices wrap around the grid (periodic). Along a non-periodic direction the cell must
stay at least half a kernel width away from the walls (the solid nodes' velocity is the wall velocity and a force
spread onto them is lost); :func:`solid_weight` reports how much of each vertex's kernel reaches into the
walls, so a scene can stop cleanly.
Everything is pure, ``jit``-able and differentiable with respect to the vertex positions, the forces and the
velocity field.
"""

from __future__ import annotations

from typing import Literal

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

__all__ = [
    "KERNELS",
    "Kernel",
    "kernel_weights",
    "support_width",
    "stencil",
    "interpolate",
    "spread",
    "advect",
    "solid_weight",
]

Kernel = Literal["trilinear", "roma3", "peskin4"]
#: Kernel name -> support width (nodes per direction).
KERNELS: dict[str, int] = {"trilinear": 2, "roma3": 3, "peskin4": 4}


def support_width(kernel: str) -> int:
    """Nodes per direction in the support of ``kernel``."""
    try:
        return KERNELS[kernel]
    except KeyError:
        raise ValueError(f"ibm: parameter 'kernel' = {kernel!r} is not one of {sorted(KERNELS)}") from None


def _sqrt_nonnegative(x):
    # the square roots' arguments are ≥ 0 on their branch; outside it the branch is discarded, so mask
    # the argument (not the result) to keep the discarded branch's gradient finite
    return jnp.sqrt(jnp.where(x > 0, x, 1.0)) * (x > 0)


def kernel_weights(r: jax.Array, kernel: Kernel) -> jax.Array:
    """The 1-D kernel ``φ(r)`` at signed distances ``r`` (lattice units)."""
    a = jnp.abs(r)
    if kernel == "trilinear":
        return jnp.maximum(1.0 - a, 0.0)
    if kernel == "roma3":
        inner = (1.0 + _sqrt_nonnegative(1.0 - 3.0 * a * a)) / 3.0
        outer = (5.0 - 3.0 * a - _sqrt_nonnegative(1.0 - 3.0 * (1.0 - a) ** 2)) / 6.0
        return jnp.where(a <= 0.5, inner, jnp.where(a <= 1.5, outer, 0.0))
    if kernel == "peskin4":
        inner = (3.0 - 2.0 * a + _sqrt_nonnegative(1.0 + 4.0 * a - 4.0 * a * a)) / 8.0
        outer = (5.0 - 2.0 * a - _sqrt_nonnegative(-7.0 + 12.0 * a - 4.0 * a * a)) / 8.0
        return jnp.where(a <= 1.0, inner, jnp.where(a <= 2.0, outer, 0.0))
    raise ValueError(f"ibm: parameter 'kernel' = {kernel!r} is not one of {sorted(KERNELS)}")


def stencil(
    positions: Float[Array, "n 3"], shape: tuple[int, int, int], kernel: Kernel
) -> tuple[Int[Array, "n support"], Float[Array, "n support"]]:
    """Flat node indices and weights of every vertex's kernel support.

    Args:
        positions: ``(n_vertices, 3)`` in lattice units.
        shape: the grid shape ``(nx, ny, nz)`` (static).
        kernel: one of :data:`KERNELS`.

    Returns:
        ``(index, weight)``, both ``(n_vertices, s³)``: flat indices into the ``nx·ny·nz`` nodes (periodic wrap)
        and the weights ``φ(x − i)φ(y − j)φ(z − k)``, which sum to one for each vertex.
    """
    s = support_width(kernel)
    shape = tuple(int(n) for n in shape)
    if len(shape) != 3:
        raise ValueError(f"ibm.stencil: parameter 'shape' = {shape} must have three entries (nx, ny, nz)")
    positions = jnp.asarray(positions)
    base = jnp.ceil(positions - 0.5 * s)  # first node of the support along each axis
    offsets = jnp.arange(s, dtype=positions.dtype)
    nodes = base[:, :, None] + offsets  # (n, 3, s)
    weights_1d = kernel_weights(positions[:, :, None] - nodes, kernel)  # (n, 3, s)
    wx, wy, wz = weights_1d[:, 0], weights_1d[:, 1], weights_1d[:, 2]
    weight = (wx[:, :, None, None] * wy[:, None, :, None] * wz[:, None, None, :]).reshape(len(positions), -1)
    ix, iy, iz = (jnp.mod(nodes[:, d].astype(jnp.int32), shape[d]) for d in range(3))
    index = (ix[:, :, None, None] * shape[1] + iy[:, None, :, None]) * shape[2] + iz[:, None, None, :]
    return jax.lax.stop_gradient(index.reshape(len(positions), -1)), weight


def interpolate(
    field: Float[Array, "components nx ny nz"], positions: Float[Array, "n 3"], kernel: Kernel = "trilinear"
) -> Float[Array, "n components"]:
    """Interpolate a lattice field to the vertices: ``u(y) = Σ_nodes δ_h(y − x) u(x)``.

    Args:
        field: ``(n_components, nx, ny, nz)`` (e.g. the velocity ``(3, nx, ny, nz)``).
        positions: ``(n_vertices, 3)`` in lattice units.

    Returns:
        ``(n_vertices, n_components)``.
    """
    field = jnp.asarray(field)
    if field.ndim != 4:
        raise ValueError(
            f"ibm.interpolate: parameter 'field' has shape {field.shape}; expected (c, nx, ny, nz)"
        )
    index, weight = stencil(positions, field.shape[1:], kernel)
    flat = field.reshape(field.shape[0], -1)
    values = flat[:, index]  # (c, n, s³)
    return jnp.einsum("cns,ns->nc", values, weight.astype(field.dtype))


def spread(
    forces: Float[Array, "n components"],
    positions: Float[Array, "n 3"],
    shape: tuple[int, int, int],
    kernel: Kernel = "trilinear",
) -> Float[Array, "components nx ny nz"]:
    """Spread vertex forces onto the lattice as a force density (lattice units, node volume 1).

    ``F(x) = Σ_vertices δ_h(x − y) f``: the adjoint of :func:`interpolate`. The total force and (for all three
    kernels) the total torque about any point are conserved.

    Args:
        forces: ``(n_vertices, 3)``.
        positions: ``(n_vertices, 3)`` in lattice units.
        shape: ``(nx, ny, nz)`` (static).

    Returns:
        ``(3, nx, ny, nz)`` force density.
    """
    forces = jnp.asarray(forces)
    shape = tuple(int(n) for n in shape)
    index, weight = stencil(positions, shape, kernel)
    contributions = forces.T[:, :, None] * weight.astype(forces.dtype)[None]  # (3, n, s³)
    flat = jnp.zeros((3, int(np.prod(shape))), forces.dtype)
    flat = flat.at[:, index.reshape(-1)].add(contributions.reshape(3, -1))
    return flat.reshape((3, *shape))


def advect(
    positions: Float[Array, "n 3"],
    velocity: Float[Array, "3 nx ny nz"],
    kernel: Kernel = "trilinear",
    dt: float = 1.0,
) -> Float[Array, "n 3"]:
    """One explicit-Euler step of the vertices with the interpolated fluid velocity (spec §3.2):
    ``y ← y + u(y) Δt`` (lattice units; ``velocity`` is ``(3, nx, ny, nz)``, already half-force corrected)."""
    return positions + dt * interpolate(velocity, positions, kernel).astype(positions.dtype)


def solid_weight(
    positions: Float[Array, "n 3"], solid: Bool[Array, "nx ny nz"], kernel: Kernel
) -> Float[Array, " n"]:
    """Per vertex, the kernel weight that falls on non-fluid nodes (0 … 1; ``solid`` is a boolean grid).

    Zero while every vertex's support lies in the fluid. A positive value means the cell touches a wall
    within the kernel width: the interpolated velocity then mixes in the wall nodes' and part of the spread
    force is lost, so a scene reports (or stops at) the first such vertex.
    """
    solid = jnp.asarray(solid)
    index, weight = stencil(positions, solid.shape, kernel)
    return jnp.sum(jnp.where(solid.reshape(-1)[index], weight, 0.0), axis=1)
