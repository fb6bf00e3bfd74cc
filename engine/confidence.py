"""Wall confidence that ranks true walls above junk: a score in (0, 1] from what a wall's own storey
shows, with no truth.

    features = wall_evidence(walls, floor)        # per wall: the evidence below, as arrays
    calibrate_wall_confidence(walls, floor)       # sets wall.confidence from it, returns the walls

The evidence, each mapped to a factor in (0, 1] and multiplied:
- length: a stub (under about a metre) is usually a piece of clutter or of a split wall; a wall seen
  from one side only must be longer (a few metres) to be believed, since clutter, hedges and
  facades seen through windows are one-sided;
- point support per m2 of wall face, relative to the storey's well-supported walls (so the score does
  not depend on the scanner's density or the station count): thinly supported pieces score low;
- both faces seen, or only one (the thickness then assumed);
- the share of the axis inside the storey's floor (hedges, vehicles, a neighbour's facade stand
  outside it);
- duplicates: the share of the wall's length run alongside (within `duplicate_gap_m`, face to face)
  by a parallel wall with more points;
- free ends: an end that meets no other wall (walls meet at corners and T-junctions; a cabinet
  front or a hedge stands free);
- off the grid: a wall more than OFF_GRID_DEG off the storey's two main directions (a shortcut
  across a corner more often than a real diagonal wall).
bench/bench_confidence.py reports how well the result ranks true against false walls (ROC AUC).
"""
from __future__ import annotations

import numpy as np
from shapely.geometry import LineString, Polygon

from cloud2ifc.engine.model import Wall

#: Confidence of a wall with every piece of evidence at its best: a detection is never certain; and
#: the least a detected wall gets (it was detected: never 0).
TOP_CONFIDENCE = 0.98
MIN_CONFIDENCE = 0.001
#: A wall shorter than this (m) is a stub: the length factor is 1/2 there, 0.98 at twice the length.
STUB_LENGTH_M = 0.8
#: The same for a wall with one face seen.
ONE_SIDED_STUB_LENGTH_M = 3.0
#: Below this share of the storey's typical support per m2 of face, the support factor falls off.
THIN_SUPPORT_SHARE = 0.2
#: Factor of a wall with one face seen (its thickness assumed).
ONE_SIDED_FACTOR = 0.75
#: Parallel walls closer than this face to face (m), within PARALLEL_DEG, are one wall found twice.
DUPLICATE_GAP_M = 0.35
PARALLEL_DEG = 5.0
#: The floor grown by this much beyond half the wall's thickness (m) still holds the wall.
FLOOR_TOLERANCE_M = 0.15
#: Walls at least this long (m) set the storey's typical support.
TYPICAL_WALL_M = 1.5
#: A wall's end meets another wall when it lies within both half thicknesses plus this (m) of the
#: other's axis; the factor of each end that meets none (walls of a building meet at corners and
#: T-junctions, a cabinet front or a hedge stands free).
JOIN_TOLERANCE_M = 0.3
FREE_END_FACTOR = 0.8
#: A wall more than this (degrees) off both of the storey's main directions (the length-weighted
#: mean of the walls' directions, modulo 90 degrees) gets OFF_GRID_FACTOR: most walls are square to
#: each other, a diagonal is more often a shortcut across a corner than a real wall.
OFF_GRID_DEG = 8.0
OFF_GRID_FACTOR = 0.85


def wall_evidence(walls: list[Wall], floor: Polygon | None, duplicate_gap_m: float = DUPLICATE_GAP_M,
                  parallel_deg: float = PARALLEL_DEG, floor_tolerance_m: float = FLOOR_TOLERANCE_M,
                  join_tolerance_m: float = JOIN_TOLERANCE_M) -> dict:
    """Evidence of one storey's `walls` (arrays in the walls' order): "length_m"; "support_share"
    (points per m2 of face over the storey's median of walls at least TYPICAL_WALL_M long);
    "one_sided" (bool); "inside_share" (share of the axis within `floor` grown by half the wall's
    thickness plus `floor_tolerance_m` m; 1 when `floor` is None); "duplicate_share" (the largest
    share of the wall's length that one parallel wall with more points runs alongside, within
    `duplicate_gap_m` m face to face)."""
    n = len(walls)
    length = np.array([w.length for w in walls], float)
    area = np.maximum(length * np.array([w.height for w in walls], float), 1e-6)
    density = np.array([w.point_support for w in walls], float) / area
    typical = density[length >= TYPICAL_WALL_M]
    typical = float(np.median(typical if len(typical) else density)) if n else 1.0
    support_share = density / max(typical, 1e-9)
    one_sided = np.array(["thickness" in w.assumed for w in walls], bool)
    inside = np.ones(n)
    if floor is not None and not floor.is_empty:
        for i, w in enumerate(walls):
            if length[i] > 1e-9:
                grown = floor.buffer(w.thickness / 2 + floor_tolerance_m)
                inside[i] = LineString([w.start, w.end]).intersection(grown).length / length[i]
    return {"length_m": length, "support_share": support_share, "one_sided": one_sided, "inside_share": inside,
            "duplicate_share": _duplicate_share(walls, length, duplicate_gap_m, parallel_deg),
            "free_ends": _free_ends(walls, join_tolerance_m), "off_grid_deg": _off_grid_deg(walls, length)}


def _off_grid_deg(walls: list[Wall], length: np.ndarray) -> np.ndarray:
    """Per wall, how far (degrees, 0..45) its direction lies from the nearer of the storey's two
    main directions (the length-weighted mean of all directions modulo 90 degrees)."""
    if not walls:
        return np.zeros(0)
    d = np.array([np.subtract(w.end, w.start) for w in walls], float)
    angle = np.arctan2(d[:, 1], d[:, 0])
    main = np.angle(np.sum(length * np.exp(4j * angle))) / 4
    return np.abs((np.degrees(angle - main) + 45.0) % 90.0 - 45.0)


def _free_ends(walls: list[Wall], tolerance_m: float) -> np.ndarray:
    """Per wall, how many of its two ends (0, 1, 2) lie farther than both walls' half thicknesses
    plus `tolerance_m` (m) from every other wall's axis."""
    n = len(walls)
    if n < 2:
        return np.full(n, 2)
    start = np.array([w.start for w in walls], float)
    end = np.array([w.end for w in walls], float)
    half = np.array([w.thickness for w in walls], float) / 2
    axis = end - start
    ends = np.concatenate([start, end])                           # (2n, 2): every start, then every end
    owner = np.tile(np.arange(n), 2)
    # [e, j]: distance from end e to wall j's axis segment
    t = np.einsum("ejk,jk->ej", ends[:, None, :] - start[None, :, :], axis) / np.maximum((axis ** 2).sum(1), 1e-12)
    nearest = start[None, :, :] + np.clip(t, 0.0, 1.0)[:, :, None] * axis[None, :, :]
    distance = np.hypot(*(nearest - ends[:, None, :]).transpose(2, 0, 1))
    distance[np.arange(2 * n), owner] = np.inf
    free = ~(distance <= half[None, :] + half[owner][:, None] + tolerance_m).any(axis=1)
    return free[:n].astype(int) + free[n:]


def _duplicate_share(walls: list[Wall], length: np.ndarray, gap_m: float, parallel_deg: float) -> np.ndarray:
    """Per wall i, max over parallel walls j with more points (ties: the earlier wall wins) lying
    within `gap_m` face to face of the share of i's length that j's axis runs alongside."""
    n = len(walls)
    if n < 2:
        return np.zeros(n)
    start = np.array([w.start for w in walls], float)
    end = np.array([w.end for w in walls], float)
    d = (end - start) / np.maximum(length, 1e-9)[:, None]
    normal = np.stack([-d[:, 1], d[:, 0]], axis=1)
    half = np.array([w.thickness for w in walls], float) / 2
    support = np.array([w.point_support for w in walls], float)
    # [i, j]: j's ends and midpoint in i's axis frame
    t0 = np.einsum("ijk,ik->ij", start[None, :, :] - start[:, None, :], d)
    t1 = np.einsum("ijk,ik->ij", end[None, :, :] - start[:, None, :], d)
    across = np.abs(np.einsum("ijk,ik->ij", 0.5 * (start + end)[None, :, :] - start[:, None, :], normal))
    alongside = np.clip(np.minimum(np.maximum(t0, t1), length[:, None]) - np.maximum(np.minimum(t0, t1), 0.0), 0.0,
                        None) / np.maximum(length, 1e-9)[:, None]
    parallel = np.abs(d @ d.T) >= np.cos(np.radians(parallel_deg))
    close = across - half[:, None] - half[None, :] < gap_m
    index = np.arange(n)
    stronger = (support[None, :] > support[:, None]) | ((support[None, :] == support[:, None])
                                                       & (index[None, :] < index[:, None]))
    share = np.where(parallel & close & stronger, alongside, 0.0)
    return share.max(axis=1)


def confidence_from_evidence(evidence: dict) -> np.ndarray:
    """Map `wall_evidence` to confidences in [0, TOP_CONFIDENCE]: the product of one factor per piece
    of evidence (see the module's docstring)."""
    # one face seen tells even on the building's edge: a façade is often seen from inside only, but
    # most false walls there are one-sided too (a shortcut across a corner, a terrace's edge)
    one_sided = evidence["one_sided"]
    stub = np.where(one_sided, ONE_SIDED_STUB_LENGTH_M, STUB_LENGTH_M)
    f_length = 1.0 / (1.0 + np.exp(-(evidence["length_m"] - stub) / (0.25 * stub)))
    f_support = np.clip(evidence["support_share"] / THIN_SUPPORT_SHARE, 0.05, 1.0) ** 0.5
    f_sides = np.where(one_sided, ONE_SIDED_FACTOR, 1.0) * FREE_END_FACTOR ** evidence["free_ends"]
    f_sides = f_sides * np.where(evidence["off_grid_deg"] > OFF_GRID_DEG, OFF_GRID_FACTOR, 1.0)
    f_inside = np.clip(evidence["inside_share"], 0.02, 1.0) ** 2
    f_unique = np.clip(1.0 - evidence["duplicate_share"], 0.05, 1.0)
    return TOP_CONFIDENCE * f_length * f_support * f_sides * f_inside * f_unique


def calibrate_wall_confidence(walls: list[Wall], floor: Polygon | None) -> list[Wall]:
    """Set the confidence of one storey's `walls` (standing on `floor`, the storey's floor outline in
    plan, or None when unknown) from their evidence; returns `walls`."""
    if walls:
        for wall, value in zip(walls, confidence_from_evidence(wall_evidence(walls, floor))):
            wall.confidence = max(float(round(value, 3)), MIN_CONFIDENCE)
    return walls
