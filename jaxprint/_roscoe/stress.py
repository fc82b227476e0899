"""Closed-form elastic stresses of a homogeneously stretched Mooney–Rivlin cell (thesis §3.2.1, §5.2).

Private part of :mod:`jaxprint.roscoe`: deviatoric principal stresses, normal stress differences and von Mises
stress of F = diag(α1, α2, α3) (incompressible), and the spheroid / sheared-sphere approximations as functions of
the stretch or the Taylor deformation, with the corrections of ``roscoe.md`` §1 and §10. All differences are
formed from logarithms of the stretches with ``expm1``, so small strains keep full relative precision.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .._numerics import check_value

__all__ = [
    "elastic_stresses",
    "normal_stress_differences",
    "von_mises_stress",
    "taylor_deformation",
    "spheroid_von_mises",
    "oblate_von_mises",
    "prolate_von_mises",
    "simple_shear_von_mises",
    "sheared_sphere_von_mises",
]

_OWNER = "jaxprint.roscoe"


def _as_float(x) -> jax.Array:
    return jnp.asarray(x, dtype=jnp.result_type(float))


def _square_difference(li, lj):
    """α_i² − α_j² from logarithms, without cancellation."""
    return jnp.exp(2.0 * lj) * jnp.expm1(2.0 * (li - lj))


def _inverse_square_difference(li, lj):
    """α_j⁻² − α_i⁻² from logarithms, without cancellation."""
    return -jnp.exp(-2.0 * lj) * jnp.expm1(-2.0 * (li - lj))


def differences_from_logs(l1, l2, l3, w):
    """((σ1−σ2), (σ2−σ3), (σ3−σ1))/µ, thesis (3.40)."""

    def one(li, lj):
        return w * _square_difference(li, lj) + (1.0 - w) * _inverse_square_difference(li, lj)

    return one(l1, l2), one(l2, l3), one(l3, l1)


def _principal_from_logs(l1, l2, l3, w):
    """Deviatoric σ_ii/µ = w(α_i² − I/3) + (1 − w)(K/3 − α_i⁻²) (``roscoe.md`` §1) from logarithms."""
    d12, d23, d31 = differences_from_logs(l1, l2, l3, w)
    return jnp.stack([(d12 - d31) / 3.0, (d23 - d12) / 3.0, (d31 - d23) / 3.0], axis=-1)


def _safe_sqrt(q):
    positive = q > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, q, 1.0)), 0.0)


def von_mises_from_differences(d12, d23, d31):
    return _safe_sqrt(0.5 * (d12 * d12 + d23 * d23 + d31 * d31))  # (3.38)


def _logs_of(stretches, name):
    stretches = _as_float(stretches)
    if stretches.shape[-1:] != (3,):
        raise ValueError(
            f"{_OWNER}.{name}: 'stretches' must have 3 components on the last axis, got {stretches.shape}"
        )
    check_value(f"{_OWNER}.{name}", "stretches", stretches, low=0.0, low_open=True)
    logs = jnp.log(stretches)
    return logs[..., 0], logs[..., 1], logs[..., 2]


def elastic_stresses(stretches, w=1.0) -> jax.Array:
    """Deviatoric principal Cauchy stresses σ_ii/µ of F = diag(α1, α2, α3) (incompressible MR, (2.27)).

    σ_ii/µ = w(α_i² − I/3) + (1 − w)(K/3 − 1/α_i²) with I = Σα², K = Σα⁻² (``roscoe.md`` §1); for w = 1 this is
    (S-43), σ11 = (µ/3)(2α1² − α2² − α3²). ``stretches`` (..., 3) with α1α2α3 = 1 (not enforced: the formula
    is that of the isochoric part). Returns (..., 3).
    """
    check_value(f"{_OWNER}.elastic_stresses", "w", w, low=0.0, high=1.0)
    l1, l2, l3 = _logs_of(stretches, "elastic_stresses")
    return _principal_from_logs(l1, l2, l3, _as_float(w))


def normal_stress_differences(stretches, w=1.0) -> jax.Array:
    """((σ1 − σ2), (σ2 − σ3), (σ3 − σ1))/µ on the last axis: thesis (3.40)–(3.43)."""
    check_value(f"{_OWNER}.normal_stress_differences", "w", w, low=0.0, high=1.0)
    l1, l2, l3 = _logs_of(stretches, "normal_stress_differences")
    return jnp.stack(differences_from_logs(l1, l2, l3, _as_float(w)), axis=-1)


def von_mises_stress(stretches, w=1.0) -> jax.Array:
    """σ_vM/µ = sqrt(½ Σ (σ_i − σ_j)²) of F = diag(α) for an MR material: thesis (3.38) with (3.40).

    Equals (3.44)/(3.45) with the corrected cross terms 2w(1 − w) (``roscoe.md`` §1).
    """
    check_value(f"{_OWNER}.von_mises_stress", "w", w, low=0.0, high=1.0)
    l1, l2, l3 = _logs_of(stretches, "von_mises_stress")
    return von_mises_from_differences(*differences_from_logs(l1, l2, l3, _as_float(w)))


def taylor_deformation(stretches) -> jax.Array:
    """D = (max α − min α)/(max α + min α) [-] (thesis (3.39))."""
    l1, l2, l3 = _logs_of(stretches, "taylor_deformation")
    logs = jnp.stack([l1, l2, l3], axis=-1)
    return jnp.tanh(0.5 * (jnp.max(logs, axis=-1) - jnp.min(logs, axis=-1)))


def _check_w_d(name, deformation, w):
    check_value(f"{_OWNER}.{name}", "deformation", deformation, low=0.0, high=1.0, high_open=True)
    check_value(f"{_OWNER}.{name}", "w", w, low=0.0, high=1.0)
    return _as_float(deformation), _as_float(w)


def spheroid_von_mises(a, w=1.0) -> jax.Array:
    """σ_vM/µ of the spheroid α1 = α2 = a, α3 = a⁻² (oblate a > 1, prolate a < 1): thesis (3.49).

    σ_vM/µ = |w(a² − a⁻⁴) + (1 − w)(a⁴ − a⁻²)|.
    """
    check_value(f"{_OWNER}.spheroid_von_mises", "a", a, low=0.0, low_open=True)
    check_value(f"{_OWNER}.spheroid_von_mises", "w", w, low=0.0, high=1.0)
    a, w = _as_float(a), _as_float(w)
    la = jnp.log(a)
    return jnp.abs(
        w * _square_difference(la, -2.0 * la) + (1.0 - w) * _inverse_square_difference(la, -2.0 * la)
    )


def _f_of_d(deformation):
    return jnp.log1p(deformation) - jnp.log1p(-deformation)  # ln f, f = (1 + D)/(1 − D)


def oblate_von_mises(deformation, w=1.0) -> jax.Array:
    """σ_vM/µ of an oblate spheroid with Taylor deformation D: thesis (5.7) = (5.9).

    |w(f^{2/3} − f^{−4/3}) + (1 − w)(f^{4/3} − f^{−2/3})|, f = (1 + D)/(1 − D) (major axes a = f^{1/3},
    minor a⁻², (5.1)–(5.3); (5.7) is lost in the extraction and reconstructed from (3.49), ``roscoe.md`` §1.1).
    """
    d, w = _check_w_d("oblate_von_mises", deformation, w)
    return spheroid_von_mises(jnp.exp(_f_of_d(d) / 3.0), w)


def prolate_von_mises(deformation, w=1.0) -> jax.Array:
    """σ_vM/µ of a prolate spheroid with Taylor deformation D: thesis (5.8) = (5.10).

    |w(f^{4/3} − f^{−2/3}) + (1 − w)(f^{2/3} − f^{−4/3})| (minor axes a = f^{−1/3}, major a⁻², (5.4)–(5.6)); the
    roles of µ1 and µ2 swap relative to the oblate case.
    """
    d, w = _check_w_d("prolate_von_mises", deformation, w)
    return spheroid_von_mises(jnp.exp(-_f_of_d(d) / 3.0), w)


def simple_shear_von_mises(a, w=1.0) -> jax.Array:
    """σ_vM/µ of the sheared sphere α1 = a, α2 = 1/a, α3 = 1: thesis (3.53) (with the corrected (3.51)).

    sqrt((1 − a²)² + (a⁻² − 1)² + (1 − a²)(a⁻² − 1) − w(1 − w)(a² + a⁻² − 2)²).
    """
    check_value(f"{_OWNER}.simple_shear_von_mises", "a", a, low=0.0, low_open=True)
    check_value(f"{_OWNER}.simple_shear_von_mises", "w", w, low=0.0, high=1.0)
    la = jnp.log(_as_float(a))
    w = _as_float(w)
    return von_mises_from_differences(*differences_from_logs(la, -la, jnp.zeros_like(la), w))


def sheared_sphere_von_mises(deformation, w=1.0) -> jax.Array:
    """σ_vM/µ of the sheared sphere with Taylor deformation D: thesis (5.14) (a² = f, (5.11)–(5.13)).

    sqrt((1 − f)² + (1/f − 1)² + (1 − f)(1/f − 1) − w(1 − w)(f + 1/f − 2)²), symmetric about w = ½ (where the
    stress at fixed D is smallest). (5.12) corrected: the minor axis is α2 = 1/a.
    """
    d, w = _check_w_d("sheared_sphere_von_mises", deformation, w)
    return simple_shear_von_mises(jnp.exp(0.5 * _f_of_d(d)), w)
