"""Streaming and link-wise boundary conditions (``docs/lbm.md`` §4).

Streaming is "pull": f_i(x, t+1) = f_i*(x − c_i, t), one ``jnp.roll`` per direction (periodic wrap). A link
(x, i) whose upstream node x − c_i is not fluid is a boundary link; its incoming population is replaced
with ``jnp.where`` and a precomputed boolean mask per direction (and per boundary kind), so the step has no
gathers or scatters. With ī the opposite of i, ρ and u the density and Guo velocity of the fluid node x at
time t, and f* the post-collision populations:

* wall (half-way bounce-back, Ladd 1994):          f_i(x) = f_ī*(x)
* velocity boundary k (moving wall / inlet):       f_i(x) = f_ī*(x) + 2 w_i ρ (c_i·U_k)/c_s²
* pressure outlet (anti-bounce-back, Ginzburg 2008; Krüger et al. 2017 eq. (5.53)), u_w = u(x):
      f_i(x) = −f_ī*(x) + 2 w_i ρ_out [1 + (c_i·u)²/(2c_s⁴) − u²/(2c_s²)]
* curved wall (linear interpolated bounce-back, Bouzidi, Firdaouss & Lallemand, Phys. Fluids 13 (2001)
  3452, eq. (5)), with q the fraction of the link x → x − c_i at which the exact surface lies:
      q < ½:  f_i(x) = 2q f_ī*(x) + (1 − 2q) f_ī*(x + c_i)
      q ≥ ½:  f_i(x) = f_ī*(x)/(2q) + (1 − 1/(2q)) f_i*(x)
  (half-way bounce-back where x + c_i is not fluid); q = ½ is the half-way rule.
* free slip (half-way specular reflection on the staircase): for a link along a face direction, as
  bounce-back; for an edge direction c_i with non-zero components a, b, if only the face neighbour
  x − c_ia e_a is non-fluid (and free-slip) the wall normal is e_a and f_i(x) = f_j*(x − c_ib e_b) with
  c_j = c_i − 2c_ia e_a (the mirror image arriving from the tangential neighbour); symmetrically for b;
  bounce-back if both or neither face neighbours are non-fluid (concave or convex corner) or where a
  free-slip surface meets a no-slip wall. Each outgoing population is claimed by exactly one incoming link,
  so the rule conserves mass (tested), and on a free-slip surface it never transfers momentum along the
  wall (plug flow in the free strand).

Non-fluid nodes are reset to the rest state f_i = w_i after streaming, so they stay finite (and so do
gradients through them).
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from .geometry import FLUID, FREE_SLIP, PRESSURE, VELOCITY, WALL
from .lattice import CS2, Lattice, c_dot

__all__ = ["LinkTables", "link_tables", "stream"]


@dataclasses.dataclass(frozen=True, eq=False)
class LinkTables:
    """Precomputed boundary masks (NumPy booleans of the grid shape), only the non-empty ones.

    Fields:
        bounce: {i: mask} plain bounce-back links (walls, free-slip face links and corners).
        velocity: {(i, k): mask} links from velocity boundary k.
        pressure: {i: mask} links from the pressure outlet.
        specular: {i: [(j, shift, mask), ...]} free-slip reflections from f_j* rolled by ``shift``.
        interpolated: {i: (near_mask, near_weight, far_mask, far_weight)} curved-wall links with q < ½
            (weight 2q) and q >= ½ (weight 1/(2q)).
        solid: mask of the non-fluid nodes, or None when every node is fluid.
    """

    bounce: dict
    velocity: dict
    pressure: dict
    specular: dict
    interpolated: dict
    solid: np.ndarray | None


def _shifted(labels: np.ndarray, shift) -> np.ndarray:
    """labels(x − shift) with periodic wrap (``np.roll`` by +shift)."""
    axes = tuple(a for a, s in enumerate(shift) if s != 0)
    if not axes:
        return labels
    return np.roll(labels, tuple(int(shift[a]) for a in axes), axis=axes)


def link_tables(lat: Lattice, labels: np.ndarray, surface=None) -> LinkTables:
    """Boundary masks of every direction; with a ``surface`` (a ``Cylinder`` or a tuple of them, whose union
    is the wall), ``WALL`` links get interpolated bounce-back with their exact wall fractions."""
    fluid = labels == FLUID
    bounce, velocity, pressure, specular, interpolated = {}, {}, {}, {}, {}
    coords = None
    if surface is not None:
        coords = np.stack(np.meshgrid(*[np.arange(n) for n in labels.shape], indexing="ij"), axis=-1).astype(
            float
        )
    n_vel = max(0, int(labels.max()) - VELOCITY + 1)
    for i in range(1, lat.q):
        ci = lat.c[i]
        upstream = _shifted(labels, ci)
        link = fluid & (upstream != FLUID)
        if not np.any(link):
            continue
        plain = link & (upstream != PRESSURE) & (upstream < VELOCITY) & (upstream != FREE_SLIP)
        free = link & (upstream == FREE_SLIP)
        nonzero = [a for a in range(lat.dim) if ci[a] != 0]
        if len(nonzero) == 2 and np.any(free):
            a, b = nonzero
            face, face_free = {}, {}
            for axis in (a, b):
                shift = np.zeros(lat.dim, int)
                shift[axis] = ci[axis]
                face_label = _shifted(labels, shift)
                face[axis] = face_label != FLUID
                face_free[axis] = face_label == FREE_SLIP
            entries = []
            reflected = np.zeros_like(free)
            for axis, other in ((a, b), (b, a)):
                # specular only if the face node is free-slip too: the rule is then symmetric in the two
                # wall nodes a reflected population passes, so every outgoing population has one claimant
                mask = free & face[axis] & ~face[other] & face_free[axis]
                if np.any(mask):
                    mirrored = ci.copy()
                    mirrored[axis] = -mirrored[axis]
                    j = int(np.flatnonzero(np.all(lat.c == mirrored, axis=1))[0])
                    shift = np.zeros(lat.dim, int)
                    shift[other] = ci[other]
                    entries.append((j, tuple(int(s) for s in shift), mask))
                    reflected |= mask
            plain = plain | (free & ~reflected)
            if entries:
                specular[i] = entries
        else:
            plain = plain | free
        if coords is not None:
            walls = plain & (upstream == WALL)
            if np.any(walls):
                surfaces = surface if isinstance(surface, tuple) else (surface,)
                q = np.full(labels.shape, np.nan)
                for piece in surfaces:
                    q = np.fmin(q, piece.link_fraction(coords, -ci))
                q = np.where(np.isnan(q), 0.5, q)
                downstream_fluid = _shifted(fluid, -ci)
                near = walls & (q < 0.5) & downstream_fluid
                far = walls & (q > 0.5)
                if np.any(near) or np.any(far):
                    interpolated[i] = (near, np.where(near, 2.0 * q, 0.0), far, np.where(far, 0.5 / q, 0.0))
                    plain = plain & ~near & ~far
        if np.any(plain):
            bounce[i] = plain
        for k in range(n_vel):
            mask = link & (upstream == VELOCITY + k)
            if np.any(mask):
                velocity[(i, k)] = mask
        mask = link & (upstream == PRESSURE)
        if np.any(mask):
            pressure[i] = mask
    solid = None if np.all(fluid) else ~fluid
    return LinkTables(bounce, velocity, pressure, specular, interpolated, solid)


def _roll(x, shift):
    axes = tuple(a for a, s in enumerate(shift) if s != 0)
    if not axes:
        return x
    return jnp.roll(x, tuple(int(shift[a]) for a in axes), axis=axes)


def stream(lat: Lattice, tables: LinkTables | None, post, rho, u, boundary_velocity, outlet_density):
    """Streamed populations (Q, ...) from the post-collision list ``post`` with all boundary links applied.

    ``boundary_velocity`` is a (K, D) array (or None without velocity boundaries), ``outlet_density`` a
    scalar (or None without a pressure outlet).
    """
    out = []
    usq = None
    for i in range(lat.q):
        val = _roll(post[i], lat.c[i])
        if tables is not None and i > 0:
            ib = int(lat.opposite[i])
            wi = float(lat.w[i])
            mask = tables.bounce.get(i)
            if mask is not None:
                val = jnp.where(mask, post[ib], val)
            for (d, k), mask in tables.velocity.items():
                if d != i:
                    continue
                uk = [boundary_velocity[k, a] for a in range(lat.dim)]
                coefficient = (2.0 * wi / CS2) * c_dot(lat, i, uk)
                val = jnp.where(mask, post[ib] + coefficient * rho, val)
            mask = tables.pressure.get(i)
            if mask is not None:
                if usq is None:
                    usq = u[0] * u[0]
                    for a in range(1, lat.dim):
                        usq = usq + u[a] * u[a]
                cu = c_dot(lat, i, u)
                anti = 2.0 * wi * outlet_density * (1.0 + cu * cu * (0.5 / (CS2 * CS2)) - usq * (0.5 / CS2))
                val = jnp.where(mask, anti - post[ib], val)
            for j, shift, mask in tables.specular.get(i, ()):
                val = jnp.where(mask, _roll(post[j], shift), val)
            entry = tables.interpolated.get(i)
            if entry is not None:
                near, near_weight, far, far_weight = entry
                if np.any(near):
                    a = jnp.asarray(near_weight, val.dtype)
                    beyond = _roll(post[ib], -lat.c[i])
                    val = jnp.where(near, a * post[ib] + (1.0 - a) * beyond, val)
                if np.any(far):
                    b = jnp.asarray(far_weight, val.dtype)
                    val = jnp.where(far, b * post[ib] + (1.0 - b) * post[i], val)
        if tables is not None and tables.solid is not None:
            val = jnp.where(tables.solid, jnp.asarray(float(lat.w[i]), val.dtype), val)
        out.append(val)
    return jnp.stack(out)
