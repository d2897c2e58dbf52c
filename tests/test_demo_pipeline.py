"""The chair pipeline end to end (player -> kinematic_fitter -> interface_estimator -> recorder,
in one process) on a short simulated comfort-height trial, and the report built from it."""

from __future__ import annotations

import numpy as np
import pytest

from exo_core.devices.seat_pad import MAT_LENGTH_M, MAT_WIDTH_M
from exo_msgs_py import convert, topics
from exo_msgs_py.mcap_io import BagReader

pytestmark = [pytest.mark.ros, pytest.mark.slow]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    from exo_core.lab.effects import Effects
    from exo_core.lab.scenarios import ScenarioRequest
    from exo_nodes.cli.demo_cmds import report_series
    from exo_nodes.pipelines import run_pipeline
    from exo_nodes.cli.sim_cmds import run_simulation
    from exo_core.studies.report import write_report

    folder = tmp_path_factory.mktemp("demo")
    recording, _, _ = run_simulation(ScenarioRequest("chairless_chair", "comfort", None, Effects(), 3, 6.5),
                                     folder / "comfort.mcap")
    out = folder / "out" / "demo.mcap"
    result = run_pipeline(recording, out, in_process=True)
    html = write_report(report_series(recording, out, result.summary()), out.parent)
    return recording, out, result, html


def _messages(path, topic):
    return [(m.log_time_ns, m.decode()) for m in BagReader(path, require_info=False).messages([topic])]


def test_the_graph_ends_cleanly_without_losing_or_dropping_anything(run):
    _, _, result, _ = run
    summary = result.summary()
    assert result.ok and not summary["interrupted"]
    assert summary["lost"] == 0
    assert summary["dropped"] == {}


def test_every_mat_frame_gets_every_output_with_its_own_stamp(run):
    recording, out, _, _ = run
    mat_stamps = {t for t, _ in _messages(recording, topics.MAT_RIGHT)}
    for topic in (*(f(s) for s in topics.SIDES for f in (topics.cop_topic, topics.pressure_topic, topics.wrench_topic)),
                  topics.EXO_SUPPORT, topics.MUSCLES):
        messages = _messages(out, topic)
        stamps = [convert.header_stamp_ns(msg) for _, msg in messages]
        assert sorted(stamps) == sorted(mat_stamps), topic
        assert [t for t, _ in messages] == stamps, topic  # log_time = header.stamp (CONTRACT.md)
    # One publisher of /human/joint_states (the estimator, with the moments, per mat frame);
    # the fitter's 100 Hz kinematics are on their own topic, one message per marker frame.
    efforts = [msg for _, msg in _messages(out, topics.HUMAN_JOINTS)]
    assert all(len(m.effort) for m in efforts)
    assert sorted(convert.header_stamp_ns(m) for m in efforts) == sorted(mat_stamps)
    marker_stamps = {t for t, _ in _messages(recording, topics.MARKERS)}
    fitted = {convert.header_stamp_ns(m) for _, m in _messages(out, topics.HUMAN_JOINTS_FITTED)}
    assert fitted <= marker_stamps and len(fitted) >= 0.95 * len(marker_stamps)
    names = list(efforts[0].name)
    assert {"hip_flexion_r", "knee_flexion_r", "ankle_dorsiflexion_r", "lumbar_flexion"} <= set(names)
    assert all(np.all(np.isfinite(m.effort)) and len(m.position) == len(m.velocity) == len(names) for m in efforts)


def test_cop_lies_on_the_mat_and_pressure_only_where_the_mat_is_loaded(run):
    recording, out, _, _ = run
    measured = {convert.header_stamp_ns(m): convert.image_from_msg(m) for _, m in _messages(recording, topics.MAT_LEFT)}
    for _, msg in _messages(out, topics.cop_topic("left")):
        assert msg.header.frame_id == "pressure_mat_left" and msg.point.z == 0.0
        if np.isfinite(msg.point.x):
            assert 0 <= msg.point.x <= MAT_LENGTH_M and 0 <= msg.point.y <= MAT_WIDTH_M
    for _, msg in _messages(out, topics.pressure_topic("left")):
        estimated = convert.image_from_msg(msg)
        assert np.all(estimated[measured[convert.header_stamp_ns(msg)] == 0] == 0)
        assert estimated.min() >= 0


def test_quiet_sitting_support_is_carried_by_the_pads_and_muscles_are_named(run):
    _, out, _, _ = run
    support = _messages(out, topics.EXO_SUPPORT)
    right, left = _messages(out, topics.wrench_topic("right")), _messages(out, topics.wrench_topic("left"))
    weight = 73.8 * 9.81
    last = support[-1][1]
    pads_z = right[-1][1].wrench.force.z + left[-1][1].wrench.force.z
    assert last.wrench.force.z == pytest.approx(pads_z, rel=1e-9)
    assert 0.3 * weight < last.wrench.force.z < 0.95 * weight  # seated: the seat carries a large share
    muscles = _messages(out, topics.MUSCLES)[-1][1]
    assert {"vastus_lateralis_r", "gastrocnemius_r", "soleus_r", "erector_spinae"} <= set(muscles.name)
    assert np.all((np.array(muscles.position) >= -1e-9) & (np.array(muscles.position) <= 1 + 1e-9))


def test_diagnostics_report_the_solver_on_every_frame(run):
    _, out, _, _ = run
    statuses = [s for _, msg in _messages(out, topics.DIAGNOSTICS) for s in convert.diagnostics_from_msg(msg)
                if s.name == "interface_estimator"]
    per_frame = [s for s in statuses if "solver_status" in s.values]
    mats = len(_messages(run[0], topics.MAT_RIGHT))
    assert len(per_frame) == mats  # one per estimated frame
    quiet = per_frame[-60:]  # the last second: seated, quiet
    assert all(s.values["solver_status"] == "optimal" for s in quiet), {s.values["solver_status"] for s in quiet}
    # The recording has plates, so the default mode (auto) solves every frame in measured mode:
    # each frame reports its plates' residuals, at the plates' noise level (3 N), and the pelvis
    # residuals take what the kinematics and the plates disagree on (a few N; < 0.5 in
    # predictive mode, where nothing measured constrains the contacts).
    assert {s.values["mode"] for s in quiet} == {"measured"}
    for plate in ("feet", "exo"):
        assert np.median([float(s.values[f"residual:{plate}:force_n"]) for s in quiet]) < 9.0
    assert np.median([float(s.values["residual_use"]) for s in quiet]) < 2.0
    assert any(s.message == "end of stream" for s in statuses)


def test_the_report_shows_every_plot(run):
    *_, html = run
    text = html.read_text()
    for png in ("pressure_maps.png", "cop_support.png", "joint_moments.png", "activations.png"):
        assert png in text and (html.parent / png).stat().st_size > 5_000


def test_the_estimator_repairs_nan_mat_cells_itself_when_the_player_only_checks_stamps(run, tmp_path):
    """A graph whose player runs with check:=stamps passes bad mats through: the estimator
    applies validate's rule (NaN cell -> 0 Pa), counts it, and still estimates every frame."""
    from exo_msgs_py.mcap_io import BagWriter
    from exo_msgs_py.validate import NONFINITE_PRESSURE_ZEROED
    from exo_nodes.pipelines import run_pipeline

    recording = run[0]
    bad = tmp_path / "nan_cells.mcap"
    spoiled = 0
    with BagWriter(bad) as writer:
        for m in BagReader(recording).messages():
            msg = m.decode()
            if m.topic == topics.MAT_RIGHT and spoiled < 10:
                image = convert.image_from_msg(msg)
                image[0, :3] = np.nan
                msg = convert.image_to_msg(image, m.log_time_ns, msg.header.frame_id)
                spoiled += 1
            writer.write(m.topic, msg, m.log_time_ns)
    out = tmp_path / "out.mcap"
    result = run_pipeline(bad, out, in_process=True, check="stamps")
    summary = result.summary()
    assert result.ok and summary["lost"] == 0
    notes = summary["notes"]["interface_estimator"]
    assert notes[f"repair:{topics.MAT_RIGHT}:{NONFINITE_PRESSURE_ZEROED}"] == str(3 * spoiled)
    mats = len(_messages(recording, topics.MAT_RIGHT))
    assert summary["topics"][topics.EXO_SUPPORT]["written"] == mats


def test_the_run_directory_holds_the_fitted_human_as_urdf(run):
    """Item 1 of the fitting issue: other tools load the model the graph fitted with. The URDF
    in the run directory, read back by Pinocchio, is the fitter's model: same joints, same mass."""
    import pinocchio as pin

    from exo_core.models.human import build_human
    from exo_core.subject import subject_from_info

    recording, out, _, _ = run
    info = BagReader(recording).info
    human = build_human(subject_from_info(info))
    path = out.parent / f"{human.tree.name}.urdf"
    assert path.is_file(), sorted(p.name for p in out.parent.iterdir())
    loaded = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    assert set(loaded.names[2:]) == set(human.model.names[2:]) and loaded.nq == human.model.nq
    assert sum(i.mass for i in loaded.inertias) == pytest.approx(sum(i.mass for i in human.model.inertias), rel=1e-9)


def test_the_summary_gives_support_and_cop_over_the_loaded_window(run):
    """Medians with their spread over the frames with both pads loaded; the last frame's
    support only under a name that says so."""
    notes = run[2].summary()["notes"]["interface_estimator"]
    median, p10, p90 = (float(notes[f"support_pct_{k}"]) for k in ("median", "p10", "p90"))
    assert 30.0 < median < 90.0 and p10 <= median <= p90
    assert "support_pct" not in notes and "support_pct_last_frame" in notes
    for side in ("right", "left"):
        x = float(notes[f"cop_{side}_x_m_median"])
        assert 0.0 < x < MAT_LENGTH_M
