"""``jaxprint fit capillary``, the capillary CSV reader, the bundled synthetic data and the demo's ink fit.

Run in-process through ``main(argv)``. The statistics of the fit itself (calibration of the intervals,
identifiability, Bagley, Rabinowitsch) are tested in ``test_fit_capillary.py``; here the oracles are the
generating values of the bundled synthetic data and the Python API called with the same data typed in SI.
"""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from jaxprint import io
from jaxprint.cli import main
from jaxprint.cli.fit import MODEL_CHOICES
from jaxprint.fit import capillary


@pytest.fixture(autouse=True, scope="module")
def _no_user_cache():
    """In-process runs leave the user's cache folder and the session's JAX configuration alone."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("JAXPRINT_CACHE_DIR", "off")
        yield


EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
DATA = EXAMPLES / "alginate_capillary_synthetic.csv"
NEEDLE = ["--radius", "275.5um", "--length", "28mm"]
DENSITY = ["--density", "1000 kg/m^3"]
#: generating values of the bundled CSV (examples/make_capillary_data.py)
TRUTH = {"eta0": 6.8, "K": 1 / 27.9, "alpha": 0.78}
JSON_KEYS = {
    "model",
    "residuals",
    "params",
    "stderr",
    "confidence_intervals",
    "confidence_level",
    "profile_intervals",
    "units",
    "correlation",
    "derived",
    "n_points",
    "dof",
    "rss",
    "residual_scale",
    "aic",
    "aicc",
    "bic",
    "converged",
    "iterations",
    "wall_shear_rate_range",
    "warnings",
    "inputs",
}


def _run(capsys, *argv):
    status = main(["fit", "capillary", *map(str, argv)])
    captured = capsys.readouterr()
    return status, captured.out, captured.err


@pytest.fixture(scope="module")
def bundled_json():
    """The JSON of the default (Cross, log residuals) fit of the bundled CSV, computed once."""
    import contextlib
    import io as stdio

    buffer = stdio.StringIO()
    with contextlib.redirect_stdout(buffer):
        assert main(["fit", "capillary", str(DATA), *NEEDLE, *DENSITY, "--json"]) == 0
    return json.loads(buffer.getvalue())


# =========================================================================================== the bundled data


def _generator():
    spec = importlib.util.spec_from_file_location("make_capillary_data", EXAMPLES / "make_capillary_data.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_generator_reproduces_the_bundled_csv_byte_for_byte():
    # rounded to 4 significant digits, so the last bits of the float64 solver cannot change the text
    assert _generator().make_csv_text() == DATA.read_text(encoding="utf-8")


def test_bundled_csv_says_it_is_synthetic():
    head = DATA.read_text(encoding="utf-8").splitlines()[0]
    assert head.startswith("#") and "SYNTHETIC" in head


def test_fit_of_the_bundled_csv_recovers_the_generating_values(bundled_json):
    result = bundled_json
    assert set(result) == JSON_KEYS
    assert result["model"] == "cross" and result["residuals"] == "log" and result["converged"]
    assert set(result["params"]) == set(TRUTH) and result["n_points"] == 10 and result["dof"] == 7
    assert result["warnings"] == []
    for name, truth in TRUTH.items():
        lo, hi = result["confidence_intervals"][name]
        # the 95 % intervals are calibrated (test_fit_capillary.py); seed 0, the first one tried, puts every
        # generating value inside. A stated tolerance as well: within 3 standard errors.
        assert lo <= truth <= hi, name
        assert abs(result["params"][name] - truth) < 3 * result["stderr"][name], name
    # the residual scale estimates the generator's 3 % log-normal noise (10 points: ±25 % is ~1.5 sigma of s)
    assert 0.03 * 0.6 < result["residual_scale"] < 0.03 * 1.4
    corner = result["derived"]["corner_shear_rate"]
    assert corner["value"] == pytest.approx(1 / result["params"]["K"], abs=0, rel=1e-15)
    lo, hi = corner["confidence_interval"]
    assert lo <= 27.9 <= hi


def test_json_inputs_and_the_python_api_on_the_same_data_typed_in_si(bundled_json):
    inputs = bundled_json["inputs"]
    assert inputs["density"] == 1000.0 and inputs["rows"] == 10 and inputs["sigma"] is False
    assert inputs["needles"] == [{"radius": 275.5e-6, "length": 28e-3, "rows": 10}]
    assert inputs["columns"] == {
        "pressure_drop": "pressure [kPa]",
        "mass_flow_rate": "mass_flow_rate [mg/min]",
    }
    assert (
        inputs["model"] == "cross" and inputs["residuals"] == "log" and inputs["entrance_correction"] is False
    )
    # independent unit conversion: kPa -> Pa, mg/min -> kg/s by hand
    rows = [line.split(",") for line in DATA.read_text().splitlines() if line[:1].isdigit()]
    dp = np.array([float(p) * 1e3 for p, _ in rows])
    mass = np.array([float(m) * 1e-6 / 60 for _, m in rows])
    fit = capillary.fit(dp, mass_flow_rate=mass, density=1000.0, radius=275.5e-6, length=28e-3)
    for name in TRUTH:
        # the same fit on the same floats up to the last bits of the unit conversion
        assert bundled_json["params"][name] == pytest.approx(fit.params[name], abs=0, rel=1e-8), name
        assert bundled_json["stderr"][name] == pytest.approx(fit.stderr[name], abs=0, rel=1e-6), name
    assert bundled_json["aicc"] == pytest.approx(fit.aicc, abs=0, rel=1e-8)


def test_table_output(capsys):
    status, out, _ = _run(capsys, DATA, *NEEDLE, "--density", "1 g/mL")
    assert status == 0
    for text in ("eta0", "alpha", "1/K", "95 % confidence interval", "Pa s", "AICc", "BIC", "dof = 7"):
        assert text in out, text
    assert "no identifiability warnings" in out and "mass flow rates at 1000 kg/m^3" in out


# =========================================================================================== --compare


@pytest.mark.slow
def test_compare_ranks_the_models_and_recommends_cross(capsys):
    status, out, _ = _run(capsys, DATA, *NEEDLE, *DENSITY, "--compare")
    assert status == 0
    assert "models ranked by AICc" in out and "recommendation: cross is recommended" in out
    lines = out.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("rank"))
    ranking = [line.split()[1] for line in lines[start + 1 : start + 1 + len(MODEL_CHOICES)]]
    # every model of the command's registry is ranked (the yield-stress ones included); Cross data: Cross first
    assert ranking[0] == "cross" and set(ranking) == set(MODEL_CHOICES)

    status, out, _ = _run(capsys, DATA, *NEEDLE, *DENSITY, "--compare", "--json")
    assert status == 0
    result = json.loads(out)
    assert result["recommended"] == "cross" and result["criterion"] == "aicc"
    assert result["recommendation"].startswith("cross is recommended")
    aicc = [f["aicc"] for f in result["fits"]]
    assert aicc == sorted(aicc) and all(set(f) == JSON_KEYS - {"inputs"} for f in result["fits"])
    assert result["inputs"]["models"] == list(MODEL_CHOICES)


# =========================================================================================== --plot


def test_plot_is_written_and_not_overwritten_without_force(capsys, tmp_path):
    plot = tmp_path / "fit.png"
    status, _, err = _run(capsys, DATA, *NEEDLE, *DENSITY, "--plot", plot)
    assert status == 0 and plot.stat().st_size > 10_000 and "wrote" in err
    before = plot.read_bytes()
    status, out, err = _run(capsys, DATA, *NEEDLE, *DENSITY, "--plot", plot)
    assert status == 2 and "--force" in err and out == ""  # refused before fitting
    assert plot.read_bytes() == before
    status, _, _ = _run(capsys, DATA, *NEEDLE, *DENSITY, "--plot", plot, "--force")
    assert status == 0
    status, _, err = _run(capsys, DATA, *NEEDLE, *DENSITY, "--plot", tmp_path / "fit.txt")
    assert status == 2 and "--plot" in err


# =========================================================================================== bad input


def _csv(tmp_path, text, name="data.csv"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


GOOD_ROWS = "20, 1\n40, 4\n60, 10\n80, 30\n100, 70\n"


@pytest.mark.parametrize(
    "text, options, expected",
    [
        ("pressure [kPa], mass [mg/min]\n" + GOOD_ROWS, DENSITY, ["line 1", "flow column", "mass_flow_rate"]),
        ("flow_rate [uL/min], other\n1, 2\n3, 4\n", [], ["line 1", "pressure-drop column"]),
        (
            "pressure_drop [kPa], flow_rate [uL/min]\n20, 1\n40, abc\n60, 3\n80, 4\n",
            [],
            ["line 3", "'flow_rate [uL/min]'", "'abc' is not a number"],
        ),
        (
            "pressure_drop [kPa], flow_rate [uL/min]\n20, 1\n40, -2\n60, 3\n80, 4\n",
            [],
            ["line 3", "'flow_rate [uL/min]'", "> 0"],
        ),
        (
            "pressure_drop [kPa], flow_rate [uL/min]\n20, 1\n-40, 2\n60, 3\n80, 4\n",
            [],
            ["line 3", "'pressure_drop [kPa]'", "> 0"],
        ),
        (
            "pressure [kPa], mass_flow_rate [mg/min]\n" + GOOD_ROWS,
            [],
            ["mass_flow_rate [mg/min]", "--density"],
        ),
        (
            "pressure_drop [kPa], flow_rate [uL/min]\n20, 1\n40, 2\n60, 3\n",
            [],
            ["too few data rows (3)", "cross"],
        ),
        ("pressure_drop [kPa], flow_rate [uL/min]\n20, 1\n", [], ["at least 2 data rows"]),
        (
            "pressure_drop [kPa], flow_rate [mg/min]\n" + GOOD_ROWS,
            [],
            [
                "'flow_rate [mg/min]'",
                "not a unit of volumetric flow rate",
                "name the column 'mass_flow_rate'",
            ],
        ),
        ("pressure_drop [kPa], flow_rate [uL/min]\n20\n40, 2\n", [], ["line 2", "missing value"]),
        ("# only a comment\n", [], ["no header row"]),
    ],
)
def test_bad_csv_exits_2_naming_the_problem(capsys, tmp_path, text, options, expected):
    status, out, err = _run(capsys, _csv(tmp_path, text), *NEEDLE, *options)
    assert status == 2 and out == ""
    assert err.startswith("jaxprint: error: ") and "Traceback" not in err
    for piece in expected:
        assert piece in err, (piece, err)


@pytest.mark.parametrize(
    "options, expected",
    [
        (["--length", "28mm"], ["needle radius", "--radius"]),
        (["--radius", "275.5um"], ["needle length", "--length"]),
        (["--radius", "5kPa", "--length", "28mm"], ["--radius", "'5kPa'"]),
        (["--radius", "-1um", "--length", "28mm"], ["--radius", "valid range"]),
        (["--gauge", "99", "--length", "28mm"], ["--gauge", "14..34"]),
        (NEEDLE + ["--density", "5 kPa"], ["--density", "kg/m^3"]),
        (NEEDLE + ["--entrance-correction"], ["entrance_correction", "two different lengths"]),
    ],
)
def test_bad_options_exit_2_naming_the_option(capsys, options, expected):
    density = [] if "--density" in options else DENSITY
    status, _, err = _run(capsys, DATA, *options, *density)
    assert status == 2
    for piece in expected:
        assert piece in err, (piece, err)


def test_usage_errors(capsys):
    status, _, err = _run(capsys, DATA, *NEEDLE, "--model", "cross", "--compare")
    assert status == 2 and "not allowed with" in err
    status, _, err = _run(capsys, DATA, *NEEDLE, "--model", "maxwell")
    assert status == 2 and "invalid choice" in err
    assert main(["fit"]) == 2
    assert "EXPERIMENT" in capsys.readouterr().err


def test_per_row_needle_columns_conflict_with_the_options(capsys, tmp_path):
    path = _csv(
        tmp_path,
        "pressure_drop [kPa], flow_rate [uL/min], diameter [um], length [mm]\n20, 1, 551, 28\n40, 2, 551, 28\n",
    )
    status, _, err = _run(capsys, path, "--radius", "275.5um")
    assert status == 2 and "per row" in err and "'diameter [um]'" in err and "--radius" in err


# =========================================================================================== the reader


def test_reader_converts_units_and_optional_columns(tmp_path):
    path = _csv(
        tmp_path,
        "# comment\nQ (uL/min); sigma; Delta P [bar]; radius [um]; length [mm]; note\n"
        "60; 3; 0.2; 100; 10; a\n120; 6; 0.4; 150; 20; b\n",
    )
    table = io.read_capillary_csv(path)
    assert table.mass_flow_rate is None and table.lines == (3, 4)
    np.testing.assert_allclose(table.flow_rate, [1e-9, 2e-9], rtol=1e-15)  # 60 uL/min = 1e-9 m^3/s
    np.testing.assert_allclose(table.sigma, [5e-11, 1e-10], rtol=1e-15)  # no unit: the flow column's
    np.testing.assert_allclose(table.pressure_drop, [2e4, 4e4], rtol=1e-15)
    np.testing.assert_allclose(table.radius, [100e-6, 150e-6], rtol=1e-15)
    np.testing.assert_allclose(table.length, [0.01, 0.02], rtol=1e-15)
    assert table.columns["pressure_drop"] == "Delta P [bar]"


def test_reader_mass_flow_with_diameter_and_sigma_units(tmp_path):
    path = _csv(
        tmp_path,
        "pressure [kPa], mass_flow_rate [g/min], sigma [mg/min], diameter [mm]\n20, 0.06, 3, 0.5\n40, 0.12, 6, 0.5\n",
    )
    table = io.read_capillary_csv(path)
    assert table.flow_rate is None and table.length is None
    np.testing.assert_allclose(table.mass_flow_rate, [1e-6, 2e-6], rtol=1e-14)  # 0.06 g/min = 1e-6 kg/s
    np.testing.assert_allclose(table.sigma, [5e-8, 1e-7], rtol=1e-14)
    np.testing.assert_allclose(table.radius, [0.25e-3, 0.25e-3], rtol=1e-15)


def test_density_with_volumetric_data_is_noted(capsys, tmp_path):
    path = _csv(tmp_path, "pressure_drop [kPa], flow_rate [uL/min]\n" + GOOD_ROWS)
    status, out, err = _run(capsys, path, *NEEDLE, "--model", "newtonian", *DENSITY, "--json")
    assert status == 0 and "--density is not used" in err
    assert json.loads(out)["inputs"]["density"] is None


# =========================================================================================== the demo


def test_demo_fits_the_bundled_data_and_writes_fit_json(capsys, tmp_path):
    output = tmp_path / "demo"
    assert main(["demo", "--output", str(output)]) == 0
    out = capsys.readouterr().out
    assert "generating" in out and "SYNTHETIC" in out
    assert {"fit.json", "fit.png", "summary.json", "profiles.csv", "profiles.png", "report.md"} <= {
        p.name for p in output.iterdir()
    }
    fit = json.loads((output / "fit.json").read_text())
    assert set(fit) == JSON_KEYS | {"generating"}
    assert fit["generating"] == pytest.approx(TRUTH, abs=0, rel=1e-15)
    summary = json.loads((output / "summary.json").read_text())
    # the needle flow uses the fitted ink
    assert summary["inputs"]["ink"]["parameters"] == pytest.approx(fit["params"], abs=0, rel=1e-15)
    assert summary["inputs"]["ink"]["fitted_to"].endswith("alginate_capillary_synthetic.csv")
    # pub1 Fig. 7 (published parameters): the fitted ink is within its uncertainty of them; the flow at 100 kPa
    # (Q ~ p^(1/n), n ≈ 0.22) agrees to a few per cent
    assert summary["u_max"] == pytest.approx(0.1419, abs=0, rel=0.05)
    report = (output / "report.md").read_text()
    assert "## Ink fitted to capillary data" in report and "synthetic" in report and "fit.png" in report
