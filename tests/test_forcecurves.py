"""jaxprint.forcecurves: reading real AFM files (afmformats + our CSV) and the preprocessing pipeline.

Oracles: synthetic Hertz curves with a known contact point, offset, tilt and Gaussian noise (tolerances derived
from the noise level in each test), nanite 4.2.3's tip positions of the same files
(tests/data/afm/nanite_reference.json, made as described in tests/data/afm/README.md), and what afmformats'
own tests state about its files (curve counts, grid positions). numpy/scipy only: no JAX compilation.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from jaxprint import forcecurves as fc

DATA = Path(__file__).parent / "data" / "afm"
REFERENCE = json.loads((DATA / "nanite_reference.json").read_text())
SPOT3 = DATA / "fmt-jpk-fd_spot3-0192.jpk-force"
FORCE_SAVE = DATA / "force-save-example.jpk-force"
MAP2X2 = DATA / "fmt-jpk-fd_map2x2_extracted.jpk-force-map"
QI_DATA = DATA / "fmt-jpk-fd_2020.02.07-16.29.05.036.jpk-qi-data"
QI_SERIES = DATA / "fmt-jpk-fd_qi-data-2021.04.13.jpk-qi-series"
WORKSHOP = DATA / "fmt-afm-workshop-fd_single_2021-10-22_14.16.csv"
WORKSHOP_MAP = DATA / "fmt-afm-workshop-fd_mapping_16_2018-08-01_13.07.zip"
IGOR = DATA / "fmt-igor-fd_U3_3_p10004.ibw"
NTMDT = DATA / "fmt-ntmdt-txt-fd_2015_01_17_gel4-0,1_mQ_adh_6B_Curve_DFL_Height_51.txt"

# (file, read options, curves, points (per curve), spring constant [N/m]); the spring constants are the files'
# own, or for files without one the values afmformats' and nanite's tests use (k = 20 N/m, sens 0.01 um/V;
# NT-MDT: k = 0.055 N/m, sensitivity 61 m/A)
REAL_FILES = [
    (SPOT3, {}, 1, 4000, 0.043493666407368466),
    (FORCE_SAVE, {}, 1, 8400, 0.02230065831827453),
    (MAP2X2, {}, 4, (24060, 24060, 3226, 8210), 0.015481694150356324),
    (QI_DATA, {}, 4, (600, 600, 597, 600), 0.03011408349962541),
    (QI_SERIES, {}, 1, 2000, 35.028),
    (WORKSHOP, {"spring_constant": 20.0}, 1, 2434, 20.0),
    (WORKSHOP_MAP, {"spring_constant": 20.0, "sensitivity": 0.01e-6}, 16, 782, 20.0),
    (IGOR, {}, 1, 10097, 0.31451),
    (NTMDT, {"spring_constant": 0.055, "sensitivity": 61.0}, 1, 1644, 0.055),
]


@pytest.fixture(scope="module")
def real_curves():
    return {path.name: fc.read(path, **options) for path, options, *_ in REAL_FILES}


# =========================================================================================== synthetic


CONTACT = 0.3e-6  # [m]
NOISE = 20e-12  # [N], a typical thermal force noise of a soft cantilever
OFFSET = 0.5e-9  # [N]
# Hertz paraboloid F = 4/3 E/(1-nu^2) sqrt(R) delta^1.5 with E = 1 kPa, nu = 0.5, R = 10 um
AMPLITUDE = 4.0 / 3.0 * 1e3 / (1 - 0.25) * math.sqrt(10e-6)  # [N/m^1.5]


def synthetic(seed=0, *, n=2000, tilt=0.0, exponent=1.5, amplitude=AMPLITUDE, noise=NOISE, retract=False):
    """Approach from z = 2 um down to -1 um (1.5 nm a point), contact at 0.3 um, F = offset + tilt z + A δ^p."""
    rng = np.random.default_rng(seed)
    z = np.linspace(2e-6, -1e-6, n)
    force = OFFSET + tilt * z + amplitude * np.maximum(CONTACT - z, 0.0) ** exponent + rng.normal(0, noise, n)
    segment = np.zeros(n, np.int8)
    if retract:
        z = np.concatenate([z, z[::-1]])
        force = np.concatenate([force, force[::-1] - 0.2e-9])
        segment = np.concatenate([segment, np.ones(n, np.int8)])
    return fc.ForceCurve(z, force, segment, None, {"path": "synthetic"})


def depth_at(force):
    """Indentation [m] at which the Hertz force equals ``force`` [N]."""
    return (force / AMPLITUDE) ** (2.0 / 3.0)


def parameter_sigma(z, contact, amplitude, exponent, noise, tilt):
    """Least-squares standard deviation of the contact point of F = b (+ m z) + A max(c - z, 0)^p with
    Gaussian noise: sqrt of the (c, c) entry of noise² (JᵀJ)⁻¹ (the Cramér–Rao bound; the fit is exact LS)."""
    delta = np.maximum(contact - z, 0.0)
    columns = [np.ones_like(z), delta**exponent, amplitude * exponent * delta ** (exponent - 1)]
    if tilt:
        columns.insert(1, z)
    jac = np.column_stack(columns)
    return float(noise * math.sqrt(np.linalg.inv(jac.T @ jac)[-1, -1]))


def test_default_pipeline_on_a_hertz_curve():
    curve = synthetic(1, retract=True)
    pre = fc.preprocess(curve)
    assert [name for name, *_ in pre.steps] == ["approach_only", "baseline", "contact_point"]
    assert pre.curve.size == 2000 and np.all(pre.curve.segment == fc.APPROACH)
    # baseline: bisquare location of the 400 points in the top 0.6 um; standard error ~1.05 σ/√n ≈ 1 pN, 5x that
    window = pre.steps[1][2]
    assert 399 <= window["n_points"] <= 401
    assert abs(pre.baseline - OFFSET) < 5 * 1.05 * NOISE / math.sqrt(window["n_points"])
    assert abs(window["noise"] - NOISE) < 0.15 * NOISE  # MAD of 400 normal values: ~4 % standard error
    assert pre.tilt == 0.0
    # "deviation" (threshold 5σ, for good): the chosen point has signal + noise > 5σ, the last point before it
    # signal + noise <= 5σ; with |noise| < 4.5σ over 2000 points (p ≈ 1e-2) the signal there lies in
    # (0.5σ, 9.5σ), i.e. the estimate lies between those Hertz depths inside contact (≈ 33-108 nm)
    depth = CONTACT - pre.contact_point
    assert depth_at(0.5 * NOISE) < depth < depth_at(9.5 * NOISE)
    # the force was baseline-corrected, the original curve is untouched (pure)
    assert abs(np.median(pre.curve.force[:400])) < 5 * NOISE / math.sqrt(400)
    assert curve.force[0] == synthetic(1, retract=True).force[0]


def test_tilt_correction_and_deviation():
    tilt = 3e-4  # [N/m]: 0.9 nN over the 3 um ramp, 45 σ
    curve = synthetic(2, tilt=tilt)
    pre = fc.preprocess(curve, [fc.approach_only(), fc.baseline(tilt=True), fc.contact_point("deviation")])
    results = pre.steps[1][2]
    z = curve.tip_position[curve.tip_position >= results["window"][0]]
    # slope standard error σ/sqrt(Σ(z - z̄)²) ≈ 0.2 nN/m for 400 points over 0.6 um; 5x that (and 1.05 for
    # the bisquare's efficiency)
    slope_sigma = NOISE / math.sqrt(np.sum((z - z.mean()) ** 2))
    assert abs(pre.tilt - tilt) < 5 * 1.05 * slope_sigma
    # removed force at z: baseline + tilt·z reproduces the offset line
    assert (
        abs(pre.baseline + pre.tilt * 1e-6 - (OFFSET + tilt * 1e-6))
        < 5 * NOISE / math.sqrt(z.size) + 1e-6 * 5 * slope_sigma
    )
    depth = CONTACT - pre.contact_point
    assert depth_at(0.5 * NOISE) < depth < depth_at(9.5 * NOISE)
    # without the tilt correction the drift inflates σ (0.07 nN instead of 0.02) and the estimate sinks deep
    # into contact, out of the band above
    flat = fc.preprocess(curve, [fc.approach_only(), fc.baseline(), fc.contact_point("deviation")])
    assert flat.steps[-1][2]["noise"] > 2 * NOISE
    assert CONTACT - flat.contact_point > depth_at(9.5 * NOISE)


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_variance_ratio(seed):
    curve = synthetic(seed)
    pre = fc.preprocess(curve, [fc.approach_only(), fc.baseline(), fc.contact_point("variance_ratio")])
    results = pre.steps[-1][2]
    # windows of N = n/30 = 66 points (100 nm): the ratio peaks where the after-window holds contact and the
    # before-window does not, i.e. within one window length of the contact point
    window_length = results["window"] * 1.5e-9
    assert results["window"] == 2000 // 30
    assert abs(pre.contact_point - CONTACT) < window_length
    # noise alone gives a ratio of two 66-point variances, F(65, 65): 2.6 at its 99.99th percentile
    assert results["max_ratio"] > 4


@pytest.mark.parametrize(("tilt", "exponent"), [(0.0, 1.5), (3e-4, 1.5), (0.0, 2.0)])
def test_baseline_fit(tilt, exponent):
    amplitude = AMPLITUDE if exponent == 1.5 else 5e-3 / 1e-6  # cone-like: 5 nN at 1 um
    curve = synthetic(6, tilt=tilt, exponent=exponent, amplitude=amplitude)
    pre = fc.preprocess(
        curve, [fc.approach_only(), fc.contact_point("baseline_fit", tilt=tilt != 0.0, exponent=exponent)]
    )
    # the model is the data's: the estimate is the least-squares contact point, Gaussian with the
    # Cramér–Rao standard deviation (≈ 0.3-0.5 nm here); 5 of them plus the search's 1e-6 of the 3 um span
    sigma = parameter_sigma(curve.tip_position, CONTACT, amplitude, exponent, NOISE, tilt != 0.0)
    assert sigma < 2e-9
    assert abs(pre.contact_point - CONTACT) < 5 * sigma + 3e-12
    results = pre.steps[-1][2]
    assert results["amplitude"] == pytest.approx(amplitude, abs=0, rel=0.05)
    assert results["rms"] == pytest.approx(NOISE, abs=0, rel=0.1)
    assert abs(curve.tip_position[results["index"]] - pre.contact_point) <= 0.75e-9  # nearest point: dz/2


def test_smooth_fit_range_and_record():
    curve = synthetic(7, retract=True)
    smoothed = fc.preprocess(curve, [fc.smooth(21), fc.approach_only(), fc.baseline()])
    raw = fc.preprocess(curve, [fc.approach_only(), fc.baseline()])
    # Savitzky–Golay (order 2, 21 points) passes ~0.4 of white noise's standard deviation; the baseline
    # part's residual must drop by at least a factor 2
    assert np.std(smoothed.curve.force[:400]) < 0.5 * np.std(raw.curve.force[:400])
    spiky = curve._replace(force=curve.force.copy())
    spiky.force[100] += 100 * NOISE
    median = fc.preprocess(spiky, [fc.smooth(5, method="median")])
    assert abs(median.curve.force[100] - curve.force[100]) < 5 * NOISE
    assert median.steps[0][1] == {"window": 5, "method": "median", "polyorder": None}
    # segments are smoothed separately: the jump at the turning point (0.2 nN) is kept
    assert smoothed.steps[0][2]["runs"] == 2

    pre = fc.preprocess(curve, [*fc.DEFAULT_STEPS, fc.fit_range(max_indentation=0.5e-6)])
    kept = pre.indentation()
    assert kept.max() <= 0.5e-6 and kept.max() > 0.5e-6 - 2e-9
    assert np.all(kept[: int(np.sum(kept < 0))] < 0)  # the non-contact part stays
    by_force = fc.preprocess(curve, [*fc.DEFAULT_STEPS, fc.fit_range(max_force=2e-9)])
    assert by_force.curve.force.max() <= 2e-9
    name, parameters, results = by_force.steps[-1]
    assert name == "fit_range" and parameters == {"max_indentation": None, "max_force": 2e-9}
    assert results["n_points"] + results["n_removed"] == 2000
    # a Preprocessed may be continued; steps accumulate in order
    more = fc.preprocess(pre, [fc.smooth(5)])
    assert [s[0] for s in more.steps] == ["approach_only", "baseline", "contact_point", "fit_range", "smooth"]
    assert more.contact_point == pre.contact_point


def test_validation_errors():
    curve = synthetic(8)
    with pytest.raises(ValueError, match="method 'nope' is not one of"):
        fc.contact_point("nope")
    with pytest.raises(ValueError, match=r"'fraction' = 1.5 is outside the valid range \(0, 1\)"):
        fc.baseline(fraction=1.5)
    with pytest.raises(ValueError, match="do not apply to method 'deviation'"):
        fc.contact_point("deviation", window=10)
    with pytest.raises(ValueError, match="must be odd"):
        fc.smooth(10)
    with pytest.raises(ValueError, match="polyorder"):
        fc.smooth(5, polyorder=5)
    with pytest.raises(ValueError, match="give max_indentation"):
        fc.fit_range()
    with pytest.raises(ValueError, match="'max_force' = -1.0 is outside"):
        fc.fit_range(max_force=-1.0)
    with pytest.raises(ValueError, match="run contact_point"):
        fc.preprocess(curve, [fc.fit_range(max_indentation=1e-6)])
    with pytest.raises(ValueError, match="expected a ForceCurve"):
        fc.preprocess(np.zeros(3))
    with pytest.raises(ValueError, match="must be a list of steps"):
        fc.preprocess(curve, fc.baseline())
    flat = curve._replace(force=np.random.default_rng(0).normal(0, NOISE, curve.size))
    with pytest.raises(ValueError, match="no contact found"):
        fc.preprocess(flat, [fc.contact_point("deviation", threshold=8.0)])
    with pytest.raises(ValueError, match="no approach points"):
        fc.preprocess(curve._replace(segment=np.ones(curve.size, np.int8)), [fc.approach_only()])
    with pytest.raises(ValueError, match="finite"):
        bad = curve.force.copy()
        bad[3] = np.nan
        fc.preprocess(curve._replace(force=bad))


# =========================================================================================== real files


@pytest.mark.parametrize(
    ("path", "options", "count", "length", "spring_constant"), REAL_FILES, ids=lambda v: None
)
def test_real_files_read(real_curves, path, options, count, length, spring_constant):
    curves = real_curves[path.name]
    assert len(curves) == count
    lengths = length if isinstance(length, tuple) else (length,) * count
    for index, curve in enumerate(curves):
        length = lengths[index]
        assert curve.size == length
        assert curve.tip_position.dtype == np.float64 and curve.force.dtype == np.float64
        assert curve.segment.dtype == np.int8 and set(np.unique(curve.segment)) <= {0, 1}
        assert np.all(np.isfinite(curve.tip_position)) and np.all(np.isfinite(curve.force))
        assert curve.time is None or (curve.time.shape == (length,) and np.all(np.isfinite(curve.time)))
        meta = curve.metadata
        assert meta["spring_constant"] == pytest.approx(spring_constant, abs=0, rel=1e-12)
        assert (
            meta["index"] == index and meta["path"] == str(path) and meta["imaging_mode"] == "force-distance"
        )
        for key in (
            "format",
            "enum",
            "sensitivity",
            "position_x",
            "position_y",
            "grid_index_x",
            "grid_index_y",
        ):
            assert key in meta
        assert isinstance(meta["afmformats"], dict)
        json.dumps({k: v for k, v in meta.items()})  # JSON-friendly
        # sign convention: on the approach the tip moves down and the force rises above the baseline
        approach = curve.approach()
        assert approach.size > 100 and curve.retract().size > 100
        assert approach.tip_position[0] > approach.tip_position[-1]
        # level and noise (from successive differences, robust to drift) of the upper half of the approach;
        # the deepest 1 % of the points are above it by more than 4σ on average (the QI curves barely touch:
        # 6-11σ; the others hundreds of σ)
        top = approach.tip_position >= np.median(approach.tip_position)
        level = np.median(approach.force[top])
        noise = 1.4826 * np.median(np.abs(np.diff(approach.force[top]))) / math.sqrt(2)
        deepest = approach.force[np.argsort(approach.tip_position)[: max(3, approach.size // 100)]]
        assert np.mean(deepest) - level > 4 * noise
        # and the force falls back as the tip rises on the retract
        retract = curve.retract()
        assert retract.force[np.argmin(retract.tip_position)] > retract.force[np.argmax(retract.tip_position)]


def test_maps_have_grid_positions(real_curves):
    # afmformats' own tests: the 2x2 extract of a JPK map and the AFM Workshop 4x4 map
    jpk = real_curves[MAP2X2.name]
    assert [(c.metadata["grid_index_x"], c.metadata["grid_index_y"]) for c in jpk] == [
        (0, 0),
        (9, 0),
        (9, 9),
        (0, 9),
    ]
    assert [c.metadata["enum"] for c in jpk] == [0, 1, 2, 3]
    workshop = real_curves[WORKSHOP_MAP.name]
    grid = {(c.metadata["grid_index_x"], c.metadata["grid_index_y"]) for c in workshop}
    assert grid == {(x, y) for x in range(4) for y in range(4)}
    assert workshop[1].metadata["position_x"] == pytest.approx(7.333333333333332e-06)
    assert not np.array_equal(workshop[0].tip_position, workshop[1].tip_position)


def test_igor_segments_split_at_the_turning_point(real_curves):
    (curve,) = real_curves[IGOR.name]
    assert "split" in curve.metadata["segment_source"]
    turn = int(np.argmin(curve.tip_position))
    assert np.all(curve.segment[: turn + 1] == 0) and np.all(curve.segment[turn + 1 :] == 1)
    # nanite's correct_split_approach_retract (turning point of normalised tip and force) agrees within 5 points
    nanite = next(c for c in REFERENCE["curves"] if c["file"] == IGOR.name)
    assert abs(curve.approach().size - nanite["n_approach_fitted"]) <= 5


@pytest.mark.parametrize("entry", [c for c in REFERENCE["curves"] if c["in_repo"]], ids=lambda c: c["file"])
def test_tip_position_equals_nanites(entry):
    spring_constant = entry["meta_override"].get("spring constant")
    (curve,) = fc.read(DATA / entry["file"], spring_constant=spring_constant)
    assert curve.size == entry["n_points"]
    assert curve.metadata["spring_constant"] == entry["spring_constant"]
    samples = entry["tip_position_raw_samples"]
    # nanite computes height + force/k in the file's precision: float32 for Igor (a 2^-24 relative rounding
    # of ~7 um, 4e-13 m), float64 elsewhere
    atol = 1e-12 if entry["file"].endswith(".ibw") else 1e-18
    np.testing.assert_allclose(curve.tip_position[samples["index"]], samples["value"], rtol=0, atol=atol)
    np.testing.assert_array_equal(
        curve.force[entry["force_samples"]["index"]], entry["force_samples"]["value"]
    )


@pytest.mark.parametrize("entry", [c for c in REFERENCE["curves"] if c["in_repo"]], ids=lambda c: c["file"])
def test_baseline_fit_is_nanites_unweighted_hertz_fit(entry):
    """contact_point("baseline_fit") solves the least-squares problem of nanite's hertz_para fit without its
    contact-point weighting (weight_cp=0): F = b + A·max(c − z, 0)^1.5 with b, A, c free, and
    A = 4/3 E/(1 − ν²) √R. Same data, same model: the minima must coincide."""
    (curve,) = fc.read(DATA / entry["file"], spring_constant=entry["meta_override"].get("spring constant"))
    nanite = next(f for f in entry["fits"] if f["model"] == "hertz_para" and f["weighting"] == "none")
    pre = fc.preprocess(curve, [fc.approach_only(), fc.contact_point("baseline_fit")])
    amplitude = pre.steps[-1][2]["amplitude"]
    modulus = amplitude * 3.0 * (1.0 - nanite["nu"] ** 2) / (4.0 * math.sqrt(nanite["R"]))
    depth = nanite["contact_point_raw"] - curve.approach().tip_position.min()
    # The JPK curves fit the same points (agreement 4e-6 and 5e-7 in E: lmfit's leastsq tolerances). We
    # scan the approach up to its force maximum, which drops the workshop curve's last point, and split the
    # Igor curve at the lowest tip position, 5 points from nanite's turning point: 3e-4 and 2e-4 in E there.
    same_points = entry["file"].endswith(".jpk-force")
    assert modulus == pytest.approx(nanite["E"], abs=0, rel=1e-4 if same_points else 1e-3)
    assert abs(pre.contact_point - nanite["contact_point_raw"]) < 1e-3 * depth


# the AFM Workshop curve is left out: its approach has a bump larger than its contact signal, so no threshold
# method can work on it (the joint fit still matches nanite there, tests/test_afm_halfspace.py)
@pytest.mark.parametrize(
    "entry",
    [c for c in REFERENCE["curves"] if c["in_repo"] and "workshop" not in c["file"]],
    ids=lambda c: c["file"],
)
def test_threshold_estimates_near_nanites(entry):
    """The threshold methods on real curves, against nanite's fitted (unweighted Hertz) contact point, in units
    of the indentation depth D below it."""
    (curve,) = fc.read(DATA / entry["file"], spring_constant=entry["meta_override"].get("spring constant"))
    nanite = next(f for f in entry["fits"] if f["model"] == "hertz_para" and f["weighting"] == "none")
    contact = nanite["contact_point_raw"]
    depth = contact - curve.approach().tip_position.min()
    tilt = entry["file"].endswith(".ibw")  # its baseline drifts by 0.1 nN along the approach, 20x the noise
    steps = [fc.approach_only(), fc.baseline(tilt=tilt)]
    # Real forces start to rise before the Hertz fit's contact point (a soft surface layer, the tip's
    # shape): nanite's own deviation_from_baseline lands 0.07 D (spot3) and 0.15 D (force-save-example)
    # above it. Ours: within 0.2 D.
    for method in ("deviation", "variance_ratio"):
        pre = fc.preprocess(curve, [*steps, fc.contact_point(method)])
        assert abs(pre.contact_point - contact) < 0.2 * depth, method


# =========================================================================================== formats, errors


def test_afmformats_exports_tab_and_h5(tmp_path):
    import afmformats

    (original,) = fc.read(SPOT3)
    data = afmformats.load_data(SPOT3)[0]
    data.export_data(tmp_path / "spot3.tab", fmt="tab")
    data.export_data(tmp_path / "spot3.h5", fmt="hdf5")
    for name, atol in (("spot3.tab", 1e-12), ("spot3.h5", 0.0)):  # .tab keeps 8 significant digits
        (curve,) = fc.read(tmp_path / name)
        np.testing.assert_allclose(curve.tip_position, original.tip_position, rtol=1e-7, atol=atol)
        np.testing.assert_allclose(curve.force, original.force, rtol=1e-7, atol=1e-18)
        np.testing.assert_array_equal(curve.segment, original.segment)
        assert curve.metadata["spring_constant"] == pytest.approx(original.metadata["spring_constant"])


def test_own_csv_round_trip_and_height(tmp_path):
    (original,) = fc.read(SPOT3)
    fc.write_force_csv(original, tmp_path / "spot3.csv")
    (curve,) = fc.read(tmp_path / "spot3.csv")
    np.testing.assert_allclose(curve.tip_position, original.tip_position, rtol=1e-9)
    np.testing.assert_allclose(curve.force, original.force, rtol=1e-9)
    np.testing.assert_array_equal(curve.segment, original.segment)
    np.testing.assert_allclose(curve.time, original.time, rtol=1e-9)
    # height + force columns, no segment column: tip = height + F/k, split at the lowest point
    height = np.array([3.0, 2.0, 1.0, 0.5, 1.0, 2.0])  # um
    force = np.array([0.0, 0.0, 1.0, 4.0, 1.0, 0.0])  # nN
    path = tmp_path / "height.csv"
    path.write_text(
        "# a comment\nheight [um];force [nN]\n"
        + "".join(f"{h};{f}\n" for h, f in zip(height, force, strict=True))
    )
    with pytest.raises(ValueError, match="--spring-constant"):
        fc.read(path)
    (curve,) = fc.read(path, spring_constant=0.1)
    np.testing.assert_allclose(curve.tip_position, height * 1e-6 + force * 1e-9 / 0.1)
    np.testing.assert_array_equal(curve.segment, [0, 0, 0, 0, 1, 1])
    # the cell-compression tables have their own reader
    compression = tmp_path / "compression.csv"
    compression.write_text("deformation [-],force [nN]\n0.1,1\n0.2,3\n")
    with pytest.raises(ValueError, match="cell-compression curve.*read_curve_csv"):
        fc.read(compression)
    missing = tmp_path / "missing.csv"
    missing.write_text("tip position [um],load [nN],time [s]\n1,2,0\n0.5,x,1\n")
    with pytest.raises(ValueError, match=r"line 3, column 'load \[nN\]': 'x' is not a number"):
        fc.read(missing)
    nothing = tmp_path / "nothing.csv"
    nothing.write_text("tip position [um],speed [um/s]\n1,2\n0.5,1\n")
    with pytest.raises(ValueError, match="no force column"):
        fc.read(nothing)


def _one_line_error(path, capfd, **options) -> str:
    with pytest.raises(ValueError) as error:
        fc.read(path, **options)
    message = str(error.value)
    assert "\n" not in message and str(path) in message
    captured = capfd.readouterr()
    assert "Traceback" not in captured.err and "Traceback" not in captured.out
    return message


def test_errors_are_one_line(tmp_path, capfd):
    assert "--spring-constant" in _one_line_error(WORKSHOP, capfd)
    message = _one_line_error(WORKSHOP_MAP, capfd, spring_constant=20.0)
    assert "--sensitivity" in message and "--spring-constant" not in message
    (tmp_path / "a.xyz").write_text("1,2\n")
    assert "unknown AFM file type '.xyz'" in _one_line_error(tmp_path / "a.xyz", capfd)
    assert "no such file" in _one_line_error(tmp_path / "absent.jpk-force", capfd)
    raw = SPOT3.read_bytes()
    cases = {
        "truncated.jpk-force": raw[: len(raw) // 2],
        "junk.jpk-force-map": b"not a zip archive",
        "junk.ibw": b"\0" * 64,
        "junk.h5": b"no hdf5 here",
        "junk.zip": b"PK\3\4 junk",
        "junk.tab": b"# nothing\n1 2\n",
        "junk.csv": b"Force-Distance Curve\nFile Format:\t3\n\nnonsense\n",
    }
    for name, content in cases.items():
        (tmp_path / name).write_bytes(content)
        _one_line_error(tmp_path / name, capfd)
    with pytest.raises(ValueError, match=r"'spring_constant' \(--spring-constant\) = -1.0 is outside"):
        fc.read(SPOT3, spring_constant=-1.0)


def test_spring_constant_override_changes_the_tip_position():
    (curve,) = fc.read(SPOT3)
    (stiffer,) = fc.read(SPOT3, spring_constant=0.1)
    height = curve.tip_position - curve.force / curve.metadata["spring_constant"]
    np.testing.assert_allclose(stiffer.tip_position, height + stiffer.force / 0.1, rtol=0, atol=1e-18)
    assert (
        stiffer.metadata["spring_constant"] == 0.1
        and stiffer.metadata["spring_constant_source"] == "argument"
    )


def test_import_is_cheap():
    code = "import sys, jaxprint.forcecurves; print(sorted(m for m in ('afmformats', 'scipy', 'jax') if m in sys.modules))"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "[]"


@pytest.mark.parametrize(
    ("name", "modality", "counts"),
    [
        ("fmt-jpk-cc_pr14-polymergel-2021.06.30.jpk-force", "creep-compliance", (3000, 3000, 3000)),
        ("fmt-jpk-sr_cell1-0008.jpk-force", "stress-relaxation", (2048, 1951, 7936)),
    ],
)
def test_dwell_segments_are_renumbered(name, modality, counts):
    """afmformats numbers creep-compliance segments 0 approach, 1 intermediate, 2 retract, and
    stress-relaxation ones 0 pre-approach, 1 approach, 2 intermediate, 3 retract: ours are 0/1/2 =
    approach/retract/other."""
    (curve,) = fc.read(DATA / name)
    assert curve.metadata["imaging_mode"] == modality
    assert tuple(int(np.sum(curve.segment == s)) for s in (0, 1, 2)) == counts
    approach, retract = curve.approach(), curve.retract()
    assert approach.tip_position[0] > approach.tip_position[-1] and approach.force[-1] > approach.force[0]
    assert retract.tip_position[0] < retract.tip_position[-1] and retract.force[0] > retract.force[-1]
    pre = fc.preprocess(curve)
    assert approach.tip_position.min() < pre.contact_point < approach.tip_position.max()
