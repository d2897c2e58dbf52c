"""A spinal-lift session in the lab: run the trial, sample every instrument, keep the truth.

As in the chair session, each instrument has its own clock and random stream (derived from
the seed and the instrument's name). The two force plates and the handle sensors share one
analog acquisition clock (`plates`, 1 kHz; seed 001 sampled plates at 1000 Hz). The truth also
holds the same motion's inverse dynamics without the exoskeleton, so the moment reductions of
seed 001 Table 5 (CLBL, hip, PLBL over the three phases) are computed from it, and the
interface forces with the Table 4 limits.

Truth keys (lab/truth.py file; SI, world axes unless stated), beside the common `time`,
`phase`, `joint_names`, `q`, `qd`, `qdd`, `tau`, `root_q`, `root_residual`, `marker_labels`,
`marker_positions`, `human_marker_local`, `effects`, `seed`, `body_mass`:
- `plate_time` (P,): `feet_force`/`feet_moment`, `box_force`/`box_moment` (noise-free, about each
  plate's origin), `handle_force`/`handle_moment` (about the world origin);
- at `time`: `box_position`, `handle_force_at_markers`; scalars `box_mass`, `exo_worn`, `exo_mass`;
- worn only: `tau_without_exo` (same motion, no exo), `contact_<pelvis|torso|r_thigh|l_thigh>_force`
  and `_torque` (exo on human, the interface's own frame: x normal into the human, y shear along
  the segment; moment about the interface origin), `contact_<name>_peak_<normal|shear|moment>`,
  `contact_<name>_limit_<normal|shear>` (Table 4), `reduction_<lumbar_clbl|hip|lumbar_plbl>`
  (fractions, Table 5's measures), `exo_hip_angle`, `exo_hip_torque` (one side), `beam_deflection`,
  `beam_load` (pelvis x, z), `beam_torque`, `beam_fallbacks`, `exo_joint_names`, `encoder_time`,
  `encoder_true` (noise-free encoder values).

Registered as `spinal_lift` in lab/scenarios.py. Conditions `stoop`, `squat`, `free` wear the
exoskeleton, `<condition>_no_exo` does not (the recording's info then says the bare condition);
the request's `exo = False` does the same.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from exo_core import config
from exo_core.lab import sensors
from exo_core.lab.lift import MOVING_PHASES, SCENARIO, LiftFrames, LiftSettings, LiftSimulation, LiftSpecError, \
    LiftTrialSpec, lift_settings, subject_by_id
from exo_core.lab.marker_layout import MarkerLayout, draw_artefact, human_layout, skin_markers
from exo_core.lab.recording import JointStream, MarkerStream, RecordingStreams, WrenchStream
from exo_core.lab.effects import Effects
from exo_core.lab.request import DemoRecording, LabRecording, ScenarioRequest
from exo_core.lab.settings import LabSettings, lab_settings
from exo_core.lab.truth import Truth
from exo_core.models.spinal import INTERFACES

# Random streams, one per purpose; their order fixes the seeds, so only append.
STREAMS: tuple[str, ...] = ("layout", "sta", "markers", "plates", "handle", "clock_markers", "clock_plates", "clock_encoders")
NO_EXO_SUFFIX = "_no_exo"
LIMIT_KEY = {"pelvis": "pelvis", "torso": "torso", "r_thigh": "thigh", "l_thigh": "thigh"}


def rng_for(seed: int, name: str) -> np.random.Generator:
    return np.random.default_rng([seed, STREAMS.index(name)])


def _info(sim: LiftSimulation) -> dict:
    subject, cal = sim.spec.subject, sim.timeline.phase("calibration")
    return {
        "format": "exo-recording/1",
        "scenario": SCENARIO,
        "condition": sim.spec.condition,
        "subject": {"id": subject.id, "mass": subject.mass, "height": subject.height, "sex": subject.sex},
        "calibration": {"start": cal.start, "end": cal.end},
        "box": {"mass": sim.settings.box.mass},
        "force_plates": {name: {"origin": [float(v) for v in origin]} for name, origin in sim.plate_origins.items()},
    }


def encoder_values(sim: LiftSimulation, frames: LiftFrames) -> np.ndarray:
    """True encoder values (T, 4), config/lab_lift.yaml `encoders` order: exo hip r, l (rad),
    beam deflection (rad), beam slider travel from the calibration posture (m)."""
    state = frames.exo_state
    slider = state.beam_length - float(sim.beam.length(sim.timeline.phase("calibration").start))
    return np.column_stack([state.exo_hip, state.exo_hip, state.deflection, slider])


def _read_encoders(true: np.ndarray, settings: LiftSettings, lab: LabSettings) -> np.ndarray:
    angles = sensors.measure_encoder(true[:, :3], lab.sensors.encoder_counts)
    slider = settings.slider_resolution * np.round(true[:, 3:] / settings.slider_resolution)
    return np.column_stack([angles, slider])


def moment_reductions(t: np.ndarray, tau_exo: np.ndarray, tau_human: np.ndarray, sim: LiftSimulation) -> dict[str, float]:
    """Seed 001 Table 5 measures over the three phases: CLBL (area under |lumbar moment|), hip
    (area under |hip moments|, both sides), PLBL (peak |lumbar moment|); reduction = 1 - exo/H."""
    first, last = sim.timeline.phase(MOVING_PHASES[0]), sim.timeline.phase(MOVING_PHASES[-1])
    inside = (t >= first.start) & (t <= last.end)
    idx = sim.human.idx_v
    lumbar, hips = idx["lumbar_flexion"], [idx["hip_flexion_r"], idx["hip_flexion_l"]]

    def area(values: np.ndarray) -> float:
        return float(np.trapezoid(np.abs(values[inside]), t[inside]))

    def hip_area(tau: np.ndarray) -> float:
        return sum(area(tau[:, j]) for j in hips)

    return {
        "lumbar_clbl": 1.0 - area(tau_exo[:, lumbar]) / area(tau_human[:, lumbar]),
        "hip": 1.0 - hip_area(tau_exo) / hip_area(tau_human),
        "lumbar_plbl": 1.0 - float(np.max(np.abs(tau_exo[inside, lumbar])) / np.max(np.abs(tau_human[inside, lumbar]))),
    }


def contact_limits() -> dict[str, dict[str, float]]:
    """Seed 001 Table 4 (config/spinal_exo.yaml `contact_limits`) per interface."""
    limits = config.load("spinal_exo", ("contact_limits",))["contact_limits"]
    return {name: {k: float(v) for k, v in limits[LIMIT_KEY[name]].items()} for name in INTERFACES}


def contact_peaks(frames: LiftFrames) -> dict[str, dict[str, float]]:
    """Peak |normal|, |shear| (N) and |moment| (N m) of each interface, its own frame."""
    out = {}
    for name, (force, torque) in frames.exo_loads.local.items():
        out[name] = {"normal": float(np.max(np.abs(force[:, 0]))), "shear": float(np.max(np.abs(force[:, 1]))),
                     "moment": float(np.max(np.abs(torque[:, 2])))}
    return out


def record_lift(spec: LiftTrialSpec, settings: LiftSettings | None = None,
                lab: LabSettings | None = None) -> tuple[LabRecording, LiftSimulation]:
    settings, lab = settings or lift_settings(), lab or lab_settings()
    sim = LiftSimulation(spec, settings, lab)
    clocks, duration = lab.sensors.clocks, sim.timeline.duration
    times = {name: sensors.acquisition_times(clocks[name], duration, rng_for(spec.seed, f"clock_{name}"))
             for name in ("markers", "plates", "encoders")}
    at_plates, at_markers = sim.evaluate(times["plates"]), sim.evaluate(times["markers"])

    layout = human_layout(sim.human, rng_for(spec.seed, "layout"), lab.sensors.brace)
    sides = {s: (f"hip_flexion_{s}", f"knee_flexion_{s}") for s in ("r", "l")}
    artefact = draw_artefact(layout, sides, sim.human.joint_names, lab.sensors.artefact, rng_for(spec.seed, "sta"))
    labels, true_markers = layout.labels, skin_markers(sim.human, sim.human.model, at_markers.traj.q, layout, artefact)
    if sim.worn is not None:  # exo plates are rigid hardware: noise, no skin motion
        labels = labels + sim.worn.markers.labels
        true_markers = np.concatenate([true_markers, sim.worn.markers.world(sim.human.model, at_markers.traj.q)], axis=1)
    measured, present = sensors.measure_markers(true_markers, lab.sensors.markers, 1.0 / clocks["markers"].rate_hz,
                                                rng_for(spec.seed, "markers"))
    start = lab.start_ns
    streams: dict = {"/mocap/markers": MarkerStream(sensors.to_ns(times["markers"], start), labels, measured, present)}
    plate_stamps = sensors.to_ns(times["plates"], start)
    plate_rng = rng_for(spec.seed, "plates")
    for name in ("feet", "box"):
        force, moment = sensors.measure_plate(*at_plates.plates[name], lab.sensors.plates, plate_rng)
        streams[f"/force_plate/{name}"] = WrenchStream(plate_stamps, f"force_plate_{name}", force, moment)
    force, moment = sensors.measure_plate(*at_plates.handle, lab.sensors.plates, rng_for(spec.seed, "handle"))
    streams["/box/handle_force"] = WrenchStream(plate_stamps, "world", force, moment)
    encoder_true = None
    if sim.worn is not None:
        encoder_true = encoder_values(sim, sim.evaluate(times["encoders"]))
        streams["/exo/joint_states"] = JointStream(sensors.to_ns(times["encoders"], start), settings.encoder_names,
                                                   _read_encoders(encoder_true, settings, lab))
    recording = RecordingStreams(_info(sim), start, streams)
    truth = _truth(sim, times, at_markers, at_plates, labels, true_markers, layout, encoder_true)
    return LabRecording(recording, truth), sim


def _truth(sim: LiftSimulation, times: dict, at_markers: LiftFrames, at_plates: LiftFrames, labels, true_markers,
           layout: MarkerLayout, encoder_true: np.ndarray | None) -> Truth:
    human, spec = sim.human, sim.spec
    iq = [human.idx_q[j] for j in human.joint_names]
    iv = [human.idx_v[j] for j in human.joint_names]
    tau = sim.joint_moments(at_markers)
    arrays = {
        "time": times["markers"], "phase": sim.timeline.names_at(times["markers"]),
        "joint_names": np.array(human.joint_names),
        "q": at_markers.traj.q[:, iq], "qd": at_markers.traj.v[:, iv], "qdd": at_markers.traj.a[:, iv],
        "tau": tau[:, iv], "root_q": at_markers.traj.q[:, :7], "root_residual": tau[:, :6],
        "marker_labels": np.array(labels), "marker_positions": true_markers.astype(np.float32),
        "human_marker_local": layout.local,
        "plate_time": times["plates"], "box_position": at_markers.box.position,
        "handle_force_at_markers": at_markers.box.handle_force,
        "effects": np.array(spec.effects.to_json()), "seed": np.array(spec.seed),
        "body_mass": np.array(spec.subject.mass), "box_mass": np.array(sim.settings.box.mass),
        "exo_worn": np.array(spec.exo), "exo_mass": np.array(sim.worn.mass if sim.worn else 0.0),
    }
    for name in ("feet", "box"):
        arrays[f"{name}_force"], arrays[f"{name}_moment"] = at_plates.plates[name]
    arrays["handle_force"], arrays["handle_moment"] = at_plates.handle
    if sim.worn is not None:
        arrays |= _exo_truth(sim, times, at_markers, tau, iv, encoder_true)
    return Truth(arrays)


def _exo_truth(sim: LiftSimulation, times: dict, at_markers: LiftFrames, tau: np.ndarray, iv: list[int],
               encoder_true: np.ndarray) -> dict[str, np.ndarray]:
    """Interface loads (Table 4), passive-element state and the reductions vs no exo (Table 5)."""
    bare = LiftSimulation(replace(sim.spec, exo=False), sim.settings, sim.lab)
    tau_human = bare.joint_moments(bare.evaluate(times["markers"]))
    state = at_markers.exo_state
    out = {
        "tau_without_exo": tau_human[:, iv],
        "exo_joint_names": np.array(sim.settings.encoder_names), "encoder_time": times["encoders"],
        "encoder_true": encoder_true, "exo_hip_angle": state.exo_hip, "exo_hip_torque": state.hip_torque,
        "beam_deflection": state.deflection, "beam_load": np.column_stack([state.beam_load_x, state.beam_load_z]),
        "beam_torque": state.beam_torque,
        "beam_fallbacks": np.array(sim.beam.fallbacks),
    }
    for name, (force, torque) in at_markers.exo_loads.local.items():
        out[f"contact_{name}_force"], out[f"contact_{name}_torque"] = force, torque
    for name, peaks in contact_peaks(at_markers).items():
        limit = contact_limits()[name]
        for k, v in peaks.items():
            out[f"contact_{name}_peak_{k}"] = np.array(v)
        for k in ("normal", "shear"):
            out[f"contact_{name}_limit_{k}"] = np.array(limit[k])
    for k, v in moment_reductions(times["markers"], tau, tau_human, sim).items():
        out[f"reduction_{k}"] = np.array(v)
    return out


def lift_summary(truth: Truth) -> dict[str, float]:
    """The scalar results of a worn trial (reductions vs no exo, contact peaks and limits), for
    a run summary; empty without the exoskeleton."""
    return {k: float(v) for k, v in sorted(truth.arrays.items())
            if k.startswith(("reduction_", "contact_")) and np.ndim(v) == 0}


def spec_from_request(request: ScenarioRequest) -> LiftTrialSpec:
    settings = lift_settings()
    condition = request.condition or settings.default_condition
    exo = not condition.endswith(NO_EXO_SUFFIX) and request.exo
    condition = condition.removesuffix(NO_EXO_SUFFIX)
    if request.duration is not None and request.duration <= 0.0:
        raise LiftSpecError("duration", f"{request.duration} s is not positive")
    return LiftTrialSpec(condition=condition, subject=subject_by_id(request.subject_id or settings.default_subject),
                         effects=request.effects, seed=request.seed, exo=exo, duration=request.duration)


def simulate_lift(request: ScenarioRequest) -> LabRecording:
    return record_lift(spec_from_request(request), lab=request.lab_settings())[0]


# Demo recordings: one stoop lift of S1 with and one without the exoskeleton (issue 3 item 7).
DEMOS: tuple[DemoRecording, ...] = tuple(
    DemoRecording(f"lift_stoop_{'exo' if exo else 'no_exo'}",
                  ScenarioRequest("spinal_lift", "stoop", "S1", Effects(), 7, None, exo=exo))
    for exo in (True, False))
