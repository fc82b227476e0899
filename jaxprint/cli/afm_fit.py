"""``jaxprint fit afm``: Young's modulus from AFM force curves, from the lab's instrument files or CSV.

Two families of models (``--model``):

* half-space indentation of the sample by the tip (``paraboloid``, ``sneddon-sphere``, ``cone``, ``pyramid3``,
  ``pyramid4``; :mod:`jaxprint.fit.afm` ``fit_indentation_curve``): E, the contact point and the baseline
  fitted jointly; tissue, gels, and cells much larger than the indentation;
* the project's large-deformation cell models (``compression`` between plates, ``indentation`` by a
  colloidal probe; ``fit.afm.fit`` / ``fit_indentation``): E and the Mooney–Rivlin ratio w of a finite
  hyperelastic cell of radius ``--radius``, with the contact point as a fitted offset.

Instrument files are read by :func:`jaxprint.forcecurves.read` (afmformats) and preprocessed by the pipeline
of :mod:`jaxprint.forcecurves` (approach segment, baseline, contact-point estimate: the start of the fit).
A file with several curves (a force map) is fitted in one vectorised call; ``--csv`` then writes one row per
curve and ``--plot`` a map of E. The cell models also read the project's compression CSV (deformation or gap
and force columns).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from .afm import quantity as _quantity
from .common import check_outputs

HALFSPACE = {
    "paraboloid": "paraboloid",
    "sneddon-sphere": "sneddon_sphere",
    "cone": "cone",
    "pyramid3": "pyramid3",
    "pyramid4": "pyramid4",
}
CELL_MODELS = ("compression", "indentation")
#: nanite's library default weight_cp: the residuals within 1 µm of the contact point count less, so that the
#: contact region (adhesion, surface brush, roughness) does not set E; on the real test curves E changes by
#: 3-5 % (JPK, Igor) to 19 % (a noisy AFM Workshop curve) against plain least squares (docs/afm.md)
DEFAULT_WEIGHT_CONTACT_POINT = "1um"
MODELS = (*HALFSPACE, *CELL_MODELS)
ROUND_TIPS = ("paraboloid", "sneddon-sphere")
#: the default Poisson ratio: 0.5 (incompressible) for the half-space models, as AFM tools assume; the cell
#: models are compressible meshes with a master-curve table over ν = 0.3 … 0.49, default 0.48 (pub2)
DEFAULT_NU = {"halfspace": 0.5, "cell": 0.48}
CSV_COLUMNS = (
    "curve",
    "position_x [m]",
    "position_y [m]",
    "grid_index_x",
    "grid_index_y",
    "E [Pa]",
    "E_stderr [Pa]",
    "contact_point [m]",
    "contact_point_stderr [m]",
    "baseline [N]",
    "r_squared",
    "modulus_trend",
    "n_points",
    "trustworthy",
    "reason",
)


# =========================================================================================== parser


def add_fit_afm_parser(experiments) -> None:
    """Register ``jaxprint fit afm`` on the ``jaxprint fit`` experiments action."""
    p = experiments.add_parser(
        "afm",
        allow_abbrev=False,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        help="Young's modulus from AFM force curves (JPK, AFM Workshop, Igor, ... files or CSV)",
        description="Fit Young's modulus to AFM force curves: half-space models of the tip indenting the "
        "sample (E, contact point and baseline jointly), or the large-deformation cell models (E and the "
        "Mooney-Rivlin ratio w of a cell of radius --radius).\n\nexamples:\n"
        "  jaxprint fit afm cell.jpk-force --model sneddon-sphere --tip-radius 10um --json\n"
        "  jaxprint fit afm map.jpk-force-map --model paraboloid --tip-radius 5um --csv E.csv --plot E.png\n"
        "  jaxprint fit afm gel.ibw --model pyramid4 --half-angle 17.5 --max-indentation 500nm\n"
        "  jaxprint fit afm curve.csv --model compression --radius 8.6um",
    )
    p.add_argument("data", metavar="FILE", help="an instrument file (read with afmformats) or a CSV table")
    model = p.add_argument_group("model")
    model.add_argument(
        "--model",
        choices=MODELS,
        help="default: compression (or indentation with --probe-radius) when --radius is given, else "
        "paraboloid with --tip-radius, pyramid4 with --half-angle",
    )
    model.add_argument(
        "--tip-radius", metavar="LENGTH", help="tip radius of paraboloid/sneddon-sphere, e.g. 5um"
    )
    model.add_argument(
        "--half-angle", metavar="DEG", type=float, help="half-opening angle of cone/pyramid tips [degrees]"
    )
    model.add_argument(
        "--nu",
        type=float,
        help=f"Poisson ratio (default {DEFAULT_NU['halfspace']} for the half-space models, "
        f"{DEFAULT_NU['cell']} for the cell models, which take 0.3-0.49)",
    )
    model.add_argument("--radius", metavar="LENGTH", help="cell radius R (the cell models only), e.g. 8.6um")
    model.add_argument(
        "--probe-radius", metavar="LENGTH", help="colloidal probe radius (the indentation cell model)"
    )
    reading = p.add_argument_group("reading and preprocessing")
    reading.add_argument(
        "--spring-constant", metavar="N/m", help="cantilever spring constant, if the file has none"
    )
    reading.add_argument("--sensitivity", metavar="m/V", help="deflection sensitivity, if the file has none")
    reading.add_argument(
        "--curves", metavar="LIST", help="fit only these curves of a map (0-based: '0,3,5-9'; default all)"
    )
    reading.add_argument(
        "--contact-method",
        choices=("deviation", "variance_ratio", "baseline_fit"),
        default="deviation",
        help="contact-point estimate that starts the fit (default deviation)",
    )
    reading.add_argument(
        "--fixed-contact-point",
        action="store_true",
        help="keep the estimated contact point instead of fitting it (the default fits it jointly)",
    )
    reading.add_argument(
        "--weight-contact-point",
        metavar="LENGTH",
        default=DEFAULT_WEIGHT_CONTACT_POINT,
        help="half-space models: weight residuals by min(|z - z_c|/LENGTH, 1) near the contact point, as "
        f"nanite does (default {DEFAULT_WEIGHT_CONTACT_POINT}, nanite's; 0: plain least squares)",
    )
    reading.add_argument("--tilt", action="store_true", help="remove a tilted (linear) baseline")
    reading.add_argument("--smooth", type=int, metavar="N", help="Savitzky-Golay smoothing over N points")
    reading.add_argument(
        "--max-indentation", metavar="LENGTH", help="fit only up to this indentation from the contact point"
    )
    reading.add_argument("--max-force", metavar="FORCE", help="fit only up to this force, e.g. 2nN")
    cell = p.add_argument_group("cell models")
    cell.add_argument("--w", type=float, help="fix w instead of fitting it")
    cell.add_argument("--fit-nu", action="store_true", help="fit nu too (compression)")
    cell.add_argument(
        "--residuals", choices=("absolute", "relative"), default="absolute", help="default absolute"
    )
    cell.add_argument(
        "--max-deformation", type=float, metavar="DELTA", help="fit only up to this deformation"
    )
    cell.add_argument(
        "--hertz-max-deformation", type=float, metavar="DELTA", help="two-plate Hertz fit range (default all)"
    )
    cell.add_argument("--master-curves", metavar="FILE", help="master-curve table (default: the shipped one)")
    cell.add_argument(
        "--fit-offset",
        action="store_true",
        help="compression CSV: fit a contact offset (always on for instrument files)",
    )
    out = p.add_argument_group("output")
    out.add_argument(
        "--json", action="store_true", help="print a JSON object (SI units) with a 'curves' list"
    )
    out.add_argument(
        "--plot",
        metavar="FILE",
        help="one curve: data, fit, residuals and E(indentation); a map: E over the map (PNG, PDF, SVG)",
    )
    out.add_argument("--csv", metavar="FILE", help="one row per curve: position, E, contact point, quality")
    out.add_argument("--force", action="store_true", help="overwrite existing output files")
    p.set_defaults(handler=run)


# =========================================================================================== options


def _choose_model(args) -> str:
    if args.model is not None:
        return args.model
    if args.radius is not None:
        return "indentation" if args.probe_radius is not None else "compression"
    if args.tip_radius is not None:
        return "paraboloid"
    if args.half_angle is not None:
        return "pyramid4"
    raise ValueError(
        "give --model with its geometry: --tip-radius for paraboloid/sneddon-sphere, --half-angle for "
        "cone/pyramid3/pyramid4, or --radius for the cell models (compression, indentation)"
    )


def _curve_indices(text: str | None, n: int) -> list[int]:
    if text is None:
        return list(range(n))
    picked: list[int] = []
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part:
                lo, hi = (int(v) for v in part.split("-", 1))
                picked.extend(range(lo, hi + 1))
            else:
                picked.append(int(part))
        except ValueError:
            raise ValueError(f"--curves: {text!r} is not a list like '0,3,5-9'") from None
    bad = [i for i in picked if not 0 <= i < n]
    if bad:
        raise ValueError(f"--curves: curve {bad[0]} does not exist; the file has curves 0-{n - 1}")
    return sorted(set(picked))


class _Job:
    """The validated options (SI units)."""

    def __init__(self, args):
        self.model = _choose_model(args)
        family = "cell" if self.model in CELL_MODELS else "halfspace"
        self.family = family
        self.nu = DEFAULT_NU[family] if args.nu is None else float(args.nu)
        self.tip_radius = _quantity(args, "tip_radius", "m")
        self.probe_radius = _quantity(args, "probe_radius", "m")
        self.radius = _quantity(args, "radius", "m")
        self.half_angle = None
        if args.half_angle is not None:
            if not 0 < args.half_angle < 90:
                raise ValueError(
                    f"--half-angle: {args.half_angle:g} degrees is outside the valid range (0, 90)"
                )
            self.half_angle = math.radians(args.half_angle)
        self.spring_constant = _quantity(args, "spring_constant", "N/m")
        self.sensitivity = _quantity(args, "sensitivity", "m/V")
        self.max_indentation = _quantity(args, "max_indentation", "m")
        self.max_force = _quantity(args, "max_force", "N")
        self.weight_contact_point = _quantity(args, "weight_contact_point", "m", positive=False)
        if self.weight_contact_point < 0:
            raise ValueError(
                f"--weight-contact-point: {args.weight_contact_point!r} is negative; valid: a length >= 0 (0: off)"
            )
        if family == "halfspace":
            if self.model in ROUND_TIPS and self.tip_radius is None:
                raise ValueError(f"--model {self.model} needs --tip-radius (e.g. 5um)")
            if self.model not in ROUND_TIPS and self.half_angle is None:
                raise ValueError(f"--model {self.model} needs --half-angle in degrees (e.g. 17.5)")
            if self.radius is not None:
                raise ValueError(
                    f"--radius is the cell radius of the cell models; --model {self.model} "
                    "indents a half-space (give --tip-radius or --half-angle)"
                )
        else:
            if self.radius is None:
                raise ValueError(f"--model {self.model} needs the cell radius --radius (e.g. 8.6um)")
            if self.model == "indentation":
                self.probe_radius = self.probe_radius or self.tip_radius
                if self.probe_radius is None:
                    raise ValueError("--model indentation needs the colloidal probe radius --probe-radius")
            if not 0.3 <= self.nu <= 0.49:
                raise ValueError(
                    f"--nu: {self.nu:g} is outside the cell models' range [0.3, 0.49]: the meshed cell is "
                    "compressible, its master curves span nu = 0.3 ... 0.49, and closer to 0.5 linear "
                    "tetrahedra lock (too stiff; docs/afm.md); use e.g. --nu 0.49, or a half-space model "
                    "(paraboloid, sneddon-sphere, ...) at nu = 0.5"
                )

    def geometry(self) -> dict:
        if self.model in ROUND_TIPS:
            return {"tip_radius": self.tip_radius}
        return {"half_angle": self.half_angle}


# =========================================================================================== reading


def _read(path: Path, job: _Job):
    """(curves, cell_data): instrument/force curves, or the project's compression CSV for the cell models."""
    from .. import forcecurves

    cell_csv = job.family == "cell" and path.suffix.lower() == ".csv"
    if cell_csv and _is_compression_csv(path):
        from .afm import read_curve_csv

        return None, read_curve_csv(path, job.radius, job.probe_radius)
    try:
        return forcecurves.read(path, spring_constant=job.spring_constant, sensitivity=job.sensitivity), None
    except ValueError:
        if not cell_csv or not path.is_file():
            raise
        from .afm import read_curve_csv  # neither kind of CSV: the compression reader says what is missing

        return None, read_curve_csv(path, job.radius, job.probe_radius)


def _is_compression_csv(path: Path) -> bool:
    try:
        header = path.read_text(encoding="utf-8", errors="replace").splitlines()[:30]
    except OSError:
        return False
    text = " ".join(line for line in header if not line.lstrip().startswith("#")).lower()
    return "force" in text and any(k in text for k in ("deformation", "gap", "indentation"))


def _preprocess(curve, job: _Job, args):
    from .. import forcecurves as fc

    steps = [fc.approach_only()]
    if args.smooth:
        steps.append(fc.smooth(args.smooth))
    steps += [fc.baseline(tilt=args.tilt), fc.contact_point(args.contact_method)]
    return fc.preprocess(curve, steps)


# =========================================================================================== fitting


def _position(curve) -> dict:
    md = curve.metadata
    return {k: md.get(k) for k in ("position_x", "position_y", "grid_index_x", "grid_index_y")}


def _finite(value):
    value = float(value)
    return value if math.isfinite(value) else None


def _halfspace_fits(curves, job: _Job, args) -> list[dict]:
    from ..fit import afm as fit_afm

    prepared = [_preprocess(c, job, args) for c in curves]
    options = {
        "model": HALFSPACE[job.model],
        "nu": job.nu,
        **job.geometry(),
        "fit_contact_point": not args.fixed_contact_point,
        "max_indentation": job.max_indentation,
        "max_force": job.max_force,
        "weight_contact_point": job.weight_contact_point or None,
    }
    rows = []
    if len(prepared) == 1:
        pre = prepared[0]
        fit = fit_afm.fit_indentation_curve(
            pre.curve.tip_position, pre.curve.force, contact_point=pre.contact_point, **options
        )
        rows.append(_halfspace_row(0, curves[0], pre, fit))
        return rows
    maps = fit_afm.fit_indentation_map(
        [p.curve.tip_position for p in prepared],
        [p.curve.force for p in prepared],
        contact_point=[p.contact_point for p in prepared],
        **options,
    )
    for i, (curve, pre) in enumerate(zip(curves, prepared, strict=True)):
        rows.append(_map_row(i, curve, pre, maps))
    return rows


def _map_row(i, curve, pre, maps) -> dict:
    return {
        "curve": int(curve.metadata.get("index", i)),
        "model": maps.model,
        "E": _finite(maps.E[i]),
        "E_stderr": _finite(maps.E_stderr[i]),
        "contact_point": _finite(maps.contact_point[i]),
        "contact_point_stderr": _finite(maps.contact_point_stderr[i]),
        "contact_point_estimate": _finite(pre.contact_point),
        "baseline": _finite(maps.baseline[i]),
        "nu": maps.nu,
        "geometry": dict(maps.geometry),
        "converged": bool(maps.converged[i]),
        "quality": {
            "r_squared": _finite(maps.r_squared[i]),
            "relative_rms": _finite(maps.relative_rms[i]),
            "modulus_trend": _finite(maps.modulus_trend[i]),
            "residual_runs_z": _finite(maps.residual_runs_z[i]),
            "n_points": int(maps.n_points[i]),
            "n_contact": int(maps.n_contact[i]),
            "contact_point_inside": bool(maps.contact_point_inside[i]),
        },
        "trustworthy": bool(maps.trustworthy[i]),
        "reason": maps.reasons[i],
        "warnings": [],
        "preprocessing": [name for name, _, _ in pre.steps],
        **_position(curve),
        "_fit": None,
        "_pre": pre,
    }


def _halfspace_row(i, curve, pre, fit) -> dict:
    q = fit.quality
    return {
        "curve": int(curve.metadata.get("index", i)),
        "model": fit.model,
        "E": _finite(fit.E),
        "E_stderr": _finite(fit.E_stderr),
        "contact_point": _finite(fit.contact_point),
        "contact_point_stderr": _finite(fit.contact_point_stderr),
        "contact_point_estimate": _finite(pre.contact_point),
        "baseline": _finite(fit.baseline),
        "nu": fit.nu,
        "geometry": dict(fit.geometry),
        "converged": bool(fit.converged),
        "quality": {
            "r_squared": _finite(q.r_squared),
            "relative_rms": _finite(q.relative_rms),
            "modulus_trend": _finite(q.modulus_trend),
            "residual_runs_z": _finite(getattr(q, "residual_runs_z", math.nan)),
            "n_points": int(q.n_points),
            "n_contact": int(q.n_contact),
            "contact_point_inside": bool(q.contact_point_inside),
        },
        "trustworthy": bool(q.trustworthy),
        "reason": q.reason,
        "warnings": list(getattr(fit.result, "warnings", ()) or ()),
        "preprocessing": [name for name, _, _ in pre.steps],
        **_position(curve),
        "_fit": fit,
        "_pre": pre,
    }


def _cell_fit_on_curve(curve, job: _Job, args):
    """A cell model on an instrument curve: indentation from the estimated contact point, offset fitted."""
    import numpy as np

    from ..fit import afm as fit_afm

    pre = _preprocess(curve, job, args)
    delta = pre.indentation()
    keep = delta > 0
    if job.max_indentation is not None:
        keep &= delta <= job.max_indentation
    if job.max_force is not None:
        keep &= pre.curve.force <= job.max_force
    if np.count_nonzero(keep) < 5:
        raise ValueError(f"curve {curve.metadata.get('index', 0)}: fewer than 5 points in contact")
    if job.model == "compression":
        data = fit_afm.AFMData(delta[keep] / (2.0 * job.radius), pre.curve.force[keep], job.radius)
        return pre, _compression_fits(data, job, args, fit_offset=not args.fixed_contact_point)
    fit = fit_afm.fit_indentation(
        delta[keep],
        pre.curve.force[keep],
        job.radius,
        job.probe_radius,
        nu=job.nu,
        w=args.w,
        fit_offset=not args.fixed_contact_point,
        residuals=args.residuals,
        progress=lambda t: print(t, file=sys.stderr, flush=True),
    )
    return pre, (fit, None)


def _compression_fits(data, job: _Job, args, fit_offset: bool):
    from ..fit import afm as fit_afm

    curves = fit_afm.master_curves(args.master_curves)
    model = fit_afm.fit(
        data,
        nu=job.nu,
        w=args.w,
        fit_nu=args.fit_nu,
        fit_offset=fit_offset,
        residuals=args.residuals,
        max_deformation=args.max_deformation,
        curves=curves,
    )
    hertz = fit_afm.fit_hertz(data, nu=job.nu, max_deformation=args.hertz_max_deformation)
    return model, hertz


def _cell_row(i, curve, pre, fit, hertz, job: _Job) -> dict:
    r = fit.result
    stderr = lambda name: _finite(r.stderr.get(name, math.nan)) if name in r.stderr else None  # noqa: E731
    contact = None
    if pre is not None:
        contact = pre.contact_point + fit.offset_length  # the model at δ + δ0: contact δ0 earlier (higher z)
    return {
        "curve": i if curve is None else int(curve.metadata.get("index", i)),
        "model": job.model,
        "E": _finite(fit.E),
        "E_stderr": stderr("E"),
        "w": _finite(fit.w),
        "w_stderr": stderr("w"),
        "nu": fit.nu,
        "offset_length": _finite(fit.offset_length),
        "contact_point": None if contact is None else _finite(contact),
        "contact_point_stderr": None,
        "contact_point_estimate": None if pre is None else _finite(pre.contact_point),
        "radius": job.radius,
        "probe_radius": job.probe_radius,
        "converged": bool(r.converged),
        "rss": r.rss,
        "n_points": r.n_points,
        "trustworthy": bool(r.converged and not r.warnings),
        "reason": "ok" if r.converged and not r.warnings else "; ".join(r.warnings) or "not converged",
        "warnings": list(r.warnings),
        "hertz": None
        if hertz is None
        else {"E": _finite(hertz.E), "E_stderr": _finite(hertz.result.stderr["E"]), "rss": hertz.result.rss},
        **({} if curve is None else _position(curve)),
        "_fit": fit,
        "_hertz": hertz,
        "_pre": pre,
    }


# =========================================================================================== output


def _public(row: dict) -> dict:
    return {k: v for k, v in row.items() if not k.startswith("_")}


def _write_csv(path, rows: list[dict], overwrite: bool) -> None:
    import csv

    from ..io import check_can_write

    def cell(value):
        if value is None:
            return ""
        if isinstance(value, bool):
            return "true" if value else "false"
        if isinstance(value, float):
            return f"{value:.10g}"
        return value

    path = check_can_write(path, overwrite)
    with path.open("w" if overwrite else "x", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(CSV_COLUMNS)
        for row in rows:
            q = row.get("quality", {})
            writer.writerow(
                cell(v)
                for v in (
                    row["curve"],
                    row.get("position_x"),
                    row.get("position_y"),
                    row.get("grid_index_x"),
                    row.get("grid_index_y"),
                    row["E"],
                    row["E_stderr"],
                    row.get("contact_point"),
                    row.get("contact_point_stderr"),
                    row.get("baseline"),
                    q.get("r_squared"),
                    q.get("modulus_trend"),
                    q.get("n_points", row.get("n_points")),
                    row["trustworthy"],
                    row["reason"],
                )
            )


def _plot_single_halfspace(path, row: dict) -> None:
    import numpy as np

    from ..io import agg_figure

    fit, pre = row["_fit"], row["_pre"]
    figure = agg_figure(figsize=(10.5, 3.6), layout="constrained")
    ax_f, ax_r, ax_e = figure.subplots(1, 3)
    x = np.asarray(fit.tip_position)
    delta = fit.contact_point - x
    order = np.argsort(delta)
    um, nN = 1e6, 1e9
    ax_f.plot(delta * um, fit.force * nN, ".", ms=2, color="0.55", label="data")
    ax_f.plot(
        delta[order] * um,
        fit.predict(x[order]) * nN,
        "-",
        color="C3",
        label=f"{fit.model}: E = {fit.E:.4g} Pa",
    )
    ax_f.axvline(0.0, color="k", lw=0.6, ls=":")
    mask = fit.fit_mask
    deepest = float(np.max(delta))
    if deepest > 0:  # the contact region and as much baseline before it
        for ax in (ax_f, ax_r):
            ax.set_xlim(-deepest * um, 1.05 * deepest * um)
        near = delta >= -deepest
        span = fit.force[near] * nN
        ax_f.set_ylim(float(np.min(span)) - 0.05 * float(np.ptp(span)), float(np.max(span)) * 1.05)
        res = fit.residuals[near & mask] * nN
        if res.size:
            ax_r.set_ylim(1.1 * float(np.min(res)), 1.1 * float(np.max(res)))
    ax_f.set_xlabel("indentation δ [µm]")
    ax_f.set_ylabel("force [nN]")
    ax_f.legend(fontsize=8)
    mask = fit.fit_mask
    ax_r.plot(delta[mask] * um, fit.residuals[mask] * nN, ".", ms=2, color="C0")
    ax_r.axhline(0.0, color="k", lw=0.6)
    ax_r.set_xlabel("indentation δ [µm]")
    ax_r.set_ylabel("residual [nN]")
    d_app, e_app = fit.apparent_modulus()
    ax_e.plot(d_app * um, e_app, ".", ms=2, color="C2")
    ax_e.axhline(fit.E, color="C3", lw=1, label="fitted E")
    ax_e.set_xlabel("indentation δ [µm]")
    ax_e.set_ylabel("apparent modulus E(δ) [Pa]")
    ax_e.set_title("flat: the model fits", fontsize=8)
    ax_e.legend(fontsize=8)
    for ax in (ax_f, ax_r, ax_e):
        ax.grid(alpha=0.3)
    figure.suptitle(f"{Path(pre.curve.metadata.get('path', '')).name}: {row['reason']}", fontsize=9)
    figure.savefig(path, dpi=130)


def _plot_map(path, rows: list[dict]) -> None:
    import numpy as np

    from ..io import agg_figure

    E = np.array([np.nan if r["E"] is None else r["E"] for r in rows])
    ok = np.array([r["trustworthy"] for r in rows])
    gx = [r.get("grid_index_x") for r in rows]
    gy = [r.get("grid_index_y") for r in rows]
    figure = agg_figure(figsize=(5.6, 4.6), layout="constrained")
    ax = figure.add_subplot()
    if all(v is not None for v in gx + gy):
        gx, gy = np.asarray(gx, int), np.asarray(gy, int)
        image = np.full((gy.max() + 1, gx.max() + 1), np.nan)
        image[gy, gx] = E
        shown = ax.imshow(image, origin="lower", cmap="viridis")
        for x_, y_ in zip(gx[~ok], gy[~ok], strict=True):
            ax.plot(x_, y_, "x", color="r", ms=9, mew=2)
        if len(rows) <= 64:  # small maps: the value in each pixel
            for x_, y_, e in zip(gx, gy, E, strict=True):
                if np.isfinite(e):
                    ax.annotate(
                        f"{e:.4g}",
                        (x_, y_),
                        ha="center",
                        va="center",
                        fontsize=7,
                        xytext=(0, -11),
                        textcoords="offset points",
                        bbox={"boxstyle": "round,pad=0.15", "fc": "w", "ec": "none", "alpha": 0.8},
                    )
        ax.set_xlabel("grid index x")
        ax.set_ylabel("grid index y")
    else:
        px = np.array([np.nan if r.get("position_x") is None else r["position_x"] for r in rows]) * 1e6
        py = np.array([np.nan if r.get("position_y") is None else r["position_y"] for r in rows]) * 1e6
        if not np.all(np.isfinite(px)):
            px, py = np.arange(len(rows)), np.zeros(len(rows))
        shown = ax.scatter(px, py, c=E, cmap="viridis", s=60)
        ax.plot(px[~ok], py[~ok], "x", color="r", ms=9, mew=2)
        ax.set_xlabel("x [µm]")
        ax.set_ylabel("y [µm]")
    figure.colorbar(shown, ax=ax, label="E [Pa]")
    ax.set_title(
        f"{rows[0]['model']}: {int(ok.sum())}/{len(rows)} curves trusted (x: not trusted)", fontsize=9
    )
    figure.savefig(path, dpi=130)


def _plot_cell(path, row: dict, data) -> None:
    import numpy as np

    from ..io import agg_figure

    fit, hertz = row["_fit"], row["_hertz"]
    figure = agg_figure(figsize=(6.4, 4.8), layout="constrained")
    ax = figure.add_subplot()
    d = np.asarray(data.deformation)
    grid = np.linspace(0.0, float(d.max()), 200)
    probe = data.probe_radius is not None
    scale = data.radius * 1e6 if probe else 100.0
    ax.plot(d * scale, data.force * 1e9, "o", ms=3, label="data")
    ax.plot(grid * scale, fit.predict(grid) * 1e9, "-", label=f"fit: E = {fit.E:.4g} Pa, w = {fit.w:.3g}")
    if hertz is not None:
        ax.plot(grid * scale, hertz.predict(grid) * 1e9, "--", label=f"Hertz: E = {hertz.E:.4g} Pa")
    ax.set_xlabel("indentation [µm]" if probe else "deformation δ [%]")
    ax.set_ylabel("force [nN]")
    ax.grid(alpha=0.3)
    ax.legend()
    figure.savefig(path, dpi=120)


# =========================================================================================== command


def run(args) -> int:
    from ..io import check_plot_suffix

    job = _Job(args)
    check_outputs(  # refuse before computing anything
        {"--plot": args.plot, "--csv": args.csv},
        args.force,
        inputs={"FILE": args.data, "--master-curves": args.master_curves},
    )
    if args.plot is not None:
        check_plot_suffix(args.plot, "--plot")
    path = Path(args.data)
    curves, cell_data = _read(path, job)
    inputs = {
        "data": str(path),
        "model": job.model,
        "nu": job.nu,
        "tip_radius": job.tip_radius,
        "half_angle_deg": None if job.half_angle is None else math.degrees(job.half_angle),
        "radius": job.radius,
        "probe_radius": job.probe_radius,
        "contact_method": args.contact_method,
        "fit_contact_point": not args.fixed_contact_point,
        "max_indentation": job.max_indentation,
        "max_force": job.max_force,
        "weight_contact_point": job.weight_contact_point if job.family == "halfspace" else None,
    }
    if cell_data is not None:
        if job.model == "indentation":
            from ..fit import afm as fit_afm

            fit = fit_afm.fit_indentation(
                cell_data.deformation * job.radius,
                cell_data.force,
                job.radius,
                job.probe_radius,
                sigma=cell_data.sigma,
                nu=job.nu,
                w=args.w,
                fit_offset=args.fit_offset,
                residuals=args.residuals,
                progress=lambda t: print(t, file=sys.stderr, flush=True),
            )
            hertz = None
        else:
            fit, hertz = _compression_fits(cell_data, job, args, fit_offset=args.fit_offset)
        rows = [_cell_row(0, None, None, fit, hertz, job)]
        description = cell_data.description
    else:
        indices = _curve_indices(args.curves, len(curves))
        chosen = [curves[i] for i in indices]
        if job.family == "halfspace":
            rows = _halfspace_fits(chosen, job, args)
        else:
            rows = []
            for i, curve in zip(indices, chosen, strict=True):
                pre, (fit, hertz) = _cell_fit_on_curve(curve, job, args)
                rows.append(_cell_row(i, curve, pre, fit, hertz, job))
        description = f"{len(chosen)} of {len(curves)} curve(s) from {path.name}"
    if args.json:
        print(
            json.dumps(
                {
                    "file": str(path),
                    "description": description,
                    "model": job.model,
                    "curves": [_public(r) for r in rows],
                    "inputs": inputs,
                },
                indent=2,
            )
        )
    else:
        print(description)
        for row in rows:
            fit = row["_fit"]
            text = "" if fit is None else (fit.summary() if hasattr(fit, "quality") else fit.result.summary())
            print(
                f"\ncurve {row['curve']}: E = {row['E']:.5g} Pa ± {row['E_stderr'] or math.nan:.3g}; {row['reason']}"
            )
            if len(rows) == 1:
                print(text)
                if row.get("hertz"):
                    print(f"Hertz (two plates): E = {row['hertz']['E']:.5g} Pa")
        if len(rows) > 1:
            trusted = [r["E"] for r in rows if r["trustworthy"] and r["E"] is not None]
            print(f"\n{len(trusted)}/{len(rows)} curves trusted")
    if args.csv is not None:
        _write_csv(args.csv, rows, args.force)
        print(f"wrote {args.csv}", file=sys.stderr)
    if args.plot is not None:
        if len(rows) > 1:
            _plot_map(args.plot, rows)
        elif job.family == "halfspace":
            _plot_single_halfspace(args.plot, rows[0])
        else:
            _plot_cell(args.plot, rows[0], rows[0]["_fit"].data)  # the fitted (deformation, force) data
        print(f"wrote {args.plot}", file=sys.stderr)
    return 0
