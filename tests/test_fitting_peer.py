"""Peer: OpenSim 4.6 inverse kinematics on the same markers, body and weights.

OpenSim IK has no orientation term, so the suite is run with b_i = 0 (eq. (1) with position
terms only), its normal per-frame settings (warm start, one accepted LM step), on the layout its
own calibration and refinement found; OpenSim gets that layout, the same a_i and the same
Pinocchio-derived body (exo_core.peers.opensim_peer)."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from exo_core.kinematics.fit_session import SessionSettings, fit_offline
from exo_core.kinematics.fitting import FitSettings, KinematicFitter
from test_fitting_synth import make_trial

if importlib.util.find_spec("opensim") is None:  # not importorskip: opensim must come in via
    pytest.skip("opensim is not installed", allow_module_level=True)  # opensim_peer (env fix)
from exo_core.peers.opensim_peer import OpenSimPeer  # noqa: E402


def _position_only(settings: SessionSettings) -> SessionSettings:
    fit = FitSettings(settings.fit.weights.without_orientation(), settings.fit.solver, settings.fit.swap)
    return SessionSettings(fit, settings.calibration, settings.refine, settings.filters, settings.min_markers)


def test_suite_and_opensim_agree_within_half_a_degree():
    trial = make_trial(duration=4.0, noise_m=0.001, sta_m=0.002, sta_rad=0.008, occlusion=0.03, seed=5)
    h = trial.human
    settings = _position_only(SessionSettings.load())
    stamps = np.round(trial.time * 1e9).astype(np.int64)
    frames = [(int(s), trial.labels, trial.markers[k]) for k, s in enumerate(stamps)]
    off = fit_offline(h.model, h.q_neutral(), (0.0, 0.9), frames, None, settings)
    layout = off.fitter.layout
    compare = np.arange(100, len(frames), 3)  # the moving part, every 3rd frame
    fitter = KinematicFitter(h.model, layout, off.calibration.q_static, settings.fit)
    suite = []
    for n, k in enumerate(range(compare[0], len(frames))):
        result = fitter.fit(trial.labels, trial.markers[k], cold_start=off.results[k].q if n == 0 else None)
        if k in compare:
            suite.append(result.q)
    suite = np.array(suite)
    weights = {label: settings.fit.weights.a(segment) for label, segment in zip(layout.labels, layout.segments)}
    peer = OpenSimPeer.build(h.model, layout, weights)
    theirs = peer.solve(h.model, trial.labels, trial.markers[compare], suite[0])
    ours = np.array([[q[h.idx_q[n]] for n in peer.joint_names] for q in suite])
    rms = np.degrees(np.sqrt(((ours - theirs) ** 2).mean(axis=0)))
    assert set(peer.joint_names) == set(h.joint_names)
    print("suite vs OpenSim RMS (deg), max", rms.max().round(4))
    assert rms.max() <= 0.5, dict(zip(peer.joint_names, rms.round(3)))
    # The peer runs unclamped (see opensim_peer._set_limits): valid only if no limit is active.
    lo, hi = h.model.lowerPositionLimit, h.model.upperPositionLimit
    active = [(n, k) for n in peer.joint_names for k, q in enumerate(suite)
              if min(q[h.idx_q[n]] - lo[h.idx_q[n]], hi[h.idx_q[n]] - q[h.idx_q[n]]) < 1e-6]
    assert not active
    # Both are close to the truth too (the same problem, solved twice).
    truth = np.array([[q[h.idx_q[n]] for n in peer.joint_names] for q in trial.q[compare]])
    assert np.degrees(np.sqrt(((theirs - truth) ** 2).mean(axis=0))).max() < 2.0
