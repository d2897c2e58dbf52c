"""The spinal-lift scenario (seed 001): stoop-lift a 10 kg box from a 0.3 m pedestal.

The motion (lift_motion.py) is prescribed: static calibration standing, quiet standing, the
three phases of seed 001 section 4 (bend to the box; build the hand force up to the box weight;
lift-off to upright with the box), standing with the box. With the exoskeleton (prototype,
Table 6 column O) worn, its parts ride rigidly on the segments and its passive elements load
them (lift_exo.py); the 6.7 kg are carried by the human, the exo does not touch the floor.

Plates and handle forces close Newton-Euler by construction, in every frame:
  box:  pedestal (`box` plate) + hands + weight = box momentum rate (the box rests until
        lift-off, then the pedestal carries nothing);
  feet: the `feet` plate is what closes human (+ exo parts, + payload) with the hands' reaction.
The net joint moments (truth) come from inverse dynamics with every external load on the
human: both feet (the plate's wrench split evenly, each half about its own foot), the hands,
the exo interfaces and the payload. The same motion without the exo gives the reference for
the moment reductions (seed 001 Table 5 compares with-exo and human-only simulations).

Hidden effects (lab/effects.py) modelled here: `payload` (mass on the upper trunk) and
`inertia` (the bend and lift phases run this many times faster); the others belong to the
chairless chair and are refused.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pinocchio as pin

from exo_core import config
from exo_core.lab.effects import Effects, EffectError
from exo_core.lab.equilibrium import MomentumRate, about_point, human_momentum_rate, net_joint_moments
from exo_core.lab.lift_exo import (Attachment, BeamLoad, ExoDevices, ExoKinematics, ExoLoads, ExoState, WornExo, exo_kinematics,
                                   exo_state_at, interface_loads, rider_kinematics, wear)
from exo_core.lab.lift_motion import BoxLoads, GraspStyle, LiftMotion, LiftPosture, box_loads, grasp_posture
from exo_core.lab.posture import KinematicTrajectory
from exo_core.lab.settings import LabSettings, lab_settings
from exo_core.lab.timeline import sequential
from exo_core.models.human import SIDES, HumanModel, build_human
from exo_core.models.spinal import INTERFACES, build_spinal
from exo_core.subject import BUILTIN_SUBJECTS, Subject

SCENARIO = "spinal_lift"
LIFT_EFFECTS: tuple[str, ...] = ("payload", "inertia")
MOVING_PHASES: tuple[str, ...] = ("bend", "build_up", "lift")  # seed 001's three phases
Wrench = tuple[np.ndarray, np.ndarray]
_Y_SIGN = {"r": -1.0, "l": 1.0}  # world y of the subject's right / left side


class LiftSpecError(ValueError):
    """A lift trial that cannot be run as asked (condition, effect, duration)."""

    def __init__(self, item: str, problem: str) -> None:
        super().__init__(f"{SCENARIO} {item}: {problem}")
        self.item, self.problem = item, problem


# ----------------------------------------------------------------------------- settings

@dataclass(frozen=True)
class BoxSpec:
    mass: float
    pedestal_height: float
    depth: float
    height: float
    gap_ahead_of_toes: float


@dataclass(frozen=True)
class LiftCondition:
    name: str
    knee: float  # rad at the grasp
    lumbar_share: float
    thoracic_share: float


@dataclass(frozen=True)
class SubjectStyle:
    knee_factor: float = 1.0
    lumbar_factor: float = 1.0


@dataclass(frozen=True)
class LiftSettings:
    default_subject: str
    default_condition: str
    box: BoxSpec
    phases: dict[str, float]
    conditions: dict[str, LiftCondition]
    reach: float
    balance_x: float
    neck_share: float
    styles: dict[tuple[str, str], SubjectStyle]  # (subject id, condition)
    carry_shoulder: float
    carry_elbow: float
    feet_plate: np.ndarray
    encoder_names: tuple[str, ...]
    slider_resolution: float
    payload_location: np.ndarray
    beam_deflection: str  # lift_exo.BEAM_DEFLECTIONS
    beam_grid_hz: float


@lru_cache(maxsize=1)
def lift_settings() -> LiftSettings:
    raw = config.load("lab_lift", required=("box", "phases", "conditions", "carry", "feet_plate", "encoders", "beam_deflection",
                                                "beam_grid_hz"))
    rad = np.radians
    return LiftSettings(
        default_subject=str(raw["default_subject"]), default_condition=str(raw["default_condition"]),
        box=BoxSpec(**{k: float(v) for k, v in raw["box"].items()}),
        phases={k: float(v) for k, v in raw["phases"].items()},
        conditions={n: LiftCondition(n, rad(float(c["knee_deg"])), float(c["lumbar_share"]), float(c["thoracic_share"]))
                    for n, c in raw["conditions"].items()},
        reach=float(raw["reach"]), balance_x=float(raw["balance_x"]), neck_share=float(raw["neck_share"]),
        styles={(sid, cond): SubjectStyle(**{k: float(v) for k, v in st.items()})
                for sid, per_condition in raw.get("subject_style", {}).items() for cond, st in per_condition.items()},
        carry_shoulder=rad(float(raw["carry"]["shoulder_deg"])), carry_elbow=rad(float(raw["carry"]["elbow_deg"])),
        feet_plate=np.asarray(raw["feet_plate"], float),
        encoder_names=tuple(raw["encoders"]["names"]), slider_resolution=float(raw["encoders"]["slider_resolution_m"]),
        payload_location=np.asarray(raw["payload_on_trunk_upper"], float),
        beam_deflection=str(raw["beam_deflection"]), beam_grid_hz=float(raw["beam_grid_hz"]),
    )


@dataclass(frozen=True)
class LiftTrialSpec:
    condition: str
    subject: Subject
    effects: Effects = Effects()
    seed: int = 0
    exo: bool = True  # wear the spinal exoskeleton
    duration: float | None = None  # s; None = the phases' sum, longer = more standing with the box


# ----------------------------------------------------------------------------- one trial

@dataclass(frozen=True)
class LiftFrames:
    """What the simulation applied at instants t (T,). Plate wrenches about the plate origins;
    the handle force about the world origin; `exo_*` None without the exoskeleton."""

    t: np.ndarray
    traj: KinematicTrajectory
    human_rate: MomentumRate
    box: BoxLoads
    plates: dict[str, Wrench]
    handle: Wrench
    exo_kin: ExoKinematics | None
    exo_state: ExoState | None
    exo_loads: ExoLoads | None
    payload_load: Wrench  # payload on the human (about the origin), zero without the effect


def _check_effects(effects: Effects) -> None:
    for name in effects.active():
        if name not in LIFT_EFFECTS:
            raise EffectError(f"{name}={getattr(effects, name)}", f"not modelled in {SCENARIO} (it has {', '.join(LIFT_EFFECTS)})")


def _timeline_durations(settings: LiftSettings, effects: Effects, duration: float | None) -> dict[str, float]:
    phases = {k: (v / effects.inertia if k in ("bend", "lift") else v) for k, v in settings.phases.items()}
    total = sum(phases.values())
    if duration is not None:
        if duration < total:
            raise LiftSpecError("duration", f"{duration} s is shorter than the trial's phases ({total:.2f} s)")
        phases["hold"] += duration - total
    return phases


class LiftSimulation:
    """One spinal-lift trial; `evaluate(t)` gives the applied physics at any instants."""

    def __init__(self, spec: LiftTrialSpec, settings: LiftSettings | None = None, lab: LabSettings | None = None) -> None:
        self.settings, self.lab = settings or lift_settings(), lab or lab_settings()
        if spec.condition not in self.settings.conditions:
            raise LiftSpecError("condition", f"unknown {spec.condition!r}; known: {', '.join(self.settings.conditions)}")
        _check_effects(spec.effects)
        self.spec = spec
        self.human: HumanModel = build_human(spec.subject, dict(self.lab.body_scale) or None)
        self.timeline = sequential(_timeline_durations(self.settings, spec.effects, spec.duration))
        self.motion = self._motion()
        self.plate_origins = {"feet": self.settings.feet_plate,
                              "box": np.array([self.motion.handle[0], 0.0, self.settings.box.pedestal_height])}
        self.payload = self._payload()
        self.worn: WornExo | None = None
        if spec.exo:
            self.worn = wear(self.human, build_spinal(spec.subject, self.human))
            self.devices = ExoDevices.prototype(self.settings.beam_deflection)
            rate = self.settings.beam_grid_hz * spec.effects.inertia  # faster moves, finer grid
            grid = np.arange(-5, int(np.ceil(self.timeline.duration * rate)) + 6) / rate
            self.beam = BeamLoad.fit(self.human, self.worn, self.devices, grid, self.motion.q(grid))

    # ------------------------------------------------------------------ set-up
    def _motion(self) -> LiftMotion:
        s, box, geo = self.settings, self.settings.box, self.human.geometry
        cond = s.conditions[self.spec.condition]
        style = s.styles.get((self.spec.subject.id, self.spec.condition), SubjectStyle())
        handle = np.array([geo.toe_x + box.gap_ahead_of_toes + 0.5 * box.depth, 0.0, box.pedestal_height + 0.5 * box.height])
        grasp_style = GraspStyle(knee=cond.knee * style.knee_factor, lumbar_share=cond.lumbar_share * style.lumbar_factor,
                                 thoracic_share=cond.thoracic_share, neck_share=s.neck_share, reach=s.reach,
                                 balance_x=s.balance_x)
        grasp = grasp_posture(self.human, grasp_style, handle, box.mass)
        carry = LiftPosture(shoulder=s.carry_shoulder, elbow=s.carry_elbow)
        return LiftMotion(self.human, self.timeline, LiftPosture(), grasp, carry, handle)

    def _payload(self) -> dict[str, tuple[Attachment, pin.Inertia]] | None:
        """The payload effect: a small sphere (5 cm radius) fixed to the upper trunk."""
        mass = self.spec.effects.payload
        if mass <= 0.0:
            return None
        frame = self.human.model.frames[self.human.frame_id("trunk_upper")]
        at = Attachment(frame.parentJoint, frame.placement * pin.SE3(np.eye(3), self.settings.payload_location))
        return {"payload": (at, pin.Inertia.FromSphere(mass, 0.05))}

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, t: np.ndarray, chunk: int = 2000) -> LiftFrames:
        parts = [self._evaluate(np.asarray(t[i:i + chunk], float)) for i in range(0, len(t), chunk)]
        return _concatenate(parts)

    def _evaluate(self, t: np.ndarray) -> LiftFrames:
        traj = self.motion.trajectory(t)
        human_rate = human_momentum_rate(self.human.model, traj)
        box = box_loads(self.motion, t, traj, self.settings.box.mass)
        need = human_rate
        exo_kin = exo_state = exo_loads = None
        if self.worn is not None:
            exo_kin = exo_kinematics(self.human, self.worn, traj)
            exo_state = exo_state_at(self.human, self.worn, self.devices, self.beam, t, traj.q)
            exo_loads = interface_loads(exo_kin, exo_state)
            need = need + exo_kin.total
        payload_load = (np.zeros((t.size, 3)), np.zeros((t.size, 3)))
        if self.payload is not None:
            rate = rider_kinematics(self.human, traj, self.payload).rates["payload"]
            need = need + rate
            f, m = rate.external_wrench()
            payload_load = (-f, -m)
        need_f, need_m = need.external_wrench()
        handle = (box.handle_force, np.cross(box.position, box.handle_force))
        feet_f = need_f + handle[0]  # the hands' reaction, -F_h, is the other external load
        feet_m = need_m + handle[1]
        support_m = np.cross(box.position, box.support_force)
        plates = {"feet": (feet_f, about_point(feet_m, feet_f, self.plate_origins["feet"])),
                  "box": (box.support_force, about_point(support_m, box.support_force, self.plate_origins["box"]))}
        return LiftFrames(t, traj, human_rate, box, plates, handle, exo_kin, exo_state, exo_loads, payload_load)

    # ------------------------------------------------------------------ inverse dynamics
    def external_loads(self, frames: LiftFrames) -> list[tuple[int, np.ndarray, np.ndarray]]:
        """Every external load on the human as (joint id, force, moment about the origin)."""
        h = self.human
        joint = {seg: h.model.frames[h.frame_id(seg)].parentJoint for seg in ("pelvis", "trunk_upper", "r_thigh", "l_thigh",
                                                                           "r_foot", "l_foot", "r_forearm", "l_forearm")}
        feet_f, feet_m = frames.plates["feet"]
        loads = []
        for s in SIDES:
            # Each foot: half the plate's wrench, about its own point beside the plate origin.
            foot = self.plate_origins["feet"] + np.array([0.0, _Y_SIGN[s] * h.geometry.hip_half_width, 0.0])
            loads.append((joint[f"{s}_foot"], 0.5 * feet_f, 0.5 * feet_m + np.cross(foot, 0.5 * feet_f)))
            # Each hand: half the reaction of the handle force, at its grip in its arm's plane.
            grip = frames.box.position + np.array([0.0, _Y_SIGN[s] * h.geometry.shoulder_half_width, 0.0])
            hand_f = -0.5 * frames.box.handle_force
            loads.append((joint[f"{s}_forearm"], hand_f, np.cross(grip, hand_f)))
        if frames.exo_loads is not None:
            seg = {"pelvis": "pelvis", "torso": "trunk_upper", "r_thigh": "r_thigh", "l_thigh": "l_thigh"}
            loads += [(joint[seg[n]], *frames.exo_loads.on_human[n]) for n in INTERFACES]
        if self.payload is not None:
            loads.append((joint["trunk_upper"], *frames.payload_load))
        return loads

    def joint_moments(self, frames: LiftFrames) -> np.ndarray:
        """tau (T, nv) from inverse dynamics with every external load; tau[:, :6] is the root
        residual (zero when the loads close the human's Newton-Euler equations)."""
        return net_joint_moments(self.human.model, frames.traj, self.external_loads(frames))


def _concatenate(parts: list[LiftFrames]) -> LiftFrames:
    if len(parts) == 1:
        return parts[0]
    cat = np.concatenate

    def fields_of(objs, cls):
        if objs[0] is None:
            return None
        return cls(**{k: _cat_any([getattr(o, k) for o in objs]) for k in objs[0].__dataclass_fields__})

    return LiftFrames(
        t=cat([p.t for p in parts]),
        traj=fields_of([p.traj for p in parts], KinematicTrajectory),
        human_rate=fields_of([p.human_rate for p in parts], MomentumRate),
        box=fields_of([p.box for p in parts], BoxLoads),
        plates={n: _cat_any([p.plates[n] for p in parts]) for n in parts[0].plates},
        handle=_cat_any([p.handle for p in parts]),
        exo_kin=fields_of([p.exo_kin for p in parts], ExoKinematics),
        exo_state=fields_of([p.exo_state for p in parts], ExoState),
        exo_loads=fields_of([p.exo_loads for p in parts], ExoLoads),
        payload_load=_cat_any([p.payload_load for p in parts]),
    )


def _cat_any(items: list):
    """Concatenate along frames through dicts, tuples, MomentumRates and arrays alike."""
    first = items[0]
    if isinstance(first, np.ndarray):
        return first if first.ndim == 0 else np.concatenate(items)
    if isinstance(first, (float, int)):
        return first
    if isinstance(first, dict):
        return {k: _cat_any([i[k] for i in items]) for k in first}
    if isinstance(first, tuple):
        return tuple(_cat_any(list(z)) for z in zip(*items))
    if isinstance(first, MomentumRate):
        return MomentumRate(first.mass, *(np.concatenate([getattr(i, n) for i in items]) for n in ("com", "linear", "angular")))
    raise TypeError(f"cannot concatenate {type(first).__name__}")


def subject_by_id(subject: Subject | str) -> Subject:
    if isinstance(subject, Subject):
        return subject
    if subject not in BUILTIN_SUBJECTS:
        raise LiftSpecError("subject", f"unknown {subject!r}; built in: {', '.join(BUILTIN_SUBJECTS)}")
    return BUILTIN_SUBJECTS[subject]
