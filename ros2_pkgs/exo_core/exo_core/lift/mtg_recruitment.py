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

import numpy as np

from exo_core.config import load
from exo_core.devices.mtg import MTGParameters, capacity, joint_damping, load_mtgs, mtg_name
from exo_core.models.human import HumanModel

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

    @property
    def saturated(self) -> bool:
        return any(abs(u) > 0.0 for u in self.unmet.values())


class MTGRecruiter:
    def __init__(self, human: HumanModel, mtgs: dict[str, MTGParameters] | None = None, eta: float | None = None) -> None:
        mtgs = mtgs or load_mtgs()
        eta = float(load("spinal_exo", ("joint_damping_eta",))["joint_damping_eta"]) if eta is None else eta
        self.human = human
        self.pairs = []  # (coordinate, q index, v index, flexor, extensor, side, beta)
        names = []
        for coord, (joint, side) in MTG_COORDINATES.items():
            fl, ex = mtgs[mtg_name(joint, "flexion")], mtgs[mtg_name(joint, "extension")]
            self.pairs.append((coord, human.idx_q[coord], human.idx_v[coord], fl, ex, side, joint_damping(fl, ex, eta)))
            names += [mtg_name(joint, "flexion", side), mtg_name(joint, "extension", side)]
        self.names = tuple(names)

    def recruit(self, q: np.ndarray, v: np.ndarray, moments: dict[str, float]) -> MTGRecruitment:
        """`moments`: net joint moment per coordinate (N m, flexion positive)."""
        acts, torques, unmet = [], [], {}
        for coord, iq, iv, fl, ex, side, beta in self.pairs:
            angle, rate = float(q[iq]), float(v[iv])
            cf, ce = capacity(fl, angle, rate), capacity(ex, angle, rate)
            remaining = moments[coord] + beta * rate - float(cf.passive) + float(ce.passive)
            a_fl = a_ex = 0.0
            if remaining > 0.0:
                a_fl = min(remaining / max(float(cf.max_active), 1e-12), 1.0)
                unmet[coord] = remaining - a_fl * float(cf.max_active)
            else:
                a_ex = min(-remaining / max(float(ce.max_active), 1e-12), 1.0)
                unmet[coord] = remaining + a_ex * float(ce.max_active)
            acts += [a_fl, a_ex]
            torques += [a_fl * float(cf.max_active) + float(cf.passive), a_ex * float(ce.max_active) + float(ce.passive)]
        return MTGRecruitment(self.names, np.array(acts), np.array(torques), unmet)


__all__ = ["MTG_COORDINATES", "MTGRecruiter", "MTGRecruitment"]
