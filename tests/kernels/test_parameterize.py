"""Coordinates of points on a muscle, their reconstruction and the projection onto a level
(usdarm.kernels.parameterize)."""

from dataclasses import replace

import numpy as np
import pytest

from usdarm.kernels.muscles import TriangleMeshShape, deform_muscle, moved_shape, with_sizes_of
from usdarm.kernels.parameterize import parameterize, project_to_level, reconstruct, reconstruct_with_rest_sizes
from usdarm.kernels.preview import make_preview

from .shapes import design_muscles, folding_muscles, rotation, stretched

KINDS = ["ellipsoid", "chain", "sheet"]


def _points_near(shape, n, seed):
    """n points in the shape's support box where its field is positive (skin-like points)."""
    box = shape.bounds()
    x = np.random.default_rng(seed).uniform(box[0], box[1], size=(8 * n, 3))
    return x[shape.field(x) > 0.05][:n]


@pytest.mark.parametrize("kind", KINDS)
def test_reconstruct_at_rest_is_the_identity(kind):
    """reconstruct(rest, rest, *parameterize(rest, x)) gives x back (1e-12 relative), for points
    inside, on and outside the surface."""
    rest = design_muscles()[kind][0]
    x = _points_near(rest, 400, 1)
    assert len(x) > 200
    element, coords = parameterize(rest, x)
    np.testing.assert_allclose(reconstruct(rest, rest, element, coords), x, rtol=0, atol=1e-12 * np.abs(x).max())


@pytest.mark.parametrize("kind", KINDS)
def test_reconstruct_follows_a_rigid_motion(kind):
    """Coordinates are intrinsic: on the shape carried by a rigid transform the points are the
    rest points carried by it (a chain's angle-0 references turn with it; without references
    only the minimal rotation carries the angle, which loses the turn about the axis)."""
    rest = design_muscles()[kind][0]
    if kind == "chain":
        rest = replace(rest, theta_references=rest.theta_frames()[1])
    x = _points_near(rest, 300, 2)
    element, coords = parameterize(rest, x)
    motion = np.eye(4)
    motion[:3, :3] = rotation(11)
    motion[3, :3] = [1.0, -4.0, 2.5]
    moved = moved_shape(rest, motion)
    np.testing.assert_allclose(reconstruct(rest, moved, element, coords), x @ motion[:3, :3] + motion[3, :3],
                               rtol=0, atol=1e-11 * np.abs(x).max())


@pytest.mark.parametrize("kind", [*KINDS, "smooth sheet"])
def test_reconstruct_with_rest_sizes_is_both_reconstructions_bit_for_bit(kind):
    """The bulge's pair: on the deformed shape and on it with the rest's sizes, the same numbers
    as two reconstruct calls (the second on muscles.with_sizes_of), for a shape whose sizes the
    paper's rule changed (stretched: thinner), so that the two results differ."""
    if kind == "smooth sheet":
        sheet, origin, insertion = design_muscles()["sheet"]
        rest = TriangleMeshShape(sheet.points, sheet.triangles, vertex_radii=np.linspace(0.15, 0.25, 9))
        now = deform_muscle(rest, origin, insertion, np.eye(4), np.r_[np.eye(4)[:3], [[0.6, 0.1, 0.0, 1.0]]])
    else:
        rest, now = stretched(kind, 1.3)
    x = _points_near(rest, 300, 4)
    element, coords = parameterize(rest, x)
    local, moved = reconstruct_with_rest_sizes(rest, now, element, coords)
    assert np.array_equal(local, reconstruct(rest, now, element, coords))
    assert np.array_equal(moved, reconstruct(rest, with_sizes_of(now, rest), element, coords))
    assert not np.array_equal(local, moved)


@pytest.mark.parametrize("kind", KINDS)
def test_parameterize_picks_the_nearest_element_and_stays_finite_when_deformed(kind):
    rest, now = stretched(kind, 1.3) if kind != "chain" else folding_muscles()["chain"]
    x = _points_near(rest, 300, 3)
    element, coords = parameterize(rest, x)
    assert element.dtype == np.int64 and coords.shape == (len(x), 3)
    if kind == "ellipsoid":
        assert np.all(element == 0)
    else:
        count = len(rest.radii)
        assert element.min() >= 0 and element.max() < count and len(np.unique(element)) > 1
    assert np.all(np.isfinite(reconstruct(rest, now, element, coords)))


@pytest.mark.parametrize("kind", KINDS)
def test_project_to_level_reaches_the_target_and_leaves_converged_points(kind):
    """Damped Newton steps bring points to f = target; points already there do not move, and
    points outside the support (no gradient) stay put."""
    rest, now = stretched(kind, 1.15)
    preview = make_preview(rest, 24)
    start = reconstruct(rest, now, preview.element, preview.coords)
    projected = project_to_level(now, start, now.threshold)
    np.testing.assert_allclose(now.field(projected), now.threshold, atol=1e-9)
    again = project_to_level(now, projected, now.threshold)
    np.testing.assert_allclose(again, projected, rtol=0, atol=1e-9 * np.abs(projected).max())
    far = now.bounds()[1] + 10.0
    assert np.array_equal(project_to_level(now, far[None], now.threshold), far[None])
    targets = np.full(len(start), 0.3)
    np.testing.assert_allclose(now.field(project_to_level(now, start, targets)), 0.3, atol=1e-9)


@pytest.mark.parametrize("references", [True, False])
def test_chain_reconstruct_compiled_equals_reference(references):
    """The compiled chain rebuild (knot blends included) is the array version's to rounding (its
    sin, cos and atan2 are libm's), with and without the deformed chain's theta references."""
    from usdarm.kernels import parameterize as kparameterize

    rest, now = folding_muscles()["chain"]
    if not references:
        now = replace(now, theta_references=None)
    preview = make_preview(rest, 32)
    blended = (preview.coords[:, 0] < kparameterize.KNOT_BLEND) & (preview.element > 0)
    assert blended.any()  # the knot blend runs
    fast = kparameterize._chain_reconstruct(rest, now, preview.element, preview.coords)
    reference = kparameterize._chain_reconstruct_reference(rest, now, preview.element, preview.coords)
    assert np.max(np.abs(fast - reference)) <= 1e-13 * np.max(np.abs(reference))
    assert np.array_equal(fast, reconstruct(rest, now, preview.element, preview.coords))
