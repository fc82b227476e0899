"""``jaxprint demo`` (cell deformation added) and ``jaxprint assess`` (the same pipeline on the user's inputs).

Oracles: the Roscoe numbers of the report are checked against direct library calls at the fluid stress that
the linear stress profile σ_f(r) = σ_w r/A gives (pub1 eq. (2)), the exit state against the neo-Hookean closed
form σ_vM = µ|α1² − 1/α1| of an axisymmetric spheroid (``nozzle_exit.md`` §4.2), and ``assess`` against the
demo itself (the same job must give the same numbers, to the last digit, whichever way it is entered).
The demo runs once per module; the other runs use the same ink model (Cross), drive (pressure) and number of
radii so that they reuse its compiled programs (another ink type, drive or shape compiles the pipeline anew).
"""

import json
from pathlib import Path

import numpy as np
import pytest

from jaxprint import roscoe
from jaxprint.cli import main

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
JOB = EXAMPLES / "alginate_21G.toml"


@pytest.fixture(autouse=True, scope="module")
def _no_user_cache():
    """In-process runs leave the user's cache folder and the session's JAX configuration alone."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("JAXPRINT_CACHE_DIR", "off")
        yield


CAPILLARY = EXAMPLES / "alginate_capillary_synthetic.csv"
REPORT_FILES = {
    "report.md",
    "summary.json",
    "cells.json",
    "profiles.csv",
    "profiles.png",
    "cells.png",
    "fit.json",
    "fit.png",
}
PNG = b"\x89PNG\r\n\x1a\n"


def _load(folder: Path, name: str) -> dict:
    return json.loads((folder / name).read_text())


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    output = tmp_path_factory.mktemp("demo") / "out"
    assert main(["demo", "--output", str(output)]) == 0
    return output


@pytest.mark.slow
def test_demo_writes_the_cell_files(demo):
    assert {p.name for p in demo.iterdir()} == REPORT_FILES
    for name in ("cells.png", "profiles.png", "fit.png"):
        assert (demo / name).read_bytes()[:8] == PNG
    report = (demo / "report.md").read_text()
    for heading in (
        "## Needle flow",
        "## Cells",
        "## Cell deformation and stress (Roscoe theory)",
        "## Files",
    ):
        assert heading in report
    assert "](cells.png)" in report and "Maximum cell stress during printing" in report
    cells = _load(demo, "cells.json")
    assert set(cells) == {"inputs", "estimates", "roscoe"}
    assert set(cells["roscoe"]) == {"profile", "maximum_cell_stress", "exit_elongation"}
    assert cells["inputs"]["shear_modulus"] == 1000.0 and cells["inputs"]["cell_radius"] == 8e-6
    assert {"survival_sharp", "survival_gaussian", "mean_residence_time"} <= set(cells["estimates"])


@pytest.mark.slow
def test_demo_roscoe_profile_matches_direct_calls(demo):
    """Every radius: Ca = σ_w r/(A µ) and the state of ``steady_shear`` there (same solver, independent inputs)."""
    summary, cells = _load(demo, "summary.json"), _load(demo, "cells.json")
    radius, wall_stress = summary["inputs"]["radius"], summary["wall_shear_stress"]
    mu, rc = cells["inputs"]["shear_modulus"], cells["inputs"]["cell_radius"]
    rows = cells["roscoe"]["profile"]
    assert len(rows) == 41 and all(row["converged"] and row["valid"] for row in rows)
    r = np.array([row["radial_position"] for row in rows])
    # the radii span R_c .. A − R_c (1e-15: linspace rounding)
    np.testing.assert_allclose(r[[0, -1]], [rc, radius - rc], rtol=1e-15)
    fluid = wall_stress * r / radius
    np.testing.assert_allclose([row["fluid_stress"] for row in rows], fluid, rtol=1e-13)
    pick = slice(0, None, 3)  # 14 of the 41 radii: one padded batch of 16, shared with the other tests
    rows, fluid = rows[pick], fluid[pick]
    state = roscoe.steady_shear(fluid / mu, 1.0, 1.0)
    # 1e-10: the Newton tolerance of steady_shear (its error after the last step is ~1e-16; the fluid stress
    # reaches it through two routes that differ in the last bits)
    np.testing.assert_allclose([row["von_mises"] for row in rows], np.asarray(state.von_mises), rtol=1e-10)
    np.testing.assert_allclose(
        [row["taylor_deformation"] for row in rows], np.asarray(state.taylor_deformation), rtol=1e-10
    )
    np.testing.assert_allclose(
        [row["von_mises_stress"] for row in rows], mu * np.asarray(state.von_mises), rtol=1e-10
    )
    # the cell stress grows with r, so the maximum during printing is the last radius (A − R_c)
    every = cells["roscoe"]["profile"]
    peak = cells["roscoe"]["maximum_cell_stress"]
    assert peak["radial_position"] == pytest.approx(radius - rc, abs=0, rel=1e-15)
    assert peak["von_mises_stress"] == pytest.approx(every[-1]["von_mises_stress"], abs=0, rel=1e-12)
    assert np.all(np.diff([row["von_mises_stress"] for row in every]) > 0)


@pytest.mark.slow
def test_demo_exit_state_closed_form(demo):
    exit_ = _load(demo, "cells.json")["roscoe"]["exit_elongation"]
    assert exit_["converged"] and exit_["branch"] == "compressive"
    a1, a2, a3 = exit_["stretches"]
    # axisymmetric and volume preserving (1e-12: the solver's tolerance on the stretch)
    assert a2 == pytest.approx(a3, abs=0, rel=1e-12) and a1 * a2 * a3 == pytest.approx(1.0, abs=0, rel=1e-12)
    assert a1 < 1.0  # compressed along the axis at the exit (oblate)
    # neo-Hookean spheroid: σ_vM/µ = |α1² − 1/α1| (nozzle_exit.md §4.2); 1e-12 relative
    assert exit_["von_mises_stress"] == pytest.approx(1000.0 * abs(a1**2 - 1.0 / a1), abs=0, rel=1e-12)
    estimates = _load(demo, "cells.json")["estimates"]
    assert exit_["elongational_stress"] == pytest.approx(
        estimates["exit_elongational_stress"]["value"], abs=0, rel=1e-14
    )


@pytest.mark.slow
def test_assess_with_the_example_job_reproduces_the_demo(demo, tmp_path, capsys):
    output = tmp_path / "assess"
    # the README's form: the job file as a positional argument (`jaxprint assess JOB.toml --output DIR`)
    assert main(["assess", str(JOB), "--output", str(output)]) == 0
    capsys.readouterr()
    assert {p.name for p in output.iterdir()} == REPORT_FILES
    assert _load(output, "summary.json") == _load(demo, "summary.json")
    cells, reference = _load(output, "cells.json"), _load(demo, "cells.json")
    for table in (cells, reference):  # assess cites its default cells differently
        table["inputs"].pop("mechanics_source")
    assert cells == reference
    assert _load(output, "fit.json")["params"] == _load(demo, "fit.json")["params"]


@pytest.mark.slow
def test_assess_fits_capillary_data_given_as_options(demo, tmp_path, capsys):
    """--capillary-csv with the printing needle as the data's needle: the demo's fit and flow (the demo's
    [demo.fit] table names the same needle), to 1e-10 (the fit's tolerance; here identical programs)."""
    output = tmp_path / "cli"
    argv = ["assess", "--capillary-csv", str(CAPILLARY), "--density", "1 g/mL", "--radius", "275.5um"]
    argv += [
        "--length",
        "28mm",
        "--pressure",
        "100kPa",
        "--critical-stress",
        "150Pa",
        "--output",
        str(output),
    ]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "maximum cell stress (Roscoe" in printed
    fitted, reference = _load(output, "fit.json")["params"], _load(demo, "fit.json")["params"]
    for name, value in reference.items():
        assert fitted[name] == pytest.approx(value, abs=0, rel=1e-10), name
    assert _load(output, "summary.json")["flow_rate"] == pytest.approx(
        _load(demo, "summary.json")["flow_rate"], abs=0, rel=1e-10
    )
    estimates = _load(output, "cells.json")["estimates"]
    assert "survival_sharp" in estimates and "survival_gaussian" not in estimates  # no --spread
    assert "Inputs from the command line." in (output / "report.md").read_text()


def test_assess_model_ink_with_cell_options(tmp_path, capsys):
    output = tmp_path / "model"
    argv = ["assess", "--model", "cross", "--eta0", "6.8", "--K", "0.0358", "--alpha", "0.78"]
    argv += ["--radius", "275.5um", "--length", "28mm", "--pressure", "50kPa", "--mu", "2kPa", "--w", "0.5"]
    argv += ["--cell-radius", "10um", "--title", "my run", "--output", str(output)]
    assert main(argv) == 0
    capsys.readouterr()
    assert "fit.json" not in {p.name for p in output.iterdir()}
    cells = _load(output, "cells.json")
    assert cells["inputs"]["shear_modulus"] == 2000.0 and cells["inputs"]["w"] == 0.5
    assert cells["inputs"]["cell_radius"] == pytest.approx(10e-6, abs=0, rel=1e-15)
    assert cells["inputs"]["critical_stress"] is None and "survival_sharp" not in cells["estimates"]
    peak = cells["roscoe"]["maximum_cell_stress"]
    summary = _load(output, "summary.json")
    fluid = summary["wall_shear_stress"] * (275.5e-6 - 10e-6) / 275.5e-6
    # 1e-12: σ_f = −G r/2 computed from the same G along two routes
    assert peak["fluid_stress"] == pytest.approx(fluid, abs=0, rel=1e-12)
    state = roscoe.steady_shear(np.full(2, fluid / 2000.0), 0.5, 1.0)  # 2 points: the batch of 16 above
    assert peak["von_mises_stress"] == pytest.approx(2000.0 * float(state.von_mises[0]), abs=0, rel=1e-10)
    report = (output / "report.md").read_text()
    assert report.startswith("# my run") and "Mooney–Rivlin (w = 0.5)" in report


def test_assess_job_file_with_cells_table(tmp_path, capsys):
    job = tmp_path / "job.toml"
    job.write_text(
        'title = "a job"\n[ink]\nmodel = "cross"\neta0 = 20\nK = 0.1\nalpha = 0.6\n[needle]\ngauge = 25\n'
        'length = "12 mm"\n[drive]\npressure = "300 kPa"\n[cells]\ncritical_stress = "1 kPa"\nspread = "200 Pa"\n'
        'mu = "700 Pa"\npoints = 41\n[reference]\nsource = "a guess"\nu_max = 0.05\n'
    )
    output = tmp_path / "out"
    assert main(["assess", "--config", str(job), "--output", str(output), "--spread", "300Pa"]) == 0
    capsys.readouterr()
    cells = _load(output, "cells.json")
    assert cells["inputs"]["spread"] == 300.0  # the option overrides the file
    assert cells["inputs"]["shear_modulus"] == 700.0 and len(cells["roscoe"]["profile"]) == 41
    report = (output / "report.md").read_text()
    assert report.startswith("# a job") and "Reference: a guess." in report


@pytest.mark.parametrize(
    ("extra", "fragments"),
    [
        (["--cell-radius", "200um"], ["cell_radius", "half the needle radius"]),
        (["--spread", "80Pa"], ["spread", "critical_stress"]),
        (["--w", "1.5"], ["--w", "[0, 1]"]),
        (["--mu", "-1kPa"], ["--mu", "(0, inf)"]),
        (["--fit-model", "cross"], ["--fit-model", "capillary data"]),
        (["--max-offset", "1mm"], ["max_offset", "outside the needle"]),
    ],
)
def test_assess_bad_input_exits_2(extra, fragments, tmp_path, capsys):
    argv = ["assess", "--model", "newtonian", "--eta", "1", "--radius", "275.5um", "--length", "28mm"]
    argv += ["--pressure", "10kPa", "--output", str(tmp_path / "out"), *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("jaxprint: error: ") and "Traceback" not in err
    for fragment in fragments:
        assert fragment in err, (fragment, err)
    assert not (tmp_path / "out").exists()  # nothing written


def test_assess_bad_job_files(tmp_path, capsys):
    job = tmp_path / "job.toml"
    for text, fragment in (
        ("[cell]\nmu = 1\n", "unknown table or key 'cell'"),
        ("[cells]\nstiffness = 1\n", "unknown keys ['stiffness']"),
        ("[fit]\nmodel = 'cross'\n", "needs a 'data' key"),
        ("[compare]\ntable = 'x.csv'\n", "[compare] has unknown keys"),
        ("[needle\n", "not valid TOML"),
    ):
        job.write_text(text)
        assert main(["assess", "--config", str(job), "--output", str(tmp_path / "o")]) == 2
        assert fragment in capsys.readouterr().err, text


def test_assess_refuses_a_non_empty_folder(tmp_path, capsys):
    output = tmp_path / "full"
    output.mkdir()
    (output / "keep.txt").write_text("x")
    argv = [
        "assess",
        "--model",
        "cross",
        "--eta0",
        "1",
        "--K",
        "0.1",
        "--alpha",
        "0.5",
        "--radius",
        "275.5um",
    ]
    argv += ["--length", "28mm", "--pressure", "10kPa", "--output", str(output)]
    assert main(argv) == 2
    assert "--force" in capsys.readouterr().err
    assert main([*argv, "--force"]) == 0
    capsys.readouterr()
    assert (output / "keep.txt").read_text() == "x" and (output / "report.md").is_file()


# =========================================================================================== jaxprint bench
# (``jaxprint bench`` runs scripts as subprocesses; these tests use a fake checkout with tiny scripts, never the
# real benchmarks, and ``--list`` on the real one)

GOOD_SCRIPT = '''"""A fake benchmark that records how it was called."""
import argparse, json, pathlib, sys
SECTION = "good"
parser = argparse.ArgumentParser()
parser.add_argument("--quick", action="store_true")
parser.add_argument("--output", type=pathlib.Path, default=pathlib.Path("benchmarks/results/good.json"))
parser.add_argument("--markdown", type=pathlib.Path)
args = parser.parse_args()
args.output.parent.mkdir(parents=True, exist_ok=True)
args.output.write_text(json.dumps({"quick": args.quick, "cwd": str(pathlib.Path.cwd())}))
if args.markdown:
    args.markdown.parent.mkdir(parents=True, exist_ok=True)
    args.markdown.write_text("<!-- good:start -->\\nquick=%s\\n<!-- good:end -->\\n" % args.quick)
print("good ran")
'''
BAD_SCRIPT = (
    '"""A fake benchmark that fails."""\nimport sys\nSECTION = "bad"\nprint("bad ran")\nsys.exit(3)\n'
)
SLOW_SCRIPT = '"""A fake benchmark that hangs."""\nimport time\nSECTION = "slow"\ntime.sleep(60)\n'


@pytest.fixture
def checkout(tmp_path):
    root = tmp_path / "checkout"
    (root / "benchmarks").mkdir(parents=True)
    (root / "pyproject.toml").write_text('[project]\nname = "jaxprint"\n')
    (root / "benchmarks" / "good.py").write_text(GOOD_SCRIPT)
    (root / "benchmarks" / "bad.py").write_text(BAD_SCRIPT)
    (root / "benchmarks" / "notes.py").write_text('"""Not a benchmark: no SECTION."""\n')
    (root / "benchmarks" / "_helper.py").write_text('SECTION = "helper"\n')
    return root


def test_bench_lists_the_real_benchmarks(capsys):
    assert main(["bench", "--list"]) == 0
    names = [line.split()[0] for line in capsys.readouterr().out.splitlines()]
    assert {"fit_capillary", "pipe_accuracy", "roscoe_accuracy"} <= set(names) and names == sorted(names)


def test_bench_list_and_quick_run_of_a_fake_checkout(checkout, capsys, monkeypatch):
    monkeypatch.chdir(checkout / "benchmarks")  # found from the current folder, without --root
    assert main(["bench", "--list"]) == 0
    listing = capsys.readouterr().out
    assert "good" in listing and "bad" in listing and "notes" not in listing and "helper" not in listing
    assert "records how it was called" in listing
    assert main(["bench", "--quick", "--only", "good"]) == 0
    out = capsys.readouterr().out
    assert "good: passed in" in out and "1 passed, 0 failed" in out
    quick = checkout / "benchmarks" / "results" / "quick"
    assert json.loads((quick / "good.json").read_text()) == {"quick": True, "cwd": str(checkout)}
    assert "quick=True" in (quick / "benchmarks.md").read_text()
    assert "good ran" in (quick / "good.log").read_text()
    assert not (checkout / "docs").exists()  # the documented numbers are not touched by --quick


def test_bench_full_run_reports_failures(checkout, capsys):
    assert main(["bench", "--root", str(checkout)]) == 1
    out = capsys.readouterr().out
    assert "bad: FAILED" in out and "exit status 3" in out and "1 passed, 1 failed" in out
    assert "quick=False" in (checkout / "docs" / "benchmarks.md").read_text()
    assert json.loads((checkout / "benchmarks" / "results" / "good.json").read_text())["quick"] is False
    assert "bad ran" in (checkout / "benchmarks" / "results" / "bad.log").read_text()


def test_bench_timeout(checkout, capsys):
    (checkout / "benchmarks" / "slow.py").write_text(SLOW_SCRIPT)
    assert main(["bench", "--root", str(checkout), "--only", "slow", "--timeout", "1"]) == 1
    assert "timed out after 1 s" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["--only", "nope"], "unknown benchmark nope; valid: bad, good"),
        (["--quick", "--markdown", "x.md"], "--quick run writes its report to --quick-output"),
        (["--timeout", "0"], "--timeout"),
    ],
)
def test_bench_usage_errors(checkout, capsys, argv, fragment):
    assert main(["bench", "--root", str(checkout), *argv]) == 2
    assert fragment in capsys.readouterr().err


def test_bench_outside_a_checkout(tmp_path, capsys):
    assert main(["bench", "--root", str(tmp_path), "--list"]) == 2
    assert "not a jaxprint source checkout" in capsys.readouterr().err


def test_assess_job_file_given_twice_is_refused(tmp_path, capsys):
    assert main(["assess", str(JOB), "--config", str(JOB), "--output", str(tmp_path / "o")]) == 2
    assert "give the job file once" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
