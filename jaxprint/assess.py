"""What a print does to the cells: the assessment pipeline as a library function that returns data.

``assess(solution, cells, length=...)`` takes a needle-flow solution (:func:`jaxprint.pipe.solve`) and the
cells' mechanics and survival threshold, and returns an :class:`Assessment`: the printing estimates
(residence times thesis (3.20), exit elongation rate and stress thesis (5.15)/pub3 eq. (17), critical radius
and surviving fractions thesis (3.21)-(3.28)) and the Roscoe cell deformation and stress at every radius of
the needle (for a yield-stress ink also the flow fraction of the unsheared plug; cells in the plug are
undeformed), at the largest offset (pub3 method i) and at the exit (pub3 method ii). ``jaxprint assess`` and
``jaxprint demo`` format exactly this (:mod:`jaxprint.cli.demo`); a notebook can call it directly::

    import jaxprint as jp
    from jaxprint.assess import Cells, assess

    solution = jp.solve(jp.Cross(eta0=6.8, K=0.0358, alpha=0.78), 255e-6, pressure_drop=1e5, length=0.028)
    result = assess(solution, Cells(shear_modulus=1e3, cell_radius=8e-6, critical_stress=5e3), length=0.028)
    result.estimate("survival_sharp"), result.profile.state.von_mises_stress

Everything is SI; the pipe solution needs float64 (``jax_enable_x64``).
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import equinox as eqx
import numpy as np

from ._pipe.yield_stress import is_yield_stress_ink

__all__ = ["Cells", "Estimate", "Assessment", "assess", "check_cells", "DEFAULT_CELLS", "ESTIMATES"]

#: pub3's cells (``nozzle_exit.md`` §2): the mechanics used when none are given.
DEFAULT_CELLS = {"shear_modulus": 1000.0, "cell_radius": 8e-6, "w": 1.0, "viscosity_ratio": 1.0}
DEFAULT_CELLS_SOURCE = "the cells of pub3"
#: Radii of the Roscoe profile across the needle (from R_c to A − R_c).
DEFAULT_POINTS = 41
#: The printing estimates, in the order they are reported.
ESTIMATES = (
    "mean_residence_time",
    "minimum_residence_time",
    "plug_flux_fraction",
    "exit_elongation_rate",
    "exit_elongational_stress",
    "critical_radius",
    "survival_sharp",
    "survival_gaussian",
)


@dataclasses.dataclass(frozen=True)
class Cells:
    """The cells of an assessment (SI units): survival threshold and Roscoe mechanics.

    Fields:
        critical_stress: σ_crit [Pa], shear stress above which a cell dies (thesis (3.25)); None: no survival.
        spread: standard deviation of σ_crit [Pa] (Gaussian threshold, thesis (3.27)); None: sharp threshold.
        source: where the threshold comes from (free text for reports).
        shear_modulus: µ [Pa] of the cell (Roscoe's elastic modulus).
        cell_radius: R_c [m], radius of the undeformed cell.
        w: Mooney–Rivlin weight in [0, 1] (1: neo-Hookean; roscoe.md §2).
        viscosity_ratio: φ = η_cell/η_ink [-] (Roscoe's internal viscosity ratio).
        max_offset: largest radial position of the cell centre [m] (default A − R_c).
        branch: exit elongation branch, "compressive" or "tensile" (pub3 eq. 18).
        points: radii of the profile across the needle.
        mechanics_source: where the mechanics come from (free text for reports).
    """

    critical_stress: float | None = None
    spread: float | None = None
    source: str | None = None
    shear_modulus: float = DEFAULT_CELLS["shear_modulus"]
    cell_radius: float = DEFAULT_CELLS["cell_radius"]
    w: float = DEFAULT_CELLS["w"]
    viscosity_ratio: float = DEFAULT_CELLS["viscosity_ratio"]
    max_offset: float | None = None
    branch: Literal["compressive", "tensile"] = "compressive"
    points: int = DEFAULT_POINTS
    mechanics_source: str | None = DEFAULT_CELLS_SOURCE

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


class Estimate(tuple):
    """One printing estimate: ``(key, label, value, unit, source)`` (value a 0-d array, SI unit)."""

    __slots__ = ()

    def __new__(cls, key, label, value, unit, source):
        return super().__new__(cls, (key, label, value, unit, source))


@dataclasses.dataclass(frozen=True)
class Assessment:
    """The result of :func:`assess`.

    Fields:
        solution: the needle flow (:class:`jaxprint.pipe.PipeSolution`).
        cells: the :class:`Cells` assessed.
        length: needle length L [m] or None (no residence times).
        estimates: the printing estimates, ``Estimate`` rows in the order of ``ESTIMATES`` (those that apply).
        profile: ``roscoe.NozzleShearProfile`` at ``cells.points`` radii from R_c to A − R_c.
        peak: ``roscoe.NozzleShearProfile`` at the largest offset (pub3 method i).
        exit: ``roscoe.NozzleExitEstimate`` at the needle exit (pub3 method ii).
    """

    solution: object
    cells: Cells
    length: float | None
    estimates: tuple
    profile: object
    peak: object
    exit: object

    def estimate(self, key: str) -> float:
        """The value of estimate ``key`` (one of ``ESTIMATES``) as a float; KeyError if it does not apply."""
        for row in self.estimates:
            if row[0] == key:
                return float(row[2])
        raise KeyError(
            f"estimate {key!r} is not part of this assessment; it has {[r[0] for r in self.estimates]}"
        )


def check_cells(cells: Cells, radius: float) -> None:
    """Raise ValueError unless the cells fit the needle of radius ``radius`` [m] (Roscoe's local-shear picture
    needs R_c < A/2) and their parameters lie in range."""
    for name, low, high in (
        ("shear_modulus", 0.0, None),
        ("cell_radius", 0.0, None),
        ("w", 0.0, 1.0),
        ("viscosity_ratio", 0.0, None),
    ):
        value = getattr(cells, name)
        ok = np.isfinite(value) and (value > low if name != "w" else value >= low)
        ok = ok and (high is None or value <= high)
        if name == "viscosity_ratio":
            ok = np.isfinite(value) and value >= 0.0
        if not ok:
            valid = f"[{low:g}, {high:g}]" if high is not None else f"({low:g}, inf)"
            raise ValueError(f"cells.{name}: {value!r} is outside the valid range {valid}")
    for name in ("critical_stress", "spread", "max_offset"):
        value = getattr(cells, name)
        if value is not None and not (np.isfinite(value) and value > 0):
            raise ValueError(f"cells.{name}: {value!r} is outside the valid range (0, inf)")
    if cells.spread is not None and cells.critical_stress is None:
        raise ValueError("cells.spread needs cells.critical_stress")
    if cells.branch not in ("compressive", "tensile"):
        raise ValueError(f"cells.branch: {cells.branch!r} is not 'compressive' or 'tensile'")
    if isinstance(cells.points, bool) or not isinstance(cells.points, int) or cells.points < 2:
        raise ValueError(f"cells.points: {cells.points!r} is not an integer >= 2")
    if not cells.cell_radius < 0.5 * radius:
        raise ValueError(
            f"cell_radius: {cells.cell_radius * 1e6:g} um must be below half the needle radius "
            f"({radius * 5e5:g} um) for the Roscoe estimates"
        )
    if cells.max_offset is not None and cells.max_offset > radius:
        raise ValueError(
            f"max_offset: {cells.max_offset * 1e6:g} um lies outside the needle (radius {radius * 1e6:g} um)"
        )


def _array(value):
    """A number as a float64 array (so that new values do not recompile the jitted estimates), or None."""
    return None if value is None else np.asarray(value, dtype=np.float64)


def assess(solution, cells: Cells | None = None, *, length: float | None = None) -> Assessment:
    """Printing estimates and Roscoe cell states for the needle flow ``solution``.

    Args:
        solution: a :class:`jaxprint.pipe.PipeSolution` (scalar, float64).
        cells: the cells (:class:`Cells`; default pub3's cells, no survival threshold).
        length: needle length L [m] for the residence times (thesis (3.20)); None leaves them out.

    Returns:
        An :class:`Assessment`. Two compiled programs do the work (one for the printing estimates, one for
        the Roscoe states), reused for new values of the same structure.
    """
    cells = Cells() if cells is None else cells
    radius = float(solution.radius)
    check_cells(cells, radius)
    if length is not None and not (np.isfinite(length) and length > 0):
        raise ValueError(f"length: {length!r} m is outside the valid range (0, inf) m")
    rows = _estimates(solution, *(_array(v) for v in (length, cells.critical_stress, cells.spread)))
    r = np.linspace(cells.cell_radius, radius - cells.cell_radius, cells.points)
    numbers = (cells.shear_modulus, cells.cell_radius, cells.w, cells.viscosity_ratio, cells.max_offset)
    profile, peak, exit_ = _roscoe_states(solution, r, *(_array(v) for v in numbers), cells.branch)
    return Assessment(solution, cells, length, tuple(Estimate(*row) for row in rows), profile, peak, exit_)


@eqx.filter_jit  # one compiled program for all estimates (the survival integrals vmap the pipe quadrature)
def _estimates(solution, length, critical_stress, spread):
    from . import printing

    rows = []
    if length is not None:
        rows += [
            (
                "mean_residence_time",
                "mean residence time L/u_avg",
                printing.mean_residence_time(solution, length),
                "s",
                "thesis (3.20)",
            ),
            (
                "minimum_residence_time",
                "shortest residence time L/u_max",
                printing.minimum_residence_time(solution, length),
                "s",
                "thesis (3.20)",
            ),
        ]
    if is_yield_stress_ink(solution.ink):  # static: the ink type
        rows.append(
            (
                "plug_flux_fraction",
                "flow fraction in the unsheared plug",
                printing.plug_flux_fraction(solution),
                "-",
                "pi r_p^2 u_max/Q (printing.md)",
            )
        )
    rows += [
        (
            "exit_elongation_rate",
            "exit elongation rate",
            printing.exit_elongation_rate(solution),
            "1/s",
            "thesis (5.15)",
        ),
        (
            "exit_elongational_stress",
            "exit elongational stress",
            printing.exit_elongational_stress(solution),
            "Pa",
            "pub3 eq. (17)",
        ),
    ]
    if critical_stress is not None:
        rows += [
            (
                "critical_radius",
                "critical radius",
                printing.critical_radius(solution, critical_stress),
                "m",
                "thesis (3.25)",
            ),
            (
                "survival_sharp",
                "surviving fraction, sharp threshold",
                printing.survival_sharp(solution, critical_stress),
                "-",
                "thesis (3.21)-(3.25)",
            ),
        ]
        if spread is not None:
            rows.append(
                (
                    "survival_gaussian",
                    "surviving fraction, Gaussian threshold",
                    printing.survival_gaussian(solution, critical_stress, spread),
                    "-",
                    "thesis (3.28)",
                )
            )
    return rows


@eqx.filter_jit  # one compiled program for the profile, the maximum and the exit (no per-call dispatch)
def _roscoe_states(solution, r, shear_modulus, cell_radius, w, viscosity_ratio, max_offset, branch):
    from . import roscoe

    profile = roscoe.nozzle_shear_profile(
        solution, r, shear_modulus, w, viscosity_ratio, cell_radius=cell_radius, throw=False
    )
    peak = roscoe.maximum_cell_stress(
        solution, cell_radius, shear_modulus, w, viscosity_ratio, max_offset=max_offset, throw=False
    )
    exit_ = roscoe.exit_elongation(solution, shear_modulus, w, branch=branch, throw=False)
    return profile, peak, exit_
