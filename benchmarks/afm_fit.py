"""AFM indentation fits of real instrument curves: jaxprint against nanite 4.2.3, time per curve and accuracy.

Real curves (``tests/data/afm``, from afmformats' MIT-licensed test data): the single curves
``force-save-example.jpk-force``, ``fmt-jpk-fd_spot3-0192.jpk-force`` and ``fmt-igor-fd_U3_3_p10004.ibw``,
and the four curves of the 2×2 JPK force map ``fmt-jpk-fd_map2x2_extracted.jpk-force-map``. Models: the Hertz
paraboloid and the exact Sneddon sphere (nanite's ``hertz_para`` and ``sneddon_spher``), ν = 0.5, R = 10 µm, the
whole approach segment, E, contact point and baseline fitted jointly, no contact-point weighting (nanite's
``weight_cp=0``) on both sides.

* **Single curves.** jaxprint: ``forcecurves.read`` + ``forcecurves.preprocess`` (its defaults: approach
  segment, robust constant baseline, contact estimate by ``"deviation"``, which starts the fit) +
  ``fit.afm.fit_indentation_curve``. nanite: ``load_group`` + its default preprocessing
  (``compute_tip_position``, ``correct_force_offset``, ``correct_tip_offset``; plus
  ``correct_split_approach_retract`` for the Igor file, whose points afmformats labels all as approach) +
  ``Indentation.fit_model`` (lmfit ``leastsq`` from nanite's own start). Each part is timed separately; the fit
  alone and the whole (read + preprocessing + fit) are reported. jaxprint compiles one program per number of
  fitted points (both models share it): the first fit of each curve length in a process is reported apart
  (*first call*, compilation included); every other jaxprint time is warm.
* **A 1000-curve map.** The four map curves tiled 250 times, each copy with independent Gaussian noise of half
  the curve's own baseline noise (1.4826·MAD of the baseline window) added to the force, and the tip position
  recomputed from it (``height + force/k``, as both readers do). jaxprint: every curve preprocessed (NumPy, per
  curve) and all fitted by ``fit.afm.fit_indentation_map`` in one jitted, vmapped call (the contact estimates of
  the preprocessing as starts); its first call (compilation included) is reported apart. For reference the same
  jaxprint per-curve loop (``fit_indentation_curve``) on the first curves. nanite loops over the first 40 of
  the same noisy curves (8 with ``--quick``: a loop costs the same per curve however long it is) built as
  ``nanite.Indentation`` objects from the same arrays; its time per curve is that total over the curve count.
* **Accuracy of the contact-point estimates.** On the seven real curves (no noise), for each method of
  ``forcecurves.CONTACT_METHODS`` (pipeline: approach, constant baseline, ``contact_point(method)``): the
  distance of the estimate from the jointly fitted contact point (paraboloid) in nm and in units of the
  indentation depth D (joint contact point − lowest tip position), and E of a fit with the contact point
  *fixed* at the estimate (baseline still fitted; all of a model's fixed fits in one ``fit_indentation_map`` call
  with ``fit_contact_point=False``: one compilation) relative to the joint-fit E of the same model. nanite's joint
  E on the same curves (measured in this run, and as recorded in ``tests/data/afm/nanite_reference.json``;
  for the map curves the record holds only fits with nanite's default weight_cp = 1 µm, compared with
  jaxprint's fit at the same weighting) against jaxprint's.

Timing protocol: nanite runs in a subprocess of its own virtual environment (``$NANITE_PYTHON``, default
``/tmp/nanite-venv/bin/python``: ``python3 -m venv /tmp/nanite-venv && /tmp/nanite-venv/bin/pip install
nanite==4.2.3 nanite_model_sneddon_spher``), kept alive for the whole run and driven line by line, so that its
jobs alternate with jaxprint's and both see the same load on the shared machine; it times its own work with
``time.perf_counter`` (the pipe adds nothing). Everything is warmed up first; single-curve jobs run round-robin
(7 rounds, 3 with ``--quick``), the map jobs once each after the first (compiling) map call (a 1000-curve call
already averages over its curves). Medians and interquartile ranges; ratios are medians of the ratios within
each round. Compilation is reported apart: the first call's wall time and the seconds JAX spent tracing,
lowering and compiling in it (``jax.monitoring``'s compile-duration events). Without the nanite environment the
script falls back to the nanite times recorded in ``nanite_reference.json`` (another session, another load:
marked as such).

Usage::

    .venv/bin/python benchmarks/afm_fit.py [--quick] [--output PATH] [--markdown docs/benchmarks.md]
                                          [--from-results FILE]

Writes ``benchmarks/results/afm_fit.json`` (``afm_fit_quick.json`` with ``--quick``: a 100-curve map, fewer
rounds; < 60 s); ``--markdown`` regenerates the section between ``<!-- afm_fit:start -->`` and
``<!-- afm_fit:end -->``; ``--from-results FILE --markdown ...`` re-renders it without measuring.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)  # the fits need float64 (scripts, not the library, set it)

import _common  # noqa: E402  (benchmarks/_common.py: this folder is on sys.path)
import numpy as np  # noqa: E402

from jaxprint import forcecurves as fc  # noqa: E402
from jaxprint.fit import afm  # noqa: E402

LIBRARY_SOURCE_SHA256 = _common.library_source_hashes()
#: the section of docs/benchmarks.md this script regenerates (``jaxprint bench`` finds scripts by it)
SECTION = "afm_fit"

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "tests" / "data" / "afm"
REFERENCE = DATA / "nanite_reference.json"
#: (file, nanite needs correct_split_approach_retract)
SINGLE_FILES = (
    ("force-save-example.jpk-force", False),
    ("fmt-jpk-fd_spot3-0192.jpk-force", False),
    ("fmt-igor-fd_U3_3_p10004.ibw", True),
)
MAP_FILE = "fmt-jpk-fd_map2x2_extracted.jpk-force-map"
#: jaxprint model -> nanite model
MODELS = {"paraboloid": "hertz_para", "sneddon_sphere": "sneddon_spher"}
TIP_RADIUS = 10e-6
NU = 0.5
NANITE_WEIGHT_CP_DEFAULT = 1e-6
#: Gaussian noise added to every map copy: this fraction of the curve's robust baseline noise
NOISE_FRACTION = 0.5
SEED = 20240614
NANITE_PYTHON = Path(os.environ.get("NANITE_PYTHON", "/tmp/nanite-venv/bin/python"))
NANITE_VERSION = "4.2.3"

CONFIG = {
    False: {
        "single_rounds": 7,
        "map_curves": 1000,
        "map_rounds": 1,
        "nanite_map_curves": 40,
        "loop_curves": 40,
    },
    True: {
        "single_rounds": 3,
        "map_curves": 100,
        "map_rounds": 1,
        "nanite_map_curves": 8,
        "loop_curves": 8,
    },
}

# ============================================================================================ nanite worker

#: The nanite side, run by nanite's Python: reads one JSON command per line on stdin, answers one line
#: "@@{json}" on stdout (anything else nanite prints is ignored), times its own work.
NANITE_WORKER = r'''
import json, sys, time, traceback, warnings
warnings.simplefilter("ignore")
import numpy as np
import afmformats, lmfit, nanite

PRE = ["compute_tip_position", "correct_force_offset", "correct_tip_offset"]
SPLIT = ["correct_split_approach_retract"]
SINGLES, NOISY, CLEAN = {}, [], []


def reply(obj):
    sys.stdout.write("@@" + json.dumps(obj) + "\n")
    sys.stdout.flush()


def preprocess(idnt, steps):
    idnt.fit_properties.pop("preprocessing", None)  # nanite caches its preprocessing: force it again
    idnt.apply_preprocessing(steps)


def fit(idnt, model, R, nu, weight_cp=0.0):
    idnt.fit_properties.reset()  # drops the cached hash, so every call fits
    params = idnt.get_initial_fit_parameters(model_key=model)
    for key in params:  # float32 data give float32 starts, which nanite's fit hash cannot take
        params[key].set(value=float(params[key].value))
    params["R"].set(value=R)
    params["nu"].set(value=nu)
    idnt.fit_model(model_key=model, params_initial=params, weight_cp=weight_cp, segment=0,
                   range_type="absolute", range_x=[0, 0])
    fp = idnt.fit_properties
    p = fp["params_fitted"]
    return {"E": float(p["E"].value), "contact_point": float(p["contact_point"].value),
            "baseline": float(p["baseline"].value), "success": bool(fp["success"])}


def raw_frame(idnt, result):
    """The contact point in raw tip-position coordinates (undo correct_tip_offset)."""
    raw = idnt._raw_data
    k = float(idnt.metadata["spring constant"])
    tip0 = float(raw["height (measured)"][0]) + float(raw["force"][0]) / k
    return dict(result, contact_point_raw=result["contact_point"] + tip0 - float(idnt["tip position"][0]))


def single(key, model, R, nu):
    path, steps = SINGLES[key]
    t0 = time.perf_counter()
    idnt = nanite.load_group(path)[0]
    t1 = time.perf_counter()
    preprocess(idnt, steps)
    t2 = time.perf_counter()
    result = fit(idnt, model, R, nu)
    t3 = time.perf_counter()
    return idnt, dict(result, load_s=t1 - t0, preprocess_s=t2 - t1, fit_s=t3 - t2)


def setup(singles, map_path, noise_path, models, R, nu):
    import nanite_model_sneddon_spher
    for item in singles:
        SINGLES[item["key"]] = (item["path"], PRE + (SPLIT if item["split"] else []))
    fits = {}
    for key in SINGLES:
        for model in models:
            idnt, result = single(key, model, R, nu)  # warm-up, and the reference values
            fits[f"{key}|{model}"] = raw_frame(idnt, result)
    group = nanite.load_group(map_path)
    for idnt in group:
        CLEAN.append(idnt)
    clean = []
    for idnt in CLEAN:
        entry = {"force_sum": float(np.sum(np.asarray(idnt["force"], dtype=float))), "fits": {}}
        for model in models:
            preprocess(idnt, PRE)
            entry["fits"][model] = raw_frame(idnt, fit(idnt, model, R, nu))
        clean.append(entry)
    noise = np.load(noise_path)
    for i, base in enumerate(noise["base"]):
        row = noise[f"noise_{i}"]
        source = CLEAN[int(base)]
        data = {k: np.array(source._raw_data[k], dtype=float, copy=True) for k in source._raw_data.keys()}
        data["force"] = data["force"] + row
        NOISY.append(nanite.Indentation(data=data, metadata=dict(source.metadata)))
    return {"versions": {"nanite": nanite.__version__, "afmformats": afmformats.__version__,
                         "lmfit": lmfit.__version__, "numpy": np.__version__,
                         "nanite_model_sneddon_spher": nanite_model_sneddon_spher.__version__},
            "singles": fits, "map_clean": clean, "noisy_curves": len(NOISY)}


def map_loop(model, n, R, nu):
    pre_s = fit_s = 0.0
    E, ok = [], []
    for idnt in NOISY[:n]:
        t0 = time.perf_counter()
        preprocess(idnt, PRE)
        t1 = time.perf_counter()
        result = fit(idnt, model, R, nu)
        t2 = time.perf_counter()
        pre_s += t1 - t0
        fit_s += t2 - t1
        E.append(result["E"])
        ok.append(result["success"])
    return {"n": len(E), "preprocess_s": pre_s, "fit_s": fit_s, "E": E, "success": all(ok)}


for line in sys.stdin:
    command = json.loads(line)
    op = command.pop("op")
    try:
        if op == "quit":
            break
        if op == "setup":
            reply(setup(**command))
        elif op == "single":
            reply(single(**command)[1])
        elif op == "map":
            reply(map_loop(**command))
        else:
            reply({"error": f"unknown op {op}"})
    except Exception:
        reply({"error": traceback.format_exc()})
'''


class NaniteWorker:
    """nanite in a subprocess of its own Python, driven one JSON line at a time."""

    def __init__(self, python: Path):
        self.log = tempfile.TemporaryFile(mode="w+")
        self.process = subprocess.Popen(
            [str(python), "-u", "-c", NANITE_WORKER],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self.log,
            text=True,
            cwd=tempfile.gettempdir(),
        )

    def call(self, op: str, **arguments) -> dict:
        self.process.stdin.write(json.dumps({"op": op, **arguments}) + "\n")
        self.process.stdin.flush()
        while True:
            line = self.process.stdout.readline()
            if not line:
                self.log.seek(0)
                raise RuntimeError(f"the nanite worker stopped: {self.log.read()[-2000:]}")
            if line.startswith("@@"):
                answer = json.loads(line[2:])
                if "error" in answer:
                    raise RuntimeError(f"nanite worker: {answer['error']}")
                return answer

    def close(self) -> None:
        try:
            self.process.stdin.write(json.dumps({"op": "quit"}) + "\n")
            self.process.stdin.flush()
            self.process.wait(timeout=30)
        except (OSError, subprocess.SubprocessError):
            self.process.kill()
        self.log.close()


def nanite_available(python: Path) -> tuple[bool, str]:
    """Whether ``python`` imports nanite 4.2.3 and the sneddon_spher model (and why not)."""
    if not python.exists():
        return False, f"{python} does not exist"
    code = "import nanite, nanite_model_sneddon_spher; print(nanite.__version__)"
    try:
        out = subprocess.run([str(python), "-c", code], capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.SubprocessError) as error:
        return False, str(error)
    if out.returncode != 0:
        return False, out.stderr.strip().splitlines()[-1] if out.stderr.strip() else "import failed"
    if out.stdout.strip() != NANITE_VERSION:
        return False, f"nanite {out.stdout.strip()} instead of {NANITE_VERSION}"
    return True, "ok"


# ============================================================================================ jaxprint side

#: seconds JAX spent tracing, lowering and compiling since the last reset (from ``jax.monitoring``'s events)
_COMPILE = {"seconds": 0.0}
_COMPILE_EVENTS = (
    "/jax/core/compile/jaxpr_trace_duration",
    "/jax/core/compile/jaxpr_to_mlir_module_duration",
    "/jax/core/compile/backend_compile_duration",
)


def _on_duration(name: str, seconds: float, **_) -> None:
    if name in _COMPILE_EVENTS:
        _COMPILE["seconds"] += seconds


jax.monitoring.register_event_duration_secs_listener(_on_duration)


def compile_seconds_of(function, *args, **kwargs):
    """(result, seconds JAX spent tracing + lowering + compiling during the call)."""
    _COMPILE["seconds"] = 0.0
    result = function(*args, **kwargs)
    return result, _COMPILE["seconds"]


def _fit_curve(x, f, model, **options):
    return afm.fit_indentation_curve(x, f, model=model, tip_radius=TIP_RADIUS, nu=NU, **options)


def jaxprint_single(path: Path, model: str):
    """read + preprocess + fit of one file, each part timed; returns (times, fit, preprocessed)."""
    t0 = time.perf_counter()
    curve = fc.read(path)[0]
    t1 = time.perf_counter()
    pre = fc.preprocess(curve)
    t2 = time.perf_counter()
    fit = _fit_curve(pre.curve.tip_position, pre.curve.force, model, contact_point=pre.contact_point)
    t3 = time.perf_counter()
    return {"read_s": t1 - t0, "preprocess_s": t2 - t1, "fit_s": t3 - t2, "total_s": t3 - t0}, fit, pre


def _stats(seconds) -> dict:
    ms = np.asarray(seconds, dtype=float) * 1e3
    q25, q50, q75 = np.percentile(ms, [25, 50, 75])
    return {
        "median_ms": float(q50),
        "q25_ms": float(q25),
        "q75_ms": float(q75),
        "min_ms": float(ms.min()),
        "max_ms": float(ms.max()),
        "n": int(ms.size),
    }


def _log(message: str, verbose: bool) -> None:
    if verbose:
        print(message, file=sys.stderr, flush=True)


def _recorded_fit(file: str, nanite_model: str, weight_cp: float) -> dict | None:
    reference = json.loads(REFERENCE.read_text())
    for entry in reference["curves"]:
        if entry["file"] == file:
            for f in entry["fits"]:
                if f["model"] == nanite_model and f["weight_cp"] == weight_cp:
                    return f
    return None


def _recorded_map(nanite_model: str) -> dict | None:
    reference = json.loads(REFERENCE.read_text())
    return next((m for m in reference["maps"] if m["model"] == nanite_model), None)


def _noisy_map(curves, n_curves: int, rng) -> tuple[list, np.ndarray]:
    """The map tiled to ``n_curves``: copy i of curve i % 4 with force noise (tip recomputed). Returns the
    noisy ForceCurves and the noise level per base curve [N]."""
    sigma = np.array([fc.preprocess(c).steps[1][2]["noise"] for c in curves])
    noisy = []
    for i in range(n_curves):
        base = curves[i % len(curves)]
        noise = rng.normal(0.0, NOISE_FRACTION * sigma[i % len(curves)], base.size)
        k = base.metadata["spring_constant"]
        noisy.append(
            (base._replace(force=base.force + noise, tip_position=base.tip_position + noise / k), noise)
        )
    return noisy, sigma


# ============================================================================================ measurement


def measure_single(worker, rounds: int, verbose: bool) -> tuple[list, dict]:
    """Single-curve timing (interleaved with nanite), and the jaxprint fits for the accuracy part."""
    jobs = [(file, model) for file, _ in SINGLE_FILES for model in MODELS]
    first, fits, pres = {}, {}, {}
    for file, _ in SINGLE_FILES:
        fc.read(DATA / file)  # afmformats' imports and caches
    _log("single curves: first calls (compilation of each curve length) ...", verbose)
    compile_s = {}
    for file, model in jobs:
        (times, fit, pre), compile_s[file, model] = compile_seconds_of(jaxprint_single, DATA / file, model)
        first[file, model] = times["fit_s"]
        fits[file, model], pres[file] = fit, pre
    ours = {job: [] for job in jobs}
    theirs = {job: [] for job in jobs}
    _log(f"single curves: {rounds} interleaved rounds of {len(jobs)} jobs ...", verbose)
    for r in range(rounds):
        for number in range(len(jobs)):
            file, model = jobs[(number + r) % len(jobs)]
            order = ("jaxprint", "nanite") if (r + number) % 2 == 0 else ("nanite", "jaxprint")
            for side in order:
                if side == "jaxprint":
                    ours[file, model].append(jaxprint_single(DATA / file, model)[0])
                elif worker is not None:
                    theirs[file, model].append(
                        worker.call("single", key=file, model=MODELS[model], R=TIP_RADIUS, nu=NU)
                    )
    rows = []
    for file, model in jobs:
        fit, pre = fits[file, model], pres[file]
        mine = {part: _stats([t[f"{part}_s"] for t in ours[file, model]]) for part in ("read", "preprocess")}
        mine |= {part: _stats([t[f"{part}_s"] for t in ours[file, model]]) for part in ("fit", "total")}
        row = {
            "file": file,
            "model": model,
            "nanite_model": MODELS[model],
            "n_approach": int(pre.curve.size),
            "jaxprint": {
                **mine,
                "first_call_s": first[file, model],
                "first_call_compile_s": compile_s[file, model],
                "E": fit.E,
                "contact_point": fit.contact_point,
                "iterations": int(fit.result.iterations),
                "converged": bool(fit.converged),
            },
        }
        if worker is not None:
            runs = theirs[file, model]
            totals = [t["load_s"] + t["preprocess_s"] + t["fit_s"] for t in runs]
            row["nanite"] = {
                "source": "measured in this run",
                "load": _stats([t["load_s"] for t in runs]),
                "preprocess": _stats([t["preprocess_s"] for t in runs]),
                "fit": _stats([t["fit_s"] for t in runs]),
                "total": _stats(totals),
                "E": runs[-1]["E"],
                "success": all(t["success"] for t in runs),
            }
            row["fit_ratio"] = float(
                np.median([t["fit_s"] / o["fit_s"] for t, o in zip(runs, ours[file, model], strict=True)])
            )
            row["total_ratio"] = float(
                np.median([t / o["total_s"] for t, o in zip(totals, ours[file, model], strict=True)])
            )
        else:
            recorded = _recorded_fit(file, MODELS[model], 0.0)
            t = recorded["fit_time_s"]
            row["nanite"] = {
                "source": "recorded in tests/data/afm/nanite_reference.json (another session)",
                "fit": {"median_ms": 1e3 * t["median"], "min_ms": 1e3 * t["min"], "n": t["repeats"]},
                "E": recorded["E"],
            }
            row["fit_ratio"] = row["nanite"]["fit"]["median_ms"] / mine["fit"]["median_ms"]
            row["total_ratio"] = None
        rows.append(row)
    return rows, {"fits": fits, "preprocessed": pres}


def measure_map(worker, cfg: dict, curves, noisy, verbose: bool) -> dict:
    n = len(noisy)
    _log(f"map: preprocessing {n} curves ...", verbose)
    t0 = time.perf_counter()
    pres = [fc.preprocess(c) for c, _ in noisy]
    preprocess_s = time.perf_counter() - t0
    xs = [p.curve.tip_position for p in pres]
    fs = [p.curve.force for p in pres]
    cps = np.array([p.contact_point for p in pres])
    lengths = sorted({x.size for x in xs})

    def map_fit(model):
        t = time.perf_counter()
        result = afm.fit_indentation_map(xs, fs, model=model, tip_radius=TIP_RADIUS, nu=NU, contact_point=cps)
        return time.perf_counter() - t, result

    def loop(model, count):
        t = time.perf_counter()
        out = [_fit_curve(xs[i], fs[i], model, contact_point=float(cps[i])) for i in range(count)]
        return time.perf_counter() - t, out

    _log(f"map: first fit_indentation_map call ({n} curves, compilation included) ...", verbose)
    (first_s, _), first_compile_s = compile_seconds_of(map_fit, "paraboloid")
    for length in lengths:  # the per-curve loop's programs (one per length), outside the timing
        i = next(j for j, x in enumerate(xs) if x.size == length)
        _fit_curve(xs[i], fs[i], "paraboloid", contact_point=float(cps[i]))
    timings = {name: [] for name in ("map", "loop", "nanite_fit", "nanite_total")}
    timings = {model: {k: [] for k in timings} for model in MODELS}
    results, loops, nanite_runs = {}, {}, {}
    n_loop, n_nanite = cfg["loop_curves"], cfg["nanite_map_curves"]
    for r in range(cfg["map_rounds"]):
        for model in MODELS:
            _log(f"map: round {r + 1}/{cfg['map_rounds']}, {model} ...", verbose)
            seconds, results[model] = map_fit(model)
            timings[model]["map"].append(seconds / n)
            if worker is not None:
                run = worker.call("map", model=MODELS[model], n=n_nanite, R=TIP_RADIUS, nu=NU)
                nanite_runs[model] = run
                timings[model]["nanite_fit"].append(run["fit_s"] / run["n"])
                timings[model]["nanite_total"].append((run["fit_s"] + run["preprocess_s"]) / run["n"])
            seconds, loops[model] = loop(model, n_loop)
            timings[model]["loop"].append(seconds / n_loop)
    per_curve_pre = preprocess_s / n
    models = {}
    for model in MODELS:
        res, t = results[model], timings[model]
        entry = {
            "jaxprint_map": _stats(t["map"]),
            "jaxprint_map_with_preprocessing": _stats(np.asarray(t["map"]) + per_curve_pre),
            "jaxprint_loop": _stats(t["loop"]),
            "steps": {
                "median": float(np.median(res.steps)),
                "mean": float(np.mean(res.steps)),
                "max": int(np.max(res.steps)),
                "min": int(np.min(res.steps)),
            },
            "loop_iterations": {
                "median": float(np.median([f.result.iterations for f in loops[model]])),
                "max": int(max(f.result.iterations for f in loops[model])),
            },
            "converged": int(np.sum(res.converged)),
            "trustworthy": int(np.sum(res.trustworthy)),
            "E_by_base_curve": [],
            "loop_vs_map_max_relative_E_difference": float(
                max(abs(f.E / res.E[i] - 1.0) for i, f in enumerate(loops[model]))
            ),
        }
        for b in range(len(curves)):
            E = res.E[b :: len(curves)]
            entry["E_by_base_curve"].append(
                {"median": float(np.median(E)), "relative_std": float(np.std(E) / np.mean(E))}
            )
        if worker is not None:
            run = nanite_runs[model]
            entry["nanite_loop"] = {
                "source": "measured in this run",
                "curves": run["n"],
                "fit": _stats(t["nanite_fit"]),
                "total": _stats(t["nanite_total"]),
                "success": run["success"],
                "max_relative_E_difference_to_jaxprint": float(
                    np.max(np.abs(np.asarray(run["E"]) / res.E[: run["n"]] - 1.0))
                ),
            }
            entry["fit_ratio"] = float(np.median(np.asarray(t["nanite_fit"]) / np.asarray(t["map"])))
            entry["total_ratio"] = float(
                np.median(np.asarray(t["nanite_total"]) / (np.asarray(t["map"]) + per_curve_pre))
            )
            entry["loop_ratio"] = float(np.median(np.asarray(t["nanite_fit"]) / np.asarray(t["loop"])))
        else:
            recorded = _recorded_map(MODELS[model])
            entry["nanite_loop"] = {
                "source": "recorded in tests/data/afm/nanite_reference.json (another session; the 4 noise-free "
                f"curves, weight_cp = {recorded['weight_cp']:g} m, preprocessing + fit)",
                "curves": recorded["n_curves"],
                "total": {"median_ms": 1e3 * recorded["time_per_curve_s"], "n": 1},
            }
            entry["fit_ratio"] = None
            entry["total_ratio"] = (
                entry["nanite_loop"]["total"]["median_ms"]
                / (entry["jaxprint_map_with_preprocessing"]["median_ms"])
            )
            entry["loop_ratio"] = None
        models[model] = entry
    warm = np.median(timings["paraboloid"]["map"]) * n
    return {
        "curves": n,
        "base_curves": len(curves),
        "points_per_curve": lengths,
        "points_by_base_curve": [int(xs[b].size) for b in range(len(curves))],
        "padded_to": int(max(lengths)),
        "noise": f"Gaussian, {NOISE_FRACTION:g} × each curve's robust baseline noise, independent per copy "
        f"(seed {SEED})",
        "rounds": cfg["map_rounds"],
        "loop_curves": n_loop,
        "nanite_curves": n_nanite,
        "preprocess_per_curve_ms": 1e3 * per_curve_pre,
        "first_call_s": first_s,
        "compile_estimate_s": first_s - warm,
        "first_call_compile_s": first_compile_s,
        "warm_call_s": float(warm),
        "models": models,
    }


def measure_accuracy(curves: list, single: dict, worker_fits: dict | None, verbose: bool) -> list:
    """Contact-point estimates against the joint fit, fixed-contact E, nanite's E against ours."""
    _log("accuracy: contact-point methods on the real curves ...", verbose)
    rows, fixed_jobs = [], []
    for label, curve, pre in curves:
        entry = {"curve": label, "methods": {}, "models": {}}
        joint = {}
        for model in MODELS:
            fit = single["fits"].get((label, model))
            if fit is None:
                fit = _fit_curve(
                    pre.curve.tip_position, pre.curve.force, model, contact_point=pre.contact_point
                )
            joint[model] = fit
        cp = joint["paraboloid"].contact_point
        depth = cp - float(np.min(pre.curve.tip_position))
        entry |= {"n_approach": int(pre.curve.size), "joint_contact_point": cp, "depth": depth}
        for method in fc.CONTACT_METHODS:
            result = {}
            try:
                est = fc.preprocess(curve, [fc.approach_only(), fc.baseline(), fc.contact_point(method)])
            except ValueError as error:
                entry["methods"][method] = {"error": str(error)}
                continue
            result["estimate"] = est.contact_point
            result["distance"] = est.contact_point - cp
            result["distance_over_depth"] = (est.contact_point - cp) / depth
            result["E_fixed"] = {}
            fixed_jobs.append((entry, method, est, joint))
            entry["methods"][method] = result
        for model, nanite_model in MODELS.items():
            m = {"E": joint[model].E, "contact_point": joint[model].contact_point}
            if worker_fits is not None and label in worker_fits:
                live = worker_fits[label][nanite_model]
                m["nanite_live"] = {
                    "E": live["E"],
                    "relative_difference": joint[model].E / live["E"] - 1.0,
                    "contact_point_difference": joint[model].contact_point - live["contact_point_raw"],
                }
            recorded = _recorded_fit(label, nanite_model, 0.0)
            if recorded is not None:
                m["nanite_recorded"] = {
                    "weight_cp": 0.0,
                    "E": recorded["E"],
                    "jaxprint_E": joint[model].E,
                    "relative_difference": joint[model].E / recorded["E"] - 1.0,
                }
            else:
                recorded_map = _recorded_map(nanite_model)
                index = next((i for i, (lab, _, _) in enumerate(curves[3:]) if lab == label), None)
                if recorded_map is not None and index is not None:
                    weighted = _fit_curve(
                        pre.curve.tip_position,
                        pre.curve.force,
                        model,
                        contact_point=pre.contact_point,
                        weight_contact_point=recorded_map["weight_cp"],
                    )
                    E_rec = recorded_map["curves"][index]["E"]
                    m["nanite_recorded"] = {
                        "weight_cp": recorded_map["weight_cp"],
                        "E": E_rec,
                        "jaxprint_E": weighted.E,
                        "relative_difference": weighted.E / E_rec - 1.0,
                    }
            entry["models"][model] = m
        rows.append(entry)
    # every fixed-contact fit of one model in one fit_indentation_map call (one compilation instead of one per
    # curve length; per curve the same fit as fit_indentation_curve)
    xs = [est.curve.tip_position for _, _, est, _ in fixed_jobs]
    fs = [est.curve.force for _, _, est, _ in fixed_jobs]
    cps = [est.contact_point for _, _, est, _ in fixed_jobs]
    for model in MODELS:
        fixed = afm.fit_indentation_map(
            xs, fs, model=model, tip_radius=TIP_RADIUS, nu=NU, contact_point=cps, fit_contact_point=False
        )
        for i, (entry, method, _, joint) in enumerate(fixed_jobs):
            entry["methods"][method]["E_fixed"][model] = {
                "E": float(fixed.E[i]),
                "relative_to_joint": float(fixed.E[i]) / joint[model].E - 1.0,
                "converged": bool(fixed.converged[i]),
                "n_contact": int(fixed.n_contact[i]),
                "trustworthy": bool(fixed.trustworthy[i]),
                "reason": fixed.reasons[i],
            }
    summary = {}
    for method in fc.CONTACT_METHODS:
        ok = [r["methods"][method] for r in rows if "error" not in r["methods"][method]]
        summary[method] = {
            "curves": len(ok),
            "median_abs_distance_over_depth": float(np.median([abs(o["distance_over_depth"]) for o in ok]))
            if ok
            else None,
            "median_abs_E_error": {
                model: float(
                    np.median(
                        [
                            abs(o["E_fixed"][model]["relative_to_joint"])
                            for o in ok
                            if "E" in o["E_fixed"][model]
                        ]
                    )
                )
                if any("E" in o["E_fixed"][model] for o in ok)
                else None
                for model in MODELS
            },
        }
    return {"curves": rows, "summary": summary}


def measure(quick: bool, verbose: bool = True) -> dict:
    began = time.perf_counter()
    load_start = _common.load_average()
    cfg = CONFIG[quick]
    available, why = nanite_available(NANITE_PYTHON)
    worker = NaniteWorker(NANITE_PYTHON) if available else None
    if worker is None:
        _log(f"nanite is not available ({why}): using the recorded nanite numbers", verbose)
    try:
        map_curves = fc.read(DATA / MAP_FILE)
        rng = np.random.default_rng(SEED)
        noisy, sigma = _noisy_map(map_curves, cfg["map_curves"], rng)
        setup = None
        if worker is not None:
            _log("nanite: starting and warming up ...", verbose)
            with tempfile.TemporaryDirectory() as folder:
                noise_path = Path(folder) / "noise.npz"
                count = cfg["nanite_map_curves"]
                np.savez(
                    noise_path,
                    base=np.arange(count) % len(map_curves),
                    **{f"noise_{i}": noise for i, (_, noise) in enumerate(noisy[:count])},
                )
                setup = worker.call(
                    "setup",
                    singles=[{"key": f, "path": str(DATA / f), "split": s} for f, s in SINGLE_FILES],
                    map_path=str(DATA / MAP_FILE),
                    noise_path=str(noise_path),
                    models=list(MODELS.values()),
                    R=TIP_RADIUS,
                    nu=NU,
                )
            ours = [float(np.sum(c.force)) for c in map_curves]
            theirs = [c["force_sum"] for c in setup["map_clean"]]
            if not np.allclose(ours, theirs, rtol=1e-12, atol=0):
                raise RuntimeError(f"the map curves are not in the same order: {ours} vs {theirs}")
        phases = {"setup_s": time.perf_counter() - began}
        t = time.perf_counter()
        single_rows, single = measure_single(worker, cfg["single_rounds"], verbose)
        phases["single_s"] = time.perf_counter() - t
        t = time.perf_counter()
        labels = [f for f, _ in SINGLE_FILES]
        real = [(f, fc.read(DATA / f)[0], single["preprocessed"][f]) for f in labels]
        real += [(f"{MAP_FILE} #{i}", c, fc.preprocess(c)) for i, c in enumerate(map_curves)]
        worker_fits = None
        if setup is not None:
            worker_fits = {f: {m: setup["singles"][f"{f}|{m}"] for m in MODELS.values()} for f in labels} | {
                f"{MAP_FILE} #{i}": c["fits"] for i, c in enumerate(setup["map_clean"])
            }
        accuracy = measure_accuracy(real, single, worker_fits, verbose)
        phases["accuracy_s"] = time.perf_counter() - t
        t = time.perf_counter()
        map_result = measure_map(worker, cfg, map_curves, noisy, verbose)
        phases["map_s"] = time.perf_counter() - t
        map_result["noise_level"] = sigma.tolist()
    finally:
        if worker is not None:
            worker.close()
    return {
        "benchmark": SECTION,
        "quick": quick,
        "machine": _common.machine_info(
            (*_common.MACHINE_KEYS, "scipy", "compilation_cache", "library_source_sha256"),
            compilation_cache=jax.config.jax_compilation_cache_dir,
            library_source_sha256=LIBRARY_SOURCE_SHA256,
        ),
        "load_average_start": load_start,
        "load_average_end": _common.load_average(),
        "settings": {
            "models": MODELS,
            "tip_radius": TIP_RADIUS,
            "nu": NU,
            "weight_cp": 0.0,
            "single_rounds": cfg["single_rounds"],
            "preprocessing_jaxprint": "approach_only, baseline (constant), contact_point('deviation') (defaults)",
            "preprocessing_nanite": "compute_tip_position, correct_force_offset, correct_tip_offset "
            "(+ correct_split_approach_retract for the Igor file)",
        },
        "nanite": {
            "available": available,
            "reason": why,
            "python": str(NANITE_PYTHON),
            "versions": None if setup is None else setup["versions"],
        },
        "single": single_rows,
        "map": map_result,
        "accuracy": accuracy,
        "phases": phases,
        "wall_time_s": time.perf_counter() - began,
    }


# ============================================================================================ output


def _ms(value: float | None) -> str:
    if value is None:
        return "—"
    return f"{value:.3g}" if value < 100 else f"{value:.0f}"


def _cell(stats: dict | None) -> str:
    if stats is None:
        return "—"
    if "q25_ms" in stats and stats["n"] > 2:
        return f"{_ms(stats['median_ms'])} ({_ms(stats['q25_ms'])}–{_ms(stats['q75_ms'])})"
    if "max_ms" in stats and stats["n"] > 1:
        return f"{_ms(stats['median_ms'])} ({_ms(stats['min_ms'])}–{_ms(stats['max_ms'])})"
    return _ms(stats["median_ms"])


def _ratio(value: float | None) -> str:
    return "—" if value is None else f"{value:.2g}" if value < 10 else f"{value:.0f}"


def _percent(value: float | None, digits: int = 2) -> str:
    return "—" if value is None else f"{100 * value:+.{digits}f} %"


def _short(label: str) -> str:
    return label.replace(MAP_FILE, "map").replace("fmt-", "")


def markdown(results: dict) -> str:
    m = results["machine"]
    nan = results["nanite"]
    live = nan["available"]
    mp = results["map"]
    versions = nan["versions"] or {}
    lines = [
        "## AFM indentation fits on real curves: jaxprint against nanite (`benchmarks/afm_fit.py`)",
        "",
        _common.generated_note(SECTION, m["date"], results["quick"]),
        "",
        f"**Machine.** {m['cpu_model']}, {m['cpus_available']} cores available ({m['cpu_count']} in the machine), "
        f"**shared with other jobs and noisy** (load average {results['load_average_start']} at the start, "
        f"{results['load_average_end']} at the end), backend `{m['backend']}`, JAX {m['jax']} / jaxlib "
        f"{m['jaxlib']}, float64. "
        + (
            f"nanite {versions.get('nanite')} (afmformats {versions.get('afmformats')}, lmfit "
            f"{versions.get('lmfit')}, nanite_model_sneddon_spher {versions.get('nanite_model_sneddon_spher')}, "
            f"NumPy {versions.get('numpy')}) ran in a subprocess of its own environment, interleaved with jaxprint. "
            if live
            else f"**nanite was not available ({nan['reason']}): its times are the ones recorded in "
            "`tests/data/afm/nanite_reference.json` in another session, under another load.** "
        )
        + f"The run took {results['wall_time_s']:.0f} s.",
        "",
        "**Protocol.** Hertz paraboloid (nanite `hertz_para`) and exact Sneddon sphere (`sneddon_spher`), "
        "R = 10 µm, ν = 0.5, the whole approach segment, E, contact point and baseline fitted jointly, no "
        "contact-point weighting (nanite `weight_cp=0`). jaxprint: `forcecurves.read` + `forcecurves.preprocess` "
        '(approach, robust constant baseline, contact estimate `"deviation"` as the start) + '
        "`fit.afm.fit_indentation_curve`; nanite: `load_group` + its default preprocessing "
        "(`compute_tip_position`, `correct_force_offset`, `correct_tip_offset`, and "
        "`correct_split_approach_retract` for the Igor file) + `fit_model` (lmfit `leastsq`). Warm times in ms, "
        f"medians (interquartile range) over {results['settings']['single_rounds']} interleaved rounds; "
        "*× jaxprint* is nanite's time over jaxprint's, the median of the ratios within each round. *First call* "
        "is jaxprint's first fit of that curve length in the process: `fit_indentation_curve` compiles one "
        "program per number of fitted points (shared by the models, so only the first model of a curve pays); in "
        "brackets the seconds of it JAX spent tracing, lowering and compiling (`jax.monitoring`).",
        "",
        "| curve | approach points | model | jaxprint fit | nanite fit | × jaxprint | jaxprint read + preprocess "
        "+ fit | nanite load + preprocess + fit | × jaxprint | jaxprint first call [s] (of it compiling) | "
        "jaxprint steps |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results["single"]:
        j, n = r["jaxprint"], r["nanite"]
        lines.append(
            f"| {_short(r['file'])} | {r['n_approach']} | {r['model']} | {_cell(j['fit'])} | {_cell(n['fit'])} | "
            f"{_ratio(r['fit_ratio'])} | {_cell(j['total'])} | {_cell(n.get('total'))} | "
            f"{_ratio(r['total_ratio'])} | {j['first_call_s']:.2f} ({j['first_call_compile_s']:.2f}) | "
            f"{j['iterations']} |"
        )
    read = np.median([r["jaxprint"]["read"]["median_ms"] for r in results["single"]])
    pre = np.median([r["jaxprint"]["preprocess"]["median_ms"] for r in results["single"]])
    lines += [
        "",
        f"Of jaxprint's whole time, reading the file (afmformats) takes about {_ms(float(read))} ms and the "
        f"preprocessing {_ms(float(pre))} ms per curve (medians over the rows).",
        "",
        f"**A {mp['curves']}-curve map.** The {mp['base_curves']} curves of `{MAP_FILE}` "
        f"({', '.join(str(n) for n in mp['points_by_base_curve'])} approach points) tiled to "
        f"{mp['curves']}, each copy with independent noise ({mp['noise']}; the tip position recomputed as height + "
        "force/k). jaxprint fits all of them in one `fit_indentation_map` call (one jitted, vmapped program; "
        f"the preprocessing's contact estimates as starts; every curve padded to {mp['padded_to']} points); "
        "its first call took "
        f"{mp['first_call_s']:.1f} s, of which {mp['first_call_compile_s']:.1f} s JAX tracing, lowering and XLA "
        f"compilation (a warm call: {mp['warm_call_s']:.1f} s). Preprocessing (NumPy, per curve) costs "
        f"{_ms(mp['preprocess_per_curve_ms'])} ms per curve. For comparison, jaxprint's own per-curve loop "
        f"(`fit_indentation_curve`, warm) on the first {mp['loop_curves']} curves, and nanite looping over the first "
        f"{mp['nanite_curves']} of the same noisy curves (its cost per curve does not depend on how many; scaled "
        "per curve). Time per curve in ms"
        + (
            f", median (range) over {mp['rounds']} rounds"
            if mp["rounds"] > 1
            else " (one call of each, warm)"
        )
        + "; × = nanite over that jaxprint row."
        + (
            ""
            if live
            else f" **nanite's numbers here: {mp['models']['paraboloid']['nanite_loop']['source']}.**"
        ),
        "",
        "| model | jaxprint map, fit | jaxprint map, + preprocessing | jaxprint loop of single fits | "
        "nanite loop, fit | nanite loop, preprocessing + fit | nanite fit × map | nanite fit × loop | "
        "map steps median / max | loop steps median / max |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for model, e in mp["models"].items():
        nl = e["nanite_loop"]
        lines.append(
            f"| {model} | {_cell(e['jaxprint_map'])} | {_cell(e['jaxprint_map_with_preprocessing'])} | "
            f"{_cell(e['jaxprint_loop'])} | {_cell(nl.get('fit'))} | {_cell(nl.get('total'))} | "
            f"{_ratio(e['fit_ratio'])} | {_ratio(e['loop_ratio'])} | {e['steps']['median']:.0f} / "
            f"{e['steps']['max']} | {e['loop_iterations']['median']:.0f} / {e['loop_iterations']['max']} |"
        )
    para = mp["models"]["paraboloid"]
    agree = [
        f"{model}: {e['nanite_loop']['max_relative_E_difference_to_jaxprint']:.1e}"
        for model, e in mp["models"].items()
        if "max_relative_E_difference_to_jaxprint" in e["nanite_loop"]
    ]
    lines += [
        "",
        f"All {mp['curves']} fits converged ({para['converged']} paraboloid, "
        f"{mp['models']['sneddon_sphere']['converged']} sphere). A vmapped fit runs every curve for as many "
        "optimiser steps as the slowest one needs (the batch stops when the last curve has converged) and on "
        f"every curve padded to the longest ({mp['padded_to']} points), so its cost per curve follows the "
        "*largest* step count and length, the per-curve loop the actual ones: that is why the map can cost more "
        "per curve than a loop of single fits on a CPU, where a batch gains little from vectorisation. "
        f"The noise spreads E by {100 * max(b['relative_std'] for b in para['E_by_base_curve']):.1g} % (relative "
        "standard deviation over the copies of a curve, paraboloid). "
        + (
            f"Largest relative E difference between nanite and jaxprint on the curves both fitted: "
            f"{', '.join(agree)}."
            if agree
            else ""
        ),
        "",
    ]
    lines += _accuracy_tables(results)
    lines += [_headline(results), ""]
    return "\n".join(lines)


def _accuracy_tables(results: dict) -> list[str]:
    acc = results["accuracy"]
    live = results["nanite"]["available"]
    lines = [
        "**jaxprint's joint E against nanite's** (the same curves, noise-free; relative difference of jaxprint's "
        "E; *recorded*: `tests/data/afm/nanite_reference.json`, where the map curves have only fits with "
        "nanite's default weight_cp = 1 µm, compared with jaxprint's fit at that weighting "
        "(`weight_contact_point=1e-6`)). Contact-point difference in nm, against nanite's fit in this run.",
        "",
        "| curve | model | jaxprint E [Pa] | nanite E, this run [Pa] | difference | contact point difference [nm] | "
        "nanite E, recorded [Pa] (weight_cp) | difference |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in acc["curves"]:
        for model, m in row["models"].items():
            nl = m.get("nanite_live")
            rec = m.get("nanite_recorded")
            lines.append(
                f"| {_short(row['curve'])} | {model} | {m['E']:.6g} | "
                + (
                    f"{nl['E']:.6g} | {_percent(nl['relative_difference'], 3)} | "
                    f"{1e9 * nl['contact_point_difference']:+.2f} | "
                    if nl
                    else "— | — | — | "
                )
                + (
                    f"{rec['E']:.6g} ({rec['weight_cp']:g} m"
                    + (f"; jaxprint {rec['jaxprint_E']:.6g}" if rec["weight_cp"] else "")
                    + f") | {_percent(rec['relative_difference'], 3)} |"
                    if rec
                    else "— | — |"
                )
            )
    if not live:
        lines += ["", "_nanite was not run: only the recorded values are shown._"]
    lines += [
        "",
        "**Contact-point estimates against the joint fit** (the seven noise-free curves; pipeline approach, "
        "constant baseline, `contact_point(method)`). Δ = estimate − jointly fitted contact point "
        "(paraboloid) in nm and in units of the indentation depth D (joint contact point − lowest tip position; "
        "Δ > 0: above the contact, in the baseline; Δ < 0: inside the contact); ΔE = E of the fit with the "
        "contact point fixed at the estimate (baseline still fitted) relative to the joint-fit E of the same "
        "model, paraboloid / sphere.",
        "",
        "| curve | D [nm] | "
        + " | ".join(f"`{m}` Δ [nm] (Δ/D) | `{m}` ΔE" for m in fc.CONTACT_METHODS)
        + " |",
        "|---|---|" + "---|---|" * len(fc.CONTACT_METHODS),
    ]
    for row in acc["curves"]:
        cells = []
        for method in fc.CONTACT_METHODS:
            r = row["methods"][method]
            if "error" in r:
                cells += ["failed", "—"]
                continue
            cells.append(f"{1e9 * r['distance']:+.1f} ({r['distance_over_depth']:+.3f})")
            errors = [
                _percent(r["E_fixed"][model]["relative_to_joint"], 1)
                + ("" if r["E_fixed"][model]["converged"] else " †")
                for model in MODELS
            ]
            cells.append(" / ".join(errors))
        lines.append(f"| {_short(row['curve'])} | {1e9 * row['depth']:.0f} | " + " | ".join(cells) + " |")
    s = acc["summary"]
    cells = []
    for method in fc.CONTACT_METHODS:
        d = s[method]["median_abs_distance_over_depth"]
        cells.append("—" if d is None else f"{d:.3f}")
        cells.append(
            " / ".join(
                "—"
                if s[method]["median_abs_E_error"][m] is None
                else f"{100 * s[method]['median_abs_E_error'][m]:.1f} %"
                for m in MODELS
            )
        )
    lines.append("| median of \\|…\\| | | " + " | ".join(cells) + " |")
    failures = [
        f"`{method}` on {_short(row['curve'])}: {row['methods'][method]['error']}"
        for row in acc["curves"]
        for method in fc.CONTACT_METHODS
        if "error" in row["methods"][method]
    ]
    lines += [
        "",
        "`baseline_fit` (flat baseline + A·δ^1.5, least squares) solves the paraboloid's own joint problem, so it "
        "coincides with the joint paraboloid fit by construction (and is close for the sphere); `deviation` "
        "(the default start) and `variance_ratio` are threshold and change-point detectors whose estimate only "
        "starts the joint fit. The fixed-contact fits of a model ran in one `fit_indentation_map` call with "
        "`fit_contact_point=False` (one compilation; per curve the same fit as `fit_indentation_curve`); † marks a "
        "fit that did not converge. On the Igor curve the baseline drifts by about 0.1 nN along the approach (20× "
        "its noise), which a constant baseline leaves in; the library's tests use `baseline(tilt=True)` there.",
    ]
    if failures:
        lines += ["", "Failed estimates: " + "; ".join(failures) + "."]
    lines.append("")
    return lines


def _speed(ratio: float) -> str:
    """'3.2× faster' / '1.6× slower' for a ratio nanite time / jaxprint time."""
    return f"{ratio:.2g}× faster" if ratio >= 1 else f"{1 / ratio:.2g}× slower"


def _headline(results: dict) -> str:
    single = results["single"]
    mp = results["map"]
    parts = []
    for model in MODELS:
        ratios = [r["fit_ratio"] for r in single if r["model"] == model and r["fit_ratio"] is not None]
        if ratios:
            low, high = min(ratios), max(ratios)
            word = "faster" if low >= 1 else "slower" if high < 1 else "faster/slower"
            span = f"{_ratio(low)}–{_ratio(high)}" if low >= 1 else f"{_ratio(1 / high)}–{_ratio(1 / low)}"
            parts.append(
                f"{model}: {span}× {word}"
                if word != "faster/slower"
                else f"{model}: nanite's time / jaxprint's {_ratio(low)}–{_ratio(high)}"
            )
    map_parts = [
        f"{model}: the map {_speed(e['fit_ratio'])} than nanite's loop, jaxprint's loop {_speed(e['loop_ratio'])}"
        for model, e in mp["models"].items()
        if e["fit_ratio"] is not None and e["loop_ratio"] is not None
    ]
    s = results["accuracy"]["summary"]
    threshold = {
        m: v for m, v in s.items() if m != "baseline_fit" and v["median_abs_distance_over_depth"] is not None
    }
    closest = (
        min(threshold, key=lambda m: threshold[m]["median_abs_distance_over_depth"]) if threshold else None
    )
    text = (
        "**Headline.** Warm single-curve fits, jaxprint against nanite: "
        + "; ".join(parts)
        + " (jaxprint's fit also computes the covariance, intervals and quality numbers; nanite's sphere model "
        "finds the contact radius by bisection at every point, in Cython, at every model evaluation). The first "
        "jaxprint fit of a new curve "
        "length costs seconds of compilation, which a one-off fit of one curve does not recover. "
    )
    if map_parts:
        text += f"Per curve of the {mp['curves']}-curve map (fit only): " + "; ".join(map_parts) + ". "
    if closest is not None:
        c = threshold[closest]
        text += (
            f"Of the detectors, `{closest}` lands closest to the joint contact point (median |Δ|/D = "
            f"{c['median_abs_distance_over_depth']:.2f}), and fixing the contact point there still shifts E by a "
            f"median {100 * c['median_abs_E_error']['paraboloid']:.0f} %: the joint fit (the default) is the one "
            "to report."
        )
    return text


def summary(results: dict):
    for r in results["single"]:
        yield (
            f"  {_short(r['file'])} {r['model']}: jaxprint fit {r['jaxprint']['fit']['median_ms']:.1f} ms, nanite "
            f"{r['nanite']['fit']['median_ms']:.1f} ms ({_ratio(r['fit_ratio'])}x), first call "
            f"{r['jaxprint']['first_call_s']:.2f} s"
        )
    mp = results["map"]
    for model, e in mp["models"].items():
        yield (
            f"  map {mp['curves']} curves {model}: {e['jaxprint_map']['median_ms']:.1f} ms/curve (loop "
            f"{e['jaxprint_loop']['median_ms']:.1f}), nanite {_cell(e['nanite_loop'].get('fit'))} ms/curve"
        )
    yield f"  map first call {mp['first_call_s']:.1f} s (compiling {mp['first_call_compile_s']:.1f} s)"


def main(argv=None) -> int:
    return _common.script_main(
        __doc__,
        SECTION,
        measure,
        markdown,
        argv,
        summary=summary,
        quick="a 100-curve map, 3 single-curve rounds, 1 map round (< 60 s)",
        quiet=True,
    )


if __name__ == "__main__":
    sys.exit(main())
