"""The normal loads a controller estimates: the steady load transfer balances the inertial
moments in closed form, a handling car has none, and on the full car in a settled turn the
estimate is the plant's own tyre loads."""
import numpy as np
import pytest

from chassis_lab.config import Scenario, load_vehicle
from chassis_lab.core import handling as hm
from chassis_lab.core import loads
from chassis_lab.tools.offline import run_offline
from conftest import SCENARIOS


def test_the_transfer_balances_the_inertial_moments():
    """Σ ΔF_z = 0; the roll moment of the right-left transfer and the pitch moment of the
    rear-front one are (m_s h_cg + 2 (m_uf + m_ur) R_w) a, the inertial moment of the sprung
    mass at its CG and of the wheels at their centres."""
    v = load_vehicle('limousine')
    G, r = loads.transfer_gain(v), v.ride
    np.testing.assert_allclose(G.sum(axis=0), 0.0, atol=1e-9)
    moment = r.m_s * v.coupling.h_cg + 2.0 * (r.m_uf + r.m_ur) * v.handling.R_w
    roll = r.t_f * (G[1, 1] - G[0, 1]) + r.t_r * (G[3, 1] - G[2, 1])
    pitch = r.l_r * (G[2, 0] + G[3, 0]) - r.l_f * (G[0, 0] + G[1, 0])
    assert roll == pytest.approx(moment, rel=1e-9)
    assert pitch == pytest.approx(moment, rel=1e-9)
    # a left turn loads the right wheels, accelerating loads the rear ones
    assert G[1, 1] > 0 > G[0, 1] and G[3, 1] > 0 > G[2, 1] and G[2, 0] > 0 > G[0, 0]


def test_a_handling_car_or_static_loads_have_no_transfer():
    for model in (loads.load_model(load_vehicle('dyc_thesis')),
                  loads.load_model(load_vehicle('limousine'), 'static')):
        assert not model.gain.any()
    model = loads.load_model(load_vehicle('dyc_thesis'))
    np.testing.assert_array_equal(model.static, hm.static_loads(load_vehicle('dyc_thesis').handling))
    with pytest.raises(ValueError, match='loads must be one of'):
        loads.load_model(load_vehicle('limousine'), 'measured')


def test_the_estimate_is_the_full_cars_loads_in_a_settled_turn():
    """Passive full car, flat road, 3 s into the J-turn's held steering: the estimate from the
    measured velocities is within 1 % of each tyre's load, the static loads 10 % off or more."""
    scenario = Scenario(SCENARIOS / 'j_turn_25ms.yaml', [
        'model=full', 'vehicle=limousine', 'chassis_lab:controllers=none', 'duration=3.5',
        'handling.combined_slip=ellipse'])
    _, snaps = run_offline(scenario)
    model = loads.load_model(scenario.vehicle)
    prev, snap = snaps[-2], snaps[-1]
    a_x, a_y = loads.accelerations(prev.h[hm.VX], prev.h[hm.VY], snap.h[hm.VX], snap.h[hm.VY],
                                   snap.h[hm.YAW_RATE], snap.t - prev.t)
    estimate = np.empty(4)
    loads.estimated_loads(model.static, model.gain, a_x, a_y, estimate)
    assert a_y > 5.0
    np.testing.assert_allclose(estimate, snap.tyre_load, rtol=0.01)
    assert np.max(np.abs(model.static / snap.tyre_load - 1.0)) > 0.10
