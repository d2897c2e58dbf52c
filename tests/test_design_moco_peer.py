"""The design OCP's peer on a second toolchain (issue 14 item 5, exo_core/peers/moco_design.py):
scenario H of S3 in the form both toolchains express exactly (ocp.py variant "torque_peer"),
21 points, trapezoidal. The suite's side (casadi wheel) runs in a child process: opensim's
bundled CasADi cannot share one with it. (1) The OpenSim model of the planar chain (+ the box as a
point mass at the grip) has planar.dynamics' inverse dynamics to 1e-9 relative, and a 5 % error
in one segment's mass is seen; (2) Moco (MocoCasADiSolver) started at the suite's optimum
converges there: objective within 2 % and lumbar peak within 5 % (the issue's bars), and
tighter. Moco from the reference alone does not converge within a test's time here
(docs/design.md, "Moco peer")."""

import copy
import importlib.util

import numpy as np
import pytest

if importlib.util.find_spec("opensim") is None:
    pytest.skip("opensim is not installed", allow_module_level=True)

from exo_core.peers.moco_design import MocoChain, run_suite_side  # noqa: E402

pytestmark = pytest.mark.slow

SUBJECT, NODES = "S3", 21


@pytest.fixture(scope="module")
def suite():
    return run_suite_side(SUBJECT, NODES)


def _id_error(spec) -> float:
    chain = MocoChain(spec)
    worst = 0.0
    for sample in spec["inverse_dynamics"]:
        tau = chain.inverse_dynamics(sample["q"], sample["qd"], sample["qdd"])
        ref = np.asarray(sample["tau"])
        worst = max(worst, float(np.max(np.abs(tau - ref)) / np.max(np.abs(ref))))
    return worst


def test_moco_model_inverse_dynamics_equals_planar_chain(suite):
    assert suite["solution"]["success"]
    assert _id_error(suite) < 1e-9
    wrong = copy.deepcopy(suite)
    trunk = next(b for b in wrong["bodies"] if b["name"] == "trunk_mid")
    trunk["mass"] *= 1.05
    assert _id_error(wrong) > 1e-3


def test_moco_solves_the_suites_h_problem_alike(suite):
    """Moco started at the suite's optimum (q, qd, qdd, u) converges on its own transcription and
    derivatives; the issue's bars, and the agreement one problem warrants (1e-4: a +5 % trunk_mid
    mass moves Moco's objective by 0.85 %, within the 2 % bar; measured once by hand)."""
    ours = suite["solution"]
    moco = MocoChain(suite).solve(guess=ours)
    assert moco.success, moco.status
    assert moco.objective == pytest.approx(ours["objective"], rel=0.02)
    assert moco.objective == pytest.approx(ours["objective"], rel=1e-4)
    peak = float(np.max(np.abs(ours["lumbar_moment"])))
    assert moco.lumbar_peak(suite["joints"]) == pytest.approx(peak, rel=0.05)
    assert moco.lumbar_peak(suite["joints"]) == pytest.approx(peak, rel=1e-3)
