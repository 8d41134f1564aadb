"""Relaxing a preview mesh over f = T where its deformation folded it (usdarm.kernels.fold_relax)."""

import numpy as np
import pytest

from usdarm.kernels.meshes import closed_mesh_volume
from usdarm.kernels.muscles import moved_shape
from usdarm.kernels.parameterize import project_to_level, reconstruct
from usdarm.kernels.polygonize import true_volume
from usdarm.kernels.preview import make_preview, move_preview
from usdarm.kernels.volume_hold import hold_volume

from .shapes import (
    MEASURE_RESOLUTION,
    PREVIEW_RESOLUTION,
    assert_closed_manifold,
    flexed_chain,
    folding_muscles,
    rotation,
    stretched,
)


def test_fold_relax_untangles_a_chain_flexed_130_degrees():
    """Rebuilt from rest parameters, a chain's preview folds inside a 130 degree bend and loses
    1.4 % of its volume although every vertex is on f = T; relaxed over f = T where it folded
    (fold_relax.FoldRelax), it covers the true surface again: within 0.5 %, still on f = T."""
    rest, now = flexed_chain(130)
    preview = make_preview(rest, PREVIEW_RESOLUTION)
    held = hold_volume(preview, rest, now)
    raw = project_to_level(held.shape, reconstruct(rest, held.shape, preview.element, preview.coords),
                           held.shape.threshold)
    truth = true_volume(held.shape, MEASURE_RESOLUTION) / true_volume(rest, MEASURE_RESOLUTION)
    raw_error = abs(closed_mesh_volume(raw, preview.faces) / preview.rest_volume - truth)
    relaxed_error = abs(closed_mesh_volume(held.points, preview.faces) / preview.rest_volume - truth)
    assert raw_error > 0.01  # the fold this guards against is really there
    assert relaxed_error < 0.005
    np.testing.assert_allclose(held.shape.field(held.points), held.shape.threshold, atol=1e-6)
    assert_closed_manifold(held.points, preview.faces)


@pytest.mark.parametrize("kind", ["ellipsoid", "chain", "sheet"])
def test_fold_relax_leaves_rest_and_rigid_motion_untouched(kind):
    """No face is distorted at rest or under a rigid motion, so no vertex moves (bit for bit)."""
    rest, _ = stretched(kind, 1.0)
    preview = make_preview(rest, PREVIEW_RESOLUTION)
    motion = np.eye(4)
    motion[:3, :3] = rotation(7)
    motion[3, :3] = [0.3, -2.0, 5.0]
    moved = moved_shape(rest, motion)
    points = preview.rest_points @ motion[:3, :3] + motion[3, :3]
    assert not preview.relax.weights(points).any()
    assert np.array_equal(preview.relax.apply(moved, points), points)
    assert np.array_equal(move_preview(preview, rest, rest), project_to_level(
        rest, reconstruct(rest, rest, preview.element, preview.coords), rest.threshold))


@pytest.mark.parametrize("kind", ["chain", "sheet"])
def test_fold_relax_compiled_equals_reference(kind):
    """FoldRelax's compiled weights are the array version's bit for bit; its compiled loop
    (gradients from the projection's last step, no sparse product) the array version's to
    rounding: the two gradients differ in the last bits (two implementations of the field), and
    ten iterations on this hard sheet fold grow that to ~1.5e-12 of the size at a few vertices
    (the sample's muscles: <= 5e-16). The poses really fold, so both paths run."""
    rest, now = folding_muscles()[kind]
    preview = make_preview(rest, 32)
    held = hold_volume(preview, rest, now)
    shape = held.shape
    raw = project_to_level(shape, reconstruct(rest, shape, preview.element, preview.coords), shape.threshold)
    relax = preview.relax
    weight = relax.weights(raw)
    assert np.count_nonzero(weight) > 20  # folded: the loop runs
    assert np.array_equal(weight, relax.weights(raw, compiled=False))
    fast = relax.apply(shape, raw)
    reference = relax.apply(shape, raw, compiled=False)
    assert not np.array_equal(fast, raw)
    scale = np.max(np.abs(raw))
    assert np.max(np.abs(fast - reference)) <= 1e-10 * scale
    assert np.array_equal(fast, relax.apply(shape, raw))  # deterministic
    assert np.array_equal(held.points, fast)  # hold_volume moves its preview with the fast path


@pytest.mark.parametrize("kind", ["ellipsoid", "chain", "sheet"])
def test_fold_relax_leaves_an_unfolded_deformed_mesh_unchanged(kind):
    """A mild stretch (1.15x) deforms the preview without folding it: no face is distorted
    beyond the allowances, every weight is 0 and apply returns the points it was given."""
    rest, now = stretched(kind, 1.15)
    preview = make_preview(rest, PREVIEW_RESOLUTION)
    points = project_to_level(now, reconstruct(rest, now, preview.element, preview.coords), now.threshold)
    assert not np.allclose(points, preview.rest_points)  # it really deformed
    assert not preview.relax.weights(points).any()
    assert np.array_equal(preview.relax.apply(now, points), points)
    assert np.array_equal(move_preview(preview, rest, now), points)
