"""Newton-Euler bookkeeping: momentum rates of the bodies and the wrenches that close them.

All wrenches here are (force, moment) pairs in world axes; moments are about the world origin
unless a function says otherwise. A plate's wrench is what the plate exerts on what stands on
it, about the plate's origin (CONTRACT.md, Force plates).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from exo_core.lab.posture import KinematicTrajectory

GRAVITY = np.array([0.0, 0.0, -9.81])


@dataclass(frozen=True)
class MomentumRate:
    """Per frame (T, 3): mass-weighted COM, rate of linear momentum, rate of angular momentum
    about the world origin; `mass` the total (kg)."""

    mass: float
    com: np.ndarray
    linear: np.ndarray
    angular: np.ndarray

    def __add__(self, other: "MomentumRate") -> "MomentumRate":
        m = self.mass + other.mass
        return MomentumRate(m, (self.mass * self.com + other.mass * other.com) / m,
                            self.linear + other.linear, self.angular + other.angular)

    def external_wrench(self) -> tuple[np.ndarray, np.ndarray]:
        """The non-gravity external wrench (about the origin) this motion needs."""
        weight = self.mass * GRAVITY
        return self.linear - weight, self.angular - np.cross(self.com, weight)


def human_momentum_rate(model: pin.Model, traj: KinematicTrajectory) -> MomentumRate:
    """Pinocchio centroidal dynamics (dh_G/dt) moved to the world origin: K_O' = K_G' + c x L'
    (the c' x L term vanishes because L = m c')."""
    data = model.createData()
    n = traj.q.shape[0]
    com, linear, angular = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    for k in range(n):  # one C++ call per frame; the centroidal rate has no batched form
        dh = pin.computeCentroidalMomentumTimeVariation(model, data, traj.q[k], traj.v[k], traj.a[k])
        com[k], linear[k], angular[k] = data.com[0], dh.linear, dh.angular
    angular = angular + np.cross(com, linear)
    return MomentumRate(float(data.mass[0]), com, linear, angular)


def about_point(moment_origin: np.ndarray, force: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Moment about `point` of a wrench given about the world origin."""
    return moment_origin - np.cross(point, force)


def residual(rate: MomentumRate, wrenches: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """(T, 6) Newton-Euler residual: sum of external wrenches (about the origin) + gravity -
    momentum rate."""
    need_force, need_moment = rate.external_wrench()
    force = sum(f for f, _ in wrenches) - need_force
    moment = sum(m for _, m in wrenches) - need_moment
    return np.column_stack([force, moment])


def net_joint_moments(model: pin.Model, traj: KinematicTrajectory,
                      wrenches: list[tuple[int, np.ndarray, np.ndarray]]) -> np.ndarray:
    """Inverse dynamics with external wrenches: (T, nv) generalized forces the joints supply.

    `wrenches` are (joint id of the body they act on, force (T, 3), moment about the world
    origin (T, 3)), world axes. The first six entries (the free-flyer root) are what no real
    force supplied: zero when the wrenches close the body's Newton-Euler equations.
    """
    data = model.createData()
    out = np.empty((traj.q.shape[0], model.nv))
    for k in range(traj.q.shape[0]):
        pin.forwardKinematics(model, data, traj.q[k])
        fext = [pin.Force.Zero() for _ in range(model.njoints)]
        for joint, force, moment in wrenches:
            fext[joint] = fext[joint] + data.oMi[joint].actInv(pin.Force(force[k], moment[k]))
        out[k] = pin.rnea(model, data, traj.q[k], traj.v[k], traj.a[k], fext)
    return out
