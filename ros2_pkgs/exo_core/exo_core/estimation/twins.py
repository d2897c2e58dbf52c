"""Predicted twins (issue 10): what one estimated frame predicts for each recorded channel it can.

The diagnosis (offline) and the interface_estimator node (live, on `/twin/...`) compare model
and measurement through these. Topics (the recorded channel's name under `/twin`, same message
type, stamped with the estimated mat frame's stamp):

- `/twin/force_plate/feet`: the ground on the feet (sole contact muscles), about the plate origin;
- `/twin/force_plate/exo`: the floor on the chair legs' feet (chair_legs.py), about the plate
  origin (without modelled legs: the support reacted plus the legs' weight, moment NaN);
- `/twin/pressure_mat/<side>`: the estimated pressure image (Pa, the mat's layout);
- `/twin/pressure_mat/<side>/cop`: its centre of pressure in mat coordinates (x, y; z = 0).

The fitted markers' twin is `/human/markers_fitted`, published by the fitter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exo_core.estimation.estimator import FrameEstimate, Wrench

TWIN_PREFIX = "/twin"


def twin_topic(channel: str) -> str:
    """`/force_plate/feet` -> `/twin/force_plate/feet`."""
    if not channel.startswith("/"):
        raise ValueError(f"a recorded channel name starts with '/', got {channel!r}")
    return TWIN_PREFIX + channel


@dataclass(frozen=True)
class FrameTwins:
    stamp_ns: int
    plates: dict[str, Wrench]  # plate name -> predicted wrench of the plate on what stands on it
    mats: dict[str, np.ndarray]  # side -> (40, 20) Pa
    mat_cops: dict[str, np.ndarray]  # side -> (3,) mat coordinates (NaN for an unloaded pad)

    def by_topic(self) -> dict[str, object]:
        out: dict[str, object] = {twin_topic(f"/force_plate/{n}"): w for n, w in self.plates.items()}
        for side, image in self.mats.items():
            out[twin_topic(f"/pressure_mat/{side}")] = image
            out[twin_topic(f"/pressure_mat/{side}/cop")] = self.mat_cops[side]
        return out


def frame_twins(estimate: FrameEstimate) -> FrameTwins:
    """The twins of one estimated frame (its `predicted` channels and its pads' CoPs)."""
    plates = {key.rsplit("/", 1)[1]: value for key, value in estimate.predicted.items()
              if key.startswith("/force_plate/") and isinstance(value, Wrench)}
    mats = {side: pad.pressure for side, pad in estimate.pads.items()}
    cops = {side: pad.cop.copy() for side, pad in estimate.pads.items()}
    return FrameTwins(estimate.stamp_ns, plates, mats, cops)


__all__ = ["TWIN_PREFIX", "twin_topic", "FrameTwins", "frame_twins"]
