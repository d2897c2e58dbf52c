"""Subjects and their body segment inertial parameters, from de Leva (1996).

Source: P. de Leva (1996), J. Biomech. 29(9):1223-1230, Table 4 (male and female columns),
transcribed into `config/anthropometry.yaml` (see the comments there for the reading of the
radii-of-gyration axes). Scaling: segment lengths (and radii of gyration) scale with
height / de Leva's reference stature; masses are de Leva's mass fractions of the subject's mass,
renormalised to sum to exactly 1 (the female column sums to 99.99 %).

Segment frames (one per contract segment name), used by `models/human.py`:
origin at the segment's proximal joint in the model tree (pelvis: the midpoint of the hip joint
centres, MIDH), axes parallel to `world` in the neutral standing posture (x forward, y left, z
up). The long axis from the proximal joint to the distal end is -z for thigh, shank, upper arm
and forearm, +z for pelvis, trunk_mid, trunk_upper and head, +x for the foot. `com` is in the
segment frame, `inertia` is about the COM in the segment-frame axes.

Mapping de Leva -> contract segments: LPT (OMPH-MIDH) -> pelvis, MPT (XYPH-OMPH) -> trunk_mid,
UPT (CERV-XYPH) -> trunk_upper; the hand is lumped into the forearm (one rigid body from the
elbow to MET3, inertia combined with the parallel-axis theorem), because the contract has no
hand segment and seed 001 tracks no hand markers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Literal, Mapping

import numpy as np

from exo_core import config

Sex = Literal["male", "female"]

AXIAL_SEGMENTS: tuple[str, ...] = ("pelvis", "trunk_mid", "trunk_upper", "head")
LIMB_SEGMENTS: tuple[str, ...] = ("thigh", "shank", "foot", "upper_arm", "forearm")
SEGMENT_NAMES: tuple[str, ...] = AXIAL_SEGMENTS + tuple(
    f"{s}_{seg}" for s in ("r", "l") for seg in LIMB_SEGMENTS
)

# de Leva segment feeding each contract segment, and whether de Leva's `origin` landmark is the
# segment's proximal end in our tree (the trunk parts and head are listed top-down by de Leva,
# while our tree grows upward from the pelvis).
_DE_LEVA_SOURCE: dict[str, tuple[str, bool]] = {
    "pelvis": ("lower_trunk", False),
    "trunk_mid": ("middle_trunk", False),
    "trunk_upper": ("upper_trunk", False),
    "head": ("head", False),
    "thigh": ("thigh", True),
    "shank": ("shank", True),
    "upper_arm": ("upper_arm", True),
}
_TRUNK_PARTS: tuple[str, ...] = ("lower_trunk", "middle_trunk", "upper_trunk")
_UP = np.array([0.0, 0.0, 1.0])
_DOWN = -_UP
_FORWARD = np.array([1.0, 0.0, 0.0])


class AnthropometryError(ValueError):
    """A subject or the anthropometry table is unusable; says which item and why."""

    def __init__(self, item: str, problem: str) -> None:
        super().__init__(f"{item}: {problem}")
        self.item = item
        self.problem = problem


@dataclass(frozen=True)
class Subject:
    """A subject as `/recording/info` describes it (mass kg, height m).

    `trunk_length_factor` lengthens LPT, MPT and UPT (legs shortened to keep the stature): used
    for seed 001's S4, whose upper body is "significantly longer".
    """

    id: str
    mass: float
    height: float
    sex: Sex
    trunk_length_factor: float = 1.0

    def __post_init__(self) -> None:
        if self.sex not in ("male", "female"):
            raise AnthropometryError(f"subject {self.id}", f"sex must be male or female, got {self.sex!r}")
        if not 20.0 <= self.mass <= 250.0:
            raise AnthropometryError(f"subject {self.id}", f"mass {self.mass} kg outside 20-250 kg")
        if not 1.0 <= self.height <= 2.3:
            raise AnthropometryError(f"subject {self.id}", f"height {self.height} m outside 1.0-2.3 m")
        if not 0.8 <= self.trunk_length_factor <= 1.25:
            raise AnthropometryError(f"subject {self.id}", f"trunk_length_factor {self.trunk_length_factor} outside 0.8-1.25")


@dataclass(frozen=True)
class SegmentParameters:
    """Inertial parameters of one segment in its segment frame (see module docstring)."""

    name: str
    mass: float  # kg
    length: float  # m, proximal joint to distal end (forearm: elbow to MET3)
    axis: np.ndarray = field(repr=False)  # unit direction proximal joint -> distal end
    com: np.ndarray = field(repr=False)  # (3,) m, segment frame
    inertia: np.ndarray = field(repr=False)  # (3, 3) kg m^2 about the COM

    @property
    def com_along_axis(self) -> float:
        """COM distance from the proximal joint along the segment's long axis (m)."""
        return float(self.com @ self.axis)


@dataclass(frozen=True)
class BodyGeometry:
    """Joint-centre geometry de Leva does not give (config/anthropometry.yaml `geometry`), in m."""

    hip_half_width: float  # MIDH to each HJC along y
    shoulder_half_width: float  # trunk axis to each SJC along y
    shoulder_drop: float  # SJC below CERV
    ankle_height: float  # LMAL above the sole (residual of the stature)
    heel_x: float  # heel behind the ankle (negative), foot frame
    toe_x: float  # toe tip ahead of the ankle, foot frame
    sole_half_width: float  # half width of the sole contact grid
    grip: float  # grip point below the elbow along the forearm, forearm frame
    thigh_posterior_depth: float  # posterior thigh surface behind the HJC-KJC line
    lengths: Mapping[str, float]  # scaled lengths of every de Leva segment (m)


# ----------------------------------------------------------------------------- configuration

@lru_cache(maxsize=1)
def load_anthropometry() -> dict:
    """The de Leva table and geometry choices, checked for the table's own consistency."""
    data = config.load("anthropometry", required=("reference", "segments", "geometry"))
    for sex in ("male", "female"):
        total = _limb_doubled_sum(data["segments"], sex)
        if abs(total - 100.0) > 0.05:
            raise AnthropometryError("anthropometry.yaml", f"{sex} mass fractions sum to {total:.2f} %, not 100 %")
    return data


def _limb_doubled_sum(segments: dict, sex: str) -> float:
    limbs = ("upper_arm", "forearm", "hand", "thigh", "shank", "foot")
    return sum(seg[sex]["mass_pct"] * (2 if name in limbs else 1) for name, seg in segments.items())


def load_subjects() -> dict[str, Subject]:
    """Subjects from config/subjects.yaml keyed by id."""
    entries = config.load("subjects", required=("subjects",))["subjects"]
    try:
        return {sid: Subject(id=sid, **fields) for sid, fields in entries.items()}
    except TypeError as exc:
        raise AnthropometryError("subjects.yaml", f"bad subject entry: {exc}") from exc


# ----------------------------------------------------------------------------- scaling

def _scaled_lengths(subject: Subject, table: dict) -> dict[str, float]:
    """de Leva lengths scaled by stature; trunk factor applied, legs compensating."""
    ref = table["reference"][subject.sex]["stature_mm"] * 1e-3  # m
    segs = table["segments"]
    lengths = {name: seg[subject.sex]["length_mm"] * 1e-3 * subject.height / ref for name, seg in segs.items()}
    f = subject.trunk_length_factor
    trunk = sum(lengths[p] for p in _TRUNK_PARTS)
    legs = lengths["thigh"] + lengths["shank"]
    # Keep the vertical stack (and hence the stature and ankle height) unchanged.
    g = 1.0 - (f - 1.0) * trunk / legs
    for p in _TRUNK_PARTS:
        lengths[p] *= f
    lengths["thigh"] *= g
    lengths["shank"] *= g
    return lengths


def _mass_fractions(subject: Subject, table: dict) -> dict[str, float]:
    """Mass fractions per de Leva segment, renormalised so the whole body sums to exactly 1."""
    segs = table["segments"]
    total = _limb_doubled_sum(segs, subject.sex)
    return {name: seg[subject.sex]["mass_pct"] / total for name, seg in segs.items()}


def _principal_inertia(mass: float, length: float, row: dict, long_axis: int) -> np.ndarray:
    """Diagonal inertia about the COM; long_axis 2 (z) for limbs and trunk, 0 (x) for the foot."""
    r = {k: row[f"r_{k}_pct"] * 1e-2 * length for k in ("sagittal", "transverse", "longitudinal")}
    diag = np.empty(3)
    diag[1] = r["transverse"] ** 2  # medio-lateral axis is y for every segment
    diag[long_axis] = r["longitudinal"] ** 2
    diag[2 - long_axis] = r["sagittal"] ** 2  # the remaining axis: AP (x) or, for the foot, z
    return mass * np.diag(diag)


def _segment_along_axis(name: str, origin_is_proximal: bool, axis: np.ndarray, mass: float, length: float,
                        row: dict) -> SegmentParameters:
    c = row["com_pct"] * 1e-2
    com_dist = c * length if origin_is_proximal else (1.0 - c) * length
    return _frozen_segment(name, mass, length, axis, com_dist * axis, _principal_inertia(mass, length, row, 2))


def _frozen_segment(name: str, mass: float, length: float, axis: np.ndarray, com: np.ndarray,
                    inertia: np.ndarray) -> SegmentParameters:
    frozen = [np.array(a, float) for a in (axis, com, inertia)]
    for a in frozen:
        a.setflags(write=False)  # the dataclass is frozen; so are its arrays
    return SegmentParameters(name, float(mass), float(length), *frozen)


def _lumped_forearm(name: str, subject: Subject, table: dict, lengths: dict, fractions: dict) -> SegmentParameters:
    """Forearm + hand as one body (elbow -> MET3 along -z), parallel-axis combined."""
    parts = []
    offset = 0.0
    for part in ("forearm", "hand"):
        row = table["segments"][part][subject.sex]
        m = fractions[part] * subject.mass
        L = lengths[part]
        z_com = -(offset + row["com_pct"] * 1e-2 * L)
        parts.append((m, np.array([0.0, 0.0, z_com]), _principal_inertia(m, L, row, 2)))
        offset += L
    mass = sum(m for m, _, _ in parts)
    com = sum(m * c for m, c, _ in parts) / mass
    inertia = sum(I + m * ((d @ d) * np.eye(3) - np.outer(d, d)) for m, c, I in parts for d in [c - com])
    return _frozen_segment(name, mass, offset, _DOWN.copy(), com, inertia)


def _foot(name: str, subject: Subject, table: dict, lengths: dict, fractions: dict) -> SegmentParameters:
    """Foot in the ankle frame: heel-toe line on the sole, COM raised by a stated fraction."""
    geo = body_geometry(subject)
    row = table["segments"]["foot"][subject.sex]
    L = lengths["foot"]
    m = fractions["foot"] * subject.mass
    com_z = -geo.ankle_height * (1.0 - table["geometry"]["foot_com_height_per_ankle_height"])
    com = np.array([geo.heel_x + row["com_pct"] * 1e-2 * L, 0.0, com_z])
    return _frozen_segment(name, m, L, _FORWARD.copy(), com, _principal_inertia(m, L, row, 0))


def body_geometry(subject: Subject) -> BodyGeometry:
    """Scaled joint-centre geometry of `subject` (config/anthropometry.yaml `geometry`)."""
    table = load_anthropometry()
    g = table["geometry"]
    lengths = _scaled_lengths(subject, table)
    stack = sum(lengths[s] for s in ("shank", "thigh", "lower_trunk", "middle_trunk", "upper_trunk", "head"))
    ankle_height = subject.height - stack
    if ankle_height <= 0.0:
        raise AnthropometryError(f"subject {subject.id}", f"segment stack {stack:.3f} m exceeds the stature")
    foot = lengths["foot"]
    heel_x = -g["ankle_from_heel_per_foot_length"] * foot
    return BodyGeometry(
        hip_half_width=g["hip_half_width_per_height"] * subject.height,
        shoulder_half_width=g["shoulder_half_width_per_height"] * subject.height,
        shoulder_drop=g["shoulder_drop_below_cerv_per_height"] * subject.height,
        ankle_height=ankle_height,
        heel_x=heel_x,
        toe_x=heel_x + foot,
        sole_half_width=g["sole_half_width_per_height"] * subject.height,
        grip=lengths["forearm"] + g["grip_per_hand_length"] * lengths["hand"],
        thigh_posterior_depth=g["thigh_posterior_depth_per_thigh_length"] * lengths["thigh"],
        lengths=dict(lengths),
    )


def segment_parameters(subject: Subject) -> dict[str, SegmentParameters]:
    """Mass, length, COM and inertia of every contract segment, scaled to `subject`."""
    table = load_anthropometry()
    lengths = _scaled_lengths(subject, table)
    fractions = _mass_fractions(subject, table)
    axes = {"pelvis": _UP, "trunk_mid": _UP, "trunk_upper": _UP, "head": _UP,
            "thigh": _DOWN, "shank": _DOWN, "upper_arm": _DOWN}
    base: dict[str, SegmentParameters] = {}
    for seg, (src, prox) in _DE_LEVA_SOURCE.items():
        row = table["segments"][src][subject.sex]
        base[seg] = _segment_along_axis(seg, prox, axes[seg], fractions[src] * subject.mass, lengths[src], row)
    base["foot"] = _foot("foot", subject, table, lengths, fractions)
    base["forearm"] = _lumped_forearm("forearm", subject, table, lengths, fractions)
    out = {name: base[name] for name in AXIAL_SEGMENTS}
    for side in ("r", "l"):
        for seg in LIMB_SEGMENTS:
            p = base[seg]
            out[f"{side}_{seg}"] = SegmentParameters(f"{side}_{seg}", p.mass, p.length, p.axis, p.com, p.inertia)
    return out


BUILTIN_SUBJECTS: dict[str, Subject] = load_subjects()


def subject_from_info(info: Mapping) -> Subject:
    """The subject of a recording's /recording/info; a built-in one of the same id, mass and
    height keeps its extra parameters (segment proportions)."""
    s = info["subject"]
    known = BUILTIN_SUBJECTS.get(str(s["id"]))
    if known is not None and np.isclose(known.mass, float(s["mass"])) and np.isclose(known.height, float(s["height"])):
        return known
    return Subject(str(s["id"]), float(s["mass"]), float(s["height"]), str(s.get("sex", "male")))
