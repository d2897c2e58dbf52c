"""The design OCP's peer on a second toolchain: scenario H of one subject by OpenSim Moco.

Both sides solve one mathematical problem, the design OCP's `torque_peer` variant (ocp.py
DesignSettings.variant; the suite's H with its MTGs is no stock OpenSim component, and its
node-sum tracking, end-acceleration conditions and jerk term are no stock Moco goal):

- the planar chain of design/planar.py (exo=False), the feet fixed, gravity -z; here each body
  an OpenSim Body with the chain's mass, COM and I_yy, each joint a PinJoint at the chain's
  joint point whose z axis is turned onto (0, sign, 0), so the coordinates are the chain's q;
- the box as a point mass welded at the grip point for the whole motion (the suite side gets
  box_share = 1 at every node: its f_box = -m (a_grip + g) is that point mass's load);
- an ideal CoordinateActuator at every joint, optimal force = residual_torque_ref, so the
  control is the suite's residual u (tau = ref u);
- objective: tracking_rotational * integral |q - q_ref|^2 dt / T (MocoStateTrackingGoal, values
  only) + 0.01 c_a * integral |u|^2 dt / T (MocoControlGoal), both divided by the duration;
- speeds zero at both ends, positions free, duration and grid the reference's (N-1 equal
  intervals), trapezoidal transcription on both sides.

The suite's side runs in a subprocess (`python -m exo_core.peers.moco_design`: the casadi wheel
and opensim's bundled CasADi cannot share a process); it writes as JSON the chain, the reference,
the weights, its solution, and inverse dynamics of planar.dynamics at sample states, which
`MocoChain.inverse_dynamics` must reproduce (the model-level check).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import time

import numpy as np

CONTROL_BOUND = 50.0  # |u| <= 50 (5000 N m): never active, Moco needs finite control bounds
SPEED_BOUND = 50.0  # rad/s, likewise never active


# ----------------------------------------------------------------------------- suite side (casadi)

def suite_side(subject_id: str, nodes: int, samples: int = 4, seed: int = 7) -> dict:
    """The suite's torque_peer H problem solved by ocp.py, with everything the Moco side needs."""
    from exo_core.design.ocp import DesignProblem, DesignSettings
    import casadi as ca

    from exo_core.design.planar import GRAVITY, JOINTS, dynamics, kinematics
    from exo_core.design.reference import lab_reference
    from exo_core.subject import BUILTIN_SUBJECTS

    settings = dataclasses.replace(DesignSettings.load(), variant="torque_peer")
    ref = lab_reference(subject_id, nodes)
    ref = dataclasses.replace(ref, box_share=np.ones_like(ref.box_share))
    problem = DesignProblem(BUILTIN_SUBJECTS[subject_id], "H", ref, settings)
    chain = problem.chain
    rng = np.random.default_rng(seed)
    # inverse dynamics of the chain with the box's point mass at the grip, the suite's forms
    q, qd, qdd = (ca.SX.sym(n, chain.nq) for n in ("q", "qd", "qdd"))
    jg = ca.jacobian(kinematics(chain, q).named("grip"), q)
    box = jg.T @ (ref.box_mass * (jg @ qdd + ca.jacobian(jg @ qd, q) @ qd + ca.vertcat(0.0, GRAVITY)))
    inv = ca.Function("ID_box", [q, qd, qdd], [dynamics(chain).inverse(q, qd, qdd) + box])
    states = [(rng.uniform(-1, 1, chain.nq), rng.uniform(-2, 2, chain.nq), rng.uniform(-5, 5, chain.nq))
              for _ in range(samples)]
    start = time.process_time()
    result = problem.solve()
    return {
        "subject": subject_id, "gravity": GRAVITY, "joints": list(JOINTS),
        "bodies": [{"name": b.name, "parent": b.parent, "joint": b.joint, "sign": b.sign,
                    "joint_point": b.joint_point.tolist(), "mass": b.mass, "com": b.com.tolist(),
                    "inertia_yy": b.inertia_yy} for b in chain.bodies],
        "grip": [chain.points["grip"][0], chain.points["grip"][1].tolist()],
        "box_mass": ref.box_mass, "t": ref.t.tolist(), "q_ref": ref.q.tolist(),
        "tracking_weight": settings.weights["tracking_rotational"],
        "control_weight": 0.01 * settings.weights["c_a"], "torque_ref": settings.residual_torque_ref,
        "inverse_dynamics": [{"q": q.tolist(), "qd": qd.tolist(), "qdd": qdd.tolist(),
                              "tau": np.asarray(inv(q, qd, qdd)).ravel().tolist()} for q, qd, qdd in states],
        "solution": {"success": result.stats.success, "objective": result.stats.objective,
                     "terms": result.objective_terms, "iterations": result.stats.iterations,
                     "cpu_s": time.process_time() - start, "q": result.q.tolist(), "qd": result.qd.tolist(), "qdd": result.qdd.tolist(),
                     "u": (np.column_stack([np.asarray(inv(q, qd, qdd)).ravel() for q, qd, qdd in
                                            zip(result.q, result.qd, result.qdd)]).T
                           / settings.residual_torque_ref).tolist(),
                     "lumbar_moment": np.asarray(result.series["lumbar_moment"]).tolist()},
    }


def run_suite_side(subject_id: str, nodes: int, timeout: float = 600.0) -> dict:
    """`suite_side` in a child Python process (this one may have imported opensim)."""
    out = subprocess.run([sys.executable, "-m", "exo_core.peers.moco_design", "--subject", subject_id,
                          "--nodes", str(nodes)], capture_output=True, text=True, timeout=timeout,
                         env=dict(os.environ))
    if out.returncode != 0:
        raise RuntimeError(f"suite side failed ({out.returncode}): {out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


# ----------------------------------------------------------------------------- Moco side (opensim)

@dataclasses.dataclass
class MocoResult:
    success: bool
    status: str
    objective: float
    t: np.ndarray
    q: np.ndarray  # (N, nq)
    torque: np.ndarray  # (N, nq) actuator torques, N m
    iterations: int
    cpu_s: float

    def lumbar_peak(self, joints: list[str]) -> float:
        return float(np.max(np.abs(self.torque[:, joints.index("lumbar_flexion")])))


class MocoChain:
    """The spec's planar chain as an OpenSim model with one CoordinateActuator per joint."""

    def __init__(self, spec: dict) -> None:
        from exo_core.peers.opensim_peer import import_opensim

        osim = self.osim = import_opensim()
        self.spec = spec
        self.joints = [b["joint"] for b in spec["bodies"]]
        model = osim.Model()
        model.setName(f"planar_{spec['subject']}_moco_peer")
        model.setGravity(osim.Vec3(0.0, 0.0, -float(spec["gravity"])))
        bodies = {"foot": model.getGround()}
        points = {"foot": np.zeros(2)}
        for b in spec["bodies"]:
            jp, com, iyy = np.asarray(b["joint_point"]), np.asarray(b["com"]), float(b["inertia_yy"])
            rel = com - jp
            body = osim.Body(b["name"], float(b["mass"]), osim.Vec3(float(rel[0]), 0.0, float(rel[1])),
                             osim.Inertia(iyy, iyy, iyy))
            model.addBody(body)
            at = jp - points[b["parent"]]
            turn = osim.Vec3(-float(b["sign"]) * np.pi / 2, 0.0, 0.0)  # frame z onto (0, sign, 0)
            joint = osim.PinJoint(b["joint"], bodies[b["parent"]], osim.Vec3(float(at[0]), 0.0, float(at[1])), turn,
                                  body, osim.Vec3(0.0), turn)
            coord = joint.upd_coordinates(0)
            coord.setName(b["joint"])
            coord.setRangeMin(-10.0)
            coord.setRangeMax(10.0)
            model.addJoint(joint)
            bodies[b["name"]], points[b["name"]] = body, jp
            actuator = osim.CoordinateActuator(b["joint"])
            actuator.setName(f"tau_{b['joint']}")
            actuator.setOptimalForce(float(spec["torque_ref"]))
            actuator.setMinControl(-CONTROL_BOUND)
            actuator.setMaxControl(CONTROL_BOUND)
            model.addForce(actuator)
        if spec["box_mass"] > 0:
            on, xz = spec["grip"]
            at = np.asarray(xz) - points[on]
            box = osim.Body("box", float(spec["box_mass"]), osim.Vec3(0.0), osim.Inertia(0.0, 0.0, 0.0))
            model.addBody(box)
            model.addJoint(osim.WeldJoint("box_weld", bodies[on], osim.Vec3(float(at[0]), 0.0, float(at[1])),
                                          osim.Vec3(0.0), box, osim.Vec3(0.0), osim.Vec3(0.0)))
        model.finalizeConnections()
        self.model = model

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray:
        """Generalised forces (N m) in the chain's joint order, as planar.dynamics().inverse."""
        osim, model = self.osim, self.model
        state = model.initSystem()
        coords = model.getCoordinateSet()
        for k, name in enumerate(self.joints):
            coords.get(name).setValue(state, float(q[k]), False)
            coords.get(name).setSpeedValue(state, float(qd[k]))
        model.realizeVelocity(state)
        from exo_core.peers.opensim_id_peer import _u_index

        index = [_u_index(model, state, name) for name in self.joints]
        udot = osim.Vector(state.getNU(), 0.0)
        for k, i in enumerate(index):
            udot.set(i, float(qdd[k]))
        tau = osim.InverseDynamicsSolver(model).solve(state, udot)
        return np.array([tau.get(i) for i in index])

    def solve(self, guess: dict | None = None, max_iterations: int = 1000, tolerance: float = 1e-6) -> MocoResult:
        """Moco's solution from the reference (q_ref, its finite-difference speeds and accelerations,
        zero controls)
        or from `guess` {"q", "qd", "qdd", "u"} ((N, nq) arrays on the grid)."""
        osim, spec = self.osim, self.spec
        t = np.asarray(spec["t"])
        q_ref = np.asarray(spec["q_ref"])
        study = osim.MocoStudy()
        study.setName("design_h_torque_peer")
        problem = study.updProblem()
        problem.setModelAsCopy(self.model)
        problem.setTimeBounds(osim.MocoInitialBounds(float(t[0])), osim.MocoFinalBounds(float(t[-1])))
        for name in self.joints:
            path = f"/jointset/{name}/{name}"
            problem.setStateInfo(f"{path}/value", osim.MocoBounds(-10.0, 10.0))
            problem.setStateInfo(f"{path}/speed", osim.MocoBounds(-SPEED_BOUND, SPEED_BOUND),
                                 osim.MocoInitialBounds(0.0), osim.MocoFinalBounds(0.0))
        table = osim.TimeSeriesTable()
        table.addTableMetaDataString("inDegrees", "no")
        table.setColumnLabels(osim.StdVectorString([f"/jointset/{n}/{n}/value" for n in self.joints]))
        for k in range(t.size):
            table.appendRow(float(t[k]), osim.RowVector([float(v) for v in q_ref[k]]))
        tracking = osim.MocoStateTrackingGoal("tracking", float(spec["tracking_weight"]))
        tracking.setReference(osim.TableProcessor(table))
        tracking.setDivideByDuration(True)
        problem.addGoal(tracking)
        effort = osim.MocoControlGoal("effort", float(spec["control_weight"]))
        effort.setDivideByDuration(True)
        problem.addGoal(effort)
        solver = study.initCasADiSolver()
        solver.set_num_mesh_intervals(t.size - 1)
        solver.set_transcription_scheme("trapezoidal")
        solver.set_multibody_dynamics_mode("implicit")
        solver.set_optim_convergence_tolerance(tolerance)
        solver.set_optim_constraint_tolerance(tolerance)
        solver.set_optim_max_iterations(max_iterations)
        solver.set_parallel(0)
        solver.set_verbosity(0)
        solver.set_optim_ipopt_print_level(0)
        if guess is None:
            qd_ref = np.gradient(q_ref, t, axis=0)
            guess = {"q": q_ref, "qd": qd_ref, "qdd": np.gradient(qd_ref, t, axis=0), "u": np.zeros_like(q_ref)}
        initial = solver.createGuess()
        initial.resampleWithNumTimes(t.size)
        column = lambda a, k: osim.Vector([float(v) for v in a[:, k]])  # noqa: E731
        for k, name in enumerate(self.joints):
            for kind, key in (("value", "q"), ("speed", "qd"), ("accel", "qdd")):
                values = column(np.asarray(guess[key]), k)
                if kind == "accel":
                    initial.setDerivative(f"/jointset/{name}/{name}/accel", values)
                else:
                    initial.setState(f"/jointset/{name}/{name}/{kind}", values)
            initial.setControl(f"/forceset/tau_{name}", column(np.asarray(guess["u"]), k))
        solver.setGuess(initial)
        start = time.process_time()
        solution = study.solve()
        cpu = time.process_time() - start
        success = solution.success()
        if not success:
            solution.unseal()
        times = np.array([solution.getTimeMat()]).ravel()
        q = np.column_stack([np.array(solution.getStateMat(f"/jointset/{n}/{n}/value")).ravel() for n in self.joints])
        u = np.column_stack([np.array(solution.getControlMat(f"/forceset/tau_{n}")).ravel() for n in self.joints])
        return MocoResult(bool(success), solution.getStatus(), float(solution.getObjective()), times, q,
                          u * float(spec["torque_ref"]), int(solution.getNumIterations()), cpu)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="the suite's side of the Moco design peer, as JSON on stdout")
    parser.add_argument("--subject", default="S3")
    parser.add_argument("--nodes", type=int, default=21)
    args = parser.parse_args(argv)
    print(json.dumps(suite_side(args.subject, args.nodes)))


if __name__ == "__main__":
    main()
