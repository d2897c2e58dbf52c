"""FitSession's two chains (issue 12, live latency): the static trial on a chain of its own, the
live chain primed from the static pose `prime_frames` frames before the first live frame.

On the bundled chair recording, against one chain through the whole stream (a priming longer
than the static trial is that chain: the same fits from the same start): the static trial's
outputs are identical, the live ones differ at the first live frame by what the live filters'
slowest pole leaves of a cold start (module doc of fit_session: fit q 8e-7, v 8e-6 rad/s,
a 6e-4 rad/s^2), and a live chain started cold at the first live frame differs far more (the
bound can fail). Live-first order (`defer_static`) changes when outputs are given, never what."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from exo_core.kinematics.filters import FilterSettings
from exo_core.kinematics.fit_session import SessionSettings, prime_frames

pytestmark = [pytest.mark.slow]

RECORDING = Path(__file__).resolve().parents[1] / "bags" / "chair_comfort.mcap"


def test_the_priming_is_the_frames_the_slowest_live_filter_needs():
    # the alpha-beta tracker at alpha 0.25: complex poles of radius sqrt(1 - alpha) = 0.866, so
    # 1e-3 of a start's difference is left after ln(1e-3) / ln(0.866) = 48.0 frames
    filters = FilterSettings()
    assert filters.live_position_gain == 0.25
    assert prime_frames(filters, 1e-3) == int(np.ceil(np.log(1e-3) / np.log(np.sqrt(0.75))))
    # each frame's own fit (alpha 1, beta 1: the tracker forgets at once): the Butterworth's
    # poles (6 Hz at 100 Hz, radius ~0.77) set it, far fewer frames
    fast = dataclasses.replace(filters, live_position_gain=1.0)
    assert prime_frames(fast, 1e-3) < 30
    assert prime_frames(filters, 1e-6) > 2 * prime_frames(filters, 1e-3) - 2


def _run(settings: SessionSettings, defer: bool):
    from exo_nodes.kinematic_fitter import session_for
    from exo_nodes.recordings import read_markers

    markers = read_markers(RECORDING)
    _, session = session_for(markers.info, settings, defer_static=defer)
    order, first_live = [], None
    for stamp, labels, positions in markers.frames:
        calibrating = not session.calibrated
        order += session.push(stamp, labels, positions)
        if calibrating and session.calibrated:
            first_live = stamp
        if defer and session.static_pending:
            order += session.static_outputs(2)
    order += session.flush()
    return session, order, first_live


@pytest.fixture(scope="module")
def runs():
    settings = SessionSettings.load()
    one_chain = dataclasses.replace(settings, prime_residual=1e-300)  # primes over the whole static trial
    cold = dataclasses.replace(settings, prime_residual=1.0)  # one frame of priming: cold at the window's end
    return {"stamp": _run(settings, False), "live": _run(settings, True), "one": _run(one_chain, False),
            "cold": _run(cold, False)}


def _worst(a, b, first_live):
    by_a, by_b = {o.stamp_ns: o for o in a}, {o.stamp_ns: o for o in b}
    live = [s for s in by_a if s >= first_live]
    return {name: max(float(np.abs(get(by_a[s]) - get(by_b[s])).max()) for s in live)
            for name, get in (("fit_q", lambda o: o.result.q), ("q", lambda o: o.q),
                              ("v", lambda o: o.v), ("a", lambda o: o.a))}


def test_live_first_order_gives_the_same_outputs_later(runs):
    session, stamp_order, first = runs["stamp"]
    _, live_order, first_live = runs["live"]
    assert first == first_live
    assert [o.stamp_ns for o in stamp_order] == sorted(o.stamp_ns for o in stamp_order)
    assert sorted(o.stamp_ns for o in live_order) == [o.stamp_ns for o in stamp_order]  # every frame once
    assert live_order[0].stamp_ns == first_live  # the live chain's first output comes first
    for a, b in zip(stamp_order, sorted(live_order, key=lambda o: o.stamp_ns)):
        assert a.stamp_ns == b.stamp_ns
        for x, y in ((a.q, b.q), (a.v, b.v), (a.a, b.a), (a.result.q, b.result.q), (a.result.virtual, b.result.virtual)):
            assert np.array_equal(x, y)
    assert session.refinements >= 1  # the static trial's samples were in the refinement either way
    assert runs["live"][0].refinement.offset_m.tolist() == session.refinement.offset_m.tolist()


def test_the_static_trials_outputs_are_one_chains_and_the_live_ones_within_the_priming_bound(runs):
    _, two, first_live = runs["stamp"]
    _, one, _ = runs["one"]
    by_one = {o.stamp_ns: o for o in one}
    static = [o for o in two if o.stamp_ns < first_live]
    assert len(static) > 150  # the 2 s static trial at 100 Hz
    for o in static:
        ref = by_one[o.stamp_ns]
        assert np.array_equal(o.q, ref.q) and np.array_equal(o.v, ref.v) and np.array_equal(o.a, ref.a)
    worst = _worst(two, one, first_live)
    assert worst["fit_q"] < 1e-6, worst
    assert worst["q"] < 5e-5, worst  # rad (and m): the tracker's transient, 0.866 a frame
    assert worst["v"] < 1e-5, worst  # rad/s
    assert worst["a"] < 1e-3, worst  # rad/s^2
    # a live chain started cold at the first live frame: the bound would catch it
    cold = _worst(runs["cold"][1], one, first_live)
    assert cold["v"] > 100 * worst["v"] and cold["a"] > 100 * worst["a"], cold
