"""Inverse-dynamics helpers on a Pinocchio model: RNEA, point Jacobians, net joint moments.

Conventions: generalized velocities of a free-flyer model are Pinocchio's (the first six are
the root's linear and angular velocity in the root frame); point Jacobians map them to the
world-axes linear velocity of a material point of a body, so a world-axes force f applied at
that point contributes J^T f to the generalized forces.

The equation of motion with external point forces f_k and actuation tau_act:
    M(q) qdd + h(q, v) = tau_act + sum_k J_k(q)^T f_k
so tau_id = rnea(q, v, qdd) is what actuation and contact must supply together, and the net
joint moments are tau_id - sum_k J_k^T f_k on the actuated coordinates. On the six root
coordinates that remainder is what no real force supplied: the residual.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin


class DynamicsError(ValueError):
    """The kinematic state does not fit the model (names the quantity and the sizes)."""

    def __init__(self, what: str, expected: int, got: int) -> None:
        super().__init__(f"{what}: expected size {expected}, got {got}")
        self.what, self.expected, self.got = what, expected, got


@dataclass(frozen=True)
class KinematicState:
    """Generalized positions, velocities and accelerations of one model."""

    q: np.ndarray
    v: np.ndarray
    a: np.ndarray

    def check(self, model: pin.Model) -> None:
        for what, arr, n in (("q", self.q, model.nq), ("v", self.v, model.nv), ("a", self.a, model.nv)):
            if arr.shape != (n,):
                raise DynamicsError(what, n, int(np.size(arr)))
            if not np.all(np.isfinite(arr)):
                raise DynamicsError(f"{what} (non-finite entries)", n, int(np.size(arr)))


def inverse_dynamics(model: pin.Model, data: pin.Data, state: KinematicState) -> np.ndarray:
    """tau_id = M qdd + h: the generalized forces the motion needs (nv,).

    Also leaves `data` with joint placements and Jacobians at q, which the point Jacobians
    below read, so call this first in a frame.
    """
    state.check(model)
    tau = pin.rnea(model, data, state.q, state.v, state.a).copy()
    pin.computeJointJacobians(model, data, state.q)
    pin.updateFramePlacements(model, data)
    return tau


def point_jacobians(model: pin.Model, data: pin.Data, joint_id: int, points_world: np.ndarray) -> np.ndarray:
    """(n, 3, nv) linear Jacobians of material points of the body of `joint_id`.

    `points_world` (n, 3) are the points' current world positions; they move with the body.
    v_p = v_o + w x (p - o), in world axes: J_p = J_v - [p - o]x J_w.
    """
    j6 = pin.getJointJacobian(model, data, joint_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    origin = data.oMi[joint_id].translation
    r = np.asarray(points_world, float).reshape(-1, 3) - origin
    jv, jw = j6[:3], j6[3:]
    # [r]x jw per point, written out so all points go in one numpy expression.
    cross = np.stack(
        [
            r[:, 1, None] * jw[2] - r[:, 2, None] * jw[1],
            r[:, 2, None] * jw[0] - r[:, 0, None] * jw[2],
            r[:, 0, None] * jw[1] - r[:, 1, None] * jw[0],
        ],
        axis=1,
    )
    return jv[None] - cross


def generalized_from_forces(jacobians: np.ndarray, forces: np.ndarray) -> np.ndarray:
    """sum_k J_k^T f_k for (n, 3, nv) Jacobians and (n, 3) world forces (nv,)."""
    return np.einsum("kin,ki->n", jacobians, forces)


def net_joint_moments(tau_id: np.ndarray, tau_external: np.ndarray) -> np.ndarray:
    """Generalized forces the body's own actuators supply: tau_id - sum J^T f_ext (nv,).

    On a free-flyer model entries 0..5 are the root residual (zero when the external forces
    balance the motion); the rest are the net joint moments in the model's joint axes.
    """
    return tau_id - tau_external
