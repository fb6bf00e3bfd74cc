"""Benchmark slabs + storeys + plan + walls on a large simulated cloud already in memory.

    python bench/bench_segmentation.py [--points 10000000]

Prints seconds per stage, points/s and the peak memory beyond the cloud (tracemalloc: numpy
allocations are traced). The cloud is a simulated building repeated with small offsets until it
holds the requested number of points (dense, like a real multi-station scan).
"""
import argparse
import time
import tracemalloc

import numpy as np

from cloud2ifc.engine.model import PointCloud
from cloud2ifc.engine.params import Params
from cloud2ifc.engine.pipeline import run


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--points", type=int, default=10_000_000)
    args = parser.parse_args()
    from cloud2ifc.engine.sim.scanner import simple_building
    base, _ = simple_building(0)
    reps = int(np.ceil(args.points / len(base)))
    rng = np.random.default_rng(0)
    xyz = np.concatenate([base.xyz + rng.normal(0, 0.002, base.xyz.shape).astype(np.float32)
                          for _ in range(reps)])[:args.points]
    cloud = PointCloud(xyz)
    params = Params()
    params.preprocess.outlier_removal = False
    state = run(cloud, params, stop_after="preprocess")
    run(state=state, params=params, start_stage="slabs", stop_after="walls")   # warm-up (imports)
    tracemalloc.start()
    started = time.perf_counter()
    result = run(state=state, params=params, start_stage="slabs", stop_after="walls")
    total = time.perf_counter() - started
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    n = len(cloud)
    for stage in ("slabs", "storeys", "plan", "walls"):
        print(f"{stage:8s} {result.timings[stage]:6.2f} s")
    print(f"total    {total:6.2f} s for {n:,} points: {n / total / 1e6:.1f} M points/s")
    print(f"peak memory beyond the cloud: {peak / 1e6:.0f} MB = {peak / n:.1f} bytes/point")
    print(f"storeys {len(result.building.storeys)}, walls {len(result.building.walls)}")


if __name__ == "__main__":
    main()
