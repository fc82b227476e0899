"""What an effect costs when it is compiled in but not needed: the time saved by scene effect selection.

`jaxprint.scene` compiles only the effects a scene calls for. This script times one jitted step (median of
interleaved rounds, float32) of the same 64 × 48 × 48 plane-Couette problem built five ways:

* ``newtonian``: the scene's step for a Newtonian fluid (constant τ);
* ``viscosity update``: the same fluid expressed as a generalized Newtonian ink (`rheology.Newtonian`, so the
  physics is identical) — the shear-rate solve and the local τ are computed every step;
* ``force field (zeros)``: the Newtonian step with the immersed-boundary force-field input, fed zeros;
* ``cell``: the scene with one cell (R = 6, 661 vertices): elastic forces, spreading, interpolation, advection;
* ``mrt``: the Newtonian step with the MRT collision instead of BGK.

It reports ms/step and the ratio to ``newtonian``. Usage: ``.venv/bin/python benchmarks/scene_effects.py
[--rounds N] [--markdown docs/benchmarks.md] [--output FILE] [--from-results FILE]`` (about 1–2 minutes).
"""

from __future__ import annotations

import statistics
import time

import jax

jax.config.update("jax_enable_x64", True)

import _common  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jaxprint import lbm, rheology  # noqa: E402
from jaxprint import scene as sc  # noqa: E402

SECTION = "scene_effects"
SIZE = dict(width=48, length=64, depth=48)
RATE = 1e-3


def _lbm_case(collision="bgk", ink=False, field=False):
    geometry = lbm.couette(SIZE["width"], SIZE["length"], normal=1, depth=SIZE["depth"])
    config = lbm.LBMConfig(
        geometry=geometry, collision=collision, newtonian=not ink, force_field=field, diagnostics=False
    )
    uw = 0.5 * RATE * SIZE["width"]
    params = lbm.LBMParams(
        relaxation_time=1.0,
        ink=rheology.Newtonian(eta=1.0 / 6.0) if ink else None,
        boundary_velocity=np.array([[-uw, 0, 0], [uw, 0, 0]]),
    )
    step = lbm.make_step(config)
    f = lbm.initial_state(config)
    zeros = jnp.zeros((3, *config.shape), jnp.float32) if field else None

    def call(f):
        return step(f, params, zeros)[0] if field else step(f, params)[0]

    return call, f, int(np.prod(config.shape))


def _scene_case(cells: bool):
    cell = (sc.CellSpec(radius=6.0, capillary_number=0.1, element_size=0.2),) if cells else ()
    s = sc.Scene(geometry="couette", size=SIZE, shear_rate=RATE, cells=cell)
    compiled = sc.compile_scene(s)
    state = compiled.initial_state()

    def call(state):
        return compiled.advance(state, compiled.params, 1)

    return call, state, int(np.prod(compiled.config.shape))


def measure(rounds: int, quick: bool = False) -> dict:
    cases = {
        "newtonian": _scene_case(False),
        "viscosity update": _lbm_case(ink=True),
        "force field (zeros)": _lbm_case(field=True),
        "cell": _scene_case(True),
        "mrt": _lbm_case(collision="mrt"),
    }
    states = {}
    for name, (call, state, _) in cases.items():
        states[name] = jax.block_until_ready(call(state))  # compile
    times = {name: [] for name in cases}
    for _ in range(rounds):
        for name, (call, _, _) in cases.items():
            state = states[name]
            t0 = time.perf_counter()
            for _ in range(5):
                state = call(state)
            jax.block_until_ready(state)
            times[name].append((time.perf_counter() - t0) / 5)
            states[name] = state
    base = statistics.median(times["newtonian"])
    rows = []
    for name, (_, _, nodes) in cases.items():
        t = statistics.median(times[name])
        rows.append({"case": name, "ms_per_step": 1e3 * t, "ratio": t / base, "mlups": nodes / t / 1e6})
    return {
        "machine": _common.machine_info(
            (*_common.MACHINE_KEYS, "load_average"), load_average=_common.load_average()
        ),
        "grid": [SIZE["length"], SIZE["width"] + 2, SIZE["depth"]],
        "quick": quick,
        "rounds": rounds,
        "rows": rows,
    }


def markdown(results: dict) -> str:
    m = results["machine"]
    lines = [
        "## Effect selection: the cost of effects a scene does not need (`benchmarks/scene_effects.py`)",
        "",
        _common.generated_note(SECTION, m["date"], results.get("quick", False), numbers="numbers in"),
        "",
        f"**Machine.** {m['cpu_model']}, {m['cpus_available']} cores, load {m['load_average']} at the start "
        f"(shared, noisy: compare the ratios, measured interleaved), JAX {m['jax']} on `{m['backend']}`, float32.",
        "",
        f"**Problem.** Plane Couette flow on {'×'.join(map(str, results['grid']))} nodes, BGK τ = 1 unless noted; "
        f"one jitted step, median over {results['rounds']} interleaved rounds of 5 steps.",
        "",
        "| step | ms/step | MLUPS | × Newtonian scene |",
        "|---|---|---|---|",
    ]
    for r in results["rows"]:
        lines.append(f"| {r['case']} | {r['ms_per_step']:.1f} | {r['mlups']:.2f} | {r['ratio']:.2f} |")
    lines += [
        "",
        "**Reading.** A scene compiles only what it calls for: a Newtonian scene skips the shear-rate solve that "
        "a generalized Newtonian description of the *same* fluid would pay every step, a scene without cells has "
        "no force-field terms and no immersed-boundary code, and BGK is used unless MRT is asked for. The ratios "
        "are the time saved.",
        "",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = _common.argument_parser(__doc__, SECTION, quick="3 interleaved rounds")
    parser.add_argument("--rounds", type=int, default=10, help="interleaved rounds (--quick: 3)")
    args = parser.parse_args(argv)
    _common.measure_or_load(
        args, SECTION, lambda: measure(3 if args.quick else args.rounds, args.quick), markdown
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
