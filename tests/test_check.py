"""usdarm check: clean on good rigs (unbaked, bound, baked), and each planted problem named by prim and attribute."""

from __future__ import annotations

import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, Vt

from small_rigs import make_tube_rig
from usdarm import authoring, bake, baked, check, cli, tokens
from usdarm.errors import ERROR, WARNING

SKIN, SKEL, ANIM = "/Arm/Skin", "/Arm/Skel", "/Arm/Skel/Anim"
BICEPS, CHAIN = "/Arm/Muscles/Biceps", "/Arm/Muscles/Chain"


def _usdarm(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "usdarm", *map(str, args)], capture_output=True, text=True,
                          timeout=300)


@pytest.fixture(scope="module")
def tube_files(tmp_path_factory) -> dict[str, Path]:
    """The tube rig, its `usdarm bind` output, its bake, and the bake of the bound file (.usdc)."""
    root = tmp_path_factory.mktemp("tube")
    files = {"rig": root / "rig.usda", "bound": root / "bound.usda", "baked": root / "baked.usda",
             "baked_bound": root / "baked_bound.usdc"}
    make_tube_rig(files["rig"])
    with ThreadPoolExecutor(2) as pool:
        bind = pool.submit(_usdarm, "bind", files["rig"], "-o", files["bound"])
        baked = pool.submit(_usdarm, "bake", "-q", files["rig"], "-o", files["baked"])
        assert bind.result().returncode == 0, bind.result().stderr
        baked_bound = pool.submit(_usdarm, "bake", "-q", files["bound"], "-o", files["baked_bound"])
        assert baked.result().returncode == 0, baked.result().stderr
        assert baked_bound.result().returncode == 0, baked_bound.result().stderr
    return files


def _wheres(findings, severity=ERROR) -> set[str]:
    return {f.where for f in findings if f.severity == severity}


# ----------------------------------------------------------------------------- clean inputs


@pytest.mark.parametrize("name", ["rig", "bound", "baked", "baked_bound"])
def test_clean_on_good_rigs(name, tube_files, capsys):
    code = cli.main(["check", str(tube_files[name])])
    out = capsys.readouterr().out
    assert code == 0, out
    # not even a warning (every muscle binds skin, every mesh is closed): only the closing line
    assert out.splitlines() == [f"clean: 0 errors, 0 warnings in {tube_files[name]}"], out


def test_clean_bake_through_the_command(tube_files):
    result = _usdarm("check", tube_files["baked"])
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout == f"clean: 0 errors, 0 warnings in {tube_files['baked']}\n" and result.stderr == ""


def test_baked_stage_is_recognised(tube_files):
    stage = Usd.Stage.Open(str(tube_files["baked"]))
    assert baked.baked_skel_roots(stage) == [Sdf.Path("/Arm")]
    assert baked.baked_skel_roots(Usd.Stage.Open(str(tube_files["rig"]))) == []


def test_skel_binding_outside_a_skel_root_is_reported_unless_baked():
    """usd-core's validator finding is reported where the skinned prims are not under a SkelRoot."""
    stage = make_tube_rig()
    stage.GetPrimAtPath("/Arm").SetTypeName("Xform")
    findings = check.check_stage(stage)
    validator = [f for f in findings if "InvalidSkelBindingAPIApply" in f.message]
    assert {f.prim for f in validator} == {SKIN, SKEL}
    assert any(f.prim == SKEL and "not under a SkelRoot" in f.message for f in findings)


# ----------------------------------------------------------------------------- planted problems


def test_planted_problems_are_all_found(tmp_path, capsys):
    path = tmp_path / "planted.usda"
    stage = make_tube_rig(path)
    stage.GetPrimAtPath(CHAIN).GetAttribute(tokens.RADII).Set(Vt.FloatArray([1.2, 0.0, 1.0]))
    stage.GetPrimAtPath(BICEPS).GetAttribute(tokens.ORIGIN_JOINT).Set("Clavicle")
    skel = stage.GetPrimAtPath(SKEL)
    skel.ApplyAPI(tokens.SKELETON_API)
    skel.GetAttribute(tokens.ROLE_ATTRIBUTES["thorax"]).Set("Spine")
    skel.GetAttribute(tokens.BINDING_OFFSETS).Set(Vt.FloatArray([0.0, 1.0]))
    translations = stage.GetPrimAtPath(ANIM).GetAttribute("translations")
    values = list(translations.Get())
    values[1] = (0.0, float("nan"), 0.0)
    translations.Set(Vt.Vec3fArray(values), 3)
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(SKIN))  # drop the last triangle: a hole in the skin
    counts = list(mesh.GetFaceVertexCountsAttr().Get())
    mesh.GetFaceVertexCountsAttr().Set(Vt.IntArray(counts[:-1]))
    mesh.GetFaceVertexIndicesAttr().Set(Vt.IntArray(list(mesh.GetFaceVertexIndicesAttr().Get())[:-3]))
    double_sided = Sdf.AttributeSpec(stage.GetRootLayer().GetPrimAtPath(SKIN), "doubleSided", Sdf.ValueTypeNames.Int)
    double_sided.default = 1  # the schema says bool: usd-core's AttributeTypeMismatch validator
    stage.Save()

    findings = check.check_file(path)
    assert _wheres(findings) == {
        f"{CHAIN}.{tokens.RADII}",
        f"{BICEPS}.{tokens.ORIGIN_JOINT}",
        f"{SKEL}.{tokens.ROLE_ATTRIBUTES['thorax']}",
        f"{SKEL}.{tokens.BINDING_OFFSETS}",
        f"{ANIM}.translations",
        f"{SKIN}.doubleSided",
    }, "\n".join(map(str, findings))
    # usdarm copes with an open skin: a warning, not an error
    assert f"{SKIN}.faceVertexIndices" in _wheres(findings, WARNING)
    by_where = {f.where: f for f in findings}
    assert "closed manifold" in by_where[f"{SKIN}.faceVertexIndices"].message
    assert "at time 3" in by_where[f"{ANIM}.translations"].message
    assert "AttributeTypeMismatch" in by_where[f"{SKIN}.doubleSided"].message

    assert cli.main(["check", str(path)]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(findings) + 1
    assert lines[-1].startswith(f"not clean: {sum(f.severity == ERROR for f in findings)} errors, ")
    assert f"ERROR {CHAIN}.{tokens.RADII}: must be finite and > 0; smallest is 0" in lines


def test_stage_metadata_validators_run():
    stage = make_tube_rig()
    stage.GetRootLayer().pseudoRoot.ClearInfo("metersPerUnit")
    findings = check.check_stage(stage)
    assert [f.where for f in findings if "MissingMetersPerUnitMetadata" in f.message] == ["<stage>"]


def test_a_muscle_that_binds_no_skin_is_a_warning(tmp_path, capsys):
    path = tmp_path / "far.usda"
    stage = make_tube_rig(path)
    for name, x in (("Far", 80.0), ("Unlisted", 0.0)):
        authoring.define_muscle(stage, f"/Arm/Muscles/{name}", authoring.MuscleSpec(
            "point", skeleton=SKEL, origin_joint="Shoulder", origin_point=(x, -5, 0),
            insertion_joint="Shoulder/Elbow", insertion_point=(x, -20, 0), axes=(6.0, 1.0, 1.0),
        ))
    listed = [BICEPS, CHAIN, "/Arm/Muscles/Sheet", "/Arm/Muscles/Far"]
    authoring.apply_skin_settings(stage.GetPrimAtPath(SKIN), muscles=listed, weight_smoothing=8)
    stage.Save()

    findings = check.check_file(path)
    assert _wheres(findings) == set()
    assert _wheres(findings, WARNING) == {"/Arm/Muscles/Far", "/Arm/Muscles/Unlisted"}
    messages = {f.prim: f.message for f in findings}
    assert "arm:alpha" in messages["/Arm/Muscles/Far"]
    assert "no skin lists it" in messages["/Arm/Muscles/Unlisted"]
    assert cli.main(["check", str(path)]) == 0  # warnings only
    assert capsys.readouterr().out.count("WARNING") == 2


def test_problems_in_a_baked_stage(tube_files, tmp_path):
    """Over a bake: a NaN in one baked sample of the skin, a hole in a muscle preview."""
    path = tmp_path / "baked_over.usda"
    layer = Sdf.Layer.CreateNew(str(path))
    layer.subLayerPaths.append(str(tube_files["baked"]))
    layer.defaultPrim = "Arm"  # stage hygiene, or usd-core's StageMetadataCheckers say so
    layer.pseudoRoot.SetInfo("upAxis", "Y")
    layer.pseudoRoot.SetInfo("metersPerUnit", 0.01)
    layer.Save()
    stage = Usd.Stage.Open(str(path))
    preview = f"/Arm/{bake.PREVIEW_SCOPE}/Biceps"
    points = stage.GetPrimAtPath(SKIN).GetAttribute("points")
    values = np.array(points.Get(2), dtype=np.float32)
    values[10, 0] = np.inf
    points.Set(Vt.Vec3fArray.FromNumpy(values), 2)
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(preview))
    counts = list(mesh.GetFaceVertexCountsAttr().Get())
    mesh.GetFaceVertexCountsAttr().Set(Vt.IntArray(counts[:-1]))
    mesh.GetFaceVertexIndicesAttr().Set(Vt.IntArray(list(mesh.GetFaceVertexIndicesAttr().Get())[:-3]))
    stage.Save()

    findings = check.check_file(path)
    assert _wheres(findings) == {f"{SKIN}.points", f"{preview}.faceVertexIndices"}, "\n".join(map(str, findings))
    by_where = {f.where: f for f in findings}
    assert "element 10" in by_where[f"{SKIN}.points"].message and "time 2" in by_where[f"{SKIN}.points"].message
    assert "closed manifold" in by_where[f"{preview}.faceVertexIndices"].message
