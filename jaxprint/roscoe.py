"""Roscoe theory: a neo-Hookean or Mooney–Rivlin cell in linear shear flow, in elongational flow, in a nozzle.

A cell is an incompressible hyperelastic sphere (shear modulus µ, Mooney–Rivlin weight w: µ1 = wµ, µ2 =
(1 − w)µ, w = 1 neo-Hookean, thesis (2.21)/(2.27)) filled with a liquid of viscosity η1 = φ η0 and suspended in a
liquid of viscosity η0. In simple shear V_X = κ Y it becomes a steady, tank-treading ellipsoid with stretches
α1 > 1 > α2 (in the shear plane), α3 (vorticity direction), α1α2α3 = 1, whose major axis is inclined by θ from
the flow direction toward the gradient direction (Roscoe 1967 extended to Mooney–Rivlin, thesis App. A,
``roscoe.md``). Everything depends on the capillary number Ca = η0κ/µ = σ_f/µ (3.54), w and φ.

Entry points (all jittable, vmappable and differentiable in their continuous inputs):

* :func:`steady_shear` — the steady state for arrays of Ca, w, φ (pointwise Newton continuation), returning a
  :class:`ShearState`; :func:`steady_shear_dimensional` from a fluid stress (or viscosity and shear rate) and µ.
* :func:`steady_shear_curve` — the same for many Ca at one w, through the w-only shape family (Chebyshev
  interpolation of α2(α1)), a few µs per point; :func:`shape_family`, :func:`capillary_number_limit` (the fold
  of the w → 0 branch).
* :func:`steady_elongation`, :func:`elongation_limit` — the rigid-boundary elongational balance of pub3 eq. (18)
  (S-49)–(S-53), both branches.
* closed forms of thesis §3.2.1 and §5.2: :func:`elastic_stresses`, :func:`normal_stress_differences`,
  :func:`von_mises_stress`, :func:`taylor_deformation`, :func:`spheroid_von_mises`, :func:`oblate_von_mises`,
  :func:`prolate_von_mises`, :func:`simple_shear_von_mises`, :func:`sheared_sphere_von_mises`.
* nozzle predictions from a :class:`jaxprint.pipe.PipeSolution` (pub3 §III E, ``nozzle_exit.md`` §4):
  :func:`nozzle_shear_profile` (local Ca(r) = σ_f(r)/µ), :func:`maximum_cell_stress` (method i),
  :func:`exit_elongation` (method ii).
* :func:`jeffery_integrals` — g, g′, g″ of (A.36)–(A.44) via Carlson's R_D.

Conventions: stresses are Cauchy stresses of the cell's elastic material (deviatoric principal values in the
body frame e1 = (cos θ, sin θ, 0), e2 = (−sin θ, cos θ, 0), e3 = Z); "cell stress" is their von Mises stress
(3.38), as in the thesis and pub3. ν is the tank-treading angular velocity (rad/s, negative for V_X = κY;
``tank_treading`` = ν/κ); a material point needs 2π/|ν| per revolution. SI units at the dimensional entry points.

Corrections to the printed equations used here (``roscoe.md`` §10, each re-derived or verified numerically):
(A.89)/(A.105) the (1 − w) term of N2 has the opposite sign (with the printed sign the shape equation has no,
two or many roots for w < 1); (3.45) cross terms 2w(1 − w) and 2σ_vM²/µ²; (3.51) (1 − w)(1 − a²); (5.12)
a_minor = α2 = 1/a; Roscoe's eq. (19) lacks a factor 8 (the "4" in (A.30)); vorticity sign of (A.1)/(A.2).
Found in this implementation: the inclination (A.107) is tan²θ = (α2/α1)²(1 + y)/(1 − y) with y = (1 − φ)(g2 −
g1)/2, and for φ > 1 steady states exist for every Ca (θ → 0 while the shape saturates), not only below
Ca ≈ 0.35 as ``roscoe.md`` §4.1 reads for φ = 5 (see :mod:`jaxprint._roscoe.shear`).

Every state carries ``result``, a :class:`jaxprint.results.RESULTS` item per point (``successful``,
``invalid_parameter`` for a traced Ca < 0, w outside [0, 1], φ < 0 or σ̄/µ < 0, ``no_steady_state``,
``outside_family``); ``converged`` is ``result == RESULTS.successful`` and ``status`` the legacy integer code
(STATUS_*). ``throw=True`` raises for concrete inputs (``ValueError``) and under ``jit``
(:func:`jaxprint.results.raise_if_failed`).

The code lives in :mod:`jaxprint._roscoe` (``steady`` the shear states and solvers, ``shear`` their numerics,
``elongation``, ``nozzle``, ``stress``, ``jeffery``); this module re-exports the public names.

Accuracy-critical: needs float64 (``jax_enable_x64``); the entry points warn in float32.
"""

from __future__ import annotations

from ._roscoe.elongation import ElongationState, elongation_limit, steady_elongation
from ._roscoe.jeffery import DUPLICATION_STEPS, carlson_rd, jeffery_integrals
from ._roscoe.nozzle import (
    NozzleExitEstimate,
    NozzleShearProfile,
    exit_elongation,
    maximum_cell_stress,
    nozzle_shear_profile,
)
from ._roscoe.shear import (
    STATUS_CONVERGED,
    STATUS_INVALID_PARAMETER,
    STATUS_NO_STEADY_STATE,
    STATUS_OUTSIDE_FAMILY,
    ShapeFamily,
)
from ._roscoe.steady import (
    FAMILY_FALLBACK_STRETCH,
    FAMILY_NODES,
    LINEAR_CAPILLARY,
    LINEAR_SLOPE,
    SPHERE_STRESS_RATIO,
    DimensionalShearState,
    ShearState,
    capillary_number_limit,
    shape_family,
    steady_shear,
    steady_shear_curve,
    steady_shear_dimensional,
)
from ._roscoe.stress import (
    elastic_stresses,
    normal_stress_differences,
    oblate_von_mises,
    prolate_von_mises,
    sheared_sphere_von_mises,
    simple_shear_von_mises,
    spheroid_von_mises,
    taylor_deformation,
    von_mises_stress,
)
from .results import RESULTS

__all__ = [
    "ShearState",
    "DimensionalShearState",
    "ShapeFamily",
    "ElongationState",
    "NozzleShearProfile",
    "NozzleExitEstimate",
    "steady_shear",
    "steady_shear_dimensional",
    "steady_shear_curve",
    "shape_family",
    "capillary_number_limit",
    "steady_elongation",
    "elongation_limit",
    "elastic_stresses",
    "normal_stress_differences",
    "von_mises_stress",
    "taylor_deformation",
    "spheroid_von_mises",
    "oblate_von_mises",
    "prolate_von_mises",
    "simple_shear_von_mises",
    "sheared_sphere_von_mises",
    "nozzle_shear_profile",
    "maximum_cell_stress",
    "exit_elongation",
    "jeffery_integrals",
    "carlson_rd",
    "STATUS_CONVERGED",
    "STATUS_NO_STEADY_STATE",
    "STATUS_OUTSIDE_FAMILY",
    "STATUS_INVALID_PARAMETER",
    "RESULTS",
    "SPHERE_STRESS_RATIO",
    "LINEAR_SLOPE",
    "LINEAR_CAPILLARY",
    "FAMILY_NODES",
    "FAMILY_FALLBACK_STRETCH",
    "DUPLICATION_STEPS",
]
