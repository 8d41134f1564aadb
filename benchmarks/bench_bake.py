"""Bake speed against UsdSkel's BakeSkinning, at 1x, 4x and 16x the skin's vertices (run by hand; not a test).

    python benchmarks/bench_bake.py --json bench.json                 # the built-in sample
    python benchmarks/bench_bake.py --asset body.usdc --joint-map map.json --side L --json out.json
    python benchmarks/bench_bake.py --subdivide 1 --frames 12 --repeat 3 --json quick.json

In one process, for each size (the skin Loop-subdivided 0, 1, ... K times; joint weights carried
over by the subdivision's own stencil, then cut back to the four largest and renormalized):

  usdskel  UsdSkel.BakeSkinning of the same stage and frames, into the session layer
  global   usdarm's bake without muscles (Evaluator(muscles=False): linear blend skinning with the
           same weights), into an anonymous layer
  full     usdarm's full bake (muscles, true-volume hold, previews, skin on the muscles), into an
           anonymous layer

each repeated (--repeat, at least 5 by default; the median is reported) after one warm-up run.
The skin is bound once by usdarm.binding.bind and its weights are authored on the in-memory
stage, so all three bakes deform with identical joint weights. What is timed is the bake itself:
BakeSkinning's whole call (it reads the stage, skins, writes), and for usdarm the Evaluator, every
frame and write_bake into the layer; reading the rig and binding it (bind-time work, done once per
rig) are timed apart (rig_s, bind_s). Peak memory is the process's high-water mark (VmHWM), reset
before each bake where Linux allows, so each bake's peak is its own; but this process also holds
every size's stages and rigs, so the memory target is measured as a user meets it: at each size
the stage is written to a .usdc file and `usdarm bake` runs on it in a fresh process (bake_process:
its VmHWM, and its whole run's seconds, reading, binding and saving included).

JSON keys: ratio_full_vs_usdskel, ratio_global_vs_usdskel, eval_fps (Evaluator frames per second,
2 threads), first_frame_s (a fresh `usdarm bake --start T --end T` process's wall time) and
usdskel_process_s (a fresh python doing UsdSkel.BakeSkinning of that frame, same file),
muscle_ms_per_frame and skin_ms_per_frame (one thread) (all at 1x), by_size (per size: vertices,
times, ratios, peaks, bake_process, and the keys before), scaling (time at the largest size over 1x, per bake), peak_rss_mb (the
process's), memory (input and output data, the target's limit), targets (each target and whether
it is met), accuracy (--accuracy: every muscle's true-volume and preview-mesh volume drift over the
animation at 1x), skin_accuracy (--accuracy), machine, command, pose_tables and tabulate_s.
Pose tables (default; --no-pose-tables: none): the stage is bound as `usdarm bind` binds it, the
muscles' pose tables stored with the binding (tabulated once, tabulate_s, not in bind_s), so the
full bake, `usdarm bake` in its own process, the first frame and --accuracy interpolate them
(the full bake's bind_s includes restoring them, muscle_tables.restore); the subdivided stages
carry the same tables (they depend on the muscles and joints alone).
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import json
import os
import platform
import resource
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

import usdarm  # noqa: F401  (registers the schema first)
from usdarm import bake, binding, tokens
from usdarm.kernels import meshes as kmeshes
from usdarm.rig import Rig

INFLUENCES = 4


# --------------------------------------------------------------------------- memory


def _status_mb(key: str) -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def _reset_peak() -> bool:
    """Reset VmHWM to the current RSS (Linux >= 4.0); False where that is not possible."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


#: Run in a fresh interpreter by bake_process: the CLI's bake, then the process's peak memory.
_BAKE_AND_REPORT_PEAK = """
import sys
from usdarm import cli
code = cli.main(sys.argv[1:])
with open("/proc/self/status") as f:
    peak = next((int(line.split()[1]) for line in f if line.startswith("VmHWM:")), -1)
print("VmHWM_kB", peak)
sys.exit(code)
"""


def bake_process(stage: Usd.Stage, times: list[float], threads: int | None) -> dict:
    """``usdarm bake`` of ``stage`` (flattened to a .usdc file) in a fresh process:
    {"seconds", "peak_rss_mb", "input_file_mb", "output_file_mb"}."""
    import subprocess
    import tempfile

    with tempfile.TemporaryDirectory(prefix="usdarm-bench-") as folder:
        source, baked = Path(folder) / "input.usdc", Path(folder) / "baked.usdc"
        stage.Flatten().Export(str(source))
        env = dict(os.environ)
        if threads is not None:
            env["USDARM_BAKE_THREADS"] = str(threads)
        command = [sys.executable, "-c", _BAKE_AND_REPORT_PEAK, "bake", "-q", str(source), "-o", str(baked),
                   "--start", repr(float(times[0])), "--end", repr(float(times[-1]))]
        t0 = time.perf_counter()
        done = subprocess.run(command, env=env, capture_output=True, text=True)
        seconds = time.perf_counter() - t0
        if done.returncode != 0:
            raise RuntimeError(f"usdarm bake failed ({done.returncode}): {done.stderr.strip()}")
        peak_kb = int(done.stdout.split("VmHWM_kB")[-1].split()[0])
        return {"seconds": seconds, "peak_rss_mb": peak_kb / 1024.0,
                "input_file_mb": source.stat().st_size / 2**20, "output_file_mb": baked.stat().st_size / 2**20}


def _peak_mb() -> float:
    value = _status_mb("VmHWM")
    if np.isfinite(value):
        return value
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


# --------------------------------------------------------------------------- stages


def sample_stage() -> Usd.Stage:
    from usdarm.sample_arm import stage as sample

    stage = Usd.Stage.CreateInMemory()
    sample.build_sample(stage)
    return stage


def asset_stage(path: Path, joint_map: Path | None, side: str | None) -> Usd.Stage:
    """The asset with usdarm's muscles fitted (usdarm.fit), as an anonymous layer over it."""
    try:
        from usdarm import fit
    except ImportError:
        sys.exit("bench_bake.py: --asset needs usdarm.fit (`usdarm rig`), which this checkout does not have "
                 "yet; rig the asset with `usdarm rig` once it lands, or bench the built-in sample (no --asset)")
    stage = Usd.Stage.Open(str(path))
    rig0 = Rig(stage, file=str(path))
    roles, side, _, _ = fit.resolve_roles(rig0.joints, joint_map, side, file=str(path))
    layer = Sdf.Layer.CreateAnonymous("rigged.usda")
    layer.subLayerPaths.append(stage.GetRootLayer().identifier)
    # the asset's stage metadata, which `usdarm bake` of the flattened stage (bake_process,
    # first_frame) checks (a default prim, metersPerUnit, upAxis) and its time range
    source = stage.GetRootLayer().pseudoRoot
    for key in ("defaultPrim", "metersPerUnit", "upAxis", "startTimeCode", "endTimeCode", "timeCodesPerSecond",
                "framesPerSecond"):
        if source.HasInfo(key):
            layer.pseudoRoot.SetInfo(key, source.GetInfo(key))
    fit.rig_stage(stage, layer, roles=roles, side=side, file=str(path))
    return Usd.Stage.Open(layer)


def bind_in_memory(stage: Usd.Stage, pose_tables: bool = False) -> float:
    """usdarm.binding.bind, its joint weights, muscle binding and rest previews authored on the
    stage, and with pose_tables the muscles' pose tables over its animation (what `usdarm bind`
    writes; without them, `usdarm bind --no-pose-tables`). Returns the tabulation's seconds."""
    bound = binding.bind(Rig(stage))
    seconds = 0.0
    if pose_tables:
        from usdarm import muscle_tables

        t0 = time.perf_counter()
        bound = muscle_tables.tabulate(bound)
        seconds = time.perf_counter() - t0
    with Sdf.ChangeBlock():
        bake.write_binding(stage.GetRootLayer(), bound, previews=True, pose_tables=pose_tables)
    return seconds


# --------------------------------------------------------------------------- Loop subdivision


def loop_stencil(n_points: int, triangles: np.ndarray) -> tuple[scipy.sparse.csr_matrix, np.ndarray]:
    """One Loop subdivision step: (S (n + e, n) sparse, new triangles (4t, 3)); new points = S @ points.

    Even (old) vertices: (1 - k beta) v + beta * sum of neighbours (Warren's beta: 3/16 for k = 3,
    3 / (8 k) otherwise); odd (edge) vertices: 3/8 (a + b) + 1/8 (c + d). Boundary edges and
    vertices use the curve rules 1/2 (a + b) and 3/4 v + 1/8 (b0 + b1). Rows sum to 1, so skinning
    weights carried by S keep summing to 1.
    """
    t = len(triangles)
    half = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    opposite = np.concatenate([triangles[:, 2], triangles[:, 0], triangles[:, 1]])
    key = np.sort(half, axis=1)
    edges, inverse, per_edge = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    e = len(edges)
    boundary_edge = per_edge == 1
    rows, cols, vals = [], [], []
    # odd vertices
    odd = n_points + np.arange(e)
    w_end = np.where(boundary_edge, 0.5, 3.0 / 8.0)
    rows += [odd, odd]
    cols += [edges[:, 0], edges[:, 1]]
    vals += [w_end, w_end]
    interior_half = ~boundary_edge[inverse]
    rows.append(n_points + inverse[interior_half])
    cols.append(opposite[interior_half])
    vals.append(np.full(int(interior_half.sum()), 1.0 / 8.0))
    # even vertices
    neighbours = np.concatenate([edges, edges[:, ::-1]])
    valence = np.bincount(neighbours[:, 0], minlength=n_points).astype(np.float64)
    boundary_vertex = np.zeros(n_points, dtype=bool)
    boundary_vertex[edges[boundary_edge].reshape(-1)] = True
    k = np.maximum(valence, 1.0)
    beta = np.where(k == 3, 3.0 / 16.0, 3.0 / (8.0 * k))
    inner = ~boundary_vertex[neighbours[:, 0]]
    rows.append(neighbours[inner, 0])
    cols.append(neighbours[inner, 1])
    vals.append(beta[neighbours[inner, 0]])
    on_boundary = np.concatenate([boundary_edge, boundary_edge])
    rows.append(neighbours[on_boundary, 0])
    cols.append(neighbours[on_boundary, 1])
    vals.append(np.full(int(on_boundary.sum()), 1.0 / 8.0))
    used = valence > 0
    centre = np.where(boundary_vertex, 0.75, 1.0 - k * beta)
    centre = np.where(used, centre, 1.0)
    rows.append(np.arange(n_points))
    cols.append(np.arange(n_points))
    vals.append(centre)
    stencil = scipy.sparse.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n_points + e, n_points)
    )
    mid = (n_points + inverse).reshape(3, t).T  # midpoints of edges (0,1), (1,2), (2,0)
    a, b, c = triangles.T
    ab, bc, ca = mid.T
    new = np.concatenate([np.stack([a, ab, ca], 1), np.stack([b, bc, ab], 1), np.stack([c, ca, bc], 1),
                          np.stack([ab, bc, ca], 1)])
    return stencil, new


def top_influences(dense: np.ndarray, k: int = INFLUENCES) -> tuple[np.ndarray, np.ndarray]:
    """(indices (n, k) int32, weights (n, k) float32): the k largest of dense (n, J) rows, renormalized."""
    order = np.argsort(-dense, axis=1, kind="stable")[:, :k]
    weights = np.take_along_axis(dense, order, axis=1)
    total = weights.sum(axis=1, keepdims=True)
    weights = np.divide(weights, total, out=np.zeros_like(weights), where=total > 0)
    order = np.where(weights > 0, order, 0)
    return order.astype(np.int32), weights.astype(np.float32)


def subdivided_stage(base: Usd.Stage, levels: int) -> Usd.Stage:
    """A copy of ``base`` (bound in memory) with every skin Loop-subdivided ``levels`` times.

    Points and float vertex primvars (joint weights, the rig's muscle eligibility) are carried by
    the stencil; the muscle binding (arm:*) is removed so that bind recomputes it on the new
    vertices; other primvars and normals are blocked (they would not match the new vertices).
    """
    layer = Sdf.Layer.CreateAnonymous("subdivided.usda")
    layer.TransferContent(base.GetRootLayer())
    stage = Usd.Stage.Open(layer)
    rig = Rig(base)
    for skin in rig.skins:
        triangles, _ = kmeshes.triangulate_faces(skin.face_vertex_counts, skin.face_vertex_indices)
        n = len(skin.points)
        stencil = scipy.sparse.identity(n, format="csr")
        for _ in range(levels):
            step, triangles = loop_stencil(stencil.shape[0], triangles)
            stencil = (step @ stencil).tocsr()
        points = stencil @ skin.points
        b = skin.authored
        dense = np.zeros((n, len(skin.joint_order)))
        np.add.at(dense, (np.repeat(np.arange(n), b.joint_indices.shape[1]), b.joint_indices.reshape(-1)),
                  b.joint_weights.reshape(-1).astype(np.float64))
        indices, weights = top_influences(stencil @ dense)
        prim = base.GetPrimAtPath(skin.path)
        spec = Sdf.CreatePrimInLayer(layer, Sdf.Path(skin.path))
        binding_names = {f"primvars:{name}" for name in tokens.SKIN_PRIMVARS}
        with Sdf.ChangeBlock():
            for name in binding_names & set(spec.properties.keys()):
                spec.RemoveProperty(spec.properties[name])

        def author(name, type_name, value, *, interpolation=None, element_size=None):
            attr = spec.attributes.get(name) or Sdf.AttributeSpec(spec, name, type_name)
            attr.default = value
            if interpolation:
                attr.SetInfo("interpolation", interpolation)
            if element_size:
                attr.SetInfo("elementSize", element_size)

        author("points", Sdf.ValueTypeNames.Point3fArray, Vt.Vec3fArray.FromNumpy(points.astype(np.float32)))
        author("faceVertexCounts", Sdf.ValueTypeNames.IntArray, Vt.IntArray.FromNumpy(np.full(len(triangles), 3, np.int32)))
        author("faceVertexIndices", Sdf.ValueTypeNames.IntArray,
               Vt.IntArray.FromNumpy(np.ascontiguousarray(triangles.reshape(-1), dtype=np.int32)))
        author("primvars:skel:jointIndices", Sdf.ValueTypeNames.IntArray,
               Vt.IntArray.FromNumpy(np.ascontiguousarray(indices.reshape(-1))), interpolation="vertex",
               element_size=INFLUENCES)
        author("primvars:skel:jointWeights", Sdf.ValueTypeNames.FloatArray,
               Vt.FloatArray.FromNumpy(np.ascontiguousarray(weights.reshape(-1))), interpolation="vertex",
               element_size=INFLUENCES)
        for attr in prim.GetAttributes():
            name = attr.GetName()
            if name.startswith("primvars:skel:") or name in binding_names:
                continue  # weights: above; the muscle binding: recomputed by bind
            if not (name.startswith("primvars:") or name == "normals"):
                continue
            pv = UsdGeom.Primvar(attr)
            value = attr.Get()
            if name.startswith("primvars:") and pv.GetInterpolation() == UsdGeom.Tokens.vertex and value is not None:
                array = np.asarray(value)
                if array.dtype.kind == "f" and array.size % n == 0:
                    carried = stencil @ array.reshape(n, -1).astype(np.float64)
                    author(name, attr.GetTypeName(), type(value).FromNumpy(np.ascontiguousarray(
                        carried.reshape((-1,) + array.shape[1:]).astype(array.dtype))))
                    continue
            spec_attr = spec.attributes.get(name) or Sdf.AttributeSpec(spec, name, attr.GetTypeName())
            spec_attr.default = Sdf.ValueBlock()
    return stage


# --------------------------------------------------------------------------- bakes


class UsdSkelBake:
    """UsdSkel.BakeSkinning of a stage's SkelRoot over the frames, into its session layer."""

    def __init__(self, stage: Usd.Stage, times: list[float]):
        self.stage = stage
        self.root = UsdSkel.Root(next(p for p in stage.Traverse() if p.IsA(UsdSkel.Root)))
        self.interval = Gf.Interval(times[0], times[-1])
        self.session = stage.GetSessionLayer()

    def __call__(self) -> None:
        self.stage.SetEditTarget(Usd.EditTarget(self.session))
        if not UsdSkel.BakeSkinning(self.root, self.interval):
            raise RuntimeError("UsdSkel.BakeSkinning failed")

    def clear(self) -> None:
        self.session.Clear()
        self.stage.SetEditTarget(Usd.EditTarget(self.stage.GetRootLayer()))


class UsdArmBake:
    """usdarm's bake of a bound rig (global only or full) into a new anonymous layer."""

    def __init__(self, stage: Usd.Stage, times: list[float], *, muscles: bool, threads: int | None,
                 volume_mode: str | None = None, slide_iterations: int | None = None, pose_tables: bool = False):
        t0 = time.perf_counter()
        self.rig = Rig(stage)
        self.rig_s = time.perf_counter() - t0
        if slide_iterations is not None:  # --variants: the rig as if authored with this arm:slideIterations
            for skin in self.rig.skins:
                if skin.settings is not None:
                    skin.settings = dataclasses.replace(skin.settings, slide_iterations=slide_iterations)
        self.volume_mode = volume_mode
        t0 = time.perf_counter()
        self.bound = binding.bind(self.rig)
        if pose_tables and muscles:  # the stage's stored pose tables, as a bake of a bound layer restores them
            from usdarm import muscle_tables

            self.bound = muscle_tables.restore(self.bound, volume_mode=volume_mode)
        self.bind_s = time.perf_counter() - t0
        self.times, self.muscles, self.threads = times, muscles, threads
        self.layer = None

    def __call__(self) -> None:
        self.layer = Sdf.Layer.CreateAnonymous("bake.usda")
        bake.write_bake(self.layer, self.bound, bake.bake_frames(self.bound, self.times, muscles=self.muscles,
                                                               threads=self.threads, volume_mode=self.volume_mode))

    def clear(self) -> None:
        self.layer = None


def time_bakes(bakes: dict, repeat: int) -> tuple[dict, dict]:
    """Seconds of each run and the peak memory of each bake: one warm-up each, then ``repeat``
    rounds in which every bake runs once (interleaved, so a change of the machine's load shows in
    all of them alike)."""
    seconds = {name: [] for name in bakes}
    peaks = {name: 0.0 for name in bakes}
    for round_ in range(repeat + 1):
        for name, run in bakes.items():
            gc.collect()
            _reset_peak()
            t0 = time.perf_counter()
            run()
            dt = time.perf_counter() - t0
            peaks[name] = max(peaks[name], _peak_mb())
            run.clear()
            if round_:  # round 0 warms up (numba's cache, USD's caches)
                seconds[name].append(dt)
    return seconds, peaks


def data_mb(stage: Usd.Stage, bound: binding.BoundRig, frames: int) -> tuple[float, float]:
    """(input, output) data in MB: skin points, topology, weights and muscle binding in; every
    frame's skin points and extents and muscle previews out (float32, as authored)."""
    inp = out = 0
    for bound_skin in bound.skins:
        skin = bound_skin.skin
        n = len(skin.points)
        inp += n * 12 + skin.face_vertex_indices.size * 4 + skin.face_vertex_counts.size * 4
        inp += bound_skin.joint_indices.size * 8
        if bound_skin.muscles is not None:
            inp += n * (4 + 4 + 12 + 4 + 4)
        out += frames * (n * 12 + 24)
    for muscle in bound.muscles:
        out += frames * (len(muscle.preview_rest_points) * 12 + 24 + 4)
    return inp / 2**20, out / 2**20


# --------------------------------------------------------------------------- frame rate, first frame, layers

#: Run in a fresh interpreter by first_frame_usdskel: UsdSkel.BakeSkinning of one frame, the
#: whole process timed by the caller (python, USD's import, opening the stage, the bake).
_USDSKEL_ONE_FRAME = """
import sys
from pxr import Gf, Usd, UsdSkel
stage = Usd.Stage.Open(sys.argv[1])
root = UsdSkel.Root(next(p for p in stage.Traverse() if p.IsA(UsdSkel.Root)))
t = float(sys.argv[2])
if not UsdSkel.BakeSkinning(root, Gf.Interval(t, t)):
    sys.exit("UsdSkel.BakeSkinning failed")
"""


def eval_fps(bound: binding.BoundRig, times: list[float], threads: int = 2, repeat: int = 3) -> float:
    """Evaluator frames per second with ``threads`` frame threads: one Evaluator (its preparation
    not timed, its state reuse emptied before each run), every frame evaluated by a pool, nothing
    written; the best of ``repeat`` runs after a warm-up frame."""
    from concurrent.futures import ThreadPoolExecutor

    from usdarm.evaluate import Evaluator

    Evaluator(bound).evaluate(times[0])
    best = float("inf")
    for _ in range(repeat):
        evaluator = Evaluator(bound)
        with ThreadPoolExecutor(max_workers=threads) as pool:
            t0 = time.perf_counter()
            for _frame in pool.map(evaluator.evaluate, times):
                pass
            best = min(best, time.perf_counter() - t0)
    return len(times) / best


def first_frame(stage: Usd.Stage, time_code: float) -> dict:
    """Whole-process seconds of one frame, each in a fresh process on the same .usdc file (the
    stage flattened, its binding authored): ``usdarm bake --start T --end T`` (first_frame_s) and
    a python doing UsdSkel.BakeSkinning of that frame (usdskel_process_s)."""
    import subprocess
    import tempfile

    with tempfile.TemporaryDirectory(prefix="usdarm-bench-") as folder:
        source, baked = Path(folder) / "input.usdc", Path(folder) / "baked.usdc"
        stage.Flatten().Export(str(source))
        t = repr(float(time_code))
        usdarm_command = [sys.executable, "-m", "usdarm", "bake", "-q", str(source), "-o", str(baked),
                          "--start", t, "--end", t]
        usdskel_command = [sys.executable, "-c", _USDSKEL_ONE_FRAME, str(source), t]
        seconds = {}
        for name, command in (("first_frame_s", usdarm_command), ("usdskel_process_s", usdskel_command)):
            t0 = time.perf_counter()
            done = subprocess.run(command, capture_output=True, text=True)
            seconds[name] = time.perf_counter() - t0
            if done.returncode != 0:
                raise RuntimeError(f"{name} failed ({done.returncode}): {done.stderr.strip()}")
    return seconds


def layer_ms_per_frame(bound: binding.BoundRig, times: list[float]) -> dict:
    """The muscle layer's and the skin layer's milliseconds per frame, one thread: an Evaluator's
    muscle_state calls (the paper's rule, the volume hold, the previews) against the rest of
    evaluate (skeleton query, skin passes, normals), after one warm-up frame."""
    from usdarm.evaluate import Evaluator

    evaluator = Evaluator(bound)
    evaluator.evaluate(times[0])
    evaluator = Evaluator(bound)  # its own state reuse starts empty, as a bake's does
    spent = [0.0]
    exact = evaluator.muscle_state

    def timed(muscle, skinning, activation=0.0):
        t0 = time.perf_counter()
        try:
            return exact(muscle, skinning, activation)
        finally:
            spent[0] += time.perf_counter() - t0

    evaluator.muscle_state = timed
    t0 = time.perf_counter()
    for t in times:
        evaluator.evaluate(t)
    total = time.perf_counter() - t0
    return {"muscle_ms_per_frame": spent[0] / len(times) * 1e3,
            "skin_ms_per_frame": (total - spent[0]) / len(times) * 1e3}


# --------------------------------------------------------------------------- accuracy


def fine_spacing(shape) -> float:
    """A reference grid for a muscle's true volume: 120 cells along its longest side (the design
    resolution of polygonize.true_volume), or 6 cells across its thinnest radius where finer (at 120
    the brachioradialis' 0.4 cm tendon end has 1.4 cells across, and its rest volume is off by
    -2.1 %; at 6 per radius by -0.07 %)."""
    from usdarm.kernels import muscles as kmuscles
    from usdarm.kernels import polygonize as kpolygonize

    box = shape.bounds(shape.threshold)
    sizes = shape.axes[1:] if isinstance(shape, kmuscles.EllipsoidShape) else shape.radii
    return min(float(np.max(box[1] - box[0])) / kpolygonize.TRUE_VOLUME_RESOLUTION, float(np.min(sizes)) / 6.0)


def accuracy(bound: binding.BoundRig, times: list[float], threads: int | None) -> dict:
    """Per muscle over the animation, the worst drift from rest of: its true volume at the design
    resolution (polygonize.true_volume, 120 cells) and on the finer reference grid (fine_spacing), the
    volume the bake reports (the hold's lattice measure), its preview mesh's volume (against the
    rest preview's) and the paper's rule alone."""
    from concurrent.futures import ThreadPoolExecutor

    from usdarm.kernels import polygonize as kpolygonize

    frames = bake.bake_rig_frames(bound, times, threads=threads)
    worst = lambda d: float(d[np.argmax(np.abs(d))])  # noqa: E731
    out = {}
    with ThreadPoolExecutor(max(1, bake.bake_threads())) as pool:
        for m, muscle in enumerate(bound.muscles):
            shapes = [f.muscle_shapes[m] for f in frames]
            h = fine_spacing(muscle.shape)
            fine = lambda shape: kmeshes.closed_mesh_volume(*kpolygonize.polygonize(shape, spacing=h))  # noqa: E731
            true = np.array(list(pool.map(kpolygonize.true_volume, shapes))) / kpolygonize.true_volume(muscle.shape) - 1.0
            true_fine = np.array(list(pool.map(fine, shapes))) / fine(muscle.shape) - 1.0
            rest_mesh = kmeshes.closed_mesh_volume(muscle.preview_rest_points, muscle.preview_triangles)
            preview = np.array([kmeshes.closed_mesh_volume(f.muscle_points[m], muscle.preview_triangles) for f in frames])
            out[muscle.spec.name] = {
                "true_volume_120_drift_max": worst(true),
                "true_volume_fine_drift_max": worst(true_fine), "fine_spacing": h,
                "reported_drift_max": worst(np.array([f.muscle_volumes[m] for f in frames]) / muscle.rest_volume - 1.0),
                "preview_mesh_drift_max": worst(preview / rest_mesh - 1.0),
                "paper_rule_drift_max": worst(np.array([f.paper_volumes[m] for f in frames]) / muscle.rest_volume - 1.0),
                "within_1pct_fine": bool(np.abs(true_fine).max() <= 0.01),
            }
            print(f"    {muscle.spec.name:16s} true volume {worst(true_fine) * 100:+.3f}% (at 120: {worst(true) * 100:+.3f}%)"
                  f"   preview mesh {out[muscle.spec.name]['preview_mesh_drift_max'] * 100:+.3f}%", flush=True)
    return out


def skin_accuracy(stage: Usd.Stage, bound, times: list[float], *, sample: bool) -> dict:
    """The arm skin's worst over the frames (usdarm.skin_quality), usdarm and plain LBS with the
    same weights: crossing faces beyond the rest mesh's, muscle preview vertices outside the skin,
    arm edge stretch (max, p99.9), closed volume; and the biceps side at every frame."""
    from usdarm import skin_quality

    # the sample's anterior is +Z, its biceps side within 8 cm of the humerus (tools/skin_report.py)
    anterior = np.array([0.0, 0.0, 1.0]) if sample else skin_quality.default_anterior(stage, bound.rig)
    rows = skin_quality.compare(bound, times, anterior, max_radius=8.0 if sample else None)
    out = {}
    for name, k in (("usdarm", 0), ("lbs", 1)):
        out[name] = skin_quality.worst_of([r[k] for r in rows])
        out[name]["front_by_frame"] = [r[k].front for r in rows]
    for name in out:
        print(f"    skin {name}: " + ", ".join(f"{k} {v:.4g}" for k, v in out[name].items() if k != "front_by_frame"), flush=True)
    return out


# --------------------------------------------------------------------------- main


def machine() -> dict:
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            model = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    import numba

    from pxr import Usd as _Usd

    return {
        "cpu": model, "cpus": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "python": platform.python_version(), "usd": ".".join(map(str, _Usd.GetVersion())), "numba": numba.__version__,
        "numpy": np.__version__, "bake_threads": bake.bake_threads(),
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--asset", type=Path, default=None, help="any UsdSkel asset (rigged by usdarm.fit)")
    parser.add_argument("--joint-map", type=Path, default=None, help="role -> joint JSON for --asset")
    parser.add_argument("--side", choices=["L", "R", "l", "r"], default=None, help="which arm of --asset")
    parser.add_argument("--subdivide", type=int, default=2, metavar="K",
                        help="largest number of Loop subdivisions (default 2: 1x, 4x and 16x the vertices)")
    parser.add_argument("--frames", type=int, default=None, metavar="N", help="the first N frames (default all)")
    parser.add_argument("--repeat", type=int, default=5, help="timed runs per bake after a warm-up (median; default 5)")
    parser.add_argument("--threads", type=int, default=None, help="usdarm's frame threads (default: the CPUs)")
    parser.add_argument("--variants", action="store_true",
                        help="also time the full bake with the paper's volume rule only (--volume-mode paperRule), "
                             "without skin sliding (arm:slideIterations 0), and with neither")
    parser.add_argument("--accuracy", action="store_true", help="also measure every muscle's volume drift at 1x")
    parser.add_argument("--pose-tables", action=argparse.BooleanOptionalAction, default=True,
                        help="the stages bound with their muscles' pose tables stored, as `usdarm bind` writes them "
                             "(default; tabulated once, tabulate_s), which the full bake, `usdarm bake` and the "
                             "accuracy restore; --no-pose-tables: bound as `usdarm bind --no-pose-tables`, every "
                             "frame held exactly")
    parser.add_argument("--json", type=Path, required=True, metavar="OUT", help="where to write the results")
    args = parser.parse_args(argv)
    if args.asset is None and (args.joint_map is not None or args.side is not None):
        parser.error("--joint-map and --side need --asset")

    load_before = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    base = asset_stage(args.asset, args.joint_map, args.side) if args.asset else sample_stage()
    tabulate_s = bind_in_memory(base, pose_tables=args.pose_tables)
    times = Rig(base).time_codes()
    if args.frames is not None:
        times = times[: args.frames]

    by_size = []
    input_output = None
    for level in range(args.subdivide + 1):
        stage = base if level == 0 else subdivided_stage(base, level)
        if level:
            # the muscle binding of the new vertices (weights as carried over); the muscles' pose
            # tables are carried with the rest of the stage (they depend on the muscles and joints alone)
            bind_in_memory(stage)
        vertices = sum(len(s.points) for s in Rig(stage).skins)
        print(f"[{level}] {vertices} vertices, {len(times)} frames", flush=True)
        full_bake = UsdArmBake(stage, times, muscles=True, threads=args.threads, pose_tables=args.pose_tables)
        bakes = {"usdskel": UsdSkelBake(stage, times),
                 "global": UsdArmBake(stage, times, muscles=False, threads=args.threads), "full": full_bake}
        if args.variants:
            bakes["full_paper_rule"] = UsdArmBake(stage, times, muscles=True, threads=args.threads,
                                                  volume_mode="paperRule")
            bakes["full_no_slide"] = UsdArmBake(stage, times, muscles=True, threads=args.threads, slide_iterations=0)
            bakes["full_paper_rule_no_slide"] = UsdArmBake(stage, times, muscles=True, threads=args.threads,
                                                           volume_mode="paperRule", slide_iterations=0)
        runs, peaks = time_bakes(bakes, args.repeat)
        med = {name: statistics.median(v) for name, v in runs.items()}
        rig, rig_s, bind_s = full_bake.rig, full_bake.rig_s, full_bake.bind_s
        usdskel_peak, glob_peak, full_peak = peaks["usdskel"], peaks["global"], peaks["full"]
        for name in med:
            if name.startswith("full_"):
                print(f"    {name:26s} {med[name] * 1e3:8.1f} ms ({med[name] / med['usdskel']:.2f}x)", flush=True)
        in_mb, out_mb = data_mb(stage, full_bake.bound, len(times))
        input_output = (in_mb, out_mb)
        process = bake_process(stage, times, args.threads)
        layers = layer_ms_per_frame(full_bake.bound, times)
        fps = eval_fps(full_bake.bound, times, threads=2)
        one_frame = first_frame(stage, times[0])
        print(f"    eval_fps {fps:.1f} (2 threads)   muscle layer {layers['muscle_ms_per_frame']:.1f} ms/frame   "
              f"skin layer {layers['skin_ms_per_frame']:.1f} ms/frame (1 thread)   first frame "
              f"{one_frame['first_frame_s']:.2f} s (UsdSkel's process {one_frame['usdskel_process_s']:.2f} s)", flush=True)
        by_size.append({
            "subdivisions": level, "vertices": vertices, "frames": len(times),
            "times_s": med, "runs_s": runs,
            "ratios": {f"{name}_vs_usdskel": med[name] / med["usdskel"] for name in med if name != "usdskel"},
            "peak_rss_mb": peaks,
            "rig_s": rig_s, "bind_s": bind_s, "input_mb": in_mb, "output_mb": out_mb,
            "bake_process": process, "limit_mb": 2.0 * (in_mb + out_mb) + 300.0,
            "eval_fps": fps, **layers, **one_frame,
        })
        print(f"    usdskel {med['usdskel'] * 1e3:8.1f} ms   global {med['global'] * 1e3:8.1f} ms "
              f"({med['global'] / med['usdskel']:.2f}x)   full {med['full'] * 1e3:8.1f} ms "
              f"({med['full'] / med['usdskel']:.2f}x)   peak {max(usdskel_peak, glob_peak, full_peak):.0f} MB in this "
              f"process; usdarm bake alone {process['peak_rss_mb']:.0f} MB (limit {2.0 * (in_mb + out_mb) + 300.0:.0f}), "
              f"{process['seconds']:.1f} s", flush=True)
        del bakes, full_bake
        if level:
            del stage, rig
        gc.collect()

    first, last = by_size[0], by_size[-1]
    scaling = {name: last["times_s"][name] / first["times_s"][name] for name in first["times_s"]}
    growth = last["vertices"] / first["vertices"]
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    in_mb, out_mb = input_output
    limit = 2.0 * (in_mb + out_mb) + 300.0
    # the target: every size's `usdarm bake` in its own process within its own limit
    usdarm_peak = by_size[-1]["bake_process"]["peak_rss_mb"]
    within = all(s["bake_process"]["peak_rss_mb"] <= s["limit_mb"] for s in by_size)
    in_process_peak = max(max(s["peak_rss_mb"]["global"], s["peak_rss_mb"]["full"]) for s in by_size)
    result = {
        "pose_tables": args.pose_tables, "tabulate_s": tabulate_s,
        "ratio_full_vs_usdskel": first["ratios"]["full_vs_usdskel"],
        "ratio_global_vs_usdskel": first["ratios"]["global_vs_usdskel"],
        "eval_fps": first["eval_fps"], "first_frame_s": first["first_frame_s"],
        "usdskel_process_s": first["usdskel_process_s"], "muscle_ms_per_frame": first["muscle_ms_per_frame"],
        "skin_ms_per_frame": first["skin_ms_per_frame"],
        "by_size": by_size,
        "scaling": {"vertices": growth, **scaling},
        "peak_rss_mb": peak,
        "memory": {"largest_input_mb": in_mb, "largest_output_mb": out_mb, "limit_mb": limit,
                   "usdarm_bake_peak_mb": usdarm_peak, "in_process_bake_peak_mb": in_process_peak},
        "targets": {
            "full_le_8x_usdskel": first["ratios"]["full_vs_usdskel"] <= 8.0,
            "eval_fps_ge_30": first["eval_fps"] >= 30.0,
            "first_frame_le_1s": first["first_frame_s"] <= 1.0,
            "global_le_1x_usdskel": first["ratios"]["global_vs_usdskel"] <= 1.0,
            f"{growth:.0f}x_vertices_full_le_{1.125 * growth:.0f}x_time": scaling["full"] <= 1.125 * growth,
            f"{growth:.0f}x_vertices_global_le_{1.125 * growth:.0f}x_time": scaling["global"] <= 1.125 * growth,
            # the largest size is the memory target proper (memory that grows with the data); at 1x
            # the data is ~20 MB and the runtime itself (Python, USD, numba's loaded kernels) is ~330
            "peak_memory_le_limit": usdarm_peak <= by_size[-1]["limit_mb"],
            "peak_memory_le_limit_every_size": within,
        },
        "machine": {**machine(), "load_average_before": load_before},
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
    }
    if args.accuracy:
        bound = binding.bind(Rig(base))
        if args.pose_tables:
            from usdarm import muscle_tables

            bound = muscle_tables.restore(bound)
        result["accuracy"] = accuracy(bound, times, args.threads)
        result["skin_accuracy"] = skin_accuracy(base, bound, times, sample=args.asset is None)
    args.json.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: result[k] for k in ("pose_tables", "tabulate_s", "ratio_full_vs_usdskel",
                                             "ratio_global_vs_usdskel", "eval_fps",
                                             "first_frame_s", "usdskel_process_s", "muscle_ms_per_frame",
                                             "skin_ms_per_frame", "scaling",
                                             "peak_rss_mb", "targets")}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
