"""``jaxprint fit capillary``: ink parameters from pressure–flow data measured on the printer.

Reads a CSV file (:func:`jaxprint.io.read_capillary_csv`), fits a rheology model with
:func:`jaxprint.fit.capillary.fit` (or ranks several with :func:`~jaxprint.fit.capillary.compare`), and prints
the parameters with standard errors and confidence intervals, the identifiability warnings and the goodness of
fit — as a table or as JSON (SI units) — and optionally a figure (flow curve with its confidence band, and the
fitted viscosity curve next to the model-free Rabinowitsch–Mooney points). ``jaxprint demo`` uses the same
functions on the bundled synthetic data set. Usage and the statistics: ``docs/fit.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import textwrap
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

from .common import (
    CRITERION,
    CRITERION_LABEL,
    MODEL_CHOICES,
    PARAMETER_UNITS,  # noqa: F401 (re-exported: the demo's report uses it)
    PROG,
    Entry,
    finite,
    fit_statistics,
    goodness_of_fit,
    parameter_table,
    positive,
    ranking_table,
    recommended,
)

if TYPE_CHECKING:  # numpy, JAX and pint are imported where they are used: `jaxprint --help` stays light
    from ..io import CapillaryTable

__all__ = [
    "add_fit_parser",
    "CapillaryInput",
    "load_capillary",
    "fit_dict",
    "fit_table",
    "compare_table",
    "recommended",
    "write_fit_plot",
]

#: the models of ``--model`` and ``--compare`` (a literal: building the parser must not import JAX; the names are
#: keys of ``jaxprint.fit.capillary.MODELS``); the yield-stress models last


# =========================================================================================== the parser


def add_fit_parser(commands) -> None:
    """Register ``jaxprint fit capillary`` on the ``jaxprint`` sub-command action ``commands``."""
    fit = commands.add_parser(
        "fit",
        allow_abbrev=False,
        help="fit ink parameters to measurements",
        description="Fit material parameters to measurements, with uncertainties. Experiments: capillary (pressure–flow data on the printer), rotational (a viscosity sweep on a rotational rheometer), afm (force–deformation curves).",
    )
    experiments = fit.add_subparsers(dest="experiment", metavar="EXPERIMENT", parser_class=type(fit))
    experiments.required = True
    cap = experiments.add_parser(
        "capillary",
        allow_abbrev=False,
        help="ink model from pressure-flow data through a needle",
        description="Fit an ink model to capillary data (pressure drop and flow rate through a needle, as "
        "measured on the printer) with the exact pipe solver and Levenberg-Marquardt; print the parameters "
        "with standard errors and confidence intervals, identifiability warnings and goodness of fit. The CSV "
        "file needs a header row with units in brackets, e.g. 'pressure_drop [kPa], flow_rate [uL/min]' or "
        "'pressure [kPa], mass_flow_rate [mg/min]' (then --density), optionally 'sigma [flow unit]' and "
        "per-row 'radius [um]'/'diameter [um]' and 'length [mm]' columns for several needles. "
        "Example: jaxprint fit capillary examples/alginate_capillary_synthetic.csv --radius 275.5um "
        "--length 28mm --density 1000kg/m^3",
    )
    cap.add_argument("data", metavar="DATA.csv", help="the measurements (see above; '#' lines are comments)")
    needle = cap.add_argument_group(
        "needle (one of --radius, --diameter, --gauge, and --length; optional if the file has the columns)"
    )
    size = needle.add_mutually_exclusive_group()
    size.add_argument("--radius", metavar="LENGTH", help="inner radius R, e.g. 275.5um")
    size.add_argument("--diameter", metavar="LENGTH", help="inner diameter 2R, e.g. 551um")
    size.add_argument(
        "--gauge",
        metavar="G",
        help="needle gauge 14..34 (nominal inner diameter; the flow rate scales like R^(3+1/n): "
        "measure your needle)",
    )
    needle.add_argument("--length", metavar="LENGTH", help="needle length L, e.g. 28mm")
    cap.add_argument(
        "--density",
        metavar="DENSITY",
        help="ink density for a mass_flow_rate column, e.g. '1000 kg/m^3' or '1 g/mL' (bare number: kg/m^3)",
    )
    model = cap.add_argument_group("model")
    models = model.add_mutually_exclusive_group()
    models.add_argument(
        "--model",
        choices=MODEL_CHOICES,
        help="the model to fit (default cross: eta0, K, alpha; carreau-yasuda: eta0, K, a1, a2; eta_inf = 0; "
        "yield-stress inks: herschel-bulkley: tau_y, m, n; bingham: tau_y, eta_p; casson: tau_y, eta_c)",
    )
    models.add_argument(
        "--compare",
        action="store_true",
        help=f"fit all {len(MODEL_CHOICES)} models (those the data allow), rank them by "
        f"{CRITERION_LABEL[CRITERION]} and recommend one",
    )
    model.add_argument(
        "--residuals",
        choices=("log", "absolute"),
        default="log",
        help="log (default: relative errors, every point weighs the same) or absolute (Q_model - Q, the "
        "thesis's choice; the high-pressure points dominate)",
    )
    model.add_argument(
        "--entrance-correction",
        action="store_true",
        help="also fit a Bagley end correction e (G = -dp/(L + eR)); needs needles of two or more lengths",
    )
    output = cap.add_argument_group("output")
    output.add_argument(
        "--json", action="store_true", help="print a JSON object (SI units) instead of tables"
    )
    output.add_argument(
        "--plot",
        metavar="FILE",
        help="write a figure: Q against dp with the fit and its 95 %% band, and the fitted viscosity curve "
        "with the model-free Rabinowitsch-Mooney points (PNG, PDF, SVG by the suffix)",
    )
    output.add_argument("--force", action="store_true", help="overwrite an existing --plot file")
    cap.set_defaults(handler=_run_capillary)
    from .afm_fit import add_fit_afm_parser  # `jaxprint fit afm`
    from .rotational import add_fit_rotational_parser  # `jaxprint fit rotational`

    add_fit_rotational_parser(experiments)
    add_fit_afm_parser(experiments)


# =========================================================================================== data


@dataclasses.dataclass(frozen=True)
class CapillaryInput:
    """Capillary data ready for :func:`jaxprint.fit.capillary.fit`: ``arguments`` are its keyword
    arguments (SI arrays), ``inputs`` what the user gave (the JSON ``inputs`` object), ``description`` one
    line for people."""

    table: CapillaryTable
    arguments: dict
    inputs: dict
    description: str

    @property
    def points(self) -> int:
        return self.table.size


def _needle_value(table: CapillaryTable, key: str, entry: Entry | None, what: str, option: str):
    column = table.columns.get("diameter" if key == "radius" and "diameter" in table.columns else key)
    per_row = table.radius if key == "radius" else table.length
    if per_row is not None and entry is not None:
        raise ValueError(
            f"{table.path} gives the needle {what} per row (column {column!r}); do not also give {entry.label}"
        )
    if per_row is None and entry is None:
        raise ValueError(
            f"give the needle {what} with {option}, or add a {key} column to {table.path} (e.g. '{key} "
            f"[{'um' if key == 'radius' else 'mm'}]')"
        )
    return per_row


def load_capillary(
    path,
    *,
    radius: Entry | None = None,
    diameter: Entry | None = None,
    gauge: Entry | None = None,
    length: Entry | None = None,
    density: Entry | None = None,
) -> CapillaryInput:
    """Read a capillary CSV file and combine it with the needle and density options (raises ValueError)."""
    import numpy as np

    from ..io import read_capillary_csv
    from ..units import gauge_inner_radius, gauge_number

    table = read_capillary_csv(path)
    inputs: dict = {"data": str(table.path), "rows": table.size, "columns": dict(table.columns)}
    sizes = [entry for entry in (radius, diameter, gauge) if entry is not None]
    if len(sizes) > 1:
        raise ValueError(
            f"give one of --radius, --diameter, --gauge (got {', '.join(e.label for e in sizes)})"
        )
    size = sizes[0] if sizes else None
    per_row_radius = _needle_value(table, "radius", size, "radius", "--radius, --diameter or --gauge")
    per_row_length = _needle_value(table, "length", length, "length", "--length")
    if per_row_radius is not None:
        r = per_row_radius
    elif size is gauge:
        r = gauge_inner_radius(gauge.value, gauge.label)
        inputs["gauge"] = gauge_number(gauge.value, gauge.label)
    elif size is diameter:
        r = positive(diameter, "m") / 2.0
    else:
        r = positive(radius, "m")
    l = per_row_length if per_row_length is not None else positive(length, "m")
    r_rows = np.broadcast_to(np.asarray(r, dtype=np.float64), table.pressure_drop.shape)
    l_rows = np.broadcast_to(np.asarray(l, dtype=np.float64), table.pressure_drop.shape)
    needles = sorted({(float(a), float(b)) for a, b in zip(r_rows, l_rows, strict=True)})
    inputs["needles"] = [
        {"radius": a, "length": b, "rows": int(np.sum((r_rows == a) & (l_rows == b)))} for a, b in needles
    ]

    arguments: dict = {"pressure_drop": table.pressure_drop, "radius": r, "length": l}
    if table.mass_flow_rate is not None:
        column = table.columns["mass_flow_rate"]
        if density is None:
            raise ValueError(
                f"{table.path}: column {column!r} holds mass flow rates; give the ink density with --density "
                "(e.g. --density '1000 kg/m^3' or '1 g/mL') to convert them to volumetric flow rates"
            )
        rho = positive(density, "kg/m^3")
        arguments.update(mass_flow_rate=table.mass_flow_rate, density=rho)
        inputs["density"] = rho
        flow_text = f"mass flow rates at {rho:g} kg/m^3"
    else:
        if density is not None:
            positive(density, "kg/m^3")  # still a valid density, but unused
            print(
                f"{PROG}: note: {density.label} is not used: {table.path} gives volumetric flow rates",
                file=sys.stderr,
            )
        arguments["flow_rate"] = table.flow_rate
        inputs["density"] = None
        flow_text = "volumetric flow rates"
    if table.sigma is not None:
        arguments["sigma"] = table.sigma
    inputs["sigma"] = table.sigma is not None
    if len(needles) == 1:
        a, b = needles[0]
        needle_text = f"needle R = {a * 1e6:g} um, L = {b * 1e3:g} mm"
    else:
        needle_text = f"{len(needles)} needles"
    sigma_text = ", weighted by the sigma column" if table.sigma is not None else ""
    description = f"{table.size} points from {table.path.name} ({flow_text}{sigma_text}); {needle_text}"
    return CapillaryInput(table, arguments, inputs, description)


def _check_rows(data: CapillaryInput, model: str, entrance_correction: bool) -> None:
    from ..fit import capillary

    n_par = len(capillary.MODELS[model]) + (1 if entrance_correction else 0)
    if data.points <= n_par:
        names = [p.name for p in capillary.MODELS[model]] + (["bagley_e"] if entrance_correction else [])
        raise ValueError(
            f"{data.table.path}: too few data rows ({data.points}) for model {model}: it has {n_par} parameters "
            f"({', '.join(names)}), so at least {n_par + 1} rows (pressures) are needed"
        )


def run_fit(data: CapillaryInput, model: str = "cross", residuals: str = "log", entrance_correction=False):
    """:func:`jaxprint.fit.capillary.fit` on loaded data (checks the number of rows first)."""
    from ..fit import capillary

    _check_rows(data, model, entrance_correction)
    return capillary.fit(
        **data.arguments, model=model, residuals=residuals, entrance_correction=entrance_correction
    )


def run_compare(data: CapillaryInput, residuals: str = "log", entrance_correction=False):
    """:func:`jaxprint.fit.capillary.compare` of all models on loaded data: (fits best first, text)."""
    from ..fit import capillary

    _check_rows(data, "newtonian", entrance_correction)
    return capillary.compare(
        **data.arguments,
        models=MODEL_CHOICES,
        criterion=CRITERION,
        residuals=residuals,
        entrance_correction=entrance_correction,
    )


# =========================================================================================== output


def fit_dict(fit) -> dict:
    """The JSON object of one fit (SI units; ``null`` for infinite or undefined numbers)."""
    import numpy as np

    rates = fit.wall_shear_rate
    return fit_statistics(fit, {"wall_shear_rate_range": [finite(np.min(rates)), finite(np.max(rates))]})


def fit_table(fit, description: str = "") -> str:
    """The parameter table of one fit, its goodness of fit and warnings, for people."""
    import numpy as np

    lines = [description, ""] if description else []
    lines.append(f"{fit.model} model, {fit.residuals_kind} residuals")
    lines += parameter_table(fit)
    lines += ["", *goodness_of_fit(fit, "Q")]
    lines.append(
        f"wall shear rates of the data under the fitted ink: {np.min(fit.wall_shear_rate):.4g} ... "
        f"{np.max(fit.wall_shear_rate):.4g} 1/s"
    )
    lines += [f"warning: {w}" for w in fit.warnings] or ["no identifiability warnings"]
    return "\n".join(lines)


def compare_table(fits, text: str, description: str = "") -> str:
    """The ranking of ``compare``'s fits and its recommendation, then the recommended model's table."""
    lines = [description, ""] if description else []
    lines += ranking_table(fits, text)
    lines += ["", "recommended model:", fit_table(recommended(fits, text))]
    return "\n".join(lines)


# =========================================================================================== figure


def _needles(fit):
    radius, length = fit.data["radius"], fit.data["length"]
    return sorted({(float(a), float(b)) for a, b in zip(radius, length, strict=True)})


def _plain_log_ticks(axis) -> None:
    """Ticks 1, 2, 5 × 10^k labelled as plain numbers (a pressure axis spans only about one decade)."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    axis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
    axis.set_major_formatter(FuncFormatter(lambda value, _: f"{value:g}"))
    axis.set_minor_formatter(NullFormatter())


def write_fit_plot(path, fits, title: str = "", overwrite: bool = False, reference=None) -> Path:
    """Write the fit figure (format by suffix): left, Q against Δp (log–log) with the data, the fitted curve
    and its 95 % confidence band (``CapillaryFit.predict``), one colour per needle; right, the fitted
    viscosity curve against the shear rate with the model-free Rabinowitsch–Mooney points
    (``capillary.rabinowitsch``). ``fits``: one fit, or several (the first gets the band, the others are
    drawn dashed). ``reference``: an optional (label, ink) drawn dotted in the viscosity panel.

    Raises:
        FileExistsError: if ``path`` exists and ``overwrite`` is False.
        ValueError: for a suffix that is not an image format.
    """
    import numpy as np

    from ..fit import capillary
    from ..io import agg_figure, check_can_write, check_plot_suffix

    fits = list(fits) if isinstance(fits, list | tuple) else [fits]
    path = check_can_write(path, overwrite)
    check_plot_suffix(path)
    main = fits[0]
    figure = agg_figure(figsize=(11.0, 5.4), layout="constrained")
    grid_spec = figure.add_gridspec(2, 2, height_ratios=(3.0, 1.2))
    left = figure.add_subplot(grid_spec[0, 0])
    strip = figure.add_subplot(grid_spec[1, 0], sharex=left)  # data / fit − 1: makes the band visible
    right = figure.add_subplot(grid_spec[:, 1])
    dp, q = main.data["pressure_drop"], main.data["flow_rate"]
    to_ul_min = 1e9 * 60.0
    needles = _needles(main)
    e = main.params.get("bagley_e", 0.0)
    for j, (a, l) in enumerate(needles):
        color = f"C{j}"
        mask = (main.data["radius"] == a) & (main.data["length"] == l)
        label = f"R = {a * 1e6:g} µm, L = {l * 1e3:g} mm"
        left.plot(dp[mask] / 1e3, q[mask] * to_ul_min, "o", color=color, label=f"data, {label}")
        grid = np.geomspace(dp[mask].min() / 1.15, dp[mask].max() * 1.15, 60)
        # one call for the curve and the data points (each new array shape compiles the solver again)
        value, lo, hi = main.predict(np.concatenate([grid, dp[mask]]), radius=a, length=l, band=0.95)
        value, at_data, lo, hi = value[: grid.size], value[grid.size :], lo[: grid.size], hi[: grid.size]
        left.plot(grid / 1e3, value * to_ul_min, "-", color=color, label=f"{main.model} fit")
        left.fill_between(grid / 1e3, lo * to_ul_min, hi * to_ul_min, color=color, alpha=0.25, lw=0)
        strip.plot(dp[mask] / 1e3, 100 * (q[mask] / at_data - 1), "o", color=color)
        strip.fill_between(
            grid / 1e3, 100 * (lo / value - 1), 100 * (hi / value - 1), color=color, alpha=0.25, lw=0
        )
        for k, other in enumerate(fits[1:], start=1):
            value = other.predict(grid, radius=a, length=l, band=None)[0]
            left.plot(
                grid / 1e3, value * to_ul_min, "--", color=f"C{len(needles) + k}", lw=1, label=other.model
            )
    left.fill_between(
        [], [], [], color="C0", alpha=0.25, lw=0, label=f"95 % confidence band of the {main.model} fit"
    )
    left.set_xscale("log")
    left.set_yscale("log")
    left.set_ylabel("flow rate Q [µL/min]")
    left.grid(True, which="both", alpha=0.3)
    left.legend(fontsize="small")
    left.tick_params(labelbottom=False)
    strip.axhline(0.0, color="0.4", lw=0.8)
    _plain_log_ticks(strip.xaxis)
    strip.set_xlabel("pressure drop Δp [kPa]")
    strip.set_ylabel(f"data / {main.model} − 1 [%]")
    strip.grid(True, which="both", alpha=0.3)

    rates = main.wall_shear_rate
    grid = np.geomspace(rates.min() / 5.0, rates.max() * 3.0, 200)
    right.plot(grid, np.asarray(main.ink.viscosity(grid)), "-", color="C0", label=f"{main.model} fit")
    for k, other in enumerate(fits[1:], start=1):
        right.plot(grid, np.asarray(other.ink.viscosity(grid)), "--", color=f"C{len(needles) + k}", lw=1)
    if reference is not None:
        label, ink = reference
        right.plot(grid, np.asarray(ink.viscosity(grid)), ":", color="k", label=label)
    note = ""
    try:
        points = capillary.rabinowitsch(
            dp, q, radius=main.data["radius"], length=main.data["length"] + e * main.data["radius"]
        )
    except ValueError as error:  # fewer than 3 pressures on a needle, repeated pressures
        note = f"no Rabinowitsch points: {error}"
    else:
        right.plot(
            points["wall_shear_rate"],
            points["viscosity"],
            "s",
            mfc="none",
            color="k",
            label="Rabinowitsch–Mooney (model-free)",
        )
    right.axvspan(rates.min(), rates.max(), color="0.9", zorder=0, label="wall shear rates of the data")
    right.set_xscale("log")
    right.set_yscale("log")
    right.set_xlabel("shear rate γ̇ [1/s]")
    right.set_ylabel("viscosity η [Pa s]")
    right.grid(True, which="both", alpha=0.3)
    right.legend(fontsize="small")
    if note:
        right.set_title(textwrap.shorten(note, 80), fontsize="small")
    if title:
        figure.suptitle("\n".join(textwrap.wrap(title, 120)), fontsize="medium")
    figure.savefig(path, dpi=120)
    return path


# =========================================================================================== command


def _entry(args, name: str) -> Entry | None:
    value = getattr(args, name)
    return None if value is None else Entry(value, "--" + name.replace("_", "-"))


def _run_capillary(args: argparse.Namespace) -> int:
    from ..io import check_plot_suffix
    from .common import check_outputs

    check_outputs({"--plot": args.plot}, args.force, inputs={"DATA.csv": args.data})  # before computing
    if args.plot is not None:
        check_plot_suffix(args.plot, "--plot")
    data = load_capillary(
        args.data,
        **{name: _entry(args, name) for name in ("radius", "diameter", "gauge", "length", "density")},
    )
    options = {"residuals": args.residuals, "entrance_correction": args.entrance_correction}
    inputs = {**data.inputs, **options}
    with warnings.catch_warnings():  # the solver's extrapolation warnings do not apply to model inks
        warnings.simplefilter("ignore", UserWarning)
        if args.compare:
            fits, text = run_compare(data, **options)
            best = recommended(fits, text)
            inputs["models"] = list(MODEL_CHOICES)
            output = {
                "criterion": CRITERION,
                "recommended": best.model,
                "recommendation": text,
                "fits": [fit_dict(f) for f in fits],
                "inputs": inputs,
            }
            shown = compare_table(fits, text, data.description)
            plotted = [best, *[f for f in fits if f is not best]]
        else:
            model = args.model or "cross"
            fit = run_fit(data, model, **options)
            inputs["model"] = model
            output = {**fit_dict(fit), "inputs": inputs}
            shown = fit_table(fit, data.description)
            plotted = [fit]
        print(json.dumps(output, indent=2) if args.json else shown, flush=True)
        if args.plot is not None:
            title = (
                f"{plotted[0].model} fit ({args.residuals} residuals) to {data.table.path.name}, "
                f"{data.points} points" + (f"; {len(plotted)} models compared" if args.compare else "")
            )
            path = write_fit_plot(args.plot, plotted, title, overwrite=args.force)
            print(f"wrote {path}", file=sys.stderr)
    return 0
