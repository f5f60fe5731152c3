"""The plant's parameters (one schema for plant_node and the offline runner) and how a validated
set of them becomes a road and a plant."""
from .controllers import FORCE_LIMIT_PARAM, SUSPENSION_TOPIC, VEHICLE_PARAM
from .params import Param, ParameterError, comma_list
from .plant import RidePlant
from .ride import ride_model
from . import road as roads

PLANT_NODE = 'plant_node'

PLANT_PARAMS = (
    # scenario physics
    VEHICLE_PARAM,
    Param('speed', 80.0 / 3.6, 'constant forward speed', 'm/s', 0.0, 100.0),
    Param('duration', 30.0, 'simulated time', 's', 0.0, 3600.0, lo_open=True),
    Param('dt', 0.001, 'fixed integration step (an integer number of ns)', 's', 1e-5, 0.05),
    FORCE_LIMIT_PARAM,
    Param('bound.displacement', 1.0, 'a heave beyond this ends the run as diverged', 'm', 0.0, 100.0,
          lo_open=True),
    Param('bound.angle', 0.5, 'a roll or pitch beyond this ends the run as diverged', 'rad', 0.0,
          3.2, lo_open=True),
    Param('road.type', 'bump', 'road profile', choices=('flat', 'bump', 'iso8608')),
    Param('road.mu', 1.0, 'tyre-road friction coefficient', '', 0.0, 2.0),
    Param('road.bump.height', 0.1, 'bump height (negative: a pothole)', 'm', -0.5, 0.5),
    Param('road.bump.ramp', 0.5, 'length of each ramp', 'm', 0.0, 100.0),
    Param('road.bump.plateau', 1.0, 'length of the flat top', 'm', 0.0, 100.0),
    Param('road.bump.start', 246.0, 'distance from the start to the foot of the first ramp', 'm',
          0.0, 1e6),
    Param('road.bump.tracks', 'both', 'which wheel tracks the bump spans',
          choices=('both', 'left', 'right')),
    Param('road.iso8608.class', 'C', 'ISO 8608 road class', choices=tuple('ABCDEFGH')),
    Param('road.iso8608.seed', 1, 'random seed of the road (same seed, same road)', '', 0, 2**31),
    Param('road.iso8608.spacing', 0.05, 'sample spacing of the road profile', 'm', 0.001, 1.0),
    # node behaviour
    Param('mode', 'lockstep', 'lockstep: wait for every required command each step; realtime: '
          'fixed-rate timer with zero-order hold', choices=('lockstep', 'realtime')),
    Param('required_commands', '', 'comma-separated command topics the plant waits for (lockstep) '
          'or holds (realtime); empty: passive plant'),
    Param('min_state_subscribers', 0, 'lockstep starts once this many subscribers see vehicle/state',
          '', 0, 100),
    Param('state_subscribers', '', 'comma-separated node names that must subscribe to vehicle/state '
          'before the start'),
    Param('recorders', '', 'comma-separated node names that must subscribe to every topic this '
          'node publishes before the start'),
    Param('startup_timeout', 30.0, 'give up when the graph is not complete after this long', 's',
          0.0, 3600.0, lo_open=True),
    Param('lockstep_timeout', 10.0, 'end the run when a required command is this late', 's', 0.0,
          3600.0, lo_open=True),
    Param('lockstep_resend', 0.5, 're-publish the waiting state after this long (lost first '
          'message, restarted controller)', 's', 0.0, 3600.0, lo_open=True),
    Param('realtime_rate', 1000.0, 'control rate in realtime mode', 'Hz', 1.0, 10000.0),
    Param('command_timeout', 0.05, 'realtime: a command older than this (simulation time) is '
          'absent and the actuator passive; 0 disables', 's', 0.0, 3600.0),
    Param('display_rate', 100.0, 'rate of vehicle/odom, imu, suspension, road', 'Hz', 0.0, 10000.0),
    Param('diagnostics_rate', 1.0, 'rate of diagnostics', 'Hz', 0.0, 100.0),
    Param('stats_file', '', 'write timing and command statistics as JSON here at exit'),
)

COMMAND_TOPICS = (SUSPENSION_TOPIC,)


def required_commands(values):
    """The validated list of command topics the plant waits for."""
    topics = comma_list(values['required_commands'])
    for topic in topics:
        if topic not in COMMAND_TOPICS:
            raise ParameterError(f"{PLANT_NODE}: parameter 'required_commands' names {topic!r}; "
                                 f"expected a comma-separated subset of {', '.join(COMMAND_TOPICS)}")
    return topics


def dt_ns(values):
    """The step in integer nanoseconds (stamps are exact multiples of it)."""
    ns = round(values['dt'] * 1e9)
    if abs(values['dt'] * 1e9 - ns) > 1e-3:
        raise ParameterError(f"{PLANT_NODE}: parameter 'dt' = {values['dt']!r} must be a whole "
                             f'number of nanoseconds')
    return ns


def substeps(values):
    """Integration steps per control period in realtime mode."""
    ratio = 1.0 / (values['realtime_rate'] * values['dt'])
    count = round(ratio)
    if count < 1 or abs(ratio - count) > 1e-9 * ratio:
        raise ParameterError(f"{PLANT_NODE}: 1/realtime_rate = {1.0 / values['realtime_rate']:g} s "
                             f"must be a whole multiple of dt = {values['dt']:g} s")
    return count


def build_road(values, wheelbase):
    """The road of a validated plant parameter set, long enough for the whole run."""
    kind, mu = values['road.type'], values['road.mu']
    if kind == 'flat':
        return roads.flat_road(mu)
    if kind == 'bump':
        return roads.trapezoidal_bump(values['road.bump.height'], values['road.bump.ramp'],
                                      values['road.bump.plateau'], values['road.bump.start'],
                                      values['road.bump.tracks'], mu)
    length = values['speed'] * values['duration'] + wheelbase + 1.0
    return roads.iso8608_road(values['road.iso8608.class'], length, values['road.iso8608.seed'],
                              values['road.iso8608.spacing'], mu)


def build_plant(values, vehicle):
    """A :class:`RidePlant` from validated plant parameters and a :class:`RideParams`."""
    model = ride_model(vehicle)
    return RidePlant(model=model, road=build_road(values, vehicle.wheelbase),
                     speed=values['speed'], dt_ns=dt_ns(values),
                     steps=round(values['duration'] * 1e9 / dt_ns(values)),
                     force_limit=values['force_limit'],
                     bounds=(values['bound.displacement'], values['bound.angle']))
