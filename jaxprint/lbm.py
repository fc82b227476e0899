"""Lattice Boltzmann solver for generalized Newtonian inks (D3Q19, and D2Q9 for tests).

Public entry point; the physics lives in the private package :mod:`jaxprint._lbm` (``lattice``, ``collision``,
``boundaries``, ``geometry``, ``units``, ``step``: the composable step API; ``parallel``, ``adjoint``, ``run``:
the drivers around it). Everything is in lattice units (Δx = Δt = 1,
reference density 1); ``LatticeUnits`` maps SI quantities to and from them. See ``docs/lbm.md``.

Design
    * ``LBMConfig`` is static and hashable: geometry (node labels), lattice, collision operator, whether the
      ink is Newtonian, whether a uniform body force and/or a per-node force field is present, dtype.
      Boundary masks are built from the geometry once, in NumPy, and closed over as constants.
    * ``LBMParams`` is a pytree of the continuous parameters (relaxation time or ink, forces, wall and inlet
      velocities, outlet density, TRT/MRT rates, τ bounds), so ``jax.grad``/``jax.vmap`` act on them.
    * ``make_step(config)`` returns ``step(f, params, force_field=None) -> (f_new, StepDiagnostics)``, one
      jitted computation per step that contains only the effects the configuration asks for (the branches
      are Python ``if``s at trace time). ``run`` drives N steps with ``lax.scan``.
    * Populations are one array f of shape (Q, nx, ny[, nz]) (structure of arrays, q first), float32 by
      default and float64 with ``LBMConfig(dtype="float64")``.
"""

from ._lbm.adjoint import default_block_size, differentiable_run, flow_rate, mean_velocity
from ._lbm.boundaries import LinkTables, link_tables
from ._lbm.geometry import (
    FLUID,
    FREE_SLIP,
    PRESSURE,
    VELOCITY,
    WALL,
    Geometry,
    box,
    channel,
    contraction,
    couette,
    duct,
    nozzle_exit,
    pipe,
)
from ._lbm.lattice import CS2, D2Q9, D3Q19, Lattice
from ._lbm.parallel import sharded_run, slab_sharding
from ._lbm.run import LBMBlowUp, LBMState, describe, run_with_checkpoints
from ._lbm.step import (
    DEFAULT_RELAXATION_TIME_MAX,
    DEFAULT_RELAXATION_TIME_MIN,
    LBMConfig,
    LBMParams,
    LocalFields,
    Observables,
    StepDiagnostics,
    boundary_links,
    cast_parameters,
    check_structure,
    collide,
    equilibrium,
    initial_state,
    macroscopic,
    make_step,
    merge_diagnostics,
    observables,
    run,
    shear_rate,
    step_function,
    strain_rate,
    stream,
    total_force,
)
from ._lbm.units import LatticeUnits, UnitsReport

__all__ = [
    "CS2",
    "D3Q19",
    "D2Q9",
    "Lattice",
    "FLUID",
    "WALL",
    "FREE_SLIP",
    "PRESSURE",
    "VELOCITY",
    "Geometry",
    "box",
    "channel",
    "couette",
    "pipe",
    "duct",
    "nozzle_exit",
    "contraction",
    "LatticeUnits",
    "UnitsReport",
    "LBMConfig",
    "LBMParams",
    "StepDiagnostics",
    "merge_diagnostics",
    "Observables",
    "DEFAULT_RELAXATION_TIME_MIN",
    "DEFAULT_RELAXATION_TIME_MAX",
    "make_step",
    "run",
    "equilibrium",
    "initial_state",
    "macroscopic",
    "strain_rate",
    "shear_rate",
    "observables",
    # the composable step (docs/lbm.md, "Building your own loop")
    "step_function",
    "check_structure",
    "cast_parameters",
    "collide",
    "LocalFields",
    "total_force",
    "boundary_links",
    "stream",
    "LinkTables",
    "link_tables",
    # drivers around the step: several devices, gradients in bounded memory, checkpointed long runs
    "sharded_run",
    "slab_sharding",
    "differentiable_run",
    "default_block_size",
    "mean_velocity",
    "flow_rate",
    "run_with_checkpoints",
    "LBMState",
    "LBMBlowUp",
    "describe",
]
