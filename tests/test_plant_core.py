"""The fixed-step ride plant: rest, decay, bump response, saturation, divergence, and the
offline runner."""
import numpy as np
import pytest

from chassis_lab.config import Scenario
from chassis_lab.core import simulate
from chassis_lab.core.plant import DivergenceError
from chassis_lab.core.scenario import build_plant
from conftest import SCENARIOS

BUMP = SCENARIOS / 'bump_80kmh.yaml'


def plant_for(*overrides):
    s = Scenario(BUMP, overrides)
    return build_plant(s.plant, s.vehicle)


def test_flat_road_zero_force_stays_at_rest():
    snaps = simulate.run(plant_for('road.type=flat', 'duration=1.0'))
    assert len(snaps) == 1001
    assert all(np.all(s.x == 0.0) for s in snaps)


def test_free_response_decays():
    plant = plant_for('road.type=flat', 'duration=10.0')
    plant.x[0] = 0.05                          # body 5 cm up
    plant.x[3:7] = 0.01
    for _ in range(plant.steps):
        plant.step(np.zeros(4))
    assert np.max(np.abs(plant.x)) < 1e-4 * 0.05


def test_bump_response_is_finite_and_settles():
    snaps = simulate.run(plant_for('duration=16.0'))
    x = np.array([s.x for s in snaps])
    assert np.all(np.isfinite(x))
    t = np.array([s.t for s in snaps])
    hit = 246.0 / (80 / 3.6)
    assert np.all(x[t < hit - 0.001] == 0.0)                     # nothing before the bump
    assert np.max(np.abs(x[:, 0])) > 0.02                         # the bump moves the body
    settled = np.abs(x[t > hit + 4.0])                            # 4 s after the front hit
    assert np.max(settled[:, :7]) < 0.01 * np.max(np.abs(x[:, :7]))
    assert np.max(settled[:, 7:]) < 0.01 * np.max(np.abs(x[:, 7:]))


def test_stamps_are_exact_multiples_of_dt():
    snaps = simulate.run(plant_for('duration=0.05', 'dt=0.0005'))
    assert [s.stamp_ns for s in snaps] == [k * 500_000 for k in range(101)]


def test_commands_are_saturated_and_counted():
    plant = plant_for('force_limit=1000')
    plant.step(np.array([5000.0, -5000.0, 10.0, 0.0]))
    np.testing.assert_array_equal(plant.snapshot().u, [1000.0, -1000.0, 10.0, 0.0])
    assert plant.saturated == 2


def test_divergence_stops_the_plant():
    plant = plant_for('bound.displacement=0.001', 'force_limit=1e6')
    with pytest.raises(DivergenceError, match='heave'):
        for _ in range(100):
            plant.step(np.full(4, 1e6))
