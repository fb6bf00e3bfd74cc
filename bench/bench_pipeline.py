"""Benchmark the whole headless run against only reading the file, for clouds of 1 M to 200 M points.

    python bench/bench_pipeline.py                    # 1 M, 10 M, 50 M points
    python bench/bench_pipeline.py --points 200e6     # the huge case (about 1.2 GB of LAZ, minutes)
    python bench/bench_pipeline.py --points 200e6 --busy 2   # the same with two cores kept busy

A large building is made by tiling one scanned building in a grid with a gap between copies, written
as LAZ chunk by chunk (never the whole cloud in memory). The tile is the demo scan for the tests
(`make_tiled_laz`) and, in this script, a densely simulated 2-storey building (0.2 deg step, several
stations per room: the redundancy of a real survey), cached in the folder. Each run is a fresh process
(`cloud2ifc-run --report`), so its peak memory (VmHWM) is its own; with --jobs N the largest
worker's peak is printed too (the run's total is at most its own peak plus N times that).
Prints per size: points, read-only seconds, whole-run seconds and their ratio, seconds per stage,
points per second and peak memory.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time

import laspy
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
DEMO = os.path.join(HERE, "..", "resources", "demo", "demo_scan.laz")


def dense_tile(folder: str) -> str:
    """A densely scanned 2-storey simulator building as LAS (made once, then cached in `folder`)."""
    path = os.path.join(folder, "dense_tile.las")
    if not os.path.exists(path):
        from cloud2ifc.engine.io import write_las
        from cloud2ifc.engine.sim.scanner import BuildingSpec, ScanSpec, simulate
        cloud, _ = simulate(BuildingSpec(storeys=2, seed=5, furniture=True),
                            ScanSpec(seed=5, stations_per_room=2, angular_step_deg=0.2))
        write_las(path, cloud)
    return path


def make_tiled_laz(path: str, points: int, gap_m: float = 6.0, tile: str = DEMO) -> int:
    """Write a LAZ of `points` points: copies of the building scanned in `tile` on a square grid."""
    base = laspy.read(tile)
    xyz = np.column_stack([base.x, base.y, base.z])
    span = xyz.max(axis=0) - xyz.min(axis=0)
    copies = max(1, math.ceil(points / len(xyz)))
    per_row = math.ceil(math.sqrt(copies))
    header = laspy.LasHeader(point_format=6, version="1.4")
    header.scales = np.array([0.001, 0.001, 0.001])
    header.offsets = np.floor(xyz.min(axis=0))
    written = 0
    with laspy.open(path, mode="w", header=header) as writer:
        for k in range(copies):
            take = min(len(xyz), points - written)
            if take <= 0:
                break
            shift = np.array([(k % per_row) * (span[0] + gap_m), (k // per_row) * (span[1] + gap_m), 0.0])
            tile = laspy.ScaleAwarePointRecord.zeros(take, header=header)
            tile.x, tile.y, tile.z = (xyz[:take] + shift).T
            writer.write_points(tile)
            written += take
    return written


def touch_memory(gigabytes: float) -> None:
    """Write one byte per page of `gigabytes` of fresh memory, held together (so that every page is
    a different one), then free it (see --touch-memory-gb)."""
    start = time.perf_counter()
    blocks = []
    for _ in range(int(math.ceil(gigabytes))):
        blocks.append(np.empty(1 << 30, np.uint8))
        blocks[-1][::4096] = 1
    del blocks
    print(f"touched {gigabytes:g} GB of memory in {time.perf_counter() - start:.1f} s", flush=True)


BURN_CPU = "while True: pass"


def timed_child(code: str, *args: str, busy: int = 0) -> tuple[float, float, float]:
    """(seconds, peak resident MB, peak resident MB of its largest worker process) of a fresh
    Python process running `code` with `args`, while `busy` other processes burn a core each."""
    burners = [subprocess.Popen([sys.executable, "-c", BURN_CPU]) for _ in range(busy)]
    try:
        return _timed(code, *args)
    finally:
        for burner in burners:
            burner.kill()
            burner.wait()


def _timed(code: str, *args: str) -> tuple[float, float, float]:
    # the process's own peak from VmHWM: ru_maxrss would keep this script's peak (it forked the child
    # after making the LAZ); the workers are started by the child while it is small
    wrapped = code + ("\nimport resource; from cloud2ifc.engine.core.memory import peak_resident_bytes\n"
                      "print('PEAK_KB', peak_resident_bytes() // 1024, "
                      "resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")
    start = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", wrapped, *args], check=True, capture_output=True, text=True).stdout
    seconds = time.perf_counter() - start
    own_kb, worker_kb = out.rsplit("PEAK_KB", 1)[1].split()
    return seconds, int(own_kb) / 1024, int(worker_kb) / 1024


READ_ONLY = ("import sys; from cloud2ifc.engine.io import iter_chunks\n"
             "n = sum(len(c) for c in iter_chunks(sys.argv[1], 2_000_000))")
WHOLE_RUN = "import sys; from cloud2ifc.engine.cli import main\nassert main(sys.argv[1:]) == 0"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=float, nargs="+", default=[1e6, 10e6, 50e6])
    parser.add_argument("--folder", default=None, help="where to write the LAZ files (default: a temp folder)")
    parser.add_argument("--touch-memory-gb", type=float, default=0.0,
                        help="write to this much memory once before timing: where the kernel compacts memory "
                             "for transparent huge pages, a first touch costs milliseconds per MB (4.8 ms/MB "
                             "here; a run itself avoids it, see engine.core.parallel.small_pages)")
    parser.add_argument("--jobs", type=int, default=0, help="cloud2ifc-run --jobs (0: one process per core, at most 4)")
    parser.add_argument("--busy", type=int, default=0,
                        help="run each timed process while this many other processes burn a core each "
                             "(peak memory must not follow the load)")
    args = parser.parse_args()
    folder = args.folder or tempfile.mkdtemp(prefix="c2i-bench-")
    if args.touch_memory_gb > 0:
        touch_memory(args.touch_memory_gb)
    print(f"{'points':>12} {'read s':>8} {'run s':>8} {'ratio':>6} {'Mpts/s':>7} {'peak MB':>8} {'worker MB':>9}  "
          "stages (s)")
    for target in args.points:
        laz = os.path.join(folder, f"tiled_{int(target):d}.laz")
        if not os.path.exists(laz):
            make_tiled_laz(laz, int(target), tile=dense_tile(folder))
        n = laspy.open(laz).header.point_count
        read_s, _, _ = timed_child(READ_ONLY, laz, busy=args.busy)
        report = os.path.join(folder, f"report_{int(target)}.json")
        run_s, peak_mb, worker_mb = timed_child(WHOLE_RUN, laz, "--report", report, "--quiet", "--jobs", str(args.jobs),
                                              busy=args.busy)
        stages = json.load(open(report))["summary"]["timings_s"]
        stage_text = " ".join(f"{k}={v:.1f}" for k, v in stages.items())
        print(f"{n:>12,} {read_s:>8.1f} {run_s:>8.1f} {run_s / read_s:>6.2f} {n / run_s / 1e6:>7.2f} "
              f"{peak_mb:>8.0f} {worker_mb:>9.0f}  {stage_text}", flush=True)


if __name__ == "__main__":
    main()
