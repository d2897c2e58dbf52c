"""The fitter on recordings made elsewhere (issue 10 item 8): lab variants whose pelvis and leg
braces slide on the skin in a fixed direction with the hip and knee (exo_core.lab.variants), on
seeds and subjects that no fitting setting was chosen on. Bar: every joint's median error within
1 deg in quiet sitting and standing (the calibration window), the sagittal hip, knee, ankle and
lumbar angles within 0.3 deg standing (what the issue measured on the other lab's recordings),
and the project's own lab held to the same bars.

With the pelvis brace's earlier position weight (config/fitting.yaml, 4; now 0.2) this test
fails: skin_lag_pelvis comfort 61 S3 worst joint 3.19 deg seated, pelvis_bulge low 62 S5 2.47
(lumbar flexion 2.26); with 0.2 they are within the bars (pelvis_bulge worst 0.56). Measured with
`EXO_CONFIG_DIR=<config with pelvis 4> exo fit-bias --variant NAME CONDITION:SEED:SUBJECT`.
"""

from __future__ import annotations

import pytest

from exo_core.lab.variants import variant_settings
from exo_core.studies.fit_bias import SAGITTAL_JOINTS, joint_bias, lab_trial
from exo_nodes.recordings import MarkerRecording, fit_markers

pytestmark = [pytest.mark.slow]

CASES = {  # variant, condition, seed, subject: none of these seeds is used by the fitter's settings
    "skin_lag_pelvis": ("skin_lag_pelvis", "comfort", 61, "S3"),
    "pelvis_bulge": ("pelvis_bulge", "low", 62, "S5"),  # a variant the settings never saw
    "lab": (None, "high", 63, "S2"),
}


@pytest.fixture(scope="module", params=sorted(CASES))
def bias(request):
    variant, condition, seed, subject = CASES[request.param]
    trial = lab_trial(condition, seed, subject, variant_settings(variant) if variant else None)
    human, _recording, fit = fit_markers(MarkerRecording(trial.info, trial.frames))
    return request.param, joint_bias(trial, human, fit)


def test_every_joint_within_one_degree_seated_and_standing_unharmed(bias):
    name, rows = bias
    for window in ("quiet", "standing"):
        over = {j: round(v, 2) for j, v in rows[window].items() if abs(v) > 1.0}
        assert not over, (name, window, over)
    standing = {j: round(rows["standing"][j], 2) for j in SAGITTAL_JOINTS if abs(rows["standing"][j]) > 0.3}
    assert not standing, (name, standing)
