"""The plain in-memory recording the lab produces: the seam between the lab and MCAP.

`RecordingStreams` holds the `/recording/info` mapping and, per topic, int64 stamps (ns) and
numpy payloads in the contract's units and frames. The `exo simulate` command turns it into an
MCAP with exo_msgs_py; nothing here knows about ROS messages.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Union

import numpy as np


class StreamError(ValueError):
    """A stream whose arrays disagree with each other or with the contract."""

    def __init__(self, topic: str, problem: str) -> None:
        super().__init__(f"{topic}: {problem}")
        self.topic, self.problem = topic, problem


def _check_stamps(topic: str, stamps: np.ndarray, n: int) -> None:
    if stamps.dtype != np.int64 or stamps.shape != (n,):
        raise StreamError(topic, f"stamps must be int64 of shape ({n},), got {stamps.dtype} {stamps.shape}")


@dataclass(frozen=True)
class ImageStream:
    """Pressure images (F, 40, 20) float32 Pa, frame `frame_id`."""

    stamps: np.ndarray
    frame_id: str
    images: np.ndarray

    def check(self, topic: str) -> None:
        _check_stamps(topic, self.stamps, self.images.shape[0])
        if self.images.shape[1:] != (40, 20) or self.images.dtype != np.float32:
            raise StreamError(topic, f"images must be float32 (F, 40, 20), got {self.images.dtype} {self.images.shape}")


@dataclass(frozen=True)
class MarkerStream:
    """Marker positions (F, N, 3) m in `world` (NaN = reported as NaN) and which markers are in
    each frame's message at all (F, N)."""

    stamps: np.ndarray
    labels: tuple[str, ...]
    positions: np.ndarray
    present: np.ndarray

    def check(self, topic: str) -> None:
        _check_stamps(topic, self.stamps, self.positions.shape[0])
        if self.positions.shape[1:] != (len(self.labels), 3) or self.present.shape != self.positions.shape[:2]:
            raise StreamError(topic, "positions / present do not match the labels")


@dataclass(frozen=True)
class WrenchStream:
    """Force (F, 3) N and torque (F, 3) N m in frame `frame_id`."""

    stamps: np.ndarray
    frame_id: str
    force: np.ndarray
    torque: np.ndarray

    def check(self, topic: str) -> None:
        _check_stamps(topic, self.stamps, self.force.shape[0])
        if self.force.shape != self.torque.shape or self.force.shape[1:] != (3,):
            raise StreamError(topic, "force and torque must both be (F, 3)")


@dataclass(frozen=True)
class JointStream:
    """Joint positions (F, J) with names (J,)."""

    stamps: np.ndarray
    names: tuple[str, ...]
    position: np.ndarray

    def check(self, topic: str) -> None:
        _check_stamps(topic, self.stamps, self.position.shape[0])
        if self.position.shape[1:] != (len(self.names),):
            raise StreamError(topic, "position columns do not match the names")


Stream = Union[ImageStream, MarkerStream, WrenchStream, JointStream]


@dataclass(frozen=True)
class RecordingStreams:
    """`info` is the `/recording/info` mapping; `start_ns` its stamp (the first stamp)."""

    info: dict
    start_ns: int
    streams: dict[str, Stream] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for topic, stream in self.streams.items():
            stream.check(topic)
            if stream.stamps.size and (np.any(np.diff(stream.stamps) <= 0) or stream.stamps[0] < self.start_ns):
                raise StreamError(topic, "stamps must increase strictly and not precede the info message")

    def write_order(self) -> list[tuple[str, int]]:
        """(topic, frame index) of every message in stamp order; ties keep topic order, so the
        order (and the file) is the same on every run."""
        topics = list(self.streams)
        stamps = np.concatenate([self.streams[t].stamps for t in topics])
        which = np.concatenate([np.full(self.streams[t].stamps.size, k) for k, t in enumerate(topics)])
        index = np.concatenate([np.arange(self.streams[t].stamps.size) for t in topics])
        order = np.lexsort((index, which, stamps))
        return [(topics[which[k]], int(index[k])) for k in order]
