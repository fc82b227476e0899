"""The ``jaxprint`` command line: needle flow of an ink (``jaxprint pipe``) and a worked example (``demo``).

Quantities are given with units, parsed by :mod:`jaxprint.units` (``--radius 275.5um``, ``--pressure 2bar``,
``--flow-rate "141 uL/h"``); a bare number is SI. Everything printed or written is SI. A job can also come
from a TOML file (``--config``; see ``examples/alginate_21G.toml``) whose keys are the option names, with
options given on the command line taking precedence.

User errors (bad values, units, files) print ``jaxprint: error: <message>`` to stderr and exit with status 2.
The CLI runs JAX in float64 (``jax_enable_x64``), which the pipe solver needs.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import re
import sys
import tomllib
import warnings
from collections.abc import Sequence
from pathlib import Path

import equinox as eqx
import jax
import numpy as np

from . import __version__, pipe, rheology
from .io import (
    check_can_write,
    check_plot_suffix,
    read_viscosity_csv,
    write_profiles_csv,
    write_profiles_plot,
)
from .units import gauge_inner_radius, gauge_number, parse_quantity

__all__ = ["main", "build_parser"]

PROG = "jaxprint"
SOLUTION_FIELDS = (
    ("pressure_gradient", "Pa/m"),
    ("flow_rate", "m^3/s"),
    ("u_max", "m/s"),
    ("u_avg", "m/s"),
    ("wall_shear_rate", "1/s"),
    ("wall_shear_stress", "Pa"),
    ("mean_shear_rate", "1/s"),
    ("mean_viscosity", "Pa s"),
    ("mean_shear_stress", "Pa"),
)
#: Ink parameters: option/key name -> SI unit ("" dimensionless; the power-law m is in Pa s^n).
INK_PARAMETERS = {
    "eta": "Pa*s",
    "m": "Pa*s^n",
    "n": "",
    "eta0": "Pa*s",
    "eta_inf": "Pa*s",
    "K": "s",
    "alpha": "",
    "a1": "",
    "a2": "",
}
NEEDLE_SIZE = ("radius", "diameter", "gauge")
DRIVES = ("pressure", "pressure_gradient", "flow_rate")
#: Keys a job file may hold, by table ([demo] is read by ``jaxprint demo`` only).
CONFIG_KEYS = {
    "ink": ("model", "viscosity_csv", *INK_PARAMETERS),
    "needle": (*NEEDLE_SIZE, "length"),
    "drive": DRIVES,
    "solver": ("method", "intervals"),
}
DEFAULT_POINTS = 201
EXAMPLE_JOB = "alginate_21G.toml"


class _UsageError(Exception):
    """A command-line syntax error (raised by the parser instead of exiting)."""

    def __init__(self, message: str, usage: str):
        super().__init__(message)
        self.usage = usage


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # report through main()'s return value instead of sys.exit
        raise _UsageError(message, self.format_usage())


# =========================================================================================== the parser


def add_ink_parameter_options(group) -> None:
    """The ink-parameter options (--eta, --m, --n, --eta0, --K, --alpha, ...) of ``jaxprint pipe`` and
    ``jaxprint assess``, on an argument group."""
    for name, unit in INK_PARAMETERS.items():
        shown = {"": "-", "Pa*s": "Pa s", "Pa*s^n": "Pa s^n"}.get(unit, unit)
        group.add_argument(f"--{name.replace('_', '-')}", dest=name, metavar="VALUE", help=f"[{shown}]")


def add_flow_options(parser, needle_title: str = "needle") -> None:
    """The needle (--radius | --diameter | --gauge, --length), drive (--pressure | --pressure-gradient |
    --flow-rate) and solver (--method, --intervals) options shared by ``jaxprint pipe`` and
    ``jaxprint assess``."""
    needle = parser.add_argument_group(f"{needle_title} (one of --radius, --diameter, --gauge)")
    size = needle.add_mutually_exclusive_group()
    size.add_argument("--radius", metavar="LENGTH", help="inner radius A, e.g. 275.5um")
    size.add_argument("--diameter", metavar="LENGTH", help="inner diameter 2A, e.g. 551um")
    size.add_argument(
        "--gauge",
        metavar="G",
        help="needle gauge 14..34 (nominal inner diameter of precision "
        "dispensing tips, e.g. 21 -> 0.51 mm; measure your needle: it may differ)",
    )
    needle.add_argument(
        "--length", metavar="LENGTH", help="needle length L, e.g. 28mm (needed by --pressure)"
    )

    drive = parser.add_argument_group("drive (one of)")
    drives = drive.add_mutually_exclusive_group()
    drives.add_argument("--pressure", metavar="PRESSURE", help="pressure drop across the needle, e.g. 100kPa")
    drives.add_argument("--pressure-gradient", metavar="G", help="G = dp/dz < 0 [Pa/m], e.g. -3.5e6")
    drives.add_argument("--flow-rate", metavar="Q", help="volumetric flow rate, e.g. 1e-9, '141 uL/h'")

    solver = parser.add_argument_group("solver")
    solver.add_argument(
        "--method",
        choices=("exact", "piecewise"),
        help="exact (default) or piecewise (the thesis's piecewise power-law algorithm)",
    )
    solver.add_argument(
        "--intervals", type=int, metavar="N", help="piecewise method: power-law intervals (default 100)"
    )


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``jaxprint`` command."""
    parser = _Parser(
        prog=PROG, description="Differentiable physics of cells in extrusion bioprinting.", allow_abbrev=False
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    commands.required = True

    pipe_command = commands.add_parser(
        "pipe",
        allow_abbrev=False,
        help="steady flow of an ink through a needle",
        description="Steady laminar flow of a generalized Newtonian ink through a straight circular needle. "
        "Quantities take units (275.5um, 0.551mm, 100kPa, 2bar, '5 mPa s', '141 uL/h'); a bare number is SI. "
        "Example: jaxprint pipe --model cross --eta0 6.8 --K 0.0358 --alpha 0.78 --gauge 21 --length 28mm "
        "--pressure 100kPa",
    )
    pipe_command.add_argument(
        "--config",
        metavar="FILE",
        help="TOML job file whose keys are these options' names "
        "(tables [ink], [needle], [drive], [solver]); options given here override it",
    )
    ink = pipe_command.add_argument_group("ink (a model with its parameters, or a measured viscosity table)")
    ink.add_argument(
        "--model",
        help="newtonian (--eta), power-law (--m --n), cross (--eta0 --K --alpha "
        "[--eta-inf]) or carreau-yasuda (--eta0 --eta-inf --K --a1 --a2)",
    )
    ink.add_argument(
        "--viscosity-csv",
        metavar="FILE",
        help="measured viscosities: CSV with a header naming "
        "shear_rate [1/s] and viscosity [Pa s] columns (units in brackets are converted)",
    )
    add_ink_parameter_options(ink)

    add_flow_options(pipe_command, "needle")

    output = pipe_command.add_argument_group("output")
    output.add_argument(
        "--json", action="store_true", help="print a JSON object (SI units) instead of a table"
    )
    output.add_argument(
        "--plot",
        metavar="FILE",
        help="write a 2x2 figure of velocity, shear rate, viscosity "
        "and shear stress against r (PNG, PDF, SVG by the suffix)",
    )
    output.add_argument(
        "--csv",
        metavar="FILE",
        help="write the radial profiles r, velocity, shear_rate, viscosity, shear_stress (SI units)",
    )
    output.add_argument(
        "--points",
        type=int,
        default=DEFAULT_POINTS,
        metavar="N",
        help=f"radii of the profiles, from 0 to A (default {DEFAULT_POINTS})",
    )
    output.add_argument("--force", action="store_true", help="overwrite existing output files")
    pipe_command.set_defaults(handler=_run_pipe)

    demo = commands.add_parser(
        "demo",
        allow_abbrev=False,
        help="run the bundled example and write a small report",
        description=f"Fit the Cross model to the bundled synthetic capillary data, solve the bundled example "
        f"({EXAMPLE_JOB}: 2.5 %% alginate, 21G needle at 100 kPa) with the fitted ink and write summary.json, "
        "profiles.csv, profiles.png, fit.json, fit.png and report.md.",
    )
    demo.add_argument(
        "--output",
        metavar="DIR",
        default="demo-output",
        help="output folder (default ./demo-output); an existing non-empty folder needs --force",
    )
    demo.add_argument("--force", action="store_true", help="write into a non-empty output folder")
    demo.set_defaults(handler=_run_demo)

    from ._cli_fit import add_fit_parser  # `jaxprint fit capillary` lives in its own module
    from ._cli_roscoe import add_parser as add_roscoe_parser  # `jaxprint roscoe` too

    add_fit_parser(commands)
    add_roscoe_parser(commands)
    from ._cli_afm import add_parser as add_afm_parser  # `jaxprint afm simulate|master-curves`

    add_afm_parser(commands)
    from ._cli_assess import add_parser as add_assess_parser  # `jaxprint assess`: the demo on your data
    from ._cli_bench import add_parser as add_bench_parser  # `jaxprint bench`: rerun the benchmarks

    add_assess_parser(commands)
    add_bench_parser(commands)
    from ._cli_simulate import add_parser as add_simulate_parser  # `jaxprint simulate SCENE.toml`

    add_simulate_parser(commands)
    return parser


_NUMBER_START = re.compile(r"^-(\d|\.\d)")


def _join_negative_values(argv: Sequence[str]) -> list[str]:
    """``--pressure-gradient -3.5e6`` -> ``--pressure-gradient=-3.5e6``: argparse would read ``-3.5e6`` or
    ``-1um`` as an option (it only recognises plain negative integers and decimals)."""
    out: list[str] = []
    tokens = list(argv)
    i = 0
    while i < len(tokens):
        token = tokens[i]
        if (
            token.startswith("--")
            and "=" not in token
            and i + 1 < len(tokens)
            and _NUMBER_START.match(tokens[i + 1])
        ):
            out.append(f"{token}={tokens[i + 1]}")
            i += 2
            continue
        out.append(token)
        i += 1
    return out


# =========================================================================================== jobs


@dataclasses.dataclass(frozen=True)
class PipeJob:
    """A resolved ``pipe`` job: the ink and every quantity in SI units."""

    ink: object
    radius: float
    length: float | None
    drive: str  # "pressure_drop" | "pressure_gradient" | "flow_rate"
    drive_value: float
    method: str
    intervals: int
    inputs: dict  # what the user asked for, in SI (the JSON "inputs" object)
    description: str  # one line for humans


@dataclasses.dataclass(frozen=True)
class _Entry:
    value: object
    label: str  # where it came from, for messages: "--radius" or "job.toml: [needle] radius"
    base: Path | None = None  # folder that relative paths in a job file are relative to


_CONFIG_EXTRAS = ("title", "description", "demo")  # read by `jaxprint demo`, ignored by `jaxprint pipe`


def _read_config(path) -> tuple[dict[str, _Entry], dict]:
    """Entries of a TOML job file (keys as in CONFIG_KEYS) and its [demo] table."""
    path = Path(path)
    with path.open("rb") as handle:
        try:
            data = tomllib.load(handle)
        except tomllib.TOMLDecodeError as error:
            raise ValueError(f"{path}: not valid TOML: {error}") from None
    entries: dict[str, _Entry] = {}
    for table, content in data.items():
        if table in _CONFIG_EXTRAS:
            continue
        if table not in CONFIG_KEYS or not isinstance(content, dict):
            raise ValueError(
                f"{path}: unknown table or key {table!r}; valid tables: {', '.join(CONFIG_KEYS)}, "
                f"demo; valid top-level keys: title, description"
            )
        for key, value in content.items():
            if key not in CONFIG_KEYS[table]:
                raise ValueError(
                    f"{path}: [{table}] has an unknown key {key!r}; valid keys: "
                    f"{', '.join(CONFIG_KEYS[table])}"
                )
            entries[key] = _Entry(value, f"{path.name}: [{table}] {key}", path.parent)
    demo = {**data.get("demo", {}), **{key: data[key] for key in ("title", "description") if key in data}}
    return entries, demo


def _merge(config: dict[str, _Entry], args: argparse.Namespace) -> dict[str, _Entry]:
    """Command-line options override the job file; a new model, needle size or drive replaces its group."""
    given = {
        key: _Entry(getattr(args, key), "--" + key.replace("_", "-"))
        for keys in CONFIG_KEYS.values()
        for key in keys
        if getattr(args, key, None) is not None
    }
    merged = dict(config)
    groups = (
        (("model", "viscosity_csv"), ("model", "viscosity_csv", *INK_PARAMETERS)),  # a new ink; a lone
        (NEEDLE_SIZE, NEEDLE_SIZE),  # parameter option only changes that parameter of the file's model
        (DRIVES, DRIVES),
    )
    for triggers, group in groups:
        if any(key in given for key in triggers):
            for key in group:
                merged.pop(key, None)
    merged.update(given)
    return merged


def _quantity(entry: _Entry, unit: str) -> float:
    return parse_quantity(entry.value, unit, entry.label)


def _positive(entry: _Entry, unit: str) -> float:
    value = _quantity(entry, unit)
    if not value > 0:
        raise ValueError(
            f"{entry.label}: {entry.value!r} = {value:g} {unit} is outside the valid range (0, inf) {unit}"
        )
    return value


def _resolve_ink(entries: dict[str, _Entry]):
    parameters = [key for key in INK_PARAMETERS if key in entries]
    if "viscosity_csv" in entries:
        if "model" in entries:
            raise ValueError(
                f"give either a model ({entries['model'].label}) or a viscosity table "
                f"({entries['viscosity_csv'].label}), not both"
            )
        if parameters:
            raise ValueError(
                f"ink parameters ({', '.join(entries[p].label for p in parameters)}) need a "
                "--model; a --viscosity-csv table has none"
            )
        entry = entries["viscosity_csv"]
        path = Path(str(entry.value))
        if entry.base is not None and not path.is_absolute():
            path = entry.base / path
        shear_rate, viscosity = read_viscosity_csv(path)
        ink = rheology.Tabulated(shear_rate, viscosity)
        inputs = {"model": "tabulated", "viscosity_csv": str(path), "points": int(shear_rate.size)}
        text = (
            f"measured viscosities from {entry.value} ({shear_rate.size} points, "
            f"{shear_rate[0]:g}..{shear_rate[-1]:g} 1/s)"
        )
        return ink, inputs, text
    if "model" not in entries:
        raise ValueError(
            "give an ink: --model with its parameters (e.g. --model cross --eta0 6.8 --K 0.0358 "
            "--alpha 0.78) or --viscosity-csv FILE"
        )
    model = str(entries["model"].value)
    values, units = {}, {}
    for key in parameters:
        units[key] = INK_PARAMETERS[key]
        if key == "m":  # the consistency's unit Pa s^n depends on the flow index
            n = _quantity(entries["n"], "") if "n" in entries else 1.0
            units[key] = f"Pa*s^{n!r}"
        values[key] = _quantity(entries[key], units[key])
    ink = rheology.make_ink(model, **values)
    shown = ", ".join(
        f"{key} = {value:g}" + (" " + units[key].replace("*", " ") if units[key] else "")
        for key, value in values.items()
    )
    return ink, {"model": model, "parameters": values}, f"{type(ink).__name__} ink ({shown})"


def _resolve(entries: dict[str, _Entry]) -> PipeJob:
    """Check and convert a job's entries to SI (raises ValueError naming the option or key)."""
    ink, ink_inputs, ink_text = _resolve_ink(entries)
    inputs: dict = {"ink": ink_inputs}

    sizes = [key for key in NEEDLE_SIZE if key in entries]
    if len(sizes) != 1:
        raise ValueError(
            "give the needle size with exactly one of --radius, --diameter or --gauge"
            + (f" (got {', '.join(entries[k].label for k in sizes)})" if sizes else "")
        )
    size = entries[sizes[0]]
    if sizes[0] == "gauge":
        radius = gauge_inner_radius(size.value, size.label)
        inputs["gauge"] = gauge_number(size.value, size.label)
        size_text = f"gauge {inputs['gauge']} (nominal inner radius {radius * 1e6:g} um)"
    elif sizes[0] == "diameter":
        radius = _positive(size, "m") / 2.0
        inputs["diameter"] = 2.0 * radius
        size_text = f"inner radius {radius * 1e6:g} um"
    else:
        radius = _positive(size, "m")
        size_text = f"inner radius {radius * 1e6:g} um"
    inputs["radius"] = radius
    length = _positive(entries["length"], "m") if "length" in entries else None
    if length is not None:
        inputs["length"] = length
        size_text += f", length {length * 1e3:g} mm"

    drives = [key for key in DRIVES if key in entries]
    if len(drives) != 1:
        raise ValueError(
            "give exactly one drive: --pressure (with --length), --pressure-gradient or --flow-rate"
            + (f" (got {', '.join(entries[k].label for k in drives)})" if drives else "")
        )
    entry = entries[drives[0]]
    if drives[0] == "pressure":
        if length is None:
            raise ValueError(
                f"{entry.label} is the pressure drop across the needle and needs the needle length (--length)"
            )
        drive, value = "pressure_drop", _positive(entry, "Pa")
        drive_text = f"pressure drop {value:g} Pa"
    elif drives[0] == "pressure_gradient":
        drive, value = "pressure_gradient", _quantity(entry, "Pa/m")
        if not value < 0:
            raise ValueError(
                f"{entry.label}: {entry.value!r} = {value:g} Pa/m is outside the valid range (-inf, 0) "
                "Pa/m: G = dp/dz < 0 for flow along +z (or give the drop with --pressure and "
                "--length)"
            )
        drive_text = f"pressure gradient {value:g} Pa/m"
    else:
        drive, value = "flow_rate", _positive(entry, "m^3/s")
        drive_text = f"flow rate {value:g} m^3/s"
    inputs[drive] = value

    method = str(entries["method"].value) if "method" in entries else "exact"
    if method not in ("exact", "piecewise"):
        raise ValueError(f"{entries['method'].label}: unknown method {method!r}; valid: exact, piecewise")
    intervals = entries["intervals"].value if "intervals" in entries else 100
    if isinstance(intervals, bool) or not isinstance(intervals, int) or intervals < 1:
        raise ValueError(f"{entries['intervals'].label}: {intervals!r} is not a positive integer")
    inputs["method"] = method
    if method == "piecewise":
        inputs["intervals"] = intervals
    description = f"{ink_text}; needle {size_text}; {drive_text}; {method} method"
    return PipeJob(ink, radius, length, drive, value, method, intervals, inputs, description)


# =========================================================================================== solving


def solve(job: PipeJob):
    """``pipe.solve`` for a job; raises ValueError if there is no valid solution."""
    drive = {job.drive: job.drive_value}
    if job.drive == "pressure_drop":
        drive["length"] = job.length
    with warnings.catch_warnings():  # extrapolation warnings are reported as `notes` instead
        warnings.simplefilter("ignore", UserWarning)
        solution = pipe.solve(
            job.ink, job.radius, method=job.method, intervals=job.intervals, throw=False, **drive
        )
    if not bool(solution.converged):
        stress, limit = float(solution.wall_shear_stress), float(job.ink.stress_limit())
        if stress >= limit:
            reason = (
                f"the wall shear stress {stress:g} Pa reaches the ink's stress limit {limit:g} Pa (its flow "
                "curve saturates); lower the drive"
            )
        else:
            reason = "the solver returned a non-finite or unconverged result"
        raise ValueError(f"no valid steady flow: {reason} ({job.description})")
    return solution


def profiles(solution, points: int = DEFAULT_POINTS) -> dict[str, np.ndarray]:
    """Radial profiles on ``points`` radii from the axis to the wall (SI units, keys with units)."""
    if points < 2:
        raise ValueError(f"profiles: 'points' = {points} is too few; need at least 2 radii")
    r = np.linspace(0.0, float(solution.radius), points)
    velocity, shear_rate, viscosity, stress = (np.asarray(v) for v in _profile_values(solution, r))
    return {
        "r [m]": r,
        "velocity [m/s]": velocity,
        "shear_rate [1/s]": shear_rate,
        "viscosity [Pa s]": viscosity,
        "shear_stress [Pa]": stress,
    }


@eqx.filter_jit  # one compiled program instead of op-by-op dispatch of the vmapped quadrature (~10x faster)
def _profile_values(solution, r):
    return solution.velocity(r), solution.shear_rate(r), solution.viscosity(r), solution.shear_stress(r)


def _finite_or_none(value: float):
    return value if math.isfinite(value) else None


def solution_dict(solution, job: PipeJob) -> dict:
    """The JSON object: the solution's fields (SI, ``null`` where infinite) and the job's ``inputs``."""
    result = {name: _finite_or_none(float(getattr(solution, name))) for name, _ in SOLUTION_FIELDS}
    result["inputs"] = job.inputs
    return result


def summary_table(solution, job: PipeJob) -> str:
    """A readable table of the solution: quantity, value, unit."""
    rows = [(name, float(getattr(solution, name)), unit) for name, unit in SOLUTION_FIELDS]
    if job.length is not None:
        rows.insert(1, ("pressure_drop", -float(solution.pressure_gradient) * job.length, "Pa"))
    width = max(len(name) for name, _, _ in rows)
    lines = [job.description, "", f"{'quantity':<{width}}  {'value':>13}  unit"]
    lines += [f"{name:<{width}}  {value:>13.6g}  {unit}" for name, value, unit in rows]
    lines += [f"note: {note}" for note in notes(solution, job)]
    return "\n".join(lines)


def notes(solution, job: PipeJob) -> list[str]:
    """Warnings about the validity of a solution (extrapolated viscosities)."""
    found = []
    rate = float(solution.wall_shear_rate)
    if job.method == "piecewise" and bool(solution.beyond_range):
        found.append(
            f"the wall shear rate {rate:.4g} 1/s lies outside the piecewise interpolation range; the outer "
            "layer is treated as Newtonian"
        )
    if isinstance(job.ink, rheology.Tabulated):
        last = float(np.exp(job.ink.log_shear_rate[-1]))
        if rate > last:
            found.append(
                f"the wall shear rate {rate:.4g} 1/s exceeds the viscosity table's last point ({last:g} 1/s); "
                "beyond it the ink is taken as Newtonian with the last viscosity, which overestimates the "
                "stress and underestimates the flow of a shear-thinning ink"
            )
    return found


# =========================================================================================== commands


def _run_pipe(args: argparse.Namespace) -> int:
    for option in ("plot", "csv"):  # refuse before computing anything
        path = getattr(args, option)
        if path is not None:
            check_can_write(path, args.force)
    if args.plot is not None:
        check_plot_suffix(args.plot, "--plot")
    if args.points < 2:
        raise ValueError(f"--points: {args.points} is too few; need at least 2 radii")
    config = _read_config(args.config)[0] if args.config is not None else {}
    job = _resolve(_merge(config, args))
    solution = solve(job)
    if args.json:
        print(json.dumps(solution_dict(solution, job), indent=2))
        for note in notes(solution, job):
            print(f"{PROG}: note: {note}", file=sys.stderr)
    else:
        print(summary_table(solution, job))
    if args.plot is not None or args.csv is not None:
        columns = profiles(solution, args.points)
        if args.csv is not None:
            print(f"wrote {write_profiles_csv(args.csv, columns, overwrite=args.force)}", file=sys.stderr)
        if args.plot is not None:
            path = write_profiles_plot(args.plot, columns, job.description, overwrite=args.force)
            print(f"wrote {path}", file=sys.stderr)
    return 0


def _run_demo(args: argparse.Namespace) -> int:
    from ._demo import run_demo  # the report code lives in its own module

    return run_demo(args)


# =========================================================================================== entry point


def _message(error: Exception) -> str:
    # "[Errno 2] No such file or directory: 'x.csv'" -> "x.csv: No such file or directory"
    if isinstance(error, OSError) and error.strerror and error.filename and len(error.args) == 2:
        return f"{error.filename}: {error.strerror}"
    return str(error)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``jaxprint`` command with ``argv`` (default ``sys.argv[1:]``); returns the exit status."""
    jax.config.update("jax_enable_x64", True)  # before any array is created: the solvers need float64
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else argv
    try:
        args = parser.parse_args(_join_negative_values(argv))
    except _UsageError as error:
        print(error.usage.rstrip(), file=sys.stderr)
        print(f"{PROG}: error: {error}", file=sys.stderr)
        return 2
    except SystemExit as exit_:  # --help, --version
        return exit_.code if isinstance(exit_.code, int) else 0
    try:
        return args.handler(args)
    except (ValueError, OSError) as error:
        print(f"{PROG}: error: {_message(error)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
