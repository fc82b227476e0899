"""``jaxprint pipe``: steady flow of an ink through a needle (SI results as a table, JSON, CSV and a figure)."""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from typing import TYPE_CHECKING

from .common import PROG, PipeJob, add_flow_options, add_ink_parameter_options, merge, read_config, resolve

__all__ = [
    "SOLUTION_FIELDS",
    "DEFAULT_POINTS",
    "add_parser",
    "run",
    "solve",
    "profiles",
    "solution_dict",
    "summary_table",
    "notes",
]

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
    ("plug_radius", "m"),
)
DEFAULT_POINTS = 201
#: Plausible ranges of extrusion printing, for notes (not errors): a value outside is most likely a unit slip.
PLAUSIBLE_RADIUS = (1e-6, 5e-3)  # m: 1 µm .. 5 mm (a 14G tip is 0.77 mm)
PLAUSIBLE_LENGTH = (1e-4, 1.0)  # m: 0.1 mm .. 1 m
PLAUSIBLE_MEAN_VELOCITY = 1.0  # m/s: printing speeds are mm/s to cm/s
INK_DENSITY = 1000.0  # kg/m^3, for the Reynolds-number note (water-like hydrogels)
LAMINAR_REYNOLDS = 2000.0  # pipe flow becomes turbulent above Re ~ 2000-2300

if TYPE_CHECKING:  # numpy and JAX are imported where they are used: `jaxprint --help` stays light
    import numpy as np


def add_parser(commands) -> None:
    """Add ``jaxprint pipe`` to the sub-command parsers ``commands``."""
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
    pipe_command.set_defaults(handler=run)


# =========================================================================================== solving


def solve(job: PipeJob):
    """``pipe.solve`` for a job; raises ValueError if there is no valid solution."""
    from .. import pipe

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
        yield_stress = float(job.ink.yield_stress())
        if stress <= yield_stress:
            needed = 2.0 * yield_stress / float(solution.radius)
            reason = (
                f"the wall shear stress {stress:g} Pa does not exceed the ink's yield stress {yield_stress:g} Pa, "
                f"so the ink does not flow; the pressure gradient must exceed 2 tau_y/A = {needed:g} Pa/m"
                + (f" (a pressure drop of {needed * job.length:g} Pa over the needle)" if job.length else "")
            )
        elif stress >= limit:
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
    import numpy as np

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


def _profile_values(solution, r):
    import equinox as eqx

    return eqx.filter_jit(_profile_kernel)(solution, r)  # one compiled program (~10x faster than op by op)


def _profile_kernel(solution, r):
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
    """Warnings about the validity of a solution: extrapolated viscosities and implausible magnitudes (a needle
    far from printing sizes, a mean velocity above 1 m/s, a Reynolds number beyond laminar flow) that most
    likely come from a unit slip. Notes, not errors: the solution itself is exact for the numbers given."""
    import numpy as np

    from .. import rheology

    found = _plausibility_notes(solution, job)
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


def _plausibility_notes(solution, job: PipeJob) -> list[str]:
    found = []
    labels = {key: f"--{key}" for key in ("radius", "diameter", "gauge")}
    size = next((labels[key] for key in labels if key in job.inputs), "the needle radius")
    low, high = PLAUSIBLE_RADIUS
    if not low <= job.radius <= high:
        found.append(
            f"the needle radius {job.radius:g} m ({size}) is far outside printing needles ({low * 1e6:g} um .. "
            f"{high * 1e3:g} mm); check its unit (e.g. 275.5um, 0.551mm)"
        )
    low, high = PLAUSIBLE_LENGTH
    if job.length is not None and not low <= job.length <= high:
        found.append(
            f"the needle length {job.length:g} m (--length) is far outside printing needles ({low * 1e3:g} mm .. "
            f"{high:g} m); check its unit (e.g. 28mm)"
        )
    speed = float(solution.u_avg)
    if math.isfinite(speed) and speed > PLAUSIBLE_MEAN_VELOCITY:
        found.append(
            f"the mean velocity u_avg = {speed:.3g} m/s exceeds {PLAUSIBLE_MEAN_VELOCITY:g} m/s, far above extrusion "
            "printing speeds (mm/s to cm/s); check the units of the drive and the needle"
        )
    rate = float(solution.wall_shear_rate)
    viscosity = float(solution.wall_shear_stress) / rate if rate > 0 else math.nan  # the wall's: the lowest
    reynolds = INK_DENSITY * speed * 2.0 * job.radius / viscosity if viscosity > 0 else math.nan
    if math.isfinite(speed) and reynolds > LAMINAR_REYNOLDS:
        found.append(
            f"the Reynolds number rho u_avg 2A / eta_wall = {reynolds:.3g} (with rho = {INK_DENSITY:g} kg/m^3) "
            f"exceeds {LAMINAR_REYNOLDS:g}: the flow would be turbulent and this laminar solution does not apply"
        )
    return found


# =========================================================================================== commands


def run(args: argparse.Namespace) -> int:
    """Run ``jaxprint pipe`` with parsed ``args``; returns the exit status."""
    from ..io import check_plot_suffix, write_profiles_csv, write_profiles_plot
    from .common import check_outputs

    check_outputs(  # refuse before computing anything
        {"--csv": args.csv, "--plot": args.plot},
        args.force,
        inputs={"--config": args.config, "--viscosity-csv": args.viscosity_csv},
    )
    if args.plot is not None:
        check_plot_suffix(args.plot, "--plot")
    if args.points < 2:
        raise ValueError(f"--points: {args.points} is too few; need at least 2 radii")
    config = read_config(args.config)[0] if args.config is not None else {}
    job = resolve(merge(config, args))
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
