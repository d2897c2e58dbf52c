"""Offline filling of short marker gaps from the marker's own rigid cluster ("pattern fill").

A cluster's three markers sit on one rigid brace (CONTRACT.md, Markers), so while one is
occluded its offset from the cluster's visible markers changes only as the brace turns. Over a
gap we interpolate that offset, by time, between the last frame before the gap and the first
after it, and add it to the visible markers' mean: the brace's translation is measured, only
its slow turning is interpolated. Without the fill a cluster seen in part loses its orientation
term in the fit (exo_core.fitting) and the segment's angle leans on its neighbours' markers,
which carry the soft-tissue artefact; on lab trials a 0.5 s foot-marker gap had tilted the
ankle by 7 deg.

Only gaps with both ends recorded, no longer than `max_gap_s`, and with at least one marker of
the same cluster seen from the frame before to the frame after are filled; the rest are left
out of their frames, as recorded, and counted. Offline only: live, the end of a gap is not yet
known.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NS_PER_S = 1_000_000_000
ENDPOINT_FRAMES = 25  # frames each side of a gap whose offsets are averaged (0.25 s at 100 Hz)

Frame = tuple[int, tuple[str, ...], np.ndarray]  # (stamp ns, labels, (K, 3) positions)


@dataclass(frozen=True)
class GapFillSettings:
    enabled: bool = True
    max_gap_s: float = 1.0  # a longer gap: the brace may have turned too far to interpolate

    @classmethod
    def from_mapping(cls, raw: dict | None) -> "GapFillSettings":
        raw = raw or {}
        return cls(enabled=bool(raw.get("enabled", True)), max_gap_s=float(raw.get("max_gap_s", 1.0)))


@dataclass(frozen=True)
class GapFillReport:
    filled_gaps: int = 0
    filled_samples: int = 0  # marker positions added
    unfilled_gaps: int = 0  # too long, at the recording's ends, or no cluster marker to follow

    def summary(self) -> str:
        return (f"{self.filled_gaps} marker gaps ({self.filled_samples} samples) filled from their cluster, "
                f"{self.unfilled_gaps} left open")


def cluster_of(label: str) -> str:
    """`<segment>_<k>` -> `<segment>` (exoskeleton plates: `exo_<plate>_<k>` -> `exo_<plate>`)."""
    return label.rsplit("_", 1)[0]


def fill_cluster_gaps(frames: list[Frame], settings: GapFillSettings = GapFillSettings()
                      ) -> tuple[list[Frame], GapFillReport]:
    """The frames with short gaps filled (filled markers appended to their frame's labels)."""
    if not settings.enabled or len(frames) < 3:
        return frames, GapFillReport()
    labels, positions = _dense(frames)
    stamps_s = np.array([f[0] for f in frames], dtype=np.int64) / NS_PER_S
    seen = np.isfinite(positions).all(axis=2)
    clusters = [cluster_of(label) for label in labels]
    filled = np.zeros_like(seen)
    gaps_filled = gaps_left = 0
    for m in range(len(labels)):
        for start, stop in _runs(~seen[:, m]):
            donors = [k for k in range(len(labels))
                      if k != m and clusters[k] == clusters[m] and start > 0 and stop < len(frames)
                      and seen[start - 1:stop + 1, k].all()]
            if not donors or stamps_s[stop] - stamps_s[start - 1] > settings.max_gap_s:
                gaps_left += 1
                continue
            _interpolate_offset(positions, seen, stamps_s, m, donors, start, stop)
            filled[start:stop, m] = True
            gaps_filled += 1
    if not gaps_filled:
        return frames, GapFillReport(0, 0, gaps_left)
    out = []
    for t, frame in enumerate(frames):
        extra = np.flatnonzero(filled[t])
        out.append(_with_filled(frame, [labels[k] for k in extra], positions[t, extra]) if extra.size else frame)
    return out, GapFillReport(gaps_filled, int(filled.sum()), gaps_left)


def _with_filled(frame: Frame, labels: list[str], positions: np.ndarray) -> Frame:
    """The frame with the filled markers in place of its NaN rows for them, or appended."""
    stamp, frame_labels, frame_positions = frame
    fill = dict(zip(labels, positions))
    kept = [k for k, label in enumerate(frame_labels) if label not in fill]
    return (stamp, tuple(frame_labels[k] for k in kept) + tuple(labels),
            np.vstack([np.asarray(frame_positions)[kept], positions]))


def _interpolate_offset(positions: np.ndarray, seen: np.ndarray, stamps_s: np.ndarray, marker: int,
                        donors: list[int], start: int, stop: int) -> None:
    """positions[start:stop, marker] = donors' mean + the offset interpolated by time between
    its averages over the ENDPOINT_FRAMES seen frames on each side (one frame's offset would
    carry that frame's noise, ~2 mm here, into the whole gap as a bias)."""
    anchor = positions[:, donors].mean(axis=1)
    usable = seen[:, marker] & seen[:, donors].all(axis=1)

    def mean_offset(frames: range) -> tuple[np.ndarray, float]:
        picked = [k for k in frames if usable[k]]
        return (positions[picked, marker] - anchor[picked]).mean(axis=0), float(stamps_s[picked].mean())

    before, t_before = mean_offset(range(max(0, start - ENDPOINT_FRAMES), start))
    after, t_after = mean_offset(range(stop, min(len(stamps_s), stop + ENDPOINT_FRAMES)))
    w = ((stamps_s[start:stop] - t_before) / (t_after - t_before))[:, None]
    positions[start:stop, marker] = anchor[start:stop] + (1.0 - w) * before + w * after


def _dense(frames: list[Frame]) -> tuple[list[str], np.ndarray]:
    """All labels, and (T, N, 3) positions with NaN where a label is missing or NaN."""
    labels = sorted({label for _, frame_labels, _ in frames for label in frame_labels})
    column = {label: k for k, label in enumerate(labels)}
    out = np.full((len(frames), len(labels), 3), np.nan)
    for t, (_, frame_labels, frame_positions) in enumerate(frames):
        out[t, [column[label] for label in frame_labels]] = frame_positions
    return labels, out


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) of each run of True."""
    edges = np.diff(np.r_[0, mask.astype(np.int8), 0])
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()))
