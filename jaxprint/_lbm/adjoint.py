"""Differentiable lattice Boltzmann runs with bounded memory (``docs/lbm_performance.md`` §3).

Reverse-mode differentiation of ``lbm.run`` stores the residuals of every step: for N steps that is N times
the intermediates of one step (the 19 populations and a few dozen moment and collision fields per node), which
exhausts memory long before a useful N. ``differentiable_run`` splits the N steps into blocks of B steps and
rematerialises (Griewank & Walther 2000, "Algorithm 799: revolve"; the two-level special case):

* the outer ``lax.scan`` over the ⌈N/B⌉ blocks stores only the state at the start of each block;
* each block is wrapped in ``jax.checkpoint``: on the backward pass it is recomputed forward from its start
  state, storing the B states inside it (and, with ``remat_step=True``, each step is checkpointed as well, so
  only the populations of each step are stored, not the step's intermediates), then differentiated.

Peak memory is therefore O(N/B + B) populations arrays instead of O(N) steps' intermediates, minimised by
B ≈ √N (the default), at the cost of about one extra forward pass (two with ``remat_step``). The forward
values are bit-for-bit those of ``lbm.run`` (the same step, only the bookkeeping differs).

``mean_velocity`` and ``flow_rate`` are differentiable objectives of a state (the Guo velocity averaged over
the fluid nodes, and the volumetric flow rate through the cross-sections normal to an axis).
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from . import step as core

__all__ = ["default_block_size", "differentiable_run", "mean_velocity", "flow_rate"]


def default_block_size(num_steps: int) -> int:
    """B = ⌈√N⌉, which minimises the stored states N/B + B of the two-level checkpointing."""
    return max(1, math.ceil(math.sqrt(num_steps)))


def _check_count(owner: str, name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{owner}: parameter '{name}' = {value!r} must be an integer >= 1")
    return int(value)


def _identity_diagnostics(dtype) -> core.StepDiagnostics:
    # neutral elements of the reductions of core.run (min, max, max)
    return core.StepDiagnostics(jnp.asarray(jnp.inf, dtype), jnp.zeros((), dtype), jnp.zeros((), dtype))


@functools.partial(jax.jit, static_argnums=(0, 1, 2, 3, 4))
def _compiled(
    config: core.LBMConfig,
    num_blocks: int,
    block_size: int,
    remainder: int,
    remat_step: bool,
    f,
    params,
    force_field,
):
    step = core.make_step(config)

    def one(f):
        return step(f, params, force_field)

    if remat_step:
        one = jax.checkpoint(one, prevent_cse=False)

    def steps(carry, length: int):
        def body(c, _):
            f, info = c
            f, d = one(f)
            return (f, core.merge_diagnostics(info, d)), None

        carry, _ = jax.lax.scan(body, carry, None, length=length)
        return carry

    info = _identity_diagnostics(jnp.dtype(config.dtype)) if config.diagnostics else None
    carry = (f, info)
    if num_blocks:
        block = jax.checkpoint(functools.partial(steps, length=block_size), prevent_cse=False)
        carry, _ = jax.lax.scan(lambda c, _: (block(c), None), carry, None, length=num_blocks)
    if remainder:
        carry = jax.checkpoint(functools.partial(steps, length=remainder), prevent_cse=False)(carry)
    return carry


def differentiable_run(
    config: core.LBMConfig,
    f,
    params: core.LBMParams,
    num_steps: int,
    *,
    block_size: int | None = None,
    force_field=None,
    remat_step: bool = True,
):
    """``lbm.run`` with two-level checkpointing, for ``jax.grad`` through long runs in bounded memory.

    Args:
        config, f, params, force_field: as for ``lbm.run``.
        num_steps: N >= 1 steps.
        block_size: B steps per checkpointed block (default ⌈√N⌉); the last block holds N mod B steps.
        remat_step: also checkpoint every step inside a block (store only the populations of each step).

    Returns:
        ``(f, diagnostics)`` exactly as ``lbm.run`` (the same populations, bit for bit; diagnostics reduced
        over the steps, None with ``config.diagnostics=False``). Memory of the reverse pass:
        O(N/B + B) population arrays.
    """
    if not isinstance(config, core.LBMConfig):
        raise ValueError(f"differentiable_run: 'config' must be an LBMConfig, got {type(config).__name__}")
    num_steps = _check_count("differentiable_run", "num_steps", num_steps)
    block = (
        default_block_size(num_steps)
        if block_size is None
        else _check_count("differentiable_run", "block_size", block_size)
    )
    block = min(block, num_steps)
    if not isinstance(remat_step, bool):
        raise ValueError("differentiable_run: parameter 'remat_step' must be True or False")
    return _compiled(config, num_steps // block, block, num_steps % block, remat_step, f, params, force_field)


def _axis(owner: str, config: core.LBMConfig, axis) -> int:
    dim = len(config.shape)
    if isinstance(axis, bool) or axis not in range(dim):
        raise ValueError(f"{owner}: parameter 'axis' = {axis!r} must be one of {tuple(range(dim))}")
    return int(axis)


def _total_force(config: core.LBMConfig, params: core.LBMParams, force_field, dtype):
    force = None
    if config.body_force:
        dim = len(config.shape)
        force = jnp.asarray(params.body_force, dtype).reshape((dim,) + (1,) * dim)
    if config.force_field:
        field = jnp.asarray(force_field, dtype)
        force = field if force is None else force + field
    return force


def mean_velocity(
    config: core.LBMConfig, f, params: core.LBMParams, axis: int, force_field=None
) -> jax.Array:
    """Component ``axis`` of the Guo velocity u = (Σ c f + F/2)/ρ averaged over the fluid nodes [lattice]."""
    axis = _axis("mean_velocity", config, axis)
    fluid = jnp.asarray(config.geometry.fluid)
    _, u = core.macroscopic(f, _total_force(config, params, force_field, f.dtype))
    return jnp.sum(jnp.where(fluid, u[axis], 0.0)) / int(np.sum(config.geometry.fluid))


def flow_rate(config: core.LBMConfig, f, params: core.LBMParams, axis: int, force_field=None) -> jax.Array:
    """Volumetric flow rate Q = Σ_cross-section u_axis [lattice units Δx³/Δt] through the planes normal to
    ``axis``, averaged over the planes (the mass-weighted form ρu would differ by O(Ma²))."""
    axis = _axis("flow_rate", config, axis)
    fluid = jnp.asarray(config.geometry.fluid)
    _, u = core.macroscopic(f, _total_force(config, params, force_field, f.dtype))
    return jnp.sum(jnp.where(fluid, u[axis], 0.0)) / config.shape[axis]
