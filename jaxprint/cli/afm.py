"""``jaxprint afm simulate`` and ``jaxprint afm master-curves``: AFM compression of cells; the reader of the
cell-compression CSV that ``jaxprint fit afm`` (:mod:`jaxprint.cli.afm_fit`) uses for the cell models.

* ``afm simulate``: the force–deformation curve of a cell (radius, E, ν, w) compressed between plates, or the
  force–indentation curve under a colloidal probe (``--probe-radius``), as a table, JSON, CSV, a figure with
  the Hertz comparison, and optionally the deformed meshes for ParaView (``--meshes DIR``: one VTU per point).
* ``afm master-curves``: re-make the cached dimensionless curves that ``fit afm`` uses.
* :func:`read_curve_csv`: a compression CSV with a header with units in brackets: ``force [nN]`` and one of
  ``deformation [-]``, ``indentation [um]`` (the compression Δ, or for a probe its displacement since contact)
  or ``gap [um]``; optionally ``sigma [nN]``.

Registered by :func:`jaxprint.cli.build_parser` (:func:`add_parser`). Usage: ``docs/afm.md``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

__all__ = ["add_parser", "read_curve_csv"]

FORCE_NAMES = ("force", "f", "load")
DEFORMATION_NAMES = ("deformation", "strain", "delta", "compression_ratio", "relative_compression")
INDENTATION_NAMES = ("indentation", "displacement", "compression", "approach", "delta_z")
GAP_NAMES = ("gap", "plate_distance", "separation", "height")
SIGMA_NAMES = ("sigma", "force_sigma", "uncertainty", "error")


# =========================================================================================== data


def _unit_factor(unit: str | None, si_unit: str, where: str, column: str) -> float:
    from ..io import column_factor

    return column_factor(unit, si_unit, where, column)


def read_curve_csv(path, radius: float, probe_radius: float | None = None):
    """Read a force curve from CSV into :class:`jaxprint.fit.afm.AFMData` (SI).

    Compression (``probe_radius=None``): δ from ``deformation [-]`` (or ``[%]``), from the compression
    ``indentation [um]`` as Δ/(2R), or from ``gap [um]`` as (2R − gap)/(2R). Probe: ``indentation [um]`` /R.
    ``force [nN]`` (any force unit; a bare header is N) and an optional ``sigma``. Lines starting with ``#``
    and blank lines are skipped; delimiters: comma, semicolon or tab.
    """
    import numpy as np

    from ..fit.afm import AFMData
    from ..io import find_column, is_number, read_table_rows, split_header_cell

    path = Path(path)
    where, header, data_rows = read_table_rows(path)
    if all(is_number(c) for c in header):
        raise ValueError(f"{where}: no header row; name the columns, e.g. 'deformation [-], force [nN]'")
    split = [split_header_cell(c) for c in header]
    names = [n for n, _ in split]
    force_col = find_column(names, FORCE_NAMES, "force", where, header)
    kinds = {
        "deformation": [i for i, n in enumerate(names) if n in DEFORMATION_NAMES],
        "indentation": [i for i, n in enumerate(names) if n in INDENTATION_NAMES],
        "gap": [i for i, n in enumerate(names) if n in GAP_NAMES],
    }
    found = {k: v for k, v in kinds.items() if v}
    if len(found) != 1 or len(next(iter(found.values()))) != 1:
        raise ValueError(
            f"{where}: need exactly one of a deformation [-], indentation [length] or gap [length] column; "
            f"the header has {header}"
        )
    kind, (x_col,) = next(iter(found.items()))
    if probe_radius is not None and kind != "indentation":
        raise ValueError(
            f"{where}: a colloidal-probe curve needs an 'indentation [length]' column, not {kind}"
        )
    sigma_hits = [i for i, n in enumerate(names) if n in SIGMA_NAMES]
    sigma_col = sigma_hits[0] if sigma_hits else None
    force_factor = _unit_factor(split[force_col][1], "N", where, header[force_col])
    x_factor = _unit_factor(split[x_col][1], "" if kind == "deformation" else "m", where, header[x_col])
    sigma_factor = (
        None if sigma_col is None else _unit_factor(split[sigma_col][1], "N", where, header[sigma_col])
    )
    rows = {"x": [], "force": [], "sigma": []}
    for number, row in data_rows:
        for key, col, factor in (
            ("x", x_col, x_factor),
            ("force", force_col, force_factor),
            ("sigma", sigma_col, sigma_factor),
        ):
            if col is None:
                continue
            here = f"{path}: line {number}, column {header[col]!r}"
            if col >= len(row) or not row[col]:
                raise ValueError(f"{here}: missing value")
            if not is_number(row[col]):
                raise ValueError(f"{here}: {row[col]!r} is not a number")
            value = float(row[col]) * factor
            if not math.isfinite(value):
                raise ValueError(f"{here}: {row[col]!r} must be finite")
            rows[key].append(value)
    if len(rows["x"]) < 2:
        raise ValueError(f"{path}: need at least 2 data rows, got {len(rows['x'])}")
    x = np.asarray(rows["x"])
    force = np.asarray(rows["force"])
    if kind == "deformation":
        deformation = x
    elif kind == "indentation":
        deformation = x / (radius if probe_radius is not None else 2.0 * radius)
    else:
        deformation = (2.0 * radius - x) / (2.0 * radius)
    sigma = np.asarray(rows["sigma"]) if sigma_col is not None else None
    order = np.argsort(deformation, kind="stable")
    description = f"{len(x)} points from {path.name} ({kind} column {header[x_col]!r})"
    return AFMData(
        deformation=deformation[order],
        force=force[order],
        radius=radius,
        sigma=None if sigma is None else sigma[order],
        probe_radius=probe_radius,
        description=description,
    )


# =========================================================================================== parsers


def quantity(args, name: str, unit: str, *, positive: bool = True):
    from ..units import parse_quantity

    value = getattr(args, name)
    if value is None:
        return None
    option = "--" + name.replace("_", "-")
    parsed = parse_quantity(value, unit, option)
    if positive and not parsed > 0:
        raise ValueError(
            f"{option}: {value!r} = {parsed:g} {unit} is outside the valid range (0, inf) {unit}"
        )
    return parsed


def _floats(text: str, option: str) -> list[float]:
    try:
        return [float(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise ValueError(f"{option}: expected comma-separated numbers, got {text!r}") from None


def add_parser(commands) -> argparse.ArgumentParser:
    """Register ``jaxprint afm`` (``simulate``, ``master-curves``) on the sub-command action ``commands``."""
    afm = commands.add_parser(
        "afm",
        allow_abbrev=False,
        help="AFM compression / colloidal-probe indentation of a hyperelastic cell",
        description="Quasi-static AFM experiments on a meshed Mooney-Rivlin cell: parallel-plate compression "
        "and colloidal-probe indentation (docs/afm.md).",
    )
    actions = afm.add_subparsers(dest="afm_command", metavar="ACTION", parser_class=type(afm))
    actions.required = True
    sim = actions.add_parser(
        "simulate",
        allow_abbrev=False,
        help="force-deformation curve of a cell",
        description="Simulate the compression of a spherical cell between frictionless plates (or its "
        "indentation by a colloidal probe with --probe-radius) and print the force curve with the Hertz "
        "comparison. Example: jaxprint afm simulate --radius 8.6um --E 200Pa --w 0.25 --max-deformation 0.6",
    )
    cell = sim.add_argument_group("cell")
    cell.add_argument("--radius", metavar="LENGTH", required=True, help="cell radius R, e.g. 8.6um")
    cell.add_argument("--E", metavar="STRESS", required=True, help="Young's modulus, e.g. 200Pa")
    cell.add_argument("--nu", metavar="NU", default="0.48", help="Poisson ratio (default 0.48)")
    cell.add_argument("--w", metavar="W", default="1", help="Mooney-Rivlin ratio in [0, 1] (1 = neo-Hookean)")
    cell.add_argument(
        "--element-size",
        metavar="H",
        type=float,
        default=0.15,
        help="mesh size in units of R (default 0.15: 6039 tetrahedra; cached: 0.3, 0.2, 0.15)",
    )
    cell.add_argument("--mesh", metavar="FILE", help="use this mesh (any meshio format) instead of a sphere")
    load = sim.add_argument_group("load")
    load.add_argument("--max-deformation", metavar="DELTA", help="plates: largest deformation (default 0.5)")
    load.add_argument(
        "--probe-radius", metavar="LENGTH", help="colloidal probe of this radius instead of plates"
    )
    load.add_argument(
        "--max-indentation", metavar="LENGTH", help="probe: largest indentation (default 0.3 R)"
    )
    load.add_argument("--points", type=int, default=20, metavar="N", help="points on the curve (default 20)")
    out = sim.add_argument_group("output")
    out.add_argument("--json", action="store_true", help="print a JSON object (SI units)")
    out.add_argument(
        "--csv", metavar="FILE", help="write the curve as CSV (deformation/indentation, force [N], ...)"
    )
    out.add_argument(
        "--plot", metavar="FILE", help="write the curve with the Hertz comparison (PNG, PDF, SVG)"
    )
    out.add_argument(
        "--meshes",
        metavar="DIR",
        help="write the deformed mesh of every point as DIR/point_NNN.vtu (ParaView)",
    )
    out.add_argument("--force", action="store_true", help="overwrite existing output files")
    sim.set_defaults(handler=_run_simulate)

    master = actions.add_parser(
        "master-curves",
        allow_abbrev=False,
        help="re-make the dimensionless master curves used by 'jaxprint fit afm'",
        description="Simulate f = F/(E R^2) of plate compression over a grid of w, nu and deformation and write "
        "the table (npz). The shipped table is jaxprint/data/afm_master_curves.npz. Takes minutes per curve "
        "on a loaded 2-core machine.",
    )
    master.add_argument("--output", metavar="FILE", required=True, help="the npz file to write")
    master.add_argument("--w", metavar="LIST", help="w values (default 0.25,0.5,0.75,1: the shipped table's)")
    master.add_argument(
        "--nu",
        metavar="LIST",
        help="nu values (default 0.48; the shipped table has 0.3,0.35,0.4,0.45,0.465,0.48,0.49)",
    )
    master.add_argument(
        "--max-deformation",
        type=float,
        default=0.7,
        metavar="DELTA",
        help="default 0.7 (the shipped table's)",
    )
    master.add_argument("--step", type=float, default=0.025, metavar="DELTA", help="deformation step (0.025)")
    master.add_argument("--element-size", type=float, default=0.15, metavar="H", help="mesh size (0.15)")
    master.add_argument("--force", action="store_true", help="overwrite an existing file")
    master.set_defaults(handler=_run_master)
    return afm


# =========================================================================================== simulate


def _material(args):
    from .. import hyperelastic

    E = quantity(args, "E", "Pa")
    nu = float(args.nu)
    w = float(args.w)
    return hyperelastic.MooneyRivlin(E=E, nu=nu, w=w), E, nu, w


def _run_simulate(args) -> int:
    import numpy as np

    from .. import afm, mesh
    from ..io import agg_figure, check_plot_suffix
    from .common import check_outputs

    radius = quantity(args, "radius", "m")
    material, E, nu, w = _material(args)
    if args.points < 1:
        raise ValueError(f"--points must be >= 1, got {args.points}")
    check_outputs(  # refuse before computing anything
        {"--csv": args.csv, "--plot": args.plot},
        args.force,
        inputs={"--mesh": args.mesh},
        folders={"--meshes": args.meshes},
    )
    if args.plot is not None:
        check_plot_suffix(args.plot, "--plot")
    indentation = quantity(args, "max_indentation", "m")
    if indentation is not None and not indentation < 1.9 * radius:  # afm.indent's limit, named by the option
        raise ValueError(
            f"--max-indentation: {args.max_indentation!r} = {indentation * 1e6:g} um is outside the valid range "
            f"(0, {1.9 * radius * 1e6:g}) um: the probe must stay above the plate, below 1.9 times the cell "
            f"radius (--radius {radius * 1e6:g} um)"
        )
    cell = mesh.read(args.mesh) if args.mesh else mesh.default_sphere(args.element_size)
    height = float(np.ptp(np.asarray(cell.points)[:, 2]))
    cell = cell.scaled(2.0 * radius / height)
    probe = quantity(args, "probe_radius", "m")
    if probe is None:
        top = float(args.max_deformation) if args.max_deformation is not None else 0.5
        if not 0 < top < 0.95:
            raise ValueError(f"--max-deformation must lie in (0, 0.95), got {top}")
        x = np.linspace(0.0, top, args.points + 1)[1:]
        curve = afm.compress(cell, material, x)
        x_name, x_unit = "deformation", "-"
        hertz = np.asarray(afm.hertz_two_plate(x, E, nu, radius))
    else:
        top = indentation or 0.3 * radius
        x = np.linspace(0.0, top, args.points + 1)[1:]
        curve = afm.indent(cell, material, probe, x)
        x_name, x_unit = "indentation", "m"
        hertz = np.asarray(afm.hertz_indentation(x, E, nu, radius, probe))
    columns = {
        f"{x_name} [{x_unit}]": x,
        "force [N]": curve.force,
        "force_bottom [N]": curve.force_bottom,
        "hertz_force [N]": hertz,
        "cell_stress [Pa]": curve.cell_stress,
        "taylor_deformation [-]": curve.taylor_deformation,
        "volume_ratio [-]": curve.volume_ratio,
    }
    if args.json:
        out = {
            "inputs": {
                "radius": radius,
                "E": E,
                "nu": nu,
                "w": w,
                "probe_radius": probe,
                "points": args.points,
                "element_size": args.element_size,
                "mesh": args.mesh,
            },
            "mesh": {"vertices": cell.n_vertices, "tetrahedra": cell.n_tetrahedra},
            "curve": {k.split(" [")[0]: np.asarray(v).tolist() for k, v in columns.items()},
            "converged": curve.converged.tolist(),
            "anchor_reaction": curve.anchor_reaction.tolist(),
            "seconds": curve.seconds,
        }
        print(json.dumps(out, indent=2, allow_nan=True))
    else:
        what = "plate compression" if probe is None else f"colloidal probe R_p = {probe * 1e6:g} um"
        print(
            f"{what} of a cell R = {radius * 1e6:g} um, E = {E:g} Pa, nu = {nu:g}, w = {w:g} "
            f"({cell.n_tetrahedra} tetrahedra, {curve.seconds:.1f} s)"
        )
        head = f"{x_name + (' [um]' if x_unit == 'm' else ''):>16} {'F [nN]':>12} {'Hertz [nN]':>12} {'stress [Pa]':>12} {'D':>8} {'V/V0':>8}"
        print(head)
        scale = 1e6 if x_unit == "m" else 1.0
        for i in range(len(x)):
            print(
                f"{x[i] * scale:>16.5g} {curve.force[i] * 1e9:>12.5g} {hertz[i] * 1e9:>12.5g} "
                f"{curve.cell_stress[i]:>12.5g} {curve.taylor_deformation[i]:>8.4f} {curve.volume_ratio[i]:>8.4f}"
            )
    if args.csv is not None:
        from ..io import write_profiles_csv

        write_profiles_csv(args.csv, columns, overwrite=args.force)
        print(f"wrote {args.csv}", file=sys.stderr)
    if args.plot is not None:
        figure = agg_figure(figsize=(6.4, 4.6), layout="constrained")
        ax = figure.add_subplot()
        scale = 1e6 if x_unit == "m" else 100.0
        ax.plot(x * scale, curve.force * 1e9, "o-", label=f"simulation (w = {w:g})")
        ax.plot(x * scale, hertz * 1e9, "--", label="Hertz")
        ax.set_xlabel("indentation [µm]" if x_unit == "m" else "deformation δ [%]")
        ax.set_ylabel("force [nN]")
        ax.grid(alpha=0.3)
        ax.legend()
        figure.savefig(args.plot, dpi=120)
        print(f"wrote {args.plot}", file=sys.stderr)
    if args.meshes is not None and curve.positions is not None:
        from .. import mesh as mesh_module

        folder = Path(args.meshes)
        folder.mkdir(parents=True, exist_ok=True)
        for i, positions in enumerate(curve.positions):
            if curve.converged[i]:
                mesh_module.write(folder / f"point_{i:03d}.vtu", cell, positions, force=args.force)
        print(f"wrote {int(curve.converged.sum())} meshes to {folder}", file=sys.stderr)
    return 0 if curve.converged.all() else 1


def _run_master(args) -> int:
    import numpy as np

    from .._afm import master as _afm_master
    from ..io import check_can_write

    check_can_write(args.output, args.force)
    w = _floats(args.w, "--w") if args.w else _afm_master.DEFAULT_W
    nu = _floats(args.nu, "--nu") if args.nu else _afm_master.DEFAULT_NU
    if not (0 < args.step <= args.max_deformation < 0.95):
        raise ValueError("need 0 < --step <= --max-deformation < 0.95")
    deformation = np.round(np.arange(1, int(round(args.max_deformation / args.step)) + 1) * args.step, 9)
    curves = _afm_master.compute(
        w, nu, deformation, args.element_size, progress=lambda text: print(text, file=sys.stderr, flush=True)
    )
    _afm_master.save(args.output, curves, force=args.force)
    print(f"wrote {args.output} (deformation up to {curves.max_deformation:g})", file=sys.stderr)
    return 0
