"""OpenSim 4.6 inverse dynamics on the suite's human model: an independent check of the net
joint moments (pinocchio RNEA minus the Jacobian-transposed contact forces).

The OpenSim model is built from the same `TreeSpec` as the Pinocchio model (models/urdf.py):
each link a Body with the same mass, COM and inertia about the COM; each revolute joint a
PinJoint whose parent offset frame sits at the joint's `xyz` in the parent link and whose two
offset frames turn the PinJoint's z axis onto the joint axis; the free root a FreeJoint.
External forces: one PrescribedForce per loaded body, the resultant force at the body-frame
origin plus the moment about it, both in ground axes. Gravity: world -z.

Only the revolute coordinates are compared: their generalized force is the moment about the
joint axis in both programs, while the root's coordinates are parametrised differently (OpenSim
body-fixed XYZ Euler angles, Pinocchio a quaternion and body-frame twists). Root motion is
therefore held still (zero root velocity and acceleration) in the comparison; the joints may move.
The intermediate massless links of 3-DoF joints get 1e-9 kg (Simbody needs a mass on every body
with a mobilizer); its effect is ~1e-8 N m, far below the 1e-3 N m test tolerance.

Imports opensim lazily: the suite itself never needs it, only the peer test does.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from exo_core.peers.opensim_peer import import_opensim
from exo_core.models.human import HumanModel

_TINY_MASS = 1e-9
_TINY_INERTIA = 1e-12


class PeerError(RuntimeError):
    """The OpenSim peer cannot represent this model or state (says which element)."""

    def __init__(self, element: str, problem: str) -> None:
        super().__init__(f"OpenSim peer, {element}: {problem}")
        self.element = element
        self.problem = problem


@dataclass(frozen=True)
class BodyLoad:
    """Resultant external force on a body at its frame origin, and moment about it; world axes."""

    force: np.ndarray
    moment: np.ndarray


def _z_to_axis(axis: np.ndarray) -> np.ndarray:
    """A rotation matrix whose z column is `axis`."""
    z = np.asarray(axis, float) / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _xyz_body_fixed(R: np.ndarray) -> np.ndarray:
    """Body-fixed X-Y-Z Euler angles of R = Rx(a) Ry(b) Rz(c) (OpenSim's frame orientation)."""
    b = np.arcsin(np.clip(R[0, 2], -1.0, 1.0))
    a = np.arctan2(-R[1, 2], R[2, 2])
    c = np.arctan2(-R[0, 1], R[0, 0])
    return np.array([a, b, c])


def _vec3(osim, v) -> "osim.Vec3":
    return osim.Vec3(float(v[0]), float(v[1]), float(v[2]))


def _body(osim, link) -> "osim.Body":
    mass = link.mass if link.mass > 0 else _TINY_MASS
    inertia = np.asarray(link.inertia, float) if link.mass > 0 else np.eye(3) * _TINY_INERTIA
    I = osim.Inertia(*(float(inertia[i, i]) for i in range(3)),
                     float(inertia[0, 1]), float(inertia[0, 2]), float(inertia[1, 2]))
    return osim.Body(link.name, float(mass), _vec3(osim, link.com), I)


class OpenSimHuman:
    """The OpenSim twin of a HumanModel; `inverse_dynamics` returns joint moments by name."""

    def __init__(self, human: HumanModel) -> None:
        osim = import_opensim()  # keeps the loader environment of child processes intact

        self._osim = osim
        self.human = human
        tree = human.tree
        model = osim.Model()
        model.setName(f"{tree.name}_opensim_peer")
        model.setGravity(osim.Vec3(0.0, 0.0, -9.81))
        self.bodies: dict[str, object] = {}
        for link in tree.links:
            body = _body(osim, link)
            model.addBody(body)
            self.bodies[link.name] = body
        root = osim.FreeJoint("root_joint", model.getGround(), self.bodies[tree.root])
        model.addJoint(root)
        from exo_core.models.urdf import depth_first

        for joint in depth_first(tree):
            if joint.kind != "revolute" or not np.allclose(joint.rotation, np.eye(3)):
                raise PeerError(f"joint {joint.name}", f"kind {joint.kind} / rotated frames not mapped")
            turn = _xyz_body_fixed(_z_to_axis(joint.axis))
            pin_joint = osim.PinJoint(joint.name, self.bodies[joint.parent], _vec3(osim, joint.xyz),
                                      _vec3(osim, turn), self.bodies[joint.child], osim.Vec3(0.0),
                                      _vec3(osim, turn))
            pin_joint.upd_coordinates(0).setName(joint.name)
            model.addJoint(pin_joint)
        self._loads: dict[str, object] = {}
        for name, body in self.bodies.items():
            force = osim.PrescribedForce(f"load_{name}", body)
            force.setPointIsInGlobalFrame(False)
            force.setForceIsInGlobalFrame(True)
            force.setPointFunctions(osim.Constant(0.0), osim.Constant(0.0), osim.Constant(0.0))
            force.setForceFunctions(osim.Constant(0.0), osim.Constant(0.0), osim.Constant(0.0))
            force.setTorqueFunctions(osim.Constant(0.0), osim.Constant(0.0), osim.Constant(0.0))
            model.addForce(force)
            self._loads[name] = force
        self.model = model
        self.model.finalizeConnections()

    def _set_loads(self, loads: Mapping[str, BodyLoad]) -> None:
        osim = self._osim
        for name, force in self._loads.items():
            load = loads.get(name, BodyLoad(np.zeros(3), np.zeros(3)))
            force.setForceFunctions(*(osim.Constant(float(x)) for x in load.force))
            force.setTorqueFunctions(*(osim.Constant(float(x)) for x in load.moment))

    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray,
                         loads: Mapping[str, BodyLoad]) -> dict[str, float]:
        """Generalized forces of the revolute coordinates (N m) for the Pinocchio state (q, v, a)."""
        osim = self._osim
        if np.any(np.abs(v[:6]) > 0) or np.any(np.abs(a[:6]) > 0):
            raise PeerError("root", "root velocity and acceleration must be zero (see module doc)")
        self._set_loads(loads)
        state = self.model.initSystem()
        R = _quaternion_matrix(q[3:7])
        root_values = np.concatenate([_xyz_body_fixed(R), q[:3]])
        root = self.model.getJointSet().get("root_joint")
        for k in range(6):
            root.get_coordinates(k).setValue(state, float(root_values[k]), False)
        coords = self.model.getCoordinateSet()
        for name in self.human.joint_names:
            coords.get(name).setValue(state, float(q[self.human.idx_q[name]]), False)
            coords.get(name).setSpeedValue(state, float(v[self.human.idx_v[name]]))
        self.model.assemble(state)
        self.model.realizeVelocity(state)
        udot = osim.Vector(state.getNU(), 0.0)
        for name in self.human.joint_names:
            udot.set(_u_index(self.model, state, name),
                     float(a[self.human.idx_v[name]]))
        tau = osim.InverseDynamicsSolver(self.model).solve(state, udot)
        return {name: float(tau.get(_u_index(self.model, state, name))) for name in self.human.joint_names}


def _u_index(model, state, name: str) -> int:
    """Index of a coordinate's speed in the state's u vector, found by probing: set that speed
    alone and see which entry of u moves (OpenSim's Python API does not expose the map)."""
    coord = model.getCoordinateSet().get(name)
    saved = coord.getSpeedValue(state)
    coord.setSpeedValue(state, 12345.0)
    u = state.getU()
    index = [k for k in range(u.size()) if u.get(k) == 12345.0]
    coord.setSpeedValue(state, saved)
    if len(index) != 1:
        raise PeerError(f"coordinate {name}", "speed index not found")
    return index[0]


def _quaternion_matrix(quat_xyzw: np.ndarray) -> np.ndarray:
    x, y, z, w = (float(c) for c in quat_xyzw / np.linalg.norm(quat_xyzw))
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
