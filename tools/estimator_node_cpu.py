"""The interface estimator node's CPU per mat frame, by part, in an in-process `exo run --fast`.

Wraps the node's per-frame methods with per-thread CPU counters (time.thread_time: the other
nodes of the in-process graph and the machine's load do not enter) and runs the chair graph on
a recording in this process. Prints ms of CPU per estimated frame: the whole `_estimate`
(pairing not included), the estimator's `estimate` and within it `_problem` and the solve, the
chair legs, the plate readings, the publications (outputs, twins, diagnostics), and per fitted
state the intake (`_dispatch` of a pose: unpack, state vector, pads, lowers).

    python tools/estimator_node_cpu.py [--recording bags/chair_comfort.mcap] [--out /tmp/x.mcap]
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict
from pathlib import Path

from exo_core.estimation import estimator as est_mod
from exo_nodes import interface_estimator as node_mod

CPU: dict[str, float] = defaultdict(float)
CALLS: dict[str, int] = defaultdict(int)


def _wrap(owner, name: str, label: str, when=None) -> None:
    inner = getattr(owner, name)

    def wrapped(*args, **kwargs):
        if when is not None and not when(*args, **kwargs):
            return inner(*args, **kwargs)
        start = time.thread_time()
        try:
            return inner(*args, **kwargs)
        finally:
            CPU[label] += time.thread_time() - start
            CALLS[label] += 1
    setattr(owner, name, wrapped)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recording", default="bags/chair_comfort.mcap")
    parser.add_argument("--out", default="/tmp/estimator_node_cpu.mcap")
    args = parser.parse_args()
    node = node_mod.InterfaceEstimatorNode
    _wrap(node, "_estimate", "node _estimate")
    _wrap(node, "_legs", "chair legs")
    _wrap(node, "_readings", "plate readings")
    _wrap(node, "_publish", "publish (all)")
    _wrap(node, "_publish_twins", "publish twins")
    _wrap(node, "_publish_status", "publish diagnostics")
    _wrap(node, "_dispatch", "fitted-state intake", when=lambda self, kind, msg: kind == "pose")
    _wrap(est_mod.InterfaceEstimator, "estimate", "estimate()")
    _wrap(est_mod.InterfaceEstimator, "_problem", "estimate: _problem")
    _wrap(est_mod.InterfaceEstimator, "_outputs", "estimate: _outputs")
    _wrap(est_mod, "solve", "estimate: solve")

    from exo_nodes.launcher import Launcher
    from exo_nodes.pipelines import graph_for

    choice = graph_for(Path(args.recording), Path(args.out), "auto", rate=1.0, fast=True, check="full",
                       topics=(), wait_for=(), diagnose=False)
    result = Launcher(choice.specs, Path(args.out)).run(in_process=True)
    frames = max(CALLS["node _estimate"], 1)
    print(f"ok={result.ok}; {CALLS['node _estimate']} estimates, {CALLS['fitted-state intake']} fitted states")
    for label in CPU:
        per = CALLS["fitted-state intake"] if label == "fitted-state intake" else frames
        print(f"  {label:24s} {1e3 * CPU[label] / max(per, 1):7.3f} ms CPU per {'state' if per != frames else 'frame'}")


if __name__ == "__main__":
    main()
