"""Scenes (jaxprint.scene, jaxprint.simulate): effect selection in the compiled step, coupling invariants,
Couette cell against Roscoe theory, outputs, checkpoint/resume, and clean stops."""

import dataclasses
import json
import re

import h5py
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxprint import ibm, lbm, roscoe, runner, simulate
from jaxprint import scene as sc

TINY_COUETTE = dict(geometry="couette", size=dict(width=14, length=16, depth=12), shear_rate=2e-3)
TINY_CELL = sc.CellSpec(radius=3.0, capillary_number=0.2, element_size=0.3)


def _ops(text: str, name: str) -> int:
    """Number of HLO instructions of kind ``name`` (e.g. ``scatter``) in optimized HLO text."""
    return len(re.findall(rf"= [a-z0-9\[\]{{}},: ]*\b{name}\(", text))


@pytest.fixture(scope="module")
def hlo():
    """Optimized HLO of one step for scenes that differ in one effect each."""
    cross = {"model": "cross", "eta0": 1.0 / 6.0, "K": 50.0, "alpha": 0.6}
    scenes = {
        "plain": sc.Scene(**TINY_COUETTE),
        "cells": sc.Scene(**TINY_COUETTE, cells=(TINY_CELL,)),
        "cross": sc.Scene(**TINY_COUETTE, ink=cross),
        "body_force": sc.Scene(geometry="box", size={"shape": (12, 12, 12)}, body_force=(1e-5, 0.0, 0.0)),
        "box": sc.Scene(geometry="box", size={"shape": (12, 12, 12)}),
    }
    return {name: sc.compile_scene(s).lowered_text(1) for name, s in scenes.items()}


@pytest.mark.slow
def test_no_cells_means_no_immersed_boundary(hlo):
    # spreading is a scatter-add and interpolation a gather: neither exists without cells
    assert _ops(hlo["plain"], "scatter") == 0
    assert _ops(hlo["cells"], "scatter") > 0
    assert _ops(hlo["cells"], "gather") > _ops(hlo["plain"], "gather")


@pytest.mark.slow
def test_newtonian_means_no_viscosity_update(hlo):
    # the Cross viscosity needs powers (exp/log) in the shear-rate solve; a Newtonian step has none
    transcendental = sum(_ops(hlo["plain"], op) for op in ("power", "exponential", "log"))
    assert transcendental == 0
    assert sum(_ops(hlo["cross"], op) for op in ("power", "exponential", "log")) > 0


def test_body_force_only_when_asked(hlo):
    # the box without a force has no boundary links and no forcing terms: strictly fewer instructions
    assert len(hlo["box"]) < len(hlo["body_force"])
    assert len(hlo["plain"]) < len(hlo["cells"])


@pytest.mark.slow
def test_coupled_step_conserves_momentum_and_relaxes_a_stretched_cell():
    # periodic box, fluid at rest, one cell stretched by diag(1.2, 1/√1.2, 1/√1.2): internal elastic forces sum to
    # zero, so the total fluid momentum stays zero (to float64 round-off); the cell relaxes towards the sphere
    s = sc.Scene(
        geometry="box",
        size={"shape": (16, 16, 16)},
        cells=(sc.CellSpec(radius=3.0, shear_modulus=2e-3, element_size=0.3),),
        dtype="float64",
    )
    compiled = sc.compile_scene(s)
    state = compiled.initial_state()
    center = jnp.asarray([7.5, 7.5, 7.5])
    stretch = jnp.diag(jnp.array([1.2, 1.2**-0.5, 1.2**-0.5]))
    stretched = center + (state.positions - center) @ stretch.T
    state = state._replace(positions=stretched)
    d0 = compiled.observe(state)["taylor_deformation"][0]
    state = compiled.run(state, 150)
    _, u = lbm.macroscopic(state.f)
    rho, _ = lbm.macroscopic(state.f)
    momentum = np.asarray(jnp.sum(rho * u, axis=(1, 2, 3)))
    assert np.max(np.abs(momentum)) < 1e-11  # 4096 nodes, each ~1e-4 momentum at most
    d1 = compiled.observe(state)["taylor_deformation"][0]
    assert d1 < 0.7 * d0
    assert np.all(np.isfinite(np.asarray(state.positions)))


@pytest.mark.slow
def test_passive_tracer_follows_lattice_couette_flow():
    # an (inertia-free) tracer advected with the interpolated LB velocity of the plane Couette scene moves at
    # u_x = γ̇ (y − y_c) exactly: LB Couette flow is exact for BGK with bounce-back walls (linear profile)
    s = sc.Scene(**TINY_COUETTE, dtype="float64")
    compiled = sc.compile_scene(s)
    state = compiled.initial_state()
    f = compiled.run(state, 50).f
    _, u = lbm.macroscopic(f)
    tracer = jnp.array([[4.3, 5.2, 6.1], [9.0, 11.7, 3.3]])
    y_c = 0.5 * (14 + 1)
    moved = jax.jit(lambda p: jax.lax.fori_loop(0, 300, lambda _, q: ibm.advect(q, u, "roma3"), p))(tracer)
    expected = tracer.at[:, 0].add(2e-3 * (tracer[:, 1] - y_c) * 300)
    np.testing.assert_allclose(moved, expected, atol=1e-9)


@pytest.mark.slow
def test_couette_cell_against_roscoe():
    # R = 4 lattice units, box 7R × 10R × 5R, Ca = 0.1, neo-Hookean ν = 0.48, trilinear kernel, TRT τ⁺ = 2 with
    # Λ = 9/4, walls at ∓0.04, 2500 steps (γ̇t = 5; D is steady after γ̇t ≈ 2). benchmarks/scene_couette.py: at
    # Λ = 9/4 the deformation is resolution-independent (−4.1, −5.5, −4.3, −4.1 % from Roscoe at R = 4, 6, 8,
    # 10) — the Λ = 1/4 series (BGK τ = 1: +21, +11, +7, +5 %) converges towards it — and the few per cent
    # left are the walls, periodic images and ν = 0.48, not resolution. Tolerance: D within 0.915 … 0.995 of
    # Roscoe (the −4.5 % offset ± 4 points; Λ = 1/4 or a coupling error gives far more), θ within 1.5°
    # (measured −0.5° at R = 4, +0.3 … +0.7° at R = 6–10), volume within 1 %.
    s = sc.Scene(
        geometry="couette",
        size=dict(width=40, length=28, depth=20),
        shear_rate=2.0 * 0.04 / 40,
        relaxation_time=2.0,
        collision="trt",
        magic=2.25,
        cells=(sc.CellSpec(radius=4.0, capillary_number=0.1, element_size=0.2),),
    )
    compiled = sc.compile_scene(s)
    state = compiled.run(compiled.initial_state(), 2500)
    obs = compiled.observe(state)
    theory = roscoe.steady_shear(0.1, 1.0, 1.0)
    ratio = float(obs["taylor_deformation"][0] / theory.taylor_deformation)
    assert 0.915 < ratio < 0.995, ratio
    assert abs(np.degrees(float(obs["inclination"][0] - theory.inclination))) < 1.5
    assert abs(float(obs["volume_ratio"][0]) - 1) < 0.01


@pytest.mark.slow
def test_run_scene_outputs_checkpoint_and_resume(tmp_path):
    s = sc.Scene(**TINY_COUETTE, cells=(TINY_CELL,), steps=40, output_interval=10, checkpoint_interval=20)
    compiled = sc.compile_scene(s)
    full, result = simulate.run_scene(compiled, tmp_path / "full.h5")
    assert result["steps"] == 40 and len(result["cells"]) == 1
    assert result["cells"][0]["capillary_number"] == pytest.approx(0.2)
    with h5py.File(tmp_path / "full.h5") as file:
        np.testing.assert_array_equal(file["step"][()], [0, 10, 20, 30, 40])
        assert file["cells/taylor_deformation"].shape == (5, 1)
        assert file["fluid/velocity_slice"].shape == (5, 3, 16, 16)
        assert json.loads(file.attrs["scene"])["geometry"] == "couette"
        reference = file["cells/center"][()]
    # an interrupted run: stop after 30 steps (the checkpoint is at 20), then resume to 40
    part = tmp_path / "part.h5"
    simulate.run_scene(compiled, part, steps=30)
    resumed, _ = simulate.run_scene(compiled, part, resume=True)
    np.testing.assert_array_equal(np.asarray(resumed.positions), np.asarray(full.positions))
    np.testing.assert_array_equal(np.asarray(resumed.f), np.asarray(full.f))
    with h5py.File(part) as file:
        np.testing.assert_array_equal(file["step"][()], [0, 10, 20, 30, 40])
        np.testing.assert_array_equal(file["cells/center"][()], reference)
    with pytest.raises(FileExistsError, match="resume"):
        simulate.run_scene(compiled, part)


def test_cell_reaching_a_wall_stops_with_a_clear_message():
    s = sc.Scene(**TINY_COUETTE, cells=(dataclasses.replace(TINY_CELL, center=(8.0, 3.6, 6.0)),))
    with pytest.raises(ValueError, match="cell 0 .* reaches a wall"):
        sc.compile_scene(s)


@pytest.mark.slow
def test_blow_up_names_step_and_location(tmp_path):
    # an absurdly stiff cell (µ = 5 in lattice units) makes the explicit coupling unstable: the run must stop
    # with the step and a lattice node / vertex, not return NaNs
    s = sc.Scene(
        geometry="box",
        size={"shape": (12, 12, 12)},
        cells=(sc.CellSpec(radius=3.0, shear_modulus=5.0, element_size=0.3),),
        steps=200,
        output_interval=20,
    )
    compiled = sc.compile_scene(s)
    state = compiled.initial_state()
    kick = state.positions.at[0, 0].add(jnp.array([0.4, -0.3, 0.2]))
    with pytest.raises((runner.BlowUp, sc.SceneError), match="step"):
        simulate.run_scene(compiled, tmp_path / "boom.h5", initial=state._replace(positions=kick))


def test_bad_scenes():
    with pytest.raises(ValueError, match="shear_rate"):
        sc.Scene(geometry="couette", size=dict(width=10, length=10, depth=10))
    with pytest.raises(ValueError, match="geometry"):
        sc.Scene(geometry="sphere")
    with pytest.raises(ValueError, match="exactly one"):
        sc.CellSpec(radius=3.0)
    with pytest.raises(ValueError, match="wall speed"):
        sc.compile_scene(sc.Scene(**{**TINY_COUETTE, "shear_rate": 0.05}))
    with pytest.raises(ValueError, match="magic.*trt"):
        sc.Scene(**TINY_COUETTE, magic=0.25)
    with pytest.raises(ValueError, match="magic"):
        sc.Scene(**TINY_COUETTE, collision="trt", magic=-1.0)
    with pytest.raises(ValueError, match="overlap"):
        cells = (
            dataclasses.replace(TINY_CELL, center=(8.0, 7.5, 6.0)),
            dataclasses.replace(TINY_CELL, center=(9.0, 7.5, 6.0)),
        )
        sc.compile_scene(sc.Scene(**TINY_COUETTE, cells=cells))


@pytest.mark.slow
def test_example_scenes_load_and_compile():
    from pathlib import Path

    folder = Path(__file__).resolve().parents[1] / "examples" / "scenes"
    names = sorted(p.name for p in folder.glob("*.toml"))
    assert {
        "couette_cell.toml",
        "pipe_cell.toml",
        "nozzle_exit.toml",
        "inlet_contraction.toml",
        "suspension.toml",
    } <= set(names)
    for path in folder.glob("*.toml"):
        scene = sc.load_scene(path)
        assert scene.cells, path
        compiled = sc.compile_scene(scene)  # checks cells inside the fluid, no overlaps, Mach
        assert compiled.config.force_field


@pytest.mark.slow
def test_trt_magic_reaches_the_lattice():
    """TRT with Λ = (τ − ½)² has τ⁻ = τ⁺, i.e. it is BGK: the coupled run equals the BGK run to float32
    round-off (1e-6 of the wall speed after 30 steps); another Λ changes the flow (by far more than that)."""
    cell = (TINY_CELL,)
    runs = {}
    for key, extra in {
        "bgk": dict(relaxation_time=1.5),
        "trt_same": dict(relaxation_time=1.5, collision="trt", magic=1.0),
        "trt_other": dict(relaxation_time=1.5, collision="trt", magic=0.1875),
    }.items():
        compiled = sc.compile_scene(sc.Scene(**TINY_COUETTE, cells=cell, **extra))
        runs[key] = compiled.run(compiled.initial_state(), 30)
    wall = 0.5 * 2e-3 * 14
    np.testing.assert_allclose(runs["trt_same"].positions, runs["bgk"].positions, atol=1e-6 * wall)
    np.testing.assert_allclose(runs["trt_same"].f, runs["bgk"].f, atol=1e-6)
    assert float(jnp.max(jnp.abs(runs["trt_other"].f - runs["bgk"].f))) > 1e-5


def test_cells_at_a_magic_parameter_far_from_nine_quarters_warn():
    """BGK τ = 1 (Λ = 1/4) with a cell over-deforms it (docs/scenes.md "Accuracy"): compile_scene says so and
    names the remedy; TRT with Λ = 9/4, a cell-free scene, or BGK τ = 2 (Λ = 9/4) stay silent."""
    import warnings

    with pytest.warns(UserWarning, match="magic = 2.25"):
        sc.compile_scene(sc.Scene(**TINY_COUETTE, cells=(TINY_CELL,)))
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        sc.compile_scene(sc.Scene(**TINY_COUETTE, cells=(TINY_CELL,), collision="trt", magic=2.25))
        sc.compile_scene(sc.Scene(**TINY_COUETTE, cells=(TINY_CELL,), relaxation_time=2.0))
        sc.compile_scene(sc.Scene(**TINY_COUETTE))
