"""Typed device parameters from config/devices.yaml (numbers CONTRACT.md does not give).

CONTRACT.md fixes the chairless chair's pad, leg lengths, leg mass, joint location and marker
plates; those are constants in models/chair.py. The mass split, COMs and inertia choices of
both devices, and the spinal exoskeleton's geometry, live in devices.yaml with their rationale.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from exo_core import config


class DeviceConfigError(ValueError):
    """devices.yaml holds an inconsistent value; names the key and the problem."""

    def __init__(self, key: str, problem: str) -> None:
        super().__init__(f"devices.yaml {key}: {problem}")
        self.key = key
        self.problem = problem


def _vec(values) -> np.ndarray:
    v = np.asarray(values, float)
    v.setflags(write=False)
    return v


@dataclass(frozen=True)
class ChairParams:
    leg_mass: float
    seat_mass: float
    upper_mass: float
    lower_mass: float
    seat_com: np.ndarray
    rod_com_fraction: float
    rod_radius: float
    seat_thickness: float
    leg_plane_tolerance: float
    pad_rear_from_hip: float


@dataclass(frozen=True)
class SpinalParams:
    total_mass: float
    masses: dict[str, float]
    pelvis_com: np.ndarray
    pelvis_interface: np.ndarray
    beam_root: np.ndarray
    torso_interface_below_shoulder: float
    torso_plate_offset: np.ndarray
    torso_plate_com: np.ndarray
    thigh_interface_fraction: float
    thigh_bar_com_fraction: float
    thigh_cuff_ahead: float
    thigh_cuff_lateral: float
    marker_plates: dict[str, np.ndarray]
    boxes: dict[str, np.ndarray]
    rod_radius: float


@lru_cache(maxsize=1)
def chair_params() -> ChairParams:
    c = config.load("devices", required=("chairless_chair",))["chairless_chair"]
    split = c["mass_split"]
    if abs(sum(split.values()) - 1.0) > 1e-9:
        raise DeviceConfigError("chairless_chair.mass_split", f"fractions sum to {sum(split.values())}, not 1")
    m = float(c["leg_mass"])
    return ChairParams(m, m * split["seat"], m * split["upper"], m * split["lower"], _vec(c["seat_com"]),
                       float(c["rod_com_fraction"]), float(c["rod_radius"]), float(c["seat_thickness"]),
                       float(c["leg_plane_tolerance"]), float(c["pad_rear_from_hip"]))


@lru_cache(maxsize=1)
def spinal_params() -> SpinalParams:
    s = config.load("devices", required=("spinal_exo",))["spinal_exo"]
    masses = {k: float(v) for k, v in s["masses"].items()}
    if abs(sum(masses.values()) - s["total_mass"]) > 1e-9:
        raise DeviceConfigError("spinal_exo.masses", f"sum {sum(masses.values())} kg != total_mass {s['total_mass']} kg")
    return SpinalParams(
        total_mass=float(s["total_mass"]), masses=masses,
        pelvis_com=_vec(s["pelvis_com"]), pelvis_interface=_vec(s["pelvis_interface"]), beam_root=_vec(s["beam_root"]),
        torso_interface_below_shoulder=float(s["torso_interface_below_shoulder"]),
        torso_plate_offset=_vec(s["torso_plate_offset"]), torso_plate_com=_vec(s["torso_plate_com"]),
        thigh_interface_fraction=float(s["thigh_interface_fraction"]),
        thigh_bar_com_fraction=float(s["thigh_bar_com_fraction"]),
        thigh_cuff_ahead=float(s["thigh_cuff_ahead"]), thigh_cuff_lateral=float(s["thigh_cuff_lateral"]),
        marker_plates={k: _vec(v) for k, v in s["marker_plates"].items()},
        boxes={k: _vec(v) for k, v in s["boxes"].items()}, rod_radius=float(s["rod_radius"]),
    )
