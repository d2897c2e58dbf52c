"""Carbon fibre beam, seed 001 eqs. (9)-(17) and Table 2."""

import numpy as np
import pytest

from exo_core.config import load
from exo_core.devices import beam as bm

RIGHT = np.pi / 2  # Table 2's load direction, alpha = 90 deg


@pytest.fixture(scope="module")
def params() -> bm.BeamParameters:
    return bm.BeamParameters.prototype()


@pytest.fixture(scope="module")
def table2(params):
    return {s.order: s for s in bm.force_deviation(range(3, 10), params)}


def test_elastica_end_satisfies_the_closed_form_first_integral(params):
    # alpha = 90 deg: EI/2 phi'^2 = F (sin phi_L - sin phi) gives x(L) = sqrt(2 EI sin phi_L / F),
    # an exact identity the solver never imposes directly.
    for l_x, l_y in [(0.35, 0.1), (0.3, 0.2), (0.257, 0.306)]:
        s = bm.solve_elastica(l_x, l_y, RIGHT, params)
        assert s.converged
        x_end = np.sqrt(2 * params.bending_stiffness * np.sin(s.tip_angle) / s.force)
        assert x_end == pytest.approx(l_x, rel=1e-6)
        assert s.length > np.hypot(l_x, l_y)  # a bent beam is longer than its chord


def test_elastica_tends_to_the_linear_model_for_small_deflection(params):
    l_x, l_y = 0.4, 0.002
    s = bm.solve_elastica(l_x, l_y, RIGHT, params)
    linear = 3 * params.bending_stiffness * l_y / l_x**3
    assert s.force == pytest.approx(linear, rel=1e-3)


def test_order_three_is_the_linear_model_with_one_sixth(params):
    # Eq. (17) as printed has 1/3; the N = 3 system forces P''(L_x) = 0, i.e. 1/6.
    l_x, l_y = 0.3, 0.15
    s = bm.solve_polynomial(l_x, l_y, RIGHT, params, order=3)
    q = 3 * l_y / l_x**3
    assert s.force == pytest.approx(q * params.bending_stiffness, rel=1e-10)
    np.testing.assert_allclose(s.coefficients, [q * l_x / 2, -q / 6], rtol=1e-10)


def test_polynomial_of_order_eight_matches_the_elastica_at_a_general_angle(params):
    alpha = np.deg2rad(70)
    exact = bm.solve_elastica(0.3, 0.1, alpha, params)
    approx = bm.solve_polynomial(0.3, 0.1, alpha, params, order=8)
    assert approx.converged and exact.converged
    assert approx.force == pytest.approx(exact.force, rel=1e-3)
    assert approx.length == pytest.approx(exact.length, rel=1e-5)
    assert approx.base_torque == pytest.approx(exact.base_torque, rel=1e-3)
    # The end tangent sets the direction of the connector's load in the lift (lift_exo.py).
    assert approx.tip_angle == pytest.approx(exact.tip_angle, rel=1e-3)


def test_base_torque_is_the_moment_of_eq9_at_the_clamp(params):
    s = bm.solve_polynomial(0.3, 0.2, RIGHT, params, order=8)
    assert s.base_torque == pytest.approx(s.force * 0.3, rel=1e-12)  # sin(90) L_x
    assert bm.support_torque(s, params) == pytest.approx(3 * s.base_torque)


def test_table2_deviation_falls_monotonically_from_n3_to_n8(table2):
    means = [table2[n].mean for n in range(3, 9)]
    assert all(a > b for a, b in zip(means, means[1:])), means
    assert all(s.all_converged for s in table2.values())


def test_table2_endpoints_match_the_paper(table2):
    paper = load("spinal_exo")["beam"]["table2_paper"]
    # N = 3: 10.3 [14.2] N; ours 10.3 [14.3] with EI fitted to this one number, so the std and
    # every other order are predictions. Tolerances: 5 % at N = 3, the paper's rounding at N = 8.
    assert table2[3].mean == pytest.approx(paper["mean"][0], rel=0.05)
    assert table2[3].std == pytest.approx(paper["std"][0], rel=0.05)
    assert table2[8].mean == pytest.approx(paper["mean"][5], abs=0.005)
    assert table2[8].std == pytest.approx(paper["std"][5], abs=0.005)
    for n, m in zip(paper["orders"], paper["mean"]):  # the whole row within a factor 1.3
        assert 1 / 1.3 < table2[n].mean / m < 1.3, (n, table2[n].mean, m)


def test_a_failed_newton_is_reported_not_raised(params):
    s = bm.solve_polynomial(0.257, 0.306, RIGHT, params, order=8, max_iter=1)
    assert not s.converged and s.iterations == 1


@pytest.mark.parametrize("l_x, alpha", [(0.0, RIGHT), (-0.1, RIGHT), (0.3, 0.0), (np.nan, RIGHT)])
def test_unsolvable_inputs_raise_a_typed_error(params, l_x, alpha):
    with pytest.raises(bm.BeamInputError) as err:
        bm.solve_polynomial(l_x, 0.1, alpha, params)
    assert err.value.alpha == alpha


def test_end_position_from_the_connector_deflection_is_the_table2_sweep():
    l_x, l_y = bm.table2_end_positions()
    for k in (0, 25, 50):
        assert bm.end_position(0.4, np.deg2rad(k)) == pytest.approx((l_x[k], l_y[k]), abs=1e-15)
