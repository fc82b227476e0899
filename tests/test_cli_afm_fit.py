"""``jaxprint fit afm`` on real instrument files (tests/data/afm, from afmformats' MIT sdist): models, maps,
outputs, user errors. The E values are checked against nanite 4.2.3 (tests/data/afm/nanite_reference.json)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from jaxprint.cli import main

DATA = Path(__file__).parent / "data" / "afm"
EXAMPLE = Path(__file__).parents[1] / "examples" / "afm" / "force-save-example.jpk-force"


@pytest.fixture(autouse=True, scope="module")
def _no_user_cache():
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("JAXPRINT_CACHE_DIR", "off")
        yield


@pytest.fixture(scope="module")
def nanite():
    reference = json.loads((DATA / "nanite_reference.json").read_text())
    table = {}
    for curve in reference["curves"]:
        for fit in curve.get("fits", []):
            table[(curve["file"], fit["model"], fit["weighting"])] = fit
    return table


def _run(capsys, *argv):
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


def _nanite_E(nanite, file, model, weighting="none"):
    return nanite[(file, model, weighting)]["E"]


@pytest.mark.parametrize(
    ("model", "nanite_model"), [("paraboloid", "hertz_para"), ("sneddon-sphere", "sneddon_spher")]
)
def test_example_curve_matches_nanite(capsys, nanite, model, nanite_model):
    """The README's example with jaxprint's own defaults (contact point fitted jointly from the "deviation"
    start, nanite's contact-point weighting of 1 µm) against nanite's default fit of the same model, ν = 0.5,
    R = 10 µm, whole approach; and with the weighting off against nanite's plain least-squares fit. Both
    within 1 % (the same objective over the same points; the reader gives nanite's tip position; measured
    1e-6). The two weightings differ by 5 % on this curve, so the test tells them apart."""
    argv = ("fit", "afm", EXAMPLE, "--model", model, "--tip-radius", "10um", "--json")
    for extra, weighting in (((), "nanite default"), (("--weight-contact-point", "0"), "none")):
        status, out, err = _run(capsys, *argv, *extra)
        assert status == 0, err
        result = json.loads(out)
        assert result["model"] == model and len(result["curves"]) == 1
        curve = result["curves"][0]
        assert curve["E"] == pytest.approx(
            _nanite_E(nanite, EXAMPLE.name, nanite_model, weighting), abs=0, rel=0.01
        )
        assert curve["E_stderr"] > 0 and curve["contact_point"] is not None and curve["nu"] == 0.5
        assert isinstance(curve["trustworthy"], bool) and isinstance(curve["reason"], str)
    default = _nanite_E(nanite, EXAMPLE.name, nanite_model, "nanite default")
    assert abs(default / _nanite_E(nanite, EXAMPLE.name, nanite_model, "none") - 1) > 0.03


def test_igor_and_workshop_files(capsys, nanite, tmp_path):
    status, out, err = _run(capsys, "fit", "afm", DATA / "fmt-igor-fd_U3_3_p10004.ibw", "--model", "paraboloid",
                            "--tip-radius", "10um", "--json")  # fmt: skip
    assert status == 0, err
    E = json.loads(out)["curves"][0]["E"]
    # a drifting baseline: the joint fit (contact point, baseline free) lands within 1 % of nanite's default
    # fit (measured 0.14 %: the approach/retract split differs by 5 points)
    igor = _nanite_E(nanite, "fmt-igor-fd_U3_3_p10004.ibw", "hertz_para", "nanite default")
    assert E == pytest.approx(igor, abs=0, rel=0.01)
    workshop = DATA / "fmt-afm-workshop-fd_single_2021-10-22_14.16.csv"
    status, _, err = _run(capsys, "fit", "afm", workshop, "--model", "paraboloid", "--tip-radius", "10um")
    assert status == 2 and "--spring-constant" in err and len(err.strip().splitlines()) == 1
    status, out, err = _run(capsys, "fit", "afm", workshop, "--model", "paraboloid", "--tip-radius", "10um",
                            "--spring-constant", "20", "--json")  # fmt: skip
    assert status == 0, err
    assert json.loads(out)["curves"][0]["E"] > 0


def test_force_map_csv_plot_and_json(capsys, tmp_path):
    """A 2x2 JPK map in one vectorised fit: four rows in the CSV with the grid positions, a PNG map."""
    table, image = tmp_path / "E.csv", tmp_path / "E.png"
    path = DATA / "fmt-jpk-fd_map2x2_extracted.jpk-force-map"
    status, out, err = _run(capsys, "fit", "afm", path, "--model", "paraboloid", "--tip-radius", "5um", "--json",
                            "--csv", table, "--plot", image)  # fmt: skip
    assert status == 0, err
    curves = json.loads(out)["curves"]
    assert len(curves) == 4 and all(c["E"] is not None and c["E"] > 0 for c in curves)
    rows = list(csv.DictReader(table.open()))
    assert len(rows) == 4 and {"E [Pa]", "contact_point [m]", "trustworthy", "position_x [m]"} <= set(rows[0])
    # the file is a 2x2 extract of a 10x10 map: the grid indices of its corners
    grid = sorted({(int(r["grid_index_x"]), int(r["grid_index_y"])) for r in rows})
    assert len(grid) == 4 and all(0 <= v <= 9 for xy in grid for v in xy)
    for row, curve in zip(rows, curves, strict=True):
        assert float(row["E [Pa]"]) == pytest.approx(curve["E"], abs=0, rel=1e-9)
    assert image.stat().st_size > 1000
    # a single curve of the map gives the same E as in the vectorised fit
    status, out, _ = _run(capsys, "fit", "afm", path, "--model", "paraboloid", "--tip-radius", "5um", "--curves",
                          "2", "--json")  # fmt: skip
    assert status == 0
    single = json.loads(out)["curves"][0]
    assert single["curve"] == 2 and single["E"] == pytest.approx(curves[2]["E"], abs=0, rel=1e-6)


def test_single_curve_plot_and_text(capsys, tmp_path):
    image = tmp_path / "fit.png"
    status, out, err = _run(capsys, "fit", "afm", DATA / "fmt-jpk-fd_spot3-0192.jpk-force", "--model", "cone",
                            "--half-angle", "17.5", "--plot", image)  # fmt: skip
    assert status == 0, err
    assert "E = " in out and image.stat().st_size > 1000
    status, _, err = _run(capsys, "fit", "afm", DATA / "fmt-jpk-fd_spot3-0192.jpk-force", "--model", "cone",
                          "--half-angle", "17.5", "--plot", image)  # fmt: skip
    assert status == 2 and "already exists" in err


def test_cell_model_on_an_instrument_file(capsys, tmp_path):
    """The compression cell model on a real curve: indentation from the estimated contact point, the contact
    point fitted as an offset; a finite E and w, and the contact point reported in the file's frame."""
    image = tmp_path / "cell.png"
    status, out, err = _run(
        capsys, "fit", "afm", EXAMPLE, "--model", "compression", "--radius", "10um", "--json", "--plot", image
    )
    assert status == 0, err
    curve = json.loads(out)["curves"][0]
    assert curve["E"] > 0 and 0.25 <= curve["w"] <= 1.0 and curve["nu"] == 0.48
    assert curve["contact_point"] == pytest.approx(curve["contact_point_estimate"], abs=2e-6)
    assert image.stat().st_size > 1000


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        ([], "give --model"),
        (["--model", "paraboloid"], "--tip-radius"),
        (["--model", "cone"], "--half-angle"),
        (["--model", "cone", "--half-angle", "95"], "(0, 90)"),
        (["--model", "compression", "--radius", "10um", "--nu", "0.5"], "[0.3, 0.49]"),
        (["--model", "paraboloid", "--tip-radius", "5um", "--radius", "10um"], "--radius"),
        (["--model", "paraboloid", "--tip-radius", "-5um"], "--tip-radius"),
        (["--model", "paraboloid", "--tip-radius", "5um", "--curves", "7"], "curve 7 does not exist"),
    ],
)
def test_user_errors(capsys, argv, message):
    status, _, err = _run(capsys, "fit", "afm", EXAMPLE, *argv)
    assert status == 2 and message in err and "Traceback" not in err, err
