"""The nozzle exit (pub3 §III C–E): the lattice Boltzmann / immersed-boundary scene against pub3's estimates.

A no-slip nozzle of radius R (length 4R) continues into a free-slip strand of the same radius (length 6R; plug
inflow ū = 0.01 at the inlet plane, pressure outlet; Newtonian, TRT τ⁺ = 2, Λ = 9/4, lattice units). Studies:

1. **Cell-free flow** run to steady state: u_max in the nozzle against ū (Poiseuille: 2), the axial elongation
   rate ε̇(z) = −∂u_z/∂z on the axis through the exit, its peak, the mean elongational fluid stress
   σ̄ = η√3·mean(ε̇) over [z_peak − R, z_peak + R] (spec ``nozzle_exit.md`` §3.2; on the axis of an axisymmetric
   incompressible flow |Ṡ^elong| = √3|∂u_z/∂z|), max |u_r| (§3.3) and the transition length, against pub3's
   estimate ε̇ ≈ (u_max − ū)/(2R) (eq. 16) and σ̄ = η√3ε̇ (eq. 17 for a Newtonian fluid), transition length 2R.
2. **Centred cell** (R_c = 0.35R, neo-Hookean, ν = 0.48, µ set so that eq. 17 gives σ̄/µ = 0.25): first brought
   to its steady state in a periodic pipe with the same centre-line velocity (pub3 S2 → S4: the exit run starts
   from the nozzle-deformed cell), then carried through the exit. The axial and radial semi-axes of the inertia
   ellipsoid (second moments along z and across it), the extents and the von Mises cell stress against time and
   position; the peak axial compression α1 and peak σ_vM/µ against `roscoe.steady_elongation(σ̄/µ, 1,
   branch="compressive")` (pub3 eq. 18, a stationary upper bound on the strain).
3. **Off-centre cell** (1.5 R_c from the axis, same µ): sheared in the nozzle (against Roscoe's shear theory at
   the local Ca = G r/(2µ), pub3 method (i)), then relaxing in the plug flow of the strand; σ_vM(t) is fitted
   with σ_off + σ0 exp(−(t − t0)/τ) (spec §3.4, eq. S-62; t0: the centre passes the orifice; the fit starts when
   the whole cell is at least R past the orifice, where the cell-free flow is plug) and τ is compared with the
   small-deformation relaxation time of a Kelvin–Voigt (neo-Hookean, same fluid inside) sphere,
   τ_KV = (3η0 + 2η1)/(2µ) = 5η/(2µ), and with the same cell relaxing in fluid at rest (pub3 SI S-8).

Usage: ``.venv/bin/python benchmarks/scene_nozzle_exit.py [--quick] [--markdown docs/benchmarks.md]
[--output FILE] [--from-results FILE]``. Full run: R = 8 and 10, all studies (about 10 minutes on 2 shared
cores); ``--quick``: R = 8, the cell-free flow and the centred cell (about 1–2 minutes).
"""

from __future__ import annotations

import math
import time

import jax

jax.config.update("jax_enable_x64", True)

import _common  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jaxprint import hyperelastic, lbm, mesh, roscoe  # noqa: E402
from jaxprint import scene as sc  # noqa: E402
from jaxprint.fit._least_squares import Parameter, least_squares  # noqa: E402

SECTION = "scene_nozzle_exit"
TAU = 2.0  # τ⁺: η = (τ⁺ − ½)/3 = ½, Re = 2Rū/ν = 0.04 R
MAGIC = (
    2.25  # Λ = 9/4 (τ⁻ = 2): the resolution-independent IBM cell (docs/scenes.md, benchmarks scene_couette)
)
INLET_VELOCITY = 0.01
NOZZLE_LENGTH, STRAND_LENGTH = 4.0, 6.0  # in R
RC_OVER_R = 0.35
STRESS_RATIO = 0.25  # target σ̄/µ of eq. 17 (below the compressive existence limit 0.496)
OFFSET = 1.5  # off-centre start, in R_c
ELEMENT_SIZE = 0.2  # unit-sphere mesh h/R: 661 vertices, 2694 tetrahedra
ETA = lbm.CS2 * (TAU - 0.5)
OUTLET_MARGIN = 2.0  # analyses stop 2R before the pressure outlet (its profile is not plug: the outlet layer
# imposes a uniform density, and the axis velocity rises by ~10 % over its last ~1.5R)


def _nozzle_scene(radius: float, cells=()) -> sc.Scene:
    return sc.Scene(
        geometry="nozzle_exit",
        size=dict(
            radius=radius,
            nozzle_length=int(round(NOZZLE_LENGTH * radius)),
            strand_length=int(round(STRAND_LENGTH * radius)),
        ),
        relaxation_time=TAU,
        collision="trt",
        magic=MAGIC,
        inlet_velocity=INLET_VELOCITY,
        kernel="trilinear",
        cells=tuple(cells),
    )


def _exit_plane(radius: float) -> float:
    """z of the orifice: layer 0 is the inlet, layers 1 … L_n the nozzle; the half-way wall ends at L_n + ½."""
    return int(round(NOZZLE_LENGTH * radius)) + 0.5


def _axis_profile(u: np.ndarray) -> np.ndarray:
    """u_z on the axis, u_z(r = 0, z): the axis lies between four nodes (r² = ½); the next ring has r² = 5/2, so
    u(0) = u(r²=½) + (u(r²=½) − u(r²=5/2))/4, exact for u = a + b r² (Poiseuille near the axis)."""
    n = u.shape[1]
    i = n // 2 - 1
    inner = u[2, i : i + 2, i : i + 2, :].mean(axis=(0, 1))
    ring = [(i - 1, i), (i - 1, i + 1), (i + 2, i), (i + 2, i + 1)]
    ring += [(b, a) for a, b in ring]
    outer = np.mean([u[2, a, b, :] for a, b in ring], axis=0)
    return 1.25 * inner - 0.25 * outer


def _crossing(z: np.ndarray, values: np.ndarray, level: float) -> float:
    """First z where a decreasing profile falls below ``level`` (linear interpolation)."""
    below = np.nonzero(values < level)[0]
    k = int(below[0])
    return float(z[k - 1] + (values[k - 1] - level) / (values[k - 1] - values[k]) * (z[k] - z[k - 1]))


def analyse_flow(f, fluid: np.ndarray, radius: float) -> dict:
    """Cell-free exit flow against pub3 eqs (16)–(17) (lattice units)."""
    rho, u = lbm.macroscopic(jnp.asarray(f))
    rho, u = np.asarray(rho, float), np.asarray(u, float)
    n = u.shape[1]
    z_exit = _exit_plane(radius)
    outlet = u.shape[3] - 1
    axis = _axis_profile(u)
    z = np.arange(u.shape[3], dtype=float)
    # the developed nozzle flow just upstream of the exit: the axis maximum over the nozzle, and the local mean
    # velocity ū = mass flux/(ρ·area) over that cross-section (the fluid is weakly compressible: ū drifts by
    # ~Δρ/ρ ≈ 4 % along the nozzle, so u_max and ū are taken at the same section)
    nozzle = (z >= 1) & (z < z_exit)
    k_max = int(np.argmax(np.where(nozzle, axis, -np.inf)))
    u_max = float(axis[k_max])
    section = fluid[:, :, k_max]
    u_mean = float(np.sum(u[2, :, :, k_max] * section) / section.sum())
    # the strand: plug velocity at z_exit + 3R (free-slip surface), its flatness across the section
    k_plug = int(round(z_exit + 3 * radius))
    section_s = fluid[:, :, k_plug]
    u_plug = float(np.sum(u[2, :, :, k_plug] * section_s) / section_s.sum())
    plug_spread = float(np.ptp(u[2, :, :, k_plug][section_s]) / u_plug)
    # elongation rate on the axis, central differences (second order), in the interior only
    rate = np.full_like(axis, np.nan)
    rate[1:-1] = -(axis[2:] - axis[:-2]) / 2.0
    valid = (z >= 2) & (z <= outlet - OUTLET_MARGIN * radius)
    k = int(np.nanargmax(np.where(valid, rate, -np.inf)))
    # parabola through the discrete maximum for the peak position and value
    a, b, c = rate[k - 1], rate[k], rate[k + 1]
    shift = 0.5 * (a - c) / (a - 2 * b + c)
    z_peak = float(z[k] + shift)
    rate_peak = float(b - 0.25 * (a - c) * shift)
    # mean elongation rate over [z_peak − R, z_peak + R] = (u(z_peak − R) − u(z_peak + R))/(2R)
    window = np.interp([z_peak - radius, z_peak + radius], z, axis)
    rate_window = float((window[0] - window[1]) / (2.0 * radius))
    rate_eq16 = (u_max - u_mean) / (2.0 * radius)
    rate_eq16_nominal = INLET_VELOCITY / (2.0 * radius)  # Poiseuille u_max = 2ū at the nominal ū
    # transition length: where the axis velocity has made 5 % and 95 % (and 10–90 %) of its drop u_max → u_plug
    downstream = (z >= k_max) & (z <= outlet - OUTLET_MARGIN * radius)
    zz, uu = z[downstream], axis[downstream]
    drop = u_max - u_plug

    def length(fraction):
        return _crossing(zz, uu, u_plug + fraction * drop) - _crossing(zz, uu, u_max - fraction * drop)

    share_in_window = float((window[0] - window[1]) / drop)
    # radial velocity u_r = (u_x x + u_y y)/r over the fluid nodes
    centre = (n - 1) / 2.0
    x = (np.arange(n) - centre)[:, None, None]
    y = (np.arange(n) - centre)[None, :, None]
    r = np.sqrt(x**2 + y**2)
    u_r = np.where(fluid, (u[0] * x + u[1] * y) / r, 0.0)
    # near the exit only: the plug inflow also drives radial flow where it develops, within ~R of the inlet
    near_exit = (z >= z_exit - 2 * radius) & (z <= outlet - OUTLET_MARGIN * radius)
    inner_region = np.broadcast_to(near_exit[None, None, :], u_r.shape)
    k_r = np.unravel_index(int(np.argmax(np.abs(u_r) * inner_region)), u_r.shape)
    u_r_max = float(abs(u_r[k_r]))
    return {
        "radius": radius,
        "grid": list(fluid.shape),
        "exit_plane_z": z_exit,
        "u_max": u_max,
        "u_max_z": float(z[k_max]),
        "u_mean": u_mean,
        "u_max_over_u_mean": u_max / u_mean,
        "u_plug": u_plug,
        "plug_relative_spread": plug_spread,
        "density_drop": float(rho[n // 2, n // 2, 1] - rho[n // 2, n // 2, outlet - 1]),
        "rate_peak": rate_peak,
        "z_peak_minus_exit_over_R": (z_peak - z_exit) / radius,
        "rate_window_mean": rate_window,
        "rate_eq16": rate_eq16,
        "rate_eq16_nominal": rate_eq16_nominal,
        "rate_peak_over_eq16": rate_peak / rate_eq16,
        "rate_window_over_eq16": rate_window / rate_eq16,
        "stress_window": ETA * math.sqrt(3.0) * rate_window,
        "stress_eq17": ETA * math.sqrt(3.0) * rate_eq16,
        "stress_trouton_window": 3.0 * ETA * rate_window,
        "transition_length_5_95_over_R": length(0.05) / radius,
        "transition_length_10_90_over_R": length(0.10) / radius,
        "drop_share_in_window": share_in_window,
        "u_r_max": u_r_max,
        "u_r_max_over_u_mean": u_r_max / u_mean,
        "u_r_max_over_u_max": u_r_max / u_max,
        "u_r_max_position": {
            "z_minus_exit_over_R": (float(k_r[2]) - z_exit) / radius,
            "r_over_R": float(r[k_r[0], k_r[1], 0]) / radius,
        },
        "axis_profile": axis.tolist(),
        "axis_rate": np.nan_to_num(rate).tolist(),
    }


def cell_free_flow(radius: float, block: int = 500, tolerance: float = 1e-6, max_blocks: int = 30):
    """Run the cell-free scene from plug flow to steady state (largest change of the axis profile per block below
    ``tolerance``·ū); returns (analysis, populations)."""
    compiled = sc.compile_scene(_nozzle_scene(radius))
    state = compiled.initial_state()
    previous = None
    t0 = time.perf_counter()
    blocks = 0
    change = math.inf
    while blocks < max_blocks:
        blocks += 1
        state = compiled.run(state, block)
        axis = _axis_profile(np.asarray(lbm.macroscopic(state.f)[1]))
        if previous is not None:
            change = float(np.max(np.abs(axis - previous)))
            if change < tolerance * INLET_VELOCITY:
                break
        previous = axis
    jax.block_until_ready(state.f)
    wall = time.perf_counter() - t0
    out = analyse_flow(state.f, np.asarray(compiled.config.geometry.fluid), radius)
    out.update(steps=blocks * block, last_block_change_over_u=change / INLET_VELOCITY, wall_time_s=wall)
    return out, state.f


# ================================================================================================== cells


def _axes_along_flow(positions, geometry) -> tuple[jax.Array, jax.Array]:
    """Semi-axes of the inertia ellipsoid along the flow axis z and across it (rms of x and y):
    a_z² = 5/(2M)(Θ_xx + Θ_yy − Θ_zz) = 5⟨(z − z_c)²⟩ (pub2 eq. 26 projected on the fixed axes)."""
    theta, mass = hyperelastic.inertia_tensor(positions, geometry)
    d = jnp.diag(theta)
    sq = 5.0 / (2.0 * mass) * (jnp.sum(d) - 2.0 * d)
    return jnp.sqrt(sq[2]), jnp.sqrt(0.5 * (sq[0] + sq[1]))


@jax.jit
def _shape(positions, geometry):
    a_z, a_r = _axes_along_flow(positions, geometry)
    ext = hyperelastic.extents(positions, geometry)
    return a_z, a_r, ext, jnp.std(hyperelastic.jacobians(positions, geometry))


def _record(compiled, state, mu) -> dict:
    obs = compiled.observe(state)
    a_z, a_r, ext, spread = _shape(
        state.positions[0], jax.tree_util.tree_map(lambda x: x[0], compiled.geometry)
    )
    return {
        "step": obs["step"],
        "center": obs["center"][0],
        "von_mises_over_mu": float(obs["cell_stress"][0]) / mu,
        "semi_axes": obs["semi_axes"][0],
        "taylor_deformation": float(obs["taylor_deformation"][0]),
        "volume_ratio": float(obs["volume_ratio"][0]),
        "a_axial": float(a_z),
        "a_radial": float(a_r),
        "extents": np.asarray(ext),
        "jacobian_spread": float(spread),
    }


def _series(records: list[dict]) -> dict:
    return {
        "step": np.array([r["step"] for r in records], float),
        "center": np.array([r["center"] for r in records]),
        "von_mises_over_mu": np.array([r["von_mises_over_mu"] for r in records]),
        "semi_axes": np.array([r["semi_axes"] for r in records]),
        "taylor_deformation": np.array([r["taylor_deformation"] for r in records]),
        "volume_ratio": np.array([r["volume_ratio"] for r in records]),
        "a_axial": np.array([r["a_axial"] for r in records]),
        "a_radial": np.array([r["a_radial"] for r in records]),
        "extents": np.array([r["extents"] for r in records]),
        "jacobian_spread": np.array([r["jacobian_spread"] for r in records]),
    }


def _cell(radius_cell: float, mu: float, center) -> sc.CellSpec:
    return sc.CellSpec(
        center=tuple(float(v) for v in center),
        radius=radius_cell,
        shear_modulus=mu,
        element_size=ELEMENT_SIZE,
    )


def pipe_prerun(radius: float, radius_cell: float, mu: float, offset: float, u_max: float, steps: int):
    """The cell brought to its nozzle state in a periodic pipe (body force G = 4ηu_max/R²; pub3 S2)."""
    n = 2 * int(math.ceil(radius)) + 2
    centre = (n - 1) / 2.0
    length = int(round(8 * radius_cell))
    force = 4.0 * ETA * u_max / radius**2
    s = sc.Scene(
        geometry="pipe",
        size=dict(radius=radius, length=length),
        relaxation_time=TAU,
        collision="trt",
        magic=MAGIC,
        body_force=(0.0, 0.0, force),
        kernel="trilinear",
        cells=(_cell(radius_cell, mu, (centre + offset, centre, 0.5 * length)),),
    )
    compiled = sc.compile_scene(s)
    state = compiled.initial_state()
    block = max(steps // 20, 1)
    history = []
    t0 = time.perf_counter()
    for _ in range(20):
        state = compiled.run(state, block)
        history.append(_record(compiled, state, mu))
    wall = time.perf_counter() - t0
    series = _series(history)
    _, u = lbm.macroscopic(state.f)
    u_axis = float(_axis_profile(np.asarray(u, float)).mean())
    last = history[-1]
    r_now = float(np.hypot(last["center"][0] - centre, last["center"][1] - centre))
    out = {
        "steps": block * 20,
        "body_force": force,
        "pipe_length": length,
        "u_axis_with_cell": u_axis,
        "radial_position": r_now,
        "von_mises_over_mu": last["von_mises_over_mu"],
        "von_mises_change_last_tenth": float(
            series["von_mises_over_mu"][-1] - series["von_mises_over_mu"][-3]
        ),
        "taylor_deformation": last["taylor_deformation"],
        "semi_axes": last["semi_axes"].tolist(),
        "a_axial": last["a_axial"],
        "a_radial": last["a_radial"],
        "volume_ratio": last["volume_ratio"],
        "wall_time_s": wall,
        "history_von_mises_over_mu": series["von_mises_over_mu"].tolist(),
    }
    return out, np.asarray(state.positions[0]), np.asarray(last["center"])


def exit_run(
    radius, radius_cell, mu, positions, center, f0, max_steps: int, block: int, capture_plane: float
):
    """Carry the pre-deformed cell from z_exit − 1.5R through the exit until its centre is 2R before the outlet;
    also returns the vertex positions when the centre first passes ``capture_plane``."""
    z_exit = _exit_plane(radius)
    start = np.array([center[0], center[1], z_exit - 1.5 * radius])
    scene = _nozzle_scene(radius, cells=(_cell(radius_cell, mu, start),))
    compiled = sc.compile_scene(scene)
    outlet = compiled.config.shape[2] - 1
    z_end = outlet - OUTLET_MARGIN * radius
    y = jnp.asarray(positions - center + start)[None]
    dtype = compiled.initial_state().positions.dtype
    state = sc.SceneState(jnp.asarray(f0), y.astype(dtype), jnp.asarray(0, jnp.int32))
    records = [_record(compiled, state, mu)]
    captured = None
    t0 = time.perf_counter()
    while records[-1]["center"][2] < z_end and records[-1]["step"] < max_steps:
        state = compiled.run(state, block)
        records.append(_record(compiled, state, mu))
        if captured is None and records[-1]["center"][2] >= capture_plane:
            captured = np.asarray(state.positions[0])
    wall = time.perf_counter() - t0
    return _series(records), wall, captured


def relaxation_fit(t, s, tau_guess: float) -> dict:
    """σ(t) = σ_off + σ0 exp(−t/τ) (spec §3.4, S-62), with t measured from t0; least squares (LM) with the
    Gauss–Newton standard errors."""
    t = jnp.asarray(t, float)
    s = jnp.asarray(s, float)

    def residual(p, data):
        tt, ss = data
        return p["offset"] + p["amplitude"] * jnp.exp(-tt / p["tau"]) - ss

    amplitude0 = max(float(s[0] - s[-1]), 1e-6)
    fit = least_squares(
        residual,
        [Parameter("offset", "identity"), Parameter("amplitude", "log"), Parameter("tau", "log")],
        {"offset": float(s[-1]) * 0.5, "amplitude": amplitude0, "tau": tau_guess},
        (t, s),
        profile=False,
    )
    return {
        "tau": fit.params["tau"],
        "tau_stderr": fit.stderr["tau"],
        "offset": fit.params["offset"],
        "amplitude": fit.params["amplitude"],
        "rms_residual": float(np.sqrt(fit.rss / fit.n_points)),
        "points": fit.n_points,
        "converged": fit.converged,
    }


def quiescent_relaxation(radius_cell: float, mu: float, positions, steps: int) -> dict:
    """The same cell, released from ``positions`` in a periodic box of fluid at rest (pub3 SI S-8)."""
    side = int(round(7 * radius_cell))
    s = sc.Scene(
        geometry="box",
        size=dict(shape=[side, side, side]),
        relaxation_time=TAU,
        collision="trt",
        magic=MAGIC,
        kernel="trilinear",
        cells=(_cell(radius_cell, mu, (0.5 * (side - 1),) * 3),),
    )
    compiled = sc.compile_scene(s)
    state = compiled.initial_state()
    centroid = positions.mean(axis=0)
    y = jnp.asarray(positions - centroid + 0.5 * (side - 1))[None].astype(state.positions.dtype)
    state = sc.SceneState(state.f, y, state.step)
    block = max(steps // 40, 1)
    records = [_record(compiled, state, mu)]
    for _ in range(40):
        state = compiled.run(state, block)
        records.append(_record(compiled, state, mu))
    series = _series(records)
    tau_kv = 2.5 * ETA / mu
    fit = relaxation_fit(series["step"], series["von_mises_over_mu"], tau_kv)
    return {
        "box": side,
        "steps": block * 40,
        "fit": fit,
        "tau_over_tau_kv": fit["tau"] / tau_kv,
        "step": series["step"].tolist(),
        "von_mises_over_mu": series["von_mises_over_mu"].tolist(),
    }


def _passing_time(step, z, plane: float) -> float:
    k = int(np.nonzero(z >= plane)[0][0])
    return float(step[k - 1] + (plane - z[k - 1]) / (z[k] - z[k - 1]) * (step[k] - step[k - 1]))


def analyse_cell(series: dict, radius: float, radius_cell: float, mu: float, a0, ext0) -> dict:
    """Peak exit deformation and the relaxation fit of one exit run."""
    z_exit = _exit_plane(radius)
    step, z = series["step"], series["center"][:, 2]
    s = series["von_mises_over_mu"]
    alpha_axial = series["a_axial"] / a0[0]
    alpha_radial = series["a_radial"] / a0[1]
    extent_axial = series["extents"][:, 2] / ext0[2]
    extent_radial = np.maximum(series["extents"][:, 0], series["extents"][:, 1]) / max(ext0[0], ext0[1])
    t0 = _passing_time(step, z, z_exit)
    k_peak = int(np.argmax(s))
    # the exit's own stress maximum: over centre positions z_exit … z_exit + 1.5R (in a confined nozzle the
    # nozzle's bullet-shaped deformation can carry a larger von Mises stress than the exit)
    local = (z >= z_exit) & (z <= z_exit + 1.5 * radius)
    k_local = int(np.nonzero(local)[0][np.argmax(s[local])])
    k_alpha = int(np.argmin(alpha_axial))
    # which sorted semi-axis is the axial one at the peak (a1 <= a2 <= a3 from cell_observables)
    axes_peak = series["semi_axes"][k_alpha]
    axial_index = int(np.argmin(np.abs(axes_peak - series["a_axial"][k_alpha])))
    k_before = int(np.nonzero(z >= z_exit - radius)[0][0])  # centre one R upstream of the orifice
    # relaxation fit: from when the cell's rear is R past the orifice (plug flow) to the end of the run
    fit_start = z_exit + radius + radius_cell
    sel = z >= fit_start
    tau_kv = 2.5 * ETA / mu
    enough = np.count_nonzero(sel) >= 6
    fit = relaxation_fit(step[sel] - t0, s[sel], tau_kv) if enough else None
    deformation = series["taylor_deformation"]
    fit_d = relaxation_fit(step[sel] - t0, deformation[sel], tau_kv) if enough else None
    return {
        "t0": t0,
        "steps": int(step[-1]),
        "peak_von_mises_over_mu": float(s[k_peak]),
        "peak_von_mises_z_minus_exit_over_R": float((z[k_peak] - z_exit) / radius),
        "exit_peak_von_mises_over_mu": float(s[k_local]),
        "exit_peak_von_mises_z_minus_exit_over_R": float((z[k_local] - z_exit) / radius),
        "peak_alpha_axial": float(alpha_axial[k_alpha]),
        "peak_alpha_radial": float(alpha_radial[k_alpha]),
        "peak_alpha_z_minus_exit_over_R": float((z[k_alpha] - z_exit) / radius),
        "peak_extent_axial": float(np.min(extent_axial)),
        "peak_extent_radial": float(np.max(extent_radial)),
        "axial_is_semi_axis_index": axial_index,
        "semi_axes_at_peak": axes_peak.tolist(),
        "before_exit": {
            "von_mises_over_mu": float(s[k_before]),
            "alpha_axial": float(alpha_axial[k_before]),
            "alpha_radial": float(alpha_radial[k_before]),
            "taylor_deformation": float(series["taylor_deformation"][k_before]),
        },
        "exit_over_nozzle_stress": float(s[k_local] / s[k_before]),
        "start_von_mises_over_mu": float(s[0]),
        "end_von_mises_over_mu": float(s[-1]),
        "fit": fit,
        "fit_window": {"from_z_minus_exit_over_R": (fit_start - z_exit) / radius, "points": int(sel.sum())},
        "tau_over_tau_kv": None if fit is None else fit["tau"] / tau_kv,
        "fit_taylor_deformation": fit_d,
        "tau_deformation_over_tau_kv": None if fit_d is None else fit_d["tau"] / tau_kv,
        "jacobian_spread_start_end": [
            float(series["jacobian_spread"][0]),
            float(series["jacobian_spread"][-1]),
        ],
        "max_volume_change": float(np.max(np.abs(series["volume_ratio"] - 1.0))),
        "time_series": {
            "step": step.tolist(),
            "z_minus_exit_over_R": ((z - z_exit) / radius).tolist(),
            "radial_position": np.hypot(
                series["center"][:, 0] - 0.5 * (2 * int(math.ceil(radius)) + 1),
                series["center"][:, 1] - 0.5 * (2 * int(math.ceil(radius)) + 1),
            ).tolist(),
            "von_mises_over_mu": s.tolist(),
            "alpha_axial": alpha_axial.tolist(),
            "alpha_radial": alpha_radial.tolist(),
            "taylor_deformation": series["taylor_deformation"].tolist(),
        },
    }


def run_resolution(radius: float, quick: bool = False) -> dict:
    """All studies at one nozzle radius; ``quick``: the cell-free flow (looser steady-state test) and the
    centred cell only."""
    t_start = time.perf_counter()
    flow, f = cell_free_flow(radius, tolerance=1e-5 if quick else 1e-6)
    radius_cell = RC_OVER_R * radius
    mu = flow["stress_eq17"] / STRESS_RATIO
    tau_kv = 2.5 * ETA / mu
    ratio_measured = flow["stress_window"] / mu
    theory = roscoe.steady_elongation(STRESS_RATIO, 1.0, branch="compressive")
    theory_measured = roscoe.steady_elongation(ratio_measured, 1.0, branch="compressive")
    unit = mesh.default_sphere(ELEMENT_SIZE)
    reference = mesh.scaled(unit, radius_cell)
    a_z0, a_r0, ext0, _ = _shape(jnp.asarray(reference.points), mesh.reference_geometry(reference))
    a0 = (float(a_z0), float(a_r0))
    ext0 = np.asarray(ext0)
    prerun_steps = int(round(5 * 1.1 * tau_kv))  # ~5 relaxation times of the IBM cell (τ ≈ 1.1 τ_KV)
    block = max(int(round(2.5 * radius)), 5)
    cells = {}
    studies = [("centred", 0.0)] + ([] if quick else [("off_centre", OFFSET * radius_cell)])
    for name, offset in studies:
        pre, positions, center = pipe_prerun(radius, radius_cell, mu, offset, flow["u_max"], prerun_steps)
        fit_start = _exit_plane(radius) + radius + radius_cell
        series, wall, start_shape = exit_run(
            radius,
            radius_cell,
            mu,
            positions,
            center,
            f,
            max_steps=int(40 * radius / INLET_VELOCITY),
            block=block,
            capture_plane=fit_start,
        )
        result = analyse_cell(series, radius, radius_cell, mu, a0, ext0)
        result.update(nozzle_state=pre, exit_wall_time_s=wall, offset=offset)
        if name == "off_centre":
            # pub3 method (i): Roscoe shear at the local undisturbed fluid stress σ_f = G r/2
            r_pre = pre["radial_position"]
            ca = pre["body_force"] * r_pre / (2.0 * mu)
            shear = roscoe.steady_shear(ca, 1.0, 1.0)
            result["roscoe_shear"] = {
                "capillary_number": ca,
                "taylor_deformation": float(shear.taylor_deformation),
                "von_mises_over_mu": float(shear.von_mises),
            }
            # the shape at the start of the fit released in fluid at rest (pub3 SI S-8)
            result["quiescent"] = quiescent_relaxation(radius_cell, mu, start_shape, int(round(5 * tau_kv)))
        cells[name] = result
    affine = None
    if not quick:
        # reference: an undeformed-mesh sphere compressed affinely (α_z = 0.92, volume kept) released at rest —
        # the IBM cell's relaxation without any flow history
        points = np.asarray(reference.points)
        stretch = np.array([0.92**-0.5, 0.92**-0.5, 0.92])
        affine = quiescent_relaxation(radius_cell, mu, points * stretch, int(round(5 * tau_kv)))
    return {
        "radius": radius,
        "radius_cell": radius_cell,
        "shear_modulus": mu,
        "viscosity": ETA,
        "tau_kv": tau_kv,
        "reynolds": 2 * radius * INLET_VELOCITY / ETA,
        "deborah_kv": tau_kv * flow["rate_eq16"],
        "stress_ratio_eq17": STRESS_RATIO,
        "stress_ratio_measured": ratio_measured,
        "flow": flow,
        "theory_eq18": _elongation(theory),
        "theory_eq18_measured_stress": _elongation(theory_measured),
        "cells": cells,
        "quiescent_affine": affine,
        "wall_time_s": time.perf_counter() - t_start,
    }


def _elongation(state) -> dict:
    return {
        "alpha_axial": float(state.stretches[0]),
        "alpha_radial": float(state.stretches[1]),
        "von_mises_over_mu": float(state.von_mises),
        "limit": float(state.limit),
    }


def measure(quick: bool) -> dict:
    radii = [8.0] if quick else [8.0, 10.0]
    load_start = _common.load_average()
    cases = [run_resolution(r, quick) for r in radii]
    return {
        "machine": _common.machine_info((*_common.MACHINE_KEYS, "load_average"), load_average=load_start),
        "load_average_end": _common.load_average(),
        "setup": {
            "tau_plus": TAU,
            "magic": MAGIC,
            "viscosity": ETA,
            "inlet_velocity": INLET_VELOCITY,
            "nozzle_length_over_R": NOZZLE_LENGTH,
            "strand_length_over_R": STRAND_LENGTH,
            "radius_cell_over_R": RC_OVER_R,
            "stress_ratio_eq17": STRESS_RATIO,
            "offset_over_radius_cell": OFFSET,
            "element_size": ELEMENT_SIZE,
            "kernel": "trilinear",
            "lb_dtype": "float32",
        },
        "cases": cases,
        "quick": quick,
    }


# ================================================================================================ markdown


def _pct(x: float) -> str:
    return f"{100 * (x - 1):+.1f} %"


def _fmt(x, spec=".3f") -> str:
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


def markdown(results: dict) -> str:
    m = results["machine"]
    s = results["setup"]
    quick = results["quick"]
    lines = [
        "## Nozzle exit: the scene against pub3's estimates (`benchmarks/scene_nozzle_exit.py`)",
        "",
        _common.generated_note(SECTION, m["date"], quick, numbers="every number (and the time series) is in"),
        "",
        f"**Machine.** {m['cpu_model']}, {m['cpus_available']} cores, load {m['load_average']} at the start and "
        f"{results.get('load_average_end')} at the end (shared), JAX {m['jax']} on `{m['backend']}`, LB float32, "
        "cells float64. No timing is compared here; the wall times are in the JSON.",
        "",
        f"**Problem.** No-slip nozzle of radius R (length {s['nozzle_length_over_R']:g}R) into a free-slip strand "
        f"of the same radius (length {s['strand_length_over_R']:g}R), plug inflow ū = {s['inlet_velocity']:g}, "
        f"pressure outlet, Newtonian, TRT τ⁺ = {s['tau_plus']:g} (η = {s['viscosity']:g}), Λ = 9/4, lattice "
        f"units. Cells: neo-Hookean, ν = 0.48, R_c = {s['radius_cell_over_R']:g}R, mesh h = {s['element_size']:g} "
        f"(661 vertices), trilinear kernel, µ such that eq. 17 gives σ̄/µ = {s['stress_ratio_eq17']:g}; each cell "
        "is first brought to its nozzle state in a periodic pipe with the same centre-line velocity (5.5 τ_KV), "
        f"then started 1.5R before the orifice (centred, and {s['offset_over_radius_cell']:g}R_c off the axis).",
        "",
        "**Cell-free flow** (ε̇ = −∂u_z/∂z on the axis; eq. 16: ε̇ = (u_max − ū)/(2R) with u_max and ū measured "
        "in the same section just upstream of the orifice; σ̄ = η√3·ε̇ averaged over [z_peak − R, z_peak + R], "
        "eq. 17: η√3 times eq. 16; u_r searched from 2R before the orifice on):",
        "",
        "| R | grid | Re | steps | u_max/ū | plug spread | ε̇ peak / eq. 16 | peak at (z − z_exit)/R | window mean / "
        "eq. 16 | σ̄ / eq. 17 | 5–95 % length | 10–90 % length | drop inside window | max\\|u_r\\|/ū | "
        "max\\|u_r\\|/u_max | at (z−z_exit)/R, r/R |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in results["cases"]:
        f = c["flow"]
        p = f["u_r_max_position"]
        lines.append(
            f"| {c['radius']:g} | {'×'.join(map(str, f['grid']))} | {c['reynolds']:.2f} | {f['steps']} | "
            f"{f['u_max_over_u_mean']:.3f} | {100 * f['plug_relative_spread']:.2f} % | "
            f"{f['rate_peak_over_eq16']:.3f} | {f['z_peak_minus_exit_over_R']:+.3f} | "
            f"{f['rate_window_over_eq16']:.3f} | {f['stress_window'] / f['stress_eq17']:.3f} | "
            f"{f['transition_length_5_95_over_R']:.2f}R | {f['transition_length_10_90_over_R']:.2f}R | "
            f"{100 * f['drop_share_in_window']:.1f} % | {f['u_r_max_over_u_mean']:.3f} | "
            f"{f['u_r_max_over_u_max']:.3f} | {p['z_minus_exit_over_R']:+.2f}, {p['r_over_R']:.2f} |"
        )
    lines += [
        "",
        "**Centred cell through the exit** (α = semi-axis of the inertia ellipsoid along (z) / across (r) the "
        "axis over the undeformed mesh's; 'extent' = pub3's l/(2R_c); 'nozzle' = centre 1R before the orifice; "
        'theory: `roscoe.steady_elongation(σ̄/µ, 1, branch="compressive")`, pub3 eq. 18, at eq. 17\'s σ̄/µ and, '
        "in brackets, at the measured one):",
        "",
        "| R | R_c | µ | τ_KV ε̇ | nozzle σ_vM/µ, α_z, α_r, D | exit peak σ_vM/µ (at (z−z_exit)/R) | eq. 18 "
        "σ_vM/µ | peak α_z (at) | eq. 18 α_z | peak α_r | eq. 18 α_r | (1 − α_z)/(1 − α_z eq. 18) | "
        "extent z, r |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in results["cases"]:
        k = c["cells"]["centred"]
        b = k["before_exit"]
        th, tm = c["theory_eq18"], c["theory_eq18_measured_stress"]
        lines.append(
            f"| {c['radius']:g} | {c['radius_cell']:g} | {c['shear_modulus']:.3g} | {c['deborah_kv']:.2f} | "
            f"{b['von_mises_over_mu']:.3f}, {b['alpha_axial']:.3f}, {b['alpha_radial']:.3f}, "
            f"{b['taylor_deformation']:.3f} | {k['exit_peak_von_mises_over_mu']:.3f} "
            f"({k['exit_peak_von_mises_z_minus_exit_over_R']:+.2f}) | {th['von_mises_over_mu']:.3f} "
            f"({tm['von_mises_over_mu']:.3f}) | {k['peak_alpha_axial']:.3f} "
            f"({k['peak_alpha_z_minus_exit_over_R']:+.2f}) | {th['alpha_axial']:.3f} ({tm['alpha_axial']:.3f}) | "
            f"{k['peak_alpha_radial']:.3f} | {th['alpha_radial']:.3f} ({tm['alpha_radial']:.3f}) | "
            f"{(1 - k['peak_alpha_axial']) / (1 - th['alpha_axial']):.2f} "
            f"({(1 - k['peak_alpha_axial']) / (1 - tm['alpha_axial']):.2f}) | "
            f"{k['peak_extent_axial']:.3f}, {k['peak_extent_radial']:.3f} |"
        )
    full = [c for c in results["cases"] if "off_centre" in c["cells"]]
    if full:
        lines += [
            "",
            "**Off-centre cell and relaxation** (fit σ_vM/µ = σ_off + σ0 exp(−(t − t0)/τ), spec §3.4; t0 = the "
            "centre passes the orifice; fitted from when the cell's rear is R past the orifice, where the "
            "cell-free flow is plug, to 2R before the outlet; τ_D: the same fit of the Taylor deformation; "
            "τ_KV = 5η/(2µ); 'at rest': the shape at the start of the fit released in a periodic box of fluid at "
            "rest (pub3 SI S-8); 'affine': an undeformed mesh compressed affinely to α_z = 0.92 released at "
            "rest):",
            "",
            "| R | r/R in nozzle | local Ca | D (Roscoe) | σ_vM/µ (Roscoe) | τ/τ_KV strand | σ_off/µ | τ_D/τ_KV "
            "| τ/τ_KV at rest (σ_off/µ) | τ/τ_KV affine (σ_off/µ) | τ/τ_KV centred, strand (σ_off/µ) | "
            "std J start → end | max \\|V/V0 − 1\\| |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for c in full:
            k = c["cells"]["off_centre"]
            cen = c["cells"]["centred"]
            pre = k["nozzle_state"]
            rs = k["roscoe_shear"]
            fit = k["fit"] or {}
            q = k["quiescent"]
            a = c["quiescent_affine"]
            cfit = cen["fit"] or {}
            js = k["jacobian_spread_start_end"]
            lines.append(
                f"| {c['radius']:g} | {pre['radial_position'] / c['radius']:.3f} | {rs['capillary_number']:.3f} | "
                f"{pre['taylor_deformation']:.3f} ({rs['taylor_deformation']:.3f}) | "
                f"{pre['von_mises_over_mu']:.3f} ({rs['von_mises_over_mu']:.3f}) | {_fmt(k['tau_over_tau_kv'])} | "
                f"{_fmt(fit.get('offset'))} | {_fmt(k['tau_deformation_over_tau_kv'])} | "
                f"{q['tau_over_tau_kv']:.3f} ({q['fit']['offset']:.3f}) | "
                f"{a['tau_over_tau_kv']:.3f} ({a['fit']['offset']:.3f}) | {_fmt(cen['tau_over_tau_kv'])} "
                f"({_fmt(cfit.get('offset'))}) | {js[0]:.4f} → {js[1]:.4f} | "
                f"{max(k['max_volume_change'], cen['max_volume_change']):.4f} |"
            )
    lines += ["", _reading(results), ""]
    return "\n".join(lines)


def _reading(results: dict) -> str:
    c = results["cases"][-1]
    f = c["flow"]
    k = c["cells"]["centred"]
    th = c["theory_eq18"]
    text = (
        f"**Reading (R = {c['radius']:g}).** Cell-free: the nozzle carries the Poiseuille profile "
        f"(u_max/ū = {f['u_max_over_u_mean']:.3f}) and the strand a plug; the axial deceleration peaks "
        f"{f['z_peak_minus_exit_over_R']:+.2f}R from the orifice at {f['rate_peak_over_eq16']:.2f}× pub3's eq. 16, "
        f"and its mean over the 2R window is {_pct(f['rate_window_over_eq16'])} off eq. 16 "
        f"(σ̄ {_pct(f['stress_window'] / f['stress_eq17'])} off eq. 17): eq. 16 is the mean rate over the "
        f"transition, not the peak, and the 2R window holds {100 * f['drop_share_in_window']:.0f} % of the "
        f"velocity drop (5–95 % of it over {f['transition_length_5_95_over_R']:.2f}R; pub3: ≈ 2R). "
        f"max|u_r| = {f['u_r_max_over_u_max']:.3f} u_max (pub3: ≈ 0.10). Centred cell: in the nozzle it is a "
        f"bullet (σ_vM/µ = {k['before_exit']['von_mises_over_mu']:.2f}, yet an inertia ellipsoid of D = "
        f"{k['before_exit']['taylor_deformation']:.3f}); across the exit it is compressed axially and stretched "
        f"radially to α_z = {k['peak_alpha_axial']:.3f} (eq. 18: {th['alpha_axial']:.3f}) and α_r = "
        f"{k['peak_alpha_radial']:.3f} (eq. 18: {th['alpha_radial']:.3f}): the stationary theory overestimates the "
        f"strain ({(1 - k['peak_alpha_axial']) / (1 - th['alpha_axial']):.2f} of its 1 − α_z is reached), as pub3 "
        f"says, since the cell (τ_KV ε̇ = {c['deborah_kv']:.2f}) lags the flow: its peak is "
        f"{k['peak_alpha_z_minus_exit_over_R'] - f['z_peak_minus_exit_over_R']:.2f}R behind the flow's. The "
        f"von Mises stress is not a clean test of eq. 18 at this confinement (R_c = {RC_OVER_R:g}R): the nozzle's "
        f"bullet deformation already gives σ_vM/µ = {k['before_exit']['von_mises_over_mu']:.2f}, and the exit "
        f"peak ({k['exit_peak_von_mises_over_mu']:.2f}) is a local maximum after a dip, not pub3's rise "
        "(0.9 → 1.3 kPa at R_c = 0.16R). In cell_observables' sorted semi_axes (a1 <= a2 <= a3) the axial one is "
        f"a{k['axial_is_semi_axis_index'] + 1} at the exit peak."
    )
    if "off_centre" in c["cells"]:
        o = c["cells"]["off_centre"]
        a = c["quiescent_affine"]
        text += (
            f" Off-centre cell: its stress falls through the exit (no peak) and relaxes in the strand with "
            f"τ = {_fmt(o['tau_over_tau_kv'], '.2f')} τ_KV (at rest from the same shape "
            f"{o['quiescent']['tau_over_tau_kv']:.2f} τ_KV; an affinely compressed fresh mesh "
            f"{a['tau_over_tau_kv']:.2f} τ_KV), where τ_KV = (3η0 + 2η1)/(2µ) = 5η/(2µ) is the small-strain "
            "relaxation time of a Kelvin–Voigt sphere holding the same fluid (the sphere limit of Roscoe's "
            "balance: elastic stress 5η(E − ė) against the interior's 2ηė, whose steady form is eq. 18's linear "
            "regime 1 − α_z = τ_KV ε̇). The cell does not relax to zero stress: the fit's offset σ_off ≈ "
            f"{_fmt((o['fit'] or {}).get('offset'), '.2f')}µ is a locked-in mesh-scale distortion. A fresh mesh "
            "has J = 1 in every element and relaxes almost to zero (the affine row); after the nozzle pre-run the "
            f"element Jacobians scatter with a standard deviation of {o['jacobian_spread_start_end'][0]:.3f}, "
            f"which relaxes only to {o['jacobian_spread_start_end'][1]:.3f} by the end of the run. The mesh "
            f"(h = {ELEMENT_SIZE:g}R_c = {ELEMENT_SIZE * c['radius_cell']:.2f}Δx) is finer than the lattice, and the "
            "interpolated velocity is not divergence-free at the kernel scale, so it compresses some elements "
            "and inflates others; the kernel smooths the resulting sub-lattice forces away, so the fluid cannot "
            "undo them. The same contribution probably inflates the centred cell's in-nozzle σ_vM (larger at "
            "the coarser R_c, with D ≈ 0.01), so σ_vM after a long run is a resolution-dependent quantity here; "
            "the semi-axes (integrals over the whole cell) are far less sensitive."
        )
    return text


def main(argv=None) -> int:
    return _common.script_main(__doc__, SECTION, measure, markdown, argv)


if __name__ == "__main__":
    raise SystemExit(main())
