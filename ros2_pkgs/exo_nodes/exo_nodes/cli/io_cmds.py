"""`exo run` (replay a recording through the node graph) and `exo bench io`."""

from __future__ import annotations

import json
from pathlib import Path
from typing import List, Optional

import typer

from exo_msgs_py.mcap_io import InvalidRecording
from exo_nodes.cli.app import app, bench_app
from exo_nodes.graph import GraphError
from exo_nodes.launcher import Launcher, RunResult
from exo_nodes.player import CHECK_MODES


def _error(message: str, code: int = 2) -> typer.Exit:
    typer.echo(f"error: {message}", err=True)
    return typer.Exit(code=code)


def _report(result: RunResult) -> str:
    summary = result.summary()
    state = " (interrupted)" if summary.get("interrupted") else ""
    dropped = sum(n for topics in summary["dropped"].values() for reasons in topics.values()
                  for n in reasons.values())
    return (f"{summary['out']}: {summary['messages_out']} messages written, {summary['lost']} lost, "
            f"{dropped} dropped by rule; {summary['wall_time_s']:.2f} s, x{summary['realtime_factor']:.2f} "
            f"real time{state}; summary {result.summary_path}")


@app.command("run")
def run_command(
    recording: Path = typer.Argument(..., help="MCAP recording to replay."),
    out: Path = typer.Option(..., "--out", help="Output MCAP; OUT.summary.json is written beside it."),
    topics: Optional[List[str]] = typer.Option(
        None, "--topics", help="Topics to record (repeatable). Default: the graph's outputs, or the "
                               "recording's channels when the graph has no compute nodes."),
    rate: float = typer.Option(1.0, "--rate", min=0.001, help="Replay speed, x real time."),
    fast: bool = typer.Option(False, "--fast", help="As fast as the graph takes it (no message lost)."),
    check: str = typer.Option("full", "--check", help=f"Input checks in the player: {', '.join(CHECK_MODES)} "
                                                      "or none (see exo_nodes.player)."),
    wait_for: Optional[List[str]] = typer.Option(
        None, "--wait-for-subscriber", help="Topic (repeatable) that must also have a subscriber "
                                            "outside the graph (a viewer) before the replay starts."),
    in_process: bool = typer.Option(False, "--in-process", help="All nodes in this process, one executor."),
    timeout: Optional[float] = typer.Option(None, "--timeout", help="Stop the graph after this many seconds."),
    graph: str = typer.Option("auto", "--graph", help="auto (from /recording/info scenario: chairless_chair -> "
                                                      "chair, spinal_lift -> lift), chair, lift, or none "
                                                      "(player -> recorder only)."),
    domain: Optional[int] = typer.Option(None, "--domain", help="ROS domain to run on, so other ROS tools see "
                                                                "the replay. Default: ROS_DOMAIN_ID if set, "
                                                                "else a free domain of the run's own."),
    diagnose: bool = typer.Option(False, "--diagnose", help="Chair graph: add the live diagnosis node "
                                                            "(its verdicts on /exo/diagnosis and /diagnostics)."),
) -> None:
    """Replay RECORDING through the graph it needs (each node in its own process) into OUT."""
    from exo_nodes.pipelines import GRAPHS, graph_for

    if not recording.is_file():
        raise _error(f"{recording}: no such recording file")
    if check not in (*CHECK_MODES, "none"):
        raise _error(f"--check {check!r}: expected one of {', '.join(CHECK_MODES)}, none")
    if graph not in GRAPHS:
        raise _error(f"--graph {graph!r}: expected one of {', '.join(GRAPHS)}")
    try:
        choice = graph_for(recording, out, graph, rate=rate, fast=fast, check=check, topics=topics or (),
                           wait_for=wait_for or (), diagnose=diagnose)
        if choice.note:
            typer.echo(f"note: {choice.note}")
        def announce(lease) -> None:  # before the nodes start: which graph, on which domain
            typer.echo(f"graph {choice.name}: {choice.describe()} on ROS domain {lease.domain}"
                       f"{'' if lease.chosen_by_user else ' (own, localhost; --domain N to choose)'}")

        launcher = Launcher(choice.specs, out, timeout_s=timeout, domain=domain, on_lease=announce,
                            echo=typer.echo)
        result = launcher.run(in_process=in_process)
    except InvalidRecording as err:
        raise _error(str(err)) from err
    except GraphError as err:
        raise _error(str(err), code=1) from err
    if not result.summary_path.exists():
        codes = ", ".join(f"{n}={c}" for n, c in result.exit_codes.items())
        raise _error(f"the graph stopped without a summary (exit codes {codes}); logs: "
                     f"{', '.join(map(str, result.logs.values()))}", code=1)
    typer.echo(_report(result))
    if not result.ok:
        raise typer.Exit(code=1)


@bench_app.command("io")
def bench_io_command(
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
    duration: float = typer.Option(60.0, "--duration", min=1.0, help="Seconds of synthetic recording."),
    repeat: int = typer.Option(3, "--repeat", min=1, help="Replays to take the median of."),
) -> None:
    """Player -> recorder throughput, separate processes, --fast, against plain rclpy dispatch."""
    from exo_nodes.bench_io import run_bench  # numpy-heavy; keep `exo --help` light

    report = run_bench(duration_s=duration, repeat=repeat)
    if as_json:
        typer.echo(json.dumps(report.as_dict()))
        return
    for key, value in report.as_dict().items():
        typer.echo(f"{key:>24}: {value}")


@bench_app.command("codecs")
def bench_codecs_command(
    recording: Path = typer.Option(Path("bags/chair_comfort.mcap"), "--recording", help="Recording whose messages are used."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Per-message decode/encode cost of the nodes: direct CDR against rclpy messages (medians, ratios)."""
    from exo_nodes.bench_codecs import run  # rclpy-heavy; keep `exo --help` light

    try:
        report = run(recording)
    except InvalidRecording as err:
        raise _error(str(err)) from None
    if as_json:
        typer.echo(json.dumps(report))
        return
    for key, value in report.items():
        typer.echo(f"{key:>16}: {value}")
