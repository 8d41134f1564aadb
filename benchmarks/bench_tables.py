"""The full bake without and with stored pose tables, in one run (run by hand; not a test).

    python benchmarks/bench_tables.py --json tables.json                      # the built-in sample
    python benchmarks/bench_tables.py --asset body.usda --side R --json mh.json

Two copies of the stage, bound as `usdarm bind --no-pose-tables` and as `usdarm bind` (the pose
tables stored; tabulate_s is the tabulation's time), with bench_bake.py's stages and timers:
UsdSkel's BakeSkinning, the full bake of each copy (interleaved rounds, median of --repeat after a
warm-up, so a change of the machine's load shows in all three alike), and for each copy the muscle
and skin layers' milliseconds a frame (one thread, the best of two), eval_fps (2 threads), the
first frame (a fresh `usdarm bake --start T --end T` process, beside UsdSkel's one-frame process)
and `usdarm bake`'s peak memory in its own process against its limit.

JSON keys: vertices, frames, tabulate_s, times_s and ratios (usdskel, full_exact, full_tables),
exact and tables (muscle_ms_per_frame, skin_ms_per_frame, eval_fps, first_frame_s,
usdskel_process_s, bake_process, limit_mb), load_average.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_bake  # noqa: E402  (the benchmark's stages, bakes and timers)

from usdarm.rig import Rig  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--asset", type=Path, default=None, help="any UsdSkel asset (rigged by usdarm.fit)")
    parser.add_argument("--joint-map", type=Path, default=None, help="role -> joint JSON for --asset")
    parser.add_argument("--side", choices=["L", "R", "l", "r"], default=None, help="which arm of --asset")
    parser.add_argument("--repeat", type=int, default=3, help="timed rounds after a warm-up (median; default 3)")
    parser.add_argument("--json", type=Path, required=True, metavar="OUT", help="where to write the results")
    args = parser.parse_args(argv)

    def stage():
        if args.asset is None:
            return bench_bake.sample_stage()
        return bench_bake.asset_stage(args.asset, args.joint_map, args.side)

    plain, tabled = stage(), stage()
    bench_bake.bind_in_memory(plain, pose_tables=False)
    tabulate_s = bench_bake.bind_in_memory(tabled, pose_tables=True)
    times = Rig(plain).time_codes()
    bakes = {"usdskel": bench_bake.UsdSkelBake(plain, times),
             "full_exact": bench_bake.UsdArmBake(plain, times, muscles=True, threads=None),
             "full_tables": bench_bake.UsdArmBake(tabled, times, muscles=True, threads=None, pose_tables=True)}
    runs, _ = bench_bake.time_bakes(bakes, args.repeat)
    med = {name: statistics.median(v) for name, v in runs.items()}
    result = {"vertices": sum(len(s.points) for s in Rig(plain).skins), "frames": len(times),
              "tabulate_s": tabulate_s, "times_s": med, "ratios": {name: med[name] / med["usdskel"] for name in med}}
    for name, st, bound in (("exact", plain, bakes["full_exact"].bound), ("tables", tabled, bakes["full_tables"].bound)):
        layers = [bench_bake.layer_ms_per_frame(bound, times) for _ in range(2)]
        in_mb, out_mb = bench_bake.data_mb(st, bound, len(times))
        result[name] = {
            "muscle_ms_per_frame": min(x["muscle_ms_per_frame"] for x in layers),
            "skin_ms_per_frame": min(x["skin_ms_per_frame"] for x in layers),
            "eval_fps": bench_bake.eval_fps(bound, times, threads=2),
            **bench_bake.first_frame(st, times[0]),
            "bake_process": bench_bake.bake_process(st, times, None),
            "limit_mb": 2.0 * (in_mb + out_mb) + 300.0,
        }
        print(f"{name:7s} full {med['full_' + name] * 1e3:8.1f} ms ({med['full_' + name] / med['usdskel']:.1f}x "
              f"BakeSkinning's {med['usdskel'] * 1e3:.1f} ms)   muscle layer {result[name]['muscle_ms_per_frame']:.1f} "
              f"ms/frame   skin layer {result[name]['skin_ms_per_frame']:.1f} ms/frame   eval_fps "
              f"{result[name]['eval_fps']:.1f}   first frame {result[name]['first_frame_s']:.2f} s (UsdSkel's "
              f"{result[name]['usdskel_process_s']:.2f} s)   usdarm bake peak "
              f"{result[name]['bake_process']['peak_rss_mb']:.0f} MB (limit {result[name]['limit_mb']:.0f})", flush=True)
    result["load_average"] = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
