"""The `exo` command's Typer applications; command modules register on them.

Each command module (io_cmds, sim_cmds, fit_cmds, estimate_cmds, ...) owns the commands of
one area and imports `app`, `bag_app` or `bench_app` from here, so no module grows into a
catalogue of everything.
"""

import typer

app = typer.Typer(
    name="exo",
    help="Live human-exoskeleton interface-force estimation on ROS 2 Jazzy.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
bag_app = typer.Typer(help="Inspect and repair MCAP recordings.", no_args_is_help=True)
bench_app = typer.Typer(
    help="Benchmarks: print medians and ratios against a baseline run in the same process.",
    no_args_is_help=True,
)
app.add_typer(bag_app, name="bag")
app.add_typer(bench_app, name="bench")
