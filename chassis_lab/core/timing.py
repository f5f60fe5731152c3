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
