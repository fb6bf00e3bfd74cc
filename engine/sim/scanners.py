"""Other scanner models than the static TLS of `scanner.py`, for the same buildings (opt-in).

`scanner.scan_building` is one model: a tripod TLS with a 0.5 deg (or 1 deg) step and 2-4 mm of
range noise, its stations in the file. The engine is measured on scans of other scanners too, so
this module scans the same truth and scene in two more ways:

- "phase shift" (`PhaseShiftSpec`): a phase-shift TLS on the same stations with a fine step
  (0.1-0.2 deg). Its sweep is thinned to a random share of its rays (a full 0.15 deg sweep is
  2.4 M rays a station; users subsample such scans), so the points lie in no scan-line pattern.
  Mixed pixels come from the beam's footprint: each ray's partner, a fraction of a step beside it,
  is cast too, and where the two ranges part at a depth edge the return lies between them (a
  phase-shift scanner averages what its footprint sees), which is far more often than a
  time-of-flight scanner's. Short range: returns thin out from 20-40 m, none beyond 40-80 m.
- "handheld" (`HandheldSpec`): a mobile SLAM scanner carried along a walk from outside through
  the entrance, into every room through its doors (and up and down the stairwells), and back out.
  Each pose on the walk (every `pose_step_m`) sweeps a coarse sphere of rays in a random
  orientation (the spinning, swaying head), so the points follow the path: dense near it, thin
  far from it, none beyond 15-25 m. Range noise 1-3 cm; the trajectory drifts (a random walk of a
  few cm and a fraction of a degree of heading over the walk), so a wall seen at two times of the
  walk comes out slightly doubled or bent. The file has no station poses (`PointCloud.stations`
  None, no `scan_index`).

`survey_spec(seed, storeys, site, scanner)` gives the building of `scanner.realistic_spec` and the
scan of the named scanner; `simulate_survey` makes both. "tls" is `realistic_spec` itself, byte for
byte (this module adds nothing to `scanner.py`, whose hash keys the cached test buildings).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from shapely.geometry import Point, Polygon

from cloud2ifc.engine.model import Building, PointCloud
from cloud2ifc.engine.sim.scanner import (SOLID, BuildingSpec, ScanSpec, Scene, _rotation_xyz, _tile_order, cast_rays,
                                          make_building, make_scene, ray_directions, realistic_spec,
                                          registered_stations, registration_errors, scanner_returns,
                                          scanner_stations)

#: The scanner models `survey_spec` makes.
SCANNERS = ("tls", "phase shift", "handheld")


@dataclass(frozen=True)
class PhaseShiftSpec:
    """A phase-shift TLS survey: `scan` (stations, noise, ranges, registration as `ScanSpec` says;
    its angular_step_deg the fine step) with each sweep thinned to `rays_per_station` random rays
    (all of them when the sweep has fewer), and mixed pixels from the beam footprint: a partner ray
    `footprint_steps` steps beside each ray (in a random direction) is cast for a
    `scan.mixed_pixel_probability` share of the rays, and where it reaches `scan.mixed_pixel_min_gap_m`
    or more farther, the return lies uniformly between the two ranges."""

    scan: ScanSpec
    rays_per_station: int = 300_000
    footprint_steps: float = 0.7


@dataclass(frozen=True)
class HandheldSpec:
    """A handheld SLAM survey of a building.

    seed: the walk's sway, the head's orientation, noise and drift; carry_height_m: the scanner
    above the floor; pose_step_m: distance walked between poses; angular_step_deg: the step of each
    pose's sweep (a whole sphere, turned at random per pose); range_noise_m: standard deviation of
    the range noise; min_range_m / max_range_m: nearer / farther returns are dropped;
    range_half_return_m: range at which half of the returns are lost (0.5 ** ((r / R) ** 2));
    drift_m: standard deviation of the trajectory's plan drift at the end of the walk (half of it
    vertically), drift_deg: of its heading drift (both random walks from zero at the start);
    sway_m: the carrier's side-to-side sway off the planned path; glass_return_fraction: as ScanSpec.
    """

    seed: int = 0
    carry_height_m: float = 1.3
    pose_step_m: float = 0.25
    angular_step_deg: float = 3.0
    range_noise_m: float = 0.02
    min_range_m: float = 0.4
    max_range_m: float = 20.0
    range_half_return_m: float | None = 15.0
    drift_m: float = 0.04
    drift_deg: float = 0.15
    sway_m: float = 0.1
    glass_return_fraction: float = 0.03


def survey_spec(seed: int, storeys: int = 2, site: str | None = None, scanner: str = "tls"
                ) -> tuple[BuildingSpec, ScanSpec | PhaseShiftSpec | HandheldSpec]:
    """The building of `realistic_spec(seed, storeys, site)` and its survey by `scanner` (SCANNERS):
    "tls" is realistic_spec's own; "phase shift" keeps its stations, registration error and stray
    points with a 0.1-0.2 deg step, 1-2 mm + 0.2-0.6 mm/m of range noise, mixed pixels at 60-95 %
    of the depth edges, half the returns lost at 20-40 m and none beyond 40-80 m; "handheld" walks
    the building with 1-3 cm of range noise, 15-25 m of range, 2-6 cm and 0.05-0.3 deg of drift.
    The scanner's levels are drawn from their own stream of `seed` (the building's stay the same)."""
    spec, scan = realistic_spec(seed, storeys, site)
    if scanner == "tls":
        return spec, scan
    rng = np.random.default_rng([seed, 211])
    if scanner == "phase shift":
        fine = replace(scan, angular_step_deg=float(rng.uniform(0.1, 0.2)), coarse_station_fraction=0.0,
                       range_noise_m=float(rng.uniform(0.001, 0.002)),
                       range_noise_per_m=float(rng.uniform(0.0002, 0.0006)),
                       range_half_return_m=float(rng.uniform(20, 40)), max_range_m=float(rng.uniform(40, 80)),
                       mixed_pixel_probability=float(rng.uniform(0.6, 0.95)))
        return spec, PhaseShiftSpec(fine)
    if scanner == "handheld":
        half = float(rng.uniform(10, 15))
        return spec, HandheldSpec(seed=seed, range_noise_m=float(rng.uniform(0.01, 0.03)),
                                  max_range_m=float(rng.uniform(15, 25)), range_half_return_m=half,
                                  drift_m=float(rng.uniform(0.02, 0.06)), drift_deg=float(rng.uniform(0.05, 0.3)))
    raise ValueError(f"scanner must be one of {SCANNERS}, got {scanner!r}")


def simulate_survey(spec: BuildingSpec, scan: ScanSpec | PhaseShiftSpec | HandheldSpec
                    ) -> tuple[PointCloud, Building]:
    """Make the building of `spec` and scan it with the scanner `scan` describes; (cloud, truth)."""
    from cloud2ifc.engine.sim.scanner import scan_building
    truth = make_building(spec)
    scene = make_scene(truth, spec)
    if isinstance(scan, PhaseShiftSpec):
        return phase_shift_scan(truth, scan, scene), truth
    if isinstance(scan, HandheldSpec):
        return handheld_scan(truth, scan, scene), truth
    return scan_building(truth, scan, scene), truth


# ------------------------------------------------------------------------------------------
# Phase-shift TLS
# ------------------------------------------------------------------------------------------
def phase_shift_scan(truth: Building, survey: PhaseShiftSpec, scene: Scene) -> PointCloud:
    """The phase-shift survey of `truth` (see PhaseShiftSpec; deterministic for its scan's seed):
    every station's fine sweep thinned, cast, given footprint mixed pixels and the station's
    noise, range limits and registration error. Stray and glitch points are left out (a short-range
    scanner records no returns from hundreds of metres). PointCloud as `scan_building`'s."""
    scan = survey.scan
    stations = scanner_stations(truth, scan, scene)
    rng = np.random.default_rng([scan.seed, 213])
    effects = np.random.default_rng([scan.seed, 217])
    rotations, translations = registration_errors(scan, len(stations))
    # the footprint's mixed pixels are made here: scanner_returns must not add its own
    plain = replace(scan, mixed_pixel_probability=0.0)
    step_rad = math.radians(scan.angular_step_deg)
    chunks, station_idx, intensity = [], [], []
    tile = 48
    for s_i, origin in enumerate(stations):
        grid = ray_directions(scan.angular_step_deg, scan.elevation_min_deg,
                              float(rng.uniform(0, scan.angular_step_deg)))
        n_el, n_az = grid.shape[:2]
        order = _tile_order(n_el, n_az, tile)
        # thinned in tile order, so that neighbouring rays still share their culling cones
        order = order[rng.random(len(order)) < survey.rays_per_station / len(order)]
        dirs = grid.reshape(-1, 3)[order]
        keys = rng.random(len(dirs))
        t, _, cos = cast_rays(scene, origin, dirs, max_range_m=scan.max_range_m,
                              glass_return_fraction=scan.glass_return_fraction, ray_keys=keys,
                              tile_rays=tile * tile)
        t = footprint_mixed_pixels(scene, origin, dirs, t, cos, step_rad * survey.footprint_steps,
                                   scan.mixed_pixel_probability, scan.mixed_pixel_min_gap_m, effects,
                                   scan.max_range_m)
        points, ok = scanner_returns(origin, dirs, t, cos, order, (n_el, n_az), scan.angular_step_deg, plain,
                                     rng, effects, rotations[s_i], translations[s_i])
        chunks.append(points.astype(np.float32))
        station_idx.append(np.full(len(points), s_i, dtype=np.uint16))
        intensity.append((0.2 + 0.8 * cos[ok]).astype(np.float32))
    return PointCloud(np.concatenate(chunks).reshape(-1, 3), origin=np.asarray(truth.origin, np.float64),
                      intensity=np.concatenate(intensity), scan_index=np.concatenate(station_idx),
                      source=f"synthetic phase-shift TLS: {truth.name}, {len(stations)} stations",
                      stations=registered_stations(stations, translations))


def footprint_mixed_pixels(scene: Scene, origin: np.ndarray, dirs: np.ndarray, t: np.ndarray, cos: np.ndarray,
                           offset_rad: float, probability: float, min_gap_m: float, rng: np.random.Generator,
                           max_range_m: float) -> np.ndarray:
    """Ranges with mixed pixels from the beam footprint: for a `probability` share of the rays that
    hit, a partner ray `offset_rad` beside it (in a random direction across the ray) is cast; where
    it reaches at least `min_gap_m` plus three times what a continuous surface at the ray's
    incidence gives farther (or nothing within range: the sky beyond a roof edge counts as the
    range limit), the ray's range becomes a uniform draw between its own and the partner's."""
    out = t.copy()
    pick = np.flatnonzero(np.isfinite(t) & (rng.random(len(t)) < probability))
    if len(pick) == 0:
        return out
    d = dirs[pick]
    # two unit vectors across each ray, then a random direction between them
    helper = np.where(np.abs(d[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    a = np.cross(d, helper)
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b = np.cross(d, a)
    phi = rng.uniform(0, 2 * np.pi, len(pick))[:, None]
    partner = d + offset_rad * (np.cos(phi) * a + np.sin(phi) * b)
    partner /= np.linalg.norm(partner, axis=1, keepdims=True)
    t_partner, _, _ = cast_rays(scene, origin, partner, max_range_m=max_range_m, glass_return_fraction=0.0)
    t_partner = np.minimum(t_partner, max_range_m)
    c = np.clip(cos[pick], 1e-3, 1.0)
    continuous = 3.0 * t[pick] * offset_rad * np.sqrt(1.0 - c * c) / c
    edge = t_partner - t[pick] >= min_gap_m + continuous
    hit = pick[edge]
    out[hit] += rng.random(len(hit)) * (t_partner[edge] - t[hit])
    return out


# ------------------------------------------------------------------------------------------
# Handheld SLAM scanner
# ------------------------------------------------------------------------------------------
def handheld_scan(truth: Building, survey: HandheldSpec, scene: Scene) -> PointCloud:
    """The handheld survey of `truth` along `walk_path` (see HandheldSpec; deterministic for its seed).
    Returns a PointCloud with no stations and no scan index (a SLAM scanner's export), intensity
    from the incidence angle as `scan_building`'s."""
    rng = np.random.default_rng([survey.seed, 223])
    poses = walk_poses(walk_path(truth, survey.carry_height_m), survey.pose_step_m, survey.sway_m, rng)
    # a pose in a slab, a wall or furniture on the way (a stair, a door) sees through it: not recorded
    poses = poses[~inside_boxes(scene, poses)]
    drift_t, drift_yaw = trajectory_drift(len(poses), survey.drift_m, survey.drift_deg, rng)
    sweep = ray_directions(survey.angular_step_deg, -90.0 + survey.angular_step_deg / 2)
    n_el, n_az = sweep.shape[:2]
    tile = 16
    base = sweep.reshape(-1, 3)[_tile_order(n_el, n_az, tile)]
    # the same return rules as a TLS station, without its mixed pixels, registration and coarse sweeps
    returns = ScanSpec(seed=survey.seed, range_noise_m=survey.range_noise_m, min_range_m=survey.min_range_m,
                       max_range_m=survey.max_range_m, range_half_return_m=survey.range_half_return_m)
    start = poses[0]
    chunks, intensity = [], []
    for i, pose in enumerate(poses):
        head = _rotation_xyz(*rng.uniform(-math.pi, math.pi, 3))
        dirs = base @ head.T
        t, _, cos = cast_rays(scene, pose, dirs, max_range_m=survey.max_range_m,
                              glass_return_fraction=survey.glass_return_fraction, ray_keys=rng.random(len(dirs)),
                              tile_rays=tile * tile)
        # the drifted trajectory: the pose turned about the walk's start and shifted, its points with it
        turn = _rotation_xyz(0.0, 0.0, drift_yaw[i])
        placed = start + (pose - start) @ turn.T + drift_t[i]
        points, ok = scanner_returns(placed, dirs @ turn.T, t, cos, np.arange(len(dirs)), (1, len(dirs)),
                                     survey.angular_step_deg, returns, rng, rng)
        chunks.append(points.astype(np.float32))
        intensity.append((0.2 + 0.8 * cos[ok]).astype(np.float32))
    return PointCloud(np.concatenate(chunks).reshape(-1, 3), origin=np.asarray(truth.origin, np.float64),
                      intensity=np.concatenate(intensity),
                      source=f"synthetic handheld SLAM: {truth.name}, {len(poses)} poses on a "
                             f"{np.linalg.norm(np.diff(poses, axis=0), axis=1).sum():.0f} m walk")


def trajectory_drift(n_poses: int, drift_m: float, drift_deg: float, rng: np.random.Generator
                     ) -> tuple[np.ndarray, np.ndarray]:
    """(translations (n, 3) m, headings (n,) rad): random walks from zero whose standard deviation
    at the last pose is `drift_m` in plan (half of it vertically) and `drift_deg` in heading."""
    scale = 1.0 / math.sqrt(max(n_poses, 1))
    steps = rng.normal(0.0, 1.0, (n_poses, 3)) * scale * drift_m * np.array([1.0, 1.0, 0.5])
    yaw = rng.normal(0.0, 1.0, n_poses) * scale * math.radians(drift_deg)
    steps[0], yaw[0] = 0.0, 0.0
    return np.cumsum(steps, axis=0), np.cumsum(yaw)


def walk_poses(path: np.ndarray, step_m: float, sway_m: float, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) poses every `step_m` along the polyline `path` (k, 3), each swayed across the path in
    plan by a smooth random offset of about `sway_m` (a slow sine of random phase)."""
    seg = np.diff(path, axis=0)
    length = np.linalg.norm(seg, axis=1)
    seg, length = seg[length > 1e-9], length[length > 1e-9]
    starts = path[:-1][np.linalg.norm(np.diff(path, axis=0), axis=1) > 1e-9]
    at = np.concatenate([[0.0], np.cumsum(length)])
    s = np.arange(0.0, at[-1], step_m)
    k = np.clip(np.searchsorted(at, s, side="right") - 1, 0, len(seg) - 1)
    poses = starts[k] + seg[k] * ((s - at[k]) / length[k])[:, None]
    across = np.column_stack([-seg[k, 1], seg[k, 0]]) / np.maximum(np.hypot(seg[k, 0], seg[k, 1]), 1e-9)[:, None]
    phase = rng.uniform(0, 2 * np.pi)
    poses[:, :2] += across * (sway_m * np.sin(s / 1.7 + phase))[:, None]
    return poses


def walk_path(truth: Building, carry_height_m: float = 1.3, threshold_m: float = 0.7) -> np.ndarray:
    """(k, 3) waypoints of a walk through the building: from `threshold_m` outside the entrance
    door (a door of the ground storey with no room on one side), depth first into every room
    reached through doors (from `threshold_m` before a door to `threshold_m` beyond it, then to
    the room's inner point) and through the stairwells (straight up or down the void's centre to
    the storey above or below), back the same way, and out of the entrance. Rooms reached by
    neither are not walked (they are not scanned). ValueError without an entrance door."""
    storeys = {st.id: st for st in truth.storeys}
    rooms = [(sp, Polygon(sp.outline)) for sp in truth.spaces]

    def room_at(xy, storey_id):
        p = Point(xy)
        return next((i for i, (sp, poly) in enumerate(rooms) if sp.storey_id == storey_id and poly.contains(p)), None)

    def height(storey_id):
        return storeys[storey_id].elevation + carry_height_m

    links: dict[int | None, list[tuple[int | None, list[list[float]]]]] = {}
    walls = {w.id: w for w in truth.walls}
    for o in truth.openings:
        w = walls.get(o.wall_id)
        if o.kind != "door" or w is None:
            continue
        centre = np.asarray(w.start) + w.direction * o.u_center_m
        side = w.normal * (w.thickness / 2 + threshold_m)
        a, b = room_at(centre + side, w.storey_id), room_at(centre - side, w.storey_id)
        if a == b or (a is None and w.storey_id != truth.storeys[0].id):
            continue
        z = height(w.storey_id)
        through = [[*(centre + side), z], [*centre, z], [*(centre - side), z]]
        links.setdefault(a, []).append((b, through))
        links.setdefault(b, []).append((a, through[::-1]))
    ordered = sorted(truth.storeys, key=lambda st: st.elevation)
    for below, above in zip(ordered, ordered[1:]):
        stairs = [Polygon(v).centroid for sl in truth.slabs if sl.storey_id == above.id for v in sl.voids]
        pairs = [(room_at((c.x, c.y), below.id), room_at((c.x, c.y), above.id), (c.x, c.y), (c.x, c.y))
                 for c in stairs]
        pairs = [q for q in pairs if q[0] is not None and q[1] is not None] or [_stair_between(rooms, below.id,
                                                                                             above.id)]
        for a, b, foot, head in pairs:
            if a is None:
                continue
            stair = [[*foot, height(below.id)], [*head, height(above.id)]]
            links.setdefault(a, []).append((b, stair))
            links.setdefault(b, []).append((a, stair[::-1]))
    if None not in links:
        raise ValueError(f"{truth.name}: no entrance door (a ground-storey door with no room on one side) to walk in by")

    def inner(i):
        sp, poly = rooms[i]
        p = poly.buffer(-0.6).representative_point() if not poly.buffer(-0.6).is_empty else poly.representative_point()
        return [p.x, p.y, height(sp.storey_id)]

    entrance = links[None][0]
    path = [entrance[1][0]]
    seen = {None}

    def visit(i, came_by):
        seen.add(i)
        path.extend(came_by + [inner(i)])
        for j, through in links.get(i, []):
            if j not in seen:
                visit(j, through)
                path.extend(through[::-1] + [inner(i)])

    visit(entrance[0], entrance[1])
    path.extend(entrance[1][::-1])
    return np.asarray(path, np.float64)


def _stair_between(rooms: list, below_id: str, above_id: str) -> tuple:
    """Where the walk climbs from storey `below_id` to `above_id` when no stairwell links them (the
    simulated buildings have no stairs unless asked): straight up where a room below and a room
    above overlap most, else from the nearest points of the two nearest rooms (a split-level wing's
    half flight). (room below, room above, plan foot, plan head); (None, ...) without rooms."""
    from shapely.ops import nearest_points
    low = [(i, poly) for i, (sp, poly) in enumerate(rooms) if sp.storey_id == below_id]
    high = [(i, poly) for i, (sp, poly) in enumerate(rooms) if sp.storey_id == above_id]
    if not low or not high:
        return None, None, None, None
    (a, pa), (b, pb) = max(((p, q) for p in low for q in high),
                           key=lambda pq: (pq[0][1].intersection(pq[1][1]).area, -pq[0][1].distance(pq[1][1])))
    shared = pa.intersection(pb)
    if shared.area > 1.0:
        c = shared.buffer(-0.3).representative_point() if not shared.buffer(-0.3).is_empty \
            else shared.representative_point()
        return a, b, (c.x, c.y), (c.x, c.y)
    foot, head = nearest_points(pa.buffer(-0.5), pb.buffer(-0.5))
    return a, b, (foot.x, foot.y), (head.x, head.y)


def inside_boxes(scene: Scene, points: np.ndarray, margin_m: float = 0.05) -> np.ndarray:
    """(n,) bool: whether each point lies within `margin_m` of the inside of a solid box of `scene`."""
    inside = np.zeros(len(points), bool)
    solid = np.flatnonzero(scene.material == SOLID)
    for start in range(0, len(points), 256):
        p = points[start:start + 256]
        local = np.einsum("kji,nki->nkj", scene.axes[solid], p[:, None, :] - scene.centres[solid][None])
        inside[start:start + 256] = np.all(np.abs(local) <= scene.half_sizes[solid] + margin_m, axis=2).any(axis=1)
    return inside
