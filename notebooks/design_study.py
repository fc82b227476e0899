# %% [markdown]
# # A design study: the fastest printing that keeps the cells below a stress
#
# `jaxprint.design.needle_design` chooses the needle radius and the pressure (the needle length fixed) that
# maximise the throughput Q subject to a maximum cell stress — Roscoe theory for the most loaded cell, centred
# at A − R_c (pub3 method i) — with gradients from JAX through the whole pipeline (pipe flow → local shear →
# Roscoe state) and an augmented-Lagrangian projected-gradient solver (docs/design.md). The optimum is then
# checked against a brute-force grid.
#
# Plain-text notebook ("percent" format): run as a script or open with jupytext. `JAXPRINT_FAST=1` (the test
# suite) skips the trade-off curve and the ink study; figures go to `$JAXPRINT_NOTEBOOK_OUTPUT`.

# %%
import os
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)  # the solvers underneath need float64

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from jaxprint import design, rheology  # noqa: E402

FAST = os.environ.get("JAXPRINT_FAST") == "1"
OUT = Path(os.environ.get("JAXPRINT_NOTEBOOK_OUTPUT", "notebook-output"))
OUT.mkdir(parents=True, exist_ok=True)

ink = rheology.Cross(eta0=6.8, K=1 / 27.9, alpha=0.78)  # pub1's 2.5 % alginate
study = dict(radius=(50e-6, 300e-6), length=28e-3, pressure_drop=(1e4, 5e5))  # m, m, Pa

# %% [markdown]
# ## Maximise Q with the cell stress at most 800 Pa (cells: µ = 1 kPa, R_c = 8 µm, neo-Hookean)

# %%
result = design.needle_design(ink, **study, max_cell_stress=800.0)
print(result.summary())
assert bool(result.converged)

# %% [markdown]
# ## Brute-force check: a 21 × 21 grid over (radius, pressure), then a finer one around its best point

# %%
fun, variables, args = design.needle_problem(ink, **study, max_cell_stress=800.0)
coarse = design.grid_search(fun, variables, args, points=21)
fine = design.grid_search(fun, variables, args, points=21, center=coarse.best_design, width=0.1)
best = int(fine.best)
print(
    f"grid best: Q = {float(fine.quantities['flow_rate'][best]):.4g} m^3/s; optimiser: {float(result.quantities['flow_rate']):.4g} m^3/s"
)
assert float(result.objective) <= float(fine.objective[best]) + 1e-9  # at least as good as every grid point

# %%
grid_q = np.asarray(coarse.quantities["flow_rate"]).reshape(21, 21)
grid_stress = np.asarray(coarse.quantities["max_cell_von_mises_stress"]).reshape(21, 21)
radius = np.asarray(coarse.design["radius"]).reshape(21, 21)
pressure = np.asarray(coarse.design["pressure_drop"]).reshape(21, 21)
figure, ax = plt.subplots(figsize=(5.5, 4), layout="constrained")
contours = ax.contourf(radius * 1e6, pressure / 1e3, np.log10(grid_q), levels=20)
figure.colorbar(contours, label="log10 Q [m³/s]")
ax.contour(radius * 1e6, pressure / 1e3, grid_stress, levels=[800.0], colors="w")
ax.plot(float(result.design["radius"]) * 1e6, float(result.design["pressure_drop"]) / 1e3, "r*", ms=14)
ax.set(xscale="log", yscale="log", xlabel="needle radius [µm]", ylabel="pressure drop [kPa]")
ax.set_title("white: cell stress = 800 Pa; star: optimum", fontsize=9)
figure.savefig(OUT / "design_needle.png", dpi=110)
plt.close("all")

# %% [markdown]
# ## Trade-off: the best throughput for each allowed cell stress (same compiled program, new numbers)

# %%
if not FAST:
    limits = np.geomspace(100.0, 3000.0, 12)
    flows = [
        float(design.needle_design(ink, **study, max_cell_stress=s).quantities["flow_rate"]) for s in limits
    ]
    figure, ax = plt.subplots(figsize=(5, 3.6), layout="constrained")
    ax.loglog(limits, np.asarray(flows) * 1e9 * 60, "o-")
    ax.set(xlabel="allowed cell stress [Pa]", ylabel="best flow rate [µL/min]")
    figure.savefig(OUT / "design_tradeoff.png", dpi=110)
    plt.close("all")

# %% [markdown]
# ## An ink study: the gentlest Cross ink for 1 µL/s through a 100 µm needle that still holds its shape
# Free η0 and K, α fixed; the viscosity at rest (1/s) must stay above 5 Pa s.

# %%
if not FAST:
    gentle = design.ink_design(
        ink,
        {"eta0": (1.0, 100.0), "K": (1e-3, 10.0)},
        radius=100e-6,
        flow_rate=1e-9,
        min_rest_viscosity=5.0,
    )
    print(gentle.summary())
