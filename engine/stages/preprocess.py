"""Preprocessing: crop, voxel thinning, outlier removal, levelling and the building's dominant direction.

Every function takes (N, 3) float32 local coordinates and returns masks, indices, rotations or angles;
none of them loops over points in Python. The surface orientations behind levelling and the dominant
direction come from `voxel_normals`: a plane fitted to the points of each voxel (from bincount sums,
so the estimate is O(N) and adds up over chunks of a subsample).
"""
from __future__ import annotations

import numpy as np

from cloud2ifc.engine.core.extent import dense_part, extent_summary
from cloud2ifc.engine.core.noise import surface_noise, voxel_planes
from cloud2ifc.engine.core.progress import StageContext
from cloud2ifc.engine.core.spacing import REFERENCE_SPACING_M, count_scale, surface_spacing
from cloud2ifc.engine.core.voxels import voxel_keys, voxel_thin_indices
from cloud2ifc.engine.errors import InputError, NoBuildingError
from cloud2ifc.engine.model import PointCloud
from cloud2ifc.engine.params import Params
from cloud2ifc.engine.products import ScanFrame, StageResult

#: Points a levelling voxel needs for its plane fit at the reference spacing (`core.spacing`), and at
#: the least however sparse the scan (fewer give no plane, only noise).
PLANE_POINTS, MIN_PLANE_POINTS = 10, 5
#: A scan whose flat surfaces spread more than this (m, `core.noise.surface_noise`) is said to be noisy.
NOISY_SCAN_M = 0.008


def run(cloud: PointCloud, params: Params, ctx: StageContext) -> StageResult:
    """Crop, drop far points, thin, drop outliers, level and find the dominant direction (the `preprocess` parameters),
    always from the cloud as read, so that re-running this stage never applies it twice.

    Returns products {"points": the preprocessed cloud, "frame": ScanFrame}; diagnostics: points_in,
    points_out, duplicates (exact repeats found), removed_by_crop/_thinning,
    removed_as_duplicates/_far/_outliers, tilt_deg, floor_z_m,
    levelling_rotation, dominant_direction_deg, direction_histogram, direction_bin_deg,
    point_spacing_m (`surface_spacing`), count_scale (how the point-count thresholds follow it),
    surface_noise_m (`core.noise.surface_noise`: the spread of points across flat surfaces)."""
    p = params.preprocess
    warnings: list[str] = []
    diag: dict = {"points_in": len(cloud), "removed_by_crop": 0, "removed_as_duplicates": 0, "removed_as_far": 0,
                  "removed_by_thinning": 0,
                  "removed_as_outliers": 0, "tilt_deg": 0.0}
    if p.crop_enabled:
        keep = crop_mask(cloud.xyz, (p.crop_min_x, p.crop_min_y, p.crop_min_z), (p.crop_max_x, p.crop_max_y, p.crop_max_z))
        diag["removed_by_crop"] = int(len(cloud) - keep.sum())
        cloud = cloud.subset(keep)
    repeated = exact_duplicates(cloud.xyz)
    diag["duplicates"] = len(repeated)
    if len(repeated):
        said = (f"{len(repeated):,} points are exact duplicates of others (the same scan or station read twice, or "
                f"overlapping exports?)")
        if p.drop_duplicates:
            warnings.append(f"{said}: dropped, {len(cloud) - len(repeated):,} kept")
            diag["removed_as_duplicates"] = len(repeated)
            keep = np.ones(len(cloud), dtype=bool)
            keep[repeated] = False
            cloud = cloud.subset(keep)
        else:
            warnings.append(f"{said}: kept (preprocess.drop_duplicates is off), so point counts weigh them twice")
    near = None   # indices of the points that are not far, when not yet taken
    if p.far_points_removal:
        try:
            keep, far = dense_part(cloud.xyz, p.far_points_cell_m, p.far_points_gap_m, p.far_points_min_share,
                                   p.min_scan_density_m2)
        except ValueError:
            raise NoBuildingError(cloud.source, f"no building here: {extent_summary(cloud.xyz)}; no "
                                                f"{p.far_points_cell_m:g} m cell holds {p.min_scan_density_m2:g} points "
                                                "per m2 of plan, far too sparse for walls (an airborne or terrain "
                                                "scan?)") from None
        diag["removed_as_far"] = far.count
        if far.count:
            warnings.append(far.warning(p.far_points_gap_m))
            # taken with the outlier subset when there is one: one copy of the cloud, not two
            near = np.flatnonzero(keep)
            if p.voxel_m > 0 or not p.outlier_removal:
                cloud, near = cloud.subset(near), None
    ctx.report(0.1)
    if p.voxel_m > 0:
        keep = voxel_thin(cloud.xyz, p.voxel_m)
        diag["removed_by_thinning"] = int(len(cloud) - len(keep))
        cloud = cloud.subset(keep)
    ctx.report(0.3)
    # measured before the outliers go: how many neighbours a point has follows the spacing too
    spacing = surface_spacing(cloud.xyz, near)
    scale = count_scale(spacing)
    diag["point_spacing_m"], diag["count_scale"] = spacing, scale
    # how thick flat surfaces come out (the scanner's noise and drift): the user sees what kind of scan it is
    diag["surface_noise_m"] = noise = surface_noise(cloud.xyz, near)
    if noise > NOISY_SCAN_M:
        warnings.append(f"a noisy scan: floors and ceilings are {100 * noise:.1f} cm thick (one standard deviation; a "
                        f"tripod scanner gives a few mm: a handheld or mobile scanner?): the surface bands follow "
                        f"their own spread")
    if scale < 1:
        warnings.append(f"a sparse scan: {100 * spacing:.1f} cm between points around the typical point (point-count "
                        f"thresholds are set for {100 * REFERENCE_SPACING_M:.1f} cm): they are lowered to "
                        f"{100 * scale:.0f}%")
    if p.outlier_removal:
        # a point and one neighbour at the least: fewer keeps every stray point
        min_neighbours = max(min(2, p.outlier_min_neighbours), p.outlier_min_neighbours * scale)
        keep = outlier_mask(cloud.xyz if near is None else cloud.xyz[near], p.outlier_voxel_m, min_neighbours)
        diag["removed_as_outliers"] = int(len(keep) - keep.sum())
        if near is not None:
            cloud = cloud.subset(near[keep])
        elif not keep.all():
            cloud = cloud.subset(keep)
    ctx.report(0.6)
    if len(cloud) == 0:
        raise InputError(cloud.source, f"no points left after preprocessing: {diag['points_in']} read, "
                                       f"{diag['removed_by_crop']} outside the crop box, {diag['removed_as_outliers']} "
                                       f"isolated (fewer than {p.outlier_min_neighbours} points in their 3x3x3 "
                                       f"neighbourhood of {p.outlier_voxel_m} m voxels)")
    # a plane needs as many points per voxel at any density: the count follows the spacing
    normals, planarity, _, centres = voxel_normals(cloud.xyz, p.normal_voxel_m,
                                                   max(MIN_PLANE_POINTS, int(PLANE_POINTS * scale)))
    rotation = np.eye(3)
    if p.level_frame:
        try:
            rotation, tilt, floor_z = levelling_rotation(normals, planarity, centres,
                                                         max_floor_to_walls_deg=p.level_max_floor_to_walls_deg)
        except ValueError:
            tilt, floor_z = 0.0, None
            warnings.append("no horizontal surface found to level the scan: frame left as read")
        diag["tilt_deg"], diag["floor_z_m"] = tilt, floor_z
        if tilt < p.level_min_tilt_deg:
            rotation = np.eye(3)
        else:
            normals = normals @ rotation.T
            warnings.append(f"scan levelled: its floor was tilted by {tilt:.3f} deg")
    diag["levelling_rotation"] = rotation.tolist()
    try:
        angle, direction_hist = dominant_direction(normals, planarity, p.direction_bin_deg)
    except ValueError:
        angle, direction_hist = 0.0, np.zeros(int(round(90 / p.direction_bin_deg)))
        warnings.append("no walls seen by the direction estimate: building frame = local axes")
    diag["dominant_direction_deg"] = angle
    diag["direction_histogram"] = direction_hist
    diag["direction_bin_deg"] = p.direction_bin_deg
    if not np.allclose(rotation, np.eye(3)):
        cloud = PointCloud(cloud.xyz @ rotation.T.astype(np.float32), cloud.origin, cloud.rgb, cloud.intensity,
                           cloud.scan_index, cloud.source, list(cloud.warnings),
                           None if cloud.stations is None else cloud.stations @ rotation.T)
    diag["points_out"] = len(cloud)
    return StageResult({"points": cloud, "frame": ScanFrame(rotation, float(angle), spacing, float(noise))}, diag, warnings)


def crop_mask(xyz: np.ndarray, box_min: tuple[float, float, float],
              box_max: tuple[float, float, float]) -> np.ndarray:
    """(N,) bool: True for points inside the axis-aligned box [box_min, box_max] (metres, local frame)."""
    lo = np.asarray(box_min, dtype=np.float32)
    hi = np.asarray(box_max, dtype=np.float32)
    return np.all((xyz >= lo) & (xyz <= hi), axis=1)


def exact_duplicates(xyz: np.ndarray) -> np.ndarray:
    """Indices (ascending) of the points that repeat an earlier point exactly (the same float32 x, y
    and z bits); the first of each repeated point is not among them.

    A 64-bit hash of each point's bits, its low bits replaced by the point's index, is sorted (a
    plain sort: several times faster than an argsort), so repeats lie next to each other in file
    order. A run of equal hashes is compared bit for bit with its first point; the few runs that
    mix different points (hash collisions) are sorted out exactly. Memory: about 20 bytes a point."""
    n = len(xyz)
    if n < 2:
        return np.zeros(0, dtype=np.int64)
    bits = np.ascontiguousarray(xyz, dtype=np.float32).view(np.uint32).reshape(-1, 3)
    shift = np.uint64(max(int(n - 1).bit_length(), 1))
    key = bits[:, 0].astype(np.uint64) * np.uint64(0x9E3779B97F4A7C15)
    key ^= bits[:, 1].astype(np.uint64) * np.uint64(0xC2B2AE3D27D4EB4F)
    key ^= bits[:, 2].astype(np.uint64) * np.uint64(0x165667B19E3779F9)
    key >>= shift
    key <<= shift
    key |= np.arange(n, dtype=np.uint64)
    key.sort()
    index = (key & ((np.uint64(1) << shift) - np.uint64(1))).astype(np.int64)
    key >>= shift
    repeat = np.flatnonzero(key[1:] == key[:-1]) + 1     # sorted positions whose hash equals the previous one
    del key
    if len(repeat) == 0:
        return np.zeros(0, dtype=np.int64)
    run_start = np.flatnonzero(np.r_[True, np.diff(repeat) > 1])
    lengths = np.diff(np.r_[run_start, len(repeat)]) + 1
    offsets = np.cumsum(lengths) - lengths
    positions = np.repeat(repeat[run_start] - 1, lengths) + np.arange(lengths.sum()) - np.repeat(offsets, lengths)
    members = index[positions]                       # ascending within each run: its first point leads
    run_of = np.repeat(np.arange(len(lengths)), lengths)
    leader = members[offsets][run_of]
    same = np.ones(len(members), dtype=bool)
    for k in range(3):
        # a column at a time, the leader's value read from the run's own gathered first member: one
        # random gather per column, not two of whole rows (a scan given twice: 5x faster)
        column = np.ascontiguousarray(bits[:, k])[members]
        same &= column == column[offsets][run_of]
    duplicate = same & (members != leader)
    mixed = np.unique(run_of[~same])                 # runs with a collision in them
    if len(mixed):
        pick = np.flatnonzero(np.isin(run_of, mixed))
        rows = np.c_[run_of[pick].astype(np.int64), bits[members[pick]].astype(np.int64)]
        _, first = np.unique(rows, axis=0, return_index=True)
        duplicate[pick] = True
        duplicate[pick[first]] = False
    return np.sort(members[duplicate])


def voxel_thin(xyz: np.ndarray, voxel_m: float) -> np.ndarray:
    """Indices (ascending) of the points kept by voxel thinning: the first point of each voxel of
    edge `voxel_m` metres. voxel_m <= 0 keeps every point."""
    if voxel_m <= 0 or len(xyz) == 0:
        return np.arange(len(xyz))
    return voxel_thin_indices(xyz, voxel_m)


def outlier_mask(xyz: np.ndarray, voxel_m: float = 0.1, min_neighbours: float = 3,
                 chunk_points: int = 262_144) -> np.ndarray:
    """(N,) bool: True for points kept, i.e. whose 3x3x3 voxel neighbourhood (voxels of `voxel_m`
    metres) holds at least `min_neighbours` points, the point itself included.

    One sort of the points' voxel keys (`voxel_keys`: 4 bytes a point on a building-sized grid)
    gives the occupied voxels and their counts; only the voxels holding fewer than
    `min_neighbours` points look at their 26 neighbours (searchsorted among the occupied voxels),
    so memory is O(N) however large the bounding box. The few voxels that fail are then looked up
    for every point, `chunk_points` at a time (a block that stays in the CPU cache).
    """
    n = len(xyz)
    if n == 0:
        return np.zeros(0, dtype=bool)
    keys, dims = voxel_keys(xyz, voxel_m, chunk_points)
    ordered = np.sort(keys)
    starts = np.flatnonzero(np.concatenate([[True], ordered[1:] != ordered[:-1]]))
    voxel = ordered[starts]
    del ordered
    counts = np.diff(np.append(starts, n))
    ok = counts >= min_neighbours
    sparse = np.flatnonzero(~ok)
    if len(sparse):
        key = voxel[sparse].astype(np.int64)
        cz = key % dims[2]
        cy = (key // dims[2]) % dims[1]
        cx = key // (dims[1] * dims[2])
        below, above = (cz > 0).astype(np.int64), (cz < dims[2] - 1).astype(np.int64)
        # the voxel's own column first: the voxels just below and above it are its neighbours in
        # the sorted list, no search needed
        total = counts[sparse].copy()
        prev, after = np.maximum(sparse - 1, 0), np.minimum(sparse + 1, len(voxel) - 1)
        total += np.where((below == 1) & (voxel[prev] == key - 1), counts[prev], 0)
        total += np.where((above == 1) & (voxel[after] == key + 1), counts[after], 0)
        # then the 8 other columns, for the voxels still short of neighbours: a column (dx, dy) is
        # the key range [key - 1, key + 1] shifted by a constant, at most 3 voxels from where
        # its lowest key would be (one search; the shifted keys stay ascending: a fast searchsorted)
        todo = np.flatnonzero(total < min_neighbours)
        for dx, dy in ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)):
            if len(todo) == 0:
                break
            x, y = cx[todo] + dx, cy[todo] + dy
            valid = (x >= 0) & (x < dims[0]) & (y >= 0) & (y < dims[1])
            centre = key[todo] + (dx * dims[1] + dy) * dims[2]
            lo, hi = centre - below[todo], centre + above[todo]
            first = np.searchsorted(voxel, np.clip(lo, 0, None).astype(voxel.dtype))
            for j in range(3):
                at = np.minimum(first + j, len(voxel) - 1)
                total[todo] += np.where(valid & (first + j < len(voxel)) & (voxel[at] <= hi), counts[at], 0)
            todo = todo[total[todo] < min_neighbours]   # enough already: the answer cannot change
        ok[sparse] = total >= min_neighbours
    dropped = voxel[~ok]   # ascending, and few: every point is looked up among them
    keep = np.ones(n, dtype=bool)
    if len(dropped):
        # a 2**16-entry table of the dropped keys' low bits sends only a few points to the search
        candidate = np.zeros(1 << 16, dtype=bool)
        candidate[(dropped & 0xFFFF).astype(np.intp)] = True
        for start in range(0, n, chunk_points):
            part = keys[start:start + chunk_points]
            maybe = np.flatnonzero(candidate[part & 0xFFFF])
            pos = np.minimum(np.searchsorted(dropped, part[maybe]), len(dropped) - 1)
            keep[start + maybe] = dropped[pos] != part[maybe]
    return keep


def voxel_normals(xyz: np.ndarray, voxel_m: float = 0.25, min_points: int = 10,
                  max_points: int = 2_000_000, seed: int = 0
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Plane normals of the points of each voxel of `voxel_m` metres (`core.noise.voxel_planes`).

    At most `max_points` points (a reproducible random subsample) are used. Returns
    (normals (K, 3) unit vectors, planarity (K,) in [0, 1] = 1 - smallest/middle eigenvalue,
    counts (K,) points per voxel, centres (K, 3) mean point of each voxel in metres) for the
    voxels holding at least `min_points` points.
    """
    values, vectors, counts, centres = voxel_planes(xyz, voxel_m, min_points, max_points, seed)
    planarity = 1.0 - values[:, 0] / np.maximum(values[:, 1], 1e-12) if len(values) else np.zeros(0)
    return vectors[:, :, 0], planarity, counts, centres


def levelling_rotation(normals: np.ndarray, planarity: np.ndarray, centres: np.ndarray,
                       max_tilt_deg: float = 15.0, min_planarity: float = 0.9, level_bin_m: float = 0.05,
                       min_floor_share: float = 0.25, inlier_m: float = 0.04,
                       max_floor_to_walls_deg: float = 1.0) -> tuple[np.ndarray, float, float]:
    """The rotation that makes the floor horizontal, from a plane fitted to the floor.

    normals/planarity/centres: from `voxel_normals`. Planar voxels (planarity >= `min_planarity`)
    whose normal lies within `max_tilt_deg` of z are the horizontal surfaces; their mean normal is a
    first up vector. Along it, the voxel centres are binned in `level_bin_m` bins (one vote per
    voxel, so area counts, not point density): the floor is the lowest level holding at least
    `min_floor_share` of the strongest level's voxels (a ceiling is often seen whole and a floor
    half hidden by furniture, so the strongest level can be the ceiling). A plane is then fitted
    to the floor voxels' centres (total least squares, refitted on the centres within `inlier_m`
    of it): its normal spans the whole floor, so it is not biased by noisy local normals.
    A floor stands square to the walls: when the plane's normal leans more than
    `max_floor_to_walls_deg` from the walls' up direction (`walls_up`), that level is sloping
    terrain or a ramp, and the floor is sought again along the walls' up direction, from the
    lowest level up, among the levels that do stand square to the walls (the walls' up itself
    when none does).
    Returns (R (3, 3) so that levelled = xyz @ R.T, tilt_deg of the floor normal from z,
    floor_z_m: the floor's height along the normal). Raises ValueError when no horizontal
    surface is seen.
    """
    walls = walls_up(normals, planarity, min_planarity=min_planarity, max_lean_deg=max_tilt_deg)
    nz = np.abs(normals[:, 2])
    use = (nz >= np.cos(np.radians(max_tilt_deg))) & (planarity >= min_planarity)
    if use.sum() < 3:
        raise ValueError("no horizontal surface found to level the scan")
    normals, centres = normals[use] * np.sign(normals[use, 2:3]), centres[use]
    up = normals.sum(axis=0)
    up /= np.linalg.norm(up)
    # second pass close to the first estimate: voxels mixing floor and wall no longer pull the mean
    close = np.abs(normals @ up) >= np.cos(np.radians(1.0))
    if close.sum() >= 3:
        up = normals[close].sum(axis=0)
        up /= np.linalg.norm(up)
    square = np.cos(np.radians(max_floor_to_walls_deg))
    floor_up, on_floor = _floor_plane(centres, up, level_bin_m, min_floor_share, inlier_m, max_tilt_deg)[0]
    if walls is not None and floor_up @ walls < square:
        levels = _floor_plane(centres, walls, level_bin_m, min_floor_share, inlier_m, max_tilt_deg, max_levels=20)
        floor_up, on_floor = next(((u, f) for u, f in levels if u @ walls >= square), (walls, levels[0][1]))
    up = floor_up
    tilt = float(np.degrees(np.arccos(np.clip(up[2], -1, 1))))
    floor_z = float(np.median(centres[on_floor] @ up)) if on_floor.any() else float((centres @ up).min())
    return _rotation_onto_z(up), tilt, floor_z


def _floor_plane(centres: np.ndarray, up: np.ndarray, level_bin_m: float, min_floor_share: float,
                 inlier_m: float, max_tilt_deg: float, max_levels: int = 1) -> list[tuple[np.ndarray, np.ndarray]]:
    """For each of the lowest `max_levels` levels along `up` holding at least `min_floor_share` of
    the strongest level's voxels: (the normal of the plane fitted to it, the mask of its voxels)."""
    height = centres @ up
    bins = np.floor((height - height.min()) / level_bin_m).astype(np.int64)
    votes = np.bincount(bins)
    smooth = votes + np.concatenate([[0], votes[:-1]]) + np.concatenate([votes[1:], [0]])
    strong = np.nonzero(smooth >= min_floor_share * smooth.max())[0]
    # each level once: the first bin of each run of strong bins, moved to the top of its peak
    starts = strong[np.r_[True, np.diff(strong) > 1]][:max_levels]
    out = []
    for start in starts:
        floor_bin = int(start + np.argmax(smooth[start:start + 3]))
        on_floor = np.abs(bins - floor_bin) <= 1
        normal = up
        for _ in range(3):
            if on_floor.sum() < 3:
                break
            centre = centres[on_floor].mean(axis=0)
            _, spread, vt = np.linalg.svd(centres[on_floor] - centre, full_matrices=False)
            fitted = vt[2] * np.sign(vt[2, 2])
            if spread[1] < 5 * spread[2] or fitted @ up < np.cos(np.radians(max_tilt_deg)):
                break  # a floor too small or too narrow to define a plane: keep the mean normal
            normal = fitted
            on_floor = np.abs((centres - centre) @ normal) <= inlier_m
        out.append((normal, on_floor))
    return out


def walls_up(normals: np.ndarray, planarity: np.ndarray, min_planarity: float = 0.9, max_lean_deg: float = 15.0,
             min_voxels: int = 50, min_second_share: float = 0.05) -> np.ndarray | None:
    """The up direction the walls agree on: the unit vector most nearly perpendicular to the normals
    of the planar voxels leaning less than `max_lean_deg` from vertical (the eigenvector of the
    smallest eigenvalue of their scatter), +z side up. None when fewer than `min_voxels` such voxels
    are seen or they face one direction only (the lesser direction's share of the scatter below
    `min_second_share`): walls in one direction do not fix a tilt along them."""
    vertical = (np.abs(normals[:, 2]) <= np.sin(np.radians(max_lean_deg))) & (planarity >= min_planarity)
    n = normals[vertical].astype(np.float64)
    if len(n) < min_voxels:
        return None
    values, vectors = np.linalg.eigh(n.T @ n / len(n))
    if values[1] < min_second_share:
        return None
    up = vectors[:, 0]
    return up * np.sign(up[2])


def _rotation_onto_z(up: np.ndarray) -> np.ndarray:
    """Rodrigues rotation taking the unit vector `up` onto +z."""
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(up, z)
    s, c = np.linalg.norm(axis), float(up @ z)
    if s < 1e-12:
        return np.eye(3)
    axis /= s
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + s * k + (1 - c) * (k @ k)


def dominant_direction(normals: np.ndarray, planarity: np.ndarray, bin_deg: float = 0.5,
                       max_normal_z: float = 0.2, min_planarity: float = 0.9) -> tuple[float, np.ndarray]:
    """The building's dominant wall direction, in degrees in [0, 90) (walls at this angle and at
    this angle + 90 deg form the building frame).

    Uses planar voxels with a near-horizontal normal (|n_z| <= `max_normal_z`), one vote per voxel
    (roughly proportional to wall area, independent of the scanner's distance), folded modulo 90 deg.
    Returns (angle_deg, histogram of votes over [0, 90) in `bin_deg` bins). The peak is refined by a
    circular mean around it, so the angle is finer than the bin. Raises ValueError without walls.
    """
    use = (np.abs(normals[:, 2]) <= max_normal_z) & (planarity >= min_planarity)
    if not np.any(use):
        raise ValueError("no vertical surface found to estimate the wall directions")
    # the wall direction is perpendicular to the normal; modulo 90 the two are the same
    angle = np.degrees(np.arctan2(normals[use, 1], normals[use, 0])) % 90.0
    bins = int(round(90.0 / bin_deg))
    hist = np.bincount(np.minimum((angle / bin_deg).astype(np.int64), bins - 1), minlength=bins)
    smooth = hist + np.roll(hist, 1) + np.roll(hist, -1)
    peak = (np.argmax(smooth) + 0.5) * bin_deg
    near = np.abs(((angle - peak + 45.0) % 90.0) - 45.0) <= 3 * bin_deg
    phase = np.exp(1j * np.radians(angle[near]) * 4).mean()
    return float(np.degrees(np.angle(phase)) / 4 % 90.0), hist
