"""`exo sweep` on a short simulated recording: files, columns, the quiet frame read from it."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from exo_nodes.cli.main import app

pytestmark = pytest.mark.slow
COLUMNS = ["condition", "S0", "c1", "c2", "support_pct", "cop_from_front_m", "knee_moment_nm", "ankle_moment_nm",
           "vastus_lateralis_act", "gastrocnemius_act", "contact_act_max", "peak_pressure_pa"]


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    from exo_core.lab.effects import Effects
    from exo_core.lab.scenarios import ScenarioRequest
    from exo_nodes.cli.sim_cmds import run_simulation

    path, truth, _ = run_simulation(ScenarioRequest("chairless_chair", "comfort", None, Effects(), 5, 8.5),
                                    tmp_path_factory.mktemp("sweep") / "comfort.mcap")
    return path, truth


@pytest.fixture(scope="module")
def swept(recording, tmp_path_factory):
    path, _ = recording
    out = tmp_path_factory.mktemp("swept")
    result = CliRunner().invoke(app, ["sweep", "--recording", str(path), "--out", str(out),
                                      "--s0", "2", "--s0", "10", "--s0", "50"])
    assert result.exit_code == 0, result.output
    return out


def test_the_quiet_frame_sits_where_the_lab_put_the_subject(recording, swept):
    _, truth_path = recording
    truth = np.load(truth_path)
    quiet = json.loads((swept / "quiet_frames.json").read_text())["comfort"]
    last = slice(-300, None)  # the quiet window: the last 3 s
    assert quiet["fitted_root_xyz"] == pytest.approx(truth["root_q"][last, :3].mean(axis=0), abs=0.03)
    assert quiet["fitted_pad_origin"]["right"] == pytest.approx(truth["pad_origin_right"][last].mean(axis=0), abs=0.01)
    assert quiet["measured_support_pct"] == pytest.approx(100 * float(truth["seat_share"]), abs=3.0)
    assert 0.0 < quiet["measured_cop_from_front_m"] < 0.205


def test_sweep_writes_the_csv_the_zone_and_the_figures(swept):
    out = swept
    with open(out / "sweep.csv") as fh:
        reader = csv.DictReader(fh)
        rows = list(reader)
        assert reader.fieldnames[: len(COLUMNS)] == COLUMNS
    assert len(rows) == 3 * 3 and {r["condition"] for r in rows} == {"comfort"}
    assert all(np.isfinite(float(r[c])) for r in rows for c in COLUMNS[1:])
    flat = sorted((float(r["S0"]), float(r["support_pct"])) for r in rows if r["c1"] == r["c2"] == "1.0")
    assert flat[0][1] < flat[-1][1]  # stronger contact muscles carry more
    zone = json.loads((out / "optimal.json").read_text())["optimal"]["comfort"]
    assert set(zone) == {"c1=1,c2=1", "c1=0.9,c2=1.1", "c1=0.8,c2=1.2"}
    for png in ("fig2_pressure.png", "fig3_support_cop.png", "fig4_moments.png"):
        assert (out / png).stat().st_size > 10_000


def test_sweep_names_a_missing_folder(tmp_path):
    result = CliRunner().invoke(app, ["sweep", "--bags", str(tmp_path / "none"), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2 and "no chairless-chair recordings" in result.output


def test_find_recordings_skips_what_is_not_a_recording_but_not_other_errors(tmp_path, monkeypatch):
    from exo_nodes import pipelines

    (tmp_path / "notes.mcap").write_text("not an mcap")
    assert pipelines.find_recordings(tmp_path) == {}

    def broken(*_args, **_kwargs):
        raise RuntimeError("a bug in the reader")

    monkeypatch.setattr(pipelines, "BagReader", broken)
    with pytest.raises(RuntimeError, match="a bug in the reader"):  # used to read as "not a seat height"
        pipelines.find_recordings(tmp_path)
