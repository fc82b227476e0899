# %% [markdown]
# # Cell deformation in the needle: Roscoe theory
#
# A cell is a neo-Hookean (or Mooney–Rivlin) sphere; in simple shear it becomes a tank-treading ellipsoid whose
# shape depends on the capillary number Ca = σ_f/µ (`jaxprint.roscoe`, docs/roscoe.md). In the needle each cell
# sees the local fluid stress σ_f(r) = −G r/2, so Ca(r) = σ_f(r)/µ (pub3 method i); at the exit the centred
# cells see the elongation of the plug-flow transition (pub3 method ii).
#
# Plain-text notebook ("percent" format): run as a script or open with jupytext. `JAXPRINT_FAST=1` (the test
# suite) uses fewer points and skips the single-cell maximum and the exit estimate; figures go to `$JAXPRINT_NOTEBOOK_OUTPUT` (default `notebook-output/`).

# %%
import os
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)  # the Roscoe and pipe solvers need float64

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from jaxprint import pipe, rheology, roscoe  # noqa: E402

FAST = os.environ.get("JAXPRINT_FAST") == "1"
OUT = Path(os.environ.get("JAXPRINT_NOTEBOOK_OUTPUT", "notebook-output"))
OUT.mkdir(parents=True, exist_ok=True)

# %% [markdown]
# ## Steady shear: D(Ca) for neo-Hookean and Mooney–Rivlin cells
# `steady_shear_curve` evaluates whole curves through the w-only shape family (a few µs per point). For w = 0
# the branch folds at Ca ≈ 0.846: no steady state beyond (`capillary_number_limit`).

# %%
ca = np.linspace(0.0, 2.0, 200 if not FAST else 16)
figure, ax = plt.subplots(figsize=(5, 3.6), layout="constrained")
for w in (1.0, 0.5) if FAST else (1.0, 0.5, 0.0):
    if FAST:  # pointwise Newton (no shape family to build): cheaper for a few points
        state = roscoe.steady_shear(ca, w, throw=False)
    else:
        state = roscoe.steady_shear_curve(ca, w, throw=False)
    ok = np.asarray(state.converged)
    ax.plot(ca[ok], np.asarray(state.taylor_deformation)[ok], label=f"w = {w:g}")
ax.plot(ca[ca < 0.3], 1.25 * ca[ca < 0.3], "k:", label="linear theory D = 5Ca/4")
ax.set(xlabel="capillary number Ca", ylabel="Taylor deformation D")
ax.legend()
figure.savefig(OUT / "roscoe_shear.png", dpi=110)
plt.close("all")

# %% [markdown]
# ## Across a needle: pub3's case (Cross ink α = 0.6, R = 50 µm, G = −2.54e7 Pa/m, µ = 1 kPa, R_c = 8 µm)
# `roscoe.md` §9 tabulates the cell at r = 36 µm (4.5 R_c): σ_f = 457.2 Pa, Ca = 0.4572, D = 0.4157,
# α1/α2 = 1.5419/0.6364, θ = 22.43°, σ_vM = 1744.1 Pa.

# %%
ink = rheology.Cross(eta0=10.0, K=0.05, alpha=0.6)
solution = pipe.solve(ink, 50e-6, pressure_gradient=-2.54e7)
mu, rc = 1000.0, 8e-6
r = np.linspace(rc, 50e-6 - rc, 33 if not FAST else 14)
profile = roscoe.nozzle_shear_profile(solution, r, mu, cell_radius=rc)
at_36 = roscoe.nozzle_shear_profile(solution, np.array([36e-6, 36e-6]), mu)  # a batch of 2 points
print(
    f"r = 36 um: D = {float(at_36.state.taylor_deformation[0]):.4f}, sigma_vM = {float(at_36.von_mises_stress[0]):.1f} Pa"
)
# sanity checks against the spec table (4 digits as printed there)
assert abs(float(at_36.state.taylor_deformation[0]) - 0.4157) < 1e-4
assert abs(float(at_36.von_mises_stress[0]) - 1744.1) < 0.1
exit_ = None
if not FAST:  # two more solvers to compile: the single-point maximum and the elongational balance
    peak = roscoe.maximum_cell_stress(solution, rc, mu, max_offset=36e-6)  # pub3's largest start, 4.5 R_c
    print(f"maximum cell stress during printing (r = 36 um): {float(peak.von_mises_stress):.1f} Pa")
    exit_ = roscoe.exit_elongation(solution, mu)
    print(
        f"exit (centred cell): elongation rate {float(exit_.elongation_rate):.1f} 1/s, "
        f"cell stress {float(exit_.von_mises_stress):.1f} Pa"
    )

# %%
figure, (left, right) = plt.subplots(1, 2, figsize=(10, 3.8), layout="constrained")
left.plot(r * 1e6, np.asarray(profile.state.taylor_deformation), "o-")
left.set(xlabel="radial position r [µm]", ylabel="Taylor deformation D")
right.plot(r * 1e6, np.asarray(profile.von_mises_stress), "o-", label="cell stress σ_vM")
right.plot(r * 1e6, np.asarray(profile.fluid_stress), ":", label="fluid stress σ_f")
if exit_ is not None:
    right.axhline(float(exit_.von_mises_stress), ls="--", color="C3", label="exit, centred cell")
right.set(xlabel="radial position r [µm]", ylabel="stress [Pa]")
right.legend()
figure.savefig(OUT / "roscoe_nozzle.png", dpi=110)
plt.close("all")
print(f"wrote {OUT / 'roscoe_shear.png'} and {OUT / 'roscoe_nozzle.png'}")
