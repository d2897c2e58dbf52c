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

from exo_core.kinematics.calibration import MarkerLayout


@dataclass(frozen=True)
class PlatePoses:
    """One frame's plate poses: segment -> 4x4 world-from-segment, and fit residuals."""

    poses: dict[str, np.ndarray]
    rms_m: dict[str, float]  # RMS marker residual per fitted segment
    unseen: tuple[str, ...]  # segments with fewer than three markers seen


def rigid_transform(local: np.ndarray, measured: np.ndarray) -> np.ndarray:
    """4x4 T minimising sum ||T local_i - measured_i||^2 over (K, 3) point pairs, K >= 3."""
    return rigid_transforms(local[None], measured[None])[0]


def rigid_transforms(local: np.ndarray, measured: np.ndarray) -> np.ndarray:
    """(S, 4, 4) best rigid transforms of S point sets at once, (S, K, 3) each (Kabsch/Horn).

    Batched because a frame has several plates and numpy's per-call overhead, not the 3 x 3
    SVDs, was the cost (~3 ms a frame one plate at a time)."""
    cl, cm = local.mean(axis=1, keepdims=True), measured.mean(axis=1, keepdims=True)
    u, _s, vt = np.linalg.svd(np.einsum("ski,skj->sij", local - cl, measured - cm))
    v, ut = np.swapaxes(vt, 1, 2), np.swapaxes(u, 1, 2)
    d = np.sign(np.linalg.det(v @ ut))  # a reflection is never a pose
    v[:, :, 2] *= d[:, None]
    rotation = v @ ut
    poses = np.tile(np.eye(4), (len(local), 1, 1))
    poses[:, :3, :3] = rotation
    poses[:, :3, 3] = cm[:, 0] - np.einsum("sij,sj->si", rotation, cl[:, 0])
    return poses


def _spans_a_plane(points: np.ndarray) -> bool:
    """At least three points, not all on one line: a plate pose is then determined."""
    return len(points) >= 3 and np.linalg.matrix_rank(points - points.mean(axis=0), tol=1e-6) >= 2


class PlateFitter:
    """Fits every segment of a known-plate layout in each frame."""

    def __init__(self, layout: MarkerLayout) -> None:
        self.layout = layout
        self._index = layout.index()
        self._by_segment: dict[str, np.ndarray] = {}
        for segment in dict.fromkeys(layout.segments):
            self._by_segment[segment] = np.array([i for i, s in enumerate(layout.segments) if s == segment])
        # Plates of one marker count fit together while all their markers are seen (the usual
        # frame); any other plate, or one with a marker missing, is fitted on its own.
        self._whole = {seg: _spans_a_plane(layout.local[idx]) for seg, idx in self._by_segment.items()}
        self._placements: dict[tuple[str, ...], tuple[np.ndarray, np.ndarray]] = {}

    @property
    def segments(self) -> tuple[str, ...]:
        return tuple(self._by_segment)

    def _placement(self, labels: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
        """(rows of the frame, slots of the layout) of the plate markers among `labels`; cached
        per label set, which repeats from frame to frame."""
        cached = self._placements.get(labels)
        if cached is None:
            pairs = [(r, self._index[label]) for r, label in enumerate(labels) if label in self._index]
            cached = tuple(np.array(c, dtype=int) for c in zip(*pairs)) if pairs else (np.zeros(0, int),) * 2
            if len(self._placements) > 256:  # occlusions vary the set: keep the recent ones
                self._placements.clear()
            self._placements[labels] = cached
        return cached

    def fit(self, labels: list[str] | tuple[str, ...], positions: np.ndarray) -> PlatePoses:
        measured = np.full((len(self.layout.labels), 3), np.nan)
        rows, slots = self._placement(tuple(labels))
        measured[slots] = np.asarray(positions, dtype=float).reshape(-1, 3)[rows]
        seen = np.isfinite(measured).all(axis=1)
        groups: dict[int, list[tuple[str, np.ndarray]]] = {}
        unseen = []
        for segment, idx in self._by_segment.items():
            use = idx[seen[idx]]
            complete = len(use) == len(idx) and self._whole[segment]
            if complete or _spans_a_plane(self.layout.local[use]):
                groups.setdefault(len(use) if complete else -len(groups) - 1, []).append((segment, use))
            else:
                unseen.append(segment)
        poses, rms = {}, {}
        for members in groups.values():
            local = np.array([self.layout.local[use] for _, use in members])
            target = np.array([measured[use] for _, use in members])
            fitted_poses = rigid_transforms(local, target)
            fitted = np.einsum("sij,skj->ski", fitted_poses[:, :3, :3], local) + fitted_poses[:, None, :3, 3]
            errors = np.sqrt(((fitted - target) ** 2).sum(axis=2).mean(axis=1))
            for (segment, _), pose, error in zip(members, fitted_poses, errors):
                poses[segment] = pose
                rms[segment] = float(error)
        return PlatePoses({s: poses[s] for s in self._by_segment if s in poses},
                          {s: rms[s] for s in self._by_segment if s in rms}, tuple(unseen))
