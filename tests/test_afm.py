"""AFM compression / indentation simulation (jaxprint.afm) against the oracles of spec §5, §9.4–9.5b.

Meshes: the cached unit spheres of jaxprint.mesh (h = 0.3: 898 tetrahedra, h = 0.2: 2694, made by gmsh 4.15.2
like the spec's reference runs) and the cached nucleus cell (λ = 0.5, h = 0.2). The h = 0.15 (6039-tet) table
of spec §9.5 is checked against the cached master curves in tests/test_fit_afm.py (they are that mesh's runs).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxprint import afm, hyperelastic, mesh

NU = 0.48
#: spec §9.5 mesh-sensitivity row for h = 0.2 (2694 tetrahedra), w = 1, ν = 0.48: f = F/(E R²)
SPEC_H02 = {0.05: 0.0275, 0.1: 0.0751, 0.2: 0.2293, 0.3: 0.4705, 0.5: 1.484}
DEFORMATIONS = (0.05, 0.1, 0.2, 0.3, 0.4, 0.5)


@pytest.fixture(scope="module")
def coarse():
    return mesh.default_sphere(0.2)


@pytest.fixture(scope="module")
def curves(coarse):
    """w = 1 and w = 0.25 compression of the h = 0.2 sphere (R = 1, E = 1)."""
    return {
        w: afm.compress(coarse, hyperelastic.MooneyRivlin(1.0, NU, w), DEFORMATIONS, keep_positions=False)
        for w in (1.0, 0.25)
    }


# ---------------------------------------------------------------------------------------------- Hertz


def test_hertz_two_plate_prefactor_and_spec_numbers():
    # spec §9.4: F/(E R²) = 1.73250 ε^1.5 at ν = 0.48, tabulated to the printed digits
    assert float(afm.hertz_prefactor(0.48)) == pytest.approx(1.73250, abs=5e-6)
    table = {
        0.01: 0.001733,
        0.02: 0.004900,
        0.05: 0.019370,
        0.1: 0.054787,
        0.2: 0.154960,
        0.3: 0.284679,
        0.5: 0.612532,
    }
    got = np.asarray(afm.hertz_two_plate(np.array(list(table)), 1.0, 0.48, 1.0))
    np.testing.assert_allclose(got, list(table.values()), atol=5e-7)  # half a unit of the 6th printed digit
    # spec §5.3 experimental cases: prefactors in nN (E R² · 1.7325)
    assert float(afm.hertz_two_plate(1.0, 180.0, 0.48, 8.6e-6)) * 1e9 == pytest.approx(23.06, abs=0.005)
    assert float(afm.hertz_two_plate(0.1, 180.0, 0.48, 8.6e-6)) * 1e9 == pytest.approx(0.729, abs=5e-4)
    # spec §5.3 prints 8.16 nN at ε = 0.5, but its own 23.06 nN · 0.5^1.5 = 8.153: the spec's value is a
    # rounding slip (trusting the check), so 8.15 to its printed digits
    assert float(afm.hertz_two_plate(0.5, 180.0, 0.48, 8.6e-6)) * 1e9 == pytest.approx(8.15, abs=5e-3)
    assert float(afm.hertz_two_plate(1.0, 1000.0, 0.48, 15e-6)) * 1e9 == pytest.approx(389.8, abs=0.05)
    assert float(afm.hertz_two_plate(0.2, 1000.0, 0.48, 15e-6)) * 1e9 == pytest.approx(34.9, abs=0.05)
    assert float(afm.hertz_two_plate(1.0, 2250.0, 0.48, 15e-6)) * 1e9 == pytest.approx(877, abs=0.5)
    assert float(afm.hertz_two_plate(-0.1, 1.0, 0.48, 1.0)) == 0.0


def test_hertz_probe_spec_numbers_and_inverse():
    # spec §5.4: R = 40 µm, R_p = 26.5 µm, E = 580 Pa, ν = 0.48, rigid probe: N = 4.0118 δ^1.5 (SI)
    R, Rp = 40e-6, 26.5e-6
    assert float(afm.hertz_sphere(1.0, 580.0, 0.48, R, Rp)) == pytest.approx(4.0118, abs=5e-5)
    assert float(afm.hertz_sphere(1.0, 480.0, 0.48, R, Rp)) == pytest.approx(3.3201, abs=5e-5)
    assert float(afm.hertz_sphere(1.0, 680.0, 0.48, R, Rp)) == pytest.approx(4.7035, abs=5e-5)
    nN = {1e-6: 4.01, 2e-6: 11.35, 5e-6: 44.9, 10e-6: 126.9}
    for depth, value in nN.items():
        assert float(afm.hertz_sphere(depth, 580.0, 0.48, R, Rp)) * 1e9 == pytest.approx(
            value, abs=0, rel=2e-3
        )
    # S-3 inverts S-4 exactly; also with an elastic probe
    depth = np.geomspace(1e-8, 1e-5, 7)
    for kwargs in ({}, {"probe_E": 2e3, "probe_nu": 0.3}):
        force = afm.hertz_sphere(depth, 580.0, 0.48, R, Rp, **kwargs)
        back = afm.hertz_sphere_approach(force, 580.0, 0.48, R, Rp, **kwargs)
        np.testing.assert_allclose(back, depth, rtol=1e-12)


def test_hertz_indentation_series_contacts():
    # with the bottom contact, the probe displacement is the sum of both Hertz approaches at the same force
    R, Rp, E = 1.0, 0.6625, 1.0
    depth = np.array([0.01, 0.05, 0.1])
    force = afm.hertz_indentation(depth, E, NU, R, Rp, bottom_contact=True)
    top = afm.hertz_sphere_approach(force, E, NU, R, Rp)
    bottom = afm.hertz_sphere_approach(force, E, NU, R, None)
    np.testing.assert_allclose(top + bottom, depth, rtol=1e-12)
    np.testing.assert_allclose(
        afm.hertz_indentation(depth, E, NU, R, Rp), afm.hertz_sphere(depth, E, NU, R, Rp)
    )


def test_hertz_jit_grad_finite_at_zero():
    g = jax.grad(lambda d: afm.hertz_two_plate(d, 1.0, NU, 1.0))
    assert float(g(0.0)) == 0.0 and np.isfinite(float(g(0.1)))
    # dF/dε = 1.5 c ε^0.5
    assert float(jax.jit(g)(0.04)) == pytest.approx(1.5 * 1.7325 * 0.2, abs=0, rel=1e-4)
    gs = jax.grad(lambda d: afm.hertz_indentation(d, 1.0, NU, 1.0, 0.5, bottom_contact=True))
    assert float(gs(0.0)) == 0.0
    assert np.all(np.isfinite(np.asarray(jax.vmap(gs)(jnp.linspace(0.0, 0.1, 5)))))


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: afm.hertz_two_plate(0.1, -1.0, NU, 1.0), "'E'"),
        (lambda: afm.hertz_two_plate(0.1, 1.0, 0.6, 1.0), "'nu'"),
        (lambda: afm.hertz_sphere(0.1, 1.0, NU, 1.0, probe_radius=0.0), "'probe_radius'"),
    ],
)
def test_hertz_bad_input(call, name):
    with pytest.raises(ValueError, match=name):
        call()


# ---------------------------------------------------------------------------------------------- solver parts


@pytest.mark.slow
def test_assembled_hessian_against_autodiff_hvp_and_lu():
    # the sparse Hessian (element blocks by jax.hessian of U(F), summed into the CSR pattern) times a vector
    # equals the Hessian-vector product jvp(grad W) of the total energy (independent: no assembly), to
    # round-off; the projected-Newton blocks are positive semi-definite; the LU solves the anchored system
    import scipy.sparse as sp

    from jaxprint._afm import solver

    cell = mesh.default_sphere(0.3)
    geometry = mesh.reference_geometry(cell)
    material = hyperelastic.MooneyRivlin(1.0, NU, 0.3)
    rng = np.random.default_rng(0)
    y = np.asarray(cell.points) * np.array([1.02, 1.02, 0.96]) + 0.002 * rng.standard_normal(
        cell.points.shape
    )
    pattern = solver.sparse_pattern(np.asarray(cell.tetrahedra), cell.n_vertices)
    entry = jnp.asarray(pattern.entry, jnp.int32)
    data = np.asarray(
        solver.assembled_hessian(jnp.asarray(y), geometry, material, entry, len(pattern.row), False)
    )
    matrix = sp.csr_matrix((data, pattern.col, pattern.indptr), shape=(pattern.n_dof,) * 2)
    v = rng.standard_normal(y.shape)
    gradient = jax.grad(lambda p: hyperelastic.total_energy(p, geometry, material))
    hvp = jax.jvp(gradient, (jnp.asarray(y),), (jnp.asarray(v),))[1]
    np.testing.assert_allclose(matrix @ v.ravel(), np.asarray(hvp).ravel(), atol=1e-10 * np.abs(hvp).max())
    assert abs(matrix - matrix.T).max() < 1e-12 * np.abs(data).max()
    blocks = np.asarray(solver.element_hessians(jnp.asarray(y), geometry, material, project=True))
    assert np.min(np.linalg.eigvalsh(blocks)) > -1e-12 * np.abs(blocks).max()
    fixed = solver.anchors(np.asarray(cell.points))
    fixed[3 * int(np.argmin(cell.points[:, 2])) + 2] = True  # z translation (held by the plates in use)
    factor = solver.try_factorise(pattern, data, fixed, 0.0)
    assert factor is not None  # a mildly deformed state: positive definite once anchored
    b = np.where(fixed, 0.0, rng.standard_normal(pattern.n_dof))
    x = solver.lu_solve(pattern, factor, b)
    reduced = matrix.multiply(np.outer(~fixed, ~fixed)).tocsr()
    np.testing.assert_allclose(reduced @ x, b, atol=1e-9 * np.abs(b).max())


# ---------------------------------------------------------------------------------------------- compression


@pytest.mark.slow
def test_compression_matches_spec_mesh_table(curves):
    # spec §9.5 mesh-sensitivity row (h = 0.2, same gmsh mesh): ±10 % for δ <= 0.1 (several nearly
    # equivalent contact sets at small δ, load-path dependent), ±5 % for 0.2–0.5 (the spec's tolerances)
    c = curves[1.0]
    f = c.dimensionless_force
    for delta, ref in SPEC_H02.items():
        i = DEFORMATIONS.index(delta)
        tol = 0.10 if delta <= 0.1 else 0.05
        assert f[i] == pytest.approx(ref, abs=0, rel=tol), delta


@pytest.mark.slow
def test_compression_hertz_limit(curves):
    # spec §9.5: linear tetrahedra are stiffer than Hertz at small δ; 1.0 <= f/f_Hertz <= 1.5 at δ ∈ [0.05, 0.1]
    c = curves[1.0]
    ratio = c.force[:2] / np.asarray(afm.hertz_two_plate(c.deformation[:2], 1.0, NU, 1.0))
    assert np.all((ratio >= 1.0) & (ratio <= 1.5)), ratio


def test_compression_balance_anchors_and_measures(curves):
    for c in curves.values():
        assert c.converged.all()
        # top and bottom reactions agree (equilibrium; tolerance 1e-9 per dof ⇒ imbalance <= n_dof·1e-9)
        np.testing.assert_allclose(c.force_bottom, c.force, rtol=1e-6)
        # the pins only fix the gauge (rigid motions and the mesh-broken rolling symmetry): small reactions
        assert np.all(c.anchor_reaction <= 0.01 * c.force), c.anchor_reaction / c.force
        assert np.all(np.diff(c.force) > 0) and np.all(np.diff(c.taylor_deformation) > 0)
        assert np.all((c.volume_ratio < 1.0) & (c.volume_ratio > 0.95))
        assert np.all(c.contact_top >= 1) and np.all(np.diff(c.contact_top) >= 0)
    # spec §9.5 (h = 0.15, w = 1): σ_cell/E = 0.1068, D = 0.0872 at δ = 0.2; 0.4116, 0.3641 at 0.5 — within
    # 5 % on this coarser mesh
    c = curves[1.0]
    assert c.cell_stress[2] == pytest.approx(0.1068, abs=0, rel=0.05)
    assert c.cell_stress[5] == pytest.approx(0.4116, abs=0, rel=0.05)
    assert c.taylor_deformation[2] == pytest.approx(0.0872, abs=0, rel=0.05)
    assert c.taylor_deformation[5] == pytest.approx(0.3641, abs=0, rel=0.05)


def test_lower_w_is_stiffer_with_an_earlier_upturn(curves):
    soft, hard = curves[1.0].force, curves[0.25].force
    assert np.all(hard > soft)
    ratio = hard / soft
    assert np.all(np.diff(ratio) > 0), ratio  # the w = 0.25 curve turns up earlier
    # spec §9.5 (h = 0.15): f(w = .25)/f(w = 1) = 1.06 at δ = 0.1 and 1.44 at 0.5; within 5 % here
    assert ratio[1] == pytest.approx(0.07670 / 0.07224, abs=0, rel=0.05)
    assert ratio[5] == pytest.approx(2.075 / 1.443, abs=0, rel=0.05)


@pytest.mark.slow
def test_force_scales_as_E_R_squared():
    # F = E R² f(δ) exactly (spec §9.5): R × 2 and E × 3 multiply F by 12 to round-off
    small = mesh.default_sphere(0.3)
    base = afm.compress(small, hyperelastic.MooneyRivlin(1.0, NU, 0.5), [0.05, 0.15], keep_positions=False)
    big = afm.compress(
        small.scaled(2.0), hyperelastic.MooneyRivlin(3.0, NU, 0.5), [0.05, 0.15], keep_positions=True
    )
    np.testing.assert_allclose(big.force, 12.0 * base.force, rtol=1e-9)
    np.testing.assert_allclose(big.cell_stress, 3.0 * base.cell_stress, rtol=1e-9)
    np.testing.assert_allclose(big.gap, 4.0 * (1.0 - np.array([0.05, 0.15])), rtol=1e-12)
    assert big.radius == pytest.approx(2.0) and big.positions.shape == (2, small.n_vertices, 3)
    # the deformed positions are in the mesh's own frame: the bottom plate stays at the mesh's lowest point
    assert np.min(big.positions[1][:, 2]) == pytest.approx(np.min(small.points[:, 2]) * 2.0, abs=1e-12)
    assert np.max(big.positions[1][:, 2]) == pytest.approx(-2.0 + big.gap[1], abs=1e-12)


@pytest.mark.slow
def test_hard_cases_stay_finite():
    # ν = 0.499 (κ/µ ≈ 500) to 75 % compression (pub4's range), and w = 0 (the strongest hardening) to 60 %,
    # on the coarse mesh. (w = 0 beyond δ ≈ 0.7 converges on the h = 0.15 mesh of the master curves but not
    # reliably on this 898-tetrahedron one; docs/afm.md.)
    small = mesh.default_sphere(0.3)
    for nu, w, deltas in ((0.499, 1.0, [0.25, 0.5, 0.75]), (0.48, 0.0, [0.3, 0.6])):
        c = afm.compress(small, hyperelastic.MooneyRivlin(1.0, nu, w), deltas, keep_positions=False)
        assert c.converged.all(), (nu, w)
        for field in (c.force, c.cell_stress, c.taylor_deformation, c.volume_ratio):
            assert np.all(np.isfinite(field))
        np.testing.assert_allclose(c.force_bottom, c.force, rtol=1e-6)
        assert np.all(np.diff(c.force) > 0)
        assert c.volume_ratio[-1] > 0.8


@pytest.mark.slow  # 20–45 s on the shared 2-core machine: two nucleus-cell curves to 75 %
def test_homogeneous_equivalent_nucleus_cell():
    # spec §9.5b: a γ = 10, λ = ½ nucleus cell vs the same mesh with the volume-averaged E_eff (pub4 eq 3):
    # |F_inhom/F_hom − 1| <= 0.05 for δ ∈ [0.4, 0.75], and the nucleus cell is softer at δ = 0.1
    cell = mesh.default_sphere_with_inclusion(0.2)
    geometry = mesh.reference_geometry(cell)
    E = hyperelastic.per_region(geometry, (1.0, 10.0))
    E_eff = float(hyperelastic.homogeneous_equivalent_modulus(geometry, E))
    assert E_eff == pytest.approx(
        2.125, abs=0, rel=0.03
    )  # faceted nucleus: its volume fraction is not exactly λ³
    deltas = [0.1, 0.4, 0.6, 0.75]
    options = {"keep_positions": False, "max_step": 0.15}  # long substeps: fewer equilibria on the way
    inhom = afm.compress(cell, hyperelastic.NeoHookean(E, NU), deltas, **options)
    hom = afm.compress(cell, hyperelastic.NeoHookean(E_eff, NU), deltas, **options)
    assert inhom.converged.all() and hom.converged.all()
    ratio = inhom.force / hom.force
    assert np.all(np.abs(ratio[1:] - 1.0) <= 0.05), ratio
    assert ratio[0] < 1.0, ratio
    assert inhom.modulus == pytest.approx(E_eff)  # the curve's scale is the volume-averaged modulus


# ---------------------------------------------------------------------------------------------- indentation


@pytest.mark.slow
def test_flat_probe_limit_equals_plate_compression():
    # a probe of radius 1000 R is a flat plate to ~a²/(2 R_p): its indentation d is the plate compression
    # Δ = 2R δ (the cell rests on the bottom plate in both); agreement to 1e-3 (measured 4e-4)
    small = mesh.default_sphere(0.3)
    material = hyperelastic.MooneyRivlin(1.0, NU, 1.0)
    plates = afm.compress(small, material, [0.05, 0.1], keep_positions=False)
    probe = afm.indent(small, material, 1000.0, [0.1, 0.2], keep_positions=False)
    np.testing.assert_allclose(probe.force, plates.force, rtol=1e-3)
    np.testing.assert_allclose(probe.force_bottom, probe.force, rtol=0, atol=3 * small.n_vertices * 1e-9)


def test_colloidal_probe_between_hertz_bounds():
    # hydrogel-particle geometry (R_p/R = 26.5/40). The probe displacement includes the flattening at the
    # bottom plate, so Hertz for the two contacts in series is the natural comparison; linear tetrahedra are
    # stiffer at small deformation (as for plates, spec §9.5; on this 898-tetrahedron mesh the first contact
    # is a single vertex, 2.1 × Hertz at d = 0.05 R, so the check starts at 0.1 R). Checked: series Hertz <=
    # F <= 2 × series Hertz (measured 1.55, 1.35, 1.3), monotone, balanced.
    small = mesh.default_sphere(0.3)
    ratio = 26.5 / 40.0
    depth = np.array([0.1, 0.2, 0.3])
    c = afm.indent(small, hyperelastic.MooneyRivlin(1.0, NU, 1.0), ratio, depth, keep_positions=False)
    assert c.converged.all()
    series = np.asarray(afm.hertz_indentation(depth, 1.0, NU, 1.0, ratio, bottom_contact=True))
    assert np.all((c.force >= series) & (c.force <= 2.0 * series)), c.force / series
    # imbalance bound: every free dof carries a residual force <= tolerance (1e-9 E R²)
    np.testing.assert_allclose(c.force_bottom, c.force, rtol=0, atol=3 * small.n_vertices * 1e-9)
    assert np.all(np.diff(c.force) > 0) and np.all(c.contact_top >= 1)


# ---------------------------------------------------------------------------------------------- errors


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"deformation": [0.1, 0.96]}, "'deformation'"),
        ({"deformation": [0.0, 0.1]}, "'deformation'"),
        ({"deformation": [0.2, 0.1]}, "strictly increasing"),
        ({"deformation": [0.1], "max_step": 0.0}, "'max_step'"),
        ({"deformation": [0.1], "tolerance": -1.0}, "'tolerance'"),
    ],
)
def test_compress_bad_input(kwargs, name):
    small = mesh.default_sphere(0.3)
    with pytest.raises(ValueError, match=name):
        afm.compress(small, hyperelastic.MooneyRivlin(), **kwargs)


def test_compress_rejects_wrong_material_shape():
    small = mesh.default_sphere(0.3)
    with pytest.raises(ValueError, match="material.E"):
        afm.compress(small, hyperelastic.MooneyRivlin(E=np.ones(3)), [0.1])
    with pytest.raises(ValueError, match="probe_radius"):
        afm.indent(small, hyperelastic.MooneyRivlin(), -1.0, [0.1])


# ---------------------------------------------------------------------------------------------- results


def test_curves_carry_a_result_per_point(curves):
    from jaxprint.results import RESULTS

    for curve in curves.values():
        ok = np.asarray(curve.result == RESULTS.successful)
        assert ok.shape == (len(DEFORMATIONS),) and np.all(ok)
        np.testing.assert_array_equal(ok, curve.converged)


def test_failed_points_say_why():
    from jaxprint.results import RESULTS

    small = mesh.default_sphere(0.3)
    with pytest.warns(RuntimeWarning, match="no equilibrium"):
        curve = afm.compress(
            small,
            hyperelastic.MooneyRivlin(),
            [0.1, 0.2],
            max_iterations=1,
            max_halvings=0,
            keep_positions=False,
        )
    assert not np.any(curve.converged)
    assert np.all(np.asarray(curve.result == RESULTS.max_steps_reached))


def test_material_changed_after_construction_is_checked():
    import equinox as eqx

    small = mesh.default_sphere(0.3)
    bad = eqx.tree_at(lambda m: m.nu, hyperelastic.MooneyRivlin(), jnp.asarray(0.7))
    with pytest.raises(ValueError, match="material.nu"):
        afm.compress(small, bad, [0.1])
