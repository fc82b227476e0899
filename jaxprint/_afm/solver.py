"""Static equilibrium of a meshed hyperelastic cell under frictionless contact (internals of :mod:`jaxprint.afm`).

The problem (spec §4.4, static formulation): minimise the elastic energy ``W(Y) = Σ_t V0_t U(F_t)`` over the
vertex positions Y subject to hard, frictionless obstacles,

* box bounds on z: a fixed bottom plate ``y_z >= z_bottom`` and, for parallel-plate compression, a moving top
  plate ``y_z <= z_top``;
* for colloidal-probe indentation a rigid sphere, ``|y − c| >= R_p`` for every surface vertex;
* a few pinned coordinates (:func:`anchors`) that remove the rigid motions the frictionless contact leaves free
  and the mesh-broken rolling symmetry of a sphere.

The method is a projected Newton method for bound constraints (Bertsekas 1982): at each iterate the vertices on
an obstacle whose elastic force pushes them into it are *active* (their normal coordinate is held: z for a
plate; for the probe a stiff normal spring in the Newton matrix, not in the energy, keeps the step in the
tangent plane), the others are free. The step solves ``H_ff d = −g_f`` with the exact Hessian (per-tetrahedron
12×12 blocks from ``jax.hessian`` of :func:`jaxprint.hyperelastic.energy_density`, summed into a fixed sparse
pattern) by a sparse LU (SuperLU in symmetric mode with a block minimum-degree ordering of the vertex graph,
computed once per mesh); a projected backtracking line search on W follows (the trial is projected onto the
obstacles; steps that invert an element have W = inf and are rejected). A factorisation is reused for further
(chord) steps while the active set is unchanged and the residual keeps falling by 4× per step. When the exact
Hessian is not positive definite (its symmetric-mode LU has a non-positive pivot), the projected-Newton
Hessian (element blocks of ∂²U/∂F² projected onto the PSD cone, Teran et al. 2005) is used for that step.
Load steps start from the tangent predictor ``dY = −H_ff⁻¹ (H_fa dY_a + ∂g/∂λ dλ)`` of the last
factorisation.

All quantities are dimensionless here (lengths in units of the cell radius, moduli in units of a reference E);
:mod:`jaxprint.afm` scales in and out. Needs float64.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .. import hyperelastic
from ..mesh import ReferenceGeometry

#: Armijo constant of the line search, and its largest number of step halvings.
ARMIJO = 1e-4
MAX_HALVINGS = 40
#: A factorisation is reused for a chord step while the last step cut the residual by at least this factor.
CHORD_CONTRACTION = 0.25
#: Levenberg shift (times the median Hessian diagonal) tried first if a projected Hessian fails to factorise
#: (it is positive semi-definite, so only round-off needs covering).
FIRST_SHIFT = 1e-8
DEBUG = False


# --------------------------------------------------------------------------------------------------------
# jitted kernels (geometry and material are arguments, never closed over)
# --------------------------------------------------------------------------------------------------------


@jax.jit
def energy(positions, geometry, material):
    """W(Y) (``+inf`` when an element is inverted)."""
    return hyperelastic.total_energy(positions, geometry, material)


@jax.jit
def gradient(positions, geometry, material):
    """∂W/∂Y, (n_vertices, 3)."""
    return jax.grad(hyperelastic.total_energy)(positions, geometry, material)


def _material_axes(material, n_tets: int):
    """vmap axes of the material leaves: 0 for per-element arrays, None for scalars."""
    return jax.tree_util.tree_map(lambda leaf: 0 if jnp.ndim(leaf) == 1 else None, material)


def _shape_gradients(geometry: ReferenceGeometry) -> jax.Array:
    """∂N_a/∂x_j per tetrahedron, (n_tets, 4, 3): rows of Dm⁻¹ for a = 1..3 and minus their sum for a = 4."""
    b = geometry.inverse_shape
    return jnp.concatenate([b, -jnp.sum(b, axis=1, keepdims=True)], axis=1)


@functools.partial(jax.jit, static_argnames=("n_entries", "project"))
def assembled_hessian(positions, geometry, material, entry, n_entries: int, project: bool = False):
    """CSR data of the global Hessian: the element Hessians summed into the slots ``entry`` (segment sum)."""
    h = element_hessians(positions, geometry, material, project)
    return jax.ops.segment_sum(h.reshape(-1), entry, num_segments=n_entries)


def element_hessians(positions, geometry, material, project: bool = False):
    """Per-tetrahedron Hessians ∂²(V0 U)/∂y_a∂y_b, (n_tets, 12, 12) (vertex-major, xyz-minor).

    ``V0 Gᵀ (∂²U/∂F²) G`` with G = ∂F/∂y; with ``project`` the 9×9 ∂²U/∂F² is first projected onto the
    positive semi-definite cone (negative eigenvalues set to 0), which makes every element block, and so the
    anchored global matrix, positive (semi-)definite: the "projected Newton" Hessian of Teran et al. (2005).
    """
    F = hyperelastic.deformation_gradient(positions, geometry).reshape(-1, 9)
    axes = _material_axes(material, F.shape[0])

    def density(f, mat):
        return hyperelastic.energy_density(mat, f.reshape(3, 3))

    d2u = jax.vmap(jax.hessian(density), in_axes=(0, axes))(F, material)
    if project:
        d2u = 0.5 * (d2u + jnp.swapaxes(d2u, -1, -2))
        values, vectors = jnp.linalg.eigh(d2u)
        d2u = jnp.einsum("eik,ek,ejk->eij", vectors, jnp.maximum(values, 0.0), vectors)
    d2u = d2u.reshape(-1, 3, 3, 3, 3)
    dn = _shape_gradients(geometry)
    h = jnp.einsum("e,eijkl,eaj,ebl->eaibk", geometry.volume, d2u, dn, dn)
    return h.reshape(-1, 12, 12)


# --------------------------------------------------------------------------------------------------------
# sparse structure (computed once per mesh)
# --------------------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, eq=False)
class SparsePattern:
    """The sparsity pattern of the stiffness matrix of one mesh and the maps that fill it.

    ``entry`` sends each of the n_tets·144 element-Hessian entries to its slot in the CSR ``data`` array;
    ``diagonal_block`` (n_vertices, 3, 3) gives the slots of each vertex's own 3×3 block; the LU works on the
    matrix permuted by ``permutation`` (a block minimum-degree ordering), stored as ``csc_*`` arrays.
    """

    n_dof: int
    row: np.ndarray
    col: np.ndarray
    indptr: np.ndarray
    entry: np.ndarray
    diagonal: np.ndarray  # bool mask of the diagonal slots
    diagonal_block: np.ndarray
    permutation: np.ndarray  # new dof i is old dof permutation[i]
    csc_order: np.ndarray  # data slots in the order of the permuted CSC matrix
    csc_indices: np.ndarray
    csc_indptr: np.ndarray


def sparse_pattern(tetrahedra: np.ndarray, n_vertices: int) -> SparsePattern:
    tets = np.asarray(tetrahedra, np.int64)
    n_dof = 3 * n_vertices
    dofs = (3 * tets[:, :, None] + np.arange(3)).reshape(-1, 12)
    rows = np.repeat(dofs, 12, axis=1).ravel()
    cols = np.tile(dofs, (1, 12)).ravel()
    keys, entry = np.unique(rows * n_dof + cols, return_inverse=True)
    row, col = keys // n_dof, keys % n_dof
    indptr = np.searchsorted(row, np.arange(n_dof + 1)).astype(np.int64)
    v = np.arange(n_vertices)
    block_keys = (3 * v[:, None, None] + np.arange(3)[None, :, None]) * n_dof + (
        3 * v[:, None, None] + np.arange(3)[None, None, :]
    )
    diagonal_block = np.searchsorted(keys, block_keys)

    # ordering: minimum degree on the vertex graph, expanded to 3×3 blocks (keeps supernodes intact)
    pairs = np.concatenate([tets[:, [i, j]] for i in range(4) for j in range(4)])
    graph = sp.csc_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n_vertices, n_vertices))
    graph.sum_duplicates()
    graph.data[:] = -1.0
    graph = graph + sp.diags(np.full(n_vertices, float(n_vertices)))
    column_order = spla.splu(
        graph.tocsc(), permc_spec="MMD_AT_PLUS_A", options={"SymmetricMode": True}, diag_pivot_thresh=0.0
    ).perm_c
    vertex_order = np.argsort(column_order)
    permutation = (3 * vertex_order[:, None] + np.arange(3)).ravel()
    inverse = np.empty(n_dof, np.int64)
    inverse[permutation] = np.arange(n_dof)
    new_row, new_col = inverse[row], inverse[col]
    csc_order = np.lexsort((new_row, new_col))
    csc_indptr = np.searchsorted(new_col[csc_order], np.arange(n_dof + 1)).astype(np.int64)
    return SparsePattern(
        n_dof=n_dof,
        row=row,
        col=col,
        indptr=indptr,
        entry=entry.astype(np.int64),
        diagonal=row == col,
        diagonal_block=diagonal_block,
        permutation=permutation,
        csc_order=csc_order,
        csc_indices=new_row[csc_order].astype(np.int32),
        csc_indptr=csc_indptr,
    )


class Factorisation(NamedTuple):
    lu: object
    fixed: np.ndarray
    shift: float


def try_factorise(pattern: SparsePattern, data: np.ndarray, fixed: np.ndarray, shift: float):
    """LU of the stiffness matrix with the ``fixed`` dofs replaced by identity rows/columns and ``shift`` ×
    median diagonal added, or ``None`` if it is not positive definite (a negative or zero pivot of the
    symmetric-mode factorisation, which pivots on the diagonal only)."""
    base = np.where(fixed[pattern.row] | fixed[pattern.col], 0.0, data)
    scale = float(np.median(np.abs(data[pattern.diagonal])))
    base[pattern.diagonal] += shift * scale
    base[pattern.diagonal & fixed[pattern.row]] = scale
    matrix = sp.csc_matrix(
        (base[pattern.csc_order], pattern.csc_indices, pattern.csc_indptr),
        shape=(pattern.n_dof, pattern.n_dof),
    )
    try:
        lu = spla.splu(matrix, permc_spec="NATURAL", options={"SymmetricMode": True}, diag_pivot_thresh=0.0)
    except RuntimeError:  # exactly singular
        return None
    if not (np.all(lu.perm_r == np.arange(pattern.n_dof)) and np.all(lu.U.diagonal() > 0.0)):
        return None
    return Factorisation(lu, fixed.copy(), shift)


def lu_solve(pattern: SparsePattern, factorisation: Factorisation, rhs: np.ndarray) -> np.ndarray:
    x = np.empty(pattern.n_dof)
    x[pattern.permutation] = factorisation.lu.solve(rhs[pattern.permutation])
    x[factorisation.fixed] = 0.0
    return x


# --------------------------------------------------------------------------------------------------------
# contact: plates (box bounds on z) and a spherical probe (|y − c| >= R_p), all hard and frictionless
# --------------------------------------------------------------------------------------------------------

#: Tolerance of "on the probe surface" (unit scale): vertices projected onto the sphere sit there to round-off.
ON_SPHERE = 1e-12


class Active(NamedTuple):
    """Active contacts: vertices on the bottom plate, on the top plate, on the probe (pushed into them), and
    the outward unit normals of the probe at its active vertices ((n_vertices, 3), zero elsewhere)."""

    bottom: np.ndarray
    top: np.ndarray
    probe: np.ndarray
    normal: np.ndarray

    def same(self, other: Active | None) -> bool:
        return (
            other is not None
            and np.array_equal(self.bottom, other.bottom)
            and np.array_equal(self.top, other.top)
            and np.array_equal(self.probe, other.probe)
        )


@dataclasses.dataclass
class Contact:
    """Obstacles of one load step (dimensionless units): a fixed plate at ``z_bottom``, optionally a top plate
    at ``z_top`` and a rigid sphere of radius ``probe_radius`` centred at ``probe_center`` (checked against the
    ``surface`` vertices)."""

    z_bottom: float
    z_top: float | None = None
    probe_center: np.ndarray | None = None
    probe_radius: float = 0.0
    surface: np.ndarray | None = None

    def _radial(self, positions):
        r = positions[self.surface] - self.probe_center
        return r, np.linalg.norm(r, axis=1)

    def project(self, positions: np.ndarray, keep: np.ndarray | None = None) -> np.ndarray:
        """The nearest admissible positions: z clipped to the plates, vertices inside the probe moved radially
        onto its surface; ``keep`` (bool over vertices) are put onto the probe surface from either side (the
        active probe contacts stay on the constraint surface during a step)."""
        positions = np.array(positions, np.float64)
        upper = np.inf if self.z_top is None else self.z_top
        positions[:, 2] = np.clip(positions[:, 2], self.z_bottom, upper)
        if self.probe_center is not None:
            r, d = self._radial(positions)
            move = d < self.probe_radius
            if keep is not None:
                move |= keep[self.surface]
            if np.any(move):
                positions[self.surface[move]] = (
                    self.probe_center + r[move] * (self.probe_radius / d[move])[:, None]
                )
        return positions

    def active(self, positions: np.ndarray, grad: np.ndarray) -> Active:
        """Contacts whose obstacle carries load: on it, with the elastic force pushing into it."""
        z, gz = positions[:, 2], grad[:, 2]
        bottom = (z <= self.z_bottom) & (gz > 0.0)
        top = np.zeros_like(bottom) if self.z_top is None else (z >= self.z_top) & (gz < 0.0)
        probe = np.zeros_like(bottom)
        normal = np.zeros_like(positions)
        if self.probe_center is not None:
            r, d = self._radial(positions)
            n = r / d[:, None]
            on = (d <= self.probe_radius + ON_SPHERE) & (np.einsum("ij,ij->i", grad[self.surface], n) > 0.0)
            probe[self.surface[on]] = True
            normal[self.surface[on]] = n[on]
        return Active(bottom, top, probe, normal)

    def probe_force(self, grad: np.ndarray, active: Active) -> float:
        """Upward force on the probe: Σ λ_i (−n_z,i) with the contact pressures λ_i = g_i·n_i >= 0."""
        pressure = np.einsum("ij,ij->i", grad[active.probe], active.normal[active.probe])
        return float(np.sum(pressure * -active.normal[active.probe, 2]))


# --------------------------------------------------------------------------------------------------------
# Newton solver
# --------------------------------------------------------------------------------------------------------

#: Stiffness (times the median Hessian diagonal) of the normal springs that hold active probe contacts on
#: the tangent plane in the Newton system (not in the energy): the normal step component is ~1e-8 of the rest
#: and is removed by the projection onto the sphere.
NORMAL_SPRING = 1e8


class SolveStats(NamedTuple):
    converged: bool
    iterations: int
    factorisations: int
    residual: float
    message: str


class Solver:
    """Projected Newton solver for one mesh and material (state: the last factorisation, for reuse)."""

    def __init__(self, geometry: ReferenceGeometry, material, anchored: np.ndarray, tolerance: float):
        self.geometry = geometry
        self.material = material
        self.pattern = sparse_pattern(np.asarray(geometry.tetrahedra), geometry.n_vertices)
        self.entry = jnp.asarray(self.pattern.entry, jnp.int32)
        self.anchored = anchored  # bool (n_dof,): pinned coordinates
        self.tolerance = tolerance
        self.factorisation: Factorisation | None = None
        self.factorised_active: Active | None = None
        self.hessian_data: np.ndarray | None = None
        self.spring = 0.0
        self.projected = 0  # number of projected-Newton factorisations (diagnostics)

    def energy(self, positions: np.ndarray) -> float:
        return float(energy(jnp.asarray(positions), self.geometry, self.material))

    def gradient(self, positions: np.ndarray) -> np.ndarray:
        return np.asarray(gradient(jnp.asarray(positions), self.geometry, self.material))

    def hessian(self, positions: np.ndarray, project: bool = False) -> np.ndarray:
        return np.array(
            assembled_hessian(
                jnp.asarray(positions),
                self.geometry,
                self.material,
                self.entry,
                len(self.pattern.row),
                project,
            )
        )

    def fixed_mask(self, active: Active) -> np.ndarray:
        fixed = self.anchored.copy()
        fixed[2::3] |= active.bottom | active.top
        return fixed

    def free_gradient(self, g: np.ndarray, active: Active, fixed: np.ndarray) -> np.ndarray:
        """g with the components carried by the obstacles and the pins removed (the residual), (n_dof,)."""
        g = g.copy()
        pinned = fixed.reshape(-1, 3)
        for v in np.flatnonzero(active.probe):
            # remove the part of g_v in the span of the probe normal and of the vertex's pinned axes
            directions = np.vstack([active.normal[v], np.eye(3)[pinned[v]]]).T
            q, r = np.linalg.qr(directions)
            q = q[:, np.abs(np.diag(r)) > 1e-12]
            g[v] -= q @ (q.T @ g[v])
        return np.where(fixed, 0.0, g.ravel())

    def _with_springs(self, data: np.ndarray, active: Active) -> np.ndarray:
        if not np.any(active.probe):
            return data
        data = data.copy()
        n = active.normal[active.probe]
        blocks = self.spring * n[:, :, None] * n[:, None, :]
        np.add.at(data, self.pattern.diagonal_block[active.probe].ravel(), blocks.ravel())
        return data

    def refactor(self, positions: np.ndarray, active: Active, fixed: np.ndarray) -> int:
        """Assemble and factorise the Hessian at ``positions``; returns the number of LU factorisations.

        The exact Hessian first; if it is not positive definite on the free dofs, the projected-Newton Hessian
        (element blocks projected onto the PSD cone, :func:`element_hessians`), which is, up to round-off
        (a tiny Levenberg shift covers that)."""
        data = self.hessian(positions)
        self.spring = NORMAL_SPRING * float(np.median(np.abs(data[self.pattern.diagonal])))
        self.hessian_data = self._with_springs(data, active)
        factorisation = try_factorise(self.pattern, self.hessian_data, fixed, 0.0)
        tries = 1
        if factorisation is None:
            self.hessian_data = self._with_springs(self.hessian(positions, project=True), active)
            shift = 0.0
            while factorisation is None:
                factorisation = try_factorise(self.pattern, self.hessian_data, fixed, shift)
                tries += 1
                shift = max(10.0 * shift, FIRST_SHIFT)
                if tries > 12:
                    raise RuntimeError("the projected stiffness matrix could not be factorised")
            self.projected += 1
        self.factorisation = factorisation
        self.factorised_active = active
        return tries

    def predictor(
        self, positions: np.ndarray, prescribed: np.ndarray, probe_motion=None
    ) -> np.ndarray | None:
        """Tangent step for a load increment from the last factorisation (``None`` without one).

        ``prescribed`` (n_dof,): displacements of the fixed dofs (the top plate's motion); ``probe_motion``
        (3,): displacement of the probe, which drags its active contacts through their normal springs."""
        if self.factorisation is None:
            return None
        matrix = sp.csr_matrix(
            (self.hessian_data, self.pattern.col, self.pattern.indptr), shape=(self.pattern.n_dof,) * 2
        )
        rhs = -(matrix @ prescribed)
        active = self.factorised_active
        if probe_motion is not None and np.any(active.probe):
            n = active.normal[active.probe]
            push = np.zeros_like(positions)
            push[active.probe] = self.spring * (n @ np.asarray(probe_motion))[:, None] * n
            rhs += push.ravel()
        rhs[self.factorisation.fixed] = 0.0
        step = lu_solve(self.pattern, self.factorisation, rhs) + prescribed
        return positions + step.reshape(-1, 3)

    def solve(self, positions: np.ndarray, contact: Contact, max_iterations: int):
        """Equilibrium from ``positions``: (positions, gradient, Active, SolveStats)."""
        positions = contact.project(positions)
        w0 = self.energy(positions)
        if not math.isfinite(w0):
            stats = SolveStats(False, 0, 0, math.inf, "the starting state has inverted elements")
            return positions, None, None, stats
        factorisations = 0
        previous_residual = 0.0  # residual before the last step if that was a full step, else 0 (no reuse)
        residual = math.inf
        g, active = None, None
        for iteration in range(max_iterations + 1):
            g = self.gradient(positions)
            active = contact.active(positions, g)
            fixed = self.fixed_mask(active)
            g_free = self.free_gradient(g, active, fixed)
            residual = float(np.max(np.abs(g_free)))
            if residual <= self.tolerance:
                return (
                    positions,
                    g,
                    active,
                    SolveStats(True, iteration, factorisations, residual, "converged"),
                )
            if iteration == max_iterations:
                break
            reuse = (
                self.factorisation is not None
                and residual < CHORD_CONTRACTION * previous_residual
                and np.array_equal(fixed, self.factorisation.fixed)
                and active.same(self.factorised_active)
            )
            if not reuse:
                try:
                    factorisations += self.refactor(positions, active, fixed)
                except RuntimeError as error:
                    return (
                        positions,
                        g,
                        active,
                        SolveStats(False, iteration, factorisations, residual, str(error)),
                    )
            if DEBUG:
                print(
                    f"    it {iteration} res {residual:.2e} ratio {residual / max(previous_residual, 1e-300):.2g} "
                    f"reuse {reuse} projected {self.projected} fixed {int(fixed.sum())} probe {int(active.probe.sum())}"
                )
            step = -lu_solve(self.pattern, self.factorisation, g_free)
            slope = float(g_free @ step)
            if not slope < 0.0:  # cannot happen with a positive definite factorisation; be safe
                step, slope = -g_free, -float(g_free @ g_free)
            step = step.reshape(-1, 3)
            alpha = 1.0
            for _ in range(MAX_HALVINGS):
                trial = contact.project(positions + alpha * step, keep=active.probe)
                w = self.energy(trial)
                if math.isfinite(w) and w <= w0 + ARMIJO * alpha * slope + 1e-13 * abs(w0):
                    break
                alpha *= 0.5
            else:
                return (
                    positions,
                    g,
                    active,
                    SolveStats(False, iteration, factorisations, residual, "line search failed"),
                )
            # a damped step says nothing about how well the factorisation still fits
            previous_residual = residual if alpha == 1.0 else 0.0
            positions, w0 = trial, w
        stats = SolveStats(
            False, max_iterations, factorisations, residual, f"no convergence in {max_iterations} iterations"
        )
        return positions, g, active, stats


def anchors(points: np.ndarray) -> np.ndarray:
    """Pinned coordinates (bool mask over the 3·n_vertices dofs) that fix the gauge of the frictionless problem.

    Frictionless plates leave the x, y translations and the rotation about z free; a sphere mesh can in
    addition *roll* (a rotation of the reference sphere is an exact symmetry of the continuum problem, broken
    only by the faceting of the mesh, so the discrete body drifts by degrees per load step along an almost
    zero-energy mode). Pinning x, y of the lowest and of the highest vertex (both near the axis) and x of the
    vertex farthest out along y removes all of these; their reactions, reported by the callers, measure how
    far from a true symmetry the pinned modes are.
    """
    points = np.asarray(points)
    n = points.shape[0]
    low = int(np.argmin(points[:, 2] + 1e-9 * np.hypot(points[:, 0], points[:, 1])))
    high = int(np.argmax(points[:, 2] - 1e-9 * np.hypot(points[:, 0], points[:, 1])))
    side = int(np.argmax(points[:, 1]))
    mask = np.zeros(3 * n, bool)
    mask[[3 * low, 3 * low + 1, 3 * high, 3 * high + 1, 3 * side]] = True
    return mask
