"""ros2msg schema text: root .msg, then the dependency closure as rosbag2 writes it."""

import re

import pytest
from mcap_ros2._dynamic import generate_dynamic
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

from exo_msgs_py.definitions import SEPARATOR, UnknownMessageType, message_class, msg_definition, msg_file

SEQUENCE = re.compile(r"^sequence<([^,>]+)(?:, \d+)?>$")


def _nested_types(cls) -> set[str]:
    """Non-primitive field types of a message class, from rclpy's own introspection."""
    found = set()
    for field_type in cls.get_fields_and_field_types().values():
        field_type = SEQUENCE.sub(r"\1", field_type).split("[")[0]
        if "/" in field_type:
            found.add(field_type)
    return found


def _closure_by_introspection(type_name: str) -> set[str]:
    """`pkg/Type` of every message type reachable from `type_name`."""
    pending, seen = [type_name], set()
    while pending:
        for dep in _nested_types(message_class(pending.pop())):
            if dep not in seen:
                seen.add(dep)
                pending.append(dep.replace("/", "/msg/"))
    return seen


def _sections(text: str) -> tuple[str, list[tuple[str, str]]]:
    parts = text.split(f"\n{SEPARATOR}\n")
    deps = []
    for part in parts[1:]:
        head, _, body = part.partition("\n")
        assert head.startswith("MSG: ")
        deps.append((head[len("MSG: "):], body))
    return parts[0], deps


@pytest.mark.parametrize("type_name, expected_order", [
    ("visualization_msgs/msg/MarkerArray", [
        "visualization_msgs/Marker", "builtin_interfaces/Duration", "geometry_msgs/Point",
        "geometry_msgs/Pose", "geometry_msgs/Quaternion", "geometry_msgs/Vector3",
        "sensor_msgs/CompressedImage", "std_msgs/Header", "builtin_interfaces/Time",
        "std_msgs/ColorRGBA", "visualization_msgs/MeshFile", "visualization_msgs/UVCoordinate",
    ]),
    ("diagnostic_msgs/msg/DiagnosticArray", [
        "diagnostic_msgs/DiagnosticStatus", "diagnostic_msgs/KeyValue", "std_msgs/Header",
        "builtin_interfaces/Time",
    ]),
])
def test_nested_definition_is_the_msg_files_closure(type_name, expected_order):
    root, deps = _sections(msg_definition(type_name))
    assert root == msg_file(type_name).read_text()
    # Depth first, each dependency once, siblings sorted: rosbag2's order.
    assert [name for name, _ in deps] == expected_order
    assert set(expected_order) == _closure_by_introspection(type_name)
    for name, body in deps:
        pkg, msg = name.split("/")
        assert body == msg_file(f"{pkg}/msg/{msg}").read_text()


@pytest.mark.parametrize("type_name", [
    "visualization_msgs/msg/MarkerArray", "diagnostic_msgs/msg/DiagnosticArray",
    "sensor_msgs/msg/Image", "sensor_msgs/msg/JointState", "geometry_msgs/msg/WrenchStamped",
])
def test_definition_parses_in_rosbags_and_mcap_ros2(type_name):
    text = msg_definition(type_name)
    assert type_name in generate_dynamic(type_name, text)
    parsed = get_types_from_msg(text.split(f"\n{SEPARATOR}\n")[0], type_name)
    default = get_typestore(Stores.ROS2_JAZZY).fielddefs[type_name]
    assert [f[0] for f in parsed[type_name][1]] == [f[0] for f in default[1]]


def test_leaf_type_has_no_dependency_sections():
    assert SEPARATOR not in msg_definition("std_msgs/msg/String")


def test_unknown_types_raise_with_the_name():
    with pytest.raises(UnknownMessageType, match="no_such_msgs"):
        msg_definition("no_such_msgs/msg/Thing")
    with pytest.raises(UnknownMessageType, match="pkg/msg/Type"):
        message_class("Image")
