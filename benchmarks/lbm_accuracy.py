"""Accuracy against time of the lattice Boltzmann solver on shear-thinning pipe flow: profile and flow-rate
error against ``jaxprint.pipe.solve(method="exact")`` versus resolution and wall-clock time, float32 against
float64, staircase (half-way bounce-back) against curved (interpolated bounce-back) walls.

Problem (lattice units): a periodic circular pipe of radius R along z, one node long (fully developed flow),
driven by a uniform body force G (the pressure gradient), with a strongly shear-thinning Cross ink η(γ̇) =
η∞ + (η0 − η∞)/(1 + (Kγ̇)^α), η0 = 1.5 (τ0 = 5), η∞ = η0/100, α = 0.8. The same physical problem at every R
(diffusive scaling): the dimensionless wall stress σ_w K/η0 = 3 (wall viscosity η0/24.5, τ_w ≈ 0.68) and
K = 400 R, G = 2 σ_w/R, so the centre-line velocity is about 0.05 (Mach 0.09) at every resolution. TRT
collision (Λ = 1/4), generalized Newtonian relaxation with the default τ bounds. The steady state of TRT at
fixed Λ depends only weakly on the viscosity scale in lattice units (exactly not at all for a Newtonian fluid,
Ginzburg et al. 2008), so the large viscosities (τ0 = 5) mainly shorten the transient (steps ∝ R²/ν); going
from τ0 = 2 to 5 changed the errors by a few per cent.

Run to steady state from rest: blocks of ``chunk`` ≈ R²/2 steps (one compiled ``lbm.run`` each) until the
relative change of the flow rate Q per step falls below 1e-9 (about 1e-6 of Q left in the slowest mode), or a
cap of 100 R² steps (the staircase runs converge in about 60 R²). The interpolated (curved-wall) bounce-back
does not conserve mass: in this closed periodic pipe the density drifts slowly (recorded as ``mass_change``),
Q keeps changing at ~1e-8 per step and those runs stop at the cap. Errors against the exact solution at the same R and G: the relative L2 error of u_z over the fluid
nodes (u_exact at each node's distance from the axis), the largest error relative to u_max, and the relative
error of Q = Σ u_z (per cross-section) against the exact Q. Time: wall clock of the whole run to steady state
after compilation (a warm-up call compiles first), and the compile time.

Usage::

    .venv/bin/python benchmarks/lbm_accuracy.py [--quick] [--output PATH] [--markdown docs/benchmarks.md]
                                                [--figure PATH] [--from-results FILE]

``--quick``: R = 6 and 10 only (under a minute or two). ``--markdown`` regenerates the section between
``<!-- lbm_accuracy:start -->`` and ``<!-- lbm_accuracy:end -->`` and writes ``figures/lbm_accuracy.png`` next to
it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import sys
import time
from pathlib import Path

import _common  # noqa: E402  (benchmarks/_common.py: this folder is on sys.path)
import jax
import jax.numpy as jnp
import numpy as np

from jaxprint import lbm, pipe
from jaxprint.rheology import Cross

LIBRARY_SOURCE_SHA256 = _common.library_source_hashes()
#: the section of docs/benchmarks.md this script regenerates
SECTION = "lbm_accuracy"

RADII = (6, 10, 16, 24)
QUICK_RADII = (6, 10)
ETA0, ETA_INF, ALPHA = 1.5, 0.015, 0.8
WALL_STRESS_NUMBER = 3.0  # σ_w K/η0
K_PER_RADIUS = 400.0
RATE_TOLERANCE = 1e-9  # |ΔQ|/(Q × steps) at steady state
MAX_STEPS_PER_R2 = 100  # step cap: 100 R² (the staircase runs converge in about 60 R²)


def _x64(dtype: str):
    return jax.enable_x64(True) if dtype == "float64" else contextlib.nullcontext()


@dataclasses.dataclass(frozen=True)
class Problem:
    radius: int

    @property
    def K(self) -> float:
        return K_PER_RADIUS * self.radius

    @property
    def wall_stress(self) -> float:
        return WALL_STRESS_NUMBER * ETA0 / self.K

    @property
    def body_force(self) -> float:
        return 2.0 * self.wall_stress / self.radius

    def ink(self) -> Cross:
        return Cross(eta0=ETA0, K=self.K, alpha=ALPHA, eta_inf=ETA_INF)


def exact(problem: Problem) -> pipe.PipeSolution:
    with jax.enable_x64(True):
        return pipe.solve(problem.ink(), float(problem.radius), pressure_gradient=-problem.body_force)


def run_case(problem: Problem, dtype: str, curved: bool, verbose: bool) -> dict:
    radius = problem.radius
    geometry = lbm.pipe(float(radius), 1, axis=2)
    chunk = max(50, int(round(radius * radius / 2 / 50)) * 50)
    cap = MAX_STEPS_PER_R2 * radius * radius
    solution = exact(problem)
    with _x64(dtype):
        config = lbm.LBMConfig(
            geometry, collision="trt", newtonian=False, body_force=True, dtype=dtype, curved_walls=curved
        )
        params = lbm.LBMParams(ink=problem.ink(), body_force=jnp.asarray([0.0, 0.0, problem.body_force]))
        force = params.body_force
        fluid = geometry.fluid
        f0 = lbm.initial_state(config)
        mass0 = float(np.sum(np.asarray(f0, dtype=np.float64)[:, fluid]))

        def flow_rate(f):
            _, u = lbm.macroscopic(f, force)
            return float(np.sum(np.where(fluid, np.asarray(u[2], dtype=np.float64), 0.0)))

        start = time.perf_counter()
        jax.block_until_ready(lbm.run(config, f0, params, chunk)[0])
        compile_s = time.perf_counter() - start
        start = time.perf_counter()
        f, q_old, steps, converged, info = f0, 0.0, 0, False, None
        history = []
        while steps < cap:
            f, info = lbm.run(config, f, params, chunk)
            steps += chunk
            q = flow_rate(f)
            rate = abs(q - q_old) / (abs(q) * chunk) if q else np.inf
            history.append((steps, q, rate))
            q_old = q
            if rate < RATE_TOLERANCE:
                converged = True
                break
        wall_s = time.perf_counter() - start
        _, u = lbm.macroscopic(f, force)
        uz = np.asarray(u[2], dtype=np.float64)[..., 0]
        finite = bool(np.all(np.isfinite(np.asarray(f))))
        mass_change = float(np.sum(np.asarray(f, dtype=np.float64)[:, fluid])) / mass0 - 1.0
        diag = {k: float(v) for k, v in info._asdict().items()}
    n = geometry.shape[0]
    centre = (n - 1) / 2.0
    x = np.arange(n) - centre
    r = np.sqrt(x[:, None] ** 2 + x[None, :] ** 2)
    mask = fluid[..., 0]
    with jax.enable_x64(True):
        u_exact = np.asarray(solution.velocity(jnp.asarray(np.minimum(r[mask], radius))))
    u_lb = uz[mask]
    q_exact = float(solution.flow_rate)
    row = {
        "radius": radius,
        "dtype": dtype,
        "walls": "curved" if curved else "staircase",
        "nodes": int(geometry.labels.size),
        "fluid_nodes": int(np.sum(mask)),
        "chunk": chunk,
        "steps": steps,
        "converged": converged,
        "final_rate": history[-1][2],
        "wall_s": wall_s,
        "compile_s": compile_s,
        "mlups": geometry.labels.size * steps / wall_s / 1e6,
        "u_max_exact": float(solution.u_max),
        "u_max_lb": float(np.max(u_lb)),
        "flow_rate_exact": q_exact,
        "flow_rate_lb": history[-1][1],
        "profile_l2_error": float(np.sqrt(np.sum((u_lb - u_exact) ** 2) / np.sum(u_exact**2))),
        "profile_max_error": float(np.max(np.abs(u_lb - u_exact)) / float(solution.u_max)),
        "flow_rate_error": (history[-1][1] - q_exact) / q_exact,
        "wall_shear_rate_exact": float(solution.wall_shear_rate),
        "relaxation_time_wall_exact": 0.5
        + 3.0 * float(solution.wall_shear_stress / solution.wall_shear_rate),
        "diagnostics": diag,
        "mass_change": mass_change,
        "finite": finite,
    }
    if verbose:
        print(
            f"  R = {radius:2d} {dtype} {row['walls']:9s}: {steps:6d} steps, {wall_s:6.1f} s, L2 "
            f"{row['profile_l2_error']:.2e}, Q {row['flow_rate_error']:+.2e}, converged {converged}",
            file=sys.stderr,
        )
    return row


def _curved_supported() -> bool:
    return "curved_walls" in {f.name for f in dataclasses.fields(lbm.LBMConfig)}


def run_benchmark(quick: bool, verbose: bool = True) -> dict:
    began = time.perf_counter()
    load_start = _common.load_average()
    radii = QUICK_RADII if quick else RADII
    walls = (False, True) if _curved_supported() else (False,)
    rows = []
    for radius in radii:
        for curved in walls:
            for dtype in ("float32", "float64"):
                rows.append(run_case(Problem(radius), dtype, curved, verbose))
    orders = {}
    for dtype in ("float32", "float64"):
        for curved in walls:
            name = "curved" if curved else "staircase"
            sel = [r for r in rows if r["dtype"] == dtype and r["walls"] == name]
            if len(sel) >= 2:
                rr = np.log([r["radius"] for r in sel])
                for key in ("profile_l2_error", "flow_rate_error"):
                    e = np.log(np.abs([r[key] for r in sel]))
                    orders[f"{name}_{dtype}_{key}"] = float(-np.polyfit(rr, e, 1)[0])
    return {
        "benchmark": SECTION,
        "quick": quick,
        "problem": {
            "ink": {"model": "Cross", "eta0": ETA0, "eta_inf": ETA_INF, "alpha": ALPHA, "K": "400 R"},
            "wall_stress_number": WALL_STRESS_NUMBER,
            "collision": "trt",
            "rate_tolerance": RATE_TOLERANCE,
            "max_steps": f"{MAX_STEPS_PER_R2} R^2",
        },
        "machine": _common.machine_info(
            (*_common.MACHINE_KEYS, "library_source_sha256"), library_source_sha256=LIBRARY_SOURCE_SHA256
        ),
        "load_average_start": load_start,
        "load_average_end": _common.load_average(),
        "rows": rows,
        "observed_orders": orders,
        "wall_time_s": time.perf_counter() - began,
    }


# ============================================================================================ output


def write_figure(results: dict, path: Path) -> None:
    from jaxprint.io import agg_figure

    fig = agg_figure(figsize=(10.0, 4.0))
    ax1, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    styles = {"float32": "o-", "float64": "s--"}
    colours = {"staircase": "C0", "curved": "C1"}
    for walls in ("staircase", "curved"):
        for dtype in ("float32", "float64"):
            sel = [r for r in results["rows"] if r["walls"] == walls and r["dtype"] == dtype]
            if not sel:
                continue
            label = f"{walls}, {dtype}"
            radius = [r["radius"] for r in sel]
            error = [r["profile_l2_error"] for r in sel]
            ax1.loglog(radius, error, styles[dtype], color=colours[walls], label=label)
            ax2.loglog([r["wall_s"] for r in sel], error, styles[dtype], color=colours[walls], label=label)
    radius = np.array(sorted({r["radius"] for r in results["rows"]}), dtype=float)
    first = max(r["profile_l2_error"] for r in results["rows"] if r["radius"] == radius[0])
    for order, ls in ((1, ":"), (2, "-.")):
        ax1.loglog(radius, first * (radius / radius[0]) ** -order, ls, color="grey", label=f"order {order}")
    ax1.set_xticks(radius)
    ax1.set_xticklabels([f"{r:g}" for r in radius])
    ax1.minorticks_off()
    ax1.set_xlabel("pipe radius R [lattice nodes]")
    ax1.set_ylabel("relative L2 error of u_z")
    ax1.set_title("error vs resolution")
    ax2.set_xlabel("wall-clock time to steady state [s]")
    ax2.set_title("error vs time")
    for ax in (ax1, ax2):
        ax.grid(True, which="both", alpha=0.3)
    ax1.legend(fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130, bbox_inches="tight")


def reading(results: dict) -> str:
    """The paragraph that reads the table, computed from the numbers (so it stays true when rerun)."""
    rows = results["rows"]
    pairs = []
    for r in rows:
        if r["dtype"] != "float32":
            continue
        twin = [
            x
            for x in rows
            if x["dtype"] == "float64" and x["radius"] == r["radius"] and x["walls"] == r["walls"]
        ]
        if twin:
            pairs.append((r, twin[0]))
    text = ["**Reading.**"]
    if pairs:
        diff = max(
            abs(a["profile_l2_error"] - b["profile_l2_error"]) / b["profile_l2_error"] for a, b in pairs
        )
        speed = [b["wall_s"] / a["wall_s"] for a, b in pairs]
        text.append(
            f"float32 and float64 give the same profile error to within {100 * diff:.1f} % (relative) at every "
            "resolution here: the discretisation error is far above float32 round-off, so the float32 default "
            f"loses nothing in this regime; float64 took {min(speed):.1f}–{max(speed):.1f}× the time of float32 "
            "(these grids are small, so per-step overheads and the load of the shared machine blur the 2× of the "
            "memory traffic)."
        )
    for walls in ("staircase", "curved"):
        sel = [r for r in rows if r["walls"] == walls and r["dtype"] == "float64"]
        if len(sel) >= 2:
            best = min(sel, key=lambda r: r["profile_l2_error"])
            order = results["observed_orders"].get(f"{walls}_float64_profile_l2_error")
            sel = sorted(sel, key=lambda r: r["radius"])
            errors = [r["profile_l2_error"] for r in sel]
            monotonic = all(b < a for a, b in zip(errors, errors[1:], strict=False))
            text.append(
                f"{walls.capitalize()} walls: profile error {errors[0]:.1e} at R = {sel[0]['radius']}, smallest "
                f"{best['profile_l2_error']:.1e} at R = {best['radius']} ({best['wall_s']:.0f} s), least-squares "
                f"order {order:.1f}"
                + (
                    "."
                    if monotonic
                    else " — but not monotonic in R ("
                    + ", ".join(f"R = {r['radius']}: {r['profile_l2_error']:.1e}" for r in sel)
                    + "), so the fitted order is only indicative."
                )
            )
    curved = [r for r in rows if r["walls"] == "curved"]
    if curved:
        worst = min(curved, key=lambda r: r["mass_change"])
        stuck = sum(not r["converged"] for r in curved)
        text.append(
            "The curved-wall runs change the mass (interpolated bounce-back is not conservative; largest "
            f"{100 * worst['mass_change']:+.1f} % at R = {worst['radius']} after {worst['steps']} steps); "
            f"{stuck} of {len(curved)} of them did not meet the flow-rate tolerance and stopped at the step cap."
        )
    return " ".join(text)


def markdown_section(results: dict, figure_link: str | None) -> str:
    m = results["machine"]
    p = results["problem"]
    lines = [
        "## Lattice Boltzmann accuracy against time: shear-thinning pipe flow (`benchmarks/lbm_accuracy.py`)",
        "",
        _common.generated_note(SECTION, m["date"], results["quick"]),
        "",
        f"**Machine.** {m['cpu_model']}, {m['cpus_available']} cores available, backend `{m['backend']}`, JAX "
        f"{m['jax']}. **Shared with other jobs and noisy** (load average {results['load_average_start']} at the "
        f"start, {results['load_average_end']} at the end): the times are indicative, compare them within the "
        f"run. The run took {results['wall_time_s']:.0f} s.",
        "",
        "**Problem.** Fully developed flow in a periodic circular pipe of radius R (one node long), driven by a "
        f"body force G, strongly shear-thinning Cross ink (lattice units: η0 = {p['ink']['eta0']}, η∞ = "
        f"{p['ink']['eta_inf']}, α = {p['ink']['alpha']}, K = 400 R), the same problem at every R (wall stress "
        f"σ_w K/η0 = {p['wall_stress_number']:g}: wall viscosity η0/24.5, τ from 5 at the axis to about 0.68 at "
        "the wall; centre-line velocity ≈ 0.05). TRT (Λ = 1/4), generalized Newtonian relaxation. Reference: "
        '`pipe.solve(method="exact")` at the same R and G in lattice units. Steady state when the relative '
        f"change of Q per step falls below {p['rate_tolerance']:g}. *Staircase*: half-way bounce-back on the "
        "node mask; *curved*: interpolated bounce-back (Bouzidi) on the exact cylinder. Errors: relative L2 "
        "error of u_z over the fluid nodes, largest error / u_max, relative error of the flow rate Q. Time: "
        "wall clock to steady state after compilation.",
        "",
        "| R | walls | dtype | fluid nodes | steps | converged | L2 error u_z | max error / u_max | Q error | "
        "mass change | time [s] | compile [s] | MLUPS |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in sorted(results["rows"], key=lambda r: (r["walls"], r["radius"], r["dtype"])):
        lines.append(
            f"| {r['radius']} | {r['walls']} | {r['dtype']} | {r['fluid_nodes']} | {r['steps']} | "
            f"{'yes' if r['converged'] else 'no'} | {r['profile_l2_error']:.2e} | {r['profile_max_error']:.2e} | "
            f"{r['flow_rate_error']:+.2e} | {r['mass_change']:+.1e} | {r['wall_s']:.1f} | {r['compile_s']:.1f} | "
            f"{r['mlups']:.1f} |"
        )
    orders = results["observed_orders"]
    if orders:
        lines += [
            "",
            "**Observed orders** (least-squares slope of log error against log R): "
            + ", ".join(f"{k.replace('_', ' ')} {v:.2f}" for k, v in orders.items())
            + ".",
        ]
    lines += ["", reading(results), ""]
    if figure_link:
        lines += [f"![profile error against resolution and against wall-clock time]({figure_link})", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    return _common.script_main(
        __doc__,
        SECTION,
        run_benchmark,
        markdown_section,
        argv,
        figure=write_figure,
        summary=lambda results: (),
        quick="R = 6 and 10 only",
        quiet=True,
    )


if __name__ == "__main__":
    sys.exit(main())
