"""Seated and standing bias of the kinematic fitter against a simulated chair trial's truth.

A study, not an estimator input: it reads the lab's truth. `exo fit-bias` runs it (simulate each
trial in-process, optionally with a lab variant of exo_core.lab.variants, fit its markers
offline with config/fitting.yaml, report per joint the median fitted - true angle over the
quiet-sitting phase, from 0.5 s after it starts, and over the standing calibration window);
tests/test_fitting_variants.py holds recordings the fitter's settings never saw to 1 deg.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exo_core.lab.chair import ChairTrialSpec
from exo_core.lab.chair_session import record_chair
from exo_core.lab.effects import Effects
from exo_core.lab.settings import LabSettings
from exo_core.subject import BUILTIN_SUBJECTS

SAGITTAL_JOINTS = ("hip_flexion_r", "hip_flexion_l", "knee_flexion_r", "knee_flexion_l",
                   "ankle_dorsiflexion_r", "ankle_dorsiflexion_l", "lumbar_flexion")
QUIET_SETTLE_S = 0.5  # the seat's tissue settles in the first half second of quiet sitting


@dataclass(frozen=True)
class Trial:
    info: dict
    frames: list  # (stamp ns, labels, positions)
    truth: dict


def lab_trial(condition: str, seed: int, subject: str, settings: LabSettings | None = None,
              duration: float = 9.0) -> Trial:
    spec = ChairTrialSpec(condition, BUILTIN_SUBJECTS[subject], Effects(), seed, duration)
    recording, _sim = record_chair(spec, settings)
    stream = recording.streams.streams["/mocap/markers"]
    labels = np.array(stream.labels)
    frames = [(int(stamp), tuple(labels[present]), positions[present])
              for stamp, positions, present in zip(stream.stamps, stream.positions, stream.present)]
    return Trial(recording.streams.info, frames, dict(recording.truth.arrays))


def joint_bias(trial: Trial, human, fit) -> dict[str, dict[str, float]]:
    """{'quiet' | 'standing': {joint: median fitted - true (deg)}} for an OfflineFit of the trial."""
    truth = trial.truth
    t_fit = (fit.stamps_ns - trial.frames[0][0]) / 1e9 + truth["time"][0]
    names = [str(n) for n in truth["joint_names"]]
    quiet_t = truth["time"][truth["phase"] == "quiet"]
    cal = truth["time"][truth["phase"] == "calibration"]
    windows = {"quiet": (quiet_t[0] + QUIET_SETTLE_S, quiet_t[-1]), "standing": (cal[0], cal[-1])}
    out = {}
    for window, (lo, hi) in windows.items():
        keep = (t_fit >= lo) & (t_fit <= hi)
        out[window] = {joint: float(np.degrees(np.median(
            fit.q[keep, human.idx_q[joint]]
            - np.interp(t_fit[keep], truth["time"], truth["q"][:, names.index(joint)]))))
            for joint in human.joint_names}
    return out


def bias_line(case: str, variant: str | None, window: str, row: dict[str, float]) -> str:
    """One printed row: the sagittal joints' biases and the worst joint of all."""
    short = {j: j.replace("_flexion", "").replace("_dorsiflexion", "") for j in SAGITTAL_JOINTS}
    cells = "  ".join(f"{short[j]} {row[j]:+5.2f}" for j in SAGITTAL_JOINTS)
    worst = max(abs(v) for v in row.values())
    return f"{case:18s} {variant or 'lab':16s} {window:8s} {cells}  worst {worst:.2f}"
