"""How clean and closed the model is: walls P/R, spaces and model-check findings per building.

    python -m bench.bench_clean_model [--kinds realistic "closed doors"] [--seeds 5 6 7]
                                      [--surveys 7000 7001] [--sites level raised] [--real] [--before]

For each simulated building (engine.sim.scanner: `kind` and seed, or a realistic survey of
`realistic_spec(seed)` as bench_realistic simulates it, without its far points) it prints the wall
precision and recall, the walls found and true, the spaces found and true, and the model-check
findings (no truth needed) as a share of the walls; --real adds the real office scans
(../shared/data/real: walls, spaces and findings only, they have no truth). --before runs without
the storey-wide wall selection (walls.select_by_rooms false). Use seeds you did not tune on.
"""
from __future__ import annotations

import argparse
import functools
import time
from pathlib import Path

from cloud2ifc.engine.checks import check_model
from cloud2ifc.engine.evaluate import evaluate
from cloud2ifc.engine.params import Params
from cloud2ifc.engine.pipeline import run
from cloud2ifc.engine.sim import scanner

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"
KINDS = {"simple": scanner.simple_building, "realistic": scanner.realistic_building,
         "closed doors": functools.partial(scanner.realistic_building, closed_door_fraction=0.5)}


def _cm(value) -> str:
    return "n/a" if value is None else f"{value:.1f} cm"


def line(name: str, state, seconds: float, truth=None) -> str:
    b = state.building
    walls = [w for w in b.walls if w.status != "rejected"]
    checks = check_model(b)
    counts = ", ".join(f"{k} {v}" for k, v in checks.counts.items() if v)
    share = len(checks.findings) / max(len(walls), 1)
    text = f"{name:18s} walls {len(walls):3d}"
    if truth is not None:
        report = evaluate(b, truth)
        w, s = report.walls, report.spaces
        text += (f"/{w.count_truth:3d} P {w.precision:.3f} R {w.recall:.3f}  spaces {len(b.spaces)}/{s.count_truth}"
                 f" R {s.recall:.2f}  thick {_cm(w.thickness_error_median_cm)} offset {_cm(w.axis_offset_median_cm)}")
    else:
        text += f"  spaces {len(b.spaces)}"
    return text + f"  findings {len(checks.findings)} ({100 * share:.1f} %) {counts}  {seconds:.0f} s"


def _survey(seed: int, site: str | None = None):
    """(cloud, truth) of bench_realistic's case `seed` (`site`, or the one it draws), simulated once
    and cached where bench_realistic keeps it."""
    import tempfile
    from bench.bench_realistic import simulate_case
    cloud, truth, _ = simulate_case(seed, site, 2, False, f"{tempfile.gettempdir()}/cloud2ifc-bench-realistic")
    return cloud, truth


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kinds", nargs="*", default=["realistic", "closed doors"], choices=sorted(KINDS))
    parser.add_argument("--seeds", nargs="*", type=int, default=[5, 6, 7])
    parser.add_argument("--surveys", nargs="*", type=int, default=[], help="realistic_spec seeds (7000 + k are unseen)")
    parser.add_argument("--sites", nargs="*", default=[], help="bench_realistic's site cases (seed 8000 + k for SITES[k])")
    parser.add_argument("--real", action="store_true", help="also the real scans in ../shared/data/real")
    parser.add_argument("--before", action="store_true", help="without the storey-wide selection")
    args = parser.parse_args()
    params = Params()
    params.walls.select_by_rooms = not args.before
    cases = [(f"{kind} {seed}", functools.partial(KINDS[kind], seed)) for kind in args.kinds for seed in args.seeds]
    cases += [(f"survey {seed}", functools.partial(_survey, seed)) for seed in args.surveys]
    cases += [(f"{site} {8000 + scanner.SITES.index(site)}", functools.partial(_survey, 8000 + scanner.SITES.index(site), site))
              for site in args.sites]
    for name, make in cases:
        cloud, truth = make()
        started = time.perf_counter()
        state = run(cloud, params)
        print(line(name, state, time.perf_counter() - started, truth), flush=True)
    if args.real:
        for path in sorted(REAL.glob("*.pcd")):
            started = time.perf_counter()
            state = run(str(path), params)
            print(line(path.name, state, time.perf_counter() - started), flush=True)


if __name__ == "__main__":
    main()
