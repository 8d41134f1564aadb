"""A character that uses UsdSkel beyond one arm skin, built in the tests.

Under one SkelRoot /Arm (the tube rig of small_rigs, its skin with ArmSkinAPI and muscles):

- /Arm/Skin: the muscle skin, with blend shapes (one sparse with an inbetween, one dense) and
  the skinning method given;
- /Arm/Garment: a looser tube without ArmSkinAPI, dual-quaternion skinned, its own skel:joints
  order, a geomBindTransform, a translate of its own, vertex normals, a sparse blend shape with
  two inbetweens (one below 0) and normal offsets;
- /Arm/Hair: BasisCurves with widths, skinned to the elbow and wrist;
- /Arm/Dots: Points with widths, dual-quaternion skinned across the elbow;
- /Arm/Prop: an Xform binding constant influences (the wrist), which the cube under it inherits:
  a rigidly skinned prop;
- /Arm/Skel2 with its own animation and /Arm/Tail, a mesh with vertex normals skinned to it.

The animation drives both blend-shape channels through values past 1 and below 0.
"""

from __future__ import annotations

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

from small_rigs import JOINTS, _matrix, make_tube_rig, tube_mesh

FRAMES = 5
SHAPE_NAMES = ["flex", "swell", "sag"]
SHAPE_WEIGHTS = [  # per frame, in SHAPE_NAMES order
    [0.0, 0.0, 0.0], [0.3, 0.5, -0.4], [0.75, 1.0, 0.5], [1.2, 0.2, 1.0], [-0.3, 0.8, 0.25],
]


def _vec3f(values) -> Vt.Vec3fArray:
    return Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(values, dtype=np.float32).reshape(-1, 3))


def _blend_shape(stage, path, offsets, *, indices=None, normal_offsets=None, inbetweens=()):
    shape = UsdSkel.BlendShape.Define(stage, path)
    shape.CreateOffsetsAttr().Set(_vec3f(offsets))
    if indices is not None:
        shape.CreatePointIndicesAttr().Set(Vt.IntArray.FromNumpy(np.asarray(indices, dtype=np.int32)))
    if normal_offsets is not None:
        shape.CreateNormalOffsetsAttr().Set(_vec3f(normal_offsets))
    for name, weight, sub_offsets, sub_normals in inbetweens:
        inbetween = shape.CreateInbetween(name)
        inbetween.SetWeight(weight)
        inbetween.SetOffsets(_vec3f(sub_offsets))
        if sub_normals is not None:
            inbetween.SetNormalOffsets(_vec3f(sub_normals))
    return shape


def _mesh(stage, path, points, faces):
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.GetPointsAttr().Set(_vec3f(points))
    mesh.GetFaceVertexCountsAttr().Set(Vt.IntArray([len(f) for f in faces]))
    mesh.GetFaceVertexIndicesAttr().Set(Vt.IntArray.FromNumpy(np.asarray(faces, dtype=np.int32).reshape(-1)))
    mesh.GetSubdivisionSchemeAttr().Set("none")
    return mesh


def _elbow_weights(points):
    y = points[:, 1]
    w_elbow = np.clip((-y - 18.0) / 14.0, 0, 1)
    indices = np.stack([np.zeros(len(y)), np.ones(len(y))], axis=1).astype(np.int32)
    weights = np.stack([1 - w_elbow, w_elbow], axis=1).astype(np.float32)
    return indices, weights


def _bind(prim, skeleton, indices, weights, *, joints=None, geom_bind=None, method=None, interpolation="vertex"):
    binding = UsdSkel.BindingAPI.Apply(prim)
    binding.CreateSkeletonRel().SetTargets([skeleton])
    k = indices.shape[1] if indices.ndim == 2 else len(indices)
    binding.CreateJointIndicesPrimvar(interpolation == "constant", k).Set(
        Vt.IntArray.FromNumpy(np.ascontiguousarray(indices, dtype=np.int32).reshape(-1)))
    binding.CreateJointWeightsPrimvar(interpolation == "constant", k).Set(
        Vt.FloatArray.FromNumpy(np.ascontiguousarray(weights, dtype=np.float32).reshape(-1)))
    if joints is not None:
        binding.CreateJointsAttr().Set(Vt.TokenArray(joints))
    if geom_bind is not None:
        binding.CreateGeomBindTransformAttr().Set(Gf.Matrix4d(*np.asarray(geom_bind).reshape(-1).tolist()))
    if method is not None:
        binding.CreateSkinningMethodAttr().Set(method)
    return binding


def _shapes(binding, names, paths):
    binding.CreateBlendShapesAttr().Set(Vt.TokenArray(names))
    binding.CreateBlendShapeTargetsRel().SetTargets([Sdf.Path(p) for p in paths])


def make_character(path, *, skin_method: str = "classicLinear", tail_normals: str = "vertex"):
    """Write the character (module docstring) to ``path``; returns the stage.

    tail_normals: "vertex" or "faceVarying" (one normal per face corner) on /Arm/Tail.
    """
    stage = Usd.Stage.CreateNew(str(path))
    make_tube_rig(stage=stage, frames=FRAMES, flex_deg=110.0, muscles=True, weights=True)
    skel_path = Sdf.Path("/Arm/Skel")
    anim = UsdSkel.Animation(stage.GetPrimAtPath("/Arm/Skel/Anim"))
    anim.CreateBlendShapesAttr().Set(Vt.TokenArray(SHAPE_NAMES))
    for frame, weights in enumerate(SHAPE_WEIGHTS):
        anim.CreateBlendShapeWeightsAttr().Set(Vt.FloatArray(weights), frame)
    # the shoulder turns too, so the dual quaternions differ from linear blending everywhere
    rotations = anim.GetRotationsAttr()
    for frame in range(FRAMES):
        values = list(rotations.Get(frame))
        values[0] = Gf.Quatf(Gf.Rotation(Gf.Vec3d(0, 0, 1), 25.0 * frame / (FRAMES - 1)).GetQuat())
        values[2] = Gf.Quatf(Gf.Rotation(Gf.Vec3d(0, 1, 0), -40.0 * frame / (FRAMES - 1)).GetQuat())
        rotations.Set(Vt.QuatfArray(values), frame)

    skin = stage.GetPrimAtPath("/Arm/Skin")
    skin_points = np.array(UsdGeom.Mesh(skin).GetPointsAttr().Get(), dtype=np.float64)
    skin_binding = UsdSkel.BindingAPI(skin)
    skin_binding.CreateSkinningMethodAttr().Set(skin_method)
    front = np.flatnonzero((skin_points[:, 2] > 2.0) & (skin_points[:, 1] < -10) & (skin_points[:, 1] > -30))
    _blend_shape(stage, "/Arm/Skin/Flex", np.tile([0.0, 0.0, 0.6], (len(front), 1)) * (1 + 0.01 * np.arange(len(front)))[:, None],
                 indices=front, inbetweens=[("half", 0.5, np.tile([0.0, 0.2, 0.5], (len(front), 1)), None)])
    _blend_shape(stage, "/Arm/Skin/Swell", 0.05 * skin_points * np.array([1.0, 0.0, 1.0]))
    _shapes(skin_binding, ["swell", "flex"], ["/Arm/Skin/Swell", "/Arm/Skin/Flex"])

    points, faces = tube_mesh(length=46.0, radius=5.6, sections=24, spacing=2.0, cap_rings=3)
    garment = _mesh(stage, "/Arm/Garment", points, faces)
    UsdGeom.XformCommonAPI(garment).SetTranslate((0.0, -1.0, 0.0))
    normals = points * np.array([1.0, 0.0, 1.0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-9)
    normals[np.linalg.norm(normals, axis=1) < 0.5] = (0.0, 1.0, 0.0)
    garment.GetNormalsAttr().Set(_vec3f(normals))
    garment.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    indices, weights = _elbow_weights(points + (0.0, -1.0, 0.0))
    geom_bind = _matrix((0.0, -1.0, 0.0))  # the garment's own translate, as UsdSkel wants it bound
    # its own joint order: elbow first
    garment_binding = _bind(garment.GetPrim(), skel_path, 1 - indices, weights, joints=[JOINTS[1], JOINTS[0]],
                            geom_bind=geom_bind, method="dualQuaternion")
    sleeve = np.flatnonzero(points[:, 1] < -24)
    _blend_shape(stage, "/Arm/Garment/Sag", np.tile([0.0, -0.8, 0.3], (len(sleeve), 1)), indices=sleeve,
                 normal_offsets=np.tile([0.0, -0.3, 0.0], (len(sleeve), 1)),
                 inbetweens=[("low", -0.5, np.tile([0.4, 0.0, 0.0], (len(sleeve), 1)), np.tile([0.2, 0.0, 0.0], (len(sleeve), 1))),
                             ("mid", 0.4, np.tile([0.0, -0.5, 0.0], (len(sleeve), 1)), None)])
    _shapes(garment_binding, ["sag"], ["/Arm/Garment/Sag"])

    hair = UsdGeom.BasisCurves.Define(stage, "/Arm/Hair")
    curve_points = np.array([[x, -20.0 - 4.0 * i, 5.0] for x in (-1.0, 1.0) for i in range(6)])
    hair.GetPointsAttr().Set(_vec3f(curve_points))
    hair.GetCurveVertexCountsAttr().Set(Vt.IntArray([6, 6]))
    hair.GetTypeAttr().Set(UsdGeom.Tokens.linear)
    hair.GetWidthsAttr().Set(Vt.FloatArray([0.4] * len(curve_points)))
    hair.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
    indices, weights = _elbow_weights(curve_points)
    _bind(hair.GetPrim(), skel_path, indices + 1, weights)  # elbow and wrist

    dots = UsdGeom.Points.Define(stage, "/Arm/Dots")
    dot_points = np.array([[4.5 * np.cos(a), -26.0 - 3.0 * np.sin(3 * a), 4.5 * np.sin(a)] for a in np.linspace(0, 6, 9)])
    dots.GetPointsAttr().Set(_vec3f(dot_points))
    dots.GetWidthsAttr().Set(Vt.FloatArray([0.6] * len(dot_points)))
    indices, weights = _elbow_weights(dot_points)
    _bind(dots.GetPrim(), skel_path, indices, weights, method="dualQuaternion")

    prop = UsdGeom.Xform.Define(stage, "/Arm/Prop")
    UsdGeom.XformCommonAPI(prop).SetTranslate((0.0, -50.0, 0.0))
    cube = unit_cube()
    _mesh(stage, "/Arm/Prop/Cube", cube[0] * 2.0, cube[1])
    _bind(prop.GetPrim(), skel_path, np.array([0]), np.array([1.0]), joints=[JOINTS[2]],
          geom_bind=_matrix((0.0, -50.0, 0.0)), interpolation="constant")

    skel2 = UsdSkel.Skeleton.Define(stage, "/Arm/Skel2")
    skel2.GetJointsAttr().Set(Vt.TokenArray(["Root", "Root/Tip"]))
    skel2.GetBindTransformsAttr().Set(Vt.Matrix4dArray([_matrix((10, 0, 0)), _matrix((10, -10, 0))]))
    skel2.GetRestTransformsAttr().Set(Vt.Matrix4dArray([_matrix((10, 0, 0)), _matrix((0, -10, 0))]))
    anim2 = UsdSkel.Animation.Define(stage, "/Arm/Skel2/Anim")
    anim2.GetJointsAttr().Set(Vt.TokenArray(["Root", "Root/Tip"]))
    anim2.GetTranslationsAttr().Set(Vt.Vec3fArray([Gf.Vec3f(10, 0, 0), Gf.Vec3f(0, -10, 0)]))
    anim2.GetScalesAttr().Set(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)] * 2))
    for frame in range(FRAMES):
        q = Gf.Quatf(Gf.Rotation(Gf.Vec3d(0, 0, 1), 15.0 * frame).GetQuat())
        anim2.GetRotationsAttr().Set(Vt.QuatfArray([Gf.Quatf(1, 0, 0, 0), q]), frame)
    UsdSkel.BindingAPI.Apply(skel2.GetPrim()).CreateAnimationSourceRel().SetTargets([anim2.GetPath()])
    tail_points = np.array([[10 + dx, -2.0 * i, dz] for i in range(10) for dx, dz in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    tail_faces = [[4 * i + a, 4 * i + (a + 1) % 4, 4 * (i + 1) + (a + 1) % 4, 4 * (i + 1) + a] for i in range(9) for a in range(4)]
    tail_faces += [[1, 0, 3, 2], [36, 37, 38, 39]]  # capped: a closed skin
    tail = _mesh(stage, "/Arm/Tail", tail_points, tail_faces)
    tail_normals_values = (tail_points - (10.0, 0.0, 0.0)) * (1.0, 0.0, 1.0) / np.sqrt(2.0)
    if tail_normals == "faceVarying":
        corners = np.concatenate(tail_faces)
        tail_normals_values = tail_normals_values[corners] + 0.1 * np.arange(len(corners))[:, None] % 1.0
    tail.GetNormalsAttr().Set(_vec3f(tail_normals_values))
    tail.SetNormalsInterpolation(tail_normals)
    w_tip = np.clip((-tail_points[:, 1] - 6.0) / 8.0, 0, 1)
    _bind(tail.GetPrim(), Sdf.Path("/Arm/Skel2"), np.stack([np.zeros(len(w_tip)), np.ones(len(w_tip))], 1),
          np.stack([1 - w_tip, w_tip], 1))
    stage.Save()
    return stage


def unit_cube():
    """(points (8, 3), quads (6, 4)) of a unit cube centred on the origin, outward winding."""
    points = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
    quads = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    return points, quads


#: The prims whose baked values must equal UsdSkel.BakeSkinning's (the muscle skin only without muscles).
OTHER_POINT_PRIMS = ["/Arm/Garment", "/Arm/Hair", "/Arm/Dots", "/Arm/Tail"]
RIGID_PRIMS = ["/Arm/Prop/Cube"]  # the Xform is no skinnable prim: its cube inherits its constant influences
