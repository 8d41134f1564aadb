"""Holding a muscle's rest volume: the scale of its radii that restores it, per frame.

The paper's rules (muscles.deform_*) keep only the paper's approximate volumes; for summed
fields of chains and meshes the true volume drifts (blends between primitives change with
shape). ``hold_volume`` solves, per muscle and frame, for the scale s of the radii (ellipsoid:
b and c) that gives the rest volume back; s = 1 is the paper's rule.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .lattice_volume import LATTICE_REACH, LatticeVolume
from .meshes import closed_mesh_volume
from .muscles import ChainShape, EllipsoidShape, MuscleShape, TriangleMeshShape
from .polygonize import polygonize
from .preview import PreviewMesh, move_preview, preview_volume
from .tolerances import VOLUME_MAX_EVALUATIONS, VOLUME_RTOL

__all__ = ["HOLD_METHODS", "VolumeHold", "hold_volume"]


@dataclass(eq=False)
class VolumeHold:
    """Result of hold_volume.

    shape : the corrected shape, shape_now.scaled(scale).   points : (v, 3) the preview moved
    onto it (None: hold_volume(with_points=False), but for the "preview" measure).   volume : its volume as measured by ``method``.   scale : s (1 = the paper's rule).
    paper_volume : that measure under the paper's rule alone (s = 1).   evaluations : volumes
    measured.   converged : |volume / preview.rest_volume - 1| <= rtol.   method : the measure.
    """

    shape: MuscleShape
    points: np.ndarray | None
    volume: float
    scale: float
    paper_volume: float
    evaluations: int
    converged: bool
    method: str


#: Volume ~ s^p under a scale s of the radii, for the first secant step: a chain's
#: cross-section ~ r^2; a sheet's thickness ~ r.
_VOLUME_EXPONENT = {ChainShape: 2.0, TriangleMeshShape: 1.0}

#: Volume measures of hold_volume.
HOLD_METHODS = ("lattice", "polygonize", "preview")


def hold_volume(
    preview: PreviewMesh,
    rest_shape: MuscleShape,
    shape_now: MuscleShape,
    *,
    method: str = "lattice",
    rtol: float = VOLUME_RTOL,
    max_evaluations: int = VOLUME_MAX_EVALUATIONS,
    with_points: bool = True,
) -> VolumeHold:
    """Scale the sizes of shape_now (the paper's rule) so the muscle keeps its rest volume.

    Solves V(s) = V_rest for the scale s of the radii (ellipsoid: b and c), V the volume of
    shape_now.scaled(s) measured by ``method``, V_rest the same measure of the rest shape:

    ``"lattice"`` (default)
        LatticeVolume at preview.lattice_spacing (lattice_spacing(): 1.7 cells across the
        thinnest radius): the polyhedron through the surface's crossings of the world
        lattice's edges (marching tetrahedra). Built once per call, so each V(s) costs a re-sum
        of the field over cached distances and a cut of the cells at the surface: 1 to 3 ms on
        the sample's muscles, where one polygonize costs 10 to 20 ms. Its volume RATIOS agree
        with a 10-cells-per-radius reference within 0.41 % on the sample's chains and sheets
        (poses over the animation, radii scaled 0.93 to 1.07); held by it, every muscle's true
        volume (polygonized at 6 cells per radius) stays within 0.3 % of rest over the
        sample animation.
    ``"polygonize"``
        closed_mesh_volume(polygonize(shape, spacing=preview.spacing)): the true volume at the
        preview's grid spacing, on the world lattice so V(s) is continuous. Robust to any pose:
        bending the design's chain 30 to 130 degrees, it holds the true volume (measured at
        120) within 0.05 %, where "preview" is off by up to 2.8 %.
    ``"preview"``
        mesh_volume of the preview moved onto the shape (move_preview). About 2x cheaper than
        polygonize, and good for stretch (true volume within 0.25 % from 0.7x to 1.3x), but its
        constant topology folds on the inside of a bend and spans the outside with long chords.

    Reported volumes (``volume``, ``paper_volume``) are preview.rest_volume times the measured
    ratio V / V_rest, so every method reports on one scale (the rest preview's volume) and the
    bind pose reports exactly the rest volume.

    An ellipsoid's iso-surface is exactly the ellipsoid, so its scale is analytic,
    s = sqrt((a b c)_rest / (a b c)_now) (1 after the paper's rule); "lattice" reports its
    analytic volume ratio, the other methods measure it once for the report (measuring it would
    only add the measure's own error).

    For chains and meshes the root is found by the secant method on x = log s,
    g(x) = log V - log V_rest, starting at s = 1 (the paper's rule) with a first step from
    V ~ s^p (p = _VOLUME_EXPONENT). V grows with s (every term of the field does), so the signs
    of g seen so far bracket the root, and a step leaving the bracket is replaced by its
    midpoint. Stops when |V / V_rest - 1| <= rtol, or
    after ``max_evaluations`` measures (then returns the best s seen, with converged False).

    Parameters
    ----------
    preview : make_preview(rest_shape).   rest_shape : the rest shape.
    shape_now : the deformed shape from the paper's rule (muscles.deform_*).
    with_points : False leaves the preview unmoved unless the measure moves it ("preview"):
        VolumeHold.points None, a hold for the skin alone.
    """
    if method not in HOLD_METHODS:
        raise ValueError(f"unknown volume method {method!r}; expected one of {HOLD_METHODS}")
    if max_evaluations < 1:
        raise ValueError(f"max_evaluations must be >= 1, got {max_evaluations}")
    tolerance = np.log1p(rtol)

    if isinstance(shape_now, EllipsoidShape):
        x = 0.5 * np.log(np.prod(rest_shape.axes) / np.prod(shape_now.axes))
        if abs(x) <= tolerance:
            x = 0.0  # the paper's rule already holds it (up to rounding)
        shape = shape_now.scaled(float(np.exp(x)))
        points = move_preview(preview, rest_shape, shape) if with_points or method == "preview" else None
        if method == "lattice":
            rest_abc = float(np.prod(rest_shape.axes))
            volume = preview.rest_volume * float(np.prod(shape.axes)) / rest_abc
            paper_volume = preview.rest_volume * float(np.prod(shape_now.axes)) / rest_abc
            return VolumeHold(
                shape, points, volume, float(np.exp(x)), paper_volume, 0, True, method
            )
        volume = preview.rest_volume * _measure(method, preview, rest_shape, shape)[1]
        paper_volume = volume
        if x != 0.0:
            paper_volume = preview.rest_volume * _measure(method, preview, rest_shape, shape_now)[1]
        evaluations = 1 if x == 0.0 else 2
        return VolumeHold(
            shape, points, volume, float(np.exp(x)), paper_volume, evaluations, True, method
        )

    lattice = None

    def evaluate(x):
        nonlocal lattice
        s = float(np.exp(x))
        if method == "lattice":
            if lattice is None or s > lattice.reach:
                lattice = LatticeVolume(
                    shape_now, preview.lattice_spacing, max(LATTICE_REACH, LATTICE_REACH * s)
                )
            ratio = lattice.volume(s) / preview.lattice_volume
            return None, None, ratio
        shape = shape_now.scaled(s)
        points, ratio = _measure(method, preview, rest_shape, shape)
        return shape, points, ratio

    exponent = preview.volume_exponent if method == "lattice" else np.nan
    if not np.isfinite(exponent) or exponent <= 0.0:
        exponent = _VOLUME_EXPONENT[type(shape_now)]

    low, high = -np.inf, np.inf  # g < 0 at low, g > 0 at high
    x_prev = g_prev = None
    x = 0.0
    best = None
    for evaluations in range(1, max_evaluations + 1):
        shape, points, ratio = evaluate(x)
        g = np.log(ratio) if ratio > 0.0 else -np.inf  # empty: s far too small
        if evaluations == 1:
            paper_ratio = ratio
        if best is None or abs(g) < abs(best[4]):
            best = (shape, points, ratio, x, g)
        if abs(g) <= tolerance:
            break
        if g < 0.0:
            low = max(low, x)
        else:
            high = min(high, x)
        if not np.isfinite(g):
            step = np.log(2.0)
        elif x_prev is not None and np.isfinite(g_prev) and (g - g_prev) / (x - x_prev) > 0.0:
            step = -g * (x - x_prev) / (g - g_prev)
        else:
            step = -g / exponent
        x_prev, g_prev, x = x, g, x + step
        if not low < x < high and np.isfinite(low) and np.isfinite(high):
            x = 0.5 * (low + high)
    shape, points, ratio, x, g = best
    if shape is None:
        shape = shape_now.scaled(float(np.exp(x))) if x != 0.0 else shape_now
    if points is None and with_points:
        points = move_preview(preview, rest_shape, shape)
    return VolumeHold(
        shape, points, preview.rest_volume * ratio, float(np.exp(x)),
        preview.rest_volume * paper_ratio, evaluations, bool(abs(g) <= tolerance), method,
    )


def _measure(method, preview, rest_shape, shape):
    """(moved preview points or None, volume / rest volume) of ``shape`` by a mesh method;
    preview.rest_volume is also the polygonized rest volume at the preview's spacing."""
    if method == "preview":
        points, volume = preview_volume(preview, rest_shape, shape)
        return points, volume / preview.rest_volume
    return None, closed_mesh_volume(*polygonize(shape, spacing=preview.spacing)) / preview.rest_volume
