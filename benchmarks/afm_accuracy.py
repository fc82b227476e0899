"""Accuracy versus time of the AFM compression simulation (``jaxprint.afm.compress``).

1. Mesh study: the unit sphere at h = 0.3, 0.2, 0.15 (the spec's 6039-tetrahedron cell) and 0.12 (12195, the
   reference), neo-Hookean and w = 0.25, ν = 0.48: a 20-point compression curve to δ = 0.6 per mesh. Reported:
   f = F/(E R²) at δ = 0.06, 0.12, 0.3, 0.45, 0.6, its error against the finest mesh, the wall time of the
   curve (first call, compilation included, and a second call), Newton iterations and LU factorisations.
2. Solver choice ("chosen by measurement"), on the h = 0.2 mesh, one load step from δ = 0 to 0.1 and a
   5-point curve to 0.3: the projected Newton solver as shipped (exact Hessian, sparse LU, chord reuse of a
   factorisation), the same without chord reuse (a factorisation per iteration), and SciPy's L-BFGS-B on the
   same energy and jitted gradient with the z bounds of the plates (the spec's fallback), to the same force.
   The thesis's overdamped RK4 relaxation is not re-run: its explicit step is bounded by the stiffest
   element (dt < γ/k_max) and it needs O(10⁴) force evaluations per point (spec §4.4), against the ~10
   Newton steps here.

Timings come from a shared, loaded 2-core machine: compare the ratios within one run (side by side), not the
absolute times across runs. Usage::

    .venv/bin/python benchmarks/afm_accuracy.py [--quick] [--output PATH] [--markdown docs/benchmarks.md]
                                                [--from-results FILE]

``--quick`` (h = 0.3, 0.2, 0.15 with 0.15 as reference, w = 1 only) writes ``afm_accuracy_quick.json``.
"""

from __future__ import annotations

import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import _common  # noqa: E402
import numpy as np  # noqa: E402
import scipy.optimize  # noqa: E402

from jaxprint import afm, hyperelastic, mesh  # noqa: E402
from jaxprint._afm import solver as _afm_solver  # noqa: E402

LIBRARY_SOURCE_SHA256 = _common.library_source_hashes()
SECTION = "afm_accuracy"
SIZES = (0.3, 0.2, 0.15, 0.12)
QUICK_SIZES = (0.3, 0.2, 0.15)
REPORT_AT = (0.06, 0.12, 0.3, 0.45, 0.6)
CURVE = np.round(np.linspace(0.0, 0.6, 21)[1:], 6)


def _sphere(h: float):
    return mesh.default_sphere(h) if h in (0.3, 0.2, 0.15) else mesh.sphere(1.0, h)


def mesh_study(sizes, ws) -> list[dict]:
    rows = []
    for h in sizes:
        cell = _sphere(h)
        for w in ws:
            material = hyperelastic.MooneyRivlin(1.0, 0.48, w)
            first = afm.compress(cell, material, CURVE, keep_positions=False)
            second = afm.compress(cell, material, CURVE, keep_positions=False)
            idx = [int(np.argmin(np.abs(CURVE - d))) for d in REPORT_AT]
            rows.append(
                {
                    "element_size": h,
                    "tetrahedra": cell.n_tetrahedra,
                    "vertices": cell.n_vertices,
                    "w": w,
                    "f": second.dimensionless_force[idx].tolist(),
                    "converged": bool(second.converged.all()),
                    "seconds_first": first.seconds,
                    "seconds": second.seconds,
                    "iterations": int(second.iterations.sum()),
                    "factorisations": int(second.factorisations.sum()),
                    "imbalance": float(np.max(np.abs(second.force_bottom / second.force - 1))),
                    "anchor_over_force": float(np.max(second.anchor_reaction / second.force)),
                }
            )
            print(
                f"h = {h}, w = {w}: {second.seconds:.1f} s, f = {rows[-1]['f']}", file=sys.stderr, flush=True
            )
    for w in ws:
        ref = [r for r in rows if r["w"] == w][-1]
        for r in rows:
            if r["w"] == w:
                r["error_vs_finest"] = (np.asarray(r["f"]) / np.asarray(ref["f"]) - 1).tolist()
        for r in rows:
            r["reference_element_size"] = (
                ref["element_size"] if r["w"] == w else r.get("reference_element_size")
            )
    return rows


def _lbfgsb_point(cell, material, delta, tolerance=1e-9):
    geometry = mesh.reference_geometry(cell)
    x0 = np.asarray(cell.points, np.float64)
    zb, height = x0[:, 2].min(), np.ptp(x0[:, 2])
    zt = zb + height * (1 - delta)
    start = x0.copy()
    start[:, 2] = zb + (x0[:, 2] - zb) * (1 - delta)
    start[:, :2] /= np.sqrt(1 - delta)
    anchored = _afm_solver.anchors(x0)
    free = ~anchored

    def fun(z):
        y = start.ravel().copy()
        y[free] = z
        y = y.reshape(-1, 3)
        value = float(_afm_solver.energy(jax.numpy.asarray(y), geometry, material))
        grad = np.asarray(_afm_solver.gradient(jax.numpy.asarray(y), geometry, material)).ravel()[free]
        return value, grad

    bounds = np.array([(-np.inf, np.inf)] * x0.size)
    bounds[2::3] = (zb, zt)
    clock = time.perf_counter()
    res = scipy.optimize.minimize(
        fun, start.ravel()[free], jac=True, method="L-BFGS-B", bounds=bounds[free],
        options={"maxiter": 20000, "maxfun": 40000, "gtol": tolerance, "ftol": 1e-16, "maxcor": 30},
    )  # fmt: skip
    seconds = time.perf_counter() - clock
    y = start.ravel().copy()
    y[free] = res.x
    y = y.reshape(-1, 3)
    g = np.asarray(_afm_solver.gradient(jax.numpy.asarray(y), geometry, material))
    top = y[:, 2] >= zt - 1e-12
    return {
        "seconds": seconds,
        "force": float(-np.sum(g[top, 2])),
        "iterations": int(res.nit),
        "message": str(res.message),
    }


def solver_study() -> dict:
    cell = mesh.default_sphere(0.2)
    material = hyperelastic.MooneyRivlin(1.0, 0.48, 1.0)
    afm.compress(cell, material, [0.1], keep_positions=False)  # compile
    out = {}
    for name, contraction in (
        ("projected Newton (shipped)", _afm_solver.CHORD_CONTRACTION),
        ("no chord reuse", 0.0),
    ):
        _afm_solver.CHORD_CONTRACTION = contraction
        one = afm.compress(cell, material, [0.1], max_step=0.1, keep_positions=False)
        five = afm.compress(cell, material, [0.06, 0.12, 0.18, 0.24, 0.3], keep_positions=False)
        out[name] = {
            "one_step_seconds": one.seconds,
            "one_step_force": float(one.force[0]),
            "one_step_factorisations": int(one.factorisations.sum()),
            "curve_seconds": five.seconds,
            "curve_factorisations": int(five.factorisations.sum()),
            "curve_iterations": int(five.iterations.sum()),
            "curve_force": five.force.tolist(),
        }
    _afm_solver.CHORD_CONTRACTION = 0.25
    out["L-BFGS-B (SciPy)"] = _lbfgsb_point(cell, material, 0.1)
    return out


def render(results: dict) -> str:
    lines = [
        "AFM compression (`jaxprint.afm.compress`): a 20-point curve to δ = 0.6 per mesh, ν = 0.48; f = F/(E R²) and "
        f"its error against the finest mesh (h = {results['mesh'][-1]['element_size']}). Times on a shared, "
        f"loaded machine ({results['machine']['cpu_model']}, load {results['load_average']}): compare within the "
        "table. `benchmarks/afm_accuracy.py`.",
        "",
        "| h | tets | w | f(0.06) | f(0.12) | f(0.3) | f(0.45) | f(0.6) | max error vs finest | s / curve (first) | LU | converged |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results["mesh"]:
        err = np.max(np.abs(r["error_vs_finest"]))
        f = " | ".join(f"{v:.4g}" for v in r["f"])
        lines.append(
            f"| {r['element_size']} | {r['tetrahedra']} | {r['w']} | {f} | {100 * err:.1f} % | "
            f"{r['seconds']:.1f} ({r['seconds_first']:.1f}) | {r['factorisations']} | {r['converged']} |"
        )
    lines += [
        "",
        "Solver choice on the 2694-tetrahedron mesh (one load step to δ = 0.1; a 5-point curve to 0.3):",
        "",
    ]
    lines += ["| solver | one step [s] | F(0.1) | curve [s] | LU / curve |", "|---|---|---|---|---|"]
    for name, r in results["solvers"].items():
        lines.append(
            f"| {name} | {r.get('one_step_seconds', r.get('seconds')):.2f} | "
            f"{r.get('one_step_force', r.get('force')):.6g} | {r.get('curve_seconds', float('nan')):.2f} | "
            f"{r.get('curve_factorisations', '–')} |"
        )
    return "\n".join(lines) + "\n"


def measure(quick: bool) -> dict:
    sizes = QUICK_SIZES if quick else SIZES
    ws = (1.0,) if quick else (1.0, 0.25)
    return {
        "machine": _common.machine_info(
            (*_common.MACHINE_KEYS, "library_source_sha256"), library_source_sha256=LIBRARY_SOURCE_SHA256
        ),
        "load_average": _common.load_average(),
        "mesh": mesh_study(sizes, ws),
        "solvers": solver_study(),
    }


def main(argv=None) -> int:
    return _common.script_main(
        __doc__, SECTION, measure, render, argv, quick="h = 0.3, 0.2, 0.15 (0.15 the reference), w = 1 only"
    )


if __name__ == "__main__":
    raise SystemExit(main())
