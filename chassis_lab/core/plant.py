"""The ride plant: the 7-DOF model stepped at a fixed step with saturation and divergence rules.

Step order (the node graph and the offline runner share it): snapshot k is taken at t_k with
the force applied until then (u[k-1], zero before the first command); the command for step k
is saturated, then held over [t_k, t_k+1) while the road varies linearly between its samples.
"""
from dataclasses import dataclass

import numpy as np

from .linsys import discretize
from .ride import HEAVE, HUB, PITCH, ROLL


class DivergenceError(RuntimeError):
    """The state became non-finite or left its physical bounds."""


@dataclass
class Snapshot:
    """Everything the plant publishes about one instant."""

    step: int
    stamp_ns: int           #: simulation time, ns
    x: np.ndarray           #: ride state (14), see ride.STATE_NAMES
    u: np.ndarray           #: actuator force applied per corner (4), N
    road: np.ndarray        #: road height per corner (4), m
    road_rate: np.ndarray   #: road height rate per corner (4), m/s
    mu: float               #: friction coefficient under each wheel
    distance: float         #: distance travelled by the front axle, m
    speed: float            #: forward speed, m/s

    @property
    def t(self):
        """Simulation time, s."""
        return self.stamp_ns * 1e-9


class RidePlant:
    """Fixed-step ride plant over a road at constant speed."""

    def __init__(self, model, road, speed, dt_ns, steps, force_limit, bounds):
        self.model = model
        self.road = road
        self.speed = float(speed)
        self.dt_ns = int(dt_ns)
        self.steps = int(steps)
        self.force_limit = float(force_limit)
        self.bounds = bounds
        self.discrete = discretize(model.A, model.B, model.F, self.dt_ns * 1e-9)
        self.saturated = 0   #: number of corner commands clipped so far
        # The road is known in advance (constant speed): sample it once for the whole run.
        self._distance = self.speed * np.arange(self.steps + 1) * self.dt_ns * 1e-9
        heights, slopes = road.corner_inputs(self._distance, model.params.wheelbase)
        self._road_height, self._road_rate = heights, slopes * self.speed
        self.reset()

    def reset(self):
        """Back to rest at t = 0."""
        self.k = 0
        self.x = np.zeros(self.model.A.shape[0])
        self.u = np.zeros(4)

    @property
    def finished(self):
        """True once the last step has been taken."""
        return self.k >= self.steps

    def snapshot(self):
        """The published view of the current instant (copies, safe to keep)."""
        k = self.k
        return Snapshot(step=k, stamp_ns=k * self.dt_ns, x=self.x.copy(), u=self.u.copy(),
                        road=self._road_height[k].copy(), road_rate=self._road_rate[k].copy(),
                        mu=self.road.mu, distance=float(self._distance[k]), speed=self.speed)

    def saturate(self, u_cmd):
        """Clip a command to the force limit; counts clipped corners."""
        u = np.clip(u_cmd, -self.force_limit, self.force_limit)
        self.saturated += int(np.count_nonzero(u != u_cmd))
        return u

    def step(self, u_cmd):
        """Apply ``u_cmd`` (N per corner, finite) over one step and advance to the next instant."""
        if self.finished:
            raise RuntimeError('the plant has reached the end of its run')
        self.u = self.saturate(np.asarray(u_cmd, dtype=float))
        k = self.k
        self.x = self.discrete.step(self.x, self.u, self._road_height[k], self._road_height[k + 1])
        self.k = k + 1
        self._check()

    def _check(self):
        x = self.x
        limit_d, limit_a = self.bounds
        if not np.all(np.isfinite(x)):
            raise DivergenceError(f'state became non-finite at step {self.k}')
        if abs(x[HEAVE]) > limit_d or np.any(np.abs(x[HUB]) > limit_d):
            raise DivergenceError(f'a heave exceeded {limit_d} m at t = {self.k * self.dt_ns * 1e-9:.4f} s')
        if abs(x[ROLL]) > limit_a or abs(x[PITCH]) > limit_a:
            raise DivergenceError(f'roll or pitch exceeded {limit_a} rad at t = '
                                  f'{self.k * self.dt_ns * 1e-9:.4f} s')
