"""The lift estimator node's own work, without a graph: when it works (right after an input
batch; the 1 ms busy timer only while frames wait), the 1 kHz handle force read off its bytes
(the same values as decoding; a bad wrench still dropped with its reason), and which frames get
a per-frame /diagnostics (the first, each change of the Table 4 limits exceeded, else 1 Hz of
stamps). The estimates themselves are stubbed."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from rclpy.parameter import Parameter

pytestmark = [pytest.mark.ros]


@dataclass
class _Frame:
    stamp_ns: int


@dataclass
class _Estimate:
    stamp_ns: int
    limits_exceeded: tuple = ()


@pytest.fixture
def node(monkeypatch: pytest.MonkeyPatch):
    from exo_nodes.graph import new_context
    from exo_nodes.lift_estimator import LiftEstimatorNode
    from test_graph_helpers import use_graph_env

    use_graph_env(monkeypatch)
    context = new_context([])
    n = LiftEstimatorNode(context, [Parameter("exo_worn", value="false")])
    yield n
    n.destroy_node()
    context.try_shutdown()


def test_work_runs_after_a_batch_and_the_timer_only_while_frames_wait(node, monkeypatch: pytest.MonkeyPatch):
    from exo_nodes.lift_estimator import FRAMES_PER_TICK

    done: list[int] = []
    ready: list[list[_Frame]] = []
    node._estimator = object()  # /recording/info came, a frame was fitted
    monkeypatch.setattr(node, "_estimate", lambda frame: done.append(frame.stamp_ns))
    monkeypatch.setattr(node._stream, "pop_ready", lambda: ready.pop(0) if ready else [])
    assert node._busy.is_canceled()  # idle: no 1 kHz timer
    ready.append([_Frame(s) for s in range(FRAMES_PER_TICK + 2)])
    node._kick()  # a batch released more frames than one call estimates
    assert done == list(range(FRAMES_PER_TICK)) and not node._busy.is_canceled()
    node._kick()  # the timer serves the rest, not the next batch
    assert len(done) == FRAMES_PER_TICK
    node._work_round()  # the timer's tick
    assert done == list(range(FRAMES_PER_TICK + 2)) and node._busy.is_canceled()


def test_the_handle_force_read_off_its_bytes_and_bad_ones_dropped(node):
    from exo_msgs_py import cdr_writer, topics

    pushed: list = []
    node._human = object()  # not held
    node._stream.push_handle = lambda stamp, force, moment: pushed.append((stamp, force, moment))
    force, moment = [1.5, -2.25, 30.125], [0.1, 0.2, -0.3]
    node._on_handle(cdr_writer.wrench_to_cdr(force, moment, 1_234_567_891, "world"))
    (stamp, f, m), = pushed
    assert stamp == 1_234_567_891 and np.array_equal(f, force) and np.array_equal(m, moment)
    node._on_handle(cdr_writer.wrench_to_cdr([np.nan, 0, 0], moment, 2_000_000_000, "world"))
    node._on_handle(cdr_writer.wrench_to_cdr(force, moment, 3_000_000_000, "hand"))
    node._on_handle(b"\x00\x01\x00\x00\x01")
    assert len(pushed) == 1
    assert node._drops == {(topics.BOX_HANDLE, "invalid wrench.force"): 1,
                           (topics.BOX_HANDLE, "invalid header.frame_id"): 1,
                           (topics.BOX_HANDLE, "undecodable (CdrError)"): 1}


def test_per_frame_diagnostics_first_on_a_table4_change_else_once_a_second(node):
    from exo_nodes.lift_estimator import DIAGNOSTICS_PERIOD_NS

    ms = 1_000_000
    frames = [(0, ()), (10, ()), (500, ("pelvis:normal",)), (510, ("pelvis:normal",)), (520, ()),
              (1000, ()), (1519, ()), (1520, ()), (1530, ())]
    due = [t for t, limits in frames if node._status_due(_Estimate(t * ms, limits))]
    assert DIAGNOSTICS_PERIOD_NS == 1000 * ms
    assert due == [0, 500, 520, 1520]
