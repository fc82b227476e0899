"""``jaxprint assess``: the demo's pipeline on your own data — fit, needle flow, cells — into a report folder.

Inputs (``docs/user-guide.md``): a TOML job file (``jaxprint assess JOB.toml`` or ``--config JOB.toml``) and/or
options, the options taking precedence.

* the ink: a model with its parameters or a measured viscosity table, as for ``jaxprint pipe`` (``[ink]``), or
  capillary data to fit first (``[fit]`` / ``--capillary-csv``), as ``jaxprint fit capillary``; a fitted ink
  replaces the ``[ink]`` table;
* the printing needle and the drive (``[needle]``, ``[drive]``, ``[solver]``), as for ``jaxprint pipe``;
* the cells (``[cells]`` / ``--critical-stress``, ``--spread``, ``--mu``, ``--cell-radius``, ...): the survival
  threshold (thesis §3.3) and the Roscoe mechanics (default: pub3's cells, µ = 1 kPa, R_c = 8 µm);
* optionally ``[reference]`` (published values to compare the needle flow with) and ``[compare]
  viscosity_csv`` (a measured viscosity table solved side by side).

The bundled ``examples/alginate_21G.toml`` is a valid job file (its ``[demo.*]`` tables stand in for
``[fit]``, ``[cells]``, ``[reference]`` and ``[compare]``), so ``jaxprint assess examples/alginate_21G.toml
--output DIR`` (or ``--config examples/alginate_21G.toml``) reproduces ``jaxprint demo``. The report folder is
refused if it is not empty, unless ``--force``. Registered by :func:`jaxprint.cli.build_parser` through :func:`add_parser`.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the pipeline (numpy, JAX) is imported when it runs: `jaxprint --help` stays light
    from ..assess import Cells

__all__ = ["add_parser", "run", "read_job", "JOB_TABLES"]

#: Tables of an assessment job file besides the ``jaxprint pipe`` ones ([ink], [needle], [drive], [solver]).
JOB_TABLES = ("fit", "cells", "reference", "compare", "demo")
COMPARE_KEYS = ("viscosity_csv",)
#: The cells when neither the job file nor the options give their mechanics.
DEFAULT_MECHANICS_SOURCE = (
    "jaxprint's default, the cells of pub3; give your cells' values with --mu and --cell-radius"
)
#: option dest -> key of the cells table
CELL_OPTIONS = {
    "critical_stress": "critical_stress",
    "spread": "spread",
    "mu": "shear_modulus",
    "cell_radius": "cell_radius",
    "w": "w",
    "viscosity_ratio": "viscosity_ratio",
    "max_offset": "max_offset",
    "branch": "branch",
}
#: option dest -> key of the fit table
FIT_OPTIONS = {
    "fit_model": "model",
    "residuals": "residuals",
    "capillary_radius": "radius",
    "capillary_diameter": "diameter",
    "capillary_gauge": "gauge",
    "capillary_length": "length",
    "density": "density",
}


# =========================================================================================== the parser


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``jaxprint assess`` on the ``jaxprint`` sub-command action ``subparsers``."""
    from .common import add_flow_options, add_ink_parameter_options
    from .fit import MODEL_CHOICES

    parser = subparsers.add_parser(
        "assess",
        allow_abbrev=False,
        help="the main job on your own data: ink fit, needle flow, cell stress and survival, report",
        description="Run the pipeline of 'jaxprint demo' on your own data: optionally fit the ink to capillary "
        "data, solve the flow in the printing needle, estimate residence times, exit elongation, cell survival "
        "and the Roscoe deformation and stress of the cells at every radius and at the exit, and write "
        "report.md, summary.json, cells.json, profiles.csv and figures into --output. Inputs come from a TOML "
        "job file (JOB.toml or --config; see examples/alginate_21G.toml and docs/user-guide.md) and/or "
        "options, which take precedence. Quantities take units (275.5um, 100kPa, 1kPa, 8um). Example: jaxprint assess --model cross "
        "--eta0 6.8 --K 0.0358 --alpha 0.78 --radius 275.5um --length 28mm --pressure 100kPa --critical-stress "
        "150Pa --spread 80Pa --output my-report",
    )
    parser.add_argument(
        "job",
        nargs="?",
        metavar="JOB.toml",
        help="TOML job file: [ink], [needle], [drive], [solver] as for 'jaxprint pipe', plus [fit], [cells], "
        "[reference], [compare] (the same as --config JOB.toml)",
    )
    parser.add_argument("--config", metavar="FILE", help="the job file, as an option")
    ink = parser.add_argument_group(
        "ink (a model with its parameters, a viscosity table, or --capillary-csv)"
    )
    ink.add_argument("--model", help="newtonian, power-law, cross or carreau-yasuda")
    ink.add_argument(
        "--viscosity-csv", metavar="FILE", help="measured viscosities (CSV, as for 'jaxprint pipe')"
    )
    add_ink_parameter_options(ink)

    fit = parser.add_argument_group(
        "ink fit to capillary data (as 'jaxprint fit capillary'; replaces the ink)"
    )
    fit.add_argument(
        "--capillary-csv",
        metavar="FILE",
        help="pressure-flow data through a needle (CSV with a header and units, see docs/fit.md)",
    )
    fit.add_argument("--fit-model", choices=MODEL_CHOICES, help="model to fit (default cross)")
    fit.add_argument("--residuals", choices=("log", "absolute"), help="fit residuals (default log)")
    size = fit.add_mutually_exclusive_group()
    size.add_argument(
        "--capillary-radius", metavar="LENGTH", help="radius of the needle of the data (default: --radius)"
    )
    size.add_argument("--capillary-diameter", metavar="LENGTH", help="its inner diameter")
    size.add_argument("--capillary-gauge", metavar="G", help="its gauge")
    fit.add_argument("--capillary-length", metavar="LENGTH", help="its length (default: --length)")
    fit.add_argument("--density", metavar="DENSITY", help="ink density for mass flow rates, e.g. '1 g/mL'")

    add_flow_options(parser, "printing needle")

    cells = parser.add_argument_group("cells (survival threshold and Roscoe mechanics)")
    cells.add_argument(
        "--critical-stress", metavar="STRESS", help="critical shear stress of the cells, e.g. 150Pa"
    )
    cells.add_argument(
        "--spread", metavar="STRESS", help="standard deviation of the critical stress (Gaussian survival)"
    )
    cells.add_argument("--mu", metavar="STRESS", help="shear modulus of the cells (default 1kPa, pub3)")
    cells.add_argument("--cell-radius", metavar="LENGTH", help="cell radius (default 8um, pub3)")
    cells.add_argument("--w", metavar="W", help="Mooney-Rivlin weight in [0, 1] (default 1: neo-Hookean)")
    cells.add_argument("--viscosity-ratio", metavar="PHI", help="cell interior/ink viscosity (default 1)")
    cells.add_argument(
        "--max-offset", metavar="LENGTH", help="largest radial position of a cell centre (default A - R_c)"
    )
    cells.add_argument(
        "--branch", choices=("compressive", "tensile"), help="exit elongation branch (default compressive)"
    )

    output = parser.add_argument_group("output")
    output.add_argument(
        "--compare-viscosity-csv",
        metavar="FILE",
        help="also solve the needle with this measured viscosity table and compare",
    )
    output.add_argument("--title", help="title of the report")
    output.add_argument(
        "--output",
        metavar="DIR",
        default="assess-output",
        help="report folder (default ./assess-output); a non-empty folder needs --force",
    )
    output.add_argument("--force", action="store_true", help="write into a non-empty output folder")
    parser.set_defaults(handler=run)
    return parser


# =========================================================================================== the job file


def read_job(path) -> tuple[dict, dict, dict]:
    """(entries, tables, meta) of an assessment job file.

    ``entries``: the ``jaxprint pipe`` keys as ``Entry`` values (tables [ink], [needle], [drive], [solver]);
    ``tables``: the ``fit``, ``cells``, ``reference`` and ``compare`` tables (``[demo.fit]`` etc. fill in for
    missing ones); ``meta``: ``title`` and ``description``. Raises ValueError for unknown tables and keys.
    """
    from .common import CONFIG_KEYS, Entry, load_toml

    path = Path(path)
    data = load_toml(path)
    entries, tables, meta = {}, {}, {}
    for table, content in data.items():
        if table in ("title", "description"):
            meta[table] = str(content)
            continue
        if not isinstance(content, dict) or (table not in CONFIG_KEYS and table not in JOB_TABLES):
            raise ValueError(
                f"{path}: unknown table or key {table!r}; valid tables: {', '.join((*CONFIG_KEYS, *JOB_TABLES))}; "
                "valid top-level keys: title, description"
            )
        if table in CONFIG_KEYS:
            for key, value in content.items():
                if key not in CONFIG_KEYS[table]:
                    raise ValueError(
                        f"{path}: [{table}] has an unknown key {key!r}; valid keys: {', '.join(CONFIG_KEYS[table])}"
                    )
                entries[key] = Entry(value, f"{path.name}: [{table}] {key}", path.parent)
        else:
            tables[table] = dict(content)
    demo = tables.pop("demo", {})
    for key in ("fit", "cells", "reference"):
        if key not in tables and key in demo:
            tables[key] = demo[key]
            tables[f"{key}_label"] = f"{path.name}: [demo.{key}]"
    if "compare" not in tables and "measured_viscosity" in demo:
        tables["compare"] = {"viscosity_csv": demo["measured_viscosity"]}
        tables["compare_label"] = f"{path.name}: [demo] measured_viscosity"
    if "compare" in tables:
        unknown = sorted(set(tables["compare"]) - set(COMPARE_KEYS))
        if unknown:
            raise ValueError(
                f"{path}: [compare] has unknown keys {unknown}; valid keys: {', '.join(COMPARE_KEYS)}"
            )
    return entries, tables, meta


# =========================================================================================== running


def _fit_table(
    args, tables: dict, config: dict, job_file: Path | None
) -> tuple[dict | None, str, Path | None]:
    """The fit table (file's [fit] with the options on top), its label and the folder of its relative paths."""
    from ..io import read_capillary_csv
    from .common import Entry
    from .demo import FIT_KEYS

    label = tables.get("fit_label", f"{job_file.name}: [fit]" if job_file else "[fit]")
    base = job_file.parent if job_file else None
    spec = dict(tables["fit"]) if "fit" in tables else None
    given = {key: getattr(args, dest) for dest, key in FIT_OPTIONS.items() if getattr(args, dest) is not None}
    if args.capillary_csv is not None:
        spec = {"data": str(Path(args.capillary_csv).resolve())}
        label, base = "--capillary-csv", None
    if spec is None:
        if given:
            options = ", ".join("--" + dest.replace("_", "-") for dest in FIT_OPTIONS if getattr(args, dest))
            raise ValueError(
                f"{options}: only used with capillary data to fit (--capillary-csv or a [fit] table)"
            )
        return None, label, base
    if not isinstance(spec, dict) or "data" not in spec:
        raise ValueError(f"{label} needs a 'data' key naming a capillary CSV file")
    unknown = sorted(set(spec) - set(FIT_KEYS))
    if unknown:
        raise ValueError(f"{label} has unknown keys {unknown}; valid keys: {', '.join(FIT_KEYS)}")
    for dest, key in FIT_OPTIONS.items():
        value = getattr(args, dest)
        if value is None:
            continue
        if key in ("radius", "diameter", "gauge"):
            for other in ("radius", "diameter", "gauge"):
                spec.pop(other, None)
        spec[key] = Entry(value, "--" + dest.replace("_", "-"))
    # the needle of the data defaults to the printing needle when the file gives none per row
    data = Path(str(spec["data"]))
    if base is not None and not data.is_absolute():
        data = base / data
    table = read_capillary_csv(data)
    if table.radius is None and not any(key in spec for key in ("radius", "diameter", "gauge")):
        size = next((key for key in ("radius", "diameter", "gauge") if key in config), None)
        if size is None:
            raise ValueError(
                f"{label}: give the needle of the capillary data (--capillary-radius or the printing needle's "
                "--radius/--diameter/--gauge)"
            )
        spec[size] = config[size]
    if table.length is None and "length" not in spec:
        if "length" not in config:
            raise ValueError(
                f"{label}: give the length of the needle of the capillary data (--capillary-length or --length)"
            )
        spec["length"] = config["length"]
    return spec, label, base


def _cells(args, tables: dict, job_file: Path | None) -> Cells:
    from ..assess import Cells
    from .demo import cell_inputs

    defaults = Cells(mechanics_source=DEFAULT_MECHANICS_SOURCE)
    if "cells" in tables:
        label = tables.get("cells_label", f"{job_file.name}: [cells]" if job_file else "[cells]")
        defaults = cell_inputs(tables["cells"], label, defaults)
    given = {
        key: getattr(args, dest) for dest, key in CELL_OPTIONS.items() if getattr(args, dest) is not None
    }
    labels = {key: "--" + dest.replace("_", "-") for dest, key in CELL_OPTIONS.items()}
    return cell_inputs(given, "options", defaults, labels) if given else defaults


def run(args: argparse.Namespace) -> int:
    """Run ``jaxprint assess`` for parsed arguments; raises ``ValueError`` for bad input (main() reports it)."""
    from .common import Entry, merge
    from .demo import AssessmentInputs, check_output_folder, run_assessment

    output = check_output_folder(args.output, args.force)  # refuse before computing anything
    if args.job is not None and args.config is not None:
        raise ValueError(f"give the job file once: {args.job} or --config {args.config}, not both")
    job_file = args.job if args.job is not None else args.config
    job_file = Path(job_file) if job_file is not None else None
    entries, tables, meta = read_job(job_file) if job_file is not None else ({}, {}, {})
    config = merge(entries, args)
    fit, fit_label, fit_base = _fit_table(args, tables, config, job_file)
    cells = _cells(args, tables, job_file)
    measured = None
    if args.compare_viscosity_csv is not None:
        measured = Entry(str(Path(args.compare_viscosity_csv).resolve()), "--compare-viscosity-csv")
    elif "compare" in tables and "viscosity_csv" in tables["compare"]:
        label = tables.get("compare_label", f"{job_file.name}: [compare] viscosity_csv")
        measured = Entry(tables["compare"]["viscosity_csv"], label, job_file.parent)
    reference = tables.get("reference", {})
    if not isinstance(reference, dict):
        raise ValueError("[reference] must be a table of published values (and a 'source')")
    title = args.title or meta.get("title") or "jaxprint assessment"
    origin = f"Job file: `{job_file.name}`." if job_file is not None else "Inputs from the command line."
    inputs = AssessmentInputs(
        config=config,
        cells=cells,
        fit=fit,
        fit_label=fit_label,
        fit_base=fit_base,
        measured_viscosity=measured,
        title=title,
        description=meta.get("description"),
        reference=reference,
        origin=origin,
    )
    return run_assessment(inputs, output)
