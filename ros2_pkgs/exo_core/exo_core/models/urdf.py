"""One kinematic-tree description, two outputs: a Pinocchio model and the equivalent URDF.

The human and the spinal exoskeleton are described once as a `TreeSpec` (links with inertial
parameters, joints in depth-first order, extra named points); `build_model` turns it into a
`pin.Model` directly and `urdf_text` writes the same tree as URDF, so the URDF that other tools
load (pin.buildModelFromUrdf, MuJoCo) has exactly the dynamics the suite uses.

URDF conventions kept here: a child link's frame is its joint frame; a joint's `xyz`/`rotation`
place that frame in the parent link's frame; `axis` is in the joint frame; inertial parameters
are the COM in the link frame and the inertia about the COM in the link axes. Fixed joints are
merged into their parent body (as pin.buildModelFromUrdf does). Named points become
operational frames in Pinocchio and massless links on fixed joints in URDF.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal
from xml.sax.saxutils import quoteattr

import numpy as np
import pinocchio as pin

JointKind = Literal["revolute", "prismatic", "fixed"]
RootKind = Literal["free", "fixed"]
_EYE3 = np.eye(3)


class TreeSpecError(ValueError):
    """A tree description is inconsistent; names the element and the problem."""

    def __init__(self, element: str, problem: str) -> None:
        super().__init__(f"{element}: {problem}")
        self.element = element
        self.problem = problem


@dataclass(frozen=True)
class LinkSpec:
    name: str
    mass: float = 0.0
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)), repr=False)


@dataclass(frozen=True)
class JointSpec:
    name: str
    kind: JointKind
    parent: str
    child: str
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    rotation: np.ndarray = field(default_factory=lambda: _EYE3.copy(), repr=False)
    lower: float = -np.pi
    upper: float = np.pi


@dataclass(frozen=True)
class PointSpec:
    """A named point (marker, contact node) fixed in a link, at `xyz` in the link frame."""

    name: str
    link: str
    xyz: tuple[float, float, float]


@dataclass(frozen=True)
class TreeSpec:
    name: str
    root: str
    root_joint: RootKind
    links: tuple[LinkSpec, ...]
    joints: tuple[JointSpec, ...]  # any order; build_model walks them depth-first
    points: tuple[PointSpec, ...] = ()

    def link(self, name: str) -> LinkSpec:
        for link in self.links:
            if link.name == name:
                return link
        raise TreeSpecError(f"tree {self.name}", f"no link {name!r}")

    def coordinate_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints if j.kind != "fixed")

    @property
    def mass(self) -> float:
        return float(sum(link.mass for link in self.links))


# ----------------------------------------------------------------------------- Pinocchio

def _inertia(link: LinkSpec) -> pin.Inertia:
    return pin.Inertia(float(link.mass), np.asarray(link.com, float), np.asarray(link.inertia, float))


def _joint_model(joint: JointSpec) -> pin.JointModel:
    axis = np.asarray(joint.axis, float)
    norm = np.linalg.norm(axis)
    if abs(norm - 1.0) > 1e-12:
        raise TreeSpecError(f"joint {joint.name}", f"axis {joint.axis} is not a unit vector")
    aligned = {(1.0, 0.0, 0.0): "X", (0.0, 1.0, 0.0): "Y", (0.0, 0.0, 1.0): "Z"}.get(tuple(axis))
    if joint.kind == "revolute":
        return getattr(pin, f"JointModelR{aligned}")() if aligned else pin.JointModelRevoluteUnaligned(axis)
    if joint.kind == "prismatic":
        return getattr(pin, f"JointModelP{aligned}")() if aligned else pin.JointModelPrismaticUnaligned(axis)
    raise TreeSpecError(f"joint {joint.name}", f"kind {joint.kind!r} has no Pinocchio joint model")


def build_model(tree: TreeSpec) -> pin.Model:
    """Pinocchio model of `tree`; link frames are BODY frames, points are OP_FRAMEs."""
    model = pin.Model()
    model.name = tree.name
    # Where each link lives: (parent joint id, link frame placement in that joint, frame id).
    where: dict[str, tuple[int, pin.SE3, int]] = {}
    root_jid = 0
    if tree.root_joint == "free":
        root_jid = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root_joint")
    _attach_body(model, where, tree.link(tree.root), root_jid, pin.SE3.Identity(), 0)
    for joint in depth_first(tree):
        pjid, pplace, pfid = where[joint.parent]
        origin = pplace * pin.SE3(np.asarray(joint.rotation, float), np.asarray(joint.xyz, float))
        if joint.kind == "fixed":
            _attach_body(model, where, tree.link(joint.child), pjid, origin, pfid)
            continue
        jid = model.addJoint(pjid, _joint_model(joint), origin, joint.name)
        model.lowerPositionLimit[model.idx_qs[jid]] = joint.lower
        model.upperPositionLimit[model.idx_qs[jid]] = joint.upper
        jfid = model.addJointFrame(jid, pfid)
        _attach_body(model, where, tree.link(joint.child), jid, pin.SE3.Identity(), jfid)
    for point in tree.points:
        jid, place, fid = where[point.link]
        frame_place = place * pin.SE3(_EYE3, np.asarray(point.xyz, float))
        model.addFrame(pin.Frame(point.name, jid, fid, frame_place, pin.FrameType.OP_FRAME))
    return model


def depth_first(tree: TreeSpec) -> list[JointSpec]:
    """Joints in depth-first order from the root (siblings in their given order).

    Pinocchio's algorithms (crba, ...) assume each joint's subtree occupies a contiguous block
    of the velocity vector, which only a depth-first insertion order gives.
    """
    children: dict[str, list[JointSpec]] = {}
    for joint in tree.joints:
        children.setdefault(joint.parent, []).append(joint)
    order: list[JointSpec] = []

    def visit(link: str) -> None:
        for joint in children.pop(link, []):
            order.append(joint)
            visit(joint.child)

    visit(tree.root)
    if children:
        orphans = sorted(j.name for js in children.values() for j in js)
        raise TreeSpecError(f"tree {tree.name}", f"joints not reachable from the root {tree.root!r}: {orphans}")
    return order


def _attach_body(model: pin.Model, where: dict, link: LinkSpec, jid: int, placement: pin.SE3, parent_fid: int) -> None:
    if link.name in where:
        raise TreeSpecError(f"link {link.name}", "placed twice (a tree has one parent per link)")
    if link.mass > 0.0:
        model.appendBodyToJoint(jid, _inertia(link), placement)
    fid = model.addBodyFrame(link.name, jid, placement, parent_fid)
    where[link.name] = (jid, placement, fid)


# ----------------------------------------------------------------------------- URDF

def _fmt(values) -> str:
    return " ".join(repr(float(v)) for v in np.ravel(values))


def _rpy(rotation: np.ndarray) -> np.ndarray:
    return pin.rpy.matrixToRpy(np.asarray(rotation, float))


def _link_xml(link: LinkSpec) -> str:
    if link.mass <= 0.0:
        return f"  <link name={quoteattr(link.name)}/>"
    I = np.asarray(link.inertia, float)
    return (
        f"  <link name={quoteattr(link.name)}>\n    <inertial>\n"
        f"      <origin xyz=\"{_fmt(link.com)}\" rpy=\"0 0 0\"/>\n      <mass value=\"{float(link.mass)!r}\"/>\n"
        f"      <inertia ixx=\"{float(I[0, 0])!r}\" ixy=\"{float(I[0, 1])!r}\" ixz=\"{float(I[0, 2])!r}\" "
        f"iyy=\"{float(I[1, 1])!r}\" iyz=\"{float(I[1, 2])!r}\" izz=\"{float(I[2, 2])!r}\"/>\n    </inertial>\n  </link>"
    )


def _joint_xml(joint: JointSpec) -> str:
    body = [
        f"  <joint name={quoteattr(joint.name)} type=\"{joint.kind}\">",
        f"    <parent link={quoteattr(joint.parent)}/>",
        f"    <child link={quoteattr(joint.child)}/>",
        f"    <origin xyz=\"{_fmt(joint.xyz)}\" rpy=\"{_fmt(_rpy(joint.rotation))}\"/>",
    ]
    if joint.kind != "fixed":
        body.append(f"    <axis xyz=\"{_fmt(joint.axis)}\"/>")
        body.append(f"    <limit lower=\"{float(joint.lower)!r}\" upper=\"{float(joint.upper)!r}\" effort=\"1000\" velocity=\"100\"/>")
    body.append("  </joint>")
    return "\n".join(body)


def urdf_text(tree: TreeSpec) -> str:
    """URDF of `tree`. The floating base is not written (URDF has none): load with a free-flyer root."""
    parts = [f"<?xml version=\"1.0\"?>\n<robot name={quoteattr(tree.name)}>"]
    parts += [_link_xml(link) for link in tree.links]
    parts += [_joint_xml(joint) for joint in tree.joints]
    for p in tree.points:
        parts.append(_link_xml(LinkSpec(p.name)))
        parts.append(_joint_xml(JointSpec(f"{p.name}_fixed", "fixed", p.link, p.name, xyz=p.xyz)))
    parts.append("</robot>\n")
    return "\n".join(parts)


def write_urdf(tree: TreeSpec, path: str | Path) -> Path:
    path = Path(path)
    path.write_text(urdf_text(tree), encoding="utf-8")
    return path
