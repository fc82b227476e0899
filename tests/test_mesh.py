"""Tetrahedral meshes: cached default meshes (counts of spec §4.5), orientation, surface extraction checked by
the divergence theorem and Euler's formula, radius-ratio quality against hand-computed tetrahedra, gmsh
generation of an ellipsoid and of a sphere with an offset ellipsoidal inclusion (coarse, the only gmsh calls),
meshio round trips (msh, vtu, xdmf) and input errors.
"""

import math

import numpy as np
import pytest

from jaxprint import mesh

# spec §4.5 (gmsh 4.15.2, Frontal-Delaunay 2D + Delaunay 3D, MeshSizeMin = MeshSizeMax = h); h = 0.3 and the
# nucleus meshes were recorded by us with the same gmsh (the spec's own nucleus mesh had 6580 tetrahedra,
# made differently; ours has 6639).
SPHERE_COUNTS = {0.3: (258, 898), 0.2: (661, 2694), 0.15: (1343, 6039)}
INCLUSION_COUNTS = {0.2: (655, 2629), 0.15: (1447, 6639)}


@pytest.fixture(scope="module")
def spheres():
    return {h: mesh.default_sphere(h) for h in SPHERE_COUNTS}


@pytest.fixture(scope="module")
def gmsh_meshes():
    """The only gmsh calls of the suite, on coarse meshes (~0.1 s)."""
    ell = mesh.ellipsoid((1.0, 0.7, 0.5), element_size=0.2)
    inc = mesh.sphere_with_inclusion(1.0, (0.55, 0.4, 0.35), offset=(0.25, -0.1, 0.05), element_size=0.2)
    return ell, inc


@pytest.mark.parametrize("h", sorted(SPHERE_COUNTS))
def test_cached_sphere_counts(spheres, h):
    m = spheres[h]
    assert (m.n_vertices, m.n_tetrahedra) == SPHERE_COUNTS[h]
    assert m.points.dtype == np.float64 and m.tetrahedra.dtype == np.int32 and m.region.dtype == np.int32
    assert np.all(m.region == mesh.REGION_BODY)


@pytest.mark.parametrize("h", sorted(INCLUSION_COUNTS))
def test_cached_inclusion_mesh(h):
    m = mesh.default_sphere_with_inclusion(h)
    assert (m.n_vertices, m.n_tetrahedra) == INCLUSION_COUNTS[h]
    q = mesh.quality(m)
    fraction = q.region_volumes[1] / q.mesh_volume
    # λ³ = 0.125; both faceted surfaces lose volume (spec §9.5b: 0.1223 at h = 0.15), so allow 5 %
    assert abs(fraction - 0.125) < 0.05 * 0.125
    # every nucleus tetrahedron lies inside the sphere of radius 0.5, every shell one outside (centroids,
    # up to the facet depth ~ h²/(2 λ) of the faceted interface)
    x = m.points[m.tetrahedra].mean(axis=1)
    r = np.linalg.norm(x, axis=1)
    assert np.all(r[m.region == 1] < 0.5) and np.all(r[m.region == 0] > 0.5 - h**2)


def test_default_sphere_is_cached_object():
    assert mesh.default_sphere(0.15) is mesh.default_sphere(0.150000001)
    with pytest.raises(ValueError, match="writeable|read-only"):
        mesh.default_sphere(0.15).points[0, 0] = 5.0


@pytest.mark.parametrize("h", sorted(SPHERE_COUNTS))
def test_sphere_geometry(spheres, h):
    m = spheres[h]
    g = mesh.reference_geometry(m)
    dm = mesh.shape_matrices(m.points, m.tetrahedra)
    assert np.all(np.linalg.det(dm) > 0)  # orientation contract
    np.testing.assert_allclose(
        np.asarray(g.inverse_shape) @ dm, np.broadcast_to(np.eye(3), dm.shape), atol=1e-12
    )
    # surface vertices lie on the sphere (gmsh projects them onto the OCC surface; round-off), interior ones in
    r = np.linalg.norm(m.points, axis=1)
    surface = np.asarray(g.surface_vertices)
    np.testing.assert_allclose(r[surface], 1.0, atol=1e-12)
    interior = np.setdiff1d(np.arange(m.n_vertices), surface)
    assert np.all(r[interior] < 1.0 - 0.2 * h)
    # divergence theorem: V = Σ_faces (1/3) x·n dA with outward normals equals Σ V0 (closed, outward surface)
    faces = np.asarray(g.surface_triangles)
    p0, p1, p2 = (m.points[faces[:, i]] for i in range(3))
    v_surface = np.sum(np.einsum("ij,ij->i", p0, np.cross(p1 - p0, p2 - p0))) / 6.0
    v_tets = float(np.sum(g.volume))
    assert v_surface == pytest.approx(v_tets, abs=0, rel=1e-12)
    # Euler's formula for a closed genus-0 triangulated surface: V − E + F = 2, with 3F = 2E
    n_faces = faces.shape[0]
    assert surface.size - 3 * n_faces // 2 + n_faces == 2 and n_faces % 2 == 0
    # inscribed polyhedron: smaller than the sphere; deficit below 3 × the largest sagitta h²/(2R) per unit R
    q = mesh.quality(m)
    assert q.mesh_volume == pytest.approx(v_tets, abs=0, rel=1e-14)
    assert -1.5 * h**2 < q.volume_error < 0.0
    assert q.exact_volume == pytest.approx(4.0 / 3.0 * math.pi)
    assert 0.25 < q.min_quality < q.mean_quality < 1.0
    # gmsh's Delaunay interior edges come out longer than the target (measured mean 1.17-1.28 h), never
    # below h/3 or above 2.5 h
    assert h / 3 < q.edge_min < h < q.edge_max < 2.5 * h and h < q.edge_mean < 1.4 * h


def test_tetrahedron_quality_hand_values():
    regular = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float)
    corner = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    flat = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    points = np.concatenate([regular, corner, flat])
    tets = np.arange(12).reshape(3, 4)
    rho = mesh.tetrahedron_quality(points, tets)
    # regular: 1; trirectangular corner: r_in = 1/(3+√3), r_circ = √3/2 -> 3 r_in / r_circ = 2/(1+√3)
    np.testing.assert_allclose(rho, [1.0, 2.0 / (1.0 + math.sqrt(3.0)), 0.0], atol=1e-14)


def test_single_tetrahedron_orientation_and_unused_vertices():
    points = np.array([[0, 0, 0], [0, 1, 0], [1, 0, 0], [0, 0, 1], [5, 5, 5]], float)  # det < 0 order
    m = mesh.from_arrays(points, [[0, 1, 2, 3]])
    assert m.n_vertices == 4  # unused vertex dropped
    assert np.linalg.det(mesh.shape_matrices(m.points, m.tetrahedra))[0] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="degenerate"):
        mesh.from_arrays(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float), [[0, 1, 2, 3]])


def test_scaled(spheres):
    m = spheres[0.3]
    big = m.scaled(2.5)
    assert big.exact_volume == pytest.approx(m.exact_volume * 2.5**3)
    assert mesh.quality(big).mesh_volume == pytest.approx(
        mesh.quality(m).mesh_volume * 2.5**3, abs=0, rel=1e-13
    )
    assert mesh.quality(big).volume_error == pytest.approx(mesh.quality(m).volume_error, abs=1e-13)
    with pytest.raises(ValueError, match="factor"):
        mesh.scaled(m, -1.0)


def test_gmsh_ellipsoid(gmsh_meshes):
    ell, _ = gmsh_meshes
    axes = np.array([1.0, 0.7, 0.5])
    g = mesh.reference_geometry(ell)
    s = np.asarray(g.surface_vertices)
    level = np.sum((ell.points / axes) ** 2, axis=1)
    # the OCC ellipsoid is a dilated sphere (a spline surface): its nodes satisfy the implicit equation to
    # the surface approximation, far below the facet depth h²/(2 c) ~ 0.04
    np.testing.assert_allclose(level[s], 1.0, atol=1e-5)
    q = mesh.quality(ell)
    assert q.exact_volume == pytest.approx(4.0 / 3.0 * math.pi * 0.35)
    assert -0.05 < q.volume_error < 0.0
    assert ell.generation_time is not None and ell.generation_time > 0


def test_gmsh_sphere_with_offset_ellipsoidal_inclusion(gmsh_meshes):
    _, inc = gmsh_meshes
    axes, offset = np.array([0.55, 0.4, 0.35]), np.array([0.25, -0.1, 0.05])
    q = mesh.quality(inc)
    exact_inclusion = 4.0 / 3.0 * math.pi * np.prod(axes)
    assert set(np.unique(inc.region)) == {0, 1}
    # the faceted (inscribed) inclusion is smaller than the ellipsoid; at h = 0.2 with radii of curvature down
    # to ~0.2 the deficit is large (measured -6.0 %, -4.1 % at h = 0.15)
    assert -0.1 < q.region_volumes[1] / exact_inclusion - 1.0 < 0.0
    # conforming interface: every inclusion tetrahedron's vertices are inside the (slightly inflated)
    # ellipsoid, and the outer surface contains no inclusion vertex
    level = np.sum(((inc.points - offset) / axes) ** 2, axis=1)
    inside = np.unique(inc.tetrahedra[inc.region == 1])
    assert np.all(level[inside] < 1.0 + 1e-5)
    surface = np.asarray(mesh.reference_geometry(inc).surface_vertices)
    assert np.all(np.linalg.norm(inc.points[surface], axis=1) == pytest.approx(1.0, abs=1e-12))


def test_gmsh_matches_cache_when_same_version():
    import gmsh

    if not gmsh.__version__.startswith("4.15."):
        pytest.skip(f"cached meshes were made with gmsh 4.15.2, installed {gmsh.__version__}")
    m = mesh.sphere(1.0, 0.3)
    cached = mesh.default_sphere(0.3)
    assert (m.n_vertices, m.n_tetrahedra) == (cached.n_vertices, cached.n_tetrahedra)
    np.testing.assert_allclose(np.sort(m.points, axis=0), np.sort(cached.points, axis=0), atol=1e-12)


def test_bad_inputs():
    with pytest.raises(ValueError, match="'radius' = -1"):
        mesh.sphere(radius=-1.0)
    with pytest.raises(ValueError, match="element_size"):
        mesh.sphere(element_size=0.0)
    with pytest.raises(ValueError, match="semi_axes"):
        mesh.ellipsoid((1.0, 2.0))
    with pytest.raises(ValueError, match=r"must be < radius"):
        mesh.sphere_with_inclusion(1.0, (0.5, 0.5, 0.5), offset=(0.6, 0.0, 0.0))
    with pytest.raises(ValueError, match="algorithm_2d"):
        mesh.sphere(algorithm_2d=6.0)
    with pytest.raises(ValueError, match="points"):
        mesh.from_arrays(np.zeros((4, 2)), [[0, 1, 2, 3]])
    with pytest.raises(ValueError, match="indices"):
        mesh.from_arrays(np.eye(4, 3), [[0, 1, 2, 7]])


@pytest.mark.parametrize("suffix", [".msh", ".vtu", ".xdmf"])
def test_read_write_round_trip(tmp_path, suffix):
    m = mesh.default_sphere_with_inclusion(0.2)
    path = tmp_path / f"cell{suffix}"
    vm = np.linspace(0.0, 1.0, m.n_tetrahedra)
    mesh.write(path, m, cell_data={"von_mises": vm})
    back = mesh.read(path)
    np.testing.assert_allclose(back.points, m.points, rtol=1e-15 if suffix != ".msh" else 1e-12)
    np.testing.assert_array_equal(back.tetrahedra, m.tetrahedra)
    np.testing.assert_array_equal(back.region, m.region)
    with pytest.raises(FileExistsError, match="force"):
        mesh.write(path, m)
    moved = m.points * np.array([1.1, 1.0, 0.9])
    mesh.write(path, m, positions=moved, point_data={"speed": np.ones(m.n_vertices)}, force=True)
    import meshio

    raw = meshio.read(path)
    np.testing.assert_allclose(raw.points, moved, rtol=1e-12)
    np.testing.assert_allclose(raw.point_data["displacement"], moved - m.points, atol=1e-12)


def test_write_checks_shapes(tmp_path):
    m = mesh.default_sphere(0.3)
    with pytest.raises(ValueError, match="positions"):
        mesh.write(tmp_path / "a.vtu", m, positions=np.zeros((3, 3)))
    with pytest.raises(ValueError, match="cell_data 'bad'"):
        mesh.write(tmp_path / "a.vtu", m, cell_data={"bad": np.zeros(3)})
    with pytest.raises(FileNotFoundError):
        mesh.read(tmp_path / "missing.msh")


def test_read_native_gmsh_file_with_physical_groups(tmp_path):
    """A .msh written by gmsh itself (physical groups named 'inclusion' and 'body', inclusion tagged first)."""
    import gmsh

    path = tmp_path / "native.msh"
    gmsh.initialize(interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        occ = gmsh.model.occ
        outer, inner = occ.addSphere(0, 0, 0, 1.0), occ.addSphere(0.1, 0, 0, 0.5)
        _, mapping = occ.fragment([(3, outer)], [(3, inner)])
        occ.synchronize()
        inclusion = [tag for _, tag in mapping[1]]
        body = [tag for _, tag in mapping[0] if tag not in inclusion]
        gmsh.model.addPhysicalGroup(3, inclusion, 1, name="inclusion")
        gmsh.model.addPhysicalGroup(3, body, 2, name="body")
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.3)
        gmsh.model.mesh.generate(3)
        gmsh.write(str(path))
    finally:
        gmsh.finalize()
    m = mesh.read(path)
    q = mesh.quality(m)
    # the named groups decide the tags (not their numbers): the inclusion volume is close to (4/3)π 0.5³
    assert q.region_volumes[1] == pytest.approx(4.0 / 3.0 * math.pi * 0.125, abs=0, rel=0.1)
    assert q.region_volumes[0] > 5 * q.region_volumes[1]
    assert np.all(np.linalg.det(mesh.shape_matrices(m.points, m.tetrahedra)) > 0)
