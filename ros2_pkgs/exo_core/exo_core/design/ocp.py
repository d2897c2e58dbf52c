"""Seed 001's optimal-control problem (eqs. 24-33) on the planar chain, by direct collocation.

Scenarios (seed 001 section 4): H human alone; O with the prototype (Table 6 column O); PO
with the passive parameters p = (P, B, C, R, r) optimised within config bounds; DC = PO plus
hip motors under torque-rate control (eq. 28) and +3 kg on the pelvis module.

Transcription (our choices, stated): one grid over the three phases (bend, build-up, lift)
with the box schedule of reference.py instead of three phases joined by an impulse: the lab's
reference reaches the handles at rest (no grasp impact), so eq. (26) is not needed; the box
is a point mass at the grip point carrying `box_share` of its weight (in the build-up the box
rests, in the lift the hands carry m (g + a_grip)). Trapezoidal collocation of q, qd, the MTG
activations a (eq. 27 written with adot as the control and the excitation u = a + T_m adot
bounded to [0, 1]) and, in DC, the motor torque (eq. 28); the accelerations qdd are node
variables and the equations of motion (25) are imposed in inverse-dynamics form
M qdd + C = tau at every node. The feet are fixed (planar.py), so the foot contact needs no
force variables; the exo is welded (rigid coupling, seed 001 section 3.3) and its device
loads are distributed to the three interfaces by the static equilibrium of its massless
parts (`_interfaces` below). MTGs act at hip, knee (both sides lumped: 2 x) and lumbar; the
ankle, thoracic, neck, shoulder and elbow have ideal torque actuators costed like active MTG
torque against a reference torque (config). Solver: IPOPT (MUMPS) through CasADi's Opti.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import casadi as ca
import numpy as np

from exo_core import config
from exo_core.design.planar import GRAVITY, PlanarChain, build_chain, dynamics, kinematics
from exo_core.design.reference import Reference
from exo_core.design.symbolic import (BeamShape, HipDesign, beam_bending_stiffness, e_squared, mtg_output,
                                      passive_hip_torque, regression)
from exo_core.devices.beam import BeamParameters
from exo_core.devices.misalignment import MisalignmentModel
from exo_core.devices.mtg import MTGParameters, joint_damping, load_mtgs
from exo_core.devices.passive_hip import PassiveHipParameters
from exo_core.subject import Subject

SCENARIOS: tuple[str, ...] = ("H", "O", "PO", "DC")
DESIGN: tuple[str, ...] = ("pretension", "lever_arm", "roller_distance", "profile_radius", "beam_radius")
# Scaling of the design variables inside the NLP (unit of each decision variable).
_DESIGN_UNIT = {"pretension": 0.01, "lever_arm": 1e-3, "roller_distance": 1e-3, "profile_radius": 1e-3, "beam_radius": 1e-3}
MTG_JOINTS: tuple[tuple[str, int, float], ...] = (("hip", 2, 2.0), ("knee", 1, 2.0), ("lumbar", 3, 1.0))  # (joint, q index, sides)
RESIDUAL_JOINTS: tuple[int, ...] = (0, 4, 5, 6, 7)  # ankle, thoracic, neck, shoulder, elbow
INTERFACE_NAMES: tuple[str, ...] = ("pelvis", "thigh", "torso")
PH_COUNT = 2  # one passive hip element per side (seed 001 section 3.2.1)


TRANSCRIPTIONS: tuple[str, ...] = ("trapezoidal", "hermite_simpson")


def _collocation(x, xd, t: np.ndarray, hermite_simpson: bool) -> list:
    """Defects of x' = xd on the grid t: trapezoidal between consecutive points, or separated
    Hermite-Simpson on intervals [t_2i, t_2i+2] with the midpoint t_2i+1."""
    if not hermite_simpson:
        h = float(t[1] - t[0])
        return [x[:, 1:] - x[:, :-1] - 0.5 * h * (xd[:, 1:] + xd[:, :-1])]
    h = float(t[2] - t[0])
    k, m, k1 = slice(0, -2, 2), slice(1, -1, 2), slice(2, None, 2)
    return [x[:, m] - 0.5 * (x[:, k] + x[:, k1]) - h / 8.0 * (xd[:, k] - xd[:, k1]),
            x[:, k1] - x[:, k] - h / 6.0 * (xd[:, k] + 4.0 * xd[:, m] + xd[:, k1])]


def _quadrature(t: np.ndarray, hermite_simpson: bool) -> np.ndarray:
    """Weights of the integral over the grid: trapezoid, or Simpson on the HS intervals."""
    w = np.zeros(t.size)
    if hermite_simpson:
        h = float(t[2] - t[0])
        w[0:-2:2] += h / 6.0
        w[1:-1:2] += 4.0 * h / 6.0
        w[2::2] += h / 6.0
    else:
        h = float(t[1] - t[0])
        w[:] = h
        w[[0, -1]] *= 0.5
    return w


class DesignSetupError(ValueError):
    """A scenario or subject the study cannot set up; says which and why."""

    def __init__(self, item: str, problem: str) -> None:
        super().__init__(f"{item}: {problem}")
        self.item, self.problem = item, problem


@dataclass(frozen=True)
class DesignSettings:
    bounds: dict[str, tuple[float, float]]
    roller_clearance: float
    fabricable_e_min: float
    dc_added_mass: float
    motor_torque_max: float
    activation_time: float
    residual_torque_ref: float
    weights: dict[str, float]
    nodes: int
    contact_limits: dict[str, dict[str, float]]
    alpha_max: float
    eta: float
    beam_deflection: str  # "kinematic" (rigid coupling) or "regression" (eq. 22)
    # "seed001": the problem above. "torque_peer": the H problem a second toolchain (OpenSim
    # Moco, peers/moco_design.py) expresses exactly: an ideal torque actuator at every joint
    # (tau = residual_torque_ref * u, costed as the residuals; no MTGs, so no activation or
    # passive terms), tracking as the time integral (trapezoid / T), rest at both ends (qd = 0)
    # with the end accelerations free, and no jerk term (Moco has none of these three).
    variant: str = "seed001"

    @classmethod
    def load(cls) -> "DesignSettings":
        raw = config.load("spinal_exo", ("design", "contact_limits", "passive_hip"))
        d = raw["design"]
        return cls({k: (float(v[0]), float(v[1])) for k, v in d["bounds"].items()}, float(d["roller_clearance"]),
                   float(d["fabricable_e_min"]), float(d["dc_added_mass"]), float(d["motor_torque_max"]),
                   float(d["activation_time"]), float(d["residual_torque_ref"]),
                   {k: float(v) for k, v in d["weights"].items()}, int(d["nodes"]),
                   {k: {"normal": float(v["normal"]), "shear": float(v["shear"])}
                    for k, v in raw["contact_limits"].items() if isinstance(v, dict)},
                   float(raw["passive_hip"]["alpha_max"]), float(raw.get("joint_damping_eta", 0.1)),
                   str(d["beam_deflection"]))


def prototype_design() -> dict[str, float]:
    """Table 6 column O as config/spinal_exo.yaml holds it (SI; P as a fraction)."""
    ph, beam = PassiveHipParameters.prototype(), BeamParameters.prototype()
    return {"pretension": ph.pretension, "lever_arm": ph.lever_arm, "roller_distance": ph.roller_distance,
            "profile_radius": ph.profile_radius, "beam_radius": beam.radius}


# ----------------------------------------------------------------------------- node model

@dataclass
class NodeModel:
    """Everything evaluated at one node, as one CasADi Function (mapped over the grid)."""

    function: ca.Function
    outputs: tuple[str, ...]


def _cross(a, b):
    """Moment about +y of force b (x, z) at arm a (x, z): M_y = a_z b_x - a_x b_z."""
    return a[1] * b[0] - a[0] * b[1]


def _axes(pitch):
    """Body x and z axes in the world (x, z) for a body pitched by `pitch` about +y."""
    return ca.vertcat(ca.cos(pitch), -ca.sin(pitch)), ca.vertcat(ca.sin(pitch), ca.cos(pitch))


THIGH_PARTS = ("exo_hip", "exo_thigh_slider", "exo_thigh_cuff")  # thigh bar, slider carriage, cuff (planar.py)
TORSO_PARTS = ("exo_beam_transverse", "exo_torso_cuff")  # torso connector, torso plate


def _unit_y_moment(a):
    """The (x, z) direction n with _cross(a, n) = 1 for a unit vector a: a turned by -90 deg."""
    return ca.vertcat(a[1], -a[0])


def _part_loads(chain: PlanarChain, kin, q, qd, qdd) -> dict[str, tuple]:
    """Per exo part: (COM, d'Alembert force m (g - a_com), moment -I_yy phidd): its weight and
    inertia as loads, so the statics below give the exo's dynamic equilibrium."""
    out = {}
    for name, (body, mass, com, iyy) in chain.exo_parts.items():
        c = kin.point(body, com)
        jac = ca.jacobian(c, q)
        acc = jac @ qdd + ca.jacobian(jac @ qd, q) @ qd
        phidd = ca.jacobian(kin.pitch[body], q) @ qdd
        out[name] = (c, mass * (ca.vertcat(0.0, -GRAVITY) - acc), -iyy * phidd)
    return out


def _moment_about(point, parts: dict[str, tuple], names) -> ca.SX:
    return sum(_cross(parts[n][0] - point, parts[n][1]) + parts[n][2] for n in names if n in parts)


def _force_of(parts: dict[str, tuple], names) -> ca.SX:
    return sum((parts[n][1] for n in names if n in parts), ca.SX.zeros(2))


def _interfaces(chain: PlanarChain, kin, hip_exo_torque, beam_force, beam_alpha, parts: dict[str, tuple]):
    """Human-on-exo wrenches (force (x, z), moment about +y at the interface point) at the
    pelvis, thigh and torso interfaces, from the equilibrium of the exo's parts along the exo's
    own joints (models/spinal.py; the live estimator's lift/coupling.py solves the same exo):

    - thigh: the cuff turns freely on the slider carriage (no moment about the cuff joint), the
      carriage slides freely along the thigh bar (no force along the bar), the bar turns about
      the hip axis against the passive hip element (`hip_exo_torque`, on the bar);
    - torso: the connector slides freely on the pelvis module in both directions except for the
      beams' load (`beam_force` along eq. (9)'s alpha in pelvis-module axes, (-sin a, cos a) in
      (x, z)), the plate turns freely on the connector;
    - pelvis module: what closes the whole exo.

    `parts` (from `_part_loads`) adds each part's weight and inertia; empty: massless parts."""
    r_h = kin.origin["pelvis"]  # hip joint = exo hip axis
    r_t, r_p, r_o = (kin.named(n) for n in ("thigh_interface", "pelvis_interface", "torso_interface"))
    r_cuff, r_conn = kin.named("thigh_cuff_joint"), kin.named("beam_end")
    bar = r_cuff - r_h
    length = ca.norm_2(bar)
    e_bar = bar / length
    # thigh: force along the bar from the slider condition, across it from the moment about the hip
    along = -ca.dot(_force_of(parts, THIGH_PARTS[1:]), e_bar)
    cuff_moment = _moment_about(r_cuff, parts, THIGH_PARTS[2:])  # of the cuff's own loads about its joint
    # about the hip: cross(r_cuff - r_h, F) + [loads on the bar, carriage, cuff] - cuff_moment + torque = 0
    across = -(hip_exo_torque + _moment_about(r_h, parts, THIGH_PARTS) - cuff_moment) / length
    f_t = along * e_bar + across * _unit_y_moment(e_bar)
    m_t = -_cross(r_t - r_cuff, f_t) - cuff_moment
    # torso: the connector and plate in force balance with the beams; the plate's joint free
    x_p, z_p = _axes(kin.pitch["pelvis"])
    f_beams = beam_force * (-ca.sin(beam_alpha) * x_p + ca.cos(beam_alpha) * z_p)  # beams on the connector
    f_o = -(f_beams + _force_of(parts, TORSO_PARTS))
    m_o = -_cross(r_o - r_conn, f_o) - _moment_about(r_conn, parts, TORSO_PARTS[1:])
    # pelvis module: the whole exo in equilibrium (element and beam loads are internal)
    everything = tuple(parts)
    f_p = -(f_t + f_o + _force_of(parts, everything))
    m_p = -(m_t + _cross(r_t - r_p, f_t) + m_o + _cross(r_o - r_p, f_o) + _moment_about(r_p, parts, everything))
    return {"pelvis": (r_p, f_p, m_p, "pelvis"), "thigh": (r_t, f_t, m_t, "thigh"),
            "torso": (r_o, f_o, m_o, "trunk_upper")}


def _on_human(kin, q, wrenches) -> ca.SX:
    """Generalised forces of the exo on the human: minus each human-on-exo wrench at its point."""
    return sum(ca.jacobian(r, q).T @ (-f) + ca.jacobian(kin.pitch[body], q).T @ (-m) for r, f, m, body in wrenches.values())


def _reported(kin, wrenches):
    """Interface normal (segment x) and shear (segment z) of the human on the exo, and the pelvis
    moment about the pelvis interface point."""
    out = {}
    for name, (_, f, _, body) in wrenches.items():
        x, z = _axes(kin.pitch[body])
        out[f"{name}_normal"] = ca.dot(f, x)
        out[f"{name}_shear"] = ca.dot(f, z)
    out["pelvis_moment"] = wrenches["pelvis"][2]
    return out


def exo_angles(kin, q, beam_deflection: str):
    """(exo hip angle theta_H^E by eq. 23, beam deflection theta_T^E, clamp-connector length)
    at coordinates q: the deflection from eq. (22) or from the clamp-connector line."""
    th_reg, th_hip = regression(MisalignmentModel.table3(), q[3], q[2])
    rel = kin.named("beam_end") - kin.named("beam_clamp")
    x_p, z_p = _axes(kin.pitch["pelvis"])
    th_kin = ca.atan2(ca.dot(rel, x_p), ca.dot(rel, z_p))
    return th_hip, (th_kin if beam_deflection == "kinematic" else th_reg), ca.norm_2(rel)


def _residual_joints(settings: DesignSettings, n: int) -> tuple[int, ...]:
    return tuple(range(n)) if settings.variant == "torque_peer" else RESIDUAL_JOINTS


def _muscles(q, qd, act, mtgs: dict[str, MTGParameters], settings: DesignSettings):
    """MTG joint torques (eq. 2) into a generalised-force vector, the joint moments, and the
    weighted normalised active and passive squares of eq. (33)."""
    tau = ca.SX.zeros(q.shape[0])
    active, passive, moments = 0, 0, {}
    if settings.variant == "torque_peer":
        return tau, {joint: 0 * q[0] for joint, _, _ in MTG_JOINTS}, active, passive
    for k, (joint, iq, sides) in enumerate(MTG_JOINTS):
        fl, ex = mtgs[f"{joint}_flexion_mtg"], mtgs[f"{joint}_extension_mtg"]
        o_fl = mtg_output(fl, act[2 * k], q[iq], qd[iq])
        o_ex = mtg_output(ex, act[2 * k + 1], q[iq], qd[iq])
        moments[joint] = sides * (o_fl.torque(fl) - o_ex.torque(ex) - joint_damping(fl, ex, settings.eta) * qd[iq])
        tau[iq] += moments[joint]
        wj = settings.weights["lumbar"] if joint == "lumbar" else 1.0
        active += wj**2 * (o_fl.active**2 + o_ex.active**2)
        passive += wj**2 * (o_fl.passive**2 + o_ex.passive**2)
    return tau, moments, active, passive


def _exoskeleton(chain: PlanarChain, kin, q, qd, qdd, p, motor, scenario: str, settings: DesignSettings,
                 shape: BeamShape):
    """Generalised forces of the exo's devices on the human and the reported exo quantities.
    The parts' masses ride in the chain (planar.py), so the generalised forces come from the
    massless statics (device loads alone); the reported interface forces add the parts' weight
    and inertia along the exo's own load path (what the human's skin feels at each interface)."""
    design = {name: p[i] for i, name in enumerate(DESIGN)}
    ph = PassiveHipParameters.prototype()
    hd = HipDesign(design["pretension"], design["lever_arm"], design["roller_distance"], design["profile_radius"],
                   ph.stiffness, ph.spring_travel)
    th_h, th_t, length = exo_angles(kin, q, settings.beam_deflection)
    hip_exo = PH_COUNT * passive_hip_torque(th_h, hd) + (motor if scenario == "DC" else 0)
    beam = BeamParameters.prototype()
    force_fn, moment_fn, alpha_fn = shape.functions()
    ei = beam_bending_stiffness(beam.youngs_modulus, design["beam_radius"]) * beam.count
    force, alpha = ei * force_fn(th_t) / length**2, alpha_fn(th_t)
    tau = _on_human(kin, q, _interfaces(chain, kin, hip_exo, force, alpha, {}))
    out = _reported(kin, _interfaces(chain, kin, hip_exo, force, alpha, _part_loads(chain, kin, q, qd, qdd)))
    out.update({"exo_hip_angle": th_h, "beam_deflection": th_t, "hip_exo_torque": hip_exo,
                "beam_torque": ei * moment_fn(th_t) / length})
    return tau, out


def _lagrange(scenario: str, w: dict[str, float], active, passive, res, adot, pelvis_moment, motor, motor_rate):
    """phi of eq. (33) with the terms section 4.1 gives each scenario."""
    if scenario == "H":
        # H's objective is only eq. 33's third term; its MTG co-contraction and residuals are
        # then undetermined, so we add 1 % of the active-torque term (our regularisation)
        cost = 0.01 * w["c_a"] * (active + ca.sumsqr(res))
    else:
        cost = w["c_a"] * (active + ca.sumsqr(res)) + w["c_p"] * passive
    cost += w["c_alpha"] * ca.sumsqr(adot)
    if scenario in ("PO", "DC"):
        cost += w["c_m"] * pelvis_moment**2
    if scenario == "DC":
        cost += w["c_t"] * motor**2 + w["c_u"] * motor_rate**2
    return cost


def node_model(chain: PlanarChain, scenario: str, settings: DesignSettings, mtgs: dict[str, MTGParameters],
               box_mass: float, shape: BeamShape | None) -> NodeModel:
    n = chain.nq
    q, qd, qdd = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("qdd", n)
    act, adot = ca.SX.sym("a", 2 * len(MTG_JOINTS)), ca.SX.sym("adot", 2 * len(MTG_JOINTS))
    joints = _residual_joints(settings, n)
    res = ca.SX.sym("res", len(joints))
    motor, motor_rate = ca.SX.sym("tm"), ca.SX.sym("tmdot")
    share = ca.SX.sym("share")
    p = ca.SX.sym("p", len(DESIGN))
    kin = kinematics(chain, q)
    # box: point mass at the grip, share of its weight (build-up), full dynamics (lift)
    jg = ca.jacobian(kin.named("grip"), q)
    a_grip = jg @ qdd + ca.jacobian(jg @ qd, q) @ qd
    f_box = -share * box_mass * (a_grip + ca.vertcat(0.0, GRAVITY))
    tau, moments, active, passive = _muscles(q, qd, act, mtgs, settings)
    tau[list(joints)] += settings.residual_torque_ref * res
    if settings.variant == "torque_peer":
        moments = {joint: settings.residual_torque_ref * res[joints.index(iq)] for joint, iq, _ in MTG_JOINTS}
    outputs = {"lumbar_moment": moments["lumbar"], "hip_moment": moments["hip"], "knee_moment": moments["knee"]}
    zero = 0 * q[0]
    pelvis_moment = zero
    if scenario != "H":
        tau_exo, exo_out = _exoskeleton(chain, kin, q, qd, qdd, p, motor, scenario, settings, shape)
        tau += tau_exo
        outputs.update(exo_out)
        pelvis_moment = exo_out["pelvis_moment"]
    else:
        outputs.update({"hip_exo_torque": zero, "beam_torque": zero})
    outputs["excitation"] = act + settings.activation_time * adot
    outputs["activation"] = act
    outputs["residual"] = (dynamics(chain).inverse(q, qd, qdd) - jg.T @ f_box - tau) / settings.residual_torque_ref
    outputs["cost"] = _lagrange(scenario, settings.weights, active, passive, res, adot, pelvis_moment, motor, motor_rate)
    names = tuple(outputs)
    fn = ca.Function("node", [q, qd, qdd, act, adot, res, motor, motor_rate, share, p], [outputs[k] for k in names],
                     ["q", "qd", "qdd", "a", "adot", "res", "tm", "tmdot", "share", "p"], list(names))
    return NodeModel(fn, names)


# ----------------------------------------------------------------------------- problem & result

@dataclass
class SolveStats:
    status: str
    success: bool
    iterations: int
    seconds: float
    objective: float
    nlp_variables: int
    nlp_constraints: int


@dataclass
class DesignResult:
    """A solved (or failed: `stats.success` False) scenario; arrays are (N,) or (N, k)."""

    scenario: str
    subject_id: str
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    q_ref: np.ndarray
    activation: np.ndarray
    motor: np.ndarray
    design: dict[str, float]
    series: dict[str, np.ndarray]
    objective_terms: dict[str, float]
    violations: dict[str, float]
    stats: SolveStats
    bounds: dict[str, tuple[float, float]] = field(default_factory=dict)

    @property
    def tracking_error_deg(self) -> float:
        return float(np.degrees(np.mean(np.abs(self.q - self.q_ref))))


Progress = Callable[[int, float, float], None]  # (iteration, objective, infeasibility)


class DesignProblem:
    """One scenario for one subject: build the NLP, solve it, return a DesignResult."""

    def __init__(self, subject: Subject, scenario: str, reference: Reference, settings: DesignSettings | None = None,
                 warm: DesignResult | None = None, transcription: str = "trapezoidal") -> None:
        if scenario not in SCENARIOS:
            raise DesignSetupError("scenario", f"unknown {scenario!r}; known: {', '.join(SCENARIOS)}")
        if transcription not in TRANSCRIPTIONS:
            raise DesignSetupError("transcription", f"unknown {transcription!r}; known: {', '.join(TRANSCRIPTIONS)}")
        if transcription == "hermite_simpson" and reference.t.size % 2 == 0:
            raise DesignSetupError("reference", "Hermite-Simpson needs nodes and midpoints: an odd number of grid points")
        self.transcription = transcription
        self.subject, self.scenario, self.ref = subject, scenario, reference
        self.settings = settings or DesignSettings.load()
        variant = self.settings.variant
        if variant not in ("seed001", "torque_peer") or (variant == "torque_peer" and scenario != "H"):
            raise DesignSetupError("variant", f"{variant!r} with scenario {scenario}: the torque peer is H only")
        self.warm = warm
        chain = build_chain(subject, exo=scenario != "H")
        if scenario == "DC":
            chain = chain.with_extra_mass("pelvis", self.settings.dc_added_mass)
        self.chain = chain
        self.mtgs = load_mtgs()
        self.shape = BeamShape.solve(int(config.load("spinal_exo", ("beam",))["beam"]["polynomial_order"])) \
            if scenario != "H" else None
        self.node = node_model(chain, scenario, self.settings, self.mtgs, reference.box_mass, self.shape)

    def _design_vars(self, opti: ca.Opti):
        proto = prototype_design()
        if self.scenario in ("PO", "DC"):
            scaled = opti.variable(len(DESIGN))
            p = ca.vertcat(*[scaled[i] * _DESIGN_UNIT[n] for i, n in enumerate(DESIGN)])
            for i, n in enumerate(DESIGN):
                lo, hi = self.settings.bounds[n]
                opti.subject_to(opti.bounded(lo / _DESIGN_UNIT[n], scaled[i], hi / _DESIGN_UNIT[n]))
                start = self.warm.design[n] if self.warm and self.warm.design else proto[n]
                opti.set_initial(scaled[i], start / _DESIGN_UNIT[n])
            self._fabricable(opti, p)
            return p, scaled
        return ca.DM([proto[n] for n in DESIGN]), None

    def _fabricable(self, opti: ca.Opti, p) -> None:
        """Eq. (8) E > 0 on [0, alpha_max] (with a margin) and C > B (passive_hip.py)."""
        s = self.settings
        hd = HipDesign(p[0], p[1], p[2], p[3], 1.0, 1.0)
        opti.subject_to(p[2] - p[1] >= s.roller_clearance)
        for alpha in np.linspace(0.0, s.alpha_max, 25)[1:]:
            opti.subject_to(e_squared(alpha, hd) * 1e6 >= (s.fabricable_e_min ** 2) * 1e6)

    def solve(self, progress: Progress | None = None, max_iter: int = 600, print_level: int = 0) -> DesignResult:
        s, ref, n = self.settings, self.ref, self.chain.nq
        P = ref.t.size  # grid points: the nodes (trapezoidal) or nodes and interval midpoints (Hermite-Simpson)
        hs = self.transcription == "hermite_simpson"
        nodes = np.arange(0, P, 2) if hs else np.arange(P)
        nm = 2 * len(MTG_JOINTS)
        opti = ca.Opti()
        Q, QD, QDD = opti.variable(n, P), opti.variable(n, P), opti.variable(n, P)
        A, AD = opti.variable(nm, P), opti.variable(nm, P)
        R = opti.variable(len(_residual_joints(s, n)), P)
        dc = self.scenario == "DC"
        TM = opti.variable(1, P) if dc else ca.DM.zeros(1, P)
        TMD = opti.variable(1, P) if dc else ca.DM.zeros(1, P)
        p, p_scaled = self._design_vars(opti)
        node = self.node.function.map(P)
        out = node(q=Q, qd=QD, qdd=QDD, a=A, adot=AD, res=R, tm=TM, tmdot=TMD, share=ca.DM(ref.box_share).T,
                   p=ca.repmat(p, 1, P))
        # equations of motion (25) at every grid point, collocation of the states
        opti.subject_to(ca.vec(out["residual"]) == 0)
        pairs = [(Q, QD), (QD, QDD), (A, AD)] + ([(TM, TMD)] if dc else [])
        for x, xd in pairs:
            for c in _collocation(x, xd, ref.t, hs):
                opti.subject_to(ca.vec(c) == 0)
        # the lift starts and ends standing at rest (seed 001 section 4: upright at both ends),
        # joined to quiet standing without a jump in acceleration (a step in qdd is no motion a
        # body makes; replayed through the live estimator it rings in the slope accelerations)
        peer = s.variant == "torque_peer"
        for end in (0, -1):
            opti.subject_to(QD[:, end] == 0)
            if not peer:
                opti.subject_to(QDD[:, end] == 0)
        if dc:
            opti.subject_to(opti.bounded(-s.motor_torque_max / 10, ca.vec(TM) / 10, s.motor_torque_max / 10))
        opti.subject_to(opti.bounded(0.0, ca.vec(A), 1.0))
        opti.subject_to(opti.bounded(0.0, ca.vec(out["excitation"]), 1.0))
        if self.scenario != "H":
            for name in INTERFACE_NAMES:
                lim = s.contact_limits[name]
                for comp in ("normal", "shear"):
                    opti.subject_to(opti.bounded(-lim[comp] / 100, ca.vec(out[f"{name}_{comp}"]) / 100, lim[comp] / 100))
        # objective (24) with (33): tracking at the nodes + the Lagrange term by quadrature
        w_track = s.weights["tracking_rotational"] / nodes.size
        tracking = w_track * ca.sumsqr(Q[:, nodes] - ca.DM(ref.q[nodes].T))
        if peer:
            tracking = s.weights["tracking_rotational"] * ca.dot(ca.sum1((Q - ca.DM(ref.q.T)) ** 2).T,
                                                                 ca.DM(_quadrature(ref.t, hs))) / ref.duration
        lagrange = ca.dot(ca.vec(out["cost"]), ca.DM(_quadrature(ref.t, hs))) / ref.duration
        # jerk regularisation (ours): node accelerations enter the trapezoidal defects only through
        # neighbour averages, so an alternating qdd pattern would cost nothing without it
        c_jerk = 0.0 if peer else s.weights["c_jerk"]
        jerk = c_jerk * ca.sumsqr(ca.diff(QDD, 1, 1)) / float(ref.t[1] - ref.t[0]) / ref.duration
        opti.minimize(tracking + lagrange + jerk)
        self._initial(opti, Q, QD, QDD, A)
        opti.solver("ipopt", {"print_time": False, "expand": True}, {"max_iter": max_iter, "print_level": print_level,
                                                                     "sb": "yes", "tol": 1e-8, "acceptable_tol": 1e-6,
                                                                     "mu_strategy": "adaptive"})
        if progress is not None:
            opti.callback(lambda it: progress(it, float(opti.debug.value(opti.f)), 0.0))
        start = time.perf_counter()
        try:
            sol = opti.solve()
            value, success = sol.value, True
        except RuntimeError:
            value, success = opti.debug.value, False
        seconds = time.perf_counter() - start
        stats = opti.stats()
        st = SolveStats(stats["return_status"], success and stats.get("success", True), int(stats.get("iter_count", -1)),
                        seconds, float(value(opti.f)), int(opti.nx), int(opti.ng))
        return self._result(value, Q, QD, QDD, A, TM, p, out, tracking, lagrange, jerk, st, opti)

    def _initial(self, opti, Q, QD, QDD, A) -> None:
        ref = self.ref
        h = float(ref.t[1] - ref.t[0])
        if self.warm is not None:
            opti.set_initial(Q, self.warm.q.T)
            opti.set_initial(QD, self.warm.qd.T)
            opti.set_initial(QDD, self.warm.qdd.T)
            opti.set_initial(A, self.warm.activation.T)
            return
        qd = np.gradient(ref.q, h, axis=0)
        opti.set_initial(Q, ref.q.T)
        opti.set_initial(QD, qd.T)
        opti.set_initial(QDD, np.gradient(qd, h, axis=0).T)
        opti.set_initial(A, 0.05)

    def _result(self, value, Q, QD, QDD, A, TM, p, out, tracking, lagrange, jerk, stats: SolveStats, opti) -> DesignResult:
        series = {k: np.asarray(value(out[k])).T.squeeze() for k in self.node.outputs
                  if k not in ("residual", "cost")}
        residual = np.asarray(value(out["residual"])) * self.settings.residual_torque_ref
        violations = {"equations_of_motion_Nm": float(np.abs(residual).max())}
        if self.scenario != "H":
            for name in INTERFACE_NAMES:
                for comp in ("normal", "shear"):
                    lim = self.settings.contact_limits[name][comp]
                    violations[f"{name}_{comp}_N"] = float(max(0.0, np.abs(series[f"{name}_{comp}"]).max() - lim))
        exc = series["excitation"]
        violations["excitation"] = float(max(0.0, -exc.min(), exc.max() - 1.0))
        pv = np.asarray(value(p)).ravel()
        design = {n: float(pv[i]) for i, n in enumerate(DESIGN)} if self.scenario != "H" else {}
        bounds = {n: self.settings.bounds[n] for n in DESIGN} if self.scenario in ("PO", "DC") else {}
        return DesignResult(self.scenario, self.subject.id, self.ref.t, np.asarray(value(Q)).T, np.asarray(value(QD)).T,
                            np.asarray(value(QDD)).T, self.ref.q, np.asarray(value(A)).T,
                            np.asarray(value(TM)).ravel(), design, series,
                            {"tracking": float(value(tracking)), "lagrange": float(value(lagrange)),
                             "jerk": float(value(jerk))},
                            violations, stats, bounds)
