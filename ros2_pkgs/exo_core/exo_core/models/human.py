"""Whole-body human model (Pinocchio) scaled to a subject with de Leva (1996) parameters.

Frames and conventions (CONTRACT.md): `world` has z up, x the facing direction in the
calibration trial, y to the subject's left. In `q_neutral()` the subject stands upright facing
+x, every joint angle 0, soles on the floor z = 0, the pelvis above the origin. The floating base
(JointModelFreeFlyer, "root_joint") carries the `pelvis` body, whose frame origin is the midpoint
of the hip joint centres (MIDH). Every segment has a BODY frame named as the contract's segments
(`pelvis`, `trunk_mid`, `trunk_upper`, `head`, `r_thigh`, ...), origin at its proximal joint
centre, axes parallel to `world` at neutral (see exo_core.subject).

Joint axes are chosen so that the contract's signs hold: flexion positive at hip, knee and lumbar,
dorsiflexion positive at the ankle. A positive hip flexion raises the thigh forward (axis -y), a
positive knee flexion swings the shank backward (+y), a positive dorsiflexion raises the toes
(-y), a positive lumbar/thoracic/neck flexion bends the trunk/head forward (+y), a positive
shoulder/elbow flexion raises the arm/hand forward (-y). Hip adduction/rotation: positive is
adduction / internal rotation on both sides, so their axes mirror (+x/+z right, -x/-z left);
lumbar_bending is about +x (positive tilts the trunk to the subject's right) and
lumbar_rotation about +z (positive turns the trunk to the left).
Three-DoF joints are chains of single-axis revolutes through massless links
(`<joint>_link`), in the order flexion, adduction/bending, rotation.

The hands are lumped into the forearms; the arms have one flexion DoF per joint.
The sagittal 11-DoF variant of seed 001 section 3.1 is not built separately: for the symmetric
lifts of seed 001 the 3D model with r = l coordinates (and the frontal/transverse DoFs at 0) has
the same sagittal dynamics as the lumped model (the lumped legs/arms are the sum of the two
sides), while keeping the contract's _r/_l joint names and the 3D marker clusters the fitter uses.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from exo_core.models.urdf import JointSpec, LinkSpec, PointSpec, TreeSpec, build_model, write_urdf
from exo_core.subject import BodyGeometry, SegmentParameters, Subject, body_geometry, segment_parameters

SIDES: tuple[str, ...] = ("r", "l")
_SIGN = {"r": -1.0, "l": 1.0}  # y of the subject's right / left side
_SOLE_STATIONS = 5  # heel to toe
_THIGH_STATIONS = 9  # proximal to distal along the posterior thigh
_THIGH_RANGE = (0.1, 0.9)  # fraction of thigh length covered by the posterior line

# (coordinate, axis on the right side, axis on the left side)
_HIP = (("hip_flexion", (0, -1, 0), (0, -1, 0)),
        ("hip_adduction", (1, 0, 0), (-1, 0, 0)),
        ("hip_rotation", (0, 0, 1), (0, 0, -1)))
_LUMBAR = (("lumbar_flexion", (0, 1, 0)), ("lumbar_bending", (1, 0, 0)), ("lumbar_rotation", (0, 0, 1)))


@dataclass(frozen=True)
class HumanModel:
    """A subject's model: Pinocchio model, its tree description, and name -> index maps."""

    subject: Subject
    tree: TreeSpec
    model: pin.Model
    geometry: BodyGeometry
    segments: dict[str, SegmentParameters]
    joint_names: tuple[str, ...]
    idx_q: dict[str, int]
    idx_v: dict[str, int]
    contact_points: dict[str, tuple[str, np.ndarray]]  # name -> (segment, xyz in segment frame)

    @property
    def pelvis_height(self) -> float:
        """Height of MIDH above the floor in the neutral posture."""
        g = self.geometry
        return g.ankle_height + self.segments["r_shank"].length + self.segments["r_thigh"].length

    def q_neutral(self) -> np.ndarray:
        """Standing upright, facing +x, all joint angles 0, soles on z = 0."""
        q = pin.neutral(self.model)
        q[:3] = (0.0, 0.0, self.pelvis_height)
        return q

    def frame_id(self, name: str) -> int:
        if not self.model.existFrame(name):
            raise KeyError(f"human model of {self.subject.id} has no frame {name!r}")
        return self.model.getFrameId(name)

    def frame_positions(self, q: np.ndarray, names: list[str] | tuple[str, ...]) -> np.ndarray:
        """World positions (N, 3) of the named frames at posture q."""
        data = self.model.createData()
        pin.framesForwardKinematics(self.model, data, q)
        return np.array([data.oMf[self.frame_id(n)].translation for n in names])

    def write_urdf(self, path: str | Path) -> Path:
        """An equivalent URDF (load it with a JointModelFreeFlyer root)."""
        return write_urdf(self.tree, path)


def _link(seg: SegmentParameters) -> LinkSpec:
    return LinkSpec(seg.name, seg.mass, tuple(seg.com), np.array(seg.inertia))


def _chain(names_axes, parent: str, child: str, xyz, suffix: str = "") -> tuple[list[JointSpec], list[LinkSpec]]:
    """Consecutive single-axis revolutes at one joint centre; massless links between them."""
    joints: list[JointSpec] = []
    links: list[LinkSpec] = []
    current = parent
    for k, (name, axis) in enumerate(names_axes):
        last = k == len(names_axes) - 1
        nxt = child if last else f"{name}{suffix}_link"
        joints.append(JointSpec(f"{name}{suffix}", "revolute", current, nxt, xyz=tuple(xyz) if k == 0 else (0.0, 0.0, 0.0),
                                axis=tuple(float(a) for a in axis)))
        if not last:
            links.append(LinkSpec(nxt))
        current = nxt
    return joints, links


def _axial(seg: dict[str, SegmentParameters]) -> tuple[list[JointSpec], list[LinkSpec]]:
    joints, links = _chain(_LUMBAR, "pelvis", "trunk_mid", (0.0, 0.0, seg["pelvis"].length))
    for name, parent, child in (("thoracic_flexion", "trunk_mid", "trunk_upper"), ("neck_flexion", "trunk_upper", "head")):
        joints.append(JointSpec(name, "revolute", parent, child, xyz=(0.0, 0.0, seg[parent].length), axis=(0.0, 1.0, 0.0)))
    links += [_link(seg[n]) for n in ("trunk_mid", "trunk_upper", "head")]
    return joints, links


def _leg(side: str, seg: dict[str, SegmentParameters], geo: BodyGeometry) -> tuple[list[JointSpec], list[LinkSpec]]:
    """One builder for both legs: the side only mirrors y and the frontal/transverse axes."""
    axes = [(name, ax_r if side == "r" else ax_l) for name, ax_r, ax_l in _HIP]
    joints, links = _chain(axes, "pelvis", f"{side}_thigh", (0.0, _SIGN[side] * geo.hip_half_width, 0.0), f"_{side}")
    joints += [
        JointSpec(f"knee_flexion_{side}", "revolute", f"{side}_thigh", f"{side}_shank",
                  xyz=(0.0, 0.0, -seg[f"{side}_thigh"].length), axis=(0.0, 1.0, 0.0)),
        JointSpec(f"ankle_dorsiflexion_{side}", "revolute", f"{side}_shank", f"{side}_foot",
                  xyz=(0.0, 0.0, -seg[f"{side}_shank"].length), axis=(0.0, -1.0, 0.0)),
    ]
    links += [_link(seg[f"{side}_{n}"]) for n in ("thigh", "shank", "foot")]
    return joints, links


def _arm(side: str, seg: dict[str, SegmentParameters], geo: BodyGeometry) -> tuple[list[JointSpec], list[LinkSpec]]:
    shoulder = (0.0, _SIGN[side] * geo.shoulder_half_width, seg["trunk_upper"].length - geo.shoulder_drop)
    # Elbow range 0..2.6 rad (about 150 deg, the usual active flexion range; our choice, no source).
    joints = [
        JointSpec(f"shoulder_flexion_{side}", "revolute", "trunk_upper", f"{side}_upper_arm", xyz=shoulder, axis=(0.0, -1.0, 0.0)),
        JointSpec(f"elbow_flexion_{side}", "revolute", f"{side}_upper_arm", f"{side}_forearm",
                  xyz=(0.0, 0.0, -seg[f"{side}_upper_arm"].length), axis=(0.0, -1.0, 0.0), lower=0.0, upper=2.6),
    ]
    return joints, [_link(seg[f"{side}_upper_arm"]), _link(seg[f"{side}_forearm"])]


def model_contact_points(subject: Subject) -> dict[str, tuple[str, np.ndarray]]:
    """Named contact points: per foot a 2 x 5 sole grid, per thigh a posterior surface line, grips.

    `<s>_sole_<i>_<lat|med>`: i = 1 (heel) .. 5 (toe tip), on the sole (z = -ankle height) in the
    foot frame, lateral and medial rows. `<s>_thigh_post_<k>`: k = 1 (proximal) .. 9, on the
    posterior thigh surface in the thigh frame, from 10 % to 90 % of the thigh length.
    `<s>_grip`: the hand's grip point (box handles) in the forearm frame.
    """
    geo = body_geometry(subject)
    thigh = segment_parameters(subject)["r_thigh"].length
    out: dict[str, tuple[str, np.ndarray]] = {}
    for s in SIDES:
        lateral = _SIGN[s]  # lateral is -y on the right, +y on the left
        for i, x in enumerate(np.linspace(geo.heel_x, geo.toe_x, _SOLE_STATIONS), start=1):
            for tag, sgn in (("lat", lateral), ("med", -lateral)):
                out[f"{s}_sole_{i}_{tag}"] = (f"{s}_foot", np.array([x, sgn * geo.sole_half_width, -geo.ankle_height]))
        for k, f in enumerate(np.linspace(*_THIGH_RANGE, _THIGH_STATIONS), start=1):
            out[f"{s}_thigh_post_{k}"] = (f"{s}_thigh", np.array([-geo.thigh_posterior_depth, 0.0, -f * thigh]))
        out[f"{s}_grip"] = (f"{s}_forearm", np.array([0.0, 0.0, -geo.grip]))
    return out


def human_tree(subject: Subject) -> TreeSpec:
    """The kinematic tree of `subject` (shared by the Pinocchio model and the URDF)."""
    seg = segment_parameters(subject)
    geo = body_geometry(subject)
    joints, links = _axial(seg)
    for side in SIDES:
        for part in (_leg(side, seg, geo), _arm(side, seg, geo)):
            joints += part[0]
            links += part[1]
    points = tuple(PointSpec(n, s, tuple(p)) for n, (s, p) in model_contact_points(subject).items())
    return TreeSpec(f"human_{subject.id}", "pelvis", "free", (_link(seg["pelvis"]), *links), tuple(joints), points)


def build_human(subject: Subject) -> HumanModel:
    """The subject's floating-base Pinocchio model with contract frame and joint names."""
    tree = human_tree(subject)
    model = build_model(tree)
    # In velocity order (depth-first), which need not be the order the tree lists them in.
    names = tuple(sorted(tree.coordinate_names(), key=lambda n: model.idx_vs[model.getJointId(n)]))
    idx_q = {n: model.idx_qs[model.getJointId(n)] for n in names}
    idx_v = {n: model.idx_vs[model.getJointId(n)] for n in names}
    return HumanModel(subject, tree, model, body_geometry(subject), segment_parameters(subject), names, idx_q, idx_v,
                      model_contact_points(subject))
