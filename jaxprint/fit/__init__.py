"""Fits of material parameters to measurements, with uncertainties (one module per experiment type)."""

from . import afm, capillary, rotational, survival
from ._least_squares import FitResult, Parameter, least_squares

__all__ = ["afm", "capillary", "rotational", "survival", "FitResult", "Parameter", "least_squares"]
