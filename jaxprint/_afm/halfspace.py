"""Indentation of an elastic half-space by a rigid axisymmetric or pyramidal AFM tip.

Force F [N] on the tip as a function of the indentation δ [m] (the tip displacement into the sample since the
first contact), the sample's Young's modulus E [Pa] and Poisson ratio ν, for the tip geometries used to
analyse AFM force curves. All models share the reduced modulus E* = E/(1 − ν²) and are zero for δ <= 0:

* ``paraboloid`` (Hertz; Sneddon 1965 eq. 6.9 with R = 2k), geometry ``tip_radius`` R [m]:
  F = 4/3 E* √R δ^(3/2);
* ``sneddon_sphere`` (exact sphere; Sneddon 1965 eqs. 6.13, 6.15), geometry ``tip_radius`` R [m]:
  F = E* [(a² + R²)/2 · ln((R + a)/(R − a)) − aR] with δ = a/2 · ln((R + a)/(R − a)), a the contact radius;
* ``cone`` (Love 1939; Sneddon 1965 eq. 6.4), geometry ``half_angle`` α [rad]: F = 2/π E* tan α δ²;
* ``pyramid4`` (four-sided pyramid, Bilodeau 1992 in JPK's form), geometry ``half_angle`` α [rad]:
  F = E* tan α/√2 · δ²;
* ``pyramid3`` (three-sided pyramid, Bilodeau 1992 with JPK's constant), geometry ``half_angle`` α [rad]:
  F = 0.8887 E* tan α δ².

The sign convention of the fits (:mod:`jaxprint.fit.afm`) and of nanite: δ = contact_point − tip_position, the
tip position decreasing into the sample.

Geometry parameters (the conventions of nanite 4.2.3, whose models these reproduce value for value):

* ``tip_radius`` R: radius of the spherical (or, for the paraboloid, the curvature radius at the apex of the
  paraboloidal) tip;
* ``half_angle`` α: for the cone the half opening angle (axis to surface, nanite's "Half Cone Angle" of
  ``hertz_cone``); for the pyramids the angle between the axis and a face (nanite's "Face Angle" of
  ``hertz_pyr3s``, JPK's "half-angle to face"). nanite takes degrees; these functions take radians.

Notes on the constants:

* **paraboloid vs sphere.** The Hertz paraboloid is the small-indentation limit of the exact sphere solution:
  F_sphere/F_paraboloid = 1 − δ/(10R) − (δ/R)²/840 + … (the series of nanite's ``sneddon_spher_approx``, Dobler
  2018), so the paraboloid overestimates the force of a sphere by 1 % at δ = R/10.
* **the sphere** is solved in the parameter u = artanh(a/R) (a = R tanh u): δ/R = u tanh u and
  F/(E* R²) = u tanh²u + (u − tanh u), which is finite for every δ (a → R only as δ → ∞, where the sphere acts
  as a flat punch of radius R: F → E* R (2δ − R)); u − tanh u is evaluated by its Taylor series for small u
  (no cancellation). u(δ/R) comes from Newton's method started at u₀ = √(d(1 + d)) (5 steps reach double
  precision for every d = δ/R ≥ 0), differentiated implicitly (du/dd = 1/g'(u) of g(u) = u tanh u − d). nanite
  (package ``nanite_model_sneddon_spher``) solves the same equations by bisection in a to a relative δ error
  of 1e-12.
* **four-sided pyramid**: F = E* tan α/√2 δ² is the form of JPK's data-processing software and application
  note ("Determining the elastic modulus of biological samples using AFM"), citing Bilodeau (1992); Rico et al.
  (2005, Phys. Rev. E 72, 021914) quote Bilodeau's approximation as 0.7453 E* tan α δ² instead (5 % larger
  than tan α/√2 = 0.7071 tan α). nanite 4.2.3 has no four-sided pyramid.
* **three-sided pyramid**: 0.8887 is the constant of nanite 4.2.3's ``hertz_pyr3s`` code (its docstring prints
  0.887; the code, and this module, use 0.8887) and of the JPK note, after Bilodeau (1992).

Everything is JAX (jit, vmap, grad in every argument) and needs float64 for the fits. Concrete parameters are
checked with ``ValueError`` (naming the parameter, its value and the valid range); traced ν and geometry are
checked at run time with ``equinox.error_if``; E is not checked when traced (F is linear in it).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Literal, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .._numerics import check_value, is_concrete

__all__ = [
    "HalfSpaceModel",
    "MODELS",
    "MODEL_NAMES",
    "ModelName",
    "paraboloid",
    "sneddon_sphere",
    "sneddon_sphere_contact_radius",
    "sneddon_sphere_indentation",
    "cone",
    "pyramid4",
    "pyramid3",
    "indentation_force",
    "check_model_arguments",
]

_F64 = jnp.float64

#: valid Poisson ratio range of the models (nanite's: an incompressible sample has ν = 0.5)
NU_RANGE = (0.0, 0.5)
#: three-sided pyramid constant (nanite 4.2.3 hertz_pyr3s code; JPK application note after Bilodeau 1992)
PYRAMID3_CONSTANT = 0.8887
#: Newton steps for u(δ/R) of the sphere (4 already reach double precision for every δ/R in [1e-16, 1e6])
SPHERE_NEWTON_STEPS = 5
#: below this u = artanh(a/R), u − tanh u is evaluated by its Taylor series (error < 3e-14 relative on both
#: sides of the switch: truncation ~1.8e-3 u^14, cancellation of the direct form ~7e-16/u²)
_SERIES_LIMIT = 0.15
#: Taylor coefficients of u − tanh u = Σ c_k u^(2k+3), k = 0.. (from tanh u = Σ 2^(2n)(2^(2n) − 1) B_2n u^(2n−1)/(2n)!)
_U_MINUS_TANH = (
    1.0 / 3.0,
    -2.0 / 15.0,
    17.0 / 315.0,
    -62.0 / 2835.0,
    1382.0 / 155925.0,
    -21844.0 / 6081075.0,
    929569.0 / 638512875.0,
)

ModelName = Literal["paraboloid", "sneddon_sphere", "cone", "pyramid4", "pyramid3"]


# --------------------------------------------------------------------------------------------------------
# checks
# --------------------------------------------------------------------------------------------------------


def _checked(owner: str, name: str, value, low: float, high: float, low_open: bool, high_open: bool, unit=""):
    """``value`` as float64, checked: ValueError when concrete, ``equinox.error_if`` when traced."""
    if is_concrete(value):
        check_value(owner, name, value, low=low, high=high, low_open=low_open, high_open=high_open, unit=unit)
        return jnp.asarray(value, _F64)
    value = jnp.asarray(value, _F64)
    bad = ~jnp.isfinite(value)
    bad |= (value <= low) if low_open else (value < low)
    bad |= (value >= high) if high_open else (value > high)
    lo_br, hi_br = ("(" if low_open else "["), (")" if high_open else "]")
    return eqx.error_if(
        value,
        jnp.any(bad),
        f"{owner}: parameter '{name}' is outside the valid range {lo_br}{low:g}, {high:g}{hi_br}",
    )


def _reduced_modulus(owner: str, E, nu):
    """E* = E/(1 − ν²) [Pa]."""
    if is_concrete(E):
        check_value(owner, "E", E, low=0.0, low_open=True, unit="Pa")
    nu = _checked(owner, "nu", nu, NU_RANGE[0], NU_RANGE[1], False, False)
    return jnp.asarray(E, _F64) / (1.0 - nu**2)


def _radius(owner: str, tip_radius):
    return _checked(owner, "tip_radius", tip_radius, 0.0, math.inf, True, True, "m")


def _angle(owner: str, half_angle):
    return _checked(owner, "half_angle", half_angle, 0.0, math.pi / 2, True, True, "rad")


def _power(indentation, exponent: float):
    """δ^exponent for δ > 0, 0 for δ <= 0, with a zero (finite) gradient there (double where)."""
    d = jnp.asarray(indentation, _F64)
    positive = d > 0
    safe = jnp.where(positive, d, 1.0)
    return jnp.where(positive, safe**exponent, 0.0)


# --------------------------------------------------------------------------------------------------------
# models
# --------------------------------------------------------------------------------------------------------


def _paraboloid_kernel(indentation, tip_radius):
    return (4.0 / 3.0) * jnp.sqrt(tip_radius) * _power(indentation, 1.5)


def paraboloid(indentation: Float[ArrayLike, " *shape"], E, *, tip_radius, nu=0.5) -> Float[Array, " *shape"]:
    """Hertz force [N] of a rigid paraboloid pressed into an elastic half-space: F = 4/3 E/(1 − ν²) √R δ^(3/2).

    Sneddon (1965) eq. 6.9 (with the paraboloid ρ² = 4kz, R = 2k); Landau & Lifshitz, Theory of Elasticity
    §9 eq. 9.14; nanite ``hertz_para``.

    Args:
        indentation: δ [m] (any shape; F = 0 for δ <= 0).
        E: Young's modulus [Pa]; nu: Poisson ratio in [0, 0.5].
        tip_radius: R, the apex curvature radius [m] (> 0).
    """
    owner = "paraboloid"
    return _reduced_modulus(owner, E, nu) * _paraboloid_kernel(indentation, _radius(owner, tip_radius))


def _u_minus_tanh(u):
    """u − tanh u for u >= 0 without cancellation (series below ``_SERIES_LIMIT``; double where)."""
    small = u < _SERIES_LIMIT
    us = jnp.where(small, u, 0.0)
    u2 = us * us
    series = jnp.zeros_like(us)
    for c in reversed(_U_MINUS_TANH):
        series = series * u2 + c
    series = series * us**3
    ul = jnp.where(small, 1.0, u)
    return jnp.where(small, series, ul - jnp.tanh(ul))


def _sphere_u(d):
    """u = artanh(a/R) solving u tanh u = d for d > 0 (Newton from √(d(1 + d)), derivative implicit)."""

    def newton(_, u):
        t = jnp.tanh(u)
        return u - (u * t - d) / (t + u * (1.0 - t * t))

    u = jax.lax.stop_gradient(jax.lax.fori_loop(0, SPHERE_NEWTON_STEPS, newton, jnp.sqrt(d * (1.0 + d))))
    # one more Newton step whose only non-constant input is d: the value stays the converged root and the
    # derivative is the implicit one, du/dd = 1/g'(u) for g(u) = u tanh u − d
    t = jnp.tanh(u)
    return u - (u * t - d) / jax.lax.stop_gradient(t + u * (1.0 - t * t))


def _sphere_u_of_indentation(indentation, R):
    d = jnp.asarray(indentation, _F64) / R
    positive = d > 0
    u = _sphere_u(jnp.where(positive, d, 1.0))
    return positive, u


def _sneddon_sphere_kernel(indentation, tip_radius):
    positive, u = _sphere_u_of_indentation(indentation, tip_radius)
    t = jnp.tanh(u)
    return jnp.where(positive, tip_radius**2 * (u * t * t + _u_minus_tanh(u)), 0.0)


def sneddon_sphere_contact_radius(
    indentation: Float[ArrayLike, " *shape"], tip_radius
) -> Float[Array, " *shape"]:
    """Contact radius a [m] of a rigid sphere of radius R indenting a half-space by δ: the root of
    δ = a/2 · ln((R + a)/(R − a)) (Sneddon 1965 eq. 6.13), 0 for δ <= 0; a < R for every finite δ."""
    R = _radius("sneddon_sphere_contact_radius", tip_radius)
    positive, u = _sphere_u_of_indentation(indentation, R)
    return jnp.where(positive, R * jnp.tanh(u), 0.0)


def sneddon_sphere_indentation(
    contact_radius: Float[ArrayLike, " *shape"], tip_radius
) -> Float[Array, " *shape"]:
    """Indentation δ = a/2 · ln((R + a)/(R − a)) [m] of a rigid sphere at contact radius a in [0, R)
    (Sneddon 1965 eq. 6.13); the inverse of :func:`sneddon_sphere_contact_radius`."""
    owner = "sneddon_sphere_indentation"
    R = _radius(owner, tip_radius)
    a = jnp.asarray(contact_radius, _F64)
    if is_concrete(contact_radius, tip_radius):
        check_value(owner, "contact_radius", a / R, low=0.0, high=1.0, high_open=True, unit="(fraction of R)")
    return a * jnp.arctanh(a / R)


def sneddon_sphere(
    indentation: Float[ArrayLike, " *shape"], E, *, tip_radius, nu=0.5
) -> Float[Array, " *shape"]:
    """Force [N] of a rigid sphere of radius R indenting an elastic half-space, exact (Sneddon 1965 eqs. 6.13,
    6.15; nanite ``sneddon_spher``):

        F = E/(1 − ν²) [(a² + R²)/2 · ln((R + a)/(R − a)) − aR],   δ = a/2 · ln((R + a)/(R − a)),

    with a the contact radius. Evaluated as F = E* R² [u tanh²u + (u − tanh u)] with δ/R = u tanh u
    (a = R tanh u; see the module notes), finite for every δ. F = 0 for δ <= 0. For δ ≪ R it tends to the Hertz
    paraboloid: F/F_Hertz = 1 − δ/(10R) + O((δ/R)²).

    Args:
        indentation: δ [m] (any shape).
        E: Young's modulus [Pa]; nu: Poisson ratio in [0, 0.5].
        tip_radius: sphere radius R [m] (> 0).
    """
    owner = "sneddon_sphere"
    return _reduced_modulus(owner, E, nu) * _sneddon_sphere_kernel(indentation, _radius(owner, tip_radius))


def _cone_kernel(indentation, half_angle):
    return (2.0 / math.pi) * jnp.tan(half_angle) * _power(indentation, 2.0)


def cone(indentation: Float[ArrayLike, " *shape"], E, *, half_angle, nu=0.5) -> Float[Array, " *shape"]:
    """Force [N] of a rigid cone of half opening angle α indenting an elastic half-space:
    F = 2/π E/(1 − ν²) tan α δ² (Love 1939; Sneddon 1965 eq. 6.4; nanite ``hertz_cone``).

    Args:
        indentation: δ [m] (any shape; F = 0 for δ <= 0).
        E: Young's modulus [Pa]; nu: Poisson ratio in [0, 0.5].
        half_angle: α, axis to cone surface [rad], in (0, π/2).
    """
    owner = "cone"
    return _reduced_modulus(owner, E, nu) * _cone_kernel(indentation, _angle(owner, half_angle))


def _pyramid4_kernel(indentation, half_angle):
    return jnp.tan(half_angle) / math.sqrt(2.0) * _power(indentation, 2.0)


def pyramid4(indentation: Float[ArrayLike, " *shape"], E, *, half_angle, nu=0.5) -> Float[Array, " *shape"]:
    """Force [N] of a rigid regular four-sided pyramid indenting an elastic half-space:
    F = E/(1 − ν²) tan α/√2 · δ² (Bilodeau 1992, in the form of the JPK data-processing software; see the module
    notes for the 0.7453 variant).

    Args:
        indentation: δ [m] (any shape; F = 0 for δ <= 0).
        E: Young's modulus [Pa]; nu: Poisson ratio in [0, 0.5].
        half_angle: α, the angle between the pyramid's axis and a face [rad], in (0, π/2).
    """
    owner = "pyramid4"
    return _reduced_modulus(owner, E, nu) * _pyramid4_kernel(indentation, _angle(owner, half_angle))


def _pyramid3_kernel(indentation, half_angle):
    return PYRAMID3_CONSTANT * jnp.tan(half_angle) * _power(indentation, 2.0)


def pyramid3(indentation: Float[ArrayLike, " *shape"], E, *, half_angle, nu=0.5) -> Float[Array, " *shape"]:
    """Force [N] of a rigid regular three-sided pyramid indenting an elastic half-space:
    F = 0.8887 E/(1 − ν²) tan α δ² (Bilodeau 1992 via the JPK application note; nanite ``hertz_pyr3s``).

    Args:
        indentation: δ [m] (any shape; F = 0 for δ <= 0).
        E: Young's modulus [Pa]; nu: Poisson ratio in [0, 0.5].
        half_angle: α, the angle between the pyramid's axis and a face [rad], in (0, π/2) (nanite's "Face
            Angle").
    """
    owner = "pyramid3"
    return _reduced_modulus(owner, E, nu) * _pyramid3_kernel(indentation, _angle(owner, half_angle))


# --------------------------------------------------------------------------------------------------------
# registry
# --------------------------------------------------------------------------------------------------------


class HalfSpaceModel(NamedTuple):
    """An entry of :data:`MODELS`.

    Attributes:
        function: ``function(indentation, E, *, <geometry>=…, nu=…) -> force`` [N] (checked).
        kernel: ``kernel(indentation, geometry) -> F/E*`` [m²], E* = E/(1 − ν²): the same model without the
            argument checks (for callers that validated the geometry already, e.g. the fits).
        geometry: the name of its geometry keyword: ``"tip_radius"`` [m] or ``"half_angle"`` [rad].
        exponent: the power of δ for δ ≪ the tip size (1.5 for the round tips, 2 for the sharp ones).
        description: one line for humans.
        citation: the source of the formula.
        nanite_key: the name of the same model in nanite 4.2.3 (``None``: not in nanite).
    """

    function: Callable[..., jax.Array]
    kernel: Callable[[jax.Array, jax.Array], jax.Array]
    geometry: str
    exponent: float
    description: str
    citation: str
    nanite_key: str | None


MODELS: dict[str, HalfSpaceModel] = {
    "paraboloid": HalfSpaceModel(
        paraboloid,
        _paraboloid_kernel,
        "tip_radius",
        1.5,
        "Hertz paraboloid of apex radius R: F = 4/3 E/(1 − ν²) √R δ^(3/2)",
        "Sneddon 1965, Int. J. Eng. Sci. 3, 47, eq. 6.9; Landau & Lifshitz, Theory of Elasticity, eq. 9.14",
        "hertz_para",
    ),
    "sneddon_sphere": HalfSpaceModel(
        sneddon_sphere,
        _sneddon_sphere_kernel,
        "tip_radius",
        1.5,
        "sphere of radius R, exact: F = E/(1 − ν²)[(a² + R²)/2 ln((R + a)/(R − a)) − aR], δ = a/2 ln((R + a)/(R − a))",
        "Sneddon 1965, Int. J. Eng. Sci. 3, 47, eqs. 6.13 and 6.15",
        "sneddon_spher",
    ),
    "cone": HalfSpaceModel(
        cone,
        _cone_kernel,
        "half_angle",
        2.0,
        "cone of half opening angle α: F = 2/π E/(1 − ν²) tan α δ²",
        "Love 1939, Q. J. Math. 10, 161; Sneddon 1965, Int. J. Eng. Sci. 3, 47, eq. 6.4",
        "hertz_cone",
    ),
    "pyramid4": HalfSpaceModel(
        pyramid4,
        _pyramid4_kernel,
        "half_angle",
        2.0,
        "four-sided pyramid of face angle α: F = E/(1 − ν²) tan α/√2 δ²",
        "Bilodeau 1992, J. Appl. Mech. 59, 519 (in the form of JPK's data-processing software)",
        None,
    ),
    "pyramid3": HalfSpaceModel(
        pyramid3,
        _pyramid3_kernel,
        "half_angle",
        2.0,
        "three-sided pyramid of face angle α: F = 0.8887 E/(1 − ν²) tan α δ²",
        "Bilodeau 1992, J. Appl. Mech. 59, 519 (constant as in JPK's application note and nanite's hertz_pyr3s)",
        "hertz_pyr3s",
    ),
}


#: the model names in a fixed order (the index of a model in jax.lax.switch over the kernels)
MODEL_NAMES: tuple[str, ...] = tuple(MODELS)


def check_model_arguments(
    owner: str, model: str, *, nu=0.5, tip_radius=None, half_angle=None
) -> HalfSpaceModel:
    """The :data:`MODELS` entry of ``model`` after checking that its geometry parameter is given (and the other
    one is not) and that the concrete values are valid; ``ValueError`` naming ``owner`` otherwise."""
    if model not in MODELS:
        raise ValueError(f"{owner}: unknown model {model!r}; valid models are {', '.join(sorted(MODELS))}")
    entry = MODELS[model]
    given = {"tip_radius": tip_radius, "half_angle": half_angle}
    if given[entry.geometry] is None:
        raise ValueError(f"{owner}: model {model!r} needs the geometry parameter '{entry.geometry}'")
    other = "half_angle" if entry.geometry == "tip_radius" else "tip_radius"
    if given[other] is not None:
        raise ValueError(
            f"{owner}: model {model!r} takes '{entry.geometry}', not '{other}' (got {other}={given[other]!r})"
        )
    if is_concrete(nu):
        check_value(owner, "nu", nu, low=NU_RANGE[0], high=NU_RANGE[1])
    value = given[entry.geometry]
    if is_concrete(value):
        if entry.geometry == "tip_radius":
            check_value(owner, "tip_radius", value, low=0.0, low_open=True, unit="m")
        else:
            check_value(
                owner,
                "half_angle",
                value,
                low=0.0,
                high=math.pi / 2,
                low_open=True,
                high_open=True,
                unit="rad",
            )
    return entry


def indentation_force(
    model: str, indentation: Float[ArrayLike, " *shape"], E, *, nu=0.5, tip_radius=None, half_angle=None
) -> Float[Array, " *shape"]:
    """Force [N] of the half-space model ``model`` (a key of :data:`MODELS`: ``"paraboloid"``,
    ``"sneddon_sphere"``, ``"cone"``, ``"pyramid4"``, ``"pyramid3"``) at indentation δ [m] (any shape; F = 0 for
    δ <= 0), Young's modulus E [Pa] and Poisson ratio ν; the round tips take ``tip_radius`` [m], the sharp ones
    ``half_angle`` [rad] (see the module docstring for the conventions)."""
    entry = check_model_arguments(
        "indentation_force", model, nu=nu, tip_radius=tip_radius, half_angle=half_angle
    )
    geometry = tip_radius if entry.geometry == "tip_radius" else half_angle
    return entry.function(indentation, E, nu=nu, **{entry.geometry: geometry})
