"""kernels.self_intersect: crossing triangles of one mesh, against hand-made cases and MeshLab."""

import numpy as np
import pytest
import trimesh

from usdarm.kernels import self_intersect as kself


def test_two_crossing_triangles_are_both_flagged():
    points = np.array([[0, 0, 0], [2, 0, 0], [0, 2, 0], [0.5, 0.5, -1], [0.5, 0.5, 1], [1.5, 1.5, 0.2]], float)
    hit = kself.crossing_faces(points, np.array([[0, 1, 2], [3, 4, 5]]))
    assert hit.tolist() == [True, True]


def test_apart_or_sharing_a_vertex_is_not_a_crossing():
    apart = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [0, 1, 1]], float)
    assert not kself.crossing_faces(apart, np.array([[0, 1, 2], [3, 4, 5]])).any()
    # a fan folded through itself around a shared vertex: a fold, not a crossing
    shared = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.5, 0.5, -1], [0.5, 0.5, 1]], float)
    assert not kself.crossing_faces(shared, np.array([[0, 1, 2], [0, 3, 4]])).any()


def test_closed_sphere_has_none_and_a_pushed_in_cap_crosses():
    sphere = trimesh.creation.icosphere(subdivisions=3)
    points, faces = np.array(sphere.vertices), np.array(sphere.faces)
    assert not kself.crossing_faces(points, faces).any()
    dented = points.copy()
    cap = points[:, 2] > 0.8
    dented[cap, 2] -= 1.9  # the cap goes down through the sphere's bottom
    hit = kself.crossing_faces(dented, faces)
    assert 0 < hit.sum() < len(faces)
    # the bottom faces it goes through cross, the faces of the upper half that did not move do not
    assert hit[points[faces][:, :, 2].max(axis=1) < -0.7].any()
    assert not hit[(points[faces][:, :, 2].min(axis=1) > 0.0) & (points[faces][:, :, 2].max(axis=1) < 0.7)].any()


def test_agrees_with_meshlab_on_a_crumpled_mesh():
    pymeshlab = pytest.importorskip("pymeshlab")
    sphere = trimesh.creation.icosphere(subdivisions=4)
    points, faces = np.array(sphere.vertices), np.array(sphere.faces)
    rng = np.random.default_rng(3)
    crumpled = points + 0.03 * rng.standard_normal(points.shape)  # half an edge
    mine = kself.crossing_faces(crumpled, faces)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(crumpled, faces))
    ms.compute_selection_by_self_intersections_per_face()
    theirs = ms.current_mesh().face_selection_array()
    assert theirs.sum() > 20
    # a subset: MeshLab also flags neighbours (sharing a vertex) folded through each other, which
    # on a crumpled mesh are about 40 % of its faces (690 vs 437 here; on the baked skins 1-5 %)
    assert not (mine & ~theirs).any()
    assert mine.sum() >= 0.55 * theirs.sum()


def test_agrees_with_meshlab_on_two_overlapping_spheres():
    pymeshlab = pytest.importorskip("pymeshlab")
    sphere = trimesh.creation.icosphere(subdivisions=3)
    v, f = np.array(sphere.vertices), np.array(sphere.faces)
    points = np.vstack([v, v @ trimesh.transformations.random_rotation_matrix(np.random.default_rng(1).random(3))[:3, :3] + [1.1, 0.2, 0.1]])
    faces = np.vstack([f, f + len(v)])
    mine = kself.crossing_faces(points, faces)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(points, faces))
    ms.compute_selection_by_self_intersections_per_face()
    theirs = ms.current_mesh().face_selection_array()
    assert theirs.sum() > 20
    assert np.array_equal(mine, theirs)


def test_beyond_rest_counts_only_new_crossings():
    sphere = trimesh.creation.icosphere(subdivisions=3)
    points, faces = np.array(sphere.vertices), np.array(sphere.faces)
    dented = points.copy()
    dented[points[:, 2] > 0.8, 2] -= 1.9
    assert kself.crossing_count_beyond(dented, dented, faces) == 0
    assert kself.crossing_count_beyond(points, dented, faces) == kself.crossing_faces(dented, faces).sum()
