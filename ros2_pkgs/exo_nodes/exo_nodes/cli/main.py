"""Entry point of the `exo` console script."""

from exo_nodes.cli import (  # noqa: F401  (imported for their command registrations)
    bag_cmds,
    compare_cmds,
    demo_cmds,
    design_cmds,
    diagnose_cmds,
    estimate_cmds,
    fit_cmds,
    io_cmds,
    offline_cmds,
    sim_cmds,
    sweep_cmds,
)
from exo_nodes.cli.app import app


def main() -> None:
    app()


if __name__ == "__main__":
    main()
