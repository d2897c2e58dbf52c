"""The exoskeleton's own torques: passive hip elements and carbon beams as generalized forces.

- Passive hip element, seed 001 eqs. (6)-(8) (devices/passive_hip.py), at the exo hip angle of
  the misalignment regression, eq. (23) with Table 3 (devices/misalignment.py): the rigid
  coupling leaves misalignment out of the kinematics, the regression puts it back into the
  state of the passive element, as the paper does. Both sides act on the lumped `exo_hip`
  coordinate (2 x one side's counter torque, resisting flexion).
- Beams, seed 001 eqs. (13)-(16) with N = 8 (devices/beam.py): the beam end at the loop-closed
  connector position (L_x = L0 + exo_beam_axial along the unloaded beams, L_y =
  exo_beam_transverse forward; `deflection: kinematic`) or at the regression's connector
  deflection eq. (22) at the same distance (`deflection: regression`). The connector rolls on
  the beams, so their load on it is normal to the beam's end tangent: the load direction alpha
  is the fixed point alpha = pi/2 - phi_tip (eq. (9)'s F acts along (-cos a, sin a) in beam
  axes), warm-started from the previous frame. Generalized forces on the two beam-end
  prismatics: the connector's load from all `count` beams, in pelvis-module axes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exo_core.config import load
from exo_core.devices.beam import BeamParameters, BeamSolution, end_position, solve_elastica, solve_polynomial
from exo_core.devices.misalignment import MisalignmentModel, exo_state
from exo_core.devices.passive_hip import PassiveHipParameters, torque as hip_torque
from exo_core.models.spinal import SpinalModel

DEFLECTIONS = ("kinematic", "regression")
_TIP_TOLERANCE = 1e-9  # rad, fixed point of the load direction
_TIP_ITERATIONS = 12


class PassiveElementError(RuntimeError):
    """The beam could not be solved at the loop-closed end position."""

    def __init__(self, problem: str, l_x: float, l_y: float) -> None:
        super().__init__(f"beam end ({l_x:.4f}, {l_y:.4f}) m: {problem}")
        self.problem, self.l_x, self.l_y = problem, l_x, l_y


@dataclass(frozen=True)
class PassiveSettings:
    hip: PassiveHipParameters
    beam: BeamParameters
    regression: MisalignmentModel
    order: int  # N of eqs. (13)-(16)
    deflection: str  # DEFLECTIONS

    def __post_init__(self) -> None:
        if self.deflection not in DEFLECTIONS:
            raise ValueError(f"beam deflection {self.deflection!r}: expected one of {DEFLECTIONS}")

    @staticmethod
    def prototype(deflection: str = "kinematic") -> "PassiveSettings":
        """Table 6 column O, Table 3, N from config/spinal_exo.yaml."""
        order = int(load("spinal_exo", ("beam",))["beam"]["polynomial_order"])
        return PassiveSettings(PassiveHipParameters.prototype(), BeamParameters.prototype(), MisalignmentModel.table3(),
                               order, deflection)


@dataclass(frozen=True)
class PassiveState:
    """One frame of the passive elements (SI; torques >= 0 resist flexion)."""

    exo_hip_angle: float  # eq. (23), rad
    hip_torque: float  # one side, N m
    beam_end: tuple[float, float]  # (L_x, L_y), m
    beam_deflection: float  # theta_T^E, rad
    beam_force: float  # one beam, N, along alpha
    beam_alpha: float  # rad
    beam_torque: float  # all beams at the clamp, N m (positive pushes the trunk into extension)
    beam_iterations: int  # polynomial solves this frame
    elastica_fallback: bool


class PassiveElements:
    """Generalized forces of the passive elements on the spinal model's coordinates."""

    def __init__(self, exo: SpinalModel, settings: PassiveSettings | None = None) -> None:
        self.exo, self.s = exo, settings or PassiveSettings.prototype()
        self._alpha = 0.5 * np.pi
        self.last: PassiveState | None = None

    def beam(self, l_x: float, l_y: float) -> tuple[BeamSolution, float, int, bool]:
        """Tip-normal load of one beam with its end at (l_x, l_y), warm-started alpha."""
        alpha, fallback = self._alpha, False
        for k in range(1, _TIP_ITERATIONS + 1):
            sol = solve_polynomial(l_x, l_y, alpha, self.s.beam, self.s.order)
            if not sol.converged:  # Newton's stop test can stall on near-zero coefficients
                sol, fallback = solve_elastica(l_x, l_y, alpha, self.s.beam), True
            if not sol.converged:
                raise PassiveElementError(sol.message, l_x, l_y)
            new = 0.5 * np.pi - sol.tip_angle
            if abs(new - alpha) < _TIP_TOLERANCE:
                self._alpha = new
                return sol, new, k, fallback
            alpha = new
        raise PassiveElementError("load direction did not settle", l_x, l_y)

    def forces(self, q_e: np.ndarray, lumbar_flexion: float, hip_flexion: float) -> np.ndarray:
        """(nv_e,) generalized forces at exo coordinates q_e and the human angles of eqs. 22-23."""
        idx = self.exo.idx_v
        regression = exo_state(self.s.regression, lumbar_flexion, hip_flexion)
        alpha_hip = float(regression.exo_hip)
        tau_hip = float(hip_torque(alpha_hip, self.s.hip))
        l_x = self.exo.geometry.beam_length + q_e[self.exo.idx_q["exo_beam_axial"]]
        l_y = q_e[self.exo.idx_q["exo_beam_transverse"]]
        deflection = float(np.arctan2(l_y, l_x))
        if self.s.deflection == "regression":
            deflection = float(regression.torso_connector)
            l_x, l_y = end_position(float(np.hypot(l_x, l_y)), deflection)
        sol, alpha, solves, fallback = self.beam(float(l_x), float(l_y))
        n = self.s.beam.count
        out = np.zeros(self.exo.model.nv)
        out[idx["exo_hip"]] = -2.0 * tau_hip  # both sides on the lumped bar, resisting flexion
        # beams -> connector: n F (-sin a, cos a) in (pelvis x = transverse, pelvis z = axial)
        out[idx["exo_beam_transverse"]] = -n * sol.force * np.sin(alpha)
        out[idx["exo_beam_axial"]] = n * sol.force * np.cos(alpha)
        self.last = PassiveState(alpha_hip, tau_hip, (float(l_x), float(l_y)), deflection, sol.force, alpha,
                                 n * sol.base_torque, solves, fallback)
        return out


__all__ = ["DEFLECTIONS", "PassiveElementError", "PassiveElements", "PassiveSettings", "PassiveState"]
