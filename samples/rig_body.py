"""Rig your own UsdSkel body with ``usdarm rig``, bake it, and compare it with plain skinning.

``usdarm rig`` fits the sample's seven muscles to any UsdSkel character (a SkelRoot with a
Skeleton and a skinned Mesh, any units, Y- or Z-up): it guesses the paper's joint roles from
the joint names (MakeHuman, Mixamo/HumanIK, Rigify, Unreal; ``--joint-map`` gives them
explicitly), sizes the muscles from the skin's own cross-sections and writes a layer over the
body. The body's own UsdSkel weights stay. This script then bakes the rigged body and, frame by
frame, compares usdarm's skin with linear blend skinning of the same weights, computed by
UsdSkel itself (``UsdSkel.SkinningQuery.ComputeSkinnedPoints``): how far usdarm moved the skin
from it, and the worst edge stretch and squash of each.

    python samples/rig_body.py -o out --body my_character.usda --side L [--frames N]
    python samples/rig_body.py -o out [--frames 3]     # the repository's test humanoid

Without ``--body`` it builds the small home-made humanoid of tests/assets/humanoid.py (metres,
Z-up, A-pose, twist joints; an animation flexing one elbow 130 degrees) into the output folder.
Writes out/<body>_rigged.usda and out/<body>_baked.usdc.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np
from pxr import Usd, UsdGeom, UsdSkel, Vt

HUMANOID = Path(__file__).resolve().parents[1] / "tests" / "assets" / "humanoid.py"


def usdarm_command(*args) -> None:
    """Run one ``usdarm`` command with this Python (the same environment), stopping on failure."""
    print("$ usdarm", " ".join(str(a) for a in args), flush=True)
    subprocess.run([sys.executable, "-m", "usdarm", *map(str, args)], check=True)


def skinned_meshes(stage: Usd.Stage):
    """[(mesh path, SkelQuery, SkinningQuery)] of every skinned mesh, from UsdSkel's own cache."""
    cache = UsdSkel.Cache()
    found = []
    for prim in stage.Traverse():
        if not prim.IsA(UsdSkel.Root):
            continue
        root = UsdSkel.Root(prim)
        cache.Populate(root, Usd.PrimDefaultPredicate)
        for binding in cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate):
            skel_query = cache.GetSkelQuery(binding.GetSkeleton())
            for skinning_query in binding.GetSkinningTargets():
                if skinning_query.GetPrim().IsA(UsdGeom.Mesh):
                    found.append((skinning_query.GetPrim().GetPath(), skel_query, skinning_query))
    return found


def edges_of(mesh: UsdGeom.Mesh) -> np.ndarray:
    """(e, 2) unique polygon edges of a mesh."""
    counts = np.array(mesh.GetFaceVertexCountsAttr().Get(), dtype=np.int64)
    indices = np.array(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64)
    starts = np.repeat(np.cumsum(counts) - counts, counts)
    corner = np.arange(len(indices))
    following = np.where(corner + 1 - starts < np.repeat(counts, counts), corner + 1, starts)
    pairs = np.sort(np.stack([indices, indices[following]], axis=1), axis=1)
    return np.unique(pairs, axis=0)


def compare_with_skinning(rigged: Path, baked: Path) -> None:
    """Per frame: usdarm's distance from plain skinning and both skins' worst edge ratios."""
    rig_stage, baked_stage = Usd.Stage.Open(str(rigged)), Usd.Stage.Open(str(baked))
    start, end = int(baked_stage.GetStartTimeCode()), int(baked_stage.GetEndTimeCode())
    for path, skel_query, skinning_query in skinned_meshes(rig_stage):
        mesh = UsdGeom.Mesh(rig_stage.GetPrimAtPath(path))
        rest = mesh.GetPointsAttr().Get()
        edges = edges_of(mesh)
        rest_np = np.array(rest, dtype=np.float64)
        rest_length = np.linalg.norm(rest_np[edges[:, 0]] - rest_np[edges[:, 1]], axis=1)
        size = np.linalg.norm(rest_np.max(axis=0) - rest_np.min(axis=0))
        print(f"{path}: {len(rest_np)} points; frame: usdarm's largest distance from plain skinning "
              f"(fraction of the body's size), worst stretch / squash usdarm vs skinning")
        baked_points = UsdGeom.Mesh(baked_stage.GetPrimAtPath(path)).GetPointsAttr()
        # UsdSkel skins into the skeleton's space; the bake writes the mesh's own (row vectors)
        xform_cache = UsdGeom.XformCache()
        skel_to_mesh = np.array(xform_cache.GetLocalToWorldTransform(skel_query.GetPrim())
                                * xform_cache.GetLocalToWorldTransform(mesh.GetPrim()).GetInverse())
        for frame in range(start, end + 1):
            xforms = skel_query.ComputeSkinningTransforms(frame)
            lbs_points = Vt.Vec3fArray(rest)  # a copy: UsdSkel skins it in place
            skinning_query.ComputeSkinnedPoints(xforms, lbs_points, frame)
            lbs = np.array(lbs_points, dtype=np.float64) @ skel_to_mesh[:3, :3] + skel_to_mesh[3, :3]
            ours = np.array(baked_points.Get(frame), dtype=np.float64)
            ratios = []
            for points in (ours, lbs):
                ratio = np.linalg.norm(points[edges[:, 0]] - points[edges[:, 1]], axis=1) / rest_length
                ratios.append((ratio.max(), 1.0 / ratio.min()))
            offset = np.linalg.norm(ours - lbs, axis=1).max() / size
            print(f"  {frame:3d}: {offset:.4f}   stretch {ratios[0][0]:.2f}x / {ratios[1][0]:.2f}x   "
                  f"squash {ratios[0][1]:.2f}x / {ratios[1][1]:.2f}x")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("-o", "--output", type=Path, required=True, help="folder to write into")
    parser.add_argument("--body", type=Path, default=None, help="your UsdSkel body (default: the test humanoid)")
    parser.add_argument("--side", choices=["L", "R"], default="L", help="which arm gets the muscles (default L)")
    parser.add_argument("--frames", type=int, default=3, help="frames of the test humanoid's animation (default 3)")
    args = parser.parse_args(argv)
    args.output.mkdir(parents=True, exist_ok=True)
    body = args.body
    if body is None:
        body = args.output / "humanoid.usda"
        print(f"$ python {HUMANOID} -o {body} --side {args.side} --frames {args.frames}", flush=True)
        subprocess.run([sys.executable, str(HUMANOID), "-o", str(body), "--side", args.side,
                        "--frames", str(args.frames), "--cell", "0.03"], check=True)
    rigged = args.output / f"{body.stem}_rigged.usda"
    baked = args.output / f"{body.stem}_baked.usdc"
    usdarm_command("rig", body, "--side", args.side, "-o", rigged)
    usdarm_command("bake", rigged, "-o", baked)
    compare_with_skinning(rigged, baked)
    return 0


if __name__ == "__main__":
    sys.exit(main())
