"""Small hand-made rigs for tests: a capsule-like tube over a 3-joint chain, optional muscles."""

from __future__ import annotations

import numpy as np
import trimesh
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

from usdarm import authoring

JOINTS = ["Shoulder", "Shoulder/Elbow", "Shoulder/Elbow/Wrist"]


def tube_mesh(length=50.0, radius=4.5, sections=48, spacing=1.0, cap_rings=8):
    """Closed tube along -Y from y=0 to y=-length with hemispherical caps: (points (n, 3), triangles (t, 3)).

    Rings every ``spacing`` along the tube so the skin has vertices to bend.
    """
    angles = np.linspace(0.0, 2 * np.pi, sections, endpoint=False)
    circle = np.stack([np.cos(angles), np.zeros_like(angles), np.sin(angles)], axis=1)
    rings = []  # (y, ring radius), top pole first
    for k in range(cap_rings, 0, -1):  # top cap, above y = 0
        phi = 0.5 * np.pi * k / cap_rings
        rings.append((radius * np.sin(phi), radius * np.cos(phi)))
    for y in np.linspace(0.0, -length, int(round(length / spacing)) + 1):
        rings.append((y, radius))
    for k in range(1, cap_rings + 1):  # bottom cap, below y = -length
        phi = 0.5 * np.pi * k / cap_rings
        rings.append((-length - radius * np.sin(phi), radius * np.cos(phi)))
    points = [np.array([[0.0, radius, 0.0]])]
    points += [circle * r + [0.0, y, 0.0] for y, r in rings[1:-1]]
    points.append(np.array([[0.0, -length - radius, 0.0]]))
    points = np.concatenate(points)
    n_rings = len(rings) - 2
    faces = []
    ring = lambda i: 1 + i * sections + (np.arange(sections) % sections)
    nxt = lambda i: 1 + i * sections + ((np.arange(sections) + 1) % sections)
    # outward orientation: the tube runs along -Y, angles go from +X towards +Z
    faces.append(np.stack([np.zeros(sections, int), nxt(0), ring(0)], axis=1))
    for i in range(n_rings - 1):
        a, b, c, d = ring(i), nxt(i), ring(i + 1), nxt(i + 1)
        faces.append(np.stack([a, b, d], axis=1))
        faces.append(np.stack([a, d, c], axis=1))
    last = len(points) - 1
    faces.append(np.stack([ring(n_rings - 1), nxt(n_rings - 1), np.full(sections, last)], axis=1))
    return points, np.concatenate(faces).astype(np.int64)


def _matrix(translation, rotation_deg_z=0.0):
    m = Gf.Matrix4d(1.0)
    m.SetRotateOnly(Gf.Rotation(Gf.Vec3d(0, 0, 1), rotation_deg_z))
    m.SetTranslateOnly(Gf.Vec3d(*translation))
    return m


def make_tube_rig(path=None, *, frames=5, flex_deg=90.0, muscles=True, weights=False, stage=None):
    """A SkelRoot with a 3-joint skeleton, an animation flexing the elbow, a tube skin.

    muscles: define one point muscle (biceps-like), one chain and one sheet and apply ArmSkinAPI.
    weights: author UsdSkel weights (rigid by nearest bone) so UsdSkel itself can skin it.
    """
    stage = stage or (Usd.Stage.CreateNew(str(path)) if path else Usd.Stage.CreateInMemory())
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    stage.SetTimeCodesPerSecond(24)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(frames - 1)
    root = UsdSkel.Root.Define(stage, "/Arm")
    stage.SetDefaultPrim(root.GetPrim())
    skel = UsdSkel.Skeleton.Define(stage, "/Arm/Skel")
    skel.GetJointsAttr().Set(JOINTS)
    world = [_matrix((0, 0, 0)), _matrix((0, -25, 0)), _matrix((0, -50, 0))]
    local = [_matrix((0, 0, 0)), _matrix((0, -25, 0)), _matrix((0, -25, 0))]
    skel.GetBindTransformsAttr().Set(Vt.Matrix4dArray(world))
    skel.GetRestTransformsAttr().Set(Vt.Matrix4dArray(local))
    anim = UsdSkel.Animation.Define(stage, "/Arm/Skel/Anim")
    anim.GetJointsAttr().Set(JOINTS)
    anim.GetTranslationsAttr().Set(Vt.Vec3fArray([Gf.Vec3f(0, 0, 0), Gf.Vec3f(0, -25, 0), Gf.Vec3f(0, -25, 0)]))
    anim.GetScalesAttr().Set(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)] * 3))
    for f in range(frames):
        angle = flex_deg * f / max(frames - 1, 1)
        q = Gf.Rotation(Gf.Vec3d(1, 0, 0), angle).GetQuat()
        rots = [Gf.Quatf(1, 0, 0, 0), Gf.Quatf(q), Gf.Quatf(1, 0, 0, 0)]
        anim.GetRotationsAttr().Set(Vt.QuatfArray(rots), f)
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])

    points, faces = tube_mesh()
    mesh = UsdGeom.Mesh.Define(stage, "/Arm/Skin")
    mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(points.astype(np.float32)))
    mesh.GetFaceVertexCountsAttr().Set(Vt.IntArray([3] * len(faces)))
    mesh.GetFaceVertexIndicesAttr().Set(Vt.IntArray.FromNumpy(faces.reshape(-1).astype(np.int32)))
    mesh.GetSubdivisionSchemeAttr().Set("none")
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    if weights:
        y = points[:, 1]
        w_elbow = np.clip((-y - 20.0) / 10.0, 0, 1)  # blend over 20..30 below the shoulder
        idx = np.stack([np.zeros(len(y)), np.ones(len(y))], axis=1).astype(np.int32)
        wts = np.stack([1 - w_elbow, w_elbow], axis=1).astype(np.float32)
        binding.CreateJointIndicesPrimvar(False, 2).Set(Vt.IntArray.FromNumpy(idx.reshape(-1)))
        binding.CreateJointWeightsPrimvar(False, 2).Set(Vt.FloatArray.FromNumpy(wts.reshape(-1)))
        binding.CreateGeomBindTransformAttr().Set(Gf.Matrix4d(1.0))
    if muscles:
        authoring.define_muscle(stage, "/Arm/Muscles/Biceps", authoring.MuscleSpec(
            "point", skeleton="/Arm/Skel", origin_joint="Shoulder", origin_point=(0, -2, 2.8),
            insertion_joint="Shoulder/Elbow", insertion_point=(0, -29, 2.6), axes=(10.0, 2.2, 1.4),
            b_direction=(1, 0, 0),
        ))
        authoring.define_muscle(stage, "/Arm/Muscles/Chain", authoring.MuscleSpec(
            "segment", skeleton="/Arm/Skel", origin_joint="Shoulder", origin_point=(2.5, -15, 0),
            insertion_joint="Shoulder/Elbow", insertion_point=(2.5, -45, 0),
            points=[(2.5, -15, 0), (2.8, -25, 0), (2.5, -35, 0), (2.0, -45, 0)], radii=[1.2, 1.4, 1.0],
        ))
        authoring.define_muscle(stage, "/Arm/Muscles/Sheet", authoring.MuscleSpec(
            "triangle", skeleton="/Arm/Skel", origin_joint="Shoulder", origin_point=(0, 0, -3.4),
            insertion_joint="Shoulder/Elbow", insertion_point=(0, -20, -3.4),
            points=[(-2, -2, -3.4), (2, -2, -3.4), (-2, -18, -3.4), (2, -18, -3.4)],
            triangles=[(0, 2, 1), (1, 2, 3)], radii=[0.9, 0.9],
        ))
        authoring.apply_skin_settings(
            mesh.GetPrim(), muscles=["/Arm/Muscles/Biceps", "/Arm/Muscles/Chain", "/Arm/Muscles/Sheet"],
            alpha=0.15, blend_band=0.1, weight_smoothing=8,
        )
    if path:
        stage.Save()
    return stage
