"""Render a bake's muscles alone, with ``usdarm render`` and a one-attribute layer over the bake.

``usdarm render`` draws every visible mesh of a stage (skin translucent, muscle previews
coloured, bones as lines). To look at the muscles alone, this script writes a small layer that
sublayers the bake and sets ``visibility = "invisible"`` on every mesh that is not a muscle
preview (ArmMusclePreviewAPI): the bake itself is not touched. It then renders the first and the
last frame (PNG) and the whole range (GIF), and the same first and last frames with the skin.

    python samples/render_muscles.py -o out [--frames 25] [--input baked.usdc] [--view side]

Without ``--input`` it bakes the built-in sample's first N frames first (``usdarm sample``,
``usdarm bake``). Writes out/muscles_<frame>.png, out/muscles.gif, out/skin_<frame>.png and
out/muscles_only.usda (the visibility layer).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import usdarm  # noqa: F401  (registers the Arm schema, so pxr knows ArmMusclePreviewAPI)
from pxr import Sdf, Usd, UsdGeom


def usdarm_command(*args) -> None:
    """Run one ``usdarm`` command with this Python (the same environment), stopping on failure."""
    print("$ usdarm", " ".join(str(a) for a in args), flush=True)
    subprocess.run([sys.executable, "-m", "usdarm", *map(str, args)], check=True)


def write_muscles_only(baked: Path, output: Path) -> Path:
    """A layer over ``baked`` that hides every mesh but the muscle previews."""
    layer = Sdf.Layer.CreateNew(str(output))
    layer.subLayerPaths.append(str(baked.resolve()))
    # stage metadata is read from the root layer only: carry the bake's time range, units and axis
    source = Sdf.Layer.FindOrOpen(str(baked))
    for key in ("startTimeCode", "endTimeCode", "timeCodesPerSecond", "framesPerSecond", "upAxis",
                "metersPerUnit", "defaultPrim"):
        if source.pseudoRoot.HasInfo(key):
            layer.pseudoRoot.SetInfo(key, source.pseudoRoot.GetInfo(key))
    stage = Usd.Stage.Open(layer)
    stage.SetEditTarget(Usd.EditTarget(layer))
    hidden = 0
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Mesh) and "ArmMusclePreviewAPI" not in prim.GetAppliedSchemas():
            UsdGeom.Imageable(prim).CreateVisibilityAttr().Set(UsdGeom.Tokens.invisible)
            hidden += 1
    layer.Save()
    print(f"wrote {output} ({hidden} meshes hidden)")
    return output


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("-o", "--output", type=Path, required=True, help="folder to write into")
    parser.add_argument("--input", type=Path, default=None, help="a baked stage (default: bake the sample)")
    parser.add_argument("--frames", type=int, default=25, help="frames of the sample to bake (default 25)")
    parser.add_argument("--view", choices=["front", "side", "three-quarter"], default="three-quarter")
    parser.add_argument("--size", type=int, default=600, help="image size in pixels")
    args = parser.parse_args(argv)
    args.output.mkdir(parents=True, exist_ok=True)
    baked = args.input
    if baked is None:
        rig, baked = args.output / "arm.usda", args.output / "arm_baked.usdc"
        usdarm_command("sample", "-o", rig)
        usdarm_command("bake", rig, "-o", baked, "--start", 0, "--end", args.frames - 1)
    stage = Usd.Stage.Open(str(baked))
    first, last = stage.GetStartTimeCode(), stage.GetEndTimeCode()
    muscles = write_muscles_only(baked, args.output / "muscles_only.usda")
    common = ("--view", args.view, "--size", args.size)
    for frame in (first, last):
        usdarm_command("render", muscles, "-o", args.output / f"muscles_{frame:g}.png", "--frame", frame, *common)
        usdarm_command("render", baked, "-o", args.output / f"skin_{frame:g}.png", "--frame", frame, *common)
    usdarm_command("render", muscles, "-o", args.output / "muscles.gif", *common)
    return 0


if __name__ == "__main__":
    sys.exit(main())
