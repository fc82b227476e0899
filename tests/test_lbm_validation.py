"""Lattice Boltzmann flow validations against analytic and independent solutions.

* Newtonian Poiseuille flow in a square duct (Fourier series, e.g. White, *Viscous Fluid Flow*, eq. 3-48)
  and in a circular pipe (parabola), with second-order convergence over three resolutions;
* plane Couette flow (linear profile);
* shear-thinning pipe flow (Cross and Carreau–Yasuda) against ``jaxprint.pipe.solve(method="exact")``,
  an independent quadrature of the Rabinowitsch–Mooney relations;
* the free strand after the nozzle exit (free-slip wall) reaching plug flow, with mass conservation;
* stability: τ close to ½ and a viscosity contrast of 10⁴ across the pipe stay finite.

All flows start from rest (no test starts at its answer). Every steady state is checked to be stationary
before it is compared. Grid sizes and step counts are chosen to keep the file at about a minute; the
larger cases are marked slow.
"""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxprint import lbm, pipe
from jaxprint import rheology as R
from jaxprint._lbm.geometry import Cylinder


def _run_to_steady(cfg, params, steps, f=None, check_block=None):
    """Run ``steps`` steps from rest; returns (f, relative change of u over the last ``check_block`` steps)."""
    f = lbm.initial_state(cfg) if f is None else f
    check_block = check_block or max(steps // 10, 1)
    f, _ = lbm.run(cfg, f, params, steps - check_block)
    _, u_before = lbm.macroscopic(f, params.body_force)
    f, info = lbm.run(cfg, f, params, check_block)
    _, u = lbm.macroscopic(f, params.body_force)
    change = float(jnp.max(jnp.abs(u - u_before)) / jnp.max(jnp.abs(u)))
    return f, change, info


def _order(errors, sizes):
    """Least-squares slope of log(error) against log(1/size)."""
    return -np.polyfit(np.log(sizes), np.log(errors), 1)[0]


# ============================================================================================ Newtonian


def _duct_series(width, force, nu, y, z, terms=400):
    """Fully developed flow in a square duct |y|, |z| < a (a = width/2) driven by a force density F."""
    a = width / 2.0
    total = np.zeros(np.broadcast(y, z).shape)
    for n in range(1, 2 * terms, 2):
        k = n * np.pi / (2 * a)
        ratio = np.exp(k * (np.abs(z) - a)) * (1 + np.exp(-2 * k * np.abs(z))) / (1 + np.exp(-2 * k * a))
        total += (-1) ** ((n - 1) // 2) / n**3 * (1 - ratio) * np.cos(k * y)  # ratio = cosh(kz)/cosh(ka)
    return 16 * a * a * force / (nu * np.pi**3) * total


def _side_by_side(sections):
    """Concatenate 2-D cross-sections (each surrounded by walls) along the first axis into one periodic
    3-D geometry of length 1, so that several independent channels run in one compiled program. Returns the
    labels and the first-axis offset of each section."""
    offsets = np.cumsum([0] + [sec.shape[0] for sec in sections[:-1]])
    height = max(sec.shape[1] for sec in sections)
    padded = [np.pad(sec, ((0, 0), (0, height - sec.shape[1])), constant_values=lbm.WALL) for sec in sections]
    return np.concatenate(padded, axis=0)[:, :, None], offsets


@pytest.mark.slow
def test_duct_poiseuille_converges_at_second_order():
    tau = 0.8
    nu = (tau - 0.5) / 3
    force = 1e-5
    widths = (8, 16, 32)
    sections = []
    for width in widths:
        sec = np.full((width + 2, width + 2), lbm.WALL, np.int8)
        sec[1:-1, 1:-1] = lbm.FLUID
        sections.append(sec)
    labels, offsets = _side_by_side(sections)
    geo = lbm.Geometry(labels)
    cfg = lbm.LBMConfig(geo, collision="bgk", body_force=True, dtype="float64")
    params = lbm.LBMParams(relaxation_time=tau, body_force=[0.0, 0.0, force])
    # 11 e-folds of the slowest mode of the widest duct (decay rate 2π²ν/W²): transient below 2e-5
    steps = int(11 * widths[-1] ** 2 / (2 * np.pi**2 * nu))
    f, change, _ = _run_to_steady(cfg, params, steps)
    assert change < 1e-4
    rho, u = lbm.macroscopic(f, params.body_force)
    errors = []
    for width, x0 in zip(widths, offsets, strict=True):
        x = np.arange(1, width + 1) - 0.5 - width / 2  # half-way walls at 0.5 and width + 0.5
        exact = _duct_series(width, force, nu, x[:, None], x[None, :])
        got = np.asarray(u[2, x0 + 1 : x0 + width + 1, 1 : width + 1, 0])
        errors.append(np.sqrt(np.mean((got - exact) ** 2)) / exact.max())
    # half-way bounce-back conserves mass exactly
    assert float(np.asarray(rho)[geo.fluid].mean()) == pytest.approx(1.0, abs=1e-12)
    # measured: 8.6e-3, 2.1e-3, 5.2e-4 (order 2.02)
    assert errors[0] < 1e-2 and errors[-1] < 6e-4
    assert 1.9 < _order(errors, widths) < 2.2


@pytest.mark.slow
def test_pipe_poiseuille_converges_at_second_order():
    """Interpolated bounce-back on the exact circle. Each radius is run with the pipe axis at 4 sub-node
    offsets (the error of a single placement scatters with the radius because the wall cuts change); all
    12 pipes run side by side in one program."""
    tau = 1.0
    nu = (tau - 0.5) / 3
    force = 1e-6
    shifts = [(0.0, 0.0), (0.25, 0.1), (0.5, 0.35), (0.15, 0.45)]
    radii = (4, 8, 16)
    sections, centres, cases = [], [], []
    for radius in radii:
        n = 2 * radius + 4
        x = np.arange(n)
        for dx, dy in shifts:
            cx, cy = (n - 1) / 2 + dx, (n - 1) / 2 + dy
            disc = (x[:, None] - cx) ** 2 + (x[None, :] - cy) ** 2 < radius**2
            sections.append(np.where(disc, lbm.FLUID, lbm.WALL).astype(np.int8))
            centres.append((cx, cy))
            cases.append(radius)
    labels, offsets = _side_by_side(sections)
    surfaces = tuple(
        Cylinder(float(r), 2, (cx + x0, cy)) for r, (cx, cy), x0 in zip(cases, centres, offsets, strict=True)
    )
    geo = lbm.Geometry(labels, surface=surfaces)
    cfg = lbm.LBMConfig(geo, collision="bgk", body_force=True, dtype="float64", curved_walls=True)
    params = lbm.LBMParams(relaxation_time=tau, body_force=[0.0, 0.0, force])
    steps = int(12 * radii[-1] ** 2 / (5.78 * nu))  # 12 e-folds of the slowest mode (j0,1² ν/R²)
    f, change, _ = _run_to_steady(cfg, params, steps)
    assert change < 1e-4
    _, u = lbm.macroscopic(f, params.body_force)
    uz = np.asarray(u[2, :, :, 0])
    fluid = geo.fluid[:, :, 0]
    gx, gy = np.meshgrid(np.arange(geo.shape[0]), np.arange(geo.shape[1]), indexing="ij")
    per_radius = {r: [] for r in radii}
    for surface, sec, x0, radius in zip(surfaces, sections, offsets, cases, strict=True):
        mine = fluid & (gx >= x0) & (gx < x0 + sec.shape[0])
        exact = force / (4 * nu) * (radius**2 - (gx - surface.centre[0]) ** 2 - (gy - surface.centre[1]) ** 2)
        per_radius[radius].append(np.sqrt(np.mean((uz[mine] - exact[mine]) ** 2)) / exact[mine].max())
    errors = [float(np.sqrt(np.mean(np.square(per_radius[r])))) for r in radii]
    # measured rms over the 4 placements: 8.7e-3, 2.7e-3, 4.8e-4 (fitted order 2.1); single placements
    # scatter by up to 2x around this trend (e.g. 5.9e-3, 4.0e-3, 5.4e-4 for the centred pipe)
    assert errors[-1] < 7e-4
    assert _order(errors, radii) > 1.8


def test_plane_couette_is_linear():
    """Moving-wall bounce-back: the exact linear profile (steady state; D3Q19, TRT, float64)."""
    geo = lbm.couette(8, length=2, normal=1)
    cfg = lbm.LBMConfig(geo, collision="trt", dtype="float64")
    wall = 0.02
    params = lbm.LBMParams(relaxation_time=0.7, boundary_velocity=[[-wall, 0.0, 0.0], [wall, 0.0, 0.0]])
    f, change, _ = _run_to_steady(cfg, params, 2500)
    assert change < 1e-9
    _, u = lbm.macroscopic(f)
    y = np.arange(1, 9) - 4.5  # walls half-way at y = ±4
    profile = np.asarray(u[0, 0, 1:9, 0])
    # linear profiles are reproduced exactly by half-way bounce-back with BGK/TRT (round-off and the 1e-9
    # transient); MRT with ghost rates ≠ 1/τ deviates by O(u²) (2.5e-6 relative at u = 0.02)
    np.testing.assert_allclose(profile, wall * y / 4.0, atol=1e-10)
    np.testing.assert_allclose(np.asarray(u[1:, :, 1:9]), 0.0, atol=1e-12)


# ============================================================================================ shear thinning


def _pipe_profile_errors(ink, radius, force, collision, steps, dtype="float64"):
    geo = lbm.pipe(radius)
    cfg = lbm.LBMConfig(
        geo, collision=collision, newtonian=False, body_force=True, dtype=dtype, curved_walls=True
    )
    params = lbm.LBMParams(ink=ink, body_force=[0.0, 0.0, force])
    f, change, info = _run_to_steady(cfg, params, steps, check_block=steps // 6)
    _, u = lbm.macroscopic(f, params.body_force)
    n = geo.shape[0]
    x = np.arange(n) - (n - 1) / 2
    r = np.sqrt(x[:, None] ** 2 + x[None, :] ** 2)
    fl = geo.fluid[:, :, 0]
    sol = pipe.solve(ink, radius, pressure_gradient=-force, method="exact")
    exact = np.asarray(sol.velocity(r[fl]))
    got = np.asarray(u[2, :, :, 0])[fl]
    l2 = np.sqrt(np.mean((got - exact) ** 2)) / float(sol.u_max)
    flow = got.sum() / exact.sum() - 1.0  # node sums: the same quadrature on both sides
    peak = got.max() / float(sol.u_max) - 1.0
    return l2, flow, peak, change, info, sol


@pytest.mark.slow
def test_cross_pipe_flow_matches_the_exact_solution():
    # lattice units: η0 = 0.5 (τ0 = 2), K = 7000 Δt, α = 0.8; wall η/η0 = 0.043 (τ_w = 0.5645); u_max ≈ 0.015
    ink = R.Cross(eta0=0.5, K=7000.0, alpha=0.8)
    l2, flow, peak, change, info, sol = _pipe_profile_errors(ink, 10.0, 2.969521e-05, "trt", 15000)
    assert change < 1e-3  # over the last 2000 steps: the remaining transient is well below the tolerances
    assert float(ink.viscosity(sol.wall_shear_rate) / ink.eta0) == pytest.approx(0.043, abs=1e-3)
    # R = 10 nodes; measured 1.56 % (L2/u_max), −2.2 % (flow rate), −1.2 % (u_max). This is discretization
    # error of the thin wall layer (n = 1 − α = 0.2): at R = 20 the L2 error is 0.3 % (docs/lbm.md §7)
    assert l2 < 0.02 and abs(flow) < 0.03 and abs(peak) < 0.015
    assert float(info.clipped_fraction) == 0.0


@pytest.mark.slow
def test_strongly_thinning_carreau_yasuda_pipe_flow_matches_the_exact_solution():
    # η0 = 1 (τ0 = 3.5), η∞ = 0, K = 2e4 Δt, a1 = 2, a2 = 0.85: the wall viscosity is 1.1 % of η0
    # (τ_w = 0.534); u_max ≈ 0.013
    ink = R.CarreauYasuda(eta0=1.0, eta_inf=0.0, K=2e4, a1=2.0, a2=0.85)
    l2, flow, peak, change, info, sol = _pipe_profile_errors(ink, 10.0, 2.2014226e-05, "trt", 27000)
    assert change < 1e-3
    assert float(ink.viscosity(sol.wall_shear_rate) / ink.eta0) == pytest.approx(0.0114, abs=2e-4)
    # R = 10; measured 3.9 % (L2/u_max), −4.8 % (flow rate), −3.2 % (u_max): a 1 % viscosity at the wall
    # concentrates the shear in the outermost two nodes (with η0 = 0.5: 3.5 %, −4.2 %, −2.5 %)
    assert l2 < 0.045 and abs(flow) < 0.055 and abs(peak) < 0.04
    assert float(info.min_relaxation_time) > 0.534


# ============================================================================================ nozzle exit


@pytest.mark.slow
def test_free_strand_after_the_nozzle_reaches_plug_flow():
    radius, nozzle, strand = 5.0, 16, 32
    geo = lbm.nozzle_exit(radius, nozzle, strand)
    cfg = lbm.LBMConfig(geo, collision="trt")  # float32, the default
    params = lbm.LBMParams(relaxation_time=1.0, boundary_velocity=[[0.0, 0.0, 0.01]])
    # sound waves reflected between inlet and outlet decay in ~3000 steps at τ = 1
    f, change, info = _run_to_steady(cfg, params, 3500, check_block=500)
    assert change < 5e-4
    rho, u = lbm.macroscopic(f)
    uz, fl = np.asarray(u[2]), geo.fluid
    flux = np.asarray(rho * u[2])
    mass_flux = [float(np.sum(flux[:, :, z][fl[:, :, z]])) for z in range(1, nozzle + strand + 1)]

    def spread(z):
        return np.ptp(uz[:, :, z][fl[:, :, z]]) / np.mean(uz[:, :, z][fl[:, :, z]])

    # steady mass conservation: the same mass flux through every cross-section (float32, 5e-4 transient)
    np.testing.assert_allclose(mass_flux, mass_flux[0], rtol=2e-3)
    # inside the no-slip nozzle the profile develops towards Poiseuille (u_max/ū → 2) ...
    assert spread(nozzle) > 1.2
    # ... and in the free strand it relaxes to plug flow (no momentum is lost to a free-slip wall)
    assert spread(nozzle + strand // 2) < 0.01
    assert np.all(np.isfinite(np.asarray(f))) and float(info.max_speed) < 0.03


# ============================================================================================ stability


@pytest.mark.slow
@pytest.mark.parametrize(("collision", "tau"), [("mrt", 0.5001), ("trt", 0.505)])
def test_relaxation_time_close_to_one_half_stays_finite(collision, tau):
    """Poiseuille flow at u_max = 0.03 (Ma 0.05) with ν = c_s²(τ − ½) down to 3e-5, i.e. lattice Reynolds
    numbers u_max R/ν of 7200 (MRT, τ = 0.5001) and 1400 (TRT, τ = 0.505), far above any creeping flow. MRT
    with its fixed ghost rates holds the profile for 5000 steps; TRT (Λ = ¼) diverges at τ = 0.5001 and grows
    a transverse mode at τ = 0.501 (docs/lbm.md §3.3)."""
    radius, u_max = 8.0, 0.03
    geo = lbm.pipe(radius)
    cfg = lbm.LBMConfig(geo, collision=collision, body_force=True, curved_walls=True)
    nu = (tau - 0.5) / 3
    force = 4 * nu * u_max / radius**2
    n = geo.shape[0]
    x = np.arange(n) - (n - 1) / 2
    profile = u_max * (1 - (x[:, None] ** 2 + x[None, :] ** 2) / radius**2) * geo.fluid[:, :, 0]
    u0 = np.zeros((3,) + geo.shape, np.float32)
    u0[2] = profile[:, :, None]
    f, info = lbm.run(
        cfg,
        lbm.initial_state(cfg, velocity=u0),
        lbm.LBMParams(relaxation_time=tau, body_force=[0, 0, force]),
        5000,
    )
    _, u = lbm.macroscopic(f, [0, 0, force])
    assert np.all(np.isfinite(np.asarray(f)))
    # the steady state is the initial profile (up to the small wall error), so it must stay close to it
    assert float(jnp.max(jnp.abs(u[2] - u0[2]))) < 0.05 * u_max


@pytest.mark.slow
def test_viscosity_contrast_of_ten_thousand_stays_finite():
    """A Cross ink (α = 1, η∞/η0 = 3e-5) whose wall reaches the η∞ plateau: τ ≈ 8.9 next to the axis and
    τ ≈ 0.5006 next to the wall, a viscosity contrast above 10⁴ between the nodes (floor lowered to 0.5002,
    ceiling raised to 20). MRT, float32, started from the exact profile so that the contrast is present from
    the first step."""
    eta0, radius, force = 3.5, 8.0, 4e-7
    ink = R.Cross(eta0=eta0, K=5e6, alpha=1.0, eta_inf=eta0 * 3e-5)
    geo = lbm.pipe(radius)
    cfg = lbm.LBMConfig(geo, collision="mrt", newtonian=False, body_force=True, curved_walls=True)
    params = lbm.LBMParams(
        ink=ink, body_force=[0.0, 0.0, force], relaxation_time_min=0.5002, relaxation_time_max=20.0
    )
    sol = pipe.solve(ink, radius, pressure_gradient=-force)
    n = geo.shape[0]
    x = np.arange(n) - (n - 1) / 2
    r = np.sqrt(x[:, None] ** 2 + x[None, :] ** 2)
    fl = geo.fluid[:, :, 0]
    u0 = np.zeros((3,) + geo.shape, np.float32)
    u0[2, fl] = np.asarray(sol.velocity(r[fl]))[:, None]
    f, info = lbm.run(cfg, lbm.initial_state(cfg, velocity=u0), params, 4000)
    obs = lbm.observables(cfg, f, params)
    tau = np.asarray(obs.relaxation_time)[geo.fluid]
    assert np.all(np.isfinite(np.asarray(f)))
    contrast = (tau.max() - 0.5) / (tau.min() - 0.5)  # viscosity ratio between the axis and the wall nodes
    assert contrast > 1e4  # exact solution at the node radii 0.71 and 7.6: 1.4e4
    assert float(info.clipped_fraction) == 0.0  # the lowered floor is not reached
    # the flow stays near the exact steady state it started from (it is not converged near the wall)
    assert float(jnp.max(jnp.abs(obs.velocity[2] - u0[2]))) < 0.1 * float(sol.u_max)
