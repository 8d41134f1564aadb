"""Render the sheet muscles' preview meshes of baked stages side by side, one row per sheet.

    python tools/render_sheets.py OUT.png BAKED.usda [BAKED2.usda ...] [--frames 0 48] [--labels A B]

Columns: each stage at each frame (e.g. a bake of the paper's summed sheets beside one of smooth
sheets, at rest and at full abduction). Off screen (pyvista); each sheet is seen from outside,
along the mean normal of its control triangles (turned with the preview at later frames).
"""

import argparse
import sys

import numpy as np
import pyvista as pv
from pxr import Usd

import usdarm  # noqa: F401

sys.path.insert(0, __import__("os").path.dirname(__file__))
from sheet_report import sheet_previews  # noqa: E402


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("out")
    parser.add_argument("baked", nargs="+")
    parser.add_argument("--frames", nargs="+", type=float, default=[0.0, 48.0])
    parser.add_argument("--labels", nargs="+", default=None)
    parser.add_argument("--size", type=int, default=420)
    args = parser.parse_args(argv)
    labels = args.labels or [f"stage {k}" for k in range(len(args.baked))]
    opened = [Usd.Stage.Open(path) for path in args.baked]  # kept open while their prims are read
    stages = [sheet_previews(stage) for stage in opened]
    rows = len(stages[0])
    cols = len(stages) * len(args.frames)
    pv.OFF_SCREEN = True
    plotter = pv.Plotter(shape=(rows, cols), window_size=(args.size * cols, args.size * rows), border=False)
    for r in range(rows):
        spec = stages[0][r][0]
        c = spec.points[spec.triangles]
        view = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]).sum(axis=0)
        view /= np.linalg.norm(view)
        for s, previews in enumerate(stages):
            _, mesh = previews[r]
            faces = np.array(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64).reshape(-1, 3)
            rest = np.array(mesh.GetPointsAttr().Get(args.frames[0]), dtype=np.float64)
            for f, frame in enumerate(args.frames):
                points = np.array(mesh.GetPointsAttr().Get(frame), dtype=np.float64)
                # the rest view turned with the preview (its best-fit rotation from the first frame)
                u, _, vt = np.linalg.svd((rest - rest.mean(0)).T @ (points - points.mean(0)))
                turn = u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt
                plotter.subplot(r, s * len(args.frames) + f)
                plotter.add_mesh(pv.PolyData(points, np.c_[np.full(len(faces), 3), faces]), color="indianred",
                                 smooth_shading=True, specular=0.3)
                plotter.add_text(f"{spec.name} {labels[s]} t={frame:g}", font_size=9)
                plotter.view_vector(view @ turn, viewup=np.array([0.0, 1.0, 0.0]) @ turn)
    plotter.screenshot(args.out)
    print(args.out)


if __name__ == "__main__":
    sys.exit(main())
