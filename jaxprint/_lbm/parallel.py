"""One lattice Boltzmann simulation on several devices: slabs along one grid axis with halo exchange
(``docs/lbm_performance.md`` §2).

The grid is cut into n equal slabs along ``axis`` (n devices of a one-dimensional ``jax.sharding.Mesh``); the
populations, the optional force field and every boundary mask live on the device that owns their slab
(``jax.shard_map``). One step on a device is

1. collision of the local slab (moments, relaxation time, collision: exactly the single-device code);
2. halo exchange: of the post-collision populations only the 5 (D3Q19) or 3 (D2Q9) that cross the cut in each
   direction are needed, and only their boundary layer: two ``jax.lax.ppermute`` calls per step move
   one layer of 5 (3) populations to each neighbour (periodic ring, so the domain stays periodic along
   ``axis`` as in the single-device run);
3. pull streaming and the boundary links on the slab padded by the received layers, then the padding is cut
   off.

Specular (free-slip) links that read a tangential neighbour across the cut read a population that crosses
the cut in the same direction, so the same halo serves them. Every node therefore sees exactly the
arithmetic of the single-device step; the result is equal to ``lbm.run`` to rounding (bitwise in practice,
tested). The step diagnostics are reduced over the devices with ``pmin``/``pmax``/``psum``.

On CPU several virtual devices need ``XLA_FLAGS=--xla_force_host_platform_device_count=N`` set before JAX is
imported; on GPUs ``jax.devices()`` lists them.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Literal

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from . import step as core
from .boundaries import LinkTables, stream

__all__ = ["sharded_run", "slab_sharding"]

_AXIS_NAME = "lattice"
Method = Literal["auto", "halo", "gspmd"]


def _check(config, num_steps, devices, axis):
    if not isinstance(config, core.LBMConfig):
        raise ValueError(f"sharded_run: 'config' must be an LBMConfig, got {type(config).__name__}")
    if isinstance(num_steps, bool) or not isinstance(num_steps, int | np.integer) or num_steps < 1:
        raise ValueError(f"sharded_run: parameter 'num_steps' = {num_steps!r} must be an integer >= 1")
    dim = len(config.shape)
    if isinstance(axis, bool) or axis not in range(dim):
        raise ValueError(f"sharded_run: parameter 'axis' = {axis!r} must be one of {tuple(range(dim))}")
    devices = tuple(jax.devices() if devices is None else devices)
    if not devices:
        raise ValueError("sharded_run: parameter 'devices' is empty")
    n = config.shape[axis]
    if n % len(devices):
        raise ValueError(
            f"sharded_run: the grid has {n} nodes along axis {axis}, not divisible by the {len(devices)} devices "
            f"(valid: a device count that divides {n})"
        )
    return int(num_steps), devices, int(axis)


def _grid_spec(dim: int, axis: int, leading: int) -> P:
    """PartitionSpec of an array with ``leading`` unsharded axes before the grid, sharded along grid ``axis``."""
    spec = [None] * (leading + dim)
    spec[leading + axis] = _AXIS_NAME
    return P(*spec)


def slab_sharding(config: core.LBMConfig, devices=None, axis: int = 0) -> NamedSharding:
    """The ``NamedSharding`` of populations (Q, grid) cut into slabs along grid ``axis`` over ``devices``."""
    _, devices, axis = _check(config, 1, devices, axis)
    mesh = Mesh(np.array(devices), (_AXIS_NAME,))
    return NamedSharding(mesh, _grid_spec(len(config.shape), axis, 1))


# ------------------------------------------------------------------------------------------ link tables


class _Slot(int):
    """Placeholder for the k-th grid-shaped array taken out of the link tables."""


def _extract(obj, shape, arrays):
    if isinstance(obj, np.ndarray) and obj.shape == shape:
        arrays.append(obj)
        return _Slot(len(arrays) - 1)
    if isinstance(obj, dict):
        return {key: _extract(value, shape, arrays) for key, value in obj.items()}
    if isinstance(obj, list | tuple):
        return type(obj)(_extract(value, shape, arrays) for value in obj)
    return obj


def _insert(obj, arrays):
    if isinstance(obj, _Slot):
        return arrays[int(obj)]
    if isinstance(obj, dict):
        return {key: _insert(value, arrays) for key, value in obj.items()}
    if isinstance(obj, list | tuple):
        return type(obj)(_insert(value, arrays) for value in obj)
    return obj


def _flatten_tables(tables: LinkTables | None, shape: tuple[int, ...]):
    """The grid-shaped arrays of ``tables`` (masks, weights) as a list, and the tables with placeholders.

    Generic over the fields of ``LinkTables`` (dicts, lists and tuples of arrays), so new kinds of boundary
    links are sharded without changes here.
    """
    if tables is None:
        return [], None
    arrays: list[np.ndarray] = []
    recipe = {
        field.name: _extract(getattr(tables, field.name), shape, arrays)
        for field in dataclasses.fields(tables)
    }
    return arrays, recipe


def _rebuild_tables(recipe, arrays) -> LinkTables | None:
    if recipe is None:
        return None
    return LinkTables(**{name: _insert(value, arrays) for name, value in recipe.items()})


# ------------------------------------------------------------------------------------------ the local step


def _core_tables(config: core.LBMConfig) -> LinkTables | None:
    # the hook into the core: the link tables exactly as lbm's single-device step builds them
    return core.boundary_links(config.geometry, config.lattice, config.curved_walls)


def _cast(tree, dtype):
    def cast(x):
        if isinstance(x, jax.Array | np.ndarray) and jnp.issubdtype(x.dtype, jnp.floating):
            return x.astype(dtype)
        return x

    return jax.tree_util.tree_map(cast, tree)


def _pad(x, axis: int, before, after):
    """Concatenate layers ``before`` and ``after`` (one layer each, or None for zeros) along ``axis``."""
    layer = jax.lax.slice_in_dim(x, 0, 1, axis=axis)
    before = jnp.zeros_like(layer) if before is None else before
    after = jnp.zeros_like(layer) if after is None else after
    return jnp.concatenate([before, x, after], axis=axis)


def _local_step(config: core.LBMConfig, axis: int, recipe, n_devices: int, n_fluid: int):
    lat = config.lattice_constants
    dtype = jnp.dtype(config.dtype)
    # populations that cross the cut: c_axis > 0 pull from x − 1 (they need the left neighbour's last layer),
    # c_axis < 0 pull from x + 1 (the right neighbour's first layer)
    right = [i for i in range(lat.q) if lat.c[i, axis] > 0]
    left = [i for i in range(lat.q) if lat.c[i, axis] < 0]
    to_right = [(k, (k + 1) % n_devices) for k in range(n_devices)]
    to_left = [(k, (k - 1) % n_devices) for k in range(n_devices)]

    def step(f, params, force_field, masks, fluid):
        # masks: the link-table arrays of this slab, padded by one (zero) layer on both sides along axis
        loc = core.collide(config, params, f, force_field)
        post = loc.post
        size = f.shape[1 + axis]
        last = jnp.stack([jax.lax.slice_in_dim(post[i], size - 1, size, axis=axis) for i in right])
        first = jnp.stack([jax.lax.slice_in_dim(post[i], 0, 1, axis=axis) for i in left])
        from_left = jax.lax.ppermute(last, _AXIS_NAME, to_right)
        from_right = jax.lax.ppermute(first, _AXIS_NAME, to_left)
        padded = []
        for i in range(lat.q):
            if i in right:
                padded.append(_pad(post[i], axis, from_left[right.index(i)], None))
            elif i in left:
                padded.append(_pad(post[i], axis, None, from_right[left.index(i)]))
            else:
                padded.append(_pad(post[i], axis, None, None))
        rho = _pad(loc.rho, axis, None, None)
        u = [_pad(ua, axis, None, None) for ua in loc.u]
        tables = _rebuild_tables(recipe, masks)
        streamed = stream(lat, tables, padded, rho, u, params.boundary_velocity, params.outlet_density)
        f_new = jax.lax.slice_in_dim(streamed, 1, size + 1, axis=1 + axis)
        if not config.diagnostics:
            return f_new, None
        usq = loc.u[0] * loc.u[0]
        for a in range(1, lat.dim):
            usq = usq + loc.u[a] * loc.u[a]
        usq = jnp.where(fluid, usq, 0.0)
        max_speed = jnp.sqrt(jax.lax.pmax(jnp.max(usq), _AXIS_NAME))
        if config.newtonian:
            min_tau = jnp.asarray(loc.tau, dtype)
            clipped = jnp.zeros((), dtype)
        else:
            min_tau = jax.lax.pmin(jnp.min(jnp.where(fluid, loc.tau, jnp.inf)), _AXIS_NAME)
            count = jax.lax.psum(jnp.sum(loc.clipped & fluid, dtype=dtype), _AXIS_NAME)
            clipped = count / n_fluid
        return f_new, core.StepDiagnostics(min_tau.astype(dtype), clipped, max_speed)

    return step


@functools.lru_cache(maxsize=16)
def _compiled(config: core.LBMConfig, num_steps: int, devices: tuple, axis: int):
    lat = config.lattice_constants
    dim = lat.dim
    n_devices = len(devices)
    mesh = Mesh(np.array(devices), (_AXIS_NAME,))
    fluid = np.asarray(config.geometry.fluid)
    arrays, recipe = _flatten_tables(_core_tables(config), config.shape)
    n_fluid = int(np.sum(fluid))
    step = _local_step(config, axis, recipe, n_devices, n_fluid)
    dtype = jnp.dtype(config.dtype)
    grid_spec = _grid_spec(dim, axis, 0)
    pop_spec = _grid_spec(dim, axis, 1)
    field_spec = pop_spec if config.force_field else P()  # (an absent leaf takes any spec)

    def local_run(f, params, force_field, masks, fluid):
        params = _cast(params, dtype)
        if force_field is not None:
            force_field = force_field.astype(dtype)
        masks = [_pad(m, axis, None, None) for m in masks]
        f, info = step(f, params, force_field, masks, fluid)

        def body(carry, _):
            f, info = carry
            f, d = step(f, params, force_field, masks, fluid)
            return (f, core.merge_diagnostics(info, d)), None

        if num_steps > 1:
            (f, info), _ = jax.lax.scan(body, (f, info), None, length=num_steps - 1)
        return f, info

    info_spec = P()
    mapped = jax.shard_map(
        local_run,
        mesh=mesh,
        in_specs=(pop_spec, P(), field_spec, grid_spec, grid_spec),
        out_specs=(pop_spec, info_spec),
        check_vma=False,
    )
    masks = [jax.device_put(a, NamedSharding(mesh, grid_spec)) for a in arrays]
    fluid_array = jax.device_put(fluid, NamedSharding(mesh, grid_spec))
    pop_sharding = NamedSharding(mesh, pop_spec)
    run = jax.jit(mapped)

    def call(f, params, force_field):
        f = jax.device_put(f, pop_sharding)
        if force_field is not None:
            force_field = jax.device_put(force_field, NamedSharding(mesh, field_spec))
        return run(f, params, force_field, masks, fluid_array)

    return call


def sharded_run(
    config: core.LBMConfig,
    f,
    params: core.LBMParams,
    num_steps: int,
    *,
    devices=None,
    axis: int = 0,
    force_field=None,
    method: Method = "auto",
):
    """``lbm.run`` on several devices: the grid is cut into equal slabs along grid ``axis`` (0 = x), one per
    device of ``devices`` (default ``jax.devices()``).

    ``method``:
        ``"halo"``: ``jax.shard_map`` with an explicit one-layer halo exchange of the populations that cross
            the cut (module docstring);
        ``"gspmd"``: the unchanged single-device ``lbm.run`` compiled for inputs placed with
            ``slab_sharding``; XLA's SPMD partitioner inserts the exchanges of the ``jnp.roll`` streaming;
        ``"auto"`` (default): ``"halo"``, except ``"gspmd"`` for ``config.curved_walls`` (whose link tables
            the halo method does not shard yet, ``docs/lbm_performance.md`` §2).

    Returns ``(f, diagnostics)`` as ``lbm.run`` does; ``f`` stays sharded (``slab_sharding``), so a following
    ``sharded_run`` continues without moving data. The number of nodes along ``axis`` must be divisible by the
    number of devices. Compiled once per (config, num_steps, devices, axis, method).
    """
    num_steps, devices, axis = _check(config, num_steps, devices, axis)
    if method not in ("auto", "halo", "gspmd"):
        raise ValueError(f"sharded_run: parameter 'method' = {method!r}; valid: 'auto', 'halo', 'gspmd'")
    core.check_structure(config, params, f, force_field)
    if method == "auto":
        method = "gspmd" if config.curved_walls else "halo"
    if method == "halo":
        if config.curved_walls:
            raise ValueError(
                "sharded_run: method 'halo' does not support curved_walls=True; use 'gspmd' or 'auto'"
            )
        return _compiled(config, num_steps, devices, axis)(f, params, force_field)
    mesh = Mesh(np.array(devices), (_AXIS_NAME,))
    dim = len(config.shape)
    f = jax.device_put(f, NamedSharding(mesh, _grid_spec(dim, axis, 1)))
    if force_field is not None:
        force_field = jax.device_put(force_field, NamedSharding(mesh, _grid_spec(dim, axis, 1)))
    return core.run(config, f, params, num_steps, force_field=force_field)
