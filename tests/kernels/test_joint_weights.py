"""The paper's face binding (usdarm.kernels.joint_weights): faces to joints, vertex weights."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from usdarm.kernels import joint_weights as kjoint
from usdarm.kernels import meshes, skinning

from .test_skinning import assert_close_to_float32_oracle, random_affine, usdskel_points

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
    face_joint = kjoint.bind_faces_to_joints(
        points, counts, indices, CHAIN_JOINTS, CHAIN_PARENT, np.zeros(3)
    )
    np.testing.assert_array_equal(face_joint, expected)
    distances = kjoint.face_joint_distances(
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
    face_joint = kjoint.bind_faces_to_joints(points, counts, indices, CHAIN_JOINTS, CHAIN_PARENT)
    np.testing.assert_array_equal(face_joint, [1, 1, 0])


def test_delta_moves_underarm_face_from_arm_to_thorax():
    # Thorax root 0 at the origin, spine up to shoulder 1 at (0, 10, 0), humerus
    # out to elbow 2 at (15, 10, 0). A face under the arm at (4, 8, 0) is 2 from
    # the humerus but 4 from the spine, so it binds to the arm (the paper's case).
    joints = np.array([[0.0, 0.0, 0.0], [0.0, 10.0, 0.0], [15.0, 10.0, 0.0]])
    parent = np.array([-1, 0, 1])
    points, counts, indices = triangles_at([[4, 8, 0], [8, 11, 0], [-3, 5, 0]])
    without = kjoint.bind_faces_to_joints(points, counts, indices, joints, parent, [0, 0, 0])
    np.testing.assert_array_equal(without, [1, 1, 0])
    # delta(shoulder) = 3 lifts the humerus segment's distance to 5 > 4: thorax.
    # The face on top of the arm (1 from the humerus) stays on the arm.
    with_delta = kjoint.bind_faces_to_joints(points, counts, indices, joints, parent, [0, 3, 0])
    np.testing.assert_array_equal(with_delta, [0, 1, 0])


def test_joint_with_two_children_has_a_segment_per_child():
    # Root 0 with children 1 (along +x) and 2 (along +y), both leaves.
    joints = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [0.0, 10.0, 0.0]])
    parent = np.array([-1, 0, 0])
    points, counts, indices = triangles_at([[5, 1, 0], [1, 5, 0], [12, 0, 0], [0, 13, 0]])
    face_joint = kjoint.bind_faces_to_joints(points, counts, indices, joints, parent)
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
    dense = kjoint.dense_joint_weights(joint_indices, joint_weights, n_joints)
    edges = meshes.unique_edges(counts, indices)
    return np.abs(dense[edges[:, 0]] - dense[edges[:, 1]]).max()


def test_vertex_weights_count_faces_per_joint():
    points, counts, indices = quad_tube()
    face_joint = kjoint.bind_faces_to_joints(points, counts, indices, CHAIN_JOINTS, CHAIN_PARENT)
    joint_indices, joint_weights = kjoint.vertex_weights_from_faces(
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
    face_joint = kjoint.bind_faces_to_joints(points, counts, indices, CHAIN_JOINTS, CHAIN_PARENT)
    rigid = kjoint.vertex_weights_from_faces(len(points), counts, indices, face_joint, 3)
    smooth = kjoint.vertex_weights_from_faces(
        len(points), counts, indices, face_joint, 3, smoothing_iterations=10
    )
    rigid_jump = max_weight_jump(points, counts, indices, *rigid, 3)
    smooth_jump = max_weight_jump(points, counts, indices, *smooth, 3)
    assert rigid_jump == pytest.approx(0.5)
    assert smooth_jump < 0.5 * rigid_jump
    np.testing.assert_allclose(smooth[1].sum(axis=1), 1.0, rtol=1e-6)
    # Deterministic to the bit.
    again = kjoint.vertex_weights_from_faces(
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
    joint_indices, joint_weights = kjoint.vertex_weights_from_faces(
        11, counts, indices, face_joint, 5, max_influences=2
    )
    np.testing.assert_array_equal(joint_indices[0], [0, 1])
    np.testing.assert_allclose(joint_weights[0], [0.5, 0.5])
    # Vertex 3 belongs to face 1 only (joint 2).
    np.testing.assert_array_equal(joint_indices[3], [2, 0])
    np.testing.assert_array_equal(joint_weights[3], [1.0, 0.0])


def test_points_without_faces_take_the_fallback_joint():
    joint_indices, joint_weights = kjoint.vertex_weights_from_faces(
        4, [3], [0, 1, 2], [1], 2, max_influences=2, smoothing_iterations=3
    )
    np.testing.assert_array_equal(joint_indices[3], [0, 0])
    np.testing.assert_array_equal(joint_weights[3], [1.0, 0.0])
    np.testing.assert_array_equal(joint_indices[:3, 0], [1, 1, 1])


def test_paper_weights_skin_through_usdskel_like_ours():
    # End to end: the binding authored as UsdSkel influences plays identically.
    points, counts, indices = quad_tube()
    face_joint = kjoint.bind_faces_to_joints(points, counts, indices, CHAIN_JOINTS, CHAIN_PARENT)
    joint_indices, joint_weights = kjoint.vertex_weights_from_faces(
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
    face_joint = kjoint.bind_faces_to_joints(points, counts, indices, CHAIN_JOINTS, CHAIN_PARENT)
    rotation = np.eye(4)
    rotation[:3, :3] = Rotation.from_euler("z", 130, degrees=True).as_matrix().T  # row vectors
    to_elbow, from_elbow = np.eye(4), np.eye(4)
    to_elbow[3, :3], from_elbow[3, :3] = -CHAIN_JOINTS[1], CHAIN_JOINTS[1]
    flex = to_elbow @ rotation @ from_elbow
    xforms = np.stack([np.eye(4), flex, flex])
    edges = meshes.unique_edges(counts, indices)

    def max_stretch(iterations):
        influences = kjoint.vertex_weights_from_faces(
            len(points), counts, indices, face_joint, 3, smoothing_iterations=iterations
        )
        posed = skinning.skin_points_lbs(points, *influences, xforms)
        return meshes.edge_length_ratios(points, posed, edges).max()

    assert max_stretch(0) > 3.5
    assert max_stretch(10) < 0.6 * max_stretch(0)
