"""Seed 001's design study on one subject at a coarse grid (the S1-S5 study is `exo design`).

Reproduces the findings of seed 001 section 5 that do not depend on its exact numbers:
PO > DC > O on the lumbar (CLBL, PLBL) and hip reductions and on the peak lumbar-extension
activation reduction; DC's pelvis contact moment range narrower than PO's and O's; the pelvis
normal-force limit of Table 4 reached in PO and DC. Plus the solution's own health: converged,
equations of motion met, tracking within seed 001's 0.15-0.61 deg order.
"""

import numpy as np
import pytest

from exo_core.design.ocp import SCENARIOS, DesignProblem, DesignSetupError
from exo_core.design.reference import lab_reference
from exo_core.design.study import run_study
from exo_core.subject import BUILTIN_SUBJECTS

pytestmark = pytest.mark.slow
NODES = 41


@pytest.fixture(scope="module")
def study():
    return run_study("S1", SCENARIOS, nodes=NODES)


def test_every_scenario_converges_and_meets_its_constraints(study):
    for sc, res in study.results.items():
        assert res.stats.success, (sc, res.stats.status)
        assert res.violations["equations_of_motion_Nm"] < 1e-4, sc
        assert all(v < 1e-4 for v in res.violations.values()), (sc, res.violations)
        assert res.tracking_error_deg < 0.6, (sc, res.tracking_error_deg)


@pytest.mark.parametrize("measure", ["clbl", "plbl", "hip", "lumbar_extension_activation"])
def test_reductions_order_po_dc_o(study, measure):
    m = {sc: study.measures[sc][measure] for sc in ("O", "PO", "DC")}
    assert m["PO"] > m["DC"] > m["O"] > 0.0, m


def test_dc_pelvis_moment_range_is_the_narrowest(study):
    width = {sc: np.ptp(study.results[sc].series["pelvis_moment"]) for sc in ("O", "PO", "DC")}
    assert width["DC"] < width["PO"] and width["DC"] < width["O"], width


def test_pelvis_normal_limit_is_reached_in_po_and_dc_only(study):
    assert study.interfaces["PO"]["pelvis_normal_at_limit"] and study.interfaces["DC"]["pelvis_normal_at_limit"]
    assert not study.interfaces["O"]["pelvis_normal_at_limit"]


def test_optimised_design_stays_in_bounds_and_fabricable(study):
    from exo_core.devices.passive_hip import PassiveHipParameters, check_fabricable

    for sc in ("PO", "DC"):
        res = study.results[sc]
        for name, (lo, hi) in res.bounds.items():
            assert lo - 1e-9 <= res.design[name] <= hi + 1e-9, (sc, name)
        p = PassiveHipParameters.prototype().with_(pretension=res.design["pretension"], lever_arm=res.design["lever_arm"],
                                                   roller_distance=res.design["roller_distance"],
                                                   profile_radius=res.design["profile_radius"])
        check_fabricable(p, study.settings.alpha_max)  # raises UnfabricableProfile otherwise


def test_unknown_scenario_is_a_clear_error():
    with pytest.raises(DesignSetupError, match="scenario"):
        DesignProblem(BUILTIN_SUBJECTS["S1"], "XX", lab_reference("S1", 11))
