"""numpy <-> ROS message conversion for every message type of the contract.

Stamps are int nanoseconds everywhere in the suite; messages carry builtin_interfaces/Time.
Array fields go through the buffer protocol (`tobytes`/`frombuffer`), never element loops.
"""

from __future__ import annotations

import array
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, WrenchStamped
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import String
from visualization_msgs.msg import Marker, MarkerArray

from exo_msgs_py.marker_cdr import MarkerFrame
from exo_msgs_py.protocol import (
    MARKER_DIAMETER_M,
    MAT_ENCODING,
    MAT_SHAPE,
    MAT_STEP,
    WORLD_FRAME,
    label_segment,
    marker_id,
)

NS_PER_S = 1_000_000_000


class ConversionError(ValueError):
    """An array or message that cannot be converted as asked."""

    def __init__(self, what: str, problem: str) -> None:
        super().__init__(what, problem)
        self.what = what
        self.problem = problem

    def __str__(self) -> str:
        return f"{self.what}: {self.problem}"


# --- stamps -----------------------------------------------------------------------------------
def ns_to_stamp(stamp_ns: int) -> Time:
    if stamp_ns < 0:
        raise ConversionError("stamp", f"negative time {stamp_ns} ns")
    sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def stamp_to_ns(stamp: Time) -> int:
    return stamp.sec * NS_PER_S + stamp.nanosec


def _vector(values: object, length: int, what: str) -> np.ndarray:
    vector = np.asarray(values, dtype=np.float64).reshape(-1)
    if vector.shape != (length,):
        raise ConversionError(what, f"expected {length} values, got shape {np.shape(values)}")
    return vector


def _float64_array(values: object) -> array.array:
    # array('d') from raw bytes: rclpy accepts it without checking element by element.
    out = array.array("d")
    out.frombytes(np.ascontiguousarray(values, dtype="<f8").tobytes())
    return out


# --- pressure image ---------------------------------------------------------------------------
def image_to_msg(pressure: np.ndarray, stamp_ns: int, frame_id: str) -> Image:
    """A (40, 20) pressure map in Pa -> sensor_msgs/Image 32FC1, row-major, little endian."""
    if np.shape(pressure) != MAT_SHAPE:
        raise ConversionError("pressure image", f"expected shape {MAT_SHAPE}, got {np.shape(pressure)}")
    msg = Image()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.height, msg.width = MAT_SHAPE
    msg.encoding = MAT_ENCODING
    msg.is_bigendian = 0
    msg.step = MAT_STEP
    msg.data = array.array("B", np.ascontiguousarray(pressure, dtype="<f4").tobytes())
    return msg


def image_from_msg(msg: Image) -> np.ndarray:
    """The (height, width) float32 array of a 32FC1 image (a copy, writable)."""
    if msg.encoding != MAT_ENCODING:
        raise ConversionError("pressure image", f"encoding {msg.encoding!r}, expected {MAT_ENCODING!r}")
    dtype = ">f4" if msg.is_bigendian else "<f4"
    expected = msg.height * msg.width * 4
    if msg.step != msg.width * 4 or len(msg.data) != expected:
        raise ConversionError(
            "pressure image",
            f"step {msg.step} / {len(msg.data)} bytes do not fit {msg.height}x{msg.width} float32",
        )
    flat = np.frombuffer(msg.data, dtype=dtype)
    return flat.astype(np.float32).reshape(msg.height, msg.width)


# --- markers ----------------------------------------------------------------------------------
def _marker(label: str, xyz: np.ndarray, stamp: Time) -> Marker:
    marker = Marker()
    marker.header.stamp = stamp
    marker.header.frame_id = WORLD_FRAME
    marker.ns = label_segment(label)
    marker.id = marker_id(label)
    marker.type = Marker.SPHERE
    marker.action = Marker.ADD
    position = marker.pose.position
    position.x, position.y, position.z = float(xyz[0]), float(xyz[1]), float(xyz[2])
    marker.pose.orientation.w = 1.0
    marker.scale.x = marker.scale.y = marker.scale.z = MARKER_DIAMETER_M
    marker.color.a = 1.0
    marker.text = label
    return marker


def markers_to_msg(labels: Sequence[str], positions: np.ndarray, stamp_ns: int) -> MarkerArray:
    """One SPHERE marker per label; NaN rows are kept (NaN means occluded)."""
    positions = np.asarray(positions, dtype=np.float64)
    if positions.shape != (len(labels), 3):
        raise ConversionError("markers", f"{len(labels)} labels but positions of shape {positions.shape}")
    stamp = ns_to_stamp(stamp_ns)
    msg = MarkerArray()
    msg.markers = [_marker(label, xyz, stamp) for label, xyz in zip(labels, positions)]
    return msg


def markers_from_msg(msg: MarkerArray) -> tuple[list[str], np.ndarray]:
    """(labels, positions (N, 3)) in the message's order; the label is the marker's text."""
    labels = [marker.text for marker in msg.markers]
    positions = np.array(
        [(m.pose.position.x, m.pose.position.y, m.pose.position.z) for m in msg.markers],
        dtype=np.float64,
    ).reshape(-1, 3)
    return labels, positions


def marker_frame_from_msg(msg: MarkerArray) -> MarkerFrame:
    """The same record `marker_cdr.markers_from_cdr` gives, from a MarkerArray object."""
    labels, positions = markers_from_msg(msg)
    frame_ids = [marker.header.frame_id for marker in msg.markers]
    stamp_ns = stamp_to_ns(msg.markers[0].header.stamp) if msg.markers else None
    return MarkerFrame(labels, positions, frame_ids, stamp_ns)


# --- wrench, point ----------------------------------------------------------------------------
def wrench_to_msg(force: object, torque: object, stamp_ns: int, frame_id: str) -> WrenchStamped:
    fx, fy, fz = _vector(force, 3, "force")
    tx, ty, tz = _vector(torque, 3, "torque")
    msg = WrenchStamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    wrench = msg.wrench
    wrench.force.x, wrench.force.y, wrench.force.z = float(fx), float(fy), float(fz)
    wrench.torque.x, wrench.torque.y, wrench.torque.z = float(tx), float(ty), float(tz)
    return msg


def wrench_from_msg(msg: WrenchStamped) -> tuple[np.ndarray, np.ndarray]:
    f, t = msg.wrench.force, msg.wrench.torque
    return np.array((f.x, f.y, f.z)), np.array((t.x, t.y, t.z))


def point_to_msg(xyz: object, stamp_ns: int, frame_id: str) -> PointStamped:
    x, y, z = _vector(xyz, 3, "point")
    msg = PointStamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.point.x, msg.point.y, msg.point.z = float(x), float(y), float(z)
    return msg


def point_from_msg(msg: PointStamped) -> np.ndarray:
    return np.array((msg.point.x, msg.point.y, msg.point.z))


# --- joint states -----------------------------------------------------------------------------
@dataclass
class JointStateArrays:
    names: list[str]
    position: np.ndarray
    velocity: np.ndarray  # empty when the message carries none
    effort: np.ndarray
    stamp_ns: int


def _optional_column(values: object | None, names: Sequence[str], what: str) -> array.array:
    if values is None:
        return array.array("d")
    return _float64_array(_vector(values, len(names), what))


def joint_state_to_msg(
    names: Sequence[str],
    position: object,
    velocity: object | None = None,
    effort: object | None = None,
    stamp_ns: int = 0,
) -> JointState:
    msg = JointState()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.name = list(names)
    msg.position = _float64_array(_vector(position, len(names), "position"))
    msg.velocity = _optional_column(velocity, names, "velocity")
    msg.effort = _optional_column(effort, names, "effort")
    return msg


def joint_state_from_msg(msg: JointState) -> JointStateArrays:
    return JointStateArrays(
        names=list(msg.name),
        position=np.array(msg.position, dtype=np.float64),
        velocity=np.array(msg.velocity, dtype=np.float64),
        effort=np.array(msg.effort, dtype=np.float64),
        stamp_ns=stamp_to_ns(msg.header.stamp),
    )


# --- string -----------------------------------------------------------------------------------
def string_to_msg(text: str) -> String:
    return String(data=text)


def string_from_msg(msg: String) -> str:
    return msg.data


# --- diagnostics ------------------------------------------------------------------------------
@dataclass
class NodeStatus:
    """One node's line on /diagnostics: level per diagnostic_msgs (0 OK, 1 WARN, 2 ERROR, 3 STALE)."""

    name: str
    values: dict[str, str] = field(default_factory=dict)
    level: int = 0
    message: str = ""
    hardware_id: str = ""


def _status_msg(status: NodeStatus) -> DiagnosticStatus:
    return DiagnosticStatus(
        level=bytes([status.level]),
        name=status.name,
        message=status.message,
        hardware_id=status.hardware_id,
        values=[KeyValue(key=str(k), value=str(v)) for k, v in status.values.items()],
    )


def node_status(
    name: str, values: Mapping[str, object], level: int = 0, message: str = ""
) -> NodeStatus:
    """A NodeStatus from any key -> value mapping (values are shown with str())."""
    return NodeStatus(name=name, values={str(k): str(v) for k, v in values.items()}, level=level, message=message)


def diagnostics_to_msg(statuses: Iterable[NodeStatus], stamp_ns: int) -> DiagnosticArray:
    msg = DiagnosticArray()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.status = [_status_msg(status) for status in statuses]
    return msg


def diagnostics_from_msg(msg: DiagnosticArray) -> list[NodeStatus]:
    return [
        NodeStatus(
            name=s.name,
            values={kv.key: kv.value for kv in s.values},
            level=s.level[0] if isinstance(s.level, bytes) else int(s.level),
            message=s.message,
            hardware_id=s.hardware_id,
        )
        for s in msg.status
    ]


def header_stamp_ns(msg: object) -> int | None:
    """The acquisition stamp of a contract message: its header's, or a MarkerArray's first
    marker's; None for a message without one (String, an empty MarkerArray)."""
    header = getattr(msg, "header", None)
    if header is not None:
        return stamp_to_ns(header.stamp)
    markers = getattr(msg, "markers", None)
    if markers:
        return stamp_to_ns(markers[0].header.stamp)
    return None
