"""`exo run` and `exo bench io` at the command line: help, and one clear line for a bad file."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from exo_nodes.cli.main import app

runner = CliRunner()


@pytest.mark.parametrize("command", [["run"], ["bench", "io"], ["bench"]])
def test_every_command_has_help(command: list[str]) -> None:
    result = runner.invoke(app, [*command, "--help"])
    assert result.exit_code == 0
    assert "Usage" in result.output


def _error_lines(result) -> list[str]:
    return [line for line in result.output.splitlines() if line.strip()]


def test_a_missing_recording_is_one_clear_line(tmp_path: Path) -> None:
    missing = tmp_path / "nope.mcap"
    result = runner.invoke(app, ["run", str(missing), "--out", str(tmp_path / "o.mcap")])
    assert result.exit_code == 2
    assert _error_lines(result) == [f"error: {missing}: no such recording file"]


def test_a_file_that_is_not_a_recording_is_one_clear_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_text("not an mcap")
    result = runner.invoke(app, ["run", str(bad), "--out", str(tmp_path / "o.mcap")])
    assert result.exit_code == 2
    lines = _error_lines(result)
    assert len(lines) == 1 and lines[0].startswith(f"error: {bad}: ")
    assert not (tmp_path / "o.mcap").exists()  # nothing was started


def test_an_unknown_check_mode_is_refused(tmp_path: Path) -> None:
    good = tmp_path / "x.mcap"
    good.write_bytes(b"")
    result = runner.invoke(app, ["run", str(good), "--out", str(tmp_path / "o.mcap"), "--check", "some"])
    assert result.exit_code == 2
    assert "--check 'some'" in result.output
