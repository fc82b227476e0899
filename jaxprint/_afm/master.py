"""Dimensionless master curves f_{w,ν}(δ) = F/(E R²) of parallel-plate compression (spec §9.5), cached on disk.

The force of a homogeneous Mooney–Rivlin sphere between frictionless plates is exactly ``F = E R² f_{w,ν}(δ)``
(the energy is linear in E, and R is the only length), so one table of simulated curves over a (ν, w, δ) grid
serves every fit of E. The table is interpolated smoothly (:func:`master_force`, differentiable with JAX):

* along δ, a monotone cubic Hermite (Fritsch–Carlson slopes) in (log δ, log f): f ~ δ^(3/2) at small δ is a
  straight line there, and log f is smooth where f turns up sharply; below the first node a power law with
  the first node's local exponent, zero for δ <= 0;
* along w, a cubic Hermite with Fritsch–Carlson slopes of the node values and of their δ-slopes (f is
  monotone in w, spec §9.5);
* along ν, the Lagrange polynomial through the ν nodes for three or fewer nodes; for four or more a cubic
  Hermite with Fritsch–Carlson slopes (as along w) of every node array, so a table over ν = 0.3 … 0.49 is
  not interpolated by a high-degree polynomial. At a node the interpolant returns that node's curve exactly.

The cached table (``jaxprint/data/afm_master_curves.npz``) is made by :func:`compute` through
``jaxprint afm master-curves --output FILE`` and records the mesh, the solver settings and a hash of both.
"""

from __future__ import annotations

import datetime
import hashlib
import json
import time
from importlib import resources
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._numerics import check_value

DATA_FILE = "afm_master_curves.npz"
#: Grid of the cached table: w = 0.25 … 1 every 0.25, ν = 0.48, δ every 0.025 up to 0.7. w = 0 is left out: on
#: this mesh its curve turns soft beyond δ ≈ 0.55 (below the w = 0.25 curve at 0.7; the spec's own w = 0 runs
#: did not converge there), which would make the table non-monotone in w (docs/afm.md).
DEFAULT_W = (0.25, 0.5, 0.75, 1.0)
DEFAULT_NU = (0.48,)
DEFAULT_DEFORMATION = tuple(np.round(np.arange(1, 29) * 0.025, 6))
DEFAULT_ELEMENT_SIZE = 0.15
#: from this many ν nodes on, ν is interpolated by cubic Hermite instead of the Lagrange polynomial
_HERMITE_NU_NODES = 4


class MasterCurves(NamedTuple):
    """A table of dimensionless compression curves and what made it.

    Attributes:
        nu: (n_nu,) Poisson ratios; w: (n_w,) Mooney–Rivlin ratios; deformation: (n_d,) δ nodes [-].
        force: (n_nu, n_w, n_d) f = F/(E R²) [-].
        cell_stress: (n_nu, n_w, n_d) σ_cell/E [-] (V0-weighted von Mises, thesis (4.4)).
        taylor_deformation, volume_ratio: (n_nu, n_w, n_d) D and V/V0 [-].
        metadata: dict with the mesh (element size, counts, hash), solver settings, version, date, timings.
    """

    nu: np.ndarray
    w: np.ndarray
    deformation: np.ndarray
    force: np.ndarray
    cell_stress: np.ndarray
    taylor_deformation: np.ndarray
    volume_ratio: np.ndarray
    metadata: dict

    @property
    def max_deformation(self) -> float:
        return float(self.deformation[-1])


def _mesh_hash(mesh) -> str:
    digest = hashlib.sha256()
    digest.update(np.ascontiguousarray(np.asarray(mesh.points, np.float64)).tobytes())
    digest.update(np.ascontiguousarray(np.asarray(mesh.tetrahedra, np.int64)).tobytes())
    return digest.hexdigest()[:16]


def compute(
    w=DEFAULT_W,
    nu=DEFAULT_NU,
    deformation=DEFAULT_DEFORMATION,
    element_size: float = DEFAULT_ELEMENT_SIZE,
    *,
    tolerance: float = 1e-9,
    progress=None,
) -> MasterCurves:
    """Simulate the table: one :func:`jaxprint.afm.compress` run per (ν, w) on ``mesh.default_sphere(h)``.

    ``progress(text)`` is called after each curve. Points beyond the last δ that converged for *every*
    (ν, w) are dropped from the table (the grid must be rectangular); the metadata lists them.
    """
    from .. import __version__, afm, hyperelastic, mesh

    w = np.asarray(w, np.float64)
    nu = np.asarray(nu, np.float64)
    deformation = np.asarray(deformation, np.float64)
    check_value("master_curves", "w", w, low=0.0, high=1.0)
    check_value("master_curves", "nu", nu, low=-1.0, high=0.5, low_open=True, high_open=True)
    if np.any(np.diff(w) <= 0) or np.any(np.diff(nu) <= 0) or np.any(np.diff(deformation) <= 0):
        raise ValueError("master_curves: w, nu and deformation must be strictly increasing")
    if len(w) < 2:
        raise ValueError(f"master_curves: need at least 2 values of w, got {len(w)}")
    cell = mesh.default_sphere(element_size)
    shape = (len(nu), len(w), len(deformation))
    tables = {name: np.full(shape, np.nan) for name in ("force", "stress", "taylor", "volume")}
    converged = np.zeros(shape, bool)
    seconds = np.zeros(shape[:2])
    clock = time.perf_counter()
    for k, nu_k in enumerate(nu):
        for i, w_i in enumerate(w):
            curve = afm.compress(
                cell,
                hyperelastic.MooneyRivlin(E=1.0, nu=float(nu_k), w=float(w_i)),
                deformation,
                max_step=float(np.min(np.diff(np.concatenate([[0.0], deformation])))),
                tolerance=tolerance,
                keep_positions=False,
            )
            tables["force"][k, i] = curve.dimensionless_force
            tables["stress"][k, i] = curve.cell_stress
            tables["taylor"][k, i] = curve.taylor_deformation
            tables["volume"][k, i] = curve.volume_ratio
            converged[k, i] = curve.converged
            seconds[k, i] = curve.seconds
            if progress is not None:
                progress(
                    f"nu = {nu_k:g}, w = {w_i:g}: {int(curve.converged.sum())}/{len(deformation)} points, "
                    f"{curve.seconds:.1f} s, {int(curve.factorisations.sum())} factorisations"
                )
    everywhere = np.all(converged, axis=(0, 1))
    keep = int(np.argmin(everywhere)) if not np.all(everywhere) else len(deformation)
    if keep < 2:
        raise RuntimeError("master_curves: fewer than 2 deformations converged for every (nu, w)")
    dropped = deformation[keep:].tolist()
    quality = mesh.quality(cell)
    metadata = {
        "description": "f = F/(E R^2) of parallel-plate compression of a Mooney-Rivlin sphere (jaxprint.afm)",
        "mesh": {
            "generator": "jaxprint.mesh.default_sphere",
            "element_size": float(element_size),
            "vertices": int(cell.n_vertices),
            "tetrahedra": int(cell.n_tetrahedra),
            "hash": _mesh_hash(cell),
            "min_quality": float(quality.min_quality) if hasattr(quality, "min_quality") else None,
        },
        "solver": {"method": "projected Newton, exact Hessian, sparse LU", "tolerance": tolerance},
        "dropped_deformations": dropped,
        "unconverged": int(np.sum(~converged)),
        "seconds_per_curve": seconds.ravel().tolist(),
        "total_seconds": time.perf_counter() - clock,
        "jaxprint_version": __version__,
        "jax_version": jax.__version__,
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }
    return MasterCurves(
        nu=nu,
        w=w,
        deformation=deformation[:keep],
        force=tables["force"][..., :keep],
        cell_stress=tables["stress"][..., :keep],
        taylor_deformation=tables["taylor"][..., :keep],
        volume_ratio=tables["volume"][..., :keep],
        metadata=metadata,
    )


def merge(tables) -> MasterCurves:
    """One table from several computed on the same ν and δ grids with different w (e.g. in parallel)."""
    tables = list(tables)
    first = tables[0]
    for t in tables[1:]:
        if not (
            np.array_equal(t.nu, first.nu)
            and np.array_equal(
                t.deformation[: len(first.deformation)], first.deformation[: len(t.deformation)]
            )
        ):
            raise ValueError("master_curves.merge: the tables have different nu or deformation grids")
    n = min(len(t.deformation) for t in tables)
    w = np.concatenate([t.w for t in tables])
    order = np.argsort(w)
    if np.any(np.diff(w[order]) <= 0):
        raise ValueError("master_curves.merge: repeated w values")
    fields = {}
    for name in ("force", "cell_stress", "taylor_deformation", "volume_ratio"):
        fields[name] = np.concatenate([getattr(t, name)[..., :n] for t in tables], axis=1)[:, order]
    metadata = dict(first.metadata)
    metadata["seconds_per_curve"] = [s for t in tables for s in t.metadata.get("seconds_per_curve", [])]
    metadata["total_seconds"] = sum(t.metadata.get("total_seconds", 0.0) for t in tables)
    metadata["merged_from"] = len(tables)
    return MasterCurves(
        nu=first.nu, w=w[order], deformation=first.deformation[:n], metadata=metadata, **fields
    )


def merge_nu(tables) -> MasterCurves:
    """One table from several computed on the same w and δ grids at different ν (e.g. one run per ν)."""
    tables = sorted(tables, key=lambda t: float(t.nu[0]))
    first = tables[0]
    for t in tables[1:]:
        same_w = t.w.shape == first.w.shape and np.allclose(t.w, first.w, rtol=1e-12, atol=0)
        same_d = t.deformation.shape == first.deformation.shape and np.allclose(
            t.deformation, first.deformation, rtol=1e-12, atol=0
        )  # grids made as k·step may differ from the rounded defaults in the last bit
        if not (same_w and same_d):
            raise ValueError("master_curves.merge_nu: the tables have different w or deformation grids")
    nu = np.concatenate([t.nu for t in tables])
    if np.any(np.diff(nu) <= 0):
        raise ValueError(f"master_curves.merge_nu: repeated nu values {nu}")
    fields = {
        name: np.concatenate([getattr(t, name) for t in tables], axis=0)
        for name in ("force", "cell_stress", "taylor_deformation", "volume_ratio")
    }
    metadata = dict(first.metadata)
    metadata["seconds_per_curve"] = [s for t in tables for s in t.metadata.get("seconds_per_curve", [])]
    metadata["total_seconds"] = sum(t.metadata.get("total_seconds", 0.0) for t in tables)
    metadata["merged_nu_from"] = [
        {"nu": [float(x) for x in t.nu], "date": t.metadata.get("date"), "mesh": t.metadata.get("mesh")}
        for t in tables
    ]
    return MasterCurves(nu=nu, w=first.w, deformation=first.deformation, metadata=metadata, **fields)


def save(path, curves: MasterCurves, *, force: bool = False) -> Path:
    """Write ``curves`` as an npz file (refuses to overwrite unless ``force``)."""
    from ..io import check_can_write

    path = check_can_write(path, overwrite=force)
    with open(path, "wb") as handle:  # np.savez would append ".npz" to another suffix
        np.savez_compressed(
            handle,
            nu=curves.nu,
            w=curves.w,
            deformation=curves.deformation,
            force=curves.force,
            cell_stress=curves.cell_stress,
            taylor_deformation=curves.taylor_deformation,
            volume_ratio=curves.volume_ratio,
            metadata=np.array(json.dumps(curves.metadata)),
        )
    return path


def load(path=None) -> MasterCurves:
    """Read a table written by :func:`save`; default: the cached ``jaxprint/data/afm_master_curves.npz``."""
    if path is None:
        source = resources.files("jaxprint") / "data" / DATA_FILE
        if not source.is_file():
            raise FileNotFoundError(
                f"the cached master curves jaxprint/data/{DATA_FILE} are missing; make them with "
                "'jaxprint afm master-curves --output jaxprint/data/afm_master_curves.npz'"
            )
        handle = source.open("rb")
    else:
        handle = open(path, "rb")  # noqa: SIM115 (closed below)
    with handle, np.load(handle, allow_pickle=False) as data:
        arrays = {
            name: np.asarray(data[name], np.float64) for name in MasterCurves._fields if name != "metadata"
        }
        metadata = json.loads(str(data["metadata"]))
    curves = MasterCurves(**arrays, metadata=metadata)
    if curves.force.shape != (len(curves.nu), len(curves.w), len(curves.deformation)):
        raise ValueError(
            f"master curves {path}: force table has shape {curves.force.shape}, inconsistent grid"
        )
    if not np.all(np.isfinite(curves.force)) or np.any(curves.force <= 0):
        raise ValueError(f"master curves {path}: the force table must be finite and positive")
    return curves


# --------------------------------------------------------------------------------------------------------
# interpolation
# --------------------------------------------------------------------------------------------------------


def _pchip_slopes(x: np.ndarray, y: np.ndarray, axis: int) -> np.ndarray:
    """Fritsch–Carlson (PCHIP) node slopes of y(x) along ``axis``: shape-preserving, no overshoot."""
    y = np.moveaxis(np.asarray(y, np.float64), axis, 0)
    x = np.asarray(x, np.float64)
    shape = (-1,) + (1,) * (y.ndim - 1)
    h = np.diff(x).reshape(shape)
    delta = np.diff(y, axis=0) / h
    m = np.zeros_like(y)
    if len(x) == 2:
        m[:] = delta[0]
        return np.moveaxis(m, 0, axis)
    w1 = 2 * h[1:] + h[:-1]
    w2 = h[1:] + 2 * h[:-1]
    same = delta[:-1] * delta[1:] > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        harmonic = (w1 + w2) / (w1 / delta[:-1] + w2 / delta[1:])
    m[1:-1] = np.where(same, harmonic, 0.0)
    # one-sided three-point ends, limited to keep monotonicity (as scipy's PchipInterpolator)
    for end, (h0, h1, d0, d1) in (
        (0, (h[0], h[1], delta[0], delta[1])),
        (-1, (h[-1], h[-2], delta[-1], delta[-2])),
    ):
        slope = ((2 * h0 + h1) * d0 - h0 * d1) / (h0 + h1)
        slope = np.where(np.sign(slope) != np.sign(d0), 0.0, slope)
        slope = np.where((np.sign(d0) != np.sign(d1)) & (np.abs(slope) > np.abs(3 * d0)), 3 * d0, slope)
        m[end] = slope
    return np.moveaxis(m, 0, axis)


class Interpolant(NamedTuple):
    """Node data of the smooth interpolant of a master-curve table (jax arrays; see the module docstring)."""

    nu: jax.Array
    w: jax.Array
    log_deformation: jax.Array
    value: jax.Array  # log f, (n_nu, n_w, n_d)
    slope: jax.Array  # d log f / d log δ at the nodes
    value_w: jax.Array  # ∂(log f)/∂w at the nodes
    slope_w: jax.Array  # ∂(slope)/∂w at the nodes
    # ∂/∂ν of value, slope, value_w, slope_w at the nodes (Fritsch–Carlson), for tables with >= 4 ν nodes
    nu_slopes: tuple | None = None


def interpolant(curves: MasterCurves) -> Interpolant:
    u = np.log(curves.deformation)
    v = np.log(curves.force)
    s = _pchip_slopes(u, v, axis=2)
    f64 = jnp.float64
    v_w = _pchip_slopes(curves.w, v, axis=1)
    s_w = _pchip_slopes(curves.w, s, axis=1)
    nu_slopes = None
    if len(curves.nu) >= _HERMITE_NU_NODES:
        nu_slopes = tuple(jnp.asarray(_pchip_slopes(curves.nu, a, axis=0), f64) for a in (v, s, v_w, s_w))
    return Interpolant(
        nu=jnp.asarray(curves.nu, f64),
        w=jnp.asarray(curves.w, f64),
        log_deformation=jnp.asarray(u, f64),
        value=jnp.asarray(v, f64),
        slope=jnp.asarray(s, f64),
        value_w=jnp.asarray(v_w, f64),
        slope_w=jnp.asarray(s_w, f64),
        nu_slopes=nu_slopes,
    )


def _hermite(t, h, y0, y1, m0, m1):
    """Cubic Hermite on one interval of length h at the fraction t ∈ [0, 1]."""
    t2, t3 = t * t, t * t * t
    return (
        (2 * t3 - 3 * t2 + 1) * y0 + (t3 - 2 * t2 + t) * h * m0 + (-2 * t3 + 3 * t2) * y1 + (t3 - t2) * h * m1
    )


def _interval(grid, x):
    i = jnp.clip(jnp.searchsorted(grid, x, side="right") - 1, 0, grid.shape[0] - 2)
    h = grid[i + 1] - grid[i]
    return i, h, (x - grid[i]) / h


def _lagrange_weights(nodes, x):
    n = nodes.shape[0]
    if n == 1:
        return jnp.ones(1, dtype=nodes.dtype)
    weights = []
    for k in range(n):
        others = [j for j in range(n) if j != k]
        weights.append(jnp.prod(jnp.stack([(x - nodes[j]) / (nodes[k] - nodes[j]) for j in others])))
    return jnp.stack(weights)


def _along_nu(table: Interpolant, nu):
    """The four node arrays (n_w, n_d) at Poisson ratio ``nu``."""
    arrays = (table.value, table.slope, table.value_w, table.slope_w)
    if table.nu_slopes is None:
        lam = _lagrange_weights(table.nu, nu)
        return tuple(jnp.tensordot(lam, a, axes=1) for a in arrays)
    k, h, t = _interval(table.nu, nu)
    return tuple(
        _hermite(t, h, a[k], a[k + 1], m[k], m[k + 1]) for a, m in zip(arrays, table.nu_slopes, strict=True)
    )


def master_force(table: Interpolant, deformation, w, nu) -> jax.Array:
    """f_{w,ν}(δ) = F/(E R²) from the table (scalar w and ν; δ any shape); 0 for δ <= 0."""
    value, slope, value_w, slope_w = _along_nu(table, nu)
    i, h, t = _interval(table.w, w)
    v_nodes = _hermite(t, h, value[i], value[i + 1], value_w[i], value_w[i + 1])
    s_nodes = _hermite(t, h, slope[i], slope[i + 1], slope_w[i], slope_w[i + 1])
    d = jnp.asarray(deformation, jnp.float64)
    positive = d > 0
    u = jnp.log(jnp.where(positive, d, 1.0))
    grid = table.log_deformation
    j, hu, tu = _interval(grid, u)
    inside = _hermite(tu, hu, v_nodes[j], v_nodes[j + 1], s_nodes[j], s_nodes[j + 1])
    below = v_nodes[0] + s_nodes[0] * (u - grid[0])
    above = v_nodes[-1] + s_nodes[-1] * (u - grid[-1])
    log_f = jnp.where(u < grid[0], below, jnp.where(u > grid[-1], above, inside))
    return jnp.where(positive, jnp.exp(log_f), 0.0)
