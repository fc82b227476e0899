"""AFM force curves from real instrument files, and their preprocessing (numpy/scipy; no JAX).

Reading (:func:`read`): every format of `afmformats <https://afmformats.readthedocs.io>`_ (JPK ``.jpk-force``,
``.jpk-force-map``, ``.jpk-qi-data``, ``.jpk-qi-series``; AFM Workshop ``.csv`` and map ``.zip``; Asylum/Igor
``.ibw``; NT-MDT ``.txt``; afmformats' ``.tab`` and ``.h5`` exports) and a plain CSV table
(``tip position [um]`` or ``height [um]``, ``force [nN]``), one :class:`ForceCurve` per curve, SI units.
afmformats is imported only when a file is read.

Sign convention: the tip position ``z`` [m] grows away from the sample and is, when the file has none,
``height (measured) + force/spring_constant`` (nanite's ``compute_tip_position``, JPK's "Vertical Tip
Position"). On the approach ``z`` decreases and the force rises in contact; the indentation is
``δ = contact_point − z``, positive in contact.

Preprocessing (:func:`preprocess`): a pure pipeline of named steps, each a :class:`Step` made by a factory —
:func:`approach_only`, :func:`baseline`, :func:`contact_point` (``"deviation"``, ``"variance_ratio"``,
``"baseline_fit"``), :func:`smooth`, :func:`fit_range` — recorded in :attr:`Preprocessed.steps`::

    from jaxprint import forcecurves as fc

    curve = fc.read("cell.jpk-force")[0]
    pre = fc.preprocess(curve)                    # DEFAULT_STEPS: approach, baseline, contact "deviation"
    pre = fc.preprocess(curve, [fc.approach_only(), fc.baseline(tilt=True),
                                fc.contact_point("baseline_fit"), fc.fit_range(max_indentation=1e-6)])

The contact point found here only starts the final fit (``jaxprint.fit.afm``, on the arrays
``pre.curve.tip_position`` [m] and ``pre.curve.force`` [N] with the start ``pre.contact_point`` [m]), which
treats it as a free parameter, as nanite does.
"""

from __future__ import annotations

from ._afm.preprocess import (
    CONTACT_METHODS,
    DEFAULT_STEPS,
    Preprocessed,
    Step,
    approach_only,
    baseline,
    contact_point,
    fit_range,
    preprocess,
    smooth,
)
from ._afm.readers import (
    APPROACH,
    CSV_SUFFIXES,
    INSTRUMENT_SUFFIXES,
    OTHER_SEGMENT,
    RETRACT,
    ForceCurve,
    read,
    read_force_csv,
    write_force_csv,
)

__all__ = [
    "ForceCurve",
    "read",
    "read_force_csv",
    "write_force_csv",
    "APPROACH",
    "RETRACT",
    "OTHER_SEGMENT",
    "INSTRUMENT_SUFFIXES",
    "CSV_SUFFIXES",
    "Preprocessed",
    "Step",
    "preprocess",
    "approach_only",
    "baseline",
    "contact_point",
    "smooth",
    "fit_range",
    "DEFAULT_STEPS",
    "CONTACT_METHODS",
]
