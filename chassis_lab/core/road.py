"""Road height profiles along the path: flat, trapezoidal bump, ISO 8608 random road.

Every profile is piecewise linear in the travelled distance s (m), one profile per track
(left, right). Piecewise-linear is exact for the bump and is how a sampled random road is
read between its samples; the plant's first-order-hold discretisation is exact for it.
"""
from dataclasses import dataclass

import numpy as np

#: ISO 8608 displacement PSD at n0 = 0.1 cycle/m, m³: the geometric mean of each class
#: (the class bounds are half and twice these values).
ISO8608_GD0 = {c: 16e-6 * 4 ** i for i, c in enumerate('ABCDEFGH')}
ISO8608_N0 = 0.1          # cycle/m
ISO8608_WAVINESS = 2.0
#: spatial frequency band generated, cycle/m (the standard's band 0.011–2.83 cycle/m)
ISO8608_BAND = (0.011, 2.83)

TRACKS = ('left', 'right')
#: track of each corner fl, fr, rl, rr
CORNER_TRACK = (0, 1, 0, 1)


@dataclass(frozen=True)
class Road:
    """Piecewise-linear height profile per track: breakpoints ``s`` (m) and heights ``h`` (m).

    Outside the breakpoints the profile holds its end value.
    """

    s: tuple   #: (left breakpoints, right breakpoints)
    h: tuple   #: (left heights, right heights)
    mu: float = 1.0   #: tyre–road friction coefficient

    def height(self, track, s):
        """Height (m) and slope dh/ds (–) of one track at distances s (array)."""
        xs, hs = self.s[track], self.h[track]
        s = np.asarray(s, dtype=float)
        height = np.interp(s, xs, hs)
        if len(xs) < 2:
            return height, np.zeros_like(height)
        slopes = np.diff(hs) / np.diff(xs)
        # The segment starting at or before s; the slope on the far side of a kink is the one
        # the wheel is about to follow.
        seg = np.searchsorted(xs, s, side='right') - 1
        inside = (seg >= 0) & (seg < len(slopes))
        slope = np.where(inside, slopes[np.clip(seg, 0, len(slopes) - 1)], 0.0)
        return height, slope

    def corner_inputs(self, s_front, wheelbase):
        """Road height (m) and slope per corner fl, fr, rl, rr; the rear axle is wheelbase behind.

        ``s_front`` is a scalar or an array of N distances; the result has shape (4,) or (N, 4).
        """
        s_front = np.asarray(s_front, dtype=float)
        heights = np.empty(s_front.shape + (4,))
        slopes = np.empty_like(heights)
        for corner, track in enumerate(CORNER_TRACK):
            behind = wheelbase if corner >= 2 else 0.0
            heights[..., corner], slopes[..., corner] = self.height(track, s_front - behind)
        return heights, slopes


def flat_road(mu=1.0):
    """A flat road."""
    zero = (np.array([0.0]), np.array([0.0]))
    return Road(s=(zero[0], zero[0]), h=(zero[1], zero[1]), mu=mu)


def trapezoidal_bump(height, ramp, plateau, start, tracks='both', mu=1.0):
    """A trapezoidal bump: ramp up over ``ramp`` m from ``start``, ``plateau`` m flat, ramp down.

    ``tracks`` is ``both`` (the bump spans the lane), ``left`` or ``right``.
    """
    if tracks not in ('both', 'left', 'right'):
        raise ValueError(f"bump tracks must be 'both', 'left' or 'right', not {tracks!r}")
    xs = np.array([start, start + ramp, start + ramp + plateau, start + 2 * ramp + plateau])
    if ramp == 0.0:   # a step: keep breakpoints strictly increasing for the slope lookup
        xs = xs + np.array([0.0, 1e-9, 0.0, 1e-9])
    hs = np.array([0.0, height, height, 0.0])
    flat = np.zeros(4)
    left = hs if tracks in ('both', 'left') else flat
    right = hs if tracks in ('both', 'right') else flat
    return Road(s=(xs, xs), h=(left, right), mu=mu)


def iso8608_psd(n, road_class):
    """Target displacement PSD Gd(n) (m³) of an ISO 8608 class at spatial frequency n (cycle/m)."""
    return ISO8608_GD0[road_class] * (np.asarray(n) / ISO8608_N0) ** (-ISO8608_WAVINESS)


def iso8608_road(road_class, length, seed, spacing=0.05, mu=1.0):
    """A random road of ISO 8608 class A–H, ``length`` m long, sampled every ``spacing`` m.

    Each track is a sum of harmonics with amplitudes √(2 Gd(n) Δn) at n = k/length inside
    :data:`ISO8608_BAND` and independent uniform random phases (left and right uncorrelated),
    drawn from ``numpy.random.default_rng(seed)``: the same seed gives the same road. The
    profile starts at s = 0 and is faded in over the first 5 m so the car starts at rest.
    """
    if road_class not in ISO8608_GD0:
        raise ValueError(f'ISO 8608 class must be one of A–H, not {road_class!r}')
    count = int(np.ceil(length / spacing)) + 1
    n_fft = 2 * ((count + 1) // 2)
    df = 1.0 / (n_fft * spacing)
    n = np.arange(n_fft // 2 + 1) * df
    band = (n >= ISO8608_BAND[0]) & (n <= ISO8608_BAND[1])
    amp = np.zeros_like(n)
    amp[band] = np.sqrt(2.0 * iso8608_psd(n[band], road_class) * df)
    rng = np.random.default_rng(seed)
    s = np.arange(n_fft) * spacing
    fade = np.clip(s / 5.0, 0.0, 1.0)
    profiles = []
    for _ in TRACKS:
        phase = rng.uniform(0.0, 2.0 * np.pi, size=n.size)
        # irfft of (N/2)·A·e^{iφ} is Σ A cos(2π n s + φ) on the grid.
        spectrum = amp * np.exp(1j * phase) * (n_fft / 2.0)
        profiles.append(np.fft.irfft(spectrum, n=n_fft) * fade)
    return Road(s=(s, s), h=tuple(profiles), mu=mu)
