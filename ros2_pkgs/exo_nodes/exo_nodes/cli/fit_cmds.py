"""`exo fit-report BAG` and `exo bench fit BAG`: the kinematic fitting on a recording.

Both read `/mocap/markers` through exo_msgs_py (decoded and checked as the node does) and run
exo_core.kinematics.fit_session.fit_offline: calibration from the static window, refinement, fits of
every frame with the final layout.

`exo fit-report --scale` scales the model's segment lengths from the static trial first
(exo_core.kinematics.scaling; config/fitting.yaml `scaling`, off by default) and reports the factors;
`--out-dir DIR` writes the URDF of the model it fitted with (`human_<id>.urdf`, or
`human_<id>_scaled.urdf` when scaled) and the report as `fit_report.json`.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Optional

import numpy as np
import typer

from exo_core.studies.bench_fit import bench_fit
from exo_core.kinematics.fit_session import OfflineFit
from exo_core.models.human import HumanModel
from exo_core.kinematics.scaling import ScalingError
from exo_msgs_py.mcap_io import InvalidRecording
from exo_nodes.cli.app import app, bench_app
from exo_nodes.recordings import MarkerRecording, fit_recording

NS_PER_S = 1_000_000_000


def _error(message: str, code: int = 2) -> typer.Exit:
    typer.echo(f"error: {message}", err=True)
    return typer.Exit(code=code)


def marker_residual_rms_mm(fit: OfflineFit) -> float:
    """RMS over every fitted frame and seen body marker of |model marker - recorded| (mm)."""
    residuals = np.concatenate([r.residuals_m for r in fit.results])
    return float(1000.0 * np.sqrt(np.nanmean(residuals**2)))


# ---- Table 1 of seed 001 ------------------------------------------------------------------
def cluster_table(recording: MarkerRecording, fit: OfflineFit) -> list[tuple[str, float, float, float, float, int]]:
    """Per segment: mean and std of the angle (deg) and of the marker distance (cm) between
    the recorded and the fitted clusters, over the frames the cluster was seen in full (its
    markers left out of the fit as outliers count as unseen)."""
    by_stamp = {stamp: (labels, positions) for stamp, labels, positions in recording.frames}
    angles, dists = [], []
    for stamp, result in zip(fit.stamps_ns, fit.results):
        a, d = fit.fitter.cluster_errors(result.q, *by_stamp[int(stamp)], left_out=result.outliers)
        angles.append(a)
        dists.append(d)
    angles, dists = np.degrees(np.array(angles)), 100.0 * np.array(dists)
    rows = []
    for k, segment in enumerate(fit.results[0].cluster_segments):
        seen = np.isfinite(angles[:, k])
        if seen.any():
            rows.append((segment, float(angles[seen, k].mean()), float(angles[seen, k].std()),
                         float(dists[seen, k].mean()), float(dists[seen, k].std()), int(seen.sum())))
    return rows


def truth_path(bag: Path) -> Path:
    return bag.with_name(bag.name[: -len(".mcap")] + ".truth.npz" if bag.name.endswith(".mcap") else bag.name + ".truth.npz")


def joint_rmse(human: HumanModel, fit: OfflineFit, truth: Path, recording: MarkerRecording) -> dict[str, float]:
    """RMS error (deg) per joint against the truth file (time, joint_names, q), matched to the
    fitted frames by time. The lab's truth is sampled at the marker acquisition instants, in s
    after the trial start: its first sample is the recording's first marker frame."""
    data = np.load(truth, allow_pickle=False)
    t_truth = np.asarray(data["time"], dtype=float)
    t_fit = (fit.stamps_ns - recording.frames[0][0]) / NS_PER_S + t_truth[0]
    names = [str(n) for n in data["joint_names"]]
    q_truth = np.asarray(data["q"], dtype=float)
    nearest = np.clip(np.searchsorted(t_truth, t_fit), 1, len(t_truth) - 1)
    nearest -= (t_fit - t_truth[nearest - 1]) < (t_truth[nearest] - t_fit)
    out = {}
    for name in human.joint_names:
        if name not in names:
            continue
        column = names.index(name)
        truth_q = q_truth[nearest, column] if q_truth.shape[1] == len(names) else q_truth[nearest, human.idx_q[name]]
        err = fit.q[:, human.idx_q[name]] - truth_q
        out[name] = float(np.degrees(np.sqrt(np.mean(err**2))))
    return out


def _fit_or_exit(bag: Path, seconds: float | None, scale: bool | None = None):
    """fit_recording(bag, seconds, scale=scale), or one clear line (exit 2) for a missing or
    bad file, or a scaling the configuration cannot do."""
    if not bag.is_file():
        raise _error(f"{bag}: no such recording file")
    try:
        return fit_recording(bag, seconds, scale=scale)
    except (InvalidRecording, ScalingError) as err:
        raise _error(str(err)) from err


@app.command("fit-report")
def fit_report_command(
    bag: Path = typer.Argument(..., help="MCAP recording with /mocap/markers."),
    seconds: Optional[float] = typer.Option(None, "--seconds", help="Only the first this many seconds."),
    as_json: bool = typer.Option(False, "--json", help="Machine-readable output."),
    scale: Optional[bool] = typer.Option(None, "--scale/--no-scale",
                                         help="Scale segment lengths from the static trial (default: config "
                                              "fitting.yaml scaling.enabled)."),
    out_dir: Optional[Path] = typer.Option(None, "--out-dir",
                                           help="Write the fitted model's URDF and fit_report.json here."),
) -> None:
    """Fit BAG and print seed 001 Table 1 (cluster angle and position errors per segment), the
    marker residual, the scale factors (with --scale) and, with BAG.truth.npz beside it, the
    joint-angle RMSE per joint."""
    human, recording, fit = _fit_or_exit(bag, seconds, scale)
    rows = cluster_table(recording, fit)
    truth = truth_path(bag)
    rmse = joint_rmse(human, fit, truth, recording) if truth.is_file() else {}
    report = {
        "frames": len(fit.results),
        "refined_offset_m": None if fit.refinement is None else fit.refinement.offset_m.round(4).tolist(),
        "marker_residual_rms_mm": marker_residual_rms_mm(fit),
        "gap_fill": dataclasses.asdict(fit.gap_fill),
        "scaling": None if fit.scaled is None else fit.scaled.result.to_dict(),
        "clusters": [dict(segment=r[0], angle_deg=r[1], angle_std_deg=r[2], position_cm=r[3],
                          position_std_cm=r[4], frames=r[5]) for r in rows],
        "joint_rmse_deg": rmse,
    }
    if out_dir is not None:
        report["model_urdf"] = str(_write_run_files(out_dir, human, report))
    if as_json:
        typer.echo(json.dumps(report, indent=2))
        return
    typer.echo(f"{bag}: {len(fit.results)} frames fitted (seed 001 eq. (1)); common offset "
               f"{report['refined_offset_m']} m; marker residual RMS {report['marker_residual_rms_mm']:.2f} mm")
    typer.echo(f"gap fill: {fit.gap_fill.summary()}")
    if fit.scaled is not None:
        _echo_scaling(fit.scaled.result)
    if out_dir is not None:
        typer.echo(f"model URDF: {report['model_urdf']}")
    typer.echo(f"{'segment':<14} {'avg. angle error':>17} {'[std]':>7} {'avg. position error':>20} {'[std]':>7}")
    for segment, angle, angle_std, dist, dist_std, _n in rows:
        typer.echo(f"{segment:<14} {angle:>16.2f}° {f'[{angle_std:.2f}]':>7} {dist:>17.2f} cm {f'[{dist_std:.2f}]':>7}")
    if rmse:
        typer.echo(f"joint-angle RMSE against {truth.name} (deg):")
        for name, value in rmse.items():
            typer.echo(f"  {name:<22} {value:6.2f}")
        typer.echo(f"  {'max':<22} {max(rmse.values()):6.2f}")


def _write_run_files(out_dir: Path, human: HumanModel, report: dict) -> Path:
    """The fitted model's URDF (named as its tree) and the report, in `out_dir`."""
    out_dir.mkdir(parents=True, exist_ok=True)
    urdf = human.write_urdf(out_dir / f"{human.tree.name}.urdf")
    (out_dir / "fit_report.json").write_text(json.dumps(dict(report, model_urdf=str(urdf)), indent=2), encoding="utf-8")
    return urdf


def _echo_scaling(result) -> None:
    typer.echo("segment scale factors from the static trial (exo_core.kinematics.scaling):")
    for group, factor in result.factors.items():
        segments = ", ".join(result.groups.get(group, ()))
        typer.echo(f"  {group:<8} {factor:6.3f} +- {result.standard_errors.get(group, float('nan')):.3f}  ({segments})")
    for group, reason in result.not_scaled.items():
        typer.echo(f"  {group:<8} not scaled: {reason}")


@bench_app.command("fit")
def bench_fit_command(
    bag: Path = typer.Argument(..., help="MCAP recording with /mocap/markers."),
    seconds: Optional[float] = typer.Option(20.0, "--seconds", help="Only the first this many seconds."),
    as_json: bool = typer.Option(False, "--json", help="Print the result as JSON."),
) -> None:
    """Per-frame fitting time over BAG (warm start, all markers) against a cold-start baseline."""
    _human, recording, fit = _fit_or_exit(bag, seconds)
    result = bench_fit(fit.fitter, fit.calibration.q_static, [(l, p) for _s, l, p in recording.frames])
    if as_json:
        typer.echo(json.dumps(result.to_dict(), indent=2))
        return
    typer.echo(f"fit: {result.frames} frames, {result.markers} markers: median {result.median_ms:.3f} ms, "
               f"p99 {result.p99_ms:.3f} ms, {result.mean_iterations:.2f} iterations; cold start "
               f"(baseline, {result.baseline_frames} frames) median {result.baseline_median_ms:.3f} ms: "
               f"x{result.ratio:.1f}")


@app.command("fit-bias")
def fit_bias_command(
    cases: list[str] = typer.Argument(..., help="simulated chair trials as CONDITION:SEED:SUBJECT, e.g. comfort:61:S3"),
    variant: Optional[str] = typer.Option(None, help="a lab variant of exo_core.lab.variants (another lab's skin artefacts)"),
) -> None:
    """The fitter's seated and standing joint bias on simulated trials (median fitted - true, deg).

    Each trial is simulated in-process (its truth is read here, never by the estimator), fitted
    offline with config/fitting.yaml as `exo fit-report` does, and reported per joint over quiet
    sitting and the standing calibration window."""
    from exo_core.lab.variants import variant_settings
    from exo_core.studies.fit_bias import bias_line, joint_bias, lab_trial
    from exo_nodes.recordings import fit_markers

    settings = variant_settings(variant) if variant else None
    for case in cases:
        try:
            condition, seed, subject = case.split(":")
            trial = lab_trial(condition, int(seed), subject, settings)
        except (ValueError, KeyError) as exc:
            raise _error(f"{case!r}: expected CONDITION:SEED:SUBJECT with a built-in subject ({exc})")
        human, _recording, fit = fit_markers(MarkerRecording(trial.info, trial.frames))
        for window, row in joint_bias(trial, human, fit).items():
            typer.echo(bias_line(case, variant, window, row))

