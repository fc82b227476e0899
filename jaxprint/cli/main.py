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
import sys
from collections.abc import Sequence

from .common import EXAMPLE_JOB, PROG, Parser, UsageError, join_negative_values, message

__all__ = ["main", "build_parser"]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``jaxprint`` command."""
    from .. import __version__
    from . import pipe

    parser = Parser(
        prog=PROG, description="Differentiable physics of cells in extrusion bioprinting.", allow_abbrev=False
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    commands.required = True
    pipe.add_parser(commands)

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

    from .fit import add_fit_parser  # `jaxprint fit capillary` lives in its own module
    from .roscoe import add_parser as add_roscoe_parser  # `jaxprint roscoe` too

    add_fit_parser(commands)
    add_roscoe_parser(commands)
    from .afm import add_parser as add_afm_parser  # `jaxprint afm simulate|master-curves`

    add_afm_parser(commands)
    from .assess import add_parser as add_assess_parser  # `jaxprint assess`: the demo on your data
    from .bench import add_parser as add_bench_parser  # `jaxprint bench`: rerun the benchmarks

    add_assess_parser(commands)
    add_bench_parser(commands)
    from .simulate import add_parser as add_simulate_parser  # `jaxprint simulate SCENE.toml`

    add_simulate_parser(commands)
    return parser


def _run_demo(args: argparse.Namespace) -> int:
    from .demo import run_demo  # the report code lives in its own module

    return run_demo(args)


# =========================================================================================== entry point


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``jaxprint`` command with ``argv`` (default ``sys.argv[1:]``); returns the exit status."""
    import jax

    jax.config.update("jax_enable_x64", True)  # before any array is created: the solvers need float64
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else argv
    try:
        args = parser.parse_args(join_negative_values(argv))
    except UsageError as error:
        print(error.usage.rstrip(), file=sys.stderr)
        print(f"{PROG}: error: {error}", file=sys.stderr)
        return 2
    except SystemExit as exit_:  # --help, --version
        return exit_.code if isinstance(exit_.code, int) else 0
    try:
        return args.handler(args)
    except (ValueError, OSError) as error:
        print(f"{PROG}: error: {message(error)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
