"""`exo diagnose` (issue 11) on short lab recordings, passing nothing of the effect: an
effect-free trial is declared "none"; a payload, a mat gain error, a displaced marker plate
and a seat whose friction binds are each named, valued within 20 % (of the departure from 1 for the gain), located on their
channel, and modelling them cuts the re-run's residual on that channel by at least half.
The full matrix (3 magnitudes x 2 subjects per effect, 10 effect-free trials) is
`exo diagnose-study`; this is its subset."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytestmark = [pytest.mark.slow]

CASES = {
    "none": ("comfort", "S2", 21, []),
    "payload": ("high", "C1", 22, ["payload=6"]),
    "mat_gain": ("comfort", "C1", 23, ["mat_gain=1.25"]),
    "marker_plate_offset": ("comfort", "S2", 24, ["marker_plate_offset=0.012@l_lower"]),
    "seat_friction": ("high", "S2", 25, ["friction=0.12"]),
}
TRUTH = {"payload": 6.0, "mat_gain": 1.25, "marker_plate_offset": 0.012, "seat_friction": 0.12}
DURATION_S = 10.0


def _record_and_diagnose(path, condition, subject, seed, effects, duration, lab=None):
    """A chair trial recorded by the lab (or one of its variants) at `path`, and its diagnosis;
    nothing of the effect reaches the diagnosis but the recording."""
    from exo_core.lab.effects import parse_effects
    from exo_core.lab.scenarios import ScenarioRequest
    from exo_nodes.cli.diagnose_cmds import diagnose_file
    from exo_nodes.cli.sim_cmds import run_simulation

    run_simulation(ScenarioRequest("chairless_chair", condition, subject, parse_effects(effects), seed, duration,
                                   lab=lab), path)
    return diagnose_file(path)


@pytest.fixture(scope="session")
def diagnosed(tmp_path_factory):
    folder = tmp_path_factory.mktemp("diagnose")
    out = {}
    for name, (condition, subject, seed, effects) in CASES.items():
        path = folder / f"{name}.mcap"
        out[name] = (path, _record_and_diagnose(path, condition, subject, seed, effects, DURATION_S))
    return out


def test_an_effect_free_recording_is_declared_none(diagnosed):
    data = diagnosed["none"][1].to_json()
    assert data["verdict"] == "none", data["effects"]
    assert all(not c.get("beyond_floor") or c["penalised_gain"] <= 0 for c in data["candidates"] if "beyond_floor" in c)


@pytest.mark.parametrize("effect", ["payload", "mat_gain", "marker_plate_offset", "seat_friction"])
def test_each_effect_is_named_valued_located_and_modelled(diagnosed, effect):
    from exo_nodes.cli.diagnose_cmds import value_error

    data = diagnosed[effect][1].to_json()
    assert data["verdict"] == "effect"
    found = data["effects"][0]
    assert found["name"] == effect, data["candidates"][:3]
    assert value_error(effect, TRUTH[effect], found["value"]) <= 0.2, found
    assert found["ci"][0] <= found["value"] <= found["ci"][1]
    assert found["rerun_rms_after"] <= 0.5 * found["rerun_rms_before"], found
    assert found["heldout_rms_after"] <= 0.5 * found["heldout_rms_before"], found
    if effect == "marker_plate_offset":
        assert found["region"] == "exo_l_lower"
    if effect == "payload":
        assert "not separable" in found["not_separable"]
    # the runners-up say why they lost
    assert all(c["why"] for c in data["candidates"])


# The interface and device candidates on 20 s trials of subjects and heights the diagnosis was
# not tuned on (its exploration used C1 comfort, seed 41): value within 20 % (exo friction: the
# drive wind-up found against the lab's torque / drive stiffness, scoring only), its relation
# located, what cannot be told apart said, and the re-run's residual down.
LONG_CASES = {
    "misalignment": ("low", "S1", 26, ["misalignment=0.06"], 0.06),
    "exo_joint_friction": ("high", "S3", 27, ["exo_friction=7"], 7.0),
    "inertia": ("comfort", "S5", 28, ["inertia=3"], 3.0),
}


@pytest.fixture(scope="session")
def diagnosed_long(tmp_path_factory):
    folder = tmp_path_factory.mktemp("diagnose_long")
    return {name: _record_and_diagnose(folder / f"{name}.mcap", condition, subject, seed, effects, 20.0).to_json()
            for name, (condition, subject, seed, effects, _truth) in LONG_CASES.items()}


@pytest.mark.parametrize("effect", ["exo_joint_friction", "misalignment"])
def test_interface_and_device_effects_are_named_valued_and_modelled(diagnosed_long, effect):
    from exo_nodes.cli.diagnose_cmds import value_error

    data = diagnosed_long[effect]
    assert data["verdict"] == "effect", data["candidates"][:3]
    found = data["effects"][0]
    assert found["name"] == effect, data["candidates"][:3]
    assert value_error(effect, LONG_CASES[effect][4], found["value"]) <= 0.2, found
    assert found["ci"][0] <= found["value"] <= found["ci"][1]
    assert found["relation"].startswith("pad_along_thigh_" if effect == "misalignment" else "knee_windup_")
    assert "not separable" in found["not_separable"]
    # Issue 11's bar, held out (blocked over time): misalignment on the pad's place standing
    # still vs seated (across the sit-down's ~1.3 rad of hip); the knee wind-up on its signature,
    # the residual's mean per direction of the knee's motion (the whole residual is mostly the
    # two plates' knee-angle scatter: down, not by half; docs/diagnosis.md).
    assert found["heldout_rms_after"] < 0.5 * found["heldout_rms_before"], found
    if effect == "exo_joint_friction":
        assert found["heldout_total_rms_after"] < 0.95 * found["heldout_total_rms_before"], found
    assert found["rerun_rms_after"] < 0.95 * found["rerun_rms_before"], found


def test_sway_three_times_faster_is_named_inertia_and_the_body_models_own_inertia_explains_it(diagnosed_long):
    """The lab's sway at 3x its frequency: ~9x the inertial forces, several N against quiet
    sway's ~1. The plates' total force less the weight follows the fitted body's M a_com with
    beta ~ 1 (the lab's body is the model's), and modelling it halves the held-out residual."""
    data = diagnosed_long["inertia"]
    assert data["verdict"] == "effect", data["candidates"][:3]
    found = data["effects"][0]
    assert found["name"] == "inertia", data["candidates"][:3]
    assert found["relation"].startswith("momentum_")
    assert 0.8 <= found["value"] <= 1.2 and found["ci"][0] <= found["value"] <= found["ci"][1], found
    assert found["heldout_rms_after"] < 0.5 * found["heldout_rms_before"], found
    assert found["rerun_rms_after"] < 0.5 * found["rerun_rms_before"], found


# Other labs (exo_core.lab.variants): `other_lab` has its own mat calibration and a creep that
# grows linearly with loading time, stiffer tissue, its own pad and payload placement, noisier
# plates; `other_body` builds its subjects with other segment lengths than the estimator's de
# Leva model. Nothing of either is known to the diagnosis: effect-free is "none", and a linear
# creep of 0.1/min, only 2.5 % over the trial's seated window, is named by its law and valued.
OTHER_LAB_CASES = {
    "none": ("other_lab", "low", "S1", 331, []),
    "mat_creep": ("other_lab", "comfort", "S3", 332, ["mat_creep=0.1"]),
    "none_other_body": ("other_body", "high", "S2", 333, []),
}


@pytest.fixture(scope="session")
def diagnosed_other_lab(tmp_path_factory):
    folder = tmp_path_factory.mktemp("diagnose_other_lab")
    return {name: _record_and_diagnose(folder / f"{name}.mcap", condition, subject, seed, effects, 20.0, lab).to_json()
            for name, (lab, condition, subject, seed, effects) in OTHER_LAB_CASES.items()}


@pytest.mark.parametrize("case", ["none", "none_other_body"])
def test_another_labs_effect_free_trial_is_declared_none(diagnosed_other_lab, case):
    assert diagnosed_other_lab[case]["verdict"] == "none", diagnosed_other_lab[case]["effects"]


def test_another_labs_linear_creep_is_named_by_its_law_and_valued(diagnosed_other_lab):
    data = diagnosed_other_lab["mat_creep"]
    assert data["verdict"] == "effect", data["candidates"][:3]
    found = data["effects"][0]
    assert (found["name"], found["unit"]) == ("mat_creep", "1/min"), data["candidates"][:3]
    assert found["value"] == pytest.approx(0.1, rel=0.2)
    assert found["heldout_rms_after"] <= 0.5 * found["heldout_rms_before"], found


def test_the_effects_without_a_model_say_why(diagnosed):
    from exo_core.diagnosis.candidates import NOT_MODELLED

    listed = {c["name"]: c for c in diagnosed["none"][1].to_json()["candidates"]}
    for name in NOT_MODELLED:
        assert listed[name]["value"] is None and listed[name]["why"].startswith("not fitted")
    # every candidate of issue 11 item 3 is either fitted or says why not
    assert {"payload", "mat_gain", "mat_creep", "seat_friction", "marker_plate_offset", "tissue_compliance",
            "exo_joint_friction", "misalignment", "inertia"} <= set(listed)


def test_a_mat_departure_is_located_down_to_the_mat_rows(diagnosed):
    found = diagnosed["mat_gain"][1].to_json()["effects"][0]
    assert "mat rows" in found["region"] and "profile unchanged" in found["region"], found["region"]


def test_json_has_issue_11s_fields_and_the_report_is_written(diagnosed, tmp_path):
    from exo_core.diagnosis.report import write_report

    d = diagnosed["mat_gain"][1]
    data = json.loads(json.dumps(d.to_json()))
    assert set(data) >= {"verdict", "effects", "candidates"}
    assert set(data["effects"][0]) >= {"name", "value", "unit", "ci", "channel", "window_s", "region",
                                       "heldout_rms_before", "heldout_rms_after"}
    names = {c["name"] for c in data["candidates"]}
    assert names >= {"payload", "mat_gain", "mat_creep", "seat_friction", "marker_plate_offset", "tissue_compliance",
                     "exo_joint_friction", "misalignment", "inertia"}
    page = write_report(d, tmp_path, "mat_gain")
    assert "mat_seat_ratio.png" in page.read_text() and (tmp_path / "mat_seat_ratio.png").stat().st_size > 1000


def test_the_overlay_models_the_gain_in_the_offline_path(diagnosed, tmp_path):
    """The overlay divides the mats by the fitted gain: the offline estimator's seat load then
    matches the effect-free reading of the same plates (the pad forces follow the mats)."""
    from exo_core.diagnosis.overlay import apply_overlay, load_overlay, write_overlay
    from exo_core.diagnosis.relations import mat_normal_force  # noqa: F401  (the relation the overlay fixes)
    from exo_nodes.recordings import read_chair_recording

    path, d = diagnosed["mat_gain"]
    overlay = load_overlay(write_overlay(d.overlay, tmp_path / "overlay.yaml"))
    streams, _ = read_chair_recording(path)
    corrected, _ = apply_overlay(overlay, streams)
    ratio = corrected.mats["right"].sum() / streams.mats["right"].sum()
    assert ratio == pytest.approx(1.0 / 1.25, rel=0.02)


def test_the_lab_plate_offset_moves_only_that_plate_along_its_own_axis():
    from exo_core.lab.chair_session import displaced_plate

    labels = ("exo_r_upper_1", "exo_r_upper_2", "exo_r_upper_3", "exo_r_lower_1")
    positions = np.array([[[0.0, 0, 0], [0.18, 0, 0], [0.09, 0, -0.05], [1.0, 1.0, 1.0]]] * 2)
    moved = displaced_plate(positions, labels, "r_upper", 0.01)
    assert np.allclose(moved[:, :3] - positions[:, :3], [0.01, 0.0, 0.0])
    assert np.array_equal(moved[:, 3], positions[:, 3])


def test_the_sliding_window_gives_the_full_recordings_verdict(diagnosed):
    """Live core (issue 11 item 6): the recording fed sample by sample into LiveWindow, whose
    window (calibration + the last 6 s) diagnosed at the end names the same effect."""
    from exo_core.diagnosis.diagnose import diagnose
    from exo_core.diagnosis.live import LiveWindow
    from exo_nodes.recordings import read_chair_recording

    path, full = diagnosed["mat_gain"]
    streams, channels = read_chair_recording(path)
    live = LiveWindow(channels.info, window_s=6.0, period_s=2.0)
    events = [(t, "markers", (labels, xyz)) for t, labels, xyz in streams.marker_frames]
    events += [(int(t), f"mat_{side}", image) for side in streams.mats
               for t, image in zip(streams.mat_stamps[side], streams.mats[side])]
    events += [(int(t), f"plate_{name}", (p.force[k], p.moment[k])) for name, p in channels.plates.items()
               for k, t in enumerate(p.stamps_ns)]
    verdicts = 0
    for stamp, kind, payload in sorted(events, key=lambda e: e[0]):
        if kind == "markers":
            live.add_markers(stamp, *payload)
        elif kind.startswith("mat_"):
            live.add_mat(kind[4:], stamp, payload)
        else:
            live.add_plate(kind[6:], stamp, *payload)
        verdicts += live.due(stamp)
    assert verdicts >= 1
    window_streams, window_channels = live.snapshot()
    span = (window_streams.marker_frames[-1][0] - window_streams.marker_frames[0][0]) / 1e9
    assert len(window_streams.marker_frames) < len(streams.marker_frames) and span > 6.0
    found = diagnose(window_streams, window_channels).to_json()["effects"]
    assert found and found[0]["name"] == full.to_json()["effects"][0]["name"] == "mat_gain"
    assert found[0]["value"] == pytest.approx(1.25, rel=0.03)


@pytest.mark.ros
def test_the_diagnosis_node_publishes_the_windows_verdict(diagnosed, monkeypatch):
    """The node's adapter: the recording's raw CDR into its handlers in stamp order (no
    transport), a verdict per period from its worker thread, and the final window's one; each
    published on /diagnostics and /exo/diagnosis. The payload is named in the final verdict."""
    import time

    from std_msgs.msg import String

    from exo_msgs_py import topics
    from exo_msgs_py.mcap_io import BagReader
    from exo_nodes.diagnosis_node import INPUTS, DiagnosisNode
    from exo_nodes.graph import new_context
    from rclpy.parameter import Parameter
    from test_graph_helpers import use_graph_env

    use_graph_env(monkeypatch)
    path, _ = diagnosed["payload"]
    reader = BagReader(path)
    context = new_context([])
    node = DiagnosisNode(context, [Parameter("window_s", value=6.0), Parameter("period_s", value=100.0)])
    try:
        node._on_info(String(data=next(reader.messages([topics.INFO])).decode().data))
        handlers = {t: node._taking(t) for t in INPUTS}
        for message in reader.messages([t for t in INPUTS if t in reader.topics]):
            handlers[message.topic](message.data)
        assert node._in.counts[topics.MARKERS] == sum(1 for _ in reader.messages([topics.MARKERS]))
        assert node._worker is not None  # the window filled: a periodic verdict started
        node._worker.join(timeout=120)
        node._tick()
        assert len(node.verdicts) == 1 and not node.verdicts[0]["final"]
        node._start(final=True)
        node._worker.join(timeout=120)
        node._tick()
        assert len(node.verdicts) == 2 and node.verdicts[-1]["final"]
        final = node.verdicts[-1]
        assert final["verdict"] == "effect" and final["effects"][0]["name"] == "payload", final.get("problems")
        assert final["effects"][0]["value"] == pytest.approx(6.0, rel=0.1)
        assert not node._drops
    finally:
        node.destroy_node()
        context.try_shutdown()
