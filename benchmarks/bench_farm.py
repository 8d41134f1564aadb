"""Scaling of the chunked bake: serial vs Dask LocalCluster on 1 and 2 workers (run by hand; not a test).

    python benchmarks/bench_farm.py                 # 96 frames, chunks of 12, workers 1 and 2
    python benchmarks/bench_farm.py --frames 48 --chunk-frames 8 --workers 1 2 4

Prints one row per run. ``startup`` is the LocalCluster start (processes spawned,
workers registered), kept apart from ``bake`` (all chunk tasks, including each
fresh worker's imports and first-call JIT) and ``stitch``. The ``warm`` rows rerun
the same bake on a cluster that has already baked once (as a farm's long-lived
workers would be), through ``scheduler=``, best of ``--repeat``. The serial row
is measured after one warm-up frame in this process, best of ``--repeat``.
The machine's other load shows up in every row: rerun before trusting a number.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import numpy as np  # noqa: E402
from pxr import Usd  # noqa: E402

import usdarm  # noqa: E402,F401  (registers the schema first)
from usdarm import farm  # noqa: E402
from usdarm.bake import bake_file  # noqa: E402

from small_rigs import make_tube_rig  # noqa: E402


def _same_points(a: Path, b: Path, frames: int) -> bool:
    sa, sb = Usd.Stage.Open(str(a)), Usd.Stage.Open(str(b))
    paths = ["/Arm/Skin", "/Arm/MusclePreviews/Biceps"]
    return all(
        np.array_equal(np.asarray(sa.GetPrimAtPath(p).GetAttribute("points").Get(t)),
                       np.asarray(sb.GetPrimAtPath(p).GetAttribute("points").Get(t)))
        for t in range(frames) for p in paths
    )


def _warm_runs(rig: Path, folder: Path, workers: int, chunk_frames: int, repeat: int):
    """(cluster start s, best FarmReport, summed task compute s of that run) on one cluster, after a priming bake."""
    from dask.distributed import Client, LocalCluster, get_task_stream

    with farm._quiet_dask():
        t = time.perf_counter()
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                               scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
        startup = time.perf_counter() - t
        client = Client(cluster)
    try:
        farm.bake_chunked(rig, folder / "prime.usda", chunk_frames=chunk_frames, scheduler=cluster.scheduler_address,
                          progress=False)
        best = None
        for _ in range(repeat):
            with get_task_stream(client) as stream:
                report = farm.bake_chunked(rig, folder / f"warm{workers}.usda", chunk_frames=chunk_frames,
                                           scheduler=cluster.scheduler_address, progress=False)
            compute = sum(s["stop"] - s["start"] for task in stream.data for s in task["startstops"]
                          if s["action"] == "compute")
            if best is None or report.seconds["bake"] < best[0].seconds["bake"]:
                best = (report, compute)
    finally:
        with farm._quiet_dask():
            client.close()
            cluster.close()
    return startup, best[0], best[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=96)
    parser.add_argument("--chunk-frames", type=int, default=12)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--repeat", type=int, default=3, help="best of N for the serial and warm rows")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory(prefix="usdarm_bench_farm_") as tmp:
        folder = Path(tmp)
        rig = folder / "arm.usda"
        make_tube_rig(rig, frames=args.frames)
        serial = folder / "serial.usdc"
        bake_file(rig, serial, start=0, end=0, progress=False)  # warm-up: imports and numba's cache
        serial_s = math.inf
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            bake_file(rig, serial, progress=False)
            serial_s = min(serial_s, time.perf_counter() - t0)
        rows = [("serial (in-process)", "-", None, serial_s, None, serial_s, None, True)]

        for workers in args.workers:
            out = folder / f"cold{workers}.usda"
            report = farm.bake_chunked(rig, out, chunk_frames=args.chunk_frames, workers=workers, progress=False)
            s = report.seconds
            rows.append((f"chunked, fresh cluster", workers, s["startup"], s["bake"], s["stitch"], s["total"], None,
                         _same_points(out, serial, args.frames)))
            startup, report, compute = _warm_runs(rig, folder, workers, args.chunk_frames, args.repeat)
            s = report.seconds
            rows.append((f"chunked, warm cluster", workers, startup, s["bake"], s["stitch"], s["total"], compute,
                         _same_points(report.output, serial, args.frames)))

    chunks = -(-args.frames // args.chunk_frames)
    print(f"usdarm bake of make_tube_rig(frames={args.frames}): {chunks} chunks of {args.chunk_frames} frames, "
          f"{os.cpu_count()} CPUs")
    header = (f"{'run':<24} {'workers':>7} {'startup s':>9} {'bake s':>7} {'stitch s':>8} {'total s':>8} "
              f"{'task cpu s':>10} {'speed-up':>8}  same points")
    print(header)
    print("-" * len(header))
    fmt = lambda v, w: f"{v:>{w}.2f}" if v is not None else f"{'-':>{w}}"  # noqa: E731
    for name, workers, startup, bake, stitch, total, compute, same in rows:
        print(f"{name:<24} {workers!s:>7} {fmt(startup, 9)} {bake:>7.2f} {fmt(stitch, 8)} {total:>8.2f} "
              f"{fmt(compute, 10)} {serial_s / bake:>7.2f}x  {'yes' if same else 'NO'}")
    print("speed-up: serial bake / chunked bake phase (startup and stitch shown apart; a fresh cluster's bake "
          "includes each worker's first imports)")
    print("task cpu s: the chunk tasks' summed compute time (serial work plus each chunk's open, bind and write)")


if __name__ == "__main__":
    main()
