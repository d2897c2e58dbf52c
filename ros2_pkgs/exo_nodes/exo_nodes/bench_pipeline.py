"""`exo bench pipeline`: a demo recording through its node graph as fast as it goes.

player (--fast, never drops) -> kinematic_fitter -> interface_estimator (chair) or
lift_estimator (lift) -> recorder, each node in its own process, the graph `exo run` picks
(`pipelines.graph_for`). Reported:

- realtime_factor: recording duration / wall time of the streaming phase (the recorder's first
  to last write), i.e. how many seconds of recording the graph processes per second;
- end_to_end_factor: recording duration / wall time including process start-up;
- frames_dropped: input frames that produced no estimate (chair: mat frames without
  /exo/support; lift: marker frames without the lift estimator's /human/joint_states), with
  frames_estimated and input_frames;
- estimator_ms_per_frame: the estimator's mean solve time (its /diagnostics), for context;
- nodes_cpu_s: CPU time (user + system) of the node processes, start-up included, and
  cpu_bound_factor = recording duration / (nodes_cpu_s / cores): the realtime factor the graph
  could reach on this machine if nothing else ran and no core ever idled. Unlike the wall
  clock it does not move with other jobs' load, so it is the figure to compare changes by.
BAR: realtime_factor >= 3 (chair, issue 12) or >= 2 (lift, issue 13) with 0 frames dropped,
on a quiet machine.
"""

from __future__ import annotations

import os
import resource
import tempfile
from pathlib import Path

BAR_REALTIME = {"chair": 3.0, "lift": 2.0}  # issues 12 and 13, 0 dropped, quiet machine
BUNDLED = {"chair": "chair_comfort.mcap", "lift": "lift_stoop_exo.mcap"}


def _frame_topics(graph: str) -> tuple[str, str]:
    """(input topic whose every frame gets an estimate, the estimate's topic) of a graph."""
    from exo_msgs_py import topics

    if graph == "lift":
        return topics.MARKERS, topics.HUMAN_JOINTS
    return topics.MAT_RIGHT, topics.EXO_SUPPORT


def _recording_facts(recording: Path, frame_topic: str) -> tuple[float, int]:
    """(duration in s, frames on `frame_topic`) of a recording, from its index."""
    from exo_msgs_py.mcap_io import BagReader

    stamps = [m.log_time_ns for m in BagReader(recording).messages([frame_topic])]
    every = [m.log_time_ns for m in BagReader(recording).messages()]
    return (max(every) - min(every)) * 1e-9, len(stamps)


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_bench(recording: Path | None = None, bags: Path = Path("bags"), in_process: bool = False,
              scenario: str = "chair") -> dict:
    from exo_nodes.launcher import Launcher
    from exo_nodes.pipelines import graph_for

    source = recording or bags / BUNDLED[scenario]
    with tempfile.TemporaryDirectory(prefix="exo-bench-pipeline-") as tmp:
        out = Path(tmp) / "bench.mcap"
        choice = graph_for(source, out, fast=True)
        frame_topic, estimate_topic = _frame_topics(choice.name)
        duration, input_frames = _recording_facts(source, frame_topic)
        load = os.getloadavg()[0]
        before = _children_cpu_s()
        result = Launcher(choice.specs, out).run(in_process=in_process)
        summary = result.summary()
    cpu = _children_cpu_s() - before
    cores = os.cpu_count() or 1
    estimated = summary["topics"].get(estimate_topic, {}).get("written", 0)
    input_drops = sum(n for node in summary["dropped"].values() for topic, reasons in node.items()
                      if topic == frame_topic for n in reasons.values())
    stream_wall = float(summary["wall_time_s"])
    estimator = next((spec.name for spec in choice.specs if spec.name.endswith("_estimator")), "")
    notes = summary.get("notes", {}).get(estimator, {})
    bar = BAR_REALTIME[choice.name]
    report = {
        "recording": str(source),
        "recording_s": round(duration, 3),
        "graph": choice.describe(),
        "input_frames": input_frames,
        "frames_estimated": estimated,
        "frames_dropped": input_frames - estimated,
        "drops_reported_on_inputs": input_drops,
        "messages_lost": summary["lost"],
        "stream_wall_s": round(stream_wall, 3),
        "end_to_end_wall_s": round(result.wall_time_s, 3),
        "realtime_factor": round(duration / stream_wall, 3) if stream_wall > 0 else 0.0,
        "end_to_end_factor": round(duration / result.wall_time_s, 3),
        "estimator_solve_ms_last": round(1e3 * float(notes.get("solve_time_s", "nan")), 3),
        "estimator_solve_ms_mean": round(1e3 * float(notes.get("mean_solve_time_s", "nan")), 3),
        "nodes_cpu_s": round(cpu, 2),
        "cpu_s_by_node": {node: round(t, 2) for node, t in result.cpu_s.items()},
        "streaming_cpu_s_by_node": {node: round(t - result.cpu_at_ready_s.get(node, 0.0), 2)
                                    for node, t in result.cpu_s.items()},
        "cpu_bound_factor": round(duration / (cpu / cores), 3) if cpu > 0 and not in_process else None,
        "load_average": round(load, 2),
        "graph_interrupted": bool(summary.get("interrupted", False)),
        "exit_codes": result.exit_codes,
        "bar": f"realtime_factor >= {bar:g} and frames_dropped == 0",
    }
    report["bar_met"] = report["realtime_factor"] >= bar and report["frames_dropped"] == 0
    return report
