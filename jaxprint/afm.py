"""AFM experiments on a meshed hyperelastic cell: parallel-plate compression and colloidal-probe indentation.

A cell (a :class:`jaxprint.mesh.TetMesh` with a :class:`jaxprint.hyperelastic.MooneyRivlin` material) rests on
a fixed, frictionless bottom plate. It is either

* **compressed** by a parallel top plate moving down (FluidFM-like, pub2 §4.2, Fig 3a,b): :func:`compress`;
* **indented** by a rigid sphere of radius R_p moving down along the vertical axis (colloidal probe, pub2 Fig
  3c,d): :func:`indent`.

Each point of the curve is a quasi-static equilibrium (the c_F → 0 limit of the thesis's overdamped relaxation,
spec §4.4): the minimum of the elastic energy W = Σ V0 U(F) under hard frictionless plate contact, solved by a
projected Newton method with the exact Hessian and a sparse direct solver (:mod:`jaxprint._afm.solver`;
``docs/afm.md`` has the method, the measurements behind the choice, and the accuracy).

Definitions (spec §3.2, pub2 L9359): the deformation is ``δ = (2R − gap)/(2R)`` with 2R the undeformed height
of the mesh (the cell diameter) and gap the plate–plate distance; the indentation is the probe displacement
since its first contact with the cell (so it includes the flattening at the bottom plate). Forces are the
reaction on the moving plate or probe; the reaction on the fixed plate is reported too (their difference
measures the convergence).

Everything is simulated scale-free (unit radius, unit E): the energy is linear in E at fixed (ν, w), and the
problem has no other length than R, so ``F = E R² f_{w,ν}(δ)`` exactly (spec §9.5). The cached master curves
of :mod:`jaxprint.fit.afm` (made by ``jaxprint afm master-curves``) use this.

The Hertz formulas of spec §5 (:func:`hertz_two_plate`, :func:`hertz_sphere`, :func:`hertz_indentation`) are
the small-deformation comparison. All functions need float64 (enable ``jax_enable_x64``; the CLI does).
"""

from __future__ import annotations

import math
import time
import warnings
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import hyperelastic
from ._afm import solver as _solver
from ._afm.halfspace import MODELS as HALFSPACE_MODELS  # half-space indentation models (re-exported)
from ._afm.halfspace import (
    HalfSpaceModel,
    cone,
    indentation_force,
    paraboloid,
    pyramid3,
    pyramid4,
    sneddon_sphere,
    sneddon_sphere_contact_radius,
    sneddon_sphere_indentation,
)
from ._numerics import check_value, warn_if_float32
from .mesh import TetMesh, reference_geometry
from .results import RESULTS, fail_if

__all__ = [
    "hertz_prefactor",
    "hertz_two_plate",
    "hertz_sphere",
    "hertz_sphere_approach",
    "hertz_indentation",
    "CompressionCurve",
    "IndentationCurve",
    "compress",
    "indent",
    # half-space indentation models of AFM tips (jaxprint._afm.halfspace)
    "HALFSPACE_MODELS",
    "HalfSpaceModel",
    "indentation_force",
    "paraboloid",
    "sneddon_sphere",
    "sneddon_sphere_contact_radius",
    "sneddon_sphere_indentation",
    "cone",
    "pyramid4",
    "pyramid3",
]

_F64 = jnp.float64


# --------------------------------------------------------------------------------------------------------
# Hertz (spec §5)
# --------------------------------------------------------------------------------------------------------


def _check_elastic(owner: str, E, nu) -> None:
    check_value(owner, "E", E, low=0.0, low_open=True, unit="Pa")
    check_value(owner, "nu", nu, low=-1.0, high=0.5, low_open=True)


def hertz_prefactor(nu) -> jax.Array:
    """(4/3)/(1 − ν²): F/(E R²) = prefactor · ε^(3/2) for two-plate compression (spec §5.3; 1.73250 at ν = 0.48)."""
    check_value("hertz_prefactor", "nu", nu, low=-1.0, high=0.5, low_open=True)
    nu = jnp.asarray(nu, _F64)
    return (4.0 / 3.0) / (1.0 - nu**2)


def hertz_two_plate(deformation, E, nu, radius) -> jax.Array:
    """Hertz force [N] of a sphere compressed between two rigid frictionless plates (spec §5.3).

    Two sphere–plane contacts in series (pub2 S-2.5.2), each taking half the compression Δ = 2R ε:
    ``F = (4/3) E/(1 − ν²) R^(1/2) (Δ/2)^(3/2) = (4/3)/(1 − ν²) · E R² ε^(3/2)``, with ε = δ = Δ/(2R) the
    deformation of :func:`compress`. Zero for ε <= 0.

    Args:
        deformation: ε = (2R − gap)/(2R) [-].
        E: Young's modulus [Pa]; nu: Poisson ratio [-]; radius: cell radius R [m].
    """
    _check_elastic("hertz_two_plate", E, nu)
    check_value("hertz_two_plate", "radius", radius, low=0.0, low_open=True, unit="m")
    eps = jnp.asarray(deformation, _F64)
    positive = eps > 0
    power = jnp.where(positive, jnp.where(positive, eps, 1.0) ** 1.5, 0.0)
    nu = jnp.asarray(nu, _F64)
    return (4.0 / 3.0) / (1.0 - nu**2) * jnp.asarray(E, _F64) * jnp.asarray(radius, _F64) ** 2 * power


def _contact_modulus(E, nu, probe_E, probe_nu):
    """K = 1/[(1 − ν1²)/E1 + (1 − ν2²)/E2] (pub2 S-2); a rigid probe (probe_E = None) drops the second term."""
    compliance = (1.0 - jnp.asarray(nu, _F64) ** 2) / jnp.asarray(E, _F64)
    if probe_E is not None:
        compliance = compliance + (1.0 - jnp.asarray(probe_nu, _F64) ** 2) / jnp.asarray(probe_E, _F64)
    return 1.0 / compliance


def _effective_radius(radius, probe_radius):
    """1/R = 1/R1 + 1/R2 (pub2 S-1); a flat probe (probe_radius = None) gives R = R1."""
    radius = jnp.asarray(radius, _F64)
    if probe_radius is None:
        return radius
    probe_radius = jnp.asarray(probe_radius, _F64)
    return radius * probe_radius / (radius + probe_radius)


def _check_sphere(owner, E, nu, radius, probe_radius, probe_E, probe_nu):
    _check_elastic(owner, E, nu)
    check_value(owner, "radius", radius, low=0.0, low_open=True, unit="m")
    if probe_radius is not None:
        check_value(owner, "probe_radius", probe_radius, low=0.0, low_open=True, unit="m")
    if probe_E is not None:
        check_value(owner, "probe_E", probe_E, low=0.0, low_open=True, unit="Pa")
        check_value(owner, "probe_nu", probe_nu, low=-1.0, high=0.5, low_open=True)


def hertz_sphere(indentation, E, nu, radius, probe_radius=None, *, probe_E=None, probe_nu=0.5) -> jax.Array:
    """Hertz force [N] of two spheres pressed together by an approach δ of their centres (pub2 S-4):
    ``N = (4/3) K R^(1/2) δ^(3/2)`` with 1/R = 1/R1 + 1/R2 (S-1) and 1/K = (1−ν1²)/E1 + (1−ν2²)/E2 (S-2).

    Args:
        indentation: approach δ [m] (zero force for δ <= 0).
        E, nu, radius: the cell's Young's modulus [Pa], Poisson ratio and radius R1 [m].
        probe_radius: R2 [m]; ``None`` for a flat rigid plane (R = R1, S-2.5.2).
        probe_E, probe_nu: the probe's elastic constants; ``probe_E=None`` for a rigid probe (K = E/(1 − ν²)).

    Example (spec §5.4): E = 580 Pa, ν = 0.48, R = 40 µm, R_p = 26.5 µm gives N = 4.0118 N m^(-3/2) · δ^(3/2).
    """
    _check_sphere("hertz_sphere", E, nu, radius, probe_radius, probe_E, probe_nu)
    d = jnp.asarray(indentation, _F64)
    positive = d > 0
    power = jnp.where(positive, jnp.where(positive, d, 1.0) ** 1.5, 0.0)
    K = _contact_modulus(E, nu, probe_E, probe_nu)
    return (4.0 / 3.0) * K * jnp.sqrt(_effective_radius(radius, probe_radius)) * power


def hertz_sphere_approach(
    force, E, nu, radius, probe_radius=None, *, probe_E=None, probe_nu=0.5
) -> jax.Array:
    """Inverse of :func:`hertz_sphere`: the approach δ = (9 N²/(16 R K²))^(1/3) [m] under a force N [N] (S-3)."""
    _check_sphere("hertz_sphere_approach", E, nu, radius, probe_radius, probe_E, probe_nu)
    N = jnp.asarray(force, _F64)
    K = _contact_modulus(E, nu, probe_E, probe_nu)
    R = _effective_radius(radius, probe_radius)
    return jnp.cbrt(9.0 * N**2 / (16.0 * R * K**2))


def hertz_indentation(
    indentation, E, nu, radius, probe_radius, *, bottom_contact: bool = False, probe_E=None, probe_nu=0.5
) -> jax.Array:
    """Hertz force [N] for a colloidal probe pressing a sphere that rests on a rigid plate (spec §5.4).

    With ``bottom_contact=False`` (the usual reading of the experiments, pub2 L9479) the indentation is the
    approach of the probe–cell contact alone: :func:`hertz_sphere` with R_eff = R R_p/(R + R_p). With
    ``bottom_contact=True`` the indentation is the probe displacement, shared by the probe–cell contact and the
    cell–plate contact in series (same force N): δ = (9N²/16)^(1/3) [(R_eff K_top²)^(−1/3) + (R K²)^(−1/3)],
    which is what :func:`indent` measures.
    """
    _check_sphere("hertz_indentation", E, nu, radius, probe_radius, probe_E, probe_nu)
    if not bottom_contact:
        return hertz_sphere(indentation, E, nu, radius, probe_radius, probe_E=probe_E, probe_nu=probe_nu)
    d = jnp.asarray(indentation, _F64)
    K_top = _contact_modulus(E, nu, probe_E, probe_nu)
    K_bottom = _contact_modulus(E, nu, None, probe_nu)
    compliance = jnp.cbrt(9.0 / (16.0 * _effective_radius(radius, probe_radius) * K_top**2)) + jnp.cbrt(
        9.0 / (16.0 * jnp.asarray(radius, _F64) * K_bottom**2)
    )  # δ = compliance · N^(2/3)
    positive = d > 0
    ratio = jnp.where(positive, d, 1.0) / compliance
    return jnp.where(positive, ratio**1.5, 0.0)


# --------------------------------------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------------------------------------


class CompressionCurve(NamedTuple):
    """Force–deformation curve of a parallel-plate compression (SI units; one entry per requested point).

    Attributes:
        deformation: δ = (2R − gap)/(2R) [-] (spec §3.2).
        gap: plate–plate distance [m].
        force: reaction on the moving top plate [N] (spec §4.4 readout).
        force_bottom: reaction on the fixed bottom plate [N]; equals ``force`` at equilibrium.
        cell_stress: V0-weighted mean von Mises stress [Pa] (thesis (4.4), :func:`hyperelastic.cell_stress`).
        taylor_deformation: D of the inertia ellipsoid [-] (pub2 eqs 23–26).
        volume_ratio: V/V0 [-].
        contact_top, contact_bottom: number of vertices on each plate.
        anchor_reaction: largest force on a pinned coordinate [N] (≈ 0: the pins only fix the gauge).
        converged: the equilibrium met the tolerance; iterations, factorisations: Newton steps and sparse LU
            factorisations spent on the point (substeps included).
        result: :class:`jaxprint.results.RESULTS` item per point (array of shape (n_points,)): ``successful``
            where ``converged``; ``nonfinite`` where the substep started from inverted elements (infinite
            energy); ``max_steps_reached`` where Newton, its line search or the factorisation gave up; the
            points after the first failure carry its reason. (These solvers run on the host, not under ``jit``:
            material parameters are concrete and checked with ``ValueError``.)
        positions: (n_points, n_vertices, 3) deformed vertex positions [m] in the mesh's frame, or ``None``.
        radius: R = half the undeformed mesh height [m]; modulus: the volume-averaged E used for scaling [Pa].
        seconds: wall time of the whole curve [s].
    """

    deformation: np.ndarray
    gap: np.ndarray
    force: np.ndarray
    force_bottom: np.ndarray
    cell_stress: np.ndarray
    taylor_deformation: np.ndarray
    volume_ratio: np.ndarray
    contact_top: np.ndarray
    contact_bottom: np.ndarray
    anchor_reaction: np.ndarray
    converged: np.ndarray
    result: RESULTS
    iterations: np.ndarray
    factorisations: np.ndarray
    positions: np.ndarray | None
    radius: float
    modulus: float
    seconds: float

    @property
    def dimensionless_force(self) -> np.ndarray:
        """f = F/(E R²) with E the volume-averaged modulus (spec §9.5)."""
        return self.force / (self.modulus * self.radius**2)


class IndentationCurve(NamedTuple):
    """Force–indentation curve of a colloidal probe (SI units; one entry per requested point).

    Attributes:
        indentation: probe displacement since its first contact with the undeformed cell [m].
        probe_height: z of the probe centre [m] (mesh frame).
        force: upward reaction on the probe [N]; force_bottom: reaction on the bottom plate [N].
        cell_stress, taylor_deformation, volume_ratio, contact_top (vertices touching the probe),
        contact_bottom, anchor_reaction, converged, result, iterations, factorisations, positions, radius,
        modulus, seconds: as in :class:`CompressionCurve`.
        probe_radius: R_p [m].
    """

    indentation: np.ndarray
    probe_height: np.ndarray
    force: np.ndarray
    force_bottom: np.ndarray
    cell_stress: np.ndarray
    taylor_deformation: np.ndarray
    volume_ratio: np.ndarray
    contact_top: np.ndarray
    contact_bottom: np.ndarray
    anchor_reaction: np.ndarray
    converged: np.ndarray
    result: RESULTS
    iterations: np.ndarray
    factorisations: np.ndarray
    positions: np.ndarray | None
    radius: float
    probe_radius: float
    modulus: float
    seconds: float


# --------------------------------------------------------------------------------------------------------
# the load path
# --------------------------------------------------------------------------------------------------------


@jax.jit
def _measures(positions, geometry, material):
    stress = hyperelastic.cell_stress(positions, geometry, material)
    taylor = hyperelastic.taylor_deformation(positions, geometry)
    ratio = hyperelastic.volume(positions, geometry) / jnp.sum(geometry.volume)
    return stress, taylor, ratio


class _Setup(NamedTuple):
    geometry: object
    material: object
    solver: _solver.Solver
    points: np.ndarray  # unit-radius reference positions
    radius: float
    modulus: float
    offset: np.ndarray  # the mesh-frame position of the unit frame's origin


def _setup(owner: str, mesh: TetMesh, material, tolerance: float) -> _Setup:
    if not isinstance(mesh, TetMesh):
        raise ValueError(f"{owner}: 'mesh' must be a jaxprint.mesh.TetMesh, got {type(mesh).__name__}")
    if not isinstance(material, hyperelastic.MooneyRivlin):
        raise ValueError(
            f"{owner}: 'material' must be a hyperelastic.MooneyRivlin or NeoHookean, got {type(material).__name__}"
        )
    check_value(owner, "tolerance", tolerance, low=0.0, low_open=True)
    warn_if_float32(f"afm.{owner}")
    points = np.asarray(mesh.points, np.float64)
    n_tets = mesh.n_tetrahedra
    # the constructor checks these; a material changed afterwards (e.g. by equinox.tree_at) is checked here
    check_value(owner, "material.E", material.E, low=0.0, low_open=True, unit="Pa")
    check_value(owner, "material.nu", material.nu, low=-1.0, high=0.5, low_open=True, high_open=True)
    check_value(owner, "material.w", material.w, low=0.0, high=1.0)
    for name in ("E", "nu", "w"):
        shape = np.shape(getattr(material, name))
        if shape not in ((), (n_tets,)):
            raise ValueError(
                f"{owner}: material.{name} must be a scalar or have shape ({n_tets},), got {shape}"
            )
    height = float(points[:, 2].max() - points[:, 2].min())
    radius = 0.5 * height
    offset = np.array([0.0, 0.0, points[:, 2].min()])
    unit_mesh = TetMesh(points=(points - offset) / radius, tetrahedra=mesh.tetrahedra, region=mesh.region)
    geometry = reference_geometry(unit_mesh)
    volumes = np.asarray(geometry.volume)
    E = np.broadcast_to(np.asarray(material.E, np.float64), (n_tets,))
    modulus = float(np.sum(volumes * E) / np.sum(volumes))
    unit_material = eqx.tree_at(lambda m: m.E, material, jnp.asarray(material.E, _F64) / modulus)
    anchored = _solver.anchors(np.asarray(unit_mesh.points))
    solver = _solver.Solver(geometry, unit_material, anchored, tolerance)
    return _Setup(geometry, unit_material, solver, np.asarray(unit_mesh.points), radius, modulus, offset)


def _check_path(owner: str, name: str, values, low: float, high: float | None) -> np.ndarray:
    values = np.atleast_1d(np.asarray(values, np.float64))
    if values.ndim != 1 or values.size == 0:
        raise ValueError(f"{owner}: '{name}' must be a non-empty 1-d sequence, got shape {values.shape}")
    check_value(owner, name, values, low=low, high=high, low_open=True, high_open=high is not None)
    if np.any(np.diff(values) <= 0):
        raise ValueError(f"{owner}: '{name}' must be strictly increasing, got {values.tolist()}")
    return values


class _Point(NamedTuple):
    positions: np.ndarray
    gradient: np.ndarray | None
    active: _solver.Active | None
    converged: bool
    iterations: int
    factorisations: int
    message: str


def _follow(setup: _Setup, targets, contact_at, predict, max_step, max_iterations, max_halvings):
    """Walk the load parameter λ (deformation or indentation, unit scale) through ``targets`` in substeps of at
    most ``max_step``, halving a failed substep up to ``max_halvings`` times. Yields one _Point per target.

    ``predict(positions, active, old, new)`` gives the start of a substep (the tangent predictor of the last
    factorisation, or a problem-specific first guess), or ``None`` for the previous state."""
    solver = setup.solver
    positions = setup.points.copy()
    lam = 0.0
    gradient, active = None, None
    failed = False
    for target in targets:
        iterations = factorisations = 0
        message = "converged"
        while not failed and lam < target:
            step = min(max_step, target - lam)
            for _ in range(max_halvings + 1):
                new = target if step >= target - lam else lam + step
                contact = contact_at(new)
                start = predict(positions, active, lam, new)
                if start is not None:
                    start = contact.project(start)
                    if not math.isfinite(solver.energy(start)):
                        start = None
                if start is None:
                    start = contact.project(positions)
                trial, g, a, stats = solver.solve(start, contact, max_iterations)
                iterations += stats.iterations
                factorisations += stats.factorisations
                if stats.converged:
                    positions, gradient, active, lam = trial, g, a, new
                    break
                message = stats.message
                step *= 0.5
            else:
                failed = True
        converged = not failed and gradient is not None
        yield _Point(positions, gradient, active, converged, iterations, factorisations, message)


def _finish(owner: str, setup: _Setup, points: list[_Point], keep_positions: bool, throw: bool):
    n = len(points)
    stress, taylor, ratio = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan)
    anchor = np.full(n, np.nan)
    converged = np.array([p.converged for p in points])
    for i, p in enumerate(points):
        if not p.converged:
            continue
        values = _measures(jnp.asarray(p.positions), setup.geometry, setup.material)
        stress[i], taylor[i], ratio[i] = (float(v) for v in values)
        anchor[i] = float(np.max(np.abs(p.gradient.ravel()[setup.solver.anchored])))
    if not np.all(converged):
        first = int(np.argmin(converged))
        text = f"afm.{owner}: no equilibrium from point {first} on ({points[first].message}); they are NaN"
        if throw:
            raise RuntimeError(text)
        warnings.warn(text, RuntimeWarning, stacklevel=3)
    positions = None
    if keep_positions:
        positions = np.stack([p.positions * setup.radius + setup.offset for p in points])
    scale_force = setup.modulus * setup.radius**2
    return stress * setup.modulus, taylor, ratio, anchor * scale_force, converged, positions, _results(points)


def _results(points: list[_Point]) -> RESULTS:
    """RESULTS per point: the first failure's reason from that point on (the walk stops there)."""
    converged = np.array([p.converged for p in points], bool)
    result = jax.tree_util.tree_map(lambda v: jnp.broadcast_to(v, converged.shape), RESULTS.successful)
    if np.all(converged):
        return result
    first = int(np.argmin(converged))
    reason = RESULTS.nonfinite if "inverted" in points[first].message else RESULTS.max_steps_reached
    return fail_if(result, ~converged, reason)


def compress(
    mesh: TetMesh,
    material: hyperelastic.MooneyRivlin,
    deformation,
    *,
    max_step: float = 0.05,
    tolerance: float = 1e-9,
    max_iterations: int = 40,
    max_halvings: int = 4,
    keep_positions: bool = True,
    throw: bool = False,
) -> CompressionCurve:
    """Quasi-static compression of ``mesh`` between two parallel frictionless plates.

    The cell rests on a fixed plate at its lowest point; the top plate starts at its highest point and moves
    down. Each requested deformation is an exact static equilibrium (spec §4.4) reached from the previous one
    in substeps of at most ``max_step`` (a substep that fails is halved up to ``max_halvings`` times).

    Args:
        mesh: the undeformed cell (any size; R is half its height). ``mesh.default_sphere(0.15).scaled(R)`` is
            the spec's 6039-tetrahedron cell.
        material: :class:`~jaxprint.hyperelastic.MooneyRivlin` (or NeoHookean), scalar or per-tetrahedron.
        deformation: increasing δ values in (0, 0.95) [-].
        max_step: largest substep in δ.
        tolerance: convergence threshold on the largest free force component, in units of E R² (E the
            volume-averaged modulus). The plate-force imbalance is at most ~n_vertices × tolerance.
        max_iterations: Newton iterations per substep.
        keep_positions: store the deformed positions of every point (``CompressionCurve.positions``).
        throw: raise ``RuntimeError`` when a point has no equilibrium (default: a warning, and that point and
            the following ones are NaN with ``converged`` False).

    Returns:
        :class:`CompressionCurve` (SI units).
    """
    check_value("compress", "max_step", max_step, low=0.0, high=0.5, low_open=True)
    targets = _check_path("compress", "deformation", deformation, 0.0, 0.95)
    clock = time.perf_counter()
    setup = _setup("compress", mesh, material, tolerance)
    z_bottom = float(setup.points[:, 2].min())
    height = float(setup.points[:, 2].max()) - z_bottom  # = 2 in unit scale

    def contact_at(delta):
        return _solver.Contact(z_bottom=z_bottom, z_top=z_bottom + height * (1.0 - delta))

    def predict(positions, active, old, new):
        if active is not None and setup.solver.factorisation is not None:
            prescribed = np.zeros(positions.size)
            prescribed[2::3][active.top] = -height * (new - old)
            return setup.solver.predictor(positions, prescribed)
        # before the first factorisation: a volume-preserving affine squeeze about the bottom and the axis
        s = (1.0 - new) / (1.0 - old)
        guess = positions.copy()
        guess[:, 2] = z_bottom + (positions[:, 2] - z_bottom) * s
        guess[:, :2] = positions[:, :2] / math.sqrt(s)
        return guess

    points = list(_follow(setup, targets, contact_at, predict, max_step, max_iterations, max_halvings))
    force = np.full(len(points), np.nan)
    bottom_force = np.full(len(points), np.nan)
    top_count = np.zeros(len(points), np.int64)
    bottom_count = np.zeros(len(points), np.int64)
    for i, p in enumerate(points):
        if p.converged:
            gz = p.gradient[:, 2]
            force[i] = -float(np.sum(gz[p.active.top]))
            bottom_force[i] = float(np.sum(gz[p.active.bottom]))
            top_count[i], bottom_count[i] = int(np.sum(p.active.top)), int(np.sum(p.active.bottom))
    stress, taylor, ratio, anchor, converged, positions, result = _finish(
        "compress", setup, points, keep_positions, throw
    )
    scale_force = setup.modulus * setup.radius**2
    return CompressionCurve(
        deformation=targets,
        gap=2.0 * setup.radius * (1.0 - targets),
        force=force * scale_force,
        force_bottom=bottom_force * scale_force,
        cell_stress=stress,
        taylor_deformation=taylor,
        volume_ratio=ratio,
        contact_top=top_count,
        contact_bottom=bottom_count,
        anchor_reaction=anchor,
        converged=converged,
        result=result,
        iterations=np.array([p.iterations for p in points]),
        factorisations=np.array([p.factorisations for p in points]),
        positions=positions,
        radius=setup.radius,
        modulus=setup.modulus,
        seconds=time.perf_counter() - clock,
    )


def indent(
    mesh: TetMesh,
    material: hyperelastic.MooneyRivlin,
    probe_radius: float,
    indentation,
    *,
    max_step: float | None = None,
    tolerance: float = 1e-9,
    max_iterations: int = 40,
    max_halvings: int = 4,
    keep_positions: bool = True,
    throw: bool = False,
) -> IndentationCurve:
    """Quasi-static indentation of ``mesh`` (resting on a fixed frictionless plate) by a rigid sphere.

    The probe of radius ``probe_radius`` moves down along the vertical axis through the cell's centroid,
    starting where it first touches the undeformed cell. Its contact is hard and frictionless like the plates'
    (``|y − c| >= R_p`` for every surface vertex; active contacts slide on the sphere).

    Args:
        mesh, material: as for :func:`compress`.
        probe_radius: R_p [m].
        indentation: increasing probe displacements since first contact [m], each < 1.9 R.
        max_step: largest substep [m] (default 0.1 R).
        tolerance, max_iterations, max_halvings, keep_positions, throw: see :func:`compress`.
    """
    check_value("indent", "probe_radius", probe_radius, low=0.0, low_open=True, unit="m")
    clock = time.perf_counter()
    setup = _setup("indent", mesh, material, tolerance)
    radius = setup.radius
    targets = _check_path("indent", "indentation", np.asarray(indentation, np.float64), 0.0, 1.9 * radius)
    step = 0.1 if max_step is None else float(max_step) / radius
    check_value("indent", "max_step", step * radius, low=0.0, low_open=True, unit="m")
    rp = float(probe_radius) / radius
    points0 = setup.points
    geometry = setup.geometry
    surface = np.asarray(geometry.surface_vertices)
    volumes = np.asarray(geometry.volume)
    centroids = points0[np.asarray(geometry.tetrahedra)].mean(axis=1)
    axis = (volumes @ centroids[:, :2]) / volumes.sum()
    r_xy = np.hypot(*(points0[surface, :2] - axis).T)
    under = r_xy < rp
    if not np.any(
        under
    ):  # a probe narrower than the mesh spacing at the top: it first meets the nearest vertex
        under = r_xy <= np.min(r_xy)
    lift = np.sqrt(np.clip(rp**2 - r_xy[under] ** 2, 0.0, None))
    first = float(np.max(points0[surface[under], 2] + lift))
    z_bottom = float(points0[:, 2].min())

    def contact_at(depth):
        return _solver.Contact(
            z_bottom=z_bottom,
            probe_center=np.array([axis[0], axis[1], first - depth]),
            probe_radius=rp,
            surface=surface,
        )

    def predict(positions, active, old, new):
        if active is None:
            return None
        return setup.solver.predictor(positions, np.zeros(positions.size), np.array([0.0, 0.0, old - new]))

    points = list(_follow(setup, targets / radius, contact_at, predict, step, max_iterations, max_halvings))
    n = len(points)
    force, bottom_force = np.full(n, np.nan), np.full(n, np.nan)
    top_count, bottom_count = np.zeros(n, np.int64), np.zeros(n, np.int64)
    for i, (p, depth) in enumerate(zip(points, targets / radius, strict=True)):
        if p.converged:
            force[i] = contact_at(depth).probe_force(p.gradient, p.active)
            top_count[i] = int(np.sum(p.active.probe))
            bottom_force[i] = float(np.sum(p.gradient[:, 2][p.active.bottom]))
            bottom_count[i] = int(np.sum(p.active.bottom))
    stress, taylor, ratio, anchor, converged, positions, result = _finish(
        "indent", setup, points, keep_positions, throw
    )
    scale_force = setup.modulus * radius**2
    return IndentationCurve(
        indentation=targets,
        probe_height=(first - targets / radius) * radius + setup.offset[2],
        force=force * scale_force,
        force_bottom=bottom_force * scale_force,
        cell_stress=stress,
        taylor_deformation=taylor,
        volume_ratio=ratio,
        contact_top=top_count,
        contact_bottom=bottom_count,
        anchor_reaction=anchor,
        converged=converged,
        result=result,
        iterations=np.array([p.iterations for p in points]),
        factorisations=np.array([p.factorisations for p in points]),
        positions=positions,
        radius=radius,
        probe_radius=float(probe_radius),
        modulus=setup.modulus,
        seconds=time.perf_counter() - clock,
    )
