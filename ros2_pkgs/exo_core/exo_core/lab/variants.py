"""Lab variants: the lab as another lab would record, for checking the suite on recordings it
was not tuned to (PREAMBLE: never tune to exo_core.lab's own artefacts).

`variant_settings(name)` returns the project's LabSettings with one documented change; tests
pass them to `record_chair(spec, settings)` or `record_lift(spec, lab=settings)`. Nothing here is read by the
estimator or the fitter.

| name | what changes |
|---|---|
| `skin_lag` | thigh and shank braces lag the bone (below) |
| `pelvis_slide` | the pelvis brace slides superiorly as the hips flex (below) |
| `skin_lag_pelvis` | both |
| `pelvis_bulge` | the pelvis brace moves posteriorly as the hips flex (below) |
| `other_body` | the lab's body is not de Leva's: longer thighs, shorter shanks, another trunk split (below) |
| `other_lab` | another lab's instruments and subjects: mat calibration, creep law, tissue law, pad and payload placement, plate noise, exo drive (below) |

Skin-marker behaviour that bone-pin and fluoroscopy studies report as systematic rather than
random: skin-mounted clusters under-read the joint rotation (Fiorentino et al. 2017, Gait
Posture 55:184, dual fluoroscopy: skin markers read the hip 1.9 deg more extended in gait and
its flexion range reduced; Cappozzo et al. 1996, Clin Biomech 11:90: thigh marker
displacements of 10-30 mm relative to bone, largest near the hip and knee), and the skin over
the posterior pelvis moves on the bone (Fiorentino 2017: pelvis skin markers 0.3-5.4 cm) as the
hip flexes and the buttock tissue is stretched and, seated, pressed. Our magnitudes, within
those ranges, over the seated posture (hip ~1.3 rad, knee ~1.6 rad):
- `skin_lag`: the thigh brace turns 5 % less than the femur about the medial-lateral axis
  (~3.7 deg seated) and slides 6 mm distally per rad of hip flexion (tissue dragged by the seat
  edge); the shank brace turns 3 % less than the tibia with knee flexion (~2.8 deg seated);
- `pelvis_slide`: the pelvis brace slides 10 mm superiorly per rad of hip flexion (~13 mm);
- `pelvis_bulge`: it moves 8 mm posteriorly per rad of hip flexion (~10 mm; kept out of the
  fitter's tuning: a check only).
The project's random per-seed artefact (config/lab.yaml) stays on top.

`other_lab` keeps the project's markers and changes what issue 11 names as differing between
labs (mat calibration, creep law, tissue law, load placement), each to another value within the
same sources' ranges (config/lab.yaml cites them): a noisier, coarser mat (XSensor-class noise
0.2 kPa, 0.7 kPa threshold, 40 kPa range, 50 Pa step, 5 % cell spread) whose creep grows
linearly with loading time instead of with its log; stiffer, thinner, faster-stiffening tissue
(25 kPa, 25 mm, alpha 5: within the 10-30 kPa of in vivo indentation); the pad strapped 2 cm
further from the buttock when standing than the project's lab puts it, and pitched 2 deg; the
payload high on the back (a backpack, 0.25 m above the trunk frame) instead of at the chest;
plates twice as noisy; a softer exo knee drive (250 N m/rad) with a wider Coulomb smoothing.

`other_body` builds the lab's subjects from other segment lengths than the de Leva (1996) model
the estimator starts from: thighs x 1.06, shanks x 0.95, mid trunk x 1.08, upper trunk x 0.93
(the spread between anthropometric sets, e.g. de Leva's vs Dempster's thigh/shank ratio, and
between individuals of one stature); masses stay de Leva's fractions.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Callable

import numpy as np

from exo_core.lab.marker_layout import SystematicArtefact
from exo_core.lab.settings import LabSettings, PadPlacement, lab_settings

# Hip flexion turns the thigh about -y and knee flexion the shank about +y (models/human.py):
# a lag of fraction k is a brace rotation of -k times the joint's own rotation.
SKIN_LAG: tuple[SystematicArtefact, ...] = (
    SystematicArtefact("thigh", "hip_flexion", translation=(0.0, 0.0, -0.006), rotation=(0.0, 0.05, 0.0)),
    SystematicArtefact("shank", "knee_flexion", rotation=(0.0, -0.03, 0.0)),
)
PELVIS_SLIDE: tuple[SystematicArtefact, ...] = (
    SystematicArtefact("pelvis", "hip_flexion", translation=(0.0, 0.0, 0.010)),
)

PELVIS_BULGE: tuple[SystematicArtefact, ...] = (
    SystematicArtefact("pelvis", "hip_flexion", translation=(-0.008, 0.0, 0.0)),
)

def _other_lab(base: LabSettings) -> LabSettings:
    s = base.sensors
    mats = replace(s.mats, noise_pa=200.0, threshold_pa=700.0, saturation_pa=40000.0, resolution_pa=50.0,
                   cell_gain_spread=0.05, creep_law="linear")
    plates = replace(s.plates, force_noise_n=2.0 * s.plates.force_noise_n, moment_noise_nm=2.0 * s.plates.moment_noise_nm)
    tissue = replace(base.tissue, modulus_pa=25000.0, thickness_m=0.025, stiffening=5.0)
    chair = replace(base.chair, standing_pad=PadPlacement(base.chair.standing_pad.rear_from_hip + 0.02, np.radians(2.0)),
                    payload_location=np.array([0.0, 0.0, 0.25]), exo_drive_stiffness=250.0, exo_smoothing_rad_s=0.05)
    return replace(base, tissue=tissue, chair=chair, sensors=replace(s, mats=mats, plates=plates))


ARTEFACT_VARIANTS: dict[str, tuple[SystematicArtefact, ...]] = {
    "skin_lag": SKIN_LAG, "pelvis_slide": PELVIS_SLIDE, "skin_lag_pelvis": SKIN_LAG + PELVIS_SLIDE,
    "pelvis_bulge": PELVIS_BULGE}
OTHER_BODY = (("r_thigh", 1.06), ("l_thigh", 1.06), ("r_shank", 0.95), ("l_shank", 0.95),
              ("trunk_mid", 1.08), ("trunk_upper", 0.93))
SETTINGS_VARIANTS: dict[str, Callable[[LabSettings], LabSettings]] = {
    "other_lab": _other_lab, "other_body": lambda base: replace(base, body_scale=OTHER_BODY)}
VARIANTS = (*ARTEFACT_VARIANTS, *SETTINGS_VARIANTS)


class VariantError(KeyError):
    def __init__(self, name: str) -> None:
        super().__init__(f"lab variant {name!r}: known {', '.join(VARIANTS)}")
        self.name = name


def variant_settings(name: str, base: LabSettings | None = None) -> LabSettings:
    """The lab's settings with the named variant's change."""
    base = base or lab_settings()
    if name in SETTINGS_VARIANTS:
        return SETTINGS_VARIANTS[name](base)
    if name not in ARTEFACT_VARIANTS:
        raise VariantError(name)
    artefact = replace(base.sensors.artefact, systematic=ARTEFACT_VARIANTS[name])
    return replace(base, sensors=replace(base.sensors, artefact=artefact))


def lab_or_variant(name: str | None) -> LabSettings:
    """The named variant's settings, or the project's lab's for None."""
    return variant_settings(name) if name else lab_settings()
