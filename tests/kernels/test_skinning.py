"""Skinning kernels: LBS against UsdSkel as the oracle, the paper's face binding, vertex weights."""

import numpy as np
import pytest
from pxr import Gf, UsdSkel, Vt
from scipy.spatial.transform import Rotation

from usdarm.kernels import meshes, skinning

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


def triangles_at(centroids, size=0.1):
    """One small triangle per requested centroid: points, counts, indices."""
    offsets = size * np.array([[1.0, 0.0, 0.0], [-0.5, 0.8, 0.0], [-0.5, -0.8, 0.0]])
    points = (np.asarray(centroids, dtype=float)[:, None, :] + offsets).reshape(-1, 3)
    return points, np.full(len(centroids), 3), np.arange(len(points))


# A straight 3-joint chain along x: 0 --10-- 1 --10-- 2 (leaf).
CHAIN_JOINTS = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [20.0, 0.0, 0.0]])
CHAIN_PARENT = np.array([-1, 0, 1])


def test_face_binding_on_a_chain():
    centroids = [[5, 1, 0], [15, 1, 0], [-3, 0, 0], [9, 4, 0], [11, 4, 0], [25, 0, 0]]
    # [25, 0, 0] lies beyond the leaf: joint 1 (via |f_c - child|) and joint 2 tie
    # at 5, and the leaf takes it.
    expected = [0, 1, 0, 0, 1, 2]
    points, counts, indices = triangles_at(centroids)
    face_joint = skinning.bind_faces_to_joints(
        points, counts, indices, CHAIN_JOINTS, CHAIN_PARENT, np.zeros(3)
    )
    np.testing.assert_array_equal(face_joint, expected)
    distances = skinning.face_joint_distances(
        meshes.face_centroids(points, counts, indices), CHAIN_JOINTS, CHAIN_PARENT
    )
    np.testing.assert_allclose(distances[0], [1.0, np.hypot(5, 1), np.hypot(15, 1)])
    np.testing.assert_allclose(distances[5], [15.0, 5.0, 5.0])


def test_face_binding_accepts_any_polygon_size():
    # A quad and a pentagon around x = 15 (on bone 1), a triangle near x = 3 (bone 0).
    points = np.array(
        [[14, 1, -1], [16, 1, -1], [16, 1, 1], [14, 1, 1],
         [15, -2, 0], [16, -1.5, 0.5], [15.5, -1, 1], [14.5, -1, 1], [14, -1.5, 0.5],
         [2, 2, 0], [4, 2, 0], [3, 2, 1]], dtype=float,
    )
    counts = [4, 5, 3]
    indices = np.arange(12)
    face_joint = skinning.bind_faces_to_joints(points, counts, indices, CHAIN_JOINTS, CHAIN_PARENT)
    np.testing.assert_array_equal(face_joint, [1, 1, 0])


def test_delta_moves_underarm_face_from_arm_to_thorax():
    # Thorax root 0 at the origin, spine up to shoulder 1 at (0, 10, 0), humerus
    # out to elbow 2 at (15, 10, 0). A face under the arm at (4, 8, 0) is 2 from
    # the humerus but 4 from the spine, so it binds to the arm (the paper's case).
    joints = np.array([[0.0, 0.0, 0.0], [0.0, 10.0, 0.0], [15.0, 10.0, 0.0]])
    parent = np.array([-1, 0, 1])
    points, counts, indices = triangles_at([[4, 8, 0], [8, 11, 0], [-3, 5, 0]])
    without = skinning.bind_faces_to_joints(points, counts, indices, joints, parent, [0, 0, 0])
    np.testing.assert_array_equal(without, [1, 1, 0])
    # delta(shoulder) = 3 lifts the humerus segment's distance to 5 > 4: thorax.
    # The face on top of the arm (1 from the humerus) stays on the arm.
    with_delta = skinning.bind_faces_to_joints(points, counts, indices, joints, parent, [0, 3, 0])
    np.testing.assert_array_equal(with_delta, [0, 1, 0])


def test_joint_with_two_children_has_a_segment_per_child():
    # Root 0 with children 1 (along +x) and 2 (along +y), both leaves.
    joints = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [0.0, 10.0, 0.0]])
    parent = np.array([-1, 0, 0])
    points, counts, indices = triangles_at([[5, 1, 0], [1, 5, 0], [12, 0, 0], [0, 13, 0]])
    face_joint = skinning.bind_faces_to_joints(points, counts, indices, joints, parent)
    np.testing.assert_array_equal(face_joint, [0, 0, 1, 2])


# -------------------------------------------------------------- vertex weights


def quad_tube(n_along=20, n_around=8, length=20.0, radius=2.0):
    """An open cylinder of quads along x (skin of a straight limb)."""
    x = np.linspace(0.0, length, n_along + 1)
    angle = 2.0 * np.pi * np.arange(n_around) / n_around
    points = np.stack(
        [np.repeat(x, n_around), np.tile(radius * np.cos(angle), n_along + 1),
         np.tile(radius * np.sin(angle), n_along + 1)], axis=1,
    )
    ring, step = np.meshgrid(np.arange(n_along), np.arange(n_around), indexing="ij")
    a = ring * n_around + step
    b = ring * n_around + (step + 1) % n_around
    quads = np.stack([a, b, b + n_around, a + n_around], axis=-1).reshape(-1, 4)
    return points, np.full(len(quads), 4), quads.reshape(-1)


def max_weight_jump(points, counts, indices, joint_indices, joint_weights, n_joints):
    dense = skinning.dense_joint_weights(joint_indices, joint_weights, n_joints)
    edges = meshes.unique_edges(counts, indices)
    return np.abs(dense[edges[:, 0]] - dense[edges[:, 1]]).max()


def test_vertex_weights_count_faces_per_joint():
    points, counts, indices = quad_tube()
    face_joint = skinning.bind_faces_to_joints(points, counts, indices, CHAIN_JOINTS, CHAIN_PARENT)
    joint_indices, joint_weights = skinning.vertex_weights_from_faces(
        len(points), counts, indices, face_joint, 3, max_influences=4
    )
    assert joint_indices.dtype == np.int32 and joint_weights.dtype == np.float32
    assert joint_indices.shape == (len(points), 4)
    np.testing.assert_allclose(joint_weights.sum(axis=1), 1.0, rtol=1e-6)
    assert np.all(np.diff(joint_weights, axis=1) <= 0.0)
    # Ring 10 sits at x = 10, the seam between bones 0 and 1: two faces each side.
    seam = np.arange(10 * 8, 11 * 8)
    np.testing.assert_array_equal(joint_indices[seam, :2], np.tile([0, 1], (8, 1)))
    np.testing.assert_allclose(joint_weights[seam, :2], 0.5)
    # Away from seams the binding is rigid; padding is index 0, weight 0.
    np.testing.assert_array_equal(joint_indices[5 * 8, :], [0, 0, 0, 0])
    np.testing.assert_array_equal(joint_weights[5 * 8, :], [1, 0, 0, 0])


def test_smoothing_spreads_the_seam():
    points, counts, indices = quad_tube()
    face_joint = skinning.bind_faces_to_joints(points, counts, indices, CHAIN_JOINTS, CHAIN_PARENT)
    rigid = skinning.vertex_weights_from_faces(len(points), counts, indices, face_joint, 3)
    smooth = skinning.vertex_weights_from_faces(
        len(points), counts, indices, face_joint, 3, smoothing_iterations=10
    )
    rigid_jump = max_weight_jump(points, counts, indices, *rigid, 3)
    smooth_jump = max_weight_jump(points, counts, indices, *smooth, 3)
    assert rigid_jump == pytest.approx(0.5)
    assert smooth_jump < 0.5 * rigid_jump
    np.testing.assert_allclose(smooth[1].sum(axis=1), 1.0, rtol=1e-6)
    # Deterministic to the bit.
    again = skinning.vertex_weights_from_faces(
        len(points), counts, indices, face_joint, 3, smoothing_iterations=10
    )
    np.testing.assert_array_equal(again[0], smooth[0])
    np.testing.assert_array_equal(again[1], smooth[1])


def test_top_influences_truncate_renormalize_and_break_ties_by_joint():
    # One vertex shared by 5 faces on 5 joints, but a 2-influence budget: all tie
    # at 1/5, so the two lowest joints win and renormalize to 1/2 each.
    points = np.zeros((11, 3))
    counts = np.full(5, 3)
    indices = np.array([[0, 1 + 2 * f, 2 + 2 * f] for f in range(5)]).reshape(-1)
    face_joint = np.array([4, 2, 0, 3, 1])
    joint_indices, joint_weights = skinning.vertex_weights_from_faces(
        11, counts, indices, face_joint, 5, max_influences=2
    )
    np.testing.assert_array_equal(joint_indices[0], [0, 1])
    np.testing.assert_allclose(joint_weights[0], [0.5, 0.5])
    # Vertex 3 belongs to face 1 only (joint 2).
    np.testing.assert_array_equal(joint_indices[3], [2, 0])
    np.testing.assert_array_equal(joint_weights[3], [1.0, 0.0])


def test_points_without_faces_take_the_fallback_joint():
    joint_indices, joint_weights = skinning.vertex_weights_from_faces(
        4, [3], [0, 1, 2], [1], 2, max_influences=2, smoothing_iterations=3
    )
    np.testing.assert_array_equal(joint_indices[3], [0, 0])
    np.testing.assert_array_equal(joint_weights[3], [1.0, 0.0])
    np.testing.assert_array_equal(joint_indices[:3, 0], [1, 1, 1])


def test_paper_weights_skin_through_usdskel_like_ours():
    # End to end: the binding authored as UsdSkel influences plays identically.
    points, counts, indices = quad_tube()
    face_joint = skinning.bind_faces_to_joints(points, counts, indices, CHAIN_JOINTS, CHAIN_PARENT)
    joint_indices, joint_weights = skinning.vertex_weights_from_faces(
        len(points), counts, indices, face_joint, 3, smoothing_iterations=4
    )
    xforms = random_affine(np.random.default_rng(5), 3)
    points32 = points.astype(np.float32)
    reference = usdskel_points(points32, joint_indices, joint_weights, xforms, np.eye(4))
    ours = skinning.skin_points_lbs(points32, joint_indices, joint_weights, xforms)
    assert_close_to_float32_oracle(ours, reference)


def test_smoothing_eases_elbow_stretch_at_130_degrees():
    # Flex the chain 130 degrees about z at joint 1. With the paper's rigid
    # binding the one ring across the seam stretches to several times its length.
    points, counts, indices = quad_tube(n_along=40, n_around=16)
    face_joint = skinning.bind_faces_to_joints(points, counts, indices, CHAIN_JOINTS, CHAIN_PARENT)
    rotation = np.eye(4)
    rotation[:3, :3] = Rotation.from_euler("z", 130, degrees=True).as_matrix().T  # row vectors
    to_elbow, from_elbow = np.eye(4), np.eye(4)
    to_elbow[3, :3], from_elbow[3, :3] = -CHAIN_JOINTS[1], CHAIN_JOINTS[1]
    flex = to_elbow @ rotation @ from_elbow
    xforms = np.stack([np.eye(4), flex, flex])
    edges = meshes.unique_edges(counts, indices)

    def max_stretch(iterations):
        influences = skinning.vertex_weights_from_faces(
            len(points), counts, indices, face_joint, 3, smoothing_iterations=iterations
        )
        posed = skinning.skin_points_lbs(points, *influences, xforms)
        return meshes.edge_length_ratios(points, posed, edges).max()

    assert max_stretch(0) > 3.5
    assert max_stretch(10) < 0.6 * max_stretch(0)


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
