"""`exo bag info` and `exo bag repair`: inspect a recording, rewrite one that was cut short."""

from __future__ import annotations

from pathlib import Path

import typer

from exo_msgs_py.mcap_io import BagReader, BagSummary, InvalidRecording, repair
from exo_nodes.cli.app import bag_app


def _fail(err: InvalidRecording) -> typer.Exit:
    typer.echo(f"error: {err}", err=True)
    return typer.Exit(code=2)


def _format_summary(path: Path, summary: BagSummary, info: dict | None) -> str:
    lines = [
        f"file:      {path}",
        f"messages:  {summary.message_count}",
        f"duration:  {summary.duration_s:.3f} s",
        f"truncated: {'yes (read up to the last complete chunk)' if summary.truncated else 'no'}",
    ]
    if info is not None:
        lines.append(f"recording: {info.get('format')} scenario={info.get('scenario')} condition={info.get('condition')}")
    width = max((len(t) for t in summary.topics), default=5)
    lines.append(f"{'topic':<{width}}  {'count':>8}  type")
    for topic in sorted(summary.topics):
        entry = summary.topics[topic]
        lines.append(f"{topic:<{width}}  {entry.count:>8}  {entry.type_name}")
    return "\n".join(lines)


@bag_app.command("info")
def info_command(
    bag: Path = typer.Argument(..., exists=True, dir_okay=False, help="MCAP recording or output bag."),
) -> None:
    """Topics, message counts, types, duration, and whether the file was cut short."""
    try:
        reader = BagReader(bag, require_info=False)
        summary = reader.summary()
    except InvalidRecording as err:
        raise _fail(err) from err
    typer.echo(_format_summary(bag, summary, reader.info))


@bag_app.command("repair")
def repair_command(
    src: Path = typer.Argument(..., exists=True, dir_okay=False, help="MCAP file to repair (e.g. from a killed recorder)."),
    dst: Path = typer.Argument(..., dir_okay=False, help="Where to write the complete, indexed copy."),
) -> None:
    """Rewrite SRC as a complete, indexed MCAP at DST, keeping every message that was read."""
    try:
        report = repair(src, dst)
    except InvalidRecording as err:
        raise _fail(err) from err
    last = "none" if report.last_stamp_ns is None else f"{report.last_stamp_ns / 1e9:.6f} s"
    state = "truncated" if report.input_truncated else "complete"
    typer.echo(f"{dst}: {report.messages_recovered} messages recovered from a {state} {src}; last stamp {last}")
