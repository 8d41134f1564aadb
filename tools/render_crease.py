"""Close-up of a rig's elbow (or any joint) at one time, usdarm beside plain LBS, coloured by stretch.

    python tools/render_crease.py RIG.usda OUT.png [--time 24] [--joint UH] [--flip] [--muscles]
        [--slide-fold-limit DEG] [--slide-fold-region skin|elbow|contact] [--elbow-contact none|forearmYields]
        [--elbow-contact-fold-limit DEG] [--slide-fold-release RATIO]

RIG needs ArmSkeletonAPI roles (the sample and `usdarm rig` outputs have them). The camera looks
along the normal of the plane of GH, UH and RA at that time (the flexion plane), from the side
away from the thorax (--flip: from the other side), centred on the role given by --joint. Each
skin vertex is coloured by the largest length ratio of its edges (1 = rest, clipped at 3), so a
collapse or a tear shows as a bright patch; only the skin within 0.4 humerus lengths of the arm's
bones is drawn. --muscles adds the preview meshes of the muscles that cross the elbow.
--slide-fold-limit, --slide-fold-region, --slide-fold-release, --elbow-contact and
--elbow-contact-fold-limit evaluate usdarm with that arm:slideFoldLimit, arm:slideFoldRegion,
arm:slideFoldRelease, arm:elbowContact and arm:elbowContactFoldLimit instead of the ones authored. Off-screen
(pyvista), run by hand; not used by CI.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
import pyvista as pv
from pxr import Usd

import usdarm  # noqa: F401 (registers the schema)
from usdarm import binding
from usdarm.metrics import segment_distance
from usdarm.evaluate import Evaluator
from usdarm.kernels import meshes as kmeshes
from usdarm.rig import Rig

import skin_overrides  # tools/skin_overrides.py, beside this script

ELBOW_MUSCLES = ("BicepsBrachii", "TricepsBrachii", "Brachialis", "Brachioradialis")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("rig")
    parser.add_argument("output")
    parser.add_argument("--time", type=float, default=24.0)
    parser.add_argument("--joint", default="UH", help="role to centre the view on (default UH)")
    parser.add_argument("--flip", action="store_true", help="look from the other side")
    parser.add_argument("--muscles", action="store_true", help="draw the elbow's muscles too")
    skin_overrides.add_arguments(parser)
    args = parser.parse_args(argv)
    pv.OFF_SCREEN = True
    loaded = Rig(Usd.Stage.Open(args.rig))
    skin_overrides.apply(args, next(sk for sk in loaded.skins if sk.settings is not None).settings)
    bound = binding.bind(loaded)
    rig = bound.rig
    s = next(i for i, skin in enumerate(rig.skins) if skin.settings is not None)
    skin = rig.skins[s]
    roles = rig.skeleton_settings.roles
    j = {r: rig.joints.index(roles[r]) for r in ("GH", "UH", "RA", "thorax", args.joint)}
    now = rig.joint_skel_transforms(args.time)[:, 3, :3]
    gh, uh, ra = now[j["GH"]], now[j["UH"]], now[j["RA"]]
    normal = np.cross(gh - uh, ra - uh)
    if np.linalg.norm(normal) < 1e-9 * np.linalg.norm(gh - uh):  # a straight arm: any side view
        normal = np.cross(gh - uh, now[j["thorax"]] - gh)
    normal /= np.linalg.norm(normal)
    if (normal @ (gh - now[j["thorax"]]) < 0) != args.flip:
        normal = -normal
    bind = rig.bind_transforms[:, 3, :3]
    humerus = float(np.linalg.norm(bind[j["UH"]] - bind[j["GH"]]))
    near = np.minimum(segment_distance(skin.bind_points, bind[j["GH"]], bind[j["UH"]]),
                      segment_distance(skin.bind_points, bind[j["UH"]], bind[j["RA"]])) < 0.4 * humerus
    triangles = kmeshes.triangulate_faces(skin.face_vertex_counts, skin.face_vertex_indices)[0]
    faces = np.hstack([np.full((len(triangles), 1), 3), triangles]).ravel()
    edges = kmeshes.unique_edges(skin.face_vertex_counts, skin.face_vertex_indices)
    skel_to_local = skin.skel_to_local
    to_skel = np.linalg.inv(skel_to_local)
    plotter = pv.Plotter(shape=(1, 2), off_screen=True, window_size=(1600, 800))
    for column, (name, evaluator) in enumerate((("usdarm", Evaluator(bound)), ("LBS", Evaluator(bound, muscles=False)))):
        frame = evaluator.evaluate(args.time)
        points = frame.skin_points[s] @ to_skel[:3, :3] + to_skel[3, :3]
        ratio = kmeshes.edge_length_ratios(skin.bind_points, points, edges)
        worst = np.ones(len(points))
        np.maximum.at(worst, edges[:, 0], ratio)
        np.maximum.at(worst, edges[:, 1], ratio)
        mesh = pv.PolyData(points, faces)
        mesh["stretch"] = np.clip(worst, 1.0, 3.0)
        plotter.subplot(0, column)
        plotter.add_mesh(mesh.extract_points(near, adjacent_cells=False), scalars="stretch", cmap="viridis",
                         clim=(1.0, 3.0), show_edges=True, edge_color="gray", line_width=0.3)
        if args.muscles and name == "usdarm":
            to_root = np.linalg.inv(rig.skel_to_root)
            for muscle, preview in zip(bound.muscles, frame.muscle_points):
                if muscle.spec.name in ELBOW_MUSCLES:
                    skel = preview @ to_root[:3, :3] + to_root[3, :3]
                    tris = np.asarray(muscle.preview_triangles)
                    plotter.add_mesh(pv.PolyData(skel, np.hstack([np.full((len(tris), 1), 3), tris]).ravel()),
                                     color="red", opacity=0.5)
        plotter.add_lines(np.array([gh, uh, uh, ra]), color="white", width=3)
        plotter.add_text(f"{name}  t={args.time:g}", font_size=12)
        focus = now[j[args.joint]]
        plotter.camera.focal_point = focus
        plotter.camera.position = focus + 2.2 * humerus * normal
        plotter.camera.up = (gh - uh) / np.linalg.norm(gh - uh)
    plotter.screenshot(args.output)
    print(args.output)
    return 0


if __name__ == "__main__":
    sys.exit(main())
