"""The diagnosis's HTML report: the ranked candidates, the located departures, and per located
relation its series before and after modelling the chosen effect (plots beside the HTML)."""

from __future__ import annotations

import html
import json
from pathlib import Path

import numpy as np

from exo_core.diagnosis.candidates import nominal
from exo_core.diagnosis.diagnose import Diagnosis


def _plot(d: Diagnosis, name: str, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3))
    for label, rel in (("recorded (effect-free model)", d.relations.get(name)), ("after modelling", d.rerun.get(name))):
        if rel is None:
            continue
        dep = rel.y - nominal(rel)
        dep = dep if dep.ndim == 1 else np.linalg.norm(dep, axis=1)
        ax.plot(rel.t, dep, ".", ms=2, label=label)
    rel = d.relations[name]
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"departure ({rel.unit})")
    ax.set_title(f"{name}: {rel.channel}")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def write_report(d: Diagnosis, out_dir: Path, title: str) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    data = d.to_json()
    (out_dir / "diagnosis.json").write_text(json.dumps(data, indent=2) + "\n")
    shown = list(dict.fromkeys([e["relation"] for e in data["effects"]] + [loc.relation for loc in d.located[:3]]))
    images = [_plot(d, name, out_dir / f"{name}.png") for name in shown]
    rows = "".join(
        f"<tr><td>{html.escape(str(c['name']))}</td><td>{html.escape(str(c.get('law') or ''))} "
        f"{html.escape(str(c.get('qualifier') or ''))}</td><td>{c['value']}</td><td>{c.get('unit', '')}</td>"
        f"<td>{c.get('ci', '')}</td><td>{c.get('penalised_gain', '')}</td><td>{html.escape(c['why'])}</td></tr>"
        for c in data["candidates"])
    located = "".join(
        f"<tr><td>{html.escape(x['relation'])}</td><td>{html.escape(x['window'])} {x['window_s']}</td>"
        f"<td>{html.escape(x['region'])}</td><td>{x['score']}</td></tr>" for x in data["located"])
    verdict = json.dumps(data["effects"], indent=1) if data["effects"] else "none: no effect past its practical floor"
    page = f"""<!doctype html><html><head><meta charset="utf-8"><title>{html.escape(title)}</title></head><body>
<h1>exo diagnose: {html.escape(title)}</h1><h2>Verdict: {data['verdict']}</h2><pre>{html.escape(verdict)}</pre>
<h2>Candidates, ranked</h2><table border="1"><tr><th>effect</th><th>law / plate</th><th>value</th><th>unit</th>
<th>95% CI</th><th>penalised held-out gain</th><th>why</th></tr>{rows}</table>
<h2>Where model and recording differ (score = RMS departure / sample noise)</h2>
<table border="1"><tr><th>relation</th><th>window</th><th>region</th><th>score</th></tr>{located}</table>
<h2>Before and after modelling</h2>{''.join(f'<img src="{p.name}"><br>' for p in images)}
<p>Problems: {html.escape('; '.join(data['problems']) or 'none')}</p></body></html>"""
    path = out_dir / "diagnosis.html"
    path.write_text(page)
    return path


__all__ = ["write_report"]
