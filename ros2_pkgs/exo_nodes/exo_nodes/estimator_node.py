"""What the interface_estimator and the lift_estimator nodes share: the flow-control plumbing
of a node that takes streams under flow control, estimates frames and publishes outputs.

- inputs are counted when taken (`taking`) and acknowledged upstream only while this node's
  own outputs have room in its flow window toward their consumers (`release`), so a slow
  recorder holds the player back instead of filling queues;
- joint-state inputs are taken raw, decoded and checked in one place (`_joint_state`);
- outputs go out as CDR bytes (exo_msgs_py.cdr_writer) and are counted for END (`send`);
- the work (estimating what is ready, then `release`) runs right after a batch of inputs that
  may have made a frame ready (`_kick`, a `drain_subscription(after_batch=)`) when no frame
  waits, and from a 1 ms timer only while frames wait (`_start_work`): a 1 kHz timer ticking
  throughout cost ~75 us a call (docs/notes/s7-lat.md), while a callback still does a bounded
  number of estimates, so the executor keeps serving /exo/flow;
- inputs that only complete a frame that already waits (the interface estimator's 1 kHz plates)
  may be taken by polling (`_subscribe_polled`, graph.PolledIntake) at the start of every work
  round and end check, not dispatched one executor wake-up per message (~30 us each);
- inputs that came before a usable `/recording/info` are held; still held at the end, each
  is a counted drop `no usable /recording/info`;
- end of stream (`_check_end`): once every producer's END came and every message it said it
  sent was taken and no frame is waiting, the last frames are estimated (`_flush_frames`),
  then END (sent counts, drops, `_end_notes`), the summary on /diagnostics
  (`_summary_status`), DONE upstream, one log line; the node finishes when its consumers
  are DONE. A stop request sends END marked interrupted.

A subclass declares its parameters, calls `_setup_flow`, subscribes its inputs through
`taking` (with `after_batch=self._kick` where a batch may make a frame ready), calls
`_start_work` with its work step (returns whether frames still wait), and provides
`_has_ready`, `_flush_frames`, `_all_drops`, `_end_notes`, `_summary_status`, `_held_topic`.
"""

from __future__ import annotations

from collections import Counter
from typing import Any, Callable

from exo_msgs_py import cdr_writer, topics
from exo_msgs_py.convert import NodeStatus
from exo_msgs_py.definitions import message_class
from exo_msgs_py.stamped_cdr import CdrError, joint_state_from_cdr
from exo_msgs_py.validate import InvalidMessage, Validated, validate_joint_state

from exo_nodes.flow import FlowReporter, FlowWindow
from exo_nodes.graph import PolledIntake, SuiteNode, data_qos

BUSY_PERIOD_S = 0.001  # the work timer's period while frames wait (cancelled when none does)


class EstimatorNode(SuiteNode):
    """Base of the estimator nodes: see the module doc."""

    def _setup_flow(self, inputs: list[str], producers: list[str], window: int, outputs: tuple[str, ...]) -> None:
        self._producers = tuple(producers)
        self._held: list[tuple[str, object]] = []  # (kind, message) before /recording/info
        self._drops: Counter = Counter()  # (topic, reason) -> n
        self._pending: Counter = Counter()  # taken, not yet acknowledged (back-pressure)
        self._estimated = 0
        self._last_stamp_ns = 0
        self._ended = False
        self._polled: PolledIntake | None = None
        self._in = FlowReporter(self, list(inputs), list(producers), window)
        self._out = FlowWindow(self, window, self._release)
        depth = max(window, topics.STREAM_DEPTH)
        self._pubs = {t: self.create_publisher(message_class(topics.type_of(t)), t, data_qos(depth)) for t in outputs}
        self._diag = self.create_publisher(message_class(topics.DIAGNOSTIC_ARRAY), topics.DIAGNOSTICS,
                                           topics.qos_for(topics.DIAGNOSTICS))
        self.create_timer(0.02, self._check_end)

    # --- inputs and outputs -------------------------------------------------------------------
    def _taking(self, topic: str, handler: Callable[[Any], None]) -> Callable[[Any], None]:
        """`handler` for a subscription of `topic`, counting each message taken."""
        def on_message(msg) -> None:
            handler(msg)
            self._pending[topic] += 1
        return on_message

    def _subscribe_polled(self, msg_type: type, topic: str, handler: Callable[[bytes], None], qos) -> None:
        """A raw subscription of `topic` taken at the start of each work round and end check
        (one pass over the queue: a work round must stay short), counted as `_taking` does."""
        if self._polled is None:
            self._polled = PolledIntake(self, max_pass_s=0.0)
        self._polled.subscribe(msg_type, topic, self._taking(topic, handler), qos)

    def _poll_inputs(self) -> None:
        if self._polled is not None:
            self._polled.poll()

    def close(self) -> None:
        if self._polled is not None:
            self._polled.destroy()
            self._polled = None

    def _joint_state(self, topic: str, data: bytes | object) -> tuple[object, Validated] | None:
        """A JointState input, raw CDR (decoded by exo_msgs_py.stamped_cdr) or an rclpy message,
        checked like any joint state (a name per value, finite positions, rates one per name or
        none); a bad one is a counted drop (None), never read as zero rates or NaN angles."""
        try:
            msg = joint_state_from_cdr(bytes(data)) if isinstance(data, (bytes, bytearray, memoryview)) else data
            return msg, validate_joint_state(topic, msg)
        except CdrError as exc:
            self._drops[(topic, f"undecodable ({exc.__class__.__name__})")] += 1
        except InvalidMessage as bad:
            self._drops[(topic, f"invalid {bad.field}")] += 1
        return None

    def _send(self, topic: str, data: bytes) -> None:
        """Publish CDR bytes (exo_msgs_py.cdr_writer) on an output and count it for END."""
        self._pubs[topic].publish(data)
        self._out.record_sent(topic)

    def _publish_status(self, status: NodeStatus, stamp_ns: int) -> None:
        self._diag.publish(cdr_writer.diagnostics_to_cdr([status], stamp_ns))

    # --- when the work runs ---------------------------------------------------------------------
    def _start_work(self, step: Callable[[], bool]) -> None:
        """`step()` does a bounded amount of work and returns whether frames still wait. It runs
        from `_kick` (after an input batch) while the busy timer is off, and from the busy timer
        (BUSY_PERIOD_S) only while frames wait: outputs depend on stamps, never on when it ran."""
        self._step = step
        self._busy = self.create_timer(BUSY_PERIOD_S, self._work_round)
        self._busy.cancel()

    def _kick(self) -> None:
        """After a batch of inputs: work now if no frame was waiting (else the busy timer is
        running and serves them, a bounded number a tick)."""
        if self._busy.is_canceled():
            self._work_round()

    def _work_round(self) -> None:
        self._poll_inputs()
        waiting = self._step()
        if waiting == self._busy.is_canceled():
            self._busy.reset() if waiting else self._busy.cancel()

    # --- flow ---------------------------------------------------------------------------------
    def _release(self) -> None:
        """Acknowledge what was taken only while the consumers keep up with our outputs."""
        # An estimator may consume a topic it also publishes (/human/joint_states): its own
        # READY must not make it a consumer of its own output in the window's bookkeeping.
        self._out.consumers.pop(self.get_name(), None)
        if not (self._out.open() or self._ended):
            return
        for topic, n in self._pending.items():
            self._in.count_many(topic, n)
        self._pending.clear()

    def _check_end(self) -> None:
        self._poll_inputs()
        if self._has_ready():  # the busy timer serves waiting frames; this never lets one be stranded
            self._work_round()
        self._release()
        if not self._ended and self._producers and self._in.drained and not self._has_ready():
            self._flush_frames()
            self._drop_held()
            self._ended = True
            self._release()
            self._in.ack()
            self._out.send_end(self._all_drops(), {"frames_estimated": str(self._estimated), **self._end_notes()})
            self._publish_status(self._summary_status(), self._last_stamp_ns)
            self._in.announce_done()
            self.get_logger().info(f"end of stream: {self._estimated} frames estimated, "
                                   f"{sum(self._all_drops().values())} dropped")
        if self._ended and (self._out.settled()):
            self.finish()

    def _drop_held(self) -> None:
        """Inputs still held at the end (no usable /recording/info came): counted, not lost."""
        for kind, _msg in self._held:
            self._drops[(self._held_topic(kind), "no usable /recording/info")] += 1
        self._held = []

    def request_stop(self) -> None:
        if not self._ended:
            self._out.send_end(self._all_drops(), {"interrupted": "true"})
            self._ended = True
        self.finish()

    # --- what a subclass provides ---------------------------------------------------------------
    def _has_ready(self) -> bool:
        """Whether frames are paired and waiting to be estimated."""
        raise NotImplementedError

    def _flush_frames(self) -> None:
        """End of stream: estimate what can still be estimated."""
        raise NotImplementedError

    def _all_drops(self) -> dict[tuple[str, str], int]:
        raise NotImplementedError

    def _end_notes(self) -> dict[str, str]:
        """Notes for END besides frames_estimated."""
        return {}

    def _summary_status(self) -> NodeStatus:
        raise NotImplementedError

    def _held_topic(self, kind: str) -> str:
        """The input topic of a held message of `kind`."""
        raise NotImplementedError
