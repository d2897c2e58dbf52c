"""`exo design` refuses bad scenarios and subjects before solving anything, with the valid ones."""

from typer.testing import CliRunner

from exo_nodes.cli.main import app


def test_design_is_registered_and_rejects_bad_input():
    runner = CliRunner()
    assert runner.invoke(app, ["design", "--help"]).exit_code == 0
    bad = runner.invoke(app, ["design", "--scenario", "XX"])
    assert bad.exit_code == 2 and "H, O, PO, DC" in bad.output
    bad = runner.invoke(app, ["design", "--scenario", "H", "--subject", "S9"])
    assert bad.exit_code == 2 and "S1" in bad.output
