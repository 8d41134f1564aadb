"""Preview meshes: made at rest, moved onto each deformed shape (usdarm.kernels.preview)."""

import numpy as np
import pytest

from usdarm.kernels.meshes import closed_mesh_volume, vertex_normals
from usdarm.kernels.preview import make_preview, match_volume, move_preview, preview_volume

from .shapes import PREVIEW_RESOLUTION, assert_closed_manifold, stretched


@pytest.mark.parametrize("kind", ["ellipsoid", "chain", "sheet"])
def test_preview_at_rest_is_the_rest_mesh(kind):
    rest, _ = stretched(kind, 1.0)
    preview = make_preview(rest, PREVIEW_RESOLUTION)
    points, volume = preview_volume(preview, rest, rest)
    np.testing.assert_allclose(points, preview.rest_points, atol=1e-12)
    assert volume == pytest.approx(preview.rest_volume, rel=1e-12)


@pytest.mark.parametrize("kind", ["ellipsoid", "chain", "sheet"])
def test_moved_preview_lies_on_the_deformed_surface(kind):
    rest, now = stretched(kind, 0.7)
    preview = make_preview(rest, PREVIEW_RESOLUTION)
    points = move_preview(preview, rest, now)
    np.testing.assert_allclose(now.field(points), now.threshold, atol=1e-9)
    assert_closed_manifold(points, preview.faces)


@pytest.mark.parametrize("kind", ["chain", "sheet"])
@pytest.mark.parametrize("change", [-0.01, 0.004])
def test_match_volume_offsets_every_vertex_by_one_distance_along_its_normal(kind, change):
    rest, now = stretched(kind, 0.8)
    preview = make_preview(rest, PREVIEW_RESOLUTION)
    points = move_preview(preview, rest, now)
    before = points.copy()
    target = closed_mesh_volume(points, preview.faces) * (1.0 + change)
    matched = match_volume(points, preview.faces, target)
    assert np.array_equal(points, before)  # the input is not modified
    assert closed_mesh_volume(matched, preview.faces) == pytest.approx(target, rel=1e-8)
    move = matched - points
    distance = np.linalg.norm(move, axis=1)
    assert np.sign(change) * (move * vertex_normals(points, preview.faces)).sum(axis=1).min() > 0.0
    # one distance (the second Newton step's normals differ from the first's by a hair)
    assert distance.max() - distance.min() <= 1e-3 * distance.max()
