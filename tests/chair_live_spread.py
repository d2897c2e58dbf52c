"""Live chair graph on a simulated recording: quiet-window support / hip spreads vs truth (issue 10).

    python tests/chair_live_spread.py BAG.mcap OUT/demo.mcap ['{"mode": "predictive"}']

Runs the chair pipeline in process (set ROS_DOMAIN_ID: one graph per domain), reads the output
MCAP and the truth beside BAG (test-only), prints support median / sd, hip moment sd, modes,
pelvis residual use and each plate residual over the quiet phase (from 0.5 s in)."""
import sys, json
from pathlib import Path
import numpy as np
from exo_msgs_py import convert, topics
from exo_msgs_py.mcap_io import BagReader
from exo_nodes.pipelines import run_pipeline

bag = Path(sys.argv[1]); out = Path(sys.argv[2]); params = json.loads(sys.argv[3]) if len(sys.argv) > 3 else None
result = run_pipeline(bag, out, in_process=True, estimator_parameters=params)
truth = dict(np.load(bag.with_suffix(".truth.npz")))
first = min(m.log_time_ns for m in BagReader(bag).messages([topics.MARKERS]))
t0 = first - truth["time"][0] * 1e9
quiet = truth["time"][truth["phase"] == "quiet"]
rows = []
for m in BagReader(out, require_info=False).messages([topics.DIAGNOSTICS]):
    for s in convert.diagnostics_from_msg(m.decode()):
        if s.name == "interface_estimator" and "solver_status" in s.values:
            rows.append((m.log_time_ns, s.values))
hj = {}
for m in BagReader(out, require_info=False).messages([topics.HUMAN_JOINTS]):
    msg = m.decode(); hj[m.log_time_ns] = dict(zip(msg.name, msg.effort))
sel = [(t, v) for t, v in rows if quiet[0] + 0.5 <= (t - t0) * 1e-9 <= quiet[-1]]
sup = np.array([float(v["frame_support_pct"]) for _, v in sel])
hip = np.array([0.5 * (hj[t]["hip_flexion_r"] + hj[t]["hip_flexion_l"]) for t, _ in sel])
w = float(truth["body_mass"]) * 9.81
tsup = np.array([100 * (1 - np.interp((t - t0) * 1e-9, truth["plate_time"], truth["feet_force"][:, 2]) / w) for t, _ in sel])
modes = {}
for _, v in sel: modes[v["mode"]] = modes.get(v["mode"], 0) + 1
res = np.array([float(v["residual_use"]) for _, v in sel])
print(bag.name, "frames", len(sel), "modes", modes, "status", {v["solver_status"] for _, v in sel})
print(f"  support {np.median(sup):.2f} (truth {np.median(tsup):.2f}) sd {np.std(sup):.2f} %BW; hip {np.median(hip):.2f} sd {np.std(hip):.2f} N m; residual_use median {np.median(res):.3f} max {res.max():.3f}")
for key in sorted(k for k in sel[-1][1] if k.startswith("residual:")):
    vals = np.array([float(v[key]) for _, v in sel if key in v]); print(f"  {key} median {np.median(vals):.2f} p90 {np.percentile(vals, 90):.2f}")
s = result.summary(); print("  summary notes:", {k: v for k, v in s["notes"].get("interface_estimator", {}).items() if "support" in k or "cop_right_x" in k or "mode" in k})
