"""The simulated lab's parts: soft contact, timeline, postures, sensors, effects, truth file."""

import json

import numpy as np
import pinocchio as pin
import pytest

from exo_core.devices.seat_pad import CELL_AREA_M2, pad_grid
from exo_core.lab import sensors
from exo_core.lab.effects import EffectError, Effects, parse_effects
from exo_core.lab.posture import (SagittalPosture, configuration, differentiate, pitch_quaternion, quaternion_pitch,
                                  rotation_y)
from exo_core.lab.soft_contact import ThighAxis, ThighSurface, TissueLaw, contact_field, deformation, solve_sinking
from exo_core.lab.timeline import Sway, min_jerk, sequential
from exo_core.lab.truth import Truth
from exo_core.models.chair import make_pose, pad_pose_from_thigh
from exo_core.models.human import build_human
from exo_core.subject import BUILTIN_SUBJECTS

GRID = pad_grid("right")
SURFACE = ThighSurface(0.075, 0.060, 0.395)
LAW = TissueLaw(15e3, 0.03, 3.0)


def _axis(n: int, pitch_deg: float = 0.0) -> ThighAxis:
    """A thigh lying along the pad, its hip end 5 cm behind the pad's rear edge."""
    a = np.radians(pitch_deg)
    direction = np.tile([np.cos(a), 0.0, -np.sin(a)], (n, 1))
    origin = np.tile([-0.05 * np.cos(a), 0.0, 0.075 + 0.05 * np.sin(a)], (n, 1))
    return ThighAxis(origin, direction)


# ----------------------------------------------------------------------------- soft contact

def test_sinking_gives_the_requested_normal_force_and_more_load_more_area():
    targets = np.array([20.0, 100.0, 250.0])
    axis = _axis(3)
    depth = solve_sinking(GRID, axis, SURFACE, LAW, targets)
    field = contact_field(GRID, axis, depth, SURFACE, LAW, np.zeros(3), 0.5)
    np.testing.assert_allclose(field.normal_force, targets, rtol=1e-8)
    area = (field.pressure > 0).sum(axis=(1, 2))
    assert np.all(np.diff(depth) > 0) and np.all(np.diff(area) >= 0) and area[0] < area[-1]
    # Contact area = where the tissue deforms: the light load leaves part of the mat unloaded.
    overlap = deformation(GRID, axis, SURFACE) + depth[:, None] * GRID.normals.reshape(-1, 3)[:, 2]
    np.testing.assert_array_equal(field.pressure.reshape(3, -1) > 0, overlap > 0)
    assert 0 < area[0] < 800


def test_softer_tissue_spreads_the_same_load_wider_and_lower():
    axis = _axis(1, pitch_deg=2.0)
    target = np.array([200.0])
    fields = []
    for law in (LAW, LAW.softened(2.0)):
        depth = solve_sinking(GRID, axis, SURFACE, law, target)
        fields.append(contact_field(GRID, axis, depth, SURFACE, law, np.zeros(1), 0.5))
    stiff, soft = fields
    assert soft.pressure.max() < stiff.pressure.max()
    assert (soft.pressure > 500).sum() >= (stiff.pressure > 500).sum()
    np.testing.assert_allclose(soft.normal_force, stiff.normal_force, rtol=1e-8)


def test_shear_beyond_friction_is_not_held():
    axis = _axis(2)
    depth = solve_sinking(GRID, axis, SURFACE, LAW, np.array([200.0, 200.0]))
    wanted = np.array([50.0, 400.0])
    field = contact_field(GRID, axis, depth, SURFACE, LAW, wanted, 0.5)
    total = CELL_AREA_M2 * field.pressure.sum(axis=(1, 2))
    np.testing.assert_allclose(field.force[0, 0], 50.0, rtol=1e-12)
    np.testing.assert_allclose(field.force[1, 0], 0.5 * total[1], rtol=1e-12)
    np.testing.assert_allclose(field.unheld_shear, [0.0, 400.0 - 0.5 * total[1]], atol=1e-9)


@pytest.mark.parametrize("side, lateral", [("right", -1.0), ("left", 1.0)])
def test_a_thigh_moved_laterally_loads_the_lateral_columns_and_is_pushed_back(side, lateral):
    """Column 0 is the lateral edge: at -y on the right pad, +y on the left (CONTRACT.md)."""
    grid = pad_grid(side)
    assert np.all(lateral * grid.centres[:, 0, 1] > 0.04) and np.all(lateral * grid.centres[:, -1, 1] < -0.04)
    base = _axis(1)
    origin = base.origin.copy()
    origin[:, 1] = lateral * 0.01  # 1 cm toward the lateral edge
    axis = ThighAxis(origin, base.direction)
    depth = solve_sinking(grid, axis, SURFACE, LAW, np.array([200.0]))
    field = contact_field(grid, axis, depth, SURFACE, LAW, np.zeros(1), 0.5)
    p = field.pressure[0]
    assert (p.sum(axis=0) * np.arange(20)).sum() / p.sum() < 8.5  # centred: 9.5
    assert -lateral * field.force[0, 1] > 10.0  # the trough's wall pushes the thigh medially
    np.testing.assert_allclose(field.normal_force, 200.0, rtol=1e-8)


def test_tilting_the_thigh_moves_the_centre_of_pressure():
    rows = np.arange(40)
    cops = []
    for pitch in (-2.0, 0.0, 2.0):  # negative: the knee end rises off the pad
        axis = _axis(1, pitch)
        depth = solve_sinking(GRID, axis, SURFACE, LAW, np.array([200.0]))
        p = contact_field(GRID, axis, depth, SURFACE, LAW, np.zeros(1), 0.5).pressure[0]
        cops.append((p.sum(axis=1) * rows).sum() / p.sum())
    assert cops[0] < cops[1] < cops[2]


# ----------------------------------------------------------------------------- timeline

def test_min_jerk_is_smooth_and_bounded():
    t = np.linspace(-1.0, 3.0, 4001)
    s = min_jerk(t, 0.0, 2.0)
    assert s[0] == 0.0 and s[-1] == 1.0 and np.all(np.diff(s) >= 0.0)
    velocity = np.gradient(s, t)
    assert abs(velocity[t < 0].max()) < 1e-12 and velocity.max() == pytest.approx(15 / 8 / 2.0, rel=1e-3)


def test_sway_has_the_requested_rms_band_and_smooth_onset():
    rng = np.random.default_rng(3)
    sway = Sway.seeded(rng, np.array([0.002, 0.01]), (0.1, 0.5), 4, (1.0, 2.0))
    assert np.all((sway.frequencies >= 0.1) & (sway.frequencies <= 0.5))
    t = np.linspace(0.0, 400.0, 200001)
    values = sway(t)
    assert np.all(values[t <= 1.0] == 0.0)
    rms = np.sqrt(np.mean((values[t > 50] - values[t > 50].mean(axis=0)) ** 2, axis=0))
    np.testing.assert_allclose(rms, [0.002, 0.01], rtol=0.15)


def test_phases_follow_each_other():
    timeline = sequential({"calibration": 2.0, "sit_down": 2.5, "quiet": 10.0})
    assert timeline.duration == pytest.approx(14.5)
    assert list(timeline.names_at(np.array([0.5, 3.0, 14.0]))) == ["calibration", "sit_down", "quiet"]


# ----------------------------------------------------------------------------- postures

def test_feet_stay_put_and_velocities_are_those_of_the_posture():
    human = build_human(BUILTIN_SUBJECTS["C1"])

    def q_of_t(t):
        return configuration(human, SagittalPosture(1.2 + 0.1 * np.sin(t), -0.2 + 0.05 * np.cos(2 * t),
                                                    -0.1 + 0.05 * np.sin(t), 0.3 + 0 * t, 0 * t, 0.5 + 0 * t))

    traj = differentiate(q_of_t, np.array([0.3, 1.7]))
    model, data = human.model, human.model.createData()
    for k in range(2):
        pin.forwardKinematics(model, data, traj.q[k], traj.v[k], traj.a[k])
        pin.updateFramePlacements(model, data)
        for foot in ("r_foot", "l_foot"):
            fid = model.getFrameId(foot)
            assert np.abs(pin.getFrameVelocity(model, data, fid, pin.LOCAL_WORLD_ALIGNED).vector).max() < 1e-8
            assert np.abs(pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).vector).max() < 1e-6
        np.testing.assert_allclose(data.oMf[model.getFrameId("r_foot")].translation[[0, 2]], [0.0, human.geometry.ankle_height], atol=1e-12)


def test_pitch_rotation_and_quaternion_agree_with_pinocchio():
    angles = np.array([-1.0, 0.0, 0.3, 2.5])
    rotations, quaternions = rotation_y(angles), pitch_quaternion(angles)
    for angle, rotation, quaternion in zip(angles, rotations, quaternions):
        np.testing.assert_allclose(rotation, pin.utils.rpyToMatrix(0.0, angle, 0.0), atol=1e-15)
        np.testing.assert_allclose(pin.Quaternion(quaternion).toRotationMatrix(), rotation, atol=1e-15)
    np.testing.assert_allclose(rotations[2] @ [1.0, 0.0, 0.0], [np.cos(0.3), 0.0, -np.sin(0.3)])  # +x tips down
    np.testing.assert_allclose(quaternion_pitch(quaternions), angles, atol=1e-15)
    with pytest.raises(ValueError):
        quaternion_pitch(np.array([[0.1, 0.0, 0.0, np.sqrt(0.99)]]))


def test_pad_placement_matches_the_chair_model():
    """The lab's vectorised pad placement is models/chair.pad_pose_from_thigh."""
    from exo_core.lab.chair import ChairSimulation

    rear, pitch, sink = np.array([-0.03]), np.array([0.04]), np.array([0.0])
    rotation, origin = ChairSimulation._pad_in_thigh.__get__(_FakeSim())(rear, pitch, sink)
    expected = pad_pose_from_thigh(np.eye(4), np.array([-0.07, 0.0, 0.03]), 0.04)
    np.testing.assert_allclose(make_pose(rotation[0], origin[0]), expected, atol=1e-15)


class _FakeSim:
    class human:  # noqa: N801  (only the attribute the placement reads)
        class geometry:  # noqa: N801
            thigh_posterior_depth = 0.07


# ----------------------------------------------------------------------------- sensors

def test_acquisition_stamps_increase_strictly_at_the_rate():
    clock = sensors.ClockSettings(rate_hz=1000.0, jitter_s=1e-3, offset_s=0.0005)  # jitter > period: clipped
    t = sensors.acquisition_times(clock, 2.0, np.random.default_rng(0))
    assert t.size == 1999 and np.all(np.diff(t) > 0)
    assert np.abs(t - (0.0005 + np.arange(t.size) / 1000.0)).max() <= 0.25e-3 + 1e-15


def test_mat_threshold_saturation_gain_and_creep():
    settings = sensors.MatSettings(noise_pa=0.0, threshold_pa=500.0, saturation_pa=26664.0, resolution_pa=16.0,
                                   cell_gain_spread=0.0, creep_reference_s=1.0)
    p = np.zeros((3, 40, 20))
    p[:, 0, 0], p[:, 1, 1], p[:, 2, 2] = 400.0, 40000.0, 10000.0
    t = np.array([0.0, 10.0, 100.0])
    plain = sensors.measure_mat(p, t, settings, 1.0, 0.0, np.random.default_rng(0))
    assert np.all(plain[:, 0, 0] == 0.0) and np.all(plain[:, 1, 1] == np.float32(26664.0))
    np.testing.assert_allclose(plain[:, 2, 2], 10000.0, atol=8.0)
    gained = sensors.measure_mat(p, t, settings, 1.2, 0.0, np.random.default_rng(0))
    np.testing.assert_allclose(gained[:, 2, 2], 12000.0, atol=8.0)
    creeping = sensors.measure_mat(p, t, settings, 1.0, 0.05, np.random.default_rng(0))
    assert creeping[0, 2, 2] < creeping[1, 2, 2] < creeping[2, 2, 2]


def test_occluded_markers_are_missing_or_nan():
    settings = sensors.MarkerSettings(noise_m=0.001, occlusion_rate_hz=0.5, occlusion_mean_s=0.3,
                                      occlusion_nan_fraction=0.3, occlusion_free_s=0.5, resolution_m=2.0**-17)
    truth = np.zeros((1000, 10, 3))
    measured, present = sensors.measure_markers(truth, settings, 0.01, np.random.default_rng(1))
    nan = np.isnan(measured).any(axis=2)
    assert 0 < (~present).sum() and 0 < nan.sum()
    assert not np.any(nan[:50]) and np.all(present[:50])
    seen = present & ~nan
    assert np.std(measured[seen]) == pytest.approx(0.001, rel=0.05)


# ----------------------------------------------------------------------------- effects, truth

def test_effects_parse_and_reject():
    effects = parse_effects(["payload=5", "mat_gain=1.1"])
    assert effects.payload == 5.0 and effects.active() == {"payload": 5.0, "mat_gain": 1.1}
    assert json.loads(effects.to_json())["active"] == {"mat_gain": 1.1, "payload": 5.0}
    assert Effects().active() == {}
    for bad in ("payload", "weight=3", "payload=x", "payload=1000", "payload=1"):
        with pytest.raises(EffectError):
            parse_effects([bad, "payload=2"] if bad == "payload=1" else [bad])


def test_truth_file_is_reproducible_and_loads(tmp_path):
    arrays = {"time": np.arange(3.0), "joint_names": np.array(["a"]), "q": np.zeros((3, 1)), "tau": np.ones((3, 1)),
              "effects": np.array(Effects().to_json())}
    a = Truth(arrays).save(tmp_path / "a.truth.npz")
    b = Truth(dict(reversed(list(arrays.items())))).save(tmp_path / "b.truth.npz")
    assert a.read_bytes() == b.read_bytes()
    loaded = np.load(a)
    np.testing.assert_array_equal(loaded["tau"], 1.0)
    assert json.loads(str(loaded["effects"]))["active"] == {}
