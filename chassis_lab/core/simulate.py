"""The offline runner: the node graph's closed loop with no ROS, same step order, same delays.

Each step: snapshot k → controller (for the state stamped t_k) → plant applies the command over
[t_k, t_k+1). A lockstep graph run performs exactly these operations in the same order, so the
two agree to the last bit.
"""
from .metrics import Trajectory


def run(plant, controller=None, progress=None):
    """Run ``plant`` to its end under ``controller`` (None: no command, passive).

    Returns the list of snapshots, one per step including the final instant.
    ``progress(k, steps)`` is called every 1000 steps when given.
    """
    plant.reset()
    snapshots = [plant.snapshot()]
    while not plant.finished:
        u = controller.command(snapshots[-1]) if controller is not None else 0.0 * plant.u
        plant.step(u)
        snapshots.append(plant.snapshot())
        if progress is not None and plant.k % 1000 == 0:
            progress(plant.k, plant.steps)
    return snapshots


def trajectory(snapshots):
    """Arrays of a run, for metrics and plots."""
    return Trajectory.from_snapshots(snapshots)
