"""Authoring API: round trips through a .usda file and validation that names prim and attribute."""

import numpy as np
import pytest
from pxr import Usd, UsdGeom, UsdSkel

from usdarm import authoring, tokens
from usdarm.errors import UsdArmError

JOINTS = ["Root", "Root/Upper", "Root/Upper/Lower"]


def _stage():
    stage = Usd.Stage.CreateInMemory()
    UsdSkel.Root.Define(stage, "/Arm")
    skel = UsdSkel.Skeleton.Define(stage, "/Arm/Skel")
    skel.GetJointsAttr().Set(JOINTS)
    mesh = UsdGeom.Mesh.Define(stage, "/Arm/Skin")
    return stage, skel, mesh


def _point(stage, **overrides):
    args = dict(
        skeleton="/Arm/Skel",
        origin_joint="Root/Upper",
        origin_point=(0, 10, 0),
        insertion_joint="Root/Upper/Lower",
        insertion_point=(0, -10, 0),
        axes=(8.0, 2.0, 1.5),
        b_direction=(1, 0, 0),
        center_fraction=0.4,
    )
    args.update(overrides)
    return authoring.define_muscle(stage, "/Arm/Muscles/Biceps", authoring.MuscleSpec("point", **args))


def test_round_trip_through_usda(tmp_path):
    stage, skel, mesh = _stage()
    _point(stage, field_function="nishimura", volume_mode="paperRule")
    authoring.define_muscle(stage, "/Arm/Muscles/Chain", authoring.MuscleSpec(
        "segment", skeleton="/Arm/Skel", origin_joint="Root/Upper", origin_point=(1, 5, 0),
        insertion_joint="Root/Upper/Lower", insertion_point=(1, -20, 0),
        points=[(1, 5, 0), (1.5, -5, 0), (1, -20, 0)], radii=[1.0, 0.5], interpolation="translate",
    ))
    authoring.define_muscle(stage, "/Arm/Muscles/Sheet", authoring.MuscleSpec(
        "triangle", skeleton="/Arm/Skel", origin_joint="Root", origin_point=(0, 0, 0),
        insertion_joint="Root/Upper", insertion_point=(0, 5, 5),
        points=[(0, 0, 0), (4, 0, 0), (0, 4, 0), (4, 4, 1)], triangles=[(0, 1, 2), (1, 3, 2)], radii=[0.5, 0.7],
    ))
    authoring.apply_skeleton_settings(skel.GetPrim(), roles={"GH": "Root/Upper", "UH": "Root/Upper/Lower"},
                                      binding_offsets=[0.0, 2.5, -1.0])
    authoring.apply_skin_settings(mesh.GetPrim(), muscles=["/Arm/Muscles/Biceps", "/Arm/Muscles/Sheet"],
                                  alpha=0.2, blend_band=0.05, projection_target="alpha", weight_smoothing=3,
                                  slide_fold_limit=45.0, slide_fold_region="elbow", elbow_contact="forearmYields",
                                  elbow_contact_fold_limit=30.0, slide_fold_release=2.0)
    path = tmp_path / "rig.usda"
    stage.GetRootLayer().Export(str(path))

    again = Usd.Stage.Open(str(path))
    prims = authoring.find_muscles(again)
    assert [p.GetName() for p in prims] == ["Biceps", "Chain", "Sheet"]
    biceps, chain, sheet = (authoring.read_muscle(p) for p in prims)
    assert biceps.kind == "point" and biceps.skeleton == "/Arm/Skel"
    np.testing.assert_allclose(biceps.axes, [8, 2, 1.5])
    assert biceps.center_fraction == pytest.approx(0.4)
    assert biceps.field_function == "nishimura" and biceps.volume_mode == "paperRule"
    np.testing.assert_allclose(chain.points[1], [1.5, -5, 0])
    np.testing.assert_allclose(chain.radii, [1.0, 0.5])
    assert chain.interpolation == "translate"
    assert sheet.triangles.tolist() == [[0, 1, 2], [1, 3, 2]]
    np.testing.assert_allclose(sheet.radii, [0.5, 0.7])
    for spec in (biceps, chain, sheet):
        assert authoring.muscle_findings(spec, JOINTS) == []
    assert sheet.vertex_radii is None  # unauthored: the paper's sheet

    settings = authoring.read_skeleton_settings(again.GetPrimAtPath("/Arm/Skel"))
    assert settings.roles["GH"] == "Root/Upper" and settings.roles["SC"] == ""
    np.testing.assert_allclose(settings.binding_offsets, [0, 2.5, -1])
    skin = authoring.read_skin_settings(again.GetPrimAtPath("/Arm/Skin"))
    assert skin.muscles == ["/Arm/Muscles/Biceps", "/Arm/Muscles/Sheet"]
    assert skin.alpha == pytest.approx(0.2) and skin.projection_target == "alpha" and skin.weight_smoothing == 3
    assert skin.slide_fold_limit == pytest.approx(45.0) and skin.elbow_contact == "forearmYields"
    assert skin.slide_fold_region == "elbow" and skin.elbow_contact_fold_limit == pytest.approx(30.0)
    assert skin.slide_fold_release == pytest.approx(2.0)
    assert tokens.SKIN_API in again.GetPrimAtPath("/Arm/Skin").GetAppliedSchemas()


@pytest.mark.parametrize(
    "overrides, attribute",
    [
        (dict(axes=(8, -1, 1)), tokens.AXES),
        (dict(axes=(8, float("nan"), 1)), tokens.AXES),
        (dict(origin_joint="Nope"), tokens.ORIGIN_JOINT),
        (dict(insertion_joint=""), tokens.INSERTION_JOINT),
        (dict(insertion_point=(0, 10, 0)), tokens.INSERTION_POINT),
        (dict(b_direction=(0, 1, 0)), tokens.B_DIRECTION),
        (dict(center_fraction=1.5), tokens.CENTER_FRACTION),
        (dict(field_function="gauss"), tokens.FIELD_FUNCTION),
        (dict(threshold=1.0), tokens.THRESHOLD),
        (dict(interpolation="lerp"), tokens.INTERPOLATION),
        (dict(skeleton="/Arm/Missing"), tokens.SKELETON),
    ],
)
def test_bad_point_arguments_name_prim_and_attribute(overrides, attribute):
    stage, _, _ = _stage()
    with pytest.raises(ValueError) as info:
        _point(stage, **overrides)
    assert isinstance(info.value, UsdArmError)
    assert f"/Arm/Muscles/Biceps.{attribute}" in str(info.value)
    assert not stage.GetPrimAtPath("/Arm/Muscles/Biceps"), "nothing is authored when validation fails"


def test_smooth_sheet_round_trip(tmp_path):
    """arm:vertexRadii is authored (and arm:radii is not), read back, and makes the shape smooth."""
    from usdarm.muscle_spec import shape_of

    stage, _, _ = _stage()
    prim = authoring.define_muscle(stage, "/Arm/Muscles/Sheet", authoring.MuscleSpec(
        "triangle", skeleton="/Arm/Skel", origin_joint="Root", origin_point=(0, 0, 0),
        insertion_joint="Root/Upper", insertion_point=(0, 5, 5),
        points=[(0, 0, 0), (4, 0, 0), (0, 4, 0), (4, 4, 1)], triangles=[(0, 1, 2), (1, 3, 2)],
        vertex_radii=[0.3, 0.6, 0.6, 0.3],
    ))
    assert prim.GetAttribute(tokens.VERTEX_RADII).HasAuthoredValue()
    assert not prim.GetAttribute(tokens.RADII).HasAuthoredValue()
    path = tmp_path / "smooth.usda"
    stage.GetRootLayer().Export(str(path))
    again = Usd.Stage.Open(str(path))
    sheet = authoring.read_muscle(again.GetPrimAtPath("/Arm/Muscles/Sheet"))
    np.testing.assert_allclose(sheet.vertex_radii, [0.3, 0.6, 0.6, 0.3])
    assert authoring.muscle_findings(sheet, JOINTS) == []
    shape = shape_of(sheet)
    assert shape.smooth and np.allclose(shape.radii, [0.6, 0.6])
    with pytest.raises(UsdArmError, match=r"/Arm/Muscles/Bad\.arm:vertexRadii: has 3 values for 4 points"):
        authoring.define_muscle(stage, "/Arm/Muscles/Bad", authoring.MuscleSpec(
            "triangle", skeleton="/Arm/Skel", origin_joint="Root", origin_point=(0, 0, 0),
            insertion_joint="Root/Upper", insertion_point=(0, 5, 5),
            points=[(0, 0, 0), (4, 0, 0), (0, 4, 0), (4, 4, 1)], triangles=[(0, 1, 2), (1, 3, 2)],
            vertex_radii=[0.3, 0.6, 0.6],
        ))


def test_bad_chain_and_sheet_arguments():
    stage, _, _ = _stage()
    common = dict(skeleton="/Arm/Skel", origin_joint="Root", origin_point=(0, 0, 0),
                  insertion_joint="Root/Upper", insertion_point=(0, 5, 0))
    with pytest.raises(UsdArmError, match=r"/Arm/C\.arm:radii: has 1 values for 2 segments"):
        authoring.define_muscle(stage, "/Arm/C", authoring.MuscleSpec(
            "segment", points=[(0, 0, 0), (0, 1, 0), (0, 2, 0)], radii=[1], **common,
        ))
    with pytest.raises(UsdArmError, match=r"/Arm/C\.arm:points: segment 0 has zero length"):
        authoring.define_muscle(stage, "/Arm/C", authoring.MuscleSpec(
            "segment", points=[(0, 0, 0), (0, 0, 0), (0, 2, 0)], radii=[1, 1], **common,
        ))
    with pytest.raises(UsdArmError, match=r"/Arm/C\.arm:radii: must be finite and > 0"):
        authoring.define_muscle(stage, "/Arm/C", authoring.MuscleSpec(
            "segment", points=[(0, 0, 0), (0, 2, 0)], radii=[0.0], **common,
        ))
    with pytest.raises(UsdArmError, match=r"/Arm/T\.arm:triangleIndices: holds indices outside"):
        authoring.define_muscle(stage, "/Arm/T", authoring.MuscleSpec(
            "triangle", points=[(0, 0, 0), (1, 0, 0), (0, 1, 0)], triangles=[(0, 1, 3)], radii=[1], **common,
        ))
    with pytest.raises(UsdArmError, match=r"/Arm/T\.arm:triangleIndices: triangle 0 is degenerate"):
        authoring.define_muscle(stage, "/Arm/T", authoring.MuscleSpec(
            "triangle", points=[(0, 0, 0), (1, 0, 0), (2, 0, 0)], triangles=[(0, 1, 2)], radii=[1], **common,
        ))


def test_bad_settings_name_prim_and_attribute():
    stage, skel, mesh = _stage()
    with pytest.raises(UsdArmError, match=r"/Arm/Skel\.arm:ghJoint: names 'X'"):
        authoring.apply_skeleton_settings(skel.GetPrim(), roles={"GH": "X"})
    with pytest.raises(UsdArmError, match=r"/Arm/Skel\.arm:bindingOffsets: has 2 values for 3 joints"):
        authoring.apply_skeleton_settings(skel.GetPrim(), roles={}, binding_offsets=[0, 1])
    with pytest.raises(UsdArmError, match=r"/Arm/Skin\.arm:alpha"):
        authoring.apply_skin_settings(mesh.GetPrim(), muscles=[], alpha=0.0)
    with pytest.raises(UsdArmError, match=r"/Arm/Skin\.arm:blendBand"):
        authoring.apply_skin_settings(mesh.GetPrim(), muscles=[], alpha=0.1, blend_band=0.2)
    with pytest.raises(UsdArmError, match=r"/Arm/Skin\.arm:elbowContact: is 'planes'"):
        authoring.apply_skin_settings(mesh.GetPrim(), muscles=[], elbow_contact="planes")
    with pytest.raises(UsdArmError, match=r"/Arm/Skin\.arm:slideFoldRegion: is 'armpit'"):
        authoring.apply_skin_settings(mesh.GetPrim(), muscles=[], slide_fold_region="armpit")
    with pytest.raises(UsdArmError, match=r"/Arm/Skin\.arm:elbowContactFoldLimit: is 0.0"):
        authoring.apply_skin_settings(mesh.GetPrim(), muscles=[], elbow_contact_fold_limit=0.0)
    with pytest.raises(UsdArmError, match=r"/Arm/Skin\.arm:slideFoldRelease: is 1.2; it must be 0 \(never\) or above 1.3"):
        authoring.apply_skin_settings(mesh.GetPrim(), muscles=[], slide_fold_release=1.2)
    with pytest.raises(UsdArmError, match=r"/Arm/Skin\.arm:muscles: targets /Arm/Nope"):
        authoring.apply_skin_settings(mesh.GetPrim(), muscles=["/Arm/Nope"])
