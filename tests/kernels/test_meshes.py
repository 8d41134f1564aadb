"""Mesh utilities: topology checks on hand-made solids, volume and normals vs analytic values."""

import numpy as np
import pytest
import trimesh

from usdarm.kernels import meshes

# Unit cube [0, 1]^3, quads wound counter-clockwise seen from outside.
CUBE_POINTS = np.array(
    [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]],
    dtype=np.float64,
)
CUBE_QUADS = np.array(
    [
        [0, 3, 2, 1],  # z = 0, normal -z
        [4, 5, 6, 7],  # z = 1, +z
        [0, 1, 5, 4],  # y = 0, -y
        [2, 3, 7, 6],  # y = 1, +y
        [1, 2, 6, 5],  # x = 1, +x
        [0, 4, 7, 3],  # x = 0, -x
    ]
)


def cube_topology(quads=CUBE_QUADS):
    return np.full(len(quads), 4), np.asarray(quads).reshape(-1)


def test_triangulate_keeps_winding_and_source_face():
    counts = np.array([3, 4, 5])
    indices = np.array([0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11])
    triangles, triangle_face = meshes.triangulate_faces(counts, indices)
    np.testing.assert_array_equal(triangle_face, [0, 1, 1, 2, 2, 2])
    np.testing.assert_array_equal(
        triangles, [[0, 1, 2], [3, 4, 5], [3, 5, 6], [7, 8, 9], [7, 9, 10], [7, 10, 11]]
    )
    with pytest.raises(ValueError, match="face 0 has 2 vertices"):
        meshes.triangulate_faces([2], [0, 1])


def test_unique_edges_and_adjacency_of_cube():
    edges = meshes.unique_edges(*cube_topology())
    assert edges.shape == (12, 2)
    assert np.all(edges[:, 0] < edges[:, 1])
    adjacency = meshes.vertex_adjacency(8, edges)
    np.testing.assert_array_equal(np.asarray(adjacency.sum(axis=1)).ravel(), np.full(8, 3))
    assert (adjacency != adjacency.T).nnz == 0


def test_closed_cube_is_manifold():
    check = meshes.is_closed_manifold(*cube_topology())
    assert check, check.reason
    assert check.reason == ""
    triangles, _ = meshes.triangulate_faces(*cube_topology())
    assert meshes.is_closed_manifold(np.full(len(triangles), 3), triangles.ravel())


def test_cube_missing_face_is_not_closed():
    check = meshes.is_closed_manifold(*cube_topology(CUBE_QUADS[:-1]))
    assert not check
    assert "boundary" in check.reason


def test_cube_with_flipped_face_is_not_oriented():
    quads = CUBE_QUADS.copy()
    quads[1] = quads[1][::-1]
    check = meshes.is_closed_manifold(*cube_topology(quads))
    assert not check
    assert "orientation" in check.reason


def test_two_tetrahedra_sharing_a_vertex_are_not_vertex_manifold():
    # Every edge pairs up with opposite orientation, but vertex 0 has two fans.
    tet = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    second = np.where(tet == 0, 0, tet + 3)
    triangles = np.concatenate([tet, second])
    check = meshes.is_closed_manifold(np.full(len(triangles), 3), triangles.ravel())
    assert not check
    assert "vertex 0" in check.reason and "2 separate fans" in check.reason


def test_degenerate_faces_are_reported():
    assert "has 2 vertices" in meshes.is_closed_manifold([2], [0, 1]).reason
    assert "repeats vertex" in meshes.is_closed_manifold([4], [0, 1, 0, 2]).reason
    assert not meshes.is_closed_manifold([], [])


def test_unit_cube_volume_sign_and_translation():
    triangles, _ = meshes.triangulate_faces(*cube_topology())
    assert meshes.closed_mesh_volume(CUBE_POINTS, triangles) == pytest.approx(1.0, rel=1e-12)
    far = CUBE_POINTS + 1e4
    assert meshes.closed_mesh_volume(far, triangles) == pytest.approx(1.0, rel=1e-9)
    assert meshes.closed_mesh_volume(CUBE_POINTS, triangles[:, ::-1]) == pytest.approx(-1.0)


def test_icosphere_volume_matches_polyhedron_and_sphere():
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=2.0)
    volume = meshes.closed_mesh_volume(sphere.vertices, sphere.faces)
    assert volume == pytest.approx(sphere.volume, rel=1e-12)
    # The inscribed polyhedron is slightly smaller than the sphere.
    assert 0.99 * 4.0 / 3.0 * np.pi * 8.0 < volume < 4.0 / 3.0 * np.pi * 8.0


def test_vertex_normals_on_sphere_are_radial():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    normals = meshes.vertex_normals(sphere.vertices, sphere.faces)
    radial = sphere.vertices / np.linalg.norm(sphere.vertices, axis=1, keepdims=True)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, rtol=1e-12)
    assert np.min(np.einsum("ij,ij->i", normals, radial)) > 0.999


def test_vertex_normals_unused_point_is_zero():
    points = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [5, 5, 5]], dtype=float)
    normals = meshes.vertex_normals(points, [[0, 1, 2]])
    np.testing.assert_allclose(normals[:3], [[0, 0, 1]] * 3)
    np.testing.assert_array_equal(normals[3], 0.0)


def test_edge_length_ratios_and_extent():
    edges = meshes.unique_edges(*cube_topology())
    ratios = meshes.edge_length_ratios(CUBE_POINTS, 2.0 * CUBE_POINTS + 3.0, edges)
    np.testing.assert_allclose(ratios, 2.0)
    collapsed = CUBE_POINTS.copy()
    collapsed[1] = collapsed[0]
    assert np.isnan(meshes.edge_length_ratios(collapsed, CUBE_POINTS, [[0, 1]])[0])
    np.testing.assert_array_equal(meshes.mesh_extent(CUBE_POINTS - 0.5), [[-0.5] * 3, [0.5] * 3])


def test_face_centroids_of_mixed_polygons():
    points = np.array([[0, 0, 0], [3, 0, 0], [0, 3, 0], [3, 3, 0]], dtype=float)
    centroids = meshes.face_centroids(points, [3, 4], [0, 1, 2, 0, 1, 3, 2])
    np.testing.assert_allclose(centroids, [[1, 1, 0], [1.5, 1.5, 0]])


def test_vertex_normal_at_equals_vertex_normals_bitwise():
    from usdarm.kernels.meshes import vertex_normal_at, vertex_normals, vertex_triangles

    rng = np.random.default_rng(5)
    points = rng.normal(size=(40, 3))
    triangles = rng.integers(0, 40, size=(90, 3))
    ptr, around = vertex_triangles(triangles, 41)  # one vertex more than used: it has none
    whole = vertex_normals(np.vstack([points, [[0.0, 0.0, 0.0]]]), triangles)
    for v in range(41):
        assert np.array_equal(np.array(vertex_normal_at(v, np.vstack([points, [[0.0, 0.0, 0.0]]]), ptr, around,
                                                        triangles)), whole[v]), v
