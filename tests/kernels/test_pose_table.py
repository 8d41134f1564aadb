"""Pose coordinates and the pose grid: round trips, multilinear weights, what the grid refuses."""

import numpy as np
import pytest

from usdarm.kernels.pose_table import (PoseGrid, add_quantized, pose_coordinates, relative_from_coordinates,
                                      rotation_vector)


def _rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return (np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k).T  # row vectors


@pytest.mark.parametrize("angle", [0.0, 1e-9, 0.3, 2.0, 3.1])
def test_rotation_vector_is_axis_times_angle(angle):
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    assert np.allclose(rotation_vector(_rotation(axis, angle)), axis * angle, atol=1e-12)


def test_coordinates_round_trip_a_rigid_transform():
    rng = np.random.default_rng(3)
    pivot = np.array([1.0, -20.0, 3.0])
    for _ in range(20):
        relative = np.eye(4)
        relative[:3, :3] = _rotation(rng.normal(size=3), rng.uniform(0.0, 3.0))
        relative[3, :3] = rng.normal(size=3) * 10.0
        q = pose_coordinates(relative, pivot, 25.0)
        assert np.allclose(relative_from_coordinates(q, pivot, 25.0), relative, atol=1e-10)


def test_a_hinge_about_the_pivot_has_no_displacement():
    centre = np.array([0.0, -25.0, 0.0])
    for angle in (0.2, 1.0):
        relative = np.eye(4)
        relative[:3, :3] = _rotation([0, 0, 1], angle)
        relative[3, :3] = centre - centre @ relative[:3, :3]
        assert np.allclose(pose_coordinates(relative, centre, 25.0)[3:], 0.0, atol=1e-14)


def _line_poses(n=7):
    direction = np.array([0.2, 0.1, 0.9, 0.0, 0.3, 0.0])
    return np.outer(np.linspace(-1.0, 1.0, n), direction / np.linalg.norm(direction)), direction


def test_grid_on_a_line_has_one_axis_and_interpolates_linear_functions_exactly():
    poses, _ = _line_poses()
    grid = PoseGrid.covering(poses, 0.25, 64)
    assert grid.axes.shape == (1, 6) and grid.nodes == grid.counts[0] >= 9
    values = grid.node_coordinates() @ np.arange(1.0, 7.0)  # any linear function of the pose
    for q in np.linspace(poses[0], poses[-1], 13):
        nodes, weights = grid.cell(q)
        assert weights.sum() == pytest.approx(1.0) and np.all(weights >= 0.0)
        assert weights @ values[nodes] == pytest.approx(q @ np.arange(1.0, 7.0), abs=1e-12)


def test_grid_nodes_are_exact_and_the_grid_refuses_poses_off_it_or_outside():
    poses, direction = _line_poses()
    grid = PoseGrid.covering(poses, 0.25, 64)
    for j, q in enumerate(grid.node_coordinates()):
        nodes, weights = grid.cell(q)
        assert weights[list(nodes).index(j)] == pytest.approx(1.0)
    off = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0]) - direction * direction[3] / (direction @ direction)
    assert grid.cell(poses[3] + 1e-3 * off / np.linalg.norm(off)) is None  # off the line
    assert grid.cell(poses[-1] * 1.1) is None  # beyond the range


def test_grid_of_two_axes_and_the_node_limit():
    rng = np.random.default_rng(0)
    plane = np.linalg.qr(rng.normal(size=(6, 2)))[0].T  # (2, 6) orthonormal
    poses = rng.uniform(-1.0, 1.0, size=(40, 2)) @ plane
    grid = PoseGrid.covering(poses, 0.1, 30)
    assert grid.axes.shape == (2, 6) and grid.nodes <= 30
    values = grid.node_coordinates() @ np.arange(6.0)
    for q in poses:
        nodes, weights = grid.cell(q)
        assert len(nodes) == 4 and weights @ values[nodes] == pytest.approx(q @ np.arange(6.0), abs=1e-12)


def test_still_poses_make_one_node_and_too_many_axes_none():
    grid = PoseGrid.covering(np.tile(np.arange(6.0), (5, 1)), 0.1, 64)
    assert grid.nodes == 1
    nodes, weights = grid.cell(np.arange(6.0))
    assert list(nodes) == [0] and list(weights) == [1.0]
    assert grid.cell(np.arange(6.0) + 1e-3) is None
    assert PoseGrid.covering(np.random.default_rng(1).normal(size=(30, 6)), 0.5, 64) is None


def test_an_end_pose_moved_by_rounding_is_still_on_a_thin_axis():
    """A grid whose second axis spans 0.002 (two nodes): the poses at its ends, moved 1e-11 past
    them (the Evaluator rounds D to 2^-40, which moves a pose's coordinates by ~1e-12 and put one
    of the sample's deltoid poses 1.4e-9 of a cell outside its grid), still get their cell; a pose
    beyond the range by more than the residual does not."""
    rng = np.random.default_rng(5)
    basis = np.linalg.qr(rng.normal(size=(6, 2)))[0].T  # (2, 6) orthonormal
    z = np.stack([np.linspace(0.0, 1.0, 9), 0.002 * (np.arange(9) % 2)], axis=1)
    poses = z @ basis
    grid = PoseGrid.covering(poses, 0.25, 64)
    assert grid.axes.shape == (2, 6) and grid.counts[1] == 2 and grid.step[1] < 0.0021
    centre = grid.center + (grid.low + 0.5 * (grid.counts - 1) * grid.step) @ grid.axes
    for q in poses:
        outward = (q - centre) / np.linalg.norm(q - centre)
        cell = grid.cell(q + 1e-11 * outward)
        assert cell is not None and cell[1].sum() == pytest.approx(1.0)
    beyond = grid.center + (grid.low - np.array([0.0, 3.0 * grid.residual])) @ grid.axes
    assert grid.cell(beyond) is None


def test_add_quantized_gives_numpy_s_per_node_blend_exactly():
    """The compiled blend is, bit for bit, numpy's node by node: each node's steps times the scale
    rounded to float32, times its weight, added in node order; a node of weight 0 adds nothing
    (not even 0.0 onto -0.0)."""
    rng = np.random.default_rng(5)
    steps = rng.integers(-32767, 32768, size=(9, 40, 3)).astype(np.int16)
    scale = 3.7e-6
    points = rng.normal(size=(40, 3))
    points[0, 0] = -0.0
    nodes = np.array([4, 0, 7, 2], dtype=np.int64)
    weights = np.array([0.5, 0.0, 0.3125, 0.1875])
    expected = points.copy()
    for node, weight in zip(nodes, weights):
        if weight != 0.0:
            expected += weight * (steps[node] * scale).astype(np.float32)
    ours = points.copy()
    add_quantized(ours, steps, nodes, weights, scale)
    assert ours.tobytes() == expected.tobytes()
    still = np.full((40, 3), -0.0)
    add_quantized(still, steps, nodes[1:2], weights[1:2], scale)
    assert np.all(np.signbit(still))
