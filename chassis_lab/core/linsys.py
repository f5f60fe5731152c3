"""Linear-system tools: exact discretisation and modal analysis."""
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm


@dataclass(frozen=True)
class DiscreteLinear:
    """x[k+1] = Phi x[k] + Gu u[k] + G0 w[k] + G1 w[k+1].

    u is held constant over a step (zero-order hold: what a digital controller applies);
    w varies linearly between samples (first-order hold: exact for a piecewise-linear road
    whose breakpoints fall on samples, and second-order accurate otherwise).
    """

    Phi: np.ndarray
    Gu: np.ndarray
    G0: np.ndarray
    G1: np.ndarray
    dt: float

    def step(self, x, u, w0, w1):
        """Advance one step."""
        return self.Phi @ x + self.Gu @ u + self.G0 @ w0 + self.G1 @ w1


def discretize(A, B, F, dt):
    """Exact discretisation of ẋ = A x + B u + F w, u ZOH and w FOH, with step dt (s).

    Uses the matrix exponential of the augmented system [x, u, w, ẇ] in which u and ẇ are
    constant over the step and w grows linearly.
    """
    n, m, q = A.shape[0], B.shape[1], F.shape[1]
    size = n + m + 2 * q
    M = np.zeros((size, size))
    M[:n, :n] = A
    M[:n, n:n + m] = B
    M[:n, n + m:n + m + q] = F
    M[n + m:n + m + q, n + m + q:] = np.eye(q)
    E = expm(M * dt)
    Phi = E[:n, :n]
    Gu = E[:n, n:n + m]
    Gw = E[:n, n + m:n + m + q]
    Gd = E[:n, n + m + q:]
    # w(t) = w0 + (t/dt)(w1 - w0), so the slope state is (w1 - w0)/dt.
    return DiscreteLinear(Phi=Phi, Gu=Gu, G0=Gw - Gd / dt, G1=Gd / dt, dt=dt)


@dataclass(frozen=True)
class Mode:
    """One oscillatory or real mode of a linear system."""

    frequency_hz: float   #: undamped natural frequency |λ|/2π
    damping: float        #: damping ratio −Re λ/|λ|
    dof: str              #: name of the coordinate that dominates the mode shape
    eigenvalue: complex


def modes(A, dof_names, mass_weights=None):
    """Modes of ẋ = A x for a second-order system with x = [q, q̇] and len(q) = len(dof_names).

    Each complex pair is reported once. The dominant coordinate is the one with the largest
    share of the mode shape in q, each coordinate's amplitude optionally scaled by
    ``mass_weights`` (e.g. √mass, so that a light hub does not outweigh the body).
    """
    n = len(dof_names)
    w = np.ones(n) if mass_weights is None else np.asarray(mass_weights, dtype=float)
    values, vectors = np.linalg.eig(A)
    out = []
    for lam, vec in zip(values, vectors.T):
        if lam.imag < 0.0:
            continue
        shape = np.abs(vec[:n]) * w
        mag = abs(lam)
        out.append(Mode(frequency_hz=mag / (2.0 * np.pi), damping=-lam.real / mag if mag else 1.0,
                        dof=dof_names[int(np.argmax(shape))], eigenvalue=complex(lam)))
    return sorted(out, key=lambda m: m.frequency_hz)
