"""Accuracy against 40-digit references and cost per solve of ``jaxprint.pipe.solve`` for yield-stress inks.

The needle solver treats Herschel–Bulkley, Bingham and Casson inks by closed forms with a rigid plug
(``jaxprint/_pipe/yield_stress.py``, ``docs/pipe.md`` "Yield-stress inks"). This script measures

* accuracy: for Herschel–Bulkley inks at n ∈ {0.1, 0.3, 0.5, 1, 1.5} and φ = σ_y/σ_w ∈ {0.01, 0.5, 0.99,
  1 − 1e-6}, and Bingham and Casson inks at the same φ, the relative errors of Q, u_max and the plug radius of a
  pressure-driven solve, and of G (and the Newton iterations) of the flow-rate-driven solve that asks for the
  reference Q, all against a 40-digit mpmath quadrature of the Rabinowitsch–Mooney integrals computed in this
  script (tanh-sinh in the excess stress t = σ − σ_y, independent of the binomial sums the solver uses);
* cost: the median time of one warm jitted pressure-driven solve, the time per solve inside one jitted ``vmap``
  over a batch of pressure gradients, and one warm jitted flow-rate-driven solve, for each model and for a
  Cross ink's exact (quadrature) solve as the reference point; the ratios are taken within the run;
* the regularisation error that a lattice Boltzmann solver pays (``docs/lbm.md`` "Yield-stress inks"): the
  relative error of Q of ``pipe.solve(Regularized(ink, "papanastasiou", M=M))`` against the exact plug solution
  for M over three decades and more, and its empirical order in 1/M (first order expected).

Protocol. float64 throughout. The needle radius is 2^-13 m and the wall stress σ_w = 100 Pa so that σ_w = β A
and the excess stress σ_w − σ_y are exact in binary: the error measured is then the solver's, not the rounding
of σ_w amplified by the condition number d ln Q/d ln σ_w ≈ (1/n + 1)/(1 − φ) (1e7 at φ = 1 − 1e-6, n = 0.1).
The reference takes the float64 parameters exactly. The flow-rate-driven solve gets the float64 rounding of the
reference Q; G is well conditioned in Q (d ln G/d ln Q ≤ 1), so that rounding moves G by < 1e-16. Every timed
function is jitted and compiled first and synchronised with ``jax.block_until_ready``; each job runs several
rounds of consecutive warm calls (one untimed call first), the jobs interleaved round-robin with the order
rotated each round, so that background load on the shared machine hits all of them alike; medians and 10th
percentiles are reported. Batch times divide one jitted ``vmap`` call (over pressure gradients 0.5…2 × the
case's) by the batch size. Single-call times include JAX's dispatch of a jitted call (``dispatch_floor_us``, a
trivial jitted function with the same arguments).

Usage::

    .venv/bin/python benchmarks/pipe_yield_stress.py [--quick] [--output FILE] [--markdown docs/benchmarks.md]

``--quick`` (fewer cases, M values and repeats, batch of 100) is a smoke test of well under 30 s.
"""

from __future__ import annotations

import functools
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)  # the pipe solver needs float64 (scripts, not the library, set it)

import _common  # noqa: E402  (benchmarks/_common.py: this folder is on sys.path)
import jax.numpy as jnp  # noqa: E402
import mpmath as mp  # noqa: E402
import numpy as np  # noqa: E402

from jaxprint import pipe, rheology  # noqa: E402

#: the library sources this process imported (hashed at import; the library may change between runs)
LIBRARY_SOURCE_SHA256 = _common.library_source_hashes()
#: the section of docs/benchmarks.md this script regenerates (``jaxprint bench`` finds scripts by it)
SECTION = "pipe_yield_stress"

RADIUS = 2.0**-13  # [m], exact in binary (see the protocol)
TAU_W = 100.0  # [Pa] wall stress of the accuracy cases; β = TAU_W/RADIUS is exact
M_HB = 20.0  # [Pa s^n] consistency of the Herschel–Bulkley cases
ETA = 20.0  # [Pa s] plastic (Bingham) and Casson viscosity
N_VALUES = (0.1, 0.3, 0.5, 1.0, 1.5)
PHI_VALUES = (0.01, 0.5, 0.99, 1.0 - 1e-6)
QUICK_N_VALUES = (0.1, 1.0)
QUICK_PHI_VALUES = (0.5, 1.0 - 1e-6)
DIGITS = 40
#: Papanastasiou stress-growth times [s] (the dimensionless η/(σ_y M) spans 1e-1 … 1e-5)
M_VALUES = (1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1e3, 3e3, 1e4)
QUICK_M_VALUES = (10.0, 100.0, 1e3)
#: the ink behind the regularisation rows: (label, model, φ)
REGULARISED_CASES = (("Bingham", "bingham", 0.5), ("HB n=0.5", "hb0.5", 0.5), ("Casson", "casson", 0.5))
QUICK_REGULARISED_CASES = REGULARISED_CASES[:1]
#: the order of the regularisation error is fitted over the largest decade of M, M >= max(M)/ORDER_DECADE
#: (Casson's regularisation, e^(-sqrt(M rate)), is pre-asymptotic up to M ~ 1e3 s here)
ORDER_DECADE = 10.0
#: the timed inks: the model of each row and its φ (the cost hardly depends on the values)
TIMING_PHI = 0.5
#: the reference point: a shear-thinning Cross ink without a yield stress, solved by the exact method
CROSS = {"eta0": 200.0, "K": 0.5, "alpha": 0.7}
MACHINE_KEYS = (
    *("cpu_model", "cpu_count", "cpus_available", "platform", "python", "jax", "jaxlib", "numpy", "backend"),
    *("x64", "date", "equinox", "git", "jaxprint_version", "library_source_sha256"),
)


# ----------------------------------------------------------------------------------------------- inks
def make_ink(model: str, tau_y: float):
    """The ink of a case: ``"hb<n>"`` (Herschel–Bulkley, m = M_HB), ``"bingham"``, ``"casson"`` or ``"cross"``."""
    if model.startswith("hb"):
        return rheology.HerschelBulkley(tau_y=tau_y, m=M_HB, n=float(model[2:]))
    if model == "bingham":
        return rheology.Bingham(tau_y=tau_y, eta_p=ETA)
    if model == "casson":
        return rheology.Casson(tau_y=tau_y, eta_c=ETA)
    if model == "cross":
        return rheology.Cross(**CROSS)
    raise ValueError(f"unknown model {model!r}; valid: 'hb<n>', 'bingham', 'casson', 'cross'")


def model_label(model: str) -> str:
    return f"HB n={float(model[2:]):g}" if model.startswith("hb") else model.capitalize()


# ----------------------------------------------------------------------------------------------- reference
def _mp_rate(model: str, tau_y):
    """γ̇(σ_y + t) as a function of the excess stress t >= 0, in mpmath."""
    if model.startswith("hb") or model == "bingham":
        n = mp.mpf(model[2:]) if model.startswith("hb") else mp.mpf(1)
        m = mp.mpf(M_HB if model.startswith("hb") else ETA)
        return lambda t: (t / m) ** (1 / n)
    if model == "casson":  # rationalised: (√(σ_y + t) − √σ_y)² loses digits next to t = 0
        return lambda t: (t / (mp.sqrt(tau_y + t) + mp.sqrt(tau_y))) ** 2 / mp.mpf(ETA)
    raise ValueError(f"no reference for model {model!r}")


def reference(model: str, tau_y: float, radius: float = RADIUS, tau_w: float = TAU_W) -> dict:
    """Q, u_max and r_p by 40-digit tanh-sinh quadrature of the Rabinowitsch–Mooney integrals (pipe.md §2.11)

        Q = (π A³/σ_w³) ∫ σ² γ̇ dσ,   u_max = (1/β) ∫ γ̇ dσ   over the yielded range [σ_y, σ_w],   r_p = σ_y/β,

    taken in the excess stress t = σ − σ_y ∈ [0, σ_w − σ_y] (the float64 inputs converted exactly)."""
    with mp.workdps(DIGITS):
        tau_y_, radius_, tau_w_ = mp.mpf(tau_y), mp.mpf(radius), mp.mpf(tau_w)
        beta = tau_w_ / radius_
        excess = tau_w_ - tau_y_
        rate = _mp_rate(model, tau_y_)

        def integral(p):
            # scale the integrand to O(1): mp.quad stops on an absolute error of ~10^-dps
            scale = tau_w_**p * rate(excess) * excess
            value, error = mp.quad(lambda t: (tau_y_ + t) ** p * rate(t) / scale, [0, excess], error=True)
            if not error < mp.mpf(10) ** (-30) * value:
                raise RuntimeError(f"reference quadrature did not converge ({model}, tau_y={tau_y})")
            return value * scale

        q = mp.pi * radius_**3 / tau_w_**3 * integral(2)
        return {
            "flow_rate": q,
            "u_max": integral(0) / beta,
            "plug_radius": tau_y_ / beta,
            "pressure_gradient": -2 * beta,
        }


def relative_error(value, exact) -> float:
    """|value/exact − 1| with the ratio taken in mpmath (value is a float64)."""
    with mp.workdps(DIGITS):
        return float(abs(mp.mpf(float(value)) / exact - 1))


# ----------------------------------------------------------------------------------------------- kernels
def _pressure_scalars(ink, radius, pressure_gradient):
    """(Q, u_max, r_p, converged) of one pressure-driven solve (the default method: closed forms for yield-stress
    inks, the exact quadrature for the others)."""
    s = pipe.solve(ink, radius, pressure_gradient=pressure_gradient, throw=False)
    return s.flow_rate, s.u_max, s.plug_radius, s.converged


#: one jitted pressure-driven solve
solve_pressure = jax.jit(_pressure_scalars)


@jax.jit
def solve_flow_rate(ink, radius, flow_rate):
    """(G, Q, iterations, converged) of one flow-rate-driven solve (safeguarded Newton)."""
    s = pipe.solve(ink, radius, flow_rate=flow_rate, throw=False)
    return s.pressure_gradient, s.flow_rate, s.iterations, s.converged


@jax.jit
def solve_pressure_batch(ink, radius, pressure_gradients):
    """A vmapped batch of pressure-driven solves: (Q, u_max, r_p, converged) per solve."""
    return jax.vmap(lambda g: _pressure_scalars(ink, radius, g))(pressure_gradients)


@jax.jit
def regularised_flow_rates(ink, radius, pressure_gradient, growth_times):
    """Q of ``Regularized(ink, "papanastasiou", M)`` for each M (one vmapped exact solve per M)."""

    def one(growth_time):
        regularised = rheology.Regularized(ink, "papanastasiou", M=growth_time)
        s = pipe.solve(regularised, radius, pressure_gradient=pressure_gradient, throw=False)
        return s.flow_rate, s.converged

    return jax.vmap(one)(growth_times)


@jax.jit
def dispatch_floor(ink, radius, pressure_gradient):
    """A trivial jitted function with the solver's arguments: the cost of one jitted call."""
    return radius * pressure_gradient


# ----------------------------------------------------------------------------------------------- timing
def time_warm(jobs: dict, rounds: int, calls: int) -> dict:
    """Seconds per call of each zero-argument job: ``rounds`` rounds of one untimed and ``calls`` timed
    consecutive calls per job, the job order rotated each round."""
    names = list(jobs)
    samples = {name: [] for name in names}
    for r in range(rounds):
        shift = r % len(names)
        for name in names[shift:] + names[:shift]:
            job = jobs[name]
            jax.block_until_ready(job())
            for _ in range(calls):
                start = time.perf_counter()
                jax.block_until_ready(job())
                samples[name].append(time.perf_counter() - start)
    return {name: np.asarray(v) for name, v in samples.items()}


def summarize(seconds: np.ndarray, per: int = 1) -> dict:
    us = seconds * 1e6 / per
    return {
        "median_us": float(np.median(us)),
        "p10_us": float(np.percentile(us, 10)),
        "q25_us": float(np.percentile(us, 25)),
        "q75_us": float(np.percentile(us, 75)),
        "samples": int(us.size),
    }


def _log(verbose: bool, text: str) -> None:
    if verbose:
        print(text, file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------------------------- benchmark
def benchmark_config(quick: bool) -> dict:
    return {
        "quick": quick,
        "radius": RADIUS,
        "wall_stress": TAU_W,
        "m_hb": M_HB,
        "eta": ETA,
        "n_values": QUICK_N_VALUES if quick else N_VALUES,
        "phi_values": QUICK_PHI_VALUES if quick else PHI_VALUES,
        "growth_times": QUICK_M_VALUES if quick else M_VALUES,
        "regularised_cases": QUICK_REGULARISED_CASES if quick else REGULARISED_CASES,
        "order_min_growth_time": max(QUICK_M_VALUES if quick else M_VALUES) / ORDER_DECADE,
        "cross": CROSS,
        "timing_phi": TIMING_PHI,
        "rounds": 3 if quick else 5,
        "calls_per_round": 30 if quick else 200,
        "batch_calls_per_round": 3 if quick else 10,
        "batch_size": 100 if quick else 1000,
        "digits": DIGITS,
    }


def accuracy_cases(cfg: dict) -> list[tuple[str, float]]:
    models = [f"hb{n:g}" for n in cfg["n_values"]] + ["bingham", "casson"]
    return [(model, phi) for model in models for phi in cfg["phi_values"]]


def measure_accuracy(cfg: dict, verbose: bool) -> list[dict]:
    rows = []
    radius = jnp.asarray(RADIUS)
    for model, phi in accuracy_cases(cfg):
        tau_y = TAU_W * phi
        ref = reference(model, tau_y)
        ink = make_ink(model, tau_y)
        g = float(ref["pressure_gradient"])  # exact: 2 TAU_W/RADIUS is a power of two times 100
        q, u_max, r_p, ok = solve_pressure(ink, radius, jnp.asarray(g))
        q_target = float(ref["flow_rate"])
        g_solved, _, iterations, ok_flow = solve_flow_rate(ink, radius, jnp.asarray(q_target))
        row = {
            "model": model,
            "label": model_label(model),
            "phi": phi,
            "tau_y": tau_y,
            "reference": {k: mp.nstr(v, 25) for k, v in ref.items()},
            "relative_error": {
                "flow_rate": relative_error(q, ref["flow_rate"]),
                "u_max": relative_error(u_max, ref["u_max"]),
                "plug_radius": relative_error(r_p, ref["plug_radius"]),
                "pressure_gradient": relative_error(g_solved, ref["pressure_gradient"]),
            },
            "iterations": int(iterations),
            "converged": bool(ok) and bool(ok_flow),
        }
        rows.append(row)
        _log(
            verbose,
            f"  {row['label']:10s} φ={phi:<10.6g} "
            + "  ".join(f"{k} {v:.1e}" for k, v in row["relative_error"].items())
            + f"  its {row['iterations']}",
        )
    return rows


def measure_timing(cfg: dict, verbose: bool) -> dict:
    radius = jnp.asarray(RADIUS)
    models = ("hb0.5", "bingham", "casson", "cross")
    batch = cfg["batch_size"]
    jobs, compile_s, meta = {}, {}, {}
    for model in models:
        ink = make_ink(model, TAU_W * TIMING_PHI)
        g = jnp.asarray(-2 * TAU_W / RADIUS)
        gs = g * jnp.geomspace(0.5, 2.0, batch)
        q = solve_pressure(ink, radius, g)[0]
        for kind, fn, args in (
            ("single", solve_pressure, (ink, radius, g)),
            ("batch", solve_pressure_batch, (ink, radius, gs)),
            ("flow_rate", solve_flow_rate, (ink, radius, q)),
        ):
            start = time.perf_counter()
            out = jax.block_until_ready(fn(*args))
            compile_s[f"{model}/{kind}"] = time.perf_counter() - start
            jobs[f"{model}/{kind}"] = functools.partial(fn, *args)
            if kind == "batch":
                meta[f"{model}/batch_all_converged"] = bool(np.all(np.asarray(out[3])))
            if kind == "flow_rate":
                meta[f"{model}/iterations"] = int(out[2])
        _log(verbose, f"  compiled {model}")
    jobs["dispatch_floor"] = functools.partial(
        dispatch_floor, make_ink("hb0.5", 50.0), radius, jnp.asarray(1.0)
    )
    single_jobs = {k: v for k, v in jobs.items() if not k.endswith("/batch")}
    batch_jobs = {k: v for k, v in jobs.items() if k.endswith("/batch")}
    single = time_warm(single_jobs, cfg["rounds"], cfg["calls_per_round"])
    batched = time_warm(batch_jobs, cfg["rounds"], cfg["batch_calls_per_round"])
    rows = {}
    for model in models:
        rows[model] = {
            "label": model_label(model) + (" (exact quadrature)" if model == "cross" else ""),
            "single": summarize(single[f"{model}/single"]),
            "batch": summarize(batched[f"{model}/batch"], per=batch),
            "flow_rate": summarize(single[f"{model}/flow_rate"]),
            "iterations": meta[f"{model}/iterations"],
            "batch_all_converged": meta[f"{model}/batch_all_converged"],
            "compile_s": {k.split("/")[1]: v for k, v in compile_s.items() if k.startswith(f"{model}/")},
        }
    for model in models:
        rows[model]["ratio_to_cross"] = {
            kind: rows[model][kind]["median_us"] / rows["cross"][kind]["median_us"]
            for kind in ("single", "batch", "flow_rate")
        }
    return {"rows": rows, "dispatch_floor": summarize(single["dispatch_floor"])}


def _slope(x, y) -> float:
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def measure_regularisation(cfg: dict, verbose: bool) -> list[dict]:
    radius = jnp.asarray(RADIUS)
    growth_times = np.asarray(cfg["growth_times"], dtype=float)
    out = []
    for label, model, phi in cfg["regularised_cases"]:
        tau_y = TAU_W * phi
        ink = make_ink(model, tau_y)
        ref = reference(model, tau_y)
        g = jnp.asarray(float(ref["pressure_gradient"]))
        exact_q = float(solve_pressure(ink, radius, g)[0])
        q, ok = regularised_flow_rates(ink, radius, g, jnp.asarray(growth_times))
        errors = [relative_error(v, ref["flow_rate"]) for v in np.asarray(q)]
        eta = M_HB if model.startswith("hb") else ETA
        wall_rate = float(make_ink(model, tau_y).shear_rate_at_stress(TAU_W))
        fit = growth_times >= cfg["order_min_growth_time"]
        local = [_slope(growth_times[i : i + 2], errors[i : i + 2]) for i in range(len(errors) - 1)]
        out.append(
            {
                "label": label,
                "model": model,
                "phi": phi,
                "tau_y": tau_y,
                "viscosity_scale": eta,
                "wall_shear_rate": wall_rate,
                "exact_plug_error": relative_error(exact_q, ref["flow_rate"]),
                "growth_times": growth_times.tolist(),
                "flow_rate_error": errors,
                "error_times_growth_time": [e * m for e, m in zip(errors, growth_times, strict=True)],
                "converged": np.asarray(ok).tolist(),
                "order": -_slope(growth_times[fit], np.asarray(errors)[fit]),
                "local_orders": [-s for s in local],
            }
        )
        _log(verbose, f"  regularised {label}: order {out[-1]['order']:.3f}, errors {errors}")
    return out


def run_benchmark(quick: bool, verbose: bool = True) -> dict:
    cfg = benchmark_config(quick)
    start = time.perf_counter()
    load_start = _common.load_average()
    _log(verbose, "accuracy (40-digit mpmath references)")
    accuracy = measure_accuracy(cfg, verbose)
    _log(verbose, "timing")
    timing = measure_timing(cfg, verbose)
    _log(verbose, "Papanastasiou regularisation")
    regularisation = measure_regularisation(cfg, verbose)
    machine = _common.machine_info(MACHINE_KEYS, library_source_sha256=LIBRARY_SOURCE_SHA256)
    machine["load_average_start"] = load_start
    machine["load_average_end"] = _common.load_average()
    return {
        "machine": machine,
        "config": cfg,
        "accuracy": accuracy,
        "timing": timing,
        "regularisation": regularisation,
        "summary": summarize_results(accuracy, timing, regularisation),
        "wall_time_s": time.perf_counter() - start,
    }


def summarize_results(accuracy, timing, regularisation) -> dict:
    quantities = ("flow_rate", "u_max", "plug_radius", "pressure_gradient")
    worst = {q: max(r["relative_error"][q] for r in accuracy) for q in quantities}
    worst_case = {
        q: max(accuracy, key=lambda r: r["relative_error"][q])["label"]
        + f" φ={max(accuracy, key=lambda r: r['relative_error'][q])['phi']:.6g}"
        for q in quantities
    }
    return {
        "max_relative_error": worst,
        "worst_case": worst_case,
        "iterations_min": min(r["iterations"] for r in accuracy),
        "iterations_max": max(r["iterations"] for r in accuracy),
        "all_converged": all(r["converged"] for r in accuracy),
        "regularisation_orders": {r["label"]: r["order"] for r in regularisation},
    }


# ----------------------------------------------------------------------------------------------- report
def _err(x: float) -> str:
    return "0" if x == 0 else f"{x:.1e}"


def _us(x: float) -> str:
    return f"{x:.1f}" if x >= 10 else f"{x:.2f}"


def _times(row: dict, kind: str) -> str:
    """How many times faster than the Cross ink a timing of ``row`` is, e.g. ``"6.8×"``."""
    return f"{1 / row['ratio_to_cross'][kind]:.2g}×"


def _casson_note(regularisation: list[dict]) -> str:
    """The sentence on Casson's slower regularisation (when the run has both a Bingham and a Casson row)."""
    rows = {r["label"]: r for r in regularisation}
    if "Casson" not in rows or "Bingham" not in rows:
        return ""
    casson, bingham = rows["Casson"], rows["Bingham"]
    ratio = casson["flow_rate_error"][-1] / bingham["flow_rate_error"][-1]
    return (
        " Casson's smoothing acts on √(Mγ̇) (the stress error decays like e^(−√(Mγ̇))), so it is "
        "pre-asymptotic far longer (error × M still grows up to M γ̇_w ≈ 10) and at the largest M its error "
        f"is {ratio:.0f}× the Bingham ink's with the same σ_y and viscosity."
    )


def markdown_section(results: dict) -> str:
    m, cfg, s, t = results["machine"], results["config"], results["summary"], results["timing"]["rows"]
    e = s["max_relative_error"]
    batch = cfg["batch_size"]
    hb, cross = t["hb0.5"], t["cross"]
    reg = results["regularisation"]
    orders = ", ".join(f"{r['label']} {r['order']:.2f}" for r in reg)
    lines = [
        "## Yield-stress inks in the pipe solver: accuracy and cost (`benchmarks/pipe_yield_stress.py`)",
        "",
        _common.generated_note(SECTION, m["date"], cfg["quick"]),
        "",
        f"**Headline.** Over {len(results['accuracy'])} cases (Herschel–Bulkley n = "
        f"{', '.join(f'{n:g}' for n in cfg['n_values'])}, Bingham and Casson, each at φ = σ_y/σ_w = "
        f"{', '.join(f'{p:.6g}' for p in cfg['phi_values'])}) the closed-form plug solution matches the "
        f"{cfg['digits']}-digit mpmath quadrature to ≤ {_err(e['flow_rate'])} in Q, ≤ {_err(e['u_max'])} in "
        f"u_max, ≤ {_err(e['plug_radius'])} in the plug radius and ≤ {_err(e['pressure_gradient'])} in G of "
        f"the flow-rate-driven solve ({s['iterations_min']}–{s['iterations_max']} Newton iterations), right "
        f"up to φ = 1 − 1e-6. A warm jitted pressure-driven solve of the Herschel–Bulkley ink takes "
        f"{_us(hb['single']['median_us'])} µs, of which "
        f"{_us(results['timing']['dispatch_floor']['median_us'])} µs is the dispatch of any jitted call "
        f"({_times(hb, 'single')} faster than the Cross ink's exact quadrature solve, "
        f"{_us(cross['single']['median_us'])} µs); {_us(hb['batch']['median_us'])} µs per solve in a batch of "
        f"{batch} ({_times(hb, 'batch')} faster than Cross) and {_us(hb['flow_rate']['median_us'])} µs driven "
        f"by the flow rate ({_times(hb, 'flow_rate')} faster). The Papanastasiou regularisation "
        "that a lattice Boltzmann solver needs converges only at first order in 1/M (fitted orders "
        f"{orders} over the largest decade of M): at M = {reg[0]['growth_times'][-1]:g} s the Q error is "
        + ", ".join(f"{_err(r['flow_rate_error'][-1])} ({r['label']})" for r in reg)
        + f", against ≤ {_err(max(r['exact_plug_error'] for r in reg))} for the exact plug solution."
        + _casson_note(reg),
        "",
        f"**Machine.** {m['cpu_model']}, {m['cpu_count']} cores ({m['cpus_available']} available, shared with "
        f"other jobs; load average {m['load_average_start']} at the start, {m['load_average_end']} at the end), "
        f"backend `{m['backend']}`, JAX {m['jax']} / jaxlib {m['jaxlib']}, float64. The run took "
        f"{results['wall_time_s']:.0f} s.",
        "",
        f"**Protocol.** Needle radius A = 2⁻¹³ m and wall stress σ_w = {cfg['wall_stress']:g} Pa (both exact "
        f"in binary, so the excess stress σ_w − σ_y is exact); m = {cfg['m_hb']:g} Pa sⁿ, η_p = η_c = "
        f"{cfg['eta']:g} Pa s. The reference is a {cfg['digits']}-digit tanh-sinh quadrature of the "
        "Rabinowitsch–Mooney integrals in the excess stress, computed in the script (independent of the "
        "binomial sums of the solver); the flow-rate-driven solve asks for the float64 rounding of the "
        "reference Q. Timings: every function jitted and compiled first, calls synchronised with "
        f"`block_until_ready`, {cfg['rounds']} interleaved rounds of {cfg['calls_per_round']} consecutive warm "
        f"calls per job ({cfg['batch_calls_per_round']} for the batches), medians (10th percentile in "
        f"brackets); the batch is one jitted `vmap` over {batch} pressure gradients (0.5…2 × the case's) "
        f"divided by {batch}. Timed inks at φ = {cfg['timing_phi']:g}; the Cross ink "
        f"(η0 = {cfg['cross']['eta0']:g} Pa s, K = {cfg['cross']['K']:g} s, α = {cfg['cross']['alpha']:g}) "
        "uses the default exact method (Gauss–Legendre in ln γ̇, q = 20, 32 panels). One jitted call costs "
        f"{_us(results['timing']['dispatch_floor']['median_us'])} µs of dispatch "
        "(a trivial jitted function with the same arguments).",
        "",
        "### Cost per solve",
        "",
        "| ink | µs, single (warm) | µs per solve in batch | µs, flow-rate driven (iterations) "
        "| ratio to Cross: single / batch / flow rate |",
        "|---|---|---|---|---|",
    ]
    for row in t.values():
        r = row["ratio_to_cross"]
        lines.append(
            f"| {row['label']} | {_us(row['single']['median_us'])} ({_us(row['single']['p10_us'])}) | "
            f"{_us(row['batch']['median_us'])} ({_us(row['batch']['p10_us'])}) | "
            f"{_us(row['flow_rate']['median_us'])} ({row['iterations']}) | "
            f"{r['single']:.3g} / {r['batch']:.3g} / {r['flow_rate']:.3g} |"
        )
    lines += [
        "",
        "### Accuracy against the 40-digit reference",
        "",
        "| ink | φ = σ_y/σ_w | Q error | u_max error | plug radius error | G error (flow-rate drive) "
        "| Newton iterations |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in results["accuracy"]:
        er = row["relative_error"]
        lines.append(
            f"| {row['label']} | {row['phi']:.6g} | {_err(er['flow_rate'])} | {_err(er['u_max'])} | "
            f"{_err(er['plug_radius'])} | {_err(er['pressure_gradient'])} | {row['iterations']} |"
        )
    lines += [
        "",
        "### Papanastasiou regularisation error",
        "",
        'Relative error of Q of `pipe.solve(Regularized(ink, "papanastasiou", M=M))` (the exact flow of the '
        "regularised law, default exact method) against the 40-digit plug solution, at φ = 0.5. The error "
        "times M tends to a constant (first order in 1/M); the fitted order is the slope over M ≥ "
        f"{cfg['order_min_growth_time']:g} s. M γ̇_w is the stress-growth time in units of the wall shear "
        "time; η/(σ_y M) is the small parameter of `docs/pipe.md` (η = m or η_p or η_c).",
        "",
        "| ink | M [s] | M γ̇_w | η/(σ_y M) | Q error | error × M [s] | local order |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in reg:
        for i, (mm, err) in enumerate(zip(r["growth_times"], r["flow_rate_error"], strict=True)):
            local = f"{r['local_orders'][i - 1]:.2f}" if i > 0 else "—"
            lines.append(
                f"| {r['label']} | {mm:g} | {mm * r['wall_shear_rate']:.3g} | "
                f"{r['viscosity_scale'] / (r['tau_y'] * mm):.1e} | {_err(err)} | {err * mm:.3g} | {local} |"
            )
        lines.append(
            f"| {r['label']} | exact plug | — | — | {_err(r['exact_plug_error'])} | — | "
            f"fitted order **{r['order']:.3f}** |"
        )
    return "\n".join(lines).rstrip() + "\n"


def console_summary(results: dict):
    s = results["summary"]
    e = s["max_relative_error"]
    yield (
        f"  max errors: Q {e['flow_rate']:.1e}, u_max {e['u_max']:.1e}, r_p {e['plug_radius']:.1e}, "
        f"G {e['pressure_gradient']:.1e}; Newton {s['iterations_min']}–{s['iterations_max']}"
    )
    for row in results["timing"]["rows"].values():
        yield (
            f"  {row['label']:28s} single {row['single']['median_us']:7.1f} µs  batch "
            f"{row['batch']['median_us']:6.2f} µs/solve  flow rate {row['flow_rate']['median_us']:7.1f} µs"
        )
    for r in results["regularisation"]:
        yield f"  Papanastasiou {r['label']}: order {r['order']:.3f}, error {r['flow_rate_error'][-1]:.1e} at M = {r['growth_times'][-1]:g} s"


def main(argv=None) -> int:
    return _common.script_main(
        __doc__,
        SECTION,
        run_benchmark,
        markdown_section,
        argv,
        summary=console_summary,
        quick="fewer cases, M values and repeats, batch of 100 (< 30 s)",
        quiet=True,
    )


if __name__ == "__main__":
    sys.exit(main())
