"""Why each wall of a realistic survey was kept or lost: every false wall and every missed true wall,
with the storey-wide selection's decision about the candidates on its line.

    python -m bench.diagnose_walls 7000 8001:raised [--runs DIR] [--scanner handheld]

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

import time

import numpy as np

from bench.bench_realistic import diagnosis_parser, kept_case_run, space_coverage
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


def face_points(cloud, truth, band_m: tuple[float, float] = (0.5, 0.3), near_m: float = 0.08,
                bin_m: float = 0.1) -> dict[str, dict]:
    """Per truth wall, what the scan holds on each of its two faces in the wall band (from
    `band_m[0]` above its base to `band_m[1]` under its top, within `near_m` of the face): points
    per metre and the share of `bin_m` bins along it holding any, of the better face."""
    shift = np.subtract(truth.origin, cloud.origin, dtype=np.float64)
    xyz = cloud.xyz
    out = {}
    for t in truth.walls:
        z0, z1 = t.base_z + shift[2] + band_m[0], t.base_z + shift[2] + t.height - band_m[1]
        start = np.asarray(t.start, np.float64) + shift[:2]
        box_lo = np.minimum(start, start + t.direction * t.length) - t.thickness - near_m
        box_hi = np.maximum(start, start + t.direction * t.length) + t.thickness + near_m
        near = np.flatnonzero((xyz[:, 2] >= z0) & (xyz[:, 2] <= z1) & (xyz[:, 0] >= box_lo[0])
                              & (xyz[:, 0] <= box_hi[0]) & (xyz[:, 1] >= box_lo[1]) & (xyz[:, 1] <= box_hi[1]))
        rel = xyz[near, :2].astype(np.float64) - start
        u, v = rel @ t.direction, rel @ t.normal
        best = (0.0, 0.0)
        for side in (-0.5, 0.5):
            on = (u >= 0) & (u <= t.length) & (np.abs(v - side * t.thickness) <= near_m)
            bins = np.bincount((u[on] / bin_m).astype(np.int64), minlength=int(t.length / bin_m) + 1)
            best = max(best, (on.sum() / max(t.length, 1e-6), float((bins > 0).mean())))
        out[t.id] = {"points_per_m": best[0], "covered": best[1]}
    return out


def run_or_load(seed: int, site: str | None, runs: str | None, scanner: str = "tls"):
    """(building, truth, the walls stage's diagnostics, seconds of the run, `face_points` of the
    truth walls), kept in `runs`."""
    def whole_run(cloud, truth):
        from cloud2ifc.engine.params import Params
        from cloud2ifc.engine.pipeline import run
        t0 = time.perf_counter()
        state = run(cloud, Params())
        return (state.building, truth, state.diagnostics.get("walls", {}), time.perf_counter() - t0,
                face_points(cloud, truth))
    return kept_case_run(seed, site, runs, whole_run, scanner)


def _angle_to_families(t, families_deg) -> float:
    """Smallest angle (deg) between a truth wall's direction and the storey's families."""
    angle = np.degrees(np.arctan2(t.direction[1], t.direction[0]))
    return min((abs((angle - f + 90.0) % 180.0 - 90.0) for f in families_deg), default=180.0)


def miss_cause(t, back: Wall, on_its_line: list[tuple[float, float]], diag_storey: dict, seen: dict,
               min_points_per_m: float = 20.0, family_tolerance_deg: float = 3.0) -> str:
    """Why truth wall `t` (`back`: its axis in the run's frame) was missed: a wall on its line
    (`on_its_line`: (axis offset m, share of t's length it covers) of the detected walls within 5
    deg and 0.3 m) cut short, offset or merged; a candidate the selection dropped; faces found but lost before the
    selection (pairing, merging); or no face: direction in no family, too few band points on its
    faces, or points there but no face extracted (pieces below the minimum length, height cover)."""
    on_line = [(offset, overlap) for offset, overlap in on_its_line]
    if on_line:
        if max(overlap for _, overlap in on_line) < 0.5:
            return "cut short (a wall on its line covers under half of it)"
        return ("placed off its line" if min(offset for offset, _ in on_line) > 0.15
                else "merged with another wall (matched to another truth wall)")
    if not diag_storey:
        return "its storey not found"
    selection = diag_storey.get("selection", {})
    reasons = [c["reason"] for c in selection.get("candidates", [])
               if _axis_match(back.start, back.end, c) is not None]
    if any(_axis_match(back.start, back.end, dict(c, reason="")) is not None
           for c in selection.get("crossed_by_rays", [])):
        reasons.append("dropped: crossed by rays")
    if reasons:
        return "candidate " + ("kept but lost after" if all(not r.startswith("dropped") for r in reasons)
                               else "dropped by the selection")
    if any(_axis_match(back.start, back.end, f) is not None for f in diag_storey.get("faces", [])):
        return "no candidate: faces found, lost in pairing or merging"
    if _angle_to_families(t, diag_storey.get("families_deg", [])) > family_tolerance_deg:
        return "no candidate: direction not in a family"
    if seen["points_per_m"] < min_points_per_m:
        return "no candidate: too few points in the band"
    return "no candidate: points there but no face (pieces below the minimum length, height cover)"


def diagnose(seed: int, site: str | None, runs: str | None = None, scanner: str = "tls") -> dict[str, int]:
    """Print every false and missed wall of one case (scanned by `scanner`); returns the count of
    missed walls per cause."""
    building, truth, diag, seconds, seen = run_or_load(seed, site, runs, scanner)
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
        assumed = ("assumed" if "thickness" in d.assumed else "measured") + \
            (", position assumed: a free-space wall" if "position" in d.assumed else "")
        print(f"  FALSE {wid} {d.storey_id} {d.length:.2f} m, t {d.thickness:.2f} ({assumed}), "
              f"ext {d.is_external}: {near_text}")
        for text in _candidates_text(d.start, d.end, diag.get(d.storey_id, {}).get("selection", {})):
            print(text)
    causes: dict[str, int] = {}
    for tid in w.unmatched_truth:
        t = truth_by_id[tid]
        back = Wall(id=tid, start=list(np.asarray(t.start) - shift[:2]), end=list(np.asarray(t.end) - shift[:2]))
        near = _nearest(t, [x for x in walls], -shift)
        storey = next((s.id for s in building.storeys
                       if abs(s.elevation + shift[2] - t.base_z) < 0.5), None)
        near_text = (f"nearest detected {near[0]} off {near[1] * 100:.0f} cm, {near[2]:.1f} deg, ov {near[3]:.2f}"
                     if near else "no detected wall near")
        print(f"  MISSED {tid} {t.length:.2f} m, t {t.thickness:.2f}, z {t.base_z:.2f} (storey {storey}): {near_text}")
        on_line = [g[1:] for g in (_wall_geometry(x, back, np.zeros(3)) for x in walls if x.storey_id == storey)
                   if g[0] <= 5.0 and g[1] <= 0.3 and g[2] > 0]
        cause = miss_cause(t, back, on_line, diag.get(storey, {}), seen[tid])
        causes[cause] = causes.get(cause, 0) + 1
        print(f"      cause: {cause} (band points on its better face {seen[tid]['points_per_m']:.0f}/m, "
              f"{100 * seen[tid]['covered']:.0f} % of it)")
        lines = _candidates_text(back.start, back.end, diag.get(storey, {}).get("selection", {})) if storey else []
        for text in lines or ["      no candidate on its line"]:
            print(text)
    for f in checks.findings:
        print(f"  CHECK {f.check}: {f.message}")
    return causes


def main() -> None:
    ap = diagnosis_parser(__doc__)
    ap.add_argument("--runs", help="keep each run here and read it back next time")
    args = ap.parse_args()
    total: dict[str, int] = {}
    for seed, site in args.cases:
        for cause, n in diagnose(seed, site, args.runs, args.scanner).items():
            total[cause] = total.get(cause, 0) + n
    print("== missed walls by cause, all cases:")
    for cause, n in sorted(total.items(), key=lambda item: -item[1]):
        print(f"  {n:3d}  {cause}")


if __name__ == "__main__":
    main()
