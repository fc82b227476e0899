"""The constrained optimiser behind :mod:`jaxprint.design` (private; the public names are re-exported there).

Augmented Lagrangian (PHR form) for inequality constraints c(x) <= 0 around a spectral projected gradient
method on the unit box, all in one ``lax.while_loop`` with a single evaluation site; the method and its
sources are described in :mod:`jaxprint.design` and ``docs/design.md``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Literal, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._numerics import check_value, is_concrete, warn_if_float32

_OWNER = "jaxprint.design"

STATUS_CONVERGED = 0  #: KKT tolerances met
STATUS_MAX_ITERATIONS = 1  #: ``max_outer`` augmented-Lagrangian iterations or ``max_evaluations`` used up
STATUS_NONFINITE_START = 2  #: f or c is not finite at the initial design
STATUS_STALLED = 3  #: the line search could not decrease L_ρ although the KKT tolerances are not met
STATUS_MESSAGES = {
    STATUS_CONVERGED: "converged (projected gradient and constraint violation below their tolerances)",
    STATUS_MAX_ITERATIONS: "stopped at the iteration or evaluation limit before meeting the tolerances",
    STATUS_NONFINITE_START: "the objective or a constraint is not finite at the initial design",
    STATUS_STALLED: "the line search stalled before meeting the tolerances (noisy or non-smooth problem?)",
}

#: SPG constants (Birgin, Martínez & Raydan 2000): Armijo fraction γ, nonmonotone memory M, BB step bounds.
ARMIJO = 1e-4
MEMORY = 10
STEP_MIN, STEP_MAX = 1e-10, 1e10
#: Backtracking: quadratic-interpolation step kept in [0.1, 0.5] of the previous one; give up below this.
BACKTRACK_LOW, BACKTRACK_HIGH, SMALLEST_STEP = 0.1, 0.5, 1e-14


def as_float(x) -> jax.Array:
    return jnp.asarray(x, dtype=jnp.result_type(float))


# ================================================================================================ variables


class DesignVariable(eqx.Module):
    """One design variable with its bounds.

    Fields:
        name: the key of the variable in the design dict ``x`` (static).
        lower, upper: bounds, lower < upper, in the variable's SI unit (array leaves: new bounds do not
            recompile).
        log: True (default): scaled logarithmically between the bounds (both must be > 0), so the optimiser
            works on relative changes; False: linearly.
    """

    name: str = eqx.field(static=True)
    lower: jax.Array
    upper: jax.Array
    log: bool = eqx.field(static=True, default=True)

    def __init__(self, name: str, lower, upper, log: bool = True):
        if not isinstance(name, str) or not name:
            raise ValueError(f"{_OWNER}.DesignVariable: 'name' must be a non-empty string, got {name!r}")
        owner = f"{_OWNER}.DesignVariable {name!r}"
        if log:
            check_value(owner, "lower", lower, low=0.0, low_open=True)
        else:
            check_value(owner, "lower", lower)
        check_value(owner, "upper", upper)
        if is_concrete(lower, upper) and not float(np.asarray(upper)) > float(np.asarray(lower)):
            raise ValueError(
                f"{owner}: parameter 'upper' = {float(np.asarray(upper))!r} must exceed 'lower' = "
                f"{float(np.asarray(lower))!r}"
            )
        self.name = name
        self.lower = as_float(lower)
        self.upper = as_float(upper)
        self.log = bool(log)

    def from_unit(self, u) -> jax.Array:
        """The physical value at u ∈ [0, 1] (exactly ``lower``/``upper`` at u = 0/1, with the interior slope)."""
        if self.log:
            lo, hi = jnp.log(self.lower), jnp.log(self.upper)
            value = jnp.exp(lo + u * (hi - lo))
        else:
            value = self.lower + u * (self.upper - self.lower)
        # the bounds themselves at the ends (exp(log(b)) and lo + (hi − lo) may differ from b in the last bit);
        # stop_gradient keeps d value/du of the interpolation, so the projected gradient at a bound is right
        exact = jnp.where(u >= 1.0, self.upper, jnp.where(u <= 0.0, self.lower, value))
        return value + jax.lax.stop_gradient(exact - value)

    def to_unit(self, value) -> jax.Array:
        """u ∈ [0, 1] of a physical value (clipped to the bounds)."""
        value = as_float(value)
        if self.log:
            lo, hi = jnp.log(self.lower), jnp.log(self.upper)
            u = (jnp.log(value) - lo) / (hi - lo)
        else:
            u = (value - self.lower) / (self.upper - self.lower)
        return jnp.clip(u, 0.0, 1.0)


class DesignOptions(NamedTuple):
    """Static settings of :func:`minimize` (hashable; a change recompiles).

    Fields:
        tolerance: projected-gradient tolerance on ‖P(u − ∇_u L) − u‖∞ in unit-box coordinates [-]; with an
            objective of order one (a logarithm of the quantity) 1e-6 fixes the optimum to ~1e-6 of the box.
        constraint_tolerance: tolerance on the violation ‖max(c, −λ/ρ)‖∞ [units of c; the studies use relative
            (logarithmic) constraints, so 1e-6 means a stress 1e-6 above its limit].
        max_outer: augmented-Lagrangian (multiplier) iterations.
        max_inner: projected-gradient steps per multiplier update.
        max_evaluations: evaluations of (f, c, Jacobian) in all.
        initial_penalty: ρ0; penalty_growth: factor applied to ρ when the violation does not halve.
        autodiff: "forward" (``jax.jacfwd``, cost ∝ number of variables) or "reverse" (``jax.jacrev``, cost ∝
            1 + number of constraints).
        optimizer: ``None`` for the spectral projected gradient method, or an ``optax`` gradient transformation
            whose updates are applied in the unit box and followed by the projection (fixed steps: pick a
            learning rate of ~1e-2 and expect many more evaluations).
    """

    tolerance: float = 1e-6
    constraint_tolerance: float = 1e-6
    max_outer: int = 30
    max_inner: int = 200
    max_evaluations: int = 3000
    initial_penalty: float = 10.0
    penalty_growth: float = 10.0
    autodiff: Literal["forward", "reverse"] = "forward"
    optimizer: object = None


# ================================================================================================ results


class DesignHistory(eqx.Module):
    """One row per augmented-Lagrangian iteration (row 0: the initial design); rows past ``count`` are NaN.

    Fields:
        unit_design: u at the end of the iteration, shape (rows, d).
        objective: f, shape (rows,).
        violation: ‖max(c, 0)‖∞, shape (rows,).
        projected_gradient: ‖P(u − ∇L) − u‖∞, shape (rows,).
        multipliers: λ after the update, shape (rows, m).
        penalty: ρ after the update, shape (rows,).
        evaluations: evaluations used so far, shape (rows,).
        count: the number of valid rows.
    """

    unit_design: jax.Array
    objective: jax.Array
    violation: jax.Array
    projected_gradient: jax.Array
    multipliers: jax.Array
    penalty: jax.Array
    evaluations: jax.Array
    count: jax.Array


class DesignResult(eqx.Module):
    """The outcome of a design study.

    Fields:
        design: the optimum, ``{name: value}`` in SI units.
        objective: f at the optimum.
        constraints: c at the optimum, shape (m,) (<= 0 feasible).
        multipliers: Lagrange multipliers λ >= 0, shape (m,) (λ_i > 0: constraint i is active; λ_i is the
            rate at which the optimal objective improves per unit relaxation of c_i).
        unit_design: the optimum in unit-box coordinates u ∈ [0, 1]^d.
        at_bound: per variable, −1 at its lower bound, +1 at its upper bound, 0 inside.
        projected_gradient: final ‖P(u − ∇_u ℓ) − u‖∞ of the Lagrangian ℓ = f + λ·c (the KKT stationarity
            residual in unit-box coordinates).
        violation: final ‖max(c, 0)‖∞.
        converged: status == STATUS_CONVERGED.
        status: one of the STATUS_* codes (``message`` explains it).
        iterations: augmented-Lagrangian iterations used.
        evaluations: evaluations of (f, c, Jacobian) used.
        history: a :class:`DesignHistory`.
        quantities: named physical quantities at the optimum (the studies' flow rate, stresses, survival ...).
        names: the variable names (static); constraint_names: the constraint names (static).
    """

    design: dict
    objective: jax.Array
    constraints: jax.Array
    multipliers: jax.Array
    unit_design: jax.Array
    at_bound: jax.Array
    projected_gradient: jax.Array
    violation: jax.Array
    converged: jax.Array
    status: jax.Array
    iterations: jax.Array
    evaluations: jax.Array
    history: DesignHistory
    quantities: dict
    names: tuple = eqx.field(static=True)
    constraint_names: tuple = eqx.field(static=True)

    @property
    def message(self) -> str:
        """The status in words (concrete results only)."""
        return STATUS_MESSAGES.get(int(np.asarray(self.status)), "unknown status")

    def summary(self) -> str:
        """A readable table of the optimum, the constraints and the convergence (concrete results only)."""
        lines = [f"design study: {self.message}"]
        lines.append(
            f"  {int(self.iterations)} multiplier updates, {int(self.evaluations)} evaluations, projected "
            f"gradient {float(self.projected_gradient):.2e}, violation {float(self.violation):.2e}"
        )
        bounds = {-1: " (at lower bound)", 1: " (at upper bound)", 0: ""}
        for i, name in enumerate(self.names):
            lines.append(
                f"  {name:<16} = {float(self.design[name]):.6g}{bounds[int(np.asarray(self.at_bound)[i])]}"
            )
        lines.append(f"  objective        = {float(self.objective):.8g}")
        for i, name in enumerate(self.constraint_names):
            c, lam = float(self.constraints[i]), float(self.multipliers[i])
            state = "active" if lam > 0 else "inactive"
            lines.append(f"  {name:<16}: c = {c:+.3e} (<= 0), multiplier {lam:.4g} ({state})")
        for name, value in self.quantities.items():
            lines.append(f"  {name:<28} {float(value):.6g}")
        return "\n".join(lines)

    def as_dict(self) -> dict:
        """JSON-ready values (SI units; concrete results only)."""

        def number(v):
            v = float(v)
            return v if np.isfinite(v) else None

        count = int(self.history.count)
        h = self.history
        return {
            "design": {k: number(v) for k, v in self.design.items()},
            "objective": number(self.objective),
            "constraints": {n: number(self.constraints[i]) for i, n in enumerate(self.constraint_names)},
            "multipliers": {n: number(self.multipliers[i]) for i, n in enumerate(self.constraint_names)},
            "at_bound": {n: int(np.asarray(self.at_bound)[i]) for i, n in enumerate(self.names)},
            "quantities": {k: number(v) for k, v in self.quantities.items()},
            "converged": bool(self.converged),
            "status": int(self.status),
            "message": self.message,
            "iterations": int(self.iterations),
            "evaluations": int(self.evaluations),
            "projected_gradient": number(self.projected_gradient),
            "violation": number(self.violation),
            "history": {
                "objective": [number(v) for v in np.asarray(h.objective)[:count]],
                "violation": [number(v) for v in np.asarray(h.violation)[:count]],
                "projected_gradient": [number(v) for v in np.asarray(h.projected_gradient)[:count]],
                "penalty": [number(v) for v in np.asarray(h.penalty)[:count]],
                "evaluations": [int(v) for v in np.asarray(h.evaluations)[:count]],
            },
        }


# ================================================================================================ the solver


def _check_options(options: DesignOptions) -> None:
    if not isinstance(options, DesignOptions):
        raise ValueError(
            f"{_OWNER}.minimize: 'options' must be a DesignOptions, got {type(options).__name__}"
        )
    for name in ("tolerance", "constraint_tolerance", "initial_penalty"):
        check_value(f"{_OWNER}.DesignOptions", name, getattr(options, name), low=0.0, low_open=True)
    check_value(f"{_OWNER}.DesignOptions", "penalty_growth", options.penalty_growth, low=1.0, low_open=True)
    for name in ("max_outer", "max_inner", "max_evaluations"):
        value = getattr(options, name)
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
            raise ValueError(
                f"{_OWNER}.DesignOptions: parameter '{name}' = {value!r} must be an integer >= 1"
            )
    if options.autodiff not in ("forward", "reverse"):
        raise ValueError(
            f"{_OWNER}.DesignOptions: unknown autodiff {options.autodiff!r}; valid: 'forward', 'reverse'"
        )
    if options.optimizer is not None and not (
        hasattr(options.optimizer, "init") and hasattr(options.optimizer, "update")
    ):
        raise ValueError(
            f"{_OWNER}.DesignOptions: 'optimizer' must be None or an optax GradientTransformation, got "
            f"{type(options.optimizer).__name__}"
        )


def _variables_tuple(variables) -> tuple[DesignVariable, ...]:
    variables = tuple(variables)
    if not variables or not all(isinstance(v, DesignVariable) for v in variables):
        raise ValueError(f"{_OWNER}.minimize: 'variables' must be a non-empty sequence of DesignVariable")
    names = [v.name for v in variables]
    if len(set(names)) != len(names):
        raise ValueError(f"{_OWNER}.minimize: variable names must be unique, got {names}")
    return variables


def _floats_to_arrays(tree):
    """Python floats in ``args`` become arrays (jit leaves: a new value does not recompile); ints, bools and
    strings stay static."""
    return jax.tree_util.tree_map(
        lambda leaf: as_float(leaf) if isinstance(leaf, float) else leaf, tree, is_leaf=lambda x: x is None
    )


def _design(variables, u) -> dict:
    return {v.name: v.from_unit(u[i]) for i, v in enumerate(variables)}


def _unit_start(variables, initial) -> jax.Array:
    if initial is None:
        return jnp.full((len(variables),), 0.5, dtype=jnp.result_type(float))
    unknown = set(initial) - {v.name for v in variables}
    if unknown:
        raise ValueError(f"{_OWNER}.minimize: 'initial' names unknown variables {sorted(unknown)}")
    values = []
    for v in variables:
        if v.name in initial:
            check_value(f"{_OWNER}.minimize", f"initial[{v.name!r}]", initial[v.name])
            values.append(v.to_unit(initial[v.name]))
        else:
            values.append(as_float(0.5))
    return jnp.stack(values)


def _call(fun, variables, u, args):
    """(objective, constraints (m,), quantities dict) of ``fun`` at u ∈ [0, 1]^d."""
    out = fun(_design(variables, u), args)
    objective, constraints = out[0], out[1]
    quantities = dict(out[2]) if len(out) > 2 else {}
    return as_float(objective).reshape(()), jnp.reshape(as_float(constraints), (-1,)), quantities


def _evaluator(fun, variables, args, autodiff):
    """u -> (values [f, c...], Jacobian (1 + m, d), quantities) with one trace of ``fun``."""

    def values(u):
        objective, constraints, quantities = _call(fun, variables, u, args)
        vec = jnp.concatenate([objective[None], constraints])
        return vec, (vec, quantities)

    jacobian = jax.jacfwd if autodiff == "forward" else jax.jacrev

    def evaluate(u):
        jac, (vec, quantities) = jacobian(values, has_aux=True)(u)
        return vec, jac, quantities

    return evaluate


def _lagrangian(f, gf, c, jc, lam, rho):
    """L_ρ and ∇_u L_ρ (PHR augmented Lagrangian for c <= 0)."""
    shifted = jnp.maximum(0.0, lam + rho * c)
    value = f + jnp.sum(shifted**2 - lam**2) / (2.0 * rho)
    grad = gf + shifted @ jc
    return value, grad


def _projected_gradient(u, g):
    return jnp.max(jnp.abs(jnp.clip(u - g, 0.0, 1.0) - u))


def _violation(c, lam, rho):
    """‖max(c, −λ/ρ)‖∞: feasibility and complementarity in one number (0 for m = 0)."""
    return jnp.max(jnp.concatenate([jnp.abs(jnp.maximum(c, -lam / rho)), jnp.zeros((1,), c.dtype)]))


def _infeasibility(c):
    return jnp.max(jnp.concatenate([jnp.maximum(c, 0.0), jnp.zeros((1,), c.dtype)]))


class _State(NamedTuple):
    u: jax.Array  # accepted point
    values: jax.Array  # [f, c] there
    jac: jax.Array
    lagrangian: jax.Array
    grad: jax.Array
    trial: jax.Array  # the point evaluated next
    direction: jax.Array
    step: jax.Array  # line-search step along direction
    spectral: jax.Array  # Barzilai–Borwein step α
    memory: jax.Array  # last MEMORY values of L (nonmonotone reference)
    lam: jax.Array
    rho: jax.Array
    previous_violation: jax.Array
    inner: jax.Array  # accepted steps since the last multiplier update
    outer: jax.Array
    evaluations: jax.Array
    done: jax.Array
    status: jax.Array
    started: jax.Array
    opt_state: object
    history: DesignHistory
    quantities: dict  # fun's third output at the accepted point


@eqx.filter_jit
def _minimize_compiled(fun, variables, args, u0, options: DesignOptions, m: int, quantities0: dict):
    d = u0.shape[0]
    dtype = u0.dtype
    evaluate = _evaluator(fun, variables, args, options.autodiff)
    optimizer = options.optimizer
    rows = options.max_outer + 1
    nan = jnp.asarray(jnp.nan, dtype)

    def record(history, row, u, values, grad, lam, rho, evaluations):
        return DesignHistory(
            unit_design=history.unit_design.at[row].set(u),
            objective=history.objective.at[row].set(values[0]),
            violation=history.violation.at[row].set(_infeasibility(values[1:])),
            projected_gradient=history.projected_gradient.at[row].set(_projected_gradient(u, grad)),
            multipliers=history.multipliers.at[row].set(lam),
            penalty=history.penalty.at[row].set(rho),
            evaluations=history.evaluations.at[row].set(evaluations),
            count=jnp.asarray(row + 1, jnp.int32),
        )

    def new_direction(u, grad, spectral):
        return jnp.clip(u - spectral * grad, 0.0, 1.0) - u

    history0 = DesignHistory(
        unit_design=jnp.full((rows, d), nan),
        objective=jnp.full((rows,), nan),
        violation=jnp.full((rows,), nan),
        projected_gradient=jnp.full((rows,), nan),
        multipliers=jnp.full((rows, m), nan),
        penalty=jnp.full((rows,), nan),
        evaluations=jnp.zeros((rows,), jnp.int32),
        count=jnp.asarray(0, jnp.int32),
    )
    zero = jnp.asarray(0.0, dtype)
    state0 = _State(
        u=u0,
        values=jnp.zeros((1 + m,), dtype),
        jac=jnp.zeros((1 + m, d), dtype),
        lagrangian=zero,
        grad=jnp.zeros((d,), dtype),
        trial=u0,
        direction=jnp.zeros((d,), dtype),
        step=jnp.asarray(1.0, dtype),
        spectral=jnp.asarray(1.0, dtype),
        memory=jnp.full((MEMORY,), -jnp.inf, dtype),
        lam=jnp.zeros((m,), dtype),
        rho=jnp.asarray(options.initial_penalty, dtype),
        previous_violation=jnp.asarray(jnp.inf, dtype),
        inner=jnp.asarray(0, jnp.int32),
        outer=jnp.asarray(0, jnp.int32),
        evaluations=jnp.asarray(0, jnp.int32),
        done=jnp.asarray(False),
        status=jnp.asarray(STATUS_MAX_ITERATIONS, jnp.int32),
        started=jnp.asarray(False),
        opt_state=None if optimizer is None else optimizer.init(u0),
        history=history0,
        quantities=quantities0,
    )

    def body(s: _State) -> _State:
        values, jac, quantities = evaluate(s.trial)
        evaluations = s.evaluations + 1
        finite = jnp.all(jnp.isfinite(values)) & jnp.all(jnp.isfinite(jac))
        f, c = values[0], values[1:]
        value, grad = _lagrangian(f, jac[0], c, jac[1:], s.lam, s.rho)
        if optimizer is None:  # nonmonotone Armijo test along the projected direction
            slope = s.grad @ s.direction
            reference = jnp.max(s.memory)
            armijo = value <= reference + ARMIJO * s.step * slope
        else:  # fixed steps: every finite trial is accepted
            slope = zero
            armijo = jnp.asarray(True)
        accept = finite & (armijo | ~s.started)
        start_failed = ~s.started & ~finite

        # ---- accepted: move, new spectral step, check the inner and outer stopping tests
        u = jnp.where(accept, s.trial, s.u)
        values_k = jnp.where(accept, values, s.values)
        jac_k = jnp.where(accept, jac, s.jac)
        lag_k = jnp.where(accept, value, s.lagrangian)
        grad_k = jnp.where(accept, grad, s.grad)
        quantities_k = jax.tree_util.tree_map(
            lambda new, old: jnp.where(accept, new, old), quantities, s.quantities
        )
        step_s, step_y = s.trial - s.u, grad - s.grad
        curvature = step_s @ step_y
        bb = jnp.where(
            curvature > 0,
            jnp.clip((step_s @ step_s) / jnp.where(curvature > 0, curvature, 1.0), STEP_MIN, STEP_MAX),
            STEP_MAX,
        )
        first_step = jnp.clip(1.0 / jnp.maximum(_projected_gradient(u, grad_k), 1e-300), STEP_MIN, STEP_MAX)
        spectral = jnp.where(accept, jnp.where(s.started, bb, first_step), s.spectral)
        memory = jnp.where(accept, jnp.roll(s.memory, 1).at[0].set(value), s.memory)
        inner = s.inner + jnp.where(accept & s.started, 1, 0)
        pg = _projected_gradient(u, grad_k)

        # ---- rejected: backtrack (safeguarded quadratic interpolation)
        denominator = value - s.lagrangian - s.step * slope
        quadratic = -0.5 * s.step**2 * slope / jnp.where(denominator > 0, denominator, 1.0)
        shrunk = jnp.where(
            finite & (denominator > 0),
            jnp.clip(quadratic, BACKTRACK_LOW * s.step, BACKTRACK_HIGH * s.step),
            BACKTRACK_HIGH * s.step,
        )
        stalled = ~accept & (shrunk < SMALLEST_STEP)

        inner_done = accept & ((pg <= options.tolerance) | (inner >= options.max_inner))
        inner_done = inner_done | stalled
        # ---- multiplier update at the end of an inner solve
        c_k = values_k[1:]
        violation = _violation(c_k, s.lam, s.rho)
        kkt = (pg <= options.tolerance) & (violation <= options.constraint_tolerance)
        lam_new = jnp.where(inner_done, jnp.maximum(0.0, s.lam + s.rho * c_k), s.lam)
        grow = inner_done & (violation > 0.5 * s.previous_violation) & ~kkt
        rho_new = jnp.where(grow, s.rho * options.penalty_growth, s.rho)
        outer = s.outer + jnp.where(inner_done, 1, 0)
        lag_new, grad_new = _lagrangian(values_k[0], jac_k[0], c_k, jac_k[1:], lam_new, rho_new)
        lag_k = jnp.where(inner_done, lag_new, lag_k)
        grad_k = jnp.where(inner_done, grad_new, grad_k)
        memory = jnp.where(inner_done, jnp.full_like(memory, -jnp.inf).at[0].set(lag_new), memory)
        inner = jnp.where(inner_done, 0, inner)
        previous_violation = jnp.where(inner_done, violation, s.previous_violation)

        history = s.history
        first_row = accept & ~s.started
        history = jax.tree_util.tree_map(
            lambda new, old: jnp.where(first_row, new, old),
            record(history, 0, u, values_k, grad_k, s.lam, s.rho, evaluations),
            history,
        )
        history = jax.tree_util.tree_map(
            lambda new, old: jnp.where(inner_done, new, old),
            record(history, outer, u, values_k, grad_k, lam_new, rho_new, evaluations),
            history,
        )

        converged = inner_done & kkt
        failed_stall = stalled & ~kkt
        out_of_budget = (outer >= options.max_outer) | (evaluations >= options.max_evaluations)
        done = start_failed | converged | out_of_budget | (failed_stall & (outer >= options.max_outer))
        status = jnp.where(
            start_failed,
            STATUS_NONFINITE_START,
            jnp.where(converged, STATUS_CONVERGED, jnp.where(stalled, STATUS_STALLED, STATUS_MAX_ITERATIONS)),
        )

        # ---- the next trial point
        if optimizer is None:
            direction_new = new_direction(u, grad_k, spectral)
            direction = jnp.where(accept | inner_done, direction_new, s.direction)
            step = jnp.where(accept | inner_done, 1.0, shrunk)
            trial = u + step * direction
            opt_state = s.opt_state
        else:
            updates, opt_state_new = optimizer.update(grad_k, s.opt_state, u)
            opt_state = jax.tree_util.tree_map(
                lambda new, old: jnp.where(accept, new, old), opt_state_new, s.opt_state
            )
            direction = jnp.clip(u + updates, 0.0, 1.0) - u
            step = jnp.asarray(1.0, dtype)
            trial = u + direction
            # a rejected (non-finite) trial: retreat halfway towards the accepted point
            trial = jnp.where(accept, trial, 0.5 * (s.trial + s.u))
        return _State(
            u=u,
            values=values_k,
            jac=jac_k,
            lagrangian=lag_k,
            grad=grad_k,
            trial=trial,
            direction=direction,
            step=step,
            spectral=spectral,
            memory=memory,
            lam=lam_new,
            rho=rho_new,
            previous_violation=previous_violation,
            inner=inner,
            outer=outer,
            evaluations=evaluations,
            done=done,
            status=status.astype(jnp.int32),
            started=s.started | accept,
            opt_state=opt_state,
            history=history,
            quantities=quantities_k,
        )

    final = jax.lax.while_loop(lambda s: ~s.done, body, state0)
    return final


def minimize(
    fun: Callable,
    variables: Sequence[DesignVariable],
    args=None,
    *,
    initial: Mapping | None = None,
    constraint_names: Sequence[str] | None = None,
    options: DesignOptions = DesignOptions(),  # noqa: B008 - an immutable NamedTuple
) -> DesignResult:
    """Minimise f(x) subject to c(x) <= 0 and the bounds of ``variables`` (augmented Lagrangian + SPG).

    Args:
        fun: ``fun(x, args) -> (objective, constraints)`` or ``(objective, constraints, quantities)``: ``x`` is
            ``{name: value}`` (SI, scalar arrays), the objective a scalar, ``constraints`` an array of shape (m,)
            (m may be 0: ``jnp.zeros(0)``), feasible where <= 0, and ``quantities`` an optional dict of named
            scalars to report at the optimum (computed in the same pass, not differentiated). It must be
            differentiable in ``x``; it is traced once, so keep it a module-level function and pass numbers
            through ``args`` (then repeated calls reuse the compiled program). Scale the objective and the
            constraints to order one: e.g. ``-log(flow_rate)`` and ``log(stress/limit)``.
        variables: the :class:`DesignVariable` s (names, bounds, log/linear scaling).
        args: a PyTree of data for ``fun`` (inks, fixed parameters, limits). Arrays and Python floats are
            traced (a new value reuses the compiled program); other leaves (ints, strings) are static.
        initial: starting values ``{name: value}`` (default: the middle of each range, geometric for log).
        constraint_names: names of the m constraints (for the summary); default ``c0, c1, ...``.
        options: :class:`DesignOptions`.

    Returns a :class:`DesignResult`; it does not raise when the solver fails (read ``status``/``converged``).
    """
    warn_if_float32(f"{_OWNER}.minimize")
    if not callable(fun):
        raise ValueError(f"{_OWNER}.minimize: 'fun' must be callable, got {type(fun).__name__}")
    variables = _variables_tuple(variables)
    _check_options(options)
    args = _floats_to_arrays(args)
    u0 = _unit_start(variables, initial)
    # the number of constraints (static): one abstract evaluation, no compilation
    raw = jax.eval_shape(lambda u, a: fun(_design(variables, u), a), u0, args)
    if not (isinstance(raw, tuple) and len(raw) in (2, 3)):
        raise ValueError(f"{_OWNER}.minimize: 'fun' must return (objective, constraints[, quantities])")
    if int(np.prod(raw[0].shape)) != 1:
        raise ValueError(f"{_OWNER}.minimize: the objective must be a scalar, got shape {raw[0].shape}")
    shapes = jax.eval_shape(lambda u, a: _call(fun, variables, u, a), u0, args)
    m = int(shapes[1].shape[0])
    quantities0 = jax.tree_util.tree_map(lambda s: jnp.full(s.shape, jnp.nan, s.dtype), shapes[2])
    names = tuple(constraint_names) if constraint_names is not None else tuple(f"c{i}" for i in range(m))
    if len(names) != m:
        raise ValueError(f"{_OWNER}.minimize: {len(names)} constraint names for {m} constraints")
    final = _minimize_compiled(fun, variables, args, u0, options, m, quantities0)
    design = _design(variables, final.u)
    lower = final.u <= 0.0
    upper = final.u >= 1.0
    return DesignResult(
        design=design,
        objective=final.values[0],
        constraints=final.values[1:],
        multipliers=final.lam,
        unit_design=final.u,
        at_bound=jnp.where(lower, -1, jnp.where(upper, 1, 0)).astype(jnp.int32),
        projected_gradient=_projected_gradient(final.u, final.jac[0] + final.lam @ final.jac[1:]),
        violation=_infeasibility(final.values[1:]),
        converged=final.status == STATUS_CONVERGED,
        status=final.status,
        iterations=final.outer,
        evaluations=final.evaluations,
        history=final.history,
        quantities=final.quantities,
        names=tuple(v.name for v in variables),
        constraint_names=names,
    )


# ================================================================================================ grid search


class GridSearchResult(eqx.Module):
    """Brute-force evaluation of a design problem on a tensor grid in unit-box coordinates.

    Fields:
        unit_points: the grid points, shape (n, d); design: ``{name: values (n,)}``.
        objective: f, shape (n,); constraints: c, shape (n, m); quantities: ``fun``'s third output (if any),
            each of shape (n,).
        feasible: all c <= 0 (and finite), shape (n,).
        best: index of the feasible point with the smallest f (−1 if none).
        spacing: grid spacing per variable in u, shape (d,).
    """

    unit_points: jax.Array
    design: dict
    objective: jax.Array
    constraints: jax.Array
    quantities: dict
    feasible: jax.Array
    best: jax.Array
    spacing: jax.Array

    @property
    def best_design(self) -> dict:
        """``{name: value}`` at the best feasible point."""
        return {k: v[self.best] for k, v in self.design.items()}


@eqx.filter_jit
def _grid_compiled(fun, variables, args, points):
    return jax.vmap(lambda u: _call(fun, variables, u, args))(points)


def grid_search(
    fun: Callable,
    variables: Sequence[DesignVariable],
    args=None,
    *,
    points: int | Sequence[int] = 21,
    center: Mapping | None = None,
    width: float | Sequence[float] = 1.0,
) -> GridSearchResult:
    """Evaluate ``fun`` (as in :func:`minimize`) on a tensor grid and pick the best feasible point.

    The grid has ``points`` values per variable, evenly spaced in unit-box coordinates (log-spaced for log
    variables) over the whole box, or over ``[u_c − width/2, u_c + width/2] ∩ [0, 1]`` around ``center``
    (``{name: value}``), to zoom in on an optimum. The brute-force check of :func:`minimize`'s result.
    """
    variables = _variables_tuple(variables)
    args = _floats_to_arrays(args)
    d = len(variables)
    counts = (points,) * d if isinstance(points, int | np.integer) else tuple(points)
    widths = (width,) * d if isinstance(width, int | float) else tuple(width)
    if len(counts) != d or any(int(n) < 2 for n in counts):
        raise ValueError(
            f"{_OWNER}.grid_search: 'points' must be an integer >= 2 per variable, got {points!r}"
        )
    if len(widths) != d or any(not 0 < float(w) <= 1 for w in widths):
        raise ValueError(f"{_OWNER}.grid_search: 'width' must lie in (0, 1] per variable, got {width!r}")
    middle = np.asarray(_unit_start(variables, center)) if center is not None else np.full(d, 0.5)
    axes = []
    for i in range(d):
        lo = max(0.0, middle[i] - 0.5 * widths[i]) if center is not None else 0.0
        hi = min(1.0, middle[i] + 0.5 * widths[i]) if center is not None else 1.0
        axes.append(np.linspace(lo, hi, int(counts[i])))
    mesh = np.meshgrid(*axes, indexing="ij")
    unit = jnp.asarray(np.stack([g.ravel() for g in mesh], axis=-1), dtype=jnp.result_type(float))
    objective, constraints, quantities = _grid_compiled(fun, variables, args, unit)
    feasible = jnp.isfinite(objective) & jnp.all(jnp.isfinite(constraints) & (constraints <= 0.0), axis=-1)
    masked = jnp.where(feasible, objective, jnp.inf)
    best = jnp.where(jnp.any(feasible), jnp.argmin(masked), -1)
    spacing = jnp.asarray([a[1] - a[0] for a in axes], dtype=unit.dtype)
    return GridSearchResult(
        unit_points=unit,
        design=_design_batch(variables, unit),
        objective=objective,
        constraints=constraints,
        quantities=quantities,
        feasible=feasible,
        best=best,
        spacing=spacing,
    )


def _design_batch(variables, unit) -> dict:
    return {v.name: v.from_unit(unit[:, i]) for i, v in enumerate(variables)}
