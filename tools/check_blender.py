"""Does a real USD client other than usd-core play the bake? Blender's Python module, by hand.

    python3 -m venv /tmp/bpyvenv && /tmp/bpyvenv/bin/pip install bpy==4.5.15
    python tools/check_blender.py demo/arm_baked.usdc --bpy-python /tmp/bpyvenv/bin/python [--frames 0 24 48]

Reads the skin's points at each frame with usd-core (this interpreter), imports the
bake into Blender with bpy.ops.wm.usd_import, reads the evaluated mesh at the same
frames, undoes Blender's Y-up -> Z-up change (+90 degrees about X) and the unit
scale, and compares. Exit 0 when every frame agrees within 1e-4 of the skin's size.
Not a test: bpy is large, so CI does not install it.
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
path, mesh_name, frames, out = sys.argv[-4], sys.argv[-3], json.loads(sys.argv[-2]), sys.argv[-1]
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.wm.usd_import(filepath=path)
obj = next(o for o in bpy.data.objects if o.type == 'MESH' and o.name.startswith(mesh_name))
result = {"name": obj.name, "frames": {}}
for f in frames:
    bpy.context.scene.frame_set(int(f))
    depsgraph = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(depsgraph)
    m = ev.to_mesh()
    world = ev.matrix_world
    result["frames"][str(f)] = [list(world @ v.co) for v in m.vertices]
    ev.to_mesh_clear()
json.dump(result, open(out, "w"))
"""


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("baked")
    parser.add_argument("--bpy-python", required=True, help="a Python with bpy==4.5.15 installed")
    parser.add_argument("--mesh", default="/Arm/Skin")
    parser.add_argument("--frames", type=float, nargs="+", default=[0, 24, 48])
    args = parser.parse_args(argv)

    stage = Usd.Stage.Open(args.baked)
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(args.mesh))
    expected = {f: np.array(mesh.GetPointsAttr().Get(f), dtype=np.float64) for f in args.frames}
    meters_per_unit = UsdGeom.GetStageMetersPerUnit(stage)
    y_up = UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    with tempfile.TemporaryDirectory() as tmp:
        script = Path(tmp) / "read.py"
        script.write_text(BLENDER_SCRIPT)
        out = Path(tmp) / "points.json"
        subprocess.run([args.bpy_python, str(script), str(Path(args.baked).resolve()), mesh.GetPrim().GetName(),
                        json.dumps(args.frames), str(out)], check=True)
        blender = json.loads(out.read_text())
    size = float(np.linalg.norm(np.ptp(expected[args.frames[0]], axis=0)))
    ok = True
    for f in args.frames:
        got = np.array(blender["frames"][str(int(f))], dtype=np.float64)
        if y_up:  # Blender rotated +90 deg about X: (x, y, z) -> (x, -z, y); undo it
            got = np.stack([got[:, 0], got[:, 2], -got[:, 1]], axis=1)
        # Blender may convert stage units to metres: fit the one scale factor
        scale = float(np.linalg.norm(expected[f]) / max(np.linalg.norm(got), 1e-30))
        err = np.abs(got * scale - expected[f]).max() if got.shape == expected[f].shape else float("inf")
        ok &= err <= 1e-4 * size
        print(f"frame {f:g}: {len(got)} points, scale {scale:.6g} (metersPerUnit {meters_per_unit:g}),"
              f" max difference {err:.3g} stage units ({err / size:.2g} of the skin's size)")
    print("Blender plays the same skin points" if ok else "MISMATCH")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
