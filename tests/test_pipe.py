"""Pipe flow against independent oracles: closed forms (pipe.md §3, thesis (3.2)–(3.17)), an mpmath reference
at 40 digits (tests/oracles, computed by integrating over the stress with an inversion at every node — a
different formulation and code from jaxprint's), published tables (pub3 Table I) and finite differences."""

import json
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

from jaxprint import pipe
from jaxprint import rheology as R

REFERENCE = json.loads((pathlib.Path(__file__).parent / "oracles" / "pipe_reference.json").read_text())[
    "cases"
]
FIELDS = (
    "flow_rate",
    "u_max",
    "u_avg",
    "wall_shear_rate",
    "wall_shear_stress",
    "mean_shear_rate",
    "mean_viscosity",
)


def _ink(model):
    params = {k: float(v) for k, v in model.items() if k != "type"}
    if model["type"] == "Cross":
        return R.Cross(eta0=params["eta0"], K=params["K"], alpha=params["alpha"], eta_inf=params["eta_inf"])
    return R.CarreauYasuda(**params)


def _solve_reference(case, **options):
    ink = _ink(case["model"])
    radius = float(case["radius"])
    if case.get("driven_by") == "flow_rate":
        return pipe.solve(ink, radius, flow_rate=float(case["flow_rate"]), **options)
    return pipe.solve(ink, radius, pressure_gradient=float(case["pressure_gradient"]), **options)


# ============================================================================ exact method vs the mpmath oracle


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(REFERENCE))
def test_exact_against_mpmath_reference(name):
    case = REFERENCE[name]
    sol = _solve_reference(case)
    assert bool(sol.converged)
    # 1e-12 relative: the accuracy target; the method reaches ~1e-15 (docs/benchmarks.md). The
    # reference itself is good to 1e-37 (two independent mpmath routes agree).
    fields = ("pressure_gradient",) + FIELDS
    for field in fields:
        if field in case:
            assert float(getattr(sol, field)) == pytest.approx(float(case[field]), abs=0, rel=1e-12), field
    if "profile" in case:
        prof = case["profile"]
        r = np.array([float(x) for x in prof["r_over_A"]]) * float(case["radius"])
        r[-1] = float(case["radius"])
        for field, method in (
            ("velocity", sol.velocity),
            ("shear_rate", sol.shear_rate),
            ("viscosity", sol.viscosity),
            ("partial_flow_rate", sol.partial_flow_rate),
        ):
            expected = np.array([float(x) for x in prof[field]])
            got = np.asarray(method(r))
            scale = np.max(np.abs(expected))
            # pointwise rel 1e-12, absolute floor 1e-13 of the profile's scale for values that vanish (u(A) = 0)
            np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-13 * scale, err_msg=field)


def test_fig2_closed_forms():
    """pub1 (S-79)/(S-81) and the derived closed forms of pipe.md §3 (simplified CY, Fig 2 case)."""
    eta0, K, A, G = 100.0, 1.0, 1e-4, -1.95e6
    ink = R.CarreauYasuda(eta0=eta0, eta_inf=0.0, K=K, a1=1.0, a2=1.0)
    sol = pipe.solve(ink, A, pressure_gradient=G)
    beta = -G / 2
    tau_w, a, c = beta * A, eta0 / K, eta0 / (K * beta)
    q = (
        np.pi
        * A**3
        / tau_w**3
        / K
        * (-(tau_w**3 / 3 + a * tau_w**2 / 2 + a**2 * tau_w) - a**3 * np.log1p(-tau_w / a))
    )
    mean_rate = 2 / (A**2 * K) * (-(A**2 / 2 + c * A) - c**2 * np.log1p(-A / c))
    r = np.array([0.0, 0.25, 0.5, 0.75, 0.9, 0.99]) * A
    u = (r - A) / K + (2 * eta0 / (G * K**2)) * np.log((2 * eta0 / G + K * A) / (2 * eta0 / G + K * r))
    r_safe = np.where(r > 0, r, 1.0)
    rate = np.where(r > 0, -1 / (2 * eta0 / (G * r_safe) + K), 0.0)
    # rel 1e-12 (issue target). The closed forms have cancellations of ~1e2 near the limit stress, so they are
    # themselves good to ~1e-14.
    assert float(sol.flow_rate) == pytest.approx(q, abs=0, rel=1e-12)
    assert float(sol.mean_shear_rate) == pytest.approx(mean_rate, abs=0, rel=1e-12)
    assert float(sol.wall_shear_rate) == pytest.approx(39.0, abs=0, rel=1e-12)
    assert float(sol.mean_viscosity) == pytest.approx(eta0 + K * G * A / 3, abs=0, rel=1e-12)  # = 35
    np.testing.assert_allclose(sol.velocity(r), u, rtol=1e-12)
    np.testing.assert_allclose(sol.shear_rate(r), rate, rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(sol.viscosity(r), eta0 + K * G * r / 2, rtol=1e-12)  # η(r) linear in r
    # spec table values (11 digits printed)
    assert float(sol.u_max) == pytest.approx(2.7834661068e-4, abs=0, rel=1e-10)
    assert float(sol.mean_shear_rate) == pytest.approx(4.7096740652, abs=0, rel=1e-10)


@pytest.mark.parametrize("n", [1.0, 0.6, 0.4, 0.2, 0.05])
def test_power_law_closed_forms(n):
    """Thesis (3.14)–(3.17), typed independently; also the piecewise method reproduces them (pipe.md §4.7)."""
    m, A, G = 2.0, 1e-4, -1e7
    ink = R.PowerLaw(m=m, n=n)
    b = (-G / (2 * m)) ** (1 / n)
    u_max = b * n / (n + 1) * A ** (1 + 1 / n)
    q = (-G * A / (2 * m)) ** (1 / n) * np.pi * A**3 * n / (3 * n + 1)
    r = np.linspace(0, A, 7)
    u = u_max * (1 - (r / A) ** (1 + 1 / n))
    sol = pipe.solve(ink, A, pressure_gradient=G)
    assert float(sol.u_max) == pytest.approx(u_max, abs=0, rel=1e-13)
    assert float(sol.flow_rate) == pytest.approx(q, abs=0, rel=1e-13)
    assert float(sol.u_avg) == pytest.approx(u_max * (n + 1) / (3 * n + 1), abs=0, rel=1e-13)  # (3.16)
    np.testing.assert_allclose(sol.velocity(r), u, rtol=1e-13, atol=1e-14 * u_max)
    # corrected (3.18) inverts (3.17)
    back = pipe.solve(ink, A, flow_rate=q)
    assert float(back.pressure_gradient) == pytest.approx(G, abs=0, rel=1e-13)
    if n >= 0.2:
        # piecewise: the wall interval is a power law identical to the ink; only the Newtonian core below
        # Γ̇_first = 1e-6 1/s differs, at radii ~1e-12 m: rel 1e-12
        pw = pipe.solve(
            ink, A, pressure_gradient=G, method="piecewise", intervals=20, shear_rate_range=(1e-6, 1e12)
        )
        assert float(pw.u_max) == pytest.approx(u_max, abs=0, rel=1e-12)
        assert float(pw.flow_rate) == pytest.approx(q, abs=0, rel=1e-12)


def test_power_law_spec_values():
    sol = pipe.solve(R.PowerLaw(m=2.0, n=0.4), 1e-4, pressure_gradient=-1e7)
    assert float(sol.u_max) == pytest.approx(28.2346, abs=0, rel=5e-6)  # printed to 6 digits
    assert float(sol.flow_rate) == pytest.approx(5.64465e-7, abs=0, rel=5e-6)
    assert float(sol.wall_shear_rate) == pytest.approx(9.88212e5, abs=0, rel=5e-6)


def test_newtonian_poiseuille():
    eta, A, G = 0.7, 3e-4, -2e4
    sol = pipe.solve(R.Newtonian(eta=eta), A, pressure_gradient=G)
    assert float(sol.u_max) == pytest.approx(-G * A**2 / (4 * eta), abs=0, rel=1e-14)  # (3.3)
    assert float(sol.flow_rate) == pytest.approx(-np.pi * G * A**4 / (8 * eta), abs=0, rel=1e-14)
    assert float(sol.mean_viscosity) == pytest.approx(eta, abs=0, rel=1e-14)
    r = np.linspace(0, A, 5)
    np.testing.assert_allclose(sol.shear_rate(r), -G * r / (2 * eta), rtol=1e-14)
    np.testing.assert_allclose(
        sol.partial_flow_rate(r) / sol.flow_rate, 2 * (r / A) ** 2 - (r / A) ** 4, rtol=1e-14
    )


def test_exact_generic_path_matches_newtonian_limit():
    """A Cross ink with α = 0 is Newtonian with η = (η0 + η∞)/2 but goes through the generic quadrature."""
    sol = pipe.solve(R.Cross(eta0=10.0, K=0.05, alpha=0.0), 50e-6, pressure_gradient=-8e7)
    assert float(sol.flow_rate) == pytest.approx(np.pi * 8e7 * (50e-6) ** 4 / (8 * 5.0), abs=0, rel=1e-13)
    assert float(sol.mean_viscosity) == pytest.approx(5.0, abs=0, rel=1e-13)


def test_tabulated_ink_exact_method():
    """Tabulated power-law data (m = 2, n = 0.4 on 1e-8…1e12 1/s): inside the data the ink is exactly the power
    law, below 1e-8 1/s Newtonian. Oracle: closed forms of that composite fluid."""
    m, n, rate_c, A, G = 2.0, 0.4, 1e-8, 1e-4, -1e7
    rate = np.logspace(-8, 12, 21)
    ink = R.Tabulated(rate, m * rate ** (n - 1))
    sol = pipe.solve(ink, A, pressure_gradient=G)
    ref = pipe.solve(R.PowerLaw(m=m, n=n), A, pressure_gradient=G)
    # the Newtonian core (r < r_c ≈ 1e-18 m here) changes Q, u_max, γ̄ by ~(r_c/A)^(2…4): rel 1e-12
    for field in ("flow_rate", "u_max", "wall_shear_rate", "mean_shear_rate"):
        assert float(getattr(sol, field)) == pytest.approx(float(getattr(ref, field)), abs=0, rel=1e-12), (
            field
        )
    # the mean viscosity weights the core as r^(2−1/n) = r^-0.5, so it needs the composite closed form:
    beta = -G / 2
    eta_c = m * rate_c ** (n - 1)
    r_c = m * rate_c**n / beta
    c = (beta / m) ** (1 / n)  # γ̇ = c r^(1/n) outside the core
    p = 3 - 1 / n
    mean_eta = 2 / A**2 * (eta_c * r_c**2 / 2 + beta / c * (A**p - r_c**p) / p)
    assert float(sol.mean_viscosity) == pytest.approx(mean_eta, abs=0, rel=1e-12)


# ============================================================================ piecewise method (thesis algorithm)


def test_piecewise_fig2_table():
    """pipe.md §3: piecewise results for the Fig 2 case at P = 1000 and 100 (range 1e-6…1e6)."""
    ink = R.CarreauYasuda(eta0=100.0, eta_inf=0.0, K=1.0, a1=1.0, a2=1.0)
    for p, k, u_max, q, rate_w in (
        (1000, 633, 2.78361e-4, 6.54080e-12, 39.0035),
        (100, 64, 2.79795e-4, 6.57677e-12, 39.2855),
    ):
        sol = pipe.solve(ink, 1e-4, pressure_gradient=-1.95e6, method="piecewise", intervals=p)
        assert int(sol.table.wall_interval) == k
        assert float(sol.u_max) == pytest.approx(u_max, abs=0, rel=5e-6)  # 6 printed digits
        assert float(sol.flow_rate) == pytest.approx(q, abs=0, rel=5e-6)
        assert float(sol.wall_shear_rate) == pytest.approx(rate_w, abs=0, rel=5e-6)


def test_piecewise_tutorial_table():
    """pipe.md §4.7 tutorial (S-3.2): P = 100 and 1000 results, and the flow-rate input."""
    ink = R.CarreauYasuda(eta0=1e2, eta_inf=1e-3, K=1e-3, a1=0.3, a2=0.9)
    sol = pipe.solve(ink, 1e-4, pressure_gradient=-1e7, method="piecewise", intervals=100)
    assert int(sol.table.wall_interval) == 59
    expected = dict(
        flow_rate=7.290744e-12,
        u_max=4.455844e-4,
        u_avg=2.320716e-4,
        wall_shear_rate=9.752229,
        mean_shear_rate=6.10017,
        mean_viscosity=56.470,
    )
    for field, value in expected.items():
        assert float(getattr(sol, field)) == pytest.approx(value, abs=0, rel=1e-5), (
            field
        )  # 5–7 printed digits
    sol = pipe.solve(ink, 1e-4, pressure_gradient=-1e7, method="piecewise", intervals=1000)
    assert int(sol.table.wall_interval) == 583
    assert float(sol.flow_rate) == pytest.approx(7.288697e-12, abs=0, rel=1e-6)
    assert float(sol.u_max) == pytest.approx(4.454610e-4, abs=0, rel=1e-6)
    sol = pipe.solve(ink, 1e-4, flow_rate=1e-9, method="piecewise", intervals=100)
    assert float(sol.pressure_gradient) == pytest.approx(-3.1471e8, abs=0, rel=2e-4)  # printed "≈ −3.1471e8"


def test_piecewise_chitosan():
    """pipe.md §4.2: k = 765 at P = 1000 and the published-precision values."""
    ink = R.CarreauYasuda(eta0=5807.0, eta_inf=0.0, K=5.33, a1=1.35, a2=0.87)
    sol = pipe.solve(ink, 1e-4, pressure_gradient=-7e7, method="piecewise", intervals=1000)
    assert int(sol.table.wall_interval) == 765
    for field, value in dict(
        flow_rate=4.367827e-10,
        u_avg=1.390323e-2,
        u_max=1.711385e-2,
        wall_shear_rate=1486.21,
        mean_shear_rate=306.813,
        mean_viscosity=494.47,
        wall_shear_stress=3500.0,
    ).items():
        # the spec's values come from this algorithm at P = 1000 (piecewise error ~1e-5 vs the exact solution,
        # e.g. mean viscosity 494.47 vs exact 494.4855): 2e-5 relative
        assert float(getattr(sol, field)) == pytest.approx(value, abs=0, rel=2e-5), field


PUB3_TABLE_I = {  # α: −G [Pa/m], σ_max [kPa], σ_avg [kPa], u_max [mm/s], Ṡ_max [1/s], Ṡ_avg [1/s], as printed
    0.00: ("8.00e7", "2.00", "1.33", "10.0", "400", "267"),
    0.15: ("6.37e7", "1.59", "1.06", "9.77", "410", "265"),
    0.30: ("4.87e7", "1.22", "0.81", "9.45", "426", "262"),
    0.45: ("3.58e7", "0.89", "0.60", "9.03", "454", "257"),
    0.60: ("2.54e7", "0.63", "0.42", "8.47", "502", "251"),
    0.75: ("1.74e7", "0.44", "0.29", "7.77", "604", "242"),
}


def _half_unit_in_last_place(text):
    """0.5 × the value of the last printed digit of ``text`` ("6.37e7" → 5e4, "0.81" → 5e-3, "400" → 0.5)."""
    mantissa, _, exponent = text.partition("e")
    decimals = len(mantissa.partition(".")[2])
    return 0.5 * 10.0 ** (int(exponent or 0) - decimals)


@pytest.mark.parametrize("method", ["piecewise", "exact"])
def test_pub3_table_I(method):
    """pub3 Table I (the strongest published oracle): flow-rate driven, Cross-3 η0 = 10 Pa s, K = 0.05 s,
    A = 50 µm, ū = 5 mm/s; every entry must round to the printed digits."""
    radius = 50e-6
    q = np.pi * radius**2 * 5e-3
    for alpha, row in PUB3_TABLE_I.items():
        sol = pipe.solve(
            R.Cross(eta0=10.0, K=0.05, alpha=alpha), radius, flow_rate=q, method=method, intervals=1000
        )
        got = (
            -float(sol.pressure_gradient),
            float(sol.wall_shear_stress) / 1e3,
            float(sol.mean_shear_stress) / 1e3,
            float(sol.u_max) * 1e3,
            float(sol.wall_shear_rate),
            float(sol.mean_shear_rate),
        )
        assert int(sol.iterations) <= 8  # Newton from the apparent-viscosity guess (incl. 2 polishing steps)
        for value, printed in zip(got, row, strict=True):
            # the printed value is the rounding of the true one: |value − printed| <= half a unit in the last
            # place (+1e-9 relative for values that sit exactly on a rounding boundary, e.g. σ_avg = 1.3333)
            assert abs(value - float(printed)) <= _half_unit_in_last_place(printed) * (1 + 1e-9), (
                alpha,
                value,
                printed,
            )


def test_capillary_table_piecewise():
    """pipe.md §4.5 predicted Q(p) (P = 150 on 1e-6…1e8 as the paper's fit), capillary parameters."""
    ink = R.Cross(eta0=6.8, K=1 / 27.9, alpha=0.78)
    expected = {20: 4.2916e-10, 60: 4.1291e-9, 100: 2.32599e-8, 160: 1.64761e-7, 200: 4.41898e-7}
    for kpa, q in expected.items():
        sol = pipe.solve(
            ink,
            275.5e-6,
            pressure_drop=kpa * 1e3,
            length=28e-3,
            method="piecewise",
            intervals=150,
            shear_rate_range=(1e-6, 1e8),
        )
        assert float(sol.flow_rate) == pytest.approx(q, abs=0, rel=5e-5), kpa  # 5–6 printed digits
        # and the piecewise error against the exact solution is <= 1e-3 as the spec states
        exact = pipe.solve(ink, 275.5e-6, pressure_drop=kpa * 1e3, length=28e-3)
        assert abs(float(sol.flow_rate) / float(exact.flow_rate) - 1) < 1e-3


@pytest.mark.slow
def test_piecewise_second_order_convergence():
    """pipe.md §6: the piecewise error is ∝ P^-2 (slope −2 ± 0.2 in log–log)."""
    for ink, radius, g in (
        (R.CarreauYasuda(100.0, 0.0, 1.0, 1.0, 1.0), 1e-4, -1.95e6),
        (R.Cross(eta0=10.0, K=0.05, alpha=0.75), 50e-6, -1.74e7),
    ):
        exact = pipe.solve(ink, radius, pressure_gradient=g)
        ps = np.array([96, 192, 384, 768])
        errors = [
            abs(
                float(
                    pipe.solve(
                        ink, radius, pressure_gradient=g, method="piecewise", intervals=int(p)
                    ).flow_rate
                )
                / float(exact.flow_rate)
                - 1
            )
            for p in ps
        ]
        slope = np.polyfit(np.log(ps), np.log(errors), 1)[0]
        assert -2.2 < slope < -1.8, slope


@pytest.mark.slow
def test_piecewise_profiles_consistent():
    """Profiles of the piecewise solution: u(0) = u_max, u(A) = 0, −du/dr = γ̇ (central differences),
    Q(A) = Q, η = σ/γ̇."""
    ink = R.Cross(eta0=10.0, K=0.05, alpha=0.75)
    sol = pipe.solve(ink, 50e-6, pressure_gradient=-1.74e7, method="piecewise", intervals=300)
    assert float(sol.velocity(0.0)) == pytest.approx(float(sol.u_max), abs=0, rel=1e-14)
    assert float(sol.velocity(50e-6)) == 0.0  # no-slip exactly
    assert float(sol.partial_flow_rate(50e-6)) == pytest.approx(float(sol.flow_rate), abs=0, rel=1e-13)
    r = np.linspace(5e-6, 45e-6, 9)
    h = 1e-10
    dudr = (np.asarray(sol.velocity(r + h)) - np.asarray(sol.velocity(r - h))) / (2 * h)
    np.testing.assert_allclose(-dudr, sol.shear_rate(r), rtol=1e-5)  # FD error ~ (h/r)² and roundoff
    np.testing.assert_allclose(sol.viscosity(r) * sol.shear_rate(r), sol.shear_stress(r), rtol=1e-13)


@pytest.mark.slow
def test_exact_profiles_consistent():
    ink = R.CarreauYasuda(eta0=5807.0, eta_inf=0.0, K=5.33, a1=1.35, a2=0.87)
    sol = pipe.solve(ink, 1e-4, pressure_gradient=-7e7)
    r = np.linspace(1e-5, 9e-5, 9)
    h = 1e-10
    dudr = (np.asarray(sol.velocity(r + h)) - np.asarray(sol.velocity(r - h))) / (2 * h)
    np.testing.assert_allclose(-dudr, sol.shear_rate(r), rtol=1e-5)
    grad = jax.vmap(jax.grad(lambda x: sol.velocity(x)))(jnp.asarray(r))
    np.testing.assert_allclose(-grad, sol.shear_rate(r), rtol=1e-12)  # autodiff of u(r) is exact
    assert float(sol.partial_flow_rate(1e-4)) == pytest.approx(float(sol.flow_rate), abs=0, rel=1e-13)


# ============================================================================ flow-rate input, jit, vmap, grad


def test_flow_rate_solve_precision_and_iterations():
    ink = R.CarreauYasuda(eta0=1e2, eta_inf=1e-3, K=1e-3, a1=0.3, a2=0.9)
    case = REFERENCE["tutorial_cy_flowrate"]
    sol = pipe.solve(ink, 1e-4, flow_rate=1e-9)
    assert float(sol.pressure_gradient) == pytest.approx(float(case["pressure_gradient"]), abs=0, rel=1e-12)
    assert int(sol.iterations) <= 10  # "a handful": Newton from the apparent-viscosity guess
    for q in (1e-20, 1e-15, 1e-9, 1e-3):
        s = pipe.solve(ink, 1e-4, flow_rate=q)
        back = pipe.solve(ink, 1e-4, pressure_gradient=s.pressure_gradient)
        assert float(back.flow_rate) == pytest.approx(q, abs=0, rel=1e-13)


CROSS = R.Cross(eta0=6.8, K=1 / 27.9, alpha=0.78, eta_inf=1e-3)
CY = R.CarreauYasuda(eta0=5807.0, eta_inf=1e-3, K=5.33, a1=1.35, a2=0.87)


@pytest.mark.slow
@pytest.mark.parametrize("method", ["exact", "piecewise"])
@pytest.mark.parametrize("ink", [CROSS, CY], ids=["cross", "cy"])
def test_gradients_pressure_driven(method, ink):
    """d(ln Q, ln u_max, ln γ̇_w)/d(every ink parameter, radius, G) vs central finite differences."""

    def f(ink_, radius, g):
        s = pipe.solve(ink_, radius, pressure_gradient=g, method=method, intervals=200)
        return jnp.log(jnp.stack([s.flow_rate, s.u_max, s.wall_shear_rate, s.mean_viscosity]))

    # eps 1e-7 on the O(1e-4 … 1e7) arguments: check_grads scales eps by... no — it is absolute, so pass
    # log-scaled wrappers instead to keep the FD step relative.
    def g(log_params, log_radius, log_beta):
        ink_ = jax.tree_util.tree_map(lambda p, lp: jnp.exp(lp) if p > 0 else p, ink, log_params)
        return f(ink_, jnp.exp(log_radius), -2 * jnp.exp(log_beta))

    log_params = jax.tree_util.tree_map(lambda p: jnp.log(p) if p > 0 else p, ink)
    # FD step 1e-6 in log-space: truncation ~1e-12, roundoff ~1e-10 relative; check_grads tolerance 1e-5
    check_grads(g, (log_params, jnp.log(2e-4), jnp.log(3e6)), order=1, modes=("fwd", "rev"), eps=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("method", ["exact", "piecewise"])
def test_gradients_flow_rate_driven(method):
    ink = CROSS

    def g(log_params, log_radius, log_q):
        ink_ = jax.tree_util.tree_map(jnp.exp, log_params)
        s = pipe.solve(ink_, jnp.exp(log_radius), flow_rate=jnp.exp(log_q), method=method, intervals=200)
        return jnp.log(jnp.stack([-s.pressure_gradient, s.u_max, s.wall_shear_rate]))

    log_params = jax.tree_util.tree_map(jnp.log, ink)
    check_grads(g, (log_params, jnp.log(2e-4), jnp.log(1e-9)), order=1, modes=("fwd", "rev"), eps=1e-6)


@pytest.mark.slow
def test_jit_and_vmap_match_python():
    ink = CY
    gs = -jnp.logspace(5, 8, 7)
    looped = np.array([float(pipe.solve(ink, 1e-4, pressure_gradient=g).flow_rate) for g in gs])
    batched = jax.jit(jax.vmap(lambda g: pipe.solve(ink, 1e-4, pressure_gradient=g).flow_rate))(gs)
    np.testing.assert_allclose(batched, looped, rtol=1e-14)
    # batch of ink parameters, flow-rate driven
    alphas = jnp.array([0.0, 0.3, 0.6, 0.75])
    q = np.pi * (50e-6) ** 2 * 5e-3
    gvals = jax.vmap(
        lambda a: pipe.solve(R.Cross(eta0=10.0, K=0.05, alpha=a), 50e-6, flow_rate=q).pressure_gradient
    )(alphas)
    np.testing.assert_allclose(
        -np.asarray(gvals), [8e7, 4.86744558982e7, 2.53765448003e7, 1.74049352531e7], rtol=1e-11
    )


# ============================================================================ hard cases


@pytest.mark.slow
def test_hard_cases_finite_and_monotone():
    """Extreme shear thinning, η0/η∞ = 1e9, G over 13 decades, radii 1 µm…10 mm: finite values and gradients,
    Q(G) strictly increasing."""
    inks = [
        R.PowerLaw(m=2.0, n=0.05),
        R.Cross(eta0=1e3, K=1.0, alpha=0.95, eta_inf=1e-6),
        R.CarreauYasuda(eta0=10.0, eta_inf=0.0, K=0.1, a1=2.0, a2=0.95),
    ]
    gs = -jnp.logspace(-3, 10, 27)
    radii = jnp.array([1e-6, 1e-4, 1e-2])
    grid_g, grid_r = (x.ravel() for x in jnp.meshgrid(gs, radii, indexing="ij"))
    for ink in inks:
        for method in ("exact", "piecewise"):

            def log_q(g, radius, method=method, ink=ink):
                return jnp.log(pipe.solve(ink, radius, pressure_gradient=g, method=method).flow_rate)

            value_and_grad = jax.jit(jax.vmap(jax.value_and_grad(log_q, argnums=(0, 1))))
            lq, dg, dr = (np.asarray(x) for x in jax.tree_util.tree_leaves(value_and_grad(grid_g, grid_r)))
            lq = lq.reshape(27, 3)
            assert np.all(np.isfinite(lq)), (ink, method)
            assert np.all(np.diff(lq, axis=0) > 0), (ink, method)  # Q(G) strictly increasing in |G|
            assert np.all(np.isfinite(dg)) and np.all(np.isfinite(dr)), (ink, method)
            assert np.all(dg < 0) and np.all(dr > 0), (ink, method)  # d ln Q/dG < 0 (G < 0), d ln Q/dA > 0


def test_piecewise_wall_outside_range_is_flagged():
    ink = R.Cross(eta0=10.0, K=0.05, alpha=0.75)
    with pytest.warns(UserWarning, match="outside the piecewise interpolation range"):
        low = pipe.solve(ink, 50e-6, pressure_gradient=-1e-3, method="piecewise")
    with pytest.warns(UserWarning, match="outside the piecewise interpolation range"):
        high = pipe.solve(ink, 50e-6, pressure_gradient=-1e12, method="piecewise")
    assert bool(low.beyond_range) and bool(high.beyond_range)
    assert int(low.table.wall_interval) == 0 and int(high.table.wall_interval) == 101
    # k = 0: Newtonian Poiseuille with η̃(Γ̇_first) (pipe.md §2.9)
    eta = float(ink.viscosity(1e-6))
    assert float(low.flow_rate) == pytest.approx(np.pi * 1e-3 * (50e-6) ** 4 / (8 * eta), abs=0, rel=1e-13)
    assert np.isfinite(float(high.flow_rate))
    ok = pipe.solve(ink, 50e-6, pressure_gradient=-1.74e7, method="piecewise")
    assert not bool(ok.beyond_range)


def test_tabulated_extrapolation_is_flagged():
    rate = np.logspace(-2, 3, 11)
    ink = R.Tabulated(rate, np.asarray(R.Cross(eta0=6.8, K=1 / 27.9, alpha=0.78).viscosity(rate)))
    with pytest.warns(UserWarning, match="measured range"):
        sol = pipe.solve(ink, 275.5e-6, pressure_drop=1e5, length=28e-3)  # γ̇_w ≈ 2400 1/s > 1000 1/s
    assert bool(sol.beyond_range)
    assert not bool(pipe.solve(ink, 275.5e-6, pressure_drop=2e4, length=28e-3).beyond_range)


def test_near_zero_flow_rate():
    for ink in (CROSS, CY):
        sol = pipe.solve(ink, 1e-4, flow_rate=1e-25)
        eta0 = float(ink.eta0)
        # Newtonian plateau: Q = πβA⁴/(4η0)
        assert float(-sol.pressure_gradient) == pytest.approx(
            8 * eta0 * 1e-25 / (np.pi * 1e-16), abs=0, rel=1e-9
        )


# ============================================================================ bad input


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(radius=0.0, pressure_gradient=-1e6), "'radius' = 0"),
        (dict(radius=-1e-4, pressure_gradient=-1e6), "'radius' = -0.0001"),
        (dict(radius=float("nan"), pressure_gradient=-1e6), "'radius' = nan"),
        (
            dict(radius=1e-4, pressure_gradient=1e6),
            r"'pressure_gradient' = 1000000.0 is outside the valid range \(-inf, 0\)",
        ),
        (dict(radius=1e-4, pressure_gradient=float("inf")), "'pressure_gradient' = inf"),
        (dict(radius=1e-4, pressure_drop=1e5, length=0.0), "'length' = 0"),
        (dict(radius=1e-4, pressure_drop=-1e5, length=1e-2), "'pressure_drop' = -1"),
        (dict(radius=1e-4, pressure_drop=1e5), "together"),
        (dict(radius=1e-4, flow_rate=0.0), "'flow_rate' = 0"),
        (dict(radius=1e-4, flow_rate=-1e-9), "'flow_rate' = -1e-09"),
        (dict(radius=1e-4), "exactly one drive"),
        (dict(radius=1e-4, flow_rate=1e-9, pressure_gradient=-1e6), "exactly one drive"),
        (dict(radius=1e-4, flow_rate=1e-9, method="spectral"), "unknown method 'spectral'"),
        (dict(radius=1e-4, flow_rate=1e-9, method="piecewise", intervals=0), "'intervals'"),
        (dict(radius=1e-4, flow_rate=1e-9, shear_rate_range=(1.0, 0.1)), "shear_rate_range"),
    ],
)
def test_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        pipe.solve(CROSS, **kwargs)


def test_stress_limit_reported():
    """Simplified CY: no steady flow once σ_w >= η0/K (pipe.md §2.9); an error, or a status under vmap."""
    ink = R.CarreauYasuda(eta0=100.0, eta_inf=0.0, K=1.0, a1=1.0, a2=1.0)
    with pytest.raises(ValueError, match="stress limit 100 Pa"):
        pipe.solve(ink, 1e-4, pressure_gradient=-2.1e6)
    gs = jnp.array([-1.0e6, -2.1e6])
    ok = jax.vmap(lambda g: pipe.solve(ink, 1e-4, pressure_gradient=g, throw=False).converged)(gs)
    assert list(np.asarray(ok)) == [True, False]
    with pytest.raises(Exception, match="stress limit"):
        jax.jit(lambda g: pipe.solve(ink, 1e-4, pressure_gradient=g).flow_rate)(-2.1e6).block_until_ready()


def test_profile_radius_checked():
    sol = pipe.solve(CROSS, 1e-4, pressure_gradient=-1e6)
    with pytest.raises(ValueError, match="radial position"):
        sol.velocity(2e-4)
