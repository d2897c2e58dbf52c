"""The graphs the suite runs, and where it finds the bundled recordings.

`chair_pipeline` is the main job on a chairless-chair recording (player -> kinematic_fitter ->
interface_estimator -> recorder); `lift_pipeline` the one on a spinal-lift recording
(player -> kinematic_fitter -> lift_estimator -> recorder); `graph_for` picks one from the recording's
`/recording/info` scenario (what `exo run` and the launch file do); `run_pipeline` runs the
chair graph (`exo demo`, `exo bench pipeline`); `find_recordings` /
`bundled_recording` locate the demo recordings by their `/recording/info`. The CLI commands
(`exo demo`, `exo sweep`, `exo bench pipeline`) import from here, never from each other.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from exo_msgs_py import topics as contract
from exo_msgs_py.mcap_io import BagReader, InvalidRecording

from exo_nodes.launcher import Launcher, NodeSpec, default_graph


GRAPHS = ("auto", "chair", "lift", "none")  # exo run --graph, the launch file's graph:=
SCENARIO_GRAPHS = {"chairless_chair": "chair", "spinal_lift": "lift"}


def fitter_spec(out: str | Path, joint_states_topic: str, live_first: bool = False) -> NodeSpec:
    from exo_core.kinematics.fitted_state import EXO_POSE_TOPIC

    return NodeSpec("exo_nodes.kinematic_fitter", "kinematic_fitter",
                    {"joint_states_topic": joint_states_topic, "model_dir": str(Path(out).parent),
                     "live_first": live_first},
                    subscribes=(contract.MARKERS,),
                    publishes=(joint_states_topic, contract.MARKERS_FITTED, EXO_POSE_TOPIC))


def _estimator_graph(recording: str | Path, out: str | Path, estimator: NodeSpec | None, *,
                     topics: Sequence[str], rate: float, fast: bool, check: str,
                     wait_for: Sequence[str], extra: Sequence[NodeSpec] = ()) -> list[NodeSpec]:
    """player -> kinematic_fitter [-> estimator] [+ extra nodes] -> recorder. If the estimator
    publishes /human/joint_states (with the moments), the fitter's 100 Hz kinematics move to
    /human/joint_states_fitted. Recorded by default: every output but the internal pose
    topic, and /diagnostics."""
    from exo_core.kinematics.fitted_state import EXO_POSE_TOPIC

    own = estimator is not None and contract.HUMAN_JOINTS in estimator.publishes
    # The fitter gives its live frames before the static trial's only to an estimator that
    # pairs them so (the interface estimator's live_first; the lift estimator takes stamp order).
    live_first = estimator is not None and bool(estimator.parameters.get("live_first", False))
    fitter = fitter_spec(out, contract.HUMAN_JOINTS_FITTED if own else contract.HUMAN_JOINTS, live_first)
    processing = ([fitter] if estimator is None else [fitter, estimator]) + list(extra)
    recorded = list(topics) or list(dict.fromkeys(
        [t for spec in processing for t in spec.publishes if t != EXO_POSE_TOPIC] + [contract.DIAGNOSTICS]))
    return default_graph(recording, out, recorded, rate=rate, fast=fast, check=check, wait_for=wait_for,
                         processing=processing)


def chair_pipeline(recording: str | Path, out: str | Path, rate: float = 1.0, fast: bool = True,
                   check: str = "full", estimator_parameters: dict[str, Any] | None = None,
                   topics: Sequence[str] = (), wait_for: Sequence[str] = (), diagnose: bool = False,
                   diagnosis_parameters: dict[str, Any] | None = None) -> list[NodeSpec]:
    """player -> kinematic_fitter -> interface_estimator -> recorder (`exo demo`, the launch
    file's pipeline:=chair); with `diagnose`, the diagnosis node beside them (it reads the
    recording's channels from the player and publishes /exo/diagnosis and /diagnostics). The
    estimator takes the fitter's fitted states (/exo/pose_fitted) and is the one publisher of /human/joint_states (angles, velocities and moments); the
    fitter's own 100 Hz kinematics go to /human/joint_states_fitted. Recorded: the contract's
    outputs, the fitter's 100 Hz kinematics and /diagnostics, not the internal pose topic."""
    from exo_nodes import interface_estimator as ie

    parameters = dict(estimator_parameters or {})
    # A real-time replay is a live user's case: the static trial's backlog goes after the
    # live frames (interface_estimator._work); a --fast run keeps every topic in stamp order.
    parameters.setdefault("live_first", not fast)
    estimator = NodeSpec("exo_nodes.interface_estimator", "interface_estimator", parameters,
                         subscribes=ie.inputs_for(parameters.get("mode")), publishes=(*ie.OUTPUTS, *ie.TWINS))
    extra = []
    if diagnose:
        from exo_nodes import diagnosis_node as dn

        extra.append(NodeSpec("exo_nodes.diagnosis_node", dn.NODE_NAME, dict(diagnosis_parameters or {}),
                              subscribes=dn.INPUTS, publishes=(dn.VERDICT_TOPIC,)))
    return _estimator_graph(recording, out, estimator, topics=topics, rate=rate, fast=fast, check=check,
                            wait_for=wait_for, extra=extra)


def lift_pipeline(recording: str | Path, out: str | Path, rate: float = 1.0, fast: bool = True,
                  check: str = "full", estimator_parameters: dict[str, Any] | None = None,
                  topics: Sequence[str] = (), wait_for: Sequence[str] = ()) -> list[NodeSpec]:
    """player -> kinematic_fitter -> lift_estimator -> recorder (`exo run` on a spinal lift)."""
    from exo_nodes import lift_estimator as le

    estimator = NodeSpec("exo_nodes.lift_estimator", "lift_estimator", dict(estimator_parameters or {}),
                         subscribes=tuple(le.INPUTS), publishes=tuple(le.OUTPUTS))
    return _estimator_graph(recording, out, estimator, topics=topics, rate=rate, fast=fast, check=check,
                            wait_for=wait_for)


@dataclass(frozen=True)
class GraphChoice:
    """The graph a recording gets: its name (chair, lift, none), its nodes, and one line to
    tell the user when the choice is not the full job (None otherwise)."""

    name: str
    specs: list[NodeSpec]
    note: str | None = None

    def describe(self) -> str:
        return " -> ".join(spec.name for spec in self.specs)


def graph_for(recording: str | Path, out: str | Path, graph: str = "auto", *, rate: float = 1.0,
              fast: bool = False, check: str = "full", topics: Sequence[str] = (),
              wait_for: Sequence[str] = (), diagnose: bool = False) -> GraphChoice:
    """The graph for `recording`: `auto` reads `/recording/info` `scenario` (chairless_chair:
    chair, spinal_lift: lift, anything else: none with a note); `chair`, `lift`, `none` force.
    `diagnose`: the chair graph gets the live diagnosis node (`exo run --diagnose`).
    Raises InvalidRecording for a bad file, ValueError for an unknown `graph`."""
    if graph not in GRAPHS:
        raise ValueError(f"graph must be one of {', '.join(GRAPHS)}, got {graph!r}")
    note = None
    if graph == "auto":
        scenario = (BagReader(recording).info or {}).get("scenario")
        graph = SCENARIO_GRAPHS.get(scenario, "none")
        if graph == "none":
            note = f"scenario {scenario!r} has no estimation graph: player -> recorder only"
    options = dict(rate=rate, fast=fast, check=check, topics=topics, wait_for=wait_for)
    if graph == "chair":
        return GraphChoice("chair", chair_pipeline(recording, out, diagnose=diagnose, **options), note)
    if graph == "lift":
        return GraphChoice("lift", lift_pipeline(recording, out, **options), note)
    return GraphChoice("none", default_graph(recording, out, topics, rate=rate, fast=fast, check=check,
                                             wait_for=wait_for), note)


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
