"""Hyperelastic cell model on linear tetrahedra: energies, vertex forces, stresses, deformation measures.

The constitutive laws are strain-energy densities per **reference** volume (spec §1):

* neo-Hookean (thesis (2.20), pub2 eq 9): ``U = μ/2 (I − 3) + κ/2 (J − 1)²``
* Mooney–Rivlin (thesis (2.21), pub2 eq 7): ``U = μ1/2 (I − 3) + μ2/2 (K − 3) + κ/2 (J − 1)²``

with the isochoric invariants ``I = J^(−2/3) tr C`` and ``K = ½ (tr²C − tr C²) J^(−4/3)`` (thesis (2.23)–(2.25)),
``μ = E/(2(1+ν))``, ``κ = E/(3(1−2ν))`` (thesis (2.22)) and ``μ1 = wμ``, ``μ2 = (1−w)μ`` (pub2 eq 10).

The deformation gradient of each tetrahedron is ``F = Ds Dm⁻¹`` (spec §2.1), the total energy
``W = Σ_t V0_t U(F_t)`` and the vertex forces ``f = −∂W/∂y`` (pub2 eq 11), computed with ``jax.grad``
(:func:`forces`) or with the closed-form first Piola–Kirchhoff stress (:func:`forces_closed_form`, spec §2.2).
Material parameters may be scalars or per-tetrahedron arrays (a nucleus region, a random stiffness field).

Inverted elements (J = det F <= 0; in practice J <= ``COLLAPSED_JACOBIAN`` = 1e-14, below which the sign of
a float64 determinant is round-off) are never silently NaN: their energy is ``+inf`` (so a line search rejects
the step), while the gradient stays finite and keeps only the volumetric term κ/2 (J − 1)², which pushes the
element back towards J = 1. Stresses of inverted elements are ``inf`` (the isochoric stress diverges as
J → 0⁺). :func:`inverted_elements` and :func:`check_mesh_state` report which elements are inverted.

Dtypes follow the inputs (:func:`jaxprint._numerics.as_float`): float32 positions give float32 energies and
forces, Python numbers JAX's default float. Use float64 (``jax_enable_x64``) for AFM and accuracy work: near
incompressibility (ν → ½) the volumetric term κ/2 (J − 1)² needs its digits. The functions are pure and work
under ``jit``, ``vmap`` and ``grad``.
"""

from __future__ import annotations

from typing import Literal, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from ._numerics import as_float, check_value, is_concrete
from .mesh import ReferenceGeometry

__all__ = [
    "NeoHookean",
    "MooneyRivlin",
    "deformation_gradient",
    "invariants",
    "energy_density",
    "element_energies",
    "total_energy",
    "forces",
    "forces_closed_form",
    "first_piola_kirchhoff",
    "cauchy_stress",
    "element_cauchy_stress",
    "von_mises",
    "element_von_mises",
    "cell_stress",
    "jacobians",
    "inverted_elements",
    "COLLAPSED_JACOBIAN",
    "MeshState",
    "check_mesh_state",
    "volume",
    "element_volumes",
    "inertia_tensor",
    "semi_axes",
    "taylor_deformation",
    "max_diameter",
    "net_strain",
    "extents",
    "bullet_strains",
    "compression_ratio",
    "homogeneous_equivalent_modulus",
    "nucleus_equivalent_modulus",
    "per_region",
]

_as_float = as_float


# --------------------------------------------------------------------------------------------------------
# materials
# --------------------------------------------------------------------------------------------------------


class MooneyRivlin(eqx.Module):
    """Mooney–Rivlin solid (thesis (2.21)); ``w = 1`` is neo-Hookean.

    Attributes:
        E: Young's modulus [Pa] (small-strain; the same for every w, thesis L745), scalar or (n_tets,).
        nu: Poisson ratio ν ∈ (−1, 0.5) [-], scalar or (n_tets,); the papers use 0.48.
        w: Mooney–Rivlin ratio w ∈ [0, 1] [-] (pub2 eq 10), scalar or (n_tets,).
    """

    E: jax.Array
    nu: jax.Array
    w: jax.Array

    def __init__(self, E=1.0, nu=0.48, w=1.0):
        owner = type(self).__name__
        check_value(owner, "E", E, low=0.0, low_open=True, unit="Pa")
        check_value(owner, "nu", nu, low=-1.0, high=0.5, low_open=True, high_open=True)
        check_value(owner, "w", w, low=0.0, high=1.0)
        self.E = _as_float(E)
        self.nu = _as_float(nu)
        self.w = _as_float(w)

    @property
    def mu(self) -> jax.Array:
        """Shear modulus μ = μ1 + μ2 = E / (2(1+ν)) [Pa] (thesis (2.22))."""
        return self.E / (2.0 * (1.0 + self.nu))

    @property
    def kappa(self) -> jax.Array:
        """Bulk modulus κ = E / (3(1−2ν)) [Pa] (thesis (2.22))."""
        return self.E / (3.0 * (1.0 - 2.0 * self.nu))

    @property
    def mu1(self) -> jax.Array:
        """μ1 = w μ [Pa] (pub2 eq 10)."""
        return self.w * self.mu

    @property
    def mu2(self) -> jax.Array:
        """μ2 = (1 − w) μ [Pa] (pub2 eq 10)."""
        return (1.0 - self.w) * self.mu


class NeoHookean(MooneyRivlin):
    """Neo-Hookean solid (thesis (2.20)): a Mooney–Rivlin solid with w = 1.

    Attributes:
        E: Young's modulus [Pa], scalar or (n_tets,).
        nu: Poisson ratio ν ∈ (−1, 0.5) [-], scalar or (n_tets,).
    """

    def __init__(self, E=1.0, nu=0.48):
        super().__init__(E, nu, 1.0)


# --------------------------------------------------------------------------------------------------------
# kinematics and energy
# --------------------------------------------------------------------------------------------------------


# 3×3 matrices in "structure of arrays" form: a tuple of 3 rows of 3 arrays, each of the batch shape. Every
# kernel below is elementwise over the batch, so XLA fuses the energy, its gradient and the closed-form forces
# into a few loops over the tetrahedra (about 3× faster on CPU than batched (n, 3, 3) matmuls).
Mat3 = tuple[tuple[jax.Array, jax.Array, jax.Array], ...]


def _split(F: jax.Array) -> Mat3:
    F = jnp.asarray(F)
    return tuple(tuple(F[..., i, j] for j in range(3)) for i in range(3))


def _join(M: Mat3) -> jax.Array:
    return jnp.stack([jnp.stack(row, axis=-1) for row in M], axis=-2)


def _det_c(a: Mat3) -> jax.Array:
    return (
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
        - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
        + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    )


def _cof_c(a: Mat3) -> Mat3:
    """cof F = J F⁻ᵀ = ∂J/∂F, without an inverse (a polynomial: finite for singular F)."""
    return (
        (
            a[1][1] * a[2][2] - a[1][2] * a[2][1],
            a[1][2] * a[2][0] - a[1][0] * a[2][2],
            a[1][0] * a[2][1] - a[1][1] * a[2][0],
        ),
        (
            a[0][2] * a[2][1] - a[0][1] * a[2][2],
            a[0][0] * a[2][2] - a[0][2] * a[2][0],
            a[0][1] * a[2][0] - a[0][0] * a[2][1],
        ),
        (
            a[0][1] * a[1][2] - a[0][2] * a[1][1],
            a[0][2] * a[1][0] - a[0][0] * a[1][2],
            a[0][0] * a[1][1] - a[0][1] * a[1][0],
        ),
    )


def _sum_sq(a: Mat3) -> jax.Array:
    return sum(a[i][j] ** 2 for i in range(3) for j in range(3))


def _det3(F: jax.Array) -> jax.Array:
    """det F of (..., 3, 3) as the explicit triple product (a polynomial: exact, finite gradients everywhere)."""
    return _det_c(_split(F))


def _cofactor(F: jax.Array) -> jax.Array:
    """cof F = J F⁻ᵀ of (..., 3, 3)."""
    return _join(_cof_c(_split(F)))


COLLAPSED_JACOBIAN = 1e-14
"""Tetrahedra with J = det F <= this are treated as inverted/collapsed. det F of an O(1) matrix carries a
round-off of ~1e-16, so its sign below ~1e-14 is noise; and the isochoric stress grows like J^(−7/3), which
would overflow float64 for J ≲ 1e-130. A tetrahedron squeezed to 1e-14 of its volume is unphysical anyway."""


def _safe_jacobian(J: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(J > COLLAPSED_JACOBIAN mask, J with the other entries replaced by 1) for the double where (STYLE §6)."""
    positive = J > COLLAPSED_JACOBIAN
    return positive, jnp.where(positive, J, 1.0)


def _deformation_components(positions: jax.Array, geometry: ReferenceGeometry) -> Mat3:
    """F_ij = Σ_k (y^k_i − y^4_i) (Dm⁻¹)_kj per tetrahedron, as components of shape (n_tets,)."""
    y = jnp.asarray(positions)[geometry.tetrahedra]  # (n, 4, 3)
    d = y[:, :3, :] - y[:, 3:4, :]  # d[:, k, i] = y^k_i − y^4_i = (Ds)_ik
    b = geometry.inverse_shape  # b[:, k, j] = (Dm⁻¹)_kj
    return tuple(tuple(sum(d[:, k, i] * b[:, k, j] for k in range(3)) for j in range(3)) for i in range(3))


def deformation_gradient(
    positions: Float[Array, "n_vertices 3"], geometry: ReferenceGeometry
) -> Float[Array, "n_elements 3 3"]:
    """F = Ds Dm⁻¹ per tetrahedron, (n_tets, 3, 3) (spec §2.1, pub2 eq 20 with [A][B] of eqs 21–22 [R]).

    ``positions`` are the current vertex positions y, (n_vertices, 3) [m]; Ds has columns y1 − y4, y2 − y4,
    y3 − y4.
    """
    return _join(_deformation_components(positions, geometry))


class Invariants(NamedTuple):
    """Invariants of F (thesis (2.23)–(2.25)): J, tr C, tr C², I = J^(−2/3) tr C, K = ½(tr²C − tr C²) J^(−4/3).

    ``second_C`` = ½(tr²C − tr C²) = tr cof C = |cof F|², evaluated as the sum of squares of the cofactor
    matrix (no cancellation, never negative).
    """

    J: jax.Array
    trace_C: jax.Array
    trace_C2: jax.Array
    second_C: jax.Array
    I: jax.Array
    K: jax.Array


def _invariants_c(F: Mat3) -> tuple[jax.Array, jax.Array, jax.Array, Mat3]:
    cof = _cof_c(F)
    return _det_c(F), _sum_sq(F), _sum_sq(cof), cof


def invariants(F: Float[Array, "*batch 3 3"]) -> Invariants:
    """Invariants of deformation gradients F (..., 3, 3); I and K are computed with J = 1 substituted where
    J <= :data:`COLLAPSED_JACOBIAN` (meaningless there: check ``J``)."""
    F = jnp.asarray(F)
    J, trace_C, second_C, _ = _invariants_c(_split(F))
    C = jnp.swapaxes(F, -1, -2) @ F
    trace_C2 = jnp.sum(C * C, axis=(-2, -1))
    _, Js = _safe_jacobian(J)
    cbrt = jnp.cbrt(Js)
    return Invariants(J, trace_C, trace_C2, second_C, trace_C / cbrt**2, second_C / cbrt**4)


def _energy_c(material: MooneyRivlin, F: Mat3) -> jax.Array:
    J, trace_C, second_C, _ = _invariants_c(F)
    positive, Js = _safe_jacobian(J)
    cbrt = jnp.cbrt(Js)
    I = trace_C / cbrt**2
    K = second_C / cbrt**4
    volumetric = 0.5 * material.kappa * (J - 1.0) ** 2
    isochoric = 0.5 * material.mu1 * (I - 3.0) + 0.5 * material.mu2 * (K - 3.0)
    return jnp.where(positive, isochoric + volumetric, volumetric + jnp.inf)


def energy_density(material: MooneyRivlin, F: Float[Array, "*batch 3 3"]) -> Float[Array, "*batch"]:
    """Strain energy per reference volume U(F) [J/m³] (thesis (2.20)/(2.21)); shape F.shape[:-2].

    ``U = μ1/2 (I − 3) + μ2/2 (K − 3) + κ/2 (J − 1)²``. Material leaves broadcast against the batch shape of F
    (per-element moduli). ``+inf`` for inverted F (J <= :data:`COLLAPSED_JACOBIAN` ≈ 0), with a finite
    gradient (that of κ/2 (J − 1)²; see the module docstring).
    """
    return _energy_c(material, _split(F))


def element_energies(
    positions: Float[Array, "n_vertices 3"], geometry: ReferenceGeometry, material: MooneyRivlin
) -> Float[Array, " n_elements"]:
    """V0_t U(F_t) per tetrahedron, (n_tets,) [J]."""
    return geometry.volume * _energy_c(material, _deformation_components(positions, geometry))


def total_energy(
    positions: Float[Array, "n_vertices 3"], geometry: ReferenceGeometry, material: MooneyRivlin
) -> Float[Array, ""]:
    """Elastic energy W = Σ_t V0_t U(F_t) [J] (pub2 eq 11; ``+inf`` if any element is inverted)."""
    return jnp.sum(element_energies(positions, geometry, material))


def forces(
    positions: Float[Array, "n_vertices 3"], geometry: ReferenceGeometry, material: MooneyRivlin
) -> Float[Array, "n_vertices 3"]:
    """Elastic vertex forces f = −∂W/∂y, (n_vertices, 3) [N], by ``jax.grad`` (pub2 eq 11, thesis (4.2)).

    Forces of vertices shared by several tetrahedra are summed (thesis L2262). Finite for inverted elements.
    """
    return -jax.grad(total_energy)(as_float(positions), geometry, material)


def _piola_c(material: MooneyRivlin, F: Mat3) -> Mat3:
    J, trace_C, second_C, cof = _invariants_c(F)
    positive, Js = _safe_jacobian(J)
    cbrt = jnp.cbrt(Js)
    j23 = 1.0 / cbrt**2
    inv_J = 1.0 / Js
    mu1, mu2, kappa = material.mu1, material.mu2, material.kappa
    # F C = F Fᵀ F
    B = tuple(tuple(sum(F[i][k] * F[j][k] for k in range(3)) for j in range(3)) for i in range(3))
    FC = tuple(tuple(sum(B[i][k] * F[k][j] for k in range(3)) for j in range(3)) for i in range(3))
    a1 = mu1 * j23  # coefficient of F (μ1 term)
    a2 = mu2 * j23**2  # μ2 J^(−4/3)
    f_coef = a1 + a2 * trace_C
    cof_iso = -(a1 * trace_C + a2 * 2.0 * second_C) / 3.0 * inv_J
    cof_vol = kappa * (J - 1.0)
    return tuple(
        tuple(
            jnp.where(
                positive,
                f_coef * F[i][j] - a2 * FC[i][j] + (cof_iso + cof_vol) * cof[i][j],
                cof_vol * cof[i][j],
            )
            for j in range(3)
        )
        for i in range(3)
    )


def first_piola_kirchhoff(
    material: MooneyRivlin, F: Float[Array, "*batch 3 3"]
) -> Float[Array, "*batch 3 3"]:
    """Closed-form P = ∂U/∂F (..., 3, 3) [Pa] (spec §1.4 [R]), written with cof F = J F⁻ᵀ:

    ``P = μ1 J^(−2/3) F − μ1 (T_C/3) J^(−5/3) cof F + μ2 J^(−4/3) (T_C F − F C)
    − μ2 ((T_C² − T_C2)/3) J^(−7/3) cof F + κ (J − 1) cof F``.

    For inverted F (J <= :data:`COLLAPSED_JACOBIAN`) only the volumetric term κ (J − 1) cof F is kept
    (consistent with :func:`energy_density`).
    """
    return _join(_piola_c(material, _split(F)))


def forces_closed_form(
    positions: jax.Array, geometry: ReferenceGeometry, material: MooneyRivlin
) -> jax.Array:
    """Vertex forces from the closed-form P (spec §2.2): ``[f1 f2 f3] = −V0 P Bᵀ``, ``f4 = −(f1 + f2 + f3)``.

    ``B = Dm⁻¹``; the per-tetrahedron forces are scattered onto the vertices with ``.at[].add``. Equal to
    :func:`forces` to round-off (the test oracle for the autodiff path, and its speed reference).
    """
    positions = as_float(positions)
    P = _piola_c(material, _deformation_components(positions, geometry))
    b = geometry.inverse_shape
    v0 = geometry.volume
    # f^k_i = −V0 Σ_j P_ij B_kj for the vertices k = 1, 2, 3
    f = [
        jnp.stack([-v0 * sum(P[i][j] * b[:, k, j] for j in range(3)) for i in range(3)], -1) for k in range(3)
    ]
    local = jnp.stack([*f, -(f[0] + f[1] + f[2])], axis=1)  # (n, 4, 3)
    return jnp.zeros_like(positions).at[geometry.tetrahedra].add(local)


# --------------------------------------------------------------------------------------------------------
# stress
# --------------------------------------------------------------------------------------------------------


def cauchy_stress(material: MooneyRivlin, F: Float[Array, "*batch 3 3"]) -> Float[Array, "*batch 3 3"]:
    """Cauchy stress σ (..., 3, 3) [Pa], closed form of thesis (2.27) ((2.26) for w = 1) with B = F Fᵀ:

    ``σ = wμ J^(−5/3)(B − ⅓ tr B 1) + κ(J − 1) 1 + (1 − w)μ J^(−7/3)(tr B B − ⅓ tr²B 1 − B² + ⅓ tr B² 1)``.

    Equal to J⁻¹ P Fᵀ (thesis (2.19)). ``inf`` (all components) for J <= 0 (J <= COLLAPSED_JACOBIAN).
    """
    F = jnp.asarray(F)
    J = _det3(F)
    positive, Js = _safe_jacobian(J)
    B = F @ jnp.swapaxes(F, -1, -2)  # left Cauchy–Green B = F Fᵀ (thesis (2.16) typo corrected, spec §10.1)
    B2 = B @ B
    eye = jnp.eye(3, dtype=B.dtype)
    trB = jnp.trace(B, axis1=-2, axis2=-1)[..., None, None]
    trB2 = jnp.trace(B2, axis1=-2, axis2=-1)[..., None, None]
    cbrt = jnp.cbrt(Js)[..., None, None]
    j53 = 1.0 / (Js[..., None, None] * cbrt**2)
    j73 = j53 / cbrt**2
    mu1 = jnp.asarray(material.mu1)[..., None, None]
    mu2 = jnp.asarray(material.mu2)[..., None, None]
    kappa = jnp.asarray(material.kappa)[..., None, None]
    sigma = (
        mu1 * j53 * (B - trB / 3.0 * eye)
        + kappa * (Js[..., None, None] - 1.0) * eye
        + mu2 * j73 * (trB * B - trB**2 / 3.0 * eye - B2 + trB2 / 3.0 * eye)
    )
    return jnp.where(positive[..., None, None], sigma, jnp.inf)


def element_cauchy_stress(
    positions: jax.Array, geometry: ReferenceGeometry, material: MooneyRivlin
) -> jax.Array:
    """Cauchy stress of every tetrahedron, (n_tets, 3, 3) [Pa]."""
    return cauchy_stress(material, deformation_gradient(positions, geometry))


def von_mises(stress: Float[Array, "*batch 3 3"]) -> Float[Array, "*batch"]:
    """Von Mises stress sqrt(3/2 s:s), s = σ − ⅓ tr σ 1 (thesis (4.5), pub3 eq 11) of (..., 3, 3) [Pa].

    ``inf`` where σ has non-finite components; the gradient is finite at s = 0 (double where).
    """
    stress = jnp.asarray(stress)
    finite = jnp.all(jnp.isfinite(stress), axis=(-2, -1))
    s = jnp.where(finite[..., None, None], stress, 0.0)
    s = s - jnp.trace(s, axis1=-2, axis2=-1)[..., None, None] / 3.0 * jnp.eye(3, dtype=s.dtype)
    q = 1.5 * jnp.sum(s * s, axis=(-2, -1))
    nonzero = q > 0
    root = jnp.where(nonzero, jnp.sqrt(jnp.where(nonzero, q, 1.0)), 0.0)
    return jnp.where(finite, root, jnp.inf)


def element_von_mises(
    positions: Float[Array, "n_vertices 3"], geometry: ReferenceGeometry, material: MooneyRivlin
) -> Float[Array, " n_elements"]:
    """Per-tetrahedron von Mises stress, (n_tets,) [Pa]."""
    return von_mises(element_cauchy_stress(positions, geometry, material))


def cell_stress(
    positions: jax.Array,
    geometry: ReferenceGeometry,
    material: MooneyRivlin,
    weighting: Literal["reference", "current"] = "reference",
) -> jax.Array:
    """Volume-weighted cell stress σ_cell = Σ_t V_t σ_vM,t / Σ_t V_t [Pa] (thesis (4.4)).

    ``weighting="reference"`` (default) uses the undeformed volumes V0 (pub3 L10398), ``"current"`` the
    deformed ones; they differ by < 1 % up to a compression δ = 0.5 (spec §1.5). ``inf`` if any element is
    inverted.
    """
    vm = element_von_mises(positions, geometry, material)
    if weighting == "reference":
        weights = geometry.volume
    elif weighting == "current":
        weights = element_volumes(positions, geometry)
    else:
        raise ValueError(f"cell_stress: weighting must be 'reference' or 'current', got {weighting!r}")
    return jnp.sum(weights * vm) / jnp.sum(weights)


# --------------------------------------------------------------------------------------------------------
# mesh state
# --------------------------------------------------------------------------------------------------------


def jacobians(
    positions: Float[Array, "n_vertices 3"], geometry: ReferenceGeometry
) -> Float[Array, " n_elements"]:
    """J = det F = V/V0 of every tetrahedron, (n_tets,)."""
    return _det3(deformation_gradient(positions, geometry))


def inverted_elements(
    positions: Float[Array, "n_vertices 3"], geometry: ReferenceGeometry
) -> Bool[Array, " n_elements"]:
    """Boolean mask (n_tets,) of inverted or collapsed tetrahedra (J <= :data:`COLLAPSED_JACOBIAN` ≈ 0)."""
    return ~_safe_jacobian(jacobians(positions, geometry))[0]


class MeshState(NamedTuple):
    """Inversion report of a deformed mesh."""

    n_inverted: jax.Array  # number of tetrahedra with J <= COLLAPSED_JACOBIAN ≈ 0
    min_jacobian: jax.Array  # smallest J
    worst_element: jax.Array  # index of the tetrahedron with the smallest J
    inverted: jax.Array  # (n_tets,) bool mask


def check_mesh_state(
    positions: Float[Array, "n_vertices 3"], geometry: ReferenceGeometry, *, throw: bool = False
) -> MeshState:
    """Report inverted tetrahedra; with ``throw=True`` raise if there are any.

    With concrete input the error is a ``ValueError`` naming the number of inverted elements, the worst
    element index and its J; under ``jit`` it is an ``equinox.error_if`` runtime error.
    """
    J = jacobians(positions, geometry)
    inverted = ~_safe_jacobian(J)[0]
    state = MeshState(jnp.sum(inverted), jnp.min(J), jnp.argmin(J), inverted)
    if throw:
        if is_concrete(J):
            if int(state.n_inverted) > 0:
                idx = np.flatnonzero(np.asarray(inverted))
                raise ValueError(
                    f"check_mesh_state: {idx.size} inverted tetrahedra (J = det F <= 0; valid range J > {COLLAPSED_JACOBIAN:g}): "
                    f"element {int(state.worst_element)} has J = {float(state.min_jacobian):.6g}; first indices "
                    f"{idx[:10].tolist()}"
                )
        else:
            J_checked = eqx.error_if(J, jnp.any(inverted), "check_mesh_state: inverted tetrahedra (J <= 0)")
            state = state._replace(min_jacobian=jnp.min(J_checked))
    return state


# --------------------------------------------------------------------------------------------------------
# volumes and deformation measures
# --------------------------------------------------------------------------------------------------------


def element_volumes(
    positions: Float[Array, "n_vertices 3"], geometry: ReferenceGeometry
) -> Float[Array, " n_elements"]:
    """Current signed volumes V_t = J_t V0_t of every tetrahedron, (n_tets,) [m³]."""
    return geometry.volume * jacobians(positions, geometry)


def volume(positions: Float[Array, "n_vertices 3"], geometry: ReferenceGeometry) -> Float[Array, ""]:
    """Current mesh volume Σ_t V_t [m³]."""
    return jnp.sum(element_volumes(positions, geometry))


def inertia_tensor(
    positions: Float[Array, "n_vertices 3"], geometry: ReferenceGeometry
) -> tuple[Float[Array, "3 3"], Float[Array, " 3"]]:
    """(Θ, M): point-mass inertia tensor of unit density about the centre of mass (pub2 eq 25) and the mass.

    ``Θ_ij = Σ_l V_l (r_k r_k δ_ij − r_i r_j)`` with r the centroid of tetrahedron l relative to the centre
    of mass Σ V_l c_l / Σ V_l (needed for translation invariance; spec §3.1) and V_l the current volume.
    """
    y = jnp.asarray(positions)[geometry.tetrahedra]
    centroid = jnp.mean(y, axis=1)
    vol = element_volumes(positions, geometry)
    mass = jnp.sum(vol)
    com = jnp.sum(vol[:, None] * centroid, axis=0) / mass
    r = centroid - com
    second = jnp.einsum("l,li,lj->ij", vol, r, r)
    theta = jnp.trace(second) * jnp.eye(3, dtype=second.dtype) - second
    return theta, mass


def semi_axes(positions: Float[Array, "n_vertices 3"], geometry: ReferenceGeometry) -> Float[Array, " 3"]:
    """Semi-axes (a1 <= a2 <= a3) [m] of the ellipsoid with the same inertia (pub2 eq 26 with the square root
    restored, spec §3.1/§10.3): a_i = sqrt(5/(2M) (θ_j + θ_k − θ_i))."""
    theta, mass = inertia_tensor(positions, geometry)
    t = jnp.linalg.eigvalsh(theta)  # ascending θ: the largest moment belongs to the smallest axis
    sq = 5.0 / (2.0 * mass) * (jnp.sum(t) - 2.0 * t)  # a² for θ ascending -> a descending
    sq = sq[::-1]
    positive = sq > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, sq, 1.0)), 0.0)


def taylor_deformation(
    positions: Float[Array, "n_vertices 3"], geometry: ReferenceGeometry
) -> Float[Array, ""]:
    """Taylor deformation D = (a3 − a1)/(a3 + a1) of the inertia ellipsoid (pub2 eqs 23–26, spec §3.1)."""
    a = semi_axes(positions, geometry)
    return (a[2] - a[0]) / (a[2] + a[0])


def max_diameter(positions: Float[Array, "n_vertices 3"], geometry: ReferenceGeometry) -> Float[Array, ""]:
    """Largest distance between two surface vertices d_max [m] (spec §3.2)."""
    p = jnp.asarray(positions)[geometry.surface_vertices]
    sq = jnp.sum((p[:, None, :] - p[None, :, :]) ** 2, axis=-1)
    best = jnp.max(sq)
    return jnp.sqrt(jnp.where(best > 0, best, 1.0)) * (best > 0)


def net_strain(
    positions: Float[Array, "n_vertices 3"], geometry: ReferenceGeometry, reference_diameter
) -> Float[Array, ""]:
    """Net strain Δε = (d_max − d_ref)/d_ref (pub2 eq 29) with d_ref = 2R the reference diameter [m]."""
    check_value("net_strain", "reference_diameter", reference_diameter, low=0.0, low_open=True, unit="m")
    d_ref = _as_float(reference_diameter)
    return (max_diameter(positions, geometry) - d_ref) / d_ref


def extents(positions: Float[Array, "n_vertices 3"], geometry: ReferenceGeometry) -> Float[Array, " 3"]:
    """Axis-aligned extents (max − min of the vertex coordinates along x, y, z), (3,) [m]."""
    p = jnp.asarray(positions)
    return jnp.max(p, axis=0) - jnp.min(p, axis=0)


def bullet_strains(
    positions: jax.Array, geometry: ReferenceGeometry, reference_radius, axis: int = 0
) -> tuple[jax.Array, jax.Array]:
    """pub4 eq 7 shape ratios (ε_x, ε_r) = (l_x/(2R), l_r/(2R)) for flow along ``axis``.

    l_x is the extent along ``axis``; l_r the larger of the two transverse extents. These are ratios, not
    strains (1 for the undeformed sphere; pub4 Fig 7 reports ε_x < 1 and ε_r > 1 on the channel axis).
    """
    if axis not in (0, 1, 2):
        raise ValueError(f"bullet_strains: 'axis' must be 0, 1 or 2, got {axis!r}")
    check_value("bullet_strains", "reference_radius", reference_radius, low=0.0, low_open=True, unit="m")
    ext = extents(positions, geometry)
    others = [i for i in range(3) if i != axis]
    d_ref = 2.0 * _as_float(reference_radius)
    return ext[axis] / d_ref, jnp.maximum(ext[others[0]], ext[others[1]]) / d_ref


def compression_ratio(gap, radius) -> jax.Array:
    """Compression δ = (2R − h_gap)/(2R) of a cell of radius R between plates a gap h_gap apart (pub2 L9359)."""
    return (2.0 * _as_float(radius) - _as_float(gap)) / (2.0 * _as_float(radius))


# --------------------------------------------------------------------------------------------------------
# homogeneous equivalent (pub4)
# --------------------------------------------------------------------------------------------------------


def per_region(geometry: ReferenceGeometry, values_by_region) -> jax.Array:
    """Per-tetrahedron array from one value per region, e.g. ``per_region(g, (E_c, E_n))`` for a nucleus cell."""
    values = _as_float(values_by_region)
    n_regions = int(np.max(np.asarray(geometry.region))) + 1 if is_concrete(geometry.region) else None
    if n_regions is not None and values.shape[0] < n_regions:
        raise ValueError(
            f"per_region: got {values.shape[0]} values but the mesh has regions 0..{n_regions - 1}"
        )
    return values[geometry.region]


def homogeneous_equivalent_modulus(geometry: ReferenceGeometry, E_per_element) -> jax.Array:
    """Volume-averaged modulus E_eff = Σ_i V_i E_i / Σ_i V_i [Pa] (pub4 eq 3), with the reference volumes."""
    E = jnp.broadcast_to(_as_float(E_per_element), geometry.volume.shape)
    return jnp.sum(geometry.volume * E) / jnp.sum(geometry.volume)


def nucleus_equivalent_modulus(E_shell, stiffness_ratio, radius_ratio) -> jax.Array:
    """E_eff = [1 + (γ − 1) λ³] E_c (pub4 eq 2) for a nucleus of radius λR and modulus γ E_c [Pa]."""
    check_value("nucleus_equivalent_modulus", "E_shell", E_shell, low=0.0, low_open=True, unit="Pa")
    check_value("nucleus_equivalent_modulus", "stiffness_ratio", stiffness_ratio, low=0.0)
    check_value("nucleus_equivalent_modulus", "radius_ratio", radius_ratio, low=0.0, high=1.0)
    lam = _as_float(radius_ratio)
    return (1.0 + (_as_float(stiffness_ratio) - 1.0) * lam**3) * _as_float(E_shell)
