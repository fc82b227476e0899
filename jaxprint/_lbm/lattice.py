"""Lattice constants, the equilibrium, moments and the MRT moment basis (``docs/lbm.md`` §1–§2).

Velocity sets (Krüger et al., *The Lattice Boltzmann Method*, 2017, §3.4, Table 3.3):

* D3Q19: the rest vector (weight 1/3), the 6 face neighbours (1/18) and the 12 edge neighbours (1/36);
* D2Q9: the rest vector (4/9), 4 axis neighbours (1/9) and 4 diagonals (1/36).

All constants are static NumPy arrays: ``c`` (Q, D) integers, ``w`` (Q,), ``opposite`` (Q,) with
c[opposite[i]] = −c[i]. The lattice speed of sound is c_s² = ``CS2`` = 1/3 (lattice units, Δx = Δt = 1).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Literal

import jax.numpy as jnp
import numpy as np

__all__ = ["CS2", "Lattice", "D3Q19", "D2Q9", "lattice", "lattice_for_populations", "equilibrium"]

#: Lattice speed of sound squared, c_s² = 1/3 (Δx = Δt = 1).
CS2 = 1.0 / 3.0

LatticeName = Literal["D3Q19", "D2Q9"]


@dataclasses.dataclass(frozen=True, eq=False)
class Lattice:
    """A DdQq velocity set (static).

    Fields:
        name: ``"D3Q19"`` or ``"D2Q9"``.
        c: (Q, D) integer velocities.
        w: (Q,) weights, Σ w = 1, Σ w c c = c_s² I.
        opposite: (Q,) index of −c_i.
        moment_matrix: (Q, Q) orthogonal MRT basis M (rows are moments, ``docs/lbm.md`` §2.3).
        moment_names: the name of each row of M.
        moment_kind: the relaxation class of each row: ``"conserved"``, ``"bulk"``, ``"shear"``,
            ``"even_ghost"`` or ``"odd_ghost"``.
    """

    name: str
    c: np.ndarray
    w: np.ndarray
    opposite: np.ndarray
    moment_matrix: np.ndarray
    moment_names: tuple[str, ...]
    moment_kind: tuple[str, ...]

    @property
    def q(self) -> int:
        return self.c.shape[0]

    @property
    def dim(self) -> int:
        return self.c.shape[1]

    def __hash__(self) -> int:
        return hash(self.name)

    def __eq__(self, other) -> bool:
        return isinstance(other, Lattice) and other.name == self.name


def _opposite(c: np.ndarray) -> np.ndarray:
    return np.array([int(np.flatnonzero(np.all(c == -ci, axis=1))[0]) for ci in c])


def _d3q19() -> Lattice:
    c = [(0, 0, 0)]
    c += [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)]
    c += [(1, 1, 0), (-1, -1, 0), (1, -1, 0), (-1, 1, 0)]
    c += [(1, 0, 1), (-1, 0, -1), (1, 0, -1), (-1, 0, 1)]
    c += [(0, 1, 1), (0, -1, -1), (0, 1, -1), (0, -1, 1)]
    c = np.array(c, dtype=np.int64)
    w = np.array([1 / 3] + [1 / 18] * 6 + [1 / 36] * 12)
    x, y, z = (c[:, k].astype(float) for k in range(3))
    c2 = x * x + y * y + z * z
    # d'Humières et al., Phil. Trans. R. Soc. A 360 (2002) 437, eq. (2.9)/(A1): the 19 moments
    rows = [
        ("rho", np.ones(19), "conserved"),
        ("e", 19 * c2 - 30, "bulk"),
        ("epsilon", (21 * c2**2 - 53 * c2 + 24) / 2, "even_ghost"),
        ("j_x", x, "conserved"),
        ("q_x", (5 * c2 - 9) * x, "odd_ghost"),
        ("j_y", y, "conserved"),
        ("q_y", (5 * c2 - 9) * y, "odd_ghost"),
        ("j_z", z, "conserved"),
        ("q_z", (5 * c2 - 9) * z, "odd_ghost"),
        ("3p_xx", 3 * x * x - c2, "shear"),
        ("3pi_xx", (3 * c2 - 5) * (3 * x * x - c2), "even_ghost"),
        ("p_ww", y * y - z * z, "shear"),
        ("pi_ww", (3 * c2 - 5) * (y * y - z * z), "even_ghost"),
        ("p_xy", x * y, "shear"),
        ("p_yz", y * z, "shear"),
        ("p_xz", x * z, "shear"),
        ("m_x", (y * y - z * z) * x, "odd_ghost"),
        ("m_y", (z * z - x * x) * y, "odd_ghost"),
        ("m_z", (x * x - y * y) * z, "odd_ghost"),
    ]
    return Lattice(
        "D3Q19",
        c,
        w,
        _opposite(c),
        np.array([r[1] for r in rows]),
        tuple(r[0] for r in rows),
        tuple(r[2] for r in rows),
    )


def _d2q9() -> Lattice:
    c = np.array(
        [(0, 0), (1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (-1, -1), (1, -1), (-1, 1)], dtype=np.int64
    )
    w = np.array([4 / 9] + [1 / 9] * 4 + [1 / 36] * 4)
    x, y = c[:, 0].astype(float), c[:, 1].astype(float)
    c2 = x * x + y * y
    # Lallemand & Luo, Phys. Rev. E 61 (2000) 6546, eq. (7)
    rows = [
        ("rho", np.ones(9), "conserved"),
        ("e", 3 * c2 - 4, "bulk"),
        ("epsilon", (9 * c2**2 - 21 * c2 + 8) / 2, "even_ghost"),
        ("j_x", x, "conserved"),
        ("q_x", (3 * c2 - 5) * x, "odd_ghost"),
        ("j_y", y, "conserved"),
        ("q_y", (3 * c2 - 5) * y, "odd_ghost"),
        ("p_xx", x * x - y * y, "shear"),
        ("p_xy", x * y, "shear"),
    ]
    return Lattice(
        "D2Q9",
        c,
        w,
        _opposite(c),
        np.array([r[1] for r in rows]),
        tuple(r[0] for r in rows),
        tuple(r[2] for r in rows),
    )


D3Q19 = _d3q19()
D2Q9 = _d2q9()
_LATTICES = {"D3Q19": D3Q19, "D2Q9": D2Q9}


def lattice(name: str) -> Lattice:
    """The velocity set called ``name`` (``"D3Q19"`` or ``"D2Q9"``)."""
    if name not in _LATTICES:
        raise ValueError(f"lattice: unknown lattice {name!r}; valid: {', '.join(_LATTICES)}")
    return _LATTICES[name]


def lattice_for_populations(q: int) -> Lattice:
    """The lattice with ``q`` velocities (19 → D3Q19, 9 → D2Q9)."""
    for lat in _LATTICES.values():
        if lat.q == q:
            return lat
    raise ValueError(f"populations: the first axis must have 19 (D3Q19) or 9 (D2Q9) entries, got {q}")


def lattice_for_dimension(dim: int) -> Lattice:
    for lat in _LATTICES.values():
        if lat.dim == dim:
            return lat
    raise ValueError(f"velocity: the first axis must have 3 (D3Q19) or 2 (D2Q9) components, got {dim}")


@functools.lru_cache(maxsize=8)
def moment_norms(name: str) -> np.ndarray:
    """‖M_k‖² = Σ_i M_ki² of each MRT row (M Mᵀ is diagonal, so M⁻¹ = Mᵀ diag(1/‖M_k‖²))."""
    m = lattice(name).moment_matrix
    return np.sum(m * m, axis=1)


def c_dot(lat: Lattice, i: int, vector) -> jnp.ndarray:
    """c_i · v for a (D, ...) field v, with the integer components unrolled (no multiplications by 0 or ±1)."""
    total = None
    for a in range(lat.dim):
        ca = int(lat.c[i, a])
        if ca == 0:
            continue
        term = vector[a] if ca > 0 else -vector[a]
        total = term if total is None else total + term
    return jnp.zeros_like(vector[0]) if total is None else total


def equilibrium(rho: jnp.ndarray, u: jnp.ndarray, lat: Lattice | None = None) -> jnp.ndarray:
    """Second-order equilibrium f_i^eq = w_i ρ [1 + c_i·u/c_s² + (c_i·u)²/(2c_s⁴) − u²/(2c_s²)]
    (Krüger et al. 2017 eq. (3.54)); ``rho`` (...) and ``u`` (D, ...) give (Q, ...)."""
    lat = lattice_for_dimension(u.shape[0]) if lat is None else lat
    usq = sum(u[a] * u[a] for a in range(lat.dim))
    base = 1.0 - usq / (2.0 * CS2)
    out = []
    for i in range(lat.q):
        cu = c_dot(lat, i, u)
        out.append(float(lat.w[i]) * rho * (base + cu / CS2 + cu * cu / (2.0 * CS2 * CS2)))
    return jnp.stack(out)
