"""The design study's reference from a recording (`exo design --reference`): the suite's fit of
the markers and the box forces cut into the three phases where the trial has them."""

from pathlib import Path

import numpy as np
import pytest

from exo_core.design.planar import JOINTS
from exo_core.design.reference import ReferenceError, RecordedLift, lab_reference, recorded_reference

BAG = Path(__file__).resolve().parents[2] / "bags" / "lift_stoop_no_exo.mcap"


@pytest.mark.slow
def test_recorded_reference_finds_the_trials_phases_and_angles():
    from exo_core.lab.lift import LiftSimulation, LiftTrialSpec, subject_by_id
    from exo_nodes.cli.design_cmds import read_recorded_lift

    lift = read_recorded_lift(BAG)
    ref = recorded_reference(lift, 81)
    sim = LiftSimulation(LiftTrialSpec("stoop", subject_by_id(lift.subject_id), exo=False))
    # phase starts, s from the recording's first stamp, found where the hands' force passes 2 %
    # of the box weight and the box plate's falls below 2 %: the lab's minimum-jerk ramp is that
    # close to its ends about 0.1 s inside them (the box share itself is the measured force)
    for name, tol in (("build_up", 0.15), ("lift", 0.15)):
        assert ref.start_s + ref.phases[name][0] == pytest.approx(sim.timeline.phase(name).start, abs=tol), name
    lab = lab_reference(lift.subject_id, 401)
    lab_q = np.column_stack([np.interp(ref.t + ref.start_s, lab.t + lab.start_s, lab.q[:, k]) for k in range(len(JOINTS))])
    assert np.degrees(np.max(np.abs(ref.q - lab_q))) < 2.0
    assert ref.box_share[-1] == 1.0 and ref.box_share[0] < 0.02


def test_a_recording_without_lift_off_is_a_clear_error():
    t = np.linspace(0, 5, 501)
    still = RecordedLift("S1", t, np.zeros((t.size, len(JOINTS))), t, np.zeros(t.size), np.full(t.size, 98.1), 10.0)
    with pytest.raises(ReferenceError, match="lift-off"):
        recorded_reference(still, 21)
