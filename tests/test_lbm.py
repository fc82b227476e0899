"""Lattice Boltzmann core: lattice identities, collision operators against the literal M⁻¹SM form, Guo
forcing invariants, the non-equilibrium strain rate against the Chapman–Enskog closed form, the implicit
generalized Newtonian relaxation against a bracketing root finder, boundaries (mass and momentum
conservation), units, geometry helpers, input errors, and jit/vmap/grad.

Fast unit tests on tiny grids; the flow validations are in test_lbm_validation.py.
"""

import functools
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize

from jaxprint import lbm
from jaxprint import rheology as R
from jaxprint._lbm.collision import (
    _solve_bracketed,
    _solve_closed_form,
    collide_direction,
    collide_reference,
    guo_source,
    mrt_correction_classes,
    mrt_corrections,
    mrt_direction_corrections,
    mrt_even_rows,
    odd_rate,
    raw_moments,
    solve_relaxation_time,
)
from jaxprint._lbm.lattice import D2Q9, D3Q19, equilibrium

LATTICES = [D3Q19, D2Q9]
RNG = np.random.default_rng(20240611)


# ============================================================================================ lattice


@pytest.mark.parametrize("lat", LATTICES, ids=lambda lat: lat.name)
def test_lattice_isotropy_and_tables(lat):
    c, w = lat.c.astype(float), lat.w
    d = lat.dim
    eye = np.eye(d)
    # exact rational identities; 1e-15 is float64 round-off of sums of 19 terms
    assert w.sum() == pytest.approx(1.0, abs=1e-15)
    assert np.allclose(np.einsum("i,ia->a", w, c), 0.0, atol=1e-15)
    assert np.allclose(np.einsum("i,ia,ib->ab", w, c, c), lbm.CS2 * eye, atol=1e-15)
    assert np.allclose(np.einsum("i,ia,ib,ic->abc", w, c, c, c), 0.0, atol=1e-15)
    fourth = np.einsum("i,ia,ib,ic,id->abcd", w, c, c, c, c)
    iso = lbm.CS2**2 * (
        np.einsum("ab,cd->abcd", eye, eye)
        + np.einsum("ac,bd->abcd", eye, eye)
        + np.einsum("ad,bc->abcd", eye, eye)
    )
    assert np.allclose(fourth, iso, atol=1e-15)
    assert np.all(lat.c[lat.opposite] == -lat.c)
    m = lat.moment_matrix
    gram = m @ m.T
    assert np.allclose(gram, np.diag(np.diag(gram)))  # orthogonal rows (d'Humières 2002 / Lallemand–Luo 2000)
    assert np.linalg.matrix_rank(m) == lat.q
    # every row has a definite parity, so even rows span the symmetric part g+ used by TRT
    for k in range(lat.q):
        row_opp = m[k, lat.opposite]
        assert np.allclose(row_opp, m[k]) or np.allclose(row_opp, -m[k])


@pytest.mark.parametrize("lat", LATTICES, ids=lambda lat: lat.name)
def test_equilibrium_moments(lat):
    shape = (3,) * lat.dim
    rho = 1.0 + 0.1 * RNG.random(shape)
    u = 0.05 * RNG.normal(size=(lat.dim,) + shape)
    feq = np.asarray(jax.jit(lambda r, v: equilibrium(r, v, lat))(rho, u))
    c = lat.c.astype(float)
    # Σ f = ρ, Σ c f = ρu, Σ cc f = ρ(c_s² I + uu): exact for the second-order equilibrium (Krüger eq. 3.55)
    assert np.allclose(feq.sum(0), rho, rtol=1e-14)
    assert np.allclose(np.einsum("ia,i...->a...", c, feq), rho * u, atol=1e-15)
    second = np.einsum("ia,ib,i...->ab...", c, c, feq)
    expected = rho * (lbm.CS2 * np.eye(lat.dim)[:, :, None, None] if lat.dim == 2 else 0)
    if lat.dim == 3:
        expected = rho * lbm.CS2 * np.eye(3)[:, :, None, None, None]
    expected = expected + rho * np.einsum("a...,b...->ab...", u, u)
    assert np.allclose(second, expected, atol=1e-15)
    # the public helper infers the lattice from u
    assert np.allclose(np.asarray(jax.jit(lbm.equilibrium)(rho, u)), feq)


# ============================================================================================ collision


def _random_state(lat, shape=(4, 3, 2)):
    shape = shape[: lat.dim]
    rho = 1.0 + 0.05 * RNG.normal(size=shape)
    u = 0.04 * RNG.normal(size=(lat.dim,) + shape)
    f = np.asarray(jax.jit(lambda r, v: equilibrium(r, v, lat))(rho, u))
    f = f * (1.0 + 0.05 * RNG.normal(size=f.shape))
    force = 1e-3 * RNG.normal(size=(lat.dim,) + shape)
    tau = 0.51 + RNG.random(shape)
    return jnp.asarray(f), jnp.asarray(force), jnp.asarray(tau)


def _fast_collision(lat, kind, f, force, rates, per_class=True):
    """The library's collision (``lbm.collide``): MRT corrections summed per direction class by a small dot
    (``per_class``) or, the direct form, Σ_k M_ki a_k in each direction."""
    fs = [f[i] for i in range(lat.q)]
    rows = mrt_even_rows(lat) if kind == "mrt" else ()
    rho, j, _, raw = raw_moments(lat, f, second=False, rows=rows)
    force_l = None if force is None else [force[a] for a in range(lat.dim)]
    u = [(j[a] + (0 if force is None else 0.5 * force[a])) / rho for a in range(lat.dim)]
    usq = sum(ua * ua for ua in u)
    uf = None if force is None else sum(u[a] * force[a] for a in range(lat.dim))
    corr = mrt_corrections(lat, raw, rho, u, usq, force_l, uf, rates) if kind == "mrt" else None
    if corr is not None and per_class:
        corr = mrt_direction_corrections(lat, corr, rho.shape)
    return jnp.stack(
        [collide_direction(lat, kind, i, fs, rho, u, usq, force_l, uf, rates, corr) for i in range(lat.q)]
    )


def _reference_collision(lat, kind, f, force, rates, matmul=True):
    fs = [f[i] for i in range(lat.q)]
    rho = sum(fs)
    j = [sum(float(lat.c[i, a]) * fs[i] for i in range(lat.q)) for a in range(lat.dim)]
    u = [(j[a] + (0 if force is None else 0.5 * force[a])) / rho for a in range(lat.dim)]
    feq = equilibrium(rho, jnp.stack(u), lat)
    source = None
    gs = [fs[i] - feq[i] for i in range(lat.q)]
    if force is not None:
        source = guo_source(lat, u, [force[a] for a in range(lat.dim)])
        gs = [g + 0.5 * s for g, s in zip(gs, source, strict=True)]
    return jnp.stack(collide_reference(lat, kind, fs, gs, rates, source, mrt_matmul=matmul))


KINDS = ("bgk", "trt", "mrt")


@functools.lru_cache(maxsize=2)
def _collision_cases(lat):
    """Every collision variant on one random state, in one compiled function per lattice."""
    f, force, tau = _random_state(lat)

    @jax.jit
    def cases(f, force, tau):
        omega = 1.0 / tau
        rates = {"omega": omega, "odd": odd_rate(tau, 0.25), "bulk": 1.19, "even_ghost": 1.4}
        out = {}
        for kind in KINDS:
            for forced in (False, True):
                fr = force if forced else None
                out[f"{kind}/{forced}/fast"] = _fast_collision(lat, kind, f, fr, rates)
                # the reference builds Ω = M⁻¹ diag(s) M g literally (dense Q×Q products) from the full g
                out[f"{kind}/{forced}/reference"] = _reference_collision(lat, kind, f, fr, rates)
                if kind == "mrt":
                    out[f"mrt/{forced}/direct"] = _fast_collision(lat, "mrt", f, fr, rates, per_class=False)
        # MRT with every even rate = ω⁺ and odd rate = ω⁻ is TRT; TRT with Λ = (τ − ½)² (ω⁻ = ω⁺) is BGK
        same = {"omega": omega, "odd": odd_rate(tau, (tau - 0.5) ** 2), "bulk": omega, "even_ghost": omega}
        trt_like = {"omega": omega, "odd": odd_rate(tau, 0.25), "bulk": omega, "even_ghost": omega}
        for kind in KINDS:
            out[f"hierarchy/{kind}"] = _fast_collision(lat, kind, f, force, same)
        out["trt_like/mrt"] = _fast_collision(lat, "mrt", f, force, trt_like)
        out["trt_like/trt"] = _fast_collision(lat, "trt", f, force, trt_like)
        out["odd_equal"] = same["odd"] - omega
        return out

    return f, force, {k: np.asarray(v) for k, v in cases(f, force, tau).items()}


@pytest.mark.slow
@pytest.mark.parametrize("lat", LATTICES, ids=lambda lat: lat.name)
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("forced", [False, True])
def test_fast_collision_matches_literal_moment_form(lat, kind, forced):
    _, _, out = _collision_cases(lat)
    # float64 round-off of ~100 operations on O(0.1) values
    np.testing.assert_allclose(out[f"{kind}/{forced}/fast"], out[f"{kind}/{forced}/reference"], atol=1e-14)
    if kind == "mrt":  # the per-direction form of the corrections, too
        np.testing.assert_allclose(out[f"mrt/{forced}/direct"], out[f"mrt/{forced}/reference"], atol=1e-14)


@pytest.mark.parametrize("lat", LATTICES, ids=lambda lat: lat.name)
def test_mrt_correction_classes_partition_the_even_rows(lat):
    which, table = mrt_correction_classes(lat.name)
    # D3Q19: rest, 3 faces, 3 edge planes; D2Q9: rest, axes, diagonals (the even non-shear rows depend only
    # on c_x², c_y², c_z²)
    assert len(table) == {"D3Q19": 7, "D2Q9": 3}[lat.name]
    rows = mrt_even_rows(lat)
    for i in range(lat.q):
        assert np.array_equal(lat.moment_matrix[list(rows), i], np.asarray(table[which[i]]))


@pytest.mark.slow
@pytest.mark.parametrize("lat", LATTICES, ids=lambda lat: lat.name)
def test_collision_operator_hierarchy(lat):
    _, _, out = _collision_cases(lat)
    np.testing.assert_allclose(out["odd_equal"], 0.0, atol=1e-14)
    np.testing.assert_allclose(out["hierarchy/trt"], out["hierarchy/bgk"], atol=1e-15)
    np.testing.assert_allclose(out["hierarchy/mrt"], out["hierarchy/bgk"], atol=1e-15)
    np.testing.assert_allclose(out["trt_like/mrt"], out["trt_like/trt"], atol=1e-15)


@pytest.mark.parametrize("lat", LATTICES, ids=lambda lat: lat.name)
@pytest.mark.parametrize("kind", KINDS)
def test_collision_conserves_mass_and_adds_the_force(lat, kind):
    f, force, out = _collision_cases(lat)
    post = out[f"{kind}/True/fast"]
    c = lat.c.astype(float)
    # exact: Σ (f* − f) = 0, Σ c (f* − f) = F (Guo forcing with u = (j + F/2)/ρ)
    np.testing.assert_allclose(post.sum(0) - np.asarray(f).sum(0), 0.0, atol=1e-15)
    dj = np.einsum("ia,i...->a...", c, post - np.asarray(f))
    np.testing.assert_allclose(dj, np.asarray(force), atol=1e-15)
    unforced = out[f"{kind}/False/fast"]
    np.testing.assert_allclose(np.einsum("ia,i...->a...", c, unforced - np.asarray(f)), 0.0, atol=1e-15)


@pytest.mark.slow
def test_uniform_force_accelerates_a_periodic_box_exactly():
    """Momentum after n steps is ρ0 V n F and the Guo velocity of a uniform fluid is (n + ½)F/ρ (exact; the
    collision-level identity behind it is tested for every operator above)."""
    cfg = lbm.LBMConfig((3, 4, 2), collision="trt", body_force=True, dtype="float64")
    force = np.array([1e-5, -2e-5, 3e-5])
    params = lbm.LBMParams(relaxation_time=0.7, body_force=force)
    f, info = lbm.run(cfg, lbm.initial_state(cfg), params, 7)
    rho, u = lbm.macroscopic(f, force)
    np.testing.assert_allclose(np.asarray(rho), 1.0, atol=1e-14)
    np.testing.assert_allclose(
        np.asarray(u), (7.5 * force)[:, None, None, None] * np.ones((3, 3, 4, 2)), rtol=1e-11
    )
    # diagnostics describe the states entering the steps: the last one had u = 6.5 F
    assert float(info.max_speed) == pytest.approx(6.5 * np.linalg.norm(force), abs=0, rel=1e-9)


# ============================================================================================ strain rate


@pytest.mark.parametrize("lat", LATTICES, ids=lambda lat: lat.name)
def test_strain_rate_recovers_the_chapman_enskog_tensor(lat):
    """f = f^eq + f^(1) with the Chapman–Enskog f^(1)_i = −(w_i ρ τ/c_s²)(c_i c_i − c_s² I):S gives back S."""
    d = lat.dim
    shape = (2,) * d
    rho = 1.0 + 0.02 * RNG.normal(size=shape)
    u = 0.03 * RNG.normal(size=(d,) + shape)
    a = 1e-3 * RNG.normal(size=(d, d) + shape)
    s = 0.5 * (a + np.swapaxes(a, 0, 1))
    tau = 0.6 + RNG.random(shape)
    c = lat.c.astype(float)
    qtens = np.einsum("ia,ib->iab", c, c) - lbm.CS2 * np.eye(d)
    f1 = (
        -(lat.w[:, None] * np.ones(1)).reshape((lat.q,) + (1,) * d)
        * (rho * tau / lbm.CS2)
        * np.einsum("iab,ab...->i...", qtens, s)
    )
    f = np.asarray(jax.jit(lambda r, v: equilibrium(r, v, lat))(rho, u)) + f1
    got = np.asarray(jax.jit(lbm.strain_rate)(jnp.asarray(f), tau))
    # Σ c c f^(1) = −2ρτc_s² S exactly, so S is recovered up to round-off
    np.testing.assert_allclose(got, s, atol=1e-15)
    dev = s - np.trace(s)[None, None] / d * np.eye(d).reshape((d, d) + (1,) * d)
    gamma = np.sqrt(2.0 * np.einsum("ab...,ab...->...", dev, dev))
    np.testing.assert_allclose(np.asarray(jax.jit(lbm.shear_rate)(jnp.asarray(f), tau)), gamma, rtol=1e-12)


# ============================================================================================ GN relaxation

INKS = {
    "cross": R.Cross(eta0=0.3, K=200.0, alpha=0.8),
    "cross_strong": R.Cross(eta0=1.0, K=2000.0, alpha=0.95),
    "carreau_yasuda": R.CarreauYasuda(eta0=0.5, eta_inf=1e-3, K=300.0, a1=2.0, a2=0.9),
    "power_law": R.PowerLaw(m=0.01, n=0.4),
}


_solve = jax.jit(solve_relaxation_time, static_argnums=(5,))


def _brent_shear_rate(ink, p, rho, tau_max):
    """Independent root of γ̇/2 + σ(γ̇)/(ρc_s²) = P by bracketing (SciPy brentq on a linear scale)."""

    def g(x):
        return x / 2 + float(ink.stress(x)) / (rho * lbm.CS2) - p

    hi = 2 * p
    lo = p / tau_max
    if g(lo) >= 0:
        return lo
    return scipy.optimize.brentq(g, lo, hi, xtol=1e-300, rtol=1e-15, maxiter=500)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(INKS))
def test_implicit_shear_rate_matches_a_bracketing_root(name):
    ink = INKS[name]
    p = np.geomspace(1e-9, 2e-1, 25)
    rho = np.full_like(p, 1.02)
    tau_max = 1e3
    rate, tau, tau_free = _solve(ink, jnp.asarray(p), jnp.asarray(rho), 0.5, tau_max, 6)
    expected = np.array([_brent_shear_rate(ink, pi, 1.02, tau_max) for pi in p])
    tau_expected = np.minimum(0.5 + np.asarray(ink.viscosity(expected)) / (1.02 * lbm.CS2), tau_max)
    # 6 safeguarded Newton steps (float64): quadratic convergence to round-off for the inks with a finite
    # zero-shear viscosity (measured ≤ 5e-16); the power law's bracket reaches up to τ_max = 1e3, so it is
    # still at 1e-8 (measured 9e-9). The bracketing root finder is good to 1e-15.
    rtol = 3e-8 if name == "power_law" else 1e-13
    np.testing.assert_allclose(np.asarray(rate), expected, rtol=rtol)
    np.testing.assert_allclose(np.asarray(tau), tau_expected, rtol=rtol)


def test_default_newton_steps_are_accurate_in_float32():
    ink = INKS["cross_strong"]
    p = np.geomspace(1e-7, 1e-1, 40)
    rho = np.ones_like(p)
    expected = np.array([_brent_shear_rate(ink, pi, 1.0, lbm.DEFAULT_RELAXATION_TIME_MAX) for pi in p])
    ink32 = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), ink)
    rate, tau, _ = _solve(
        ink32,
        jnp.asarray(p, jnp.float32),
        jnp.asarray(rho, jnp.float32),
        0.5,
        lbm.DEFAULT_RELAXATION_TIME_MAX,
        4,
    )
    # float32 machine epsilon 6e-8; the default 4 Newton steps reach 7e-12 on this strongly thinning ink (η
    # from η0 down to 3e-3 η0) in float64, so float32 round-off (a few ulp) is all that remains
    np.testing.assert_allclose(np.asarray(rate), expected, rtol=1e-6)


#: Cross and Carreau–Yasuda inks for the solver comparison (one pytree of stacked parameters per model):
#: moderate to extreme thinning (α = 0.95, 0.999, 1 with η∞ = 0, α = 1 with η0/η∞ = 3e4 as in the stability
#: test), α = 0 (Newtonian limit), CY with a2 = 1, a small a1, and a2 > 1 (η∞ > 0: the flow curve is not
#: concave, so the safeguards of the closed-form Newton are exercised)
_SWEEP_INKS = {
    "cross": R.Cross(
        eta0=np.array([0.3, 1.0, 1.0, 2.0, 2.8, 0.5]),
        K=np.array([200.0, 2000.0, 1e3, 1e3, 1e4, 10.0]),
        alpha=np.array([0.8, 0.95, 0.999, 1.0, 1.0, 0.0]),
        eta_inf=np.array([0.0, 0.0, 0.0, 0.0, 2.8 / 3e4, 0.01]),
    ),
    "carreau_yasuda": R.CarreauYasuda(
        eta0=np.array([0.5, 5.0, 0.5, 1.0]),
        eta_inf=np.array([1e-3, 0.0, 0.0, 0.05]),
        K=np.array([300.0, 3000.0, 300.0, 100.0]),
        a1=np.array([2.0, 2.0, 0.5, 2.0]),
        a2=np.array([0.9, 1.0, 0.9, 1.2]),
    ),
}
#: (τ_min, τ_max): the default floor with the default ceiling, and no floor with a low ceiling (clipped above)
_SWEEP_BOUNDS = (np.array([0.52, 0.5]), np.array([10.0, 3.0]))


@functools.lru_cache(maxsize=16)
def _sweep(name, solver, dtype, iterations):
    """τ of every ink × bound pair on a log-spaced stress sweep P = 1e-9 … 0.3 (ρ ≈ 1 ± 0.02)."""
    ink = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), _SWEEP_INKS[name])
    p = jnp.asarray(np.geomspace(1e-9, 0.3, 60), dtype)
    rho = jnp.asarray(1.0 + 0.02 * np.sin(np.arange(60.0)), dtype)
    fn = {"closed": _solve_closed_form, "bracketed": _solve_bracketed}[solver]

    def one(ink, tmin, tmax):
        return fn(ink, p, rho, tmin.astype(dtype), tmax.astype(dtype), iterations)

    over_bounds = jax.vmap(one, in_axes=(None, 0, 0))
    out = jax.jit(jax.vmap(over_bounds, in_axes=(0, None, None)))(ink, *map(jnp.asarray, _SWEEP_BOUNDS))
    return tuple(np.asarray(x, dtype=float) for x in out)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(_SWEEP_INKS))
def test_closed_form_relaxation_time_equals_the_bracketed_solver(name):
    # Cross / Carreau–Yasuda use Newton from the upper end of the bracket with the derivative in closed form
    # (_solve_closed_form); the bracketed solver (forward-mode derivative, from the lower end) is the previous
    # algorithm, still used for the other inks. Converged (8 steps, float64) they agree to round-off (measured
    # ≤ 7e-16) over the whole sweep, including the clipped nodes at the floor and the ceiling.
    rate, tau, tau_free = _sweep(name, "closed", "float64", 8)
    rate_b, tau_b, tau_free_b = _sweep(name, "bracketed", "float64", 8)
    tmin, tmax = (b[None, :, None] for b in _SWEEP_BOUNDS)
    assert np.any(tau == tmin) and np.any(tau == tmax) and np.any((tau > tmin) & (tau < tmax))
    np.testing.assert_allclose(tau, tau_b, rtol=2e-15)
    np.testing.assert_allclose(tau_free, tau_free_b, rtol=2e-15)
    np.testing.assert_allclose(rate, rate_b, rtol=2e-15)
    # the default 4 steps in float32 (the lattice Boltzmann default) against the converged float64 root:
    # within 4 float32 ulps (5e-7) for every Cross ink, 2e-6 for the strongest Carreau–Yasuda thinning
    # (a2 = 1, η0/η down to 1e-3; measured 1.8e-6), and never worse than the bracketed solver's own 4 steps
    # (which are off by up to 1e-6 on the α = 1 Cross inks and 6e-3 on that Carreau–Yasuda ink)
    error = np.abs(_sweep(name, "closed", "float32", 4)[1] / tau - 1).max(axis=(1, 2))
    error_bracketed = np.abs(_sweep(name, "bracketed", "float32", 4)[1] / tau - 1).max(axis=(1, 2))
    assert np.all(error <= (5e-7 if name == "cross" else 2e-6)), error
    assert np.all(error <= np.maximum(error_bracketed, 5e-7)), (error, error_bracketed)


@pytest.mark.slow
def test_relaxation_time_floor_is_the_exact_clipped_solution():
    ink = R.Cross(eta0=0.2, K=1e4, alpha=0.99)
    p = jnp.asarray([1e-8, 1e-3, 1e-1])
    rate, tau, tau_free = _solve(ink, p, jnp.ones(3), 0.52, 10.0, 6)
    tau, tau_free, rate = map(np.asarray, (tau, tau_free, rate))
    assert tau_free[-1] < 0.52 and tau[-1] == 0.52  # clipped at the floor
    assert rate[-1] == pytest.approx(1e-1 / 0.52, abs=0, rel=1e-14)  # γ̇ clip(τ) = P holds exactly
    # the clipped relation γ̇·max(τ(γ̇), τ_min) = P has this root: check the residual at the answer
    residual = rate[-1] * max(0.5 + float(ink.viscosity(rate[-1])) / lbm.CS2, 0.52) - 1e-1
    assert abs(residual) < 1e-15
    assert tau[0] == pytest.approx(0.5 + float(ink.viscosity(rate[0])) / lbm.CS2, abs=0, rel=1e-13)
    # zero stress gives the zero-shear relaxation time, with a finite gradient
    rate0, tau0, _ = _solve(ink, jnp.zeros(1), jnp.ones(1), 0.52, 10.0, 4)
    assert float(rate0[0]) == 0.0 and float(tau0[0]) == pytest.approx(0.5 + 0.2 / lbm.CS2)
    grad = jax.grad(lambda x: solve_relaxation_time(ink, x, jnp.ones(1), 0.52, 10.0, 4)[1].sum())(
        jnp.zeros(1)
    )
    assert np.all(np.isfinite(np.asarray(grad)))


# ============================================================================================ steps, boundaries


def _closed_box_geometry():
    """A closed 3-D box mixing every wall kind except inlets/outlets: walls, a free-slip cylinder, corners."""
    labels = np.full((9, 9, 6), lbm.WALL, np.int8)
    x = np.arange(9) - 4.0
    disc = x[:, None] ** 2 + x[None, :] ** 2 < 3.6**2
    labels[:, :, 1:3] = np.where(disc[:, :, None], lbm.FLUID, lbm.WALL)
    labels[:, :, 3:5] = np.where(disc[:, :, None], lbm.FLUID, lbm.FREE_SLIP)
    return lbm.Geometry(labels)


@pytest.mark.slow
def test_walls_and_free_slip_conserve_mass_exactly():
    geo = _closed_box_geometry()
    cfg = lbm.LBMConfig(geo, collision="bgk", dtype="float64")
    f0 = lbm.initial_state(cfg)
    noise = 1.0 + 0.1 * RNG.random(f0.shape)
    f0 = jnp.where(jnp.asarray(geo.fluid), f0 * noise, f0)
    f, _ = lbm.run(cfg, f0, lbm.LBMParams(relaxation_time=0.6), 50)
    fluid = geo.fluid
    m0 = float(np.asarray(f0)[:, fluid].sum())
    m1 = float(np.asarray(f)[:, fluid].sum())
    # every outgoing population is claimed by exactly one incoming link: exact up to round-off
    assert m1 == pytest.approx(m0, abs=0, rel=1e-13)


@pytest.mark.slow
def test_free_slip_pipe_conserves_axial_momentum():
    geo = lbm.pipe(4.5, length=3, wall=lbm.FREE_SLIP)
    cfg = lbm.LBMConfig(geo, collision="trt", dtype="float64")
    u0 = np.zeros((3,) + geo.shape)
    u0[2] = 0.02 * geo.fluid
    u0[0] = 0.01 * geo.fluid * RNG.normal(size=geo.shape)
    f, _ = lbm.run(cfg, lbm.initial_state(cfg, velocity=u0), lbm.LBMParams(relaxation_time=0.8), 60)
    rho, u = lbm.macroscopic(f)
    fl = geo.fluid
    pz0 = float(np.sum(0.02 * fl))
    pz = float(np.sum(np.asarray(rho * u[2])[fl]))
    # the specular rule never transfers momentum along the axis; a no-slip pipe would lose most of it
    assert pz == pytest.approx(pz0, abs=0, rel=1e-11)
    assert np.all(np.isfinite(np.asarray(f)))


def test_moving_wall_bounce_back_sets_the_wall_velocity():
    """Couette cell, steady state: half-way moving-wall bounce-back gives the exact linear profile with BGK."""
    geo = lbm.couette(6, dim=2)
    cfg = lbm.LBMConfig(geo, lattice="D2Q9", collision="bgk", dtype="float64")
    params = lbm.LBMParams(relaxation_time=1.0, boundary_velocity=[[-0.01, 0.0], [0.01, 0.0]])
    f, _ = lbm.run(cfg, lbm.initial_state(cfg), params, 1500)
    _, u = lbm.macroscopic(f)
    y = np.arange(1, 7) - 3.5  # walls half-way at y = ±3
    np.testing.assert_allclose(np.asarray(u[0, 0, 1:7]), 0.01 * y / 3.0, atol=1e-12)


@pytest.mark.slow
def test_velocity_inlet_and_pressure_outlet_fix_flux_and_density():
    geo = lbm.contraction(6, 4, 4, 6, axis=0)
    cfg = lbm.LBMConfig(geo, collision="trt", dtype="float64")
    velocity = np.array([0.01, 0.0, 0.0])
    params = lbm.LBMParams(relaxation_time=0.9, boundary_velocity=[velocity], outlet_density=1.0)
    f, info = lbm.run(cfg, lbm.initial_state(cfg), params, 1500)
    rho, u = lbm.macroscopic(f)
    rho, j = np.asarray(rho), np.asarray(rho * u[0])
    fl = geo.fluid
    # steady state: the net flux through the inlet plane is the momentum term of the velocity
    # bounce-back, Σ over the inlet links of 2 w_i ρ(x) c_i·U/c_s² (exact for the link rule)
    injected = 0.0
    lat = lbm.D3Q19
    for i in range(1, lat.q):
        upstream = np.roll(geo.labels, tuple(lat.c[i]), axis=(0, 1, 2))
        links = fl & (upstream == lbm.VELOCITY)
        injected += float(np.sum(2 * lat.w[i] * rho[links] * (lat.c[i] @ velocity) / lbm.CS2))
    flux_in, flux_out = float(np.sum(j[1][fl[1]])), float(np.sum(j[-2][fl[-2]]))
    # (the node momentum Σ ρu differs from the plane flux by the collision change of the populations that
    # leave through the plane, ~2e-6 relative here)
    assert flux_in == pytest.approx(injected, abs=0, rel=2e-5)
    assert flux_out == pytest.approx(flux_in, abs=0, rel=2e-5)  # mass conservation along the contraction
    # the anti-bounce-back outlet holds the density at the half-way plane at ρ_out, up to the O(u²) dynamic
    # pressure (u ≈ 0.015 here: 3u²/2 ≈ 3e-4); extrapolate the last two layers to the plane
    rho_last, rho_before = (float(np.mean(rho[k][fl[k]])) for k in (-2, -3))
    assert rho_last - rho_before < -1e-3  # a real pressure gradient drives the flow
    assert 1.5 * rho_last - 0.5 * rho_before == pytest.approx(1.0, abs=5e-4)
    assert float(info.min_relaxation_time) == pytest.approx(0.9)


# ============================================================================================ API


@pytest.mark.slow
def test_structural_errors_raise_before_tracing():
    cfg = lbm.LBMConfig(lbm.duct(4), body_force=True)
    f = lbm.initial_state(cfg)
    with pytest.raises(ValueError, match="body_force"):
        lbm.run(cfg, f, lbm.LBMParams(), 2)
    with pytest.raises(ValueError, match="shape"):
        lbm.run(cfg, f[:, :3], lbm.LBMParams(body_force=[0, 0, 1e-6]), 2)
    with pytest.raises(ValueError, match="dtype"):
        lbm.run(cfg, f.astype(jnp.float64), lbm.LBMParams(body_force=[0, 0, 1e-6]), 2)
    with pytest.raises(ValueError, match="ink"):
        lbm.make_step(lbm.LBMConfig((2, 2, 2), newtonian=False))(
            lbm.initial_state(lbm.LBMConfig((2, 2, 2))), lbm.LBMParams()
        )
    with pytest.raises(ValueError, match="boundary_velocity"):
        cfg2 = lbm.LBMConfig(lbm.couette(4))
        lbm.run(cfg2, lbm.initial_state(cfg2), lbm.LBMParams(), 1)
    with pytest.raises(ValueError, match="collision"):
        lbm.LBMConfig((2, 2, 2), collision="lbgk")
    with pytest.raises(ValueError, match="D2Q9"):
        lbm.LBMConfig((2, 2, 2), lattice="D2Q9")
    with pytest.raises(ValueError, match="curved_walls"):
        lbm.LBMConfig(lbm.duct(4), curved_walls=True)
    with pytest.raises(ValueError, match="num_steps"):
        lbm.run(lbm.LBMConfig((2, 2, 2)), lbm.initial_state(lbm.LBMConfig((2, 2, 2))), lbm.LBMParams(), 0)
    with pytest.raises(ValueError, match="radius"):
        lbm.pipe(0.5)
    with pytest.raises(ValueError, match="slit_width"):
        lbm.contraction(4, 6, 2, 2)


def test_geometry_helpers():
    p = lbm.pipe(5.0, length=2)
    assert p.shape == (12, 12, 2) and p.axis == 2
    area = int(p.fluid[:, :, 0].sum())
    assert abs(area - np.pi * 25) < 2 * np.pi * 5  # staircase disc: area within one perimeter band
    d = lbm.duct(4, 6, 3, axis=0)
    assert d.shape == (3, 6, 8) and int(d.fluid.sum()) == 3 * 24
    n = lbm.nozzle_exit(3.0, 4, 5)
    assert n.shape == (8, 8, 11) and n.boundary_names == ("inlet",)
    assert np.all(n.labels[:, :, 1:5][~n.fluid[:, :, 1:5]] == lbm.WALL)
    assert np.all(n.labels[:, :, 5:10][~n.fluid[:, :, 5:10]] == lbm.FREE_SLIP)
    assert n.has(lbm.PRESSURE) and n.velocity_boundaries == 1
    assert lbm.nozzle_exit(3.0, 4, 5, outlet="velocity").boundary_names == ("inlet", "outlet")
    c = lbm.contraction(8, 4, 3, 3)
    assert int(c.fluid[:, :, 1].sum()) == 8 * 4 and int(c.fluid[:, :, 5].sum()) == 16
    assert lbm.pipe(5.0, length=2) == p and hash(lbm.pipe(5.0, length=2)) == hash(p)
    assert lbm.pipe(5.0, length=3) != p
    q = p.surface.link_fraction(np.array([[5.5, 10.0, 0.0]]), np.array([0, 1, 0]))
    assert q[0] == pytest.approx(0.5)  # node at distance 4.5 from the centre, wall at 5


def test_initial_state_and_observables():
    geo = lbm.pipe(3.0)
    cfg = lbm.LBMConfig(geo, newtonian=False, dtype="float64")
    u = np.zeros((3,) + geo.shape)
    u[2] = 0.01 * geo.fluid
    f = lbm.initial_state(cfg, density=1.01, velocity=u)
    rho, vel = lbm.macroscopic(f)
    fl = geo.fluid
    np.testing.assert_allclose(np.asarray(rho)[fl], 1.01, rtol=1e-14)
    np.testing.assert_allclose(np.asarray(vel)[:, fl], u[:, fl], atol=1e-15)
    np.testing.assert_allclose(np.asarray(rho)[~fl], 1.0)
    ink = R.Cross(eta0=0.1, K=10.0, alpha=0.5)
    obs = lbm.observables(cfg, f, lbm.LBMParams(ink=ink))
    # equilibrium: no strain, so τ = ½ + η0/(ρc_s²)
    np.testing.assert_allclose(np.asarray(obs.shear_rate)[fl], 0.0, atol=1e-15)
    np.testing.assert_allclose(np.asarray(obs.relaxation_time)[fl], 0.5 + 0.1 / (1.01 * lbm.CS2), rtol=1e-13)
    np.testing.assert_allclose(np.asarray(obs.viscosity)[fl], 0.1, rtol=1e-13)
    assert lbm.initial_state(lbm.LBMConfig((2, 2, 2))).dtype == jnp.float32


def _central_difference(fun, x, h):
    return (fun(x + h) - fun(x - h)) / (2 * h)


@pytest.mark.slow
def test_step_jit_vmap_grad():
    cfg = lbm.LBMConfig(
        lbm.channel(3, length=2, dim=2), lattice="D2Q9", collision="trt", body_force=True, dtype="float64"
    )
    step = lbm.make_step(cfg)
    u0 = np.zeros((2,) + cfg.shape)
    u0[0, 0, 1:4] = [0.01, 0.02, 0.01]
    f0 = lbm.initial_state(cfg, velocity=u0)

    @jax.jit
    def loss(tau, force):
        params = lbm.LBMParams(relaxation_time=tau, body_force=force)
        f, _ = step(f0, params)  # one step: the composition of steps is the chain rule (run is tested below)
        _, u = lbm.macroscopic(f, force)
        return jnp.sum(u[0] ** 2 + 0.1 * f[3] ** 2)

    force = jnp.array([1e-3, 0.0])
    # vmap over relaxation times equals the loop
    taus = jnp.array([0.6, 0.9])
    batched = jax.vmap(lambda t: loss(t, force))(taus)
    np.testing.assert_allclose(np.asarray(batched), [float(loss(t, force)) for t in taus], rtol=1e-14)
    # reverse-mode gradients against central differences (float64; O(h²) truncation ≈ 1e-8 relative)
    g_tau, g_force = jax.jit(jax.grad(loss, argnums=(0, 1)))(0.8, force)
    fd_tau = _central_difference(lambda t: loss(t, force), 0.8, 1e-4)
    fd_fx = _central_difference(lambda a: loss(0.8, jnp.array([a, 0.0])), 1e-3, 1e-5)
    assert float(g_tau) == pytest.approx(float(fd_tau), abs=0, rel=1e-6)
    assert float(g_force[0]) == pytest.approx(float(fd_fx), abs=0, rel=1e-6)


@pytest.mark.slow
def test_gradient_through_the_generalized_newtonian_step():
    cfg = lbm.LBMConfig(
        lbm.channel(4, length=1, dim=2), lattice="D2Q9", newtonian=False, body_force=True, dtype="float64"
    )
    u0 = np.zeros((2,) + cfg.shape)
    u0[0, 0, 1:5] = 0.02 * np.array([0.4, 1.0, 1.0, 0.4])
    f0 = lbm.initial_state(cfg, velocity=u0)

    step = lbm.make_step(cfg)

    @jax.jit
    def loss(k, alpha):
        ink = R.Cross(eta0=0.15, K=k, alpha=alpha)
        f, _ = step(f0, lbm.LBMParams(ink=ink, body_force=jnp.array([1e-4, 0.0])))
        return jnp.sum(lbm.macroscopic(f)[1][0] ** 2)

    g_k, g_alpha = jax.jit(jax.grad(loss, argnums=(0, 1)))(30.0, 0.6)
    # the gradient flows through the fixed Newton iterations of the implicit shear rate; central
    # differences in float64 with O(h²) truncation ≈ 1e-8 relative
    assert float(g_k) == pytest.approx(
        float(_central_difference(lambda k: loss(k, 0.6), 30.0, 1e-3)), rel=1e-6
    )
    assert float(g_alpha) == pytest.approx(
        float(_central_difference(lambda a: loss(30.0, a), 0.6, 1e-5)), rel=1e-6
    )
    assert float(g_k) != 0.0


def test_diagnostics_report_clipping():
    geo = lbm.channel(4, length=1, dim=2)
    cfg = lbm.LBMConfig(geo, lattice="D2Q9", newtonian=False, body_force=True)
    ink = R.Cross(eta0=0.5, K=1e5, alpha=0.99)  # needs τ near ½ wherever it is sheared
    u0 = np.zeros((2,) + geo.shape, np.float32)
    u0[0, 0, 1:5] = [0.0, 0.05, -0.05, 0.0]
    f, info = lbm.run(
        cfg, lbm.initial_state(cfg, velocity=u0), lbm.LBMParams(ink=ink, body_force=[0.0, 0.0]), 2
    )
    assert float(info.min_relaxation_time) == pytest.approx(lbm.DEFAULT_RELAXATION_TIME_MIN)
    assert 0.0 < float(info.clipped_fraction) <= 1.0
    assert info.min_relaxation_time.dtype == jnp.float32


@pytest.mark.slow
def test_diagnostics_result_under_jit_and_vmap():
    """StepDiagnostics.result: successful for a quiet run, RESULTS.unstable once the speed reaches c_s or
    turns NaN (a driven periodic box accelerates by exactly F/ρ per step: 0.05 per step passes c_s ≈ 0.577
    within 12 steps); vmapped over the force, each member keeps its own result."""
    from jaxprint.results import RESULTS

    cfg = lbm.LBMConfig((3, 3, 2), lattice="D3Q19", collision="bgk", body_force=True, dtype="float64")
    f0 = lbm.initial_state(cfg)

    @jax.jit
    def final(force_x):
        params = lbm.LBMParams(
            relaxation_time=0.8, body_force=jnp.stack([force_x, 0.0 * force_x, 0.0 * force_x])
        )
        return lbm.run(cfg, f0, params, 16)[1]

    quiet = final(jnp.asarray(1e-6))
    assert quiet.result == RESULTS.successful and bool(quiet.converged)
    both = jax.vmap(final)(jnp.asarray([1e-6, 0.05]))
    assert [bool(x) for x in (both.result == RESULTS.successful)] == [True, False]
    assert [bool(x) for x in (both.result == RESULTS.unstable)] == [False, True]
    nan = lbm.StepDiagnostics(jnp.asarray(0.6), jnp.asarray(0.0), jnp.asarray(jnp.nan))
    assert nan.result == RESULTS.unstable


# ============================================================================================ units


def test_units_round_trip_and_viscosity_mapping():
    units = lbm.LatticeUnits.from_viscosity(1.333e-6, 10.0, 1000.0, relaxation_time=1.0, stokes_scale=1e4)
    # S-91 with the rescaling: Δt = c_s²(τ − ½)Δx²ρ r/η
    assert units.dt == pytest.approx((1 / 3) * 0.5 * 1.333e-6**2 * 1000.0 * 1e4 / 10.0, abs=0, rel=1e-14)
    assert units.relaxation_time(10.0) == pytest.approx(1.0, abs=0, rel=1e-13)
    for quantity in (
        "length",
        "time",
        "velocity",
        "shear_rate",
        "viscosity",
        "stress",
        "force_density",
        "force",
        "flow_rate",
    ):
        assert units.to_physical(units.to_lattice(2.5, quantity), quantity) == pytest.approx(
            2.5, abs=0, rel=1e-14
        )
    # stresses are divided by r, kinematics are not
    assert units.to_lattice(1.0, "stress") == pytest.approx(
        units.dt**2 / (1000.0 * units.dx**2) / 1e4, abs=0, rel=1e-14
    )
    assert units.to_lattice(5e-3, "velocity") == pytest.approx(5e-3 * units.dt / units.dx, abs=0, rel=1e-14)
    with pytest.raises(ValueError, match="quantity"):
        units.to_lattice(1.0, "temperature")
    with pytest.raises(ValueError, match="stokes_scale"):
        lbm.LatticeUnits(1e-6, 1e-6, stokes_scale=0.5)


@pytest.mark.slow
@pytest.mark.parametrize(
    "ink",
    [
        R.Newtonian(eta=2.0),
        R.Cross(eta0=10.0, K=0.05, alpha=0.6, eta_inf=0.01),
        R.CarreauYasuda(eta0=100.0, eta_inf=1e-3, K=1e-3, a1=0.3, a2=0.9),
        R.PowerLaw(m=3.0, n=0.4),
        R.Tabulated([1.0, 10.0, 100.0], [5.0, 2.0, 0.5]),
    ],
    ids=lambda ink: type(ink).__name__,
)
def test_ink_to_lattice_preserves_the_flow_curve(ink):
    units = lbm.LatticeUnits(dx=2e-6, dt=3e-7, density=1100.0, stokes_scale=7.0)
    lat_ink = units.ink_to_lattice(ink)
    rates = np.geomspace(0.5, 500.0, 9)
    eta_si = np.asarray(ink.viscosity(rates))
    eta_lu = np.asarray(lat_ink.viscosity(rates * units.dt))
    np.testing.assert_allclose(eta_lu, np.asarray(units.to_lattice(eta_si, "viscosity")), rtol=1e-12)


def test_units_report_and_check():
    ink = R.Cross(eta0=10.0, K=0.05, alpha=0.75)
    units = lbm.LatticeUnits.for_creeping_flow(1.333e-6, 10.0, velocity=5e-3, length=50e-6, reynolds=0.005)
    rep = units.report(velocity=5e-3, length=50e-6, ink=ink, shear_rate_max=604.0)
    assert rep.reynolds == pytest.approx(0.005, abs=0, rel=1e-12)
    eta_w = float(ink.viscosity(604.0))
    assert rep.reynolds_max == pytest.approx(0.005 * 10.0 / eta_w, abs=0, rel=1e-12)
    assert rep.reynolds_physical == pytest.approx(1000 * 5e-3 * 50e-6 / 10.0, abs=0, rel=1e-12)
    # τ(γ̇) = ½ + (τ0 − ½) η/η0: τ0 = 1 at γ̇ = 0, and the Cross value at the wall rate
    assert rep.relaxation_time_range == pytest.approx((0.5 + 0.5 * eta_w / 10.0, 1.0), abs=0, rel=1e-12)
    assert rep.mach == pytest.approx(units.to_lattice(5e-3, "velocity") / np.sqrt(1 / 3), abs=0, rel=1e-12)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        units.check(velocity=5e-3, length=50e-6, ink=ink, shear_rate_max=604.0)
    strong = R.Cross(eta0=10.0, K=5.0, alpha=0.95)
    with pytest.warns(UserWarning) as record:
        units.check(velocity=5e-3, length=50e-6, ink=strong, shear_rate_max=1e4)
    messages = " ".join(str(r.message) for r in record)
    assert "floor" in messages and "Reynolds" in messages  # τ below the floor, and thinning raises Re
    fast = lbm.LatticeUnits.from_viscosity(1e-6, 1e-3, stokes_scale=1.0)
    with pytest.raises(ValueError, match="Mach"):
        fast.check(velocity=fast.to_physical(0.2, "velocity"))
    with pytest.warns(UserWarning, match="Mach"):
        fast.check(velocity=fast.to_physical(0.1, "velocity"))
