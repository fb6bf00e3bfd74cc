"""Regenerate the demo scan and its truth: resources/demo/demo_scan.laz and demo_truth.json.

A two-storey simulator building with the realistic options (rotated, survey coordinates, furniture,
ceiling lamps, a wall at 60-75 deg, two façade sides never scanned from outside), scanned with a
coarser angular step than the simulator's default so that the LAZ file stays under 5 MB.
Intensity (0-1 from the simulator) is stored as 16-bit LAS intensity (x 65535).

    python scripts/make_demo.py [--seed 7] [--angular-step-deg 0.75] [--out resources/demo]
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

import numpy as np

from cloud2ifc.engine import RESOURCES
from cloud2ifc.engine.io import write_las
from cloud2ifc.engine.model import write_atomically
from cloud2ifc.engine.sim.scanner import BuildingSpec, ScanSpec, simulate

MAX_BYTES = 5 * 1024 * 1024


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=7, help="building and scan seed")
    parser.add_argument("--angular-step-deg", type=float, default=0.75, help="scanner angular step (deg)")
    parser.add_argument("--out", type=Path, default=RESOURCES / "demo", help="output folder")
    args = parser.parse_args(argv)

    spec = BuildingSpec(storeys=2, seed=args.seed, rotation_deg=23.0,
                        survey_offset=(512347.0, 5412219.0, 251.5), non_orthogonal_wall=True,
                        furniture=True, ceiling_lamps=True, footprint="rect")
    scan = ScanSpec(seed=args.seed, stations_per_room=1, outside_stations=True, inside_only_rooms_fraction=0.5,
                    angular_step_deg=args.angular_step_deg)
    started = time.perf_counter()
    cloud, truth = simulate(spec, scan)
    cloud.intensity = np.clip(cloud.intensity * 65535.0, 0, 65535).astype(np.float32)
    cloud.source = f"demo: {dataclasses.asdict(spec)}; {dataclasses.asdict(scan)}"
    args.out.mkdir(parents=True, exist_ok=True)
    laz = args.out / "demo_scan.laz"
    write_las(laz, cloud)
    write_atomically(args.out / "demo_truth.json", truth.to_json())
    for path in (laz, args.out / "demo_truth.json"):
        os.chmod(path, 0o644)  # the atomic writer's temporary files are private
    size = os.path.getsize(laz)
    print(f"{laz}: {len(cloud):,} points from {int(cloud.scan_index.max()) + 1} stations, "
          f"{size / 1e6:.2f} MB, {time.perf_counter() - started:.1f} s")
    print(f"{args.out / 'demo_truth.json'}: {len(truth.storeys)} storeys, {len(truth.walls)} walls, "
          f"{len(truth.openings)} openings, {len(truth.spaces)} spaces")
    if size > MAX_BYTES:
        print(f"{laz} is larger than {MAX_BYTES / 1e6:.1f} MB: use a larger --angular-step-deg", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
