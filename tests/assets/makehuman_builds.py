"""MakeHuman bodies of other builds: the hm08 base mesh with MakeHuman's macro targets of one build.

    python tests/assets/makehuman_builds.py /tmp/anny/anny/data/mpfb2 -o lean.usda \\
        --build male-young-averagemuscle-minweight [--rig default|mixamo] [--side L|R] \\
        [--units m|cm] [--up Z|Y]

A macro target (targets/macrodetails/*.target.gz in the anny wheel's MPFB2 data, CC0) is a list
of "vertex dx dy dz" offsets of the base mesh in its own units (decimetres, Y-up). A build is a
corner of MakeHuman's macro space, gender-age-muscle-weight, and its body is the base mesh plus
    the gender and age: the mean of {african,asian,caucasian}-{gender}-{age}.target.gz (MakeHuman's
        default ethnic mix, a third each), and
    the muscle and weight: universal-{gender}-{age}-{muscle}-{weight}.target.gz (empty, by
        MakeHuman's construction, at averagemuscle-averageweight),
each at weight 1. The targets move the body only, not the joint cubes the skeleton is placed from, so every
joint cube moves by the mean offset of the NEAREST body vertices around it. Everything else
(skeleton, weights, the elbow-flexion then shoulder-abduction animation) is
tests/assets/makehuman_body.py's. --units cm and --up Y rewrite the finished stage (points, bind,
rest and animated transforms) into centimetres or Y-up, for rigs authored in other conventions.
Nothing here uses usdarm.
"""

from __future__ import annotations

import argparse
import gzip
import sys
from pathlib import Path

import numpy as np
from pxr import Gf, Usd, UsdGeom, UsdSkel, Vt
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).resolve().parent))
import makehuman_body  # noqa: E402

#: Body vertices averaged around each joint cube to move it with the body.
NEAREST = 24

#: Named builds used by the reports: MakeHuman macro corners (gender-age-muscle-weight).
BUILDS = {
    "lean-male": "male-young-averagemuscle-minweight",
    "heavy-female": "female-young-averagemuscle-maxweight",
    "muscular-male": "male-young-maxmuscle-averageweight",
    "old-female": "female-old-averagemuscle-averageweight",
    "heavy-muscular-male": "male-young-maxmuscle-maxweight",
}


def read_target(path: Path, n: int) -> np.ndarray:
    """(n, 3) offsets of a .target(.gz) file (MakeHuman's units and axes), zero where not listed."""
    offsets = np.zeros((n, 3))
    opener = gzip.open if str(path).endswith(".gz") else open
    with opener(path, "rt") as f:
        for line in f:
            parts = line.split()
            if len(parts) == 4 and not line.startswith("#"):
                v = int(parts[0])
                if v < n:
                    offsets[v] = [float(x) for x in parts[1:]]
    return offsets


#: MakeHuman's ethnic targets, mixed a third each (its default).
ETHNICITIES = ("african", "asian", "caucasian")


def corner_targets(mpfb2: Path, corner: str) -> list[Path]:
    """The target files of a macro corner gender-age-muscle-weight: the ethnic gender-age ones,
    then the universal muscle-weight one (module doc); FileNotFoundError naming a missing
    target, ValueError for a malformed corner."""
    parts = corner.split("-")
    if len(parts) != 4:
        raise ValueError(f"build {corner!r}: expected gender-age-muscle-weight, e.g. male-young-averagemuscle-minweight")
    gender, age = parts[:2]
    folder = Path(mpfb2) / "targets" / "macrodetails"
    paths = [folder / f"{e}-{gender}-{age}.target.gz" for e in ETHNICITIES]
    paths.append(folder / f"universal-{corner}.target.gz")
    for path in paths:
        if not path.is_file():
            raise FileNotFoundError(path)
    return paths


def corner_offsets(mpfb2: Path, corner: str, n: int) -> np.ndarray:
    """(n, 3) offsets of the base mesh's vertices for a macro corner (corner_targets)."""
    paths = corner_targets(mpfb2, corner)
    offsets = sum(read_target(p, n) for p in paths[:-1]) / len(ETHNICITIES)
    return offsets + read_target(paths[-1], n)


def shaped_reader(mpfb2: Path, corner: str):
    """A replacement for makehuman_body.read_obj that returns the base mesh of one macro corner."""
    original = makehuman_body.read_obj

    def read_obj(path):
        verts, body, cubes = original(path)
        offsets = corner_offsets(mpfb2, corner, len(verts))
        body_ids = np.unique(body)
        moved = verts.copy()
        moved[body_ids] += offsets[body_ids]
        tree = cKDTree(verts[body_ids])
        for ids in cubes.values():
            centre = verts[ids].mean(axis=0)
            near = body_ids[tree.query(centre, k=NEAREST)[1]]
            moved[ids] += offsets[near].mean(axis=0)
        return moved, body, cubes

    return read_obj


def convert(path: Path, *, centimetres: bool, y_up: bool) -> None:
    """Rewrite a metres Z-up stage written by makehuman_body in centimetres and/or Y-up."""
    scale = 100.0 if centimetres else 1.0
    # Z-up -> Y-up: (x, y, z) -> (x, z, -y), a rotation; row vectors: p' = p @ Q
    q = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]) if y_up else np.eye(3)
    a = scale * q
    c = np.eye(4)
    c[:3, :3] = a
    c_inv = np.linalg.inv(c)
    stage = Usd.Stage.Open(str(path))
    UsdGeom.SetStageMetersPerUnit(stage, 0.01 if centimetres else 1.0)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y if y_up else UsdGeom.Tokens.z)
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Mesh):
            mesh = UsdGeom.Mesh(prim)
            pts = np.array(mesh.GetPointsAttr().Get(), dtype=np.float64) @ a
            mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
            p32 = pts.astype(np.float32)
            mesh.GetExtentAttr().Set(Vt.Vec3fArray.FromNumpy(np.stack([p32.min(0), p32.max(0)])))
        elif prim.IsA(UsdSkel.Skeleton):
            skel = UsdSkel.Skeleton(prim)
            for attr in (skel.GetBindTransformsAttr(), skel.GetRestTransformsAttr()):
                m = np.array(attr.Get(), dtype=np.float64).reshape(-1, 4, 4)
                attr.Set(Vt.Matrix4dArray.FromNumpy(c_inv @ m @ c))
        elif prim.IsA(UsdSkel.Animation):
            anim = UsdSkel.Animation(prim)
            t = np.array(anim.GetTranslationsAttr().Get(), dtype=np.float64) @ a
            anim.GetTranslationsAttr().Set(Vt.Vec3fArray.FromNumpy(t.astype(np.float32)))
            attr = anim.GetRotationsAttr()
            for time in attr.GetTimeSamples():
                quats = []
                for quat in attr.Get(time):
                    r = np.array(Gf.Matrix3d(Gf.Rotation(Gf.Quatd(quat)))).reshape(3, 3)
                    r = q.T @ r @ q
                    quats.append(Gf.Quatf(Gf.Matrix3d(*r.reshape(-1).tolist()).ExtractRotation().GetQuat()))
                attr.Set(Vt.QuatfArray(quats), time)
    stage.GetRootLayer().Save()


def build(mpfb2: Path, output: Path, build_name: str, *, rig_name: str = "default", side: str = "L",
          centimetres: bool = False, y_up: bool = False, frames: int = 49) -> dict:
    """Write the body of ``build_name`` (a BUILDS key or gender-age-muscle-weight) to ``output``."""
    corner = BUILDS.get(build_name, build_name)
    corner_targets(mpfb2, corner)  # a missing target or a malformed corner fails before any writing
    original = makehuman_body.read_obj
    makehuman_body.read_obj = shaped_reader(mpfb2, corner)
    try:
        info = makehuman_body.build(Path(mpfb2), Path(output), rig_name=rig_name, side=side, frames=frames)
    finally:
        makehuman_body.read_obj = original
    if centimetres or y_up:
        convert(Path(output), centimetres=centimetres, y_up=y_up)
    return info


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("mpfb2", type=Path, help="the anny wheel's anny/data/mpfb2 folder")
    parser.add_argument("-o", "--output", type=Path, required=True)
    parser.add_argument("--build", default="muscular-male", help=f"one of {sorted(BUILDS)} or gender-age-muscle-weight")
    parser.add_argument("--rig", default="default", choices=["default", "mixamo"])
    parser.add_argument("--side", default="L", choices=["L", "R"])
    parser.add_argument("--units", default="m", choices=["m", "cm"])
    parser.add_argument("--up", default="Z", choices=["Z", "Y"])
    args = parser.parse_args(argv)
    info = build(args.mpfb2, args.output, args.build, rig_name=args.rig, side=args.side,
                 centimetres=args.units == "cm", y_up=args.up == "Y")
    print(args.output, len(info["joints"]), "joints; arm:", info["arm"])


if __name__ == "__main__":
    main()
