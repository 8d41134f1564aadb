"""kernels.surface_distance: signed distance to a closed mesh, against a sphere's exact one."""

import numpy as np
import trimesh

from usdarm.kernels import surface_distance as kdistance


def test_sphere_signed_distance_inside_and_outside():
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=2.0)
    rng = np.random.default_rng(0)
    directions = rng.standard_normal((500, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    radii = rng.uniform(1.6, 2.4, size=500)
    queries = directions * radii[:, None]
    d = kdistance.signed_distance(np.array(sphere.vertices), np.array(sphere.faces), queries)
    # the polyhedron lies inside the sphere by at most its sagitta (about 0.004 at this size)
    assert np.abs(d - (radii - 2.0)).max() < 0.01
    assert (np.sign(d) == np.sign(radii - 2.0)).mean() > 0.99


def test_points_on_the_mesh_are_at_zero():
    box = trimesh.creation.box(extents=(1.0, 2.0, 3.0)).subdivide().subdivide()
    d = kdistance.signed_distance(np.array(box.vertices), np.array(box.faces), np.array(box.vertices))
    assert np.abs(d).max() < 1e-12


def test_closest_points_lie_on_the_mesh_at_the_signed_distance():
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    points, triangles = np.array(sphere.vertices), np.array(sphere.faces)
    directions = np.random.default_rng(4).standard_normal((300, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    queries = directions * np.random.default_rng(5).uniform(0.5, 2.0, size=(300, 1))
    closest, signed = kdistance.closest_points(points, triangles, queries)
    np.testing.assert_array_equal(signed, kdistance.signed_distance(points, triangles, queries))
    np.testing.assert_allclose(np.linalg.norm(queries - closest, axis=1), np.abs(signed), rtol=1e-12, atol=1e-12)
    # on the sphere, along the ray from its centre
    np.testing.assert_allclose(np.linalg.norm(closest, axis=1), 1.0, atol=0.01)
    np.testing.assert_allclose(closest / np.linalg.norm(closest, axis=1, keepdims=True), directions, atol=0.02)
