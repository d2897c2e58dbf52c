"""The recorded channels the diagnosis reads beside the estimator's inputs, as numpy.

The estimator's inputs (markers, mats, feet plate) come as exo_core.studies.sweep.RecordingStreams;
this adds both plates' full wrenches and the exo encoders (the caller decodes the MCAP).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class PlateChannel:
    stamps_ns: np.ndarray  # (P,)
    force: np.ndarray  # (P, 3) N, on what stands on the plate, world axes
    moment: np.ndarray  # (P, 3) N m about the plate origin


@dataclass(frozen=True)
class RecordedChannels:
    plates: dict[str, PlateChannel] = field(default_factory=dict)  # feet, exo
    encoder_stamps_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    encoder_names: tuple[str, ...] = ()
    encoder_positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    info: dict = field(default_factory=dict)


__all__ = ["PlateChannel", "RecordedChannels"]
