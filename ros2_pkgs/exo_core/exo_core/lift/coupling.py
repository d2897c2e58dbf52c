"""Loop closure of the human and the spinal exoskeleton, seed 001 section 3.3, eqs. (18)-(21).

The exoskeleton (models/spinal.py, 9 sagittal DoF) is a tree of its own; the human is coupled
to it rigidly at three places (pelvis, upper trunk, thigh), each a planar weld: x, z and pitch
of an exo interface frame equal those of a frame fixed to the human segment. These 9 loop
constraints close the 9 exo DoF, so the constraint Jacobian G_e of the exo coordinates is
square and eq. (21)

    [ M_e  G_e^T ] [ qdd_e ]   [ tau_dev - C_e ]          G_e qdd_e = G_h qdd_h + k_h - k_e
    [ G_e   0    ] [ -lam  ] = [      k        ]

splits: the human's motion fixes the exo's (q_e by Newton on the constraints, qd_e and qdd_e
from the constraint rows), and the exo's equation of motion then gives the constraint forces
lam = G_e^-T (M_e qdd_e + C_e - tau_dev), the planar wrenches (f_x, f_z, m_y; world axes, about
each interface frame's origin) the human exerts on the exoskeleton. The human feels -lam.

Where the frames are fixed: the neutral exo on the neutral human (both upright, exo hip axis on
the hip joint centres, as models/spinal.py places it), each exo interface frame fixed to the
human segment it touches at that instant. The lumped sagittal thigh interface is welded to the
right thigh's frame; its wrench is shared equally by both thighs (symmetric lift, seed 001 3.1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from exo_core.models.human import HumanModel
from exo_core.models.spinal import INTERFACES, SpinalModel

# interface -> human segment it touches
INTERFACE_SEGMENT = {"pelvis": "pelvis", "torso": "trunk_upper", "r_thigh": "r_thigh", "l_thigh": "l_thigh"}
CLOSED = ("pelvis", "r_thigh", "torso")  # the three welds of the sagittal model (thighs lumped)
PLANAR_ROWS = [0, 2, 4]  # linear x, linear z, angular y of a 6D LOCAL_WORLD_ALIGNED quantity
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_NEWTON_TOLERANCE = 1e-11  # m / rad on the constraint residual
_NEWTON_ITERATIONS = 20


@dataclass(frozen=True)
class ExoMotion:
    """The exo's coordinates, rates and accelerations that keep the loops closed."""

    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    iterations: int
    residual: float  # max |constraint residual| after Newton (m or rad)
    jacobian: np.ndarray  # G_e (9, 9): the closed welds' planar rows at q
    converged: bool = True  # False: Newton did not close the loops; v, a are then zeros
    problem: str = ""  # why not, with the residual

    @staticmethod
    def failed(q: np.ndarray, iterations: int, residual: float, problem: str) -> "ExoMotion":
        nv = q.size
        return ExoMotion(q, np.zeros(nv), np.zeros(nv), iterations, residual, np.full((nv, nv), np.nan), False,
                         f"{problem} (residual {residual:.3e} after {iterations} iterations)")


@dataclass(frozen=True)
class ConstraintForces:
    """lam per closed interface: (f_x, f_z, m_y) of the human on the exo, world axes, about
    the interface frame origin; `origins` world positions (3,) of those origins."""

    planar: dict[str, np.ndarray]
    origins: dict[str, np.ndarray]
    rotations: dict[str, np.ndarray]  # world-from-interface rotation (x normal, y shear)


class Coupling:
    """The worn exoskeleton on one subject: attachment frames on a copy of the human model."""

    def __init__(self, human: HumanModel, exo: SpinalModel) -> None:
        self.human, self.exo = human, exo
        self.hmodel = pin.Model(human.model)
        self.emodel = exo.model
        self._exo_frames = {n: exo.frame_id(f"exo_interface_{n}") for n in INTERFACES}
        hdata, edata = self.hmodel.createData(), self.emodel.createData()
        pin.framesForwardKinematics(self.hmodel, hdata, human.q_neutral())
        pin.framesForwardKinematics(self.emodel, edata, exo.q_neutral())
        self._attach = {}
        for name in INTERFACES:
            segment = self.hmodel.frames[human.frame_id(INTERFACE_SEGMENT[name])]
            joint = segment.parentJoint
            placement = hdata.oMi[joint].actInv(edata.oMf[self._exo_frames[name]])
            frame = pin.Frame(f"exo_attach_{name}", joint, human.frame_id(INTERFACE_SEGMENT[name]), placement,
                              pin.FrameType.OP_FRAME)
            self._attach[name] = self.hmodel.addFrame(frame)
        self.hdata, self.edata = self.hmodel.createData(), self.emodel.createData()
        self._q_start = exo.q_neutral()

    def add_mass(self, interface: str, mass: float, at: np.ndarray | None = None) -> None:
        """`mass` (kg, a point) carried by the exo part welded at `interface`, at `at` (m, in the
        frame of the human segment there; None: that segment's COM). Seed 001 DC: +3 kg on the
        pelvis module. The weld fixes where that point sits on the exo part."""
        seg_id = self.human.frame_id(INTERFACE_SEGMENT[interface])
        point = self.human.segments[INTERFACE_SEGMENT[interface]].com if at is None else at
        com_joint = self.hmodel.frames[seg_id].placement.act(np.asarray(point, float))
        attach = self.hmodel.frames[self._attach[interface]].placement
        exo_frame = self.emodel.frames[self._exo_frames[interface]]
        point = exo_frame.placement.act(attach.actInv(com_joint))  # in the exo part's joint frame
        self.emodel = pin.Model(self.emodel)
        self.emodel.inertias[exo_frame.parentJoint] = (self.emodel.inertias[exo_frame.parentJoint]
                                                       + pin.Inertia(float(mass), point, np.zeros((3, 3))))
        self.edata = self.emodel.createData()

    # ------------------------------------------------------------------ human side
    def human_targets(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> dict[str, tuple]:
        """Per interface: (pose, planar Jacobian (3, nv), planar acceleration G_h a + k_h)."""
        model, data = self.hmodel, self.hdata
        pin.forwardKinematics(model, data, q, v, a)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        out = {}
        for name, fid in self._attach.items():
            jac = pin.getFrameJacobian(model, data, fid, _LWA)[PLANAR_ROWS]
            acc = pin.getFrameClassicalAcceleration(model, data, fid, _LWA)
            out[name] = (pin.SE3(data.oMf[fid]), jac, np.array([acc.linear[0], acc.linear[2], acc.angular[1]]))
        return out

    def attachment_poses(self) -> dict[str, pin.SE3]:
        """World poses of the human attachment frames at the last `human_targets` call."""
        return {n: pin.SE3(self.hdata.oMf[f]) for n, f in self._attach.items()}

    # ------------------------------------------------------------------ exo side
    def _exo_residual(self, q_e: np.ndarray, targets: dict) -> tuple[np.ndarray, np.ndarray]:
        model, data = self.emodel, self.edata
        pin.forwardKinematics(model, data, q_e)
        pin.computeJointJacobians(model, data, q_e)
        pin.updateFramePlacements(model, data)
        res, jac = [], []
        for name in CLOSED:
            fid = self._exo_frames[name]
            pose, target = data.oMf[fid], targets[name][0]
            d = pose.translation - target.translation
            dth = pin.log3(pose.rotation @ target.rotation.T)[1]  # world-y part of the misfit
            res.append([d[0], d[2], dth])
            jac.append(pin.getFrameJacobian(model, data, fid, _LWA)[PLANAR_ROWS])
        return np.concatenate(res), np.vstack(jac)

    def close(self, targets: dict, v_h: np.ndarray) -> ExoMotion:
        """Exo coordinates on the constraints (Newton from the last frame's), then rates
        (G_e qd_e = G_h qd_h) and accelerations (G_e qdd_e = G_h qdd_h + k_h - k_e).
        A closure that does not converge (a non-finite residual, a singular G_e, or still open
        after the iterations) is returned with `converged` False and leaves the next frame's
        Newton start where the last closed frame put it."""
        q_e = np.array(self._q_start, float)
        for iteration in range(1, _NEWTON_ITERATIONS + 1):
            res, jac = self._exo_residual(q_e, targets)
            residual = float(np.max(np.abs(res)))
            if not np.isfinite(residual):
                return ExoMotion.failed(q_e, iteration, residual, "non-finite constraint residual")
            if residual < _NEWTON_TOLERANCE:
                break
            try:
                q_e = q_e - np.linalg.solve(jac, res)
            except np.linalg.LinAlgError:
                return ExoMotion.failed(q_e, iteration, residual, "singular closure Jacobian")
        else:
            return ExoMotion.failed(q_e, _NEWTON_ITERATIONS, residual, "Newton did not close the loops")
        self._q_start = q_e
        g_h_v = np.concatenate([targets[n][1] for n in CLOSED]) @ v_h
        v_e = np.linalg.solve(jac, g_h_v)
        # k_e: the exo frames' classical accelerations at qdd_e = 0
        pin.forwardKinematics(self.emodel, self.edata, q_e, v_e, np.zeros(self.emodel.nv))
        drift = []
        for name in CLOSED:
            acc = pin.getFrameClassicalAcceleration(self.emodel, self.edata, self._exo_frames[name], _LWA)
            drift.append([acc.linear[0], acc.linear[2], acc.angular[1]])
        rhs = np.concatenate([targets[n][2] for n in CLOSED]) - np.concatenate(drift)
        a_e = np.linalg.solve(jac, rhs)
        return ExoMotion(q_e, v_e, a_e, iteration, residual, jac)

    def constraint_forces(self, motion: ExoMotion, device_forces: np.ndarray) -> ConstraintForces:
        """lam = G_e^-T (M_e qdd_e + C_e - tau_dev): eq. (21) with the exo motion known."""
        tau = pin.rnea(self.emodel, self.edata, motion.q, motion.v, motion.a)
        lam = np.linalg.solve(motion.jacobian.T, tau - device_forces)
        pin.updateFramePlacements(self.emodel, self.edata)
        planar = {name: lam[3 * k:3 * k + 3] for k, name in enumerate(CLOSED)}
        origins = {n: self.edata.oMf[self._exo_frames[n]].translation.copy() for n in INTERFACES}
        rotations = {n: self.edata.oMf[self._exo_frames[n]].rotation.copy() for n in INTERFACES}
        return ConstraintForces(planar, origins, rotations)

    def solve(self, q: np.ndarray, v: np.ndarray, a: np.ndarray,
              device_forces) -> tuple[ExoMotion, ConstraintForces | None]:
        """One frame: close the loops at the human state and solve for the constraint forces
        (None when the closure did not converge: see `motion.problem`).
        `device_forces(motion) -> (nv_e,)` gives the passive elements' generalized forces."""
        targets = self.human_targets(q, v, a)
        motion = self.close(targets, v)
        if not motion.converged:
            return motion, None
        return motion, self.constraint_forces(motion, device_forces(motion))


__all__ = ["CLOSED", "INTERFACE_SEGMENT", "ConstraintForces", "Coupling", "ExoMotion"]
