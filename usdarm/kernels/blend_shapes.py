"""UsdSkel blend shapes as plain arrays: sub-shape weights (inbetweens) and their offsets.

A UsdSkelBlendShape holds offsets (m, 3) for its points (every point, or the sparse
``pointIndices`` (m,)), optional normalOffsets, and inbetween shapes at weights other than 0
and 1. UsdSkel (UsdSkelBlendShapeQuery) turns one blend-shape weight w into sub-shape weights:
the sub-shapes of a shape, sorted by weight, are the null shape (0), the inbetweens and the
primary shape (1); w falls between two neighbours (or beyond the ends, extrapolating from the
two nearest) and each gets its linear share, (1 - alpha) and alpha, except the null shape and
shares within 1e-6 of nothing. A shape without inbetweens takes w as is. The sub-shapes'
offsets times their weights are added to the rest points before skinning; normal offsets
likewise to the rest normals, which are then renormalized. No ``pxr`` here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["BlendShape", "apply_blend_shapes", "sub_shape_weights"]

#: UsdSkel's blend-shape epsilon: inbetweens within this of weight 0 or 1 are ignored, shares
#: within it of 0 (or 1) are dropped (or kept whole), and a sub-shape weight within it of 0 adds
#: nothing.
SHAPE_EPS = 1e-6
#: GfVec3f::Normalize divides by max(length, this).
_MIN_VECTOR_LENGTH = 1e-10


@dataclass(frozen=True, eq=False)
class BlendShape:
    """One blend shape's sub-shapes, sorted by weight.

    point_indices: (m,) int64 indices of the points the offsets move, or None for every point.
    weights: (s,) float sub-shape weights, ascending, holding 0.0 (the null shape, at
        null_index) and 1.0 (the primary shape).
    offsets: per sub-shape (m, 3) float64 point offsets (None for the null shape, or empty).
    normal_offsets: per sub-shape (m, 3) float64 normal offsets, or None where not authored.
    """

    point_indices: np.ndarray | None
    weights: np.ndarray
    offsets: tuple
    normal_offsets: tuple
    null_index: int

    @classmethod
    def from_offsets(cls, offsets, *, point_indices=None, normal_offsets=None, inbetweens=()):
        """A shape from its primary offsets (m, 3) and inbetweens [(weight, offsets, normal offsets)].

        Inbetweens within SHAPE_EPS of weight 0 or 1 are dropped, as UsdSkel drops them.
        """
        subs = [(0.0, None, None), (1.0, offsets, normal_offsets)]
        for weight, sub_offsets, sub_normals in inbetweens:
            if abs(weight) < SHAPE_EPS or abs(weight - 1.0) < SHAPE_EPS:
                continue
            subs.append((float(weight), sub_offsets, sub_normals))
        subs.sort(key=lambda sub: sub[0])

        def array(value):
            return None if value is None or len(value) == 0 else np.asarray(value, dtype=np.float64).reshape(-1, 3)

        indices = None if point_indices is None or len(point_indices) == 0 else np.asarray(point_indices, np.int64)
        return cls(
            point_indices=indices,
            weights=np.array([sub[0] for sub in subs], dtype=np.float64),
            offsets=tuple(array(sub[1]) for sub in subs),
            normal_offsets=tuple(array(sub[2]) for sub in subs),
            null_index=[sub[1] is None and sub[0] == 0.0 for sub in subs].index(True),
        )


def sub_shape_weights(shape: BlendShape, weight: float) -> list[tuple[int, float]]:
    """[(sub-shape index, weight)] of one blend-shape weight, as UsdSkelBlendShapeQuery computes them."""
    weights = shape.weights
    w = float(weight)
    if len(weights) < 3:  # no inbetweens: the primary shape takes the weight as is
        return [(1 - shape.null_index, w)]
    above = int(np.searchsorted(weights, w, side="right"))  # std::upper_bound
    if above == len(weights):
        lower, upper = len(weights) - 2, len(weights) - 1
    elif above > 0:
        lower, upper = above - 1, above
    else:
        lower, upper = 0, 1
    delta = weights[upper] - weights[lower]
    if not delta > SHAPE_EPS:
        return []
    alpha = (w - weights[lower]) / delta
    shares = []
    if lower != shape.null_index and not abs(alpha - 1.0) < SHAPE_EPS:
        shares.append((lower, 1.0 - alpha))
    if upper != shape.null_index and not abs(alpha) < SHAPE_EPS:
        shares.append((upper, alpha))
    return shares


def _check_indices(shape: BlendShape, offsets: np.ndarray, n: int, which: str) -> None:
    if shape.point_indices is None:
        if len(offsets) != n:
            raise ValueError(f"{which}: {len(offsets)} offsets for {n} points (no pointIndices)")
        return
    if len(offsets) != len(shape.point_indices):
        raise ValueError(f"{which}: {len(offsets)} offsets for {len(shape.point_indices)} pointIndices")
    if len(shape.point_indices) and (shape.point_indices.min() < 0 or shape.point_indices.max() >= n):
        raise ValueError(f"{which}: pointIndices outside [0, {n})")


def apply_blend_shapes(values, shapes, weights, *, normals: bool = False) -> np.ndarray:
    """(n, 3) float64 rest points (or normals, normals=True) with the weighted shapes added.

    values: (n, 3) rest points (normals); shapes: BlendShapes in the prim's skel:blendShapes
    order; weights: (len(shapes),) blend-shape weights in that order. With normals=True the
    normalOffsets are added and every normal is renormalized (UsdSkel does so whenever normal
    offsets apply). A shape whose offsets do not fit raises ValueError.
    """
    result = np.array(values, dtype=np.float64).reshape(-1, 3)
    weights = np.asarray(weights, dtype=np.float64).reshape(-1)
    if len(weights) != len(shapes):
        raise ValueError(f"{len(weights)} blend-shape weights for {len(shapes)} blend shapes")
    n = len(result)
    for s, shape in enumerate(shapes):
        for sub, w in sub_shape_weights(shape, weights[s]):
            offsets = (shape.normal_offsets if normals else shape.offsets)[sub]
            if offsets is None or abs(w) < SHAPE_EPS:
                continue
            _check_indices(shape, offsets, n, f"blend shape {s}")
            if shape.point_indices is None:
                result += w * offsets
            else:
                np.add.at(result, shape.point_indices, w * offsets)
    if normals:
        length = np.linalg.norm(result, axis=1, keepdims=True)
        result /= np.maximum(length, _MIN_VECTOR_LENGTH)
    return result
