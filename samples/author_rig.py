"""Author an arm rig from scratch with usdarm's Python API, then check and bake it.

Shows the three layers of a rig as a script writes them:

- skeleton: a UsdSkel Skeleton (shoulder, elbow, wrist; centimetres, Y-up) and a SkelAnimation
  that flexes the elbow from 0 to 120 degrees over the frames;
- skin: a closed tube (a UsdGeom Mesh) bound to the skeleton, with no joint weights: the bake
  computes the paper's face-to-joint weights itself, as ``usdarm bind`` would;
- muscles: one of each kind, an ellipsoid (ArmPointMuscle, a biceps), linked segments
  (ArmSegmentMuscle, along the outside of the arm across the elbow) and a triangle sheet
  (ArmTriangleMuscle, on the back of the upper arm), and the skin's ArmSkinAPI settings.

Plain ``pxr`` writes the skeleton and the skin; the calls into usdarm's Python API are all in
``author_muscles``. Then the command line takes over: ``usdarm check`` and ``usdarm bake``.

    python samples/author_rig.py -o out [--frames 25]

Writes out/rig.usda (the authored rig) and out/rig_baked.usdc (the bake, a layer over it);
open either in usdview (``usdarm schema-path`` names the plugin folder for the muscles).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np

import usdarm  # noqa: F401  (registers the muscle schema: import it before pxr builds any stage)
from usdarm import authoring
from pxr import Gf, Usd, UsdGeom, UsdSkel, Vt

JOINTS = ["Shoulder", "Shoulder/Elbow", "Shoulder/Elbow/Wrist"]
UPPER_ARM = 25.0  # cm, shoulder to elbow
FOREARM = 25.0  # cm, elbow to wrist
RADIUS = 4.5  # cm, the tube skin's radius


def author_skeleton(stage: Usd.Stage, frames: int) -> UsdSkel.Skeleton:
    """A 3-joint chain hanging along -Y and an animation flexing the elbow about -X (the forearm toward +Z)."""
    skel = UsdSkel.Skeleton.Define(stage, "/Arm/Skel")
    skel.GetJointsAttr().Set(JOINTS)
    world = [(0, 0, 0), (0, -UPPER_ARM, 0), (0, -UPPER_ARM - FOREARM, 0)]  # bind pose, skeleton space
    local = [(0, 0, 0), (0, -UPPER_ARM, 0), (0, -FOREARM, 0)]  # rest pose, relative to the parent
    skel.GetBindTransformsAttr().Set(Vt.Matrix4dArray([Gf.Matrix4d(1).SetTranslate(Gf.Vec3d(*t)) for t in world]))
    skel.GetRestTransformsAttr().Set(Vt.Matrix4dArray([Gf.Matrix4d(1).SetTranslate(Gf.Vec3d(*t)) for t in local]))
    anim = UsdSkel.Animation.Define(stage, "/Arm/Skel/Anim")
    anim.GetJointsAttr().Set(JOINTS)
    anim.GetTranslationsAttr().Set(Vt.Vec3fArray([Gf.Vec3f(*t) for t in local]))
    anim.GetScalesAttr().Set(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)] * len(JOINTS)))
    for frame in range(frames):
        angle = 120.0 * frame / max(frames - 1, 1)  # degrees of elbow flexion
        elbow = Gf.Quatf(Gf.Rotation(Gf.Vec3d(-1, 0, 0), angle).GetQuat())
        anim.GetRotationsAttr().Set(Vt.QuatfArray([Gf.Quatf(1), elbow, Gf.Quatf(1)]), frame)
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])
    return skel


def tube(length: float, radius: float, sections: int = 24, spacing: float = 1.0):
    """Closed tube along -Y from the shoulder to the wrist, pole to pole: (points (n, 3), triangles (t, 3))."""
    angles = np.linspace(0.0, 2.0 * np.pi, sections, endpoint=False)
    ys = np.linspace(0.0, -length, int(round(length / spacing)) + 1)
    ring = np.stack([np.cos(angles), np.zeros(sections), np.sin(angles)], axis=1) * radius
    points = np.concatenate([[[0.0, radius, 0.0]]] + [ring + [0.0, y, 0.0] for y in ys]
                            + [[[0.0, -length - radius, 0.0]]])
    last = len(points) - 1
    j = np.arange(sections)
    faces = [np.stack([np.zeros(sections, int), 1 + (j + 1) % sections, 1 + j], axis=1)]
    for r in range(len(ys) - 1):
        a, b = 1 + r * sections + j, 1 + r * sections + (j + 1) % sections
        faces += [np.stack([a, b, b + sections], axis=1), np.stack([a, b + sections, a + sections], axis=1)]
    a = 1 + (len(ys) - 1) * sections + j
    faces.append(np.stack([a, 1 + (len(ys) - 1) * sections + (j + 1) % sections, np.full(sections, last)], axis=1))
    return points, np.concatenate(faces)


def author_skin(stage: Usd.Stage, skel: UsdSkel.Skeleton) -> Usd.Prim:
    """The tube as a Mesh bound to the skeleton (UsdSkelBindingAPI), without joint weights."""
    points, triangles = tube(UPPER_ARM + FOREARM, RADIUS)
    mesh = UsdGeom.Mesh.Define(stage, "/Arm/Skin")
    mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(points.astype(np.float32)))
    mesh.GetFaceVertexCountsAttr().Set(Vt.IntArray([3] * len(triangles)))
    mesh.GetFaceVertexIndicesAttr().Set(Vt.IntArray.FromNumpy(triangles.reshape(-1).astype(np.int32)))
    mesh.GetSubdivisionSchemeAttr().Set(UsdGeom.Tokens.none)
    UsdSkel.BindingAPI.Apply(mesh.GetPrim()).CreateSkeletonRel().SetTargets([skel.GetPath()])
    return mesh.GetPrim()


# ----------------------------------------------------------------------------------------------
# usdarm's Python API: every call into usdarm in this script is in this function
# (besides the imports at the top).
# Points are in the skeleton's bind space, sizes are iso-surface sizes (cm): an isolated
# muscle's surface lies exactly at its radii / semi-axes.
# ----------------------------------------------------------------------------------------------
def author_muscles(stage: Usd.Stage, skin: Usd.Prim) -> None:
    MuscleSpec = authoring.MuscleSpec
    common = dict(skeleton="/Arm/Skel", origin_joint="Shoulder", insertion_joint="Shoulder/Elbow")
    authoring.define_muscle(stage, "/Arm/Muscles/Biceps", MuscleSpec(
        # ellipsoid: semi-axes (a, b, c), a along origin -> insertion
        "point", origin_point=(0, -2, 2.4), insertion_point=(0, -29, 2.2),
        axes=(10.0, 2.0, 1.4), b_direction=(1, 0, 0), **common))
    authoring.define_muscle(stage, "/Arm/Muscles/Brachioradialis", MuscleSpec(
        # linked segments: n + 1 points, one radius per segment
        "segment", origin_point=(2.4, -17, 0), insertion_point=(2.2, -45, 0),
        points=[(2.4, -17, 0), (2.8, -25, 0), (2.6, -35, 0), (2.2, -45, 0)], radii=[1.2, 1.4, 1.0], **common))
    authoring.define_muscle(stage, "/Arm/Muscles/Triceps", MuscleSpec(
        # sheet: points, triangles, one radius per triangle
        "triangle", origin_point=(0, -2, -3.0), insertion_point=(0, -24, -3.0),
        points=[(-2, -2, -3.0), (2, -2, -3.0), (-2, -22, -3.0), (2, -22, -3.0)],
        triangles=[(0, 2, 1), (1, 2, 3)], radii=[1.0, 1.0], **common))
    authoring.apply_skin_settings(  # ArmSkinAPI: which muscles move this skin, and how it binds to them
        skin, muscles=["/Arm/Muscles/Biceps", "/Arm/Muscles/Brachioradialis", "/Arm/Muscles/Triceps"],
        alpha=0.15, blend_band=0.1, weight_smoothing=8,
    )
# ----------------------------------------------------------------------------------------------


def usdarm_command(*args) -> None:
    """Run one ``usdarm`` command with this Python (the same environment), stopping on failure."""
    print("$ usdarm", " ".join(str(a) for a in args), flush=True)
    subprocess.run([sys.executable, "-m", "usdarm", *map(str, args)], check=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("-o", "--output", type=Path, required=True, help="folder to write into")
    parser.add_argument("--frames", type=int, default=25, help="frames of animation (default 25)")
    args = parser.parse_args(argv)
    args.output.mkdir(parents=True, exist_ok=True)
    rig_path = args.output / "rig.usda"

    stage = Usd.Stage.CreateNew(str(rig_path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    stage.SetTimeCodesPerSecond(24)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(args.frames - 1)
    stage.SetDefaultPrim(UsdSkel.Root.Define(stage, "/Arm").GetPrim())
    skel = author_skeleton(stage, args.frames)
    skin = author_skin(stage, skel)
    author_muscles(stage, skin)
    stage.Save()
    print(f"wrote {rig_path}")

    usdarm_command("check", rig_path)
    usdarm_command("bake", rig_path, "-o", args.output / "rig_baked.usdc")
    return 0


if __name__ == "__main__":
    sys.exit(main())
