"""The chairless-chair scenario: equilibrium in every plate frame, loads, pressure, effects."""

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from exo_core.devices.seat_pad import CELL_AREA_M2, pad_grid
from exo_core.lab.chair import ChairTrialSpec
from exo_core.lab.chair_session import MAT_TOPIC, _seat_wrenches, record_chair
from exo_core.lab.effects import Effects, parse_effects
from exo_core.lab.equilibrium import human_momentum_rate, net_joint_moments
from exo_core.lab.scenarios import ScenarioError, ScenarioRequest, simulate
from exo_core.subject import BUILTIN_SUBJECTS

C1 = BUILTIN_SUBJECTS["C1"]
QUIET_FROM = 6.5  # s: sway has ramped in (sit-down ends at 5 s, onset 1 s)


def _session(condition: str, effects: Effects = Effects(), duration: float = 15.0, seed: int = 7):
    return record_chair(ChairTrialSpec(condition, C1, effects, seed, duration))


@pytest.fixture(scope="module")
def comfort():
    return _session("comfort")


def test_plates_close_newton_euler_for_body_and_chair_in_every_plate_frame(comfort):
    recording, sim = comfort
    truth = recording.truth.arrays
    t = truth["plate_time"]
    frames = sim.evaluate(t)
    np.testing.assert_array_equal(frames.plates["feet"][0], truth["feet_force"])
    legs = sim.legs.momentum_rate(t)
    legs_force, legs_moment = legs.external_wrench()
    plates_force = truth["feet_force"] + truth["exo_force"]
    plates_moment = sum(truth[f"{n}_moment"] + np.cross(sim.plate_origins[n], truth[f"{n}_force"]) for n in ("feet", "exo"))
    # Independent of how the lab built the plates (centroidal rates): the human's free-flyer
    # RNEA gives the external wrench its motion needs; with the legs' it must be both plates.
    model, data = sim.model, sim.model.createData()
    worst = 0.0
    for k in range(t.size):
        need = pin.rnea(model, data, frames.traj.q[k], frames.traj.v[k], frames.traj.a[k])[:6]
        pin.forwardKinematics(model, data, frames.traj.q[k])  # rnea leaves data.oMi as it found it
        supplied = data.oMi[1].actInv(pin.Force(plates_force[k] - legs_force[k], plates_moment[k] - legs_moment[k]))
        worst = max(worst, np.abs(supplied.vector - need).max())
    scale = (C1.mass + legs.mass) * 9.81
    assert t.size == 14999 and worst / scale <= 1e-6
    # The sway is real motion: the momentum rate is not zero, so the check is not trivially met.
    human = human_momentum_rate(model, frames.traj)
    assert np.abs(human.linear[t > QUIET_FROM, 0]).max() > 1e-3


def test_inverse_dynamics_of_the_body_leaves_no_root_residual(comfort):
    recording, sim = comfort
    truth = recording.truth.arrays
    frames = sim.evaluate(truth["time"])
    tau = net_joint_moments(sim.model, frames.traj, _seat_wrenches(sim, frames))
    assert np.abs(tau[:, :6]).max() / (sim.body_weight) <= 1e-6
    np.testing.assert_allclose(truth["tau"], tau[:, [sim.human.idx_v[j] for j in sim.human.joint_names]])
    # Without the seat the same motion needs a very different knee moment: the seat matters.
    no_seat = net_joint_moments(sim.model, frames.traj, _seat_wrenches(sim, frames)[2:])
    assert np.abs(no_seat[:, :6]).max() > 100.0


def test_knee_and_hip_moments_balance_the_loads_below_them(comfort):
    """Independent of the inverse dynamics: in quiet sitting (sway is slow), each joint's net
    moment balances the weight of what lies below it plus the loads on that part (half the feet
    plate's wrench at the ankle for the knee; also the pad on the thigh for the hip)."""
    recording, sim = comfort
    truth = recording.truth.arrays
    names = list(truth["joint_names"])
    pick = np.flatnonzero(truth["time"] > QUIET_FROM)[::25]
    frames = sim.evaluate(truth["time"][pick])
    model, data = sim.model, sim.model.createData()
    force, moment = frames.plates["feet"]
    ankles = sim.human.frame_positions(sim.human.q_neutral(), ["r_foot", "l_foot"])
    free = moment + np.cross(sim.plate_origins["feet"], force) - sum(np.cross(a, 0.5 * force) for a in ankles)
    gravity = np.array([0.0, 0.0, -9.81])
    for joint, with_seat in (("knee_flexion_r", False), ("hip_flexion_r", True)):
        jid = model.getJointId(joint)
        for n, k in enumerate(pick):
            q = frames.traj.q[n]
            pin.computeJointJacobians(model, data, q)
            centre, axis = data.oMi[jid].translation, pin.getJointJacobian(model, data, jid, pin.WORLD)[3:6, model.idx_vs[jid]]
            external = np.cross(ankles[0] - centre, 0.5 * force[n]) + 0.5 * free[n]
            for body in model.subtrees[jid]:
                inertia = model.inertias[body]
                external += np.cross(data.oMi[body].act(inertia.lever) - centre, inertia.mass * gravity)
            if with_seat:
                external += frames.seat_moment_origin["right"][n] - np.cross(centre, frames.seat_force["right"][n])
            assert truth["tau"][k, names.index(joint)] == pytest.approx(-external @ axis, abs=0.02), (joint, k)


def test_quiet_sitting_weight_on_the_plates_and_the_seat_share(comfort):
    recording, sim = comfort
    truth, streams = recording.truth.arrays, recording.streams.streams
    weight = (C1.mass + truth["exo_mass"]) * 9.81
    quiet = truth["plate_time"] > QUIET_FROM
    vertical = truth["feet_force"][:, 2] + truth["exo_force"][:, 2]
    assert abs(vertical[quiet].mean() / weight - 1.0) < 0.005
    recorded = streams["/force_plate/feet"].force[:, 2] + streams["/force_plate/exo"].force[:, 2]
    assert abs(recorded[quiet].mean() / weight - 1.0) < 0.005
    # About 60 % of body weight on the chair at the comfort seat (seed 000).
    seat = truth["seat_force_right"][:, 2] + truth["seat_force_left"][:, 2]
    marker_quiet = truth["time"] > QUIET_FROM
    assert seat[marker_quiet].mean() / (C1.mass * 9.81) == pytest.approx(0.60, abs=0.01)
    # The mat reads pressure on the curved trough: the cells' pressures, each along its own
    # cell normal, sum to the pad's normal load (pad z), which is not the vertical seat share.
    mat_quiet = truth["mat_time"] > QUIET_FROM
    for side in ("right", "left"):
        rotation = truth[f"pad_rotation_{side}"][marker_quiet]
        normal = np.einsum("tc,tc->t", truth[f"seat_force_{side}"][marker_quiet], rotation[:, :, 2]).mean()
        cell_normal_z = pad_grid(side).normals[..., 2]
        read = CELL_AREA_M2 * (streams[MAT_TOPIC[side]].images[mat_quiet] * cell_normal_z).sum(axis=(1, 2)).mean()
        assert read / normal == pytest.approx(1.0, abs=0.01), side
        exact = CELL_AREA_M2 * (truth[f"pressure_{side}"][mat_quiet] * cell_normal_z).sum(axis=(1, 2)).mean()
        assert exact / normal == pytest.approx(1.0, abs=0.002), side


def test_mat_rows_run_from_the_rear_edge_like_the_pad_x(comfort):
    """Row 0 at the pad's rear edge (CONTRACT.md): the mat's centre of pressure along the rows
    is where the pad's resultant puts it in the pad frame (x = -M_y / F_z about the origin)."""
    recording, _ = comfort
    truth, streams = recording.truth.arrays, recording.streams.streams
    quiet, mat_quiet = truth["time"] > QUIET_FROM, truth["mat_time"] > QUIET_FROM
    centres = (np.arange(40) + 0.5) * 0.0051
    for side in ("right", "left"):
        rotation = truth[f"pad_rotation_{side}"][quiet]
        force = np.einsum("tji,tj->ti", rotation, truth[f"seat_force_{side}"][quiet])
        moment = np.einsum("tji,tj->ti", rotation, truth[f"seat_moment_{side}"][quiet])
        cop_pad = np.mean(-moment[:, 1] / force[:, 2])
        rows = streams[MAT_TOPIC[side]].images[mat_quiet].sum(axis=2)
        cop_mat = np.mean(rows @ centres / rows.sum(axis=1))
        assert 0.04 < cop_pad < 0.16 and abs(cop_mat - cop_pad) < 0.004, side


def test_recorded_plates_are_the_truth_within_their_noise_and_about_their_origins(comfort):
    recording, sim = comfort
    truth, streams = recording.truth.arrays, recording.streams.streams
    noise = sim.settings.sensors.plates
    for name in ("feet", "exo"):  # the origin the moments are about is the one the recording states
        np.testing.assert_array_equal(recording.streams.info["force_plates"][name]["origin"], sim.plate_origins[name])
        stream = streams[f"/force_plate/{name}"]
        for measured, true, sigma in ((stream.force, truth[f"{name}_force"], noise.force_noise_n),
                                      (stream.torque, truth[f"{name}_moment"], noise.moment_noise_nm)):
            error = measured - true
            assert np.abs(error).max() < 6.0 * sigma and np.abs(error.mean(axis=0)).max() < 0.05 * sigma
            assert np.std(error) == pytest.approx(sigma, rel=0.05)
    # The plate pushes up on what stands on it, and its moment is about its top-centre origin:
    # the chair legs' centre of pressure lies near their floor points, the feet's on the feet
    # (its exact place, 0.06 m ahead of the ankles, is checked for the taller subject below).
    quiet = truth["plate_time"] > QUIET_FROM
    for name, lower, upper in (("exo", sim.base_x - 0.01, sim.base_x + 0.01), ("feet", 0.0, 0.12)):
        force, moment = truth[f"{name}_force"][quiet], truth[f"{name}_moment"][quiet]
        assert np.all(force[:, 2] > 100.0)
        cop = sim.plate_origins[name][:2] + np.column_stack([-moment[:, 1], moment[:, 0]]) / force[:, 2:3]
        assert np.all((cop[:, 0] > lower) & (cop[:, 0] < upper)) and np.abs(cop[:, 1]).max() < 1e-6, name


def test_pads_and_their_marker_plates_sit_on_their_own_side(comfort):
    """World y is the subject's left: the right pad at -y, its marker plate further out (-y)."""
    recording, _ = comfort
    truth = recording.truth.arrays
    labels = list(truth["marker_labels"])
    for side, sign in (("right", -1.0), ("left", 1.0)):
        origin = truth[f"pad_origin_{side}"]
        assert np.all(sign * origin[:, 1] > 0.05)
        for k in (1, 2, 3):
            marker = truth["marker_positions"][:, labels.index(f"exo_{side[0]}_seat_{k}")]
            np.testing.assert_allclose(sign * (marker[:, 1] - origin[:, 1]), 0.065, atol=1e-4)


def test_calibration_trial_is_static_standing_with_zero_angles(comfort):
    recording, _ = comfort
    truth = recording.truth.arrays
    cal = recording.streams.info["calibration"]
    standing = truth["time"] < cal["end"]
    assert np.abs(truth["q"][standing]).max() < 1e-12
    quiet = truth["time"] > QUIET_FROM
    knee = truth["q"][:, list(truth["joint_names"]).index("knee_flexion_r")]
    assert np.degrees(knee[quiet].mean()) > 60.0
    # Sway: small, smooth, present.
    assert 1e-3 < np.degrees(np.ptp(knee[quiet])) < 5.0


def test_the_high_seat_carries_shear_and_less_weight():
    recording, sim = _session("high", duration=8.0)
    truth = recording.truth.arrays
    quiet = truth["time"] > QUIET_FROM
    seat = truth["seat_force_right"][quiet] + truth["seat_force_left"][quiet]
    rotation = truth["pad_rotation_right"][quiet]
    shear = np.einsum("tc,tc->t", seat / 2.0, rotation[:, :, 0])
    normal = np.einsum("tc,tc->t", seat / 2.0, rotation[:, :, 2])
    assert np.abs(shear / normal).mean() > 0.35  # close to the estimator's mu = 0.5: slip-prone
    assert seat[:, 2].mean() / (C1.mass * 9.81) < 0.5


def test_same_seed_same_streams_other_seed_other_noise():
    a, _ = _session("low", duration=6.0, seed=3)
    b, _ = _session("low", duration=6.0, seed=3)
    c, _ = _session("low", duration=6.0, seed=4)
    assert a.streams.info == b.streams.info and set(a.streams.streams) == set(b.streams.streams)
    for topic, stream in a.streams.streams.items():
        for field in dataclasses.fields(stream):
            np.testing.assert_array_equal(getattr(stream, field.name), getattr(b.streams.streams[topic], field.name),
                                          err_msg=f"{topic} {field.name}")
    assert a.truth.arrays.keys() == b.truth.arrays.keys()
    for key, value in a.truth.arrays.items():
        np.testing.assert_array_equal(value, b.truth.arrays[key], err_msg=key)
    for topic in ("/force_plate/feet", "/force_plate/exo", "/pressure_mat/right", "/pressure_mat/left"):
        stream, other = a.streams.streams[topic], c.streams.streams[topic]
        values = stream.images if topic.startswith("/pressure") else stream.force
        assert not np.array_equal(values, other.images if topic.startswith("/pressure") else other.force), topic
    assert not np.array_equal(a.streams.streams["/mocap/markers"].positions, c.streams.streams["/mocap/markers"].positions)


# ----------------------------------------------------------------------------- hidden effects

def _channels(recording, before: float | None = None) -> dict[str, np.ndarray]:
    """Each channel's recorded values; with `before` (s), only the frames stamped before then."""
    s = recording.streams.streams
    markers = s["/mocap/markers"]
    human = np.array([not label.startswith("exo_") for label in markers.labels])
    start = recording.streams.start_ns

    def upto(topic: str) -> np.ndarray:
        stamps = s[topic].stamps
        return stamps < (start + round(before * 1e9) if before is not None else stamps.max() + 1)

    mats, plates = upto("/pressure_mat/right"), upto("/force_plate/feet")
    return {
        "mats": np.stack([s["/pressure_mat/right"].images[mats], s["/pressure_mat/left"].images[mats]]),
        "plates": np.concatenate([s[f"/force_plate/{n}"].force[plates] for n in ("feet", "exo")], axis=1),
        "plate_moments": np.concatenate([s[f"/force_plate/{n}"].torque[plates] for n in ("feet", "exo")], axis=1),
        "human_markers": np.nan_to_num(markers.positions[upto("/mocap/markers")][:, human]),
        "exo_markers": np.nan_to_num(markers.positions[upto("/mocap/markers")][:, ~human]),
        "encoders": s["/exo/joint_states"].position[upto("/exo/joint_states")],
    }


ALL_CHANNELS = {"mats", "plates", "plate_moments", "human_markers", "exo_markers", "encoders"}


@pytest.fixture(scope="module")
def baseline_sessions():
    return {c: _session(c, duration=7.0)[0] for c in ("comfort", "high")}


@pytest.fixture(scope="module")
def baselines(baseline_sessions):
    return {c: _channels(r) for c, r in baseline_sessions.items()}


# effect, condition, channels that must change, channels that must stay identical
EFFECTS = [
    ("mat_gain=1.2", "comfort", {"mats"}, {"plates", "plate_moments", "human_markers", "exo_markers", "encoders"}),
    ("mat_creep=0.1", "comfort", {"mats"}, {"plates", "plate_moments", "human_markers", "exo_markers", "encoders"}),
    ("payload=5", "comfort", {"mats", "plates", "exo_markers"}, {"human_markers"}),
    ("friction=0.3", "high", {"mats", "plates", "exo_markers", "encoders"}, {"human_markers"}),
    ("misalignment=0.03", "comfort", {"mats", "plate_moments", "exo_markers", "encoders"}, {"human_markers"}),
    ("compliance=2", "comfort", {"mats", "plate_moments", "exo_markers", "encoders"}, {"human_markers"}),
    ("exo_friction=3", "comfort", {"plates", "encoders", "mats"}, {"human_markers"}),
    ("inertia=3", "comfort", {"human_markers", "plates", "mats"}, set()),
]


def _loaded_ratio(now: np.ndarray, before: np.ndarray, saturation: float) -> np.ndarray:
    """Per mat frame: sum of the readings over the sum of the baseline's, unsaturated cells."""
    keep = (before > 2000.0) & (now < saturation) & (before < saturation)
    denominator = np.where(keep, before, 0.0).sum(axis=(0, 2, 3))
    ratio = np.full(denominator.shape, np.nan)  # NaN: the seat is not loaded yet
    loaded = denominator > 0.0
    ratio[loaded] = np.where(keep, now, 0.0).sum(axis=(0, 2, 3))[loaded] / denominator[loaded]
    return ratio


def _effect_size(effect: str, now: dict, before: dict, recording, base, sim) -> None:
    """How much the effect changes its own channels, where that is known in closed form."""
    saturation = sim.settings.sensors.mats.saturation_pa
    if effect == "mat_gain=1.2":
        ratio = _loaded_ratio(now["mats"], before["mats"], saturation)
        assert np.isfinite(ratio).sum() > 100
        np.testing.assert_allclose(ratio[np.isfinite(ratio)], 1.2, rtol=0.02)  # light first frames: noise, steps
    elif effect == "mat_creep=0.1":
        ratio = _loaded_ratio(now["mats"], before["mats"], saturation)
        loaded_s = recording.truth.arrays["mat_time"] - sim.timeline.phase("sit_down").start
        late = (loaded_s > 3.0) & np.isfinite(ratio)
        assert late.sum() > 50
        assert np.all(ratio[late] > 1.0) and ratio[late][-1] > ratio[late][0] and ratio[-1] < 1.0 + 0.1 * np.log10(1.0 + 7.0)
    elif effect == "exo_friction=3":
        # The drive compliance winds up behind the friction torque: the encoders lag the knee.
        truth, truth_before = recording.truth.arrays, base.truth.arrays
        lag = recording.streams.streams["/exo/joint_states"].position - truth["encoder_knee_true"]
        lag_before = base.streams.streams["/exo/joint_states"].position - truth_before["encoder_knee_true"]
        step = 2.0 * np.pi / sim.settings.sensors.encoder_counts
        assert np.abs(lag_before).max() <= 0.5 * step + 1e-12 and np.abs(lag).max() > 2.0 * step


@pytest.mark.parametrize("effect, condition, changed, same", EFFECTS, ids=[e[0] for e in EFFECTS])
def test_hidden_effect_changes_what_it_should(baseline_sessions, baselines, effect, condition, changed, same):
    recording, sim = _session(condition, parse_effects([effect]), duration=7.0)
    now, before = _channels(recording), baselines[condition]
    for name in changed:
        assert not np.array_equal(now[name], before[name]), f"{effect} left {name} unchanged"
    for name in same:
        np.testing.assert_array_equal(now[name], before[name], err_msg=f"{effect} changed {name}")
    # Only the payload weighs during the static standing trial; the other physical effects act
    # once the seat is loaded or the sway starts, and the mat effects on the unloaded mat
    # change nothing: so every channel of the calibration window is as without the effect.
    if not effect.startswith("payload"):
        cal_end = recording.streams.info["calibration"]["end"]
        now_cal, before_cal = _channels(recording, cal_end), _channels(baseline_sessions[condition], cal_end)
        for name in ALL_CHANNELS:
            np.testing.assert_array_equal(now_cal[name], before_cal[name], err_msg=f"{effect} changed {name} while standing")
    _effect_size(effect, now, before, recording, baseline_sessions[condition], sim)


def test_payload_adds_its_weight_to_the_plates(baselines):
    recording, _ = _session("comfort", parse_effects(["payload=5"]), duration=7.0)
    quiet = recording.truth.arrays["plate_time"] > QUIET_FROM
    added = _channels(recording)["plates"][:, [2, 5]].sum(axis=1) - baselines["comfort"]["plates"][:, [2, 5]].sum(axis=1)
    assert added[quiet].mean() == pytest.approx(5.0 * 9.81, rel=0.01)


def test_lower_friction_makes_the_high_seat_slip_and_the_feet_push(baselines):
    recording, sim = _session("high", parse_effects(["friction=0.3"]), duration=7.0)
    truth = recording.truth.arrays
    quiet = truth["plate_time"] > QUIET_FROM
    feet_x = truth["feet_force"][quiet, 0].mean()
    base_feet_x = baselines["high"]["plates"][quiet, 0].mean()
    assert abs(feet_x) > abs(base_feet_x) + 20.0  # the shear the seat cannot hold goes to the feet
    assert sim.slip(truth["time"][-1]) > 0.0


def test_unknown_scenario_is_a_clear_error():
    with pytest.raises(ScenarioError, match="unknown"):
        simulate(ScenarioRequest("treadmill", None, None, Effects(), 1, 6.0))


def test_a_taller_subject_gets_longer_chair_legs_and_the_same_balance():
    subject = BUILTIN_SUBJECTS["S3"]
    recording, sim = record_chair(ChairTrialSpec("comfort", subject, Effects(), 7, 7.0))
    exo = recording.streams.info["exo"]
    assert exo["lower"] == pytest.approx(0.45 * subject.height / 1.63, abs=1e-4) and exo["upper"] > 0.42
    truth = recording.truth.arrays
    quiet = truth["plate_time"] > QUIET_FROM
    vertical = truth["feet_force"][quiet, 2] + truth["exo_force"][quiet, 2]
    assert vertical.mean() == pytest.approx((subject.mass + 2.0) * 9.81, rel=0.005)
    # Balanced at mid-foot (0.06 m ahead of the ankles) when the sit-down ends; sway then moves
    # the feet's centre of pressure by about a centimetre, staying on the foot.
    force, moment = sim.evaluate(np.array([sim.timeline.phase("sit_down").end])).plates["feet"]
    assert sim.plate_origins["feet"][0] - moment[0, 1] / force[0, 2] == pytest.approx(0.06, abs=1e-4)
    feet_cop_x = sim.plate_origins["feet"][0] - truth["feet_moment"][quiet, 1] / truth["feet_force"][quiet, 2]
    assert np.all((feet_cop_x > 0.0) & (feet_cop_x < 0.12))
