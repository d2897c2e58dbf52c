"""The spinal exoskeleton's load path in the lift: worn rigidly, driven by its passive elements.

Coupling (seed 001 section 3.3): the exo is rigidly coupled to the human at the pelvis, both
thighs and the upper trunk, so each exo part of models/spinal.py moves with a human segment:
pelvis module (+ beams) with `pelvis`, thigh bar, slider carriage and thigh cuff of each side
with that side's thigh (the model's lumped thigh parts split in half, each in its thigh's
sagittal plane), torso connector and plate with `trunk_upper`. Their placements are those of
the neutral exo on the neutral human. The misalignment that rigid coupling leaves out enters,
as in the paper, only through the state of the passive elements: the exo hip angle of eq. (23)
drives the passive hip element (devices/passive_hip.py). The beam end (devices/beam.py) sits at
the clamp-connector distance, in the direction config/lab_lift.yaml `beam_deflection` names:
the rigid coupling's own (`kinematic`, the default) or eq. (22)'s (`regression`).

Joints between the parts (seed 001 section 3.2) and what each transmits, in the sagittal plane:
  hip revolute (pelvis module - bar): a force, and the passive hip torque (resists flexion);
  thigh slider (bar - carriage): a force normal to the bar and a couple, nothing along the bar;
  cuff revolute (carriage - cuff): a force;
  beams (pelvis module - connector): the beam load, normal to the beam at its end (the
    connector rolls along the beams), and a couple (the two beam-end prismatics of the model);
  torso revolute (connector - plate): a force.
Each part's momentum rate is known from the human's motion, so the joint loads and then the four
interface wrenches follow part by part from Newton-Euler (bar, carriage, cuff; connector,
plate; pelvis module last): a static/dynamic equilibrium with as many unknowns as equations.
All wrenches are (force, moment about the world origin), world axes, (T, 3) each.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.interpolate import CubicSpline

from exo_core.config import load
from exo_core.devices.beam import BeamParameters, BeamSolution, end_position, solve_elastica, solve_polynomial
from exo_core.devices.misalignment import MisalignmentModel, exo_state
from exo_core.devices.passive_hip import PassiveHipParameters, torque as hip_torque
from exo_core.lab.equilibrium import MomentumRate, about_point
from exo_core.lab.marker_layout import MarkerLayout
from exo_core.lab.posture import KinematicTrajectory
from exo_core.models.human import SIDES, HumanModel
from exo_core.models.spinal import INTERFACES, SpinalModel

Wrench = tuple[np.ndarray, np.ndarray]
_Y = np.array([0.0, 1.0, 0.0])
_TIP_ITERATIONS = 12  # fixed-point steps for the beam load direction (3-5 suffice here)
_TIP_TOLERANCE = 1e-10  # rad
BEAM_DEFLECTIONS: tuple[str, ...] = ("regression", "kinematic")
_SIGN = {"r": -1.0, "l": 1.0}
# exo part -> human segment it rides with ("<s>" = each side's thigh)
_RIDES = {"pelvis": ("exo_pelvis", "pelvis"), "connector": ("exo_torso_connector", "trunk_upper"),
          "plate": ("exo_torso_plate", "trunk_upper")}
_THIGH_PARTS = {"bar": "exo_thigh_bar", "carriage": "exo_thigh_carriage", "cuff": "exo_thigh_interface"}
_INTERFACE_SEGMENT = {"pelvis": "pelvis", "torso": "trunk_upper", "r_thigh": "r_thigh", "l_thigh": "l_thigh"}
_MARKER_SEGMENT = {"exo_pelvis": "pelvis", "exo_torso_plate": "trunk_upper", "exo_r_thigh_cuff": "r_thigh",
                   "exo_l_thigh_cuff": "l_thigh"}


class ExoSolveError(RuntimeError):
    """The beam or the load path could not be solved at some instant."""

    def __init__(self, time_s: float, problem: str) -> None:
        super().__init__(f"t = {time_s:.3f} s: {problem}")
        self.time_s, self.problem = time_s, problem


@dataclass(frozen=True)
class Attachment:
    """A frame fixed to a human joint: `placement` in that joint's frame."""

    joint: int
    placement: pin.SE3


@dataclass(frozen=True)
class WornExo:
    """The exo's parts, joint points, interface frames and markers fixed to the human."""

    inertias: dict[str, tuple[Attachment, pin.Inertia]]  # part -> where, spatial inertia (part frame)
    points: dict[str, Attachment]  # hip_<s>, carriage_<s>, connector, beam_root
    interfaces: dict[str, Attachment]  # pelvis, torso, r_thigh, l_thigh (x normal, y shear)
    markers: MarkerLayout  # contract labels exo_<segment>_<k> on the human segments they ride with
    beam_length: float  # L0 of the neutral exo (m)

    @property
    def mass(self) -> float:
        return float(sum(inertia.mass for _, inertia in self.inertias.values()))


def _human_joint(human: HumanModel, segment: str) -> int:
    return human.model.frames[human.frame_id(segment)].parentJoint


def wear(human: HumanModel, exo: SpinalModel) -> WornExo:
    """Fix the neutral exo on the neutral human (both stand upright, exo hip axis on the hip
    joint centres), part by part on the segments named in the module docstring."""
    hdata, edata = human.model.createData(), exo.model.createData()
    pin.framesForwardKinematics(human.model, hdata, human.q_neutral())
    pin.framesForwardKinematics(exo.model, edata, exo.q_neutral())

    def attach(segment: str, world: pin.SE3) -> Attachment:
        joint = _human_joint(human, segment)
        return Attachment(joint, hdata.oMi[joint].actInv(world))

    def link_inertia(name: str, share: float = 1.0) -> pin.Inertia:
        link = exo.tree.link(name)
        return pin.Inertia(share * link.mass, np.asarray(link.com, float), share * np.asarray(link.inertia, float))

    def exo_pose(name: str, side: str | None = None) -> pin.SE3:
        pose = pin.SE3(edata.oMf[exo.frame_id(name)])
        if side is not None:  # the lumped thigh parts: each half in its own thigh's plane
            pose.translation = pose.translation + np.array([0.0, _SIGN[side] * exo.geometry.hip_half_width, 0.0])
        return pose

    inertias = {part: (attach(seg, exo_pose(body)), link_inertia(body)) for part, (body, seg) in _RIDES.items()}
    points = {"connector": attach("trunk_upper", exo_pose("exo_torso_connector")),
              "beam_root": attach("pelvis", exo_pose("exo_beam_axial") * pin.SE3(np.eye(3), np.array([0.0, 0.0, -exo.geometry.beam_length])))}
    for s in SIDES:
        for part, body in _THIGH_PARTS.items():
            inertias[f"{part}_{s}"] = (attach(f"{s}_thigh", exo_pose(body, s)), link_inertia(body, 0.5))
        points[f"hip_{s}"] = attach(f"{s}_thigh", exo_pose("exo_thigh_bar", s))
        points[f"carriage_{s}"] = attach(f"{s}_thigh", exo_pose("exo_thigh_carriage", s))
    interfaces = {name: attach(_INTERFACE_SEGMENT[name], exo_pose(f"exo_interface_{name}")) for name in INTERFACES}
    labels = exo.marker_labels()
    segments = tuple(_MARKER_SEGMENT[label.rsplit("_", 1)[0]] for label in labels)
    local = np.array([hdata.oMf[human.frame_id(seg)].actInv(exo_pose(label).translation) for label, seg in zip(labels, segments)])
    markers = MarkerLayout(labels, segments, local)
    return WornExo(inertias, points, interfaces, markers, exo.geometry.beam_length)


# ----------------------------------------------------------------------------- kinematics

@dataclass(frozen=True)
class ExoKinematics:
    """Per frame: each part's momentum rate, the joint points and the interface frames (world)."""

    rates: dict[str, MomentumRate]
    points: dict[str, np.ndarray]  # (T, 3)
    interface_origin: dict[str, np.ndarray]  # (T, 3)
    interface_rotation: dict[str, np.ndarray]  # (T, 3, 3), columns: normal, shear, z
    pelvis_rotation: np.ndarray  # (T, 3, 3) of the pelvis module (= human pelvis) frame

    @property
    def total(self) -> MomentumRate:
        rates = list(self.rates.values())
        return sum(rates[1:], rates[0])


def exo_kinematics(human: HumanModel, worn: WornExo, traj: KinematicTrajectory) -> ExoKinematics:
    return rider_kinematics(human, traj, worn.inertias, worn.points, worn.interfaces)


def rider_kinematics(human: HumanModel, traj: KinematicTrajectory, inertias: dict[str, tuple[Attachment, pin.Inertia]],
                     points: dict[str, Attachment] | None = None,
                     interfaces: dict[str, Attachment] | None = None) -> ExoKinematics:
    """Bodies riding on the human: momentum rates f = I a + v x* (I v) of each in its joint's
    frame, moved to world, and where the named points and frames are (one forward pass per
    frame). Serves the exo parts and the payload effect alike."""
    model, data = human.model, human.model.createData()
    n = traj.q.shape[0]
    lin = {p: np.empty((n, 3)) for p in inertias}
    ang = {p: np.empty((n, 3)) for p in inertias}
    com = {p: np.empty((n, 3)) for p in inertias}
    frames = {**{f"point:{k}": a for k, a in (points or {}).items()}, **{f"if:{k}": a for k, a in (interfaces or {}).items()}}
    origin = {k: np.empty((n, 3)) for k in frames}
    rotation = {k: np.empty((n, 3, 3)) for k in frames if k.startswith("if:")}
    pelvis_rot = np.empty((n, 3, 3))
    spatial = {p: at.placement.act(inertia) for p, (at, inertia) in inertias.items()}
    for k in range(n):  # one forward pass per frame, then cheap spatial algebra per part
        pin.forwardKinematics(model, data, traj.q[k], traj.v[k], traj.a[k])
        pelvis_rot[k] = data.oMi[1].rotation
        for p, (at, _) in inertias.items():
            vj, aj, Y = data.v[at.joint], data.a[at.joint], spatial[p]
            f = data.oMi[at.joint].act(Y * aj + vj.cross(Y * vj))
            lin[p][k], ang[p][k] = f.linear, f.angular
            com[p][k] = data.oMi[at.joint].act(Y.lever)
        for name, at in frames.items():
            pose = data.oMi[at.joint] * at.placement
            origin[name][k] = pose.translation
            if name in rotation:
                rotation[name][k] = pose.rotation
    rates = {p: MomentumRate(inertias[p][1].mass, com[p], lin[p], ang[p]) for p in inertias}
    return ExoKinematics(rates, {k[6:]: v for k, v in origin.items() if k.startswith("point:")},
                         {k[3:]: v for k, v in origin.items() if k.startswith("if:")},
                         {k[3:]: v for k, v in rotation.items()}, pelvis_rot)


# ----------------------------------------------------------------------------- passive elements

@dataclass(frozen=True)
class ExoDevices:
    """The prototype's passive elements (Table 6 column O) and the misalignment regression."""

    hip: PassiveHipParameters
    beam: BeamParameters
    regression: MisalignmentModel
    beam_order: int  # polynomial order N of seed 001 eqs. (13)-(16)
    beam_deflection: str  # "regression" (eq. 22) or "kinematic" (rigid coupling)

    def __post_init__(self) -> None:
        if self.beam_deflection not in BEAM_DEFLECTIONS:
            raise ValueError(f"beam_deflection {self.beam_deflection!r}: expected one of {BEAM_DEFLECTIONS}")

    @staticmethod
    def prototype(beam_deflection: str) -> "ExoDevices":
        order = int(load("spinal_exo", ("beam",))["beam"]["polynomial_order"])
        return ExoDevices(PassiveHipParameters.prototype(), BeamParameters.prototype(), MisalignmentModel.table3(), order,
                          beam_deflection)


@dataclass(frozen=True)
class ExoState:
    """Per frame (T,): exo hip angle (eq. 23, both sides), connector deflection, clamp-connector
    distance, passive hip torque of one side (>= 0 resists flexion); for all beams together the
    connector's load on the beam ends in pelvis-module axes (N; x forward, z along the unloaded
    beams), their torque at the clamp (N m, positive = the trunk is pushed into extension,
    seed 001 Fig. 5) and their length to the connector (m)."""

    exo_hip: np.ndarray
    deflection: np.ndarray
    distance: np.ndarray
    hip_torque: np.ndarray
    beam_load_x: np.ndarray
    beam_load_z: np.ndarray
    beam_torque: np.ndarray
    beam_length: np.ndarray


def regression_angles(human: HumanModel, devices: ExoDevices, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(exo hip angle, connector deflection) at postures q (T, nq): eqs. (23), (22) with the
    middle-trunk flexion (the lumbar joint) and the hip flexion (sides equal)."""
    state = exo_state(devices.regression, q[:, human.idx_q["lumbar_flexion"]], q[:, human.idx_q["hip_flexion_r"]])
    return np.asarray(state.exo_hip), np.asarray(state.torso_connector)


def clamp_geometry(human: HumanModel, worn: WornExo, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Straight-line distance from the beam clamp (pelvis) to the connector (upper trunk), and
    the direction of that line from the unloaded beam axis (pelvis z) toward pelvis x: the
    connector deflection that rigid coupling alone would give."""
    model, data = human.model, human.model.createData()
    distance, deflection = np.empty(q.shape[0]), np.empty(q.shape[0])
    root, conn = worn.points["beam_root"], worn.points["connector"]
    for k in range(q.shape[0]):
        pin.forwardKinematics(model, data, q[k])
        clamp = data.oMi[root.joint] * root.placement
        rel = clamp.actInv((data.oMi[conn.joint] * conn.placement).translation)
        distance[k], deflection[k] = np.linalg.norm(rel), np.arctan2(rel[0], rel[2])
    return distance, deflection


def beam_end(human: HumanModel, worn: WornExo, devices: ExoDevices, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance and deflection of the beam end: the deflection from eq. (22) (`regression`,
    seed 001's state of the passive element) or from the rigid coupling (`kinematic`)."""
    distance, kinematic = clamp_geometry(human, worn, q)
    return distance, (regression_angles(human, devices, q)[1] if devices.beam_deflection == "regression" else kinematic)


def tip_normal_solution(l_x: float, l_y: float, devices: ExoDevices, time_s: float) -> tuple[BeamSolution, float, bool]:
    """The beams with their end at (l_x, l_y) loaded normal to the beam at its end.

    The connector rides on rollers along the beams (seed 001 3.2.2), which carry no force along
    the beam: the load is normal to the end tangent phi_tip. devices/beam.py's eq. (9),
    M = F [sin a (L_x - x) + cos a (L_y - y)], is the moment of a force F (-cos a, sin a), so the
    normal (-sin phi_tip, cos phi_tip) is a = pi/2 - phi_tip: a fixed point in a, found by
    iteration from a = pi/2 (phi_tip barely depends on a for a fixed end, so it converges in a
    few steps). Returns the solution, a, and whether the polynomial needed the elastica.
    """
    alpha, fallback = 0.5 * np.pi, False
    for _ in range(_TIP_ITERATIONS):
        sol = solve_polynomial(l_x, l_y, alpha, devices.beam, devices.beam_order)
        if not sol.converged:
            # The Newton stop test of devices/beam.py is relative per coefficient and can stall
            # on near-zero coefficients; the exact elastica agrees to ~1e-12 there.
            sol, fallback = solve_elastica(l_x, l_y, alpha, devices.beam), True
        if not sol.converged:
            raise ExoSolveError(time_s, f"beam end ({l_x:.4f}, {l_y:.4f}) m not solved: {sol.message}")
        new = 0.5 * np.pi - sol.tip_angle
        if abs(new - alpha) < _TIP_TOLERANCE:
            return sol, alpha, fallback
        alpha = new
    raise ExoSolveError(time_s, f"beam load direction did not settle (last change {abs(new - alpha):.2e} rad)")


@dataclass(frozen=True)
class BeamLoad:
    """Beam load, torque and length vs time: solved on a grid, C2 cubic splines in between
    (internal forces of the exo: the plates do not depend on them)."""

    load: CubicSpline  # (2,) per instant: x, z of the connector's load on the beams, pelvis axes
    torque: CubicSpline
    length: CubicSpline
    fallbacks: int  # grid points where the polynomial's Newton stalled and the elastica was used

    @staticmethod
    def fit(human: HumanModel, worn: WornExo, devices: ExoDevices, times: np.ndarray, q: np.ndarray) -> "BeamLoad":
        distance, deflection = beam_end(human, worn, devices, q)
        load, torque, length, fallbacks = np.empty((times.size, 2)), np.empty(times.size), np.empty(times.size), 0
        n = devices.beam.count
        for k, (d, th) in enumerate(zip(distance, deflection)):
            sol, alpha, fell_back = tip_normal_solution(*end_position(float(d), float(th)), devices, float(times[k]))
            # beam axes (x along the unloaded beam = pelvis z, y across = pelvis x)
            load[k] = n * sol.force * np.array([np.sin(alpha), -np.cos(alpha)])
            torque[k], length[k], fallbacks = n * sol.base_torque, sol.length, fallbacks + fell_back
        return BeamLoad(CubicSpline(times, load), CubicSpline(times, torque), CubicSpline(times, length), fallbacks)


def exo_state_at(human: HumanModel, worn: WornExo, devices: ExoDevices, beam: BeamLoad, t: np.ndarray,
                 q: np.ndarray) -> ExoState:
    exo_hip, _ = regression_angles(human, devices, q)
    distance, deflection = beam_end(human, worn, devices, q)
    load = beam.load(t)
    return ExoState(exo_hip, deflection, distance, hip_torque(exo_hip, devices.hip), load[:, 0], load[:, 1],
                    beam.torque(t), beam.length(t))


# ----------------------------------------------------------------------------- load path

def _at(force: np.ndarray, point: np.ndarray) -> Wrench:
    """A force applied at a point, as (force, moment about the origin)."""
    return force, np.cross(point, force)


def _couple(moment_y: np.ndarray) -> Wrench:
    return np.zeros((moment_y.size, 3)), moment_y[:, None] * _Y[None, :]


def _minus(a: Wrench, *others: Wrench) -> Wrench:
    return a[0] - sum(o[0] for o in others), a[1] - sum(o[1] for o in others)


def _moment_y(w: Wrench, point: np.ndarray) -> np.ndarray:
    return about_point(w[1], w[0], point)[:, 1]


@dataclass(frozen=True)
class ExoLoads:
    """Interface wrenches of the exo on the human (about the world origin) and the same in each
    interface's own frame (force: x normal, y shear; moment about the frame origin)."""

    on_human: dict[str, Wrench]
    local: dict[str, Wrench]


def interface_loads(kin: ExoKinematics, state: ExoState) -> ExoLoads:
    """Newton-Euler part by part (module docstring); `need` = momentum rate minus weight."""
    need = {p: r.external_wrench() for p, r in kin.rates.items()}
    pts = kin.points
    on_pelvis: list[Wrench] = []  # what the other parts exert on the pelvis module
    from_human: dict[str, Wrench] = {}
    for s in SIDES:
        hip, car = pts[f"hip_{s}"], pts[f"carriage_{s}"]
        arm = np.linalg.norm(car - hip, axis=1)
        normal = np.cross(_Y[None, :], (car - hip) / arm[:, None])  # in-plane normal to the bar
        # Carriage: the slider's couple is all that turns it (both its forces act at its origin).
        couple = _moment_y(need[f"carriage_{s}"], car)
        # Bar, moments about the hip: need = tau - N arm - couple, N the slider's normal force.
        n_force = (state.hip_torque - couple - _moment_y(need[f"bar_{s}"], hip)) / arm
        slider_force = n_force[:, None] * normal  # bar -> carriage
        hip_reaction = need[f"bar_{s}"][0] + slider_force  # pelvis module -> bar
        revolute_force = need[f"carriage_{s}"][0] - slider_force  # cuff -> carriage
        from_human[f"{s}_thigh"] = _minus(need[f"cuff_{s}"], _at(-revolute_force, car))
        on_pelvis += [_at(-hip_reaction, hip), _couple(-state.hip_torque)]
    conn = pts["connector"]
    rot = kin.pelvis_rotation  # pelvis module axes: x forward, z along the unloaded beams
    beam_force = -(state.beam_load_x[:, None] * rot[:, :, 0] + state.beam_load_z[:, None] * rot[:, :, 2])  # on the connector
    conn_couple = _moment_y(need["connector"], conn)  # the beam-end prismatics' couple
    plate_force = need["connector"][0] - beam_force  # plate -> connector (torso revolute)
    from_human["torso"] = _minus(need["plate"], _at(-plate_force, conn))
    on_pelvis += [_at(-beam_force, conn), _couple(-conn_couple)]
    from_human["pelvis"] = _minus(need["pelvis"], *on_pelvis)
    on_human = {name: (-from_human[name][0], -from_human[name][1]) for name in INTERFACES}
    local = {}
    for name, (f, m) in on_human.items():
        rot, origin = kin.interface_rotation[name], kin.interface_origin[name]
        local[name] = (np.einsum("kji,kj->ki", rot, f), np.einsum("kji,kj->ki", rot, about_point(m, f, origin)))
    return ExoLoads(on_human, local)
