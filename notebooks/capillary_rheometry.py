# %% [markdown]
# # Capillary rheometry on the printer
#
# Extrude the ink through a known needle at several pressures, weigh what comes out, and fit a rheology model
# to the pressure–flow data with the exact pipe solver as the forward model (`jaxprint.fit.capillary`,
# docs/fit.md). The data here are the bundled **synthetic** set `examples/alginate_capillary_synthetic.csv`,
# made by `examples/make_capillary_data.py` from pub1's Cross fit (η0 = 6.8 Pa s, K = 1/27.9 s, α = 0.78) with
# 3 % multiplicative noise, so the fit can be checked against the truth.
#
# Plain-text notebook ("percent" format): run it as a script (`python notebooks/capillary_rheometry.py`), or
# open it in Jupyter with jupytext. `JAXPRINT_FAST=1` (set by the test suite) skips the slower cells; figures go
# to `$JAXPRINT_NOTEBOOK_OUTPUT` (default `notebook-output/`).

# %%
import os
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)  # the pipe solver and the fits need float64

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from jaxprint import io  # noqa: E402
from jaxprint.fit import capillary  # noqa: E402

FAST = os.environ.get("JAXPRINT_FAST") == "1"
OUT = Path(os.environ.get("JAXPRINT_NOTEBOOK_OUTPUT", "notebook-output"))
OUT.mkdir(parents=True, exist_ok=True)
ROOT = Path(__file__).resolve().parents[1] if "__file__" in globals() else Path.cwd().parent
DATA = ROOT / "examples" / "alginate_capillary_synthetic.csv"
RADIUS, LENGTH, DENSITY = 275.5e-6, 28e-3, 1000.0  # the 21G needle of pub1 [m], ink density [kg/m^3]
TRUTH = {"eta0": 6.8, "K": 1 / 27.9, "alpha": 0.78}

# %% [markdown]
# ## The data
# The file gives pressures in kPa and mass flow rates in mg/min; `read_capillary_csv` converts to SI.

# %%
table = io.read_capillary_csv(DATA)
pressure = table.pressure_drop  # Pa
flow = table.mass_flow_rate / DENSITY  # kg/s -> m^3/s
print(f"{table.size} points, {pressure.min() / 1e3:.0f}-{pressure.max() / 1e3:.0f} kPa")

# %% [markdown]
# ## Model-free: Rabinowitsch–Mooney
# σ_w = Δp R/(2L), γ̇_w = γ̇_app (3 + b)/4 with b = d ln Q / d ln σ_w: the measured flow curve without a model.

# %%
rm = capillary.rabinowitsch(pressure, flow, radius=RADIUS, length=LENGTH)
for s, g, eta in zip(rm["wall_shear_stress"], rm["wall_shear_rate"], rm["viscosity"], strict=True):
    print(f"  sigma_w = {s:7.1f} Pa   gamma_w = {g:8.1f} 1/s   eta = {eta:.4f} Pa s")

# %% [markdown]
# ## Fit the Cross model (log residuals: every point has the same relative weight)

# %%
fit = capillary.fit(pressure, flow, radius=RADIUS, length=LENGTH, model="cross", residuals="log")
print(fit.summary())
for name, true in TRUTH.items():
    lo, hi = fit.confidence_intervals[name]
    print(f"  {name:6s} fitted {fit.params[name]:.4g} in [{lo:.4g}, {hi:.4g}], generating value {true:.4g}")
    # a sanity check of this notebook: with 3 % noise the 95 % interval holds the generating value here
    assert lo <= true <= hi, name

# %% [markdown]
# ## Which model? (AICc ranking; slower: four fits)

# %%
if not FAST:
    fits, recommendation = capillary.compare(pressure, flow, radius=RADIUS, length=LENGTH)
    for f in fits:
        print(f"  {f.model:15s} AICc = {f.result.aicc:8.2f}")
    print(recommendation)

# %% [markdown]
# ## Figure: data, fit with its 95 % band, and the viscosity curve

# %%
dp = np.geomspace(pressure.min() / 1.5, pressure.max() * 1.5, 60 if not FAST else 12)
q, q_lo, q_hi = fit.predict(dp)
rates = np.geomspace(1.0, 1e4, 100)
figure, (left, right) = plt.subplots(1, 2, figsize=(10, 4), layout="constrained")
left.loglog(pressure / 1e3, flow * 1e9 * 60, "o", label="synthetic data")
left.loglog(dp / 1e3, q * 1e9 * 60, label="Cross fit")
left.fill_between(dp / 1e3, q_lo * 1e9 * 60, q_hi * 1e9 * 60, alpha=0.3, label="95 % band")
left.set(xlabel="pressure drop [kPa]", ylabel="flow rate [µL/min]")
left.legend()
right.loglog(rates, np.asarray(fit.ink.viscosity(rates)), label="fitted Cross model")
right.loglog(rm["wall_shear_rate"], rm["viscosity"], "s", label="Rabinowitsch–Mooney")
right.set(xlabel="shear rate [1/s]", ylabel="viscosity [Pa s]")
right.legend()
figure.savefig(OUT / "capillary_rheometry.png", dpi=110)
plt.close("all")
print(f"wrote {OUT / 'capillary_rheometry.png'}")
