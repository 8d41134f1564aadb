"""A flex at a held elbow: the skeleton held at one pose while muscles activate 0 -> 1 -> 0.

The sample's flex variant (usdarm.sample_arm.flex), the bulge measurements (tools/flex_report.py)
and the tests build their held-elbow stages here, on any rig with GH, UH and RA roles:

    elbow_flexion(rig, time)             the elbow's flexion in degrees (0: straight)
    time_at_flexion(rig, degrees)        the first time the animation reaches that flexion
    hold_pose(stage, rig, time)          the skeleton's animation held at one time's pose
    author_flex(stage, muscles, ...)     arm:activation 0 -> 1 -> 0 on the given muscles
"""

from __future__ import annotations

import numpy as np
from pxr import Usd, UsdSkel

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
