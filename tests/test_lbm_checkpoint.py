"""Checkpointed lattice Boltzmann runs (``jaxprint._lbm.run``): HDF5 checkpoints, bit-exact resume, at most one
interval lost, and blow-ups stopped with the step, node and population where they appear."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

from jaxprint import lbm, runner
from jaxprint._lbm import run as lr

# One small float32 configuration for every test (each compiled block length is shared between the tests):
# a D2Q9 plane channel, 12 fluid layers, periodic along x, driven by a body force.
GEOMETRY = lbm.channel(12, 6, normal=1, dim=2)
CONFIG = lbm.LBMConfig(GEOMETRY, lattice="D2Q9", collision="bgk", body_force=True)
INTERVAL = 10
STABLE = lbm.LBMParams(relaxation_time=0.8, body_force=jnp.asarray([1e-5, 0.0]))
# τ = 0.5005 (ν ≈ 1.7e-4) with a large force: the nearly inviscid flow accelerates past the speed of sound
# c_s = 0.577 after about 270 steps (finite but lost)
UNSTABLE = lbm.LBMParams(relaxation_time=0.5005, body_force=jnp.asarray([2e-3, 0.0]))


class Interrupt(Exception):
    pass


def test_resume_is_bit_identical_and_loses_at_most_one_interval(tmp_path):
    f0 = lbm.initial_state(CONFIG)
    reference, ref_info, info = lr.run_with_checkpoints(CONFIG, f0, STABLE, 50, interval=INTERVAL)
    assert info.step == 50 and info.checkpoints == 0
    path = tmp_path / "lbm.h5"

    def interrupt_after_block_3(state, step):
        if step == 30:
            raise Interrupt

    with pytest.raises(Interrupt):
        lr.run_with_checkpoints(
            CONFIG, f0, STABLE, 50, interval=INTERVAL, checkpoint=path, on_block=interrupt_after_block_3
        )
    # the interrupt came after block 3 was written: nothing but the running block is lost
    like = lr.LBMState(f0, ref_info)
    state, step, metadata = runner.load_checkpoint(path, like)
    assert step == 30
    assert metadata["config"]["collision"] == "bgk" and metadata["config"]["lattice"] == "D2Q9"
    assert metadata["params"][".relaxation_time"] == pytest.approx(0.8)
    # a fresh start would refuse to overwrite the checkpoint
    with pytest.raises(FileExistsError):
        lr.run_with_checkpoints(CONFIG, f0, STABLE, 50, interval=INTERVAL, checkpoint=path)
    # resuming into another setup (a different relaxation time) is refused
    other = lbm.LBMParams(relaxation_time=0.9, body_force=STABLE.body_force)
    with pytest.raises(ValueError, match="different setup"):
        lr.run_with_checkpoints(CONFIG, f0, other, 50, interval=INTERVAL, checkpoint=path, resume=True)
    # the initial state passed on resume is ignored (the checkpoint's is used)
    resumed, resumed_info, info = lr.run_with_checkpoints(
        CONFIG, f0 * 0.5, STABLE, 50, interval=INTERVAL, checkpoint=path, resume=True
    )
    assert info.start_step == 30 and info.step == 50 and info.checkpoints == 2
    # bit for bit: every block is the same compiled computation
    np.testing.assert_array_equal(np.asarray(resumed), np.asarray(reference))
    for a, b in zip(resumed_info, ref_info, strict=True):
        assert float(a) == float(b)
    assert 0 < float(ref_info.max_speed) < 1e-3 and float(ref_info.min_relaxation_time) == pytest.approx(0.8)


def test_nan_names_step_node_and_population(tmp_path):
    f0 = np.array(lbm.initial_state(CONFIG))
    f0[3, 2, 5] = np.nan  # one population of one fluid node
    path = tmp_path / "nan.h5"
    with pytest.raises(lr.LBMBlowUp) as caught:
        lr.run_with_checkpoints(CONFIG, jnp.asarray(f0), STABLE, 50, interval=INTERVAL, checkpoint=path)
    error = caught.value
    # the collision at node (2, 5) spreads the NaN to all its populations in step 1; the first NaN in C order
    # is population 0 (the rest population, which does not move) of that node
    assert error.step == 1 and error.node == (2, 5) and error.population == 0 and error.cause == "nan"
    assert "step 1" in str(error) and "(2, 5)" in str(error) and "population 0" in str(error)
    assert isinstance(error, runner.BlowUp)
    assert not path.exists()  # no good block, no checkpoint


def test_unstable_run_stops_where_the_node_leaves_the_stable_range(tmp_path):
    path = tmp_path / "unstable.h5"
    f0 = lbm.initial_state(CONFIG)
    with pytest.raises(lr.LBMBlowUp) as caught:
        lr.run_with_checkpoints(CONFIG, f0, UNSTABLE, 1000, interval=INTERVAL, checkpoint=path)
    error = caught.value
    assert error.cause == "out_of_range" and error.population is None
    assert 100 < error.step < 1000
    # the checkpoint holds the last good block, at most one interval before the failure
    like = lr.LBMState(f0, lbm.StepDiagnostics(*(jnp.zeros((), jnp.float32),) * 3))
    state, step, _ = runner.load_checkpoint(path, like)
    assert step == (error.step - 1) // INTERVAL * INTERVAL
    # independent check with the plain step: from the checkpoint, every node stays below c_s until step
    # error.step, where the named node is the fastest one and at or above c_s
    advance = lbm.make_step(CONFIG)
    f = state.f
    speeds = []
    for _ in range(step, error.step):
        f, _ = advance(f, UNSTABLE)
        _, u = lbm.macroscopic(f, UNSTABLE.body_force)
        speed = np.sqrt(np.sum(np.asarray(u) ** 2, axis=0)) * GEOMETRY.fluid
        speeds.append(speed)
    assert all(np.max(s) < lr.DEFAULT_SPEED_LIMIT for s in speeds[:-1])
    assert np.max(speeds[-1]) >= lr.DEFAULT_SPEED_LIMIT
    # the named node is the fastest (up to float32 rounding: the channel is mirror-symmetric, so ties are
    # broken by round-off, which may differ between this eager check and the compiled run)
    assert speeds[-1][error.node] >= lr.DEFAULT_SPEED_LIMIT
    assert speeds[-1][error.node] >= np.max(speeds[-1]) * (1 - 1e-5)


def test_speed_limit_none_and_argument_errors(tmp_path):
    f0 = lbm.initial_state(CONFIG)
    # without a speed limit the same unstable setup runs past the point where it left the stable range
    f, _, info = lr.run_with_checkpoints(CONFIG, f0, UNSTABLE, 300, interval=INTERVAL, speed_limit=None)
    assert info.step == 300 and np.all(np.isfinite(np.asarray(f)))
    for name, kwargs in (
        ("interval", {"interval": 0}),
        ("num_steps", {"interval": 10, "num_steps": -1}),
        ("speed_limit", {"interval": 10, "speed_limit": -1.0}),
        ("speed_limit", {"interval": 10, "speed_limit": math.inf}),
    ):
        n = kwargs.pop("num_steps", 10)
        with pytest.raises(ValueError, match=name):
            lr.run_with_checkpoints(CONFIG, f0, STABLE, n, **kwargs)
    with pytest.raises(ValueError, match="dtype"):
        lr.run_with_checkpoints(CONFIG, f0.astype(jnp.float64), STABLE, 10, interval=10)


def test_describe_is_json_and_tells_setups_apart():
    import json

    a = lr.describe(CONFIG, STABLE)
    b = lr.describe(CONFIG, UNSTABLE)
    c = lr.describe(
        lbm.LBMConfig(lbm.channel(10, 6, normal=1, dim=2), lattice="D2Q9", body_force=True), STABLE
    )
    assert json.loads(json.dumps(a)) == a
    assert a != b and a["config"] != c["config"]
    assert a["config"]["geometry"]["shape"] == [6, 14]
