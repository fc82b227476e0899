"""Hyperelastic tetrahedral cell model against the oracles of spec hyperelastic_afm.md §9.1–9.3.

Oracles: rigid-motion invariance and zero net force/torque (§9.1.1–2), central finite differences of the
energy (independent of autodiff), the closed-form P of §2.2 against jax.grad, the stress identity
σ = J⁻¹ P Fᵀ and symmetry (§9.1.3), the linear limit (§9.1.4), thesis eq 3.40 (§9.1.5), the σ_vM table of
§9.1.6 and thesis eq 3.53, the Taylor deformation of affinely stretched meshes (§9.2), pub4 eq 2 and its
table (§8.3, §9.3), exact scalings (U linear in E, forces ∝ L²), hard parameters and inverted elements.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxprint import hyperelastic as he
from jaxprint import mesh

W_VALUES = (1.0, 0.75, 0.5, 0.25, 0.0)


def random_rotation(rng) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def random_F(rng, n, spread=0.3) -> np.ndarray:
    """Random deformation gradients with det F > 0 (a perturbed identity)."""
    F = np.eye(3) + spread * rng.normal(size=(n, 3, 3))
    flip = np.linalg.det(F) < 0
    F[flip, :, 0] *= -1.0
    return F


def material_mu1(w, nu=0.48):
    """A material with μ = 1 (E = 2(1+ν))."""
    return he.MooneyRivlin(E=2.0 * (1.0 + nu), nu=nu, w=w)


@pytest.fixture(scope="module")
def coarse():
    return mesh.reference_geometry(mesh.default_sphere(0.3))


@pytest.fixture(scope="module")
def fine():
    return mesh.reference_geometry(mesh.default_sphere(0.15))


@pytest.fixture(scope="module")
def jitted():
    return {
        "forces": jax.jit(he.forces),
        "closed": jax.jit(he.forces_closed_form),
        "energy": jax.jit(he.total_energy),
        "taylor": jax.jit(he.taylor_deformation),
    }


# ------------------------------------------------------------------------------------------ materials


def test_material_constants():
    m = he.MooneyRivlin(E=1.0, nu=0.48, w=0.25)
    # spec §1.3: μ/E = 0.337838, κ/E = 8.33333, κ/μ = 24.6667 at ν = 0.48 (printed to 6 digits)
    assert float(m.mu) == pytest.approx(0.337838, abs=5e-7)
    assert float(m.kappa) == pytest.approx(8.33333, abs=5e-6)
    assert float(m.kappa / m.mu) == pytest.approx(24.6667, abs=5e-5)
    assert float(m.mu1) == pytest.approx(0.25 * float(m.mu), abs=0, rel=1e-15)
    assert float(m.mu2) == pytest.approx(0.75 * float(m.mu), abs=0, rel=1e-15)
    for nu, ratio in ((0.45, 9.667), (0.49, 49.667), (0.499, 499.67)):
        mat = he.NeoHookean(E=3.0, nu=nu)
        assert float(mat.kappa / mat.mu) == pytest.approx(ratio, abs=5e-3)
        assert float(mat.w) == 1.0 and float(mat.mu2) == 0.0


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [({"E": -1.0}, "'E'"), ({"nu": 0.5}, "'nu'"), ({"nu": -1.0}, "'nu'"), ({"w": 1.5}, "'w'")],
)
def test_material_bad_input(kwargs, name):
    with pytest.raises(ValueError, match=name):
        he.MooneyRivlin(**kwargs)


# --------------------------------------------------------------------------------- §9.1.1 rigid motion


@pytest.mark.slow
def test_identity_and_rigid_motion(coarse, jitted):
    rng = np.random.default_rng(1)
    X = coarse.points
    mat = he.MooneyRivlin(E=1.0, nu=0.48, w=0.5)
    F1 = jnp.eye(3)[None]
    assert float(he.energy_density(mat, F1)[0]) == 0.0
    np.testing.assert_array_equal(np.asarray(he.cauchy_stress(mat, F1)), 0.0)
    np.testing.assert_allclose(jitted["forces"](X, coarse, mat), 0.0, atol=1e-15)
    h = 0.3
    for _ in range(3):
        Q, t = random_rotation(rng), rng.normal(size=3)
        Y = X @ Q.T + t
        # spec §9.1.1: U = 0 and |f| < 1e-12 E h² (round-off of F ~ 1e-16 times κ ~ 8 E)
        assert abs(float(jitted["energy"](Y, coarse, mat))) < 1e-12
        assert float(jnp.max(jnp.abs(jitted["forces"](Y, coarse, mat)))) < 1e-12 * h**2
        assert float(jnp.max(jnp.abs(jitted["closed"](Y, coarse, mat)))) < 1e-12 * h**2
        assert float(he.volume(Y, coarse)) == pytest.approx(float(jnp.sum(coarse.volume)), abs=0, rel=1e-13)


# ---------------------------------------------------------------------- §9.1.2 forces, FD, net torque


@pytest.fixture(scope="module")
def deformed(coarse):
    """A large random deformation with per-element materials (nucleus-like random field of E and w)."""
    rng = np.random.default_rng(2)
    X = np.asarray(coarse.points)
    A = np.array([[1.3, 0.2, 0.0], [-0.1, 0.85, 0.15], [0.05, 0.0, 0.9]])
    Y = X @ A.T + 0.02 * rng.normal(size=X.shape)
    n = coarse.n_tetrahedra
    mat = he.MooneyRivlin(E=rng.uniform(1.0, 10.0, n), nu=0.48, w=rng.uniform(0.0, 1.0, n))
    assert not bool(jnp.any(he.inverted_elements(Y, coarse)))
    return jnp.asarray(Y), mat


def test_forces_match_finite_differences(coarse, deformed, jitted):
    Y, mat = deformed
    f = jitted["forces"](Y, coarse, mat)
    rng = np.random.default_rng(3)
    eps = 1e-6
    for _ in range(4):
        v = rng.normal(size=Y.shape)
        w_plus = float(jitted["energy"](Y + eps * v, coarse, mat))
        w_minus = float(jitted["energy"](Y - eps * v, coarse, mat))
        fd = -(w_plus - w_minus) / (2 * eps)
        # central difference: truncation ~ eps² W''' ~ 1e-12 relative, cancellation ~ 1e-16 W / eps ~ 1e-9
        assert float(jnp.sum(f * v)) == pytest.approx(fd, abs=0, rel=1e-6)


@pytest.mark.slow
def test_forces_match_finite_differences_single_tetrahedron(jitted):
    """Spec §9.1.2 literally: random F on one tetrahedron, every force component against −∂(V0 U)/∂y."""
    rng = np.random.default_rng(4)
    X = np.array([[0.1, 0.0, 0.0], [1.0, 0.2, 0.0], [0.0, 0.9, 0.1], [0.2, 0.1, 1.1]])
    g = mesh.reference_geometry(mesh.from_arrays(X, [[0, 1, 2, 3]]))
    X = np.asarray(g.points)
    for w in (1.0, 0.5, 0.0):
        mat = he.MooneyRivlin(E=1.7, nu=0.45, w=w)
        Y = X @ random_F(rng, 1)[0].T + rng.normal(size=3)
        f = np.asarray(he.forces(Y, g, mat))
        fd = np.zeros_like(f)
        eps = 1e-6
        for a in range(4):
            for i in range(3):
                d = np.zeros_like(Y)
                d[a, i] = eps
                up, down = jitted["energy"](Y + d, g, mat), jitted["energy"](Y - d, g, mat)
                fd[a, i] = -(float(up) - float(down)) / (2 * eps)
        np.testing.assert_allclose(f, fd, rtol=1e-6, atol=1e-8 * np.max(np.abs(f)))
        np.testing.assert_allclose(he.forces_closed_form(Y, g, mat), f, rtol=1e-10, atol=1e-14)


def test_closed_form_equals_autodiff_and_momentum_balance(coarse, deformed, jitted):
    Y, mat = deformed
    f = jitted["forces"](Y, coarse, mat)
    f_cf = jitted["closed"](Y, coarse, mat)
    scale = float(jnp.max(jnp.abs(f)))
    # two evaluations of the same expression in a different order: round-off only
    assert float(jnp.max(jnp.abs(f - f_cf))) < 1e-12 * scale
    # Σ f = 0 and Σ y × f = 0 (spec §9.1.2): exact up to accumulation over 898 tets (~1e-16 · n · |f|)
    assert float(jnp.max(jnp.abs(jnp.sum(f, axis=0)))) < 1e-12 * scale
    torque = jnp.sum(jnp.cross(Y, f), axis=0)
    assert float(jnp.max(jnp.abs(torque))) < 1e-12 * scale
    assert float(jnp.max(jnp.abs(jnp.sum(jnp.cross(Y, f_cf), axis=0)))) < 1e-12 * scale


def test_energy_scalings(coarse, deformed, jitted):
    """U is linear in E at fixed (ν, w), and forces scale as L² for a mesh scaled by L (spec §9.5)."""
    Y, mat = deformed
    W = float(jitted["energy"](Y, coarse, mat))
    doubled = he.MooneyRivlin(E=2.0 * mat.E, nu=mat.nu, w=mat.w)
    assert float(jitted["energy"](Y, coarse, doubled)) == pytest.approx(2.0 * W, abs=0, rel=1e-14)
    dW_dE = jax.grad(lambda E: he.total_energy(Y, coarse, he.MooneyRivlin(E, mat.nu, mat.w)))(mat.E)
    assert float(jnp.sum(dW_dE * mat.E)) == pytest.approx(W, abs=0, rel=1e-12)
    L = 7.5e-6
    big = mesh.reference_geometry(mesh.default_sphere(0.3).scaled(L))
    np.testing.assert_allclose(
        jitted["forces"](Y * L, big, mat), L**2 * jitted["forces"](Y, coarse, mat), rtol=1e-9, atol=1e-22
    )


@pytest.mark.slow
def test_vmap_over_materials(coarse, deformed, jitted):
    Y, _ = deformed
    Es = jnp.array([1.0, 2.0, 4.0])
    energies = jax.vmap(lambda E: he.total_energy(Y, coarse, he.MooneyRivlin(E, 0.48, 0.5)))(Es)
    single = float(jitted["energy"](Y, coarse, he.MooneyRivlin(1.0, 0.48, 0.5)))
    np.testing.assert_allclose(energies, Es * single, rtol=1e-13)
    fv = jax.vmap(lambda w: he.forces(Y, coarse, he.MooneyRivlin(1.0, 0.48, w)))(jnp.array([0.0, 1.0]))
    np.testing.assert_allclose(
        fv[1], jitted["forces"](Y, coarse, he.NeoHookean(1.0, 0.48)), rtol=1e-12, atol=1e-15
    )


@pytest.mark.slow
def test_check_grads_energy_density():
    """Second-order autodiff (what Hessian-vector products use) against finite differences."""
    from jax.test_util import check_grads

    rng = np.random.default_rng(5)
    F = jnp.asarray(random_F(rng, 4))
    mat = he.MooneyRivlin(E=jnp.array([1.0, 2.0, 3.0, 4.0]), nu=0.48, w=jnp.array([0.0, 0.3, 0.7, 1.0]))
    check_grads(jax.jit(lambda F: jnp.sum(he.energy_density(mat, F))), (F,), order=2, modes=("rev",))
    energy = jax.jit(lambda E, nu, w: jnp.sum(he.energy_density(he.MooneyRivlin(E, nu, w), F)))
    check_grads(energy, (2.0, 0.45, 0.4), order=1, modes=("rev",))


# -------------------------------------------------------------------------------- §9.1.3 stress


@jax.jit
def _stress_forms(mat, F):
    P_ad = jax.vmap(jax.grad(lambda F: he.energy_density(mat, F)))(F)
    return P_ad, he.first_piola_kirchhoff(mat, F), he.cauchy_stress(mat, F)


_energy_density = jax.jit(he.energy_density)


@pytest.mark.parametrize("w", [1.0, 0.5, 0.25, 0.0])
def test_cauchy_stress_identity(w):
    rng = np.random.default_rng(6)
    F = jnp.asarray(random_F(rng, 20))
    mat = he.MooneyRivlin(E=2.3, nu=0.47, w=w)
    P_ad, P_cf, sigma = _stress_forms(mat, F)
    J = jnp.linalg.det(F)[:, None, None]
    sigma_ad = P_ad @ jnp.swapaxes(F, -1, -2) / J
    scale = float(jnp.max(jnp.abs(sigma)))
    # three different evaluations of the same tensor: round-off (κ J^(−7/3) terms up to ~1e3)
    assert float(jnp.max(jnp.abs(P_cf - P_ad))) < 1e-12 * max(scale, 1.0)
    assert float(jnp.max(jnp.abs(sigma - sigma_ad))) < 1e-12 * max(scale, 1.0)
    assert float(jnp.max(jnp.abs(sigma - jnp.swapaxes(sigma, -1, -2)))) < 1e-13 * max(scale, 1.0)
    # autodiff-independent: central differences of U in F for one matrix (spec: 1e-8 with FD)
    F0 = np.asarray(F[0])
    fd = np.zeros((3, 3))
    eps = 1e-6
    for i in range(3):
        for j in range(3):
            d = np.zeros((3, 3))
            d[i, j] = eps
            up = float(_energy_density(mat, jnp.asarray(F0 + d)))
            down = float(_energy_density(mat, jnp.asarray(F0 - d)))
            fd[i, j] = (up - down) / (2 * eps)
    np.testing.assert_allclose(fd @ F0.T / np.linalg.det(F0), sigma[0], atol=1e-7 * max(scale, 1.0))


# ------------------------------------------------------------------------------ §9.1.4 linear limit


@jax.jit
def _uniaxial_stress_state(mat, strain):
    """Newton on σ22(λ) = 0 for F = diag(1 + ε, λ, λ): the uniaxial-stress state; returns (λ, σ)."""

    def lateral_stress(lam):
        return he.cauchy_stress(mat, jnp.diag(jnp.stack([1.0 + strain, lam, lam])))[1, 1]

    lam = 1.0 - mat.nu * strain
    for _ in range(4):
        lam = lam - lateral_stress(lam) / jax.grad(lateral_stress)(lam)
    return lam, he.cauchy_stress(mat, jnp.diag(jnp.stack([1.0 + strain, lam, lam])))


@pytest.mark.slow
@pytest.mark.parametrize("w", [1.0, 0.5, 0.0])
@pytest.mark.parametrize("nu", [0.3, 0.48])
def test_linear_limit_recovers_E_and_nu(w, nu):
    E, strain = 3.0, 1e-5
    lam, sigma = _uniaxial_stress_state(he.MooneyRivlin(E=E, nu=nu, w=w), jnp.asarray(strain))
    assert abs(float(sigma[2, 2])) < 1e-14 * E and abs(float(sigma[1, 1])) < 1e-14 * E
    # second-order terms are O(strain) = 1e-5 relative; spec §9.1.4 asks for 1e-4
    assert float(sigma[0, 0]) / strain == pytest.approx(E, abs=0, rel=1e-4)
    assert -(float(lam) - 1.0) / strain == pytest.approx(nu, abs=0, rel=1e-4)


# --------------------------------------------------------------------------- §9.1.5 thesis eq 3.40


@pytest.mark.parametrize(("w", "expected"), [(1.0, 0.880000), (0.6, 0.785141), (0.0, 0.642852)])
def test_incompressible_diagonal_stretch(w, expected):
    alpha = jnp.array([1.3, 0.9, 1.0 / 1.17])
    sigma = he.cauchy_stress(material_mu1(w), jnp.diag(alpha))
    assert float(sigma[0, 0] - sigma[1, 1]) == pytest.approx(expected, abs=5e-7)  # printed to 6 digits
    a = np.asarray(alpha)
    for i, j in ((0, 1), (1, 2), (2, 0)):  # thesis 3.40 for every pair
        exact = w * (a[i] ** 2 - a[j] ** 2) + (1 - w) * (1 / a[j] ** 2 - 1 / a[i] ** 2)
        assert float(sigma[i, i] - sigma[j, j]) == pytest.approx(exact, abs=1e-13)


@pytest.mark.slow
def test_deviatoric_stress_matches_roscoe_module():
    """Independent implementation: roscoe.elastic_stresses (deviatoric σ_ii/µ of diag(α), α1α2α3 = 1)."""
    from jaxprint import roscoe

    rng = np.random.default_rng(9)
    for w in (0.0, 0.3, 1.0):
        a12 = rng.uniform(0.6, 1.8, size=(5, 2))
        alpha = np.column_stack([a12, 1.0 / a12.prod(axis=1)])
        sigma = he.cauchy_stress(material_mu1(w), jnp.asarray(np.stack([np.diag(a) for a in alpha])))
        diag = np.diagonal(np.asarray(sigma), axis1=1, axis2=2)
        deviatoric = diag - diag.mean(axis=1, keepdims=True)
        np.testing.assert_allclose(deviatoric, roscoe.elastic_stresses(alpha, w), atol=1e-12)


# ---------------------------------------------------------------------------- §9.1.6 σ_vM table

#: spec §9.1.6: σ_vM/μ, rows D = 0.1, 0.3, 0.5, columns w = 1, 0.75, 0.5, 0.25, 0
TABLE_OBLATE = [
    [0.3779, 0.3914, 0.4049, 0.4185, 0.4320],
    [1.0728, 1.2098, 1.3469, 1.4839, 1.6209],
    [1.8490, 2.3482, 2.8475, 3.3467, 3.8460],
]
TABLE_PROLATE = [
    [0.4320, 0.4185, 0.4049, 0.3914, 0.3779],
    [1.6209, 1.4839, 1.3469, 1.2098, 1.0728],
    [3.8460, 3.3467, 2.8475, 2.3482, 1.8490],
]
TABLE_SHEAR = [
    [0.3505, 0.3501, 0.3499, 0.3501, 0.3505],
    [1.1590, 1.1463, 1.1420, 1.1463, 1.1590],
    [2.4037, 2.3333, 2.3094, 2.3333, 2.4037],
]


def _stretches(kind: str, D: float) -> np.ndarray:
    f = (1 + D) / (1 - D)
    if kind == "oblate":
        a = f ** (1 / 3)
        return np.array([a, a, a**-2])
    if kind == "prolate":
        a = f ** (-1 / 3)
        return np.array([a, a, a**-2])
    a = f**0.5
    return np.array([a, 1 / a, 1.0])


@pytest.mark.parametrize(
    ("kind", "table"), [("oblate", TABLE_OBLATE), ("prolate", TABLE_PROLATE), ("shear", TABLE_SHEAR)]
)
def test_von_mises_table(kind, table):
    Ds = np.array([0.1, 0.3, 0.5])
    F = jnp.asarray(np.stack([np.diag(_stretches(kind, D)) for D in Ds]))
    for col, w in enumerate(W_VALUES):
        vm = he.von_mises(he.cauchy_stress(material_mu1(w), F))
        # the table is printed to 4 decimals: |error| <= 5e-5 plus round-off
        np.testing.assert_allclose(vm, np.array(table)[:, col], atol=5.01e-5)
        if kind == "shear":  # thesis eq 3.53 (closed form, correct as printed)
            a2 = np.array([_stretches("shear", D)[0] ** 2 for D in Ds])
            exact = np.sqrt(
                (1 - a2) ** 2
                + (1 / a2 - 1) ** 2
                + (1 - a2) * (1 / a2 - 1)
                - w * (1 - w) * (a2 + 1 / a2 - 2) ** 2
            )
            np.testing.assert_allclose(vm, exact, rtol=1e-13)
        else:  # thesis eq 3.49
            a = np.array([_stretches(kind, D)[0] for D in Ds])
            exact = np.abs(w * (a**2 - a**-4) + (1 - w) * (a**4 - a**-2))
            np.testing.assert_allclose(vm, exact, rtol=1e-13)


def test_von_mises_small_D_slopes_and_gradient():
    D = 1e-6
    for kind, slope in (("oblate", 4.0), ("prolate", 4.0), ("shear", 2.0 * math.sqrt(3.0))):
        F = jnp.diag(jnp.asarray(_stretches(kind, D)))
        vm = float(he.von_mises(he.cauchy_stress(material_mu1(0.5), F)))
        assert vm / D == pytest.approx(slope, abs=0, rel=1e-5)  # O(D) corrections
    g = jax.grad(lambda s: he.von_mises(s))(jnp.zeros((3, 3)))
    assert bool(jnp.all(jnp.isfinite(g)))
    assert float(he.von_mises(jnp.eye(3) * 5.0)) == 0.0  # pure pressure has no von Mises stress


def test_cell_stress_homogeneous(coarse):
    F = np.diag([1.2, 0.95, 0.9])
    F[0, 1] = 0.1
    Y = np.asarray(coarse.points) @ F.T
    mat = he.MooneyRivlin(E=1.0, nu=0.48, w=0.5)
    expected = float(he.von_mises(he.cauchy_stress(mat, jnp.asarray(F))))
    for weighting in ("reference", "current"):
        assert float(he.cell_stress(Y, coarse, mat, weighting=weighting)) == pytest.approx(
            expected, abs=0, rel=1e-12
        )
    with pytest.raises(ValueError, match="weighting"):
        he.cell_stress(Y, coarse, mat, weighting="deformed")


# ------------------------------------------------------------------------------ §9.2 Taylor deformation


@pytest.mark.slow
@pytest.mark.parametrize(
    "stretch", [(1.0, 1.0, 1.0), (1.2, 0.9129, 0.9129), (1.5, 1.0, 0.6667), (0.8, 1.1, 1.3)]
)
def test_taylor_deformation_affine(fine, jitted, stretch):
    s = np.array(stretch)
    rng = np.random.default_rng(7)
    Q = random_rotation(rng)
    stretched = np.asarray(fine.points) * s
    D = float(jitted["taylor"](stretched, fine))
    exact = (s.max() - s.min()) / (s.max() + s.min())
    assert abs(D - exact) <= 2e-4  # spec §9.2 on the h = 0.15 mesh
    # a rigid motion of the deformed cell changes nothing (inertia about the centre of mass; round-off)
    moved = stretched @ Q.T + np.array([3.0, -2.0, 1.0])
    assert float(jitted["taylor"](moved, fine)) == pytest.approx(D, abs=1e-12)
    a = np.asarray(he.semi_axes(moved, fine))
    # point-mass inertia of a faceted sphere (0.8 % less volume at h = 0.15): semi-axes ~0.5 % small (§3.1)
    np.testing.assert_allclose(a, np.sort(s), rtol=0.012)
    assert np.all(a < np.sort(s))


def test_taylor_undeformed_and_gradient(fine, jitted):
    taylor = jitted["taylor"]
    assert float(taylor(fine.points, fine)) < 2e-4
    rng = np.random.default_rng(8)
    Y = np.asarray(fine.points) * np.array([1.1, 1.0, 0.95]) + 1e-3 * rng.normal(size=fine.points.shape)
    g = jax.jit(jax.grad(he.taylor_deformation))(jnp.asarray(Y), fine)
    assert bool(jnp.all(jnp.isfinite(g)))
    v = rng.normal(size=Y.shape)
    eps = 1e-6
    fd = (float(taylor(Y + eps * v, fine)) - float(taylor(Y - eps * v, fine))) / (2 * eps)
    assert float(jnp.sum(g * v)) == pytest.approx(fd, abs=0, rel=1e-6)


def test_strain_measures(coarse):
    X = np.asarray(coarse.points)
    Y = X * np.array([1.3, 0.9, 0.8])
    # oracle: brute-force maximum over all vertex pairs in numpy (the surface hull contains the maximiser)
    brute = np.sqrt(np.max(np.sum((Y[:, None] - Y[None]) ** 2, axis=-1)))
    assert float(he.max_diameter(Y, coarse)) == pytest.approx(brute, abs=0, rel=1e-14)
    assert float(he.net_strain(Y, coarse, 2.0)) == pytest.approx((brute - 2.0) / 2.0, abs=0, rel=1e-13)
    np.testing.assert_allclose(he.extents(Y, coarse), np.ptp(Y, axis=0), rtol=1e-15)
    ex, er = he.bullet_strains(Y, coarse, 1.0, axis=0)
    assert float(ex) == pytest.approx(np.ptp(Y[:, 0]) / 2.0) and float(er) == pytest.approx(
        np.ptp(Y[:, 1]) / 2.0
    )
    assert float(he.compression_ratio(1.5, 1.0)) == pytest.approx(0.25)
    with pytest.raises(ValueError, match="reference_diameter"):
        he.net_strain(Y, coarse, 0.0)


# ---------------------------------------------------------------------------- §9.3 homogeneous equivalent

#: spec §8.3 (pub4 eq 2): E_eff/E_c for γ in (0, 2, 5, 10, 20) and λ = 0.1 ... 0.9, printed to 3 decimals
TABLE_EQ2 = {
    0: [0.999, 0.992, 0.973, 0.936, 0.875, 0.784, 0.657, 0.488, 0.271],
    2: [1.001, 1.008, 1.027, 1.064, 1.125, 1.216, 1.343, 1.512, 1.729],
    5: [1.004, 1.032, 1.108, 1.256, 1.500, 1.864, 2.372, 3.048, 3.916],
    10: [1.009, 1.072, 1.243, 1.576, 2.125, 2.944, 4.087, 5.608, 7.561],
    20: [1.019, 1.152, 1.513, 2.216, 3.375, 5.104, 7.517, 10.728, 14.851],
}


def test_nucleus_equivalent_modulus_table():
    lam = jnp.linspace(0.1, 0.9, 9)
    for gamma, row in TABLE_EQ2.items():
        np.testing.assert_allclose(he.nucleus_equivalent_modulus(1.0, gamma, lam), row, atol=5.01e-4)
    for gamma, value in ((10, 2.125), (2, 1.125), (20, 3.375)):
        assert float(he.nucleus_equivalent_modulus(200.0, gamma, 0.5)) == pytest.approx(
            200.0 * value, abs=0, rel=1e-15
        )
    with pytest.raises(ValueError, match="radius_ratio"):
        he.nucleus_equivalent_modulus(1.0, 2.0, 1.5)


def test_homogeneous_equivalent_on_meshes(fine):
    inc = mesh.default_sphere_with_inclusion(0.15)
    g = mesh.reference_geometry(inc)
    E = he.per_region(g, (1.0, 10.0))
    fraction = float(jnp.sum(jnp.where(g.region == 1, g.volume, 0.0)) / jnp.sum(g.volume))
    # eq 3 on the mesh is eq 2 with the mesh's volume fraction (exact), close to λ³ = 1/8 (faceting, §10.12)
    assert float(he.homogeneous_equivalent_modulus(g, E)) == pytest.approx(1 + 9 * fraction, abs=0, rel=1e-14)
    assert float(he.homogeneous_equivalent_modulus(g, E)) == pytest.approx(2.125, abs=0, rel=0.02)
    # random U[1, 10] per tetrahedron: expectation 5.5; std of the volume-weighted mean = (9/√12)·|V|₂/ΣV
    rng = np.random.default_rng(12195)
    gamma = rng.uniform(1.0, 10.0, fine.n_tetrahedra)
    V = np.asarray(fine.volume)
    sd = 9.0 / math.sqrt(12.0) * np.sqrt(np.sum(V**2)) / np.sum(V)
    assert abs(float(he.homogeneous_equivalent_modulus(fine, gamma)) - 5.5) < 4.0 * sd
    assert sd < 0.05


# ------------------------------------------------------------------------------------- hard cases


@pytest.mark.parametrize("nu", [0.45, 0.49, 0.499])
@pytest.mark.parametrize("w", [0.0, 0.5, 1.0])
def test_hard_parameters_finite(nu, w):
    F = jnp.stack([jnp.diag(jnp.array(s)) for s in ([3.0, 0.58, 0.58], [0.2, 2.2, 2.2], [5.0, 1.0, 0.2])])
    F = F.at[2, 0, 1].set(2.0)  # plus a large shear
    U, P, sigma, grads = _hard_case(F, jnp.asarray(nu), jnp.asarray(w))
    for value in (U, P, sigma, *grads):
        assert bool(jnp.all(jnp.isfinite(value)))
    assert bool(jnp.all(U > 0))


@jax.jit
def _hard_case(F, nu, w):
    mat = he.MooneyRivlin(E=1.0, nu=nu, w=w)
    U = he.energy_density(mat, F)
    P = jax.vmap(jax.grad(lambda F: he.energy_density(mat, F)))(F)
    grads = jax.grad(lambda p: jnp.sum(he.energy_density(he.MooneyRivlin(*p), F)))((1.0, nu, w))
    return U, P, he.cauchy_stress(mat, F), grads


@pytest.mark.slow
@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.lists(st.floats(-3.0, 3.0), min_size=9, max_size=9), st.floats(0.0, 1.0), st.floats(0.0, 0.499))
def test_any_F_gives_no_nan(entries, w, nu):
    """Every F (including det F <= 0): energy is finite or +inf, never NaN; the gradient is finite."""
    F = jnp.asarray(np.array(entries).reshape(3, 3))
    mat = he.MooneyRivlin(E=1.0, nu=nu, w=w)
    U, P, P_cf, vm = _energy_and_grad(mat, F)
    assert not bool(jnp.isnan(U)) and bool(U >= -1e-12)  # U >= 0 up to round-off of I − 3, K − 3
    assert bool(jnp.all(jnp.isfinite(P))) and bool(jnp.all(jnp.isfinite(P_cf)))
    assert not bool(jnp.isnan(vm))


@jax.jit
def _energy_and_grad(mat, F):
    U, P = jax.value_and_grad(lambda F: he.energy_density(mat, F))(F)
    return U, P, he.first_piola_kirchhoff(mat, F), he.von_mises(he.cauchy_stress(mat, F))


def _single_tet():
    X = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    return mesh.reference_geometry(mesh.from_arrays(X, [[0, 1, 2, 3]]))


@pytest.mark.slow
def test_inverted_element_single_tetrahedron():
    g = _single_tet()
    X = np.asarray(g.points)
    mat = he.MooneyRivlin(E=1.0, nu=0.48, w=0.5)
    apex = int(np.asarray(g.tetrahedra)[0, 0])
    for height in (-0.3, 0.0):  # inverted and collapsed (J = 0, F singular)
        Y = X.copy()
        Y[apex] = [height, 0.2, 0.2]  # move a vertex through (onto) the opposite face x = 0
        assert bool(he.inverted_elements(Y, g)[0])
        assert float(he.total_energy(Y, g, mat)) == math.inf
        f = he.forces(Y, g, mat)
        assert bool(jnp.all(jnp.isfinite(f)))
        np.testing.assert_allclose(f, he.forces_closed_form(Y, g, mat), atol=1e-13)
        # the remaining volumetric force un-inverts: moving along f increases J
        dJ = jax.grad(lambda y: jnp.sum(he.jacobians(y, g)))(jnp.asarray(Y))
        assert float(jnp.sum(f * dJ)) > 0
        assert float(he.cell_stress(Y, g, mat)) == math.inf
        with pytest.raises(ValueError, match=r"element 0 has J = "):
            he.check_mesh_state(Y, g, throw=True)


def test_inverted_elements_on_mesh(coarse):
    X = np.asarray(coarse.points)
    Y = X.copy()
    interior = np.setdiff1d(np.arange(X.shape[0]), np.asarray(coarse.surface_vertices))[0]
    Y[interior] += np.array([0.5, 0.0, 0.0])  # far beyond its neighbours: some incident tets invert
    # numpy oracle: signed volumes from the current edge matrices
    y = Y[np.asarray(coarse.tetrahedra)]
    det = np.linalg.det(np.transpose(y[:, :3] - y[:, 3:4], (0, 2, 1)))
    expected = np.flatnonzero(det <= 0)
    assert expected.size > 0
    state = he.check_mesh_state(Y, coarse)
    np.testing.assert_array_equal(np.flatnonzero(np.asarray(state.inverted)), expected)
    assert int(state.n_inverted) == expected.size and int(state.worst_element) == int(np.argmin(det))
    with pytest.raises(ValueError, match=rf"element {int(np.argmin(det))} has J = -"):
        he.check_mesh_state(Y, coarse, throw=True)
    f = he.forces(Y, coarse, he.NeoHookean(1.0, 0.48))
    assert bool(jnp.all(jnp.isfinite(f)))
    # Hessian-vector products (Newton-Krylov solvers) stay finite too
    hvp = jax.jvp(
        lambda y: he.forces(y, coarse, he.NeoHookean(1.0, 0.48)), (jnp.asarray(Y),), (jnp.ones_like(Y),)
    )[1]
    assert bool(jnp.all(jnp.isfinite(hvp)))
    with pytest.raises(Exception, match="inverted"):
        jax.jit(lambda y: he.check_mesh_state(y, coarse, throw=True).min_jacobian)(
            jnp.asarray(Y)
        ).block_until_ready()
    ok = jax.jit(lambda y: he.check_mesh_state(y, coarse, throw=True).min_jacobian)(jnp.asarray(X))
    assert float(ok) == pytest.approx(1.0, abs=0, rel=1e-12)


@pytest.mark.slow
def test_dtype_follows_the_positions():
    """The dtype policy: float32 positions and a float32 reference geometry give float32 energies and forces
    (under x64); the float32 forces agree with float64 to float32 precision (1e-3 relative to the largest force
    for a 10 % stretch: the tetrahedral sums lose ~3 digits of cancellation in float32)."""
    sphere = mesh.default_sphere(0.3)
    geometry32 = mesh.reference_geometry(sphere, dtype=jnp.float32)
    assert geometry32.inverse_shape.dtype == jnp.float32
    geometry64 = mesh.reference_geometry(sphere)
    assert geometry64.inverse_shape.dtype == jnp.float64
    material = he.MooneyRivlin(E=jnp.float32(1000.0), nu=jnp.float32(0.45), w=jnp.float32(0.7))
    positions = np.asarray(sphere.points) * np.array([1.1, 1.0, 1.0 / 1.1])
    f32 = he.forces(positions.astype(np.float32), geometry32, material)
    assert f32.dtype == jnp.float32
    assert he.total_energy(jnp.asarray(positions, jnp.float32), geometry32, material).dtype == jnp.float32
    f64 = he.forces(positions, geometry64, he.MooneyRivlin(E=1000.0, nu=0.45, w=0.7))
    assert f64.dtype == jnp.float64
    scale = float(jnp.max(jnp.abs(f64)))
    assert float(jnp.max(jnp.abs(f32 - f64))) < 1e-3 * scale
