"""An active muscle's belly: shortened along its line of action, thickened by the paper's rule.

contract(shape, origin, insertion, shortening) -> shape of the same kind

The muscle's origin o and insertion i stay where the joints put them; the belly shortens
along the unit direction u = (i - o) / |i - o| by the fraction ``shortening`` (activation
times arm:maxShortening) about its own centre c, and the tendons between the belly and the
attachments take the difference (they are not modelled: the field has no tendon term):

    ellipsoid: a' = a (1 - k), b' = b / sqrt(1 - k), c' = c / sqrt(1 - k)    (a b c kept)
    chain, sheet: p' = p - k ((p - c) . u) u  for every control point, c = the mean of the
        control points; then the paper's size rules on the moved points (chains r' = r
        sqrt(l / l'), sheets r' = r S / S'), as for any other change of length

so the paper's rule keeps the volume approximately; the true-volume hold (volume_hold.py)
then restores it exactly, as it does for joint motion. shortening 0 returns the shape itself.
Pure numpy, no ``pxr``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .muscles import ChainShape, EllipsoidShape, MuscleShape, TriangleMeshShape, deform_chain, deform_mesh


def contract(shape: MuscleShape, origin: np.ndarray, insertion: np.ndarray, shortening: float) -> MuscleShape:
    """``shape`` (a deformed muscle, any kind) with its belly shortened by ``shortening`` in [0, 1).

    origin, insertion : (3,) the attachments where the joints put them now (same space as the
        shape); they give the direction of shortening (an ellipsoid's a axis is already along it).
    """
    k = float(shortening)
    if not 0.0 <= k < 1.0:
        raise ValueError(f"shortening must lie in [0, 1), got {k}")
    if k == 0.0:
        return shape
    if isinstance(shape, EllipsoidShape):
        thicken = 1.0 / np.sqrt(1.0 - k)
        return replace(shape, axes=shape.axes * np.array([1.0 - k, thicken, thicken]))
    axis = np.asarray(insertion, dtype=np.float64) - np.asarray(origin, dtype=np.float64)
    length = float(np.linalg.norm(axis))
    if not length > 0.0:
        return shape  # attachments coincide: no line of action to shorten along
    u = axis / length
    centre = shape.points.mean(axis=0)
    points = shape.points - k * ((shape.points - centre) @ u)[:, None] * u
    if isinstance(shape, ChainShape):
        # the theta references turn with each segment by the minimal rotation (deform_chain)
        return deform_chain(shape, points)
    if isinstance(shape, TriangleMeshShape):
        return deform_mesh(shape, points)
    raise TypeError(f"not a muscle shape: {type(shape).__name__}")

