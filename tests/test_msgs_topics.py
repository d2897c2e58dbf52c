"""Topic names, types and QoS of the contract."""

import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
from rosbags.rosbag2.metadata import parse_qos
from rosbags.interfaces import QosDurability, QosHistory, QosReliability

from exo_msgs_py import topics

CONTRACT_TYPES = {
    "/recording/info": "std_msgs/msg/String",
    "/pressure_mat/right": "sensor_msgs/msg/Image",
    "/pressure_mat/left": "sensor_msgs/msg/Image",
    "/mocap/markers": "visualization_msgs/msg/MarkerArray",
    "/force_plate/feet": "geometry_msgs/msg/WrenchStamped",
    "/force_plate/any_new_plate": "geometry_msgs/msg/WrenchStamped",
    "/exo/joint_states": "sensor_msgs/msg/JointState",
    "/box/handle_force": "geometry_msgs/msg/WrenchStamped",
    "/human/joint_states": "sensor_msgs/msg/JointState",
    "/human/markers_fitted": "visualization_msgs/msg/MarkerArray",
    "/interface/right/cop": "geometry_msgs/msg/PointStamped",
    "/interface/left/pressure": "sensor_msgs/msg/Image",
    "/interface/left/wrench": "geometry_msgs/msg/WrenchStamped",
    "/exo/support": "geometry_msgs/msg/WrenchStamped",
    "/exo/contact/torso": "geometry_msgs/msg/WrenchStamped",
    "/muscles/state": "sensor_msgs/msg/JointState",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/clock": "rosgraph_msgs/msg/Clock",
    "/exo/flow": "diagnostic_msgs/msg/DiagnosticStatus",
}


@pytest.mark.parametrize("topic, type_name", sorted(CONTRACT_TYPES.items()))
def test_type_of_every_contract_topic(topic, type_name):
    assert topics.type_of(topic) == type_name


def test_builders_spell_the_contract_names():
    assert topics.cop_topic("right") == "/interface/right/cop"
    assert topics.pressure_topic("left") == "/interface/left/pressure"
    assert topics.wrench_topic("right") == "/interface/right/wrench"
    assert topics.contact_topic("r_thigh") == "/exo/contact/r_thigh"
    assert topics.force_plate_topic("box") == "/force_plate/box"
    assert topics.force_plate_name("/force_plate/box") == "box"


@pytest.mark.parametrize("topic", ["/pressure_mat/middle", "/force_plate/", "/exo/contact/", "mocap/markers"])
def test_unknown_topics_raise(topic):
    with pytest.raises(topics.UnknownTopic, match="not part of"):
        topics.type_of(topic)


def test_bad_builder_arguments_raise():
    with pytest.raises(ValueError):
        topics.cop_topic("middle")
    with pytest.raises(ValueError):
        topics.force_plate_topic("a/b")
    with pytest.raises(ValueError):
        topics.contact_topic("head")


def test_streams_are_reliable_and_deep_info_is_latched():
    stream = topics.qos_for(topics.force_plate_topic("feet"))
    assert stream.reliability == ReliabilityPolicy.RELIABLE
    assert stream.history == HistoryPolicy.KEEP_LAST
    assert stream.depth >= 1000
    assert stream.durability == DurabilityPolicy.VOLATILE
    info = topics.qos_for(topics.INFO)
    assert (info.reliability, info.durability, info.depth) == (
        ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL, 1)


def test_offered_qos_yaml_parses_as_rosbag2_metadata():
    (info,) = parse_qos(topics.offered_qos_yaml(topics.INFO))
    assert info.history == QosHistory.KEEP_LAST
    assert info.depth == 1
    assert info.reliability == QosReliability.RELIABLE
    assert info.durability == QosDurability.TRANSIENT_LOCAL
    assert (info.deadline.sec, info.deadline.nsec) == (9223372036, 854775807)
    (stream,) = parse_qos(topics.offered_qos_yaml(topics.MARKERS))
    assert stream.durability == QosDurability.VOLATILE
    assert stream.depth == topics.STREAM_DEPTH
