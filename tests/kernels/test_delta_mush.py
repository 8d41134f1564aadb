"""Delta-Mush smoothing of a deformed skin (usdarm.kernels.delta_mush): exact at rest and under
rigid motion, the compiled per-frame work equal to its numpy / scipy reference."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from usdarm.kernels import delta_mush as kdelta_mush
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
        mush = kdelta_mush.DeltaMush(points, triangles, iterations)
        assert np.array_equal(mush.apply(moved), mush.apply_reference(moved))
        assert np.allclose(mush.apply(points), points, atol=1e-12 * np.abs(points).max())


def test_delta_mush_restricted_matches_full(capsule):
    points, triangles, indices, weights = capsule
    rigid = kskinning.rigid_influence(indices, weights)
    assert (rigid == 0).any() and (rigid == 1).any() and (rigid < 0).any()
    iterations = 4
    full = kdelta_mush.DeltaMush(points, triangles, iterations)
    restricted = kdelta_mush.DeltaMush(points, triangles, iterations, rigid_joint=rigid)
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


def test_delta_mush_overwrite_writes_the_same_values_into_the_given_points(capsule):
    points, triangles, indices, weights = capsule
    rigid = kskinning.rigid_influence(indices, weights)
    xforms = np.stack([_xform(np.eye(3), [0.0, 0.0, 0.0]), _xform(_rotation([1, 0.2, 0], 0.9), [0.3, -0.2, 0.5])])
    moved = _pose(points, indices, weights, xforms)
    for iterations in (0, 1, 4):
        for mush in (kdelta_mush.DeltaMush(points, triangles, iterations),
                     kdelta_mush.DeltaMush(points, triangles, iterations, rigid_joint=rigid)):
            expected = mush.apply(moved, xforms)
            given = moved.copy()
            got = mush.apply(given, xforms, overwrite=True)
            assert np.array_equal(got, expected)
            # no copy but where no smoothing ran (its result then is its input, read to the end)
            assert (np.shares_memory(got, given) and np.array_equal(given, expected)) == (iterations > 0)


def test_delta_mush_restriction_needs_rigid_transforms(capsule):
    points, triangles, indices, weights = capsule
    rigid = kskinning.rigid_influence(indices, weights)
    full = kdelta_mush.DeltaMush(points, triangles, 3)
    restricted = kdelta_mush.DeltaMush(points, triangles, 3, rigid_joint=rigid)
    xforms = np.stack([_xform(np.eye(3), [0.0, 0.0, 0.0]), _xform(1.2 * np.eye(3), [0.0, 0.0, 0.0])])
    assert not kdelta_mush.rigid_transforms(xforms).all()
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
    assert kdelta_mush.rigid_transforms(xforms).tolist() == [True, False, False]


def _umbrella_by_scipy(n_points, triangles, step=0.5):
    """umbrella_operator as it was built: a COO of the 6t directed corner pairs, then scipy."""
    import scipy.sparse

    tri = np.asarray(triangles, dtype=np.int64)
    i = np.concatenate([tri[:, 0], tri[:, 1], tri[:, 2], tri[:, 1], tri[:, 2], tri[:, 0]])
    j = np.concatenate([tri[:, 1], tri[:, 2], tri[:, 0], tri[:, 0], tri[:, 1], tri[:, 2]])
    adjacency = scipy.sparse.coo_matrix((np.ones(i.size), (i, j)), shape=(n_points, n_points)).tocsr()
    adjacency.data[:] = 1.0
    degree = np.asarray(adjacency.sum(axis=1)).reshape(-1)
    inverse = np.divide(1.0, degree, out=np.zeros_like(degree), where=degree > 0)
    keep = np.where(degree > 0, 1.0 - step, 1.0)
    return (scipy.sparse.diags(keep) + scipy.sparse.diags(step * inverse) @ adjacency).tocsr()


def test_umbrella_operator_is_scipys_entry_for_entry(capsule):
    """The compiled CSR build is the scipy construction's matrix, in its entry order (the
    order the smoothing sums in), also with degenerate triangles (a repeated corner: the
    vertex its own neighbour), unused vertices and steps that zero the diagonal or the rest."""
    points, triangles = capsule[:2]
    rng = np.random.default_rng(7)
    odd = rng.integers(0, 30, size=(60, 3))
    odd[:5, 1] = odd[:5, 0]
    odd[5] = 7
    for n, tri, step in ((len(points), triangles, 0.5), (40, odd, 0.5), (40, odd, 0.3), (40, odd, 1.0),
                         (40, odd, 0.0)):
        got, want = kdelta_mush.umbrella_operator(n, tri, step), _umbrella_by_scipy(n, tri, step)
        for name in ("indptr", "indices", "data"):
            assert np.array_equal(getattr(got, name), getattr(want, name)), (n, step, name)


def test_delta_mush_frame_neighbours_and_detail_as_numpy_computes_them(capsule):
    """__init__'s compiled frame neighbours and blockwise rest detail are the numpy ones."""
    points, triangles = capsule[:2]
    mush = kdelta_mush.DeltaMush(points, triangles, 4)
    n = len(points)
    first = np.full(n, -1, dtype=np.int64)
    for a, b in ((0, 1), (1, 2), (2, 0)):
        unset = first[triangles[:, a]] < 0
        first[triangles[unset, a]] = triangles[unset, b]
    assert np.array_equal(mush.neighbour, np.where(first >= 0, first, np.arange(n)))
    smooth = mush._smooth_reference(points)
    want = np.einsum("nij,nj->ni", mush._frames(smooth), points - smooth)
    old_block = kdelta_mush.DeltaMush._DELTA_BLOCK
    try:
        kdelta_mush.DeltaMush._DELTA_BLOCK = 1000  # several blocks, the last one short
        blocked = kdelta_mush.DeltaMush(points, triangles, 4).delta
    finally:
        kdelta_mush.DeltaMush._DELTA_BLOCK = old_block
    assert np.array_equal(mush.delta, want)
    assert np.array_equal(blocked, want)


@pytest.mark.parametrize("iterations", [1, 4, 10])
def test_delta_mush_of_a_rigidly_moved_mesh_is_the_rigid_motion(capsule, iterations):
    """The umbrella operator's rows sum to 1 and the detail frames turn with the mesh, so
    Delta-Mush of a rigidly moved mesh is that motion of the rest mesh (to rounding), while a
    mesh with noise added is smoothed (so the property is not the identity)."""
    points, triangles, _, _ = capsule
    mush = kdelta_mush.DeltaMush(points, triangles, iterations)
    motion = _xform(_rotation([0.3, -1.0, 0.4], 2.2), [5.0, -3.0, 12.0])
    moved = points @ motion[:3, :3] + motion[3, :3]
    scale = np.abs(moved).max()
    np.testing.assert_allclose(mush.apply(moved), moved, rtol=0, atol=1e-12 * scale)
    noisy = moved + 0.02 * np.random.default_rng(3).standard_normal(moved.shape)
    assert np.abs(mush.apply(noisy) - noisy).max() > 0.005
