"""`exo design`: seed 001 section 4's design study by optimal control (exo_core.design).

Solves the human-alone H (the reductions need it) and the requested scenario for a subject,
warm-started from the subject's reference lift (the lab's lift motion), with a progress bar of
IPOPT iterations, and reports Table 5 and 6 rows beside seed 001's, the pelvis interface loads,
the constraint violations and solver statistics. With --out DIR: report.json, motion.png,
loads.png and, per scenario, the optimal motion as a recording (optimal_<SC>.mcap).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import List, Optional

import typer

from exo_nodes.cli.app import app

SCENARIO_HELP = "H, O, PO or DC (repeatable; 'all' for the four)"


def _progress_factory(enabled: bool):
    from tqdm import tqdm

    bars: dict = {}

    def factory(scenario: str):
        if not enabled:
            return None
        bar = tqdm(desc=f"{scenario} IPOPT", unit="it", file=sys.stderr, leave=False)
        bars[scenario] = bar

        def progress(iteration: int, objective: float, _inf: float) -> None:
            bar.update(1)
            bar.set_postfix(objective=f"{objective:.4g}")
        return progress
    return factory, bars


@app.command("design")
def design(scenario: List[str] = typer.Option(["all"], "--scenario", help=SCENARIO_HELP),
           subject: List[str] = typer.Option(["S1"], "--subject", help="S1..S5 (repeatable)"),
           out: Optional[Path] = typer.Option(None, "--out", help="directory for report.json, plots, recordings"),
           nodes: Optional[int] = typer.Option(None, "--nodes", help="collocation nodes (default: config design.nodes)"),
           reference: Optional[Path] = typer.Option(None, "--reference", help="a lift recording (MCAP): track its fitted "
                                                     "joint angles and box forces instead of the lab's lift (its subject)"),
           as_json: bool = typer.Option(False, "--json", help="print the report as JSON")) -> None:
    """Seed 001's design study (H, O, PO, DC) for one or more subjects."""
    from exo_core.design.ocp import SCENARIOS, DesignSetupError
    from exo_core.design.report import format_report, plot_study, study_report
    from exo_core.design.study import run_study
    from exo_core.subject import BUILTIN_SUBJECTS

    wanted = SCENARIOS if "all" in scenario else tuple(s.upper() for s in scenario)
    for s in wanted:
        if s not in SCENARIOS:
            raise typer.BadParameter(f"scenario {s!r}: expected one of {', '.join(SCENARIOS)} or all")
    for s in subject:
        if s not in BUILTIN_SUBJECTS:
            raise typer.BadParameter(f"subject {s!r}: expected one of {', '.join(BUILTIN_SUBJECTS)}")
    from exo_core.design.reference import ReferenceError

    recorded = None
    if reference is not None:
        from exo_core.design.ocp import DesignSettings
        from exo_core.design.reference import recorded_reference
        try:
            lift = read_recorded_lift(reference)
            recorded = recorded_reference(lift, nodes or DesignSettings.load().nodes)
        except (ReferenceError, OSError, ValueError, KeyError) as err:
            typer.echo(f"error: reference {reference}: {err}", err=True)
            raise typer.Exit(code=2)
        subject = [recorded.subject_id]
    reports = []
    for subj in subject:
        factory, _ = _progress_factory(sys.stderr.isatty() and not as_json)
        try:
            study = run_study(subj, wanted, nodes=nodes, progress=factory, reference=recorded)
        except DesignSetupError as err:
            typer.echo(f"error: {err}", err=True)
            raise typer.Exit(code=2)
        rep = study_report(study)
        if out is not None:
            target = out / subj
            rep["files"] = [str(p) for p in plot_study(study, target)]
            rep["files"] += [str(p) for p in _write_recordings(study, target)]
            (target / "report.json").write_text(json.dumps(rep, indent=2, default=float))
        reports.append(rep)
        if not as_json:
            typer.echo(format_report(rep))
    if as_json:
        typer.echo(json.dumps(reports if len(reports) > 1 else reports[0], indent=2, default=float))
    failed = [f"{r['subject']} {sc}" for r in reports for sc, e in r["scenarios"].items() if not e["solver"]["success"]]
    if failed:
        typer.echo(f"warning: not converged: {', '.join(failed)}", err=True)
        raise typer.Exit(code=1)


def read_recorded_lift(path: Path):
    """A lift recording as exo_core.design.reference.RecordedLift: the suite's offline fit of
    its markers (unscaled model, as the design chain) and its box forces."""
    import numpy as np

    from exo_core.design.planar import JOINTS
    from exo_core.design.reference import RecordedLift
    from exo_msgs_py import topics
    from exo_msgs_py.mcap_io import BagReader
    from exo_msgs_py.stamped_cdr import wrench_stamped_from_cdr
    from exo_nodes.recordings import fit_recording

    human, recording, fit = fit_recording(path, scale=False)
    info = recording.info
    if info.get("scenario") != "spinal_lift":
        raise ValueError(f"scenario {info.get('scenario')!r}, not a spinal_lift recording")
    start = int(recording.frames[0][0])
    q = np.column_stack([0.5 * (fit.q[:, human.idx_q[j]] + fit.q[:, human.idx_q[j[:-2] + "_l"]]) if j.endswith("_r")
                         else fit.q[:, human.idx_q[j]] for j in JOINTS])
    forces: dict[str, list] = {topics.BOX_HANDLE: [], topics.FORCE_PLATE_PREFIX + "box": []}
    for message in BagReader(path).messages(topics=list(forces)):
        rec = wrench_stamped_from_cdr(message.data)
        stamp = rec.header.stamp.sec * 1_000_000_000 + rec.header.stamp.nanosec
        forces[message.topic].append((stamp, rec.wrench.force.z))
    handle, plate = (np.array(forces[k], float).reshape(-1, 2) for k in forces)
    if handle.shape[0] == 0 or plate.shape[0] != handle.shape[0]:
        raise ValueError("the recording needs /box/handle_force and /force_plate/box on the same stamps")
    return RecordedLift(str(info["subject"]["id"]), (fit.stamps_ns - start) / 1e9, q, (handle[:, 0] - start) / 1e9,
                        handle[:, 1], plate[:, 1], float(info["box"]["mass"]))


def _write_recordings(study, target: Path) -> list[Path]:
    """The optimal motions as recordings (CONTRACT.md), one MCAP per scenario."""
    from exo_core.design.recording import optimal_recording
    from exo_nodes.cli.sim_cmds import write_recording

    paths = []
    for sc, res in study.results.items():
        if not res.stats.success:
            continue
        path = target / f"optimal_{sc}.mcap"
        path.unlink(missing_ok=True)
        write_recording(optimal_recording(res, study.reference), path)
        paths.append(path)
    return paths
