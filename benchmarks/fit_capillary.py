"""Cost of a capillary-rheometry fit: ``jaxprint.fit.capillary.fit`` against a plain SciPy least-squares fit.

The data set is the bundled synthetic one (``examples/alginate_capillary_synthetic.csv``: Cross ink, 21G needle,
10 pressures, 3 % noise). Both sides fit the Cross model (η0, K, α) with the same forward model — the exact
pipe solver ``pipe.solve`` vmapped over the 10 points and jitted — the same log residuals
ln Q_model − ln Q_i, the same unconstrained parameters (ln η0, ln K, logit α) and the same starting point
(``capillary.initial_guess``):

* **jaxprint**: ``capillary.fit`` — its MINPACK-style scaled trust-region Levenberg–Marquardt
  (``_least_squares.ScaledLevenbergMarquardt``, an optimistix solver) compiled into one XLA program, with the
  Jacobian from forward-mode autodiff through the solver; the time is the *complete* fit (input checks,
  optimisation, covariance, t intervals, information criteria, identifiability checks, wall shear rates).
  For reference, the same compiled solve with optimistix's own ``LevenbergMarquardt`` (rtol 1e-8, atol 1e-10:
  what ``capillary.fit`` used before) is timed too.
* **SciPy**: ``scipy.optimize.least_squares`` calling the jitted forward model from Python, with a
  finite-difference Jacobian (``"2-point"``): ``method="lm"`` (MINPACK, what pub1 used) at SciPy's default
  tolerances and at tight ones (1e-10, close to jaxprint's rtol), and ``method="trf"`` at the defaults; the
  timed call includes the covariance from the returned Jacobian. A fourth variant, ``lm`` with the jitted
  autodiff Jacobian, separates the effect of the Jacobian from that of the optimiser.

Counted per fit: optimiser iterations (steps), evaluations of the forward model (all 10 points at once) and,
for jaxprint, Jacobian–vector products (each a forward-mode pass through the solver). jaxprint's counts come
from a run of the same fit with a ``jax.debug.callback`` tap on the parameters (timing uses the untapped fit);
SciPy's from a Python counter around the forward model (so finite-difference evaluations are included).

Timing protocol: everything is compiled first (the time of the first jaxprint fit in the process, compilation
included, is reported separately); then all variants run round-robin for several rounds, each call complete
and synchronised; medians and interquartile ranges are reported. The machine is shared, so absolute times
vary between runs: compare the ratios within one run.

Usage::

    .venv/bin/python benchmarks/fit_capillary.py [--quick] [--output PATH] [--markdown docs/benchmarks.md]

Writes ``benchmarks/results/fit_capillary.json`` (``fit_capillary_quick.json`` with ``--quick``, < 30 s);
``--markdown`` regenerates the section between ``<!-- fit_capillary:start -->`` and
``<!-- fit_capillary:end -->`` of that file; ``--from-results FILE --markdown ...`` re-renders it without
measuring.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)  # the pipe solver needs float64 (scripts, not the library, set it)

import _common  # noqa: E402  (benchmarks/_common.py: this folder is on sys.path)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import scipy  # noqa: E402
import scipy.optimize  # noqa: E402

from jaxprint import io, pipe, rheology  # noqa: E402
from jaxprint.fit import _least_squares, capillary  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
_DEFAULTS = (
    _least_squares.DEFAULT_FTOL,
    _least_squares.DEFAULT_XTOL,
    _least_squares.DEFAULT_GTOL,
    _least_squares.DEFAULT_MAX_STEPS,
)
DATA = REPO / "examples" / "alginate_capillary_synthetic.csv"
DENSITY = 1000.0  # kg/m^3, as the CSV header says
RADIUS, LENGTH = 275.5e-6, 28e-3
DEFAULT_OUTPUT = REPO / "benchmarks" / "results" / "fit_capillary.json"
DEFAULT_QUICK_OUTPUT = REPO / "benchmarks" / "results" / "fit_capillary_quick.json"
#: the section of docs/benchmarks.md this script regenerates (``jaxprint bench`` finds scripts by it)
SECTION = "fit_capillary"
PARAMETERS = capillary.MODELS["cross"]  # ln η0, ln K, logit α on (0, 1)
NAMES = tuple(p.name for p in PARAMETERS)
TIGHT = 1e-10


# ----------------------------------------------------------------------------------------------- data


def load_data() -> dict:
    table = io.read_capillary_csv(DATA)
    q = table.mass_flow_rate / DENSITY
    return {"pressure_drop": table.pressure_drop, "flow_rate": q, "radius": RADIUS, "length": LENGTH}


def jaxprint_fit(data):
    return capillary.fit(
        data["pressure_drop"], data["flow_rate"], radius=data["radius"], length=data["length"]
    )


# ----------------------------------------------------------------------------------------------- counting


_COUNTS = {"residual": 0, "jvp": 0}


def _bump(kind):
    def callback(*_):
        _COUNTS[kind] += 1

    return callback


@jax.custom_jvp
def _tap(x):
    jax.debug.callback(_bump("residual"), x)
    return x


@_tap.defjvp
def _tap_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    jax.debug.callback(_bump("residual"), x)
    jax.debug.callback(_bump("jvp"), dx)  # once per tangent direction (vmapped JVPs are unrolled)
    return x, dx


_PLAIN_RESIDUAL = capillary._residual_function("cross", "log", False)


def _counted_residual(theta, d):
    values = _tap(jnp.stack([theta[n] for n in NAMES]))
    return _PLAIN_RESIDUAL({n: values[i] for i, n in enumerate(NAMES)}, d)


def count_jaxprint(data, reference) -> dict:
    """Steps, forward-model evaluations and JVPs of the jaxprint fit (same problem, tapped parameters)."""
    start = capillary.initial_guess(
        "cross",
        capillary._prepare(
            data["pressure_drop"], data["flow_rate"], None, None, data["radius"], data["length"], None
        ),
    )
    arrays = {
        "pressure_drop": jnp.asarray(data["pressure_drop"]),
        "flow_rate": jnp.asarray(data["flow_rate"]),
        "radius": jnp.broadcast_to(jnp.asarray(data["radius"]), data["pressure_drop"].shape),
        "length": jnp.broadcast_to(jnp.asarray(data["length"]), data["pressure_drop"].shape),
        "scale": jnp.asarray(float(np.exp(np.mean(np.log(data["flow_rate"]))))),
    }
    _, solve, _ = _least_squares._compiled(_counted_residual, PARAMETERS, *_DEFAULTS)
    z0 = jnp.asarray([p.to_unconstrained(float(start[p.name])) for p in PARAMETERS])
    jax.block_until_ready(solve(z0, arrays))  # compile (the callbacks of this call are discarded)
    _COUNTS.update(residual=0, jvp=0)
    solution = jax.block_until_ready(solve(z0, arrays))
    z, steps = solution.z, solution.steps
    jax.effects_barrier()
    theta = {p.name: float(p.to_physical(z[i])) for i, p in enumerate(PARAMETERS)}
    return {
        "iterations": int(steps),
        "model_evaluations": _COUNTS["residual"],
        "jacobian_vector_products": _COUNTS["jvp"],
        "same_optimum_as_timed_fit": all(abs(theta[n] / reference.params[n] - 1) < 1e-10 for n in NAMES),
        "after_optimiser": "none for the covariance (the residual and Jacobian at the optimum come from the "
        "solver's state), one batch of wall shear rates",
    }


# ----------------------------------------------------------------------------------------------- SciPy


@jax.jit
def _log_flow_rate(z, gradient, radius):
    """ln Q of each point for unconstrained z = (ln η0, ln K, logit α): the jitted vmapped pipe.solve."""
    ink = rheology.Cross(eta0=jnp.exp(z[0]), K=jnp.exp(z[1]), alpha=jax.nn.sigmoid(z[2]))
    solve = jax.vmap(lambda g, a: pipe.solve(ink, a, pressure_gradient=g, throw=False).flow_rate)
    return jnp.log(solve(gradient, radius))


_log_flow_rate_jacobian = jax.jit(jax.jacfwd(_log_flow_rate))


def _optimistix_lm_solve():
    """Jitted optimistix ``LevenbergMarquardt`` solve of the same residual (the optimiser jaxprint used before):
    returns (z, steps)."""
    import optimistix as optx

    def residual(z, args):
        return _PLAIN_RESIDUAL(_least_squares._physical(PARAMETERS, z), args)

    @jax.jit
    def solve(z0, args):
        solver = optx.LevenbergMarquardt(rtol=1e-8, atol=1e-10)
        sol = optx.least_squares(residual, solver, z0, args=args, max_steps=200, throw=False)
        return sol.value, sol.stats["num_steps"]

    return solve


class ScipyProblem:
    """The same log-residual problem for scipy.optimize.least_squares, counting forward-model calls."""

    def __init__(self, data):
        dp = np.asarray(data["pressure_drop"], dtype=float)
        self.gradient = jnp.asarray(-dp / data["length"])
        self.radius = jnp.asarray(np.broadcast_to(data["radius"], dp.shape).astype(float))
        self.log_q = np.log(np.asarray(data["flow_rate"], dtype=float))
        self.calls = 0
        self.jacobian_calls = 0

    def residual(self, z):
        self.calls += 1
        return np.asarray(_log_flow_rate(jnp.asarray(z), self.gradient, self.radius)) - self.log_q

    def jacobian(self, z):
        self.jacobian_calls += 1
        return np.asarray(_log_flow_rate_jacobian(jnp.asarray(z), self.gradient, self.radius))


SCIPY_VARIANTS = {
    "scipy_lm_default": {"method": "lm", "jac": "2-point"},
    "scipy_lm_tight": {"method": "lm", "jac": "2-point", "ftol": TIGHT, "xtol": TIGHT, "gtol": TIGHT},
    "scipy_trf_default": {"method": "trf", "jac": "2-point"},
    "scipy_lm_autodiff_jacobian": {"method": "lm", "jac": "autodiff"},
}
SCIPY_LABELS = {
    "scipy_lm_default": "SciPy `lm` (MINPACK), finite differences, default tolerances (1e-8)",
    "scipy_lm_tight": "SciPy `lm`, finite differences, tolerances 1e-10",
    "scipy_trf_default": "SciPy `trf`, finite differences, default tolerances",
    "scipy_lm_autodiff_jacobian": "SciPy `lm` with jaxprint's jitted autodiff Jacobian, default tolerances",
}


def scipy_fit(data, z0, options: dict) -> dict:
    """One complete SciPy fit: least_squares, then the Gauss–Newton covariance and the parameters."""
    problem = ScipyProblem(data)
    options = dict(options)
    if options.get("jac") == "autodiff":
        options["jac"] = problem.jacobian
    result = scipy.optimize.least_squares(problem.residual, np.asarray(z0, dtype=float), **options)
    dof = result.fun.size - result.x.size
    cov_z = (2 * result.cost / dof) * np.linalg.pinv(result.jac.T @ result.jac)
    theta = {p.name: float(p.to_physical(result.x[i])) for i, p in enumerate(PARAMETERS)}
    return {
        "params": theta,
        "rss": float(2 * result.cost),
        "stderr_z": np.sqrt(np.diag(cov_z)).tolist(),
        "status": int(result.status),
        "message": result.message,
        "nfev": int(result.nfev),
        "njev": None if result.njev is None else int(result.njev),
        "model_evaluations": problem.calls,
        "jacobian_evaluations": problem.jacobian_calls,
    }


# ----------------------------------------------------------------------------------------------- timing


MACHINE_KEYS = (
    *("cpu_model", "cpu_count", "cpus_available", "platform", "python", "jax", "jaxlib", "numpy", "scipy"),
    *("optimistix", "backend", "x64", "date", "jaxprint_version", "git"),
)


def machine_info() -> dict:
    return _common.machine_info(MACHINE_KEYS)


def _stats(seconds) -> dict:
    ms = np.asarray(seconds) * 1e3
    q25, q50, q75 = np.percentile(ms, [25, 50, 75])
    return {"median_ms": float(q50), "q25_ms": float(q25), "q75_ms": float(q75), "n": int(ms.size)}


def _log(message: str, verbose: bool) -> None:
    if verbose:
        print(message, file=sys.stderr, flush=True)


def run_benchmark(quick: bool, verbose: bool = True) -> dict:
    began = time.perf_counter()
    load_start = _common.load_average()
    data = load_data()
    rounds = 5 if quick else 25

    _log("jaxprint: first fit (compilation included) ...", verbose)
    t = time.perf_counter()
    reference = jaxprint_fit(data)
    first_fit_s = time.perf_counter() - t

    prepared = capillary._prepare(
        data["pressure_drop"], data["flow_rate"], None, None, data["radius"], data["length"], None
    )
    start = capillary.initial_guess("cross", prepared)
    z0 = np.array([p.to_unconstrained(float(start[p.name])) for p in PARAMETERS])

    _log("counting evaluations ...", verbose)
    counts = count_jaxprint(data, reference)

    _log("SciPy: compiling the forward model and its Jacobian ...", verbose)
    problem = ScipyProblem(data)
    t = time.perf_counter()
    problem.residual(z0)
    problem.jacobian(z0)
    scipy_compile_s = time.perf_counter() - t

    # single forward-model and Jacobian calls, for scale
    for _ in range(3):
        problem.residual(z0)
        problem.jacobian(z0)
    per_call = {"residual": [], "jacobian": []}
    for _ in range(20 if quick else 100):
        t = time.perf_counter()
        problem.residual(z0)
        per_call["residual"].append(time.perf_counter() - t)
        t = time.perf_counter()
        problem.jacobian(z0)
        per_call["jacobian"].append(time.perf_counter() - t)

    arrays = {k: jnp.asarray(v) for k, v in prepared.items()}
    arrays["scale"] = jnp.asarray(float(np.exp(np.mean(np.log(prepared["flow_rate"])))))
    _, solve, _ = _least_squares._compiled(_PLAIN_RESIDUAL, PARAMETERS, *_DEFAULTS)
    z0_jax = jnp.asarray(z0)
    jax.block_until_ready(solve(z0_jax, arrays))  # the same executable as capillary.fit's (cached)

    old_solve = _optimistix_lm_solve()
    jobs = {
        "jaxprint": lambda: jaxprint_fit(data),
        "jaxprint_optimiser_only": lambda: jax.block_until_ready(solve(z0_jax, arrays)),
        "optimistix_lm_optimiser_only": lambda: jax.block_until_ready(old_solve(z0_jax, arrays)),
    }
    jobs.update(
        {name: (lambda o=options: scipy_fit(data, z0, o)) for name, options in SCIPY_VARIANTS.items()}
    )
    outcome = {name: job() for name, job in jobs.items()}  # warm-up, and the results compared below
    optimiser_z = np.asarray(outcome["jaxprint_optimiser_only"].z)
    old_z, old_steps = (np.asarray(x) for x in outcome["optimistix_lm_optimiser_only"])
    seconds = {name: [] for name in jobs}
    _log(f"timing {len(jobs)} variants round-robin, {rounds} rounds ...", verbose)
    order = list(jobs)
    for r in range(rounds):
        for name in order[r % len(order) :] + order[: r % len(order)]:
            t = time.perf_counter()
            jobs[name]()
            seconds[name].append(time.perf_counter() - t)

    fit = outcome["jaxprint"]
    ours = _stats(seconds["jaxprint"])
    variants = {
        "jaxprint": {
            "label": "jaxprint `capillary.fit` (scaled trust-region LM in one XLA program, autodiff Jacobian)",
            **ours,
            "params": fit.params,
            "stderr": fit.stderr,
            "rss": fit.result.rss,
            "converged": fit.result.converged,
            **counts,
        }
    }
    only = _stats(seconds["jaxprint_optimiser_only"])
    variants["jaxprint_optimiser_only"] = {
        "label": "jaxprint's compiled LM solve alone (no checks, covariance or reporting)",
        **only,
        "iterations": counts["iterations"],
        "model_evaluations": counts["model_evaluations"],
        "jacobian_vector_products": counts["jacobian_vector_products"],
        "time_ratio_to_jaxprint": only["median_ms"] / ours["median_ms"],
        "max_relative_difference": max(
            abs(float(p.to_physical(optimiser_z[i])) / fit.params[p.name] - 1.0)
            for i, p in enumerate(PARAMETERS)
        ),
    }
    before = _stats(seconds["optimistix_lm_optimiser_only"])
    variants["optimistix_lm_optimiser_only"] = {
        "label": "the same compiled solve with optimistix's `LevenbergMarquardt` (rtol 1e-8, atol 1e-10; before)",
        **before,
        "iterations": int(old_steps),
        "time_ratio_to_jaxprint": before["median_ms"] / ours["median_ms"],
        "time_ratio_to_optimiser_only": before["median_ms"] / only["median_ms"],
        "max_relative_difference": max(
            abs(float(p.to_physical(old_z[i])) / fit.params[p.name] - 1.0) for i, p in enumerate(PARAMETERS)
        ),
    }
    for name in SCIPY_VARIANTS:
        result = outcome[name]
        timing = _stats(seconds[name])
        agreement = {
            n: {
                "relative_difference": result["params"][n] / fit.params[n] - 1.0,
                "in_standard_errors": (result["params"][n] - fit.params[n]) / fit.stderr[n],
            }
            for n in NAMES
        }
        variants[name] = {
            "label": SCIPY_LABELS[name],
            **timing,
            **{k: v for k, v in result.items() if k != "stderr_z"},
            # Jacobian evaluations: SciPy's njev, or for MINPACK (njev None) the finite-difference calls / p
            "iterations": result["njev"]
            if result["njev"] is not None
            else (result["model_evaluations"] - result["nfev"]) // len(PARAMETERS),
            "time_ratio_to_jaxprint": timing["median_ms"] / ours["median_ms"],
            "agreement_with_jaxprint": agreement,
            "max_relative_difference": max(abs(a["relative_difference"]) for a in agreement.values()),
            "max_difference_in_standard_errors": max(
                abs(a["in_standard_errors"]) for a in agreement.values()
            ),
            "rss_relative_difference": result["rss"] / fit.result.rss - 1.0,
        }
    return {
        "benchmark": "fit_capillary",
        "quick": quick,
        "data": str(DATA.relative_to(REPO)),
        "model": "cross",
        "residuals": "log",
        "points": int(data["pressure_drop"].size),
        "machine": machine_info(),
        "load_average_start": load_start,
        "load_average_end": _common.load_average(),
        "rounds": rounds,
        "first_jaxprint_fit_s": first_fit_s,
        "scipy_forward_compile_s": scipy_compile_s,
        "forward_model_call": _stats(per_call["residual"]),
        "forward_jacobian_call": _stats(per_call["jacobian"]),
        "start": start,
        "variants": variants,
        "wall_time_s": time.perf_counter() - began,
    }


# ----------------------------------------------------------------------------------------------- output


def _ms(value: float) -> str:
    return f"{value:.3g}" if value < 100 else f"{value:.0f}"


def markdown_section(results: dict) -> str:
    m = results["machine"]
    v = results["variants"]
    ours = v["jaxprint"]
    lines = [
        "## Capillary fit: jaxprint against SciPy (`benchmarks/fit_capillary.py`)",
        "",
        f"_Generated on {m['date']} by `.venv/bin/python benchmarks/fit_capillary.py"
        f"{' --quick' if results['quick'] else ''} --markdown docs/benchmarks.md`; every number is in "
        f"`benchmarks/results/fit_capillary{'_quick' if results['quick'] else ''}.json`. Do not edit between "
        "the markers; rerun the script._",
        "",
        f"**Machine.** {m['cpu_model']}, {m['cpus_available']} cores available ({m['cpu_count']} in the machine), "
        f"**shared with other jobs and noisy** (load average {results['load_average_start']} at the start, "
        f"{results['load_average_end']} at the end), backend `{m['backend']}`, JAX {m['jax']} / jaxlib "
        f"{m['jaxlib']}, SciPy {m['scipy']}, optimistix {m['optimistix']}, float64. The run took "
        f"{results['wall_time_s']:.0f} s.",
        "",
        f"**Problem.** Cross model (η0, K, α) fitted to the {results['points']} points of "
        f"`{results['data']}` (synthetic, 3 % noise) with log residuals, in the unconstrained parameters "
        "(ln η0, ln K, logit α), from the same automatic starting point. Both sides use the same forward model: "
        "the exact `pipe.solve` vmapped over the 10 points and jitted. jaxprint's time is the complete "
        "`capillary.fit` call (checks, optimisation, covariance, intervals, AIC/BIC, identifiability checks, wall "
        "shear rates); SciPy's is `scipy.optimize.least_squares` plus the covariance. All variants were compiled "
        f"first and then timed round-robin over {results['rounds']} rounds; medians (interquartile range). "
        "*Model evaluations* count calls of the forward model (all 10 points), finite-difference calls included; "
        "jaxprint's are counted in a tapped copy of the same fit and its Jacobians are forward-mode "
        "Jacobian–vector products (*JVPs*, one per parameter at the start and at every step; the residual and "
        "Jacobian at the optimum come from the solver's state, not from extra evaluations).",
        "",
        "| variant | ms per fit | × jaxprint | iterations | model evaluations | max. parameter difference to jaxprint | in standard errors |",
        "|---|---|---|---|---|---|---|",
        f"| {ours['label']} | **{_ms(ours['median_ms'])}** ({_ms(ours['q25_ms'])}–{_ms(ours['q75_ms'])}) | 1 | "
        f"{ours['iterations']} | {ours['model_evaluations']} + {ours['jacobian_vector_products']} JVPs | — | — |",
    ]
    alone = v["jaxprint_optimiser_only"]
    lines.append(
        f"| {alone['label']} | {_ms(alone['median_ms'])} ({_ms(alone['q25_ms'])}–{_ms(alone['q75_ms'])}) | "
        f"{alone['time_ratio_to_jaxprint']:.2f} | {alone['iterations']} | same | "
        f"{alone['max_relative_difference']:.0e} | — |"
    )
    old = v.get("optimistix_lm_optimiser_only")
    if old is not None:
        lines.append(
            f"| {old['label']} | {_ms(old['median_ms'])} ({_ms(old['q25_ms'])}–{_ms(old['q75_ms'])}) | "
            f"{old['time_ratio_to_jaxprint']:.2f} | {old['iterations']} | — | "
            f"{old['max_relative_difference']:.0e} | — |"
        )
    for name in SCIPY_VARIANTS:
        s = v[name]
        evaluations = f"{s['model_evaluations']}"
        if s["jacobian_evaluations"]:
            evaluations += f" + {s['jacobian_evaluations']} autodiff Jacobians"
        iterations = s["iterations"]
        lines.append(
            f"| {s['label']} | {_ms(s['median_ms'])} ({_ms(s['q25_ms'])}–{_ms(s['q75_ms'])}) | "
            f"{s['time_ratio_to_jaxprint']:.2f} | {iterations} | {evaluations} | "
            f"{s['max_relative_difference']:.1e} | {s['max_difference_in_standard_errors']:.1e} |"
        )
    lines += [
        "",
        "*Iterations* for SciPy are its Jacobian evaluations (`njev`; for MINPACK, which reports none, the "
        "finite-difference calls divided by the 3 parameters). One "
        f"forward-model call costs {_ms(results['forward_model_call']['median_ms'])} ms from Python and one "
        f"jitted autodiff Jacobian {_ms(results['forward_jacobian_call']['median_ms'])} ms on this machine. The "
        f"first jaxprint fit in a fresh process took {results['first_jaxprint_fit_s']:.1f} s, nearly all of it "
        "XLA compilation (paid once per process and model, unless JAX's persistent compilation cache already "
        "holds it); compiling SciPy's forward model and Jacobian took "
        f"{results['scipy_forward_compile_s']:.1f} s.",
        "",
        _headline(results),
        "",
    ]
    return "\n".join(lines)


def _headline(results: dict) -> str:
    v = results["variants"]
    ours, alone, lm, ad = (
        v["jaxprint"],
        v["jaxprint_optimiser_only"],
        v["scipy_lm_default"],
        v["scipy_lm_autodiff_jacobian"],
    )
    ratio = lm["time_ratio_to_jaxprint"]
    faster = (
        f"SciPy's MINPACK LM is {1 / ratio:.1f}× faster" if ratio < 1 else f"jaxprint is {ratio:.1f}× faster"
    )
    text = (
        f"**Headline.** A complete jaxprint fit takes {_ms(ours['median_ms'])} ms after compilation "
        f"({ours['iterations']} LM steps, {ours['model_evaluations']} model evaluations + "
        f"{ours['jacobian_vector_products']} JVPs); SciPy's MINPACK LM with a finite-difference Jacobian takes "
        f"{_ms(lm['median_ms'])} ms ({lm['iterations']} iterations, {lm['model_evaluations']} model evaluations): "
        f"{faster} on this 10-point problem. Both find the same optimum (largest parameter difference "
        f"{lm['max_relative_difference']:.1e} relative, {lm['max_difference_in_standard_errors']:.1e} standard "
        "errors; "
        f"{v['scipy_lm_tight']['max_relative_difference']:.1e} with SciPy's tolerances at 1e-10)."
    )
    old = v.get("optimistix_lm_optimiser_only")
    if old is not None:
        text += (
            f" The compiled solve alone takes {_ms(alone['median_ms'])} ms in {alone['iterations']} steps; the "
            f"same solve with optimistix's `LevenbergMarquardt` (what jaxprint used before) takes "
            f"{_ms(old['median_ms'])} ms in {old['iterations']} steps ({old['time_ratio_to_optimiser_only']:.1f}× "
            "longer): it damps with λ·I in the raw parameters from λ = 1, lets the damping fall only after steps "
            "within 1 % of the predicted reduction, and stops only after an accepted step that changes every "
            "residual by less than its tolerance; jaxprint's solver scales the Jacobian's columns, updates a "
            "trust region by Moré's rule and stops on MINPACK's relative-reduction test. The remaining "
            f"{_ms(ours['median_ms'] - alone['median_ms'])} ms of the complete fit are the checks and statistics "
            "around the solve."
        )
    if ratio < 1:
        text += (
            f" The difference is not the Jacobian (SciPy with jaxprint's autodiff Jacobian takes "
            f"{_ms(ad['median_ms'])} ms): optimistix's LM takes {ours['iterations']} steps where MINPACK needs "
            f"{lm['iterations']} iterations, its compiled solve alone takes {_ms(alone['median_ms'])} ms, and the "
            f"remaining {_ms(ours['median_ms'] - alone['median_ms'])} ms of the complete fit are the statistics "
            "and checks after it. With only 3 parameters a finite-difference Jacobian costs 3 extra model "
            "evaluations, so autodiff cannot win much here; it pays off for more parameters and is what makes "
            "the fit differentiable end to end."
        )
    return text


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="5 rounds instead of 25 (< 30 s)")
    parser.add_argument("--output", type=Path, default=None, help="JSON results path")
    parser.add_argument(
        "--markdown", type=Path, default=None, help="regenerate this file's fit_capillary section"
    )
    parser.add_argument("--from-results", type=Path, default=None, help="re-render --markdown from this JSON")
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")
    args = parser.parse_args(argv)
    if args.from_results is not None:
        output = args.from_results
        results = json.loads(output.read_text())
    else:
        output = args.output or (DEFAULT_QUICK_OUTPUT if args.quick else DEFAULT_OUTPUT)
        results = run_benchmark(args.quick, verbose=not args.quiet)
        output.parent.mkdir(parents=True, exist_ok=True)
        output.write_text(json.dumps(_common.jsonable(results), indent=1) + "\n")
    if args.markdown is not None:
        _common.update_markdown(args.markdown, SECTION, markdown_section(results))
    v = results["variants"]
    print(f"fit_capillary: {results['wall_time_s']:.0f} s; results in {output}")
    for name, s in v.items():
        ratio = (
            ""
            if name == "jaxprint"
            else f"  {s['time_ratio_to_jaxprint']:.2f}x, max rel diff {s['max_relative_difference']:.1e}"
        )
        print(f"  {name:28s} {s['median_ms']:8.2f} ms  evaluations {s.get('model_evaluations', '-')}{ratio}")
    print(f"  first jaxprint fit (with compilation) {results['first_jaxprint_fit_s']:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
