import numpy as np
import pytest

from orchardnav.geometry.angles import angle_diff, circular_mean, wrap_angle
from orchardnav.geometry.frames import azimuth_deg_to_yaw, yaw_to_azimuth_deg


def test_wrap_range_is_half_open_minus_pi_to_pi():
    a = np.linspace(-20, 20, 10001)
    w = wrap_angle(a)
    assert np.all(w > -np.pi) and np.all(w <= np.pi)
    np.testing.assert_allclose(np.sin(w), np.sin(a), atol=1e-12)
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)
    assert wrap_angle(np.pi) == pytest.approx(np.pi)
    assert wrap_angle(-np.pi) == pytest.approx(np.pi)
    assert wrap_angle(3 * np.pi) == pytest.approx(np.pi)


def test_angle_diff_across_the_cut():
    assert angle_diff(np.pi - 0.01, -np.pi + 0.01) == pytest.approx(-0.02)
    assert angle_diff(-np.pi + 0.01, np.pi - 0.01) == pytest.approx(0.02)


def test_circular_mean_near_pi_does_not_average_to_zero():
    m = circular_mean(np.array([np.pi - 0.1, -np.pi + 0.1]), np.array([0.5, 0.5]))
    assert abs(abs(m) - np.pi) < 1e-12


@pytest.mark.parametrize(
    ("az", "yaw"), [(0.0, np.pi / 2), (90.0, 0.0), (180.0, -np.pi / 2), (270.0, np.pi)]
)
def test_azimuth_to_yaw(az, yaw):
    assert wrap_angle(azimuth_deg_to_yaw(az) - yaw) == pytest.approx(0.0, abs=1e-12)
    assert yaw_to_azimuth_deg(azimuth_deg_to_yaw(az)) == pytest.approx(az % 360.0)
