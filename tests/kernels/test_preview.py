"""Preview meshes: made at rest, moved onto each deformed shape (usdarm.kernels.preview)."""

import numpy as np
import pytest

from usdarm.kernels.preview import make_preview, move_preview, preview_volume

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
