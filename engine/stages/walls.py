"""Walls: plan mask -> direction families -> face lines from the points -> paired faces -> wall axes.

1. `orientations`: the line direction of every mask pixel (structure tensor) and how clear it is.
2. `direction_families`: the building's two dominant directions plus every other direction with
   enough face length (a wall at 65 deg is a family of its own); `refine_angle` sharpens each one.
3. `FaceAccumulator`: per storey and family, the points in the family's own frame (u along, v across),
   binned finely across (1 cm) and coarsely along: counts, summed v (a face's position is the mean of
   its points, sub-centimetre), which z slices of the wall band hold points, and the points outside
   the band (floor, ceiling, terrain) that show which side of a face is open space. Chunks add up;
   the arrays only cover the regions around the family's walls, so cost follows the walls' area.
4. `face_lines` + `extract_faces`: peaks of the across profile, then along each line the stretches
   covered over most of the band's height (a wall; furniture and openings are not), with the side
   the face was seen from. `drop_furniture_faces`: a face with something seen behind it from the
   same side does not reach the band's top (a cabinet or shelf), so it is no wall.
   Face tests are relative to the density the scan shows around the line (a far wall is sparse).
5. `pair_faces`: a face seen from -v and one seen from +v within the thickness limits, with nothing
   between them, make a two-sided wall (a thicker solid too when both look onto open space and no
   thinner wall shows inside it); what is left is one-sided, with the default thickness of its
   kind on the unseen side (assumed).
6. `merge_collinear` (across doors, windows and clutter, never across a crossing wall or a gap
   seen open; beyond the longest opening only where the wall runs on enclosed by other faces),
   `drop_enclosed`, `join_walls`, `is_exterior`: one wall per straight wall, axes meeting at corners
   and T-junctions.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy import ndimage, signal
from shapely.geometry import LineString, Point, Polygon
from shapely.ops import unary_union

from cloud2ifc.engine.core.parallel import default_jobs, in_order
from cloud2ifc.engine.core.progress import StageContext
from cloud2ifc.engine.core.rasters import Grid, PlanRaster, clipped_cell_index, true_runs
from cloud2ifc.engine.core.zhist import ZHistogram, bin_labels
from cloud2ifc.engine.model import PointCloud, Storey, Wall
from cloud2ifc.engine.params import Params
from cloud2ifc.engine.products import ScanFrame, SlabSurfaces, StageResult

#: number of set bits of every uint8 value (slice coverage counts)
_POPCOUNT = np.array([bin(i).count("1") for i in range(256)], np.uint8)


def orientations(mask: np.ndarray, sigma_px: float = 2.0, tile_px: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel: (line direction in degrees [0, 180), coherence in [0, 1]) of the mask's structure.

    The structure tensor of the smoothed mask gives the gradient direction; the line runs across
    it. Coherence near 1 means one clear direction, near 0 a corner or a blob. Only the
    `tile_px`-square tiles holding mask pixels are filtered (each with a border as wide as the
    filters reach, so the values are those of the whole image): a site of scattered buildings
    costs its occupied area, not its extent. Elsewhere direction is 90 and coherence 0."""
    line_deg = np.full(mask.shape, 90.0, np.float32)
    coherence = np.zeros(mask.shape, np.float32)
    # reach of GaussianBlur(sigma) + Sobel + GaussianBlur(2 sigma): OpenCV's float kernels span 4 sigma
    pad = int(np.ceil(4 * sigma_px)) + 1 + int(np.ceil(8 * sigma_px)) + 1
    rows, cols = mask.shape
    occupied = _occupied_tiles(mask, tile_px)
    for tr, tc in zip(*np.nonzero(occupied)):
        r0, c0 = tr * tile_px, tc * tile_px
        r1, c1 = min(rows, r0 + tile_px), min(cols, c0 + tile_px)
        pr0, pc0, pr1, pc1 = max(0, r0 - pad), max(0, c0 - pad), min(rows, r1 + pad), min(cols, c1 + pad)
        deg, coh = _structure_tensor(mask[pr0:pr1, pc0:pc1], sigma_px)
        inner = (slice(r0 - pr0, r1 - pr0), slice(c0 - pc0, c1 - pc0))
        line_deg[r0:r1, c0:c1], coherence[r0:r1, c0:c1] = deg[inner], coh[inner]
    return line_deg, coherence


def _occupied_tiles(mask: np.ndarray, tile_px: int) -> np.ndarray:
    """(tile rows, tile cols) bool: the `tile_px`-square tiles of `mask` holding a True pixel."""
    occupied = np.zeros((-(-mask.shape[0] // tile_px), -(-mask.shape[1] // tile_px)), bool)
    rows, cols = np.nonzero(mask)
    occupied[rows // tile_px, cols // tile_px] = True
    return occupied


def _structure_tensor(mask: np.ndarray, sigma_px: float) -> tuple[np.ndarray, np.ndarray]:
    """(line direction deg, coherence) of one image (see `orientations`)."""
    img = cv2.GaussianBlur(mask.astype(np.float32), (0, 0), sigma_px)
    gx = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=3)
    jxx = cv2.GaussianBlur(gx * gx, (0, 0), 2 * sigma_px)
    jyy = cv2.GaussianBlur(gy * gy, (0, 0), 2 * sigma_px)
    jxy = cv2.GaussianBlur(gx * gy, (0, 0), 2 * sigma_px)
    gradient_deg = 0.5 * np.degrees(np.arctan2(2 * jxy, jxx - jyy))
    line_deg = gradient_deg + np.float32(90.0)   # in [0, 180]: a compare folds 180 to 0, cheaper than %
    line_deg[line_deg >= 180.0] -= 180.0
    trace = jxx + jyy
    coherence = np.sqrt((jxx - jyy) ** 2 + 4 * jxy ** 2) / np.maximum(trace, 1e-12)
    return line_deg, coherence


def direction_families(line_deg: np.ndarray, coherence: np.ndarray, mask: np.ndarray, cell_m: float,
                       dominant_deg: float, min_support_m: float = 1.0, tolerance_deg: float = 3.0,
                       min_coherence: float = 0.7) -> tuple[list[float], np.ndarray]:
    """Wall directions (degrees in [0, 180)) of one storey: the dominant pair (dominant_deg and
    dominant_deg + 90) refined on this storey's mask, then every other histogram peak (strongest
    first) farther than max(10 deg, 3 x `tolerance_deg`) from the families found so far whose clear
    pixels add up to `min_support_m` of face length. Returns (families, histogram of clear mask pixels per 0.5 deg)."""
    clear = mask & (coherence >= min_coherence)
    angles = line_deg[clear]
    hist = np.bincount(np.minimum((angles / 0.5).astype(np.int64), 359), minlength=360).astype(np.float64)
    families: list[float] = []
    for base in (dominant_deg % 180.0, (dominant_deg + 90.0) % 180.0):
        near = _angle_diff(angles, base) <= tolerance_deg
        if near.sum() * cell_m >= min_support_m:
            families.append(_circular_mean_deg(angles[near]))
    smooth = hist + np.roll(hist, 1) + np.roll(hist, -1)
    min_px = min_support_m / cell_m
    peaks, props = signal.find_peaks(np.concatenate([smooth[-10:], smooth, smooth[:10]]), height=min_px / 4)
    # strongest first: a weak bump beside a real family must not take its place
    for p in (peaks - 10)[np.argsort(-props["peak_heights"], kind="stable")]:
        if not 0 <= p < 360:
            continue
        centre = (p + 0.5) * 0.5
        if any(_angle_diff(np.array([centre]), f)[0] <= max(10.0, 3 * tolerance_deg) for f in families):
            continue
        near = _angle_diff(angles, centre) <= tolerance_deg
        if near.sum() >= min_px:
            families.append(_circular_mean_deg(angles[near]))
    return families, hist


def _angle_diff(a: np.ndarray, b: float) -> np.ndarray:
    """Smallest difference of line directions (modulo 180 deg), in degrees."""
    return np.abs((a - b + 90.0) % 180.0 - 90.0)


def _circular_mean_deg(angles: np.ndarray) -> float:
    phase = np.exp(2j * np.radians(angles)).mean()
    return float(np.degrees(np.angle(phase)) / 2 % 180.0)


def family_labels(line_deg: np.ndarray, coherence: np.ndarray, mask: np.ndarray, families: list[float],
                  tolerance_deg: float = 8.0, min_coherence: float = 0.3) -> np.ndarray:
    """(rows, cols) int8: the family index of each mask pixel whose direction is within
    `tolerance_deg` of it, -1 elsewhere (corners, blobs, other directions)."""
    labels = np.full(mask.shape, -1, np.int8)
    usable = np.flatnonzero(mask & (coherence >= min_coherence))   # wall pixels only: a site is mostly empty
    angles = line_deg.reshape(-1)[usable]
    mine = np.full(len(usable), -1, np.int8)
    best = np.full(len(usable), np.inf, np.float32)
    for k, f in enumerate(families):
        d = _angle_diff(angles, f)
        take = (d <= tolerance_deg) & (d < best)
        mine[take], best[take] = k, d[take]
    labels.reshape(-1)[usable] = mine
    return labels


def refine_angle(x: np.ndarray, y: np.ndarray, weight: np.ndarray, angle_deg: float, search_deg: float = 1.0,
                 step_deg: float = 0.02, bin_m: float = 0.01) -> float:
    """The direction (deg) within `search_deg` of `angle_deg` that makes the across-line histogram
    of the weighted points (x, y, weight: plan cells of one family and their counts) sharpest
    (largest sum of squared bin counts): long faces then fall into one bin along their length.
    Cell centres are quantised, so several angles score alike: the middle of the best ones wins."""
    if len(x) < 2:
        return angle_deg
    angles = angle_deg + np.arange(-search_deg, search_deg + step_deg / 2, step_deg)
    scores = np.empty(len(angles))
    for i, a in enumerate(angles):
        c, s = np.cos(np.radians(a)), np.sin(np.radians(a))
        v = y * c - x * s
        h = np.bincount(((v - v.min()) / bin_m).astype(np.intp), weight)
        scores[i] = float(h @ h)
    best = angles[scores >= scores.max() * (1 - 1e-3)]
    return float(np.median(best)) % 180.0


@dataclass
class FamilyFrame:
    """The frame of one direction family: u along angle_deg, v across (to the left); histogram
    cells of `v_bin_m` across and `u_bin_m` along, starting at (u0, v0)."""

    angle_deg: float
    u0: float
    v0: float
    nu: int
    nv: int
    u_bin_m: float = 0.1
    v_bin_m: float = 0.01

    def uv(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c, s = np.float32(np.cos(np.radians(self.angle_deg))), np.float32(np.sin(np.radians(self.angle_deg)))
        return x * c + y * s, y * c - x * s

    def xy(self, u: float, v: float) -> np.ndarray:
        c, s = np.cos(np.radians(self.angle_deg)), np.sin(np.radians(self.angle_deg))
        return np.array([u * c - v * s, u * s + v * c])

    def row(self, v: float) -> int:
        return int(np.floor((v - self.v0) / self.v_bin_m))

    def col(self, u: float) -> int:
        return int(np.floor((u - self.u0) / self.u_bin_m))


@dataclass
class FamilyArrays:
    """(nv, nu) histograms of one storey and family (see FaceAccumulator)."""

    labelled: np.ndarray   # band points on plan pixels of this family's direction
    counts: np.ndarray     # all band points
    sum_v: np.ndarray      # summed v offset within the bin (m) of the band points
    bits: np.ndarray       # uint8: bit k set when z slice k of the band holds points
    room: np.ndarray       # points of the storey outside the band (floor, ceiling, terrain)
    n_slices: int
    top: np.ndarray | None = None   # points of the slice just below the ceiling (walls reach it, furniture not)


@dataclass
class FamilyRegion:
    """One part of a family's frame that holds its walls (a building of a site, a wing): its
    histogram cells are rows r0..r0+nv, columns c0..c0+nu of the family frame, stored at `offset`
    in the accumulator's flat buffers. `frame` is the region's own frame (same bins), `arrays`
    views of the buffers."""

    r0: int
    c0: int
    nv: int
    nu: int
    offset: int
    frame: FamilyFrame
    arrays: FamilyArrays


class FaceAccumulator:
    """Per storey and family: `FamilyArrays` of the points in the family's frame, summed over chunks.

    grid: the plan grid of `labels`; hist: the z histogram (its bins label the points' z);
    storeys: their wall bands are cut into `n_slices` (<= 8) slices; the slice from
    `top_below_ceiling_m` to `top_clear_m` below each storey's ceiling is kept apart (`top`): a wall
    reaches its ceiling, furniture does not; the storey's other points from its floor (or
    `below_floor_m` lower on the lowest storey: terrain beside a façade) to just above its ceiling
    count as "room" evidence, within `near_wall_m` of a wall pixel (half the longest gap merged
    across: a floor seen through a gap shows it open, see gap_shows_wall); labels: per storey, the family
    index of each plan pixel (-1 for none); families: per storey, the family angles (deg).

    The arrays only cover the family's regions (`regions[storey][family]`): the family's labelled
    plan pixels grown by `region_reach_m` (at least half the longest gap merged across, plus the
    deepest look behind a face) in squares of `region_block_m`, overlapping boxes joined. A site of
    scattered buildings, or a direction found in one corner only, thus costs its walls' area, not
    the site's; `occupied` (per storey, x and y of the plan cells holding band points) trims each
    region to one block around them. `frames[storey][family]` is the family's whole frame (u0, v0
    anchor every region's bins). threads: threads sharing `add` (0: one per core, at most 2)."""

    def __init__(self, grid: Grid, hist: ZHistogram, storeys: list[Storey], labels: list[np.ndarray],
                 families: list[list[float]], extents: list[tuple[np.ndarray, np.ndarray]],
                 n_slices: int = 8, u_bin_m: float = 0.1, v_bin_m: float = 0.01, margin_m: float = 0.5,
                 below_floor_m: float = 0.6, near_wall_m: float = 2.0, top_below_ceiling_m: float = 0.15,
                 top_clear_m: float = 0.04, region_reach_m: float = 3.0, region_block_m: float = 1.0,
                 occupied: list[tuple[np.ndarray, np.ndarray]] | None = None, threads: int = 0):
        if not 1 <= n_slices <= 8:
            raise ValueError(f"n_slices must be 1..8, got {n_slices}")
        self.threads = threads or default_jobs(max_jobs=2)
        self.grid, self.hist, self.n_slices = grid, hist, n_slices
        self.storeys = storeys
        lowest = min((s.elevation for s in storeys), default=0.0)
        table = np.full(len(hist.counts), -1, np.int16)
        c = hist.centres
        self.stride = stride = n_slices + 2   # band slices, room, top
        for i, s in enumerate(storeys):
            ceiling = s.elevation + s.height
            bottom = s.elevation - (below_floor_m if s.elevation == lowest else 0.05)
            # room ranges first: the band's slices and the top slice win where they touch
            for lo, hi in ((bottom, s.wall_band_bottom_m), (s.wall_band_top_m, ceiling + 0.05)):
                table[(c >= lo) & (c <= hi)] = i * stride + n_slices
            table[(c >= ceiling - top_below_ceiling_m) & (c < ceiling - top_clear_m)] = i * stride + n_slices + 1
            edges = np.linspace(s.wall_band_bottom_m, s.wall_band_top_m, n_slices + 1)
            for k in range(n_slices):
                table[(c >= edges[k]) & (c < edges[k + 1])] = i * stride + k
        self.table = table
        self.labels = [lab.ravel() for lab in labels]
        near_px = int(np.ceil(near_wall_m / grid.cell_m))
        kernel = np.ones((2 * near_px + 1,) * 2, np.uint8)
        self.near_walls = [cv2.dilate((lab >= 0).astype(np.uint8), kernel).astype(bool).ravel() for lab in labels]
        self.block = (max(1, int(round(region_block_m / v_bin_m))), max(1, int(round(region_block_m / u_bin_m))))
        self.frames: list[list[FamilyFrame]] = []
        self.regions: list[list[list[FamilyRegion]]] = []
        self._blocks: list[list[tuple[np.ndarray, np.ndarray]]] = []  # per family: _block_tables
        self._buffers: list[list[FamilyArrays]] = []  # per family: flat buffers of all its regions
        occupied = occupied if occupied is not None else [None] * len(labels)
        for lab, fams, (x, y), held in zip(labels, families, extents, occupied):
            rows, cols = np.nonzero(lab >= 0)
            px, py = grid.centres(rows, cols)
            which = lab[rows, cols]
            frames, regions, lookups, buffers = [], [], [], []
            for k, angle in enumerate(fams):
                frame = FamilyFrame(angle, 0, 0, 1, 1, u_bin_m, v_bin_m)
                if len(x):
                    u, v = frame.uv(x.astype(np.float32), y.astype(np.float32))
                    frame.u0, frame.v0 = float(u.min()) - margin_m, float(v.min()) - margin_m
                    frame.nu = int((u.max() - frame.u0 + margin_m) / u_bin_m) + 1
                    frame.nv = int((v.max() - frame.v0 + margin_m) / v_bin_m) + 1
                frames.append(frame)
                boxes, lookup = _region_boxes(frame, px[which == k], py[which == k], self.block,
                                              region_reach_m + grid.cell_m, held)
                size = sum(nv * nu for _, _, nv, nu in boxes)
                buf = FamilyArrays(np.zeros(size, np.int32), np.zeros(size, np.int32), np.zeros(size, np.float64),
                                   np.zeros(size, np.uint8), np.zeros(size, np.int32), n_slices, np.zeros(size, np.int32))
                fam_regions, offset = [], 0
                for r0, c0, nv, nu in boxes:
                    part = slice(offset, offset + nv * nu)
                    arrays = FamilyArrays(*(getattr(buf, name)[part].reshape(nv, nu) for name in
                                            ("labelled", "counts", "sum_v", "bits", "room")), n_slices,
                                          buf.top[part].reshape(nv, nu))
                    region_frame = FamilyFrame(angle, frame.u0 + c0 * u_bin_m, frame.v0 + r0 * v_bin_m, nu, nv,
                                               u_bin_m, v_bin_m)
                    fam_regions.append(FamilyRegion(r0, c0, nv, nu, offset, region_frame, arrays))
                    offset += nv * nu
                regions.append(fam_regions)
                lookups.append(_block_tables(lookup, fam_regions))
                buffers.append(buf)
            self.frames.append(frames)
            self.regions.append(regions)
            self._blocks.append(lookups)
            self._buffers.append(buffers)

    def add(self, xyz: np.ndarray) -> None:
        """Add a chunk of (n, 3) points.

        Storeys, then families, are independent (each family has its own arrays): they are
        processed on `threads` threads (numpy releases the GIL in most of the work)."""
        label = bin_labels(xyz[:, 2], self.hist.z0, self.hist.bin_m, self.table)
        storeys = [s for s in range(len(self.storeys)) if self.frames[s]]
        points = dict(in_order(lambda s: self._storey_points(xyz, label, s), storeys, self.threads))
        work = [(s, k) for s in storeys if points[s] is not None
                for k in range(len(self.frames[s])) if self.regions[s][k]]
        # longest first (the most points in the frame), so that the threads finish together
        work.sort(key=lambda sk: -len(points[sk[0]][0]))
        for _ in in_order(lambda sk: self._add_family(*sk, *points[sk[0]]), work, self.threads):
            pass

    def _storey_points(self, xyz: np.ndarray, label: np.ndarray, s: int) -> tuple[np.ndarray, ...] | None:
        """(x, y, kind, family label, slice bit, in-band flag) of the chunk's points of storey s
        (`label`: z-bin labels of `self.table`), as `_add_family` takes them; None when it has none."""
        stride = self.stride
        pick = np.flatnonzero((label >= s * stride) & (label < (s + 1) * stride))
        if len(pick) == 0:
            return None
        cell = clipped_cell_index(self.grid, xyz[pick, 0], xyz[pick, 1])
        slice_ = (label[pick] - s * stride).astype(np.int8)
        # points outside the band only matter beside walls: the rest of the floor and ceiling is skipped
        band = slice_ < self.n_slices
        keep = np.flatnonzero(band | self.near_walls[s][cell])
        pick, cell, slice_, band = pick[keep], cell[keep], slice_[keep], band[keep]
        x, y = xyz[pick, 0], xyz[pick, 1]
        fam = np.where(band, self.labels[s][cell], -1).astype(np.int8)
        # what each point adds to (see _add_family): its kind (0 band, 2 room, 3 top; a band point
        # of the family's own direction adds 1) and its slice bit
        kind = np.where(band, 0, slice_ - (self.n_slices - 2)).astype(np.int8)
        bit = np.left_shift(1, np.where(band, slice_, 0)).astype(np.uint8)
        return x, y, kind, fam, bit, band

    def _add_family(self, s: int, k: int, x: np.ndarray, y: np.ndarray, kind: np.ndarray, fam: np.ndarray,
                    bit: np.ndarray, band: np.ndarray) -> None:
        """Add the points (x, y) of storey s (kind, family label, slice bit, in-band flag per point,
        see `add`) to the arrays of its family k."""
        frame, (block_base, block_nu), buf = self.frames[s][k], self._blocks[s][k], self._buffers[s][k]
        bv, bu = self.block
        u, v = frame.uv(x, y)
        # int32 bins (a frame has far fewer than 2**31 bins each way): half the memory traffic;
        # viewed unsigned, one compare tests both ends of a range
        iu = ((u - np.float32(frame.u0)) * np.float32(1.0 / frame.u_bin_m)).astype(np.int32)
        fv = (v - np.float32(frame.v0)) * np.float32(1.0 / frame.v_bin_m)
        iv = fv.astype(np.int32)
        take = np.flatnonzero((iu.view(np.uint32) < frame.nu) & (iv.view(np.uint32) < frame.nv) & (fv >= 0))
        if len(take) < len(iu):   # most points of a storey lie in every family's frame: no copies then
            iu, iv = iu[take], iv[take]
        block = (iv // bv) * block_nu.shape[1] + iu // bu
        nu = block_nu.reshape(-1)[block]
        inside = np.flatnonzero(nu)
        if len(inside) == 0:
            return
        if len(inside) < len(nu):
            take, iu, iv, nu, block = take[inside], iu[inside], iv[inside], nu[inside], block[inside]
        flat = block_base.reshape(-1)[block] + iv * nu + iu
        cells, point_cell = _occupied_cells(flat)
        n_cells = _cell_count(cells)
        selected = len(take) < len(x)
        code = kind[take] if selected else kind.copy()
        code += (fam[take] if selected else fam) == k
        # one bincount for the four kinds: band, band on this family's pixels, room, top slice
        per_kind = np.bincount(code.astype(np.intp) * n_cells + point_cell, minlength=4 * n_cells).reshape(4, n_cells)
        _add_at(buf.counts, cells, per_kind[0] + per_kind[1])
        for image, counts in zip((buf.labelled, buf.room, buf.top), per_kind[1:]):
            _add_at(image, cells, counts)
        inband = np.flatnonzero(band[take] if selected else band)
        # which slices hold points, per cell: bit k for slice k (ufunc.at: no pass over every cell)
        band_points = take[inband]
        np.bitwise_or.at(buf.bits.reshape(-1), flat[inband], bit[band_points])
        frac = (fv[band_points] - iv[inband]) * frame.v_bin_m
        _add_at(buf.sum_v, cells, np.bincount(point_cell[inband], frac, n_cells))


def occupied_points(occupied: np.ndarray, grid: Grid, block_m: float = 0.25) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) centres of the `block_m` squares of `grid` holding a True pixel of `occupied`: where
    points were seen, at a resolution fine enough to trim FaceAccumulator's regions."""
    step = max(1, int(round(block_m / grid.cell_m)))
    rows, cols = np.nonzero(occupied)
    held = np.zeros((-(-grid.rows // step), -(-grid.cols // step)), bool)
    held[rows // step, cols // step] = True
    r, c = np.nonzero(held)
    return grid.centres(np.minimum(r * step + step // 2, grid.rows - 1), np.minimum(c * step + step // 2, grid.cols - 1))


def _region_boxes(frame: FamilyFrame, x: np.ndarray, y: np.ndarray, block: tuple[int, int], reach_m: float,
                  occupied: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[list[tuple[int, int, int, int]], np.ndarray]:
    """Boxes (r0, c0, nv, nu) of histogram cells of `frame` holding the plan points (x, y) (one
    family's labelled pixels) and everything within `reach_m` of them, in whole blocks of
    `block` = (v bins, u bins), trimmed to the blocks within one block of the `occupied` plan
    points (x, y: where any point was seen), overlapping boxes joined; and the region index of
    every block ((frame.nv / block rows, frame.nu / block cols) int32, -1 outside every region)."""
    bv, bu = block
    shape = (-(-frame.nv // bv), -(-frame.nu // bu))
    lookup = np.full(shape, -1, np.int32)
    if len(x) == 0:
        return [], lookup

    def blocks_of(px, py):
        u, v = frame.uv(px.astype(np.float32), py.astype(np.float32))
        image = np.zeros(shape, np.uint8)
        image[np.clip(((v - frame.v0) / (frame.v_bin_m * bv)).astype(np.intp), 0, shape[0] - 1),
              np.clip(((u - frame.u0) / (frame.u_bin_m * bu)).astype(np.intp), 0, shape[1] - 1)] = 1
        return image
    grow_r = int(np.ceil(reach_m / (frame.v_bin_m * bv)))
    grow_c = int(np.ceil(reach_m / (frame.u_bin_m * bu)))
    reached = cv2.dilate(blocks_of(x, y), np.ones((2 * grow_r + 1, 2 * grow_c + 1), np.uint8))
    n, components = cv2.connectedComponents(reached, connectivity=8)
    if occupied is not None:
        components *= cv2.dilate(blocks_of(*occupied), np.ones((3, 3), np.uint8)) > 0
    boxes = [[s[0].start, s[1].start, s[0].stop, s[1].stop] for s in ndimage.find_objects(components) if s is not None]
    merged = True
    while merged:   # join overlapping boxes: every block belongs to one region
        merged = False
        for i in range(len(boxes)):
            for j in range(i + 1, len(boxes)):
                a, b = boxes[i], boxes[j]
                if a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]:
                    boxes[i] = [min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])]
                    del boxes[j]
                    merged = True
                    break
            if merged:
                break
    out = []
    for i, (t, l, bottom, right) in enumerate(sorted(boxes)):
        lookup[t:bottom, l:right] = i
        r0, c0 = t * bv, l * bu
        out.append((r0, c0, min(frame.nv, bottom * bv) - r0, min(frame.nu, right * bu) - c0))
    return out, lookup


def _block_tables(lookup: np.ndarray, regions: list[FamilyRegion]) -> tuple[np.ndarray, np.ndarray]:
    """(base, nu) per block of a family frame (`lookup`: region index per block, -1 for none): the
    histogram bin (iv, iu) of a block inside a region is element base + iv * nu + iu of the family's
    flat buffer; nu is 0 for blocks outside every region. One gather per point instead of one per
    region attribute."""
    base_of = np.array([g.offset - g.r0 * g.nu - g.c0 for g in regions] + [0], np.int64)
    nu_of = np.array([g.nu for g in regions] + [0], np.int64)
    return base_of[lookup], nu_of[lookup]


def _occupied_cells(flat: np.ndarray, dense_ratio: float = 4.0) -> tuple[slice | np.ndarray, np.ndarray]:
    """(cells, index of each point's cell in `cells`) of flat cell indices into an image. A chunk
    covers a small part of a storey, so counting is done over the span of cells it reaches (a
    slice: no sort needed) when that span is at most `dense_ratio` times the number of points, else
    over its occupied cells only (an array of distinct cells)."""
    lo, hi = int(flat.min()), int(flat.max()) + 1
    if hi - lo <= dense_ratio * len(flat):
        return slice(lo, hi), flat - lo
    return np.unique(flat, return_inverse=True)


def _cell_count(cells: slice | np.ndarray) -> int:
    """Number of cells of an `_occupied_cells` result."""
    return cells.stop - cells.start if isinstance(cells, slice) else len(cells)


def _add_at(image: np.ndarray, cells: slice | np.ndarray, values: np.ndarray) -> None:
    """image.flat[cells] += values (cells from `_occupied_cells`), in the image's own dtype."""
    flat = image.reshape(-1)
    if isinstance(cells, slice):
        part = flat[cells]
        np.add(part, values, out=part, casting="unsafe")
    else:
        np.add.at(flat, cells, values.astype(image.dtype, copy=False))   # faster than flat[cells] += ...


@dataclass
class Face:
    """A straight face segment in a family frame: v (m, mean of its points), u0..u1 (m), support
    points; side: +1 when it was seen from +v (open space there), -1 from -v, 0 unknown;
    top_slice: the highest band slice it typically reaches; row: its v bin; top_fraction: the share
    of its length seen in the slice just below the ceiling."""

    family: int
    v: float
    u0: float
    u1: float
    support: int
    side: int = 0
    top_slice: int = 0
    row: int = 0
    top_fraction: float = 1.0

    def as_dict(self, frame: FamilyFrame) -> dict:
        return {"family": self.family, "v": self.v, "u0": self.u0, "u1": self.u1, "support": self.support,
                "side": self.side, "start": frame.xy(self.u0, self.v).tolist(),
                "end": frame.xy(self.u1, self.v).tolist()}


def face_lines(labelled: np.ndarray, min_points: float, min_separation_bins: int = 4,
               background_bins: int = 31, contrast: float = 3.0) -> np.ndarray:
    """Rows (v bins) of candidate face lines: peaks of the across profile of `labelled` holding at
    least `min_points` and `contrast` times the profile's running median over `background_bins`
    (crossing walls and clutter add a smooth background); peaks closer than `min_separation_bins`
    keep the stronger."""
    profile = labelled.sum(axis=1).astype(np.float64)
    if len(profile) < 3:
        return np.zeros(0, np.intp)
    background = ndimage.median_filter(profile, size=background_bins, mode="constant")
    peaks, _ = signal.find_peaks(np.concatenate([[0], profile, [0]]), distance=min_separation_bins)
    peaks -= 1
    keep = (profile[peaks] >= min_points) & (profile[peaks] >= contrast * background[peaks])
    return peaks[keep]


def _strip(arr: FamilyArrays, row: int, half_bins: int) -> tuple[slice, np.ndarray, np.ndarray]:
    rows = slice(max(0, row - half_bins), min(arr.counts.shape[0], row + half_bins + 1))
    bits = np.bitwise_or.reduce(arr.bits[rows], axis=0)
    return rows, bits, arr.counts[rows].sum(axis=0)


def extract_faces(arr: FamilyArrays, frame: FamilyFrame, family: int, rows: np.ndarray,
                  min_face_length_m: float = 0.3, min_height_fraction: float = 0.6, bridge_m: float = 0.2,
                  strip_half_bins: int = 2, probe_bins: tuple[int, int] = (3, 25),
                  min_top_fraction: float = 0.5, min_solid_fraction: float = 0.7,
                  max_strip_half_bins: int = 4, points_per_slice: float = 2.0, max_pool_m: float = 0.6) -> list[Face]:
    """Face segments along the candidate lines `rows`: the stretches of u bins whose strip (the line
    +- `strip_half_bins` v bins) holds points in at least `min_height_fraction` of the band's z
    slices (all band points, so faces run up to the walls they meet), gaps up to `bridge_m`
    bridged, at least `min_face_length_m` long, solid (not bridged) over `min_solid_fraction` of
    their length (a line across a crossing wall meets only its two faces), and seen just below the
    ceiling (`arr.top`) over at least `min_top_fraction` of their length: a wall reaches its
    ceiling, a cabinet, a shelf or a window reveal does not. Each face's v is the mean of its points; its side compares the room
    points (floor, ceiling, terrain) `probe_bins` v bins beyond it on both sides: the inside of a
    wall holds none.

    The height test is relative to what the scan could show there: density falls with the square
    of the range and noise grows with it, so a far wall is a wide, sparse peak. A line counts as
    sparse where its columns hold fewer than `points_per_slice` points per band slice (the median
    of its occupied columns), and the scan as sparse there where the floor and ceiling within
    `probe_bins[1]` v bins of the line hold fewer than that per column too, over 1 m (a glass
    pane or a railing is sparse beside a densely scanned floor, a far wall is not). Where both
    hold, the strip widens to the rows around the line holding at least half its peak count (at
    most `max_strip_half_bins`, and short of halfway to the next line), and each sparse column's
    slices are pooled over as many neighbouring columns as make up that count (at most
    `max_pool_m` wide): a solid face seen that sparsely still fills the band's slices."""
    need = int(np.ceil(min_height_fraction * arr.n_slices - 1e-9))
    bridge = int(round(bridge_m / frame.u_bin_m))
    min_bins = int(np.ceil(min_face_length_m / frame.u_bin_m - 1e-9))
    profile = arr.counts.sum(axis=1)
    rows = np.asarray(rows, np.intp)
    faces = []
    points_needed = points_per_slice * arr.n_slices
    neighbourhood = max(1, int(round(1.0 / frame.u_bin_m)))
    kernel = np.ones(neighbourhood) / neighbourhood
    for row in rows:
        rsl, bits, along = _strip(arr, int(row), strip_half_bins)
        # how densely the scan sampled this spot: floor and ceiling beside the line (a glass pane
        # or a railing is sparse where the floor beside it is dense; a far wall is not)
        beside = arr.room[max(0, row - probe_bins[1]):row + probe_bins[1] + 1].sum(axis=0)
        sparse_scan = np.convolve(beside, kernel, mode="same") < points_needed
        if along.any() and np.median(along[along > 0]) < points_needed and sparse_scan[along > 0].mean() > 0.5:
            half = _strip_half_width(profile, int(row), rows, strip_half_bins, max_strip_half_bins)
            rsl, bits, along = _strip(arr, int(row), half)
        top = arr.top[rsl].sum(axis=0) > 0 if arr.top is not None else np.ones(len(bits), bool)
        bits, top = _pool_sparse_columns(bits, top, along, points_needed,
                                         max(1, int(max_pool_m / frame.u_bin_m)), neighbourhood, sparse_scan)
        solid = _POPCOUNT[bits] >= need
        for a, b in true_runs(solid, bridge):
            if b - a < min_bins:
                continue
            n = int(arr.counts[rsl, a:b].sum())
            top_fraction = float(top[a:b].mean())
            if n == 0 or top_fraction < min_top_fraction or solid[a:b].mean() < min_solid_fraction:
                continue
            base = frame.v0 + np.arange(rsl.start, rsl.stop)[:, None] * frame.v_bin_m
            v = float((arr.sum_v[rsl, a:b] + arr.counts[rsl, a:b] * base).sum() / n)
            side = _seen_side(arr.room, frame.row(v), a, b, probe_bins, arr.counts)
            top_slice = int(np.median(_top_slice(bits[a:b][solid[a:b]])))
            faces.append(Face(family, v, frame.u0 + a * frame.u_bin_m, frame.u0 + b * frame.u_bin_m, n, side,
                              top_slice, frame.row(v), top_fraction))
    return faces


def _strip_half_width(profile: np.ndarray, row: int, rows: np.ndarray, min_half: int, max_half: int) -> int:
    """Half width (v bins) of the strip of the line at `row`: the run of rows around it whose
    `profile` count is at least half the line's, between `min_half` and `max_half`, and short of
    half the distance to the nearest other line of `rows`."""
    others = np.abs(rows[rows != row] - row)
    cap = max_half if len(others) == 0 else min(max_half, int(others.min()) // 2 - 1)
    if cap <= min_half:
        return min_half
    lo, hi = max(0, row - cap), min(len(profile), row + cap + 1)
    strong = profile[lo:hi] >= 0.5 * profile[row]
    centre = row - lo
    left = strong[:centre][::-1]
    right = strong[centre + 1:]
    reach_left = len(left) if left.all() else int(np.argmin(left))
    reach_right = len(right) if right.all() else int(np.argmin(right))
    return int(np.clip(max(reach_left, reach_right), min_half, cap))


def _pool_sparse_columns(bits: np.ndarray, top: np.ndarray, along: np.ndarray, points_needed: float,
                         max_pool: int, neighbourhood: int, allowed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(bits, top) of a strip with each column's slice bits and top flag OR-ed over its
    neighbours where the columns near it (`neighbourhood` columns) hold fewer than `points_needed`
    points per occupied column and `allowed` (the scan is sparse there): an odd window of as many
    columns as make that up, at most `max_pool` (see extract_faces). Other columns keep their own."""
    if max_pool < 3 or len(along) == 0 or not allowed.any():
        return bits, top
    kernel = np.ones(neighbourhood)
    occupied = np.convolve(along > 0, kernel, mode="same")
    per_column = np.convolve(along, kernel, mode="same") / np.maximum(occupied, 1)
    if (per_column[along > 0] >= points_needed).all():
        return bits, top
    want = np.ceil(points_needed / np.maximum(per_column, 1e-9))
    out_bits, out_top = bits.copy(), top.copy()
    pooled_bits, pooled_top = bits.copy(), top.copy()
    n = len(bits)
    for k in range(3, max_pool + 1, 2):
        r = k // 2
        # widen the window by one column on each side
        for shift in (-r, r):
            src = slice(max(0, -shift), n - max(0, shift))
            dst = slice(max(0, shift), n - max(0, -shift))
            pooled_bits[dst] |= bits[src]
            pooled_top[dst] |= top[src]
        take = (want > k - 2) & allowed
        out_bits[take], out_top[take] = pooled_bits[take], pooled_top[take]
    return out_bits, out_top


def top_slice_usable(faces: list[Face], min_top_fraction: float = 0.5) -> bool:
    """True when most face length of a storey (length-weighted median) is seen just below the
    ceiling: only then does missing evidence there mark furniture."""
    if not faces:
        return True
    length = np.array([f.u1 - f.u0 for f in faces])
    top = np.array([f.top_fraction for f in faces])
    order = np.argsort(top)
    median = top[order][np.searchsorted(np.cumsum(length[order]), 0.5 * length.sum())]
    return bool(median >= min_top_fraction)


def _top_slice(bits: np.ndarray) -> np.ndarray:
    """Index of the highest set bit of each uint8 (-1 for 0)."""
    out = np.full(bits.shape, -1, np.int64)
    for k in range(8):
        out[(bits >> k) & 1 == 1] = k
    return out


def _seen_side(room: np.ndarray, row: int, c0: int, c1: int, probe_bins: tuple[int, int] = (3, 25),
               counts: np.ndarray | None = None, min_points: float = 0.5, ratio: float = 2.0) -> int:
    """+1 / -1 when the room points beside a face (rows `probe_bins` away, columns c0..c1) are on
    the +v / -v side: at least `min_points` per column there (trimmed mean) and `ratio` times the
    other side; 0 when unclear.
    Rows holding another face in the band (`counts`, over a tenth of the face's own row) and their
    neighbours are left out: the lower part of that face is no floor."""
    lo, hi = probe_bins
    n = room.shape[0]
    rows_plus = np.arange(row + lo, row + hi + 1)
    rows_minus = np.arange(row - hi, row - lo + 1)
    rows_plus, rows_minus = rows_plus[(rows_plus >= 0) & (rows_plus < n)], rows_minus[(rows_minus >= 0) & (rows_minus < n)]
    if counts is not None:
        # stop each probe before the next face in the band (the wall's other face, for a thin wall)
        own = counts[max(0, row - 1):row + 2, c0:c1].sum(axis=1).max(initial=0)
        busy = counts[:, c0:c1].sum(axis=1) > 0.1 * own
        rows_plus = rows_plus[:max(0, _first_true(busy[rows_plus]) - 2)]
        rows_minus = rows_minus[::-1]
        rows_minus = rows_minus[:max(0, _first_true(busy[rows_minus]) - 2)]
    # room points per column, the densest quarter of the columns left out: a few dense spots (a
    # window's sill and reveals inside the body at an opening's edge) weigh little
    plus, minus = (_trimmed_mean(room[r, c0:c1].sum(axis=0)) if len(r) and c1 > c0 else 0.0
                   for r in (rows_plus, rows_minus))
    if max(plus, minus) >= min_points and max(plus, minus) >= ratio * min(plus, minus):
        return 1 if plus > minus else -1
    return 0


def _first_true(flags: np.ndarray) -> int:
    """Index of the first True (len(flags) + 2 when none, so that `- 2` keeps everything)."""
    hit = np.nonzero(flags)[0]
    return int(hit[0]) if len(hit) else len(flags) + 2


def _trimmed_mean(values: np.ndarray, keep: float = 0.75) -> float:
    values = np.sort(values)
    return float(values[:max(1, int(len(values) * keep))].mean())


def drop_furniture_faces(faces: list[Face], arr: FamilyArrays, frame: FamilyFrame, rows: np.ndarray,
                         depth_m: float = 1.0, min_behind_fraction: float = 0.5, strip_half_bins: int = 2,
                         probe_bins: tuple[int, int] = (3, 25)) -> list[Face]:
    """Faces that are no wall: a face seen from one side with another line behind it (up to
    `depth_m`, on its unseen side) that was seen from the same side over at least
    `min_behind_fraction` of the face's length above the face's top. A full-height wall hides
    everything behind it, so the face is the front of a cabinet or a shelf."""
    keep = []
    depth_bins = int(round(depth_m / frame.v_bin_m))
    for f in faces:
        if f.top_slice >= arr.n_slices - 1:
            keep.append(f)
            continue
        c0, c1 = frame.col(f.u0), frame.col(f.u1)
        furniture = False
        # a face of unknown side is tested both ways: the line behind tells the side
        for side in ((f.side,) if f.side else (1, -1)):
            behind = [r for r in rows if 0 < (f.row - r) * side <= depth_bins and abs(r - f.row) > 2 * strip_half_bins]
            for r in behind:
                _, bits, _ = _strip(arr, int(r), strip_half_bins)
                above = (bits[c0:c1] >> (f.top_slice + 1)) > 0
                if above.mean() >= min_behind_fraction and \
                        _seen_side(arr.room, int(r), c0, c1, probe_bins, arr.counts) == side:
                    furniture = True
                    break
        if not furniture:
            keep.append(f)
    return keep


@dataclass
class WallPiece:
    """A wall in a family frame: faces at v_lo < v_hi, u0..u1; seen_lo/seen_hi say which faces were
    measured (a one-sided piece has its other face placed with the default thickness)."""

    family: int
    v_lo: float
    v_hi: float
    u0: float
    u1: float
    seen_lo: bool
    seen_hi: bool
    support: int
    external: bool | None = None
    side_evidence: str = ""
    side_seen: bool = True   # False for a one-sided piece whose open side was guessed

    @property
    def thickness(self) -> float:
        return self.v_hi - self.v_lo

    @property
    def axis_v(self) -> float:
        return 0.5 * (self.v_lo + self.v_hi)

    def body(self, frame: FamilyFrame, shrink_m: float = 0.0) -> Polygon:
        """The piece's plan rectangle in the local frame, `shrink_m` smaller on every side."""
        u0, u1, v0, v1 = self.u0 + shrink_m, self.u1 - shrink_m, self.v_lo + shrink_m, self.v_hi - shrink_m
        return Polygon([frame.xy(u0, v0), frame.xy(u1, v0), frame.xy(u1, v1), frame.xy(u0, v1)])


def pair_faces(faces: list[Face], min_thickness_m: float = 0.06, max_thickness_m: float = 0.6,
               min_overlap_m: float = 0.3, counts: np.ndarray | None = None,
               frame: FamilyFrame | None = None, room: np.ndarray | None = None,
               max_solid_thickness_m: float = 1.0, inner_reach_m: float = 1.0) -> tuple[list[WallPiece], list[tuple[Face, float, float]]]:
    """Pair faces of one family into two-sided wall pieces, nearest partners first.

    A wall's low face is seen from -v and its high face from +v (faces of unknown side pair either
    way); their distance lies within the thickness limits, they share at least `min_overlap_m` of u
    and (when `counts`, the family's band point histogram, and `room`, its histogram of floor,
    ceiling and terrain points, are given) the space between them holds almost no points: a wall's
    inside is never scanned, while a cabinet's front and the wall behind it enclose a ceiling. Each face's u range is claimed piece by
    piece, so one long face can pair with several shorter ones.

    Old masonry, or a wall with a lining, is thicker than `max_thickness_m`: after the ordinary
    pairs, faces up to `max_solid_thickness_m` apart pair too when both were seen from outside
    (open space seen beyond each), the space between them is empty as above (`counts` and `room`
    needed), and no ordinary pair lies strictly inside that span within `inner_reach_m` along u:
    a thinner wall seen along the same line (a party wall with stud walls against both its faces
    on one stretch) shows the span holds several walls. Returns (two-sided pieces, the unclaimed
    parts of faces as (face, u0, u1))."""
    free = {id(f): [(f.u0, f.u1)] for f in faces}
    ordinary, solid = [], []
    for i, a in enumerate(faces):
        for b in faces[i + 1:]:
            lo, hi = (a, b) if a.v < b.v else (b, a)
            gap = hi.v - lo.v
            if lo.side > 0 or hi.side < 0 or min(a.u1, b.u1) - max(a.u0, b.u0) < min_overlap_m:
                continue
            if min_thickness_m <= gap <= max_thickness_m:
                ordinary.append((gap, lo, hi))
            elif max_thickness_m < gap <= max_solid_thickness_m and lo.side < 0 and hi.side > 0:
                solid.append((gap, lo, hi))
    pieces = []
    _claim_pairs(sorted(ordinary, key=lambda c: c[0]), free, pieces, min_overlap_m, counts, frame, room)
    if solid and counts is not None and room is not None and frame is not None:
        inner = list(pieces)

        def holds_inner_wall(lo, hi, u0, u1):
            return any(lo.v + min_thickness_m < q.v_lo and q.v_hi < hi.v - min_thickness_m
                       and q.u0 - inner_reach_m < u1 and u0 < q.u1 + inner_reach_m for q in inner)
        _claim_pairs(sorted(solid, key=lambda c: c[0]), free, pieces, min_overlap_m, counts, frame, room,
                     holds_inner_wall)
    leftovers = [(f, a, b) for f in faces for a, b in free[id(f)]]
    return pieces, leftovers


def _claim_pairs(candidates, free, pieces, min_overlap_m, counts, frame, room, refuse=None) -> None:
    """Claim the free u ranges of each candidate (gap, lo face, hi face) in order, appending a
    two-sided piece per claim to `pieces` (see pair_faces); `refuse(lo, hi, u0, u1)` vetoes a claim."""
    for gap, lo, hi in candidates:
        for a0, a1 in list(free[id(lo)]):
            for b0, b1 in list(free[id(hi)]):
                u0, u1 = max(a0, b0), min(a1, b1)
                if u1 - u0 < min_overlap_m:
                    continue
                if counts is not None and frame is not None and not _empty_between(
                        counts, frame, lo, hi, u0, u1):
                    continue
                if room is not None and frame is not None and _room_between(room, frame, lo, hi, u0, u1):
                    continue
                if refuse is not None and refuse(lo, hi, u0, u1):
                    continue
                share = u1 - u0
                support = int(lo.support * share / max(lo.u1 - lo.u0, 1e-6) + hi.support * share / max(hi.u1 - hi.u0, 1e-6))
                pieces.append(WallPiece(lo.family, lo.v, hi.v, u0, u1, True, True, support))
                free[id(lo)] = _subtract(free[id(lo)], u0, u1)
                free[id(hi)] = _subtract(free[id(hi)], u0, u1)
                break


def _empty_between(counts: np.ndarray, frame: FamilyFrame, lo: Face, hi: Face, u0: float, u1: float,
                   max_ratio: float = 0.05, clear_bins: int = 3) -> bool:
    """True when the cells between two faces (`clear_bins` away from each) hold less than
    `max_ratio` of the sparser face's points per metre (per column, the densest quarter of the
    columns left out: reveals at an opening's edge)."""
    r0, r1 = frame.row(lo.v) + clear_bins, frame.row(hi.v) - clear_bins + 1
    if r1 <= r0:
        return True
    c0, c1 = frame.col(u0), frame.col(u1)
    per_column = _trimmed_mean(counts[r0:r1, c0:c1].sum(axis=0)) / frame.u_bin_m if c1 > c0 else 0.0
    density = min(lo.support / max(lo.u1 - lo.u0, 1e-6), hi.support / max(hi.u1 - hi.u0, 1e-6))
    return per_column <= max_ratio * density


def _room_between(room: np.ndarray, frame: FamilyFrame, lo: Face, hi: Face, u0: float, u1: float,
                  max_ratio: float = 0.25, clear_bins: int = 3) -> bool:
    """True when floor/ceiling points lie between two faces: their density per v bin there is more
    than `max_ratio` of the density on the open side(s) beside the pair (as wide as the gap)."""
    r_lo, r_hi = frame.row(lo.v), frame.row(hi.v)
    width = r_hi - r_lo
    c0, c1 = frame.col(u0), frame.col(u1)
    inner = room[r_lo + clear_bins:r_hi - clear_bins + 1, c0:c1]
    if inner.size == 0:
        return False
    beside = [room[max(0, r_lo - clear_bins - width):max(0, r_lo - clear_bins + 1), c0:c1],
              room[r_hi + clear_bins:r_hi + clear_bins + width + 1, c0:c1]]
    outer = max(_trimmed_mean(b.sum(axis=0)) / max(b.shape[0], 1) if b.size else 0.0 for b in beside)
    density = _trimmed_mean(inner.sum(axis=0)) / inner.shape[0]
    return density > max_ratio * outer and density > 0


def _subtract(intervals, u0, u1):
    out = []
    for a, b in intervals:
        if b <= u0 or a >= u1:
            out.append((a, b))
            continue
        if a < u0:
            out.append((a, u0))
        if b > u1:
            out.append((u1, b))
    return out


def one_sided_pieces(leftovers: list[tuple[Face, float, float]], thickness_of, min_length_m: float = 0.4,
                     side_of=None) -> list[WallPiece]:
    """One-sided wall pieces from unpaired face parts at least `min_length_m` long. The body lies on
    the side the face was not seen from; `thickness_of(face, body_sign)` gives its (default)
    thickness in m; a face of unknown side takes its side from `side_of(face, u0, u1)` -> (side,
    evidence text)."""
    pieces = []
    for face, u0, u1 in leftovers:
        if u1 - u0 < min_length_m:
            continue
        side, evidence = (face.side, "open space seen on this side") if face.side else side_of(face, u0, u1)
        t = thickness_of(face, u0, u1, -side)
        share = int(face.support * (u1 - u0) / max(face.u1 - face.u0, 1e-6))
        seen = bool(face.side)
        if side > 0:   # open towards +v: body towards -v, the seen face is the high one
            pieces.append(WallPiece(face.family, face.v - t, face.v, u0, u1, False, True, share, None, evidence, seen))
        else:
            pieces.append(WallPiece(face.family, face.v, face.v + t, u0, u1, True, False, share, None, evidence, seen))
    return pieces


def merge_collinear(pieces: list[WallPiece], merge_gap_m: float = 4.0, face_tolerance_m: float = 0.03,
                    blocked=None, gap_is_wall=None, free_gap_m: float = 0.3,
                    thickness_range_m: tuple[float, float] = (0.06, 0.6)) -> list[WallPiece]:
    """Merge pieces of one family that lie on the same face lines (a measured face of one within
    `face_tolerance_m` of the same face of the other) and are at most `merge_gap_m` apart along u
    (a door, a window, clutter), unless `blocked(piece_a, piece_b)` says a crossing wall lies in the
    gap; a gap wider than `free_gap_m` also needs `gap_is_wall(piece_a, piece_b)` (the wall seen
    above the opening; see gap_shows_wall) or, without that test, to be no longer than the longer
    piece. A gap longer than `merge_gap_m` is no opening: it is merged only when gap_is_wall
    answers ENCLOSED (the wall runs on inside other walls' faces, as a party wall behind linings).
    Two one-sided pieces seen from opposite sides, whose faces lie `thickness_range_m` apart with
    both bodies between them, are the two faces of one wall seen on different stretches; a
    one-sided piece whose open side was guessed, on the face line of one whose side was seen,
    takes that side (the face was seen on both stretches from the same room). Measured faces are averaged weighted by support; unmeasured ones keep the thickness measured."""
    pieces = sorted(pieces, key=lambda p: p.u0)
    merged = True
    while merged:
        merged = False
        for i in range(len(pieces)):
            for j in range(i + 1, len(pieces)):
                a, b = pieces[i], pieces[j]
                gap = max(a.u0, b.u0) - min(a.u1, b.u1)
                if not _same_line(a, b, face_tolerance_m, thickness_range_m):
                    continue
                if gap > merge_gap_m and (gap_is_wall is None or gap_is_wall(a, b) != ENCLOSED):
                    continue
                if gap > 0 and blocked is not None and blocked(a, b):
                    continue
                if merge_gap_m >= gap > free_gap_m and not (gap_is_wall(a, b) if gap_is_wall is not None
                                                            else gap <= max(a.u1 - a.u0, b.u1 - b.u0)):
                    continue
                pieces[i] = _combine(a, b, face_tolerance_m)
                del pieces[j]
                merged = True
                break
            if merged:
                break
    return pieces


#: gap_shows_wall's answer when the gap lies inside a solid bounded by other faces
ENCLOSED = "enclosed by faces"


def gap_shows_wall(arr: FamilyArrays, frame: FamilyFrame, a: WallPiece, b: WallPiece,
                   min_fraction: float = 0.5, strip_half_bins: int = 2, hidden_m: float = 0.15,
                   clear_bins: int = 3, bound_reach_m: float = 0.3, min_enclosed_fraction: float = 0.9) -> str:
    """Why the gap between two collinear pieces is wall, not open space ("" when it is open):
    "head seen" when a measured face line (of either piece) is seen just below the ceiling (the
    `top` slice) over at least `min_fraction` of the gap (the lintel above a door or a window, the
    wall above a cabinet); "hidden" when nothing at all (band, floor, ceiling) was seen within
    `hidden_m` of the face line there (behind a tall cabinet); ENCLOSED when nothing was seen inside the pieces' common body
    (`clear_bins` in from its faces) over `min_enclosed_fraction` of the gap while band points lie
    within `bound_reach_m` beyond both faces over `min_fraction` of it: the wall runs on inside a
    solid whose faces were seen (a party wall with linings against both faces). An opening
    without a wall shows the floor or the ceiling through the gap."""
    if arr.top is None:
        return "no ceiling slice"
    c0, c1 = frame.col(min(a.u1, b.u1)), frame.col(max(a.u0, b.u0))
    if c1 <= c0:
        return "no gap"
    hidden_bins = int(round(hidden_m / frame.v_bin_m))
    seen = arr.counts + arr.room + arr.top
    # every measured face of either piece: a pane inside a wall's thickness is one-sided, the
    # wall's own faces carry the head above the glazing
    for v in {p.v_lo if lo else p.v_hi for p in (a, b) for lo, seen_ in ((True, p.seen_lo), (False, p.seen_hi)) if seen_}:
        r = frame.row(v)
        rows = slice(max(0, r - strip_half_bins), max(0, r + strip_half_bins + 1))
        if float((arr.top[rows, c0:c1].sum(axis=0) > 0).mean()) >= min_fraction:
            return "head seen"
        near = slice(max(0, r - hidden_bins), max(0, r + hidden_bins + 1))
        if (seen[near, c0:c1].sum(axis=0) > 0).mean() <= 1 - min_fraction:
            return "hidden"
    r_lo, r_hi = frame.row(max(a.v_lo, b.v_lo)), frame.row(min(a.v_hi, b.v_hi))
    if r_hi - r_lo > 2 * clear_bins and r_lo - clear_bins >= 0:
        inside = seen[r_lo + clear_bins:r_hi - clear_bins + 1, c0:c1].sum(axis=0) > 0
        reach = int(round(bound_reach_m / frame.v_bin_m))
        below = arr.counts[max(0, r_lo - reach):r_lo + 1, c0:c1].sum(axis=0) > 0
        above = arr.counts[r_hi:r_hi + reach + 1, c0:c1].sum(axis=0) > 0
        if inside.mean() <= 1 - min_enclosed_fraction and below.mean() >= min_fraction and above.mean() >= min_fraction:
            return ENCLOSED
    return ""


def _complementary(a: WallPiece, b: WallPiece, thickness_range_m: tuple[float, float]) -> bool:
    """a seen from -v only and b from +v only, their faces a wall's thickness apart."""
    return (a.seen_lo and not a.seen_hi and b.seen_hi and not b.seen_lo
            and thickness_range_m[0] <= b.v_hi - a.v_lo <= thickness_range_m[1])


def _guessed_on_face_of(one: WallPiece, two: WallPiece, tol: float) -> bool:
    """`one` is one-sided with its open side guessed, `two` one-sided with its side seen, and
    one's face lies within `tol` of two's: the same face, seen from where two says."""
    if one.side_seen or one.seen_lo == one.seen_hi or not two.side_seen or two.seen_lo == two.seen_hi:
        return False
    return abs((one.v_lo if one.seen_lo else one.v_hi) - (two.v_lo if two.seen_lo else two.v_hi)) <= tol


def _same_line(a: WallPiece, b: WallPiece, tol: float, thickness_range_m: tuple[float, float] = (0.06, 0.6)) -> bool:
    if _guessed_on_face_of(a, b, tol) or _guessed_on_face_of(b, a, tol):
        return True
    if _complementary(a, b, thickness_range_m) or _complementary(b, a, thickness_range_m):
        return True
    for one, two in ((a, b), (b, a)):
        # a one-sided piece whose seen face lies on either face of a two-sided one, or between them
        # (a glazed stretch: frames and panes sit inside the wall's thickness), is part of it (its
        # side may have been misjudged where the other face was hidden)
        if one.seen_lo != one.seen_hi and two.seen_lo and two.seen_hi:
            seen = one.v_lo if one.seen_lo else one.v_hi
            return two.v_lo - tol <= seen <= two.v_hi + tol
    common = False
    if a.seen_lo and b.seen_lo:
        if abs(a.v_lo - b.v_lo) > tol:
            return False
        common = True
    if a.seen_hi and b.seen_hi:
        if abs(a.v_hi - b.v_hi) > tol:
            return False
        common = True
    return common


def _combine(a: WallPiece, b: WallPiece, tol: float = 0.03) -> WallPiece:
    for one, two in ((a, b), (b, a)):
        if _guessed_on_face_of(one, two, tol):   # a guessed side yields to a seen one
            return WallPiece(two.family, two.v_lo, two.v_hi, min(a.u0, b.u0), max(a.u1, b.u1), two.seen_lo,
                             two.seen_hi, a.support + b.support, two.external, two.side_evidence, True)
    for one, two in ((a, b), (b, a)):
        if one.seen_lo and not one.seen_hi and two.seen_hi and not two.seen_lo and two.v_hi > one.v_lo:
            return WallPiece(a.family, one.v_lo, two.v_hi, min(a.u0, b.u0), max(a.u1, b.u1), True, True,
                             a.support + b.support, a.external if a.external is not None else b.external,
                             "both faces seen, on different stretches")
    for one, two in ((a, b), (b, a)):
        if one.seen_lo != one.seen_hi and two.seen_lo and two.seen_hi:
            return WallPiece(two.family, two.v_lo, two.v_hi, min(a.u0, b.u0), max(a.u1, b.u1), True, True,
                             a.support + b.support, two.external, two.side_evidence)
    def face(va, sa, wa, vb, sb, wb):
        if sa and sb:
            return (va * wa + vb * wb) / (wa + wb), True
        if sa:
            return va, True
        if sb:
            return vb, True
        return None, False
    lo, seen_lo = face(a.v_lo, a.seen_lo, a.support, b.v_lo, b.seen_lo, b.support)
    hi, seen_hi = face(a.v_hi, a.seen_hi, a.support, b.v_hi, b.seen_hi, b.support)
    thickness = a.thickness if (a.seen_lo and a.seen_hi) else b.thickness if (b.seen_lo and b.seen_hi) else a.thickness
    if lo is None:
        lo = hi - thickness
    if hi is None:
        hi = lo + thickness
    return WallPiece(a.family, lo, hi, min(a.u0, b.u0), max(a.u1, b.u1), seen_lo, seen_hi, a.support + b.support,
                     a.external if a.external is not None else b.external, a.side_evidence or b.side_evidence,
                     a.side_seen or b.side_seen)


def drop_enclosed(pieces: list[WallPiece], tolerance_m: float = 0.03) -> list[WallPiece]:
    """Drop one-sided pieces whose seen face lies inside the body of a two-sided piece of the same
    family (within `tolerance_m`) over most of their length: glass panes and reveals inside a wall's
    window openings. The narrow case of `drop_returns`."""
    return drop_returns(pieces, tolerance_m, 0.5)


def drop_returns(pieces: list[WallPiece], max_thickness_m: float = 0.6, min_overlap: float = 0.5) -> list[WallPiece]:
    """Drop one-sided pieces whose seen face lies within `max_thickness_m` of a face of a parallel
    two-sided piece of the same family over at least `min_overlap` of their length: the returns of
    a reveal, a cabinet's front or a pane beside a wall, not a wall of their own."""
    two_sided = [q for q in pieces if q.seen_lo and q.seen_hi]
    keep = []
    for p in pieces:
        if not (p.seen_lo and p.seen_hi):
            face = p.v_lo if p.seen_lo else p.v_hi
            near = [q for q in two_sided if q.v_lo - max_thickness_m <= face <= q.v_hi + max_thickness_m
                    and min(p.u1, q.u1) - max(p.u0, q.u0) >= min_overlap * (p.u1 - p.u0)]
            if near:
                continue
        keep.append(p)
    return keep


def drop_reveals(per_family: list[list[WallPiece]], frames: list[FamilyFrame], reach_m: float = 4.0,
                 margin_m: float = 0.1, max_excess_m: float = 0.25, min_inside: float = 0.8) -> list[list[WallPiece]]:
    """Drop short pieces lying across a wall of another family: the reveals of its doors and
    windows and the stubs where a face line crosses it. A piece no longer than that wall's
    thickness plus `max_excess_m` whose axis lies at least `min_inside` within the wall's zone (its
    faces `margin_m` outwards, its length extended by `reach_m`: the openings between its pieces)
    is dropped."""
    zones = []
    for k, pieces in enumerate(per_family):
        for q in pieces:
            if q.seen_lo and q.seen_hi:
                zone = WallPiece(q.family, q.v_lo - margin_m, q.v_hi + margin_m, q.u0 - reach_m, q.u1 + reach_m,
                                 True, True, 0).body(frames[k])
                zones.append((k, q.thickness, zone))
    out = []
    for k, pieces in enumerate(per_family):
        keep = []
        for p in pieces:
            axis = LineString([frames[k].xy(p.u0, p.axis_v), frames[k].xy(p.u1, p.axis_v)])
            length = p.u1 - p.u0
            reveal = any(j != k and length <= t + max_excess_m and axis.intersection(zone).length >= min_inside * length
                         for j, t, zone in zones)
            if not reveal:
                keep.append(p)
        out.append(keep)
    return out


@dataclass
class WallDraft:
    """A wall axis in the local frame before it becomes a model Wall."""

    start: np.ndarray
    end: np.ndarray
    thickness: float
    piece: WallPiece
    frame: FamilyFrame
    external: bool | None = None
    joins: list = field(default_factory=list)

    @property
    def direction(self) -> np.ndarray:
        d = self.end - self.start
        return d / max(np.hypot(*d), 1e-12)

    @property
    def length(self) -> float:
        return float(np.hypot(*(self.end - self.start)))


def to_drafts(pieces: list[WallPiece], frame: FamilyFrame) -> list[WallDraft]:
    return [WallDraft(frame.xy(p.u0, p.axis_v), frame.xy(p.u1, p.axis_v), p.thickness, p, frame) for p in pieces]


def band_seen_fraction(density: np.ndarray, grid, p0: np.ndarray, p1: np.ndarray, half_width_m: float) -> float:
    """Fraction of the stretch p0 -> p1 (local metres) over which the plan density (wall-band points
    per cell, `grid` its Grid) holds points within `half_width_m` across the line."""
    along = p1 - p0
    length = float(np.hypot(*along))
    if length <= 0:
        return 0.0
    n = max(int(np.ceil(length / grid.cell_m)), 1)
    normal = np.array([-along[1], along[0]]) / length
    across = np.arange(-half_width_m, half_width_m + 1e-9, grid.cell_m)
    t = (np.arange(n) + 0.5) / n
    pts = p0[None, None, :] + t[:, None, None] * along[None, None, :] + across[None, :, None] * normal[None, None, :]
    flat, inside = grid.cell_index(pts[..., 0].ravel(), pts[..., 1].ravel())
    hit = np.zeros(flat.shape, dtype=bool)
    hit[inside] = density.ravel()[flat[inside]] > 0
    return float(hit.reshape(n, len(across)).any(axis=1).mean())


def reach_across_doorways(drafts: list[WallDraft], density: np.ndarray, grid, reach_m: float = 1.6,
                          min_fraction: float = 0.5, parallel_deg: float = 10.0) -> None:
    """Carry wall ends over a doorway that lies right beside a junction, in place (before join_walls).

    A door next to the wall a partition meets leaves a stub too short to be a face, so the partition
    seems to stop up to `reach_m` short of that wall. An end is carried to the nearest non-parallel
    wall ahead of it within `reach_m` (to its near face) when the wall band shows points on the
    partition's line over at least `min_fraction` of the gap (`band_seen_fraction`): the lintel above
    a door lies in the band, an open passage leaves it empty."""
    cos_parallel = np.cos(np.radians(parallel_deg))
    for a in drafts:
        for e in (0, 1):
            point, outward = (a.start, -a.direction) if e == 0 else (a.end, a.direction)
            best = None
            for b, hit in _crossing_axes(a, drafts, cos_parallel):
                sin_angle = abs(a.direction[0] * b.direction[1] - a.direction[1] * b.direction[0])
                gap = float((hit - point) @ outward) - 0.5 * b.thickness / max(sin_angle, 0.2)
                tb = float((hit - b.start) @ b.direction)
                if 0.05 < gap <= reach_m and 0 <= tb <= b.length and (best is None or gap < best[0]):
                    best = (gap, b)
            if best is None:
                continue
            moved = point + outward * best[0]
            if band_seen_fraction(density, grid, point, moved, 0.5 * a.thickness) >= min_fraction:
                if e == 0:
                    a.start = moved
                else:
                    a.end = moved


def join_walls(drafts: list[WallDraft], tolerance_m: float = 0.5, parallel_deg: float = 10.0) -> None:
    """Move wall ends onto the axis of the wall they meet (corners and T-junctions), in place.

    An end within `tolerance_m` (plus both half thicknesses) of another, non-parallel wall's axis
    line, at a point within that wall's extent (same margin), moves to the intersection of the two
    axis lines; the nearest such wall wins. Corners thus close without overlap or gap."""
    cos_parallel = np.cos(np.radians(parallel_deg))
    new_ends = []
    for a in drafts:
        ends = [a.start.copy(), a.end.copy()]
        for e, point in enumerate((a.start, a.end)):
            best, best_d = None, np.inf
            for b, hit in _crossing_axes(a, drafts, cos_parallel):
                margin = tolerance_m + 0.5 * (a.thickness + b.thickness)
                d = float(np.hypot(*(hit - point)))
                tb = float((hit - b.start) @ b.direction)
                if d <= margin and -margin <= tb <= b.length + margin and d < best_d:
                    # the move must keep the wall's direction (not flip it)
                    other = a.end if e == 0 else a.start
                    if float((other - hit) @ (other - point)) > 0:
                        best, best_d = hit, d
            if best is not None:
                ends[e] = best
        new_ends.append(ends)
    for a, (s, e) in zip(drafts, new_ends):
        a.start, a.end = s, e


def _crossing_axes(a: WallDraft, drafts: list[WallDraft], cos_parallel: float):
    """(b, intersection point of a's and b's axis lines) for every other draft b not parallel to a."""
    for b in drafts:
        if b is a or abs(float(a.direction @ b.direction)) > cos_parallel:
            continue
        hit = _line_intersection(a.start, a.direction, b.start, b.direction)
        if hit is not None:
            yield b, hit


def _line_intersection(p, d, q, e):
    den = d[0] * e[1] - d[1] * e[0]
    if abs(den) < 1e-9:
        return None
    t = ((q[0] - p[0]) * e[1] - (q[1] - p[1]) * e[0]) / den
    return p + t * d


def footprint_polygon(drafts: list[WallDraft], room_polygon: Polygon | None, close_m: float = 0.8) -> Polygon:
    """The storey's outline: the union of the wall bodies and the scanned rooms, closed over
    openings by `close_m`, holes filled."""
    shapes = [LineString([w.start, w.end]).buffer(w.thickness / 2, cap_style="flat") for w in drafts if w.length > 0]
    if room_polygon is not None:
        shapes.append(room_polygon)
    union = unary_union(shapes).buffer(close_m, join_style="mitre").buffer(-close_m, join_style="mitre")
    if union.is_empty:
        return Polygon()
    if union.geom_type != "Polygon":
        union = max(union.geoms, key=lambda g: g.area)
    return Polygon(union.exterior)


def is_exterior(draft: WallDraft, footprint: Polygon, probe_m: float = 0.25) -> bool:
    """True when the outside of the building (outside `footprint`) lies just beyond one face of the wall."""
    n = np.array([-draft.direction[1], draft.direction[0]])
    samples = [draft.start + (draft.end - draft.start) * f for f in (0.25, 0.5, 0.75)]
    outside = 0
    for p in samples:
        for sign in (1, -1):
            q = p + sign * n * (draft.thickness / 2 + probe_m)
            if not footprint.contains(Point(q)):
                outside += 1
                break
    return outside >= 2


def _canonical(drafts: list[WallDraft], position_step_m: float = 0.05):
    """(draft, start, end) sorted by direction (whole degrees in [0, 180)), offset across it and
    position along it, each pointing along its rounded direction."""
    out = []
    for w in drafts:
        angle = int(round(float(np.degrees(np.arctan2(w.direction[1], w.direction[0]))))) % 180
        axis = np.array([np.cos(np.radians(angle)), np.sin(np.radians(angle))])
        start, end = (w.start, w.end) if float(w.direction @ axis) >= 0 else (w.end, w.start)
        offset = float(start[1] * axis[0] - start[0] * axis[1])
        out.append(((angle, int(round(offset / position_step_m)), float(start @ axis)), w, start, end))
    out.sort(key=lambda t: t[0])
    return [(w, start, end) for _, w, start, end in out]


def make_walls(drafts: list[WallDraft], storey_id: str, base_z: float, height: float, start_index: int = 0,
               min_length_m: float = 0.4) -> list[Wall]:
    """Model walls from joined drafts at least `min_length_m` long; confidence grows with the seen faces
    and the point support per metre. Walls are ordered and oriented the same way whatever the order
    the directions were found in (by direction to the degree, then position across and along), so a
    denser or re-run scan numbers its walls alike."""
    walls = []
    for w, start, end in _canonical(drafts):
        if w.length < min_length_m:
            continue
        p = w.piece
        assumed = [] if (p.seen_lo and p.seen_hi) else ["thickness"]
        confidence = (0.9 if not assumed else 0.6) * min(1.0, p.support / max(w.length, 1e-6) / 500.0) ** 0.25
        walls.append(Wall(id=f"W{storey_id[1:] if storey_id.startswith('S') else storey_id}-{start_index + len(walls)}",
                          storey_id=storey_id, start=[float(v) for v in start], end=[float(v) for v in end],
                          thickness=float(w.thickness), base_z=float(base_z), height=float(height),
                          is_external=w.external, confidence=float(round(confidence, 3)),
                          point_support=int(p.support), assumed=assumed))
    return walls


def drop_doubtful(pieces: list[WallPiece], min_length_m: float = 0.4, min_unseen_side_length_m: float = 1.0) -> list[WallPiece]:
    """Pieces worth a wall: at least `min_length_m` long, and one-sided pieces whose open side was
    never seen (no floor, ceiling or terrain beside either face: corners, clutter) at least
    `min_unseen_side_length_m` long."""
    return [q for q in pieces if q.u1 - q.u0 >= min_length_m
            and (q.side_seen or (q.seen_lo and q.seen_hi) or q.u1 - q.u0 >= min_unseen_side_length_m)]


def extend_along_outline(pieces: list[WallPiece], frame: FamilyFrame, outline: Polygon | None,
                         probe_m: float = 0.2, step_m: float = 0.1, max_extend_m: float = 12.0) -> list[WallPiece]:
    """Pieces of one family with their ends moved along their line as far as the storey's floor
    `outline` (plan polygon of the scanned floor and ceiling) keeps running beside them: a point
    `probe_m` beyond one face inside it, one `probe_m` beyond the other face outside it. The
    building's edge is a wall even where the wall band shows none (a glazed façade, the low ends
    of a gable under a pitched roof). Only pieces showing that pattern at their middle are moved,
    in `step_m` steps, at most `max_extend_m`, never onto another piece of the same line (bodies
    overlapping across it), and only halfway to one that moves towards it too."""
    if outline is None or outline.is_empty:
        return pieces
    from shapely import contains_xy

    def pattern(p: WallPiece, u: np.ndarray) -> np.ndarray:
        """Per u: +1 when the room lies beyond the high face and the outside beyond the low face, -1 the reverse, 0 neither."""
        out = np.zeros(len(u), np.int8)
        for sign, v_in, v_out in ((1, p.v_hi + probe_m, p.v_lo - probe_m), (-1, p.v_lo - probe_m, p.v_hi + probe_m)):
            a, b = frame.xy(u, np.full(len(u), v_in)), frame.xy(u, np.full(len(u), v_out))
            out[contains_xy(outline, a[0], a[1]) & ~contains_xy(outline, b[0], b[1])] = sign
        return out

    out = []
    signs = [int(pattern(p, np.array([0.5 * (p.u0 + p.u1)]))[0]) for p in pieces]
    for p, sign in zip(pieces, signs):
        if sign == 0:
            out.append(p)
            continue
        # pieces on this line (their bodies overlap across it); one that also moves towards this
        # piece takes half the gap
        others = [(q, s) for q, s in zip(pieces, signs) if q is not p and q.v_lo < p.v_hi and p.v_lo < q.v_hi]
        u0, u1 = p.u0, p.u1
        steps = np.arange(1, int(max_extend_m / step_m) + 1) * step_m
        for direction in (-1, 1):
            u = (p.u0 - steps) if direction < 0 else (p.u1 + steps)
            run = pattern(p, u) == sign
            n = int(np.argmin(run)) if not run.all() else len(run)
            if n == 0:
                continue
            reach = float(u[n - 1])
            for q, q_sign in others:   # stop short of a piece beyond (or over) this end
                if direction > 0 and q.u1 > p.u1:
                    reach = min(reach, max(p.u1, 0.5 * (p.u1 + q.u0) if q_sign and q.u0 > p.u1 else q.u0))
                if direction < 0 and q.u0 < p.u0:
                    reach = max(reach, min(p.u0, 0.5 * (p.u0 + q.u1) if q_sign and q.u1 < p.u0 else q.u1))
            if direction < 0:
                u0 = min(u0, reach)
            else:
                u1 = max(u1, reach)
        out.append(WallPiece(p.family, p.v_lo, p.v_hi, u0, u1, p.seen_lo, p.seen_hi, p.support, p.external,
                             p.side_evidence, p.side_seen))
    return out


def run(points: PointCloud, frame: ScanFrame, surfaces: SlabSurfaces, storeys: list[Storey],
        plan_rasters: dict[str, PlanRaster], params: Params, ctx: StageContext) -> StageResult:
    """Every storey's walls: direction families, faces, pairs, one-sided walls, merges and joins
    (parameters `walls`; `plan.cell_m` to follow a sparse scan's coarser plan cell).

    Returns products {"walls": [Wall]}; diagnostics {storey id: families_deg, direction_histogram,
    family_labels image, faces, pairings, one_sided (with side evidence), top_slice_used,
    histogram_cells, footprint polygon}."""
    from cloud2ifc.engine.stages.slabs import footprint_mask, mask_outline, storey_cover
    p = params.walls
    plan = plan_rasters
    warnings: list[str] = []
    if not plan:  # no storeys (the slabs stage said why): no walls
        return StageResult({"walls": []}, {}, warnings)
    dominant = frame.dominant_direction_deg
    labels, families, extents, occupied, diag = [], [], [], [], {}
    for storey in storeys:
        raster = plan[storey.id]
        line_deg, coherence = orientations(raster.mask)
        fams, fam_hist = direction_families(line_deg, coherence, raster.mask, raster.grid.cell_m, dominant,
                                               min_support_m=2 * p.min_length_m,
                                               tolerance_deg=p.angle_tolerance_deg)
        lab = family_labels(line_deg, coherence, raster.mask, fams)
        rows, cols = np.nonzero(lab >= 0)
        x, y = raster.grid.centres(rows, cols)
        weight = raster.density[rows, cols].astype(np.float64)
        which = lab[rows, cols]
        fams = [refine_angle(x[which == k], y[which == k], weight[which == k], f) for k, f in enumerate(fams)]
        rows, cols = np.nonzero(raster.density > 0)
        if len(rows):
            bx = np.array([cols.min(), cols.max() + 1, cols.max() + 1, cols.min()]) * raster.grid.cell_m + raster.grid.x0
            by = np.array([rows.min(), rows.min(), rows.max() + 1, rows.max() + 1]) * raster.grid.cell_m + raster.grid.y0
        else:
            bx = by = np.zeros(0)
        labels.append(lab)
        families.append(fams)
        extents.append((bx, by))
        occupied.append(occupied_points(raster.density > 0, raster.grid))
        diag[storey.id] = {"families_deg": fams, "direction_histogram": fam_hist,
                           "family_labels": lab, "faces": [], "pairings": [], "one_sided": []}
    grid = next(iter(plan.values())).grid if plan else None
    # each family's arrays cover its walls and what a merge or a look behind a face may reach; a
    # sparse scan's coarser plan cell (see the plan stage) coarsens the bins along the faces alike
    sparse_factor = max(1, int(round(grid.cell_m / params.plan.cell_m)))
    acc = FaceAccumulator(grid, surfaces.histogram, storeys, labels, families, extents,
                             u_bin_m=0.1 * sparse_factor, top_below_ceiling_m=p.top_below_ceiling_m,
                             region_reach_m=0.5 * p.merge_gap_m + 1.0, occupied=occupied)
    for chunk in points.chunks(params.io.chunk_points):
        acc.add(chunk)
        ctx.report(0.5)
    sgrid = surfaces.grid
    walls = []
    for s_index, (storey, level) in enumerate(zip(storeys, surfaces.levels)):
        room = storey_cover(level)   # the floor under its ceiling: not the terrain or a terrace beside it
        inside = footprint_mask(room)
        outline = mask_outline(inside, sgrid, 0.05)
        room_polygon = Polygon(outline) if len(outline) >= 3 else None
        # the building's edge: where the slab above ends (a porch or terrace at floor level has
        # none); the floor's edge where there is no slab above (an attic under a pitched roof)
        edge = mask_outline(footprint_mask(level.ceiling.mask), sgrid, 0.05) if level.ceiling is not None else outline
        edge_polygon = Polygon(edge) if len(edge) >= 3 else None
        rows, cols = np.nonzero(inside)
        centre = np.array(sgrid.centres(rows, cols)).mean(axis=1) if len(rows) else np.zeros(2)
        per_family = []
        candidates = []   # per family, per region: (lines, faces)
        for k, regions in enumerate(acc.regions[s_index]):
            candidates.append([])
            for region in regions:
                arr, frame = region.arrays, region.frame
                lines = face_lines(arr.labelled, min_points=2 * p.min_face_length_m / frame.u_bin_m)
                candidates[k].append((lines, extract_faces(arr, frame, k, lines, p.min_face_length_m,
                                                              p.min_height_fraction, min_top_fraction=0.0)))
        # walls reach the ceiling, furniture does not; a scan whose faces are hardly ever seen just
        # below the ceiling (a sagging or unseen ceiling) cannot tell them apart that way
        use_top = top_slice_usable([f for per_region in candidates for _, faces in per_region for f in faces],
                                      p.min_top_fraction)
        if not use_top:
            warnings.append(
                f"storey {storey.id}: wall faces are rarely seen just below the ceiling: walls were not "
                f"required to reach it (furniture may be taken for walls)")
        diag[storey.id]["top_slice_used"] = use_top
        diag[storey.id]["histogram_cells"] = int(sum(g.nv * g.nu for regions in acc.regions[s_index] for g in regions))
        region_of = {}   # id(piece) -> its region index: pieces of different regions never merge
        for k, regions in enumerate(acc.regions[s_index]):
            per_family.append([])
            for r, (region, (lines, faces)) in enumerate(zip(regions, candidates[k])):
                arr, frame = region.arrays, region.frame
                if use_top:
                    faces = [f for f in faces if f.top_fraction >= p.min_top_fraction]
                faces = drop_furniture_faces(faces, arr, frame, lines)
                pieces, leftovers = pair_faces(faces, p.min_thickness_m, p.max_thickness_m, p.min_face_length_m,
                                                  arr.counts, frame, arr.room, p.max_solid_thickness_m)

                def thickness_of(face, u0, u1, body_sign, frame=frame):
                    exterior = _beyond_is_outside(frame, 0.5 * (u0 + u1), face.v, body_sign, inside, sgrid)
                    return p.default_exterior_thickness_m if exterior else p.default_interior_thickness_m

                def side_of(face, u0, u1, frame=frame):
                    normal = frame.xy(0.0, 1.0) - frame.xy(0.0, 0.0)
                    towards_centre = float(np.dot(centre - frame.xy(0.5 * (u0 + u1), face.v), normal))
                    return (-1 if towards_centre > 0 else 1), "side not seen: wall placed towards the building centre"

                one_sided = one_sided_pieces(leftovers, thickness_of, p.min_length_m, side_of)
                per_family[k] += pieces + one_sided
                region_of.update((id(q), r) for q in pieces + one_sided)
                d = diag[storey.id]
                d["faces"] += [f.as_dict(frame) for f in faces]
                d["pairings"] += [{"family": k, "v_lo": q.v_lo, "v_hi": q.v_hi, "u0": q.u0, "u1": q.u1}
                                  for q in pieces]
                d["one_sided"] += [{"family": k, "v_lo": q.v_lo, "v_hi": q.v_hi, "u0": q.u0, "u1": q.u1,
                                    "evidence": q.side_evidence} for q in one_sided]
        drafts = []
        frames = acc.frames[s_index]
        per_family = drop_reveals(per_family, frames, p.merge_gap_m)
        per_family = [drop_returns(pieces, p.max_thickness_m) for pieces in per_family]
        for k, pieces in enumerate(per_family):
            crossing = [q.body(frames[j]) for j, other in enumerate(per_family) if j != k for q in other]
            blocked = _crossing_test(frames[k], crossing)
            for r, region in enumerate(acc.regions[s_index][k]):
                def gap_is_wall(a, b, arr=region.arrays, frame=region.frame):
                    return gap_shows_wall(arr, frame, a, b, p.min_top_fraction)
                mine = [q for q in pieces if region_of[id(q)] == r]
                merged = drop_enclosed(merge_collinear(mine, p.merge_gap_m, blocked=blocked,
                                                             gap_is_wall=gap_is_wall if use_top else None,
                                                             thickness_range_m=(p.min_thickness_m, p.max_thickness_m)))
                # the building's edge carries a façade on across glazing and a gable down to its low ends
                merged = extend_along_outline(merged, frames[k], edge_polygon)
                drafts += to_drafts(drop_doubtful(merged, p.min_length_m, p.min_unseen_side_length_m), frames[k])
        reach_across_doorways(drafts, plan[storey.id].density, plan[storey.id].grid, p.doorway_reach_m)
        join_walls(drafts, p.join_tolerance_m)
        footprint = footprint_polygon(drafts, room_polygon)
        for w in drafts:
            w.external = is_exterior(w, footprint)
        diag[storey.id]["footprint"] = [list(c) for c in footprint.exterior.coords] if not footprint.is_empty else []
        walls += make_walls(drafts, storey.id, storey.elevation, storey.height, 0, p.min_length_m)
    return StageResult({"walls": walls}, diag, warnings)


def _crossing_test(frame, bodies, clearance_m: float = 0.03, beyond_m: float = 0.1):
    """blocked(a, b) for walls.merge_collinear: True when one of `bodies` (plan polygons of walls of
    other directions) runs across the gap between pieces a and b: it enters the gap (`clearance_m`
    inside their faces) and reaches `beyond_m` past both faces (a wall that passes through the line;
    a wall ending on it from one side, as at a T-junction, or a reveal does not split it)."""
    from shapely.strtree import STRtree
    tree = STRtree(bodies) if bodies else None

    def rect(u0, u1, v0, v1):
        return Polygon([frame.xy(u0, v0), frame.xy(u1, v0), frame.xy(u1, v1), frame.xy(u0, v1)])

    def blocked(a, b) -> bool:
        if tree is None:
            return False
        u0, u1 = min(a.u1, b.u1), max(a.u0, b.u0)
        lo, hi = max(a.v_lo, b.v_lo), min(a.v_hi, b.v_hi)
        v0, v1 = lo + clearance_m, hi - clearance_m
        if v1 <= v0:
            v0 = v1 = 0.5 * (lo + hi)
            v1 += 1e-3
        gap = rect(u0, u1, v0, v1)
        below, above = rect(u0, u1, lo - beyond_m - 1e-3, lo - beyond_m), rect(u0, u1, hi + beyond_m, hi + beyond_m + 1e-3)
        return any(bodies[i].intersects(below) and bodies[i].intersects(above)
                   for i in tree.query(gap, predicate="intersects"))
    return blocked


def _beyond_is_outside(frame, u: float, v: float, sign: int, inside: np.ndarray, grid, probe_m: float = 0.45) -> bool:
    """True when `probe_m` beyond a face on side `sign` (+1 towards +v) lies outside the scanned
    storey (`inside`: its floor and ceiling area on `grid`): the face's wall is exterior."""
    x, y = frame.xy(u, v + sign * probe_m)
    col, row = int((x - grid.x0) / grid.cell_m), int((y - grid.y0) / grid.cell_m)
    return not (0 <= row < grid.rows and 0 <= col < grid.cols) or not inside[row, col]
