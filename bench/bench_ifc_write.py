"""Seconds to write (and validate, read back) an IFC4 file of a many-wall building or of the demo.

Usage: python bench/bench_ifc_write.py [n_walls=500 | demo | office] [repeats=7]
n_walls: every wall gets a door or a window; rooms of 4 x 4 m on a grid, one storey.
demo: the building the pipeline finds in the bundled demo scan (the pipeline run is not timed).
office: the georeferenced 4-storey building of issue 16 (realistic_spec(16, storeys=4), 9 M points
when scanned) as the simulator's truth: the walls, openings, slabs and spaces the IFC gets from it.
The write times printed are the medians of `repeats` writes: wall clock and the process's CPU
time (on a shared machine the CPU time is the steadier figure), with the 1-minute load average and
the file's entity count.
"""
from __future__ import annotations

import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from cloud2ifc.engine.ifc import read_ifc, validate_ifc, write_ifc
from cloud2ifc.engine.model import Building, Opening, Slab, Storey, Wall


def grid_building(n_walls: int = 500, room_m: float = 4.0, height_m: float = 3.0) -> Building:
    """A one-storey building of room_m x room_m rooms with about n_walls walls, each with one opening."""
    cells = int(math.ceil(math.sqrt(n_walls / 2)))
    b = Building(name=f"Grid {n_walls}")
    b.storeys.append(Storey(id="s0", name="Level 0", elevation=0.0, height=height_m))
    size = cells * room_m
    b.slabs.append(Slab(id="floor", kind="floor", top_z=0.0, thickness=0.3, storey_id="s0",
                        outline=[[0, 0], [size, 0], [size, size], [0, size]]))
    for i in range(cells + 1):
        for j in range(cells):
            for start, end in (([room_m * i, room_m * j], [room_m * i, room_m * (j + 1)]),
                               ([room_m * j, room_m * i], [room_m * (j + 1), room_m * i])):
                k = len(b.walls)
                if k == n_walls:
                    return b
                b.walls.append(Wall(id=f"w{k}", storey_id="s0", start=start, end=end,
                                    thickness=0.1 + (k % 3) * 0.05, base_z=0.0, height=height_m))
                door = k % 2 == 1
                b.openings.append(Opening(id=f"o{k}", wall_id=f"w{k}", kind="door" if door else "window",
                                          u_start_m=1.5, width_m=0.9, height_m=2.1 if door else 1.2,
                                          sill_m=0.0 if door else 0.9))
    return b


def demo_building() -> Building:
    """What the pipeline finds in the bundled demo scan, with default params."""
    from cloud2ifc.engine import pipeline
    from cloud2ifc.engine.cli import DEMO_SCAN
    return pipeline.run([str(DEMO_SCAN)]).building


def office_building(seed: int = 16, storeys: int = 4) -> Building:
    """The truth of the 4-storey georeferenced office (engine.sim.scanner.realistic_spec)."""
    from cloud2ifc.engine.sim.scanner import make_building, realistic_spec
    building = make_building(realistic_spec(seed, storeys)[0])
    building.name = f"Office ({storeys} storeys, seed {seed})"
    return building


def main(target: str = "500", repeats: int = 7) -> None:
    building = {"demo": demo_building, "office": office_building}.get(target, lambda: grid_building(int(target)))()
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "model.ifc"
        seconds, cpu_seconds = [], []
        for _ in range(repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            model = write_ifc(building, path)
            seconds.append(time.perf_counter() - t0)
            cpu_seconds.append(time.process_time() - c0)
        load = os.getloadavg()[0]
        t1 = time.perf_counter()
        errors = validate_ifc(path)
        t2 = time.perf_counter()
        back = read_ifc(path)
        t3 = time.perf_counter()
        size_mb = path.stat().st_size / 1e6
    print(f"{building.name}: {len(building.walls)} walls, {len(building.openings)} openings: write "
          f"{statistics.median(seconds):.2f} s (median of {repeats}: {', '.join(f'{s:.2f}' for s in seconds)}), "
          f"CPU {statistics.median(cpu_seconds):.2f} s ({', '.join(f'{s:.2f}' for s in cpu_seconds)}), load {load:.1f}; "
          f"{len(list(model))} entities, {size_mb:.1f} MB; validate {t2 - t1:.2f} s ({len(errors)} errors), "
          f"read back {t3 - t2:.2f} s ({len(back.walls)} walls, {len(back.openings)} openings)")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "500", int(sys.argv[2]) if len(sys.argv) > 2 else 7)
