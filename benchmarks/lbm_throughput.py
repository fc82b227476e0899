"""Throughput of the lattice Boltzmann step (million lattice-node updates per second, MLUPS) against the
memory-bandwidth bound of the machine.

What is timed: ``jaxprint.lbm.run`` (one compiled ``lax.scan`` over the steps) on a fully periodic D3Q19 box of
N³ nodes, for the BGK, TRT and MRT collisions, a Newtonian (τ = 0.8) or a strongly shear-thinning Cross ink
(generalized Newtonian relaxation: the implicit local shear rate by Newton iterations at every node), with and
without a uniform body force (Guo forcing), float32 (and float64 rows). The initial state is a shear wave
(u_z = 0.02 sin 2πx/N), so the shear rates are not trivially zero; the cost of the step does not depend on the
data. ``config.diagnostics=False`` (the per-step min τ / max speed reductions; one row measures their cost).

Protocol: every configuration is compiled first (the compile time is recorded), then timed round-robin
(interleaved, so a change of the load of the shared machine hits all configurations alike): in each round
every configuration runs ``steps`` steps once (synchronised with ``block_until_ready``); MLUPS =
N³ × steps / time, median (and min/max) over the rounds. Compare the ratios within one run.

Bandwidth bound: a STREAM-like jitted JAX kernel on arrays of the size of the LB state (19 N³ values): *scale*
y = a x (one read and one write per value, the LB step's pattern) and *triad* z = x + a z, each repeated 20
times in place inside one jitted ``fori_loop`` (one kernel per call would mostly time the page faults of a
freshly allocated output). A D3Q19 step must
read 19 and write 19 populations per node: 152 bytes per node in float32 (304 in float64), not counting the
write-allocate read of the destination (a further 76 bytes per node unless the stores stream past the cache).
Since *scale* has the same pattern (and the same write-allocate behaviour) as the LB step, the bound is
MLUPS_max = (bandwidth of *scale*, counting 2 × 4 bytes per value) / 152 bytes; the table gives each
configuration's fraction of it.

``--layout-study`` (also part of the table run) times a minimal standalone BGK D3Q19 step in several memory
layouts (populations first (19, X, Y, Z) as the library, populations last (X, Y, Z, 19), and the 19
populations carried as a tuple of separate arrays) next to the library's step, so the layout is chosen by
measurement on the backend at hand. The script uses whatever ``jax.devices()`` gives (CPU or GPU, unchanged);
with several devices it also times ``sharded_run``.

Usage::

    .venv/bin/python benchmarks/lbm_throughput.py --size 64 --steps 30 --collision bgk [--ink cross]
        [--body-force] [--dtype float32|float64] [--repeats 3] --json      # one configuration, one JSON line
    .venv/bin/python benchmarks/lbm_throughput.py [--quick] [--output PATH] [--markdown docs/benchmarks.md]
        [--from-results FILE]                                               # the table
    .venv/bin/python benchmarks/lbm_throughput.py --layout-study [--size 64] --json
"""

from __future__ import annotations

import argparse
import contextlib
import json
import statistics
import sys
import time

import _common  # noqa: E402  (benchmarks/_common.py: this folder is on sys.path)
import jax
import jax.numpy as jnp
import numpy as np

from jaxprint import lbm
from jaxprint.rheology import Cross

LIBRARY_SOURCE_SHA256 = _common.library_source_hashes()
#: the section of docs/benchmarks.md this script regenerates
SECTION = "lbm_throughput"

#: Steps per timed call for each box size (about 5–10 M node updates per call).
STEPS = {32: 200, 48: 60, 64: 30, 96: 10, 128: 5}
#: Newtonian relaxation time and the shear-thinning ink (lattice units: τ0 = 2, τ∞ = 0.53, α = 0.8)
RELAXATION_TIME = 0.8
INK = {"eta0": 0.5, "K": 10.0, "alpha": 0.8, "eta_inf": 0.01}
BODY_FORCE = (0.0, 0.0, 1e-6)
BYTES_PER_NODE = {"float32": 19 * 4 * 2, "float64": 19 * 8 * 2}


# ============================================================================================ cases


def _x64(dtype: str):
    """float64 rows run with x64 enabled; float32 rows without (the library's default precision)."""
    return jax.enable_x64(True) if dtype == "float64" else contextlib.nullcontext()


def _shear_wave(size: int) -> np.ndarray:
    """u_z = 0.02 sin(2πx/N), u_x = u_y = 0 (the initial state of every timed run)."""
    u = np.zeros((3, size, size, size))
    u[2] = 0.02 * np.sin(2 * np.pi * np.arange(size) / size)[:, None, None]
    return u


class Case:
    """One configuration: compiled ``lbm.run`` of ``steps`` steps and its state."""

    def __init__(self, size, collision, ink, body_force, dtype, steps=None, diagnostics=False, label=None):
        self.size, self.collision, self.ink, self.body_force, self.dtype = (
            size,
            collision,
            ink,
            body_force,
            dtype,
        )
        self.diagnostics = diagnostics
        self.steps = int(steps or STEPS.get(size, max(2, int(8e6 / size**3))))
        self.label = label
        self.times: list[float] = []
        with _x64(dtype):
            self.config = lbm.LBMConfig(
                (size,) * 3,
                collision=collision,
                newtonian=ink == "newtonian",
                body_force=body_force,
                dtype=dtype,
                diagnostics=diagnostics,
            )
            self.f = lbm.initial_state(self.config, velocity=_shear_wave(size))
            force = jnp.asarray(BODY_FORCE) if body_force else None
            if ink == "newtonian":
                self.params = lbm.LBMParams(relaxation_time=RELAXATION_TIME, body_force=force)
            else:
                self.params = lbm.LBMParams(ink=Cross(**INK), body_force=force)
            start = time.perf_counter()
            self.f = self._advance(self.f)
            self.compile_s = time.perf_counter() - start

    def _advance(self, f):
        out, _ = lbm.run(self.config, f, self.params, self.steps)
        return jax.block_until_ready(out)

    def time_once(self) -> float:
        with _x64(self.dtype):
            start = time.perf_counter()
            self.f = self._advance(self.f)
            elapsed = time.perf_counter() - start
        self.times.append(elapsed)
        return elapsed

    def mlups(self, elapsed: float) -> float:
        return self.size**3 * self.steps / elapsed / 1e6

    def row(self) -> dict:
        rates = [self.mlups(t) for t in self.times]
        finite = bool(np.all(np.isfinite(np.asarray(self.f, dtype=float))))
        return {
            "label": self.label,
            "size": self.size,
            "nodes": self.size**3,
            "steps": self.steps,
            "collision": self.collision,
            "ink": self.ink,
            "body_force": self.body_force,
            "dtype": self.dtype,
            "diagnostics": self.diagnostics,
            "mlups": statistics.median(rates),
            "mlups_min": min(rates),
            "mlups_max": max(rates),
            "mlups_rounds": rates,
            "seconds_per_call_median": statistics.median(self.times),
            "compile_s": self.compile_s,
            "finite": finite,
        }


def _round_robin(cases: list, rounds: int, verbose: bool) -> None:
    for r in range(rounds):
        for case in cases:
            case.time_once()
        if verbose:
            print(f"  round {r + 1}/{rounds} done (load {_common.load_average()})", file=sys.stderr)


# ============================================================================================ bandwidth


#: STREAM-kernel iterations inside one jitted call: the buffers are reused in place, so the time is not
#: dominated by the page faults of freshly allocated outputs (as it would be for one kernel per call)
STREAM_ITERATIONS = 20


def bandwidth(size: int, dtype: str = "float32", repeats: int = 5) -> dict:
    """STREAM-like scale and triad on 19 size³ values: GB/s counting the bytes read and written (no
    write-allocate), each call ``STREAM_ITERATIONS`` kernels in a ``fori_loop``."""
    with _x64(dtype):
        n = 19 * size**3
        x = jnp.linspace(0.0, 1.0, n, dtype=dtype)
        y = jnp.linspace(1.0, 2.0, n, dtype=dtype)
        a = jnp.asarray(0.999, dtype)
        k = STREAM_ITERATIONS

        @jax.jit
        def scale(x):
            return jax.lax.fori_loop(0, k, lambda _, x: a * x, x)

        @jax.jit
        def triad(x, y):
            # z <- x + a z: two arrays read, one written in place per iteration (z depends on the previous
            # iteration, so the loop cannot be hoisted)
            return jax.lax.fori_loop(0, k, lambda _, z: x + a * z, y)

        jax.block_until_ready(scale(x))
        jax.block_until_ready(triad(x, y))
        item = jnp.dtype(dtype).itemsize
        out = {"size": size, "values": n, "bytes": n * item, "dtype": dtype, "iterations_per_call": k}
        for name, fn, args, moved in (("scale", scale, (x,), 2), ("triad", triad, (x, y), 3)):
            times = []
            for _ in range(repeats):
                start = time.perf_counter()
                jax.block_until_ready(fn(*args))
                times.append(time.perf_counter() - start)
            best, median = min(times), statistics.median(times)
            out[name] = {
                "gb_per_s_median": k * moved * n * item / median / 1e9,
                "gb_per_s_best": k * moved * n * item / best / 1e9,
            }
        out["mlups_bound_scale"] = out["scale"]["gb_per_s_median"] * 1e9 / BYTES_PER_NODE[dtype] / 1e6
    return out


# ============================================================================================ layout study

_LAT = lbm.D3Q19


def _signed_sum(values, signs):
    """Σ sᵢ xᵢ for signs sᵢ in {−1, 0, 1}, as additions and negations only (``None`` if every sign is 0)."""
    total = None
    for x, sign in zip(values, signs, strict=True):
        if sign == 0:
            continue
        term = x if sign > 0 else -x
        total = term if total is None else total + term
    return total


def _moments(fs):
    c = _LAT.c
    rho = fs[0]
    for i in range(1, 19):
        rho = rho + fs[i]
    return rho, [_signed_sum(fs, c[:, a]) for a in range(3)]


def _bgk_post(fs, omega, moments):
    """BGK collision of a list of 19 arrays (no force) from the moments (ρ, j): the same arithmetic in every
    layout. (ρ, u) are materialised once (``optimization_barrier``); without it XLA fuses the 19-term sums
    into each direction's streaming fusion and recomputes them 19 times (about 5x slower on CPU)."""
    c, w = _LAT.c, _LAT.w
    rho, j = moments
    inv = 1.0 / rho
    u = [ja * inv for ja in j]
    rho, u = jax.lax.optimization_barrier((rho, u))
    usq = u[0] * u[0] + u[1] * u[1] + u[2] * u[2]
    base = 1.0 - 1.5 * usq
    post = []
    for i in range(19):
        cu = _signed_sum(u, c[i])
        feq = w[i] * rho * (base if cu is None else base + 3.0 * cu + 4.5 * cu * cu)
        post.append(fs[i] - omega * (fs[i] - feq))
    return post


def _dot_moments(f, axis: int):
    """ρ and j as one matrix product over the population axis (the library's way)."""
    table = np.stack([np.ones(19)] + [_LAT.c[:, a].astype(float) for a in range(3)]).astype(np.float32)
    if axis == 0:
        m = jnp.tensordot(jnp.asarray(table), f, axes=(1, 0), precision=jax.lax.Precision.HIGHEST)
        return m[0], [m[1], m[2], m[3]]
    m = jnp.tensordot(f, jnp.asarray(table), axes=(-1, 1), precision=jax.lax.Precision.HIGHEST)
    return m[..., 0], [m[..., 1], m[..., 2], m[..., 3]]


def _roll(x, shift, axes):
    nonzero = [(int(s), a) for s, a in zip(shift, axes, strict=True) if s != 0]
    if not nonzero:
        return x
    return jnp.roll(x, tuple(s for s, _ in nonzero), axis=tuple(a for _, a in nonzero))


#: layouts of the study: (name, population axis or "tuple", moments by "sum" or "dot")
LAYOUTS = (
    ("q_first_sum", 0, "sum"),
    ("q_first_dot", 0, "dot"),
    ("q_last_sum", -1, "sum"),
    ("q_last_dot", -1, "dot"),
    ("tuple_sum", "tuple", "sum"),
)


def _layout_runner(axis, moments: str, steps: int):
    omega = 1.0 / RELAXATION_TIME

    def step(f):
        fs = list(f) if axis == "tuple" else [jnp.take(f, i, axis=axis) for i in range(19)]
        mom = _moments(fs) if moments == "sum" else _dot_moments(f, axis)
        post = _bgk_post(fs, omega, mom)
        streamed = [_roll(post[i], _LAT.c[i], (0, 1, 2)) for i in range(19)]
        return tuple(streamed) if axis == "tuple" else jnp.stack(streamed, axis=axis)

    @jax.jit
    def run(f):
        return jax.lax.scan(lambda f, _: (step(f), None), f, None, length=steps)[0]

    return run


def layout_study(size: int, rounds: int, verbose: bool = True) -> dict:
    """Standalone BGK D3Q19 (periodic, float32, no force) in several layouts, and the library's step."""
    steps = STEPS.get(size, max(2, int(8e6 / size**3)))
    f_first = lbm.initial_state(lbm.LBMConfig((size,) * 3), velocity=_shear_wave(size))
    initial = {0: f_first, -1: jnp.moveaxis(f_first, 0, -1), "tuple": tuple(f_first[i] for i in range(19))}
    states = {name: initial[axis] for name, axis, _ in LAYOUTS}
    runners = {name: _layout_runner(axis, moments, steps) for name, axis, moments in LAYOUTS}
    library = Case(size, "bgk", "newtonian", False, "float32", steps=steps, label="library")
    compile_s = {"library": library.compile_s}
    for name, fn in runners.items():
        start = time.perf_counter()
        states[name] = jax.block_until_ready(fn(states[name]))
        compile_s[name] = time.perf_counter() - start

    def q_first(name, state):
        axis = {n: a for n, a, _ in LAYOUTS}[name]
        if axis == "tuple":
            return np.stack([np.asarray(a) for a in state])
        return np.moveaxis(np.asarray(state), axis, 0)

    # after one call each, every layout and the library have done the same steps from the same state: they
    # compute the same step, so they must agree to float32 round-off
    reference = np.asarray(library.f)
    agree = {name: float(np.max(np.abs(q_first(name, st) - reference))) for name, st in states.items()}
    times = {name: [] for name in (*runners, "library")}
    for _ in range(rounds):
        for name, fn in runners.items():
            start = time.perf_counter()
            states[name] = jax.block_until_ready(fn(states[name]))
            times[name].append(time.perf_counter() - start)
        times["library"].append(library.time_once())
    mlups = {name: statistics.median([size**3 * steps / t / 1e6 for t in ts]) for name, ts in times.items()}
    best = max((n for n in mlups if n != "library"), key=mlups.get)
    if verbose:
        print(
            f"  layout study {size}³: " + ", ".join(f"{k} {v:.1f}" for k, v in mlups.items()), file=sys.stderr
        )
    return {
        "size": size,
        "steps": steps,
        "rounds": rounds,
        "mlups": mlups,
        "compile_s": compile_s,
        "max_difference_to_library": agree,
        "fastest_standalone": best,
    }


# ============================================================================================ table


def _table_cases(quick: bool) -> list[Case]:
    sizes = (32, 64) if quick else (32, 64, 96, 128)
    specs = []
    # every combination at 64³
    for collision in ("bgk", "trt", "mrt"):
        for ink in ("newtonian", "cross"):
            for force in (False, True):
                specs.append((64, collision, ink, force, "float32", False))
    # the size sweep for the extremes
    for size in sizes:
        if size != 64:
            specs.append((size, "bgk", "newtonian", False, "float32", False))
            specs.append((size, "mrt", "cross", True, "float32", False))
            # the same ink and force with BGK: MRT's own cost on top of the shear-thinning step
            specs.append((size, "bgk", "cross", True, "float32", False))
            if not quick:
                specs.append((size, "trt", "cross", True, "float32", False))
    # float64 and the cost of the diagnostics
    specs.append((64, "bgk", "newtonian", False, "float64", False))
    specs.append((64, "mrt", "cross", True, "float64", False))
    specs.append((64, "bgk", "newtonian", False, "float32", True))
    if quick:
        specs = [
            s for s in specs if not (s[0] == 64 and s[1] == "trt" and s[5] is False and s[4] == "float32")
        ]
    return [Case(*s[:5], diagnostics=s[5]) for s in specs]


def _sharded_rows(size: int, rounds: int) -> list[dict]:
    """With several devices: the halo and GSPMD sharded runs next to the single-device run."""
    from jaxprint._lbm import parallel as par

    devices = jax.devices()
    if len(devices) < 2 or size % len(devices):
        return []
    config = lbm.LBMConfig((size,) * 3, diagnostics=False)
    params = lbm.LBMParams(relaxation_time=RELAXATION_TIME)
    steps = STEPS.get(size, 10)
    rows = []
    for method in ("halo", "gspmd"):
        f = lbm.initial_state(config)
        f, _ = par.sharded_run(config, f, params, steps, method=method)
        jax.block_until_ready(f)
        times = []
        for _ in range(rounds):
            start = time.perf_counter()
            f, _ = par.sharded_run(config, f, params, steps, method=method)
            jax.block_until_ready(f)
            times.append(time.perf_counter() - start)
        rows.append(
            {
                "method": method,
                "devices": len(devices),
                "size": size,
                "collision": "bgk",
                "mlups": size**3 * steps / statistics.median(times) / 1e6,
            }
        )
    return rows


def run_table(quick: bool, verbose: bool = True) -> dict:
    began = time.perf_counter()
    load_start = _common.load_average()
    rounds = 2 if quick else 5
    sizes = (32, 64) if quick else (32, 64, 96, 128)
    if verbose:
        print(f"{SECTION}: devices {jax.devices()}, load {load_start}", file=sys.stderr)
    bw = [bandwidth(size) for size in sizes]
    bw64 = bandwidth(64, "float64")
    if verbose:
        for b in bw:
            print(
                f"  bandwidth {b['size']}³: scale {b['scale']['gb_per_s_median']:.1f} GB/s", file=sys.stderr
            )
    cases = []
    for case in _table_cases(quick):
        cases.append(case)
        if verbose:
            print(
                f"  compiled {case.size}³ {case.collision} {case.ink} force={case.body_force} {case.dtype} "
                f"diag={case.diagnostics}: {case.compile_s:.1f} s",
                file=sys.stderr,
            )
    _round_robin(cases, rounds, verbose)
    rows = [c.row() for c in cases]
    bound = {b["size"]: b["mlups_bound_scale"] for b in bw}
    bound_by_dtype = {"float32": bound, "float64": {64: bw64["mlups_bound_scale"]}}
    for r in rows:
        b = bound_by_dtype[r["dtype"]].get(r["size"])
        r["fraction_of_bound"] = None if b is None else r["mlups"] / b
    # headline ratios: MRT + Cross + force over BGK Newtonian without force, per size (same run)
    ratios, ratios_same_ink = {}, {}
    for size in sizes:
        pick = {
            (r["collision"], r["ink"], r["body_force"]): r["mlups"]
            for r in rows
            if r["size"] == size and r["dtype"] == "float32" and not r["diagnostics"]
        }
        if ("bgk", "newtonian", False) in pick and ("mrt", "cross", True) in pick:
            ratios[str(size)] = pick[("bgk", "newtonian", False)] / pick[("mrt", "cross", True)]
        if ("bgk", "cross", True) in pick and ("mrt", "cross", True) in pick:
            ratios_same_ink[str(size)] = pick[("bgk", "cross", True)] / pick[("mrt", "cross", True)]
    layout = layout_study(32 if quick else 64, rounds + 1, verbose)
    sharded = _sharded_rows(sizes[-1], rounds)
    return {
        "benchmark": SECTION,
        "quick": quick,
        "rounds": rounds,
        "steps_per_call": {str(k): v for k, v in STEPS.items()},
        "relaxation_time": RELAXATION_TIME,
        "ink": {"model": "Cross", **INK},
        "body_force": list(BODY_FORCE),
        "bytes_per_node_assumed": BYTES_PER_NODE,
        "machine": _common.machine_info(
            (*_common.MACHINE_KEYS, "devices", "library_source_sha256"),
            library_source_sha256=LIBRARY_SOURCE_SHA256,
        ),
        "load_average_start": load_start,
        "load_average_end": _common.load_average(),
        "bandwidth": bw,
        "bandwidth_float64_64": bw64,
        "rows": rows,
        "bgk_over_mrt_cross_force": ratios,
        "bgk_cross_force_over_mrt_cross_force": ratios_same_ink,
        "layout_study": layout,
        "sharded": sharded,
        "wall_time_s": time.perf_counter() - began,
    }


# ============================================================================================ markdown


def _fmt(x, digits=1):
    return "–" if x is None else f"{x:.{digits}f}"


def markdown_section(results: dict) -> str:
    m = results["machine"]
    bw = {b["size"]: b for b in results["bandwidth"]}
    big = max(bw)
    lines = [
        "## Lattice Boltzmann throughput (`benchmarks/lbm_throughput.py`)",
        "",
        _common.generated_note(SECTION, m["date"], results["quick"]),
        "",
        f"**Machine.** {m['cpu_model']}, {m['cpus_available']} cores available ({m['cpu_count']} in the machine), "
        f"backend `{m['backend']}` ({', '.join(m['devices'])}), JAX {m['jax']} / jaxlib {m['jaxlib']}. "
        f"**Shared with other jobs and noisy**: load average {results['load_average_start']} at the start and "
        f"{results['load_average_end']} at the end (on 2 cores a load above 2 means the benchmark got only part "
        "of the CPU). No GPU was available for this run; the script runs unchanged on one (it uses "
        f"`jax.devices()`). The run took {results['wall_time_s']:.0f} s.",
        "",
        "**Problem.** Fully periodic D3Q19 box of N³ nodes, `lbm.run` (one compiled `lax.scan`), "
        f"Newtonian τ = {results['relaxation_time']} or a strongly shear-thinning Cross ink (lattice units: "
        f"η0 = {results['ink']['eta0']}, K = {results['ink']['K']}, α = {results['ink']['alpha']}, "
        f"η∞ = {results['ink']['eta_inf']}; the implicit local shear rate by Newton iterations at every node), "
        "± a uniform body force (Guo), no per-step diagnostics unless stated. Interleaved rounds "
        f"({results['rounds']}), median MLUPS (min–max over rounds). *Bound*: the memory-bandwidth bound "
        "from a STREAM-like *scale* kernel on arrays of the state's size, counting "
        f"{results['bytes_per_node_assumed']['float32']} bytes per node in float32 (19 populations read + 19 "
        "written, 4 bytes each; write-allocate not counted, as in the *scale* measurement).",
        "",
        "**Memory bandwidth** (*scale* y = a·x and *triad* z = x + a·z, 20 in-place iterations per jitted "
        "call, median):",
        "",
        "| N³ | state [MB] | scale [GB/s] | triad [GB/s] | bound [MLUPS] |",
        "|---|---|---|---|---|",
    ]
    for size, b in sorted(bw.items()):
        lines.append(
            f"| {size}³ | {b['bytes'] / 1e6:.0f} | {b['scale']['gb_per_s_median']:.1f} | "
            f"{b['triad']['gb_per_s_median']:.1f} | {b['mlups_bound_scale']:.0f} |"
        )
    b64 = results["bandwidth_float64_64"]
    lines += [
        f"| 64³ float64 | {b64['bytes'] / 1e6:.0f} | {b64['scale']['gb_per_s_median']:.1f} | "
        f"{b64['triad']['gb_per_s_median']:.1f} | {b64['mlups_bound_scale']:.0f} (304 B/node) |",
        "",
        f"The small boxes fit in the caches, so their bound is a cache bandwidth; {big}³ "
        f"({bw[big]['bytes'] / 1e6:.0f} MB) measures main memory.",
        "",
        "**Throughput** (MLUPS, float32 unless stated):",
        "",
        "| N³ | collision | ink | body force | dtype | MLUPS (min–max) | fraction of bound | compile [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in sorted(
        results["rows"],
        key=lambda r: (r["size"], r["dtype"], r["diagnostics"], r["collision"], r["ink"], r["body_force"]),
    ):
        extra = " + diagnostics" if r["diagnostics"] else ""
        frac = r["fraction_of_bound"]
        lines.append(
            f"| {r['size']}³ | {r['collision'].upper()} | {r['ink']} | {'yes' if r['body_force'] else 'no'} | "
            f"{r['dtype']}{extra} | {r['mlups']:.1f} ({r['mlups_min']:.1f}–{r['mlups_max']:.1f}) | "
            f"{'–' if frac is None else f'{100 * frac:.0f} %'} | {r['compile_s']:.1f} |"
        )
    ratios = results["bgk_over_mrt_cross_force"]
    lay = results["layout_study"]
    lines += [
        "",
        "**Ratios.** BGK (Newtonian, no force) over MRT + Cross + body force, same run: "
        + ", ".join(f"{k}³: {v:.2f}×" for k, v in ratios.items())
        + " (issue target: within 1.5×). BGK over MRT, both with the Cross ink and the body force: "
        + ", ".join(
            f"{k}³: {v:.2f}×" for k, v in results.get("bgk_cross_force_over_mrt_cross_force", {}).items()
        )
        + ".",
        "",
        f"**Layout study** ({lay['size']}³, standalone BGK D3Q19, float32, periodic, {lay['rounds']} rounds, median "
        "MLUPS; the same arithmetic in each layout, checked to agree): "
        + ", ".join(f"{k.replace('_', '-')} {v:.1f}" for k, v in lay["mlups"].items())
        + f". Fastest standalone layout: {lay['fastest_standalone'].replace('_', '-')}.",
        "",
    ]
    if results["sharded"]:
        lines += [
            "**Sharded** (`sharded_run`, BGK): "
            + ", ".join(
                f"{r['method']} on {r['devices']} devices {r['mlups']:.1f} MLUPS" for r in results["sharded"]
            ),
            "",
        ]
    return "\n".join(lines)


# ============================================================================================ main


def single(args) -> dict:
    load = _common.load_average()
    case = Case(args.size, args.collision, args.ink, args.body_force, args.dtype, steps=args.steps)
    for _ in range(args.repeats):
        case.time_once()
    row = case.row()
    row.update(
        {
            "repeats": args.repeats,
            "device": str(jax.devices()[0]),
            "backend": jax.default_backend(),
            "load_average_start": load,
            "load_average_end": _common.load_average(),
        }
    )
    return row


def console_summary(results: dict):
    """The lines printed after a table run: MLUPS per configuration."""
    for r in results["rows"]:
        yield (
            f"  {r['size']}³ {r['collision']} {r['ink']} force={r['body_force']} {r['dtype']} "
            f"diag={r['diagnostics']}: {r['mlups']:.1f} MLUPS"
        )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=_common.description(__doc__))
    parser.add_argument("--size", type=int, default=None, help="one configuration: box of SIZE³ nodes")
    parser.add_argument("--steps", type=int, default=None, help="steps per timed call (default by size)")
    parser.add_argument("--collision", choices=("bgk", "trt", "mrt"), default="bgk")
    parser.add_argument("--ink", choices=("newtonian", "cross"), default="newtonian")
    parser.add_argument("--body-force", action="store_true", help="apply a uniform body force (Guo)")
    parser.add_argument("--dtype", choices=("float32", "float64"), default="float32")
    parser.add_argument("--repeats", type=int, default=3, help="timed calls of one configuration")
    parser.add_argument("--json", action="store_true", help="print the result as one JSON object")
    parser.add_argument("--layout-study", action="store_true", help="only the memory-layout experiment")
    _common.standard_arguments(parser, SECTION, quick="table: 32³ and 64³, fewer rows and rounds", quiet=True)
    args = parser.parse_args(argv)
    if args.layout_study:
        result = layout_study(args.size or 64, args.repeats, verbose=not args.quiet)
        print(json.dumps(_common.jsonable(result)) if args.json else result)
        return 0
    if args.size is not None:
        if args.size < 2 or (args.steps is not None and args.steps < 1) or args.repeats < 1:
            parser.error("--size must be >= 2, --steps and --repeats >= 1")
        result = single(args)
        if args.json:
            print(json.dumps(_common.jsonable(result)))
        else:
            print(
                f"{args.size}³ {args.collision} {args.ink} force={args.body_force} {args.dtype}: "
                f"{result['mlups']:.2f} MLUPS (compile {result['compile_s']:.1f} s)"
            )
        return 0
    _common.measure_or_load(
        args,
        SECTION,
        lambda: run_table(args.quick, verbose=not args.quiet),
        markdown_section,
        summary=console_summary,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
