"""What the ``jaxprint`` commands share: job files, option groups, entries with their source, SI resolution, and
the reports of the ink fits (``jaxprint fit capillary`` and ``jaxprint fit rotational``: parameter table, JSON
object, model ranking).

Light at import (standard library only; units and rheology are imported where they are used), so that
``jaxprint --help`` does not load JAX.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import re
import tomllib
from collections.abc import Sequence
from pathlib import Path

__all__ = [
    "PROG",
    "INK_PARAMETERS",
    "MODEL_CHOICES",
    "NEEDLE_SIZE",
    "DRIVES",
    "CONFIG_KEYS",
    "EXAMPLE_JOB",
    "load_toml",
    "UsageError",
    "Parser",
    "add_ink_parameter_options",
    "add_flow_options",
    "join_negative_values",
    "PipeJob",
    "Entry",
    "read_config",
    "merge",
    "quantity",
    "positive",
    "resolve_ink",
    "resolve",
    "check_outputs",
    "message",
    "PARAMETER_UNITS",
    "PARAMETER_MEANINGS",
    "CRITERION",
    "CRITERION_LABEL",
    "finite",
    "json_ready",
    "corner_shear_rate",
    "fit_statistics",
    "parameter_table",
    "goodness_of_fit",
    "ranking_table",
    "recommended",
    "optimiser_outcome",
]

PROG = "jaxprint"
#: Ink parameters: option/key name -> SI unit ("" dimensionless; the power-law m is in Pa s^n).
#: the ink models of the fit commands, in the registry's order (``jaxprint.fit.capillary.MODELS``; a test keeps
#: the two equal): a constant here, so that the commands' --help lists them without importing JAX
MODEL_CHOICES = ("cross", "carreau-yasuda", "power-law", "newtonian", "herschel-bulkley", "bingham", "casson")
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
    "tau_y": "Pa",  # yield stress (herschel-bulkley, bingham, casson)
    "eta_p": "Pa*s",  # Bingham plastic viscosity
    "eta_c": "Pa*s",  # Casson viscosity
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
EXAMPLE_JOB = "alginate_21G.toml"


class UsageError(Exception):
    """A command-line syntax error (raised by the parser instead of exiting)."""

    def __init__(self, message: str, usage: str):
        super().__init__(message)
        self.usage = usage


class Parser(argparse.ArgumentParser):
    def error(self, message):  # report through main()'s return value instead of sys.exit
        raise UsageError(message, self.format_usage())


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


_NUMBER_START = re.compile(r"^-(\d|\.\d)")


def join_negative_values(argv: Sequence[str]) -> list[str]:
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
class Entry:
    value: object
    label: str  # where it came from, for messages: "--radius" or "job.toml: [needle] radius"
    base: Path | None = None  # folder that relative paths in a job file are relative to


_CONFIG_EXTRAS = ("title", "description", "demo")  # read by `jaxprint demo`, ignored by `jaxprint pipe`


def load_toml(path) -> dict:
    """The tables of the TOML file ``path``; ValueError naming the file for invalid TOML."""
    path = Path(path)
    with path.open("rb") as handle:
        try:
            return tomllib.load(handle)
        except tomllib.TOMLDecodeError as error:
            raise ValueError(f"{path}: not valid TOML: {error}") from None


def read_config(path) -> tuple[dict[str, Entry], dict]:
    """Entries of a TOML job file (keys as in CONFIG_KEYS) and its [demo] table."""
    path = Path(path)
    data = load_toml(path)
    entries: dict[str, Entry] = {}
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
            entries[key] = Entry(value, f"{path.name}: [{table}] {key}", path.parent)
    demo = {**data.get("demo", {}), **{key: data[key] for key in ("title", "description") if key in data}}
    return entries, demo


def merge(config: dict[str, Entry], args: argparse.Namespace) -> dict[str, Entry]:
    """Command-line options override the job file; a new model, needle size or drive replaces its group."""
    given = {
        key: Entry(getattr(args, key), "--" + key.replace("_", "-"))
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


def quantity(entry: Entry, unit: str) -> float:
    from ..units import parse_quantity

    return parse_quantity(entry.value, unit, entry.label)


def positive(entry: Entry, unit: str) -> float:
    value = quantity(entry, unit)
    if not value > 0:
        raise ValueError(
            f"{entry.label}: {entry.value!r} = {value:g} {unit} is outside the valid range (0, inf) {unit}"
        )
    return value


def resolve_ink(entries: dict[str, Entry]):
    from .. import rheology
    from ..io import read_viscosity_csv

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
            n = quantity(entries["n"], "") if "n" in entries else 1.0
            units[key] = f"Pa*s^{n!r}"
        values[key] = quantity(entries[key], units[key])
    ink = rheology.make_ink(model, **values)
    shown = ", ".join(
        f"{key} = {value:g}" + (" " + units[key].replace("*", " ") if units[key] else "")
        for key, value in values.items()
    )
    return ink, {"model": model, "parameters": values}, f"{type(ink).__name__} ink ({shown})"


def resolve(entries: dict[str, Entry]) -> PipeJob:
    """Check and convert a job's entries to SI (raises ValueError naming the option or key)."""
    from ..units import gauge_inner_radius, gauge_number

    ink, ink_inputs, ink_text = resolve_ink(entries)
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
        radius = positive(size, "m") / 2.0
        inputs["diameter"] = 2.0 * radius
        size_text = f"inner radius {radius * 1e6:g} um"
    else:
        radius = positive(size, "m")
        size_text = f"inner radius {radius * 1e6:g} um"
    inputs["radius"] = radius
    length = positive(entries["length"], "m") if "length" in entries else None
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
        drive, value = "pressure_drop", positive(entry, "Pa")
        drive_text = f"pressure drop {value:g} Pa"
    elif drives[0] == "pressure_gradient":
        drive, value = "pressure_gradient", quantity(entry, "Pa/m")
        if not value < 0:
            raise ValueError(
                f"{entry.label}: {entry.value!r} = {value:g} Pa/m is outside the valid range (-inf, 0) "
                "Pa/m: G = dp/dz < 0 for flow along +z (or give the drop with --pressure and "
                "--length)"
            )
        drive_text = f"pressure gradient {value:g} Pa/m"
    else:
        drive, value = "flow_rate", positive(entry, "m^3/s")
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


def check_outputs(
    outputs: dict, overwrite: bool, inputs: dict | None = None, folders: dict | None = None
) -> None:
    """Refuse, before anything is computed, output files that cannot be written
    (:func:`jaxprint.io.check_can_write`: an existing file without ``--force``, a missing folder) and two
    outputs on one path, or an output on an input's path. Keys are the option names (``"--csv"``), values the
    paths (``None``: not given); ``folders`` are output folders (checked for clashes only)."""
    from ..io import check_can_write

    def key(path) -> str:
        return os.path.normcase(str(Path(path).expanduser().resolve()))

    given = {name: path for name, path in outputs.items() if path is not None}
    for path in given.values():
        check_can_write(path, overwrite)
    seen: dict[str, str] = {}
    for name, path in {**given, **{k: v for k, v in (folders or {}).items() if v is not None}}.items():
        other = seen.setdefault(key(path), name)
        if other != name:
            raise ValueError(f"{other} and {name} both name {path}: give each output its own path")
    for name, path in (inputs or {}).items():
        if path is not None and key(path) in seen:
            raise ValueError(
                f"{seen[key(path)]} names the input {path} ({name}): refusing to overwrite an input file"
            )


_NUMPY_SCALAR = re.compile(r"\bnp\.(?:float|int|uint|bool_?)\d*\(([^()]*)\)")


def message(error: Exception) -> str:
    # "[Errno 2] No such file or directory: 'x.csv'" -> "x.csv: No such file or directory"
    if isinstance(error, OSError) and error.strerror and error.filename and len(error.args) == 2:
        return f"{error.filename}: {error.strerror}"
    return _NUMPY_SCALAR.sub(r"\1", str(error))  # "np.float64(8e-05)" (a repr in a message) -> "8e-05"


# =========================================================================================== ink-fit reports

#: SI unit of each fitted ink parameter, as printed ("-": dimensionless; the power-law m is in Pa s^n)
PARAMETER_UNITS = {
    "eta": "Pa s",
    "m": "Pa s^n",
    "n": "-",
    "eta0": "Pa s",
    "K": "s",
    "alpha": "-",
    "a1": "-",
    "a2": "-",
    "bagley_e": "-",
    "tau_y": "Pa",
    "eta_p": "Pa s",
    "eta_c": "Pa s",
}
#: what each parameter is, for the table (thesis (2.9)-(2.12); bagley_e in needle radii)
PARAMETER_MEANINGS = {
    "eta": "viscosity",
    "m": "consistency",
    "n": "flow index",
    "eta0": "zero-shear viscosity",
    "K": "time constant (1/K: corner shear rate)",
    "alpha": "shear-thinning exponent",
    "a1": "transition sharpness",
    "a2": "shear-thinning exponent",
    "bagley_e": "Bagley end correction (radii)",
    "tau_y": "yield stress",
    "eta_p": "plastic viscosity",
    "eta_c": "Casson viscosity",
}
#: the information criterion that ranks models (``--compare``)
CRITERION = "aicc"
CRITERION_LABEL = {"aic": "AIC", "aicc": "AICc", "bic": "BIC"}


def finite(value):
    """``value`` as a float, or ``None`` for ``None``, infinities and NaN (JSON has no infinity)."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def json_ready(value):
    """Dicts, lists and tuples of floats with the non-finite numbers replaced by ``None``."""
    import numpy as np

    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(v) for v in value]
    if isinstance(value, float | np.floating):
        return finite(value)
    return value


def corner_shear_rate(fit):
    """The derived corner shear rate 1/K of a Cross or Carreau–Yasuda fit: value, stderr, interval (``None``
    for a model without K)."""
    if "K" not in fit.params:
        return None
    k, se = fit.params["K"], fit.stderr["K"]
    lo, hi = fit.confidence_intervals["K"]
    interval = (1.0 / hi if hi else 0.0, 1.0 / lo if lo else None)  # 1/K is decreasing in K
    return {"value": 1.0 / k, "stderr": se / k**2, "confidence_interval": interval, "unit": "1/s"}


def fit_statistics(fit, extra: dict | None = None) -> dict:
    """The JSON object of one ink fit (a ``FitResultView`` with ``model`` and ``residuals_kind``; SI units,
    ``null`` for infinite or undefined numbers); ``extra`` entries go in before ``warnings``."""
    import numpy as np

    result = fit.result
    names = list(result.names)
    return {
        "model": fit.model,
        "residuals": fit.residuals_kind,
        "params": {n: finite(fit.params[n]) for n in names},
        "stderr": {n: finite(fit.stderr[n]) for n in names},
        "confidence_intervals": {n: [finite(v) for v in fit.confidence_intervals[n]] for n in names},
        "confidence_level": result.confidence_level,
        "profile_intervals": {n: [finite(v) for v in iv] for n, iv in result.profile_intervals.items()},
        "units": {n: PARAMETER_UNITS.get(n, "") for n in names},
        "correlation": {
            "names": names,
            "matrix": [[finite(v) for v in row] for row in np.asarray(result.correlation)],
        },
        "derived": {"corner_shear_rate": json_ready(corner_shear_rate(fit))} if "K" in fit.params else {},
        "n_points": result.n_points,
        "dof": result.dof,
        "rss": finite(result.rss),
        "residual_scale": finite(result.error_scale),
        "aic": finite(result.aic),
        "aicc": finite(result.aicc),
        "bic": finite(result.bic),
        "converged": result.converged,
        "iterations": result.iterations,
        **(extra or {}),
        "warnings": list(fit.warnings),
    }


def _bound(value, digits: int = 5) -> str:
    return "inf" if value is None else f"{value:.{digits}g}"


def _criterion(value) -> str:
    """An information criterion with 2 decimals ('inf' where AICc is undefined: N <= k + 1)."""
    return f"{value:.2f}" if math.isfinite(value) else "inf"


def parameter_table(fit) -> list[str]:
    """The lines of an ink fit's parameter table: value, standard error, confidence interval (profile or
    Wald), unit and meaning of each parameter, and the derived corner shear rate 1/K."""
    result = fit.result
    pct = f"{100 * result.confidence_level:g} %"
    rows = []
    for n in result.names:
        lo, hi = fit.confidence_intervals[n]
        how = " (profile)" if n in result.profile_intervals else ""
        rows.append(
            (
                n,
                f"{fit.params[n]:.6g}",
                f"{fit.stderr[n]:.3g}",
                f"[{_bound(lo)}, {_bound(hi)}]{how}",
                PARAMETER_UNITS.get(n, ""),
                PARAMETER_MEANINGS.get(n, ""),
            )
        )
    corner = corner_shear_rate(fit)
    if corner is not None:
        lo, hi = corner["confidence_interval"]
        rows.append(
            (
                "1/K",
                f"{corner['value']:.6g}",
                f"{corner['stderr']:.3g}",
                f"[{_bound(lo)}, {_bound(hi)}]",
                "1/s",
                "corner shear rate (derived)",
            )
        )
    head = ("parameter", "value", "std. error", f"{pct} confidence interval", "unit", "")
    widths = [max(len(row[i]) for row in (head, *rows)) for i in range(5)]
    lines = []
    for row in (head, *rows):
        cells = [row[0].ljust(widths[0]), row[1].rjust(widths[1]), row[2].rjust(widths[2])]
        cells += [row[3].ljust(widths[3]), row[4].ljust(widths[4]), row[5]]
        lines.append("  ".join(cells).rstrip())
    return lines


def goodness_of_fit(fit, measured: str) -> list[str]:
    """The goodness-of-fit and optimiser lines of an ink fit; ``measured`` names the fitted quantity in the
    residual scale of log residuals ("about 2.5 % scatter of Q")."""
    result = fit.result
    scale = result.error_scale
    scale_text = (
        f"{scale:.3g} (about {100 * scale:.2g} % scatter of {measured})"
        if fit.residuals_kind == "log"
        else f"{scale:.3g}"
    )
    if "sigma" in fit.data:
        scale_text = f"{scale:g} (known sigma; chi^2 = RSS = {result.rss:.4g})"
    return [
        f"goodness of fit: N = {result.n_points}, dof = {result.dof}, residual scale = {scale_text}",
        f"                 RSS = {result.rss:.4g}, AIC = {result.aic:.2f}, AICc = {_criterion(result.aicc)}, "
        f"BIC = {result.bic:.2f}",
        f"optimiser: {optimiser_outcome(result)} after {result.iterations} iterations",
    ]


def ranking_table(fits, text: str) -> list[str]:
    """The lines of a model ranking (fits best first by :data:`CRITERION`) and its recommendation ``text``."""
    import textwrap

    best = min(getattr(f.result, CRITERION) for f in fits)
    rows = [
        (
            str(rank),
            f.model,
            str(len(f.params)),
            f"{f.result.error_scale:.3g}",
            f"{f.result.aic:.2f}",
            _criterion(f.result.aicc),
            f"{f.result.bic:.2f}",
            f"{getattr(f.result, CRITERION) - best:.2f}",
            str(len(f.warnings)),
        )
        for rank, f in enumerate(fits, start=1)
    ]
    head = (
        "rank",
        "model",
        "k",
        "residual scale",
        "AIC",
        "AICc",
        "BIC",
        f"d{CRITERION_LABEL[CRITERION]}",
        "warnings",
    )
    widths = [max(len(row[i]) for row in (head, *rows)) for i in range(len(head))]
    lines = [
        f"models ranked by {CRITERION_LABEL[CRITERION]} (k: fitted parameters; dAICc < 2: not distinguishable)"
    ]
    lines += [
        "  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip() for row in (head, *rows)
    ]
    lines += ["", "recommendation: " + "\n".join(textwrap.wrap(text, 100, subsequent_indent="  "))]
    return lines


def recommended(fits, text: str):
    """The fit that a ranking's recommendation names (it starts with '<model> is recommended')."""
    return next((f for f in fits if text.startswith(f"{f.model} is recommended")), fits[0])


def optimiser_outcome(result) -> str:
    """'converged', or 'NOT converged: <the RESULTS message>' (e.g. the data do not determine a parameter)."""
    if result.converged:
        return "converged"
    from ..results import message as result_message

    return f"NOT converged: {result_message(result.result)}"
