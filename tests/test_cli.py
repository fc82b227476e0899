"""The ``jaxprint`` command line, run in-process through ``main(argv)``.

The JSON checks are an independent check of the CLI's plumbing and unit conversion: the same inputs typed
in SI are passed to ``pipe.solve`` directly, and the results must agree.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from jaxprint import io, pipe, rheology
from jaxprint.cli import main
from jaxprint.cli import pipe as pipe_command

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
FIELDS = [name for name, _ in pipe_command.SOLUTION_FIELDS]
CROSS = ["--model", "cross", "--eta0", "6.8", "--K", "0.0358", "--alpha", "0.78"]
NEEDLE = ["--radius", "275.5um", "--length", "28mm"]
README_PIPE = [*CROSS, *NEEDLE, "--pressure", "100kPa"]  # the README's first example


@pytest.fixture(autouse=True, scope="module")
def _no_user_cache():
    """In-process runs leave the user's cache folder and the session's JAX configuration alone."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("JAXPRINT_CACHE_DIR", "off")
        yield


def _cross():
    return rheology.make_ink("cross", eta0=6.8, K=0.0358, alpha=0.78)


def _json(capsys, *argv):
    assert main(["pipe", *argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def _assert_matches(result, solution):
    assert set(result) == {*FIELDS, "inputs"}
    for name in FIELDS:
        # same computation on the same floats; rel 1e-14 only allows for a different op order between calls
        assert result[name] == pytest.approx(float(getattr(solution, name)), abs=0, rel=1e-14), name


def test_json_pressure_drop_matches_solve(capsys):
    result = _json(capsys, *CROSS, *NEEDLE, "--pressure", "100kPa")
    inputs = result["inputs"]
    assert inputs["radius"] == 275.5e-6 and inputs["length"] == 28e-3 and inputs["pressure_drop"] == 1e5
    assert inputs["ink"] == {"model": "cross", "parameters": {"eta0": 6.8, "K": 0.0358, "alpha": 0.78}}
    assert inputs["method"] == "exact"
    _assert_matches(result, pipe.solve(_cross(), 275.5e-6, pressure_drop=1e5, length=28e-3))


def test_json_gauge_diameter_and_flow_rate_units(capsys):
    # a Newtonian ink keeps this fast (closed-form flow-rate inversion); the Cross one is pipe.py's to test
    result = _json(
        capsys, "--model", "newtonian", "--eta", "5 mPa s", "--gauge", "21", "--flow-rate", "141 uL/h"
    )
    assert result["inputs"]["radius"] == 255e-6 and result["inputs"]["gauge"] == 21
    assert result["inputs"]["ink"]["parameters"] == {"eta": 5e-3}
    q = result["inputs"]["flow_rate"]
    assert q == pytest.approx(141e-9 / 3600, abs=0, rel=1e-15)
    _assert_matches(result, pipe.solve(rheology.Newtonian(5e-3), 255e-6, flow_rate=q))

    result = _json(capsys, *CROSS, "--diameter", "0.551 mm", "--pressure-gradient", "-3.5e6")
    assert result["inputs"]["radius"] == 275.5e-6 and result["inputs"]["pressure_gradient"] == -3.5e6
    _assert_matches(result, pipe.solve(_cross(), 275.5e-6, pressure_gradient=-3.5e6))


def test_json_piecewise_method(capsys):
    result = _json(
        capsys, *CROSS, *NEEDLE, "--pressure", "1 bar", "--method", "piecewise", "--intervals", "40"
    )
    assert result["inputs"]["method"] == "piecewise" and result["inputs"]["intervals"] == 40
    expected = pipe.solve(
        _cross(), 275.5e-6, pressure_drop=1e5, length=28e-3, method="piecewise", intervals=40
    )
    _assert_matches(result, expected)


def test_json_viscosity_csv(capsys):
    table = EXAMPLES / "alginate_viscosity.csv"
    result = _json(capsys, "--viscosity-csv", str(table), *NEEDLE, "--pressure", "100kPa")
    assert result["inputs"]["ink"]["model"] == "tabulated"
    ink = rheology.Tabulated(*io.read_viscosity_csv(table))
    _assert_matches(result, pipe.solve(ink, 275.5e-6, pressure_drop=1e5, length=28e-3))


def test_note_when_the_wall_shear_rate_leaves_the_viscosity_table(capsys, tmp_path):
    rate, eta = io.read_viscosity_csv(EXAMPLES / "alginate_viscosity.csv")
    table = tmp_path / "short.csv"  # the same 13 points, ending at 100 1/s (same shapes: no recompilation)
    io.write_profiles_csv(table, {"shear_rate": rate / 100, "viscosity": eta})
    argv = ["--viscosity-csv", str(table), *NEEDLE, "--pressure", "100kPa"]
    assert main(["pipe", *argv]) == 0
    assert "note: the wall shear rate" in capsys.readouterr().out
    assert main(["pipe", *argv, "--json"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["wall_shear_rate"] > 100  # stdout stays pure JSON
    assert "jaxprint: note: the wall shear rate" in captured.err


def test_config_file_with_overrides(capsys, tmp_path):
    job = EXAMPLES / "alginate_21G.toml"
    result = _json(capsys, "--config", str(job))
    assert result["inputs"]["pressure_drop"] == 1e5 and result["inputs"]["radius"] == 275.5e-6
    assert result["inputs"]["ink"]["parameters"]["K"] == pytest.approx(1 / 27.9, abs=0, rel=1e-15)
    # a lone parameter option changes that parameter; a drive option replaces the file's drive
    result = _json(capsys, "--config", str(job), "--K", "0.0358", "--pressure-gradient", "-3.5e6")
    assert result["inputs"]["ink"]["parameters"] == {"eta0": 6.8, "K": 0.0358, "alpha": 0.78}
    assert "pressure_drop" not in result["inputs"]
    _assert_matches(result, pipe.solve(_cross(), 275.5e-6, pressure_gradient=-3.5e6))


def test_summary_table(capsys):
    assert main(["pipe", *CROSS, *NEEDLE, "--pressure", "100kPa"]) == 0
    out = capsys.readouterr().out
    assert "Cross ink" in out and "quantity" in out
    for name, unit in pipe_command.SOLUTION_FIELDS:
        line = next(line for line in out.splitlines() if line.startswith(name + " "))
        assert line.rstrip().endswith(unit)
    assert "pressure_drop" in out


@pytest.mark.slow
def test_plot_and_csv_written_and_refused_without_force(capsys, tmp_path):
    plot, table = tmp_path / "p.png", tmp_path / "p.csv"
    argv = ["pipe", *CROSS, *NEEDLE, "--pressure", "100kPa", "--plot", str(plot), "--csv", str(table)]
    assert main(argv) == 0
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    header = table.read_text().splitlines()[0].split(",")
    assert header == ["r [m]", "velocity [m/s]", "shear_rate [1/s]", "viscosity [Pa s]", "shear_stress [Pa]"]
    data = np.loadtxt(table, delimiter=",", skiprows=1)
    assert data.shape == (pipe_command.DEFAULT_POINTS, 5)
    assert data[0, 0] == 0.0 and data[-1, 0] == 275.5e-6
    solution = pipe.solve(_cross(), 275.5e-6, pressure_drop=1e5, length=28e-3)
    # the profiles end at the solution's integral values (tolerances: quadrature of u(r) vs the fields')
    assert data[0, 1] == pytest.approx(float(solution.u_max), abs=0, rel=1e-12)
    assert data[-1, 1] == pytest.approx(0.0, abs=1e-15)
    assert data[-1, 2] == pytest.approx(float(solution.wall_shear_rate), abs=0, rel=1e-12)
    assert data[-1, 4] == pytest.approx(float(solution.wall_shear_stress), abs=0, rel=1e-15)
    capsys.readouterr()

    before = (plot.stat().st_mtime_ns, table.read_text())
    for option, path in (("--plot", plot), ("--csv", table)):
        assert main(["pipe", *CROSS, *NEEDLE, "--pressure", "100kPa", option, str(path)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("jaxprint: error:") and str(path) in err and "--force" in err
    assert (plot.stat().st_mtime_ns, table.read_text()) == before
    table.write_text("stale")
    assert main([*argv, "--force"]) == 0
    assert len(table.read_text().splitlines()) == pipe_command.DEFAULT_POINTS + 1


@pytest.fixture
def bad_csv(tmp_path):
    missing = tmp_path / "missing_column.csv"
    missing.write_text(
        "shear_rate,temperature\n1,2\n10,3\n"
    )  # (a stress column is read since fit rotational)
    text = tmp_path / "text_cell.csv"
    text.write_text("shear_rate,viscosity\n1,2\n10,lots\n")
    return {
        "missing": str(missing),
        "text": str(text),
        "nofile": str(tmp_path / "nope.csv"),
        "plot": str(tmp_path / "p.xyz"),
    }


BAD = {
    "negative radius": ([*CROSS, "--radius", "-1um", "--length", "28mm", "--pressure", "1bar"], ["--radius"]),
    "zero radius": ([*CROSS, "--radius", "0", "--length", "28mm", "--pressure", "1bar"], ["--radius"]),
    "zero diameter": ([*CROSS, "--diameter", "0um", "--flow-rate", "1e-9"], ["--diameter"]),
    "zero length": ([*CROSS, "--radius", "1um", "--length", "0mm", "--pressure", "1bar"], ["--length"]),
    "negative length": ([*CROSS, "--radius", "1um", "--length", "-2mm", "--pressure", "1bar"], ["--length"]),
    "NaN radius": ([*CROSS, "--radius", "nan", "--flow-rate", "1e-9"], ["--radius", "finite"]),
    "NaN parameter": (
        [
            "--model",
            "cross",
            "--eta0",
            "6.8",
            "--K",
            "0.0358",
            "--alpha",
            "NaN",
            *NEEDLE,
            "--pressure",
            "1bar",
        ],
        ["--alpha", "finite"],
    ),
    "unknown model": (["--model", "bingham", "--eta", "1", *NEEDLE, "--pressure", "1bar"], ["bingham"]),
    "unknown parameter": (
        [*CROSS, "--n", "0.5", *NEEDLE, "--pressure", "1bar"],
        ["unknown parameter", "'n'"],
    ),
    "missing parameter": (
        ["--model", "cross", "--eta0", "1", "--K", "1", *NEEDLE, "--pressure", "1bar"],
        ["missing parameter", "alpha"],
    ),
    "out-of-range parameter": (
        ["--model", "cross", "--eta0", "1", "--K", "1", "--alpha", "1.5", *NEEDLE, "--pressure", "1bar"],
        ["'alpha'", "1.5", "[0, 1]"],
    ),
    "non-monotone CY": (
        [
            "--model",
            "carreau-yasuda",
            "--eta0",
            "1",
            "--eta-inf",
            "0",
            "--K",
            "1",
            "--a1",
            "2",
            "--a2",
            "1.5",
            *NEEDLE,
            "--pressure",
            "1bar",
        ],
        ["'a2'", "1.5", "non-monotone"],
    ),
    "zero flow rate": ([*CROSS, "--radius", "1um", "--flow-rate", "0"], ["--flow-rate", "(0, inf)"]),
    "negative flow rate": ([*CROSS, "--radius", "1um", "--flow-rate", "-1 uL/h"], ["--flow-rate"]),
    "positive gradient": (
        [*CROSS, "--radius", "1um", "--pressure-gradient", "3.5e6"],
        ["--pressure-gradient"],
    ),
    "pressure without length": (
        [*CROSS, "--radius", "1um", "--pressure", "1bar"],
        ["--pressure", "--length"],
    ),
    "no drive": ([*CROSS, *NEEDLE], ["drive"]),
    "no needle": ([*CROSS, "--flow-rate", "1e-9"], ["--radius", "--gauge"]),
    "no ink": ([*NEEDLE, "--pressure", "1bar"], ["--model", "--viscosity-csv"]),
    "radius in kPa": ([*CROSS, "--radius", "5kPa", "--flow-rate", "1e-9"], ["--radius", "'5kPa'", "in m"]),
    "flow rate in Pa": ([*CROSS, *NEEDLE, "--flow-rate", "1 Pa"], ["--flow-rate", "m^3/s"]),
    "unparsable unit": ([*CROSS, "--radius", "3 blorps", "--flow-rate", "1e-9"], ["--radius", "blorps"]),
    "unknown gauge": ([*CROSS, "--gauge", "99", "--flow-rate", "1e-9"], ["--gauge", "99", "14..34"]),
    "saturating ink": (
        ["--model", "cross", "--eta0", "1", "--K", "1", "--alpha", "1", *NEEDLE, "--pressure", "1bar"],
        ["stress limit"],
    ),
    "csv missing column": (
        ["--viscosity-csv", "{missing}", *NEEDLE, "--pressure", "1bar"],
        ["missing_column.csv", "line 1", "no viscosity column"],
    ),
    "csv text cell": (
        ["--viscosity-csv", "{text}", *NEEDLE, "--pressure", "1bar"],
        ["text_cell.csv", "line 3", "'viscosity'", "'lots'"],
    ),
    "csv not found": (["--viscosity-csv", "{nofile}", *NEEDLE, "--pressure", "1bar"], ["nope.csv"]),
    "plot format": ([*CROSS, *NEEDLE, "--pressure", "1bar", "--plot", "{plot}"], ["--plot", "p.xyz", ".png"]),
    "csv and model": (["--viscosity-csv", "{text}", *CROSS, *NEEDLE, "--pressure", "1bar"], ["not both"]),
}


@pytest.mark.parametrize("case", BAD)
def test_bad_input_exits_2_with_message(case, capsys, bad_csv):
    argv, fragments = BAD[case]
    assert main(["pipe", *(a.format(**bad_csv) for a in argv)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith("jaxprint: error: ")
    assert "Traceback" not in captured.err
    for fragment in fragments:
        assert fragment in captured.err, (fragment, captured.err)


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["pipe", "--bogus", "1"], "unrecognized arguments"),
        (["pipe", "--method", "magic"], "invalid choice"),
        (["pipe", "--radius", "1um", "--gauge", "21"], "not allowed with argument"),
        (["pipe", "--intervals", "many"], "invalid int value"),
        ([], "required"),
    ],
)
def test_usage_errors_exit_2(argv, fragment, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("usage: jaxprint") and "jaxprint: error: " in err and fragment in err


def test_bad_config_file(capsys, tmp_path):
    job = tmp_path / "job.toml"
    job.write_text('[needle]\nradius = "1um"\nwidth = 3\n')
    assert main(["pipe", "--config", str(job)]) == 2
    assert "unknown key 'width'" in capsys.readouterr().err
    job.write_text("[needle\n")
    assert main(["pipe", "--config", str(job)]) == 2
    assert "not valid TOML" in capsys.readouterr().err


def test_help_and_version(capsys):
    assert main(["--help"]) == 0
    assert "pipe" in capsys.readouterr().out
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.startswith("jaxprint ")


@pytest.mark.slow
def test_demo_writes_its_files_and_refuses_to_overwrite(capsys, tmp_path):
    output = tmp_path / "demo"
    assert main(["demo", "--output", str(output)]) == 0
    names = {
        "summary.json",
        "profiles.csv",
        "profiles.png",
        "report.md",
        "fit.json",
        "fit.png",
        "cells.json",
        "cells.png",
    }
    assert {p.name for p in output.iterdir()} == names
    summary = json.loads((output / "summary.json").read_text())
    assert set(summary) == {*FIELDS, "inputs"}
    # The demo's needle flow uses the ink fitted to the synthetic capillary data (3 % noise), whose parameters
    # are uncertain by a few per cent: pub1 Fig. 7 (u_max = 0.1419 m/s, wall shear rate 2434 1/s) within 3 %.
    assert summary["u_max"] == pytest.approx(0.1419, abs=0, rel=3e-2)
    assert summary["wall_shear_rate"] == pytest.approx(2434, abs=0, rel=3e-2)
    report = (output / "report.md").read_text()
    assert "## Needle flow" in report and "## Measured viscosity table" in report and "## Cells" in report
    capsys.readouterr()

    assert main(["demo", "--output", str(output)]) == 2
    assert "--force" in capsys.readouterr().err
    (output / "report.md").unlink()
    assert main(["demo", "--output", str(output), "--force"]) == 0
    assert (output / "report.md").is_file()


def test_example_job_reproduces_pub1_fig7(capsys):
    """The bundled job file with the published capillary-fit parameters: pub1 Fig. 7 (piecewise, N = 150):
    u_max = 0.1419 m/s, u_avg = 0.0975 m/s, wall shear rate 2434 1/s, to the 3–4 digits printed there."""
    assert main(["pipe", "--config", str(EXAMPLES / "alginate_21G.toml"), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["u_max"] == pytest.approx(0.1419, abs=0, rel=1e-3)
    assert summary["u_avg"] == pytest.approx(0.0975, abs=0, rel=1e-3)
    assert summary["wall_shear_rate"] == pytest.approx(2434, abs=0, rel=1e-3)


def test_console_script_help():
    script = Path(sys.executable).with_name("jaxprint")
    result = subprocess.run([str(script), "--help"], capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode == 0, result.stderr
    assert "usage: jaxprint" in result.stdout and "demo" in result.stdout


# =========================================================================================== start-up


HEAVY = ("jax", "jaxlib", "equinox", "numpy", "scipy", "matplotlib", "pint", "h5py", "gmsh", "meshio")


def _python(code: str, **environment) -> subprocess.CompletedProcess:
    env = {**os.environ, **environment}
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=False, env=env
    )


def test_building_the_parser_imports_nothing_heavy():
    """`jaxprint --help` and every `COMMAND --help` must answer at once: building the parser and formatting
    every command's and sub-command's help text is standard library only (argparse iterates each option's
    choices for its help, which once made `fit rotational --help` import JAX)."""
    code = (
        "import argparse, sys\n"
        "from jaxprint.cli.main import build_parser\n"
        "def walk(p):\n"
        "    p.format_help()\n"
        "    for a in p._actions:\n"
        "        if isinstance(a, argparse._SubParsersAction):\n"
        "            for sub in a.choices.values():\n"
        "                walk(sub)\n"
        "walk(build_parser())\n"
        f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))\n"
    )
    result = _python(code)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"


@pytest.mark.slow
def test_import_jaxprint_is_lazy_and_complete():
    code = (
        "import sys\n"
        "import jaxprint\n"
        "assert 'jax' not in sys.modules, 'import jaxprint loaded jax'\n"
        "from jaxprint import lbm, Cross, solve, PipeSolution\n"
        "import jaxprint.pipe\n"
        "assert solve is jaxprint.pipe.solve and PipeSolution is jaxprint.pipe.PipeSolution\n"
        "assert Cross is jaxprint.rheology.Cross and jaxprint.lbm is lbm\n"
        "assert all(hasattr(jaxprint, name) for name in jaxprint.__all__)\n"
        "assert set(jaxprint.__all__) <= set(dir(jaxprint)) and jaxprint.__version__\n"
        "assert jaxprint.fit.capillary and jaxprint.io.read_viscosity_csv\n"
        "try:\n"
        "    jaxprint.no_such_thing\n"
        "except AttributeError:\n"
        "    print('ok')\n"
    )
    result = _python(code)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"


COMMANDS = (
    ["pipe"],
    ["demo"],
    ["fit"],
    ["fit", "capillary"],
    ["fit", "afm"],
    ["roscoe"],
    ["afm"],
    ["afm", "simulate"],
    ["afm", "master-curves"],
    ["assess"],
    ["bench"],
    ["simulate"],
)


@pytest.mark.parametrize("command", COMMANDS, ids=" ".join)
def test_every_help_renders_without_format_escapes(command, capsys):
    assert main([*command, "--help"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("usage: jaxprint " + " ".join(command))
    assert "%%" not in text and "%(" not in text


def test_demo_help_shows_a_plain_percent(capsys):
    assert main(["demo", "--help"]) == 0
    assert "2.5 % alginate" in " ".join(capsys.readouterr().out.split())


def test_cache_dir_environment():
    from jaxprint.cli.main import cache_dir

    home = Path.home()
    assert cache_dir({}) == home / ".cache" / "jaxprint"
    assert cache_dir({"XDG_CACHE_HOME": "/x/cache"}) == Path("/x/cache/jaxprint")
    assert cache_dir({"JAXPRINT_CACHE_DIR": "/y", "XDG_CACHE_HOME": "/x"}) == Path("/y")
    assert cache_dir({"JAXPRINT_CACHE_DIR": "~/c"}) == home / "c"
    for off in ("", " ", "off", "OFF", "0", "none"):
        assert cache_dir({"JAXPRINT_CACHE_DIR": off}) is None


@pytest.mark.slow
def test_persistent_cache_second_run_reads_it_and_the_notice_is_on_stderr_only(tmp_path):
    """First use: the notice on stderr, programs written to the cache; second use: no notice, same JSON."""
    script = Path(sys.executable).with_name("jaxprint")
    command = [str(script), "pipe", *README_PIPE, "--json"]
    env = {**os.environ, "JAXPRINT_CACHE_DIR": str(tmp_path / "cache")}
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    runs = [subprocess.run(command, capture_output=True, text=True, timeout=300, env=env) for _ in range(2)]
    for run in runs:
        assert run.returncode == 0, run.stderr
    from jaxprint.cli.main import NOTICE

    assert NOTICE in runs[0].stderr
    assert NOTICE not in runs[1].stderr
    assert json.loads(runs[0].stdout) == json.loads(runs[1].stdout)
    assert any((tmp_path / "cache" / "jax").iterdir())  # compiled programs
    assert any((tmp_path / "cache" / "pint").iterdir())  # pint's parsed definitions


# =========================================================================================== defects


def test_two_outputs_on_one_path_are_refused_before_anything_is_written(tmp_path, capsys):
    same = tmp_path / "same.png"
    assert main(["pipe", *README_PIPE, "--csv", str(same), "--plot", str(same)]) == 2
    err = capsys.readouterr().err
    assert "--csv and --plot both name" in err and str(same) in err
    assert not same.exists()
    table = tmp_path / "eta.csv"
    table.write_text("shear_rate [1/s], viscosity [Pa s]\n1, 2\n10, 1\n100, 0.5\n")
    argv = ["pipe", "--viscosity-csv", str(table), *NEEDLE, "--pressure", "1kPa", "--csv", str(table)]
    assert main([*argv, "--force"]) == 2
    assert "refusing to overwrite an input file" in capsys.readouterr().err
    assert table.read_text().startswith("shear_rate")


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["--radius", "2km", "--length", "28mm", "--pressure", "100kPa"], "needle radius 2000 m (--radius)"),
        (["--radius", "275.5um", "--length", "28 km", "--pressure", "100kPa"], "needle length 28000 m"),
        (["--radius", "275.5um", "--length", "28mm", "--pressure", "100MPa"], "mean velocity u_avg"),
    ],
)
def test_implausible_magnitudes_get_a_note_not_an_error(argv, fragment, capsys):
    assert main(["pipe", *CROSS, *argv, "--json"]) == 0
    captured = capsys.readouterr()
    json.loads(captured.out)  # stdout stays valid JSON
    assert fragment in captured.err and "jaxprint: note:" in captured.err


def test_a_plausible_job_gets_no_note(capsys):
    assert main(["pipe", *README_PIPE]) == 0
    assert "note:" not in capsys.readouterr().out


def test_turbulent_flow_gets_a_reynolds_note(capsys):
    assert main(["pipe", "--model", "newtonian", "--eta", "1mPa*s", "--radius", "1mm", "--length", "10mm",
                 "--pressure", "1bar"]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert "Reynolds number" in out and "turbulent" in out


def test_error_messages_show_numbers_not_numpy_reprs():
    from jaxprint.cli.common import message

    text = message(ValueError("f: parameter 'x' = np.float64(8e-05) is outside (0, np.float64(7.6e-05))"))
    assert text == "f: parameter 'x' = 8e-05 is outside (0, 7.6e-05)"
