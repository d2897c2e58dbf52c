"""The design study's report: Table 5 and 6 rows beside seed 001's, solver statistics, plots.

`study_report` is the JSON-ready dictionary `exo design --json` prints; `format_report` the
text; `plot_study` the figures (optimal motion against the reference, joint moments, PH and beam
torques, pelvis interface loads against Table 4, as seed 001 Figs. 5, 6 and 8).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from exo_core import config
from exo_core.design.ocp import DESIGN
from exo_core.design.planar import JOINTS
from exo_core.design.study import LUMBAR_EXTENSION, StudyResult, table6_row

_T5_INDEX = {"DC": 0, "PO": 1, "O": 2}
_COLOUR = {"H": "C0", "O": "C1", "PO": "C2", "DC": "C3"}


def paper_values() -> dict:
    return config.load("spinal_exo", ("design",))["design"]


def study_report(study: StudyResult) -> dict:
    paper = paper_values()
    subj = study.subject_id
    out: dict = {"subject": subj, "nodes": int(study.reference.t.size), "duration_s": study.reference.duration,
                 "scenarios": {}}
    for sc, res in study.results.items():
        entry: dict = {
            "solver": {"status": res.stats.status, "success": res.stats.success, "iterations": res.stats.iterations,
                       "seconds": round(res.stats.seconds, 2), "objective": res.stats.objective,
                       "variables": res.stats.nlp_variables, "constraints": res.stats.nlp_constraints},
            "objective_terms": res.objective_terms,
            "constraint_violations": res.violations,
            "tracking_error_deg": res.tracking_error_deg,
            "peak_lumbar_moment_Nm": float(np.max(np.abs(res.series["lumbar_moment"]))),
        }
        if sc in study.measures:
            t5 = paper.get("table5_paper", {}).get(subj)
            entry["table5"] = {k: round(v, 2) for k, v in study.measures[sc].items()}
            if t5:
                entry["table5_paper"] = {k: t5[k][_T5_INDEX[sc]] for k in ("clbl", "hip", "plbl")}
            entry["table5_paper"] = entry.get("table5_paper", {})
            entry["table5_paper"]["lumbar_extension_activation_mean_S1_S5"] = \
                paper["lumbar_activation_reduction_paper"][sc]
            entry["interfaces"] = study.interfaces[sc]
            entry["pelvis_moment_range_paper"] = paper["pelvis_moment_paper"][sc]
        if res.design:
            entry["table6"] = {k: round(v, 3) for k, v in table6_row(res).items()}
            t6 = paper.get("table6_paper", {}).get(subj)
            if t6 and sc in ("DC", "PO"):
                entry["table6_paper"] = {k: t6[k][0 if sc == "DC" else 1] for k in DESIGN}
            if res.bounds:
                entry["bounds"] = {k: [lo * (100.0 if k == "pretension" else 1e3), hi * (100.0 if k == "pretension" else 1e3)]
                                   for k, (lo, hi) in res.bounds.items()}
        out["scenarios"][sc] = entry
    return out


def format_report(rep: dict) -> str:
    lines = [f"design study {rep['subject']}: {rep['nodes']} nodes over {rep['duration_s']:.2f} s"]
    lines.append("scenario  status               iter   time s  objective   track deg  EoM viol N m")
    for sc, e in rep["scenarios"].items():
        s = e["solver"]
        lines.append(f"{sc:<9} {s['status']:<20} {s['iterations']:>5} {s['seconds']:>8.1f}  {s['objective']:<10.5g}"
                     f"  {e['tracking_error_deg']:>8.3f}  {e['constraint_violations']['equations_of_motion_Nm']:.2e}")
    lines.append("Table 5 (reduction vs H, %; seed 001 in brackets)   CLBL           hip            PLBL         peak lumbar-ext activation")
    for sc, e in rep["scenarios"].items():
        if "table5" not in e:
            continue
        t, p = e["table5"], e["table5_paper"]
        cell = lambda k: f"{t[k]:6.1f} [{p[k]:5.1f}]" if k in p else f"{t[k]:6.1f} [  -  ]"  # noqa: E731
        lines.append(f"  {sc:<4} {cell('clbl')}   {cell('hip')}   {cell('plbl')}   {t['lumbar_extension_activation']:6.1f}"
                     f" [{p['lumbar_extension_activation_mean_S1_S5']:.1f} mean S1-S5]")
    lines.append("pelvis interface: moment range N m [seed 001], normal peak / limit N")
    for sc, e in rep["scenarios"].items():
        if "interfaces" in e:
            i = e["interfaces"]
            lo, hi = i["pelvis_moment_range"]
            plo, phi = e["pelvis_moment_range_paper"]
            lines.append(f"  {sc:<4} [{lo:6.1f}, {hi:5.1f}]  [{plo}, {phi}]   normal {i['pelvis_normal_peak']:6.1f} / "
                         f"{i['pelvis_normal_limit']:.1f}{'  (at limit)' if i['pelvis_normal_at_limit'] else ''}")
    lines.append("Table 6 (r, C, B, R mm; P %) ours [seed 001]   bounds")
    for sc, e in rep["scenarios"].items():
        if "table6" not in e:
            continue
        t6, p6, b = e["table6"], e.get("table6_paper", {}), e.get("bounds", {})
        cells = "  ".join(f"{k}={t6[k]:.2f}" + (f" [{p6[k]}]" if k in p6 else "") +
                          (f" ({b[k][0]:.3g}-{b[k][1]:.3g})" if k in b else "") for k in DESIGN)
        lines.append(f"  {sc:<4} {cells}")
    return "\n".join(lines)


def plot_study(study: StudyResult, out: Path) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    paths = []
    t = study.reference.t
    fig, axes = plt.subplots(2, 4, figsize=(14, 6), sharex=True)
    for k, ax in enumerate(axes.flat):
        ax.plot(t, np.degrees(study.reference.q[:, k]), "k--", label="reference")
        for sc, res in study.results.items():
            ax.plot(t, np.degrees(res.q[:, k]), color=_COLOUR[sc], label=sc)
        ax.set_title(JOINTS[k], fontsize=9)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"{study.subject_id}: optimal joint angles (deg)")
    paths.append(_save(fig, out / "motion.png"))
    keys = [("lumbar_moment", "lumbar moment N m"), ("hip_moment", "hip moment N m (both)"),
            ("hip_exo_torque", "exo hip torque N m (PH x2 + motor)"), ("beam_torque", "beam torque at clamp N m"),
            ("pelvis_moment", "pelvis contact moment N m"), ("pelvis_normal", "pelvis normal N"),
            ("pelvis_shear", "pelvis shear N"), ("activation", "lumbar extension activation")]
    fig, axes = plt.subplots(2, 4, figsize=(14, 6), sharex=True)
    lim = study.settings.contact_limits["pelvis"]
    for ax, (key, title) in zip(axes.flat, keys):
        for sc, res in study.results.items():
            y = res.activation[:, LUMBAR_EXTENSION] if key == "activation" else res.series.get(key)
            if y is not None and np.ndim(y) == 1:
                ax.plot(t, y, color=_COLOUR[sc], label=sc)
        if key in ("pelvis_normal", "pelvis_shear"):
            v = lim["normal" if key == "pelvis_normal" else "shear"]
            ax.axhline(v, ls="--", c="grey")
            ax.axhline(-v, ls="--", c="grey")
        ax.set_title(title, fontsize=9)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"{study.subject_id}: moments, device torques, pelvis interface (Table 4 limits dashed)")
    paths.append(_save(fig, out / "loads.png"))
    return paths


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    import matplotlib.pyplot as plt
    plt.close(fig)
    return path
