"""Exterior walls of indoor-only surveys: thickness and axis position from window and door reveals.

    python bench/bench_reveals.py                        # the report seeds, simple and realistic
    python bench/bench_reveals.py --simple 1,2 --realistic 7100   # chosen seeds
    python bench/bench_reveals.py --before               # the walls as the walls stage left them

Every case is scanned from inside only (no outside station), so every exterior wall is one-sided:
its thickness can only come from the reveals of its windows and doors (engine/stages/reveals.py)
or be assumed. "simple" is BuildingSpec(seed) (2 storeys, no clutter, bare glass on the wall's
axis); "framed" the same with every window's glass in a frame at a depth drawn per wall
(BuildingSpec.window_frames); "realistic" is realistic_spec(seed) (clutter, closed and open doors,
noise, registration error) with framed windows and its outside stations taken away. Simulations are cached in --cache, keyed by the simulator's source.
The tuning seeds were 1-3 (simple, framed) and realistic 7100-7101; the default seeds below were looked at
only to report.

Prints per case: walls F1, axis offset and |thickness error| medians (cm) over every matched wall
and over the exterior ones, how many one-sided walls were measured from reveals / assumed as thick
as the measured exterior walls / left at the default thickness, openings
F1 and seconds to run.
"""
from __future__ import annotations

import argparse
import dataclasses
import hashlib
import os
import pickle
import tempfile
import time

import numpy as np

REPORT_SIMPLE = (11, 12, 13, 14)
REPORT_REALISTIC = (7200, 7201, 7202)


def _simulator_version() -> str:
    from cloud2ifc.engine.sim import scanner
    return hashlib.sha1(open(scanner.__file__, "rb").read()).hexdigest()[:12]


def indoor_case(kind: str, seed: int):
    """(BuildingSpec, ScanSpec) of an indoor-only case."""
    from cloud2ifc.engine.sim.scanner import BuildingSpec, ScanSpec, realistic_spec
    if kind in ("simple", "framed"):
        return (BuildingSpec(storeys=2, seed=seed, window_frames=kind == "framed"),
                ScanSpec(seed=seed, outside_stations=False))
    spec, scan = realistic_spec(seed)
    return dataclasses.replace(spec, window_frames=True), dataclasses.replace(scan, outside_stations=False)


def simulate_case(kind: str, seed: int, cache: str):
    from cloud2ifc.engine.sim.scanner import simulate
    os.makedirs(cache, exist_ok=True)
    path = os.path.join(cache, f"{_simulator_version()}-{kind}-{seed}.pkl")
    if os.path.exists(path):
        with open(path, "rb") as f:
            return pickle.load(f)
    cloud, truth = simulate(*indoor_case(kind, seed))
    with open(path + ".tmp", "wb") as f:
        pickle.dump((cloud, truth), f)
    os.replace(path + ".tmp", path)
    return cloud, truth


def exterior_errors(building, truth, pairs) -> tuple[list[float], list[float]]:
    """(axis offsets, |thickness errors|) in cm of the matched walls whose truth is exterior."""
    from cloud2ifc.engine.evaluate import _wall_geometry
    shift = np.subtract(building.origin, truth.origin, dtype=np.float64)
    det = {w.id: w for w in building.walls}
    true = {w.id: w for w in truth.walls}
    offsets, thick = [], []
    for d, t in pairs:
        if true[t].is_external:
            offsets.append(_wall_geometry(det[d], true[t], shift)[1] * 100)
            thick.append(abs(det[d].thickness - true[t].thickness) * 100)
    return offsets, thick


def run_case(kind: str, seed: int, cache: str, before: bool = False) -> dict:
    from cloud2ifc.engine.evaluate import evaluate
    from cloud2ifc.engine.params import Params
    from cloud2ifc.engine.pipeline import run
    cloud, truth = simulate_case(kind, seed, cache)
    t0 = time.perf_counter()
    # before: the walls as the walls stage left them (the stages after openings do not move them)
    state = run(cloud, Params(), stop_after="openings" if before else "spaces")
    seconds = time.perf_counter() - t0
    report = evaluate(state.building, truth)
    w = report.walls
    offsets, thick = exterior_errors(state.building, truth, w.pairs)
    measured = state.diagnostics.get("reveals", {}).get("summary", {})
    return dict(kind=kind, seed=seed, wall_f1=w.f1, offset_all=w.axis_offset_median_cm,
                thick_all=w.thickness_error_median_cm,
                offset_ext=float(np.median(offsets)) if offsets else float("nan"),
                thick_ext=float(np.median(thick)) if thick else float("nan"),
                measured=measured.get("measured", 0), borrowed=measured.get("assumed_from_measured", 0),
                default=measured.get("assumed_default", 0),
                openings_f1=report.openings.f1, run_s=seconds,
                reveals_s=state.timings.get("reveals", 0.0))


HEADER = ("kind      seed  walls  axis offset cm   |thickness err| cm  one-sided walls   open  run s  reveals s\n"
          "                 F1   all   exterior   all   exterior      measured/as exterior/default  F1")


def _row(r: dict) -> str:
    return (f"{r['kind']:<9} {r['seed']:>5}  {r['wall_f1']:.2f}  {r['offset_all']:4.1f}  {r['offset_ext']:6.1f}     "
            f"{r['thick_all']:4.1f}  {r['thick_ext']:6.1f}        {r['measured']:>3}/{r['borrowed']}/{r['default']:<3}     "
            f"{r['openings_f1']:.2f}  {r['run_s']:5.1f}  {r['reveals_s']:5.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--simple", default=",".join(map(str, REPORT_SIMPLE)), help="simple building seeds")
    ap.add_argument("--framed", default=",".join(map(str, REPORT_SIMPLE)), help="simple building seeds, windows in frames")
    ap.add_argument("--realistic", default=",".join(map(str, REPORT_REALISTIC)),
                    help="realistic_spec seeds (windows in frames)")
    ap.add_argument("--before", action="store_true", help="score the walls without the reveals stage")
    ap.add_argument("--cache", default=os.path.join(tempfile.gettempdir(), "cloud2ifc-bench-reveals"))
    args = ap.parse_args()
    cases = [(kind, int(s)) for kind in ("simple", "framed", "realistic")
             for s in getattr(args, kind).split(",") if s]
    print(HEADER, flush=True)
    rows = []
    for kind, seed in cases:
        rows.append(run_case(kind, seed, args.cache, args.before))
        print(_row(rows[-1]), flush=True)
    if rows:
        keys = ("offset_all", "offset_ext", "thick_all", "thick_ext", "openings_f1")
        med = {k: float(np.nanmedian([r[k] for r in rows])) for k in keys}
        print("median of cases: " + ", ".join(f"{k} {v:.2f}" for k, v in med.items()))


if __name__ == "__main__":
    main()
