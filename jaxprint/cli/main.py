"""The ``jaxprint`` command line: needle flow of an ink (``jaxprint pipe``) and a worked example (``demo``).

Quantities are given with units, parsed by :mod:`jaxprint.units` (``--radius 275.5um``, ``--pressure 2bar``,
``--flow-rate "141 uL/h"``); a bare number is SI. Everything printed or written is SI. A job can also come
from a TOML file (``--config``; see ``examples/alginate_21G.toml``) whose keys are the option names, with
options given on the command line taking precedence.

User errors (bad values, units, files) print ``jaxprint: error: <message>`` to stderr and exit with status 2.

Start-up: building the parser imports only the standard library (each command imports numpy, JAX, pint, ...
when it runs), so ``jaxprint --help`` answers at once. Before a command runs, :func:`main` switches JAX to
float64 (``jax_enable_x64``, which the pipe solver needs) and turns on JAX's persistent compilation cache in
:func:`cache_dir` (``$JAXPRINT_CACHE_DIR``, else ``$XDG_CACHE_HOME/jaxprint`` or ``~/.cache/jaxprint``; an
empty value or ``off`` disables it), so a second run of the same command skips XLA compilation. Library
code never changes ``jax.config``; only this entry point does.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from .common import EXAMPLE_JOB, PROG, Parser, UsageError, join_negative_values, message

__all__ = ["main", "build_parser", "cache_dir", "CACHE_ENVIRONMENT_VARIABLE"]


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
        f"({EXAMPLE_JOB}: 2.5 % alginate, 21G needle at 100 kPa) with the fitted ink and write summary.json, "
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


# =========================================================================================== JAX set-up

#: Environment variable naming the command line's cache folder ("" or "off": no cache).
CACHE_ENVIRONMENT_VARIABLE = "JAXPRINT_CACHE_DIR"
_CACHE_OFF = ("", "off", "none", "0", "false", "no")
NOTICE = "compiling… (first use; cached for next time)"


def cache_dir(environ=None) -> Path | None:
    """The command line's cache folder, or None if ``$JAXPRINT_CACHE_DIR`` is empty or ``off``.

    ``$JAXPRINT_CACHE_DIR`` if set; else ``$XDG_CACHE_HOME/jaxprint`` (``%LOCALAPPDATA%\\jaxprint`` on Windows),
    else ``~/.cache/jaxprint``. It holds compiled XLA programs (``jax/``, JAX's persistent compilation cache)
    and pint's parsed unit definitions (``pint/``); deleting it is always safe (the next run rebuilds it).
    """
    environ = os.environ if environ is None else environ
    if CACHE_ENVIRONMENT_VARIABLE in environ:
        value = environ[CACHE_ENVIRONMENT_VARIABLE].strip()
        return None if value.lower() in _CACHE_OFF else Path(value).expanduser()
    base = environ.get("XDG_CACHE_HOME") or (environ.get("LOCALAPPDATA") if os.name == "nt" else None)
    return (Path(base) if base else Path.home() / ".cache") / "jaxprint"


class _CompileNotice(logging.Handler):
    """Prints :data:`NOTICE` on stderr, once per command, when a program is compiled instead of read from the
    persistent cache: JAX's compiler logs a "persistent compilation cache miss" (at DEBUG level) right before
    it compiles. Nothing is printed when every program comes from the cache; stdout (``--json``) is untouched.
    """

    LOGGER = "jax._src.compiler"
    MISS = "PERSISTENT COMPILATION CACHE MISS"

    def __init__(self):
        super().__init__(logging.DEBUG)
        self.shown = False
        self.forward_from: int | None = None  # while the logger is lowered to DEBUG: the level it had

    def emit(self, record: logging.LogRecord) -> None:
        if not self.shown and str(record.msg).startswith(self.MISS):
            self.shown = True
            print(f"{PROG}: {NOTICE}", file=sys.stderr, flush=True)
        logger = logging.getLogger(self.LOGGER)
        if (
            self.forward_from is not None
            and record.levelno >= self.forward_from
            and logger.parent is not None
        ):
            logger.parent.handle(record)  # what propagation would have passed on at the user's level

    @contextlib.contextmanager
    def watching(self):
        """Listen to the compiler's log while the block runs (other log handlers see what they saw before)."""
        logger = logging.getLogger(self.LOGGER)
        level, propagate = logger.level, logger.propagate
        effective = logger.getEffectiveLevel()
        if effective > logging.DEBUG and not logger.handlers:  # lower it for the miss message only
            logger.setLevel(logging.DEBUG)
            self.forward_from = effective if propagate else None
            logger.propagate = False
        self.shown = False
        logger.addHandler(self)
        try:
            yield
        finally:
            logger.removeHandler(self)
            logger.setLevel(level)
            logger.propagate = propagate
            self.forward_from = None


_COMPILE_NOTICE = _CompileNotice()
_configured = False


def _configure_jax() -> bool:
    """float64 and the persistent compilation cache, once per process; True if the cache is on.

    A cache folder configured already (``JAX_COMPILATION_CACHE_DIR``, or a test session's) is kept.
    """
    global _configured
    import jax

    from .. import units

    jax.config.update("jax_enable_x64", True)  # before any array is created: the solvers need float64
    folder = cache_dir()
    if not _configured and folder is not None:
        units.use_cache_folder(folder / "pint")
        if not jax.config.jax_compilation_cache_dir:
            jax.config.update("jax_compilation_cache_dir", str(folder / "jax"))
            jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)  # small programs too: a
            jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)  # command compiles many
    _configured = True
    return folder is not None and bool(jax.config.jax_compilation_cache_dir)


# =========================================================================================== entry point


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``jaxprint`` command with ``argv`` (default ``sys.argv[1:]``); returns the exit status."""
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
        if not getattr(args, "uses_jax", True):  # jaxprint bench: runs scripts, computes nothing itself
            return args.handler(args)
        if _configure_jax():
            with _COMPILE_NOTICE.watching():
                return args.handler(args)
        return args.handler(args)
    except (ValueError, OSError) as error:
        print(f"{PROG}: error: {message(error)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
