"""7-DOF full-car ride model (body heave, roll, pitch; four hub heaves) as a linear state-space system.

Built as the ride thesis' MATLAB listing builds it (``shared/spec/ride_7dof_lqr.md`` §2), with
one difference of bookkeeping: corners are ordered ``fl, fr, rl, rr`` (the project's names)
instead of the thesis' 1 FR, 2 FL, 3 RR, 4 RL. :data:`THESIS_CORNER_ORDER` converts.

Sign conventions are REP 103 and coincide with the thesis': heave z up, roll θ about x forward
(positive lowers the right side), pitch φ about y left (positive lowers the nose). All
coordinates are deviations from static equilibrium; there is no gravity term.
"""
from dataclasses import dataclass, fields
import math

import numpy as np

CORNERS = ('fl', 'fr', 'rl', 'rr')
#: thesis corner k (1..4) is project corner THESIS_CORNER_ORDER[k-1]
THESIS_CORNER_ORDER = ('fr', 'fl', 'rr', 'rl')

# Named state indices: x = [z_c, θ, φ, z_u(fl, fr, rl, rr), then the seven rates].
HEAVE, ROLL, PITCH = 0, 1, 2
HUB = slice(3, 7)
N_DOF = 7
N_STATE = 2 * N_DOF
VEL = slice(N_DOF, N_STATE)
BODY_ACC_ROWS = slice(N_DOF + HEAVE, N_DOF + PITCH + 1)   # rows 8–10 of the thesis

DOF_NAMES = ('body_heave', 'body_roll', 'body_pitch') + tuple('hub_heave_' + c for c in CORNERS)
STATE_NAMES = DOF_NAMES + tuple(n + '_rate' for n in DOF_NAMES)

GRAVITY = 9.80665  # m/s²


@dataclass(frozen=True)
class RideParams:
    """Parameters of the 7-DOF ride model; SI units unless a field says otherwise."""

    m_s: float      #: sprung mass, kg
    m_uf: float     #: each front unsprung mass, kg
    m_ur: float     #: each rear unsprung mass, kg
    I_x: float      #: roll inertia of the sprung mass, kg·m²
    I_y: float      #: pitch inertia of the sprung mass, kg·m²
    b_f: float      #: front damper rate per corner, N·s/m
    b_r: float      #: rear damper rate per corner, N·s/m
    k_f: float      #: front spring rate per corner, N/m
    k_r: float      #: rear spring rate per corner, N/m
    r_f: float      #: front anti-roll-bar coupling rate as it enters K_sr, N/m (see bar_coupling_rate)
    r_r: float      #: rear anti-roll-bar coupling rate as it enters K_sr, N/m
    k_t: float      #: tyre vertical stiffness, N/m
    t_f: float      #: half front track, m
    t_r: float      #: half rear track, m
    l_f: float      #: CG to front axle, m
    l_r: float      #: CG to rear axle, m
    #: True: the bar acts between body and wheel (physically consistent, symmetric stiffness).
    #: False: the bar appears in the body rows only, as the thesis coded it.
    arb_on_wheels: bool = True

    @property
    def wheelbase(self):
        """Front to rear axle distance, m."""
        return self.l_f + self.l_r

    @classmethod
    def from_mapping(cls, data, source='vehicle parameters'):
        """Build from a mapping as stored in ``config/vehicles/*.yaml``.

        The anti-roll bars are given as ``arb_front``/``arb_rear`` with ``arb_unit``:
        ``raw`` inserts the numbers unchanged into K_sr (the thesis' reading), ``Nm_per_deg``
        converts a roll stiffness to the equivalent coupling rate (:func:`bar_coupling_rate`).
        """
        data = dict(data)
        unit = data.pop('arb_unit', 'raw')
        arb_f, arb_r = data.pop('arb_front'), data.pop('arb_rear')
        data.pop('description', None)
        if unit == 'raw':
            data['r_f'], data['r_r'] = float(arb_f), float(arb_r)
        elif unit == 'Nm_per_deg':
            data['r_f'] = bar_coupling_rate(arb_f, data['t_f'])
            data['r_r'] = bar_coupling_rate(arb_r, data['t_r'])
        else:
            raise ValueError(f"{source}: arb_unit must be 'raw' or 'Nm_per_deg', not {unit!r}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        missing = sorted(known - set(data) - {'arb_on_wheels'})
        if unknown or missing:
            raise ValueError(f'{source}: unknown keys {unknown}, missing keys {missing}')
        params = cls(**{k: (bool(v) if k == 'arb_on_wheels' else float(v)) for k, v in data.items()})
        params.check(source)
        return params

    def check(self, source='vehicle parameters'):
        """Raise ValueError naming the first parameter that is not physically admissible."""
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ('r_f', 'r_r'):
                ok = math.isfinite(value) and value >= 0.0
            elif f.name == 'arb_on_wheels':
                ok = True
            else:
                ok = math.isfinite(value) and value > 0.0
            if not ok:
                raise ValueError(f'{source}: {f.name} = {value!r} must be finite and '
                                 f'{">= 0" if f.name in ("r_f", "r_r") else "> 0"}')


def bar_coupling_rate(roll_stiffness_nm_per_deg, half_track):
    """Coupling rate r (N/m) of K_sr for a bar of the given roll stiffness (N·m/deg).

    In K_sr the bar adds r/2 on the diagonal and −r/2 between the two wheels of an axle, so
    a roll angle θ gives the body a moment r·(2t)²/2·θ; hence r = 2·K_φ/(2t)², K_φ in N·m/rad.
    """
    k_phi = roll_stiffness_nm_per_deg * 180.0 / math.pi
    return 2.0 * k_phi / (2.0 * half_track) ** 2


@dataclass(frozen=True)
class RideModel:
    """Continuous-time ride model ẋ = A x + B u + F z_r, corners in ``CORNERS`` order."""

    params: RideParams
    A: np.ndarray   #: 14×14
    B: np.ndarray   #: 14×4, actuator forces u (N, up on body, down on wheel)
    F: np.ndarray   #: 14×4, road heights z_r (m)
    G: np.ndarray   #: 3×4, maps corner forces to body force/moments; Gᵀ maps p to corner heights
    M: np.ndarray   #: 7×7 mass matrix diag(m_s, I_x, I_y, m_uf, m_uf, m_ur, m_ur), kg and kg·m²
    K_sr: np.ndarray  #: 4×4 suspension stiffness with anti-roll bars, N/m
    B_s: np.ndarray   #: 4×4 damping, N·s/m

    @property
    def corner_x(self):
        """Longitudinal corner positions from the CG, m (front positive)."""
        p = self.params
        return np.array([p.l_f, p.l_f, -p.l_r, -p.l_r])

    def corner_heights(self, x):
        """Body corner displacement z_s = Gᵀ p (m) for one state or an (N, 14) array."""
        return np.asarray(x)[..., :3] @ self.G

    def corner_rates(self, x):
        """Body corner velocities Gᵀ ṗ (m/s)."""
        return np.asarray(x)[..., N_DOF:N_DOF + 3] @ self.G

    def deflection(self, x):
        """Suspension deflection z_s − z_u per corner (m, positive = extension)."""
        x = np.asarray(x)
        return self.corner_heights(x) - x[..., HUB]

    def deflection_rate(self, x):
        """Suspension deflection rate per corner (m/s)."""
        x = np.asarray(x)
        return self.corner_rates(x) - x[..., N_DOF + 3:]

    def suspension_forces(self, x, u):
        """Force of each corner's suspension on the body (N, up positive): springs, bars, dampers
        and actuator."""
        return -self.deflection(x) @ self.K_sr.T - self.deflection_rate(x) @ self.B_s.T + u

    def static_wheel_loads(self):
        """Static vertical tyre load per corner (N) from the mass distribution."""
        p = self.params
        front = p.m_s * GRAVITY * p.l_r / p.wheelbase / 2.0 + p.m_uf * GRAVITY
        rear = p.m_s * GRAVITY * p.l_f / p.wheelbase / 2.0 + p.m_ur * GRAVITY
        return np.array([front, front, rear, rear])

    def body_accelerations(self, x, u, z_r):
        """[z̈_c, θ̈, φ̈] = rows 8–10 of A x + B u + F z_r, for one sample or (N, ·) arrays."""
        rows = BODY_ACC_ROWS
        return (np.asarray(x) @ self.A[rows].T + np.asarray(u) @ self.B[rows].T
                + np.asarray(z_r) @ self.F[rows].T)


def geometry_matrix(p):
    """G (3×4): rows are 1, the corner's lateral position y, and minus its longitudinal x."""
    return np.array([
        [1.0, 1.0, 1.0, 1.0],
        [p.t_f, -p.t_f, p.t_r, -p.t_r],
        [-p.l_f, -p.l_f, p.l_r, p.l_r],
    ])


def ride_model(p):
    """Build A, B, F of the 7-DOF ride model from :class:`RideParams`."""
    G = geometry_matrix(p)
    M = np.diag([p.m_s, p.I_x, p.I_y, p.m_uf, p.m_uf, p.m_ur, p.m_ur])
    K_ss = np.diag([p.k_f, p.k_f, p.k_r, p.k_r])
    B_s = np.diag([p.b_f, p.b_f, p.b_r, p.b_r])
    K_t = p.k_t * np.eye(4)
    bar = np.zeros((4, 4))
    bar[0:2, 0:2] = p.r_f / 2.0 * np.array([[1.0, -1.0], [-1.0, 1.0]])
    bar[2:4, 2:4] = p.r_r / 2.0 * np.array([[1.0, -1.0], [-1.0, 1.0]])
    K_sr = K_ss + bar
    K_wheel = K_sr if p.arb_on_wheels else K_ss

    B_z = np.block([[G @ B_s @ G.T, -G @ B_s], [-B_s @ G.T, B_s]])
    K_a = np.block([[G @ K_sr @ G.T, -G @ K_sr], [-K_wheel @ G.T, K_t + K_wheel]])
    K_b = np.vstack([np.zeros((3, 4)), K_t])
    G_a = np.vstack([G, -np.eye(4)])

    M_inv = np.linalg.inv(M)
    A = np.block([[np.zeros((N_DOF, N_DOF)), np.eye(N_DOF)], [-M_inv @ K_a, -M_inv @ B_z]])
    B = np.vstack([np.zeros((N_DOF, 4)), M_inv @ G_a])
    F = np.vstack([np.zeros((N_DOF, 4)), M_inv @ K_b])
    return RideModel(params=p, A=A, B=B, F=F, G=G, M=M, K_sr=K_sr, B_s=B_s)


def thesis_permutations():
    """Permutation matrices (P_x 14×14, P_c 4×4) with x_thesis = P_x x and u_thesis = P_c u."""
    P_c = np.zeros((4, 4))
    for k, corner in enumerate(THESIS_CORNER_ORDER):
        P_c[k, CORNERS.index(corner)] = 1.0
    P_dof = np.block([[np.eye(3), np.zeros((3, 4))], [np.zeros((4, 3)), P_c]])
    P_x = np.kron(np.eye(2), P_dof)
    return P_x, P_c
