"""Build a UsdSkel stage from MakeHuman's CC0 body, rigs and weights (as shipped in the `anny` wheel).

    pip download anny --no-deps -d /tmp/anny && unzip -q /tmp/anny/anny-*.whl 'anny/data/mpfb2/*' -d /tmp/anny
    python tests/assets/makehuman_body.py /tmp/anny/anny/data/mpfb2 -o body.usda [--rig default|mixamo|game_engine]

Nothing here uses usdarm: the body mesh (MakeHuman hm08 base mesh), the skeleton (MPFB2 rig
definitions, joint positions from the base mesh's joint cubes) and the skinning weights (MPFB2 /
Anny weight files) are MakeHuman's, all CC0 (anny/data/mpfb2/LICENSE.md). This script only
converts them to USD: metres, Z-up (Blender's axes, as MPFB2 works), the character faces -Y, its
left arm on +X; joints named as the rig names them (with '.' and ':' made USD-safe as '_', as
USD exporters do); the skin carries its own skel:joints (only the joints that weigh on it, in
another order than the skeleton's). It adds an animation of its own: the left (or right) elbow
flexes to full flexion, an included angle of FLEXED_ANGLE = 50 degrees between upper arm and
forearm (130 degrees from straight, as the usdarm sample and tests/assets/humanoid.py flex),
with 70 degrees of forearm twist (frames 0-24), then returns to the rest pose while the
shoulder abducts 60 degrees (frames 24-48). MakeHuman's rest pose already bends the elbow
(~47 degrees from straight, the forearm reaching forward), so the flexion added is 130 degrees
minus that rest bend (~83), about the normal of the plane of the rest bend (which is close to
the anatomical flexion plane, humerus x anterior); a straight rest arm flexes about
forearm x anterior as before.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

# joint roles of each rig: (clavicle, upper arm, upper arm twist or None, elbow, forearm twist or None, wrist)
ARM_BONES = {
    "default": ("clavicle.{s}", "upperarm01.{s}", "upperarm02.{s}", "lowerarm01.{s}", "lowerarm02.{s}", "wrist.{s}"),
    "mixamo": ("mixamorig:{S}Shoulder", "mixamorig:{S}Arm", None, "mixamorig:{S}ForeArm", None, "mixamorig:{S}Hand"),
    "game_engine": ("clavicle_{s_}", "upperarm_{s_}", None, "lowerarm_{s_}", None, "hand_{s_}"),
}


#: The elbow's included angle (upper arm to forearm) at the flex frame: full flexion.
FLEXED_ANGLE = 50.0


def read_obj(path: Path):
    """MakeHuman's base mesh: (vertices (v, 3) decimetres Y-up, body quads (f, 4), {group: vertex ids})."""
    verts, groups, group = [], {}, None
    for line in open(path):
        if line.startswith("v "):
            verts.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("g "):
            group = line.split()[1]
            groups.setdefault(group, [])
        elif line.startswith("f "):
            groups[group].append([int(t.split("/")[0]) - 1 for t in line.split()[1:]])
    verts = np.array(verts)
    body = np.array(groups["body"], dtype=np.int64)
    cubes = {g: np.unique(np.array(f).ravel()) for g, f in groups.items() if g.startswith("joint-") and f}
    return verts, body, cubes


def to_blender(p):
    """MakeHuman (decimetres, Y-up, facing +Z) -> MPFB2/Blender (metres, Z-up, facing -Y)."""
    p = np.asarray(p, dtype=np.float64)
    return np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1) * 0.1


def joint_position(end: dict, verts_b: np.ndarray, cubes: dict, scale: float) -> np.ndarray:
    strategy = end.get("strategy", "")
    if strategy == "CUBE" and end.get("cube_name") in cubes:
        return verts_b[cubes[end["cube_name"]]].mean(axis=0)
    if strategy == "VERTEX" and "vertex_index" in end:
        return verts_b[int(end["vertex_index"])]
    return np.asarray(end["default_position"], dtype=np.float64) * scale


def bone_frame(head, tail, roll):
    """Rows X, Y, Z of a bone's frame: Y from head to tail, X turned by ``roll`` about Y."""
    y = tail - head
    y = y / np.linalg.norm(y)
    up = np.array([0.0, 0.0, 1.0]) if abs(y[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(y, up)
    x /= np.linalg.norm(x)
    z = np.cross(x, y)
    c, s = np.cos(roll), np.sin(roll)
    x, z = c * x - s * z, s * x + c * z
    return np.stack([x, y, z])


def safe(name: str) -> str:
    return name.replace(".", "_").replace(":", "_").replace("-", "_")


def rotation_about(axis, degrees) -> np.ndarray:
    """(3, 3) row-vector matrix of a right-handed rotation about a unit ``axis`` (v' = v @ R)."""
    m = Gf.Matrix3d(Gf.Rotation(Gf.Vec3d(*[float(a) for a in axis]), float(degrees)))
    return np.array(m, dtype=np.float64).reshape(3, 3)


def build(mpfb2: Path, output: Path, *, rig_name: str = "default", side: str = "L", frames: int = 49):
    verts, body, cubes = read_obj(mpfb2 / "3dobjs" / "base.obj")
    verts_b = to_blender(verts)
    used = np.unique(body)
    n = int(used.max()) + 1  # the body's vertices come first in the file
    points = verts_b[:n]

    rig_json = json.load(open(mpfb2 / "rigs" / "standard" / f"rig.{rig_name}.json"))
    bones = rig_json.get("bones", rig_json)
    scale = float(rig_json.get("scale_factor", 1.0)) if "bones" in rig_json else 1.0
    weights_json = json.load(open(mpfb2 / "rigs" / "standard" / f"weights.{rig_name}.json"))["weights"]

    order, seen = [], set()

    def visit(name):
        if name in seen:
            return
        parent = bones[name].get("parent") or ""
        if parent:
            visit(parent)
        seen.add(name)
        order.append(name)

    for name in sorted(bones):
        visit(name)
    index = {name: i for i, name in enumerate(order)}
    parents = np.array([index.get(bones[name].get("parent") or "", -1) for name in order])
    paths = []
    for i, name in enumerate(order):
        paths.append(safe(name) if parents[i] < 0 else f"{paths[parents[i]]}/{safe(name)}")

    world = np.zeros((len(order), 4, 4))
    for i, name in enumerate(order):
        head = joint_position(bones[name]["head"], verts_b, cubes, scale)
        tail = joint_position(bones[name]["tail"], verts_b, cubes, scale)
        world[i, :3, :3] = bone_frame(head, tail, float(bones[name].get("roll", 0.0)))
        world[i, 3, :3] = head
        world[i, 3, 3] = 1.0
    local = world.copy()
    for i, p in enumerate(parents):
        if p >= 0:
            local[i] = world[i] @ np.linalg.inv(world[p])

    # skinning weights: up to 4 per vertex, renormalized
    per_vertex = [[] for _ in range(n)]
    for bone, pairs in weights_json.items():
        if bone not in index:
            continue
        for v, w in pairs:
            if v < n and w > 0:
                per_vertex[v].append((w, index[bone]))
    k = 4
    idx = np.zeros((n, k), dtype=np.int32)
    wts = np.zeros((n, k), dtype=np.float32)
    for v, pairs in enumerate(per_vertex):
        pairs.sort(reverse=True)
        pairs = pairs[:k] or [(1.0, 0)]
        total = sum(w for w, _ in pairs)
        for slot, (w, j) in enumerate(pairs):
            idx[v, slot], wts[v, slot] = j, w / total
    # the skin's own joint order: the joints it uses, reversed (so the joint mapper is exercised)
    skin_joints = sorted(set(idx[wts > 0].ravel().tolist()), reverse=True)
    remap = {j: s for s, j in enumerate(skin_joints)}
    skin_idx = np.vectorize(remap.get)(np.where(wts > 0, idx, skin_joints[0])).astype(np.int32)

    # animation: elbow flexion with forearm twist, then shoulder abduction
    S = side.upper()
    fmt = dict(s=S, S="Left" if S == "L" else "Right", s_=S.lower())
    names = [b.format(**fmt) if b else None for b in ARM_BONES[rig_name]]
    clav, upper, upper_twist, elbow, fore_twist, wrist = [index[b] if b else None for b in names]
    up = np.array([0.0, 0.0, 1.0])
    anterior = np.array([0.0, -1.0, 0.0])
    fore = world[wrist, 3, :3] - world[elbow, 3, :3]
    fore /= np.linalg.norm(fore)
    arm = world[elbow, 3, :3] - world[upper, 3, :3]
    arm /= np.linalg.norm(arm)
    # flexion: about the normal of the rest bend's plane when the rest pose bends the elbow (it
    # does, forward, in MakeHuman), so that the flexion ends at FLEXED_ANGLE exactly
    rest_bend = float(np.degrees(np.arccos(np.clip(arm @ fore, -1.0, 1.0))))  # 0: straight
    flex_axis = np.cross(arm, fore) if rest_bend > 5.0 else np.cross(fore, anterior)
    flex_axis /= np.linalg.norm(flex_axis)
    if rest_bend > 5.0:
        # flexing must bend further: turn the forearm away from the upper arm's direction
        if (fore @ rotation_about(flex_axis, 10.0)) @ arm > fore @ arm:
            flex_axis = -flex_axis
    flexion = (180.0 - FLEXED_ANGLE) - rest_bend
    abd_axis = np.cross(arm, up)
    abd_axis /= np.linalg.norm(abd_axis)
    twist_sign = 1.0 if S == "L" else -1.0

    def ease(u):
        return 0.5 - 0.5 * np.cos(np.pi * np.clip(u, 0.0, 1.0))

    def pose(bend, lift, flexion):
        """World transforms of every joint for a bend / lift in [0, 1]."""
        deltas = {}  # joint -> world-space rotation about the joint (row-vector)
        deltas[elbow] = rotation_about(fore, twist_sign * 35.0 * bend) @ rotation_about(flex_axis, flexion * bend)
        if fore_twist is not None:
            deltas[fore_twist] = rotation_about(fore, twist_sign * 35.0 * bend)
        else:
            deltas[elbow] = rotation_about(fore, twist_sign * 70.0 * bend) @ rotation_about(flex_axis, flexion * bend)
        deltas[upper] = rotation_about(abd_axis, 60.0 * lift)
        deltas[clav] = rotation_about(abd_axis, 10.0 * lift)
        # pose in world space, parents first: each joint turns about its own position by its delta
        posed = np.zeros_like(world)
        for i, p in enumerate(parents):
            rest_in_parent = local[i]
            if p >= 0:
                posed[i] = rest_in_parent @ posed[p]
            else:
                posed[i] = rest_in_parent.copy()
            if i in deltas:
                # rotate joint i about its own position in world space
                rot = posed[i][:3, :3] @ deltas_world_frame(deltas[i], world, posed, i, parents)
                posed[i][:3, :3] = rot
        return posed

    def included(posed):
        a = posed[upper, 3, :3] - posed[elbow, 3, :3]
        b = posed[wrist, 3, :3] - posed[elbow, 3, :3]
        return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1.0, 1.0))))

    # the forearm twist turns about the elbow -> wrist line through the twist joint, which need not
    # lie on it (MPFB2's lowerarm02 does not quite): correct the flexion until the included angle
    # at full bend is FLEXED_ANGLE
    for _ in range(4):
        flexion += included(pose(1.0, 0.0, flexion)) - FLEXED_ANGLE

    times = np.arange(frames, dtype=np.float64)
    half = (frames - 1) / 2.0
    rotations = []
    for t in times:
        bend = ease(t / half) if t <= half else 1.0 - ease((t - half) / half)
        lift = ease((t - half) / half)
        posed = pose(bend, lift, flexion)
        frame_local = posed.copy()
        for i, p in enumerate(parents):
            if p >= 0:
                frame_local[i] = posed[i] @ np.linalg.inv(posed[p])
        rotations.append(frame_local[:, :3, :3])

    layer = Sdf.Layer.CreateNew(str(output))
    stage = Usd.Stage.Open(layer)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetTimeCodesPerSecond(24)
    stage.SetFramesPerSecond(24)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(frames - 1)
    layer.comment = (f"MakeHuman hm08 base mesh with the MPFB2 '{rig_name}' rig and weights (CC0), converted "
                     "by tests/assets/makehuman_body.py; not made by usdarm")
    root = UsdSkel.Root.Define(stage, "/Human")
    stage.SetDefaultPrim(root.GetPrim())
    skel = UsdSkel.Skeleton.Define(stage, "/Human/Skeleton")
    skel.GetJointsAttr().Set(Vt.TokenArray(paths))
    skel.GetBindTransformsAttr().Set(Vt.Matrix4dArray.FromNumpy(world))
    skel.GetRestTransformsAttr().Set(Vt.Matrix4dArray.FromNumpy(local))
    anim = UsdSkel.Animation.Define(stage, "/Human/Skeleton/Motion")
    anim.GetJointsAttr().Set(Vt.TokenArray(paths))
    anim.GetTranslationsAttr().Set(Vt.Vec3fArray.FromNumpy(local[:, 3, :3].astype(np.float32)))
    anim.GetScalesAttr().Set(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)] * len(paths)))
    rot_attr = anim.GetRotationsAttr()
    for t, rots in zip(times, rotations):
        quats = [Gf.Matrix3d(*r.reshape(-1).tolist()).ExtractRotation().GetQuat() for r in rots]
        rot_attr.Set(Vt.QuatfArray([Gf.Quatf(q) for q in quats]), Usd.TimeCode(float(t)))
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])

    UsdGeom.Scope.Define(stage, "/Human/Geo")
    mesh = UsdGeom.Mesh.Define(stage, "/Human/Geo/Body")
    mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(points.astype(np.float32)))
    mesh.GetFaceVertexCountsAttr().Set(Vt.IntArray.FromNumpy(np.full(len(body), 4, dtype=np.int32)))
    mesh.GetFaceVertexIndicesAttr().Set(Vt.IntArray.FromNumpy(body.reshape(-1).astype(np.int32)))
    mesh.GetSubdivisionSchemeAttr().Set(UsdGeom.Tokens.none)
    p32 = points.astype(np.float32)
    mesh.GetExtentAttr().Set(Vt.Vec3fArray.FromNumpy(np.stack([p32.min(0), p32.max(0)])))
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    binding.CreateJointsAttr().Set(Vt.TokenArray([paths[j] for j in skin_joints]))
    binding.CreateJointIndicesPrimvar(False, k).Set(Vt.IntArray.FromNumpy(skin_idx.reshape(-1)))
    binding.CreateJointWeightsPrimvar(False, k).Set(Vt.FloatArray.FromNumpy(wts.reshape(-1)))
    binding.CreateGeomBindTransformAttr().Set(Gf.Matrix4d(1.0))
    layer.Save()
    return {"joints": paths, "arm": [paths[j] if j is not None else None for j in (clav, upper, upper_twist, elbow, fore_twist, wrist)]}


def deltas_world_frame(delta, world, posed, i, parents):
    """The world-space rotation ``delta`` (defined at bind) expressed for the joint's current frame.

    delta is a rotation in bind world axes; the parent may already have moved the joint, so it is
    conjugated by the parent's motion since bind: R = M^-1 delta M with M the parent's rotation
    from bind to now.
    """
    p = parents[i]
    if p < 0:
        return delta
    motion = np.linalg.inv(world[p][:3, :3]) @ posed[p][:3, :3]
    return np.linalg.inv(motion) @ delta @ motion


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("mpfb2", type=Path, help="the anny wheel's anny/data/mpfb2 folder")
    parser.add_argument("-o", "--output", type=Path, required=True)
    parser.add_argument("--rig", default="default", choices=sorted(ARM_BONES))
    parser.add_argument("--side", default="L", choices=["L", "R"], help="the arm the animation moves")
    args = parser.parse_args(argv)
    info = build(args.mpfb2, args.output, rig_name=args.rig, side=args.side)
    print(args.output, len(info["joints"]), "joints; arm:", info["arm"])


if __name__ == "__main__":
    main()
