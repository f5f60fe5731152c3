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
        'jitter_p50_us': float(np.percentile(jitter, 50) * 1e6),
        'jitter_p99_us': float(np.percentile(jitter, 99) * 1e6),
        'jitter_max_us': float(jitter.max() * 1e6),
        'missed_periods': int(np.sum(np.maximum(np.round(intervals / period) - 1, 0))),
    }


def latency_stats(state_ns, answer_ns):
    """p50/p99/max (µs) of the time from each state to the answer for it: ``state_ns`` and
    ``answer_ns`` map a stamp to when the state and the answer stamped with it were received
    (ns, one clock); stamps without an answer are counted as ``unanswered``."""
    stamps = sorted(set(state_ns) & set(answer_ns))
    if not stamps:
        return {'answered': 0, 'unanswered': len(state_ns)}
    lag = np.array([answer_ns[s] - state_ns[s] for s in stamps], dtype=float) * 1e-3
    return {'answered': len(stamps), 'unanswered': len(set(state_ns) - set(answer_ns)),
            'latency_p50_us': float(np.percentile(lag, 50)),
            'latency_p99_us': float(np.percentile(lag, 99)), 'latency_max_us': float(lag.max())}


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
