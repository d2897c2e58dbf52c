"""The chosen effect as a config overlay, and what loading it changes.

An overlay is a small YAML file: `{effect, value, unit, law, params, qualifier}`. Loading it
(`exo offline --overlay FILE`, and the diagnosis's re-run) models the effect:

- payload: the human model carries the mass at the upper trunk's frame origin (where on the
  trunk is not observable from the plates: stated, not guessed), and the relations' body mass
  includes it;
- seat_friction: the estimator's friction coefficient (its VFP cones) is the fitted mu;
- mat_gain: every mat reading is divided by the gain;
- mat_creep: every reading is divided by its creep factor at the time the seat has been loaded
  (from the first loaded mat frame), by the chosen law;
- marker_plate_offset: the plate's three markers are moved back along the plate's own x axis
  (markers 1 -> 2, CONTRACT.md) by the fitted offset;
- misalignment: the interface model places the pad along the thigh at const + k * hip flexion
  (no reading changes: the estimator takes the pads' measured poses); the relations that
  compare the pad's place with the thigh's (`modelled`) expect that drift;
- exo_joint_friction: the encoder model expects the drive's wind-up against the knee's motion
  (`modelled`: encoder - plate knee angle less -w sign(omega) - v omega);
- inertia: the relations expect the plates to carry beta M a_com beyond the weight (`modelled`);
  the estimator's inverse dynamics already carries the segments' inertia from the fitted
  accelerations, so no reading and no estimator setting changes.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import yaml

from exo_core.diagnosis.candidates import LOG_REFERENCE_S
from exo_core.estimation.contact import ContactConfig, load_contact_config
from exo_core.models.human import HumanModel, build_human
from exo_core.studies.sweep import RecordingStreams


class OverlayError(ValueError):
    def __init__(self, path: object, problem: str) -> None:
        super().__init__(f"overlay {path}: {problem}")
        self.path, self.problem = path, problem


KNOWN = ("payload", "seat_friction", "mat_gain", "mat_creep", "marker_plate_offset", "misalignment",
         "exo_joint_friction", "inertia")
MODEL_ONLY = ("seat_friction", "misalignment", "exo_joint_friction", "inertia")  # no reading changes


def overlay_dict(effect: str, value: float, unit: str, law: str, params: list[float], qualifier: str) -> dict:
    return {"format": "exo-overlay/1", "effect": effect, "value": float(value), "unit": unit, "law": law,
            "params": [float(p) for p in params], "qualifier": qualifier}


def write_overlay(overlay: dict, path: Path) -> Path:
    path.write_text(yaml.safe_dump(overlay, sort_keys=False))
    return path


def load_overlay(path: Path) -> dict:
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as err:
        raise OverlayError(path, f"unreadable ({err.__class__.__name__})") from err
    if not isinstance(data, dict) or data.get("format") != "exo-overlay/1":
        raise OverlayError(path, "not an exo-overlay/1 file")
    if data.get("effect") not in KNOWN:
        raise OverlayError(path, f"effect {data.get('effect')!r} has no model; known: {', '.join(KNOWN)}")
    return data


def _with_mass(human: HumanModel, mass: float) -> HumanModel:
    """The human model with a point mass at the upper trunk frame's origin."""
    model = human.model
    frame = model.frames[model.getFrameId("trunk_upper")]
    lever = frame.placement.translation
    model.inertias[frame.parentJoint] = model.inertias[frame.parentJoint] + pin.Inertia(
        float(mass), lever, np.zeros((3, 3)))
    return human


def _creep_factor(law: str, c: float, loading_s: np.ndarray) -> np.ndarray:
    basis = loading_s / 60.0 if law == "linear" else np.log10(1.0 + loading_s / LOG_REFERENCE_S)
    return 1.0 + c * basis


def _corrected_mats(streams: RecordingStreams, divide) -> RecordingStreams:
    mats = {side: images / divide(side)[:, None, None] for side, images in streams.mats.items()}
    return replace(streams, mats=mats)


def _moved_plate(streams: RecordingStreams, plate: str, offset: float) -> RecordingStreams:
    frames = []
    for stamp, labels, xyz in streams.marker_frames:
        index = {label: i for i, label in enumerate(labels)}
        k = [index.get(f"{plate}_{n}") for n in (1, 2, 3)]
        if k[0] is not None and k[1] is not None and np.all(np.isfinite(xyz[[k[0], k[1]]])):
            axis = xyz[k[1]] - xyz[k[0]]
            axis = axis / np.linalg.norm(axis)
            xyz = xyz.copy()
            for i in k:
                if i is not None:
                    xyz[i] = xyz[i] - offset * axis
        frames.append((stamp, labels, xyz))
    return replace(streams, marker_frames=frames)


def apply_overlay(overlay: dict, streams: RecordingStreams) -> tuple[RecordingStreams, HumanModel]:
    """(streams with the effect's readings corrected, human model with its physics)."""
    effect, value = overlay["effect"], float(overlay["value"])
    human = build_human(streams.subject)
    if effect == "payload":
        return streams, _with_mass(human, value)
    if effect in MODEL_ONLY:  # contact_for gives the cones; `modelled` the relations' expected departure
        return streams, human
    if effect == "mat_gain":
        return _corrected_mats(streams, lambda side: np.full(len(streams.mats[side]), value)), human
    if effect == "mat_creep":
        def factor(side: str) -> np.ndarray:
            stamps = streams.mat_stamps[side]
            loaded = np.flatnonzero(streams.mats[side].sum(axis=(1, 2)) > 0)
            start = stamps[loaded[0]] if len(loaded) else stamps[-1]
            return _creep_factor(overlay.get("law", "log-time"), value, np.maximum(stamps - start, 0) / 1e9)
        return _corrected_mats(streams, factor), human
    return _moved_plate(streams, overlay["qualifier"], value), human


def modelled(relations: dict, overlay: dict | None) -> dict:
    """The relations with the overlay's model of an interface effect subtracted (misalignment:
    the pad's expected drift along the thigh, k * hip flexion)."""
    if not overlay or overlay["effect"] not in ("misalignment", "exo_joint_friction", "inertia"):
        return relations
    k = float(overlay["value"])
    out = dict(relations)
    for name, r in relations.items():
        if overlay["effect"] == "misalignment" and name.startswith("pad_along_thigh_"):
            out[name] = replace(r, y=r.y - k * r.extra["hip"])
        if overlay["effect"] == "exo_joint_friction" and name.startswith("knee_windup_"):
            viscous = float(overlay["params"][-1])
            y = r.y + k * np.tanh(r.extra["omega"] / r.extra["omega_noise"]) + viscous * r.extra["omega"]
            out[name] = replace(r, y=y - float(np.median(y)))
        if overlay["effect"] == "inertia" and name.startswith("momentum_"):
            y = r.y - k * r.extra["inertial"]
            out[name] = replace(r, y=y - float(np.mean(y)))
    return out


def contact_for(overlay: dict | None) -> ContactConfig | None:
    """The estimator's contact configuration with the overlay's seat friction (else None: the default)."""
    if not overlay or overlay["effect"] != "seat_friction":
        return None
    return replace(load_contact_config(), friction_coefficient=float(overlay["value"]))


def body_mass(overlay: dict | None, streams: RecordingStreams) -> float:
    extra = float(overlay["value"]) if overlay and overlay["effect"] == "payload" else 0.0
    return streams.subject.mass + extra


__all__ = ["OverlayError", "overlay_dict", "write_overlay", "load_overlay", "apply_overlay", "body_mass", "contact_for",
           "modelled"]
