"""A recording's declared exoskeleton design (lift/recorded_design.py) in the lift estimator.

Physics, no recording tuned to: the beam table read for another beam radius equals direct
tip-normal solves of that beam (loads scale with EI at a fixed end position); a point mass
added to the pelvis module shows up, at rest, as exactly its weight in what the exo presses on
the human, at the pelvis; hip motors, a torque
internal to the worn exo, leave the exo's net load on the human unchanged and move load
between the pelvis and thigh interfaces; a malformed block is refused with a reason.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from exo_core.devices.beam import end_position
from exo_core.lab.lift import LiftSimulation, LiftTrialSpec, subject_by_id
from exo_core.lift.estimator import LiftEstimator, LiftFrameInput
from exo_core.lift.passive import PassiveSettings, TipNormalBeam, beam_table
from exo_core.lift.recorded_design import DesignBlockError, RecordedDesign

G = 9.81


def test_block_round_trips_and_bad_blocks_are_refused():
    design = RecordedDesign("DC", {"pretension": 0.24, "lever_arm": 0.0166, "beam_radius": 0.00236}, 3.0,
                            (-0.04, 0.0, 0.06), (10, 20, 30), (0.0, 2.0, 4.0))
    assert RecordedDesign.from_info({"design": design.to_info()}) == design
    assert RecordedDesign.from_info({"format": "exo-recording/1"}) is None
    assert design.hip_motor_at(25) == pytest.approx(3.0) and design.hip_motor_at(99) == pytest.approx(4.0)
    for bad in ({"parameters": {"spring": 1.0}}, {"colour": "red"}, {"parameters": {"beam_radius": -1.0}},
                {"added_pelvis_mass": -3.0}, {"hip_motor": {"stamps_ns": [2, 1], "torque": [0.0, 1.0]}},
                {"added_mass_at": [0.0, 1.0]}, "PO"):
        with pytest.raises(DesignBlockError):
            RecordedDesign.from_info({"design": bad})


def test_beam_table_of_another_radius_equals_direct_solves():
    base = PassiveSettings.prototype()
    settings = dataclasses.replace(base, beam=dataclasses.replace(base.beam, radius=0.00243))
    table, direct = beam_table(settings), TipNormalBeam(settings.beam, settings.order)
    stiffer = 0
    for distance, deflection in ((0.40, 0.1), (0.45, 0.4), (0.50, 0.8), (0.42, -0.2)):
        a, b = table.load(distance, deflection), direct.load(*end_position(distance, deflection))
        for x, y in zip((a.transverse, a.axial, a.torque, a.force), (b.transverse, b.axial, b.torque, b.force)):
            assert x == pytest.approx(y, rel=1e-4, abs=1e-6)
        assert a.alpha == pytest.approx(b.alpha, abs=1e-5)
        proto = beam_table(base).load(distance, deflection)
        stiffer += abs(a.torque) > 1.5 * abs(proto.torque)  # (2.43 / 1.98)^4 = 2.27: not the prototype's
    assert stiffer == 4


@pytest.fixture(scope="module")
def standing():
    sim = LiftSimulation(LiftTrialSpec("stoop", subject_by_id("S3")))
    fr = sim.evaluate(np.array([0.0]))
    nv = sim.human.model.nv
    return sim.human, LiftFrameInput(0, fr.traj.q[0], np.zeros(nv), np.zeros(nv))


def test_added_pelvis_mass_at_rest_is_its_weight_on_the_human(standing):
    human, frame = standing
    plain = LiftEstimator(human).estimate(frame)
    heavier = LiftEstimator(human, design=RecordedDesign("DC", {}, 3.0)).estimate(frame)
    assert plain.ok and heavier.ok
    extra = heavier.support[0] - plain.support[0]  # exo on human, world axes
    assert extra == pytest.approx([0.0, 0.0, -3.0 * G], abs=1e-6)
    moved = heavier.contacts_world["pelvis"][0] - plain.contacts_world["pelvis"][0]
    assert np.linalg.norm(moved) > 0.5 * 3.0 * G  # it rides on the pelvis module


def test_hip_motors_are_internal_to_the_exo(standing):
    human, frame = standing
    plain = LiftEstimator(human).estimate(frame)
    motor = RecordedDesign("DC", {}, 0.0, None, (0, 10), (5.0, 5.0))
    driven = LiftEstimator(human, design=motor).estimate(frame)
    assert driven.ok
    np.testing.assert_allclose(driven.support[0], plain.support[0], atol=1e-8)
    np.testing.assert_allclose(driven.support[1], plain.support[1], atol=1e-8)
    # 5 N m on the thigh bar: the bar's reaction leaves the pelvis, the thighs carry the torque
    assert abs(driven.contacts["r_thigh"][0][0] - plain.contacts["r_thigh"][0][0]) > 1.0
    assert abs(driven.contacts_world["pelvis"][1][1] - plain.contacts_world["pelvis"][1][1]) > 1.0
