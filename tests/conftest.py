"""Test session set-up: discovery stays on this host, and the session has its own domain id."""
import os
from pathlib import Path
import random

from hypothesis import HealthCheck, settings
import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ['ROS_DOMAIN_ID'] = os.environ.get('CHASSIS_LAB_TEST_DOMAIN_ID',
                                             str(random.SystemRandom().randrange(0, 102)))

# Property tests: the same examples on every run (CI must not pass or fail by chance), bounded so
# that they all take well under a minute; CHASSIS_LAB_HYPOTHESIS=explore searches wider and anew.
settings.register_profile('chassis_lab', max_examples=120, deadline=None, derandomize=True,
                          database=None, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile('explore', max_examples=3000, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get('CHASSIS_LAB_HYPOTHESIS', 'chassis_lab'))

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / 'config' / 'scenarios'


@pytest.fixture(scope='session')
def thesis():
    from chassis_lab.config import load_vehicle
    return load_vehicle('thesis').ride


@pytest.fixture(scope='session')
def physical():
    from chassis_lab.config import load_vehicle
    return load_vehicle('physical').ride


@pytest.fixture(scope='session')
def thesis_model(thesis):
    from chassis_lab.core.ride import ride_model
    return ride_model(thesis)
