"""Geometry of the chairless-chair seat pad and of the pressure mat lying on it.

CONTRACT.md, Devices: the pad is 0.205 m long along the thigh and 0.11 m wide, a trough whose
cross section is a circular arc of radius 0.08 m across the width and straight along the
length. Frame `exo_<s>_seat`: origin at the centre of the pad's rear edge on its surface, x
toward the front edge, z the outward surface normal at the origin, y the subject's left on
both pads.

The 40 x 20 mat (cell pitch 5.1 mm, seed 000 section 2.1) is centred on the pad. Mat
coordinates are measured on the surface: x from the mat's rear edge, y from its lateral edge
toward the medial edge. The pad width is read as arc length, as a mat bent into the trough
measures it.

Because the trough is concave toward the thigh, its centre of curvature lies on the outward
normal side, at z = +R above the centre line: a surface point at signed arc length s (toward
the pad's +y) is at (y, z) = (R sin(s/R), R (1 - cos(s/R))) with outward normal
(0, -sin(s/R), cos(s/R)), which points at the axis of the trough.
"""

from dataclasses import dataclass
from typing import Literal

import numpy as np

Side = Literal["right", "left"]

PAD_LENGTH_M: float = 0.205
PAD_WIDTH_M: float = 0.11  # arc length across the trough
PAD_RADIUS_M: float = 0.08
MAT_ROWS: int = 40
MAT_COLS: int = 20
CELL_PITCH_M: float = 0.0051
MAT_LENGTH_M: float = MAT_ROWS * CELL_PITCH_M  # 0.204 m
MAT_WIDTH_M: float = MAT_COLS * CELL_PITCH_M  # 0.102 m
CELL_AREA_M2: float = CELL_PITCH_M**2
# The mat is centred on the pad along its length: its rear edge sits this far in front of the
# pad's rear edge.
MAT_X_OFFSET_M: float = 0.5 * (PAD_LENGTH_M - MAT_LENGTH_M)


@dataclass(frozen=True)
class PadGrid:
    """Cell centres, outward normals and tangents of one pad's mat, in the pad frame.

    Arrays are (40, 20, 3), indexed [row, column] as the mat image is: row 0 at the rear edge,
    column 0 at the lateral edge.
    """

    side: Side
    centres: np.ndarray
    normals: np.ndarray
    along: np.ndarray  # unit tangent toward the front edge (pad x)
    across: np.ndarray  # unit tangent toward the pad's +y, in the surface

    def flat(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(800, 3) views in row-major cell order, the order of the mat image's data."""
        return tuple(a.reshape(-1, 3) for a in (self.centres, self.normals, self.along, self.across))


def arc_length_from_mat_y(mat_y: np.ndarray | float, side: Side) -> np.ndarray:
    """Signed arc length toward the pad's +y of a point `mat_y` from the mat's lateral edge.

    The lateral edge is at -y on the right pad and at +y on the left one (CONTRACT.md).
    """
    offset = np.asarray(mat_y, dtype=float) - 0.5 * MAT_WIDTH_M
    return offset if side == "right" else -offset


def surface_point(x_pad: np.ndarray | float, s: np.ndarray | float) -> np.ndarray:
    """Point of the pad surface at pad x and signed arc length s, in the pad frame (..., 3)."""
    x_pad, s = np.broadcast_arrays(np.asarray(x_pad, float), np.asarray(s, float))
    phi = s / PAD_RADIUS_M
    return np.stack([x_pad, PAD_RADIUS_M * np.sin(phi), PAD_RADIUS_M * (1.0 - np.cos(phi))], axis=-1)


def surface_normal(s: np.ndarray | float) -> np.ndarray:
    """Outward unit normal of the pad surface at signed arc length s (..., 3)."""
    phi = np.asarray(s, float) / PAD_RADIUS_M
    return np.stack([np.zeros_like(phi), -np.sin(phi), np.cos(phi)], axis=-1)


def mat_to_pad(mat_xy: np.ndarray, side: Side) -> np.ndarray:
    """Mat surface coordinates (..., 2) to points of the pad surface in the pad frame (..., 3)."""
    mat_xy = np.asarray(mat_xy, float)
    return surface_point(mat_xy[..., 0] + MAT_X_OFFSET_M, arc_length_from_mat_y(mat_xy[..., 1], side))


def cell_centres_mat() -> np.ndarray:
    """(40, 20, 2) mat coordinates of the cell centres: ((i + 0.5) p, (j + 0.5) p)."""
    i, j = np.meshgrid(np.arange(MAT_ROWS), np.arange(MAT_COLS), indexing="ij")
    return np.stack([(i + 0.5) * CELL_PITCH_M, (j + 0.5) * CELL_PITCH_M], axis=-1)


def pad_grid(side: Side) -> PadGrid:
    """The 40 x 20 virtual force plates of seed 000 section 2.3, one per mat cell."""
    mat = cell_centres_mat()
    s = arc_length_from_mat_y(mat[..., 1], side)
    normals = surface_normal(s)
    phi = s / PAD_RADIUS_M
    across = np.stack([np.zeros_like(phi), np.cos(phi), np.sin(phi)], axis=-1)
    along = np.broadcast_to(np.array([1.0, 0.0, 0.0]), normals.shape).copy()
    return PadGrid(side=side, centres=mat_to_pad(mat, side), normals=normals, along=along, across=across)


def strength_gradient(s0: float, c1: float, c2: float) -> np.ndarray:
    """Seed 000 eq. (1) for an active cell: S_ij = S0 [c1 + (i - 1)(c2 - c1)/39], i = 1 at the rear.

    Returns the (40,) strength per row (row 0 = rear = paper's i = 1); a cell whose measured
    pressure is zero gets strength 0, which the caller applies with the mat image.
    """
    rows = np.arange(MAT_ROWS)
    return s0 * (c1 + rows * (c2 - c1) / (MAT_ROWS - 1))
