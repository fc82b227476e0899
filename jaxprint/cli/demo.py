"""``jaxprint demo`` and ``jaxprint assess``: the main job — ink, needle flow, cells — with a short report.

The pipeline (:func:`run_assessment`): optionally fit the ink model to capillary data (``jaxprint fit
capillary``), solve the flow in the printing needle (``jaxprint pipe``), estimate what it does to the cells —
residence times, exit elongation and the surviving fraction for a critical shear stress (:mod:`jaxprint.printing`,
thesis §3.3), and the Roscoe deformation and stress of a hyperelastic cell at every radial position, at the
largest reachable offset and at the exit (:mod:`jaxprint.roscoe`, pub3 methods i and ii) — and write a report
folder: ``report.md`` with the figures, ``summary.json`` (needle flow), ``cells.json`` (the cell numbers),
``fit.json`` (the fit, if any), ``profiles.csv`` and the figures ``profiles.png``, ``cells.png``, ``fit.png``.

``jaxprint demo`` runs it on the bundled example (``examples/alginate_21G.toml``), the pub1 capillary case: 2.5 %
alginate, Cross-3 (η0 = 6.8 Pa s, γ̇_c = 27.9 1/s, α = 0.78) in a 21G needle (A = 275.5 µm, L = 28 mm) at 100 kPa.
Its ``[demo.fit]`` table names the bundled SYNTHETIC capillary data (``alginate_capillary_synthetic.csv``,
generated with those parameters by ``examples/make_capillary_data.py``); the demo fits the ink to them, reports
the fitted parameters next to the generating ones and uses the fitted ink downstream. The cells are pub3's
(µ = 1 kPa, R_c = 8 µm, neo-Hookean, viscosity ratio 1) unless ``[demo.cells]`` says otherwise, with the
thesis's survival threshold from the job file. ``jaxprint assess`` (:mod:`jaxprint.cli.assess`) runs the same
pipeline on the user's files and options.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import warnings
from pathlib import Path

import numpy as np

from ..assess import Assessment, Cells, assess, check_cells
from ..io import agg_figure, write_profiles_csv, write_profiles_plot
from .common import EXAMPLE_JOB, INK_PARAMETERS, Entry, PipeJob, positive, quantity, read_config, resolve
from .pipe import DEFAULT_POINTS, SOLUTION_FIELDS, notes, profiles, solution_dict, solve, summary_table

#: Rows of the Roscoe table in report.md (every radius is in cells.json).
REPORT_ROWS = 9
#: Keys of a cells table ([demo.cells] or the [cells] table of an assessment job).
CELL_KEYS = (
    "critical_stress",
    "spread",
    "source",
    "shear_modulus",
    "mu",
    "cell_radius",
    "w",
    "viscosity_ratio",
    "max_offset",
    "branch",
    "points",
    "mechanics_source",
)


def _example_file(name: str) -> Path:
    """A bundled example: ``jaxprint/data/NAME`` (packaged) or ``examples/NAME`` (source checkout)."""
    here = Path(__file__).resolve().parent.parent  # the jaxprint package folder
    for candidate in (here / "data" / name, here.parent / "examples" / name):
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(
        f"the bundled example {name} was not found (looked in {here / 'data'} and {here.parent / 'examples'})"
    )


def check_output_folder(output, force: bool) -> Path:
    """The report folder: it may exist only as a folder, and a non-empty one only with ``force``."""
    output = Path(output)
    if output.exists() and not output.is_dir():
        raise FileExistsError(f"--output: {output} exists and is not a folder")
    if output.is_dir() and any(output.iterdir()) and not force:
        raise FileExistsError(
            f"--output: {output} is not empty; refusing to overwrite its files (use --force, "
            "or choose another folder with --output DIR)"
        )
    return output


# =========================================================================================== inputs


def _bounded(entry: Entry, low: float, high: float | None) -> float:
    value = quantity(entry, "")
    if not (math.isfinite(value) and value >= low and (high is None or value <= high)):
        valid = f"[{low:g}, {'inf)' if high is None else f'{high:g}]'}"
        raise ValueError(f"{entry.label}: {entry.value!r} is outside the valid range {valid}")
    return value


def cell_inputs(table: dict, label: str, defaults: Cells | None = None, labels: dict | None = None) -> Cells:
    """A cells table (values with units; keys ``CELL_KEYS``) on top of ``defaults``; raises ValueError.

    Messages name a value ``labels[key]`` if given (e.g. the command-line option), else ``"{label} {key}"``.
    """
    if not isinstance(table, dict):
        raise ValueError(f"{label} must be a table")
    unknown = sorted(set(table) - set(CELL_KEYS))
    if unknown:
        raise ValueError(f"{label} has unknown keys {unknown}; valid keys: {', '.join(CELL_KEYS)}")
    if "mu" in table and "shear_modulus" in table:
        raise ValueError(f"{label}: give 'shear_modulus' or its alias 'mu', not both")
    values = dataclasses.asdict(defaults if defaults is not None else Cells())

    def entry(key):
        return Entry(table[key], (labels or {}).get(key, f"{label} {key}"))

    for key, unit in (("critical_stress", "Pa"), ("spread", "Pa"), ("cell_radius", "m"), ("max_offset", "m")):
        if key in table:
            values[key] = positive(entry(key), unit)
    for key in ("shear_modulus", "mu"):
        if key in table:
            values["shear_modulus"] = positive(entry(key), "Pa")
    if "w" in table:
        values["w"] = _bounded(entry("w"), 0.0, 1.0)
    if "viscosity_ratio" in table:
        values["viscosity_ratio"] = _bounded(entry("viscosity_ratio"), 0.0, None)
    if "branch" in table:
        if table["branch"] not in ("compressive", "tensile"):
            raise ValueError(
                f"{entry('branch').label}: {table['branch']!r} is not 'compressive' or 'tensile'"
            )
        values["branch"] = table["branch"]
    if "points" in table:
        points = table["points"]
        if isinstance(points, bool) or not isinstance(points, int) or points < 2:
            raise ValueError(f"{entry('points').label}: {points!r} is not an integer >= 2")
        values["points"] = points
    for key in ("source", "mechanics_source"):
        if key in table:
            values[key] = str(table[key])
    mechanics = {"shear_modulus", "mu", "cell_radius", "w", "viscosity_ratio"}
    if mechanics & set(table) and "mechanics_source" not in table:
        values["mechanics_source"] = None  # the user's own values: no citation
    if values["spread"] is not None and values["critical_stress"] is None:
        raise ValueError(f"{label}: 'spread' needs 'critical_stress'")
    return Cells(**values)


@dataclasses.dataclass(frozen=True)
class AssessmentInputs:
    """Everything :func:`run_assessment` needs; built from a job file and/or command-line options."""

    config: dict  # the [ink]/[needle]/[drive]/[solver] entries (name -> Entry), options merged in
    cells: Cells
    fit: dict | None = None  # a fit table (FIT_KEYS), or None
    fit_label: str = "[fit]"
    fit_base: Path | None = None  # folder of relative paths in the fit table
    measured_viscosity: Entry | None = None  # a viscosity table to compare with
    title: str = "jaxprint assessment"
    description: str | None = None
    reference: dict = dataclasses.field(default_factory=dict)  # published values ([demo.reference])
    origin: str = ""  # "Job file: `x.toml`." for the report


def demo_inputs(job_file: Path) -> AssessmentInputs:
    """The demo's inputs from its job file: [ink]… tables, [demo], [demo.fit], [demo.cells], [demo.reference]."""
    config, demo = read_config(job_file)
    measured = None
    if "measured_viscosity" in demo:
        measured = Entry(
            demo["measured_viscosity"], f"{job_file.name}: [demo] measured_viscosity", job_file.parent
        )
    return AssessmentInputs(
        config=config,
        cells=cell_inputs(demo.get("cells", {}), f"{job_file.name}: [demo.cells]"),
        fit=demo.get("fit"),
        fit_label=f"{job_file.name}: [demo.fit]",
        fit_base=job_file.parent,
        measured_viscosity=measured,
        title=demo.get("title", "jaxprint demo"),
        description=demo.get("description"),
        reference=demo.get("reference", {}),
        origin=f"Job file: `{job_file.name}`.",
    )


def run_demo(args: argparse.Namespace) -> int:
    """``jaxprint demo``: the bundled example through :func:`run_assessment`."""
    output = check_output_folder(args.output, args.force)
    return run_assessment(demo_inputs(_example_file(EXAMPLE_JOB)), output)


# =========================================================================================== the pipeline


def run_assessment(inputs: AssessmentInputs, output: Path) -> int:
    """Fit (optional), needle flow, cells; write the report folder ``output`` and print a summary."""
    config = dict(inputs.config)
    if inputs.fit is not None and not any(key in config for key in ("model", "viscosity_csv")):
        # the fitted ink replaces this stand-in (which only lets the needle and drive be checked first)
        config["model"] = Entry("newtonian", "[fit]")
        config["eta"] = Entry(1.0, "[fit]")
    job = resolve(config)
    check_cells(inputs.cells, job.radius)
    fitted = _fit_ink(inputs.fit, inputs.fit_label, inputs.fit_base) if inputs.fit is not None else None
    if fitted is not None:
        job = _with_fitted_ink(job, fitted)
    solution = solve(job)
    columns = profiles(solution)

    comparison = None
    if inputs.measured_viscosity is not None:
        measured = {**inputs.config, "viscosity_csv": inputs.measured_viscosity}
        for key in ("model", *INK_PARAMETERS):
            measured.pop(key, None)
        measured_job = resolve(measured)
        comparison = (measured_job, solve(measured_job))

    roscoe_results = assess(solution, inputs.cells, length=job.length)  # the library's pipeline
    estimates = roscoe_results.estimates

    output.mkdir(parents=True, exist_ok=True)
    summary = solution_dict(solution, job)
    (output / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    write_profiles_csv(output / "profiles.csv", columns, overwrite=True)
    write_profiles_plot(output / "profiles.png", columns, job.description, overwrite=True)
    if fitted is not None:
        (output / "fit.json").write_text(json.dumps(_fit_json(fitted), indent=2) + "\n", encoding="utf-8")
        _write_fit_figure(output / "fit.png", fitted)
    cells = _cells_json(inputs.cells, estimates, roscoe_results)
    (output / "cells.json").write_text(json.dumps(cells, indent=2) + "\n", encoding="utf-8")
    _write_cells_figure(output / "cells.png", roscoe_results, inputs.cells, float(solution.radius))
    report = _report(inputs, job, solution, comparison, fitted, estimates, roscoe_results)
    (output / "report.md").write_text(report, encoding="utf-8")

    if fitted is not None:
        print(_fit_text(fitted) + "\n")
    print(summary_table(solution, job))
    print("\n" + "\n".join(_cells_text(estimates, roscoe_results, inputs.cells)))
    extra = "fit.json, fit.png, " if fitted is not None else ""
    print(
        f"\nwrote {output / 'report.md'}, summary.json, cells.json, profiles.csv, profiles.png, cells.png"
        + (f", {extra.rstrip(', ')}" if extra else "")
    )
    return 0


# =========================================================================================== the ink fit


@dataclasses.dataclass(frozen=True)
class _FittedInk:
    data: object  # _cli_fit.CapillaryInput
    fit: object  # fit.capillary.CapillaryFit
    generating: dict  # parameter -> SI value the synthetic data were made with (may be empty)
    label: str  # "alginate_21G.toml: [demo.fit]"


#: Keys of a fit table ([demo.fit] or the [fit] table of an assessment job).
FIT_KEYS = ("data", "model", "residuals", "radius", "diameter", "gauge", "length", "density", "generating")


def _fit_ink(spec: dict, label: str, base: Path | None = None) -> _FittedInk:
    """Fit a fit table's capillary data (keys: data, model, residuals, radius/diameter/gauge, length, density,
    and a ``generating`` table of the values that made synthetic data). ``label`` names the table in messages,
    relative paths are relative to ``base``."""
    from .fit import MODEL_CHOICES, load_capillary, run_fit

    if not isinstance(spec, dict) or "data" not in spec:
        raise ValueError(f"{label} needs a 'data' key naming a capillary CSV file")
    unknown = sorted(set(spec) - set(FIT_KEYS))
    if unknown:
        raise ValueError(f"{label} has unknown keys {unknown}; valid keys: {', '.join(FIT_KEYS)}")
    path = Path(str(spec["data"]))
    if base is not None and not path.is_absolute():
        path = base / path
    needle = {
        key: spec[key] if isinstance(spec[key], Entry) else Entry(spec[key], f"{label} {key}")
        for key in ("radius", "diameter", "gauge", "length", "density")
        if key in spec
    }
    data = load_capillary(path, **needle)
    model = str(spec.get("model", "cross"))
    if model not in MODEL_CHOICES:
        raise ValueError(f"{label} model: unknown model {model!r}; valid: {', '.join(MODEL_CHOICES)}")
    residuals = str(spec.get("residuals", "log"))
    if residuals not in ("log", "absolute"):
        raise ValueError(f"{label} residuals: {residuals!r} is not 'log' or 'absolute'")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        fit = run_fit(data, model, residuals=residuals)
    generating = {}
    for key, value in spec.get("generating", {}).items():
        if key not in INK_PARAMETERS:
            raise ValueError(f"{label}.generating: unknown parameter {key!r}")
        generating[key] = positive(Entry(value, f"{label}.generating {key}"), INK_PARAMETERS[key])
    return _FittedInk(data, fit, generating, label)


def _with_fitted_ink(job: PipeJob, fitted: _FittedInk) -> PipeJob:
    fit = fitted.fit
    shown = ", ".join(f"{k} = {v:.4g}" for k, v in fit.params.items())
    ink_text = f"{type(fit.ink).__name__} ink fitted to {fitted.data.table.path.name} ({shown})"
    rest = job.description.split(";", 1)[1] if ";" in job.description else ""
    inputs = {
        **job.inputs,
        "ink": {"model": fit.model, "parameters": dict(fit.params), "fitted_to": fitted.data.inputs["data"]},
    }
    return dataclasses.replace(
        job, ink=fit.ink, inputs=inputs, description=ink_text + (";" + rest if rest else "")
    )


def _fit_json(fitted: _FittedInk) -> dict:
    from .fit import fit_dict

    fit = fitted.fit
    inputs = {**fitted.data.inputs, "model": fit.model, "residuals": fit.residuals_kind}
    return {**fit_dict(fit), "generating": fitted.generating, "inputs": inputs}


def _write_fit_figure(path: Path, fitted: _FittedInk) -> None:
    from ..fit import capillary
    from .fit import write_fit_plot

    fit = fitted.fit
    reference = None
    if fitted.generating and set(fitted.generating) == set(fit.params):
        reference = ("generating ink of the synthetic data", capillary.make_ink(fit.model, fitted.generating))
    title = f"{fit.model} fit to {fitted.data.table.path.name} ({fitted.data.points} points)"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        write_fit_plot(path, [fit], title, overwrite=True, reference=reference)


def _fit_rows(fitted: _FittedInk) -> list[tuple]:
    """(name, value, stderr, (lo, hi), unit, generating or None, inside the interval or None) per parameter."""
    from .fit import PARAMETER_UNITS

    fit = fitted.fit
    rows = []
    for name in fit.result.names:
        lo, hi = fit.confidence_intervals[name]
        true = fitted.generating.get(name)
        inside = None if true is None else (lo <= true and (hi is None or true <= hi))
        rows.append((name, fit.params[name], fit.stderr[name], (lo, hi), PARAMETER_UNITS[name], true, inside))
    return rows


def _fit_text(fitted: _FittedInk) -> str:
    """The fit printed by the demo: fitted ± standard error, interval, generating value."""
    fit = fitted.fit
    pct = f"{100 * fit.result.confidence_level:g} %"
    lines = [
        f"{fit.model} fit to {fitted.data.description}",
        f"{'parameter':<9}  {'fitted':>10}  {'std. error':>10}  {pct + ' interval':<22}  {'generating':>10}  unit",
    ]
    for name, value, se, (lo, hi), unit, true, inside in _fit_rows(fitted):
        interval = f"[{lo:.4g}, {'inf' if hi is None else f'{hi:.4g}'}]"
        shown = "" if true is None else f"{true:.4g}" + ("" if inside else " (outside)")
        lines.append(f"{name:<9}  {value:>10.4g}  {se:>10.3g}  {interval:<22}  {shown:>10}  {unit}")
    result = fit.result
    lines.append(
        f"N = {result.n_points}, dof = {result.dof}, residual scale = {result.error_scale:.3g} "
        f"({fit.residuals_kind} residuals), AICc = {result.aicc:.2f}"
    )
    lines += [f"warning: {w}" for w in fit.warnings]
    if fitted.generating:
        lines.append(
            "(the data are SYNTHETIC, made with the generating values; see examples/make_capillary_data.py)"
        )
    return "\n".join(lines)


def _fit_report_lines(fitted: _FittedInk) -> list[str]:
    fit, data = fitted.fit, fitted.data
    pct = f"{100 * fit.result.confidence_level:g} %"
    lines = [
        "## Ink fitted to capillary data",
        "",
        f"The {fit.model} model was fitted to {data.description} "
        f"({fit.residuals_kind} residuals, exact pipe solver, Levenberg–Marquardt; `jaxprint fit capillary`)."
        + (
            " **These data are synthetic**: generated by `examples/make_capillary_data.py` from the values in "
            "the last column with 3 % multiplicative noise, so the fit can be checked against the truth."
            if fitted.generating
            else ""
        ),
        "",
        f"| parameter | fitted | std. error | {pct} interval | unit |"
        + (" generating |" if fitted.generating else ""),
        "|---|---|---|---|---|" + ("---|" if fitted.generating else ""),
    ]
    for name, value, se, (lo, hi), unit, true, inside in _fit_rows(fitted):
        row = (
            f"| {name} | {value:.4g} | {se:.2g} | [{lo:.4g}, {'∞' if hi is None else f'{hi:.4g}'}] | {unit} |"
        )
        if fitted.generating:
            row += "" if true is None else f" {true:.4g}{'' if inside else ' (outside the interval)'} |"
        lines.append(row)
    result = fit.result
    lines += [
        "",
        f"N = {result.n_points} points, {result.dof} degrees of freedom, residual scale {result.error_scale:.3g} "
        f"(≈ {100 * result.error_scale:.2g} % scatter of Q), AIC = {result.aic:.2f}, AICc = {result.aicc:.2f}, "
        f"BIC = {result.bic:.2f}; wall shear rates of the data "
        f"{min(fit.wall_shear_rate):.3g}–{max(fit.wall_shear_rate):.3g} 1/s.",
    ]
    lines += [""] + [f"Warning: {w}." for w in fit.warnings] if fit.warnings else []
    lines += [
        "",
        "![flow rate against pressure with the fit and its 95 % band; fitted viscosity curve with the "
        "Rabinowitsch–Mooney points](fit.png)",
        "",
        "The needle flow and the cell estimates below use the fitted ink.",
        "",
    ]
    return lines


def _relative(value: float, reference: float) -> str:
    return f"{(value / reference - 1.0) * 100:+.2f} %"


def _report(
    inputs: AssessmentInputs, job: PipeJob, solution, comparison, fitted, estimates, roscoe_results
) -> str:
    """The Markdown report."""
    lines = [f"# {inputs.title}", ""]
    if inputs.description:
        lines += [str(inputs.description).strip(), ""]
    lines += [f"{inputs.origin} {job.description}.".strip(), ""]
    if fitted is not None:
        lines += _fit_report_lines(fitted)
    reference = inputs.reference
    lines += [
        "## Needle flow",
        "",
        "| quantity | value | unit |" + (" reference |" if reference else ""),
        "|---|---|---|" + ("---|" if reference else ""),
    ]
    for name, unit in SOLUTION_FIELDS:
        value = float(getattr(solution, name))
        row = f"| {name} | {value:.6g} | {unit} |"
        if reference:
            ref = reference.get(name)
            row += f" {ref:g} ({_relative(value, ref)}) |" if isinstance(ref, int | float) else " |"
        lines.append(row)
    if reference.get("source"):
        lines += ["", f"Reference: {reference['source']}."]
        if fitted is not None and fitted.generating:
            lines[-1] += (
                " The reference used the published parameters; this ink is the fit to the synthetic data, whose "
                "parameters differ from those within their uncertainty (see above)."
            )
    q = float(solution.flow_rate)
    lines += [
        "",
        f"Flow rate {q * 1e9 * 60:.4g} uL/min (about {q * 1e6 * 60 * 1e3:.4g} mg/min at 1000 kg/m^3).",
    ]
    lines += [f"\nNote: {note}." for note in notes(solution, job)]

    if comparison is not None:
        measured_job, measured = comparison
        lines += [
            "",
            "## Measured viscosity table instead of the fitted model",
            "",
            f"{measured_job.description}.",
            "",
            "| quantity | model | table | difference |",
            "|---|---|---|---|",
        ]
        for name in ("flow_rate", "u_max", "wall_shear_rate", "mean_viscosity"):
            a, b = float(getattr(solution, name)), float(getattr(measured, name))
            lines.append(f"| {name} | {a:.6g} | {b:.6g} | {_relative(b, a)} |")
        for note in notes(measured, measured_job):
            lines += ["", f"Note: {note}."]

    lines += ["", "## Cells", ""] + _cell_lines(inputs.cells, estimates)
    lines += ["", "## Cell deformation and stress (Roscoe theory)", ""]
    lines += _roscoe_report_lines(roscoe_results, inputs.cells)
    lines += [
        "",
        "## Files",
        "",
        "- `summary.json`: the needle-flow solution fields and inputs (SI units)",
        "- `cells.json`: residence times, exit elongation, survival, and the Roscoe states at every radius, at "
        "the largest offset and at the exit (SI units)",
        f"- `profiles.csv`: velocity, shear rate, viscosity and shear stress on {DEFAULT_POINTS} radii",
        "- `profiles.png`: the same profiles plotted",
        "- `cells.png`: cell deformation and stress against the radial position",
    ]
    if fitted is not None:
        lines += [
            "- `fit.json`: the ink fit (parameters, standard errors, intervals, AIC/BIC, warnings; SI units)",
            "- `fit.png`: the capillary data with the fit and its band, and the fitted viscosity curve",
        ]
    lines.append("")
    return "\n".join(lines)


# =========================================================================================== cells: printing


def _cell_lines(cells: Cells, estimates) -> list[str]:
    """The report's table of printing estimates (``Assessment.estimates`` rows) and the survival note."""
    rows = estimates
    lines = ["| quantity | value | unit | source |", "|---|---|---|---|"]
    lines += [
        f"| {label} | {float(value):.4g} | {unit} | {source} |" for _, label, value, unit, source in rows
    ]
    if cells.critical_stress is not None:
        spread_text = f" with a standard deviation of {cells.spread:g} Pa" if cells.spread is not None else ""
        source = f" ({cells.source})" if cells.source else ""
        lines += [
            "",
            f"Survival of uniformly distributed cells for a critical shear stress of {cells.critical_stress:g} Pa"
            f"{spread_text}{source}.",
        ]
    return lines


def _describe_mechanics(cells: Cells, source: bool = True) -> str:
    law = "neo-Hookean" if cells.w == 1 else f"Mooney–Rivlin (w = {cells.w:g})"
    text = (
        f"A {law} cell of shear modulus µ = {cells.shear_modulus:g} Pa and radius R_c = "
        f"{cells.cell_radius * 1e6:g} µm, viscosity ratio {cells.viscosity_ratio:g}"
    )
    return text + (f" ({cells.mechanics_source})" if source and cells.mechanics_source else "")


def _roscoe_dicts(results: Assessment, cells: Cells) -> dict:
    from .roscoe import exit_dict, profile_extra, state_dicts

    rows = state_dicts(results.profile.state, profile_extra(results.profile))
    for row in rows:
        row["valid"] = bool(row["valid"])
    peak = state_dicts(results.peak.state, profile_extra(results.peak))[0]
    peak["valid"] = bool(peak["valid"])
    return {
        "profile": rows,
        "maximum_cell_stress": peak,
        "exit_elongation": exit_dict(results.exit, cells.branch),
    }


def _number(value):
    value = float(value)
    return value if math.isfinite(value) else None


def _cells_json(cells: Cells, estimates, results: Assessment) -> dict:
    out = {"inputs": cells.as_dict()}
    if isinstance(estimates, str):
        out["estimates"] = None
        out["estimates_note"] = estimates
    else:
        out["estimates"] = {
            key: {"value": _number(value), "unit": unit, "label": label, "source": source}
            for key, label, value, unit, source in estimates
        }
    out["roscoe"] = _roscoe_dicts(results, cells)
    return out


def _roscoe_report_lines(results: Assessment, cells: Cells) -> list[str]:
    profile, peak, exit_ = results.profile, results.peak, results.exit
    lines = [
        f"{_describe_mechanics(cells)}, in the local shear flow of the needle: at its centre's radial position r "
        "the cell sees simple shear with the fluid stress σ_f(r) = −G r/2, so Ca(r) = σ_f(r)/µ (pub3 method i, "
        "`jaxprint roscoe`); D is the Taylor deformation, θ the inclination of the long axis from the flow "
        "direction, σ_vM the von Mises cell stress.",
        "",
        "| r [µm] | σ_f [Pa] | Ca | D | θ [deg] | σ_vM [Pa] |",
        "|---|---|---|---|---|---|",
    ]
    n = int(np.asarray(profile.radial_position).size)
    shown = sorted({int(round(k)) for k in np.linspace(0, n - 1, min(REPORT_ROWS, n))})
    state = profile.state
    for i in shown:
        r = float(profile.radial_position[i]) * 1e6
        if bool(state.converged[i]):
            lines.append(
                f"| {r:.4g} | {float(profile.fluid_stress[i]):.4g} | {float(state.capillary_number[i]):.4g} | "
                f"{float(state.taylor_deformation[i]):.4f} | {float(state.inclination_degrees[i]):.2f} | "
                f"{float(profile.von_mises_stress[i]):.4g} |"
            )
        else:
            lines.append(
                f"| {r:.4g} | {float(profile.fluid_stress[i]):.4g} | {float(state.capillary_number[i]):.4g} | "
                "no steady state | | |"
            )
    s = peak.state
    where = float(peak.radial_position) * 1e6
    if bool(s.converged):
        lines += [
            "",
            f"**Maximum cell stress during printing** (cell centre at r = {where:.4g} µm, the largest offset "
            f"{'A − R_c' if cells.max_offset is None else 'given'}): σ_vM = {float(peak.von_mises_stress):.4g} Pa, "
            f"D = {float(s.taylor_deformation):.4f}, θ = {float(s.inclination_degrees):.2f}°, "
            f"α1/α2/α3 = {float(s.stretches[0]):.4f}/{float(s.stretches[1]):.4f}/{float(s.stretches[2]):.4f}, "
            f"Ca = {float(s.capillary_number):.4g}.",
        ]
    else:
        lines += ["", f"**Maximum cell stress during printing**: no steady state at r = {where:.4g} µm."]
    e = exit_.state
    text = (
        f"**At the nozzle exit** (centred cells, pub3 method ii, eqs (16)–(18), {cells.branch} branch): "
        f"elongation rate {float(exit_.elongation_rate):.4g} 1/s, elongational stress "
        f"{float(exit_.elongational_stress):.4g} Pa"
    )
    if bool(e.converged):
        text += (
            f"; axial stretch α1 = {float(e.stretches[0]):.4f}, radial α2 = α3 = {float(e.stretches[1]):.4f}, "
            f"cell stress σ_vM = {float(exit_.von_mises_stress):.4g} Pa."
        )
    else:
        text += (
            f"; no steady state: σ_elong/µ = {float(e.stress_ratio):.4g} exceeds the existence limit "
            f"{float(e.limit):.4g} (the stationary theory predicts unbounded strain)."
        )
    lines += ["", text]
    lines += [
        "",
        "![Taylor deformation, inclination and von Mises cell stress against the radial position](cells.png)",
        "",
        f"All {n} radial positions are in `cells.json`. The local-shear picture holds for R_c <= r <= A − R_c; "
        "cells on the axis are better described by the exit estimate.",
    ]
    return lines


def _cells_text(estimates, results: Assessment, cells: Cells) -> list[str]:
    """The cell summary printed by the commands."""
    lines = []
    if not isinstance(estimates, str):
        for key, label, value, unit, _ in estimates:
            if key.startswith("survival") or key == "mean_residence_time":
                lines.append(f"{label}: {float(value):.4g} {unit}".rstrip(" -"))
    peak, exit_ = results.peak, results.exit
    if bool(peak.state.converged):
        lines.append(
            f"maximum cell stress (Roscoe, r = {float(peak.radial_position) * 1e6:.4g} um): "
            f"{float(peak.von_mises_stress):.4g} Pa, D = {float(peak.state.taylor_deformation):.4f}"
        )
    if bool(exit_.state.converged):
        lines.append(f"cell stress at the exit (centred cell): {float(exit_.von_mises_stress):.4g} Pa")
    return lines


def _write_cells_figure(path: Path, results: Assessment, cells: Cells, radius: float) -> None:
    profile, peak, exit_ = results.profile, results.peak, results.exit
    state = profile.state
    ok = np.asarray(state.converged)
    r = np.asarray(profile.radial_position) * 1e6
    figure = agg_figure(figsize=(9.5, 3.9), layout="constrained")
    left, right = figure.subplots(1, 2, sharex=True)
    left.plot(r[ok], np.asarray(state.taylor_deformation)[ok], color="C0", label="Taylor deformation D")
    left.set_ylabel("D [-]")
    twin = left.twinx()
    twin.plot(r[ok], np.asarray(state.inclination_degrees)[ok], color="C1", ls="--", label="inclination θ")
    twin.set_ylabel("θ [deg]")
    handles = left.get_legend_handles_labels()[0] + twin.get_legend_handles_labels()[0]
    left.legend(handles=handles, fontsize=8, loc="center left")
    right.plot(r[ok], np.asarray(profile.von_mises_stress)[ok], color="k", label="cell stress σ_vM")
    right.plot(r, np.asarray(profile.fluid_stress), color="C2", ls=":", label="fluid stress σ_f")
    if bool(peak.state.converged):
        right.plot(
            [float(peak.radial_position) * 1e6],
            [float(peak.von_mises_stress)],
            "o",
            color="C3",
            label="maximum during printing",
        )
    if bool(exit_.state.converged):
        right.axhline(float(exit_.von_mises_stress), color="C4", ls="--", lw=1, label="exit, centred cell")
    right.set_ylabel("stress [Pa]")
    right.legend(fontsize=8)
    for ax in (left, right):
        ax.set_xlabel("radial position of the cell centre r [µm]")
        ax.set_xlim(0.0, radius * 1e6)
        ax.grid(True, alpha=0.3)
    figure.suptitle(
        f"Roscoe theory in the needle's local shear flow: {_describe_mechanics(cells, False)}", fontsize=9
    )
    figure.savefig(path, dpi=120)
