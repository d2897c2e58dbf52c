"""exo_msgs_py.stamped_cdr reads WrenchStamped and Image bytes as rclpy does, and validate()
gives the same verdicts on its records as on rclpy's objects."""

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Image

from exo_msgs_py import convert, topics
from exo_msgs_py.marker_cdr import CdrError
from exo_msgs_py.stamped_cdr import image_from_cdr, joint_state_from_cdr, wrench_stamped_from_cdr, wrench_stamped_values
from exo_msgs_py.validate import validate_joint_state
from exo_msgs_py.validate import InvalidMessage, validate


@pytest.mark.parametrize("frame_id", ["force_plate_feet", "", "x" * 13])  # padding before the doubles varies
def test_wrench_record_equals_rclpy(frame_id):
    msg = convert.wrench_to_msg([1.5, -2.0, 700.25], [0.1, 0.2, -0.3], 1_700_000_000_123_456_789, frame_id)
    record = wrench_stamped_from_cdr(serialize_message(msg))
    assert record.header.frame_id == frame_id
    assert (record.header.stamp.sec, record.header.stamp.nanosec) == (msg.header.stamp.sec, msg.header.stamp.nanosec)
    for a, b in ((record.wrench.force, msg.wrench.force), (record.wrench.torque, msg.wrench.torque)):
        assert (a.x, a.y, a.z) == (b.x, b.y, b.z)


@pytest.mark.parametrize("frame_id", ["force_plate_feet", "", "x" * 13])
def test_wrench_values_equal_rclpy(frame_id):
    msg = convert.wrench_to_msg([1.5, -2.0, 700.25], [0.1, 0.2, -0.3], 1_700_000_000_123_456_789, frame_id)
    stamp, values = wrench_stamped_values(serialize_message(msg))
    assert stamp == convert.header_stamp_ns(msg)
    force, torque = convert.wrench_from_msg(msg)
    assert values == (*force.tolist(), *torque.tolist())


@pytest.mark.parametrize("names, columns", [
    ([], "p"), (["a"], "p"), (["hip_flexion_r", "knee_r", "xy"], "pv"), ([f"q{i}" * (i % 3 + 1) for i in range(31)], "pve"),
])
def test_joint_state_record_equals_rclpy(names, columns):
    rng = np.random.default_rng(len(names))
    n = len(names)
    msg = convert.joint_state_to_msg(names, rng.normal(size=n), rng.normal(size=n) if "v" in columns else None,
                                     rng.normal(size=n) if "e" in columns else None, 1_700_000_000_123_456_789)
    for _ in range(2):  # the second read takes the names from the seen blocks
        record = joint_state_from_cdr(serialize_message(msg))
        a, b = convert.joint_state_from_msg(record), convert.joint_state_from_msg(msg)
        assert a.names == b.names and a.stamp_ns == b.stamp_ns
        for column in ("position", "velocity", "effort"):
            np.testing.assert_array_equal(getattr(a, column), getattr(b, column))


def test_joint_state_record_validates_as_the_message_does():
    msg = convert.joint_state_to_msg(["a", "b"], [0.1, float("nan")], stamp_ns=3)
    with pytest.raises(InvalidMessage, match="position"):
        validate_joint_state("/exo/pose_fitted", joint_state_from_cdr(serialize_message(msg)))
    with pytest.raises(InvalidMessage, match="position"):
        validate_joint_state("/exo/pose_fitted", msg)


def test_image_record_equals_rclpy_and_validates_alike():
    pressure = np.random.default_rng(0).uniform(0, 3e4, (40, 20))
    pressure[3, 4] = np.nan
    msg = convert.image_to_msg(pressure, 42, "pressure_mat_right")
    record = image_from_cdr(serialize_message(msg))
    for name in ("height", "width", "encoding", "is_bigendian", "step"):
        assert getattr(record, name) == getattr(msg, name)
    assert record.data == bytes(msg.data)
    a, b = validate(topics.MAT_RIGHT, record), validate(topics.MAT_RIGHT, msg)
    np.testing.assert_array_equal(a.value, b.value)
    assert a.stamp_ns == b.stamp_ns == 42 and [r.rule for r in a.repairs] == [r.rule for r in b.repairs]


def test_wrong_image_size_is_refused_on_the_record_too():
    msg = Image(height=40, width=19, encoding="32FC1", step=76, data=bytes(40 * 76))
    msg.header.frame_id = "pressure_mat_left"
    with pytest.raises(InvalidMessage, match="height x width"):
        validate(topics.MAT_LEFT, image_from_cdr(serialize_message(msg)))


@pytest.mark.parametrize("reader, msg", [
    (wrench_stamped_values, convert.wrench_to_msg([1, 2, 3], [4, 5, 6], 7, "force_plate_exo")),
    (joint_state_from_cdr, convert.joint_state_to_msg(["a", "bb", "ccc"], [1.0, 2.0, 3.0], [0.0] * 3, stamp_ns=7)),
    (wrench_stamped_from_cdr, convert.wrench_to_msg([1, 2, 3], [4, 5, 6], 7, "force_plate_exo")),
    (image_from_cdr, convert.image_to_msg(np.ones((40, 20)), 7, "pressure_mat_left")),
])
def test_truncated_bytes_raise_cdr_error(reader, msg):
    data = serialize_message(msg)
    with pytest.raises(CdrError):
        reader(data[: len(data) // 2])
    with pytest.raises(CdrError):
        reader(b"\x01\x00\x00\x00" + data[4:])  # big-endian encapsulation


def test_strings_read_as_rclpy_reads_them():
    import struct
    from exo_msgs_py.stamped_cdr import _string

    empty = b"\x00\x01\x00\x00" + struct.pack("<I", 0)
    assert _string(memoryview(empty), 4) == ("", 8)
    unterminated = b"\x00\x01\x00\x00" + struct.pack("<I", 3) + b"abc"
    assert _string(memoryview(unterminated), 4) == ("abc", 11)
    with pytest.raises(CdrError):
        _string(memoryview(b"\x00\x01\x00\x00" + struct.pack("<I", 9) + b"abc"), 4)


@pytest.mark.parametrize("statuses", [
    [],
    [convert.node_status("recorder", {})],
    [convert.node_status("interface_estimator", {"drop:/pressure_mat/right:unpaired": 3, "solve_time_s": "0.004"},
                         level=1, message="optimal"),
     convert.node_status("ß-node", {"k" * 7: "v" * 5, "": ""}, level=2, message="x" * 3)],  # padding varies
])
def test_diagnostics_read_as_rclpy_and_convert_read_them(statuses):
    from exo_msgs_py.stamped_cdr import diagnostics_from_cdr

    msg = convert.diagnostics_to_msg(statuses, 1_700_000_000_123_456_789)
    data = serialize_message(msg)
    assert diagnostics_from_cdr(data) == (1_700_000_000_123_456_789, convert.diagnostics_from_msg(msg))
    for cut in (len(data) // 2, len(data) - 1):
        if statuses:
            with pytest.raises(CdrError):
                diagnostics_from_cdr(data[:cut])
    with pytest.raises(CdrError):
        diagnostics_from_cdr(b"\x01\x00\x00\x00" + data[4:])
