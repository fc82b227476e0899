"""``jaxprint fit rotational``, the flow-curve CSV reader and the bundled synthetic flow sweep.

Run in-process through ``main(argv)``. The statistics of the fit itself are ``fit.rotational``'s (tested in
``test_fit_other.py``); here the oracles are the generating values of the bundled synthetic data, the Python
API called with the same data converted to SI by hand, and the same numbers written in other layouts
(semicolons, tabs, decimal commas, shear stress instead of viscosity).
"""

import contextlib
import importlib.util
import io as stdio
import json
import re
from pathlib import Path

import numpy as np
import pytest

from jaxprint import io
from jaxprint.cli import main
from jaxprint.cli.common import MODEL_CHOICES
from jaxprint.cli.rotational import model_names
from jaxprint.fit import capillary, rotational


@pytest.fixture(autouse=True, scope="module")
def _no_user_cache():
    """In-process runs leave the user's cache folder and the session's JAX configuration alone."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("JAXPRINT_CACHE_DIR", "off")
        yield


EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
DATA = EXAMPLES / "rotational_synthetic.csv"
#: generating values of the bundled CSV (examples/make_rotational_data.py)
TRUTH = {"eta0": 6.8, "K": 1 / 27.9, "alpha": 0.78}
NOISE = 0.04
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
    "shear_rate_range",
    "warnings",
    "inputs",
}


def _run(capsys, *argv):
    status = main(["fit", "rotational", *map(str, argv)])
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def _json(*argv) -> dict:
    buffer = stdio.StringIO()
    with contextlib.redirect_stdout(buffer):
        assert main(["fit", "rotational", *map(str, argv), "--json"]) == 0
    return json.loads(buffer.getvalue())


@pytest.fixture(scope="module")
def bundled_json():
    """The JSON of the default (Cross, log residuals) fit of the bundled CSV, computed once."""
    return _json(DATA)


def _rows(path=DATA):
    """The bundled data as written: (shear rate [1/s], viscosity [mPa s]) texts."""
    return [
        tuple(c.strip() for c in line.split(","))
        for line in path.read_text().splitlines()
        if line[:1].isdigit()
    ]


# =========================================================================================== the bundled data


def test_generator_reproduces_the_bundled_csv_byte_for_byte():
    spec = importlib.util.spec_from_file_location(
        "make_rotational_data", EXAMPLES / "make_rotational_data.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    text = DATA.read_text(encoding="utf-8")
    assert module.make_csv_text() == text
    assert text.splitlines()[0].startswith("#") and "SYNTHETIC" in text.splitlines()[0]


def test_fit_of_the_bundled_csv_recovers_the_generating_values(bundled_json):
    result = bundled_json
    assert set(result) == JSON_KEYS
    assert result["model"] == "cross" and result["residuals"] == "log" and result["converged"]
    assert result["n_points"] == 26 and result["dof"] == 23 and result["warnings"] == []
    assert result["shear_rate_range"] == [0.01, 1000.0]
    assert result["units"] == {"eta0": "Pa s", "K": "s", "alpha": "-"}
    for name, truth in TRUTH.items():
        # seed 0, the first one tried: every generating value within 3 standard errors (it is within 1.3)
        # and inside its 95 % interval
        assert abs(result["params"][name] - truth) < 3 * result["stderr"][name], name
        lo, hi = result["confidence_intervals"][name]
        assert lo <= truth <= hi, name
    # the residual scale estimates the generator's 4 % log-normal noise: with 23 degrees of freedom its
    # relative standard deviation is 1/sqrt(46) = 15 %, so ±35 % is more than 2 of them
    assert NOISE * 0.65 < result["residual_scale"] < NOISE * 1.35
    corner = result["derived"]["corner_shear_rate"]
    assert corner["value"] == pytest.approx(1 / result["params"]["K"], abs=0, rel=1e-15)
    lo, hi = corner["confidence_interval"]
    assert lo <= 27.9 <= hi


def test_json_inputs_and_the_python_api_on_the_same_data_typed_in_si(bundled_json):
    inputs = bundled_json["inputs"]
    assert inputs == {
        "data": str(DATA),
        "rows": 26,
        "columns": {"shear_rate": "shear rate [1/s]", "viscosity": "viscosity [mPa s]"},
        "given": "viscosity",
        "sigma": False,
        "residuals": "log",
        "model": "cross",
    }
    rows = _rows()
    rate = np.array([float(r) for r, _ in rows])
    eta = np.array([float(v) * 1e-3 for _, v in rows])  # mPa s -> Pa s by hand
    fit = rotational.fit(rate, eta, model="cross")
    for name in TRUTH:
        # the same fit on the same floats up to the last bits of the unit conversion
        assert bundled_json["params"][name] == pytest.approx(fit.params[name], abs=0, rel=1e-8), name
        assert bundled_json["stderr"][name] == pytest.approx(fit.stderr[name], abs=0, rel=1e-6), name
    assert bundled_json["aicc"] == pytest.approx(fit.aicc, abs=0, rel=1e-8)


def test_table_output(capsys):
    status, out, err = _run(capsys, DATA, "--model", "cy")  # an alias of the registry
    assert status == 0 and err == ""
    assert out.startswith(
        "26 points from rotational_synthetic.csv (viscosities); shear rates 0.01 ... 1000 1/s"
    )
    for text in (
        "carreau-yasuda model, log residuals",
        "eta0",
        "a1",
        "a2",
        "1/K",
        "95 % confidence interval",
    ):
        assert text in out, text
    for text in ("dof = 22", "scatter of eta", "AICc", "BIC", "converged", "no identifiability warnings"):
        assert text in out, text


# =========================================================================================== --compare


def test_compare_ranks_every_registry_model(capsys):
    result = _json(DATA, "--compare")
    assert set(result) == {"criterion", "recommended", "recommendation", "fits", "inputs"}
    assert result["criterion"] == "aicc" and result["inputs"]["models"] == list(capillary.MODELS)
    ranked = [f["model"] for f in result["fits"]]
    assert sorted(ranked) == sorted(capillary.MODELS)
    aicc = [f["aicc"] for f in result["fits"]]
    assert aicc == sorted(aicc) and all(set(f) == JSON_KEYS - {"inputs"} for f in result["fits"])
    # Cross and Carreau-Yasuda (which contains Cross, a1 = a2) describe the sweep; the one-slope models do not.
    # On this noise draw AICc prefers Carreau-Yasuda by 3.4 (docs/fit.md)
    assert set(ranked[:2]) == {"cross", "carreau-yasuda"} and result["recommended"] == ranked[0]
    assert result["recommendation"].startswith(f"{ranked[0]} is recommended (AICc ")
    status, out, _ = _run(capsys, DATA, "--compare")
    assert status == 0 and "models ranked by AICc" in out and "recommended model:" in out
    lines = out.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("rank"))
    assert [line.split()[1] for line in lines[start + 1 : start + 1 + len(ranked)]] == ranked


def test_model_choices_follow_the_fit_registry(capsys, monkeypatch):
    assert model_names() == tuple(capillary.MODELS)
    status, out, _ = _run(capsys, "--help")
    assert status == 0 and out.startswith("usage: jaxprint fit rotational")
    words = re.sub(r"-\s+", "-", " ".join(out.split()))  # argparse wraps lines after hyphens
    assert "%(" not in out and all(name in words for name in capillary.MODELS)
    # --help lists the constant cli.common.MODEL_CHOICES (no JAX import for a help text); it must equal the
    # registry, while the validation of a given value reads the registry itself
    assert sorted(MODEL_CHOICES) == sorted(capillary.MODELS)
    status, _, err = _run(capsys, DATA, "--model", "maxwell")
    assert status == 2 and "invalid choice: 'maxwell'" in err and "'herschel-bulkley'" in err
    # a value is validated against the registry itself (an alias, a model added there)
    monkeypatch.setitem(capillary.MODELS, "new-ink", capillary.MODELS["power-law"])
    from jaxprint.cli.rotational import _ModelChoices

    assert "new-ink" in _ModelChoices() and "cy" in _ModelChoices() and "maxwell" not in _ModelChoices()


def test_usage_errors(capsys):
    status, _, err = _run(capsys, DATA, "--model", "cross", "--compare")
    assert status == 2 and "not allowed with" in err
    status, _, err = _run(capsys, DATA, "--residuals", "squared")
    assert status == 2 and "invalid choice" in err


# =========================================================================================== layouts and units


def _write(tmp_path, text, name="sweep.csv"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_decimal_comma_tsv_and_semicolon_csv_read_the_same_numbers(tmp_path, bundled_json):
    reference = io.read_flow_curve_csv(DATA)
    rows = _rows()
    layouts = {
        "semicolon.csv": ("shear rate [1/s];viscosity [mPa s]", ";", False),
        "semicolon_comma.csv": ("shear rate [1/s];viscosity [mPa s]", ";", True),
        "tab_comma.tsv": ("shear rate [1/s]\tviscosity [mPa s]", "\t", True),
    }
    for name, (header, separator, decimal_comma) in layouts.items():
        lines = [separator.join(c.replace(".", ",") if decimal_comma else c for c in row) for row in rows]
        path = _write(tmp_path, "# a flow sweep\n" + header + "\n" + "\n".join(lines) + "\n", name)
        if decimal_comma:
            assert "0,0100" in path.read_text()
        table = io.read_flow_curve_csv(path)
        np.testing.assert_array_equal(table.shear_rate, reference.shear_rate, err_msg=name)
        np.testing.assert_array_equal(table.viscosity, reference.viscosity, err_msg=name)
        assert table.lines == tuple(range(3, 29)) and table.sigma is None
    result = _json(path)  # the tab-separated decimal-comma file fits exactly like the bundled one
    assert result["params"] == bundled_json["params"] and result["stderr"] == bundled_json["stderr"]


def test_shear_stress_input_equals_viscosity_input(tmp_path, bundled_json):
    rows = _rows()
    # stress = eta * rate in kPa (another unit), sigma in Pa: 5 % of the stress, and the same sigma given as
    # a viscosity in mPa s; the reader divides both by the shear rate
    rate = [float(r) for r, _ in rows]
    eta = [float(v) * 1e-3 for _, v in rows]  # Pa s
    stress_kpa = [repr(e * r / 1e3) for e, r in zip(eta, rate, strict=True)]
    sigma_pa = [repr(0.05 * e * r) for e, r in zip(eta, rate, strict=True)]
    sigma_mpa_s = [repr(0.05 * e * 1e3) for e in eta]
    stress = _write(
        tmp_path,
        "Shear Rate (1/s), Shear Stress (kPa), sigma (Pa)\n"
        + "\n".join(f"{r}, {s}, {d}" for (r, _), s, d in zip(rows, stress_kpa, sigma_pa, strict=True))
        + "\n",
        "stress.csv",
    )
    viscosity = _write(
        tmp_path,
        "shear rate [1/s], viscosity [mPa s], sigma [mPa s]\n"
        + "\n".join(f"{r}, {v}, {d}" for (r, v), d in zip(rows, sigma_mpa_s, strict=True))
        + "\n",
        "viscosity.csv",
    )
    a, b = io.read_flow_curve_csv(stress), io.read_flow_curve_csv(viscosity)
    assert a.given == "shear_stress" and b.given == "viscosity"
    assert a.columns == {
        "shear_rate": "Shear Rate (1/s)",
        "shear_stress": "Shear Stress (kPa)",
        "sigma": "sigma (Pa)",
    }
    # eta * rate / 1e3 written with repr, read back, * 1e3 / rate: a few roundings of 1 ulp each
    np.testing.assert_allclose(a.viscosity, b.viscosity, rtol=1e-14, atol=0)
    np.testing.assert_allclose(a.sigma, b.sigma, rtol=1e-14, atol=0)
    np.testing.assert_allclose(b.viscosity, io.read_flow_curve_csv(DATA).viscosity, rtol=1e-15)
    from_stress, from_viscosity = _json(stress), _json(viscosity)
    assert from_stress["inputs"]["given"] == "shear_stress" and from_stress["inputs"]["sigma"] is True
    for name in TRUTH:
        # ~1e-15 input differences; the optimiser's tolerances make the fit continuous to ~1e-9
        assert from_stress["params"][name] == pytest.approx(from_viscosity["params"][name], abs=0, rel=1e-9)
        assert from_stress["stderr"][name] == pytest.approx(from_viscosity["stderr"][name], abs=0, rel=1e-6)
    # a known sigma of 5 % against 4 % scatter: chi^2 statistics, close to but not the unweighted fit
    assert from_viscosity["residual_scale"] == 1.0
    assert from_viscosity["params"]["eta0"] == pytest.approx(bundled_json["params"]["eta0"], abs=0, rel=0.02)


def test_reader_keeps_repeated_shear_rates_which_the_viscosity_table_refuses(tmp_path):
    path = _write(tmp_path, "shear_rate, eta, stress [Pa]\n1, 3, 3\n10, 2, 20\n1, 3.1, 3.1\n")
    table = io.read_flow_curve_csv(path)  # the viscosity column wins over the stress column
    np.testing.assert_array_equal(table.shear_rate, [1.0, 10.0, 1.0])
    np.testing.assert_array_equal(table.viscosity, [3.0, 2.0, 3.1])
    assert table.given == "viscosity" and set(table.columns) == {"shear_rate", "viscosity"}
    with pytest.raises(ValueError, match="lines 2 and 4: the shear rate 1 1/s appears twice"):
        io.read_viscosity_csv(path)
    # the pipe's table reader takes stresses and decimal commas too, sorted
    rate, eta = io.read_viscosity_csv(_write(tmp_path, "tau [Pa];rate [1/s]\n20;10\n2,5;1\n", "b.csv"))
    np.testing.assert_array_equal(rate, [1.0, 10.0])
    np.testing.assert_array_equal(eta, [2.5, 2.0])


# =========================================================================================== --plot


def test_plot_is_written_and_not_overwritten_without_force(capsys, tmp_path):
    plot = tmp_path / "fit.png"
    status, _, err = _run(capsys, DATA, "--plot", plot)
    assert status == 0 and "wrote" in err
    before = plot.read_bytes()
    assert before[:8] == b"\x89PNG\r\n\x1a\n" and len(before) > 10_000
    status, out, err = _run(capsys, DATA, "--plot", plot)
    assert status == 2 and "--force" in err and out == ""  # refused before reading or fitting
    assert plot.read_bytes() == before
    status, _, _ = _run(capsys, DATA, "--plot", plot, "--force", "--model", "power-law")
    assert status == 0 and plot.read_bytes() != before
    status, _, err = _run(capsys, DATA, "--plot", tmp_path / "fit.txt")
    assert status == 2 and "--plot" in err and not (tmp_path / "fit.txt").exists()
    status, _, err = _run(capsys, DATA, "--plot", DATA)
    assert status == 2 and "refusing" in err


# =========================================================================================== bad files

GOOD = "1, 6\n10, 4\n100, 1\n1000, 0.2\n"


@pytest.mark.parametrize(
    "text, expected",
    [
        ("shear rate [1/s], temperature [K]\n" + GOOD, ["line 1", "no viscosity column", "shear-stress"]),
        ("speed [rpm], viscosity [Pa s]\n" + GOOD, ["line 1", "no shear-rate column"]),
        (
            "shear rate [1/s], viscosity [Pa s]\n1, 6\n10, abc\n100, 1\n1000, 0.2\n",
            ["line 3", "column 'viscosity [Pa s]'", "'abc' is not a number"],
        ),
        (
            "shear rate [1/s], viscosity [kPa]\n" + GOOD,
            ["line 1", "column 'viscosity [kPa]'", "unit 'kPa' is not a unit of viscosity"],
        ),
        (
            "shear rate [1/s], shear stress [Pa s]\n" + GOOD,
            ["line 1", "column 'shear stress [Pa s]'", "not a unit of shear stress"],
        ),
        (
            "shear rate [Pa], viscosity [Pa s]\n" + GOOD,
            ["line 1", "column 'shear rate [Pa]'", "not a unit of shear rate"],
        ),
        (
            "shear rate [1/s], viscosity [Pa s]\n1, 6\n-10, 4\n100, 1\n1000, 0.2\n",
            ["line 3", "column 'shear rate [1/s]'", "'-10' must be a finite number > 0"],
        ),
        (
            "shear rate [1/s], viscosity [Pa s]\n1, 6\n10\n100, 1\n1000, 0.2\n",
            ["line 3", "column 'viscosity [Pa s]'", "missing value"],
        ),
        (
            "shear rate [1/s], viscosity [Pa s]\n1, 6\n10, 4,5\n100, 1\n1000, 0.2\n",
            ["line 3", "3 cells", "header (", "decimal comma in a comma-separated file"],
        ),
        (
            "shear rate [1/s]; viscosity [Pa s]; sigma [m]\n1; 6; 1\n10; 4; 1\n100; 1; 1\n1000; 0.2; 1\n",
            ["line 1", "column 'sigma [m]'", "neither a unit of viscosity nor one of shear stress"],
        ),
        ("shear rate [1/s], viscosity [Pa s]\n1, 6\n10, 4\n100, 1\n", ["too few data rows (3)", "cross"]),
        (
            "shear rate [1/s], viscosity [Pa s]\n1, 6\n1, 6.1\n10, 4\n10, 4.1\n",
            ["only 2 different shear rate(s)", "'shear rate [1/s]'"],
        ),
        ("1, 6\n10, 4\n", ["line 1", "no header row"]),
        ("# only a comment\n", ["no header row"]),
    ],
)
def test_bad_file_exits_2_with_one_line_naming_the_problem(capsys, tmp_path, text, expected):
    path = _write(tmp_path, text)
    status, out, err = _run(capsys, path)
    assert status == 2 and out == ""
    assert err.startswith("jaxprint: error: ") and err.count("\n") == 1 and "Traceback" not in err
    assert str(path) in err
    for piece in expected:
        assert piece in err, (piece, err)


def test_missing_file_exits_2(capsys, tmp_path):
    status, _, err = _run(capsys, tmp_path / "nope.csv")
    assert status == 2 and "nope.csv: No such file or directory" in err
