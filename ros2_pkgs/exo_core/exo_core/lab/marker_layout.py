"""Where the lab's marker clusters sit on the human segments (CONTRACT.md, Markers).

Three markers per segment on a rigid brace, labels `<segment>_<k>`. Their places are not
given to the suite (it finds them from the static trial), so the lab draws them once per
seed: around a cluster centre that stands off the segment's COM (lateral on the limbs,
behind the trunk, pelvis and head, on the instep of the feet), each marker within a cube of
`half_size`. The exoskeleton's markers are the contract's plates (models/chair.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from exo_core.models.human import HumanModel

HUMAN_SEGMENTS: tuple[str, ...] = (
    "pelvis", "trunk_mid", "trunk_upper", "head", "r_thigh", "r_shank", "r_foot", "l_thigh", "l_shank", "l_foot",
    "r_upper_arm", "r_forearm", "l_upper_arm", "l_forearm",
)
STA_SEGMENTS: tuple[str, ...] = ("r_thigh", "r_shank", "l_thigh", "l_shank")


@dataclass(frozen=True)
class MarkerLayout:
    """Labels, their segment, and positions in the segment frame (N, 3)."""

    labels: tuple[str, ...]
    segments: tuple[str, ...]
    local: np.ndarray

    def world(self, model: pin.Model, q: np.ndarray, local: np.ndarray | None = None) -> np.ndarray:
        """(T, N, 3) world positions at postures q (T, nq); `local` (T, N, 3) overrides the
        fixed local positions per frame (skin motion)."""
        data = model.createData()
        frames = [model.getFrameId(s) for s in self.segments]
        out = np.empty((q.shape[0], len(self.labels), 3))
        for k in range(q.shape[0]):
            pin.framesForwardKinematics(model, data, q[k])
            pts = self.local if local is None else local[k]
            for n, fid in enumerate(frames):
                out[k, n] = data.oMf[fid].act(pts[n])
        return out


def _standoff(segment: str) -> np.ndarray:
    """Unit direction from the segment's COM to its cluster centre (segment frame)."""
    if segment.startswith(("r_", "l_")):
        lateral = -1.0 if segment.startswith("r_") else 1.0
        if segment.endswith("foot"):
            return np.array([0.0, 0.5 * lateral, 1.0]) / np.hypot(0.5, 1.0)
        return np.array([0.0, lateral, 0.0])
    return np.array([-1.0, 0.0, 0.0])


def human_layout(human: HumanModel, rng: np.random.Generator, half_size: float, standoff: float) -> MarkerLayout:
    labels, segments, local = [], [], []
    for segment in HUMAN_SEGMENTS:
        centre = human.segments[segment].com + standoff * _standoff(segment)
        for k in range(1, 4):
            labels.append(f"{segment}_{k}")
            segments.append(segment)
            local.append(centre + rng.uniform(-half_size, half_size, 3))
    return MarkerLayout(tuple(labels), tuple(segments), np.array(local))


def sta_gains(layout: MarkerLayout, joints_per_side: dict[str, tuple[str, str]], joint_names: tuple[str, ...],
              m_per_rad: float, rng: np.random.Generator) -> np.ndarray:
    """(N, J, 3) soft-tissue-artefact gains in the segment frame: thigh and shank markers move
    with their side's hip and knee angles along fixed random directions; others do not."""
    gains = np.zeros((len(layout.labels), len(joint_names), 3))
    for n, segment in enumerate(layout.segments):
        if segment not in STA_SEGMENTS:
            continue
        for joint in joints_per_side[segment[0]]:
            direction = rng.normal(size=3)
            gains[n, joint_names.index(joint)] = m_per_rad * rng.uniform(0.5, 1.5) * direction / np.linalg.norm(direction)
    return gains
