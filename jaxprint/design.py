"""Gradient-based design studies: needle and ink choices that protect the cells.

A design study minimises an objective f(x) over design variables x in a box, subject to inequality constraints
c(x) <= 0, where f and c run through the differentiable pipeline (``pipe.solve`` → ``printing`` / ``roscoe``) and
their gradients come from JAX autodiff. Two ready-made studies:

* :func:`needle_design` — choose the needle radius A, length L and pressure drop Δp (any of them free within
  bounds, the others fixed) to maximise the throughput Q, subject to a maximum cell stress (Roscoe theory at the
  largest radial position a cell reaches, pub3 method i; :func:`jaxprint.roscoe.maximum_cell_stress`) and/or a
  minimum surviving fraction (thesis (3.21)–(3.28); :func:`jaxprint.printing.survival_gaussian`) and/or a
  maximum wall shear stress;
* :func:`ink_design` — choose ink parameters within bounds that minimise the deformation (Taylor D) or the
  von Mises stress of the most strained cell at a required flow rate, optionally keeping the viscosity at rest
  above a minimum (shape fidelity of the printed strand).

and the generic solver :func:`minimize` with its brute-force check :func:`grid_search` (implemented in the
private :mod:`jaxprint._design.solver`).

Method (``docs/design.md``):

* **Bounds** by projection. Each variable is mapped to u ∈ [0, 1] — logarithmically between its bounds
  (default) or linearly — and the iterates are projected onto the unit box, so a bound is reached exactly.
* **Constraints** by an augmented Lagrangian (Powell–Hestenes–Rockafellar form for inequalities, Nocedal &
  Wright, *Numerical Optimization*, 2nd ed., §17.4; Birgin & Martínez 2014):
  L_ρ(u, λ) = f + (1/2ρ) Σ_i [max(0, λ_i + ρ c_i)² − λ_i²], with the multiplier update
  λ_i ← max(0, λ_i + ρ c_i) after each inner solve and ρ ← 10ρ when the violation ‖max(c, −λ/ρ)‖∞ did not
  shrink by half.
* **Inner solver**: the nonmonotone spectral projected gradient method (SPG, Birgin, Martínez & Raydan 2000,
  SIAM J. Optim. 10, 1196: Barzilai–Borwein step, projected direction, nonmonotone Armijo line search with
  safeguarded quadratic backtracking), or any ``optax`` gradient transformation followed by the projection
  (``optimizer=optax.adam(...)``; fixed steps, no line search).
* **Stopping**: the projected gradient ‖P(u − ∇_u L) − u‖∞ <= ``tolerance`` and the violation
  ‖max(c, −λ/ρ)‖∞ <= ``constraint_tolerance`` (feasibility and complementarity), i.e. an approximate KKT point
  of the bound-constrained problem.

The whole optimisation is one ``lax.while_loop`` with a single evaluation of (f, c) and their Jacobian per
iteration (forward mode by default, ``jax.jacfwd``: design spaces are small; ``autodiff="reverse"`` uses
``jax.jacrev``, i.e. ``jax.grad`` of f and of each c_i). It is jittable and vmappable (e.g. over constraint
levels); the studies are module-level functions of PyTree arguments, so a second call with other numbers reuses
the compiled program. Everything is float64 (enable ``jax_enable_x64``); the solvers underneath need it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._design.solver import (
    STATUS_CONVERGED,
    STATUS_MAX_ITERATIONS,
    STATUS_MESSAGES,
    STATUS_NONFINITE_START,
    STATUS_STALLED,
    DesignHistory,
    DesignOptions,
    DesignResult,
    DesignVariable,
    GridSearchResult,
    as_float,
    grid_search,
    minimize,
)
from ._numerics import check_value
from ._pipe.yield_stress import is_yield_stress_ink
from .rheology import AbstractInk

__all__ = [
    "DesignVariable",
    "DesignOptions",
    "DesignHistory",
    "DesignResult",
    "GridSearchResult",
    "CellMechanics",
    "minimize",
    "grid_search",
    "needle_design",
    "needle_problem",
    "ink_design",
    "ink_problem",
    "STATUS_CONVERGED",
    "STATUS_MAX_ITERATIONS",
    "STATUS_NONFINITE_START",
    "STATUS_STALLED",
    "STATUS_MESSAGES",
]

_OWNER = "jaxprint.design"


# ================================================================================================ the cells


class CellMechanics(eqx.Module):
    """Mechanical parameters of the cells for the Roscoe constraints (pub3; ``roscoe.md``).

    Fields:
        shear_modulus: µ [Pa] (pub3: 1 kPa).
        cell_radius: R_c [m] (pub3: 8 µm).
        w: Mooney–Rivlin weight [-] (1 = neo-Hookean, thesis (2.21)).
        viscosity_ratio: φ = η_cell/η_ink [-] (pub3: 1).
    """

    shear_modulus: jax.Array
    cell_radius: jax.Array
    w: jax.Array
    viscosity_ratio: jax.Array

    def __init__(self, shear_modulus=1000.0, cell_radius=8e-6, w=1.0, viscosity_ratio=1.0):
        owner = f"{_OWNER}.CellMechanics"
        check_value(owner, "shear_modulus", shear_modulus, low=0.0, low_open=True, unit="Pa")
        check_value(owner, "cell_radius", cell_radius, low=0.0, low_open=True, unit="m")
        check_value(owner, "w", w, low=0.0, high=1.0)
        check_value(owner, "viscosity_ratio", viscosity_ratio, low=0.0)
        self.shear_modulus = as_float(shear_modulus)
        self.cell_radius = as_float(cell_radius)
        self.w = as_float(w)
        self.viscosity_ratio = as_float(viscosity_ratio)


def _peak_cell(solution, cell: CellMechanics):
    """Roscoe state of the most loaded cell: centre at A − R_c (pub3 method i, ``maximum_cell_stress``)."""
    from . import roscoe

    return roscoe.maximum_cell_stress(
        solution, cell.cell_radius, cell.shear_modulus, cell.w, cell.viscosity_ratio, throw=False
    )


# ================================================================================================ needle design


class _NeedleArgs(eqx.Module):
    ink: AbstractInk
    fixed: dict  # the fixed ones of radius / length / pressure_drop
    cell: CellMechanics | None
    max_cell_stress: jax.Array | None
    min_survival: jax.Array | None
    critical_stress: jax.Array | None
    spread: jax.Array | None
    max_wall_shear_stress: jax.Array | None


def _needle_solution(x, args: _NeedleArgs):
    from . import pipe

    values = {**args.fixed, **x}
    return pipe.solve(
        args.ink,
        values["radius"],
        pressure_drop=values["pressure_drop"],
        length=values["length"],
        throw=False,
    )


def _survival(solution, args):
    from . import printing

    if args.spread is None:
        return printing.survival_sharp(solution, args.critical_stress)
    return printing.survival_gaussian(solution, args.critical_stress, args.spread)


def _needle_problem(x, args: _NeedleArgs):
    """f = −ln Q; c = ln(σ_vM,max/σ*), s* − ω̃, ln(σ_w/σ_w*) for the constraints that are set; the quantities."""
    from . import printing

    values = {**args.fixed, **x}
    solution = _needle_solution(x, args)
    flowing = solution.flow_rate > 0  # False below the yield stress of a yield-stress ink (no flow)
    quantities = {
        "radius": values["radius"],
        "length": values["length"],
        "pressure_drop": values["pressure_drop"],
        "flow_rate": solution.flow_rate,
        "u_avg": solution.u_avg,
        "wall_shear_stress": solution.wall_shear_stress,
        "wall_shear_rate": solution.wall_shear_rate,
        "mean_residence_time": printing.mean_residence_time(solution, values["length"]),
        "plug_radius": solution.plug_radius,
        "flowing": flowing,
    }
    if args.cell is not None:
        peak = _peak_cell(solution, args.cell)
        quantities["max_cell_von_mises_stress"] = peak.von_mises_stress
        quantities["max_cell_taylor_deformation"] = peak.state.taylor_deformation
    if args.critical_stress is not None:
        quantities["survival"] = _survival(solution, args)
    constraints = []
    if args.max_cell_stress is not None:
        constraints.append(_log_ratio(quantities["max_cell_von_mises_stress"], args.max_cell_stress))
    if args.min_survival is not None:
        constraints.append(args.min_survival - quantities["survival"])
    if args.max_wall_shear_stress is not None:
        constraints.append(jnp.log(solution.wall_shear_stress / args.max_wall_shear_stress))
    c = jnp.stack(constraints) if constraints else jnp.zeros((0,), solution.flow_rate.dtype)
    # no flow (σ_w <= σ_y): an infinite objective, which the solver rejects as a trial (it backtracks towards
    # the last flowing design); the double where keeps the gradient of the flowing branch finite
    objective = jnp.where(flowing, -jnp.log(jnp.where(flowing, solution.flow_rate, 1.0)), jnp.inf)
    return objective, c, quantities


#: Constraint value c = ln(σ_vM/σ*) used for an unloaded cell (σ_vM = 0: a cell inside the plug of a
#: yield-stress ink), where the logarithm is −∞: any negative value says "satisfied"; −1 keeps the
#: augmented Lagrangian finite (the constraint is inactive there, so its value does not steer the solver).
UNLOADED_CONSTRAINT = -1.0


def _log_ratio(value, limit):
    """ln(value/limit) for value > 0, ``UNLOADED_CONSTRAINT`` for value = 0 (finite value and gradient)."""
    loaded = value > 0
    return jnp.where(loaded, jnp.log(jnp.where(loaded, value, limit) / limit), UNLOADED_CONSTRAINT)


def _check_flowing_box(ink, variables, fixed, initial):
    """For a yield-stress ink with concrete bounds: ValueError unless the box holds flowing designs
    (σ_w = Δp A/(2L) > σ_y) and the start is one of them (the objective −ln Q is infinite below σ_y)."""
    from ._numerics import is_concrete

    tau_y = ink.yield_stress()
    if not is_concrete(tau_y, *fixed.values(), *(v.lower for v in variables), *(v.upper for v in variables)):
        return
    tau_y = float(np.max(np.asarray(tau_y)))
    if tau_y <= 0:
        return
    by_name = {v.name: v for v in variables}

    def wall_stress(values):
        return float(values["pressure_drop"] * values["radius"] / (2.0 * values["length"]))

    best = {**fixed}
    for name, v in by_name.items():  # σ_w grows with A and Δp and falls with L
        best[name] = float(v.lower if name == "length" else v.upper)
    if wall_stress(best) <= tau_y:
        raise ValueError(
            f"{_OWNER}.needle_design: the {type(ink).__name__} ink does not flow anywhere in the design box: "
            f"the largest wall stress Δp·A/(2L) = {wall_stress(best):g} Pa does not exceed its yield stress "
            f"{tau_y:g} Pa; widen the bounds (larger radius or pressure drop, shorter needle)"
        )
    start = {**fixed}
    for name, v in by_name.items():
        if initial is not None and name in initial:
            start[name] = float(initial[name])
        else:
            start[name] = float(v.from_unit(0.5))
    if wall_stress(start) <= tau_y:
        raise ValueError(
            f"{_OWNER}.needle_design: at the start {start} the wall stress Δp·A/(2L) = {wall_stress(start):g} "
            f"Pa does not exceed the ink's yield stress {tau_y:g} Pa (no flow, −ln Q = inf); pass an 'initial' "
            f"design with σ_w > σ_y (e.g. {best}) or narrow the bounds"
        )


def _free_or_fixed(name: str, value, unit: str):
    """(DesignVariable or None, fixed value or None) from a number or a (lower, upper) pair."""
    if isinstance(value, tuple | list):
        if len(value) != 2:
            raise ValueError(
                f"{_OWNER}.needle_design: '{name}' must be a number or (lower, upper), got {value!r}"
            )
        check_value(f"{_OWNER}.needle_design", f"{name} lower", value[0], low=0.0, low_open=True, unit=unit)
        check_value(f"{_OWNER}.needle_design", f"{name} upper", value[1], low=0.0, low_open=True, unit=unit)
        return DesignVariable(name, value[0], value[1]), None
    check_value(f"{_OWNER}.needle_design", name, value, low=0.0, low_open=True, unit=unit)
    return None, as_float(value)


def _needle_setup(
    ink,
    radius,
    length,
    pressure_drop,
    max_cell_stress=None,
    min_survival=None,
    critical_stress=None,
    spread=None,
    max_wall_shear_stress=None,
    cell=None,
):
    """Checked (variables, args, constraint names) of a needle study."""
    owner = f"{_OWNER}.needle_design"
    if not isinstance(ink, AbstractInk):
        raise ValueError(f"{owner}: 'ink' must be a jaxprint.rheology model, got {type(ink).__name__}")
    variables, fixed = [], {}
    for name, value, unit in (
        ("radius", radius, "m"),
        ("length", length, "m"),
        ("pressure_drop", pressure_drop, "Pa"),
    ):
        variable, fixed_value = _free_or_fixed(name, value, unit)
        if variable is not None:
            variables.append(variable)
        else:
            fixed[name] = fixed_value
    if not variables:
        raise ValueError(
            f"{owner}: nothing to design; give at least one of radius, length, pressure_drop as a "
            "(lower, upper) pair"
        )
    names = []
    if max_cell_stress is not None:
        check_value(owner, "max_cell_stress", max_cell_stress, low=0.0, low_open=True, unit="Pa")
        cell = CellMechanics() if cell is None else cell
        names.append("max_cell_stress")
    if min_survival is not None:
        check_value(owner, "min_survival", min_survival, low=0.0, high=1.0, low_open=True, high_open=True)
        if critical_stress is None:
            raise ValueError(f"{owner}: 'min_survival' needs the cells' 'critical_stress' [Pa]")
        names.append("min_survival")
    if critical_stress is not None:
        check_value(owner, "critical_stress", critical_stress, low=0.0, low_open=True, unit="Pa")
    if spread is not None:
        check_value(owner, "spread", spread, low=0.0, low_open=True, unit="Pa")
        if critical_stress is None:
            raise ValueError(f"{owner}: 'spread' needs 'critical_stress'")
    if max_wall_shear_stress is not None:
        check_value(owner, "max_wall_shear_stress", max_wall_shear_stress, low=0.0, low_open=True, unit="Pa")
        names.append("max_wall_shear_stress")
    if cell is not None and not isinstance(cell, CellMechanics):
        raise ValueError(f"{owner}: 'cell' must be a CellMechanics, got {type(cell).__name__}")
    optional = (max_cell_stress, min_survival, critical_stress, spread, max_wall_shear_stress)
    args = _NeedleArgs(ink, fixed, cell, *(None if v is None else as_float(v) for v in optional))
    return tuple(variables), args, tuple(names)


def needle_design(
    ink: AbstractInk,
    *,
    radius,
    length,
    pressure_drop,
    max_cell_stress=None,
    min_survival=None,
    critical_stress=None,
    spread=None,
    max_wall_shear_stress=None,
    cell: CellMechanics | None = None,
    initial: Mapping | None = None,
    options: DesignOptions = DesignOptions(),  # noqa: B008 - an immutable NamedTuple
) -> DesignResult:
    """Needle radius, length and pressure that maximise the throughput Q while protecting the cells.

    Maximises Q (minimises −ln Q) of ``ink`` through a straight needle (``pipe.solve``, exact method) over the
    design variables, subject to the constraints that are given:

    * ``max_cell_stress`` σ* [Pa]: the von Mises stress of the most loaded cell — Roscoe theory with the local
      fluid stress at r = A − R_c (pub3 method i, :func:`jaxprint.roscoe.maximum_cell_stress`; ``cell`` gives
      µ, R_c, w, φ, default pub3's 1 kPa, 8 µm, neo-Hookean, φ = 1) — stays below σ*: c = ln(σ_vM/σ*) <= 0;
    * ``min_survival`` s* in (0, 1): the surviving fraction of uniformly distributed cells for a critical shear
      stress ``critical_stress`` [Pa] — with a Gaussian spread ``spread`` [Pa] (thesis (3.28)) or a sharp
      threshold without one (thesis (3.21)–(3.25)) — stays above s*: c = s* − ω̃ <= 0;
    * ``max_wall_shear_stress`` [Pa]: c = ln(σ_w/σ_w*) <= 0.

    ``radius`` A [m], ``length`` L [m] and ``pressure_drop`` Δp [Pa] are each either a number (fixed) or a
    ``(lower, upper)`` pair (free, log-scaled). Q depends on L and Δp only through the gradient Δp/L, so when
    both are free and a constraint is active the optimum is a line in (L, Δp); the solver returns one point of
    it (fix one of them for a unique answer). The result's ``quantities`` hold Q, ū, σ_w, γ̇_w, the mean
    residence time and, where set, the cell stress, Taylor deformation and survival at the optimum.
    """
    variables, args, names = _needle_setup(
        ink,
        radius,
        length,
        pressure_drop,
        max_cell_stress,
        min_survival,
        critical_stress,
        spread,
        max_wall_shear_stress,
        cell,
    )
    if is_yield_stress_ink(ink):
        _check_flowing_box(ink, variables, args.fixed, initial)
    return minimize(
        _needle_problem,
        variables,
        args,
        initial=initial,
        constraint_names=names,
        options=options,
    )


def needle_problem(ink: AbstractInk, **keywords) -> tuple[Callable, tuple[DesignVariable, ...], object]:
    """``(fun, variables, args)`` of the problem :func:`needle_design` solves (the same keywords, less
    ``initial`` and ``options``), for :func:`grid_search` or :func:`minimize` with other options."""
    variables, args, _ = _needle_setup(ink, **keywords)
    return _needle_problem, variables, args


# ================================================================================================ ink design

#: Ink parameters scaled linearly between their bounds (exponents in [0, 1] or around 1); the rest are log-scaled.
LINEAR_PARAMETERS = ("alpha", "n", "a1", "a2")
#: The cell quantity :func:`ink_design` minimises.
InkObjective = Literal["taylor_deformation", "von_mises_stress"]


class _InkArgs(eqx.Module):
    ink: AbstractInk
    radius: jax.Array
    flow_rate: jax.Array
    cell: CellMechanics
    min_rest_viscosity: jax.Array | None
    rest_shear_rate: jax.Array | None
    max_pressure_gradient: jax.Array | None
    objective: str = eqx.field(static=True)


def _ink_with(ink, x):
    names = sorted(x)
    return eqx.tree_at(lambda i: [getattr(i, n) for n in names], ink, [as_float(x[n]) for n in names])


def _ink_solution(x, args: _InkArgs):
    from . import pipe

    return pipe.solve(_ink_with(args.ink, x), args.radius, flow_rate=args.flow_rate, throw=False)


def _ink_problem(x, args: _InkArgs):
    """f = ln D (or ln σ_vM) of the cell at A − R_c at the required Q; c = ln(η*/η(γ̇_rest)), ln(|G|/|G*|)."""
    solution = _ink_solution(x, args)
    peak = _peak_cell(solution, args.cell)
    # ln 0 = −inf (the most loaded cell inside the plug of a yield-stress ink) is a non-finite trial that
    # the solver rejects: the design then stays at the last point where that cell is sheared
    if args.objective == "taylor_deformation":
        objective = jnp.log(peak.state.taylor_deformation)
    elif args.objective == "von_mises_stress":
        objective = jnp.log(peak.von_mises_stress)
    else:  # pragma: no cover - checked by ink_design
        raise ValueError(f"unknown objective {args.objective!r}")
    constraints = []
    if args.min_rest_viscosity is not None:
        rest = solution.ink.viscosity(args.rest_shear_rate)
        constraints.append(jnp.log(args.min_rest_viscosity / rest))
    if args.max_pressure_gradient is not None:
        constraints.append(jnp.log(-solution.pressure_gradient / args.max_pressure_gradient))
    c = jnp.stack(constraints) if constraints else jnp.zeros((0,), objective.dtype)
    return objective, c, _ink_quantities(solution, peak, args)


def _ink_quantities(solution, peak, args: _InkArgs) -> dict:
    out = {
        "pressure_gradient": solution.pressure_gradient,
        "wall_shear_stress": solution.wall_shear_stress,
        "wall_shear_rate": solution.wall_shear_rate,
        "max_cell_taylor_deformation": peak.state.taylor_deformation,
        "max_cell_von_mises_stress": peak.von_mises_stress,
        "plug_radius": solution.plug_radius,
    }
    if args.rest_shear_rate is not None:
        out["rest_viscosity"] = solution.ink.viscosity(args.rest_shear_rate)
    return out


def _ink_parameters(ink) -> list[str]:
    """The scalar array fields of an ink (its continuous parameters)."""
    return [
        f.name
        for f in dataclasses.fields(ink)
        if not f.metadata.get("static", False) and jnp.ndim(getattr(ink, f.name)) == 0
    ]


def _ink_setup(
    ink,
    bounds,
    radius,
    flow_rate,
    cell=None,
    objective="taylor_deformation",
    min_rest_viscosity=None,
    rest_shear_rate=1.0,
    max_pressure_gradient=None,
):
    """Checked (variables, args, constraint names) of an ink study."""
    owner = f"{_OWNER}.ink_design"
    if not isinstance(ink, AbstractInk):
        raise ValueError(f"{owner}: 'ink' must be a jaxprint.rheology model, got {type(ink).__name__}")
    if objective not in ("taylor_deformation", "von_mises_stress"):
        raise ValueError(
            f"{owner}: unknown objective {objective!r}; valid: 'taylor_deformation', 'von_mises_stress'"
        )
    fields = _ink_parameters(ink)
    if not bounds:
        raise ValueError(f"{owner}: 'bounds' is empty; name at least one of the ink's parameters {fields}")
    variables = []
    for name, pair in bounds.items():
        if name not in fields:
            raise ValueError(f"{owner}: {type(ink).__name__} has no parameter {name!r}; valid: {fields}")
        if not isinstance(pair, tuple | list) or len(pair) != 2:
            raise ValueError(f"{owner}: bounds[{name!r}] must be (lower, upper), got {pair!r}")
        variables.append(DesignVariable(name, pair[0], pair[1], log=name not in LINEAR_PARAMETERS))
    check_value(owner, "radius", radius, low=0.0, low_open=True, unit="m")
    check_value(owner, "flow_rate", flow_rate, low=0.0, low_open=True, unit="m^3/s")
    cell = CellMechanics() if cell is None else cell
    if not isinstance(cell, CellMechanics):
        raise ValueError(f"{owner}: 'cell' must be a CellMechanics, got {type(cell).__name__}")
    names = []
    if min_rest_viscosity is not None:
        check_value(owner, "min_rest_viscosity", min_rest_viscosity, low=0.0, low_open=True, unit="Pa s")
        check_value(owner, "rest_shear_rate", rest_shear_rate, low=0.0, low_open=True, unit="1/s")
        names.append("min_rest_viscosity")
    if max_pressure_gradient is not None:
        check_value(
            owner, "max_pressure_gradient", max_pressure_gradient, low=0.0, low_open=True, unit="Pa/m"
        )
        names.append("max_pressure_gradient")
    args = _InkArgs(
        ink,
        as_float(radius),
        as_float(flow_rate),
        cell,
        None if min_rest_viscosity is None else as_float(min_rest_viscosity),
        None if min_rest_viscosity is None else as_float(rest_shear_rate),
        None if max_pressure_gradient is None else as_float(max_pressure_gradient),
        objective,
    )
    return tuple(variables), args, tuple(names)


def ink_design(
    ink: AbstractInk,
    bounds: Mapping[str, tuple],
    *,
    radius,
    flow_rate,
    cell: CellMechanics | None = None,
    objective: InkObjective = "taylor_deformation",
    min_rest_viscosity=None,
    rest_shear_rate=1.0,
    max_pressure_gradient=None,
    initial: Mapping | None = None,
    options: DesignOptions = DesignOptions(),  # noqa: B008 - an immutable NamedTuple
) -> DesignResult:
    """Ink parameters (within bounds) that minimise the strain of the cells at a required flow rate.

    The needle (radius A [m]) must deliver ``flow_rate`` Q [m³/s] (``pipe.solve`` with flow-rate input,
    differentiated implicitly). The objective is the Taylor deformation D (default) or the von Mises stress of
    the most loaded cell, centred at A − R_c (Roscoe, pub3 method i; ``cell`` gives µ, R_c, w, φ), minimised as
    its logarithm. ``bounds`` maps parameters of ``ink`` (e.g. ``{"K": (1e-3, 1.0), "alpha": (0.3, 0.9)}`` for
    a :class:`~jaxprint.rheology.Cross` ink) to (lower, upper); the other parameters keep the values of
    ``ink``. ``alpha``, ``n``, ``a1`` and ``a2`` are scaled linearly, the others logarithmically.

    Optional constraints: ``min_rest_viscosity`` η* [Pa s]: the viscosity at ``rest_shear_rate`` [1/s] stays
    above it (a printed strand must not flow under its own weight): c = ln(η*/η(γ̇_rest)) <= 0;
    ``max_pressure_gradient`` [Pa/m] (a magnitude, the printer's limit): c = ln(|G|/|G*|) <= 0. Without any
    constraint a less viscous ink is always gentler, so the optimum lies on the bounds.
    """
    variables, args, names = _ink_setup(
        ink,
        bounds,
        radius,
        flow_rate,
        cell,
        objective,
        min_rest_viscosity,
        rest_shear_rate,
        max_pressure_gradient,
    )
    return minimize(
        _ink_problem,
        variables,
        args,
        initial=initial,
        constraint_names=names,
        options=options,
    )


def ink_problem(
    ink: AbstractInk, bounds: Mapping[str, tuple], **keywords
) -> tuple[Callable, tuple[DesignVariable, ...], object]:
    """``(fun, variables, args)`` of the problem :func:`ink_design` solves (the same keywords, less
    ``initial`` and ``options``), for :func:`grid_search`."""
    variables, args, _ = _ink_setup(ink, bounds, **keywords)
    return _ink_problem, variables, args
