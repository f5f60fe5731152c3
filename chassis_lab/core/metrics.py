"""Ride metrics of a run, computed from the published snapshots.

Accelerations are exact at each sample: rows 8–10 of A x + B u + F z_r with the snapshot's
state, applied force and road (the force applied when the state was sampled).
"""
from dataclasses import dataclass

import numpy as np

from .ride import CORNERS, HUB


@dataclass
class Trajectory:
    """A run as arrays over its N snapshots."""

    t: np.ndarray          #: (N,) s
    x: np.ndarray          #: (N, 14)
    u: np.ndarray          #: (N, 4) applied force, N
    road: np.ndarray       #: (N, 4) m

    @classmethod
    def from_snapshots(cls, snapshots):
        """Stack snapshots (in step order) into arrays."""
        return cls(t=np.array([s.t for s in snapshots]), x=np.array([s.x for s in snapshots]),
                   u=np.array([s.u for s in snapshots]), road=np.array([s.road for s in snapshots]))


#: metric name → (unit, description); per-corner metrics are named NAME_fl … NAME_rr
RIDE_METRICS = {
    'heave_acc_rms': ('m/s²', 'RMS body heave acceleration'),
    'heave_acc_peak': ('m/s²', 'peak |body heave acceleration|'),
    'pitch_acc_rms': ('rad/s²', 'RMS body pitch acceleration'),
    'pitch_acc_peak': ('rad/s²', 'peak |body pitch acceleration|'),
    'roll_acc_rms': ('rad/s²', 'RMS body roll acceleration'),
    'travel_max': ('m', 'maximum |suspension deflection| (working space)'),
    'tyre_load_rms': ('N', 'RMS dynamic tyre load'),
    'tyre_load_rms_rel': ('-', 'RMS dynamic tyre load / static load'),
    'force_rms': ('N', 'RMS actuator force over all corners'),
    'force_peak': ('N', 'peak |actuator force|'),
    'power_mean': ('W', 'mean actuator power, sum over corners of |u · deflection rate|'),
}
PER_CORNER = ('travel_max', 'tyre_load_rms', 'tyre_load_rms_rel')


def metric_names():
    """Metric keys in table order."""
    names = []
    for name in RIDE_METRICS:
        names += [f'{name}_{c}' for c in CORNERS] if name in PER_CORNER else [name]
    return names


def metric_unit(key):
    """Unit of a metric key (per-corner keys included)."""
    base = key.rsplit('_', 1)[0] if key.rsplit('_', 1)[-1] in CORNERS else key
    return RIDE_METRICS[base][0]


def _rms(a, axis=None):
    return float(np.sqrt(np.mean(np.square(a), axis=axis))) if axis is None else \
        np.sqrt(np.mean(np.square(a), axis=axis))


def ride_metrics(model, traj):
    """The ride metrics of a trajectory as a flat dict (see :data:`RIDE_METRICS`)."""
    acc = model.body_accelerations(traj.x, traj.u, traj.road)
    travel = model.deflection(traj.x)
    tyre = model.params.k_t * (traj.road - traj.x[:, HUB])
    power = np.sum(np.abs(traj.u * model.deflection_rate(traj.x)), axis=1)
    out = {
        'heave_acc_rms': _rms(acc[:, 0]),
        'heave_acc_peak': float(np.max(np.abs(acc[:, 0]))),
        'pitch_acc_rms': _rms(acc[:, 2]),
        'pitch_acc_peak': float(np.max(np.abs(acc[:, 2]))),
        'roll_acc_rms': _rms(acc[:, 1]),
    }
    per_corner = {
        'travel_max': np.max(np.abs(travel), axis=0),
        'tyre_load_rms': _rms(tyre, axis=0),
        'tyre_load_rms_rel': _rms(tyre, axis=0) / model.static_wheel_loads(),
    }
    for name in PER_CORNER:
        for c, value in zip(CORNERS, per_corner[name]):
            out[f'{name}_{c}'] = float(value)
    out['force_rms'] = _rms(traj.u)
    out['force_peak'] = float(np.max(np.abs(traj.u)))
    out['power_mean'] = float(np.mean(power))
    return {k: out[k] for k in metric_names()}
