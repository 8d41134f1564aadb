"""samples/ never rots: every script runs with a few frames, every .usda opens, checks clean and bakes.

Each script runs in a fresh Python, as a user runs it, and must write only into the output folder
it is given. samples/arm.usda must be what ``usdarm sample`` writes today.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pxr import Usd, UsdGeom

import usdarm  # noqa: F401 (registers the schema)

SAMPLES = Path(__file__).resolve().parents[1] / "samples"

#: Each script with the arguments that make it quick, and the files it must write.
SCRIPTS = {
    "author_rig.py": (["--frames", "3"], ["rig.usda", "rig_baked.usdc"]),
    "bake_sample.py": (["--frames", "2"], ["arm.usda", "arm_bound.usda", "arm_baked.usdc"]),
    "rig_body.py": (["--frames", "2"], ["humanoid.usda", "humanoid_rigged.usda", "humanoid_baked.usdc"]),
    "render_muscles.py": (["--frames", "2", "--size", "160"],
                          ["arm_baked.usdc", "muscles_only.usda", "muscles_0.png", "muscles_1.png",
                           "skin_0.png", "skin_1.png", "muscles.gif"]),
    "chunked_bake.py": (["--frames", "4", "--chunk-frames", "2"],
                        ["arm.usda", "arm_chunked.usda", "arm_serial.usdc"]),
}

#: The ready-to-open files, and the muscle prims each holds (path -> type).
USDA_FILES = {
    "point_muscle.usda": {"/Arm/Muscles/Biceps": "ArmPointMuscle"},
    "segment_muscle.usda": {"/Arm/Muscles/Brachioradialis": "ArmSegmentMuscle"},
    "triangle_muscle.usda": {"/Arm/Muscles/Triceps": "ArmTriangleMuscle"},
    "arm.usda": None,  # the built-in sample: compared with `usdarm sample` below
}


def usdarm_command(*args, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "usdarm", *map(str, args)], cwd=cwd, capture_output=True, text=True)


def skin_meshes(stage: Usd.Stage) -> list[UsdGeom.Mesh]:
    return [UsdGeom.Mesh(p) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh) and "ArmSkinAPI" in p.GetAppliedSchemas()]


def assert_bake_moves_the_skin(baked: Path) -> None:
    """The bake plays: time-sampled skin points that move between its first and last time."""
    stage = Usd.Stage.Open(str(baked))
    skins = skin_meshes(stage)
    assert skins, f"{baked}: no skin"
    start, end = stage.GetStartTimeCode(), stage.GetEndTimeCode()
    assert end > start
    for mesh in skins:
        attr = mesh.GetPointsAttr()
        assert attr.GetNumTimeSamples() >= 2, mesh.GetPath()
        first, last = (np.array(attr.Get(t), dtype=np.float64) for t in (start, end))
        assert np.isfinite(last).all()
        assert np.abs(last - first).max() > 1e-3 * np.abs(first).max(), f"{mesh.GetPath()} did not move"


def test_every_script_and_usda_file_is_tested():
    assert sorted(p.name for p in SAMPLES.glob("*.py")) == sorted(SCRIPTS)
    assert sorted(p.name for p in SAMPLES.glob("*.usda")) == sorted(USDA_FILES)


@pytest.mark.parametrize("script", sorted(SCRIPTS))
def test_script_says_what_it_shows_and_how_to_run_it(script):
    text = (SAMPLES / script).read_text()
    assert text.startswith('"""'), f"{script} has no module docstring"
    docstring = text.split('"""')[1]
    assert f"python samples/{script}" in docstring
    assert "--frames" in docstring


@pytest.mark.parametrize("script", sorted(SCRIPTS))
def test_script_runs_and_writes_only_into_its_output_folder(script, tmp_path):
    arguments, expected = SCRIPTS[script]
    out = tmp_path / "out"
    result = subprocess.run([sys.executable, str(SAMPLES / script), "-o", str(out), *arguments],
                            cwd=tmp_path, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert [p.name for p in tmp_path.iterdir()] == ["out"]
    for name in expected:
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    baked = [p for p in out.iterdir() if p.name.endswith(("_baked.usdc", "_chunked.usda"))]
    for path in baked:
        assert_bake_moves_the_skin(path)
    if script == "render_muscles.py":
        import imageio.v3 as iio

        for name in ("muscles_0.png", "muscles_1.png", "skin_0.png"):
            image = iio.imread(out / name)
            assert image.shape[:2] == (160, 160) and image.std() > 1.0, name  # something was drawn
        # the muscles-only picture differs from the one with the skin
        assert np.abs(iio.imread(out / "muscles_0.png").astype(float) - iio.imread(out / "skin_0.png")).max() > 0
    if script == "chunked_bake.py":
        assert "largest difference between the chunked and the serial skin: 0" in result.stdout


@pytest.mark.parametrize("name", sorted(USDA_FILES))
def test_usda_file_opens_checks_clean_and_bakes(name, tmp_path):
    path = SAMPLES / name
    stage = Usd.Stage.Open(str(path))
    assert stage.GetDefaultPrim()
    muscles = USDA_FILES[name]
    if muscles is not None:
        found = {str(p.GetPath()): str(p.GetTypeName()) for p in stage.Traverse() if p.GetTypeName().startswith("Arm")}
        assert found == muscles
    check = usdarm_command("check", path, cwd=tmp_path)
    assert check.returncode == 0, check.stdout + check.stderr
    assert not [line for line in check.stdout.splitlines() if line.startswith("ERROR")]
    before = path.read_bytes()
    baked = tmp_path / "baked.usdc"
    end = [] if muscles is not None else ["--end", 1]  # the sample: its first two frames
    bake = usdarm_command("bake", path, "-o", baked, *end, cwd=tmp_path)
    assert bake.returncode == 0, bake.stdout + bake.stderr
    assert path.read_bytes() == before
    assert_bake_moves_the_skin(baked)


@pytest.mark.parametrize("name", sorted(n for n, m in USDA_FILES.items() if m is not None))
def test_hand_authored_muscle_binds_skin(name, tmp_path):
    """Each example's muscle reaches its skin: `usdarm bind` gives some vertices a local weight."""
    bound = tmp_path / "bound.usda"
    result = usdarm_command("bind", SAMPLES / name, "-o", bound, cwd=tmp_path)
    assert result.returncode == 0, result.stdout + result.stderr
    stage = Usd.Stage.Open(str(bound))
    (skin,) = skin_meshes(stage)
    weights = np.array(skin.GetPrim().GetAttribute("primvars:arm:localWeight").Get(), dtype=np.float64)
    assert (weights > 0).sum() >= 5


def test_sample_arm_usda_is_what_usdarm_sample_writes(tmp_path):
    written = tmp_path / "arm.usda"
    result = usdarm_command("sample", "-o", written, cwd=tmp_path)
    assert result.returncode == 0, result.stdout + result.stderr
    assert (SAMPLES / "arm.usda").read_bytes() == written.read_bytes(), (
        "samples/arm.usda is stale: regenerate it with `usdarm sample -o samples/arm.usda`")
