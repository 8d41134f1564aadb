"""Polygonizing a muscle's iso-surface f = T, and the true volume inside it (docs/DESIGN.md §3).

``polygonize``   closed manifold triangle mesh of f = T: marching cubes on the world lattice,
                 vertices snapped onto the exact surface by Newton steps.
``true_volume``  the volume (stage units cubed) of polygonize's mesh at a fine grid, for
                 measurement (meshes.closed_mesh_volume of the mesh).
``grid_spacing`` the cell size that puts a given number of cells along the solid's longest side.

Accuracy of polygonize + closed_mesh_volume on the analytic ellipsoid (a, b, c) = (2, 1, 0.7),
rotated, Wyvill, T = 0.5 (tests/kernels/test_polygonize.py): -0.63 % at resolution 32, -0.28 %
at 48, -0.16 % at 64, -0.044 % at 120. A polyhedron with its vertices on a convex surface lies
inside it, so this chord error, O(h^2), is an underestimate; without the vertex snap, marching
cubes' linear interpolation of the nonlinear field adds about as much again (-0.87 % at 32).
Volume RATIOS at one spacing are better still: the design's ellipsoid under the paper's rule
measures within 0.07 % of exact at 120.
"""

from __future__ import annotations

import numpy as np
from skimage.measure import marching_cubes

from .meshes import closed_mesh_volume
from .muscles import MuscleShape
from .parameterize import project_to_level
from .tolerances import MERGE_REL

__all__ = [
    "PAD_CELLS",
    "POLYGONIZE_RESOLUTION",
    "TRUE_VOLUME_RESOLUTION",
    "grid_spacing",
    "polygonize",
    "true_volume",
]

#: Grid cells along the longest side of the solid's bounding box, per use.
POLYGONIZE_RESOLUTION = 64
TRUE_VOLUME_RESOLUTION = 120

#: Empty grid cells around the solid's bounding box, so the field is below T on the grid's
#: border and marching cubes closes every surface (also the lattice volume's margin).
PAD_CELLS = 2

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
    to hold the solid) plus PAD_CELLS on every side. On a fixed lattice the mesh, and its
    volume, change continuously with the shape, which hold_volume's root finding relies on.
    Marching cubes (Lewiner, skimage) gives the surface; duplicate vertices are merged and the
    degenerate faces this leaves are dropped, so every edge is shared by exactly two faces. With
    ``snap`` the vertices are then moved onto the exact surface by Newton steps
    (project_to_level).

    Returns
    -------
    verts : (v, 3) float64 stage units.   faces : (f, 3) int64, counter-clockwise seen from
    outside (positive meshes.closed_mesh_volume). Empty arrays when the solid is empty.
    """
    threshold = shape.threshold
    box = shape.bounds(threshold)
    h = grid_spacing(shape, resolution) if spacing is None else float(spacing)
    if not h > 0.0:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    first = np.floor(box[0] / h) - PAD_CELLS
    counts = (np.ceil(box[1] / h) + PAD_CELLS - first).astype(int) + 1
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


def true_volume(shape: MuscleShape, resolution: int = TRUE_VOLUME_RESOLUTION) -> float:
    """Volume inside f = T (stage units cubed): the closed mesh volume of polygonize at
    ``resolution`` (-0.044 % on the test ellipsoid at 120, module doc)."""
    return closed_mesh_volume(*polygonize(shape, resolution))
