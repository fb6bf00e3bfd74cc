"""Causes, counted over many cases, of what keeps a model from being clean and closed (issue 12):
every false wall, every model-check finding (true: the engine is wrong; false: the check is) and
every storey whose spaces cover less than `--min-cover` of the truth's rooms, each with its cause.

    python -m bench.diagnose_rooms 7000 8001:raised ... [--runs DIR] [--json OUT] [--details]

Cases as in bench.diagnose_walls (the same kept runs with --runs). The causes are decided from the
run and its truth with the rules below, so two engine versions are compared by their counts:
- a false wall: "copy of a found wall" (parallel within 0.6 m of a truth wall that another detected
  wall matched), "geometry off" (on the line of an unmatched truth wall but off its tolerances),
  "outside the building" (its middle outside the truth's rooms grown by 0.5 m) or "junk in a room";
- a finding: true when it names a false wall, or a floor region mostly inside the truth's rooms
  (a true wall outside the slab: "true (slab short of a true wall)", the slab is wrong);
  false when every wall it names is a true wall and the truth model has the same finding there
  (or its floor region lies outside the truth's rooms);
- a truth room (of a storey below the cover) not covered: "labelled outside" (no space over it
  although its walls are all found), "missing wall piece" (one of its walls was not found), "junk
  line cutting it" (a false wall crosses it), "gap at a door" (a space appears once the walls'
  axes are run on 1.2 m), "clipped" (a space covers part of it).
Use it on tuning seeds only (never the lead's held-out ones).
"""
from __future__ import annotations

import collections
import json

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon

from bench.bench_realistic import diagnosis_parser, space_coverage
from bench.diagnose_walls import _axis_match, run_or_load
from cloud2ifc.engine.checks import check_model
from cloud2ifc.engine.evaluate import _wall_geometry, evaluate
from cloud2ifc.engine.model import Wall
from cloud2ifc.engine.stages.spaces import room_polygons


def _shifted(wall: Wall, shift) -> Wall:
    return Wall(id=wall.id, storey_id=wall.storey_id, start=list(np.asarray(wall.start) + shift[:2]),
                end=list(np.asarray(wall.end) + shift[:2]), thickness=wall.thickness,
                base_z=wall.base_z + shift[2], height=wall.height)


def _truth_storey(truth, z: float):
    return min(truth.storeys, key=lambda s: abs(s.elevation - z))


def _truth_rooms(truth, storey_id: str):
    return [Polygon(s.outline) for s in truth.spaces_of(storey_id) if len(s.outline) >= 3]


def false_wall_cause(wall: Wall, truth, matched_truth: set[str]) -> str:
    """Why a detected wall (shifted into the truth's frame) matched no truth wall."""
    for t in truth.walls:
        if abs(t.base_z - wall.base_z) > 0.5:
            continue
        angle, offset, overlap = _wall_geometry(wall, t, np.zeros(3))
        if angle <= 5 and offset <= 0.6 and overlap > 0:
            return "copy of a found wall" if t.id in matched_truth else "geometry off"
    storey = _truth_storey(truth, wall.base_z)
    rooms = shapely.union_all(_truth_rooms(truth, storey.id)).buffer(0.5)
    middle = shapely.Point(0.5 * (np.asarray(wall.start) + np.asarray(wall.end)))
    return "junk in a room" if rooms.contains(middle) else "outside the building"


def finding_truth(finding, building, truth, shift, false_ids: set[str], matched: dict[str, str],
                  truth_findings: set[tuple]) -> str:
    """'true' (the engine is wrong) or 'false' (the check flags a right model) for one finding."""
    if finding.check == "uncovered_floor":
        storey = building.storey(finding.element_ids[0])
        rooms = shapely.union_all(_truth_rooms(truth, _truth_storey(truth, storey.elevation + shift[2]).id))
        x, y = (float(v) for v in finding.message.split("around (")[1].split(")")[0].split(","))
        return "true" if rooms.buffer(-0.1).contains(shapely.Point(x + shift[0], y + shift[1])) else "false"
    if finding.check == "overlapping_openings":
        return "true"
    if any(e in false_ids for e in finding.element_ids):
        return "true"
    if finding.check == "walls_outside_slab":
        return "true (slab short of a true wall)"
    key = (finding.check, tuple(sorted(matched.get(e, e) for e in finding.element_ids)))
    return "false" if key in truth_findings else "true"


def missing_wall_cause(truth_wall, building, shift, diag: dict) -> str:
    """Why a truth wall was not found: the selection dropped the candidate on its line (with the
    reason given), or the stage never proposed one."""
    storey = next((s.id for s in building.storeys if abs(s.elevation + shift[2] - truth_wall.base_z) < 0.5), None)
    start, end = np.asarray(truth_wall.start) - shift[:2], np.asarray(truth_wall.end) - shift[:2]
    reasons = [c["reason"] for c in diag.get(storey, {}).get("selection", {}).get("candidates", [])
               if _axis_match(start, end, c) is not None]
    dropped = [r.split(":")[1].split("(")[0].strip() for r in reasons if r.startswith("dropped")]
    if reasons and len(dropped) == len(reasons):
        return f"missing wall piece, candidate dropped ({dropped[0]})"
    return "missing wall piece, kept but cut short or merged away" if reasons else "missing wall piece, no candidate"


def room_shortfall_causes(building, truth, shift, storey, false_walls: list[Wall], matched_truth: set[str],
                          min_cover: float, diag: dict, gap_m: float = 1.2) -> list[tuple[str, float, str]]:
    """(cause, m2 not covered, the truth wall it misses: id, ends and length, or "") for every truth
    room of `storey` (truth) covered below `min_cover`."""
    det_storeys = [s for s in building.storeys if abs(s.elevation + shift[2] - storey.elevation) <= 0.5]
    spaces = [Polygon(np.asarray(s.outline) + shift[:2]).buffer(0) for s in building.spaces
              if s.status != "rejected" and len(s.outline) >= 3 and any(s.storey_id == d.id for d in det_storeys)]
    covered = shapely.union_all(spaces) if spaces else Polygon()
    walls = [_shifted(w, shift) for w in building.walls
             if w.status != "rejected" and any(w.storey_id == d.id for d in det_storeys)]
    closed = shapely.union_all(room_polygons(walls, axis_extension_m=gap_m)) if walls else Polygon()
    truth_walls = [t for t in truth.walls if abs(t.base_z - storey.elevation) < 0.5]
    out = []
    for room in _truth_rooms(truth, storey.id):
        missing = room.difference(covered)
        if missing.area <= (1 - min_cover) * room.area:
            continue
        around = [t for t in truth_walls if LineString([t.start, t.end]).distance(room) < 0.3
                  and LineString([t.start, t.end]).intersection(room.buffer(0.3)).length > 0.5]
        missed = next((t for t in around if t.id not in matched_truth), None)
        if any(f.storey_id in {d.id for d in det_storeys}
               and LineString([f.start, f.end]).intersection(room.buffer(-0.3)).length > 0.5 for f in false_walls):
            cause = "junk line cutting it"
        elif missed is not None:
            cause = missing_wall_cause(missed, building, shift, diag)
        elif room.intersection(covered).area > 0.05 * room.area:
            cause = "clipped"
        elif missing.difference(closed).area < 0.5 * missing.area:
            cause = "gap at a door"
        else:
            cause = "labelled outside"
        wall = "" if missed is None else (f"truth wall {missed.id} ({missed.start[0]:.1f}, {missed.start[1]:.1f})-"
                                          f"({missed.end[0]:.1f}, {missed.end[1]:.1f}) {missed.length:.1f} m")
        out.append((cause, float(missing.area), wall))
    return out


def diagnose_case(seed: int, site: str | None, runs: str | None, min_cover: float, details: bool) -> dict:
    building, truth, diag, seconds, _ = run_or_load(seed, site, runs)
    report = evaluate(building, truth)
    w = report.walls
    worst, overall = space_coverage(building, truth)
    shift = np.subtract(building.origin, truth.origin, dtype=np.float64)
    checks = check_model(building)
    matched = dict(w.pairs)
    matched_truth = set(matched.values())
    false_ids = set(w.unmatched_detected)
    by_id = {x.id: x for x in building.walls}
    false_walls = [_shifted(by_id[i], shift) for i in w.unmatched_detected]
    wall_causes = [false_wall_cause(f, truth, matched_truth) for f in false_walls]
    truth_findings = {(f.check, tuple(sorted(f.element_ids))) for f in check_model(truth).findings}
    finding_kinds = [(f.check, finding_truth(f, building, truth, shift, false_ids, matched, truth_findings))
                     for f in checks.findings]
    rooms = []
    for storey in truth.storeys:
        for cause, area, wall in room_shortfall_causes(building, truth, shift, storey,
                                                       false_walls, matched_truth, min_cover,
                                                       diag):
            rooms.append((storey.id, cause, area, wall))
    active = [x for x in building.walls if x.status != "rejected"]
    case = dict(case=f"{seed}:{site or 'drawn'}", p=w.precision, r=w.recall, f1=w.f1, walls=len(active),
                findings=len(checks.findings), spaces_worst=worst, spaces_all=overall, seconds=seconds,
                false_walls=wall_causes, findings_kinds=finding_kinds, rooms=rooms)
    print(f"{case['case']:<18} P {w.precision:.2f} R {w.recall:.2f} F1 {w.f1:.2f} findings "
          f"{len(checks.findings):>2}/{len(active):<3} spaces worst {worst:.2f} all {overall:.2f} {seconds:5.0f} s",
          flush=True)
    if details:
        for wid, cause in zip(w.unmatched_detected, wall_causes):
            print(f"    false wall {wid} {by_id[wid].length:.2f} m: {cause}")
        for f, (_, kind) in zip(checks.findings, finding_kinds):
            print(f"    {kind} finding: {f.message}")
        for storey_id, cause, area, wall in rooms:
            print(f"    room of {storey_id}: {area:.1f} m2 not covered: {cause}{'; ' + wall if wall else ''}")
    return case


def main() -> None:
    ap = diagnosis_parser(__doc__)
    ap.add_argument("--runs", help="keep each run here and read it back next time")
    ap.add_argument("--json", help="write the per-case causes here")
    ap.add_argument("--min-cover", type=float, default=0.95, help="a storey's room covered below this is counted")
    ap.add_argument("--details", action="store_true", help="print every false wall, finding and room")
    args = ap.parse_args()
    cases = []
    for seed, site in args.cases:
        cases.append(diagnose_case(seed, site, args.runs, args.min_cover, args.details))
    walls = collections.Counter(c for case in cases for c in case["false_walls"])
    kinds = collections.Counter(f"{kind} {check}" for case in cases for check, kind in case["findings_kinds"])
    rooms = collections.Counter(cause for case in cases for _, cause, _, _ in case["rooms"])
    area = collections.defaultdict(float)
    for case in cases:
        for _, cause, a, _ in case["rooms"]:
            area[cause] += a
    n = len(cases)
    print(f"mean of {n}: P {np.mean([c['p'] for c in cases]):.3f} R {np.mean([c['r'] for c in cases]):.3f} "
          f"F1 {np.mean([c['f1'] for c in cases]):.3f}; findings {sum(c['findings'] for c in cases)}/"
          f"{sum(c['walls'] for c in cases)}; spaces worst {np.mean([c['spaces_worst'] for c in cases]):.3f} "
          f"(>= {args.min_cover} on {sum(c['spaces_worst'] >= args.min_cover for c in cases)}/{n})")
    print("false walls:", dict(walls.most_common()))
    print("findings:", dict(kinds.most_common()))
    print("rooms short:", {k: f"{v} ({area[k]:.0f} m2)" for k, v in rooms.most_common()})
    if args.json:
        with open(args.json, "w") as f:
            json.dump(cases, f, indent=1)


if __name__ == "__main__":
    main()
