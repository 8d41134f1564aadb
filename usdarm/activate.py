"""`usdarm activate`: muscle activation curves from the skeleton's motion, as a layer over the input.

The model, its constants and their sources: usdarm/activate_model.py.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pxr import Sdf, UsdGeom

from . import tokens
from .errors import UsdArmError
from .files import atomic_output, check_output, new_layer_over, terminate_as_interrupt
from .flex import _role_joints
from .rig import Rig, layer_stack_paths, open_stage
from .activate_model import (
    DEFAULT_BODY_MASS, EXTENSION_STRENGTH, EXTENSOR_NAMES, FLEXION_STRENGTH, FLEXOR_NAMES,
    FOREARM_HAND_COM_FRACTION, FOREARM_HAND_GYRATION_FRACTION, FOREARM_HAND_MASS_FRACTION, GRAVITY,
)



@dataclass
class ActivationCurves:
    """times (F,) time codes; torque (F,) N m (flexion positive); curves {muscle path: (F,)}."""

    times: np.ndarray
    torque: np.ndarray
    curves: dict


def _muscle_group(name: str) -> str:
    name = name.lower()
    if name.startswith(FLEXOR_NAMES):
        return "flexor"
    if name.startswith(EXTENSOR_NAMES):
        return "extensor"
    return ""


def activation_curves(rig: Rig, *, body_mass: float = DEFAULT_BODY_MASS, hand_load: float = 0.0,
                      flexion_strength: float = FLEXION_STRENGTH,
                      extension_strength: float = EXTENSION_STRENGTH) -> ActivationCurves:
    """The model's elbow torque and each elbow muscle's activation at the rig's time codes."""
    g, u, r = _role_joints(rig)
    stage = rig.stage
    meters = UsdGeom.GetStageMetersPerUnit(stage)
    seconds = 1.0 / stage.GetTimeCodesPerSecond()
    up = np.array([0.0, 0.0, 1.0]) if UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z else np.array([0.0, 1.0, 0.0])
    up = up @ np.linalg.inv(rig.skel_to_root)[:3, :3]  # into skeleton space (the skeleton's own rotation)
    gravity = -GRAVITY * up / np.linalg.norm(up)
    times = np.array(rig.time_codes(), dtype=np.float64)
    flexors = [m for m in rig.muscles if _muscle_group(m.spec.name) == "flexor"]
    extensors = [m for m in rig.muscles if _muscle_group(m.spec.name) == "extensor"]
    if not flexors and not extensors:
        raise UsdArmError(str(rig.skel_root.GetPath()), "", "has no elbow muscles (biceps, brachialis, brachioradialis, "
                          "triceps) to activate", file=rig.file)
    bind = rig.bind_transforms[:, 3, :3]
    humerus = bind[u] - bind[g]
    reference = flexors[0] if flexors else extensors[0]
    centre = 0.5 * (reference.spec.origin_point + reference.spec.insertion_point)
    side = centre - bind[g]
    side -= (side @ humerus) / (humerus @ humerus) * humerus
    if not flexors:
        side = -side  # the biceps sits opposite the triceps

    elbow, com, wrist, axes, angles = [], [], [], [], []
    for t in times:
        joints = rig.joint_skel_transforms(float(t))[:, 3, :3] * meters
        rotation = rig.skinning_transforms(float(t))[g][:3, :3]
        h, front = humerus @ rotation, side @ rotation
        n = np.cross(h, front)
        n /= np.linalg.norm(n)
        f = joints[r] - joints[u]
        elbow.append(joints[u])
        wrist.append(joints[r])
        com.append(joints[u] + FOREARM_HAND_COM_FRACTION * f)
        axes.append(n)
        # the forearm's angle in the flexion plane (about n), for its angular acceleration
        e1 = h / np.linalg.norm(h)
        angles.append(np.arctan2(np.cross(e1, f) @ n, e1 @ f))
    elbow, com, wrist, axes = map(np.array, (elbow, com, wrist, axes))
    angles = np.unwrap(np.array(angles))
    if len(times) >= 3:
        accel = np.gradient(np.gradient(com, times * seconds, axis=0), times * seconds, axis=0)
        alpha = np.gradient(np.gradient(angles, times * seconds), times * seconds)
    else:
        accel, alpha = np.zeros_like(com), np.zeros(len(times))
    mass = FOREARM_HAND_MASS_FRACTION * body_mass
    length = np.linalg.norm(wrist - elbow, axis=1)
    inertia = mass * (FOREARM_HAND_GYRATION_FRACTION * length) ** 2
    torque = inertia * alpha + np.einsum("ij,ij->i", np.cross(com - elbow, mass * (accel - gravity)), axes)
    if hand_load:
        wrist_accel = (np.gradient(np.gradient(wrist, times * seconds, axis=0), times * seconds, axis=0)
                       if len(times) >= 3 else np.zeros_like(wrist))
        torque += np.einsum("ij,ij->i", np.cross(wrist - elbow, hand_load * (wrist_accel - gravity)), axes)
    flexion = np.clip(torque / flexion_strength, 0.0, 1.0)
    extension = np.clip(-torque / extension_strength, 0.0, 1.0)
    curves = {m.spec.path: flexion for m in flexors}
    curves.update({m.spec.path: extension for m in extensors})
    return ActivationCurves(times=times, torque=torque, curves=curves)


@terminate_as_interrupt
def activate_file(input_path: Path, output_path: Path, **model) -> ActivationCurves:
    """``usdarm activate``: a layer over the input with arm:activation samples on the elbow muscles."""
    stage = open_stage(input_path)
    inputs = layer_stack_paths(stage)
    check_output(output_path, inputs)  # fail before the work, not after
    result = activation_curves(Rig(stage, file=str(input_path)), **model)
    with atomic_output(output_path, inputs=inputs) as tmp:
        layer = new_layer_over(stage, tmp, final_path=output_path,
                               comment="usdarm activate: elbow muscle activations from the motion")
        with Sdf.ChangeBlock():
            for path, values in result.curves.items():
                prim = layer.GetPrimAtPath(path) or Sdf.CreatePrimInLayer(layer, path)
                prim.specifier = Sdf.SpecifierOver
                attr = Sdf.AttributeSpec(prim, tokens.ACTIVATION, Sdf.ValueTypeNames.Float)
                for t, v in zip(result.times, values):
                    layer.SetTimeSample(attr.path, float(t), float(v))
        layer.Save()
    return result
