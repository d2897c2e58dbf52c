"""Geometry of the curved seat pad and its mat (CONTRACT.md, Devices; seed 000 eq. (1))."""

import numpy as np
import pytest

from exo_core.devices import seat_pad as sp


@pytest.mark.parametrize("side", ["right", "left"])
def test_cells_lie_on_the_trough_and_normals_point_at_its_axis(side):
    grid = sp.pad_grid(side)
    centres, normals, along, across = grid.flat()
    axis = np.array([0.0, 0.0, sp.PAD_RADIUS_M])  # centre of curvature, above the centre line
    radial = axis[1:] - centres[:, 1:]
    np.testing.assert_allclose(np.linalg.norm(radial, axis=1), sp.PAD_RADIUS_M, atol=1e-12)
    np.testing.assert_allclose(normals[:, 1:], radial / sp.PAD_RADIUS_M, atol=1e-12)
    for a, b in [(normals, along), (normals, across), (along, across)]:
        np.testing.assert_allclose(np.einsum("ij,ij->i", a, b), 0.0, atol=1e-12)


def test_neighbouring_cells_are_one_pitch_apart_along_the_surface():
    centres = sp.pad_grid("right").centres
    chord = np.linalg.norm(np.diff(centres, axis=1), axis=-1)
    arc = 2 * sp.PAD_RADIUS_M * np.arcsin(chord / (2 * sp.PAD_RADIUS_M))
    np.testing.assert_allclose(arc, sp.CELL_PITCH_M, rtol=1e-12)
    np.testing.assert_allclose(np.diff(centres[..., 0], axis=0), sp.CELL_PITCH_M, rtol=1e-12)


def test_lateral_edge_is_minus_y_on_the_right_and_plus_y_on_the_left():
    right, left = sp.pad_grid("right").centres, sp.pad_grid("left").centres
    assert right[0, 0, 1] < 0 < right[0, -1, 1]
    assert left[0, 0, 1] > 0 > left[0, -1, 1]
    mirror = left.copy()
    mirror[..., 1] *= -1
    np.testing.assert_allclose(mirror, right, atol=1e-15)


def test_mat_is_centred_on_the_pad():
    centres = sp.pad_grid("right").centres
    assert centres[0, 0, 0] - 0.5 * sp.CELL_PITCH_M == pytest.approx(sp.PAD_LENGTH_M - (centres[-1, 0, 0] + 0.5 * sp.CELL_PITCH_M))
    np.testing.assert_allclose(centres[:, :10, 1], -centres[:, :9:-1, 1], atol=1e-15)


def test_strength_gradient_matches_eq_1_at_first_and_last_row():
    s = sp.strength_gradient(20.0, 0.8, 1.2)
    assert s[0] == pytest.approx(16.0) and s[-1] == pytest.approx(24.0)
    assert np.all(np.diff(s) > 0)
    np.testing.assert_allclose(sp.strength_gradient(5.0, 1.0, 1.0), 5.0)
