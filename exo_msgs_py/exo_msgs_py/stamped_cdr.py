"""Direct CDR readers for the stamped messages the nodes take: WrenchStamped, Image, JointState,
and DiagnosticArray (the recorder merges every node's /diagnostics into the run summary).

Why: the player checks every input message, and a 1 kHz force plate is most of a recording's
messages; rclpy's deserialize_message costs ~30 us a message, these ~3 us. They return light
records with the same attribute paths as the rclpy classes (`msg.header.stamp.sec`,
`msg.wrench.force.x`, `msg.data`, ...), so exo_msgs_py.validate checks either unchanged.

Layout (little-endian CDR, XCDR1, offsets after the 4-byte encapsulation header):
  std_msgs/Header: stamp (int32 sec, uint32 nanosec), string frame_id (uint32 length incl. NUL).
  geometry_msgs/WrenchStamped: header, then 6 float64 (force xyz, torque xyz), 8-aligned.
  sensor_msgs/Image: header, uint32 height, uint32 width, string encoding, uint8 is_bigendian,
  uint32 step, sequence<uint8> data.
  sensor_msgs/JointState: header, sequence<string> name, then position, velocity, effort, each
  a sequence<float64> (uint32 count, 8-aligned values when any).
  diagnostic_msgs/DiagnosticArray: header, sequence<DiagnosticStatus>: each octet level,
  strings name, message, hardware_id, sequence<KeyValue> values (strings key, value).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from exo_msgs_py.convert import NodeStatus
from exo_msgs_py.marker_cdr import ENCAPSULATION_LE, CdrError, _align

_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_WRENCH = struct.Struct("<6d")
_U8 = struct.Struct("<B")


@dataclass(frozen=True)
class Time:
    sec: int
    nanosec: int


@dataclass(frozen=True)
class Header:
    stamp: Time
    frame_id: str


@dataclass(frozen=True)
class Vector3:
    x: float
    y: float
    z: float


@dataclass(frozen=True)
class Wrench:
    force: Vector3
    torque: Vector3


@dataclass(frozen=True)
class WrenchStampedRecord:
    header: Header
    wrench: Wrench


@dataclass(frozen=True)
class ImageRecord:
    header: Header
    height: int
    width: int
    encoding: str
    is_bigendian: int
    step: int
    data: bytes


@dataclass(frozen=True)
class JointStateRecord:
    header: Header
    name: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


def _string(view: memoryview, pos: int) -> tuple[str, int]:
    pos = _align(pos, 4)
    (length,) = _U32.unpack_from(view, pos)
    start = pos + 4
    if start + length > len(view):
        raise CdrError(pos, f"string of length {length} does not fit")
    raw = bytes(view[start:start + length])
    if raw.endswith(b"\0"):  # as rclpy reads it: the terminating NUL is dropped, an absent one tolerated
        raw = raw[:-1]
    try:
        return raw.decode(), start + length
    except UnicodeDecodeError as err:
        raise CdrError(start + err.start, "string is not UTF-8") from err


def _header(data: bytes) -> tuple[memoryview, Header, int]:
    if data[:4] != ENCAPSULATION_LE:
        raise CdrError(0, f"encapsulation {bytes(data[:4]).hex()}, expected little-endian CDR 00010000")
    view = memoryview(data)
    sec, nanosec = _STAMP.unpack_from(view, 4)
    frame_id, pos = _string(view, 12)
    return view, Header(Time(sec, nanosec), frame_id), pos


def wrench_stamped_from_cdr(data: bytes) -> WrenchStampedRecord:
    try:
        view, header, pos = _header(data)
        pos = _align(pos, 8)
        fx, fy, fz, tx, ty, tz = _WRENCH.unpack_from(view, pos)
    except struct.error as err:
        raise CdrError(len(data), f"message ends early ({err})") from err
    return WrenchStampedRecord(header, Wrench(Vector3(fx, fy, fz), Vector3(tx, ty, tz)))


_STAMP_AND_LENGTH = struct.Struct("<iII")  # header stamp, then the frame_id's length


def wrench_stamped_values(data: bytes) -> tuple[int, tuple[float, ...]]:
    """Stamp (ns) and the six wrench values (force xyz, torque xyz) of WrenchStamped CDR bytes,
    without building records: the per-sample path of a node that takes 1 kHz plates and does
    not look at the frame id (~1 us)."""
    if data[:4] != ENCAPSULATION_LE:
        raise CdrError(0, f"encapsulation {bytes(data[:4]).hex()}, expected little-endian CDR 00010000")
    try:
        sec, nanosec, length = _STAMP_AND_LENGTH.unpack_from(data, 4)
        values = _WRENCH.unpack_from(data, _align(16 + length, 8))
    except struct.error as err:
        raise CdrError(len(data), f"message ends early ({err})") from err
    return sec * 1_000_000_000 + nanosec, values


def image_from_cdr(data: bytes) -> ImageRecord:
    try:
        view, header, pos = _header(data)
        pos = _align(pos, 4)
        height, width = struct.unpack_from("<II", view, pos)
        encoding, pos = _string(view, pos + 8)
        (is_bigendian,) = _U8.unpack_from(view, pos)
        pos = _align(pos + 1, 4)
        (step,) = _U32.unpack_from(view, pos)
        (count,) = _U32.unpack_from(view, pos + 4)
    except struct.error as err:
        raise CdrError(len(data), f"message ends early ({err})") from err
    start = pos + 8
    if start + count > len(view):
        raise CdrError(start, f"image data of {count} bytes does not fit in {len(view) - start}")
    return ImageRecord(header, height, width, encoding, is_bigendian, step, bytes(view[start:start + count]))


_names_seen: dict[bytes, tuple[str, ...]] = {}  # the name block's bytes -> the names
_NAMES_KEPT = 64
_names_recent: list[tuple[bytes, tuple[str, ...]]] = []  # the last blocks used, newest last
_NAMES_RECENT = 4  # a node takes a few JointState streams, each with one name list


def _names(view: memoryview, pos: int) -> tuple[tuple[str, ...], int]:
    """The name sequence at `pos`. A publisher sends one name list all run, so the block's
    bytes are looked up once decoded: a message whose bytes at `pos` are the last block seen
    (one compare) has its names; otherwise only the string lengths are walked."""
    start = pos = _align(pos, 4)
    for block, names in reversed(_names_recent):
        if view[start:start + len(block)] == block:
            return names, start + len(block)
    (count,) = _U32.unpack_from(view, pos)
    pos += 4
    for _ in range(count):
        pos = _align(pos, 4)
        pos += 4 + _U32.unpack_from(view, pos)[0]
    if pos > len(view):
        raise CdrError(start, f"{count} names do not fit")
    block = bytes(view[start:pos])
    names = _names_seen.get(block)
    if names is None:
        names, at = [], start + 4
        for _ in range(count):
            name, at = _string(view, at)
            names.append(name)
        names = tuple(names)
        if len(_names_seen) >= _NAMES_KEPT:
            _names_seen.clear()
        _names_seen[block] = names
    _names_recent.append((block, names))
    del _names_recent[:-_NAMES_RECENT]
    return names, pos


def _float64s(view: memoryview, pos: int) -> tuple[np.ndarray, int]:
    pos = _align(pos, 4)
    (count,) = _U32.unpack_from(view, pos)
    pos += 4
    if not count:
        return np.zeros(0), pos
    pos = _align(pos, 8)
    if pos + 8 * count > len(view):
        raise CdrError(pos, f"{count} float64 values do not fit")
    return np.frombuffer(view, "<f8", count, pos).copy(), pos + 8 * count


def joint_state_from_cdr(data: bytes) -> JointStateRecord:
    """A JointState's header, names and columns (numpy float64 copies) from CDR bytes."""
    try:
        view, header, pos = _header(data)
        names, pos = _names(view, pos)
        position, pos = _float64s(view, pos)
        velocity, pos = _float64s(view, pos)
        effort, pos = _float64s(view, pos)
    except struct.error as err:
        raise CdrError(len(data), f"message ends early ({err})") from err
    return JointStateRecord(header, names, position, velocity, effort)


__all__ = ["JointStateRecord", "joint_state_from_cdr", "WrenchStampedRecord", "ImageRecord", "wrench_stamped_from_cdr", "wrench_stamped_values", "image_from_cdr"]


def _text(data: bytes, pos: int, end: int) -> tuple[str, int]:
    """A CDR string at `pos` (aligned to 4 here) of a message `end` bytes long: (text, next pos)."""
    pos += -pos & 3
    if pos + 4 > end:
        raise CdrError(pos, "string length past the end")
    (length,) = _U32.unpack_from(data, pos)
    start = pos + 4
    stop = start + length
    if stop > end:
        raise CdrError(pos, f"string of length {length} does not fit")
    try:  # as rclpy reads it: the terminating NUL is dropped, an absent one tolerated
        return data[start:stop - 1 if length and data[stop - 1] == 0 else stop].decode(), stop
    except UnicodeDecodeError as err:
        raise CdrError(start + err.start, "string is not UTF-8") from err


def diagnostics_from_cdr(data: bytes) -> tuple[int, list[NodeStatus]]:
    """A DiagnosticArray's header stamp (ns) and its statuses, as convert.diagnostics_from_msg
    gives them from the rclpy message (~4x cheaper: the recorder takes one per estimated frame)."""
    data = bytes(data)
    if data[:4] != ENCAPSULATION_LE:
        raise CdrError(0, f"encapsulation {data[:4].hex()}, expected little-endian CDR 00010000")
    end = len(data)
    if end < 16:
        raise CdrError(0, "shorter than a header")
    sec, nanosec = _STAMP.unpack_from(data, 4)
    _frame, pos = _text(data, 12, end)
    count, pos = _count(data, pos, end)
    statuses = []
    for _ in range(count):
        if pos >= end:
            raise CdrError(pos, "status past the end")
        level = data[pos]
        name, pos = _text(data, pos + 1, end)
        message, pos = _text(data, pos, end)
        hardware_id, pos = _text(data, pos, end)
        n_values, pos = _count(data, pos, end)
        values = {}
        for _ in range(n_values):
            key, pos = _text(data, pos, end)
            values[key], pos = _text(data, pos, end)
        statuses.append(NodeStatus(name=name, values=values, level=level, message=message, hardware_id=hardware_id))
    return sec * 1_000_000_000 + nanosec, statuses


def _count(data: bytes, pos: int, end: int) -> tuple[int, int]:
    """A sequence length (uint32, 4-aligned) at `pos`: (count, next pos)."""
    pos += -pos & 3
    if pos + 4 > end:
        raise CdrError(pos, "sequence length past the end")
    return _U32.unpack_from(data, pos)[0], pos + 4
