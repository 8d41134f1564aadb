"""Skinning kernels: LBS against UsdSkel as the oracle, the paper's face binding, vertex weights."""

import numpy as np
import pytest
from pxr import Gf, UsdSkel, Vt
from scipy.spatial.transform import Rotation

from usdarm.kernels import skinning

BACKENDS = ["numpy"] + (["numba"] if skinning.numba is not None else [])


def random_affine(rng, count):
    """(count, 4, 4) rotation * non-uniform scale + translation, row-vector convention."""
    xforms = np.zeros((count, 4, 4))
    rotation = Rotation.random(count, random_state=rng.integers(1 << 31)).as_matrix()
    scale = rng.uniform(0.5, 2.0, size=(count, 1, 3))
    xforms[:, :3, :3] = rotation * scale
    xforms[:, 3, :3] = rng.normal(scale=10.0, size=(count, 3))
    xforms[:, 3, 3] = 1.0
    return xforms


def random_influences(rng, n, k, n_joints):
    """Float32 data as USD stores it; weights deliberately do not sum to 1, some are 0."""
    points = rng.normal(scale=20.0, size=(n, 3)).astype(np.float32)
    indices = rng.integers(0, n_joints, size=(n, k)).astype(np.int32)
    weights = rng.uniform(0.0, 1.0, size=(n, k)).astype(np.float32)
    weights[rng.uniform(size=(n, k)) < 0.2] = 0.0
    return points, indices, weights


def usdskel_points(points, indices, weights, xforms, geom_bind):
    out = Vt.Vec3fArray.FromNumpy(points)
    ok = UsdSkel.SkinPointsLBS(
        Gf.Matrix4d(geom_bind),
        Vt.Matrix4dArray.FromNumpy(xforms),
        Vt.IntArray.FromNumpy(indices.reshape(-1)),
        Vt.FloatArray.FromNumpy(weights.reshape(-1)),
        indices.shape[1],
        out,
    )
    assert ok
    return np.array(out, dtype=np.float64)


def assert_close_to_float32_oracle(ours, reference, rel=1e-6):
    # UsdSkel accumulates in float32; compare relative to the data's magnitude,
    # since a coordinate near zero carries the rounding of much larger terms.
    scale = np.linalg.norm(reference, axis=1).max()
    error = np.linalg.norm(ours - reference, axis=1).max()
    assert error <= rel * scale, f"max error {error:.3g} vs scale {scale:.3g}"


# ------------------------------------------------------------------------- LBS


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("n, k, n_joints", [(500, 1, 3), (2000, 2, 12), (2000, 4, 40)])
def test_lbs_matches_usdskel(backend, n, k, n_joints):
    rng = np.random.default_rng(n * 100 + k)
    points, indices, weights = random_influences(rng, n, k, n_joints)
    xforms = random_affine(rng, n_joints)
    geom_bind = random_affine(rng, 1)[0]
    reference = usdskel_points(points, indices, weights, xforms, geom_bind)
    ours = skinning.skin_points_lbs(points, indices, weights, xforms, geom_bind, backend=backend)
    assert ours.dtype == np.float64 and ours.shape == (n, 3)
    assert_close_to_float32_oracle(ours, reference)


def test_lbs_does_not_normalize_weights_like_usdskel():
    points = np.array([[1.0, 2.0, 3.0]], dtype=np.float32)
    xforms = np.tile(np.eye(4), (2, 1, 1))
    xforms[1, 3, :3] = [10.0, 0.0, 0.0]
    indices = np.array([[0, 1]], dtype=np.int32)
    weights = np.array([[0.25, 0.25]], dtype=np.float32)
    reference = usdskel_points(points, indices, weights, xforms, np.eye(4))
    ours = skinning.skin_points_lbs(points, indices, weights, xforms, np.eye(4))
    np.testing.assert_allclose(ours, [[0.5 * 1 + 2.5, 1.0, 1.5]])
    np.testing.assert_allclose(ours, reference, rtol=1e-6)


def test_lbs_projective_geom_bind_divides_like_gf():
    rng = np.random.default_rng(7)
    points, indices, weights = random_influences(rng, 300, 2, 5)
    xforms = random_affine(rng, 5)
    geom_bind = random_affine(rng, 1)[0]
    geom_bind[:3, 3] = [0.001, -0.002, 0.0005]
    reference = usdskel_points(points, indices, weights, xforms, geom_bind)
    ours = skinning.skin_points_lbs(points, indices, weights, xforms, geom_bind)
    assert_close_to_float32_oracle(ours, reference)


def test_prepared_lbs_reuses_bind_data_across_frames():
    rng = np.random.default_rng(3)
    points, indices, weights = random_influences(rng, 1000, 4, 8)
    geom_bind = random_affine(rng, 1)[0]
    prepared = skinning.prepare_lbs(points, indices.reshape(-1), weights.reshape(-1), geom_bind)
    for _ in range(3):
        xforms = random_affine(rng, 8)
        direct = skinning.skin_points_lbs(points, indices, weights, xforms, geom_bind)
        for backend in BACKENDS:
            result = skinning.skin_prepared_lbs(prepared, xforms, backend=backend)
            np.testing.assert_allclose(result, direct, rtol=1e-12, atol=1e-9)


def test_prepared_lbs_keeps_usdskels_int32_indices_and_identity_bound_points_uncopied():
    """A bake holds the prepared data all through (a 490k-vertex skin: 15 MB for int64 indices,
    11 MB for a copy of the points): int32 indices as given stay the caller's array, and bind
    points that an identity geomBindTransform leaves bit for bit are the given points."""
    rng = np.random.default_rng(5)
    points, indices, weights = random_influences(rng, 500, 4, 8)
    points = points.astype(np.float64)  # (the rig's skin points: float64 arrays)
    points[0] = [-0.0, 1.0, 2.0]  # (a -0.0 comes out of [p, 1] @ I as +0.0: not the same bits)
    usd_indices = np.ascontiguousarray(indices, dtype=np.int32)
    prepared = skinning.prepare_lbs(points, usd_indices, weights)
    assert np.shares_memory(prepared.joint_indices, usd_indices)
    assert not np.shares_memory(prepared.bind_points, points) and np.array_equal(prepared.bind_points, points)
    points[0, 0] = 0.0
    prepared = skinning.prepare_lbs(points, indices.astype(np.int64), weights, np.eye(4))
    assert prepared.joint_indices.dtype == np.int32 and np.array_equal(prepared.joint_indices, indices)
    assert np.shares_memory(prepared.bind_points, points)
    xforms = random_affine(rng, 8)
    for backend in BACKENDS:
        np.testing.assert_array_equal(skinning.skin_prepared_lbs(prepared, xforms, backend=backend),
                                      skinning.skin_points_lbs(points, indices, weights, xforms, np.eye(4), backend=backend))
    # UsdSkel's float32 weights are kept as given and skin as their exact float64 widening does
    weights32 = weights.astype(np.float32)
    prepared32 = skinning.prepare_lbs(points, usd_indices, weights32)
    assert np.shares_memory(prepared32.joint_weights, weights32)
    for backend in BACKENDS:
        np.testing.assert_array_equal(
            skinning.skin_prepared_lbs(prepared32, xforms, backend=backend),
            skinning.skin_points_lbs(points, indices, weights32.astype(np.float64), xforms, backend=backend))
    # moved by the transform: its own array
    assert not np.shares_memory(skinning.prepare_lbs(points, indices, weights, random_affine(rng, 1)[0]).bind_points, points)
    with pytest.raises(ValueError, match="32 bits"):
        skinning.prepare_lbs(points, np.full(indices.shape, 2**31, dtype=np.int64), weights)


def test_lbs_rejects_out_of_range_joint_like_usdskel():
    points = np.zeros((2, 3))
    with pytest.raises(ValueError, match="out of range"):
        skinning.skin_points_lbs(points, [[0], [3]], [[1.0], [0.0]], np.tile(np.eye(4), (3, 1, 1)))
    with pytest.raises(ValueError, match="negative"):
        skinning.skin_points_lbs(points, [[0], [-1]], [[1.0], [1.0]], np.tile(np.eye(4), (3, 1, 1)))


def test_skin_normals_match_usdskel():
    rng = np.random.default_rng(11)
    n, k, n_joints = 1000, 3, 10
    _, indices, weights = random_influences(rng, n, k, n_joints)
    normals = rng.normal(size=(n, 3)).astype(np.float32)
    xforms = random_affine(rng, n_joints)
    geom_bind = random_affine(rng, 1)[0]

    def inverse_transpose(m):
        return np.swapaxes(np.linalg.inv(m[..., :3, :3]), -1, -2)

    reference = Vt.Vec3fArray.FromNumpy(normals)
    assert UsdSkel.SkinNormalsLBS(
        Gf.Matrix3d(inverse_transpose(geom_bind)),
        Vt.Matrix3dArray.FromNumpy(inverse_transpose(xforms)),
        Vt.IntArray.FromNumpy(indices.reshape(-1)),
        Vt.FloatArray.FromNumpy(weights.reshape(-1)),
        k,
        reference,
    )
    ours = skinning.skin_normals_lbs(normals, indices, weights, xforms, geom_bind)
    # Renormalization amplifies float32 rounding where the blended normal is short.
    np.testing.assert_allclose(ours, np.array(reference), atol=1e-5)
    moved = np.any(weights > 0, axis=1)
    np.testing.assert_allclose(np.linalg.norm(ours[moved], axis=1), 1.0, rtol=1e-12)


# ---------------------------------------------------------------- face binding


def test_displacement_smoothing_averages_in_rest_space_and_keeps_zero_and_constants():
    from usdarm.kernels.skinning import displacement_smoothing

    g = np.linspace(0.0, 1.0, 11)
    x, y = np.meshgrid(g, g, indexing="ij")
    points = np.c_[x.ravel(), y.ravel(), np.zeros(121)]
    idx = np.arange(121).reshape(11, 11)
    edges = np.concatenate([np.c_[idx[:-1].ravel(), idx[1:].ravel()], np.c_[idx[:, :-1].ravel(), idx[:, 1:].ravel()]])
    # every vertex bound: a constant displacement comes back unchanged (rows sum to 1)
    rows, bound, weights = displacement_smoothing(points, edges, np.arange(121), 2.5)
    assert np.array_equal(rows, np.arange(121))
    np.testing.assert_allclose(weights @ np.ones((121, 3)), 1.0, atol=1e-12)
    # one corner bound: only vertices within 2.5 edges of it get a share, less than its own
    rows, bound, weights = displacement_smoothing(points, edges, np.array([0]), 2.5)
    share = weights @ np.array([[1.0, 0.0, 0.0]])
    assert set(rows.tolist()) == set(np.flatnonzero(np.linalg.norm(points - points[0], axis=1) <= 0.25).tolist())
    assert np.all(share[:, 0] > 0.0) and np.all(share[:, 0] <= 1.0)
    np.testing.assert_array_equal(weights @ np.zeros((1, 3)), 0.0)
