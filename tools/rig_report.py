"""The done-when numbers of `usdarm rig` on a rigged body, usdarm beside plain LBS (same weights).

    python tools/rig_report.py RIGGED.usda [--flex-frame 24] [--every 1] [--quality] [--slide-fold-limit DEG] [--slide-fold-region skin|elbow|contact]
        [--elbow-contact none|forearmYields] [--elbow-contact-fold-limit DEG] [--slide-fold-release RATIO]

RIGGED is the output of `usdarm rig` (it needs ArmSkeletonAPI roles and one skin with
ArmSkinAPI). Prints, in the stage's units and in metres:
  * bind pose: max |usdarm skin - input points| at the first frame (the animation's bind pose);
  * far skin: max |usdarm - LBS| at every frame over vertices farther than one humerus length
    from the arm's bones and from every muscle (and how many vertices differ from LBS at all);
  * arm edges: the largest edge stretch over the arm's edges (vertices within 0.6 humerus
    lengths of GH-UH-RA), usdarm vs LBS, worst frame; and the count of frames where usdarm's
    worst exceeds LBS's worst;
  * front of the lower upper arm: mean distance from the humerus axis at the flex frame vs rest
    (metrics.front_of_upper_arm: 50-95 % down the humerus, within 1.6 arm radii, facing anterior);
  * all finite;
  * --quality: usdarm.skin_quality's numbers per frame beside LBS's (tools/skin_report.py).
--slide-fold-limit evaluates with that arm:slideFoldLimit instead of the one authored,
--slide-fold-region with that arm:slideFoldRegion, --slide-fold-release with that
arm:slideFoldRelease, --elbow-contact with that arm:elbowContact and --elbow-contact-fold-limit
with that arm:elbowContactFoldLimit.
"""

import argparse
import sys

import numpy as np
from pxr import Usd, UsdGeom

import usdarm  # noqa: F401
from usdarm import binding, metrics
from usdarm.fit.roles import split_side
from usdarm.fit.surface import _unit
from usdarm.fit.target import up_in_skeleton
from usdarm.metrics import segment_distance
from usdarm.evaluate import Evaluator
from usdarm.kernels import meshes as kmeshes
from usdarm.rig import Rig

import skin_overrides  # tools/skin_overrides.py, beside this script


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("rig")
    parser.add_argument("--flex-frame", type=float, default=24)
    parser.add_argument("--every", type=int, default=1)
    parser.add_argument("--quality", action="store_true", help="usdarm.skin_quality's numbers per frame")
    skin_overrides.add_arguments(parser)
    args = parser.parse_args(argv)
    stage = Usd.Stage.Open(args.rig)
    mpu = UsdGeom.GetStageMetersPerUnit(stage)
    loaded = Rig(stage)
    skin_overrides.apply(args, next(sk for sk in loaded.skins if sk.settings is not None).settings)
    bound = binding.bind(loaded)
    rig = bound.rig
    s = next(i for i, sk in enumerate(rig.skins) if sk.settings is not None)
    skin = rig.skins[s]
    roles = rig.skeleton_settings.roles
    j = {r: rig.joints.index(roles[r]) for r in ("GH", "UH", "RA", "thorax")}
    bind = rig.bind_transforms[:, 3, :3]
    gh, uh, ra = bind[j["GH"]], bind[j["UH"]], bind[j["RA"]]
    humerus = np.linalg.norm(uh - gh)
    x = skin.bind_points
    d_arm = np.minimum(segment_distance(x, gh, uh), segment_distance(x, uh, ra))
    d_muscle = np.full(len(x), np.inf)
    for m in bound.muscles:
        verts = m.preview_rest_points
        from scipy.spatial import cKDTree

        d_muscle = np.minimum(d_muscle, cKDTree(verts).query(x)[0])
    far = (d_arm > humerus) & (d_muscle > humerus)
    edges = kmeshes.unique_edges(skin.face_vertex_counts, skin.face_vertex_indices)
    arm_edges = edges[(d_arm[edges] < 0.6 * humerus).all(axis=1)]
    up = up_in_skeleton(stage, rig.skeleton)
    thorax = bind[j["thorax"]]
    lateral = _unit((gh - thorax) - ((gh - thorax) @ up) * up)
    side = split_side(roles["GH"].rsplit("/", 1)[-1])[0] or "L"
    anterior = _unit(np.cross(lateral, up) if side == "L" else np.cross(up, lateral))
    radius = np.median(metrics.point_line_distance(x[d_arm < 0.3 * humerus], gh, uh)) if (d_arm < 0.3 * humerus).any() else humerus / 6
    front = metrics.front_of_upper_arm(x, gh, uh, anterior, max_radius=1.6 * radius)
    times = rig.time_codes()[:: args.every]
    if args.flex_frame not in times:
        times = sorted(set(times) | {args.flex_frame})
    full, lbs = Evaluator(bound), Evaluator(bound, muscles=False)
    skel_to_local = skin.skel_to_local
    rest_local = skin.points
    worst = dict(bind=0.0, far=0.0, far_count=0, stretch_ua=1.0, stretch_lbs=1.0, frames_over=0, finite=True)
    flex = {}
    for t in times:
        a, b = full.evaluate(t), lbs.evaluate(t)
        pa, pb = a.skin_points[s], b.skin_points[s]
        worst["finite"] &= bool(np.all(np.isfinite(pa)))
        if t == times[0]:
            worst["bind"] = float(np.abs(pa - rest_local).max())
        diff = np.linalg.norm(pa - pb, axis=1)
        worst["far"] = max(worst["far"], float(diff[far].max(initial=0.0)))
        worst["far_count"] = max(worst["far_count"], int((diff > 0).sum()))
        sa = kmeshes.edge_length_ratios(rest_local, pa, arm_edges).max()
        sb = kmeshes.edge_length_ratios(rest_local, pb, arm_edges).max()
        worst["stretch_ua"] = max(worst["stretch_ua"], float(sa))
        worst["stretch_lbs"] = max(worst["stretch_lbs"], float(sb))
        worst["frames_over"] += int(sa > sb + 1e-9)
        if sa > sb + 1e-9:
            worst.setdefault("over", []).append(f"{t:g}: {sa:.3f}x vs {sb:.3f}x")
        if t == args.flex_frame:
            joints = rig.joint_skel_transforms(t)[:, 3, :3]
            to_local = lambda p: p @ skel_to_local[:3, :3] + skel_to_local[3, :3]  # noqa: E731
            g, u = to_local(joints[j["GH"]][None])[0], to_local(joints[j["UH"]][None])[0]
            for name, pts in (("usdarm", pa), ("LBS", pb)):
                flex[name] = float(metrics.point_line_distance(pts[front], g, u).mean())
    rest_d = float(metrics.point_line_distance(rest_local[front], to_local(gh[None])[0], to_local(uh[None])[0]).mean())
    n_bound = int((bound.skins[s].muscles.local_weight > 0).sum())
    print(f"{args.rig}: {len(x)} skin vertices, {n_bound} bound to muscles, {int(far.sum())} far from the arm, "
          f"{len(arm_edges)} arm edges, {len(front)} front-of-upper-arm vertices, {len(times)} frames; "
          f"metersPerUnit {mpu:g}")
    print(f"  bind pose: max |usdarm - input| = {worst['bind']:.3g} units = {worst['bind'] * mpu:.3g} m")
    print(f"  far skin: max |usdarm - LBS| = {worst['far']:.3g} (at most {worst['far_count']} vertices differ from LBS in a frame)")
    print(f"  arm edges: max stretch usdarm {worst['stretch_ua']:.4f}x, LBS {worst['stretch_lbs']:.4f}x; "
          f"frames where usdarm's worst exceeds LBS's: {worst['frames_over']}"
          + (f" ({', '.join(worst['over'])})" if worst.get("over") else ""))
    for name in ("usdarm", "LBS"):
        print(f"  front of lower upper arm at frame {args.flex_frame:g}: {name:6s} {rest_d:.4g} -> {flex[name]:.4g} "
              f"({(flex[name] / rest_d - 1) * 100:+.2f}%)")
    print(f"  finite: {worst['finite']}")
    if args.quality:
        from skin_report import print_quality

        from usdarm import skin_quality

        print_quality(bound, times, skin_quality.default_anterior(stage, rig))


if __name__ == "__main__":
    sys.exit(main())
