"""Seed 001's lumbar load indicators and Table 5's reductions, from net joint moments.

- CLBL (cumulative low-back load): the area under the lumbar moment curve, integral of
  |M_lumbar| dt (N m s); PLBL (peak low-back load): max |M_lumbar| (N m) (seed 001 section 1,
  after Norman et al. 1998 and Coenen et al. 2013, its refs. [5, 6]).
- Table 5: reduction = 1 - (with exo) / (human alone) of the CLBL, of the hip moment area
  (both hips) and of the PLBL, over the lift (seed 001: its three phases, from standing upright
  to upright again with the box).

The lift window is found from the motion alone (a recording carries no phase marks): from the
first to the last frame where the trunk's forward flexion (world pitch of the pelvis + lumbar
flexion: the hip and back motion that makes the stoop or squat) departs from its value in the
first frame (standing upright: the calibration posture) by more than `MOVING_FRACTION` of its
largest departure. An angle, not a rate: marker noise in the quiet phases stays far below the
threshold. The few tenths of a second the threshold cuts at each end carry little moment (upright,
where the exoskeleton gives almost nothing), so they shift a reduction by ~0.1 point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MOVING_FRACTION = 0.05  # of the largest trunk flexion: the lift's start and end (our choice)


class LumbarLoadMeter:
    """Running CLBL and PLBL over a stream of frames (trapezoid between consecutive frames)."""

    def __init__(self) -> None:
        self.clbl = 0.0
        self.plbl = 0.0
        self._last: tuple[int, float] | None = None

    def update(self, stamp_ns: int, moment: float) -> tuple[float, float]:
        m = abs(float(moment))
        if self._last is not None and stamp_ns > self._last[0]:
            self.clbl += 0.5 * (m + self._last[1]) * (stamp_ns - self._last[0]) * 1e-9
        if self._last is None or stamp_ns > self._last[0]:
            self._last = (stamp_ns, m)
        self.plbl = max(self.plbl, m)
        return self.clbl, self.plbl


def lift_window(t: np.ndarray, trunk_flexion: np.ndarray, fraction: float = MOVING_FRACTION) -> np.ndarray:
    """Boolean mask of the lift: first to last instant with the trunk flexed by more than
    `fraction` of its largest flexion from the first frame's posture."""
    departure = np.abs(np.asarray(trunk_flexion, float) - trunk_flexion[0])
    moving = np.flatnonzero(departure > fraction * np.max(departure))
    mask = np.zeros(t.size, bool)
    if moving.size:
        mask[moving[0]:moving[-1] + 1] = True
    return mask


@dataclass(frozen=True)
class LiftLoads:
    """Indicators of one lift over its window."""

    clbl: float  # N m s
    hip_area: float  # N m s, both hips
    plbl: float  # N m
    window: tuple[float, float]  # s, first and last instant used
    frames: int


def lift_loads(t: np.ndarray, lumbar: np.ndarray, hip_r: np.ndarray, hip_l: np.ndarray, mask: np.ndarray) -> LiftLoads:
    def area(values: np.ndarray) -> float:
        return float(np.trapezoid(np.abs(values[mask]), t[mask]))

    return LiftLoads(area(lumbar), area(hip_r) + area(hip_l), float(np.max(np.abs(lumbar[mask]))),
                     (float(t[mask][0]), float(t[mask][-1])), int(mask.sum()))


def reductions(with_exo: LiftLoads, without: LiftLoads) -> dict[str, float]:
    """Table 5's rows as fractions: lumbar_clbl, hip, lumbar_plbl."""
    return {"lumbar_clbl": 1.0 - with_exo.clbl / without.clbl, "hip": 1.0 - with_exo.hip_area / without.hip_area,
            "lumbar_plbl": 1.0 - with_exo.plbl / without.plbl}


__all__ = ["LiftLoads", "LumbarLoadMeter", "MOVING_FRACTION", "lift_loads", "lift_window", "reductions"]
