"""CONTRACT.md "Bad input" reaching the graph: each case is dropped or repaired by its stated
rule (exo_msgs_py.validate), counted, reported in the run summary and on /diagnostics, and the
graph goes on to the end. The player is the gate (see exo_nodes.player), run with check=full.
"""

from __future__ import annotations

import numpy as np
import pytest
from pathlib import Path

from exo_msgs_py import convert, topics
from exo_msgs_py.marker_cdr import markers_from_cdr, markers_to_cdr
from exo_msgs_py.mcap_io import BagReader, BagWriter
from exo_msgs_py.protocol import PROTOCOL_LABELS, force_plate_frame, mat_frame
from exo_msgs_py.samples import INFO_YAML
from exo_msgs_py.validate import (
    MARKER_UNKNOWN_LABEL_DROPPED,
    NONFINITE_PRESSURE_ZEROED,
    STAMP_BACKWARDS,
    STAMP_REPEATED,
)
from exo_nodes.bench_io import write_recording
from exo_nodes.launcher import Launcher, RunResult, default_graph
from test_graph_helpers import stamps_by_topic, use_graph_env

pytestmark = [pytest.mark.ros, pytest.mark.timeout(120)]
T0 = 1_700_000_000 * 1_000_000_000
MS = 1_000_000
PLATE = topics.force_plate_topic("feet")
# Plate sample k at these milliseconds: index 3 goes backwards, index 5 repeats index 4.
PLATE_MS = [0, 1, 2, 1, 3, 3, 4, 5, 6, 7]
NAN_CELLS = 5  # under validate's 10 % limit: repaired
LABELS = list(PROTOCOL_LABELS[:6])


def _mat(k: int) -> np.ndarray:
    return np.full((40, 20), 1000.0 + k, dtype=np.float32)


def _write_bad_recording(path: Path) -> dict[str, int]:
    """Good frames around one bad frame per rule; returns the messages written per topic."""
    counts: dict[str, int] = {}

    def put(topic: str, msg: object, stamp: int) -> None:
        writer.write(topic, msg, stamp)
        counts[topic] = counts.get(topic, 0) + 1

    with BagWriter(path) as writer:
        put(topics.INFO, convert.string_to_msg(INFO_YAML), T0)
        for k, ms in enumerate(PLATE_MS):
            put(PLATE, convert.wrench_to_msg((0, 0, 700.0 + k), (0, 0, 0), T0 + ms * MS, force_plate_frame("feet")), T0 + ms * MS)
        for k in range(6):
            stamp = T0 + (10 + 17 * k) * MS
            pressure = _mat(k)
            if k == 1:
                pressure.flat[:NAN_CELLS] = np.nan  # repaired: set to 0 Pa
            if k == 3:
                pressure[:] = np.nan  # dropped: more than 10 % non-finite
            msg = convert.image_to_msg(pressure, stamp, mat_frame("right"))
            if k == 4:
                msg.height, msg.data = 41, bytes(msg.data) + bytes(80)  # dropped: wrong size
            put(topics.MAT_RIGHT, msg, stamp)
        for k in range(4):
            stamp = T0 + (10 * k + 5) * MS
            labels = LABELS[:-1] + ["alien_1"] if k == 2 else LABELS  # the alien is dropped
            cdr = markers_to_cdr(labels, np.full((len(labels), 3), 0.1 * k), stamp)
            writer.write_raw(topics.MARKERS, topics.MARKER_ARRAY, cdr, stamp)
            counts[topics.MARKERS] = counts.get(topics.MARKERS, 0) + 1
    return counts


def _run(recording: Path, out: Path, monkeypatch: pytest.MonkeyPatch, **record) -> RunResult:
    env = use_graph_env(monkeypatch)
    specs = default_graph(recording, out, fast=True, check="full", **record)
    result = Launcher(specs, out, env=env).run(in_process=True)
    assert result.ok, result.exit_codes  # the graph ran to its end
    return result


def test_bad_frames_are_dropped_or_repaired_counted_and_reported(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    recording = tmp_path / "bad.mcap"
    written = _write_bad_recording(recording)
    out = tmp_path / "out.mcap"
    wanted = [topics.INFO, PLATE, topics.MAT_RIGHT, topics.MARKERS, topics.DIAGNOSTICS]
    summary = _run(recording, out, monkeypatch, topics=wanted).summary()

    dropped = summary["dropped"]["player"]
    assert dropped[PLATE] == {STAMP_BACKWARDS: 1, STAMP_REPEATED: 1}
    assert dropped[topics.MAT_RIGHT] == {"invalid data": 1, "invalid height x width": 1}
    notes = summary["notes"]["player"]
    assert notes[f"repair:{topics.MAT_RIGHT}:{NONFINITE_PRESSURE_ZEROED}"] == "1"
    assert notes[f"repair:{topics.MARKERS}:{MARKER_UNKNOWN_LABEL_DROPPED}"] == "1"
    assert summary["lost"] == 0

    got = stamps_by_topic(out)
    assert [s for s, _ in got[PLATE]] == [T0 + ms * MS for ms in (0, 1, 2, 3, 4, 5, 6, 7)]
    assert len(got[topics.MAT_RIGHT]) == written[topics.MAT_RIGHT] - 2
    assert len(got[topics.MARKERS]) == written[topics.MARKERS]
    assert summary["topics"][PLATE]["written"] == written[PLATE] - 2

    frames = {m.log_time_ns: m for m in BagReader(out).messages([topics.MAT_RIGHT, topics.MARKERS])}
    repaired_mat = convert.image_from_msg(frames[T0 + 27 * MS].decode())
    assert np.isfinite(repaired_mat).all()
    assert (repaired_mat.flat[:NAN_CELLS] == 0).all() and (repaired_mat.flat[NAN_CELLS:] == 1001).all()
    assert markers_from_cdr(frames[T0 + 25 * MS].data).labels == LABELS[:-1]
    assert markers_from_cdr(frames[T0 + 15 * MS].data).labels == LABELS  # untouched frame

    # The same counters on /diagnostics, as the player last published them.
    statuses = [s for m in BagReader(out).messages([topics.DIAGNOSTICS])
                for s in convert.diagnostics_from_msg(m.decode()) if s.name == "player"]
    assert statuses, "the player published no /diagnostics"
    assert statuses[-1].values[f"drop:{PLATE}:{STAMP_BACKWARDS}"] == "1"


def test_a_truncated_recording_plays_up_to_its_last_complete_chunk(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    whole = tmp_path / "whole.mcap"
    write_recording(whole, duration_s=3.0)
    cut = tmp_path / "cut.mcap"
    data = whole.read_bytes()
    cut.write_bytes(data[: int(len(data) * 0.6)])
    readable = sum(1 for _ in BagReader(cut).messages())
    assert 0 < readable < sum(1 for _ in BagReader(whole).messages())

    out = tmp_path / "out.mcap"
    summary = _run(cut, out, monkeypatch).summary()
    assert summary["notes"]["player"]["input_truncated"] == "true"
    assert summary["messages_out"] == readable and summary["lost"] == 0
    assert stamps_by_topic(out) == stamps_by_topic(cut)


def test_a_channel_of_the_wrong_type_is_refused_and_the_rest_plays(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from sensor_msgs.msg import CompressedImage

    recording = tmp_path / "wrong_type.mcap"
    with BagWriter(recording) as writer:
        writer.write(topics.INFO, convert.string_to_msg(INFO_YAML), T0)
        for k in range(3):
            writer.write(topics.MAT_RIGHT, CompressedImage(format="png"), T0 + k * MS)
            writer.write(PLATE, convert.wrench_to_msg((0, 0, 1), (0, 0, 0), T0 + k * MS, force_plate_frame("feet")), T0 + k * MS)
    out = tmp_path / "out.mcap"
    summary = _run(recording, out, monkeypatch).summary()
    reason = f"channel type sensor_msgs/msg/CompressedImage, expected {topics.IMAGE}"
    assert summary["dropped"]["player"][topics.MAT_RIGHT] == {reason: 3}
    assert sorted(stamps_by_topic(out)) == sorted([topics.INFO, PLATE])
    assert summary["topics"][PLATE]["written"] == 3
