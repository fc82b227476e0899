"""The nozzle-exit scene against pub3's estimates (issue 7, scene 3; spec ``nozzle_exit.md`` §3.2, §4.2).

Small resolution (nozzle radius R = 8, cell radius 2.8) of ``benchmarks/scene_nozzle_exit.py``: a no-slip nozzle
into a free-slip strand, plug inflow ū = 0.01, TRT τ⁺ = 2, Λ = 9/4. Oracles: pub3 eq. (16) (mean elongation rate
(u_max − ū)/(2R)), the Poiseuille ratio u_max/ū = 2, and pub3 eq. (18) (`roscoe.steady_elongation`, compressive
branch) as a stationary upper bound on the centred cell's axial compression.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxprint import hyperelastic, lbm, roscoe
from jaxprint import scene as sc

R = 8.0
NOZZLE, STRAND = 32, 48  # 4R and 6R
TAU, MAGIC, U_IN = 2.0, 2.25, 0.01
ETA = (TAU - 0.5) / 3.0
Z_EXIT = NOZZLE + 0.5  # the half-way wall of the last nozzle layer
RC = 2.8
STRESS_RATIO = 0.25


def _scene(cells=()):
    return sc.Scene(
        geometry="nozzle_exit",
        size=dict(radius=R, nozzle_length=NOZZLE, strand_length=STRAND),
        relaxation_time=TAU,
        collision="trt",
        magic=MAGIC,
        inlet_velocity=U_IN,
        cells=tuple(cells),
    )


def _axis(u):
    """u_z on the axis (between four nodes at r² = ½; extrapolated with the r² = 5/2 ring, exact for a + b r²)."""
    i = u.shape[1] // 2 - 1
    inner = u[2, i : i + 2, i : i + 2].mean(axis=(0, 1))
    ring = [(i - 1, i), (i - 1, i + 1), (i + 2, i), (i + 2, i + 1)]
    ring += [(b, a) for a, b in ring]
    return 1.25 * inner - 0.25 * np.mean([u[2, a, b] for a, b in ring], axis=0)


@pytest.fixture(scope="module")
def flow():
    compiled = sc.compile_scene(_scene())
    state = compiled.run(compiled.initial_state(), 3000)
    before = _axis(np.asarray(lbm.macroscopic(state.f)[1], float))
    state = compiled.run(state, 200)
    rho, u = (np.asarray(a, float) for a in lbm.macroscopic(state.f))
    axis = _axis(u)
    fluid = np.asarray(compiled.config.geometry.fluid)
    z = np.arange(u.shape[3], dtype=float)
    k_max = int(np.argmax(np.where(z < Z_EXIT, axis, -np.inf)))
    section = fluid[:, :, k_max]
    u_mean = float(np.sum(u[2, :, :, k_max] * section) / section.sum())
    rate = np.zeros_like(axis)
    rate[1:-1] = -(axis[2:] - axis[:-2]) / 2.0
    interior = (z >= 2) & (z <= z[-1] - 2 * R)
    k = int(np.argmax(np.where(interior, rate, -np.inf)))
    window = np.interp([z[k] - R, z[k] + R], z, axis)
    k_plug = int(round(Z_EXIT + 3 * R))
    n = u.shape[1]
    c = (n - 1) / 2.0
    x, y = (np.arange(n) - c)[:, None, None], (np.arange(n) - c)[None, :, None]
    u_r = np.where(fluid, (u[0] * x + u[1] * y) / np.sqrt(x**2 + y**2), 0.0)
    near_exit = (z >= Z_EXIT - 2 * R) & interior
    return {
        "f": state.f,
        "change": float(np.max(np.abs(axis - before))),
        "u_max": float(axis[k_max]),
        "u_mean": u_mean,
        "u_plug_axis": float(axis[k_plug]),
        "rate_peak": float(rate[k]),
        "z_peak": float(z[k]),
        "rate_window": float((window[0] - window[1]) / (2 * R)),
        "drop_in_window": float((window[0] - window[1]) / (axis[k_max] - axis[k_plug])),
        "u_r_max": float(np.max(np.abs(u_r[:, :, near_exit]))),
    }


@pytest.mark.slow
def test_cell_free_exit_flow_against_pub3_eq16(flow):
    # steady: the axis profile moved by < 1e-4 ū over the last 200 steps (the comparisons below are at the
    # per-cent level, so a transient of that size cannot fake them)
    assert flow["change"] < 1e-4 * U_IN
    # Poiseuille in the nozzle: u_max/ū = 2; measured 1.956 at R = 8 (the staircase disc and the weak
    # compressibility lower it by ~2 %); ±0.06 allows three times that
    assert abs(flow["u_max"] / flow["u_mean"] - 2.0) < 0.06
    # plug flow in the free-slip strand: the axis carries the nozzle's mean velocity (measured +1.5 %: the
    # weakly compressible fluid's density falls along the domain at a conserved mass flux; the benchmark measures
    # a 0.06 % spread across the strand section); 3 % fails for any remnant of the nozzle profile (u_axis ≈ 2ū)
    assert abs(flow["u_plug_axis"] / flow["u_mean"] - 1.0) < 0.03
    eq16 = (flow["u_max"] - flow["u_mean"]) / (2 * R)
    # pub3 eq. (16) is the *mean* rate over the 2R transition: the benchmark measures −3.3 % at R = 8 (−3 %
    # at R = 10); 6 % is twice that (the spec's acceptance tolerance for eq. (17) is 20 %)
    assert abs(flow["rate_window"] / eq16 - 1.0) < 0.06
    # the peak is well above the mean (measured 1.71×) and sits at the orifice (within R/2)
    assert 1.4 < flow["rate_peak"] / eq16 < 2.0
    assert abs(flow["z_peak"] - Z_EXIT) < 0.5 * R
    # the transition takes ~2R (pub3): the 2R window around the peak holds most of the velocity drop (98 %
    # measured); 90 % fails if the transition were 50 % longer
    assert flow["drop_in_window"] > 0.9
    # radial velocity at the exit: pub3 finds max|u_r| ≈ 0.1 u_max, spec §9 asks for ~30 %; the benchmark
    # measures 0.123 at R = 8 and 0.121 at R = 10 (at the orifice edge, r ≈ 0.75R)
    assert 0.07 < flow["u_r_max"] / flow["u_max"] < 0.13


@pytest.mark.slow
def test_centred_cell_compressed_at_exit_below_stationary_bound(flow):
    sigma = ETA * math.sqrt(3.0) * (flow["u_max"] - flow["u_mean"]) / (2 * R)  # pub3 eq. (17), Newtonian
    mu = sigma / STRESS_RATIO
    tau_kv = 2.5 * ETA / mu  # 5η/(2µ): the cell's relaxation time scale
    n = 2 * int(math.ceil(R)) + 2
    c = (n - 1) / 2.0
    # the nozzle state first (pub3 S2 → S4): a periodic pipe with the same centre-line velocity, 2 τ_KV
    pipe = sc.Scene(
        geometry="pipe",
        size=dict(radius=R, length=22),
        relaxation_time=TAU,
        collision="trt",
        magic=MAGIC,
        body_force=(0.0, 0.0, 4 * ETA * flow["u_max"] / R**2),
        cells=(sc.CellSpec(center=(c, c, 11.0), radius=RC, shear_modulus=mu, element_size=0.2),),
    )
    pre = sc.compile_scene(pipe)
    state = pre.run(pre.initial_state(), int(2 * tau_kv))
    y = np.asarray(state.positions[0])
    start = np.array([c, c, Z_EXIT - 1.5 * R])
    y = y - y.mean(axis=0) + start
    exit_scene = sc.compile_scene(_scene((sc.CellSpec(center=tuple(start), radius=RC, shear_modulus=mu),)))
    geometry = jax.tree_util.tree_map(lambda a: a[0], exit_scene.geometry)

    def axes(p):
        theta, mass = hyperelastic.inertia_tensor(p, geometry)
        sq = 5.0 / (2.0 * mass) * (jnp.trace(theta) - 2.0 * jnp.diag(theta))
        return float(jnp.sqrt(sq[2])), float(jnp.sqrt(0.5 * (sq[0] + sq[1])))

    ref_z, ref_r = axes(jnp.asarray(np.asarray(exit_scene.mesh.points) * RC))
    s = sc.SceneState(flow["f"], jnp.asarray(y[None], state.positions.dtype), jnp.asarray(0, jnp.int32))
    alpha_z, alpha_r, z = [], [], []
    while not z or z[-1] < Z_EXIT + 1.2 * R:
        s = exit_scene.run(s, 20)
        p = s.positions[0]
        a_z, a_r = axes(p)
        alpha_z.append(a_z / ref_z)
        alpha_r.append(a_r / ref_r)
        z.append(float(jnp.mean(p[:, 2])))
        assert len(z) < 200, "the cell did not reach the strand"
    k = int(np.argmin(alpha_z))
    theory = roscoe.steady_elongation(STRESS_RATIO, 1.0, branch="compressive")
    a1, a2 = float(theory.stretches[0]), float(theory.stretches[1])  # 0.675, 1.217
    # the peak compression happens past the orifice, in the transition (measured +0.7R)
    assert 0.0 < z[k] - Z_EXIT < 1.2 * R
    # pub3: the stationary eq. (18) is an upper bound on the strain (the exit is too brief for the cell to
    # reach the steady state): eq. (18) α1 < α_z < 1 and 1 < α_r < eq. (18) α2. The benchmark reaches 0.86 of
    # eq. (18)'s 1 − α1 at R = 8; the lower limit 0.6 fails if the cell barely reacted to the exit
    assert a1 < alpha_z[k] < 1.0
    assert 1.0 < alpha_r[k] < a2
    assert (1.0 - alpha_z[k]) / (1.0 - a1) > 0.6
