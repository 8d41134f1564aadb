"""The fatty tissue layer between the muscles and the skin: thickness at bind time, damping per frame.

    rest_thickness(skin_points, bound, surfaces)                 -> (n,) at bind time
    TissueLayer(points, edges, bound, radius_edges, thickness, stiffness_length)
        .smoothing -> (rows (r,), bound (b,), weights (r, b) CSR)  as skinning.displacement_smoothing
        .damp(move (r, 3)) -> (r, 3)                                 per frame

Thickness t (n,), stage units: each skin vertex's distance to the nearest muscle iso-surface
(0 where it is bound to no muscle: no muscle pushes it through tissue). Within the smoothing's
reach of the bound vertices, an unbound vertex of thickness 0 takes its nearest bound vertex's.

What a muscle pushes through the layer (the local displacement: skin minus skinning) is, per
vertex i of the smoothing's rows,

    averaged over a rest-space kernel (1 - (d / w_i)^2)^3 of width w_i = w_0 + SPREAD * t_i
        (w_0: the skin's own smoothing width; a load pressed through an elastic layer spreads
        over about the layer's thickness), then
    scaled by s_i = transmission(HALF_PASS * t_i / l), l the tissue's stiffness length
        (arm:tissueStiffnessLength: a layer l thick passes half the push),
    with s_i raised where the layer would be squeezed thinner than MIN_CLEARANCE of its rest
        thickness: the skin lags the full push u by (1 - s) |u|, the layer's thickness then
        t - (1 - s) |u| >= MIN_CLEARANCE t, so s >= 1 - (1 - MIN_CLEARANCE) t / |u|.

The transmission is that of a nearly incompressible elastic layer (fat and skin: Poisson's
ratio ~0.5, Fung, Biomechanics: Mechanical Properties of Living Tissues, 1993) bonded to the
muscle, its outer face free, pushed up from beneath by u(x) = U cos(k x): in plane strain its
displacement is the curl of a biharmonic stream function, and with u = (0, U cos kx) at the
bottom and no traction at the top the top moves by

    R(k t) U cos(k x),   R(T) = (cosh T + T sinh T) / (cosh(T)^2 + T^2),

whatever the layer's stiffness (a prescribed push through a free layer: the modulus cancels).
R(0) = 1, R ~ 1 - T^2 / 2 for a thin layer (it rides on the muscle nearly whole), R(HALF_PASS) =
1/2, and R ~ 2 T e^-T for a thick one. l is the thickness that halves a push of the bulge's
wavenumber k, l = HALF_PASS / k; `usdarm rig` takes k from the fitted biceps's belly.

Thick tissue: a smaller, broader bulge. t = 0 everywhere gives the kernel width w_0 and s = 1,
the skin's plain displacement smoothing (the Evaluator then does not build a layer at all, and
its result is today's bit for bit). Zero displacement stays zero: exact at rest and under rigid
motion. Pure numpy and scipy, no ``pxr``.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse
from scipy.spatial import cKDTree

from .skinning import kernel_weights
from .surface_distance import signed_distance

__all__ = ["HALF_PASS", "MIN_CLEARANCE", "SPREAD", "TissueLayer", "rest_thickness", "transmission"]

#: The layer may be squeezed to this fraction of its rest thickness and no thinner: fat is nearly
#: incompressible, so what a bulge presses out of one place goes sideways, not away.
MIN_CLEARANCE = 0.5
#: Kernel width added per unit of thickness: a push through an elastic layer spreads over about
#: the layer's thickness.
SPREAD = 1.0
#: k t at which the layer passes half of a push of wavenumber k: transmission(HALF_PASS) = 1/2.
HALF_PASS = 2.438911431286


def transmission(kt) -> np.ndarray:
    """R(k t) (same shape as ``kt`` >= 0), the fraction of a push of wavenumber k that an
    incompressible elastic layer t thick passes to its free face (module doc): 1 at 0, falling
    monotonically to 0."""
    T = np.asarray(kt, dtype=np.float64)
    with np.errstate(over="ignore", invalid="ignore"):
        # cosh T and T sinh T over cosh^2 T: for T beyond ~350 they overflow, where R is 0 anyway
        out = (np.cosh(T) + T * np.sinh(T)) / (np.cosh(T) ** 2 + T * T)
    return np.where(np.isfinite(out), out, 0.0)


def rest_thickness(skin_points: np.ndarray, bound: np.ndarray, surfaces, *, fat: float | None = None) -> np.ndarray:
    """(n,) float64 tissue thickness of every skin vertex at rest, stage units.

    skin_points : (n, 3) rest points (the muscles' space).
    bound       : (n,) bool, the vertices bound to a muscle (the others read 0).
    surfaces    : per muscle of the skin (points (p, 3), triangles (t, 3)), its closed rest
                  iso-surface (the preview mesh).
    fat         : optional, the subcutaneous fat's thickness (stage units, >= 0): no vertex reads more.
    Each bound vertex's distance to the nearest muscle surface, outside it (a vertex inside a
    muscle reads 0): the layer between the skin and the muscles, whichever muscle moves it. With
    ``fat``, the layer is the fat alone: where the muscle surfaces curve away from the skin (a
    belly's flanks and ends) the gap beyond the fat is the muscle and fascia the rig does not
    model, which carries a push as the muscle does, and a layer read thicker there would damp a
    bulge's flanks more than its crown (a thicker layer then gives a narrower bulge, not a broader one).
    """
    x = np.asarray(skin_points, dtype=np.float64)
    rows = np.flatnonzero(np.asarray(bound, dtype=bool))
    out = np.zeros(len(x))
    if rows.size == 0:
        return out
    nearest = np.full(rows.size, np.inf)
    for points, triangles in surfaces:
        if len(triangles):
            nearest = np.minimum(nearest, signed_distance(points, triangles, x[rows]))
    out[rows] = np.where(np.isfinite(nearest), np.maximum(nearest, 0.0), 0.0)
    if fat is not None:
        if not (np.isfinite(fat) and fat >= 0.0):
            raise ValueError(f"fat must be finite and >= 0, got {fat}")
        out = np.minimum(out, fat)
    return out


class TissueLayer:
    """The layer's rest-space smoothing (wider where thicker) and its per-vertex damping.

    points       : (n, 3) rest points.   edges : (e, 2) mesh edges (their median sets w_0).
    bound        : (b,) sorted vertices that carry a displacement (elsewhere it is 0).
    radius_edges : w_0 in median edge lengths.
    thickness    : (n,) rest tissue thickness t >= 0, stage units.
    stiffness_length : l > 0, stage units.
    movable      : optional (n,) bool, the vertices a muscle may move at all (primvars:arm:muscleEligibility
                   > 0 for some muscle): the layer spreads no displacement past them, so skin that no
                   muscle is eligible for (a full body's other side) stays skinning's exactly.
    """

    def __init__(self, points, edges, bound, radius_edges: float, thickness, stiffness_length: float,
                 movable=None):
        x = np.asarray(points, dtype=np.float64)
        bound = np.asarray(bound, dtype=np.int64)
        t = np.asarray(thickness, dtype=np.float64)
        if t.shape != (len(x),) or not np.all(np.isfinite(t)) or np.any(t < 0):
            raise ValueError("thickness needs one finite value >= 0 per point")
        if not (np.isfinite(stiffness_length) and stiffness_length > 0):
            raise ValueError(f"stiffness_length must be > 0, got {stiffness_length}")
        edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
        length = np.linalg.norm(x[edges[:, 0]] - x[edges[:, 1]], axis=1)
        w0 = radius_edges * float(np.median(length[length > 0])) if np.any(length > 0) else 0.0
        t = t.copy()
        if bound.size:
            # the layer goes on past the bound vertices: an unbound vertex of no thickness takes its
            # nearest bound one's (else the bulge's rim, under no tissue, would rise above its middle)
            reach = w0 + SPREAD * float(t.max())
            nearest, index = cKDTree(x[bound]).query(x, k=1, distance_upper_bound=np.nextafter(reach, np.inf))
            take = np.isfinite(nearest) & (t == 0.0)
            take[bound] = False
            t[take] = t[bound[index[take]]]
        width = w0 + SPREAD * t
        if bound.size == 0 or not w0 + SPREAD * float(t.max()) > 0.0:
            region, weights = bound, scipy.sparse.identity(len(bound), format="csr")
        else:
            inside = np.isfinite(nearest) & (nearest <= width)
            if movable is not None:
                inside &= np.asarray(movable, dtype=bool)
                inside[bound] = True
            region = np.flatnonzero(inside)
            weights = kernel_weights(x, bound, region, width[region])
        self.smoothing = (region, bound, weights)
        self.thickness = t[region]
        self.scale = transmission(HALF_PASS * self.thickness / float(stiffness_length))

    def damp(self, move: np.ndarray) -> np.ndarray:
        """(r, 3) the smoothed displacement of the smoothing's rows passed through the layer."""
        size = np.linalg.norm(move, axis=1)
        squeezed = np.divide((1.0 - MIN_CLEARANCE) * self.thickness, size,
                             out=np.full(len(size), np.inf), where=size > 0.0)
        scale = np.maximum(self.scale, 1.0 - squeezed)
        return move * scale[:, None]
