"""Spinal-lift scenario: recording format, determinism, effects, exo channels and truth."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from exo_core.devices.misalignment import MisalignmentModel, exo_state
from exo_core.devices.passive_hip import PassiveHipParameters, torque
from exo_core.lab.effects import EffectError, Effects
from exo_core.lab.lift import LiftSimulation, LiftSpecError, LiftTrialSpec, lift_settings, subject_by_id
from exo_core.lab.lift_session import record_lift, spec_from_request
from exo_core.lab.scenarios import ScenarioRequest
from test_lab_lift_physics import fast_lab


@pytest.fixture(scope="module")
def worn():
    return record_lift(LiftTrialSpec("stoop", subject_by_id("S2"), seed=11, exo=True), lab=fast_lab())


def _bare(seed: int, **effects: float):
    spec = LiftTrialSpec("stoop", subject_by_id("S2"), effects=replace(Effects(), **effects), seed=seed, exo=False)
    return record_lift(spec, lab=fast_lab())


def test_info_and_channels_follow_the_contract(worn):
    recording, sim = worn
    info = recording.streams.info
    assert info["scenario"] == "spinal_lift" and info["condition"] == "stoop" and info["box"] == {"mass": 10.0}
    assert info["subject"]["id"] == "S2" and set(info["force_plates"]) == {"feet", "box"}
    assert info["force_plates"]["box"]["origin"][2] == pytest.approx(0.3)  # on the 0.3 m pedestal
    streams = recording.streams.streams
    assert set(streams) == {"/mocap/markers", "/force_plate/feet", "/force_plate/box", "/box/handle_force",
                            "/exo/joint_states"}
    assert streams["/box/handle_force"].frame_id == "world"
    assert streams["/force_plate/box"].frame_id == "force_plate_box"
    assert streams["/exo/joint_states"].names == ("exo_hip_r", "exo_hip_l", "exo_beam_deflection", "exo_beam_slider")
    stamps = streams["/mocap/markers"].stamps
    rate = 1e9 * (stamps.size - 1) / (stamps[-1] - stamps[0])
    assert rate == pytest.approx(100.0, rel=1e-3)


def test_same_seed_gives_identical_streams_and_another_seed_does_not():
    first, second, other = _bare(5)[0], _bare(5)[0], _bare(6)[0]
    for topic, stream in first.streams.streams.items():
        twin = second.streams.streams[topic]
        for name in stream.__dataclass_fields__:
            a, b = np.asarray(getattr(stream, name)), np.asarray(getattr(twin, name))
            assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), (topic, name)
    m1, m3 = first.streams.streams["/mocap/markers"], other.streams.streams["/mocap/markers"]
    assert not np.array_equal(m1.positions, m3.positions, equal_nan=True)
    assert np.array_equal(first.truth.arrays["q"][:50], other.truth.arrays["q"][:50])  # the motion is not random


def test_payload_loads_feet_and_joints_but_not_the_box():
    plain, loaded = _bare(5)[0].truth.arrays, _bare(5, payload=5.0)[0].truth.arrays
    assert loaded["feet_force"][0, 2] - plain["feet_force"][0, 2] == pytest.approx(5.0 * 9.81, abs=1e-9)
    assert np.array_equal(loaded["box_force"], plain["box_force"])
    assert np.array_equal(loaded["handle_force"], plain["handle_force"])
    lumbar = list(plain["joint_names"]).index("lumbar_flexion")
    bent = np.argmax(np.abs(plain["tau"][:, lumbar]))
    assert abs(loaded["tau"][bent, lumbar]) > abs(plain["tau"][bent, lumbar]) + 5.0  # 5 kg ahead of the spine


def test_inertia_effect_speeds_the_moves_and_chair_effects_are_refused():
    fast = LiftSimulation(LiftTrialSpec("stoop", subject_by_id("S2"), effects=replace(Effects(), inertia=2.0), exo=False))
    plain = LiftSimulation(LiftTrialSpec("stoop", subject_by_id("S2"), exo=False))
    for phase in ("bend", "lift"):
        p_fast, p_plain = fast.timeline.phase(phase), plain.timeline.phase(phase)
        assert p_fast.end - p_fast.start == pytest.approx(0.5 * (p_plain.end - p_plain.start))
    with pytest.raises(EffectError):
        LiftSimulation(LiftTrialSpec("stoop", subject_by_id("S2"), effects=replace(Effects(), mat_gain=2.0)))
    with pytest.raises(LiftSpecError):
        LiftSimulation(LiftTrialSpec("sideways", subject_by_id("S2")))


def test_request_conditions_select_the_exo():
    off = spec_from_request(ScenarioRequest("spinal_lift", "squat_no_exo", "S3", Effects(), 1, None))
    on = spec_from_request(ScenarioRequest("spinal_lift", None, None, Effects(), 1, None))
    assert (off.condition, off.exo, off.subject.id) == ("squat", False, "S3")
    assert (on.condition, on.exo, on.subject.id) == (lift_settings().default_condition, True, "S1")


def test_encoders_report_the_passive_element_state(worn):
    recording, sim = worn
    a = recording.truth.arrays
    stream = recording.streams.streams["/exo/joint_states"]
    q = sim.motion.q(a["encoder_time"])
    h = sim.human
    expected = exo_state(MisalignmentModel.table3(), q[:, h.idx_q["lumbar_flexion"]], q[:, h.idx_q["hip_flexion_r"]]).exo_hip
    step = 2 * np.pi / 16384
    assert np.max(np.abs(stream.position[:, 0] - expected)) <= 0.5 * step + 1e-12
    assert np.array_equal(stream.position[:, 0], stream.position[:, 1])
    calibration = a["encoder_time"] < recording.streams.info["calibration"]["end"]
    assert np.all(np.abs(stream.position[calibration, 3]) <= 1e-5)  # slider zeroed in the static trial
    bent = a["encoder_time"] == a["encoder_time"][np.argmax(stream.position[:, 2])]
    # Clamp and connector sit behind the spine, so flexing the back moves them apart.
    assert stream.position[bent, 3] > 0.05


def test_exo_supports_hip_and_back_within_table4_limits(worn):
    recording, sim = worn
    a = recording.truth.arrays
    # Passive hip torque follows eq. (6) at the eq. (23) angle.
    assert np.allclose(a["exo_hip_torque"], torque(a["exo_hip_angle"], PassiveHipParameters.prototype()))
    bent = np.argmax(a["exo_hip_torque"])
    # The cuffs push the flexed thighs back (normal into the thigh, positive); the torso plate,
    # touching the back from behind, pulls it rearward through its straps (negative normal).
    assert a["contact_r_thigh_force"][bent, 0] > 5.0 and a["contact_torso_force"][bent, 0] < -5.0
    for name in ("pelvis", "torso", "r_thigh", "l_thigh"):
        assert float(a[f"contact_{name}_peak_normal"]) < float(a[f"contact_{name}_limit_normal"])
        assert float(a[f"contact_{name}_peak_shear"]) < float(a[f"contact_{name}_limit_shear"])
    # The pelvis module (3.2 kg with the hip elements) hangs on the pelvis interface: shear along
    # the segment (frame y) of at least its weight's order, so the peak is not of a zero column.
    assert float(a["contact_pelvis_peak_shear"]) > 20.0
    # Seed 001 Table 5 column O: lumbar CLBL 4-13 %, hip 4-10 %, PLBL 4.5-12 %; same order here.
    assert 0.02 < float(a["reduction_lumbar_clbl"]) < 0.25
    assert 0.01 < float(a["reduction_hip"]) < 0.2
    assert 0.02 < float(a["reduction_lumbar_plbl"]) < 0.25
    # With the exo the human's lumbar extension moment is smaller where the back is most bent.
    lumbar = list(a["joint_names"]).index("lumbar_flexion")
    peak = np.argmax(np.abs(a["tau_without_exo"][:, lumbar]))
    assert abs(a["tau"][peak, lumbar]) < abs(a["tau_without_exo"][peak, lumbar])


def test_interface_loads_in_their_own_frames_are_the_world_loads(worn):
    """local = (R^T F, R^T M_o) with M_o the moment about the interface origin o: back to the
    world, R f + nothing and R m + o x F about the world origin."""
    frames = worn[1].evaluate(worn[0].truth.arrays["time"][::25])
    for name, (f_local, m_local) in frames.exo_loads.local.items():
        f_world, m_world = frames.exo_loads.on_human[name]
        R, o = frames.exo_kin.interface_rotation[name], frames.exo_kin.interface_origin[name]
        np.testing.assert_allclose(np.einsum("kij,kj->ki", R, f_local), f_world, atol=1e-9)
        np.testing.assert_allclose(np.einsum("kij,kj->ki", R, m_local) + np.cross(o, f_world), m_world, atol=1e-9)


def test_beam_load_is_consistent_with_its_clamp_torque(worn):
    """The load applied to the exo (pelvis axes) must have, about the clamp, the moment
    devices/beam.py reports: M(0) = L_x F_x - L_y F_z with the end at (L_y, L_x) in (x, z)."""
    a = worn[0].truth.arrays
    frames = worn[1].evaluate(a["time"][::5])
    state = frames.exo_state
    l_x, l_y = state.distance * np.cos(state.deflection), state.distance * np.sin(state.deflection)
    moment = l_x * state.beam_load_x - l_y * state.beam_load_z
    assert np.max(np.abs(moment - state.beam_torque)) < 1e-3 * np.max(np.abs(state.beam_torque))
    assert np.max(state.beam_torque) > 5.0  # the flexed back bends the beams: support


def test_beam_end_choice_changes_exo_loads_not_plates():
    spec = LiftTrialSpec("stoop", subject_by_id("S2"), exo=True)
    t = np.arange(2.5, 6.5, 0.1)
    kin = LiftSimulation(spec).evaluate(t)
    reg = LiftSimulation(spec, replace(lift_settings(), beam_deflection="regression")).evaluate(t)
    for name in ("feet", "box"):
        assert np.array_equal(kin.plates[name][0], reg.plates[name][0])
    assert np.max(np.abs(kin.exo_loads.local["torso"][0] - reg.exo_loads.local["torso"][0])) > 5.0
    assert np.max(kin.exo_state.beam_torque) > np.max(reg.exo_state.beam_torque) + 5.0
