"""The kinematic_fitter node's work per marker frame, without ROS: CPU time (time.process_time).

Runs what the node runs for each /mocap/markers message of a recording (decode, validate,
FitSession.push, the three outputs' CDR encoding) and prints the CPU per frame and of the
calibration burst: the push that calibrates, which every live frame after the window waits
for. With `--order live` (the node at 1x, parameter live_first) that push gives the live
chain's first output only, and the static trial's outputs are made after it, a few after each
live frame (`--static-per-frame`, as the node's _work); with `--order stamp` (--fast) the
push gives them all first. Also printed: the mat frames after the calibration window whose
inputs (both mats and the marker frame that decides their pairing) the player has published,
at 1x, before the fitter can publish the first live output (first live marker stamp + the
burst's CPU): each of them waits for the burst, whatever the rest of the graph does.

`--save F` pickles every output's bytes (by stamp), `--compare F` says whether they are
identical to a saved run, and if not the largest differences of the live outputs.

    python tools/fit_burst_cpu.py [--recording bags/chair_comfort.mcap] [--order live|stamp]
                                  [--save F] [--compare F]
"""

from __future__ import annotations

import argparse
import pickle
import time

import numpy as np

from exo_core.kinematics.fit_session import SessionSettings, output_poses
from exo_core.kinematics.fitted_state import pack_pose_state
from exo_msgs_py import topics
from exo_msgs_py.cdr_writer import joint_state_to_cdr
from exo_msgs_py.marker_cdr import markers_from_cdr, markers_to_cdr
from exo_msgs_py.mcap_io import BagReader
from exo_msgs_py.validate import validate_markers
from exo_nodes.kinematic_fitter import STATIC_PER_CALL, session_for


def held_mat_frames(reader: BagReader, first_live_ns: int, burst_s: float) -> tuple[int, int]:
    """(mat frames after the calibration window whose inputs are all published before the first
    live output, mat frames after the window), at 1x: a message is published at its stamp."""
    markers = np.array(sorted(m.log_time_ns for m in reader.messages([topics.MARKERS])), dtype=np.int64)
    mats = sorted({m.log_time_ns for m in reader.messages([topics.MAT_RIGHT])})
    spacing = float(np.median(np.diff(markers)))
    first = min(m.log_time_ns for m in reader.messages())
    live_from = first + int(float(reader.info["calibration"]["end"]) * 1e9)
    out_ns = first_live_ns + burst_s * 1e9
    live = [s for s in mats if s >= live_from]
    held = 0
    for s in live:
        k = int(np.searchsorted(markers, s - 0.45 * spacing, side="right"))
        deciding = markers[min(k, len(markers) - 1)]
        held += max(s, deciding) <= out_ns
    return held, len(live)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recording", default="bags/chair_comfort.mcap")
    parser.add_argument("--order", choices=("live", "stamp"), default="live")
    parser.add_argument("--static-per-frame", type=int, default=2 * STATIC_PER_CALL,
                        help="static outputs made after each live frame (the node: one call per marker "
                             "callback and one per 10 ms timer tick)")
    parser.add_argument("--save")
    parser.add_argument("--compare")
    args = parser.parse_args()
    reader = BagReader(args.recording)
    frames = [m.data for m in reader.messages([topics.MARKERS])]
    human, session = session_for(reader.info, SessionSettings.load(), defer_static=args.order == "live")
    out: dict[int, tuple] = {}
    total = burst = static_cpu = 0.0
    first_live_ns = None

    def encode(o) -> None:
        angles = [float(o.q[human.idx_q[n]]) for n in human.joint_names]
        rates = [float(o.v[human.idx_v[n]]) for n in human.joint_names]
        names, values, velocities = pack_pose_state(output_poses(o), o.v[:6],
                                                    dict(zip(human.joint_names, zip(angles, rates))))
        out[o.stamp_ns] = (joint_state_to_cdr(human.joint_names, angles, rates, stamp_ns=o.stamp_ns),
                           markers_to_cdr(list(o.result.labels), o.result.virtual, o.stamp_ns),
                           joint_state_to_cdr(names, values, velocities, stamp_ns=o.stamp_ns),
                           o.result.q, o.q, o.v, o.a)

    for data in frames:
        start = time.process_time()
        checked = validate_markers(topics.MARKERS, markers_from_cdr(bytes(data)))
        calibrating = not session.calibrated
        outputs = session.push(checked.stamp_ns, checked.value.labels, checked.value.positions)
        for o in outputs:
            encode(o)
        spent = time.process_time() - start
        total += spent
        if calibrating and session.calibrated:
            burst, first_live_ns = spent, checked.stamp_ns
        if session.calibrated and session.static_pending:
            start = time.process_time()
            for o in session.static_outputs(args.static_per_frame):
                encode(o)
            static_cpu += time.process_time() - start
    start = time.process_time()
    for o in session.flush():
        encode(o)
    total += static_cpu + time.process_time() - start
    print(f"{len(frames)} frames, {len(out)} outputs ({args.order} order): {1e3 * total / len(frames):.3f} ms CPU "
          f"a frame; calibration burst {1e3 * burst:.1f} ms CPU (static chain after it {1e3 * static_cpu:.1f} ms); "
          f"refinements {session.refinements}; prime {session.prime_s:.2f} s")
    if first_live_ns is not None:
        held, live = held_mat_frames(reader, first_live_ns, burst)
        print(f"mat frames after the window held behind the burst (inputs out before the first live output): "
              f"{held} of {live}")
    if args.save:
        with open(args.save, "wb") as f:
            pickle.dump(out, f)
    if args.compare:
        with open(args.compare, "rb") as f:
            saved = pickle.load(f)
        same = {s: all(np.array_equal(x, y) for x, y in zip(saved[s], out[s])) for s in saved if s in out}
        print("outputs identical to", args.compare, ":", sorted(saved) == sorted(out) and all(same.values()),
              f"({sum(same.values())} of {len(saved)} identical)")
        if first_live_ns is not None and not all(same.values()):
            live = [s for s in sorted(saved) if s >= first_live_ns and s in out]
            t0 = live[0]
            for lo, hi in ((0, 0.01), (0, 0.1), (0.1, 0.5), (0.5, 2.0), (2.0, 1e9)):
                rows = [s for s in live if lo <= (s - t0) / 1e9 < hi] if hi > 0.01 else [t0]
                if not rows:
                    continue
                worst = [max(float(np.abs(saved[s][k] - out[s][k]).max()) for s in rows) for k in (3, 4, 5, 6)]
                print(f"  live {lo:g}-{hi:g} s: fit q {worst[0]:.1e}, tracked q {worst[1]:.1e}, "
                      f"v {worst[2]:.1e}, a {worst[3]:.1e}")


if __name__ == "__main__":
    main()
