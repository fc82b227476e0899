"""Tetrahedral meshes of cells: generation (gmsh), input/output (meshio), reference geometry and quality.

A :class:`TetMesh` is the reference (undeformed) configuration of a cell: vertex positions, linear
tetrahedra and a region tag per tetrahedron (0 = body/cytoplasm/shell, 1 = inclusion/nucleus). Meshes are
made with gmsh's OpenCASCADE kernel at a uniform target element size ``h`` (``Mesh.MeshSizeMin =
Mesh.MeshSizeMax = h``), by default with the Frontal-Delaunay 2D (``Mesh.Algorithm = 6``) and Delaunay 3D
(``Mesh.Algorithm3D = 1``) algorithms, the pair pub2 SI S-2.4 found most uniform (spec §7.1). With gmsh 4.15.2
the unit sphere gives 661 vertices / 2694 tetrahedra at h = 0.2 and 1343 / 6039 at h = 0.15 (spec §4.5).

Small default meshes are cached as ``.npz`` files in ``jaxprint/data`` (:func:`default_sphere`,
:func:`default_sphere_with_inclusion`), so that tests and examples do not depend on gmsh or its speed.

:func:`reference_geometry` precomputes, once, everything the hyperelastic force routine needs (inverse shape
matrices ``Dm⁻¹``, reference volumes ``V0 = det(Dm)/6``, surface vertices and outward surface triangles;
spec §2.1). Everything is scale-free; in SI use lengths are metres.
"""

from __future__ import annotations

import contextlib
import functools
import math
import time
from importlib import resources
from pathlib import Path
from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._numerics import check_value, float_dtype, warn_if_float32

__all__ = [
    "TetMesh",
    "ReferenceGeometry",
    "from_arrays",
    "MeshQuality",
    "sphere",
    "ellipsoid",
    "sphere_with_inclusion",
    "default_sphere",
    "default_sphere_with_inclusion",
    "scaled",
    "read",
    "write",
    "reference_geometry",
    "quality",
    "surface_triangles",
    "shape_matrices",
    "tetrahedron_quality",
    "REGION_BODY",
    "REGION_INCLUSION",
]

REGION_BODY = 0
"""Region tag of the cell body (cytoplasm, shell)."""
REGION_INCLUSION = 1
"""Region tag of the inclusion (nucleus)."""

_CACHED_SPHERE_SIZES = (0.3, 0.2, 0.15)
_CACHED_INCLUSION_SIZES = (0.2, 0.15)
_GMSH_TET4 = 4  # gmsh element type of the 4-node tetrahedron


class TetMesh(eqx.Module):
    """Reference configuration of a linear-tetrahedron mesh.

    Attributes:
        points: (n_vertices, 3) float64 reference positions [m].
        tetrahedra: (n_tets, 4) int32 vertex indices, oriented so that det(Dm) > 0, with Dm the edge matrix
            whose columns are x1 − x4, x2 − x4, x3 − x4 (spec §2.1).
        region: (n_tets,) int32 region tag, :data:`REGION_BODY` (0) or :data:`REGION_INCLUSION` (1).
        exact_volume: volume of the exact (smooth) shape the mesh approximates [m³], or ``None`` if unknown;
            :func:`quality` reports the mesh volume error against it.
        generation_time: seconds gmsh took to make the mesh (``None`` for cached or read meshes).
    """

    points: Any
    tetrahedra: Any
    region: Any
    exact_volume: float | None = eqx.field(default=None, static=True)
    generation_time: float | None = eqx.field(default=None, static=True)

    @property
    def n_vertices(self) -> int:
        return int(self.points.shape[0])

    @property
    def n_tetrahedra(self) -> int:
        return int(self.tetrahedra.shape[0])

    def scaled(self, factor: float) -> TetMesh:
        """The same mesh with every length multiplied by ``factor`` (e.g. a unit sphere -> radius R)."""
        return scaled(self, factor)


def _frozen(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


def _make_mesh(points, tetrahedra, region=None, exact_volume=None, generation_time=None) -> TetMesh:
    """Validate, orient (det Dm > 0) and drop unused vertices; returns a TetMesh of numpy arrays."""
    points = np.asarray(points, dtype=np.float64)
    tets = np.asarray(tetrahedra, dtype=np.int64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"TetMesh: 'points' must have shape (n_vertices, 3), got {points.shape}")
    if tets.ndim != 2 or tets.shape[1] != 4 or tets.shape[0] == 0:
        raise ValueError(f"TetMesh: 'tetrahedra' must have shape (n_tets >= 1, 4), got {tets.shape}")
    if tets.min() < 0 or tets.max() >= points.shape[0]:
        raise ValueError(
            f"TetMesh: 'tetrahedra' indices must lie in [0, {points.shape[0] - 1}], got "
            f"[{tets.min()}, {tets.max()}]"
        )
    if not np.all(np.isfinite(points)):
        raise ValueError("TetMesh: 'points' contains non-finite coordinates")
    region = np.zeros(tets.shape[0], np.int64) if region is None else np.asarray(region, np.int64)
    if region.shape != (tets.shape[0],):
        raise ValueError(f"TetMesh: 'region' must have shape ({tets.shape[0]},), got {region.shape}")
    # drop vertices that no tetrahedron uses (gmsh keeps geometry points such as an OCC sphere's poles)
    used = np.unique(tets)
    if used.size != points.shape[0]:
        remap = np.full(points.shape[0], -1, np.int64)
        remap[used] = np.arange(used.size)
        points, tets = points[used], remap[tets]
    det = np.linalg.det(shape_matrices(points, tets))
    scale = np.max(np.ptp(points, axis=0)) ** 3
    if np.any(np.abs(det) <= 1e-14 * scale):
        bad = int(np.argmin(np.abs(det)))
        raise ValueError(f"TetMesh: tetrahedron {bad} is degenerate (6 V = {det[bad]:g})")
    flip = det < 0
    tets = tets.copy()
    tets[flip, 0], tets[flip, 1] = tets[flip, 1], tets[flip, 0].copy()
    return TetMesh(
        points=_frozen(points.copy()),
        tetrahedra=_frozen(tets.astype(np.int32)),
        region=_frozen(region.astype(np.int32)),
        exact_volume=None if exact_volume is None else float(exact_volume),
        generation_time=generation_time,
    )


def from_arrays(points, tetrahedra, region=None, *, exact_volume: float | None = None) -> TetMesh:
    """A :class:`TetMesh` from raw arrays: validated, oriented (det Dm > 0), unused vertices dropped.

    Args:
        points: (n_vertices, 3) reference positions [m].
        tetrahedra: (n_tets, 4) vertex indices (any orientation).
        region: (n_tets,) region tags (default all :data:`REGION_BODY`).
        exact_volume: volume of the exact shape, for :func:`quality` [m³].

    Raises ``ValueError`` for wrong shapes, out-of-range indices, non-finite points or a degenerate tetrahedron.
    """
    return _make_mesh(points, tetrahedra, region, exact_volume=exact_volume)


def shape_matrices(points, tetrahedra) -> np.ndarray:
    """Edge matrices Dm (n_tets, 3, 3) with columns x1 − x4, x2 − x4, x3 − x4 (spec §2.1, pub2 eq 21 [R])."""
    x = np.asarray(points)[np.asarray(tetrahedra)]  # (n, 4, 3)
    return np.transpose(x[:, :3, :] - x[:, 3:4, :], (0, 2, 1))


def scaled(mesh: TetMesh, factor: float) -> TetMesh:
    """``mesh`` with every length multiplied by ``factor`` > 0 (the connectivity is unchanged)."""
    check_value("scaled", "factor", factor, low=0.0, low_open=True)
    factor = float(factor)
    return TetMesh(
        points=_frozen(np.asarray(mesh.points, np.float64) * factor),
        tetrahedra=mesh.tetrahedra,
        region=mesh.region,
        exact_volume=None if mesh.exact_volume is None else mesh.exact_volume * factor**3,
        generation_time=mesh.generation_time,
    )


# --------------------------------------------------------------------------------------------------------
# gmsh
# --------------------------------------------------------------------------------------------------------


@contextlib.contextmanager
def _gmsh_model(name: str):
    """A fresh gmsh model; initialises (and finalises) gmsh unless the caller already did."""
    import gmsh

    owns = not gmsh.isInitialized()
    if owns:
        gmsh.initialize(interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add(name)
        yield gmsh
    finally:
        if owns:
            gmsh.finalize()
        else:
            gmsh.model.remove()


def _check_mesh_options(owner: str, element_size, algorithm_2d, algorithm_3d) -> None:
    check_value(owner, "element_size", element_size, low=0.0, low_open=True)
    for name, value in (("algorithm_2d", algorithm_2d), ("algorithm_3d", algorithm_3d)):
        if not isinstance(value, int | np.integer) or isinstance(value, bool):
            raise ValueError(
                f"{owner}: parameter '{name}' must be a gmsh algorithm number (int), got {value!r}"
            )


def _generate(gmsh, element_size: float, algorithm_2d: int, algorithm_3d: int, region_of_volume) -> tuple:
    """Mesh the current model; ``region_of_volume(tag) -> region``. Returns (points, tets, region, seconds)."""
    gmsh.option.setNumber("Mesh.MeshSizeMin", element_size)
    gmsh.option.setNumber("Mesh.MeshSizeMax", element_size)
    gmsh.option.setNumber("Mesh.Algorithm", algorithm_2d)
    gmsh.option.setNumber("Mesh.Algorithm3D", algorithm_3d)
    start = time.perf_counter()
    gmsh.model.mesh.generate(3)
    seconds = time.perf_counter() - start
    node_tags, coords, _ = gmsh.model.mesh.getNodes()
    order = np.argsort(node_tags)
    node_tags = np.asarray(node_tags)[order]
    coords = np.asarray(coords).reshape(-1, 3)[order]
    tets, regions = [], []
    for _, tag in gmsh.model.getEntities(3):
        types, _, nodes = gmsh.model.mesh.getElements(3, tag)
        for etype, enodes in zip(types, nodes, strict=True):
            if etype != _GMSH_TET4:
                raise RuntimeError(f"gmsh produced element type {etype}, expected linear tetrahedra")
            conn = np.searchsorted(node_tags, np.asarray(enodes).reshape(-1, 4))
            tets.append(conn)
            regions.append(np.full(conn.shape[0], region_of_volume(tag), np.int64))
    if not tets:
        raise RuntimeError("gmsh produced no tetrahedra")
    return coords, np.concatenate(tets), np.concatenate(regions), seconds


def ellipsoid_volume(semi_axes) -> float:
    a, b, c = (float(s) for s in semi_axes)
    return 4.0 / 3.0 * math.pi * a * b * c


def _check_semi_axes(owner: str, name: str, semi_axes) -> tuple[float, float, float]:
    axes = np.asarray(semi_axes, dtype=float)
    if axes.shape != (3,):
        raise ValueError(f"{owner}: parameter '{name}' must be three semi-axes (a, b, c), got {semi_axes!r}")
    check_value(owner, name, axes, low=0.0, low_open=True)
    return tuple(float(v) for v in axes)


def _add_ellipsoid(gmsh, center, semi_axes) -> int:
    occ = gmsh.model.occ
    tag = occ.addSphere(center[0], center[1], center[2], 1.0)
    occ.dilate([(3, tag)], center[0], center[1], center[2], *semi_axes)
    return tag


def sphere(
    radius: float = 1.0, element_size: float = 0.15, *, algorithm_2d: int = 6, algorithm_3d: int = 1
) -> TetMesh:
    """Tetrahedral mesh of a sphere of ``radius`` centred at the origin, made by gmsh.

    Args:
        radius: sphere radius R [m].
        element_size: target edge length h [m] (``Mesh.MeshSizeMin = Mesh.MeshSizeMax = h``).
        algorithm_2d: gmsh ``Mesh.Algorithm`` (6 = Frontal-Delaunay, the pub2 S-2.4 choice).
        algorithm_3d: gmsh ``Mesh.Algorithm3D`` (1 = Delaunay).
    """
    check_value("sphere", "radius", radius, low=0.0, low_open=True)
    return ellipsoid(
        (radius, radius, radius), element_size, algorithm_2d=algorithm_2d, algorithm_3d=algorithm_3d
    )


def ellipsoid(
    semi_axes=(1.0, 1.0, 1.0),
    element_size: float = 0.15,
    *,
    algorithm_2d: int = 6,
    algorithm_3d: int = 1,
) -> TetMesh:
    """Tetrahedral mesh of the ellipsoid x²/a² + y²/b² + z²/c² <= 1 (``semi_axes`` = (a, b, c) [m])."""
    axes = _check_semi_axes("ellipsoid", "semi_axes", semi_axes)
    _check_mesh_options("ellipsoid", element_size, algorithm_2d, algorithm_3d)
    with _gmsh_model("ellipsoid") as gmsh:
        if axes[0] == axes[1] == axes[2]:
            gmsh.model.occ.addSphere(0.0, 0.0, 0.0, axes[0])
        else:
            _add_ellipsoid(gmsh, (0.0, 0.0, 0.0), axes)
        gmsh.model.occ.synchronize()
        pts, tets, region, seconds = _generate(
            gmsh, float(element_size), algorithm_2d, algorithm_3d, lambda tag: REGION_BODY
        )
    return _make_mesh(pts, tets, region, exact_volume=ellipsoid_volume(axes), generation_time=seconds)


def sphere_with_inclusion(
    radius: float = 1.0,
    inclusion_semi_axes=(0.5, 0.5, 0.5),
    offset=(0.0, 0.0, 0.0),
    element_size: float = 0.15,
    *,
    algorithm_2d: int = 6,
    algorithm_3d: int = 1,
) -> TetMesh:
    """Sphere of ``radius`` with an ellipsoidal inclusion (a nucleus), meshed conformingly with two regions.

    The inclusion has semi-axes ``inclusion_semi_axes`` (along x, y, z) and centre ``offset`` [m]; it must lie
    strictly inside the sphere (checked conservatively: |offset| + max semi-axis < radius). Tetrahedra inside
    the inclusion get region :data:`REGION_INCLUSION` (1), the rest :data:`REGION_BODY` (0). pub4's nucleus
    cell is ``inclusion_semi_axes = (λR, λR, λR)``, its offset nucleus ``offset = (0.45 R, 0, 0)`` (spec §8.1).
    """
    check_value("sphere_with_inclusion", "radius", radius, low=0.0, low_open=True)
    axes = _check_semi_axes("sphere_with_inclusion", "inclusion_semi_axes", inclusion_semi_axes)
    centre = np.asarray(offset, dtype=float)
    if centre.shape != (3,) or not np.all(np.isfinite(centre)):
        raise ValueError(
            f"sphere_with_inclusion: parameter 'offset' must be a finite 3-vector, got {offset!r}"
        )
    reach = float(np.linalg.norm(centre)) + max(axes)
    if reach >= radius:
        raise ValueError(
            f"sphere_with_inclusion: the inclusion reaches |offset| + max(semi_axes) = {reach:g}, which must be "
            f"< radius = {float(radius):g} (valid range [0, {float(radius):g}))"
        )
    _check_mesh_options("sphere_with_inclusion", element_size, algorithm_2d, algorithm_3d)
    with _gmsh_model("sphere_with_inclusion") as gmsh:
        occ = gmsh.model.occ
        outer = occ.addSphere(0.0, 0.0, 0.0, float(radius))
        inner = _add_ellipsoid(gmsh, tuple(centre), axes)
        _, mapping = occ.fragment([(3, outer)], [(3, inner)])
        occ.synchronize()
        inclusion_tags = {tag for dim, tag in mapping[1] if dim == 3}
        pts, tets, region, seconds = _generate(
            gmsh,
            float(element_size),
            algorithm_2d,
            algorithm_3d,
            lambda tag: REGION_INCLUSION if tag in inclusion_tags else REGION_BODY,
        )
    return _make_mesh(
        pts, tets, region, exact_volume=4.0 / 3.0 * math.pi * float(radius) ** 3, generation_time=seconds
    )


# --------------------------------------------------------------------------------------------------------
# cached default meshes
# --------------------------------------------------------------------------------------------------------


def _size_key(element_size: float) -> str:
    return f"{float(element_size):.4g}"


def _data_path(name: str):
    return resources.files("jaxprint").joinpath("data", name)


def _sphere_cache_name(element_size: float) -> str:
    return f"sphere_h{_size_key(element_size)}.npz"


def _inclusion_cache_name(element_size: float) -> str:
    return f"sphere_inclusion_l0.5_h{_size_key(element_size)}.npz"


def _load_npz(name: str) -> TetMesh | None:
    path = _data_path(name)
    if not path.is_file():
        return None
    with path.open("rb") as handle, np.load(handle) as data:
        exact = float(data["exact_volume"]) if "exact_volume" in data else None
        return _make_mesh(data["points"], data["tetrahedra"], data["region"], exact_volume=exact)


def save_npz(path, mesh: TetMesh) -> None:
    """Write ``mesh`` as a compressed ``.npz`` (the format of the cached meshes in ``jaxprint/data``)."""
    extra = {} if mesh.exact_volume is None else {"exact_volume": np.float64(mesh.exact_volume)}
    np.savez_compressed(
        path,
        points=np.asarray(mesh.points, np.float64),
        tetrahedra=np.asarray(mesh.tetrahedra, np.int32),
        region=np.asarray(mesh.region, np.int32),
        **extra,
    )


def _is_cached_size(element_size: float, sizes) -> bool:
    return any(abs(float(element_size) - s) < 1e-9 for s in sizes)


@functools.lru_cache(maxsize=8)
def _default_sphere(key: str) -> TetMesh:
    h = float(key)
    if _is_cached_size(h, _CACHED_SPHERE_SIZES):
        mesh = _load_npz(_sphere_cache_name(h))
        if mesh is not None:
            return mesh
    return sphere(1.0, h)


@functools.lru_cache(maxsize=4)
def _default_inclusion(key: str) -> TetMesh:
    h = float(key)
    if _is_cached_size(h, _CACHED_INCLUSION_SIZES):
        mesh = _load_npz(_inclusion_cache_name(h))
        if mesh is not None:
            return mesh
    return sphere_with_inclusion(1.0, (0.5, 0.5, 0.5), (0.0, 0.0, 0.0), h)


def default_sphere(element_size: float = 0.15) -> TetMesh:
    """Unit-sphere mesh (R = 1); cached in ``jaxprint/data`` for h ∈ {0.3, 0.2, 0.15}, else made by gmsh.

    The cached meshes were made by :func:`sphere` with gmsh 4.15.2 (Frontal-Delaunay 2D, Delaunay 3D):
    h = 0.3: 258 vertices / 898 tetrahedra, h = 0.2: 661 / 2694, h = 0.15: 1343 / 6039 (spec §4.5).
    Use ``default_sphere(h).scaled(R)`` for a cell of radius R.
    """
    check_value("default_sphere", "element_size", element_size, low=0.0, low_open=True)
    return _default_sphere(_size_key(element_size))


def default_sphere_with_inclusion(element_size: float = 0.15) -> TetMesh:
    """Unit sphere with a centred spherical nucleus of radius λ = 0.5 (pub4's reference cell, spec §8.1).

    Cached for h ∈ {0.2, 0.15}; other sizes are made by :func:`sphere_with_inclusion`.
    """
    check_value("default_sphere_with_inclusion", "element_size", element_size, low=0.0, low_open=True)
    return _default_inclusion(_size_key(element_size))


def regenerate_cache(folder=None) -> list[Path]:
    """Re-make the cached default meshes with the installed gmsh (writes into ``jaxprint/data`` by default)."""
    folder = Path(str(_data_path(""))) if folder is None else Path(folder)
    written = []
    for h in _CACHED_SPHERE_SIZES:
        path = folder / _sphere_cache_name(h)
        save_npz(path, sphere(1.0, h))
        written.append(path)
    for h in _CACHED_INCLUSION_SIZES:
        path = folder / _inclusion_cache_name(h)
        save_npz(path, sphere_with_inclusion(1.0, (0.5, 0.5, 0.5), (0.0, 0.0, 0.0), h))
        written.append(path)
    _default_sphere.cache_clear()
    _default_inclusion.cache_clear()
    return written


# --------------------------------------------------------------------------------------------------------
# input / output
# --------------------------------------------------------------------------------------------------------

_REGION_NAMES = {REGION_BODY: "body", REGION_INCLUSION: "inclusion"}


def read(path) -> TetMesh:
    """Read a tetrahedral mesh from any format meshio reads (msh, vtu, xdmf, ...).

    Only the linear tetrahedra are kept (surface triangles and other cells are ignored). The region tag comes
    from the cell data ``region`` (as written by :func:`write`), else from ``gmsh:physical`` groups named
    ``body``/``inclusion``, else from the distinct ``gmsh:physical`` tags in increasing order; else 0.
    """
    import meshio

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"mesh file {path} does not exist")
    data = meshio.read(path)
    blocks = [i for i, block in enumerate(data.cells) if block.type == "tetra"]
    if not blocks:
        raise ValueError(f"{path} contains no linear tetrahedra (cell types: {[b.type for b in data.cells]})")
    tets = np.concatenate([data.cells[i].data for i in blocks])

    def column(key):
        values = data.cell_data.get(key)
        return None if values is None else np.concatenate([np.asarray(values[i]).ravel() for i in blocks])

    region = column("region")
    if region is None:
        physical = column("gmsh:physical")
        if physical is not None:
            names = {int(tag): name for name, (tag, dim) in data.field_data.items() if int(dim) == 3}
            by_name = {v: k for k, v in _REGION_NAMES.items()}
            if names and set(names.values()) <= set(by_name):
                region = np.array([by_name[names[int(t)]] for t in physical])
            else:
                region = np.searchsorted(np.unique(physical), physical)
    return _make_mesh(data.points[:, :3], tets, region)


def write(
    path, mesh: TetMesh, positions=None, point_data=None, cell_data=None, *, force: bool = False
) -> Path:
    """Write ``mesh`` (optionally deformed to ``positions``) in any meshio format, chosen by the suffix.

    Args:
        path: output file (``.msh``, ``.vtu``, ``.xdmf``, ...). Refuses to overwrite unless ``force``.
        mesh: the reference mesh; its region tags are written as cell data ``region``.
        positions: (n_vertices, 3) current positions; if given they are written as the points and the
            displacement ``positions − mesh.points`` as point data ``displacement``.
        point_data: extra ``{name: (n_vertices, ...) array}``.
        cell_data: extra ``{name: (n_tets, ...) array}`` (e.g. per-tetrahedron von Mises stress).
        force: overwrite an existing file.
    """
    import meshio

    from .io import check_can_write

    path = check_can_write(path, overwrite=force)
    points = np.asarray(mesh.points, np.float64)
    pdata = {}
    if positions is not None:
        positions = np.asarray(positions, np.float64)
        if positions.shape != points.shape:
            raise ValueError(f"write: 'positions' must have shape {points.shape}, got {positions.shape}")
        pdata["displacement"] = positions - points
        points = positions
    for name, value in (point_data or {}).items():
        value = np.asarray(value)
        if value.shape[:1] != (points.shape[0],):
            raise ValueError(
                f"write: point_data '{name}' must have {points.shape[0]} rows, got {value.shape}"
            )
        pdata[name] = value
    region = np.asarray(mesh.region, np.int32)
    cdata = {"region": [region]}
    for name, value in (cell_data or {}).items():
        value = np.asarray(value)
        if value.shape[:1] != (region.shape[0],):
            raise ValueError(f"write: cell_data '{name}' must have {region.shape[0]} rows, got {value.shape}")
        cdata[name] = [value]
    field_data = None
    if path.suffix.lower() == ".msh":
        cdata["gmsh:physical"] = [region + 1]
        cdata["gmsh:geometrical"] = [region + 1]
        field_data = {_REGION_NAMES[r]: np.array([r + 1, 3]) for r in np.unique(region) if r in _REGION_NAMES}
    out = meshio.Mesh(
        points,
        [("tetra", np.asarray(mesh.tetrahedra, np.int64))],
        point_data=pdata,
        cell_data=cdata,
        field_data=field_data,
    )
    if path.suffix.lower() == ".msh":
        meshio.write(path, out, file_format="gmsh", binary=True)  # meshio 5.3 cannot re-read its ascii data
    else:
        meshio.write(path, out)
    return path


# --------------------------------------------------------------------------------------------------------
# reference geometry
# --------------------------------------------------------------------------------------------------------


class ReferenceGeometry(eqx.Module):
    """Everything about the reference mesh that the force routine needs, computed once (spec §2.1).

    Attributes:
        tetrahedra: (n_tets, 4) int32 connectivity (det Dm > 0).
        inverse_shape: (n_tets, 3, 3) Dm⁻¹ = [B] of pub2 eq 22 [R], B_kj = ∂ξ_k/∂x_j [1/m].
        volume: (n_tets,) reference volumes V0 = det(Dm)/6 [m³].
        surface_vertices: (n_surface,) int32 indices of the boundary vertices (sorted).
        surface_triangles: (n_faces, 3) int32 boundary triangles, counter-clockwise seen from outside.
        region: (n_tets,) int32 region tags.
        points: (n_vertices, 3) reference positions [m] (the undeformed configuration X).
    """

    tetrahedra: jax.Array
    inverse_shape: jax.Array
    volume: jax.Array
    surface_vertices: jax.Array
    surface_triangles: jax.Array
    region: jax.Array
    points: jax.Array

    @property
    def n_vertices(self) -> int:
        return int(self.points.shape[0])

    @property
    def n_tetrahedra(self) -> int:
        return int(self.tetrahedra.shape[0])


def surface_triangles(points, tetrahedra) -> np.ndarray:
    """Boundary faces (faces that belong to one tetrahedron only), oriented with outward normals."""
    points = np.asarray(points, np.float64)
    tets = np.asarray(tetrahedra, np.int64)
    local = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])  # face opposite vertex 0, 1, 2, 3
    faces = tets[:, local].reshape(-1, 3)
    opposite = tets[:, [0, 1, 2, 3]].reshape(-1)
    keys = np.sort(faces, axis=1)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    boundary = counts[inverse.ravel()] == 1
    faces, opposite = faces[boundary], opposite[boundary]
    p0, p1, p2 = (points[faces[:, i]] for i in range(3))
    normal = np.cross(p1 - p0, p2 - p0)
    inward = np.einsum("ij,ij->i", normal, points[opposite] - p0) > 0
    faces[inward] = faces[inward][:, [0, 2, 1]]
    return faces.astype(np.int32)


def reference_geometry(mesh: TetMesh, dtype=None) -> ReferenceGeometry:
    """Precompute Dm⁻¹, V0 and the surface of ``mesh``.

    Computed in NumPy float64 and returned as ``dtype`` arrays (default: JAX's default float, float64 with
    ``jax_enable_x64``; it warns in float32, which the hyperelastic model tolerates only far from
    incompressibility)."""
    warn_if_float32("jaxprint.mesh.reference_geometry (hyperelastic model)")
    points = np.asarray(mesh.points, np.float64)
    tets = np.asarray(mesh.tetrahedra, np.int64)
    dm = shape_matrices(points, tets)
    det = np.linalg.det(dm)
    if np.any(det <= 0):
        bad = int(np.argmin(det))
        raise ValueError(
            f"reference_geometry: tetrahedron {bad} has det(Dm) = {det[bad]:g} <= 0; build meshes with "
            "jaxprint.mesh functions (which orient them) or reorder its vertices"
        )
    faces = surface_triangles(points, tets)
    f64 = float_dtype() if dtype is None else jnp.dtype(dtype)
    return ReferenceGeometry(
        tetrahedra=jnp.asarray(tets, jnp.int32),
        inverse_shape=jnp.asarray(np.linalg.inv(dm), f64),
        volume=jnp.asarray(det / 6.0, f64),
        surface_vertices=jnp.asarray(np.unique(faces), jnp.int32),
        surface_triangles=jnp.asarray(faces, jnp.int32),
        region=jnp.asarray(mesh.region, jnp.int32),
        points=jnp.asarray(points, f64),
    )


# --------------------------------------------------------------------------------------------------------
# quality
# --------------------------------------------------------------------------------------------------------

_EDGES = ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))


def tetrahedron_quality(points, tetrahedra) -> np.ndarray:
    """Radius ratio ρ = 3 r_in / r_circ of each tetrahedron (1 for the regular one, 0 when degenerate).

    r_in = 3V / (total face area); r_circ from the edge lengths: 24 V r_circ = sqrt(p (p−2aA)(p−2bB)(p−2cC))
    with p = aA + bB + cC, where (a, A), (b, B), (c, C) are the lengths of the three pairs of opposite edges
    (Crelle's formula).
    """
    x = np.asarray(points, np.float64)[np.asarray(tetrahedra)]
    volume = np.abs(np.linalg.det(np.transpose(x[:, :3] - x[:, 3:4], (0, 2, 1)))) / 6.0
    faces = ((1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2))
    area = sum(
        0.5 * np.linalg.norm(np.cross(x[:, j] - x[:, i], x[:, k] - x[:, i]), axis=1) for i, j, k in faces
    )
    length = {e: np.linalg.norm(x[:, e[1]] - x[:, e[0]], axis=1) for e in _EDGES}
    aA = length[(0, 1)] * length[(2, 3)]
    bB = length[(0, 2)] * length[(1, 3)]
    cC = length[(0, 3)] * length[(1, 2)]
    p = aA + bB + cC
    product = np.maximum(p * (p - 2 * aA) * (p - 2 * bB) * (p - 2 * cC), 0.0)
    r_in = 3.0 * volume / area
    with np.errstate(divide="ignore", invalid="ignore"):
        r_circ = np.sqrt(product) / (24.0 * volume)
        rho = np.where(volume > 0, 3.0 * r_in / r_circ, 0.0)
    return np.clip(rho, 0.0, 1.0)


class MeshQuality(NamedTuple):
    """Summary statistics of a tetrahedral mesh (lengths in the mesh's units)."""

    n_vertices: int
    n_tetrahedra: int
    n_surface_vertices: int
    n_surface_triangles: int
    min_quality: float  # radius ratio 3 r_in / r_circ, 1 = regular tetrahedron
    mean_quality: float
    edge_mean: float
    edge_std: float
    edge_min: float
    edge_max: float
    volume_mean: float
    volume_std: float
    volume_min: float
    volume_max: float
    mesh_volume: float
    exact_volume: float | None
    volume_error: float | None  # (mesh volume − exact volume) / exact volume
    region_volumes: dict

    def as_dict(self) -> dict:
        return self._asdict()


def quality(mesh: TetMesh, exact_volume: float | None = None) -> MeshQuality:
    """Quality report: element counts, radius-ratio quality, edge/volume statistics, volume error.

    ``exact_volume`` defaults to ``mesh.exact_volume`` (set by the gmsh constructors); the relative volume
    error is ``None`` when neither is known. A faceted sphere at h = 0.15 R has about 0.5 % less volume than
    the exact sphere (spec §3.1).
    """
    points = np.asarray(mesh.points, np.float64)
    tets = np.asarray(mesh.tetrahedra, np.int64)
    region = np.asarray(mesh.region)
    volume = np.linalg.det(shape_matrices(points, tets)) / 6.0
    pairs = np.sort(tets[:, np.array(_EDGES)].reshape(-1, 2), axis=1)
    edges = np.unique(pairs, axis=0)
    length = np.linalg.norm(points[edges[:, 1]] - points[edges[:, 0]], axis=1)
    rho = tetrahedron_quality(points, tets)
    faces = surface_triangles(points, tets)
    exact = mesh.exact_volume if exact_volume is None else float(exact_volume)
    total = float(volume.sum())
    return MeshQuality(
        n_vertices=int(points.shape[0]),
        n_tetrahedra=int(tets.shape[0]),
        n_surface_vertices=int(np.unique(faces).size),
        n_surface_triangles=int(faces.shape[0]),
        min_quality=float(rho.min()),
        mean_quality=float(rho.mean()),
        edge_mean=float(length.mean()),
        edge_std=float(length.std()),
        edge_min=float(length.min()),
        edge_max=float(length.max()),
        volume_mean=float(volume.mean()),
        volume_std=float(volume.std()),
        volume_min=float(volume.min()),
        volume_max=float(volume.max()),
        mesh_volume=total,
        exact_volume=exact,
        volume_error=None if exact is None else (total - exact) / exact,
        region_volumes={int(r): float(volume[region == r].sum()) for r in np.unique(region)},
    )
