"""Degenerate but valid rigs bind, evaluate and bake like any other.

A muscle that binds no vertex, vertices bound to no muscle (and a skin with no ArmSkinAPI beside
muscles), joints at the same position (a twist joint on the elbow, a zero-length leaf bone, a
whole skeleton in one point), a muscle between two coincident joints or on a single joint, a
one-segment chain, a one-triangle sheet, a skin point no face uses, a one-frame range. Each
bakes with exit code 0 into finite points, and ``usdarm check`` reports what deserves a warning.
"""

from __future__ import annotations


import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom, UsdSkel, Vt

from usdarm import authoring, binding, cli
from usdarm.evaluate import Evaluator
from usdarm.rig import Rig

from small_rigs import make_tube_rig, tube_mesh

SKEL = "/Arm/Skel"
SKIN = "/Arm/Skin"
ARM = ["Shoulder", "Shoulder/Elbow", "Shoulder/Elbow/Wrist"]
TWIST = ["Shoulder", "Shoulder/Elbow", "Shoulder/Elbow/Twist", "Shoulder/Elbow/Twist/Wrist"]


def _translate(y: float) -> Gf.Matrix4d:
    return Gf.Matrix4d(1.0).SetTranslateOnly(Gf.Vec3d(0.0, y, 0.0))


def chain_rig(joints, heights, *, frames=3, animate=None, path=None, skin_points=None, skin_faces=None):
    """A tube skin (or the given mesh) over a chain of joints at ``heights`` (y, bind = rest).

    animate: {joint index: (axis (3,), degrees at the last frame)}, default the elbow (index 1)
    flexing 120 degrees about X. Returns the stage (saved to ``path`` when given).
    """
    stage = Usd.Stage.CreateNew(str(path)) if path else Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(frames - 1)
    root = UsdSkel.Root.Define(stage, "/Arm")
    stage.SetDefaultPrim(root.GetPrim())
    skel = UsdSkel.Skeleton.Define(stage, SKEL)
    skel.GetJointsAttr().Set(joints)
    topology = UsdSkel.Topology(Vt.TokenArray(joints))
    parents = [topology.GetParent(i) for i in range(len(joints))]
    local_y = [y - (heights[p] if p >= 0 else 0.0) for y, p in zip(heights, parents)]
    skel.GetBindTransformsAttr().Set(Vt.Matrix4dArray([_translate(y) for y in heights]))
    skel.GetRestTransformsAttr().Set(Vt.Matrix4dArray([_translate(y) for y in local_y]))
    anim = UsdSkel.Animation.Define(stage, f"{SKEL}/Anim")
    anim.GetJointsAttr().Set(joints)
    anim.GetTranslationsAttr().Set(Vt.Vec3fArray([Gf.Vec3f(0.0, y, 0.0) for y in local_y]))
    anim.GetScalesAttr().Set(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)] * len(joints)))
    animate = {1: ((1, 0, 0), 120.0)} if animate is None else animate
    for f in range(frames):
        rotations = [Gf.Quatf(1, 0, 0, 0)] * len(joints)
        for j, (axis, degrees) in animate.items():
            angle = degrees * f / max(frames - 1, 1)
            rotations[j] = Gf.Quatf(Gf.Rotation(Gf.Vec3d(*axis), angle).GetQuat())
        anim.GetRotationsAttr().Set(Vt.QuatfArray(rotations), f)
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])
    points, faces = tube_mesh() if skin_points is None else (skin_points, skin_faces)
    mesh = UsdGeom.Mesh.Define(stage, SKIN)
    mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(np.asarray(points, dtype=np.float32)))
    mesh.GetFaceVertexCountsAttr().Set(Vt.IntArray([3] * len(faces)))
    mesh.GetFaceVertexIndicesAttr().Set(Vt.IntArray.FromNumpy(np.asarray(faces, dtype=np.int32).reshape(-1)))
    mesh.GetSubdivisionSchemeAttr().Set("none")
    UsdSkel.BindingAPI.Apply(mesh.GetPrim()).CreateSkeletonRel().SetTargets([skel.GetPath()])
    return stage


def add_skin_settings(stage, muscles=()):
    authoring.apply_skin_settings(stage.GetPrimAtPath(SKIN), muscles=list(muscles), alpha=0.15, blend_band=0.1,
                                  weight_smoothing=8)


def biceps(stage, *, origin="Shoulder", insertion="Shoulder/Elbow", path="/Arm/Muscles/Biceps", **options):
    authoring.define_muscle(stage, path, authoring.MuscleSpec(
        "point", skeleton=SKEL, origin_joint=origin, origin_point=(0, -2, 2.8), insertion_joint=insertion,
        insertion_point=(0, -29, 2.6), axes=(10.0, 2.2, 1.4), b_direction=(1, 0, 0), **options,
    ))
    return path


def _bound(stage) -> binding.BoundRig:
    return binding.bind(Rig(stage))


def _all_frames(rig: binding.BoundRig, **options) -> list:
    evaluator = Evaluator(rig, **options)
    return [evaluator.evaluate(t) for t in rig.rig.time_codes()]


def _assert_finite(rig: binding.BoundRig, frames) -> None:
    for frame in frames:
        assert all(np.all(np.isfinite(p)) for p in frame.skin_points), frame.time
        assert all(np.all(np.isfinite(p)) for p in frame.muscle_points), frame.time
        assert np.all(np.isfinite(frame.muscle_volumes)), frame.time


def _assert_weights_valid(rig: binding.BoundRig) -> None:
    for skin in rig.skins:
        w = skin.joint_weights
        assert np.all(np.isfinite(w)) and np.all(w >= 0)
        np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-6)
        assert skin.joint_indices.min() >= 0 and skin.joint_indices.max() < len(rig.rig.joints)


def _bake(stage, tmp_path, name="rig.usda", *args) -> tuple[int, Usd.Stage]:
    source = tmp_path / name
    stage.GetRootLayer().Export(str(source))
    out = tmp_path / f"baked_{name}"
    code = cli.main(["bake", str(source), "-o", str(out), "-q", *args])
    assert code == 0
    return code, Usd.Stage.Open(str(out))


def _check(stage, tmp_path, capsys, name="check.usda") -> tuple[int, list[str]]:
    source = tmp_path / name
    stage.GetRootLayer().Export(str(source))
    code = cli.main(["check", str(source)])
    return code, capsys.readouterr().out.splitlines()


def _baked_points(baked: Usd.Stage, path: str, time: float) -> np.ndarray:
    return np.array(baked.GetPrimAtPath(path).GetAttribute("points").Get(time))


# --------------------------------------------------------------------------- muscles and vertices


def test_a_muscle_that_binds_no_vertex_bakes_and_check_warns(tmp_path, capsys):
    stage = make_tube_rig(frames=3, muscles=False)
    biceps(stage)
    # deep inside the arm: its field never reaches arm:alpha at the skin
    authoring.define_muscle(stage, "/Arm/Muscles/Deep", authoring.MuscleSpec(
        "segment", skeleton=SKEL, origin_joint="Shoulder", origin_point=(0, -10, 0),
        insertion_joint="Shoulder/Elbow", insertion_point=(0, -40, 0), points=[(0, -10, 0), (0, -40, 0)],
        radii=[0.3],
    ))
    add_skin_settings(stage)
    rig = _bound(stage)
    index = rig.skins[0].muscles.muscle_index
    deep = rig.skins[0].skin.muscle_ids.index(rig.rig.muscle_index("/Arm/Muscles/Deep"))
    assert not np.any(index == deep) and np.any(index >= 0)
    frames = _all_frames(rig)
    _assert_finite(rig, frames)
    code, lines = _check(stage, tmp_path, capsys)
    assert code == 0, lines
    assert any(line.startswith("WARNING /Arm/Muscles/Deep: binds no skin vertex") for line in lines), lines
    assert not any("/Arm/Muscles/Biceps" in line for line in lines), lines
    _, baked = _bake(stage, tmp_path)
    preview = _baked_points(baked, "/Arm/MusclePreviews/Deep", 2)
    assert len(preview) and np.all(np.isfinite(preview)), "its preview is baked all the same"
    assert baked.GetPrimAtPath("/Arm/Muscles/Deep").GetAttribute("arm:volume").Get(2) > 0


def test_a_muscle_no_skin_lists_is_baked_and_reported(tmp_path, capsys):
    stage = make_tube_rig(frames=3, muscles=False)
    listed = biceps(stage)
    biceps(stage, path="/Arm/Muscles/Spare")
    add_skin_settings(stage, muscles=[listed])
    code, lines = _check(stage, tmp_path, capsys)
    assert code == 0
    assert any(line.startswith("WARNING /Arm/Muscles/Spare: binds no skin vertex: no skin lists it") for line in lines)
    _, baked = _bake(stage, tmp_path)
    assert np.all(np.isfinite(_baked_points(baked, "/Arm/MusclePreviews/Spare", 2)))


def test_vertices_bound_to_no_muscle_follow_the_joints_only():
    stage = make_tube_rig(frames=3, muscles=False, weights=True)
    biceps(stage)
    add_skin_settings(stage)
    rig = _bound(stage)
    unbound = rig.skins[0].muscles.muscle_index < 0
    assert unbound.any() and not unbound.all()
    # except within the local smoothing radius of a bound vertex, which shares its displacement
    region = Evaluator(rig).skins[0].smoothing[0]
    unbound[region] = False
    assert unbound.any()
    lbs = _all_frames(rig, muscles=False)
    for frame, glob in zip(_all_frames(rig), lbs):
        assert np.array_equal(frame.skin_points[0][unbound], glob.skin_points[0][unbound]), frame.time


def test_a_skin_whose_muscles_bind_nothing_is_plain_skinning():
    stage = make_tube_rig(frames=3, muscles=False, weights=True)
    authoring.define_muscle(stage, "/Arm/Muscles/Far", authoring.MuscleSpec(
        "point", skeleton=SKEL, origin_joint="Shoulder", origin_point=(40, 0, 0),
        insertion_joint="Shoulder/Elbow", insertion_point=(40, -30, 0), axes=(12, 2, 2),
    ))
    add_skin_settings(stage)
    rig = _bound(stage)
    assert np.all(rig.skins[0].muscles.muscle_index == -1)
    for frame, glob in zip(_all_frames(rig), _all_frames(rig, muscles=False)):
        assert np.array_equal(frame.skin_points[0], glob.skin_points[0])


def test_a_skin_without_arm_skin_api_beside_muscles_bakes_the_muscles_and_skins_rigidly(tmp_path):
    stage = make_tube_rig(frames=3, muscles=False, weights=True)
    biceps(stage)
    rig = _bound(stage)
    assert rig.skins[0].skin.settings is None
    for frame, glob in zip(_all_frames(rig), _all_frames(rig, muscles=False)):
        assert np.array_equal(frame.skin_points[0], glob.skin_points[0])
    _, baked = _bake(stage, tmp_path)
    assert np.all(np.isfinite(_baked_points(baked, "/Arm/MusclePreviews/Biceps", 2)))
    assert not baked.GetPrimAtPath(SKIN).GetAttribute("primvars:arm:muscleIndex")


def test_a_skin_settings_on_a_rig_with_no_muscle_bakes(tmp_path):
    stage = make_tube_rig(frames=3, muscles=False)
    add_skin_settings(stage)
    _, baked = _bake(stage, tmp_path)
    points = _baked_points(baked, SKIN, 2)
    assert np.all(np.isfinite(points)) and not np.allclose(points, _baked_points(baked, SKIN, 0))
    assert not baked.GetPrimAtPath("/Arm/MusclePreviews")


# --------------------------------------------------------------------------- coincident joints


@pytest.mark.parametrize("joints, heights, animate", [
    (TWIST, [0.0, -25.0, -25.0, -50.0], {1: ((1, 0, 0), 120.0), 2: ((0, 1, 0), 70.0)}),  # twist on the elbow
    (TWIST, [0.0, -25.0, -50.0, -50.0], None),  # a zero-length leaf bone at the wrist
    (["Root", *("Root/" + j for j in ARM)], [0.0, 0.0, -25.0, -50.0], {2: ((1, 0, 0), 120.0)}),  # root on shoulder
    (TWIST, [-25.0, -25.0, -25.0, -25.0], {1: ((1, 0, 0), 90.0)}),  # every joint in one point
], ids=["twist-on-elbow", "zero-length-leaf", "root-on-shoulder", "all-in-one-point"])
def test_coincident_joints_bind_and_bake_finite(joints, heights, animate, tmp_path):
    stage = chain_rig(joints, heights, animate=animate)
    # a muscle from the shoulder to the last joint, one between the two joints nearest the elbow
    biceps(stage, origin=joints[0], insertion=joints[-1])
    authoring.define_muscle(stage, "/Arm/Muscles/Chain", authoring.MuscleSpec(
        "segment", skeleton=SKEL, origin_joint=joints[1], origin_point=(2.5, -15, 0), insertion_joint=joints[2],
        insertion_point=(2.5, -45, 0), points=[(2.5, -15, 0), (2.8, -25, 0), (2.5, -35, 0), (2.0, -45, 0)],
        radii=[1.2, 1.4, 1.0],
    ))
    add_skin_settings(stage)
    rig = _bound(stage)
    _assert_weights_valid(rig)
    frames = _all_frames(rig)
    _assert_finite(rig, frames)
    rest = np.array([m.rest_volume for m in rig.muscles])
    for frame in frames:
        np.testing.assert_allclose(frame.muscle_volumes, rest, rtol=0.01)
    _, baked = _bake(stage, tmp_path)
    assert np.all(np.isfinite(_baked_points(baked, SKIN, 2)))


def test_faces_at_coincident_joints_go_to_the_deeper_joint():
    """Ties between coincident joints go to the deeper one, so a twist joint on the elbow gets the
    forearm's faces and its rotation (pronation) reaches the skin."""
    stage = chain_rig(TWIST, [0.0, -25.0, -25.0, -50.0], animate={2: ((0, 1, 0), 90.0)})
    rig = _bound(stage)
    skin = rig.skins[0]
    used = np.unique(skin.joint_indices[skin.joint_weights > 0])
    assert 2 in used and 1 not in used
    frames = _all_frames(rig)
    forearm = skin.skin.points[:, 1] < -35
    assert not np.allclose(frames[-1].skin_points[0][forearm], skin.skin.points[forearm], atol=0.5)


def test_a_muscle_on_a_single_joint_moves_rigidly_with_it():
    stage = make_tube_rig(frames=3, muscles=False, flex_deg=120)
    path = "/Arm/Muscles/Forearm"
    authoring.define_muscle(stage, path, authoring.MuscleSpec(
        "point", skeleton=SKEL, origin_joint="Shoulder/Elbow", origin_point=(0, -29, 2.5),
        insertion_joint="Shoulder/Elbow", insertion_point=(0, -46, 2.5), axes=(7, 2, 1.5),
        volume_mode="paperRule",
    ))
    add_skin_settings(stage)
    rig = _bound(stage)
    frames = _all_frames(rig)
    elbow = rig.rig.skinning_transforms(2.0)[1]
    rest_preview = rig.muscles[0].preview_rest_points
    moved = rest_preview @ elbow[:3, :3] + elbow[3, :3]
    np.testing.assert_allclose(frames[-1].muscle_points[0], moved, atol=1e-6 * np.ptp(rest_preview))
    assert frames[-1].muscle_volumes[0] == pytest.approx(rig.muscles[0].rest_volume, rel=1e-9)


# --------------------------------------------------------------------------- smallest muscles


def _assert_binds_and_holds(stage, tmp_path, name):
    add_skin_settings(stage)
    rig = _bound(stage)
    assert np.any(rig.skins[0].muscles.muscle_index == 0), "the muscle binds the skin over it"
    frames = _all_frames(rig)
    _assert_finite(rig, frames)
    for frame in frames:
        assert frame.muscle_volumes[0] == pytest.approx(rig.muscles[0].rest_volume, rel=0.01)
    lbs = _all_frames(rig, muscles=False)[-1].skin_points[0]
    assert not np.allclose(frames[-1].skin_points[0], lbs), "the muscle deforms the skin"
    _, baked = _bake(stage, tmp_path, f"{name}.usda")
    assert np.all(np.isfinite(_baked_points(baked, f"/Arm/MusclePreviews/{name}", 2)))


def test_a_two_point_chain(tmp_path):
    stage = make_tube_rig(frames=3, muscles=False, flex_deg=120)
    authoring.define_muscle(stage, "/Arm/Muscles/Line", authoring.MuscleSpec(
        "segment", skeleton=SKEL, origin_joint="Shoulder", origin_point=(2.5, -15, 0),
        insertion_joint="Shoulder/Elbow", insertion_point=(2.5, -40, 0), points=[(2.5, -15, 0), (2.5, -40, 0)],
        radii=[1.5],
    ))
    _assert_binds_and_holds(stage, tmp_path, "Line")


def test_a_single_triangle_sheet(tmp_path):
    stage = make_tube_rig(frames=3, muscles=False, flex_deg=120)
    authoring.define_muscle(stage, "/Arm/Muscles/Patch", authoring.MuscleSpec(
        "triangle", skeleton=SKEL, origin_joint="Shoulder", origin_point=(0, -2, -3.4),
        insertion_joint="Shoulder/Elbow", insertion_point=(0, -30, -3.4),
        points=[(-2, -2, -3.4), (2, -2, -3.4), (0, -30, -3.4)], triangles=[(0, 2, 1)], radii=[0.9],
    ))
    _assert_binds_and_holds(stage, tmp_path, "Patch")


# --------------------------------------------------------------------------- skin and time


def test_a_skin_point_no_face_uses_is_skinned_and_finite(tmp_path):
    points, faces = tube_mesh()
    stray = np.array([[0.5, -20.0, 0.5]])  # inside the arm, used by no face
    stage = chain_rig(ARM, [0.0, -25.0, -50.0], skin_points=np.vstack([points, stray]), skin_faces=faces)
    biceps(stage)
    add_skin_settings(stage)
    rig = _bound(stage)
    _assert_weights_valid(rig)
    _assert_finite(rig, _all_frames(rig))
    _, baked = _bake(stage, tmp_path)
    assert np.all(np.isfinite(_baked_points(baked, SKIN, 2)))


def test_a_one_frame_range_bakes_one_sample(tmp_path):
    stage = make_tube_rig(frames=3)
    _, baked = _bake(stage, tmp_path, "rig.usda", "--start", "1", "--end", "1")
    assert baked.GetPrimAtPath(SKIN).GetAttribute("points").GetTimeSamples() == [1.0]
