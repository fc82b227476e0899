"""Running a scene: HDF5 time series, ParaView files, progress, checkpoints and a summary.

:func:`run_scene` drives a :class:`jaxprint.scene.CompiledScene` with :func:`jaxprint.runner.run`: every
``output_interval`` steps it records, per cell, the centre, Taylor deformation, inclination, von Mises cell stress,
semi-axes and volume ratio, and a velocity slice of the fluid, into an HDF5 file (``RUN.h5``); optionally it
writes the cell meshes (``.vtu``, with the per-tetrahedron von Mises stress) and the fluid fields (legacy
``.vtk`` structured points) for ParaView. A checkpoint (``RUN.checkpoint.h5``) is written every
``checkpoint_interval`` steps; ``resume=True`` continues from it and truncates the time series to the checkpoint,
so the resumed file equals an uninterrupted run's.

After every block the run stops with a :class:`jaxprint.scene.SceneError` naming the cell, the element or
vertex and the step if a tetrahedron inverted or a cell's kernel support reached a wall, and with a
:class:`jaxprint.runner.BlowUp` naming the lattice node (or cell vertex) and the step where a NaN appeared.

HDF5 layout (lattice units; attribute ``scene`` holds the scene as JSON):

* ``step`` (n,) — the recorded steps;
* ``cells/center`` (n, cells, 3), ``cells/taylor_deformation``, ``cells/inclination`` [rad],
  ``cells/cell_stress`` [lattice], ``cells/cell_stress_over_mu``, ``cells/volume_ratio`` (n, cells),
  ``cells/semi_axes`` (n, cells, 3); attributes ``shear_modulus``, ``capillary_number`` (cells,);
* ``fluid/velocity_slice`` (n, 3, a, b) through the domain centre (normal to z for Couette/box, normal to x
  for the pipe-like geometries along z), ``fluid/max_speed`` (n,).
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import h5py
import jax
import jax.numpy as jnp
import numpy as np

from . import __version__, hyperelastic, ibm, mesh, roscoe, runner
from .scene import CompiledScene, SceneError, SceneState

__all__ = ["run_scene", "summary", "write_vtk_fluid", "checkpoint_path"]


def checkpoint_path(out) -> Path:
    out = Path(out)
    return out.with_name(out.stem + ".checkpoint.h5")


def _slice(compiled: CompiledScene, velocity: np.ndarray) -> np.ndarray:
    shape = compiled.config.shape
    if compiled.flow_axis == 0:  # Couette/box: the x–y plane through the centre
        return velocity[:, :, :, shape[2] // 2]
    return velocity[:, shape[0] // 2, :, :]


@jax.jit
def _speed(f, field=None):
    from . import lbm

    _, u = lbm.macroscopic(f, field)
    return u, jnp.sqrt(jnp.max(jnp.sum(u * u, axis=0)))


class _Series:
    """The HDF5 time series, appended block by block (resizable datasets)."""

    def __init__(self, path: Path, compiled: CompiledScene, mode: str, truncate_to: int | None):
        self.path = path
        self.file = h5py.File(path, mode)
        self.compiled = compiled
        if "step" not in self.file:
            self.file.attrs["scene"] = json.dumps(compiled.scene.describe(), default=str)
            self.file.attrs["jaxprint"] = __version__
            self.file.create_dataset("step", (0,), maxshape=(None,), dtype="i8")
        if truncate_to is not None:
            steps = self.file["step"][()]
            keep = int(np.sum(steps <= truncate_to))
            for name in self._datasets():
                self.file[name].resize(keep, axis=0)

    def _datasets(self):
        names = []
        self.file.visit(lambda n: names.append(n) if isinstance(self.file[n], h5py.Dataset) else None)
        return names

    def _append(self, name: str, value) -> None:
        value = np.asarray(value)
        if name not in self.file:
            self.file.create_dataset(
                name, (0, *value.shape), maxshape=(None, *value.shape), dtype=value.dtype, chunks=True
            )
        dataset = self.file[name]
        n = dataset.shape[0]
        dataset.resize(n + 1, axis=0)
        dataset[n] = value

    def record(self, state: SceneState, velocity: np.ndarray, max_speed: float, observed: dict) -> None:
        self._append("step", int(state.step))
        self._append("fluid/max_speed", float(max_speed))
        self._append("fluid/velocity_slice", _slice(self.compiled, velocity).astype(np.float32))
        if "center" in observed:
            mu = self.compiled.shear_moduli
            for key in (
                "center",
                "taylor_deformation",
                "inclination",
                "cell_stress",
                "volume_ratio",
                "semi_axes",
            ):
                self._append(f"cells/{key}", observed[key])
            self._append("cells/cell_stress_over_mu", observed["cell_stress"] / mu)
            group = self.file["cells"]
            group.attrs["shear_modulus"] = mu
            group.attrs["capillary_number"] = self.compiled.capillary_numbers
        self.file.flush()

    def close(self):
        self.file.close()


def write_vtk_fluid(path: Path, velocity: np.ndarray, density: np.ndarray, labels: np.ndarray) -> None:
    """Legacy-VTK structured points (ParaView): point data ``velocity`` (vector), ``density``, ``label``."""
    nx, ny, nz = density.shape
    with open(path, "wb") as handle:
        header = (
            "# vtk DataFile Version 3.0\njaxprint fluid (lattice units)\nBINARY\nDATASET STRUCTURED_POINTS\n"
            f"DIMENSIONS {nx} {ny} {nz}\nORIGIN 0 0 0\nSPACING 1 1 1\nPOINT_DATA {nx * ny * nz}\n"
        )
        handle.write(header.encode())
        # VTK orders points x fastest: transpose (x, y, z) -> (z, y, x)
        handle.write(b"VECTORS velocity float\n")
        handle.write(np.ascontiguousarray(np.transpose(velocity, (3, 2, 1, 0)), ">f4").tobytes())
        handle.write(b"\nSCALARS density float 1\nLOOKUP_TABLE default\n")
        handle.write(np.ascontiguousarray(density.T, ">f4").tobytes())
        handle.write(b"\nSCALARS label int 1\nLOOKUP_TABLE default\n")
        handle.write(np.ascontiguousarray(labels.T, ">i4").tobytes())
        handle.write(b"\n")


def _write_paraview(folder: Path, compiled: CompiledScene, state: SceneState, velocity, force: bool) -> None:
    step = int(state.step)
    from . import lbm

    rho, _ = lbm.macroscopic(state.f)
    target = folder / f"fluid_{step:08d}.vtk"
    if target.exists() and not force:
        raise FileExistsError(f"{target} already exists; pass --force to overwrite")
    write_vtk_fluid(
        target, np.asarray(velocity), np.asarray(rho), np.asarray(compiled.config.geometry.labels)
    )
    if state.positions is None:
        return
    for i, cell in enumerate(compiled.scene.cells):
        positions = np.asarray(state.positions[i])
        geometry = jax.tree_util.tree_map(lambda x, i=i: x[i], compiled.geometry)
        material = jax.tree_util.tree_map(lambda x, i=i: x[i], compiled.params.materials)
        von_mises = np.asarray(hyperelastic.element_von_mises(jnp.asarray(positions), geometry, material))
        unit = mesh.scaled(compiled.mesh, cell.radius)
        mesh.write(
            folder / f"cell{i:03d}_{step:08d}.vtu",
            unit,
            positions=positions,
            cell_data={"von_mises": von_mises},
            force=force,
        )


def _check_cells(compiled: CompiledScene, state: SceneState, observed: dict) -> None:
    if state.positions is None:
        return
    step = int(state.step)
    for i, jmin in enumerate(observed["min_jacobian"]):
        if not jmin > hyperelastic.COLLAPSED_JACOBIAN:
            geometry = jax.tree_util.tree_map(lambda x, i=i: x[i], compiled.geometry)
            J = np.asarray(hyperelastic.jacobians(state.positions[i], geometry))
            e = int(np.argmin(J))
            raise SceneError(
                f"cell {i}: tetrahedron {e} inverted (J = {J[e]:.3g}) by step {step}; lower the shear rate or "
                "the capillary number, or refine the lattice (R in lattice units)"
            )
    solid = jnp.asarray(~compiled.config.geometry.fluid)
    if bool(np.any(~compiled.config.geometry.fluid)):
        for i in range(state.positions.shape[0]):
            weight = np.asarray(ibm.solid_weight(state.positions[i], solid, compiled.scene.kernel))
            if np.any(weight > 0):
                v = int(np.argmax(weight))
                where = tuple(round(float(x), 2) for x in np.asarray(state.positions[i, v]))
                raise SceneError(
                    f"cell {i}: vertex {v} at {where} reached a wall (its kernel support overlaps a non-fluid node) "
                    f"by step {step}; enlarge the domain or start the cell further from the wall"
                )


class _Progress:
    def __init__(self, total: int, start: int, stream=None):
        self.total, self.start, self.t0 = total, start, time.perf_counter()
        self.stream = stream

    def __call__(self, step: int) -> None:
        if self.stream is None:
            return
        done = (step - self.start) / max(self.total - self.start, 1)
        elapsed = time.perf_counter() - self.t0
        rate = (step - self.start) / elapsed if elapsed > 0 else 0.0
        eta = (self.total - step) / rate if rate > 0 else float("inf")
        bar = "#" * int(30 * done)
        eta_text = f"{eta:6.0f} s" if math.isfinite(eta) else "   ? s"
        self.stream.write(
            f"\r[{bar:<30}] {100 * done:5.1f} %  step {step}/{self.total}  {rate:7.1f} steps/s  ETA {eta_text}"
        )
        self.stream.flush()
        if step >= self.total:
            self.stream.write("\n")


def _blow_up_hint(compiled: CompiledScene) -> str:
    return (
        "populations 'f' are indexed (q, x, y, z), 'positions' (cell, vertex, component); lower the drive "
        "(Mach number), raise the relaxation time or the cell's shear modulus, or refine the lattice"
    )


def run_scene(
    compiled: CompiledScene,
    out,
    *,
    resume: bool = False,
    force: bool = False,
    paraview: Path | None = None,
    progress=None,
    steps: int | None = None,
    initial: SceneState | None = None,
) -> tuple[SceneState, dict]:
    """Run ``compiled`` to ``steps`` (default ``scene.steps``), writing ``out`` (HDF5) and its checkpoint.

    Returns the final state and :func:`summary`. ``paraview``: a folder for ``.vtu``/``.vtk`` files at every
    output. ``progress``: a text stream for a progress bar (e.g. ``sys.stderr``) or None. ``initial``: a
    starting state other than ``compiled.initial_state()`` (e.g. a pre-deformed cell).
    """
    scene = compiled.scene
    out = Path(out)
    total = scene.steps if steps is None else int(steps)
    ckpt = checkpoint_path(out)
    if out.exists() and not (resume or force):
        raise FileExistsError(
            f"{out} already exists; pass --resume to continue the run or --force to overwrite it"
        )
    if resume and not ckpt.exists():
        raise FileNotFoundError(f"cannot resume: no checkpoint {ckpt} next to {out}")
    if not out.parent.is_dir():
        raise FileNotFoundError(f"cannot write {out}: the folder {out.parent} does not exist")
    if paraview is not None:
        paraview = Path(paraview)
        paraview.mkdir(parents=True, exist_ok=True)
    if force and not resume:
        for path in (out, ckpt):
            if path.exists():
                path.unlink()
    metadata = {"scene": scene.describe(), "jaxprint": __version__}
    state = compiled.initial_state() if initial is None else initial
    start_step = 0
    if resume:
        _, start_step, _ = runner.load_checkpoint(ckpt, state, json.loads(json.dumps(metadata, default=str)))
    series = _Series(out, compiled, "a" if resume else "w", start_step if resume else None)
    bar = _Progress(total, start_step, progress)
    interval = scene.output_interval
    every = max(1, (scene.checkpoint_interval or interval) // interval)

    def advance(s, n):
        return compiled.advance(s, compiled.params, n)

    def on_block(s: SceneState, step: int) -> None:
        field = None
        observed = compiled.observe(s)
        velocity, max_speed = _speed(s.f, field)
        velocity = np.asarray(velocity)
        series.record(s, velocity, float(max_speed), observed)
        if paraview is not None:
            _write_paraview(paraview, compiled, s, velocity, force)
        _check_cells(compiled, s, observed)
        bar(step)

    t0 = time.perf_counter()
    try:
        if not resume:  # record the initial state
            on_block(state, 0)
        state, info = runner.run(
            advance,
            state,
            total,
            interval=interval,
            checkpoint=ckpt,
            resume=resume,
            force=True,
            metadata=json.loads(json.dumps(metadata, default=str)),
            on_block=on_block,
            blow_up_hint=_blow_up_hint(compiled),
            checkpoint_every=every,
        )
    finally:
        series.close()
    wall = time.perf_counter() - t0
    result = summary(compiled, state, wall_time=wall, start_step=info.start_step)
    result["output"] = str(out)
    result["checkpoint"] = str(ckpt)
    return state, result


def summary(
    compiled: CompiledScene, state: SceneState, wall_time: float | None = None, start_step: int = 0
) -> dict:
    """A JSON-able summary: steps, throughput, and per cell the final Taylor deformation, inclination (deg),
    capillary number, cell stress/µ, centre, and Roscoe's steady state at the same Ca for a Couette scene, or at
    the local Ca(r) = G r/(2µ) of the cell's current radial position for a Newtonian pipe scene."""
    steps = int(state.step)
    n_nodes = int(np.prod(compiled.config.shape))
    out: dict = {
        "scene": compiled.scene.name,
        "geometry": compiled.scene.geometry,
        "grid": list(compiled.config.shape),
        "steps": steps,
        "fluid_viscosity": compiled.fluid_viscosity,
    }
    if wall_time is not None:
        out["wall_time_s"] = wall_time
        out["mlups"] = n_nodes * (steps - start_step) / wall_time / 1e6 if wall_time > 0 else None
    cells = []
    if state.positions is not None:
        observed = compiled.observe(state)
        for i, cell in enumerate(compiled.scene.cells):
            ca = float(compiled.capillary_numbers[i])
            entry = {
                "cell": i,
                "radius": cell.radius,
                "w": cell.w,
                "shear_modulus": float(compiled.shear_moduli[i]),
                "capillary_number": ca if math.isfinite(ca) else None,
                "taylor_deformation": float(observed["taylor_deformation"][i]),
                "inclination_deg": math.degrees(float(observed["inclination"][i])),
                "cell_stress_over_mu": float(observed["cell_stress"][i] / compiled.shear_moduli[i]),
                "volume_ratio": float(observed["volume_ratio"][i]),
                "center": [float(v) for v in observed["center"][i]],
            }
            local_ca = None
            if compiled.scene.geometry == "couette" and math.isfinite(ca):
                local_ca = ca
            elif (
                compiled.scene.geometry == "pipe" and compiled.scene.body_force and compiled.scene.ink is None
            ):
                # Poiseuille shear stress at the cell centre, σ_f = G r/2 (pub4 eq. 6: Ca(r) = G r/(2µ))
                geometry = compiled.config.geometry
                axis_point = 0.5 * (np.array(geometry.shape[:2]) - 1)
                r = float(np.linalg.norm(np.asarray(observed["center"][i][:2]) - axis_point))
                local_ca = (
                    abs(float(compiled.scene.body_force[2])) * r / (2 * float(compiled.shear_moduli[i]))
                )
                entry["radial_position"] = r
                entry["local_capillary_number"] = local_ca
            if local_ca is not None:
                theory = roscoe.steady_shear(local_ca, cell.w, 1.0)
                if bool(theory.converged):
                    entry["roscoe_taylor_deformation"] = float(theory.taylor_deformation)
                    entry["roscoe_inclination_deg"] = math.degrees(float(theory.inclination))
            cells.append(entry)
    out["cells"] = cells
    return out


def print_summary(result: dict, stream=sys.stdout) -> None:
    """The human-readable end-of-run table."""
    stream.write(
        f"scene {result['scene']} ({result['geometry']}), grid {result['grid']}, {result['steps']} steps"
    )
    if result.get("wall_time_s") is not None:
        stream.write(f", {result['wall_time_s']:.1f} s ({result['mlups']:.2f} MLUPS incl. cells and outputs)")
    stream.write("\n")
    if result["cells"]:
        stream.write(
            f"{'cell':>4} {'Ca':>8} {'D':>8} {'theta[deg]':>10} {'sigma/mu':>9} {'V/V0':>7}  Roscoe D, theta\n"
        )
        for c in result["cells"]:
            ca = "-" if c["capillary_number"] is None else f"{c['capillary_number']:.4g}"
            theory = ""
            if "roscoe_taylor_deformation" in c:
                theory = f"  {c['roscoe_taylor_deformation']:.4f}, {c['roscoe_inclination_deg']:.2f}"
            stream.write(
                f"{c['cell']:>4} {ca:>8} {c['taylor_deformation']:>8.4f} {c['inclination_deg']:>10.2f} "
                f"{c['cell_stress_over_mu']:>9.4f} {c['volume_ratio']:>7.4f}{theory}\n"
            )
    stream.write(f"time series: {result.get('output')}\n")
