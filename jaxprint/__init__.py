"""jaxprint: differentiable physics of cells in extrusion bioprinting.

The submodules (``jaxprint.pipe``, ``jaxprint.lbm``, ...) and the re-exported names (``solve``, ``Cross``, ...)
are loaded on first use (a module-level ``__getattr__``, PEP 562), so ``import jaxprint`` — and with it the
``jaxprint`` command line's ``--help`` — does not load JAX.
"""

from __future__ import annotations

import importlib
import importlib.util
from typing import TYPE_CHECKING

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
    "HerschelBulkley",
    "Bingham",
    "Casson",
    "Regularized",
    "make_ink",
]
__version__ = "0.1.0"

#: Re-exported name -> the submodule that defines it.
_REEXPORTS = {
    "solve": "pipe",
    "PipeSolution": "pipe",
    "Newtonian": "rheology",
    "PowerLaw": "rheology",
    "Cross": "rheology",
    "CarreauYasuda": "rheology",
    "Tabulated": "rheology",
    "HerschelBulkley": "rheology",
    "Bingham": "rheology",
    "Casson": "rheology",
    "Regularized": "rheology",
    "make_ink": "rheology",
}
_SUBMODULES = frozenset(__all__) - frozenset(_REEXPORTS)

if TYPE_CHECKING:  # what static tools see; at run time everything below is loaded by __getattr__
    from . import design, hyperelastic, ibm, lbm, mesh, pipe, printing, rheology, roscoe, runner, scene
    from .pipe import PipeSolution, solve
    from .rheology import (
        Bingham,
        CarreauYasuda,
        Casson,
        Cross,
        HerschelBulkley,
        Newtonian,
        PowerLaw,
        Regularized,
        Tabulated,
        make_ink,
    )


def __getattr__(name: str):
    if name in _SUBMODULES or (
        not name.startswith("_") and importlib.util.find_spec(f"{__name__}.{name}") is not None
    ):  # jaxprint.pipe, and any other public submodule (jaxprint.fit, jaxprint.io, ...), as before
        return importlib.import_module(f".{name}", __name__)  # the import sets the attribute too
    if name in _REEXPORTS:
        value = getattr(importlib.import_module(f".{_REEXPORTS[name]}", __name__), name)
        globals()[name] = value  # later look-ups skip __getattr__
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
