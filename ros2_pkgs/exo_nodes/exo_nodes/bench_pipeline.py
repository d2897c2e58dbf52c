"""`exo bench pipeline`: the demo recording through the node graph as fast as it goes.

player (--fast, never drops) -> kinematic_fitter -> interface_estimator -> recorder, each node
in its own process, as `exo demo` runs them. Reported:

- realtime_factor: recording duration / wall time of the streaming phase (the recorder's first
  to last write), i.e. how many seconds of recording the graph processes per second;
- end_to_end_factor: recording duration / wall time including process start-up;
- frames_dropped: mat frames that produced no estimate (every node's drop counters for the mat
  topics, plus any message lost between nodes), and frames_estimated / mat_frames;
- estimator_ms_per_frame: the estimator's mean solve time (its /diagnostics), for context;
- nodes_cpu_s: CPU time (user + system) of the node processes, start-up included, and
  cpu_bound_factor = recording duration / (nodes_cpu_s / cores): the realtime factor the graph
  could reach on this machine if nothing else ran and no core ever idled. Unlike the wall
  clock it does not move with other jobs' load, so it is the figure to compare changes by.
BAR: realtime_factor >= 3 with 0 frames dropped (issue 12, on a quiet machine).
"""

from __future__ import annotations

import os
import resource
import tempfile
from pathlib import Path

BAR_REALTIME = 3.0  # issue 12: >= 3x real time, 0 dropped, quiet machine


def _recording_facts(recording: Path) -> tuple[float, int]:
    """(duration in s, right-mat frames) of a recording, from its index."""
    from exo_msgs_py import topics
    from exo_msgs_py.mcap_io import BagReader

    stamps = [m.log_time_ns for m in BagReader(recording).messages([topics.MAT_RIGHT])]
    every = [m.log_time_ns for m in BagReader(recording).messages()]
    return (max(every) - min(every)) * 1e-9, len(stamps)


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_bench(recording: Path | None = None, bags: Path = Path("bags"), in_process: bool = False) -> dict:
    from exo_msgs_py import topics
    from exo_nodes.pipelines import bundled_recording, run_pipeline

    source = recording or bundled_recording(bags)
    duration, mat_frames = _recording_facts(source)
    load = os.getloadavg()[0]
    before = _children_cpu_s()
    with tempfile.TemporaryDirectory(prefix="exo-bench-pipeline-") as tmp:
        result = run_pipeline(source, Path(tmp) / "bench.mcap", fast=True, in_process=in_process)
        summary = result.summary()
    cpu = _children_cpu_s() - before
    cores = os.cpu_count() or 1
    estimated = summary["topics"].get(topics.EXO_SUPPORT, {}).get("written", 0)
    mat_drops = sum(n for node in summary["dropped"].values() for topic, reasons in node.items()
                    if topic in (topics.MAT_RIGHT, topics.MAT_LEFT) for n in reasons.values())
    stream_wall = float(summary["wall_time_s"])
    notes = summary.get("notes", {}).get("interface_estimator", {})
    report = {
        "recording": str(source),
        "recording_s": round(duration, 3),
        "mat_frames": mat_frames,
        "frames_estimated": estimated,
        "frames_dropped": mat_frames - estimated,
        "drops_reported_on_mats": mat_drops,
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
        "bar": f"realtime_factor >= {BAR_REALTIME:g} and frames_dropped == 0",
    }
    report["bar_met"] = report["realtime_factor"] >= BAR_REALTIME and report["frames_dropped"] == 0
    return report
