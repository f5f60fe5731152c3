"""Parameter validation: ranges, types, unknown names, the scenario file and overrides."""
import pytest

from chassis_lab.config import Scenario, load_vehicle, read_params_file
from chassis_lab.core.params import ParameterError
from chassis_lab.core.scenario import PLANT_PARAMS, dt_ns, substeps
from chassis_lab.core.params import validate
from conftest import SCENARIOS

BUMP = SCENARIOS / 'bump_80kmh.yaml'


def test_scenario_reads_as_a_ros_parameter_file():
    sections = read_params_file(BUMP)
    assert sections['plant_node']['road.bump.height'] == 0.1
    s = Scenario(BUMP)
    assert s.plant['speed'] == pytest.approx(80 / 3.6)
    assert s.plant['road.bump.start'] / s.plant['speed'] == pytest.approx(11.07, abs=0.005)


@pytest.mark.parametrize('override, words', [
    ('speed=-1', ["'speed'", '[0, 100] m/s']),
    ('dt=0', ["'dt'"]),
    ('road.type=gravel', ["'road.type'", "'flat', 'bump', 'iso8608'"]),
    ('duration=abc', ["'duration'"]),
    ('road.iso8608.seed=1.5', ["'road.iso8608.seed'"]),
    ('colour=red', ['unknown parameter', 'colour']),
])
def test_bad_plant_parameters_are_refused_by_name(override, words):
    with pytest.raises(ParameterError) as e:
        Scenario(BUMP, [override])
    for w in words:
        assert w in str(e.value)


def test_integers_are_accepted_for_floats():
    assert Scenario(BUMP, ['duration=3']).plant['duration'] == 3.0


def test_dt_must_be_whole_nanoseconds_and_divide_the_control_period():
    values = validate(PLANT_PARAMS, {'dt': 1.5e-9 * 10000 + 0.3e-9}, 'plant_node')
    with pytest.raises(ParameterError, match='nanoseconds'):
        dt_ns(values)
    with pytest.raises(ParameterError, match='whole multiple'):
        substeps(validate(PLANT_PARAMS, {'dt': 0.0003, 'realtime_rate': 1000.0}, 'plant_node'))
    assert substeps(validate(PLANT_PARAMS, {'dt': 0.0005, 'realtime_rate': 500.0}, 'plant_node')) == 4


def test_unknown_vehicle_lists_the_known_ones():
    with pytest.raises(ParameterError, match='physical, thesis'):
        load_vehicle('limousine')


def test_controller_node_overrides_are_routed_to_the_node():
    s = Scenario(BUMP, ['suspension_lqr_node:lqr.w_q2=0.3', 'duration=2'])
    assert s.node_values('suspension_lqr_node')['lqr.w_q2'] == 0.3
    assert s.node_values('suspension_lqr_node')['vehicle'] == 'thesis'   # the plant's
    assert s.plant['duration'] == 2.0
