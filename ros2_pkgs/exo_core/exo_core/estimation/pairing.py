"""Approximate-time pairing of pressure-mat frames with fitted joint states, by stamp.

The mats run at 60 Hz and the fitted kinematics at the marker rate (100 Hz), on independent
clocks of the same acquisition, so no stamps coincide. Each mat frame is paired with the joint
state nearest to it in stamp, if that one lies within `tolerance_ns`; the default, 6 ms, is a
little over half the 100 Hz joint-state period, so a joint-state stream without gaps always
pairs and one with a gap of two or more samples does not (we would rather drop a frame and say
so than estimate with kinematics from another moment). The two mats of one acquisition carry
the same stamp; they are matched within `mat_tolerance_ns` (default 2 ms, far below the 16.7 ms
mat period).

A mat frame is released as soon as its nearest joint state is known (issue 12, live latency):
once a joint state at or after its stamp is there (states arrive in stamp order, so the two
around the stamp are final), or earlier, when the newest state lies less than half the
stream's own spacing before the stamp (the next one, at least 0.9 spacings later, cannot be
nearer); else when the stream has passed the stamp by more than the tolerance. The pairing is
the same in a batch run, where every state is there first: only when a frame is released
differs. The stream's spacing is the median of its last intervals, not an assumed rate.

Accelerations (issue 10): the slope of the least-squares line through the velocities of the
paired joint state and the 2 h before it (h = `half_window`, at their actual stamps). The
window trails the paired state, so no frame waits for later joint states (the output latency
stays the pairing's); the price is a lag of the acceleration, not of the frame: the line's
slope is that of its centre, h joint states before the frame, and the fitter's rates are
themselves late (filters.LiveDerivatives: half a frame and the 6 Hz Butterworth's 37.5 ms,
lift.stream.velocity_delay_s), so at 100 Hz the acceleration is that of 42 + 10 h ms before
the frame. The noise is the fit's marker noise differentiated twice: its sd falls about as the
window's span to the power -2.5 (white noise; -3 dB of the chain at 4.3 Hz for h = 5, 2.3 Hz
for h = 12). config/estimator.yaml sets h for the live graph from measurements on held-out
recordings (docs/notes/s8-hipsd.md): a central difference (h = 1) made the live support jitter
by 2.6 % BW (sd) in quiet sitting; h = 5 left S4's hip moment at 2.4 N m (sd); h = 12 (162 ms)
brings it under 1.5 N m, the sit-downs' hip error no worse. A Pairer made without h takes
the config's, so the offline replay pairs as the node does (on zero-lag rates the lag is then
10 h ms). h = 1 is a three-sample line.

Left mat: CONTRACT.md says a recording with only the right mat means the left one is its mirror
image. Mirroring about the sagittal plane keeps row and column indices (column 0 is lateral on
both mats), so the mirror is the same image. With `left_mat="auto"` a right frame is mirrored
only while no left frame has ever been seen; once one has, a missing left frame is a drop.

Nothing here knows about ROS: stamps are integers in ns, images numpy arrays.
"""

from __future__ import annotations

import bisect
from collections import Counter
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from exo_core import config

LeftMatMode = Literal["auto", "required", "mirror"]

DEFAULT_TOLERANCE_NS: int = 6_000_000
DEFAULT_MAT_TOLERANCE_NS: int = 2_000_000
DEFAULT_HALF_WINDOW: int = 5  # without config/estimator.yaml pairing.acceleration_half_window
# Joint states older than this behind the newest mat frame are no longer needed.
_KEEP_JOINTS_NS: int = 1_000_000_000
# The next joint state is expected no sooner than this fraction of the stream's median spacing.
_SPACING_JITTER: float = 0.9
_SPACING_SAMPLES: int = 16
# Auto mode: no left frame after this much of the right stream means a right-only recording.
_MIRROR_AFTER_NS: int = 2_000_000_000  # > a subscription batch of frames (64 at 60 Hz ~ 1 s)


@dataclass(frozen=True)
class JointSample:
    """One fitted kinematic state: generalized positions (nq) and velocities (nv)."""

    stamp_ns: int
    q: np.ndarray
    v: np.ndarray


@dataclass(frozen=True)
class PairedFrame:
    """A mat acquisition with the kinematics of the same moment."""

    stamp_ns: int  # the mat frame's stamp: every output computed from it carries this stamp
    right: np.ndarray  # (40, 20) Pa
    left: np.ndarray  # (40, 20) Pa
    left_mirrored: bool
    joints: JointSample
    qdd: np.ndarray  # (nv,) generalized accelerations
    offset_ns: int  # joint stamp minus mat stamp


@dataclass
class PairingStats:
    """What the pairer did: frames paired, and frames dropped by reason."""

    paired: int = 0
    dropped: Counter = field(default_factory=Counter)

    @property
    def dropped_total(self) -> int:
        return sum(self.dropped.values())


class Pairer:
    """Buffers mat frames and joint states and releases pairs in stamp order."""

    def __init__(
        self,
        tolerance_ns: int = DEFAULT_TOLERANCE_NS,
        mat_tolerance_ns: int = DEFAULT_MAT_TOLERANCE_NS,
        left_mat: LeftMatMode = "auto",
        half_window: int | None = None,
    ) -> None:
        half_window = configured_half_window() if half_window is None else half_window
        if half_window < 1:
            raise ValueError(f"acceleration half window must be >= 1 joint state, got {half_window}")
        self.half_window = int(half_window)
        self.tolerance_ns = int(tolerance_ns)
        self.mat_tolerance_ns = int(mat_tolerance_ns)
        self.left_mat = left_mat
        self.stats = PairingStats()
        self._joint_stamps: list[int] = []
        self._joints: list[JointSample] = []
        self._mats: dict[str, dict[int, np.ndarray]] = {"right": {}, "left": {}}
        self._seen_left = False
        self._newest_left: int | None = None
        self._newest_right: int = -(2**62)
        self._last_released_ns: int | None = None

    # -- input ---------------------------------------------------------------------------
    def push_joints(self, sample: JointSample) -> None:
        """Add a joint state; a repeated stamp replaces nothing and is counted."""
        k = bisect.bisect_left(self._joint_stamps, sample.stamp_ns)
        if k < len(self._joint_stamps) and self._joint_stamps[k] == sample.stamp_ns:
            self.stats.dropped["joint state with repeated stamp"] += 1
            return
        self._joint_stamps.insert(k, sample.stamp_ns)
        self._joints.insert(k, sample)

    def push_mat(self, side: str, stamp_ns: int, image: np.ndarray) -> None:
        """Add a mat frame of `side` ("right" or "left")."""
        if side == "left":
            self._seen_left = True
            self._newest_left = stamp_ns if self._newest_left is None else max(self._newest_left, stamp_ns)
        else:
            self._newest_right = max(self._newest_right, stamp_ns)
        if self._last_released_ns is not None and stamp_ns <= self._last_released_ns:
            self.stats.dropped[f"{side} mat frame older than one already estimated"] += 1
            return
        match = self._find_mat(side, stamp_ns)
        if match is not None:
            self.stats.dropped[f"{side} mat frame with repeated stamp"] += 1
            return
        self._mats[side][int(stamp_ns)] = np.asarray(image, dtype=float)

    # -- output --------------------------------------------------------------------------
    def pop_ready(self) -> list[PairedFrame]:
        """Release every right-mat frame whose pairing is decided, oldest first."""
        out: list[PairedFrame] = []
        for stamp in sorted(self._mats["right"]):
            decision = self._decide(stamp)
            if decision == "wait":
                break
            image = self._mats["right"].pop(stamp)
            if decision == "pair":
                frame = self._pair(stamp, image)
                if frame is not None:
                    out.append(frame)
            self._last_released_ns = stamp
        self._forget_old()
        return out

    def flush(self) -> list[PairedFrame]:
        """End of stream: release what can still pair; count the rest as dropped."""
        out: list[PairedFrame] = []
        for stamp in sorted(self._mats["right"]):
            image = self._mats["right"].pop(stamp)
            frame = self._pair(stamp, image)
            if frame is not None:
                out.append(frame)
        for stamp in self._mats["left"]:
            self.stats.dropped["left mat frame without a right frame"] += 1
        self._mats["left"].clear()
        return out

    # -- internals -----------------------------------------------------------------------
    def _find_mat(self, side: str, stamp_ns: int) -> int | None:
        for s in self._mats[side]:
            if abs(s - stamp_ns) <= self.mat_tolerance_ns:
                return s
        return None

    def _decide(self, stamp: int) -> str:
        """"pair" once the stamp's nearest joint state is known (module docstring) and the left
        frame of the acquisition is there, or known not to come.

        Topics are delivered independently, so the left frame may trail the right one:
        it is known lost once a newer left frame has arrived, and a recording without a left
        mat is recognised (auto mode) once the right stream is `_MIRROR_AFTER_NS` ahead with
        no left frame ever seen.
        """
        if not self._nearest_known(stamp):
            return "wait"
        if self.left_mat == "mirror" or self._find_mat("left", stamp) is not None:
            return "pair"
        if self._newest_left is not None and self._newest_left > stamp + self.mat_tolerance_ns:
            return "pair"
        if self.left_mat == "auto" and self._newest_left is None and self._newest_right - stamp > _MIRROR_AFTER_NS:
            return "pair"
        return "wait"

    def _nearest_known(self, stamp: int) -> bool:
        """No joint state still to come can be nearer to `stamp` than one already here."""
        if not self._joint_stamps:
            return False
        newest = self._joint_stamps[-1]
        if newest >= stamp or newest > stamp + self.tolerance_ns:
            return True
        spacing = self._spacing()
        return spacing is not None and stamp - newest < 0.5 * _SPACING_JITTER * spacing

    def _spacing(self) -> float | None:
        """Median interval (ns) of the newest joint states; None with too few to tell."""
        recent = self._joint_stamps[-_SPACING_SAMPLES:]
        return float(np.median(np.diff(recent))) if len(recent) >= 3 else None

    def _nearest(self, stamp: int) -> tuple[int, int] | None:
        """(index, |offset|) of the joint state nearest to `stamp`."""
        if not self._joint_stamps:
            return None
        k = bisect.bisect_left(self._joint_stamps, stamp)
        candidates = [i for i in (k - 1, k) if 0 <= i < len(self._joint_stamps)]
        best = min(candidates, key=lambda i: abs(self._joint_stamps[i] - stamp))
        return best, abs(self._joint_stamps[best] - stamp)

    def _pair(self, stamp: int, right: np.ndarray) -> PairedFrame | None:
        left_stamp = self._find_mat("left", stamp)
        left = self._mats["left"].pop(left_stamp) if left_stamp is not None else None
        mirrored = False
        if left is None:
            if self.left_mat == "required" or (self.left_mat == "auto" and self._seen_left):
                self.stats.dropped["left mat frame missing"] += 1
                return None
            left, mirrored = right, True
        nearest = self._nearest(stamp)
        if nearest is None or nearest[1] > self.tolerance_ns:
            self.stats.dropped[f"no joint state within {self.tolerance_ns / 1e6:g} ms"] += 1
            return None
        joints = self._joints[nearest[0]]
        self.stats.paired += 1
        return PairedFrame(
            stamp_ns=stamp,
            right=right,
            left=left,
            left_mirrored=mirrored,
            joints=joints,
            qdd=self._acceleration(nearest[0]),
            offset_ns=joints.stamp_ns - stamp,
        )

    def _acceleration(self, k: int) -> np.ndarray:
        """Slope of the line through the velocities of joint state k and the 2 h before it."""
        lo = max(k - 2 * self.half_window, 0)
        return least_squares_slope(np.array(self._joint_stamps[lo:k + 1]),
                                   np.array([j.v for j in self._joints[lo:k + 1]]))

    def _forget_old(self) -> None:
        """Drop joint states no pending mat frame can need, and stale left frames."""
        if self._last_released_ns is None:
            return
        horizon = self._last_released_ns - _KEEP_JOINTS_NS
        k = bisect.bisect_left(self._joint_stamps, horizon)
        del self._joint_stamps[:k], self._joints[:k]
        for s in [s for s in self._mats["left"] if s < self._last_released_ns - self.mat_tolerance_ns]:
            del self._mats["left"][s]
            self.stats.dropped["left mat frame without a right frame"] += 1


def configured_half_window() -> int:
    """config/estimator.yaml pairing.acceleration_half_window (DEFAULT_HALF_WINDOW without it)."""
    return int(config.load("estimator").get("pairing", {}).get("acceleration_half_window", DEFAULT_HALF_WINDOW))


def least_squares_slope(stamps_ns: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Slope (per second) of the least-squares line through `values` (n, m) at `stamps_ns`
    (n,); zeros for fewer than two samples. A line's slope is the same wherever it is read, so
    it estimates the derivative at the samples' mean stamp."""
    values = np.asarray(values, dtype=float)
    if len(stamps_ns) < 2:
        return np.zeros(values.shape[1:])
    t = np.asarray(stamps_ns, dtype=np.int64) * 1e-9
    t = t - t.mean()
    return (t @ (values - values.mean(axis=0))) / (t @ t)
