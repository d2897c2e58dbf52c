"""Commands of the estimation area; they register on exo_nodes.cli.app.

`exo bench qp`: the recruitment solver benchmark (exo_core.bench_qp).
"""

from __future__ import annotations

import json

import typer

from exo_nodes.cli.app import bench_app


@bench_app.command("qp")
def bench_qp_command(
    frames: int = typer.Option(200, "--frames", min=2, help="Consecutive 60 Hz frames to solve."),
    reference_frames: int = typer.Option(5, "--reference-frames", min=1,
                                         help="Frames also solved by Clarabel and OSQP."),
    proxsuite_frames: int = typer.Option(1, "--proxsuite-frames", min=0,
                                         help="Frames also solved by ProxSuite, naive and scaled (~1 min per "
                                              "frame); 0 skips ProxSuite."),
    as_json: bool = typer.Option(False, "--json", help="One line of JSON instead of indented JSON."),
) -> None:
    """Recruitment QP on full 40x20 pads: fast path median / p99 and error vs Clarabel, with
    Clarabel, OSQP and ProxSuite timed in the same run. Prints one JSON object."""
    from exo_core.bench_qp import bench_frames, bench_qp  # heavy imports only for this command

    report = bench_qp(bench_frames(frames), reference_frames=reference_frames, proxsuite_frames=proxsuite_frames)
    typer.echo(json.dumps(report.to_dict(), indent=None if as_json else 2))
