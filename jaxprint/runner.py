"""Long runs without losing work: blocks of jitted steps, HDF5 checkpoints, resume, and blow-up detection.

A simulation state is any PyTree of arrays (the lattice Boltzmann populations, cell vertex positions, a step
counter, …). :func:`run` advances it in blocks of ``interval`` steps with a user-supplied jitted
``advance(state, n)``; after every block it

1. checks that every leaf is finite — if not, it replays the block one step at a time from the last good state
   and raises :class:`BlowUp` naming the first step, the leaf and the array index where a NaN or infinity
   appeared (nothing of the good state is lost: it is still in the last checkpoint);
2. writes the state to an HDF5 checkpoint (atomically: a temporary file renamed over the old one), so an
   interrupted run loses at most one interval.

``run(..., resume=True)`` continues from the checkpoint; the stored metadata (a dictionary describing the
run, e.g. the scene's configuration) must match, so a checkpoint is never resumed into a different setup.
Because each block is the same compiled computation whatever the block boundaries, a resumed run is bit-for-bit
identical to an uninterrupted one (tested in ``tests/test_runner.py``).
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import h5py
import jax
import numpy as np

__all__ = [
    "BlowUp",
    "RunInfo",
    "save_checkpoint",
    "load_checkpoint",
    "find_non_finite",
    "run",
]

_FORMAT = "jaxprint-checkpoint-1"


class BlowUp(RuntimeError):
    """The state became non-finite: ``step`` (the first step whose result is non-finite), ``leaf`` (its path
    in the state PyTree), ``index`` (the first non-finite entry) and ``value``."""

    def __init__(self, step: int, leaf: str, index: tuple[int, ...], value: float, hint: str = ""):
        self.step, self.leaf, self.index, self.value = step, leaf, index, value
        message = f"the simulation blew up at step {step}: {leaf}{list(index)} = {value}"
        super().__init__(message + (f" ({hint})" if hint else ""))


@dataclasses.dataclass(frozen=True)
class RunInfo:
    """What :func:`run` did: the final step, the step it started from (> 0 after a resume), the number of
    checkpoints written and the wall-clock time in seconds."""

    step: int
    start_step: int
    checkpoints: int
    wall_time: float


def _leaves_with_names(state) -> list[tuple[str, Any]]:
    flat, _ = jax.tree_util.tree_flatten_with_path(state)
    return [(jax.tree_util.keystr(path) or "state", leaf) for path, leaf in flat]


def find_non_finite(state) -> tuple[str, tuple[int, ...], float] | None:
    """The first non-finite entry of a state PyTree as ``(leaf path, index, value)``, or ``None``."""
    for name, leaf in _leaves_with_names(state):
        array = np.asarray(leaf)
        if not np.issubdtype(array.dtype, np.inexact):
            continue
        bad = ~np.isfinite(array)
        if bad.any():
            index = tuple(int(i) for i in np.argwhere(bad)[0])
            return name, index, float(array[index])
    return None


def _json_metadata(metadata: Mapping[str, Any] | None) -> str:
    return json.dumps(dict(metadata or {}), sort_keys=True, default=str)


def save_checkpoint(path, state, step: int, metadata: Mapping[str, Any] | None = None) -> Path:
    """Write ``state`` (a PyTree of arrays) and ``step`` to the HDF5 file ``path``, atomically.

    The file holds one dataset per leaf, named by the leaf's PyTree path, and the attributes ``format``,
    ``step``, ``metadata`` (JSON) and ``written`` (UTC time). An existing checkpoint at ``path`` is replaced
    only once the new one is complete.
    """
    path = Path(path)
    if not path.parent.is_dir():
        raise FileNotFoundError(
            f"cannot write the checkpoint {path}: the folder {path.parent} does not exist"
        )
    temporary = path.with_name(path.name + ".partial")
    with h5py.File(temporary, "w") as file:
        file.attrs["format"] = _FORMAT
        file.attrs["step"] = int(step)
        file.attrs["metadata"] = _json_metadata(metadata)
        file.attrs["written"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
        group = file.create_group("state")
        for i, (name, leaf) in enumerate(_leaves_with_names(state)):
            dataset = group.create_dataset(f"{i:04d}", data=np.asarray(leaf))
            dataset.attrs["path"] = name
    os.replace(temporary, path)
    return path


def load_checkpoint(path, like, metadata: Mapping[str, Any] | None = None):
    """Read a checkpoint written by :func:`save_checkpoint` into the structure of ``like``.

    Returns ``(state, step, metadata)``. Raises ``ValueError`` if the file is not a jaxprint checkpoint, if
    its leaves do not match ``like`` (names, shapes, dtypes), or if ``metadata`` is given and differs from the
    stored metadata (a checkpoint of another setup).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    names = _leaves_with_names(like)
    with h5py.File(path, "r") as file:
        if file.attrs.get("format") != _FORMAT:
            raise ValueError(f"{path} is not a jaxprint checkpoint (format {file.attrs.get('format')!r})")
        stored = file.attrs["metadata"]
        if metadata is not None and stored != _json_metadata(metadata):
            raise ValueError(
                f"{path} was written by a different setup; stored metadata {stored} != expected "
                f"{_json_metadata(metadata)}"
            )
        group = file["state"]
        if len(group) != len(names):
            raise ValueError(f"{path} holds {len(group)} arrays, the state has {len(names)}")
        leaves = []
        for i, (name, leaf) in enumerate(names):
            dataset = group[f"{i:04d}"]
            like_leaf = np.asarray(leaf)
            if (
                dataset.attrs["path"] != name
                or dataset.shape != like_leaf.shape
                or dataset.dtype != like_leaf.dtype
            ):
                raise ValueError(
                    f"{path}: array {i} is {dataset.attrs['path']} {dataset.shape} {dataset.dtype}, the state "
                    f"expects {name} {like_leaf.shape} {like_leaf.dtype}"
                )
            leaves.append(jax.numpy.asarray(dataset[()]))
        step = int(file.attrs["step"])
        stored_metadata = json.loads(stored)
    treedef = jax.tree_util.tree_structure(like)
    return jax.tree_util.tree_unflatten(treedef, leaves), step, stored_metadata


def _locate_blow_up(advance, good_state, good_step: int, n: int, hint: str) -> BlowUp:
    state = good_state
    for k in range(1, n + 1):
        state = advance(state, 1)
        bad = find_non_finite(state)
        if bad is not None:
            return BlowUp(good_step + k, *bad, hint=hint)
    return BlowUp(good_step + n, "state", (), float("nan"), hint="non-finite only in the blocked run")


def run(
    advance: Callable[[Any, int], Any],
    state,
    n_steps: int,
    *,
    interval: int,
    checkpoint=None,
    resume: bool = False,
    force: bool = False,
    metadata: Mapping[str, Any] | None = None,
    on_block: Callable[[Any, int], None] | None = None,
    blow_up_hint: str = "",
    checkpoint_every: int = 1,
) -> tuple[Any, RunInfo]:
    """Advance ``state`` to step ``n_steps`` in blocks of ``interval`` steps.

    Args:
        advance: ``advance(state, n) -> state`` doing ``n`` steps (jitted, ``n`` static). Called with
            ``n = interval`` (and a shorter last block, and ``n = 1`` to locate a blow-up).
        state: the initial state (ignored when resuming from an existing checkpoint).
        n_steps: total number of steps of the run (counted from step 0, also when resuming).
        interval: steps per block = checkpoint interval (> 0).
        checkpoint: HDF5 path, or ``None`` for no checkpoints.
        resume: continue from ``checkpoint`` if it exists (its metadata must equal ``metadata``).
        force: overwrite an existing checkpoint instead of refusing (when not resuming).
        metadata: JSON-serialisable description of the run, stored in and checked against the checkpoint.
        on_block: called as ``on_block(state, step)`` after every block (outputs, progress bars).
        blow_up_hint: appended to the :class:`BlowUp` message (e.g. which parameter to change).
        checkpoint_every: write the checkpoint after every this many blocks (and after the last one), so
            outputs can be recorded every block and checkpoints less often.

    Returns:
        ``(state, RunInfo)``.

    Raises:
        BlowUp: a leaf became non-finite; the exception names the step, the leaf and the index.
        FileExistsError: ``checkpoint`` exists and neither ``resume`` nor ``force`` was given.
    """
    if int(n_steps) != n_steps or n_steps < 0:
        raise ValueError(f"run: parameter 'n_steps' = {n_steps!r} must be a non-negative integer")
    if int(interval) != interval or interval < 1:
        raise ValueError(f"run: parameter 'interval' = {interval!r} must be a positive integer")
    start = time.perf_counter()
    step = 0
    if checkpoint is not None:
        checkpoint = Path(checkpoint)
        if checkpoint.exists():
            if resume:
                state, step, _ = load_checkpoint(checkpoint, state, metadata)
            elif not force:
                raise FileExistsError(
                    f"{checkpoint} already exists; resume from it (resume=True / --resume) or overwrite it "
                    "(force=True / --force)"
                )
    start_step = step
    if step > n_steps:
        raise ValueError(f"run: the checkpoint is at step {step}, beyond the requested n_steps = {n_steps}")
    if int(checkpoint_every) != checkpoint_every or checkpoint_every < 1:
        raise ValueError(
            f"run: parameter 'checkpoint_every' = {checkpoint_every!r} must be a positive integer"
        )
    written = 0
    blocks = 0
    while step < n_steps:
        n = min(int(interval), n_steps - step)
        new_state = advance(state, n)
        if find_non_finite(new_state) is not None:
            raise _locate_blow_up(advance, state, step, n, blow_up_hint)
        state, step = new_state, step + n
        blocks += 1
        if checkpoint is not None and (blocks % checkpoint_every == 0 or step == n_steps):
            save_checkpoint(checkpoint, state, step, metadata)
            written += 1
        if on_block is not None:
            on_block(state, step)
    return state, RunInfo(step, start_step, written, time.perf_counter() - start)
