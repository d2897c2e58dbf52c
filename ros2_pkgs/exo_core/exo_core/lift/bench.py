"""`exo bench lift`: per-frame cost of the lift estimator on a recording's fitted frames.

Two estimators on the same frames in the same process, interleaved frame by frame so machine
load hits both alike: the suite's (beam loads from the table of exact solves, lift/passive.py)
and the baseline that solves the N = 8 beam with its tip-normal load direction every frame.
Medians of the per-frame wall times (LiftEstimate.solve_time_s) and their ratio; the two
estimates' largest difference in any interface force is printed too (the table's price).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from exo_core.lift.estimator import LiftEstimator, LiftFrameInput
from exo_core.lift.passive import PassiveSettings
from exo_core.models.human import HumanModel


@dataclass(frozen=True)
class LiftBench:
    frames: int
    median_ms: float
    baseline_median_ms: float
    p90_ms: float
    max_force_difference_n: float

    @property
    def speedup(self) -> float:
        return self.baseline_median_ms / self.median_ms

    def to_dict(self) -> dict:
        """JSON-ready: the medians, p90, the ratio (`speedup`) and the force difference."""
        return {**asdict(self), "speedup": self.speedup}


def bench_lift(human: HumanModel, frames: list[LiftFrameInput], exo_worn: bool = True, repeats: int = 1) -> LiftBench:
    fast = LiftEstimator(human, exo_worn=exo_worn)
    base = LiftEstimator(human, exo_worn=exo_worn, passive=PassiveSettings.prototype(table=False))
    times, base_times, diff = [], [], 0.0
    for _ in range(repeats):
        for frame in frames:
            e = fast.estimate(frame)
            b = base.estimate(frame)
            if not (e.ok and b.ok):  # a frame without an estimate has no forces to compare
                continue
            times.append(e.solve_time_s)
            base_times.append(b.solve_time_s)
            for name, (force, _) in e.contacts.items():
                diff = max(diff, float(np.max(np.abs(force - b.contacts[name][0]))))
    t, tb = np.array(times) * 1e3, np.array(base_times) * 1e3
    return LiftBench(len(frames), float(np.median(t)), float(np.median(tb)), float(np.percentile(t, 90)), diff)


__all__ = ["LiftBench", "bench_lift"]
