"""Every file usdarm writes passes all of usd-core's UsdValidation validators, unfiltered.

The outputs of sample, bind, bake, a chunked bake's stitched stage (and its chunks), rig and
import-scan; ``usdarm check`` reports usd-core's findings as they are, naming the validator.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from pxr import Usd, UsdValidation

from small_rigs import make_tube_rig
from usdarm import check, cli, farm

sys.path.insert(0, str(Path(__file__).parent / "assets"))
import humanoid  # noqa: E402


def validation_errors(path) -> list[str]:
    """Every error any registered usd-core validator reports on the stage at ``path``."""
    validators = list(UsdValidation.ValidationRegistry().GetOrLoadAllValidators())
    context = UsdValidation.ValidationContext(validators)
    stage = Usd.Stage.Open(str(path))
    return [f"{e.GetIdentifier()}: {' '.join(e.GetMessage().split())}" for e in context.Validate(stage)
            if not e.HasNoError() and e.GetType() == UsdValidation.ValidationErrorType.Error]


def test_sample_bind_bake_and_stitch_outputs_validate(tmp_path):
    sample = tmp_path / "arm.usda"
    assert cli.main(["sample", "-o", str(sample), "-q"]) == 0
    rig = tmp_path / "tube.usda"
    make_tube_rig(rig, frames=6)
    bound = tmp_path / "bound.usda"
    assert cli.main(["bind", str(rig), "-o", str(bound), "-q"]) == 0
    baked = tmp_path / "baked.usdc"
    assert cli.main(["bake", str(bound), "-o", str(baked), "-q"]) == 0
    stitched = tmp_path / "shot.usda"
    farm.bake_chunked(rig, stitched, chunk_frames=3, workers=1, progress=False)
    chunks = sorted((tmp_path / "shot.chunks").iterdir())
    assert len(chunks) == 2
    for path in [sample, rig, bound, baked, stitched, *chunks]:
        assert validation_errors(path) == [], path.name


def test_rig_and_import_scan_outputs_validate(tmp_path):
    body = tmp_path / "body.usda"
    humanoid.build(body, cell=0.03, side="R", frames=3)
    rigged = tmp_path / "rigged.usda"
    assert cli.main(["rig", str(body), "--side", "R", "-o", str(rigged), "-q"]) == 0
    rng = np.random.default_rng(0)
    directions = rng.normal(size=(3000, 3))
    cloud = directions / np.linalg.norm(directions, axis=1, keepdims=True) * (4.0, 10.0, 4.0)
    scan = tmp_path / "cloud.xyz"
    np.savetxt(scan, cloud)
    imported = tmp_path / "scan.usda"
    assert cli.main(["import-scan", str(scan), "-o", str(imported), "-q", "--meters-per-unit", "0.01"]) == 0
    for path in [rigged, imported]:
        assert validation_errors(path) == [], path.name


def test_check_reports_usd_core_findings_unfiltered_with_their_validator():
    stage = make_tube_rig()
    stage.GetPrimAtPath("/Arm").SetTypeName("Xform")  # skinned prims no longer under a SkelRoot
    findings = [f for f in check.check_stage(stage) if "InvalidSkelBindingAPIApply" in f.message]
    assert {f.prim for f in findings} == {"/Arm/Skin", "/Arm/Skel"}
    assert all("usdSkelValidators:SkelBindingApiValidator" in f.message for f in findings)
