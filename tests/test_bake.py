"""The bake: a layer over the input that any USD client plays, written atomically and deterministically."""

import hashlib
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from pxr import Usd, UsdGeom

from usdarm import bake, binding, cli
from usdarm.errors import UsdArmError
from usdarm.evaluate import Evaluator
from usdarm.rig import Rig

from small_rigs import make_tube_rig


def _digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def tube(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tube")
    path = folder / "tube.usda"
    make_tube_rig(path, frames=4, flex_deg=120)
    return path


@pytest.mark.parametrize("suffix", [".usda", ".usdc"])
def test_bake_round_trip_plays_the_evaluated_points(tube, tmp_path, suffix):
    before = _digest(tube)
    out = tmp_path / f"baked{suffix}"
    assert cli.main(["bake", str(tube), "-o", str(out), "-q"]) == 0
    assert _digest(tube) == before, "the input must never change"

    rig = binding.bind(Rig(Usd.Stage.Open(str(tube))))
    evaluator = Evaluator(rig)
    baked = Usd.Stage.Open(str(out))
    assert baked.GetPrimAtPath("/Arm").GetTypeName() == "SkelRoot", "the binding API stays under a SkelRoot"
    assert not baked.GetPrimAtPath("/Arm/Skel").IsActive(), "skeleton off: nothing skins the baked points again"
    assert UsdGeom.GetStageUpAxis(baked) == "Y" and UsdGeom.GetStageMetersPerUnit(baked) == pytest.approx(0.01)
    assert baked.GetTimeCodesPerSecond() == 24
    assert baked.GetRootLayer().customLayerData["creator"].startswith("usdarm")
    mesh = UsdGeom.Mesh(baked.GetPrimAtPath("/Arm/Skin"))
    assert mesh.GetSubdivisionSchemeAttr().Get() == "none"
    for time in rig.rig.time_codes():
        expected = evaluator.evaluate(time)
        points = np.array(mesh.GetPointsAttr().Get(time))
        np.testing.assert_allclose(points, expected.skin_points[0], atol=1e-4)
        extent = np.array(mesh.GetExtentAttr().Get(time))
        np.testing.assert_allclose(extent, [points.min(axis=0), points.max(axis=0)], atol=1e-6)
        for m, muscle in enumerate(rig.muscles):
            preview = UsdGeom.Mesh(baked.GetPrimAtPath(f"/Arm/MusclePreviews/{muscle.spec.name}"))
            np.testing.assert_allclose(np.array(preview.GetPointsAttr().Get(time)), expected.muscle_points[m], atol=1e-4)
            volume = baked.GetPrimAtPath(muscle.spec.path).GetAttribute("arm:volume").Get(time)
            assert volume == pytest.approx(expected.muscle_volumes[m], rel=1e-6)
            assert volume == pytest.approx(muscle.rest_volume, rel=0.01)


def test_bake_plays_in_plain_usd_core_without_usdarm(tube, tmp_path):
    out = tmp_path / "baked.usdc"
    bake.bake_file(tube, out, progress=False)
    script = (
        "import json, sys\n"
        "from pxr import Usd, UsdGeom\n"
        "s = Usd.Stage.Open(sys.argv[1])\n"
        "m = UsdGeom.Mesh(s.GetPrimAtPath('/Arm/Skin'))\n"
        "print(json.dumps([[list(p) for p in m.GetPointsAttr().Get(t)] for t in (0, 3)]))\n"
        "assert 'usdarm' not in sys.modules\n"
    )
    # `import usdarm` names its schema in PXR_PLUGINPATH_NAME: a plain process has none of it
    env = {k: v for k, v in os.environ.items() if k != "PXR_PLUGINPATH_NAME"}
    result = subprocess.run([sys.executable, "-c", script, str(out)], capture_output=True, text=True, check=True,
                            env=env)
    plain = np.array(json.loads(result.stdout))
    ours = Usd.Stage.Open(str(out))
    mesh = UsdGeom.Mesh(ours.GetPrimAtPath("/Arm/Skin"))
    np.testing.assert_allclose(plain[1], np.array(mesh.GetPointsAttr().Get(3)))
    assert not np.allclose(plain[0], plain[1]), "the arm moves"


def test_a_bake_of_a_bound_layer_polygonizes_nothing_and_imports_no_solver(tube, tmp_path):
    """A fresh `usdarm bake` of `usdarm bind`'s layer takes every rest preview from it (no marching
    cubes, no parameterization) and loads no scipy.optimize, dask or pyvista: a
    process's start-up is the bake's."""
    bound = tmp_path / "bound.usda"
    bake.bind_file(tube, bound)
    script = (
        "import sys\n"
        "from usdarm.kernels import preview\n"
        "def refuse(*args, **kwargs):\n"
        "    raise AssertionError('make_preview called on a bound layer')\n"
        "preview.make_preview = refuse\n"
        "from usdarm import cli\n"
        "code = cli.main(['bake', '-q', sys.argv[1], '-o', sys.argv[2], '--start', '2', '--end', '2'])\n"
        "heavy = ('scipy.optimize', 'dask', 'pyvista')\n"
        "loaded = [m for m in heavy if m in sys.modules]\n"
        "assert not loaded, loaded\n"
        "sys.exit(code)\n"
    )
    subprocess.run([sys.executable, "-c", script, str(bound), str(tmp_path / "one.usda")], check=True)
    assert (tmp_path / "one.usda").is_file()


def test_frames_as_written_write_the_layer_of_float64_frames(tube):
    """bake_file's frames (bake_frames(as_written=True): float32 points, half the memory while in
    flight) write the very layer that the Evaluator's float64 frames do."""
    from pxr import Sdf

    bound = binding.bind(Rig(Usd.Stage.Open(str(tube))))
    times = bound.rig.time_codes()
    layers = []
    for as_written in (False, True):
        frames = list(bake.bake_frames(bound, times, threads=2, as_written=as_written))
        dtypes = {p.dtype for f in frames for p in f.skin_points + f.muscle_points}
        assert dtypes == ({np.dtype(np.float32)} if as_written else {np.dtype(np.float64)})
        layer = Sdf.Layer.CreateAnonymous(".usda")
        bake.write_bake(layer, bound, iter(frames))
        layers.append(layer.ExportToString())
    assert layers[0] == layers[1]


def test_the_collector_skips_what_was_alive_and_is_left_as_it_was(tube, tmp_path, monkeypatch):
    """bake_file's collections skip the objects alive before them (gc.freeze at its start and
    after the bind) and the collector is left as it was, unfrozen, afterwards; where a caller
    froze objects already, nothing is frozen or unfrozen."""
    import gc

    counts = []
    bind = binding.bind

    def counting_bind(rig, **kwargs):
        counts.append(gc.get_freeze_count())
        return bind(rig, **kwargs)

    monkeypatch.setattr(binding, "bind", counting_bind)
    assert gc.get_freeze_count() == 0
    bake.bake_file(tube, tmp_path / "a.usdc", progress=False, start=1, end=1)
    assert counts[0] > 10_000 and gc.get_freeze_count() == 0
    with bake.collector_skipping_older_objects() as skip:
        frozen = gc.get_freeze_count()
        alive = [[] for _ in range(1000)]  # (lists: tracked by the collector)
        skip()
        assert frozen > 0 and gc.get_freeze_count() >= frozen + len(alive)
    assert gc.get_freeze_count() == 0
    gc.freeze()
    try:
        theirs = gc.get_freeze_count()
        bake.bake_file(tube, tmp_path / "b.usdc", progress=False, start=1, end=1)
        # neither frozen more (the bake's objects) nor unfrozen (theirs), some of theirs freed since
        assert theirs - 1000 < gc.get_freeze_count() <= theirs
    finally:
        gc.unfreeze()


def test_a_written_frame_is_let_go_before_the_next_is_evaluated(tube, monkeypatch):
    """write_bake and bake_frames hold no frame they are done with while the next one is evaluated
    (one thread: no frame in flight), so a bake's memory holds the output and the frames in flight."""
    import gc
    import weakref

    from usdarm import evaluate

    bound = binding.bind(Rig(Usd.Stage.Open(str(tube))))
    made, alive_at_calls = [], []
    plain = evaluate.Evaluator.evaluate

    def counting(self, t):
        gc.collect()
        alive_at_calls.append(sum(ref() is not None for ref in made))
        frame = plain(self, t)
        made.append(weakref.ref(frame))
        return frame

    monkeypatch.setattr(evaluate.Evaluator, "evaluate", counting)
    from pxr import Sdf

    bake.write_bake(Sdf.Layer.CreateAnonymous(".usda"), bound, bake.bake_frames(bound, bound.rig.time_codes(), threads=1))
    assert len(alive_at_calls) == len(bound.rig.time_codes()) >= 3 and alive_at_calls == [0] * len(alive_at_calls)


def test_a_fresh_one_frame_bake_compiles_no_kernel(tube, tmp_path):
    """A second fresh `usdarm bake` of one frame loads every numba kernel it calls from numba's
    cache on disk (cache=True): no compilation at start-up (the first process may compile), and
    each kernel for one signature."""
    bound = tmp_path / "bound.usdc"
    bake.bind_file(tube, bound)
    script = (
        "import json, sys\n"
        "import numba.core.registry\n"
        "from usdarm import cli\n"
        "code = cli.main(['bake', '-q', sys.argv[1], '-o', sys.argv[2], '--start', '2', '--end', '2'])\n"
        "import gc\n"
        "hits = misses = 0\n"
        "for name, module in list(sys.modules.items()):\n"
        "    if name.startswith('usdarm.kernels.'):\n"
        "        for value in vars(module).values():\n"
        "            if isinstance(value, numba.core.registry.CPUDispatcher):\n"
        "                hits += sum(value.stats.cache_hits.values())\n"
        "                misses += sum(value.stats.cache_misses.values())\n"
        "# every dispatcher, the specialized ones (primitives.specialized) too\n"
        "twice = sorted(o.py_func.__name__ for o in gc.get_objects()\n"
        "               if isinstance(o, numba.core.registry.CPUDispatcher) and len(o.signatures) > 1)\n"
        "print(json.dumps([hits, misses, twice]))\n"
        "sys.exit(code)\n"
    )
    runs = [subprocess.run([sys.executable, "-c", script, str(bound), str(tmp_path / "one.usdc")], check=True,
                           capture_output=True, text=True) for _ in range(2)]
    hits, misses, twice = json.loads(runs[1].stdout.strip().splitlines()[-1])
    assert hits >= 10 and misses == 0, (hits, misses)
    # one overload per kernel: a read-only or differently typed argument makes numba load
    # (or compile) another
    assert twice == [], twice


def test_bake_previews_and_pose_tables(tube, tmp_path):
    """`usdarm bake --previews none` writes the same skin and no preview meshes or volumes;
    --previews rest writes the rest previews carried by their origin joints; --pose-tables
    bakes a skin close to the exact one (the tables' interpolation error, muscle_tables)."""
    outs = {}
    for name, options in (("animated", []), ("none", ["--previews", "none"]), ("rest", ["--previews", "rest"]),
                          ("tables", ["--pose-tables"])):
        outs[name] = tmp_path / f"{name}.usda"
        assert cli.main(["bake", str(tube), "-o", str(outs[name]), "-q", *options]) == 0
    stages = {name: Usd.Stage.Open(str(path)) for name, path in outs.items()}
    rig = binding.bind(Rig(Usd.Stage.Open(str(tube))))
    assert rig.muscles
    skins = {name: UsdGeom.Mesh(stage.GetPrimAtPath("/Arm/Skin")).GetPointsAttr() for name, stage in stages.items()}
    tables_moved = 0.0
    for time in rig.rig.time_codes():
        exact = np.array(skins["animated"].Get(time))
        assert np.array_equal(np.array(skins["none"].Get(time)), exact)
        assert np.array_equal(np.array(skins["rest"].Get(time)), exact)
        tables_moved = max(tables_moved, np.abs(np.array(skins["tables"].Get(time)) - exact).max())
    assert 0.0 < tables_moved <= 1e-3  # cm: interpolated (not exact) states, close to the exact ones
    assert not stages["none"].GetPrimAtPath("/Arm/MusclePreviews").IsValid()
    skinning = rig.rig.skinning_transforms(2.0)
    to_root = rig.rig.skel_to_root
    for muscle in rig.muscles:
        assert not stages["none"].GetPrimAtPath(muscle.spec.path).GetAttribute("arm:volume").HasAuthoredValue()
        origin = skinning[muscle.origin_joint]
        carried = (muscle.preview.rest_points @ origin[:3, :3] + origin[3, :3]) @ to_root[:3, :3] + to_root[3, :3]
        preview = UsdGeom.Mesh(stages["rest"].GetPrimAtPath(f"/Arm/MusclePreviews/{muscle.spec.name}"))
        np.testing.assert_allclose(np.array(preview.GetPointsAttr().Get(2.0)), carried, atol=1e-4)
    assert cli.main(["bake", str(tube), "-o", str(tmp_path / "c.usda"), "-q", "--previews", "none",
                     "--chunk-frames", "2"]) == 2
    assert not (tmp_path / "c.usda").exists()


@pytest.mark.parametrize("suffix", [".usda", ".usdc"])
def test_bakes_are_byte_identical(tube, tmp_path, suffix):
    first, second = tmp_path / f"a{suffix}", tmp_path / f"b{suffix}"
    bake.bake_file(tube, first, progress=False)
    bake.bake_file(tube, second, progress=False)
    assert first.read_bytes() == second.read_bytes()


def test_bind_then_bake_equals_bake_on_the_fly(tube, tmp_path):
    bound = tmp_path / "bound.usda"
    bake.bind_file(tube, bound)
    via_bind, direct = tmp_path / "via_bind.usdc", tmp_path / "direct.usdc"
    bake.bake_file(bound, via_bind, progress=False)
    bake.bake_file(tube, direct, progress=False)
    a, b = Usd.Stage.Open(str(via_bind)), Usd.Stage.Open(str(direct))
    for time in (0, 1, 2, 3):
        pa = np.array(UsdGeom.Mesh(a.GetPrimAtPath("/Arm/Skin")).GetPointsAttr().Get(time))
        pb = np.array(UsdGeom.Mesh(b.GetPrimAtPath("/Arm/Skin")).GetPointsAttr().Get(time))
        assert np.array_equal(pa, pb), time


def test_bind_writes_usdskel_weights_any_viewer_plays(tube, tmp_path):
    from pxr import UsdSkel

    bound = tmp_path / "bound.usda"
    bake.bind_file(tube, bound)
    stage = Usd.Stage.Open(str(bound))
    skin = stage.GetPrimAtPath("/Arm/Skin")
    api = UsdSkel.BindingAPI(skin)
    assert api.GetJointIndicesPrimvar().GetElementSize() == binding.MAX_INFLUENCES
    weights = np.array(api.GetJointWeightsPrimvar().Get()).reshape(-1, binding.MAX_INFLUENCES)
    np.testing.assert_allclose(weights.sum(axis=1), 1.0, atol=1e-6)
    index = np.array(UsdGeom.PrimvarsAPI(skin).GetPrimvar("arm:muscleIndex").Get())
    assert (index >= 0).any() and (index == -1).any()


def test_refuses_to_write_over_its_input(tube):
    before = _digest(tube)
    with pytest.raises(UsdArmError, match="never writes over its input"):
        bake.bake_file(tube, tube, progress=False)
    assert _digest(tube) == before


def test_failed_bake_leaves_no_output_and_keeps_a_previous_one(tube, tmp_path, monkeypatch):
    out = tmp_path / "baked.usda"
    out.write_text("previous")

    def boom(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(bake, "write_bake", boom)
    with pytest.raises(RuntimeError):
        bake.bake_file(tube, out, progress=False)
    assert out.read_text() == "previous"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["baked.usda"], "no temporary files left behind"


@pytest.fixture(scope="module")
def sample_file(tmp_path_factory):
    from usdarm.sample_arm import stage as sample

    path = tmp_path_factory.mktemp("sample") / "arm.usda"
    sample.write_sample(path)
    return path


@pytest.mark.parametrize("suffix", [".usda", ".usdc"])
def test_sample_bakes_are_byte_identical(sample_file, tmp_path, suffix):
    """Three frames at full elbow flexion, where the volume hold iterates most."""
    first, second = tmp_path / f"a{suffix}", tmp_path / f"b{suffix}"
    bake.bake_file(sample_file, first, start=22, end=24, progress=False)
    bake.bake_file(sample_file, second, start=22, end=24, progress=False)
    assert first.read_bytes() == second.read_bytes()


def test_chunked_bakes_are_byte_identical(tube, tmp_path):
    """Two chunked bakes, stitched, in sibling folders: every file they write has the same bytes."""
    from dask.distributed import LocalCluster

    from usdarm import farm

    with farm._quiet_dask():
        cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None,
                               scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
    try:
        for name in ("a", "b"):
            (tmp_path / name).mkdir()
            farm.bake_chunked(tube, tmp_path / name / "shot.usda", chunk_frames=2, scheduler=cluster.scheduler_address,
                              workers=0, progress=False)
    finally:
        with farm._quiet_dask():
            cluster.close()
    files = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*") if p.is_file())
    assert [str(p) for p in files] == ["shot.chunks/shot.0000.usdc", "shot.chunks/shot.0001.usdc",
                                       "shot.manifest.usda", "shot.topology.usda", "shot.usda"]
    assert sorted(p.relative_to(tmp_path / "b") for p in (tmp_path / "b").rglob("*") if p.is_file()) == files
    for path in files:
        assert (tmp_path / "a" / path).read_bytes() == (tmp_path / "b" / path).read_bytes(), path


def test_bakes_in_two_processes_with_different_hash_seeds_are_byte_identical(tube, tmp_path):
    """No output depends on the order of a set or dict of strings (PYTHONHASHSEED differs per process)."""
    import os

    outputs = []
    for seed in ("1", "2"):
        out = tmp_path / f"seed{seed}.usda"
        env = dict(os.environ, PYTHONHASHSEED=seed)
        subprocess.run([sys.executable, "-m", "usdarm", "bake", str(tube), "-o", str(out), "-q"], env=env,
                       check=True, capture_output=True, timeout=300)
        outputs.append(out.read_bytes())
    assert outputs[0] == outputs[1]
