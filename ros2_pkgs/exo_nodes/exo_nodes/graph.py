"""How every suite node lives in a process: one context, one executor, spun in one loop.

The executor is rclpy.experimental.EventsExecutor (make_executor; measured faster and lighter
than SingleThreadedExecutor, see DEFAULT_EXECUTOR); the suite's nodes use no guard conditions,
which it does not support.

Measured on the 2-core CI machine (raw 3 kB Images, reliable, two processes): rclpy's
per-message dispatch of a SingleThreadedExecutor tops out near 4,000 msgs/s, while a
subscription callback that goes on taking what is already queued (`drain_subscription`)
reached ~33,000 msgs/s. So every high-rate subscription of the suite drains its queue in
batches; the executor stays single-threaded and fair because a batch is bounded.

Time: the player publishes /clock from the recording's stamps and the launcher gives every
other node `use_sim_time: true` (rclpy's own parameter), so `node.get_clock()` is recording
time; output stamps are still copied from the input frames (CONTRACT.md).

Raw messages stay raw: `StampReader` reads a message's header stamp from its CDR bytes, so the
player and the recorder order and time-stamp messages without decoding them.

Shutdown: rclpy's own signal handlers would tear the context down under the nodes'
feet, so SIGINT/SIGTERM here only ask the nodes to stop; the loop then lets each node close
(the recorder flushes and closes its bag) before the context goes.
"""

from __future__ import annotations

import contextlib
import ctypes
import faulthandler
import itertools
import os
import signal
import struct
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Sequence

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future

from exo_core.qp.blas import limit_blas_threads
from exo_msgs_py import topics
from exo_msgs_py.definitions import message_class

# ROS_DOMAIN_ID values that map to valid DDS ports on Linux (REP 2000 / Fast DDS port rules).
DOMAIN_RANGES: tuple[range, ...] = (range(1, 102), range(215, 233))
READY_LINE = "exo-node-ready"  # printed on stdout so a launcher can tell a node is up
NS_PER_S = 1_000_000_000
SPIN_PERIOD_S = 0.1  # how often the loop returns to Python so signal handlers can run

_domain_counter = itertools.count()
_domains_given: set[int] = set()
EXECUTORS = ("single", "events")
EXECUTOR_ENV = "EXO_EXECUTOR"  # for A/B measurements only (exo bench pipeline); see make_executor


class GraphError(RuntimeError):
    """The node graph could not be brought up or run; carries which node and why."""

    def __init__(self, node: str, problem: str) -> None:
        super().__init__(f"{node}: {problem}")
        self.node = node
        self.problem = problem


def allocate_domain_id(seed: int | None = None) -> int:
    """A ROS_DOMAIN_ID unlikely to be shared with another test graph on this machine.

    Derived from the pid and a per-process counter, folded into the valid domain ranges.
    """
    from exo_nodes.domains import domain_is_free  # domains imports this module

    valid = [d for r in DOMAIN_RANGES for d in r]
    base = os.getpid() if seed is None else seed
    start = (base * 7 + next(_domain_counter)) % len(valid)
    # A domain another graph holds (exo run's own, or a test graph's) is passed over, and so is
    # one this process handed out already: the next call's start may be the domain this one
    # moved on to.
    order = valid[start:] + valid[:start]
    if len(_domains_given) >= len(valid):
        _domains_given.clear()
    domain = next((d for d in order if d not in _domains_given and domain_is_free(d)),
                  next(d for d in order if d not in _domains_given))
    _domains_given.add(domain)
    return domain


def isolated_env(domain_id: int, base: dict[str, str] | None = None) -> dict[str, str]:
    """Environment for a graph that hears only itself: own domain, localhost discovery."""
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


def data_qos(depth: int, latched: bool = False) -> QoSProfile:
    """Reliable, deep enough for the flow window: with at most `depth` messages in flight
    per topic, neither the writer's nor the reader's history can overwrite one."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def stream_qos(topic: str, window: int) -> QoSProfile:
    """What the player publishes and the recorder subscribes with: reliable; the latched
    /recording/info transient local; every other stream at least `window` deep."""
    if topic == topics.INFO:
        return data_qos(1, latched=True)
    return data_qos(max(window, topics.STREAM_DEPTH))


def drain_subscription(
    node: Node,
    msg_type: type,
    topic: str,
    handler: Callable[[Any], None],
    qos: QoSProfile,
    raw: bool = True,
    max_batch: int = 512,
    after_batch: Callable[[], None] | None = None,
):
    """A subscription whose callback also takes every message already queued (up to
    `max_batch`), so one executor wake-up serves a burst instead of one message; then
    `after_batch()`, if given (work that the batch as a whole may have made due).

    `max_batch=1` is plain rclpy dispatch (kept for the benchmark's baseline).
    Uses `Subscription.handle.take_message`, the call rclpy's own executor makes.
    """
    holder: list = []

    def on_message(first: Any) -> None:
        handler(first)
        sub = holder[0]
        for _ in range(max_batch - 1):
            with sub.handle:
                taken = sub.handle.take_message(sub.msg_type, sub.raw)
            if taken is None:
                break
            handler(taken[0])
        if after_batch is not None:
            after_batch()

    holder.append(node.create_subscription(msg_type, topic, on_message, qos, raw=raw))
    return holder[0]


class PolledIntake:
    """Subscriptions that no executor dispatches: `poll()` takes every message queued on each
    (raw CDR bytes) and hands it to its handler, and the owner calls it from a timer.

    For a node that has no use for each message the moment it arrives (the recorder): with
    event dispatch, a message arriving alone costs an executor wake-up (a thread hand-off);
    measured here, 1,200 msg/s spread over 4 topics cost a subscriber process 0.51-0.52 s CPU
    per 6,000 messages dispatched by the EventsExecutor, 0.31-0.34 s taken by a 20 ms poll.
    The subscriptions live on a node of their own that is never added to an executor (rclpy
    registers every subscription of an added node). Their reliable queues must hold what
    arrives between two polls: under flow control at most the producers' window.

    A poll goes on taking while the last pass found at least `busy_batch` messages (a
    stream faster than the period), for at most `max_pass_s`, so a busy stream is not held
    back to one queue-full per period."""

    def __init__(self, node: Node, busy_batch: int = 64, max_pass_s: float = 0.01) -> None:
        self._node = Node(f"{node.get_name()}_intake", context=node.context,
                          start_parameter_services=False, enable_rosout=False)
        self._subs: list[tuple[Any, Callable[[bytes], None]]] = []
        self._busy_batch = busy_batch
        self._max_pass_s = max_pass_s

    def subscribe(self, msg_type: type, topic: str, handler: Callable[[bytes], None], qos: QoSProfile):
        sub = self._node.create_subscription(msg_type, topic, lambda _msg: None, qos, raw=True)
        self._subs.append((sub, handler))
        return sub

    def poll(self) -> int:
        """Take what is queued on every subscription; returns how many messages."""
        total = 0
        deadline = None
        while True:
            taken = 0
            for sub, handler in self._subs:
                handle, msg_type = sub.handle, sub.msg_type
                while True:
                    with handle:
                        message = handle.take_message(msg_type, True)
                    if message is None:
                        break
                    handler(message[0])
                    taken += 1
            total += taken
            if taken < self._busy_batch:
                return total
            now = time.monotonic()
            deadline = deadline or now + self._max_pass_s
            if now > deadline:
                return total

    def destroy(self) -> None:
        self._node.destroy_node()


class StampReader:
    """The header stamp of a CDR message without decoding it.

    A message whose first field is a std_msgs/Header (or a builtin_interfaces/Time, as
    rosgraph_msgs/Clock) has its stamp right after the 4-byte encapsulation header; a message
    whose first field is a sequence of such messages (visualization_msgs/MarkerArray) has it
    after the sequence length, in its first element (the same rule as
    exo_msgs_py.convert.header_stamp_ns). Other types have no stamp: None.
    """

    def __init__(self) -> None:
        self._offsets: dict[str, int | None] = {}

    def offset(self, type_name: str) -> int | None:
        if type_name not in self._offsets:
            self._offsets[type_name] = self._find_offset(type_name)
        return self._offsets[type_name]

    @staticmethod
    def _stamped_first(field_type: str) -> bool:
        return field_type in ("std_msgs/Header", "builtin_interfaces/Time")

    def _find_offset(self, type_name: str) -> int | None:
        fields = list(message_class(type_name).get_fields_and_field_types().values())
        if not fields:
            return None
        if self._stamped_first(fields[0]):
            return 4
        if fields[0].startswith("sequence<") and "," not in fields[0]:
            element = fields[0][len("sequence<"):-1]
            package, name = element.split("/")
            inner = list(message_class(f"{package}/msg/{name}").get_fields_and_field_types().values())
            if inner and self._stamped_first(inner[0]):
                return 8  # after the uint32 element count
        return None

    def stamp_ns(self, type_name: str, data: bytes) -> int | None:
        offset = self._offsets.get(type_name, -1)
        if offset == -1:
            offset = self.offset(type_name)
        if offset is None or len(data) < offset + 8:
            return None
        # CDR encapsulation: byte 1 is 0x01 for little endian (CDR_LE), 0x00 for big endian.
        little = data[1] & 1
        if offset == 8 and (_COUNT_LE if little else _COUNT_BE).unpack_from(data, 4)[0] == 0:
            return None  # an empty sequence has no first element
        sec, nanosec = (_STAMP_LE if little else _STAMP_BE).unpack_from(data, offset)
        return sec * NS_PER_S + nanosec


_STAMP_LE, _STAMP_BE = struct.Struct("<iI"), struct.Struct(">iI")
_COUNT_LE, _COUNT_BE = struct.Struct("<I"), struct.Struct(">I")


class SuiteNode(Node):
    """A node that knows when its work is over (`finished`) and how to close cleanly."""

    def __init__(
        self,
        name: str,
        *,
        context: Context | None = None,
        parameter_overrides: Sequence[Parameter] | None = None,
    ) -> None:
        super().__init__(name, context=context, parameter_overrides=list(parameter_overrides or []))
        self._finished = False
        self.exit_code = 0
        self._on_finish: Callable[[], None] | None = None  # set by spin_until_finished
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)

    def create_timer(self, timer_period_sec, callback, callback_group=None, clock=None, **kwargs):
        """Timers run on the steady clock unless told otherwise: with use_sim_time, sim time
        stops when the stream ends, and a node must still drain, report and finish."""
        return super().create_timer(timer_period_sec, callback, callback_group,
                                    clock if clock is not None else self._steady, **kwargs)

    # Without rclpy's default event handlers (incompatible QoS / type warnings): each one is a
    # waitable the executor adds to its wait set on every wake-up, two per publisher and per
    # subscription, which was most of a busy node's executor overhead. A QoS or type mismatch
    # still shows: the player waits for every consumer to be matched and names what is not.
    def create_publisher(self, msg_type, topic, qos_profile, *, event_callbacks=None, **kwargs):
        quiet = event_callbacks or PublisherEventCallbacks(use_default_callbacks=False)
        return super().create_publisher(msg_type, topic, qos_profile, event_callbacks=quiet, **kwargs)

    def create_subscription(self, msg_type, topic, callback, qos_profile, *, event_callbacks=None, **kwargs):
        quiet = event_callbacks or SubscriptionEventCallbacks(use_default_callbacks=False)
        return super().create_subscription(msg_type, topic, callback, qos_profile, event_callbacks=quiet, **kwargs)

    @property
    def finished(self) -> bool:
        return self._finished

    def finish(self, exit_code: int = 0) -> None:
        """Mark this node's work done; the process loop exits once every node is done."""
        self._finished = True
        self.exit_code = max(self.exit_code, exit_code)
        if self._on_finish is not None:
            self._on_finish()

    def close(self) -> None:
        """Release what the node holds (files, threads). Called once, before destruction."""

    def request_stop(self) -> None:
        """A signal asked the process to stop: by default, stop at once."""
        self.finish()


def make_executor(context: Context, kind: str | None = None) -> Executor:
    """The executor every suite process spins: `events` (rclpy.experimental.EventsExecutor)
    or `single` (SingleThreadedExecutor); default from EXO_EXECUTOR, else DEFAULT_EXECUTOR."""
    kind = kind or os.environ.get(EXECUTOR_ENV) or DEFAULT_EXECUTOR
    if kind not in EXECUTORS:
        raise GraphError("executor", f"{EXECUTOR_ENV}={kind!r}: expected one of {', '.join(EXECUTORS)}")
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)  # keyword only; supports no guard conditions
    return SingleThreadedExecutor(context=context)


# Measured by `exo bench pipeline`, 5 alternating runs each on the shared 2-core machine (load
# 7.4-9.5): events 1.06x real time against 1.00x, node CPU 15.7 s against 18.1 s (recorder
# 1.7 s against 3.0 s), 0 lost and 0 dropped in all 10; EXO_EXECUTOR=single keeps the baseline.
DEFAULT_EXECUTOR = "events"


def spin_until_finished(
    nodes: Iterable[SuiteNode],
    context: Context,
    stop_requested: Callable[[], bool] = lambda: False,
    on_done: Callable[[], None] | None = None,
) -> None:
    """Spin one executor (make_executor) over `nodes` until all are finished or a stop is asked.

    On a stop request every node gets `request_stop()` and the loop keeps spinning until they
    report finished (a recorder drains), so no node is cut off mid-write by the loop itself.

    The executor spins until a future that the last node's `finish()` completes, returning to
    Python every SPIN_PERIOD_S for signals: `spin_once` returned after every event, and the
    loop's Python around it cost ~10-15 us an event (a node takes ~30,000 events a run).
    `on_done` is called once the spinning ended and every node closed its outputs, before the
    rclpy entities are torn down (run_main bounds the teardown from there).
    """
    nodes = list(nodes)
    executor = make_executor(context)
    all_finished = Future()

    def on_finish() -> None:
        if not all_finished.done() and all(n.finished for n in nodes):
            all_finished.set_result(True)

    for node in nodes:
        node._on_finish = on_finish
        executor.add_node(node)
    stopping = False
    try:
        while context.ok() and not all(n.finished for n in nodes):
            if stop_requested() and not stopping:
                stopping = True
                for node in nodes:
                    node.request_stop()
            executor.spin_until_future_complete(all_finished, timeout_sec=SPIN_PERIOD_S)
    finally:
        for node in nodes:
            node.close()  # outputs closed (the recorder's bag and summary) before on_done
        if on_done is not None:
            on_done()
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()


def new_context(args: list[str] | None = None, domain_id: int | None = None) -> Context:
    """An initialised context of its own, without rclpy's signal handlers (see module doc).
    `domain_id` None: ROS_DOMAIN_ID from the environment."""
    context = Context()
    rclpy.init(args=args, context=context, domain_id=domain_id,
               signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    return context


@dataclass
class StopFlag:
    """Set by SIGINT/SIGTERM; polled by the spin loop."""

    raised: int | None = None

    def install(self) -> None:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._on_signal)

    def _on_signal(self, signum: int, _frame: object) -> None:
        self.raised = signum

    def __call__(self) -> bool:
        return self.raised is not None


LAUNCHER_PID_ENV = "EXO_LAUNCHER_PID"  # set by the launcher in every node's environment
PR_SET_PDEATHSIG = 1  # linux/prctl.h


def die_with_launcher() -> None:
    """In a node process the launcher started: SIGTERM when the launcher dies (Linux
    PR_SET_PDEATHSIG; elsewhere nothing). The node sets it itself, after exec: a `preexec_fn`
    in the launcher runs Python in the forked child of a process with threads (numpy's
    OpenBLAS worker, rclpy's), which the Python docs warn can deadlock before exec, and then
    Popen() waits for the exec forever (a silent hang of `exo run`). A launcher that died
    before this call is seen by the parent pid: the node stops at once."""
    launcher = os.environ.get(LAUNCHER_PID_ENV, "")
    if not launcher.isdigit():
        return
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    if os.getppid() != int(launcher):
        raise SystemExit(128 + int(signal.SIGTERM))


TEARDOWN_TIMEOUT_S = 10.0  # a finished node's process exits within this, torn down or not


def bound_teardown(exit_code: Callable[[], int], timeout_s: float = TEARDOWN_TIMEOUT_S) -> None:
    """From the moment a node's work is over (its outputs closed, node.close() done): if the
    process has not exited `timeout_s` later (a teardown of rclpy/DDS entities or the
    interpreter's finalization that hangs), it writes every thread's stack to stderr (its log,
    which the launcher echoes) and exits with the node's own code, so one stuck teardown never
    holds the run. If the GIL itself is stuck, faulthandler's C watchdog does the same at three times
    the time (exit code 1, since it cannot know the node's)."""
    def give_up() -> None:
        print(f"teardown not over after {timeout_s:.0f} s: exiting; the stacks follow", file=sys.stderr, flush=True)
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
        sys.stdout.flush()
        os._exit(exit_code())

    timer = threading.Timer(timeout_s, give_up)
    timer.daemon = True
    timer.start()
    faulthandler.dump_traceback_later(3 * timeout_s, exit=True, file=sys.stderr)


def run_main(factory: Callable[[Context], SuiteNode], args: list[str] | None = None,
             teardown_timeout_s: float = TEARDOWN_TIMEOUT_S) -> int:
    """Body of every node's `main()`: its own process, one node, one executor.

    ROS arguments (`--ros-args --params-file f.yaml -r __node:=name`) come from `args`
    (default sys.argv). Prints READY_LINE once the node is constructed, so a launcher
    reading stdout can tell every node is up. Returns the process exit code.
    """
    die_with_launcher()
    # One BLAS thread per node process: the nodes' products are small, and on two shared cores
    # an OpenBLAS helper thread spinning for work starves the other nodes (measured: the
    # estimator ran 2.4x slower in the graph than alone, its publishes 5x slower).
    limit_blas_threads(1)
    context = new_context(sys.argv if args is None else args)
    stop = StopFlag()
    stop.install()
    try:
        node = factory(context)
    except Exception as exc:  # construction errors are one clear line, not a traceback
        print(f"error: {exc}", file=sys.stderr)
        context.try_shutdown()
        return 2
    print(f"{READY_LINE} {node.get_name()}", flush=True)

    def exit_code() -> int:
        return node.exit_code if stop.raised is None else 128 + stop.raised

    try:
        spin_until_finished([node], context, stop, on_done=lambda: bound_teardown(exit_code, teardown_timeout_s))
    finally:
        context.try_shutdown()
    return exit_code()
