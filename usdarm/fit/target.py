"""What the fit needs of a rigged stage: its joints, the chosen arm's frames and the skin that carries it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pxr import Usd, UsdGeom

from .. import tokens
from ..errors import UsdArmError
from ..kernels import meshes as kmeshes
from ..metrics import segment_distance
from .surface import SkinSurface, _unit
from .template import Frames

#: The skin that carries the arm has the most points within this distance (fraction of the
#: humerus) of the humerus and forearm bones: a full arm's radius, not a neighbouring body part's.
ARM_SKIN_REACH = 0.3


@dataclass
class Target:
    """What the fit needs of a rigged stage, in the skeleton's bind space."""

    joints: list[str]
    parents: np.ndarray
    positions: np.ndarray  # (J, 3)
    roles: dict[str, int]
    side: str
    up: np.ndarray
    skin_index: int
    surface: SkinSurface
    frames: Frames
    chain: list[int]  # GH ... RA

    def role_position(self, role):
        return self.positions[self.roles[role]]


def up_in_skeleton(stage: Usd.Stage, skeleton: Usd.Prim) -> np.ndarray:
    axis = UsdGeom.GetStageUpAxis(stage)
    up_world = np.array([0.0, 0.0, 1.0]) if axis == UsdGeom.Tokens.z else np.array([0.0, 1.0, 0.0])
    l2w = np.array(UsdGeom.XformCache(Usd.TimeCode.EarliestTime()).GetLocalToWorldTransform(skeleton)).reshape(4, 4)
    return _unit(up_world @ np.linalg.inv(l2w[:3, :3]))


def _chain(parents, top: int, bottom: int) -> list[int] | None:
    out = [bottom]
    while out[-1] != top:
        p = int(parents[out[-1]])
        if p < 0:
            return None
        out.append(p)
    return out[::-1]


def build_target(rig, roles: dict[str, str], side: str) -> Target:
    """Frames and skin measurements of a rig's chosen arm."""

    joints = rig.joints
    idx = {role: joints.index(j) for role, j in roles.items()}
    positions = rig.bind_transforms[:, 3, :3].copy()
    chain = _chain(rig.parents, idx["GH"], idx["RA"])
    if chain is None or idx["UH"] not in chain:
        raise UsdArmError(str(rig.skeleton.GetPath()), tokens.ROLE_ATTRIBUTES["RA"],
                          f"{roles['RA']} must lie below {roles['UH']}, below {roles['GH']} (GH -> UH -> RA)")
    for role in ("UH", "RA"):
        if np.linalg.norm(positions[idx[role]] - positions[idx["GH"]]) <= 0:
            raise UsdArmError(str(rig.skeleton.GetPath()), tokens.ROLE_ATTRIBUTES[role], "sits on GH; bones need length")
    gh, uh, ra = positions[idx["GH"]], positions[idx["UH"]], positions[idx["RA"]]
    up = up_in_skeleton(rig.stage, rig.skeleton)
    thorax = positions[idx["thorax"]]
    lat_vec = (gh - thorax) - ((gh - thorax) @ up) * up
    if np.linalg.norm(lat_vec) < 1e-6 * np.linalg.norm(uh - gh):
        raise UsdArmError(str(rig.skeleton.GetPath()), tokens.ROLE_ATTRIBUTES["thorax"],
                          "sits straight above or below GH; the thorax must be on the body's midline")
    lateral = _unit(lat_vec)
    anterior = _unit(np.cross(lateral, up) if side == "L" else np.cross(up, lateral))
    origin = thorax + ((gh - thorax) @ up) * up
    frames = Frames(gh=gh, uh=uh, ra=ra, up=up, lateral=lateral, anterior=anterior, origin=origin,
                    half_width=float(np.linalg.norm(lat_vec)))
    # the skin carrying the arm: the one with most points near the humerus and forearm
    best, best_count = -1, 0
    for s, skin in enumerate(rig.skins):
        d = np.minimum(segment_distance(skin.bind_points, gh, uh), segment_distance(skin.bind_points, uh, ra))
        count = int((d < ARM_SKIN_REACH * frames.humerus).sum())
        if count > best_count:
            best, best_count = s, count
    if best < 0:
        raise UsdArmError(str(rig.skel_root.GetPath()), "", "has no skin around the arm's bones")
    skin = rig.skins[best]
    triangles = kmeshes.triangulate_faces(skin.face_vertex_counts, skin.face_vertex_indices)[0]
    surface = SkinSurface(skin.bind_points, triangles)
    frames.measure(surface.first_hit)
    return Target(joints=joints, parents=rig.parents, positions=positions, roles=idx, side=side, up=up,
                  skin_index=best, surface=surface, frames=frames, chain=chain)
