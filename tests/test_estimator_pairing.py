"""Pairing of 60 Hz mat frames with 100 Hz joint states by stamp (exo_core.estimation.pairing)."""

import numpy as np
import pytest

from exo_core.estimation.pairing import JointSample, Pairer

MS = 1_000_000


def _joint(stamp_ns: int, v: float = 0.0) -> JointSample:
    return JointSample(stamp_ns=stamp_ns, q=np.array([stamp_ns * 1e-9]), v=np.array([v]))


def _mat(value: float) -> np.ndarray:
    return np.full((40, 20), value)


def _feed(pairer: Pairer, seconds: float, left: bool = True, joint_gap=None) -> list:
    """Interleave 100 Hz joints and 60 Hz mats in stamp order, as a player would."""
    events = [(k * 10 * MS, "j") for k in range(int(seconds * 100))]
    events += [(round(k * 1e9 / 60), "m") for k in range(int(seconds * 60))]
    out = []
    for stamp, kind in sorted(events):
        if kind == "j":
            if joint_gap and joint_gap[0] <= stamp < joint_gap[1]:
                continue
            pairer.push_joints(_joint(stamp, v=stamp * 1e-9))  # v = t: acceleration 1
        else:
            pairer.push_mat("right", stamp, _mat(stamp))
            if left:
                pairer.push_mat("left", stamp, _mat(-stamp))
        out += pairer.pop_ready()
    return out + pairer.flush()


def test_every_frame_pairs_with_the_nearest_joint_state_within_tolerance():
    pairer = Pairer()
    frames = _feed(pairer, 1.0)
    assert len(frames) == 60 and pairer.stats.dropped_total == 0
    for f in frames:
        assert abs(f.offset_ns) <= 5 * MS  # nearest of a 10 ms grid
        assert f.right[0, 0] == f.stamp_ns and f.left[0, 0] == -f.stamp_ns
        assert not f.left_mirrored
    assert [f.stamp_ns for f in frames] == sorted(f.stamp_ns for f in frames)


def test_acceleration_is_the_central_difference_of_velocities():
    frames = _feed(Pairer(), 0.5)
    interior = [f for f in frames if 0.02 < f.stamp_ns * 1e-9 < 0.45]
    assert interior and all(abs(f.qdd[0] - 1.0) < 1e-9 for f in interior)


def test_a_gap_in_the_joint_states_drops_frames_and_says_why():
    pairer = Pairer()
    frames = _feed(pairer, 1.0, joint_gap=(300 * MS, 400 * MS))
    # Mat frames 300-400 ms whose nearest surviving joint state is > 6 ms away are dropped.
    dropped = pairer.stats.dropped
    assert sum(dropped.values()) == 60 - len(frames) > 0
    assert list(dropped) == ["no joint state within 6 ms"]
    assert all(not 306 * MS < f.stamp_ns < 394 * MS for f in frames)


def test_right_mat_only_mirrors_the_left_and_a_missing_left_is_a_drop_once_seen():
    frames = _feed(Pairer(), 0.3, left=False)
    assert frames and all(f.left_mirrored and np.array_equal(f.left, f.right) for f in frames)
    pairer = Pairer(left_mat="required")
    assert _feed(pairer, 0.3, left=False) == []
    assert pairer.stats.dropped["left mat frame missing"] == 18


@pytest.mark.parametrize("side", ["right", "left"])
def test_repeated_and_backward_stamps_are_counted_not_used(side):
    pairer = Pairer()
    for k in range(10):
        pairer.push_joints(_joint(k * 10 * MS))
    pairer.push_mat("right", 20 * MS, _mat(1))
    pairer.push_mat("left", 20 * MS, _mat(1))
    pairer.push_mat(side, 20 * MS, _mat(2))
    assert len(pairer.pop_ready()) == 1
    pairer.push_mat(side, 10 * MS, _mat(3))
    assert pairer.stats.dropped_total == 2


def test_a_left_frame_that_trails_its_right_frame_still_pairs():
    """Topics arrive independently: here every left frame comes after the next joint states."""
    pairer = Pairer()
    out = []
    for k in range(30):
        pairer.push_joints(_joint(k * 10 * MS))
    for k in range(15):
        stamp = round(k * 1e9 / 60)
        pairer.push_mat("right", stamp, _mat(stamp))
        out += pairer.pop_ready()  # joints are far ahead already: only the left is missing
        pairer.push_mat("left", stamp, _mat(-stamp))
    out += pairer.pop_ready() + pairer.flush()
    assert len(out) == 15 and pairer.stats.dropped_total == 0
    assert all(not f.left_mirrored and f.left[0, 0] == -f.stamp_ns for f in out)


@pytest.mark.ros
def test_node_counts_frames_held_for_an_unusable_info_as_drops(monkeypatch: pytest.MonkeyPatch):
    """No usable /recording/info: the node holds its inputs, and at the end every held frame
    is a counted drop (it used to vanish: counts in != out with nothing said)."""
    from std_msgs.msg import String

    from exo_msgs_py import convert, topics
    from exo_nodes.graph import new_context
    from exo_nodes.interface_estimator import InterfaceEstimatorNode
    from test_graph_helpers import use_graph_env

    use_graph_env(monkeypatch)
    context = new_context([])
    node = InterfaceEstimatorNode(context)
    try:
        node._on_info(String(data="subject: {}"))  # no id, mass, height
        for k in range(3):
            node._dispatch("mat_right", convert.image_to_msg(_mat(1.0).astype(np.float32), k * MS, "m"))
        drops = node._all_drops()
        assert drops == {(topics.INFO, "unusable info"): 1}  # held, not yet dropped
        node._drop_held()
        assert node._all_drops() == {(topics.INFO, "unusable info"): 1,
                                     (topics.MAT_RIGHT, "no usable /recording/info"): 3}
    finally:
        node.destroy_node()
        context.try_shutdown()


@pytest.mark.ros
def test_node_drops_and_counts_a_pose_with_nan_angles_or_wrong_rates(monkeypatch: pytest.MonkeyPatch):
    """The fitter's pose frames are checked on arrival: a rate per name or none, finite
    angles. A wrong-length rate column used to be read as zero rates, a NaN angle passed."""
    from exo_core.kinematics.fitted_state import EXO_POSE_TOPIC, pack_pose_state
    from exo_msgs_py import convert
    from exo_nodes.graph import new_context
    from exo_nodes.interface_estimator import InterfaceEstimatorNode
    from test_graph_helpers import use_graph_env

    use_graph_env(monkeypatch)
    context = new_context([])
    node = InterfaceEstimatorNode(context)
    try:
        names, values, rates = pack_pose_state({"pelvis": np.eye(4)}, np.zeros(6), {"knee_flexion_r": (0.5, -0.2)})
        good = convert.joint_state_to_msg(names, values, rates, stamp_ns=MS)
        short = convert.joint_state_to_msg(names, values, rates, stamp_ns=2 * MS)
        short.velocity = [float(r) for r in rates[:3]]  # as a faulty publisher would send it
        nan = convert.joint_state_to_msg(names, values, stamp_ns=3 * MS)
        nan.position[0] = float("nan")
        for msg in (good, short, nan):
            node._on_pose(msg)
        assert node._all_drops() == {(EXO_POSE_TOPIC, "invalid velocity"): 1, (EXO_POSE_TOPIC, "invalid position"): 1}
        assert [kind for kind, _ in node._held] == ["pose"]  # the good one waits for /recording/info
    finally:
        node.destroy_node()
        context.try_shutdown()


def _paired_frames(half_window: int, velocity) -> list:
    """1 s of 100 Hz joints with position t and velocity `velocity(t)`, 60 Hz mats: every frame
    the pairer releases, then those its flush gives."""
    pairer = Pairer(half_window=half_window)
    events = [(k * 10 * MS, "j") for k in range(100)] + [(round(k * 1e9 / 60), "m") for k in range(60)]
    out = []
    for stamp, kind in sorted(events):
        if kind == "j":
            t = stamp * 1e-9
            pairer.push_joints(JointSample(stamp, np.array([t]), np.array([velocity(t)])))
        else:
            pairer.push_mat("right", stamp, _mat(stamp))
            pairer.push_mat("left", stamp, _mat(stamp))
        out += pairer.pop_ready()
    return out + pairer.flush()


def _noisy_frames(half_window: int, rng_seed: int = 3) -> list:
    """Velocity v = t^2 plus white noise (sd 0.01)."""
    rng = np.random.default_rng(rng_seed)
    return _paired_frames(half_window, lambda t: t * t + rng.normal(scale=0.01))


def test_the_trailing_line_cuts_the_acceleration_noise_of_the_central_difference():
    """Same noisy velocities: the 11-sample trailing line (h = 5) gives the true slope 2 t at
    its window's centre (h joint states = 50 ms before the frame: the stated lag) without bias,
    with an error sd at most a fifth of the 3-sample line's (h = 1)."""
    errors = {}
    for h in (1, 5):
        frames = [f for f in _noisy_frames(h) if 0.1 < f.joints.stamp_ns * 1e-9 < 0.9]
        errors[h] = np.array([f.qdd[0] - 2 * (f.joints.stamp_ns * 1e-9 - h * 0.010) for f in frames])
    assert abs(errors[5].mean()) < 0.05
    assert errors[5].std() < errors[1].std() / 5.0, (errors[1].std(), errors[5].std())


def test_a_frame_does_not_wait_for_later_joint_states_than_the_pairing_needs():
    """The acceleration window trails the paired state, and a mat frame is released as soon as
    its nearest joint state is known: at once when a state at its stamp (or after it) is there,
    or when the newest lies less than half the stream's spacing before it; it waits only while
    the next state could be nearer. Its acceleration uses no later joint state."""
    pairer = Pairer(half_window=5)
    for k in range(4):  # 0..30 ms, velocity rising 2 rad/s per s
        pairer.push_joints(_joint(k * 10 * MS, v=0.02 * k))
    pairer.push_mat("right", 30 * MS, _mat(1.0))
    pairer.push_mat("left", 30 * MS, _mat(1.0))
    (frame,) = pairer.pop_ready()  # the state at 30 ms is there: nothing nearer can come
    assert frame.joints.stamp_ns == 30 * MS
    assert frame.qdd == pytest.approx([2.0])
    pairer.push_mat("right", 34 * MS, _mat(1.0))
    pairer.push_mat("left", 34 * MS, _mat(1.0))
    (frame,) = pairer.pop_ready()  # 4 ms after the newest: the next (>= 39 ms) is farther
    assert frame.joints.stamp_ns == 30 * MS
    pairer.push_mat("right", 37 * MS, _mat(1.0))
    pairer.push_mat("left", 37 * MS, _mat(1.0))
    assert pairer.pop_ready() == []  # 7 ms after the newest: the one at 40 ms would be nearer
    pairer.push_joints(_joint(40 * MS, v=99.0))  # an outlier the window of the 30 ms frame never saw
    (frame,) = pairer.pop_ready()
    assert frame.joints.stamp_ns == 40 * MS


def test_early_release_pairs_exactly_as_waiting_for_the_stream_does():
    """The early release changes when a frame is decided, never which state it pairs with:
    the live order (joints and mats interleaved) and a batch (every joint state first) agree."""
    live = _feed(Pairer(), 1.0, joint_gap=(400 * MS, 430 * MS))
    batch = Pairer()
    for k in range(100):
        if not 400 * MS <= k * 10 * MS < 430 * MS:
            batch.push_joints(_joint(k * 10 * MS, v=k * 0.01))
    for k in range(60):
        stamp = round(k * 1e9 / 60)
        batch.push_mat("right", stamp, _mat(stamp))
        batch.push_mat("left", stamp, _mat(-stamp))
    released = batch.pop_ready() + batch.flush()
    assert [(f.stamp_ns, f.joints.stamp_ns) for f in live] == [(f.stamp_ns, f.joints.stamp_ns) for f in released]
    assert len(live) > 50


def test_a_pairer_made_without_a_window_takes_the_configs(tmp_path, monkeypatch: pytest.MonkeyPatch):
    """The node reads config/estimator.yaml's window; a Pairer made without one (the offline
    replay) must pair with the same, or the offline path and the graph differ on the same fits."""
    from exo_core import config

    shipped = config.load("estimator")["pairing"]["acceleration_half_window"]
    assert Pairer().half_window == shipped
    (tmp_path / "estimator.yaml").write_text("pairing: {acceleration_half_window: 7}\n")
    monkeypatch.setenv("EXO_CONFIG_DIR", str(tmp_path))
    assert Pairer().half_window == 7
    assert Pairer(half_window=2).half_window == 2


@pytest.mark.parametrize("h", [5, 12])
def test_the_acceleration_is_that_of_h_joint_states_before_the_frame(h):
    """v = t^2 / 2 (acceleration t): the trailing line's slope is exactly the acceleration at its
    centre, h joint states (10 h ms) before the paired state: the lag config/estimator.yaml states."""
    frames = _paired_frames(h, lambda t: 0.5 * t * t)
    full = [f for f in frames if f.joints.stamp_ns >= 2 * h * 10 * MS]
    assert len(full) > 20
    for f in full:
        assert f.qdd[0] == pytest.approx(f.joints.stamp_ns * 1e-9 - h * 0.010, abs=1e-9)


def test_the_accelerations_noise_falls_as_the_window_to_the_power_minus_one_and_a_half():
    """White velocity noise of sd s through a least-squares line over 2h + 1 samples dt apart:
    the slope's sd is s / (dt sqrt(h (h + 1) (2h + 1) / 3)). h = 5 -> 12 divides it by 3.4."""
    sd = {}
    for h in (5, 12):
        errors = []
        for seed in range(4):
            frames = [f for f in _noisy_frames(h, rng_seed=seed) if 0.3 < f.joints.stamp_ns * 1e-9 < 0.95]
            errors += [f.qdd[0] - 2 * (f.joints.stamp_ns * 1e-9 - h * 0.010) for f in frames]
        sd[h] = np.std(errors)
    theory = lambda h: 0.01 / (0.010 * np.sqrt(h * (h + 1) * (2 * h + 1) / 3))  # noqa: E731
    for h in sd:
        assert sd[h] == pytest.approx(theory(h), rel=0.2), (h, sd[h], theory(h))
    assert sd[5] / sd[12] == pytest.approx(theory(5) / theory(12), rel=0.25)
