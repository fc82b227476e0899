"""Lattice geometries as node-label arrays, built once in NumPy (``docs/lbm.md`` §4).

Every node of the grid carries a label:

=================  =====  =========================================================================
``FLUID``          0      fluid node (collides and streams)
``WALL``           1      no-slip wall, half-way bounce-back
``FREE_SLIP``      2      free-slip wall, half-way specular reflection
``PRESSURE``       3      pressure outlet: anti-bounce-back at a prescribed density, zero-gradient u
``VELOCITY + k``   4 + k  velocity boundary k (moving wall, velocity inlet or outlet): bounce-back
                          with the momentum of the prescribed velocity ``boundary_velocity[k]``
=================  =====  =========================================================================

The wall is half-way between a fluid node and its non-fluid neighbour. Directions without boundary nodes
are periodic (streaming wraps around), so a pipe along z with no end caps is periodic along z. All lengths
are in lattice units (Δx = 1); node k sits at coordinate k.
"""

from __future__ import annotations

import dataclasses
import hashlib
from typing import Literal

import numpy as np

from .._numerics import check_value

__all__ = [
    "FLUID",
    "WALL",
    "FREE_SLIP",
    "PRESSURE",
    "VELOCITY",
    "Geometry",
    "Cylinder",
    "box",
    "channel",
    "couette",
    "pipe",
    "duct",
    "nozzle_exit",
    "contraction",
]

FLUID = 0
WALL = 1
FREE_SLIP = 2
PRESSURE = 3
VELOCITY = 4

Axis = Literal[0, 1, 2]


@dataclasses.dataclass(frozen=True)
class Cylinder:
    """An exact wall surface: the cylinder of ``radius`` around the line through ``centre`` (the two
    cross-section coordinates, in increasing axis order) parallel to ``axis``. Used for interpolated
    bounce-back (``LBMConfig(curved_walls=True)``)."""

    radius: float
    axis: int
    centre: tuple[float, float]

    def link_fraction(self, x: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """Fraction q in (0, 1] of the link x → x + direction at which it crosses the cylinder (NaN if it
        does not cross it within the link). ``x`` is (..., 3), ``direction`` (3,)."""
        others = [a for a in range(3) if a != self.axis]
        px = x[..., others[0]] - self.centre[0]
        py = x[..., others[1]] - self.centre[1]
        dx, dy = float(direction[others[0]]), float(direction[others[1]])
        a = dx * dx + dy * dy
        if a == 0.0:
            return np.full(px.shape, np.nan)
        b = 2.0 * (px * dx + py * dy)
        c = px * px + py * py - self.radius**2
        disc = b * b - 4.0 * a * c
        root = (-b + np.sqrt(np.maximum(disc, 0.0))) / (2.0 * a)
        ok = (disc >= 0) & (c < 0) & (root > 0) & (root <= 1.0 + 1e-12)
        return np.where(ok, np.minimum(root, 1.0), np.nan)


@dataclasses.dataclass(frozen=True, eq=False)
class Geometry:
    """Node labels of a lattice (static, hashable by content).

    Fields:
        labels: integer array of the grid shape (``FLUID``, ``WALL``, ``FREE_SLIP``, ``PRESSURE``,
            ``VELOCITY + k``).
        boundary_names: names of the velocity boundaries k = 0, 1, … (e.g. ``("inlet", "outlet")``);
            ``params.boundary_velocity[k]`` is the velocity of boundary k.
        radius: nominal radius or half-width of the channel in lattice units, where the helper defines one.
        axis: the flow axis, where the helper defines one.
        surface: the exact shape of the ``WALL`` nodes' surface (a ``Cylinder``, or a tuple of them) for
            interpolated bounce-back, or None (staircase walls only).
    """

    labels: np.ndarray
    boundary_names: tuple[str, ...] = ()
    radius: float | None = None
    axis: int | None = None
    surface: Cylinder | tuple[Cylinder, ...] | None = None

    def __post_init__(self):
        labels = np.asarray(self.labels)
        if labels.ndim not in (2, 3) or not np.issubdtype(labels.dtype, np.integer):
            raise ValueError(
                f"Geometry: 'labels' must be a 2-D or 3-D integer array, got shape {labels.shape} of "
                f"dtype {labels.dtype}"
            )
        if np.any(labels < 0) or np.any(labels >= VELOCITY + 64):
            raise ValueError(
                f"Geometry: labels must lie in [0, {VELOCITY + 63}], got {labels.min()}…{labels.max()}"
            )
        labels = labels.astype(np.int8)
        labels.setflags(write=False)
        object.__setattr__(self, "labels", labels)
        n_vel = self.velocity_boundaries
        names = tuple(self.boundary_names)
        if len(names) < n_vel:
            names = names + tuple(f"velocity_{k}" for k in range(len(names), n_vel))
        object.__setattr__(self, "boundary_names", names)
        if not np.any(labels == FLUID):
            raise ValueError("Geometry: no fluid node (label 0)")
        digest = hashlib.sha1(labels.tobytes() + str(labels.shape).encode()).hexdigest()
        object.__setattr__(self, "_digest", digest)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(self.labels.shape)

    @property
    def velocity_boundaries(self) -> int:
        """Number K of velocity boundaries (labels ``VELOCITY`` … ``VELOCITY + K − 1``)."""
        top = int(self.labels.max())
        return max(0, top - VELOCITY + 1)

    @property
    def fluid(self) -> np.ndarray:
        return self.labels == FLUID

    def has(self, label: int) -> bool:
        return bool(np.any(self.labels == label))

    def __hash__(self) -> int:
        return hash((self._digest, self.boundary_names, self.radius, self.axis, self.surface))

    def __eq__(self, other) -> bool:
        return (
            isinstance(other, Geometry)
            and self._digest == other._digest
            and self.boundary_names == other.boundary_names
            and self.radius == other.radius
            and self.axis == other.axis
            and self.surface == other.surface
        )

    def __repr__(self) -> str:
        counts = {
            name: int(np.sum(self.labels == v)) for name, v in _NAMES.items() if np.any(self.labels == v)
        }
        if self.velocity_boundaries:
            counts["velocity"] = int(np.sum(self.labels >= VELOCITY))
        return f"Geometry(shape={self.shape}, nodes={counts}, boundaries={self.boundary_names})"


_NAMES = {"fluid": FLUID, "wall": WALL, "free_slip": FREE_SLIP, "pressure": PRESSURE}


def _check_int(owner: str, name: str, value, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
        raise ValueError(f"{owner}: parameter '{name}' = {value!r} must be an integer >= {low}")
    return int(value)


def _check_axis(owner: str, axis, dim: int = 3) -> int:
    if axis not in range(dim):
        raise ValueError(f"{owner}: parameter 'axis' = {axis!r} must be one of {tuple(range(dim))}")
    return int(axis)


def box(shape: tuple[int, ...]) -> Geometry:
    """A fully periodic box of fluid (no boundaries)."""
    shape = tuple(_check_int("box", "shape", n, 1) for n in shape)
    return Geometry(np.zeros(shape, np.int8))


def _place(shape3, axis, cross):
    """Broadcast a 2-D cross-section label array along ``axis`` of a 3-D grid."""
    return np.moveaxis(np.broadcast_to(cross, (shape3[axis],) + cross.shape), 0, axis).copy()


def channel(
    width: int, length: int = 1, *, normal: Axis = 1, depth: int | None = None, dim: int = 3
) -> Geometry:
    """Plane channel: no-slip walls on the planes normal to ``normal`` enclosing ``width`` fluid layers
    (walls half-way, at 0.5 and width + 0.5), periodic in the other directions. ``length`` is the size of the
    other axes (``depth`` for the third axis in 3-D, default ``length``)."""
    width = _check_int("channel", "width", width, 1)
    length = _check_int("channel", "length", length, 1)
    depth = length if depth is None else _check_int("channel", "depth", depth, 1)
    normal = _check_axis("channel", normal, dim)
    shape = [length] * dim
    if dim == 3:
        others = [a for a in range(3) if a != normal]
        shape[others[1]] = depth
    shape[normal] = width + 2
    labels = np.zeros(shape, np.int8)
    index = [slice(None)] * dim
    for k in (0, width + 1):
        index[normal] = k
        labels[tuple(index)] = WALL
    return Geometry(labels, radius=width / 2.0)


def couette(
    width: int, length: int = 1, *, normal: Axis = 1, depth: int | None = None, dim: int = 3
) -> Geometry:
    """Plane Couette cell: a ``channel`` whose two walls are velocity boundaries ``("bottom", "top")``
    (the wall at the low and at the high index along ``normal``)."""
    geo = channel(width, length, normal=normal, depth=depth, dim=dim)
    labels = np.array(geo.labels)
    index = [slice(None)] * labels.ndim
    index[normal] = 0
    labels[tuple(index)] = VELOCITY
    index[normal] = width + 1
    labels[tuple(index)] = VELOCITY + 1
    return Geometry(labels, ("bottom", "top"), radius=width / 2.0)


def _disc(radius: float, n: int) -> np.ndarray:
    centre = (n - 1) / 2.0
    x = np.arange(n) - centre
    return (x[:, None] ** 2 + x[None, :] ** 2) < radius**2


def _cross_size(radius: float) -> int:
    return 2 * int(np.ceil(radius)) + 2


def pipe(radius: float, length: int = 1, *, axis: Axis = 2, wall=WALL) -> Geometry:
    """Circular pipe of ``radius`` (lattice units) along ``axis``, periodic along the axis.

    The cross-section has n = 2⌈R⌉ + 2 nodes; the centre is at ((n−1)/2, (n−1)/2) and a node is fluid when its
    distance from the centre is below R (staircase wall; along the grid axes the half-way wall sits exactly at
    R for integer R). ``wall`` is the label of the outside (``WALL`` or ``FREE_SLIP``).
    """
    check_value("pipe", "radius", radius, low=1.0)
    length = _check_int("pipe", "length", length, 1)
    axis = _check_axis("pipe", axis)
    n = _cross_size(radius)
    cross = np.where(_disc(radius, n), FLUID, wall).astype(np.int8)
    labels = _place(_shape3(n, length, axis), axis, cross)
    centre = ((n - 1) / 2.0, (n - 1) / 2.0)
    return Geometry(labels, radius=float(radius), axis=axis, surface=Cylinder(float(radius), axis, centre))


def _shape3(n: int, length: int, axis: int) -> tuple[int, int, int]:
    shape = [n, n, n]
    shape[axis] = length
    return tuple(shape)


def duct(width: int, height: int | None = None, length: int = 1, *, axis: Axis = 2) -> Geometry:
    """Rectangular duct of ``width`` × ``height`` fluid nodes (square if ``height`` is None) along ``axis``,
    no-slip walls half-way outside the fluid (so the duct is exactly width × height), periodic along the
    axis. The two cross-section axes are, in increasing order, the ones other than ``axis``."""
    width = _check_int("duct", "width", width, 1)
    height = width if height is None else _check_int("duct", "height", height, 1)
    length = _check_int("duct", "length", length, 1)
    axis = _check_axis("duct", axis)
    cross = np.full((width + 2, height + 2), WALL, np.int8)
    cross[1:-1, 1:-1] = FLUID
    shape = [0, 0, 0]
    others = [a for a in range(3) if a != axis]
    shape[others[0]], shape[others[1]], shape[axis] = width + 2, height + 2, length
    labels = _place(tuple(shape), axis, cross)
    return Geometry(labels, radius=width / 2.0, axis=axis)


def nozzle_exit(
    radius: float,
    nozzle_length: int,
    strand_length: int,
    *,
    axis: Axis = 2,
    outlet: Literal["pressure", "velocity"] = "pressure",
) -> Geometry:
    """The nozzle exit of pub3 (spec §4 row 11): a no-slip nozzle of ``radius`` and ``nozzle_length`` nodes,
    followed by a free strand of the same radius (free-slip surface, no die swell) of ``strand_length``
    nodes, along ``axis``.

    The first layer is the velocity inlet (velocity boundary 0, ``"inlet"``); the last layer is either a
    pressure outlet (``outlet="pressure"``, density ``params.outlet_density``) or a second velocity boundary
    (``outlet="velocity"``, boundary 1, ``"outlet"``; pub3 prescribes the mean velocity at both planes).
    Inlet and outlet nodes outside the radius are walls.
    """
    check_value("nozzle_exit", "radius", radius, low=1.0)
    nozzle_length = _check_int("nozzle_exit", "nozzle_length", nozzle_length, 1)
    strand_length = _check_int("nozzle_exit", "strand_length", strand_length, 1)
    axis = _check_axis("nozzle_exit", axis)
    if outlet not in ("pressure", "velocity"):
        raise ValueError(f"nozzle_exit: parameter 'outlet' = {outlet!r}; valid: 'pressure', 'velocity'")
    n = _cross_size(radius)
    disc = _disc(radius, n)
    total = nozzle_length + strand_length + 2
    sections = np.empty((total, n, n), np.int8)
    sections[0] = np.where(disc, VELOCITY, WALL)
    sections[1 : 1 + nozzle_length] = np.where(disc, FLUID, WALL)
    sections[1 + nozzle_length : total - 1] = np.where(disc, FLUID, FREE_SLIP)
    out_label = PRESSURE if outlet == "pressure" else VELOCITY + 1
    sections[total - 1] = np.where(disc, out_label, FREE_SLIP)
    labels = np.moveaxis(sections, 0, axis).copy()
    names = ("inlet",) if outlet == "pressure" else ("inlet", "outlet")
    centre = ((n - 1) / 2.0, (n - 1) / 2.0)
    return Geometry(
        labels, names, radius=float(radius), axis=axis, surface=Cylinder(float(radius), axis, centre)
    )


def contraction(
    slit_width: int,
    channel_width: int,
    slit_length: int,
    channel_length: int,
    *,
    slit_height: int | None = None,
    axis: Axis = 2,
) -> Geometry:
    """The inlet contraction: a rectangular slit of ``slit_width`` × ``slit_height`` fluid nodes (default
    height = ``channel_width``, i.e. a planar contraction) and ``slit_length`` nodes, followed by a square
    channel of ``channel_width`` × ``channel_width`` and ``channel_length`` nodes, centred on the same axis.

    First layer: velocity inlet (boundary 0, ``"inlet"``) over the slit cross-section; last layer: pressure
    outlet over the channel cross-section; no-slip walls elsewhere.
    """
    slit_width = _check_int("contraction", "slit_width", slit_width, 1)
    channel_width = _check_int("contraction", "channel_width", channel_width, 1)
    slit_length = _check_int("contraction", "slit_length", slit_length, 1)
    channel_length = _check_int("contraction", "channel_length", channel_length, 1)
    slit_height = (
        channel_width if slit_height is None else _check_int("contraction", "slit_height", slit_height, 1)
    )
    axis = _check_axis("contraction", axis)
    if slit_width < channel_width:
        raise ValueError(
            f"contraction: parameter 'slit_width' = {slit_width} must be >= channel_width = {channel_width}"
        )
    if (slit_width - channel_width) % 2 or (
        max(slit_height, channel_width) - min(slit_height, channel_width)
    ) % 2:
        raise ValueError(
            "contraction: the slit and channel sizes must differ by even numbers (centred sections)"
        )
    nx = slit_width + 2
    ny = max(slit_height, channel_width) + 2
    total = slit_length + channel_length + 2

    def section(wx, wy):
        s = np.full((nx, ny), WALL, np.int8)
        x0, y0 = (nx - wx) // 2, (ny - wy) // 2
        s[x0 : x0 + wx, y0 : y0 + wy] = FLUID
        return s

    slit = section(slit_width, slit_height)
    chan = section(channel_width, channel_width)
    sections = np.empty((total, nx, ny), np.int8)
    sections[0] = np.where(slit == FLUID, VELOCITY, WALL)
    sections[1 : 1 + slit_length] = slit
    sections[1 + slit_length : total - 1] = chan
    sections[total - 1] = np.where(chan == FLUID, PRESSURE, WALL)
    labels = np.moveaxis(sections, 0, axis).copy()
    return Geometry(labels, ("inlet",), radius=channel_width / 2.0, axis=axis)
