"""exo_core.studies.accuracy: the live spreads read back from a graph's output (issue 10 item 4)."""

import numpy as np
import pytest

from exo_core.studies.accuracy import SETTLE_S, live_spread


def _truth():
    time = np.arange(0.0, 10.0, 0.01)
    phase = np.where(time < 4.0, "stand", "quiet")
    plate_time = np.arange(0.0, 10.0, 0.001)
    mass = 80.0
    feet = np.zeros((len(plate_time), 3))
    feet[:, 2] = 0.4 * mass * 9.81  # the feet carry 40 %: support 60 %
    return {"time": time, "phase": phase, "plate_time": plate_time, "feet_force": feet, "body_mass": np.array(mass)}


def test_only_quiet_frames_after_settling_count_and_spreads_are_frame_to_frame():
    truth = _truth()
    first_ns = 5_000_000_000  # the recording's first marker stamp = truth time 0
    stamps = [first_ns + int(t * 1e9) for t in np.arange(0.0, 10.0, 1 / 60)]
    rng = np.random.default_rng(3)
    support = {s: 60.0 + rng.normal(0.0, 0.2) for s in stamps}
    hip = {s: -25.0 + rng.normal(0.0, 1.0) for s in stamps}
    for s in stamps[:100]:  # standing: wildly different, must not count
        support[s], hip[s] = 0.0, 40.0
    modes = {s: "measured" for s in stamps}
    spread = live_spread(support, modes, hip, first_ns, truth)
    quiet = [s for s in stamps if (s - first_ns) * 1e-9 >= 4.0 + SETTLE_S]
    assert spread.frames == len(quiet) and spread.modes == {"measured": len(quiet)}
    assert spread.truth_support_pct_median == pytest.approx(60.0)
    assert spread.support_pct_median == pytest.approx(60.0, abs=0.05)
    assert spread.support_sd_pct == pytest.approx(0.2, rel=0.15)
    assert spread.hip_sd_nm == pytest.approx(1.0, rel=0.15)


def test_the_truths_own_sway_and_the_error_sd_are_given_beside_the_spread():
    """The bars are on the estimate's own sd; where the truth moves (sway), an estimate that
    follows it has that sd too. The truth's sd and the sd of estimate - truth tell them apart."""
    truth = _truth()
    time = truth["time"]
    sway = 1.2 * np.sin(2 * np.pi * 0.3 * time)  # a slow 1.2 N m hip sway
    tau = np.zeros((len(time), 2))
    tau[:, 0], tau[:, 1] = -25.0 + sway, -25.0 + sway
    truth |= {"tau": tau, "joint_names": np.array(["hip_flexion_r", "hip_flexion_l"])}
    first_ns = 5_000_000_000
    stamps = [first_ns + int(t * 1e9) for t in np.arange(0.0, 10.0, 1 / 60)]
    rng = np.random.default_rng(4)
    hip = {s: -25.0 + 1.2 * np.sin(2 * np.pi * 0.3 * (s - first_ns) * 1e-9) + rng.normal(0.0, 0.5) for s in stamps}
    support = {s: 60.0 + rng.normal(0.0, 0.2) for s in stamps}
    spread = live_spread(support, {}, hip, first_ns, truth)
    quiet = np.array([(s - first_ns) * 1e-9 for s in stamps if (s - first_ns) * 1e-9 >= 4.0 + SETTLE_S])
    expected_sway = np.std(1.2 * np.sin(2 * np.pi * 0.3 * quiet))
    assert spread.truth_hip_sd_nm == pytest.approx(expected_sway, rel=0.02)
    assert spread.hip_error_sd_nm == pytest.approx(0.5, rel=0.15)
    assert spread.hip_sd_nm == pytest.approx(np.hypot(expected_sway, 0.5), rel=0.1)
    assert spread.truth_support_sd_pct == pytest.approx(0.0, abs=1e-9)
    assert spread.support_error_sd_pct == pytest.approx(spread.support_sd_pct)


def test_without_the_truths_moments_the_error_sd_is_nan_not_a_guess():
    first_ns = 5_000_000_000
    stamps = [first_ns + int(t * 1e9) for t in np.arange(5.0, 10.0, 1 / 60)]
    spread = live_spread({s: 60.0 for s in stamps}, {}, {s: -25.0 for s in stamps}, first_ns, _truth())
    assert np.isnan(spread.hip_error_sd_nm) and np.isnan(spread.truth_hip_sd_nm)
    assert spread.hip_sd_nm == 0.0
