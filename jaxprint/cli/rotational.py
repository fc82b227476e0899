"""``jaxprint fit rotational``: ink parameters from a flow sweep measured on a rotational rheometer.

Reads a CSV file of viscosity (or shear stress) against shear rate (:func:`jaxprint.io.read_flow_curve_csv`),
fits a rheology model with :func:`jaxprint.fit.rotational.fit` (or fits every model of the registry and ranks
them by AICc, with ``--compare``), and prints the parameters with standard errors and confidence intervals,
the identifiability warnings and the goodness of fit — as a table or as JSON (SI units) — and optionally a
figure (the viscosity curve with its confidence band and the residuals, and the stress curve). The reports are
those of ``jaxprint fit capillary`` (:mod:`jaxprint.cli.common`). Usage and the statistics: ``docs/fit.md``.

The model choices are the fit registry's (``jaxprint.fit.capillary.MODELS`` and ``MODEL_ALIASES``), looked up
when a command line is checked, so a model added there is offered here (and ranked by ``--compare``) without
a change to this module.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import textwrap
from pathlib import Path
from typing import TYPE_CHECKING

from .common import (
    CRITERION,
    CRITERION_LABEL,
    MODEL_CHOICES,
    check_outputs,
    fit_statistics,
    goodness_of_fit,
    parameter_table,
    ranking_table,
    recommended,
)

if TYPE_CHECKING:  # numpy, JAX and pint are imported where they are used: `jaxprint --help` stays light
    from ..io import FlowCurveTable

__all__ = [
    "add_fit_rotational_parser",
    "RotationalInput",
    "load_rotational",
    "model_names",
    "run_fit",
    "run_compare",
    "fit_dict",
    "fit_table",
    "compare_table",
    "write_fit_plot",
]

DEFAULT_MODEL = "cross"
RESIDUALS = ("log", "absolute")  # those of fit.rotational.fit
#: a difference in the criterion below this does not distinguish two models (as fit.capillary.compare)
INDISTINGUISHABLE = 2.0


def model_names() -> tuple[str, ...]:
    """The models of the fit registry (``jaxprint.fit.capillary.MODELS``), in its order."""
    from ..fit.capillary import MODELS

    return tuple(MODELS)


def _model_key(name: str) -> str:
    from ..fit.capillary import MODEL_ALIASES

    key = str(name).strip().lower()
    return MODEL_ALIASES.get(key, key)


class _ModelChoices:
    """``choices`` of ``--model``: a given value is checked against the registry's names (and aliases); the
    listed choices (help texts, error messages) are the constant ``cli.common.MODEL_CHOICES``, so that --help
    does not import JAX."""

    def __contains__(self, value) -> bool:
        return _model_key(value) in model_names()

    def __iter__(self):  # argparse iterates the choices for every help text: the constant list, no JAX
        return iter(MODEL_CHOICES)


# =========================================================================================== the parser


def add_fit_rotational_parser(experiments) -> None:
    """Register ``jaxprint fit rotational`` on the ``jaxprint fit`` experiments action."""
    p = experiments.add_parser(
        "rotational",
        allow_abbrev=False,
        help="ink model from a viscosity (or stress) sweep on a rotational rheometer",
        description="Fit an ink model to a flow sweep measured on a rotational rheometer (cone-plate, "
        "plate-plate): viscosity or shear stress against shear rate, by Levenberg-Marquardt; print the "
        "parameters with standard errors and confidence intervals, identifiability warnings and goodness of "
        "fit. The CSV file needs a header row with units in brackets, e.g. 'shear rate [1/s], viscosity "
        "[mPa s]' or 'shear rate [1/s]; shear stress [Pa]' (then eta = stress / shear rate), optionally a "
        "'sigma' column (standard deviation of each value); cells separated by commas, semicolons or tabs "
        "(decimal commas with semicolons or tabs). Example: jaxprint fit rotational "
        "examples/rotational_synthetic.csv --compare",
    )
    p.add_argument("data", metavar="DATA.csv", help="the measurements (see above; '#' lines are comments)")
    model = p.add_argument_group("model")
    models = model.add_mutually_exclusive_group()
    models.add_argument(
        "--model",
        metavar="MODEL",
        choices=_ModelChoices(),
        help=f"the model to fit (default {DEFAULT_MODEL}): {', '.join(MODEL_CHOICES)} (Cross: eta0, K, alpha; "
        "Carreau-Yasuda: eta0, K, a1, a2; eta_inf = 0)",
    )
    models.add_argument(
        "--compare",
        action="store_true",
        help=f"fit every model, rank them by {CRITERION_LABEL[CRITERION]} and recommend one",
    )
    model.add_argument(
        "--residuals",
        choices=RESIDUALS,
        default="log",
        help="log (default: relative errors, every point weighs the same) or absolute (eta_model - eta; the "
        "high-viscosity, low-shear points dominate)",
    )
    output = p.add_argument_group("output")
    output.add_argument(
        "--json", action="store_true", help="print a JSON object (SI units) instead of tables"
    )
    output.add_argument(
        "--plot",
        metavar="FILE",
        help="write a figure: the viscosity data with the fitted curve and its 95 %% band, the residuals, and "
        "the stress curve (log-log; PNG, PDF, SVG by the suffix)",
    )
    output.add_argument("--force", action="store_true", help="overwrite an existing --plot file")
    p.set_defaults(handler=_run_rotational)


# =========================================================================================== data


@dataclasses.dataclass(frozen=True)
class RotationalInput:
    """A flow curve ready for :func:`jaxprint.fit.rotational.fit`: ``arguments`` are its keyword arguments
    (SI arrays), ``inputs`` what the user gave (the JSON ``inputs`` object), ``description`` one line for
    people."""

    table: FlowCurveTable
    arguments: dict
    inputs: dict
    description: str

    @property
    def points(self) -> int:
        return self.table.size

    @property
    def distinct_shear_rates(self) -> int:
        import numpy as np

        return int(np.unique(self.table.shear_rate).size)


def load_rotational(path) -> RotationalInput:
    """Read a flow-curve CSV file (:func:`jaxprint.io.read_flow_curve_csv`; raises ValueError)."""
    from ..io import read_flow_curve_csv

    table = read_flow_curve_csv(path)
    arguments: dict = {"shear_rate": table.shear_rate, "viscosity": table.viscosity}
    if table.sigma is not None:
        arguments["sigma"] = table.sigma
    inputs = {
        "data": str(table.path),
        "rows": table.size,
        "columns": dict(table.columns),
        "given": table.given,
        "sigma": table.sigma is not None,
    }
    given = "viscosities" if table.given == "viscosity" else "shear stresses, eta = stress / shear rate"
    sigma_text = ", weighted by the sigma column" if table.sigma is not None else ""
    description = (
        f"{table.size} points from {table.path.name} ({given}{sigma_text}); shear rates "
        f"{table.shear_rate.min():.4g} ... {table.shear_rate.max():.4g} 1/s"
    )
    return RotationalInput(table, arguments, inputs, description)


def _parameters(model: str) -> tuple[str, ...]:
    from ..fit.capillary import MODELS

    return tuple(p.name for p in MODELS[model])


def _check_rows(data: RotationalInput, model: str) -> None:
    names = _parameters(model)
    if data.points <= len(names):
        raise ValueError(
            f"{data.table.path}: too few data rows ({data.points}) for model {model}: it has {len(names)} "
            f"parameters ({', '.join(names)}), so at least {len(names) + 1} rows are needed"
        )
    if data.distinct_shear_rates < len(names):
        raise ValueError(
            f"{data.table.path}: the {data.points} rows hold only {data.distinct_shear_rates} different shear "
            f"rate(s) (column {data.table.columns['shear_rate']!r}), fewer than the {len(names)} parameters of "
            f"model {model}: repeated shear rates cannot determine the shape of the flow curve"
        )


def run_fit(data: RotationalInput, model: str = DEFAULT_MODEL, residuals: str = "log"):
    """:func:`jaxprint.fit.rotational.fit` on loaded data (checks the number of rows first)."""
    from ..fit import rotational

    model = _model_key(model)
    _check_rows(data, model)
    return rotational.fit(**data.arguments, model=model, residuals=residuals)


def run_compare(data: RotationalInput, residuals: str = "log", models=None):
    """Fit every model of the registry (or ``models``) and rank them by :data:`CRITERION`: (fits best first,
    the recommendation). A difference below 2 is called indistinguishable, and then the simpler model is
    recommended (the rule of :func:`jaxprint.fit.capillary.compare`); models with more parameters than the
    data can determine are skipped."""
    from ..fit import rotational

    names = model_names() if models is None else tuple(_model_key(m) for m in models)
    fits, skipped = [], []
    for model in names:
        k = len(_parameters(model))
        if k >= data.points or k > data.distinct_shear_rates:
            skipped.append(model)
            continue
        fits.append(rotational.fit(**data.arguments, model=model, residuals=residuals))
    if not fits:
        raise ValueError(
            f"{data.table.path}: too few data rows ({data.points}) or shear rates "
            f"({data.distinct_shear_rates}) for any of the models {', '.join(names)}"
        )
    score = {f.model: getattr(f.result, CRITERION) for f in fits}
    fits.sort(key=lambda f: score[f.model])
    best = fits[0]
    close = [f for f in fits[1:] if score[f.model] - score[best.model] < INDISTINGUISHABLE]
    simpler = [f for f in close if len(f.params) < len(best.params)]
    choice = min(simpler, key=lambda f: len(f.params)) if simpler else best
    label = CRITERION_LABEL[CRITERION]
    text = f"{choice.model} is recommended ({label} {score[choice.model]:.2f}"
    if choice is not best:
        text += (
            f"; {best.model} scores {score[best.model]:.2f} but is not distinguishable (d{label} < "
            f"{INDISTINGUISHABLE:g}) and has more parameters"
        )
    text += ")."
    if choice.warnings:
        text += " Note: " + "; ".join(choice.warnings) + "."
    if skipped:
        text += f" Skipped (too few points or shear rates): {', '.join(skipped)}."
    return fits, text


# =========================================================================================== output


def fit_dict(fit) -> dict:
    """The JSON object of one fit (SI units; ``null`` for infinite or undefined numbers)."""
    import numpy as np

    rates = fit.data["shear_rate"]
    return fit_statistics(fit, {"shear_rate_range": [float(np.min(rates)), float(np.max(rates))]})


def fit_table(fit, description: str = "") -> str:
    """The parameter table of one fit, its goodness of fit and warnings, for people."""
    import numpy as np

    rates = fit.data["shear_rate"]
    lines = [description, ""] if description else []
    lines.append(f"{fit.model} model, {fit.residuals_kind} residuals")
    lines += parameter_table(fit)
    lines += ["", *goodness_of_fit(fit, "eta")]
    lines.append(f"shear rates of the data: {np.min(rates):.4g} ... {np.max(rates):.4g} 1/s")
    lines += [f"warning: {w}" for w in fit.warnings] or ["no identifiability warnings"]
    return "\n".join(lines)


def compare_table(fits, text: str, description: str = "") -> str:
    """The ranking of :func:`run_compare`'s fits and its recommendation, then the recommended model's table."""
    lines = [description, ""] if description else []
    lines += ranking_table(fits, text)
    lines += ["", "recommended model:", fit_table(recommended(fits, text))]
    return "\n".join(lines)


# =========================================================================================== figure


def write_fit_plot(path, fits, title: str = "", overwrite: bool = False) -> Path:
    """Write the fit figure (format by suffix): left, the viscosity data against the shear rate (log–log; error
    bars with a sigma column) with the fitted curve and its 95 % confidence band (``RotationalFit.predict``),
    and below it the residuals data/fit − 1; right, the shear stress η γ̇ of the data and the fit. ``fits``:
    one fit, or several (the first gets the band, the others are drawn dashed).

    Raises:
        FileExistsError: if ``path`` exists and ``overwrite`` is False.
        ValueError: for a suffix that is not an image format.
    """
    import numpy as np

    from ..io import agg_figure, check_can_write, check_plot_suffix

    fits = list(fits) if isinstance(fits, list | tuple) else [fits]
    path = check_can_write(path, overwrite)
    check_plot_suffix(path)
    main = fits[0]
    rate, eta = main.data["shear_rate"], main.data["viscosity"]
    sigma = main.data.get("sigma")
    grid = np.geomspace(rate.min() / 2.0, rate.max() * 2.0, 200)
    # one call for the curve and the data points
    value, lo, hi = main.predict(np.concatenate([grid, rate]), band=0.95)
    curve, at_data, lo, hi = value[: grid.size], value[grid.size :], lo[: grid.size], hi[: grid.size]

    figure = agg_figure(figsize=(11.0, 5.4), layout="constrained")
    grid_spec = figure.add_gridspec(2, 2, height_ratios=(3.0, 1.2))
    left = figure.add_subplot(grid_spec[0, 0])
    strip = figure.add_subplot(grid_spec[1, 0], sharex=left)  # data / fit − 1: makes the band visible
    right = figure.add_subplot(grid_spec[:, 1])
    if sigma is None:
        left.plot(rate, eta, "o", color="C0", label="data")
    else:
        left.errorbar(rate, eta, yerr=sigma, fmt="o", color="C0", capsize=2, label="data ± sigma")
    left.plot(grid, curve, "-", color="C1", label=f"{main.model} fit")
    left.fill_between(
        grid, lo, hi, color="C1", alpha=0.25, lw=0, label=f"95 % confidence band of the {main.model} fit"
    )
    right.plot(rate, eta * rate, "o", color="C0", label="data")
    right.plot(grid, curve * grid, "-", color="C1", label=f"{main.model} fit")
    right.fill_between(grid, lo * grid, hi * grid, color="C1", alpha=0.25, lw=0)
    for k, other in enumerate(fits[1:], start=2):
        other_curve = other.predict(grid, band=None)[0]
        left.plot(grid, other_curve, "--", color=f"C{k}", lw=1, label=other.model)
        right.plot(grid, other_curve * grid, "--", color=f"C{k}", lw=1, label=other.model)
    strip.plot(rate, 100 * (eta / at_data - 1), "o", color="C0")
    strip.fill_between(grid, 100 * (lo / curve - 1), 100 * (hi / curve - 1), color="C1", alpha=0.25, lw=0)
    strip.axhline(0.0, color="0.4", lw=0.8)
    for axis in (left, right):
        axis.set_xscale("log")
        axis.set_yscale("log")
        axis.grid(True, which="both", alpha=0.3)
        axis.legend(fontsize="small")
    left.set_ylabel("viscosity η [Pa s]")
    left.tick_params(labelbottom=False)
    strip.set_xlabel("shear rate γ̇ [1/s]")
    strip.set_ylabel("data / fit − 1 [%]")
    strip.grid(True, which="both", alpha=0.3)
    right.set_xlabel("shear rate γ̇ [1/s]")
    right.set_ylabel("shear stress η γ̇ [Pa]")
    if title:
        figure.suptitle("\n".join(textwrap.wrap(title, 120)), fontsize="medium")
    figure.savefig(path, dpi=120)
    return path


# =========================================================================================== command


def _run_rotational(args: argparse.Namespace) -> int:
    from ..io import check_plot_suffix

    check_outputs({"--plot": args.plot}, args.force, inputs={"DATA.csv": args.data})  # before computing
    if args.plot is not None:
        check_plot_suffix(args.plot, "--plot")
    data = load_rotational(args.data)
    inputs = {**data.inputs, "residuals": args.residuals}
    if args.compare:
        fits, text = run_compare(data, args.residuals)
        best = recommended(fits, text)
        inputs["models"] = list(model_names())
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
        model = _model_key(args.model or DEFAULT_MODEL)
        fit = run_fit(data, model, args.residuals)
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
