"""Where a full bake's time goes, pass by pass (run by hand; not a test).

    python benchmarks/profile_bake.py                       # the built-in sample
    python benchmarks/profile_bake.py --asset body.usdc --side R
    python benchmarks/profile_bake.py --subdivide 2          # the sample at 16x

One thread (the frames in order, in this thread, so every pass's time is its own), after one
warm-up bake (numba's cache, USD's caches). Each pass below is timed by a wrapper around the
function that does it; a pass's own time excludes the passes it calls (the volume hold's time
does not include the lattice's or the preview's), so the rows add up to the bake's time (the
rest, bake_frames' and the Evaluator's own bookkeeping, is "other").

    skeleton             Rig.skinning_transforms (UsdSkel's skeleton query)
    muscle paper rule    kmuscles.deform_muscle: attachments, the paper's volume rule
    muscle volume hold   volume_hold.hold_volume's own work (the secant on the radius scale)
    muscle table         muscle_tables.MuscleTable.state's own work (--pose-tables: interpolation)
    lattice build        lattice_volume.LatticeVolume(): the lattice points near the shape
    lattice volume       LatticeVolume.volume(s): one volume measure
    preview move         preview.move_preview's own work
    preview reconstruct  parameterize.reconstruct for the previews
    preview project      parameterize.project_to_level for the previews
    preview fold relax   fold_relax.FoldRelax.apply
    skin LBS             kskinning.skin_prepared_lbs
    skin upper-arm hold  LimbHold.apply
    skin reconstruct     parameterize.reconstruct (and reconstruct_with_rest_sizes) for the skin's bound vertices
    skin project         parameterize.project_to_level for them
    skin Delta-Mush      delta_mush.DeltaMush.apply
    skin elbow contact   elbow_contact.ElbowContact.apply
    skin sliding         skin_slide.SkinSlide.apply
    skin normals         kmeshes.vertex_normals (only for skins that author normals)
    evaluator prep.      Evaluator(): the bake's frame-independent preparation
    evaluator (own)      Evaluator.evaluate's own work (blending, smoothing the displacements)
    write                bake.write_bake's own work (Sdf time samples, float32, extents)

Prints the table, the muscle layer's total (the muscle, lattice and preview rows) and, with
--json, writes it. --pose-tables builds muscle_tables.tabulate's tables before the bakes
(bind-time work, timed apart).
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_bake  # noqa: E402  (the benchmark's stages: the sample, an asset, subdivision)
from pxr import Sdf  # noqa: E402

from usdarm import bake, binding, evaluate, muscle_tables  # noqa: E402
from usdarm import rig as rig_module  # noqa: E402
from usdarm.kernels import (  # noqa: E402
    delta_mush, elbow_contact, fold_relax, lattice_volume, limb_hold, muscles, polygonize, preview, skin_slide,
    skinning, volume_hold,
)
from usdarm.kernels import meshes as kmeshes  # noqa: E402
from usdarm.rig import Rig  # noqa: E402


class PassTimer:
    """Exclusive seconds per pass name: a wrapped call's time minus its wrapped callees'."""

    def __init__(self):
        self.seconds: dict[str, float] = {}
        self.calls: dict[str, int] = {}
        self._stack: list[list] = []  # [name, start, time spent in callees]

    def wrap(self, owner, attribute: str, name):
        """Replace owner.attribute by a timed wrapper; name: a pass name, or a function of the
        enclosing pass's name (None outside any) giving one."""
        original = getattr(owner, attribute)

        @functools.wraps(original)
        def timed(*args, **kwargs):
            outer = self._stack[-1][0] if self._stack else None
            label = name(outer) if callable(name) else name
            self._stack.append([label, time.perf_counter(), 0.0])
            try:
                return original(*args, **kwargs)
            finally:
                label, start, inner = self._stack.pop()
                spent = time.perf_counter() - start
                self.seconds[label] = self.seconds.get(label, 0.0) + spent - inner
                self.calls[label] = self.calls.get(label, 0) + 1
                if self._stack:
                    self._stack[-1][2] += spent

        setattr(owner, attribute, timed)
        return original


def _by_caller(muscle_name: str, skin_name: str):
    """A pass name by where the call is made: under a muscle pass, or in the skin's."""
    def name(outer):
        return muscle_name if outer is not None and outer.startswith(("muscle", "preview", "lattice")) else skin_name
    return name


def instrument(timer: PassTimer) -> None:
    timer.wrap(evaluate.Evaluator, "__init__", "evaluator preparation")
    timer.wrap(evaluate.Evaluator, "evaluate", "evaluator (own)")
    timer.wrap(rig_module.Rig, "skinning_transforms", "skeleton")
    timer.wrap(muscles, "deform_muscle", "muscle paper rule")
    timer.wrap(volume_hold, "hold_volume", "muscle volume hold")
    timer.wrap(muscle_tables.MuscleTable, "state", "muscle table")
    timer.wrap(lattice_volume.LatticeVolume, "__init__", "lattice build")
    timer.wrap(lattice_volume.LatticeVolume, "volume", "lattice volume")
    for module in (preview, volume_hold):  # both call it by name
        timer.wrap(module, "move_preview", "preview move")
    timer.wrap(fold_relax.FoldRelax, "apply", "preview fold relax")
    for module in (preview, evaluate, muscle_tables):  # each imports these by name
        timer.wrap(module, "reconstruct", _by_caller("preview reconstruct", "skin reconstruct"))
    timer.wrap(evaluate, "reconstruct_with_rest_sizes", "skin reconstruct")
    for module in (preview, polygonize, evaluate):
        timer.wrap(module, "project_to_level", _by_caller("preview project", "skin project"))
    timer.wrap(skinning, "skin_prepared_lbs", "skin LBS")
    timer.wrap(limb_hold.LimbHold, "apply", "skin upper-arm hold")
    timer.wrap(delta_mush.DeltaMush, "apply", "skin Delta-Mush")
    timer.wrap(elbow_contact.ElbowContact, "apply", "skin elbow contact")
    timer.wrap(skin_slide.SkinSlide, "apply", "skin sliding")
    timer.wrap(kmeshes, "vertex_normals", "skin normals")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--asset", type=Path, default=None, help="any UsdSkel asset (rigged by usdarm.fit)")
    parser.add_argument("--joint-map", type=Path, default=None, help="role -> joint JSON for --asset")
    parser.add_argument("--side", choices=["L", "R", "l", "r"], default=None, help="which arm of --asset")
    parser.add_argument("--subdivide", type=int, default=0, metavar="K", help="Loop-subdivide the skin K times")
    parser.add_argument("--frames", type=int, default=None, metavar="N", help="the first N frames (default all)")
    parser.add_argument("--json", type=Path, default=None, metavar="OUT", help="also write the table here")
    parser.add_argument("--pose-tables", action="store_true", help="bake with muscle_tables.tabulate's tables")
    args = parser.parse_args(argv)

    base = (bench_bake.asset_stage(args.asset, args.joint_map, args.side) if args.asset
            else bench_bake.sample_stage())
    bench_bake.bind_in_memory(base)
    stage = bench_bake.subdivided_stage(base, args.subdivide) if args.subdivide else base
    if args.subdivide:
        bench_bake.bind_in_memory(stage)
    bound = binding.bind(Rig(stage))
    rig = bound.rig
    times = rig.time_codes()[: args.frames]
    tabulate_s = None
    if args.pose_tables:
        t0 = time.perf_counter()
        bound = muscle_tables.tabulate(bound)
        tabulate_s = time.perf_counter() - t0
    vertices = sum(len(skin.points) for skin in rig.skins)

    def run() -> float:
        layer = Sdf.Layer.CreateAnonymous("profile.usda")
        t0 = time.perf_counter()
        bake.write_bake(layer, bound, bake.bake_frames(bound, times, threads=1))
        return time.perf_counter() - t0

    run()  # warm-up: numba's cache and USD's caches
    timer = PassTimer()
    instrument(timer)
    timer.wrap(bake, "write_bake", "write")
    total = run()
    rows = sorted(timer.seconds.items(), key=lambda item: -item[1])
    rows.append(("other", total - sum(timer.seconds.values())))
    print(f"{vertices} skin vertices, {len(rig.muscles)} muscles, {len(times)} frames, one thread: {total:.2f} s "
          f"({total / len(times) * 1e3:.1f} ms a frame)")
    print(f"{'pass':22s} {'seconds':>8s} {'share':>6s} {'ms/frame':>9s} {'calls':>6s}")
    for name, seconds in rows:
        print(f"{name:22s} {seconds:8.3f} {seconds / total:6.1%} {seconds / len(times) * 1e3:9.2f} "
              f"{timer.calls.get(name, 0):6d}")
    muscle_layer = sum(seconds for name, seconds in rows if name.startswith(("muscle", "lattice", "preview")))
    print(f"{'muscle layer':22s} {muscle_layer:8.3f} {muscle_layer / total:6.1%} {muscle_layer / len(times) * 1e3:9.2f}")
    if tabulate_s is not None:
        print(f"pose tables built in {tabulate_s:.2f} s (bind time)")
    if args.json:
        args.json.write_text(json.dumps({
            "vertices": vertices, "muscles": len(rig.muscles), "frames": len(times), "seconds": total,
            "muscle_layer_seconds": muscle_layer, "pose_tables_seconds": tabulate_s,
            "passes": {name: {"seconds": s, "calls": timer.calls.get(name, 0)} for name, s in rows},
            "command": " ".join([Path(sys.executable).name, *sys.argv]),
        }, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
