"""Model against recording: consistency relations between recorded channels, as time series.

Each relation is what known physics says one channel should read given the others, and the
recording's departure from it:

- `vertical_total` (N): feet plate + exo plate vertical force - (subject mass + the chair's
  legs, CONTRACT.md 1.0 kg each) g. Quasi-static: the body's momentum rate averages out over a
  phase, so it is read per phase; zero in every phase of an effect-free recording.
- `mat_seat_ratio` (-): the mats' normal forces (through the fitted pad poses and the pad's
  trough geometry, devices/seat_pad.py normals) over the seat force the exo plate implies (its
  force less the legs' weight), both along the pads' mean normal, which leaves the unmeasured
  shear out. One when the mat reads true.
- `seat_shear` (-): measured minus modelled shear-to-normal ratio of the seat (exo plate vs
  the estimator's pad forces, the estimate's predicted twin of the exo plate);
- `plate_closure_<plate>` (m): the chair leg as drawn closes three loops, each seen by two
  plates or a plate and the floor (CONTRACT.md Devices): the knee (upper and lower halves'
  origins coincide), the pad joint (pad point (0.06, 0, -0.03) = upper half's far end), the
  floor (the lower half's far end on the exo plate's surface). A plate mounted off its drawing
  opens the loops it takes part in.
- `momentum_x`, `momentum_z` (N): both plates' total force less the weight of body and legs,
  standing still and seated, in the band of postural motion: what the quasi-static relations
  above leave out, the rate of the body's momentum (covariate: the fitted body's M a_com).

Noise per relation comes from the data: the calibration trial (standing still) for the plates,
the quiet seated phase's sample-to-sample scatter for the mats and the plate loops.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exo_core.devices.seat_pad import CELL_AREA_M2, pad_grid
from exo_core.diagnosis.channels import RecordedChannels
from exo_core.diagnosis.phases import Phases
from exo_core.kinematics.fit_session import OfflineFit
from exo_core.studies.sweep import RecordingStreams

GRAVITY = 9.81
LEG_MASS_KG = 1.0  # CONTRACT.md Devices: chairless chair leg, 1.0 kg per leg
PAD_JOINT = np.array([0.06, 0.0, -0.03])  # CONTRACT.md: upper half joins the pad underside here
SIDES = ("right", "left")
PLATE_BLOCK = 10  # 1 kHz plate samples averaged in blocks of this many (100 Hz series)
MARKER_BLOCK = 10  # 100 Hz fitted frames averaged in blocks of this many (0.1 s: quiet sway is below 0.5 Hz)
# Postural motion band: seated and standing sway lie below ~1 Hz (Kyvelidou et al. 2009 for
# sitting; config/lab.yaml uses 0.1-0.5 Hz); above 2 Hz the fitted centre of mass's acceleration
# is the markers' noise differentiated twice (its RMS is ~7x the plates' at 100 Hz, effect-free).
MOTION_BAND_HZ = 2.0


class RelationError(ValueError):
    """A relation that the recording's channels cannot form (says which and why)."""

    def __init__(self, relation: str, problem: str) -> None:
        super().__init__(f"relation {relation}: {problem}")
        self.relation, self.problem = relation, problem


@dataclass(frozen=True)
class Relation:
    name: str
    channel: str  # the recorded channel(s) it reads
    unit: str
    t: np.ndarray  # (N,) s after the recording's first marker frame
    y: np.ndarray  # (N,) or (N, 3): the departure (or ratio) per sample
    noise: float  # sample noise from the data, same unit
    region: str = ""
    extra: dict | None = None  # per-sample covariates the candidates need (loading time, ...)


def _blocks(x: np.ndarray, n: int) -> np.ndarray:
    k = (len(x) // n) * n
    return x[:k].reshape(-1, n, *x.shape[1:]).mean(axis=1)


def vertical_total(streams: RecordingStreams, channels: RecordedChannels, t0_ns: int, phases: Phases,
                   mass_kg: float) -> Relation:
    if not {"feet", "exo"} <= set(channels.plates):
        raise RelationError("vertical_total", "needs both the feet and the exo plate")
    feet, exo = channels.plates["feet"], channels.plates["exo"]
    n = min(len(feet.stamps_ns), len(exo.stamps_ns))
    y = feet.force[:n, 2] + exo.force[:n, 2] - (mass_kg + 2 * LEG_MASS_KG) * GRAVITY
    t = (feet.stamps_ns[:n] - t0_ns) / 1e9
    tb, yb = _blocks(t, PLATE_BLOCK), _blocks(y, PLATE_BLOCK)
    calm = phases.mask(tb, "calibration")
    noise = float(np.std(yb[calm])) if np.count_nonzero(calm) > 10 else float(np.std(np.diff(yb)) / np.sqrt(2))
    return Relation("vertical_total", "/force_plate/feet + /force_plate/exo", "N", tb, yb, max(noise, 1e-3),
                    "whole body")


def mat_normal_force(pressure: np.ndarray, side: str, pose: np.ndarray) -> np.ndarray:
    """World force (3,) of a mat's normal pressures on the human at the pad's pose (trough normals)."""
    normals = pad_grid(side).flat()[1]
    return pose[:3, :3] @ ((pressure.reshape(-1) * CELL_AREA_M2) @ normals)


def _interp_columns(x: np.ndarray, xp: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """Each column of fp (T, k), sampled at xp, linearly interpolated at x."""
    return np.column_stack([np.interp(x, xp, fp[:, i]) for i in range(fp.shape[1])])


def plate_over_frames(plate_ns: np.ndarray, force: np.ndarray, frame_ns: np.ndarray) -> np.ndarray:
    """The plate's force (F, 3) averaged over each frame's period (from half-way to the previous
    frame to half-way to the next): a mat frame stands for its own period, and one 1 kHz plate
    sample carries the plate's whole noise (0.5-1 N, against a 0.5 % creep of a 400 N seat load).
    A frame with no plate sample in its period (or a lone frame, which has no period) takes the
    plate interpolated at its stamp."""
    at_stamps = _interp_columns(frame_ns, plate_ns, force)
    if len(frame_ns) < 2:
        return at_stamps
    edges = np.concatenate([[frame_ns[0] - (frame_ns[1] - frame_ns[0]) / 2], (frame_ns[1:] + frame_ns[:-1]) / 2,
                            [frame_ns[-1] + (frame_ns[-1] - frame_ns[-2]) / 2]])
    cum = np.vstack([np.zeros(3), np.cumsum(force, axis=0)])
    lo, hi = np.searchsorted(plate_ns, edges[:-1]), np.searchsorted(plate_ns, edges[1:])
    counts = hi - lo
    mean = (cum[hi] - cum[lo]) / np.maximum(counts, 1)[:, None]
    return np.where(counts[:, None] > 0, mean, at_stamps)


def mat_seat_ratio(streams: RecordingStreams, channels: RecordedChannels, t0_ns: int, phases: Phases,
                   pads_at: dict[int, dict[str, np.ndarray]], fit_stamps: np.ndarray) -> Relation:
    """Along the pads' mean normal: the mats' normal forces over the seat force the exo plate
    implies (plate force on the legs less their weight = the pads' force on the human, legs
    quasi-static). Shear lies in the pads' planes, so the projection leaves it out."""
    if "exo" not in channels.plates or "right" not in streams.mats:
        raise RelationError("mat_seat_ratio", "needs the exo plate and the right mat")
    exo = channels.plates["exo"]
    stamps = streams.mat_stamps["right"]
    left = streams.mats.get("left")
    seat = plate_over_frames(exo.stamps_ns, exo.force, stamps)
    seat[:, 2] -= 2 * LEG_MASS_KG * GRAVITY
    t = (stamps - t0_ns) / 1e9
    seated = phases.mask(t, "seated")
    ratio, times = [], []
    for k in np.flatnonzero(seated):
        j = int(np.clip(np.searchsorted(fit_stamps, stamps[k]), 1, len(fit_stamps) - 1))
        j = j if abs(fit_stamps[j] - stamps[k]) < abs(fit_stamps[j - 1] - stamps[k]) else j - 1
        pads = pads_at.get(int(fit_stamps[j]))
        if pads is None or seat[k, 2] <= 0:
            continue
        images = {"right": streams.mats["right"][k], "left": left[k] if left is not None and k < len(left)
                  else streams.mats["right"][k]}
        normal = pads["right"][:3, 2] + pads["left"][:3, 2]
        normal /= np.linalg.norm(normal)
        measured = sum(mat_normal_force(images[s], s, pads[s]) for s in SIDES) @ normal
        ratio.append(measured / (seat[k] @ normal))
        times.append(t[k])
    if len(ratio) < 30:
        raise RelationError("mat_seat_ratio", f"only {len(ratio)} seated mat frames with fitted pads")
    ratio, times = np.array(ratio), np.array(times)
    noise = float(np.std(np.diff(ratio)) / np.sqrt(2))
    loaded = times - phases.load_onset_s
    return Relation("mat_seat_ratio", "/pressure_mat/right + /pressure_mat/left vs /force_plate/exo", "-",
                    times, ratio, max(noise, 1e-5), "all mat rows", {"loading_s": np.maximum(loaded, 0.0)})


def seat_shear(channels: RecordedChannels, t0_ns: int, estimates, inputs, weight_n: float) -> Relation:
    """Measured minus modelled seat shear ratio |S|/N along the pads (N: along their mean normal,
    S: along their mean x, the thigh's direction): measured from the exo plate's full force
    (less the legs' weight), modelled by the estimator's pad forces (its friction cone is wide,
    CONTRACT's mu = 0.5), i.e. the shear the posture demands. A seat that cannot hold that
    shear (lower friction) caps the measured ratio at its mu: the departure is then negative
    where the demand exceeds mu and zero elsewhere."""
    if "exo" not in channels.plates:
        raise RelationError("seat_shear", "needs the exo plate")
    exo = channels.plates["exo"]
    by_stamp = {f.stamp_ns: f for f in inputs}
    t, y, demand = [], [], []
    for e in estimates:
        frame = by_stamp.get(e.stamp_ns)
        if frame is None:
            continue
        k = int(np.clip(np.searchsorted(exo.stamps_ns, e.stamp_ns), PLATE_BLOCK, len(exo.stamps_ns) - PLATE_BLOCK))
        seat = exo.force[k - PLATE_BLOCK // 2:k + PLATE_BLOCK // 2].mean(axis=0) - np.array([0, 0, 2 * LEG_MASS_KG * GRAVITY])
        n = frame.pad_poses["right"][:3, 2] + frame.pad_poses["left"][:3, 2]
        n /= np.linalg.norm(n)
        x = frame.pad_poses["right"][:3, 0] + frame.pad_poses["left"][:3, 0]
        x -= (x @ n) * n
        x /= np.linalg.norm(x)
        model = e.support.force
        if seat @ n < 0.3 * weight_n or model @ n < 0.05 * weight_n:  # seated (measured); a model seat load
            continue
        measured, wanted = abs(seat @ x) / (seat @ n), abs(model @ x) / (model @ n)
        t.append((e.stamp_ns - t0_ns) / 1e9)
        y.append(measured - wanted)
        demand.append(wanted)
    if len(t) < 30:
        raise RelationError("seat_shear", f"only {len(t)} loaded frames estimated")
    y = np.array(y)
    noise = float(np.std(np.diff(y)) / np.sqrt(2))
    return Relation("seat_shear", "/force_plate/exo vs the estimate's pad forces", "-", np.array(t), y,
                    max(noise, 1e-5), "both pads, along the thigh", {"demand": np.array(demand)})


def plate_closures(fit: OfflineFit, t0_ns: int, info: dict, floor_z: float) -> list[Relation]:
    """Per side, the three loop gaps (m, world vectors) of the chair leg as drawn."""
    lengths = info.get("exo") or {}
    upper_l, lower_l = float(lengths.get("upper", 0.42)), float(lengths.get("lower", 0.45))
    out = []
    for s in ("r", "l"):
        names = {p: f"exo_{s}_{p}" for p in ("seat", "upper", "lower")}
        t, knee, pad, floor, axes = [], [], [], [], []
        for stamp, plates in zip(fit.stamps_ns, fit.plates):
            if plates is None or not all(n in plates.poses for n in names.values()):
                continue
            seat, up, low = (plates.poses[names[p]] for p in ("seat", "upper", "lower"))
            t.append((stamp - t0_ns) / 1e9)
            knee.append(up[:3, 3] - low[:3, 3])
            pad.append(seat[:3, :3] @ PAD_JOINT + seat[:3, 3] - (up[:3, 3] + upper_l * up[:3, 0]))
            floor.append(low[2, 3] + lower_l * low[2, 0] - floor_z)
            axes.append((seat[:3, 0], up[:3, 0], low[:3, 0]))
        if len(t) < 30:
            continue
        t = np.array(t)
        axes = np.array(axes)
        extra = {"x_seat": axes[:, 0], "x_upper": axes[:, 1], "x_lower": axes[:, 2]}
        for loop, values in (("knee", np.array(knee)), ("pad_joint", np.array(pad)), ("floor", np.array(floor))):
            scatter = np.diff(values, axis=0)
            noise = float(np.sqrt(np.mean(scatter ** 2) / 2))
            out.append(Relation(f"plate_loop_{s}_{loop}", f"/mocap/markers exo_{s}_* plates", "m", t, values,
                                max(noise, 1e-5), f"{'right' if s == 'r' else 'left'} leg, {loop} loop", extra))
    return out


def pad_along_thigh(fit: OfflineFit, human, t0_ns: int, phases: Phases) -> list[Relation]:
    """Per side: where the pad sits along the thigh (m, the pad frame's origin from the fitted
    thigh frame's origin, the hip, along the pad's own x axis), about its seated mean, in the two
    quiet postures the trial holds: standing still (the calibration trial, hip ~0) and seated
    (hip ~1.2-1.4 rad). The hip flexion about its seated mean is the covariate. The model fixes
    the pad to the thigh (a strapped interface): effect-free the pad's place does not follow the
    hip angle. A misalignment (seed 001's regression: drift per rad of hip flexion) shows across
    the sit-down, where the hip flexes by ~1.3 rad, not in quiet sitting's ~0.01 rad of sway.
    The sit-down itself is left out: the pad is not yet loaded and the thigh moves fast (the
    fitted thigh and pad disagree by centimetres there on effect-free trials). Samples are
    0.1 s block means within each posture; the noise is their block-to-block scatter within a
    posture. `free_offset`: the pad's place is known only up to a constant (where it was
    strapped), so the effect-free model fits that constant too."""
    import pinocchio as pin

    data = human.model.createData()
    out = []
    for side in SIDES:
        s = side[0]
        frame = human.model.getFrameId(f"{s}_thigh")
        hip_index = human.idx_q[f"hip_flexion_{s}"]
        t, along, hip = [], [], []
        for k, (stamp, plates) in enumerate(zip(fit.stamps_ns, fit.plates)):
            ts = (stamp - t0_ns) / 1e9
            if plates is None or f"exo_{s}_seat" not in plates.poses:
                continue
            pin.framesForwardKinematics(human.model, data, fit.q[k])
            thigh = data.oMf[frame]
            pad = plates.poses[f"exo_{s}_seat"]
            # Along the pad's own x (toward its front edge, i.e. down the thigh): the pad sinking
            # into the tissue moves it along its normal, not along x.
            t.append(ts)
            along.append(float((pad[:3, 3] - thigh.translation) @ pad[:3, 0]))
            hip.append(fit.q[k][hip_index])
        t, along, hip = np.array(t), np.array(along), np.array(hip)
        parts = {name: phases.mask(t, name) for name in ("calibration", "seated")}
        if any(np.count_nonzero(m) < 3 * MARKER_BLOCK for m in parts.values()):
            continue
        blocks = {name: [_blocks(x[m], MARKER_BLOCK) for x in (t, along, hip)] for name, m in parts.items()}
        seated_along, seated_hip = float(blocks["seated"][1].mean()), float(blocks["seated"][2].mean())
        tb, yb, hb = (np.concatenate([blocks[n][i] for n in parts]) for i in range(3))
        scatter = np.concatenate([np.diff(blocks[n][1]) for n in parts])
        noise = float(np.sqrt(np.mean(scatter ** 2) / 2))
        out.append(Relation(f"pad_along_thigh_{side}", f"/mocap/markers exo_{s}_seat vs {s}_thigh cluster", "m",
                            tb, yb - seated_along, max(noise, 1e-5),
                            f"{side} pad vs the {s}_thigh cluster, standing still vs seated",
                            {"hip": hb - seated_hip, "free_offset": True,
                             "seated": np.concatenate([np.full(len(blocks[n][0]), n == "seated") for n in parts])}))
    return out


ENCODER_SMOOTH = 31  # encoder samples (0.3 s at 100 Hz) in the velocity's Savitzky-Golay window


SIGNATURE_NAME = ("the residual's mean per direction of the knee's motion (back fast, back, still, forward, "
                  "forward fast: the encoder velocity against its noise and 10x it)")


def _low_pass(x: np.ndarray, rate_hz: float) -> np.ndarray:
    from scipy.signal import butter, filtfilt

    b, a = butter(2, MOTION_BAND_HZ / (rate_hz / 2.0))
    return filtfilt(b, a, x, axis=0)


def body_momentum(fit: OfflineFit, human, channels: RecordedChannels, t0_ns: int, phases: Phases,
                  mass_kg: float) -> list[Relation]:
    """Per axis (x forward, z up): both plates' total force less the weight of body and legs,
    standing still and seated, against the fitted body's mass x centre-of-mass acceleration,
    both low-passed to the postural band (MOTION_BAND_HZ, zero phase). Quasi-static relations
    read it as zero; a body that moves faster than quiet sway shows its inertia here first.
    Known up to a constant per axis (`free_offset`: a plate's zero, the mass's rounding)."""
    import pinocchio as pin

    if not {"feet", "exo"} <= set(channels.plates):
        raise RelationError("momentum", "needs both the feet and the exo plate")
    feet, exo = channels.plates["feet"], channels.plates["exo"]
    n = min(len(feet.stamps_ns), len(exo.stamps_ns))
    t = _blocks((feet.stamps_ns[:n] - t0_ns) / 1e9, PLATE_BLOCK)
    force = _blocks(feet.force[:n] + exo.force[:n], PLATE_BLOCK)
    force[:, 2] -= (mass_kg + 2 * LEG_MASS_KG) * GRAVITY
    model, data = human.model, human.model.createData()
    body = float(sum(model.inertias[i].mass for i in range(model.njoints)))
    acom = np.empty((len(fit.q), 3))
    for k in range(len(fit.q)):
        pin.centerOfMass(model, data, fit.q[k], fit.v[k], fit.a[k])
        acom[k] = data.acom[0]
    tf = (fit.stamps_ns - t0_ns) / 1e9
    inertial = body * _interp_columns(t, tf, acom)
    rate = 1.0 / float(np.median(np.diff(t)))
    force, inertial = _low_pass(force, rate), _low_pass(inertial, rate)
    # The recording's last half second is left out: there the fit's acceleration comes from a
    # one-sided window and the zero-phase filter from a padded edge (a spike of several N).
    keep = (phases.mask(t, "calibration") | phases.mask(t, "seated")) & (t <= t[-1] - 0.5)
    calm = phases.mask(t, "calibration")
    out = []
    for axis, i in (("x", 0), ("z", 2)):
        y = force[keep, i] - float(np.mean(force[keep, i]))
        noise = float(np.std(force[calm, i])) if np.count_nonzero(calm) > 10 else float(np.std(y))
        out.append(Relation(f"momentum_{axis}", "/force_plate/feet + /force_plate/exo vs the fitted centre of mass",
                            "N", t[keep], y, max(noise, 1e-3), f"whole body, {axis}",
                            {"inertial": inertial[keep, i] - float(np.mean(inertial[keep, i])), "free_offset": True,
                             "weight_n": mass_kg * GRAVITY}))
    return out


def motion_bins(omega: np.ndarray, omega_noise: float) -> np.ndarray:
    """Which way the knee moves, per sample: 0 back fast, 1 back, 2 still (within the velocity's
    noise), 3 forward, 4 forward fast (beyond 10x the noise). A drive wind-up against the motion
    is a function of these (Coulomb: of the sign; viscous: of the speed)."""
    return np.digitize(omega, [-10 * omega_noise, -omega_noise, omega_noise, 10 * omega_noise])


def plate_knee_angles(fit: OfflineFit, t0_ns: int, side: str) -> tuple[np.ndarray, np.ndarray]:
    """Times (s after t0) and the exo knee angle (rad, 0 straight) the leg's upper and lower
    marker plates give, over the fitted frames that have both plates."""
    s = side[0]
    t, knee = [], []
    for stamp, plates in zip(fit.stamps_ns, fit.plates):
        if plates is None or not {f"exo_{s}_upper", f"exo_{s}_lower"} <= set(plates.poses):
            continue
        up, low = plates.poses[f"exo_{s}_upper"], plates.poses[f"exo_{s}_lower"]
        t.append((stamp - t0_ns) / 1e9)
        knee.append(np.pi - np.arccos(np.clip(up[:3, 0] @ low[:3, 0], -1.0, 1.0)))
    return np.array(t), np.array(knee)


def knee_windup(fit: OfflineFit, channels: RecordedChannels, t0_ns: int, block: int = MARKER_BLOCK) -> list[Relation]:
    """Per side: the knee encoder minus the knee angle the leg's two marker plates give (rad).
    The encoder sits behind the knee's drive: a torque at the knee (joint friction) winds the
    drive up by torque / stiffness, against the knee's motion. Effect-free the two agree up to
    the plates' noise. The encoder's own (smoothed) velocity is the covariate. Samples are
    `block`-frame means (the relation's 0.1 s unless told)."""
    from scipy.signal import savgol_filter

    if not len(channels.encoder_stamps_ns):
        return []
    out = []
    es = (channels.encoder_stamps_ns - t0_ns) / 1e9
    for side in SIDES:
        s = side[0]
        name = f"exo_knee_{s}"
        if name not in channels.encoder_names or len(es) < 2 * ENCODER_SMOOTH:
            continue
        enc = channels.encoder_positions[:, channels.encoder_names.index(name)]
        rate = np.gradient(savgol_filter(enc, ENCODER_SMOOTH, 2), es)
        t, knee = plate_knee_angles(fit, t0_ns, side)
        if len(t) < 3 * block:
            continue
        y = _blocks(np.interp(t, es, enc) - knee, block)
        omega = _blocks(np.interp(t, es, rate), block)
        t = _blocks(t, block)
        # Velocity noise of the smoothed encoder: the Coulomb law's sign is smoothed over it
        # (a velocity within its noise has no known sign).
        omega_noise = float(np.std(np.diff(rate)) / np.sqrt(2) * np.sqrt(ENCODER_SMOOTH))
        noise = float(np.std(np.diff(y)) / np.sqrt(2))
        out.append(Relation(f"knee_windup_{side}", f"/exo/joint_states {name} vs exo_{s}_upper/lower plates", "rad",
                            t, y - float(np.median(y)), max(noise, 1e-6), f"{side} exo knee",
                            {"omega": omega, "omega_noise": max(omega_noise, 1e-4),
                             "signature": motion_bins(omega, max(omega_noise, 1e-4)),
                             "signature_name": SIGNATURE_NAME}))
    return out


__all__ = ["Relation", "RelationError", "vertical_total", "seat_shear", "mat_seat_ratio", "plate_closures",
           "mat_normal_force", "pad_along_thigh", "knee_windup", "plate_knee_angles"]
