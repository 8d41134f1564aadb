"""What a bake leaves on a stage, and how to recognise it.

A bake (bake.write_bake) keeps the SkelRoot a SkelRoot and deactivates every Skeleton under it:
with no active Skeleton, UsdSkel binds nothing there (UsdSkel.Cache finds no skeleton binding,
UsdSkelImaging skins nothing, Blender builds no armature), so every client plays the baked
time samples as they are, and the prims keep their SkelBindingAPI under a SkelRoot, as
usd-core's validators ask (SkelBindingApiValidator: the API only under a SkelRoot;
SkelBindingApiAppliedValidator: skel:* properties only with the API, and a layer over the input
cannot remove the input's properties). Bakes from earlier versions of usdarm retyped the
SkelRoot to Xform instead; they are recognised too.
"""

from __future__ import annotations

from pxr import Sdf, Usd, UsdSkel


def skeletons_under(root: Usd.Prim) -> list[Usd.Prim]:
    """Every Skeleton prim under ``root`` (active or not), in namespace order."""
    return [prim for prim in Usd.PrimRange(root, Usd.PrimAllPrimsPredicate) if prim.IsA(UsdSkel.Skeleton)]


def _retyped(prim: Usd.Prim) -> bool:
    return not prim.IsA(UsdSkel.Root) and any(spec.typeName == "SkelRoot" for spec in prim.GetPrimStack())


def baked_skel_roots(stage: Usd.Stage) -> list[Sdf.Path]:
    """SkelRoots a bake left: SkelRoots with Skeletons under them, all deactivated (or, from an older
    bake, prims that a weaker layer types SkelRoot and a stronger one retyped)."""
    roots = []
    for prim in stage.Traverse():
        if _retyped(prim):
            roots.append(prim.GetPath())
        elif prim.IsA(UsdSkel.Root):
            skeletons = skeletons_under(prim)
            if skeletons and not any(skeleton.IsActive() for skeleton in skeletons):
                roots.append(prim.GetPath())
    return roots
