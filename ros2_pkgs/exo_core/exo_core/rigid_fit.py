"""Poses of rigid marker plates: exoskeleton segments whose markers sit at known places.

CONTRACT.md, Devices: exoskeleton markers are on rigid plates at positions the device's
drawings give (models/chair.py `marker_positions_local`). A segment's world pose is then the
rigid transform that best maps its plate's markers onto the measured ones (least squares,
Kabsch/Horn via an SVD), which is eq. (1) of seed 001 for one free rigid body. At least
three markers of a plate (not collinear) must be seen; otherwise the segment is left out of
that frame and reported as unseen.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exo_core.calibration import MarkerLayout


@dataclass(frozen=True)
class PlatePoses:
    """One frame's plate poses: segment -> 4x4 world-from-segment, and fit residuals."""

    poses: dict[str, np.ndarray]
    rms_m: dict[str, float]  # RMS marker residual per fitted segment
    unseen: tuple[str, ...]  # segments with fewer than three markers seen


def rigid_transform(local: np.ndarray, measured: np.ndarray) -> np.ndarray:
    """4x4 T minimising sum ||T local_i - measured_i||^2 over (K, 3) point pairs, K >= 3."""
    cl, cm = local.mean(axis=0), measured.mean(axis=0)
    u, _s, vt = np.linalg.svd((local - cl).T @ (measured - cm))
    d = np.sign(np.linalg.det(vt.T @ u.T))  # a reflection is never a pose
    rotation = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    pose = np.eye(4)
    pose[:3, :3] = rotation
    pose[:3, 3] = cm - rotation @ cl
    return pose


class PlateFitter:
    """Fits every segment of a known-plate layout in each frame."""

    def __init__(self, layout: MarkerLayout) -> None:
        self.layout = layout
        self._index = layout.index()
        self._by_segment: dict[str, np.ndarray] = {}
        for segment in dict.fromkeys(layout.segments):
            self._by_segment[segment] = np.array([i for i, s in enumerate(layout.segments) if s == segment])

    @property
    def segments(self) -> tuple[str, ...]:
        return tuple(self._by_segment)

    def fit(self, labels: list[str] | tuple[str, ...], positions: np.ndarray) -> PlatePoses:
        measured = np.full((len(self.layout.labels), 3), np.nan)
        positions = np.asarray(positions, dtype=float).reshape(-1, 3)
        for label, p in zip(labels, positions):
            i = self._index.get(label)
            if i is not None:
                measured[i] = p
        seen = np.isfinite(measured).all(axis=1)
        poses, rms, unseen = {}, {}, []
        for segment, idx in self._by_segment.items():
            use = idx[seen[idx]]
            if len(use) < 3 or np.linalg.matrix_rank(self.layout.local[use] - self.layout.local[use].mean(0), tol=1e-6) < 2:
                unseen.append(segment)
                continue
            pose = rigid_transform(self.layout.local[use], measured[use])
            fitted = self.layout.local[use] @ pose[:3, :3].T + pose[:3, 3]
            poses[segment] = pose
            rms[segment] = float(np.sqrt(((fitted - measured[use]) ** 2).sum(axis=1).mean()))
        return PlatePoses(poses, rms, tuple(unseen))
