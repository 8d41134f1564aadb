"""A muscle's preview kept inside the skin: the muscle gives way where it meets the skin, its
volume held.

    contain(points (v, 3), faces (f, 3), skin_points (n, 3), skin_triangles (t, 3), volume, ...)
        -> (v, 3)

Skinning moves the skin and the muscles' attachments by different rules (the skin by its
weights, a muscle's control points by their attachment fraction), so at a deep bend a muscle can
lie partly outside the skin (a chain over the elbow cut off the forearm's far side, a triceps tip
past the rounded olecranon, a chain crossing the crease's contact surface). Here the skin is the
container: every preview vertex outside it (signed distance s > 0 to the skin,
surface_distance) needs a push of s + margin along the skin's inward direction at its closest
point. A push on its own would flatten a cross-section that lies wholly outside onto the skin,
so each vertex takes the largest need among the vertices within RINGS edge rings of it (the
direction with it), which carries a thin muscle's whole cross-section in, and the field is then
smoothed over the mesh (SMOOTHING Jacobi steps of the umbrella operator, every outside vertex
kept at least at its own need), so the muscle bends inward rather than kinks. The mesh is then
offset along its normals to enclose ``volume`` again (preview.match_volume), and the pass
repeats (ROUNDS in all) on what that offset carried out; a last clamp puts any vertex still
outside onto the skin. That last clamp takes volume the offset does not give back (the sample at
full flexion, the contact region's limit at 90: the brachioradialis and triceps previews 2.3 and
1.4 % under their volume, the deltoid at frame 44 4.1 %; MakeHuman's mean build 0.16 % at most): the push's reach carries the largest need with its
direction to vertices whose own way in is another (the far flank of a tip standing out), and
two rounds do not bring every vertex in.

Exactness: where no vertex lies outside the skin (a rest pose whose previews are inside, any
rigid motion of it) the input array itself is returned. The result depends on this frame's
skin and preview only. Plain arrays (numba, scipy's cKDTree through surface_distance); no USD.
"""

from __future__ import annotations

import numba
import numpy as np

from . import surface_distance as kdistance
from .meshes import closed_mesh_volume
from .preview import match_volume

#: A vertex takes the largest push among those within this many edge rings of it: the
#: preview's chains are about 5 cells across (preview.py: 2.5 cells across the thinnest
#: radius), so a cross-section lying wholly outside moves in whole.
RINGS = 6
#: Jacobi steps of the umbrella operator on the push, outside vertices held at their need.
SMOOTHING = 6
#: Push, offset to the volume, push again: this many pushes, then a last clamp onto the skin.
ROUNDS = 2


def adjacency(faces: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """CSR (ptr (n + 1,), neighbours) of a triangle mesh's vertices over its edges."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e = np.unique(np.sort(e, axis=1), axis=0)
    both = np.concatenate([e, e[:, ::-1]])
    order = np.lexsort((both[:, 1], both[:, 0]))
    both = both[order]
    ptr = np.zeros(n + 1, dtype=np.int64)
    np.add.at(ptr, both[:, 0] + 1, 1)
    return np.cumsum(ptr), np.ascontiguousarray(both[:, 1], dtype=np.int64)


@numba.njit(cache=True, nogil=True)
def _spread(need, direction, ptr, nbr, rings, smoothing):
    """(v, 3) push: each vertex the largest need within ``rings`` rings (with its direction),
    then ``smoothing`` umbrella steps, vertices with a need kept at least at it."""
    n = need.shape[0]
    best = need.copy()
    bdir = direction.copy()
    for _ in range(rings):
        nb = best.copy()
        nd = bdir.copy()
        for i in range(n):
            for s in range(ptr[i], ptr[i + 1]):
                j = nbr[s]
                if best[j] > nb[i]:
                    nb[i] = best[j]
                    nd[i] = bdir[j]
        best = nb
        bdir = nd
    push = np.empty((n, 3))
    for i in range(n):
        for k in range(3):
            push[i, k] = best[i] * bdir[i, k]
    for _ in range(smoothing):
        nxt = np.empty((n, 3))
        for i in range(n):
            c = ptr[i + 1] - ptr[i]
            for k in range(3):
                acc = 0.0
                for s in range(ptr[i], ptr[i + 1]):
                    acc += push[nbr[s], k]
                nxt[i, k] = 0.5 * push[i, k] + 0.5 * acc / max(c, 1)
            if need[i] > 0.0:
                along = nxt[i, 0] * direction[i, 0] + nxt[i, 1] * direction[i, 1] + nxt[i, 2] * direction[i, 2]
                if along < need[i]:
                    for k in range(3):
                        nxt[i, k] += (need[i] - along) * direction[i, k]
        push = nxt
    return push


def _needs(points, surface, margin):
    """(need (v,), inward unit direction (v, 3)) of the preview vertices outside the skin."""
    closest, signed = kdistance.closest_points(None, None, points, surface=surface)
    need = np.where(signed > 0.0, signed + margin, 0.0)
    direction = np.zeros_like(points)
    out = need > 0.0
    if out.any():
        d = closest[out] - points[out]
        length = np.linalg.norm(d, axis=1)
        ok = length > 0.0
        direction[np.flatnonzero(out)[ok]] = d[ok] / length[ok, None]
    return need, direction, closest, signed


def contain(points: np.ndarray, faces: np.ndarray, skin_points: np.ndarray, skin_triangles: np.ndarray,
            volume: float | None = None, *, margin: float = 0.0, rings: int = RINGS,
            smoothing: int = SMOOTHING, rounds: int = ROUNDS, surface: tuple | None = None,
            neighbours: tuple | None = None) -> np.ndarray:
    """Preview vertices (v, 3) moved inside the closed skin (skin_points (n, 3), skin_triangles
    (t, 3)), the mesh (faces (f, 3), outward winding) enclosing ``volume`` again (default: its
    volume as given); ``margin`` (stage units) the depth an outside vertex is pushed to;
    surface: surface_distance.prepare_surface(skin_points, skin_triangles), to share among
    muscles; neighbours: adjacency(faces, v), the preview's constant topology, to keep between
    frames. Returns ``points`` itself where no vertex lies outside (module doc)."""
    points = np.asarray(points, dtype=np.float64)
    faces = np.ascontiguousarray(faces, dtype=np.int64).reshape(-1, 3)
    if surface is None:
        surface = kdistance.prepare_surface(skin_points, skin_triangles)
    need, direction, closest, signed = _needs(points, surface, margin)
    if not (need > 0.0).any():
        return points
    if volume is None:
        volume = closed_mesh_volume(points, faces)
    ptr, nbr = neighbours if neighbours is not None else adjacency(faces, len(points))
    out = points.copy()
    for _ in range(rounds):
        out = out + _spread(need, direction, ptr, nbr, int(rings), int(smoothing))
        out = match_volume(out, faces, volume)
        need, direction, closest, signed = _needs(out, surface, margin)
        if not (need > 0.0).any():
            return out
    # what the offsets carried out again goes onto the skin; the volume that takes is not given
    # back (an offset would carry it out again): up to 4.1 % on the sample (its deltoid at frame 44)
    outside = signed > 0.0
    out[outside] = closest[outside]
    return out
