"""``jaxprint simulate SCENE.toml``: run a lattice Boltzmann / immersed-boundary scene.

``jaxprint simulate examples/scenes/couette_cell.toml --out couette.h5 [--resume] [--json] [--steps N]
[--paraview DIR] [--force] [--quiet]`` compiles the scene (:mod:`jaxprint.scene`), runs it with HDF5 outputs and
checkpoints (:mod:`jaxprint.simulate`), shows a progress bar on stderr, and prints a summary at the end: per
cell the final Taylor deformation, inclination and capillary number (and Roscoe's prediction for a Couette
scene). ``--json`` prints the summary as JSON instead. Scene files: ``docs/scenes.md``. Exit status 3 when the
simulation stops on a blow-up or an invalid cell state (the message names the step and the node, vertex or
element).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

__all__ = ["add_parser"]


def add_parser(commands) -> None:
    parser = commands.add_parser(
        "simulate",
        allow_abbrev=False,
        help="run a lattice Boltzmann scene (cells in shear flow, in the nozzle, at its inlet and exit)",
        description="Run a scene file (TOML; examples in examples/scenes/, format in docs/scenes.md). Writes an "
        "HDF5 time series (per cell: centre, Taylor deformation, inclination, stress; fluid slices) and a "
        "checkpoint next to it; --resume continues an interrupted run.",
    )
    parser.add_argument("scene", metavar="SCENE.toml", help="scene file")
    parser.add_argument("--out", metavar="RUN.h5", help="output time series (default: <scene name>.h5)")
    parser.add_argument("--resume", action="store_true", help="continue from RUN.checkpoint.h5")
    parser.add_argument("--force", action="store_true", help="overwrite existing outputs")
    parser.add_argument("--steps", type=int, metavar="N", help="override the scene's number of steps")
    parser.add_argument("--paraview", metavar="DIR", help="also write .vtu cell meshes and .vtk fluid fields")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from .. import runner, simulate
    from .. import scene as scene_module

    path = Path(args.scene)
    if not path.is_file():
        raise FileNotFoundError(f"no scene file {path}")
    scene = scene_module.load_scene(path)
    if args.steps is not None:
        if args.steps < 1:
            raise ValueError(f"--steps = {args.steps} must be >= 1")
    out = Path(args.out) if args.out else Path(f"{scene.name}.h5")
    from .common import check_outputs

    check_outputs(  # the files themselves are checked by run_scene (--resume continues an existing one)
        {}, args.force, inputs={"SCENE.toml": path}, folders={"--out": out, "--paraview": args.paraview}
    )
    compiled = scene_module.compile_scene(scene)
    progress = None if (args.quiet or args.json) else sys.stderr
    try:
        _, result = simulate.run_scene(
            compiled,
            out,
            resume=args.resume,
            force=args.force,
            paraview=Path(args.paraview) if args.paraview else None,
            progress=progress,
            steps=args.steps,
        )
    except (scene_module.SceneError, runner.BlowUp) as error:
        if progress is not None:
            progress.write("\n")
        print(f"jaxprint: simulation stopped: {error}", file=sys.stderr)
        print(f"jaxprint: the time series up to the last output is in {out}", file=sys.stderr)
        return 3
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        simulate.print_summary(result)
    return 0
