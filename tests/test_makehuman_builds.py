"""tests/assets/makehuman_builds.py's unit and axis conversion: the skinned body is the same body.

The builds themselves need the anny wheel's MakeHuman data (not downloaded by the tests); the
conversion is checked on tests/assets/humanoid.py's body, which has the same layout."""

import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
from pxr import Usd, UsdGeom, UsdSkel

sys.path.insert(0, str(Path(__file__).resolve().parent / "assets"))
import humanoid  # noqa: E402
import makehuman_builds  # noqa: E402


def skinned(path, time):
    stage = Usd.Stage.Open(str(path))
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(next(p for p in stage.Traverse() if p.IsA(UsdSkel.Root)))
    cache.Populate(root, Usd.PrimDefaultPredicate)
    out = []
    for binding in cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate):
        query = cache.GetSkelQuery(binding.GetSkeleton())
        xforms = query.ComputeSkinningTransforms(time)
        for target in binding.GetSkinningTargets():
            mesh = UsdGeom.Mesh(target.GetPrim())
            points = mesh.GetPointsAttr().Get()
            target.ComputeSkinnedPoints(xforms, points, time)
            out.append(np.array(points, dtype=np.float64))
    return stage, out


@pytest.mark.parametrize("centimetres, y_up", [(True, False), (False, True), (True, True)])
def test_converted_body_skins_to_the_same_points(tmp_path, centimetres, y_up):
    metres = tmp_path / "m.usda"
    humanoid.build(metres, cell=0.05, side="L", frames=3)
    other = tmp_path / "other.usda"
    shutil.copy(metres, other)
    makehuman_builds.convert(other, centimetres=centimetres, y_up=y_up)
    a = (100.0 if centimetres else 1.0) * (np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]) if y_up else np.eye(3))
    stage, converted = skinned(other, 2.0)
    assert UsdGeom.GetStageMetersPerUnit(stage) == (0.01 if centimetres else 1.0)
    assert UsdGeom.GetStageUpAxis(stage) == (UsdGeom.Tokens.y if y_up else UsdGeom.Tokens.z)
    _, original = skinned(metres, 2.0)
    assert len(converted) == len(original) > 0
    for p, q in zip(original, converted):
        assert np.abs(p @ a - q).max() < 1e-4 * np.abs(a).max()
    # the frame moves the arm: the check is not only of rest points
    assert np.abs(skinned(metres, 2.0)[1][0] - skinned(metres, 0.0)[1][0]).max() > 0.01


def write_target(path, rows):
    import gzip
    with gzip.open(path, "wt") as f:
        f.write("# a test target\n")
        for v, d in rows.items():
            f.write(f"{v} {d[0]} {d[1]} {d[2]}\n")


def test_a_corner_adds_the_mean_ethnic_gender_age_target_and_its_universal_target(tmp_path):
    folder = tmp_path / "targets" / "macrodetails"
    folder.mkdir(parents=True)
    for k, ethnicity in enumerate(makehuman_builds.ETHNICITIES):
        write_target(folder / f"{ethnicity}-female-old.target.gz", {1: (3.0 * (k + 1), 0, 0)})
        write_target(folder / f"{ethnicity}-male-old.target.gz", {1: (100.0, 0, 0)})
    write_target(folder / "universal-female-old-maxmuscle-minweight.target.gz", {2: (0, 0.5, 0), 1: (0, 0, 1.0)})
    offsets = makehuman_builds.corner_offsets(tmp_path, "female-old-maxmuscle-minweight", 4)
    # gender and age: the mean of the three ethnic targets (3, 6, 9 -> 6); muscle and weight on top
    np.testing.assert_allclose(offsets, [[0, 0, 0], [6.0, 0, 1.0], [0, 0.5, 0], [0, 0, 0]])
    with pytest.raises(FileNotFoundError, match="universal-female-old-maxmuscle-maxweight"):
        makehuman_builds.corner_offsets(tmp_path, "female-old-maxmuscle-maxweight", 4)
    with pytest.raises(ValueError, match="gender-age-muscle-weight"):
        makehuman_builds.corner_offsets(tmp_path, "female-old", 4)
