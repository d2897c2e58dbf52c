"""Choose the effect: blocked cross-validation over time, a complexity penalty, practical floors.

Each relation's usable samples are cut into FOLDS contiguous time blocks. A candidate is fitted
on all blocks but one and scored on the one left out, for every block; its held-out mean
squared departure (MSE) on each relation it changes is compared with the effect-free model's:

    gain = sum over its relations of log((MSE_none + s^2) / (MSE_candidate + s^2))

(s: the relation's sample noise from the data, so a relation already at its noise level
contributes nothing either way). A candidate is eligible when its value, fitted on all
samples, is past its practical floor, and its gain exceeds PENALTY per parameter. The eligible
candidate with the largest penalised gain is chosen; without one the verdict is "none".
CI: jackknife over the folds' fitted values (95 %, normal).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from exo_core.diagnosis.candidates import Candidate, Fitted, nominal
from exo_core.diagnosis.relations import Relation

FOLDS = 5
PENALTY = 0.1  # log-MSE units per parameter


@dataclass
class Scored:
    candidate: Candidate
    fitted: Fitted | None
    gain: float
    penalised: float
    beyond_floor: bool
    floor_note: str
    ci: tuple[float, float]
    heldout_rms_before: dict[str, float] = field(default_factory=dict)
    heldout_rms_after: dict[str, float] = field(default_factory=dict)
    reason: str = ""
    # Whole residual held out, where the figures above are the effect's signature (`signature`)
    heldout_total_before: dict[str, float] = field(default_factory=dict)
    heldout_total_after: dict[str, float] = field(default_factory=dict)
    signature_noise: dict[str, float] = field(default_factory=dict)  # of the signature's bin means


def usable(relation: Relation, masks: dict[str, np.ndarray]) -> np.ndarray:
    return masks.get(relation.name, np.ones(len(relation.t), bool))


def fold_masks(relation: Relation, keep: np.ndarray) -> list[np.ndarray]:
    """FOLDS contiguous blocks of the usable samples (time order)."""
    idx = np.flatnonzero(keep)
    return [np.isin(np.arange(len(relation.t)), part) for part in np.array_split(idx, FOLDS)]


def baseline(relation: Relation, train: np.ndarray) -> np.ndarray:
    """The effect-free model of a relation, fitted on the training samples: its nominal value,
    plus, for a relation known only up to a constant (extra `free_offset`, e.g. where a pad was
    strapped), that constant's training mean."""
    base = nominal(relation)
    if (relation.extra or {}).get("free_offset"):
        base = base + float(np.mean(relation.y[train] - base[train]))
    return base


def signature(residual: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """The component of a residual on the effect's signature: each sample replaced by the mean
    of the residual over the samples that share its label (e.g. the knee moving back, still,
    forward): what the effect predicts is a function of the label; the scatter within a label
    (a plate's noise) averages out."""
    out = np.zeros_like(residual, dtype=float)
    for b in np.unique(labels):
        m = labels == b
        out[m] = residual[m].mean(axis=0)
    return out


def _sq(y: np.ndarray) -> np.ndarray:
    return y ** 2 if y.ndim == 1 else np.sum(y ** 2, axis=1)


def score(candidate: Candidate, relations: dict[str, Relation], keep: dict[str, np.ndarray]) -> Scored | None:
    names = candidate.relations(relations)
    if not names:
        return None
    folds = {n: fold_masks(relations[n], keep[n]) for n in names}
    err_c = {n: [] for n in names}
    err_0 = {n: [] for n in names}
    sig_c = {n: [] for n in names}
    sig_0 = {n: [] for n in names}
    sig_var = {n: [] for n in names}
    values = []
    for k in range(FOLDS):
        train = {n: keep[n] & ~folds[n][k] for n in names}
        fitted = candidate.fit(relations, train)
        values.append(fitted.value)
        model = candidate.predict(relations, fitted)
        for n in names:
            r, test = relations[n], folds[n][k]
            res_c, res_0 = r.y[test] - model[n][test], r.y[test] - baseline(r, train[n])[test]
            err_c[n].append(_sq(res_c))
            err_0[n].append(_sq(res_0))
            labels = (r.extra or {}).get("signature")
            if labels is not None:
                lab = labels[test]
                sig_c[n].append(_sq(signature(res_c, lab)))
                sig_0[n].append(_sq(signature(res_0, lab)))
                counts = {b: int(np.count_nonzero(lab == b)) for b in np.unique(lab)}
                sig_var[n].append(np.array([r.noise ** 2 / counts[b] for b in lab]))
    fitted = candidate.fit(relations, {n: keep[n] for n in names})
    gain, before, after, total_before, total_after, sig_noise = 0.0, {}, {}, {}, {}, {}
    for n in names:
        s2 = relations[n].noise ** 2
        mse_c, mse_0 = float(np.mean(np.concatenate(err_c[n]))), float(np.mean(np.concatenate(err_0[n])))
        gain += float(np.log((mse_0 + s2) / (mse_c + s2)))
        before[n], after[n] = float(np.sqrt(mse_0)), float(np.sqrt(mse_c))
        if sig_c[n]:  # the bar's figure on the effect's signature; the whole residual beside it
            total_before[n], total_after[n] = before[n], after[n]
            before[n] = float(np.sqrt(np.mean(np.concatenate(sig_0[n]))))
            after[n] = float(np.sqrt(np.mean(np.concatenate(sig_c[n]))))
            sig_noise[n] = float(np.sqrt(np.mean(np.concatenate(sig_var[n]))))
    values = np.array(values)
    se = float(np.sqrt((FOLDS - 1) / FOLDS * np.sum((values - values.mean()) ** 2)))
    beyond, note = candidate.floor(fitted, relations)
    return Scored(candidate, fitted, gain, gain - PENALTY * candidate.n_params, beyond, note,
                  (fitted.value - 1.96 * se, fitted.value + 1.96 * se), before, after, "", total_before, total_after,
                  sig_noise)


def choose(scored: list[Scored]) -> Scored | None:
    eligible = [s for s in scored if s.beyond_floor and s.penalised > 0]
    best = max(eligible, key=lambda s: s.penalised, default=None)
    for s in scored:
        if s is best:
            s.reason = "chosen: largest penalised held-out gain past its practical floor"
        elif not s.beyond_floor:
            s.reason = f"below its practical floor ({s.floor_note})"
        elif s.penalised <= 0:
            s.reason = f"held-out gain {s.gain:.2f} does not pay its {s.candidate.n_params} parameter(s)"
        else:
            s.reason = f"smaller penalised held-out gain ({s.penalised:.2f} vs {best.penalised:.2f})"
    return best


__all__ = ["FOLDS", "PENALTY", "Scored", "score", "choose"]
