"""The arm skin's quality at one frame, in numbers that the reports and the benchmark print.

For a bound rig's arm skin (the first skin with ArmSkinAPI) and one evaluated frame:

    crossing        skin triangles crossing another skin triangle (sharing no vertex) that do
                    not already cross one in the rest mesh (kernels.self_intersect)
    preview_out     the largest signed distance of any muscle preview vertex outside the skin
                    (stage units; <= 0 when every preview is inside; kernels.surface_distance)
    preview_out_by  the same per muscle name
    stretch_max     the largest length ratio (now / rest) over the arm's edges (vertices within
                    0.6 humerus lengths of the GH-UH-RA bones)
    stretch_p999    its 99.9th percentile
    volume          the closed skin's volume over its rest volume
    front           mean distance of the biceps side of the lower upper arm from the humerus
                    axis, over its rest value, minus 1 (metrics.front_of_upper_arm)

The rig needs ArmSkeletonAPI roles GH, UH and RA.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import metrics
from .kernels import meshes as kmeshes
from .kernels import self_intersect as kself
from .kernels import surface_distance as kdistance

#: Arm edges: both ends within this many humerus lengths of the GH-UH or UH-RA segment.
ARM_REACH = 0.6


@dataclass
class FrameQuality:
    time: float
    crossing: int
    preview_out: float
    preview_out_by: dict
    stretch_max: float
    stretch_p999: float
    volume: float
    front: float

    def row(self) -> dict:
        return {"time": self.time, "crossing": self.crossing, "preview_out": self.preview_out,
                "stretch_max": self.stretch_max, "stretch_p999": self.stretch_p999,
                "volume": self.volume, "front": self.front}


class ArmQuality:
    """Frame-independent data for measuring a bound rig's arm skin (see the module doc).

    anterior: the direction (skeleton space) the forearm folds toward; the front-of-upper-arm
    vertices face it. max_radius: how far from the humerus axis those vertices may lie
    (default 1.6 times the upper arm's median radius).
    """

    def __init__(self, bound, anterior: np.ndarray, *, max_radius: float | None = None):
        rig = bound.rig  # bound: a binding.BoundRig
        self.rig = rig
        self.skin_index = next(i for i, sk in enumerate(rig.skins) if sk.settings is not None)
        skin = rig.skins[self.skin_index]
        self.skin = skin
        roles = rig.skeleton_settings.roles
        self.joint = {r: rig.joints.index(roles[r]) for r in ("GH", "UH", "RA")}
        bind = rig.bind_transforms[:, 3, :3]
        gh, uh, ra = (bind[self.joint[r]] for r in ("GH", "UH", "RA"))
        x = skin.bind_points
        self.humerus = float(np.linalg.norm(uh - gh))
        d_arm = np.minimum(metrics.segment_distance(x, gh, uh), metrics.segment_distance(x, uh, ra))
        self.triangles = kmeshes.triangulate_faces(skin.face_vertex_counts, skin.face_vertex_indices)[0]
        edges = kmeshes.unique_edges(skin.face_vertex_counts, skin.face_vertex_indices)
        self.arm_edges = edges[(d_arm[edges] < ARM_REACH * self.humerus).all(axis=1)]
        if max_radius is None:
            close = d_arm < 0.3 * self.humerus
            radius = (np.median(metrics.point_line_distance(x[close], gh, uh)) if close.any()
                      else self.humerus / 6)
            max_radius = 1.6 * radius
        self.front_rows = metrics.front_of_upper_arm(x, gh, uh, np.asarray(anterior, dtype=float),
                                                     max_radius=max_radius)
        self.front_rest = float(metrics.point_line_distance(x[self.front_rows], gh, uh).mean())
        self.rest_crossing = kself.crossing_faces(x, self.triangles)
        self.to_skel = np.linalg.inv(skin.skel_to_local)
        self.root_to_skel = np.linalg.inv(rig.skel_to_root)

    def measure(self, frame, *, previews=None) -> FrameQuality:
        """FrameQuality of one evaluate.FrameResult.

        previews: the FrameResult whose muscle previews are measured against this frame's skin
        (default: the frame itself; plain skinning's frames have none, so pass usdarm's).
        """
        rig, skin = self.rig, self.skin
        local = frame.skin_points[self.skin_index]
        points = local @ self.to_skel[:3, :3] + self.to_skel[3, :3]
        crossing = int((kself.crossing_faces(points, self.triangles) & ~self.rest_crossing).sum())
        ratio = kmeshes.edge_length_ratios(skin.bind_points, points, self.arm_edges)
        by = {}
        previews = frame if previews is None else previews
        if previews.muscle_points:
            for muscle, preview in zip(rig.muscles, previews.muscle_points):
                skel = preview @ self.root_to_skel[:3, :3] + self.root_to_skel[3, :3]
                by[muscle.spec.name] = float(kdistance.signed_distance(points, self.triangles, skel).max())
        joints = rig.joint_skel_transforms(frame.time)[:, 3, :3]
        front = metrics.point_line_distance(points[self.front_rows], joints[self.joint["GH"]],
                                            joints[self.joint["UH"]]).mean()
        return FrameQuality(
            time=float(frame.time),
            crossing=crossing,
            preview_out=max(by.values()) if by else float("nan"),
            preview_out_by=by,
            stretch_max=float(ratio.max()),
            stretch_p999=float(np.percentile(ratio, 99.9)),
            volume=float(metrics.volume_ratio(skin.bind_points, points, self.triangles)),
            front=float(front / self.front_rest - 1.0),
        )


def default_anterior(stage, rig) -> np.ndarray:
    """The direction (skeleton space) the arm's forearm folds toward: the stage's up axis crossed
    with the thorax-to-GH lateral direction, signed by the side the GH joint's name gives (L when
    it names none)."""
    from pxr import Usd, UsdGeom

    from .fit.roles import split_side

    roles = rig.skeleton_settings.roles
    bind = rig.bind_transforms[:, 3, :3]
    gh, thorax = bind[rig.joints.index(roles["GH"])], bind[rig.joints.index(roles["thorax"])]
    up_world = np.array([0.0, 0.0, 1.0]) if UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z else np.array([0.0, 1.0, 0.0])
    to_world = np.array(UsdGeom.XformCache(Usd.TimeCode.EarliestTime()).GetLocalToWorldTransform(rig.skeleton)).reshape(4, 4)
    up = up_world @ np.linalg.inv(to_world[:3, :3])
    up /= np.linalg.norm(up)
    lateral = (gh - thorax) - ((gh - thorax) @ up) * up
    lateral /= np.linalg.norm(lateral)
    side = split_side(roles["GH"].rsplit("/", 1)[-1])[0] or "L"
    anterior = np.cross(lateral, up) if side == "L" else np.cross(up, lateral)
    return anterior / np.linalg.norm(anterior)


def compare(bound, times, anterior, *, max_radius=None, evaluator=None, lbs=None):
    """[(usdarm FrameQuality, LBS FrameQuality)] per time: the arm skin of ``bound`` (a
    binding.BoundRig) beside plain linear blend skinning with the same weights (previews:
    usdarm's muscles against either skin)."""
    from .evaluate import Evaluator

    quality = ArmQuality(bound, anterior, max_radius=max_radius)
    evaluator = evaluator or Evaluator(bound)
    lbs = lbs or Evaluator(bound, muscles=False)
    out = []
    for t in times:
        frame = evaluator.evaluate(t)
        out.append((quality.measure(frame), quality.measure(lbs.evaluate(t), previews=frame)))
    return out


def worst_of(rows) -> dict:
    """The worst over frames of FrameQuality rows: most crossings, largest preview distance out,
    largest stretches, the volume ratio farthest from 1."""
    return {
        "crossing_max": max(r.crossing for r in rows),
        "preview_out_max": max(r.preview_out for r in rows),
        "stretch_max": max(r.stretch_max for r in rows),
        "stretch_p999_max": max(r.stretch_p999 for r in rows),
        "volume_worst": max((r.volume for r in rows), key=lambda v: abs(v - 1.0)),
    }
