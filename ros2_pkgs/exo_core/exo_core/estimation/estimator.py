"""Per-frame interface-force estimation for the chairless chair (seed 000 sections 2.2-2.3).

One frame: fitted kinematics (q, v, a) of the human model, the two seat-pad poses and the two
mats' pressure images ->
  1. inverse dynamics (pin.rnea): the generalized forces the motion needs;
  2. the recruitment problem: physiological muscles, torque generators on the coordinates no
     muscle crosses, contact muscles at every loaded mat cell (seed 000's VFP grid, strengths
     by eq. (1)) and at the sole nodes, weak residuals at the pelvis; below the human's rows,
     six equilibrium rows per chair leg under a loaded pad (the pad's forces reacted, the
     leg's weight, its foot's contact muscles, weak leg residuals: chair_legs.py) and, in
     measured mode, six measurement rows per force plate (measurements.py);
  3. its solution (quadratic criterion by default, seed 000's cubic selectable);
  4. the outputs of CONTRACT.md: CoP per pad in mat coordinates, estimated pressure map, pad
     wrenches, exoskeleton support, net joint moments, muscle activations and forces, support
     percentage, and what the estimate predicts for each recorded channel (plates, mats).

Sign conventions: every force is the force *on the human*, in world axes. The net joint
moments are tau_id - sum J^T f_contact on the joint coordinates, i.e. the internal moments the
body's own actuators supply, positive in the contract's flexion / dorsiflexion sense.
Support percentage (seed 000 section 2.3): the subject's weight minus the weight the legs carry
(vertical ground force under the feet), as a percentage of the weight.

The estimator keeps the previous frame's recruitment result (multipliers, bound pattern, grams)
as the warm start of the next solve; that is its only state. What a frame does not change is
made once: the torque generators' columns and names, frame ids, and (contact.py) each pad's
loaded cells' constants, cached by the loaded mask.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal, Mapping

import numpy as np
import pinocchio as pin

from exo_core import config
from exo_core.estimation.chair_legs import (
    ChairFootConfig, extend_rows, foot_contacts, gravity_rows, leg_residual_block, load_foot_config,
)
from exo_core.estimation.contact import (
    ACTUATORS_PER_POINT,
    ContactConfig,
    ContactPoints,
    load_contact_config,
    rigid_contact_block,
    resultant_wrench,
    seat_contacts,
    seat_pressure_image,
    sole_contacts,
    surface_to_world,
)
from exo_core.estimation.spatial import cross3
from exo_core.estimation.measurements import (
    ROWS_PER_MAT, MatCoP, PlateNoise, PlateReading, cop_row_weights, cop_slack_block, load_cop_sd, load_noise,
    mat_cop, moment_basis, residuals, slack_block,
)
from exo_core.models.chair import ChairLeg
from exo_core.devices.seat_pad import CELL_AREA_M2, MAT_COLS, MAT_ROWS, cell_centres_mat
from exo_core.estimation.dynamics import KinematicState, inverse_dynamics
from exo_core.models.human import HumanModel
from exo_core.estimation.muscles import Muscle, load_muscles, muscle_block, torque_generator_block
from exo_core.estimation.recruitment import (
    ColumnBlock,
    RecruitmentProblem,
    RecruitmentResult,
    SolverSettings,
    build_problem,
    load_settings,
    residual_block,
    solve,
)

Criterion = Literal["quadratic", "cubic"]
Mode = Literal["auto", "measured", "predictive"]
MODES: tuple[str, ...] = ("auto", "measured", "predictive")
SIDES: tuple[str, ...] = ("right", "left")
GRAVITY = 9.81
# A pad farther than this from its thigh's hip-knee segment cannot be under that thigh: the
# kinematics or the pad pose are wrong, and the VFP forces would act on the thigh at a distance.
PAD_THIGH_MAX_M = 0.15
_FLAT_CELLS = cell_centres_mat().reshape(-1, 2)


class EstimationError(ValueError):
    """A frame the estimator cannot work on; carries the frame stamp and the problem."""

    def __init__(self, stamp_ns: int, problem: str) -> None:
        super().__init__(f"frame {stamp_ns}: {problem}")
        self.stamp_ns = stamp_ns
        self.problem = problem


@dataclass(frozen=True)
class SeatStrength:
    """Seed 000 eq. (1) parameters."""

    s0: float
    c1: float = 1.0
    c2: float = 1.0


@dataclass(frozen=True)
class EstimatorSettings:
    seat: SeatStrength
    criterion: Criterion = "quadratic"
    backend: str = "fast"
    torque_generator_strength_nm: float = 200.0
    foot_contact_height_m: float = 0.05
    # predictive: seed 000's (no plate or mat force in the solve); measured: the plates enter as
    # measurements (estimation/measurements.py); auto: measured when the frame has plate readings.
    mode: Mode = "auto"

    @staticmethod
    def from_config(**overrides) -> "EstimatorSettings":
        """config/estimator.yaml, with keyword overrides (s0, c1, c2 go into `seat`)."""
        data = config.load("estimator", required=("criterion", "backend", "seat"))
        seat = SeatStrength(**{k: float(v) for k, v in data["seat"].items()})
        seat = replace(seat, **{k: float(overrides.pop(k)) for k in ("s0", "c1", "c2") if k in overrides})
        settings = EstimatorSettings(
            seat=seat,
            criterion=data["criterion"],
            backend=data["backend"],
            torque_generator_strength_nm=float(data.get("torque_generator_strength_nm", 200.0)),
            foot_contact_height_m=float(data.get("foot_contact_height_m", 0.05)),
            mode=str(data.get("mode", "auto")),
        )
        return replace(settings, **overrides)


@dataclass(frozen=True)
class FrameInput:
    """Everything one estimate needs. Pad poses: world placement of frame exo_<s>_seat."""

    stamp_ns: int
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    pad_poses: Mapping[str, np.ndarray]  # side -> (4, 4) world-from-pad (models/chair.py)
    pressure: Mapping[str, np.ndarray]  # side -> (40, 20) Pa, the measured mats
    plate_origins: Mapping[str, np.ndarray] = field(default_factory=dict)  # /recording/info
    legs: Mapping[str, ChairLeg] = field(default_factory=dict)  # side -> fitted chair leg (chair_legs.py)
    plates: tuple[PlateReading, ...] = ()  # the plates over this frame (measured mode)


@dataclass(frozen=True)
class Wrench:
    """Force (N) and moment (N m) in world axes, the moment taken about `about` (world)."""

    force: np.ndarray
    moment: np.ndarray
    about: np.ndarray

    def shifted(self, point: np.ndarray) -> "Wrench":
        """The same wrench about another point: M' = M + (about - point) x F."""
        point = np.asarray(point, float)
        return Wrench(self.force, self.moment + cross3(self.about - point, self.force), point)


@dataclass(frozen=True)
class PadEstimate:
    side: str
    cop: np.ndarray  # (3,) mat coordinates (x from the rear edge, y from the lateral edge, z = 0)
    pressure: np.ndarray  # (40, 20) Pa, estimated (VFP normal force / cell area)
    wrench: Wrench  # of the pad on the human, about the pad-frame origin
    active_cells: int
    contact_activation_max: float


@dataclass(frozen=True)
class EstimateDiagnostics:
    status: str
    iterations: int
    solve_time_s: float
    residual_use: float  # max |activation| of the pelvis residual actuators
    residual_wrench: np.ndarray  # (6,) pelvis residual force/moment actually used
    chair_residual_use: float  # max |activation| of the legs' residual actuators
    chair_residuals: dict[str, np.ndarray]  # side -> (6,) leg residual force, moment about its floor point
    objective: float
    equality_residual: float
    criterion: str
    backend: str
    mode: str = "predictive"  # the mode this frame was solved in
    chair_legs: int = 0  # legs modelled as bodies (0: pads fixed to the world)
    measurement_residuals: dict[str, np.ndarray] = field(default_factory=dict)  # plate -> (6,) measured - model
    cop_residuals: dict[str, np.ndarray] = field(default_factory=dict)  # mat side -> (2,) m, measured - model CoP


@dataclass(frozen=True)
class FrameEstimate:
    stamp_ns: int
    pads: dict[str, PadEstimate]
    support: Wrench  # total of both pads on the human, about the world origin
    feet: Wrench  # ground on both feet, about the world origin
    ground: dict[str, Wrench]  # side -> ground on that foot, about the world origin
    chair_ground: dict[str, Wrench]  # side -> floor on that chair leg's foot, about the world origin
    support_pct: float
    joint_names: tuple[str, ...]
    joint_moments: np.ndarray  # (J,) N m, net internal moments in the contract's signs
    muscle_names: tuple[str, ...]  # physiological muscles, then torque generators
    activations: np.ndarray
    muscle_forces: np.ndarray  # N, or N m for torque generators
    contact_activation_max: float  # over both pads' contact muscles
    predicted: dict[str, object]  # recorded channel -> what this estimate predicts for it
    diagnostics: EstimateDiagnostics

    def joint_moment(self, name: str) -> float:
        return float(self.joint_moments[self.joint_names.index(name)])

    def activation(self, name: str) -> float:
        return float(self.activations[self.muscle_names.index(name)])


@dataclass(frozen=True)
class _Blocks:
    """The recruitment columns of one frame, with the contact geometry they came from."""

    columns: list[ColumnBlock]
    contacts: dict[str, ContactPoints]  # kind ("seat_r", "sole_l", "chair_r", ...) -> active points
    d: np.ndarray  # right-hand side: human generalized forces, leg gravity rows, plate readings
    mode: str
    readings: tuple[PlateReading, ...]
    legs: tuple[str, ...]
    cops: tuple[MatCoP, ...] = ()  # the mats' CoPs entering as measurements (measured mode)


class InterfaceEstimator:
    """Holds the model and settings; `estimate(frame)` runs the pipeline on one frame."""

    def __init__(
        self,
        human: HumanModel,
        settings: EstimatorSettings,
        contact: ContactConfig | None = None,
        muscles: tuple[Muscle, ...] | None = None,
        solver: SolverSettings | None = None,
        foot: ChairFootConfig | None = None,
        noise: Mapping[str, PlateNoise] | None = None,
        cop_sd_m: float | None | str = "config",
    ) -> None:
        self.human = human
        self.settings = settings
        self.model = human.model
        self.data = human.model.createData()
        self.weight = pin.computeTotalMass(self.model) * GRAVITY
        base = contact or load_contact_config()
        seat = replace(base.seat, s0=settings.seat.s0, c1=settings.seat.c1, c2=settings.seat.c2)
        self.contact = replace(base, seat=seat)
        self.muscles = muscles if muscles is not None else load_muscles()
        self.solver = solver or load_settings()
        self.foot = foot or load_foot_config()
        self.noise = dict(noise) if noise is not None else load_noise()
        self.cop_sd_m = load_cop_sd() if cop_sd_m == "config" else cop_sd_m
        self._stacked: dict[str, tuple] = {}  # seat kind -> (cell set, device wrenches, stacked factor)
        if settings.mode not in MODES:
            raise ValueError(f"estimation mode {settings.mode!r}: use one of {', '.join(MODES)}")
        crossed = {arm.coordinate for m in self.muscles for arm in m.moment_arms}
        self.tg_coordinates = tuple(n for n in human.joint_names if n not in crossed)
        self._thigh = {s: human.frame_id(f"{s[0]}_thigh") for s in SIDES}
        self._thigh_length = {s: human.segments[f"{s[0]}_thigh"].length for s in SIDES}
        self._foot = {s: human.frame_id(f"{s[0]}_foot") for s in SIDES}
        self._pelvis = human.frame_id("pelvis")
        # Heel (sole row 1) and toe (row 5) markers' frames, lateral and medial, per side.
        self._sole_frames = {s: tuple(human.frame_id(f"{s[0]}_sole_{row}_{edge}") for row in (1, 5)
                                      for edge in ("lat", "med")) for s in SIDES}
        # The torque generators' columns depend on nothing a frame changes.
        self._tg_block = self._torque_generators() if self.tg_coordinates else None
        self._physio_names = tuple(m.name for m in self.muscles) + tuple(self._tg_block.labels if self._tg_block else ())
        self._warm: RecruitmentResult | None = None

    def with_seat(self, seat: SeatStrength) -> "InterfaceEstimator":
        """The same model, configuration and warm start with other seat strengths (sweeps)."""
        other = InterfaceEstimator(self.human, replace(self.settings, seat=seat), self.contact, self.muscles,
                                   self.solver, self.foot, self.noise, self.cop_sd_m)
        other._warm = self._warm
        return other

    def forget_warm_start(self) -> None:
        """The next estimate starts cold (the first frame of an offline run's time chunk)."""
        self._warm = None

    # -- the pipeline ----------------------------------------------------------------------
    def estimate(self, frame: FrameInput) -> FrameEstimate:
        tau, blocks, problem = self._problem(frame)
        result = solve(problem, self.settings.criterion, self.settings.backend, self._warm, self.solver)
        if result.status == "optimal":
            self._warm = result
        return self._outputs(frame, tau, problem, result, blocks)

    def problem(self, frame: FrameInput) -> RecruitmentProblem:
        """The recruitment problem of one frame, as `estimate` solves it (benchmarks, peers)."""
        return self._problem(frame)[2]

    def _problem(self, frame: FrameInput) -> tuple[np.ndarray, _Blocks, RecruitmentProblem]:
        self._check(frame)
        tau = inverse_dynamics(self.model, self.data, KinematicState(frame.q, frame.v, frame.a))
        self._check_pads(frame)
        blocks = self._blocks(frame, tau)
        return tau, blocks, build_problem(blocks.d, blocks.columns)

    def _check_pads(self, frame: FrameInput) -> None:
        """Each loaded pad must lie under its thigh (after inverse_dynamics placed the frames).
        An unloaded pad carries no VFP, so where it is does not matter (standing, sitting down)."""
        for side in SIDES:
            if not np.any(np.asarray(frame.pressure[side]) > 0):
                continue
            hip = self.data.oMf[self._thigh[side]]
            start = hip.translation
            axis = -self._thigh_length[side] * hip.rotation[:, 2]  # hip -> knee: the thigh frame's -z
            offset = np.asarray(frame.pad_poses[side])[:3, 3] - start
            t = min(max(float(offset @ axis) / float(axis @ axis), 0.0), 1.0)
            gap = offset - t * axis
            distance = float(np.sqrt(gap @ gap))
            if distance > PAD_THIGH_MAX_M:
                raise EstimationError(frame.stamp_ns, f"{side} pad is {distance:.2f} m from its thigh "
                                                      f"(> {PAD_THIGH_MAX_M} m): kinematics or pad pose wrong")

    def _check(self, frame: FrameInput) -> None:
        for side in SIDES:
            if side not in frame.pad_poses or side not in frame.pressure:
                raise EstimationError(frame.stamp_ns, f"no {side} pad pose or pressure image")
            if np.shape(frame.pressure[side]) != (MAT_ROWS, MAT_COLS):
                raise EstimationError(frame.stamp_ns, f"{side} pressure image has shape {np.shape(frame.pressure[side])}")

    # -- the recruitment columns -----------------------------------------------------------
    def _frame_jacobian(self, frame_id: int) -> tuple[np.ndarray, np.ndarray]:
        """(6, nv) world-aligned Jacobian of a frame and the frame's world origin."""
        J = pin.getFrameJacobian(self.model, self.data, frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return J, self.data.oMf[frame_id].translation.copy()

    def _blocks(self, frame: FrameInput, tau: np.ndarray) -> _Blocks:
        columns: list[ColumnBlock] = [self._muscles(frame.q)]
        if self._tg_block is not None:
            columns.append(self._tg_block)
        contacts: dict[str, ContactPoints] = {}
        for side in SIDES:
            pose = frame.pad_poses[side]
            seat = seat_contacts(side, frame.pressure[side], pose[:3, :3], pose[:3, 3], self.contact)
            if len(seat):
                contacts[seat.kind] = seat
                columns.append(rigid_contact_block(seat, *self._frame_jacobian(self._thigh[side])))
        for side in SIDES:
            soles = self._soles(side)
            if soles is not None:
                contacts[soles.kind] = soles
                columns.append(rigid_contact_block(soles, *self._frame_jacobian(self._foot[side])))
        # A leg whose pad carries nothing hangs on the thigh straps (swing, sitting down): its
        # rows would ask its small foot to hold an inclined strut alone, so it is not modelled.
        legs = tuple(s for s in SIDES if s in frame.legs and f"seat_{s[0]}" in contacts)
        for side in legs:
            feet = foot_contacts(frame.legs[side], self.weight / GRAVITY, self.foot)
            contacts[feet.kind] = feet
            columns.append(rigid_contact_block(feet, np.zeros((6, self.model.nv)), feet.surface.origin))
        columns.append(residual_block(self._frame_jacobian(self._pelvis)[0], self.solver.residuals))
        mode = self._mode(frame)
        readings = tuple(r for r in frame.plates if r.name in self.noise) if mode == "measured" else ()
        cops = self._mat_cops(frame, contacts) if mode == "measured" and self.cop_sd_m is not None else ()
        return self._mechanism(_Blocks(columns, contacts, tau, mode, readings, legs, cops), frame)

    def _mat_cops(self, frame: FrameInput, contacts: Mapping[str, ContactPoints]) -> tuple[MatCoP, ...]:
        cops = (mat_cop(side, frame.pressure[side], _FLAT_CELLS, CELL_AREA_M2) for side in SIDES
                if f"seat_{side[0]}" in contacts)
        return tuple(c for c in cops if c is not None)

    def _mode(self, frame: FrameInput) -> str:
        if self.settings.mode == "auto":
            return "measured" if any(r.name in self.noise for r in frame.plates) else "predictive"
        return self.settings.mode

    def _mechanism(self, blocks: _Blocks, frame: FrameInput) -> _Blocks:
        """The chair legs' equilibrium rows and the plate measurement rows below the human's
        (chair_legs.py, measurements.py); a no-op without legs and readings."""
        nv = self.model.nv
        leg_row = {s: nv + 6 * i for i, s in enumerate(blocks.legs)}
        first_meas = nv + 6 * len(blocks.legs)
        meas_row = {r.name: first_meas + 6 * i for i, r in enumerate(blocks.readings)}
        first_cop = first_meas + 6 * len(blocks.readings)
        cop_row = {f"seat_{c.side[0]}": (first_cop + ROWS_PER_MAT * i, c) for i, c in enumerate(blocks.cops)}
        n_rows = first_cop + ROWS_PER_MAT * len(blocks.cops)
        if n_rows == nv:
            return blocks
        origin = {r.name: r.origin for r in blocks.readings}
        columns = []
        for column in blocks.columns:
            extra: dict[int, np.ndarray] = {}
            contacts = blocks.contacts.get(column.kind)
            side = {"r": "right", "l": "left"}.get(column.kind[-1])
            if contacts is not None and column.kind.startswith("seat") and side in leg_row:
                extra[leg_row[side]] = -surface_to_world(contacts.surface, frame.legs[side].floor_point)
            if contacts is not None and column.kind.startswith("chair"):
                extra[leg_row[side]] = surface_to_world(contacts.surface, frame.legs[side].floor_point)
            plate = "feet" if column.kind.startswith("sole") else "exo" if column.kind.startswith("chair") else None
            if contacts is not None and plate in meas_row:
                extra[meas_row[plate]] = surface_to_world(contacts.surface, origin[plate])
            if contacts is not None and column.kind in cop_row:
                row, cop = cop_row[column.kind]
                right = self._with_moments(column, contacts)
                columns.append(extend_rows(column, n_rows, extra, right, {row: cop_row_weights(cop)}))
            else:
                columns.append(extend_rows(column, n_rows, extra))
        if blocks.legs:
            columns.append(leg_residual_block(len(blocks.legs), n_rows, nv, self.solver.residuals))
        if blocks.readings:
            columns.append(slack_block(blocks.readings, self.noise, n_rows, first_meas))
        if blocks.cops:
            columns.append(cop_slack_block(blocks.cops, self.cop_sd_m, n_rows, first_cop))
        d = np.concatenate([blocks.d, *(gravity_rows(frame.legs[s]) for s in blocks.legs),
                            *(r.wrench for r in blocks.readings), np.zeros(ROWS_PER_MAT * len(blocks.cops))])
        return replace(blocks, columns=columns, d=d)

    def _with_moments(self, column: ColumnBlock, contacts: ContactPoints) -> np.ndarray:
        """The seat block's right factor (device wrenches) with the cells' moment basis below,
        one array per loaded-cell set (kept while the set stays): the solver's gram seed
        recognises a block by its right factor."""
        (part,) = column.C.blocks
        key = (column.kind, contacts.index.tobytes())
        if self._stacked.get(column.kind, (None,))[0] != key or self._stacked[column.kind][1] is not part.right:
            basis = moment_basis(np.ascontiguousarray(_FLAT_CELLS[contacts.index]).tobytes(), ACTUATORS_PER_POINT)
            stacked = np.vstack([part.right, basis])
            stacked.setflags(write=False)
            self._stacked[column.kind] = (key, part.right, stacked)
        return self._stacked[column.kind][2]

    def _muscles(self, q: np.ndarray) -> ColumnBlock:
        angles = {n: float(q[self.human.idx_q[n]]) for n in self.human.joint_names}
        return muscle_block(self.muscles, angles, self.human.idx_v, self.model.nv)

    def _torque_generators(self) -> ColumnBlock:
        return torque_generator_block(self.tg_coordinates, self.settings.torque_generator_strength_nm,
                                      self.human.idx_v, self.model.nv)

    def _soles(self, side: str) -> ContactPoints | None:
        """Ground nodes under a foot that is on the floor (heel and toe low enough)."""
        heel_lat, heel_med, toe_lat, toe_med = (self.data.oMf[i].translation for i in self._sole_frames[side])
        heel = 0.5 * (heel_lat + heel_med)
        toe = 0.5 * (toe_lat + toe_med)
        if max(heel[2], toe[2]) > self.settings.foot_contact_height_m:
            return None
        heading = float(np.arctan2(toe[1] - heel[1], toe[0] - heel[0]))
        return sole_contacts(side, heel, heading, self.weight / GRAVITY, self.contact)

    # -- outputs -----------------------------------------------------------------------------
    def _outputs(self, frame: FrameInput, tau: np.ndarray, problem, result: RecruitmentResult,
                 blocks: _Blocks) -> FrameEstimate:
        f = result.forces
        origin = np.zeros(3)
        nv = self.model.nv
        contact_forces = np.zeros_like(f)  # one product for all contact blocks (C's left stack is built)
        for kind in blocks.contacts:
            contact_forces[problem.spans[kind]] = f[problem.spans[kind]]
        tau_contact = problem.C.matvec(contact_forces)[:nv]
        pads = {s: self._pad(s, frame, blocks, problem, result) for s in SIDES}
        support = _sum_wrenches([p.wrench.shifted(origin) for p in pads.values()], origin)
        ground = {s: _wrench(blocks.contacts[f"sole_{s[0]}"], f[problem.spans[f"sole_{s[0]}"]], origin)
                  for s in SIDES if f"sole_{s[0]}" in blocks.contacts}
        feet = _sum_wrenches(list(ground.values()), origin)
        chair_ground = {s: _wrench(blocks.contacts[f"chair_{s[0]}"], f[problem.spans[f"chair_{s[0]}"]], origin)
                        for s in blocks.legs}
        slack = f[problem.spans["measurement"]] if "measurement" in problem.spans else np.zeros(0)
        net = tau - tau_contact
        physio = [problem.spans[k] for k in ("muscle", "torque_generator") if k in problem.spans]
        index = np.concatenate([np.arange(sl.start, sl.stop) for sl in physio])
        residual = problem.spans["residual"]
        return FrameEstimate(
            stamp_ns=frame.stamp_ns,
            pads=pads,
            support=support,
            feet=feet,
            ground=ground,
            chair_ground=chair_ground,
            support_pct=100.0 * (1.0 - feet.force[2] / self.weight),
            joint_names=self.human.joint_names,
            joint_moments=np.array([net[self.human.idx_v[n]] for n in self.human.joint_names]),
            muscle_names=self._physio_names,  # the labels of `index`: _blocks puts these blocks first
            activations=result.activations[index],
            muscle_forces=f[index],
            contact_activation_max=max((p.contact_activation_max for p in pads.values()), default=0.0),
            predicted=self._predicted(frame, pads, support, feet, chair_ground),
            diagnostics=EstimateDiagnostics(
                status=result.status,
                iterations=result.iterations,
                solve_time_s=result.solve_time_s,
                residual_use=result.residual_use,
                residual_wrench=f[residual].copy(),
                chair_residual_use=float(np.max(np.abs(result.activations[problem.spans["leg_residual"]]), initial=0.0))
                if "leg_residual" in problem.spans else 0.0,
                chair_residuals={s: f[problem.spans["leg_residual"]][6 * i:6 * i + 6].copy()
                                 for i, s in enumerate(blocks.legs)},
                objective=result.objective,
                equality_residual=result.equality_residual,
                criterion=result.criterion,
                backend=result.backend,
                mode=blocks.mode,
                chair_legs=len(blocks.legs),
                measurement_residuals=residuals(blocks.readings, slack),
                cop_residuals={c.side: c.cop - pads[c.side].cop[:2] for c in blocks.cops},
            ),
        )

    def _pad(self, side: str, frame: FrameInput, blocks: _Blocks, problem, result) -> PadEstimate:
        kind = f"seat_{side[0]}"
        pose = frame.pad_poses[side]
        contacts = blocks.contacts.get(kind)
        if contacts is None:  # an unloaded pad: nothing measured, nothing estimated
            zero = np.zeros(3)
            return PadEstimate(side, np.array([np.nan, np.nan, 0.0]), np.zeros((MAT_ROWS, MAT_COLS)),
                               Wrench(zero, zero, pose[:3, 3].copy()), 0, 0.0)
        f = result.forces[problem.spans[kind]]
        normal = f.reshape(len(contacts), -1).sum(axis=1)  # N = sum of the five (contact.py)
        cop_xy = normal @ _FLAT_CELLS[contacts.index] / normal.sum() if normal.sum() > 0 else np.full(2, np.nan)
        return PadEstimate(
            side=side,
            cop=np.array([cop_xy[0], cop_xy[1], 0.0]),
            pressure=seat_pressure_image(contacts, f),
            wrench=_wrench(contacts, f, pose[:3, 3]),
            active_cells=len(contacts),
            contact_activation_max=float(np.max(result.activations[problem.spans[kind]])),
        )

    def _predicted(self, frame: FrameInput, pads, support: Wrench, feet: Wrench,
                   chair_ground: dict[str, Wrench]) -> dict[str, object]:
        """Recorded channel -> its predicted twin, for the diagnosis stage.

        /force_plate/feet: the ground force on the feet, about the plate origin. /force_plate/exo:
        the floor on the chair legs' feet (the legs' rows), about the plate origin; without
        modelled legs only its force is known (support reacted plus the legs' weight, CONTRACT.md
        1.0 kg each) and its moment is NaN. /pressure_mat/<side>: the estimated pressure image.
        (twins.py names and publishes these.)
        """
        predicted: dict[str, object] = {f"/pressure_mat/{s}": pads[s].pressure for s in SIDES}
        feet_origin = frame.plate_origins.get("feet")
        if feet_origin is not None:
            predicted["/force_plate/feet"] = feet.shifted(feet_origin)
        exo_origin = frame.plate_origins.get("exo")
        if exo_origin is not None and len(chair_ground) == len(SIDES):
            predicted["/force_plate/exo"] = _sum_wrenches(list(chair_ground.values()), np.asarray(exo_origin, float))
        elif exo_origin is not None:
            force = support.force + np.array([0.0, 0.0, 2 * 1.0 * GRAVITY])
            predicted["/force_plate/exo"] = Wrench(force, np.full(3, np.nan), np.asarray(exo_origin, float))
        return predicted


def _wrench(contacts: ContactPoints, forces: np.ndarray, about: np.ndarray) -> Wrench:
    force, moment = resultant_wrench(contacts, forces, about)
    return Wrench(force, moment, np.asarray(about, float).copy())


def _sum_wrenches(wrenches: list[Wrench], about: np.ndarray) -> Wrench:
    force = sum((w.force for w in wrenches), np.zeros(3))
    moment = sum((w.shifted(about).moment for w in wrenches), np.zeros(3))
    return Wrench(force, moment, about)


__all__ = [
    "EstimationError", "SeatStrength", "EstimatorSettings", "FrameInput", "Wrench", "PadEstimate",
    "EstimateDiagnostics", "FrameEstimate", "InterfaceEstimator",
]
