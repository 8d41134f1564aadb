"""The evaluator: UsdSkel as the oracle without muscles, identity at the bind pose, finite everywhere."""

import numpy as np
import pytest
from pxr import Usd, UsdGeom, UsdSkel, Vt

from usdarm import binding, tokens
from usdarm.evaluate import Evaluator
from usdarm.kernels import delta_mush as kdelta_mush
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
    rig = binding.bind(Rig(stage))
    evaluator = Evaluator(rig)
    scale = np.abs(rig.skins[0].skin.points).max()
    for time in rig.rig.time_codes():
        ours = evaluator.evaluate(time).skin_points[0]
        theirs = _usdskel_points(stage, time)
        assert np.abs(ours - theirs).max() <= 1e-5 * scale, time


def test_muscles_off_is_plain_lbs_and_muscles_on_differs():
    stage = make_tube_rig(muscles=True, weights=True, frames=3, flex_deg=120)
    rig = binding.bind(Rig(stage))
    lbs = Evaluator(rig, muscles=False).evaluate(2).skin_points[0]
    np.testing.assert_allclose(lbs, _usdskel_points(stage, 2), atol=1e-5 * np.abs(lbs).max())
    full = Evaluator(rig).evaluate(2).skin_points[0]
    moved = np.linalg.norm(full - lbs, axis=1)
    assert moved.max() > 0.05, "bound vertices must move with their muscles"


def test_bind_pose_reproduces_the_rest_skin():
    stage = make_tube_rig(frames=3)
    rig = binding.bind(Rig(stage))
    frame = Evaluator(rig).evaluate(0)
    rest = rig.skins[0].skin.points
    diagonal = np.linalg.norm(rest.max(axis=0) - rest.min(axis=0))
    assert np.abs(frame.skin_points[0] - rest).max() <= 1e-5 * diagonal
    for m, muscle in enumerate(rig.muscles):
        assert frame.muscle_volumes[m] == pytest.approx(muscle.rest_volume, rel=1e-6)


def test_every_frame_finite_and_volumes_held():
    stage = make_tube_rig(frames=5, flex_deg=130)
    rig = binding.bind(Rig(stage))
    evaluator = Evaluator(rig)
    rest = np.array([m.rest_volume for m in rig.muscles])
    for time in rig.rig.time_codes():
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



def _float32_rotation(degrees, axis):
    """A rotation (4, 4) rounded to float32, as joint transforms authored in float are:
    orthonormal only to ~1e-7."""
    axis = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    a = np.radians(degrees)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    matrix = np.eye(4)
    matrix[:3, :3] = np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * k @ k
    return matrix.astype(np.float32).astype(np.float64)


def test_muscle_state_moved_from_the_origin_frame_matches_in_place_for_float_transforms():
    # The whole skeleton turned by a float32-rounded rotation: each muscle's origin transform
    # is rigid to ~1e-7 only, as a third-party asset's are. The state computed in the origin's
    # frame and moved there must match the state computed in place to float precision, and the
    # relative pose must be recognized as recurring (the state reused) on a second frame.
    stage = make_tube_rig(frames=3, flex_deg=100)
    rig = binding.bind(Rig(stage))
    turn = _float32_rotation(37.0, [0.3, 1.0, 0.2])
    assert 1e-9 < np.abs(turn[:3, :3] @ turn[:3, :3].T - np.eye(3)).max() <= kdelta_mush.RIGID_TOLERANCE
    u, _, vt = np.linalg.svd(turn[:3, :3])
    exact = np.eye(4)
    exact[:3, :3] = u @ vt  # the nearest exact rotation
    skinning = rig.rig.skinning_transforms(2) @ turn
    evaluator = Evaluator(rig)
    for muscle in rig.muscles:
        shape, points, volume, _, _ = evaluator.muscle_state(muscle, skinning)
        _, reference, reference_volume, _, _ = Evaluator(rig).muscle_state(
            muscle, rig.rig.skinning_transforms(2) @ exact)
        size = np.abs(reference).max()
        assert np.abs(points - reference).max() <= 1e-5 * size, muscle.spec.path
        assert volume == pytest.approx(reference_volume, rel=1e-5)
        # in place, the volume hold measures on a lattice turned against the muscle: the same
        # state to the hold's tolerance (a wrongly moved state would be off by the muscle's size)
        _, in_place, _, _, _ = evaluator._muscle_state_at(
            muscle, skinning[muscle.origin_joint], skinning[muscle.insertion_joint])
        assert np.abs(points - in_place).max() <= 1e-4 * size, muscle.spec.path
        states = evaluator._relative_states[id(muscle)]
        assert len(states) == 1, "a rigid-to-float-precision origin computes in its own frame"
        evaluator.muscle_state(muscle, skinning)
        assert len(states) == 1, "the same relative pose is reused"
    # a transform that is not rigid (scaled by 1 %) is evaluated in place, never cached
    scaled = skinning.copy()
    scaled[:, :3, :3] *= 1.01
    evaluator = Evaluator(rig)
    for muscle in rig.muscles:
        evaluator.muscle_state(muscle, scaled)
        assert len(evaluator._relative_states[id(muscle)]) == 0


def test_a_frame_after_others_equals_it_evaluated_alone():
    """The Evaluator reuses a muscle's moved shape and its skin vertices' rebuild from its last
    frame while the joints hold still; a frame's result is still its alone, bit for bit: after
    itself (every reuse taken), after another pose, and with the muscles' shapes held but the
    skinning changed (the skinned vertices differ: nothing reused)."""
    stage = make_tube_rig(frames=4, flex_deg=120)
    rig = binding.bind(Rig(stage))
    alone = {t: Evaluator(rig).evaluate(t) for t in (1, 2)}
    evaluator = Evaluator(rig)
    frames = [(t, evaluator.evaluate(t)) for t in (1, 2, 2, 1, 1)]
    for t, frame in frames:
        assert np.array_equal(frame.skin_points[0], alone[t].skin_points[0]), t
        for ours, theirs in zip(frame.muscle_points, alone[t].muscle_points):
            assert np.array_equal(ours, theirs), t
    # the repeated frames took the reuse: the same moved shape objects
    assert any(a is b for a, b in zip(frames[1][1].muscle_shapes, frames[2][1].muscle_shapes))
    skin = evaluator.skins[0]
    shapes = [(m.shape, s) for m, s in zip(rig.muscles, frames[4][1].muscle_shapes)]
    other = rig.rig.skinning_transforms(2)
    assert np.array_equal(skin.points(other, shapes), Evaluator(rig).skins[0].points(other, shapes))


def test_the_elbow_contacts_fold_limit_holds_on_its_region_where_smaller(tmp_path):
    """arm:elbowContactFoldLimit: sliding's limit on the contact's rows and FOLD_CONTACT_RINGS rings
    around them, where it is below arm:slideFoldLimit; arm:slideFoldLimit everywhere else, and
    everywhere without a contact."""
    from usdarm.sample_arm import stage as sample

    path = tmp_path / "arm.usda"
    sample.write_sample(path)
    bound = binding.bind(Rig(Usd.Stage.Open(str(path))))
    settings = next(s for s in bound.rig.skins if s.settings is not None).settings
    settings.elbow_contact, settings.slide_fold_limit, settings.elbow_contact_fold_limit = "forearmYields", 90.0, 60.0
    settings.slide_fold_release = 0.0
    skin = Evaluator(bound).skins[0]
    fold_cos = skin.slide.fold_cos
    near = np.isclose(fold_cos, np.cos(np.radians(60.0)), rtol=0.0, atol=1e-12)
    assert np.isin(skin.contact.rows, np.flatnonzero(near)).all()
    assert skin.contact.rows.size < near.sum() < 0.5 * near.size  # the rows, the rings around them
    np.testing.assert_allclose(fold_cos[~near], np.cos(np.radians(90.0)), atol=1e-12)
    assert skin.slide.fold_release == 0.0
    settings.slide_fold_release = 2.0
    assert Evaluator(bound).skins[0].slide.fold_release == 2.0
    settings.elbow_contact_fold_limit = 120.0  # looser than the skin's own: the skin's holds
    np.testing.assert_allclose(Evaluator(bound).skins[0].slide.fold_cos, np.cos(np.radians(90.0)), atol=1e-12)
    settings.elbow_contact, settings.elbow_contact_fold_limit = "none", 60.0  # no contact: no region
    np.testing.assert_allclose(Evaluator(bound).skins[0].slide.fold_cos, np.cos(np.radians(90.0)), atol=1e-12)


def test_the_evaluator_keeps_one_copy_of_the_rest_data_and_changes_none_of_it():
    """A bake holds the Evaluator's preparation all through its frames: the skinning's rest
    points, joint indices and weights are the rig's and the binding's arrays (an identity
    geomBindTransform), not copies, and its tables are as narrow as their values allow; Delta-Mush and sliding write their results into each
    frame's own points, never into those."""
    stage = make_tube_rig(frames=4, flex_deg=120)
    prim = stage.GetPrimAtPath("/Arm/Skin")
    prim.GetAttribute(tokens.RELAX_ITERATIONS).Set(3)
    prim.GetAttribute(tokens.SLIDE_ITERATIONS).Set(40)
    bound = binding.bind(Rig(stage))
    skin, bound_skin = bound.skins[0].skin, bound.skins[0]
    assert np.array_equal(skin.geom_bind, np.eye(4))
    kept = [a.copy() for a in (skin.points, bound_skin.joint_indices, bound_skin.joint_weights)]
    evaluator = Evaluator(bound)
    prepared = evaluator.skins[0].prepared
    assert evaluator.skins[0].mush is not None and evaluator.skins[0].slide is not None
    assert np.shares_memory(skin.bind_points, skin.points) and np.shares_memory(prepared.bind_points, skin.points)
    assert prepared.joint_indices.dtype == np.int32 and np.shares_memory(prepared.joint_indices, bound_skin.joint_indices)
    assert prepared.joint_weights.dtype == np.float32 and np.shares_memory(prepared.joint_weights, bound_skin.joint_weights)
    # its CSR tables' row starts and the faces' counts: int32, as the values allow
    mush, slide = evaluator.skins[0].mush, evaluator.skins[0].slide
    assert skin.face_vertex_counts.dtype == np.int32
    assert all(a.dtype == np.int32 for a in (mush._indptr, mush._face_ptr, slide.indptr, slide.corner_indptr))
    frames = [evaluator.evaluate(t).skin_points[0] for t in bound.rig.time_codes()]
    assert not np.array_equal(frames[-1], skin.points)
    for array, copy in zip((skin.points, bound_skin.joint_indices, bound_skin.joint_weights), kept):
        assert np.array_equal(array, copy)
    assert all(not np.shares_memory(points, skin.points) for points in frames)
