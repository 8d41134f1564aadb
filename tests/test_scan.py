"""usdarm import-scan: point clouds reconstructed within a stated Hausdorff distance, meshes cleaned,
a skeleton fitted to a scanned body from landmarks and rigged."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from pxr import Usd, UsdGeom, UsdSkel

from usdarm import cli, scan
from usdarm.rig import Rig

sys.path.insert(0, str(Path(__file__).parent / "assets"))
import humanoid  # noqa: E402


def _capsule_cloud(n=6000):
    mesh = trimesh.creation.capsule(height=40.0, radius=5.0, count=[24, 24])
    points, _ = trimesh.sample.sample_surface(mesh, n, seed=0)
    return mesh, points


def test_point_cloud_reconstruction_hausdorff():
    """Points sampled from a known capsule (50 x 10 x 10): the two-sided Hausdorff distance of the
    reconstruction to the true surface is < 0.75 grid cells and < 0.5 % of the bounding diagonal."""
    mesh, points = _capsule_cloud()
    verts, faces, h = scan.reconstruct_surface(points)
    d = scan.hausdorff(verts, faces, mesh.vertices, mesh.faces, samples=8000)
    diagonal = np.linalg.norm(mesh.bounds[1] - mesh.bounds[0])
    assert d < 0.75 * h and d < 0.005 * diagonal, (d, h, diagonal)
    assert scan.is_closed(faces)


def test_torus_reconstruction_keeps_the_hole():
    mesh = trimesh.creation.torus(major_radius=10.0, minor_radius=3.0, major_sections=48, minor_sections=24)
    points, _ = trimesh.sample.sample_surface(mesh, 8000, seed=1)
    verts, faces, h = scan.reconstruct_surface(points)
    out = trimesh.Trimesh(verts, faces, process=False)
    assert out.euler_number == 0  # genus 1
    assert scan.hausdorff(verts, faces, mesh.vertices, mesh.faces, samples=5000) < 1.0 * h


@pytest.mark.parametrize("suffix", [".xyz", ".pts", ".ply"])
def test_import_point_cloud_files(tmp_path, suffix):
    _, points = _capsule_cloud(3000)
    path = tmp_path / f"cloud{suffix}"
    if suffix == ".ply":
        trimesh.PointCloud(points).export(str(path))
    elif suffix == ".pts":
        path.write_text(f"{len(points)}\n" + "\n".join(f"{x} {y} {z} 10 200 200 200" for x, y, z in points))
    else:
        np.savetxt(path, points)
    out = tmp_path / "skin.usda"
    assert cli.main(["import-scan", str(path), "-o", str(out), "-q", "--meters-per-unit", "0.01"]) == 0
    stage = Usd.Stage.Open(str(out))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Scan/Skin"))
    assert mesh.GetSubdivisionSchemeAttr().Get() == "none"
    assert UsdGeom.GetStageMetersPerUnit(stage) == 0.01
    assert len(mesh.GetPointsAttr().Get()) > 500 and mesh.GetExtentAttr().Get() is not None


def test_mesh_cleaned_to_closed_manifold(tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=10.0)
    faces = sphere.faces[5:]  # a hole
    faces = np.vstack([faces, faces[:3]])  # duplicate faces
    verts = np.vstack([sphere.vertices, sphere.vertices[:10]])  # unreferenced duplicates
    path = tmp_path / "holey.obj"
    trimesh.Trimesh(verts, faces, process=False).export(str(path))
    v, f, notes = scan.clean_mesh(*scan.read_scan(path))
    assert scan.is_closed(f) and notes
    assert trimesh.Trimesh(v, f, process=False).volume > 0


def test_bad_scans_exit_2(tmp_path):
    (tmp_path / "few.xyz").write_text("0 0 0\n1 1 1\n")
    (tmp_path / "x.abc").write_text("")
    for name in ("few.xyz", "x.abc", "missing.obj"):
        out = tmp_path / "o.usda"
        assert cli.main(["import-scan", str(tmp_path / name), "-o", str(out), "-q"]) == 2
        assert not out.exists()


def test_landmarks_fit_skeleton_and_rig(tmp_path):
    """A scanned body (the home-made humanoid's skin as an OBJ, metres, Z-up) with shoulder, elbow and
    wrist landmarks: a skeleton of the paper's joints is fitted and the muscles rigged."""
    points, faces = humanoid.skin_mesh(cell=0.03)
    path = tmp_path / "body.obj"
    trimesh.Trimesh(points, faces, process=False).export(str(path))
    pos = {p.rsplit("/", 1)[-1]: x for p, x in humanoid.joints_and_positions()}
    marks = tmp_path / "marks.json"
    marks.write_text(json.dumps({"shoulder": pos["L_UpperArm"].tolist(), "elbow": pos["L_Elbow"].tolist(),
                                 "wrist": pos["L_Wrist"].tolist(), "side": "L"}))
    out = tmp_path / "arm.usda"
    assert cli.main(["import-scan", str(path), "-o", str(out), "--landmarks", str(marks), "--up-axis", "Z",
                     "--meters-per-unit", "1", "-q"]) == 0
    stage = Usd.Stage.Open(str(out))
    rig = Rig(stage)
    assert len(rig.muscles) == 7
    bind = rig.bind_transforms[:, 3, :3]
    gh, uh = bind[rig.joints.index(rig.skeleton_settings.roles["GH"])], bind[rig.joints.index(rig.skeleton_settings.roles["UH"])]
    assert np.linalg.norm(gh - pos["L_UpperArm"]) < 0.03 and np.linalg.norm(uh - pos["L_Elbow"]) < 0.03
    assert abs(np.linalg.norm(uh - gh) - humanoid.HUMERUS) < 0.03  # bone length from the skin
    anim = UsdSkel.Animation(stage.GetPrimAtPath("/Arm/Skeleton/Motion"))
    assert len(anim.GetRotationsAttr().GetTimeSamples()) == 49


def test_scan_motion_on_the_samples_own_joints_is_the_sample_motion():
    """import-scan drives its fitted joints with the sample's motion: on the sample's own bind pose
    (a left arm) it gives the sample's animation exactly, and a right arm's girdle and forearm
    turn the other way about the same axes."""
    from usdarm.kernels.rotations import quat_to_matrix
    from usdarm.sample_arm import motion, skeleton

    frames = range(motion.FIRST_FRAME, motion.LAST_FRAME + 1)
    times, rotations, translations = scan.motion_on_joints(skeleton.bind_transforms(), skeleton.PARENTS, "L", frames)
    sample_times, sample_rotations, sample_translations = motion.animation()
    np.testing.assert_array_equal(times, sample_times)
    np.testing.assert_allclose(rotations, sample_rotations, atol=1e-12)
    np.testing.assert_allclose(translations, sample_translations[0], atol=1e-12)
    _, right, _ = scan.motion_on_joints(skeleton.bind_transforms(), skeleton.PARENTS, "R", frames)
    rest = skeleton.rest_local_transforms()[:, :3, :3]
    flex = motion.FULL_FLEXION_FRAME
    delta_left = quat_to_matrix(rotations[flex]) @ np.linalg.inv(rest)
    delta_right = quat_to_matrix(right[flex]) @ np.linalg.inv(rest)
    ur = skeleton.JOINT_ROLES.index("UR")
    uh = skeleton.JOINT_ROLES.index("UH")
    np.testing.assert_allclose(delta_right[ur], delta_left[ur].T, atol=1e-12)  # pronation mirrored
    np.testing.assert_allclose(delta_right[uh], delta_left[uh], atol=1e-12)  # elbow flexion kept
