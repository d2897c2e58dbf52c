"""`exo simulate` writes a recording that follows CONTRACT.md, reproducibly, with its truth."""

from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader
from typer.testing import CliRunner

from exo_nodes.cli import sim_cmds  # noqa: F401  (registers the commands)
from exo_nodes.cli.app import app

RATES = {"/pressure_mat/right": 60.0, "/pressure_mat/left": 60.0, "/mocap/markers": 100.0,
         "/force_plate/feet": 1000.0, "/force_plate/exo": 1000.0, "/exo/joint_states": 100.0}
TYPES = {"/recording/info": "std_msgs/msg/String", "/pressure_mat/right": "sensor_msgs/msg/Image",
         "/pressure_mat/left": "sensor_msgs/msg/Image", "/mocap/markers": "visualization_msgs/msg/MarkerArray",
         "/force_plate/feet": "geometry_msgs/msg/WrenchStamped", "/force_plate/exo": "geometry_msgs/msg/WrenchStamped",
         "/exo/joint_states": "sensor_msgs/msg/JointState"}
DURATION = 6.0


def _simulate(out: Path, *extra: str) -> Path:
    result = CliRunner().invoke(app, ["simulate", "chairless_chair", "--condition", "low", "--duration", str(DURATION),
                                      "--seed", "11", "--out", str(out), *extra])
    assert result.exit_code == 0, result.output
    return out


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:
    return _simulate(tmp_path_factory.mktemp("sim") / "low.mcap")


def test_same_seed_same_bytes(bag, tmp_path):
    again = _simulate(tmp_path / "again.mcap")
    assert again.read_bytes() == bag.read_bytes()
    assert (tmp_path / "again.truth.npz").read_bytes() == bag.with_name("low.truth.npz").read_bytes()


def test_recording_follows_the_contract(bag):
    with AnyReader([bag]) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == TYPES
        messages = list(reader.messages())
        first_topic, first_time = messages[0][0].topic, messages[0][1]
        assert first_topic == "/recording/info"
        info = yaml.safe_load(reader.deserialize(messages[0][2], "std_msgs/msg/String").data)
        stamps: dict[str, list[int]] = {t: [] for t in RATES}
        for connection, log_time, raw in messages[1:]:
            msg = reader.deserialize(raw, connection.msgtype)
            stamp = msg.markers[0].header.stamp if connection.topic == "/mocap/markers" else msg.header.stamp
            assert log_time == stamp.sec * 1_000_000_000 + stamp.nanosec
            stamps[connection.topic].append(log_time)
            if connection.topic.startswith("/pressure_mat/"):
                side = connection.topic.rsplit("/", 1)[1]
                assert (msg.encoding, msg.is_bigendian, msg.height, msg.width, msg.step, msg.header.frame_id) == (
                    "32FC1", 0, 40, 20, 80, f"pressure_mat_{side}")
                assert np.frombuffer(msg.data, "<f4").min() >= 0.0
            elif connection.topic.startswith("/force_plate/"):
                assert msg.header.frame_id == "force_plate_" + connection.topic.rsplit("/", 1)[1]
            elif connection.topic == "/exo/joint_states":
                assert list(msg.name) == ["exo_knee_r", "exo_knee_l"]
            elif connection.topic == "/mocap/markers":
                assert all(m.header.frame_id == "world" and m.text.startswith(m.ns) for m in msg.markers)
    assert info["format"] == "exo-recording/1" and info["scenario"] == "chairless_chair" and info["condition"] == "low"
    assert info["subject"] == {"id": "C1", "mass": 73.8, "height": 1.63, "sex": "male"}
    assert info["calibration"] == {"start": 0.0, "end": 2.0} and info["exo"] == {"lower": 0.45, "upper": 0.42}
    assert set(info["force_plates"]) == {"feet", "exo"}
    assert info["force_plates"]["feet"]["origin"] == [0.07, 0.0, 0.0]  # config/lab.yaml
    exo_origin = info["force_plates"]["exo"]["origin"]
    assert -0.4 < exo_origin[0] < -0.1 and exo_origin[1:] == [0.0, 0.0]  # under the legs, behind the ankles
    for topic, rate in RATES.items():
        t = np.array(stamps[topic])
        assert np.all(np.diff(t) > 0) and t[0] > first_time
        assert np.median(np.diff(t)) / 1e9 == pytest.approx(1.0 / rate, rel=0.01)


def test_truth_beside_the_bag(bag):
    truth = np.load(bag.with_name("low.truth.npz"))
    for key in ("time", "joint_names", "q", "tau", "effects", "feet_force", "exo_force", "seat_force_right",
                "pressure_left", "plate_time", "mat_time"):
        assert key in truth.files
    assert truth["q"].shape == (truth["time"].size, truth["joint_names"].size)
    assert truth["pressure_left"].shape == (truth["mat_time"].size, 40, 20)


def test_effect_argument_errors_are_one_line(tmp_path):
    result = CliRunner().invoke(app, ["simulate", "chairless_chair", "--effect", "weight=3", "--out", str(tmp_path / "x.mcap")])
    assert result.exit_code == 2 and "unknown effect" in result.output
    assert not (tmp_path / "x.mcap").exists()


@pytest.mark.parametrize("arguments, problem", [
    (["--duration", "3"], "error: chairless_chair: duration 3.0 s is too short"),
    (["--subject", "ZZ"], "error: unknown subject 'ZZ'"),  # no repr quotes around the message
])
def test_bad_trial_arguments_are_one_clear_line_and_no_file(tmp_path, arguments, problem):
    out = tmp_path / "x.mcap"
    result = CliRunner().invoke(app, ["simulate", "chairless_chair", *arguments, "--out", str(out)])
    assert result.exit_code == 2 and result.output.strip().splitlines() == [result.output.strip()]
    assert result.output.startswith(problem), result.output
    assert not out.exists() and not out.with_name("x.truth.npz").exists()
