"""The chairless-chair scenario (seed 000): stand, sit down on the chair, sit quietly.

The motion is prescribed (timeline.py, posture.py): a static standing trial, a minimum-jerk
sit-down to the condition's posture (config/lab.yaml), then quiet sitting with sway. The pads
ride under the thighs; the chair legs close their loops to fixed floor points (chair_legs.py,
models/chair.py). The seat takes a share of the body weight that grows as the subject sits
(about 60 % at low and comfort, seed 000), plus what the legs' knee friction pushes back with;
the soft thigh sinks into each pad until the contact carries that normal load
(soft_contact.py), the shear is held up to mu times the contact force, and the feet carry
the rest: the feet plate's wrench is whatever closes the human's Newton-Euler equations with
the seat forces, the exo plate's whatever closes the legs' with the seat reactions. So the
two plates close Newton-Euler for body + chair in every frame by construction, and the net
joint moments follow from inverse dynamics with the feet and seat wrenches applied.

The subject's habitual posture is set once from the effect-free trial: the trunk leans so
that the feet's centre of pressure sits at mid-foot, and the chair legs' floor points are
under the seat's centre of pressure. Hidden effects then act on that posture and chair.

Sinking depth, slip, the legs and each pad's contact resultant are solved on a coarse grid
(config `dynamics_rate_hz`) and interpolated by C2 splines; every instrument is evaluated at
its own acquisition instants with exact kinematics and dynamics there (the plates close
Newton-Euler exactly at every plate sample), the splined seat resultant, and, for the mats,
the exact pressure field.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.interpolate import CubicSpline
from scipy.optimize import brentq

from exo_core.devices.seat_pad import pad_grid
from exo_core.lab.chair_legs import LegMotion
from exo_core.lab.effects import Effects
from exo_core.lab.equilibrium import GRAVITY, MomentumRate, about_point, human_momentum_rate
from exo_core.lab.posture import (KinematicTrajectory, SagittalPosture, configuration, differentiate, hip_position,
                                  rotation_y)
from exo_core.lab.settings import ChairCondition, LabSettings
from exo_core.lab.soft_contact import ContactField, ThighAxis, ThighSurface, contact_field, solve_sinking
from exo_core.lab.timeline import Sway, min_jerk, sequential
from exo_core.models.chair import SIDES, ChairState, LegLengths, make_pose, solve_chair
from exo_core.models.human import HumanModel, build_human
from exo_core.subject import Subject

SWAY_CHANNELS: tuple[str, ...] = ("thigh", "shank", "pelvis_pitch", "lumbar", "thoracic", "arm")
Y_SIGN: dict[str, float] = {"right": -1.0, "left": 1.0}
HIP_JOINT: dict[str, str] = {"right": "hip_flexion_r", "left": "hip_flexion_l"}


class ChairConditionError(ValueError):
    def __init__(self, condition: str, known: list[str]) -> None:
        super().__init__(f"chairless_chair: unknown condition {condition!r}; known: {', '.join(known)}")
        self.condition = condition


@dataclass(frozen=True)
class ChairTrialSpec:
    condition: str
    subject: Subject
    effects: Effects
    seed: int
    duration: float


@dataclass(frozen=True)
class PadPoses:
    """World pose of each pad per frame: rotation (T, 3, 3), origin (T, 3)."""

    rotation: dict[str, np.ndarray]
    origin: dict[str, np.ndarray]

    def pose(self, side: str, k: int) -> np.ndarray:
        return make_pose(self.rotation[side][k], self.origin[side][k])


@dataclass(frozen=True)
class ChairFrames:
    """Everything the simulation applied at a set of instants t (T,). Wrenches in world axes:
    seat wrenches are those of each pad on the thigh, moments about the world origin; plate
    wrenches are about the plate origins."""

    t: np.ndarray
    traj: KinematicTrajectory
    human_rate: MomentumRate
    legs_rate: MomentumRate
    pads: PadPoses
    fields: dict[str, ContactField]  # pad-frame fields (pressure kept only when asked)
    seat_force: dict[str, np.ndarray]
    seat_moment_origin: dict[str, np.ndarray]
    plates: dict[str, tuple[np.ndarray, np.ndarray]]


def _with_payload(model: pin.Model, mass: float, where: np.ndarray) -> pin.Model:
    """A copy of the human model with a point mass fixed to the upper trunk (payload effect)."""
    out = pin.Model(model)
    if mass > 0.0:
        joint = out.frames[out.getFrameId("trunk_upper")].parentJoint
        placement = out.frames[out.getFrameId("trunk_upper")].placement
        out.appendBodyToJoint(joint, pin.Inertia.FromSphere(mass, 0.05), placement * pin.SE3(np.eye(3), where))
    return out


class ChairSimulation:
    """One chairless-chair trial; `evaluate(t)` gives the applied physics at any instants."""

    def __init__(self, spec: ChairTrialSpec, settings: LabSettings, rng_sway: np.random.Generator) -> None:
        chair = settings.chair
        if spec.condition not in chair.conditions:
            raise ChairConditionError(spec.condition, list(chair.conditions))
        self.spec, self.settings = spec, settings
        self.condition: ChairCondition = chair.conditions[spec.condition]
        self.human: HumanModel = build_human(spec.subject, dict(settings.body_scale) or None)
        # Leg halves at their shortest for the seed-000 subject, lengthened in proportion for
        # taller subjects (the device is adjustable; /recording/info gives what was used).
        stretch = max(1.0, spec.subject.height / chair.exo_reference_height)
        self.lengths = LegLengths(lower=chair.lengths.lower * stretch, upper=chair.lengths.upper * stretch)
        quiet = spec.duration - sum(chair.phases.values())
        if not quiet > 0.0:  # also catches a NaN duration
            raise ValueError(f"chairless_chair: duration {spec.duration} s is too short: the standing trial and the "
                             f"sit-down take {sum(chair.phases.values())} s, quiet sitting needs more")
        self.timeline = sequential({**chair.phases, "quiet": quiet})
        sit = self.timeline.phase("sit_down")
        self.sway = Sway.seeded(rng_sway, np.array([chair.sway.rms[c] for c in SWAY_CHANNELS]), chair.sway.band_hz,
                                chair.sway.components, (sit.end, sit.end + chair.sway.onset_s), spec.effects.inertia)
        self.grids = {side: pad_grid(side) for side in SIDES}
        lt = self.human.segments["r_thigh"].length
        self.surface = ThighSurface(settings.thigh.radius_at_hip, settings.thigh.radius_at_knee, lt)
        # The subject's habitual posture and the chair's set-up come from the effect-free trial:
        # hidden effects act on that posture, they do not make the subject adopt another one.
        self._use_effects(Effects())
        self.trunk_lean = 0.0
        self.trunk_lean, seat_cop_x = self._balance()
        self._use_effects(spec.effects)
        # The legs stand under the seat's centre of pressure: with a hinged pad and a small foot
        # the strut can only carry the seat load without tipping if its foot is under the load.
        self.base_x = seat_cop_x
        self.floor_points = {s: np.array([self.base_x, Y_SIGN[s] * self.human.geometry.hip_half_width, 0.0]) for s in SIDES}
        self.plate_origins = {"feet": chair.plates["feet"], "exo": np.array([self.base_x, 0.0, 0.0])}
        self._solve_coarse()

    def _use_effects(self, effects: Effects) -> None:
        """Set the effects the physics uses (model with payload, tissue compliance, ...)."""
        self.effects = effects
        self.model = _with_payload(self.human.model, effects.payload, self.settings.chair.payload_location)
        self.body_weight = float(sum(i.mass for i in self.model.inertias)) * -GRAVITY[2]
        self.law = self.settings.tissue.softened(effects.compliance)

    # ------------------------------------------------------------------ prescribed motion
    def _sitting(self) -> np.ndarray:
        """Nominal sitting posture channels (SWAY_CHANNELS order) from the condition."""
        c = self.condition
        return np.array([0.5 * np.pi - c.thigh_pitch, -c.shank_lean, c.pelvis_pitch, c.lumbar, c.thoracic, c.arm])

    def blend(self, t: np.ndarray) -> np.ndarray:
        sit = self.timeline.phase("sit_down")
        return min_jerk(t, sit.start, sit.end)

    def load_fraction(self, t: np.ndarray) -> np.ndarray:
        sit = self.timeline.phase("sit_down")
        return min_jerk(t, sit.start + self.settings.chair.load_onset * (sit.end - sit.start), sit.end)

    def posture(self, t: np.ndarray) -> SagittalPosture:
        t = np.asarray(t, float)
        standing = np.zeros(len(SWAY_CHANNELS))
        sitting = self._sitting()
        sitting[SWAY_CHANNELS.index("lumbar")] += self.trunk_lean
        channels = standing + self.blend(t)[:, None] * (sitting - standing) + self.sway(t)
        return SagittalPosture(*channels.T)

    def configuration(self, t: np.ndarray) -> np.ndarray:
        return configuration(self.human, self.posture(t))

    def _thigh_frames(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Thigh rotation (T, 3, 3) (same both sides), hip centre x-z (T, 2), hip flexion (T,)."""
        post = self.posture(t)
        return rotation_y(-post.thigh), np.column_stack(hip_position(self.human, post)), post.thigh + post.pelvis_pitch

    # ------------------------------------------------------------------ pad placement and load
    def _placement(self, t: np.ndarray, hip_flexion: np.ndarray, slip: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pad rear edge below the hip along the thigh (T,) and pad pitch (T,)."""
        chair, b = self.settings.chair, self.blend(t)
        stand, cond = chair.standing_pad, self.condition.pad
        rear = stand.rear_from_hip + b * (cond.rear_from_hip - stand.rear_from_hip)
        rear = rear + self.effects.misalignment * hip_flexion - slip  # slip: thigh slides forward over the pad
        return rear, stand.pitch + b * (cond.pitch - stand.pitch)

    def _pad_in_thigh(self, rear: np.ndarray, pitch: np.ndarray, sink: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pad pose in the thigh frame, as models/chair.pad_pose_from_thigh places it, moved
        `sink` along its own normal into the thigh (the soft tissue gives way)."""
        rotation = rotation_y(0.5 * np.pi + pitch)
        origin = np.column_stack([np.full_like(rear, -self.human.geometry.thigh_posterior_depth), np.zeros_like(rear), -rear])
        return rotation, origin + sink[:, None] * rotation[:, :, 2]

    def _thigh_axis(self, rotation: np.ndarray, origin: np.ndarray) -> ThighAxis:
        """The undeformed thigh cone's axis in the pad frame (pad pose `rotation`, `origin` in
        the thigh frame): behind the femur line by the posterior depth less the hip radius."""
        point = np.array([-(self.human.geometry.thigh_posterior_depth - self.surface.radius_at_hip_m), 0.0, 0.0])
        rel = point[None, :] - origin
        return ThighAxis(np.einsum("tji,tj->ti", rotation, rel), -rotation[:, 2, :])

    def seat_target(self, t: np.ndarray, side: str, friction: dict[str, CubicSpline] | None) -> np.ndarray:
        """Force (T, 3) the posture asks of one pad: the seat's share of the weight, vertical,
        plus the reaction of that leg's knee friction."""
        force = np.zeros((t.size, 3))
        force[:, 2] = 0.5 * self.condition.seat_share * self.body_weight * self.load_fraction(t)
        if friction is not None:
            force = force + friction[side](t)
        return force

    def _pads(self, t: np.ndarray, slip: np.ndarray, sinks: dict[str, np.ndarray]) -> tuple[PadPoses, dict[str, ThighAxis]]:
        """Pad poses in the world and thigh axes in the pad frames at the reference (unsunk)
        placement, for each side."""
        r_thigh, hip_xz, hip_flexion = self._thigh_frames(t)
        rear, pitch = self._placement(t, hip_flexion, slip)
        rotation, origin, axes = {}, {}, {}
        for side in SIDES:
            hip = np.column_stack([hip_xz[:, 0], np.full(t.size, Y_SIGN[side] * self.human.geometry.hip_half_width), hip_xz[:, 1]])
            r_ref, o_ref = self._pad_in_thigh(rear, pitch, np.zeros_like(rear))
            axes[side] = self._thigh_axis(r_ref, o_ref)
            r_rel, o_rel = self._pad_in_thigh(rear, pitch, sinks[side])
            rotation[side] = r_thigh @ r_rel
            origin[side] = hip + np.einsum("tij,tj->ti", r_thigh, o_rel)
        return PadPoses(rotation, origin), axes

    # ------------------------------------------------------------------ balance
    def _balance(self) -> tuple[float, float]:
        """Forward trunk lean (added to the lumbar flexion) that puts the feet's centre of
        pressure `feet_cop_ahead_of_ankle` in front of the ankles in the nominal sitting
        posture, and the seat's centre of pressure (world x) there. The seat's load and its
        centre of pressure do not depend on the trunk, so one contact solve serves."""
        t = np.array([self.timeline.phase("sit_down").end])
        slip = np.zeros(1)
        _, fields, pads = self._solve_sinks(t, slip, None)
        force = np.zeros(3)
        moment_y = 0.0
        for side in SIDES:
            f = pads.rotation[side][0] @ fields[side].force[0]
            m = pads.rotation[side][0] @ fields[side].moment[0] + np.cross(pads.origin[side][0], f)
            force, moment_y = force + f, moment_y + m[1]
        z0 = np.mean([pads.origin[s][0, 2] for s in SIDES])
        seat_cop_x = (z0 * force[0] - moment_y) / force[2]
        feet_x = self.settings.chair.feet_cop_ahead_of_ankle
        com_target = (force[2] * seat_cop_x + (self.body_weight - force[2]) * feet_x) / self.body_weight
        data = self.model.createData()

        def com_error(lean: float) -> float:
            self.trunk_lean = lean
            return float(pin.centerOfMass(self.model, data, self.configuration(t)[0])[0] - com_target)

        lean = brentq(com_error, -0.5, 1.0, xtol=1e-10)
        return lean, float(seat_cop_x)

    # ------------------------------------------------------------------ coarse solve
    def _solve_sinks(self, t: np.ndarray, slip: np.ndarray, friction: dict[str, CubicSpline] | None
                     ) -> tuple[dict[str, np.ndarray], dict[str, ContactField], PadPoses]:
        zero = {s: np.zeros(t.size) for s in SIDES}
        pads, axes = self._pads(t, slip, zero)
        sinks, fields = {}, {}
        for side in SIDES:
            target = self.seat_target(t, side, friction)
            normal = np.einsum("tc,tc->t", target, pads.rotation[side][:, :, 2])
            shear = np.einsum("tc,tc->t", target, pads.rotation[side][:, :, 0])
            sinks[side] = solve_sinking(self.grids[side], axes[side], self.surface, self.law, normal)
            fields[side] = contact_field(self.grids[side], axes[side], sinks[side], self.surface, self.law, shear,
                                         self.effects.friction)
        return sinks, fields, self._pads(t, slip, sinks)[0]

    def _slip(self, fields: dict[str, ContactField]) -> np.ndarray:
        """Quasi-static slip (T,): how far the thigh has slid forward over the pads, from how
        much shear the friction could not hold (mean of both sides)."""
        chair = self.settings.chair
        ratios = []
        for f in fields.values():
            held_max = self.effects.friction * np.abs(f.force[:, 2])
            ratios.append(np.divide(np.abs(f.unheld_shear), held_max, out=np.zeros_like(held_max), where=held_max > 1e-9))
        return np.minimum(chair.slip_per_excess * np.mean(ratios, axis=0), chair.slip_max)

    def _legs(self, t: np.ndarray, pads: PadPoses) -> LegMotion:
        states = [self.chair_state(pads, k) for k in range(t.size)]
        return LegMotion.fit(t, states, self.lengths)

    def chair_state(self, pads: PadPoses, k: int) -> ChairState:
        return solve_chair({s: pads.pose(s, k) for s in SIDES}, self.floor_points, self.lengths)

    def _friction_splines(self, t: np.ndarray, legs: LegMotion) -> tuple[dict[str, CubicSpline], dict[str, CubicSpline]]:
        chair, coulomb = self.settings.chair, self.effects.exo_friction
        forces, torques = {}, {}
        for side in SIDES:
            f, tau = legs.knee_friction_force(side, t, coulomb, coulomb * chair.exo_viscous_per_coulomb,
                                              chair.exo_smoothing_rad_s, self.floor_points[side])
            forces[side], torques[side] = CubicSpline(t, f), CubicSpline(t, tau)
        return forces, torques

    def _solve_coarse(self) -> None:
        rate = self.settings.dynamics_rate_hz
        t = np.arange(-5, int(np.ceil(self.spec.duration * rate)) + 6) / rate  # margins for splines and differences
        slip = np.zeros(t.size)
        sinks, fields, pads = self._solve_sinks(t, slip, None)
        if any(np.any(f.unheld_shear != 0.0) for f in fields.values()):
            slip = self._slip(fields)
            sinks, fields, pads = self._solve_sinks(t, slip, None)
        legs = self._legs(t, pads)
        self.friction, self.friction_torque = None, None
        if self.effects.exo_friction > 0.0:
            self.friction, self.friction_torque = self._friction_splines(t, legs)
            sinks, fields, pads = self._solve_sinks(t, slip, self.friction)
            legs = self._legs(t, pads)
        self.slip = CubicSpline(t, slip)
        self.sinks = {s: CubicSpline(t, sinks[s]) for s in SIDES}
        # The resultant of each pad's contact (pad axes: force, moment about the pad origin,
        # friction use, unheld shear) is smooth in time: splined, it is what the plates and the
        # inverse dynamics apply at any instant; the mats get the exact field at theirs.
        self.seat = {s: CubicSpline(t, np.column_stack([fields[s].force, fields[s].moment, fields[s].friction_use,
                                                        fields[s].unheld_shear])) for s in SIDES}
        self.legs = legs

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, t: np.ndarray, keep_pressure: bool = False, chunk: int = 1000) -> ChairFrames:
        """The physics applied at instants t (s), in chunks to bound memory."""
        parts = [self._evaluate(t[i:i + chunk], keep_pressure) for i in range(0, t.size, chunk)]
        return _concatenate(parts)

    def _evaluate(self, t: np.ndarray, keep_pressure: bool) -> ChairFrames:
        traj = differentiate(self.configuration, t)
        sinks = {s: self.sinks[s](t) for s in SIDES}
        pads, axes = self._pads(t, self.slip(t), sinks)
        fields, seat_f, seat_m = {}, {}, {}
        for side in SIDES:
            resultant = self.seat[side](t)
            pressure = np.empty((t.size, 0, 0))
            if keep_pressure:
                target = self.seat_target(t, side, self.friction)
                shear = np.einsum("tc,tc->t", target, pads.rotation[side][:, :, 0])
                pressure = contact_field(self.grids[side], axes[side], sinks[side], self.surface, self.law, shear,
                                         self.effects.friction).pressure
            fields[side] = ContactField(pressure, resultant[:, 6], resultant[:, :3], resultant[:, 3:6], resultant[:, 7])
            rot = pads.rotation[side]
            seat_f[side] = np.einsum("tij,tj->ti", rot, resultant[:, :3])
            seat_m[side] = np.einsum("tij,tj->ti", rot, resultant[:, 3:6]) + np.cross(pads.origin[side], seat_f[side])
        human_rate = human_momentum_rate(self.model, traj)
        legs_rate = self.legs.momentum_rate(t)
        plates = self._plates(human_rate, legs_rate, seat_f, seat_m)
        return ChairFrames(t, traj, human_rate, legs_rate, pads, fields, seat_f, seat_m, plates)

    def _plates(self, human: MomentumRate, legs: MomentumRate, seat_f: dict[str, np.ndarray],
                seat_m: dict[str, np.ndarray]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Feet: what closes the human with the seat forces; exo: what closes the legs with the
        seat reactions. Moments moved to each plate's origin."""
        f_seat, m_seat = sum(seat_f.values()), sum(seat_m.values())
        need_hf, need_hm = human.external_wrench()
        need_lf, need_lm = legs.external_wrench()
        origins = self.plate_origins
        feet_f, exo_f = need_hf - f_seat, need_lf + f_seat
        return {
            "feet": (feet_f, about_point(need_hm - m_seat, feet_f, origins["feet"])),
            "exo": (exo_f, about_point(need_lm + m_seat, exo_f, origins["exo"])),
        }


def _concatenate(parts: list[ChairFrames]) -> ChairFrames:
    if len(parts) == 1:
        return parts[0]
    cat = np.concatenate

    def rate(rs: list[MomentumRate]) -> MomentumRate:
        return MomentumRate(rs[0].mass, cat([r.com for r in rs]), cat([r.linear for r in rs]), cat([r.angular for r in rs]))

    def field(fs: list[ContactField]) -> ContactField:
        return ContactField(*(cat([getattr(f, n) for f in fs]) for n in ("pressure", "friction_use", "force", "moment", "unheld_shear")))

    return ChairFrames(
        t=cat([p.t for p in parts]),
        traj=KinematicTrajectory(*(cat([getattr(p.traj, n) for p in parts]) for n in ("q", "v", "a"))),
        human_rate=rate([p.human_rate for p in parts]),
        legs_rate=rate([p.legs_rate for p in parts]),
        pads=PadPoses({s: cat([p.pads.rotation[s] for p in parts]) for s in SIDES},
                      {s: cat([p.pads.origin[s] for p in parts]) for s in SIDES}),
        fields={s: field([p.fields[s] for p in parts]) for s in SIDES},
        seat_force={s: cat([p.seat_force[s] for p in parts]) for s in SIDES},
        seat_moment_origin={s: cat([p.seat_moment_origin[s] for p in parts]) for s in SIDES},
        plates={n: (cat([p.plates[n][0] for p in parts]), cat([p.plates[n][1] for p in parts])) for n in parts[0].plates},
    )
