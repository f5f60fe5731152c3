"""Time-series plots of ride runs (PNG, no display needed)."""
import numpy as np

from ..core.metrics import Trajectory


def ride_comparison_plot(path, model, runs, window=None, title=''):
    """Heave acceleration, pitch acceleration, body heave and actuator forces vs time.

    ``runs`` maps a label to a list of snapshots; ``window`` = (t0, t1) in s limits the time axis.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(4, 1, figsize=(9, 10), sharex=True)
    for label, snapshots in runs.items():
        traj = Trajectory.from_snapshots(snapshots)
        acc = model.body_accelerations(traj.x, traj.u, traj.road)
        sel = slice(None) if window is None else (traj.t >= window[0]) & (traj.t <= window[1])
        t = traj.t[sel]
        axes[0].plot(t, traj.x[sel, 0] * 100.0, label=label)
        axes[1].plot(t, acc[sel, 0], label=label)
        axes[2].plot(t, acc[sel, 2], label=label)
        if np.any(traj.u):
            for i, corner in enumerate(('fl', 'fr', 'rl', 'rr')):
                axes[3].plot(t, traj.u[sel, i], label=f'{label} {corner}', lw=0.9)
    for ax, ylabel in zip(axes, ('body heave [cm]', 'heave acc. [m/s²]', 'pitch acc. [rad/s²]',
                                 'actuator force [N]')):
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, ncol=4)
    axes[-1].set_xlabel('time [s]')
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
