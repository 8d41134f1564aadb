"""Smoothness of the sheet muscles' preview meshes in a baked stage, at given frames.

    python tools/sheet_report.py BAKED.usda [FRAME ...]   (default: 0 24 48, the sample's rest,
                                                            full flexion and full abduction)

Per sheet (ArmTriangleMuscle) and frame: the dihedral angles between adjacent preview faces away
from the sheet's rim (usdarm.metrics.sheet_smoothness; faces farther than twice the sheet's
largest radius from its control mesh's boundary, chosen at rest): mean, 99th percentile, largest.
A sheet whose control triangles show (ridges along their edges, bumps over their vertices) has
the larger mean. Reads any baked stage, so a bake of another version is measured alike.
"""

import argparse
import sys

import numpy as np
from pxr import Usd, UsdGeom

import usdarm  # noqa: F401
from usdarm import authoring, metrics, tokens


def sheet_previews(stage):
    """[(muscle spec, preview UsdGeom.Mesh)] of the stage's triangle muscles with a preview."""
    out = []
    for prim in stage.Traverse():
        if prim.GetTypeName() != "Mesh":
            continue
        targets = prim.GetRelationship(tokens.PREVIEW_MUSCLE).GetTargets()
        if not targets:
            continue
        muscle = stage.GetPrimAtPath(targets[0])
        if muscle and str(muscle.GetTypeName()) == tokens.TRIANGLE_MUSCLE:
            out.append((authoring.read_muscle(muscle), UsdGeom.Mesh(prim)))
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("baked")
    parser.add_argument("frames", nargs="*", type=float, default=[0.0, 24.0, 48.0])
    args = parser.parse_args(argv)
    stage = Usd.Stage.Open(args.baked)
    print(f"{'sheet':16s} {'frame':>6s} {'mean':>6s} {'p99':>6s} {'max':>6s} {'edges':>6s}")
    for spec, mesh in sheet_previews(stage):
        faces = np.array(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64).reshape(-1, 3)
        rest = np.array(mesh.GetPointsAttr().Get(Usd.TimeCode.Default()) or mesh.GetPointsAttr().Get(args.frames[0]),
                        dtype=np.float64)
        radii = spec.vertex_radii if spec.vertex_radii is not None else spec.radii
        interior = metrics.sheet_interior_faces(spec.points, spec.triangles, rest, faces, 2.0 * float(np.max(radii)))
        for frame in args.frames:
            points = np.array(mesh.GetPointsAttr().Get(frame), dtype=np.float64)
            s = metrics.sheet_smoothness(points, faces, interior)
            print(f"{spec.name:16s} {frame:6g} {s.mean:6.2f} {s.p99:6.1f} {s.largest:6.1f} {s.edges:6d}")


if __name__ == "__main__":
    sys.exit(main())
