"""`exo demo --out DIR` (what `make demo` runs): the bundled comfort-height recording through
player -> kinematic_fitter -> interface_estimator -> recorder, then the run's report.

DIR then holds `demo.mcap` (the outputs of CONTRACT.md the chair scenario has), its
`demo.summary.json` (the recorder's run summary: messages in and out, drops by node, topic and
reason), the node logs, and `report.html` with its PNG plots (measured beside estimated
pressure maps, CoP and support over time, joint moments, activations).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import numpy as np
import typer

from exo_nodes.cli.app import app

DEFAULT_BAGS = Path("bags")


def _error(message: str, code: int = 2) -> typer.Exit:
    typer.echo(f"error: {message}", err=True)
    return typer.Exit(code=code)


# ----------------------------------------------------------------------------- the report

def report_series(recording: Path, out_mcap: Path, summary: dict):
    """exo_core.studies.report.ReportSeries from the input recording (measured mats) and the output."""
    from exo_core.studies.report import ReportSeries, measured_cop_x
    from exo_msgs_py import convert, topics
    from exo_msgs_py.mcap_io import BagReader

    measured = {s: {} for s in ("right", "left")}
    for message in BagReader(recording).messages([topics.MAT_RIGHT, topics.MAT_LEFT]):
        side = "right" if message.topic == topics.MAT_RIGHT else "left"
        measured[side][message.log_time_ns] = convert.image_from_msg(message.decode())
    if not measured["left"]:
        measured["left"] = measured["right"]
    estimated = {s: {} for s in ("right", "left")}
    cop = {s: {} for s in ("right", "left")}
    joints, muscles, support = {}, {}, {}
    joint_names: list[str] = []
    muscle_names: list[str] = []
    for message in BagReader(out_mcap, require_info=False).messages():
        t, msg = message.log_time_ns, message.decode()
        for side in ("right", "left"):
            if message.topic == topics.pressure_topic(side):
                estimated[side][t] = convert.image_from_msg(msg)
            elif message.topic == topics.cop_topic(side):
                cop[side][t] = convert.point_from_msg(msg)[0]
        if message.topic == topics.HUMAN_JOINTS and len(msg.effort):
            state = convert.joint_state_from_msg(msg)
            joint_names, joints[t] = state.names, state.effort
        elif message.topic == topics.MUSCLES:
            state = convert.joint_state_from_msg(msg)
            muscle_names, muscles[t] = state.names, state.position
        elif message.topic == topics.DIAGNOSTICS:
            for status in convert.diagnostics_from_msg(msg):
                if status.name == "interface_estimator" and "frame_support_pct" in status.values:
                    support[t] = float(status.values["frame_support_pct"])
    stamps = sorted(set(estimated["right"]) & set(joints) & set(muscles))
    if not stamps:
        raise ValueError(f"{out_mcap}: no estimated frames to report")
    t0 = stamps[0]
    mats = {s: np.array([measured[s][k] for k in sorted(measured[s])]) for s in measured}
    mat_t = {s: np.array(sorted(measured[s])) for s in measured}
    # The measured CoP at each estimated stamp (the frames were estimated from those images).
    nearest = {s: np.searchsorted(mat_t[s], stamps).clip(0, len(mat_t[s]) - 1) for s in measured}
    return ReportSeries(
        title=f"Interface-force estimate: {recording.name}",
        t=(np.array(stamps) - t0) * 1e-9,
        measured_pressure={s: mats[s][nearest[s]] for s in measured},
        estimated_pressure={s: np.array([estimated[s][k] for k in stamps]) for s in estimated},
        measured_cop_x={s: measured_cop_x(mats[s][nearest[s]]) for s in measured},
        estimated_cop_x={s: np.array([cop[s].get(k, np.nan) for k in stamps]) for s in cop},
        support_pct=np.array([support.get(k, np.nan) for k in stamps]),
        joint_names=list(joint_names),
        joint_moments=np.array([joints[k] for k in stamps]),
        muscle_names=list(muscle_names),
        activations=np.array([muscles[k] for k in stamps]),
        summary={"run summary": {k: summary[k] for k in ("messages_in", "messages_out", "lost", "dropped",
                                                           "wall_time_s", "realtime_factor") if k in summary}},
    )


@app.command("demo")
def demo_command(
    out: Path = typer.Option(Path("out"), "--out", help="Folder for the output MCAP, its summary and the report."),
    bags: Path = typer.Option(DEFAULT_BAGS, "--bags", help="Folder with the bundled recordings."),
    recording: Optional[Path] = typer.Option(None, "--recording", help="Another chair recording instead."),
    in_process: bool = typer.Option(False, "--in-process", help="All nodes in this process, one executor."),
) -> None:
    """The comfort-height recording through the node graph; writes OUT/demo.mcap, its summary and report.html."""
    from exo_core.studies.report import write_report
    from exo_nodes.pipelines import bundled_recording, run_pipeline
    from exo_msgs_py.mcap_io import InvalidRecording
    from exo_nodes.graph import GraphError

    try:
        source = recording or bundled_recording(bags)
    except FileNotFoundError as err:
        raise _error(str(err)) from err
    if not source.is_file():
        raise _error(f"{source}: no such recording file")
    out.mkdir(parents=True, exist_ok=True)
    out_mcap = out / "demo.mcap"
    typer.echo(f"replaying {source} through player -> kinematic_fitter -> interface_estimator -> recorder ...")
    try:
        result = run_pipeline(source, out_mcap, in_process=in_process)
    except (InvalidRecording, GraphError) as err:
        raise _error(str(err), code=1) from err
    if not result.summary_path.exists():
        raise _error(f"the graph stopped without a summary (exit codes {result.exit_codes}); logs in {out}", code=1)
    summary = result.summary()
    html = write_report(report_series(source, out_mcap, summary), out)
    typer.echo(json.dumps({k: summary[k] for k in ("messages_out", "lost", "realtime_factor")}))
    typer.echo(f"{out_mcap}, {result.summary_path}, {html}")
    if not result.ok:
        raise typer.Exit(code=1)
