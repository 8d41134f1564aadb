"""Bakes past one process: frame chunks as Dask tasks, stitched with USD value clips.

``bake_chunked`` splits the bake's time codes into chunks of N consecutive time
codes, bakes each chunk as one task on Dask distributed (an embedded
``LocalCluster`` by default, or a running scheduler), and stitches the chunk
layers into one output with ``UsdUtils.StitchClips``. ``stitch`` is the second
half on its own, for chunks baked anywhere (``usdarm bake --start --end``).

What the stitched output is, on disk::

    shot.usda                  clips metadata on the SkelRoot, time range, stage metadata
      sublayers shot.topology.usda   every chunk's specs without time samples (skin and
                                     preview topology, the SkelRoot's Xform retype, bindings)
        sublayers INPUT               the rig itself, as every chunk sublayered it
    shot.manifest.usda         the clips' manifest (which attributes the clips animate)
    shot.chunks/shot.0000.usdc ...    the clips (from ``bake_chunked``), by relative path

so it plays the same points at every time as a serial ``usdarm bake`` over the
same range and still composes over the input.

Workers rebuild the rig from the input *path* (nothing large is pickled); on a
real farm every worker must see the input and the output folder at the same
absolute paths (a shared file system).
"""

from __future__ import annotations

import contextlib
import logging
import os
import shutil
import signal
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Tf, Usd, UsdUtils, Vt

from . import baked, tokens
from .errors import UsdArmError
from .files import Terminated, atomic_output, check_output, stamp_creator, terminate_as_exception

log = logging.getLogger("usdarm")
#: A logging level above every record Dask's loggers write (see _quiet_dask).
SILENT = logging.CRITICAL + 1

CHUNK_SUFFIX = ".usdc"
DEFAULT_RETRIES = 2
CLIP_SET = "default"
# Consecutive time codes are at most one frame apart (rig.time_codes keeps every
# whole frame), so a larger step between two chunks means frames nobody baked.
_MAX_STEP = 1.0 + 1e-9


# --------------------------------------------------------------------------- reports


@dataclass(frozen=True)
class Chunk:
    """One chunk layer: its file and the time codes it holds (first..last)."""

    path: Path
    first: float
    last: float

    @property
    def label(self) -> str:
        return f"time codes {self.first:g}..{self.last:g}"


@dataclass
class StitchReport:
    """What ``stitch`` wrote."""

    output: Path
    clip_path: str  # the prim holding the clips metadata (the baked SkelRoot)
    chunks: list[Chunk]  # in time order
    input: Path  # the rig every chunk sublayers
    topology: Path
    manifest: Path


@dataclass
class FarmReport:
    """What ``bake_chunked`` did, with wall-clock seconds per phase."""

    output: Path
    times: list[float]
    chunks: list[Chunk]
    workers: int | None  # None for an external scheduler
    stitch: StitchReport | None = None
    seconds: dict = field(default_factory=dict)  # startup, bake, stitch, total
    volumes: object = None  # bake.BakeReport of all chunks' frames together: the muscles' volume drift

    def summary_lines(self) -> list[str]:
        """The first line says what was baked where; then each muscle's worst volume drift over
        all chunks, as a plain bake reports it."""
        where = f"{self.workers} local workers" if self.workers else "the Dask scheduler"
        s = self.seconds
        drift = self.volumes.summary_lines()[1:] if self.volumes is not None else []
        return [
            f"baked {len(self.times)} time samples in {len(self.chunks)} chunks on {where} "
            f"(cluster {s.get('startup', 0):.1f}s, bake {s.get('bake', 0):.1f}s, stitch {s.get('stitch', 0):.1f}s)"
        ] + drift


# --------------------------------------------------------------------------- chunking


def split_times(times: list[float], chunk_frames: int) -> list[list[float]]:
    """Consecutive runs of ``chunk_frames`` time codes (the last run may be shorter)."""
    if chunk_frames < 1:
        raise UsdArmError("", "", f"chunk_frames must be >= 1, got {chunk_frames}")
    return [times[i:i + chunk_frames] for i in range(0, len(times), chunk_frames)]


def chunk_folder(output: Path) -> Path:
    """``<output_stem>.chunks`` next to ``output``."""
    output = Path(output)
    return output.parent / f"{output.stem}.chunks"


def chunk_name(output: Path, index: int) -> str:
    return f"{Path(output).stem}.{index:04d}{CHUNK_SUFFIX}"


class ChunkFailed(RuntimeError):
    """A chunk task failed on a worker (plain text, so it pickles back to the client)."""


def _bake_chunk(input_path: str, chunk_path: str, start: float, end: float, expected: list[float],
                volume_mode: str | None, pose_table_times: list[float] | None = None) -> tuple:
    """The Dask task: bake one time range of the input into one clip layer; returns (its times,
    muscle names, (F, M) volumes, (M,) rest volumes) as plain lists, for the volume report.
    pose_table_times: bake with pose tables over these times (the whole shot's); None: exact."""
    from .bake import bake_file

    try:
        report = bake_file(Path(input_path), Path(chunk_path), start=start, end=end, volume_mode=volume_mode,
                           progress=False, clip_range=True, pose_tables=pose_table_times is not None,
                           pose_table_times=pose_table_times)
    except (ChunkFailed, KeyboardInterrupt):
        raise
    except Exception as exc:  # UsdArmError does not pickle (its __init__ takes more than its args)
        raise ChunkFailed(f"{type(exc).__name__}: {exc}") from None
    if [float(t) for t in report.times] != [float(t) for t in expected]:
        raise ChunkFailed(f"the input changed during the bake: expected {len(expected)} time codes in "
                          f"[{start:g}, {end:g}], the worker found {len(report.times)}")
    return (list(map(float, report.times)), list(report.muscle_names), np.asarray(report.volumes).tolist(),
            np.asarray(report.rest_volumes).tolist())


# --------------------------------------------------------------------------- Dask


def _connect(scheduler: str | None, workers: int, scratch: Path | None = None):
    """(client, cluster or None, seconds to start): a LocalCluster unless ``scheduler`` is given.

    scratch: the workers' local directory (Dask's ``dask-scratch-space``), removed by the caller.
    """
    from dask.distributed import Client, LocalCluster

    t0 = time.perf_counter()
    if scheduler:
        from distributed.comm.addressing import parse_address
        from distributed.comm.registry import get_backend

        try:
            get_backend(parse_address(scheduler)[0])  # an unknown scheme would make Client wait for ever
            client = Client(scheduler)  # waits distributed.comm.timeouts.connect (dask config, 30s by default)
        except (OSError, TimeoutError, ValueError) as exc:
            raise UsdArmError("", "", f"cannot connect to the Dask scheduler at {scheduler}: {exc}") from None
        return client, None, time.perf_counter() - t0
    if workers < 1:
        raise UsdArmError("", "", f"--workers must be >= 1, got {workers}")
    # No dashboard, the scheduler's small HTTP server on a free port (two bakes on one host never clash),
    # and quiet workers: a chunk's error reaches the client through its future, shutdown chatter does not.
    # Worker processes start with SIGINT ignored (a disposition they inherit): Ctrl-C reaches the
    # whole process group, and only this process should answer it, by closing the cluster.
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if _main_thread() else None
    try:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                               scheduler_kwargs={"dashboard_address": "127.0.0.1:0"}, silence_logs=SILENT,
                               local_directory=None if scratch is None else str(scratch))
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    try:
        client = Client(cluster)
    except BaseException:
        cluster.close()
        raise
    return client, cluster, time.perf_counter() - t0


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


@contextlib.contextmanager
def _quiet_dask():
    """Dask logs its cluster's life at INFO; the CLI's root handler would print every line of it."""
    import distributed  # noqa: F401  (importing it configures its loggers: quiet them afterwards)

    # Above CRITICAL: a chunk's failure reaches the client through its future; what the loggers
    # would add is shutdown chatter ("Worker process still alive after 4.0 seconds, killing"),
    # some of it at CRITICAL when a signal closes the client's comm while the scheduler still
    # reports cancelled chunks to it.
    # "distributed" and every logger under it that Dask's config gives its own level
    # (distributed.client: warning, ...): those do not inherit the parent's
    loggers = [logging.getLogger("distributed")] + [
        logger for name, logger in logging.root.manager.loggerDict.items()
        if name.startswith("distributed.") and isinstance(logger, logging.Logger) and logger.level != logging.NOTSET]
    previous = [logger.level for logger in loggers]
    for logger in loggers:
        logger.setLevel(SILENT)
    try:
        yield
    finally:
        for logger, level in zip(loggers, previous):
            logger.setLevel(level)


def _run_chunks(client, jobs: list[tuple[int, list[float], Path]], *, input_path: Path, volume_mode, retries: int,
                progress: bool, pose_table_times: list[float] | None = None) -> list[tuple]:
    """Submit one task per chunk, wait for all; the first chunk that still fails raises. Returns
    each chunk's _bake_chunk result, in chunk order."""
    from dask.distributed import as_completed

    from .progress import ProgressBar

    token = f"{os.getpid()}-{time.monotonic_ns()}"
    futures, results = {}, {}
    for index, times, path in jobs:
        future = client.submit(_bake_chunk, str(input_path), str(path), times[0], times[-1], times, volume_mode,
                               pose_table_times, key=f"usdarm-chunk-{index:04d}-{token}", retries=retries, pure=False)
        futures[future] = (index, times)
    try:
        with ProgressBar(len(futures), label="chunks", enabled=progress) as bar:
            for future in as_completed(futures):
                if future.status != "finished":
                    index, times = futures[future]
                    try:
                        exc = future.exception()
                    except BaseException as cancelled:  # a cancelled future raises instead (a lost scheduler)
                        exc = cancelled
                    detail = " ".join(str(exc).split())[:300] or type(exc).__name__
                    raise UsdArmError(
                        "", "", f"chunk {index} (time codes {times[0]:g}..{times[-1]:g}) failed after "
                        f"{retries + 1} tries: {detail}", file=str(input_path))
                results[futures[future][0]] = future.result()
                bar.advance()
    finally:
        client.cancel([f for f in futures if not f.done()])
    return [results[index] for index, _, _ in jobs]


def _volume_report(chunk_volumes: list[tuple]):
    """One bake.BakeReport of every chunk's (times, names, volumes, rest volumes), in time order."""
    from .bake import BakeReport

    times = [t for chunk in chunk_volumes for t in chunk[0]]
    names = chunk_volumes[0][1] if chunk_volumes else []
    rest = np.asarray(chunk_volumes[0][3] if chunk_volumes else [], dtype=np.float64)
    volumes = np.concatenate([np.asarray(chunk[2], dtype=np.float64).reshape(len(chunk[0]), len(names))
                              for chunk in chunk_volumes]) if chunk_volumes else np.zeros((0, 0))
    return BakeReport(times=times, muscle_names=list(names), volumes=volumes, rest_volumes=rest)


def bake_chunked(input, output, *, start=None, end=None, chunk_frames: int, workers: int = 2,
                 scheduler: str | None = None, volume_mode: str | None = None, progress: bool = True,
                 retries: int = DEFAULT_RETRIES, pose_tables: bool = False) -> FarmReport:
    """``usdarm bake --chunk-frames N``: bake chunks of N time codes on Dask, stitch them with value clips.

    The chunk layers go to ``<output_stem>.chunks/<output_stem>.<i:04d>.usdc``
    beside ``output`` and stay there: the stitched output plays them by
    relative path. They are baked into a hidden folder first and swapped in
    only when every chunk and the stitch succeeded, so a failed re-bake leaves
    the previous output and its chunks as they were.

    scheduler: address of a running Dask scheduler (``tcp://host:8786``);
    None starts a LocalCluster of ``workers`` processes, one thread each.
    retries: extra tries per failed chunk before the bake fails.
    pose_tables: every chunk interpolates the muscles' states in pose tables over the whole
    shot's poses (bake.bake_file's pose_table_times), so the chunks bake what a serial
    ``usdarm bake --pose-tables`` does.
    """
    try:
        with terminate_as_exception():  # SIGTERM from a farm: clean up like Ctrl-C, then stop
            return _bake_chunked(input, output, start=start, end=end, chunk_frames=chunk_frames, workers=workers,
                                 scheduler=scheduler, volume_mode=volume_mode, progress=progress, retries=retries,
                                 pose_tables=pose_tables)
    except Terminated:
        raise KeyboardInterrupt from None


def _bake_chunked(input, output, *, start, end, chunk_frames, workers, scheduler, volume_mode, progress,
                  retries, pose_tables=False) -> FarmReport:
    from .rig import Rig, layer_stack_paths, open_stage

    t_total = time.perf_counter()
    input_path = Path(input).resolve()
    output = Path(output)
    stage = open_stage(input)
    inputs = layer_stack_paths(stage)
    target = check_output(output, inputs)
    folder = chunk_folder(target)
    for path in inputs:
        if folder == path or folder in path.parents:
            raise UsdArmError("", "", f"would replace {folder}, which holds a layer of the input", file=str(output))
    if folder.exists() and not folder.is_dir():
        raise UsdArmError("", "", f"needs the folder {folder} for its chunks, but a file is there", file=str(output))
    from .check import refuse_errors

    refuse_errors(stage, file=str(input))  # the verdict `usdarm check` gives
    times = Rig(stage, file=str(input)).time_codes(start, end)
    del stage
    runs = split_times(times, chunk_frames)

    work = Path(tempfile.mkdtemp(prefix=f".{target.stem}.chunks.tmp", dir=target.parent))
    scratch = Path(tempfile.mkdtemp(prefix="usdarm-dask-scratch-"))  # the workers' spill space, removed below
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(work, 0o777 & ~umask)  # mkdtemp's 0700 would hide the chunks from other users of the output
    report = FarmReport(output=target, times=times, chunks=[], workers=None if scheduler else workers)
    try:
        jobs = [(i, run, work / chunk_name(target, i)) for i, run in enumerate(runs)]
        import dask

        # the scheduler's and the workers' dask-scratch-space go into scratch, removed below
        with _quiet_dask(), dask.config.set({"temporary-directory": str(scratch)}):
            client, cluster, report.seconds["startup"] = _connect(scheduler, workers, scratch)
            try:
                t0 = time.perf_counter()
                chunk_volumes = _run_chunks(client, jobs, input_path=input_path, volume_mode=volume_mode,
                                            retries=retries, progress=progress,
                                            pose_table_times=times if pose_tables else None)
                report.volumes = _volume_report(chunk_volumes)
                report.seconds["bake"] = time.perf_counter() - t0
            finally:
                client.close()
                if cluster is not None:
                    cluster.close()

        t0 = time.perf_counter()

        def swap_in_chunks():  # the last step before the output itself is renamed into place
            old = None
            if folder.exists():
                old = Path(tempfile.mkdtemp(prefix=f".{target.stem}.chunks.old", dir=target.parent))
                os.replace(folder, old / folder.name)
            os.replace(work, folder)
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)

        report.stitch = _stitch(
            [path for _, _, path in jobs], target, protected=inputs,
            asset_path_of=lambda chunk: folder / chunk.name, before_commit=swap_in_chunks)
        report.seconds["stitch"] = time.perf_counter() - t0
    finally:
        if work.exists():
            shutil.rmtree(work, ignore_errors=True)
        shutil.rmtree(scratch, ignore_errors=True)
    report.chunks = [Chunk(folder / c.path.name, c.first, c.last) for c in report.stitch.chunks]
    report.seconds["total"] = time.perf_counter() - t_total
    for line in report.summary_lines():
        log.info(line)
    return report


# --------------------------------------------------------------------------- stitch


def _relative(target: Path, anchor_dir: Path) -> str:
    rel = os.path.relpath(Path(target).resolve(), Path(anchor_dir).resolve()).replace(os.sep, "/")
    return rel if rel.startswith("../") else f"./{rel}"


@dataclass
class _ChunkInfo:
    chunk: Chunk
    layer: Sdf.Layer
    clip_path: Sdf.Path
    input: Path


def _open_chunk(path: Path) -> _ChunkInfo:
    """Open one chunk layer and check that it is a usdarm bake: creator, samples, baked SkelRoot."""
    path = Path(path)
    file = str(path)
    if not path.exists():
        raise UsdArmError("", "", "does not exist", file=file)
    if path.is_dir():
        raise UsdArmError("", "", "is a directory, not a USD layer", file=file)
    try:
        layer = Sdf.Layer.FindOrOpen(str(path.resolve()))
    except Tf.ErrorException:
        layer = None
    if layer is None:
        raise UsdArmError("", "", "cannot be read as a USD layer", file=file)
    creator = str(dict(layer.customLayerData).get("creator", ""))
    if not creator.startswith(tokens.CREATOR):
        raise UsdArmError("", "", "is not a usdarm bake (no usdarm creator in customLayerData)", file=file)
    samples = layer.ListAllTimeSamples()
    if not samples:
        raise UsdArmError("", "", "is not a usdarm bake: it has no time samples", file=file)
    if len(layer.subLayerPaths) != 1:
        raise UsdArmError("", "", f"is not a usdarm bake: it has {len(layer.subLayerPaths)} sublayers, "
                          "a bake has one (its input)", file=file)
    source = Path(Sdf.ComputeAssetPathRelativeToLayer(layer, layer.subLayerPaths[0]))
    if not source.is_file():
        raise UsdArmError("", "", f"sublayers {layer.subLayerPaths[0]}, which does not exist", file=file)

    # The clip prim: the baked SkelRoot (usdarm/baked.py) that holds every time-sampled
    # attribute of the chunk, found on the chunk composed over its input.
    sampled = []
    layer.Traverse(Sdf.Path.absoluteRootPath,
                   lambda p: sampled.append(p) if p.IsPropertyPath() and layer.GetNumTimeSamplesForPath(p) else None)
    stage = Usd.Stage.Open(layer, Usd.Stage.LoadNone)
    holding = [root for root in baked.baked_skel_roots(stage) if all(p.HasPrefix(root) for p in sampled)]
    if not holding:
        raise UsdArmError("", "", "is not a usdarm bake: no baked SkelRoot (a SkelRoot whose Skeletons the bake "
                          "deactivated) holds its time samples", file=file)
    clip = holding[-1]
    return _ChunkInfo(Chunk(path, float(min(samples)), float(max(samples))), layer, clip, source.resolve())


def _check_chunks(infos: list[_ChunkInfo]) -> list[_ChunkInfo]:
    """Same input, clip prim and time rate; sorted by time, no overlap, no missing frames."""
    first = infos[0]
    for info in infos[1:]:
        file = str(info.chunk.path)
        if info.input != first.input:
            raise UsdArmError("", "", f"is a bake of {info.input}, but {first.chunk.path} is a bake of "
                              f"{first.input}", file=file)
        if info.clip_path != first.clip_path:
            raise UsdArmError(str(info.clip_path), "", f"is the baked SkelRoot here, but {first.clip_path} in "
                              f"{first.chunk.path}", file=file)
        if info.layer.timeCodesPerSecond != first.layer.timeCodesPerSecond:
            raise UsdArmError("", "", f"has timeCodesPerSecond {info.layer.timeCodesPerSecond:g}, "
                              f"{first.chunk.path} has {first.layer.timeCodesPerSecond:g}", file=file)
    ordered = sorted(infos, key=lambda i: (i.chunk.first, i.chunk.last))
    seen = set()
    for info in ordered:
        key = info.chunk.path.resolve()
        if key in seen:
            raise UsdArmError("", "", "is given twice", file=str(info.chunk.path))
        seen.add(key)
    for before, after in zip(ordered, ordered[1:]):
        a, b = before.chunk, after.chunk
        if b.first < a.last:
            raise UsdArmError("", "", f"holds {b.label}, which overlap {a.path} ({a.label})", file=str(b.path))
        if b.first - a.last > _MAX_STEP:
            raise UsdArmError("", "", f"starts at time code {b.first:g} but {a.path} ends at {a.last:g}: "
                              "the frames between were not baked", file=str(b.path))
    return ordered


def _clip_times(chunks: list[Chunk]) -> tuple[list, list]:
    """(active, times) for value clips played at their own times, one after the other.

    What StitchClips writes when each chunk layer carries its own time range,
    computed here from the time samples instead: a chunk from a plain ``usdarm
    bake --start --end`` carries the input's whole range, and StitchClips
    would activate every clip at the same time.
    """
    active = [Gf.Vec2d(c.first, i) for i, c in enumerate(chunks)]
    times = []
    for c in chunks:
        for pair in ((c.first, c.first), (c.last, c.last)):
            if not times or tuple(times[-1]) != pair:  # touching chunks share a time: no jump
                times.append(Gf.Vec2d(*pair))
    return active, times


def stitch(chunks, output) -> StitchReport:
    """``usdarm stitch``: one stage over the input that plays the chunk layers as value clips.

    chunks: layers written by ``usdarm bake`` (any order; each a time range of
    the same input). Writes ``output`` and, beside it, the clips' topology and
    manifest layers (``<stem>.topology<ext>``, ``<stem>.manifest<ext>``).
    """
    return _stitch([Path(c) for c in chunks], Path(output))


def _stitch(chunk_paths: list[Path], output: Path, *, protected: list[Path] | None = None,
            asset_path_of=None, before_commit=None) -> StitchReport:
    """stitch(), with the hooks bake_chunked needs.

    asset_path_of(path) -> where the chunk will live once committed (default: where it is);
    before_commit() runs once everything is written, before the side files and ``output`` are renamed into place.
    """
    from .rig import layer_stack_paths, open_stage

    if not chunk_paths:
        raise UsdArmError("", "", "no chunks to stitch")
    infos = _check_chunks([_open_chunk(p) for p in chunk_paths])
    first = infos[0]
    ordered = [i.chunk for i in infos]
    clip_path = first.clip_path
    asset_path_of = asset_path_of or (lambda p: p)

    target = Path(output).resolve()
    final_topology = Path(UsdUtils.GenerateClipTopologyName(str(target)))
    final_manifest = Path(UsdUtils.GenerateClipManifestName(str(target)))
    if protected is None:
        protected = layer_stack_paths(open_stage(first.input))
    protected = list(protected) + [c.path.resolve() for c in ordered]
    for side in (final_topology, final_manifest):
        check_output(side, protected)

    with atomic_output(output, inputs=protected) as tmp:
        tmp = Path(tmp).resolve()
        tmp_topology = Path(UsdUtils.GenerateClipTopologyName(str(tmp)))
        tmp_manifest = Path(UsdUtils.GenerateClipManifestName(str(tmp)))
        try:
            layer = Sdf.Layer.CreateNew(str(tmp))
            ok = UsdUtils.StitchClips(layer, [str(c.path.resolve()) for c in ordered], clip_path)
            topology = Sdf.Layer.FindOrOpen(str(tmp_topology)) if ok else None
            if not ok or topology is None or not tmp_manifest.is_file():
                raise UsdArmError("", "", "UsdUtils.StitchClips failed on these chunks", file=str(output))
            _finish_topology(topology, first, final_topology)
            _finish_result(layer, first, ordered, clip_path, target, final_topology, final_manifest, asset_path_of)
            topology.Save()
            layer.Save()
            if before_commit is not None:
                before_commit()
            os.replace(tmp_manifest, final_manifest)
            os.replace(tmp_topology, final_topology)
        finally:
            for side in (tmp_topology, tmp_manifest):
                if side.exists():
                    side.unlink()
    return StitchReport(output=target, clip_path=str(clip_path), chunks=ordered, input=first.input,
                        topology=final_topology, manifest=final_manifest)


def _finish_topology(topology: Sdf.Layer, first: _ChunkInfo, final_topology: Path) -> None:
    """StitchClips copies the chunks' sublayer path verbatim, anchored at the chunk: re-anchor it here."""
    topology.subLayerPaths = [_relative(first.input, final_topology.parent)]
    topology.comment = "usdarm stitch: the value clips' topology (every chunk's specs, no time samples)"
    topology.ClearStartTimeCode()
    topology.ClearEndTimeCode()
    stamp_creator(topology)


def _finish_result(layer: Sdf.Layer, first: _ChunkInfo, chunks: list[Chunk], clip_path: Sdf.Path, target: Path,
                   final_topology: Path, final_manifest: Path, asset_path_of) -> None:
    """Final names and relative paths, clip times from the samples, the stage metadata of a bake."""
    anchor = target.parent
    layer.subLayerPaths = [_relative(final_topology, anchor)]
    assets = Sdf.AssetPathArray([Sdf.AssetPath(_relative(asset_path_of(c.path.resolve()), anchor)) for c in chunks])
    active, times = _clip_times(chunks)
    prim = layer.GetPrimAtPath(clip_path)
    clips = dict(prim.GetInfo("clips"))
    clip_set = dict(clips.get(CLIP_SET, {}))
    clip_set.update(
        assetPaths=assets,
        manifestAssetPath=Sdf.AssetPath(_relative(final_manifest, anchor)),
        active=Vt.Vec2dArray(active),
        times=Vt.Vec2dArray(times),
        primPath=str(clip_path),
    )
    clips[CLIP_SET] = clip_set
    prim.SetInfo("clips", clips)

    source = first.layer
    for key in ("upAxis", "metersPerUnit"):
        if source.pseudoRoot.HasInfo(key):
            layer.pseudoRoot.SetInfo(key, source.pseudoRoot.GetInfo(key))
    layer.timeCodesPerSecond = source.timeCodesPerSecond
    layer.framesPerSecond = source.framesPerSecond
    layer.startTimeCode = chunks[0].first
    layer.endTimeCode = chunks[-1].last
    if source.defaultPrim:
        layer.defaultPrim = source.defaultPrim
    layer.comment = f"usdarm stitch: {len(chunks)} baked chunks as value clips on {clip_path}"
    stamp_creator(layer)


__all__ = ["Chunk", "ChunkFailed", "FarmReport", "StitchReport", "bake_chunked", "chunk_folder", "split_times",
           "stitch"]
