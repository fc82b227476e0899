"""Roscoe theory against oracles: Carlson R_D and the Jeffery integrals against scipy/mpmath, the closed forms
and numeric tables of ``roscoe.md`` (Fig. A.1, §6.3, §6.4, §7, §9) and ``nozzle_exit.md`` §5.2, limits, an
independent SciPy re-implementation (bracketing root finds, difference-quotient integrals), finite differences
and a stability sweep.

Compilation dominates the run time, so every steady-shear query goes through one padded batch (one compiled
program; ``roscoe`` pads batches to powers of two) computed once per module.
"""

import argparse
import json

import jax
import jax.numpy as jnp
import mpmath as mp
import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.special import elliprd

from jaxprint import pipe, rheology, roscoe
from jaxprint._roscoe import shear as shear_internals
from jaxprint.cli import roscoe as _cli_roscoe

SQRT3 = np.sqrt(3.0)

# ---------------------------------------------------------------------------------------------- oracles

#: roscoe.md §6.3 [derived]: w, φ, Ca, α1, α2, α3, θ [deg], ν/κ, D, σ_vM/µ, σ_vM/(η0κ), σ12/(η0κ)
TABLE_6_3 = np.array(
    [
        [1, 1, 0.01, 1.012568, 0.987573, 1.000015, 44.2840, -0.499844, 0.012496, 0.043296, 4.32958, 0.024989],
        [1, 1, 0.05, 1.063913, 0.939581, 1.000368, 41.4489, -0.496164, 0.062058, 0.215828, 4.31657, 0.123640],
        [1, 1, 0.1, 1.129225, 0.884302, 1.001426, 38.0647, -0.485420, 0.121639, 0.427863, 4.27863, 0.239731],
        [1, 1, 0.2, 1.257104, 0.791418, 1.005132, 32.1927, -0.450861, 0.227328, 0.831383, 4.15691, 0.432315],
        [1, 1, 0.5, 1.583386, 0.618180, 1.021640, 21.3265, -0.338778, 0.438418, 1.883432, 3.76686, 0.735471],
        [1, 1, 1.0, 1.992490, 0.477191, 1.051748, 13.4684, -0.226503, 0.613561, 3.389554, 3.38955, 0.891507],
        [1, 1, 1.5, 2.320543, 0.398596, 1.081129, 9.7465, -0.166846, 0.706822, 4.801398, 3.20093, 0.942682],
        [1, 1, 2.0, 2.605421, 0.345885, 1.109661, 7.5621, -0.130457, 0.765605, 6.188083, 3.09404, 0.965362],
        [1, 1, 5.0, 3.915879, 0.201091, 1.269922, 2.9397, -0.051218, 0.902311, 14.571293, 2.91426, 0.994740],
        [
            0.85,
            1,
            0.5,
            1.612983,
            0.636815,
            0.973548,
            21.5444,
            -0.341565,
            0.433892,
            1.932569,
            3.86514,
            0.730296,
        ],
        [
            0.7,
            1,
            0.5,
            1.655670,
            0.649492,
            0.929934,
            21.4193,
            -0.339967,
            0.436489,
            1.976400,
            3.95280,
            0.733273,
        ],
        [
            0.5,
            1,
            0.5,
            1.738134,
            0.658554,
            0.873626,
            20.7510,
            -0.331323,
            0.450447,
            2.032495,
            4.06499,
            0.748933,
        ],
        [
            0.25,
            1,
            0.5,
            1.914862,
            0.655315,
            0.796915,
            18.8923,
            -0.306347,
            0.490062,
            2.111491,
            4.22298,
            0.790320,
        ],
        [0, 1, 0.5, 2.392590, 0.614542, 0.680112, 14.4052, -0.240956, 0.591277, 2.269567, 4.53913, 0.876220],
        [
            0.85,
            1,
            1.0,
            2.088076,
            0.515462,
            0.929089,
            13.8668,
            -0.232680,
            0.604030,
            3.645074,
            3.64507,
            0.885121,
        ],
        [
            0.7,
            1,
            1.0,
            2.231310,
            0.538301,
            0.832558,
            13.5634,
            -0.227980,
            0.611280,
            3.891108,
            3.89111,
            0.890000,
        ],
        [
            0.5,
            1,
            1.0,
            2.517806,
            0.548828,
            0.723671,
            12.2969,
            -0.208091,
            0.642065,
            4.251140,
            4.25114,
            0.909281,
        ],
        [
            0.25,
            1,
            1.0,
            3.238220,
            0.522223,
            0.591341,
            9.1611,
            -0.157181,
            0.722255,
            4.949287,
            4.94929,
            0.949303,
        ],
        [0.7, 1, 2.0, 3.384076, 0.444651, 0.664570, 7.4855, -0.129165, 0.767729, 8.907656, 4.45383, 0.966057],
        [
            0.5,
            1,
            2.0,
            4.253178,
            0.443123,
            0.530594,
            5.9480,
            -0.103068,
            0.811289,
            11.081227,
            5.54061,
            0.978524,
        ],
        [1, 0, 0.5, 1.760619, 0.549493, 1.033647, 26.3450, -0.440819, 0.524271, 2.504176, 5.00835, 0.0],
        [
            1,
            0.5,
            0.5,
            1.655281,
            0.588648,
            1.026297,
            23.4147,
            -0.371757,
            0.475342,
            2.129906,
            4.25981,
            0.456590,
        ],
        [
            1,
            0.5,
            1.0,
            2.197761,
            0.425375,
            1.069665,
            14.5452,
            -0.253608,
            0.675674,
            4.250254,
            4.25025,
            0.630609,
        ],
    ]
)
#: Thesis Fig. A.1 (L5522-L5528): Ca, D printed; roscoe.md §6.1 D for φ = 1 and φ = 0 (4 digits)
FIG_A1 = np.array(
    [
        [0.05, 0.06, 0.0621, 0.0624],
        [0.10, 0.12, 0.1216, 0.1239],
        [0.20, 0.23, 0.2273, 0.2417],
        [0.40, 0.38, 0.3822, 0.4431],
        [0.60, 0.48, 0.4851, 0.5932],
        [0.80, 0.56, 0.5584, 0.7005],
        [1.00, 0.61, 0.6136, 0.7771],
        [1.20, 0.66, 0.6568, 0.8324],
        [1.40, 0.69, 0.6917, 0.8730],
        [1.60, 0.72, 0.7206, 0.9034],
        [1.80, 0.74, 0.7449, 0.9263],
        [2.00, 0.77, 0.7656, 0.9437],
    ]
)
#: roscoe.md §6.3 "direct test at α1 = 2" (10 digits): (w, φ, Ca) -> α2, α3, θ [deg], ν/κ, D, σ_vM/µ
DIRECT = [
    (
        (1.0, 1.0, 1.0104903810),
        (0.4751162291, 1.0523740705, 13.36337033, -0.2248679487, 0.6160857227, 3.4197348942),
    ),
    (
        (1.0, 0.0, 0.6372992542),
        (0.4751162291, 1.0523740705, 22.74357574, -0.4156127284, 0.6160857227, 3.4197348942),
    ),
    ((0.5, 1.0, 0.6710465211), (0.6110170371, 0.8183077879, 16.98835837, None, 0.5319700880, 2.7335598290)),
]
SMALL = [(w, phi) for w in (0.0, 0.5, 1.0) for phi in (0.0, 1.0, 5.0)]
SCIPY_POINTS = [(0.3, 1.0, 1.0), (0.8, 0.5, 1.0), (1.3, 0.8, 0.3), (0.6, 0.2, 2.0), (2.0, 1.0, 0.7)]
SWEEP_CA = np.geomspace(1e-5, 10.0, 12)
SWEEP_W = (0.0, 0.02, 0.3, 0.7, 1.0)
SWEEP_PHI = (0.0, 0.5, 1.0, 3.0, 10.0)


def _batch_points():
    """All (Ca, w, φ) of the dimensionless shear tests, in named groups."""
    groups = {
        "table": TABLE_6_3[:, [2, 0, 1]],
        "fig_phi1": np.stack([FIG_A1[:, 0], np.ones(12), np.ones(12)], 1),
        "fig_phi0": np.stack([FIG_A1[:, 0], np.ones(12), np.zeros(12)], 1),
        "direct": np.array([[ca, w, phi] for (w, phi, ca), _ in DIRECT]),
        "small": np.array([[1e-5, w, phi] for w, phi in SMALL]),
        "order": np.array([[1.0, 0.85, 1.0], [1.0, 1.0, 1.0], [1.0, 0.6, 1.0]]),
        "scipy": np.array(SCIPY_POINTS),
        "high": np.array([[8.3, 1.0, 1.0], [1e4, 1.0, 1.0], [3.0, 1.0, 1.0], [10.0, 1.0, 1.0]]),
        "zero": np.array([[0.0, 1.0, 1.0], [0.0, 0.3, 2.0]]),
        "sweep": np.array([[ca, w, phi] for ca in SWEEP_CA for w in SWEEP_W for phi in SWEEP_PHI]),
    }
    points = np.concatenate(list(groups.values()))
    slices, start = {}, 0
    for name, value in groups.items():
        slices[name] = slice(start, start + len(value))
        start += len(value)
    return points, slices


def _outputs(state):
    """Outputs checked by the tests, stacked on the last axis."""
    return jnp.stack(
        [
            state.stretches[..., 0],
            state.stretches[..., 1],
            state.stretches[..., 2],
            state.inclination,
            state.tank_treading,
            state.taylor_deformation,
            state.von_mises,
            state.viscous_shear_stress,
        ],
        axis=-1,
    )


@pytest.fixture(scope="module")
def batch():
    points, slices = _batch_points()
    ca, w, phi = (jnp.asarray(points[:, k]) for k in range(3))
    state = roscoe.steady_shear(ca, w, phi, throw=False, max_iterations=80)
    return {
        name: jax.tree_util.tree_map(lambda v, s=s: np.asarray(v[s]), state) for name, s in slices.items()
    }, (
        points,
        slices,
    )


def _scipy_state(ca, w, phi):
    """Independent reference: roscoe.md §4.1 (α1-parametrised, brentq twice, difference-quotient g′)."""
    cyc = [(0, 1, 2), (1, 2, 0), (2, 0, 1)]

    def ijk(a1, a2):
        x = np.array([a1, a2, 1 / (a1 * a2)]) ** 2
        g = [2 / 3 * elliprd(x[j], x[k], x[i]) for i, j, k in cyc]
        gp = [(g[k] - g[j]) / (x[j] - x[k]) for i, j, k in cyc]
        gpp = [g[k] - x[j] * gp[i] for i, j, k in cyc]
        s = gpp[1] * gpp[2] + gpp[2] * gpp[0] + gpp[0] * gpp[1]
        return (
            2 * (gpp[0] + gpp[1]) / (5 * s),  # I (A.72)
            2 * (gpp[0] - gpp[1]) / (5 * s),  # J (A.73)
            (x[0] + x[1]) / (5 * gp[2] * x[0] * x[1]),  # K (A.87)
        )

    def n1(a1, a2):
        return w * (a1**2 - a2**2) + (1 - w) * (1 / a2**2 - 1 / a1**2)

    def n2(a1, a2):
        return w * (a1**2 + a2**2 - 2 / (a1 * a2) ** 2) + (1 - w) * (
            2 * (a1 * a2) ** 2 - 1 / a1**2 - 1 / a2**2
        )

    def alpha2(a1):
        def f(a2):
            i, j, _ = ijk(a1, a2)
            return n2(a1, a2) * i - n1(a1, a2) * j

        return brentq(f, 1e-6, a1**-0.5 * (1 - 1e-7), xtol=1e-16, rtol=1e-15)

    def state(a1):
        a2 = alpha2(a1)
        i, _, k = ijk(a1, a2)
        s, d, p = a1**2 + a2**2, a1**2 - a2**2, a1 * a2
        q = 2 * (1 - phi) / (5 * k)
        c2t = (d / s) * (1 - q * (s / (2 * p)) ** 2) / (1 - q * (d / (2 * p)) ** 2)
        return a2, c2t, n1(a1, a2) / (5 * np.sqrt(1 - c2t**2) * i)

    a1 = brentq(lambda a: state(a)[2] - ca, 1 + 1e-6, 20.0, xtol=1e-15, rtol=1e-15)
    a2, c2t, _ = state(a1)
    return a1, a2, 0.5 * np.arccos(c2t)


# ---------------------------------------------------------------------------------------------- integrals


def test_carlson_rd_matches_scipy_over_sixteen_decades():
    rng = np.random.default_rng(0)
    x = 10.0 ** rng.uniform(-8, 8, size=(400, 3))
    ours = np.asarray(jax.jit(roscoe.carlson_rd)(x[:, 0], x[:, 1], x[:, 2]))
    # both are accurate to a few ulp (ours: 8 duplication steps leave a series error < 1e-20 for ratios up to
    # 1e16); 4e-15 allows the rounding of two different evaluation orders
    np.testing.assert_allclose(ours, elliprd(x[:, 0], x[:, 1], x[:, 2]), rtol=4e-15)


def test_integrals_sphere_table_and_identities():
    stretches = jnp.array(
        [[1.0, 1.0, 1.0], [2.0, 0.5, 1.0], [1.5, 0.6, 1 / 0.9], [50.0, 0.0141421356, 1 / (50 * 0.0141421356)]]
    )
    g, gp, gpp = (np.asarray(v) for v in jax.jit(roscoe.jeffery_integrals)(stretches))
    # sphere (A.110)-(A.112): exact rationals, to rounding
    np.testing.assert_allclose([g[0], gp[0], gpp[0]], [[2 / 3] * 3, [0.4] * 3, [4 / 15] * 3], rtol=2e-15)
    # roscoe.md §2 reference values, printed with 12 decimals: half a unit in the last place
    np.testing.assert_allclose(g[1], [0.224700883151, 1.205738153463, 0.569560963386], rtol=0, atol=6e-13)
    np.testing.assert_allclose(gp[1], [0.848236253437, 0.114953360078, 0.261609938750], rtol=0, atol=6e-13)
    np.testing.assert_allclose(gpp[1], [0.357501900026, 0.109747523073, 0.159298398464], rtol=0, atol=6e-13)
    np.testing.assert_allclose(g[2], [0.367746854473, 1.088183938357, 0.544069207170], rtol=0, atol=6e-13)
    np.testing.assert_allclose(gpp[2], [0.320094255711, 0.153373173382, 0.230520743257], rtol=0, atol=6e-13)
    # g1 + g2 + g3 = 2/(α1α2α3) = 2 (roscoe.md §2)
    np.testing.assert_allclose(g.sum(axis=1), 2.0, rtol=4e-15)
    # strongly elongated (axis ratio 3500): against 30-digit quadrature of the defining integrals
    mp.mp.dps = 30
    x = [mp.mpf(float(v)) ** 2 for v in stretches[3]]

    def quad(f):
        return float(mp.quad(f, [0, min(x), 1, max(x), mp.inf]))

    delta = lambda t: mp.sqrt((x[0] + t) * (x[1] + t) * (x[2] + t))  # noqa: E731
    expected_gp1 = quad(lambda t: 1 / ((x[1] + t) * (x[2] + t) * delta(t)))
    expected_gpp2 = quad(lambda t: t / ((x[2] + t) * (x[0] + t) * delta(t)))
    # 5e-15: a few ulp of each term of g″ = g_j − x_k g′ (no cancellation: the smaller x_k is used)
    np.testing.assert_allclose([gp[3, 0], gpp[3, 1]], [expected_gp1, expected_gpp2], rtol=5e-15)


@pytest.mark.slow
def test_integrals_are_exact_at_equal_axes_where_divided_differences_fail():
    eps = np.array([0.0, 1e-12, 1e-9, 1e-6])
    stretches = jnp.stack([jnp.full(4, 2.0), 0.5**0.5 * (1 + eps), 0.5**0.5 / (1 + eps)], axis=1)
    _, gp, _ = jax.jit(roscoe.jeffery_integrals)(stretches)
    gp1 = np.asarray(gp[:, 0])
    # g′1 is smooth in the splitting ε (even in ε, so O(ε²) = 1e-12 away from its value at ε = 0)
    np.testing.assert_allclose(gp1, gp1[0], rtol=1e-11)
    mp.mp.dps = 30
    x = [mp.mpf(4), mp.mpf("0.5"), mp.mpf("0.5")]
    expected = float(
        mp.quad(lambda t: 1 / ((x[1] + t) ** 2 * mp.sqrt(x[0] + t) * (x[1] + t)), [0, 1, mp.inf])
    )
    np.testing.assert_allclose(gp1[0], expected, rtol=4e-15)
    # and the gradient through the integrals is finite at exactly equal axes
    grad = jax.grad(lambda s: jnp.sum(jnp.concatenate(roscoe.jeffery_integrals(s))))(jnp.ones(3))
    assert np.all(np.isfinite(np.asarray(grad)))


# ---------------------------------------------------------------------------------------------- closed forms


def test_closed_forms_match_the_spec_table():
    d = jnp.array([0.2, 0.2, 0.2, 0.5, 0.5, 0.5])
    w = jnp.array([1.0, 0.5, 0.0, 1.0, 0.5, 0.0])
    # roscoe.md §1.2, printed with 6 decimals
    expected = {
        "oblate": [0.727984, 0.840956, 0.953929, 1.848963, 2.847481, 3.845999],
        "prolate": [0.953929, 0.840956, 0.727984, 3.845999, 2.847481, 1.848963],
        "shear": [0.726483, 0.721688, 0.726483, 2.403701, 2.309401, 2.403701],
    }
    got = {
        "oblate": roscoe.oblate_von_mises(d, w),
        "prolate": roscoe.prolate_von_mises(d, w),
        "shear": roscoe.sheared_sphere_von_mises(d, w),
    }
    for name, values in expected.items():
        np.testing.assert_allclose(np.asarray(got[name]), values, atol=6e-7, err_msg=name)


def test_von_mises_forms_and_the_corrected_typos():
    rng = np.random.default_rng(1)
    a1, a2 = rng.uniform(1.05, 4.0, 20), rng.uniform(0.2, 0.95, 20)
    w = rng.uniform(0, 1, 20)
    a3 = 1 / (a1 * a2)
    stretches = jnp.stack([a1, a2, a3], 1)
    vm = np.asarray(roscoe.von_mises_stress(stretches, w))

    def eq_345(cross):  # (3.45) with the cross-term coefficient `cross`·w(1−w)
        p = a1**2 * a2**2
        two = (a1**2 - a2**2) ** 2 * (w**2 + cross * w * (1 - w) / p + (1 - w) ** 2 / p**2)
        two += (a2**2 - 1 / p) ** 2 * (w**2 + cross * w * (1 - w) * a1**2 + (1 - w) ** 2 * a1**4)
        two += (a1**2 - 1 / p) ** 2 * (w**2 + cross * w * (1 - w) * a2**2 + (1 - w) ** 2 * a2**4)
        return np.sqrt(two / 2)

    np.testing.assert_allclose(vm, eq_345(2.0), rtol=1e-13)  # corrected: 2w(1−w) (roscoe.md §1)
    assert np.max(np.abs(eq_345(1.0) / vm - 1)) > 1e-2  # the printed w(1−w) is wrong
    # N2 (A.89, corrected sign) = (σ1 − σ3) + (σ2 − σ3) of the generic tensor (3.40)
    d12, d23, d31 = np.moveaxis(np.asarray(roscoe.normal_stress_differences(stretches, w)), -1, 0)
    n2 = w * (a1**2 + a2**2 - 2 / (a1 * a2) ** 2) + (1 - w) * (2 * (a1 * a2) ** 2 - 1 / a1**2 - 1 / a2**2)
    np.testing.assert_allclose(-d31 + d23, n2, rtol=1e-12, atol=1e-13)
    # principal stresses are deviatoric and reproduce (S-43) for w = 1
    principal = np.asarray(roscoe.elastic_stresses(stretches, 1.0))
    np.testing.assert_allclose(principal.sum(1), 0.0, atol=1e-13)
    np.testing.assert_allclose(principal[:, 0], (2 * a1**2 - a2**2 - a3**2) / 3, rtol=1e-13)
    # uniaxial beam (S-60): 2 : −1 : −1
    beam = np.asarray(roscoe.elastic_stresses(jnp.array([1.7, 1.7**-0.5, 1.7**-0.5]), 1.0))
    np.testing.assert_allclose(beam / beam[0], [1.0, -0.5, -0.5], rtol=1e-14)
    np.testing.assert_allclose(beam[0], 2 / 3 * (1.7**2 - 1 / 1.7), rtol=1e-14)


def test_approximations_slopes_and_symmetry():
    d = jnp.array([1e-5])
    w = jnp.linspace(0, 1, 5)
    # small-D slopes (roscoe.md §6.5): spheroids 4µD, sheared sphere 2√3 µD, the same for every w; the next
    # term is O(D²) relative to D, i.e. 1e-5
    np.testing.assert_allclose(np.asarray(roscoe.oblate_von_mises(d, w)) / 1e-5, 4.0, rtol=5e-5)
    np.testing.assert_allclose(np.asarray(roscoe.prolate_von_mises(d, w)) / 1e-5, 4.0, rtol=5e-5)
    np.testing.assert_allclose(np.asarray(roscoe.sheared_sphere_von_mises(d, w)) / 1e-5, 2 * SQRT3, rtol=5e-5)
    # sheared sphere symmetric about w = ½ with its minimum there; oblate falls, prolate rises with w
    ws = jnp.linspace(0, 1, 11)
    shear = np.asarray(roscoe.sheared_sphere_von_mises(0.5, ws))
    np.testing.assert_allclose(shear, shear[::-1], rtol=1e-14)
    assert np.argmin(shear) == 5
    assert np.all(np.diff(np.asarray(roscoe.oblate_von_mises(0.5, ws))) < 0)
    assert np.all(np.diff(np.asarray(roscoe.prolate_von_mises(0.5, ws))) > 0)
    # (3.49) spheroid and (3.53) simple shear equal the generic von Mises of their stretches
    a = jnp.array([0.7, 1.3])
    spheroid = jnp.stack([a, a, a**-2], 1)
    np.testing.assert_allclose(
        roscoe.spheroid_von_mises(a, 0.3), roscoe.von_mises_stress(spheroid, 0.3), rtol=1e-14
    )
    sheared = jnp.stack([a, 1 / a, jnp.ones(2)], 1)
    np.testing.assert_allclose(
        roscoe.simple_shear_von_mises(a, 0.3), roscoe.von_mises_stress(sheared, 0.3), rtol=1e-14
    )


def test_closed_forms_under_jit_vmap_and_grad():
    d = jnp.linspace(0.1, 0.6, 4)
    for fn in (roscoe.oblate_von_mises, roscoe.prolate_von_mises, roscoe.sheared_sphere_von_mises):
        mapped = jax.vmap(jax.jit(fn), in_axes=(0, None))(d, 0.4)
        np.testing.assert_allclose(np.asarray(mapped), np.asarray(fn(d, 0.4)), rtol=1e-14)  # same arithmetic
        slope = jax.grad(fn, argnums=(0, 1))(0.3, 0.4)
        fd = [
            (float(fn(0.3 + e[0], 0.4 + e[1])) - float(fn(0.3 - e[0], 0.4 - e[1]))) / 2e-6
            for e in ((1e-6, 0), (0, 1e-6))
        ]
        np.testing.assert_allclose(np.asarray(slope), fd, rtol=1e-7)  # central differences, h = 1e-6
    stretches = jnp.array([1.4, 0.8, 1 / 1.12])
    grad = jax.grad(lambda a: roscoe.von_mises_stress(a, 0.6))(stretches)
    assert np.all(np.isfinite(np.asarray(grad)))
    # at the sphere the von Mises stress has a kink: a finite (zero) gradient, not NaN
    np.testing.assert_array_equal(
        np.asarray(jax.grad(lambda a: roscoe.von_mises_stress(a, 0.6))(jnp.ones(3))), 0.0
    )


# ---------------------------------------------------------------------------------------------- shear: tables


@pytest.mark.slow
def test_full_reference_table(batch):
    states, _ = batch
    s = states["table"]
    t = TABLE_6_3
    # each column printed with 6 decimals (θ 4, σ_vM/(η0κ) 5): half a unit in the last place, plus rounding
    np.testing.assert_allclose(s.stretches, t[:, 3:6], atol=6e-7)
    np.testing.assert_allclose(np.degrees(s.inclination), t[:, 6], atol=6e-5)
    np.testing.assert_allclose(s.tank_treading, t[:, 7], atol=6e-7)
    np.testing.assert_allclose(s.taylor_deformation, t[:, 8], atol=6e-7)
    np.testing.assert_allclose(s.von_mises, t[:, 9], atol=6e-7)
    np.testing.assert_allclose(s.von_mises_per_fluid_stress, t[:, 10], atol=6e-6)
    np.testing.assert_allclose(s.viscous_shear_stress, t[:, 11], atol=6e-7)
    assert np.all(s.converged) and np.all(s.status == roscoe.STATUS_CONVERGED)
    np.testing.assert_allclose(np.prod(s.stretches, axis=1), 1.0, rtol=1e-14)  # incompressible


def test_direct_alpha1_equals_two(batch):
    states, _ = batch
    s = states["direct"]
    # Ca given with 10 digits: α1 = 2 to ~1e-10, the other columns to their 10 printed digits
    np.testing.assert_allclose(s.stretches[:, 0], 2.0, atol=2e-9)
    for i, (_, (a2, a3, theta, nu, d, vm)) in enumerate(DIRECT):
        np.testing.assert_allclose(s.stretches[i, 1:], [a2, a3], atol=2e-9)
        np.testing.assert_allclose(np.degrees(s.inclination[i]), theta, atol=2e-8)
        np.testing.assert_allclose([s.taylor_deformation[i], s.von_mises[i]], [d, vm], atol=2e-9)
        if nu is not None:
            np.testing.assert_allclose(s.tank_treading[i], nu, atol=2e-9)


def test_fig_a1_printed_values_and_viscosity_ratio(batch):
    states, _ = batch
    d1, d0 = states["fig_phi1"].taylor_deformation, states["fig_phi0"].taylor_deformation
    # the thesis prints 2 decimals, and its Ca labels are rounded too (roscoe.md §6.1): atol 0.006
    np.testing.assert_allclose(d1, FIG_A1[:, 1], atol=6e-3)
    np.testing.assert_allclose(d1, FIG_A1[:, 2], atol=6e-5)  # 4 printed digits
    np.testing.assert_allclose(d0, FIG_A1[:, 3], atol=6e-5)
    assert np.max(np.abs(d0 - FIG_A1[:, 1])) > 0.1  # φ = 0 does not reproduce the printed curve


def test_independent_scipy_reference(batch):
    states, _ = batch
    state = states["scipy"]
    for i, point in enumerate(SCIPY_POINTS):
        a1, a2, theta = _scipy_state(*point)
        # scipy: brentq to 4e-16 on α1 and α2, difference-quotient g′ (~1e-13 for these shapes), so 1e-10
        np.testing.assert_allclose(np.asarray(state.stretches[i, :2]), [a1, a2], rtol=1e-10)
        np.testing.assert_allclose(float(state.inclination[i]), theta, rtol=1e-10)


def test_small_capillary_limits(batch):
    states, _ = batch
    s = states["small"]
    ca = 1e-5
    phi = np.array([p for _, p in SMALL])
    # linear theory (roscoe.md §6.2) for every w, φ: the relative corrections are O(Ca) = 1e-5
    np.testing.assert_allclose(s.taylor_deformation / ca, 1.25, rtol=3e-5)
    np.testing.assert_allclose((np.pi / 4 - s.inclination) / ca, (3 + 2 * phi) / 4, rtol=5e-5)
    np.testing.assert_allclose(s.von_mises_per_fluid_stress, roscoe.SPHERE_STRESS_RATIO, rtol=3e-5)
    np.testing.assert_allclose(s.tank_treading, -0.5, atol=1e-8)  # −1/2 + O(Ca²)
    np.testing.assert_allclose(s.viscous_shear_stress, 2.5 * phi * ca, rtol=5e-5, atol=1e-15)
    # Ca = 0: the rest state exactly, with the linear-theory slope dD/dCa = 5/4
    z = states["zero"]
    np.testing.assert_array_equal(z.stretches, 1.0)
    np.testing.assert_allclose(z.inclination, np.pi / 4, rtol=1e-15)
    np.testing.assert_allclose(z.von_mises_per_fluid_stress, roscoe.SPHERE_STRESS_RATIO, rtol=1e-15)


@pytest.mark.slow
def test_rest_state_slope(batch, derivatives):
    _, _, tangents = derivatives
    _, (_, slices) = batch
    d_dca = tangents[0][slices["zero"], 5]  # dD/dCa at Ca = 0 (forward mode through the linear theory)
    np.testing.assert_allclose(d_dca, 1.25, rtol=1e-12)


def test_high_capillary_stress_ratios(batch):
    states, _ = batch
    s = states["high"]
    ratio = s.von_mises_per_fluid_stress
    # roscoe.md §6.2 [derived]: shallow minimum 2.897 near Ca = 8.3 and the asymptote ≈ 2.952 (printed with 3-4
    # digits); pub3's "→ 3" and "2 : −1 : −1" are approximate (rtol 3 %)
    np.testing.assert_allclose(ratio[0], 2.897, atol=6e-4)
    np.testing.assert_allclose(ratio[1], 2.952, atol=6e-4)
    np.testing.assert_allclose(ratio[1], 3.0, rtol=0.03)
    assert 2.89 < ratio[2] < 3.0 and 2.89 < ratio[3] < 3.0
    principal = s.principal_stresses[1] / s.capillary_number[1]
    np.testing.assert_allclose(principal, [1.966, -1.062, -0.904], atol=6e-4)
    np.testing.assert_allclose(principal / principal[0], [1.0, -0.5, -0.5], atol=0.05)
    np.testing.assert_allclose(s.viscous_shear_stress[1], 1.0, atol=1e-6)  # σ12 → η1κ = σ_f for φ = 1
    np.testing.assert_allclose(s.stretches[1, 2] / s.stretches[1, 0], 0.229, atol=6e-4)  # α3 grows like α1
    assert s.inclination[1] < 1e-3


@pytest.mark.slow
def test_mooney_rivlin_turn_near_w_07(batch):
    states, _ = batch
    d = states["order"].taylor_deformation  # Ca = 1; w = 0.85, 1, 0.6
    assert d[0] < d[1] < d[2]  # roscoe.md §6.4
    # σ_vM at fixed D depends on the shape only: solve u = ln(α1/α2) = ln((1+D)/(1−D)) on the w family
    ws = jnp.array([1.0, 0.9, 0.8, 0.75, 0.7, 0.65, 0.6, 0.5, 0.25, 0.0])
    table = np.array([3.2334, 3.4938, 3.6527, 3.6931, 3.7088, 3.7012, 3.6722, 3.5592, 3.0415, 2.3199])

    def at_fixed_d(w):
        family = shear_internals.build_family(w, jnp.log(10.0), 48, 8)
        target = jnp.log(4.0)  # D = 0.6
        a = jnp.log(target / 2.5)
        for _ in range(25):
            value, slope = jax.jvp(lambda a_: family._parts(a_)[2], (a,), (jnp.ones_like(a),))
            a = a - (value - target) / slope
        s, x, *_ = family._parts(a)
        return roscoe.von_mises_stress(jnp.exp(jnp.stack([s, -s / 2 - x, x - s / 2])), w)

    vm = np.asarray(jax.jit(jax.vmap(at_fixed_d))(ws))
    np.testing.assert_allclose(vm, table, rtol=2e-4)  # the spec interpolated on an α1 grid: ~4 digits
    assert 0.65 <= float(ws[np.argmax(vm)]) <= 0.75


@pytest.mark.slow
def test_shape_root_unique_with_corrected_sign():
    """(A.105) in α2 for fixed α1: one root with the corrected N2; the printed sign gives several."""

    def residual(b, a, w, printed):
        s, x = jnp.exp(a), jnp.exp(b)
        terms = shear_internals._terms(s, x, w, 8)
        n2 = terms.n2
        if printed:
            a1, a2 = jnp.exp(s), jnp.exp(-s / 2 - x)
            n2 = w * (a1**2 + a2**2 - 2 / (a1 * a2) ** 2) + (1 - w) * (
                1 / a2**2 + 1 / a1**2 - 2 * (a1 * a2) ** 2
            )
        return n2 - terms.n1 * terms.j_over_i  # (A.105) × 1/I, the sign of N2·I − N1·J

    b = jnp.linspace(-14.0, 3.0, 3000)  # α2 from (1 − 1e-6)·α3 down to ~e^-20·α3
    alpha1 = jnp.array([1.01, 1.2, 1.5, 2.0, 3.0, 5.0, 10.0, 30.0])
    w = jnp.array([0.0, 0.1, 0.5, 0.9, 1.0])
    grid = jax.vmap(
        jax.vmap(jax.vmap(residual, (0, None, None, None)), (None, 0, None, None)), (None, None, 0, None)
    )
    changes = {}
    for printed in (False, True):
        values = np.asarray(jax.jit(grid, static_argnums=3)(b, jnp.log(jnp.log(alpha1)), w, printed))
        changes[printed] = np.sum(np.diff(np.sign(values), axis=-1) != 0, axis=-1)
    assert np.all(changes[False] == 1)
    assert np.any(changes[True] > 1)


# ---------------------------------------------------------------------------------------------- shear: sweep, grads


@pytest.mark.slow
def test_stability_sweep(batch):
    states, _ = batch
    s = states["sweep"]
    points = np.array([[ca, w, phi] for ca in SWEEP_CA for w in SWEEP_W for phi in SWEEP_PHI])
    limits = {phi: float(roscoe.capillary_number_limit(0.0, phi)) for phi in SWEEP_PHI}
    # no steady state exactly where the w = 0 branch has turned back (above its fold Ca_max(φ))
    expected_missing = (points[:, 1] == 0) & (points[:, 0] > np.array([limits[p] for p in points[:, 2]]))
    np.testing.assert_array_equal(~s.converged, expected_missing)
    assert np.all(s.status[expected_missing] == roscoe.STATUS_NO_STEADY_STATE)
    ok = s.converged
    for name in ("stretches", "inclination", "tank_treading", "taylor_deformation", "von_mises"):
        assert np.all(np.isfinite(getattr(s, name)[ok])), name
        assert np.all(np.isnan(getattr(s, name)[~ok])), name
    # canonical branch: α1 > 1 > α2, α2 < α3, 0 < θ <= π/4, α1 grows with Ca
    a = s.stretches[ok]
    assert np.all((a[:, 0] > 1) & (a[:, 1] < 1) & (a[:, 1] < a[:, 2]) & (a[:, 2] <= a[:, 0]))
    assert np.all((s.inclination[ok] > 0) & (s.inclination[ok] <= np.pi / 4))
    np.testing.assert_allclose(s.taylor_deformation[ok], s.taylor_deformation_shear_plane[ok], rtol=0)


@pytest.fixture(scope="module")
def derivatives(batch):
    """Diagonal Jacobian d(outputs_i)/d(Ca_i, w_i, φ_i) of the whole batch by forward mode (one compile)."""
    points, _ = batch[1]
    x = jnp.asarray(points)

    def outputs(x):
        return _outputs(roscoe.steady_shear(x[:, 0], x[:, 1], x[:, 2], throw=False, max_iterations=80))

    directions = jnp.stack([jnp.zeros_like(x).at[:, k].set(1.0) for k in range(3)])
    _, tangents = jax.jit(jax.vmap(lambda t: jax.jvp(outputs, (x,), (t,)), out_axes=(None, 0)))(directions)
    return x, outputs, np.asarray(tangents)


@pytest.mark.slow
def test_gradients_against_finite_differences(batch, derivatives):
    x, outputs, tangents = derivatives
    _, slices = batch[1]
    rows = np.r_[slices["table"], slices["direct"]]  # moderate states with every w, φ used above
    bounds = [(0.0, np.inf), (0.0, 1.0), (0.0, np.inf)]
    for k in range(3):
        value = np.asarray(x[:, k])
        h = 1e-6 * np.maximum(np.abs(value), 1e-3 if k == 0 else 1.0)  # relative in Ca, absolute in w, φ
        at_bound = (value - h < bounds[k][0]) | (value + h > bounds[k][1])
        h = np.where(at_bound, 1e-2 * h, h)  # one-sided there, with O(h) truncation: a smaller step
        hi, lo = np.minimum(value + h, bounds[k][1]), np.maximum(value - h, bounds[k][0])
        plus, minus = (np.asarray(outputs(x.at[:, k].set(v))) for v in (hi, lo))
        fd = (plus - minus) / (hi - lo)[:, None]
        # central differences: truncation O(h²) ~ 1e-12 relative, rounding ~1e-16/h ~ 1e-10 of the outputs;
        # one-sided (w = 0 or 1, h = 1e-8): truncation h f″/2 <~ 1e-7 (f″ reaches ~5 near w = 1 for φ = 0),
        # rounding ~1e-8
        np.testing.assert_allclose(tangents[k][rows], fd[rows], rtol=1e-5, atol=1e-6, err_msg=f"input {k}")


def test_gradients_finite_over_the_sweep(batch, derivatives):
    _, _, tangents = derivatives
    states, (points, slices) = batch
    ok = states["sweep"].converged
    sweep = tangents[:, slices["sweep"]]
    assert np.all(np.isfinite(sweep[:, ok]))
    np.testing.assert_array_equal(sweep[:, ~ok], 0.0)  # no steady state: zero (not NaN) tangents


@pytest.mark.slow
def test_reverse_mode_matches_forward_mode(batch, derivatives):
    """jax.grad through the implicit-function rule (linearised and transposed) equals the forward tangents."""
    _, _, tangents = derivatives
    _, (points, slices) = batch
    row = slices["table"].start + 15  # w = 0.7, φ = 1, Ca = 1

    def loss(p):
        state = roscoe.steady_shear(p[0], p[1], p[2])
        return state.von_mises + 0.3 * state.inclination

    grad = np.asarray(jax.jit(jax.grad(loss))(jnp.asarray(points[row])))
    expected = tangents[:, row, 6] + 0.3 * tangents[:, row, 3]  # (d/dCa, d/dw, d/dφ) of σ_vM/µ + 0.3 θ
    np.testing.assert_allclose(grad, expected, rtol=1e-12)  # the same linear solve, transposed


# ---------------------------------------------------------------------------------------------- family, limit


@pytest.mark.slow
def test_shape_family_curve_matches_pointwise(batch):
    states, _ = batch
    table = states["table"]
    w_rows = TABLE_6_3[:, 0] == 1.0
    ca, phi = jnp.asarray(TABLE_6_3[w_rows, 2]), jnp.asarray(TABLE_6_3[w_rows, 1])
    curve = roscoe.steady_shear_curve(ca, 1.0, phi)
    # the family (48 nodes, α1 <= 4.1) interpolates the shape to ~1e-13; Newton on it to 1e-12
    np.testing.assert_allclose(np.asarray(curve.stretches), table.stretches[w_rows], rtol=1e-11)
    np.testing.assert_allclose(np.asarray(curve.inclination), table.inclination[w_rows], rtol=1e-11)
    np.testing.assert_allclose(np.asarray(curve.von_mises), table.von_mises[w_rows], rtol=1e-11)
    # w = 0 across the fold: the lower branch below, a clear status above
    family = roscoe.shape_family(0.0)
    fold = roscoe.capillary_number_limit(0.0, jnp.array([1.0, 0.0]), family=family)
    np.testing.assert_allclose(
        np.asarray(fold), [0.8462, 0.4906], atol=6e-5
    )  # 0.8462: roscoe.md §4.1; 0.4906 (φ = 0): computed here, cross-checked by the sweep
    below = roscoe.steady_shear_curve(jnp.array([0.5, 0.84, 0.85, 2.0]), family=family, throw=False)
    np.testing.assert_array_equal(np.asarray(below.status), [0, 0, 1, 1])
    np.testing.assert_allclose(float(below.stretches[0, 0]), 2.392590, atol=6e-7)  # table row w = 0
    assert float(below.stretches[1, 0]) < 12.17  # lower branch: below the fold stretch
    with pytest.raises(ValueError, match="no steady tank-treading state"):
        roscoe.steady_shear_curve(jnp.array([0.9, 0.95]), family=family)  # 2 points: the compiled size
    # saturating viscosity ratio: no fold, the shape saturates (θ → 0) instead
    assert np.isinf(float(roscoe.capillary_number_limit(1.0, 5.0)))


@pytest.mark.slow
def test_pointwise_agrees_with_curve_for_a_viscous_interior():
    """Issue 13: at φ = 1e3, steady_shear reported "no steady state" for Ca >= 0.1 where steady_shear_curve
    converges. The continuation started from the linear theory at Ca = 0.2, where for φ >> 1 it is far off
    (θ = π/4 − (3 + 2φ)Ca/4 is valid for (3 + 2φ)Ca <~ 1); it now starts at 0.2·5/(3 + 2φ)."""
    ca = jnp.array([0.1, 0.3, 1.0, 3.0])
    pointwise = roscoe.steady_shear(ca, 1.0, 1e3, throw=False)
    curve = roscoe.steady_shear_curve(ca, 1.0, 1e3, throw=False)
    assert np.all(np.asarray(pointwise.converged)) and np.all(np.asarray(curve.converged))
    np.testing.assert_allclose(np.asarray(pointwise.stretches), np.asarray(curve.stretches), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(pointwise.inclination), np.asarray(curve.inclination), rtol=1e-9)
    # the shape saturates at D ≈ 1.25/φ while θ → 0
    np.testing.assert_allclose(np.asarray(pointwise.taylor_deformation), 1.25e-3, rtol=2e-3)


# ---------------------------------------------------------------------------------------------- elongation


@pytest.mark.slow
def test_elongation_tensile_values_and_limits():
    state = roscoe.steady_elongation(jnp.array([0.1, 0.3, 0.5, 1e-6, 0.58]), branch="tensile", throw=False)
    a1 = np.asarray(state.stretches[:, 0])
    np.testing.assert_allclose(a1[:3], [1.154805, 1.569584, 2.425108], atol=6e-7)  # roscoe.md §7, 7 digits
    np.testing.assert_allclose((a1[3] - 1) / 1e-6, 2.5 / SQRT3, rtol=1e-5)  # α1 ≈ 1 + (5/2)η0ξ/µ
    np.testing.assert_allclose(np.asarray(state.stretches[:4, 1]), a1[:4] ** -0.5, rtol=1e-15)
    vm = np.asarray(state.von_mises)
    np.testing.assert_allclose(vm[:3], a1[:3] ** 2 - 1 / a1[:3], rtol=1e-13)
    # near α1 = 1 the test's own a1² − 1/a1 cancels; ln a1 carries ~1e-16/1.4e-6 relative error
    np.testing.assert_allclose(vm[3], np.expm1(3 * np.log(a1[3])) / a1[3], rtol=1e-9)
    # existence limits (roscoe.md §7: 0.5774 tensile, 0.4962 compressive; nozzle_exit.md §4.2: +0.6668 and
    # −0.5730 for (α1² − 1/α1) g″2, 4 digits)
    np.testing.assert_allclose(float(state.limit[0]), 0.6668 * SQRT3 / 2, atol=1e-4)
    assert int(state.status[4]) == roscoe.STATUS_NO_STEADY_STATE and np.isnan(vm[4])  # 0.58 > 0.5774
    limits = np.asarray(roscoe.elongation_limit(jnp.array([1.0, 0.5])))  # compressive (the default)
    np.testing.assert_allclose(limits[0], 0.5730 * SQRT3 / 2, atol=1e-4)
    assert np.isinf(limits[1])  # Mooney-Rivlin cells stiffen in compression: no limit for w = 0.5
    compressive = roscoe.steady_elongation(
        jnp.array([0.4, 0.5, 2.0]), jnp.array([1.0, 1.0, 0.5]), throw=False
    )
    np.testing.assert_array_equal(np.asarray(compressive.status), [0, 1, 0])
    assert float(compressive.stretches[2, 0]) < 1 < float(compressive.stretches[2, 1])
    with pytest.raises(ValueError, match="existence limit"):
        roscoe.steady_elongation(jnp.array([0.1, 0.3, 0.5, 1e-6, 0.58]), branch="tensile")


@pytest.mark.slow
def test_elongation_gradients():
    def f(x):
        state = roscoe.steady_elongation(x[0], x[1], branch="tensile")
        return jnp.stack([state.stretches[0], state.von_mises, state.limit])

    x = jnp.array([0.3, 0.8])
    jac = np.asarray(jax.jit(jax.jacfwd(f))(x))
    fd = np.stack(
        [(np.asarray(f(x.at[k].add(1e-6))) - np.asarray(f(x.at[k].add(-1e-6)))) / 2e-6 for k in range(2)], 1
    )
    np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-8)  # central differences, h = 1e-6
    assert jac[2, 0] == 0.0  # the limit does not depend on the stress


# ---------------------------------------------------------------------------------------------- nozzle


@pytest.fixture(scope="module")
def pub3_solutions():
    """[pub3] Table I inks (Cross η0 = 10 Pa s, K = 0.05 s) in R = 50 µm at their pressure gradients."""
    return {
        alpha: pipe.solve(rheology.Cross(10.0, 0.05, alpha), 50e-6, pressure_gradient=-g)
        for alpha, g in ((0.0, 8.0e7), (0.6, 2.54e7), (0.75, 1.74e7))
    }


@pytest.mark.slow
def test_nozzle_profile_matches_pub3_table(pub3_solutions):
    # roscoe.md §9 (4-5 significant digits): α, r, σ_f, γ̇, η, D, α1, α2, θ, σ_vM, ν
    rows = [
        (0.0, 12e-6, 480.0, 96.00, 5.000, 0.4280, 1.5642, 0.6265, 21.83, 1818.6, -33.14),
        (0.0, 24e-6, 960.0, 192.0, 5.000, 0.6036, 1.9635, 0.4853, 13.88, 3274.1, -44.72),
        (0.0, 36e-6, 1440.0, 288.0, 5.000, 0.6979, 2.2839, 0.4063, 10.09, 4634.0, -49.66),
        (0.6, 36e-6, 457.2, 257.57, 1.7751, 0.4157, 1.5419, 0.6364, 22.43, 1744.1, -90.84),
        (0.75, 36e-6, 313.2, 221.40, 1.4147, 0.3231, 1.3906, 0.7114, 27.09, 1252.2, -89.77),
    ]
    for alpha, r, *expected in rows:
        p = roscoe.nozzle_shear_profile(pub3_solutions[alpha], jnp.array([r]), 1000.0, cell_radius=8e-6)
        got = [
            p.fluid_stress[0], p.shear_rate[0], p.viscosity[0], p.state.taylor_deformation[0],
            p.state.stretches[0, 0], p.state.stretches[0, 1], p.state.inclination_degrees[0],
            p.von_mises_stress[0], p.tank_treading_frequency[0],
        ]  # fmt: skip
        np.testing.assert_allclose(
            np.asarray(got, dtype=float), expected, rtol=1.5e-4, atol=6e-3, err_msg=str(alpha)
        )
        assert bool(p.valid[0])
    # method (i): the maximum at pub3's 4.5 R_c equals the 36 µm row; the default offset is A − R_c
    peak = roscoe.maximum_cell_stress(pub3_solutions[0.6], 8e-6, 1000.0, max_offset=36e-6)
    np.testing.assert_allclose(float(peak.von_mises_stress), 1744.1, rtol=5e-5)
    default = roscoe.maximum_cell_stress(pub3_solutions[0.6], 8e-6, 1000.0)
    np.testing.assert_allclose(float(default.radial_position), 42e-6, rtol=1e-15)
    assert float(default.von_mises_stress) > float(peak.von_mises_stress)
    assert not bool(roscoe.nozzle_shear_profile(pub3_solutions[0.6], 4e-6, 1000.0, cell_radius=8e-6).valid)


def test_exit_elongation_matches_nozzle_exit_table():
    # nozzle_exit.md §5.2: u_avg = 5 mm/s in R = 50 µm, µ = 1 kPa, compressive branch
    flow = np.pi * (50e-6) ** 2 * 5e-3
    expected = {0.0: (433.0, 0.4345, 1.517, 2113.0), 0.75: (163.9, 0.7819, 1.131, 667.0)}
    for alpha, (stress, a1, a2, vm) in expected.items():
        solution = pipe.solve(rheology.Cross(10.0, 0.05, alpha), 50e-6, flow_rate=flow)
        estimate = roscoe.exit_elongation(solution, 1000.0)
        got = [
            estimate.elongational_stress,
            estimate.state.stretches[0],
            estimate.state.stretches[1],
            estimate.von_mises_stress,
        ]
        # the spec evaluated (16) with Table I's u_max/u_avg rounded to 3-4 digits: ε̇ differs by up to 0.1 %
        np.testing.assert_allclose(np.asarray(got, dtype=float), [stress, a1, a2, vm], rtol=1.5e-3)
        soft = roscoe.exit_elongation(solution, 500.0, throw=False)  # µ = 500 Pa: no solution for α = 0
        if alpha == 0.0:
            assert int(soft.state.status) == roscoe.STATUS_NO_STEADY_STATE
        else:
            # near the existence limit the 0.1 % difference in ε̇ (above) is amplified to 0.05 % in α1
            np.testing.assert_allclose(float(soft.state.stretches[0]), 0.5800, rtol=1.5e-3)


def test_dimensional_inputs_and_errors():
    state = roscoe.steady_shear_dimensional(1000.0, fluid_stress=480.0, shear_rate=96.0)
    np.testing.assert_allclose(float(state.von_mises_stress), 1818.6, rtol=5e-5)
    np.testing.assert_allclose(float(state.tank_treading_frequency), -33.14, rtol=2e-4)
    other = roscoe.steady_shear_dimensional(1000.0, viscosity=5.0, shear_rate=96.0)
    np.testing.assert_allclose(float(other.von_mises_stress), float(state.von_mises_stress), rtol=1e-14)
    assert roscoe.steady_shear_dimensional(1000.0, fluid_stress=480.0).tank_treading_frequency is None
    for call, match in (
        (lambda: roscoe.steady_shear(-0.1), "capillary_number"),
        (lambda: roscoe.steady_shear(0.5, 1.2), "'w'"),
        (lambda: roscoe.steady_shear(0.5, 1.0, -1.0), "viscosity_ratio"),
        (lambda: roscoe.steady_shear_dimensional(1000.0, viscosity=5.0), "shear_rate"),
        (lambda: roscoe.steady_shear_dimensional(0.0, fluid_stress=1.0), "shear_modulus"),
        (lambda: roscoe.steady_elongation(0.1, branch="uniaxial"), "unknown branch"),
        (lambda: roscoe.von_mises_stress(jnp.ones(2)), "3 components"),
    ):
        with pytest.raises(ValueError, match=match):
            call()


# ---------------------------------------------------------------------------------------------- CLI


def _cli(*argv):
    parser = argparse.ArgumentParser(prog="jaxprint")
    _cli_roscoe.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(list(argv))
    return args.handler(args)


def test_cli_capillary_table_and_json(capsys):
    assert _cli("roscoe", "--ca", "0.5,1", "--w", "0.7") == 0
    out = capsys.readouterr().out
    assert "Mooney-Rivlin w = 0.7" in out and "1.655670" in out and "2.231310" in out  # table rows
    assert _cli("roscoe", "--ca-range", "0.5:1:2", "--w", "0.7", "--json") == 0
    result = json.loads(capsys.readouterr().out)
    assert result["inputs"] == {"w": 0.7, "viscosity_ratio": 1.0}
    expected = roscoe.steady_shear(jnp.array([0.5, 1.0]), 0.7)
    for row, k in zip(result["states"], range(2), strict=True):
        assert row["stretches"] == pytest.approx(np.asarray(expected.stretches[k]).tolist(), abs=0, rel=1e-14)
        assert row["von_mises"] == pytest.approx(float(expected.von_mises[k]), abs=0, rel=1e-14)
        assert row["status"] == 0 and row["converged"] is True
    assert _cli("roscoe", "--ca", "0.5,1.2", "--w", "0", "--json") == 0
    rows = json.loads(capsys.readouterr().out)["states"]
    assert rows[1]["status"] == 1 and rows[1]["von_mises"] is None  # no steady state: null, not NaN


@pytest.mark.slow
def test_cli_stress_and_printing_modes(capsys, tmp_path):
    assert (
        _cli("roscoe", "--fluid-stress", "480Pa,0.96kPa", "--mu", "1kPa", "--shear-rate", "96/s", "--json")
        == 0
    )
    rows = json.loads(capsys.readouterr().out)["states"]
    assert rows[0]["von_mises_stress"] == pytest.approx(1818.64, abs=0, rel=1e-5)
    assert rows[0]["tank_treading_frequency"] == pytest.approx(-33.136, abs=0, rel=1e-4)
    plot = tmp_path / "nozzle.png"
    argv = ["roscoe", "--model", "cross", "--eta0", "10", "--K", "0.05", "--alpha", "0.6", "--radius", "50um",
            "--pressure-gradient=-2.54e7", "--mu", "1kPa", "--cell-radius", "8um", "--max-offset", "36um"]  # fmt: skip
    assert _cli(*argv, "--json", "--plot", str(plot)) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["maximum_cell_stress"]["von_mises_stress"] == pytest.approx(1744.08, abs=0, rel=1e-5)
    assert result["maximum_cell_stress"]["radial_position"] == pytest.approx(36e-6, abs=0, rel=1e-15)
    assert len(result["profile"]) == _cli_roscoe.DEFAULT_NOZZLE_POINTS
    assert result["exit_elongation"]["branch"] == "compressive" and result["exit_elongation"]["converged"]
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert _cli(*argv) == 0
    assert "maximum cell stress during printing" in capsys.readouterr().out
    with pytest.raises(FileExistsError):  # no silent overwrite (cli.main reports it with exit status 2)
        _cli(*argv, "--plot", str(plot))
    for bad, match in (
        (("roscoe",), "give capillary numbers"),
        (("roscoe", "--fluid-stress", "1kPa"), "--mu"),
        (("roscoe", "--ca", "0.1", "--w", "2"), "--w"),
        (("roscoe", "--ca-range", "1:0.5:3"), "START <= STOP"),
        (("roscoe", "--ca", "0.1", "--mu", "1kPa"), "--mu"),
    ):
        with pytest.raises(ValueError, match=match):
            _cli(*bad)
