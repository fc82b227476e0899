"""Unit parsing (jaxprint.units), the needle-gauge table and the CSV readers/writers (jaxprint.io)."""

import math
from pathlib import Path

import numpy as np
import pytest

from jaxprint import io, rheology, units
from jaxprint.units import gauge_inner_radius, parse_quantity

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


# ------------------------------------------------------------------------------------------ parse_quantity

# Exact equality: the registry converts in decimal arithmetic, so each result is the correctly rounded SI
# value, i.e. the same float as the SI literal.
EXACT = [
    ("100um", "m", 100e-6),
    ("100 µm", "m", 100e-6),
    ("100 μm", "m", 100e-6),  # Greek mu as well as the micro sign
    ("275.5um", "m", 275.5e-6),
    ("0.1mm", "m", 0.1e-3),
    ("28 mm", "m", 28e-3),
    ("200kPa", "Pa", 200e3),
    ("2 bar", "Pa", 2e5),
    ("5 mPa*s", "Pa*s", 5e-3),
    ("5 mPa·s", "Pa*s", 5e-3),
    ("5 mPa s", "Pa*s", 5e-3),
    ("5 cP", "Pa*s", 5e-3),
    ("1e-9 m^3/s", "m^3/s", 1e-9),
    ("1 mm³/s", "m^3/s", 1e-9),
    ("50e-6", "m", 50e-6),  # a bare number is SI
    ("-3.5 MPa/m", "Pa/m", -3.5e6),
    ("27.9 1/s", "1/s", 27.9),
    ("10 s⁻¹", "1/s", 10.0),
    ("0.78", "", 0.78),
    ("5 %", "", 0.05),
    (3, "m", 3.0),
    (2.5e-4, "m", 2.5e-4),
]


@pytest.mark.parametrize(("text", "unit", "expected"), EXACT)
def test_parse_quantity_exact(text, unit, expected):
    assert parse_quantity(text, unit, "x") == expected


@pytest.mark.parametrize(
    ("text", "expected"),
    [("141 uL/h", 141e-9 / 3600), ("1 ml/min", 1e-6 / 60), ("1/27.9 s", 1 / 27.9)],
)
def test_parse_quantity_non_decimal(text, expected):
    unit = "s" if text.endswith(" s") else "m^3/s"
    # rel 1e-15: the reference itself is rounded twice (product and quotient of floats)
    assert parse_quantity(text, unit, "x") == pytest.approx(expected, abs=0, rel=1e-15)


def test_power_law_consistency_unit():
    assert parse_quantity("10 Pa*s^0.5", "Pa*s^0.5", "m") == 10.0
    assert parse_quantity("10 Pa*min^0.5", "Pa*s^0.5", "m") == pytest.approx(10.0 * 60**0.5, abs=0, rel=1e-15)


@pytest.mark.parametrize(
    ("text", "unit", "fragments"),
    [
        ("5kPa", "m", ["--radius", "'5kPa'", "in m", "[mass]"]),  # wrong dimension
        ("5 m", "Pa*s", ["--radius", "'5 m'", "in Pa*s"]),
        ("5 %", "m", ["--radius", "'5 %'", "in m"]),  # percent is not a bare number
        ("abc", "m", ["--radius", "'abc'", "cannot parse", "in m"]),
        ("3 blorps", "m", ["--radius", "cannot parse", "blorps"]),
        ("1 m +", "m", ["--radius", "cannot parse"]),
        ("(", "m", ["--radius", "cannot parse"]),
        ("", "m", ["--radius", "empty"]),
        ("nan", "m", ["--radius", "not finite"]),
        ("inf mm", "m", ["--radius", "not finite"]),
        (math.nan, "m", ["--radius", "not finite"]),
        (None, "m", ["--radius", "None"]),
        (True, "m", ["--radius", "True"]),
    ],
)
def test_parse_quantity_errors(text, unit, fragments):
    with pytest.raises(ValueError) as info:
        parse_quantity(text, unit, "--radius")
    for fragment in fragments:
        assert fragment in str(info.value)


def test_registry_is_created_once():
    assert units.registry() is units.registry()


# ------------------------------------------------------------------------------------------ needle gauges


def test_gauge_table_convention():
    # the documented nominal inner diameters of precision dispensing tips [mm]
    documented = {18: 0.84, 20: 0.61, 21: 0.51, 22: 0.41, 23: 0.33, 25: 0.25, 27: 0.20, 30: 0.15}
    for gauge, diameter_mm in documented.items():
        assert gauge_inner_radius(gauge) == pytest.approx(diameter_mm / 2 * 1e-3, abs=0, rel=1e-15)
    assert gauge_inner_radius(21) == 255e-6  # exact: one correctly rounded division
    assert gauge_inner_radius("21G") == gauge_inner_radius("21 ga") == gauge_inner_radius(21.0) == 255e-6


def test_gauge_table_covers_14_to_34_and_never_widens():
    radii = [gauge_inner_radius(g) for g in range(14, 35)]
    assert all(r > 0 for r in radii)
    assert all(b <= a for a, b in zip(radii, radii[1:], strict=False))


@pytest.mark.parametrize("gauge", [13, 35, 21.5, "21.5", "abc", True, None])
def test_gauge_errors(gauge):
    with pytest.raises(ValueError, match=r"--gauge: .* valid gauges are 14\.\.34"):
        gauge_inner_radius(gauge, "--gauge")


# ------------------------------------------------------------------------------------------ viscosity CSV


def _write(tmp_path, text, name="eta.csv"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_read_viscosity_csv_plain(tmp_path):
    path = _write(tmp_path, "shear_rate,viscosity\n1,10\n10,5\n100,2\n")
    rate, eta = io.read_viscosity_csv(path)
    assert rate.dtype == np.float64 and eta.dtype == np.float64
    np.testing.assert_array_equal(rate, [1.0, 10.0, 100.0])
    np.testing.assert_array_equal(eta, [10.0, 5.0, 2.0])


def test_read_viscosity_csv_names_units_order_and_delimiters(tmp_path):
    # aliases, header units, extra column, comments, blank lines, semicolons, descending order
    text = "# flow sweep\n\nGamma_Dot (1/min); T [C]; Eta [mPa s]\n600;25;2000\n\n60;25;5000\n"
    rate, eta = io.read_viscosity_csv(_write(tmp_path, text))
    np.testing.assert_allclose(rate, [1.0, 10.0], rtol=1e-15)  # 60/min = 1/s
    np.testing.assert_allclose(eta, [5.0, 2.0], rtol=1e-15)
    rate, eta = io.read_viscosity_csv(_write(tmp_path, "Shear Rate\teta\n1\t3\n2\t2\n"))
    np.testing.assert_array_equal(rate, [1.0, 2.0])


def test_bundled_viscosity_table_is_the_cross_fit():
    rate, eta = io.read_viscosity_csv(EXAMPLES / "alginate_viscosity.csv")
    assert rate.size == 13 and rate[0] == pytest.approx(0.01) and rate[-1] == pytest.approx(1e4)
    cross = rheology.Cross(eta0=6.8, K=1 / 27.9, alpha=0.78)
    # the file holds 6 significant digits (and shear rates like 0.0316228 rounded to 6 digits)
    np.testing.assert_allclose(eta, np.asarray(cross.viscosity(rate)), rtol=2e-6)


@pytest.mark.parametrize(
    ("text", "fragments"),
    [
        ("rate,foo\n1,2\n10,1\n", ["line 1", "no viscosity column", "'foo'"]),
        ("x,viscosity\n1,2\n10,1\n", ["line 1", "no shear-rate column"]),
        ("shear_rate,rate,eta\n1,1,2\n10,10,1\n", ["line 1", "more than one shear-rate column"]),
        ("shear_rate,viscosity\n1,2\n10,abc\n", ["line 3", "column 'viscosity'", "'abc' is not a number"]),
        ("shear_rate,viscosity\n1,2\n10\n", ["line 3", "column 'viscosity'", "missing value"]),
        ("shear_rate,viscosity\n1,2\n", ["at least 2 data rows", "got 1"]),
        ("shear_rate,viscosity\n1,2\n0,1\n", ["line 3", "column 'shear_rate'", "> 0"]),
        ("shear_rate,viscosity\n1,2\n10,-1\n", ["line 3", "column 'viscosity'", "> 0"]),
        ("shear_rate,viscosity\n1,2\n10,nan\n", ["line 3", "finite"]),
        ("shear_rate,viscosity\n1,2\n1,1\n", ["lines 2 and 3", "appears twice"]),
        ("shear_rate,viscosity [m]\n1,2\n10,1\n", ["line 1", "'viscosity [m]'", "unit 'm'"]),
        ("1,2\n10,1\n", ["line 1", "no header row"]),
        ("# only a comment\n", ["no header row"]),
    ],
)
def test_read_viscosity_csv_errors(tmp_path, text, fragments):
    path = _write(tmp_path, text)
    with pytest.raises(ValueError) as info:
        io.read_viscosity_csv(path)
    message = str(info.value)
    assert str(path) in message
    for fragment in fragments:
        assert fragment in message


def test_read_viscosity_csv_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError):
        io.read_viscosity_csv(tmp_path / "nope.csv")


# ------------------------------------------------------------------------------------------ profiles CSV


def test_write_profiles_csv_round_trip_and_overwrite(tmp_path):
    path = tmp_path / "p.csv"
    r = np.linspace(0.0, 1e-4, 7)
    u = 0.1 * (1 - (r / 1e-4) ** 2) + 1e-17 / 3
    io.write_profiles_csv(path, {"r [m]": r, "velocity [m/s]": u})
    assert path.read_text().splitlines()[0] == "r [m],velocity [m/s]"
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(data[:, 0], r)  # repr precision: exact round trip
    np.testing.assert_array_equal(data[:, 1], u)

    with pytest.raises(FileExistsError, match="refusing to overwrite.*overwrite=True"):
        io.write_profiles_csv(path, {"r [m]": r[:2]})
    assert len(path.read_text().splitlines()) == 8  # untouched
    io.write_profiles_csv(path, {"r [m]": r[:2]}, overwrite=True)
    assert len(path.read_text().splitlines()) == 3


@pytest.mark.parametrize(
    "columns",
    [{}, {"a": np.ones(3), "b": np.ones(4)}, {"a": np.ones((2, 2))}],
)
def test_write_profiles_csv_bad_columns(tmp_path, columns):
    with pytest.raises(ValueError, match="columns"):
        io.write_profiles_csv(tmp_path / "p.csv", columns)
    assert not (tmp_path / "p.csv").exists()


def test_write_profiles_csv_missing_folder(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        io.write_profiles_csv(tmp_path / "no" / "p.csv", {"r": np.ones(2)})


def test_write_profiles_plot(tmp_path):
    r = np.linspace(0.0, 1e-4, 5)
    columns = {
        "r [m]": r,
        "velocity [m/s]": 1 - r,
        "shear_rate [1/s]": r,
        "viscosity [Pa s]": 1 + r,
        "shear_stress [Pa]": r,
    }
    path = io.write_profiles_plot(tmp_path / "p.png", columns, title="a title")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(FileExistsError, match="refusing to overwrite"):
        io.write_profiles_plot(path, columns)
    io.write_profiles_plot(path, columns, overwrite=True)
    assert io.write_profiles_plot(tmp_path / "p.svg", columns).read_text().lstrip().startswith("<?xml")
    with pytest.raises(ValueError, match=r"--plot: .*p\.xyz.*\.png"):
        io.check_plot_suffix(tmp_path / "p.xyz", "--plot")


def test_csv_that_is_not_utf8_names_file_line_and_column(tmp_path):
    path = tmp_path / "latin1.csv"
    path.write_bytes(
        "shear_rate [1/s], viscosity [Pa s]\n1, 2\n10, 1\n# measured at 25 °C\n".encode("latin-1")
    )
    with pytest.raises(ValueError, match=r"latin1\.csv: line 4, column 18: byte 0xb0 is not UTF-8 text"):
        io.read_viscosity_csv(path)
    with pytest.raises(ValueError, match=r"line 4, column 18: .*save the file as UTF-8"):
        io.read_capillary_csv(path)


def test_line_endings_and_bom_still_read(tmp_path):
    path = tmp_path / "crlf.csv"
    path.write_bytes(b"\xef\xbb\xbfshear_rate [1/s];viscosity [Pa s]\r\n1;2\r\n\r\n10;1\r")
    rate, eta = io.read_viscosity_csv(path)
    assert rate.tolist() == [1.0, 10.0] and eta.tolist() == [2.0, 1.0]


def test_cached_unit_registry_converts_exactly(tmp_path):
    """The command line lets pint cache its parsed definitions: a registry read from that cache converts
    exactly as a fresh one (first process writes the cache, second reads it)."""
    import subprocess
    import sys

    cases = [(text, unit) for text, unit, _ in EXACT if isinstance(text, str)]
    code = (
        "import sys\n"
        "from jaxprint import units\n"
        f"units.use_cache_folder({str(tmp_path / 'pint')!r})\n"
        f"print([units.parse_quantity(t, u, 'x') for t, u in {cases!r}])\n"
        "assert 'jax' not in sys.modules\n"
    )
    runs = [
        subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True)
        for _ in range(2)
    ]
    expected = [expected for text, _, expected in EXACT if isinstance(text, str)]
    assert runs[0].stdout == runs[1].stdout == f"{expected}\n"
    assert any((tmp_path / "pint").iterdir())
