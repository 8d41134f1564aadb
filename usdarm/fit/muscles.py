"""The template's muscles on a target body: transferred by the template map, then fitted inside its skin.

Sizes (transfer_muscles): an ellipsoid's belly spans the mapped ends of the sample's belly (so it
lies over the same stretch of the humerus, whatever the forearm's length and bind-pose bend),
b and c scale with the map's stretch across it; chain radii with the stretch across each segment; sheet radii (a smooth sheet's per vertex)
with the stretch along the skin normal. So every muscle keeps the fraction of its limb's cross-section it has in the sample
(whose sizes are population volume data: Holzbaur et al. 2007), on the target's own limb, except
that the arm's muscles (placement and sizes) scale with the skin's radius about the bone only up
to the bone's own length ratio (TemplateMap.map's ``lean``): an arm wider than the sample's for
its bones is taken to carry the difference as fat, so a heavier build of the same skeleton gets
the same arm muscles under a thicker tissue layer. A right
arm is the mirror image (sheets' triangles are re-wound). Sheets laid under the sample's skin are
re-laid under the target's skin at the mapped depth.

Under the skin (lay_under_skin): the biceps, the superficial muscle of the front of the upper
arm, gets an anatomical belly (over the lower two thirds of the humerus, BELLY_SPANS; its
cross-section by the lean rule on the arm's mean girth) laid across the arm until its front ridge
lies the build's fat depth (fat_depth: the lean rule's fat on that girth) under the target's skin.

Inside the skin (fit_inside): each muscle's iso-surface is polygonized and its vertices' signed
distances to the target skin measured (closest point, sign by the interpolated vertex normal); a
muscle reaching closer than a clearance to the skin is moved inward (an ellipsoid turned about its
end farther from where it reaches out; chain points), then shrunk (ellipsoid b, c; chain radii),
or pushed deeper (sheets) until it is inside.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..sample_arm import muscles as sample_muscles
from ..sample_arm import skeleton as sample_skeleton
from ..sample_arm import skin as sample_skin
from ..muscle_spec import KIND_POINT, KIND_SEGMENT, MuscleSpec, shape_of
from .roles import ARM_ROLES
from .surface import _perp, _unit
from .target import Target
from .template import TemplateMap

log = logging.getLogger("usdarm")

#: Muscles of the template that lie on the arm (their skin: the arm's joints); the rest are sheets
#: of the shoulder girdle (their skin: the whole body but the other limbs and the head).
ARM_MUSCLES = ("bicepsBrachii", "tricepsBrachii", "brachialis", "brachioradialis")
#: Muscles stay this far inside the skin (fraction of the humerus length: 0.9 mm on a 30 cm one; the
#: sample's arm muscles lie 3.4-4.8 mm under its skin at their closest).
CLEARANCE = 0.003
#: Finest grid fit_inside polygonizes a muscle on (cells along its longest side).
FIT_MAX_RESOLUTION = 96
#: Chains whose control points follow the attachments' displacements ("translate") instead of
#: blending the two joints' transforms ("rigidBlend", the default). The brachialis spans the elbow
#: from the front of the distal humerus to the ulna's coronoid, both anterior to the flexion axis;
#: blended transforms turn its middle point (0.93 down the humerus, t ~ 0.7) about the elbow with
#: the forearm, so at full flexion it folds through the joint to BEHIND the humerus axis (as
#: linear blend skinning folds the skin), and the skin bound to it loses its support. Translated
#: by the insertion's displacement, the belly slides up the front of the humerus as the muscle
#: shortens and thickens (radii by the chain's volume rule), staying on the flexion side.
TRANSLATE_CHAINS = ("brachialis",)
#: fit_inside moves an ellipsoid or chain inward (keeping its size) by at most this fraction of
#: its thinnest iso size before it shrinks it instead.
FIT_MAX_MOVE = 0.35
#: Each inward step overshoots the measured overreach by this factor (ellipsoids and chains), so
#: a fit settles in a few rounds rather than creeping up on the clearance.
FIT_STEP_OVERSHOOT = 1.2
#: The same for sheets, whose vertices are pushed per triangle (a neighbour's push is not shared).
FIT_SHEET_OVERSHOOT = 1.5
#: The most one round may shrink an iso size (a factor), so one bad vertex cannot collapse a muscle.
FIT_MIN_SHRINK = 0.8
#: In its last FIT_SHEET_SHRINK_ROUNDS rounds a sheet that still reaches out also thins by this factor.
FIT_SHEET_SHRINK = 0.9
FIT_SHEET_SHRINK_ROUNDS = 3


@dataclass
class FittedMuscle:
    """A template muscle re-expressed on the target (target units), ready to author.

    spec: its MuscleSpec (path and skeleton are filled in when it is authored); shrink: how much
    fit_inside shrank it (1: not at all); clearance: the smallest distance of its iso-surface
    inside the skin, target units.
    """

    name: str
    spec: MuscleSpec
    shrink: float = 1.0
    clearance: float = 0.0

    def shape(self):
        """Its kernel shape now (the spec changes while fit_inside works on it)."""
        return shape_of(self.spec)


def _attach_joint(target: Target, role: str, point: np.ndarray) -> int:
    """The joint a landmark follows: its role's joint; on the arm, the bone of the chain at or below
    the role's joint that holds the point (twist helpers: a point halfway down the forearm
    follows the forearm's twist joint). A landmark never moves up the chain: the olecranon lies
    above the elbow axis but is the ulna's (UH)."""
    if role not in ARM_ROLES:
        return target.roles[role]
    chain = target.chain[target.chain.index(target.roles[role]):]
    others = {target.roles[r] for r in ARM_ROLES} - {target.roles[role]}
    for k, j in enumerate(chain):  # up to the next joint that has a role of its own
        if j in others:
            chain = chain[:k]
            break
    pos = target.positions[chain]
    for k in range(len(chain) - 1, 0, -1):
        ab = pos[k] - pos[k - 1]
        if (point - pos[k]) @ ab >= 0:
            return chain[k]
    return chain[0]


def transfer_muscles(target: Target, template_map: TemplateMap) -> list[FittedMuscle]:
    """Every muscle of the sample template mapped onto the target (no inside check yet)."""
    joints = target.joints
    mirror = target.side == "R"
    out = []
    for m in sample_muscles.MUSCLES:
        on_arm = m.name in ARM_MUSCLES
        o = template_map.map(m.spec.origin_point, arm=on_arm, lean=on_arm)[0]
        i = template_map.map(m.spec.insertion_point, arm=on_arm, lean=on_arm)[0]
        fm = FittedMuscle(name=m.name, spec=MuscleSpec(
            kind=m.spec.kind, skeleton="",
            origin_joint=joints[_attach_joint(target, m.origin_role, o)], origin_point=o,
            insertion_joint=joints[_attach_joint(target, m.insertion_role, i)], insertion_point=i,
        ))
        if m.spec.kind == KIND_POINT:
            so, si = m.spec.origin_point, m.spec.insertion_point
            a_dir = _unit(si - so)
            b_dir = _perp(m.spec.b_direction, a_dir)
            c_dir = np.cross(a_dir, b_dir)
            center = so + m.spec.center_fraction * (si - so)
            a, b, c = m.spec.axes
            kb = template_map.stretch(center, b_dir, arm=True, lean=True)[0]
            kc = template_map.stretch(center, c_dir, arm=True, lean=True)[0]
            # the belly spans the mapped ends of the sample's belly (projected on origin -> insertion)
            ends = template_map.map(center + np.outer([-a, a], a_dir), arm=True, lean=True)
            along = (ends - o) @ (i - o) / ((i - o) @ (i - o))
            fm.spec.axes = np.array([0.5 * (along[1] - along[0]) * np.linalg.norm(i - o), b * kb, c * kc])
            fm.spec.b_direction = template_map.direction(center, b_dir, arm=True, lean=True)[0]
            fm.spec.center_fraction = float(0.5 * (along[0] + along[1]))
        elif m.spec.kind == KIND_SEGMENT:
            pts = m.spec.points
            fm.spec.points = template_map.map(pts, arm=True, lean=True)
            fm.spec.origin_point, fm.spec.insertion_point = fm.spec.points[0].copy(), fm.spec.points[-1].copy()
            mids = 0.5 * (pts[1:] + pts[:-1])
            axis = _unit(pts[1:] - pts[:-1])
            n1 = _unit(np.cross(axis, np.tile(sample_skeleton.ANTERIOR, (len(axis), 1))))
            n2 = np.cross(axis, n1)
            k = np.sqrt(template_map.stretch(mids, n1, arm=True, lean=True)
                        * template_map.stretch(mids, n2, arm=True, lean=True))
            fm.spec.radii = m.spec.radii * k
            if m.name in TRANSLATE_CHAINS:
                fm.spec.interpolation = "translate"
        else:
            pts, tris = m.spec.points, m.spec.triangles
            mapped = template_map.map(pts)
            corners = pts[tris]
            normals = _unit(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]))
            if m.spec.vertex_radii is not None:
                # a smooth sheet: each vertex radius with the stretch along its vertex normal
                around = np.zeros_like(pts)
                for c in range(3):
                    np.add.at(around, tris[:, c], normals)
                fm.spec.vertex_radii = m.spec.vertex_radii * template_map.stretch(pts, _unit(around))
                thickest = m.spec.vertex_radii
            else:
                fm.spec.radii = m.spec.radii * template_map.stretch(corners.mean(axis=1), normals)
                thickest = m.spec.radii
            fm.spec.points = _relay_sheet(target, pts, mapped, thickest, template_map, tris)
            fm.spec.triangles = tris[:, ::-1].copy() if mirror else tris.copy()
        out.append(fm)
    return out


#: Umbrella passes over the move that re-lays a sheet under the target's skin (_relay_sheet): each
#: vertex's move is found alone (its closest skin point), and where the target's skin curves
#: (the neck, the armpit) neighbours' closest points part, folding the sheet.
RELAY_SMOOTHING = 4


def _relay_sheet(target: Target, source_points, mapped, radii, template_map: TemplateMap, triangles) -> np.ndarray:
    """Sheet vertices laid under the sample's skin go under the target's skin at the mapped depth;
    the moves from the mapped points are then averaged with their neighbours' (RELAY_SMOOTHING
    passes of the umbrella over the sheet's edges, a half step each)."""
    depth_s = -sample_skin.skin_signed_distance(source_points)
    e = 1e-3
    grad = np.stack([
        sample_skin.skin_signed_distance(source_points + e * np.eye(3)[k])
        - sample_skin.skin_signed_distance(source_points - e * np.eye(3)[k]) for k in range(3)], axis=1) / (2 * e)
    normal_s = _unit(grad)
    laid = (depth_s > 0) & (depth_s < 2.0 * float(np.max(radii)) + 1.0)
    out = mapped.copy()
    if laid.any():
        depth_t = depth_s[laid] * template_map.stretch(source_points[laid], normal_s[laid])
        _, closest, normal = target.surface.signed_distance(mapped[laid])
        out[laid] = closest - depth_t[:, None] * normal
    triangles = np.asarray(triangles, dtype=np.int64)
    edges = np.unique(np.sort(np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]]), axis=1), axis=0)
    count = np.bincount(edges.ravel(), minlength=len(out)).astype(np.float64)
    move = out - mapped
    for _ in range(RELAY_SMOOTHING):
        around = np.zeros_like(move)
        np.add.at(around, edges[:, 0], move[edges[:, 1]])
        np.add.at(around, edges[:, 1], move[edges[:, 0]])
        mean = np.divide(around, count[:, None], out=move.copy(), where=count[:, None] > 0)
        move = np.where(laid[:, None], 0.5 * (move + mean), move)
    return mapped + move


#: The superficial muscle of the front of the upper arm, laid under the skin at the build's fat
#: depth (lay_under_skin); the brachialis lies beneath it, the other arm muscles keep the map's place.
SUPERFICIAL_MUSCLES = ("bicepsBrachii",)
#: The fractions of the humerus (GH -> UH) a superficial muscle's belly spans on a fitted body: the
#: biceps's belly covers the lower two thirds of the humerus, in front of the brachialis, and
#: ends in its distal tendon a few centimetres above the elbow (chosen: 0.87, 4 cm above the
#: elbow axis on a 30 cm humerus, the tendon running on to the radial tuberosity, 2.8 cm below
#: the axis in the sample).
BELLY_SPANS = {"bicepsBrachii": (1.0 / 3.0, 0.87)}
#: lay_under_skin's rounds, and the mean depth error of the front ridge (fraction of the fat
#: depth) it stops at.
LAY_ROUNDS = 8
LAY_TOLERANCE = 0.05
#: The front ridge lay_under_skin lays under the skin: RIDGE_SLICES slices of the belly within
#: RIDGE_EXTENT of its semi-axis a of its centre (its tapering ends lie deeper, as a belly's do).
RIDGE_EXTENT = 0.7
RIDGE_SLICES = 7


@lru_cache(maxsize=None)
def sample_fat_depth(name: str) -> float:
    """cm: how deep the sample's muscle ``name`` lies under the sample's skin at its closest (its
    polygonized iso-surface against the sample's implicit skin: 4.8 mm for the biceps)."""
    from ..binding import preview_resolution_for
    from ..kernels import polygonize as kpolygonize

    spec = next(m.spec for m in sample_muscles.MUSCLES if m.name == name)
    shape = shape_of(spec)
    verts, _ = kpolygonize.polygonize(shape, min(preview_resolution_for(shape), FIT_MAX_RESOLUTION), snap=False)
    return float(-sample_skin.skin_signed_distance(verts).max())


def belly_stations(fm: FittedMuscle, frames) -> np.ndarray:
    """(2,) fractions of the humerus that an ellipsoid's belly spans (its iso-surface's ends
    projected on GH -> UH)."""
    o, i = fm.spec.origin_point, fm.spec.insertion_point
    axis = _unit(i - o)
    centre = o + fm.spec.center_fraction * (i - o)
    ends = centre + np.outer([-fm.spec.axes[0], fm.spec.axes[0]], axis)
    return np.sort((ends - frames.gh) @ frames.d1 / frames.humerus)


def girth_ratios(fm: FittedMuscle, template_map: TemplateMap) -> tuple[float, float, float]:
    """(k_girth, k_bone, r_s) over the stations of the humerus that ``fm``'s belly spans: the ratio
    of the target's mean skin radius about the humerus to the sample's, the humerus's length
    ratio (both target units per cm), and the sample's mean skin radius there (cm)."""
    from .template import HUMERUS_STATIONS

    s, t = template_map.s, template_map.t
    lo, hi = belly_stations(fm, t)
    middle = 0.5 * (lo + hi)
    stations = (HUMERUS_STATIONS >= lo) & (HUMERUS_STATIONS <= hi)
    if not stations.any():
        stations = np.abs(HUMERUS_STATIONS - middle) == np.abs(HUMERUS_STATIONS - middle).min()
    r_s = float(s.radii1[stations].mean())
    return float(t.radii1[stations].mean()) / r_s, t.humerus / s.humerus, r_s


def fat_depth(fm: FittedMuscle, template_map: TemplateMap) -> float:
    """Target units: the fat the build carries over the superficial muscle ``fm``, by the lean
    rule on the arm's mean girth over the belly (girth_ratios): the arm's muscles scale with the
    skin's radius up to the humerus's length ratio k_bone, so the sample's fat f_s over that
    muscle becomes

        min(k_girth, k_bone) f_s + max(k_girth - k_bone, 0) r_s,

    the sample's own fat scaled with the arm plus the girth beyond the bone's proportions. A
    heavier build of the same skeleton: the same muscle under a thicker layer."""
    k_girth, k_bone, r_s = girth_ratios(fm, template_map)
    return min(k_girth, k_bone) * sample_fat_depth(fm.name) + max(k_girth - k_bone, 0.0) * r_s


def lay_under_skin(target: Target, muscles: list[FittedMuscle], template_map: TemplateMap, *,
                   resolution: int | None = None) -> None:
    """Each superficial muscle (SUPERFICIAL_MUSCLES, an ellipsoid) given its anatomical belly and
    laid under the target's skin at the build's fat depth (fat_depth).

    Belly: its ends at BELLY_SPANS of the humerus; its length with the humerus, its cross-section
    the sample's times min(k_girth, k_bone) (girth_ratios: the lean rule on the arm's mean girth,
    so a heavier build of the same skeleton gets the same muscle), its volume a b c kept.

    Across the arm: its front ridge (per slice of the middle RIDGE_EXTENT of the belly, the
    iso-surface's vertex farthest out along the belly's outward direction from the humerus axis)
    is brought to fat_depth under the skin in the least-squares sense, moving the origin and
    insertion points along that outward direction (a line's points move by (1 - s) and s of its
    ends' moves), but no point of it nearer the skin than half that depth; LAY_ROUNDS rounds at
    most. The map alone scales the muscle's place with the skin's radius ray by ray, so where the
    target's arm is shaped unlike the sample's (fuller over the distal humerus, a shorter bone
    for its girth) the belly would lie deeper or shallower than the build's fat; anatomically it
    is the muscle under the skin of the front of the upper arm, the brachialis beneath it."""
    from ..binding import preview_resolution_for
    from ..kernels import polygonize as kpolygonize

    frames = template_map.t
    for fm in muscles:
        if fm.name not in SUPERFICIAL_MUSCLES or fm.spec.kind != KIND_POINT:
            continue
        _span_belly(fm, frames, BELLY_SPANS[fm.name])
        k_girth, k_bone, _ = girth_ratios(fm, template_map)
        sample_axes = next(m.spec.axes for m in sample_muscles.MUSCLES if m.name == fm.name)
        k_across = min(k_girth, k_bone)
        fm.spec.axes = np.array([fm.spec.axes[0], *(k_across * sample_axes[1:])])
        _span_belly(fm, frames, BELLY_SPANS[fm.name], volume_of=sample_axes * np.array([k_bone, k_across, k_across]))
        depth = fat_depth(fm, template_map)
        grid = resolution or min(preview_resolution_for(fm.shape()), FIT_MAX_RESOLUTION)
        edges = np.linspace(-RIDGE_EXTENT, RIDGE_EXTENT, RIDGE_SLICES + 1)
        for _ in range(LAY_ROUNDS):
            o, i = fm.spec.origin_point, fm.spec.insertion_point
            centre = o + fm.spec.center_fraction * (i - o)
            outward = _perp(centre - frames.gh, frames.d1)
            verts, _ = kpolygonize.polygonize(fm.shape(), grid, snap=False)
            sd = target.surface.signed_distance(verts)[0]
            along = (verts - o) @ (i - o) / ((i - o) @ (i - o))  # s on the line, 0 at o, 1 at i
            tau = (along - fm.spec.center_fraction) * np.linalg.norm(i - o) / fm.spec.axes[0]  # -1 .. 1 on the belly
            reach = (verts - centre) @ outward
            ridge = [sl[np.argmax(reach[sl])] for lo, hi in zip(edges[:-1], edges[1:])
                     if (sl := np.flatnonzero((tau >= lo) & (tau < hi))).size]
            errors = -sd[ridge] - depth  # > 0: deeper than the fat
            shallowest = int(np.argmax(sd))
            if np.abs(errors).mean() <= LAY_TOLERANCE * depth and -sd[shallowest] >= 0.5 * depth:
                break
            lines = np.stack([1.0 - along[ridge], along[ridge]], axis=1)
            move_o, move_i = np.linalg.lstsq(lines, errors, rcond=None)[0]
            after = -sd[shallowest] - ((1.0 - along[shallowest]) * move_o + along[shallowest] * move_i)
            if after < 0.5 * depth:
                move_o, move_i = move_o - (0.5 * depth - after), move_i - (0.5 * depth - after)
            fm.spec.origin_point = o + move_o * outward
            fm.spec.insertion_point = i + move_i * outward
            fm.spec.b_direction = _perp(fm.spec.b_direction, _unit(fm.spec.insertion_point - fm.spec.origin_point))
            _span_belly(fm, frames, BELLY_SPANS[fm.name])


def _span_belly(fm: FittedMuscle, frames, span, *, volume_of=None) -> None:
    """An ellipsoid's centre_fraction and a set so its belly's ends project to ``span`` (fractions
    of the humerus) on GH -> UH; volume_of: axes (3,) whose volume (a b c) it takes, b and c
    scaled alike."""
    o, i = fm.spec.origin_point, fm.spec.insertion_point
    p_o, p_i = ((np.stack([o, i]) - frames.gh) @ frames.d1) / frames.humerus
    lo, hi = ((np.asarray(span, dtype=np.float64) - p_o) / (p_i - p_o))
    a = 0.5 * (hi - lo) * float(np.linalg.norm(i - o))
    axes = np.array(fm.spec.axes, dtype=np.float64)
    if volume_of is not None:
        axes[1:] *= np.sqrt(np.prod(volume_of) / (a * axes[1] * axes[2]))
    axes[0] = a
    fm.spec.axes = axes
    fm.spec.center_fraction = float(0.5 * (lo + hi))


def fit_inside(target: Target, muscles: list[FittedMuscle], *, clearance: float | None = None,
               resolution: int | None = None, max_rounds: int = 16) -> None:
    """Shrink (ellipsoids, chains) or deepen (sheets) each muscle until its iso-surface is inside
    the target skin by ``clearance`` (default CLEARANCE x humerus length).

    resolution: polygonization grid; by default one that resolves the muscle's thinnest part
    (as the previews do, at most FIT_MAX_RESOLUTION): a coarse grid over a thin sheet overshoots
    its surface, so the fit would shrink sheets that are inside.
    """
    from ..binding import preview_resolution_for
    from ..kernels import polygonize as kpolygonize

    if clearance is None:
        clearance = CLEARANCE * target.frames.humerus
    for fm in muscles:
        moved = 0.0
        grid = resolution or min(preview_resolution_for(fm.shape()), FIT_MAX_RESOLUTION)
        for round_ in range(max_rounds + 1):
            verts, _ = kpolygonize.polygonize(fm.shape(), grid, snap=False)
            sd, closest, normal = target.surface.signed_distance(verts)
            fm.clearance = float(-sd.max())
            over = sd + clearance
            if over.max() <= 0 or round_ == max_rounds:
                break
            worst = int(np.argmax(over))
            if fm.spec.kind == KIND_POINT:
                # first move it inward (keeps its size), then shrink b and c
                if moved < FIT_MAX_MOVE * min(fm.spec.axes[1], fm.spec.axes[2]):
                    step = FIT_STEP_OVERSHOOT * over[worst] * normal[worst]
                    # turned about the end farther from the overreach (moved by the step where it
                    # reaches out, less toward that end): the part that is inside stays in place
                    o, i = fm.spec.origin_point, fm.spec.insertion_point
                    t = float(np.clip((verts[worst] - o) @ (i - o) / ((i - o) @ (i - o)), 0.0, 1.0))
                    if t <= 0.5:
                        fm.spec.origin_point = o - step / (1.0 - t)
                    else:
                        fm.spec.insertion_point = i - step / t
                    moved += float(np.linalg.norm(step))
                else:
                    factor = max(FIT_MIN_SHRINK, 1.0 - over.max() / min(fm.spec.axes[1], fm.spec.axes[2]))
                    fm.spec.axes = fm.spec.axes * np.array([1.0, factor, factor])
                    fm.shrink *= factor
            elif fm.spec.kind == KIND_SEGMENT:
                bad = over > 0
                if moved < FIT_MAX_MOVE * fm.spec.radii.min():
                    push = np.zeros(len(fm.spec.points))
                    nearest = np.linalg.norm(verts[bad][:, None, :] - fm.spec.points[None], axis=2).argmin(axis=1)
                    np.maximum.at(push, nearest, FIT_STEP_OVERSHOOT * over[bad])
                    _, _, n_pts = target.surface.signed_distance(fm.spec.points)
                    fm.spec.points = fm.spec.points - push[:, None] * n_pts
                    fm.spec.origin_point, fm.spec.insertion_point = fm.spec.points[0].copy(), fm.spec.points[-1].copy()
                    moved += float(push.max())
                else:
                    factor = max(FIT_MIN_SHRINK, 1.0 - over.max() / fm.spec.radii.min())
                    fm.spec.radii = fm.spec.radii * factor
                    fm.shrink *= factor
            else:
                # push the triangles under each offending surface point deeper along the skin normal
                bad = over > 0
                push = np.zeros(len(fm.spec.points))
                centroids = fm.spec.points[fm.spec.triangles].mean(axis=1)
                tri = np.linalg.norm(verts[bad][:, None, :] - centroids[None, :, :], axis=2).argmin(axis=1)
                for c in range(3):
                    np.maximum.at(push, fm.spec.triangles[tri, c], FIT_SHEET_OVERSHOOT * over[bad])
                _, _, n_pts = target.surface.signed_distance(fm.spec.points)
                fm.spec.points = fm.spec.points - push[:, None] * n_pts
                if round_ >= max_rounds - FIT_SHEET_SHRINK_ROUNDS:
                    if fm.spec.vertex_radii is not None:
                        fm.spec.vertex_radii = fm.spec.vertex_radii * FIT_SHEET_SHRINK
                    else:
                        fm.spec.radii = fm.spec.radii * FIT_SHEET_SHRINK
                    fm.shrink *= FIT_SHEET_SHRINK
        if fm.clearance < 0:
            log.warning("%s: still reaches %.3g outside the skin after shrinking", fm.name, -fm.clearance)
