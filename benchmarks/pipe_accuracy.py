"""Accuracy against 40-digit references and cost per solve of ``jaxprint.pipe.solve``.

For each reference case of ``tests/oracles/pipe_reference.json`` (mpmath, 40 digits, independent of jaxprint)
this script measures

* the piecewise power-law method (thesis/pub1 algorithm, ``pipe.md`` §2) at P = 10 … 3000 intervals and the
  exact method (Gauss–Legendre in ln γ̇) at several (quadrature_order, panels) settings: relative errors of
  Q, u_max and γ̇_w, the median wall time of one jitted pressure-driven solve, and the time per solve inside a
  jitted ``vmap`` over a batch of pressure gradients; for the headline settings also the median of one solve
  called repeatedly in a warm loop;
* flow-rate-driven solves (safeguarded Newton on ln Q): relative error of G, Newton iterations, time (also in a
  warm loop);
* the empirical convergence order of the piecewise method (slope of log error against log P; ``pipe.md`` §6
  says about −2);
* the machine it ran on.

Timing protocol: every function is jitted and compiled once before timing; each call is synchronised with
``jax.block_until_ready``; all settings are timed round-robin (a few calls of each setting per round, over
several rounds) so that load from other jobs on a shared machine hits them alike, and the median is reported.
Two single-call times are reported. ``time_single`` is round-robin over every single-call job (a few calls of
one job, then the next job): each call runs a different executable from the call before, with the caches
(instructions, data, branch predictors) left by another solve — the cost of a solve amid other work.
``time_single_warm`` (headline settings on every pressure-driven case, and every flow-rate-driven row) is the
same jitted call repeated back to back, as in a user's Python loop: several rounds of consecutive calls per job
(one untimed call first, the job order rotated each round), the median and 10th percentile over all calls.
Single-solve times include JAX's dispatch of a jitted call (its floor, a trivial jitted function with the same
arguments, is reported as ``dispatch_floor_us``); batch times divide the time of one jitted ``vmap`` call by
the batch size (the batch returns Q, u_max, γ̇_w and the convergence flag, not the piecewise tables).

Usage::

    .venv/bin/python benchmarks/pipe_accuracy.py [--quick] [--output benchmarks/results/pipe_accuracy.json]
                                                 [--markdown docs/benchmarks.md] [--figure PATH]

``--markdown`` regenerates the section between ``<!-- pipe_accuracy:start -->`` and
``<!-- pipe_accuracy:end -->`` of that file (creating the file if needed) and writes the figure (default
``figures/pipe_accuracy.png`` next to the markdown file). ``--quick`` (fewer cases, settings and repeats)
finishes in well under a minute and is meant for a smoke test.
"""

from __future__ import annotations

import functools
import json
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)  # the pipe solver needs float64 (scripts, not the library, set it)

import _common  # noqa: E402  (benchmarks/_common.py: this folder is on sys.path)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jaxprint import pipe, rheology  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
#: the library sources this process imported (hashed at import; the library may change between runs)
LIBRARY_SOURCE_SHA256 = _common.library_source_hashes()
DEFAULT_REFERENCE = REPO / "tests" / "oracles" / "pipe_reference.json"
#: the section of docs/benchmarks.md this script regenerates (``jaxprint bench`` finds scripts by it)
SECTION = "pipe_accuracy"

#: pressure-driven cases (the pub3 case is driven by its reference pressure gradient here)
PRESSURE_CASES = (
    "fig2_simplified_cy",
    "chitosan_cy",
    "thesis_fig33_cross",
    "pub3_table1_alpha_0.75",
    "tutorial_cy",
)
#: quick mode: Carreau-Yasuda cases only, so that one compilation per setting serves them all
QUICK_PRESSURE_CASES = ("fig2_simplified_cy", "chitosan_cy", "tutorial_cy")
FLOW_RATE_CASES = (
    "tutorial_cy_flowrate",
    "pub3_table1_alpha_0",
    "pub3_table1_alpha_0.15",
    "pub3_table1_alpha_0.30",
    "pub3_table1_alpha_0.45",
    "pub3_table1_alpha_0.60",
    "pub3_table1_alpha_0.75",
)
QUICK_FLOW_RATE_CASES = ("tutorial_cy_flowrate",)

PIECEWISE_INTERVALS = (10, 30, 100, 300, 1000, 3000)
QUICK_PIECEWISE_INTERVALS = (10, 100, 1000)
#: (quadrature_order, panels); (20, 32) is the library default
EXACT_SETTINGS = ((8, 8), (10, 12), (12, 16), (16, 16), (16, 24), (20, 32), (24, 48))
QUICK_EXACT_SETTINGS = ((8, 8), (20, 32))
DEFAULT_EXACT = (20, 32)
FLOW_RATE_PIECEWISE_INTERVALS = (100, 1000)
QUICK_FLOW_RATE_PIECEWISE_INTERVALS = (100,)
#: the convergence order is fitted on P >= this (P = 10 is pre-asymptotic for the near-singular case)
CONVERGENCE_MIN_INTERVALS = 30
QUANTITIES = ("flow_rate", "u_max", "wall_shear_rate")
SYMBOLS = {"flow_rate": "Q", "u_max": "u_max", "wall_shear_rate": "γ̇_w", "pressure_gradient": "G"}
#: settings of the headline table (and of the plain-call timing, on one case each)
HEADLINE_KEYS = ("exact_q20_p32", "piecewise_P100", "piecewise_P1000")
EAGER_CASE = "tutorial_cy"
EAGER_FLOW_CASE = "tutorial_cy_flowrate"
#: smallest error drawn on the log axes (an error of exactly 0 is drawn here)
PLOT_ERROR_FLOOR = 1e-17

#: The thesis's published tool (Python/numpy, GPL), as published; it is not run here.
THESIS_TOOL = {
    "pressure_solve_s": 0.076,
    "pressure_solve_intervals": 100,
    "pressure_solve_relative_error": 3e-4,
    "flow_rate_solve_s": (8.0, 11.0),
    "note": "reference figures quoted from jaxprint issue #2 (not in the thesis text); the GPL tool is not run or re-timed here",
}


# ----------------------------------------------------------------------------------------------- references
def load_reference(path: Path, names) -> dict:
    """The named cases of the reference file, numbers converted to float64."""
    data = json.loads(Path(path).read_text())
    cases = data.get("cases", {})
    missing = [name for name in names if name not in cases]
    if missing:
        raise ValueError(f"{path}: reference case(s) {missing} missing; available: {sorted(cases)}")
    out = {}
    for name in names:
        case = cases[name]
        entry = {"model": dict(case["model"]), "driven_by": case["driven_by"]}
        for key in ("radius", "pressure_gradient", *QUANTITIES):
            entry[key] = float(case[key])
        out[name] = entry
    return out


def make_ink(model: dict) -> rheology.AbstractInk:
    """A jaxprint ink from a reference-file model entry."""
    kind = model["type"]
    p = {k: float(v) for k, v in model.items() if k != "type"}
    if kind == "CarreauYasuda":
        return rheology.CarreauYasuda(eta0=p["eta0"], eta_inf=p["eta_inf"], K=p["K"], a1=p["a1"], a2=p["a2"])
    if kind == "Cross":
        return rheology.Cross(eta0=p["eta0"], K=p["K"], alpha=p["alpha"], eta_inf=p.get("eta_inf", 0.0))
    raise ValueError(f"unknown model type {kind!r} in the reference file; valid: 'CarreauYasuda', 'Cross'")


def relative_error(value, reference) -> float:
    return float(abs(float(value) / reference - 1.0))


# ----------------------------------------------------------------------------------------------- kernels
def _options(setting: tuple) -> dict:
    """Keyword options of ``pipe.solve`` for a setting key ("piecewise", P) or ("exact", (order, panels))."""
    method, value = setting
    if method == "piecewise":
        return {"method": "piecewise", "intervals": int(value)}
    if method == "exact":
        order, panels = value
        return {"method": "exact", "quadrature_order": int(order), "panels": int(panels)}
    raise ValueError(f"unknown method {method!r}; valid: 'piecewise', 'exact'")


def _scalars(solution):
    """(Q, u_max, γ̇_w, converged, beyond_range) of a pressure-driven solve."""
    return (
        solution.flow_rate,
        solution.u_max,
        solution.wall_shear_rate,
        solution.converged,
        solution.beyond_range,
    )


@functools.partial(jax.jit, static_argnames=("setting",))
def solve_pressure_full(ink, radius, pressure_gradient, setting):
    """One pressure-driven solve returning the whole PipeSolution (``jax.jit(pipe.solve)``)."""
    return pipe.solve(ink, radius, pressure_gradient=pressure_gradient, **_options(setting))


@functools.partial(jax.jit, static_argnames=("setting",))
def solve_pressure(ink, radius, pressure_gradient, setting):
    """One pressure-driven solve returning the scalars of ``_scalars``, as each element of the batch."""
    return _scalars(
        pipe.solve(ink, radius, pressure_gradient=pressure_gradient, throw=False, **_options(setting))
    )


@functools.partial(jax.jit, static_argnames=("setting",))
def solve_flow_rate_full(ink, radius, flow_rate, setting):
    """One flow-rate-driven solve returning the whole PipeSolution."""
    return pipe.solve(ink, radius, flow_rate=flow_rate, **_options(setting))


def _flow_scalars(solution):
    """(G, Q, u_max, γ̇_w, iterations, converged) of a flow-rate-driven solve."""
    return (
        solution.pressure_gradient,
        solution.flow_rate,
        solution.u_max,
        solution.wall_shear_rate,
        solution.iterations,
        solution.converged,
    )


@functools.partial(jax.jit, static_argnames=("setting",))
def solve_flow_rate(ink, radius, flow_rate, setting):
    """One flow-rate-driven solve returning the scalars of ``_flow_scalars``."""
    return _flow_scalars(pipe.solve(ink, radius, flow_rate=flow_rate, throw=False, **_options(setting)))


@functools.partial(jax.jit, static_argnames=("setting",))
def solve_pressure_batch(ink, radius, pressure_gradients, setting):
    """A vmapped batch of pressure-driven solves; the scalars of ``_scalars`` per solve."""

    def one(g):
        return _scalars(pipe.solve(ink, radius, pressure_gradient=g, throw=False, **_options(setting)))

    return jax.vmap(one)(pressure_gradients)


@functools.partial(jax.jit, static_argnames=("setting",))
def solve_flow_rate_batch(ink, radius, flow_rates, setting):
    """A vmapped batch of flow-rate-driven solves; the scalars of ``_flow_scalars`` per solve."""

    def one(q):
        return _flow_scalars(pipe.solve(ink, radius, flow_rate=q, throw=False, **_options(setting)))

    return jax.vmap(one)(flow_rates)


@jax.jit
def dispatch_floor(ink, radius, pressure_gradient):
    """A trivial jitted function with the solver's arguments: the cost of one jitted call."""
    return radius * pressure_gradient


def setting_label(setting: tuple) -> str:
    method, value = setting
    if method == "piecewise":
        return f"piecewise P={value}"
    order, panels = value
    default = " (default)" if tuple(value) == DEFAULT_EXACT else ""
    return f"exact q={order}, panels={panels}{default}"


def setting_key(setting: tuple) -> str:
    method, value = setting
    return f"piecewise_P{value}" if method == "piecewise" else f"exact_q{value[0]}_p{value[1]}"


# ----------------------------------------------------------------------------------------------- timing
def time_round_robin(jobs: dict, rounds: int, calls_per_round: int, warmup: int = 0) -> dict:
    """Wall seconds of each call of each zero-argument job, interleaved over ``rounds`` rounds.

    Each round runs ``calls_per_round`` consecutive timed calls of each job, after ``warmup`` untimed ones.
    The order rotates each round so that drifting background load is spread over all jobs.
    """
    names = list(jobs)
    samples = {name: [] for name in names}
    for r in range(rounds):
        shift = r % len(names)
        for name in names[shift:] + names[:shift]:
            job = jobs[name]
            for _ in range(warmup):
                jax.block_until_ready(job())
            for _ in range(calls_per_round):
                start = time.perf_counter()
                jax.block_until_ready(job())
                samples[name].append(time.perf_counter() - start)
    return {name: np.asarray(values) for name, values in samples.items()}


def summarize(seconds: np.ndarray, per: int = 1, p10: bool = False) -> dict:
    """Median, quartiles and minimum (and the 10th percentile if ``p10``) in µs per solve (``per`` per call)."""
    us = seconds * 1e6 / per
    out = {"median_us": float(np.median(us))}
    if p10:
        out["p10_us"] = float(np.percentile(us, 10))
    out.update(
        q25_us=float(np.percentile(us, 25)),
        q75_us=float(np.percentile(us, 75)),
        min_us=float(np.min(us)),
        samples=int(us.size),
    )
    return out


# ----------------------------------------------------------------------------------------------- machine
MACHINE_KEYS = (
    *("cpu_model", "cpu_count", "cpus_available", "platform", "python", "jax", "jaxlib", "numpy", "backend"),
    *("devices", "x64", "xla_flags", "date", "equinox", "git", "jaxprint_version", "library_source_sha256"),
)


def machine_info() -> dict:
    return _common.machine_info(MACHINE_KEYS, library_source_sha256=LIBRARY_SOURCE_SHA256)


# ----------------------------------------------------------------------------------------------- benchmark
def benchmark_config(quick: bool) -> dict:
    if quick:
        return {
            "quick": True,
            "pressure_cases": QUICK_PRESSURE_CASES,
            "flow_rate_cases": QUICK_FLOW_RATE_CASES,
            "flow_rate_batch_cases": (),
            "time_full_solution": False,
            "time_eager": False,
            "piecewise_intervals": QUICK_PIECEWISE_INTERVALS,
            "exact_settings": QUICK_EXACT_SETTINGS,
            "flow_rate_piecewise_intervals": QUICK_FLOW_RATE_PIECEWISE_INTERVALS,
            "single_rounds": 5,
            "single_calls_per_round": 5,
            "warm_rounds": 5,
            "warm_calls_per_round": 6,
            "warm_warmup_calls_per_round": 1,
            "batch_rounds": 3,
            "eager_rounds": 0,
            "batch_size": 100,
            "flow_rate_batch_size": 100,
        }
    return {
        "quick": False,
        "pressure_cases": PRESSURE_CASES,
        "flow_rate_cases": FLOW_RATE_CASES,
        "flow_rate_batch_cases": ("tutorial_cy_flowrate", "pub3_table1_alpha_0.75"),
        "time_full_solution": True,
        "time_eager": True,
        "piecewise_intervals": PIECEWISE_INTERVALS,
        "exact_settings": EXACT_SETTINGS,
        "flow_rate_piecewise_intervals": FLOW_RATE_PIECEWISE_INTERVALS,
        "single_rounds": 15,
        "single_calls_per_round": 10,
        "warm_rounds": 5,
        "warm_calls_per_round": 40,
        "warm_warmup_calls_per_round": 1,
        "batch_rounds": 7,
        "eager_rounds": 3,
        "batch_size": 1000,
        "flow_rate_batch_size": 1000,
    }


def _first_call(fn, *args):
    """Compile and run once; returns (result, seconds incl. compilation)."""
    start = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    return out, time.perf_counter() - start


def _log(message: str, verbose: bool):
    if verbose:
        print(message, file=sys.stderr, flush=True)


def run_benchmark(config: dict, reference_path: Path = DEFAULT_REFERENCE, verbose: bool = True) -> dict:
    wall_start = time.perf_counter()
    load_start = _common.load_average()
    reference = load_reference(reference_path, (*config["pressure_cases"], *config["flow_rate_cases"]))
    settings = [("piecewise", p) for p in config["piecewise_intervals"]]
    settings += [("exact", tuple(s)) for s in config["exact_settings"]]
    flow_settings = [("exact", DEFAULT_EXACT)] + [
        ("piecewise", p) for p in config["flow_rate_piecewise_intervals"]
    ]
    grid = jnp.geomspace(0.1, 1.0, config["batch_size"])  # batch: 0.1…1 × the case's drive
    flow_grid = jnp.geomspace(0.1, 1.0, config["flow_rate_batch_size"])
    time_full, time_eager = config["time_full_solution"], config["time_eager"]

    # ---- accuracy (and compilation) of every pressure-driven setting
    pressure = {}
    single_jobs, warm_jobs, batch_jobs, eager_jobs = {}, {}, {}, {}
    for name in config["pressure_cases"]:
        case = reference[name]
        ink = make_ink(case["model"])
        radius = jnp.asarray(case["radius"])
        gradient = jnp.asarray(case["pressure_gradient"])
        gradients = gradient * grid
        rows = {}
        for setting in settings:
            key = setting_key(setting)
            args = (ink, radius, gradient, setting)
            scalars, compile_single = _first_call(solve_pressure, *args)
            batch, compile_batch = _first_call(solve_pressure_batch, ink, radius, gradients, setting)
            first_calls = {"single": compile_single, "batch": compile_batch}
            values = [float(v) for v in scalars[:3]]
            errors = {q: relative_error(v, case[q]) for q, v in zip(QUANTITIES, values, strict=True)}
            # the last batch element has the same drive as the single solve: the same numbers are expected
            difference = max(abs(float(batch[i][-1]) / v - 1.0) for i, v in enumerate(values))
            single_jobs[(name, key, "time_single")] = functools.partial(solve_pressure, *args)
            if key in HEADLINE_KEYS:
                warm_jobs[(name, key, "time_single_warm")] = single_jobs[(name, key, "time_single")]
            batch_jobs[(name, key, "time_batch")] = functools.partial(
                solve_pressure_batch, ink, radius, gradients, setting
            )
            if time_full:
                full, first_calls["full"] = _first_call(solve_pressure_full, *args)
                full_values = [float(getattr(full, q)) for q in QUANTITIES]
                difference = max(
                    difference, *(abs(f / v - 1.0) for f, v in zip(full_values, values, strict=True))
                )
                single_jobs[(name, key, "time_single_full")] = functools.partial(solve_pressure_full, *args)
            if time_eager and name == EAGER_CASE and key in HEADLINE_KEYS:
                eager_jobs[(name, key, "time_eager")] = functools.partial(_eager_pressure, *args)
            rows[key] = {
                "method": setting[0],
                "label": setting_label(setting),
                "intervals": setting[1] if setting[0] == "piecewise" else None,
                "quadrature_order": setting[1][0] if setting[0] == "exact" else None,
                "panels": setting[1][1] if setting[0] == "exact" else None,
                "values": dict(zip(QUANTITIES, values, strict=True)),
                "relative_error": errors,
                "max_relative_error": max(errors.values()),
                "converged": bool(scalars[3]),
                "beyond_range": bool(scalars[4]),
                "batch_all_converged": bool(np.all(np.asarray(batch[3]))),
                "single_batch_full_max_rel_difference": difference,
                "first_call_s": first_calls,
            }
            _log(
                f"  {name:24s} {setting_label(setting):34s} max rel err {rows[key]['max_relative_error']:.2e}"
                f"  (first calls {sum(first_calls.values()):.2f} s)",
                verbose,
            )
        _first_call(dispatch_floor, ink, radius, gradient)
        single_jobs[(name, "dispatch_floor", "time_single")] = functools.partial(
            dispatch_floor, ink, radius, gradient
        )
        pressure[name] = {
            "model": case["model"],
            "radius": case["radius"],
            "pressure_gradient": case["pressure_gradient"],
            "settings": rows,
        }

    # ---- accuracy of the flow-rate-driven solves
    flow = {}
    for name in config["flow_rate_cases"]:
        case = reference[name]
        ink = make_ink(case["model"])
        radius = jnp.asarray(case["radius"])
        target = jnp.asarray(case["flow_rate"])
        rows = {}
        for setting in flow_settings:
            key = setting_key(setting)
            args = (ink, radius, target, setting)
            (g, q, u_max, rate_w, iterations, converged), compile_single = _first_call(solve_flow_rate, *args)
            row = {
                "method": setting[0],
                "label": setting_label(setting),
                "pressure_gradient": float(g),
                "relative_error": {
                    "pressure_gradient": relative_error(g, case["pressure_gradient"]),
                    "u_max": relative_error(u_max, case["u_max"]),
                    "wall_shear_rate": relative_error(rate_w, case["wall_shear_rate"]),
                },
                "flow_rate_residual": relative_error(q, case["flow_rate"]),
                "iterations": int(iterations),
                "converged": bool(converged),
                "first_call_s": {"single": compile_single},
            }
            single_jobs[(name, key, "flow_time_single")] = functools.partial(solve_flow_rate, *args)
            warm_jobs[(name, key, "flow_time_single_warm")] = single_jobs[(name, key, "flow_time_single")]
            if time_full:
                _, row["first_call_s"]["full"] = _first_call(solve_flow_rate_full, *args)
                single_jobs[(name, key, "flow_time_single_full")] = functools.partial(
                    solve_flow_rate_full, *args
                )
            if name in config["flow_rate_batch_cases"]:
                targets = target * flow_grid
                batch, row["first_call_s"]["batch"] = _first_call(
                    solve_flow_rate_batch, ink, radius, targets, setting
                )
                row["batch_all_converged"] = bool(np.all(np.asarray(batch[5])))
                row["batch_iterations"] = {"min": int(np.min(batch[4])), "max": int(np.max(batch[4]))}
                batch_jobs[(name, key, "flow_time_batch")] = functools.partial(
                    solve_flow_rate_batch, ink, radius, targets, setting
                )
            if time_eager and name == EAGER_FLOW_CASE:
                eager_jobs[(name, key, "flow_time_eager")] = functools.partial(_eager_flow_rate, *args)
            rows[key] = row
            _log(
                f"  {name:24s} {setting_label(setting):34s} G rel err "
                f"{row['relative_error']['pressure_gradient']:.2e}  iterations {row['iterations']}",
                verbose,
            )
        flow[name] = {
            "model": case["model"],
            "radius": case["radius"],
            "flow_rate": case["flow_rate"],
            "settings": rows,
        }

    # ---- timing, round-robin within each group
    _log(f"timing {len(single_jobs)} single-call jobs ...", verbose)
    timed = time_round_robin(single_jobs, config["single_rounds"], config["single_calls_per_round"])
    _log(f"timing {len(warm_jobs)} single-call jobs in warm loops ...", verbose)
    timed.update(
        time_round_robin(
            warm_jobs,
            config["warm_rounds"],
            config["warm_calls_per_round"],
            warmup=config["warm_warmup_calls_per_round"],
        )
    )
    _log(f"timing {len(batch_jobs)} batch jobs ...", verbose)
    timed.update(time_round_robin(batch_jobs, config["batch_rounds"], 1))
    if eager_jobs:
        _log(f"timing {len(eager_jobs)} plain-call jobs ...", verbose)
        for job in eager_jobs.values():
            jax.block_until_ready(job())  # warm the op-by-op caches
        timed.update(time_round_robin(eager_jobs, config["eager_rounds"], 1))

    floors = {}
    for (name, key, field), seconds in timed.items():
        if key == "dispatch_floor":
            floors[name] = summarize(seconds)
            continue
        per = 1
        if field == "time_batch":
            per = config["batch_size"]
        elif field == "flow_time_batch":
            per = config["flow_rate_batch_size"]
        table = flow if field.startswith("flow_") else pressure
        warm = field.endswith("_warm")
        table[name]["settings"][key][field.removeprefix("flow_")] = summarize(seconds, per, p10=warm)

    results = {
        "benchmark": "pipe_accuracy",
        "description": "jaxprint.pipe.solve: relative error against 40-digit mpmath references and wall time "
        "per solve (median µs) for the piecewise and exact methods",
        "reference_file": _display_path(reference_path),
        "config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in config.items()},
        "machine": machine_info(),
        "timing_protocol": (
            "jit once, block_until_ready on every call, jobs timed round-robin over rounds, median of calls. "
            "time_single: one jitted call returning (Q, u_max, γ̇_w, converged, beyond_range) [flow rate: "
            "(G, Q, u_max, γ̇_w, iterations, converged)], each call after calls of other jobs (cold caches); "
            "time_single_warm (headline settings, every case; every flow-rate row): the same call repeated "
            "back to back (warm_rounds rounds of warm_calls_per_round consecutive calls per job after "
            "warm_warmup_calls_per_round untimed ones, order rotated each round; median and p10 over all "
            "calls), as in a user's loop; time_single_full: one jitted call returning the "
            "whole PipeSolution; time_batch: one jitted vmap over drives 0.1…1 × the case's drive, returning "
            "the same scalars, divided by the batch size; time_eager: a plain pipe.solve(...) call from "
            "Python (no user jax.jit; includes the library's input checks). All include JAX's dispatch; "
            "dispatch_floor_us is a trivial jitted function with the same arguments."
        ),
        "dispatch_floor_us": {name: f["median_us"] for name, f in floors.items()},
        "job_counts": {
            "single": len(single_jobs),
            "single_warm": len(warm_jobs),
            "batch": len(batch_jobs),
            "eager": len(eager_jobs),
        },
        "pressure_driven": pressure,
        "flow_rate_driven": flow,
    }
    results["machine"]["load_average_start"] = load_start
    results["machine"]["load_average_end"] = _common.load_average()
    results["convergence"] = convergence_order(pressure)
    results["summary"] = summary(results)
    results["wall_time_s"] = time.perf_counter() - wall_start
    return results


def _eager_pressure(ink, radius, pressure_gradient, setting):
    return _scalars(pipe.solve(ink, radius, pressure_gradient=pressure_gradient, **_options(setting)))


def _eager_flow_rate(ink, radius, flow_rate, setting):
    return _flow_scalars(pipe.solve(ink, radius, flow_rate=flow_rate, **_options(setting)))


def _display_path(path: Path) -> str:
    path = Path(path).resolve()
    return str(path.relative_to(REPO)) if path.is_relative_to(REPO) else str(path)


# ----------------------------------------------------------------------------------------------- analysis
def convergence_order(pressure: dict) -> dict:
    """Least-squares slope of log(relative error) against log(P), P >= CONVERGENCE_MIN_INTERVALS."""
    per_case = {}
    slopes = []
    for name, case in pressure.items():
        rows = [r for r in case["settings"].values() if r["method"] == "piecewise"]
        rows = sorted(rows, key=lambda r: r["intervals"])
        fit_rows = [r for r in rows if r["intervals"] >= CONVERGENCE_MIN_INTERVALS]
        if len(fit_rows) < 2:
            continue
        p = np.log([r["intervals"] for r in fit_rows])
        entry = {"intervals": [r["intervals"] for r in fit_rows]}
        for q in (*QUANTITIES, "max"):
            err = [r["max_relative_error"] if q == "max" else r["relative_error"][q] for r in fit_rows]
            err = np.maximum(np.asarray(err), PLOT_ERROR_FLOOR)
            slope = float(np.polyfit(p, np.log(err), 1)[0])
            local = [float(v) for v in np.diff(np.log(err)) / np.diff(p)]
            entry[q] = {"slope": slope, "local_slopes": local}
            if q != "max":
                slopes.append(slope)
        per_case[name] = entry
    return {
        "fit_range": f"P >= {CONVERGENCE_MIN_INTERVALS}",
        "per_case": per_case,
        "slope_mean": float(np.mean(slopes)) if slopes else None,
        "slope_min": float(np.min(slopes)) if slopes else None,
        "slope_max": float(np.max(slopes)) if slopes else None,
        "spec": "pipe.md §6: second order, slope -2 ± 0.2",
    }


def _median_of(rows, field, statistic="median_us"):
    """Median over ``rows`` of ``row[field][statistic]`` (None if no row has it)."""
    values = [r[field][statistic] for r in rows if field in r]
    return float(np.median(values)) if values else None


def _across_cases(pressure: dict, key: str) -> dict | None:
    """Worst and best max error over the cases, and the median over the cases of each median time."""
    rows = [case["settings"][key] for case in pressure.values() if key in case["settings"]]
    if not rows:
        return None
    return {
        "label": rows[0]["label"],
        "max_relative_error": max(r["max_relative_error"] for r in rows),
        "min_relative_error": min(r["max_relative_error"] for r in rows),
        "single_median_us": _median_of(rows, "time_single"),
        "single_warm_median_us": _median_of(rows, "time_single_warm"),
        "single_warm_p10_us": _median_of(rows, "time_single_warm", "p10_us"),
        "single_full_median_us": _median_of(rows, "time_single_full"),
        "batch_median_us": _median_of(rows, "time_batch"),
        "eager_median_us": _median_of(rows, "time_eager"),
    }


def _speedups(reference_us: float, entry: dict) -> dict:
    out = {}
    for field in ("single", "single_warm", "single_full", "batch", "eager"):
        t = entry.get(f"{field}_median_us")
        if t:
            out[field] = reference_us / t
    return out


def summary(results: dict) -> dict:
    pressure, flow = results["pressure_driven"], results["flow_rate_driven"]
    keys = list(next(iter(pressure.values()))["settings"])
    per_setting = {key: _across_cases(pressure, key) for key in keys}
    published_us = THESIS_TOOL["pressure_solve_s"] * 1e6
    headline = {
        key: {**per_setting[key], "speedup_vs_published": _speedups(published_us, per_setting[key])}
        for key in HEADLINE_KEYS
        if key in per_setting
    }
    # cheapest setting (median single time) whose worst error over all cases is at most the published error
    eligible = [
        (s["single_median_us"], key)
        for key, s in per_setting.items()
        if s["max_relative_error"] <= THESIS_TOOL["pressure_solve_relative_error"]
    ]
    matched = None
    if eligible:
        _, key = min(eligible)
        matched = {
            "setting": key,
            **per_setting[key],
            "speedup_vs_published": _speedups(published_us, per_setting[key]),
        }
    flow_summary = {}
    flow_keys = list(next(iter(flow.values()))["settings"]) if flow else []
    lo, hi = (t * 1e6 for t in THESIS_TOOL["flow_rate_solve_s"])
    for key in flow_keys:
        rows = [case["settings"][key] for case in flow.values()]
        entry = {
            "label": rows[0]["label"],
            "max_pressure_gradient_error": max(r["relative_error"]["pressure_gradient"] for r in rows),
            "iterations_min": min(r["iterations"] for r in rows),
            "iterations_max": max(r["iterations"] for r in rows),
            "single_median_us": _median_of(rows, "time_single"),
            "single_warm_median_us": _median_of(rows, "time_single_warm"),
            "single_warm_p10_us": _median_of(rows, "time_single_warm", "p10_us"),
            "single_full_median_us": _median_of(rows, "time_single_full"),
            "batch_median_us": _median_of(rows, "time_batch"),
            "eager_median_us": _median_of(rows, "time_eager"),
        }
        fast, slow = _speedups(lo, entry), _speedups(hi, entry)
        entry["speedup_vs_published"] = {f: [fast[f], slow[f]] for f in fast}
        flow_summary[key] = entry
    return {
        "thesis_tool_published": THESIS_TOOL,
        "per_setting": per_setting,
        "headline": headline,
        "matched_accuracy": matched,
        "flow_rate": flow_summary,
        "convergence_slope_mean": results["convergence"]["slope_mean"],
        "note": "times are medians over cases of per-case medians (single_warm_p10_us: median over cases of "
        "per-case 10th percentiles); errors are worst (max) and best (min) "
        "over "
        "cases of the max relative error of Q, u_max, γ̇_w (pressure-driven) or of G (flow-rate)",
    }


# ----------------------------------------------------------------------------------------------- outputs
def _err(value: float) -> str:
    return f"{value:.1e}"


def _us(value: float | None) -> str:
    if value is None:
        return "—"
    if value >= 100:
        return f"{value:,.0f}"
    if value >= 10:
        return f"{value:.1f}"
    return f"{value:.2f}"


def _ratio(value: float) -> str:
    return f"{value:,.0f}×" if value >= 10 else f"{value:.1f}×"


def write_figure(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pressure = results["pressure_driven"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4), sharey=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    batch = results["config"]["batch_size"]
    published = THESIS_TOOL["pressure_solve_s"] * 1e6
    for ax, which, title in (
        (axes[0], "time_single", "one jitted solve"),
        (axes[1], "time_batch", f"per solve in a vmapped batch of {batch}"),
    ):
        for i, (name, case) in enumerate(pressure.items()):
            color = colors[i % len(colors)]
            for method, marker, style in (("piecewise", "o", "-"), ("exact", "s", "--")):
                rows = [r for r in case["settings"].values() if r["method"] == method]
                x = [r[which]["median_us"] for r in rows]
                y = [max(r["max_relative_error"], PLOT_ERROR_FLOOR) for r in rows]
                ax.plot(
                    x,
                    y,
                    style,
                    marker=marker,
                    color=color,
                    ms=4,
                    lw=1,
                    label=f"{name}, {method}" if which == "time_single" else None,
                )
                if method == "piecewise" and i == 0:
                    for r, xx, yy in zip(rows, x, y, strict=True):
                        ax.annotate(
                            f"P={r['intervals']}",
                            (xx, yy),
                            textcoords="offset points",
                            xytext=(4, 3),
                            fontsize=7,
                            color=color,
                        )
        if which == "time_single" and EAGER_CASE in pressure:
            rows = [r for r in pressure[EAGER_CASE]["settings"].values() if "time_eager" in r]
            for r in rows:
                marker = "o" if r["method"] == "piecewise" else "s"
                ax.plot(
                    r["time_eager"]["median_us"],
                    max(r["max_relative_error"], PLOT_ERROR_FLOOR),
                    marker,
                    mfc="none",
                    mec="k",
                    ms=6,
                )
            if rows:
                ax.plot([], [], "o", mfc="none", mec="k", label=f"{EAGER_CASE}, plain pipe.solve call")
        ax.plot(
            [published],
            [THESIS_TOOL["pressure_solve_relative_error"]],
            "k*",
            ms=10,
            label="thesis tool, P=100 (published)" if which == "time_single" else None,
        )
        ax.axhline(np.finfo(float).eps, color="0.6", lw=0.8, ls=":")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall time per pressure-driven solve [µs]")
        ax.set_title(title, fontsize=10)
        ax.grid(True, which="major", alpha=0.3)
    axes[0].set_ylabel("max relative error of Q, u_max, γ̇_w")
    fig.legend(loc="center left", bbox_to_anchor=(0.995, 0.5), fontsize=7, frameon=False)
    machine = results["machine"]
    fig.suptitle(
        f"jaxprint.pipe: piecewise (circles, P = intervals) vs exact (squares) — {machine['cpu_model']}, "
        f"{machine['backend']}, JAX {machine['jax']}",
        fontsize=9,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130, bbox_inches="tight")
    plt.close(fig)


def observations(results: dict) -> list[str]:
    """Plain statements derived from the numbers (regenerated with them)."""
    notes = []
    pressure = results["pressure_driven"]
    per = results["summary"]["per_setting"]
    exact = [(k, s) for k, s in per.items() if k.startswith("exact")]
    machine_precision = [k for k, s in exact if s["max_relative_error"] <= 1e-13]
    if machine_precision:
        cheapest = min(machine_precision, key=lambda k: per[k]["batch_median_us"])
        notes.append(
            f"The cheapest exact setting within 1e-13 of every reference is {per[cheapest]['label']} "
            f"({_us(per[cheapest]['batch_median_us'])} µs per solve in batch)."
        )
    for key, s in exact:
        if s["max_relative_error"] > 1e-13:
            worst = max(pressure, key=lambda n: pressure[n]["settings"][key]["max_relative_error"])
            row = pressure[worst]["settings"][key]
            quantity = max(row["relative_error"], key=row["relative_error"].get)
            notes.append(
                f"{s['label']}: worst case {worst}, max relative error {_err(s['max_relative_error'])} "
                f"(in {SYMBOLS[quantity]})."
            )
    floor = results["dispatch_floor_us"]
    if floor:
        f = float(np.median(list(floor.values())))
        note = f"A trivial jitted call with the same arguments takes {_us(f)} µs here."
        full = [
            s["single_full_median_us"] - s["single_median_us"]
            for s in per.values()
            if s["single_full_median_us"]
        ]
        if full:
            note += (
                " Returning the whole `PipeSolution` from a jitted call instead of five scalars adds a "
                f"median {_us(float(np.median(full)))} µs per call (one output buffer per leaf), which is "
                "more than the arithmetic of the cheap settings (the batch column)."
            )
        notes.append(note)
    for name, case in pressure.items():
        rows = sorted(
            (r for r in case["settings"].values() if r["method"] == "piecewise"), key=lambda r: r["intervals"]
        )
        beyond = [r["intervals"] for r in rows if r["beyond_range"]]
        if beyond:
            notes.append(f"{name}: γ̇_w lies outside shear_rate_range for P = {beyond}.")
        bad = [
            r["label"]
            for r in case["settings"].values()
            if not r["converged"] or not r["batch_all_converged"]
        ]
        if bad:
            notes.append(f"{name}: not converged for {bad}.")
    conv = results["convergence"]["per_case"]
    irregular = [
        f"{name} ({c['wall_shear_rate']['slope']:.2f})"
        for name, c in conv.items()
        if abs(c["wall_shear_rate"]["slope"] + 2) > 0.2 and abs(c["flow_rate"]["slope"] + 2) <= 0.2
    ]
    if irregular:
        notes.append(
            "The γ̇_w error of the piecewise method converges irregularly in "
            + ", ".join(irregular)
            + " while Q and u_max converge at second order: γ̇_w is read off one interval, and where the "
            "wall falls inside its interval changes with P (the interpolation is exact at the bounds)."
        )
    scaling = []
    for low, high, factor in (
        ("piecewise_P300", "piecewise_P3000", "10× the intervals"),
        ("exact_q20_p32", "exact_q24_p48", "1.8× the nodes"),
    ):
        if low in per and high in per:
            scaling.append(
                f"{per[low]['label']} → {per[high]['label']} ({factor}): "
                f"{per[high]['batch_median_us'] / per[low]['batch_median_us']:.1f}× in batch, "
                f"{per[high]['single_median_us'] / per[low]['single_median_us']:.1f}× single"
            )
    if scaling:
        notes.append(
            "Cost growth (median over cases): "
            + "; ".join(scaling)
            + ". In a batch the per-solve cost of the fine settings grows faster than the work, probably "
            "because the working set of the whole batch leaves the cache; single solves grow slower than the "
            "work because dispatch dominates them."
        )
    flow = results["flow_rate_driven"]
    many = [
        f"{name}, {row['label']}: {row['iterations']}"
        for name, case in flow.items()
        for row in case["settings"].values()
        if row["iterations"] > 10
    ]
    if many:
        notes.append("Flow-rate solves with more than 10 iterations: " + "; ".join(many) + ".")
    return notes


def _speed(entry: dict, field: str) -> str:
    value = entry["speedup_vs_published"].get(field)
    if value is None:
        return "—"
    if isinstance(value, list):
        return f"{_ratio(value[0])}–{_ratio(value[1])}"
    return _ratio(value)


def _eager_clause(entry: dict) -> str:
    if not entry.get("eager_median_us"):
        return ""
    return f"; as a plain `pipe.solve` call {_ms(entry['eager_median_us'])} ms ({_speed(entry, 'eager')})"


def _warm_clause(entry: dict | None) -> str:
    """ ", X µs in a warm loop (N×)" where the warm-loop time was measured (absent from older results)."""
    if not entry or not entry.get("single_warm_median_us"):
        return ""
    return f", {_us(entry['single_warm_median_us'])} µs in a warm loop ({_speed(entry, 'single_warm')})"


def _protocol_single(results: dict) -> str:
    """The protocol sentences on the two single-call times (round-robin and warm loop)."""
    cfg = results["config"]
    jobs = results.get("job_counts", {})
    count = f" {jobs['single']}" if jobs.get("single") else ""
    text = (
        "*Single*: one jitted pressure-driven call returning (Q, u_max, γ̇_w, status), timed round-robin "
        f"over all{count} single-call jobs (a few calls of one job, then the next), so each call runs a "
        "different executable from the call before and starts with the caches and branch predictors left by "
        "another solve: the cost of one solve amid other work. "
    )
    if "warm_rounds" not in cfg:
        return text + "*Single (warm loop)* was not measured in this run (—). "
    rounds, calls = cfg["warm_rounds"], cfg["warm_calls_per_round"]
    warmup = cfg.get("warm_warmup_calls_per_round", 0)
    return text + (
        "*Single (warm loop)*: the same jitted call repeated back to back, which is what a user calling one "
        "jitted solve in a Python loop sees; measured for the headline settings on every case and for every "
        f"flow-rate-driven row, in {rounds} rounds of {calls} consecutive calls per job"
        + (f" (after {warmup} untimed call{'s' if warmup != 1 else ''})" if warmup else "")
        + f", the job order rotated each round, median over all {rounds * calls} calls per job (10th "
        "percentiles are in the JSON). The two single times run the same arithmetic; they differ in what "
        "ran just before. "
    )


def _median(row: dict, field: str) -> float | None:
    return row[field]["median_us"] if field in row else None


def _ms(us: float | None) -> str:
    return "—" if us is None else f"{us / 1e3:.1f}"


def markdown_section(results: dict, figure_link: str | None) -> str:
    m = results["machine"]
    s = results["summary"]
    conv = results["convergence"]
    cfg = results["config"]
    batch, flow_batch = cfg["batch_size"], cfg["flow_rate_batch_size"]
    published = THESIS_TOOL
    p_ms = published["pressure_solve_s"] * 1e3
    p_intervals, p_error = published["pressure_solve_intervals"], published["pressure_solve_relative_error"]
    q_lo, q_hi = published["flow_rate_solve_s"]
    lines = [
        "## Pipe solver: accuracy and cost (`benchmarks/pipe_accuracy.py`)",
        "",
        _common.generated_note(SECTION, m["date"], cfg["quick"]),
        "",
        f"**Machine.** {m['cpu_model']}, {m['cpu_count']} cores ({m['cpus_available']} available, shared "
        f"with other jobs; load average {m['load_average_start']} at the start, {m['load_average_end']} at "
        "the end), "
        f"backend `{m['backend']}`, JAX {m['jax']} / jaxlib {m['jaxlib']}, float64. "
        f"The run took {results['wall_time_s']:.0f} s.",
        "",
        "**Protocol.** Errors are relative to the 40-digit mpmath references in "
        f"`{results['reference_file']}`; *max error* is the largest relative error of Q, u_max and γ̇_w. "
        "Every "
        "function is jitted and compiled once, every call is synchronised with `block_until_ready`, and all "
        "jobs are timed round-robin over several rounds so that background load affects them alike; medians "
        "are reported; absolute times on a loaded machine vary between runs, so compare settings within one "
        "run. " + _protocol_single(results) + "*Full*: the same call returning the whole `PipeSolution`. "
        f"*In batch*: one jitted `vmap` over {batch} pressure gradients (0.1…1 × the case's G) divided by "
        f"{batch}. *Plain call*: `pipe.solve(...)` called from Python without `jax.jit` (input checks "
        f"included) on case `{EAGER_CASE}`. Summary rows give the worst "
        "error over the cases and the median time over the cases. The piecewise method uses "
        "`shear_rate_range=(1e-6, 1e6)` (12 decades) and *P* power-law intervals.",
        "",
        "### Headline",
        "",
        "| setting | max error (worst case) | µs, single | µs, single (warm loop) | µs, full "
        f"| µs per solve in batch | ms, plain call | speed-up vs {p_ms:.0f} ms: single | single (warm loop) "
        "| in batch |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for h in s["headline"].values():
        lines.append(
            f"| {h['label']} | {_err(h['max_relative_error'])} | {_us(h['single_median_us'])} | "
            f"{_us(h.get('single_warm_median_us'))} | "
            f"{_us(h['single_full_median_us'])} | {_us(h['batch_median_us'])} | "
            f"{_ms(h['eager_median_us'])} | {_speed(h, 'single')} | {_speed(h, 'single_warm')} | "
            f"{_speed(h, 'batch')} |"
        )
    lines += [
        "",
        "### Comparison with the thesis's published tool",
        "",
        "The thesis's Python tool (the reference implementation of the piecewise algorithm) is quoted in "
        "jaxprint's foundation issue (#2) "
        f"with a cost of about {p_ms:.0f} ms per pressure-driven solve at {p_intervals} intervals, with a "
        f"relative error of about {p_error:.0e}, and "
        f"{q_lo:.0f}–{q_hi:.0f} s per flow-rate-driven solve (bisection on G, each step a full solve). "
        "**These reference figures are quoted from the issue (they are not in the thesis text we have); the "
        "tool is GPL-licensed and was not run or re-timed here.** "
        "The ratios below therefore compare a measurement on this machine with a number from other hardware "
        "and are indicative only.",
        "",
    ]
    pw = s["headline"].get("piecewise_P100")
    ex = s["headline"].get("exact_q20_p32")
    if pw:
        lines.append(
            f"* Same algorithm, P = 100: {_us(pw['single_median_us'])} µs per jitted solve round-robin "
            f"({_speed(pw, 'single')} faster){_warm_clause(pw)}, {_us(pw['batch_median_us'])} µs per solve "
            "in a batch "
            f"({_speed(pw, 'batch')}){_eager_clause(pw)}. Its error is {_err(pw['min_relative_error'])}–"
            f"{_err(pw['max_relative_error'])} depending on the case."
        )
    if ex:
        lines.append(
            f"* Exact method, default setting: max error {_err(ex['max_relative_error'])} in "
            f"{_us(ex['single_median_us'])} µs per jitted solve round-robin ({_speed(ex, 'single')} faster)"
            f"{_warm_clause(ex)}, "
            f"{_us(ex['batch_median_us'])} µs per solve in a batch ({_speed(ex, 'batch')})"
            f"{_eager_clause(ex)}."
        )
    if s["matched_accuracy"]:
        ma = s["matched_accuracy"]
        lines.append(
            f"* Cheapest setting with max error ≤ {published['pressure_solve_relative_error']:.0e} on "
            f"every case: {ma['label']} (max error {_err(ma['max_relative_error'])}, "
            f"{_us(ma['single_median_us'])} µs single, {_speed(ma, 'single')}{_warm_clause(ma)}; "
            f"{_us(ma['batch_median_us'])} µs in batch, {_speed(ma, 'batch')})."
        )
    for f in s["flow_rate"].values():
        its = (
            f"{f['iterations_min']}"
            if f["iterations_min"] == f["iterations_max"]
            else f"{f['iterations_min']}–{f['iterations_max']}"
        )
        lines.append(
            f"* Flow-rate-driven, {f['label']}: {_us(f['single_median_us'])} µs per jitted solve round-robin "
            f"({its} Newton iterations; {_speed(f, 'single')} faster than {q_lo:.0f}–{q_hi:.0f} s)"
            + _warm_clause(f)
            + (f", {_us(f['batch_median_us'])} µs per solve in a batch" if f["batch_median_us"] else "")
            + f"{_eager_clause(f)}. G error ≤ {_err(f['max_pressure_gradient_error'])}."
        )
    lines += [
        "",
        "### Flow-rate-driven solves",
        "",
        "Safeguarded Newton on ln Q(ln β); *iterations* is `solution.iterations` (it counts the two closing "
        "Newton steps). Errors are against the 40-digit reference, so for the piecewise method they are the "
        f"discretisation error of P intervals. The batch is a `vmap` over {flow_batch} flow rates "
        "(0.1…1 × the case's Q); a vmapped `while_loop` runs until its slowest member converges.",
        "",
        "| case | setting | G error | u_max error | γ̇_w error | iterations | µs, single | "
        "µs, single (warm loop) | µs, full | µs per solve in batch |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, case in results["flow_rate_driven"].items():
        for row in case["settings"].values():
            e = row["relative_error"]
            lines.append(
                f"| {name} | {row['label']} | {_err(e['pressure_gradient'])} | {_err(e['u_max'])} | "
                f"{_err(e['wall_shear_rate'])} | {row['iterations']} | "
                f"{_us(_median(row, 'time_single'))} | {_us(_median(row, 'time_single_warm'))} | "
                f"{_us(_median(row, 'time_single_full'))} | {_us(_median(row, 'time_batch'))} |"
            )
    lines += [
        "",
        "### Convergence order of the piecewise method",
        "",
        f"Least-squares slope of log(relative error) against log P over {conv['fit_range']} (`pipe.md` §6 "
        f"expects −2 ± 0.2). Mean slope over cases and quantities **{conv['slope_mean']:.2f}** (range "
        f"{conv['slope_min']:.2f} … {conv['slope_max']:.2f}).",
        "",
        "| case | Q | u_max | γ̇_w | max error | local slopes of the max error |",
        "|---|---|---|---|---|---|",
    ]
    for name, c in conv["per_case"].items():
        local = ", ".join(f"{v:.2f}" for v in c["max"]["local_slopes"])
        lines.append(
            f"| {name} | {c['flow_rate']['slope']:.2f} | {c['u_max']['slope']:.2f} | "
            f"{c['wall_shear_rate']['slope']:.2f} | {c['max']['slope']:.2f} | {local} |"
        )
    lines += ["", "### Accuracy against time, per case", ""]
    if figure_link:
        lines += [
            f"![max relative error against time per solve, piecewise and exact methods]({figure_link})",
            "",
        ]
    for name, case in results["pressure_driven"].items():
        model = case["model"]
        params = ", ".join(f"{k}={float(v):g}" for k, v in model.items() if k != "type")
        lines += [
            f"**{name}**: {model['type']}({params}), A = {case['radius']:g} m, "
            f"G = {case['pressure_gradient']:.4g} Pa/m",
            "",
            "| setting | Q error | u_max error | γ̇_w error | µs, single (IQR) | µs, full "
            "| µs per solve in batch |",
            "|---|---|---|---|---|---|---|",
        ]
        for row in case["settings"].values():
            e = row["relative_error"]
            t = row["time_single"]
            lines.append(
                f"| {row['label']} | {_err(e['flow_rate'])} | {_err(e['u_max'])} | "
                f"{_err(e['wall_shear_rate'])} | {_us(t['median_us'])} ({_us(t['q25_us'])}–"
                f"{_us(t['q75_us'])}) | {_us(_median(row, 'time_single_full'))} | "
                f"{_us(_median(row, 'time_batch'))} |"
            )
        lines.append("")
    notes = observations(results)
    if notes:
        lines += ["### Observations", ""] + [f"* {n}" for n in notes] + [""]
    return "\n".join(lines).rstrip() + "\n"


def console_summary(results: dict):
    """The lines printed after a run: the headline settings, the flow-rate rows, the convergence slope."""
    s = results["summary"]
    for h in s["headline"].values():
        yield (
            f"  {h['label']:32s} max err {h['max_relative_error']:.1e}  "
            f"single {h['single_median_us']:7.1f} µs  warm {_us(h.get('single_warm_median_us')):>6s} µs  "
            f"batch {h['batch_median_us']:7.2f} µs/solve  "
            f"vs 76 ms: {h['speedup_vs_published']['single']:.0f}×"
        )
    for f in s["flow_rate"].values():
        yield (
            f"  flow rate, {f['label']:32s} {f['single_median_us']:7.1f} µs  "
            f"warm {_us(f.get('single_warm_median_us')):>6s} µs, iterations "
            f"{f['iterations_min']}–{f['iterations_max']}, G err ≤ {f['max_pressure_gradient_error']:.1e}"
        )
    yield f"  piecewise convergence slope {results['convergence']['slope_mean']:.2f}"


def main(argv=None) -> int:
    parser = _common.argument_parser(
        __doc__, SECTION, quick="fewer cases, settings and repeats (< 60 s)", figure=True, quiet=True
    )
    parser.add_argument("--reference", type=Path, default=DEFAULT_REFERENCE, help="reference JSON file")
    args = parser.parse_args(argv)
    _common.measure_or_load(
        args,
        SECTION,
        lambda: run_benchmark(benchmark_config(args.quick), args.reference, verbose=not args.quiet),
        markdown_section,
        figure=write_figure,
        summary=console_summary,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
