"""True volumes of muscles, preview meshes and volume holding (DESIGN.md §3).

The volume of a muscle is the volume inside its iso-surface f = T. The paper's rules
(muscles.deform_*) keep only the paper's approximate volumes; for summed fields of chains and
meshes the true volume drifts (blends between primitives change with shape). Here:

``polygonize``   closed manifold triangle mesh of f = T (marching cubes on the world lattice,
                 vertices snapped onto the exact surface by Newton steps).
``mesh_volume``  signed divergence-theorem volume of a closed mesh.
``true_volume``  polygonize + mesh_volume on a fine grid, for measurement.
``make_preview`` / ``move_preview``  a constant-topology preview mesh: rest vertices are
                 parameterized once on the rest shape, then reconstructed on each deformed shape
                 and projected onto f = T.
``hold_volume``  per muscle and frame, the scale s of the radii (ellipsoid: b and c) that keeps
                 the rest volume; s = 1 is the paper's rule.

Accuracy of polygonize + mesh_volume on the analytic ellipsoid (a, b, c) = (2, 1, 0.7), rotated,
Wyvill, T = 0.5 (tests/test_kernels_volume.py): -0.63 % at resolution 32, -0.28 % at 48,
-0.16 % at 64, -0.044 % at 120. A polyhedron with its vertices on a convex surface lies inside
it, so this chord error, O(h^2), is an underestimate; without the vertex snap, marching cubes'
linear interpolation of the nonlinear field adds about as much again (-0.87 % at 32).
Volume RATIOS at one spacing (what hold_volume uses) are better still: the design's ellipsoid
under the paper's rule measures within 0.07 % of exact at 120.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from skimage.measure import marching_cubes

from .meshes import closed_mesh_volume
from .muscles import ChainShape, EllipsoidShape, MuscleShape, TriangleMeshShape
from .parameterize import parameterize, project_to_level, reconstruct
from .tolerances import MERGE_REL, VOLUME_MAX_EVALUATIONS, VOLUME_RTOL

__all__ = [
    "POLYGONIZE_RESOLUTION",
    "PREVIEW_RESOLUTION",
    "TRUE_VOLUME_RESOLUTION",
    "PreviewMesh",
    "VolumeHold",
    "HOLD_METHODS",
    "hold_volume",
    "make_preview",
    "mesh_volume",
    "move_preview",
    "grid_spacing",
    "polygonize",
    "preview_volume",
    "true_volume",
]

#: Grid cells along the longest side of the solid's bounding box, per use.
POLYGONIZE_RESOLUTION = 64
TRUE_VOLUME_RESOLUTION = 120
PREVIEW_RESOLUTION = 40

#: Empty grid cells around the solid's bounding box, so the field is below T on the grid's
#: border and marching cubes closes every surface.
_PAD_CELLS = 2

#: Newton iterations that snap marching-cubes vertices onto f = T (they start within a cell).
_SNAP_ITERATIONS = 6


def grid_spacing(shape: MuscleShape, resolution: int = POLYGONIZE_RESOLUTION) -> float:
    """Cell size (stage units) that puts ``resolution`` cells along the longest side of the box
    holding the solid f >= T (shape.bounds(T))."""
    box = shape.bounds(shape.threshold)
    return float(np.max(box[1] - box[0])) / int(resolution)


def polygonize(
    shape: MuscleShape,
    resolution: int = POLYGONIZE_RESOLUTION,
    *,
    spacing: float | None = None,
    snap: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Closed, manifold, outward-oriented triangle mesh of the iso-surface f = T.

    The grid has cubic cells of size ``spacing`` (default grid_spacing(shape, resolution)) on the
    world lattice (integer multiples of the spacing), covering shape.bounds(T) (a box guaranteed
    to hold the solid) plus _PAD_CELLS on every side. On a fixed lattice the mesh, and its
    volume, change continuously with the shape, which hold_volume's root finding relies on.
    Marching cubes (Lewiner, skimage) gives the surface; duplicate vertices are merged and the
    degenerate faces this leaves are dropped, so every edge is shared by exactly two faces. With
    ``snap`` the vertices are then moved onto the exact surface by Newton steps
    (project_to_level).

    Returns
    -------
    verts : (v, 3) float64 stage units.   faces : (f, 3) int64, counter-clockwise seen from
    outside (positive mesh_volume). Empty arrays when the solid is empty.
    """
    threshold = shape.threshold
    box = shape.bounds(threshold)
    h = grid_spacing(shape, resolution) if spacing is None else float(spacing)
    if not h > 0.0:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    first = np.floor(box[0] / h) - _PAD_CELLS
    counts = (np.ceil(box[1] / h) + _PAD_CELLS - first).astype(int) + 1
    start = first * h
    axes = [start[i] + h * np.arange(counts[i]) for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    values = shape.field(grid).reshape(counts)
    if values.max() <= threshold:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    verts, faces, _, _ = marching_cubes(
        values, level=threshold, spacing=(h, h, h), gradient_direction="descent"
    )
    # skimage winds "descent" faces clockwise seen from the low side: reverse them to face out
    faces = faces[:, ::-1].astype(np.int64)
    verts, faces = _weld(verts.astype(np.float64) + start, faces, MERGE_REL * h)
    if snap:
        verts = project_to_level(shape, verts, threshold, _SNAP_ITERATIONS)
    return verts, faces


def _weld(verts, faces, tolerance):
    """Merge vertices closer than ``tolerance`` (on a lattice), drop faces that collapse and
    vertices no face uses; marching cubes emits duplicates where the field equals T on a grid
    point."""
    keys = np.round(verts / tolerance).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    faces = inverse.reshape(-1)[faces]
    verts = verts[first]
    a, b, c = faces.T
    faces = faces[(a != b) & (b != c) & (a != c)]
    used, faces = np.unique(faces, return_inverse=True)
    return verts[used], faces.reshape(-1, 3)


def mesh_volume(verts: np.ndarray, faces: np.ndarray) -> float:
    """Signed volume of a closed triangle mesh (divergence theorem), stage units cubed.

    verts (v, 3), faces (f, 3) int; positive for outward (counter-clockwise) orientation; 0 for
    no faces. The same computation as meshes.closed_mesh_volume, which it calls.
    """
    return closed_mesh_volume(verts, faces)


def true_volume(shape: MuscleShape, resolution: int = TRUE_VOLUME_RESOLUTION) -> float:
    """Volume inside f = T: mesh_volume of polygonize at ``resolution`` (stage units cubed;
    -0.044 % on the test ellipsoid at 120, module doc)."""
    return mesh_volume(*polygonize(shape, resolution))


# --------------------------------------------------------------------------------------------
# preview meshes


@dataclass(eq=False)
class PreviewMesh:
    """A muscle's constant-topology preview mesh, parameterized on its rest shape.

    faces : (f, 3) int64.   rest_points : (v, 3) on the rest iso-surface.
    element : (v,) int64 and coords : (v, 3), from parameterize(rest_shape, rest_points).
    spacing : the grid cell size it was polygonized with (stage units).
    rest_volume : mesh_volume(rest_points, faces), which is also the polygonized rest volume
        at that spacing.
    """

    faces: np.ndarray
    rest_points: np.ndarray
    element: np.ndarray
    coords: np.ndarray
    spacing: float
    rest_volume: float


def make_preview(rest_shape: MuscleShape, resolution: int = PREVIEW_RESOLUTION) -> PreviewMesh:
    """Polygonize the rest shape at ``resolution`` and parameterize its vertices on it."""
    spacing = grid_spacing(rest_shape, resolution)
    points, faces = polygonize(rest_shape, spacing=spacing)
    element, coords = parameterize(rest_shape, points)
    return PreviewMesh(faces, points, element, coords, spacing, mesh_volume(points, faces))


def move_preview(
    preview: PreviewMesh, rest_shape: MuscleShape, shape_now: MuscleShape
) -> np.ndarray:
    """Preview vertices (v, 3) on a deformed shape: reconstructed, then projected onto f = T."""
    points = reconstruct(rest_shape, shape_now, preview.element, preview.coords)
    return project_to_level(shape_now, points, shape_now.threshold)


def preview_volume(
    preview: PreviewMesh, rest_shape: MuscleShape, shape_now: MuscleShape
) -> tuple[np.ndarray, float]:
    """(moved preview vertices (v, 3), their mesh volume) on shape_now."""
    points = move_preview(preview, rest_shape, shape_now)
    return points, mesh_volume(points, preview.faces)


@dataclass(eq=False)
class VolumeHold:
    """Result of hold_volume.

    shape : the corrected shape, shape_now.scaled(scale).   points : (v, 3) the preview moved
    onto it.   volume : its volume as measured by ``method``.   scale : s (1 = the paper's rule).
    paper_volume : that measure under the paper's rule alone (s = 1).   evaluations : volumes
    measured.   converged : |volume / preview.rest_volume - 1| <= rtol.   method : the measure.
    """

    shape: MuscleShape
    points: np.ndarray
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
HOLD_METHODS = ("polygonize", "preview")


def hold_volume(
    preview: PreviewMesh,
    rest_shape: MuscleShape,
    shape_now: MuscleShape,
    *,
    method: str = "polygonize",
    rtol: float = VOLUME_RTOL,
    max_evaluations: int = VOLUME_MAX_EVALUATIONS,
) -> VolumeHold:
    """Scale the sizes of shape_now (the paper's rule) so the muscle keeps its rest volume.

    Solves V(s) = preview.rest_volume for the scale s of the radii (ellipsoid: b and c), V the
    volume of shape_now.scaled(s) measured by ``method``:

    ``"polygonize"`` (default)
        mesh_volume(polygonize(shape, spacing=preview.spacing)): the true volume at the
        preview's grid spacing, on the world lattice so V(s) is continuous. Robust to any pose:
        bending the design's chain 30 to 130 degrees, it holds the true volume (measured at
        120) within 0.05 %, where "preview" is off by up to 2.8 %.
    ``"preview"``
        mesh_volume of the preview moved onto the shape (move_preview). About 2x cheaper, and
        good for stretch (true volume within 0.25 % from 0.7x to 1.3x), but its constant
        topology folds on the inside of a bend and spans the outside with long chords.

    An ellipsoid's iso-surface is exactly the ellipsoid, so its scale is analytic,
    s = sqrt((a b c)_rest / (a b c)_now) (1 after the paper's rule), and measured once only
    for the report; measuring it would only add the measure's own error.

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
    """
    if method not in HOLD_METHODS:
        raise ValueError(f"unknown volume method {method!r}; expected one of {HOLD_METHODS}")
    if max_evaluations < 1:
        raise ValueError(f"max_evaluations must be >= 1, got {max_evaluations}")
    log_target = np.log(preview.rest_volume)
    tolerance = np.log1p(rtol)

    def evaluate(x):
        shape = shape_now.scaled(float(np.exp(x)))
        if method == "preview":
            points, volume = preview_volume(preview, rest_shape, shape)
        else:
            points, volume = None, mesh_volume(*polygonize(shape, spacing=preview.spacing))
        g = np.log(volume) - log_target if volume > 0.0 else -np.inf  # empty: s far too small
        return shape, points, volume, g

    if isinstance(shape_now, EllipsoidShape):
        x = 0.5 * np.log(np.prod(rest_shape.axes) / np.prod(shape_now.axes))
        if abs(x) <= tolerance:
            x = 0.0  # the paper's rule already holds it (up to rounding)
        shape, points, volume, g = evaluate(x)
        if points is None:
            points = move_preview(preview, rest_shape, shape)
        paper_volume = volume if x == 0.0 else evaluate(0.0)[2]
        evaluations = 1 if x == 0.0 else 2
        return VolumeHold(
            shape, points, volume, float(np.exp(x)), paper_volume, evaluations, True, method
        )

    exponent = _VOLUME_EXPONENT[type(shape_now)]

    low, high = -np.inf, np.inf  # g < 0 at low, g > 0 at high
    x_prev = g_prev = None
    x = 0.0
    best = None
    for evaluations in range(1, max_evaluations + 1):
        shape, points, volume, g = evaluate(x)
        if evaluations == 1:
            paper_volume = volume
        if best is None or abs(g) < abs(best[4]):
            best = (shape, points, volume, x, g)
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
    shape, points, volume, x, g = best
    if points is None:
        points = move_preview(preview, rest_shape, shape)
    return VolumeHold(
        shape, points, volume, float(np.exp(x)), paper_volume, evaluations,
        bool(abs(g) <= tolerance), method,
    )
