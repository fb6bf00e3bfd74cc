"""Why each opening of a realistic survey was missed or found falsely: every missed true opening and
every false detected one, with its cause.

    python -m bench.diagnose_openings 7000 8001:raised [--states DIR] [--json FILE]

A case is `seed` (the realistic preset's drawn site) or `seed:site`; each is simulated as
bench_realistic does (its cache) and run with default Params up to the elevation stage; that state is
kept in --states (delete it after changing a stage before `openings`), so a second run redoes only
the openings, reveals and spaces stages with the code as it is now. Openings are scored with
engine.evaluate (host walls matched, centres within 0.3 m). Causes of a missed opening: its wall was
not found; the wall found is cut short so the opening lies outside it; a detected opening of the
same wall nearby but too far off (sizes off, two merged, one split); a candidate the stage rejected
(with the stage's reason); no candidate at all (with what the faces and the fronts show there). A
false opening: on a false wall; near a true one but too far off; or nothing there.
Use it on tuning seeds only (never the lead's held-out ones).
"""
from __future__ import annotations

import json
import time

import numpy as np

from bench.bench_realistic import diagnosis_parser, kept_case_run
from cloud2ifc.engine.evaluate import evaluate, matched_walls
from cloud2ifc.engine.params import Params


def state_to_openings(seed: int, site: str | None, states: str | None):
    """(state after the elevation stage, truth), run once and kept in `states`."""
    def to_elevation(cloud, truth):
        from cloud2ifc.engine.pipeline import run
        state = run(cloud, Params(), stop_after="elevation")
        state.products.pop("cloud", None)       # the raw cloud: later stages read the preprocessed points
        state.given_cloud = None
        return state, truth
    return kept_case_run(seed, site, states, to_elevation)


def _wall_frame(wall, shift):
    start = np.asarray(wall.start, dtype=np.float64) + shift[:2]
    return start, np.asarray(wall.direction, dtype=np.float64)


def _size(o) -> str:
    return f"{o.kind} {o.width_m:.2f} x {o.height_m:.2f} sill {o.sill_m:.2f}"


def _truth_u_on(det_wall, truth_wall, t, shift) -> float:
    """The truth opening's centre as u along the detected wall (m)."""
    t_start, t_dir = _wall_frame(truth_wall, np.zeros(3))
    centre = t_start + t_dir * t.u_center_m
    d_start, d_dir = _wall_frame(det_wall, shift)
    return float((centre - d_start) @ d_dir)


def diagnose(seed: int, site: str | None, states: str | None = None, params: Params | None = None) -> dict:
    """Print and return every missed and false opening of one case with its cause."""
    from cloud2ifc.engine.pipeline import run
    state, truth = state_to_openings(seed, site, states)
    t0 = time.perf_counter()
    state = run(state=state, params=params or Params(), start_stage="openings")
    seconds = time.perf_counter() - t0
    building = state.building
    report = evaluate(building, truth)
    o = report.openings
    print(f"== {seed} {site or 'drawn'}: openings P {o.precision:.2f} R {o.recall:.2f} F1 {o.f1:.2f} "
          f"({o.count_detected}/{o.count_truth}), kind {o.kind_accuracy:.2f}, width err {o.width_error_median_cm:.1f} cm, "
          f"openings + reveals + spaces {seconds:.1f} s")
    shift = np.subtract(building.origin, truth.origin, dtype=np.float64)
    pairs = matched_walls(building, truth)
    truth_to_det = {t: d for d, t in pairs.items()}
    det_walls = {w.id: w for w in building.walls}
    truth_walls = {w.id: w for w in truth.walls}
    diag = state.diagnostics.get("openings", {})
    rows = []
    for tid in o.unmatched_truth:
        t = next(x for x in truth.openings if x.id == tid)
        tw = truth_walls[t.wall_id]
        did = truth_to_det.get(t.wall_id)
        cause, detail = None, ""
        if did is None:
            cause = "wall not found"
        else:
            dw = det_walls[did]
            u = _truth_u_on(dw, tw, t, shift)
            near = [x for x in building.openings if x.wall_id == did
                    and abs(x.u_center_m - u) < (x.width_m + t.width_m) / 2 + 0.1]
            if u - t.width_m / 2 < 0 or u + t.width_m / 2 > dw.length:
                cause = "wall cut short"
                detail = f"opening u {u - t.width_m / 2:.2f}..{u + t.width_m / 2:.2f} on a {dw.length:.2f} m wall"
            elif near:
                n = near[0]
                cause = ("merged" if n.width_m > t.width_m + 0.4 else
                         "split" if n.width_m < t.width_m - 0.4 else "size off")
                detail = f"detected {n.id} {_size(n)} at u {n.u_center_m:.2f} (truth u {u:.2f})"
            else:
                rejected = [r for r in diag.get(did, {}).get("rejected", [])
                            if r["u_start_m"] < u + t.width_m / 2 and u - t.width_m / 2 < r["u_start_m"] + r["width_m"]]
                frames = [f for f in diag.get(did, {}).get("frames", []) if "reason" in f
                          and f["u_start_m"] < u + t.width_m / 2 and u - t.width_m / 2 < f["u_start_m"] + f["width_m"]]
                seen = diag.get(did, {}).get("seen_faces", [])
                if rejected or frames:
                    cause = "rejected"
                    detail = "; ".join(f"{r['width_m']:.2f} x {r['height_m']:.2f} sill {r['sill_m']:.2f}: {r['reason']}"
                                       for r in rejected)
                    detail += "".join(f"; frame {f['width_m']:.2f} m: {f['reason']}" for f in frames)
                else:
                    cause = "no candidate"
                detail += f" [faces seen: {','.join(seen) or 'none'}; wall {did} {dw.length:.2f} m]"
        rows.append(dict(case=f"{seed}:{site or 'drawn'}", what="missed", id=tid, size=_size(t), cause=cause,
                         detail=detail))
    for did in o.unmatched_detected:
        d = next(x for x in building.openings if x.id == did)
        tw_id = pairs.get(d.wall_id)
        cause, detail = None, ""
        if tw_id is None:
            cause = "on a false wall"
        else:
            dw, tw = det_walls[d.wall_id], truth_walls[tw_id]
            near = [(abs(_truth_u_on(dw, tw, t, shift) - d.u_center_m), t) for t in truth.openings
                    if t.wall_id == tw_id]
            near = [(du, t) for du, t in near if du < (d.width_m + t.width_m) / 2 + 0.1]
            if near:
                du, t = min(near, key=lambda p: p[0])
                cause = "near a true one, too far off"
                detail = f"truth {t.id} {_size(t)}, centres {du:.2f} m apart along the wall"
            else:
                cause = "nothing there"
            detail += f" [{'; '.join(d.assumed) or 'two faces'}; confidence {d.confidence:.2f}]"
        rows.append(dict(case=f"{seed}:{site or 'drawn'}", what="false", id=did, size=_size(d), cause=cause,
                         detail=detail))
    for r in rows:
        print(f"  {r['what'].upper():6} {r['id']} {r['size']}: {r['cause']}. {r['detail']}")
    thickness = exterior_thickness_errors(building, truth, pairs, state.diagnostics.get("reveals", {}))
    for how, errors in thickness.items():
        if errors:
            print(f"  exterior walls, thickness {how}: {len(errors)}, |error| median "
                  f"{np.median(np.abs(errors)) * 100:.1f} cm, max {np.max(np.abs(errors)) * 100:.1f} cm")
    return dict(case=f"{seed}:{site or 'drawn'}", f1=o.f1, precision=o.precision, recall=o.recall,
                detected=o.count_detected, truth=o.count_truth, seconds=seconds, rows=rows, thickness=thickness)


def exterior_thickness_errors(building, truth, pairs: dict[str, str], reveals: dict) -> dict[str, list[float]]:
    """Signed thickness errors (m, detected - truth) of the matched exterior walls, by how the
    thickness came: "measured" (from the reveals), "borrowed" (the measured exterior walls' median),
    "default" (assumed, nothing measured) and "two faces" (seen from both sides)."""
    truth_walls = {w.id: w for w in truth.walls}
    walls = reveals.get("walls", {})
    out: dict[str, list[float]] = {"measured": [], "borrowed": [], "default": [], "two faces": []}
    for w in building.walls:
        t = truth_walls.get(pairs.get(w.id))
        if t is None or not t.is_external:
            continue
        d = walls.get(w.id)
        how = ("two faces" if d is None else "measured" if d.get("measured") else
               "borrowed" if "assumed_from" in d else "default")
        out[how].append(round(float(w.thickness - t.thickness), 4))
    return out


def main() -> None:
    ap = diagnosis_parser(__doc__)
    ap.add_argument("--states", help="keep each case's state after the elevation stage here")
    ap.add_argument("--json", help="write every case's rows to this file")
    args = ap.parse_args()
    out = []
    for seed, site in args.cases:
        out.append(diagnose(seed, site, args.states))
    if len(out) > 1:
        counts: dict[str, int] = {}
        for case in out:
            for r in case["rows"]:
                key = f"{r['what']}: {r['cause']}"
                counts[key] = counts.get(key, 0) + 1
        print(f"mean openings F1 of {len(out)} cases {np.mean([c['f1'] for c in out]):.3f}, "
              f"lowest {min(c['f1'] for c in out):.2f}")
        for key, n in sorted(counts.items(), key=lambda kv: -kv[1]):
            print(f"  {n:4d} {key}")
        for how in out[0]["thickness"]:
            errors = np.abs([e for case in out for e in case["thickness"][how]])
            if len(errors):
                print(f"  exterior walls, thickness {how}: {len(errors)}, |error| median "
                      f"{np.median(errors) * 100:.1f} cm, p90 {np.percentile(errors, 90) * 100:.1f} cm")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
