"""Bake in frame chunks on Dask (``usdarm bake --chunk-frames``) and check it against one bake.

A chunked bake splits the frames into chunks of N consecutive time codes, bakes each chunk as
one Dask task (an embedded LocalCluster with ``--workers K``; ``--scheduler ADDRESS`` sends them
to a running cluster instead) and stitches the chunk layers with USD value clips into one
stage that plays like a serial bake. This script bakes the built-in sample both ways, one local
worker for the chunks, and compares the skin's points at every frame.

    python samples/chunked_bake.py -o out [--frames 12] [--chunk-frames 4]

Writes out/arm.usda (the sample), out/arm_chunked.usda (the stitched bake, with its
arm_chunked.topology.usda, arm_chunked.manifest.usda and arm_chunked.chunks/ beside it) and
out/arm_serial.usdc (the same frames in one process). On a render farm, bake the chunks
anywhere with ``usdarm bake IN -o chunk.usdc --start S --end E`` and join them with
``usdarm stitch chunk*.usdc -o shot.usda``.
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


def skin_points(path: Path) -> dict[float, np.ndarray]:
    """{time: (n, 3) points} of the stage's ArmSkinAPI meshes, concatenated, at every whole frame."""
    stage = Usd.Stage.Open(str(path))
    skins = [UsdGeom.Mesh(p) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh) and "ArmSkinAPI" in p.GetAppliedSchemas()]
    start, end = int(stage.GetStartTimeCode()), int(stage.GetEndTimeCode())
    return {t: np.concatenate([np.array(m.GetPointsAttr().Get(t), dtype=np.float64) for m in skins])
            for t in range(start, end + 1)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("-o", "--output", type=Path, required=True, help="folder to write into")
    parser.add_argument("--frames", type=int, default=12, help="frames of the sample to bake (default 12)")
    parser.add_argument("--chunk-frames", type=int, default=4, help="time codes per chunk (default 4)")
    args = parser.parse_args(argv)
    args.output.mkdir(parents=True, exist_ok=True)
    rig, chunked, serial = (args.output / n for n in ("arm.usda", "arm_chunked.usda", "arm_serial.usdc"))
    end = args.frames - 1

    usdarm_command("sample", "-o", rig)
    usdarm_command("bake", rig, "-o", chunked, "--start", 0, "--end", end,
                   "--chunk-frames", args.chunk_frames, "--workers", 1)
    usdarm_command("bake", rig, "-o", serial, "--start", 0, "--end", end)
    a, b = skin_points(chunked), skin_points(serial)
    if sorted(a) != sorted(b):
        raise SystemExit(f"the bakes cover different frames: {sorted(a)} vs {sorted(b)}")
    worst = max(float(np.abs(a[t] - b[t]).max()) for t in a)
    print(f"{len(a)} frames; largest difference between the chunked and the serial skin: {worst:g}")
    if worst != 0.0:
        raise SystemExit("the chunked bake differs from the serial one")
    return 0


if __name__ == "__main__":
    sys.exit(main())
