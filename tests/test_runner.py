"""jaxprint.runner: blocks, HDF5 checkpoints, bit-exact resume, blow-up location."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxprint import runner


def _toy_step(state):
    """A nonlinear, non-trivially coupled update (diffusion + logistic growth) with a step counter."""
    u, t = state["u"], state["t"]
    lap = jnp.roll(u, 1) + jnp.roll(u, -1) - 2 * u
    return {"u": u + 0.2 * lap + 0.05 * u * (1 - u), "t": t + 1}


@functools.partial(jax.jit, static_argnums=1)
def _advance(state, n):
    return jax.lax.fori_loop(0, n, lambda _, s: _toy_step(s), state)


def _initial():
    x = jnp.linspace(0, 1, 64, dtype=jnp.float32)
    return {"u": jnp.exp(-50 * (x - 0.3) ** 2), "t": jnp.asarray(0, jnp.int32)}


def test_uninterrupted_equals_blocks_and_resume(tmp_path):
    reference, info = runner.run(_advance, _initial(), 50, interval=50)
    assert info.step == 50 and info.checkpoints == 0
    path = tmp_path / "run.h5"
    meta = {"scene": "toy", "n": 64}

    class Interrupt(Exception):
        pass

    def stop_after_two(state, step):
        if step == 20:
            raise Interrupt

    with pytest.raises(Interrupt):
        runner.run(
            _advance, _initial(), 50, interval=10, checkpoint=path, metadata=meta, on_block=stop_after_two
        )
    # the interrupted run lost at most one interval: the checkpoint is at step 20
    _, step, stored = runner.load_checkpoint(path, _initial())
    assert step == 20 and stored == meta
    resumed, info = runner.run(
        _advance, _initial(), 50, interval=10, checkpoint=path, resume=True, metadata=meta
    )
    assert info.start_step == 20 and info.step == 50 and info.checkpoints == 3
    # bit-for-bit: same compiled block, same float32 arithmetic
    np.testing.assert_array_equal(np.asarray(resumed["u"]), np.asarray(reference["u"]))
    assert int(resumed["t"]) == 50


def test_refuses_to_overwrite_and_checks_metadata(tmp_path):
    path = tmp_path / "run.h5"
    runner.run(_advance, _initial(), 10, interval=5, checkpoint=path, metadata={"a": 1})
    with pytest.raises(FileExistsError, match="resume"):
        runner.run(_advance, _initial(), 10, interval=5, checkpoint=path, metadata={"a": 1})
    with pytest.raises(ValueError, match="different setup"):
        runner.run(_advance, _initial(), 20, interval=5, checkpoint=path, resume=True, metadata={"a": 2})
    with pytest.raises(ValueError, match="expects"):
        runner.load_checkpoint(path, {"u": jnp.zeros(32, jnp.float32), "t": jnp.asarray(0, jnp.int32)})
    state, info = runner.run(
        _advance, _initial(), 10, interval=5, checkpoint=path, force=True, metadata={"a": 1}
    )
    assert info.start_step == 0 and int(state["t"]) == 10


def test_blow_up_names_step_leaf_and_index():
    @functools.partial(jax.jit, static_argnums=1)
    def explode(state, n):
        def one(_, s):
            s = _toy_step(s)
            u = jnp.where((s["t"] >= 17) & (jnp.arange(s["u"].size) == 5), jnp.inf, s["u"])
            return {"u": u, "t": s["t"]}

        return jax.lax.fori_loop(0, n, one, state)

    with pytest.raises(runner.BlowUp) as excinfo:
        runner.run(explode, _initial(), 40, interval=10, blow_up_hint="lower the time step")
    error = excinfo.value
    assert error.step == 17 and error.index == (5,) and "['u']" in error.leaf
    assert "step 17" in str(error) and "lower the time step" in str(error)


def test_bad_arguments():
    with pytest.raises(ValueError, match="interval"):
        runner.run(_advance, _initial(), 10, interval=0)
    with pytest.raises(ValueError, match="n_steps"):
        runner.run(_advance, _initial(), -1, interval=2)
    assert runner.find_non_finite(_initial()) is None


def test_checkpoint_every_k_blocks(tmp_path):
    path = tmp_path / "run.h5"
    steps = []
    _, info = runner.run(
        _advance,
        _initial(),
        35,
        interval=5,
        checkpoint=path,
        checkpoint_every=3,
        on_block=lambda s, k: steps.append(k),
    )
    assert steps == [5, 10, 15, 20, 25, 30, 35]
    assert info.checkpoints == 3  # after blocks 3 and 6, and the last one
    assert runner.load_checkpoint(path, _initial())[1] == 35
