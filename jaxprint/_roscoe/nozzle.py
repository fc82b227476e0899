"""Nozzle predictions of the Roscoe theory from a pipe solution (pub3 §III E, ``nozzle_exit.md`` §4).

Private part of :mod:`jaxprint.roscoe`: method (i), the cell stress and strain of an off-centre cell from the
local fluid shear stress, and method (ii), the centred cell at the nozzle exit from the elongational stress of
pub3 (16)–(17) and the balance (18).
"""

from __future__ import annotations

from typing import Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._numerics import check_value, is_concrete
from ..results import RESULTS, invalid_if
from .elongation import ElongationState, steady_elongation
from .steady import ShearState, steady_shear

__all__ = [
    "NozzleShearProfile",
    "NozzleExitEstimate",
    "nozzle_shear_profile",
    "maximum_cell_stress",
    "exit_elongation",
]

_OWNER = "jaxprint.roscoe"


def _as_float(x) -> jax.Array:
    return jnp.asarray(x, dtype=jnp.result_type(float))


class NozzleShearProfile(eqx.Module):
    """Roscoe prediction for cells at radial positions r in a needle (pub3 §III E 3, ``nozzle_exit.md`` §4.1).

    The local undisturbed flow at the cell centre is taken as simple shear with the local fluid stress
    σ_f(r) = −G r/2 (every generalised Newtonian ink), so Ca(r) = σ_f(r)/µ; η0 → η(γ̇(r)) and κ → γ̇(r).
    Inside the plug r <= r_p of a yield-stress ink (γ̇ = 0, η = ∞, σ_f = βr <= σ_y) the ink around the cell
    moves rigidly: the cell is not sheared and its state is the one at Ca = 0 (sphere, D = 0, no stress, no
    tank treading), not the Ca = σ_f/µ that η·γ̇ = ∞·0 would suggest.

    Fields:
        radial_position: r [m].
        fluid_stress: σ_f(r) [Pa].
        shear_rate: γ̇(r) [1/s].
        viscosity: η(γ̇(r)) [Pa s] (``inf`` in the plug of a yield-stress ink, as ``PipeSolution.viscosity``).
        in_plug: True at radii r <= r_p inside the plug of a yield-stress ink (also everywhere when the ink
            does not flow; only r = 0 for other inks, where Ca = 0 anyway).
        state: the dimensionless :class:`ShearState` at Ca(r).
        von_mises_stress: σ_vM [Pa], the cell stress.
        principal_stresses: deviatoric elastic principal stresses [Pa].
        viscous_shear_stress: interior viscous shear stress [Pa].
        tank_treading_frequency: ν = (ν/κ) γ̇(r) [rad/s].
        valid: True where the local-shear picture applies, R_c <= r <= A − R_c (thesis L2868–L2874; all True
            without a cell radius).
        result: :class:`jaxprint.results.RESULTS` item per position: the pipe solution's reason if it is not
            successful, else ``invalid_parameter`` for a traced µ <= 0 or R_c <= 0, else ``state.result``.

    ``converged`` is ``result == RESULTS.successful``.
    """

    radial_position: jax.Array
    fluid_stress: jax.Array
    shear_rate: jax.Array
    viscosity: jax.Array
    in_plug: jax.Array
    state: ShearState
    von_mises_stress: jax.Array
    principal_stresses: jax.Array
    viscous_shear_stress: jax.Array
    tank_treading_frequency: jax.Array
    valid: jax.Array
    result: RESULTS

    @property
    def converged(self) -> jax.Array:
        """Boolean array: ``result == RESULTS.successful``."""
        return self.result == RESULTS.successful


class NozzleExitEstimate(eqx.Module):
    """Centred-cell strain and stress from the exit elongation (pub3 method ii, eqs (16)–(18)).

    Fields:
        elongation_rate: |ε̇| ≈ (u_max − ū)/(2R) [1/s] (pub3 (16)).
        elongational_stress: σ̄_elong = η(√3 ε̇)·√3 ε̇ [Pa] (pub3 (17)).
        state: the :class:`ElongationState` for σ̄_elong/µ.
        von_mises_stress: σ_vM = µ·state.von_mises [Pa].
        result: :class:`jaxprint.results.RESULTS`: the pipe solution's reason if it is not successful, else
            ``invalid_parameter`` for a traced µ <= 0, else ``state.result``.

    ``converged`` is ``result == RESULTS.successful``.
    """

    elongation_rate: jax.Array
    elongational_stress: jax.Array
    state: ElongationState
    von_mises_stress: jax.Array
    result: RESULTS

    @property
    def converged(self) -> jax.Array:
        """Boolean array: ``result == RESULTS.successful``."""
        return self.result == RESULTS.successful


def _combined_result(solution, invalid, state_result):
    """The pipe solution's failure first, then ``invalid`` (traced checks here), then the state's result."""
    own = invalid_if(state_result, invalid)
    pipe_ok = solution.result == RESULTS.successful
    return jax.tree_util.tree_map(lambda p, s: jnp.where(pipe_ok, s, p), solution.result, own)


def _check_pipe(name, solution):
    from ..pipe import PipeSolution

    if not isinstance(solution, PipeSolution):
        raise ValueError(
            f"{_OWNER}.{name}: 'solution' must be a jaxprint.pipe.PipeSolution (from pipe.solve), "
            f"got {type(solution).__name__}"
        )


def nozzle_shear_profile(
    solution,
    r,
    shear_modulus,
    w=1.0,
    viscosity_ratio=1.0,
    *,
    cell_radius=None,
    **solver,
) -> NozzleShearProfile:
    """Cell deformation and stress at radial positions r [m] of a needle flow (pub3 method i).

    Ca(r) = σ_f(r)/µ with σ_f(r) = −G r/2 (pub3 L10415, ``roscoe.md`` §9); the local shear rate and viscosity
    come from the pipe solution (η0 → η(γ̇(r)), κ → γ̇(r)); ``viscosity_ratio`` φ = η1/η(γ̇(r)) (1: the cell is
    filled with the same ink). ``shear_modulus`` µ [Pa]; ``cell_radius`` R_c [m] only flags validity
    (R_c <= r <= A − R_c). ``solver`` keywords go to :func:`steady_shear` (default throw=True).

    Yield-stress inks: a cell centred in the plug r <= r_p is not sheared (Ca = 0, D = 0); outside it the
    local state at Ca = σ_f(r)/µ = η(γ̇(r)) γ̇(r)/µ, formed from the stress, so it is finite at the plug edge.
    """
    _check_pipe("nozzle_shear_profile", solution)
    owner = f"{_OWNER}.nozzle_shear_profile"
    check_value(owner, "shear_modulus", shear_modulus, low=0.0, low_open=True, unit="Pa")
    if cell_radius is not None:
        check_value(owner, "cell_radius", cell_radius, low=0.0, low_open=True, unit="m")
    r = _as_float(r)
    stress = solution.shear_stress(r)
    rate = solution.shear_rate(r)
    viscosity = solution.viscosity(r)
    mu = _as_float(shear_modulus)
    in_plug = r <= solution.plug_radius
    capillary = jnp.where(in_plug, 0.0, stress / mu)
    state = steady_shear(capillary, w, viscosity_ratio, **solver)
    invalid = ~(jnp.isfinite(mu) & (mu > 0))
    if cell_radius is None:
        valid = jnp.ones(jnp.shape(r), dtype=bool)
    else:
        rc = _as_float(cell_radius)
        valid = (r >= rc) & (r <= solution.radius - rc)
        invalid = invalid | ~(jnp.isfinite(rc) & (rc > 0))
    invalid = jnp.broadcast_to(invalid, jnp.shape(state.taylor_deformation))
    return NozzleShearProfile(
        radial_position=r,
        fluid_stress=stress,
        shear_rate=rate,
        viscosity=viscosity,
        in_plug=jnp.broadcast_to(in_plug, jnp.shape(state.taylor_deformation)),
        state=state,
        von_mises_stress=mu * state.von_mises,
        principal_stresses=mu[..., None] * state.principal_stresses,
        viscous_shear_stress=jnp.where(in_plug, 0.0, stress * state.viscous_shear_stress),
        tank_treading_frequency=rate * state.tank_treading,
        valid=valid,
        result=_combined_result(solution, invalid, state.result),
    )


def maximum_cell_stress(
    solution,
    cell_radius,
    shear_modulus,
    w=1.0,
    viscosity_ratio=1.0,
    *,
    max_offset=None,
    **solver,
) -> NozzleShearProfile:
    """Maximum cell stress during printing: the Roscoe state at the largest reachable offset (pub3 method i).

    The cell stress grows with σ_f(r), so the maximum in the nozzle is at the largest radial position the cell
    centre reaches, ``max_offset`` [m]: default the geometric limit A − R_c (pub3 used 4.5 R_c for A = 6.25 R_c,
    ``nozzle_exit.md`` §4.1); it must lie in (0, A]. Returns the :class:`NozzleShearProfile` at that radius.
    """
    _check_pipe("maximum_cell_stress", solution)
    owner = f"{_OWNER}.maximum_cell_stress"
    check_value(owner, "cell_radius", cell_radius, low=0.0, low_open=True, unit="m")
    radius = solution.radius
    if is_concrete(cell_radius, radius) and np.any(np.asarray(cell_radius) >= np.asarray(radius)):
        raise ValueError(
            f"{owner}: parameter 'cell_radius' = {float(np.max(cell_radius)):g} m must be below the needle radius "
            f"{float(np.min(radius)):g} m"
        )
    if max_offset is None:
        offset = radius - _as_float(cell_radius)
    else:
        check_value(owner, "max_offset", max_offset, low=0.0, low_open=True, unit="m")
        if is_concrete(max_offset, radius) and np.any(
            np.asarray(max_offset) > np.asarray(radius) * (1 + 1e-12)
        ):
            raise ValueError(
                f"{owner}: parameter 'max_offset' = {float(np.max(max_offset)):g} m is outside the valid range "
                f"(0, {float(np.min(radius)):g}] m (the needle radius)"
            )
        offset = _as_float(max_offset)
    return nozzle_shear_profile(
        solution, offset, shear_modulus, w, viscosity_ratio, cell_radius=cell_radius, **solver
    )


def exit_elongation(
    solution,
    shear_modulus,
    w=1.0,
    *,
    branch: Literal["compressive", "tensile"] = "compressive",
    throw: bool = True,
) -> NozzleExitEstimate:
    """Strain and stress of a centred cell from the nozzle-exit elongation (pub3 method ii, eqs (16)–(18)).

    ε̇ = (u_max − ū)/(2R), σ̄_elong = η(√3 ε̇)√3 ε̇ (:mod:`jaxprint.printing`), then the steady rigid-boundary
    elongational balance (18) for σ̄_elong/µ. At the exit the centre-line flow decelerates (axial compression,
    radial extension) and the cell is oblate, so the default is the ``"compressive"`` branch (α1 < 1 along
    the axis); pub3 prints (18) with the tensile sign (``nozzle_exit.md`` §4.2). Beyond the existence limit
    (stationary theory: unbounded strain) the state's result is ``RESULTS.no_steady_state``.
    """
    from .. import printing

    _check_pipe("exit_elongation", solution)
    check_value(
        f"{_OWNER}.exit_elongation", "shear_modulus", shear_modulus, low=0.0, low_open=True, unit="Pa"
    )
    rate = printing.exit_elongation_rate(solution)
    stress = printing.exit_elongational_stress(solution)
    mu = _as_float(shear_modulus)
    state = steady_elongation(stress / mu, w, branch=branch, throw=throw)
    invalid = jnp.broadcast_to(~(jnp.isfinite(mu) & (mu > 0)), jnp.shape(state.von_mises))
    return NozzleExitEstimate(
        elongation_rate=rate,
        elongational_stress=stress,
        state=state,
        von_mises_stress=mu * state.von_mises,
        result=_combined_result(solution, invalid, state.result),
    )
