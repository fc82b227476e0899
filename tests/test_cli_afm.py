"""``jaxprint afm simulate`` and ``jaxprint fit afm``: outputs, round trip, user errors (exit status 2)."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from jaxprint._afm import master as _afm_master
from jaxprint.cli import main
from jaxprint.fit import afm as fit_afm


@pytest.fixture(autouse=True, scope="module")
def _no_user_cache():
    """In-process runs leave the user's cache folder and the session's JAX configuration alone."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("JAXPRINT_CACHE_DIR", "off")
        yield


def _run(capsys, *argv):
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    """One CLI simulation on the 2694-tetrahedron mesh: 8 points to δ = 0.6, w = 0.5, E = 200 Pa, R = 8.6 µm."""
    folder = tmp_path_factory.mktemp("afm")
    argv = [
        "afm", "simulate", "--radius", "8.6um", "--E", "200Pa", "--w", "0.5", "--element-size", "0.2",
        "--max-deformation", "0.6", "--points", "8", "--csv", str(folder / "curve.csv"),
        "--plot", str(folder / "curve.png"), "--meshes", str(folder / "meshes"), "--json",
    ]  # fmt: skip
    status = main(argv)
    return status, folder


@pytest.mark.slow
def test_simulate_writes_everything(simulated, capsys):
    status, folder = simulated
    assert status == 0
    rows = list(csv.reader((folder / "curve.csv").open()))
    assert rows[0][:2] == ["deformation [-]", "force [N]"] and len(rows) == 9
    force = np.array([float(r[1]) for r in rows[1:]])
    assert np.all(np.diff(force) > 0)
    assert (folder / "curve.png").stat().st_size > 1000
    meshes = sorted((folder / "meshes").glob("point_*.vtu"))
    assert len(meshes) == 8
    import meshio

    deformed = meshio.read(meshes[-1])
    height = np.ptp(deformed.points[:, 2])
    assert height == pytest.approx(
        2 * 8.6e-6 * (1 - 0.6), abs=0, rel=1e-9
    )  # the last point is squeezed to 40 %
    # refuses to overwrite without --force
    status, _, err = _run(capsys, "afm", "simulate", "--radius", "8.6um", "--E", "200Pa", "--element-size", "0.3",
                          "--points", "2", "--csv", str(folder / "curve.csv"))  # fmt: skip
    assert status == 2 and "jaxprint: error:" in err


@pytest.mark.slow
def test_round_trip_simulate_csv_fit(simulated, capsys):
    # the fit of the simulated curve recovers E and w; the master curves are the finer h = 0.15 mesh, which is
    # 3–7 % softer than this h = 0.2 one (spec §9.5 mesh table), so E comes out a few % high: within 10 %
    _, folder = simulated
    status, out, err = _run(capsys, "fit", "afm", str(folder / "curve.csv"), "--radius", "8.6um", "--json")
    assert status == 0, err
    result = json.loads(out)["curves"][0]
    assert result["E"] == pytest.approx(200.0, abs=0, rel=0.10)
    assert abs(result["w"] - 0.5) < 0.3
    assert result["hertz"]["E"] > 0 and result["hertz"]["rss"] > result["rss"]
    status, out, _ = _run(capsys, "fit", "afm", str(folder / "curve.csv"), "--radius", "8.6um", "--w", "0.5")
    assert status == 0 and "E " in out and "Hertz" in out


@pytest.mark.slow
def test_fit_reads_units_gap_and_plots(tmp_path, capsys):
    # a gap column in µm and forces in nN, from the model with E = 150 Pa, w = 0.25, R = 10 µm
    table = _afm_master.interpolant(fit_afm.master_curves())
    radius = 10e-6
    delta = np.linspace(0.05, 0.6, 40)  # 40 points: shares the compiled fit with tests/test_fit_afm.py
    force = 150.0 * radius**2 * np.asarray(_afm_master.master_force(table, delta, 0.25, 0.48))
    path = tmp_path / "gap.csv"
    with path.open("w") as handle:
        handle.write("# synthetic\ngap [um]; force [nN]; sigma [nN]\n")
        for d, f in zip(delta, force, strict=True):
            handle.write(f"{float(2 * radius * (1 - d) * 1e6)!r}; {float(f * 1e9)!r}; 0.1\n")
    status, out, err = _run(capsys, "fit", "afm", str(path), "--radius", "10um", "--json", "--plot",
                            str(tmp_path / "fit.png"))  # fmt: skip
    assert status == 0, err
    result = json.loads(out)["curves"][0]
    # noise-free: exact up to the optimiser stopping rule in the flat E–w valley (~1e-6 measured)
    assert result["E"] == pytest.approx(150.0, abs=0, rel=1e-5) and result["w"] == pytest.approx(
        0.25, abs=1e-4
    )
    assert (tmp_path / "fit.png").stat().st_size > 1000


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("force [nN]\n1\n2\n", "one of a deformation"),
        ("deformation [-],force [nN]\n0.1,abc\n0.2,2\n", "not a number"),
        ("deformation [-],force [kg]\n0.1,1\n0.2,2\n", "not a unit of N"),
        ("deformation [-],gap [um],force [nN]\n0.1,1,1\n0.2,2,2\n", "exactly one"),
    ],
)
def test_fit_bad_csv(tmp_path, capsys, content, message):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    status, _, err = _run(capsys, "fit", "afm", str(path), "--radius", "8um")
    assert status == 2 and "jaxprint: error:" in err and message in err


def test_cli_user_errors(tmp_path, capsys):
    status, _, err = _run(capsys, "fit", "afm", str(tmp_path / "missing.csv"), "--radius", "8um")
    assert status == 2 and "no such file" in err.lower()
    status, _, err = _run(capsys, "afm", "simulate", "--radius", "-1um", "--E", "1Pa")
    assert status == 2 and "--radius" in err
    status, _, err = _run(
        capsys, "afm", "simulate", "--radius", "8um", "--E", "1Pa", "--plot", str(tmp_path / "a.txt")
    )
    assert status == 2 and "jaxprint: error:" in err
    status, _, err = _run(
        capsys, "afm", "simulate", "--radius", "8um", "--E", "1Pa", "--max-deformation", "0.99"
    )
    assert status == 2 and "--max-deformation" in err
    path = tmp_path / "x.jpk-force"  # an empty instrument file: one line that names it, no traceback
    path.write_text("")
    status, _, err = _run(capsys, "fit", "afm", str(path), "--radius", "8um")
    assert (
        status == 2 and "x.jpk-force" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    )


def test_messages_name_the_option_value_and_unit(tmp_path, capsys):
    status, _, err = _run(
        capsys, "afm", "simulate", "--radius", "40um", "--E", "580Pa", "--probe-radius", "26.5um",
        "--max-indentation", "100um", "--json",
    )  # fmt: skip
    assert status == 2
    assert "--max-indentation: '100um' = 100 um is outside the valid range (0, 76) um" in err
    assert "np.float64" not in err
    status, _, err = _run(capsys, "afm", "simulate", "--radius", "8um", "--E", "-5Pa")
    assert status == 2 and "--E: '-5Pa' = -5 Pa is outside the valid range (0, inf) Pa" in err
    same = tmp_path / "same.png"
    status, _, err = _run(
        capsys, "afm", "simulate", "--radius", "8um", "--E", "1Pa", "--csv", str(same), "--plot", str(same)
    )
    assert status == 2 and "--csv and --plot both name" in err and not same.exists()
