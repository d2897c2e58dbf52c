"""The kinematic_fitter node's work per marker frame, without ROS: CPU time (time.process_time).

Runs what the node runs for each /mocap/markers message of a recording (decode, validate,
FitSession.push, the three outputs' CDR encoding) and prints the CPU per frame and of the
calibration burst (the push that calibrates and fits the buffered static trial: every live
frame after the window waits for it). `--save F` pickles every output's bytes, `--compare F`
says whether they are identical to a saved run (an optimisation must keep them so).

    python tools/fit_burst_cpu.py [--recording bags/chair_comfort.mcap] [--save F] [--compare F]
"""

from __future__ import annotations

import argparse
import pickle
import time

from exo_core.kinematics.fit_session import SessionSettings, output_poses
from exo_core.kinematics.fitted_state import pack_pose_state
from exo_msgs_py import topics
from exo_msgs_py.cdr_writer import joint_state_to_cdr
from exo_msgs_py.marker_cdr import markers_from_cdr, markers_to_cdr
from exo_msgs_py.mcap_io import BagReader
from exo_msgs_py.validate import validate_markers
from exo_nodes.kinematic_fitter import session_for


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recording", default="bags/chair_comfort.mcap")
    parser.add_argument("--save")
    parser.add_argument("--compare")
    args = parser.parse_args()
    reader = BagReader(args.recording)
    frames = [m.data for m in reader.messages([topics.MARKERS])]
    human, session = session_for(reader.info, SessionSettings.load())
    out, total, burst = [], 0.0, 0.0
    for data in frames:
        start = time.process_time()
        checked = validate_markers(topics.MARKERS, markers_from_cdr(bytes(data)))
        outputs = session.push(checked.stamp_ns, checked.value.labels, checked.value.positions)
        for o in outputs:
            angles = [float(o.q[human.idx_q[n]]) for n in human.joint_names]
            rates = [float(o.v[human.idx_v[n]]) for n in human.joint_names]
            names, values, velocities = pack_pose_state(output_poses(o), o.v[:6],
                                                        dict(zip(human.joint_names, zip(angles, rates))))
            out.append((o.stamp_ns, joint_state_to_cdr(human.joint_names, angles, rates, stamp_ns=o.stamp_ns),
                        markers_to_cdr(list(o.result.labels), o.result.virtual, o.stamp_ns),
                        joint_state_to_cdr(names, values, velocities, stamp_ns=o.stamp_ns)))
        spent = time.process_time() - start
        total += spent
        if len(outputs) > 1:
            burst = spent
    print(f"{len(frames)} frames, {len(out)} outputs: {1e3 * total / len(frames):.3f} ms CPU a frame; "
          f"calibration burst {1e3 * burst:.1f} ms CPU; refinements {session.refinements}")
    if args.save:
        with open(args.save, "wb") as f:
            pickle.dump(out, f)
    if args.compare:
        with open(args.compare, "rb") as f:
            print("outputs identical to", args.compare, ":", pickle.load(f) == out)


if __name__ == "__main__":
    main()
