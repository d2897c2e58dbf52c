"""The player's pacer (real-time rates): every message goes out at or after its due time on
the replay's clock, in file order, none left out, and a stop ends the pacer thread."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from rclpy.parameter import Parameter

from exo_msgs_py.mcap_io import BagReader
from exo_nodes.bench_io import write_recording
from exo_nodes.graph import new_context, spin_until_finished
from exo_nodes.player import Player
from test_graph_helpers import use_graph_env

pytestmark = [pytest.mark.ros, pytest.mark.timeout(60)]

RATE = 1.0  # the first read of the file can be late by 0.2 s under load: most of the 1 s is paced


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("rec") / "one_second.mcap"
    write_recording(path, duration_s=1.0)
    return path


def _player(recording: Path, monkeypatch: pytest.MonkeyPatch):
    """A player with no consumers (it starts at once) whose sends are logged against its
    replay clock: (topic, log time, ns after the start when sent)."""
    use_graph_env(monkeypatch)
    context = new_context([])
    player = Player(context, [Parameter("bag", value=str(recording)), Parameter("rate", value=RATE),
                              Parameter("check", value="stamps")])
    sent: list[tuple[str, int, int]] = []
    original = player._send

    def logged(message):
        sent.append((message.topic, message.log_time_ns, time.monotonic_ns() - player._start_wall_ns))
        original(message)

    monkeypatch.setattr(player, "_send", logged)
    return context, player, sent


def test_the_pacer_sends_every_message_in_order_never_before_it_is_due(recording, monkeypatch):
    context, player, sent = _player(recording, monkeypatch)
    try:
        spin_until_finished([player], context, lambda: player._phase.name == "ENDING")
    finally:
        context.try_shutdown()
    expected = [(m.topic, m.log_time_ns) for m in BagReader(recording).messages()]
    assert [(t, log) for t, log, _ in sent] == expected
    t0 = expected[0][1]
    lateness_ms = np.array([(at - (log - t0) / RATE) * 1e-6 for _, log, at in sent])
    # Never early: sent on its schedule, not a tick before. This is also what says the replay
    # is paced: as fast as possible, the whole 1 s recording takes a few tens of ms here, and
    # its last messages would go out ~1/RATE s before they are due. (How late a message may
    # be depends on the machine's load: the first read of the file alone took 0.2 s once.)
    assert lateness_ms.min() >= 0.0
    assert sent[-1][2] * 1e-9 >= (expected[-1][1] - t0) * 1e-9 / RATE


def test_a_stop_ends_the_pacer_thread(recording, monkeypatch):
    context, player, sent = _player(recording, monkeypatch)
    started = time.monotonic()
    try:
        spin_until_finished([player], context, lambda: len(sent) > 10)
    finally:
        context.try_shutdown()
    assert player._pacer is not None and not player._pacer.is_alive()
    assert time.monotonic() - started < 10
    assert len(sent) < sum(1 for _ in BagReader(recording).messages())
