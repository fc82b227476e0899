"""jaxprint: differentiable physics of cells in extrusion bioprinting."""

from . import design, hyperelastic, ibm, lbm, mesh, pipe, printing, rheology, roscoe, runner, scene
from .pipe import PipeSolution, solve
from .rheology import CarreauYasuda, Cross, Newtonian, PowerLaw, Tabulated, make_ink

__all__ = [
    "design",
    "hyperelastic",
    "ibm",
    "lbm",
    "scene",
    "mesh",
    "runner",
    "pipe",
    "printing",
    "rheology",
    "roscoe",
    "solve",
    "PipeSolution",
    "Newtonian",
    "PowerLaw",
    "Cross",
    "CarreauYasuda",
    "Tabulated",
    "make_ink",
]
__version__ = "0.1.0"
