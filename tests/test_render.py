"""usdarm.render: numbers first (faces, colours, camera framing, stage reading), then pictures.

Pictures are rendered off-screen and checked by pixel statistics, never against
stored images: size, coverage, colours present, determinism, shared cameras.
"""

import sys

import imageio.v3 as iio
import numpy as np
import pytest
import pyvista as pv
from pxr import Gf, Usd, UsdGeom, UsdSkel, Vt

from usdarm import render, show, tokens
from usdarm.errors import UsdArmError

PANEL = (256, 256)


# ----------------------------------------------------------------------------- test scene


def _ellipsoid(center, axes, *, resolution=20):
    sphere = pv.Sphere(radius=1.0, theta_resolution=resolution, phi_resolution=resolution)
    return np.asarray(sphere.points) * np.asarray(axes) + np.asarray(center), sphere.faces.reshape(-1, 4)[:, 1:]


def _arm_scene(flex=0.0, *, muscles=True, title=None, up_axis="Y"):
    """A skin icosphere stretched along the up axis, two muscle ellipsoids, a two-bone skeleton.

    flex moves the biceps along the up axis (an animation parameter).
    """
    icosphere = pv.Icosphere(radius=1.0, nsub=2)
    skin_points = np.asarray(icosphere.points) * (0.55, 1.6, 0.55)
    biceps_points, biceps_faces = _ellipsoid((0.18, 0.2 + 0.3 * flex, 0.12), (0.2, 0.8, 0.2))
    triceps_points, triceps_faces = _ellipsoid((-0.18, -0.1, -0.1), (0.22, 0.9, 0.22))
    joints = np.array([(0.0, 1.5, 0.0), (0.0, 0.0, 0.0), (0.05, -1.5, 0.1)])
    meshes = [render.SceneMesh("skin", skin_points, icosphere.faces, role="skin")]
    if muscles:
        meshes += [
            render.SceneMesh("biceps", biceps_points, biceps_faces, role="muscle"),
            render.SceneMesh("triceps", triceps_points, triceps_faces, role="muscle"),
        ]
    scene = render.RenderScene(
        meshes=meshes, bones=[(joints[0], joints[1]), (joints[1], joints[2])], joints=joints, title=title
    )
    if up_axis == "Z":  # the same arm, standing along +Z
        yz = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])  # row vectors: (x, y, z) -> (x, -z, y)
        for mesh in scene.meshes:
            mesh.points = mesh.points @ yz
        scene = render.RenderScene(
            meshes=scene.meshes,
            bones=[(a @ yz, b @ yz) for a, b in scene.bones],
            joints=scene.joints @ yz,
            up_axis="Z",
        )
    return scene


def _background_mask(image):
    background = np.round(np.array(render.BACKGROUND_COLOR) * 255).astype(int)
    return np.all(np.abs(image.astype(int) - background) <= 2, axis=-1)


def _hue_saturation(image):
    """(h, w, 3) uint8 -> hue in degrees (h, w), saturation (h, w)."""
    rgb = image.astype(np.float64) / 255.0
    high, low = rgb.max(axis=-1), rgb.min(axis=-1)
    chroma = high - low
    safe = np.where(chroma > 0, chroma, 1.0)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    hue = np.where(
        high == r, ((g - b) / safe) % 6.0, np.where(high == g, (b - r) / safe + 2.0, (r - g) / safe + 4.0)
    )
    hue = np.where(chroma > 0, hue * 60.0, 0.0)
    saturation = np.where(high > 0, chroma / np.where(high > 0, high, 1.0), 0.0)
    return hue, saturation


def _pixels_of_color(image, color, *, hue_tolerance=15.0, min_saturation=0.45):
    """How many pixels carry the hue of ``color`` (an RGB in [0, 1]) with strong saturation."""
    hue, saturation = _hue_saturation(image)
    target_hue, _ = _hue_saturation(np.round(np.array(color, dtype=float) * 255).astype(np.uint8)[None, None])
    difference = np.abs((hue - target_hue[0, 0] + 180.0) % 360.0 - 180.0)
    return int(np.count_nonzero((difference <= hue_tolerance) & (saturation >= min_saturation)))


@pytest.fixture(scope="module")
def arm_image(tmp_path_factory):
    path = render.render_png(
        _arm_scene(), tmp_path_factory.mktemp("render") / "arm.png", view="three-quarter", window_size=(320, 256)
    )
    return iio.imread(path)


# ----------------------------------------------------------------------------- numbers first


def test_faces_from_usd_is_the_pyvista_layout():
    flat = render.faces_from_usd([3, 4], [0, 1, 2, 0, 2, 3, 4])
    assert flat.tolist() == [3, 0, 1, 2, 4, 0, 2, 3, 4]
    assert flat.dtype == np.int64


def test_scene_mesh_accepts_triangles_flat_and_usd_alike():
    points = np.zeros((4, 3))
    triangles = np.array([[0, 1, 2], [0, 2, 3]])
    from_triangles = render.SceneMesh("a", points, triangles)
    from_flat = render.SceneMesh("a", points, [3, 0, 1, 2, 3, 0, 2, 3])
    from_usd = render.SceneMesh.from_usd("a", points, [3, 3], triangles.reshape(-1))
    assert from_triangles.faces.tolist() == from_flat.faces.tolist() == from_usd.faces.tolist()


@pytest.mark.parametrize(
    ("points", "faces", "role", "attribute"),
    [
        (np.zeros((3, 3)), [[0, 1, 3]], "skin", "faces"),  # index out of range
        (np.zeros((3, 2)), [[0, 1, 2]], "skin", "points"),  # not (n, 3)
        (np.zeros((3, 3)), [3, 0, 1], "skin", "faces"),  # flat array cut mid-face
        (np.zeros((3, 3)), [[0, 1, 2]], "tendon", "role"),
    ],
)
def test_scene_mesh_names_the_bad_field(points, faces, role, attribute):
    with pytest.raises(UsdArmError) as raised:
        render.SceneMesh("biceps", points, faces, role=role)
    assert raised.value.prim == "biceps" and raised.value.attribute == attribute


def test_usd_topology_errors_name_the_attribute():
    with pytest.raises(UsdArmError) as raised:
        render.SceneMesh.from_usd("skin", np.zeros((4, 3)), [3, 3], [0, 1, 2, 3])
    assert raised.value.attribute == "faceVertexIndices"


def test_muscle_colors_are_deterministic_and_distinct():
    names = [f"muscle{i}" for i in range(len(render.MUSCLE_PALETTE))]
    colors = render.muscle_colors(names)
    assert colors == render.muscle_colors(list(reversed(names)))
    assert len(set(colors.values())) == len(names)
    assert set(colors.values()) <= set(render.MUSCLE_PALETTE)
    more = render.muscle_colors(names + ["extra"])  # past the palette: colours repeat, still defined
    assert len(more) == len(names) + 1


@pytest.mark.parametrize("up_axis", ["Y", "Z"])
@pytest.mark.parametrize("view", render.VIEWS)
@pytest.mark.parametrize("aspect", [1.0, 2.0, 0.5])
def test_camera_sees_every_corner_and_keeps_the_up_axis_up(view, up_axis, aspect):
    bounds = np.array([[-0.3, -1.6, -0.4], [0.5, 1.4, 0.2]])
    camera = render.camera_for_bounds(bounds, view=view, up_axis=up_axis, aspect=aspect)
    position, focal, up = (np.array(v) for v in (camera.position, camera.focal_point, camera.view_up))
    forward = (focal - position) / np.linalg.norm(focal - position)
    right = np.cross(forward, up)
    corners = np.array(np.meshgrid(*bounds.T)).reshape(3, -1).T
    relative = corners - position
    depth = relative @ forward
    near, far = camera.clipping_range
    assert np.all(depth > near) and np.all(depth < far)
    tan_half = np.tan(np.radians(camera.view_angle) / 2)
    assert np.all(np.abs(relative @ up) / depth <= tan_half * (1 + 1e-9))
    assert np.all(np.abs(relative @ right) / depth <= tan_half * aspect * (1 + 1e-9))
    # Tight: some corner touches the padded frame.
    used = np.max(np.maximum(np.abs(relative @ up) / tan_half, np.abs(relative @ right) / (tan_half * aspect)) / depth)
    assert used == pytest.approx(1 / render.FRAME_PADDING, rel=1e-6)
    stage_up = np.array([0.0, 1.0, 0.0]) if up_axis == "Y" else np.array([0.0, 0.0, 1.0])
    assert np.dot(up, stage_up) > 0.9  # upright in every view
    assert abs(np.dot(forward, stage_up)) < 0.5
    if view == "front":
        front = np.array([0.0, 0.0, 1.0]) if up_axis == "Y" else np.array([0.0, -1.0, 0.0])
        assert np.allclose(-forward, front)


def test_bad_view_and_up_axis_are_refused():
    with pytest.raises(UsdArmError):
        render.camera_for_bounds(np.zeros((2, 3)), view="top")
    with pytest.raises(UsdArmError):
        render.RenderScene(up_axis="X")
    with pytest.raises(UsdArmError, match="nothing to render"):
        render.render_image(render.RenderScene(), window_size=PANEL)


# ----------------------------------------------------------------------------- pictures


def test_render_png_has_the_window_size_and_covers_the_frame(arm_image):
    assert arm_image.shape == (256, 320, 3) and arm_image.dtype == np.uint8
    drawn = ~_background_mask(arm_image)
    assert drawn.mean() > 0.12  # the arm fills a good part of the frame
    rows, columns = np.nonzero(drawn)
    # Framed: drawn pixels reach close to the top and bottom edge but are not cut off.
    assert rows.min() > 0 and rows.max() < arm_image.shape[0] - 1
    assert rows.min() < 0.15 * arm_image.shape[0] and rows.max() > 0.85 * arm_image.shape[0]
    assert abs((columns.min() + columns.max()) / 2 - arm_image.shape[1] / 2) < 0.1 * arm_image.shape[1]


def test_render_png_shows_each_muscle_colour(arm_image):
    colors = render.muscle_colors(["biceps", "triceps"])
    without_muscles = render.render_image(_arm_scene(muscles=False), view="three-quarter", window_size=(320, 256))
    for name, color in colors.items():
        assert _pixels_of_color(arm_image, color) > 400, name
        assert _pixels_of_color(without_muscles, color) < 20, name


def test_render_is_deterministic(arm_image):
    again = render.render_image(_arm_scene(), view="three-quarter", window_size=(320, 256))
    assert np.array_equal(again, arm_image)


def test_z_up_arm_stands_upright():
    image = render.render_image(_arm_scene(up_axis="Z"), view="front", window_size=PANEL)
    rows, columns = np.nonzero(~_background_mask(image))
    assert np.ptp(rows) > 2.5 * np.ptp(columns)  # tall, not lying down


def test_side_by_side_has_two_distinct_halves(tmp_path):
    scenes = [_arm_scene(), _arm_scene(muscles=False)]
    path = render.render_side_by_side(scenes, ["usdarm", "LBS"], tmp_path / "compare.png", window_size=(512, 256))
    image = iio.imread(path)
    assert image.shape == (256, 512, 3)
    left, right = image[:, :256], image[:, 256:]
    assert (~_background_mask(left)).mean() > 0.1 and (~_background_mask(right)).mean() > 0.1
    assert not np.array_equal(left, right)
    colors = render.muscle_colors(["biceps", "triceps"])
    for color in colors.values():
        assert _pixels_of_color(left, color) > 200 and _pixels_of_color(right, color) < 20
    # One shared camera: the skin's silhouette is in the same place in both panels.
    left_columns = np.nonzero((~_background_mask(left)).any(axis=0))[0]
    right_columns = np.nonzero((~_background_mask(right)).any(axis=0))[0]
    assert abs(left_columns.min() - right_columns.min()) <= 2 and abs(left_columns.max() - right_columns.max()) <= 2


def test_reused_plotter_renders_each_frame_as_a_fresh_one():
    scenes = [_arm_scene(flex) for flex in (0.0, 1.0)]
    camera = render.camera_for_scenes(scenes, view="side")
    frames = list(render.render_frames(scenes, window_size=PANEL, camera=camera))
    assert not np.array_equal(frames[0], frames[1])
    assert np.array_equal(frames[1], render.render_image(scenes[1], window_size=PANEL, camera=camera))


def test_render_animation_writes_every_frame_with_a_fixed_camera(tmp_path):
    scenes = [_arm_scene(flex) for flex in np.linspace(0.0, 1.0, 4)]
    path = render.render_animation(scenes, tmp_path / "flex.gif", fps=12, window_size=PANEL)
    frames = iio.imread(path, index=None)
    assert frames.shape[:3] == (4, 256, 256)
    # The skin does not move, so with one camera its silhouette stays put in every frame.
    silhouettes = [np.nonzero((~_background_mask(frame[..., :3])).any(axis=0))[0] for frame in frames]
    assert len({(s.min(), s.max()) for s in silhouettes}) == 1


def test_render_animation_streams_a_generator_with_given_bounds(tmp_path):
    bounds = render.union_bounds([_arm_scene(0.0), _arm_scene(1.0)])
    scenes = (_arm_scene(flex) for flex in (0.0, 0.5, 1.0))
    path = render.render_animation(scenes, tmp_path / "flex.gif", window_size=PANEL, bounds=bounds)
    assert iio.imread(path, index=None).shape[0] == 3


def test_mp4_without_imageio_ffmpeg_says_what_to_install(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # as if not installed
    with pytest.raises(UsdArmError, match="pip install imageio-ffmpeg"):
        render.render_animation([_arm_scene()], tmp_path / "flex.mp4")
    with pytest.raises(UsdArmError, match=".gif or .mp4"):
        render.render_animation([_arm_scene()], tmp_path / "flex.avi")
    assert list(tmp_path.iterdir()) == []  # nothing half-written


def test_plot_volumes_draws_lines_and_the_band(tmp_path):
    times = np.arange(24.0)
    volumes = {"biceps": 10.0 * (1 + 0.008 * np.sin(times / 4)), "triceps": 12.0 * (1 + 0.015 * np.cos(times / 4))}
    path = render.plot_volumes(times, volumes, tmp_path / "volumes.png", rest={"biceps": 10.0}, window_size=(640, 360))
    image = iio.imread(path)
    assert image.shape == (360, 640, 3)
    assert (np.any(image < 250, axis=-1)).mean() > 0.02  # axes, labels, lines and band on white
    colors = render.muscle_colors(volumes)
    for color in colors.values():
        assert _pixels_of_color(image, color, min_saturation=0.6) > 100
    band = np.array([0.35, 0.75, 0.40]) * 0.25 + 0.75  # the band's green over white
    near_band = np.all(np.abs(image.astype(float) / 255 - band) < 0.04, axis=-1)
    assert near_band.mean() > 0.05
    with pytest.raises(UsdArmError) as raised:
        render.plot_volumes(times, {"biceps": np.ones(3)}, tmp_path / "bad.png")
    assert raised.value.prim == "biceps"


# ----------------------------------------------------------------------------- stage reader


def _stage_with_arm():
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    root = UsdGeom.Xform.Define(stage, "/Arm")  # a baked SkelRoot, retyped to Xform
    UsdGeom.XformCommonAPI(root).SetTranslate((10.0, 0.0, 0.0))
    skin = UsdGeom.Mesh.Define(stage, "/Arm/Skin")
    skin.CreateFaceVertexCountsAttr([3])
    skin.CreateFaceVertexIndicesAttr([0, 1, 2])
    points = skin.CreatePointsAttr()
    points.Set(Vt.Vec3fArray([(0, 0, 0), (1, 0, 0), (0, 1, 0)]), 1.0)
    points.Set(Vt.Vec3fArray([(0, 0, 2), (1, 0, 2), (0, 1, 2)]), 2.0)

    preview = UsdGeom.Mesh.Define(stage, "/Arm/Previews/Mesh0")
    preview.CreateFaceVertexCountsAttr([4])
    preview.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    preview.CreatePointsAttr(Vt.Vec3fArray([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)]))
    preview.GetPrim().AddAppliedSchema(tokens.MUSCLE_PREVIEW_API)
    preview.GetPrim().CreateRelationship(tokens.PREVIEW_MUSCLE).SetTargets(["/Arm/Muscles/biceps"])

    hidden = UsdGeom.Mesh.Define(stage, "/Arm/Hidden")
    hidden.CreateFaceVertexCountsAttr([3])
    hidden.CreateFaceVertexIndicesAttr([0, 1, 2])
    hidden.CreatePointsAttr(Vt.Vec3fArray([(0, 0, 0), (1, 0, 0), (0, 1, 0)]))
    hidden.CreateVisibilityAttr(UsdGeom.Tokens.invisible)
    guide = UsdGeom.Mesh.Define(stage, "/Arm/Guide")
    guide.CreateFaceVertexCountsAttr([3])
    guide.CreateFaceVertexIndicesAttr([0, 1, 2])
    guide.CreatePointsAttr(Vt.Vec3fArray([(0, 0, 0), (1, 0, 0), (0, 1, 0)]))
    guide.CreatePurposeAttr(UsdGeom.Tokens.guide)

    skeleton = UsdSkel.Skeleton.Define(stage, "/Arm/Skeleton")
    skeleton.CreateJointsAttr(["shoulder", "shoulder/elbow"])
    rest = Vt.Matrix4dArray([Gf.Matrix4d(1.0), Gf.Matrix4d(1.0).SetTranslate((0, 0, -3))])
    skeleton.CreateRestTransformsAttr(rest)
    skeleton.CreateBindTransformsAttr(Vt.Matrix4dArray([Gf.Matrix4d(1.0), Gf.Matrix4d(1.0).SetTranslate((0, 0, -3))]))
    animation = UsdSkel.Animation.Define(stage, "/Arm/Skeleton/Animation")
    animation.CreateJointsAttr(["shoulder", "shoulder/elbow"])
    translations = animation.CreateTranslationsAttr()
    translations.Set(Vt.Vec3fArray([(0, 0, 0), (0, 0, -3)]), 1.0)
    translations.Set(Vt.Vec3fArray([(0, 0, 1), (0, 0, -3)]), 2.0)
    animation.CreateRotationsAttr(Vt.QuatfArray([Gf.Quatf(1.0), Gf.Quatf(1.0)]))
    animation.CreateScalesAttr(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1), Gf.Vec3h(1, 1, 1)]))
    UsdSkel.BindingAPI.Apply(skeleton.GetPrim()).CreateAnimationSourceRel().SetTargets([animation.GetPath()])
    return stage


def test_scene_from_stage_reads_points_at_the_time_in_world_space():
    stage = _stage_with_arm()
    for time, z in ((1.0, 0.0), (2.0, 2.0), (1.5, 1.0)):
        scene = show.scene_from_stage(stage, time)
        skin = next(mesh for mesh in scene.meshes if mesh.name == "Skin")
        assert skin.role == "skin"
        np.testing.assert_allclose(skin.points, [(10, 0, z), (11, 0, z), (10, 1, z)], atol=1e-6)
        assert skin.faces.tolist() == [3, 0, 1, 2]
    assert scene.up_axis == "Z"


def test_scene_from_stage_roles_names_visibility_and_purpose():
    scene = show.scene_from_stage(_stage_with_arm(), 1.0, skin_roles={"/Arm/Skin": "other"})
    by_name = {mesh.name: mesh for mesh in scene.meshes}
    assert set(by_name) == {"Skin", "biceps"}  # hidden and guide meshes are left out
    assert by_name["biceps"].role == "muscle"  # named after the muscle it previews
    assert by_name["biceps"].faces.tolist() == [4, 0, 1, 2, 3]
    assert by_name["Skin"].role == "other"


def test_scene_from_stage_draws_the_skeleton_at_the_time():
    stage = _stage_with_arm()
    for time, shoulder_z in ((1.0, 0.0), (2.0, 1.0)):
        scene = show.scene_from_stage(stage, time)
        np.testing.assert_allclose(scene.joints, [(10, 0, shoulder_z), (10, 0, shoulder_z - 3)], atol=1e-6)
        assert len(scene.bones) == 1
        np.testing.assert_allclose(scene.bones[0][0], scene.joints[0])
        np.testing.assert_allclose(scene.bones[0][1], scene.joints[1])
    assert show.scene_from_stage(stage, 1.0, include_skeletons=False).joints.shape == (0, 3)


def test_scene_from_stage_renders(tmp_path):
    stage = _stage_with_arm()
    path = render.render_png(show.scene_from_stage(stage, 2.0), tmp_path / "stage.png", window_size=PANEL)
    assert (~_background_mask(iio.imread(path))).mean() > 0.02


def test_render_animation_writes_mp4_when_imageio_ffmpeg_is_installed(tmp_path):
    pytest.importorskip("imageio_ffmpeg", reason="writing .mp4 needs imageio-ffmpeg (optional)")
    import imageio.v2 as iio2

    scenes = [_arm_scene(flex) for flex in (0.0, 0.5, 1.0)]
    path = render.render_animation(scenes, tmp_path / "flex.mp4", fps=24, window_size=PANEL)
    with iio2.get_reader(str(path), format="FFMPEG") as reader:
        assert sum(1 for _ in reader) == 3


def test_the_volume_plot_legend_sits_right_of_the_curves(tmp_path):
    """The ±1 % band spans the curves' time range; every muscle's legend swatch lies right of it."""
    times = np.arange(49.0)
    names = ["BicepsBrachii", "Brachioradialis", "Deltoid", "PectoralisMajor"]
    volumes = {name: 1.0 + 0.02 * np.sin(times / 8 + i) for i, name in enumerate(names)}
    path = render.plot_volumes(times, volumes, tmp_path / "volumes.png", rest=dict.fromkeys(names, 1.0))
    image = iio.imread(path)
    band = np.array([0.35, 0.75, 0.40]) * 0.25 + 0.75
    near_band = np.all(np.abs(image.astype(float) / 255 - band) < 0.04, axis=-1)
    band_columns = np.flatnonzero(near_band.sum(axis=0) > 0.2 * image.shape[0])  # tall: the band, not its swatch
    last_curve_column = band_columns.max()
    for name, color in render.muscle_colors(volumes).items():
        right = image[:, last_curve_column + 1:]
        assert _pixels_of_color(right, color, min_saturation=0.6) > 10, name
