"""Quiet-sitting accuracy of the chair estimate against a simulated recording's truth
(issue 10's bars): `exo accuracy BAG...`.

Per recording and estimation mode, medians over the quiet phase (from half a second after it
starts, when sitting down has settled) of: support - truth (% BW, truth from the noise-free
feet plate), |estimated CoP - measured mat CoP| (cm, mean of both pads), knee and hip moment -
truth (N m, mean of both sides), the largest |estimated - measured| share of the load in a
pressure-row third (rear / mid / front); with the frame-to-frame sd of support and hip moment.

Reads `<bag>.truth.npz`, which only the lab writes: a validation study for simulated
recordings, never a part of the estimator.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from exo_core.devices.seat_pad import cell_centres_mat
from exo_core.estimation.estimator import EstimatorSettings, FrameInput, InterfaceEstimator
from exo_core.models.human import HumanModel
from exo_core.studies.replay import estimator_frames
from exo_core.studies.sweep import RecordingStreams

SIDES = ("right", "left")
THIRDS = (slice(0, 13), slice(13, 27), slice(27, 40))  # rear, mid, front mat rows
SETTLE_S = 0.5


@dataclass(frozen=True)
class Accuracy:
    mode: str
    frames: int
    support_error_pct: float
    cop_error_cm: float
    knee_error_nm: float
    hip_error_nm: float
    thirds_error: float
    support_sd_pct: float
    hip_sd_nm: float
    statuses: dict

    def line(self) -> str:
        return (f"{self.mode:10s} n={self.frames:4d} support {self.support_error_pct:+6.2f} %BW (sd {self.support_sd_pct:.2f})"
                f"  CoP {self.cop_error_cm:5.2f} cm  knee {self.knee_error_nm:+6.2f}  hip {self.hip_error_nm:+6.2f} N m"
                f" (sd {self.hip_sd_nm:.2f})  thirds {self.thirds_error:.3f}  {self.statuses}")

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class QuietFrames:
    human: HumanModel
    frames: list[FrameInput]
    truth: dict[str, np.ndarray]
    t0_ns: float  # recording stamp of the truth's time 0


def truth_beside(bag: Path) -> dict[str, np.ndarray]:
    path = Path(bag).with_suffix(".truth.npz")
    if not path.exists():
        raise FileNotFoundError(f"{path}: no lab truth beside {bag} (exo accuracy needs a simulated recording)")
    return dict(np.load(path))


def quiet_frames(streams: RecordingStreams, truth: dict[str, np.ndarray]) -> QuietFrames:
    """The estimator inputs of the recording's quiet phase (offline fit, the node's pairing)."""
    replay = estimator_frames(streams)
    t0 = streams.marker_frames[0][0] - truth["time"][0] * 1e9
    quiet_t = truth["time"][truth["phase"] == "quiet"]
    lo, hi = quiet_t[0] + SETTLE_S, quiet_t[-1]
    frames = [f for f in replay.frames if lo <= (f.stamp_ns - t0) * 1e-9 <= hi]
    return QuietFrames(replay.human, frames, truth, t0)


def _cop(image: np.ndarray) -> np.ndarray:
    flat = image.reshape(-1)
    return flat @ cell_centres_mat().reshape(-1, 2) / flat.sum()


def _thirds(image: np.ndarray) -> np.ndarray:
    rows = image.sum(axis=1)
    return np.array([rows[s].sum() for s in THIRDS]) / rows.sum()


def accuracy(quiet: QuietFrames, mode: str, criterion: str = "quadratic") -> Accuracy:
    estimator = InterfaceEstimator(quiet.human, EstimatorSettings.from_config(mode=mode, criterion=criterion))
    truth = quiet.truth
    weight = float(truth["body_mass"]) * 9.81
    names = list(truth["joint_names"])
    support, cop, knee, hip, thirds, statuses = [], [], [], [], [], {}
    for frame in quiet.frames:
        e = estimator.estimate(frame)
        statuses[e.diagnostics.status] = statuses.get(e.diagnostics.status, 0) + 1
        if any(p.active_cells and not np.all(np.isfinite(p.cop[:2])) for p in e.pads.values()):
            statuses["unloaded pad"] = statuses.get("unloaded pad", 0) + 1
        t = (frame.stamp_ns - quiet.t0_ns) * 1e-9
        fz = np.interp(t, truth["plate_time"], truth["feet_force"][:, 2])
        support.append(e.support_pct - 100.0 * (1.0 - fz / weight))
        tau = {n: np.interp(t, truth["time"], truth["tau"][:, k]) for k, n in enumerate(names)}
        knee.append(np.mean([e.joint_moment(f"knee_flexion_{s}") - tau[f"knee_flexion_{s}"] for s in "rl"]))
        hip.append(np.mean([e.joint_moment(f"hip_flexion_{s}") - tau[f"hip_flexion_{s}"] for s in "rl"]))
        cop.append(np.mean([np.linalg.norm(e.pads[s].cop[:2] - _cop(frame.pressure[s])) for s in SIDES]))
        thirds.append(max(np.max(np.abs(_thirds(e.pads[s].pressure) - _thirds(frame.pressure[s]))) for s in SIDES))
    med = lambda x: float(np.nanmedian(x)) if len(x) else float("nan")  # noqa: E731
    return Accuracy(mode, len(quiet.frames), med(support), 100 * med(cop), med(knee), med(hip), med(thirds),
                    float(np.std(support)) if support else float("nan"),
                    float(np.std(hip)) if hip else float("nan"), statuses)


@dataclass(frozen=True)
class LiveSpread:
    """The live graph's quiet-sitting support and hip moment, from its output (issue 10 item 4).

    The bars are on the estimate's own frame-to-frame sd; the truth moves too (a recording's
    sway; a stick-slip chair knee makes the support wander by ~0.8 % BW), so its own sd and the
    sd of estimate - truth are given beside it (nan without the truth's joint moments)."""

    frames: int
    support_pct_median: float
    truth_support_pct_median: float
    support_sd_pct: float  # frame to frame
    hip_nm_median: float
    hip_sd_nm: float
    modes: dict
    truth_support_sd_pct: float = float("nan")
    support_error_sd_pct: float = float("nan")  # sd of estimate - truth
    truth_hip_sd_nm: float = float("nan")
    hip_error_sd_nm: float = float("nan")

    def line(self) -> str:
        return (f"live       n={self.frames:4d} support {self.support_pct_median:.2f} % (truth "
                f"{self.truth_support_pct_median:.2f}) sd {self.support_sd_pct:.2f} %BW (truth's "
                f"{self.truth_support_sd_pct:.2f}, of the error {self.support_error_sd_pct:.2f})  hip "
                f"{self.hip_nm_median:+.2f} N m sd {self.hip_sd_nm:.2f} (truth's {self.truth_hip_sd_nm:.2f}, "
                f"of the error {self.hip_error_sd_nm:.2f})  {self.modes}")

    def as_dict(self) -> dict:
        return asdict(self)


def live_spread(support: dict[int, float], modes: dict[int, str], hip: dict[int, float], first_marker_ns: int,
                truth: dict[str, np.ndarray]) -> LiveSpread:
    """support, modes, hip: stamp -> the graph's per-frame support %, mode and mean hip flexion
    moment (both sides); first_marker_ns: the recording's first marker stamp (truth time 0)."""
    t0 = first_marker_ns - truth["time"][0] * 1e9
    quiet = truth["time"][truth["phase"] == "quiet"]
    stamps = sorted(t for t in support if t in hip and quiet[0] + SETTLE_S <= (t - t0) * 1e-9 <= quiet[-1])
    weight = float(truth["body_mass"]) * 9.81
    times = np.array([(t - t0) * 1e-9 for t in stamps])
    truth_support = 100.0 * (1.0 - np.interp(times, truth["plate_time"], truth["feet_force"][:, 2]) / weight)
    s = np.array([support[t] for t in stamps])
    h = np.array([hip[t] for t in stamps])
    counted: dict[str, int] = {}
    for t in stamps:
        counted[modes.get(t, "?")] = counted.get(modes.get(t, "?"), 0) + 1
    if not stamps:
        nan = float("nan")
        return LiveSpread(0, nan, nan, nan, nan, nan, counted)
    truth_hip = _truth_hip(truth, times)
    return LiveSpread(len(stamps), float(np.median(s)), float(np.median(truth_support)), float(np.std(s)),
                      float(np.median(h)), float(np.std(h)), counted,
                      truth_support_sd_pct=float(np.std(truth_support)),
                      support_error_sd_pct=float(np.std(s - truth_support)),
                      truth_hip_sd_nm=float(np.std(truth_hip)), hip_error_sd_nm=float(np.std(h - truth_hip)))


def _truth_hip(truth: dict[str, np.ndarray], times: np.ndarray) -> np.ndarray:
    """The truth's mean hip flexion moment of both sides at `times` (nan without it)."""
    if "tau" not in truth or "joint_names" not in truth:
        return np.full(len(times), np.nan)
    names = list(truth["joint_names"])
    return np.mean([np.interp(times, truth["time"], truth["tau"][:, names.index(f"hip_flexion_{side}")])
                    for side in "rl"], axis=0)


__all__ = ["Accuracy", "LiveSpread", "QuietFrames", "accuracy", "live_spread", "quiet_frames", "truth_beside"]
