"""Compare a detected Building with the known truth: matching, precision/recall/F1, errors in cm.

Elements are matched one-to-one with the Hungarian method (scipy.optimize.linear_sum_assignment) on a
cost that only admits plausible pairs; rejected detections (status "rejected") are ignored. When the
two buildings have different origins, detected coordinates are moved into the truth's local frame.

- storeys: by elevation (within `storey_max_elevation_m`);
- slabs: by top z (within `slab_max_top_m`);
- walls: vertically overlapping, axes within `wall_max_angle_deg` and `wall_max_offset_m`, overlapping
  along the truth axis by at least `wall_min_overlap` of the truth wall's length;
- openings: host walls matched to each other and centres (in the wall plane) within
  `opening_max_centre_m`;
- spaces: vertically overlapping and plan IoU at least `space_min_iou`.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment
import shapely
from shapely.geometry import Polygon

from cloud2ifc.engine.model import Building, Opening, Wall, _to_jsonable

_INADMISSIBLE = 1e6


@dataclass
class CountScores:
    """One-to-one matching outcome. pairs: [[detected_id, truth_id], ...]."""

    count_detected: int = 0
    count_truth: int = 0
    matched: int = 0
    precision: float = 0.0
    recall: float = 0.0
    f1: float = 0.0
    pairs: list[list[str]] = field(default_factory=list)
    unmatched_detected: list[str] = field(default_factory=list)
    unmatched_truth: list[str] = field(default_factory=list)


@dataclass
class StoreyScores(CountScores):
    """elevation_error_m: signed detected - truth per matched pair (m); height errors likewise."""

    elevation_error_m: list[float] = field(default_factory=list)
    max_elevation_error_m: float | None = None
    height_error_m: list[float] = field(default_factory=list)


@dataclass
class SlabScores(CountScores):
    """top_z_error_m and thickness_error_m: signed detected - truth per matched pair (m)."""

    top_z_error_m: list[float] = field(default_factory=list)
    thickness_error_m: list[float] = field(default_factory=list)
    kind_accuracy: float | None = None


@dataclass
class WallScores(CountScores):
    """Errors over matched pairs, in cm: axis offset (perpendicular distance between the axes over
    their overlap), |thickness error| (all, and only walls whose thickness was measured, i.e. not
    in `assumed`), endpoint error (mean distance of corresponding axis ends)."""

    axis_offset_median_cm: float | None = None
    axis_offset_p90_cm: float | None = None
    thickness_error_median_cm: float | None = None
    thickness_error_measured_median_cm: float | None = None
    endpoint_error_median_cm: float | None = None
    angle_error_max_deg: float | None = None


@dataclass
class OpeningScores(CountScores):
    """kind_accuracy: share of matched pairs with the right kind (door/window); error medians in cm
    of |width|, |height|, |sill| and the opening's absolute bottom z, and of the centre distance."""

    kind_accuracy: float | None = None
    centre_error_median_cm: float | None = None
    width_error_median_cm: float | None = None
    height_error_median_cm: float | None = None
    sill_error_median_cm: float | None = None
    bottom_z_error_median_cm: float | None = None


@dataclass
class SpaceScores(CountScores):
    """iou_median: plan intersection over union of matched rooms; area_error_median_pct:
    |detected - truth| / truth area in percent."""

    iou_median: float | None = None
    area_error_median_pct: float | None = None


@dataclass
class EvaluationReport:
    storeys: StoreyScores
    slabs: SlabScores
    walls: WallScores
    openings: OpeningScores
    spaces: SpaceScores
    tolerances: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict:
        return _to_jsonable(dataclasses.asdict(self))

    def summary(self) -> str:
        """A few human-readable lines."""
        w, o, s = self.walls, self.openings, self.spaces
        return "\n".join([
            f"storeys {self.storeys.matched}/{self.storeys.count_truth} matched, "
            f"max elevation error {_fmt(self.storeys.max_elevation_error_m, 100)} cm",
            f"slabs {self.slabs.matched}/{self.slabs.count_truth} matched",
            f"walls P {w.precision:.2f} R {w.recall:.2f} F1 {w.f1:.2f}; axis offset median "
            f"{_fmt(w.axis_offset_median_cm)} cm, p90 {_fmt(w.axis_offset_p90_cm)} cm; thickness "
            f"{_fmt(w.thickness_error_median_cm)} cm; ends {_fmt(w.endpoint_error_median_cm)} cm",
            f"openings P {o.precision:.2f} R {o.recall:.2f} F1 {o.f1:.2f}; kind accuracy "
            f"{_fmt(o.kind_accuracy, 1, 2)}; width {_fmt(o.width_error_median_cm)} cm, height "
            f"{_fmt(o.height_error_median_cm)} cm, bottom {_fmt(o.bottom_z_error_median_cm)} cm",
            f"spaces R {s.recall:.2f} P {s.precision:.2f}; IoU median {_fmt(s.iou_median, 1, 2)}; "
            f"area error {_fmt(s.area_error_median_pct)} %",
        ])


def _fmt(value, scale=1.0, digits=1):
    return "n/a" if value is None else f"{value * scale:.{digits}f}"


def evaluate(detected: Building, truth: Building, *, wall_max_offset_m: float = 0.15,
             wall_max_angle_deg: float = 5.0, opening_max_centre_m: float = 0.3,
             wall_min_overlap: float = 0.5, storey_max_elevation_m: float = 0.5,
             slab_max_top_m: float = 0.3, space_min_iou: float = 0.5) -> EvaluationReport:
    """Match `detected` against `truth` and score every element kind.

    wall_max_offset_m: largest axis offset (m) of a matched wall; wall_max_angle_deg: largest angle
    between matched axes; wall_min_overlap: smallest overlap along the truth axis, as a fraction of
    the truth wall's length; opening_max_centre_m: largest distance (m) between matched opening
    centres in the wall plane; storey_max_elevation_m, slab_max_top_m: largest elevation / top z
    difference (m); space_min_iou: smallest plan IoU of matched rooms.
    Returns an EvaluationReport (to_dict() for JSON, summary() for people).
    """
    shift = np.subtract(detected.origin, truth.origin, dtype=np.float64)
    det = _active(detected)
    storeys = _score_storeys(det, truth, shift[2], storey_max_elevation_m)
    slabs = _score_slabs(det, truth, shift[2], slab_max_top_m)
    walls, wall_pairs = _score_walls(det, truth, shift, wall_max_offset_m, wall_max_angle_deg, wall_min_overlap)
    openings = _score_openings(det, truth, shift, wall_pairs, opening_max_centre_m)
    spaces = _score_spaces(det, truth, shift, space_min_iou)
    tolerances = dict(wall_max_offset_m=wall_max_offset_m, wall_max_angle_deg=wall_max_angle_deg,
                      wall_min_overlap=wall_min_overlap, opening_max_centre_m=opening_max_centre_m,
                      storey_max_elevation_m=storey_max_elevation_m, slab_max_top_m=slab_max_top_m,
                      space_min_iou=space_min_iou)
    return EvaluationReport(storeys, slabs, walls, openings, spaces, tolerances)


def matched_walls(detected: Building, truth: Building, *, wall_max_offset_m: float = 0.15,
                  wall_max_angle_deg: float = 5.0, wall_min_overlap: float = 0.5) -> dict[str, str]:
    """{detected wall id: truth wall id} of the pairs `evaluate` matches with the same tolerances
    (rejected walls left out): a detected wall not in it is a false wall."""
    shift = np.subtract(detected.origin, truth.origin, dtype=np.float64)
    return _score_walls(_active(detected), truth, shift, wall_max_offset_m, wall_max_angle_deg, wall_min_overlap)[1]


def _active(building: Building) -> Building:
    """A shallow copy without rejected elements, the walls of rejected storeys (as in the IFC) and
    openings of walls left out."""
    keep = lambda items: [e for e in items if e.status != "rejected"]  # noqa: E731
    storey_ids = {s.id for s in keep(building.storeys)}
    walls = [w for w in keep(building.walls) if w.storey_id in storey_ids]
    wall_ids = {w.id for w in walls}
    return dataclasses.replace(building, storeys=keep(building.storeys), slabs=keep(building.slabs), walls=walls,
                               openings=[o for o in keep(building.openings) if o.wall_id in wall_ids],
                               spaces=keep(building.spaces))


def match(cost: np.ndarray) -> list[tuple[int, int]]:
    """Hungarian matching of a (n_detected, n_truth) cost matrix; pairs with a cost of 1e6 or more
    (inadmissible) are dropped. Returns [(detected_index, truth_index), ...]."""
    if cost.size == 0:
        return []
    rows, cols = linear_sum_assignment(cost)
    return [(int(r), int(c)) for r, c in zip(rows, cols) if cost[r, c] < _INADMISSIBLE]


def _counts(scores: CountScores, det_ids, truth_ids, pairs) -> None:
    scores.count_detected, scores.count_truth, scores.matched = len(det_ids), len(truth_ids), len(pairs)
    scores.precision = _ratio(len(pairs), len(det_ids), len(truth_ids))
    scores.recall = _ratio(len(pairs), len(truth_ids), len(det_ids))
    p, r = scores.precision, scores.recall
    scores.f1 = 2 * p * r / (p + r) if p + r > 0 else 0.0
    scores.pairs = [[det_ids[i], truth_ids[j]] for i, j in pairs]
    matched_det, matched_truth = {i for i, _ in pairs}, {j for _, j in pairs}
    scores.unmatched_detected = [x for i, x in enumerate(det_ids) if i not in matched_det]
    scores.unmatched_truth = [x for j, x in enumerate(truth_ids) if j not in matched_truth]


def _ratio(matched, total, other_total):
    """matched / total; 1 when both sets are empty, 0 when only this one is."""
    if total == 0:
        return 1.0 if other_total == 0 else 0.0
    return matched / total


def _median(values, scale=1.0):
    return float(np.median(values) * scale) if len(values) else None


def _score_storeys(det: Building, truth: Building, dz: float, tol: float) -> StoreyScores:
    de = np.array([s.elevation + dz for s in det.storeys])
    te = np.array([s.elevation for s in truth.storeys])
    diff = np.abs(de[:, None] - te[None, :]) if len(de) and len(te) else np.zeros((len(de), len(te)))
    pairs = match(np.where(diff <= tol, diff, _INADMISSIBLE))
    out = StoreyScores()
    _counts(out, [s.id for s in det.storeys], [s.id for s in truth.storeys], pairs)
    out.elevation_error_m = [float(de[i] - te[j]) for i, j in pairs]
    out.height_error_m = [float(det.storeys[i].height - truth.storeys[j].height) for i, j in pairs]
    out.max_elevation_error_m = max((abs(e) for e in out.elevation_error_m), default=None)
    return out


def _score_slabs(det: Building, truth: Building, dz: float, tol: float) -> SlabScores:
    dt = np.array([s.top_z + dz for s in det.slabs])
    tt = np.array([s.top_z for s in truth.slabs])
    diff = np.abs(dt[:, None] - tt[None, :]) if len(dt) and len(tt) else np.zeros((len(dt), len(tt)))
    pairs = match(np.where(diff <= tol, diff, _INADMISSIBLE))
    out = SlabScores()
    _counts(out, [s.id for s in det.slabs], [s.id for s in truth.slabs], pairs)
    out.top_z_error_m = [float(dt[i] - tt[j]) for i, j in pairs]
    out.thickness_error_m = [float(det.slabs[i].thickness - truth.slabs[j].thickness) for i, j in pairs]
    out.kind_accuracy = (float(np.mean([det.slabs[i].kind == truth.slabs[j].kind for i, j in pairs]))
                         if pairs else None)
    return out


def _wall_geometry(a: Wall, b: Wall, shift) -> tuple[float, float, float]:
    """(angle deg, axis offset m over the overlap, overlap as a fraction of b's length) of wall a
    (detected, shifted into b's frame) against wall b (truth)."""
    a0, a1 = np.asarray(a.start) + shift[:2], np.asarray(a.end) + shift[:2]
    b0 = np.asarray(b.start, float)
    d, n = b.direction, b.normal
    cos = abs(float(a.direction @ d))
    angle = float(np.degrees(np.arccos(min(1.0, cos))))
    ta, tb = float((a0 - b0) @ d), float((a1 - b0) @ d)
    lo, hi = max(min(ta, tb), 0.0), min(max(ta, tb), b.length)
    if hi <= lo or abs(tb - ta) < 1e-9:
        return angle, np.inf, 0.0
    # perpendicular offset of a's axis from b's at the middle of the overlap (linear along the overlap)
    mid = (lo + hi) / 2
    s = (mid - ta) / (tb - ta)
    point = a0 + s * (a1 - a0)
    offset = abs(float((point - b0) @ n))
    return angle, offset, (hi - lo) / max(b.length, 1e-9)


def _z_overlap(a0, a1, b0, b1) -> float:
    """Overlap of two z ranges as a fraction of the shorter one."""
    return max(0.0, min(a1, b1) - max(a0, b0)) / max(min(a1 - a0, b1 - b0), 1e-9)


def _score_walls(det: Building, truth: Building, shift, max_offset, max_angle, min_overlap):
    n_d, n_t = len(det.walls), len(truth.walls)
    cost = np.full((n_d, n_t), _INADMISSIBLE)
    geometry = {}
    for i, a in enumerate(det.walls):
        az0 = a.base_z + shift[2]
        for j, b in enumerate(truth.walls):
            if _z_overlap(az0, az0 + a.height, b.base_z, b.base_z + b.height) < 0.5:
                continue
            angle, offset, overlap = _wall_geometry(a, b, shift)
            if angle <= max_angle and offset <= max_offset and overlap >= min_overlap:
                cost[i, j] = offset / max_offset + angle / max_angle + (1.0 - overlap)
                geometry[i, j] = (angle, offset)
    pairs = match(cost)
    out = WallScores()
    _counts(out, [w.id for w in det.walls], [w.id for w in truth.walls], pairs)
    offsets = [geometry[p][1] for p in pairs]
    out.axis_offset_median_cm = _median(offsets, 100)
    out.axis_offset_p90_cm = float(np.percentile(offsets, 90) * 100) if offsets else None
    out.angle_error_max_deg = max((geometry[p][0] for p in pairs), default=None)
    thick = [abs(det.walls[i].thickness - truth.walls[j].thickness) for i, j in pairs]
    measured = [abs(det.walls[i].thickness - truth.walls[j].thickness) for i, j in pairs
                if "thickness" not in det.walls[i].assumed]
    out.thickness_error_median_cm = _median(thick, 100)
    out.thickness_error_measured_median_cm = _median(measured, 100)
    ends = []
    for i, j in pairs:
        a, b = det.walls[i], truth.walls[j]
        a0, a1 = np.asarray(a.start) + shift[:2], np.asarray(a.end) + shift[:2]
        b0, b1 = np.asarray(b.start), np.asarray(b.end)
        same = (np.linalg.norm(a0 - b0) + np.linalg.norm(a1 - b1)) / 2
        swapped = (np.linalg.norm(a0 - b1) + np.linalg.norm(a1 - b0)) / 2
        ends.append(min(same, swapped))
    out.endpoint_error_median_cm = _median(ends, 100)
    return out, {det.walls[i].id: truth.walls[j].id for i, j in pairs}


def _opening_centre(building: Building, o: Opening, wall: Wall, shift) -> np.ndarray:
    """3D centre of an opening's rectangle in the local frame (shifted by `shift`)."""
    xy = np.asarray(wall.start) + wall.direction * o.u_center_m + shift[:2]
    return np.array([xy[0], xy[1], building.opening_bottom_z(o) + o.height_m / 2 + shift[2]])


def _score_openings(det: Building, truth: Building, shift, wall_pairs: dict[str, str], max_centre):
    det_walls = {w.id: w for w in det.walls}
    truth_walls = {w.id: w for w in truth.walls}
    dc = [_opening_centre(det, o, det_walls[o.wall_id], shift) for o in det.openings]
    tc = [_opening_centre(truth, o, truth_walls[o.wall_id], np.zeros(3)) for o in truth.openings]
    cost = np.full((len(dc), len(tc)), _INADMISSIBLE)
    for i, o in enumerate(det.openings):
        host = wall_pairs.get(o.wall_id)
        for j, t in enumerate(truth.openings):
            if t.wall_id == host:
                dist = float(np.linalg.norm(dc[i] - tc[j]))
                if dist <= max_centre:
                    cost[i, j] = dist
    pairs = match(cost)
    out = OpeningScores()
    _counts(out, [o.id for o in det.openings], [o.id for o in truth.openings], pairs)
    if pairs:
        d = [det.openings[i] for i, _ in pairs]
        t = [truth.openings[j] for _, j in pairs]
        out.kind_accuracy = float(np.mean([a.kind == b.kind for a, b in zip(d, t)]))
        out.centre_error_median_cm = _median([cost[i, j] for i, j in pairs], 100)
        out.width_error_median_cm = _median([abs(a.width_m - b.width_m) for a, b in zip(d, t)], 100)
        out.height_error_median_cm = _median([abs(a.height_m - b.height_m) for a, b in zip(d, t)], 100)
        out.sill_error_median_cm = _median([abs(a.sill_m - b.sill_m) for a, b in zip(d, t)], 100)
        out.bottom_z_error_median_cm = _median(
            [abs(det.opening_bottom_z(a) + shift[2] - truth.opening_bottom_z(b)) for a, b in zip(d, t)], 100)
    return out


def _space_z(building: Building, space, dz) -> tuple[float, float]:
    z0 = building.storey(space.storey_id).elevation + dz
    return z0, z0 + space.height_m


def plan_iou(a: Polygon, b: Polygon, grid_m: float = 1e-6) -> float:
    """Intersection over union of two plan polygons, both snapped to a `grid_m` (m) grid first.

    GEOS (3.14) returns an empty intersection for some pairs of valid, nearly identical polygons
    (a room found within a millimetre of its truth); snapping to a micrometre grid makes the
    overlay robust without moving anything measurably."""
    inter = shapely.intersection(a, b, grid_size=grid_m).area
    return inter / max(shapely.union(a, b, grid_size=grid_m).area, 1e-12)


def _score_spaces(det: Building, truth: Building, shift, min_iou):
    dp = [Polygon(np.asarray(s.outline) + shift[:2]) if len(s.outline) >= 3 else Polygon() for s in det.spaces]
    tp = [Polygon(s.outline) for s in truth.spaces]
    cost = np.full((len(dp), len(tp)), _INADMISSIBLE)
    ious = {}
    for i, a in enumerate(dp):
        if a.is_empty or not a.is_valid:
            continue
        za = _space_z(det, det.spaces[i], shift[2])
        for j, b in enumerate(tp):
            if _z_overlap(*za, *_space_z(truth, truth.spaces[j], 0.0)) < 0.5 or not a.intersects(b):
                continue
            iou = plan_iou(a, b)
            if iou >= min_iou:
                cost[i, j] = 1.0 - iou
                ious[i, j] = iou
    pairs = match(cost)
    out = SpaceScores()
    _counts(out, [s.id for s in det.spaces], [s.id for s in truth.spaces], pairs)
    out.iou_median = _median([ious[p] for p in pairs])
    out.area_error_median_pct = _median(
        [abs(dp[i].area - tp[j].area) / max(tp[j].area, 1e-12) for i, j in pairs], 100)
    return out
