"""The diagnosis node: `exo diagnose` over a sliding window of a live recording (issue 11 item 6).

Thin adapter: raw CDR of /mocap/markers, /pressure_mat/<side>, /force_plate/<name>,
/exo/joint_states -> an
exo_core.diagnosis.live.LiveWindow (the calibration trial + the last `window_s` seconds) ->
`diagnose` every `period_s` of recording, in a worker thread (a diagnosis takes seconds; the
node keeps taking and acknowledging input meanwhile; a verdict still running when the next is
due is skipped, and counted) -> the current verdict on /diagnostics (status "diagnosis") and as
the JSON of `exo diagnose --json` on /exo/diagnosis (std_msgs/String). A consumer under flow
control (acknowledges what it takes); at the end of the stream one last verdict on the final
window, then done.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from collections import Counter

import numpy as np
import yaml
from rclpy.context import Context
from rclpy.parameter import Parameter
from std_msgs.msg import String

from exo_msgs_py import convert, topics
from exo_msgs_py.definitions import message_class
from exo_msgs_py.marker_cdr import CdrError, markers_from_cdr
from exo_msgs_py.stamped_cdr import image_from_cdr, wrench_stamped_from_cdr
from exo_nodes.flow import DEFAULT_WINDOW, FlowReporter, FlowWindow
from exo_nodes.graph import SuiteNode, data_qos, drain_subscription, run_main

NODE_NAME = "diagnosis"
VERDICT_TOPIC = topics.EXO_DIAGNOSIS
HEARTBEAT_S = 10.0  # while the final verdict runs (tens of seconds), an ACK this often tells the
# player the node is alive (it stops a graph whose consumers stay silent for its done_timeout_s)
PLATES = ("feet", "exo")
INPUTS: tuple[str, ...] = (topics.MARKERS, topics.MAT_RIGHT, topics.MAT_LEFT,
                           *(topics.force_plate_topic(n) for n in PLATES), topics.EXO_JOINTS)


class DiagnosisNode(SuiteNode):
    def __init__(self, context: Context | None = None, parameter_overrides=None, name: str = NODE_NAME) -> None:
        super().__init__(name, context=context, parameter_overrides=parameter_overrides)
        p = self.declare_parameter
        self._producers = list(p("producers", Parameter.Type.STRING_ARRAY).value or ())
        window = int(p("window", DEFAULT_WINDOW).value)
        self._window_s = float(p("window_s", 12.0).value)
        self._period_s = float(p("period_s", 5.0).value)
        self._live = None
        self._held: list[tuple[str, bytes]] = []
        self._drops: Counter = Counter()
        self._worker: threading.Thread | None = None
        self._result: dict | None = None
        self._pending: dict | None = None  # set by the worker, published by the timer
        self.verdicts: list[dict] = []
        self._stamp_ns = 0
        self._final = False
        self._ended = False
        self._lock = threading.Lock()
        self._heard_s = time.monotonic()
        self._diag = self.create_publisher(message_class(topics.DIAGNOSTIC_ARRAY), topics.DIAGNOSTICS,
                                           topics.qos_for(topics.DIAGNOSTICS))
        self._verdict = self.create_publisher(String, VERDICT_TOPIC, data_qos(10, latched=True))
        self._in = FlowReporter(self, list(INPUTS), self._producers, window)
        # Producer side of /exo/diagnosis (a recorder in the graph consumes it): counted, and
        # its END says how many verdicts were sent. A verdict every period_s never fills a window.
        self._out = FlowWindow(self, window, lambda: None)
        self.create_subscription(String, topics.INFO, self._on_info, data_qos(1, latched=True))
        depth = max(window, topics.STREAM_DEPTH)
        for topic in INPUTS:
            drain_subscription(self, message_class(topics.type_of(topic)), topic, self._taking(topic),
                               data_qos(depth), raw=True)
        self.create_timer(0.05, self._tick)
        self._in.announce_ready()

    # --- input ------------------------------------------------------------------------------
    def _on_info(self, msg: String) -> None:
        if self._live is not None:
            return
        from exo_core.diagnosis.live import LiveWindow
        from exo_core.subject import subject_from_info

        try:
            info = yaml.safe_load(msg.data) or {}
            subject_from_info(info)  # the info must name a usable subject
            self._live = LiveWindow(info, self._window_s, self._period_s)
        except Exception as exc:  # a bad info message: one clear line, frames stay held
            self.get_logger().error(f"/recording/info unusable: {exc}")
            self._drops[(topics.INFO, "unusable info")] += 1
            return
        held, self._held = self._held, []
        for topic, data in held:
            self._add(topic, data)

    def _taking(self, topic: str):
        def on_message(data) -> None:
            if self._live is None:
                self._held.append((topic, bytes(data)))
            else:
                self._add(topic, bytes(data))
            self._in.count(topic)
        return on_message

    def _add(self, topic: str, data: bytes) -> None:
        try:
            stamp = self._feed(topic, data)
        except (CdrError, ValueError, RuntimeError) as exc:  # RuntimeError: rclpy deserialisation
            self._drops[(topic, f"undecodable ({exc.__class__.__name__})")] += 1
            return
        if stamp is not None:
            self._stamp_ns = max(self._stamp_ns, stamp)
            if self._live.due(stamp):
                self._start(final=False)

    def _feed(self, topic: str, data: bytes) -> int | None:
        with self._lock:
            if topic == topics.MARKERS:
                frame = markers_from_cdr(data)
                if not frame.labels or frame.stamp_ns is None:
                    return None
                self._live.add_markers(frame.stamp_ns, tuple(frame.labels), frame.positions)
                return frame.stamp_ns
            if topic in (topics.MAT_RIGHT, topics.MAT_LEFT):
                image = image_from_cdr(data)
                stamp = image.header.stamp.sec * 1_000_000_000 + image.header.stamp.nanosec
                dtype = ">f4" if image.is_bigendian else "<f4"
                values = np.frombuffer(image.data, dtype).reshape(image.height, image.width)
                self._live.add_mat("right" if topic == topics.MAT_RIGHT else "left", stamp, values)
                return stamp
            if topic == topics.EXO_JOINTS:
                from rclpy.serialization import deserialize_message

                msg = deserialize_message(data, message_class(topics.type_of(topic)))
                stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
                self._live.add_encoders(stamp, tuple(msg.name), np.asarray(msg.position, float))
                return stamp
            record = wrench_stamped_from_cdr(data)
            stamp = record.header.stamp.sec * 1_000_000_000 + record.header.stamp.nanosec
            f, m = record.wrench.force, record.wrench.torque
            self._live.add_plate(topic.rsplit("/", 1)[-1], stamp, (f.x, f.y, f.z), (m.x, m.y, m.z))
            return stamp

    # --- the work ---------------------------------------------------------------------------
    def _start(self, final: bool) -> None:
        if self._worker is not None and self._worker.is_alive():
            self._drops[(VERDICT_TOPIC, "verdict skipped: the previous one still running")] += 1
            return
        with self._lock:
            streams, channels = self._live.snapshot()
        stamp = self._stamp_ns

        def work() -> None:
            from exo_core.diagnosis.diagnose import diagnose

            try:
                data = diagnose(streams, channels).to_json()
            except Exception as exc:  # a window the diagnosis cannot read: say why, keep going
                data = {"verdict": "unavailable", "effects": [], "candidates": [], "problems": [str(exc)]}
            data.update(stamp_ns=stamp, final=final)
            self._pending = data

        self._final = self._final or final
        self._worker = threading.Thread(target=work, name="diagnosis", daemon=True)
        self._worker.start()

    def _tick(self) -> None:
        pending, self._pending = self._pending, None
        if pending is not None:
            self._publish(pending)
        if self._ended:
            if self._out.settled():
                self.finish()
            return
        if not self._producers or not self._in.drained:
            return
        busy = self._worker is not None and self._worker.is_alive()
        if busy and time.monotonic() - self._heard_s > HEARTBEAT_S:
            self._heard_s = time.monotonic()
            self._in.heartbeat()  # ack() sends only when counts moved; a busy worker still shows it is alive
        if not self._final and not busy and self._live is not None:
            self._start(final=True)
        elif self.verdicts and self.verdicts[-1].get("final") and not busy:
            self._ended = True
            self._in.ack()
            self._out.send_end(dict(self._drops), {"verdicts": str(len(self.verdicts))})
            self._in.announce_done()
        if self._ended and (self._out.settled()):
            self.finish()

    def _publish(self, data: dict) -> None:
        self.verdicts.append(data)
        effect = data["effects"][0] if data["effects"] else {}
        values = {"verdict": data["verdict"], "effect": effect.get("name", ""), "value": effect.get("value", ""),
                  "unit": effect.get("unit", ""), "channel": effect.get("channel", ""),
                  "window_s": self._window_s, "final": data["final"]}
        values |= {f"drop:{t}:{r}": n for (t, r), n in self._drops.items()}
        level = 1 if data["verdict"] == "effect" else 0
        status = convert.node_status(self.get_name(), values, level=level, message=data["verdict"])
        self._diag.publish(convert.diagnostics_to_msg([status], data["stamp_ns"]))
        self._verdict.publish(String(data=json.dumps(data)))
        self._out.record_sent(VERDICT_TOPIC)
        self.get_logger().info(f"verdict at {data['stamp_ns'] / 1e9:.2f}: {data['verdict']} {values['effect']} "
                               f"{values['value']} {values['unit']}")

    def request_stop(self) -> None:
        if not self._ended:
            self._out.send_end(dict(self._drops), {"interrupted": "true"})
            self._ended = True
        self.finish()


def make_node(context: Context, name: str, parameter_overrides: list[Parameter]) -> DiagnosisNode:
    """The launcher's in-process constructor (see launcher.NodeSpec)."""
    return DiagnosisNode(context, parameter_overrides, name)


def main(args: list[str] | None = None) -> int:
    return run_main(lambda context: DiagnosisNode(context), args)


if __name__ == "__main__":
    sys.exit(main())
