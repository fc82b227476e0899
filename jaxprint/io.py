"""Files in and out: measured flow curves (viscosity or shear stress against shear rate) and capillary
pressure–flow data (CSV), radial profile tables (CSV) and figures.

Everything returned or written is in SI units. Writers never overwrite an existing file unless asked to.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import re
import textwrap
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from .units import parse_quantity

__all__ = [
    "read_table_rows",
    "FlowCurveTable",
    "read_flow_curve_csv",
    "read_viscosity_csv",
    "CapillaryTable",
    "read_capillary_csv",
    "write_profiles_csv",
    "write_profiles_plot",
    "check_can_write",
    "check_plot_suffix",
]

#: Recognised column names (compared after lower-casing and turning spaces and hyphens into "_").
SHEAR_RATE_NAMES = ("shear_rate", "gamma_dot", "rate", "shearrate", "γ̇")
VISCOSITY_NAMES = ("viscosity", "eta", "η", "shear_viscosity", "dynamic_viscosity")
STRESS_NAMES = ("shear_stress", "stress", "tau", "τ")

_HEADER_CELL = re.compile(r"^(?P<name>[^\[(]*?)\s*(?:[\[(](?P<unit>.*)[\])])?$")
_DELIMITERS = (",", ";", "\t")


def _normalise(name: str) -> str:
    return re.sub(r"[\s\-]+", "_", name.strip().lower())


def split_header_cell(cell: str) -> tuple[str, str | None]:
    """``"viscosity [mPa s]"`` -> (``"viscosity"``, ``"mPa s"``); the unit is ``None`` if absent."""
    match = _HEADER_CELL.match(cell.strip())
    if match is None:  # unbalanced brackets: treat the whole cell as a name
        return _normalise(cell), None
    unit = match.group("unit")
    return _normalise(match.group("name")), (unit.strip() or None) if unit is not None else None


def find_column(names: list[str], accepted: tuple[str, ...], what: str, where: str, header: list[str]) -> int:
    hits = [i for i, name in enumerate(names) if name in accepted]
    if not hits:
        raise ValueError(
            f"{where}: no {what} column; the header has {header}, expected a column named "
            f"{' / '.join(accepted[:4])} (case-insensitive, optional unit as in '{accepted[0]} [unit]')"
        )
    if len(hits) > 1:
        raise ValueError(f"{where}: more than one {what} column: {[header[i] for i in hits]}")
    return hits[0]


@dataclasses.dataclass(frozen=True)
class FlowCurveTable:
    """A measured flow curve read from a CSV file (SI units; one entry per data row, in the file's order).

    ``viscosity`` [Pa s] is the file's viscosity column, or η = σ/γ̇ of its shear-stress column (``given`` says
    which: ``"viscosity"`` or ``"shear_stress"``); ``sigma`` is the standard deviation of each viscosity
    [Pa s] (``None`` without a sigma column). ``columns`` maps each key found (``shear_rate``, ``viscosity``
    or ``shear_stress``, ``sigma``) to its header cell as written; ``lines`` are the data rows' line numbers.
    """

    path: Path
    shear_rate: np.ndarray
    viscosity: np.ndarray
    sigma: np.ndarray | None
    given: str
    columns: dict
    lines: tuple

    @property
    def size(self) -> int:
        return int(self.shear_rate.size)


#: column key -> (SI unit as pint spells it, what it is, example unit for messages)
_FLOW_CURVE_UNITS = {
    "shear_rate": ("1/s", "shear rate", "1/min"),
    "viscosity": ("Pa*s", "viscosity", "mPa s"),
    "shear_stress": ("Pa", "shear stress", "kPa"),
}


def column_factor(
    unit: str | None,
    si_unit: str,
    where: str,
    column: str,
    what: str | None = None,
    example: str | None = None,
) -> float:
    """The factor that converts a column in ``unit`` (the text in a header's brackets) to ``si_unit``.

    No unit (``None``, ``""``) and, for a dimensionless column (``si_unit = ""``), ``"-"`` or ``"1"`` mean SI;
    ``"%"`` is 0.01 for a dimensionless column. Anything else goes through pint (:func:`jaxprint.units.
    parse_quantity`). Raises ValueError naming the place ``where`` (file and line), the column, the unit and
    what was expected (``what``, e.g. "viscosity"; ``example``, e.g. "mPa s")."""
    if unit is None or not unit.strip():
        return 1.0
    unit = unit.strip()
    if si_unit == "" and unit in ("-", "1"):
        return 1.0
    if unit == "%":
        if si_unit != "":
            raise ValueError(f"{where}, column {column!r}: '%' is not a unit of {what or si_unit}")
        return 0.01
    try:
        return parse_quantity(f"1 {unit}", si_unit, "unit")
    except ValueError:
        expected = f" (expected {si_unit or 'a ratio'} or a multiple" + (
            f", e.g. {example})" if example else ")"
        )
        raise ValueError(
            f"{where}, column {column!r}: unit {unit!r} is not a unit of {what or si_unit or 'ratio'}{expected}"
        ) from None


def _unit_factor(unit: str | None, key: str, where: str, cell: str) -> float:
    si_unit, what, example = _FLOW_CURVE_UNITS[key]
    return column_factor(unit, si_unit, where, cell, what, example)


def read_flow_curve_csv(path, *, sigma: bool = True) -> FlowCurveTable:
    """Read a measured flow curve (a rotational-rheometer sweep) from a CSV file, in SI units.

    The header row names a shear-rate column (``shear_rate``, ``shear rate``, ``gamma_dot`` or ``rate``) and a
    viscosity column (``viscosity``, ``eta``) or a shear-stress column (``shear_stress``, ``stress``, ``tau``;
    then η = σ/γ̇), case-insensitively, with units in brackets or parentheses, e.g.
    ``shear rate [1/s], viscosity [mPa s]`` or ``shear rate (1/s); shear stress (Pa)``, converted with
    :func:`jaxprint.units.parse_quantity`; a column without a unit is in SI (1/s, Pa s, Pa). With both a
    viscosity and a stress column the viscosity is used. Optional: a ``sigma`` column, the standard deviation
    of each viscosity — or of each stress, if its unit is one of stress or it has no unit and the file gives
    stresses — (``sigma=False``: ignored). Other columns are ignored.

    Cells are separated by commas, semicolons or tabs (whichever the header uses); in a file separated by
    semicolons or tabs a decimal comma is accepted (``1,5`` = 1.5). Blank lines and lines starting with ``#``
    are skipped. Rows keep the file's order; repeated shear rates are allowed.

    Raises:
        ValueError: naming the file, line and column, for a missing header or column, a unit of the wrong
            kind, a missing or non-numeric cell, more cells than the header has, a non-positive or non-finite
            value, or fewer than 2 data rows.
        OSError: if the file cannot be read.
    """
    path = Path(path)
    where, header, rows, delimiter = _read_rows(path)
    example = "'shear rate [1/s], viscosity [Pa s]' or 'shear rate [1/s], shear stress [Pa]'"
    if all(is_number(cell) for cell in header):
        raise ValueError(f"{where}: no header row; the first line must name the columns, e.g. {example}")
    split = [split_header_cell(cell) for cell in header]
    names = [name for name, _ in split]
    rate_index = find_column(names, SHEAR_RATE_NAMES, "shear-rate", where, header)
    viscosity_index = _optional_column(names, VISCOSITY_NAMES, "viscosity", where, header)
    stress_index = _optional_column(names, STRESS_NAMES, "shear-stress", where, header)
    if viscosity_index is None and stress_index is None:
        raise ValueError(
            f"{where}: no viscosity column (nor a shear-stress column); the header has {header}, expected a "
            f"column named {' / '.join(VISCOSITY_NAMES[:3])} or {' / '.join(STRESS_NAMES[:3])} "
            f"(case-insensitive, optional unit), e.g. {example}"
        )
    given = "viscosity" if viscosity_index is not None else "shear_stress"
    index = {"shear_rate": rate_index, given: viscosity_index if given == "viscosity" else stress_index}
    factors = {key: _unit_factor(split[i][1], key, where, header[i]) for key, i in index.items()}
    sigma_index = _optional_column(names, SIGMA_NAMES, "sigma", where, header) if sigma else None
    sigma_per_stress = given == "shear_stress"  # sigma of a stress: divided by the shear rate as well
    if sigma_index is not None:
        index["sigma"] = sigma_index
        unit = split[sigma_index][1]
        if unit is None:
            factors["sigma"] = factors[given]
        else:
            try:
                factors["sigma"] = _unit_factor(unit, "viscosity", where, header[sigma_index])
                sigma_per_stress = False
            except ValueError:
                try:
                    factors["sigma"] = _unit_factor(unit, "shear_stress", where, header[sigma_index])
                    sigma_per_stress = True
                except ValueError:
                    raise ValueError(
                        f"{where}, column {header[sigma_index]!r}: unit {unit!r} is neither a unit of viscosity "
                        f"nor one of shear stress (the standard deviation of column {header[index[given]]!r}, "
                        "e.g. mPa s or Pa)"
                    ) from None

    decimal_comma = delimiter != ","
    values: dict[str, list[float]] = {key: [] for key in index}
    row_lines: list[int] = []
    for number, row in rows:
        extra = [cell for cell in row[len(header) :] if cell]
        if extra:
            hint = (
                "; a decimal comma in a comma-separated file? separate the cells by ';' or tabs to use decimal "
                "commas"
                if delimiter == ","
                else ""
            )
            raise ValueError(
                f"{path}: line {number}: {len(row)} cells, but the header ({where}) has {len(header)}{hint}"
            )
        for key, i in index.items():
            here = f"{path}: line {number}, column {header[i]!r}"
            if i >= len(row) or not row[i]:
                raise ValueError(
                    f"{here}: missing value (the row has {len(row)} cells, the header {len(header)})"
                )
            cell = row[i]
            value = parse_number(cell, decimal_comma)
            if value is None:
                raise ValueError(f"{here}: {cell!r} is not a number")
            value *= factors[key]
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{here}: {cell!r} must be a finite number > 0")
            values[key].append(value)
        row_lines.append(number)
    if len(row_lines) < 2:
        raise ValueError(f"{path}: need at least 2 data rows below the header, got {len(row_lines)}")

    arrays = {key: np.asarray(v, dtype=np.float64) for key, v in values.items()}
    shear_rate = arrays["shear_rate"]
    viscosity = arrays["viscosity"] if given == "viscosity" else arrays["shear_stress"] / shear_rate
    deviation = arrays.get("sigma")
    if deviation is not None and sigma_per_stress:
        deviation = deviation / shear_rate
    return FlowCurveTable(
        path=path,
        shear_rate=shear_rate,
        viscosity=viscosity,
        sigma=deviation,
        given=given,
        columns={key: header[i] for key, i in index.items()},
        lines=tuple(row_lines),
    )


def read_viscosity_csv(path) -> tuple[np.ndarray, np.ndarray]:
    """Read measured viscosities η_i(γ̇_i) from a CSV file, sorted by shear rate, in SI units.

    The file needs a header row naming a shear-rate column (``shear_rate``, ``shear rate``, ``gamma_dot`` or
    ``rate``; in 1/s) and a viscosity column (``viscosity`` or ``eta``; in Pa s) or a shear-stress column
    (``shear_stress``, ``stress``, ``tau``; in Pa; then η = σ/γ̇), case-insensitively; other columns are
    ignored. A header cell may carry a unit in brackets, e.g. ``viscosity [mPa s]`` or ``shear rate (1/min)``,
    converted with :func:`jaxprint.units.parse_quantity`. Cells are separated by commas, semicolons or tabs
    (whichever the header uses; with semicolons or tabs decimal commas are accepted); blank lines and lines
    starting with ``#`` are skipped. The reading is :func:`read_flow_curve_csv`'s.

    Returns:
        (shear_rate [1/s], viscosity [Pa s]) as float64 arrays, in increasing shear rate.

    Raises:
        ValueError: naming the file, line and column, for a missing header or column, a non-numeric cell,
            a non-positive or non-finite value, a repeated shear rate, or fewer than 2 data rows.
        OSError: if the file cannot be read.
    """
    table = read_flow_curve_csv(path, sigma=False)
    order = np.argsort(table.shear_rate, kind="stable")
    shear_rate, viscosity = table.shear_rate[order], table.viscosity[order]
    repeated = np.flatnonzero(np.diff(shear_rate) == 0)
    if repeated.size:
        i = repeated[0]
        first, second = sorted((table.lines[order[i]], table.lines[order[i + 1]]))
        raise ValueError(
            f"{table.path}: lines {first} and {second}: the shear rate {shear_rate[i]:g} 1/s appears twice "
            "(average repeated measurements first)"
        )
    return shear_rate, viscosity


def read_table_rows(path) -> tuple[str, list[str], list[tuple[int, list[str]]]]:
    """The rows of a delimited text table: ``(where, header cells, [(line number, cells), ...])``.

    Blank lines and lines starting with ``#`` are skipped; the delimiter is whichever of comma, semicolon or tab
    the header uses; ``where`` is ``"<path>: line <n>"`` of the header, for error messages. Shared by every CSV
    reader (flow curves, capillary and AFM curves).

    Raises:
        ValueError: if the file has no non-comment line, or is not UTF-8 text (naming the line and column).
    """
    return _read_rows(path)[:3]


def _read_rows(path) -> tuple[str, list[str], list[tuple[int, list[str]]], str]:
    """:func:`read_table_rows` and the delimiter it found."""
    path = Path(path)
    data = path.read_bytes()
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        line = data.count(b"\n", 0, error.start) + 1
        column = error.start - data.rfind(b"\n", 0, error.start)
        raise ValueError(
            f"{path}: line {line}, column {column}: byte 0x{data[error.start]:02x} is not UTF-8 text; save the "
            "file as UTF-8 (spreadsheets: 'CSV UTF-8'; a Latin-1 'µ' or '°' in a unit is a common cause)"
        ) from None
    with io.StringIO(text, newline="") as handle:  # lines end at \n, \r\n or \r, as when reading the file
        lines = [(number, line.rstrip("\r\n")) for number, line in enumerate(handle, start=1)]
    lines = [(number, text) for number, text in lines if text.strip() and not text.lstrip().startswith("#")]
    if not lines:
        raise ValueError(f"{path}: no header row (the file is empty)")
    header_line, header_text = lines[0]
    delimiter = next((d for d in _DELIMITERS if d in header_text), ",")

    def cells(text: str) -> list[str]:
        return [cell.strip() for cell in next(csv.reader([text], delimiter=delimiter))]

    return (
        f"{path}: line {header_line}",
        cells(header_text),
        [(number, cells(text)) for number, text in lines[1:]],
        delimiter,
    )


def is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def parse_number(text: str, decimal_comma: bool = False) -> float | None:
    """The number in a table cell, or ``None`` if it is not one. With ``decimal_comma``, a cell with one comma
    and no point is read with the comma as the decimal separator (``"1,5"`` -> 1.5; ``"1.000,5"`` is not a
    number): what spreadsheets in many locales write into files separated by semicolons or tabs."""
    if decimal_comma and text.count(",") == 1 and "." not in text:
        text = text.replace(",", ".")
    try:
        return float(text)
    except ValueError:
        return None


# ------------------------------------------------------------------------------------------ capillary data

#: Column names of capillary data (compared like the viscosity table's: lower case, spaces/hyphens -> "_").
PRESSURE_NAMES = ("pressure_drop", "pressure", "delta_p", "dp", "δp")  # "Δp" is lower-cased to "δp"
FLOW_RATE_NAMES = ("flow_rate", "volumetric_flow_rate", "volume_flow_rate", "flow", "q")
MASS_FLOW_RATE_NAMES = ("mass_flow_rate", "mass_flow", "mass_rate", "m_dot", "mdot")
SIGMA_NAMES = ("sigma", "std", "stdev", "standard_deviation", "uncertainty", "σ")
RADIUS_NAMES = ("radius", "inner_radius", "r")
DIAMETER_NAMES = ("diameter", "inner_diameter", "d")
LENGTH_NAMES = ("length", "needle_length", "l")

#: column key -> (accepted names, SI unit, what it is, example unit for messages)
_CAPILLARY_COLUMNS = {
    "pressure_drop": (PRESSURE_NAMES, "Pa", "pressure drop", "kPa"),
    "flow_rate": (FLOW_RATE_NAMES, "m^3/s", "volumetric flow rate", "uL/min"),
    "mass_flow_rate": (MASS_FLOW_RATE_NAMES, "kg/s", "mass flow rate", "mg/min"),
    "sigma": (SIGMA_NAMES, None, "flow-rate standard deviation", "the flow column's unit"),
    "radius": (RADIUS_NAMES, "m", "needle radius", "um"),
    "diameter": (DIAMETER_NAMES, "m", "needle diameter", "um"),
    "length": (LENGTH_NAMES, "m", "needle length", "mm"),
}


@dataclasses.dataclass(frozen=True)
class CapillaryTable:
    """Capillary pressure–flow data read from a CSV file (SI units; one entry per data row).

    Exactly one of ``flow_rate`` [m³/s] and ``mass_flow_rate`` [kg/s] is set; ``sigma`` (the standard
    deviation of each flow value, in the SI unit of that column), ``radius`` and ``length`` [m] are ``None``
    unless the file has those columns (``radius`` is also set from a ``diameter`` column). ``columns`` maps
    each key found to its header cell as written, ``lines`` are the data rows' line numbers.
    """

    path: Path
    pressure_drop: np.ndarray
    flow_rate: np.ndarray | None
    mass_flow_rate: np.ndarray | None
    sigma: np.ndarray | None
    radius: np.ndarray | None
    length: np.ndarray | None
    columns: dict
    lines: tuple

    @property
    def size(self) -> int:
        return int(self.pressure_drop.size)


def _optional_column(names: list[str], accepted: tuple[str, ...], what: str, where: str, header: list[str]):
    hits = [i for i, name in enumerate(names) if name in accepted]
    if len(hits) > 1:
        raise ValueError(f"{where}: more than one {what} column: {[header[i] for i in hits]}")
    return hits[0] if hits else None


def read_capillary_csv(path) -> CapillaryTable:
    """Read capillary-rheometer data (pressure drop and flow rate per row) from a CSV file, in SI units.

    The header row names a pressure column (``pressure_drop``, ``pressure``, ``dp``) and either a volumetric
    flow column (``flow_rate``, ``Q``) or a mass flow column (``mass_flow_rate``, ``mass_flow``), with units in
    brackets or parentheses, e.g. ``pressure_drop [kPa], flow_rate [uL/min]`` or
    ``pressure [kPa], mass_flow_rate [mg/min]``; a column without a unit is in SI (Pa, m³/s, kg/s, m). Optional
    columns: ``sigma`` (standard deviation of each flow value; without a unit it is in the flow column's
    unit), and per-row needle dimensions ``radius`` or ``diameter`` and ``length`` (several needles in one
    file). Other columns are ignored. Cells are separated by commas, semicolons or tabs (whichever the header
    uses); blank lines and lines starting with ``#`` are skipped. Rows keep the file's order.

    Raises:
        ValueError: naming the file, line and column, for a missing header or column, both or neither flow
            column, a unit of the wrong kind, a missing or non-numeric cell, a non-positive or non-finite
            value, or fewer than 2 data rows.
        OSError: if the file cannot be read.
    """
    path = Path(path)
    where, header, rows = read_table_rows(path)
    example = "'pressure_drop [kPa], flow_rate [uL/min]' or 'pressure [kPa], mass_flow_rate [mg/min]'"
    if all(is_number(cell) for cell in header):
        raise ValueError(f"{where}: no header row; the first line must name the columns, e.g. {example}")
    split = [split_header_cell(cell) for cell in header]
    names = [name for name, _ in split]
    index = {
        key: _optional_column(names, accepted, what, where, header)
        for key, (accepted, _, what, _) in _CAPILLARY_COLUMNS.items()
    }
    if index["pressure_drop"] is None:
        raise ValueError(
            f"{where}: no pressure-drop column; the header has {header}, expected a column named "
            f"{' / '.join(PRESSURE_NAMES[:3])} with its unit, e.g. {example}"
        )
    if (index["flow_rate"] is None) == (index["mass_flow_rate"] is None):
        found = "both" if index["flow_rate"] is not None else "neither"
        raise ValueError(
            f"{where}: need exactly one flow column, a volumetric flow rate ({' / '.join(FLOW_RATE_NAMES[:2])}) "
            f"or a mass flow rate ({' / '.join(MASS_FLOW_RATE_NAMES[:2])}); the header {header} has {found}"
        )
    if index["radius"] is not None and index["diameter"] is not None:
        raise ValueError(
            f"{where}: give the needle size per row as radius or as diameter, not both "
            f"({header[index['radius']]!r}, {header[index['diameter']]!r})"
        )
    flow_key = "flow_rate" if index["flow_rate"] is not None else "mass_flow_rate"
    present = {key: i for key, i in index.items() if i is not None}

    factors = {}
    for key in sorted(present, key=lambda k: k == "sigma"):  # sigma last: it may take the flow column's unit
        i = present[key]
        unit = split[i][1]
        si_unit, what, hint = _CAPILLARY_COLUMNS[key][1:]
        if key == "sigma":
            si_unit = _CAPILLARY_COLUMNS[flow_key][1]
            if unit is None:
                factors[key] = factors[flow_key]
                continue
        if unit is None:
            factors[key] = 1.0
            continue
        try:
            factors[key] = parse_quantity(f"1 {unit}", si_unit, "unit")
        except ValueError:
            raise ValueError(
                f"{where}, column {header[i]!r}: unit {unit!r} is not a unit of {what} (expected {si_unit} or "
                f"a multiple, e.g. {hint})" + _other_flow_hint(key, unit)
            ) from None

    values: dict[str, list[float]] = {key: [] for key in present}
    row_lines: list[int] = []
    for number, row in rows:
        for key, i in present.items():
            here = f"{path}: line {number}, column {header[i]!r}"
            if i >= len(row) or not row[i]:
                raise ValueError(
                    f"{here}: missing value (the row has {len(row)} cells, the header {len(header)})"
                )
            cell = row[i]
            if not is_number(cell):
                raise ValueError(f"{here}: {cell!r} is not a number")
            value = float(cell) * factors[key]
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{here}: {cell!r} must be a finite number > 0")
            values[key].append(value)
        row_lines.append(number)
    if len(row_lines) < 2:
        raise ValueError(f"{path}: need at least 2 data rows below the header, got {len(row_lines)}")

    arrays = {key: np.asarray(v, dtype=np.float64) for key, v in values.items()}
    radius = arrays.get("radius")
    if "diameter" in arrays:
        radius = arrays["diameter"] / 2.0
    return CapillaryTable(
        path=path,
        pressure_drop=arrays["pressure_drop"],
        flow_rate=arrays.get("flow_rate"),
        mass_flow_rate=arrays.get("mass_flow_rate"),
        sigma=arrays.get("sigma"),
        radius=radius,
        length=arrays.get("length"),
        columns={key: header[i] for key, i in present.items()},
        lines=tuple(row_lines),
    )


def _other_flow_hint(key: str, unit: str) -> str:
    """A hint when a volumetric column carries a mass unit or the other way round."""
    other = {"flow_rate": ("kg/s", "mass_flow_rate"), "mass_flow_rate": ("m^3/s", "flow_rate")}.get(key)
    if other is None:
        return ""
    try:
        parse_quantity(f"1 {unit}", other[0], "unit")
    except ValueError:
        return ""
    return f"; {unit!r} is a unit of {other[1].replace('_', ' ')}: name the column {other[1]!r}"


def check_can_write(path, overwrite: bool = False) -> Path:
    """Raise unless ``path`` can be written: its folder must exist and, unless ``overwrite``, the file not.

    Raises:
        FileExistsError: if ``path`` exists and ``overwrite`` is False (the message says how to allow it).
        FileNotFoundError: if the folder of ``path`` does not exist.
        IsADirectoryError: if ``path`` is a folder.
    """
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path} is a folder, not a file")
    if path.exists() and not overwrite:
        raise FileExistsError(
            f"{path} already exists; refusing to overwrite it (pass overwrite=True, or --force on the "
            "command line)"
        )
    parent = path.parent
    if not parent.is_dir():
        raise FileNotFoundError(f"cannot write {path}: the folder {parent} does not exist")
    return path


def write_profiles_csv(path, columns: Mapping[str, np.ndarray], overwrite: bool = False) -> Path:
    """Write equal-length 1-D columns (header = the mapping's keys) to a CSV file; returns the path.

    Values are written with ``repr`` precision (they read back exactly). Keys should carry their unit, e.g.
    ``{"r [m]": r, "velocity [m/s]": u}``.

    Raises:
        FileExistsError: if ``path`` exists and ``overwrite`` is False.
        ValueError: if the columns are empty, not 1-D or of different lengths.
    """
    if not columns:
        raise ValueError("write_profiles_csv: 'columns' is empty")
    arrays = {str(name): np.asarray(value, dtype=np.float64) for name, value in columns.items()}
    lengths = {name: array.shape for name, array in arrays.items()}
    if any(len(shape) != 1 for shape in lengths.values()) or len(set(lengths.values())) != 1:
        raise ValueError(
            f"write_profiles_csv: 'columns' must be 1-D arrays of equal length, got shapes {lengths}"
        )
    path = check_can_write(path, overwrite)
    try:
        handle = path.open("w" if overwrite else "x", newline="", encoding="utf-8")
    except FileExistsError:  # created since the check
        check_can_write(path, overwrite)
        raise
    with handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(list(arrays))
        for row in zip(*arrays.values(), strict=True):
            writer.writerow([repr(float(value)) for value in row])
    return path


#: Panels of ``write_profiles_plot``: column, scale to the plotted unit, axis label, y scale.
_PROFILE_PANELS = (
    ("velocity [m/s]", 1e3, "velocity u [mm/s]", "linear"),
    ("shear_rate [1/s]", 1.0, "shear rate [1/s]", "linear"),
    ("viscosity [Pa s]", 1.0, "viscosity [Pa s]", "log"),
    ("shear_stress [Pa]", 1.0, "shear stress [Pa]", "linear"),
)


def agg_figure(**options):
    # matplotlib is imported on use (it is slow to load); a Figure on an Agg canvas needs no global backend
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(**options)
    FigureCanvasAgg(figure)
    return figure


def check_plot_suffix(path, name: str = "path") -> None:
    """Raise ``ValueError`` (naming ``name``) unless the suffix of ``path`` is an image format matplotlib writes."""
    supported = agg_figure().canvas.get_supported_filetypes()
    if Path(path).suffix.lstrip(".").lower() not in supported:
        raise ValueError(
            f"{name}: cannot tell the image format of {path!s} from its suffix; use .png, .pdf or .svg "
            f"(or one of {', '.join(sorted(supported))})"
        )


def write_profiles_plot(
    path, columns: Mapping[str, np.ndarray], title: str = "", overwrite: bool = False
) -> Path:
    """Write a 2x2 figure of velocity, shear rate, viscosity and shear stress against r; returns the path.

    ``columns`` holds the profiles under the keys that ``jaxprint pipe --csv`` writes (``"r [m]"``,
    ``"velocity [m/s]"``, ``"shear_rate [1/s]"``, ``"viscosity [Pa s]"``, ``"shear_stress [Pa]"``). The
    format follows the suffix (PNG, PDF, SVG, ...).

    Raises:
        FileExistsError: if ``path`` exists and ``overwrite`` is False.
        ValueError: for a suffix that is not an image format.
    """
    path = check_can_write(path, overwrite)
    check_plot_suffix(path)
    figure = agg_figure(figsize=(9.0, 6.5), layout="constrained")
    axes = figure.subplots(2, 2, sharex=True)
    r = np.asarray(columns["r [m]"]) * 1e6
    for ax, (key, scale, label, yscale) in zip(axes.ravel(), _PROFILE_PANELS, strict=True):
        ax.plot(r, np.asarray(columns[key]) * scale, color="C0")
        ax.set_ylabel(label)
        ax.set_yscale(yscale)
        ax.grid(True, alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("radial position r [µm]")
    if title:
        figure.suptitle("\n".join(textwrap.wrap(title, 110)), fontsize="medium")
    figure.savefig(path, dpi=120)
    return path
