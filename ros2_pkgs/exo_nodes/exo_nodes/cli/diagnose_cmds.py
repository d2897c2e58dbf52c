"""`exo diagnose RECORDING` and `exo diagnose-study`: issue 11 (exo_core.diagnosis does the work).

`exo diagnose` prints one JSON object on stdout with --json (issue 11 item 5), a progress bar
on stderr, and writes DIR/diagnosis.html, diagnosis.json and the plots. `--reference SIM.mcap`
diagnoses the lab's simulation of the same trial too and reports both, side by side.
`exo diagnose-study` simulates the lab's effects at three magnitudes on two subjects and
effect-free trials over subjects, heights and seeds, diagnoses each (passing nothing of the
effect) and prints the confusion matrix and value errors.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Optional

import typer

from exo_nodes.cli.app import app

STAGES = 7


def _bar(enabled: bool):
    from tqdm import tqdm

    return tqdm(total=STAGES, desc="diagnose", file=sys.stderr, leave=False, disable=not enabled)


def diagnose_file(path: Path, progress: bool = False):
    from exo_core.diagnosis.diagnose import diagnose
    from exo_nodes.recordings import read_chair_recording

    bar = _bar(progress)
    bar.set_postfix_str("decoding")
    streams, channels = read_chair_recording(path)
    bar.update(1)

    def step(text: str) -> None:
        bar.set_postfix_str(text)
        bar.update(1)

    result = diagnose(streams, channels, step)
    bar.close()
    return result


@app.command("diagnose")
def diagnose_command(
    recording: Path = typer.Argument(..., help="Chairless-chair recording (CONTRACT.md)."),
    reference: Optional[Path] = typer.Option(None, "--reference", help="The same trial as the lab simulates it."),
    as_json: bool = typer.Option(False, "--json", help="One JSON object on stdout (issue 11 item 5)."),
    out_dir: Path = typer.Option(Path("out/diagnose"), "--out-dir", help="Folder for the HTML report and plots."),
    write_overlay: Optional[Path] = typer.Option(None, "--write-overlay", help="Write the chosen effect as a config "
                                                 "overlay (`exo offline --overlay FILE` loads it)."),
) -> None:
    """Locate where model and recording differ, name the physics left out, model it, show the fit improve."""
    from exo_core.diagnosis.overlay import write_overlay as save_overlay
    from exo_core.diagnosis.report import write_report

    if not recording.is_file():
        raise typer.BadParameter(f"no recording at {recording}", param_hint="RECORDING")
    started = time.perf_counter()
    result = diagnose_file(recording, progress=sys.stderr.isatty())
    html = write_report(result, out_dir, recording.name)
    data = result.to_json()
    if reference is not None:
        ref = diagnose_file(reference, progress=sys.stderr.isatty())
        data["reference"] = {"recording": str(reference), "verdict": ref.to_json()["verdict"],
                             "effects": ref.to_json()["effects"],
                             "relations_rms": {n: ref.rerun_rms(n)[0] for n in ref.relations}}
        data["relations_rms"] = {n: result.rerun_rms(n)[0] for n in result.relations}
    if write_overlay is not None and result.overlay is not None:
        save_overlay(result.overlay, write_overlay)
    data["wall_s"] = round(time.perf_counter() - started, 2)
    if as_json:
        typer.echo(json.dumps(data))
        return
    typer.echo(f"verdict: {data['verdict']}")
    for e in data["effects"]:
        typer.echo(f"  {e['name']} = {e['value']:.4g} {e['unit']} (95% CI {e['ci'][0]:.4g} .. {e['ci'][1]:.4g}) "
                   f"on {e['channel']}, {e['region']}; held-out RMS {e['heldout_rms_before']:.4g} -> "
                   f"{e['heldout_rms_after']:.4g}")
    for c in data["candidates"][:5]:
        typer.echo(f"  candidate {c['name']} {c.get('qualifier') or c.get('law') or ''}: {c['why']}")
    typer.echo(f"report: {html} ({data['wall_s']} s)")


# --- the proof study ------------------------------------------------------------------------------
MAGNITUDES = {
    "payload": ("payload", (3.0, 6.0, 10.0)),
    "mat_gain": ("mat_gain", (0.8, 1.15, 1.3)),
    "mat_creep": ("mat_creep", (0.05, 0.1, 0.2)),
    "marker_plate_offset": ("marker_plate_offset", (0.008, 0.015, 0.025)),
    "seat_friction": ("friction", (0.1, 0.15, 0.2)),  # binding values: at 0.3 the lab's seat never binds
    "misalignment": ("misalignment", (0.03, 0.05, 0.08)),  # m/rad
    "exo_joint_friction": ("exo_friction", (3.0, 6.0, 10.0)),  # N m Coulomb torque
    "inertia": ("inertia", (2.0, 3.0, 5.0)),  # the lab's sway-frequency factor (inertial forces x its square)
}
# Lab effects with no candidate model (one magnitude each, both subjects): scored as missed or misnamed.
UNMODELLED = {"tissue_compliance": ("compliance", (2.0,))}
# Issue 11's value bar: these effects' values within 20 % (mat_gain: of its departure from 1)
VALUE_BAR = ("payload", "mat_gain", "mat_creep", "seat_friction", "marker_plate_offset")
LAB_NAMES = {"friction": "seat_friction", "exo_friction": "exo_joint_friction", "compliance": "tissue_compliance"}
PLATES = ("r_upper", "l_lower", "r_seat")


def study_cases(subjects=("C1", "S2"), clean_seeds=(11, 12, 13, 14, 15)) -> list[tuple[str, str, str, int, list[str]]]:
    """(name, condition, subject, seed, effect args): effects x magnitudes x subjects, and clean
    trials over subjects, heights and seeds."""
    cases = []
    for effect, (key, values) in {**MAGNITUDES, **UNMODELLED}.items():
        for k, value in enumerate(values):
            for j, subject in enumerate(subjects):
                arg = f"{key}={value}" + (f"@{PLATES[(k + j) % len(PLATES)]}" if key == "marker_plate_offset" else "")
                cases.append((f"{effect}_{value}_{subject}", "comfort" if j == 0 else "high", subject, 100 + 10 * k + j, [arg]))
    conditions = ("low", "comfort", "high")
    clean = [(f"none_{seed}_{subject}", conditions[(i + j) % 3], subject, seed, [])
             for i, seed in enumerate(clean_seeds) for j, subject in enumerate(subjects)]
    # Round-robin over the groups (each effect, and the effect-free trials), so a study cut
    # short still covers every one of them.
    groups = [cases[k:k + 6] for k in range(0, 6 * len(MAGNITUDES), 6)] + [cases[6 * len(MAGNITUDES):]] \
        + [clean[:5], clean[5:]]
    return [g[i] for i in range(max(len(g) for g in groups)) for g in groups if i < len(g)]


def truth_of(effect_args: list[str]) -> tuple[str, float]:
    from exo_core.lab.effects import parse_effect

    if not effect_args:
        return "none", 0.0
    name, value = parse_effect(effect_args[0])
    return name, value


def value_error(name: str, truth: float, found: float, lab: str | None = None) -> float | None:
    """Relative error as issue 11 states it (mat_gain: of its departure from 1; exo joint
    friction: the drive wind-up found against the lab's torque / its drive stiffness, scoring
    only: the diagnosis never reads it). `lab`: the lab variant the recording was made in.
    None for inertia: its value is the share of the body model's inertial force the plates show
    (~1), the lab's a sway-frequency factor; there is no common scale."""
    if name == "inertia":
        return None
    if name == "exo_joint_friction":
        from exo_core.lab.variants import lab_or_variant

        truth = truth / lab_or_variant(lab).chair.exo_drive_stiffness
    if name == "mat_gain":
        return abs((found - 1.0) - (truth - 1.0)) / abs(truth - 1.0)
    return abs(abs(found) - abs(truth)) / abs(truth)


def run_case(folder: Path, case, duration: float, lab: str | None = None) -> dict:
    from exo_core.lab.effects import parse_effects
    from exo_core.lab.scenarios import ScenarioRequest
    from exo_nodes.cli.sim_cmds import run_simulation

    name, condition, subject, seed, args = case
    path = folder / f"{name}.mcap"
    if not path.is_file():
        run_simulation(ScenarioRequest("chairless_chair", condition, subject, parse_effects(args), seed, duration,
                                       lab=lab), path)
    started = time.perf_counter()
    data = diagnose_file(path).to_json()  # nothing of the effect is passed
    wall = time.perf_counter() - started
    true_name, true_value = truth_of(args)
    true_name = LAB_NAMES.get(true_name, true_name)  # the lab's name for it
    found = data["effects"][0] if data["effects"] else None
    row = {"case": name, "truth": true_name, "truth_value": true_value, "found": found["name"] if found else "none",
           "value": found["value"] if found else None, "wall_s": round(wall, 1)}
    if found and found["name"] == true_name and true_name != "none":
        error = value_error(true_name, true_value, found["value"], lab)
        if error is not None:
            row["value_error"] = round(error, 4)
        # The bar's figure: held out (blocked over time) on the located relation; the re-run's
        # in-sample figure beside it.
        row["rms_reduction"] = round(1.0 - found["heldout_rms_after"] / found["heldout_rms_before"], 4)
        row["rerun_reduction"] = round(1.0 - found["rerun_rms_after"] / found["rerun_rms_before"], 4)
    return row


def confusion(rows: list[dict]) -> dict:
    labels = sorted({r["truth"] for r in rows} | {r["found"] for r in rows})
    matrix = {t: {f: sum(1 for r in rows if r["truth"] == t and r["found"] == f) for f in labels} for t in labels}
    effect_rows = [r for r in rows if r["truth"] not in ("none", *UNMODELLED)]
    none_rows = [r for r in rows if r["truth"] == "none"]
    valued = [r for r in effect_rows if r["truth"] in VALUE_BAR]
    return {
        "labels": labels, "matrix": matrix,
        "right_effect_rate": sum(r["found"] == r["truth"] for r in effect_rows) / max(len(effect_rows), 1),
        "none_rate": sum(r["found"] == "none" for r in none_rows) / max(len(none_rows), 1),
        "values_within_20pct": sum(r.get("value_error", 1) <= 0.2 for r in valued) / max(len(valued), 1),
        "rms_down_50pct": sum(r.get("rms_reduction", 0) >= 0.5 for r in effect_rows) / max(len(effect_rows), 1),
        "max_wall_s": max((r["wall_s"] for r in rows), default=0.0),
    }


@app.command("diagnose-study")
def diagnose_study_command(
    folder: Path = typer.Option(Path("out/diagnose_study"), "--folder", help="Where the recordings are made (kept)."),
    duration: float = typer.Option(20.0, "--duration", help="Trial length (s)."),
    as_json: bool = typer.Option(False, "--json", help="One JSON object instead of the table."),
    shard: str = typer.Option("1/1", "--shard", help="K/N: run every N-th case from the K-th (parallel runs); "
                              "each row is appended to FOLDER/rows.jsonl as it is done."),
    lab: Optional[str] = typer.Option(None, "--lab", help="Make the recordings in a lab variant (exo_core.lab.variants, "
                                      "e.g. other_lab, other_body, skin_lag): the suite on a lab it was not tuned to; "
                                      "use its own --folder."),
) -> None:
    """Lab effects x 3 magnitudes x 2 subjects and 10 effect-free trials: the confusion matrix
    (of the rows in FOLDER/rows.jsonl, this run's and earlier shards')."""
    from tqdm import tqdm

    k, n = (int(x) for x in shard.split("/"))
    folder.mkdir(parents=True, exist_ok=True)
    log = folder / "rows.jsonl"
    done = {json.loads(line)["case"] for line in log.read_text().splitlines() if line.strip()} if log.is_file() else set()
    todo = [c for c in study_cases() if c[0] not in done]
    for case in tqdm(todo[k - 1::n], desc="study", file=sys.stderr, disable=not sys.stderr.isatty()):
        row = run_case(folder, case, duration, lab)
        with open(log, "a") as fh:
            fh.write(json.dumps(row) + "\n")
    rows = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
    result = {"rows": rows, **confusion(rows)}
    (folder / "study.json").write_text(json.dumps(result, indent=2) + "\n")
    if as_json:
        typer.echo(json.dumps(result))
        return
    labels = result["labels"]
    typer.echo("truth \\ found".ljust(22) + "".join(label[:10].rjust(11) for label in labels))
    for t in labels:
        typer.echo(t.ljust(22) + "".join(str(result["matrix"][t][f]).rjust(11) for f in labels))
    for key in ("right_effect_rate", "none_rate", "values_within_20pct", "rms_down_50pct", "max_wall_s"):
        typer.echo(f"{key}: {result[key]:.3g}")
