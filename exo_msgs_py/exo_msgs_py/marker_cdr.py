"""Direct CDR encoding and decoding of visualization_msgs/MarkerArray.

Why: a 40-marker frame costs about 3 ms to build and serialize through rclpy message objects
and about 4 ms to deserialize, at 100 Hz that is a third of a core in every process that
touches markers. The layout is fixed by the .msg files (Jazzy), so packing the bytes with
`struct` is several times cheaper. The tests check the bytes decode (rclpy) to what
`serialize_message`'s output decodes to and have its length; padding bytes differ, as rmw
leaves them uninitialised.

CDR here is XCDR1 little endian as rmw_fastrtps writes it: a 4-byte encapsulation header
(00 01 00 00), then each primitive aligned to its own size (at most 8) counted from the end of
that header; strings are uint32 length (with the NUL) + bytes + NUL; sequences are uint32
count + elements, and a struct element is aligned to its largest member, only when present.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from exo_msgs_py.protocol import MARKER_DIAMETER_M, WORLD_FRAME, label_segment, marker_id

ENCAPSULATION_LE = b"\x00\x01\x00\x00"
_MARKER_SPHERE = 2
_MARKER_ADD = 0


class CdrError(ValueError):
    """Bytes that are not a little-endian CDR MarkerArray."""

    def __init__(self, offset: int, problem: str) -> None:
        super().__init__(offset, problem)
        self.offset = offset
        self.problem = problem

    def __str__(self) -> str:
        return f"MarkerArray CDR at byte {self.offset}: {self.problem}"


@dataclass
class MarkerFrame:
    """The part of a MarkerArray the suite uses, one row per marker in message order."""

    labels: list[str]  # marker.text
    positions: np.ndarray  # (N, 3) float64, m
    frame_ids: list[str]
    stamp_ns: int | None  # the first marker's header stamp; None for an empty array


# --- encoding ---------------------------------------------------------------------------------
class _Writer:
    __slots__ = ("buf",)

    def __init__(self) -> None:
        self.buf = bytearray(ENCAPSULATION_LE)

    def align(self, size: int) -> None:
        pad = -(len(self.buf) - 4) % size
        if pad:
            self.buf += b"\x00" * pad

    def string(self, text: str) -> None:
        raw = text.encode()
        self.align(4)
        self.buf += struct.pack("<I", len(raw) + 1)
        self.buf += raw
        self.buf += b"\x00"


# Pose orientation (0, 0, 0, 1), scale, colour (opaque black) and zero lifetime are the same
# for every marker we write.
_EMPTY_STRING = struct.pack("<I", 1) + b"\x00"


def _encode_marker(w: _Writer, label: str, xyz: Sequence[float], sec: int, nanosec: int) -> None:
    w.align(4)
    w.buf += struct.pack("<iI", sec, nanosec)
    w.string(WORLD_FRAME)
    w.string(label_segment(label))
    w.align(4)
    w.buf += struct.pack("<iii", marker_id(label), _MARKER_SPHERE, _MARKER_ADD)
    w.align(8)
    d = MARKER_DIAMETER_M
    w.buf += struct.pack("<10d4fiI?", xyz[0], xyz[1], xyz[2], 0.0, 0.0, 0.0, 1.0, d, d, d, 0.0, 0.0, 0.0, 1.0, 0, 0, False)
    w.align(4)
    # points[], colors[] empty; texture_resource ""; texture: stamp 0, frame_id "", format "",
    # data[] empty; uv_coordinates[] empty.
    w.buf += struct.pack("<II", 0, 0) + _EMPTY_STRING
    w.align(4)
    w.buf += struct.pack("<ii", 0, 0) + _EMPTY_STRING
    w.align(4)
    w.buf += _EMPTY_STRING
    w.align(4)
    w.buf += struct.pack("<II", 0, 0)
    w.string(label)
    w.string("")  # mesh_resource
    w.string("")  # mesh_file.filename
    w.align(4)
    w.buf += struct.pack("<I?", 0, False)  # mesh_file.data[] empty; mesh_use_embedded_materials


def markers_to_cdr(labels: Sequence[str], positions: np.ndarray, stamp_ns: int) -> bytes:
    """The CDR bytes of `convert.markers_to_msg(labels, positions, stamp_ns)`."""
    positions = np.asarray(positions, dtype=np.float64)
    if positions.shape != (len(labels), 3):
        raise ValueError(f"{len(labels)} labels but positions of shape {positions.shape}")
    if stamp_ns < 0:
        raise ValueError(f"negative stamp {stamp_ns} ns")
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    w = _Writer()
    w.buf += struct.pack("<I", len(labels))
    for label, xyz in zip(labels, positions.tolist()):
        _encode_marker(w, label, xyz, sec, nanosec)
    return bytes(w.buf)


# --- decoding ---------------------------------------------------------------------------------
# Offsets count from the start of `data`, which includes the 4-byte encapsulation header, so an
# n-aligned position p satisfies (p - 4) % n == 0. One flat function with locals, because
# a method call per field costs more than the unpacking itself.
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_POSITION = struct.Struct("<3d")
# After ns: id type action (iii); then, 8-aligned, position(3d) orientation(4d) scale(3d)
# color(4f) lifetime(iI) frame_locked(?).
_IDS_SIZE = 12
_POSE_BLOCK_SIZE = 24 + 56 + 16 + 8 + 1


def _align(pos: int, size: int) -> int:
    return pos + (-(pos - 4) % size)


def _skip_string(data: memoryview, pos: int) -> int:
    pos = _align(pos, 4)
    return pos + 4 + _U32.unpack_from(data, pos)[0]


def _read_string(data: memoryview, pos: int) -> tuple[str, int]:
    pos = _align(pos, 4)
    (length,) = _U32.unpack_from(data, pos)
    start = pos + 4
    if length == 0 or start + length > len(data):
        raise CdrError(pos, f"string of length {length} does not fit")
    try:
        text = bytes(data[start:start + length - 1]).decode()
    except UnicodeDecodeError as err:  # a label or frame that is not UTF-8: bad bytes, say so
        raise CdrError(start + err.start, "string is not UTF-8") from err
    return text, start + length


def _skip_sequence(data: memoryview, pos: int, element_size: int, alignment: int) -> int:
    pos = _align(pos, 4)
    (count,) = _U32.unpack_from(data, pos)
    pos += 4
    if count:
        pos = _align(pos, alignment) + count * element_size
    return pos


def _decode_marker(data: memoryview, pos: int) -> tuple[str, tuple, str, int, int]:
    pos = _align(pos, 4)
    sec, nanosec = _STAMP.unpack_from(data, pos)
    frame_id, pos = _read_string(data, pos + 8)
    pos = _skip_string(data, pos)  # ns: the segment, derivable from the label
    pos = _align(pos, 4) + _IDS_SIZE
    pos = _align(pos, 8)
    xyz = _POSITION.unpack_from(data, pos)
    pos += _POSE_BLOCK_SIZE
    pos = _skip_sequence(data, pos, 24, 8)  # points: geometry_msgs/Point
    pos = _skip_sequence(data, pos, 16, 4)  # colors: std_msgs/ColorRGBA
    pos = _skip_string(data, pos)  # texture_resource
    pos = _align(pos, 4) + 8  # texture.header.stamp
    pos = _skip_string(data, pos)  # texture.header.frame_id
    pos = _skip_string(data, pos)  # texture.format
    pos = _skip_sequence(data, pos, 1, 1)  # texture.data
    pos = _skip_sequence(data, pos, 8, 4)  # uv_coordinates
    label, pos = _read_string(data, pos)  # text
    pos = _skip_string(data, pos)  # mesh_resource
    pos = _skip_string(data, pos)  # mesh_file.filename
    pos = _skip_sequence(data, pos, 1, 1)  # mesh_file.data
    return label, xyz, frame_id, sec * 1_000_000_000 + nanosec, pos + 1  # + mesh_use_embedded_materials


def markers_from_cdr(data: bytes) -> MarkerFrame:
    """Labels, positions, frames and stamp of MarkerArray CDR bytes, without rclpy objects."""
    if data[:4] != ENCAPSULATION_LE:
        raise CdrError(0, f"encapsulation {bytes(data[:4]).hex()}, expected little-endian CDR 00010000")
    view = memoryview(data)
    labels: list[str] = []
    rows: list[tuple] = []
    frame_ids: list[str] = []
    stamp_ns: int | None = None
    try:
        (count,) = _U32.unpack_from(view, 4)
        pos = 8
        for _ in range(count):
            label, xyz, frame_id, marker_stamp, pos = _decode_marker(view, pos)
            labels.append(label)
            rows.append(xyz)
            frame_ids.append(frame_id)
            if stamp_ns is None:
                stamp_ns = marker_stamp
    except struct.error as err:
        raise CdrError(len(data), f"message ends early ({err})") from err
    if pos > len(view):
        raise CdrError(pos, f"message of {len(view)} bytes ends early")
    positions = np.array(rows, dtype=np.float64).reshape(-1, 3)
    return MarkerFrame(labels, positions, frame_ids, stamp_ns)
