"""The spinal exoskeleton of seed 001 section 3.2 as a sagittal 9-DoF Pinocchio model.

Modules (seed 001): pelvis module, thigh bar with the passive hip element joint, thigh interface
(slider + revolute), torso bar (three carbon beams) and torso interface (revolute); 6.7 kg in
total, split as config/devices.yaml states (our split: the paper gives only the total). Both
sides are lumped, as in the paper's sagittal model.

Coordinates (q = v, 9 = 3 base + 6 internal), in this order:
  exo_base_x, exo_base_z   prismatic, world x / z of the exo hip axis (planar floating base)
  exo_base_pitch           revolute about +y: positive tilts the pelvis module forward
  exo_hip                  revolute, passive hip element: positive = flexion (thigh bar forward)
  exo_thigh_slider         prismatic along the thigh bar, positive toward the knee (m)
  exo_thigh_cuff           revolute of the thigh interface, positive = same sense as hip flexion
  exo_beam_axial           prismatic: beam-end displacement along the beam root axis from the
                           nominal length L0 (change of beam length, m)
  exo_beam_transverse      prismatic: beam-end displacement forward, normal to the root axis (m)
  exo_torso_cuff           revolute of the torso interface, positive = forward (flexion sense)
The beam end sits at (transverse, L0 + axial) from the beam root, so seed 001's torso-connector
deflection theta_T^E = atan(l_E8 / l_E7) is `beam_deflection(q)` with l_E7 = L0 + axial and
l_E8 = transverse. Neutral q: base at the subject's hip joint centres standing (x = 0,
z = pelvis height), all else 0; the exo hip axis then passes through the human hip joint
centres, the thigh interface sits at `thigh_interface_fraction` of the thigh and the torso
interface `torso_interface_below_shoulder` below the shoulder joint (seed 001 section 3.1), so
L0 depends on the subject (S4's longer upper body gives a longer beam, as the paper notes).

Frames: `exo_pelvis`, `exo_thigh_bar`, `exo_thigh_carriage`, `exo_thigh_interface`,
`exo_torso_connector`, `exo_torso_plate` (BODY; at neutral axes parallel to world: x forward, y left, z up).
Marker segments (CONTRACT.md): `exo_pelvis`, `exo_torso_plate` (bodies) and `exo_r_thigh_cuff`,
`exo_l_thigh_cuff` (frames on the lumped cuff, out at each thigh); markers `<segment>_1..3`.
Interface frames `exo_interface_<pelvis|torso|r_thigh|l_thigh>` (for /exo/contact/*): x the
contact normal pointing from the exo into the human (forward at pelvis and torso, which the exo
touches from behind; backward at the thighs, whose cuffs sit on the anterior thigh), y the shear
direction along the segment (up the trunk; up the thigh toward the hip), z = x cross y.

The human for this device is the 3D model of models/human.py moved symmetrically (see there).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from exo_core.models.device_params import SpinalParams, spinal_params
from exo_core.models.human import HumanModel, build_human
from exo_core.models.urdf import JointSpec, LinkSpec, PointSpec, TreeSpec, build_model, write_urdf
from exo_core.subject import Subject

COORDINATES: tuple[str, ...] = ("exo_base_x", "exo_base_z", "exo_base_pitch", "exo_hip", "exo_thigh_slider",
                                "exo_thigh_cuff", "exo_beam_axial", "exo_beam_transverse", "exo_torso_cuff")
INTERFACES: tuple[str, ...] = ("pelvis", "torso", "r_thigh", "l_thigh")
MARKER_SEGMENTS: tuple[str, ...] = ("exo_pelvis", "exo_r_thigh_cuff", "exo_l_thigh_cuff", "exo_torso_plate")
_Y = (0.0, 1.0, 0.0)
_MINUS_Y = (0.0, -1.0, 0.0)
# Interface orientations in their body's axes (columns: normal x, shear y, z = x cross y).
_BACK_CONTACT = np.column_stack([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])  # exo behind the body
_FRONT_THIGH = np.column_stack([[-1.0, 0, 0], [0, 0, 1.0], [0, 1.0, 0]])  # cuff on the anterior thigh


@dataclass(frozen=True)
class SpinalGeometry:
    """Subject-dependent lengths (m): nominal beam length and the thigh-interface distance."""

    beam_length: float  # L0, beam root to the torso connector at neutral
    thigh_interface: float  # hip axis to the thigh slider at neutral, along the bar
    hip_half_width: float  # lateral offset of the r/l thigh cuffs' sagittal planes


@dataclass(frozen=True)
class SpinalModel:
    subject: Subject
    tree: TreeSpec
    model: pin.Model
    geometry: SpinalGeometry
    pelvis_height: float  # of the human hip joint centres standing
    joint_names: tuple[str, ...]
    idx_q: dict[str, int]
    idx_v: dict[str, int]

    def q_neutral(self) -> np.ndarray:
        q = np.zeros(self.model.nq)
        q[self.idx_q["exo_base_z"]] = self.pelvis_height
        return q

    def beam_deflection(self, q: np.ndarray) -> float:
        """Seed 001's theta_T^E = atan(l_E8 / l_E7), rad (positive forward)."""
        l7 = self.geometry.beam_length + q[self.idx_q["exo_beam_axial"]]
        return float(np.arctan2(q[self.idx_q["exo_beam_transverse"]], l7))

    def frame_id(self, name: str) -> int:
        if not self.model.existFrame(name):
            raise KeyError(f"spinal exoskeleton model has no frame {name!r}")
        return self.model.getFrameId(name)

    def frame_poses(self, q: np.ndarray, names: list[str] | tuple[str, ...]) -> dict[str, pin.SE3]:
        data = self.model.createData()
        pin.framesForwardKinematics(self.model, data, q)
        return {n: pin.SE3(data.oMf[self.frame_id(n)]) for n in names}

    def marker_labels(self) -> tuple[str, ...]:
        return tuple(f"{seg}_{k}" for seg in MARKER_SEGMENTS for k in (1, 2, 3))

    def write_urdf(self, path: str | Path) -> Path:
        return write_urdf(self.tree, path)


def _box(mass: float, dims: np.ndarray) -> np.ndarray:
    dx, dy, dz = dims
    return mass / 12.0 * np.diag([dy**2 + dz**2, dx**2 + dz**2, dx**2 + dy**2])


def _rod_z(mass: float, length: float, radius: float) -> np.ndarray:
    across = mass * length**2 / 12.0
    return np.diag([across, across, 0.5 * mass * radius**2])


def _combine(parts: list[tuple[float, np.ndarray, np.ndarray]]) -> tuple[float, np.ndarray, np.ndarray]:
    """Rigidly joined parts (mass, COM, inertia about own COM) -> one body (parallel axis)."""
    mass = sum(m for m, _, _ in parts)
    com = sum(m * c for m, c, _ in parts) / mass
    inertia = sum(I + m * ((c - com) @ (c - com) * np.eye(3) - np.outer(c - com, c - com)) for m, c, I in parts)
    return mass, com, inertia


def spinal_geometry(subject: Subject, human: HumanModel | None = None) -> SpinalGeometry:
    """Beam length and thigh-interface distance placing the interfaces where seed 001 puts them."""
    p = spinal_params()
    human = human or build_human(subject)
    seg, geo = human.segments, human.geometry
    shoulder_z = seg["pelvis"].length + seg["trunk_mid"].length + seg["trunk_upper"].length - geo.shoulder_drop
    torso_z = shoulder_z - p.torso_interface_below_shoulder
    return SpinalGeometry(beam_length=float(torso_z - p.beam_root[2]),
                          thigh_interface=p.thigh_interface_fraction * seg["r_thigh"].length,
                          hip_half_width=geo.hip_half_width)


def _links(p: SpinalParams, g: SpinalGeometry) -> list[LinkSpec]:
    m = p.masses
    beam_com = p.beam_root + np.array([0.0, 0.0, 0.5 * g.beam_length])
    pelvis = _combine([(m["pelvis_module"], np.array(p.pelvis_com), _box(m["pelvis_module"], p.boxes["pelvis_module"])),
                       (m["beams"], beam_com, _rod_z(m["beams"], g.beam_length, p.rod_radius))])
    bar_com = np.array([0.0, 0.0, -p.thigh_bar_com_fraction * g.thigh_interface])
    cuff_com = np.array([0.5 * p.thigh_cuff_ahead, 0.0, 0.0])

    def link(name: str, mass: float, com: np.ndarray, inertia: np.ndarray) -> LinkSpec:
        return LinkSpec(name, float(mass), tuple(float(c) for c in com), np.asarray(inertia, float))

    return [
        LinkSpec("exo_base"), LinkSpec("exo_base_x_link"), LinkSpec("exo_base_z_link"),
        link("exo_pelvis", *pelvis),
        link("exo_thigh_bar", m["thigh_bars"], bar_com, _rod_z(m["thigh_bars"], g.thigh_interface, p.rod_radius)),
        link("exo_thigh_carriage", m["thigh_sliders"], np.zeros(3), _box(m["thigh_sliders"], p.boxes["thigh_sliders"])),
        link("exo_thigh_interface", m["thigh_cuffs"], cuff_com, _box(m["thigh_cuffs"], p.boxes["thigh_cuffs"])),
        LinkSpec("exo_beam_axial_link"),
        link("exo_torso_connector", m["torso_connector"], np.zeros(3), _box(m["torso_connector"], p.boxes["torso_connector"])),
        link("exo_torso_plate", m["torso_plate"], np.array(p.torso_plate_com), _box(m["torso_plate"], p.boxes["torso_plate"])),
    ]


def _joints(p: SpinalParams, g: SpinalGeometry) -> list[JointSpec]:
    beam_end = tuple(p.beam_root + np.array([0.0, 0.0, g.beam_length]))
    slide = dict(lower=-0.5, upper=0.5)
    return [
        JointSpec("exo_base_x", "prismatic", "exo_base", "exo_base_x_link", axis=(1.0, 0.0, 0.0), lower=-10, upper=10),
        JointSpec("exo_base_z", "prismatic", "exo_base_x_link", "exo_base_z_link", axis=(0.0, 0.0, 1.0), lower=-10, upper=10),
        JointSpec("exo_base_pitch", "revolute", "exo_base_z_link", "exo_pelvis", axis=_Y),
        JointSpec("exo_hip", "revolute", "exo_pelvis", "exo_thigh_bar", axis=_MINUS_Y),
        JointSpec("exo_thigh_slider", "prismatic", "exo_thigh_bar", "exo_thigh_carriage",
                  xyz=(0.0, 0.0, -g.thigh_interface), axis=(0.0, 0.0, -1.0), **slide),
        JointSpec("exo_thigh_cuff", "revolute", "exo_thigh_carriage", "exo_thigh_interface", axis=_MINUS_Y),
        JointSpec("exo_beam_axial", "prismatic", "exo_pelvis", "exo_beam_axial_link", xyz=beam_end,
                  axis=(0.0, 0.0, 1.0), **slide),
        JointSpec("exo_beam_transverse", "prismatic", "exo_beam_axial_link", "exo_torso_connector",
                  axis=(1.0, 0.0, 0.0), **slide),
        JointSpec("exo_torso_cuff", "revolute", "exo_torso_connector", "exo_torso_plate", axis=_Y),
    ]


def _points(p: SpinalParams, g: SpinalGeometry) -> list[PointSpec]:
    """Marker points (contract labels) and the origins of the r/l cuff and interface frames."""
    pts: list[PointSpec] = []
    for seg in ("exo_pelvis", "exo_torso_plate"):
        pts += [PointSpec(f"{seg}_{k}", seg, tuple(xyz)) for k, xyz in enumerate(p.marker_plates[seg], start=1)]
    for side, out in (("r", -1.0), ("l", 1.0)):
        y = out * (g.hip_half_width + p.thigh_cuff_lateral)
        for k, (x, lat, z) in enumerate(p.marker_plates["exo_thigh_cuff"], start=1):
            pts.append(PointSpec(f"exo_{side}_thigh_cuff_{k}", "exo_thigh_interface", (x, y + out * lat, z)))
    return pts


def _add_frames(model: pin.Model, p: SpinalParams, g: SpinalGeometry) -> None:
    """Cuff marker frames and interface frames (rotated, so not URDF points)."""

    def add(name: str, body: str, rotation: np.ndarray, xyz) -> None:
        parent = model.frames[model.getFrameId(body)]
        place = parent.placement * pin.SE3(rotation, np.asarray(xyz, float))
        model.addFrame(pin.Frame(name, parent.parentJoint, model.getFrameId(body), place, pin.FrameType.OP_FRAME))

    for side, out in (("r", -1.0), ("l", 1.0)):
        add(f"exo_{side}_thigh_cuff", "exo_thigh_interface", np.eye(3), (0.0, out * (g.hip_half_width + p.thigh_cuff_lateral), 0.0))
        add(f"exo_interface_{side}_thigh", "exo_thigh_interface", _FRONT_THIGH, (p.thigh_cuff_ahead, out * g.hip_half_width, 0.0))
    add("exo_interface_pelvis", "exo_pelvis", _BACK_CONTACT, p.pelvis_interface)
    add("exo_interface_torso", "exo_torso_plate", _BACK_CONTACT, p.torso_plate_offset)


def spinal_tree(subject: Subject, human: HumanModel | None = None) -> TreeSpec:
    p = spinal_params()
    g = spinal_geometry(subject, human)
    return TreeSpec("spinal_exo", "exo_base", "fixed", tuple(_links(p, g)), tuple(_joints(p, g)), tuple(_points(p, g)))


def build_spinal(subject: Subject, human: HumanModel | None = None) -> SpinalModel:
    """The sagittal spinal exoskeleton fitted to `subject` (pass its HumanModel to reuse it)."""
    human = human or build_human(subject)
    tree = spinal_tree(subject, human)
    model = build_model(tree)
    _add_frames(model, spinal_params(), spinal_geometry(subject, human))
    names = tuple(sorted(tree.coordinate_names(), key=lambda n: model.idx_vs[model.getJointId(n)]))
    if names != COORDINATES:
        raise RuntimeError(f"spinal model coordinates {names} differ from the documented {COORDINATES}")
    idx_q = {n: model.idx_qs[model.getJointId(n)] for n in names}
    idx_v = {n: model.idx_vs[model.getJointId(n)] for n in names}
    return SpinalModel(subject, tree, model, spinal_geometry(subject, human), human.pelvis_height, names, idx_q, idx_v)
