"""The evaluator: UsdSkel as the oracle without muscles, identity at the bind pose, finite everywhere."""

import numpy as np
import pytest
from pxr import Usd, UsdGeom, UsdSkel, Vt

from usdarm import binding
from usdarm.evaluate import Evaluator
from usdarm.rig import Rig

from small_rigs import make_tube_rig


def _usdskel_points(stage, time):
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetPrimAtPath("/Arm"))
    cache.Populate(root, Usd.PrimDefaultPredicate)
    skel_query = cache.GetSkelQuery(UsdSkel.Skeleton(stage.GetPrimAtPath("/Arm/Skel")))
    skinning_query = cache.GetSkinningQuery(stage.GetPrimAtPath("/Arm/Skin"))
    xforms = skel_query.ComputeSkinningTransforms(time)
    points = UsdGeom.Mesh(stage.GetPrimAtPath("/Arm/Skin")).GetPointsAttr().Get(time)
    points = Vt.Vec3fArray(points)
    assert skinning_query.ComputeSkinnedPoints(xforms, points, time)
    return np.array(points, dtype=np.float64)


def test_without_muscles_equals_usdskel():
    stage = make_tube_rig(muscles=False, weights=True, frames=4, flex_deg=120)
    rig = binding.bind_rig(Rig(stage))
    evaluator = Evaluator(rig)
    scale = np.abs(rig.skins[0].points).max()
    for time in rig.time_codes():
        ours = evaluator.evaluate(time).skin_points[0]
        theirs = _usdskel_points(stage, time)
        assert np.abs(ours - theirs).max() <= 1e-5 * scale, time


def test_muscles_off_is_plain_lbs_and_muscles_on_differs():
    stage = make_tube_rig(muscles=True, weights=True, frames=3, flex_deg=120)
    rig = binding.bind_rig(Rig(stage))
    lbs = Evaluator(rig, muscles=False).evaluate(2).skin_points[0]
    np.testing.assert_allclose(lbs, _usdskel_points(stage, 2), atol=1e-5 * np.abs(lbs).max())
    full = Evaluator(rig).evaluate(2).skin_points[0]
    moved = np.linalg.norm(full - lbs, axis=1)
    assert moved.max() > 0.05, "bound vertices must move with their muscles"


def test_bind_pose_reproduces_the_rest_skin():
    stage = make_tube_rig(frames=3)
    rig = binding.bind_rig(Rig(stage))
    frame = Evaluator(rig).evaluate(0)
    rest = rig.skins[0].points
    diagonal = np.linalg.norm(rest.max(axis=0) - rest.min(axis=0))
    assert np.abs(frame.skin_points[0] - rest).max() <= 1e-5 * diagonal
    for m, muscle in enumerate(rig.muscles):
        assert frame.muscle_volumes[m] == pytest.approx(muscle.rest_volume, rel=1e-6)


def test_every_frame_finite_and_volumes_held():
    stage = make_tube_rig(frames=5, flex_deg=130)
    rig = binding.bind_rig(Rig(stage))
    evaluator = Evaluator(rig)
    rest = np.array([m.rest_volume for m in rig.muscles])
    for time in rig.time_codes():
        frame = evaluator.evaluate(time)
        assert np.all(np.isfinite(frame.skin_points[0]))
        assert all(np.all(np.isfinite(p)) for p in frame.muscle_points)
        np.testing.assert_allclose(frame.muscle_volumes, rest, rtol=0.01)


def test_time_codes_union_of_samples_and_frames():
    stage = make_tube_rig(frames=4)
    rig = Rig(stage)
    assert rig.time_codes() == [0.0, 1.0, 2.0, 3.0]
    assert rig.time_codes(1, 2) == [1.0, 2.0]
    anim = stage.GetPrimAtPath("/Arm/Skel/Anim")
    attr = UsdSkel.Animation(anim).GetRotationsAttr()
    attr.Set(attr.Get(1), 1.5)
    assert rig.time_codes(1, 2) == [1.0, 1.5, 2.0]

