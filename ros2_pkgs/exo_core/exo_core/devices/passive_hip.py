"""Passive hip element (PH) of the spinal exoskeleton: spring, cable and half-heart profile.

Seed 001, section 3.2.1, eqs. (6)-(8) (after the MACCEPA 2.0 cam mechanism, ref. [33]):

    tau = S (-C + B + D + E + P) J                                               (6)
    D = R lambda,  E = sqrt(A^2 - R^2),  J = C sin(lambda - alpha),
    A = sqrt(I^2 + H^2),  I = C cos(alpha) - B,  H = R - C sin(alpha),            (7)
    gamma = atan(H / I),  theta = atan(E / R),  lambda = pi/2 - gamma - theta,
    E > 0 (the profile is fabricable).                                           (8)

Reading of the terms (our derivation; it makes every term a length). A = sqrt(I^2 + H^2) is
the distance from the rollers to the centre of the profile circle in the frame turning with
the thigh, so E = sqrt(A^2 - R^2) is the length of the straight cable run from the rollers
to its tangent point on the profile (real only while the rollers stay outside the circle:
hence constraint (8)); gamma and theta are the angles of that line and of the tangent, and
lambda is the arc the cable wraps around the profile, D = R lambda its length. At alpha = 0:
I = C - B, H = R, so E = C - B, gamma + theta = pi/2, lambda = 0 and D = 0, hence
-C + B + D + E = 0: this sum is the spring's elongation caused by the joint rotation, and
J = C sin(lambda - alpha) (0 at alpha = 0) is the moment arm of the cable force about the
joint. So eq. (6) is [spring force S (elongation + pretension)] x [moment arm],
N/m * m * m = N m, provided P is a length. The identities need C > B (for C < B the alpha = 0
wrap angle comes out negative), which we enforce together with (8).

P is given in % (Table 6: 30 %). We take it as a fraction of the spring's usable travel
`spring_travel` (config/spinal_exo.yaml), so P [m] = P% * travel: the knob of the real device
sets how far the spring is preloaded, independent of the profile geometry, so the C panel of
Fig. 3 does not change the preload. The paper gives neither S nor the travel; the values in
the config are our choices, sized so the prototype gives tens of N m at large hip flexion
(the order of Fig. 5's PH torques).

We use atan2(H, I) for gamma: identical to atan(H/I) while I > 0, and it keeps the roller
direction continuous when C cos(alpha) < B at large flexion.

Half heart: the profile exists only on the flexion side, so the element gives a counter
torque in hip flexion (alpha > 0) and none in extension (alpha <= 0). `torque` returns its
magnitude (>= 0); on the exoskeleton thigh it is an extension moment, i.e. negative in the
contract's flexion-positive joint convention.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np


@dataclass(frozen=True)
class PassiveHipParameters:
    """The five parameters p of eq. (5) plus the travel that gives P its length."""

    stiffness: float  # S, N/m (not given in seed 001: our choice, config)
    pretension: float  # P, fraction of spring_travel (Table 6 prototype: 0.30)
    lever_arm: float  # B, m (Table 6: 10 mm)
    roller_distance: float  # C, m (Table 6: 30 mm)
    profile_radius: float  # R, m (Table 6: 7.5 mm)
    spring_travel: float  # m, reference length of the % pretension (our choice, config)

    @property
    def pretension_length(self) -> float:
        """P as a length, m."""
        return self.pretension * self.spring_travel

    def with_(self, **changes: float) -> "PassiveHipParameters":
        """A copy with some parameters changed (for the Fig. 3 sweeps and optimisers)."""
        return replace(self, **changes)

    @classmethod
    def from_mapping(cls, ph: dict[str, Any]) -> "PassiveHipParameters":
        """From the `passive_hip` block of config/spinal_exo.yaml."""
        keys = ("stiffness", "pretension", "lever_arm", "roller_distance", "profile_radius",
                "spring_travel")
        return cls(**{k: float(ph[k]) for k in keys})

    @classmethod
    def prototype(cls) -> "PassiveHipParameters":
        """The prototype (Table 6, column O) as config/spinal_exo.yaml holds it."""
        from exo_core.config import load

        return cls.from_mapping(load("spinal_exo", ("passive_hip",))["passive_hip"])


class UnfabricableProfile(ValueError):
    """Constraint (8) E > 0 fails: the rollers reach into the profile at some angle."""

    def __init__(self, params: PassiveHipParameters, alpha: float, e_squared: float,
                 reason: str = "eq. 8, E > 0") -> None:
        super().__init__(
            f"passive hip profile not fabricable ({reason}): E^2 = {e_squared:.3g} m^2 at "
            f"alpha = {np.rad2deg(alpha):.1f} deg for B = {params.lever_arm * 1e3:.2f} mm, "
            f"C = {params.roller_distance * 1e3:.2f} mm, R = {params.profile_radius * 1e3:.2f} mm")
        self.params = params
        self.alpha = alpha
        self.e_squared = e_squared
        self.reason = reason


@dataclass(frozen=True)
class PassiveHipGeometry:
    """Intermediate quantities of eq. (7), arrays shaped like alpha (flexion side only)."""

    tangent_length: np.ndarray  # E
    wrap_angle: np.ndarray  # lambda
    elongation: np.ndarray  # -C + B + D + E
    moment_arm: np.ndarray  # J


def _e_squared(alpha: np.ndarray, p: PassiveHipParameters) -> np.ndarray:
    """E^2 = I^2 + H^2 - R^2, written out so that it stays exact near zero."""
    b, c, r = p.lever_arm, p.roller_distance, p.profile_radius
    return c**2 + b**2 - 2 * b * c * np.cos(alpha) - 2 * r * c * np.sin(alpha)


def _require_rollers_outside(p: PassiveHipParameters) -> None:
    if p.roller_distance <= p.lever_arm:
        raise UnfabricableProfile(p, 0.0, _e_squared(np.array(0.0), p).item(),
                                  "rollers inside the lever arm, C <= B")


def check_fabricable(p: PassiveHipParameters, alpha_max: float, samples: int = 721) -> None:
    """Raise UnfabricableProfile unless E > 0 on the whole flexion range [0, alpha_max].

    Also rejects C <= B: with the rollers inside the lever arm the alpha = 0 identities of
    eq. (7) fail (lambda < 0, the cable would wrap backwards) even where E > 0.
    """
    _require_rollers_outside(p)
    alpha = np.linspace(0.0, alpha_max, samples)
    e2 = _e_squared(alpha, p)
    worst = int(np.argmin(e2))
    if e2[worst] <= 0.0:
        raise UnfabricableProfile(p, float(alpha[worst]), float(e2[worst]))


def geometry(alpha: np.ndarray, p: PassiveHipParameters) -> PassiveHipGeometry:
    """Eq. (7) at flexion angles alpha (rad, >= 0); raises UnfabricableProfile if E <= 0."""
    alpha = np.asarray(alpha, dtype=float)
    _require_rollers_outside(p)
    e2 = _e_squared(alpha, p)
    if np.any(e2 <= 0.0):
        k = int(np.argmin(e2))
        raise UnfabricableProfile(p, float(alpha.flat[k]), float(e2.flat[k]))
    b, c, r = p.lever_arm, p.roller_distance, p.profile_radius
    i = c * np.cos(alpha) - b
    h = r - c * np.sin(alpha)
    e = np.sqrt(e2)
    gamma = np.arctan2(h, i)
    # Keep gamma continuous from its alpha = 0 value in (0, pi/2): past the branch cut of
    # atan2 (I < 0 and H turning positive again near alpha = 165 deg) it would jump by 2 pi.
    gamma = np.where(gamma > np.pi / 2, gamma - 2 * np.pi, gamma)
    theta = np.arctan(e / r)
    lam = np.pi / 2 - gamma - theta
    elongation = -c + b + r * lam + e
    return PassiveHipGeometry(e, lam, elongation, c * np.sin(lam - alpha))


def torque(alpha: np.ndarray | float, p: PassiveHipParameters) -> np.ndarray:
    """Counter torque of one PH (N m, >= 0 resists flexion) at exo hip angles alpha (rad).

    Eq. (6) on the flexion side, zero for alpha <= 0 (half-heart profile). Vectorised.
    """
    alpha = np.asarray(alpha, dtype=float)
    flexed = np.where(alpha > 0.0, alpha, 0.0)  # extension side: no profile, no cable wrap
    g = geometry(flexed, p)
    tau = p.stiffness * (g.elongation + p.pretension_length) * g.moment_arm
    return np.where(alpha > 0.0, tau, 0.0)
