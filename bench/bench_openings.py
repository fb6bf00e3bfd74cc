"""Seconds for elevation rasters + openings + spaces on a ~10-million-point simulated cloud.

    /work/venv/bin/python bench/bench_openings.py [--points 10000000] [--seed 0]

The cloud is a simulated building (truth walls are used, so wall detection is not timed), tiled
with jittered copies of its own points until it holds the requested number of points. The stage
modules are imported before the clock starts (an application has them loaded already); the load
average is printed because the machine is shared.

Then the openings stage is re-run from the rasters, as the desktop app does when an opening param
changes: once with a param that leaves the per-wall evidence as it is (min_width_m: the evidence
kept in the rasters is reused) and once with one that changes it (empty_fraction).
"""
from __future__ import annotations

import argparse
import copy
import resource
import time

import os

import numpy as np

import cloud2ifc.engine.stages.elevation  # noqa: F401  (imported before timing, see above)
import cloud2ifc.engine.stages.openings  # noqa: F401
import cloud2ifc.engine.stages.spaces  # noqa: F401
from cloud2ifc.engine import pipeline
from cloud2ifc.engine.model import PointCloud
from cloud2ifc.engine.params import Params
from cloud2ifc.engine.sim.scanner import simple_building


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=10_000_000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    cloud, truth = simple_building(args.seed)
    rng = np.random.default_rng(0)
    copies = int(np.ceil(args.points / len(cloud)))
    xyz = np.concatenate([cloud.xyz + rng.normal(0, 0.002, cloud.xyz.shape).astype(np.float32)
                          for _ in range(copies)])[:args.points]
    big = PointCloud(xyz, origin=cloud.origin)
    building = copy.deepcopy(truth)
    building.openings, building.spaces = [], []
    state = pipeline.PipelineState(products={"points": big}, building=building, origin=big.origin.copy(),
                                   completed=list(pipeline.STAGES[:pipeline.STAGES.index("elevation")]))
    before_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024   # cloud and its copies
    started = time.perf_counter()
    out = pipeline.run(state=state, params=Params(), start_stage="elevation")
    total = time.perf_counter() - started
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"points {len(big):,}  walls {len(building.walls)}  openings {len(out.building.openings)}  "
          f"spaces {len(out.building.spaces)}")
    for stage in ("elevation", "openings", "spaces"):
        print(f"  {stage:10s} {out.timings[stage]:6.2f} s")
    print(f"elevation + openings + spaces: {total:.2f} s ({len(big) / total / 1e6:.1f} M points/s), "
          f"peak RSS {peak_mb:.0f} MB ({before_mb:.0f} MB before the stages), "
          f"load average {os.getloadavg()[0]:.2f}")
    for name, value in (("min_width_m", Params().openings.min_width_m + 0.1),
                        ("empty_fraction", Params().openings.empty_fraction + 0.05)):
        changed = Params()
        setattr(changed.openings, name, value)
        cpu = time.process_time()
        again = pipeline.run(state=out, params=changed, start_stage="openings")
        print(f"re-run openings with {name}={value:g}: openings stage {again.timings['openings']:.2f} s, "
              f"openings + spaces {time.process_time() - cpu:.2f} s CPU, {len(again.building.openings)} openings")


if __name__ == "__main__":
    main()
