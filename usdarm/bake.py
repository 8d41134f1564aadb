"""The only writer: output layers over the input, time samples, extents.

Everything is read and computed first (rig.py, binding.py, evaluate.py), then
written through the Sdf API inside Sdf.ChangeBlocks (the Usd API is unsafe
inside a change block), into a temporary file beside the output that is
renamed into place only when complete (files.atomic_output). The input layers
are never opened for writing, and an output that is one of the input's layers
is refused.

Output layers sublayer the input (files.new_layer_over: a path relative to the
output, its upAxis, metersPerUnit and time-code metadata, the creator stamp);
bakes deactivate every Skeleton under the baked SkelRoot so that no client skins
twice (usdarm/baked.py), and the root's other skinned prims get UsdSkel's own
result (usdarm/other_prims.py).
"""

from __future__ import annotations

import contextlib
import ctypes
import gc
import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from pxr import Gf, Sdf, Vt

from . import baked, tokens
from .files import atomic_output, check_output, new_layer_over, terminate_as_interrupt
from .check import refuse_errors
from .other_prims import OtherPrims
from .rig import Rig, layer_stack_paths, open_stage

if TYPE_CHECKING:
    from .binding import BoundRig

log = logging.getLogger("usdarm")

PREVIEW_SCOPE = "MusclePreviews"


def _over(layer: Sdf.Layer, path: str) -> Sdf.PrimSpec:
    return Sdf.CreatePrimInLayer(layer, Sdf.Path(path))


def _attribute(prim_spec: Sdf.PrimSpec, name: str, type_name, *, uniform=False, interpolation=None) -> Sdf.AttributeSpec:
    spec = prim_spec.attributes.get(name)
    if spec is None:
        variability = Sdf.VariabilityUniform if uniform else Sdf.VariabilityVarying
        spec = Sdf.AttributeSpec(prim_spec, name, type_name, variability)
    if interpolation:
        spec.SetInfo("interpolation", interpolation)
    return spec


def _vec3f(points: np.ndarray) -> Vt.Vec3fArray:
    return _vec3f_of32(np.ascontiguousarray(points, dtype=np.float32))


def _vec3f_of32(p: np.ndarray) -> Vt.Vec3fArray:
    """A Vt.Vec3fArray holding the float32 points p (n, 3), C-contiguous.

    Vt.Vec3fArray.FromNumpy converts element by element under the GIL (a third of a frame's
    global bake at 16x the sample); a new array of n elements is filled by one memmove
    instead (12x faster). The array is new and held
    only here, so its buffer is its own (VtArray copies on write only when shared). The first
    fill in a process is compared with FromNumpy, and FromNumpy is used from then on if they
    differ or the buffer is not the plain float32 (n, 3) block it should be.
    """
    global _MEMMOVE_OK
    array = Vt.Vec3fArray(len(p))
    if not len(p) or _MEMMOVE_OK is False:
        return array if not len(p) else Vt.Vec3fArray.FromNumpy(p)
    view = np.asarray(array)
    if view.dtype != np.float32 or view.shape != p.shape or not view.flags.c_contiguous:
        _MEMMOVE_OK = False
        return Vt.Vec3fArray.FromNumpy(p)
    ctypes.memmove(view.__array_interface__["data"][0], p.ctypes.data, p.nbytes)
    if _MEMMOVE_OK is None:
        _MEMMOVE_OK = bool(array == Vt.Vec3fArray.FromNumpy(p))
        if not _MEMMOVE_OK:
            return Vt.Vec3fArray.FromNumpy(p)
    return array


#: Whether _vec3f_of32's memmove gives FromNumpy's array (None: not checked yet).
_MEMMOVE_OK = None


def _bounds32(p: np.ndarray) -> np.ndarray:
    """(2, 3) float32 [min, max] of float32 points (n, 3), n >= 1: reduced along rows of the
    transposed copy, 25x faster than p.min(axis=0) on an (n, 3) array, same values."""
    columns = np.ascontiguousarray(p.T)
    return np.stack([columns.min(axis=1), columns.max(axis=1)])


def _extent(points: np.ndarray) -> Vt.Vec3fArray:
    return Vt.Vec3fArray.FromNumpy(_bounds32(np.asarray(points, dtype=np.float32)))


def _points_and_extent(points: np.ndarray) -> tuple[Vt.Vec3fArray, Vt.Vec3fArray]:
    """(points, extent) as float3 arrays, from one float32 copy (the values _vec3f and _extent
    give)."""
    p = np.ascontiguousarray(points, dtype=np.float32)
    return _vec3f_of32(p), Vt.Vec3fArray.FromNumpy(_bounds32(p))


# --------------------------------------------------------------------------- bind


def write_binding(layer: Sdf.Layer, bound: BoundRig, *, previews: bool = False, pose_tables: bool = False) -> None:
    """Author the bindings that bind computed (BoundSkin.joints_computed, muscles_computed) into
    ``layer`` (Sdf only); what the stage authors already is not written again. previews: also
    the rest preview of every muscle whose preview bind built (BoundMuscle.preview_computed;
    write_rest_preview), as `usdarm bind` does so that a bake reuses them. pose_tables: also
    every muscle's pose table (BoundMuscle.table; write_pose_table)."""
    if previews:
        for muscle in bound.muscles:
            if muscle.preview_computed:
                write_rest_preview(layer, muscle)
    if pose_tables:
        for muscle in bound.muscles:
            if muscle.table is not None:
                write_pose_table(layer, muscle)
    for binding in bound.skins:
        skin = binding.skin
        prim = _over(layer, skin.path)
        api = list(prim.GetInfo("apiSchemas").prependedItems) if prim.HasInfo("apiSchemas") else []
        n, k = binding.joint_indices.shape
        if binding.joints_computed:
            indices = _attribute(prim, "primvars:skel:jointIndices", Sdf.ValueTypeNames.IntArray, interpolation="vertex")
            indices.SetInfo("elementSize", k)
            indices.default = Vt.IntArray.FromNumpy(np.ascontiguousarray(binding.joint_indices.reshape(-1), dtype=np.int32))
            weights = _attribute(prim, "primvars:skel:jointWeights", Sdf.ValueTypeNames.FloatArray, interpolation="vertex")
            weights.SetInfo("elementSize", k)
            weights.default = Vt.FloatArray.FromNumpy(np.ascontiguousarray(binding.joint_weights.reshape(-1), dtype=np.float32))
            if "SkelBindingAPI" not in api:
                api.append("SkelBindingAPI")
            # the weights index the skin's joint order, which a recomputed binding sets to the skeleton's
            joints = _attribute(prim, "skel:joints", Sdf.ValueTypeNames.TokenArray, uniform=True)
            joints.default = Vt.TokenArray(list(binding.joint_order))
        if skin.settings is not None and binding.muscles_computed:
            muscles = binding.muscles
            values = (
                (tokens.PV_MUSCLE_INDEX, Sdf.ValueTypeNames.IntArray, Vt.IntArray.FromNumpy(muscles.muscle_index)),
                (tokens.PV_MUSCLE_ELEMENT, Sdf.ValueTypeNames.IntArray, Vt.IntArray.FromNumpy(muscles.muscle_element)),
                (tokens.PV_MUSCLE_COORDS, Sdf.ValueTypeNames.Float3Array, Vt.Vec3fArray.FromNumpy(muscles.muscle_coords)),
                (tokens.PV_REST_FIELD, Sdf.ValueTypeNames.FloatArray, Vt.FloatArray.FromNumpy(muscles.rest_field)),
                (tokens.PV_LOCAL_WEIGHT, Sdf.ValueTypeNames.FloatArray, Vt.FloatArray.FromNumpy(muscles.local_weight)),
            )
            for name, type_name, value in values:
                spec = _attribute(prim, f"primvars:{name}", type_name, interpolation="vertex")
                spec.default = value
        if api:
            prim.SetInfo("apiSchemas", Sdf.TokenListOp.Create(prependedItems=api))


def write_rest_preview(layer: Sdf.Layer, muscle) -> None:
    """Author a BoundMuscle's rest preview on its muscle prim (tokens.REST_PREVIEW_*: custom,
    uniform; points and coordinates as doubles, so that rig.read_stored_preview gives back the
    very arrays, and a bake from them the bytes of one that polygonizes again)."""
    from .binding import preview_resolution_for
    from .kernels.polygonize import grid_spacing
    from .kernels.preview import preview_key

    preview = muscle.preview
    resolution = preview_resolution_for(muscle.shape)
    if preview.spacing != grid_spacing(muscle.shape, resolution):
        return  # built at another resolution than bind's own (bind(preview_resolution=)): not stored
    key = preview_key(muscle.shape, resolution)
    prim = _over(layer, muscle.spec.path)
    values = [
        (tokens.REST_PREVIEW_KEY, Sdf.ValueTypeNames.String, key),
        (tokens.REST_PREVIEW_FACES, Sdf.ValueTypeNames.IntArray, preview.faces.reshape(-1)),
        (tokens.REST_PREVIEW_POINTS, Sdf.ValueTypeNames.Double3Array, preview.rest_points),
        (tokens.REST_PREVIEW_ELEMENTS, Sdf.ValueTypeNames.IntArray, preview.element),
        (tokens.REST_PREVIEW_COORDS, Sdf.ValueTypeNames.Double3Array, preview.coords),
        (tokens.REST_PREVIEW_SPACING, Sdf.ValueTypeNames.Double, float(preview.spacing)),
        (tokens.REST_PREVIEW_VOLUME, Sdf.ValueTypeNames.Double, float(preview.rest_volume)),
    ]
    for name, value in ((tokens.REST_PREVIEW_LATTICE_SPACING, preview.lattice_spacing),
                        (tokens.REST_PREVIEW_LATTICE_VOLUME, preview.lattice_volume),
                        (tokens.REST_PREVIEW_VOLUME_EXPONENT, preview.volume_exponent)):
        if np.isfinite(value):  # nan for an ellipsoid: not authored (check refuses non-finite values)
            values.append((name, Sdf.ValueTypeNames.Double, float(value)))
    _author_custom_uniform(prim, values)


#: Array value types of the bound layer's stored data: (Vt array, element dtype) per Sdf type.
_STORED_ARRAYS = {
    str(Sdf.ValueTypeNames.IntArray): (Vt.IntArray, np.int32),
    str(Sdf.ValueTypeNames.FloatArray): (Vt.FloatArray, np.float32),
    str(Sdf.ValueTypeNames.DoubleArray): (Vt.DoubleArray, np.float64),
    str(Sdf.ValueTypeNames.Double3Array): (Vt.Vec3dArray, np.float64),
}


def _author_custom_uniform(prim: Sdf.PrimSpec, values) -> None:
    """Author (name, Sdf type, value) triples on a prim spec as custom uniform attributes; numpy
    arrays of the _STORED_ARRAYS types are converted to their Vt arrays at that type's precision."""
    for name, type_name, value in values:
        if str(type_name) in _STORED_ARRAYS:
            array, dtype = _STORED_ARRAYS[str(type_name)]
            value = array.FromNumpy(np.ascontiguousarray(value, dtype=dtype))
        spec = _attribute(prim, name, type_name, uniform=True)
        spec.custom = True
        spec.default = value


def write_pose_table(layer: Sdf.Layer, muscle) -> None:
    """Author a BoundMuscle's pose table (muscle_tables.MuscleTable) on its muscle prim
    (tokens.POSE_TABLE_*: custom, uniform): the grid, pivot and scales as doubles, so that a
    restored table holds the very shapes; volumes as floats; the preview offsets as whole steps
    of one scale (muscle_tables.quantize_offsets)."""
    from .muscle_tables import quantize_offsets

    table = muscle.table
    grid = table.grid
    if table.offset_scale is None:
        steps, scale = quantize_offsets(table.offsets)
    else:  # a restored table: its stored steps as they are
        steps, scale = table.offsets.astype(np.int32), table.offset_scale
    prim = _over(layer, muscle.spec.path)
    values = [
        (tokens.POSE_TABLE_KEY, Sdf.ValueTypeNames.String, table.key),
        (tokens.POSE_TABLE_CENTER, Sdf.ValueTypeNames.DoubleArray, grid.center),
        (tokens.POSE_TABLE_AXES, Sdf.ValueTypeNames.DoubleArray, np.asarray(grid.axes).reshape(-1)),
        (tokens.POSE_TABLE_LOW, Sdf.ValueTypeNames.DoubleArray, grid.low),
        (tokens.POSE_TABLE_STEP, Sdf.ValueTypeNames.DoubleArray, grid.step),
        (tokens.POSE_TABLE_COUNTS, Sdf.ValueTypeNames.IntArray, grid.counts),
        (tokens.POSE_TABLE_RESIDUAL, Sdf.ValueTypeNames.Double, float(grid.residual)),
        (tokens.POSE_TABLE_PIVOT, Sdf.ValueTypeNames.Double3, Gf.Vec3d(*map(float, table.pivot))),
        (tokens.POSE_TABLE_LENGTH, Sdf.ValueTypeNames.Double, float(table.length)),
        (tokens.POSE_TABLE_VOLUME_MODE, Sdf.ValueTypeNames.Token, table.volume_mode),
        (tokens.POSE_TABLE_SCALES, Sdf.ValueTypeNames.DoubleArray, table.scales),
        (tokens.POSE_TABLE_VOLUMES, Sdf.ValueTypeNames.FloatArray, table.volumes),
        (tokens.POSE_TABLE_PAPER_VOLUMES, Sdf.ValueTypeNames.FloatArray, table.paper_volumes),
        (tokens.POSE_TABLE_OFFSETS, Sdf.ValueTypeNames.IntArray, steps.reshape(-1)),
        (tokens.POSE_TABLE_OFFSET_SCALE, Sdf.ValueTypeNames.Double, float(scale)),
    ]
    _author_custom_uniform(prim, values)


@terminate_as_interrupt
def bind_file(input_path: Path, output_path: Path, *, rebind: bool = False, pose_tables: bool = False) -> None:
    """``usdarm bind``: a layer over the input with the skin's joint and muscle bindings and the
    muscles' rest previews. pose_tables (`usdarm bind`'s default, off with --no-pose-tables):
    also every chain's and sheet's pose table over the stage's animation (muscle_tables.tabulate
    over every time it authors; write_pose_table), which a bake of the layer restores
    (muscle_tables.restore)."""
    from . import binding

    stage = open_stage(input_path)
    inputs = layer_stack_paths(stage)
    check_output(output_path, inputs)  # fail before the work, not after
    refuse_errors(stage, file=str(input_path))  # the verdict `usdarm check` gives
    bound = binding.bind(Rig(stage, file=str(input_path)), rebind=rebind)
    if pose_tables:
        from . import muscle_tables

        bound = muscle_tables.tabulate(bound)
    with atomic_output(output_path, inputs=inputs) as tmp:
        layer = new_layer_over(stage, tmp, final_path=output_path, comment="usdarm bind: skin bindings")
        with Sdf.ChangeBlock():
            write_binding(layer, bound, previews=True, pose_tables=pose_tables)
        layer.Save()


# --------------------------------------------------------------------------- bake


@dataclass
class BakeReport:
    """What a bake computed, for logs and tests."""

    times: list[float]
    muscle_names: list[str]
    volumes: np.ndarray  # (F, M) true volume per frame and muscle
    rest_volumes: np.ndarray  # (M,)
    paper_volumes: np.ndarray | None = None  # (F, M) with the paper's rule only, where measured
    extra: dict = field(default_factory=dict)

    def drift(self) -> np.ndarray:
        """(F, M) relative drift of each muscle's volume from rest."""
        return self.volumes / self.rest_volumes[None, :] - 1.0

    def summary_lines(self) -> list[str]:
        if not self.muscle_names:
            return [f"baked {len(self.times)} time samples (no muscles)"]
        drift = self.drift()
        lines = [f"baked {len(self.times)} time samples, {len(self.muscle_names)} muscles"]
        for m, name in enumerate(self.muscle_names):
            worst = int(np.argmax(np.abs(drift[:, m])))
            lines.append(f"  {name}: worst volume drift {drift[worst, m] * 100:+.3f}% at time {self.times[worst]:g}")
        return lines


def _preview_path(rig: Rig, muscle_index: int) -> str:
    return f"{rig.skel_root.GetPath()}/{PREVIEW_SCOPE}/{rig.muscles[muscle_index].spec.name}"


def write_bake(layer: Sdf.Layer, bound: BoundRig, frames, *, write_binding_too: bool = True, others=None) -> BakeReport:
    """Author every frame's skin points, previews and volumes into ``layer`` (Sdf only).

    frames: evaluate.FrameResult in time order, a list or any iterable (bake_frames streams
    them, so only the frames in flight are held in memory). Every prim and property is
    authored first, then each frame's time samples as it arrives, in one Sdf.ChangeBlock per
    frame: the output layer is in no stage, so no one waits on its notices, and the frames may
    be evaluated (through the Usd API, on the input stage) between two blocks. Frames without
    muscle points (Evaluator(muscles=False)) write no muscle previews or volumes. ``others``
    (other_prims.OtherPrims) are the root's other skinned prims, evaluated and written per frame.
    Returns the BakeReport of the frames written.
    """
    from .evaluate import preview_topology

    rig = bound.rig
    frames = iter(frames)
    first = next(frames, None)
    with_muscles = bool(bound.muscles) and (first is None or len(first.muscle_points) == len(bound.muscles))
    with Sdf.ChangeBlock():
        if write_binding_too:
            write_binding(layer, bound)
        # Nothing skins twice: every Skeleton under the root is deactivated, so UsdSkel (and
        # Blender's importer, which binds any mesh with SkelBindingAPI to an armature built from
        # a Skeleton) finds none to skin with; the root stays a SkelRoot so that the prims keep
        # their SkelBindingAPI where usd-core's validators want it (usdarm/baked.py).
        for skeleton in baked.skeletons_under(rig.skel_root):
            _over(layer, str(skeleton.GetPath())).active = False
        other_paths = _define_other_prims(layer, others)

        skin_paths = []
        for skin in rig.skins:
            prim = _over(layer, skin.path)
            points = _attribute(prim, "points", Sdf.ValueTypeNames.Point3fArray)
            extent = _attribute(prim, "extent", Sdf.ValueTypeNames.Float3Array)
            normals = _attribute(prim, "normals", Sdf.ValueTypeNames.Normal3fArray) if skin.has_normals else None
            subdiv = _attribute(prim, "subdivisionScheme", Sdf.ValueTypeNames.Token, uniform=True)
            subdiv.default = "none"
            skin_paths.append((points.path, extent.path, None if normals is None else normals.path))

        muscle_paths = []
        if with_muscles:
            scope = _over(layer, f"{rig.skel_root.GetPath()}/{PREVIEW_SCOPE}")
            scope.specifier = Sdf.SpecifierDef
            scope.typeName = "Scope"
            for m, muscle in enumerate(bound.muscles):
                counts, indices = preview_topology(muscle)
                prim = _over(layer, _preview_path(rig, m))
                prim.specifier = Sdf.SpecifierDef
                prim.typeName = "Mesh"
                prim.SetInfo("apiSchemas", Sdf.TokenListOp.Create(prependedItems=[tokens.MUSCLE_PREVIEW_API]))
                rel = Sdf.RelationshipSpec(prim, tokens.PREVIEW_MUSCLE, custom=False)
                rel.targetPathList.explicitItems = [Sdf.Path(muscle.spec.path)]
                _attribute(prim, "faceVertexCounts", Sdf.ValueTypeNames.IntArray).default = Vt.IntArray.FromNumpy(counts)
                _attribute(prim, "faceVertexIndices", Sdf.ValueTypeNames.IntArray).default = Vt.IntArray.FromNumpy(indices)
                _attribute(prim, "subdivisionScheme", Sdf.ValueTypeNames.Token, uniform=True).default = "none"
                _attribute(prim, "orientation", Sdf.ValueTypeNames.Token, uniform=True).default = "rightHanded"
                points = _attribute(prim, "points", Sdf.ValueTypeNames.Point3fArray)
                extent = _attribute(prim, "extent", Sdf.ValueTypeNames.Float3Array)
                muscle_spec = _over(layer, muscle.spec.path)
                volume = _attribute(muscle_spec, tokens.VOLUME, Sdf.ValueTypeNames.Float)
                volume.default = float(muscle.rest_volume)
                # A codeless Boundable has no extent plugin: author the rest extent of its preview.
                _attribute(muscle_spec, "extent", Sdf.ValueTypeNames.Float3Array).default = _extent(muscle.preview_rest_points)
                muscle_paths.append((points.path, extent.path, volume.path))

    times, volumes, paper_volumes = [], [], []
    frame, first = first, None  # no name holds a written frame: only those in flight stay in memory
    while frame is not None:
        t = frame.time
        other = others.evaluate(t) if others is not None and others.prims else None
        with Sdf.ChangeBlock():
            if other is not None:
                _write_other_frame(layer, other_paths, other, t)
            for s, (points_path, extent_path, normals_path) in enumerate(skin_paths):
                points, extent = _points_and_extent(frame.skin_points[s])
                layer.SetTimeSample(points_path, t, points)
                layer.SetTimeSample(extent_path, t, extent)
                if normals_path is not None and frame.skin_normals[s] is not None:
                    layer.SetTimeSample(normals_path, t, _vec3f(frame.skin_normals[s]))
            for m, (points_path, extent_path, volume_path) in enumerate(muscle_paths):
                points, extent = _points_and_extent(frame.muscle_points[m])
                layer.SetTimeSample(points_path, t, points)
                layer.SetTimeSample(extent_path, t, extent)
                layer.SetTimeSample(volume_path, t, float(frame.muscle_volumes[m]))
        times.append(t)
        volumes.append(frame.muscle_volumes)
        paper_volumes.append(frame.paper_volumes)
        frame = None  # let the written frame go while the next one is awaited
        frame = next(frames, None)
    n = len(muscle_paths)
    return BakeReport(
        times=times,
        muscle_names=[m.spec.name for m in rig.muscles] if n else [],
        volumes=np.array(volumes).reshape(len(times), n) if n else np.zeros((len(times), 0)),
        rest_volumes=np.array([m.rest_volume for m in bound.muscles]) if n else np.zeros(0),
        paper_volumes=np.array(paper_volumes).reshape(len(times), n) if n else np.zeros((len(times), 0)),
    )



def _define_other_prims(layer: Sdf.Layer, others) -> list[tuple]:
    """Author the attributes every other skinned prim gets time samples of (other_prims.OtherPrims).

    Per prim (points, extent, normals) attribute paths, or the xformOp:transform path of a rigid one.
    """
    paths = []
    for prim in () if others is None else others.prims:
        spec = _over(layer, prim.path)
        points = extent = normals = xform = None
        if prim.writes_points:
            points = _attribute(spec, "points", Sdf.ValueTypeNames.Point3fArray).path
            extent = _attribute(spec, "extent", Sdf.ValueTypeNames.Float3Array).path
            if prim.normals:
                normals = _attribute(spec, "normals", Sdf.ValueTypeNames.Normal3fArray).path
        if prim.rigid:
            xform = _attribute(spec, "xformOp:transform", Sdf.ValueTypeNames.Matrix4d).path
            order = _attribute(spec, "xformOpOrder", Sdf.ValueTypeNames.TokenArray, uniform=True)
            order.default = Vt.TokenArray(["xformOp:transform"])
        paths.append((points, extent, normals, xform))
    return paths


def _write_other_frame(layer: Sdf.Layer, paths: list[tuple], frame, t: float) -> None:
    """One time's samples of the other skinned prims (other_prims.OtherFrame), inside a change block."""
    for i, (points, extent, normals, xform) in enumerate(paths):
        if points is not None:
            layer.SetTimeSample(points, t, _vec3f(frame.points[i]))
            layer.SetTimeSample(extent, t, Vt.Vec3fArray.FromNumpy(frame.extents[i]))
        if normals is not None and frame.normals[i] is not None:
            layer.SetTimeSample(normals, t, _vec3f(frame.normals[i]))
        if xform is not None:
            layer.SetTimeSample(xform, t, Gf.Matrix4d(*frame.xforms[i].reshape(-1).tolist()))


def bake_threads() -> int:
    """Frames evaluated at once by a bake: the CPUs this process may use (USDARM_BAKE_THREADS
    overrides; 1 evaluates in the calling thread)."""
    wanted = os.environ.get("USDARM_BAKE_THREADS")
    if wanted:
        return max(1, int(wanted))
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


#: A frame evaluated faster than this (a bake without muscles) is not worth a thread: the
#: frames are then evaluated in the calling thread, which is faster than handing them out
#: (the GIL is passed back and forth more than it is released).
SERIAL_FRAME_SECONDS = 0.005


def release_freed_memory() -> None:
    """Hand the C heap's free pages back to the system (glibc's malloc_trim; elsewhere nothing).

    Binding a rig and preparing its Evaluator allocate several times what they keep (a
    490k-vertex skin: 480 MB at the peak, 250 MB kept), and glibc keeps most of the freed heap
    mapped, so the process would carry ~170 MB of it through the whole bake, under the frames
    and the growing output layer (benchmarks/bench_bake.py measures the bake's peak)."""
    try:
        libc = ctypes.CDLL(None)
        trim = libc.malloc_trim
    except (OSError, AttributeError):
        return
    trim.argtypes = [ctypes.c_size_t]
    trim(0)


#: Blocks from this size on are mapped on their own and handed back when freed (glibc's
#: M_MMAP_THRESHOLD). glibc's default threshold rises to the largest block freed, so a frame's
#: point arrays (the sample's 0.7 MB) come to live in the heap, where the frames in flight leave
#: it fragmented: a fresh `usdarm bake` of the sample peaks ~25 MB higher with it.
MMAP_THRESHOLD_BYTES = 512 * 1024


def map_large_blocks() -> None:
    """Have glibc's malloc map blocks of MMAP_THRESHOLD_BYTES and more on their own (mallopt;
    elsewhere nothing), for this process: `usdarm bake` sets it before binding."""
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    m_mmap_threshold = -3  # glibc's malloc.h
    mallopt(m_mmap_threshold, MMAP_THRESHOLD_BYTES)


def frame_as_written(frame):
    """A FrameResult whose skin points, normals and muscle points are the float32 arrays
    write_bake authors (the same values: write_bake rounds float64 points to float32 alike), in
    half the memory of float64 ones while the frame waits to be written (threads + 1 frames; at
    16x the sample's skin, 5.9 MB less a frame)."""
    import dataclasses

    def f32(points):
        return None if points is None else np.ascontiguousarray(points, dtype=np.float32)

    return dataclasses.replace(frame, skin_points=[f32(p) for p in frame.skin_points],
                               skin_normals=[f32(n) for n in frame.skin_normals],
                               muscle_points=[f32(p) for p in frame.muscle_points])


def bake_frames(bound: BoundRig, times: list[float], *, volume_mode: str | None = None, muscles: bool = True,
                progress=None, threads: int | None = None, previews: str = "animated", as_written: bool = False):
    """Evaluate every time, yielding FrameResults in time order (no writes).

    Frames are independent of each other, so ``threads`` of them (default bake_threads())
    are evaluated at once, unless the first frame took less than SERIAL_FRAME_SECONDS; the
    kernels are compiled without the GIL. Each frame's result is a function of its time alone,
    so the output is the same for any number of threads. At most threads + 1 frames are in
    flight (evaluated or waiting to be taken): one more than the threads keeps every thread busy
    while the caller writes a frame, and each more holds a frame's points for nothing (5.9 MB
    at 16x the sample's skin as written). ``progress`` is called once per frame. ``previews``:
    Evaluator's (evaluate.PREVIEW_MODES; "none" yields frames without muscle previews or
    volumes, and write_bake writes none).
    as_written: each frame as frame_as_written gives it, converted in the thread that evaluated
    it (for write_bake, which writes the same values from either).
    """
    from .evaluate import Evaluator

    evaluator = Evaluator(bound, muscles=muscles, volume_mode=volume_mode, previews=previews)
    evaluate = evaluator.evaluate
    if as_written:
        def evaluate(t, evaluate=evaluator.evaluate):
            return frame_as_written(evaluate(t))
    if muscles:  # (a global-only Evaluator prepares skinning alone: little to hand back)
        release_freed_memory()
    threads = bake_threads() if threads is None else max(1, int(threads))
    upcoming = iter(times)
    for t in upcoming:
        start = time.perf_counter()
        frame = evaluate(t)
        cheap = time.perf_counter() - start < SERIAL_FRAME_SECONDS
        if progress is not None:
            progress()
        yield frame
        del frame  # the caller's now: not held here while the next one is evaluated
        if threads > 1 and not cheap:
            break  # frames worth a thread each: the rest go to the pool
    else:
        return
    import collections
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=threads, thread_name_prefix="usdarm-bake") as pool:
        pending = collections.deque()
        try:
            for t in upcoming:
                pending.append(pool.submit(evaluate, t))
                if len(pending) >= threads + 1:
                    break
            while pending:
                frame = pending.popleft().result()
                t = next(upcoming, None)
                if t is not None:
                    pending.append(pool.submit(evaluate, t))
                if progress is not None:
                    progress()
                yield frame
                del frame  # the caller's now: not held here while the next one is awaited
        finally:
            for future in pending:
                future.cancel()


def bake_rig_frames(bound: BoundRig, times: list[float], *, volume_mode: str | None = None, progress=None,
                    muscles: bool = True, threads: int | None = None) -> list:
    """Evaluate every time (no writes), as a list; ``progress`` is called once per frame."""
    return list(bake_frames(bound, times, volume_mode=volume_mode, muscles=muscles, progress=progress,
                            threads=threads))


@terminate_as_interrupt
def bake_file(input_path: Path, output_path: Path, *, start=None, end=None, volume_mode=None,
              progress: bool = True, clip_range: bool = False, times: list[float] | None = None,
              previews: str = "animated", pose_tables: bool = False,
              pose_table_times: list[float] | None = None) -> BakeReport:
    """``usdarm bake``: evaluate every time sample in range, write one layer over the input.

    times: evaluate exactly these time codes (sorted) instead of every one in [start, end].
    previews: evaluate.PREVIEW_MODES ("none": no muscle preview meshes or volumes written).
    pose_tables: interpolate the muscles' states in tables over the baked poses
    (muscle_tables.tabulate, built before the first frame) instead of holding each exactly.
    pose_table_times: the times whose poses the tables span (default: the baked times); a
    chunk of a farm bake gives the whole shot's, so that every chunk builds the same tables
    and bakes what the serial bake does. Without pose_tables, the tables `usdarm bind` stored
    on the muscles (its default) are interpolated where their key still matches
    (muscle_tables.restore; keyed over the whole animation, so every chunk restores the same).
    """
    map_large_blocks()
    with collector_skipping_older_objects() as skip_older:
        return _bake_file(input_path, output_path, skip_older, start=start, end=end, volume_mode=volume_mode,
                          progress=progress, clip_range=clip_range, times=times, previews=previews,
                          pose_tables=pose_tables, pose_table_times=pose_table_times)


@contextlib.contextmanager
def collector_skipping_older_objects():
    """Yields skip(): every object alive when it is called (and at the block's start) is out of
    the garbage collector's reach (gc.freeze) until the block ends (gc.unfreeze), so the
    collections in between walk only what the block made since. A bake's process holds ~130,000
    objects of numba, scipy and USD (imports, kernels loaded) that no frame frees, and each
    full collection walks them all under the GIL: 0.2-0.35 s of a bake of the sample, a tenth
    of a one-frame bake. Nothing is frozen where objects are frozen already (a caller's own
    gc.freeze): the block then leaves the collector as it was."""
    own = gc.get_freeze_count() == 0

    def skip():
        if own:
            gc.freeze()

    skip()
    try:
        yield skip
    finally:
        if own:
            gc.unfreeze()


def _bake_file(input_path: Path, output_path: Path, skip_older, *, start, end, volume_mode, progress, clip_range,
               times, previews, pose_tables, pose_table_times) -> BakeReport:
    """bake_file's work; skip_older: collector_skipping_older_objects' skip."""
    from .progress import ProgressBar

    stage = open_stage(input_path)
    inputs = layer_stack_paths(stage)
    check_output(output_path, inputs)  # fail before the work, not after
    refuse_errors(stage, file=str(input_path))  # the verdict `usdarm check` gives
    rig = Rig(stage, file=str(input_path))
    # a bad range fails here too, before the bind
    times = rig.time_codes(start, end) if times is None else sorted(float(t) for t in times)
    from . import binding  # imports numba and scipy: only once the input is known to be good

    skip_older()
    bound = binding.bind(rig)
    if pose_tables:
        from . import muscle_tables

        table_times = times if pose_table_times is None else sorted(float(t) for t in pose_table_times)
        bound = muscle_tables.tabulate(bound, table_times, volume_mode=volume_mode)
    elif any(m.muscle.stored_pose_table is not None for m in bound.muscles):
        from . import muscle_tables

        bound = muscle_tables.restore(bound, volume_mode=volume_mode)
    skip_older()  # the objects of the kernels bind loaded
    others = OtherPrims(rig.skel_root, exclude=[skin.path for skin in rig.skins], file=str(input_path))
    with atomic_output(output_path, inputs=inputs) as tmp:
        layer = new_layer_over(stage, tmp, final_path=output_path, comment="usdarm bake: time-sampled skin and muscles")
        if clip_range:  # value-clip chunks carry their own range (UsdUtils.StitchClips needs it)
            layer.startTimeCode, layer.endTimeCode = times[0], times[-1]
        with ProgressBar(len(times), label="bake", enabled=progress) as bar:
            # frames are written as they are evaluated: only those in flight stay in memory
            frames = bake_frames(bound, times, volume_mode=volume_mode, progress=bar.advance, previews=previews,
                                 as_written=True)
            report = write_bake(layer, bound, frames, others=others)
        layer.Save()
    return report
