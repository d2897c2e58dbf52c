"""The OpenSim peer of the fitting: the same body and markers as an OpenSim 4.6 model, solved
by OpenSim's own InverseKinematicsSolver.

The OpenSim model is built programmatically from the Pinocchio model the suite fits (so the
segment lengths, joint centres and axes are the same numbers, from the same anthropometry):
one OpenSim body per Pinocchio joint, the free flyer as a FreeJoint on ground, each 1-DoF
revolute as a CustomJoint whose single rotation axis is the Pinocchio axis (the other two
spatial-transform axes held at 0), placed at the Pinocchio joint placement, with the same
limits as ranges (not clamped, see `_set_limits`). Markers are the suite's calibrated layout, on the body of their segment's
joint, with the suite's a_i as OpenSim marker weights.

OpenSim IK minimises the weighted marker distances only (no orientation term), so it is the
peer of eq. (1) with b_i = 0; comparisons must fit the suite with `Weights.without_orientation`.
Inertia does not enter IK; every body gets a small nominal mass so OpenSim accepts the model.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from exo_core.kinematics.calibration import MarkerLayout

_NOMINAL_MASS = 1.0
_NOMINAL_INERTIA = 0.01


class PeerError(RuntimeError):
    """The OpenSim model could not be built or solved; says what and why."""

    def __init__(self, what: str, problem: str) -> None:
        super().__init__(f"{what}: {problem}")
        self.what = what
        self.problem = problem


_ENV_KEYS = ("LD_LIBRARY_PATH", "PATH", "SIMBODY_HOME")


def import_opensim():
    """The opensim module, imported on first use (only the peer needs it).

    Importing opensim 4.6 rewrites this process's LD_LIBRARY_PATH (dropping the ROS library
    folders), PATH and SIMBODY_HOME; child processes started afterwards (an `exo` command, a
    node) then cannot load rclpy. The loader read LD_LIBRARY_PATH at start-up, so putting the
    variables back changes nothing for this process and keeps its children working."""
    saved = {key: os.environ.get(key) for key in _ENV_KEYS}
    import opensim

    for key, value in saved.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value
    return opensim


def _vec3(v) -> "object":
    return import_opensim().Vec3(float(v[0]), float(v[1]), float(v[2]))


def _revolute_axis(joint: pin.JointModel) -> np.ndarray:
    """Unit axis of a 1-DoF revolute Pinocchio joint (aligned or unaligned)."""
    short = joint.shortname()
    for letter, axis in (("RX", (1, 0, 0)), ("RY", (0, 1, 0)), ("RZ", (0, 0, 1))):
        if short == f"JointModel{letter}":
            return np.array(axis, dtype=float)
    if short == "JointModelRevoluteUnaligned":
        return np.asarray(joint.extract().axis, dtype=float)
    raise PeerError("joint", f"{short} has no OpenSim counterpart here (1-DoF revolutes and a free flyer only)")


def _orthonormal(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    b = np.cross(axis, helper)
    b /= np.linalg.norm(b)
    return b, np.cross(axis, b)


def _frame_rotation_xyz(rotation: np.ndarray) -> "object":
    """OpenSim PhysicalOffsetFrame orientation: body-fixed X-Y-Z angles."""
    return _vec3(Rotation.from_matrix(rotation).as_euler("XYZ"))


@dataclass
class OpenSimPeer:
    """An OpenSim model mirroring a Pinocchio model plus a marker layout."""

    model: object  # opensim.Model
    joint_names: tuple[str, ...]  # Pinocchio names of the revolute coordinates
    free_flyer: str | None  # name of the OpenSim FreeJoint, if any
    marker_labels: tuple[str, ...]
    weights: dict[str, float]

    @staticmethod
    def build(model: pin.Model, layout: MarkerLayout, weights: dict[str, float]) -> "OpenSimPeer":
        osim = import_opensim()
        om = osim.Model()
        om.setName("exo_peer")
        bodies: dict[int, object] = {0: om.getGround()}
        names, free = [], None
        for j in range(1, model.njoints):
            joint = model.joints[j]
            body = osim.Body(f"b_{model.names[j]}", _NOMINAL_MASS, osim.Vec3(0),
                             osim.Inertia(_NOMINAL_INERTIA, _NOMINAL_INERTIA, _NOMINAL_INERTIA))
            om.addBody(body)
            parent = bodies[model.parents[j]]
            place = model.jointPlacements[j]
            if joint.shortname() == "JointModelFreeFlyer":
                osim_joint = osim.FreeJoint(model.names[j], parent, _vec3(place.translation),
                                            _frame_rotation_xyz(place.rotation), body, osim.Vec3(0), osim.Vec3(0))
                free = model.names[j]
            else:
                osim_joint = _custom_revolute(osim, model, j, parent, body, place)
                names.append(model.names[j])
            om.addJoint(osim_joint)
            bodies[j] = body
        index = layout.index()
        for label in layout.labels:
            i = index[label]
            frame = model.frames[model.getFrameId(layout.segments[i])]
            location = frame.placement.act(layout.local[i])
            om.addMarker(osim.Marker(label, bodies[frame.parentJoint], _vec3(location)))
        om.finalizeFromProperties()
        _set_limits(om, model, names)
        om.finalizeConnections()
        return OpenSimPeer(om, tuple(names), free, layout.labels, {label: float(weights.get(label, 1.0)) for label in layout.labels})

    def solve(
        self, model: pin.Model, labels: tuple[str, ...], markers: np.ndarray, q_start: np.ndarray,
        accuracy: float = 1e-8,
    ) -> np.ndarray:
        """OpenSim IK over frames: markers (T, N, 3) under `labels` (NaN = not seen).

        Starts from the Pinocchio configuration q_start (so both solvers begin in the same
        basin); returns the revolute coordinates (T, len(joint_names)), in joint_names order.
        """
        osim = import_opensim()
        table = osim.TimeSeriesTableVec3()
        column = {label: k for k, label in enumerate(labels)}
        used = [label for label in self.marker_labels if label in column]
        table.setColumnLabels(used)
        # Rows at t = 0, 1, 2, ...: the frame index, so no float time lookup can pick a neighbour.
        for t, frame in enumerate(markers):
            row = osim.RowVectorVec3(len(used))
            for k, label in enumerate(used):
                p = frame[column[label]]
                row[k] = osim.Vec3(float(p[0]), float(p[1]), float(p[2])) if np.all(np.isfinite(p)) else \
                    osim.Vec3(float("nan"), float("nan"), float("nan"))
            table.appendRow(float(t), row)
        weight_set = osim.SetMarkerWeights()
        for label in used:
            weight_set.cloneAndAppend(osim.MarkerWeight(label, self.weights[label]))
        reference = osim.MarkersReference(table, weight_set)
        state = self.model.initSystem()
        self._set_state(model, state, q_start)
        solver = osim.InverseKinematicsSolver(self.model, reference, osim.SimTKArrayCoordinateReference(), float("inf"))
        solver.setAccuracy(accuracy)
        state.setTime(0.0)
        solver.assemble(state)
        coords = self.model.getCoordinateSet()
        out = np.empty((len(markers), len(self.joint_names)))
        for k in range(len(markers)):
            state.setTime(float(k))  # rows are stored at t = k (see above)
            solver.track(state)
            out[k] = [coords.get(name).getValue(state) for name in self.joint_names]
        return out

    def _set_state(self, model: pin.Model, state: object, q: np.ndarray) -> None:
        coords = self.model.getCoordinateSet()
        for name in self.joint_names:
            coords.get(name).setValue(state, float(q[model.idx_qs[model.getJointId(name)]]), False)
        if self.free_flyer is not None:
            j = model.getJointId(self.free_flyer)
            base = pin.XYZQUATToSE3(q[model.idx_qs[j]: model.idx_qs[j] + 7])
            relative = model.jointPlacements[j].inverse() * base  # the FreeJoint's own motion
            angles = Rotation.from_matrix(relative.rotation).as_euler("XYZ")
            joint = self.model.getJointSet().get(self.free_flyer)
            for k in range(3):
                joint.get_coordinates(k).setValue(state, float(angles[k]), False)
                joint.get_coordinates(k + 3).setValue(state, float(relative.translation[k]), False)
        self.model.assemble(state)


def _custom_revolute(osim, model: pin.Model, j: int, parent, body, place: pin.SE3):
    """A CustomJoint turning about the Pinocchio axis, one coordinate named as the joint."""
    axis = _revolute_axis(model.joints[j])
    b, c = _orthonormal(axis)
    transform = osim.SpatialTransform()
    name = model.names[j]
    for k, direction in enumerate((axis, b, c)):
        axis_fn = transform.updTransformAxis(k)
        axis_fn.setAxis(_vec3(direction))
        if k == 0:
            axis_fn.setCoordinateNames(osim.ArrayStr(name, 1))
            axis_fn.set_function(osim.LinearFunction(1.0, 0.0))
        else:
            axis_fn.set_function(osim.Constant(0.0))
    for k in range(3, 6):
        transform.updTransformAxis(k).set_function(osim.Constant(0.0))
    return osim.CustomJoint(name, parent, _vec3(place.translation), _frame_rotation_xyz(place.rotation),
                            body, osim.Vec3(0), osim.Vec3(0), transform)


def _set_limits(om, model: pin.Model, names: list[str]) -> None:
    """The Pinocchio limits as the OpenSim coordinate ranges, not clamped: with clamped
    coordinates OpenSim 4.6's assembler stopped ~1 mm short of the minimum on clean data
    (errors up to 1 deg), unclamped it lands on it exactly. So the peer holds only where no
    limit is active; tests check that."""
    coords = om.updCoordinateSet()
    for name in names:
        j = model.getJointId(name)
        coordinate = coords.get(name)
        coordinate.setRangeMin(float(max(model.lowerPositionLimit[model.idx_qs[j]], -10.0)))
        coordinate.setRangeMax(float(min(model.upperPositionLimit[model.idx_qs[j]], 10.0)))
        coordinate.setDefaultClamped(False)
