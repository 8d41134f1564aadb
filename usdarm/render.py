"""Pictures of the rig: off-screen renders, side-by-side comparisons, animations, volume plots.

The only module of usdarm that imports pyvista. It works on plain arrays (a
:class:`RenderScene` of meshes, bone segments and joint positions), so any part
of the pipeline can draw what it has; usdarm.show builds such scenes from a
stage (show.scene_from_stage) or an evaluated frame (show.scene_from_frame).

Looks (fixed, so pictures of one rig compare across runs):

- skin: translucent (opacity 0.35), smooth shaded, a pale skin tone;
- muscles: opaque, smooth shaded, one colour per muscle name from a fixed
  palette (:func:`muscle_colors`: a stable hash of the name picks the slot,
  collisions move to the next free slot, names taken in sorted order);
- bones: ivory tubes from joint to joint and ivory spheres at the joints;
- other meshes: a neutral blue-grey.

Every image is framed by a :class:`Camera` computed from the scene bounds and
the stage's up axis (:func:`camera_for_bounds`); pass one camera to several
calls, or let :func:`render_animation` and :func:`render_side_by_side` compute
one for all their scenes, so frames and panels share the view.

Arrays: points are ``(n, 3)`` floats in stage units, world space.
"""

from __future__ import annotations

import importlib.util
import logging
import math
import zlib
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pyvista as pv

from . import tokens
from .errors import UsdArmError
from .files import atomic_path

# Off-screen only, and keep VTK's own logging (e.g. "bad X server connection"
# on a machine with no display, where it falls back to off-screen GL) out of
# the command's stderr, which carries usdarm's one-line errors.
pv.OFF_SCREEN = True
try:
    from vtkmodules.vtkCommonCore import vtkLogger

    vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_OFF)
except ImportError:  # pragma: no cover - older VTK
    pass

logger = logging.getLogger(__name__)

ROLES = ("skin", "muscle", "bone", "other")
VIEWS = ("front", "side", "three-quarter")
UP_AXES = ("Y", "Z")

BACKGROUND_COLOR = (0.30, 0.32, 0.36)  # slate: translucent skin and ivory bones both read on it
TEXT_COLOR = (0.95, 0.95, 0.95)
PLOT_BACKGROUND_COLOR = (1.0, 1.0, 1.0)
SKIN_COLOR = (0.96, 0.70, 0.56)
SKIN_OPACITY = 0.35
BONE_COLOR = (0.93, 0.90, 0.80)
OTHER_COLOR = (0.62, 0.67, 0.74)

# Distinct, saturated colours, none close to the skin tone, the bone ivory or grey.
MUSCLE_PALETTE: tuple[tuple[float, float, float], ...] = (
    (0.84, 0.15, 0.16),  # red
    (0.12, 0.47, 0.71),  # blue
    (0.17, 0.63, 0.17),  # green
    (0.58, 0.40, 0.74),  # purple
    (1.00, 0.50, 0.05),  # orange
    (0.09, 0.75, 0.81),  # cyan
    (0.89, 0.33, 0.67),  # magenta
    (0.55, 0.34, 0.29),  # brown
    (0.90, 0.72, 0.05),  # gold
    (0.00, 0.30, 0.45),  # teal blue
    (0.50, 0.00, 0.15),  # burgundy
    (0.30, 0.20, 0.65),  # indigo
)

# Sizes relative to the diagonal of the scene bounds.
BONE_RADIUS_FRACTION = 0.007
JOINT_RADIUS_FRACTION = 0.014
FRAME_PADDING = 1.08  # the bounds fill 1 / FRAME_PADDING of the tighter image side
VIEW_ANGLE_DEG = 30.0  # vertical field of view

_VIEW_DIRECTIONS = {  # (azimuth, elevation) in degrees, from the front direction toward the right
    "front": (0.0, 0.0),
    "side": (90.0, 0.0),
    "three-quarter": (45.0, 20.0),
}


# ----------------------------------------------------------------------------- scene (arrays)


def faces_from_usd(face_vertex_counts, face_vertex_indices) -> np.ndarray:
    """USD ``faceVertexCounts`` ``(k,)`` + ``faceVertexIndices`` ``(sum counts,)`` -> pyvista faces.

    Returns the flat ``int64`` array ``[c0, i.., c1, i.., ...]`` of length ``k + sum(counts)``.
    """
    counts = np.asarray(face_vertex_counts, dtype=np.int64).reshape(-1)
    indices = np.asarray(face_vertex_indices, dtype=np.int64).reshape(-1)
    if np.any(counts < 3):
        raise UsdArmError("", "faceVertexCounts", "every face needs at least 3 vertices")
    if int(counts.sum()) != indices.size:
        raise UsdArmError(
            "", "faceVertexIndices", f"has {indices.size} entries but faceVertexCounts sums to {int(counts.sum())}"
        )
    flat = np.empty(counts.size + indices.size, dtype=np.int64)
    count_slots = np.arange(counts.size) + np.concatenate(([0], np.cumsum(counts)[:-1]))
    is_count = np.zeros(flat.size, dtype=bool)
    is_count[count_slots] = True
    flat[is_count] = counts
    flat[~is_count] = indices
    return flat


def _pyvista_faces(faces, n_points: int, name: str) -> np.ndarray:
    """Faces as ``(k, m)`` polygons or a flat pyvista array -> validated flat ``int64`` array."""
    array = np.asarray(faces)
    if array.size and not np.issubdtype(array.dtype, np.integer):
        raise UsdArmError(name, "faces", f"must be integers, got {array.dtype}")
    array = array.astype(np.int64, copy=False)
    if array.ndim == 2:
        k, m = array.shape
        if m < 3:
            raise UsdArmError(name, "faces", f"polygons need at least 3 vertices, got shape {array.shape}")
        flat = np.hstack([np.full((k, 1), m, dtype=np.int64), array]).reshape(-1)
        vertex_indices = array.reshape(-1)
    elif array.ndim == 1:
        flat = array.copy()
        is_count = np.zeros(flat.size, dtype=bool)
        position = 0
        values = flat.tolist()
        while position < len(values):
            count = values[position]
            if count < 3:
                raise UsdArmError(name, "faces", f"flat face array has a face of {count} vertices at {position}")
            is_count[position] = True
            position += count + 1
        if position != len(values):
            raise UsdArmError(name, "faces", "flat face array ends in the middle of a face")
        vertex_indices = flat[~is_count]
    else:
        raise UsdArmError(name, "faces", f"expected (k, m) polygons or a flat pyvista array, got shape {array.shape}")
    if vertex_indices.size and (vertex_indices.min() < 0 or vertex_indices.max() >= n_points):
        raise UsdArmError(
            name,
            "faces",
            f"vertex index out of range [0, {n_points}): min {vertex_indices.min()}, max {vertex_indices.max()}",
        )
    return flat


@dataclass
class SceneMesh:
    """One mesh to draw.

    name : str, a muscle's name keys its colour; names should be unique in a scene
    points : (n, 3) float, world space
    faces : (k, m) int polygons (e.g. (k, 3) triangles) or a flat pyvista array
        ``[c0, i.., c1, i.., ...]``; stored flat. For USD ``faceVertexCounts`` and
        ``faceVertexIndices`` use :meth:`from_usd`.
    role : "skin" | "muscle" | "bone" | "other"
    color : optional (3,) RGB in [0, 1], overriding the role's colour
    """

    name: str
    points: np.ndarray
    faces: np.ndarray
    role: str = "other"
    color: tuple[float, float, float] | None = None

    def __post_init__(self):
        self.points = np.asarray(self.points, dtype=np.float64)
        if self.points.ndim != 2 or self.points.shape[1] != 3:
            raise UsdArmError(self.name, "points", f"expected shape (n, 3), got {self.points.shape}")
        if not np.all(np.isfinite(self.points)):
            raise UsdArmError(self.name, "points", "has non-finite values")
        if self.role not in ROLES:
            raise UsdArmError(self.name, "role", f"must be one of {ROLES}, got {self.role!r}")
        self.faces = _pyvista_faces(self.faces, len(self.points), self.name)
        if self.color is not None:
            color = tuple(float(c) for c in self.color)
            if len(color) != 3 or not all(0.0 <= c <= 1.0 for c in color):
                raise UsdArmError(self.name, "color", f"expected 3 floats in [0, 1], got {self.color!r}")
            self.color = color

    @classmethod
    def from_usd(
        cls,
        name: str,
        points,
        face_vertex_counts,
        face_vertex_indices,
        *,
        role: str = "other",
        color: tuple[float, float, float] | None = None,
    ) -> SceneMesh:
        """A mesh from USD topology: points (n, 3), faceVertexCounts (k,), faceVertexIndices (sum counts,)."""
        try:
            faces = faces_from_usd(face_vertex_counts, face_vertex_indices)
        except UsdArmError as error:
            raise UsdArmError(name, error.attribute, error.message) from None
        return cls(name=name, points=points, faces=faces, role=role, color=color)


@dataclass
class RenderScene:
    """Everything one picture shows, as arrays in world space.

    meshes : list of SceneMesh
    bones : list of (start (3,), end (3,)) segments, drawn as thin ivory tubes
    joints : (J, 3) joint positions, drawn as small ivory spheres
    up_axis : "Y" or "Z" (the stage's upAxis)
    title : drawn at the top of the picture when given
    """

    meshes: list[SceneMesh] = field(default_factory=list)
    bones: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)
    joints: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    up_axis: str = "Y"
    title: str | None = None

    def __post_init__(self):
        self.meshes = list(self.meshes)
        self.joints = np.asarray(self.joints, dtype=np.float64).reshape(-1, 3)
        bones = []
        for start, end in self.bones:
            bones.append((np.asarray(start, dtype=np.float64).reshape(3), np.asarray(end, dtype=np.float64).reshape(3)))
        self.bones = bones
        if self.up_axis not in UP_AXES:
            raise UsdArmError("", "upAxis", f"must be one of {UP_AXES}, got {self.up_axis!r}")

    def bone_segments(self) -> np.ndarray:
        """(B, 2, 3) start and end of every bone."""
        if not self.bones:
            return np.zeros((0, 2, 3))
        return np.array([[start, end] for start, end in self.bones], dtype=np.float64)

    def bounds(self) -> np.ndarray | None:
        """(2, 3) [min corner, max corner] of everything drawn, or None for an empty scene."""
        clouds = [mesh.points for mesh in self.meshes if len(mesh.points)]
        clouds.append(self.bone_segments().reshape(-1, 3))
        clouds.append(self.joints)
        points = np.concatenate(clouds, axis=0)
        if not len(points):
            return None
        return np.stack([points.min(axis=0), points.max(axis=0)])


def union_bounds(scenes: Iterable[RenderScene]) -> np.ndarray:
    """(2, 3) bounds of all scenes together; raises UsdArmError when there is nothing to draw."""
    boxes = [box for box in (scene.bounds() for scene in scenes) if box is not None]
    if not boxes:
        raise UsdArmError("", "", "nothing to render: the scenes have no meshes, bones or joints")
    boxes = np.stack(boxes)
    return np.stack([boxes[:, 0].min(axis=0), boxes[:, 1].max(axis=0)])


def muscle_colors(names: Iterable[str]) -> dict[str, tuple[float, float, float]]:
    """Name -> RGB for every muscle name, deterministic and distinct up to len(MUSCLE_PALETTE) names.

    A name's slot starts at crc32(name) mod the palette size; names are placed in
    sorted order and a taken slot moves on to the next free one. The same set of
    names always gets the same colours; a name keeps its colour in any set where
    it does not collide.
    """
    assigned: dict[str, tuple[float, float, float]] = {}
    for name in sorted(set(names)):
        _assign_muscle_color(name, assigned)
    return assigned


def _assign_muscle_color(name: str, assigned: dict[str, tuple[float, float, float]]):
    if name in assigned:
        return assigned[name]
    size = len(MUSCLE_PALETTE)
    used = list(assigned.values())
    # Once every slot is used, slots repeat in rounds; prefer the least used slot.
    round_count = len(used) // size
    start = zlib.crc32(name.encode("utf-8")) % size
    for step in range(size):
        slot = MUSCLE_PALETTE[(start + step) % size]
        if used.count(slot) <= round_count:
            assigned[name] = slot
            return slot
    assigned[name] = MUSCLE_PALETTE[start]
    return assigned[name]


# ----------------------------------------------------------------------------- camera


@dataclass(frozen=True)
class Camera:
    """A fixed perspective camera, in world space and stage units.

    position, focal_point, view_up : (3,) each
    view_angle : vertical field of view in degrees
    clipping_range : (near, far) distances from the camera
    scene_size : diagonal of the framed bounds; sizes bone tubes and joint spheres,
        so pictures taken with one camera draw the skeleton alike
    """

    position: tuple[float, float, float]
    focal_point: tuple[float, float, float]
    view_up: tuple[float, float, float]
    view_angle: float = VIEW_ANGLE_DEG
    clipping_range: tuple[float, float] = (0.01, 1000.0)
    scene_size: float = 1.0


def _view_frame(up_axis: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(front, right, up) unit vectors of the stage: front points from the subject toward a front camera."""
    if up_axis == "Y":
        return np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    if up_axis == "Z":
        return np.array([0.0, -1.0, 0.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    raise UsdArmError("", "upAxis", f"must be one of {UP_AXES}, got {up_axis!r}")


def camera_for_bounds(bounds, *, view: str = "front", up_axis: str = "Y", aspect: float = 1.0) -> Camera:
    """The camera that looks at box ``bounds`` (2, 3) from ``view`` and fits all 8 corners.

    view : "front" (camera on the stage's front axis: +Z for Y-up, -Y for Z-up),
        "side" (camera on +X), "three-quarter" (45 degrees between, 20 degrees up)
    aspect : image width / height
    """
    if view not in VIEWS:
        raise UsdArmError("", "", f"view must be one of {VIEWS}, got {view!r}")
    if not aspect > 0:
        raise UsdArmError("", "", f"aspect must be positive, got {aspect!r}")
    bounds = np.asarray(bounds, dtype=np.float64).reshape(2, 3)
    front, right, up = _view_frame(up_axis)
    azimuth, elevation = (math.radians(a) for a in _VIEW_DIRECTIONS[view])
    toward_camera = math.cos(elevation) * (math.cos(azimuth) * front + math.sin(azimuth) * right)
    toward_camera = toward_camera + math.sin(elevation) * up
    toward_camera /= np.linalg.norm(toward_camera)
    camera_right = np.cross(up, toward_camera)
    camera_right /= np.linalg.norm(camera_right)
    camera_up = np.cross(toward_camera, camera_right)

    center = bounds.mean(axis=0)
    extent = bounds[1] - bounds[0]
    size = float(np.linalg.norm(extent))
    if size == 0.0:
        size = 1.0  # a single point: frame a unit box around it
    corners = center + (np.array(np.meshgrid([-0.5, 0.5], [-0.5, 0.5], [-0.5, 0.5])).reshape(3, -1).T) * np.maximum(
        extent, 1e-6 * size
    )
    relative = corners - center
    x = np.abs(relative @ camera_right)
    y = np.abs(relative @ camera_up)
    z = relative @ toward_camera  # toward the camera: closer corners need more distance
    tan_vertical = math.tan(math.radians(VIEW_ANGLE_DEG) / 2.0) / FRAME_PADDING
    tan_horizontal = tan_vertical * aspect
    distance = float(np.max(np.maximum(z + y / tan_vertical, z + x / tan_horizontal)))
    radius = 0.5 * size
    near = max(distance - radius * 1.5, distance * 1e-3)
    far = distance + radius * 1.5
    position = center + distance * toward_camera
    return Camera(
        position=tuple(float(v) for v in position),
        focal_point=tuple(float(v) for v in center),
        view_up=tuple(float(v) for v in camera_up),
        view_angle=VIEW_ANGLE_DEG,
        clipping_range=(float(near), float(far)),
        scene_size=size,
    )


def camera_for_scenes(scenes: Iterable[RenderScene], *, view: str = "front", aspect: float = 1.0) -> Camera:
    """One camera framing all ``scenes`` together (their up axes must agree)."""
    scenes = list(scenes)
    return camera_for_bounds(union_bounds(scenes), view=view, up_axis=_common_up_axis(scenes), aspect=aspect)


def _common_up_axis(scenes: Sequence[RenderScene]) -> str:
    axes = {scene.up_axis for scene in scenes}
    if len(axes) > 1:
        raise UsdArmError("", "upAxis", f"scenes drawn together must share one up axis, got {sorted(axes)}")
    return axes.pop() if axes else "Y"


def _apply_camera(renderer, camera: Camera) -> None:
    vtk_camera = renderer.camera
    vtk_camera.position = camera.position
    vtk_camera.focal_point = camera.focal_point
    vtk_camera.up = camera.view_up
    vtk_camera.view_angle = camera.view_angle
    vtk_camera.clipping_range = camera.clipping_range
    renderer.camera_set = True


# ----------------------------------------------------------------------------- drawing


def _check_window_size(window_size) -> tuple[int, int]:
    width, height = (int(v) for v in window_size)
    if width < 16 or height < 16:
        raise UsdArmError("", "", f"window_size must be at least 16 x 16, got {tuple(window_size)}")
    return width, height


def _new_plotter(window_size: tuple[int, int], *, shape: tuple[int, int] = (1, 1)) -> pv.Plotter:
    plotter = pv.Plotter(off_screen=True, window_size=list(window_size), shape=shape, border=False)
    for row in range(shape[0]):
        for column in range(shape[1]):
            plotter.subplot(row, column)
            plotter.set_background(BACKGROUND_COLOR)
            plotter.enable_depth_peeling(number_of_peels=8, occlusion_ratio=0.0)
    plotter.enable_anti_aliasing("ssaa", all_renderers=True)
    return plotter


class _SceneDrawer:
    """The actors of one renderer; draws a scene, then updates them in place for the next one.

    Meshes are keyed on (name, occurrence); a mesh with the same topology gets new
    points only, so an animation reuses its pipeline (and smooth-shading normals
    are recomputed by the pipeline).
    """

    def __init__(self, plotter: pv.Plotter, column: int, *, size: float, colors: dict):
        self.plotter = plotter
        self.subplot = (0, column)
        self.renderer = plotter.renderers[column]
        self.bone_radius = BONE_RADIUS_FRACTION * size
        self.joint_radius = JOINT_RADIUS_FRACTION * size
        self.colors = colors  # shared name -> colour assignment, grows with new muscle names
        self.meshes: dict[tuple[str, int], tuple[pv.PolyData, object]] = {}
        self.skeleton: dict[str, tuple[pv.PolyData, object]] = {}
        self.title_actor = None
        self.joint_glyph = pv.Sphere(radius=self.joint_radius, theta_resolution=16, phi_resolution=12)

    def _add(self, polydata: pv.PolyData, *, color, opacity: float = 1.0, specular: float = 0.3):
        self.plotter.subplot(*self.subplot)
        return self.plotter.add_mesh(
            polydata,
            color=color,
            opacity=opacity,
            smooth_shading=True,
            specular=specular,
            specular_power=20.0,
            diffuse=0.85,
            ambient=0.15,
            reset_camera=False,
            render=False,
            show_scalar_bar=False,
        )

    def _remove(self, actor) -> None:
        self.renderer.remove_actor(actor, render=False)

    def _mesh_color(self, mesh: SceneMesh):
        if mesh.color is not None:
            return mesh.color
        if mesh.role == "muscle":
            return _assign_muscle_color(mesh.name, self.colors)
        return {"skin": SKIN_COLOR, "bone": BONE_COLOR}.get(mesh.role, OTHER_COLOR)

    def draw(self, scene: RenderScene, *, title: str | None = None) -> None:
        for name in sorted({mesh.name for mesh in scene.meshes if mesh.role == "muscle"}):
            _assign_muscle_color(name, self.colors)  # sorted order, as muscle_colors() does
        seen: dict[str, int] = {}
        wanted = set()
        for mesh in scene.meshes:
            occurrence = seen.get(mesh.name, 0)
            seen[mesh.name] = occurrence + 1
            key = (mesh.name, occurrence)
            wanted.add(key)
            existing = self.meshes.get(key)
            if existing is not None:
                polydata, actor = existing
                if polydata.n_points == len(mesh.points) and np.array_equal(polydata.faces, mesh.faces):
                    polydata.points = mesh.points
                    polydata.Modified()
                    continue
                self._remove(actor)
            polydata = pv.PolyData(mesh.points.copy(), mesh.faces.copy())
            opacity = SKIN_OPACITY if mesh.role == "skin" else 1.0
            specular = 0.15 if mesh.role == "skin" else 0.3
            actor = self._add(polydata, color=self._mesh_color(mesh), opacity=opacity, specular=specular)
            self.meshes[key] = (polydata, actor)
        for key in [key for key in self.meshes if key not in wanted]:
            self._remove(self.meshes.pop(key)[1])

        self._draw_skeleton_part("bones", self._bone_tubes(scene))
        self._draw_skeleton_part("joints", self._joint_spheres(scene))

        text = title if title is not None else scene.title
        self.plotter.subplot(*self.subplot)
        if self.title_actor is not None:
            self._remove(self.title_actor)
            self.title_actor = None
        if text:
            height = self.plotter.window_size[1] / self.plotter.shape[0]
            font_size = max(8, round(16 * height / 1024))
            self.title_actor = self.plotter.add_text(
                text, position="upper_edge", font_size=font_size, color=TEXT_COLOR, name=None, render=False
            )

    def _draw_skeleton_part(self, part: str, polydata: pv.PolyData | None) -> None:
        existing = self.skeleton.get(part)
        if polydata is None:
            if existing is not None:
                self._remove(self.skeleton.pop(part)[1])
            return
        if existing is not None:
            existing[0].copy_from(polydata)
            existing[0].Modified()
            return
        target = pv.PolyData()
        target.copy_from(polydata)
        self.skeleton[part] = (target, self._add(target, color=BONE_COLOR, specular=0.2))

    def _bone_tubes(self, scene: RenderScene) -> pv.PolyData | None:
        segments = scene.bone_segments()
        if len(segments):
            lengths = np.linalg.norm(segments[:, 1] - segments[:, 0], axis=1)
            segments = segments[lengths > 1e-9 * max(1.0, float(lengths.max()))]
        if not len(segments):
            return None
        points = segments.reshape(-1, 3)
        starts = np.arange(0, 2 * len(segments), 2)
        lines = np.column_stack([np.full(len(segments), 2), starts, starts + 1])
        lines_polydata = pv.PolyData(points, lines=lines.reshape(-1))
        return lines_polydata.tube(radius=self.bone_radius, n_sides=12, capping=True)

    def _joint_spheres(self, scene: RenderScene) -> pv.PolyData | None:
        if not len(scene.joints):
            return None
        return pv.PolyData(scene.joints.copy()).glyph(geom=self.joint_glyph, scale=False, orient=False)


def _screenshot(plotter: pv.Plotter) -> np.ndarray:
    plotter.render()
    image = plotter.screenshot(return_img=True)
    return np.ascontiguousarray(image[..., :3])


def _atomic_write(path: Path, write) -> Path:
    """Create ``path``'s folder, call ``write(temporary_path)`` and rename the result onto ``path``
    (files.atomic_path: a failure leaves no partial picture)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as temporary:
        write(temporary)
    return path


def _write_png(path, image: np.ndarray) -> Path:
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise UsdArmError("", "", f"{path}: pictures are written as .png")
    return _atomic_write(path, lambda temporary: iio.imwrite(temporary, image, extension=".png"))


# ----------------------------------------------------------------------------- public rendering


def render_image(
    scene: RenderScene,
    *,
    view: str = "front",
    window_size: tuple[int, int] = (1024, 1024),
    camera: Camera | None = None,
) -> np.ndarray:
    """Render ``scene`` off-screen; returns the (height, width, 3) uint8 image."""
    frames = render_frames([scene], view=view, window_size=window_size, camera=camera)
    try:
        return next(frames)
    finally:
        frames.close()


def render_png(
    scene: RenderScene,
    path,
    *,
    view: str = "front",
    window_size: tuple[int, int] = (1024, 1024),
    camera: Camera | None = None,
) -> Path:
    """Render ``scene`` to the PNG at ``path``; returns the path.

    camera : None frames the scene's own bounds from ``view``; pass one
        :class:`Camera` (e.g. from :func:`camera_for_scenes`) to several calls to
        keep the view fixed across pictures.
    """
    image = render_image(scene, view=view, window_size=window_size, camera=camera)
    return _write_png(path, image)


def render_frames(
    scenes: Iterable[RenderScene],
    *,
    view: str = "front",
    window_size: tuple[int, int] = (1024, 1024),
    camera: Camera | None = None,
    bounds=None,
) -> Iterator[np.ndarray]:
    """Render each scene with one Plotter reused across frames; yields (height, width, 3) uint8 images.

    The camera is fixed for all frames: ``camera`` if given, else framed on
    ``bounds`` (2, 3) if given, else on the union of all scenes' bounds (which
    reads ``scenes`` into a list first); otherwise ``scenes`` is rendered as it
    is iterated. Bone and joint sizes come from the camera's scene_size, so they
    do not change between frames.
    """
    width, height = _check_window_size(window_size)
    if camera is None:
        if bounds is None:
            scenes = list(scenes)
            bounds = union_bounds(scenes)
            up_axis = _common_up_axis(scenes)
        else:
            scenes = iter(scenes)
            first = next(scenes, None)
            if first is None:
                return
            up_axis = first.up_axis
            scenes = _chain_first(first, scenes)
        camera = camera_for_bounds(bounds, view=view, up_axis=up_axis, aspect=width / height)
    plotter = _new_plotter((width, height))
    try:
        drawer = _SceneDrawer(plotter, 0, size=camera.scene_size, colors={})
        for scene in scenes:
            drawer.draw(scene)
            _apply_camera(plotter.renderer, camera)
            yield _screenshot(plotter)
    finally:
        plotter.close()


def _chain_first(first, rest):
    yield first
    yield from rest


def render_side_by_side(
    scenes: Sequence[RenderScene],
    titles: Sequence[str],
    path,
    *,
    view: str = "front",
    window_size: tuple[int, int] | None = None,
    camera: Camera | None = None,
) -> Path:
    """Render the scenes in one row of panels with one shared camera (e.g. "usdarm" beside "LBS").

    titles : one per scene, drawn at the top of its panel
    window_size : (width, height) of the whole picture; default 768 x 768 per panel
    Returns the path of the PNG written.
    """
    scenes = list(scenes)
    titles = list(titles)
    if not scenes:
        raise UsdArmError("", "", "render_side_by_side needs at least one scene")
    if len(titles) != len(scenes):
        raise UsdArmError("", "", f"got {len(titles)} titles for {len(scenes)} scenes")
    if window_size is None:
        window_size = (768 * len(scenes), 768)
    width, height = _check_window_size(window_size)
    if camera is None:
        camera = camera_for_bounds(
            union_bounds(scenes), view=view, up_axis=_common_up_axis(scenes), aspect=width / len(scenes) / height
        )
    plotter = _new_plotter((width, height), shape=(1, len(scenes)))
    try:
        colors: dict = {}
        for name in sorted({mesh.name for scene in scenes for mesh in scene.meshes if mesh.role == "muscle"}):
            _assign_muscle_color(name, colors)
        for index, (scene, title) in enumerate(zip(scenes, titles)):
            drawer = _SceneDrawer(plotter, index, size=camera.scene_size, colors=colors)
            drawer.draw(scene, title=title)
            _apply_camera(plotter.renderers[index], camera)
        image = _screenshot(plotter)
    finally:
        plotter.close()
    return _write_png(path, image)


def render_animation(
    scenes: Iterable[RenderScene],
    path,
    *,
    fps: float = 24,
    view: str = "front",
    window_size: tuple[int, int] = (768, 768),
    camera: Camera | None = None,
    bounds=None,
) -> Path:
    """Render one frame per scene into a .gif (imageio + pillow) or .mp4 (imageio-ffmpeg); returns the path.

    One fixed camera for the whole animation: ``camera``, else framed on
    ``bounds`` (2, 3) (then ``scenes`` may be a generator, rendered as it goes),
    else on the bounds of all frames (``scenes`` is read into a list first).
    The GIF writer merges consecutive identical frames into one longer frame.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise UsdArmError("", "", f"{path}: animations are written as .gif or .mp4, not {path.suffix!r}")
    if not fps > 0:
        raise UsdArmError("", "", f"fps must be positive, got {fps!r}")
    if suffix == ".mp4" and importlib.util.find_spec("imageio_ffmpeg") is None:
        raise UsdArmError("", "", "writing .mp4 needs imageio-ffmpeg: pip install imageio-ffmpeg")
    frames = render_frames(scenes, view=view, window_size=window_size, camera=camera, bounds=bounds)

    def write(temporary: Path) -> None:
        count = 0
        if suffix == ".gif":
            with iio.imopen(temporary, "w", plugin="pillow", extension=".gif") as writer:
                for frame in frames:
                    writer.write(frame, duration=1000.0 / fps, loop=0)
                    count += 1
        else:
            import imageio.v2 as iio2

            options = dict(fps=fps, codec="libx264", pixelformat="yuv420p", macro_block_size=16)
            with iio2.get_writer(temporary, format="FFMPEG", mode="I", **options) as writer:
                for frame in frames:
                    writer.append_data(frame)
                    count += 1
        if count == 0:
            raise UsdArmError("", "", "render_animation got no scenes")
        logger.info("wrote %d frames to %s", count, path)

    return _atomic_write(path, write)


# ----------------------------------------------------------------------------- volume plot


#: Fraction of the time span left empty right of the curves for the legend (its widest name,
#: "Brachioradialis", takes about an eighth of a 1024-pixel plot, a fifth of the time span here).
LEGEND_ROOM = 0.3


def plot_volumes(
    times,
    volumes: Mapping[str, Sequence[float]],
    path,
    *,
    rest: Mapping[str, float] | None = None,
    title: str = "Muscle volume drift from rest",
    window_size: tuple[int, int] = (1024, 576),
) -> Path:
    """Plot each muscle's volume drift from rest, 100 * (volume / rest - 1) %, over time, to a PNG.

    times : (F,) time codes
    volumes : muscle name -> (F,) volumes (stage units cubed)
    rest : muscle name -> rest volume; default each muscle's first sample
    A shaded band marks +-1 %; the y range always shows at least +-2 %.
    Returns the path of the PNG written.
    """
    times = np.asarray(times, dtype=np.float64).reshape(-1)
    if times.size == 0:
        raise UsdArmError("", "", "plot_volumes needs at least one time")
    width, height = _check_window_size(window_size)
    drift: dict[str, np.ndarray] = {}
    for name in sorted(volumes):
        values = np.asarray(volumes[name], dtype=np.float64).reshape(-1)
        if values.shape != times.shape:
            raise UsdArmError(name, tokens.VOLUME, f"has {values.size} volumes for {times.size} times")
        rest_volume = float(rest[name]) if rest is not None and name in rest else float(values[0])
        if not rest_volume > 0:
            raise UsdArmError(name, tokens.VOLUME, f"rest volume must be positive, got {rest_volume!r}")
        drift[name] = 100.0 * (values / rest_volume - 1.0)
    # A single time still draws: widen it into a short flat line.
    x = times if times.size > 1 else np.array([times[0] - 0.5, times[0] + 0.5])

    chart = pv.Chart2D(x_label="time code", y_label="volume drift from rest (%)")
    chart.title = title
    chart.area(x, np.full_like(x, -1.0), np.full_like(x, 1.0), color=(0.35, 0.75, 0.40, 0.25), label="±1 % band")
    colors = muscle_colors(drift)
    for name, values in drift.items():
        y = values if times.size > 1 else np.repeat(values, 2)
        chart.line(x, y, color=colors[name], width=2.5, label=name)
    finite = np.concatenate([values[np.isfinite(values)] for values in drift.values()] + [np.zeros(1)])
    low, high = min(-2.0, float(finite.min())), max(2.0, float(finite.max()))
    margin = 0.05 * (high - low)
    chart.y_range = [low - margin, high + margin]
    # The legend sits in the chart's upper right corner: the x range leaves that much room past the
    # last time so that it never covers a curve.
    span = float(x.max() - x.min())
    chart.x_range = [float(x.min()), float(x.max()) + LEGEND_ROOM * span]
    chart.legend_visible = True

    plotter = pv.Plotter(off_screen=True, window_size=[width, height])
    try:
        plotter.set_background(PLOT_BACKGROUND_COLOR)
        plotter.add_chart(chart)
        image = _screenshot(plotter)
    finally:
        plotter.close()
    return _write_png(path, image)
