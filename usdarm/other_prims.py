"""Every other prim UsdSkel skins under a baked SkelRoot, computed with UsdSkel's own skinning.

A character's garments, eyes, hair curves and props are skinned to its skeleton(s) beside the
arm skins the Rig evaluates. A bake leaves the SkelRoot with no active Skeleton (baked.py), so
each of these prims gets time samples too, exactly as UsdSkelBakeSkinning computes them:

- point-based prims (meshes, BasisCurves, Points, ...) with per-vertex influences: the rest
  points (and vertex, varying or faceVarying normals where authored) plus the blend shapes at
  the time, skinned by UsdSkel.SkinningQuery (skel:skinningMethod, skel:joints order,
  geomBindTransform), then carried from skeleton space into the prim's space
  (skel local-to-world x inverse(prim local-to-world), at that time); the extent of the
  skinned points (curves and points padded by their widths);
- rigidly skinned prims (constant influences: one transform for the whole prim, any
  Xformable): UsdSkel's skinned transform in the parent's space, written as one
  ``xformOp:transform`` (the prim's xformOpOrder becomes just that op).

Blend-shape weights, subshapes and offsets are UsdSkel's (UsdSkel.BlendShapeQuery); normal
offsets go through kernels.blend_shapes with the same subshape weights (usd-core's Python API
has no call for them). Reads only; bake.py writes what ``evaluate`` returns.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pxr import Gf, Usd, UsdGeom, UsdSkel, Vt

from . import global_skinning
from .errors import UsdArmError
from .kernels import blend_shapes as kblend


def _np_matrix(value) -> np.ndarray:
    return np.array(value, dtype=np.float64).reshape(4, 4)


@dataclass
class OtherPrim:
    """One prim UsdSkel skins: what the bake writes for it.

    rigid: written as an xformOp:transform (constant influences) instead of points.
    normals: interpolation of the authored normals that are skinned ("" for none).
    widths: the extent is padded by the prim's widths (BasisCurves, Points).
    """

    path: str
    rigid: bool
    writes_points: bool
    normals: str = ""
    is_mesh: bool = False
    widths: bool = False


@dataclass
class OtherFrame:
    """Per OtherPrim at one time: points (n, 3) float32 in the prim's space, normals, extent (2, 3),
    or (rigid) the local transform (4, 4) float64; None where the prim writes no such value."""

    points: list
    normals: list
    extents: list
    xforms: list


class _Skinned:
    """The UsdSkel queries of one prim, and what is read once."""

    def __init__(self, prim: Usd.Prim, skinning_query, skel_query, file: str | None):
        self.prim = prim
        self.query = skinning_query
        self.skel_query = skel_query
        path = str(prim.GetPath())
        global_skinning.read_skinning_method(prim, file=file)  # an unknown token: one clear error
        is_point_based = prim.IsA(UsdGeom.PointBased)
        rigid = bool(skinning_query.HasJointInfluences() and skinning_query.IsRigidlyDeformed())
        self.blend_query = None
        self.shapes: list = []
        self.weights = None
        points_attr = UsdGeom.PointBased(prim).GetPointsAttr() if is_point_based else None
        has_points = bool(points_attr and points_attr.HasAuthoredValue())
        if is_point_based and has_points and skinning_query.HasBlendShapes():
            n = len(points_attr.Get(Usd.TimeCode.EarliestTime()) or [])
            names, self.shapes = global_skinning.read_blend_shapes(prim, n, file=file)
            if self.shapes:
                self.blend_query = UsdSkel.BlendShapeQuery(UsdSkel.BindingAPI(prim))
                self.point_indices = self.blend_query.ComputeBlendShapePointIndices()
                self.offsets = self.blend_query.ComputeSubShapePointOffsets()
                self.weights = global_skinning.BlendShapeWeights(skel_query.GetAnimQuery(), names)
        skins_points = is_point_based and has_points and skinning_query.HasJointInfluences() and not rigid
        normals = ""
        if is_point_based and has_points:
            based = UsdGeom.PointBased(prim)
            normals_attr = based.GetNormalsAttr()
            interpolation = str(based.GetNormalsInterpolation())
            if normals_attr.HasAuthoredValue() and (
                    interpolation in ("vertex", "varying") or (interpolation == "faceVarying" and prim.IsA(UsdGeom.Mesh))):
                normals = interpolation
        if not (skins_points or self.shapes):
            normals = ""
        if normals == "faceVarying" and not skins_points:
            normals = ""  # UsdSkel's blend shapes move vertex or varying normals only
        if rigid and not prim.IsA(UsdGeom.Xformable):
            rigid = False
        self.spec = OtherPrim(
            path=path, rigid=rigid, writes_points=skins_points or bool(self.shapes), normals=normals,
            is_mesh=prim.IsA(UsdGeom.Mesh), widths=prim.IsA(UsdGeom.Curves) or prim.IsA(UsdGeom.Points),
        )
        self.skins_points = skins_points
        self.file = file

    # --------------------------------------------------------------- one time

    def _sub_shapes(self, time: float):
        weights = Vt.FloatArray.FromNumpy(self.weights.at(time).astype(np.float32))
        return self.blend_query.ComputeSubShapeWeights(weights)

    def points_and_normals(self, skinning: Vt.Matrix4dArray, skel_to_world: np.ndarray, xforms: UsdGeom.XformCache,
                           time: Usd.TimeCode):
        prim = self.prim
        based = UsdGeom.PointBased(prim)
        points = based.GetPointsAttr().Get(time)
        path = self.spec.path
        if points is None:
            raise UsdArmError(path, "points", f"has no value at time {time.GetValue():g}", file=self.file)
        normals = based.GetNormalsAttr().Get(time) if self.spec.normals else None
        sub_shapes = None
        if self.shapes:
            sub_shapes = self._sub_shapes(time.GetValue())
            sub_weights, shape_indices, sub_indices = sub_shapes
            if not self.blend_query.ComputeDeformedPoints(sub_weights, shape_indices, sub_indices,
                                                         self.point_indices, self.offsets, points):
                raise UsdArmError(path, "skel:blendShapeTargets", "UsdSkel could not apply the blend shapes", file=self.file)
            # (UsdSkel moves vertex and varying normals by normal offsets, not faceVarying ones)
            if normals is not None and self.spec.normals != "faceVarying" and any(
                    any(o is not None for o in s.normal_offsets) for s in self.shapes):
                normals = self._blend_normals(normals, sub_shapes)
        if self.skins_points:
            if not self.query.ComputeSkinnedPoints(skinning, points, time):
                raise UsdArmError(path, "primvars:skel:jointIndices", "UsdSkel could not skin the points (see its "
                                  "warning above)", file=self.file)
            prim_to_world = _np_matrix(xforms.GetLocalToWorldTransform(prim))
            skel_to_prim = skel_to_world @ np.linalg.inv(prim_to_world)
            points = _transform(np.array(points, dtype=np.float64), skel_to_prim)
            if normals is not None:
                normals = self._skinned_normals(normals, skinning, skel_to_prim, time)
        points = np.asarray(points, dtype=np.float32).reshape(-1, 3)
        return points, None if normals is None else np.asarray(normals, dtype=np.float32).reshape(-1, 3)

    def _blend_normals(self, normals, sub_shapes):
        """Normal offsets with UsdSkel's subshape weights (UsdSkelBlendShapeQuery::ComputeDeformedNormals)."""
        sub_weights, shape_indices, sub_indices = (np.array(a) for a in sub_shapes)
        result = np.array(normals, dtype=np.float64).reshape(-1, 3)
        query_subs = [self.blend_query.GetBlendShapeIndex(i) for i in range(self.blend_query.GetNumSubShapes())]
        for w, s, sub in zip(sub_weights, shape_indices, sub_indices):
            shape = self.shapes[int(s)]
            # the query numbers the subshapes of all shapes in one list, in the same weight order
            local = int(sub) - query_subs.index(int(s))
            offsets = shape.normal_offsets[local]
            if offsets is None or abs(w) < kblend.SHAPE_EPS:
                continue
            if shape.point_indices is None:
                result += w * offsets
            else:
                np.add.at(result, shape.point_indices, w * offsets)
        return result / np.maximum(np.linalg.norm(result, axis=1, keepdims=True), 1e-10)

    def _skinned_normals(self, normals, skinning, skel_to_prim, time):
        """UsdSkelSkinNormals (faceVarying: each corner with its point's influences), then into the prim's space."""
        indices, weights = self.query.ComputeVaryingJointInfluences(len(UsdGeom.PointBased(self.prim).GetPointsAttr().Get(time)), time)
        k = self.query.GetNumInfluencesPerComponent()
        indices = np.array(indices, dtype=np.int32).reshape(-1, k)
        weights = np.array(weights, dtype=np.float32).reshape(-1, k)
        if self.spec.normals == "faceVarying":
            corners = np.array(UsdGeom.Mesh(self.prim).GetFaceVertexIndicesAttr().Get(time), dtype=np.int64)
            indices, weights = indices[corners], weights[corners]
        mapper = self.query.GetJointMapper()
        xforms = np.array(skinning, dtype=np.float64).reshape(-1, 4, 4)
        if mapper and not mapper.IsIdentity():
            remapped = mapper.RemapTransforms(skinning)
            xforms = np.array(remapped, dtype=np.float64).reshape(-1, 4, 4)
        inverse_transposed = np.transpose(np.linalg.inv(xforms[:, :3, :3]), (0, 2, 1))
        geom_bind = _np_matrix(self.query.GetGeomBindTransform(time))[:3, :3]
        result = Vt.Vec3fArray.FromNumpy(np.asarray(normals, dtype=np.float32).reshape(-1, 3))
        ok = UsdSkel.SkinNormals(
            self.query.GetSkinningMethod(), Gf.Matrix3d(*np.linalg.inv(geom_bind).T.reshape(-1).tolist()),
            Vt.Matrix3dArray.FromNumpy(inverse_transposed), Vt.IntArray.FromNumpy(indices.reshape(-1)),
            Vt.FloatArray.FromNumpy(weights.reshape(-1)), k, result)
        if not ok:
            raise UsdArmError(self.spec.path, "normals", "UsdSkel could not skin the normals", file=self.file)
        to_prim = np.transpose(np.linalg.inv(skel_to_prim[:3, :3]))
        return np.array(result, dtype=np.float64) @ to_prim

    def xform(self, skinning: Vt.Matrix4dArray, skel_to_world: np.ndarray, xforms: UsdGeom.XformCache,
              time: Usd.TimeCode) -> np.ndarray:
        skinned = self.query.ComputeSkinnedTransform(skinning, time)
        if skinned is None:
            raise UsdArmError(self.spec.path, "primvars:skel:jointIndices", "UsdSkel could not skin the "
                              "transform", file=self.file)
        parent = np.eye(4) if UsdGeom.Xformable(self.prim).GetResetXformStack() else _np_matrix(
            xforms.GetParentToWorldTransform(self.prim))
        return _np_matrix(skinned) @ skel_to_world @ np.linalg.inv(parent)


def _transform(points: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """Gf's Matrix4d.Transform: row vectors with the homogeneous divide."""
    homogeneous = points @ matrix[:3, :] + matrix[3, :]
    return homogeneous[:, :3] / homogeneous[:, 3:4]


def _extent(prim: Usd.Prim, points: np.ndarray, widths: bool, time: Usd.TimeCode) -> np.ndarray:
    """(2, 3) float32 extent: the points' box, padded by half the widths for curves and points."""
    vt_points = Vt.Vec3fArray.FromNumpy(points)
    if widths:
        values = UsdGeom.PointBased(prim).GetPrim().GetAttribute("widths").Get(time)
        if values is not None and len(values):
            cls = UsdGeom.Curves if prim.IsA(UsdGeom.Curves) else UsdGeom.Points
            extent = cls.ComputeExtent(vt_points, values)
            if extent is not None:
                return np.array(extent, dtype=np.float32)
    return np.array(UsdGeom.PointBased.ComputeExtent(vt_points), dtype=np.float32)


class OtherPrims:
    """The prims UsdSkel skins under ``skel_root``, except ``exclude`` (the Rig's skins).

    ``prims`` lists what each writes; ``evaluate(time)`` computes one time (no writes).
    """

    def __init__(self, skel_root: Usd.Prim, *, exclude=(), file: str | None = None):
        self.file = file
        self.stage = skel_root.GetStage()
        excluded = {str(path) for path in exclude}
        cache = UsdSkel.Cache()
        root = UsdSkel.Root(skel_root)
        cache.Populate(root, Usd.PrimDefaultPredicate)
        self._skinned: list[_Skinned] = []
        self._skeletons: list[tuple[Usd.Prim, object]] = []
        for binding in cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate):
            skeleton = binding.GetSkeleton()
            skel_query = cache.GetSkelQuery(skeleton)
            if not skel_query:
                continue
            slot = len(self._skeletons)
            added = False
            for query in binding.GetSkinningTargets():
                prim = query.GetPrim()
                if str(prim.GetPath()) in excluded or not query:
                    continue
                skinned = _Skinned(prim, query, skel_query, file)
                if not (skinned.spec.writes_points or skinned.spec.rigid):
                    continue  # UsdSkel moves nothing of it
                skinned.skeleton_slot = slot
                self._skinned.append(skinned)
                added = True
            if added:
                self._skeletons.append((skeleton.GetPrim(), skel_query))
        self.prims = [s.spec for s in self._skinned]

    def evaluate(self, time: float) -> OtherFrame:
        code = Usd.TimeCode(time)
        xforms = UsdGeom.XformCache(code)
        per_skeleton = []
        for prim, skel_query in self._skeletons:
            per_skeleton.append((skel_query.ComputeSkinningTransforms(code),
                                 _np_matrix(xforms.GetLocalToWorldTransform(prim))))
        frame = OtherFrame(points=[], normals=[], extents=[], xforms=[])
        for skinned in self._skinned:
            skinning, skel_to_world = per_skeleton[skinned.skeleton_slot]
            points = normals = extent = xform = None
            if skinned.spec.writes_points:
                points, normals = skinned.points_and_normals(skinning, skel_to_world, xforms, code)
                extent = _extent(skinned.prim, points, skinned.spec.widths, code)
            if skinned.spec.rigid:
                xform = skinned.xform(skinning, skel_to_world, xforms, code)
            frame.points.append(points)
            frame.normals.append(normals)
            frame.extents.append(extent)
            frame.xforms.append(xform)
        return frame
