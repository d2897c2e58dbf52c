"""Peer of the design OCP: the human-alone scenario H of one subject by a second transcription
(separated Hermite-Simpson collocation on 40 intervals with their midpoints, Simpson quadrature, against
the trapezoidal one on the same 81 points) agrees with the
trapezoidal one on the objective within 2 % and on the lumbar peak within 5 % (issue 14 item 5).
S3: a subject the other design tests do not use."""

import numpy as np
import pytest

from exo_core.design.ocp import DesignProblem, DesignSetupError
from exo_core.design.reference import lab_reference
from exo_core.subject import BUILTIN_SUBJECTS

pytestmark = pytest.mark.slow


def test_hermite_simpson_agrees_with_trapezoidal_on_h():
    subject = BUILTIN_SUBJECTS["S3"]
    trap = DesignProblem(subject, "H", lab_reference("S3", 81)).solve()
    hs = DesignProblem(subject, "H", lab_reference("S3", 81), transcription="hermite_simpson").solve()
    assert trap.stats.success and hs.stats.success
    assert hs.stats.objective == pytest.approx(trap.stats.objective, rel=0.02)
    peak = lambda r: np.max(np.abs(r.series["lumbar_moment"]))  # noqa: E731
    assert peak(hs) == pytest.approx(peak(trap), rel=0.05)


def test_hermite_simpson_needs_midpoints():
    with pytest.raises(DesignSetupError, match="odd"):
        DesignProblem(BUILTIN_SUBJECTS["S3"], "H", lab_reference("S3", 40), transcription="hermite_simpson")
