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
