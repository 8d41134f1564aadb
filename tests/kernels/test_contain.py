"""A muscle preview kept inside the skin (usdarm.kernels.contain): a chain bowed out through one
face of a box-shaped skin ends inside it, its volume kept, its cross-section squashed and not
flattened;
a preview inside is returned as given."""

import numpy as np
import pytest
import trimesh

from usdarm.kernels import surface_distance as kdistance
from usdarm.kernels.contain import contain
from usdarm.kernels.meshes import closed_mesh_volume
from usdarm.kernels.muscles import ChainShape
from usdarm.kernels.preview import make_preview


def box_skin():
    """A closed box 20 x 6 x 6 centred on the origin, faces cut into triangles ~0.4 across."""
    box = trimesh.creation.box(extents=(20.0, 6.0, 6.0))
    for _ in range(6):
        box = box.subdivide()
    return np.asarray(box.vertices, dtype=np.float64), np.asarray(box.faces, dtype=np.int64)


def bowed_chain(height):
    """A chain's rest preview from (-6, 0, 0) over (0, height, 0) to (6, 0, 0), iso radius 0.8."""
    shape = ChainShape(np.array([[-6.0, 0.0, 0.0], [0.0, height, 0.0], [6.0, 0.0, 0.0]]), [0.8, 0.8])
    preview = make_preview(shape, 60)
    return preview.rest_points, preview.faces


@pytest.fixture(scope="module")
def skin():
    return box_skin()


def test_a_preview_inside_the_skin_is_returned_as_given(skin):
    points, faces = bowed_chain(1.0)
    assert kdistance.signed_distance(*skin, points).max() < 0.0
    assert contain(points, faces, *skin, margin=0.1) is points


@pytest.mark.parametrize("height", [2.6, 4.0])  # the crown 0.4 out; the middle's whole section out
def test_a_chain_out_through_the_skin_ends_inside_with_its_volume(skin, height):
    points, faces = bowed_chain(height)
    volume = closed_mesh_volume(points, faces)
    assert kdistance.signed_distance(*skin, points).max() > 0.3
    moved = contain(points, faces, *skin, margin=0.1)
    assert kdistance.signed_distance(*skin, moved).max() <= 1e-9
    assert closed_mesh_volume(moved, faces) == pytest.approx(volume, rel=1e-3)
    # the middle's cross-section is squashed against the skin, not flattened onto it (0.71 and
    # 0.63 of its depth along the push at the two heights), and widens across it
    middle = np.abs(points[:, 0]) < 0.3
    assert np.ptp(moved[middle, 1]) > 0.55 * np.ptp(points[middle, 1])
    assert np.ptp(moved[middle, 2]) > np.ptp(points[middle, 2])
    # the ends, far inside the skin, move only by the normal offset that gives back the squashed
    # volume (0.06 and 0.17 at the two heights, of a radius of 0.8)
    ends = np.abs(points[:, 0]) > 6.0
    assert np.abs(moved[ends] - points[ends]).max() < 0.2
