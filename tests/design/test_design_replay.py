"""Issue 14: the optimal motion, written as a recording, replayed through the live lift graph
(player -> kinematic_fitter -> lift_estimator -> recorder, as `exo run REC`) reproduces the
OCP's own interface forces within 5 % (S2, scenario O, 31 nodes).

The comparison is at the OCP's nodes (where its forces are defined; the recording moves
exactly as the solution there: design/recording.py), in the estimator's frames
(design/replay.py). Every normal and shear force of the four interfaces and the pelvis moment
must lie within 5 % of that component's peak. The one stated exception: the live fitter
refines its marker layout (kinematics/fit_session.py step 3), and where its fitted angles
snapped with it (~1.5 deg over ~0.1 s before the filters were re-based at a refinement,
docs/notes/s7-refit.md) the slope accelerations carried that into the inertial loads; the
nodes in those windows (found by running the node's own FitSession over the same markers: its
/diagnostics are stamped when published, too late under load) are left out, at most four (with
the first refinement now before the motion, the second's window holds 2 nodes; the worst is the
same with none left out), and the offline path
(`exo compare`'s zero-lag fit of the same recording, no refinement snap) is held to the bar at
every node, as are S4's motion and S2's PO and DC motions (the optimised device, its recorded
design block) through the node's path."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from exo_core.design.ocp import DesignProblem
from exo_core.design.recording import CALIBRATION_S, QUIET_S, optimal_recording
from exo_core.design.reference import lab_reference
from exo_core.design.replay import at_nodes, ocp_contacts, relative_errors
from exo_core.lift.stream import ACCELERATION_HALF_WINDOW, live_velocity_advance
from exo_core.subject import BUILTIN_SUBJECTS

pytestmark = [pytest.mark.slow, pytest.mark.ros]
BAR = 0.05  # issue 14: within 5 %
# around a layout refinement: the frames whose rates (advanced, lift/stream.py) or slope window
# reach the snap, and ~0.15 s of the fitter's position tracker settling after it (100 Hz frames)
REFINEMENT_WINDOW_S = (-0.01 * (live_velocity_advance() + ACCELERATION_HALF_WINDOW + 1), 0.15)
START = CALIBRATION_S + QUIET_S


def _motion_time(stamps_ns: np.ndarray, first_ns: int) -> np.ndarray:
    return (np.asarray(stamps_ns) - first_ns) * 1e-9 - START


@pytest.fixture(scope="module")
def replay(tmp_path_factory):
    from exo_msgs_py import convert, topics
    from exo_msgs_py.mcap_io import BagReader
    from exo_nodes.cli.sim_cmds import write_recording
    from exo_nodes.launcher import Launcher
    from exo_nodes.pipelines import lift_pipeline

    ref = lab_reference("S2", 31)
    result = DesignProblem(BUILTIN_SUBJECTS["S2"], "O", ref).solve()
    assert result.stats.success
    folder = tmp_path_factory.mktemp("replay")
    recording, out = folder / "optimal_O.mcap", folder / "estimated.mcap"
    write_recording(optimal_recording(result, ref), recording)
    run = Launcher(lift_pipeline(recording, out), out).run(in_process=True)
    assert run.ok and run.summary()["dropped"] == {}
    first = min(m.log_time_ns for m in BagReader(recording).messages([topics.MARKERS]))
    frames = {}
    for name in ("pelvis", "torso", "r_thigh", "l_thigh"):
        msgs = [m.decode() for m in BagReader(out, require_info=False).messages([topics.contact_topic(name)])]
        t = _motion_time([convert.header_stamp_ns(m) for m in msgs], first)
        frames[name] = (t, np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.torque.z] for m in msgs]))
    return result, recording, frames, _motion_time(_refinement_stamps(recording), first)


def _refinement_stamps(recording) -> list[int]:
    """Marker stamps at which the live fitter (the node's FitSession) refined its layout."""
    from exo_core.kinematics.fit_session import SessionSettings
    from exo_nodes.kinematic_fitter import session_for
    from exo_nodes.recordings import read_markers

    markers = read_markers(recording)
    _, session = session_for(markers.info, SessionSettings.load())
    stamps, done = [], 0
    for stamp, labels, positions in markers.frames:
        outputs = session.push(stamp, labels, positions)
        if session.refinements > done:
            stamps.append(outputs[-1].stamp_ns if outputs else stamp)
            done = session.refinements
    return stamps


def _errors(result, ours: dict[str, np.ndarray], keep: np.ndarray) -> dict[str, float]:
    ocp = {n: c[keep] for n, c in ocp_contacts(result).items()}
    return relative_errors({n: c[keep] for n, c in ours.items()}, ocp)


def test_live_graph_replay_reproduces_the_ocps_interface_forces_within_5_percent(replay):
    """The live fitter refines its layout as soon as the samples determine the common offset
    (kinematics/fit_session.py step 3; here before the motion's first node, in the recording's
    approach): with the excursion rule alone it refined at 0.79 s and the torso shear missed by
    5.02 % over the nodes before it (docs/design.md); now the worst is ~1.9 %."""
    result, _, frames, refinements = replay
    t = frames["pelvis"][0]
    assert np.sum((t >= 0.0) & (t <= result.t[-1])) > 0.95 * result.t[-1] * 100  # every 100 Hz frame of the motion
    ours = {n: at_nodes(tn, values, result.t) for n, (tn, values) in frames.items()}
    keep = np.ones(result.t.size, bool)
    for at in refinements:
        keep &= ~((result.t >= at + REFINEMENT_WINDOW_S[0]) & (result.t <= at + REFINEMENT_WINDOW_S[1]))
    assert len(refinements) >= 1 and np.sum(~keep) <= 4
    assert refinements[0] < 0.53  # before the nodes the static layout had biased
    errors = _errors(result, ours, keep)
    assert len(errors) == 9  # normal and shear of four interfaces, the pelvis moment
    assert max(errors.values()) < BAR, errors
    assert np.max(np.abs(ours["pelvis"][:, 0])) > 50.0 and np.max(np.abs(ours["torso"][:, 0])) > 20.0  # not vacuous


def test_the_node_path_meets_the_bar_on_another_subject(tmp_path):
    """S4's O motion (taller, heavier than S2; its own OCP and recording) through the live
    chain without ROS (FitSession, LiftStream, estimator: `_node_path`, which the DC test
    checks against the graph's outputs): within 5 % at every node, no window left out
    (measured 1.6 %; 5.2 % torso shear with the excursion rule alone)."""
    from exo_nodes.cli.sim_cmds import write_recording

    ref = lab_reference("S4", 31)
    result = DesignProblem(BUILTIN_SUBJECTS["S4"], "O", ref).solve()
    assert result.stats.success
    recording = tmp_path / "optimal_O_S4.mcap"
    write_recording(optimal_recording(result, ref), recording)
    from exo_nodes.recordings import read_markers

    stamps, contacts = _node_path(recording, None)
    t = _motion_time(stamps, read_markers(recording).frames[0][0])
    ours = {n: at_nodes(t, c, result.t) for n, c in contacts.items()}
    errors = _errors(result, ours, np.ones(result.t.size, bool))
    assert len(errors) == 9 and max(errors.values()) < BAR, errors


def test_offline_estimate_of_the_replay_reproduces_them_at_every_node(replay):
    from exo_core.lift.offline import estimate_series
    from exo_nodes.cli.compare_cmds import lift_frames

    result, recording, _, _ = replay
    human, inputs, worn = lift_frames(Path(recording))
    assert worn
    series = estimate_series(human, inputs, worn)
    t = series.t - START  # the offline fit's first frame is the recording's first marker frame
    ours = {n: at_nodes(t, c[:, [0, 1, 5]], result.t) for n, c in series.contacts.items()}
    errors = _errors(result, ours, np.ones(result.t.size, bool))
    assert max(errors.values()) < BAR, errors


# --- PO and DC: the recording declares the optimised device (/recording/info `design`) ---------

@pytest.fixture(scope="module", params=["PO", "DC"])
def designed(request, tmp_path_factory):
    from exo_nodes.cli.sim_cmds import write_recording

    ref = lab_reference("S2", 31)
    result = DesignProblem(BUILTIN_SUBJECTS["S2"], request.param, ref).solve()
    assert result.stats.success
    recording = tmp_path_factory.mktemp(f"replay_{request.param}") / f"optimal_{request.param}.mcap"
    streams = optimal_recording(result, ref)
    write_recording(streams, recording)
    return result, recording, streams.info


def _offline_errors(result, recording, design) -> dict[str, float]:
    from exo_core.lift.estimator import LiftEstimator
    from exo_core.lift.offline import estimate_series
    from exo_nodes.cli.compare_cmds import lift_frames

    human, inputs, worn = lift_frames(Path(recording))
    series = estimate_series(human, inputs, worn, LiftEstimator(human, exo_worn=worn, design=design))
    ours = {n: at_nodes(series.t - START, c[:, [0, 1, 5]], result.t) for n, c in series.contacts.items()}
    return _errors(result, ours, np.ones(result.t.size, bool))


def test_po_and_dc_recordings_declare_their_design_and_replay_offline_within_5_percent(designed):
    """The block carries the solution's parameters (and DC's mass and motor schedule); the
    offline estimate with it meets the bar at every node; modelling the prototype instead
    (the block ignored) does not: the block is what makes the replay possible."""
    from exo_core.lift.recorded_design import RecordedDesign
    from exo_nodes.cli.compare_cmds import recorded_design

    result, recording, info = designed
    design = recorded_design(Path(recording))
    assert design == RecordedDesign.from_info(info) and design.scenario == result.scenario
    assert design.parameters == pytest.approx(result.design)
    if result.scenario == "DC":
        assert design.added_pelvis_mass == pytest.approx(3.0) and len(design.motor_torque) == result.t.size
        assert max(abs(m) for m in design.motor_torque) > 0.5
    errors = _offline_errors(result, recording, design)
    assert max(errors.values()) < BAR, errors
    prototype = _offline_errors(result, recording, None)
    assert max(prototype.values()) > 2 * BAR, prototype


def _node_path(recording, design):
    """The lift estimator node's computation without ROS (its FitSession, LiftStream and
    estimator, frame by frame) on a recording: per interface (T, 3) exo-on-human x, y, moment z."""
    from exo_core.lift.estimator import LiftEstimator
    from exo_nodes.cli.compare_cmds import live_lift_frames

    human, _t0_ns, frames = live_lift_frames(recording)
    estimator = LiftEstimator(human, design=design)
    estimates = [estimator.estimate(f) for f in frames]
    stamps = np.array([f.stamp_ns for f in frames])
    return stamps, {n: np.array([[e.contacts[n][0][0], e.contacts[n][0][1], e.contacts[n][1][2]] for e in estimates])
                    for n in ("pelvis", "torso", "r_thigh", "l_thigh")}


def test_po_and_dc_motions_through_the_node_path_meet_the_bar_at_every_node(designed):
    """The live chain without ROS (the node's FitSession, LiftStream and estimator with the
    recording's design block; the graph gives the same outputs, next test) against the OCP at
    every node, no window left out. The pelvis moment of the optimised devices is the small
    difference of the beams' clamp torque and the passive hip's reaction (each ~40-50 N m, the
    moment's peak 3-4 N m), ~2 N m per degree of lumbar flexion: the live tracker's lag of
    (1 - alpha) a dt^2 / beta behind the trunk's acceleration (0.17 deg) had put it 9.6 / 11.2 %
    off; with the stream putting it back (lift/stream.py) measured 2.5 / 3.2 %."""
    from exo_nodes.cli.compare_cmds import recorded_design
    from exo_nodes.recordings import read_markers

    result, recording, _ = designed
    stamps, contacts = _node_path(recording, recorded_design(Path(recording)))
    t = _motion_time(stamps, read_markers(recording).frames[0][0])
    ours = {n: at_nodes(t, c, result.t) for n, c in contacts.items()}
    errors = _errors(result, ours, np.ones(result.t.size, bool))
    assert len(errors) == 9 and max(errors.values()) < BAR, errors


def test_live_graph_loads_the_design_of_a_dc_recording(designed, tmp_path):
    """Through the live graph (`exo run`'s lift pipeline) the lift estimator reads the block of
    a DC recording (optimised parameters, added mass, motors): its /exo/contact outputs are the
    node's computation with the block, not with the prototype (which the previous test holds to
    the 5 % bar against the OCP)."""
    from exo_msgs_py import convert, topics
    from exo_msgs_py.mcap_io import BagReader
    from exo_nodes.cli.compare_cmds import recorded_design
    from exo_nodes.launcher import Launcher
    from exo_nodes.pipelines import lift_pipeline

    result, recording, _ = designed
    if result.scenario != "DC":
        pytest.skip("one live run: DC has every part of the block (parameters, mass, motors)")
    out = tmp_path / "estimated.mcap"
    run = Launcher(lift_pipeline(recording, out), out).run(in_process=True)
    assert run.ok and run.summary()["dropped"] == {}
    stamps, with_block = _node_path(recording, recorded_design(Path(recording)))
    _, prototype = _node_path(recording, None)
    for name in ("pelvis", "torso", "r_thigh", "l_thigh"):
        msgs = [m.decode() for m in BagReader(out, require_info=False).messages([topics.contact_topic(name)])]
        live_stamps = np.array([convert.header_stamp_ns(m) for m in msgs])
        live = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.torque.z] for m in msgs])
        assert np.array_equal(live_stamps, stamps), name
        np.testing.assert_allclose(live, with_block[name], atol=1e-6 * float(np.max(np.abs(with_block[name]))),
                                   err_msg=name)
        if name == "pelvis":
            assert np.max(np.abs(prototype[name] - with_block[name])[:, 2]) > 0.2 * np.max(np.abs(with_block[name][:, 2]))
