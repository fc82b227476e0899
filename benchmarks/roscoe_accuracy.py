"""Accuracy against a 40-digit mpmath reference and cost of the Roscoe steady-shear solvers.

The reference (computed here with mpmath at 40 digits, independent of jaxprint) follows the thesis procedure
(A.104)–(A.109) in ``roscoe.md`` §4.1: for a prescribed α1 it finds α2 from (A.105) with the corrected sign of
(A.89) by a bracketing root find, with Carlson's R_D (``mpmath.elliprd``) and divided-difference g′ (harmless
at 40 digits), then θ from (A.107) in its printed form and Ca from (A.108). The states are therefore exact for
their Ca, which is handed to the solvers as a float64 number. Errors are relative, maximised over α1, α2, α3,
θ, ν/κ, D and σ_vM/µ and over the reference points (7 (w, φ) groups × α1 from 1 + 1e-5 to 4, Ca from 1e-5 to
about 6).

Solvers measured:

* ``steady_shear`` (pointwise Newton continuation) at several Carlson duplication-step counts and Newton
  tolerances;
* ``steady_shear_curve`` (the w-only shape family, Chebyshev interpolation, then a 1-D Newton per point) at
  several node counts;
* a straightforward SciPy implementation (``scipy.special.elliprd``, difference-quotient g′, one ``brentq`` on α2
  inside one ``brentq`` on α1 per point, as the ``roscoe.md`` §4.1 pseudocode), at the default and at a tight
  ``xtol``.

Timing: every jaxprint function is jitted and compiled once, calls are synchronised with
``jax.block_until_ready``, jobs are interleaved over several rounds and medians reported. *Single*: one point
per call (the dispatch of a jitted call included). *Curve*: one call for a 1000-point D(Ca) curve, Ca from 1e-3
to 3 (w = 0: to 0.84, below its fold), reported per curve (ms) and per point (µs); the shape-family rows include
building the family (one pointwise solve for its extent and the node solves) in the call, and ``family
prebuilt`` rows time the evaluation alone. The SciPy rows time a Python loop over the points (single: median
per point; curve: one pass over the 1000 points, or 200 points scaled up with ``--quick``).

Usage::

    .venv/bin/python benchmarks/roscoe_accuracy.py [--quick] [--output benchmarks/results/roscoe_accuracy.json]
                                                   [--markdown docs/benchmarks.md] [--figure PATH]

``--markdown`` regenerates the section between ``<!-- roscoe_accuracy:start -->`` and
``<!-- roscoe_accuracy:end -->`` (and writes ``figures/roscoe_accuracy.png`` next to it); ``--from-results FILE``
re-renders them without measuring.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import jax

jax.config.update(
    "jax_enable_x64", True
)  # the Roscoe solvers need float64 (scripts, not the library, set it)

import _common  # noqa: E402  (benchmarks/_common.py: this folder is on sys.path)
import jax.numpy as jnp  # noqa: E402
import mpmath as mp  # noqa: E402
import numpy as np  # noqa: E402
from scipy.optimize import brentq  # noqa: E402
from scipy.special import elliprd  # noqa: E402

from jaxprint import roscoe  # noqa: E402

LIBRARY_SOURCE_SHA256 = _common.library_source_hashes()
#: the section of docs/benchmarks.md this script regenerates (``jaxprint bench`` finds scripts by it)
SECTION = "roscoe_accuracy"

#: reference (w, φ) groups and stretches α1 (states with Ca > 10 or no steady state are skipped)
GROUPS = ((1.0, 1.0), (0.7, 1.0), (0.5, 1.0), (0.0, 1.0), (1.0, 0.0), (1.0, 3.0), (0.3, 0.5))
ALPHA1 = (1 + 1e-5, 1.001, 1.01, 1.1, 1.3, 1.6, 2.0, 3.0, 4.0)
QUANTITIES = ("alpha1", "alpha2", "alpha3", "theta", "tank_treading", "taylor_deformation", "von_mises")
CURVE_POINTS = 1000
CURVE_W = (1.0, 0.5, 0.0)
POINTWISE_SETTINGS = ((8, 1e-10), (8, 1e-6), (8, 1e-4), (6, 1e-10), (5, 1e-10), (4, 1e-10))
FAMILY_NODES = (16, 24, 32, 48, 64)
SCIPY_XTOL = (2e-12, 1e-15)
DEFAULT_POINTWISE = (8, 1e-10)
DEFAULT_NODES = 48


# ============================================================================================ mpmath reference


def _mp_state(alpha1, w, phi):
    """40-digit state at stretch α1 (roscoe.md §4.1): dict of the quantities and Ca, or None."""
    mp.mp.dps = 40
    a1 = mp.mpf(alpha1)
    w, phi = mp.mpf(w), mp.mpf(phi)
    cyc = ((0, 1, 2), (1, 2, 0), (2, 0, 1))

    def integrals(a2):
        x = [a1**2, a2**2, 1 / (a1 * a2) ** 2]
        g = [mp.mpf(2) / 3 * mp.elliprd(x[j], x[k], x[i]) for i, j, k in cyc]
        gp = [(g[k] - g[j]) / (x[j] - x[k]) for i, j, k in cyc]
        gpp = [g[k] - x[j] * gp[i] for i, j, k in cyc]
        return g, gp, gpp

    def n1(a2):
        return w * (a1**2 - a2**2) + (1 - w) * (1 / a2**2 - 1 / a1**2)

    def n2(a2):  # (A.89) with the corrected sign of the (1 − w) term
        return w * (a1**2 + a2**2 - 2 / (a1 * a2) ** 2) + (1 - w) * (
            2 * (a1 * a2) ** 2 - 1 / a1**2 - 1 / a2**2
        )

    def shape(a2):  # (A.105): N2 I − N1 J (∝ N2 (g″1 + g″2) − N1 (g″1 − g″2))
        _, _, gpp = integrals(a2)
        return n2(a2) * (gpp[0] + gpp[1]) - n1(a2) * (gpp[0] - gpp[1])

    upper = a1 ** mp.mpf(-0.5) * (1 - (a1 - 1) * mp.mpf(10) ** -6)
    a2 = mp.findroot(shape, (mp.mpf(10) ** -6, upper), solver="anderson", tol=mp.mpf(10) ** -70)
    _, gp, gpp = integrals(a2)
    sigma = gpp[1] * gpp[2] + gpp[2] * gpp[0] + gpp[0] * gpp[1]
    i_factor = 2 * (gpp[0] + gpp[1]) / (5 * sigma)
    s, d, p = a1**2 + a2**2, a1**2 - a2**2, a1 * a2
    k_factor = s / (5 * gp[2] * a1**2 * a2**2)  # Roscoe (43)
    q = 2 * (1 - phi) / (5 * k_factor)
    cos2 = (d / s) * (1 - q * (s / (2 * p)) ** 2) / (1 - q * (d / (2 * p)) ** 2)  # (A.107) as printed
    if not 0 < cos2 < 1:
        return None
    sin2 = mp.sqrt(1 - cos2**2)
    ca = n1(a2) / (5 * sin2 * i_factor)  # (A.108)
    a3 = 1 / (a1 * a2)
    nu = -(s - d * cos2) / (4 * p)  # (A.109)
    diffs = [
        w * (u**2 - v**2) + (1 - w) * (1 / v**2 - 1 / u**2) for u, v in ((a1, a2), (a2, a3), (a3, a1))
    ]  # (3.40)
    vm = mp.sqrt(sum(x**2 for x in diffs) / 2)  # (3.38)
    return {
        "capillary_number": float(ca),
        "alpha1": float(a1),
        "alpha2": float(a2),
        "alpha3": float(a3),
        "theta": float(mp.acos(cos2) / 2),
        "tank_treading": float(nu),
        "taylor_deformation": float((a1 - a2) / (a1 + a2)),
        "von_mises": float(vm),
    }


def reference_points() -> list[dict]:
    points = []
    for w, phi in GROUPS:
        for alpha1 in ALPHA1:
            state = _mp_state(alpha1, w, phi)
            if state is not None and state["capillary_number"] <= 10:
                points.append({"w": w, "viscosity_ratio": phi, **state})
    return points


# ============================================================================================ SciPy baseline


def scipy_state(ca, w, phi, xtol):
    """roscoe.md §4.1 in plain SciPy: brentq on α2 inside brentq on α1 (difference-quotient g′)."""
    cyc = ((0, 1, 2), (1, 2, 0), (2, 0, 1))

    def parts(a1, a2):
        x = np.array([a1 * a1, a2 * a2, 1.0 / (a1 * a2) ** 2])
        g = [2.0 / 3.0 * elliprd(x[j], x[k], x[i]) for i, j, k in cyc]
        gp = [(g[k] - g[j]) / (x[j] - x[k]) for i, j, k in cyc]
        gpp = [g[k] - x[j] * gp[i] for i, j, k in cyc]
        sigma = gpp[1] * gpp[2] + gpp[2] * gpp[0] + gpp[0] * gpp[1]
        return gp, gpp, 2 * (gpp[0] + gpp[1]) / (5 * sigma), 2 * (gpp[0] - gpp[1]) / (5 * sigma)

    def n1(a1, a2):
        return w * (a1**2 - a2**2) + (1 - w) * (1 / a2**2 - 1 / a1**2)

    def n2(a1, a2):
        return w * (a1**2 + a2**2 - 2 / (a1 * a2) ** 2) + (1 - w) * (
            2 * (a1 * a2) ** 2 - 1 / a1**2 - 1 / a2**2
        )

    def alpha2(a1):
        def f(a2):
            _, _, i, j = parts(a1, a2)
            return n2(a1, a2) * i - n1(a1, a2) * j

        upper = a1**-0.5 * (1 - min(1e-7, 1e-3 * (a1 - 1)))
        return brentq(f, 1e-6, upper, xtol=xtol * 1e-3)

    def state(a1):
        a2 = alpha2(a1)
        gp, _, i, _ = parts(a1, a2)
        s, d, p = a1**2 + a2**2, a1**2 - a2**2, a1 * a2
        q = 2 * (1 - phi) / (5 * s / (5 * gp[2] * a1**2 * a2**2))
        cos2 = (d / s) * (1 - q * (s / (2 * p)) ** 2) / (1 - q * (d / (2 * p)) ** 2)
        if not 0 < cos2 < 1:
            return a2, cos2, np.inf  # beyond the saturated shape (φ > 1): Ca = ∞
        return a2, cos2, n1(a1, a2) / (5 * np.sqrt(1 - cos2**2) * i)

    low, high = 1.0 + 1e-3 * ca, 1.0 + 2.5 * ca
    while state(high)[2] < ca:
        low, high = high, 1 + 2 * (high - 1)
    a1 = brentq(lambda a: min(state(a)[2], 1e300) - ca, low, high, xtol=xtol)
    a2, cos2, _ = state(a1)
    a3 = 1 / (a1 * a2)
    s, d, p = a1**2 + a2**2, a1**2 - a2**2, a1 * a2
    diffs = [w * (u**2 - v**2) + (1 - w) * (1 / v**2 - 1 / u**2) for u, v in ((a1, a2), (a2, a3), (a3, a1))]
    return {
        "alpha1": a1,
        "alpha2": a2,
        "alpha3": a3,
        "theta": 0.5 * np.arccos(cos2),
        "tank_treading": -(s - d * cos2) / (4 * p),
        "taylor_deformation": (a1 - a2) / (a1 + a2),
        "von_mises": np.sqrt(sum(x * x for x in diffs) / 2),
    }


# ============================================================================================ measurement


def _state_quantities(state) -> dict:
    return {
        "alpha1": state.stretches[..., 0],
        "alpha2": state.stretches[..., 1],
        "alpha3": state.stretches[..., 2],
        "theta": state.inclination,
        "tank_treading": state.tank_treading,
        "taylor_deformation": state.taylor_deformation,
        "von_mises": state.von_mises,
    }


def _errors(values: dict, refs: list[dict]) -> dict:
    out = {}
    for name in QUANTITIES:
        got = np.asarray(values[name], dtype=float)
        exact = np.array([r[name] for r in refs])
        out[name] = float(np.max(np.abs(got / exact - 1)))
    out["max"] = max(out.values())
    return out


def _pad(values, size):
    values = np.asarray(values, dtype=float)
    return np.concatenate([values, np.full(size - values.size, values[0])])


def time_round_robin(jobs: dict, rounds: int, calls: int) -> dict:
    """Seconds per call of each zero-argument job, interleaved over ``rounds`` rounds (order rotated)."""
    names = list(jobs)
    samples = {name: [] for name in names}
    for r in range(rounds):
        shift = r % len(names)
        for name in names[shift:] + names[:shift]:
            jax.block_until_ready(jobs[name]())  # untimed: caches warm
            for _ in range(calls):
                start = time.perf_counter()
                jax.block_until_ready(jobs[name]())
                samples[name].append(time.perf_counter() - start)
    return {name: np.asarray(v) for name, v in samples.items()}


def _curve_ca(w):
    return np.geomspace(1e-3, 0.84 if w == 0.0 else 3.0, CURVE_POINTS)


def run_benchmark(quick: bool, verbose: bool = True) -> dict:
    started = time.perf_counter()

    def log(message):
        if verbose:
            print(f"[{time.perf_counter() - started:6.1f} s] {message}", file=sys.stderr, flush=True)

    load_start = _common.load_average()
    refs = reference_points()
    log(f"{len(refs)} mpmath reference states")
    ref_ca = np.array([r["capillary_number"] for r in refs])
    ref_w = np.array([r["w"] for r in refs])
    ref_phi = np.array([r["viscosity_ratio"] for r in refs])
    pointwise = POINTWISE_SETTINGS[:3] + POINTWISE_SETTINGS[4:5] if quick else POINTWISE_SETTINGS
    nodes_list = (24, 48) if quick else FAMILY_NODES
    rounds, calls = (3, 3) if quick else (7, 5)
    results = {"reference_points": len(refs), "pointwise": [], "family": [], "scipy": []}

    # ---------------------------------------------------------------- pointwise Newton
    jobs, rows = {}, []
    for steps, tol in pointwise:
        options = dict(tolerance=tol, duplication_steps=steps, throw=False)

        def batch(ca, w, phi, options=options):
            return _state_quantities(roscoe.steady_shear(ca, w, phi, **options))

        batched = jax.jit(batch)
        values = batched(_pad(ref_ca, CURVE_POINTS), _pad(ref_w, CURVE_POINTS), _pad(ref_phi, CURVE_POINTS))
        values = {k: np.asarray(v)[: len(refs)] for k, v in values.items()}
        label = f"steady_shear steps={steps}, tol={tol:g}"
        row = {"label": label, "steps": steps, "tolerance": tol, "errors": _errors(values, refs)}
        single = jax.jit(
            lambda ca, options=options: _state_quantities(roscoe.steady_shear(ca, 0.7, 1.0, **options))
        )
        jax.block_until_ready(single(0.5))
        jobs[label + "|single"] = lambda f=single: f(0.5)
        for w in CURVE_W:
            ca = jnp.asarray(_curve_ca(w))
            curve = jax.jit(
                lambda ca, w=w, options=options: roscoe.steady_shear(ca, w, 1.0, **options).taylor_deformation
            )
            jax.block_until_ready(curve(ca))
            jobs[f"{label}|curve w={w:g}"] = lambda f=curve, ca=ca: f(ca)
        rows.append(row)
        log(f"compiled {label}: max error {row['errors']['max']:.1e}")
    results["pointwise"] = rows

    # ---------------------------------------------------------------- shape family
    frows = []
    for nodes in nodes_list:
        values = {k: np.zeros(len(refs)) for k in QUANTITIES}
        for w in sorted(set(ref_w)):
            mask = ref_w == w
            family = roscoe.shape_family(
                w,
                capillary_number=float(ref_ca[mask].max()),
                viscosity_ratio=float(ref_phi[mask].min()),
                nodes=nodes,
            )
            ca, phi = _pad(ref_ca[mask], CURVE_POINTS), _pad(ref_phi[mask], CURVE_POINTS)
            state = roscoe.steady_shear_curve(ca, viscosity_ratio=phi, family=family, throw=False)
            for k, v in _state_quantities(state).items():
                values[k][mask] = np.asarray(v)[: int(mask.sum())]
        label = f"steady_shear_curve nodes={nodes}"
        row = {"label": label, "nodes": nodes, "errors": _errors(values, refs)}
        for w in CURVE_W:
            ca = jnp.asarray(_curve_ca(w))
            full = jax.jit(
                lambda ca, w=w, nodes=nodes: (
                    roscoe.steady_shear_curve(ca, w, nodes=nodes, throw=False).taylor_deformation
                )
            )
            jax.block_until_ready(full(ca))
            jobs[f"{label}|curve w={w:g}"] = lambda f=full, ca=ca: f(ca)
            family = roscoe.shape_family(w, capillary_number=float(ca[-1]), nodes=nodes)
            prebuilt = jax.jit(
                lambda ca, fam: roscoe.steady_shear_curve(ca, family=fam, throw=False).taylor_deformation
            )
            jax.block_until_ready(prebuilt(ca, family))
            jobs[f"{label}|prebuilt w={w:g}"] = lambda f=prebuilt, ca=ca, fam=family: f(ca, fam)
        single_family = roscoe.shape_family(0.7, capillary_number=3.0, nodes=nodes)
        single = jax.jit(
            lambda ca, fam: roscoe.steady_shear_curve(ca, family=fam, throw=False).taylor_deformation
        )
        jax.block_until_ready(single(jnp.asarray(0.5), single_family))
        jobs[f"{label}|single"] = lambda f=single, fam=single_family: f(jnp.asarray(0.5), fam)
        frows.append(row)
        log(f"compiled {label}: max error {row['errors']['max']:.1e}")
    results["family"] = frows

    log(f"timing {len(jobs)} jaxprint jobs ({rounds} rounds × {calls} calls)")
    samples = time_round_robin(jobs, rounds, calls)
    for row in rows + frows:
        label = row["label"]
        row["single_us"] = float(np.median(samples[label + "|single"]) * 1e6)
        row["curve_ms"] = {
            f"{w:g}": float(np.median(samples[f"{label}|curve w={w:g}"]) * 1e3) for w in CURVE_W
        }
        row["curve_per_point_us"] = {k: v * 1e3 / CURVE_POINTS for k, v in row["curve_ms"].items()}
        if f"{label}|prebuilt w=1" in samples:
            row["prebuilt_curve_ms"] = {
                f"{w:g}": float(np.median(samples[f"{label}|prebuilt w={w:g}"]) * 1e3) for w in CURVE_W
            }

    # ---------------------------------------------------------------- SciPy
    for xtol in SCIPY_XTOL:
        per_point, values = [], {k: [] for k in QUANTITIES}
        for ref in refs:
            start = time.perf_counter()
            state = scipy_state(ref["capillary_number"], ref["w"], ref["viscosity_ratio"], xtol)
            per_point.append(time.perf_counter() - start)
            for k in QUANTITIES:
                values[k].append(state[k])
        n_curve = 200 if quick else CURVE_POINTS
        ca = _curve_ca(0.5)[:: CURVE_POINTS // n_curve]
        start = time.perf_counter()
        for c in ca:
            scipy_state(c, 0.5, 1.0, xtol)
        curve_s = (time.perf_counter() - start) * CURVE_POINTS / len(ca)
        label = f"SciPy brentq xtol={xtol:g}"
        results["scipy"].append(
            {
                "label": label,
                "xtol": xtol,
                "errors": _errors(values, refs),
                "single_us": float(np.median(per_point) * 1e6),
                "curve_ms": {"0.5": curve_s * 1e3},
                "curve_per_point_us": {"0.5": curve_s * 1e6 / CURVE_POINTS},
                "curve_points_timed": len(ca),
            }
        )
        log(f"{label}: max error {results['scipy'][-1]['errors']['max']:.1e}, {curve_s:.1f} s per curve")

    results["machine"] = machine_info()
    results["machine"]["load_average_start"] = load_start
    results["machine"]["load_average_end"] = _common.load_average()
    results["quick"] = quick
    results["wall_time_s"] = time.perf_counter() - started
    results["command"] = " ".join(["python", *sys.argv])
    return results


# ============================================================================================ machine


MACHINE_KEYS = (*_common.MACHINE_KEYS[:11], "git", "jaxprint_version", "library_source_sha256")


def machine_info() -> dict:
    return _common.machine_info(MACHINE_KEYS, library_source_sha256=LIBRARY_SOURCE_SHA256)


# ============================================================================================ report


def _err(x: float) -> str:
    return f"{x:.1e}"


def _num(x: float) -> str:
    if x >= 100:
        return f"{x:,.0f}"
    if x >= 10:
        return f"{x:.1f}"
    return f"{x:.2f}"


def _rows(results):
    return results["pointwise"] + results["family"] + results["scipy"]


def markdown_section(results: dict, figure_link: str | None) -> str:
    m = results["machine"]
    default = next(r for r in results["pointwise"] if (r["steps"], r["tolerance"]) == DEFAULT_POINTWISE)
    family = next((r for r in results["family"] if r["nodes"] == DEFAULT_NODES), results["family"][-1])
    scipy_default = results["scipy"][0]
    lines = [
        "## Roscoe steady shear: accuracy and cost (`benchmarks/roscoe_accuracy.py`)",
        "",
        _common.generated_note(SECTION, m["date"], results["quick"]),
        "",
        f"**Machine.** {m['cpu_model']}, {m['cpus_available']} cores available (shared with other jobs; load "
        f"average {m.get('load_average_start')} at the start, {m.get('load_average_end')} at the end), backend "
        f"`{m['backend']}`, JAX {m['jax']} / jaxlib {m['jaxlib']}, float64. The run took "
        f"{results['wall_time_s']:.0f} s.",
        "",
        f"**Protocol.** Errors are relative to a 40-digit mpmath reference ({results['reference_points']} states: "
        "7 (w, φ) groups, α1 from 1 + 1e-5 to 4, Ca from 1e-5 to about 6; the thesis procedure (A.104)–(A.109) "
        "at prescribed α1, so each state is exact for its Ca) and maximised over α1, α2, α3, θ, ν/κ, D and "
        "σ_vM/µ. *Single*: one jitted call for one point (dispatch included). *Curve*: one jitted call for a "
        f"{CURVE_POINTS}-point D(Ca) curve, Ca from 1e-3 to 3 (w = 0: to 0.84, below its fold); the "
        "`steady_shear_curve` times include building the shape family in the call, *prebuilt* times reuse one. "
        "Medians of interleaved rounds; absolute times on a shared machine vary between runs, compare within one "
        "run. SciPy: the `roscoe.md` §4.1 procedure in plain Python (`brentq` on α2 inside `brentq` on α1, "
        "`scipy.special.elliprd`, difference-quotient g′), timed as a loop over the points.",
        "",
        "### Headline",
        "",
        f"* `steady_shear` (default: {DEFAULT_POINTWISE[0]} duplication steps, tolerance {DEFAULT_POINTWISE[1]:g}): "
        f"max error {_err(default['errors']['max'])}; {_num(default['single_us'])} µs for one point; a "
        f"{CURVE_POINTS}-point curve in {_num(default['curve_ms']['1'])} ms (w = 1), "
        f"{_num(default['curve_ms']['0.5'])} ms (w = 0.5), {_num(default['curve_ms']['0'])} ms (w = 0).",
        f"* `steady_shear_curve` ({family['nodes']} nodes): max error {_err(family['errors']['max'])}; a "
        f"{CURVE_POINTS}-point curve in {_num(family['curve_ms']['1'])} / {_num(family['curve_ms']['0.5'])} / "
        f"{_num(family['curve_ms']['0'])} ms (w = 1 / 0.5 / 0) including the family; "
        + (
            f"{_num(family['prebuilt_curve_ms']['0.5'])} ms with a prebuilt family (w = 0.5)."
            if "prebuilt_curve_ms" in family
            else ""
        ),
        f"* SciPy (xtol = {scipy_default['xtol']:g}): max error {_err(scipy_default['errors']['max'])}; "
        f"{_num(scipy_default['single_us'] / 1e3)} ms per point, {_num(scipy_default['curve_ms']['0.5'] / 1e3)} s "
        f"per {CURVE_POINTS}-point curve: `steady_shear` is {scipy_default['curve_ms']['0.5'] / default['curve_ms']['0.5']:,.0f}× "
        f"and `steady_shear_curve` {scipy_default['curve_ms']['0.5'] / family['curve_ms']['0.5']:,.0f}× faster "
        f"per curve (w = 0.5), {scipy_default['single_us'] / default['single_us']:,.0f}× per single point.",
        "",
        "### All settings",
        "",
        "| setting | max error | α1 | θ | ν/κ | σ_vM/µ | µs, single | ms per curve (w = 1 / 0.5 / 0) | µs per point in a curve (w = 0.5) | ms, prebuilt family (w = 0.5) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in _rows(results):
        e = r["errors"]
        curve = r["curve_ms"]
        curves = " / ".join(_num(curve[k]) if k in curve else "—" for k in ("1", "0.5", "0"))
        prebuilt = _num(r["prebuilt_curve_ms"]["0.5"]) if "prebuilt_curve_ms" in r else "—"
        lines.append(
            f"| {r['label']} | {_err(e['max'])} | {_err(e['alpha1'])} | {_err(e['theta'])} | "
            f"{_err(e['tank_treading'])} | {_err(e['von_mises'])} | {_num(r['single_us'])} | {curves} | "
            f"{_num(r['curve_per_point_us']['0.5'])} | {prebuilt} |"
        )
    lines += ["", "### Observations", ""]
    lines += [f"* {o}" for o in observations(results)]
    if figure_link:
        lines += ["", f"![max relative error against time per point in a 1000-point curve]({figure_link})"]
    return "\n".join(lines) + "\n"


def observations(results: dict) -> list[str]:
    out = []
    by_steps = {r["steps"]: r for r in results["pointwise"] if r["tolerance"] == 1e-10}
    if len(by_steps) > 1 and 8 in by_steps:
        fewest = min(by_steps)
        saving = 1 - by_steps[fewest]["curve_ms"]["0.5"] / by_steps[8]["curve_ms"]["0.5"]
        out.append(
            "Carlson duplication steps set the integral accuracy: "
            + ", ".join(f"{s} steps {_err(by_steps[s]['errors']['max'])}" for s in sorted(by_steps))
            + f"; {fewest} instead of 8 steps save {saving:.0%} of the curve time (the Newton iterations, with "
            "their Jacobians, dominate)."
        )
    by_tol = {r["tolerance"]: r for r in results["pointwise"] if r["steps"] == 8}
    if len(by_tol) > 1:
        out.append(
            "Newton tolerance (the last step's size; the error after it is about its square): "
            + ", ".join(f"{t:g}: {_err(by_tol[t]['errors']['max'])}" for t in sorted(by_tol, reverse=True))
            + "."
        )
    fam = results["family"]
    if fam:
        out.append(
            "Shape-family nodes: "
            + ", ".join(f"{r['nodes']}: {_err(r['errors']['max'])}" for r in fam)
            + " (Chebyshev interpolation converges exponentially until the rounding floor)."
        )
    sc = results["scipy"]
    if sc:
        out.append(
            "The SciPy baseline loses digits at small Ca, where its difference-quotient g′ and the stress "
            "differences of nearly equal squares cancel (σ_vM/µ carries the largest error), and is limited by "
            "`brentq`'s tolerance: "
            + ", ".join(f"xtol {r['xtol']:g}: {_err(r['errors']['max'])}" for r in sc)
            + "."
        )
    return out


def write_figure(results: dict, path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(6.4, 4.2), layout="constrained")
    FigureCanvasAgg(figure)
    ax = figure.subplots()
    styles = (
        ("pointwise", "o", "C0", "steady_shear"),
        ("family", "s", "C1", "steady_shear_curve"),
        ("scipy", "^", "C3", "SciPy brentq"),
    )
    for key, marker, color, name in styles:
        rows = results[key]
        if not rows:
            continue
        x = [r["curve_per_point_us"]["0.5"] for r in rows]
        y = [max(r["errors"]["max"], 1e-17) for r in rows]
        ax.loglog(x, y, marker, color=color, label=name)
        for r, xi, yi in zip(rows, x, y, strict=True):
            short = (
                r["label"]
                .replace("steady_shear_curve ", "")
                .replace("steady_shear ", "")
                .replace("SciPy brentq ", "")
            )
            ax.annotate(short, (xi, yi), fontsize=6, xytext=(3, 3), textcoords="offset points")
    ax.set_xlabel(f"µs per point in a {CURVE_POINTS}-point curve (w = 0.5)")
    ax.set_ylabel("max relative error vs 40-digit mpmath")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=130)


def console_summary(results: dict):
    """The lines printed after a run: error and times per solver setting."""
    for r in _rows(results):
        yield (
            f"  {r['label']:38s} max err {r['errors']['max']:.1e}  single {r['single_us']:10.1f} µs  "
            f"curve(w=0.5) {r['curve_ms']['0.5']:10.2f} ms"
        )


def main(argv=None) -> int:
    return _common.script_main(
        __doc__,
        SECTION,
        run_benchmark,
        markdown_section,
        argv,
        figure=write_figure,
        summary=console_summary,
        quick="fewer settings, repeats and SciPy points",
        quiet=True,
    )


if __name__ == "__main__":
    raise SystemExit(main())
