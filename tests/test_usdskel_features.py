"""Everything UsdSkel plays keeps playing: dual quaternions, blend shapes, every skinned prim, clean bakes.

The kernels equal usd-core's own functions; a bake of tests/skel_character.py plays every prim
as UsdSkel.BakeSkinning does (run on a separate stage opened from the same file, edits in its
session layer only, so its writes cannot reach the comparison), the muscle skin with muscles
disabled equals UsdSkel for both skinning methods, and the bake passes every usd-core validator.
"""

from __future__ import annotations


import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom, UsdSkel, UsdValidation, Vt

from skel_character import FRAMES, OTHER_POINT_PRIMS, RIGID_PRIMS, make_character
from usdarm import bake, baked, binding, check, cli
from usdarm.evaluate import Evaluator
from usdarm.kernels import blend_shapes as kblend
from usdarm.kernels import dual_quaternion as kdqs
from usdarm.other_prims import OtherPrims
from usdarm.rig import Rig


def _rotation(axis, degrees) -> np.ndarray:
    return np.array(Gf.Matrix4d().SetRotate(Gf.Rotation(Gf.Vec3d(*axis), degrees)))


# ----------------------------------------------------------------------------- kernels


@pytest.mark.parametrize("scaled", [False, True])
def test_dual_quaternion_skinning_equals_usdskel(scaled):
    rng = np.random.default_rng(7 + scaled)
    joints, n, k = 6, 300, 3
    xforms = []
    for j in range(joints):
        m = _rotation(rng.normal(size=3), rng.uniform(-179, 179))
        m[3, :3] = rng.normal(size=3) * 5.0
        if scaled and j == 2:
            m[:3, :3] = np.diag([1.5, 1.0, 0.7]) @ m[:3, :3]  # scale
        if scaled and j == 3:
            m[:3, :3] = m[:3, :3] @ np.diag([-1.0, 1.0, 1.0])  # a mirror: det < 0
        if scaled and j == 4:
            m[:3, :3] = 0.0  # singular: contributes nothing
        xforms.append(m)
    xforms = np.array(xforms)
    points = (rng.normal(size=(n, 3)) * 10.0).astype(np.float32)
    indices = rng.integers(0, joints, size=(n, k)).astype(np.int32)
    weights = rng.uniform(0.0, 1.0, size=(n, k)).astype(np.float32)
    weights[: n // 2] /= weights[: n // 2].sum(axis=1, keepdims=True)  # half normalized, half not
    weights[5] = 0.0  # no influence: the identity
    geom_bind = _rotation((0, 1, 0), 30.0)
    geom_bind[3, :3] = (1.0, 2.0, 3.0)
    expected = Vt.Vec3fArray.FromNumpy(points)
    assert UsdSkel.SkinPoints("dualQuaternion", Gf.Matrix4d(geom_bind), Vt.Matrix4dArray.FromNumpy(xforms),
                              Vt.IntArray.FromNumpy(indices.reshape(-1)), Vt.FloatArray.FromNumpy(weights.reshape(-1)),
                              k, expected)
    expected = np.array(expected, dtype=np.float64)
    ours = kdqs.skin_points_dqs(points, indices, weights, xforms, geom_bind)
    np.testing.assert_allclose(ours, expected, atol=2e-7 * np.abs(expected).max())
    lbs = Vt.Vec3fArray.FromNumpy(points)
    UsdSkel.SkinPoints("classicLinear", Gf.Matrix4d(geom_bind), Vt.Matrix4dArray.FromNumpy(xforms),
                       Vt.IntArray.FromNumpy(indices.reshape(-1)), Vt.FloatArray.FromNumpy(weights.reshape(-1)), k, lbs)
    assert np.abs(np.array(lbs) - expected).max() > 1.0, "the test's transforms tell DQS from LBS"


def test_dual_quaternion_with_one_rigid_joint_is_that_joint():
    m = _rotation((1, 1, 0), 70.0)
    m[3, :3] = (3.0, -2.0, 5.0)
    points = np.random.default_rng(1).normal(size=(20, 3))
    ours = kdqs.skin_points_dqs(points, np.zeros((20, 1), np.int32), np.ones((20, 1), np.float32), m[None])
    np.testing.assert_allclose(ours, points @ m[:3, :3] + m[3, :3], atol=1e-12)


def _usdskel_blend(stage_points, shape_specs, weights):
    """UsdSkel.BlendShapeQuery's result for shapes [(offsets, indices, inbetweens)] at weights."""
    stage = Usd.Stage.CreateInMemory()
    mesh = UsdGeom.Mesh.Define(stage, "/M")
    mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(stage_points.astype(np.float32)))
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    paths = []
    for i, (offsets, indices, inbetweens) in enumerate(shape_specs):
        shape = UsdSkel.BlendShape.Define(stage, f"/M/S{i}")
        shape.CreateOffsetsAttr().Set(Vt.Vec3fArray.FromNumpy(offsets.astype(np.float32)))
        if indices is not None:
            shape.CreatePointIndicesAttr().Set(Vt.IntArray.FromNumpy(indices.astype(np.int32)))
        for j, (w, sub) in enumerate(inbetweens):
            inbetween = shape.CreateInbetween(f"ib{j}")
            inbetween.SetWeight(w)
            inbetween.SetOffsets(Vt.Vec3fArray.FromNumpy(sub.astype(np.float32)))
        paths.append(shape.GetPath())
    binding.CreateBlendShapesAttr().Set(Vt.TokenArray([f"s{i}" for i in range(len(paths))]))
    binding.CreateBlendShapeTargetsRel().SetTargets(paths)
    query = UsdSkel.BlendShapeQuery(binding)
    sub_weights, shape_indices, sub_indices = query.ComputeSubShapeWeights(Vt.FloatArray(list(map(float, weights))))
    points = mesh.GetPointsAttr().Get()
    assert query.ComputeDeformedPoints(sub_weights, shape_indices, sub_indices, query.ComputeBlendShapePointIndices(),
                                       query.ComputeSubShapePointOffsets(), points)
    return np.array(points, dtype=np.float64)


@pytest.mark.parametrize("weights", [(0.0, 0.0), (0.25, 1.0), (0.5, -0.7), (0.8, 0.45), (1.6, 2.0), (-0.6, 0.0),
                                     (1.0, 0.999999)])
def test_blend_shapes_with_inbetweens_and_sparse_indices_equal_usdskel(weights):
    rng = np.random.default_rng(3)
    n = 40
    points = rng.normal(size=(n, 3))
    sparse = np.array([3, 7, 7, 20, 39])  # a repeated index adds twice, as UsdSkel's loop does
    specs = [
        (rng.normal(size=(5, 3)), sparse, [(0.5, rng.normal(size=(5, 3))), (-0.4, rng.normal(size=(5, 3))),
                                           (1.0, rng.normal(size=(5, 3)))]),  # weight 1: ignored, as UsdSkel does
        (rng.normal(size=(n, 3)), None, []),
    ]
    shapes = [kblend.BlendShape.from_offsets(o, point_indices=i, inbetweens=[(w, sub, None) for w, sub in ib])
              for o, i, ib in specs]
    ours = kblend.apply_blend_shapes(points, shapes, weights)
    expected = _usdskel_blend(points, specs, weights)
    np.testing.assert_allclose(ours, expected, atol=1e-5)


# ----------------------------------------------------------------------------- the character's bake


def _validation_errors(stage) -> list[str]:
    context = UsdValidation.ValidationContext(list(UsdValidation.ValidationRegistry().GetOrLoadAllValidators()))
    return [f"{e.GetIdentifier()}: {e.GetMessage()}" for e in context.Validate(stage)
            if not e.HasNoError() and e.GetType() == UsdValidation.ValidationErrorType.Error]


def _usdskel_baked(path) -> Usd.Stage:
    """UsdSkel.BakeSkinning's result on a stage of its own, written into that stage's session layer only."""
    stage = Usd.Stage.Open(str(path))
    stage.SetEditTarget(stage.GetSessionLayer())
    assert UsdSkel.BakeSkinning(UsdSkel.Root(stage.GetPrimAtPath("/Arm")), Gf.Interval(0, FRAMES - 1))
    return stage


def _points(stage, path, t) -> np.ndarray:
    return np.array(UsdGeom.PointBased(stage.GetPrimAtPath(path)).GetPointsAttr().Get(t), dtype=np.float64)


def _size(points) -> float:
    return float(np.linalg.norm(np.ptp(points, axis=0)))


@pytest.fixture(scope="module", params=["classicLinear", "dualQuaternion"])
def character(request, tmp_path_factory):
    folder = tmp_path_factory.mktemp(request.param)
    path = folder / "character.usda"
    make_character(path, skin_method=request.param)
    out = folder / "baked.usda"
    bake.bake_file(path, out, progress=False)
    return path, out, request.param


def test_every_other_prim_plays_as_usdskel_bakes_it(character):
    path, out, _ = character
    ours, theirs = Usd.Stage.Open(str(out)), _usdskel_baked(path)
    for prim in OTHER_POINT_PRIMS:
        rest = _points(Usd.Stage.Open(str(path)), prim, 0)
        moved = False
        for t in range(FRAMES):
            a, b = _points(ours, prim, t), _points(theirs, prim, t)
            np.testing.assert_allclose(a, b, atol=1e-5 * _size(b), err_msg=f"{prim} at {t}")
            moved |= bool(np.abs(b - rest).max() > 0.1)
            extent = np.array(UsdGeom.Boundable(ours.GetPrimAtPath(prim)).GetExtentAttr().Get(t))
            assert np.all(extent[0] <= a.min(axis=0)) and np.all(extent[1] >= a.max(axis=0)), prim
        assert moved, f"{prim} moves in the animation"
    hair = np.array(UsdGeom.Boundable(ours.GetPrimAtPath("/Arm/Hair")).GetExtentAttr().Get(2))
    np.testing.assert_allclose(hair[1] - _points(ours, "/Arm/Hair", 2).max(axis=0), 0.2, atol=1e-5)  # widths / 2
    tail_ours = np.array(UsdGeom.Mesh(ours.GetPrimAtPath("/Arm/Tail")).GetNormalsAttr().Get(3))
    tail_theirs = np.array(UsdGeom.Mesh(theirs.GetPrimAtPath("/Arm/Tail")).GetNormalsAttr().Get(3))
    np.testing.assert_allclose(tail_ours, tail_theirs, atol=1e-5)
    for prim in RIGID_PRIMS:
        for t in range(FRAMES):
            a = np.array(UsdGeom.Xformable(ours.GetPrimAtPath(prim)).ComputeLocalToWorldTransform(t))
            b = np.array(UsdGeom.Xformable(theirs.GetPrimAtPath(prim)).ComputeLocalToWorldTransform(t))
            np.testing.assert_allclose(a, b, atol=1e-5 * 50.0, err_msg=f"{prim} at {t}")
        assert not np.allclose(a[:3, :3], np.eye(3), atol=0.1), "the prop turns with the wrist"


def test_muscle_skin_without_muscles_is_usdskel(character):
    path, out, method = character
    theirs = _usdskel_baked(path)
    rig = binding.bind(Rig(Usd.Stage.Open(str(path)), file=str(path)))
    assert [s.path for s in rig.skins] == ["/Arm/Skin", "/Arm/Garment"]
    evaluator = Evaluator(rig, muscles=False)
    linear = Evaluator(binding.bind(Rig(_with_method(path, "classicLinear"))), muscles=False)
    ours = Usd.Stage.Open(str(out))
    for t in range(FRAMES):
        frame = evaluator.evaluate(t)
        for s, skin in enumerate(rig.skins):
            expected = _points(theirs, skin.path, t)
            np.testing.assert_allclose(frame.skin_points[s], expected, atol=1e-5 * _size(expected),
                                       err_msg=f"{skin.path} at {t}")
            np.testing.assert_allclose(_points(ours, "/Arm/Garment", t), _points(theirs, "/Arm/Garment", t),
                                       atol=1e-5 * _size(expected))
    gap = np.abs(frame.skin_points[0] - linear.evaluate(FRAMES - 1).skin_points[0]).max()
    assert (gap > 0.05) == (method == "dualQuaternion"), gap
    # the blend shapes reach the muscle skin's global layer: rest vs a weighted frame
    assert np.abs(evaluator.evaluate(2).skin_points[0] - _lbs_only(rig, 2)).max() > 0.3


def _with_method(path, method) -> Usd.Stage:
    stage = Usd.Stage.Open(str(path))
    stage.SetEditTarget(stage.GetSessionLayer())
    UsdSkel.BindingAPI(stage.GetPrimAtPath("/Arm/Skin")).GetSkinningMethodAttr().Set(method)
    return stage


def _lbs_only(bound, t) -> np.ndarray:
    """The muscle skin's plain linear blend skinning at ``t`` (``bound``: a binding.BoundRig)."""
    skin = bound.skins[0]
    from usdarm.kernels import skinning as kskinning

    return kskinning.skin_points_lbs(skin.skin.points, skin.joint_indices, skin.joint_weights,
                                     bound.rig.skinning_transforms(t)[skin.joint_mapper], skin.skin.geom_bind)


def test_bake_moves_the_muscle_skin_beyond_usdskel(character):
    """With muscles on, the arm skin is UsdSkel's global layer plus the muscles' local motion."""
    path, out, _ = character
    ours, theirs = Usd.Stage.Open(str(out)), _usdskel_baked(path)
    assert np.abs(_points(ours, "/Arm/Skin", FRAMES - 1) - _points(theirs, "/Arm/Skin", FRAMES - 1)).max() > 0.05


def test_the_bake_is_validator_clean_and_skins_nothing_twice(character):
    path, out, _ = character
    stage = Usd.Stage.Open(str(out))
    assert _validation_errors(Usd.Stage.Open(str(path))) == []
    assert _validation_errors(stage) == []
    assert [str(p) for p in baked.baked_skel_roots(stage)] == ["/Arm"]
    assert not stage.GetPrimAtPath("/Arm/Skel").IsActive() and not stage.GetPrimAtPath("/Arm/Skel2").IsActive()
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetPrimAtPath("/Arm"))
    cache.Populate(root, Usd.PrimDefaultPredicate)
    assert list(cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate)) == [], "UsdSkel finds nothing to skin"
    findings = check.check_file(out)
    assert [f for f in findings if f.severity == "ERROR"] == [], findings


def test_face_varying_normals_of_other_prims_are_usdskels(tmp_path):
    path = tmp_path / "character.usda"
    make_character(path, tail_normals="faceVarying")
    stage = Usd.Stage.Open(str(path))
    others = OtherPrims(stage.GetPrimAtPath("/Arm"), exclude=["/Arm/Skin", "/Arm/Garment"])
    tail = [p.path for p in others.prims].index("/Arm/Tail")
    assert others.prims[tail].normals == "faceVarying"
    theirs = _usdskel_baked(path)
    for t in range(FRAMES):
        frame = others.evaluate(t)
        expected = np.array(UsdGeom.Mesh(theirs.GetPrimAtPath("/Arm/Tail")).GetNormalsAttr().Get(t))
        assert len(expected) == 4 * 38
        np.testing.assert_allclose(frame.normals[tail], expected, atol=1e-5)
        np.testing.assert_allclose(frame.points[tail], _points(theirs, "/Arm/Tail", t), atol=1e-5 * 20.0)


@pytest.mark.parametrize("planted, where", [
    ("method", "/Arm/Skin.skel:skinningMethod"),
    ("target", "/Arm/Garment.skel:blendShapeTargets"),
    ("offsets", "/Arm/Garment/Sag.offsets"),
])
def test_bad_usdskel_input_exits_2_naming_prim_and_attribute(tmp_path, capsys, planted, where):
    path = tmp_path / "character.usda"
    stage = make_character(path)
    if planted == "method":
        UsdSkel.BindingAPI(stage.GetPrimAtPath("/Arm/Skin")).GetSkinningMethodAttr().Set("quadratic")
    elif planted == "target":
        UsdSkel.BindingAPI(stage.GetPrimAtPath("/Arm/Garment")).GetBlendShapeTargetsRel().SetTargets(["/Arm/Hair"])
    else:
        UsdSkel.BlendShape(stage.GetPrimAtPath("/Arm/Garment/Sag")).GetOffsetsAttr().Set(Vt.Vec3fArray(3))
    stage.Save()
    out = tmp_path / "baked.usda"
    assert cli.main(["bake", str(path), "-o", str(out), "-q"]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and where in error[0] and str(path) in error[0], error
    assert not out.exists()


def test_blend_shape_weights_between_frames_are_baked(tmp_path):
    path = tmp_path / "character.usda"
    stage = make_character(path)
    anim = UsdSkel.Animation(stage.GetPrimAtPath("/Arm/Skel/Anim"))
    anim.GetBlendShapeWeightsAttr().Set(Vt.FloatArray([0.0, 2.0, 0.0]), 1.5)  # a swell between frames 1 and 2
    stage.Save()
    rig = Rig(Usd.Stage.Open(str(path)))
    assert 1.5 in rig.time_codes()
    out = tmp_path / "baked.usda"
    bake.bake_file(path, out, progress=False)
    ours, theirs = Usd.Stage.Open(str(out)), _usdskel_baked(path)
    samples = UsdGeom.Mesh(ours.GetPrimAtPath("/Arm/Garment")).GetPointsAttr().GetTimeSamples()
    assert 1.5 in samples
    skin = _points(ours, "/Arm/Skin", 1.5)
    assert np.abs(skin - (_points(ours, "/Arm/Skin", 1) + _points(ours, "/Arm/Skin", 2)) / 2).max() > 0.2
    for prim in ("/Arm/Garment", "/Arm/Hair"):
        expected = _points(theirs, prim, 1.5)
        np.testing.assert_allclose(_points(ours, prim, 1.5), expected, atol=1e-5 * _size(expected))
