"""Commands of the estimation area; they register on exo_nodes.cli.app.

`exo bench qp`: the recruitment solver benchmark (exo_core.studies.bench_qp) on the frames of the demo
recording (decoded here, in the ROS-aware layer), or on synthetic frames with --synthetic.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Iterable, Optional

import typer

from exo_nodes.cli.app import bench_app

DEMO_RECORDING = Path("bags") / "chair_comfort.mcap"
SYNTHETIC_FRAMES = 200


def _progress(items: Iterable, description: str) -> Iterable:
    """A bar on stderr (stdout carries the JSON); none when stderr is not a terminal."""
    from tqdm import tqdm

    return tqdm(items, desc=description, file=sys.stderr, leave=False, disable=not sys.stderr.isatty())


def _say(text: str) -> None:
    if sys.stderr.isatty():
        typer.echo(text, err=True)


@bench_app.command("qp")
def bench_qp_command(
    recording: Path = typer.Option(DEMO_RECORDING, "--recording", help="Chairless-chair recording whose paired mat "
                                   "frames are solved (default: the demo)."),
    synthetic: bool = typer.Option(False, "--synthetic", help="Synthetic chair frames (~75 % of the cells loaded) instead of a recording."),
    frames: Optional[int] = typer.Option(None, "--frames", min=2, help="Only the last N frames (the seated part); "
                                         f"default: all of the recording, {SYNTHETIC_FRAMES} synthetic."),
    reference_frames: int = typer.Option(5, "--reference-frames", min=1,
                                         help="Frames also solved by Clarabel and OSQP."),
    proxsuite_frames: int = typer.Option(1, "--proxsuite-frames", min=0,
                                         help="Frames also solved by ProxSuite, naive and scaled (~1 min per "
                                              "frame); 0 skips ProxSuite."),
    as_json: bool = typer.Option(False, "--json", help="One line of JSON instead of indented JSON."),
) -> None:
    """Recruitment QP of every paired frame of the demo recording, as the live estimator builds
    and warm-starts it: fast path median / p99 (full-grid frames; whole trial and quiet part too)
    and error vs Clarabel, with Clarabel, OSQP and ProxSuite timed in the same run and their
    ratios to the fast path. Prints one JSON object."""
    from exo_core.studies.bench_qp import bench_qp, recording_frames, synthetic_frames  # heavy imports only here

    if synthetic:
        bench_frames = synthetic_frames(frames or SYNTHETIC_FRAMES)
    else:
        from exo_nodes.recordings import read_recording

        if not recording.is_file():
            raise typer.BadParameter(f"no recording at {recording} (exo simulate-demo-bags writes the demo)",
                                     param_hint="--recording")
        _say(f"decoding {recording} ...")
        streams = read_recording(recording)
        _say("fitting the markers offline ...")
        bench_frames = recording_frames(streams, _progress)
        bench_frames = bench_frames.last(frames) if frames else bench_frames
    report = bench_qp(bench_frames, reference_frames=reference_frames, proxsuite_frames=proxsuite_frames,
                      progress=_progress)
    typer.echo(json.dumps(report.to_dict(), indent=None if as_json else 2))
