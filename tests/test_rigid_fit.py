"""Batched plate fits (exo_core.kinematics.rigid_fit) equal one-at-a-time Kabsch fits and recover poses."""

import numpy as np
import pinocchio as pin

from exo_core.kinematics.calibration import MarkerLayout
from exo_core.kinematics.rigid_fit import PlateFitter, rigid_transform, rigid_transforms


def _random_pose(rng) -> np.ndarray:
    return pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3)).homogeneous


def test_batched_transforms_recover_each_pose_and_never_reflect():
    rng = np.random.default_rng(4)
    local = rng.normal(size=(5, 4, 3)) * 0.1
    truth = np.array([_random_pose(rng) for _ in range(5)])
    measured = np.einsum("sij,skj->ski", truth[:, :3, :3], local) + truth[:, None, :3, 3]
    fitted = rigid_transforms(local, measured)
    np.testing.assert_allclose(fitted, truth, atol=1e-9)
    assert np.all(np.linalg.det(fitted[:, :3, :3]) > 0)
    mirrored = measured * np.array([1.0, 1.0, -1.0])  # a reflected set: best proper rotation, det +1
    assert np.all(np.linalg.det(rigid_transforms(local, mirrored)[:, :3, :3]) > 0)
    for s in range(5):
        np.testing.assert_allclose(rigid_transform(local[s], measured[s]), fitted[s], atol=1e-12)


def test_plates_of_different_sizes_and_missing_markers_fit_or_are_reported_unseen():
    rng = np.random.default_rng(5)
    local = {"a_1": [0, 0, 0], "a_2": [0.1, 0, 0], "a_3": [0, 0.1, 0],
             "b_1": [0, 0, 0], "b_2": [0.2, 0, 0], "b_3": [0, 0.1, 0], "b_4": [0, 0, 0.1],
             "c_1": [0, 0, 0], "c_2": [0.1, 0, 0], "c_3": [0, 0.1, 0],
             "d_1": [0, 0, 0], "d_2": [0.05, 0, 0], "d_3": [0, 0.08, 0.02]}
    layout = MarkerLayout.from_known({k: np.array(v, float) for k, v in local.items()})
    fitter = PlateFitter(layout)
    # a and d complete (fitted together), b misses b_2 (fitted alone), c misses c_3 (unseen).
    labels = ["b_4", "a_1", "a_2", "a_3", "b_1", "b_3", "c_1", "c_2", "d_3", "d_1", "d_2"]
    for attempt in range(3):  # the label set repeats, as frames do: the cached placement is reused
        poses = {seg: _random_pose(rng) for seg in "abcd"}
        order = labels if attempt < 2 else labels[::-1]
        measured = np.array([poses[l[0]][:3, :3] @ np.array(local[l], float) + poses[l[0]][:3, 3] for l in order])
        plates = fitter.fit(order, measured)
        assert set(plates.poses) == {"a", "b", "d"} and plates.unseen == ("c",)
        for segment in ("a", "b", "d"):
            np.testing.assert_allclose(plates.poses[segment], poses[segment], atol=1e-9)
            assert plates.rms_m[segment] < 1e-9
