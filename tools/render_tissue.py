"""Close-up of a flex at a held elbow, relaxed beside fully active, under tissue layers of two thicknesses.

    python tools/render_tissue.py RIG.usda OUT.png [--scales 0 3] [--degrees 90]

RIG: a rig whose skin authors primvars:arm:tissueThickness (`usdarm rig` output). One row per
--scales factor on that thickness (0: no tissue layer); in each row the skin relaxed (activation
0) and with the biceps fully active (1), both coloured by how far each vertex moved from the
relaxed skin (one colour scale for the whole picture, in millimetres). The camera looks along the normal of the flexion plane at
the lower upper arm; only the skin within 0.6 humerus lengths of the arm's bones is drawn.
Off-screen (pyvista), run by hand; not used by CI.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pyvista as pv
from pxr import UsdGeom

sys.path.insert(0, str(Path(__file__).resolve().parent))
import flex_report  # noqa: E402

from usdarm import flex  # noqa: E402
from usdarm.kernels import meshes as kmeshes  # noqa: E402
from usdarm.metrics import segment_distance  # noqa: E402


def _row(path, scale, degrees):
    """(rest skel points, relaxed, active (n, 3) skeleton space, triangles, joints (J, 3), metres per unit)."""
    stage, times, _ = flex_report.held_flex_stage(path, degrees, 1, scale)
    bound, _, results = flex_report.measure(stage, times, file=path)
    rig = bound.rig
    s = next(i for i, sk in enumerate(rig.skins) if sk.settings is not None)
    skin = rig.skins[s]
    to_skel = np.linalg.inv(skin.skel_to_local)
    frames = [r[2].skin_points[s] @ to_skel[:3, :3] + to_skel[3, :3] for r in results]
    triangles = kmeshes.triangulate_faces(skin.face_vertex_counts, skin.face_vertex_indices)[0]
    joints = rig.joint_skel_transforms(float(times[0]))[:, 3, :3]
    g, u, r = flex._role_joints(rig)
    return frames, triangles, joints[[g, u, r]], UsdGeom.GetStageMetersPerUnit(stage)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("rig")
    parser.add_argument("output")
    parser.add_argument("--scales", type=float, nargs="+", default=[0.0, 3.0])
    parser.add_argument("--degrees", type=float, default=flex.HELD_FLEXION_DEG)
    parser.add_argument("--size", type=int, default=560)
    args = parser.parse_args(argv)
    rows = [_row(args.rig, k, args.degrees) for k in args.scales]
    moves = [np.linalg.norm(f[1] - f[0], axis=1) * m * 1000.0 for f, _, _, m in rows]
    top = max(float(m.max()) for m in moves)
    plotter = pv.Plotter(off_screen=True, border=True, shape=(len(rows), 2), window_size=(2 * args.size, len(rows) * args.size))
    for k, ((relaxed, active), triangles, (gh, uh, ra), _), move, scale in zip(
            range(len(rows)), rows, moves, args.scales):
        humerus = float(np.linalg.norm(uh - gh))
        near = np.minimum(segment_distance(relaxed, gh, uh), segment_distance(relaxed, uh, ra)) < 0.6 * humerus
        keep = triangles[near[triangles].all(axis=1)]
        faces = np.hstack([np.full((len(keep), 1), 3), keep]).ravel()
        normal = np.cross(uh - gh, ra - uh)
        normal /= np.linalg.norm(normal)
        centre = gh + 0.65 * (uh - gh)
        label = "no tissue layer" if scale == 0 else f"tissue thickness x{scale:g}"
        for column, (points, title) in enumerate(((relaxed, "relaxed"), (active, "biceps fully active"))):
            plotter.subplot(k, column)
            mesh = pv.PolyData(points, faces)
            mesh["move (mm)"] = move if column else np.zeros(len(points))
            plotter.add_mesh(mesh, scalars="move (mm)", clim=(0.0, top), cmap="YlOrRd", smooth_shading=True,
                             show_scalar_bar=(k == 0 and column == 1))
            plotter.add_text(f"{label}: {title}" + (f", peak {move.max():.1f} mm" if column else ""),
                             position="upper_edge", font_size=9, color="black")
            plotter.camera.focal_point = centre
            plotter.camera.position = centre + 1.7 * humerus * normal
            plotter.camera.up = (gh - uh) / humerus
    plotter.screenshot(args.output)
    print(f"wrote {args.output}: peak move {', '.join(f'{m.max():.2f}' for m in moves)} mm (scales {args.scales})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
