"""The sample motion: elbow flexion with pronation, then shoulder abduction in scapulohumeral rhythm."""

from __future__ import annotations

import numpy as np

from ..kernels.rotations import axis_rotation, matrix_to_quat
from .skeleton import _J, BIND_ABDUCTION_DEG, JOINTS, PARENTS, rest_local_transforms

#: Time codes per second of the sample (USD time codes are frames).
FPS = 24.0
FIRST_FRAME = 0
#: Frame at which the elbow is flexed 130 degrees (and the forearm pronated 70 degrees).
FULL_FLEXION_FRAME = 24
#: Frame at which the arm is abducted furthest (elbow straight again).
FULL_ABDUCTION_FRAME = 48
LAST_FRAME = 48

ELBOW_FLEXION_DEG = 130.0
PRONATION_DEG = 70.0
#: The arm's abduction from hanging at FULL_ABDUCTION_FRAME: 13 degrees above horizontal.
FINAL_ARM_ABDUCTION_DEG = 103.0
#: The shoulder's abduction from the bind pose to there (73 degrees), split in scapulohumeral rhythm
#: 2:1: gleno-humeral two thirds, scapulo-thoracic one third = clavicle elevation at SC + scapular
#: upward rotation at ST in the ratio 8 : 22.
SHOULDER_ABDUCTION_DEG = FINAL_ARM_ABDUCTION_DEG - BIND_ABDUCTION_DEG
GH_ABDUCTION_DEG = SHOULDER_ABDUCTION_DEG * 2.0 / 3.0
SC_ELEVATION_DEG = SHOULDER_ABDUCTION_DEG / 3.0 * 8.0 / 30.0
ST_UPWARD_ROTATION_DEG = SHOULDER_ABDUCTION_DEG / 3.0 * 22.0 / 30.0


def _ease(u):
    """Cosine ease in/out on [0, 1] (zero velocity at both ends)."""
    u = np.clip(u, 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * u)


def joint_angles_at(frame: float) -> dict[str, float]:
    """Joint angles (degrees) of the sample motion at a (fractional) frame.

    frames 0 -> 24: elbow flexion 0 -> 130 with pronation 0 -> 70 (ease in/out);
    frames 24 -> 48: elbow and forearm back to 0 while the shoulder abducts 0 -> 73 from the bind
    pose (to 103 from hanging: GH 48.7, SC elevation 6.5, ST upward rotation 17.8). Constant
    outside [0, 48].
    """
    f = float(frame)
    bend = _ease(f / FULL_FLEXION_FRAME) if f <= FULL_FLEXION_FRAME else 1.0 - _ease(
        (f - FULL_FLEXION_FRAME) / (FULL_ABDUCTION_FRAME - FULL_FLEXION_FRAME)
    )
    raise_ = _ease((f - FULL_FLEXION_FRAME) / (FULL_ABDUCTION_FRAME - FULL_FLEXION_FRAME))
    return {
        "elbow_flexion": ELBOW_FLEXION_DEG * float(bend),
        "pronation": PRONATION_DEG * float(bend),
        "gh_abduction": GH_ABDUCTION_DEG * float(raise_),
        "sc_elevation": SC_ELEVATION_DEG * float(raise_),
        "st_upward_rotation": ST_UPWARD_ROTATION_DEG * float(raise_),
    }


def local_rotation_deltas(frame: float, mirror: float = 1.0) -> np.ndarray:
    """(J, 3, 3) rotations applied in each joint's own frame (row-vector) at a frame.

    mirror: 1 for the sample's left arm, -1 for a right arm with the sample's joint axes (its
    clavicle elevation, scapular rotation and pronation turn the other way about the same axes).
    """
    a = joint_angles_at(frame)
    d = np.stack([np.eye(3)] * len(JOINTS))
    d[_J["SC"]] = axis_rotation(2, mirror * a["sc_elevation"])
    d[_J["ST"]] = axis_rotation(2, mirror * a["st_upward_rotation"])
    d[_J["GH"]] = axis_rotation(2, a["gh_abduction"])
    d[_J["UH"]] = axis_rotation(0, a["elbow_flexion"])
    d[_J["UR"]] = axis_rotation(1, mirror * a["pronation"])
    return d


def local_transforms_at(frame: float) -> np.ndarray:
    """(J, 4, 4) float64 joint-local transforms at a (fractional) frame, row-vector convention.

    local = [delta rotation in the joint's own frame] then the rest local transform; the
    translations never change. ``local_transforms_at(0)`` is ``rest_local_transforms()`` exactly.
    """
    rest = rest_local_transforms()
    d = local_rotation_deltas(frame)
    out = rest.copy()
    out[:, :3, :3] = d @ rest[:, :3, :3]
    return out


def world_transforms(local: np.ndarray) -> np.ndarray:
    """(J, 4, 4) skeleton-space transforms from (J, 4, 4) local ones (world = local @ parent's)."""
    world = np.array(local, dtype=np.float64, copy=True)
    for j, p in enumerate(PARENTS):
        if p >= 0:
            world[j] = local[j] @ world[p]
    return world


def animation(first: int = FIRST_FRAME, last: int = LAST_FRAME):
    """The sample motion sampled at every whole frame.

    Returns
    -------
    times        : (F,) float64 time codes (frames; ``FPS`` per second), first..last inclusive
                   (49 frames by default).
    rotations    : (F, J, 4) float64 joint-local rotations as quaternions (w, x, y, z).
    translations : (F, J, 3) float64 joint-local translations (constant: the rest ones).
    Scales are 1. Frame 0 is the bind pose exactly.
    """
    times = np.arange(first, last + 1, dtype=np.float64)
    local = np.stack([local_transforms_at(t) for t in times])
    rotations = matrix_to_quat(local[:, :, :3, :3])
    translations = local[:, :, 3, :3].copy()
    return times, rotations, translations
