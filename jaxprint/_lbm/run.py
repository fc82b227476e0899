"""Long lattice Boltzmann runs with HDF5 checkpoints, resume and blow-up location (``docs/lbm_performance.md`` §4).

``run_with_checkpoints`` drives ``lbm.run`` through ``jaxprint.runner.run``: the state (``LBMState``: the
populations and the step diagnostics reduced since step 0) is advanced in blocks of ``interval`` steps, each a
single compiled ``lax.scan``, and written to an HDF5 checkpoint after every block (atomically), so an
interrupted run loses at most one interval and ``resume=True`` continues it bit for bit (the blocks are the same
compiled computation whatever their boundaries). The checkpoint's metadata describe the configuration and the
parameters (``describe``); resuming into another setup is refused.

Blow-up: after every block the runner checks that the state is finite. A node also counts as blown up when its
density is not positive or its speed reaches ``speed_limit`` (default: the lattice speed of sound c_s, Mach 1,
far outside the weakly compressible regime, so such a state is lost even while it is still finite); such nodes
make the state count as non-finite (the populations of the worst such node, the fastest, are set to +inf in the
advanced state, never in a checkpoint). The runner then replays the block one step at a time from the last good
state and ``LBMBlowUp`` names the first step at which a node failed, the node (for a NaN the first NaN node in
C order, else the worst node) and, for a NaN, the population.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import math
from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .. import runner
from . import step as core
from .lattice import CS2

__all__ = ["LBMState", "LBMBlowUp", "DEFAULT_SPEED_LIMIT", "describe", "run_with_checkpoints"]

#: Default blow-up speed |u| = c_s (Mach 1) in lattice units.
DEFAULT_SPEED_LIMIT = math.sqrt(CS2)


class LBMState(NamedTuple):
    """What a checkpoint holds: ``f`` (Q, grid) and ``diagnostics`` (``lbm.StepDiagnostics`` reduced over the
    steps so far, or None with ``config.diagnostics=False``)."""

    f: jax.Array
    diagnostics: core.StepDiagnostics | None


class LBMBlowUp(runner.BlowUp):
    """A lattice Boltzmann run blew up. Besides ``runner.BlowUp``'s ``step``, ``leaf``, ``index`` and ``value``:
    ``node`` (the grid index of the first failing node), ``population`` (the index i of the first non-finite
    population there, with velocity ``lattice.c[i]``; None when the node left the stable range while still
    finite) and ``cause`` (``"nan"`` or ``"out_of_range"``)."""

    def __init__(
        self, base: runner.BlowUp, config: core.LBMConfig, speed_limit: float | None, hint: str = ""
    ):
        self.step, self.leaf, self.index, self.value = base.step, base.leaf, base.index, base.value
        self.node = tuple(base.index[1:]) if base.leaf == ".f" and len(base.index) > 1 else None
        lat = config.lattice_constants
        if self.node is None:
            self.population, self.cause = None, "nan"
            where = f"{base.leaf}{list(base.index)}"
        elif math.isnan(base.value):
            self.population, self.cause = int(base.index[0]), "nan"
            c = tuple(int(x) for x in lat.c[self.population])
            where = f"population {self.population} (c = {c}) at node {self.node} is NaN"
        else:
            self.population, self.cause = None, "out_of_range"
            limit = "" if speed_limit is None else f" or speed >= {speed_limit:.4g}"
            where = f"node {self.node} left the stable range (density <= 0{limit}, or an infinite population)"
        message = f"the lattice Boltzmann run blew up at step {base.step}: {where}"
        RuntimeError.__init__(self, message + (f" ({hint})" if hint else ""))


def _jsonable_value(x):
    array = np.asarray(x)
    if array.size <= 16:
        return array.tolist()
    return {
        "shape": list(array.shape),
        "sha1": hashlib.sha1(np.ascontiguousarray(array).tobytes()).hexdigest(),
    }


def describe(config: core.LBMConfig, params: core.LBMParams, force_field=None) -> dict:
    """A JSON-serialisable description of a run's setup (checkpoint metadata): the configuration (the geometry
    by its shape, boundary names and a SHA-1 of the node labels), every parameter leaf by its path (with the
    ink's type), and a SHA-1 of the force field."""
    geometry = config.geometry
    labels = np.ascontiguousarray(geometry.labels)
    out: dict[str, Any] = {
        "geometry": {
            "shape": list(geometry.shape),
            "labels_sha1": hashlib.sha1(labels.tobytes()).hexdigest(),
            "boundary_names": list(geometry.boundary_names),
        }
    }
    for field in dataclasses.fields(config):
        if field.name != "geometry":
            out[field.name] = getattr(config, field.name)
    leaves, _ = jax.tree_util.tree_flatten_with_path(params)
    described = {jax.tree_util.keystr(path): _jsonable_value(leaf) for path, leaf in leaves}
    if params.ink is not None:
        described["ink_type"] = type(params.ink).__name__
    out = {"config": out, "params": described}
    if force_field is not None:
        out["force_field"] = _jsonable_value(force_field)
    return out


@functools.partial(jax.jit, static_argnums=(0, 1, 2))
def _advance(config: core.LBMConfig, n: int, speed_limit: float | None, state: LBMState, params, force_field):
    f, info = core.run(config, state.f, params, n, force_field=force_field)
    info = core.merge_diagnostics(state.diagnostics, info) if config.diagnostics else None
    rho, u = core.macroscopic(f, _total_force(config, params, force_field, f.dtype))
    usq = jnp.sum(u * u, axis=0)
    bad = ~(rho > 0)
    if speed_limit is not None:
        bad = bad | ~(usq < speed_limit * speed_limit)
    bad = bad & jnp.asarray(config.geometry.fluid)
    # mark the worst failing node (largest speed; a non-positive density first) with +inf
    score = jnp.where(bad, jnp.where((rho > 0) & jnp.isfinite(usq), usq, jnp.inf), -jnp.inf).reshape(-1)
    worst = (jnp.arange(score.size) == jnp.argmax(score)).reshape(rho.shape) & jnp.any(bad)
    # only a finite state is marked, so that a NaN is reported where it is
    f = jnp.where(worst & jnp.all(jnp.isfinite(f)), jnp.inf, f)
    return LBMState(f, info)


def _total_force(config: core.LBMConfig, params: core.LBMParams, force_field, dtype):
    force = None
    dim = len(config.shape)
    if config.body_force:
        force = jnp.asarray(params.body_force, dtype).reshape((dim,) + (1,) * dim)
    if config.force_field:
        field = jnp.asarray(force_field, dtype)
        force = field if force is None else force + field
    return force


def run_with_checkpoints(
    config: core.LBMConfig,
    f,
    params: core.LBMParams,
    num_steps: int,
    *,
    interval: int,
    checkpoint=None,
    resume: bool = False,
    force: bool = False,
    force_field=None,
    speed_limit: float | None = DEFAULT_SPEED_LIMIT,
    metadata: Mapping[str, Any] | None = None,
    on_block: Callable[[LBMState, int], None] | None = None,
) -> tuple[jax.Array, core.StepDiagnostics | None, runner.RunInfo]:
    """Advance ``f`` to step ``num_steps`` in blocks of ``interval`` steps with an HDF5 checkpoint after each.

    Args:
        config, f, params, force_field: as for ``lbm.run`` (``f`` is ignored when resuming).
        num_steps: total steps counted from step 0 (also when resuming).
        interval: steps per block = checkpoint interval.
        checkpoint: HDF5 path or None (no checkpoints).
        resume: continue from ``checkpoint`` if it exists; its metadata must equal this run's.
        force: overwrite an existing checkpoint instead of refusing.
        speed_limit: blow-up speed |u| [lattice units] (default c_s); None checks only finiteness and ρ > 0.
        metadata: extra JSON-serialisable description stored with ``describe(config, params, force_field)``.
        on_block: ``on_block(state, step)`` after each block (outputs, progress).

    Returns:
        ``(f, diagnostics, runner.RunInfo)``: diagnostics reduced over all steps since step 0.

    Raises:
        LBMBlowUp: the step, node and population where the run failed (the checkpoint keeps the last good
            state).
        FileExistsError: ``checkpoint`` exists and neither ``resume`` nor ``force`` was given.
    """
    if not isinstance(config, core.LBMConfig):
        raise ValueError(f"run_with_checkpoints: 'config' must be an LBMConfig, got {type(config).__name__}")
    if isinstance(num_steps, bool) or not isinstance(num_steps, int | np.integer) or num_steps < 0:
        raise ValueError(
            f"run_with_checkpoints: parameter 'num_steps' = {num_steps!r} must be an integer >= 0"
        )
    if isinstance(interval, bool) or not isinstance(interval, int | np.integer) or interval < 1:
        raise ValueError(f"run_with_checkpoints: parameter 'interval' = {interval!r} must be an integer >= 1")
    if speed_limit is not None:
        if not (isinstance(speed_limit, int | float) and 0.0 < speed_limit < math.inf):
            raise ValueError(
                f"run_with_checkpoints: parameter 'speed_limit' = {speed_limit!r} is outside the valid range "
                "(0, inf) (or None)"
            )
        speed_limit = float(speed_limit)
    core.check_structure(config, params, f, force_field)
    described = describe(config, params, force_field)
    if metadata is not None:
        described["user"] = dict(metadata)
    if config.diagnostics:
        dtype = jnp.dtype(config.dtype)
        initial = core.StepDiagnostics(
            jnp.asarray(jnp.inf, dtype), jnp.zeros((), dtype), jnp.zeros((), dtype)
        )
    else:
        initial = None
    state = LBMState(jnp.asarray(f), initial)

    def advance(state: LBMState, n: int) -> LBMState:
        return _advance(config, int(n), speed_limit, state, params, force_field)

    try:
        state, info = runner.run(
            advance,
            state,
            int(num_steps),
            interval=int(interval),
            checkpoint=checkpoint,
            resume=resume,
            force=force,
            metadata=described,
            on_block=on_block,
        )
    except runner.BlowUp as error:
        if isinstance(error, LBMBlowUp):
            raise
        hint = "lower the body force or the velocities, or raise the relaxation time / its floor"
        raise LBMBlowUp(error, config, speed_limit, hint) from None
    return state.f, state.diagnostics, info
