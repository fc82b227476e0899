"""Physical quantities typed by people: ``"275.5 um"``, ``"2 bar"``, ``"141 uL/h"`` → floats in SI units.

Parsing is done by `pint <https://pint.readthedocs.io>`_ with one registry, created on first use and cached
(:func:`registry`). The registry uses exact decimal arithmetic, so a conversion is rounded once, at the end:
``parse_quantity("275.5um", "m", "radius") == 275.5e-6`` holds exactly.

Also a table of nominal needle inner diameters by gauge (:func:`gauge_inner_radius`).
"""

from __future__ import annotations

import functools
import math
import numbers
import re
from decimal import Decimal
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pint is imported by registry(), on first use
    import pint

__all__ = [
    "registry",
    "use_cache_folder",
    "parse_quantity",
    "GAUGE_INNER_DIAMETER_UM",
    "gauge_inner_radius",
    "gauge_number",
]

#: Typographic characters people paste from papers and data sheets, mapped to what pint parses.
#: (pint itself reads µ/μ and superscript exponents such as "m³" and "s⁻¹".)
_TYPOGRAPHY = str.maketrans({"·": "*", "⋅": "*", "×": "*", "−": "-"})

#: Examples shown in error messages, by SI unit (the ``unit`` argument of ``parse_quantity``).
_EXAMPLES = {
    "m": "'275.5um', '0.551 mm'",
    "Pa": "'100kPa', '2 bar'",
    "Pa/m": "'-3.5e6', '-3.5 MPa/m'",
    "m^3/s": "'1e-9 m^3/s', '141 uL/h', '1 ml/min'",
    "Pa*s": "'6.8 Pa*s', '5 mPa·s'",
    "s": "'0.0358 s', '1/27.9 s'",
    "1/s": "'27.9 1/s', '100 s^-1'",
}


_cache_folder: Path | None = None


def use_cache_folder(folder) -> None:
    """Let pint keep its parsed unit definitions in ``folder`` (``None``: parse them on every start).

    The command line does this (its cache folder, ``jaxprint.cli.main.cache_dir``): reading pint's definition
    files takes most of a second, its cached form a tenth. Only a registry not created yet is affected.
    """
    global _cache_folder
    _cache_folder = None if folder is None else Path(folder)


@functools.cache
def registry() -> pint.UnitRegistry:
    """The module's unit registry (created on first use; decimal arithmetic for exact prefixes)."""
    import pint

    if _cache_folder is not None:
        try:
            return pint.UnitRegistry(non_int_type=Decimal, cache_folder=_cache_folder)
        except OSError:  # an unwritable cache folder only costs time
            pass
    return pint.UnitRegistry(non_int_type=Decimal)


def _describe(unit: str) -> str:
    if unit in ("", "1"):
        return "a dimensionless number"
    examples = _EXAMPLES.get(unit)
    return f"a quantity in {unit}" + (f" (e.g. {examples}, or a bare number in {unit})" if examples else "")


def parse_quantity(value, unit: str, name: str) -> float:
    """Convert ``value`` to a float in the SI unit ``unit``.

    Args:
        value: a number (taken as already in SI units) or a text such as ``"100um"``, ``"100 µm"``,
            ``"200kPa"``, ``"5 mPa·s"``, ``"141 uL/h"``, ``"1/27.9 s"``; a bare number in a text (``"50e-6"``)
            is also taken as SI.
        unit: the SI unit of the result as pint spells it: ``"m"``, ``"Pa"``, ``"Pa/m"``, ``"m^3/s"``,
            ``"Pa*s"``, ``"s"``, ``"1/s"``, ``"Pa*s^0.22"``…; ``""`` for a dimensionless number.
        name: the parameter's name, used in error messages (e.g. ``"--radius"``).

    Raises:
        ValueError: naming ``name``, the given text and the expected unit, if the text cannot be parsed, has
            the wrong dimension, or is not finite.
    """
    expected = _describe(unit)
    if isinstance(value, bool) or not isinstance(value, numbers.Real | str):
        raise ValueError(f"{name}: expected {expected}, got {value!r}")
    if isinstance(value, numbers.Real):
        result = float(value)
    else:
        text = value.strip().translate(_TYPOGRAPHY)
        if not text:
            raise ValueError(f"{name}: expected {expected}, got an empty text")
        result = _parse_text(text, unit, name, value, expected)
    if not math.isfinite(result):
        raise ValueError(f"{name}: {value!r} is not finite; expected {expected}")
    return result


_BARE_NUMBER = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")


def _parse_text(text: str, unit: str, name: str, original: str, expected: str) -> float:
    if _BARE_NUMBER.match(text) or text.lower().lstrip("+-") in ("nan", "inf", "infinity"):
        return float(text)
    ureg = registry()
    target = ureg.Quantity(1, unit or "dimensionless")
    try:
        quantity = ureg.Quantity(text)
    except Exception as error:  # pint raises many types (UndefinedUnitError, tokenizer and syntax errors)
        reason = str(error) or "malformed expression"
        raise ValueError(f"{name}: cannot parse {original!r} as {expected}: {reason}") from None
    if quantity.units == ureg.dimensionless:  # "1/27.9", "2*3": a bare number, taken as SI ("5 %" is not)
        return float(quantity.magnitude)
    if not quantity.is_compatible_with(target):
        raise ValueError(
            f"{name}: {original!r} ({quantity:~}) has the dimension {quantity.dimensionality}, but "
            f"{expected} was expected"
        )
    return float(quantity.to(target.units).magnitude)


# ------------------------------------------------------------------------------------------ needle gauges

#: Nominal inner diameters [µm] of blunt stainless needles by gauge.
#:
#: Convention: the nominal inner diameter of standard *precision (general-purpose) dispensing tips* as
#: printed in dispensing-tip manufacturers' charts (14G 1.54 mm, 15G 1.36, 16G 1.19, 18G 0.84, 20G 0.61,
#: 21G 0.51, 22G 0.41, 23G 0.33, 25G 0.25, 27G 0.20, 30G 0.15, 32G 0.10 mm). Gauges those charts do not list
#: (17, 19, 24, 26, 28, 29, 31, 33, 34) take the nominal inner diameter of regular-wall hypodermic tubing (as
#: in the common "needle gauge comparison chart"), rounded to 0.01 mm and capped at the next larger gauge's
#: value so that the table never increases with the gauge number. These are typical chart values, not one
#: manufacturer's data sheet: measure your needle.
GAUGE_INNER_DIAMETER_UM: dict[int, int] = {
    14: 1540,
    15: 1360,
    16: 1190,
    17: 1070,  # regular-wall hypodermic 1.067 mm
    18: 840,
    19: 690,  # regular-wall hypodermic 0.686 mm
    20: 610,
    21: 510,
    22: 410,
    23: 330,
    24: 310,  # regular-wall hypodermic 0.311 mm
    25: 250,
    26: 250,  # regular-wall hypodermic 0.260 mm, capped at the 25G tip value
    27: 200,
    28: 180,  # regular-wall hypodermic 0.184 mm
    29: 180,  # regular-wall hypodermic 0.184 mm
    30: 150,
    31: 130,  # regular-wall hypodermic 0.133 mm
    32: 100,
    33: 100,  # regular-wall hypodermic 0.108 mm, capped at the 32G tip value
    34: 80,  # regular-wall hypodermic 0.0826 mm
}

_GAUGE_TEXT = re.compile(r"^\s*(\d+)\s*(g|ga|gauge)?\s*$", re.IGNORECASE)


def gauge_inner_radius(gauge, name: str = "gauge") -> float:
    """Nominal inner radius [m] of a blunt dispensing needle of the given gauge (14…34).

    ``gauge`` is an integer or a text such as ``"21"``, ``"21G"`` or ``"21 ga"``. The values are the nominal
    inner diameters of :data:`GAUGE_INNER_DIAMETER_UM` (precision dispensing tips; see there for the
    convention), halved: e.g. 18G 0.84 mm, 20G 0.61 mm, 21G 0.51 mm, 22G 0.41 mm, 23G 0.33 mm, 25G 0.25 mm,
    27G 0.20 mm, 30G 0.15 mm inner diameter.

    Nominal is not actual: inner diameters vary between manufacturers and wall types (thin-wall needles of
    the same gauge are wider), and the flow rate scales roughly with the radius to the power 3 + 1/n. Measure
    the needle you print with and pass its radius: the thesis's B-Braun 21G cannula (pub1) has an inner
    diameter of 551 µm, not the 510 µm of this table.

    Raises:
        ValueError: naming ``name``, for a gauge outside 14…34 or a text that is not a gauge number.
    """
    return GAUGE_INNER_DIAMETER_UM[gauge_number(gauge, name)] / 2e6  # µm diameter -> m radius, rounded once


def gauge_number(gauge, name: str = "gauge") -> int:
    """The tabulated gauge number of ``21``, ``21.0``, ``"21"``, ``"21G"`` or ``"21 ga"``.

    Raises:
        ValueError: naming ``name``, the given value and the valid gauges (14…34).
    """
    number = None
    if isinstance(gauge, numbers.Real) and not isinstance(gauge, bool) and float(gauge).is_integer():
        number = int(gauge)
    elif isinstance(gauge, str) and (match := _GAUGE_TEXT.match(gauge)):
        number = int(match.group(1))
    if number not in GAUGE_INNER_DIAMETER_UM:
        valid = f"{min(GAUGE_INNER_DIAMETER_UM)}..{max(GAUGE_INNER_DIAMETER_UM)}"
        raise ValueError(f"{name}: {gauge!r} is not a tabulated needle gauge; valid gauges are {valid}")
    return number
