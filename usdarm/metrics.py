"""Measurements of a deformed skin: what "better than plain skinning" means, in numbers.

Used by the tests (invariants), by tools/skin_report.py and by the notes:
closed-volume ratio to rest, edge stretch and squash ratios, and the bulge of
the biceps side of the lower upper arm (mean distance from the humerus axis).
Plain arrays in, numbers out; the rig only supplies joint positions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kernels import meshes as kmeshes


def volume_ratio(rest_points: np.ndarray, points: np.ndarray, triangles: np.ndarray) -> float:
    """Closed-mesh volume of ``points`` over that of ``rest_points`` (same triangles (t, 3))."""
    return kmeshes.closed_mesh_volume(points, triangles) / kmeshes.closed_mesh_volume(rest_points, triangles)


def edge_ratios(rest_points: np.ndarray, points: np.ndarray, edges: np.ndarray) -> tuple[float, float]:
    """(largest stretch, largest squash) of edge lengths against rest, both >= 1 (squash = rest / now)."""
    ratio = kmeshes.edge_length_ratios(rest_points, points, edges)
    ratio = ratio[np.isfinite(ratio)]
    return float(ratio.max()), float(1.0 / max(ratio.min(), 1e-12))


def segment_distance(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n,) distance of points (n, 3) from the segment a-b."""
    ab = b - a
    t = np.clip(((x - a) @ ab) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(x - (a + t[:, None] * ab), axis=1)


def point_line_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n,) distance of points (n, 3) from the infinite line through a and b."""
    axis = (b - a) / np.linalg.norm(b - a)
    rel = points - a
    return np.linalg.norm(rel - np.outer(rel @ axis, axis), axis=1)


def front_of_upper_arm(rest_points: np.ndarray, gh: np.ndarray, uh: np.ndarray, anterior: np.ndarray,
                       *, max_radius: float, lower: float = 0.5, upper: float = 0.95) -> np.ndarray:
    """Indices of rest points on the biceps side of the lower upper arm.

    Points whose projection on GH->UH lies in [lower, upper] of its length, within
    ``max_radius`` of the axis (arm, not torso), and whose radial direction points
    within 60 degrees of ``anterior`` (the side the forearm folds toward).
    """
    axis = uh - gh
    length = np.linalg.norm(axis)
    axis = axis / length
    rel = rest_points - gh
    along = rel @ axis / length
    radial = rel - np.outer(rel @ axis, axis)
    radius = np.linalg.norm(radial, axis=1)
    front = anterior - (anterior @ axis) * axis
    front = front / np.linalg.norm(front)
    facing = (radial @ front) / np.maximum(radius, 1e-12)
    return np.flatnonzero((along >= lower) & (along <= upper) & (radius <= max_radius) & (facing >= 0.5))


@dataclass
class SkinFrameMetrics:
    volume_ratio: float
    max_stretch: float
    max_squash: float
    front_distance: float  # mean distance of the front-of-upper-arm points from the humerus axis
    finite: bool


def skin_frame_metrics(rest_points, points, triangles, edges, front_rows, gh_now, uh_now) -> SkinFrameMetrics:
    """All skin measurements of one frame (points in one space with the joint positions)."""
    finite = bool(np.all(np.isfinite(points)))
    stretch, squash = edge_ratios(rest_points, points, edges)
    return SkinFrameMetrics(
        volume_ratio=volume_ratio(rest_points, points, triangles),
        max_stretch=stretch,
        max_squash=squash,
        front_distance=float(point_line_distance(points[front_rows], gh_now, uh_now).mean()),
        finite=finite,
    )


@dataclass
class SheetSmoothness:
    """Dihedral angles (degrees) between adjacent faces of a sheet muscle's preview mesh, away
    from the sheet's rim: mean, 99th percentile and largest, over ``edges`` preview edges. A
    sheet that shows its control triangles has ridges and valleys along them (large angles on
    a few edges, a larger mean); a smooth one bends a little at every edge."""

    mean: float
    p99: float
    largest: float
    edges: int


def sheet_interior_faces(control_points, control_triangles, rest_points, faces, margin) -> np.ndarray:
    """(f,) bool: preview faces (f, 3) of rest points (v, 3) whose centroid lies farther than
    ``margin`` from every boundary edge of the control mesh (the sheet's rim, where the surface
    turns round its thickness, is not what smoothness is about)."""
    from .kernels.primitives import nearest_segment

    tris = np.asarray(control_triangles, dtype=np.int64)
    sides = np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1)
    unique, count = np.unique(sides, axis=0, return_counts=True)
    rim = unique[count == 1]
    points = np.asarray(control_points, dtype=np.float64)
    centroids = np.asarray(rest_points, dtype=np.float64)[np.asarray(faces)].mean(axis=1)
    _, _, d2 = nearest_segment(centroids, points[rim[:, 0]], points[rim[:, 1]])
    return np.sqrt(d2) > margin


def sheet_smoothness(points, faces, interior) -> SheetSmoothness:
    """SheetSmoothness of a preview mesh (points (v, 3), faces (f, 3)) over the edges between two
    ``interior`` faces (f,) bool (sheet_interior_faces, chosen at rest for every frame)."""
    pairs, angles = kmeshes.face_dihedral_angles(points, faces)
    angles = angles[np.asarray(interior)[pairs].all(axis=1)]
    return SheetSmoothness(float(angles.mean()), float(np.percentile(angles, 99)), float(angles.max()), len(angles))
