"""Figures of the seed 001 device models: Fig. 3 (passive hip), Table 2 (beam), MTG curves.

Run `python -m exo_core.devices.figures [--out docs/figures]`; it writes
fig3_passive_hip.png, table2_beam.png, table2.txt and mtg_curves.png, and prints Table 2.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no display
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from exo_core.config import load  # noqa: E402
from exo_core.devices import beam, mtg, passive_hip  # noqa: E402

DPI = 90


@dataclass(frozen=True)
class Sweep:
    """One Fig. 3 panel: a parameter varied around the prototype."""

    field: str
    title: str
    values: tuple[float, ...]
    unit_scale: float  # to the label unit
    unit: str


# Fig. 3's panels vary P, B, C and R around the prototype (the middle line); the spreads are
# ours (the paper's figure legend values are not in the text).
FIG3_SWEEPS: tuple[Sweep, ...] = (
    Sweep("pretension", "spring pretension P", (0.10, 0.20, 0.30, 0.40, 0.50), 100.0, "%"),
    Sweep("lever_arm", "lever arm B", (0.006, 0.008, 0.010, 0.012, 0.014), 1e3, "mm"),
    Sweep("roller_distance", "roller distance C", (0.024, 0.027, 0.030, 0.033, 0.036), 1e3, "mm"),
    Sweep("profile_radius", "profile radius R", (0.005, 0.00625, 0.0075, 0.00875, 0.010), 1e3,
          "mm"),
)


def fig3(out: Path) -> Path:
    """Torque-angle curves of the passive hip element, four panels as seed 001 Fig. 3."""
    proto = passive_hip.PassiveHipParameters.prototype()
    alpha = np.deg2rad(np.linspace(-30.0, 120.0, 301))
    fig, axes = plt.subplots(2, 2, figsize=(8.0, 6.0), sharex=True, sharey=True)
    for ax, sweep in zip(axes.flat, FIG3_SWEEPS):
        colours = plt.cm.viridis(np.linspace(0.0, 0.9, len(sweep.values)))
        for value, colour in zip(sweep.values, colours):
            p = proto.with_(**{sweep.field: value})
            is_proto = np.isclose(value, getattr(proto, sweep.field))
            label = f"{value * sweep.unit_scale:g} {sweep.unit}" + (" (O)" if is_proto else "")
            ax.plot(np.rad2deg(alpha), passive_hip.torque(alpha, p), color=colour,
                    lw=2.4 if is_proto else 1.2, label=label)
        ax.set_title(sweep.title, fontsize=10)
        ax.legend(fontsize=7, loc="upper left")
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("exo hip flexion alpha [deg]")
    for ax in axes[:, 0]:
        ax.set_ylabel("PH torque [N m]")
    fig.suptitle(f"Passive hip element, eqs. (6)-(7); S = {proto.stiffness / 1e3:g} kN/m, "
                 f"P as % of {proto.spring_travel * 1e3:g} mm travel", fontsize=10)
    fig.tight_layout()
    return _save(fig, out / "fig3_passive_hip.png")


def table2(out: Path) -> tuple[Path, str]:
    """Table 2: force deviation of the polynomial beam vs the elastica, ours vs the paper."""
    block = load("spinal_exo", ("beam",))["beam"]
    params = beam.BeamParameters.from_mapping(block)
    paper = block["table2_paper"]
    start, stop, step = block["table2_sweep_deg"]
    degrees = np.arange(start, stop + step, step)
    stats = beam.force_deviation(range(3, 10), params, degrees=degrees)
    text = _table2_text(stats, paper, params, degrees)
    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    orders = [s.order for s in stats]
    ax.errorbar(orders, [s.mean for s in stats], yerr=[s.std for s in stats], fmt="o-",
                capsize=3, label="this model: mean [std]")
    ax.errorbar(np.array(paper["orders"]) + 0.15, paper["mean"], yerr=paper["std"], fmt="s--",
                capsize=3, label="seed 001 Table 2")
    ax.set_yscale("log")
    ax.set_xlabel("polynomial order N")
    ax.set_ylabel("|F_poly - F_elastica| [N]")
    ax.set_title(f"Table 2: alpha = 90 deg, L = 0.4 m at x = {start}..{stop} deg; "
                 f"EI = {params.bending_stiffness:.3g} N m^2", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    (out / "table2.txt").write_text(text)
    return _save(fig, out / "table2_beam.png"), text


def _table2_text(stats: list[beam.DeviationStats], paper: dict, params: beam.BeamParameters,
                 degrees: np.ndarray) -> str:
    lines = [f"Table 2 (seed 001): |F_poly - F_elastica| [N], alpha = 90 deg, "
             f"x = {degrees[0]}..{degrees[-1]} deg step {degrees[1] - degrees[0]}, "
             f"E = {params.youngs_modulus / 1e9:g} GPa, r = {params.radius * 1e3:g} mm",
             f"{'N':>3} {'ours mean [std]':>20} {'paper mean [std]':>20} {'worst':>8} converged"]
    for s, m, sd in zip(stats, paper["mean"], paper["std"]):
        lines.append(f"{s.order:>3} {f'{s.mean:.3g} [{s.std:.3g}]':>20} {f'{m:g} [{sd:g}]':>20}"
                     f" {s.worst:8.3g} {s.all_converged}")
    return "\n".join(lines) + "\n"


def mtg_curves(out: Path) -> Path:
    """f^A, f^P against joint angle and f^V against velocity for every MTG of the config."""
    mtgs = mtg.load_mtgs()
    q = np.deg2rad(np.linspace(-60.0, 160.0, 441))
    fig, axes = plt.subplots(1, 3, figsize=(11.0, 3.6))
    for name, p in mtgs.items():
        (line,) = axes[0].plot(np.rad2deg(q), mtg.active_torque_angle(q, p), label=name)
        axes[1].plot(np.rad2deg(q), mtg.passive_torque_angle(q, p), color=line.get_color())
        u = np.linspace(-1.2, 1.2, 241)
        axes[2].plot(u, mtg.torque_velocity(u * p.max_velocity, p), color=line.get_color())
    axes[0].set(xlabel="joint angle [deg] (flexion +)", ylabel="f^A", title="active torque-angle")
    axes[1].set(xlabel="joint angle [deg] (flexion +)", ylabel="f^P", ylim=(0, 2),
                title="passive torque-angle")
    axes[2].set(xlabel="omega / omega_max (concentric +)", ylabel="f^V", title="torque-velocity")
    axes[0].legend(fontsize=7)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return _save(fig, out / "mtg_curves.png")


def _save(fig: plt.Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=Path("docs/figures"))
    args = parser.parse_args(argv)
    print(fig3(args.out))
    path, text = table2(args.out)
    print(path)
    print(text, end="")
    print(mtg_curves(args.out))


if __name__ == "__main__":
    main()
