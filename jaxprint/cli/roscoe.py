"""``jaxprint roscoe``: Roscoe theory of a cell in shear flow, from Ca, from stresses, or across a nozzle.

Three modes (``docs/roscoe.md``):

* capillary numbers: ``--ca 0.1,0.5,1`` or ``--ca-range 0.01:2:50 [--log]`` — a table of the steady states
  (stretches, inclination, tank-treading, Taylor deformation, cell stress in units of µ and of σ_f);
* stresses: ``--mu 1kPa --fluid-stress 500Pa,1kPa [--shear-rate 100/s]`` — the same with stresses in Pa
  (and ν in rad/s with a shear rate);
* printing: an ink and a needle as for ``jaxprint pipe`` (``--model cross --eta0 10 --K 0.05 --alpha 0.6
  --radius 50um --pressure-gradient -2.54e7``, or ``--config FILE``) with ``--mu`` and ``--cell-radius`` — the
  cell across the nozzle (local Ca(r) = σ_f(r)/µ), the maximum cell stress during printing (pub3 method i, at
  ``--max-offset``, default A − R_c) and the exit estimate for centred cells (method ii).

Options common to all: ``--w`` (Mooney–Rivlin weight, 1 = neo-Hookean), ``--viscosity-ratio``, ``--json``
(the same fields, SI units, ``null`` where there is no steady state), ``--plot FILE`` (D and stress curves),
``--force``. Registered by :func:`jaxprint.cli.build_parser` through :func:`add_parser`.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # numpy, JAX and pint are imported where they are used: `jaxprint --help` stays light
    import numpy as np

    from .. import roscoe

__all__ = ["add_parser", "run"]

DEFAULT_NOZZLE_POINTS = 11
#: Table columns of the dimensionless modes: (header, ShearState attribute or callable, format).
_SHEAR_COLUMNS = (
    ("Ca", lambda s: s.capillary_number, "{:>10.4g}"),
    ("alpha1", lambda s: s.stretches[..., 0], "{:>9.6f}"),
    ("alpha2", lambda s: s.stretches[..., 1], "{:>9.6f}"),
    ("alpha3", lambda s: s.stretches[..., 2], "{:>9.6f}"),
    ("theta[deg]", lambda s: s.inclination_degrees, "{:>10.4f}"),
    ("nu/kappa", lambda s: s.tank_treading, "{:>9.6f}"),
    ("D", lambda s: s.taylor_deformation, "{:>9.6f}"),
    ("svM/mu", lambda s: s.von_mises, "{:>10.6f}"),
    ("svM/sf", lambda s: s.von_mises_per_fluid_stress, "{:>9.5f}"),
    ("s12/sf", lambda s: s.viscous_shear_stress, "{:>9.6f}"),
)
_STATE_FIELDS = (
    "capillary_number",
    "stretches",
    "inclination",
    "tank_treading",
    "taylor_deformation",
    "taylor_deformation_shear_plane",
    "taylor_deformation_flow_vorticity",
    "principal_stresses",
    "von_mises",
    "von_mises_per_fluid_stress",
    "viscous_shear_stress",
)


# =========================================================================================== the parser


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``jaxprint roscoe`` on the ``jaxprint`` sub-command action ``subparsers``."""
    from .common import INK_PARAMETERS

    parser = subparsers.add_parser(
        "roscoe",
        allow_abbrev=False,
        help="cell deformation and stress in shear flow (Roscoe theory) and across a nozzle",
        description="Steady deformation, tank-treading and stress of a neo-Hookean or Mooney-Rivlin cell in "
        "simple shear (Roscoe theory), from capillary numbers (--ca, --ca-range), from a fluid stress and the "
        "cell's shear modulus (--fluid-stress, --mu), or across a needle from printing parameters (an ink and a "
        "needle as for 'jaxprint pipe', --mu, --cell-radius). Quantities take units (1kPa, 8um, 100/s). "
        "Example: jaxprint roscoe --model cross --eta0 10 --K 0.05 --alpha 0.6 --radius 50um "
        "--pressure-gradient -2.54e7 --mu 1kPa --cell-radius 8um",
    )
    cell = parser.add_argument_group("cell and flow")
    cases = cell.add_mutually_exclusive_group()
    cases.add_argument(
        "--ca", metavar="LIST", help="capillary numbers Ca = eta*shear_rate/mu, e.g. 0.1,0.5,1"
    )
    cases.add_argument(
        "--ca-range", metavar="START:STOP:N", help="N capillary numbers from START to STOP (linear; --log)"
    )
    cases.add_argument(
        "--fluid-stress",
        metavar="LIST",
        help="undisturbed fluid shear stresses, e.g. 500Pa,1kPa (needs --mu)",
    )
    cell.add_argument("--log", action="store_true", help="--ca-range: geometric spacing")
    cell.add_argument("--mu", metavar="STRESS", help="shear modulus of the cell, e.g. 1kPa")
    cell.add_argument(
        "--w", metavar="W", default="1", help="Mooney-Rivlin weight in [0, 1] (1 = neo-Hookean)"
    )
    cell.add_argument(
        "--viscosity-ratio", metavar="PHI", default="1", help="interior/exterior viscosity (default 1)"
    )
    cell.add_argument("--shear-rate", metavar="RATE", help="--fluid-stress: shear rate, for nu in rad/s")

    printing = parser.add_argument_group("printing (an ink, a needle and a drive as for 'jaxprint pipe')")
    printing.add_argument(
        "--config", metavar="FILE", help="TOML job file of 'jaxprint pipe' ([ink], [needle], ...)"
    )
    printing.add_argument("--model", help="newtonian, power-law, cross or carreau-yasuda")
    printing.add_argument("--viscosity-csv", metavar="FILE", help="measured viscosities (CSV)")
    for name, unit in INK_PARAMETERS.items():
        shown = {"": "-", "Pa*s": "Pa s", "Pa*s^n": "Pa s^n"}.get(unit, unit)
        printing.add_argument(
            f"--{name.replace('_', '-')}", dest=name, metavar="VALUE", help=f"ink parameter [{shown}]"
        )
    size = printing.add_mutually_exclusive_group()
    size.add_argument("--radius", metavar="LENGTH", help="needle inner radius A")
    size.add_argument("--diameter", metavar="LENGTH", help="needle inner diameter 2A")
    size.add_argument("--gauge", metavar="G", help="needle gauge 14..34")
    printing.add_argument("--length", metavar="LENGTH", help="needle length (needed by --pressure)")
    drives = printing.add_mutually_exclusive_group()
    drives.add_argument("--pressure", metavar="PRESSURE", help="pressure drop across the needle")
    drives.add_argument("--pressure-gradient", metavar="G", help="G = dp/dz < 0 [Pa/m]")
    drives.add_argument("--flow-rate", metavar="Q", help="volumetric flow rate, e.g. '141 uL/h'")
    printing.add_argument("--cell-radius", metavar="LENGTH", help="cell radius R_c, e.g. 8um")
    printing.add_argument(
        "--max-offset", metavar="LENGTH", help="largest radial position of the cell centre (default A - R_c)"
    )
    printing.add_argument(
        "--points",
        type=int,
        default=DEFAULT_NOZZLE_POINTS,
        metavar="N",
        help=f"radial positions from R_c to A - R_c (default {DEFAULT_NOZZLE_POINTS})",
    )
    printing.add_argument(
        "--branch",
        choices=("compressive", "tensile"),
        default="compressive",
        help="exit elongation branch (default compressive: the cell is compressed axially at the exit)",
    )

    output = parser.add_argument_group("output")
    output.add_argument(
        "--json", action="store_true", help="print a JSON object (SI units) instead of a table"
    )
    output.add_argument(
        "--plot", metavar="FILE", help="write D and stress curves (PNG, PDF, SVG by the suffix)"
    )
    output.add_argument("--force", action="store_true", help="overwrite an existing plot file")
    parser.set_defaults(handler=run)
    return parser


# =========================================================================================== inputs


def _list(text: str, unit: str, name: str) -> np.ndarray:
    import numpy as np

    from ..units import parse_quantity

    items = [item.strip() for item in str(text).split(",")]
    if not items or any(not item for item in items):
        raise ValueError(f"{name}: {text!r} is not a comma-separated list of values")
    return np.asarray([parse_quantity(item, unit, name) for item in items], dtype=float)


def _range(text: str, logarithmic: bool) -> np.ndarray:
    import numpy as np

    from ..units import parse_quantity

    parts = str(text).split(":")
    if len(parts) != 3:
        raise ValueError(f"--ca-range: {text!r} must be START:STOP:N, e.g. 0.01:2:50")
    start, stop = (parse_quantity(p, "", "--ca-range") for p in parts[:2])
    try:
        count = int(parts[2])
    except ValueError:
        raise ValueError(f"--ca-range: the count {parts[2]!r} is not an integer") from None
    if count < 1:
        raise ValueError(f"--ca-range: the count {count} must be at least 1")
    if not (math.isfinite(start) and math.isfinite(stop)) or start < 0 or stop < start:
        raise ValueError(f"--ca-range: need 0 <= START <= STOP, got {start:g}:{stop:g}")
    if logarithmic:
        if start <= 0:
            raise ValueError("--ca-range with --log: START must be positive")
        return np.geomspace(start, stop, count)
    return np.linspace(start, stop, count)


def _scalar(text, unit, name, low, high=None) -> float:
    from ..units import parse_quantity

    value = parse_quantity(text, unit, name)
    if not (math.isfinite(value) and value >= low and (high is None or value <= high)):
        valid = f"[{low:g}, inf)" if high is None else f"[{low:g}, {high:g}]"
        shown = f" {unit}" if unit else ""
        raise ValueError(f"{name}: {text!r} = {value:g}{shown} is outside the valid range {valid}{shown}")
    return value


def positive(text, unit, name) -> float:
    from ..units import parse_quantity

    value = parse_quantity(text, unit, name)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name}: {text!r} = {value:g} {unit} is outside the valid range (0, inf) {unit}")
    return value


def _printing_given(args) -> bool:
    from .common import CONFIG_KEYS

    keys = [key for keys in CONFIG_KEYS.values() for key in keys]
    return args.config is not None or any(getattr(args, key, None) is not None for key in keys)


# =========================================================================================== output


def _number(value):
    value = float(value)
    return value if math.isfinite(value) else None


def state_dicts(state: roscoe.ShearState, extra=None) -> list[dict]:
    import numpy as np

    rows = []
    arrays = {name: np.asarray(getattr(state, name)) for name in _STATE_FIELDS}
    degrees = np.asarray(state.inclination_degrees)
    converged, status = np.asarray(state.converged), np.asarray(state.status)
    for i in range(converged.size):
        row = {}
        for name, values in arrays.items():
            value = values.reshape(converged.size, -1)[i]
            row[name] = [_number(v) for v in value] if value.size > 1 else _number(value[0])
        row["inclination_deg"] = _number(degrees.reshape(-1)[i])
        if extra:
            for name, values in extra.items():
                value = np.asarray(values).reshape(converged.size, -1)[i]
                row[name] = [_number(v) for v in value] if value.size > 1 else _number(value[0])
        row["converged"] = bool(converged.reshape(-1)[i])
        row["status"] = int(status.reshape(-1)[i])
        rows.append(row)
    return rows


def _table(state: roscoe.ShearState, extra_columns=()) -> list[str]:
    import numpy as np

    columns = [*_SHEAR_COLUMNS, *extra_columns]
    header = "  ".join(f"{name:>{len(fmt.format(0.0))}}" for name, _, fmt in columns)
    lines = [header]
    values = [np.asarray(getter(state)).reshape(-1) for _, getter, _ in columns]
    converged = np.asarray(state.converged).reshape(-1)
    for i in range(converged.size):
        if converged[i]:
            lines.append("  ".join(fmt.format(v[i]) for (_, _, fmt), v in zip(columns, values, strict=True)))
        else:
            first = columns[0][2].format(values[0][i])
            lines.append(
                f"{first}  no steady tank-treading state (status {int(state.status.reshape(-1)[i])})"
            )
    return lines


def _describe_cell(w, phi) -> str:
    law = "neo-Hookean" if w == 1 else f"Mooney-Rivlin w = {w:g}"
    return f"{law} cell, viscosity ratio {phi:g}"


def _plot_curves(path, x, state, xlabel, stress_scale, stress_label, title, overwrite, marker=None):
    import numpy as np

    from ..io import agg_figure, check_can_write

    path = check_can_write(path, overwrite)
    figure = agg_figure(figsize=(9.0, 3.8), layout="constrained")
    left, right = figure.subplots(1, 2, sharex=True)
    ok = np.asarray(state.converged)
    x = np.asarray(x)
    left.plot(x[ok], np.asarray(state.taylor_deformation)[ok], color="C0", label="D")
    left.plot(x[ok], np.asarray(state.stretches)[ok, 0] - 1.0, color="C1", ls="--", label="alpha1 - 1")
    left.plot(x[ok], 1.0 - np.asarray(state.stretches)[ok, 1], color="C2", ls=":", label="1 - alpha2")
    left.set_ylabel("deformation [-]")
    principal = np.asarray(state.principal_stresses)[ok] * stress_scale[ok, None]
    right.plot(x[ok], np.asarray(state.von_mises)[ok] * stress_scale[ok], color="k", label="von Mises")
    for k, style in enumerate(("-", "--", ":")):
        right.plot(x[ok], principal[:, k], color=f"C{k}", ls=style, lw=1, label=f"sigma_{k + 1}{k + 1}")
    right.set_ylabel(stress_label)
    if marker is not None:
        right.axvline(marker, color="0.5", lw=0.8)
    for ax in (left, right):
        ax.set_xlabel(xlabel)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    figure.suptitle(title, fontsize=9)
    figure.savefig(path)
    return path


# =========================================================================================== modes


def _run_capillary(args, w, phi) -> int:
    import numpy as np

    from .. import roscoe

    if args.mu is not None:
        raise ValueError(
            "--mu: not used with --ca/--ca-range (for stresses in Pa give --fluid-stress with --mu)"
        )
    if args.shear_rate is not None:
        raise ValueError("--shear-rate: only used with --fluid-stress")
    ca = _list(args.ca, "", "--ca") if args.ca is not None else _range(args.ca_range, args.log)
    if np.any(~np.isfinite(ca)) or np.any(ca < 0):
        raise ValueError(f"--ca: capillary numbers must be finite and >= 0, got {ca.tolist()}")
    state = roscoe.steady_shear(ca, w, phi, throw=False)
    title = f"Roscoe theory, simple shear: {_describe_cell(w, phi)}"
    if args.json:
        print(
            json.dumps({"inputs": {"w": w, "viscosity_ratio": phi}, "states": state_dicts(state)}, indent=2)
        )
    else:
        print("\n".join([title, "", *_table(state)]))
    if args.plot is not None:
        path = _plot_curves(
            args.plot, ca, state, "Ca [-]", np.ones_like(ca), "stress / mu [-]", title, args.force
        )
        print(f"wrote {path}", file=_stderr())
    return 0


def _run_stress(args, w, phi) -> int:
    import numpy as np

    from .. import roscoe

    if args.mu is None:
        raise ValueError("--fluid-stress needs the cell's shear modulus --mu, e.g. --mu 1kPa")
    mu = positive(args.mu, "Pa", "--mu")
    stress = _list(args.fluid_stress, "Pa", "--fluid-stress")
    if np.any(~np.isfinite(stress)) or np.any(stress < 0):
        raise ValueError(f"--fluid-stress: stresses must be finite and >= 0 Pa, got {stress.tolist()}")
    rate = None if args.shear_rate is None else _scalar(args.shear_rate, "1/s", "--shear-rate", 0.0)
    result = roscoe.steady_shear_dimensional(
        mu, fluid_stress=stress, shear_rate=rate, w=w, viscosity_ratio=phi, throw=False
    )
    state = result.state
    extra = {
        "fluid_stress": result.fluid_stress,
        "shear_modulus": np.full(stress.shape, mu),
        "von_mises_stress": result.von_mises_stress,
        "principal_stresses_pa": result.principal_stresses,
        "viscous_shear_stress_pa": result.viscous_shear_stress,
    }
    columns = [
        ("sf[Pa]", lambda s: stress, "{:>10.5g}"),
        ("svM[Pa]", lambda s: np.asarray(result.von_mises_stress), "{:>10.5g}"),
    ]
    if rate is not None:
        extra["shear_rate"] = np.full(stress.shape, rate)
        extra["tank_treading_frequency"] = result.tank_treading_frequency
        columns.append(("nu[rad/s]", lambda s: np.asarray(result.tank_treading_frequency), "{:>10.5g}"))
    title = f"Roscoe theory, simple shear: {_describe_cell(w, phi)}, mu = {mu:g} Pa"
    if args.json:
        inputs = {"w": w, "viscosity_ratio": phi, "shear_modulus": mu, "shear_rate": rate}
        print(json.dumps({"inputs": inputs, "states": state_dicts(state, extra)}, indent=2))
    else:
        print("\n".join([title, "", *_table(state, columns)]))
    if args.plot is not None:
        scale = np.full(stress.shape, mu)
        path = _plot_curves(
            args.plot, stress, state, "fluid stress [Pa]", scale, "stress [Pa]", title, args.force
        )
        print(f"wrote {path}", file=_stderr())
    return 0


def _run_printing(args, w, phi) -> int:
    import numpy as np

    from .. import roscoe
    from . import common
    from . import pipe as pipe_command

    if args.mu is None or args.cell_radius is None:
        raise ValueError("printing mode: give the cell's shear modulus --mu and radius --cell-radius")
    if args.shear_rate is not None:
        raise ValueError("--shear-rate: only used with --fluid-stress (the nozzle flow sets the shear rate)")
    if args.points < 1:
        raise ValueError(f"--points: {args.points} must be at least 1")
    mu = positive(args.mu, "Pa", "--mu")
    cell_radius = positive(args.cell_radius, "m", "--cell-radius")
    config = common.read_config(args.config)[0] if args.config is not None else {}
    job = common.resolve(common.merge(config, args))
    solution = pipe_command.solve(job)
    radius = float(solution.radius)
    if not cell_radius < 0.5 * radius:
        raise ValueError(
            f"--cell-radius: {cell_radius * 1e6:g} um must be below half the needle radius ({radius * 5e5:g} um)"
        )
    offset = None if args.max_offset is None else positive(args.max_offset, "m", "--max-offset")
    if offset is not None and offset > radius:
        raise ValueError(
            f"--max-offset: {offset * 1e6:g} um lies outside the needle (radius {radius * 1e6:g} um)"
        )
    r = np.linspace(cell_radius, radius - cell_radius, args.points)
    profile = roscoe.nozzle_shear_profile(solution, r, mu, w, phi, cell_radius=cell_radius, throw=False)
    peak = roscoe.maximum_cell_stress(solution, cell_radius, mu, w, phi, max_offset=offset, throw=False)
    exit_ = roscoe.exit_elongation(solution, mu, w, branch=args.branch, throw=False)
    title = f"Roscoe theory across the nozzle: {_describe_cell(w, phi)}, mu = {mu:g} Pa, R_c = {cell_radius * 1e6:g} um"
    if args.json:
        print(
            json.dumps(
                _printing_dict(job, solution, profile, peak, exit_, mu, cell_radius, w, phi, args), indent=2
            )
        )
    else:
        print("\n".join(_printing_lines(job, solution, profile, peak, exit_, title, args.branch)))
    if args.plot is not None:
        scale = np.full(r.shape, mu)
        path = _plot_curves(
            args.plot, r * 1e6, profile.state, "radial position r [um]", scale, "cell stress [Pa]", title, args.force,
            marker=float(peak.radial_position) * 1e6,
        )  # fmt: skip
        print(f"wrote {path}", file=_stderr())
    return 0


def profile_extra(profile: roscoe.NozzleShearProfile) -> dict:
    return {
        "radial_position": profile.radial_position,
        "fluid_stress": profile.fluid_stress,
        "shear_rate": profile.shear_rate,
        "viscosity": profile.viscosity,
        "von_mises_stress": profile.von_mises_stress,
        "principal_stresses_pa": profile.principal_stresses,
        "viscous_shear_stress_pa": profile.viscous_shear_stress,
        "tank_treading_frequency": profile.tank_treading_frequency,
        "valid": profile.valid.astype(float),
    }


def exit_dict(exit_: roscoe.NozzleExitEstimate, branch) -> dict:
    import numpy as np

    state = exit_.state
    ok = bool(state.converged)
    return {
        "branch": branch,
        "elongation_rate": _number(exit_.elongation_rate),
        "elongational_stress": _number(exit_.elongational_stress),
        "stress_ratio": _number(state.stress_ratio),
        "stretches": [_number(v) for v in np.asarray(state.stretches)],
        "von_mises": _number(state.von_mises),
        "von_mises_stress": _number(exit_.von_mises_stress),
        "limit": _number(state.limit),
        "converged": ok,
        "status": int(state.status),
    }


def _printing_dict(job, solution, profile, peak, exit_, mu, cell_radius, w, phi, args) -> dict:
    from . import pipe as pipe_command

    pipe_fields = {name: _number(getattr(solution, name)) for name, _ in pipe_command.SOLUTION_FIELDS}
    inputs = {
        **job.inputs,
        "shear_modulus": mu,
        "cell_radius": cell_radius,
        "w": w,
        "viscosity_ratio": phi,
        "max_offset": _number(peak.radial_position),
    }
    profile_rows = state_dicts(profile.state, profile_extra(profile))
    for row in profile_rows:
        row["valid"] = bool(row["valid"])
    peak_row = state_dicts(peak.state, profile_extra(peak))[0]
    peak_row["valid"] = bool(peak_row["valid"])
    return {
        "inputs": inputs,
        "pipe": pipe_fields,
        "profile": profile_rows,
        "maximum_cell_stress": peak_row,
        "exit_elongation": exit_dict(exit_, args.branch),
    }


def _printing_lines(job, solution, profile, peak, exit_, title, branch) -> list[str]:
    import numpy as np

    lines = [title, job.description, ""]
    lines.append(
        f"needle flow: wall shear stress {float(solution.wall_shear_stress):.5g} Pa, u_max "
        f"{float(solution.u_max):.5g} m/s, u_avg {float(solution.u_avg):.5g} m/s"
    )
    lines.append("")
    columns = [
        ("r[um]", lambda s: np.asarray(profile.radial_position) * 1e6, "{:>8.3f}"),
        ("sf[Pa]", lambda s: np.asarray(profile.fluid_stress), "{:>10.5g}"),
        ("rate[1/s]", lambda s: np.asarray(profile.shear_rate), "{:>10.5g}"),
        ("eta[Pa s]", lambda s: np.asarray(profile.viscosity), "{:>10.5g}"),
        ("Ca", lambda s: s.capillary_number, "{:>9.4g}"),
        ("alpha1", lambda s: s.stretches[..., 0], "{:>8.4f}"),
        ("alpha2", lambda s: s.stretches[..., 1], "{:>8.4f}"),
        ("theta[deg]", lambda s: s.inclination_degrees, "{:>10.3f}"),
        ("D", lambda s: s.taylor_deformation, "{:>7.4f}"),
        ("svM[Pa]", lambda s: np.asarray(profile.von_mises_stress), "{:>10.5g}"),
        ("nu[rad/s]", lambda s: np.asarray(profile.tank_treading_frequency), "{:>10.5g}"),
    ]
    header = "  ".join(f"{name:>{len(fmt.format(0.0))}}" for name, _, fmt in columns)
    lines.append("cells at radial positions r (local Ca = sigma_f(r)/mu, pub3 method i):")
    lines.append(header)
    values = [np.asarray(getter(profile.state)).reshape(-1) for _, getter, _ in columns]
    converged = np.asarray(profile.state.converged)
    for i in range(converged.size):
        if converged[i]:
            lines.append("  ".join(fmt.format(v[i]) for (_, _, fmt), v in zip(columns, values, strict=True)))
        else:
            lines.append(f"{values[0][i]:>8.3f}  no steady tank-treading state")
    lines.append("")
    s = peak.state
    if bool(s.converged):
        lines.append(
            f"maximum cell stress during printing (cell centre at r = {float(peak.radial_position) * 1e6:.4g} um): "
            f"{float(peak.von_mises_stress):.5g} Pa (von Mises), D = {float(s.taylor_deformation):.4f}, "
            f"alpha1/alpha2 = {float(s.stretches[0]):.4f}/{float(s.stretches[1]):.4f}, theta = "
            f"{float(s.inclination_degrees):.2f} deg, Ca = {float(s.capillary_number):.4g}"
        )
    else:
        lines.append(
            f"maximum cell stress during printing: no steady state at r = {float(peak.radial_position) * 1e6:.4g} um"
        )
    e = exit_.state
    lines.append(
        f"exit elongation (centred cells, pub3 method ii): rate {float(exit_.elongation_rate):.5g} 1/s, "
        f"elongational stress {float(exit_.elongational_stress):.5g} Pa ({branch} branch)"
    )
    if bool(e.converged):
        lines.append(
            f"  axial stretch alpha1 = {float(e.stretches[0]):.4f}, radial alpha2 = alpha3 = "
            f"{float(e.stretches[1]):.4f}, cell stress {float(exit_.von_mises_stress):.5g} Pa (von Mises)"
        )
    else:
        lines.append(
            f"  no steady state: sigma_elong/mu = {float(e.stress_ratio):.4g} exceeds the existence limit "
            f"{float(e.limit):.4g} (the stationary theory predicts unbounded strain)"
        )
    return lines


def _stderr():
    import sys

    return sys.stderr


def run(args: argparse.Namespace) -> int:
    """Run ``jaxprint roscoe`` for parsed arguments; raises ``ValueError`` for bad input (main() reports it)."""
    from ..io import check_plot_suffix
    from .common import check_outputs

    check_outputs({"--plot": args.plot}, args.force, inputs={"--config": args.config})  # before computing
    if args.plot is not None:
        check_plot_suffix(args.plot, "--plot")
    w = _scalar(args.w, "", "--w", 0.0, 1.0)
    phi = _scalar(args.viscosity_ratio, "", "--viscosity-ratio", 0.0)
    printing = _printing_given(args)
    if printing:
        if args.ca is not None or args.ca_range is not None or args.fluid_stress is not None:
            raise ValueError(
                "give capillary numbers (--ca, --ca-range), --fluid-stress, or an ink and needle, not both"
            )
        return _run_printing(args, w, phi)
    if args.fluid_stress is not None:
        return _run_stress(args, w, phi)
    if args.ca is not None or args.ca_range is not None:
        return _run_capillary(args, w, phi)
    raise ValueError(
        "give capillary numbers (--ca 0.1,0.5 or --ca-range 0.01:2:50), fluid stresses with the shear modulus "
        "(--fluid-stress 500Pa --mu 1kPa), or an ink and a needle with --mu and --cell-radius"
    )
