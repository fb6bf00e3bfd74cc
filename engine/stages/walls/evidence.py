"""Free-space evidence for the storey-wide selection: where the scanners stood and what their rays crossed.

1. `scan_stations`: one position per scan (scan_index), as the file gives it (E57 scan poses, a PCD
   VIEWPOINT, the simulator's stations) when it is plausible (inside the plan box of its own
   points: a scanner sees all round itself), else estimated from the scan's floor points: the floor
   is densest around the scanner's feet (the density falls with the cube of the distance), so the
   peaks of the blurred floor density are the stations, an assumed scanner height above the floor.
   A scan with several peaks is several stations merged into one cloud: its peaks stand in rooms
   (seeds), but which point which station saw is unknown, so it casts no rays.
2. `ray_free_space`: space the light crossed is empty. A subsample of the station-to-point rays is
   sampled every `step_m`, stopping short of the point, and the samples at a storey's wall height
   are counted into the plan grid (np.repeat and bincount, no loop over points): the cells the rays
   crossed in the band (free space), and the cells crossed just above the floor and just below the
   ceiling (a candidate crossed at both along most of its length is no wall: a door lets light
   through low, a window or glazing to the floor lower down, but neither up to the ceiling).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from cloud2ifc.engine.model import PointCloud, Storey


@dataclass
class Stations:
    """Scanner positions (S, 3) in the local frame, row k the station of scan k's rays (NaN: unknown,
    or a scan of several stations), which were estimated, every station found (seeds, (k, 3)) and
    what was assumed."""

    positions: np.ndarray
    estimated: np.ndarray
    seeds: np.ndarray
    warnings: list[str] = field(default_factory=list)


def scan_stations(points: PointCloud, storeys: list[Storey], sample_points: int = 400_000,
                  cell_m: float = 0.1, blur_m: float = 1.0, floor_band_m: float = 0.1,
                  scanner_height_m: float = 1.5, min_floor_points: int = 200, min_peak: float = 0.5,
                  peak_spacing_m: float = 3.0) -> Stations:
    """Each scan's station: the file's (PointCloud.stations) when it lies inside the 2-98 % plan box
    of the scan's own points, else the peaks of the scan's floor-point density (points within
    `floor_band_m` of the elevation of the storey holding most of them) on a `cell_m` grid blurred
    by `blur_m` (`density_peaks`: at least `min_peak` of the highest, `peak_spacing_m` apart),
    `scanner_height_m` above that floor (assumed). A scan with fewer than `min_floor_points` floor
    points (of `sample_points` points looked at in all) gets no station."""
    scans = points.scan_index if points.scan_index is not None else np.zeros(len(points), np.uint16)
    step = max(1, len(points) // sample_points)
    xyz, scans = points.xyz[::step].astype(np.float64), scans[::step]
    n = int(scans.max()) + 1 if len(scans) else 0
    given = np.full((n, 3), np.nan)
    if points.stations is not None:
        m = min(n, len(points.stations))
        given[:m] = points.stations[:m]
    positions, estimated, seeds, warnings = np.full((n, 3), np.nan), np.zeros(n, bool), [], []
    refused = merged = 0
    elevations = np.array([s.elevation for s in storeys])
    for k in np.unique(scans):
        own = xyz[scans == k]
        lo, hi = np.quantile(own[:, :2], [0.02, 0.98], axis=0)
        if not np.isnan(given[k]).any():
            if np.all(given[k, :2] >= lo) and np.all(given[k, :2] <= hi):
                positions[k] = given[k]
                seeds.append(given[k])
                continue
            refused += 1
        if not len(elevations):
            continue
        near = np.abs(own[:, 2][:, None] - elevations[None, :]) <= floor_band_m
        found = []   # (x, y, z, peak density) on every storey's floor
        for floor in np.flatnonzero(near.sum(axis=0) >= min_floor_points):
            # the feet of walls and furniture are no floor: dense, but not round the scanner
            upright = own[(own[:, 2] > elevations[floor] + 2 * floor_band_m) & (own[:, 2] < elevations[floor] + 1.0), :2]
            peaks, heights = density_peaks(own[near[:, floor], :2], cell_m, blur_m, min_peak, peak_spacing_m,
                                           upright)
            found += [[x, y, elevations[floor] + scanner_height_m, h] for (x, y), h in zip(peaks, heights)]
        if not found:
            continue
        found = np.array(found)
        found = found[found[:, 3] >= min_peak * found[:, 3].max(), :3]
        seeds += list(found)
        estimated[k] = True
        if len(found) == 1:
            positions[k] = found[0]
        else:
            merged += 1
    if refused:
        warnings.append(f"{refused} scanner position(s) the file gives lie outside their scan's points: "
                        "estimated from the data instead")
    if estimated.any():
        warnings.append(f"scanner stations estimated from the floor-point density for {int(estimated.sum())} of {n} "
                        f"scan(s) (the file gives none), {scanner_height_m:g} m above the floor (assumed)")
    if merged:
        warnings.append(f"{merged} scan(s) hold several stations merged into one cloud: their stations mark rooms, "
                        "their rays are not used as free-space evidence")
    return Stations(positions, estimated, np.array(seeds, dtype=np.float64).reshape(-1, 3), warnings)


def density_peaks(xy: np.ndarray, cell_m: float, blur_m: float, min_peak: float, spacing_m: float,
                  masked: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """((k, 2) plan positions, (k,) densities) where the points' density (the cells holding any of
    `masked`, (m, 2), left out), blurred by a Gaussian of `blur_m`, has a local maximum over
    `spacing_m` of at least `min_peak` of the highest."""
    lo = xy.min(axis=0) - 3 * blur_m
    ij = np.floor((xy - lo) / cell_m).astype(np.int64)
    shape = ij.max(axis=0) + int(np.ceil(3 * blur_m / cell_m)) + 1
    counts = np.bincount(ij[:, 1] * shape[0] + ij[:, 0], minlength=int(shape[0] * shape[1]))
    if masked is not None and len(masked):
        mij = np.floor((masked - lo) / cell_m).astype(np.int64)
        ok = (mij >= 0).all(axis=1) & (mij[:, 0] < shape[0]) & (mij[:, 1] < shape[1])
        counts[mij[ok, 1] * shape[0] + mij[ok, 0]] = 0
    image = counts.reshape(shape[1], shape[0]).astype(np.float32)
    blurred = cv2.GaussianBlur(image, (0, 0), blur_m / cell_m)
    size = 2 * int(spacing_m / (2 * cell_m)) + 1
    local_max = blurred >= cv2.dilate(blurred, np.ones((size, size), np.uint8))
    rows, cols = np.nonzero(local_max & (blurred >= min_peak * blurred.max()) & (blurred > 0))
    return lo + (np.column_stack([cols, rows]) + 0.5) * cell_m, blurred[rows, cols] / cell_m ** 2


def station_storeys(positions: np.ndarray, storeys: list[Storey], grid, inside: list[np.ndarray]) -> np.ndarray:
    """(k,) the storey index each station of `positions` (k, 3) stands in, -1 for none (outside the
    building): its height between the storey's floor and ceiling, on the storey's cover `inside[s]`
    (bool on `grid`); or, on no cover of a storey at its height but on another storey's (the
    building's footprint), the storey at its height: a room whose ceiling the slabs stage lost is
    missing from its storey's cover, yet a scanner standing in it at that height stands in that
    storey."""
    home = np.full(len(positions), -1)
    if not len(positions) or not storeys:
        return home
    flat, ok = grid.cell_index(positions[:, 0], positions[:, 1])
    on = np.array([np.where(ok, cover.ravel()[np.where(ok, flat, 0)], False) for cover in inside])   # (storeys, k)
    z = positions[:, 2]
    at_height = np.array([(s.elevation < z) & (z < s.elevation + s.height) for s in storeys])
    in_building = on.any(axis=0)
    for s in range(len(storeys)):   # the last storey matching wins, as the storeys are ordered upwards
        home[at_height[s] & on[s]] = s
    lost = (home < 0) & in_building & (at_height.sum(axis=0) == 1)
    home[lost] = np.argmax(at_height[:, lost], axis=0)
    return home


@dataclass
class RayCounts:
    """Per storey, (rows, cols) counts on the plan grid of ray samples in its wall band from its own
    stations (`band_room`: rays that light a room), and from all stations just above its floor
    (`low`) and just below its ceiling (`top`)."""

    band_room: list[np.ndarray]
    low: list[np.ndarray]
    top: list[np.ndarray]
    rays: int


def ray_free_space(points: PointCloud, stations: Stations, storeys: list[Storey], grid,
                   inside: list[np.ndarray], max_rays: int = 300_000, step_m: float = 0.1,
                   stop_short_m: float = 0.2, band_margin_m: float = 0.3, low_band_m: tuple[float, float] = (0.15, 0.8),
                   top_band_m: tuple[float, float] = (0.1, 0.35), batch_samples: int = 2_000_000) -> RayCounts:
    """Ray samples counted on `grid` per storey: every `step_m` along up to `max_rays` station-to-point
    rays (an even subsample), ending `stop_short_m` before the point (its own surface and range
    noise are not free space). A sample is in a storey's band when it lies `band_margin_m` above the
    floor and below the ceiling, low when within `low_band_m` above the floor (below window sills),
    top when within `top_band_m` below the ceiling (above door and window heads).
    A station is inside a storey when it stands in the band and on `inside[s]` (bool on `grid`: the
    storey's cover); only its rays count in `band_room`."""
    shape = (grid.rows, grid.cols)
    band_room = [np.zeros(shape, np.int64) for _ in storeys]
    low = [np.zeros(shape, np.int64) for _ in storeys]
    top = [np.zeros(shape, np.int64) for _ in storeys]
    scans = points.scan_index
    known = ~np.isnan(stations.positions[:, 0])
    if scans is None or not known.any() or not storeys:
        return RayCounts(band_room, low, top, 0)
    home = np.full(len(stations.positions), -1)   # the storey a station stands in, -1: none (outside)
    home[known] = station_storeys(stations.positions[known], storeys, grid, inside)
    step = max(1, len(points) // max_rays)
    pick = np.arange(0, len(points), step)
    pick = pick[known[np.minimum(scans[pick], len(known) - 1)] & (scans[pick] < len(known))]
    floors = np.array([s.elevation for s in storeys])
    tops = floors + np.array([s.height for s in storeys])
    origin_all = stations.positions[scans[pick]]
    length_all = np.linalg.norm(points.xyz[pick].astype(np.float64) - origin_all, axis=1)
    count_all = np.maximum(np.floor((length_all - stop_short_m) / step_m).astype(np.int64), 0)
    # batches of rays holding about `batch_samples` samples each: memory bounded however long the rays
    bounds = np.searchsorted(np.cumsum(count_all), np.arange(batch_samples, count_all.sum() + batch_samples,
                                                              batch_samples), side="right")
    rays = int(np.count_nonzero(count_all))
    start = 0
    for end in np.unique(np.maximum(bounds, 1)):
        idx, count, length = pick[start:end], count_all[start:end], length_all[start:end]
        origin = origin_all[start:end]
        start = end
        d = points.xyz[idx].astype(np.float64) - origin
        ray = np.repeat(np.arange(len(idx)), count)
        if not len(ray):
            continue
        first = np.cumsum(count) - count
        t = (np.arange(len(ray)) - first[ray] + 0.5) * step_m / length[ray]
        sample = origin[ray] + d[ray] * t[:, None]
        flat, ok = grid.cell_index(sample[:, 0], sample[:, 1])
        source = home[scans[idx]][ray]
        for s in range(len(storeys)):
            above, below = sample[:, 2] - floors[s], tops[s] - sample[:, 2]
            in_band = ok & (above > band_margin_m) & (below > band_margin_m) & (source == s)
            near_floor = ok & (above > low_band_m[0]) & (above < low_band_m[1])
            near_ceiling = ok & (below > top_band_m[0]) & (below < top_band_m[1])
            for counts, which in ((band_room, in_band), (low, near_floor), (top, near_ceiling)):
                counts[s] += np.bincount(flat[which], minlength=grid.rows * grid.cols).reshape(shape)
    return RayCounts(band_room, low, top, rays)
