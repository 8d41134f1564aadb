"""Skin quality over a rig's animation, usdarm beside plain LBS with the same weights.

    python tools/skin_report.py RIG.usda [--alpha A --band B] [--slide-fold-limit DEG]
        [--slide-fold-region skin|elbow|contact] [--elbow-contact TOKEN]
        [--elbow-contact-fold-limit DEG] [--slide-fold-release RATIO] [--every K] [--per-frame] [--quality]

Prints, per evaluator: worst closed-volume ratio, worst edge stretch and squash,
and the front-of-upper-arm distance from the humerus axis at full flexion vs rest; with
--per-frame also each frame's volume ratio, worst stretch and squash (the worst of a crease's
squash after sliding is not monotonic in the pose, so look at every frame).
--quality prints usdarm.skin_quality's numbers per frame beside LBS's (crossing faces beyond
rest, muscle previews outside the skin, arm edge stretch max / p99.9, volume, biceps side).
The rig needs ArmSkeletonAPI roles GH and UH (the sample has them; --quality also RA).
"""

import argparse
import sys

import numpy as np
from pxr import Usd

import usdarm  # noqa: F401
from usdarm import binding, metrics, skin_quality
from usdarm.evaluate import Evaluator
from usdarm.kernels import meshes as kmeshes
from usdarm.rig import Rig

import skin_overrides  # tools/skin_overrides.py, beside this script


def report(rig, evaluator, times, front_rows, gh, uh, triangles, edges, flex_time, per_frame=None):
    skin = rig.skins[0]
    rest_d = metrics.point_line_distance(skin.points[front_rows], rig.bind_transforms[gh, 3, :3],
                                         rig.bind_transforms[uh, 3, :3]).mean()
    worst = dict(vol_lo=1.0, vol_hi=1.0, stretch=1.0, squash=1.0, finite=True)
    flex = None
    for t in times:
        frame = evaluator.evaluate(t)
        joints = rig.joint_skel_transforms(t)[:, 3, :3]
        m = metrics.skin_frame_metrics(skin.points, frame.skin_points[0], triangles, edges, front_rows,
                                       joints[gh], joints[uh])
        worst["vol_lo"] = min(worst["vol_lo"], m.volume_ratio)
        worst["vol_hi"] = max(worst["vol_hi"], m.volume_ratio)
        worst["stretch"] = max(worst["stretch"], m.max_stretch)
        worst["squash"] = max(worst["squash"], m.max_squash)
        worst["finite"] &= m.finite
        if per_frame is not None:
            per_frame.append((t, m.volume_ratio, m.max_stretch, m.max_squash))
        if t == flex_time:
            flex = m.front_distance
    return worst, rest_d, flex


def print_quality(rig, times, anterior, **kwargs):
    """One line per frame: usdarm.skin_quality for usdarm and for LBS, then the worst of each."""
    rows = skin_quality.compare(rig, times, anterior, **kwargs)
    print("frame  | usdarm: crossing  preview out  stretch max/p99.9  volume  front | LBS: the same")
    for ua, lbs in rows:
        print(f"{ua.time:6g} | " + " | ".join(
            f"{m.crossing:5d} {m.preview_out:8.3f} {m.stretch_max:6.2f}/{m.stretch_p999:5.2f} {m.volume:.4f} {m.front * 100:+6.2f}%"
            for m in (ua, lbs)))
    for name, k in (("usdarm", 0), ("LBS", 1)):
        print(f"{name} worst: {skin_quality.worst_of([r[k] for r in rows])}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("rig")
    parser.add_argument("--alpha", type=float)
    parser.add_argument("--band", type=float)
    skin_overrides.add_arguments(parser)
    parser.add_argument("--every", type=int, default=1)
    parser.add_argument("--flex-frame", type=float, default=24)
    parser.add_argument("--anterior", type=float, nargs=3, default=(0, 0, 1))
    parser.add_argument("--per-frame", action="store_true", help="also print every frame's numbers")
    parser.add_argument("--quality", action="store_true", help="usdarm.skin_quality's numbers per frame")
    args = parser.parse_args(argv)
    rig = Rig(Usd.Stage.Open(args.rig))
    skin = rig.skins[0]
    if args.alpha is not None:
        skin.settings.alpha = args.alpha
    if args.band is not None:
        skin.settings.blend_band = args.band
    skin_overrides.apply(args, skin.settings)
    bound = binding.bind(rig)
    roles = rig.skeleton_settings.roles
    gh, uh = rig.joints.index(roles["GH"]), rig.joints.index(roles["UH"])
    triangles = kmeshes.triangulate_faces(skin.face_vertex_counts, skin.face_vertex_indices)[0]
    edges = kmeshes.unique_edges(skin.face_vertex_counts, skin.face_vertex_indices)
    front = metrics.front_of_upper_arm(skin.points, rig.bind_transforms[gh, 3, :3], rig.bind_transforms[uh, 3, :3],
                                       np.array(args.anterior, dtype=float), max_radius=8.0)
    times = rig.time_codes()[:: args.every]
    if args.flex_frame not in times:
        times = sorted(set(times) | {args.flex_frame})
    print(f"{len(front_rows := front)} front-of-upper-arm points; {len(times)} frames")
    if args.quality:
        print_quality(bound, times, np.array(args.anterior, dtype=float), max_radius=8.0)
    for name, ev in (("usdarm", Evaluator(bound)), ("LBS", Evaluator(bound, muscles=False))):
        frames = [] if args.per_frame else None
        worst, rest_d, flex = report(rig, ev, times, front_rows, gh, uh, triangles, edges, args.flex_frame, frames)
        for t, volume, stretch, squash in frames or ():
            print(f"  {name} frame {t:g}: volume {volume:.4f}  stretch {stretch:.2f}x  squash {squash:.2f}x")
        print(f"{name:7s} volume ratio [{worst['vol_lo']:.4f}, {worst['vol_hi']:.4f}]  max stretch {worst['stretch']:.2f}x"
              f"  max squash {worst['squash']:.2f}x  front distance {rest_d:.3f} -> {flex:.3f}"
              f" ({(flex / rest_d - 1) * 100:+.2f}%)  finite {worst['finite']}")


if __name__ == "__main__":
    sys.exit(main())
