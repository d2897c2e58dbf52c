"""Passive hip element, seed 001 eqs. (6)-(8) and the trends of Fig. 3."""

import math

import numpy as np
import pytest

from exo_core.devices import passive_hip as ph

FLEXION = np.deg2rad(np.arange(5.0, 91.0, 5.0))  # the lifting range of the exo hip


@pytest.fixture(scope="module")
def proto() -> ph.PassiveHipParameters:
    return ph.PassiveHipParameters.prototype()


def eq6_as_printed(alpha: float, p: ph.PassiveHipParameters) -> float:
    """Eqs. (6)-(7) transcribed literally, scalar, with the paper's atan(H/I) (valid for I > 0)."""
    s, pre = p.stiffness, p.pretension_length
    b, c, r = p.lever_arm, p.roller_distance, p.profile_radius
    i = c * math.cos(alpha) - b
    h = r - c * math.sin(alpha)
    a = math.sqrt(i**2 + h**2)
    e = math.sqrt(a**2 - r**2)
    gamma = math.atan(h / i)
    theta = math.atan(e / r)
    lam = math.pi / 2 - gamma - theta
    d = r * lam
    j = c * math.sin(lam - alpha)
    return s * (-c + b + d + e + pre) * j


def test_prototype_is_table6_column_o(proto):
    assert (proto.pretension, proto.lever_arm, proto.roller_distance, proto.profile_radius) == (
        0.30, 0.010, 0.030, 0.0075)


@pytest.mark.parametrize("deg", [10.0, 30.0, 45.0, 60.0])
def test_torque_equals_the_literal_equations(proto, deg):
    alpha = math.radians(deg)
    assert ph.torque(alpha, proto) == pytest.approx(eq6_as_printed(alpha, proto), rel=1e-12)


def test_elongation_and_moment_arm_vanish_at_zero(proto):
    g = ph.geometry(np.array([0.0]), proto)
    assert g.elongation[0] == pytest.approx(0.0, abs=1e-15)
    assert g.moment_arm[0] == pytest.approx(0.0, abs=1e-15)
    assert g.tangent_length[0] == pytest.approx(proto.roller_distance - proto.lever_arm)


def test_half_heart_gives_no_torque_in_extension(proto):
    extension = np.deg2rad(np.linspace(-60.0, 0.0, 31))
    np.testing.assert_array_equal(ph.torque(extension, proto), 0.0)
    assert np.all(ph.torque(FLEXION, proto) > 0.0)


def test_prototype_torque_is_tens_of_newton_metres(proto):
    tau = ph.torque(np.deg2rad([30.0, 60.0, 90.0]), proto)
    assert np.all(np.diff(tau) > 0)  # stiffening with flexion
    assert 10.0 < tau[1] < 40.0 and tau[2] < 60.0


@pytest.mark.parametrize("field, values, increasing", [
    ("pretension", (0.1, 0.2, 0.3, 0.4, 0.5), True),
    ("lever_arm", (0.006, 0.008, 0.010, 0.012, 0.014), True),
    ("profile_radius", (0.005, 0.00625, 0.0075, 0.00875, 0.010), True),
    ("roller_distance", (0.024, 0.027, 0.030, 0.033, 0.036), False),
])
def test_fig3_trends(proto, field, values, increasing):
    # Fig. 3 and section 5: more torque with higher P and B; a smaller R gives a flatter
    # profile; the optimiser's lower C goes with more support over the lifting range.
    curves = np.array([ph.torque(FLEXION, proto.with_(**{field: v})) for v in values])
    steps = np.diff(curves, axis=0)
    assert np.all(steps > 0) if increasing else np.all(steps < 0)


def test_torque_is_vectorised_over_any_shape(proto):
    alpha = np.deg2rad(np.array([[-10.0, 20.0], [40.0, 80.0]]))
    tau = ph.torque(alpha, proto)
    assert tau.shape == (2, 2)
    assert tau[1, 0] == pytest.approx(float(ph.torque(alpha[1, 0], proto)))


def test_prototype_is_fabricable_over_its_range(proto):
    ph.check_fabricable(proto, alpha_max=math.radians(120))


def test_rollers_reaching_into_the_profile_are_rejected(proto):
    # E^2 = C^2 + B^2 - 2 B C cos(a) - 2 R C sin(a) < 0 at 90 deg for R = 20 mm
    big = proto.with_(profile_radius=0.02)
    with pytest.raises(ph.UnfabricableProfile) as err:
        ph.check_fabricable(big, alpha_max=math.radians(120))
    assert err.value.params is big and err.value.e_squared <= 0.0
    assert 0.0 < err.value.alpha <= math.radians(120)
    with pytest.raises(ph.UnfabricableProfile):
        ph.torque(math.radians(90), big)
    assert ph.torque(math.radians(10), big) > 0.0  # fine where E > 0 still holds


@pytest.mark.parametrize("b", [0.030, 0.035])
def test_rollers_inside_the_lever_arm_are_rejected(proto, b):
    with pytest.raises(ph.UnfabricableProfile) as err:
        ph.torque(math.radians(30), proto.with_(lever_arm=b))
    assert "C <= B" in err.value.reason
