"""AFM fits (jaxprint.fit.afm) and the cached master curves (jaxprint._afm.master).

The cached table is the h = 0.15 (6039-tetrahedron) sphere of spec §9.5, so it is also the check of the full
simulation against the spec's reference table (the runs behind it are jaxprint.afm.compress).
"""

from __future__ import annotations

import jax
import numpy as np
import pytest

from jaxprint import afm, mesh
from jaxprint._afm import master as _afm_master
from jaxprint.fit import afm as fit_afm

NU = 0.48
R = 8.6e-6  # REF52 mean radius (spec §6.1)
#: spec §9.5 reference table, f = F/(E R²), ν = 0.48 (entries marked * there, not converged, are left out)
SPEC = {
    1.0: {
        0.05: 0.02577,
        0.1: 0.07224,
        0.2: 0.2202,
        0.3: 0.4539,
        0.4: 0.8211,
        0.5: 1.443,
        0.6: 2.588,
        0.7: 5.038,
    },
    0.5: {
        0.05: 0.02648,
        0.1: 0.07562,
        0.2: 0.2352,
        0.3: 0.5076,
        0.4: 0.9788,
        0.5: 1.872,
        0.6: 3.754,
        0.7: 8.560,
    },
    0.25: {
        0.05: 0.02667,
        0.1: 0.07670,
        0.2: 0.2426,
        0.3: 0.5345,
        0.4: 1.057,
        0.5: 2.075,
        0.6: 4.308,
        0.7: 9.810,
    },
}  # (w = 0 is not in the shipped table: its curve turns soft beyond δ ≈ 0.55 on this mesh, docs/afm.md)
#: cell stress σ/E and Taylor D of the same runs (spec §9.5, V0-weighted)
SPEC_STRESS = {
    1.0: {0.2: (0.1068, 0.0872), 0.5: (0.4116, 0.3641)},
    0.25: {0.2: (0.1164, 0.0878), 0.5: (0.5621, 0.3625)},
}


def _tolerance(delta: float) -> float:
    # spec §9.5 suggested tolerances: small δ depends on the contact set / load path
    return 0.10 if delta <= 0.1 else (0.05 if delta <= 0.5 else 0.03)


@pytest.fixture(scope="module")
def curves():
    return fit_afm.master_curves()


@pytest.fixture(scope="module")
def table(curves):
    return _afm_master.interpolant(curves)


def _node(curves, w, delta, field="force"):
    k = int(np.argmin(np.abs(curves.nu - NU)))
    i = int(np.argmin(np.abs(curves.w - w)))
    j = int(np.argmin(np.abs(curves.deformation - delta)))
    assert abs(curves.w[i] - w) < 1e-9 and abs(curves.deformation[j] - delta) < 1e-9
    return getattr(curves, field)[k, i, j]


# ---------------------------------------------------------------------------------------------- the table


def test_cached_table_is_the_spec_mesh(curves):
    meta = curves.metadata["mesh"]
    reference = mesh.default_sphere(0.15)
    assert (
        (meta["vertices"], meta["tetrahedra"])
        == (1343, 6039)
        == (reference.n_vertices, reference.n_tetrahedra)
    )
    assert meta["hash"] == _afm_master._mesh_hash(reference)
    assert curves.force.shape == (len(curves.nu), len(curves.w), len(curves.deformation))
    assert curves.max_deformation >= 0.7


def test_cached_table_matches_spec_reference(curves):
    for w, row in SPEC.items():
        for delta, ref in row.items():
            assert _node(curves, w, delta) == pytest.approx(ref, abs=0, rel=_tolerance(delta)), (w, delta)
    for w, row in SPEC_STRESS.items():
        for delta, (stress, taylor) in row.items():
            assert _node(curves, w, delta, "cell_stress") == pytest.approx(stress, abs=0, rel=0.03), (
                w,
                delta,
            )
            assert _node(curves, w, delta, "taylor_deformation") == pytest.approx(taylor, abs=0, rel=0.03), (
                w,
                delta,
            )


def test_cached_table_hertz_limit_and_w_order(curves):
    k = int(np.argmin(np.abs(curves.nu - NU)))
    f = curves.force[k]
    # f rises monotonically as w falls, at every δ (spec §9.5)
    assert np.all(np.diff(f, axis=0) < 0)
    # 1 <= f / f_Hertz <= 1.5 at δ ∈ [0.05, 0.1] (spec §9.5: linear-tetrahedron and contact stiffness)
    small = (curves.deformation >= 0.05 - 1e-9) & (curves.deformation <= 0.1 + 1e-9)
    hertz = np.asarray(afm.hertz_two_plate(curves.deformation[small], 1.0, NU, 1.0))
    ratio = f[:, small] / hertz
    assert np.all((ratio >= 1.0) & (ratio <= 1.5)), ratio


def _drop_nu(curves, k):
    keep = np.arange(len(curves.nu)) != k
    return curves._replace(
        nu=curves.nu[keep],
        **{
            n: getattr(curves, n)[keep]
            for n in ("force", "cell_stress", "taylor_deformation", "volume_ratio")
        },
    )


def test_nu_interpolation_leave_one_out(curves):
    """The table spans ν = 0.3 … 0.49 (7 nodes, cubic Hermite in ν). Oracle: the simulated curves at the
    nodes 0.35 and 0.465, predicted from the other six (twice the node spacing there, so an upper bound of
    the shipped table's error between nodes). Measured when the table was made: max 6.1 % / 0.84 % (at
    δ = 0.7, w = 0.25, where a compressible cell collapses fastest), median 0.2 % / 0.04 %; the bounds
    leave ~20 % room for rounding of the stored table."""
    assert curves.nu[0] == pytest.approx(0.3) and curves.nu[-1] == pytest.approx(0.49)
    for nu, worst, typical in ((0.35, 0.075, 0.003), (0.465, 0.011, 0.0008)):
        k = int(np.argmin(np.abs(curves.nu - nu)))
        assert curves.nu[k] == pytest.approx(nu)
        reduced = _afm_master.interpolant(_drop_nu(curves, k))
        errors = np.stack(
            [
                np.asarray(_afm_master.master_force(reduced, curves.deformation, w, nu)) / curves.force[k, i]
                - 1
                for i, w in enumerate(curves.w)
            ]
        )
        assert np.max(np.abs(errors)) < worst and np.median(np.abs(errors)) < typical, (nu, errors)


def test_nu_interpolation_exact_at_nodes_and_monotone(curves, table):
    """At every ν node the interpolant returns the node's curve (the Hermite basis is interpolating), and
    between nodes f stays within the bracket of its neighbours (Fritsch–Carlson slopes: no overshoot)."""
    j = np.arange(0, len(curves.deformation), 4)
    d = curves.deformation[j]
    for k, nu in enumerate(curves.nu):
        for i, w in enumerate(curves.w):
            got = np.asarray(_afm_master.master_force(table, d, w, nu))
            np.testing.assert_allclose(got, curves.force[k, i, j], rtol=1e-12)
    for k in range(len(curves.nu) - 1):
        mid = 0.5 * (curves.nu[k] + curves.nu[k + 1])
        got = np.asarray(_afm_master.master_force(table, d, 0.5, mid))
        lo = np.minimum(curves.force[k, 1, j], curves.force[k + 1, 1, j])
        hi = np.maximum(curves.force[k, 1, j], curves.force[k + 1, 1, j])
        assert np.all((got >= lo * (1 - 1e-12)) & (got <= hi * (1 + 1e-12))), (mid, got, lo, hi)


def test_fit_at_a_new_nu_recovers_E(curves, table):
    """A noiseless curve made from the table at ν = 0.42 (between nodes) is fitted at that ν: E and w come
    back to 1e-6 (the fit's own model; checks that ν reaches the model and the optimiser)."""
    d = np.linspace(0.05, 0.6, 30)
    force = 300.0 * R**2 * np.asarray(_afm_master.master_force(table, d, 0.6, 0.42))
    result = fit_afm.fit(fit_afm.AFMData(d, force, R), nu=0.42)
    assert result.E == pytest.approx(300.0, abs=0, rel=1e-6) and result.w == pytest.approx(0.6, abs=1e-5)
    assert result.nu == 0.42


# ---------------------------------------------------------------------------------------------- interpolation


@pytest.mark.slow
def test_interpolant_reproduces_nodes_and_is_smooth(curves, table):
    k = int(np.argmin(np.abs(curves.nu - NU)))
    for i, w in enumerate(curves.w):
        got = np.asarray(_afm_master.master_force(table, curves.deformation, w, NU))
        np.testing.assert_allclose(got, curves.force[k, i], rtol=1e-12)
    # leave-one-out in δ: the Hermite interpolant of the other nodes predicts a node to < 1 % (the table is
    # smooth in log f vs log δ); every third node from the fourth on
    u = np.log(curves.deformation)
    for j in range(3, len(u) - 1, 3):
        keep = np.arange(len(u)) != j
        reduced = curves._replace(
            deformation=curves.deformation[keep],
            force=curves.force[..., keep],
            cell_stress=curves.cell_stress[..., keep],
            taylor_deformation=curves.taylor_deformation[..., keep],
            volume_ratio=curves.volume_ratio[..., keep],
        )
        t = _afm_master.interpolant(reduced)
        for i, w in enumerate(curves.w):
            value = float(_afm_master.master_force(t, curves.deformation[j], w, NU))
            assert value == pytest.approx(curves.force[k, i, j], abs=0, rel=0.01), (w, curves.deformation[j])
    # leave-one-out in w (interior nodes): cubic Hermite in w to < 2 %
    for i in range(1, len(curves.w) - 1):
        keep = np.arange(len(curves.w)) != i
        reduced = curves._replace(
            w=curves.w[keep],
            force=curves.force[:, keep],
            cell_stress=curves.cell_stress[:, keep],
            taylor_deformation=curves.taylor_deformation[:, keep],
            volume_ratio=curves.volume_ratio[:, keep],
        )
        t = _afm_master.interpolant(reduced)
        got = np.asarray(_afm_master.master_force(t, curves.deformation, curves.w[i], NU))
        np.testing.assert_allclose(got, curves.force[k, i], rtol=0.02)


@pytest.mark.slow
def test_interpolant_limits_and_gradients(table):
    assert float(_afm_master.master_force(table, 0.0, 0.5, NU)) == 0.0
    assert float(_afm_master.master_force(table, -0.1, 0.5, NU)) == 0.0
    # below the first node: the local power law, f ∝ δ^s with s close to Hertz's 3/2
    f1, f2 = (float(_afm_master.master_force(table, d, 1.0, NU)) for d in (0.01, 0.02))
    assert 1.2 < np.log(f2 / f1) / np.log(2.0) < 1.8
    grad = jax.grad(lambda d, w: _afm_master.master_force(table, d, w, NU), argnums=(0, 1))
    for d, w in ((0.05, 0.0), (0.3, 0.5), (0.6, 1.0), (0.0, 0.3)):
        gd, gw = (float(g) for g in jax.jit(grad)(d, w))
        assert np.isfinite(gd) and np.isfinite(gw)
        if d > 0:
            assert gd > 0 and gw < 0  # stiffer with δ, softer with w
    # derivative in δ against a central difference (tolerance: h² error of the cubic, ~1e-6 relative)
    d0, h = 0.31, 1e-5
    fd = (
        float(_afm_master.master_force(table, d0 + h, 0.4, NU))
        - float(_afm_master.master_force(table, d0 - h, 0.4, NU))
    ) / (2 * h)
    assert float(grad(d0, 0.4)[0]) == pytest.approx(fd, abs=0, rel=1e-5)


# ---------------------------------------------------------------------------------------------- fits


def _synthetic(table, E, w, *, noise, seed, deformation=None, offset=0.0):
    deformation = np.linspace(0.02, 0.7, 40) if deformation is None else deformation
    clean = E * R**2 * np.asarray(_afm_master.master_force(table, deformation + offset, w, NU))
    rng = np.random.default_rng(seed)
    return deformation, clean + noise * rng.standard_normal(deformation.size)


@pytest.mark.slow
def test_linear_E_at_fixed_w(table):
    # spec §9.5: at fixed w, E = Σ F f / (R² Σ f²); without noise the fit is exact
    d, force = _synthetic(table, 180.0, 0.5, noise=0.0, seed=0)
    data = fit_afm.AFMData(d, force, R)
    result = fit_afm.fit(data, w=0.5)
    assert result.E == pytest.approx(180.0, abs=0, rel=1e-9)
    scan = fit_afm.scan_w(data)
    i = int(np.argmin(np.abs(scan["w"] - 0.5)))
    assert scan["E"][i] == pytest.approx(180.0, abs=0, rel=1e-9) and scan["rss"][i] == pytest.approx(
        0.0, abs=1e-30
    )


def test_fit_recovers_E_and_w_within_uncertainty(table):
    # 40 points to δ = 0.7 with 0.3 nN Gaussian noise (a FluidFM force resolution); truth E = 200 Pa, w = 0.4
    truth = {"E": 200.0, "w": 0.4}
    estimates = []
    for seed in range(12):
        d, force = _synthetic(table, **truth, noise=0.3e-9, seed=seed)
        result = fit_afm.fit(fit_afm.AFMData(d, force, R))
        assert result.result.converged
        estimates.append((result.E, result.w, result.stderr["E"], result.stderr["w"]))
        # each fit: the truth lies within 4.5 (Wald) standard errors. E and w are strongly correlated (ρ ≈ 0.993)
        # along a curved valley, so the linearised errors are somewhat optimistic: over these 12 draws the
        # Mahalanobis distance² of the truth averages 3.8 instead of 2 (largest 18.8, |z_E| = 3.7 at seed 7)
        assert abs(result.E - truth["E"]) < 4.5 * result.stderr["E"], seed
        assert abs(result.w - truth["w"]) < 4.5 * result.stderr["w"], seed
        assert abs(result.result.correlation[0, 1]) > 0.95  # the correlation is reported
    estimates = np.asarray(estimates)
    # the reported standard errors describe the scatter of the estimates to within the optimism above: the
    # sample s.d. (12 draws) over the mean reported error lies in (0.5, 2) (measured 1.25 for E)
    for column, se in ((0, 2), (1, 3)):
        ratio = np.std(estimates[:, column], ddof=1) / np.mean(estimates[:, se])
        assert 0.5 < ratio < 2.0, (column, ratio)
    assert abs(np.mean(estimates[:, 0]) / truth["E"] - 1) < 0.02  # no gross bias


@pytest.mark.slow
def test_fit_with_contact_offset_and_relative_residuals(table):
    # data whose contact point is 0.02 (in δ, 0.34 µm) late: the offset fit recovers it
    d, force = _synthetic(table, 150.0, 0.25, noise=0.0, seed=1, offset=0.02)
    result = fit_afm.fit(fit_afm.AFMData(d, force, R), fit_offset=True)
    assert result.offset == pytest.approx(0.02, abs=1e-6)
    assert result.E == pytest.approx(150.0, abs=0, rel=1e-5) and result.w == pytest.approx(0.25, abs=1e-4)
    assert result.offset_length == pytest.approx(0.02 * 2 * R, abs=1e-6 * 2 * R)  # δ0 to 1e-6 as above
    d, force = _synthetic(table, 150.0, 0.25, noise=0.0, seed=1)
    rel = fit_afm.fit(fit_afm.AFMData(d, force, R), residuals="relative")
    # noise-free data: the optimiser's stopping rule (rtol 1e-8 on the step in the flat E–w valley) leaves
    # parameter errors ~1e-5 and curve errors ~5e-6
    assert rel.E == pytest.approx(150.0, abs=0, rel=2e-5) and rel.w == pytest.approx(0.25, abs=2e-5)
    np.testing.assert_allclose(rel.predict(d), force, rtol=1e-5)


@pytest.mark.slow
def test_hertz_fit_exact_on_hertz_data():
    d = np.linspace(0.01, 0.2, 15)
    force = np.asarray(afm.hertz_two_plate(d, 300.0, NU, R))
    result = fit_afm.fit_hertz(fit_afm.AFMData(d, force, R))
    assert result.E == pytest.approx(300.0, abs=0, rel=1e-9)
    offset = fit_afm.fit_hertz(fit_afm.AFMData(d - 0.005, force, R), fit_offset=True)
    assert offset.E == pytest.approx(300.0, abs=0, rel=1e-6) and offset.offset == pytest.approx(
        0.005, abs=1e-7
    )


def test_hertz_underestimates_a_hardening_cell(table):
    # on a compression curve to 60 %, the two-plate Hertz fit cannot follow the upturn: its E is off and its
    # residuals are far larger than the model's (the comparison of pub2 Fig 4)
    d, force = _synthetic(table, 200.0, 0.25, noise=0.2e-9, seed=3, deformation=np.linspace(0.02, 0.6, 40))
    data = fit_afm.AFMData(d, force, R)
    model, hertz = fit_afm.fit(data), fit_afm.fit_hertz(data)
    assert hertz.result.rss > 100 * model.result.rss
    assert abs(hertz.E / 200.0 - 1) > 0.3


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"nu": 0.25}, "'nu'"),  # the shipped table spans nu = 0.3 ... 0.49
        ({"nu": 0.5}, "'nu'"),
        ({"w": 1.5}, "'w'"),
        ({"residuals": "log"}, "residuals"),
    ],
)
def test_fit_bad_options(table, kwargs, match):
    d, force = _synthetic(table, 200.0, 0.5, noise=0.0, seed=0)
    with pytest.raises(ValueError, match=match):
        fit_afm.fit(fit_afm.AFMData(d, force, R), **kwargs)


def test_fit_nu_needs_several_nu(curves, table):
    d, force = _synthetic(table, 200.0, 0.5, noise=0.0, seed=0)
    k = int(np.argmin(np.abs(curves.nu - NU)))
    single = curves._replace(
        nu=curves.nu[k : k + 1],
        **{
            name: getattr(curves, name)[k : k + 1]
            for name in ("force", "cell_stress", "taylor_deformation", "volume_ratio")
        },
    )
    with pytest.raises(ValueError, match="several nu"):
        fit_afm.fit(fit_afm.AFMData(d, force, R), fit_nu=True, curves=single)


def test_fit_refuses_data_beyond_the_table(curves, table):
    d, force = _synthetic(table, 200.0, 0.5, noise=0.0, seed=0)
    d = np.concatenate([d, [curves.max_deformation + 0.02, curves.max_deformation + 0.05]])
    data = fit_afm.AFMData(d, np.concatenate([force, [1e-7, 2e-7]]), R)
    with pytest.raises(ValueError, match="beyond the master curves"):
        fit_afm.fit(data)
    short = fit_afm.fit(data, max_deformation=curves.max_deformation)
    assert short.result.n_points == 40 and short.E == pytest.approx(200.0, abs=0, rel=1e-6)
    with pytest.raises(ValueError, match="'radius'"):
        fit_afm.AFMData(d, d, -1.0)


@pytest.mark.slow
def test_indentation_fit_recovers_E():
    # colloidal probe (hydrogel geometry R_p/R = 26.5/40) with master curves simulated on the 898-tet mesh;
    # synthetic data from the same simulations at w = 1 (the on-the-fly table is the fit's own), E = 580 Pa
    radius, probe = 40e-6, 26.5e-6
    depth = np.linspace(0.02, 0.3, 12)
    options = {"w": (0.5, 1.0), "element_size": 0.3, "points": 6}
    curves = fit_afm.indentation_master_curves(probe / radius, 0.3 * 1.0001, **options)  # what the fit uses
    t = _afm_master.interpolant(curves)
    force = 580.0 * radius**2 * np.asarray(_afm_master.master_force(t, depth, 1.0, NU))
    result = fit_afm.fit_indentation(
        depth * radius, force, radius, probe, w=1.0, element_size=0.3, w_grid=(0.5, 1.0), points=6
    )
    assert result.curves is curves  # cached, not simulated again
    assert result.E == pytest.approx(580.0, abs=0, rel=1e-9)
    assert result.offset_length == 0.0
    assert np.all(np.isfinite(result.predict(depth)))
    with pytest.raises(ValueError, match="largest indentation"):
        fit_afm.fit_indentation(depth * 10 * radius, force, radius, probe)


@pytest.mark.slow
def test_fit_nu_on_a_table_with_several_nu(curves):
    # a synthetic three-ν table (the shipped one has ν = 0.48 only): f scaled by 1 + 3(ν − 0.48)(1 − δ), of the
    # size and shape of the ν effect in spec §9.5 (larger at small δ; a δ-independent factor would be
    # indistinguishable from E). The Lagrange interpolation in ν is exact for this linear dependence, so a
    # noise-free curve at ν = 0.47 gives back ν, E and w.
    nus = np.array([0.45, 0.48, 0.49])
    factor = 1 + 3 * (nus - 0.48)[:, None, None] * (1 - curves.deformation)[None, None, :]
    base = {
        name: getattr(curves, name)[:1]
        for name in ("force", "cell_stress", "taylor_deformation", "volume_ratio")
    }
    multi = curves._replace(
        nu=nus,
        **{
            name: np.repeat(value, 3, axis=0) * (factor if name == "force" else 1.0)
            for name, value in base.items()
        },
    )
    t = _afm_master.interpolant(multi)
    d = np.linspace(0.02, 0.7, 40)
    force = 180.0 * R**2 * np.asarray(_afm_master.master_force(t, d, 0.6, 0.47))
    result = fit_afm.fit(fit_afm.AFMData(d, force, R), fit_nu=True, curves=multi)
    assert result.nu == pytest.approx(0.47, abs=1e-4)
    assert result.E == pytest.approx(180.0, abs=0, rel=1e-3) and result.w == pytest.approx(0.6, abs=1e-3)
    assert "nu" in result.fitted


def test_public_master_force_is_the_fits_model():
    """fit.afm.master_force (the public face of the master-curve model the fits and the notebook use): equal to
    the tabulated values at the table's nodes (the interpolant passes through them, 1e-12) and 0 for δ <= 0."""
    curves = fit_afm.master_curves()
    j = int(np.argmin(np.abs(np.asarray(curves.w) - 0.5)))
    k = int(np.argmin(np.abs(np.asarray(curves.nu) - 0.48)))
    nodes = np.asarray(curves.deformation)[3:6]
    expected = np.asarray(curves.force)[k, j, 3:6]  # force is tabulated as (nu, w, deformation)
    values = np.asarray(
        fit_afm.master_force(nodes, float(np.asarray(curves.w)[j]), float(np.asarray(curves.nu)[k]))
    )
    np.testing.assert_allclose(values, expected, rtol=1e-12)
    assert float(fit_afm.master_force(0.0, 0.5)) == 0.0
