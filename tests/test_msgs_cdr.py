"""Exact-length CDR: rosbags accepts it, rclpy decodes it unchanged."""

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore
from std_msgs.msg import Float64MultiArray, UInt64MultiArray

from exo_msgs_py import convert
from exo_msgs_py.cdr import cdr_length, serialize
from exo_msgs_py.marker_cdr import markers_to_cdr
from exo_msgs_py.mcap_io import type_name_of
from exo_msgs_py.samples import sample_messages

STORE = get_typestore(Stores.ROS2_JAZZY)
MESSAGES = [s.msg for s in sample_messages()] + [
    convert.joint_state_to_msg(["exo_knee_r"], [0.2], stamp_ns=3),  # no velocity, no effort
    convert.joint_state_to_msg([], []),
    convert.joint_state_to_msg(["a", "b"], [0.1, 0.2], effort=[1.0, 2.0]),  # empty velocity only
    UInt64MultiArray(),
    Float64MultiArray(data=np.arange(3.0)),
]


@pytest.mark.parametrize("msg", MESSAGES, ids=lambda m: type(m).__name__)
def test_exact_cdr_opens_in_rosbags_and_round_trips_in_rclpy(msg):
    data = serialize(msg)
    assert len(data) == cdr_length(msg) <= len(serialize_message(msg))
    assert deserialize_message(data, type(msg)) == msg
    STORE.deserialize_cdr(data, type_name_of(msg))  # raises on a size mismatch


def test_joint_state_without_velocity_and_effort_loses_the_estimates_padding():
    msg = convert.joint_state_to_msg(["exo_knee_r"], [0.2], stamp_ns=3)
    assert len(serialize(msg)) < len(serialize_message(msg))


def test_direct_marker_cdr_opens_in_rosbags():
    data = markers_to_cdr(["pelvis_1", "head_2"], np.array([[0.1, 0.2, 0.3], [1.0, 2.0, 3.0]]), 5)
    decoded = STORE.deserialize_cdr(data, "visualization_msgs/msg/MarkerArray")
    assert [m.text for m in decoded.markers] == ["pelvis_1", "head_2"]
    assert decoded.markers[1].pose.position.z == 3.0
