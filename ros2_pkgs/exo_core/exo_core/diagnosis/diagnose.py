"""One recording's diagnosis: relations -> located departures -> candidates scored -> chosen
effect -> overlay -> re-run of the relations with the effect modelled.

`diagnose(streams, channels)` returns a Diagnosis; `Diagnosis.to_json()` is issue 11 item 5's
object. Nothing of the lab is read: only the recording's channels and /recording/info.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from exo_core.diagnosis.candidates import NOT_MODELLED, library, nominal
from exo_core.diagnosis.channels import RecordedChannels
from exo_core.diagnosis.overlay import apply_overlay, body_mass, contact_for, modelled, overlay_dict
from exo_core.diagnosis.phases import Phases, find_phases
from exo_core.diagnosis.regions import mat_rows
from exo_core.diagnosis.relations import (GRAVITY, LEG_MASS_KG, PLATE_BLOCK, Relation, RelationError,
                                          body_momentum, knee_windup, mat_seat_ratio, pad_along_thigh, plate_closures, seat_shear,
                                          vertical_total)
from exo_core.diagnosis.select import Scored, choose, score
from exo_core.kinematics.fit_session import OfflineFit
from exo_core.models.human import build_human
from exo_core.estimation.estimator import EstimatorSettings, InterfaceEstimator
from exo_core.studies.offline import estimate_frames
from exo_core.studies.replay import frames_from_fit, offline_fit
from exo_core.studies.sweep import RecordingStreams

Step = Callable[[str], None]
SHEAR_EVERY = 3  # the seat-shear relation estimates every third paired mat frame (20 Hz): the
# shear ratio moves with the posture, slowly, and the diagnosis keeps to its time budget
NOT_SEPARABLE = {
    "payload": "a payload and a subject mass in /recording/info too low by the same amount give the same "
               "plate forces: not separable with these channels",
    "misalignment": "a pad sliding along the thigh and a thigh marker cluster whose soft-tissue artefact follows the "
                    "hip angle move the pad against the fitted femur alike: not separable with the markers alone",
    "exo_joint_friction": "the value is the drive's wind-up (rad); the torque is that times the drive's stiffness, "
                          "which /recording/info does not give: the torque is not separable from the stiffness",
}


@dataclass
class Located:
    relation: str
    channel: str
    window: str
    window_s: tuple[float, float]
    region: str
    score: float  # RMS departure from nominal / sample noise (1 = noise only)


@dataclass
class Diagnosis:
    phases: Phases
    relations: dict[str, Relation]
    located: list[Located]
    scored: list[Scored]
    chosen: Scored | None
    overlay: dict | None
    rerun: dict[str, Relation] = field(default_factory=dict)
    keep: dict[str, np.ndarray] = field(default_factory=dict)  # usable samples per relation
    problems: list[str] = field(default_factory=list)

    def located_for(self, s: Scored) -> Located | None:
        names = s.candidate.relations(self.relations)
        hits = [loc for loc in self.located if loc.relation in names]
        return hits[0] if hits else None

    def rerun_rms(self, name: str, window_s: tuple[float, float] | None = None) -> tuple[float, float]:
        """RMS departure from nominal of one relation, before and after modelling (re-run)."""
        out = []
        for rel in (self.relations.get(name), self.rerun.get(name)):
            if rel is None:
                out.append(float("nan"))
                continue
            keep = self.keep.get(name, np.ones(len(rel.t), bool))
            if len(keep) != len(rel.t):  # the re-run formed the relation on other samples
                keep = np.ones(len(rel.t), bool) if name != "vertical_total" else ~self.phases.mask(rel.t, "sit-down")
            if window_s is not None:
                keep = keep & (rel.t >= window_s[0]) & (rel.t < window_s[1])
            d = rel.y[keep] - nominal(rel)[keep]
            out.append(float(np.sqrt(np.mean(d ** 2 if d.ndim == 1 else np.sum(d ** 2, axis=1)))))
        return out[0], out[1]

    def effect_entry(self, s: Scored) -> dict:
        loc = self.located_for(s)
        name = loc.relation if loc else s.candidate.relations(self.relations)[0]
        before, after = self.rerun_rms(name)
        entry = {
            "name": s.candidate.name, "value": round(s.fitted.value, 6), "unit": s.fitted.unit,
            "ci": [round(s.ci[0], 6), round(s.ci[1], 6)],
            "channel": self.relations[name].channel, "window_s": list(loc.window_s) if loc else None,
            "region": s.candidate.qualifier or (loc.region if loc else ""),
            "heldout_rms_before": round(s.heldout_rms_before.get(name, float("nan")), 6),
            "heldout_rms_after": round(s.heldout_rms_after.get(name, float("nan")), 6),
            "rerun_rms_before": round(before, 6), "rerun_rms_after": round(after, 6),
            "relation": name,
        }
        if name in s.heldout_total_before:  # scored on the effect's signature (select.signature)
            entry["heldout_scored_on"] = self.relations[name].extra.get("signature_name", "signature")
            entry["heldout_signature_noise"] = round(s.signature_noise[name], 6)
            entry["heldout_total_rms_before"] = round(s.heldout_total_before[name], 6)
            entry["heldout_total_rms_after"] = round(s.heldout_total_after[name], 6)
        if s.fitted.law:
            entry["law"] = s.fitted.law
        if s.candidate.name in NOT_SEPARABLE:
            entry["not_separable"] = NOT_SEPARABLE[s.candidate.name]
        return entry

    def to_json(self) -> dict:
        candidates = []
        for s in sorted(self.scored, key=lambda s: -s.penalised):
            candidates.append({
                "name": s.candidate.name, "law": s.candidate.law or None, "qualifier": s.candidate.qualifier or None,
                "value": round(s.fitted.value, 6), "unit": s.fitted.unit,
                "ci": [round(s.ci[0], 6), round(s.ci[1], 6)], "heldout_gain": round(s.gain, 4),
                "penalised_gain": round(s.penalised, 4), "beyond_floor": s.beyond_floor, "why": s.reason,
            })
        scored_ids = {(s.candidate.name, s.candidate.law, s.candidate.qualifier) for s in self.scored}
        for c in library():  # a candidate whose relations this recording cannot form is never named
            if (c.name, c.law, c.qualifier) not in scored_ids:
                candidates.append({"name": c.name, "law": c.law or None, "qualifier": c.qualifier or None, "value": None,
                                   "why": "not fitted: the recording lacks the channels its relations need "
                                          "(see problems)"})
        for name, why in NOT_MODELLED.items():
            candidates.append({"name": name, "value": None, "why": why})
        return {
            "verdict": "effect" if self.chosen else "none",
            "effects": [self.effect_entry(self.chosen)] if self.chosen else [],
            "candidates": candidates,
            "located": [{"relation": loc.relation, "channel": loc.channel, "window": loc.window,
                         "window_s": [round(loc.window_s[0], 3), round(loc.window_s[1], 3)], "region": loc.region,
                         "score": round(loc.score, 3)} for loc in self.located[:10]],
            "phases_s": {n: [round(v, 3) for v in self.phases.window(n)] for n in Phases.NAMES},
            "problems": self.problems,
        }


def _relations(streams: RecordingStreams, channels: RecordedChannels, mass_kg: float, step: Step,
               fit: OfflineFit | None = None, overlay: dict | None = None) -> tuple[Phases, dict[str, Relation], dict[str, np.ndarray], list[str],
                                                       OfflineFit]:
    if fit is None:
        step("fitting markers (offline pass)")
        fit = offline_fit(streams, build_human(streams.subject))
    t0 = int(streams.marker_frames[0][0])
    problems: list[str] = []
    exo = channels.plates.get("exo")
    weight = mass_kg * GRAVITY
    if exo is not None:
        t = (exo.stamps_ns - t0) / 1e9
        load = exo.force[:, 2] - 2 * LEG_MASS_KG * GRAVITY
        phases = find_phases(t[::PLATE_BLOCK], load[::PLATE_BLOCK], weight, streams.calibration_s)
    else:
        end = (streams.marker_frames[-1][0] - t0) / 1e9
        phases = Phases(streams.calibration_s, end, end, end)
        problems.append("no exo plate: no phases from the seat load, no mat or total-force relation")
    step("forming relations")
    relations: dict[str, Relation] = {}
    keep: dict[str, np.ndarray] = {}
    try:
        r = vertical_total(streams, channels, t0, phases, mass_kg)
        relations[r.name] = r
        keep[r.name] = ~phases.mask(r.t, "sit-down") & (r.t >= phases.calibration_s[0])
    except RelationError as err:
        problems.append(str(err))
    pads_at = {int(s): {side: p.poses[f"exo_{side[0]}_seat"] for side in ("right", "left")}
               for s, p in zip(fit.stamps_ns, fit.plates)
               if p is not None and all(f"exo_{x}_seat" in p.poses for x in ("r", "l"))}
    try:
        r = mat_seat_ratio(streams, channels, t0, phases, pads_at, fit.stamps_ns)
        relations[r.name] = r
        keep[r.name] = np.ones(len(r.t), bool)
    except RelationError as err:
        problems.append(str(err))
    step("estimating (the model's seat forces)")
    human = build_human(streams.subject)
    replay = frames_from_fit(streams, human, fit)
    # Predictive mode: the model's seat forces from the other channels. In measured mode the
    # exo plate itself enters the solve, and comparing it with its own fit would hide the shear
    # the model cannot explain (a binding seat friction read as "none").
    estimator = InterfaceEstimator(human, EstimatorSettings.from_config(mode="predictive"), contact_for(overlay))
    estimates = estimate_frames(estimator, replay.frames[::SHEAR_EVERY], Counter())
    try:
        r = seat_shear(channels, t0, estimates, replay.frames, weight)
        relations[r.name] = r
        keep[r.name] = np.ones(len(r.t), bool)
    except RelationError as err:
        problems.append(str(err))
    floor_z = float(streams.plate_origins["exo"][2]) if "exo" in streams.plate_origins else 0.0
    for r in plate_closures(fit, t0, channels.info, floor_z) + pad_along_thigh(fit, human, t0, phases) \
            + knee_windup(fit, channels, t0):
        relations[r.name] = r
        keep[r.name] = np.ones(len(r.t), bool)
    try:
        for r in body_momentum(fit, human, channels, t0, phases, mass_kg):
            relations[r.name] = r
            keep[r.name] = np.ones(len(r.t), bool)
    except RelationError as err:
        problems.append(str(err))
    relations = modelled(relations, overlay)
    return phases, relations, keep, problems, fit


def locate(relations: dict[str, Relation], phases: Phases) -> list[Located]:
    """Every (relation, window) ranked by RMS departure from nominal over the sample noise."""
    out = []
    for r in relations.values():
        d = r.y - nominal(r)
        sq = d ** 2 if d.ndim == 1 else np.sum(d ** 2, axis=1)
        for name in Phases.NAMES:
            m = phases.mask(r.t, name)
            if np.count_nonzero(m) < 10 or (r.name == "vertical_total" and name == "sit-down"):
                continue
            out.append(Located(r.name, r.channel, name, phases.window(name), r.region,
                               float(np.sqrt(np.mean(sq[m]))) / r.noise))
    return sorted(out, key=lambda loc: -loc.score)


def diagnose(streams: RecordingStreams, channels: RecordedChannels, step: Step = lambda _s: None) -> Diagnosis:
    mass = streams.subject.mass
    phases, relations, keep, problems, fit = _relations(streams, channels, mass, step)
    step("locating departures")
    located = locate(relations, phases)
    for loc in located[:10]:
        if loc.relation == "mat_seat_ratio":  # down to the mat rows (regions.py)
            loc.region = "; ".join(m.describe() for m in mat_rows(streams, phases, loc.window_s)) or loc.region
    step("fitting candidate effects")
    scored = [s for s in (score(c, relations, keep) for c in library()) if s is not None]
    chosen = choose(scored)
    overlay = None
    rerun: dict[str, Relation] = {}
    if chosen is not None:
        f = chosen.fitted
        overlay = overlay_dict(chosen.candidate.name, f.value, f.unit, f.law, list(f.params),
                               chosen.candidate.qualifier)
        step("re-running with the effect modelled")
        corrected, _human = apply_overlay(overlay, streams)
        markers_changed = chosen.candidate.name == "marker_plate_offset"
        rerun = _relations(corrected, channels, body_mass(overlay, streams), step,
                           None if markers_changed else fit, overlay)[1]
    return Diagnosis(phases, relations, located, scored, chosen, overlay, rerun, keep, problems)


__all__ = ["Diagnosis", "Located", "diagnose", "locate"]
