"""Quiet-sitting accuracy of the chair estimate against a simulated recording's truth (issue 10 bars).

Test helper (reads `<bag>.truth.npz`, which only tests may read) and a script:

    python tests/chair_accuracy.py BAG.mcap [BAG2.mcap ...]

prints, per recording and mode (measured, predictive), the medians over the quiet phase of:
support - truth (% BW), |estimated CoP - measured mat CoP| (cm, both pads), knee and hip moment
- truth (N m, both sides), max |estimated - measured| pressure row third (rear/mid/front share).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from exo_core.devices.seat_pad import cell_centres_mat
from exo_core.estimation.estimator import EstimatorSettings, InterfaceEstimator
from exo_core.studies.replay import estimator_frames

SIDES = ("right", "left")
THIRDS = (slice(0, 13), slice(13, 27), slice(27, 40))
_CELLS = cell_centres_mat().reshape(-1, 2)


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


def _cop(image: np.ndarray) -> np.ndarray:
    flat = image.reshape(-1)
    return flat @ _CELLS / flat.sum()


def _thirds(image: np.ndarray) -> np.ndarray:
    rows = image.sum(axis=1)
    return np.array([rows[s].sum() for s in THIRDS]) / rows.sum()


def quiet_inputs(bag: Path):
    """(human, quiet-phase FrameInputs, truth arrays, stamp -> truth time offset)."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "ros2_pkgs" / "exo_nodes"))
    from exo_nodes.recordings import read_recording

    streams = read_recording(Path(bag))
    truth = dict(np.load(Path(bag).with_suffix(".truth.npz")))
    replay = estimator_frames(streams)
    t0 = streams.marker_frames[0][0] - truth["time"][0] * 1e9
    quiet_t = truth["time"][truth["phase"] == "quiet"]
    lo, hi = quiet_t[0] + 0.5, quiet_t[-1]  # half a second after sitting down settles
    frames = [f for f in replay.frames if lo <= (f.stamp_ns - t0) * 1e-9 <= hi]
    return replay.human, frames, truth, t0


def accuracy(human, frames, truth, t0, mode: str, criterion: str = "quadratic") -> Accuracy:
    estimator = InterfaceEstimator(human, EstimatorSettings.from_config(mode=mode, criterion=criterion))
    weight = float(truth["body_mass"]) * 9.81
    names = list(truth["joint_names"])
    support, cop, knee, hip, thirds, statuses = [], [], [], [], [], {}
    for frame in frames:
        e = estimator.estimate(frame)
        statuses[e.diagnostics.status] = statuses.get(e.diagnostics.status, 0) + 1
        if any(p.active_cells and not np.all(np.isfinite(p.cop[:2])) for p in e.pads.values()):
            statuses["unloaded pad"] = statuses.get("unloaded pad", 0) + 1
        t = (frame.stamp_ns - t0) * 1e-9
        fz = np.interp(t, truth["plate_time"], truth["feet_force"][:, 2])
        support.append(e.support_pct - 100.0 * (1.0 - fz / weight))
        tau = {n: np.interp(t, truth["time"], truth["tau"][:, k]) for k, n in enumerate(names)}
        knee.append(np.mean([e.joint_moment(f"knee_flexion_{s}") - tau[f"knee_flexion_{s}"] for s in "rl"]))
        hip.append(np.mean([e.joint_moment(f"hip_flexion_{s}") - tau[f"hip_flexion_{s}"] for s in "rl"]))
        cop.append(np.mean([np.linalg.norm(e.pads[s].cop[:2] - _cop(frame.pressure[s])) for s in SIDES]))
        thirds.append(max(np.max(np.abs(_thirds(e.pads[s].pressure) - _thirds(frame.pressure[s]))) for s in SIDES))
    med = lambda x: float(np.nanmedian(x))  # noqa: E731
    return Accuracy(mode, len(frames), med(support), 100 * med(cop), med(knee), med(hip), med(thirds),
                    float(np.std(support)), float(np.std(hip)), statuses)


def main(bags: list[str]) -> None:
    for bag in bags:
        human, frames, truth, t0 = quiet_inputs(Path(bag))
        print(bag)
        for mode in ("measured", "predictive"):
            print("  " + accuracy(human, frames, truth, t0, mode).line(), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
