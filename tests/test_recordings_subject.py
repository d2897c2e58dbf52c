"""The offline reader builds the recording's subject by the nodes' rule (subject_from_info).

S4 (seed 001) has a longer trunk than de Leva's proportions (trunk_length_factor 1.08); the
reader used to build a plain Subject from the info's mass and height, so every offline study
(exo accuracy, exo offline, the replay emulations) fitted S4's recordings with another body than
the live graph: the live fits differed from the offline ones by up to 0.2 rad."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from exo_core.models.human import build_human
from exo_core.subject import BUILTIN_SUBJECTS, Subject, subject_from_info
from exo_msgs_py import convert, topics
from exo_msgs_py.marker_cdr import markers_to_cdr
from exo_msgs_py.mcap_io import BagWriter
from exo_msgs_py.protocol import PROTOCOL_LABELS
from exo_msgs_py.samples import INFO_YAML
from exo_nodes.recordings import read_chair_recording

T0 = 1_700_000_000 * 1_000_000_000


def _recording(path: Path, subject_line: str) -> Path:
    info = INFO_YAML.replace("subject: {id: S1, mass: 73.8, height: 1.63, sex: male}", subject_line)
    assert info != INFO_YAML
    labels = list(PROTOCOL_LABELS[:6])
    with BagWriter(path) as writer:
        writer.write(topics.INFO, convert.string_to_msg(info), T0)
        writer.write_raw(topics.MARKERS, topics.MARKER_ARRAY, markers_to_cdr(labels, np.zeros((6, 3)), T0), T0)
    return path


def test_a_builtin_subject_keeps_its_proportions_offline(tmp_path: Path) -> None:
    s4 = BUILTIN_SUBJECTS["S4"]
    assert s4.trunk_length_factor != 1.0  # else this test proves nothing
    line = f"subject: {{id: S4, mass: {s4.mass}, height: {s4.height}, sex: {s4.sex}}}"
    streams, channels = read_chair_recording(_recording(tmp_path / "s4.mcap", line))
    assert streams.subject == subject_from_info(channels.info) == s4
    # what the plain Subject gave is another body: its trunk joints sit elsewhere
    plain = Subject(s4.id, s4.mass, s4.height, s4.sex)
    a, b = build_human(streams.subject).model, build_human(plain).model
    assert not np.allclose([p.translation for p in a.jointPlacements], [p.translation for p in b.jointPlacements], atol=1e-3)

def test_an_unknown_subject_is_read_as_the_info_says(tmp_path: Path) -> None:
    line = "subject: {id: X9, mass: 80.0, height: 1.78, sex: female}"
    streams, _ = read_chair_recording(_recording(tmp_path / "x9.mcap", line))
    assert (streams.subject.id, streams.subject.mass, streams.subject.height, streams.subject.sex) == \
        ("X9", 80.0, 1.78, "female")
    assert streams.subject.trunk_length_factor == 1.0
