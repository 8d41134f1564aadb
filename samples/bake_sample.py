"""Bind and bake the built-in sample arm with the ``usdarm`` command line, then read the bake.

Shows the whole flow on the sample (skin, 8-joint skeleton, 49-frame animation, seven muscles):

    usdarm sample -o arm.usda                      the rig
    usdarm bind arm.usda -o arm_bound.usda         UsdSkel weights and the skin's muscle binding,
                                                   as a layer over arm.usda
    usdarm bake arm_bound.usda -o arm_baked.usdc   time-sampled skin points, muscle preview meshes
                                                   and true volumes, as a layer over the bound rig
    usdarm check arm_baked.usdc                    usd-core's validators and usdarm's own

and then reads the bake with ``pxr``: the skin's points at the last frame and every muscle's
``arm:volume`` over the frames, relative to the first. Playing a bake needs no usdarm: its points
are plain UsdGeomMesh time samples (the script imports usdarm only so that ``pxr`` knows the
names of its schemas).

    python samples/bake_sample.py -o out [--frames 49]

``--frames N`` bakes the first N frames only (the sample has 49). Writes into the folder given.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np

import usdarm  # noqa: F401  (registers the Arm schema, so pxr knows ArmSkinAPI and the muscle types)
from pxr import Usd, UsdGeom


def usdarm_command(*args) -> None:
    """Run one ``usdarm`` command with this Python (the same environment), stopping on failure."""
    print("$ usdarm", " ".join(str(a) for a in args), flush=True)
    subprocess.run([sys.executable, "-m", "usdarm", *map(str, args)], check=True)


def report(baked: Path) -> None:
    """Print the skin's movement and each muscle's volume range, read from the bake."""
    stage = Usd.Stage.Open(str(baked))
    times = [stage.GetStartTimeCode() + i for i in range(int(stage.GetEndTimeCode() - stage.GetStartTimeCode()) + 1)]
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Mesh) and "ArmSkinAPI" in prim.GetAppliedSchemas():
            points = UsdGeom.Mesh(prim).GetPointsAttr()
            first, last = (np.array(points.Get(t), dtype=np.float64) for t in (times[0], times[-1]))
            moved = np.linalg.norm(last - first, axis=1)
            print(f"{prim.GetPath()}: {len(first)} points; by time {times[-1]:g} they moved up to "
                  f"{moved.max():.2f} (mean {moved.mean():.2f}) stage units")
        volume = prim.GetAttribute("arm:volume")
        if volume and volume.GetNumTimeSamples():
            values = np.array([volume.Get(t) for t in times], dtype=np.float64)
            drift = values / values[0] - 1.0
            print(f"{prim.GetPath()}: true volume {values[0]:.1f} cubic stage units, "
                  f"drift over the frames [{100 * drift.min():+.3f} %, {100 * drift.max():+.3f} %]")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("-o", "--output", type=Path, required=True, help="folder to write into")
    parser.add_argument("--frames", type=int, default=49, help="bake the first N frames (default: all 49)")
    args = parser.parse_args(argv)
    args.output.mkdir(parents=True, exist_ok=True)
    rig, bound, baked = (args.output / name for name in ("arm.usda", "arm_bound.usda", "arm_baked.usdc"))

    usdarm_command("sample", "-o", rig)
    usdarm_command("bind", rig, "-o", bound)
    usdarm_command("bake", bound, "-o", baked, "--start", 0, "--end", args.frames - 1)
    usdarm_command("check", baked)
    report(baked)
    return 0


if __name__ == "__main__":
    sys.exit(main())
