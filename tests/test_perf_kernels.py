"""Fast paths of the kernels against their reference computations (issue 7). No timings."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from usdarm.kernels import relax as krelax
from usdarm.kernels import skinning as kskinning


def _rotation(axis, angle):
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    x, y, z = axis
    c, s = np.cos(angle), np.sin(angle)
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def _xform(rotation, translation):
    m = np.eye(4)
    m[:3, :3] = rotation.T  # row vectors: p' = p @ m[:3, :3] + m[3, :3]
    m[3, :3] = translation
    return m


@pytest.fixture(scope="module")
def capsule():
    """A closed ellipsoid along z (2,562 vertices): joint 0 below z = -1.5, joint 1 above 1.5,
    blended between; the rest points (n, 3), triangles, joint indices and weights (n, 2)."""
    mesh = trimesh.creation.icosphere(subdivisions=4)
    points = np.asarray(mesh.vertices, dtype=np.float64) * [1.0, 1.0, 5.0]
    triangles = np.asarray(mesh.faces, dtype=np.int64)
    z = points[:, 2]
    w1 = np.clip((z + 1.5) / 3.0, 0.0, 1.0)
    indices = np.stack([np.zeros(len(z), np.int64), np.ones(len(z), np.int64)], axis=1)
    weights = np.stack([1.0 - w1, w1], axis=1)
    order = np.argsort(-weights, axis=1, kind="stable")
    indices = np.take_along_axis(indices, order, axis=1)
    weights = np.take_along_axis(weights, order, axis=1)
    return points, triangles, indices, weights


def _pose(points, indices, weights, xforms):
    prepared = kskinning.prepare_lbs(points, indices, weights)
    return kskinning.skin_prepared_lbs(prepared, xforms)


def test_delta_mush_compiled_equals_reference_bitwise(capsule):
    points, triangles, indices, weights = capsule
    rng = np.random.default_rng(7)
    xforms = np.stack([_xform(np.eye(3), [0.0, 0.0, 0.0]), _xform(_rotation([1, 0.2, 0], 1.1), [0.3, -0.2, 0.5])])
    moved = _pose(points, indices, weights, xforms) + 0.01 * rng.standard_normal(points.shape)
    for iterations in (0, 1, 2, 5):
        mush = krelax.DeltaMush(points, triangles, iterations)
        assert np.array_equal(mush.apply(moved), mush.apply_reference(moved))
        assert np.allclose(mush.apply(points), points, atol=1e-12 * np.abs(points).max())


def test_delta_mush_restricted_matches_full(capsule):
    points, triangles, indices, weights = capsule
    rigid = kskinning.rigid_influence(indices, weights)
    assert (rigid == 0).any() and (rigid == 1).any() and (rigid < 0).any()
    iterations = 4
    full = krelax.DeltaMush(points, triangles, iterations)
    restricted = krelax.DeltaMush(points, triangles, iterations, rigid_joint=rigid)
    assert 0 < len(restricted.affected) < len(points)
    scale = np.abs(points).max()
    for angle in (0.0, 0.4, 1.3):
        xforms = np.stack([
            _xform(_rotation([0, 1, 0.3], 0.2 * angle), [0.1 * angle, 0.0, 0.0]),
            _xform(_rotation([1, 0.2, 0], angle), [0.3, -0.2 * angle, 0.5]),
        ])
        moved = _pose(points, indices, weights, xforms)
        reference = full.apply_reference(moved)
        got = restricted.apply(moved, xforms)
        # the affected vertices: bitwise the unrestricted computation
        assert np.array_equal(got[restricted.affected], full.apply(moved)[restricted.affected])
        # the others: returned as they came in, which is Delta-Mush's result up to rounding
        outside = np.setdiff1d(np.arange(len(points)), restricted.affected)
        assert np.array_equal(got[outside], moved[outside])
        assert np.abs(got - reference).max() <= 1e-12 * scale


def test_delta_mush_restriction_needs_rigid_transforms(capsule):
    points, triangles, indices, weights = capsule
    rigid = kskinning.rigid_influence(indices, weights)
    full = krelax.DeltaMush(points, triangles, 3)
    restricted = krelax.DeltaMush(points, triangles, 3, rigid_joint=rigid)
    xforms = np.stack([_xform(np.eye(3), [0.0, 0.0, 0.0]), _xform(1.2 * np.eye(3), [0.0, 0.0, 0.0])])
    assert not krelax.rigid_transforms(xforms).all()
    moved = _pose(points, indices, weights, xforms)
    # a scaled joint: every vertex relaxed, as without the restriction (and without transforms)
    assert np.array_equal(restricted.apply(moved, xforms), full.apply(moved))
    assert np.array_equal(restricted.apply(moved), full.apply(moved))


def test_rigid_influence_and_transforms():
    indices = np.array([[2, 0], [1, 3], [0, 0], [4, 1]])
    weights = np.array([[1.0, 0.0], [0.5, 0.5], [0.0, 0.0], [1.0, 1e-9]])
    assert kskinning.rigid_influence(indices, weights).tolist() == [2, -1, -1, -1]
    xforms = np.stack([
        _xform(_rotation([1, 2, 3], 0.7), [1.0, 2.0, 3.0]),
        _xform(-np.eye(3), [0.0, 0.0, 0.0]),  # a reflection
        _xform(np.diag([1.0, 1.0, 1.001]), [0.0, 0.0, 0.0]),
    ])
    assert krelax.rigid_transforms(xforms).tolist() == [True, False, False]
