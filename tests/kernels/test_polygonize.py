"""Polygonizing the iso-surface f = T and the true volume inside it (usdarm.kernels.polygonize)."""

import numpy as np
import pytest
import trimesh

from usdarm.kernels.fields import FIELD_FUNCTIONS
from usdarm.kernels.meshes import closed_mesh_volume
from usdarm.kernels.muscles import EllipsoidShape
from usdarm.kernels.polygonize import polygonize, true_volume

from .shapes import assert_closed_manifold, rotation, stretched


@pytest.mark.parametrize("name", sorted(FIELD_FUNCTIONS))
def test_ellipsoid_iso_surface_volume_is_analytic(name):
    """Error of polygonize + mesh_volume on the analytic ellipsoid (chord error, an
    underestimate): about -0.28 % at resolution 48, -0.16 % at 64, -0.04 % at 120."""
    shape = EllipsoidShape([0.3, -0.2, 0.1], rotation(1), [2.0, 1.0, 0.7], field_function=name)
    exact = 4.0 / 3.0 * np.pi * 2.0 * 1.0 * 0.7
    verts, faces = polygonize(shape, 48)
    assert_closed_manifold(verts, faces)
    error = closed_mesh_volume(verts, faces) / exact - 1.0
    assert -0.005 < error < 0.0
    np.testing.assert_allclose(shape.field(verts), shape.threshold, atol=1e-9)  # snapped


def test_true_volume_on_the_ellipsoid_at_the_design_resolution():
    shape = EllipsoidShape([0, 0, 0], np.eye(3), [2.0, 1.0, 0.7])
    error = true_volume(shape) / (4.0 / 3.0 * np.pi * 1.4) - 1.0
    assert -0.001 < error < 0.0


@pytest.mark.parametrize("name", sorted(FIELD_FUNCTIONS))
def test_polygonize_with_grid_points_on_the_surface(name):
    """Grid points exactly on f = T make marching cubes emit duplicate vertices and
    zero-area faces; the welded mesh is still closed and manifold."""
    for axes in ([1.0, 1.0, 1.0], [1.0, 0.75, 0.5]):
        shape = EllipsoidShape([0, 0, 0], np.eye(3), axes, field_function=name)
        assert shape.field(np.array([[1.0, 0.0, 0.0]]))[0] == pytest.approx(0.5, abs=1e-15)
        verts, faces = polygonize(shape, spacing=0.125)
        assert_closed_manifold(verts, faces)


def test_polygonize_lattice_makes_volume_continuous():
    """On a fixed spacing the grid is the world lattice, so a tiny change of the shape gives a
    tiny change of the volume (hold_volume's root finding needs this)."""
    rest, now = stretched("chain", 0.8)
    h = 0.05
    volumes = [closed_mesh_volume(*polygonize(now.scaled(s), spacing=h)) for s in (1.0, 1.0 + 1e-7)]
    assert 0.0 < volumes[1] - volumes[0] < 1e-5 * volumes[0]


@pytest.mark.parametrize("kind", ["chain", "sheet"])
def test_polygonize_blended_shapes_is_closed(kind):
    rest, _ = stretched(kind, 0.7)
    verts, faces = polygonize(rest, 40)
    assert_closed_manifold(verts, faces)
    np.testing.assert_allclose(rest.field(verts), rest.threshold, atol=1e-9)


def test_closed_mesh_volume():
    cube = trimesh.creation.box()
    assert closed_mesh_volume(cube.vertices, cube.faces) == pytest.approx(1.0, abs=1e-14)
    far = cube.vertices + 1e6
    assert closed_mesh_volume(far, cube.faces) == pytest.approx(1.0, abs=1e-8)
    assert closed_mesh_volume(cube.vertices, cube.faces[:, ::-1]) == pytest.approx(-1.0, abs=1e-14)
    assert closed_mesh_volume(np.zeros((0, 3)), np.zeros((0, 3), int)) == 0.0
