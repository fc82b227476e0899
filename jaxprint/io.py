"""Files in and out: measured viscosity tables and capillary pressure–flow data (CSV), radial profile tables
(CSV) and figures.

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


def read_viscosity_csv(path) -> tuple[np.ndarray, np.ndarray]:
    """Read measured viscosities η_i(γ̇_i) from a CSV file, sorted by shear rate, in SI units.

    The file needs a header row naming a shear-rate column (``shear_rate``, ``shear rate``, ``gamma_dot`` or
    ``rate``; in 1/s) and a viscosity column (``viscosity`` or ``eta``; in Pa s), case-insensitively; other
    columns are ignored. A header cell may carry a unit in brackets, e.g. ``viscosity [mPa s]`` or
    ``shear rate (1/min)``, converted with :func:`jaxprint.units.parse_quantity`. Cells are separated by
    commas, semicolons or tabs (whichever the header uses); blank lines and lines starting with ``#`` are
    skipped.

    Returns:
        (shear_rate [1/s], viscosity [Pa s]) as float64 arrays, in increasing shear rate.

    Raises:
        ValueError: naming the file, line and column, for a missing header or column, a non-numeric cell,
            a non-positive or non-finite value, a repeated shear rate, or fewer than 2 data rows.
        OSError: if the file cannot be read.
    """
    path = Path(path)
    where, header, rows = read_table_rows(path)
    if all(is_number(cell) for cell in header):
        raise ValueError(
            f"{where}: no header row; the first line must name the columns, e.g. "
            "'shear_rate [1/s], viscosity [Pa s]'"
        )
    split = [split_header_cell(cell) for cell in header]
    names = [name for name, _ in split]
    columns = {
        "shear_rate": (find_column(names, SHEAR_RATE_NAMES, "shear-rate", where, header), "1/s"),
        "viscosity": (find_column(names, VISCOSITY_NAMES, "viscosity", where, header), "Pa*s"),
    }
    factors = {}
    for key, (index, si_unit) in columns.items():
        unit = split[index][1]
        if unit is None:
            factors[key] = 1.0
            continue
        try:
            factors[key] = parse_quantity(f"1 {unit}", si_unit, "unit")
        except ValueError:
            raise ValueError(
                f"{where}, column {header[index]!r}: unit {unit!r} is not a unit of {key.replace('_', ' ')} "
                f"(expected {si_unit} or a multiple, e.g. {'1/min' if key == 'shear_rate' else 'mPa s'})"
            ) from None

    values: dict[str, list[float]] = {key: [] for key in columns}
    row_lines: list[int] = []
    for number, row in rows:
        for key, (index, _) in columns.items():
            here = f"{path}: line {number}, column {header[index]!r}"
            if index >= len(row) or not row[index]:
                raise ValueError(
                    f"{here}: missing value (the row has {len(row)} cells, the header {len(header)})"
                )
            cell = row[index]
            if not is_number(cell):
                raise ValueError(f"{here}: {cell!r} is not a number")
            value = float(cell) * factors[key]
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{here}: {cell!r} must be a finite number > 0")
            values[key].append(value)
        row_lines.append(number)
    if len(row_lines) < 2:
        raise ValueError(f"{path}: need at least 2 data rows below the header, got {len(row_lines)}")

    shear_rate = np.asarray(values["shear_rate"], dtype=np.float64)
    viscosity = np.asarray(values["viscosity"], dtype=np.float64)
    order = np.argsort(shear_rate, kind="stable")
    shear_rate, viscosity = shear_rate[order], viscosity[order]
    repeated = np.flatnonzero(np.diff(shear_rate) == 0)
    if repeated.size:
        i = repeated[0]
        first, second = sorted((row_lines[order[i]], row_lines[order[i + 1]]))
        raise ValueError(
            f"{path}: lines {first} and {second}: the shear rate {shear_rate[i]:g} 1/s appears twice "
            "(average repeated measurements first)"
        )
    return shear_rate, viscosity


def read_table_rows(path) -> tuple[str, list[str], list[tuple[int, list[str]]]]:
    """The rows of a delimited text table: ``(where, header cells, [(line number, cells), ...])``.

    Blank lines and lines starting with ``#`` are skipped; the delimiter is whichever of comma, semicolon or tab
    the header uses; ``where`` is ``"<path>: line <n>"`` of the header, for error messages. Shared by every CSV
    reader (viscosity, capillary and AFM curves).

    Raises:
        ValueError: if the file has no non-comment line, or is not UTF-8 text (naming the line and column).
    """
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
    )


def is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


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
