"""Which skin may bind to which muscle: only the chosen arm's side of the body.

Each muscle's field is weighed, per vertex, by an eligibility from the UsdSkel weights (arm
muscles: the arm's joints; sheets: every joint but the other limbs' and the head's), authored as
``primvars:arm:muscleEligibility`` (vertex, elementSize = muscles) beside the usual arm:* binding
primvars.
"""

from __future__ import annotations

import numpy as np

from .muscles import ARM_MUSCLES, FittedMuscle
from ..kernels.fields import smooth_step
from .target import Target

#: A vertex whose UsdSkel weight on a muscle's joints is below 0.25 may not bind to it, above 0.75
#: it fully may (a smooth step between): (start, width) of that ramp.
ELIGIBLE_RAMP = (0.25, 0.5)
#: A branch off the spine is another limb or the head (its skin may not bind to the sheets) when it
#: has at least this many joints and reaches this far (fraction of the humerus); a short branch
#: (a breast joint, a helper) is not one.
LIMB_MIN_JOINTS = 3
LIMB_MIN_EXTENT = 0.3


def excluded_branches(target: Target) -> set[int]:
    """Joints of the other limbs and the head: branches off the spine below/beside the chosen arm."""
    parents = target.parents
    sc = target.roles["SC"]
    ancestors = []
    j = int(parents[sc])
    while j >= 0:
        ancestors.append(j)
        j = int(parents[j])
    keep_path = set(ancestors) | {sc}
    children = {}
    for c, p in enumerate(parents):
        children.setdefault(int(p), []).append(c)

    def subtree(j):
        out, stack = [], [j]
        while stack:
            k = stack.pop()
            out.append(k)
            stack.extend(children.get(k, []))
        return out

    excluded = set()
    scale = target.frames.humerus
    for a in ancestors:
        for c in children.get(a, []):
            if c in keep_path:
                continue
            sub = subtree(c)
            extent = np.linalg.norm(target.positions[sub] - target.positions[c], axis=1).max()
            if len(sub) >= LIMB_MIN_JOINTS and extent > LIMB_MIN_EXTENT * scale:
                excluded.update(sub)
    return excluded


#: Skin sliding for a rigged body whose median edge is at most this fraction of its humerus.


def eligibility(target: Target, skin, muscles: list[FittedMuscle]) -> np.ndarray:
    """(M, n) float32 in [0, 1]: how much each vertex of ``skin`` (a binding.BoundSkin) may bind
    to each muscle, from the joints its weights follow."""
    parents = target.parents
    n_j = len(target.joints)
    arm_joints = np.zeros(n_j, dtype=bool)
    gh = target.roles["GH"]
    for j in range(n_j):
        k = j
        while k >= 0 and k != gh:
            k = int(parents[k])
        arm_joints[j] = k == gh
    for role in ("SC", "AC", "ST"):
        arm_joints[target.roles[role]] = True
    girdle_joints = np.ones(n_j, dtype=bool)
    girdle_joints[list(excluded_branches(target))] = False
    skel_index = skin.joint_mapper[skin.joint_indices]  # (n, k) skeleton joint indices
    w = skin.joint_weights.astype(np.float64)
    total = np.maximum(w.sum(axis=1), 1e-12)
    e_arm = (w * arm_joints[skel_index]).sum(axis=1) / total
    e_girdle = (w * girdle_joints[skel_index]).sum(axis=1) / total
    low, width = ELIGIBLE_RAMP
    rows = [(smooth_step((e_arm - low) / width) if fm.name in ARM_MUSCLES else smooth_step((e_girdle - low) / width))
            for fm in muscles]
    return np.array(rows, dtype=np.float32)


def muscle_binding(skin, muscles, eligible: np.ndarray):
    """usdarm.binding.muscle_binding_for with each muscle's field weighed by ``eligible`` (M, n)."""
    from ..binding import muscle_binding_for

    return muscle_binding_for(skin, muscles, eligible)
