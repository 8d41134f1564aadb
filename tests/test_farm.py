"""usdarm.farm: chunked bakes on Dask and value-clip stitching play exactly like a serial bake.

Every stitched stage is opened with plain usd-core (no usdarm code on the read
side) and compared with a serial ``bake_file`` of the same range, frame by frame.
"""

import os
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom

from usdarm import cli, farm
from usdarm.bake import bake_file
from usdarm.errors import UsdArmError

from small_rigs import make_tube_rig

FRAMES = 9
SKIN = "/Arm/Skin"
PREVIEWS = ["/Arm/MusclePreviews/Biceps", "/Arm/MusclePreviews/Chain", "/Arm/MusclePreviews/Sheet"]
MUSCLE = "/Arm/Muscles/Biceps"


@pytest.fixture(scope="module")
def shot(tmp_path_factory):
    """A 9-frame tube rig and its serial bake."""
    folder = tmp_path_factory.mktemp("farm")
    rig = folder / "arm.usda"
    make_tube_rig(rig, frames=FRAMES)
    serial = folder / "serial.usdc"
    bake_file(rig, serial, progress=False)
    return folder, rig, serial


@pytest.fixture(scope="module")
def threads_cluster():
    """An in-process cluster (threads): its address stands for a farm's scheduler, and monkeypatches reach it."""
    from dask.distributed import LocalCluster

    with farm._quiet_dask():
        cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None,
                               scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
    yield cluster.scheduler_address
    with farm._quiet_dask():
        cluster.close()


def _points(stage, path, time):
    return np.asarray(stage.GetPrimAtPath(path).GetAttribute("points").Get(time), dtype=np.float32)


def assert_plays_like(stitched: Path, serial: Path, *, times=None):
    """Same skin and preview points at every frame (exactly), same rig underneath, same stage metadata."""
    a, b = Usd.Stage.Open(str(serial)), Usd.Stage.Open(str(stitched))
    times = times if times is not None else range(FRAMES)
    for t in times:
        for path in [SKIN, *PREVIEWS]:
            np.testing.assert_array_equal(_points(b, path, t), _points(a, path, t), err_msg=f"{path} at {t}")
        assert b.GetPrimAtPath(MUSCLE).GetAttribute("arm:volume").Get(t) == a.GetPrimAtPath(MUSCLE).GetAttribute(
            "arm:volume").Get(t)
    # non-animated data: the baked topology, the root (still a SkelRoot), the input's own prims
    assert b.GetPrimAtPath("/Arm").GetTypeName() == "SkelRoot"
    # the input's skeleton is there, deactivated as in the serial bake (so no client skins twice)
    assert b.GetPrimAtPath("/Arm/Skel") and not b.GetPrimAtPath("/Arm/Skel").IsActive()
    assert a.GetPrimAtPath("/Arm/Skel") and not a.GetPrimAtPath("/Arm/Skel").IsActive()
    for path in [SKIN, *PREVIEWS]:
        for name in ("faceVertexCounts", "faceVertexIndices", "subdivisionScheme"):
            assert b.GetPrimAtPath(path).GetAttribute(name).Get() == a.GetPrimAtPath(path).GetAttribute(name).Get()
    assert b.GetPrimAtPath(SKIN).GetAttribute("primvars:skel:jointWeights").Get() == a.GetPrimAtPath(
        SKIN).GetAttribute("primvars:skel:jointWeights").Get()
    assert UsdGeom.GetStageUpAxis(b) == UsdGeom.GetStageUpAxis(a)
    assert UsdGeom.GetStageMetersPerUnit(b) == UsdGeom.GetStageMetersPerUnit(a)
    assert b.GetTimeCodesPerSecond() == a.GetTimeCodesPerSecond()
    assert (b.GetStartTimeCode(), b.GetEndTimeCode()) == (a.GetStartTimeCode(), a.GetEndTimeCode())
    assert b.GetDefaultPrim().GetPath() == a.GetDefaultPrim().GetPath()


def _no_temporaries(folder: Path):
    assert not [p.name for p in folder.iterdir() if p.name.startswith(".")]


# --------------------------------------------------------------------------- bake_chunked


def test_split_times():
    assert farm.split_times([0.0, 0.5, 1.0, 2.0, 3.0], 2) == [[0.0, 0.5], [1.0, 2.0], [3.0]]
    with pytest.raises(UsdArmError):
        farm.split_times([0.0], 0)


def test_dask_logs_nothing_during_a_farm_bake_and_its_levels_come_back():
    """A signal closing the client's comm makes the scheduler log at CRITICAL (distributed.scheduler,
    'Closed comm ... while trying to write cancelled-keys'); a user stopping a bake sees one line."""
    import logging

    import distributed  # noqa: F401  (its import sets its loggers' levels: the ones to come back)

    records = []

    class Keep(logging.Handler):
        def emit(self, record):
            records.append(record)

    handler = Keep()
    names = ("distributed", "distributed.scheduler", "distributed.client", "distributed.worker")
    before = {name: logging.getLogger(name).level for name in names}
    logging.getLogger().addHandler(handler)
    try:
        with farm._quiet_dask():
            for name in names:
                logging.getLogger(name).critical("shutdown chatter")
        assert records == []
        logging.getLogger("distributed.client").warning("after the bake")
        assert len(records) == 1  # the user's own logging configuration is back
    finally:
        logging.getLogger().removeHandler(handler)
    assert {name: logging.getLogger(name).level for name in names} == before


def test_chunked_bake_on_a_local_cluster_plays_like_a_serial_bake(shot):
    folder, rig, serial = shot
    out = folder / "local" / "shot.usda"
    out.parent.mkdir()
    report = farm.bake_chunked(rig, out, chunk_frames=3, workers=2, progress=False)

    names = [f"shot.{i:04d}.usdc" for i in range(3)]
    assert sorted(p.name for p in (out.parent / "shot.chunks").iterdir()) == names
    assert [(c.first, c.last) for c in report.chunks] == [(0, 2), (3, 5), (6, 8)]
    assert report.seconds["startup"] > 0 and report.stitch.clip_path == "/Arm"
    assert_plays_like(out, serial)
    # the muscles' volume report covers every chunk's frames, as the serial bake's does
    plain = bake_file(rig, folder / "local" / "plain.usda", progress=False)
    assert report.volumes.times == [float(t) for t in plain.times]
    assert report.volumes.muscle_names == plain.muscle_names and len(plain.muscle_names) > 0
    np.testing.assert_allclose(report.volumes.volumes, plain.volumes, rtol=1e-12)
    assert report.summary_lines()[1:] == plain.summary_lines()[1:]
    (folder / "local" / "plain.usda").unlink()
    # between frames too (motion blur): value clips interpolate across chunk boundaries
    assert_plays_like(out, serial, times=np.arange(-0.5, FRAMES, 0.25))

    stage = Usd.Stage.Open(str(out))
    clips = Usd.ClipsAPI(stage.GetPrimAtPath("/Arm"))
    assert [p.path for p in clips.GetClipAssetPaths()] == [f"./shot.chunks/{n}" for n in names]
    assert clips.GetClipPrimPath() == "/Arm"
    assert [tuple(v) for v in clips.GetClipActive()] == [(0, 0), (3, 1), (6, 2)]
    assert [tuple(v) for v in clips.GetClipTimes()] == [(0, 0), (2, 2), (3, 3), (5, 5), (6, 6), (8, 8)]
    for name in names:  # each chunk carries its own range (what StitchClips reads)
        layer = Sdf.Layer.FindOrOpen(str(out.parent / "shot.chunks" / name))
        assert layer.HasStartTimeCode() and layer.HasEndTimeCode()
    _no_temporaries(out.parent)


def test_chunked_bake_on_a_scheduler_rebakes_in_place_and_moves_with_its_folder(shot, threads_cluster):
    folder, rig, serial = shot
    out = folder / "sched" / "shot.usdc"
    out.parent.mkdir()
    farm.bake_chunked(rig, out, chunk_frames=2, scheduler=threads_cluster, workers=0, progress=False)
    assert len(list((out.parent / "shot.chunks").iterdir())) == 5
    # a re-bake with bigger chunks replaces the chunk folder: no stale chunks left over
    farm.bake_chunked(rig, out, chunk_frames=4, scheduler=threads_cluster, workers=0, progress=False)
    assert sorted(p.name for p in (out.parent / "shot.chunks").iterdir()) == [
        "shot.0000.usdc", "shot.0001.usdc", "shot.0002.usdc"]
    assert_plays_like(out, serial)
    # every path is relative: the shot folder and the input, moved together, still play
    moved = folder / "moved"
    moved.mkdir()
    os.rename(out.parent, moved / "sched")
    os.symlink(rig, moved / "arm.usda")
    assert_plays_like(moved / "sched" / "shot.usdc", serial)
    _no_temporaries(moved / "sched")


def test_a_chunked_bake_with_pose_tables_plays_like_a_serial_one(shot, threads_cluster):
    """Every chunk builds its pose tables over the whole shot's poses, so the stitched bake equals
    the serial `usdarm bake --pose-tables` (frame for frame), and differs from the exact bake."""
    folder, rig, serial = shot
    tabled = folder / "tabled.usdc"
    bake_file(rig, tabled, progress=False, pose_tables=True)
    out = folder / "tables" / "shot.usdc"
    out.parent.mkdir()
    farm.bake_chunked(rig, out, chunk_frames=4, scheduler=threads_cluster, workers=0, progress=False,
                      pose_tables=True)
    assert_plays_like(out, tabled)
    a, b = Usd.Stage.Open(str(serial)), Usd.Stage.Open(str(tabled))
    assert any(not np.array_equal(_points(a, path, t), _points(b, path, t))
               for path in PREVIEWS for t in range(FRAMES)), "the tables interpolate: not the exact bake"


def test_a_failed_chunk_is_retried_then_reported_and_nothing_is_replaced(shot, threads_cluster, monkeypatch):
    folder, rig, serial = shot
    out = folder / "fail" / "shot.usda"
    out.parent.mkdir()
    farm.bake_chunked(rig, out, chunk_frames=3, scheduler=threads_cluster, progress=False)
    before = {p: p.read_bytes() for p in [out, *sorted((out.parent / "shot.chunks").iterdir())]}

    import usdarm.bake

    real, tries = usdarm.bake.bake_file, []

    def flaky(input_path, output_path, *, start=None, **kwargs):
        if start == 3:
            tries.append(start)
            raise OSError("disk full")
        return real(input_path, output_path, start=start, **kwargs)

    monkeypatch.setattr(usdarm.bake, "bake_file", flaky)
    with pytest.raises(UsdArmError, match=r"chunk 1 \(time codes 3\.\.5\) failed after 3 tries: OSError: disk full"):
        farm.bake_chunked(rig, out, chunk_frames=3, scheduler=threads_cluster, retries=2, progress=False)
    assert len(tries) == 3
    assert {p: p.read_bytes() for p in before} == before  # the previous shot and its chunks are untouched
    _no_temporaries(out.parent)


def test_a_chunk_that_fails_once_is_retried(shot, threads_cluster, monkeypatch):
    folder, rig, serial = shot
    out = folder / "retry.usda"
    import usdarm.bake

    real, tries = usdarm.bake.bake_file, []

    def once(input_path, output_path, *, start=None, **kwargs):
        if start == 6 and not tries:
            tries.append(start)
            raise RuntimeError("worker hiccup")
        return real(input_path, output_path, start=start, **kwargs)

    monkeypatch.setattr(usdarm.bake, "bake_file", once)
    farm.bake_chunked(rig, out, chunk_frames=3, scheduler=threads_cluster, progress=False)
    assert tries == [6]
    assert_plays_like(out, serial)


def test_bad_scheduler_address_is_one_error(shot):
    import dask

    folder, rig, _ = shot
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}), \
            pytest.raises(UsdArmError, match="cannot connect to the Dask scheduler"):
        farm.bake_chunked(rig, folder / "x.usda", chunk_frames=3, scheduler="tcp://127.0.0.1:1", progress=False)
    for address in ("http://farm:8786", "farm"):
        with pytest.raises(UsdArmError, match="cannot connect to the Dask scheduler"):
            farm.bake_chunked(rig, folder / "x.usda", chunk_frames=3, scheduler=address, progress=False)
    _no_temporaries(folder)


# --------------------------------------------------------------------------- stitch, farm-agnostic


def _cli_chunks(folder: Path, rig: Path, ranges) -> list[Path]:
    paths = []
    for i, (a, b) in enumerate(ranges):
        path = folder / f"c{i}.usdc"
        assert cli.main(["bake", str(rig), "-o", str(path), "--start", str(a), "--end", str(b), "-q"]) == 0
        paths.append(path)
    return paths


def test_cli_bake_ranges_then_stitch_plays_like_a_serial_bake(shot, capsys):
    folder, rig, serial = shot
    work = folder / "cli"
    work.mkdir()
    c0, c1, c2 = _cli_chunks(work, rig, [(0, 2), (3, 6), (7, 8)])
    capsys.readouterr()
    # a sub-range bake carries its own range, so it is a self-describing chunk (StitchClips needs that)
    layer = Sdf.Layer.FindOrOpen(str(c1))
    assert (layer.startTimeCode, layer.endTimeCode) == (3, 6)
    out = work / "out.usda"
    assert cli.main(["stitch", str(c2), str(c0), str(c1), "-o", str(out), "-q"]) == 0  # any order
    assert_plays_like(out, serial)
    assert_plays_like(out, serial, times=np.arange(0, FRAMES - 1, 0.5))
    stage = Usd.Stage.Open(str(out))
    clips = Usd.ClipsAPI(stage.GetPrimAtPath("/Arm"))
    assert [p.path for p in clips.GetClipAssetPaths()] == ["./c0.usdc", "./c1.usdc", "./c2.usdc"]
    assert [tuple(v) for v in clips.GetClipActive()] == [(0, 0), (3, 1), (7, 2)]
    # the topology layer sublayers the input by a path anchored at the topology layer itself
    assert Sdf.Layer.FindOrOpen(str(work / "out.topology.usda")).subLayerPaths[:] == ["../arm.usda"]
    assert capsys.readouterr().out == ""  # -q: only errors
    _no_temporaries(work)


def test_stitch_a_missing_chunk_exits_2_with_one_line(shot, capsys):
    folder, rig, _ = shot
    work = folder / "missing"
    work.mkdir()
    (c0,) = _cli_chunks(work, rig, [(0, 2)])
    capsys.readouterr()
    out = work / "out.usda"
    assert cli.main(["stitch", str(c0), str(work / "nope.usdc"), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nope.usdc" in err and "does not exist" in err
    assert not out.exists()
    assert sorted(p.name for p in work.iterdir()) == ["c0.usdc"]


def test_stitch_refuses_what_is_not_a_usdarm_bake(shot, tmp_path):
    folder, rig, _ = shot
    assert cli.main(["bind", str(rig), "-o", str(tmp_path / "bound.usda"), "-q"]) == 0
    (tmp_path / "text.usda").write_text("not usd")
    other = Sdf.Layer.CreateNew(str(tmp_path / "other.usda"))
    other.customLayerData = {"creator": "someone else"}
    other.Save()
    for path, message in [
        (rig, "not a usdarm bake"),  # the input itself
        (tmp_path / "bound.usda", "no time samples"),
        (tmp_path / "text.usda", "cannot be read"),
        (tmp_path / "other.usda", "not a usdarm bake"),
        (tmp_path, "is a directory"),
    ]:
        with pytest.raises(UsdArmError, match=message):
            farm.stitch([path], tmp_path / "out.usda")
    assert not (tmp_path / "out.usda").exists()


def test_stitch_refuses_gaps_overlaps_and_mixed_inputs(shot, tmp_path):
    folder, rig, _ = shot
    c0, c1, c2 = _cli_chunks(tmp_path, rig, [(0, 3), (2, 5), (7, 8)])
    with pytest.raises(UsdArmError, match="overlap"):
        farm.stitch([c0, c1], tmp_path / "out.usda")
    with pytest.raises(UsdArmError, match="frames between were not baked"):
        farm.stitch([c0, c2], tmp_path / "out.usda")
    with pytest.raises(UsdArmError, match="given twice"):
        farm.stitch([c0, c0], tmp_path / "out.usda")
    other_rig = tmp_path / "other.usda"
    make_tube_rig(other_rig, frames=FRAMES)
    other = tmp_path / "other_c.usdc"
    bake_file(other_rig, other, start=4, end=8, progress=False)
    with pytest.raises(UsdArmError, match="is a bake of"):
        farm.stitch([c0, other], tmp_path / "out.usda")
    assert not (tmp_path / "out.usda").exists()


def test_stitch_accepts_chunks_that_share_their_boundary_time(shot, tmp_path):
    folder, rig, serial = shot
    chunks = _cli_chunks(tmp_path, rig, [(0, 4), (4, 8)])
    farm.stitch(chunks, tmp_path / "out.usda")
    assert_plays_like(tmp_path / "out.usda", serial, times=np.arange(0, FRAMES, 0.25))


def test_stitch_never_writes_over_an_input(shot, tmp_path):
    folder, rig, _ = shot
    c0, c1 = _cli_chunks(tmp_path, rig, [(0, 4), (5, 8)])
    before = c0.read_bytes(), rig.read_bytes()
    for output in (c0, rig, tmp_path / "c0.usdc"):
        with pytest.raises(UsdArmError, match="never writes over its input"):
            farm.stitch([c0, c1], output)
    assert (c0.read_bytes(), rig.read_bytes()) == before
    # nor one of its side files: `x.usdc` would put its topology layer on the chunk `x.topology.usdc`
    side = tmp_path / "x.topology.usdc"
    os.rename(c1, side)
    with pytest.raises(UsdArmError, match="never writes over its input"):
        farm.stitch([c0, side], tmp_path / "x.usdc")
    assert not (tmp_path / "x.usdc").exists()
