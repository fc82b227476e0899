"""jaxprint.assess: the assessment pipeline as a library function (oracles: closed forms for a Newtonian ink,
and the direct printing/roscoe calls it composes)."""

import numpy as np
import pytest

from jaxprint import pipe, printing, rheology, roscoe
from jaxprint.assess import ESTIMATES, Cells, assess

RADIUS, LENGTH, ETA, DROP = 250e-6, 0.02, 2.0, 1e5


@pytest.fixture(scope="module")
def newtonian():
    solution = pipe.solve(rheology.Newtonian(eta=ETA), RADIUS, pressure_drop=DROP, length=LENGTH)
    cells = Cells(critical_stress=200.0, spread=20.0, shear_modulus=800.0, cell_radius=10e-6, points=5)
    return solution, cells, assess(solution, cells, length=LENGTH)


@pytest.mark.slow
def test_estimates_closed_forms(newtonian):
    solution, cells, result = newtonian
    # every estimate that applies to an ink without a yield stress, in the order of ESTIMATES
    assert [row[0] for row in result.estimates] == [key for key in ESTIMATES if key != "plug_flux_fraction"]
    u_avg = DROP * RADIUS**2 / (8 * ETA * LENGTH)  # Hagen–Poiseuille
    # 1e-10: the exact method integrates the Newtonian flow curve to round-off
    assert result.estimate("mean_residence_time") == pytest.approx(LENGTH / u_avg, abs=0, rel=1e-10)
    assert result.estimate("minimum_residence_time") == pytest.approx(LENGTH / (2 * u_avg), abs=0, rel=1e-10)
    wall_stress = DROP * RADIUS / (2 * LENGTH)  # σ(r) = σ_w r/A: cells die beyond r_c = A σ_c/σ_w
    assert result.estimate("critical_radius") == pytest.approx(RADIUS * 200.0 / wall_stress, abs=0, rel=1e-10)


@pytest.mark.slow
def test_roscoe_states_are_the_direct_calls(newtonian):
    solution, cells, result = newtonian
    r = np.linspace(cells.cell_radius, RADIUS - cells.cell_radius, cells.points)
    direct = roscoe.nozzle_shear_profile(
        solution,
        r,
        cells.shear_modulus,
        cells.w,
        cells.viscosity_ratio,
        cell_radius=cells.cell_radius,
        throw=False,
    )
    np.testing.assert_allclose(
        result.profile.state.taylor_deformation, direct.state.taylor_deformation, rtol=1e-12
    )
    exit_ = roscoe.exit_elongation(solution, cells.shear_modulus, cells.w, branch=cells.branch, throw=False)
    np.testing.assert_allclose(result.exit.von_mises_stress, exit_.von_mises_stress, rtol=1e-12)
    assert result.estimate("survival_gaussian") == pytest.approx(
        float(printing.survival_gaussian(solution, 200.0, 20.0)), abs=0, rel=1e-12
    )


@pytest.mark.slow
def test_without_length_and_threshold():
    solution = pipe.solve(rheology.Newtonian(eta=ETA), RADIUS, pressure_gradient=-DROP / LENGTH)
    result = assess(solution, Cells(points=3))
    assert [row[0] for row in result.estimates] == ["exit_elongation_rate", "exit_elongational_stress"]
    with pytest.raises(KeyError, match="survival_sharp"):
        result.estimate("survival_sharp")


@pytest.mark.parametrize(
    ("cells", "match"),
    [
        (Cells(cell_radius=200e-6), "below half the needle radius"),
        (Cells(w=1.5), r"cells.w: 1.5 is outside the valid range \[0, 1\]"),
        (Cells(shear_modulus=-1.0), "cells.shear_modulus"),
        (Cells(spread=3.0), "spread needs"),
        (Cells(branch="sideways"), "branch"),
        (Cells(max_offset=1.0), "outside the needle"),
    ],
)
def test_bad_cells_are_refused(cells, match):
    solution = pipe.solve(rheology.Newtonian(eta=ETA), RADIUS, pressure_drop=DROP, length=LENGTH)
    with pytest.raises(ValueError, match=match):  # refused before anything is compiled
        assess(solution, cells)
