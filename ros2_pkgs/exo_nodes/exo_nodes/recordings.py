"""Recordings as numpy: the one place the ROS-aware layer decodes a recording for the offline
studies (`exo offline`, `exo diagnose`, `exo sweep`, `exo compare`, `exo fit-report`), and the
offline fit of its markers.

Decoding is from raw CDR (exo_msgs_py.marker_cdr / stamped_cdr, no rclpy message objects:
~5x faster than decoding messages); markers are checked as the fitter node checks them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exo_core.diagnosis.channels import PlateChannel, RecordedChannels
from exo_core.kinematics.fit_session import OfflineFit, SessionSettings, fit_offline
from exo_core.kinematics.scaling import scaler_for
from exo_core.models.chair import LegLengths
from exo_core.models.human import HumanModel
from exo_core.studies.sweep import RecordingStreams
from exo_core.subject import subject_from_info
from exo_msgs_py import topics
from exo_msgs_py.marker_cdr import markers_from_cdr
from exo_msgs_py.mcap_io import BagReader, InvalidRecording
from exo_msgs_py.stamped_cdr import image_from_cdr, wrench_stamped_from_cdr
from exo_msgs_py.validate import StampGuard, validate_markers
from exo_nodes.kinematic_fitter import session_for

NS_PER_S = 1_000_000_000


def read_chair_recording(path: Path) -> tuple["RecordingStreams", "RecordedChannels"]:
    """(RecordingStreams, RecordedChannels) of a chairless-chair recording, from raw CDR:
    markers, mats, both plates' wrenches, the exo encoders and the info's leg lengths."""
    reader = BagReader(path)
    info = reader.info or {}
    # The nodes' rule (subject_from_info): a built-in subject keeps its segment proportions
    # (S4's longer trunk, trunk_length_factor 1.08); a plain Subject here had fitted S4's
    # recordings offline with another body than the live graph (the fits differed by up to
    # 0.2 rad, the quiet hip moment's sd by 0.4 N m, which looked like live-only noise).
    subject = subject_from_info({"subject": {"id": "?", **(info.get("subject") or {})}})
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
        leg_lengths=LegLengths.from_info(info) if "exo" in info else LegLengths(),
        plates={n: (np.array([t for t, _, _ in v], dtype=np.int64),
                    np.array([(*f, *m) for _, f, m in v], dtype=float).reshape(-1, 6))
                for n, v in plates.items() if v},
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


def read_recording(path: Path) -> RecordingStreams:
    """The estimator's inputs of a chairless-chair recording (read_chair_recording's first half)."""
    return read_chair_recording(path)[0]


@dataclass(frozen=True)
class MarkerRecording:
    info: dict
    frames: list[tuple[int, tuple[str, ...], np.ndarray]]  # (stamp ns, labels, positions)


def read_markers(path: Path, seconds: float | None = None) -> MarkerRecording:
    """The checked marker frames of a recording (stamps strictly increasing, as the node)."""
    reader = BagReader(path)
    guard = StampGuard()
    frames = []
    for message in reader.messages(topics=[topics.MARKERS]):
        checked = validate_markers(topics.MARKERS, markers_from_cdr(message.data))
        if checked.stamp_ns is None or not guard.check(topics.MARKERS, checked.stamp_ns).accepted:
            continue
        if seconds is not None and frames and checked.stamp_ns - frames[0][0] > seconds * NS_PER_S:
            break
        frames.append((checked.stamp_ns, tuple(checked.value.labels), checked.value.positions))
    if not frames:
        raise InvalidRecording(path, f"no {topics.MARKERS} frame")
    return MarkerRecording(dict(reader.info or {}), frames)


def fit_recording(path: Path, seconds: float | None = None, settings: SessionSettings | None = None,
                  scale: bool | None = None) -> tuple[HumanModel, MarkerRecording, OfflineFit]:
    """Fit a recording; `scale` overrides config `scaling.enabled`. The human model returned is
    the one fitted with (the scaled one when scaling was on)."""
    recording = read_markers(path, seconds)
    return fit_markers(recording, settings, scale)


def fit_markers(recording: MarkerRecording, settings: SessionSettings | None = None, scale: bool | None = None
                ) -> tuple[HumanModel, MarkerRecording, OfflineFit]:
    """fit_recording on frames already read (the recording's info picks model and plates)."""
    settings = settings or SessionSettings.load()
    human, session = session_for(recording.info, settings)
    fit = fit_offline(human.model, human.q_neutral(), session.window, recording.frames,
                      session.plates.layout if session.plates is not None else None, settings,
                      scaler_for(human.subject, settings.scaling, scale))
    return (fit.scaled.human if fit.scaled is not None else human), recording, fit
