"""The global layer of a rig skin as UsdSkel computes it: blend shapes, then the prim's skinning method.

UsdSkel deforms a skinned prim in this order (UsdSkelBakeSkinning, UsdSkelImaging): the rest
points plus the weighted blend-shape offsets (weights from the skeleton's animation
``blendShapeWeights``, mapped by name onto the prim's ``skel:blendShapes``, inbetweens resolved
by kernels.blend_shapes), then ``geomBindTransform``, then linear blend or dual-quaternion
skinning as ``skel:skinningMethod`` asks. The muscles of usdarm add their local motion on top
of this global layer (evaluate.py).

read_blend_shapes and read_skinning_method read and check what the stage authors (UsdArmError
naming prim and attribute on bad input); GlobalSkinning evaluates one skin per frame.
"""

from __future__ import annotations

import numpy as np
from pxr import Usd, UsdSkel

from .errors import UsdArmError
from .kernels import blend_shapes as kblend
from .kernels import dual_quaternion as kdqs
from .kernels import skinning as kskinning

#: The skinning methods UsdSkel defines (skel:skinningMethod's allowed tokens).
SKINNING_METHODS = ("classicLinear", "dualQuaternion")


def read_skinning_method(prim: Usd.Prim, *, file: str | None = None) -> str:
    """The prim's skel:skinningMethod ("classicLinear" when unauthored)."""
    attr = UsdSkel.BindingAPI(prim).GetSkinningMethodAttr()
    method = str(attr.Get()) if attr and attr.HasAuthoredValue() else "classicLinear"
    if method not in SKINNING_METHODS:
        raise UsdArmError(str(prim.GetPath()), "skel:skinningMethod",
                          f"is {method!r}; UsdSkel allows {', '.join(SKINNING_METHODS)}", file=file)
    return method


def _vec3(value) -> np.ndarray:
    return np.zeros((0, 3)) if value is None else np.array(value, dtype=np.float64).reshape(-1, 3)


def read_blend_shapes(prim: Usd.Prim, n_points: int, *, file: str | None = None) -> tuple[list[str], list]:
    """(names, kernels.blend_shapes.BlendShape per name) of the prim's skel:blendShapes / skel:blendShapeTargets.

    Empty lists when the prim binds no blend shapes. Every target must be an active
    UsdSkelBlendShape whose offsets fit its pointIndices (or the prim's n_points points).
    """
    binding = UsdSkel.BindingAPI(prim)
    names_attr = binding.GetBlendShapesAttr()
    names = [str(name) for name in (names_attr.Get() or [])] if names_attr and names_attr.HasAuthoredValue() else []
    targets_rel = binding.GetBlendShapeTargetsRel()
    targets = list(targets_rel.GetTargets()) if targets_rel else []
    path = str(prim.GetPath())
    if not names and not targets:
        return [], []
    if len(names) != len(targets):
        raise UsdArmError(path, "skel:blendShapeTargets", f"has {len(targets)} targets for the {len(names)} "
                          "names of skel:blendShapes", file=file)
    shapes = []
    for target in targets:
        shape_prim = prim.GetStage().GetPrimAtPath(target)
        if not shape_prim or not shape_prim.IsA(UsdSkel.BlendShape) or not shape_prim.IsActive():
            raise UsdArmError(path, "skel:blendShapeTargets", f"targets {target}, which is not an active "
                              "BlendShape", file=file)
        shape = UsdSkel.BlendShape(shape_prim)
        indices_attr = shape.GetPointIndicesAttr()
        indices = np.array(indices_attr.Get(), dtype=np.int64) if indices_attr.HasAuthoredValue() else None
        offsets = _vec3(shape.GetOffsetsAttr().Get())
        normals = shape.GetNormalOffsetsAttr().Get() if shape.GetNormalOffsetsAttr().HasAuthoredValue() else None
        inbetweens = []
        for inbetween in shape.GetInbetweens():
            weight = inbetween.GetWeight()
            if weight is None:
                continue
            normal_offsets = inbetween.GetNormalOffsets()
            inbetweens.append((float(weight), _vec3(inbetween.GetOffsets()),
                               None if normal_offsets is None or not len(normal_offsets) else _vec3(normal_offsets)))
        expected = n_points if indices is None or not len(indices) else len(indices)
        for what, values in [("offsets", offsets), ("normalOffsets", None if normals is None else _vec3(normals))] + [
                (f"inbetweens:{i}", sub[1]) for i, sub in enumerate(inbetweens)]:
            if values is not None and len(values) and len(values) != expected:
                raise UsdArmError(str(target), what, f"has {len(values)} offsets for {expected} points", file=file)
            if values is not None and not np.all(np.isfinite(values)):
                raise UsdArmError(str(target), what, "holds a value that is not finite", file=file)
        if indices is not None and len(indices) and (indices.min() < 0 or indices.max() >= n_points):
            raise UsdArmError(str(target), "pointIndices", f"holds indices outside [0, {n_points})", file=file)
        shapes.append(kblend.BlendShape.from_offsets(
            offsets, point_indices=indices, normal_offsets=None if normals is None else _vec3(normals),
            inbetweens=inbetweens))
    return names, shapes


class BlendShapeWeights:
    """The animation's blendShapeWeights at a time, in one prim's skel:blendShapes order."""

    def __init__(self, anim_query, names: list[str]):
        self.anim_query = anim_query
        order = [str(name) for name in anim_query.GetBlendShapeOrder()] if anim_query else []
        # names the animation does not drive get weight 0, as UsdSkelAnimMapper leaves them
        self.source = np.array([order.index(name) if name in order else -1 for name in names], dtype=np.int64)

    def at(self, time: float) -> np.ndarray:
        weights = np.zeros(len(self.source))
        if self.anim_query and np.any(self.source >= 0):
            values = np.array(self.anim_query.ComputeBlendShapeWeights(Usd.TimeCode(time)) or [], dtype=np.float64)
            mapped = self.source >= 0
            inside = mapped & (self.source < len(values))
            weights[inside] = values[self.source[inside]]
        return weights


class GlobalSkinning:
    """One rig skin's global layer at any time: blend shapes, geomBindTransform, LBS or DQS.

    rest_points (n, 3) mesh-local; joint_indices / joint_weights (n, k) in the skin's joint
    order; geom_bind (4, 4); method one of SKINNING_METHODS; shapes / weights from
    read_blend_shapes and BlendShapeWeights (empty: none).
    """

    def __init__(self, rest_points, joint_indices, joint_weights, geom_bind, *, method: str = "classicLinear",
                 shapes=(), weights: BlendShapeWeights | None = None):
        self.rest_points = np.asarray(rest_points, dtype=np.float64)
        self.joint_indices = joint_indices
        self.joint_weights = joint_weights
        self.geom_bind = geom_bind
        self.method = method
        self.shapes = list(shapes)
        self.weights = weights
        self.prepared = kskinning.prepare_lbs(self.rest_points, joint_indices, joint_weights, geom_bind)

    @classmethod
    def for_skin(cls, rig, bound) -> "GlobalSkinning | None":
        """The global layer of ``bound`` (a binding.BoundSkin), or None where it is plain LBS with
        no blend shapes (the Evaluator's prepared LBS is then the whole of it)."""
        skin = bound.skin
        prim = rig.stage.GetPrimAtPath(skin.path)
        method = read_skinning_method(prim, file=rig.file)
        names, shapes = read_blend_shapes(prim, len(skin.points), file=rig.file)
        if method == "classicLinear" and not shapes:
            return None
        return cls(skin.points, bound.joint_indices, bound.joint_weights, skin.geom_bind, method=method,
                   shapes=shapes, weights=BlendShapeWeights(rig.anim_query, names) if shapes else None)

    def rest_points_at(self, time: float) -> np.ndarray:
        """(n, 3) mesh-local rest points with the blend shapes at ``time`` added."""
        if not self.shapes:
            return self.rest_points
        return kblend.apply_blend_shapes(self.rest_points, self.shapes, self.weights.at(time))

    def points(self, skinning_xforms: np.ndarray, time: float) -> np.ndarray:
        """(n, 3) skeleton-space points at ``time``; skinning_xforms (J, 4, 4) in the skin's joint order."""
        prepared = self.prepared
        if self.shapes:
            prepared = kskinning.prepare_lbs(self.rest_points_at(time), self.joint_indices, self.joint_weights,
                                             self.geom_bind)
        if self.method == "dualQuaternion":
            return kdqs.skin_prepared_dqs(prepared, skinning_xforms)
        return kskinning.skin_prepared_lbs(prepared, skinning_xforms)
