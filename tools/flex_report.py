"""The bulge of a flex: biceps side of the lower upper arm at a held elbow, activation 0 to 1.

    python tools/flex_report.py [RIG.usda] [--degrees 90] [--steps 4] [--export OUT.usda]
                                [--tissue-scale K] [--no-slide]

RIG defaults to the built-in sample. The stage's animation is held (in its session layer) at
the first time the elbow reaches --degrees of flexion, the rig's biceps gets arm:activation
0 .. 1 in --steps steps, and for each activation it prints the mean and largest distance of
the biceps-side skin (metrics.front_of_upper_arm: 50-95 % down the humerus, facing the side
the forearm folds toward) from the humerus axis, relative to activation 0, and every muscle's
true volume relative to rest; then the bulge itself: the largest move of any skin vertex between
activation 0 and 1 over the upper arm (peak) and the rest area of the skin that moves more than
half of that (width), the same by the moves' moments (bulge_moments), the largest move off the
upper arm, and the skin faces crossing another beyond rest at each activation. --tissue-scale
multiplies the skin's primvars:arm:tissueThickness (0: no tissue layer); --no-slide turns the
skin sliding off (its response to the bulge at the elbow's crease is then left out).
"""

from __future__ import annotations

import argparse

import numpy as np
from pxr import Usd, Vt

from usdarm import binding, flex, metrics, tokens
from usdarm.kernels import meshes as kmeshes
from usdarm.kernels import self_intersect
from usdarm.activation import author_activation
from usdarm.evaluate import Evaluator
from usdarm.errors import UsdArmError
from usdarm.rig import Rig
from usdarm.sample_arm.stage import build_sample


def held_flex_stage(path: str | None, degrees: float, steps: int, tissue_scale: float = 1.0, *,
                    slide: bool = True):
    """(stage, times (steps+1,), activations (steps+1,)): the animation held at the flexion,
    the biceps activation rising linearly over whole frames 0..steps; the skins' tissue
    thickness times ``tissue_scale`` (0: the primvar blocked); ``slide`` False: the skins'
    arm:slideIterations 0 (the bulge without the skin sliding's response to it)."""
    stage = Usd.Stage.Open(path) if path else build_sample(Usd.Stage.CreateInMemory())
    rig = Rig(stage, file=path)
    stage.SetEditTarget(stage.GetSessionLayer())
    if tissue_scale != 1.0:
        scale_tissue(stage, rig, tissue_scale)
    if not slide:
        for skin in rig.skins:
            if skin.settings is not None:
                stage.GetPrimAtPath(skin.path).GetAttribute(tokens.SLIDE_ITERATIONS).Set(0)
    try:
        held, bend = flex.time_at_flexion(rig, degrees), False
    except UsdArmError:  # the animation never reaches it: hold the first pose and bend the elbow
        held, bend = stage.GetStartTimeCode(), True
    flex.hold_pose(stage, rig, held)
    if bend:
        flex.bend_elbow(stage, Rig(stage, file=path), degrees)
        print(f"elbow bent to {flex.elbow_flexion(Rig(stage, file=path), held):.2f} degrees at the held first pose")
    times = stage.GetStartTimeCode() + np.arange(steps + 1, dtype=np.float64)
    activations = np.linspace(0.0, 1.0, steps + 1)
    for muscle in flex.elbow_flexor_paths(rig):
        author_activation(stage.GetPrimAtPath(muscle), dict(zip(times.tolist(), activations.tolist())))
    return stage, times, activations


def scale_tissue(stage, rig: Rig, factor: float) -> None:
    """primvars:arm:tissueThickness of every skin times ``factor`` in the stage's edit target
    (0: blocked, no tissue layer)."""
    name = f"primvars:{tokens.PV_TISSUE_THICKNESS}"
    for skin in rig.skins:
        attr = stage.GetPrimAtPath(skin.path).GetAttribute(name)
        if skin.tissue_thickness is None:
            continue
        if factor == 0.0:
            attr.Block()
        else:
            attr.Set(Vt.FloatArray.FromNumpy((skin.tissue_thickness * factor).astype(np.float32)))


def bulge_extent(rest_points: np.ndarray, triangles: np.ndarray, relaxed: np.ndarray, active: np.ndarray):
    """(peak, width): the largest move of a skin vertex from ``relaxed`` to ``active`` (n, 3), and
    the rest area (a third of each triangle's per corner) of the vertices moved over half of it."""
    move = np.linalg.norm(active - relaxed, axis=1)
    corners = rest_points[triangles]
    area = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
    vertex_area = np.bincount(triangles.reshape(-1), weights=np.repeat(area / 3.0, 3), minlength=len(move))
    peak = float(move.max())
    return peak, float(vertex_area[move > 0.5 * peak].sum()) if peak > 0 else 0.0


def bulge_moments(rest_points: np.ndarray, triangles: np.ndarray, relaxed: np.ndarray, active: np.ndarray):
    """(height, area): the bulge from ``relaxed`` to ``active`` (n, 3) by the moments of its moves
    m_i over the rest area a_i of each vertex (a third of each triangle's per corner), which a
    coarse mesh samples far better than its largest single move: with V = sum a_i m_i, centre
    c = sum a_i m_i x_i / V and r^2 = sum a_i m_i |x_i - c|^2 / V, a round Gaussian bump
    m = H exp(-d^2 / (2 s^2)) has V = 2 pi s^2 H and r^2 = 2 s^2, so area = pi r^2 and height =
    V / area (its peak H); the moves below a tenth of the largest are left out (the far skin's
    small moves would weigh in the second moment by their distance squared), so a Gaussian bump
    reads 1.21 H and 0.74 of 2 pi s^2: figures to compare between bulges, not a bump's own."""
    move = np.linalg.norm(active - relaxed, axis=1)
    corners = rest_points[triangles]
    area = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
    vertex_area = np.bincount(triangles.reshape(-1), weights=np.repeat(area / 3.0, 3), minlength=len(move))
    keep = move >= 0.1 * move.max() if move.max() > 0 else np.zeros(len(move), dtype=bool)
    w = vertex_area[keep] * move[keep]
    volume = float(w.sum())
    if volume <= 0:
        return 0.0, 0.0
    centre = (w[:, None] * rest_points[keep]).sum(axis=0) / volume
    spread = float((w * np.sum((rest_points[keep] - centre) ** 2, axis=1)).sum() / volume)
    return volume / (np.pi * spread), np.pi * spread


def upper_arm_vertices(rig: Rig, skin) -> np.ndarray:
    """(n,) bool: the skin vertices of the upper arm, at rest between GH and UH along the humerus
    and nearer its segment than the forearm's (the bulge is measured there; the elbow's crease
    and the forearm are reported apart)."""
    g, u, r = flex._role_joints(rig)
    bind = rig.bind_transforms[:, 3, :3]
    x = skin.bind_points
    along = (x - bind[g]) @ (bind[u] - bind[g]) / np.sum((bind[u] - bind[g]) ** 2)
    nearer = metrics.segment_distance(x, bind[g], bind[u]) < metrics.segment_distance(x, bind[u], bind[r])
    return (along >= 0.0) & (along <= 1.0) & nearer


def front_rows(rig: Rig, skin, time: float) -> np.ndarray:
    """Rest rows of the biceps side of the lower upper arm of ``skin`` (bind space)."""
    g, u, r = flex._role_joints(rig)
    bind = rig.bind_transforms[:, 3, :3]
    now = rig.joint_skel_transforms(time)[:, 3, :3]
    # the side the forearm folds toward, in the humerus's rest frame
    rotation = rig.skinning_transforms(time)[g][:3, :3]
    anterior = (now[r] - now[u]) @ np.linalg.inv(rotation)
    x = skin.bind_points
    radius = float(np.median(metrics.point_line_distance(x, bind[g], bind[u])[
        np.abs((x - bind[g]) @ (bind[u] - bind[g]) / np.sum((bind[u] - bind[g]) ** 2) - 0.7) < 0.1]))
    return metrics.front_of_upper_arm(x, bind[g], bind[u], anterior, max_radius=1.6 * radius)


def measure(stage, times, *, file=None):
    """Per time: (mean, largest) front distance from the humerus axis, and volumes / rest (M,)."""
    bound = binding.bind(Rig(stage, file=file))
    rig = bound.rig
    s = next(i for i, sk in enumerate(rig.skins) if sk.settings is not None)
    skin = rig.skins[s]
    rows = front_rows(rig, skin, float(times[0]))
    g, u, _ = flex._role_joints(rig)
    evaluator = Evaluator(bound)
    rest = np.array([m.preview.rest_volume for m in bound.muscles])
    out = []
    for t in times:
        frame = evaluator.evaluate(float(t))
        joints = rig.joint_skel_transforms(float(t))[:, 3, :3]
        skel = frame.skin_points[s] @ np.linalg.inv(skin.skel_to_local)[:3, :3] + np.linalg.inv(skin.skel_to_local)[3, :3]
        distance = metrics.point_line_distance(skel[rows], joints[g], joints[u])
        out.append((distance, frame.muscle_volumes / rest, frame))
    return bound, rows, out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("rig", nargs="?")
    parser.add_argument("--degrees", type=float, default=flex.HELD_FLEXION_DEG)
    parser.add_argument("--steps", type=int, default=4)
    parser.add_argument("--export", help="write the held, activated stage (flattened) here")
    parser.add_argument("--tissue-scale", type=float, default=1.0,
                        help="multiply the skin's tissue thickness (0: no tissue layer)")
    parser.add_argument("--no-slide", action="store_true",
                        help="skin sliding off (arm:slideIterations 0): the bulge alone")
    args = parser.parse_args(argv)
    stage, times, activations = held_flex_stage(args.rig, args.degrees, args.steps, args.tissue_scale,
                                                slide=not args.no_slide)
    bound, rows, results = measure(stage, times, file=args.rig)
    base = results[0][0]
    rig = bound.rig
    s = next(i for i, sk in enumerate(rig.skins) if sk.settings is not None)
    flexors = {rig.muscle_index(p) for p in flex.elbow_flexor_paths(rig)}
    skin, muscles = rig.skins[s], bound.skins[s].muscles
    slots = [slot for slot, m in enumerate(skin.muscle_ids) if m in flexors]
    on_biceps = np.isin(muscles.muscle_index[rows], slots) & (muscles.local_weight[rows] > 0)
    print(f"{args.rig or 'sample'}: elbow held at {args.degrees:g} degrees, {len(rows)} biceps-side vertices, "
          f"mean distance from the humerus axis {base.mean():.4g} at activation 0")
    for a, (distance, volumes, _) in zip(activations, results):
        change = distance / base - 1.0
        print(f"  activation {a:.2f}: mean distance {distance.mean() / base.mean() - 1:+.2%}, "
              f"largest vertex move {change.max():+.2%} of its distance; "
              f"muscle volumes / rest {volumes.min():.4f} .. {volumes.max():.4f}; the {on_biceps.sum()} of them bound "
              f"to the biceps: mean {distance[on_biceps].mean() / base[on_biceps].mean() - 1:+.2%}")
    thickness = skin.tissue_thickness
    print("  tissue layer: " + ("none" if thickness is None else
          f"median {np.median(thickness[thickness > 0]):.4g} over {np.count_nonzero(thickness)} vertices, "
          f"{np.median(thickness[rows]):.4g} over the biceps side, "
          f"stiffness length {skin.settings.tissue_stiffness_length:.4g}"))
    triangles = kmeshes.triangulate_faces(skin.face_vertex_counts, skin.face_vertex_indices)[0]
    relaxed, active = results[0][2].skin_points[s], results[-1][2].skin_points[s]
    upper = upper_arm_vertices(rig, skin)
    on_upper = np.where(upper[:, None], active, relaxed)
    peak, width = bulge_extent(skin.bind_points, triangles, relaxed, on_upper)
    print(f"  bulge over the upper arm: peak {peak:.4g} (stage units), width {width:.4g} (rest area moved more than half the peak)")
    height, spread = bulge_moments(skin.bind_points, triangles, relaxed, on_upper)
    print(f"  bulge over the upper arm by its moments: height {height:.4g}, area {spread:.4g} (a Gaussian bump's peak and pi r^2)")
    elsewhere = np.linalg.norm(active - relaxed, axis=1)[~upper]
    print(f"  largest move off the upper arm (the elbow's crease, the forearm): {elsewhere.max() if elsewhere.size else 0.0:.4g}")
    rest_crossing = self_intersect.crossing_faces(skin.points, triangles)
    crossings = [self_intersect.crossing_count_beyond(skin.points, r[2].skin_points[s], triangles, rest_crossing)
                 for r in results]
    print(f"  skin faces crossing another beyond rest, per activation: {crossings}")
    if args.export:
        stage.Flatten().Export(args.export)
        print(f"  wrote {args.export} (activation 0 at time {times[0]:g}, 1 at time {times[-1]:g})")

if __name__ == "__main__":
    main()
