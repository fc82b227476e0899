"""Accuracy versus time of the immersed-boundary cell: a neo-Hookean cell in plane Couette flow against Roscoe.

One neo-Hookean cell (ν = 0.48, unit-sphere mesh h = 0.2: 661 vertices, 2694 tetrahedra, scaled to the radius
R) centred between two walls moving at ∓0.04 Δx/Δt (box 7R × H × 5R, periodic x and z, trilinear kernel), TRT
with τ⁺ = 2 (ν = ½, particle Reynolds number γ̇R²/ν = 0.016 R) and magic parameter Λ, started from the linear
shear profile and run to γ̇t = 5 (γ̇t = 8 for Ca >= 0.5). Studies:

* Λ at R = 6, H = 10R, Ca = 0.1 (the steady coupled solution depends on Λ, not on τ separately);
* resolution R = 4, 6, 8, 10 for Λ = 1/4 (BGK τ = 1's value) and Λ = 9/4 (BGK τ = 2's value), H = 10R;
* capillary number Ca = 0.05 … 0.5 at R = 6, H = 10R, Λ = 9/4;
* wall confinement H = 6R, 10R, 15R at R = 6, Λ = 9/4 (pub2 used 15R);
* compressibility ν = 0.45, 0.48, 0.49 at R = 6, Λ = 9/4, H = 10R (Roscoe's cell is incompressible).

Reported: the Taylor deformation D and inclination θ against Roscoe theory (`jaxprint.roscoe.steady_shear`,
viscosity ratio 1: the IBM cell holds the same fluid), the volume ratio, the wall time and the time per step.

Usage: ``.venv/bin/python benchmarks/scene_couette.py [--quick] [--markdown docs/benchmarks.md]
[--output FILE] [--from-results FILE]``. Full run: about 15 minutes on 2 cores; ``--quick``: R = 4, both Λ.
"""

from __future__ import annotations

import math
import time

import jax

jax.config.update("jax_enable_x64", True)


import _common  # noqa: E402

from jaxprint import roscoe  # noqa: E402
from jaxprint import scene as sc  # noqa: E402

SECTION = "scene_couette"
WALL_SPEED = 0.04
TAU = 2.0
LAMBDA_LOW, LAMBDA_HIGH = 0.25, 2.25


def run_case(
    radius: float, ca: float = 0.1, magic: float = LAMBDA_HIGH, height: float = 10.0, poisson: float = 0.48
) -> dict:
    width = int(round(height * radius))
    rate = 2.0 * WALL_SPEED / width
    s = sc.Scene(
        geometry="couette",
        size=dict(width=width, length=int(round(7 * radius)), depth=int(round(5 * radius))),
        shear_rate=rate,
        relaxation_time=TAU,
        collision="trt",
        magic=magic,
        kernel="trilinear",
        cells=(sc.CellSpec(radius=radius, capillary_number=ca, element_size=0.2, poisson_ratio=poisson),),
    )
    compiled = sc.compile_scene(s)
    strain = 8.0 if ca >= 0.5 else 5.0
    block = int(round(strain / rate / 10))
    state = compiled.initial_state()
    t0 = time.perf_counter()
    jax.block_until_ready(compiled.run(state, 10))
    compile_time = time.perf_counter() - t0
    t0 = time.perf_counter()
    history = []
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
        "magic": magic,
        "height_over_R": height,
        "poisson_ratio": poisson,
        "reynolds": rate * radius**2 / ((TAU - 0.5) / 3),
        "grid": list(compiled.config.shape),
        "steps": block * 10,
        "shear_strain": rate * block * 10,
        "taylor_deformation": d,
        "inclination_deg": theta,
        "roscoe_taylor_deformation": d_r,
        "roscoe_inclination_deg": theta_r,
        "relative_error_D": d / d_r - 1,
        "error_theta_deg": theta - theta_r,
        "D_change_last_tenth": history[-1] - history[-2],
        "history_D": history,
        "volume_ratio": float(obs["volume_ratio"][0]),
        "wall_time_s": wall,
        "time_per_step_ms": 1e3 * wall / (block * 10),
        "first_call_s": compile_time,
    }


def measure(quick: bool) -> dict:
    cache: dict[tuple, dict] = {}

    def case(radius, ca=0.1, magic=LAMBDA_HIGH, height=10.0, poisson=0.48):
        key = (radius, ca, magic, height, poisson)
        if key not in cache:
            cache[key] = run_case(radius, ca, magic, height, poisson)
        return cache[key]

    radii = [4.0] if quick else [4.0, 6.0, 8.0, 10.0]
    resolution = [case(r, magic=m) for m in (LAMBDA_LOW, LAMBDA_HIGH) for r in radii]
    magic = [] if quick else [case(6.0, magic=m) for m in (LAMBDA_LOW, 1.0, LAMBDA_HIGH, 6.25)]
    sweep = [] if quick else [case(6.0, ca) for ca in (0.05, 0.1, 0.2, 0.3, 0.5)]
    confinement = [] if quick else [case(6.0, height=h) for h in (6.0, 10.0, 15.0)]
    poisson = [] if quick else [case(6.0, poisson=nu) for nu in (0.45, 0.48, 0.49)]
    return {
        "machine": _common.machine_info(
            (*_common.MACHINE_KEYS, "load_average"), load_average=_common.load_average()
        ),
        "setup": {"wall_speed": WALL_SPEED, "tau_plus": TAU, "kernel": "trilinear", "mesh_h": 0.2},
        "resolution": resolution,
        "magic": magic,
        "capillary_sweep": sweep,
        "confinement": confinement,
        "poisson": poisson,
        "quick": quick,
    }


def _row(r: dict) -> str:
    return (
        f"| {r['radius']:g} | {r['magic']:g} | {r['height_over_R']:g}R | {r.get('poisson_ratio', 0.48):g} | "
        f"{r['capillary_number']:g} | "
        f"{'×'.join(map(str, r['grid']))} | {r['steps']} | {r['taylor_deformation']:.4f} | "
        f"{r['roscoe_taylor_deformation']:.4f} | {100 * r['relative_error_D']:+.1f} % | {r['inclination_deg']:.2f} | "
        f"{r['roscoe_inclination_deg']:.2f} | {r['error_theta_deg']:+.2f} | {r['volume_ratio']:.4f} | "
        f"{r['wall_time_s']:.0f} | {r['time_per_step_ms']:.1f} |"
    )


HEADER = [
    "| R [Δx] | Λ | H | ν | Ca | grid | steps | D | D Roscoe | D error | θ [deg] | θ Roscoe | θ error [deg] | V/V0 | "
    "time [s] | ms/step |",
    "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
]


def _errors(rows, key="radius", fmt="R = {:g}") -> str:
    return ", ".join(f"{100 * r['relative_error_D']:+.1f} % at {fmt.format(r[key])}" for r in rows)


def markdown(results: dict) -> str:
    m = results["machine"]
    lines = [
        "## Cell in Couette flow: IBM resolution against Roscoe (`benchmarks/scene_couette.py`)",
        "",
        _common.generated_note(SECTION, m["date"], results["quick"]),
        "",
        f"**Machine.** {m['cpu_model']}, {m['cpus_available']} cores, load {m['load_average']} at the start (shared, "
        f"noisy), JAX {m['jax']} on `{m['backend']}`, LB float32, cell float64.",
        "",
        "**Problem.** One neo-Hookean cell (ν = 0.48, unit-sphere mesh h = 0.2: 661 vertices, 2694 tetrahedra, "
        f"scaled to R) centred between two walls moving at ∓{WALL_SPEED} (box 7R × H × 5R, periodic x and z, "
        f"trilinear kernel), TRT τ⁺ = {TAU:g} with magic parameter Λ, started from the linear shear profile, "
        "γ̇t = 5 (8 for Ca = 0.5). Roscoe: viscosity ratio 1 (the IBM cell holds the same fluid as outside).",
        "",
        *HEADER,
    ]
    groups = [
        ("resolution", "Resolution (Ca = 0.1, H = 10R)"),
        ("magic", "Magic parameter (R = 6, Ca = 0.1, H = 10R)"),
        ("capillary_sweep", "Capillary number (R = 6, Λ = 9/4, H = 10R)"),
        ("confinement", "Wall distance (R = 6, Λ = 9/4, Ca = 0.1)"),
        ("poisson", "Poisson ratio (R = 6, Λ = 9/4, Ca = 0.1, H = 10R)"),
    ]
    for key, title in groups:
        rows = results.get(key) or []
        if rows:
            lines.append(f"| **{title}** |" + " |" * 15)
            lines += [_row(r) for r in rows]
    res = results["resolution"]
    low = [r for r in res if r["magic"] == LAMBDA_LOW]
    high = [r for r in res if r["magic"] == LAMBDA_HIGH]
    spread_high = max(r["relative_error_D"] for r in high) - min(r["relative_error_D"] for r in high)
    if len(high) < 2:
        lines += [
            "",
            f"**Reading (quick run, one radius).** Λ = 1/4: D {_errors(low)}; Λ = 9/4: D {_errors(high)}. The "
            "full run (without --quick) gives the resolution, Λ, Ca and confinement studies.",
            "",
        ]
        return "\n".join(lines)
    text = (
        f"**Reading.** The deformation of the immersed-boundary cell depends on the TRT magic parameter Λ at "
        f"finite resolution, and on Λ alone (at fixed Λ the steady TRT solution does not depend on τ). With "
        f"Λ = 1/4 (what BGK at τ = 1 has) the cell deforms more than Roscoe's ({_errors(low)}), an error that "
        f"falls with R; with Λ = 9/4 (BGK at τ = 2) D is nearly independent of the resolution ({_errors(high)}; "
        f"spread {100 * spread_high:.1f} points), which is where the Λ = 1/4 series is heading."
    )
    if results.get("magic"):
        text += f" At R = 6 the error goes from {_errors(results['magic'], 'magic', 'Λ = {:g}')}."
    if results.get("capillary_sweep"):
        sweep = results["capillary_sweep"]
        worst = max(abs(r["relative_error_D"]) for r in sweep)
        worst_theta = max(abs(r["error_theta_deg"]) for r in sweep)
        text += (
            f" Over Ca = {sweep[0]['capillary_number']:g}–{sweep[-1]['capillary_number']:g} at R = 6 and Λ = 9/4, "
            f"|D error| <= {100 * worst:.1f} % and |θ error| <= {worst_theta:.1f}°."
        )
    if results.get("confinement"):
        text += (
            f" Wall confinement raises D: {_errors(results['confinement'], 'height_over_R', 'H = {:g}R')}."
        )
    if results.get("poisson"):
        rows = results["poisson"]
        text += f" Compressibility lowers D: {_errors(rows, 'poisson_ratio', 'ν = {:g}')}"
        if len(rows) >= 2:
            a, b = rows[-2], rows[-1]
            slope = (b["relative_error_D"] - a["relative_error_D"]) / (
                b["poisson_ratio"] - a["poisson_ratio"]
            )
            limit = b["relative_error_D"] + slope * (0.5 - b["poisson_ratio"])
            text += (
                f"; extrapolated linearly from ν = {a['poisson_ratio']:g} and {b['poisson_ratio']:g} to Roscoe's "
                f"incompressible cell, {100 * limit:+.1f} %"
            )
        text += "."
    text += (
        " So what remains at Λ = 9/4 (a few per cent below Roscoe, independent of R) is not a resolution error but "
        "the model's ν = 0.48, with the walls and the periodic images (φ = 1.2 %) acting the other way."
    )
    lines += ["", text, ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    return _common.script_main(__doc__, SECTION, measure, markdown, argv)


if __name__ == "__main__":
    raise SystemExit(main())
