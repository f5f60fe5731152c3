"""Fixed-step explicit Runge–Kutta integration, kept apart from the models it integrates.

Models are pure functions ``f(x, *args) -> ẋ``; the inputs in ``args`` are held constant over a
call (zero-order hold: what a digital controller applies between its samples).
"""
import operator

import numpy as np


def rk4_step(f, x, h, *args, k1=None):
    """One classical fourth-order Runge–Kutta step of length ``h`` (s); ``k1``: f(x) if known."""
    k1 = f(x, *args) if k1 is None else k1
    k2 = f(x + 0.5 * h * k1, *args)
    k3 = f(x + 0.5 * h * k2, *args)
    k4 = f(x + h * k3, *args)
    return x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def integrate(f, x, dt, substeps, *args, after_substep=None, held=None):
    """Advance ``x`` by ``dt`` (s) in ``substeps`` equal RK4 steps with ``args`` held constant.

    ``after_substep(x_before, x_after) -> x`` is applied after every sub-step, for what a smooth
    ẋ cannot express (e.g. :func:`chassis_lab.core.handling.lock_wheels`). ``held(x, ẋ) ->
    mask`` names, at each sub-step's start, the components that stay as they are through it
    (every stage sees them unchanged: e.g. :func:`chassis_lab.core.handling.held_wheels`).
    """
    substeps = operator.index(substeps)
    if substeps < 1:
        raise ValueError(f'substeps = {substeps} must be >= 1')
    h = dt / substeps
    for _ in range(substeps):
        if held is None:
            x_next = rk4_step(f, x, h, *args)
        else:
            k1 = f(x, *args)
            hold = held(x, k1)
            if hold.any():
                x_next = rk4_step(lambda s, *a: np.where(hold, 0.0, f(s, *a)), x, h, *args,
                                  k1=np.where(hold, 0.0, k1))
            else:
                x_next = rk4_step(f, x, h, *args, k1=k1)
        x = x_next if after_substep is None else after_substep(x, x_next)
    return x
