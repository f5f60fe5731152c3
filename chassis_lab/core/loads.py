"""Normal loads a controller can estimate without load sensors: the static loads plus the
quasi-static load transfer of the car's measured accelerations.

The transfer is the steady response of the passive ride model (``ride.ride_model``, no actuator
force) to the full car's coupling inputs (``plant._load_transfer``: the roll and pitch moments
on the body and the forces through the links and the unsprung masses) at constant (a_x, a_y):
per wheel ΔF_z = G·(a_x, a_y), ``G`` the (4, 2) :attr:`LoadModel.gain`. It is what the full car's
tyres carry once its roll and pitch have settled; in a transient, on a rough road, or under an
active suspension that moves the roll moment between the axles (the LQR does), the real loads
differ, and what uses the estimate must allow for that. A vehicle without ride and coupling
sections (a handling car, whose plant keeps its loads static) has G = 0.

The accelerations are those of the body frame, from two successive measurements of the
velocities 1 ms apart: a_x = Δv_x/h − v_y γ, a_y = Δv_y/h + v_x γ (:func:`accelerations`;
the velocities are a car's state estimate, smooth at 1 kHz). No accelerometer is read:
``vehicle/imu`` comes at the display rate only.
"""
from dataclasses import dataclass

import numpy as np

from . import handling as hm
from .jit import jit


@dataclass(frozen=True)
class LoadModel:
    """Static loads and the quasi-static transfer per unit acceleration, wheels fl, fr, rl, rr."""

    static: np.ndarray   #: (4,) N
    gain: np.ndarray     #: (4, 2) N per m/s² of (a_x, a_y), body frame (x forward, y left)

    @classmethod
    def static_only(cls, params):
        """The static loads of handling parameters ``params``, no transfer."""
        return cls(static=hm.static_loads(params), gain=np.zeros((4, 2)))


def load_model(vehicle, loads='transfer'):
    """The :class:`LoadModel` of a :class:`~chassis_lab.core.vehicle.Vehicle` with a handling
    section: its static loads (``handling.static_loads``) and, for ``loads='transfer'`` on a
    vehicle that can run the full car, the ride model's steady transfer (module docstring)."""
    if loads not in hm.LOADS:
        raise ValueError(f'loads must be one of {hm.LOADS}, not {loads!r}')
    model = LoadModel.static_only(vehicle.handling)
    if loads == 'transfer' and 'full' in vehicle.models():
        model = LoadModel(static=model.static, gain=transfer_gain(vehicle))
    return model


def transfer_gain(vehicle):
    """(4, 2) tyre-load change per (a_x, a_y) of the passive ride model in steady state, N/(m/s²).

    x_ss = −A⁻¹ B_c T a for the ride model's state matrix A, the coupling input matrix B_c and
    the 6×2 map T from (a_x, a_y) to the coupling inputs; the tyre loads change by −k_t z_u.
    """
    from .plant import _load_transfer, coupling_matrix
    from .ride import HUB, ride_model
    model = ride_model(vehicle.ride)
    inputs = coupling_matrix(model) @ _load_transfer(vehicle.ride, vehicle.coupling,
                                                     vehicle.handling)
    steady = -np.linalg.solve(model.A, inputs)
    return -vehicle.ride.k_t * steady[HUB]


@jit
def accelerations(prev_vx, prev_vy, vx, vy, yaw_rate, h):
    """Body-frame (a_x, a_y), m/s², of the velocities ``h`` s apart (module docstring)."""
    return (vx - prev_vx) / h - vy * yaw_rate, (vy - prev_vy) / h + vx * yaw_rate


@jit
def estimated_loads(static, gain, a_x, a_y, out):
    """F_z = static + gain·(a_x, a_y) into ``out`` (4), none below 0 (a wheel in the air)."""
    for i in range(4):
        load = static[i] + gain[i, 0] * a_x + gain[i, 1] * a_y
        out[i] = load if load > 0.0 else 0.0
