"""Validation of the AFM simulation against the thesis's experiments (pub2 §4–5, spec §6), shown against Hertz.

* REF52 fibroblasts (FluidFM plates, R = 8.6 µm mean): the Fig 4 fits E = 110–160 Pa with w = 0.25, 0.5 and 1,
  the Fig S-1 band E = 220 ± 100 Pa at w = 0.25, the Hertz line at E = 180 Pa, and the 100 nN setpoint;
* bovine endothelial cells (Caille et al. 2002; plates, R = 15 µm, w = 1): fitted E = 550–2400 Pa, Hertz at
  1000 Pa;
* the hydrogel particle (Neubauer et al. 2019; colloidal probe R_p = 26.5 µm on R = 40 µm, w = 1): E = 580 ±
  100 Pa, against Hertz (probe contact only, and both contacts in series).

Plate curves are F = E R² f_w(δ) from the cached master curves (the 6039-tetrahedron simulations of
``jaxprint.afm.compress``, scaled exactly, spec §9.5); the probe curve is simulated here with
``jaxprint.afm.indent`` on the same mesh. Writes ``benchmarks/results/afm_validation.json`` (or ``--output``)
and, with ``--markdown``, the ``afm_validation`` section of that Markdown file and the figure
``figures/afm_validation.png`` next to it (or ``--figure``). Usage: ``.venv/bin/python
benchmarks/afm_validation.py [--quick] [--markdown docs/benchmarks.md] [--output FILE] [--figure FILE]
[--from-results FILE]`` (``--quick``: the probe curve on the h = 0.2 mesh, 6 points, into
``afm_validation_quick.json``).
"""

from __future__ import annotations

from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import _common  # noqa: E402
import numpy as np  # noqa: E402

from jaxprint import afm, hyperelastic, mesh  # noqa: E402
from jaxprint._afm import master as _afm_master  # noqa: E402
from jaxprint.fit import afm as fit_afm  # noqa: E402

LIBRARY_SOURCE_SHA256 = _common.library_source_hashes()
SECTION = "afm_validation"
NU = 0.48


def plate_curves() -> dict:
    table = _afm_master.interpolant(fit_afm.master_curves())
    delta = np.linspace(0.0, fit_afm.master_curves().max_deformation, 71)[1:]

    def force(E, w, R):
        return E * R**2 * np.asarray(_afm_master.master_force(table, delta, w, NU))

    ref52 = {f"E={E:g} Pa, w={w:g}": force(E, w, 8.6e-6) for E, w in ((160, 1.0), (135, 0.5), (110, 0.25))}
    band = {f"E={E:g} Pa, w=0.25": force(E, 0.25, 8.6e-6) for E in (120, 220, 320)}
    caille = {f"E={E:g} Pa, w=1": force(E, 1.0, 15e-6) for E in (550, 1000, 2400)}
    out = {
        "deformation": delta,
        "ref52": ref52,
        "ref52_band": band,
        "ref52_hertz": np.asarray(afm.hertz_two_plate(delta, 180.0, NU, 8.6e-6)),
        "caille": caille,
        "caille_hertz": np.asarray(afm.hertz_two_plate(delta, 1000.0, NU, 15e-6)),
    }
    setpoint = {}
    for name, curve in {**ref52, **band, **caille}.items():
        above = np.flatnonzero(curve >= 100e-9)
        setpoint[name] = float(np.interp(100e-9, curve, delta)) if above.size else None
    out["delta_at_100nN"] = setpoint
    return out


def probe_curve(quick: bool) -> dict:
    h, n = (0.2, 6) if quick else (0.15, 10)
    R, Rp = 40e-6, 26.5e-6
    depth = np.linspace(0.0, 10e-6, n + 1)[1:]
    cell = mesh.default_sphere(h).scaled(R)
    curve = afm.indent(cell, hyperelastic.MooneyRivlin(580.0, NU, 1.0), Rp, depth, keep_positions=False)
    return {
        "element_size": h,
        "indentation": depth,
        "force": curve.force,
        "converged": curve.converged,
        "seconds": curve.seconds,
        "hertz": np.asarray(afm.hertz_indentation(depth, 580.0, NU, R, Rp)),
        "hertz_480": np.asarray(afm.hertz_indentation(depth, 480.0, NU, R, Rp)),
        "hertz_680": np.asarray(afm.hertz_indentation(depth, 680.0, NU, R, Rp)),
        "hertz_series": np.asarray(afm.hertz_indentation(depth, 580.0, NU, R, Rp, bottom_contact=True)),
    }


def figure(plates: dict, probe: dict, path: Path) -> None:
    """The three panels (REF52, endothelial cells, hydrogel probe) from the results (lists or arrays)."""
    from jaxprint.io import agg_figure

    def arrays(curves):
        return {k: (arrays(v) if isinstance(v, dict) else np.asarray(v)) for k, v in curves.items()}

    plates, probe = arrays(plates), arrays(probe)

    fig = agg_figure(figsize=(15, 4.6), layout="constrained")
    a, b, c = fig.subplots(1, 3)
    d = 100 * plates["deformation"]
    for name, f in plates["ref52"].items():
        a.plot(d, f * 1e9, label=name)
    lo, hi = plates["ref52_band"]["E=120 Pa, w=0.25"], plates["ref52_band"]["E=320 Pa, w=0.25"]
    a.fill_between(d, lo * 1e9, hi * 1e9, color="0.85", label="E = 220 ± 100 Pa, w = 0.25 (Fig S-1)")
    a.plot(d, plates["ref52_hertz"] * 1e9, "k--", label="Hertz, E = 180 Pa")
    a.axhline(100, color="r", lw=0.8, ls=":", label="100 nN setpoint")
    a.set(
        title="REF52, R = 8.6 µm (pub2 Fig 4)", xlabel="deformation δ [%]", ylabel="force [nN]", ylim=(0, 150)
    )
    for name, f in plates["caille"].items():
        b.plot(d, f * 1e9, label=name)
    b.plot(d, plates["caille_hertz"] * 1e9, "k--", label="Hertz, E = 1000 Pa")
    b.set(
        title="bovine endothelial, R = 15 µm (pub2 Fig 6a)", xlabel="deformation δ [%]", ylabel="force [nN]"
    )
    b.set_ylim(0, 2000)
    x = probe["indentation"] * 1e6
    c.plot(x, probe["force"] * 1e9, "o-", label=f"simulation, E = 580 Pa (h = {probe['element_size']})")
    c.plot(x, probe["hertz"] * 1e9, "k--", label="Hertz (probe contact)")
    c.fill_between(
        x, probe["hertz_480"] * 1e9, probe["hertz_680"] * 1e9, color="0.85", label="Hertz 480–680 Pa"
    )
    c.plot(x, probe["hertz_series"] * 1e9, "k:", label="Hertz, probe + plate in series")
    c.set(
        title="hydrogel particle, R = 40 µm, R_p = 26.5 µm (Fig 6b)",
        xlabel="indentation [µm]",
        ylabel="force [nN]",
    )
    for ax in (a, b, c):
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def render(results: dict) -> str:
    p = results["plates"]
    rows = [
        "Thesis experiments reproduced with its parameters (`benchmarks/afm_validation.py`; figure "
        "`docs/figures/afm_validation.png`). Plate curves: cached 6039-tetrahedron master curves scaled by E R².",
        "",
        "| case | F at δ = 0.2 | F at δ = 0.4 | F at δ = 0.6 | Hertz at 0.2 / 0.4 / 0.6 | δ at 100 nN |",
        "|---|---|---|---|---|---|",
    ]
    d = np.asarray(p["deformation"])
    idx = [int(np.argmin(np.abs(d - x))) for x in (0.2, 0.4, 0.6)]
    for key, hertz in (("ref52", "ref52_hertz"), ("caille", "caille_hertz")):
        h = np.asarray(p[hertz])
        for name, f in p[key].items():
            f = np.asarray(f)
            at = p["delta_at_100nN"].get(name)
            label = ("REF52 " if key == "ref52" else "endothelial ") + name
            rows.append(
                f"| {label} | " + " | ".join(f"{1e9 * f[i]:.3g} nN" for i in idx)
                + f" | {' / '.join(f'{1e9 * h[i]:.3g}' for i in idx)} nN | {f'> {d[-1]:.2f}' if at is None else f'{at:.3f}'} |"
            )  # fmt: skip
    q = results["probe"]
    rows += [
        "",
        "| hydrogel particle, indentation [µm] | simulated F [nN] | Hertz (probe) [nN] | Hertz in series [nN] |",
    ]
    rows += ["|---|---|---|---|"]
    for x, f, h, s in zip(q["indentation"], q["force"], q["hertz"], q["hertz_series"], strict=True):
        rows.append(f"| {1e6 * x:.3g} | {1e9 * f:.4g} | {1e9 * h:.4g} | {1e9 * s:.4g} |")
    return "\n".join(rows) + "\n"


def measure(quick: bool) -> dict:
    return {
        "machine": _common.machine_info(
            (*_common.MACHINE_KEYS, "library_source_sha256"), library_source_sha256=LIBRARY_SOURCE_SHA256
        ),
        "plates": plate_curves(),
        "probe": probe_curve(quick),
    }


def main(argv=None) -> int:
    return _common.script_main(
        __doc__,
        SECTION,
        measure,
        lambda results, link: render(results),
        argv,
        figure=lambda results, path: figure(results["plates"], results["probe"], path),
        quick="the probe curve on the h = 0.2 mesh, 6 points",
    )


if __name__ == "__main__":
    raise SystemExit(main())
