"""The interface estimator's order of work after the fitter's static-trial burst.

With `live_first` (a real-time replay), frames of the static trial (paired by a Pairer of their
own: the fitter gives them after the live ones) wait while live frames are ready, and at most
one is estimated per tick, so a live frame never waits behind the burst's backlog; without it
(--fast, batch) every frame goes in stamp order, as before. The estimates themselves are
stubbed: this is about which frame the node takes next. And StaticTrialSplit: which inputs
are the static trial's, from the stamps alone."""

from __future__ import annotations

from dataclasses import dataclass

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
    monkeypatch.setattr(node, "_estimate", lambda frame: order.append(frame.stamp_ns))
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
    from exo_nodes.interface_estimator import StaticTrialSplit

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
