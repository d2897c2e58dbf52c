"""The recorder: writes chosen topics to an MCAP exactly as they arrived, and the run summary.

Subscriptions are raw (CDR bytes, never decoded) and taken every POLL_S from their queues
(graph.PolledIntake: no executor wake-up per message; `max_batch=1` keeps plain rclpy
dispatch, bench io's baseline). Bytes go to a writer thread through a queue, so the executor
thread (acks, other callbacks) never waits on compression or disk; BagWriter closes a chunk
at least every 0.5 s, so a SIGKILL loses at most about that much.

log_time of a written message: its header stamp (CONTRACT.md: log_time = header.stamp), read
straight from the CDR bytes (`StampReader`); a message without a stamp (`/recording/info`) or
with an unset one (stamp 0: a node's diagnostics before its first frame) gets the latest
`/clock` (the player publishes `/clock` before its first message) and waits for one if none
came yet, so every log time of the output lies in the recording's span (a /diagnostics
message at log_time 0 gave readers a 1.7e9 s duration).

Acknowledgements on /exo/flow count messages taken off the subscriptions; the writer queue is
bounded, so a slow disk stalls the acks and with them the player. The recorder finishes when every producer sent END and every message they said
they sent is written (or `drain_timeout_s` after the last END: the rest is counted as lost),
Drained: every producer sent END and every message they said they sent is written; or
`drain_timeout_s` passed after the last END with nothing arriving (a busy machine delivers
late, it does not stop delivering: the time-out counts from the latest message); the rest is
counted as lost. Then it writes `<out>.summary.json` (see RunSummary) merging every node's drop counters from END
markers and /diagnostics.
"""

from __future__ import annotations

import json
import struct
import sys
import threading
import time
from collections import Counter, defaultdict, deque
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

from rclpy.context import Context
from rclpy.parameter import Parameter

from exo_msgs_py import topics
from exo_msgs_py.definitions import message_class
from exo_msgs_py.mcap_io import BagWriter
from exo_msgs_py.stamped_cdr import CdrError, diagnostics_from_cdr

from exo_nodes.flow import DEFAULT_WINDOW, FlowReporter, FlowStatus, drop_key, parse_drop_key
from exo_nodes.graph import PolledIntake, StampReader, SuiteNode, data_qos, drain_subscription, run_main, stream_qos

NODE_NAME = "recorder"
NS_PER_S = 1_000_000_000
LINGER_S = 0.3  # keep DONE's publisher alive long enough to be delivered
POLL_S = 0.02  # the intake's period (and the drain check's)
# Topics the recorder may write but that no single producer accounts for in END.
UNCOUNTED_TOPICS = frozenset({topics.DIAGNOSTICS, topics.CLOCK})


def summary_path(out: str | Path) -> Path:
    """`run/out.mcap` -> `run/out.summary.json`."""
    out = Path(out)
    return out.with_name(out.stem + ".summary.json") if out.suffix == ".mcap" else Path(f"{out}.summary.json")


@dataclass(frozen=True)
class RecorderSettings:
    out: str
    topics: tuple[str, ...]
    producers: tuple[str, ...]  # nodes whose END marks the end of the stream
    drain_timeout_s: float  # after the last END, how long to wait for missing messages
    settle_s: float  # after the last END, time left for uncounted topics (/diagnostics)
    max_batch: int  # 1: plain rclpy dispatch, one message per executor wake-up; else polled
    window: int  # the producers' flow window (subscription depth is at least this)

    @classmethod
    def declare(cls, node: SuiteNode) -> "RecorderSettings":
        p = node.declare_parameter
        return cls(
            out=p("out", "out.mcap").value,
            topics=tuple(p("topics", Parameter.Type.STRING_ARRAY).value or ()),
            producers=tuple(p("producers", ["player"]).value or ()),
            drain_timeout_s=float(p("drain_timeout_s", 5.0).value),
            settle_s=float(p("settle_s", 0.2).value),
            max_batch=int(p("max_batch", 512).value),
            window=int(p("window", DEFAULT_WINDOW).value),
        )


class BagSink:
    """A writer thread in front of BagWriter; counts what it wrote and what failed, per topic.

    Hand-over is a deque the thread empties every POLL_S: a Queue would wake the thread (two
    context switches and a GIL hand-off) for every message, and a wake-up costs ~25 us CPU
    here. The deque is bounded: if the disk falls behind, `put` waits (PUT_WAIT_S at a time)
    on the executor thread, acks stop, and the producers' windows close, so back-pressure
    reaches the player."""

    POLL_S = 0.02  # ~100 messages a poll at 3x real time; the summary's wall times are this coarse
    PUT_WAIT_S = 0.005
    PUT_TIMEOUT_S = 60.0  # a full queue that does not move for this long: the disk is gone
    CLOSE_TIMEOUT_S = 60.0  # writing what is queued at close

    def __init__(self, path: str, max_queued: int) -> None:
        self._writer = BagWriter(path)
        self._items: deque[tuple[str, str, bytes, int]] = deque()
        self._max_queued = max_queued
        self._stop = threading.Event()
        self.written: Counter[str] = Counter()
        self.failed: Counter[tuple[str, str]] = Counter()
        self.first_write_s: float | None = None
        self.last_write_s: float | None = None
        self.first_stamp_ns: int | None = None
        self.last_stamp_ns: int | None = None
        self._thread = threading.Thread(target=self._run, name="recorder writer", daemon=True)
        self._thread.start()

    def put(self, topic: str, type_name: str, data: bytes, log_time_ns: int) -> None:
        """Queue one message; waits while the queue is full (back-pressure), but never for a
        writer thread that died or a queue that stopped moving for PUT_TIMEOUT_S."""
        deadline = None
        while len(self._items) >= self._max_queued:
            if not self._thread.is_alive():
                raise RuntimeError(f"{self._writer.path}: the writer thread stopped; "
                                   f"{len(self._items)} messages left unwritten")
            now = time.monotonic()
            deadline = deadline or now + self.PUT_TIMEOUT_S
            if now > deadline:
                raise TimeoutError(f"{self._writer.path}: writer queue full for "
                                   f"{self.PUT_TIMEOUT_S:.0f} s (disk stalled?)")
            time.sleep(self.PUT_WAIT_S)
        self._items.append((topic, type_name, data, log_time_ns))

    def _run(self) -> None:
        while True:
            stopping = self._stop.is_set()  # read before draining: nothing put is left behind
            self._drain()
            if stopping:
                return
            self._stop.wait(self.POLL_S)

    def _drain(self) -> None:
        items, write = self._items, self._writer.write_raw
        if not items:
            return
        first = last = None
        while items:
            topic, type_name, data, log_time_ns = items.popleft()
            try:
                write(topic, type_name, data, log_time_ns)
            except Exception as exc:  # a bad message must not stop the recording
                self.failed[(topic, f"write failed: {exc.__class__.__name__}")] += 1
                continue
            self.written[topic] += 1
            if log_time_ns <= 0:  # an unset stamp (a node's closing diagnostics) spans nothing
                continue
            first = log_time_ns if first is None else min(first, log_time_ns)
            last = log_time_ns if last is None else max(last, log_time_ns)
        if first is not None:
            self._note_batch(first, last)

    def _note_batch(self, first_ns: int, last_ns: int) -> None:
        now = time.monotonic()
        self.first_write_s = self.first_write_s or now
        self.last_write_s = now
        self.first_stamp_ns = first_ns if self.first_stamp_ns is None else min(self.first_stamp_ns, first_ns)
        self.last_stamp_ns = last_ns if self.last_stamp_ns is None else max(self.last_stamp_ns, last_ns)

    def close(self) -> None:
        """Write everything queued, then the MCAP summary and footer."""
        self._stop.set()
        self._thread.join(self.CLOSE_TIMEOUT_S)
        if self._thread.is_alive():
            raise TimeoutError(f"{self._writer.path}: writer thread still writing after "
                               f"{self.CLOSE_TIMEOUT_S:.0f} s; {len(self._items)} messages queued")
        self._writer.close()


@dataclass
class TopicCounts:
    received: int = 0
    written: int = 0
    expected: int | None = None  # what its producer said it sent (END); None if uncounted


@dataclass
class RunSummary:
    """`<out>.summary.json`: what went in and out, what was dropped where and why."""

    out: str
    topics: dict[str, TopicCounts]
    messages_in: int
    messages_out: int
    lost: int  # sent by a producer, never written
    dropped: dict[str, dict[str, dict[str, int]]]  # node -> topic -> reason -> count
    notes: dict[str, dict[str, str]]  # node -> note -> value (input_truncated, repairs, ...)
    wall_time_s: float  # first to last message written
    stream_time_s: float  # first to last log_time written
    realtime_factor: float
    interrupted: bool = False

    def write(self, path: Path) -> None:
        path.write_text(json.dumps(asdict(self), indent=2, sort_keys=True) + "\n")


@dataclass
class DropLedger:
    """Every node's drop counters and notes, latest report wins (counters are cumulative)."""

    dropped: dict[str, dict[str, dict[str, int]]] = field(default_factory=lambda: defaultdict(dict))
    notes: dict[str, dict[str, str]] = field(default_factory=lambda: defaultdict(dict))

    def merge(self, node: str, values: dict[str, str]) -> None:
        for key, value in values.items():
            drop = parse_drop_key(key)
            if drop is not None:
                topic, reason = drop
                self.dropped[node].setdefault(topic, {})[reason] = int(value)
            elif not key.startswith(("sent:", "sub:")):
                self.notes[node][key] = value

    def merge_status(self, status: FlowStatus) -> None:
        self.merge(status.node, {drop_key(t, r): str(n) for (t, r), n in status.drops.items()})
        self.merge(status.node, status.notes)


class Recorder(SuiteNode):
    def __init__(self, context: Context | None = None, parameter_overrides=None,
                 name: str = NODE_NAME) -> None:
        super().__init__(name, context=context, parameter_overrides=parameter_overrides)
        self.s = RecorderSettings.declare(self)
        self._stamps = StampReader()
        self._received: Counter[str] = Counter()
        self._late: Counter[str] = Counter()
        self._pending: list[tuple[str, str, bytes]] = []  # stampless, waiting for a /clock
        self._clock_ns: int | None = None
        self._ledger = DropLedger()
        self._unreadable_diagnostics = 0
        self._closed = False
        self._last_message_s = time.monotonic()
        counted = [t for t in self.s.topics if t not in UNCOUNTED_TOPICS]
        # Matched on /clock before the stream starts, so /recording/info gets its stamp.
        self._flow = FlowReporter(self, counted, list(self.s.producers), self.s.window,
                                  also_matched=(topics.CLOCK,))
        self._sink = BagSink(self.s.out, max_queued=8 * self.s.window)
        self._intake = PolledIntake(self) if self.s.max_batch > 1 else None
        self._subscribe()
        self.create_timer(POLL_S, self._poll)
        self._flow.announce_ready()

    # --- subscriptions ----------------------------------------------------------------------
    def _subscribe(self) -> None:
        for topic in self.s.topics:
            type_name = topics.type_of(topic)
            msg_type, handler, qos = message_class(type_name), self._handler(topic, type_name), stream_qos(topic, self.s.window)
            if self._intake is not None:
                self._intake.subscribe(msg_type, topic, handler, qos)
            else:
                drain_subscription(self, msg_type, topic, handler, qos, raw=True, max_batch=1)
        clock_type = message_class(topics.CLOCK_TYPE)
        self.create_subscription(clock_type, topics.CLOCK, self._on_clock, data_qos(10), raw=True)
        if topics.DIAGNOSTICS not in self.s.topics:  # else the recorded stream's handler reads them
            diag_type = message_class(topics.DIAGNOSTIC_ARRAY)
            self.create_subscription(diag_type, topics.DIAGNOSTICS, self._on_diagnostics,
                                     topics.qos_for(topics.DIAGNOSTICS), raw=True)

    def _handler(self, topic: str, type_name: str) -> Callable[[bytes], None]:
        def on_message(data: bytes) -> None:
            if self._closed:
                self._late[topic] += 1
                return
            if diagnostics:
                self._on_diagnostics(data)
            self._received[topic] += 1
            self._last_message_s = time.monotonic()
            stamp = self._stamps.stamp_ns(type_name, data)
            if not stamp:  # None (no stamp) or 0 (unset)
                self._stampless(topic, type_name, data)
            else:
                self._sink.put(topic, type_name, data, stamp)
            if counted:
                self._flow.count(topic)
        counted = topic in self._flow.counts
        diagnostics = topic == topics.DIAGNOSTICS
        return on_message

    def _stampless(self, topic: str, type_name: str, data: bytes) -> None:
        if self._clock_ns is None:
            self._pending.append((topic, type_name, data))
        else:
            self._sink.put(topic, type_name, data, self._clock_ns)

    def _on_clock(self, data: bytes) -> None:
        self._clock_ns = self._stamps.stamp_ns(topics.CLOCK_TYPE, data)
        pending, self._pending = self._pending, []
        for item in pending:
            self._stampless(*item)

    def _on_diagnostics(self, data: bytes) -> None:
        """Every node's drop counters and notes, read from the raw bytes (stamped_cdr: ~40 us
        a message, rclpy's message and convert ~130 us); one the reader refuses is counted."""
        try:
            statuses = diagnostics_from_cdr(data)[1]
        except (CdrError, struct.error):
            self._unreadable_diagnostics += 1
            return
        for status in statuses:
            self._ledger.merge(status.name, status.values)

    def _poll(self) -> None:
        if self._intake is not None:
            self._intake.poll()
        self._check_drained()

    # --- the end ----------------------------------------------------------------------------
    def _check_drained(self) -> None:
        if self._closed or not self.s.producers or not self._flow.all_ended:
            return
        since_end = self._flow.seconds_since_last_end()
        idle = min(since_end, time.monotonic() - self._last_message_s)
        # Uncounted topics (/diagnostics) have no END count: they get `settle_s` after the
        # last END to arrive.
        if (self._flow.drained and since_end >= self.s.settle_s) or idle > self.s.drain_timeout_s:
            self._close_recording(interrupted=False)

    def _close_recording(self, interrupted: bool) -> None:
        if self._closed:
            return
        self._closed = True
        for topic, type_name, data in self._pending:  # no /clock ever came: stamp 0, noted
            self._sink.put(topic, type_name, data, 0)
        if self._pending:
            self._ledger.notes[self.get_name()]["written_with_stamp_0"] = str(len(self._pending))
        if self._unreadable_diagnostics:
            self._ledger.notes[self.get_name()]["unreadable_diagnostics"] = str(self._unreadable_diagnostics)
        self._sink.close()
        summary = self._summary(interrupted)
        summary.write(summary_path(self.s.out))
        self._flow.ack()
        self._flow.announce_done()
        self.get_logger().info(
            f"wrote {summary.messages_out} messages to {self.s.out} ({summary.lost} lost)")
        self.create_timer(LINGER_S, lambda: self.finish(1 if summary.lost else 0))

    def _summary(self, interrupted: bool) -> RunSummary:
        expected = self._flow.expected() if self._flow.all_ended else {}
        per_topic = {
            t: TopicCounts(self._received[t], self._sink.written.get(t, 0), expected.get(t))
            for t in self.s.topics
        }
        for end in self._flow.ends.values():
            self._ledger.merge_status(end)
        for (topic, reason), n in self._sink.failed.items():
            self._ledger.dropped[self.get_name()].setdefault(topic, {})[reason] = n
        for topic, n in self._late.items():
            self._ledger.dropped[self.get_name()].setdefault(topic, {})["arrived after close"] = n
        wall = (self._sink.last_write_s or 0.0) - (self._sink.first_write_s or 0.0)
        stream = ((self._sink.last_stamp_ns or 0) - (self._sink.first_stamp_ns or 0)) / NS_PER_S
        return RunSummary(
            out=self.s.out,
            topics=per_topic,
            messages_in=sum(c.received for c in per_topic.values()),
            messages_out=sum(c.written for c in per_topic.values()),
            lost=sum(max(0, c.expected - c.written) for c in per_topic.values() if c.expected is not None),
            dropped={n: dict(d) for n, d in self._ledger.dropped.items() if d},
            notes={n: dict(d) for n, d in self._ledger.notes.items() if d},
            wall_time_s=wall,
            stream_time_s=stream,
            realtime_factor=stream / wall if wall > 0 else 0.0,
            interrupted=interrupted,
        )

    def request_stop(self) -> None:
        if not self._closed:
            self._close_recording(interrupted=True)
        self.finish()

    def close(self) -> None:
        if not self._closed:  # the loop ended some other way: never leave the bag open
            self._close_recording(interrupted=True)
        if self._intake is not None:
            self._intake.destroy()


def make_node(context: Context, name: str, parameter_overrides: list[Parameter]) -> Recorder:
    """The launcher's in-process constructor (see launcher.NodeSpec)."""
    return Recorder(context, parameter_overrides, name)


def main(args: list[str] | None = None) -> int:
    return run_main(lambda context: Recorder(context), args)


if __name__ == "__main__":
    sys.exit(main())
