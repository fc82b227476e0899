# %% [markdown]
# # A yield-stress ink through a 22G needle
#
# A Herschel–Bulkley ink σ = σ_y + m γ̇ⁿ (`jaxprint.rheology.HerschelBulkley`) moves through the needle as a
# rigid plug r <= r_p = A σ_y/σ_w surrounded by a sheared layer; `jaxprint.pipe.solve` gives the plug solution
# in closed form (docs/pipe.md "Yield-stress inks"). This notebook shows the velocity profiles with the plug,
# the plug radius and the flow rate against the pressure (next to a Cross ink with the same high-shear
# viscosity), the stress on cells across the needle and their survival (`jaxprint.roscoe`,
# `jaxprint.printing`), and a capillary fit of synthetic data, including the case where the data cannot
# determine σ_y.
#
# The ink parameters are **illustrative**, of the order reported for 25–30 wt% Pluronic F-127 gels used as
# sacrificial/support inks (yield stresses of a few hundred Pa, strongly shear-thinning, n ≈ 0.3–0.5); they are
# not a fit to a particular data set. The needle is a 22G blunt needle: inner diameter 0.413 mm, length 12.7 mm.
#
# Plain-text notebook ("percent" format): run as a script or open with jupytext. `JAXPRINT_FAST=1` (the test
# suite) uses fewer points and skips the Roscoe comparison with the Cross ink; figures go to
# `$JAXPRINT_NOTEBOOK_OUTPUT` (default `notebook-output/`).

# %%
import os
import warnings
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)  # the pipe, Roscoe and fit solvers need float64

import jax.numpy as jnp  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from jaxprint import pipe, printing, rheology, roscoe  # noqa: E402
from jaxprint.fit import capillary  # noqa: E402

FAST = os.environ.get("JAXPRINT_FAST") == "1"
OUT = Path(os.environ.get("JAXPRINT_NOTEBOOK_OUTPUT", "notebook-output"))
OUT.mkdir(parents=True, exist_ok=True)

# %% [markdown]
# ## The ink and the needle
# σ_y = 150 Pa, m = 200 Pa sⁿ, n = 0.35. The ink flows only once the wall stress σ_w = Δp A/(2L) exceeds σ_y,
# i.e. above Δp = 2 L σ_y/A ≈ 18 kPa.

# %%
TAU_Y, M, N = 150.0, 200.0, 0.35  # Pa, Pa s^n, -  (illustrative, see above)
RADIUS, LENGTH = 0.413e-3 / 2, 12.7e-3  # m: 22G needle
INK = rheology.HerschelBulkley(tau_y=TAU_Y, m=M, n=N)
onset = 2 * LENGTH * TAU_Y / RADIUS
print(f"flow onset at Δp = {onset / 1e3:.2f} kPa")

# %% [markdown]
# A Cross ink η = η0/(1 + (Kγ̇)^α) with α = 1 − n and the same viscosity as the HB ink at γ̇ = 1000 1/s (a
# typical wall shear rate while printing), so that the two differ mainly by the yield stress.

# %%
REFERENCE_RATE = 1000.0  # 1/s
ETA0, ALPHA = 1e3, 1.0 - N
eta_ref = float(INK.viscosity(REFERENCE_RATE))
K = (ETA0 / eta_ref - 1.0) ** (1.0 / ALPHA) / REFERENCE_RATE
CROSS = rheology.Cross(eta0=ETA0, K=K, alpha=ALPHA)
assert abs(float(CROSS.viscosity(REFERENCE_RATE)) / eta_ref - 1) < 1e-12
print(f"η(1000 1/s) = {eta_ref:.3f} Pa s for both; Cross K = {K:.3g} s")


def solve(ink, pressure_drop):
    return pipe.solve(ink, RADIUS, pressure_drop=pressure_drop, length=LENGTH, throw=False)


# %% [markdown]
# ## Velocity profiles with the plug at three pressures
# Checked against the Herschel–Bulkley closed form u(r) = A/(σ_w m^k (k+1)) [(σ_w − σ_y)^(k+1) −
# (σ(r) − σ_y)₊^(k+1)], k = 1/n, written out here in numpy.

# %%
PRESSURES = (30e3, 100e3, 300e3)  # Pa
r = np.linspace(0.0, RADIUS, 200 if not FAST else 41)
figure, ax = plt.subplots(figsize=(5.5, 3.8), layout="constrained")
for dp in PRESSURES:
    s = solve(INK, dp)
    sigma_w = dp * RADIUS / (2 * LENGTH)
    k = 1.0 / N
    excess = np.maximum(sigma_w * r / RADIUS - TAU_Y, 0.0)
    closed_form = RADIUS / (sigma_w * M**k * (k + 1)) * ((sigma_w - TAU_Y) ** (k + 1) - excess ** (k + 1))
    u = np.asarray(s.velocity(r))
    np.testing.assert_allclose(u, closed_form, rtol=1e-12, atol=1e-15 * closed_form[0])
    r_p = float(s.plug_radius)
    assert abs(r_p / (RADIUS * TAU_Y / sigma_w) - 1) < 1e-14
    (line,) = ax.plot(r * 1e6, u * 1e3, label=f"Δp = {dp / 1e3:g} kPa (r_p = {r_p * 1e6:.0f} µm)")
    ax.axvline(r_p * 1e6, color=line.get_color(), ls=":", lw=1)
    print(
        f"Δp = {dp / 1e3:5.0f} kPa: φ = σ_y/σ_w = {TAU_Y / sigma_w:.3f}, r_p = {r_p * 1e6:6.1f} µm, "
        f"u_max = {float(s.u_max) * 1e3:7.2f} mm/s, Q = {float(s.flow_rate) * 1e9 * 60:8.2f} µL/min"
    )
ax.set(xlabel="radial position r [µm]", ylabel="velocity u [mm/s]", title="HB ink: plug (dotted: r_p)")
ax.legend(fontsize=8)
figure.savefig(OUT / "yield_stress_profiles.png", dpi=110)
plt.close("all")

# %% [markdown]
# ## Plug radius and flow rate against the pressure (one vmapped solve per ink)
# Below the onset nothing flows (Q = 0, r_p = A, `result = below_yield_stress`); the vmapped sweep keeps every
# point's own result. The plug carries a large part of the flow at moderate pressures (`plug_flux_fraction`).

# %%
drops = np.geomspace(5e3, 1e6, 120 if not FAST else 24)


def sweep(ink):
    solutions = jax.vmap(lambda dp: solve(ink, dp))(jnp.asarray(drops))
    return solutions, np.asarray(jax.vmap(printing.plug_flux_fraction)(solutions))


hb_sweep, plug_fraction = sweep(INK)
cross_sweep, _ = sweep(CROSS)
q_hb, q_cross = np.asarray(hb_sweep.flow_rate), np.asarray(cross_sweep.flow_rate)
below = drops <= onset
assert np.all(q_hb[below] == 0) and np.all(q_hb[~below] > 0)
assert np.all(np.asarray(hb_sweep.plug_radius)[below] == RADIUS)
np.testing.assert_allclose(
    np.asarray(hb_sweep.plug_radius)[~below], RADIUS * onset / drops[~below], rtol=1e-13
)
# far above the yield stress the plug shrinks and the HB ink approaches the Cross ink (same high-shear
# viscosity): the flow-rate ratio moves towards 1 as the pressure grows
ratio = q_hb[~below] / q_cross[~below]
assert ratio[0] < 0.2 and abs(np.log(ratio[-1])) < 0.5 * abs(np.log(ratio[0]))
print(f"Q_HB/Q_Cross: {ratio[0]:.2g} just above the onset, {ratio[-1]:.2f} at {drops[-1] / 1e3:g} kPa")

figure, (left, right) = plt.subplots(1, 2, figsize=(10, 3.8), layout="constrained")
left.semilogx(drops / 1e3, np.asarray(hb_sweep.plug_radius) / RADIUS, label="r_p/A")
left.semilogx(drops / 1e3, plug_fraction, "--", label="flow fraction in the plug")
left.axvline(onset / 1e3, color="k", ls=":", lw=1, label="onset 2Lσ_y/A")
left.set(xlabel="pressure drop [kPa]", ylabel="fraction", title="plug of the HB ink")
left.legend(fontsize=8)
flowing = ~below
right.loglog(drops[flowing] / 1e3, q_hb[flowing] * 1e9 * 60, label="Herschel–Bulkley")
right.loglog(drops / 1e3, q_cross * 1e9 * 60, "--", label="Cross, same η(1000 1/s)")
right.axvline(onset / 1e3, color="k", ls=":", lw=1)
right.set(xlabel="pressure drop [kPa]", ylabel="flow rate [µL/min]", title="flow rate")
right.legend(fontsize=8)
figure.savefig(OUT / "yield_stress_sweep.png", dpi=110)
plt.close("all")

# %% [markdown]
# ## Cells across the needle: stress and survival
# A cell (neo-Hookean, µ = 1 kPa, R_c = 8 µm) sees the local fluid stress σ_f(r) = σ_w r/A; inside the plug it
# is not sheared at all (Ca = 0), so its elastic stress is zero there (`roscoe.nozzle_shear_profile`). With a
# sharp damage threshold σ_crit, the surviving fraction is the flow inside r_crit = A σ_crit/σ_w
# (`printing.survival_sharp`); for σ_crit >= σ_y at least the plug's share survives.

# %%
MU, CELL_RADIUS, DP_CELLS = 1000.0, 8e-6, 100e3
cells_r = np.linspace(CELL_RADIUS, RADIUS - CELL_RADIUS, 33 if not FAST else 14)
hb = solve(INK, DP_CELLS)
profile = roscoe.nozzle_shear_profile(hb, cells_r, MU, cell_radius=CELL_RADIUS, throw=False)
in_plug = np.asarray(profile.in_plug)
stress = np.asarray(profile.von_mises_stress)
assert np.all(in_plug == (cells_r <= float(hb.plug_radius)))
assert np.all(stress[in_plug] == 0) and np.all(stress[~in_plug] > 0)
sigma_w = float(hb.wall_shear_stress)
print(f"Δp = {DP_CELLS / 1e3:g} kPa: σ_w = {sigma_w:.0f} Pa, largest cell stress {stress.max():.0f} Pa")

critical = np.linspace(0.0, sigma_w, 60 if not FAST else 12)
survival = np.asarray(jax.vmap(lambda c: printing.survival_sharp(hb, c))(jnp.asarray(critical)))
plug_share = float(printing.plug_flux_fraction(hb))
assert np.all(survival[critical >= TAU_Y] >= plug_share - 1e-12)
assert abs(survival[-1] - 1.0) < 1e-12

figure, (left, right) = plt.subplots(1, 2, figsize=(10, 3.8), layout="constrained")
left.plot(cells_r * 1e6, np.asarray(profile.fluid_stress), label="fluid stress σ_f(r)")
left.plot(cells_r * 1e6, stress, "o-", ms=3, label="cell von Mises stress (HB)")
if not FAST:  # the same needle and flow rate with the Cross ink
    cross = pipe.solve(CROSS, RADIUS, flow_rate=hb.flow_rate)
    cross_profile = roscoe.nozzle_shear_profile(cross, cells_r, MU, cell_radius=CELL_RADIUS, throw=False)
    left.plot(
        cells_r * 1e6,
        np.asarray(cross_profile.von_mises_stress),
        "s--",
        ms=3,
        label="cell stress, Cross at the same Q",
    )
left.axvline(float(hb.plug_radius) * 1e6, color="k", ls=":", lw=1, label="plug edge")
left.set(xlabel="radial position r [µm]", ylabel="stress [Pa]", title=f"Δp = {DP_CELLS / 1e3:g} kPa")
left.legend(fontsize=8)
right.plot(critical, survival, label="survival_sharp")
right.axhline(plug_share, color="k", ls=":", lw=1, label="plug flux fraction")
right.axvline(TAU_Y, color="gray", ls="--", lw=1, label="σ_y")
right.set(xlabel="critical stress σ_crit [Pa]", ylabel="surviving fraction", title="cell survival")
right.legend(fontsize=8)
figure.savefig(OUT / "yield_stress_cells.png", dpi=110)
plt.close("all")

# %% [markdown]
# ## Capillary fit of synthetic data
# Synthetic "printer" data: the HB ink's Q at eight pressures with 2.5 % multiplicative noise (fixed seed).
# When the lowest wall stress is close to σ_y (here 1.3 σ_y) the fit recovers σ_y, m and n. When every point
# lies far above σ_y (pressures ≥ 0.5 MPa: σ_w ≥ 27 σ_y), the yield stress changes Q by less than the noise; the
# fit then warns that the data cannot tell σ_y from 0 (it is a power law in disguise).

# %%
TRUTH = {"tau_y": TAU_Y, "m": M, "n": N}
NOISE = 0.025


def synthetic(pressures, seed):
    q = np.asarray(jax.vmap(lambda dp: solve(INK, dp).flow_rate)(jnp.asarray(pressures)))
    return q * np.exp(NOISE * np.random.default_rng(seed).standard_normal(q.size))


good_pressures = np.geomspace(1.3 * onset, 300e3, 8)
fit = capillary.fit(
    good_pressures, synthetic(good_pressures, 5), radius=RADIUS, length=LENGTH, model="herschel-bulkley"
)
print(fit.summary())
assert fit.result.converged
for name, true in TRUTH.items():
    lo, hi = fit.confidence_intervals[name]
    print(f"  {name:6s} fitted {fit.params[name]:.4g} in [{lo:.4g}, {hi:.4g}], generating value {true:.4g}")
    assert lo <= true <= hi, name
assert not any("cannot tell it from 0" in w for w in fit.warnings), fit.warnings

high_pressures = np.geomspace(0.5e6, 2e6, 8)
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    weak = capillary.fit(
        high_pressures, synthetic(high_pressures, 6), radius=RADIUS, length=LENGTH, model="herschel-bulkley"
    )
print("\nonly high pressures:")
for w in weak.warnings:
    print("  warning:", w)
assert any("cannot tell it from 0" in w for w in weak.warnings), weak.warnings

dp = np.geomspace(onset * 1.01, 2e6, 60 if not FAST else 12)
figure, ax = plt.subplots(figsize=(5.5, 3.8), layout="constrained")
for f, p, label in ((fit, good_pressures, "near σ_y"), (weak, high_pressures, "high pressures only")):
    (points,) = ax.loglog(p / 1e3, f.data["flow_rate"] * 1e9 * 60, "o", label=f"data, {label}")
    q, q_lo, q_hi = f.predict(dp)
    ax.loglog(
        dp / 1e3, q * 1e9 * 60, color=points.get_color(), label=f"fit: σ_y = {f.params['tau_y']:.3g} Pa"
    )
    ax.fill_between(dp / 1e3, q_lo * 1e9 * 60, q_hi * 1e9 * 60, color=points.get_color(), alpha=0.2)
ax.set(xlabel="pressure drop [kPa]", ylabel="flow rate [µL/min]", title=f"HB fits (true σ_y = {TAU_Y:g} Pa)")
ax.legend(fontsize=8)
figure.savefig(OUT / "yield_stress_fit.png", dpi=110)
plt.close("all")
print(f"figures in {OUT}")
