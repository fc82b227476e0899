# %% [markdown]
# # AFM compression: simulate a cell, fit E and w, compare with Hertz
#
# A REF52-sized fibroblast (R = 8.6 µm, pub2 §4) compressed between frictionless plates: the tetrahedral
# Mooney–Rivlin cell model (`jaxprint.afm`, `jaxprint.hyperelastic`) gives the force–deformation curve, which
# turns up sharply beyond ~40 % compression, earlier for smaller w. We make a synthetic "measured" curve from
# the cached master curves F = E R² f_w(δ) with noise, fit E and w with uncertainties (`jaxprint.fit.afm`), and
# show that a Hertz fit cannot follow the upturn.
#
# Fast mode (`JAXPRINT_FAST=1`, used by the tests): master curves only, plus one short simulated curve on the
# coarse cached mesh as a cross-check. Full mode: a 20-point simulated curve on the 6039-tetrahedron mesh.

# %%
import os
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from jaxprint import afm, hyperelastic, mesh  # noqa: E402
from jaxprint.fit import afm as fit_afm  # noqa: E402

FAST = os.environ.get("JAXPRINT_FAST") == "1"
OUT = Path(os.environ.get("JAXPRINT_NOTEBOOK_OUTPUT", "notebook-output"))
OUT.mkdir(parents=True, exist_ok=True)

# %% [markdown]
# ## A synthetic measurement: E = 200 Pa, w = 0.4, 0.3 nN noise

# %%
radius, E_true, w_true = 8.6e-6, 200.0, 0.4
delta = np.linspace(0.05, 0.6, 25)


def master(d):
    return np.asarray(fit_afm.master_force(np.asarray(d), w_true, 0.48))  # cached F/(E R²) over (δ, w, ν)


model = E_true * radius**2 * master(delta)
rng = np.random.default_rng(1)
measured = model + rng.normal(0.0, 0.3e-9, delta.size)
data = fit_afm.AFMData(deformation=delta, force=measured, radius=radius, sigma=np.full(delta.size, 0.3e-9))

# %% [markdown]
# ## Fit E and w, and a Hertz fit for comparison

# %%
result = fit_afm.fit(data)
E_err = float(result.result.stderr["E"])
print(f"E = {result.E:.1f} ± {E_err:.1f} Pa (true {E_true}),  w = {result.w:.3f} (true {w_true})")
assert abs(result.E - E_true) < 5 * E_err + 1.0, "the fit recovers the generating E within its uncertainty"
assert abs(result.w - w_true) < 0.15
hertz = fit_afm.fit_hertz(data)
rss_model = float(np.sum(((result.predict(delta) - measured) / 0.3e-9) ** 2))
rss_hertz = float(np.sum(((hertz.predict(delta) - measured) / 0.3e-9) ** 2))
print(f"chi² model {rss_model:.1f}, Hertz {rss_hertz:.1f}  (Hertz E = {hertz.E:.1f} Pa)")
assert rss_hertz > 10 * rss_model, "Hertz cannot follow the strain hardening"

# %% [markdown]
# ## Cross-check against a direct simulation
# The master curves were simulated on the 6039-tetrahedron mesh; a direct simulation of the same cell on a
# coarser mesh (fast mode) is stiffer by the mesh error documented in `docs/afm.md` (about 10 % at h = 0.2).

# %%
h = 0.2 if FAST else 0.15
points = np.array([0.1, 0.3]) if FAST else np.linspace(0.03, 0.6, 20)
cell = mesh.scaled(mesh.default_sphere(h), radius)
material = hyperelastic.MooneyRivlin(E=E_true, nu=0.48, w=w_true)
curve = afm.compress(cell, material, points)
ratio = np.asarray(curve.force) / (E_true * radius**2 * master(points))
print("simulated / master curve:", np.round(ratio, 3))
assert np.all(np.abs(ratio - 1) < (0.2 if FAST else 0.05))

fig, ax = plt.subplots(figsize=(5, 3.5))
ax.errorbar(delta, measured * 1e9, yerr=0.3, fmt="o", ms=3, label="synthetic data")
ax.plot(delta, result.predict(delta) * 1e9, label=f"fit: E = {result.E:.0f} Pa, w = {result.w:.2f}")
ax.plot(delta, hertz.predict(delta) * 1e9, "--", label=f"Hertz: E = {hertz.E:.0f} Pa")
ax.plot(points, np.asarray(curve.force) * 1e9, "s", label=f"simulated (h = {h})")
ax.set_xlabel("deformation δ")
ax.set_ylabel("force [nN]")
ax.legend(fontsize=8)
fig.tight_layout()
fig.savefig(OUT / "afm_fitting.png", dpi=120)
plt.close("all")
