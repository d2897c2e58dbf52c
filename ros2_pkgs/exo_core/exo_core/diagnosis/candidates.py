"""The library of candidate effects: each one its own physics, with physical parameters.

A candidate says which relations (relations.py) it changes and how: `predict(relations, p)`
gives its model of each of them, `fit(relations, masks)` its parameters from the training
samples. Effect-free, every relation reads its nominal value (0, or 1 for the mat ratio).

| name | value (unit) | physics | relations |
|---|---|---|---|
| payload | kg | a mass carried that the model lacks: the plates carry m g more in every phase | vertical_total |
| mat_gain | ratio | the mats read `gain` times the true normal pressure | mat_seat_ratio |
| mat_creep | 1/min (linear) or 1/decade (log-time) | the mat reading grows with loading time: r0 (1 + c t/60 s) or r0 (1 + c log10(1 + t/1 s)); the law is the one with the better held-out fit | mat_seat_ratio |
| seat_friction | mu | the seat holds at most mu N of shear: the measured shear ratio is min(demand, mu), the demand being the estimate's; "does not bind" when mu exceeds every demand | seat_shear |
| marker_plate_offset | m (which plate) | one plate's markers sit d along its part's x axis from the drawing: the leg's loops open by d along that axis | plate loops |
| exo_joint_friction | rad (Coulomb drive wind-up) | Coulomb + viscous torque at the exo knees winds the encoder's drive up against the motion: encoder - plate knee = c - w sign(omega) - v omega | knee_windup_<side> |
| misalignment | m/rad | the pad drifts along the thigh with the hip flexion (seed 001's misalignment regression): place = c_side + k hip, standing still and seated (across the sit-down), and within the seated sway the same way | pad_along_thigh_<side> |
| inertia | ratio | segment inertia the quasi-static relations leave out: the plates' total force departs from the weight by beta x the fitted body's M a_com (beta ~ 1: the body model's own inertia accounts for it); named when those inertial forces matter | momentum_x, momentum_z |

tissue_compliance has no model in this version: it is listed as a candidate that was not
fitted, never silently dropped.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from exo_core.diagnosis.relations import GRAVITY, Relation

NOT_MODELLED = {  # candidates of issue 11 item 3 without a model here, and why (never silently dropped)
    "tissue_compliance": "not fitted: the model has no tissue law to be a ratio of (the estimator takes the contact "
                         "from the mats); a 2x more compliant tissue sinks the pad ~5 mm deeper into the thigh and "
                         "lowers the peak pressure ~3 %, within the thigh cluster's soft-tissue artefact and a mat's "
                         "calibration class: these channels cannot tell it from another thigh depth or mat gain",
}
PINNED = 0.5  # seat friction: a cap must fit at least twice as well as a constant offset
LOG_REFERENCE_S = 1.0  # log-time creep law: log10(1 + t / this); the usual one-second reference


@dataclass(frozen=True)
class Fitted:
    params: np.ndarray
    value: float
    unit: str
    law: str = ""


@dataclass(frozen=True)
class Candidate:
    name: str
    unit: str
    relations: Callable[[dict[str, Relation]], list[str]]  # the relations it changes, of those present
    n_params: int
    fit: Callable[[dict[str, Relation], dict[str, np.ndarray]], Fitted]
    predict: Callable[[dict[str, Relation], Fitted], dict[str, np.ndarray]]
    floor: Callable[[Fitted, dict[str, Relation]], tuple[bool, str]]  # (beyond the practical floor, why)
    law: str = ""
    qualifier: str = ""  # e.g. which plate


def nominal(relation: Relation) -> np.ndarray:
    base = 1.0 if relation.name == "mat_seat_ratio" else 0.0
    return np.full_like(relation.y, base, dtype=float)


# --- payload ----------------------------------------------------------------------------------
def _payload() -> Candidate:
    floor_kg = 1.0  # below ~1 kg: the legs' mass tolerance and a worn harness; not worth modelling

    def fit(rel, masks):
        r = rel["vertical_total"]
        m = float(np.mean(r.y[masks["vertical_total"]]) / GRAVITY)
        return Fitted(np.array([m]), m, "kg")

    def predict(rel, f):
        return {"vertical_total": np.full_like(rel["vertical_total"].y, f.params[0] * GRAVITY)}

    def floor(f, rel):
        return bool(abs(f.value) >= floor_kg), f"|{f.value:.2f}| kg vs practical floor {floor_kg} kg"

    return Candidate("payload", "kg", lambda rel: ["vertical_total"] if "vertical_total" in rel else [], 1,
                     fit, predict, floor)


# --- mats ---------------------------------------------------------------------------------------
def _mat_gain() -> Candidate:
    floor = 0.05  # 5 %: a calibrated mat's stated accuracy class; below it the gain is not worth modelling

    def fit(rel, masks):
        g = float(np.mean(rel["mat_seat_ratio"].y[masks["mat_seat_ratio"]]))
        return Fitted(np.array([g]), g, "ratio")

    def predict(rel, f):
        return {"mat_seat_ratio": np.full_like(rel["mat_seat_ratio"].y, f.params[0])}

    def beyond(f, rel):
        return bool(abs(f.value - 1.0) >= floor), f"|gain - 1| = {abs(f.value - 1):.3f} vs practical floor {floor}"

    return Candidate("mat_gain", "ratio", lambda rel: ["mat_seat_ratio"] if "mat_seat_ratio" in rel else [], 1,
                     fit, predict, beyond)


def _creep_basis(law: str, loading_s: np.ndarray) -> np.ndarray:
    if law == "linear":
        return loading_s / 60.0
    return np.log10(1.0 + loading_s / LOG_REFERENCE_S)


def _mat_creep(law: str) -> Candidate:
    # The floor is on what the law does over a minute of loading, not over the recording: a short
    # trial sees only the start of the creep (0.1/min linear is 2.5 % in a 15 s seated window and
    # 10 % a minute in), and the user's sessions are longer than the trial. Below 3 % in the first
    # loaded minute it is within a mat's drift between calibrations (our choice).
    floor_change, floor_window_s = 0.03, 60.0

    def fit(rel, masks):
        r = rel["mat_seat_ratio"]
        keep = masks["mat_seat_ratio"]
        basis = _creep_basis(law, r.extra["loading_s"][keep])
        A = np.column_stack([np.ones_like(basis), basis])
        (r0, slope), *_ = np.linalg.lstsq(A, r.y[keep], rcond=None)
        c = float(slope / r0)
        return Fitted(np.array([r0, c]), c, "1/min" if law == "linear" else "1/decade", law)

    def predict(rel, f):
        r = rel["mat_seat_ratio"]
        return {"mat_seat_ratio": f.params[0] * (1.0 + f.params[1] * _creep_basis(law, r.extra["loading_s"]))}

    def beyond(f, rel):
        change = abs(f.params[1]) * float(_creep_basis(law, np.array(floor_window_s)))
        return bool(change >= floor_change), (f"modelled change {100 * change:.1f} % in the first minute of loading "
                                              f"vs practical floor {100 * floor_change:g} %")

    return Candidate("mat_creep", "1/min" if law == "linear" else "1/decade",
                     lambda rel: ["mat_seat_ratio"] if "mat_seat_ratio" in rel else [], 2, fit, predict, beyond,
                     law=law)


# --- seat friction -----------------------------------------------------------------------------
def _seat_friction() -> Candidate:
    """The seat holds at most mu N of shear: measured ratio = min(demand, mu). Fitted by a 1-D
    search; when the best mu is above every demand the friction does not bind (and says so)."""
    floor_change = 0.02  # mean shear-ratio deficit it explains: below it, it is the estimate's own bias

    def capped(demand, mu):
        return np.minimum(demand, mu) - demand

    def fit(rel, masks):
        r = rel["seat_shear"]
        keep = masks["seat_shear"]
        demand, y = r.extra["demand"][keep], r.y[keep]
        top = float(np.max(demand))
        grid = np.linspace(0.02, top + 0.01, 200)
        sse = [float(np.sum((y - capped(demand, mu)) ** 2)) for mu in grid]
        mu = float(grid[int(np.argmin(sse))])
        return Fitted(np.array([mu, top]), mu, "mu", "binds" if mu < top else "does not bind")

    def predict(rel, f):
        r = rel["seat_shear"]
        return {"seat_shear": capped(r.extra["demand"], f.params[0])}

    def beyond(f, rel):
        r = rel["seat_shear"]
        change = float(np.mean(-capped(r.extra["demand"], f.params[0])))
        if f.params[0] >= f.params[1]:
            return False, f"does not bind: the seat held every shear demanded (mu >= {f.params[1]:.2f})"
        # A cap pins the measured ratio at mu while the demand moves; a measured ratio that
        # follows the demand at an offset is the estimate's own bias, not friction.
        sse_cap = float(np.sum((r.y - capped(r.extra["demand"], f.params[0])) ** 2))
        sse_offset = float(np.sum((r.y - np.mean(r.y)) ** 2))
        if sse_cap > PINNED * sse_offset:
            return False, (f"not a cap: the measured ratio follows the demand (a cap at mu = {f.value:.3f} fits "
                           f"{sse_cap / max(sse_offset, 1e-12):.2f} x worse than a constant offset)")
        return bool(change >= floor_change), (f"binds at mu = {f.value:.3f}; mean shear-ratio deficit {change:.3f} "
                                              f"vs practical floor {floor_change}")

    return Candidate("seat_friction", "mu", lambda rel: ["seat_shear"] if "seat_shear" in rel else [], 1,
                     fit, predict, beyond)


# --- marker plates ------------------------------------------------------------------------------
# Which loops a displaced plate opens, and with which sign along its part's x axis
# (relations.plate_closures: knee = upper - lower origin, pad_joint = pad point - upper end,
# floor = lower end height - floor).
_LOOPS = {"seat": {"pad_joint": 1.0}, "upper": {"knee": 1.0, "pad_joint": -1.0}, "lower": {"knee": -1.0, "floor": 1.0}}


def _plate(side: str, part: str) -> Candidate:
    floor_m = 0.005  # 5 mm: the plates' mounting tolerance and the fit's own scatter
    names = {loop: f"plate_loop_{side}_{loop}" for loop in _LOOPS[part]}
    axis_key = f"x_{part}"

    def present(rel):
        return [n for n in names.values() if n in rel]

    def design(rel, loop):
        r = rel[names[loop]]
        axis = r.extra[axis_key]
        return _LOOPS[part][loop] * (axis[:, 2] if loop == "floor" else axis)

    def fit(rel, masks):
        num = den = 0.0
        for loop, name in names.items():
            if name not in rel:
                continue
            a, y = design(rel, loop)[masks[name]], rel[name].y[masks[name]]
            num += float(np.sum(a * y))
            den += float(np.sum(a * a))
        d = num / den if den > 0 else 0.0
        return Fitted(np.array([d]), d, "m")

    def predict(rel, f):
        return {name: f.params[0] * design(rel, loop) for loop, name in names.items() if name in rel}

    def beyond(f, rel):
        return bool(abs(f.value) >= floor_m), f"|{1000 * f.value:.1f}| mm vs practical floor {1000 * floor_m:g} mm"

    return Candidate("marker_plate_offset", "m", present, 1, fit, predict, beyond, qualifier=f"exo_{side}_{part}")


# --- one law shared by several relations, each with its own constant ---------------------------
def _fit_shared_law(rel: dict[str, Relation], masks: dict[str, np.ndarray], names: list[str],
                    law: Callable[[Relation], np.ndarray]) -> np.ndarray:
    """Least squares of y_n = c_n + law(r_n) @ b over the relations `names` (the per-relation
    constant c_n: where a pad was strapped, a knee encoder's zero, a plate's offset); `law(r)`
    gives the (T, k) covariates. Returns [c_1 .. c_N, b_1 .. b_k]."""
    blocks, ys = [], []
    for i, name in enumerate(names):
        r, m = rel[name], masks[name]
        basis = law(r)[m]
        block = np.zeros((len(basis), len(names) + basis.shape[1]))
        block[:, i] = 1.0
        block[:, len(names):] = basis
        blocks.append(block)
        ys.append(r.y[m])
    coef, *_ = np.linalg.lstsq(np.vstack(blocks), np.concatenate(ys), rcond=None)
    return np.asarray(coef, float)


def _predict_shared_law(rel: dict[str, Relation], names: list[str], law: Callable[[Relation], np.ndarray],
                        params: np.ndarray) -> dict[str, np.ndarray]:
    return {name: params[i] + law(rel[name]) @ params[len(names):] for i, name in enumerate(names)}


# --- interface misalignment ---------------------------------------------------------------------
PAD_SIDES = ("right", "left")


def _misalignment() -> Candidate:
    """The pad drifts along the thigh with the hip angle (seed 001's misalignment regression):
    pad place along the thigh = c_side + k * hip flexion, k in m/rad, the same law both sides
    (c_side: where each pad was strapped, which the effect-free model fits as well). The
    relation holds standing still and seated, so k is read across the sit-down's ~1.3 rad of hip
    flexion; blocked over time, the standing block held out is predicted from the seated sway
    alone, so a pad that merely settles elsewhere when seated (a step, not a drift with the hip)
    does not fit held out."""
    floor_k = 0.01  # 1 cm per rad: the thigh cluster's soft-tissue artefact moves the fitted femur by a few mm over the hip's range

    def present(rel):
        return [f"pad_along_thigh_{s}" for s in PAD_SIDES if f"pad_along_thigh_{s}" in rel]

    def hip(r):
        return r.extra["hip"][:, None]

    def fit(rel, masks):
        coef = _fit_shared_law(rel, masks, present(rel), hip)
        return Fitted(coef, float(coef[-1]), "m/rad")

    def predict(rel, f):
        return _predict_shared_law(rel, present(rel), hip, f.params)

    def beyond(f, rel):
        # The drift must follow the hip within the seated posture too (its sway), the same way:
        # a pad that settles elsewhere once seated also moves across the sit-down, not with the sway.
        names = present(rel)
        sway = fit(rel, {n: rel[n].extra["seated"] for n in names}).value
        note = (f"|{100 * f.value:.2f}| cm/rad across the sit-down, {100 * sway:.2f} cm/rad within the seated sway, "
                f"vs practical floor {100 * floor_k:g} cm/rad")
        return bool(abs(f.value) >= floor_k and abs(sway) >= floor_k and sway * f.value > 0), note

    # n_params 1: the per-side offsets are the effect-free model's too (free_offset)
    return Candidate("misalignment", "m/rad", present, 1, fit, predict, beyond)


# --- exo joint friction --------------------------------------------------------------------------
def _exo_joint_friction() -> Candidate:
    """Coulomb and viscous friction at the exo knees: the drive between knee and encoder winds
    up by torque / drive stiffness against the motion, so encoder - plate knee angle =
    c - w sign(omega) - v omega (sign smoothed over the encoder velocity's noise). Fitted: c per
    side, w (rad) and v (rad per rad/s), the same law both knees. The value is the Coulomb
    wind-up w; the torque is w times the drive's stiffness, which /recording/info does not give."""
    floor_w = 0.002  # rad: ~0.1 deg, the plates' knee angle is good to a few mrad over a window

    def present(rel):
        return [f"knee_windup_{s}" for s in PAD_SIDES if f"knee_windup_{s}" in rel]

    def bases(r):
        return np.column_stack([-np.tanh(r.extra["omega"] / r.extra["omega_noise"]), -r.extra["omega"]])

    def fit(rel, masks):
        coef = _fit_shared_law(rel, masks, present(rel), bases)
        return Fitted(coef, float(coef[-2]), "rad")

    def predict(rel, f):
        return _predict_shared_law(rel, present(rel), bases, f.params)

    def beyond(f, rel):
        return bool(f.value >= floor_w), (f"Coulomb drive wind-up {1000 * f.value:.1f} mrad against the knee's motion "
                                          f"(viscous {1000 * f.params[-1]:.1f} mrad per rad/s) vs practical floor "
                                          f"{1000 * floor_w:g} mrad")

    return Candidate("exo_joint_friction", "rad", present, 4, fit, predict, beyond)


# --- segment inertia ---------------------------------------------------------------------------
def _inertia() -> Candidate:
    """The plates' total force departs from the weight by the rate of the body's momentum,
    beta M a_com (the fitted body's mass and centre-of-mass acceleration, in the postural
    band): the quasi-static relations leave it out. beta is the share of the body model's
    inertial force the plates show (~1 when the segments' inertia is as modelled). Named only
    when those forces matter: quiet sway's are a fraction of a per cent of body weight."""
    floor_share = 0.005  # RMS inertial force >= 0.5 % of body weight: below, the quasi-static relations are within the plates' own class (our choice)
    names = ("momentum_x", "momentum_z")

    def present(rel):
        return [n for n in names if n in rel]

    def inertial(r):
        return r.extra["inertial"][:, None]

    def fit(rel, masks):
        coef = _fit_shared_law(rel, masks, present(rel), inertial)
        return Fitted(coef, float(coef[-1]), "ratio")

    def predict(rel, f):
        return _predict_shared_law(rel, present(rel), inertial, f.params)

    def beyond(f, rel):
        used = present(rel)
        force = float(np.sqrt(np.mean(np.concatenate([(f.value * rel[n].extra["inertial"]) ** 2 for n in used]))))
        weight = float(rel[used[0]].extra["weight_n"])
        return bool(f.value > 0 and force >= floor_share * weight), (
            f"inertial force {force:.2f} N RMS = {100 * force / weight:.2f} % of body weight vs practical floor "
            f"{100 * floor_share:g} %")

    return Candidate("inertia", "ratio", present, 1, fit, predict, beyond)


def library() -> list[Candidate]:
    return [_payload(), _seat_friction(), _mat_gain(), _mat_creep("linear"), _mat_creep("log-time"),
            *(_plate(s, p) for s in ("r", "l") for p in ("seat", "upper", "lower")), _misalignment(), _exo_joint_friction(),
            _inertia()]


__all__ = ["Candidate", "Fitted", "library", "nominal", "NOT_MODELLED"]
