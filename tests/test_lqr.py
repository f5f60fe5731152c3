"""LQR design: closed-form scalar cases, the Riccati equation, stability, symmetry, refusals."""
import math

import numpy as np
import pytest

from chassis_lab.core import ride
from chassis_lab.core.params import ParameterError, validate
from chassis_lab.core.statefbk import LQR_PARAMS, DesignError, design_ride_lqr, lqr, thesis_cost

THESIS_WEIGHTS = validate(LQR_PARAMS, {}, 'test')


def test_scalar_lqr_matches_closed_form():
    a, b, q, r = 1.5, 2.0, 3.0, 0.5
    S = r * (a + math.sqrt(a * a + b * b * q / r)) / (b * b)
    res = lqr([[a]], [[b]], [[q]], [[r]])
    assert res.S[0, 0] == pytest.approx(S, rel=1e-12)
    assert res.K[0, 0] == pytest.approx(b * S / r, rel=1e-12)
    assert res.poles[0].real < 0


def test_scalar_lqr_with_cross_term_matches_closed_form():
    """x'Qx + 2x'Nu + u'Ru is the plain problem for a - bn/r and q - n²/r, with K = (bS + n)/r."""
    a, b, q, r, n = -0.4, 1.0, 2.0, 1.0, 0.7
    a_t, q_t = a - b * n / r, q - n * n / r
    S = r * (a_t + math.sqrt(a_t ** 2 + b * b * q_t / r)) / (b * b)
    res = lqr([[a]], [[b]], [[q]], [[r]], [[n]])
    assert res.S[0, 0] == pytest.approx(S, rel=1e-12)
    assert res.K[0, 0] == pytest.approx((b * S + n) / r, rel=1e-12)


@pytest.mark.parametrize('vehicle', ['thesis', 'physical'])
def test_ride_lqr_solves_the_riccati_equation_and_stabilises(vehicle, request):
    model = ride.ride_model(request.getfixturevalue(vehicle))
    res = design_ride_lqr(model, THESIS_WEIGHTS)
    A, B, S, Q, R, N = model.A, model.B, res.S, res.Q, res.R, res.N
    residual = A.T @ S + S @ A - (S @ B + N) @ np.linalg.solve(R, B.T @ S + N.T) + Q
    assert np.abs(residual).max() < 1e-9 * np.abs(S).max() * np.abs(A).max()
    np.testing.assert_allclose(res.K, np.linalg.solve(R, B.T @ S + N.T), rtol=1e-12)
    assert res.poles.real.max() < 0
    assert res.K.shape == (4, 14)


def test_ride_lqr_is_left_right_symmetric(thesis_model):
    """Mirroring the car (y → −y): roll changes sign, left and right corners swap; K is unchanged."""
    K = design_ride_lqr(thesis_model, THESIS_WEIGHTS).K
    swap = np.array([[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1], [0, 0, 1, 0]], float)
    dof = np.block([[np.diag([1.0, -1.0, 1.0]), np.zeros((3, 4))], [np.zeros((4, 3)), swap]])
    mirror = np.kron(np.eye(2), dof)
    np.testing.assert_allclose(swap @ K @ mirror, K, rtol=1e-8, atol=1e-6 * np.abs(K).max())


def test_thesis_cost_has_the_acceleration_cross_term(thesis_model):
    Q, R, N = thesis_cost(thesis_model, THESIS_WEIGHTS)
    A8, B8 = thesis_model.A[7:10], thesis_model.B[7:10]
    q2 = 0.2 / math.sqrt(6)
    np.testing.assert_allclose(N, q2 * A8.T @ B8, rtol=1e-12)
    np.testing.assert_allclose(R, q2 * B8.T @ B8 + 5e-6 / math.sqrt(200) * np.eye(4), rtol=1e-12)
    assert Q[0, 0] == pytest.approx(q2 * A8[:, 0] @ A8[:, 0] + (1 - 0.2 - 5e-6) / math.sqrt(0.2))


def test_extra_weights_enter_the_cost(thesis_model):
    base = thesis_cost(thesis_model, THESIS_WEIGHTS)[0]
    more = thesis_cost(thesis_model, {**THESIS_WEIGHTS, 'lqr.q_travel': 10.0, 'lqr.q_tyre': 5.0})[0]
    assert (more - base)[3, 3] == pytest.approx(10.0 + 5.0)           # hub fl: travel and tyre
    assert np.allclose((more - base)[7:, 7:], 0.0)                    # rates untouched


def test_zero_force_weight_is_refused(thesis_model):
    with pytest.raises(DesignError, match='R must be positive definite'):
        design_ride_lqr(thesis_model, {**THESIS_WEIGHTS, 'lqr.w_r1': 0.0})


def test_weights_summing_over_one_are_refused(thesis_model):
    with pytest.raises(DesignError, match='w_q1'):
        design_ride_lqr(thesis_model, {**THESIS_WEIGHTS, 'lqr.w_q2': 1.5})


def test_negative_weight_is_refused_by_the_schema():
    with pytest.raises(ParameterError, match="'lqr.w_q2'"):
        validate(LQR_PARAMS, {'lqr.w_q2': -0.1}, 'suspension_lqr_node')


def test_unstabilisable_and_undetectable_systems_are_refused():
    with pytest.raises(DesignError, match='stabilisable'):
        lqr([[1.0, 0.0], [0.0, -1.0]], [[0.0], [1.0]], np.eye(2), [[1.0]])
    with pytest.raises(DesignError, match='detectable'):
        lqr([[1.0, 0.0], [0.0, -1.0]], [[1.0], [1.0]], np.diag([0.0, 1.0]), [[1.0]])
    with pytest.raises(DesignError, match='semidefinite'):
        lqr([[-1.0]], [[1.0]], [[1.0]], [[1.0]], [[2.0]])
