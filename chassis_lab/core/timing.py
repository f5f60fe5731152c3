"""Timing statistics of a periodic loop, from the wall-clock times of its ticks."""
import numpy as np


def period_stats(tick_times, period):
    """Achieved rate, period jitter and missed periods of ticks at ``tick_times`` (s).

    Jitter is |interval − period|; a missed period is one in which no tick happened (an
    interval of about 2·period counts one).
    """
    t = np.asarray(tick_times, dtype=float)
    if t.size < 2:
        return {'ticks': int(t.size)}
    intervals = np.diff(t)
    jitter = np.abs(intervals - period)
    return {
        'ticks': int(t.size),
        'rate_hz': float((t.size - 1) / (t[-1] - t[0])),
        'target_hz': 1.0 / period,
        **_spread_us(jitter, 'jitter'),
        'missed_periods': int(np.sum(np.maximum(np.round(intervals / period) - 1, 0))),
    }


def latency_summary(seconds):
    """p50/p99/max (µs) and count of latencies given in s (e.g. from publishing a state to its
    answer arriving); {} for none."""
    if not len(seconds):
        return {}
    return {'answered': len(seconds), **_spread_us(seconds, 'latency')}


class AnswerTimes:
    """State-to-answer latency on each of ``topics``: from publishing a state to the first
    answer stamped with it, however many states later that comes. An answer not here within
    ``keep`` states counts as missing, as does one to an earlier state missing at the end (the
    last state's answers may still be on their way)."""

    def __init__(self, topics, keep=1000):
        self.keep = keep
        self.pending = {t: {} for t in topics}   # topic -> {stamp ns: s published}
        self.latencies = []
        self.lost = 0
        self.last = None

    def sent(self, stamp_ns, now):
        self.last = stamp_ns
        for waiting in self.pending.values():
            waiting.setdefault(stamp_ns, now)
            if len(waiting) > self.keep:
                del waiting[next(iter(waiting))]     # the oldest: dicts keep insertion order
                self.lost += 1

    def answered(self, topic, stamp_ns, now):
        published = self.pending[topic].pop(stamp_ns, None)
        if published is not None:
            self.latencies.append(now - published)

    def summary(self):
        """:func:`latency_summary` of the latencies, and ``unanswered``: answers missing (one
        per topic and state)."""
        late = sum(1 for waiting in self.pending.values() for k in waiting if k != self.last)
        return {**latency_summary(self.latencies), 'unanswered': self.lost + late}


def timing_text(stats):
    """One line of a real-time run's :func:`period_stats` and :func:`latency_summary`."""
    if 'rate_hz' not in stats:
        return f"real time: {stats.get('ticks', 0)} ticks, too few for a rate"
    text = (f"real time: achieved {stats['rate_hz']:.1f} of {stats['target_hz']:g} Hz, jitter "
            f"p50 {stats['jitter_p50_us']:.0f} us p99 {stats['jitter_p99_us']:.0f} us max "
            f"{stats['jitter_max_us']:.0f} us, missed {stats['missed_periods']} periods")
    if 'latency_p99_us' in stats:
        text += (f"; state -> command latency p50 {stats['latency_p50_us']:.0f} us p99 "
                 f"{stats['latency_p99_us']:.0f} us, {stats.get('unanswered', 0)} answers missing")
    return text


def _spread_us(seconds, name):
    """{NAME_p50_us, NAME_p99_us, NAME_max_us} of durations given in s."""
    x = np.asarray(seconds, dtype=float)
    return {f'{name}_p50_us': float(np.percentile(x, 50) * 1e6),
            f'{name}_p99_us': float(np.percentile(x, 99) * 1e6),
            f'{name}_max_us': float(x.max() * 1e6)}


class SimTimeSchedule:
    """Says when something periodic is due in simulation time: at the first stamp at or after 0,
    T, 2T, … (rate 0: never), or from T on with ``skip_zero``. A stamp before the last one that
    was due starts it again (a restarted plant's run)."""

    def __init__(self, rate_hz, skip_zero=False):
        self.period_ns = int(round(1e9 / rate_hz)) if rate_hz > 0 else None
        self.start_ns = self.period_ns if skip_zero and self.period_ns else 0
        self.next_ns = self.start_ns
        self.last_ns = None

    def due(self, stamp_ns):
        """True if the event is due at ``stamp_ns`` (it then counts as done)."""
        if self.period_ns is None:
            return False
        if self.last_ns is not None and stamp_ns < self.last_ns:
            self.next_ns = self.start_ns
        if stamp_ns < self.next_ns:
            return False
        self.next_ns += self.period_ns
        self.last_ns = stamp_ns
        return True
