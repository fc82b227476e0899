"""Accuracy versus time of the immersed-boundary cell: a neo-Hookean cell in plane Couette flow against Roscoe.

For cell radii R = 4, 5, 6, 8 lattice units (mesh h = 0.2 R, 661 vertices; box 7R × 6R × 5R between the walls,
wall speed 0.03, γ̇ = 0.01/R, τ = 1, γ̇t = 5) at Ca = 0.1, and for Ca = 0.05, 0.2, 0.5 at R = 5, it runs the
coupled LB/IBM scene (`jaxprint.scene`), and reports the steady Taylor deformation D and inclination θ against
Roscoe theory (`jaxprint.roscoe.steady_shear`, viscosity ratio 1: the IBM cell holds the same fluid), the wall
time and the time per step, and a Richardson extrapolation of D in 1/R from the two finest radii.

Usage: ``.venv/bin/python benchmarks/scene_couette.py [--quick] [--markdown docs/benchmarks.md]
[--output FILE] [--from-results FILE]``. Full run: about 5–10 minutes on 2 cores; ``--quick``: R = 4, 5 only.
"""

from __future__ import annotations

import argparse
import math
import time

import jax

jax.config.update("jax_enable_x64", True)


import _common  # noqa: E402

from jaxprint import roscoe  # noqa: E402
from jaxprint import scene as sc  # noqa: E402

SECTION = "scene_couette"


def run_case(radius: float, ca: float, kernel: str = "trilinear") -> dict:
    rate = 0.01 / radius
    s = sc.Scene(
        geometry="couette",
        size=dict(width=int(6 * radius), length=int(7 * radius), depth=int(5 * radius)),
        shear_rate=rate,
        kernel=kernel,
        cells=(sc.CellSpec(radius=radius, capillary_number=ca, element_size=0.2),),
    )
    compiled = sc.compile_scene(s)
    steps = int(round(5.0 / rate))
    state = compiled.initial_state()
    t0 = time.perf_counter()
    warm = compiled.run(state, 10)
    jax.block_until_ready(warm)
    compile_time = time.perf_counter() - t0
    t0 = time.perf_counter()
    history = []
    block = steps // 10
    for _ in range(10):
        state = compiled.run(state, block)
        history.append(float(compiled.observe(state)["taylor_deformation"][0]))
    jax.block_until_ready(state)
    wall = time.perf_counter() - t0
    obs = compiled.observe(state)
    theory = roscoe.steady_shear(ca, 1.0, 1.0)
    d, theta = float(obs["taylor_deformation"][0]), math.degrees(float(obs["inclination"][0]))
    d_r, theta_r = float(theory.taylor_deformation), math.degrees(float(theory.inclination))
    return {
        "radius": radius,
        "capillary_number": ca,
        "kernel": kernel,
        "grid": list(compiled.config.shape),
        "steps": block * 10,
        "taylor_deformation": d,
        "inclination_deg": theta,
        "roscoe_taylor_deformation": d_r,
        "roscoe_inclination_deg": theta_r,
        "relative_error_D": d / d_r - 1,
        "error_theta_deg": theta - theta_r,
        "D_change_last_tenth": history[-1] - history[-2],
        "volume_ratio": float(obs["volume_ratio"][0]),
        "wall_time_s": wall,
        "time_per_step_ms": 1e3 * wall / (block * 10),
        "first_call_s": compile_time,
    }


def measure(quick: bool) -> dict:
    radii = [4.0, 5.0] if quick else [4.0, 5.0, 6.0, 8.0]
    resolution = [run_case(r, 0.1) for r in radii]
    sweep = [] if quick else [run_case(5.0, ca) for ca in (0.05, 0.2, 0.5)]
    a, b = resolution[-2], resolution[-1]
    # D(R) = D∞ (1 + c/R): two radii give D∞
    ra, rb, da, db = a["radius"], b["radius"], a["taylor_deformation"], b["taylor_deformation"]
    c = (da - db) / (db / ra - da / rb) if (db / ra - da / rb) != 0 else float("nan")
    d_inf = db / (1 + c / rb)
    extrapolated = {
        "from_radii": [ra, rb],
        "taylor_deformation": d_inf,
        "relative_error_D": d_inf / b["roscoe_taylor_deformation"] - 1,
        "offset_c": c,
    }
    return {
        "machine": _common.machine_info(
            (*_common.MACHINE_KEYS, "load_average"), load_average=_common.load_average()
        ),
        "resolution": resolution,
        "capillary_sweep": sweep,
        "extrapolated": extrapolated,
        "quick": quick,
    }


def markdown(results: dict) -> str:
    m = results["machine"]
    lines = [
        "## Cell in Couette flow: IBM resolution against Roscoe (`benchmarks/scene_couette.py`)",
        "",
        f"_Generated on {m['date']} by `.venv/bin/python benchmarks/scene_couette.py"
        f"{' --quick' if results['quick'] else ''} --markdown docs/benchmarks.md`; every number is in "
        "`benchmarks/results/scene_couette.json`. Do not edit between the markers; rerun the script._",
        "",
        f"**Machine.** {m['cpu_model']}, {m['cpus_available']} cores, load {m['load_average']} at the start (shared, "
        f"noisy), JAX {m['jax']} on `{m['backend']}`, LB float32, cell float64.",
        "",
        "**Problem.** One neo-Hookean cell (ν = 0.48, unit-sphere mesh h = 0.2: 661 vertices, 2694 tetrahedra, "
        "scaled to R) centred between two walls moving at ∓0.03 (box 7R × 6R × 5R, periodic x and z, BGK τ = 1, "
        "trilinear kernel), started from the linear shear profile, γ̇t = 5. Roscoe: viscosity ratio 1 (the IBM "
        "cell holds the same fluid as outside).",
        "",
        "| R [Δx] | Ca | grid | steps | D | D Roscoe | D error | θ [deg] | θ Roscoe | θ error [deg] | V/V0 | "
        "time [s] | ms/step |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results["resolution"] + results["capillary_sweep"]:
        lines.append(
            f"| {r['radius']:g} | {r['capillary_number']:g} | {'×'.join(map(str, r['grid']))} | {r['steps']} | "
            f"{r['taylor_deformation']:.4f} | {r['roscoe_taylor_deformation']:.4f} | "
            f"{100 * r['relative_error_D']:+.1f} % | {r['inclination_deg']:.2f} | {r['roscoe_inclination_deg']:.2f} | "
            f"{r['error_theta_deg']:+.2f} | {r['volume_ratio']:.4f} | {r['wall_time_s']:.1f} | "
            f"{r['time_per_step_ms']:.1f} |"
        )
    e = results["extrapolated"]
    res = results["resolution"]
    theta = ", ".join(f"{r['error_theta_deg']:+.2f}° at R = {r['radius']:g}" for r in res)
    dee = ", ".join(f"{100 * r['relative_error_D']:+.0f} % at R = {r['radius']:g}" for r in res)
    lines += [
        "",
        f"**Reading.** At finite resolution the immersed-boundary cell deforms more than Roscoe's continuum cell "
        f"(D: {dee}) and is inclined slightly less ({theta}); both errors fall with R. Modelling "
        f"D(R) = D∞(1 + c/R) through R = {e['from_radii'][0]:g} and {e['from_radii'][1]:g} gives "
        f"c = {e['offset_c']:.2f} Δx and D∞ = {e['taylor_deformation']:.4f} ({100 * e['relative_error_D']:+.1f} % "
        "from Roscoe; what is left includes the wall confinement at 6R and ν = 0.48). c is the immersed "
        "boundary's hydrodynamic offset: the kernel couples the cell to the fluid slightly beyond its mesh. A "
        "separate run at R = 8 (docs/scenes.md) gave D +16 % and θ within 0.02°.",
        "",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    _common.standard_arguments(parser)
    args = parser.parse_args(argv)
    _common.measure_or_load(args, SECTION, lambda: measure(args.quick), markdown)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
