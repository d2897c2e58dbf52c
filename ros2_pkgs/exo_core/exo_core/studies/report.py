"""The run report: one HTML page with PNG plots of what the estimator produced.

Measured beside estimated pressure maps (time-averaged), CoP along the seat and support over
time, net joint moments and muscle activations over time. The input is plain numpy series
(`ReportSeries`), assembled by the caller from the output recording, so this module knows
nothing about ROS or MCAP.
"""

from __future__ import annotations

import html
import json
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: the report is written on machines without a display
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from exo_core.devices.seat_pad import CELL_PITCH_M, MAT_LENGTH_M, PAD_LENGTH_M, MAT_X_OFFSET_M  # noqa: E402

SIDES = ("right", "left")


@dataclass(frozen=True)
class ReportSeries:
    """Time series of one run; t in s from the first frame, arrays indexed [frame, ...]."""

    title: str
    t: np.ndarray
    measured_pressure: dict[str, np.ndarray]  # side -> (n, 40, 20) Pa
    estimated_pressure: dict[str, np.ndarray]  # side -> (n, 40, 20) Pa
    measured_cop_x: dict[str, np.ndarray]  # side -> (n,) m, mat x from the rear edge of the mat
    estimated_cop_x: dict[str, np.ndarray]
    support_pct: np.ndarray  # (n,)
    joint_names: list[str]
    joint_moments: np.ndarray  # (n, J) N m
    muscle_names: list[str]
    activations: np.ndarray  # (n, M)
    summary: dict = field(default_factory=dict)  # shown as a table (run summary, diagnostics)


def measured_cop_x(pressure: np.ndarray) -> np.ndarray:
    """Mat-x of the pressure-weighted centre per frame, (n, 40, 20) -> (n,) m (NaN if empty)."""
    rows = (np.arange(pressure.shape[1]) + 0.5) * CELL_PITCH_M
    load = pressure.sum(axis=(1, 2))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(load > 0, pressure.sum(axis=2) @ rows / load, np.nan)


def from_front_edge(mat_x: np.ndarray) -> np.ndarray:
    """Mat x (from the mat's rear edge) -> distance from the seat's front edge (seed 000 Fig. 3)."""
    return PAD_LENGTH_M - (np.asarray(mat_x) + MAT_X_OFFSET_M)


def _plot_pressure(series: ReportSeries, path: Path) -> None:
    fig, axes = plt.subplots(1, 4, figsize=(10, 5), constrained_layout=True)
    maps = [
        (f"{kind} {side}", src[side].mean(axis=0))
        for side in SIDES
        for kind, src in (("measured", series.measured_pressure), ("estimated", series.estimated_pressure))
    ]
    vmax = max(float(np.nanmax(m)) for _, m in maps) / 1000.0 or 1.0
    extent = (0, 20 * CELL_PITCH_M * 100, 0, MAT_LENGTH_M * 100)  # cm; rear edge at the bottom
    for ax, (name, m) in zip(axes, maps):
        im = ax.imshow(m / 1000.0, origin="lower", extent=extent, vmin=0, vmax=vmax, cmap="viridis")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("lateral → medial (cm)")
    axes[0].set_ylabel("rear → front (cm)")
    fig.colorbar(im, ax=axes, label="pressure (kPa), time mean", shrink=0.8)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _plot_cop_support(series: ReportSeries, path: Path) -> None:
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5), sharex=True, constrained_layout=True)
    for side in SIDES:
        a1.plot(series.t, from_front_edge(series.measured_cop_x[side]) * 100, "--", label=f"measured {side}")
        a1.plot(series.t, from_front_edge(series.estimated_cop_x[side]) * 100, label=f"estimated {side}")
    a1.set_ylabel("CoP from front edge (cm)")
    a1.legend(fontsize=8)
    a2.plot(series.t, series.support_pct)
    a2.set_ylabel("exo support (% BW)")
    a2.set_xlabel("time (s)")
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _plot_lines(t: np.ndarray, values: np.ndarray, names: list[str], ylabel: str, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(8, 4), constrained_layout=True)
    for k, name in enumerate(names):
        ax.plot(t, values[:, k], label=name)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=7, ncol=2)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _leg_subset(names: list[str], wanted: tuple[str, ...]) -> list[int]:
    return [k for k, n in enumerate(names) if any(n.startswith(w) for w in wanted)]


def write_report(series: ReportSeries, out_dir: Path) -> Path:
    """Write report.html and its PNGs into `out_dir`; returns the HTML path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    _plot_pressure(series, out_dir / "pressure_maps.png")
    _plot_cop_support(series, out_dir / "cop_support.png")
    joints = _leg_subset(series.joint_names, ("hip_flexion", "knee_flexion", "ankle_dorsiflexion", "lumbar"))
    _plot_lines(series.t, series.joint_moments[:, joints], [series.joint_names[k] for k in joints],
                "net joint moment (N·m, flexion/dorsiflexion +)", out_dir / "joint_moments.png")
    # Physiological muscles only: the contact muscles are summarised in the table.
    muscles = [k for k, n in enumerate(series.muscle_names) if not n.endswith("_mtg")]
    _plot_lines(series.t, series.activations[:, muscles], [series.muscle_names[k] for k in muscles],
                "activation (0-1)", out_dir / "activations.png")
    rows = "".join(
        f"<tr><td>{html.escape(str(k))}</td><td><pre>{html.escape(json.dumps(v, indent=1, default=str))}</pre></td></tr>"
        for k, v in series.summary.items()
    )
    page = f"""<!doctype html><html><head><meta charset="utf-8"><title>{html.escape(series.title)}</title>
<style>body{{font-family:sans-serif;max-width:1000px;margin:auto}} td{{vertical-align:top;padding:2px 8px}}</style>
</head><body><h1>{html.escape(series.title)}</h1>
<p>{len(series.t)} frames over {float(series.t[-1] - series.t[0]) if len(series.t) else 0:.2f} s.
Mean exoskeleton support {np.nanmean(series.support_pct):.1f} % of body weight.</p>
<h2>Pressure maps: measured beside estimated</h2><img src="pressure_maps.png">
<h2>Centre of pressure and support</h2><img src="cop_support.png">
<h2>Net joint moments</h2><img src="joint_moments.png">
<h2>Muscle activations</h2><img src="activations.png">
<h2>Summary</h2><table>{rows}</table></body></html>"""
    path = out_dir / "report.html"
    path.write_text(page)
    return path


# ------------------------------------------------------------------ the sweep's figures (seed 000)

_GRADIENT_STYLE = {(1.0, 1.0): "tab:blue", (0.9, 1.1): "tab:orange", (0.8, 1.2): "tab:green"}
_CONDITION_STYLE = {"low": "-", "comfort": "--", "high": ":"}


def plot_sweep_pressure(measured: dict[str, np.ndarray], estimated: dict[str, dict[float, np.ndarray]],
                        shown_s0: tuple[float, ...], path: Path) -> Path:
    """Seed 000 Fig. 2: empirical and virtual left-leg maps, the rear edge in the top row."""
    conditions = list(measured)
    fig, axes = plt.subplots(len(conditions), 1 + len(shown_s0), figsize=(2 * (1 + len(shown_s0)), 3.6 * len(conditions)),
                             squeeze=False, constrained_layout=True)
    im = None
    for r, cond in enumerate(conditions):
        panels = [("empirical", measured[cond])] + [(f"S0 = {s:g} N", estimated[cond][s]) for s in shown_s0]
        for c, (title, image) in enumerate(panels):
            ax = axes[r, c]
            im = ax.imshow(image / 1e4, origin="upper", vmin=0, vmax=2.5, cmap="jet", aspect="auto")
            ax.set_title(f"{cond}: {title}", fontsize=8)
            ax.set_xticks([])
            ax.set_yticks([0, 39], ["rear", "front"], fontsize=7)
    fig.colorbar(im, ax=axes, label="pressure (N/cm²); 2 N/cm² discomfort threshold", shrink=0.6)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_support_cop(rows, measured: dict[str, tuple[float, float]], path: Path) -> Path:
    """Seed 000 Fig. 3: exo support vs CoP from the front edge, S0 in the callouts."""
    conditions = sorted({r.condition for r in rows}, key=lambda c: list(_CONDITION_STYLE).index(c)
                        if c in _CONDITION_STYLE else 9)
    fig, axes = plt.subplots(1, len(conditions), figsize=(5 * len(conditions), 4.2), squeeze=False,
                             constrained_layout=True)
    for ax, cond in zip(axes[0], conditions):
        for gradient, color in _GRADIENT_STYLE.items():
            curve = sorted((r for r in rows if r.condition == cond and (r.c1, r.c2) == gradient), key=lambda r: r.S0)
            if not curve:
                continue
            x = [r.cop_from_front_m * 100 for r in curve]
            y = [r.support_pct for r in curve]
            ax.plot(x, y, "o-", color=color, ms=3, label=f"c1={gradient[0]:g}, c2={gradient[1]:g}")
            for r in curve[:: max(1, len(curve) // 6)]:
                ax.annotate(f"{r.S0:g}", (r.cop_from_front_m * 100, r.support_pct), fontsize=6,
                            textcoords="offset points", xytext=(3, 3), color=color)
        if cond in measured:
            cop, support = measured[cond]
            ax.plot([cop * 100], [support], "k*", ms=12, label="empirical")
        ax.set_title(f"{cond} seat")
        ax.set_xlabel("CoP from the front edge of the seat (cm)")
        ax.set_ylabel("exoskeleton support (% body weight)")
        ax.legend(fontsize=7)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_moments_activations(rows, path: Path) -> Path:
    """Seed 000 Fig. 4: knee and ankle moments, vastus lateralis and gastrocnemius activation vs S0."""
    panels = (("knee_moment_nm", "knee extension moment (N·m)"), ("ankle_moment_nm", "ankle plantarflexion moment (N·m)"),
              ("vastus_lateralis_act", "vastus lateralis activation"), ("gastrocnemius_act", "gastrocnemius activation"))
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), constrained_layout=True)
    for ax, (column, label) in zip(axes.flat, panels):
        for cond, style in _CONDITION_STYLE.items():
            for gradient, color in _GRADIENT_STYLE.items():
                curve = sorted((r for r in rows if r.condition == cond and (r.c1, r.c2) == gradient), key=lambda r: r.S0)
                if curve:
                    ax.plot([r.S0 for r in curve], [getattr(r, column) for r in curve], style, color=color,
                            label=f"{cond}, c1={gradient[0]:g} c2={gradient[1]:g}")
        ax.set_xscale("log")
        ax.set_xlabel("contact-muscle strength S0 (N)")
        ax.set_ylabel(label)
    axes[0, 0].legend(fontsize=6, ncol=1)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
