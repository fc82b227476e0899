"""Moments, Guo forcing, the non-equilibrium strain rate, the generalized Newtonian relaxation time and the
BGK / TRT / MRT collision operators (``docs/lbm.md`` §2–§3).

Every function works on a list of Q per-direction arrays (``fs[i]`` is f_i on the grid), so that the 19
directions are unrolled at trace time and XLA sees one elementwise computation per lattice site.

One form covers all three collision operators (Krüger et al. 2017 §6.3, §10.5): with the Guo source
S̄_i (``guo_source``) and the "half-force" non-equilibrium part

    g_i = f_i − f_i^eq(ρ, u) + S̄_i/2,        u = (Σ c_i f_i + F/2)/ρ,

the post-collision populations are f_i* = f_i − Ω_i(g) + S̄_i, where Ω is

* BGK: Ω_i = ω g_i, ω = 1/τ;
* TRT: Ω_i = ω⁺ g_i⁺ + ω⁻ g_i⁻ (g^± = (g_i ± g_ī)/2), ω⁺ = 1/τ, ω⁻ from the magic parameter
  Λ = (1/ω⁺ − ½)(1/ω⁻ − ½);
* MRT: Ω = M⁻¹ diag(s) M g with the orthogonal basis M of ``_lbm_lattice`` and the rates of ``docs/lbm.md``
  §2.3.

With S̄ = 0 (no force) this is the plain collision f* = f − Ω(f − f^eq). (I − Ω/2) S̄ is exactly the Guo
et al. (Phys. Rev. E 65 (2002) 046308) second-order forcing for each operator.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from ..rheology import (
    CarreauYasuda,
    Cross,
    Newtonian,
    PowerLaw,
    Regularized,
    carreau_yasuda_viscosity,
    cross_viscosity,
)
from .lattice import CS2, Lattice, c_dot, lattice, moment_norms

_LOG2 = float(np.log(2.0))

__all__ = [
    "density_and_momentum",
    "velocity",
    "guo_source",
    "second_moment",
    "deviatoric_norm",
    "ink_viscosity",
    "solve_relaxation_time",
    "odd_rate",
    "raw_moments",
    "half_force_stress",
    "mrt_even_rows",
    "mrt_corrections",
    "mrt_correction_classes",
    "mrt_direction_corrections",
    "collide_direction",
    "collide_reference",
]


def density_and_momentum(lat: Lattice, fs):
    """ρ = Σ f_i and j = Σ c_i f_i (j as a list of D arrays)."""
    rho = fs[0]
    for i in range(1, lat.q):
        rho = rho + fs[i]
    j = []
    for a in range(lat.dim):
        total = None
        for i in range(lat.q):
            ca = int(lat.c[i, a])
            if ca == 0:
                continue
            term = fs[i] if ca > 0 else -fs[i]
            total = term if total is None else total + term
        j.append(total)
    return rho, j


def velocity(rho, j, force):
    """Guo velocity u = (j + F/2)/ρ (Guo et al. 2002 eq. (19)); ``force`` is None or a list of D arrays."""
    inv = 1.0 / rho
    if force is None:
        return [ja * inv for ja in j]
    return [(ja + 0.5 * fa) * inv for ja, fa in zip(j, force, strict=True)]


def equilibrium_list(lat: Lattice, rho, u):
    usq = u[0] * u[0]
    for a in range(1, lat.dim):
        usq = usq + u[a] * u[a]
    base = 1.0 - usq * (0.5 / CS2)
    out = []
    for i in range(lat.q):
        wi = float(lat.w[i])
        if i == 0:
            out.append(wi * rho * base)
            continue
        cu = c_dot(lat, i, u)
        out.append(wi * rho * (base + cu * (1.0 / CS2) + cu * cu * (0.5 / (CS2 * CS2))))
    return out


def guo_source(lat: Lattice, u, force):
    """S̄_i = w_i [(c_i − u)·F/c_s² + (c_i·u)(c_i·F)/c_s⁴] (Guo et al. 2002 eq. (20) without the
    (1 − ω/2) factor, which the collision applies per moment)."""
    uf = u[0] * force[0]
    for a in range(1, lat.dim):
        uf = uf + u[a] * force[a]
    out = []
    for i in range(lat.q):
        wi = float(lat.w[i])
        if i == 0:
            out.append(-wi * uf * (1.0 / CS2))
            continue
        cf = c_dot(lat, i, force)
        cu = c_dot(lat, i, u)
        out.append(wi * ((cf - uf) * (1.0 / CS2) + cu * cf * (1.0 / (CS2 * CS2))))
    return out


def second_moment(lat: Lattice, gs):
    """Π_ab = Σ_i c_ia c_ib g_i as a dict {(a, b): array} for a <= b."""
    out = {}
    for a in range(lat.dim):
        for b in range(a, lat.dim):
            total = None
            for i in range(lat.q):
                cab = int(lat.c[i, a] * lat.c[i, b])
                if cab == 0:
                    continue
                term = gs[i] if cab > 0 else -gs[i]
                total = term if total is None else total + term
            out[(a, b)] = total
    return out


def deviatoric_norm_squared(lat: Lattice, pi):
    """Π_dev : Π_dev of a symmetric tensor given as ``second_moment``'s dict."""
    d = lat.dim
    trace = pi[(0, 0)]
    for a in range(1, d):
        trace = trace + pi[(a, a)]
    mean = trace * (1.0 / d)
    total = None
    for a in range(d):
        diff = pi[(a, a)] - mean
        total = diff * diff if total is None else total + diff * diff
    for a in range(d):
        for b in range(a + 1, d):
            total = total + 2.0 * pi[(a, b)] * pi[(a, b)]
    return total


def deviatoric_norm(lat: Lattice, pi):
    """sqrt(Π_dev : Π_dev) with a finite gradient at 0 (double where)."""
    sq = deviatoric_norm_squared(lat, pi)
    positive = sq > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, sq, 1.0)), 0.0)


def ink_viscosity(ink, shear_rate):
    """η(γ̇) in the dtype of ``shear_rate`` (the rheology models' public ``viscosity`` promotes to the default
    float type; the lattice Boltzmann step must stay in its own dtype). Closed forms for the common models,
    exp(ln σ(ln γ̇) − ln γ̇) otherwise; a ``rheology.Regularized`` yield-stress ink by its own (finite)
    regularised viscosity."""
    if isinstance(ink, Cross):
        return cross_viscosity(ink.eta0, ink.eta_inf, ink.K, ink.alpha, shear_rate)
    if isinstance(ink, CarreauYasuda):
        return carreau_yasuda_viscosity(ink.eta0, ink.eta_inf, ink.K, ink.a1, ink.a2, shear_rate)
    if isinstance(ink, Newtonian):
        return ink.eta + 0.0 * shear_rate
    if isinstance(ink, Regularized):  # a yield-stress ink's finite regularised viscosity (docs/lbm.md §3.4)
        return ink.viscosity(shear_rate).astype(shear_rate.dtype)
    positive = shear_rate > 0
    safe = jnp.where(positive, shear_rate, 1.0)
    log_rate = jnp.log(safe)
    value = jnp.exp(ink.log_stress(log_rate) - log_rate)
    if isinstance(ink, PowerLaw):
        at_zero = jnp.where(ink.n < 1, jnp.inf, jnp.where(ink.n == 1, ink.m, 0.0))
    else:  # generic: the viscosity at the smallest positive rate of the dtype
        tiny = jnp.asarray(jnp.finfo(shear_rate.dtype).tiny, shear_rate.dtype)
        at_zero = jnp.exp(ink.log_stress(jnp.log(tiny)) - jnp.log(tiny))
    return jnp.where(positive, value, at_zero)


def solve_relaxation_time(ink, shear_measure, rho, tau_min, tau_max, iterations: int):
    """Local relaxation time of a generalized Newtonian ink from the half-force non-equilibrium stress.

    For the shear part of the strain rate, S_dev = −Π̃_dev/(2ρ c_s² τ) (Chai et al., J. Non-Newton. Fluid
    Mech. 166 (2011) 332, eq. (17); Krüger et al. 2017 eq. (8.13) with the Guo correction), so the shear rate
    γ̇ = sqrt(2 S_dev:S_dev) satisfies

        γ̇ τ = P,    P = sqrt(2 Π̃_dev:Π̃_dev)/(2ρ c_s²) (``shear_measure``),
        τ = ½ + η(γ̇)/(ρ c_s²)  (thesis S-89),

    an implicit equation because P is measured before the collision that τ controls. Eliminating γ̇ = P/τ
    gives g(τ) = τ − ½ − η(P/τ)/(ρ c_s²) = 0, with g′(τ) = 1 − n(γ̇)(τ − ½)/τ > 0, where
    n = −d ln η/d ln γ̇ < 1 for every ``rheology`` model (their flow curves σ = ηγ̇ are strictly increasing):
    the root is unique and lies in (½, τ(0)]. Moreover g″(τ) = −P σ″(γ̇)/(τ³ ρ c_s²), so g is convex wherever
    the flow curve is concave (every Cross ink, and Carreau–Yasuda with a2 ≤ 1).

    Cross and Carreau–Yasuda inks (``docs/lbm.md`` §3.2): ``iterations`` Newton steps on g from the upper
    end τ_hi = min(τ(0), τ_max) of the bracket [½ + η∞/(ρc_s²), τ_hi]. On a convex g, Newton from the right
    of the root decreases monotonically to it (the tangent lies below g), so no step needs a safeguard; the
    bracket of the signs seen so far (bisection if a step leaves it) is kept for inks whose flow curve is not
    concave (Carreau–Yasuda with a2 > 1). Each step costs one x = (Kγ̇)^a = exp(a(ln KP − ln τ)), one more
    log (Carreau–Yasuda) and exp, and two divisions, with the derivative in closed form. Other inks: the
    same number of safeguarded Newton steps on g from the lower end ½ + η(2P)/(ρc_s²) of the bracket, η and
    dη/dγ̇ by forward-mode differentiation of the ink's viscosity.

    The result is clipped to [τ_min, τ_max] and γ̇ = P/τ. The clipped τ is the exact solution of the clipped
    relation γ̇·clip(τ(γ̇)) = P for a shear-thinning ink (``docs/lbm.md`` §3.2).

    Returns (shear_rate, relaxation_time, unclipped_relaxation_time); the last is τ(0) when the root lies
    above the ceiling τ_max.
    """
    if isinstance(ink, Cross | CarreauYasuda):
        return _solve_closed_form(ink, shear_measure, rho, tau_min, tau_max, iterations)
    return _solve_bracketed(ink, shear_measure, rho, tau_min, tau_max, iterations)


def _solve_closed_form(ink, shear_measure, rho, tau_min, tau_max, iterations: int):
    """Newton on g(τ) from τ_hi for Cross / Carreau–Yasuda inks (``solve_relaxation_time``).

    With x = (KP/τ)^a (a = α or a1), g(τ) = τ − c0 − b φ(x), c0 = ½ + η∞/(ρc_s²), b = (η0 − η∞)/(ρc_s²),
    φ = 1/(1 + x) (Cross, thesis (2.8)) or (1 + x)^(−a2/a1) (Carreau–Yasuda, pub1 eq. (9)), and
    τ g′(τ) = τ − q with q = α b x φ² (Cross) or a2 b φ x/(1 + x) (Carreau–Yasuda), so that the Newton step
    is τ − g τ/(τ − q).
    """
    dtype = shear_measure.dtype
    positive = shear_measure > 0
    p = jnp.where(positive, shear_measure, 0.0)
    inv_rho_cs2 = (1.0 / CS2) / rho
    cross = isinstance(ink, Cross)
    exponent = ink.alpha if cross else ink.a1
    c0 = 0.5 + ink.eta_inf * inv_rho_cs2
    b = (ink.eta0 - ink.eta_inf) * inv_rho_cs2
    tau_rest = 0.5 + ink_viscosity(ink, jnp.zeros((), dtype)) * inv_rho_cs2
    log_kp = jnp.log(ink.K * jnp.where(positive, p, 1.0))
    # x at P = 0: 0**a, which is 1 for a Cross ink with α = 0 (η = (η0 + η∞)/2) and 0 otherwise
    x_at_zero = jnp.where(exponent == 0, 1.0, 0.0) if cross else 0.0
    hi = jnp.minimum(tau_rest, tau_max)
    lo = jnp.minimum(c0, hi)

    def newton_step(tau):
        x = jnp.where(positive, jnp.exp(exponent * (log_kp - jnp.log(tau))), x_at_zero)
        # written so that every transcendental result has one user (XLA then fuses the steps)
        if cross:
            phi = 1.0 / (1.0 + x)
            q = (ink.alpha * b) * (1.0 - phi) * phi  # x φ = 1 − φ
        else:
            inv = 1.0 / (1.0 + x)
            phi = jnp.exp((ink.a2 / ink.a1) * jnp.log(inv))
            q = (ink.a2 * b) * phi * (1.0 - inv)  # x/(1 + x) = 1 − 1/(1 + x)
        value = tau - c0 - b * phi
        return value, tau - value * tau / (tau - q)

    tau = hi
    above = None
    for n in range(iterations):
        value, newton = newton_step(tau)
        if n == 0:
            above = value < 0  # the root lies above the ceiling τ_max
        lo = jnp.where(value < 0, tau, lo)
        hi = jnp.where(value > 0, tau, hi)
        inside = (newton >= lo) & (newton <= hi)  # always, for a convex g (concave flow curve)
        tau = jnp.where(inside, newton, 0.5 * (lo + hi))
    tau_free = jnp.where(above, jnp.broadcast_to(tau_rest, p.shape), tau)
    tau_clipped = jnp.clip(tau_free, tau_min, tau_max)
    return p / tau_clipped, tau_clipped, tau_free


def _solve_bracketed(ink, shear_measure, rho, tau_min, tau_max, iterations: int):
    """Safeguarded Newton on g(τ) from the lower end of the bracket, for any ink (``solve_relaxation_time``):
    each step is kept inside the bracket of the signs seen so far (bisection when the Newton step leaves it);
    η and dη/dγ̇ by forward-mode differentiation of the ink's viscosity."""
    dtype = shear_measure.dtype
    positive = shear_measure > 0
    p = jnp.where(positive, shear_measure, 0.0)
    rho_cs2 = rho * CS2
    tau_rest = 0.5 + ink_viscosity(ink, jnp.zeros((), dtype)) / rho_cs2
    start = jnp.minimum(tau_rest, tau_max)

    def g(t):
        return t - 0.5 - ink_viscosity(ink, p / t) / rho_cs2

    # bracket: γ̇ = P/τ ∈ [P/τ(0), 2P) and η decreasing give τ ∈ [½ + η(2P)/(ρc_s²), τ(0)] for thinning inks
    hi = jnp.broadcast_to(start, p.shape)
    lo = jnp.minimum(0.5 + ink_viscosity(ink, 2.0 * p) / rho_cs2, hi)
    tau = lo
    above = g(hi) < 0  # the root lies above the ceiling τ_max
    for _ in range(iterations):
        value, slope = jax.jvp(g, (tau,), (jnp.ones_like(tau),))
        lo = jnp.where(value < 0, tau, lo)
        hi = jnp.where(value > 0, tau, hi)
        newton = tau - value / slope
        inside = (newton >= lo) & (newton <= hi)  # inclusive: at the root the step may land on a bound
        tau = jnp.where(inside, newton, 0.5 * (lo + hi))
    tau_free = jnp.where(above, jnp.broadcast_to(tau_rest, p.shape), tau)
    tau_clipped = jnp.clip(tau_free, tau_min, tau_max)
    return p / tau_clipped, tau_clipped, tau_free


def odd_rate(tau, magic):
    """ω⁻ = 1/(½ + Λ/(τ − ½)) from the magic parameter Λ (Ginzburg et al., Commun. Comput. Phys. 3 (2008)
    427, eq. (11)); Λ = 1/4 is the default (Λ = 3/16 puts bounce-back walls exactly half-way in Poiseuille
    flow)."""
    return 1.0 / (0.5 + magic / (tau - 0.5))


def raw_moments(lat: Lattice, f, *, second: bool, rows: tuple[int, ...] = ()):
    """Moments of f needed before the collision: ρ, j, optionally the second moments Σ c_a c_b f (dict) and
    the MRT rows M_k·f for k in ``rows`` (dict).

    Computed as one small matrix product (K × Q)·(Q × N) at full precision: a dot is never fused into its
    consumers, so the moments are materialised once and each direction's collision reads them instead of
    re-summing the 19 populations (``docs/lbm.md`` §6).
    """
    c = lat.c.astype(float)
    table = [np.ones(lat.q)] + [c[:, a] for a in range(lat.dim)]
    keys = []
    if second:
        for a in range(lat.dim):
            for b in range(a, lat.dim):
                table.append(c[:, a] * c[:, b])
                keys.append((a, b))
    table += [lat.moment_matrix[k] for k in rows]
    matrix = jnp.asarray(np.stack(table), dtype=f.dtype)
    flat = f.reshape(lat.q, -1)
    moments = jnp.dot(matrix, flat, precision=jax.lax.Precision.HIGHEST).reshape((len(table),) + f.shape[1:])
    rho = moments[0]
    j = [moments[1 + a] for a in range(lat.dim)]
    n = 1 + lat.dim
    pi = None
    if second:
        pi = {key: moments[n + m] for m, key in enumerate(keys)}
        n += len(keys)
    extra = {k: moments[n + m] for m, k in enumerate(rows)}
    return rho, j, pi, extra


def half_force_stress(lat: Lattice, pi_raw, rho, u, force):
    """Π̃ = Σ c c (f − f^eq + S̄/2) = Σ c c f − ρ(c_s² I + u u) + (u F + F u)/2 (exact for the second-order
    equilibrium on D3Q19/D2Q9, whose fourth moments are isotropic)."""
    out = {}
    for (a, b), value in pi_raw.items():
        v = value - rho * u[a] * u[b]
        if a == b:
            v = v - rho * CS2
        if force is not None:
            v = v + 0.5 * (u[a] * force[b] + force[a] * u[b])
        out[(a, b)] = v
    return out


@functools.lru_cache(maxsize=8)
def _even_row_coefficients(name: str):
    """For each even non-shear MRT row k: A_k = Σ_i M_ki w_i and C_k,ab = Σ_i M_ki w_i c_ia c_ib, so that
    M_k·f^eq = ρ[A_k(1 − u²/(2c_s²)) + C_k:uu/(2c_s⁴)] and M_k·S̄ = −A_k u·F/c_s² + C_k:uF/c_s⁴."""
    lat = lattice(name)
    m, w, c = lat.moment_matrix, lat.w, lat.c.astype(float)
    out = {}
    for k, kind in enumerate(lat.moment_kind):
        if kind in ("bulk", "even_ghost"):
            a = float(np.sum(m[k] * w))
            cab = np.einsum("i,i,ia,ib->ab", m[k], w, c, c)
            out[k] = (0.0 if abs(a) < 1e-12 else a, np.where(np.abs(cab) < 1e-12, 0.0, cab))
    return out


def mrt_even_rows(lat: Lattice) -> tuple[int, ...]:
    """The MRT rows relaxed at rates other than the TRT ones: energy (bulk) and the even ghosts."""
    return tuple(k for k, kind in enumerate(lat.moment_kind) if kind in ("bulk", "even_ghost"))


def mrt_corrections(lat: Lattice, raw, rho, u, usq, force, uf, rates):
    """a_k = (s_k − ω⁺)/‖M_k‖² M_k·g for the even non-shear rows (MRT = TRT + Σ_k M_k a_k, ``collide``)."""
    norms = moment_norms(lat.name)
    coefficients = _even_row_coefficients(lat.name)
    out = {}
    for k, value in raw.items():
        a_k, c_k = coefficients[k]
        quad = None
        for a in range(lat.dim):
            for b in range(lat.dim):
                if c_k[a, b] == 0.0:
                    continue
                term = float(c_k[a, b]) * u[a] * u[b]
                quad = term if quad is None else quad + term
        eq = a_k * (1.0 - usq * (0.5 / CS2))
        if quad is not None:
            eq = eq + quad * (0.5 / (CS2 * CS2))
        neq = value - rho * eq
        if force is not None:
            src = None
            for a in range(lat.dim):
                for b in range(lat.dim):
                    if c_k[a, b] == 0.0:
                        continue
                    term = float(c_k[a, b]) * u[a] * force[b]
                    src = term if src is None else src + term
            half = -a_k * uf * (1.0 / CS2)
            if src is not None:
                half = half + src * (1.0 / (CS2 * CS2))
            neq = neq + 0.5 * half
        kind = lat.moment_kind[k]
        rate = rates["bulk"] if kind == "bulk" else rates["even_ghost"]
        out[k] = (rate - rates["omega"]) * (1.0 / float(norms[k])) * neq
    return out


@functools.lru_cache(maxsize=8)
def mrt_correction_classes(name: str) -> tuple[tuple[int, ...], tuple[tuple[float, ...], ...]]:
    """Directions grouped by their column of the even non-shear MRT rows: (class of each direction, the
    coefficients M_ki (k in ``mrt_even_rows``) of each class). D3Q19 has 7 classes (rest, 3 faces, 3 edge
    planes), D2Q9 3 (rest, axes, diagonals), so Σ_k M_ki a_k takes only that many values per node."""
    lat = lattice(name)
    rows = mrt_even_rows(lat)
    columns = [tuple(float(lat.moment_matrix[k, i]) for k in rows) for i in range(lat.q)]
    table: list[tuple[float, ...]] = []
    for col in columns:
        if col not in table:
            table.append(col)
    return tuple(table.index(col) for col in columns), tuple(table)


def mrt_direction_corrections(lat: Lattice, corrections, shape):
    """Σ_k M_ki a_k for every direction i, from ``mrt_corrections``' amplitudes a_k: a list of Q arrays in
    which the directions of one class (``mrt_correction_classes``) share one array.

    Formed as one small matrix product (classes × rows)·(rows × N) at full precision, for the same reason as
    the moments (``raw_moments``): XLA does not fuse a dot into its consumers, so the amplitudes and the class
    sums are computed once per node instead of once in each direction's collision-and-streaming fusion
    (measured: 1.2–1.3× faster for MRT with a shear-thinning ink and a body force, 64³, ``docs/lbm.md`` §6).
    """
    which, table = mrt_correction_classes(lat.name)
    rows = mrt_even_rows(lat)
    amplitudes = jnp.stack([jnp.broadcast_to(corrections[k], shape) for k in rows])
    matrix = jnp.asarray(np.asarray(table, dtype=float), dtype=amplitudes.dtype)
    flat = amplitudes.reshape(len(rows), -1)
    per_class = jnp.dot(matrix, flat, precision=jax.lax.Precision.HIGHEST).reshape(
        (len(table),) + tuple(shape)
    )
    return [per_class[c] for c in which]


def _g(lat: Lattice, i: int, fs, rho, u, usq, force, uf):
    """g_i = f_i − f_i^eq + S̄_i/2 and S̄_i (None without force) for one direction."""
    wi = float(lat.w[i])
    base = 1.0 - usq * (0.5 / CS2)
    if i == 0:
        feq = wi * rho * base
    else:
        cu = c_dot(lat, i, u)
        feq = wi * rho * (base + cu * (1.0 / CS2) + cu * cu * (0.5 / (CS2 * CS2)))
    g = fs[i] - feq
    if force is None:
        return g, None
    if i == 0:
        src = -wi * uf * (1.0 / CS2)
    else:
        cf = c_dot(lat, i, force)
        src = wi * ((cf - uf) * (1.0 / CS2) + cu * cf * (1.0 / (CS2 * CS2)))
    return g + 0.5 * src, src


def _pair_relaxation(lat: Lattice, i: int, fs, rho, u, usq, force, uf, omega, odd):
    """ω⁺ g_i⁺ + ω⁻ g_i⁻ and S̄_i for a moving direction i, from the even and odd parts of the pair (i, ī):
    with cu = c_i·u and cF = c_i·F, f_i^eq± = w_i ρ(1 − u²/(2c_s²) + cu²/(2c_s⁴)) and w_i ρ cu/c_s²,
    S̄_i⁺ = w_i(cu cF/c_s⁴ − u·F/c_s²) and S̄_i⁻ = w_i cF/c_s² (Krüger et al. 2017 eq. (3.54), Guo et al.
    2002 eq. (20)), so each part is formed once (the direct form evaluates g_i and g_ī in full)."""
    wi = float(lat.w[i])
    opposite = int(lat.opposite[i])
    cu = c_dot(lat, i, u)
    even = 0.5 * (fs[i] + fs[opposite]) - (wi * rho) * (
        1.0 - usq * (0.5 / CS2) + cu * cu * (0.5 / (CS2 * CS2))
    )
    odd_part = 0.5 * (fs[i] - fs[opposite]) - (wi * rho) * cu * (1.0 / CS2)
    src = None
    if force is not None:
        cf = c_dot(lat, i, force)
        src_even = wi * (cu * cf * (1.0 / (CS2 * CS2)) - uf * (1.0 / CS2))
        src_odd = wi * cf * (1.0 / CS2)
        even = even + 0.5 * src_even
        odd_part = odd_part + 0.5 * src_odd
        src = src_even + src_odd
    return omega * even + odd * odd_part, src


def collide_direction(lat: Lattice, kind: str, i: int, fs, rho, u, usq, force, uf, rates, corrections):
    """Post-collision population f_i* = f_i − Ω_i(g) + S̄_i for one direction i (``collide``), from the
    node's populations and its (materialised) moments: BGK Ω_i = ω g_i; TRT Ω_i = ω⁺ g_i⁺ + ω⁻ g_i⁻; MRT
    Ω_i = TRT + Σ_k M_ki a_k (``mrt_corrections``)."""
    if kind not in ("bgk", "trt", "mrt"):
        raise ValueError(f"collision: unknown kind {kind!r}; valid: 'bgk', 'trt', 'mrt'")
    omega = rates["omega"]
    if kind == "bgk" or i == 0:
        g, src = _g(lat, i, fs, rho, u, usq, force, uf)
        relax = omega * g
    else:
        relax, src = _pair_relaxation(lat, i, fs, rho, u, usq, force, uf, omega, rates["odd"])
    if kind == "mrt":
        if isinstance(corrections, list | tuple):  # per direction (``mrt_direction_corrections``)
            relax = relax + corrections[i]
        else:
            for k, a_k in corrections.items():
                mk = float(lat.moment_matrix[k, i])
                if mk != 0.0:
                    relax = relax + mk * a_k
    out = fs[i] - relax
    return out if src is None else out + src


def collide_reference(lat: Lattice, kind: str, fs, gs, rates, source=None, mrt_matmul: bool = False):
    """Post-collision populations f* = f − Ω(g) (+ S̄) from the full g (reference form, used by the tests
    to check ``collide_direction``; MRT as the literal M⁻¹ S M product).

    ``rates`` is a dict: ``omega`` (1/τ, scalar or field) for all kinds; ``odd`` (ω⁻) for TRT and MRT;
    ``bulk`` and ``even_ghost`` for MRT.
    """
    q = lat.q
    if kind == "bgk":
        omega = rates["omega"]
        out = [fs[i] - omega * gs[i] for i in range(q)]
    elif kind == "trt":
        omega, odd = rates["omega"], rates["odd"]
        out = [None] * q
        out[0] = fs[0] - omega * gs[0]
        for i in range(1, q):
            k = int(lat.opposite[i])
            if k < i:
                continue
            plus = 0.5 * (gs[i] + gs[k])
            minus = 0.5 * (gs[i] - gs[k])
            a = omega * plus
            b = odd * minus
            out[i] = fs[i] - (a + b)
            out[k] = fs[k] - (a - b)
    elif kind == "mrt":
        out = _collide_mrt(lat, fs, gs, rates, mrt_matmul)
    else:
        raise ValueError(f"collision: unknown kind {kind!r}; valid: 'bgk', 'trt', 'mrt'")
    if source is not None:
        out = [o + s for o, s in zip(out, source, strict=True)]
    return out


def _mrt_row_rates(lat: Lattice, rates):
    table = {
        "shear": rates["omega"],
        "bulk": rates["bulk"],
        "even_ghost": rates["even_ghost"],
        "odd_ghost": rates["odd"],
    }
    return [None if kind == "conserved" else table[kind] for kind in lat.moment_kind]


def _collide_mrt(lat: Lattice, fs, gs, rates, matmul: bool):
    """Ω = M⁻¹ S M g = Σ_k (s_k/‖M_k‖²) M_k (M_k·g) over the non-conserved rows k (the conserved moments of g
    vanish: Σ g = 0 and Σ c g = 0 with the Guo velocity)."""
    m_mat = lat.moment_matrix
    norms = moment_norms(lat.name)
    row_rates = _mrt_row_rates(lat, rates)
    rows = [k for k in range(lat.q) if row_rates[k] is not None]
    if matmul:
        g = jnp.stack(gs)
        shape = g.shape
        g2 = g.reshape(lat.q, -1)
        fwd = jnp.asarray(m_mat[rows], dtype=g.dtype)
        m = fwd @ g2
        scaled = []
        for n, k in enumerate(rows):
            s = jnp.broadcast_to(jnp.asarray(row_rates[k], g.dtype), shape[1:]).reshape(-1)
            scaled.append(m[n] * s * (1.0 / float(norms[k])))
        omega = fwd.T @ jnp.stack(scaled)
        omega = omega.reshape(shape)
        return [fs[i] - omega[i] for i in range(lat.q)]
    # explicit formulas: integer coefficients, zeros skipped
    scaled = {}
    for k in rows:
        total = None
        for i in range(lat.q):
            mk = float(m_mat[k, i])
            if mk == 0.0:
                continue
            term = gs[i] if mk == 1.0 else (-gs[i] if mk == -1.0 else mk * gs[i])
            total = term if total is None else total + term
        scaled[k] = total * (row_rates[k] * (1.0 / float(norms[k])))
    out = []
    for i in range(lat.q):
        total = None
        for k in rows:
            mk = float(m_mat[k, i])
            if mk == 0.0:
                continue
            term = scaled[k] if mk == 1.0 else (-scaled[k] if mk == -1.0 else mk * scaled[k])
            total = term if total is None else total + term
        out.append(fs[i] - total)
    return out
