"""The graphs the suite runs, and where it finds the bundled recordings.

`chair_pipeline` is the main job on a chairless-chair recording (player -> kinematic_fitter ->
interface_estimator -> recorder); `run_pipeline` runs it; `find_recordings` /
`bundled_recording` locate the demo recordings by their `/recording/info`. The CLI commands
(`exo demo`, `exo sweep`, `exo bench pipeline`) import from here, never from each other.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from exo_msgs_py import topics as contract
from exo_msgs_py.mcap_io import BagReader, InvalidRecording

from exo_nodes.launcher import Launcher, NodeSpec, default_graph


def chair_pipeline(recording: str | Path, out: str | Path, rate: float = 1.0, fast: bool = True,
                   check: str = "full", estimator_parameters: dict[str, Any] | None = None) -> list[NodeSpec]:
    """player -> kinematic_fitter -> interface_estimator -> recorder (`exo demo`, the launch
    file's pipeline:=chair). The estimator takes the fitter's fitted states (/exo/pose_fitted)
    and is the one publisher of /human/joint_states (angles, velocities and moments); the
    fitter's own 100 Hz kinematics go to /human/joint_states_fitted. Recorded: the contract's
    outputs, the fitter's 100 Hz kinematics and /diagnostics, not the internal pose topic."""
    from exo_core.kinematics.fitted_state import EXO_POSE_TOPIC
    from exo_nodes import interface_estimator as ie

    fitted = contract.HUMAN_JOINTS_FITTED
    fitter = NodeSpec("exo_nodes.kinematic_fitter", "kinematic_fitter",
                      {"joint_states_topic": fitted, "model_dir": str(Path(out).parent)},
                      subscribes=(contract.MARKERS,), publishes=(fitted, contract.MARKERS_FITTED, EXO_POSE_TOPIC))
    estimator = NodeSpec("exo_nodes.interface_estimator", "interface_estimator", dict(estimator_parameters or {}),
                         subscribes=ie.INPUTS, publishes=ie.OUTPUTS)
    recorded = list(dict.fromkeys([fitted, contract.MARKERS_FITTED, *ie.OUTPUTS, contract.DIAGNOSTICS]))
    return default_graph(recording, out, recorded, rate=rate, fast=fast, check=check,
                         processing=[fitter, estimator])


def find_recordings(folder: Path) -> dict[str, Path]:
    """condition -> the chairless-chair recording of that seat height in `folder`."""
    found: dict[str, Path] = {}
    for path in sorted(folder.glob("*.mcap")):
        try:
            info = BagReader(path).info or {}
        except InvalidRecording:  # not a recording of ours: not a seat height
            continue
        if info.get("scenario") == "chairless_chair" and info.get("condition") in ("low", "comfort", "high"):
            found.setdefault(str(info["condition"]), path)
    return found


def bundled_recording(bags: Path, condition: str = "comfort") -> Path:
    found = find_recordings(bags)
    if condition not in found:
        raise FileNotFoundError(f"no {condition}-height chairless-chair recording in {bags} (run `make bags`)")
    return found[condition]


def run_pipeline(recording: Path, out_mcap: Path, fast: bool = True, in_process: bool = False,
                 estimator_parameters: dict | None = None, check: str = "full"):
    specs = chair_pipeline(recording, out_mcap, fast=fast, check=check, estimator_parameters=estimator_parameters)
    return Launcher(specs, out_mcap).run(in_process=in_process)
