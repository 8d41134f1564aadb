"""A small home-made full-body humanoid, built without usdarm's code: for tests of `usdarm rig`.

    python tests/assets/humanoid.py -o humanoid.usda [--cell 0.025] [--side R]

Its own conventions, unlike the sample's: metres, Z-up, the character faces -Y (its left arm on
+X), A-pose (arms 40 degrees from the body), joints named ``Hips/Spine/Chest/L_Clavicle/
L_UpperArm/L_UpperArmTwist/L_Elbow/L_ForearmTwist/L_Wrist`` (twist joints between the roles),
both arms, both legs, a head; its own smooth weights (Gaussian falloff from each bone, 4
influences); an animation that flexes one elbow 130 degrees (and twists the forearm) and raises
the shoulder. The skin is a smooth union of capsules polygonized by marching cubes (scikit-image).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

ABDUCTION_DEG = 40.0
HUMERUS = 0.29
FOREARM = 0.25


def _arm_dir(sign):
    a = np.radians(ABDUCTION_DEG)
    return np.array([sign * np.sin(a), 0.0, -np.cos(a)])


def joints_and_positions():
    """[(path, position)] parent before child."""
    out = [("Hips", (0, 0, 1.0)), ("Hips/Spine", (0, 0, 1.15)), ("Hips/Spine/Chest", (0, 0.01, 1.30)),
           ("Hips/Spine/Chest/Neck", (0, 0.0, 1.50)), ("Hips/Spine/Chest/Neck/Head", (0, 0.0, 1.60))]
    for side, sign in (("L", 1.0), ("R", -1.0)):
        clav = f"Hips/Spine/Chest/{side}_Clavicle"
        gh = np.array([sign * 0.18, 0.0, 1.44])
        d = _arm_dir(sign)
        uh = gh + HUMERUS * d
        ra = uh + FOREARM * d
        out += [(clav, (sign * 0.03, -0.04, 1.45)),
                (f"{clav}/{side}_UpperArm", gh),
                (f"{clav}/{side}_UpperArm/{side}_UpperArmTwist", gh + 0.5 * HUMERUS * d),
                (f"{clav}/{side}_UpperArm/{side}_UpperArmTwist/{side}_Elbow", uh),
                (f"{clav}/{side}_UpperArm/{side}_UpperArmTwist/{side}_Elbow/{side}_ForearmTwist", uh + 0.5 * FOREARM * d),
                (f"{clav}/{side}_UpperArm/{side}_UpperArmTwist/{side}_Elbow/{side}_ForearmTwist/{side}_Wrist", ra)]
        hip = f"Hips/{side}_Thigh"
        out += [(hip, (sign * 0.1, 0, 0.95)), (f"{hip}/{side}_Knee", (sign * 0.11, 0, 0.5)),
                (f"{hip}/{side}_Knee/{side}_Ankle", (sign * 0.12, 0, 0.08))]
    return [(p, np.asarray(x, dtype=np.float64)) for p, x in out]


def _capsule(p, a, b, r):
    ab = b - a
    t = np.clip(((p - a) @ ab) / (ab @ ab), 0, 1)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1) - r


def _smin(a, b, k):
    h = np.clip(0.5 + 0.5 * (b - a) / k, 0, 1)
    return b + (a - b) * h - k * h * (1 - h)


def skin_sdf(p, pos):
    d = _capsule(p, np.array([0, 0.0, 0.95]), np.array([0, 0.0, 1.36]), 0.14) / np.array(1.0)
    d = _smin(d, _capsule(p * [1, 1.6, 1], np.array([0, 0, 1.30]), np.array([0, 0, 1.40]), 0.17) / 1.6, 0.05)
    d = _smin(d, _capsule(p, np.array([0, 0, 1.45]), np.array([0, 0, 1.55]), 0.055), 0.03)
    d = _smin(d, np.linalg.norm(p - [0, -0.01, 1.66], axis=1) - 0.1, 0.03)
    for side in ("L", "R"):
        gh = pos[f"{side}_UpperArm"]
        uh = pos[f"{side}_Elbow"]
        ra = pos[f"{side}_Wrist"]
        shoulder = _capsule(p, pos[f"{side}_Clavicle"] * [4.0, 1, 1], gh, 0.055)
        d = _smin(d, shoulder, 0.04)
        d = _smin(d, _capsule(p, gh, uh, 0.045), 0.03)
        d = _smin(d, _capsule(p, uh, ra, 0.038), 0.02)
        d = _smin(d, _capsule(p, ra, ra + 0.15 * (ra - uh) / np.linalg.norm(ra - uh), 0.03), 0.015)
        d = _smin(d, _capsule(p, pos[f"{side}_Thigh"], pos[f"{side}_Knee"], 0.075), 0.05)
        d = _smin(d, _capsule(p, pos[f"{side}_Knee"], pos[f"{side}_Ankle"], 0.055), 0.03)
    return d


def skin_mesh(cell=0.025):
    from skimage.measure import marching_cubes

    pos = {p.rsplit("/", 1)[-1]: x for p, x in joints_and_positions()}
    lo, hi = np.array([-0.55, -0.25, -0.02]), np.array([0.55, 0.25, 1.8])
    axes = [np.arange(lo[i], hi[i] + cell, cell) for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1)
    values = skin_sdf(grid.reshape(-1, 3), pos).reshape(grid.shape[:3])
    verts, faces, _, _ = marching_cubes(values, 0.0, spacing=(cell, cell, cell))
    verts = verts + lo
    faces = faces[:, ::-1]  # outward
    # weld duplicates
    keys = np.round(verts / (1e-4 * cell)).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    faces = inverse.reshape(-1)[faces]
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])]
    return verts[first], faces


def smooth_weights(points, paths, positions, parents, k=4):
    """Gaussian falloff from each bone (joint -> its first child), top-k, normalized."""
    n, j = len(points), len(paths)
    dist = np.full((n, j), np.inf)
    for i in range(j):
        kids = [c for c in range(j) if parents[c] == i]
        ends = [positions[c] for c in kids] or [positions[i]]
        for e in ends[:1]:
            ab = e - positions[i]
            if ab @ ab == 0:
                d = np.linalg.norm(points - positions[i], axis=1)
            else:
                t = np.clip(((points - positions[i]) @ ab) / (ab @ ab), 0, 1)
                d = np.linalg.norm(points - (positions[i] + t[:, None] * ab), axis=1)
            dist[:, i] = np.minimum(dist[:, i], d)
    w = np.exp(-((dist - dist.min(axis=1, keepdims=True)) / 0.035) ** 2)
    order = np.argsort(-w, axis=1)[:, :k]
    wk = np.take_along_axis(w, order, axis=1)
    wk /= wk.sum(axis=1, keepdims=True)
    return order.astype(np.int32), wk.astype(np.float32)


def build(output: Path, *, cell: float = 0.025, side: str = "L", frames: int = 3):
    items = joints_and_positions()
    paths = [p for p, _ in items]
    positions = np.array([x for _, x in items])
    parents = np.array([paths.index(p.rsplit("/", 1)[0]) if "/" in p else -1 for p in paths])
    world = np.tile(np.eye(4), (len(paths), 1, 1))
    world[:, 3, :3] = positions
    local = world.copy()
    for i, p in enumerate(parents):
        if p >= 0:
            local[i] = world[i] @ np.linalg.inv(world[p])
    points, faces = skin_mesh(cell)
    idx, wts = smooth_weights(points, paths, positions, parents)

    stage = Usd.Stage.CreateNew(str(output))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetTimeCodesPerSecond(24)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(frames - 1)
    root = UsdSkel.Root.Define(stage, "/Character")
    stage.SetDefaultPrim(root.GetPrim())
    skel = UsdSkel.Skeleton.Define(stage, "/Character/Rig")
    skel.GetJointsAttr().Set(Vt.TokenArray(paths))
    skel.GetBindTransformsAttr().Set(Vt.Matrix4dArray.FromNumpy(world))
    skel.GetRestTransformsAttr().Set(Vt.Matrix4dArray.FromNumpy(local))
    anim = UsdSkel.Animation.Define(stage, "/Character/Rig/Anim")
    anim.GetJointsAttr().Set(Vt.TokenArray(paths))
    anim.GetTranslationsAttr().Set(Vt.Vec3fArray.FromNumpy(local[:, 3, :3].astype(np.float32)))
    anim.GetScalesAttr().Set(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)] * len(paths)))
    sign = 1.0 if side == "L" else -1.0
    d = _arm_dir(sign)
    flex_axis = np.cross(d, [0.0, -1.0, 0.0])  # moves the forearm toward -Y (anterior)
    elbow = paths.index(next(p for p in paths if p.endswith(f"{side}_Elbow")))
    twist = paths.index(next(p for p in paths if p.endswith(f"{side}_ForearmTwist")))
    for f in range(frames):
        u = f / max(frames - 1, 1)
        rots = [Gf.Quatf(1, 0, 0, 0)] * len(paths)
        q = Gf.Rotation(Gf.Vec3d(*flex_axis), 130.0 * u) * Gf.Rotation(Gf.Vec3d(*d), sign * 20.0 * u)
        rots[elbow] = Gf.Quatf(q.GetQuat())
        rots[twist] = Gf.Quatf(Gf.Rotation(Gf.Vec3d(*d), sign * 40.0 * u).GetQuat())
        anim.GetRotationsAttr().Set(Vt.QuatfArray(rots), f)
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])
    mesh = UsdGeom.Mesh.Define(stage, "/Character/Body")
    mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(points.astype(np.float32)))
    mesh.GetFaceVertexCountsAttr().Set(Vt.IntArray.FromNumpy(np.full(len(faces), 3, dtype=np.int32)))
    mesh.GetFaceVertexIndicesAttr().Set(Vt.IntArray.FromNumpy(faces.reshape(-1).astype(np.int32)))
    mesh.GetSubdivisionSchemeAttr().Set("none")
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    binding.CreateJointIndicesPrimvar(False, 4).Set(Vt.IntArray.FromNumpy(idx.reshape(-1)))
    binding.CreateJointWeightsPrimvar(False, 4).Set(Vt.FloatArray.FromNumpy(wts.reshape(-1)))
    binding.CreateGeomBindTransformAttr().Set(Gf.Matrix4d(1.0))
    stage.GetRootLayer().comment = "home-made test humanoid (tests/assets/humanoid.py), not made by usdarm"
    stage.Save()
    return {"points": points, "faces": faces, "paths": paths}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("-o", "--output", type=Path, required=True)
    parser.add_argument("--cell", type=float, default=0.025)
    parser.add_argument("--side", choices=["L", "R"], default="L")
    parser.add_argument("--frames", type=int, default=3)
    args = parser.parse_args(argv)
    info = build(args.output, cell=args.cell, side=args.side, frames=args.frames)
    print(args.output, len(info["points"]), "points")


if __name__ == "__main__":
    main()
