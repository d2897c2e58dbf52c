"""`exo offline RECORDING --out OUT.mcap`: the graph's fitter and estimator without ROS transport.

Decoding and writing live here (the ROS-aware layer); the work is exo_core.studies.offline.
The recording is decoded from raw CDR (exo_msgs_py.marker_cdr / stamped_cdr, no rclpy message
objects), the outputs are the chair graph's topics (exo_nodes.pipelines.chair_pipeline records
them) converted by exo_msgs_py.convert and written by BagWriter, each with log time = its
stamp. OUT.summary.json gives counts, stage times and `realtime_factor`: recorded seconds per
wall second of decode + fit + pairing + estimation + writing (start-up, i.e. imports and the
model build, excluded).
"""

from __future__ import annotations

import json
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Iterable, Optional

import numpy as np
import typer

from exo_nodes.cli.app import app


def _progress(items: Iterable, description: str) -> Iterable:
    from tqdm import tqdm

    return tqdm(items, desc=description, file=sys.stderr, leave=False, disable=not sys.stderr.isatty())


def read_recording_fast(path: Path):
    """(RecordingStreams, RecordedChannels) of a chairless-chair recording, from raw CDR."""
    from exo_core.diagnosis.channels import PlateChannel, RecordedChannels
    from exo_core.studies.sweep import RecordingStreams
    from exo_core.subject import Subject
    from exo_msgs_py import topics
    from exo_msgs_py.marker_cdr import markers_from_cdr
    from exo_msgs_py.mcap_io import BagReader
    from exo_msgs_py.stamped_cdr import image_from_cdr, wrench_stamped_from_cdr

    reader = BagReader(path)
    info = reader.info or {}
    s = info.get("subject") or {}
    subject = Subject(str(s.get("id", "?")), float(s["mass"]), float(s["height"]), str(s.get("sex", "male")))
    calibration = info.get("calibration") or {"start": 0.0, "end": 2.0}
    origins = {n: np.asarray(p["origin"], float) for n, p in (info.get("force_plates") or {}).items()}
    markers, mats = [], {"right": [], "left": []}
    plates: dict[str, list] = {}
    encoders: list = []
    mat_topics = {topics.MAT_RIGHT: "right", topics.MAT_LEFT: "left"}
    plate_topics = {topics.force_plate_topic(n): n for n in ("feet", "exo")}
    wanted = [topics.MARKERS, *mat_topics, *plate_topics, topics.EXO_JOINTS]
    for message in reader.messages([t for t in wanted if t in reader.topics]):
        topic, stamp = message.topic, message.log_time_ns
        if topic == topics.MARKERS:
            frame = markers_from_cdr(message.data)
            if frame.labels:
                markers.append((stamp, tuple(frame.labels), frame.positions))
        elif topic in mat_topics:
            image = image_from_cdr(message.data)
            dtype = ">f4" if image.is_bigendian else "<f4"
            mats[mat_topics[topic]].append((stamp, np.frombuffer(image.data, dtype).reshape(image.height, image.width)))
        elif topic in plate_topics:
            w = wrench_stamped_from_cdr(message.data).wrench
            plates.setdefault(plate_topics[topic], []).append(
                (stamp, (w.force.x, w.force.y, w.force.z), (w.torque.x, w.torque.y, w.torque.z)))
        else:
            msg = message.decode()
            encoders.append((stamp, tuple(msg.name), np.asarray(msg.position, float)))
    feet = plates.get("feet", [])
    streams = RecordingStreams(
        condition=str(info.get("condition", path.stem)),
        subject=subject,
        calibration_s=(float(calibration["start"]), float(calibration["end"])),
        plate_origins=origins,
        marker_frames=markers,
        mat_stamps={k: np.array([t for t, _ in v], dtype=np.int64) for k, v in mats.items() if v},
        mats={k: np.array([m for _, m in v], dtype=float) for k, v in mats.items() if v},
        feet_stamps=np.array([t for t, _, _ in feet], dtype=np.int64),
        feet_force=np.array([f for _, f, _ in feet], dtype=float).reshape(-1, 3),
    )
    channels = RecordedChannels(
        plates={n: PlateChannel(np.array([t for t, _, _ in v], dtype=np.int64), np.array([f for _, f, _ in v]),
                                np.array([m for _, _, m in v])) for n, v in plates.items()},
        encoder_stamps_ns=np.array([t for t, _, _ in encoders], dtype=np.int64),
        encoder_names=encoders[0][1] if encoders else (),
        encoder_positions=np.array([p for _, _, p in encoders]) if encoders else np.zeros((0, 0)),
        info=info,
    )
    return streams, channels


def output_messages(run) -> Iterable[tuple[str, object, int]]:
    """(topic, message, log time) of every output of an OfflineRun, in the chair graph's topics
    and contents: the fitter's 100 Hz kinematics and fitted markers, then per estimate the
    interface estimator's messages (exo_nodes.interface_estimator publishes the same fields)."""
    from exo_msgs_py import convert, topics
    from exo_msgs_py.marker_cdr import markers_to_cdr

    human = run.human
    fit = run.fit
    for k, stamp in enumerate(fit.stamps_ns):
        stamp = int(stamp)
        q, v = fit.q[k], fit.v[k]
        angles = [float(q[human.idx_q[n]]) for n in human.joint_names]
        rates = [float(v[human.idx_v[n]]) for n in human.joint_names]
        yield topics.HUMAN_JOINTS_FITTED, convert.joint_state_to_msg(human.joint_names, angles, rates, stamp_ns=stamp), stamp
        result = fit.results[k]
        yield topics.MARKERS_FITTED, markers_to_cdr(list(result.labels), result.virtual, stamp), stamp
    by_stamp = {f.stamp_ns: f for f in run.inputs}
    for e in run.estimates:
        stamp = e.stamp_ns
        for side, pad in e.pads.items():
            mat = f"pressure_mat_{side}"
            yield topics.cop_topic(side), convert.point_to_msg(pad.cop, stamp, mat), stamp
            yield topics.pressure_topic(side), convert.image_to_msg(pad.pressure, stamp, mat), stamp
            yield (topics.wrench_topic(side), convert.wrench_to_msg(pad.wrench.force, pad.wrench.moment, stamp, "world"),
                   stamp)
        yield topics.EXO_SUPPORT, convert.wrench_to_msg(e.support.force, e.support.moment, stamp, "world"), stamp
        yield (topics.MUSCLES, convert.joint_state_to_msg(e.muscle_names, e.activations, None, e.muscle_forces, stamp),
               stamp)
        frame = by_stamp[stamp]
        q = [frame.q[human.idx_q[n]] for n in e.joint_names]
        v = [frame.v[human.idx_v[n]] for n in e.joint_names]
        yield topics.HUMAN_JOINTS, convert.joint_state_to_msg(e.joint_names, q, v, e.joint_moments, stamp), stamp


def write_outputs(run, out: Path, summary_values: dict[str, str]) -> int:
    """Every output message, then one summary /diagnostics at the last stamp; returns the count."""
    from exo_msgs_py import convert, topics
    from exo_msgs_py.mcap_io import BagWriter

    out.parent.mkdir(parents=True, exist_ok=True)
    last = int(run.fit.stamps_ns[-1]) if len(run.fit.stamps_ns) else 0
    written = 0
    with BagWriter(out, background_flush=False) as writer:
        for topic, msg, stamp in output_messages(run):
            if isinstance(msg, bytes):
                writer.write_raw(topic, topics.type_of(topic), msg, stamp)
            else:
                writer.write(topic, msg, stamp)
            written += 1
        status = convert.node_status("offline", summary_values, message="end of stream")
        writer.write(topics.DIAGNOSTICS, convert.diagnostics_to_msg([status], last), last)
    return written + 1


def offline_summary(run, decode_s: float, write_s: float, messages: int, recording: Path, out: Path) -> dict:
    work_s = decode_s + run.seconds["fit"] + run.seconds["pair"] + run.seconds["estimate"] + write_s
    return {
        "recording": str(recording), "out": str(out), "messages_written": messages,
        "marker_frames_fitted": int(len(run.fit.stamps_ns)), "frames_paired": len(run.inputs),
        "frames_estimated": len(run.estimates), "not_paired": dict(run.skipped), "not_estimated": dict(run.failed),
        "solver_status": dict(Counter(e.diagnostics.status for e in run.estimates)),
        "duration_s": round(run.duration_s, 3),
        "seconds": {"decode": round(decode_s, 3), **{k: round(v, 3) for k, v in run.seconds.items()},
                    "write": round(write_s, 3)},
        "realtime_factor": round(run.duration_s / work_s, 3) if work_s > 0 else None,
        "realtime_factor_definition": "duration_s / (decode + fit + pair + estimate + write); start-up excluded",
    }


@app.command("offline")
def offline_command(
    recording: Path = typer.Argument(..., help="Chairless-chair recording (CONTRACT.md)."),
    out: Path = typer.Option(..., "--out", help="Output MCAP (the chair graph's topics); OUT.summary.json beside it."),
    overlay: Optional[Path] = typer.Option(None, "--overlay", help="Config overlay from `exo diagnose --write-overlay`."),
) -> None:
    """Run the fitter (offline pass) and the interface estimator over the whole recording in
    one process, write the graph's output topics and a summary with the realtime factor."""
    from exo_core.studies.offline import run_offline

    if not recording.is_file():
        raise typer.BadParameter(f"no recording at {recording}", param_hint="RECORDING")
    t0 = time.perf_counter()
    streams, _channels = read_recording_fast(recording)
    decode_s = time.perf_counter() - t0
    human = contact = None
    if overlay is not None:
        from exo_core.diagnosis.overlay import apply_overlay, contact_for, load_overlay

        loaded = load_overlay(overlay)
        streams, human = apply_overlay(loaded, streams)
        contact = contact_for(loaded)
    run = run_offline(streams, human=human, progress=_progress, contact=contact)
    t1 = time.perf_counter()
    messages = write_outputs(run, out, {"frames_estimated": str(len(run.estimates)),
                                        **{f"drop:{k}": str(n) for k, n in (run.skipped + run.failed).items()}})
    write_s = time.perf_counter() - t1
    summary = offline_summary(run, decode_s, write_s, messages, recording, out)
    summary["overlay"] = str(overlay) if overlay else None
    summary_path = out.with_suffix(".summary.json")
    summary_path.write_text(json.dumps(summary, indent=2) + "\n")
    typer.echo(json.dumps(summary))
