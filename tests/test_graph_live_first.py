"""The interface estimator's order of work after the fitter's static-trial burst.

With `live_first` (a real-time replay), frames of the static trial (paired by a Pairer of their
own: the fitter gives them after the live ones) wait while live frames are ready, and at most
one is estimated per tick, so a live frame never waits behind the burst's backlog; without it
(--fast, batch) every frame goes in stamp order, as before. The estimates themselves are
stubbed: this is about which frame the node takes next. And StaticTrialSplit: which inputs
are the static trial's, from the stamps alone."""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pytest
from rclpy.parameter import Parameter

pytestmark = [pytest.mark.ros]


@dataclass
class _Frame:
    stamp_ns: int


def _node(monkeypatch: pytest.MonkeyPatch, live_first: bool):
    from exo_nodes.graph import new_context
    from exo_nodes.interface_estimator import InterfaceEstimatorNode
    from test_graph_helpers import use_graph_env

    use_graph_env(monkeypatch)
    context = new_context([])
    node = InterfaceEstimatorNode(context, [Parameter("live_first", value=live_first)])
    order: list[int] = []
    paired: list[list[_Frame]] = []
    node._estimator = node._static_estimator = object()  # /recording/info "came"
    monkeypatch.setattr(node, "_estimate", lambda frame, deferred=False: order.append(frame.stamp_ns))
    monkeypatch.setattr(node, "_needs_static_trial", lambda frame: False)  # no frame takes the trial's states
    node._join = SimpleNamespace(fallback=None)
    released: list[list[_Frame]] = []  # what each pairer releases at this call (static: stamps <= 100)

    def pop(static: bool):
        if not static:
            released[:] = [paired.pop(0) if paired else []]
        batch = released[0] if released else []
        if not live_first:  # one pairer: everything from it
            return [] if static else batch
        return [f for f in batch if (f.stamp_ns <= 100) == static]

    monkeypatch.setattr(node._pairer, "pop_ready", lambda: pop(False))
    monkeypatch.setattr(node._static_pairer, "pop_ready", lambda: pop(True))
    return context, node, order, paired


@pytest.mark.parametrize("live_first", [True, False])
def test_live_frames_go_before_the_static_backlog_only_when_asked(monkeypatch: pytest.MonkeyPatch, live_first: bool):
    from exo_nodes.interface_estimator import FRAMES_PER_TICK

    context, node, order, paired = _node(monkeypatch, live_first)
    try:
        burst = [_Frame(s) for s in (10, 20, 30, 40)] + [_Frame(110), _Frame(120)]
        paired += [burst, [], [], [_Frame(130)], [], [], []]
        for _ in range(7):
            node._work()
        if live_first:
            # tick 1: the two live frames; ticks 2-3: one static frame each; tick 4: the new
            # live frame first; then the rest of the backlog, one a tick.
            assert order == [110, 120, 10, 20, 130, 30, 40]
        else:
            assert FRAMES_PER_TICK == 3
            assert order == [10, 20, 30, 40, 110, 120, 130]
        assert not node._has_ready()
    finally:
        node.destroy_node()
        context.try_shutdown()


@pytest.mark.parametrize("fast", [False, True])
def test_a_real_time_replay_asks_the_estimator_for_live_first(tmp_path, fast: bool):
    from pathlib import Path

    from exo_nodes.pipelines import chair_pipeline

    recording = Path(__file__).resolve().parents[1] / "bags" / "chair_comfort.mcap"
    specs = chair_pipeline(recording, tmp_path / "out.mcap", fast=fast)
    estimator = next(s for s in specs if s.name == "interface_estimator")
    assert estimator.parameters["live_first"] is (not fast)


def test_the_static_trials_inputs_are_told_apart_by_their_stamps():
    """Fitted states before the first one received (the live chain's first frame, L) are the
    static trial's; mats go with the nearer of L and the trial's last state, which is one live
    spacing before L: the pairing one stream of states in stamp order gives."""
    from exo_core.estimation.intake import StaticTrialSplit

    ms = 1_000_000
    split = StaticTrialSplit(tolerance_ns=6 * ms)
    assert split.mat_is_static(1990 * ms) is None  # nothing fitted yet: held
    L = 2012 * ms
    assert not split.state_is_static(L)
    assert split.mat_is_static(2005 * ms) is True  # beyond the tolerance from L
    assert split.mat_is_static(2007 * ms) is None  # nearer L or the last static state? not known yet
    for k in (1, 2, 3):
        assert not split.state_is_static(L + 10 * ms * k)
    assert split.spacing_ns == 10 * ms and split.mat_boundary_ns == L - 5 * ms
    assert split.mat_is_static(2007 * ms) is True  # 5 ms after the last static state (2002), 5 from L: a tie
    assert split.mat_is_static(2007 * ms + 1) is False
    assert not split.static_complete()
    assert split.state_is_static(1992 * ms) and not split.static_complete()
    assert split.state_is_static(2002 * ms) and split.static_complete()  # the state before L came


def test_live_pads_carried_on_the_static_trials_placement_wait_for_it_and_equal_one_join():
    """The live frames' join (FittedStates with the static trial's as fallback) gets its states
    before the static trial's. A live frame that carries a pad (or lower half) on a placement
    last seen in the static trial is not placed until that trial's states are in (`settle`),
    and then every live frame's pads and lower halves are those of one join over every frame
    in stamp order; frames carrying only placements seen live are placed at once."""
    import pinocchio as pin

    from exo_core.kinematics.fitted_state import BASE_FRAME, PoseState
    from exo_core.models.human import build_human
    from exo_core.subject import subject_from_info
    from exo_core.estimation.intake import SIDES, FittedStates

    human = build_human(subject_from_info({"subject": {"id": "T", "mass": 70.0, "height": 1.7, "sex": "male"}}))
    data = human.model.createData()
    rng = np.random.default_rng(3)
    hips = [n for n in human.joint_names if "hip" in n and "flexion" in n]
    states = []
    for k in range(41):  # 20 static frames, then 21 live ones, 10 ms apart
        q = human.q_neutral()
        for n in hips:
            q[human.idx_q[n]] = 0.02 * k
        pin.framesForwardKinematics(human.model, data, q)
        poses = {BASE_FRAME: pin.XYZQUATToSE3(q[:7]).homogeneous}
        for side in SIDES:
            thigh = data.oMf[human.frame_id(f"{side[0]}_thigh")].homogeneous
            pad = thigh @ pin.exp6(rng.normal(0.0, 0.01, 6)).homogeneous  # strapped, shifting a little
            poses[f"exo_{side[0]}_seat"] = pad
            poses[f"exo_{side[0]}_lower"] = pad @ pin.exp6(rng.normal(0.0, 0.05, 6)).homogeneous
        if 8 <= k <= 24:  # right pad unseen from the static trial into the live frames
            del poses["exo_r_seat"]
        if 22 <= k <= 26:
            del poses["exo_r_lower"]
        if 15 <= k <= 21:
            del poses["exo_l_lower"]
        if k == 40:
            del poses["exo_r_seat"]
        joints = {n: float(q[human.idx_q[n]]) for n in human.joint_names}
        states.append((1_000_000_000 + 10_000_000 * k, PoseState(poses, np.zeros(6), joints, dict.fromkeys(joints, 0.0))))

    one = FittedStates(human)
    for stamp, state in states:
        one.add(stamp, state)
    static = FittedStates(human)
    live = FittedStates(human, fallback=static)
    for stamp, state in states[20:40]:
        live.add(stamp, state)
    placed = [live.placed(stamp) for stamp, _ in states[20:40]]
    # 20-24: the right pad on its static placement; 25-26: the right lower half on a placement
    # made on such a pad; from 27 on everything carried was seen live
    assert placed == [False] * 7 + [True] * 13
    for stamp, state in states[:20]:
        static.add(stamp, state)
    live.settle()
    live.add(*states[40])  # after settling: the right pad on its placement of frame 39
    for stamp, _ in states[20:]:
        assert live.placed(stamp)
        assert live.pads_near(stamp) is not None
        for side in SIDES:
            assert np.array_equal(live.pads_near(stamp)[side], one.pads_near(stamp)[side])
        assert live.lowers_near(stamp).keys() == one.lowers_near(stamp).keys()
        for side, pose in one.lowers_near(stamp).items():
            assert np.array_equal(live.lowers_near(stamp)[side], pose)
    for stamp, _ in states[:20]:
        assert all(np.array_equal(static.pads_near(stamp)[s], one.pads_near(stamp)[s]) for s in SIDES)

    # a live join that never needed its fallback keeps its own latest placements at settle
    alone = FittedStates(human, fallback=FittedStates(human))
    for stamp, state in states[27:40]:
        alone.add(stamp, state)
    assert all(alone.placed(stamp) for stamp, _ in states[27:40])
    alone.settle()
    alone.add(*states[40])
    assert all(np.array_equal(alone.pads_near(states[40][0])[s], one.pads_near(states[40][0])[s]) for s in SIDES)


@pytest.mark.slow
def test_a_live_first_graph_gives_every_output_of_a_stamp_order_graph(tmp_path, monkeypatch):
    """The chair graph (player -> fitter -> estimator -> recorder, in process) over the first
    4 s of the bundled recording, with and without live_first: the same messages on every
    output (the fitter's byte for byte; the estimator's equal but for the warm start of the
    first live frame estimated on the live path), only their order differs. The recording
    carries the cases live_first must handle: the right seat pad unseen from 1.03 s to 2.15 s
    (carried on its static placement into the first live frames), a mat frame 4.5 ms after
    the static trial's last state and 5.5 ms before the first live one."""
    from pathlib import Path

    from exo_msgs_py.mcap_io import BagReader, BagWriter
    from exo_nodes.launcher import Launcher
    from exo_nodes.pipelines import chair_pipeline
    from test_graph_helpers import use_graph_env

    use_graph_env(monkeypatch)
    source = Path(__file__).resolve().parents[1] / "bags" / "chair_comfort.mcap"
    short = tmp_path / "short.mcap"
    reader = BagReader(source)
    messages = list(reader.messages())
    first = messages[0].log_time_ns
    with BagWriter(short, background_flush=False) as writer:
        for m in messages:
            if m.log_time_ns - first <= 4_000_000_000:
                writer.write_raw(m.topic, m.type_name, m.data, m.log_time_ns)
    outputs = {}
    for live_first in (False, True):
        out = tmp_path / f"out_{live_first}.mcap"
        specs = chair_pipeline(short, out, fast=True, estimator_parameters={"live_first": live_first})
        fitter = next(s for s in specs if s.name == "kinematic_fitter")
        assert fitter.parameters["live_first"] is live_first
        result = Launcher(specs, out).run(in_process=True)
        assert result.ok, result.summary()
        outputs[live_first] = {}
        for m in BagReader(out, require_info=False).messages():
            if m.topic != "/diagnostics":
                outputs[live_first].setdefault(m.topic, {})[m.log_time_ns] = m.decode()
    stamp_order, live_first = outputs[False], outputs[True]
    assert stamp_order.keys() == live_first.keys()
    for topic, by_stamp in stamp_order.items():
        assert by_stamp.keys() == live_first[topic].keys(), topic  # every output, none lost
        if topic.startswith("/human/") and topic != "/human/joint_states":
            assert all(by_stamp[s] == live_first[topic][s] for s in by_stamp), topic  # the fitter's
    moments = [np.abs(np.array(stamp_order["/human/joint_states"][s].effort)
                      - np.array(live_first["/human/joint_states"][s].effort)).max()
               for s in stamp_order["/human/joint_states"]]
    assert len(moments) > 150 and max(moments) < 1e-6  # N m (the deferred frames' had differed by 5.5)
