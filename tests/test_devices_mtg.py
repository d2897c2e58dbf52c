"""Muscle torque generators, seed 001 eqs. (2)-(3)."""

import numpy as np
import pytest

from exo_core.devices import mtg

MTGS = mtg.load_mtgs()


def test_names_follow_the_contract():
    assert set(MTGS) == {f"{j}_{d}_mtg" for j in ("hip", "knee", "lumbar")
                         for d in ("flexion", "extension")}
    assert mtg.mtg_name("hip", "extension", "r") == "hip_r_extension_mtg"
    assert mtg.coordinate_mtg_names("lumbar_bending") == ("lumbar_bending_flexion_mtg", "lumbar_bending_extension_mtg")


@pytest.mark.parametrize("name", sorted(MTGS))
def test_active_curve_peaks_at_one_at_the_optimal_angle(name):
    p = MTGS[name]
    q = np.linspace(p.optimal_angle - 2.0, p.optimal_angle + 2.0, 4001)
    f = mtg.active_torque_angle(q, p)
    assert f.max() == pytest.approx(1.0, abs=1e-12)
    assert q[np.argmax(f)] == pytest.approx(p.optimal_angle, abs=1e-3)
    assert mtg.active_torque_angle(p.optimal_angle + p.active_width, p) == pytest.approx(
        np.exp(-0.5))


@pytest.mark.parametrize("name", sorted(MTGS))
def test_torque_velocity_defining_points(name):
    p = MTGS[name]
    w = p.max_velocity
    assert mtg.torque_velocity(0.0, p) == pytest.approx(1.0)
    assert mtg.torque_velocity(w, p) == pytest.approx(0.0, abs=1e-15)
    assert mtg.torque_velocity(1.5 * w, p) == 0.0  # no negative active torque past omega_max
    assert mtg.torque_velocity(w / 2, p) == pytest.approx(p.half_velocity_multiplier)
    assert mtg.torque_velocity(-w, p) == pytest.approx(p.eccentric_multiplier)
    u = np.linspace(-1.2, 1.2, 2401) * w
    assert np.all(np.diff(mtg.torque_velocity(u, p)) <= 1e-15)  # never rises with velocity
    h = 1e-6 * w  # slope continuous at 0 (C1 join of the eccentric and concentric branches)
    left = (1.0 - mtg.torque_velocity(-h, p)) / h
    right = (mtg.torque_velocity(h, p) - 1.0) / h
    assert left == pytest.approx(right, rel=1e-3)


@pytest.mark.parametrize("name", sorted(MTGS))
def test_passive_torque_grows_with_stretch(name):
    p = MTGS[name]
    direction = np.sign(p.passive_one_angle - p.passive_zero_angle)
    # Extensors are stretched by flexion, flexors by extension (flexion-positive angles).
    assert direction == (1.0 if p.direction == "extension" else -1.0)
    before = p.passive_zero_angle - direction * np.linspace(0.0, 1.0, 11)
    np.testing.assert_array_equal(mtg.passive_torque_angle(before, p), 0.0)
    stretch = p.passive_zero_angle + direction * np.linspace(0.01, 1.5, 50)
    assert np.all(np.diff(mtg.passive_torque_angle(stretch, p)) > 0)
    assert mtg.passive_torque_angle(p.passive_one_angle, p) == pytest.approx(1.0)


def test_capacity_gives_strength_and_passive_torque_for_the_qp():
    p = MTGS["hip_extension_mtg"]
    c = mtg.capacity(p, np.array([p.optimal_angle, 1.8]), np.array([0.0, 0.0]), side="r")
    assert c.name == "hip_r_extension_mtg" and c.sign == -1.0
    assert c.max_active[0] == pytest.approx(p.max_isometric_torque)
    assert c.passive[0] > 0.0 and c.passive[1] > c.passive[0]  # hip flexed past the onset
    # Hip extending (qdot < 0) is concentric for the extensor: less strength.
    moving = mtg.capacity(p, p.optimal_angle, -0.3 * p.max_velocity)
    assert float(moving.max_active) < p.max_isometric_torque
    # ... and passive damping (1 - beta^P omega/omega_max) lowers the passive torque.
    assert float(moving.passive) < c.passive[0]


def test_eq3_by_hand_for_an_extensor_being_stretched():
    # Eq. (3) composed here from its curves: tau_0 [a f^A(q) f^V(omega) + f^P(q)(1 - beta^P omega/omega_max)]
    # with omega = -qdot for an extensor. Flexing the lumbar joint (qdot > 0) lengthens the
    # extensor: eccentric, so f^V > 1 and the passive damping term > 1.
    p = MTGS["lumbar_extension_mtg"]
    q, qd = 1.0, 0.5
    t0, t1, th = (float(mtg.mtg_torque(p, a, q, qd)) for a in (0.0, 1.0, 0.5))
    f_v = float(mtg.torque_velocity(-qd, p))
    assert f_v > 1.0
    active = p.max_isometric_torque * float(mtg.active_torque_angle(q, p)) * f_v
    passive = p.max_isometric_torque * float(mtg.passive_torque_angle(q, p)) * (
        1.0 + p.passive_damping * qd / p.max_velocity)
    assert passive > 0.0
    assert t0 == pytest.approx(passive, rel=1e-12)
    assert t1 - t0 == pytest.approx(active, rel=1e-12)
    assert th == pytest.approx(0.5 * (t0 + t1))  # affine in the activation


def test_eq2_joint_torque_signs_and_damping():
    fl, ex = MTGS["hip_flexion_mtg"], MTGS["hip_extension_mtg"]
    beta = mtg.joint_damping(fl, ex, eta=0.1)
    assert beta == pytest.approx(0.1 * (157.293 + 175.746) / (9.18043 + 9.02335))
    q = 0.5
    extending = mtg.joint_torque(fl, ex, 0.0, 1.0, q, 0.0, eta=0.1)
    flexing = mtg.joint_torque(fl, ex, 1.0, 0.0, q, 0.0, eta=0.1)
    assert extending < 0.0 < flexing
    still = mtg.joint_torque(fl, ex, 0.0, 0.0, q, 0.0, eta=0.1)
    moving = mtg.joint_torque(fl, ex, 0.0, 0.0, q, 1.0, eta=0.1)
    assert float(moving) < float(still)  # damping opposes the velocity


def test_impossible_parameters_raise_a_typed_error():
    good = MTGS["knee_flexion_mtg"]
    from dataclasses import replace
    with pytest.raises(mtg.MTGParameterError, match="1/2"):
        replace(good, half_velocity_multiplier=0.6)
    with pytest.raises(mtg.MTGParameterError, match="eccentric"):
        replace(good, eccentric_multiplier=0.9)
