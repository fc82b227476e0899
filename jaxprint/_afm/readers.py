"""AFM force curves from instrument files (through ``afmformats``) and from CSV tables, as :class:`ForceCurve`.

The public face is :mod:`jaxprint.forcecurves`; this module holds the data type and the readers.

Conventions (checked against nanite 4.2.3 and afmformats 0.18.7 on real JPK, AFM Workshop, Igor and NT-MDT
files, ``tests/data/afm/README.md``):

* **tip position** ``z`` [m] is the vertical position of the tip, growing away from the sample. When the file
  has no tip-position column it is computed as nanite's ``compute_tip_position`` (and JPK's "Vertical Tip
  Position", unsmoothed height) do: ``z = height (measured) + force / spring_constant``: in contact the
  cantilever bends away from the sample by ``F/k``, so the tip lags behind the piezo/sensor height. (Not
  ``height − F/k``: with that sign the indentation would come out too large by ``2F/k``.) On the approach ``z``
  decreases, and the force rises once the tip touches the sample: the indentation is ``δ = z_c − z > 0`` in
  contact, ``z_c`` the contact point.
* **force** ``F`` [N] is positive when the sample pushes the tip back (repulsive), as afmformats gives it.
* **segment**: 0 approach (extend), 1 retract, 2 any other segment (a dwell at constant height or force, or
  the pre-approach of a stress-relaxation file). afmformats numbers the segments in file order per modality
  (force-distance: 0 approach, 1 retract; creep-compliance: 0 approach, 1 intermediate, 2 retract;
  stress-relaxation: 0 pre-approach, 1 approach, 2 intermediate, 3 retract); they are mapped to the three
  values above. afmformats labels every point of an Igor (``.ibw``) curve 0: such a curve is split at its
  lowest height (``metadata["segment_source"]`` says so).
"""

from __future__ import annotations

import contextlib
import io
import logging
import math
import warnings
import zipfile
from pathlib import Path
from typing import NamedTuple

import numpy as np

__all__ = [
    "APPROACH",
    "RETRACT",
    "OTHER_SEGMENT",
    "ForceCurve",
    "read",
    "read_force_csv",
    "write_force_csv",
    "INSTRUMENT_SUFFIXES",
    "CSV_SUFFIXES",
]

APPROACH = 0
RETRACT = 1
OTHER_SEGMENT = 2

#: File suffixes read through afmformats (its ``supported_extensions``, listed here so that an error message
#: does not need to import it). ``.csv`` is read by afmformats when it is an AFM Workshop export, otherwise
#: by :func:`read_force_csv`.
INSTRUMENT_SUFFIXES = (
    ".jpk-force",
    ".jpk-force-map",
    ".jpk-qi-data",
    ".jpk-qi-series",
    ".ibw",
    ".txt",
    ".zip",
    ".tab",
    ".h5",
)
CSV_SUFFIXES = (".csv",)

#: The first line of an AFM Workshop force-curve export (afmformats' reader of ``.csv`` files).
_WORKSHOP_FIRST_LINE = "Force-Distance Curve"

#: afmformats segment number -> ours, by imaging modality.
_SEGMENT_MAPS = {
    "force-distance": {0: APPROACH, 1: RETRACT},
    "creep-compliance": {0: APPROACH, 1: OTHER_SEGMENT, 2: RETRACT},
    "stress-relaxation": {0: OTHER_SEGMENT, 1: APPROACH, 2: OTHER_SEGMENT, 3: RETRACT},
}

#: Column names of our own CSV format (compared after lower-casing and turning spaces/hyphens into "_").
FORCE_NAMES = ("force", "f", "load")
TIP_POSITION_NAMES = ("tip_position", "vertical_tip_position", "tip", "z_tip")
HEIGHT_NAMES = ("height", "height_measured", "measured_height", "z_sensor", "zsensor", "piezo_height", "z")
SEGMENT_NAMES = ("segment",)
TIME_NAMES = ("time", "t")
#: Columns of the cell-compression CSV read by ``jaxprint.cli.afm.read_curve_csv`` (``jaxprint fit afm``).
COMPRESSION_NAMES = ("deformation", "strain", "delta", "indentation", "gap", "plate_distance", "separation")


class ForceCurve(NamedTuple):
    """One AFM force–distance curve in SI units (all arrays have the same length ``n``).

    Attributes:
        tip_position: (n,) float64 tip position ``z`` [m]; it decreases on the approach into the sample, so the
            indentation is ``δ = contact_point − z > 0`` in contact. Computed as
            ``height (measured) + force / spring_constant`` when the file has no tip position (nanite's and
            JPK's convention; see the module docstring).
        force: (n,) float64 force on the tip [N], positive (repulsive) when pressing into the sample; not
            baseline-corrected.
        segment: (n,) int8: 0 approach, 1 retract, 2 other (dwell, pre-approach).
        time: (n,) float64 time [s], or ``None`` when the file has none.
        metadata: dict with at least ``"path"`` (str), ``"format"``, ``"enum"`` (afmformats' number of the curve
            in its file: 0 or 1 for the first, depending on the format), ``"index"`` (0-based position in the
            list :func:`read` returns), ``"spring_constant"`` [N/m], ``"sensitivity"`` [m/V] (NT-MDT: [m/A]),
            ``"position_x"``, ``"position_y"`` [m], ``"grid_index_x"``, ``"grid_index_y"``, ``"imaging_mode"``,
            ``"segment_source"``, ``"tip_position_source"``, ``"warnings"`` (messages the reader raised) and
            ``"afmformats"`` (afmformats' own metadata, JSON-friendly); ``None`` where unknown.
    """

    tip_position: np.ndarray
    force: np.ndarray
    segment: np.ndarray
    time: np.ndarray | None
    metadata: dict

    @property
    def size(self) -> int:
        """Number of points."""
        return int(self.force.shape[0])

    def select(self, mask) -> ForceCurve:
        """The points where the boolean ``mask`` (n,) is true, in order; the metadata are shared."""
        mask = np.asarray(mask)
        if mask.dtype != np.bool_ or mask.shape != self.force.shape:
            raise ValueError(
                f"ForceCurve.select: mask must be a boolean array of shape {self.force.shape}, "
                f"got {mask.dtype} {mask.shape}"
            )
        return ForceCurve(
            tip_position=self.tip_position[mask],
            force=self.force[mask],
            segment=self.segment[mask],
            time=None if self.time is None else self.time[mask],
            metadata=self.metadata,
        )

    def approach(self) -> ForceCurve:
        """The approach (extend) segment only (may be empty for a file without one)."""
        return self.select(self.segment == APPROACH)

    def retract(self) -> ForceCurve:
        """The retract segment only (empty when the file has none)."""
        return self.select(self.segment == RETRACT)


# =========================================================================================== checks


def _positive_or_none(value, name: str, unit: str, option: str) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ValueError(f"read: parameter '{name}' ({option}) must be a number in {unit}, got {value!r}")
    value = float(value)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(
            f"read: parameter '{name}' ({option}) = {value!r} is outside the valid range (0, inf) {unit}"
        )
    return value


def _one_line(error: BaseException) -> str:
    text = " ".join(str(error).split()) or "no message"
    if len(text) > 300:
        text = text[:297] + "..."
    return f"{type(error).__name__}: {text}"


# =========================================================================================== read


def read(path, *, spring_constant: float | None = None, sensitivity: float | None = None) -> list[ForceCurve]:
    """Read every force curve of an AFM file, in file order.

    Formats: everything afmformats reads — JPK ``.jpk-force``, ``.jpk-force-map``, ``.jpk-qi-data``,
    ``.jpk-qi-series``; AFM Workshop ``.csv`` (single curve) and ``.zip`` (map); Asylum/Igor ``.ibw``; NT-MDT
    ``.txt``; afmformats' own ``.tab`` and ``.h5`` exports — and a plain CSV table with a ``force`` column and
    a ``tip position`` (or ``height``) column, see :func:`read_force_csv`.

    Args:
        path: the file.
        spring_constant: cantilever spring constant [N/m] that overrides the file's (afmformats'
            ``meta_override``); needed for files without one (AFM Workshop, NT-MDT) to compute the tip position.
        sensitivity: deflection sensitivity [m/V] that overrides the file's; needed where the file stores the
            deflection as a voltage (AFM Workshop T-B [V], NT-MDT [nA]: give it in m/A there).

    Returns:
        One :class:`ForceCurve` per curve (a map gives one per grid point, with its grid position in the
        metadata).

    Raises:
        ValueError: one line naming the file and what is wrong: a missing file, an unknown suffix, a corrupt
            or truncated file, a missing column, or a missing spring constant (``--spring-constant``).
    """
    spring_constant = _positive_or_none(spring_constant, "spring_constant", "N/m", "--spring-constant")
    sensitivity = _positive_or_none(sensitivity, "sensitivity", "m/V", "--sensitivity")
    path = Path(path)
    if not path.exists():
        raise ValueError(f"{path}: no such file")
    if path.is_dir():
        raise ValueError(f"{path}: is a folder, not an AFM file")
    suffix = path.suffix.lower()
    if suffix in CSV_SUFFIXES and not _is_workshop_csv(path):
        return [read_force_csv(path, spring_constant=spring_constant)]
    if suffix not in INSTRUMENT_SUFFIXES + CSV_SUFFIXES:
        raise ValueError(
            f"{path}: unknown AFM file type {path.suffix!r}; readable: "
            f"{', '.join(INSTRUMENT_SUFFIXES + CSV_SUFFIXES)}"
        )
    return _read_afmformats(path, spring_constant, sensitivity)


def _is_workshop_csv(path: Path) -> bool:
    try:
        with path.open("rb") as handle:
            head = handle.read(256)
    except OSError as error:
        raise ValueError(f"{path}: cannot be read ({_one_line(error)})") from None
    return head.lstrip(b"\xef\xbb\xbf").lstrip().startswith(_WORKSHOP_FIRST_LINE.encode())


@contextlib.contextmanager
def _quiet_afmformats():
    """Keep afmformats' ``logger.exception`` tracebacks off the screen while it reads (restored after).

    Its loggers have no handler of their own, so a failure would reach Python's last-resort handler (stderr)
    or the application's root handlers; a NullHandler on the package logger, without propagation, stops
    both. Handlers the user attached to the "afmformats" logger (its ``configure_logging``) still get them.
    """
    logger = logging.getLogger("afmformats")
    handler = logging.NullHandler()
    propagate = logger.propagate
    logger.addHandler(handler)
    logger.propagate = False
    try:
        yield
    finally:
        logger.removeHandler(handler)
        logger.propagate = propagate


def _read_afmformats(path: Path, spring_constant, sensitivity) -> list[ForceCurve]:
    import afmformats
    from afmformats import errors as afm_errors
    from afmformats import meta as afm_meta

    override = {}
    if spring_constant is not None:
        override["spring constant"] = spring_constant
    if sensitivity is not None:
        override["sensitivity"] = sensitivity
    # afmformats' exceptions derive from BaseException, not Exception: name them (never KeyboardInterrupt)
    failures = (
        Exception,
        afm_errors.AFMFileFormatError,
        afm_errors.MissingMetaDataError,
        afm_meta.MetaDataMissingError,
    )
    with _quiet_afmformats(), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            datasets = afmformats.load_data(path, meta_override=override)
            # the data are loaded lazily: convert inside the guard, so a truncated file fails here
            curves = [_convert(path, data, index, spring_constant) for index, data in enumerate(datasets)]
        except ValueError as error:
            if str(error).startswith(f"{path}:"):  # ours, already one line
                raise
            raise ValueError(f"{path}: afmformats could not read it ({_one_line(error)})") from None
        except afm_errors.MissingMetaDataError as error:
            raise ValueError(_missing_metadata_message(path, error.meta_keys)) from None
        except afm_meta.MetaDataMissingError as error:
            raise ValueError(
                f"{path}: the file lacks metadata afmformats needs ({_one_line(error)})"
            ) from None
        except afm_errors.FileFormatNotSupportedError:
            raise ValueError(
                f"{path}: afmformats does not recognise it as a {path.suffix} force-curve file (corrupt, "
                "truncated, or another kind of file)"
            ) from None
        except (zipfile.BadZipFile, EOFError, OSError, KeyError, IndexError, UnicodeDecodeError) as error:
            raise ValueError(f"{path}: corrupt or truncated file ({_one_line(error)})") from None
        except failures as error:
            raise ValueError(f"{path}: afmformats could not read it ({_one_line(error)})") from None
    if not curves:
        raise ValueError(f"{path}: afmformats found no force curve in it")
    messages = [str(w.message) for w in caught]
    for curve in curves:
        curve.metadata["warnings"] = messages
    return curves


def _missing_metadata_message(path: Path, keys) -> str:
    keys = list(keys or [])
    options = []
    if "spring constant" in keys:
        options.append("the spring constant [N/m] (spring_constant=..., --spring-constant)")
    if "sensitivity" in keys:
        options.append("the deflection sensitivity [m/V] (sensitivity=..., --sensitivity)")
    if not options:
        options.append(f"the metadata {keys}")
    return f"{path}: the file gives no {' and no '.join(keys) or 'metadata'}; give " + " and ".join(options)


def _json_value(value):
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float | int | str | bool) or value is None:
        return value
    return str(value)


def _convert(path: Path, data, index: int, spring_constant_override) -> ForceCurve:
    """One afmformats dataset -> ForceCurve (SI float64 arrays, our segment numbers, flat metadata)."""
    meta = {key: _json_value(value) for key, value in data.metadata.items()}
    columns = set(data.columns)
    modality = meta.get("imaging mode", "force-distance")
    if "force" not in columns:
        raise ValueError(f"{path}: curve {index} has no force column (columns: {sorted(columns)})")
    force = np.array(data["force"], dtype=np.float64)
    n = force.shape[0]
    spring_constant = meta.get("spring constant")
    if "tip position" in columns:
        tip = np.array(data["tip position"], dtype=np.float64)
        tip_source = "file (tip position)"
    else:
        height_column = next((c for c in ("height (measured)", "height (piezo)") if c in columns), None)
        if height_column is None:
            raise ValueError(
                f"{path}: curve {index} has neither a tip position nor a height column "
                f"(columns: {sorted(columns)})"
            )
        if spring_constant is None:
            raise ValueError(
                f"{path}: the file has no spring constant, needed for the tip position "
                "(height + force/k); give it with spring_constant=... (--spring-constant) in N/m"
            )
        height = np.array(data[height_column], dtype=np.float64)
        tip = height + force / float(spring_constant)
        tip_source = f"{height_column} + force/spring_constant"
    if tip.shape != (n,):
        raise ValueError(
            f"{path}: curve {index}: tip position and force differ in length ({tip.shape[0]}, {n})"
        )
    raw_segment = np.array(data["segment"], dtype=np.int64) if "segment" in columns else np.zeros(n, np.int64)
    segment, segment_source = _map_segments(path, index, raw_segment, tip, modality)
    time = np.array(data["time"], dtype=np.float64) if "time" in columns else None
    bad = ~np.isfinite(tip) | ~np.isfinite(force)
    if time is not None:
        bad |= ~np.isfinite(time)
    if np.any(bad):
        raise ValueError(
            f"{path}: curve {index} has {int(bad.sum())} non-finite values (first at point "
            f"{int(np.flatnonzero(bad)[0])}); the file may be truncated"
        )
    metadata = {
        "path": str(path),
        "format": meta.get("format"),
        "enum": meta.get("enum"),
        "index": index,
        "spring_constant": None if spring_constant is None else float(spring_constant),
        "sensitivity": None if meta.get("sensitivity") is None else float(meta["sensitivity"]),
        "position_x": meta.get("position x"),
        "position_y": meta.get("position y"),
        "grid_index_x": meta.get("grid index x"),
        "grid_index_y": meta.get("grid index y"),
        "imaging_mode": modality,
        "segment_source": segment_source,
        "tip_position_source": tip_source,
        "spring_constant_source": "argument" if spring_constant_override is not None else "file",
        "afmformats": meta,
    }
    return ForceCurve(
        tip_position=tip,
        force=force,
        segment=segment,
        time=time,
        metadata=metadata,
    )


def _map_segments(path: Path, index: int, raw: np.ndarray, tip: np.ndarray, modality: str):
    values = np.unique(raw)
    if modality == "force-distance" and values.size == 1 and raw.size > 2:
        # Igor files: every point labelled 0; split at the lowest tip position (the turning point)
        turn = int(np.argmin(tip))
        segment = np.full(raw.shape, APPROACH, dtype=np.int8)
        segment[turn + 1 :] = RETRACT
        return segment, "split at the lowest tip position (the file labels every point as one segment)"
    mapping = _SEGMENT_MAPS.get(modality)
    if mapping is None:
        raise ValueError(f"{path}: curve {index}: unknown imaging mode {modality!r}")
    unknown = [int(v) for v in values if int(v) not in mapping]
    if unknown and modality == "force-distance":  # pauses between extend and retract: first, ..., last
        mapping = {int(v): OTHER_SEGMENT for v in values}
        mapping[int(values[0])] = APPROACH
        mapping[int(values[-1])] = RETRACT
        unknown = []
    if unknown:
        raise ValueError(
            f"{path}: curve {index}: segment numbers {unknown} are not among those of a {modality} curve "
            f"({sorted(mapping)})"
        )
    segment = np.zeros(raw.shape, dtype=np.int8)
    for theirs, ours in mapping.items():
        segment[raw == theirs] = ours
    return segment, f"file ({modality}: afmformats segments {mapping} -> 0 approach, 1 retract, 2 other)"


# =========================================================================================== CSV


def _unit_factor(unit: str | None, si_unit: str, where: str, column: str) -> float:
    from ..io import column_factor

    return column_factor(unit, si_unit, where, column)


def read_force_csv(path, *, spring_constant: float | None = None) -> ForceCurve:
    """Read one force curve from a CSV table with a header row (units in brackets).

    Columns (case-insensitive; spaces or hyphens may stand for "_"): ``force [nN]`` (any force unit, bare: N)
    and ``tip position [um]`` (any length unit, bare: m) — or ``height [um]`` (the measured height), from
    which the tip position is ``height + force/spring_constant``; optionally ``segment`` (0 approach, 1 retract,
    2 other; without it the points up to the lowest tip position are the approach) and ``time [s]``. Comma,
    semicolon or tab delimited; ``#`` lines and blank lines are skipped.

    The cell-compression tables of ``jaxprint fit afm`` (``deformation``, ``indentation`` or ``gap``
    columns) are not force-distance curves: they are refused with a pointer to their reader.

    Raises:
        ValueError: naming the file, line and column, for a missing column, a non-number or a missing
            spring constant.
    """
    from ..io import is_number, read_table_rows, split_header_cell

    path = Path(path)
    where, header, rows = read_table_rows(path)
    if all(is_number(cell) for cell in header):
        raise ValueError(f"{where}: no header row; name the columns, e.g. 'tip position [um], force [nN]'")
    split = [split_header_cell(cell) for cell in header]
    names = [name for name, _ in split]

    def find(accepted) -> list[int]:
        return [i for i, name in enumerate(names) if name in accepted]

    force_cols, tip_cols, height_cols = find(FORCE_NAMES), find(TIP_POSITION_NAMES), find(HEIGHT_NAMES)
    if not tip_cols and not height_cols and find(COMPRESSION_NAMES):
        raise ValueError(
            f"{where}: this is a cell-compression curve (columns {header}), not a force-distance curve; read it "
            "with jaxprint.cli.afm.read_curve_csv (the command 'jaxprint fit afm CURVE.csv --radius R')"
        )
    for what, hits in (("force", force_cols), ("tip position", tip_cols), ("height", height_cols)):
        if len(hits) > 1:
            raise ValueError(f"{where}: more than one {what} column: {[header[i] for i in hits]}")
    if not force_cols:
        raise ValueError(f"{where}: no force column; the header has {header}, expected e.g. 'force [nN]'")
    if not tip_cols and not height_cols:
        raise ValueError(
            f"{where}: no tip position column; the header has {header}, expected 'tip position [um]' "
            "(or 'height [um]' with a spring constant)"
        )
    if not tip_cols and spring_constant is None:
        raise ValueError(
            f"{path}: a height column needs the spring constant to compute the tip position "
            "(height + force/k); give it with spring_constant=... (--spring-constant) in N/m"
        )
    columns = {"force": (force_cols[0], "N")}
    columns["z"] = (tip_cols[0], "m") if tip_cols else (height_cols[0], "m")
    if find(SEGMENT_NAMES):
        columns["segment"] = (find(SEGMENT_NAMES)[0], "")
    if find(TIME_NAMES):
        columns["time"] = (find(TIME_NAMES)[0], "s")
    factors = {
        key: 1.0 if unit == "" else _unit_factor(split[col][1], unit, where, header[col])
        for key, (col, unit) in columns.items()
    }
    values = {key: [] for key in columns}
    for number, row in rows:
        for key, (col, _) in columns.items():
            here = f"{path}: line {number}, column {header[col]!r}"
            if col >= len(row) or not row[col]:
                raise ValueError(f"{here}: missing value")
            if not is_number(row[col]):
                raise ValueError(f"{here}: {row[col]!r} is not a number")
            value = float(row[col]) * factors[key]
            if not math.isfinite(value):
                raise ValueError(f"{here}: {row[col]!r} must be finite")
            values[key].append(value)
    if len(values["force"]) < 2:
        raise ValueError(f"{path}: need at least 2 data rows, got {len(values['force'])}")
    force = np.asarray(values["force"], dtype=np.float64)
    z = np.asarray(values["z"], dtype=np.float64)
    tip = z if tip_cols else z + force / spring_constant
    if "segment" in values:
        segment_float = np.asarray(values["segment"])
        if not np.all(np.isin(segment_float, (APPROACH, RETRACT, OTHER_SEGMENT))):
            bad = segment_float[~np.isin(segment_float, (APPROACH, RETRACT, OTHER_SEGMENT))][0]
            raise ValueError(f"{where}: segment values must be 0 (approach), 1 (retract) or 2, got {bad:g}")
        segment = segment_float.astype(np.int8)
        segment_source = "file (segment column)"
    else:
        turn = int(np.argmin(tip))
        segment = np.full(force.shape, APPROACH, dtype=np.int8)
        segment[turn + 1 :] = RETRACT
        segment_source = "split at the lowest tip position (no segment column)"
    metadata = {
        "path": str(path),
        "format": "jaxprint CSV (tip position / height, force)",
        "enum": 0,
        "index": 0,
        "spring_constant": spring_constant,
        "sensitivity": None,
        "position_x": None,
        "position_y": None,
        "grid_index_x": None,
        "grid_index_y": None,
        "imaging_mode": "force-distance",
        "segment_source": segment_source,
        "tip_position_source": (
            f"file ({header[columns['z'][0]]})"
            if tip_cols
            else f"{header[columns['z'][0]]} + force/spring_constant"
        ),
        "spring_constant_source": None if spring_constant is None else "argument",
        "warnings": [],
        "afmformats": {},
    }
    return ForceCurve(
        tip_position=tip,
        force=force,
        segment=segment,
        time=np.asarray(values["time"], dtype=np.float64) if "time" in values else None,
        metadata=metadata,
    )


def write_force_csv(curve: ForceCurve, target) -> None:
    """Write ``curve`` as the CSV :func:`read_force_csv` reads (µm, nN, s); ``target`` is a path or text file."""
    columns = ["tip position [um]", "force [nN]", "segment"]
    data = [curve.tip_position * 1e6, curve.force * 1e9, curve.segment.astype(np.float64)]
    if curve.time is not None:
        columns.append("time [s]")
        data.append(curve.time)
    table = np.column_stack(data)
    buffer = io.StringIO()
    buffer.write(",".join(columns) + "\n")
    for row in table:
        buffer.write(",".join(f"{v:.10g}" for v in row[:2]) + f",{int(row[2])}")
        buffer.write("".join(f",{v:.10g}" for v in row[3:]) + "\n")
    if hasattr(target, "write"):
        target.write(buffer.getvalue())
    else:
        Path(target).write_text(buffer.getvalue())
