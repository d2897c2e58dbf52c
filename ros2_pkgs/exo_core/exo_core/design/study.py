"""One subject's design study: H and the requested exo scenarios, then seed 001's measures.

Measures (seed 001 section 5, Table 5): CLBL = reduction of the area under the lumbar moment
curve, hip = the same for the hip moment, PLBL = reduction of the peak lumbar moment, each of a
scenario with respect to the human-only H of the same subject; the peak lumbar-extension MTG
activation reduction (Fig. 8); the pelvis contact moment range and the interface force peaks
against Table 4 (Fig. 6).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from exo_core.design.ocp import DESIGN, SCENARIOS, DesignProblem, DesignResult, DesignSettings, INTERFACE_NAMES, Progress
from exo_core.design.reference import Reference, lab_reference
from exo_core.lab.lift import subject_by_id

LUMBAR_EXTENSION = 5  # index of lumbar_extension_mtg in the activation columns (hip fl/ex, knee fl/ex, lumbar fl/ex)


def _area(t: np.ndarray, y: np.ndarray) -> float:
    return float(np.trapezoid(np.abs(y), t))


def reductions(result: DesignResult, human: DesignResult) -> dict[str, float]:
    """Table 5 (percent) and the Fig. 8 activation measure of `result` against H."""
    t = result.t
    s, h = result.series, human.series
    peak_act = lambda r: float(np.max(r.activation[:, LUMBAR_EXTENSION]))  # noqa: E731
    return {
        "clbl": 100.0 * (1.0 - _area(t, s["lumbar_moment"]) / _area(t, h["lumbar_moment"])),
        "hip": 100.0 * (1.0 - _area(t, s["hip_moment"]) / _area(t, h["hip_moment"])),
        "plbl": float(100.0 * (1.0 - np.max(np.abs(s["lumbar_moment"])) / np.max(np.abs(h["lumbar_moment"])))),
        "lumbar_extension_activation": 100.0 * (1.0 - peak_act(result) / peak_act(human)),
    }


def interface_summary(result: DesignResult, settings: DesignSettings) -> dict[str, object]:
    s = result.series
    out: dict[str, object] = {"pelvis_moment_range": [float(s["pelvis_moment"].min()), float(s["pelvis_moment"].max())]}
    for name in INTERFACE_NAMES:
        for comp in ("normal", "shear"):
            peak = float(np.max(np.abs(s[f"{name}_{comp}"])))
            out[f"{name}_{comp}_peak"] = peak
            out[f"{name}_{comp}_limit"] = settings.contact_limits[name][comp]
    out["pelvis_normal_at_limit"] = bool(out["pelvis_normal_peak"] >= settings.contact_limits["pelvis"]["normal"] * (1 - 1e-3))
    return out


def table6_row(result: DesignResult) -> dict[str, float]:
    """Design parameters in Table 6's units: r, C, B, R in mm, P in %."""
    if not result.design:
        return {}
    return {n: result.design[n] * (100.0 if n == "pretension" else 1e3) for n in DESIGN}


@dataclass
class StudyResult:
    subject_id: str
    reference: Reference
    results: dict[str, DesignResult]
    settings: DesignSettings
    measures: dict[str, dict[str, float]] = field(default_factory=dict)
    interfaces: dict[str, dict[str, object]] = field(default_factory=dict)


def run_study(subject: str, scenarios: tuple[str, ...], nodes: int | None = None,
              progress: Callable[[str], Progress | None] | None = None, settings: DesignSettings | None = None,
              reference: Reference | None = None) -> StudyResult:
    """Solve H (always: the reductions need it) and `scenarios` for `subject`, each warm-started
    from the reference motion: `reference` (e.g. a recording's, reference.recorded_reference)
    or the lab's lift of the subject."""
    settings = settings or DesignSettings.load()
    ref = reference or lab_reference(subject, nodes or settings.nodes)
    subj = subject_by_id(subject)
    wanted = ("H",) + tuple(s for s in SCENARIOS if s in scenarios and s != "H")
    results: dict[str, DesignResult] = {}
    for sc in wanted:
        results[sc] = DesignProblem(subj, sc, ref, settings).solve(progress=progress(sc) if progress else None)
    study = StudyResult(subject, ref, results, settings)
    for sc, res in results.items():
        if sc != "H":
            study.measures[sc] = reductions(res, results["H"])
            study.interfaces[sc] = interface_summary(res, settings)
    return study
