"""Fits of material parameters to measurements, with uncertainties (one module per experiment type).

The experiment modules (``afm``, ``capillary``, ``rotational``, ``survival``) are imported on first use, so a
command that fits capillary data does not load the AFM models."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from ._least_squares import FitResult, Parameter, least_squares

__all__ = ["afm", "capillary", "rotational", "survival", "FitResult", "Parameter", "least_squares"]
_SUBMODULES = frozenset({"afm", "capillary", "rotational", "survival"})

if TYPE_CHECKING:  # what static tools see
    from . import afm, capillary, rotational, survival


def __getattr__(name: str):
    if name in _SUBMODULES:
        return importlib.import_module(f".{name}", __name__)  # the import sets the attribute too
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
