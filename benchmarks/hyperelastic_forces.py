"""Cost of the hyperelastic vertex forces: ``jax.grad`` of the total energy against the closed-form P of spec §2.2.

For unit-sphere meshes made by gmsh at h = 0.2, 0.15, 0.12 and 0.1 (Frontal-Delaunay 2D + Delaunay 3D, the
defaults of ``jaxprint.mesh.sphere``) the script records the mesh statistics (vertices, tetrahedra, surface
vertices, radius-ratio quality, mean edge, volume error against the exact sphere, gmsh time) and times, on one
deformed state (an affine stretch plus 1 % random vertex noise, Mooney–Rivlin w = 0.5, ν = 0.48):

* ``forces`` — ``-jax.grad(total_energy)``, the library's force routine;
* ``forces_closed_form`` — ``[f1 f2 f3] = −V0 P Bᵀ``, ``f4 = −(f1+f2+f3)`` with the closed-form P, scattered with
  ``.at[].add``;
* ``total_energy`` alone, and a Hessian-vector product (``jax.jvp`` of ``forces``; what a Newton–Krylov or
  implicit solver calls).

Every function is jitted and compiled first, calls are synchronised with ``jax.block_until_ready``, and the
functions are timed round-robin (interleaved, so a load change on the shared machine hits all of them alike);
each round times ``repeats`` back-to-back warm calls per function and the reported time is the median over
rounds of the per-call mean. Compare the ratios within one run, not absolute times across runs. The agreement
of the two force routines (max |Δf| / max |f|) is recorded too.

Usage::

    .venv/bin/python benchmarks/hyperelastic_forces.py [--quick] [--output PATH] [--markdown docs/benchmarks.md]
                                                       [--from-results FILE]

``--quick`` (h = 0.2 and 0.15 only, fewer rounds; < 30 s) writes ``hyperelastic_forces_quick.json``.
"""

from __future__ import annotations

import sys
import time

import jax

jax.config.update("jax_enable_x64", True)  # the model needs float64 (scripts, not the library, set it)

import _common  # noqa: E402  (benchmarks/_common.py: this folder is on sys.path)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jaxprint import hyperelastic as he  # noqa: E402
from jaxprint import mesh  # noqa: E402

LIBRARY_SOURCE_SHA256 = _common.library_source_hashes()
#: the section of docs/benchmarks.md this script regenerates
SECTION = "hyperelastic_forces"

SIZES = (0.2, 0.15, 0.12, 0.1)
QUICK_SIZES = (0.2, 0.15)
FUNCTIONS = ("forces", "forces_closed_form", "total_energy", "hessian_vector_product")


def _deformed_state(geometry, seed: int = 0):
    rng = np.random.default_rng(seed)
    X = np.asarray(geometry.points)
    A = np.array([[1.25, 0.1, 0.0], [0.0, 0.9, 0.05], [0.0, 0.0, 0.88]])
    Y = X @ A.T + 0.01 * rng.normal(size=X.shape)
    V = rng.normal(size=X.shape)
    return jnp.asarray(Y), jnp.asarray(V)


def _compiled(geometry, material):
    forces = jax.jit(he.forces)
    closed = jax.jit(he.forces_closed_form)
    energy = jax.jit(he.total_energy)

    @jax.jit
    def hvp(y, v, geometry, material):
        return jax.jvp(lambda y: he.forces(y, geometry, material), (y,), (v,))[1]

    return {
        "forces": lambda y, v: forces(y, geometry, material),
        "forces_closed_form": lambda y, v: closed(y, geometry, material),
        "total_energy": lambda y, v: energy(y, geometry, material),
        "hessian_vector_product": lambda y, v: hvp(y, v, geometry, material),
    }


def _time_round_robin(calls: dict, y, v, rounds: int, repeats: int) -> dict:
    per_call = {name: [] for name in calls}
    for _ in range(rounds):
        for name, fn in calls.items():
            jax.block_until_ready(fn(y, v))
            start = time.perf_counter()
            for _ in range(repeats):
                out = fn(y, v)
            jax.block_until_ready(out)
            per_call[name].append((time.perf_counter() - start) / repeats)
    stats = {
        name: {
            "median_us": float(np.median(t) * 1e6),
            "p10_us": float(np.percentile(t, 10) * 1e6),
            "p90_us": float(np.percentile(t, 90) * 1e6),
        }
        for name, t in per_call.items()
    }
    # the ratio within each round (adjacent measurements) is less sensitive to load drift than a ratio of medians
    ratios = np.asarray(per_call["forces"]) / np.asarray(per_call["forces_closed_form"])
    return stats, float(np.median(ratios))


def run_benchmark(quick: bool, verbose: bool = True) -> dict:
    began = time.perf_counter()
    load_start = _common.load_average()
    sizes = QUICK_SIZES if quick else SIZES
    rounds, repeats = (5, 10) if quick else (40, 10)
    material = he.MooneyRivlin(E=1.0, nu=0.48, w=0.5)
    rows = []
    for h in sizes:
        m = mesh.sphere(1.0, h)
        q = mesh.quality(m)
        geometry = mesh.reference_geometry(m)
        y, v = _deformed_state(geometry)
        calls = _compiled(geometry, material)
        start = time.perf_counter()
        for fn in calls.values():
            jax.block_until_ready(fn(y, v))
        compile_s = time.perf_counter() - start
        f = np.asarray(calls["forces"](y, v))
        f_cf = np.asarray(calls["forces_closed_form"](y, v))
        timing, ratio = _time_round_robin(calls, y, v, rounds, repeats)
        row = {
            "element_size": h,
            "vertices": q.n_vertices,
            "tetrahedra": q.n_tetrahedra,
            "surface_vertices": q.n_surface_vertices,
            "min_quality": q.min_quality,
            "mean_quality": q.mean_quality,
            "edge_mean": q.edge_mean,
            "edge_std": q.edge_std,
            "volume_error": q.volume_error,
            "gmsh_s": m.generation_time,
            "compile_all_s": compile_s,
            "force_agreement": float(np.max(np.abs(f - f_cf)) / np.max(np.abs(f))),
            "timing": timing,
            "grad_over_closed_form": timing["forces"]["median_us"]
            / timing["forces_closed_form"]["median_us"],
            "forces_ns_per_tet": timing["forces"]["median_us"] * 1e3 / q.n_tetrahedra,
        }
        rows.append(row)
        if verbose:
            t = timing
            print(
                f"h = {h}: {q.n_vertices} vertices, {q.n_tetrahedra} tets; grad {t['forces']['median_us']:.0f} us, "
                f"closed form {t['forces_closed_form']['median_us']:.0f} us, ratio {row['grad_over_closed_form']:.2f}",
                file=sys.stderr,
            )
    return {
        "benchmark": SECTION,
        "quick": quick,
        "material": {"model": "MooneyRivlin", "E": 1.0, "nu": 0.48, "w": 0.5},
        "rounds": rounds,
        "repeats": repeats,
        "machine": _common.machine_info(
            (*_common.MACHINE_KEYS, "library_source_sha256"), library_source_sha256=LIBRARY_SOURCE_SHA256
        ),
        "gmsh": _gmsh_version(),
        "load_average_start": load_start,
        "load_average_end": _common.load_average(),
        "rows": rows,
        "wall_time_s": time.perf_counter() - began,
    }


def _gmsh_version() -> str:
    import gmsh

    return str(gmsh.__version__)


def markdown_section(results: dict) -> str:
    m = results["machine"]
    lines = [
        "## Hyperelastic forces: jax.grad against the closed form (`benchmarks/hyperelastic_forces.py`)",
        "",
        _common.generated_note(SECTION, m["date"], results["quick"]),
        "",
        f"**Machine.** {m['cpu_model']}, {m['cpus_available']} cores available ({m['cpu_count']} in the machine), "
        f"**shared with other jobs and noisy** (load average {results['load_average_start']} at the start, "
        f"{results['load_average_end']} at the end), backend `{m['backend']}`, JAX {m['jax']} / jaxlib "
        f"{m['jaxlib']}, gmsh {results['gmsh']}, float64. The run took {results['wall_time_s']:.0f} s.",
        "",
        "**Problem.** Unit sphere meshed by gmsh (Frontal-Delaunay 2D, Delaunay 3D, MeshSizeMin = MeshSizeMax = h), "
        "deformed by an affine stretch plus 1 % vertex noise; Mooney–Rivlin w = 0.5, ν = 0.48. Jitted and "
        f"compiled first, then timed round-robin over {results['rounds']} rounds of {results['repeats']} warm "
        "calls each; medians of the per-call time (10th–90th percentile over rounds). *grad* is "
        "`hyperelastic.forces` (−jax.grad of the total energy), *closed form* is `forces_closed_form` (spec §2.2), "
        "*HVP* a Hessian-vector product (jvp of the forces). *grad / closed* is the median over rounds of the "
        "ratio of the two times measured side by side in the same round.",
        "",
        "| h | vertices | tets | min / mean quality | volume error | gmsh [s] | grad [µs] | closed form [µs] | "
        "grad / closed | energy [µs] | HVP [µs] | max Δf / max f |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results["rows"]:
        t = r["timing"]

        def cell(name, t=t):
            return f"{t[name]['median_us']:.0f} ({t[name]['p10_us']:.0f}–{t[name]['p90_us']:.0f})"

        lines.append(
            f"| {r['element_size']} | {r['vertices']} | {r['tetrahedra']} | {r['min_quality']:.3f} / "
            f"{r['mean_quality']:.3f} | {100 * r['volume_error']:.2f} % | {r['gmsh_s']:.2f} | {cell('forces')} | "
            f"{cell('forces_closed_form')} | {r['grad_over_closed_form']:.2f} | {cell('total_energy')} | "
            f"{cell('hessian_vector_product')} | {r['force_agreement']:.1e} |"
        )
    best = min(r["grad_over_closed_form"] for r in results["rows"])
    worst = max(r["grad_over_closed_form"] for r in results["rows"])
    lines += [
        "",
        f"**Reading.** Autodiff forces cost {best:.2f}–{worst:.2f}× the hand-derived closed form on the same mesh "
        "and agree with it to round-off, so the library uses `jax.grad` (one energy, every derivative "
        "consistent, per-element materials for free) and keeps the closed form as a test oracle. Quality is the "
        "radius ratio 3 r_in / r_circ (1 = regular tetrahedron); the volume error is that of the faceted, "
        "inscribed mesh against the exact sphere.",
        "",
    ]
    return "\n".join(lines)


def console_summary(results: dict):
    """The lines printed after a run: time per mesh."""
    for r in results["rows"]:
        t = r["timing"]
        yield (
            f"  h = {r['element_size']}: {r['tetrahedra']} tets, grad {t['forces']['median_us']:.0f} us, "
            f"closed form {t['forces_closed_form']['median_us']:.0f} us ({r['grad_over_closed_form']:.2f}x)"
        )


def main(argv=None) -> int:
    return _common.script_main(
        __doc__,
        SECTION,
        run_benchmark,
        markdown_section,
        argv,
        summary=console_summary,
        quick="h = 0.2 and 0.15 only, fewer rounds (< 30 s)",
        quiet=True,
    )


if __name__ == "__main__":
    sys.exit(main())
