"""Physical ↔ lattice units for the lattice Boltzmann solver (``docs/lbm.md`` §5).

One object, ``LatticeUnits(dx, dt, density, stokes_scale)``, fixes the three base scales: length Δx [m],
time Δt [s] and mass ρ_ref Δx³ [kg] (the physical density maps to lattice density 1). Every conversion
follows from the dimensions of the quantity.

Stokes-regime rescaling (pub2 SI S-9, spec §2.1–§2.2): in creeping flow the inertia is negligible, so all
stresses can be divided by a common factor r ≥ 1 (``stokes_scale``) without changing the kinematics: the
viscosity (Newtonian or every stress parameter of an ink), the elastic moduli of cells and the pressure
gradient / body force are divided by r, velocities, shear rates, lengths and times are not. The capillary
number Ca = ηγ̇/μ and the deformation are unchanged, the time step Δt = c_s²(τ − ½)Δx²ρ r/η_ref grows by r
(r times fewer steps) and so do the Mach and Reynolds numbers. The mapping is valid while the rescaled
Reynolds number stays ≪ 1; ``report``/``check`` state it.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from typing import Literal, NamedTuple

import equinox as eqx
import numpy as np

from .._numerics import check_value
from ..rheology import (
    AbstractInk,
    Bingham,
    CarreauYasuda,
    Casson,
    Cross,
    HerschelBulkley,
    Newtonian,
    PowerLaw,
    Regularized,
    Tabulated,
)
from .lattice import CS2

__all__ = ["LatticeUnits", "UnitsReport", "MACH_WARN", "MACH_LIMIT"]

#: Above this Mach number the O(Ma²) compressibility error becomes visible: ``check`` warns.
MACH_WARN = 0.1
#: At or above this Mach number the weakly compressible scheme is unreliable: ``check`` refuses.
MACH_LIMIT = 0.3
#: Rescaled Reynolds number above which the Stokes rescaling is no longer justified: ``check`` warns.
REYNOLDS_WARN = 0.1

Quantity = Literal[
    "length",
    "time",
    "velocity",
    "shear_rate",
    "density",
    "kinematic_viscosity",
    "viscosity",
    "stress",
    "force_density",
    "force",
    "flow_rate",
]

# (length, time, mass) exponents, and whether the quantity is a stress-like one divided by r
_DIMENSIONS: dict[str, tuple[int, int, int, bool]] = {
    "length": (1, 0, 0, False),
    "time": (0, 1, 0, False),
    "velocity": (1, -1, 0, False),
    "shear_rate": (0, -1, 0, False),
    "density": (-3, 0, 1, False),
    "kinematic_viscosity": (2, -1, 0, True),
    "viscosity": (-1, -1, 1, True),
    "stress": (-1, -2, 1, True),
    "force_density": (-2, -2, 1, True),
    "force": (1, -2, 1, True),
    "flow_rate": (3, -1, 0, False),
}


class UnitsReport(NamedTuple):
    """What a setup needs in lattice units (``LatticeUnits.report``).

    Fields:
        mach: Mach number u_lattice/c_s of the given velocity (NaN if none given).
        reynolds: rescaled Reynolds number u L/ν with the reference (zero-shear) viscosity (NaN if unknown).
        reynolds_max: the same with the smallest viscosity of the ink in the shear-rate range.
        reynolds_physical: the physical Reynolds number (before the Stokes rescaling).
        relaxation_time_range: (τ_min, τ_max) the ink needs over [0, shear_rate_max] (τ = ½ + η/(ρ c_s²)).
        lattice_velocity: the velocity in lattice units.
        stokes_scale: r.
        steps_per_second: 1/Δt.
    """

    mach: float
    reynolds: float
    reynolds_max: float
    reynolds_physical: float
    relaxation_time_range: tuple[float, float]
    lattice_velocity: float
    stokes_scale: float
    steps_per_second: float


@dataclasses.dataclass(frozen=True)
class LatticeUnits:
    """Maps SI quantities to lattice units (Δx = Δt = 1, ρ_ref = 1) and back.

    Fields:
        dx: lattice spacing Δx [m].
        dt: time step Δt [s].
        density: physical density ρ_ref [kg/m³] that maps to lattice density 1.
        stokes_scale: r ≥ 1; stresses, viscosities, moduli and forces are divided by r (pub2 SI S-9).
        reference_viscosity: η_ref [Pa s] used to choose Δt (``from_viscosity``), or None.
    """

    dx: float
    dt: float
    density: float = 1000.0
    stokes_scale: float = 1.0
    reference_viscosity: float | None = None

    def __post_init__(self):
        check_value("LatticeUnits", "dx", self.dx, low=0.0, low_open=True, unit="m")
        check_value("LatticeUnits", "dt", self.dt, low=0.0, low_open=True, unit="s")
        check_value("LatticeUnits", "density", self.density, low=0.0, low_open=True, unit="kg/m^3")
        check_value("LatticeUnits", "stokes_scale", self.stokes_scale, low=1.0)
        if self.reference_viscosity is not None:
            check_value(
                "LatticeUnits", "reference_viscosity", self.reference_viscosity, low=0.0, low_open=True
            )
        for name in ("dx", "dt", "density", "stokes_scale"):
            object.__setattr__(self, name, float(getattr(self, name)))

    # ------------------------------------------------------------------------------------ constructors
    @classmethod
    def from_viscosity(
        cls,
        dx: float,
        reference_viscosity: float,
        density: float = 1000.0,
        *,
        relaxation_time: float = 1.0,
        stokes_scale: float = 1.0,
    ) -> LatticeUnits:
        """Δt such that the reference viscosity η_ref [Pa s] (e.g. the zero-shear plateau η0) relaxes with
        ``relaxation_time`` τ_ref: Δt = c_s²(τ_ref − ½) Δx² ρ r/η_ref (thesis S-91, pub2 S-9 with t̃ = 1)."""
        check_value("LatticeUnits.from_viscosity", "dx", dx, low=0.0, low_open=True, unit="m")
        check_value(
            "LatticeUnits.from_viscosity", "reference_viscosity", reference_viscosity, low=0.0, low_open=True
        )
        check_value("LatticeUnits.from_viscosity", "density", density, low=0.0, low_open=True)
        check_value("LatticeUnits.from_viscosity", "relaxation_time", relaxation_time, low=0.5, low_open=True)
        check_value("LatticeUnits.from_viscosity", "stokes_scale", stokes_scale, low=1.0)
        nu = reference_viscosity / (density * stokes_scale)
        dt = CS2 * (relaxation_time - 0.5) * dx * dx / nu
        return cls(dx, dt, density, stokes_scale, float(reference_viscosity))

    @classmethod
    def for_creeping_flow(
        cls,
        dx: float,
        reference_viscosity: float,
        velocity: float,
        length: float,
        density: float = 1000.0,
        *,
        relaxation_time: float = 1.0,
        reynolds: float = REYNOLDS_WARN,
        mach: float = MACH_WARN,
    ) -> LatticeUnits:
        """The largest Stokes rescaling r ≥ 1 that keeps the rescaled Reynolds number ρ u L r/η_ref at most
        ``reynolds`` and the Mach number of ``velocity`` at most ``mach`` (r = 1 if the physical flow already
        exceeds either), then ``from_viscosity``. ``length`` [m] is the length of the Reynolds number (e.g. the
        radius)."""
        check_value(
            "LatticeUnits.for_creeping_flow", "velocity", velocity, low=0.0, low_open=True, unit="m/s"
        )
        check_value("LatticeUnits.for_creeping_flow", "length", length, low=0.0, low_open=True, unit="m")
        check_value("LatticeUnits.for_creeping_flow", "reynolds", reynolds, low=0.0, low_open=True)
        check_value("LatticeUnits.for_creeping_flow", "mach", mach, low=0.0, low_open=True, high=MACH_LIMIT)
        re_physical = density * velocity * length / reference_viscosity
        r_re = reynolds / re_physical
        # u_lattice = u Δt/Δx = u c_s²(τ − ½) Δx ρ r/η_ref  =>  r for the target Mach number
        r_mach = (
            mach
            * math.sqrt(CS2)
            * reference_viscosity
            / (velocity * CS2 * (relaxation_time - 0.5) * dx * density)
        )
        r = max(1.0, min(r_re, r_mach))
        return cls.from_viscosity(
            dx, reference_viscosity, density, relaxation_time=relaxation_time, stokes_scale=r
        )

    # ------------------------------------------------------------------------------------ conversions
    def _factor(self, quantity: str) -> float:
        if quantity not in _DIMENSIONS:
            raise ValueError(f"LatticeUnits: unknown quantity {quantity!r}; valid: {', '.join(_DIMENSIONS)}")
        length, time, mass, stress_like = _DIMENSIONS[quantity]
        mass_unit = self.density * self.dx**3
        unit = self.dx**length * self.dt**time * mass_unit**mass
        return unit * (self.stokes_scale if stress_like else 1.0)

    def to_lattice(self, value, quantity: Quantity):
        """``value`` in SI units → lattice units (stress-like quantities also divided by r)."""
        return value / self._factor(quantity)

    def to_physical(self, value, quantity: Quantity):
        """``value`` in lattice units → SI units (stress-like quantities also multiplied by r)."""
        return value * self._factor(quantity)

    def relaxation_time(self, viscosity) -> float:
        """τ = ½ + η_lattice/c_s² for a dynamic viscosity η [Pa s] (thesis S-89 at ρ = 1)."""
        return 0.5 + self.to_lattice(viscosity, "viscosity") / CS2

    def ink_to_lattice(self, ink: AbstractInk) -> AbstractInk:
        """The same ink with its parameters in lattice units (viscosities and stresses divided by r)."""
        eta = self._factor("viscosity")
        if isinstance(ink, Newtonian):
            return Newtonian(eta=ink.eta / eta)
        if isinstance(ink, Cross):
            return Cross(eta0=ink.eta0 / eta, K=ink.K / self.dt, alpha=ink.alpha, eta_inf=ink.eta_inf / eta)
        if isinstance(ink, CarreauYasuda):
            return CarreauYasuda(
                eta0=ink.eta0 / eta, eta_inf=ink.eta_inf / eta, K=ink.K / self.dt, a1=ink.a1, a2=ink.a2
            )
        if isinstance(ink, PowerLaw):
            # η = m γ̇^(n−1), γ̇ = γ̇_lattice/Δt: m [Pa s^n] → m Δt^(1−n)/η_unit
            return PowerLaw(m=ink.m * self.dt ** (1.0 - ink.n) / eta, n=ink.n)
        if isinstance(ink, Bingham):
            return Bingham(tau_y=ink.tau_y / self._factor("stress"), eta_p=ink.m / eta)
        if isinstance(ink, HerschelBulkley):
            # σ_y is a stress; m γ̇ⁿ as the power law's
            stress = self._factor("stress")
            return HerschelBulkley(
                tau_y=ink.tau_y / stress, m=ink.m * self.dt ** (1.0 - ink.n) / eta, n=ink.n
            )
        if isinstance(ink, Casson):
            return Casson(tau_y=ink.tau_y / self._factor("stress"), eta_c=ink.eta_c / eta)
        if isinstance(ink, Regularized):
            # M is a time [s] → Δt units; ε a shear rate [1/s] → per Δt
            inner = self.ink_to_lattice(ink.ink)
            if ink.method == "papanastasiou":
                return Regularized(inner, ink.method, M=ink.M / self.dt)
            return Regularized(inner, ink.method, epsilon=ink.epsilon * self.dt)
        if isinstance(ink, Tabulated):
            stress = self._factor("stress")
            return eqx.tree_at(
                lambda m: (m.log_shear_rate, m.log_stress_points),
                ink,
                (ink.log_shear_rate + math.log(self.dt), ink.log_stress_points - math.log(stress)),
            )
        raise ValueError(f"LatticeUnits.ink_to_lattice: unsupported ink type {type(ink).__name__}")

    # ------------------------------------------------------------------------------------ reports
    def report(
        self,
        *,
        velocity: float | None = None,
        length: float | None = None,
        ink: AbstractInk | None = None,
        shear_rate_max: float | None = None,
    ) -> UnitsReport:
        """Mach and Reynolds numbers of a characteristic ``velocity`` [m/s] and ``length`` [m], and the range
        of relaxation times the ``ink`` needs for shear rates in [0, ``shear_rate_max``] [1/s] (e.g. the wall
        shear rate from ``pipe.solve``)."""
        u_lat = float("nan") if velocity is None else float(self.to_lattice(velocity, "velocity"))
        mach = u_lat / math.sqrt(CS2)
        if ink is not None:
            lat_ink = self.ink_to_lattice(ink)
            rate_max = 0.0 if shear_rate_max is None else float(shear_rate_max) * self.dt
            rates = np.concatenate(
                [[0.0], np.geomspace(max(rate_max, 1e-300) * 1e-8, max(rate_max, 1e-300), 201)]
            )
            eta = np.asarray(lat_ink.viscosity(rates), dtype=float)
            taus = 0.5 + eta / CS2
            tau_range = (float(np.min(taus)), float(np.max(taus)))
            eta_ref, eta_min = float(eta[0]), float(np.min(eta))
        elif self.reference_viscosity is not None:
            eta_ref = eta_min = float(self.to_lattice(self.reference_viscosity, "viscosity"))
            tau = 0.5 + eta_ref / CS2
            tau_range = (tau, tau)
        else:
            eta_ref = eta_min = float("nan")
            tau_range = (float("nan"), float("nan"))
        l_lat = float("nan") if length is None else float(self.to_lattice(length, "length"))
        reynolds = u_lat * l_lat / eta_ref
        reynolds_max = u_lat * l_lat / eta_min
        return UnitsReport(
            mach=mach,
            reynolds=reynolds,
            reynolds_max=reynolds_max,
            reynolds_physical=reynolds / self.stokes_scale,
            relaxation_time_range=tau_range,
            lattice_velocity=u_lat,
            stokes_scale=self.stokes_scale,
            steps_per_second=1.0 / self.dt,
        )

    def check(
        self,
        *,
        velocity: float | None = None,
        length: float | None = None,
        ink: AbstractInk | None = None,
        shear_rate_max: float | None = None,
        relaxation_time_min: float | None = None,
        relaxation_time_max: float | None = None,
    ) -> UnitsReport:
        """``report``, then refuse (``ValueError``) a Mach number >= ``MACH_LIMIT`` = 0.3 and warn
        (``UserWarning``) for Ma > 0.1, for a rescaled Reynolds number > 0.1 when r > 1 (Stokes rescaling no
        longer justified), and for an ink whose τ range leaves [relaxation_time_min, relaxation_time_max]
        (defaults: ``lbm.DEFAULT_RELAXATION_TIME_MIN``/``MAX``; the solver will clip τ there)."""
        from .step import DEFAULT_RELAXATION_TIME_MAX, DEFAULT_RELAXATION_TIME_MIN

        tau_lo = DEFAULT_RELAXATION_TIME_MIN if relaxation_time_min is None else relaxation_time_min
        tau_hi = DEFAULT_RELAXATION_TIME_MAX if relaxation_time_max is None else relaxation_time_max
        rep = self.report(velocity=velocity, length=length, ink=ink, shear_rate_max=shear_rate_max)
        if np.isfinite(rep.mach) and rep.mach >= MACH_LIMIT:
            raise ValueError(
                f"LatticeUnits: Mach number {rep.mach:.3g} (lattice velocity {rep.lattice_velocity:.3g}) is outside "
                f"the valid range [0, {MACH_LIMIT}) of the weakly compressible scheme; lower dt or stokes_scale"
            )
        if np.isfinite(rep.mach) and rep.mach > MACH_WARN:
            warnings.warn(
                f"LatticeUnits: Mach number {rep.mach:.3g} > {MACH_WARN}: compressibility errors O(Ma²) ≈ "
                f"{rep.mach**2:.1e}",
                stacklevel=2,
            )
        if self.stokes_scale > 1.0 and np.isfinite(rep.reynolds_max) and rep.reynolds_max > REYNOLDS_WARN:
            warnings.warn(
                f"LatticeUnits: rescaled Reynolds number {rep.reynolds_max:.3g} > {REYNOLDS_WARN} with stokes_scale "
                f"{self.stokes_scale:.3g}: the Stokes-regime rescaling (pub2 S-9) assumes negligible inertia",
                stacklevel=2,
            )
        lo, hi = rep.relaxation_time_range
        if np.isfinite(lo) and lo < tau_lo:
            warnings.warn(
                f"LatticeUnits: the ink needs relaxation times down to {lo:.6g} < the floor {tau_lo:g}; nodes "
                "below it will be clipped (their viscosity raised to the floor's), see StepDiagnostics",
                stacklevel=2,
            )
        if np.isfinite(hi) and hi > tau_hi:
            warnings.warn(
                f"LatticeUnits: the ink needs relaxation times up to {hi:.6g} > the ceiling {tau_hi:g}; nodes "
                "above it will be clipped (their viscosity lowered)",
                stacklevel=2,
            )
        return rep
