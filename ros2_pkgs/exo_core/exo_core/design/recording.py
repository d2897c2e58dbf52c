"""The optimal motion of a design scenario as a recording (CONTRACT.md), to replay it through
the lift graph.

Timeline: the contract's calibration trial (2 s standing, every joint angle 0) and 0.5 s quiet
standing, then the optimal motion (bend, build-up, lift), then 0.5 s standing still in its
last posture with the box (the motion ends at rest), so that the motion's last node is not the
recording's last frame: a filter or slope window there would otherwise see only one side (on
S2 PO the offline beam torque at that node read 0.32 for the OCP's 0.50 N m, the pelvis
moment 4.9 % of its peak off, every other node within 0.1 %). The optimal joint angles are
interpolated between the collocation nodes by quintic Hermite pieces (node angles,
velocities and accelerations), and every load is recomputed from that motion with the OCP's own model
(planar.py), so plates, handle force and motion close Newton-Euler exactly:

- `/force_plate/feet`: what the floor must give the human (+ worn exo) with the box's reaction
  on the hands and the feet's own weight (the chain's feet are fixed, their mass is static);
- `/force_plate/box`: the box's weight minus what the hands carry while it rests, 0 after lift-off;
- `/box/handle_force`: the hands' force on the box, its torque about the world origin;
- `/mocap/markers`: clusters placed on the segments as the lab places them (lab.marker_layout,
  one fixed seed) and the exo's marker plates (lab.lift_exo.wear), at the optimal posture,
  noise free and never occluded;
- `/exo/joint_states` (exo scenarios): exo hip angle (eq. 23), beam deflection (as the OCP
  uses it) and the connector's slider travel from its calibration value;
- `/recording/info` `design` (PO, DC): the optimised device, so the lift graph models it
  (exo_core.lift.recorded_design).
"""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np
from scipy.interpolate import BPoly

from exo_core.design.ocp import DesignResult, DesignSettings, exo_angles
from exo_core.design.planar import GRAVITY, JOINTS, PlanarChain, build_chain, kinematics
from exo_core.design.reference import Reference
from exo_core.lab.lift import LiftSimulation, LiftTrialSpec, subject_by_id
from exo_core.lab.lift_exo import wear
from exo_core.lab.marker_layout import human_layout
from exo_core.lab.recording import JointStream, MarkerStream, RecordingStreams, WrenchStream
from exo_core.lab.settings import lab_settings
from exo_core.lift.recorded_design import PARAMETERS, RecordedDesign
from exo_core.models.spinal import build_spinal

CALIBRATION_S, QUIET_S = 2.0, 0.5
RATES_HZ = {"markers": 100.0, "plates": 1000.0, "encoders": 100.0}
ENCODERS = ("exo_hip_r", "exo_hip_l", "exo_beam_deflection", "exo_beam_slider")
LAYOUT_SEED = 14


def _loads_function(chain: PlanarChain, box_mass: float) -> ca.Function:
    """(q, qd, qdd, share) -> floor force (x, z) and moment M_y about the world origin on the
    chain, hands-on-box force (x, z), grip (x, z), pelvis origin (x, z), pelvis pitch."""
    n = chain.nq
    q, qd, qdd, share = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("qdd", n), ca.SX.sym("s")
    kin = kinematics(chain, q)
    rate_f, rate_m, weight_f, weight_m = ca.SX.zeros(2), 0, ca.SX.zeros(2), 0
    for b in chain.bodies:
        com = kin.point(b.name, b.com)
        jac = ca.jacobian(com, q)
        acc = jac @ qdd + ca.jacobian(jac @ qd, q) @ qd
        phidd = ca.jacobian(kin.pitch[b.name], q) @ qdd
        rate_f += b.mass * acc
        rate_m += com[1] * b.mass * acc[0] - com[0] * b.mass * acc[1] + b.inertia_yy * phidd
        w = ca.vertcat(0.0, -b.mass * GRAVITY)
        weight_f += w
        weight_m += com[1] * w[0] - com[0] * w[1]
    grip = kin.named("grip")
    jg = ca.jacobian(grip, q)
    a_grip = jg @ qdd + ca.jacobian(jg @ qd, q) @ qd
    on_box = share * box_mass * (a_grip + ca.vertcat(0.0, GRAVITY))  # hands on the box
    floor_f = rate_f - weight_f + on_box
    floor_m = rate_m - weight_m + (grip[1] * on_box[0] - grip[0] * on_box[1])
    return ca.Function("loads", [q, qd, qdd, share],
                       [floor_f, floor_m, on_box, grip, kin.origin["pelvis"], kin.pitch["pelvis"]])


def _exo_function(chain: PlanarChain, settings: DesignSettings) -> ca.Function:
    q = ca.SX.sym("q", chain.nq)
    return ca.Function("exo", [q], list(exo_angles(kinematics(chain, q), q, settings.beam_deflection)))


def motion_at(result: DesignResult, times: np.ndarray):
    """q, qd, qdd (T, 8) at recording times: neutral in the calibration, a minimum-jerk move from
    neutral to the motion's first posture over the quiet standing (no jump in posture, rate or
    acceleration), then the optimal motion: quintic Hermite pieces through the OCP's node
    angles, rates and accelerations (so at every node the recording moves exactly as the OCP's
    solution, and the motion is C2 everywhere)."""
    t0 = CALIBRATION_S + QUIET_S
    tt = np.clip(times, t0, result.t[-1] + t0)
    pieces = [BPoly.from_derivatives(result.t + t0, np.stack([result.q[:, k], result.qd[:, k], result.qdd[:, k]], axis=1))
              for k in range(result.q.shape[1])]
    q, qd, qdd = (np.column_stack([p(tt, d) for p in pieces]) for d in (0, 1, 2))
    s = np.clip((times - CALIBRATION_S) / QUIET_S, 0.0, 1.0)[:, None]
    blend = (10 * s**3 - 15 * s**4 + 6 * s**5, (30 * s**2 - 60 * s**3 + 30 * s**4) / QUIET_S,
             (60 * s - 180 * s**2 + 120 * s**3) / QUIET_S**2)
    before = (times < t0)[:, None]
    start = result.q[0][None, :]
    q = np.where(before, blend[0] * start, q)
    qd = np.where(before, blend[1] * start, qd)
    qdd = np.where(before, blend[2] * start, qdd)
    return q, qd, qdd


def _share(ref: Reference, times: np.ndarray) -> np.ndarray:
    """The reference's box share between its nodes (linear), 0 before the motion."""
    t = times - CALIBRATION_S - QUIET_S
    return np.where(t < 0.0, 0.0, np.interp(t, ref.t, ref.box_share))


def _human_q(human, pelvis_xz: np.ndarray, pitch: np.ndarray, q: np.ndarray) -> np.ndarray:
    out = np.tile(human.q_neutral(), (q.shape[0], 1))
    out[:, 0], out[:, 2] = pelvis_xz[:, 0], pelvis_xz[:, 1]
    out[:, 3:7] = np.column_stack([np.zeros_like(pitch), np.sin(pitch / 2), np.zeros_like(pitch), np.cos(pitch / 2)])
    for k, j in enumerate(JOINTS):
        out[:, human.idx_q[j]] = q[:, k]
        if j.endswith("_r"):
            out[:, human.idx_q[j[:-2] + "_l"]] = q[:, k]
    return out


def _wrench3(force_xz: np.ndarray, moment_y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    f = np.column_stack([force_xz[:, 0], np.zeros(len(force_xz)), force_xz[:, 1]])
    m = np.column_stack([np.zeros(len(moment_y)), moment_y, np.zeros(len(moment_y))])
    return f, m


def optimal_recording(result: DesignResult, ref: Reference) -> RecordingStreams:
    """The recording of `result` (a solved scenario) on its reference's timeline."""
    subject = subject_by_id(result.subject_id)
    settings = DesignSettings.load()
    exo = result.scenario != "H"
    chain = build_chain(subject, exo)
    if result.scenario == "DC":
        chain = chain.with_extra_mass("pelvis", settings.dc_added_mass)
    lab = lab_settings()
    sim = LiftSimulation(LiftTrialSpec("stoop", subject, exo=False))
    human = sim.human
    duration = CALIBRATION_S + QUIET_S + float(result.t[-1]) + QUIET_S
    loads = _loads_function(chain, ref.box_mass)
    feet_mass = human.segments["r_foot"].mass + human.segments["l_foot"].mass
    feet_com_x = float(np.mean([human.frame_positions(human.q_neutral(), [f"{s}_foot"])[0, 0] + human.segments[f"{s}_foot"].com[0]
                                for s in ("r", "l")]))
    streams: dict = {}
    grids = {k: np.arange(0.0, duration, 1.0 / hz) for k, hz in RATES_HZ.items()}
    stamp = lambda t: (lab.start_ns + np.round(t * 1e9)).astype(np.int64)  # noqa: E731
    # plates and handle
    t = grids["plates"]
    q, qd, qdd = motion_at(result, t)
    share = _share(ref, t)
    out = loads.map(t.size)(q.T, qd.T, qdd.T, share[None, :])
    floor_f, floor_m, on_box, grip = (np.asarray(o).T for o in out[:4])
    floor_f = floor_f + np.array([0.0, feet_mass * GRAVITY])
    floor_m = floor_m.ravel() - feet_com_x * feet_mass * GRAVITY
    feet_origin, box_origin = sim.plate_origins["feet"], sim.plate_origins["box"]
    f, m = _wrench3(floor_f, floor_m - (feet_origin[2] * floor_f[:, 0] - feet_origin[0] * floor_f[:, 1]))
    streams["/force_plate/feet"] = WrenchStream(stamp(t), "force_plate_feet", f, m)
    rel_t = t - CALIBRATION_S - QUIET_S
    resting = rel_t <= ref.phases["lift"][0]
    support = np.column_stack([np.zeros(t.size), np.where(resting, ref.box_mass * GRAVITY - on_box[:, 1], 0.0)])
    support[:, 0] = np.where(resting, -on_box[:, 0], 0.0)
    rest = grip[np.searchsorted(rel_t, ref.phases["lift"][0])]  # the box rests where the hands grasp it
    box_pos = np.where(resting[:, None], rest[None, :], grip)
    f, m = _wrench3(support, (box_pos[:, 1] - box_origin[2]) * support[:, 0] - (box_pos[:, 0] - box_origin[0]) * support[:, 1])
    streams["/force_plate/box"] = WrenchStream(stamp(t), "force_plate_box", f, m)
    f, m = _wrench3(on_box, box_pos[:, 1] * on_box[:, 0] - box_pos[:, 0] * on_box[:, 1])
    streams["/box/handle_force"] = WrenchStream(stamp(t), "world", f, m)
    # markers
    t = grids["markers"]
    q, qd, qdd = motion_at(result, t)
    out = loads.map(t.size)(q.T, qd.T, qdd.T, np.zeros((1, t.size)))
    pelvis, pitch = np.asarray(out[4]).T, np.asarray(out[5]).ravel()
    q3 = _human_q(human, pelvis, pitch, q)
    layout = human_layout(human, np.random.default_rng(LAYOUT_SEED), lab.sensors.brace)
    labels, pos = layout.labels, layout.world(human.model, q3)
    if exo:
        worn = wear(human, build_spinal(subject, human))
        labels = labels + worn.markers.labels
        pos = np.concatenate([pos, worn.markers.world(human.model, q3)], axis=1)
    streams["/mocap/markers"] = MarkerStream(stamp(t), labels, pos, np.ones(pos.shape[:2], bool))
    if exo:
        t = grids["encoders"]
        q = motion_at(result, t)[0]
        hip, beam, length = (np.asarray(o).ravel() for o in _exo_function(chain, settings).map(t.size)(q.T))
        streams["/exo/joint_states"] = JointStream(stamp(t), ENCODERS,
                                                   np.column_stack([hip, hip, beam, length - length[0]]))
    info = {"format": "exo-recording/1", "scenario": "spinal_lift", "condition": "stoop",
            "subject": {"id": subject.id, "mass": subject.mass, "height": subject.height, "sex": subject.sex},
            "calibration": {"start": 0.0, "end": CALIBRATION_S}, "box": {"mass": ref.box_mass},
            "force_plates": {name: {"origin": [float(v) for v in o]} for name, o in sim.plate_origins.items()}}
    if result.scenario in ("PO", "DC"):
        info["design"] = recorded_design(result, settings, lab.start_ns, _pelvis_point(human, chain)).to_info()
    return RecordingStreams(info, int(lab.start_ns), streams)


def _pelvis_point(human, chain: PlanarChain) -> tuple[float, float, float]:
    """Where the OCP puts DC's added mass (planar.py `with_extra_mass`: the chain's pelvis body
    COM, human pelvis and the exo parts on it, at the neutral posture), in the human pelvis
    segment's frame."""
    import pinocchio as pin

    data = human.model.createData()
    pin.framesForwardKinematics(human.model, data, human.q_neutral())
    frame = data.oMf[human.frame_id("pelvis")]
    x, z = chain.body("pelvis").com
    return tuple(float(v) for v in frame.actInv(np.array([x, frame.translation[1], z])))


def recorded_design(result: DesignResult, settings: DesignSettings, start_ns: int,
                    mass_at: tuple[float, float, float] | None = None) -> RecordedDesign:
    """The device of a PO/DC solution as the recording declares it (lift/recorded_design.py):
    the optimised passive parameters; in DC the added pelvis mass (at `mass_at`, pelvis frame)
    and the motors' torque at the nodes (the OCP's `motor` adds to the passive hip torque
    against flexion: + flexing is its negative), on the recording's stamps."""
    design = RecordedDesign(result.scenario, {k: float(result.design[k]) for k in PARAMETERS})
    if result.scenario != "DC":
        return design
    stamps = start_ns + np.round((CALIBRATION_S + QUIET_S + np.asarray(result.t, float)) * 1e9).astype(np.int64)
    return replace(design, added_pelvis_mass=float(settings.dc_added_mass), added_mass_at=mass_at, motor_stamps_ns=tuple(int(t) for t in stamps),
                   motor_torque=tuple(float(-m) for m in np.asarray(result.motor, float).ravel()))
