"""metrics: the skin measurements, checked on shapes whose answers are known."""

import numpy as np
import pytest

from usdarm import metrics
from usdarm.kernels import meshes as kmeshes

from small_rigs import tube_mesh


@pytest.fixture(scope="module")
def tube():
    points, triangles = tube_mesh(length=20.0, radius=3.0, sections=24, spacing=1.0, cap_rings=6)
    counts = np.full(len(triangles), 3)
    edges = kmeshes.unique_edges(counts, triangles.reshape(-1))
    return points, triangles, edges


def test_uniform_scale_gives_its_cube_and_its_edge_ratio(tube):
    points, triangles, edges = tube
    assert metrics.volume_ratio(points, 1.5 * points, triangles) == pytest.approx(1.5**3, rel=1e-12)
    stretch, squash = metrics.edge_ratios(points, 1.5 * points, edges)
    assert stretch == pytest.approx(1.5) and squash == pytest.approx(1 / 1.5)
    stretch, squash = metrics.edge_ratios(points, 0.5 * points, edges)
    assert stretch == pytest.approx(0.5) and squash == pytest.approx(2.0)


def test_rigid_motion_changes_nothing(tube):
    points, triangles, edges = tube
    angle = np.radians(35.0)
    rotation = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    moved = points @ rotation + [4.0, -2.0, 7.0]
    m = metrics.skin_frame_metrics(points, moved, triangles, edges, np.arange(10),
                                   np.array([4.0, -2.0, 7.0]), np.array([0.0, -1.0, 0.0]) @ rotation + [4.0, -2.0, 7.0])
    assert m.finite
    assert m.volume_ratio == pytest.approx(1.0, abs=1e-12)
    assert m.max_stretch == pytest.approx(1.0, abs=1e-12) and m.max_squash == pytest.approx(1.0, abs=1e-12)
    rest = metrics.point_line_distance(points[:10], np.zeros(3), np.array([0.0, -1.0, 0.0])).mean()
    assert m.front_distance == pytest.approx(rest, abs=1e-12)


def test_point_line_distance_is_the_perpendicular_distance():
    a, b = np.array([0.0, 0.0, 0.0]), np.array([0.0, 2.0, 0.0])
    points = np.array([[3.0, 5.0, 4.0], [0.0, -7.0, 0.0], [-1.0, 0.0, 0.0]])
    np.testing.assert_allclose(metrics.point_line_distance(points, a, b), [5.0, 0.0, 1.0])


def test_front_of_upper_arm_keeps_the_anterior_side_between_its_fractions(tube):
    points, _, _ = tube
    gh, uh = np.array([0.0, 0.0, 0.0]), np.array([0.0, -20.0, 0.0])
    rows = metrics.front_of_upper_arm(points, gh, uh, np.array([0.0, 0.0, 1.0]), max_radius=5.0)
    assert rows.size > 0
    chosen = points[rows]
    along = -chosen[:, 1] / 20.0
    assert np.all((along >= 0.5) & (along <= 0.95))
    radial = chosen.copy()
    radial[:, 1] = 0.0
    cos = radial[:, 2] / np.linalg.norm(radial, axis=1)
    assert np.all(cos >= 0.5 - 1e-12), "within 60 degrees of the anterior direction"
    # and every such point is chosen
    all_radial = points.copy()
    all_radial[:, 1] = 0.0
    r = np.linalg.norm(all_radial, axis=1)
    expected = (-points[:, 1] / 20 >= 0.5) & (-points[:, 1] / 20 <= 0.95) & (r <= 5.0) & \
        (all_radial[:, 2] / np.maximum(r, 1e-12) >= 0.5)
    np.testing.assert_array_equal(rows, np.flatnonzero(expected))
