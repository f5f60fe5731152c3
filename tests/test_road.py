"""Road profiles: bump geometry, rear-axle delay, ISO 8608 spectra."""
import numpy as np
import pytest
from scipy.signal import welch

from chassis_lab.core import road as roads


def test_bump_geometry_and_slopes():
    r = roads.trapezoidal_bump(0.1, 0.5, 1.0, 10.0)
    h, slope = r.height(0, [9.9, 10.25, 10.5, 11.0, 11.75, 12.0, 13.0])
    np.testing.assert_allclose(h, [0, 0.05, 0.1, 0.1, 0.05, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(slope, [0, 0.2, 0.0, 0.0, -0.2, 0.0, 0.0], atol=1e-15)


def test_bump_on_one_track_only():
    r = roads.trapezoidal_bump(0.1, 0.5, 1.0, 10.0, tracks='left')
    heights, _ = r.corner_inputs(11.0, 2.618)
    np.testing.assert_allclose(heights, [0.1, 0.0, 0.0, 0.0])   # fl fr rl rr


def test_rear_wheels_follow_the_front_by_the_wheelbase():
    r = roads.iso8608_road('C', 200.0, seed=3)
    s = np.linspace(10.0, 150.0, 57)
    front, _ = r.corner_inputs(s, 0.0)
    rear, _ = r.corner_inputs(s + 2.618, 2.618)
    np.testing.assert_allclose(rear[:, 2:], front[:, :2], atol=1e-15)


def test_iso_road_is_reproducible_and_seeded():
    a = roads.iso8608_road('B', 100.0, seed=7)
    b = roads.iso8608_road('B', 100.0, seed=7)
    c = roads.iso8608_road('B', 100.0, seed=8)
    np.testing.assert_array_equal(a.h[0], b.h[0])
    assert not np.allclose(a.h[0], c.h[0])
    assert not np.allclose(a.h[0], a.h[1])           # tracks are independent


@pytest.mark.parametrize('road_class', ['A', 'C', 'E'])
def test_iso_road_psd_matches_its_class(road_class):
    """Welch PSD of the profile vs Gd(n) = Gd(n0)(n/n0)^-2: the fitted Gd(n0) within ±15 % of the
    class' geometric mean (the class bounds are ×0.5 and ×2), the fitted waviness 2 ± 0.1."""
    spacing = 0.05
    r = roads.iso8608_road(road_class, 4000.0, seed=11, spacing=spacing)
    h = r.h[0][r.s[0] > 5.0]                               # past the fade-in
    n, psd = welch(h, fs=1.0 / spacing, nperseg=8192)
    band = (n > 0.05) & (n < 2.0)
    slope, intercept = np.polyfit(np.log(n[band] / roads.ISO8608_N0), np.log(psd[band]), 1)
    assert -slope == pytest.approx(2.0, abs=0.1)
    assert np.exp(intercept) == pytest.approx(roads.ISO8608_GD0[road_class], rel=0.15)


def test_iso_classes_step_by_four():
    assert roads.ISO8608_GD0['C'] == pytest.approx(256e-6)
    assert roads.ISO8608_GD0['H'] / roads.ISO8608_GD0['A'] == pytest.approx(4 ** 7)
