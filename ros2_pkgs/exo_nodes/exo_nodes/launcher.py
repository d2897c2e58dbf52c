"""Starts a node graph, waits until every node is up, lets it run to the end, stops it cleanly.

A graph is a list of `NodeSpec`s. A node module must provide

- `main(args)`: run the node in its own process (graph.run_main), used by default;
- `make_node(context, name, parameter_overrides)`: construct it, used by `in_process=True`
  (one process, one executor, every node: for tests and debugging).

Flow control wiring is computed here, not configured by hand: every producer gets the
parameter `consumers` (the nodes that subscribe to what it publishes) and every consumer gets
`producers` (the nodes whose END it waits for); see flow.py. Nodes added later (the
kinematic fitter, the interface estimator) only need a NodeSpec with `subscribes` and
`publishes`, and declare those two parameters.

A child process's output goes to `<out stem>.<node>.log` beside the output bag; the launcher
knows a node is up when its log shows graph.READY_LINE. With an `echo` callback (the CLI's
console) every line a node writes that is not INFO (a warning such as the player's "no
acknowledgement for 10 s ... waiting on X", an error, a traceback) is passed on as it appears,
prefixed with the node's name, so a run that waits says on the console what it waits for.

One graph, one run: `wire` gives every node the same `run_id` (flow.RunFilter), and the
launcher runs the graph on the domain `domains.lease_domain` gives (the user's, or a free
one of its own). Stopping: SIGINT, SIGTERM or SIGHUP to the launcher are passed on to every
node (they drain, the recorder closes a valid MCAP and an interrupted summary), SIGKILL after
TERMINATE_GRACE_S; a launcher that dies without a word takes its nodes with it (each node
sets prctl PR_SET_PDEATHSIG itself, graph.die_with_launcher, and then gets SIGTERM). The
children are started without a `preexec_fn` (no Python runs between fork and exec).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from importlib import import_module
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

import yaml
from rclpy.parameter import Parameter

from exo_msgs_py import topics as contract
from exo_msgs_py.mcap_io import BagReader

from exo_nodes.domains import DomainLease, lease_domain
from exo_nodes.flow import RUN_PARAMETER, new_run_id
from exo_nodes.graph import LAUNCHER_PID_ENV, READY_LINE, GraphError, StopFlag, new_context, spin_until_finished
from exo_nodes.player import playable_channels
from exo_nodes.recorder import summary_path

POLL_S = 0.05
TERMINATE_GRACE_S = 5.0
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


@dataclass(frozen=True)
class NodeSpec:
    module: str  # importable module with main() and make_node()
    name: str
    parameters: dict[str, Any] = field(default_factory=dict)
    subscribes: tuple[str, ...] = ()  # topics it consumes under flow control
    publishes: tuple[str, ...] = ()  # topics it produces (and accounts for in END)


@dataclass
class RunResult:
    exit_codes: dict[str, int]
    wall_time_s: float
    summary_path: Path
    logs: dict[str, Path]
    cpu_s: dict[str, float] = field(default_factory=dict)  # node -> process CPU time (user + system)
    cpu_at_ready_s: dict[str, float] = field(default_factory=dict)  # the same once every node was up

    @property
    def ok(self) -> bool:
        return all(code == 0 for code in self.exit_codes.values())

    def summary(self) -> dict:
        return json.loads(self.summary_path.read_text())


def recording_topics(recording: str | Path) -> list[str]:
    """The channels of a recording the player can play (see player.playable_channels);
    raises InvalidRecording (one clear line) for a bad file."""
    return list(playable_channels(BagReader(recording))[0])


def default_graph(
    recording: str | Path,
    out: str | Path,
    topics: Sequence[str] = (),
    rate: float = 1.0,
    fast: bool = False,
    check: str = "full",
    wait_for: Sequence[str] = (),
    processing: Sequence[NodeSpec] = (),
    recorder_parameters: dict[str, Any] | None = None,
) -> list[NodeSpec]:
    """player -> [processing nodes] -> recorder.

    The recorder writes `topics`; by default the outputs of the processing nodes, or, in a
    graph without any, the recording's own channels (recorded as received).
    """
    channels = recording_topics(recording)
    if not topics:
        topics = [t for spec in processing for t in spec.publishes] or channels
    player = NodeSpec("exo_nodes.player", "player",
                      {"bag": str(recording), "rate": float(rate), "fast": bool(fast), "check": check,
                       "wait_for": list(wait_for)},
                      publishes=tuple(channels))
    recorder = NodeSpec("exo_nodes.recorder", "recorder",
                        {"out": str(out), "topics": list(topics), **(recorder_parameters or {})},
                        subscribes=tuple(t for t in topics if t not in (contract.DIAGNOSTICS, contract.CLOCK)))
    return wire([player, *processing, recorder], clock_source=player.name)


def wire(specs: Sequence[NodeSpec], clock_source: str | None = None, run_id: str | None = None) -> list[NodeSpec]:
    """Set `consumers` on every producer and `producers` on every consumer, and one `run_id`
    on every node (new_run_id() unless given); with a `clock_source` (the player, which
    publishes /clock from the recording's stamps), every other node gets `use_sim_time: true`."""
    wired = []
    run_id = run_id or new_run_id()
    for spec in specs:
        params = dict(spec.parameters)
        params.setdefault(RUN_PARAMETER, run_id)
        if clock_source is not None and spec.name != clock_source:
            params.setdefault("use_sim_time", True)
        consumers = [o.name for o in specs if o is not spec and set(o.subscribes) & set(spec.publishes)]
        producers = [o.name for o in specs if o is not spec and set(o.publishes) & set(spec.subscribes)]
        if spec.publishes:
            params["consumers"] = consumers
        if spec.subscribes:
            params["producers"] = producers
        wired.append(NodeSpec(spec.module, spec.name, params, spec.subscribes, spec.publishes))
    return wired


def ros_parameters(spec: NodeSpec) -> dict[str, Any]:
    """The spec's parameters as ROS can take them: an empty list has no ROS type, so it is
    left out (the node's default is empty)."""
    return {k: v for k, v in spec.parameters.items() if v != []}


def executable_of(spec: NodeSpec) -> str:
    """The console script of a node module: `exo_nodes.player` -> `exo_player` (setup.py)."""
    return "exo_" + spec.module.rsplit(".", 1)[-1]


def _overrides(spec: NodeSpec) -> list[Parameter]:
    return [Parameter(k, value=v) for k, v in ros_parameters(spec).items()]


def _params_yaml(spec: NodeSpec) -> str:
    return yaml.safe_dump({"/**": {"ros__parameters": ros_parameters(spec)}}, sort_keys=True)


def _node_environment(env: dict[str, str] | None) -> dict[str, str]:
    """A node process's environment: the given one (or ours) with one BLAS thread per library
    unless the caller set it (graph.run_main also caps what is loaded; this reaches every copy
    of OpenBLAS before it starts its threads)."""
    out = dict(os.environ if env is None else env)
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        out.setdefault(name, "1")
    out[LAUNCHER_PID_ENV] = str(os.getpid())  # graph.die_with_launcher
    return out


class _Interrupted(Exception):
    """A stop signal reached the launcher."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


@contextlib.contextmanager
def _stop_signals_raise() -> Iterator[None]:
    """SIGINT/SIGTERM/SIGHUP raise _Interrupted in the launcher's main thread (elsewhere the
    handlers cannot be set and the default actions stay)."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def on_signal(signum: int, _frame: object) -> None:
        raise _Interrupted(signum)

    saved = {sig: signal.signal(sig, on_signal) for sig in STOP_SIGNALS}
    try:
        yield
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)


@contextlib.contextmanager
def scoped_environ(env: dict[str, str] | None) -> Iterator[None]:
    """rclpy reads the domain and discovery range from os.environ at context init."""
    saved = dict(os.environ)
    if env is not None:
        os.environ.clear()
        os.environ.update(env)
    try:
        yield
    finally:
        os.environ.clear()
        os.environ.update(saved)


class LogFollower:
    """The lines node processes append to their logs, read as they come: what is not an INFO
    line or the ready line (warnings, errors, tracebacks), as `[node] line`."""

    QUIET_PREFIXES = ("[INFO]", "[DEBUG]", READY_LINE)

    def __init__(self, logs: dict[str, Path]) -> None:
        self._logs = dict(logs)
        self._offsets = dict.fromkeys(self._logs, 0)
        self._partial = dict.fromkeys(self._logs, b"")  # a line's start, held until its newline

    def new_lines(self) -> list[str]:
        out = []
        for name, path in self._logs.items():
            try:
                with open(path, "rb") as log:
                    log.seek(self._offsets[name])
                    chunk = log.read()
            except OSError:
                continue
            self._offsets[name] += len(chunk)
            # split the bytes, decode whole lines: a character cut by a read stays whole
            *whole, self._partial[name] = (self._partial[name] + chunk).split(b"\n")
            lines = (raw.decode(errors="replace") for raw in whole)
            out += [f"[{name}] {l}" for l in lines if l.strip() and not l.startswith(self.QUIET_PREFIXES)]
        return out


class Launcher:
    """Runs a graph to completion; `run()` returns a RunResult or raises GraphError.

    `on_lease` is called with the domain lease before any node starts (the CLI says which
    graph runs where); `echo` gets the nodes' non-INFO log lines as they appear (LogFollower).
    """

    def __init__(self, specs: Sequence[NodeSpec], out: str | Path, env: dict[str, str] | None = None,
                 ready_timeout_s: float = 60.0, timeout_s: float | None = None,
                 domain: int | None = None, on_lease: Callable[[DomainLease], None] | None = None,
                 echo: Callable[[str], None] | None = None) -> None:
        self.specs = list(specs)
        self.on_lease = on_lease
        self.echo = echo
        self._follower: LogFollower | None = None
        self.out = Path(out)
        self.env = env
        self.domain = domain  # None: the env's ROS_DOMAIN_ID, else a free one (domains.py)
        self.lease: DomainLease | None = None
        self.ready_timeout_s = ready_timeout_s
        self.timeout_s = timeout_s
        self.processes: dict[str, subprocess.Popen] = {}
        self.cpu_s: dict[str, float] = {}
        self.cpu_at_ready_s: dict[str, float] = {}
        self.interrupted: int | None = None  # the stop signal the launcher got, if any
        self.ended_by: dict[str, int] = {}  # nodes whose exit (code) ended the run early

    def run(self, in_process: bool = False) -> RunResult:
        self.out.parent.mkdir(parents=True, exist_ok=True)
        start = time.monotonic()
        with lease_domain(self.domain, self.env) as lease:
            self.lease = lease
            self.env = lease.env(self.env)
            if self.on_lease is not None:
                self.on_lease(lease)
            codes = self._run_in_process() if in_process else self._run_processes()
        self._note_in_summary()
        logs = {} if in_process else {s.name: self._log_path(s) for s in self.specs}
        return RunResult(codes, time.monotonic() - start, summary_path(self.out), logs, dict(self.cpu_s),
                         dict(self.cpu_at_ready_s))

    def _note_in_summary(self) -> None:
        """The recorder's summary says who ended the run: a node whose process exited with an
        error (`ended_by`: node -> exit code, negative = killed by that signal) or the stop
        signal the launcher got (`stopped_by_signal`)."""
        path = summary_path(self.out)
        if not (self.ended_by or self.interrupted) or not path.exists():
            return
        summary = json.loads(path.read_text())
        if self.ended_by:
            summary["ended_by"] = dict(self.ended_by)
            summary["interrupted"] = True
        if self.interrupted:
            summary["stopped_by_signal"] = signal.Signals(self.interrupted).name
            summary["interrupted"] = True
        path.write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")

    # --- one process, one executor ------------------------------------------------------------
    def _run_in_process(self) -> dict[str, int]:
        with scoped_environ(self.env):
            context = new_context()
        flag = StopFlag()
        deadline = None if self.timeout_s is None else time.monotonic() + self.timeout_s

        def stop() -> bool:  # timeout_s holds here too: past it every node is asked to stop
            return flag() or (deadline is not None and time.monotonic() > deadline)

        try:
            nodes = [import_module(s.module).make_node(context, s.name, _overrides(s))
                     for s in self.specs]
            spin_until_finished(nodes, context, stop)
        finally:
            context.try_shutdown()
        return {s.name: n.exit_code for s, n in zip(self.specs, nodes)}

    # --- a process per node -------------------------------------------------------------------
    def _log_path(self, spec: NodeSpec) -> Path:
        return self.out.with_name(f"{self.out.stem}.{spec.name}.log")

    def start(self) -> None:
        """Start every node's process (the player waits for its consumers on its own)."""
        for spec in self.specs:
            params = self._log_path(spec).with_suffix(".params.yaml")
            params.write_text(_params_yaml(spec))
            command = [sys.executable, "-m", spec.module, "--ros-args",
                       "--params-file", str(params), "-r", f"__node:={spec.name}"]
            log = open(self._log_path(spec), "w")
            self.processes[spec.name] = subprocess.Popen(
                command, stdout=log, stderr=subprocess.STDOUT, env=_node_environment(self.env),
                start_new_session=True)
            log.close()
        if self.echo is not None:
            self._follower = LogFollower({s.name: self._log_path(s) for s in self.specs})

    def _echo_new_lines(self) -> None:
        if self._follower is not None:
            for line in self._follower.new_lines():
                self.echo(line)

    def wait_ready(self) -> None:
        deadline = time.monotonic() + self.ready_timeout_s
        waiting = {s.name for s in self.specs}
        while waiting:
            self._echo_new_lines()
            for name in sorted(waiting):
                if READY_LINE in self._log_path_of(name).read_text():
                    waiting.discard(name)
                elif self.processes[name].poll() is not None:
                    raise GraphError(name, f"exited with {self.processes[name].returncode} before it "
                                           f"was ready: {self._last_line(name)}")
            if waiting and time.monotonic() > deadline:
                raise GraphError(",".join(sorted(waiting)), f"not ready after {self.ready_timeout_s:.0f} s")
            time.sleep(POLL_S)

    def wait_finished(self) -> dict[str, int]:
        """Wait for every process to exit; if one fails, stop the others."""
        deadline = None if self.timeout_s is None else time.monotonic() + self.timeout_s
        # Every process is polled on every pass: `any(p.poll() is None ...)` stopped at the
        # first live one, so a later node's death went unseen until the nodes before it exited.
        while [p.poll() for p in self.processes.values()].count(None):
            self._sample_cpu()
            self._echo_new_lines()
            failed = {n: p.returncode for n, p in self.processes.items() if p.returncode not in (None, 0)}
            if failed:
                self.ended_by = failed
            if failed or (deadline is not None and time.monotonic() > deadline):
                self.stop()
                break
            time.sleep(POLL_S)
        return {n: p.returncode for n, p in self.processes.items()}

    def _sample_cpu(self) -> None:
        """Each running node's CPU time so far, from /proc (Linux; elsewhere none is kept).
        The last sample before a node exits is within one poll of its total."""
        for name, process in self.processes.items():
            try:
                fields = Path(f"/proc/{process.pid}/stat").read_text().rpartition(")")[2].split()
            except OSError:
                continue
            self.cpu_s[name] = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def stop(self) -> None:
        """SIGTERM every running node (they drain and close), SIGKILL what is left after a grace."""
        self.signal_all(signal.SIGTERM)
        deadline = time.monotonic() + TERMINATE_GRACE_S
        for process in self.processes.values():
            with contextlib.suppress(subprocess.TimeoutExpired):
                process.wait(max(0.0, deadline - time.monotonic()))
            if process.poll() is None:
                process.kill()
                process.wait()

    def signal_all(self, signum: int) -> None:
        for process in self.processes.values():
            if process.poll() is None:
                process.send_signal(signum)

    def _run_processes(self) -> dict[str, int]:
        with _stop_signals_raise():
            try:
                self.start()
                self.wait_ready()
                self._sample_cpu()
                self.cpu_at_ready_s = dict(self.cpu_s)
                return self.wait_finished()
            except (KeyboardInterrupt, _Interrupted) as stop:
                self.interrupted = getattr(stop, "signum", signal.SIGINT)
                self.signal_all(signal.SIGTERM)
                return self._wait_stopped()
            except BaseException:
                self.stop()
                raise
            finally:
                self._echo_new_lines()  # what the nodes wrote while closing

    def _wait_stopped(self) -> dict[str, int]:
        """After a stop signal: the nodes close (SIGKILL after TERMINATE_GRACE_S, as in
        stop()); further stop signals are ignored meanwhile, so the closing is not cut short."""
        import threading

        if threading.current_thread() is threading.main_thread():
            for sig in STOP_SIGNALS:
                signal.signal(sig, signal.SIG_IGN)
        self.stop()
        return {n: p.returncode for n, p in self.processes.items()}

    def _log_path_of(self, name: str) -> Path:
        return self._log_path(next(s for s in self.specs if s.name == name))

    def _last_line(self, name: str) -> str:
        lines = [l for l in self._log_path_of(name).read_text().splitlines() if l.strip()]
        return lines[-1] if lines else "(no output)"
