"""``jaxprint bench``: rerun every benchmark script and regenerate ``docs/benchmarks.md`` and its figures.

A benchmark is a script ``benchmarks/NAME.py`` of the source checkout (not package data) with a module-level
``SECTION = "name"``: the name of its ``<!-- name:start -->`` … ``<!-- name:end -->`` section of
``docs/benchmarks.md`` (``benchmarks/_common.py``; files starting with ``_`` are helpers). Each script must accept
``--quick``, ``--output FILE.json`` and ``--markdown FILE.md``. ``jaxprint bench`` finds them by reading the
scripts (``ast``, nothing is imported), runs each with this Python as a subprocess from the repository root, and
prints pass/fail and the wall time per script:

* default: ``python benchmarks/NAME.py --markdown docs/benchmarks.md`` — the documented numbers, the JSON under
  ``benchmarks/results/`` and the figures under ``docs/figures/`` are regenerated;
* ``--quick``: ``--quick --output DIR/NAME.json --markdown DIR/benchmarks.md`` with ``DIR`` =
  ``benchmarks/results/quick`` (or ``--quick-output DIR``), so a smoke test never touches the documented numbers.

Output of each script goes to ``NAME.log`` next to its JSON (``--verbose`` streams it instead). Exit status 0 if
every script passed, 1 if one failed, 2 for a usage error (no checkout found, unknown ``--only`` name).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import os
import subprocess
import sys
import time
from pathlib import Path

__all__ = ["add_parser", "run", "Benchmark", "discover", "find_repository", "QUICK_OUTPUT"]

#: Quick results, relative to the repository root.
QUICK_OUTPUT = Path("benchmarks") / "results" / "quick"
DOCUMENT = Path("docs") / "benchmarks.md"
RESULTS = Path("benchmarks") / "results"


@dataclasses.dataclass(frozen=True)
class Benchmark:
    """A benchmark script: its section ``name``, ``path`` and the first line of its docstring."""

    name: str
    path: Path
    description: str


# =========================================================================================== discovery


def _is_repository(folder: Path) -> bool:
    project = folder / "pyproject.toml"
    if not (project.is_file() and (folder / "benchmarks").is_dir()):
        return False
    try:
        text = project.read_text(encoding="utf-8")
    except OSError:
        return False
    return any(line.replace(" ", "") == 'name="jaxprint"' for line in text.splitlines())


def find_repository(start=None) -> Path:
    """The jaxprint source checkout: ``start`` itself, or the first folder up from the current folder or from
    the installed package that holds a ``pyproject.toml`` naming jaxprint and a ``benchmarks/`` folder."""
    if start is not None:
        root = Path(start).resolve()
        if not _is_repository(root):
            raise FileNotFoundError(
                f"--root: {root} is not a jaxprint source checkout (it needs pyproject.toml with "
                'name = "jaxprint" and a benchmarks/ folder)'
            )
        return root
    here = Path(__file__).resolve().parent
    for origin in (Path.cwd().resolve(), here):
        for folder in (origin, *origin.parents):
            if _is_repository(folder):
                return folder
    raise FileNotFoundError(
        "jaxprint bench needs the source checkout (the benchmark scripts are not installed with the package): "
        f"no folder above {Path.cwd()} or {here} holds pyproject.toml and benchmarks/; run it from the "
        "repository (git clone ...; cd jaxprint) or give --root DIR"
    )


def _section_of(tree: ast.Module) -> str | None:
    for node in tree.body:
        if isinstance(node, ast.Assign | ast.AnnAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            value = node.value
            if (
                any(isinstance(t, ast.Name) and t.id == "SECTION" for t in targets)
                and isinstance(value, ast.Constant)
                and isinstance(value.value, str)
            ):
                return value.value
    return None


def discover(root) -> list[Benchmark]:
    """Benchmarks of a checkout: ``benchmarks/*.py`` (not ``_*.py``) that set ``SECTION``, sorted by name."""
    found = []
    for path in sorted((Path(root) / "benchmarks").glob("*.py")):
        if path.name.startswith("_"):
            continue
        try:
            tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        except (OSError, SyntaxError, UnicodeDecodeError):
            continue
        name = _section_of(tree)
        if name is None:
            continue
        doc = ast.get_docstring(tree) or ""
        found.append(Benchmark(name, path, doc.strip().splitlines()[0] if doc.strip() else ""))
    names = [b.name for b in found]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ValueError(f"benchmarks: two scripts declare the same SECTION {duplicates}")
    return sorted(found, key=lambda b: b.name)


# =========================================================================================== the parser


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``jaxprint bench`` on the ``jaxprint`` sub-command action ``subparsers``."""
    parser = subparsers.add_parser(
        "bench",
        allow_abbrev=False,
        help="rerun the benchmarks and regenerate docs/benchmarks.md (source checkout)",
        description="Run every benchmark script (benchmarks/*.py with a SECTION) of the source checkout with "
        "this Python, report pass/fail and time per script, and regenerate the accuracy-versus-time report "
        "docs/benchmarks.md and its figures. --quick runs the smoke-test settings and writes to "
        "benchmarks/results/quick/ instead, leaving the documented numbers alone.",
    )
    parser.add_argument("--list", action="store_true", help="list the benchmarks and exit")
    parser.add_argument("--only", nargs="+", metavar="NAME", help="run only these benchmarks")
    parser.add_argument(
        "--quick", action="store_true", help="smoke test: fewer cases and repeats; results to --quick-output"
    )
    parser.add_argument(
        "--quick-output",
        metavar="DIR",
        help=f"folder of the quick results and their benchmarks.md (default {QUICK_OUTPUT})",
    )
    parser.add_argument(
        "--markdown", metavar="FILE", help=f"the report to regenerate in a full run (default {DOCUMENT})"
    )
    parser.add_argument("--root", metavar="DIR", help="the source checkout (default: found from here)")
    parser.add_argument(
        "--timeout", type=float, metavar="SECONDS", help="stop a script that runs longer (a failure)"
    )
    parser.add_argument("--verbose", action="store_true", help="show each script's output instead of a log")
    parser.set_defaults(handler=run, uses_jax=False)  # it runs the scripts; JAX is not needed here
    return parser


# =========================================================================================== running


def _select(benchmarks: list[Benchmark], only) -> list[Benchmark]:
    if not only:
        return benchmarks
    names = [b.name for b in benchmarks]
    unknown = [n for n in only if n not in names]
    if unknown:
        raise ValueError(
            f"--only: unknown benchmark {', '.join(unknown)}; valid: {', '.join(names) or '(none)'}"
        )
    return [b for b in benchmarks if b.name in only]


def _command(bench: Benchmark, root: Path, quick: bool, quick_dir: Path, markdown: Path) -> tuple[list, Path]:
    """(argv, log file) of one benchmark run."""
    argv = [sys.executable, str(bench.path)]
    if quick:
        argv += [
            "--quick",
            "--output",
            str(quick_dir / f"{bench.name}.json"),
            "--markdown",
            str(quick_dir / markdown.name),
        ]
        return argv, quick_dir / f"{bench.name}.log"
    return argv + ["--markdown", str(markdown)], root / RESULTS / f"{bench.name}.log"


def _run_one(argv, root: Path, log: Path, timeout, verbose: bool) -> tuple[bool, str]:
    environment = {**os.environ, "MPLBACKEND": "Agg"}
    log.parent.mkdir(parents=True, exist_ok=True)
    try:
        if verbose:
            result = subprocess.run(argv, cwd=root, env=environment, timeout=timeout, check=False)
        else:
            with log.open("w", encoding="utf-8") as handle:
                result = subprocess.run(
                    argv,
                    cwd=root,
                    env=environment,
                    timeout=timeout,
                    check=False,
                    stdout=handle,
                    stderr=subprocess.STDOUT,
                )
    except subprocess.TimeoutExpired:
        return False, f"timed out after {timeout:g} s"
    if result.returncode != 0:
        return False, f"exit status {result.returncode}"
    return True, "ok"


def run(args: argparse.Namespace) -> int:
    """Run ``jaxprint bench``; raises ValueError/OSError for usage errors (main() reports them, status 2)."""
    root = find_repository(args.root)
    benchmarks = discover(root)
    if args.list:
        if not benchmarks:
            print(f"no benchmarks in {root / 'benchmarks'}")
        width = max((len(b.name) for b in benchmarks), default=4)
        for b in benchmarks:
            print(f"{b.name:<{width}}  {b.path.relative_to(root)}  {b.description}")
        return 0
    selected = _select(benchmarks, args.only)
    if not selected:
        raise ValueError(f'no benchmarks to run in {root / "benchmarks"} (scripts need a SECTION = "name")')
    if args.timeout is not None and not args.timeout > 0:
        raise ValueError(f"--timeout: {args.timeout:g} must be positive")
    quick_dir = Path(args.quick_output).resolve() if args.quick_output else root / QUICK_OUTPUT
    markdown = Path(args.markdown).resolve() if args.markdown else root / DOCUMENT
    if args.quick and args.markdown:
        raise ValueError(
            "--markdown: a --quick run writes its report to --quick-output, not to the documentation"
        )
    what = f"quick results in {quick_dir}" if args.quick else f"regenerating {markdown}"
    print(f"jaxprint bench: {len(selected)} benchmark(s) from {root / 'benchmarks'}; {what}")
    outcomes = []
    for bench in selected:
        argv, log = _command(bench, root, args.quick, quick_dir, markdown)
        print(f"  {bench.name} ...", flush=True)
        start = time.perf_counter()
        ok, text = _run_one(argv, root, log, args.timeout, args.verbose)
        seconds = time.perf_counter() - start
        outcomes.append((bench.name, ok, text, seconds, log))
        shown = "" if ok or args.verbose else f" (see {log})"
        print(
            f"  {bench.name}: {'passed' if ok else 'FAILED'} in {seconds:.1f} s{'' if ok else ': ' + text}{shown}"
        )
    failed = [name for name, ok, *_ in outcomes if not ok]
    total = sum(seconds for *_, seconds, _ in outcomes)
    print(
        f"{len(outcomes) - len(failed)} passed, {len(failed)} failed in {total:.1f} s"
        + (f": {', '.join(failed)}" if failed else "")
    )
    return 1 if failed else 0
