"""Live pairing of the lift estimator's inputs: fitted states with the box handle wrench.

Each fitted marker frame becomes one `LiftFrameInput` once
- the next fitted frame is there (acceleration: central difference of the neighbours' rates,
  one-sided at the ends, as the chair's pairing does), and
- a handle sample at or after its stamp is there, the handle wrench then linearly interpolated
  to the frame's stamp (the hands' load at the marker instant). A recording without
  `/box/handle_force` is recognised once the fitted frames run `NO_HANDLE_AFTER_NS` ahead with no
  handle sample ever seen: its frames go out with the hands unloaded, counted.
Nothing is dropped: `flush()` at the end of the stream releases what is left.
"""

from __future__ import annotations

import bisect
from collections import Counter, deque
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from exo_core.kinematics.fitted_state import BASE_FRAME, PoseState
from exo_core.lift.estimator import LiftFrameInput
from exo_core.models.human import HumanModel

NO_HANDLE_AFTER_NS = 500_000_000
_KEEP_HANDLE_NS = 200_000_000  # handle samples kept before the oldest pending frame


def state_vector(human: HumanModel, state: PoseState) -> tuple[np.ndarray, np.ndarray] | None:
    """The model's (q, v) from a fitted-state message (None without the base pose)."""
    if BASE_FRAME not in state.poses:
        return None
    q, v = human.q_neutral(), np.zeros(human.model.nv)
    base = state.poses[BASE_FRAME]
    q[:7] = pin.SE3ToXYZQUAT(pin.SE3(base[:3, :3], base[:3, 3]))
    if state.base_velocity is not None:
        v[:6] = state.base_velocity
    for name, angle in state.joint_positions.items():
        if name in human.idx_q:
            q[human.idx_q[name]] = angle
            v[human.idx_v[name]] = state.joint_velocities[name]
    return q, v


@dataclass
class StreamStats:
    frames: int = 0
    without_handle: int = 0
    dropped: Counter = field(default_factory=Counter)  # reason -> messages


class LiftStream:
    def __init__(self) -> None:
        self._poses: deque[tuple[int, np.ndarray, np.ndarray]] = deque()  # pending + one before
        self._released_last: tuple[int, np.ndarray] | None = None  # (stamp, v) of the last released
        self._handle_t: list[int] = []
        self._handle_w: list[np.ndarray] = []
        self.stats = StreamStats()

    def push_pose(self, stamp_ns: int, q: np.ndarray, v: np.ndarray) -> None:
        last = self._poses[-1][0] if self._poses else (self._released_last[0] if self._released_last else None)
        if last is not None and stamp_ns <= last:
            self.stats.dropped["fitted frame stamp not after the previous one"] += 1
            return
        self._poses.append((int(stamp_ns), np.asarray(q, float), np.asarray(v, float)))

    def push_handle(self, stamp_ns: int, force: np.ndarray, moment: np.ndarray) -> None:
        if self._handle_t and stamp_ns <= self._handle_t[-1]:
            self.stats.dropped["handle sample stamp not after the previous one"] += 1
            return
        self._handle_t.append(int(stamp_ns))
        self._handle_w.append(np.concatenate([force, moment]).astype(float))

    def _handle_at(self, stamp: int) -> np.ndarray | None:
        t = self._handle_t
        if not t:
            return None
        k = bisect.bisect_left(t, stamp)
        if k < len(t) and t[k] == stamp:
            return self._handle_w[k]
        if k == 0:
            return self._handle_w[0]
        if k == len(t):
            return self._handle_w[-1]
        w = (stamp - t[k - 1]) / (t[k] - t[k - 1])
        return (1.0 - w) * self._handle_w[k - 1] + w * self._handle_w[k]

    def _handle_ready(self, stamp: int) -> bool:
        if self._handle_t:
            return self._handle_t[-1] >= stamp
        return self._poses[-1][0] - stamp > NO_HANDLE_AFTER_NS

    def _release(self, index: int) -> LiftFrameInput:
        stamp, q, v = self._poses[index]
        prev = self._released_last
        nxt = self._poses[index + 1] if index + 1 < len(self._poses) else None
        lo = prev if prev is not None else (stamp, v)
        hi = (nxt[0], nxt[2]) if nxt is not None else (stamp, v)
        dt = (hi[0] - lo[0]) * 1e-9
        a = (hi[1] - lo[1]) / dt if dt > 0 else np.zeros_like(v)
        handle = self._handle_at(stamp)
        self.stats.frames += 1
        if handle is None:
            self.stats.without_handle += 1
        self._released_last = (stamp, v)
        return LiftFrameInput(stamp, q, v, a, None if handle is None else handle[:3],
                              None if handle is None else handle[3:])

    def pop_ready(self) -> list[LiftFrameInput]:
        out = []
        while len(self._poses) >= 2 and self._handle_ready(self._poses[0][0]):
            out.append(self._release(0))
            self._poses.popleft()
        self._forget_handles()
        return out

    def flush(self) -> list[LiftFrameInput]:
        out = []
        while self._poses:
            out.append(self._release(0))
            self._poses.popleft()
        return out

    def _forget_handles(self) -> None:
        if not self._poses:
            return
        k = bisect.bisect_left(self._handle_t, self._poses[0][0] - _KEEP_HANDLE_NS)
        if k > 1:
            del self._handle_t[:k - 1], self._handle_w[:k - 1]


__all__ = ["LiftStream", "NO_HANDLE_AFTER_NS", "StreamStats", "state_vector"]
