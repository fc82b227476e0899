"""One result vocabulary for every solver of jaxprint (pipe, Roscoe, fits, AFM, lattice Boltzmann).

Every solution carries a ``result`` field, an item of :class:`RESULTS` (an :class:`equinox.Enumeration`, as in
optimistix and diffrax): ``RESULTS.successful`` or the reason it is not. It is an array leaf, so it survives
``jit`` and ``vmap`` (a sweep with one bad point returns the rest, each point with its own result), and
``solution.converged`` is ``solution.result == RESULTS.successful``.

Parameters are checked twice: concrete values raise ``ValueError`` before tracing (naming the parameter, its
value and the valid range); traced values cannot raise, so the solvers fold the same range checks into the
result as ``RESULTS.invalid_parameter`` (:func:`invalid_if`), and never return a plausible number marked
converged. With ``throw=True`` a non-successful result raises at run time through ``equinox.error_if``
(:func:`raise_if_failed`), inside ``jit`` too.

Example::

    solution = jax.jit(lambda a: pipe.solve(Cross(eta0=1.0, K=0.1, alpha=a), 1e-4, pressure_gradient=-1e6,
                                            throw=False))(1.5)
    solution.result == RESULTS.invalid_parameter   # alpha must lie in (0, 1]
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

__all__ = ["RESULTS", "invalid_if", "fail_if", "raise_if_failed", "is_successful", "message"]


class RESULTS(eqx.Enumeration):
    """Why a solve ended. ``successful`` is the only item that marks a usable value."""

    successful = ""
    invalid_parameter = (
        "A parameter is outside its valid range (traced value; a concrete one raises ValueError naming it)."
    )
    max_steps_reached = "The iteration limit was reached before the tolerance was met."
    nonfinite = "The computation produced a non-finite value (NaN or infinity)."
    stress_limit = (
        "The wall shear stress reaches the ink's stress limit: its flow curve saturates and no steady flow "
        "exists at this drive."
    )
    no_steady_state = "No steady state exists for these parameters (the cell stretches without bound)."
    outside_family = "The requested solution branch does not exist for these parameters."
    unstable = (
        "The lattice Boltzmann run became unstable (non-finite population, density <= 0 or |u| >= c_s)."
    )
    not_identifiable = "The data do not determine the parameters (singular or ill-conditioned Jacobian)."
    below_yield_stress = (
        "The wall shear stress does not exceed the ink's yield stress: the ink does not flow (a rigid plug "
        "fills the needle, Q = 0); raise the pressure gradient above 2*yield_stress/radius."
    )


def invalid_if(result, condition):
    """``result`` with ``RESULTS.invalid_parameter`` wherever the boolean array ``condition`` holds (an earlier
    failure is kept: the first reason wins)."""
    condition = jnp.asarray(condition, bool)
    return _where(condition & (result == RESULTS.successful), RESULTS.invalid_parameter, result)


def fail_if(result, condition, reason):
    """``result`` with ``reason`` (an item of RESULTS) wherever ``condition`` holds and nothing failed before."""
    condition = jnp.asarray(condition, bool)
    return _where(condition & (result == RESULTS.successful), reason, result)


def _where(condition, a, b):
    """``RESULTS.where`` for a boolean array of any shape (equinox's accepts scalars only); the items broadcast
    against ``condition``."""
    if jnp.shape(condition) == () and jnp.shape(a._value) == () and jnp.shape(b._value) == ():
        return RESULTS.where(condition, a, b)
    return jax.tree_util.tree_map(lambda x, y: jnp.where(condition, x, y), a, b)


def is_successful(result):
    """Boolean array: ``result == RESULTS.successful``."""
    return result == RESULTS.successful


def raise_if_failed(value, result, throw: bool):
    """``value``, with a run-time error (``equinox.error_if``, works under ``jit``; the message is the failing
    item's) if ``throw`` and any element of ``result`` is not successful. ``value`` must be used afterwards."""
    if not throw:
        return value
    return result.error_if(value, result != RESULTS.successful)


def message(result) -> str:
    """The message of a concrete (scalar) result, for humans; ``"successful"`` for success."""
    index = int(jnp.asarray(result._value).reshape(-1)[0]) if hasattr(result, "_value") else int(result)
    text = RESULTS._index_to_message[index]
    return text or "successful"
