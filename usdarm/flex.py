"""A flex at a held elbow: the skeleton held at one pose while muscles activate 0 -> 1 -> 0.

The sample's flex variant (usdarm.sample_arm.flex), the bulge measurements (tools/flex_report.py)
and the tests build their held-elbow stages here, on any rig with GH, UH and RA roles:

    elbow_flexion(rig, time)             the elbow's flexion in degrees (0: straight)
    time_at_flexion(rig, degrees)        the first time the animation reaches that flexion
    hold_pose(stage, rig, time)          the skeleton's animation held at one time's pose
    bend_elbow(stage, rig, degrees)      the held pose's elbow turned to that flexion (a rig whose
                                         animation never reaches it)
    author_flex(stage, muscles, ...)     arm:activation 0 -> 1 -> 0 on the given muscles
"""

from __future__ import annotations

import numpy as np
from pxr import Gf, Usd, UsdSkel

from .activation import author_activation
from .errors import UsdArmError
from .rig import Rig

#: The held elbow of the flex: the shot animators ask for first.
HELD_FLEXION_DEG = 90.0
#: Frames of the flex: relaxed until RISE[0], activation rising to 1 at RISE[1], falling back
#: to 0 at FALL (cosine ease in and out), relaxed to the end.
RISE = (6.0, 24.0)
FALL = 42.0


def _role_joints(rig: Rig) -> tuple[int, int, int]:
    roles = rig.skeleton_settings.roles
    try:
        return tuple(rig.joints.index(roles[r]) for r in ("GH", "UH", "RA"))
    except (KeyError, ValueError):
        raise UsdArmError(str(rig.skeleton.GetPath()), "arm:ghJoint", "needs the GH, UH and RA roles for a held elbow",
                          file=rig.file) from None


def elbow_flexion(rig: Rig, time: float) -> float:
    """Elbow flexion at ``time`` in degrees: the angle between GH->UH and UH->RA (0: straight)."""
    g, u, r = _role_joints(rig)
    joints = rig.joint_skel_transforms(time)[:, 3, :3]
    upper, fore = joints[u] - joints[g], joints[r] - joints[u]
    cosine = upper @ fore / (np.linalg.norm(upper) * np.linalg.norm(fore))
    return float(np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0))))


def time_at_flexion(rig: Rig, degrees: float = HELD_FLEXION_DEG) -> float:
    """The first time in the animation's range where the elbow's flexion reaches ``degrees``,
    found between whole frames by bisection (60 halvings: exact to the time code's float)."""
    times = rig.time_codes()
    flexion = [elbow_flexion(rig, t) - degrees for t in times]
    for (t0, f0), (t1, f1) in zip(zip(times, flexion), zip(times[1:], flexion[1:])):
        if f0 <= 0.0 <= f1 or f1 <= 0.0 <= f0:
            for _ in range(60):
                mid = 0.5 * (t0 + t1)
                f_mid = elbow_flexion(rig, mid) - degrees
                if (f_mid <= 0.0) == (f0 <= 0.0):
                    t0, f0 = mid, f_mid
                else:
                    t1 = mid
            return t0 if abs(f0) <= abs(elbow_flexion(rig, t1) - degrees) else t1
    raise UsdArmError(str(rig.skeleton.GetPath()), "skel:animationSource",
                      f"never flexes the elbow to {degrees:g} degrees (range {min(flexion) + degrees:.1f} to "
                      f"{max(flexion) + degrees:.1f})", file=rig.file)


def hold_pose(stage: Usd.Stage, rig: Rig, time: float) -> None:
    """Author, in the stage's edit target, the skeleton's animation held at ``time``'s pose:
    translations, rotations and scales each one time sample (a constant) at the start time."""
    anim = UsdSkel.Animation(rig.anim_query.GetPrim())
    start = Usd.TimeCode(stage.GetStartTimeCode())
    for attr in (anim.GetTranslationsAttr(), anim.GetRotationsAttr(), anim.GetScalesAttr()):
        value = attr.Get(Usd.TimeCode(time))
        if value is None:
            continue
        attr.Clear()
        attr.Set(value, start)


def _rotation(axis: np.ndarray, degrees: float) -> np.ndarray:
    """(3, 3) row-vector rotation by ``degrees`` about the unit ``axis`` (v' = v @ R)."""
    x, y, z = axis
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return (np.eye(3) + s * k + (1 - c) * (k @ k)).T


def bend_elbow(stage: Usd.Stage, rig: Rig, degrees: float = HELD_FLEXION_DEG) -> None:
    """Turn the elbow (UH) of a held pose (hold_pose) to ``degrees`` of flexion, toward the biceps.

    The forearm turns about the axis across the humerus and the biceps side (the direction from
    the humerus's axis to the biceps's centre: the side the forearm folds toward), about the
    elbow, by the angle (found by bisection) that makes GH->UH and UH->RA ``degrees`` apart.
    Written into the held sample of the animation's rotations (the stage's edit target).
    """
    g, u, r = _role_joints(rig)
    flexors = [m for m in rig.muscles if m.spec.name.lower().startswith("biceps")]
    if not flexors:
        raise UsdArmError(str(rig.skel_root.GetPath()), "", "has no biceps muscle to bend the elbow toward", file=rig.file)
    time = stage.GetStartTimeCode()
    skel = rig.joint_skel_transforms(time)
    bind = rig.bind_transforms[:, 3, :3]
    humerus = bind[u] - bind[g]
    centre = np.mean([m.spec.origin_point + 0.5 * (m.spec.insertion_point - m.spec.origin_point) for m in flexors], axis=0)
    side = centre - bind[g]
    side = side - (side @ humerus) / (humerus @ humerus) * humerus
    rotation = rig.skinning_transforms(time)[g][:3, :3]
    h, front = humerus @ rotation, side @ rotation
    axis = np.cross(h, front)
    axis /= np.linalg.norm(axis)
    fore = skel[r, 3, :3] - skel[u, 3, :3]

    def flexion(angle):
        f = fore @ _rotation(axis, angle)
        return float(np.degrees(np.arccos(np.clip(h @ f / (np.linalg.norm(h) * np.linalg.norm(f)), -1, 1))))

    grid = np.linspace(-180.0, 180.0, 721)
    values = np.array([flexion(a) for a in grid]) - degrees
    crossings = np.flatnonzero(np.sign(values[:-1]) != np.sign(values[1:]))
    if not crossings.size:
        raise UsdArmError(str(rig.skeleton.GetPath()), "", f"cannot bend the elbow to {degrees:g} degrees", file=rig.file)
    # the crossing that turns the forearm toward the biceps side: positive turns about axis
    lo, hi = grid[crossings[np.argmin(np.abs(grid[crossings]))]], grid[crossings[np.argmin(np.abs(grid[crossings]))] + 1]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if np.sign(flexion(mid) - degrees) == np.sign(flexion(lo) - degrees):
            lo = mid
        else:
            hi = mid
    turn = np.eye(4)
    turn[:3, :3] = _rotation(axis, lo)
    pivot = skel[u, 3, :3]
    turn[3, :3] = pivot - pivot @ turn[:3, :3]
    parent = rig.parents[u]
    local = (skel[u] @ turn) @ np.linalg.inv(skel[parent])
    anim = UsdSkel.Animation(rig.anim_query.GetPrim())
    joints = [str(j) for j in anim.GetJointsAttr().Get()]
    if rig.joints[u] not in joints:
        raise UsdArmError(str(anim.GetPrim().GetPath()), "joints", f"does not animate {rig.joints[u]}", file=rig.file)
    attr = anim.GetRotationsAttr()
    rotations = attr.Get(Usd.TimeCode(time))
    matrix = Gf.Matrix4d(*[float(v) for v in local.reshape(-1)])
    rotations[joints.index(rig.joints[u])] = Gf.Quatf(matrix.ExtractRotationQuat())
    attr.Set(rotations, Usd.TimeCode(time))


def flex_curve(times: np.ndarray, rise: tuple[float, float] = RISE, fall: float = FALL) -> np.ndarray:
    """Activation at ``times``: 0 until rise[0], eased to 1 at rise[1], eased to 0 at ``fall``."""
    t = np.asarray(times, dtype=np.float64)
    up = np.clip((t - rise[0]) / (rise[1] - rise[0]), 0.0, 1.0)
    down = np.clip((t - rise[1]) / (fall - rise[1]), 0.0, 1.0)
    ease = lambda u: 0.5 - 0.5 * np.cos(np.pi * u)  # noqa: E731
    return np.where(t <= rise[1], ease(up), 1.0 - ease(down))


def author_flex(stage: Usd.Stage, muscle_paths: list[str], times: np.ndarray) -> None:
    """arm:activation samples of flex_curve at ``times`` on each muscle of ``muscle_paths``."""
    values = flex_curve(times)
    for path in muscle_paths:
        author_activation(stage.GetPrimAtPath(path), dict(zip(map(float, times), map(float, values))))


def elbow_flexor_paths(rig: Rig) -> list[str]:
    """Paths of the rig's biceps brachii (the muscle whose bulge a flex shows), by prim name."""
    return [m.spec.path for m in rig.muscles if m.spec.name.lower().startswith("biceps")]


def render_flex(input_path, output_path, times: tuple[float, float], *, titles: tuple[str, str],
                view: str = "three-quarter", size: int = 640):
    """A PNG of an unbaked rig at two times side by side (one camera), e.g. relaxed and fully
    active at a held elbow."""
    from pathlib import Path

    from . import binding, render
    from .evaluate import Evaluator
    from .rig import open_stage
    from .show import scene_from_frame

    rig = Rig(open_stage(input_path), file=str(input_path))
    evaluator = Evaluator(binding.bind(rig))
    scenes = [scene_from_frame(evaluator.bound, evaluator.evaluate(float(t)), title=title)
              for t, title in zip(times, titles)]
    return render.render_side_by_side(scenes, list(titles), Path(output_path), view=view,
                                      window_size=(size * len(scenes), size))
