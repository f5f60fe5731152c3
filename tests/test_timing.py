"""Simulation-time schedules of the nodes' periodic messages."""
import pytest

from chassis_lab.core.timing import SimTimeSchedule, latency_summary


def fired(schedule, stamps):
    return [t for t in stamps if schedule.due(t)]


def test_schedule_fires_at_each_period_in_simulation_time():
    ms = 1_000_000
    stamps = list(range(0, 2501 * ms, ms))
    assert fired(SimTimeSchedule(1.0), stamps) == [0, 1000 * ms, 2000 * ms]
    assert fired(SimTimeSchedule(1.0, skip_zero=True), stamps) == [1000 * ms, 2000 * ms]
    assert fired(SimTimeSchedule(0.0), stamps) == []
    # coarser stamps (real time: a state per control period) fire at the first one past each period
    assert fired(SimTimeSchedule(100.0), [0, 7 * ms, 14 * ms, 21 * ms]) == [0, 14 * ms, 21 * ms]


def test_schedule_starts_again_when_time_goes_back():
    s = SimTimeSchedule(1.0, skip_zero=True)
    assert fired(s, [0, 1_000_000_000, 1_500_000_000]) == [1_000_000_000]
    assert fired(s, [0, 999_000_000, 1_000_000_000]) == [1_000_000_000]    # a restarted plant


def test_latency_summary_in_microseconds():
    lags = [200e-6] * 96 + [5e-3]                      # one late answer in 97
    out = latency_summary(lags)
    assert out['answered'] == 97
    assert out['latency_p50_us'] == pytest.approx(200.0)
    assert out['latency_max_us'] == pytest.approx(5000.0)
    assert out['latency_p99_us'] == pytest.approx(200.0 + 0.04 * 4800.0)   # rank 0.99 · 96 = 95.04
    assert latency_summary([]) == {}
