"""Why each wall of a realistic survey was kept or lost: every false wall and every missed true wall,
with the storey-wide selection's decision about the candidates on its line.

    python -m bench.diagnose_walls 7000 8001:raised [--runs DIR]

A case is `seed` (the realistic preset's drawn site) or `seed:site`; each is simulated as
bench_realistic does (its cache), run with default Params, and scored with engine.evaluate. For a
false wall it prints its length, storey, thickness (measured or assumed), the nearest truth wall
(angle, offset, overlap) and the candidates' decisions on its line; for a missed truth wall the
nearest detected wall and the candidates near it (their reason, labels and ray shares), or "no
candidate" when the stage never proposed one there. Then the model-check findings. --runs keeps each
run (building, truth, the walls stage's diagnostics) there as a pickle and reads it back next time
(delete it after changing the engine).
Use it on tuning seeds only (never the lead's held-out ones).
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from bench.bench_realistic import kept_case_run, space_coverage
from cloud2ifc.engine.checks import check_model
from cloud2ifc.engine.evaluate import _wall_geometry, evaluate
from cloud2ifc.engine.model import Wall


def _axis_match(wall_start, wall_end, candidate: dict, max_offset_m: float = 0.3, max_angle_deg: float = 5.0):
    """(angle, offset, overlap) of a selection decision's axis against a wall's, or None when far."""
    a = Wall(id="candidate", start=list(candidate["start"]), end=list(candidate["end"]))
    b = Wall(id="wall", start=list(wall_start), end=list(wall_end))
    angle, offset, overlap = _wall_geometry(a, b, np.zeros(3))
    if angle <= max_angle_deg and offset <= max_offset_m and overlap > 0:
        return angle, offset, overlap
    return None


def _nearest(wall, others, shift):
    """(id, offset, angle, overlap) of the wall of `others` (in z beside `wall`) nearest its axis."""
    best = None
    z0 = wall.base_z + shift[2]
    for o in others:
        if min(z0 + wall.height, o.base_z + o.height) - max(z0, o.base_z) < 0.5 * min(wall.height, o.height):
            continue
        angle, offset, overlap = _wall_geometry(wall, o, shift)
        if angle <= 10 and overlap > 0 and (best is None or offset < best[1]):
            best = (o.id, offset, angle, overlap)
    return best


def _candidates_text(start, end, selection: dict) -> list[str]:
    out = []
    for c in selection.get("candidates", []):
        hit = _axis_match(start, end, c)
        if hit is not None:
            length = float(np.hypot(*np.subtract(c["end"], c["start"])))
            out.append(f"      cand {length:4.1f} m off {hit[1] * 100:4.0f} cm ov {hit[2]:.2f}: {c['reason']} "
                       f"(room/out {c['room_outside']:.2f}, room/room {c['room_room']:.2f}, "
                       f"rays low {c['rays_low']:.2f} top {c['rays_top']:.2f})")
    for c in selection.get("crossed_by_rays", []):
        if _axis_match(start, end, dict(c, reason="")) is not None:
            out.append("      cand crossed by rays low and high: dropped")
    return out


def run_or_load(seed: int, site: str | None, runs: str | None):
    """(building, truth, the walls stage's diagnostics, seconds of the run), kept in `runs`."""
    def whole_run(cloud, truth):
        from cloud2ifc.engine.params import Params
        from cloud2ifc.engine.pipeline import run
        t0 = time.perf_counter()
        state = run(cloud, Params())
        return state.building, truth, state.diagnostics.get("walls", {}), time.perf_counter() - t0
    return kept_case_run(seed, site, runs, whole_run)


def diagnose(seed: int, site: str | None, runs: str | None = None) -> None:
    building, truth, diag, seconds = run_or_load(seed, site, runs)
    report = evaluate(building, truth)
    w = report.walls
    worst, overall = space_coverage(building, truth)
    checks = check_model(building)
    walls = [x for x in building.walls if x.status != "rejected"]
    print(f"== {seed} {site or 'drawn'}: P {w.precision:.2f} R {w.recall:.2f} F1 {w.f1:.2f} "
          f"({w.count_detected}/{w.count_truth}), spaces worst {worst:.2f} all {overall:.2f}, "
          f"findings {len(checks.findings)}/{len(walls)}, run {seconds:.0f} s")
    shift = np.subtract(building.origin, truth.origin, dtype=np.float64)
    by_id = {x.id: x for x in building.walls}
    truth_by_id = {x.id: x for x in truth.walls}
    for wid in w.unmatched_detected:
        d = by_id[wid]
        near = _nearest(d, truth.walls, shift)
        near_text = (f"nearest truth {near[0]} off {near[1] * 100:.0f} cm, {near[2]:.1f} deg, ov {near[3]:.2f}"
                     if near else "no truth wall near")
        assumed = "assumed" if "thickness" in d.assumed else "measured"
        print(f"  FALSE {wid} {d.storey_id} {d.length:.2f} m, t {d.thickness:.2f} ({assumed}), "
              f"ext {d.is_external}: {near_text}")
        for text in _candidates_text(d.start, d.end, diag.get(d.storey_id, {}).get("selection", {})):
            print(text)
    for tid in w.unmatched_truth:
        t = truth_by_id[tid]
        back = Wall(id=tid, start=list(np.asarray(t.start) - shift[:2]), end=list(np.asarray(t.end) - shift[:2]))
        near = _nearest(t, [x for x in walls], -shift)
        storey = next((s.id for s in building.storeys
                       if abs(s.elevation + shift[2] - t.base_z) < 0.5), None)
        near_text = (f"nearest detected {near[0]} off {near[1] * 100:.0f} cm, {near[2]:.1f} deg, ov {near[3]:.2f}"
                     if near else "no detected wall near")
        print(f"  MISSED {tid} {t.length:.2f} m, t {t.thickness:.2f}, z {t.base_z:.2f} (storey {storey}): {near_text}")
        lines = _candidates_text(back.start, back.end, diag.get(storey, {}).get("selection", {})) if storey else []
        for text in lines or ["      no candidate on its line"]:
            print(text)
    for f in checks.findings:
        print(f"  CHECK {f.check}: {f.message}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("cases", nargs="+", help="seed or seed:site")
    ap.add_argument("--runs", help="keep each run here and read it back next time")
    args = ap.parse_args()
    for case in args.cases:
        seed, _, site = case.partition(":")
        diagnose(int(seed), site or None, args.runs)


if __name__ == "__main__":
    main()
