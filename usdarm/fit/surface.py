"""A triangle skin for ray casts and signed distances, and the small vector helpers of the fit."""

from __future__ import annotations

import numpy as np

from ..kernels import meshes as kmeshes


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _perp(v, axis):
    return _unit(v - (v @ axis) * axis)


class SkinSurface:
    """A triangle skin for ray casts and signed distances (closest point, sign by the normal there)."""

    def __init__(self, points: np.ndarray, triangles: np.ndarray):
        import trimesh

        self.points = np.asarray(points, dtype=np.float64)
        tris = np.asarray(triangles, dtype=np.int64)
        if kmeshes.closed_mesh_volume(self.points, tris) < 0:
            tris = tris[:, ::-1]
        self.triangles = tris
        self.mesh = trimesh.Trimesh(self.points, tris, process=False)
        self.vertex_normals = kmeshes.vertex_normals(self.points, tris)
        corners = self.points[tris]
        self._a = corners[:, 0]
        self._e1 = corners[:, 1] - corners[:, 0]
        self._e2 = corners[:, 2] - corners[:, 0]
        self._centroid = corners.mean(axis=1)
        self._reach = np.linalg.norm(corners - self._centroid[:, None], axis=2).max(axis=1)

    def signed_distance(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(sd (n,) negative inside, closest points (n, 3), outward normals there (n, 3))."""
        import trimesh

        x = np.asarray(x, dtype=np.float64).reshape(-1, 3)
        closest, dist, tri = trimesh.proximity.closest_point(self.mesh, x)
        bary = trimesh.triangles.points_to_barycentric(self.points[self.triangles[tri]], closest)
        normal = (self.vertex_normals[self.triangles[tri]] * bary[:, :, None]).sum(axis=1)
        normal = _unit(normal)
        sign = np.where(((x - closest) * normal).sum(axis=1) >= 0.0, 1.0, -1.0)
        return sign * dist, closest, normal

    def first_hit(self, origin: np.ndarray, directions: np.ndarray, max_length: float) -> np.ndarray:
        """(k,) distance to the first surface crossing along each unit direction from one origin
        (Moller-Trumbore over the triangles within reach); nan where there is none."""
        near = np.linalg.norm(self._centroid - origin, axis=1) <= max_length + self._reach
        a, e1, e2 = self._a[near], self._e1[near], self._e2[near]
        out = np.full(len(directions), np.nan)
        if not len(a):
            return out
        for k, d in enumerate(directions):
            p = np.cross(d, e2)
            det = (e1 * p).sum(axis=1)
            ok = np.abs(det) > 1e-14
            inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
            s = origin - a
            u = (s * p).sum(axis=1) * inv
            q = np.cross(s, e1)
            v = (q @ d) * inv
            t = (e2 * q).sum(axis=1) * inv
            hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9) & (t <= max_length)
            if hit.any():
                out[k] = t[hit].min()
        return out
