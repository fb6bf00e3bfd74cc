"""Thickness of walls seen from one side only, from the reveals of their windows and doors.

A wall scanned from inside only shows one face; its thickness was assumed by the walls stage. But a
scanner inside looks into every opening of it: the jambs, the sill and the head (the reveal) run from
the inner face through the whole wall to the outer face, and the glass in between returns almost
nothing, so the reveal's depth is the wall's thickness. Per opening of such a wall:

1. One pass over the points keeps those in a box around each opening, in the wall's frame: u along
   the wall, depth t beyond the seen (inner) face, z above the storey (a plan label raster finds the
   few points near openings first, as the elevation stage does for walls).
2. Each reveal surface (left and right jamb, the sill of a window, the head) gives a depth: the end of
   the chain of scan lines on it that starts at the inner face; single points beyond it (mixed
   pixels at the outer corner, glass, something outside) are not part of it. A window frame hides
   the part of a sill or head behind it (the surface then ends at the frame); jambs seen obliquely
   show it through the glass.
3. The glass of a wall's windows returns a few points (pooled over the wall: its windows are set
   alike): a surface ending just beyond the glass ended at the frame holding it, and only bounds
   the thickness from below.
   A wall's thickness comes from its windows' surfaces (its doors' when it has no window measured:
   a closed leaf can hide the outer part of a door's reveal): a reveal can look shallower than the
   wall but not deeper, so it is the deepest group of `reveal_min_surfaces` surfaces that agree
   within `reveal_agreement_m` (the median of that group); the axis moves to the
   middle of the measured wall (the inner face stays where it was seen) and the walls joined to it
   are carried to the new axis.
4. An exterior wall with no reveal measured takes the median thickness of the measured exterior walls
   (its storey's, else the building's) when at least two of them agree: still assumed ("thickness"
   stays in Wall.assumed), but from the building's own construction rather than the default. Without any measured wall the default
   stays. An assumed thickness is never less than the frame-ended reveals show.

The stage is idempotent: it measures from the walls as they were when the elevation rasters were made
(the raster keeps that axis and thickness), so a re-run from openings gives the same walls.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from cloud2ifc.engine.core.progress import StageContext
from cloud2ifc.engine.core.rasters import ElevationRaster, Grid
from cloud2ifc.engine.model import Opening, PointCloud, Wall
from cloud2ifc.engine.params import OpeningParams, Params
from cloud2ifc.engine.products import StageResult

#: Points this close before the inner face (noise, registration error) still belong to a reveal (m).
_BEFORE_FACE_M = 0.03
#: A reveal's chain of scan lines starts within this depth of the inner face (m).
_RUN_START_M = 0.04
#: Histogram bin of the depths (m), the points a bin needs to hold a scan line, and the widest gap
#: between the scan lines of one surface (a jamb seen obliquely from a few metres, 0.5 deg steps) (m).
_DEPTH_BIN_M = 0.01
_MIN_BIN_POINTS = 3
_MAX_GAP_M = 0.12
#: A window frame's reach in depth either side of its glass, and the longest shadow it casts on the
#: reveal behind it, beyond the gap between scan lines (m).
_FRAME_REACH_M = 0.06
_FRAME_SHADOW_M = 0.15
#: Glass is looked for from this depth on (a frame flush with the inner face holds it there) (m).
_GLASS_FROM_M = 0.01
#: A window's reveal surface ending less than this beyond its glass ended at the frame (m).
_PAST_GLASS_M = 0.06
#: Members of a group of agreeing reveals this much less certain than its most certain one are not
#: used for the thickness (m).
_CERTAINTY_STEP_M = 0.005
#: Shallowest reveal taken as a wall's depth (a frame or a leaf flush with the inner face) (m).
_MIN_DEPTH_M = 0.05
#: The box kept around each opening reaches this far beyond its outline (m).
_BOX_MARGIN_M = 0.1


@dataclasses.dataclass
class _Target:
    """A one-sided wall to measure: its frame when rasterised, the side seen and its openings."""

    wall: Wall
    start: np.ndarray        # axis start when rasterised
    direction: np.ndarray
    normal: np.ndarray
    half_thickness: float    # when rasterised
    side: int                # +1: the face on the side of the normal was seen, -1: the other
    z0: float                # storey elevation
    openings: list[Opening]


def _targets(walls: list[Wall], openings: list[Opening], rasters: dict[str, ElevationRaster],
             diag: dict) -> list[_Target]:
    """The walls whose thickness was assumed when their rasters were made and that are unchanged since
    (or changed by this stage only: same inner face), with their openings."""
    by_wall: dict[str, list[Opening]] = {}
    for o in openings:
        if o.status != "rejected":
            by_wall.setdefault(o.wall_id, []).append(o)
    out = []
    for wall in walls:
        raster = rasters.get(wall.id)
        if wall.status == "rejected" or raster is None or not raster.extra.get("thickness_assumed"):
            continue
        (x0, y0), (x1, y1) = raster.extra["axis_m"]
        start, end = np.array([x0, y0]), np.array([x1, y1])
        direction = (end - start) / max(np.hypot(*(end - start)), 1e-12)
        normal = np.array([-direction[1], direction[0]])
        counts = raster.extra["face_point_counts"]
        side = 1 if counts["left"] >= counts["right"] else -1
        half = raster.extra["thickness_m"] / 2
        inner_now = float((np.asarray(wall.start) - start) @ normal) + side * wall.thickness / 2
        if abs(float(wall.direction @ direction)) < 0.99999 or abs(inner_now - side * half) > 1e-3:
            diag[wall.id] = {"measured": False, "reason": "edited since its elevation was made: not measured"}
            continue
        out.append(_Target(wall, start, direction, normal, half, side, float(raster.extra["storey_elevation_m"]),
                           sorted(by_wall.get(wall.id, []), key=lambda o: o.u_start_m)))
    return out


def _box_labels(targets: list[_Target], max_depth_m: float, cell_m: float = 0.05
                ) -> tuple[Grid, np.ndarray, list[float]]:
    """Plan label images (one per storey elevation, ascending): cell -> 1 + index of the target whose
    opening box (outline plus _BOX_MARGIN_M along the wall, -_BEFORE_FACE_M to max_depth_m deep)
    covers the cell's centre within half a cell diagonal; 0 elsewhere. Returns (grid, labels, elevations)."""
    elevations = sorted({t.z0 for t in targets})
    corners = []
    for t in targets:
        inner = t.start + t.normal * t.side * t.half_thickness
        for o in t.openings:
            for u in (o.u_start_m - _BOX_MARGIN_M, o.u_start_m + o.width_m + _BOX_MARGIN_M):
                for depth in (-_BEFORE_FACE_M, max_depth_m):
                    corners.append(inner + t.direction * u - t.normal * t.side * depth)
    corners = np.array(corners).reshape(-1, 2)
    lo, hi = corners.min(axis=0) - cell_m, corners.max(axis=0) + cell_m
    grid = Grid.covering(lo[0], lo[1], hi[0], hi[1], cell_m)
    labels = np.zeros((len(elevations), grid.rows, grid.cols), dtype=np.int32)
    reach = cell_m * 0.71
    for k, t in enumerate(targets):
        inner = t.start + t.normal * t.side * t.half_thickness
        layer = labels[elevations.index(t.z0)]
        for o in t.openings:
            box = [inner + t.direction * u - t.normal * t.side * depth
                   for u in (o.u_start_m - _BOX_MARGIN_M - reach, o.u_start_m + o.width_m + _BOX_MARGIN_M + reach)
                   for depth in (-_BEFORE_FACE_M - reach, max_depth_m + reach)]
            (c0, r0), (c1, r1) = (np.floor((np.min(box, axis=0) - [grid.x0, grid.y0]) / cell_m).astype(int),
                                  np.ceil((np.max(box, axis=0) - [grid.x0, grid.y0]) / cell_m).astype(int))
            c0, r0, c1, r1 = max(c0, 0), max(r0, 0), min(c1, grid.cols), min(r1, grid.rows)
            xs, ys = grid.centres(np.arange(r0, r1)[:, None], np.arange(c0, c1)[None, :])
            u = (xs - inner[0]) * t.direction[0] + (ys - inner[1]) * t.direction[1]
            depth = -((xs - inner[0]) * t.normal[0] + (ys - inner[1]) * t.normal[1]) * t.side
            inside = ((u >= o.u_start_m - _BOX_MARGIN_M - reach) & (u <= o.u_start_m + o.width_m + _BOX_MARGIN_M + reach)
                      & (depth >= -_BEFORE_FACE_M - reach) & (depth <= max_depth_m + reach))
            layer[r0:r1, c0:c1][inside & (layer[r0:r1, c0:c1] == 0)] = k + 1
    return grid, labels, elevations


def opening_points(chunks, targets: list[_Target], max_depth_m: float, report=None
                   ) -> dict[tuple[int, int], np.ndarray]:
    """The points in each opening's box: {(target index, opening index): (n, 3) float64 array of
    (u along the wall, depth beyond the inner face, z above the storey)}, from a stream of (n, 3)
    float32 chunks. report(points done) is called per chunk."""
    grid, labels, elevations = _box_labels(targets, max_depth_m)
    floors = np.array(elevations, dtype=np.float32) - np.float32(0.05)
    parts: dict[tuple[int, int], list[np.ndarray]] = {}
    done = 0
    for chunk in chunks:
        x, y, z = chunk[:, 0], chunk[:, 1], chunk[:, 2]
        layer = np.searchsorted(floors, z, side="right") - 1
        col = np.floor((x - np.float32(grid.x0)) / np.float32(grid.cell_m)).astype(np.int64)
        row = np.floor((y - np.float32(grid.y0)) / np.float32(grid.cell_m)).astype(np.int64)
        near = np.flatnonzero((layer >= 0) & (col >= 0) & (col < grid.cols) & (row >= 0) & (row < grid.rows))
        label = labels[layer[near], row[near], col[near]]
        near, label = near[label > 0], label[label > 0] - 1
        for k in np.unique(label):
            t = targets[k]
            pick = near[label == k]
            xy = chunk[pick, :2].astype(np.float64)
            inner = t.start + t.normal * t.side * t.half_thickness
            u = (xy - inner) @ t.direction
            depth = -((xy - inner) @ t.normal) * t.side
            zr = chunk[pick, 2].astype(np.float64) - t.z0
            for j, o in enumerate(t.openings):
                keep = ((u >= o.u_start_m - _BOX_MARGIN_M) & (u <= o.u_start_m + o.width_m + _BOX_MARGIN_M)
                        & (depth >= -_BEFORE_FACE_M) & (depth <= max_depth_m)
                        & (zr >= o.sill_m - _BOX_MARGIN_M) & (zr <= o.sill_m + o.height_m + _BOX_MARGIN_M))
                if keep.any():
                    parts.setdefault((int(k), j), []).append(np.c_[u[keep], depth[keep], zr[keep]])
        done += len(chunk)
        if report is not None:
            report(done)
    return {key: np.concatenate(p) for key, p in parts.items()}


def reveal_depth(depths: np.ndarray, max_depth_m: float, min_points: int, glass_m: float | None = None
                 ) -> tuple[float, float] | None:
    """Depth (m) of one reveal surface from the depths of its points beyond the inner face.

    The scanner crosses a reveal in scan lines: a sill or head seen from above or below is crossed
    by many, so its points cover the depth, but a jamb is crossed by one vertical line per azimuth
    step, each at one depth, several centimetres apart. So the surface is the chain of depth bins
    holding _MIN_BIN_POINTS points or more (a scan line; single points are mixed pixels, glass or
    noise) that starts within _RUN_START_M of the face, with gaps of at most _MAX_GAP_M; its end is
    the second-largest depth in its deepest bin, plus half the gap before that bin (scan lines
    that far apart stop, on average, that far short of the end). With the window's glass at
    `glass_m`, the chain also crosses the shadow its frame casts (a gap of up to _FRAME_SHADOW_M
    more, starting near the glass) to the part of the reveal seen behind the frame. None when the
    chain holds fewer than `min_points` points, is shallower than _MIN_DEPTH_M, or when such bins
    lie beyond a longer gap (the surface was scanned too sparsely to show where it ends); else
    (depth, its uncertainty: the half gap added)."""
    d = depths[(depths >= -_BEFORE_FACE_M) & (depths <= max_depth_m)]
    if len(d) < min_points:
        return None
    bins = np.floor((d + _BEFORE_FACE_M) / _DEPTH_BIN_M).astype(np.int64)
    counts = np.bincount(bins)
    lines = np.flatnonzero(counts >= _MIN_BIN_POINTS)
    if len(lines) == 0 or lines[0] * _DEPTH_BIN_M > _BEFORE_FACE_M + _RUN_START_M:
        return None
    gaps = np.diff(lines) * _DEPTH_BIN_M
    allowed = np.full(len(gaps), _MAX_GAP_M)
    if glass_m is not None:
        at_frame = np.abs(lines[:-1] * _DEPTH_BIN_M - _BEFORE_FACE_M - glass_m) <= _FRAME_REACH_M
        allowed[at_frame] += _FRAME_SHADOW_M
    if np.any(gaps > allowed):
        return None
    last = lines[-1]
    if np.count_nonzero(bins <= last) < min_points:
        return None
    end = float(np.sort(d[bins == last])[-2])
    # scan lines a gap g apart end on average g / 2 short of the surface's end (nothing on a
    # surface whose lines fill the bins), give or take as much
    # (a scan line's noise spreads it over neighbouring bins: the gap lies between runs of them)
    breaks = np.flatnonzero(np.diff(lines) > 1)
    half_gap = (lines[breaks[-1] + 1] - lines[breaks[-1]] - 1) * _DEPTH_BIN_M / 2 if len(breaks) else 0.0
    end += half_gap
    return (end, half_gap) if end >= _MIN_DEPTH_M else None


def opening_reveals(points: np.ndarray, opening: Opening, max_depth_m: float, band_m: float,
                    min_points: int, glass_m: float | None = None) -> dict[str, float]:
    """{surface: (depth, uncertainty) (m)} of an opening's reveal surfaces that were measured: "left jamb", "right jamb"
    (points within `band_m` of the opening's side, between sill and head), "sill" (windows only) and
    "head" (within `band_m` of the bottom / top, between the jambs). points: (u, depth, z) rows;
    glass_m: depth of the window's glass (see reveal_depth), None for a door or no glass seen."""
    u, depth, z = points[:, 0], points[:, 1], points[:, 2]
    u0, u1 = opening.u_start_m, opening.u_start_m + opening.width_m
    z0, z1 = opening.sill_m, opening.sill_m + opening.height_m
    clear = 2 * band_m      # keep the corners (where two surfaces meet) out of both
    between_z = (z > z0 + clear) & (z < z1 - clear)
    between_u = (u > u0 + clear) & (u < u1 - clear)
    surfaces = {"left jamb": (np.abs(u - u0) <= band_m) & between_z,
                "right jamb": (np.abs(u - u1) <= band_m) & between_z,
                "head": (np.abs(z - z1) <= band_m) & between_u}
    if opening.kind == "window":
        surfaces["sill"] = (np.abs(z - z0) <= band_m) & between_u
    out = {}
    for name, mask in surfaces.items():
        found = reveal_depth(depth[mask], max_depth_m, min_points, glass_m)
        if found is not None:
            out[name] = (round(found[0], 4), round(found[1], 4))
    return out


def glass_depth(windows: list[tuple[np.ndarray, Opening]], max_depth_m: float, min_points: int) -> float | None:
    """Depth (m) beyond the inner face of the glass of a wall's windows (one depth: the windows of a
    wall are set alike): the 1 cm depth bin holding the most of the few returns from inside their
    outlines, away from the reveals (0.1 m in), when it holds at least `min_points` and half of
    them lie within 2 cm of it; None otherwise (no glass returned, or something outside seen
    through it). windows: (points as (u, depth, z) rows, the window) pairs."""
    found = []
    for points, opening in windows:
        u, depth, z = points[:, 0], points[:, 1], points[:, 2]
        found.append(depth[(u > opening.u_start_m + 0.1) & (u < opening.u_start_m + opening.width_m - 0.1)
                           & (z > opening.sill_m + 0.1) & (z < opening.sill_m + opening.height_m - 0.1)
                           & (depth > _GLASS_FROM_M) & (depth <= max_depth_m)])
    d = np.concatenate(found) if found else np.zeros(0)
    if len(d) < min_points:
        return None
    counts = np.bincount(np.floor(d / _DEPTH_BIN_M).astype(np.int64))
    peak = int(np.argmax(counts))
    centre = float(np.median(d[np.abs(d - (peak + 0.5) * _DEPTH_BIN_M) <= _DEPTH_BIN_M]))
    near = np.abs(d - centre) <= 0.02
    if near.sum() < min_points or near.mean() < 0.5:
        return None
    return centre


def wall_thickness(reveals: list[dict], min_surfaces: int, agreement_m: float) -> tuple[float | None, dict]:
    """A wall's thickness (m) from its openings' reveals [{"id", "kind", "surfaces": {name: (depth,
    uncertainty)}, "glass_m": depth of a window's glass or None}].

    A window's surface that ends within _PAST_GLASS_M beyond its glass ended at the frame holding
    the glass (the frame hides what lies behind it): it only says the wall is at least that thick.
    Of the others, the windows' (the doors' when no window surface is left: a closed leaf can hide
    the outer part of a door's reveal), a reveal can look shallower than the wall but never deeper:
    the deepest group of at least `min_surfaces` surfaces that agree (within `agreement_m` plus both
    uncertainties) is the wall, measured by its most certain members (their median). Returns
    (thickness or None, what was used: "at_least_m" the deepest frame-ended surface, if any)."""
    bounds = [d for r in reveals if r["kind"] == "window" and r.get("glass_m") is not None
              for d, _ in r["surfaces"].values() if d < r["glass_m"] + _PAST_GLASS_M]
    used = {"at_least_m": round(max(bounds), 4)} if bounds else {}
    for kind in ("window", "door"):
        found = [(d, u) for r in reveals if r["kind"] == kind for d, u in r["surfaces"].values()
                 if r.get("glass_m") is None or d >= r["glass_m"] + _PAST_GLASS_M]
        if found:
            break
    if not found:
        reason = ("every reveal seen ends at its window's frame" if bounds else
                  "no reveal surface measured" if reveals else "no window or door in it")
        return None, {**used, "reason": reason}
    found.sort(reverse=True)
    depths, spread = np.array([d for d, _ in found]), np.array([u for _, u in found])
    used.update({"from": f"{kind}s", "surfaces": len(found), "spread_m": round(float(depths[0] - depths[-1]), 4)})
    for d, u in found:
        group = np.abs(depths - d) <= agreement_m + u + spread
        if group.sum() >= min_surfaces:
            certain = group & (spread <= spread[group].min() + _CERTAINTY_STEP_M)
            return float(np.median(depths[certain])), {**used, "agreeing": int(group.sum()),
                                                       "most_certain": int(certain.sum())}
    return None, {**used, "reason": f"no {min_surfaces} reveal surfaces agree within {agreement_m} m "
                                    f"(depths {', '.join(f'{v:.3f}' for v in depths)} m)"}


def agreeing_thickness(measured: list[float], agreement_m: float) -> tuple[float, int] | None:
    """(median, count) of the largest group of `measured` thicknesses (m) within `agreement_m` of
    one of them, when it holds at least two; of equal groups the thicker (a reveal can look
    shallower than its wall, never deeper). A wall measured wrong (a false wall, a reveal hidden
    by a closed leaf) then stays out of the group instead of pulling a median off every value."""
    values = np.sort(np.asarray(measured, dtype=np.float64))
    best = None
    for v in values:
        group = values[np.abs(values - v) <= agreement_m]
        if len(group) >= 2 and (best is None or (len(group), np.median(group)) >= (len(best), np.median(best))):
            best = group
    return None if best is None else (float(np.median(best)), len(best))


def rejoin_walls(walls: list[Wall], moved: dict[str, tuple[np.ndarray, np.ndarray]], tolerance_m: float = 0.01
                 ) -> list[Wall]:
    """`walls` with the axes in `moved` ({wall id: (new start, new end)}, each a parallel shift) put in,
    and every wall end that lay on a moved wall's old axis (within `tolerance_m`, the walls not
    parallel) carried along its own axis to that wall's new axis. The ends of a moved wall follow
    the new axes of the walls they lay on."""
    old = {w.id: (np.asarray(w.start, float), np.asarray(w.end, float)) for w in walls}
    new = {w.id: moved.get(w.id, old[w.id]) for w in walls}
    by_storey: dict[str, list[Wall]] = {}
    for w in walls:
        by_storey.setdefault(w.storey_id, []).append(w)
    out = []
    for wall in walls:
        a, b = new[wall.id]
        ends = [a.copy(), b.copy()]
        for k, end in enumerate(old[wall.id]):
            for other in by_storey[wall.storey_id]:
                if other.id == wall.id or other.id not in moved and wall.id not in moved:
                    continue
                p0, p1 = old[other.id]
                along = (p1 - p0) / max(np.hypot(*(p1 - p0)), 1e-12)
                mine = (b - a) / max(np.hypot(*(b - a)), 1e-12)
                cross = mine[0] * along[1] - mine[1] * along[0]
                s = float((end - p0) @ along)
                off = abs(float((end - p0) @ np.array([-along[1], along[0]])))
                if abs(cross) < 0.1 or off > tolerance_m or not -tolerance_m <= s <= np.hypot(*(p1 - p0)) + tolerance_m:
                    continue
                q0, _ = new[other.id]
                # the end on my (new) line where it meets the other's new line
                ends[k] = ends[k] + mine * float(((q0 - ends[k])[0] * along[1] - (q0 - ends[k])[1] * along[0]) / cross)
                break
        if wall.id in moved or any(not np.allclose(e, o) for e, o in zip(ends, (a, b))):
            wall = dataclasses.replace(wall, start=[float(v) for v in ends[0]], end=[float(v) for v in ends[1]])
        out.append(wall)
    return out


def measure_walls(chunks, walls: list[Wall], openings: list[Opening], rasters: dict[str, ElevationRaster],
                  params: OpeningParams = OpeningParams(), report=None) -> tuple[list[Wall], dict]:
    """The walls with the one-sided ones measured from their reveals (see the module's steps).
    chunks() gives the stream of (n, 3) float32 point chunks (called only when there is something to
    measure). Returns (walls, {"walls": {wall id: what was measured or why not}, "summary": counts})."""
    diag: dict[str, dict] = {}
    targets = _targets(walls, openings, rasters, diag)
    with_openings = [t for t in targets if t.openings]
    # no pass over the points when no one-sided wall has an opening
    samples = opening_points(chunks(), with_openings, params.reveal_max_depth_m, report) if with_openings else {}
    thickness: dict[str, float] = {}
    for k, t in enumerate(with_openings):
        points = [samples.get((k, j), np.zeros((0, 3))) for j in range(len(t.openings))]
        glass = glass_depth([(p, o) for p, o in zip(points, t.openings) if o.kind == "window"],
                            params.reveal_max_depth_m, int(params.min_reveal_points))
        reveals = [{"id": o.id, "kind": o.kind,
                    "surfaces": opening_reveals(p, o, params.reveal_max_depth_m, params.reveal_band_m,
                                                int(params.min_reveal_points), glass if o.kind == "window" else None),
                    "glass_m": None if glass is None or o.kind != "window" else round(glass, 4)}
                   for p, o in zip(points, t.openings)]
        value, used = wall_thickness(reveals, params.reveal_min_surfaces, params.reveal_agreement_m)
        diag[t.wall.id] = {"measured": value is not None, **used, "openings": reveals}
        if value is not None:
            thickness[t.wall.id] = round(value, 3)   # mm: what a scan can tell
    for t in targets:
        if not t.openings:
            diag[t.wall.id] = {"measured": False, "reason": "no window or door in it"}
    # exterior walls without a measurement: as thick as the measured exterior walls of the storey
    # (else of the building), when at least two of them agree
    measured_ext = [(t.wall.storey_id, thickness[t.wall.id]) for t in targets
                    if t.wall.id in thickness and t.wall.is_external]
    borrowed: dict[str, float] = {}
    for t in targets:
        if t.wall.id in thickness or not t.wall.is_external:
            continue
        for where, pool in (("its storey", [v for s, v in measured_ext if s == t.wall.storey_id]),
                            ("the building", [v for _, v in measured_ext])):
            agreeing = agreeing_thickness(pool, params.reveal_agreement_m)
            if agreeing is not None:
                borrowed[t.wall.id] = round(agreeing[0], 3)
                diag[t.wall.id]["assumed_from"] = f"median of {agreeing[1]} agreeing exterior walls measured on {where}"
                break
    moved, changed = {}, {}
    for t in targets:
        new_t = thickness.get(t.wall.id, borrowed.get(t.wall.id, t.half_thickness * 2))
        # an assumed thickness is never less than the frame-ended reveals show
        new_t = round(max(new_t, diag[t.wall.id].get("at_least_m", 0.0)), 3)
        # the inner face stays: the axis moves by half the change, away from the seen side
        if abs(new_t - t.wall.thickness) > 1e-9:    # (a re-run finds the walls as it left them)
            shift = t.normal * t.side * (t.wall.thickness - new_t) / 2
            moved[t.wall.id] = (np.asarray(t.wall.start) + shift, np.asarray(t.wall.end) + shift)
        assumed = [a for a in t.wall.assumed if a != "thickness"]
        if t.wall.id not in thickness:
            assumed = ["thickness", *assumed]
        changed[t.wall.id] = dict(thickness=float(new_t), assumed=assumed)
        diag[t.wall.id]["thickness_m"] = round(float(new_t), 4)
    out = [dataclasses.replace(w, **changed[w.id]) if w.id in changed else w for w in walls]
    out = rejoin_walls(out, moved)
    summary = {"measured": len(thickness), "assumed_from_measured": len(borrowed),
               "assumed_default": len(targets) - len(thickness) - len(borrowed)}
    return out, {"walls": diag, "summary": summary}


def run(points: PointCloud, walls: list[Wall], openings: list[Opening],
        elevation_rasters: dict[str, ElevationRaster], params: Params, ctx: StageContext) -> StageResult:
    """Walls seen from one side get their thickness and axis from their reveals (parameters
    `openings`, reveal_*). Returns products {"walls": [Wall]}; diagnostics per wall (measured, the
    reveal depths per opening, or why not); a warning saying how many were measured and assumed."""
    total = max(len(points), 1)
    out, diag = measure_walls(lambda: points.chunks(params.io.chunk_points),
                              walls, openings, elevation_rasters, params.openings,
                              report=lambda done: ctx.report(done / total))
    s = diag["summary"]
    n = s["measured"] + s["assumed_from_measured"] + s["assumed_default"]
    warnings = []
    if n:
        warnings.append(f"walls seen from one side: {s['measured']} of {n} measured from their window and door "
                        f"reveals, {s['assumed_from_measured']} assumed as thick as the measured exterior walls, "
                        f"{s['assumed_default']} at the default thickness (no reveal seen)")
    return StageResult({"walls": out}, diag, warnings)
