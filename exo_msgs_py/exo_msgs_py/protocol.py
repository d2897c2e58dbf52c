"""The fixed vocabulary of a recording (CONTRACT.md v1): marker labels, frames, mat layout."""

from __future__ import annotations

import zlib

WORLD_FRAME = "world"
MARKER_DIAMETER_M = 0.014  # drawn marker size in rviz only; a typical passive marker sphere

# --- pressure mat -----------------------------------------------------------------------------
MAT_ROWS = 40  # row 0 at the rear edge of the seat
MAT_COLS = 20  # column 0 at the lateral edge
MAT_SHAPE = (MAT_ROWS, MAT_COLS)
MAT_ENCODING = "32FC1"
MAT_STEP = MAT_COLS * 4  # bytes per row of float32


def mat_frame(side: str) -> str:
    return f"pressure_mat_{side}"


def force_plate_frame(name: str) -> str:
    return f"force_plate_{name}"


# --- markers ----------------------------------------------------------------------------------
HUMAN_SEGMENTS = (
    "pelvis", "trunk_mid", "trunk_upper", "head",
    "r_thigh", "r_shank", "r_foot", "l_thigh", "l_shank", "l_foot",
    "r_upper_arm", "r_forearm", "l_upper_arm", "l_forearm",
)
CHAIR_SEGMENTS = (
    "exo_r_seat", "exo_r_upper", "exo_r_lower", "exo_l_seat", "exo_l_upper", "exo_l_lower",
)
SPINAL_SEGMENTS = ("exo_pelvis", "exo_r_thigh_cuff", "exo_l_thigh_cuff", "exo_torso_plate")
SEGMENTS = HUMAN_SEGMENTS + CHAIR_SEGMENTS + SPINAL_SEGMENTS
MARKERS_PER_SEGMENT = 3  # a rigid cluster of three per segment gives its orientation

# The order of this table is frozen: a label's marker id is its position in it (plus one), so
# ids stay the same across recordings, tools and versions. Append, never reorder.
PROTOCOL_LABELS = tuple(
    f"{segment}_{k}" for segment in SEGMENTS for k in range(1, MARKERS_PER_SEGMENT + 1)
)
_PROTOCOL_IDS = {label: index + 1 for index, label in enumerate(PROTOCOL_LABELS)}
PROTOCOL_LABEL_SET = frozenset(PROTOCOL_LABELS)
# Labels outside the table get ids from a hash, kept clear of the table's range.
_HASHED_ID_BASE = 1000
_HASHED_ID_SPAN = 2**31 - 1 - _HASHED_ID_BASE


def label_segment(label: str) -> str:
    """`r_thigh_2` -> `r_thigh` (the label without its trailing `_k`)."""
    segment, sep, _ = label.rpartition("_")
    return segment if sep else label


def marker_id(label: str) -> int:
    """A stable int32 per label: its protocol table position, else a CRC-32 hash of it."""
    protocol_id = _PROTOCOL_IDS.get(label)
    if protocol_id is not None:
        return protocol_id
    return _HASHED_ID_BASE + zlib.crc32(label.encode()) % _HASHED_ID_SPAN


def is_protocol_label(label: str) -> bool:
    return label in PROTOCOL_LABEL_SET
