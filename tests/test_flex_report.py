"""tools/flex_report.py's bulge measures on a known bump (the tool measures the flex by hand)."""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))
import flex_report  # noqa: E402


def _grid(n=81, spacing=0.25):
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    points = np.stack([i.ravel() * spacing, j.ravel() * spacing, np.zeros(n * n)], axis=1)
    a, b = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    v = (a * n + b).ravel()
    triangles = np.concatenate([np.stack([v, v + n, v + n + 1], 1), np.stack([v, v + n + 1, v + 1], 1)])
    return points, triangles


def _bump(points, height, sigma):
    centre = points.mean(axis=0)
    z = height * np.exp(-np.sum((points - centre) ** 2, axis=1) / (2 * sigma**2))
    return points + z[:, None] * np.array([0.0, 0.0, 1.0])


def test_the_moments_read_a_gaussian_bumps_height_and_grow_as_its_area():
    points, triangles = _grid()
    height, area = flex_report.bulge_moments(points, triangles, points, _bump(points, 0.5, 1.5))
    # the moves below a tenth of the peak are left out, so a Gaussian reads 1.209 H and 0.744 of
    # pi 2 s^2 (its moments cut at m = H / 10)
    np.testing.assert_allclose(height, 1.209 * 0.5, rtol=0.02)
    np.testing.assert_allclose(area, 0.744 * np.pi * 2 * 1.5**2, rtol=0.02)
    wider_height, wider_area = flex_report.bulge_moments(points, triangles, points, _bump(points, 0.5, 3.0))
    np.testing.assert_allclose(wider_area / area, 4.0, rtol=0.02)
    np.testing.assert_allclose(wider_height, height, rtol=0.02)
    lower = flex_report.bulge_moments(points, triangles, points, _bump(points, 0.25, 1.5))
    np.testing.assert_allclose(lower, (0.5 * height, area), rtol=1e-9)


def test_the_half_peak_width_is_the_rest_area_moved_over_half_the_peak():
    points, triangles = _grid()
    peak, width = flex_report.bulge_extent(points, triangles, points, _bump(points, 0.5, 1.5))
    assert abs(peak - 0.5) < 1e-9
    # a Gaussian moves over half its peak within s sqrt(2 ln 2): area 2 pi ln 2 s^2
    assert abs(width - 2 * np.pi * np.log(2) * 1.5**2) < 0.1 * 2 * np.pi * np.log(2) * 1.5**2, width
