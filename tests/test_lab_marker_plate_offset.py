"""The lab's `marker_plate_offset` effect: one exo marker plate sits off its drawing. Only the
three markers of that plate move, by the offset, along the plate's own x axis; every other
channel (mats, plates, encoders, the other markers) is bit-identical to the effect-free trial."""

from __future__ import annotations

import numpy as np
import pytest

from exo_core.lab.chair import ChairTrialSpec
from exo_core.lab.chair_session import record_chair
from exo_core.lab.effects import EffectError, parse_effects
from exo_core.subject import BUILTIN_SUBJECTS

pytestmark = [pytest.mark.slow]


def _record(effects):
    spec = ChairTrialSpec("comfort", BUILTIN_SUBJECTS["C1"], parse_effects(effects), 7, 6.0)
    return record_chair(spec)[0]


def test_only_that_plates_markers_move_by_the_offset_along_the_plate():
    base, moved = _record([]), _record(["marker_plate_offset=0.02@l_seat"])
    for topic, stream in base.streams.streams.items():
        other = moved.streams.streams[topic]
        if topic == "/mocap/markers":
            continue
        for name in ("images", "force", "torque", "position"):
            if hasattr(stream, name):
                np.testing.assert_array_equal(getattr(stream, name), getattr(other, name), err_msg=topic)
    labels = base.streams.streams["/mocap/markers"].labels
    plate = [i for i, label in enumerate(labels) if label.startswith("exo_l_seat_")]
    true_before = base.truth.arrays["marker_positions"].astype(float)
    true_after = moved.truth.arrays["marker_positions"].astype(float)
    shift = true_after - true_before
    others = np.setdiff1d(np.arange(len(labels)), plate)
    assert np.abs(shift[:, others]).max() < 1e-5  # quantised truth: 2^-17 m steps
    assert np.allclose(np.linalg.norm(shift[:, plate], axis=2), 0.02, atol=1e-4)
    axis = true_before[:, plate[1]] - true_before[:, plate[0]]
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    assert np.allclose(np.einsum("tc,tc->t", shift[:, plate[2]], axis), 0.02, atol=1e-4)


def test_the_plate_must_be_one_of_the_chairs():
    with pytest.raises(EffectError, match="unknown plate"):
        parse_effects(["marker_plate_offset=0.01@r_thigh"])
    assert parse_effects(["marker_plate_offset=0.01"]).marker_plate == "r_upper"
