"""A chairless-chair session in the lab: run the trial, sample every instrument, keep the truth.

Each instrument has its own clock (acquisition instants with jitter) and its own random
stream, derived from the seed and the instrument's name, so an effect that changes one
instrument's physics or readings leaves the random draws of every other instrument as they
were. The physics is evaluated exactly at each instrument's instants (chair.py).
"""

from __future__ import annotations


from dataclasses import dataclass

import numpy as np

from exo_core.lab import sensors
from exo_core.lab.chair import SIDES, ChairFrames, ChairSimulation, ChairTrialSpec
from exo_core.lab.equilibrium import net_joint_moments
from exo_core.lab.marker_layout import MarkerLayout, draw_artefact, human_layout, skin_markers
from exo_core.lab.recording import ImageStream, JointStream, MarkerStream, RecordingStreams, WrenchStream
from exo_core.lab.effects import Effects
from exo_core.lab.request import DemoRecording, LabRecording, ScenarioRequest
from exo_core.lab.settings import LabSettings, lab_settings
from exo_core.lab.truth import Truth
from exo_core.models.chair import PREFIX
from exo_core.subject import BUILTIN_SUBJECTS

# Random streams, one per purpose; their order fixes the seeds, so only append.
STREAMS: tuple[str, ...] = ("sway", "layout", "sta", "markers", "mat_right", "mat_left", "plates",
                            "clock_markers", "clock_mats", "clock_plates", "clock_encoders")
MAT_TOPIC = {"right": "/pressure_mat/right", "left": "/pressure_mat/left"}
EXO_JOINTS = ("exo_knee_r", "exo_knee_l")


def rng_for(seed: int, name: str) -> np.random.Generator:
    return np.random.default_rng([seed, STREAMS.index(name)])


def _seat_wrenches(sim: ChairSimulation, frames: ChairFrames) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """External wrenches on the human (joint id, force, moment about the origin): each seat
    pad on its thigh, and the feet plate's wrench shared equally by the feet, each half acting
    at its own ankle plus half the free moment (the split of a double support is not
    observable; it leaves the root residual unchanged, and equal halves suit the symmetric
    posture)."""
    model = sim.model
    out = []
    for side in SIDES:
        thigh = model.frames[model.getFrameId(f"{PREFIX[side]}_thigh")].parentJoint
        out.append((thigh, frames.seat_force[side], frames.seat_moment_origin[side]))
    force, moment_plate = frames.plates["feet"]
    ankles = sim.human.frame_positions(sim.human.q_neutral(), ["r_foot", "l_foot"])  # the feet never move
    free = moment_plate + np.cross(sim.plate_origins["feet"], force) - sum(np.cross(a, 0.5 * force) for a in ankles)
    for s, ankle in zip(("r", "l"), ankles):
        foot = model.frames[model.getFrameId(f"{s}_foot")].parentJoint
        out.append((foot, 0.5 * force, np.cross(ankle, 0.5 * force) + 0.5 * free))
    return out


def _encoders(sim: ChairSimulation, t: np.ndarray, settings: LabSettings) -> tuple[np.ndarray, np.ndarray]:
    """True knee angles (T, 2) and the readings: the encoder sits behind the drive compliance,
    which the knee friction torque winds up."""
    true = np.column_stack([sim.legs.knee[s](t) for s in SIDES])
    torque = np.column_stack([sim.friction_torque[s](t) if sim.friction_torque else np.zeros(t.size) for s in SIDES])
    wound = true - torque / settings.chair.exo_drive_stiffness
    return true, sensors.measure_encoder(wound, settings.sensors.encoder_counts)


def _info(sim: ChairSimulation, spec: ChairTrialSpec, settings: LabSettings) -> dict:
    subject = spec.subject
    cal = sim.timeline.phase("calibration")
    return {
        "format": "exo-recording/1",
        "scenario": "chairless_chair",
        "condition": spec.condition,
        "subject": {"id": subject.id, "mass": subject.mass, "height": subject.height, "sex": subject.sex},
        "calibration": {"start": cal.start, "end": cal.end},
        "exo": {"lower": round(sim.lengths.lower, 4), "upper": round(sim.lengths.upper, 4)},
        "force_plates": {name: {"origin": [float(v) for v in origin]} for name, origin in sim.plate_origins.items()},
    }


def displaced_plate(positions: np.ndarray, labels: tuple[str, ...], plate: str, offset_m: float) -> np.ndarray:
    """The `marker_plate_offset` effect: plate exo_<plate>'s three markers (T, N, 3) sit `offset_m`
    along the plate's x axis from where the drawing puts them (a plate mounted off its holes).
    Markers 1 and 2 of every plate differ in x only (CONTRACT.md), so they give that axis."""
    if offset_m == 0.0:
        return positions
    k = [i for i, label in enumerate(labels) if label.startswith(f"exo_{plate}_")]
    axis = positions[:, k[1]] - positions[:, k[0]]
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    out = positions.copy()
    out[:, k] += offset_m * axis[:, None, :]
    return out


@dataclass(frozen=True)
class MarkerTruth:
    """Where the markers really were (skin and plates, before the mocap system) and what it sent."""

    labels: tuple[str, ...]
    layout: MarkerLayout
    true: np.ndarray
    measured: np.ndarray
    present: np.ndarray


def _markers(sim: ChairSimulation, spec: ChairTrialSpec, settings: LabSettings, t: np.ndarray,
             frames: ChairFrames) -> MarkerTruth:
    cfg = settings.sensors
    layout = human_layout(sim.human, rng_for(spec.seed, "layout"), cfg.brace)
    sides = {s: (f"hip_flexion_{s}", f"knee_flexion_{s}") for s in ("r", "l")}
    artefact = draw_artefact(layout, sides, sim.human.joint_names, cfg.artefact, rng_for(spec.seed, "sta"))
    skin = skin_markers(sim.human, sim.model, frames.traj.q, layout, artefact)
    # The exo's marker plates are rigid on the device: no skin motion, only the system's noise.
    plates = displaced_plate(sim.legs.marker_positions(t), sim.legs.marker_labels, spec.effects.marker_plate,
                             spec.effects.marker_plate_offset)
    true = np.concatenate([skin, plates], axis=1)
    measured, present = sensors.measure_markers(true, cfg.markers, 1.0 / cfg.clocks["markers"].rate_hz,
                                                rng_for(spec.seed, "markers"))
    return MarkerTruth(layout.labels + sim.legs.marker_labels, layout, true, measured, present)


def _streams(sim: ChairSimulation, spec: ChairTrialSpec, settings: LabSettings, times: dict[str, np.ndarray],
             at_plates: ChairFrames, at_mats: ChairFrames, markers: MarkerTruth, knee_read: np.ndarray) -> RecordingStreams:
    start = settings.start_ns
    stamps = {name: sensors.to_ns(t, start) for name, t in times.items()}
    streams: dict = {}
    for side in SIDES:
        reading = sensors.measure_mat(at_mats.fields[side].pressure, times["mats"], settings.sensors.mats,
                                      spec.effects.mat_gain, spec.effects.mat_creep, rng_for(spec.seed, f"mat_{side}"))
        streams[MAT_TOPIC[side]] = ImageStream(stamps["mats"], f"pressure_mat_{side}", reading)
    streams["/mocap/markers"] = MarkerStream(stamps["markers"], markers.labels, markers.measured, markers.present)
    plate_rng = rng_for(spec.seed, "plates")
    for name in ("feet", "exo"):
        force, moment = sensors.measure_plate(*at_plates.plates[name], settings.sensors.plates, plate_rng)
        streams[f"/force_plate/{name}"] = WrenchStream(stamps["plates"], f"force_plate_{name}", force, moment)
    streams["/exo/joint_states"] = JointStream(stamps["encoders"], EXO_JOINTS, knee_read)
    return RecordingStreams(_info(sim, spec, settings), start, streams)


def record_chair(spec: ChairTrialSpec, settings: LabSettings | None = None) -> tuple[LabRecording, ChairSimulation]:
    """Run one trial and record it; also returns the simulation (tests probe its physics)."""
    settings = settings or lab_settings()
    sim = ChairSimulation(spec, settings, rng_for(spec.seed, "sway"))
    clocks = settings.sensors.clocks
    times = {name: sensors.acquisition_times(clocks[name], spec.duration, rng_for(spec.seed, f"clock_{name}"))
             for name in ("markers", "mats", "plates", "encoders")}
    at_plates = sim.evaluate(times["plates"])
    at_markers = sim.evaluate(times["markers"])
    at_mats = sim.evaluate(times["mats"], keep_pressure=True)
    markers = _markers(sim, spec, settings, times["markers"], at_markers)
    knee_true, knee_read = _encoders(sim, times["encoders"], settings)
    recording = _streams(sim, spec, settings, times, at_plates, at_mats, markers, knee_read)
    tau = net_joint_moments(sim.model, at_markers.traj, _seat_wrenches(sim, at_markers))
    truth = _truth(sim, spec, times, at_markers, at_plates, at_mats, tau, markers, knee_true)
    return LabRecording(recording, truth), sim


def _truth(sim: ChairSimulation, spec: ChairTrialSpec, times: dict[str, np.ndarray], at_markers: ChairFrames,
           at_plates: ChairFrames, at_mats: ChairFrames, tau: np.ndarray, markers: MarkerTruth,
           knee_true: np.ndarray) -> Truth:
    human = sim.human
    iq = [human.idx_q[j] for j in human.joint_names]
    iv = [human.idx_v[j] for j in human.joint_names]
    arrays = {
        "time": times["markers"],
        "phase": sim.timeline.names_at(times["markers"]),
        "joint_names": np.array(human.joint_names),
        "q": at_markers.traj.q[:, iq], "qd": at_markers.traj.v[:, iv], "qdd": at_markers.traj.a[:, iv],
        "tau": tau[:, iv], "root_q": at_markers.traj.q[:, :7], "root_residual": tau[:, :6],
        # Noise-free marker positions in 2^-17 m (~8 um) steps: exact in binary, so they compress.
        "marker_labels": np.array(markers.labels),
        "marker_positions": sensors.quantise(markers.true, 2.0**-17).astype(np.float32),
        "human_marker_local": markers.layout.local,
        "exo_joint_names": np.array(EXO_JOINTS), "exo_knee": np.column_stack([sim.legs.knee[s](times["markers"]) for s in SIDES]),
        "encoder_time": times["encoders"], "encoder_knee_true": knee_true,
        "plate_time": times["plates"], "mat_time": times["mats"],
        "effects": np.array(spec.effects.to_json()),
        "seed": np.array(spec.seed), "body_mass": np.array(sim.body_weight / 9.81),
        "exo_mass": np.array(sim.legs.mass), "seat_share": np.array(sim.condition.seat_share),
        "trunk_lean": np.array(sim.trunk_lean),
    }
    for name in ("feet", "exo"):
        arrays[f"{name}_force"], arrays[f"{name}_moment"] = at_plates.plates[name]
    for side in SIDES:
        f = at_markers.seat_force[side]
        arrays[f"seat_force_{side}"] = f
        arrays[f"seat_moment_{side}"] = at_markers.seat_moment_origin[side] - np.cross(at_markers.pads.origin[side], f)
        # 1 Pa steps (1e-4 of a typical 10 kPa): exact in binary, so the file compresses.
        arrays[f"pressure_{side}"] = np.round(at_mats.fields[side].pressure).astype(np.float32)
        arrays[f"pad_origin_{side}"] = at_markers.pads.origin[side]
        arrays[f"pad_rotation_{side}"] = at_markers.pads.rotation[side]
    return Truth(arrays)


def simulate_chair(request: ScenarioRequest) -> LabRecording:
    chair = lab_settings().chair
    subject_id = request.subject_id or chair.default_subject
    if subject_id not in BUILTIN_SUBJECTS:
        raise KeyError(f"unknown subject {subject_id!r}; built in: {', '.join(BUILTIN_SUBJECTS)}")
    spec = ChairTrialSpec(condition=request.condition or "comfort", subject=BUILTIN_SUBJECTS[subject_id],
                          effects=request.effects, seed=request.seed,
                          duration=request.duration or chair.default_duration)
    return record_chair(spec, request.lab_settings())[0]


# The demo recordings of seed 000's three seat heights (bags/chair_<condition>.mcap).
DEMOS: tuple[DemoRecording, ...] = tuple(
    DemoRecording(f"chair_{condition}", ScenarioRequest("chairless_chair", condition, None, Effects(),
                                                        lab_settings().seed, 15.0))
    for condition in ("low", "comfort", "high"))
