"""One well-formed example message per topic family of the contract, for tests and demos.

Other areas' tests (player, recorder) can write a valid recording in a few lines with these
instead of each building messages by hand.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from rosgraph_msgs.msg import Clock
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

from exo_msgs_py import convert, topics
from exo_msgs_py.protocol import PROTOCOL_LABELS, force_plate_frame, mat_frame

INFO_YAML = """format: exo-recording/1
scenario: chairless_chair
condition: comfort
subject: {id: S1, mass: 73.8, height: 1.63, sex: male}
calibration: {start: 0.0, end: 2.0}
exo: {lower: 0.45, upper: 0.42}
force_plates: {feet: {origin: [0.0, 0.0, 0.0]}, exo: {origin: [0.0, -0.6, 0.0]}}
"""


@dataclass(frozen=True)
class Sample:
    topic: str
    msg: object
    stamp_ns: int


def sample_messages(stamp_ns: int = 1_700_000_000_123_456_789, seed: int = 0) -> list[Sample]:
    """A message on every contract topic family (inputs, outputs, infrastructure)."""
    rng = np.random.default_rng(seed)
    flow = DiagnosticStatus(name="recorder", message="ACK", hardware_id="exo_flow",
                            values=[KeyValue(key="sub:/mocap/markers", value=str(2**63 + 5))])
    estimator = convert.node_status(
        "interface_estimator", {"solver": "proxsuite", "solve_time_s": 0.0012}, level=1, message="slow")
    by_topic = {
        topics.INFO: convert.string_to_msg(INFO_YAML),
        topics.MAT_RIGHT: convert.image_to_msg(rng.uniform(0, 2e4, (40, 20)), stamp_ns, mat_frame("right")),
        topics.MARKERS: convert.markers_to_msg(list(PROTOCOL_LABELS[:40]), rng.normal(size=(40, 3)), stamp_ns),
        topics.force_plate_topic("feet"): convert.wrench_to_msg(
            rng.normal(size=3), rng.normal(size=3), stamp_ns, force_plate_frame("feet")),
        topics.EXO_JOINTS: convert.joint_state_to_msg(
            ["exo_knee_r", "exo_knee_l"], [0.3, 0.4], [0.01, -0.02], stamp_ns=stamp_ns),
        topics.cop_topic("left"): convert.point_to_msg([0.1, 0.05, 0.0], stamp_ns, mat_frame("left")),
        topics.DIAGNOSTICS: convert.diagnostics_to_msg([estimator], stamp_ns),
        topics.CLOCK: Clock(clock=convert.ns_to_stamp(stamp_ns)),
        topics.FLOW: flow,
    }
    return [Sample(topic, msg, stamp_ns) for topic, msg in by_topic.items()]
