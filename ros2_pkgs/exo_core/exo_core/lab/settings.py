"""config/lab.yaml as typed, frozen settings (parsed by exo_core.config, typed here)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from exo_core import config
from exo_core.lab.marker_layout import ArtefactSettings, BraceSettings
from exo_core.lab.sensors import ClockSettings, MarkerSettings, MatSettings, PlateSettings
from exo_core.lab.soft_contact import TissueLaw
from exo_core.models.chair import LegLengths


@dataclass(frozen=True)
class PadPlacement:
    rear_from_hip: float  # m along the thigh below the hip joint centre
    pitch: float  # rad, positive = front edge away from the thigh (models/chair.py)


@dataclass(frozen=True)
class ChairCondition:
    name: str
    thigh_pitch: float
    shank_lean: float
    pelvis_pitch: float
    lumbar: float
    thoracic: float
    arm: float
    pad: PadPlacement
    seat_share: float


@dataclass(frozen=True)
class SwaySettings:
    band_hz: tuple[float, float]
    components: int
    onset_s: float
    rms: dict[str, float]  # SI (m, rad) per posture channel


@dataclass(frozen=True)
class ChairSettings:
    default_subject: str
    default_duration: float
    phases: dict[str, float]
    load_onset: float
    lengths: LegLengths
    exo_reference_height: float
    feet_cop_ahead_of_ankle: float
    standing_pad: PadPlacement
    conditions: dict[str, ChairCondition]
    sway: SwaySettings
    plates: dict[str, np.ndarray]
    slip_per_excess: float
    slip_max: float
    exo_viscous_per_coulomb: float
    exo_smoothing_rad_s: float
    exo_drive_stiffness: float
    payload_location: np.ndarray


@dataclass(frozen=True)
class ThighCone:
    radius_at_hip: float
    radius_at_knee: float


@dataclass(frozen=True)
class SensorSettings:
    clocks: dict[str, ClockSettings]
    markers: MarkerSettings
    artefact: ArtefactSettings
    brace: BraceSettings
    mats: MatSettings
    plates: PlateSettings
    encoder_counts: int


@dataclass(frozen=True)
class LabSettings:
    seed: int
    start_ns: int
    dynamics_rate_hz: float
    chair: ChairSettings
    tissue: TissueLaw
    thigh: ThighCone
    sensors: SensorSettings
    # The lab's body: segment length factors on the de Leva model the estimator also starts from
    # (models/human.py scale_segments); () is de Leva's. A lab variant gives another body.
    body_scale: tuple[tuple[str, float], ...] = ()


def _pad(raw: dict) -> PadPlacement:
    return PadPlacement(float(raw["rear_from_hip"]), np.radians(float(raw["pitch_deg"])))


def _condition(name: str, raw: dict) -> ChairCondition:
    deg = {k: np.radians(float(raw[f"{k}_deg"])) for k in ("thigh_pitch", "shank_lean", "pelvis_pitch", "lumbar", "thoracic", "arm")}
    return ChairCondition(name=name, pad=_pad(raw["pad"]), seat_share=float(raw["seat_share"]), **deg)


def _si(key: str, value: float) -> tuple[str, float]:
    """'lumbar_deg' -> ('lumbar', rad); other keys unchanged (already SI)."""
    return (key[:-4], np.radians(value)) if key.endswith("_deg") else (key, float(value))


def _chair(raw: dict) -> ChairSettings:
    sway = raw["sway"]
    return ChairSettings(
        default_subject=str(raw["default_subject"]),
        default_duration=float(raw["default_duration"]),
        phases={k: float(v) for k, v in raw["phases"].items()},
        load_onset=float(raw["load_onset"]),
        lengths=LegLengths(lower=float(raw["exo_lengths"]["lower"]), upper=float(raw["exo_lengths"]["upper"])),
        exo_reference_height=float(raw["exo_reference_height"]),
        feet_cop_ahead_of_ankle=float(raw["feet_cop_ahead_of_ankle"]),
        standing_pad=_pad(raw["standing_pad"]),
        conditions={name: _condition(name, c) for name, c in raw["conditions"].items()},
        sway=SwaySettings(tuple(sway["band_hz"]), int(sway["components"]), float(sway["onset_s"]),
                          dict(_si(k, v) for k, v in sway["rms"].items())),
        plates={name: np.asarray(origin, float) for name, origin in raw["plates"].items()},
        slip_per_excess=float(raw["slip"]["per_excess"]),
        slip_max=float(raw["slip"]["max"]),
        exo_viscous_per_coulomb=float(raw["exo_friction"]["viscous_per_coulomb"]),
        exo_smoothing_rad_s=float(raw["exo_friction"]["smoothing_rad_s"]),
        exo_drive_stiffness=float(raw["exo_friction"]["drive_stiffness"]),
        payload_location=np.asarray(raw["payload_on_trunk_upper"], float),
    )


def _artefact(raw: dict) -> ArtefactSettings:
    axes = raw["axes"]
    return ArtefactSettings(
        m_per_rad=float(raw["m_per_rad"]), rad_per_rad=float(raw["rad_per_rad"]),
        translation_axes={kind: np.asarray(w["translation"], float) for kind, w in axes.items()},
        rotation_axes={kind: np.asarray(w["rotation"], float) for kind, w in axes.items()},
    )


def _sensors(raw: dict) -> SensorSettings:
    markers = dict(raw["markers"])
    brace = markers.pop("brace")
    artefact = markers.pop("soft_tissue_artefact")
    return SensorSettings(
        clocks={name: ClockSettings(**{k: float(v) for k, v in c.items()}) for name, c in raw["clocks"].items()},
        markers=MarkerSettings(**{k: float(v) for k, v in markers.items()}),
        artefact=_artefact(artefact),
        brace=BraceSettings(
            standoff_m=float(brace["standoff_m"]), placement_m=float(brace["placement_m"]),
            radius_m=(float(brace["radius_m"][0]), float(brace["radius_m"][1])),
            angle_jitter_rad=float(np.radians(brace["angle_jitter_deg"])), height_m=float(brace["height_m"]),
        ),
        mats=MatSettings(**{k: (v if isinstance(v, str) else float(v)) for k, v in raw["mats"].items()}),
        plates=PlateSettings(**{k: float(v) for k, v in raw["plates"].items()}),
        encoder_counts=int(raw["encoders"]["counts_per_turn"]),
    )


@lru_cache(maxsize=1)
def lab_settings() -> LabSettings:
    raw = config.load("lab", required=("seed", "start_ns", "dynamics_rate_hz", "chairless_chair", "tissue", "sensors"))
    tissue = raw["tissue"]
    return LabSettings(
        seed=int(raw["seed"]),
        start_ns=int(raw["start_ns"]),
        dynamics_rate_hz=float(raw["dynamics_rate_hz"]),
        chair=_chair(raw["chairless_chair"]),
        tissue=TissueLaw(float(tissue["modulus_pa"]), float(tissue["thickness_m"]), float(tissue["stiffening"])),
        thigh=ThighCone(float(tissue["radius_at_hip_m"]), float(tissue["radius_at_knee_m"])),
        sensors=_sensors(raw["sensors"]),
    )
