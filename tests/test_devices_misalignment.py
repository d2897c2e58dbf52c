"""Misalignment regression, seed 001 eqs. (22)-(23) with Table 3."""

import numpy as np
import pytest

from exo_core.devices import misalignment as mis


@pytest.fixture(scope="module")
def model() -> mis.MisalignmentModel:
    return mis.MisalignmentModel.table3()


def test_coefficients_are_table3(model):
    t, h = model.torso_connector, model.exo_hip
    assert (t.constant, t.torso, t.hip) == (-0.0268, 0.3549, -0.1955)
    assert (h.constant, h.torso, h.hip) == (0.0963, -0.4669, 0.6527)


@pytest.mark.parametrize("torso, hip, exo_torso, exo_hip", [
    # by hand: theta_T^E = -0.0268 + 0.3549 T - 0.1955 H, theta_H^E = 0.0963 - 0.4669 T + 0.6527 H
    (0.0, 0.0, -0.0268, 0.0963),
    (0.5, 1.0, -0.04485, 0.51555),  # -0.0268 + 0.17745 - 0.1955; 0.0963 - 0.23345 + 0.6527
    (0.3, 1.4, -0.19403, 0.87001),  # -0.0268 + 0.10647 - 0.2737; 0.0963 - 0.14007 + 0.91378
    (-0.1, -0.2, -0.02319, 0.01245),  # -0.0268 - 0.03549 + 0.0391; 0.0963 + 0.04669 - 0.13054
])
def test_hand_computed_values(model, torso, hip, exo_torso, exo_hip):
    s = mis.exo_state(model, torso, hip)
    assert float(s.torso_connector) == pytest.approx(exo_torso, abs=1e-9)
    assert float(s.exo_hip) == pytest.approx(exo_hip, abs=1e-9)


def test_vectorised_over_a_lift(model):
    torso = np.linspace(0.0, 0.6, 7)
    hip = np.linspace(0.0, 1.4, 7)
    s = mis.exo_state(model, torso, hip)
    assert s.exo_hip.shape == (7,)
    # A stoop lift flexes the exo hip less than the human hip (p_H^H < 1, p_H^T < 0).
    assert np.all(s.exo_hip[1:] < hip[1:])
