"""config/spinal_exo.yaml: Table 4 contact limits and the device blocks load."""

import pytest

from exo_core.config import load

TABLE4 = {"pelvis": (162.40, 97.44), "thigh": (333.40, 200.04), "torso": (230.30, 138.18)}


@pytest.mark.parametrize("site", sorted(TABLE4))
def test_contact_limits_are_table4(site):
    limits = load("spinal_exo", ("contact_limits",))["contact_limits"]
    normal, shear = TABLE4[site]
    assert (limits[site]["normal"], limits[site]["shear"]) == (normal, shear)
    # Table 4 caption: shear limits follow from a friction coefficient of 0.6.
    assert limits[site]["shear"] == pytest.approx(limits["friction_coefficient"] * normal,
                                                  abs=0.01)


def test_prototype_beam_is_table6():
    beam = load("spinal_exo", ("beam",))["beam"]
    assert beam["radius"] == 0.00198 and beam["count"] == 3 and beam["polynomial_order"] == 8
