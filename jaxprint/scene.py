"""Declarative simulation scenes: fluid, drive, cells, outputs — compiled into one jitted step.

A :class:`Scene` says *what* to simulate (spec ``lbm_ibm.md`` §3–4, ``nozzle_exit.md`` §1–3, pub2 §6, pub3
§II): the lattice Boltzmann domain and geometry (:mod:`jaxprint.lbm`), the ink, the drive (moving walls, a body
force, an inflow velocity), the cells (a tetrahedral mesh, a hyperelastic material, an initial position) and the
outputs. :func:`compile_scene` turns it into a :class:`CompiledScene` whose ``advance(state, n)`` is one XLA
program that contains **only the effects the scene calls for** — the branches are Python ``if``s at trace time:

* no cells → no immersed boundary (no spreading, no interpolation, no elastic forces) and no force field in the
  LB step; cells → elastic forces ``−∂W/∂y`` (:mod:`jaxprint.hyperelastic`), spreading and interpolation
  (:mod:`jaxprint.ibm`) and the Guo force field;
* a Newtonian ink → constant relaxation time (no shear-rate solve, no viscosity update);
* a body force only when one is given; the cell–cell repulsion only with two or more cells and a repulsion
  strength; free-slip, inlet and outlet links only where the geometry has them (:mod:`jaxprint.lbm`).

``tests/test_scene.py`` proves it by inspecting the compiled computation, and ``benchmarks/scene_effects.py``
measures the time saved.

Everything is in **lattice units** (Δx = Δt = 1, fluid density 1): lengths in nodes, times in steps, the shear
modulus µ in ρΔx²/Δt². A cell's stiffness is given either as µ or as a capillary number
``Ca = η γ̇_ref / µ`` (thesis (3.54), pub2 eq. 28) with η = c_s²(τ − ½) the fluid viscosity and γ̇_ref the
scene's shear rate (Couette) or an explicit reference shear rate. Physical units enter through the
dimensionless groups (Ca, Re, the confinement R/H), which is how the thesis maps its runs (pub2 S-9).

The coupling per step follows the thesis's engine (spec §3.2): elastic forces at the current vertex positions →
spread onto the lattice → LB collision and streaming with that force field (Guo forcing) → Guo velocity
``u = (Σ c f + F/2)/ρ`` interpolated to the vertices → explicit-Euler vertex update.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import tomllib
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import hyperelastic, ibm, lbm, mesh, rheology
from ._numerics import check_value

__all__ = [
    "CellSpec",
    "Scene",
    "SceneState",
    "SceneParams",
    "CompiledScene",
    "SceneError",
    "compile_scene",
    "load_scene",
    "cell_observables",
]

GeometryKind = Literal["couette", "pipe", "duct", "nozzle_exit", "contraction", "box"]
GEOMETRIES = ("couette", "pipe", "duct", "nozzle_exit", "contraction", "box")
INK_MODELS = {"newtonian", "cross", "carreau-yasuda", "power-law", "herschel-bulkley", "bingham", "casson"}
#: yield-stress inks need a stated regularisation in the scene's ink table (``docs/lbm.md`` "Yield-stress inks")
YIELD_STRESS_MODELS = {"herschel-bulkley", "bingham", "casson"}
REGULARIZATION_KEYS = ("regularization", "M", "epsilon")


class SceneError(RuntimeError):
    """A scene stopped because a cell left its valid state; the message names the cell, the vertex or element
    and the step."""


# ================================================================================================ spec


@dataclasses.dataclass(frozen=True)
class CellSpec:
    """One cell of a scene (lattice units).

    Fields:
        center: initial centre (x, y, z) [Δx]; ``None`` places it at the domain centre.
        radius: undeformed radius R [Δx] (the thesis uses 6; pub2 checked 10).
        shear_modulus: µ [ρΔx²/Δt²]; or give ``capillary_number``.
        capillary_number: Ca = η γ̇_ref/µ (thesis (3.54)); sets µ from the fluid viscosity and γ̇_ref.
        reference_shear_rate: γ̇_ref [1/Δt] for ``capillary_number``; default the scene's shear rate.
        poisson_ratio: ν (0.48 in the thesis).
        w: Mooney–Rivlin ratio (1 = neo-Hookean, thesis (2.21)).
        element_size: mesh size h/R of the cached unit-sphere meshes (0.3, 0.2, 0.15; ``mesh.default_sphere``).
    """

    center: tuple[float, float, float] | None = None
    radius: float = 6.0
    shear_modulus: float | None = None
    capillary_number: float | None = None
    reference_shear_rate: float | None = None
    poisson_ratio: float = 0.48
    w: float = 1.0
    element_size: float = 0.2

    def __post_init__(self):
        check_value("CellSpec", "radius", self.radius, low=1.0, unit="Δx")
        check_value("CellSpec", "poisson_ratio", self.poisson_ratio, low=-1.0, high=0.5, high_open=True)
        check_value("CellSpec", "w", self.w, low=0.0, high=1.0)
        check_value("CellSpec", "element_size", self.element_size, low=0.05, high=0.5)
        if (self.shear_modulus is None) == (self.capillary_number is None):
            raise ValueError("CellSpec: give exactly one of 'shear_modulus' and 'capillary_number'")
        if self.shear_modulus is not None:
            check_value("CellSpec", "shear_modulus", self.shear_modulus, low=0.0, low_open=True)
        if self.capillary_number is not None:
            check_value("CellSpec", "capillary_number", self.capillary_number, low=0.0, low_open=True)
        if self.center is not None and len(self.center) != 3:
            raise ValueError(f"CellSpec: parameter 'center' = {self.center} must have three coordinates")


@dataclasses.dataclass(frozen=True)
class Scene:
    """What to simulate (lattice units; see the module docstring and ``docs/scenes.md``).

    Fields:
        geometry: ``"couette"`` (walls normal to y moving at ∓u along x, periodic x and z), ``"pipe"``
            (periodic circular pipe along z), ``"duct"``, ``"nozzle_exit"`` (no-slip nozzle → free-slip strand,
            velocity inlet, pressure outlet, along z), ``"contraction"`` (slit → square channel along z) or
            ``"box"`` (fully periodic).
        size: the geometry's dimensions (keywords of the ``jaxprint.lbm`` helper: couette ``width``,
            ``length``, ``depth``; pipe ``radius``, ``length``; duct ``width``, ``height``, ``length``;
            nozzle_exit ``radius``, ``nozzle_length``, ``strand_length``; contraction ``slit_width``,
            ``channel_width``, ``slit_length``, ``channel_length``; box ``shape``).
        relaxation_time: τ of the fluid (Newtonian), or the reference τ at the zero-shear viscosity.
        ink: ``None`` (Newtonian) or a mapping ``{"model": "cross", "eta0": …, "K": …, "alpha": …}`` in lattice
            units (η in ρΔx²/Δt, K in Δt), any model of :func:`jaxprint.rheology.make_ink`; a yield-stress ink
            (``herschel-bulkley``, ``bingham``, ``casson``; σ_y in ρΔx²/Δt²) also names its regularisation:
            ``regularization = "papanastasiou"`` with ``M`` [Δt] or ``"bercovier-engelman"`` with ``epsilon``
            [1/Δt] (:class:`jaxprint.rheology.Regularized`).
        collision: ``"bgk"``, ``"trt"`` or ``"mrt"``.
        magic: TRT magic parameter Λ = (τ⁺ − ½)(τ⁻ − ½) (``collision = "trt"`` only; BGK is TRT with
            Λ = (τ − ½)²). The steady coupled LB/IBM solution depends on Λ, not on τ separately, and at a
            resolution of a few Δx per cell radius the deformation of an immersed-boundary cell depends strongly
            on Λ (``docs/scenes.md``, "Accuracy"); with TRT, τ can be raised (lower Re) at fixed Λ.
        shear_rate: Couette shear rate γ̇ [1/Δt]: the walls move at ∓γ̇W/2.
        body_force: uniform force density (3,) (a pressure gradient −G along the axis) or ``None``.
        inlet_velocity: mean inflow speed [Δx/Δt] for geometries with an inlet (plug profile at the inlet plane).
        cells: the cells.
        kernel: immersed-boundary kernel (``"trilinear"``, ``"roma3"``, ``"peskin4"``).
        repulsion_strength: k of the cell–cell surface repulsion ``U = k/2 (d_c − d)²`` for d < d_c, per
            vertex pair [ρΔx³/Δt²·Δx⁻²]; 0 switches it off.
        repulsion_range: d_c [Δx].
        steps: number of LB steps.
        output_interval: steps between recorded outputs (also the checkpoint interval unless set).
        checkpoint_interval: steps between HDF5 checkpoints (default ``output_interval``).
        dtype: LB precision ``"float32"`` (default) or ``"float64"``.
        name: a label for outputs.
    """

    geometry: GeometryKind = "couette"
    size: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    relaxation_time: float = 1.0
    ink: Mapping[str, Any] | None = None
    collision: Literal["bgk", "trt", "mrt"] = "bgk"
    magic: float | None = None
    shear_rate: float | None = None
    body_force: tuple[float, float, float] | None = None
    inlet_velocity: float | None = None
    cells: tuple[CellSpec, ...] = ()
    kernel: ibm.Kernel = "trilinear"
    repulsion_strength: float = 0.0
    repulsion_range: float = 1.0
    steps: int = 1000
    output_interval: int = 100
    checkpoint_interval: int | None = None
    dtype: Literal["float32", "float64"] = "float32"
    name: str = "scene"

    def __post_init__(self):
        if self.geometry not in GEOMETRIES:
            raise ValueError(f"Scene: parameter 'geometry' = {self.geometry!r} is not one of {GEOMETRIES}")
        check_value("Scene", "relaxation_time", self.relaxation_time, low=0.5, low_open=True)
        if self.magic is not None:
            if self.collision != "trt":
                raise ValueError(
                    f"Scene: parameter 'magic' = {self.magic} needs collision = 'trt' (got {self.collision!r})"
                )
            check_value("Scene", "magic", self.magic, low=0.0, low_open=True, high=100.0)
        ibm.support_width(self.kernel)
        object.__setattr__(self, "cells", tuple(self.cells))
        object.__setattr__(self, "size", dict(self.size))
        for name in ("steps", "output_interval"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"Scene: parameter {name!r} = {value!r} must be an integer >= 1")
        if self.checkpoint_interval is not None and (
            not isinstance(self.checkpoint_interval, int) or self.checkpoint_interval < 1
        ):
            raise ValueError(
                f"Scene: parameter 'checkpoint_interval' = {self.checkpoint_interval!r} must be >= 1"
            )
        if self.geometry == "couette" and self.shear_rate is None:
            raise ValueError("Scene: a 'couette' scene needs 'shear_rate' (lattice units, 1/Δt)")
        if self.shear_rate is not None and self.geometry != "couette":
            raise ValueError("Scene: 'shear_rate' (moving walls) is only for the 'couette' geometry")
        if self.inlet_velocity is not None and self.geometry not in ("nozzle_exit", "contraction"):
            raise ValueError(
                "Scene: 'inlet_velocity' needs a geometry with an inlet (nozzle_exit, contraction)"
            )
        if self.geometry in ("nozzle_exit", "contraction") and self.inlet_velocity is None:
            raise ValueError(f"Scene: a {self.geometry!r} scene needs 'inlet_velocity' (Δx/Δt)")
        if self.body_force is not None and len(self.body_force) != 3:
            raise ValueError(f"Scene: parameter 'body_force' = {self.body_force} must have three components")
        check_value("Scene", "repulsion_strength", self.repulsion_strength, low=0.0)
        check_value("Scene", "repulsion_range", self.repulsion_range, low=0.0, low_open=True)
        if self.ink is not None:
            model = str(self.ink.get("model", "")).lower()
            if model not in INK_MODELS:
                raise ValueError(f"Scene: ink model {model!r} is not one of {sorted(INK_MODELS)}")
            if model in YIELD_STRESS_MODELS and not ({"M", "epsilon"} & set(self.ink)):
                raise ValueError(
                    f"Scene: the yield-stress ink {model!r} needs a regularisation in its table: "
                    "regularization = 'papanastasiou' with M [Δt], or 'bercovier-engelman' with epsilon [1/Δt] "
                    "(docs/lbm.md 'Yield-stress inks')"
                )

    @property
    def interval(self) -> int:
        return self.checkpoint_interval or self.output_interval

    def describe(self) -> dict:
        """A JSON-able description (stored in checkpoints; a resumed run must have the same one)."""
        out = dataclasses.asdict(self)
        out["cells"] = [dataclasses.asdict(c) for c in self.cells]
        return out


def _cells_from_toml(entries: Sequence[Mapping]) -> tuple[CellSpec, ...]:
    known = {f.name for f in dataclasses.fields(CellSpec)}
    cells = []
    for i, entry in enumerate(entries):
        unknown = set(entry) - known
        if unknown:
            raise ValueError(
                f"scene file: [[cells]] entry {i} has unknown keys {sorted(unknown)}; valid: {sorted(known)}"
            )
        entry = dict(entry)
        if entry.get("center") == "center":
            entry["center"] = None
        if entry.get("center") is not None:
            entry["center"] = tuple(float(v) for v in entry["center"])
        cells.append(CellSpec(**entry))
    return tuple(cells)


def load_scene(path) -> Scene:
    """Read a scene from a TOML file (``examples/scenes/*.toml``, format in ``docs/scenes.md``).

    Top-level keys are :class:`Scene` fields; ``[size]`` holds the geometry dimensions, ``[ink]`` the ink,
    ``[[cells]]`` one table per cell (:class:`CellSpec` fields; ``center = "center"`` for the domain centre),
    and ``[cell_grid]`` (``count``, ``seed``, plus CellSpec fields) places ``count`` identical cells at random
    non-overlapping positions (a suspension).
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as error:
        raise ValueError(f"{path}: not a valid TOML file: {error}") from None
    known = {f.name for f in dataclasses.fields(Scene)} | {"cell_grid"}
    unknown = set(data) - known
    if unknown:
        raise ValueError(f"{path}: unknown keys {sorted(unknown)}; valid: {sorted(known)}")
    data = dict(data)
    cells = _cells_from_toml(data.pop("cells", []))
    grid = data.pop("cell_grid", None)
    if "body_force" in data:
        data["body_force"] = tuple(float(v) for v in data["body_force"])
    data.setdefault("name", path.stem)
    scene = Scene(**data, cells=cells)
    if grid is not None:
        grid = dict(grid)
        count = int(grid.pop("count"))
        seed = int(grid.pop("seed", 0))
        margin = float(grid.pop("margin", 1.0))
        template = _cells_from_toml([grid])[0]
        scene = dataclasses.replace(scene, cells=cells + random_cells(scene, template, count, seed, margin))
    return scene


# ============================================================================================ geometry


def _geometry(scene: Scene) -> lbm.Geometry:
    size = dict(scene.size)
    try:
        if scene.geometry == "couette":
            return lbm.couette(
                int(size.pop("width")), int(size.pop("length")), normal=1, depth=int(size.pop("depth"))
            )
        if scene.geometry == "pipe":
            return lbm.pipe(float(size.pop("radius")), int(size.pop("length")), axis=2)
        if scene.geometry == "duct":
            return lbm.duct(
                int(size.pop("width")), int(size.pop("height", size.get("width"))), int(size.pop("length"))
            )
        if scene.geometry == "nozzle_exit":
            return lbm.nozzle_exit(
                float(size.pop("radius")),
                int(size.pop("nozzle_length")),
                int(size.pop("strand_length")),
                axis=2,
            )
        if scene.geometry == "contraction":
            return lbm.contraction(
                int(size.pop("slit_width")),
                int(size.pop("channel_width")),
                int(size.pop("slit_length")),
                int(size.pop("channel_length")),
                slit_height=size.pop("slit_height", None),
                axis=2,
            )
        return lbm.box(tuple(int(n) for n in size.pop("shape")))
    except KeyError as missing:
        raise ValueError(f"Scene: geometry {scene.geometry!r} needs size.{missing.args[0]}") from None
    finally:
        size.pop("height", None)
        if size:
            raise ValueError(f"Scene: unknown size keys {sorted(size)} for geometry {scene.geometry!r}")


def _domain_center(geometry: lbm.Geometry) -> np.ndarray:
    fluid = np.argwhere(geometry.fluid)
    return 0.5 * (fluid.min(axis=0) + fluid.max(axis=0)).astype(float)


def random_cells(scene: Scene, template: CellSpec, count: int, seed: int = 0, margin: float = 1.0):
    """``count`` copies of ``template`` at random positions inside the fluid, with centres at least
    2R + ``margin`` apart and every centre at least R + 2 + ``margin`` from a non-fluid node (rejection
    sampling; raises if the domain is too crowded)."""
    geometry = _geometry(scene)
    rng = np.random.default_rng(seed)
    solid = np.argwhere(~geometry.fluid).astype(float)
    r = template.radius
    lower = np.zeros(3)
    upper = np.array(geometry.shape, float) - 1
    centers: list[np.ndarray] = []
    for _ in range(20000 * max(count, 1)):
        if len(centers) == count:
            break
        c = lower + rng.random(3) * (upper - lower)
        if solid.size and np.min(np.linalg.norm(solid - c, axis=1)) < r + 2.0 + margin:
            continue
        if any(np.linalg.norm(c - o) < 2 * r + margin for o in centers):
            continue
        centers.append(c)
    if len(centers) < count:
        raise ValueError(
            f"random_cells: only {len(centers)} of {count} cells of radius {r} fit in the domain"
        )
    return tuple(dataclasses.replace(template, center=tuple(float(v) for v in c)) for c in centers)


# ============================================================================================ compile


class SceneState(NamedTuple):
    """The evolving state: populations ``f`` (19, nx, ny, nz), vertex positions ``positions`` (n_cells,
    n_vertices, 3) or ``None`` without cells, and the step counter."""

    f: jax.Array
    positions: jax.Array | None
    step: jax.Array


class SceneParams(NamedTuple):
    """Continuous parameters (differentiable leaves): the LB parameters and the cell materials."""

    lbm: lbm.LBMParams
    materials: hyperelastic.MooneyRivlin | None
    repulsion_strength: jax.Array | None


@dataclasses.dataclass(frozen=True, eq=False)
class CompiledScene:
    """A scene ready to run (see :func:`compile_scene`).

    Attributes:
        scene: the :class:`Scene`.
        config: the static :class:`jaxprint.lbm.LBMConfig`.
        params: the initial :class:`SceneParams`.
        mesh: the unit-sphere mesh shared by every cell (or ``None``).
        geometry: the per-cell reference geometries stacked on a leading axis (or ``None``).
        fluid_viscosity: η = c_s²(τ − ½) [lattice] (zero-shear value for shear-thinning inks).
        shear_moduli: µ of each cell (n_cells,).
        capillary_numbers: Ca of each cell at the scene's reference shear rate (NaN where there is none).
        advance: ``advance(state, params, n) -> state``, jitted with ``n`` static: n coupled steps.
        step_text: the optimized HLO text of one step, for inspection (computed on demand).
    """

    scene: Scene
    config: lbm.LBMConfig
    params: SceneParams
    mesh: mesh.TetMesh | None
    geometry: mesh.ReferenceGeometry | None
    fluid_viscosity: float
    shear_moduli: np.ndarray
    capillary_numbers: np.ndarray
    reference_shear_rates: np.ndarray
    advance: Any
    flow_axis: int
    gradient_axis: int

    def initial_state(self) -> SceneState:
        """Fluid at rest (or at the inflow velocity), cells undeformed at their centres."""
        velocity = None
        if self.scene.geometry == "couette":
            # start from the steady linear profile (the walls at y = ½ and W + ½ move at ∓γ̇W/2): otherwise
            # the shear needs ~W²/ν steps to diffuse in from the walls
            shape = self.config.shape
            width = int(self.scene.size["width"])
            y = np.arange(shape[1]) - 0.5 * (width + 1)
            velocity = np.zeros((3, *shape))
            velocity[0] = (self.scene.shear_rate * y)[None, :, None]
        elif self.scene.inlet_velocity is not None:
            u = np.zeros(3)
            u[self.flow_axis] = self.scene.inlet_velocity
            velocity = np.where(self.config.geometry.fluid, 1.0, 0.0)[None] * u[:, None, None, None]
        f = lbm.initial_state(self.config, velocity=velocity)
        positions = None
        if self.scene.cells:
            centers = _cell_centers(self.scene, self.config.geometry)
            radii = np.array([c.radius for c in self.scene.cells])
            unit = np.asarray(self.mesh.points)
            positions = jnp.asarray(centers[:, None, :] + radii[:, None, None] * unit[None], _cell_dtype())
        return SceneState(f, positions, jnp.asarray(0, jnp.int32))

    def run(self, state: SceneState, n_steps: int) -> SceneState:
        """Advance ``n_steps`` coupled steps (no outputs, no checkpoints: see :mod:`jaxprint.simulate`)."""
        return self.advance(state, self.params, int(n_steps))

    def lowered_text(self, n_steps: int = 1) -> str:
        """The compiled (optimized) HLO of ``advance`` for ``n_steps`` — used to prove which effects are in."""
        state = self.initial_state()
        return self.advance.lower(state, self.params, int(n_steps)).compile().as_text()

    def observe(self, state: SceneState) -> dict:
        """Per-cell observables and fluid summaries (NumPy, lattice units); see :func:`cell_observables`."""
        out: dict[str, Any] = {"step": int(state.step)}
        if state.positions is not None:
            obs = _observe_cells(
                state.positions, self.geometry, self.params.materials, self.flow_axis, self.gradient_axis
            )
            out.update({k: np.asarray(v) for k, v in obs.items()})
        return out


def _cell_dtype():
    return jnp.result_type(float)  # float64 when x64 is enabled (the CLI and tests), else float32


def _cell_centers(scene: Scene, geometry: lbm.Geometry) -> np.ndarray:
    center = _domain_center(geometry)
    return np.array([center if c.center is None else np.asarray(c.center, float) for c in scene.cells])


def _ink(scene: Scene):
    if scene.ink is None:
        return None
    spec = dict(scene.ink)
    model = str(spec.pop("model")).lower()
    if model == "newtonian":
        raise ValueError("Scene: a Newtonian fluid is given by 'relaxation_time', not by an ink table")
    regularization = {k: spec.pop(k) for k in REGULARIZATION_KEYS if k in spec}
    ink = rheology.make_ink(model, **{k: float(v) for k, v in spec.items()})
    if model not in YIELD_STRESS_MODELS:
        if regularization:
            raise ValueError(
                f"Scene: {sorted(regularization)} apply to yield-stress inks only, not to {model!r}"
            )
        return ink
    method = str(
        regularization.pop(
            "regularization", "papanastasiou" if "M" in regularization else "bercovier-engelman"
        )
    )
    return rheology.Regularized(ink, method, **{k: float(v) for k, v in regularization.items()})


def _viscosity(scene: Scene, ink) -> float:
    if ink is None:
        return lbm.CS2 * (scene.relaxation_time - 0.5)
    return float(ink.viscosity(jnp.asarray(0.0)))


def _stack(trees):
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *trees)


@functools.partial(jax.jit, static_argnums=(3, 4))
def _observe_cells(positions, geometry, materials, flow_axis: int, gradient_axis: int) -> dict:
    observe = functools.partial(cell_observables, flow_axis=flow_axis, gradient_axis=gradient_axis)
    return jax.vmap(observe)(positions, geometry, materials)


def cell_observables(
    positions, geometry: mesh.ReferenceGeometry, material, flow_axis: int = 0, gradient_axis: int = 1
):
    """One cell's centre, Taylor deformation (pub2 eq. 23), inclination, von Mises cell stress (thesis (4.4),
    V0-weighted), volume ratio, and the minimum element Jacobian.

    The inclination θ is the angle of the major axis of the inertia ellipsoid from the flow direction towards
    the gradient direction, in (−π/2, π/2] (Roscoe's θ, :class:`jaxprint.roscoe.ShearState`).
    """
    theta, mass = hyperelastic.inertia_tensor(positions, geometry)
    _, vectors = jnp.linalg.eigh(theta)
    major = vectors[:, 0]  # smallest moment of inertia ↔ longest axis
    angle = jnp.arctan2(major[gradient_axis], major[flow_axis])
    angle = jnp.where(angle > 0.5 * jnp.pi, angle - jnp.pi, angle)
    angle = jnp.where(angle <= -0.5 * jnp.pi, angle + jnp.pi, angle)
    vol = hyperelastic.element_volumes(positions, geometry)
    centroid = jnp.mean(positions[geometry.tetrahedra], axis=1)
    center = jnp.sum(vol[:, None] * centroid, axis=0) / jnp.sum(vol)
    return {
        "center": center,
        "taylor_deformation": hyperelastic.taylor_deformation(positions, geometry),
        "inclination": angle,
        "cell_stress": hyperelastic.cell_stress(positions, geometry, material),
        "volume_ratio": mass / jnp.sum(geometry.volume),
        "min_jacobian": jnp.min(hyperelastic.jacobians(positions, geometry)),
        "semi_axes": hyperelastic.semi_axes(positions, geometry),
    }


def _repulsion_energy(positions, surface, strength, cutoff, n_cells: int):
    """Σ over surface-vertex pairs of different cells of k/2 (d_c − d)² for d < d_c."""
    s = positions[:, surface].reshape(-1, 3)
    owner = jnp.repeat(jnp.arange(n_cells), surface.shape[0])
    diff = s[:, None, :] - s[None, :, :]
    sq = jnp.sum(diff * diff, axis=-1)
    other = owner[:, None] != owner[None, :]
    near = other & (sq < cutoff * cutoff)
    d = jnp.sqrt(jnp.where(near, sq, 1.0))
    return 0.25 * strength * jnp.sum(jnp.where(near, (cutoff - d) ** 2, 0.0))  # ½ for the double count


def _build_advance(config: lbm.LBMConfig, n_cells: int, kernel: str, surface, cutoff: float, repulsion: bool):
    raw = lbm.step_function(config)
    shape = config.shape
    dtype = jnp.dtype(config.dtype)

    def elastic_energy(y, geometry, materials):
        return jnp.sum(jax.vmap(hyperelastic.total_energy)(y, geometry, materials))

    def one(state: SceneState, params: SceneParams, geometry) -> SceneState:
        f = state.f
        if n_cells == 0:  # no cells: the plain LB step, no IBM code at all
            f, _ = raw(f, params.lbm)
            return SceneState(f.astype(dtype), None, state.step + 1)
        y = state.positions
        energy = elastic_energy
        if repulsion:

            def energy(y, geometry, materials):
                return elastic_energy(y, geometry, materials) + _repulsion_energy(
                    y, surface, params.repulsion_strength, cutoff, n_cells
                )

        forces = -jax.grad(energy)(y, geometry, params.materials)
        flat = y.reshape(-1, 3)
        field = ibm.spread(forces.reshape(-1, 3).astype(dtype), flat.astype(dtype), shape, kernel)
        f, _ = raw(f, params.lbm, field)
        f = f.astype(dtype)
        total = field
        if config.body_force:
            total = field + params.lbm.body_force.astype(dtype)[:, None, None, None]
        _, u = lbm.macroscopic(f, total)
        y = y + ibm.interpolate(u, flat.astype(dtype), kernel).astype(y.dtype).reshape(y.shape)
        return SceneState(f, y, state.step + 1)

    @functools.partial(jax.jit, static_argnums=3)
    def advance(state: SceneState, params: SceneParams, geometry, n: int) -> SceneState:
        return jax.lax.fori_loop(0, n, lambda _, s: one(s, params, geometry), state)

    return advance


#: Magic parameters Λ for which an immersed-boundary cell's deformation was measured not to depend on the
#: resolution (benchmarks/scene_couette.py: Λ = 9/4; 1 is within 3 points of it at R = 6). Outside, warn.
IBM_MAGIC_RANGE = (1.0, 4.0)


def _warn_about_magic(scene: Scene) -> None:
    """Warn when cells are coupled to a Newtonian BGK/TRT fluid at a magic parameter far from 9/4."""
    if not scene.cells or scene.ink is not None or scene.collision == "mrt":
        return
    if scene.collision == "bgk":
        magic = (scene.relaxation_time - 0.5) ** 2
    else:
        default = next(f.default for f in dataclasses.fields(lbm.LBMParams) if f.name == "magic")
        magic = default if scene.magic is None else scene.magic
    low, high = IBM_MAGIC_RANGE
    if not low <= magic <= high:
        warnings.warn(
            f"Scene: cells coupled with collision = {scene.collision!r} at magic parameter Λ = {magic:.3g}; at a "
            "few lattice spacings per cell radius the immersed-boundary cell's deformation depends on Λ "
            "(Couette cell at R = 6: +10 % from Roscoe at Λ = 1/4 = BGK τ = 1, −21 % at Λ = 25/4, against −5.5 % "
            "at Λ = 9/4, where it does not depend on R; docs/scenes.md 'Accuracy'). Use collision = 'trt' with "
            "magic = 2.25.",
            UserWarning,
            stacklevel=3,
        )


def compile_scene(scene: Scene) -> CompiledScene:
    """Build the LB configuration, the cell meshes and materials, and the jitted coupled step of ``scene``.

    Raises ``ValueError`` for inconsistent scenes (cells outside the fluid, overlapping cells, a Couette
    wall speed above 0.1 (Mach > 0.17), relaxation times outside (½, 10]).
    """
    _warn_about_magic(scene)
    geometry = _geometry(scene)
    ink = _ink(scene)
    flow_axis = 0 if scene.geometry in ("couette", "box") else 2
    gradient_axis = 1 if scene.geometry in ("couette", "box") else 0
    config = lbm.LBMConfig(
        geometry=geometry,
        collision=scene.collision,
        newtonian=ink is None,
        body_force=scene.body_force is not None,
        force_field=bool(scene.cells),
        dtype=scene.dtype,
        diagnostics=False,
    )
    boundary_velocity = None
    k = geometry.velocity_boundaries
    if k:
        boundary_velocity = np.zeros((k, 3))
        if scene.geometry == "couette":
            wall_speed = 0.5 * scene.shear_rate * int(scene.size["width"])
            check_value("Scene", "wall speed γ̇W/2", wall_speed, low=-0.1, high=0.1, unit="Δx/Δt")
            boundary_velocity[0, 0] = -wall_speed
            boundary_velocity[1, 0] = wall_speed
        else:
            check_value("Scene", "inlet_velocity", scene.inlet_velocity, low=-0.1, high=0.1, unit="Δx/Δt")
            boundary_velocity[:, flow_axis] = scene.inlet_velocity
    lbm_params = lbm.LBMParams(
        relaxation_time=scene.relaxation_time,
        ink=ink,
        body_force=None if scene.body_force is None else np.asarray(scene.body_force, float),
        boundary_velocity=boundary_velocity,
        **({} if scene.magic is None else {"magic": scene.magic}),
    )
    eta = _viscosity(scene, ink)
    n_cells = len(scene.cells)
    unit_mesh, stacked, materials = None, None, None
    moduli = np.zeros(0)
    ca = np.zeros(0)
    rates = np.zeros(0)
    surface = None
    if n_cells:
        sizes = {c.element_size for c in scene.cells}
        if len(sizes) != 1:
            raise ValueError(f"Scene: all cells must share one element_size (got {sorted(sizes)})")
        unit_mesh = mesh.default_sphere(sizes.pop())
        geometries, mats = [], []
        moduli, ca, rates = [], [], []
        for i, cell in enumerate(scene.cells):
            rate = cell.reference_shear_rate if cell.reference_shear_rate is not None else scene.shear_rate
            if cell.capillary_number is not None:
                if rate is None:
                    raise ValueError(
                        f"Scene: cell {i} gives 'capillary_number' but the scene has no shear rate; give "
                        "'reference_shear_rate' or 'shear_modulus'"
                    )
                mu = eta * rate / cell.capillary_number
            else:
                mu = cell.shear_modulus
            moduli.append(mu)
            rates.append(np.nan if rate is None else rate)
            ca.append(np.nan if rate is None else eta * rate / mu)
            geometries.append(mesh.reference_geometry(mesh.scaled(unit_mesh, cell.radius)))
            E = 2.0 * mu * (1.0 + cell.poisson_ratio)
            mats.append(hyperelastic.MooneyRivlin(E=E, nu=cell.poisson_ratio, w=cell.w))
        stacked = _stack(geometries)
        materials = _stack(mats)
        moduli, ca, rates = np.array(moduli), np.array(ca), np.array(rates)
        _check_cells(scene, geometry, unit_mesh)
        surface = geometries[0].surface_vertices
    repulsion = n_cells >= 2 and scene.repulsion_strength > 0
    advance = _build_advance(config, n_cells, scene.kernel, surface, float(scene.repulsion_range), repulsion)
    params = SceneParams(
        lbm_params,
        materials,
        jnp.asarray(scene.repulsion_strength, _cell_dtype()) if repulsion else None,
    )
    return CompiledScene(
        scene=scene,
        config=config,
        params=params,
        mesh=unit_mesh,
        geometry=stacked,
        fluid_viscosity=eta,
        shear_moduli=moduli,
        capillary_numbers=ca,
        reference_shear_rates=rates,
        advance=_Advance(advance, stacked),
        flow_axis=flow_axis,
        gradient_axis=gradient_axis,
    )


class _Advance:
    """``advance(state, params, n)`` with the stacked reference geometry bound (keeps ``lower`` available)."""

    def __init__(self, advance, geometry):
        self._advance = advance
        self._geometry = geometry

    def __call__(self, state, params, n):
        return self._advance(state, params, self._geometry, int(n))

    def lower(self, state, params, n):
        return self._advance.lower(state, params, self._geometry, int(n))


def _check_cells(scene: Scene, geometry: lbm.Geometry, unit_mesh) -> None:
    centers = _cell_centers(scene, geometry)
    solid = ~geometry.fluid
    width = ibm.support_width(scene.kernel)
    shape = np.array(geometry.shape)
    for i, (cell, c) in enumerate(zip(scene.cells, centers, strict=True)):
        if np.any(c < 0) or np.any(c > shape - 1):
            raise ValueError(f"Scene: cell {i} centre {tuple(c)} is outside the domain {tuple(shape)}")
        points = c + cell.radius * np.asarray(unit_mesh.points)
        weight = np.asarray(ibm.solid_weight(jnp.asarray(points), jnp.asarray(solid), scene.kernel))
        if np.any(weight > 0):
            v = int(np.argmax(weight))
            raise ValueError(
                f"Scene: cell {i} (centre {tuple(np.round(c, 2))}, radius {cell.radius}) reaches a wall: vertex {v} "
                f"at {tuple(np.round(points[v], 2))} has its {width}-point kernel in a non-fluid node; move it inwards"
            )
        for j in range(i):
            gap = np.linalg.norm(c - centers[j]) - cell.radius - scene.cells[j].radius
            if gap < 0:
                raise ValueError(
                    f"Scene: cells {j} and {i} overlap (centre distance minus radii = {gap:.3g})"
                )
    if not math.isfinite(float(np.sum(centers))):
        raise ValueError("Scene: non-finite cell centre")
