"""Baseline on realistic simulated surveys: unseen seeds of the realistic preset and of every site.

    python bench/bench_realistic.py                  # 4 realistic seeds + one seed per site (SITES)
    python bench/bench_realistic.py --seeds 8 --sites ""   # 8 realistic seeds, no site variants
    python bench/bench_realistic.py --without-far-points   # stray and glitch points left out
    python bench/bench_realistic.py --seeds 0 --first-site-seed 9000 --sites "split level,basement"
    python bench/bench_realistic.py --scanner handheld      # the same buildings walked with a SLAM scanner

Every case is `realistic_spec(seed, storeys, site)` (engine/sim/scanner.py): clutter at any angle,
open and closed doors, outdoor objects, a neighbour's facade (some seeds), raised outside stations,
registration errors, mixed pixels, range-dependent noise and loss, coarse stations, far stray points
and glitch points at the survey zero. The seeds (7000 + k for the preset's own site draw, 8000 + k
for the site variants) were never used to tune anything: keep it so, pick new ones if you tune.
Each case runs in its own process under a memory limit (--memory-gb, RLIMIT_AS), simulated once and
cached in --cache (keyed by the simulator's source), then `pipeline.run` with default Params, scored
with engine.evaluate. A case that fails (a MemoryError from the far points, a crash) is reported and,
unless --no-retry, run again without its stray and glitch points (marked "far removed").
Prints per case: storeys found/true (and detected), wall precision/recall/F1, openings F1, spaces
coverage of the truth's room area (worst storey and all), seconds to simulate and to run, peak MB.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import pickle
import resource
import subprocess
import sys
import tempfile
import time


def _simulator_version(scanner: str = "tls") -> str:
    """The hash of the simulator's source: scanner.py, and scanners.py for the other scanner models."""
    from cloud2ifc.engine.sim import scanner as tls, scanners
    files = [tls.__file__] + ([] if scanner == "tls" else [scanners.__file__])
    return hashlib.sha1(b"".join(open(f, "rb").read() for f in files)).hexdigest()[:12]


def simulate_case(seed: int, site: str | None, storeys: int, far_points: bool, cache: str, scanner: str = "tls"):
    """(cloud, truth, seconds it took to simulate) of one case, simulated once and then cached.
    The stray and glitch points are the cloud's last rows (drawn apart from everything else), so
    the case without them is the same simulation with those rows left out. `scanner`: one of
    engine.sim.scanners.SCANNERS (the others record no stray or glitch points)."""
    from cloud2ifc.engine.sim.scanners import simulate_survey, survey_spec
    spec, scan = survey_spec(seed, storeys=storeys, site=site, scanner=scanner)
    os.makedirs(cache, exist_ok=True)
    model = "" if scanner == "tls" else f"-{scanner.replace(' ', '_')}"
    path = os.path.join(cache, f"{_simulator_version(scanner)}-{seed}-{site or 'drawn'}-{storeys}{model}.pkl")
    timing = path + ".seconds"
    if os.path.exists(path):
        with open(path, "rb") as f:
            cloud, truth = pickle.load(f)
    else:
        t0 = time.perf_counter()
        cloud, truth = simulate_survey(spec, scan)
        with open(timing, "w") as f:
            f.write(f"{time.perf_counter() - t0:.1f}")
        with open(path + ".tmp", "wb") as f:
            pickle.dump((cloud, truth), f)
        os.replace(path + ".tmp", path)
    seconds = float(open(timing).read()) if os.path.exists(timing) else float("nan")
    if not far_points and scanner == "tls":
        cloud = cloud.subset(slice(0, len(cloud) - scan.stray_points - scan.origin_glitch_points))
    return cloud, truth, seconds


def kept_case_run(seed: int, site: str | None, folder: str | None, make, scanner: str = "tls"):
    """`make(cloud, truth)` of one case simulated as this bench does (2 storeys, far points, the
    default cache, the scanner model `scanner`), pickled in `folder` when one is given and read back
    from there next time (the diagnosis tools re-read a run instead of repeating it; delete the
    folder after an engine change)."""
    model = "" if scanner == "tls" else f"-{scanner.replace(' ', '_')}"
    path = os.path.join(folder, f"{seed}-{site or 'drawn'}{model}.pkl") if folder else None
    if path and os.path.exists(path):
        with open(path, "rb") as f:
            return pickle.load(f)
    cloud, truth, _ = simulate_case(seed, site, 2, True, os.path.join("/tmp", "cloud2ifc-bench-realistic"), scanner)
    out = make(cloud, truth)
    if path:
        os.makedirs(folder, exist_ok=True)
        with open(path + ".tmp", "wb") as f:
            pickle.dump(out, f)
        os.replace(path + ".tmp", path)
    return out


def diagnosis_parser(doc: str) -> argparse.ArgumentParser:
    """The command line of a diagnosis tool (bench/diagnose_*.py): `doc` as its help, its cases
    (each `seed` or `seed:site`, read as (seed, site or None) by `parse_case`) as the arguments."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("cases", nargs="+", type=parse_case, help="seed or seed:site")
    ap.add_argument("--scanner", default="tls", help="scanner model (engine.sim.scanners.SCANNERS)")
    return ap


def parse_case(text: str) -> tuple[int, str | None]:
    """(seed, site or None for the seed's drawn site) of a case written `seed` or `seed:site`."""
    seed, _, site = text.partition(":")
    return int(seed), site or None


def space_coverage(detected, truth, storey_max_elevation_m: float = 0.5) -> tuple[float, float]:
    """(worst storey, whole building) share of the truth rooms' plan area covered by detected spaces
    of a storey within storey_max_elevation_m of the truth storey's elevation."""
    import numpy as np
    from shapely.geometry import Polygon
    from shapely.ops import unary_union
    shift = np.subtract(detected.origin, truth.origin, dtype=np.float64)
    covered_total, area_total, worst = 0.0, 0.0, 1.0
    for storey in truth.storeys:
        rooms = unary_union([Polygon(s.outline) for s in truth.spaces_of(storey.id)])
        if rooms.area <= 0:
            continue
        found = [Polygon(np.asarray(s.outline) + shift[:2]).buffer(0) for s in detected.spaces
                 if len(s.outline) >= 3 and s.status != "rejected"
                 and abs(detected.storey(s.storey_id).elevation + shift[2] - storey.elevation)
                 <= storey_max_elevation_m]
        covered = rooms.intersection(unary_union(found)).area if found else 0.0
        worst = min(worst, covered / rooms.area)
        covered_total += covered
        area_total += rooms.area
    return worst, covered_total / max(area_total, 1e-12)


def params_with(settings: list[str]):
    """Default Params with `settings` ("group.name=value", the value read as the default's type) applied."""
    from cloud2ifc.engine.params import Params
    params = Params()
    for setting in settings:
        key, _, value = setting.partition("=")
        group, _, name = key.partition(".")
        default = getattr(getattr(params, group), name)
        typed = value.lower() in ("1", "true", "on", "yes") if isinstance(default, bool) else type(default)(value)
        setattr(getattr(params, group), name, typed)
    return params


def run_case(seed: int, site: str | None, storeys: int, far_points: bool, cache: str,
             settings: list[str] = (), scanner: str = "tls") -> dict:
    """Simulate, run and score one case; returns the figures as a dict."""
    from cloud2ifc.engine.checks import check_model
    from cloud2ifc.engine.evaluate import evaluate
    from cloud2ifc.engine.pipeline import run
    cloud, truth, sim_s = simulate_case(seed, site, storeys, far_points, cache, scanner)
    t0 = time.perf_counter()
    state = run(cloud, params_with(list(settings)))
    run_s = time.perf_counter() - t0
    report = evaluate(state.building, truth)
    worst, overall = space_coverage(state.building, truth)
    st, w, o = report.storeys, report.walls, report.openings
    return dict(seed=seed, site=site or _drawn_site(seed, storeys), scanner=scanner, far_points=far_points,
                points=len(cloud),
                storeys_matched=st.matched, storeys_true=st.count_truth, storeys_detected=st.count_detected,
                wall_p=w.precision, wall_r=w.recall, wall_f1=w.f1, walls_detected=w.count_detected,
                walls_true=w.count_truth, openings_f1=o.f1, spaces_worst=worst, spaces_all=overall,
                check_findings=len(check_model(state.building).findings),
                sim_s=sim_s, run_s=run_s, peak_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                warnings=list(state.building.warnings))


def _drawn_site(seed: int, storeys: int) -> str:
    """The site realistic_spec draws for `seed` (its terrain options, read back from the spec)."""
    from cloud2ifc.engine.sim.scanner import realistic_spec
    spec, _ = realistic_spec(seed, storeys=storeys)
    if spec.basement:
        return "basement"
    if spec.split_level:
        return "split level"
    if spec.terrain_slope_pct:
        return "sloping"
    return {-0.8: "raised", 1.25: "sunken"}.get(spec.terrain_drop_m, "level")


def _child(args) -> None:
    limit = int(args.memory_gb * 2 ** 30)
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    site = args.site or None
    print(json.dumps(run_case(args.seed, site, args.storeys, not args.without_far_points, args.cache, args.param,
                              args.scanner)))


def _row(r: dict) -> str:
    far = "" if r["far_points"] else " (far removed)"
    return (f"{r['seed']:>5} {r['site'] + far:<26} {r['points'] / 1e6:5.2f}M  "
            f"{r['storeys_matched']}/{r['storeys_true']} ({r['storeys_detected']:>2})  "
            f"{r['wall_p']:.2f} {r['wall_r']:.2f} {r['wall_f1']:.2f} ({r['walls_detected']:>3}/{r['walls_true']:>3})  "
            f"{r['openings_f1']:.2f}   {r['spaces_worst']:.2f} {r['spaces_all']:.2f} {r.get('check_findings', -1):>4}  "
            f"{r['sim_s']:6.1f} {r['run_s']:6.1f} {r['peak_mb']:6.0f}")


HEADER = (" seed site                       points  storeys      walls P    R   F1 (det/true)  open  spaces   checks"
          "   sim s  run s peakMB\n"
          "                                         ok/true (det)                             F1   worst all")


def main() -> None:
    from cloud2ifc.engine.sim.scanner import OPT_IN_SITES, SITES
    from cloud2ifc.engine.sim.scanners import SCANNERS
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=4, help="realistic preset seeds (their site drawn), 7000 + k")
    ap.add_argument("--sites", default=",".join(SITES), help="comma-separated sites, one seed (8000 + k) each")
    ap.add_argument("--first-seed", type=int, default=7000, help="seed of the first realistic preset case")
    ap.add_argument("--first-site-seed", type=int, default=8000, help="seed of the first site case")
    ap.add_argument("--storeys", type=int, default=2)
    ap.add_argument("--without-far-points", action="store_true", help="leave out stray and glitch points")
    ap.add_argument("--no-retry", action="store_true", help="do not re-run a failed case without far points")
    ap.add_argument("--memory-gb", type=float, default=8.0, help="address-space limit of each case's process")
    ap.add_argument("--timeout-s", type=float, default=1800.0)
    ap.add_argument("--cache", default=os.path.join(tempfile.gettempdir(), "cloud2ifc-bench-realistic"))
    ap.add_argument("--json", help="write every case's figures to this file")
    ap.add_argument("--param", action="append", default=[], metavar="GROUP.NAME=VALUE",
                    help="a parameter other than its default (repeatable), e.g. walls.select_by_rooms=off")
    ap.add_argument("--scanner", default="tls", choices=SCANNERS,
                    help="the scanner model that surveys every case (engine.sim.scanners)")
    ap.add_argument("--case", type=int, help=argparse.SUPPRESS)   # child process: this seed
    ap.add_argument("--site", default="", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.case is not None:
        args.seed = args.case
        _child(args)
        return
    sites = [s for s in args.sites.split(",") if s]
    unknown = [s for s in sites if s not in SITES + OPT_IN_SITES]
    if unknown:
        ap.error(f"unknown sites {unknown}; sites are {', '.join(SITES + OPT_IN_SITES)}")
    cases = [(args.first_seed + k, "") for k in range(args.seeds)] + \
        [(args.first_site_seed + k, s) for k, s in enumerate(sites)]
    print(HEADER, flush=True)
    rows = []
    for seed, site in cases:
        far = not args.without_far_points
        for attempt in (far, False) if far and not args.no_retry else (far,):
            cmd = [sys.executable, os.path.abspath(__file__), "--case", str(seed), "--site", site,
                   "--storeys", str(args.storeys), "--memory-gb", str(args.memory_gb), "--cache", args.cache,
                   "--scanner", args.scanner]
            cmd += [f"--param={setting}" for setting in args.param]
            if not attempt:
                cmd.append("--without-far-points")
            try:
                done = subprocess.run(cmd, capture_output=True, text=True, timeout=args.timeout_s)
                failure = None if done.returncode == 0 else (done.stderr.strip().splitlines() or ["?"])[-1]
            except subprocess.TimeoutExpired:
                failure = f"timed out after {args.timeout_s:.0f} s"
            if failure is None:
                rows.append(json.loads(done.stdout.strip().splitlines()[-1]))
                print(_row(rows[-1]), flush=True)
                break
            print(f"{seed:>5} {site or 'drawn':<26} FAILED{'' if attempt else ' (far removed)'}: {failure}",
                  flush=True)
    if rows:
        import numpy as np
        mean = {k: float(np.mean([r[k] for r in rows])) for k in ("wall_p", "wall_r", "wall_f1", "openings_f1",
                                                                 "spaces_worst", "spaces_all", "run_s")}
        exact = sum(r["storeys_matched"] == r["storeys_true"] == r["storeys_detected"] for r in rows)
        print(f"mean of {len(rows)} cases: walls P {mean['wall_p']:.2f} R {mean['wall_r']:.2f} "
              f"F1 {mean['wall_f1']:.2f}; "
              f"openings F1 {mean['openings_f1']:.2f}; spaces worst {mean['spaces_worst']:.2f} all "
              f"{mean['spaces_all']:.2f}; storeys exact in {exact}/{len(rows)}; run {mean['run_s']:.0f} s")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
