"""Every notebook in notebooks/ runs in its fast mode (JAXPRINT_FAST=1).

The notebooks are plain Python in the "percent" format (``# %%`` cells, docs/notebooks.md). Each runs with
``runpy`` in this process (in a temporary folder, figures to JAXPRINT_NOTEBOOK_OUTPUT, Agg backend), so the
programs compiled by the other tests are reused; a notebook added to the folder is picked up automatically.
The notebooks assert their own sanity checks (e.g. the fit recovers the generating parameters, the Roscoe
numbers match the spec table), so a notebook that runs but computes nonsense fails here too.
"""

import runpy
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.py"))


def test_there_are_notebooks():
    names = {p.stem for p in NOTEBOOKS}
    assert {"capillary_rheometry", "roscoe_nozzle", "design_study"} <= names


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs_in_fast_mode(path, tmp_path, monkeypatch):
    text = path.read_text(encoding="utf-8")
    assert text.startswith("# %% [markdown]"), "a notebook starts with a markdown cell describing it"
    assert "JAXPRINT_FAST" in text, "a notebook must read the fast flag"
    output = tmp_path / "figures"
    monkeypatch.setenv("JAXPRINT_FAST", "1")
    monkeypatch.setenv("JAXPRINT_NOTEBOOK_OUTPUT", str(output))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.chdir(tmp_path)
    import matplotlib

    matplotlib.use("Agg")
    runpy.run_path(str(path), run_name="__main__")
    figures = list(output.glob("*.png"))
    assert figures, "a notebook should save at least one figure"
    for figure in figures:
        assert figure.read_bytes()[:4] == b"\x89PNG"
    import matplotlib.pyplot as plt

    assert not plt.get_fignums(), "a notebook should close its figures"
