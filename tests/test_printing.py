"""Tests of jaxprint.printing against independent oracles (spec ``pipe.md`` §5, thesis 3.1.2, 5.3; pub3).

Oracles used: the transcribed/derived tables of ``pipe.md`` §5 (compared to the printed digits: half a unit of
the last printed digit), mpmath quadrature of (3.28), the mpmath pipe reference ``tests/oracles/
pipe_reference.json`` (independent of jaxprint), Gauss–Legendre quadratures written here in numpy, finite
differences and forward-mode autodiff of the velocity fields (for continuity and the strain rate), and
closed forms evaluated through independent code paths (piecewise solver, generic quadrature solver).
"""

from __future__ import annotations

import json
import pathlib

import jax
import jax.numpy as jnp
import mpmath as mp
import numpy as np
import pytest

from jaxprint import pipe, printing, rheology

ORACLES = pathlib.Path(__file__).parent / "oracles"

# pub3 Table I inputs (pipe.md §4.6): Cross-3 with η0 = 10 Pa s, K = 0.05 s; A = 50 µm; ū = 5 mm/s.
PUB3_RADIUS = 50e-6
PUB3_FLOW_RATE = np.pi * PUB3_RADIUS**2 * 5e-3
PUB3_ALPHA = np.array([0.0, 0.15, 0.30, 0.45, 0.60, 0.75])


def _printed(values: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Values transcribed as strings and the tolerance of their printed digits (half a unit of the last)."""
    numbers = np.array([float(v) for v in values])
    decimals = np.array([len(v.split(".")[1]) if "." in v else 0 for v in values])
    return numbers, 0.5 * 10.0 ** (-decimals) * (1 + 1e-9)


def _assert_printed(actual, values: list[str]):
    expected, tolerance = _printed(values)
    actual = np.asarray(actual)
    bad = np.abs(actual - expected) > tolerance
    assert not np.any(bad), f"actual {actual[bad]} vs printed {expected[bad]} (tolerance {tolerance[bad]})"


# ============================================================================================ fixtures


@pytest.fixture(scope="module")
def pub3_solutions():
    """The six pub3 Table I flow-rate-driven Cross solves, batched by vmap (one compilation)."""

    def one(alpha):
        return pipe.solve(rheology.Cross(10.0, 0.05, alpha), PUB3_RADIUS, flow_rate=PUB3_FLOW_RATE)

    return jax.jit(jax.vmap(one))(jnp.asarray(PUB3_ALPHA))


@pytest.fixture(scope="module")
def reference_cases():
    with open(ORACLES / "pipe_reference.json") as f:
        return json.load(f)["cases"]


# ======================================================================================= survival, sharp

SHARP_MAX_STRESS = np.array([400.0, 500.0, 600.0, 800.0, 1000.0, 2000.0, 4000.0])
# pipe.md §5.2, sharp ω (3.26) with σ_crit = 400 Pa (thesis Fig 3.1a)
SHARP_TABLE = {
    1.0: ["1", "0.8704", "0.691358", "0.4375", "0.2944", "0.0784", "0.0199"],
    0.5: ["1", "0.848213", "0.652949", "0.395833", "0.25984", "0.066453", "0.01666"],
    0.1: ["1", "0.746368", "0.524318", "0.295432", "0.18909", "0.047273", "0.011818"],
}


@pytest.mark.parametrize("n", sorted(SHARP_TABLE))
def test_sharp_survival_table(n):
    # tolerance: half a unit of each entry's last printed digit (the entries with no decimals are exact)
    _assert_printed(printing.survival_sharp_power_law(SHARP_MAX_STRESS, 400.0, n), SHARP_TABLE[n])


def test_sharp_survival_exact_points():
    # n = 1: ω = 2x² − x⁴ exactly; x = 0.8 gives 0.8704 (all in binary-exact-ish arithmetic, rtol 1e-15)
    x = np.array([0.0, 0.25, 0.5, 0.8, 1.0])
    np.testing.assert_allclose(
        printing.survival_sharp_power_law(1.0, x, 1.0), 2 * x**2 - x**4, rtol=1e-15, atol=1e-16
    )
    # damage-free plateau: σ_max <= σ_crit gives exactly 1 (also σ_max = 0), never the turned-over formula
    np.testing.assert_array_equal(
        printing.survival_sharp_power_law(np.array([0.0, 100.0, 400.0]), 400.0, 0.3), 1.0
    )


def test_flux_fraction_check_value():
    # pipe.md §5.2 check value ω(r/R = 0.6, n = 0.4) = 0.5312956 (7 decimals printed: tolerance 5e-8)
    printed = 0.5312956
    assert abs(float(printing.flux_fraction_power_law(0.6, 0.4)) - printed) < 5e-8
    assert abs(float(printing.survival_sharp_power_law(1.0, 0.6, 0.4)) - printed) < 5e-8
    # independent oracle: quadrature of (3.14) u ∝ 1 − x^(1+1/n), ω = ∫_0^0.6 u x dx / ∫_0^1 u x dx
    # (Gauss–Legendre, 200 nodes: the integrand x − x^3.5 is smooth on [0, 1] to ~1e-15)
    nodes, weights = np.polynomial.legendre.leggauss(200)

    def integral(upper):
        x = 0.5 * upper * (nodes + 1)
        return 0.5 * upper * np.sum(weights * x * (1 - x ** (1 + 1 / 0.4)))

    np.testing.assert_allclose(
        float(printing.flux_fraction_power_law(0.6, 0.4)), integral(0.6) / integral(1.0), rtol=1e-13
    )


# ===================================================================================== survival, Gaussian

GAUSS_400_MAX = np.array([100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 800.0, 1000.0, 2000.0])
GAUSS_400_TABLE = {  # pipe.md §5.2, ω̃ with σ_crit = 400 Pa, ν = 100 Pa (thesis Fig 3.1b)
    1.0: [".999649", ".996551", ".978376", ".919008", ".807191", ".671271", ".44458", ".3045", ".082781"],
    0.5: [".999623", ".996173", ".975773", ".909409", ".786251", ".640218", ".407634", ".27184", ".070474"],
    0.1: [".999531", ".994713", ".965456", ".87258", ".711853", ".541157", ".313414", ".200881", ".050227"],
}
GAUSS_150_MAX = np.array([10.0, 50.0, 100.0, 150.0, 200.0, 300.0, 400.0, 600.0, 1000.0])
GAUSS_150_TABLE = {  # pipe.md §5.2, ω̃ with σ_crit = 150 Pa, ν = 80 Pa (Ouyang fit, thesis Fig 5.7)
    1.0: [".964669", ".936646", ".877888", ".789993", ".680514", ".459773", ".302301", ".148743", ".056201"],
    0.5: [".964453", ".934938", ".872466", ".778777", ".662633", ".432955", ".275511", ".130257", ".047822"],
    0.1: [".963826", ".929756", ".855524", ".743719", ".60815", ".359758", ".212022", ".094694", ".034092"],
}
GAUSS_150_RENORMALIZED_N1 = [
    ".994911",
    ".966009",
    ".905409",
    ".814758",
    ".701848",
    ".474186",
    ".311778",
    ".153406",
    ".057963",
]


@pytest.fixture(scope="module")
def gaussian_power_law():
    return jax.jit(printing.survival_gaussian_power_law, static_argnames=("renormalize", "order"))


@pytest.mark.parametrize("n", sorted(GAUSS_400_TABLE))
def test_gaussian_survival_table_400(gaussian_power_law, n):
    # tolerance: half a unit of the last printed digit
    _assert_printed(gaussian_power_law(GAUSS_400_MAX, 400.0, 100.0, n), GAUSS_400_TABLE[n])


@pytest.mark.parametrize("n", sorted(GAUSS_150_TABLE))
def test_gaussian_survival_table_150(gaussian_power_law, n):
    _assert_printed(gaussian_power_law(GAUSS_150_MAX, 150.0, 80.0, n), GAUSS_150_TABLE[n])


def test_gaussian_survival_renormalized(gaussian_power_law):
    _assert_printed(
        gaussian_power_law(GAUSS_150_MAX, 150.0, 80.0, 1.0, renormalize=True), GAUSS_150_RENORMALIZED_N1
    )
    # σ_max -> 0 limits: the unnormalised value is the Gaussian mass above 0 (Φ(150/80) = 0.96960, pipe.md
    # "→ 0.970"); the renormalised one is 1. Both to 1e-12 (σ_max = 1e-6 Pa leaves an O(1e-15) inner part).
    mass = 0.5 * float(mp.erfc(-150 / (80 * mp.sqrt(2))))
    np.testing.assert_allclose(gaussian_power_law(1e-6, 150.0, 80.0, 0.5), mass, atol=1e-12)
    np.testing.assert_allclose(gaussian_power_law(1e-6, 150.0, 80.0, 0.5, renormalize=True), 1.0, atol=1e-12)


def _mp_gaussian_survival(max_stress, critical_stress, spread, n):
    """mpmath oracle of (3.28): tanh-sinh quadrature split at σ_c ± 3ν, ± 10ν and σ_max, plus erfc tail."""
    sm, sc, nu, n = (mp.mpf(v) for v in (max_stress, critical_stress, spread, n))

    def integrand(s):
        x = s / sm
        omega = ((3 * n + 1) * x**2 - 2 * n * x ** (3 + 1 / n)) / (n + 1)
        return omega * mp.exp(-((s - sc) ** 2) / (2 * nu**2)) / mp.sqrt(2 * mp.pi * nu**2)

    breaks = sorted(
        {
            mp.mpf(0),
            sm,
            *[b for b in (sc - 10 * nu, sc - 3 * nu, sc, sc + 3 * nu, sc + 10 * nu) if 0 < b < sm],
        }
    )
    return float(mp.quad(integrand, breaks) + mp.erfc((sm - sc) / (mp.sqrt(2) * nu)) / 2)


# (σ_max, σ_crit, ν, n): narrow spreads (ν/σ_max down to 1e-7), a window straddling σ_max, wide spreads
# reaching below σ = 0, and non-integer exponents 3 + 1/n
ORACLE_CASES = [
    (1000.0, 400.0, 0.01, 0.5),
    (1000.0, 400.0, 1e-4, 0.3),
    (401.0, 400.0, 0.5, 0.1),
    (1000.0, 999.999, 0.01, 0.5),
    (1e4, 400.0, 100.0, 0.4),
    (10.0, 150.0, 80.0, 0.4),
    (600.0, 150.0, 80.0, 0.7),
    (1000.0, 0.0, 50.0, 0.5),
    (5.0, 400.0, 100.0, 0.05),
]


def test_gaussian_survival_vs_mpmath(gaussian_power_law):
    with mp.workdps(30):  # local precision: leaves mpmath's global state alone for other tests
        expected = np.array([_mp_gaussian_survival(*case) for case in ORACLE_CASES])
    actual = gaussian_power_law(*(np.array(column) for column in zip(*ORACLE_CASES, strict=True)))
    # the fixed 96-node rule on the ±10ν window reaches ~1e-15 on these (measured); 1e-12 leaves margin and
    # is far below the brief's 1e-8 requirement, including spreads 1e-7 of σ_max
    np.testing.assert_allclose(actual, expected, rtol=0, atol=1e-12)


def test_gaussian_survival_limits(gaussian_power_law):
    # ν -> 0 recovers the sharp curve: the difference is O(ν²ω''/2), ~1e-12 for ν = 1e-3 Pa
    sharp = printing.survival_sharp_power_law(SHARP_MAX_STRESS, 400.0, 0.5)
    np.testing.assert_allclose(gaussian_power_law(SHARP_MAX_STRESS, 400.0, 1e-3, 0.5), sharp, atol=1e-9)


# ================================================================= survival from a pipe solution (any ink)

GENERIC_RADIUS, GENERIC_WALL_STRESS = 1e-4, 1000.0
CRITICAL_FRACTIONS = np.array([0.0, 0.1, 0.3, 0.5, 0.8, 0.95, 1.0, 1.5])
# (σ_crit, ν) / σ_w pairs for the Gaussian survival, vmapped over
GAUSS_FRACTIONS = np.array([[0.4, 0.1], [0.05, 0.2], [0.9, 0.01], [1.2, 0.3]])


def _generic_and_closed(solution, n, m):
    """Generic (any-ink) survival and exit quantities next to the power-law closed forms for (n, m)."""
    sw = solution.wall_shear_stress
    sc = CRITICAL_FRACTIONS * sw
    gauss_c, gauss_nu = GAUSS_FRACTIONS[:, 0] * sw, GAUSS_FRACTIONS[:, 1] * sw
    # the generic Gaussian survival is vmapped over the stress pairs (jit + vmap over stresses)
    gauss = jax.vmap(printing.survival_gaussian, in_axes=(None, 0, 0))(solution, gauss_c, gauss_nu)
    return {
        "sharp": (printing.survival_sharp(solution, sc), printing.survival_sharp_power_law(sw, sc, n)),
        "gauss": (gauss, printing.survival_gaussian_power_law(sw, gauss_c, gauss_nu, n)),
        "rate": (printing.exit_elongation_rate(solution), printing.exit_elongation_rate_power_law(sw, m, n)),
        "stress": (
            printing.exit_elongational_stress(solution),
            printing.exit_elongational_stress_power_law(sw, n),
        ),
    }


@pytest.fixture(scope="module")
def generic_vs_closed():
    """Generic survival and exit stress against the power-law closed forms, on four code paths.

    (a) PowerLaw, exact method (closed-form pipe fields; checks the plumbing).
    (b) PowerLaw, piecewise method: an independent algorithm, exact for a power law (pipe.md §4.7);
        γ̇_w = (1000/2)² = 2.5e5 lies inside the default interpolation range 1e-6…1e6.
    (c) Cross α = 0: Newtonian with η = η0/2 = 5, through the generic quadrature solver.
    (d) Cross η0 = 2e8, K = 1e16, α = 0.5: a power law m = η0 K^(−α) = 2, n = 0.5 up to (Kγ̇)^(−α).
    (c) and (d) are one vmapped solve.
    """
    G = -2 * GENERIC_WALL_STRESS / GENERIC_RADIUS

    @jax.jit
    def run():
        power_law = rheology.PowerLaw(2.0, 0.5)
        out = {
            "a": _generic_and_closed(pipe.solve(power_law, GENERIC_RADIUS, pressure_gradient=G), 0.5, 2.0),
            "b": _generic_and_closed(
                pipe.solve(power_law, GENERIC_RADIUS, pressure_gradient=G, method="piecewise"), 0.5, 2.0
            ),
        }

        def cross(eta0, K, alpha, m):
            solution = pipe.solve(rheology.Cross(eta0, K, alpha), GENERIC_RADIUS, pressure_gradient=G)
            return _generic_and_closed(solution, 1.0 - alpha, m)

        both = jax.vmap(cross)(
            jnp.array([10.0, 2e8]), jnp.array([0.05, 1e16]), jnp.array([0.0, 0.5]), jnp.array([5.0, 2.0])
        )
        out["c"] = jax.tree_util.tree_map(lambda leaf: leaf[0], both)
        out["d"] = jax.tree_util.tree_map(lambda leaf: leaf[1], both)
        return out

    return run()


# tolerances: (a), (c) closed forms vs the same/generic quadrature: ~1e-15 measured, 1e-12 allowed;
# (b) piecewise reproduces a power law to 1e-15 (pipe.md §4.7), 1e-12 allowed;
# (d) the Cross–power-law mismatch is δ ≈ (Kγ̇)^(−α) = (1e16 · 2.5e5)^(−0.5) ≈ 2e-11 at the wall, growing
#     inwards where it weighs little; ω and σ_elong move by O((n+1)/n² · δ) ≈ 1e-10 (measured 1e-11 in ε̇,
#     1e-12 in ω): 2e-9 allowed.
GENERIC_TOLERANCE = {"a": 1e-12, "b": 1e-12, "c": 1e-12, "d": 2e-9}


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(GENERIC_TOLERANCE))
def test_generic_matches_power_law(generic_vs_closed, case):
    tol = GENERIC_TOLERANCE[case]
    values = generic_vs_closed[case]
    for quantity in ("sharp", "gauss"):
        generic, closed = values[quantity]
        np.testing.assert_allclose(generic, closed, rtol=0, atol=tol, err_msg=quantity)
    for quantity in ("rate", "stress"):
        generic, closed = values[quantity]
        np.testing.assert_allclose(generic, closed, rtol=tol, err_msg=quantity)


@pytest.mark.slow
def test_survival_sharp_vs_mpmath_reference(pub3_solutions, reference_cases):
    # ω(σ_crit = σ_w r/A) = Q(r)/Q from the mpmath reference (independent of jaxprint, 25 digits) for the six
    # pub3 Cross solutions, vmapped over solutions (one compilation); the exact solver is ~1e-13 accurate:
    # 1e-11 allowed
    expected, fractions = [], None
    for alpha in ("0", "0.15", "0.30", "0.45", "0.60", "0.75"):
        case = reference_cases[f"pub3_table1_alpha_{alpha}"]
        fractions = np.array([float(v) for v in case["profile"]["r_over_A"]])
        partial = np.array([float(v) for v in case["profile"]["partial_flow_rate"]])
        expected.append(partial / float(case["flow_rate"]))
    stresses = pub3_solutions.wall_shear_stress[:, None] * fractions[None, :]
    actual = jax.jit(jax.vmap(printing.survival_sharp))(pub3_solutions, stresses)
    np.testing.assert_allclose(actual, np.array(expected), rtol=0, atol=1e-11)
    # the α = 0 member is Newtonian (η = 5 Pa s): (3.24) with n = 1, 2x² − x⁴ (atol 1e-12 as above)
    np.testing.assert_allclose(actual[0], 2 * fractions**2 - fractions**4, rtol=0, atol=1e-12)


# ================================================================================= nozzle-exit elongation

RATIO_N = np.array([1.0, 0.8, 0.5, 0.3, 0.25, 0.2, 0.1, 0.05, 0.01])
RATIO_TABLE = [
    "0.21651",
    "0.25491",
    "0.33981",
    "0.43655",
    "0.47165",
    "0.51459",
    "0.64317",
    "0.75462",
    "0.91667",
]


def test_exit_stress_ratio_table():
    ratio = printing.exit_stress_ratio_power_law(RATIO_N)
    _assert_printed(ratio, RATIO_TABLE)  # 5 decimals printed: tolerance 5e-6
    assert abs(float(ratio[0]) - np.sqrt(3) / 8) < 1e-15  # n = 1: √3/8 exactly
    n = np.geomspace(1e-4, 1.0, 200)
    r = np.asarray(printing.exit_stress_ratio_power_law(n))
    assert np.all(np.diff(r) < 0) and np.all(r < 1)  # monotone in n, never exceeds σ_max
    # n → 0: ratio = exp(n ln(√3 n²)) (1 + O(n²)) → 1; the O(4n²) correction is 4e-8 at n = 1e-4
    np.testing.assert_allclose(r[0], np.exp(1e-4 * np.log(np.sqrt(3) * 1e-8)), rtol=1e-7)
    # (5.18) = m (√3 ε̇)^n with ε̇ from (5.16): two formulas, one identity (rtol 1e-14: a few roundings)
    sw, m = 1234.0, 3.0
    rate = printing.exit_elongation_rate_power_law(sw, m, RATIO_N)
    np.testing.assert_allclose(
        m * (np.sqrt(3) * rate) ** RATIO_N,
        printing.exit_elongational_stress_power_law(sw, RATIO_N),
        rtol=1e-14,
    )


# Note: nozzle_exit.md §5.2 lists σ_elong = 433.0, 369.3, 308.4, 253.4, 204.8, 163.9 Pa for the same cases;
# it fed the 3-digit Table I u_max into (16)/(17). The solved u_max (and the independent mpmath reference,
# test below) give pipe.md's values, e.g. 253.15 not 253.4 Pa at α = 0.45; the check is trusted here.
PUB3_RATE = ["50.0", "47.71", "44.52", "40.25", "34.74", "27.66"]  # pipe.md §5.4 ε̇ [1/s]
PUB3_STRESS = ["433.0", "369.4", "308.5", "253.2", "204.9", "163.8"]  # pipe.md §5.4 σ_elong [Pa]
# pipe.md §4.6 Table I: u_max [mm/s] and −G [Pa/m] as printed
PUB3_U_MAX_MM = ["10.0", "9.77", "9.45", "9.03", "8.47", "7.77"]


def test_pub3_exit_elongation_table(pub3_solutions):
    rate = jax.vmap(printing.exit_elongation_rate)(pub3_solutions)
    stress = jax.vmap(printing.exit_elongational_stress)(pub3_solutions)
    # tolerance: half a unit of the last printed digit. pipe.md computed these with the piecewise solver
    # (P = 1000, error ~1e-5 relative), the exact solver used here differs far below the printed digits.
    _assert_printed(rate, PUB3_RATE)
    _assert_printed(stress, PUB3_STRESS)
    _assert_printed(1e3 * pub3_solutions.u_max, PUB3_U_MAX_MM)
    # ū = 5 mm/s by construction, so ε̇ = (u_max − ū)/2R exactly (rtol 1e-12: the flow-rate solve is
    # converged to 1e-9 in ln β and then polished by two Newton steps, i.e. to machine precision)
    np.testing.assert_allclose(rate, (pub3_solutions.u_max - 5e-3) / (2 * PUB3_RADIUS), rtol=1e-12)


def test_pub3_exit_elongation_vs_mpmath_reference(pub3_solutions, reference_cases):
    # independent oracle: the mpmath reference u_max, ū of the six cases, pushed through (16)/(17) in numpy
    # with the Cross formula written out here; the exact solver agrees with it to ~1e-13: rtol 1e-10
    expected_rate, expected_stress = [], []
    for alpha in ("0", "0.15", "0.30", "0.45", "0.60", "0.75"):
        case = reference_cases[f"pub3_table1_alpha_{alpha}"]
        u_max, u_avg = float(case["u_max"]), float(case["u_avg"])
        rate = (u_max - u_avg) / (2 * float(case["radius"]))
        strain = np.sqrt(3) * rate
        expected_rate.append(rate)
        expected_stress.append(10.0 / (1 + (0.05 * strain) ** float(alpha)) * strain)
    np.testing.assert_allclose(
        jax.vmap(printing.exit_elongation_rate)(pub3_solutions), expected_rate, rtol=1e-10
    )
    np.testing.assert_allclose(
        jax.vmap(printing.exit_elongational_stress)(pub3_solutions), expected_stress, rtol=1e-10
    )


# ========================================================================================= residence time


def test_residence_time():
    # Newtonian, closed form u = −G(A² − r²)/(4η) (thesis (3.2)-(3.4)); rtol 1e-12: A² − r² cancels
    # ~2 digits at r = 0.99 A (the solver forms it from A^p − r^p with p = 1 + 1/n)
    A, G, eta, L = 1e-4, -1e6, 2.0, 0.02
    solution = pipe.solve(rheology.Newtonian(eta), A, pressure_gradient=G)
    r = np.array([0.0, 0.3, 0.7, 0.99]) * A
    np.testing.assert_allclose(
        printing.residence_time(solution, r, L), L * 4 * eta / (-G * (A**2 - r**2)), rtol=1e-12
    )
    assert np.isinf(float(printing.residence_time(solution, A, L)))  # (3.20) diverges at the wall
    # ... also for the piecewise solver under jit, whose u(A) is a ~1e-19 m/s rounding residue there
    piecewise = pipe.solve(rheology.Cross(10.0, 0.05, 0.6), A, pressure_gradient=-2e7, method="piecewise")
    assert np.isinf(float(jax.jit(printing.residence_time)(piecewise, A, L)))
    np.testing.assert_allclose(
        printing.minimum_residence_time(solution, L), L * 4 * eta / (-G * A**2), rtol=1e-14
    )
    # mean = flow-weighted average ∫τ u dA/∫u dA by quadrature of a shear-thinning profile (Cross, exact
    # method): ∫τ u dA = L·πA² exactly, so the check is of the weighting and u_avg; GL 64 nodes on the smooth
    # profile is exact to ~1e-14 (rtol 1e-12)
    solution = pipe.solve(rheology.Cross(10.0, 0.05, 0.6), A, pressure_gradient=G)
    nodes, weights = np.polynomial.legendre.leggauss(64)
    rr = 0.5 * A * (nodes + 1)
    tau = np.asarray(jax.jit(printing.residence_time)(solution, rr, L))
    u = L / tau  # τ = L/u (checked above for the Newtonian profile)
    weighted = np.sum(weights * tau * u * rr) / np.sum(weights * u * rr)
    np.testing.assert_allclose(printing.mean_residence_time(solution, L), weighted, rtol=1e-12)


# ========================================================================================= conical nozzle


def test_wall_variation_continuity_and_flux():
    # ∂(r u_r)/∂r / r + ∂u_z/∂z = 0 by central differences for a straight cone and a wavy wall, and
    # ∫ 2π r u_z dr = Ω by Gauss–Legendre quadrature, for several n
    q, r_in, theta0 = 1e-9, 2e-4, np.deg2rad(3.0)

    def wavy(z):
        return 2e-4 * (1.0 - 0.3 * z / 5e-3 + 0.05 * jnp.sin(2 * jnp.pi * z / 1e-3))

    def straight(z):
        return printing.straight_cone_wall(z, r_in, theta0)[0]

    z = np.array([0.3e-3, 1.1e-3, 2.7e-3])
    xi = np.array([0.05, 0.3, 0.6, 0.9])
    for n in (1.0, 0.5, 0.3, 0.1):
        for wall in (wavy, straight):
            radius = np.asarray(wall(jnp.asarray(z)))[:, None]
            r = xi[None, :] * radius

            def field(z_, r_, wall=wall, n=n):
                return printing.wall_variation_velocity_field(wall, z_, r_, n, q)

            # steps 1e-4 of the length scales: truncation ~1e-8·(scale)², roundoff 1e-16/1e-4: both far
            # below the 1e-6 (relative to u/R) allowed
            hz, hr = 1e-4 * 1e-3, 1e-4 * radius
            duz = (field(z[:, None] + hz, r)[0] - field(z[:, None] - hz, r)[0]) / (2 * hz)
            rur = [(r_ * field(z[:, None], r_)[1]) for r_ in (r + hr, r - hr)]
            div = (rur[0] - rur[1]) / (2 * hr) / r + duz
            scale = np.asarray(field(z[:, None], 0 * r)[0]) / radius
            assert np.max(np.abs(div / scale)) < 1e-6, (n, wall.__name__)
        # flux: 200-node GL in x = r/R integrates x(1 − x^(1+1/n)) to ~1e-15 for these n: rtol 1e-12
        nodes, weights = np.polynomial.legendre.leggauss(200)
        radius = float(wavy(1e-3))
        rr = 0.5 * radius * (nodes + 1)
        u_z, _ = printing.wall_variation_velocity(rr, radius, -0.05, n, q)
        np.testing.assert_allclose(0.5 * radius * np.sum(weights * 2 * np.pi * rr * u_z), q, rtol=1e-12)


def test_straight_cone_geometry_and_pressure():
    r_in, theta0, q, m, n, L = 2e-4, np.deg2rad(4.0), 1e-9, 3.0, 0.4, 1.5e-3
    radius, slope = printing.straight_cone_wall(np.array([0.0, L]), r_in, theta0)
    np.testing.assert_allclose(radius, [r_in, r_in - L * np.tan(theta0)], rtol=1e-15)
    np.testing.assert_allclose(slope, -np.tan(theta0), rtol=1e-15)
    # u_r = u_z (r/R) dR/dz < 0 inwards, streamlines through the apex: u_r/u_z = −r/(z_apex − z)
    z, r = 0.5e-3, 0.7 * (r_in - 0.5e-3 * np.tan(theta0))
    u_z, u_r = printing.straight_cone_velocity(z, r, r_in, theta0, n, q)
    np.testing.assert_allclose(u_r / u_z, -r / (r_in / np.tan(theta0) - z), rtol=1e-13)
    # local G from (3.18) corrected inverts the pipe solver's forward Q(G) for a power law (rtol 1e-13)
    G = printing.wall_variation_pressure_gradient(1.3e-4, m, n, q)
    np.testing.assert_allclose(
        pipe.solve(rheology.PowerLaw(m, n), 1.3e-4, pressure_gradient=G).flow_rate, q, rtol=1e-13
    )
    # Δp closed form vs 200-node GL of −G(z) over the cone (smooth integrand: rtol 1e-12)
    nodes, weights = np.polynomial.legendre.leggauss(200)
    zz = 0.5 * L * (nodes + 1)
    local = printing.wall_variation_pressure_gradient(
        printing.straight_cone_wall(zz, r_in, theta0)[0], m, n, q
    )
    np.testing.assert_allclose(
        printing.straight_cone_pressure_drop(L, r_in, theta0, m, n, q),
        -0.5 * L * np.sum(weights * local),
        rtol=1e-12,
    )
    # θ0 = 0 is the cylinder; a tiny angle tends to it continuously (relative change O(L tanθ0/R_in) = 7e-9)
    cylinder = -L * pipe.solve(rheology.PowerLaw(m, n), r_in, flow_rate=q).pressure_gradient
    np.testing.assert_allclose(
        printing.straight_cone_pressure_drop(L, r_in, 0.0, m, n, q), cylinder, rtol=1e-13
    )
    np.testing.assert_allclose(
        printing.straight_cone_pressure_drop(L, r_in, 1e-9, m, n, q), cylinder, rtol=1e-7
    )


def test_raptis_flux_and_strain_rate():
    q = 1e-9
    nodes, weights = np.polynomial.legendre.leggauss(64)
    for theta0 in np.deg2rad([3.0, 15.0, 45.0, 80.0]):
        for rho in (1e-4, 3e-3):
            # ∫ u_ρ dA over the spherical cap ρ = const, dA = 2π ρ² sin θ dθ (a polynomial in cos θ times
            # sin θ: 64-node GL is exact to roundoff, rtol 1e-13) — fails with the printed (1 + 2 cos θ)
            theta = 0.5 * theta0 * (nodes + 1)
            u = printing.newtonian_cone_velocity(rho, theta, theta0, q)
            flux = 0.5 * theta0 * np.sum(weights * u * 2 * np.pi * rho**2 * np.sin(theta))
            np.testing.assert_allclose(flux, q, rtol=1e-13)
    # (3.12) vs sqrt(2 S:S) of the Cartesian velocity field v = u_ρ ρ̂, differentiated by autodiff (an oracle
    # independent of the spherical-coordinate algebra (3.9)-(3.11)); also div v = 0 (incompressible)
    theta0 = np.deg2rad(20.0)

    def velocity(x):
        rho = jnp.linalg.norm(x)
        theta = jnp.arccos(x[2] / rho)
        return printing.newtonian_cone_velocity(rho, theta, theta0, q) * x / rho

    points = np.array([[1e-4, 2e-4, 1e-3], [0.0, 1e-4, 2e-3], [3e-5, -2e-5, 5e-4]])
    gradients = np.asarray(jax.jit(jax.vmap(jax.jacfwd(velocity)))(jnp.asarray(points)))
    for x, grad in zip(points, gradients, strict=True):
        strain = 0.5 * (grad + grad.T)
        rho, theta = np.linalg.norm(x), np.arccos(x[2] / np.linalg.norm(x))
        scale = float(printing.newtonian_cone_strain_rate(rho, theta, theta0, q))
        # double-precision autodiff vs closed form: rtol 1e-12; div relative to the strain scale 1e-12
        np.testing.assert_allclose(np.sqrt(2 * np.sum(strain**2)), scale, rtol=1e-12)
        assert abs(np.trace(grad)) < 1e-12 * scale


def test_raptis_vs_wall_variation_small_angle():
    # thesis Fig 3.2a: for n = 1 the wall-variation u_z agrees with the exact cone; the difference is the
    # small-angle error O(θ0²) (θ0 = 2.85°: θ0² = 2.5e-3), so 3 θ0² relative to the centre velocity is allowed
    q, r_in, theta0 = 1e-9, 2e-4, np.deg2rad(2.85)
    apex = r_in / np.tan(theta0)
    z = 1e-3
    radius = r_in - z * np.tan(theta0)
    r = np.linspace(0.0, 0.95, 8) * radius
    u_z, u_r = printing.straight_cone_velocity(z, r, r_in, theta0, 1.0, q)
    h = apex - z
    rho, theta = np.hypot(h, r), np.arctan2(r, h)
    speed = printing.newtonian_cone_velocity(rho, theta, theta0, q)  # directed towards the apex
    np.testing.assert_allclose(u_z, speed * np.cos(theta), rtol=0, atol=3 * theta0**2 * float(u_z[0]))
    np.testing.assert_allclose(u_r, -speed * np.sin(theta), rtol=0, atol=3 * theta0**2 * float(abs(u_z[0])))


# =========================================================================================== cell load


def test_cell_force_and_strain():
    # (S-82) F = 4π R_c² (−G r/2), (S-83) ε = σ/E; direct arithmetic, rtol 1e-15
    solution = pipe.solve(rheology.Cross(10.0, 0.05, 0.6), 5e-5, pressure_gradient=-5e7)
    r = np.array([0.0, 1e-5, 5e-5])
    np.testing.assert_allclose(
        printing.cell_force(solution, r, 6e-6), 4 * np.pi * 36e-12 * 2.5e7 * r, rtol=1e-15
    )
    np.testing.assert_allclose(printing.cell_strain(solution, r, 1e3), 2.5e7 * r / 1e3, rtol=1e-15)


# ================================================================================= jit, vmap and grad


def _central_difference(f, x, relative_step=1e-5):
    x = np.asarray(x, dtype=float)
    columns = []
    for i in range(x.size):
        h = relative_step * max(abs(x[i]), 1e-3)
        e = np.zeros_like(x)
        e[i] = h
        columns.append((np.asarray(f(x + e)) - np.asarray(f(x - e))) / (2 * h))
    return np.stack(columns, axis=-1)


def _assert_gradients(actual, expected, rtol=1e-6):
    """Row-wise comparison; entries far below a row's largest derivative are compared absolutely."""
    actual, expected = np.atleast_2d(actual), np.atleast_2d(expected)
    assert np.all(np.isfinite(actual))
    scale = np.max(np.abs(expected), axis=-1, keepdims=True)
    assert np.all(np.abs(actual - expected) <= rtol * np.abs(expected) + 1e-9 * scale), (actual, expected)


@pytest.mark.slow
def test_grad_wrt_ink_parameters():
    # jax.grad through pipe.solve vs central differences in the Cross parameters (η0, K, α): the sharp
    # survival of a pressure-driven solve (the flux fraction Q(r)/Q, which is also what the Gaussian survival
    # integrates; its closed-form weights are checked in test_grad_closed_forms) and the exit stress of a
    # flow-rate-driven solve (implicit differentiation of the flow-rate solve). FD error: truncation
    # ~h²·f'''/6 ~ 1e-10 and roundoff ~1e-16/1e-5 relative; the solves are converged to machine precision,
    # so rtol 1e-6 is safe.
    A = 5e-5

    def survival(theta):
        ink = rheology.Cross(theta[0], theta[1], theta[2])
        return printing.survival_sharp(pipe.solve(ink, A, pressure_gradient=-5e7), 600.0)

    def elongation(theta):
        ink = rheology.Cross(theta[0], theta[1], theta[2])
        return printing.exit_elongational_stress(pipe.solve(ink, A, flow_rate=PUB3_FLOW_RATE))

    theta = np.array([10.0, 0.05, 0.6])
    for f in (survival, elongation):
        grad = np.asarray(jax.jit(jax.grad(f))(jnp.asarray(theta)))
        _assert_gradients(grad, _central_difference(jax.jit(f), theta))


def test_grad_closed_forms():
    # d/d(σ_max, σ_crit, ν, n) of (3.28) and (3.26), d/d(σ_max, n) of (5.18) vs central differences
    # (rtol 1e-6 as above)
    @jax.jit
    def closed(p):
        return jnp.stack(
            [
                printing.survival_gaussian_power_law(p[0], p[1], p[2], p[3]),
                printing.survival_sharp_power_law(p[0], p[1], p[3]),
                printing.exit_elongational_stress_power_law(p[0], p[3]),
            ]
        )

    jacobian = jax.jit(jax.jacrev(closed))
    p = np.array([700.0, 400.0, 100.0, 0.4])
    _assert_gradients(jacobian(jnp.asarray(p)), _central_difference(closed, p))
    # gradients stay finite on the plateau σ_max <= σ_crit and at σ_max = 0 (safe divisions)
    for q in ([300.0, 400.0, 100.0, 0.4], [0.0, 400.0, 100.0, 0.4]):
        assert np.all(np.isfinite(np.asarray(jacobian(jnp.asarray(q)))))


@pytest.mark.slow
def test_jit_and_vmap_over_stresses(pub3_solutions):
    # closed forms: vmap and broadcasting are the same arithmetic (rtol 1e-14)
    critical = jnp.linspace(0.0, 3000.0, 7)
    spread = jnp.linspace(10.0, 300.0, 7)
    vmapped = jax.jit(jax.vmap(printing.survival_gaussian_power_law, in_axes=(None, 0, 0, None)))
    broadcast = printing.survival_gaussian_power_law(1000.0, critical, spread, 0.3)
    np.testing.assert_allclose(vmapped(1000.0, critical, spread, 0.3), broadcast, rtol=1e-14)
    sharp = jax.jit(jax.vmap(printing.survival_sharp_power_law, in_axes=(0, None, None)))
    np.testing.assert_allclose(
        sharp(jnp.asarray(SHARP_MAX_STRESS), 400.0, 0.5),
        printing.survival_sharp_power_law(SHARP_MAX_STRESS, 400.0, 0.5),
        rtol=1e-14,
    )
    # generic functions vmapped over solutions: see also test_survival_sharp_vs_mpmath_reference
    times = jax.jit(jax.vmap(printing.residence_time, in_axes=(0, None, None)))(pub3_solutions, 0.0, 0.01)
    np.testing.assert_allclose(times, 0.01 / pub3_solutions.u_max, rtol=1e-13)


# ============================================================================================== errors


def test_bad_inputs():
    solution = pipe.solve(rheology.Newtonian(1.0), 1e-4, pressure_gradient=-1e6)
    cases = [
        (lambda: printing.survival_sharp_power_law(-1.0, 400.0, 0.5), "max_stress"),
        (lambda: printing.survival_sharp_power_law(500.0, -400.0, 0.5), "critical_stress"),
        (lambda: printing.survival_sharp_power_law(500.0, 400.0, 0.0), "'n'"),
        (lambda: printing.survival_sharp_power_law(500.0, np.nan, 0.5), "critical_stress"),
        (lambda: printing.survival_gaussian_power_law(500.0, 400.0, 0.0, 0.5), "spread"),
        (lambda: printing.survival_gaussian_power_law(500.0, 400.0, -5.0, 0.5), "spread"),
        (lambda: printing.survival_gaussian_power_law(500.0, 400.0, 10.0, -0.5), "'n'"),
        (lambda: printing.survival_gaussian_power_law(500.0, 400.0, 10.0, 0.5, renormalize=1), "renormalize"),
        (lambda: printing.survival_gaussian_power_law(500.0, 400.0, 10.0, 0.5, order=1), "order"),
        (lambda: printing.survival_gaussian(solution, 400.0, np.nan), "spread"),
        (lambda: printing.survival_sharp(solution, -1.0), "critical_stress"),
        (lambda: printing.survival_sharp("not a solution", 1.0), "solution"),
        (lambda: printing.residence_time(solution, 0.5e-4, 0.0), "length"),
        (lambda: printing.residence_time(solution, 2e-4, 1.0), "'r'"),
        (lambda: printing.exit_stress_ratio_power_law(0.0), "'n'"),
        (lambda: printing.exit_elongation_rate_power_law(100.0, -1.0, 0.5), "'m'"),
        (lambda: printing.flux_fraction_power_law(1.2, 0.5), "relative_radius"),
        (lambda: printing.wall_variation_velocity(2e-4, 1e-4, -0.05, 0.5, 1e-9), "'r'"),
        (lambda: printing.wall_variation_velocity(0.5e-4, 1e-4, -0.05, 0.0, 1e-9), "'n'"),
        (lambda: printing.straight_cone_wall(1.0, 1e-4, 0.1), "'z'"),
        (lambda: printing.straight_cone_wall(0.0, 1e-4, 2.0), "half_angle"),
        (lambda: printing.straight_cone_pressure_drop(1.0, 1e-4, 0.1, 1.0, 0.5, 1e-9), "apex"),
        (lambda: printing.newtonian_cone_velocity(1e-3, 0.2, 0.1, 1e-9), "polar_angle"),
        (lambda: printing.newtonian_cone_strain_rate(-1e-3, 0.05, 0.1, 1e-9), "radial_distance"),
        (lambda: printing.cell_force(solution, 0.0, 0.0), "cell_radius"),
        (lambda: printing.cell_strain(solution, 0.0, -1.0), "youngs_modulus"),
    ]
    for call, needle in cases:
        with pytest.raises(ValueError, match=needle):
            call()
    # the message names value and valid range
    with pytest.raises(ValueError, match=r"'spread' = -5\.0 is outside the valid range \(0, inf"):
        printing.survival_gaussian_power_law(500.0, 400.0, -5.0, 0.5)
