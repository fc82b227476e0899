# %% [markdown]
# # A cell in plane Couette flow: a lattice Boltzmann / immersed-boundary scene
#
# A neo-Hookean cell (ν = 0.48) sits between two walls moving in opposite directions (pub2 §6.1, thesis
# Fig. 3.5a). The fluid is a D3Q19 lattice Boltzmann solver (`jaxprint.lbm`), the cell a tetrahedral
# hyperelastic body (`jaxprint.hyperelastic`) coupled by the immersed-boundary method (`jaxprint.ibm`); the
# scene (`jaxprint.scene`) compiles exactly these effects into one jitted step. We follow the Taylor
# deformation D(t) and the inclination θ(t) to their steady tank-treading values and compare them with Roscoe
# theory (`jaxprint.roscoe`, viscosity ratio 1: the cell holds the same fluid). Everything is in lattice units.
#
# Fast mode (`JAXPRINT_FAST=1`, used by the test suite): a 3-Δx cell in a small box for a few hundred steps.
# Full mode: the R = 5 cell of `examples/scenes/couette_cell.toml` to γ̇t = 5 (about a minute on 2 cores).

# %%
import os
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from jaxprint import roscoe  # noqa: E402
from jaxprint import scene as sc  # noqa: E402

FAST = os.environ.get("JAXPRINT_FAST") == "1"
OUT = Path(os.environ.get("JAXPRINT_NOTEBOOK_OUTPUT", "notebook-output"))
OUT.mkdir(parents=True, exist_ok=True)

# %% [markdown]
# ## The scene
# The walls move at 0.04 lattice units per step (Mach ≈ 0.07); Ca = ηγ̇/µ sets the cell's shear modulus. The
# fluid starts from the steady linear profile. TRT with the magic parameter Λ = 9/4 and τ⁺ = 2: at a few lattice
# spacings per cell radius the immersed-boundary cell's deformation depends on Λ, and at Λ = 9/4 it does not
# depend on the resolution (`docs/scenes.md`, "Accuracy").

# %%
radius = 3.0 if FAST else 5.0
ca = 0.2 if FAST else 0.1
width = int(10 * radius)
rate = 2 * 0.04 / width
scene = sc.Scene(
    geometry="couette",
    size=dict(width=width, length=int(7 * radius), depth=int(5 * radius)),
    shear_rate=rate,
    relaxation_time=2.0,
    collision="trt",
    magic=2.25,
    cells=(sc.CellSpec(radius=radius, capillary_number=ca, element_size=0.3 if FAST else 0.2),),
)
compiled = sc.compile_scene(scene)
print("grid", compiled.config.shape, "cell vertices", compiled.mesh.points.shape[0])
print("shear modulus µ =", compiled.shear_moduli[0], " Ca =", compiled.capillary_numbers[0])

# %% [markdown]
# ## Run and record D(t), θ(t)

# %%
total = 300 if FAST else int(5 / rate)
block = 50 if FAST else total // 20
state = compiled.initial_state()
times, deformation, inclination, volume = [0.0], [0.0], [45.0], [1.0]
for _ in range(total // block):
    state = compiled.run(state, block)
    obs = compiled.observe(state)
    times.append(int(state.step) * rate)
    deformation.append(float(obs["taylor_deformation"][0]))
    inclination.append(np.degrees(float(obs["inclination"][0])))
    volume.append(float(obs["volume_ratio"][0]))
assert np.all(np.isfinite(np.asarray(state.positions))), "the coupled run must stay finite"
assert abs(volume[-1] - 1) < 0.02, "the cell keeps its volume to ~1 % (ν = 0.48 and the IBM leak)"

# %% [markdown]
# ## Against Roscoe theory
# With Λ = 9/4 the deformation sits a few per cent below Roscoe's at every resolution tried (R = 4 … 10:
# −4 … −6 %; the walls at 5R, the periodic images and ν = 0.48 account for differences of this size), and θ
# agrees to about half a degree. With BGK at τ = 1 (Λ = 1/4) the same cell would deform ~20 % more at R = 5.

# %%
theory = roscoe.steady_shear(ca, 1.0, 1.0)
d_theory, theta_theory = float(theory.taylor_deformation), np.degrees(float(theory.inclination))
print(
    f"final D = {deformation[-1]:.4f} (Roscoe {d_theory:.4f}),  θ = {inclination[-1]:.2f}° (Roscoe {theta_theory:.2f}°)"
)
if not FAST:
    ratio = deformation[-1] / d_theory
    assert 0.915 < ratio < 0.995, ratio  # benchmarks/scene_couette.py: −4 … −6 % at R = 4 … 10
    assert abs(inclination[-1] - theta_theory) < 1.5
else:
    assert 0.0 < deformation[-1] < 1.0 and 0.0 < inclination[-1] < 46.0

fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.5))
ax1.plot(times, deformation, "o-", label="IB-LB")
ax1.axhline(d_theory, color="k", ls="--", label="Roscoe")
ax1.set_xlabel("γ̇ t")
ax1.set_ylabel("Taylor deformation D")
ax1.legend()
ax2.plot(times, inclination, "o-")
ax2.axhline(theta_theory, color="k", ls="--")
ax2.set_xlabel("γ̇ t")
ax2.set_ylabel("inclination θ [deg]")
fig.tight_layout()
fig.savefig(OUT / "couette_cell.png", dpi=120)
plt.close("all")
