"""Recruitment of the human's muscle torque generators from net joint moments, seed 001 eqs. (2)-(3).

Per joint j with a flexor/extensor pair (devices/mtg.py), the net moment must be

    tau_j = A_fl a_fl + P_fl - (A_ex a_ex + P_ex) - beta_j qdot_j,   a in [0, 1]

(A = tau_0 f^A f^V, P = tau_0 s^P f^P (1 - beta^P omega/omega_max), eq. 3; beta_j eq. 2). The
recruitment QP  min sum_j w_j (a_fl^2 + a_ex^2)  subject to these equalities (seed 001's
objective (33) penalises the normalised active torques; any positive weights give the same
answer here) separates per joint, because the MTGs are uniarticular: only the generator that
acts in the direction of the remaining moment r = tau_j + beta_j qdot_j - P_fl + P_ex is
activated, a = |r| / A, and a > 1 is clipped to 1 with the unmet moment reported. This closed
form is the QP's exact minimiser (tests check it against ProxSuite), so no solver runs per frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from exo_core.config import load
from exo_core.devices.mtg import MTGParameters, capacity, joint_damping, load_mtgs, mtg_name
from exo_core.models.human import HumanModel

_UNMET_TOLERANCE = 1e-9  # N m
# model coordinate -> (MTG joint in config/spinal_exo.yaml `mtg`, side)
MTG_COORDINATES: dict[str, tuple[str, str | None]] = {
    "lumbar_flexion": ("lumbar", None), "hip_flexion_r": ("hip", "r"), "hip_flexion_l": ("hip", "l"),
    "knee_flexion_r": ("knee", "r"), "knee_flexion_l": ("knee", "l"),
}


@dataclass(frozen=True)
class MTGRecruitment:
    """One frame: per generator (contract names) activation, joint-direction torque tau^MTG
    (N m, >= 0 in the generator's own direction), and per coordinate the unmet moment (N m)."""

    names: tuple[str, ...]
    activations: np.ndarray
    torques: np.ndarray
    unmet: dict[str, float]
    passive: np.ndarray  # the passive part of `torques` (tau_0 s^P f^P (...), eq. 3), N m

    @property
    def saturated(self) -> bool:
        return any(abs(u) > _UNMET_TOLERANCE for u in self.unmet.values())


_STACKED_FIELDS = ("max_isometric_torque", "max_velocity", "optimal_angle", "active_width", "eccentric_multiplier",
                   "passive_zero_angle", "passive_one_angle", "passive_damping", "passive_scale", "passive_shift",
                   "sign", "hill_curvature", "eccentric_curvature")


def stacked(params: list[MTGParameters]) -> SimpleNamespace:
    """Several MTGs as one parameter object with array fields, so that devices.mtg.capacity
    evaluates them all in one call (its curves broadcast over parameters as over angles)."""
    fields = {f: np.array([getattr(p, f) for p in params]) for f in _STACKED_FIELDS}
    return SimpleNamespace(joint="stacked", direction=params[0].direction, **fields)


class MTGRecruiter:
    def __init__(self, human: HumanModel, mtgs: dict[str, MTGParameters] | None = None, eta: float | None = None) -> None:
        mtgs = mtgs or load_mtgs()
        eta = float(load("spinal_exo", ("joint_damping_eta",))["joint_damping_eta"]) if eta is None else eta
        self.coordinates = tuple(MTG_COORDINATES)
        flexors, extensors, names = [], [], []
        for coord, (joint, side) in MTG_COORDINATES.items():
            flexors.append(mtgs[mtg_name(joint, "flexion")])
            extensors.append(mtgs[mtg_name(joint, "extension")])
            names += [mtg_name(joint, "flexion", side), mtg_name(joint, "extension", side)]
        self.names = tuple(names)
        self._iq = np.array([human.idx_q[c] for c in self.coordinates])
        self._iv = np.array([human.idx_v[c] for c in self.coordinates])
        self._beta = np.array([joint_damping(f, e, eta) for f, e in zip(flexors, extensors)])
        self._fl, self._ex = stacked(flexors), stacked(extensors)

    def recruit(self, q: np.ndarray, v: np.ndarray, moments: dict[str, float]) -> MTGRecruitment:
        """`moments`: net joint moment per coordinate (N m, flexion positive)."""
        angle, rate = q[self._iq], v[self._iv]
        cf, ce = capacity(self._fl, angle, rate), capacity(self._ex, angle, rate)
        tau = np.array([moments[c] for c in self.coordinates])
        remaining = tau + self._beta * rate - cf.passive + ce.passive
        flex = remaining > 0.0
        a_fl = np.where(flex, np.minimum(remaining / np.maximum(cf.max_active, 1e-12), 1.0), 0.0)
        a_ex = np.where(flex, 0.0, np.minimum(-remaining / np.maximum(ce.max_active, 1e-12), 1.0))
        unmet = remaining - a_fl * cf.max_active + a_ex * ce.max_active
        acts = np.column_stack([a_fl, a_ex]).ravel()
        torques = np.column_stack([a_fl * cf.max_active + cf.passive, a_ex * ce.max_active + ce.passive]).ravel()
        passive = np.column_stack([cf.passive, ce.passive]).ravel()
        return MTGRecruitment(self.names, acts, torques, dict(zip(self.coordinates, unmet.tolist())), passive)


__all__ = ["MTG_COORDINATES", "MTGRecruiter", "MTGRecruitment", "stacked"]
