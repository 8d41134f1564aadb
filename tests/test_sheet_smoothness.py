"""The sample's sheet muscles look like muscles: their preview meshes bend a little at every edge,
not sharply along their control triangles, at rest and at full abduction (metrics.sheet_smoothness).

Each sheet is compared with the paper's sheet of the same control mesh (one radius per triangle,
the mean of its corners', the fields summed), whose preview shows ridges along the triangles'
edges and bumps over their vertices.
"""

from dataclasses import replace

import numpy as np
import pytest
from pxr import Usd

from usdarm import binding, metrics
from usdarm.evaluate import exact_muscle_state
from usdarm.kernels import polygonize as kpolygonize
from usdarm.rig import Rig
from usdarm.sample_arm import motion
from usdarm.sample_arm import stage as sample_stage

SHEETS = ("Deltoid", "PectoralisMajor", "Trapezius")


@pytest.fixture(scope="module")
def sample_rig():
    stage = Usd.Stage.CreateInMemory()
    sample_stage.build_sample(stage)
    return Rig(stage)


def _paper_sheet(muscle):
    """The rig's muscle with the paper's sheet of the same control mesh."""
    spec = muscle.spec
    radii = spec.vertex_radii[spec.triangles].mean(axis=1)
    return replace(muscle, spec=replace(spec, vertex_radii=None, radii=radii))


def _smoothness(rig, muscle, times):
    bound = binding.bind_muscle(muscle)
    preview = bound.preview
    interior = metrics.sheet_interior_faces(
        bound.shape.points, bound.shape.triangles, preview.rest_points, preview.faces,
        2.0 * float(bound.shape.radii.max()),
    )
    out = []
    for time in times:
        skinning = rig.skinning_transforms(time)
        _, points, volume, _, _ = exact_muscle_state(
            bound, skinning[muscle.origin_joint], skinning[muscle.insertion_joint])
        out.append((metrics.sheet_smoothness(points, preview.faces, interior), volume / bound.rest_volume))
    return out


@pytest.mark.parametrize("name", SHEETS)
def test_sheet_previews_are_smooth_at_rest_and_in_motion(sample_rig, name):
    muscle = next(m for m in sample_rig.muscles if m.spec.name == name)
    assert muscle.spec.vertex_radii is not None
    times = [0.0, float(motion.FULL_ABDUCTION_FRAME)]
    smooth = _smoothness(sample_rig, muscle, times)
    paper = _smoothness(sample_rig, _paper_sheet(muscle), times)
    rest, moved = smooth
    # at rest: under 70 % of the mean bend of the paper's sheet (its ridges and bumps; the
    # sharpest edges are the marching-cubes mesh's own, alike in both)
    assert rest[0].mean < 0.7 * paper[0][0].mean, (rest[0], paper[0][0])
    # in motion: no more bent than the paper's sheet on the same motion, its volume held
    assert moved[0].mean < 1.05 * paper[1][0].mean, (moved[0], paper[1][0])
    assert abs(moved[1] - 1.0) < 2e-3


def test_smooth_sheet_true_volume_is_its_paper_volume_and_rim():
    """A smooth sheet is its control mesh thickened by the radii: its true volume is the paper's
    2 A r and the rim around its boundary (within 25 %), where the summed sheet of the same mesh
    bulges to well over that."""
    from usdarm.muscle_spec import shape_of
    from usdarm.sample_arm import muscles as sample_muscles

    for m in sample_muscles.MUSCLES:
        if m.spec.kind != "triangle":
            continue
        smooth = kpolygonize.true_volume(shape_of(m.spec), 64)
        summed = kpolygonize.true_volume(shape_of(replace(
            m.spec, vertex_radii=None, radii=m.spec.vertex_radii[m.spec.triangles].mean(axis=1))), 64)
        assert m.approx_volume < smooth < 1.25 * m.approx_volume, m.name
        assert summed > 1.2 * smooth, m.name
