"""The chair estimator's live intake, free of ROS: what the interface_estimator node keeps of
its inputs between arrival and estimate.

- `PlateSamples`: one force plate's samples in stamp order, a mat frame's window by bisection;
- `StaticTrialSplit`: with live_first, which fitted states and mat frames are the static
  trial's (the fitter publishes that trial after the live frames);
- `FittedStates`: fitted-state messages as the model's (q, v) and each frame's pad and
  lower-half poses, carried on the thigh / pad while their markers are unseen, and (with a
  fallback) placed exactly as one stamp-ordered join would place them.
"""

from __future__ import annotations

import math
from bisect import bisect_left
from collections import OrderedDict

import numpy as np
import pinocchio as pin

from exo_core.estimation.pairing import JointSample
from exo_core.kinematics.fitted_state import BASE_FRAME, PoseState, state_vector
from exo_core.models.chair import relative_pose
from exo_core.models.human import HumanModel

SIDES = ("right", "left")
# Fitted frames whose pad poses are kept for pairing: the fitter publishes its whole
# calibration window (2 s, 200 frames) in one burst after calibrating.
_JOIN_LIMIT = 3000
# A frame whose pad markers were occluded carries each pad on its thigh: the pad is strapped
# under the thigh, so the last seen pad-in-thigh placement (kept for up to PAD_HOLD_NS) is
# moved with the thigh's fitted pose.
PAD_HOLD_NS = 2_000_000_000

class PlateSamples:
    """One plate's samples (stamp, six wrench values) in arrival order, which is stamp order;
    samples that can serve no frame any more are dropped from the front. A frame's window is
    found by bisection (a numpy array of every kept stamp per frame was ~6 % of the node)."""

    def __init__(self, keep_max: int) -> None:
        self._keep_max = keep_max
        self._stamps: list[int] = []
        self._wrenches: list[tuple[float, ...]] = []
        self._start = 0  # samples before this index are dropped

    def __len__(self) -> int:
        return len(self._stamps) - self._start

    def add(self, stamp_ns: int, wrench: tuple[float, ...], horizon_ns: int) -> None:
        """Keep a sample; drop those older than `horizon_ns` or beyond `keep_max`."""
        self._stamps.append(stamp_ns)
        self._wrenches.append(wrench)
        stamps, start, n = self._stamps, self._start, len(self._stamps)
        while start < n and (stamps[start] < horizon_ns or n - start > self._keep_max):
            start += 1
        if start > 1024 and 2 * start > n:  # compact now and then, amortised O(1)
            del self._stamps[:start], self._wrenches[:start]
            start = 0
        self._start = start

    def between(self, lo_ns: int, hi_ns: int) -> tuple[np.ndarray, np.ndarray] | None:
        """Stamps (n,) and wrenches (n, 6) of the kept samples with lo_ns <= stamp < hi_ns."""
        lo = bisect_left(self._stamps, lo_ns, self._start)
        hi = bisect_left(self._stamps, hi_ns, lo)
        if hi <= lo:
            return None
        return np.array(self._stamps[lo:hi], dtype=np.int64), np.array(self._wrenches[lo:hi], dtype=np.float64)


class StaticTrialSplit:
    """With live_first: which inputs belong to the static trial, whose fitted states the fitter
    publishes after the live ones (kinematic_fitter live_first, FitSession defer_static).

    - a fitted state is the static trial's if its stamp is before the first one received (the
      live chain's first frame, L): exact, whatever the recording's first stamps;
    - a mat frame is the static trial's if the trial's last state is nearer to it than L: at
      or before L - spacing / 2, the spacing the median of the first live states' intervals
      (the pairing a single stream of states gives, ties to the earlier state as
      estimation.pairing does), and always before L - tolerance: those are the trial's at once
      (L is beyond the pairing tolerance); those from L - tolerance on wait until LIVE_STATES live states
      have come (with the fitter's burst, a few ms), then go with the rest.
    - the static stream is complete (its pairer may release everything) once a static state
      within 1.5 spacings of L has come: the fitter's static outputs come in stamp order.
    """

    LIVE_STATES = 4  # live states whose intervals give the spacing (three intervals: one gap tolerated)

    def __init__(self, tolerance_ns: int) -> None:
        self.tolerance_ns = tolerance_ns
        self.live_from_ns: int | None = None  # L
        self.mat_boundary_ns: int | None = None  # mats at or before it are the static trial's
        self.spacing_ns: float | None = None
        self.held: list[tuple[str, int, np.ndarray]] = []  # mats whose side is not known yet
        self._live_stamps: list[int] = []
        self._static_newest: int | None = None

    def state_is_static(self, stamp_ns: int) -> bool:
        if self.live_from_ns is None:
            self.live_from_ns = stamp_ns
        if stamp_ns < self.live_from_ns:
            self._static_newest = max(stamp_ns, self._static_newest or stamp_ns)
            return True
        if self.mat_boundary_ns is None and len(self._live_stamps) < self.LIVE_STATES:
            self._live_stamps.append(stamp_ns)
            if len(self._live_stamps) == self.LIVE_STATES:
                self.decide()
        return False

    def mat_is_static(self, stamp_ns: int) -> bool | None:
        """True/False once known, None while it waits (hold it in `held`)."""
        if self.mat_boundary_ns is not None:
            return stamp_ns <= self.mat_boundary_ns
        if self.live_from_ns is not None and stamp_ns < self.live_from_ns - self.tolerance_ns:
            return True
        return None

    def decide(self) -> None:
        """Fix the mats' boundary from the live states so far (also at the end of the stream:
        with one live state, mats from L - tolerance on are live; with none, every mat is)."""
        if self.mat_boundary_ns is not None:
            return
        stamps = self._live_stamps
        if self.live_from_ns is None:
            self.mat_boundary_ns = -(2**62)
        elif len(stamps) >= 2:
            self.spacing_ns = float(np.median(np.diff(stamps)))
            # never before L - tolerance: a mat there was the trial's at once (and L too far to pair)
            self.mat_boundary_ns = max(self.live_from_ns - int(math.ceil(0.5 * self.spacing_ns)),
                                       self.live_from_ns - self.tolerance_ns - 1)
        else:
            self.mat_boundary_ns = self.live_from_ns - self.tolerance_ns - 1

    def static_complete(self) -> bool:
        return (self.spacing_ns is not None and self._static_newest is not None and self.live_from_ns is not None
                and self._static_newest >= self.live_from_ns - 1.5 * self.spacing_ns)


_PENDING = "pending"  # a placement that is the static trial's, not known until its states have come


class FittedStates:
    """The fitter's fitted-state messages as the model's (q, v), and each frame's pad poses.

    With a `fallback` (live_first: the live frames' join, whose fallback is the static trial's,
    which comes later): a live frame that would carry a pad or lower half on a placement this
    join never saw (the pad last seen in the static trial) is placed once the static trial's
    states are all in (`settle`), exactly as one join over every frame in stamp order places
    it; until then its pads are not known (`placed`). The frames from the first such one on
    are kept (`_journal`) and placed again at `settle` from the static trial's last placements,
    so every later placement is the one-join placement too."""

    def __init__(self, human: HumanModel, fallback: "FittedStates | None" = None) -> None:
        self.human = human
        self.fallback = fallback  # None once settled (or never had one)
        self.pads: OrderedDict[int, dict[str, np.ndarray]] = OrderedDict()
        self.lowers: dict[int, dict[str, np.ndarray]] = {}  # stamp -> side -> lower-half pose (world)
        self._on_thigh: dict[str, tuple[int, object]] = {}  # side -> (stamp, pad in thigh frame | _PENDING)
        self._on_pad: dict[str, tuple[int, object]] = {}  # side -> (stamp, lower half in pad frame | _PENDING)
        self._journal: list[tuple[int, list[np.ndarray], dict[str, np.ndarray]]] = []  # since the first pending
        self._journal_holds: tuple[dict, dict] = ({}, {})  # the holds before it
        self._pending: set[int] = set()  # stamps whose pads wait for `settle`
        self._data = human.model.createData()
        self._thighs = tuple(human.frame_id(f"{side[0]}_thigh") for side in SIDES)

    def pads_near(self, stamp_ns: int) -> dict[str, np.ndarray] | None:
        """Pad poses of the fitted frame at `stamp_ns` (seen, or carried on the thighs)."""
        return self.pads.get(stamp_ns)

    def lowers_near(self, stamp_ns: int) -> dict[str, np.ndarray]:
        """Lower-half poses of the fitted frame at `stamp_ns` (seen, or carried on the pads)."""
        return self.lowers.get(stamp_ns, {})

    def placed(self, stamp_ns: int) -> bool:
        """Whether the frame's pads are known (False only while it waits for `settle`)."""
        return stamp_ns not in self._pending

    def add(self, stamp_ns: int, state: PoseState) -> JointSample | None:
        if BASE_FRAME not in state.poses:
            return None
        q, v = state_vector(self.human, state)
        thighs = _thigh_poses(self.human, self._data, q, self._thighs)
        if self.fallback is not None and not self._journal:
            self._journal_holds = (dict(self._on_thigh), dict(self._on_pad))
        pads, lowers, pending = self._join(stamp_ns, thighs, state.poses)
        if pending or self._journal:
            self._journal.append((stamp_ns, thighs, state.poses))
        if pending:
            self._pending.add(stamp_ns)
        elif pads is not None:
            self._store(stamp_ns, pads, lowers)
        return JointSample(stamp_ns, q, v)

    def settle(self) -> None:
        """The fallback's states are all in: place the kept frames again from its last
        placements (for the sides this join had not seen) and stop consulting it."""
        fallback, self.fallback = self.fallback, None
        if fallback is None:
            return
        on_thigh, on_pad = self._journal_holds if self._journal else (self._on_thigh, self._on_pad)
        self._on_thigh = {**fallback._on_thigh, **on_thigh}
        self._on_pad = {**fallback._on_pad, **on_pad}
        journal, self._journal = self._journal, []
        for stamp, thighs, poses in journal:
            pads, lowers, _ = self._join(stamp, thighs, poses)
            if pads is not None:
                self._store(stamp, pads, lowers)
        self._pending.clear()

    def _store(self, stamp_ns: int, pads: dict[str, np.ndarray], lowers: dict[str, np.ndarray]) -> None:
        self.pads[stamp_ns] = pads
        self.lowers[stamp_ns] = lowers
        while len(self.pads) > _JOIN_LIMIT:
            old, _ = self.pads.popitem(last=False)
            self.lowers.pop(old, None)

    def _carried(self, holds: dict[str, tuple[int, object]], side: str, stamp_ns: int) -> object:
        """The placement a side unseen at `stamp_ns` is carried on: None (none, or older than
        PAD_HOLD_NS), _PENDING (the fallback's, or one made from it), or the placement."""
        if side not in holds:
            return _PENDING if self.fallback is not None else None
        held_at, placement = holds[side]
        return placement if stamp_ns - held_at <= PAD_HOLD_NS else None

    def _place(self, holds: dict[str, tuple[int, object]], side: str, parent: np.ndarray,
               seen: np.ndarray | None, stamp_ns: int) -> object:
        """A body's world pose on `parent` (a pad on its thigh, a lower half on its pad): as seen
        (its placement on the parent then held), carried on the held placement, _PENDING, or None."""
        if seen is not None:
            holds[side] = (stamp_ns, relative_pose(parent, seen))
            return seen
        held = self._carried(holds, side, stamp_ns)
        return held if held is None or held is _PENDING else parent @ held

    def _join(self, stamp_ns: int, thighs: list[np.ndarray],
              poses: dict[str, np.ndarray]) -> tuple[dict[str, np.ndarray] | None, dict[str, np.ndarray], bool]:
        """(pads, or None without both; lowers; pending) of one frame, the holds updated."""
        pads, pending = {}, False
        for side, thigh in zip(SIDES, thighs):
            pad = self._place(self._on_thigh, side, thigh, poses.get(f"exo_{side[0]}_seat"), stamp_ns)
            if pad is _PENDING:
                pending = True
            elif pad is not None:
                pads[side] = pad
        if pending:  # whether it has both pads is not known yet: so neither are its lower halves
            for side in SIDES:
                if f"exo_{side[0]}_lower" in poses:
                    self._on_pad[side] = (stamp_ns, _PENDING)
            return None, {}, True
        if len(pads) != 2:
            return None, {}, False
        lowers = {}
        for side in SIDES:
            lower = self._place(self._on_pad, side, pads[side], poses.get(f"exo_{side[0]}_lower"), stamp_ns)
            if lower is _PENDING:
                pending = True
            elif lower is not None:
                lowers[side] = lower
        return (None, {}, True) if pending else (pads, lowers, False)


def _thigh_poses(human: HumanModel, data, q: np.ndarray, frames: tuple[int, ...]) -> list[np.ndarray]:
    """World poses of the thigh frames `frames` (the joints' placements, then those frames only)."""
    pin.forwardKinematics(human.model, data, q)
    return [pin.updateFramePlacement(human.model, data, f).homogeneous for f in frames]
