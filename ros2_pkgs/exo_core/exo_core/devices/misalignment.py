"""Misalignment regression: exoskeleton joint state from the human's posture.

Seed 001, section 3.3, eqs. (22)-(23) with Table 3. The exoskeleton is not rigidly aligned
with the body; from motion capture of subjects wearing the prototype, the state of the
passive elements was fitted linearly to two human angles (all in rad):

    theta_T^E = p_T^C + p_T^T theta_T^H + p_T^H theta_H^H        (22)  torso connector / beams
    theta_H^E = p_H^C + p_H^T theta_T^H + p_H^H theta_H^H        (23)  exo hip joint

theta_T^H is the flexion of the middle trunk alone (theta_H7 in Fig. 1; the paper found it
fits better than middle + upper trunk), theta_H^H the human hip flexion (theta_H4).
theta_T^E = atan(l_E8 / l_E7) is the deflection of the torso-module connector, i.e. the
direction of the beam end seen from the beam clamp; theta_H^E is the alpha of the passive hip
element (passive_hip.py). Table 3's variances: 0.0019 rad^2 (R^2 0.9653) and 0.0053 rad^2
(R^2 0.9821); the table caption lists the same symbol twice, so which variance belongs to
which output is ambiguous in the source and we keep both only as documentation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class RegressionCoefficients:
    """One row of eq. (22) or (23): constant, torso and hip coefficients."""

    constant: float
    torso: float
    hip: float

    def __call__(self, torso_flexion: np.ndarray, hip_flexion: np.ndarray) -> np.ndarray:
        return self.constant + self.torso * np.asarray(torso_flexion, float) \
            + self.hip * np.asarray(hip_flexion, float)


@dataclass(frozen=True)
class MisalignmentModel:
    """Table 3 regression for the torso connector (T) and the exo hip (H)."""

    torso_connector: RegressionCoefficients  # p_T^C, p_T^T, p_T^H
    exo_hip: RegressionCoefficients  # p_H^C, p_H^T, p_H^H

    @classmethod
    def from_mapping(cls, block: dict[str, Any]) -> "MisalignmentModel":
        """From the `misalignment` block of config/spinal_exo.yaml."""
        def row(d: dict[str, Any]) -> RegressionCoefficients:
            return RegressionCoefficients(float(d["constant"]), float(d["torso"]), float(d["hip"]))
        return cls(row(block["torso_connector"]), row(block["exo_hip"]))

    @classmethod
    def table3(cls) -> "MisalignmentModel":
        """Table 3 as config/spinal_exo.yaml holds it."""
        from exo_core.config import load

        return cls.from_mapping(load("spinal_exo", ("misalignment",))["misalignment"])


@dataclass(frozen=True)
class ExoState:
    """Exoskeleton deflections predicted from the human posture (rad)."""

    torso_connector: np.ndarray  # theta_T^E, eq. (22)
    exo_hip: np.ndarray  # theta_H^E, eq. (23): alpha of the passive hip element


def exo_state(model: MisalignmentModel, torso_flexion: np.ndarray | float,
              hip_flexion: np.ndarray | float) -> ExoState:
    """Eqs. (22)-(23) at middle-trunk flexion and hip flexion (rad); vectorised."""
    return ExoState(np.asarray(model.torso_connector(torso_flexion, hip_flexion)),
                    np.asarray(model.exo_hip(torso_flexion, hip_flexion)))
