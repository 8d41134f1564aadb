"""Does a real USD client other than usd-core play the bake? Blender's Python module, by hand.

    python3 -m venv /tmp/bpyvenv && /tmp/bpyvenv/bin/pip install bpy==4.5.15
    python tools/check_blender.py demo/arm_baked.usdc --bpy-python /tmp/bpyvenv/bin/python [--frames 0 24 48]

Reads every point-based prim's world-space points at each frame with usd-core (this
interpreter): meshes, BasisCurves and Points, rigidly skinned ones through their baked
transform. Then imports the bake into Blender with bpy.ops.wm.usd_import, reads each
object's evaluated points (mesh vertices, curve and point-cloud positions) in world space at
the same frames, undoes Blender's Y-up -> Z-up change (+90 degrees about X) and the unit
scale, and compares them prim by prim (Blender names objects after their prims). Exit 0 when
every prim agrees at every frame within 1e-4 of its size. Not a test: bpy is large, so CI
does not install it.
"""

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from pxr import Usd, UsdGeom

BLENDER_SCRIPT = r"""
import json, sys
import bpy
path, frames, out = sys.argv[-3], json.loads(sys.argv[-2]), sys.argv[-1]
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.wm.usd_import(filepath=path)
result = {}
for f in frames:
    bpy.context.scene.frame_set(int(f))
    depsgraph = bpy.context.evaluated_depsgraph_get()
    for obj in bpy.data.objects:
        if obj.type not in ('MESH', 'CURVES', 'POINTCLOUD'):
            continue
        ev = obj.evaluated_get(depsgraph)
        world = ev.matrix_world
        if obj.type == 'MESH':
            m = ev.to_mesh()
            points = [list(world @ v.co) for v in m.vertices]
            ev.to_mesh_clear()
        else:
            points = [list(world @ p.vector) for p in ev.data.attributes['position'].data]
        result.setdefault(obj.name, {})[str(int(f))] = points
json.dump(result, open(out, "w"))
"""


def usd_points(stage: Usd.Stage, frames) -> dict[str, dict[float, np.ndarray]]:
    """World-space points per point-based prim (keyed by prim name) and frame."""
    found = {}
    for prim in stage.Traverse():
        if not (prim.IsA(UsdGeom.Mesh) or prim.IsA(UsdGeom.BasisCurves) or prim.IsA(UsdGeom.Points)):
            continue
        based = UsdGeom.PointBased(prim)
        per_frame = {}
        for f in frames:
            points = np.array(based.GetPointsAttr().Get(f), dtype=np.float64)
            world = np.array(based.ComputeLocalToWorldTransform(f), dtype=np.float64)
            per_frame[f] = points @ world[:3, :3] + world[3, :3]
        found[prim.GetName()] = per_frame
    return found


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("baked")
    parser.add_argument("--bpy-python", required=True, help="a Python with bpy==4.5.15 installed")
    parser.add_argument("--frames", type=float, nargs="+", default=[0, 24, 48])
    args = parser.parse_args(argv)

    stage = Usd.Stage.Open(args.baked)
    expected = usd_points(stage, args.frames)
    meters_per_unit = UsdGeom.GetStageMetersPerUnit(stage)
    y_up = UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    with tempfile.TemporaryDirectory() as tmp:
        script = Path(tmp) / "read.py"
        script.write_text(BLENDER_SCRIPT)
        out = Path(tmp) / "points.json"
        subprocess.run([args.bpy_python, str(script), str(Path(args.baked).resolve()), json.dumps(args.frames),
                        str(out)], check=True)
        blender = json.loads(out.read_text())
    ok = True
    for name, frames in expected.items():
        if name not in blender:
            print(f"{name}: not imported by Blender")
            ok = False
            continue
        size = max(float(np.linalg.norm(np.ptp(frames[args.frames[0]], axis=0))), 1e-12)
        worst, scale = 0.0, float("nan")
        for f in args.frames:
            got = np.array(blender[name][str(int(f))], dtype=np.float64).reshape(-1, 3)
            if y_up:  # Blender rotated +90 deg about X: (x, y, z) -> (x, -z, y); undo it
                got = np.stack([got[:, 0], got[:, 2], -got[:, 1]], axis=1)
            if got.shape != frames[f].shape:
                worst = float("inf")
                break
            # Blender may convert stage units to metres: fit the one scale factor
            scale = float(np.linalg.norm(frames[f]) / max(np.linalg.norm(got), 1e-30))
            worst = max(worst, float(np.abs(got * scale - frames[f]).max()))
        ok &= worst <= 1e-4 * size
        print(f"{name}: {len(frames[args.frames[0]])} points, frames {', '.join(f'{f:g}' for f in args.frames)}: "
              f"scale {scale:.6g} (metersPerUnit {meters_per_unit:g}), max difference {worst:.3g} stage units "
              f"({worst / size:.2g} of the prim's size)")
    print("Blender plays the same points for every prim" if ok else "MISMATCH")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
