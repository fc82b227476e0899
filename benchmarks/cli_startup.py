"""Start-up of the ``jaxprint`` command line, end to end: ``--help``, and cold and warm ``pipe`` and ``fit capillary``.

Every time is the wall time of a complete subprocess (``.venv/bin/jaxprint ...`` as a user types it: Python
start, imports, parsing, unit conversion, tracing, compilation or cache read, the solve and the printing),
measured with ``time.perf_counter`` around ``subprocess.run``. The machine is shared, so each command runs
``N`` times and the **minimum** is the headline (the median is in the JSON and the table); the minimum is the
best estimate of the cost itself, the rest is other jobs' load.

* **cold**: ``JAXPRINT_CACHE_DIR`` names a new, empty folder for every run — a first use: XLA compiles every
  program and writes it to the cache (and pint parses its unit definitions);
* **warm**: the same command again with the folder the cold runs filled — the programs are read from JAX's
  persistent compilation cache instead of being compiled;
* **no cache**: ``JAXPRINT_CACHE_DIR=off``, what every run cost before the cache (``pipe`` only).

Commands: ``jaxprint --help``; ``jaxprint pipe`` on the README's Cross example (21G-like needle, 100 kPa) and on
the thesis tutorial's Carreau–Yasuda case (η0 = 100 Pa s, η∞ = 1e-3 Pa s, K = 1e-3 s, a1 = 0.3, a2 = 0.9,
A = 100 µm, G = −1e7 Pa/m; the piecewise method with 100 intervals, as the thesis's tool); ``jaxprint fit
capillary`` (Cross) on the bundled ``examples/alginate_capillary_synthetic.csv``.

The thesis's own script (``CYprofiles.py`` with ``tutorial.py``, supplementary files S2/S3 of pub1) is not in
this repository or in ``../shared/seed`` (which holds the thesis text only), so it was **not run here**; the
0.28 s it takes for the same Carreau–Yasuda solve start to finish is the figure quoted in issue #13 and is
shown as such.

Usage::

    .venv/bin/python benchmarks/cli_startup.py [--quick] [--output PATH] [--markdown docs/benchmarks.md]

Writes ``benchmarks/results/cli_startup.json`` (``cli_startup_quick.json`` with ``--quick``: 2 runs each
instead of 5); ``--markdown`` regenerates the section between ``<!-- cli_startup:start -->`` and
``<!-- cli_startup:end -->``; ``--from-results FILE --markdown ...`` re-renders it without measuring.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _common  # benchmarks/_common.py: this folder is on sys.path

SECTION = "cli_startup"
REPO = Path(__file__).resolve().parents[1]
#: The quoted end-to-end time of the thesis's script for the tutorial's Carreau–Yasuda solve (issue #13).
THESIS_SCRIPT_QUOTED_S = 0.28

PIPE_CROSS = (
    "pipe --model cross --eta0 6.8 --K 0.0358 --alpha 0.78 --radius 275.5um --length 28mm --pressure 100kPa"
)
PIPE_THESIS_CY = (
    "pipe --model carreau-yasuda --eta0 100 --eta-inf 1e-3 --K 1e-3 --a1 0.3 --a2 0.9 --radius 100um "
    "--pressure-gradient -1e7 --method piecewise --intervals 100"
)
FIT = (
    "fit capillary examples/alginate_capillary_synthetic.csv --radius 275.5um --length 28mm "
    "--density 1000kg/m^3"
)
#: name -> (arguments, what it is, modes measured)
COMMANDS = {
    "help": ("--help", "jaxprint --help", ("warm",)),
    "pipe_cross": (
        PIPE_CROSS,
        "jaxprint pipe, README's Cross example (exact method)",
        ("cold", "warm", "off"),
    ),
    "pipe_thesis_cy": (
        PIPE_THESIS_CY,
        "jaxprint pipe, the thesis tutorial's Carreau–Yasuda case (piecewise, 100 intervals)",
        ("cold", "warm", "off"),
    ),
    "fit_capillary": (FIT, "jaxprint fit capillary, bundled synthetic data (Cross)", ("cold", "warm")),
}


def _executable() -> list[str]:
    script = Path(sys.executable).with_name("jaxprint")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "jaxprint"]


def _run(arguments: str, cache: str) -> float:
    environment = {**os.environ, "JAXPRINT_CACHE_DIR": cache}
    environment.pop("JAX_COMPILATION_CACHE_DIR", None)
    command = [*_executable(), *arguments.split()]
    start = time.perf_counter()
    done = subprocess.run(command, cwd=REPO, env=environment, capture_output=True, text=True, check=False)
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed ({done.returncode}):\n{done.stderr}")
    return seconds


def _stats(times: list[float]) -> dict:
    return {"min_s": min(times), "median_s": statistics.median(times), "runs_s": times}


def measure(quick: bool) -> dict:
    runs = 2 if quick else 5
    started = time.perf_counter()
    load_start = _common.load_average()
    results: dict = {}
    with tempfile.TemporaryDirectory(prefix="jaxprint-cli-startup-") as scratch:
        scratch = Path(scratch)
        for name, (arguments, description, modes) in COMMANDS.items():
            entry: dict = {"command": f"jaxprint {arguments}", "description": description}
            warm_cache = scratch / f"{name}-warm"
            if "cold" in modes:
                entry["cold"] = _stats(
                    [_run(arguments, str(scratch / f"{name}-cold-{i}")) for i in range(runs)]
                )
                _run(arguments, str(warm_cache))  # fill the cache the warm runs read
            if "warm" in modes:
                entry["warm"] = _stats([_run(arguments, str(warm_cache)) for _ in range(runs)])
            if "off" in modes:
                entry["off"] = _stats([_run(arguments, "off") for _ in range(runs)])
            print(
                name,
                {k: round(v["min_s"], 2) for k, v in entry.items() if isinstance(v, dict)},
                file=sys.stderr,
            )
            results[name] = entry
    return {
        "benchmark": SECTION,
        "description": __doc__.splitlines()[0],
        "runs_per_command": runs,
        "commands": results,
        "thesis_script": {
            "run_here": False,
            "reason": "CYprofiles.py/tutorial.py (pub1 supplementary files S2/S3) are not in the repository or "
            "in ../shared/seed (the thesis text only)",
            "quoted_end_to_end_s": THESIS_SCRIPT_QUOTED_S,
            "quoted_from": "issue #13",
        },
        "machine": _common.machine_info(
            keys=(*_common.MACHINE_KEYS, "load_average_start", "load_average_end"),
            load_average_start=load_start,
            load_average_end=_common.load_average(),
        ),
        "wall_time_s": time.perf_counter() - started,
    }


def _seconds(entry: dict | None) -> str:
    if entry is None:
        return "—"
    return f"{entry['min_s']:.2f} ({entry['median_s']:.2f})"


def markdown(results: dict) -> str:
    machine = results["machine"]
    commands = results["commands"]
    thesis = results["thesis_script"]
    lines = [
        "## Command-line start-up, end to end (`benchmarks/cli_startup.py`)",
        "",
        f"_Generated on {machine['date']} by `.venv/bin/python benchmarks/cli_startup.py --markdown "
        "docs/benchmarks.md`; every number is in `benchmarks/results/cli_startup.json`. Do not edit between the "
        "markers; rerun the script._",
        "",
        f"**Machine.** {machine['cpu_model']}, {machine['cpu_count']} cores ({machine['cpus_available']} available, "
        f"shared with other jobs; load average {machine['load_average_start']} at the start, "
        f"{machine['load_average_end']} at the end), backend `{machine['backend']}`, JAX {machine['jax']}, "
        f"Python {machine['python']}. The run took {results['wall_time_s']:.0f} s.",
        "",
        "**Protocol.** Wall time of the whole subprocess (`.venv/bin/jaxprint ...`), "
        f"{results['runs_per_command']} runs per cell: **minimum** (median in brackets), in seconds. *Cold*: an "
        "empty `JAXPRINT_CACHE_DIR` for every run (first use: everything is compiled and cached); *warm*: the "
        "same command with the filled cache; *no cache*: `JAXPRINT_CACHE_DIR=off`, what every run cost before "
        "the persistent cache.",
        "",
        "| command | cold | warm | no cache |",
        "|---|---|---|---|",
    ]
    for entry in commands.values():
        lines.append(
            f"| {entry['description']} | {_seconds(entry.get('cold'))} | {_seconds(entry.get('warm'))} | "
            f"{_seconds(entry.get('off'))} |"
        )
    cy = commands["pipe_thesis_cy"]
    lines += [
        f"| the thesis's script, the same Carreau–Yasuda solve start to finish | — | "
        f"{thesis['quoted_end_to_end_s']:.2f} (quoted, not run here) | — |",
        "",
        f"The thesis's script was **not run here**: {thesis['reason']}; its {thesis['quoted_end_to_end_s']} s "
        f"is the figure quoted in {thesis['quoted_from']}. Against it, the warm `jaxprint pipe` on the same case "
        f"takes {cy['warm']['min_s'] / thesis['quoted_end_to_end_s']:.1f}× as long "
        f"({cy['warm']['min_s']:.2f} s against {thesis['quoted_end_to_end_s']} s), the first use "
        f"{cy['cold']['min_s'] / thesis['quoted_end_to_end_s']:.0f}×: for a one-off question a Python start-up "
        "that imports JAX cannot beat a NumPy script; inside Python (`pipe.solve` in a loop or a batch, the "
        "`pipe_accuracy` section) it is the other way round. The cache folder holds compiled XLA programs and "
        "pint's parsed unit definitions; deleting it is safe (`docs/cli.md`).",
        "",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    return _common.script_main(__doc__, SECTION, measure, markdown, argv)


if __name__ == "__main__":
    raise SystemExit(main())
