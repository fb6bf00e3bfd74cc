"""Slabs: the z-density histogram -> horizontal surfaces -> floors, ceilings -> slabs.

Two passes over the points, each a sum of per-chunk histograms (so a streamed cloud gives the same
result as one in memory):

1. `ZHistogram`: counts and summed z per z bin (the summed z gives each peak's height finer than a bin).
2. `SurfaceRasters`: for each candidate surface (a peak), a coarse plan raster of its own points and of
   the points just above and just below it.

A surface is a *floor* when, cell by cell over the plan cells it covers, the space just above it
holds points (walls, furniture: the room) and the space just below it is empty (the slab), a *ceiling*
in the opposite case; cells with points on both sides (vertical structure passing through the level,
such as a facade seen from outside) are no evidence either way.
Ceilings below and floors above within the thickness limits are paired by geometry into slabs, so an
extra surface (a table level) or a missing one (no roof scanned) never shifts the others.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import cv2
import numpy as np
import shapely
from scipy import ndimage, signal
from shapely.geometry import Polygon

from cloud2ifc.engine.core.memory import MemoryBudget, fit_cell
from cloud2ifc.engine.core.rasters import Grid, HeldCounts, clipped_cell_index
from cloud2ifc.engine.core.zhist import ZHistogram, padded_table, z_bins
from cloud2ifc.engine.core.parallel import default_jobs, in_order
from cloud2ifc.engine.core.progress import StageContext
from cloud2ifc.engine.core.extent import extent_summary
from cloud2ifc.engine.errors import InputError, NoBuildingError
from cloud2ifc.engine.model import PointCloud
from cloud2ifc.engine.params import Params
from cloud2ifc.engine.products import CEILING, FLOOR, OTHER, Level, SlabSurfaces, StageResult, Surface



#: How many standard deviations of its own spread a surface's band reaches from its peak at the
#: least (`find_surfaces`): a noisier scan's surfaces get wider bands, so that their tails do not
#: reach the probes beside a neighbouring surface (3.5: 0.05 % of a Gaussian's points lie beyond).
NOISE_TAIL_SIGMAS = 3.5


def find_surfaces(hist: ZHistogram, min_fraction: float = 0.05, half_width_m: float = 0.03,
                  max_half_width_m: float = 0.15, spread_rel_height: float = 0.9,
                  merge_valley_ratio: float = 0.5, min_contrast: float = 2.0,
                  min_small_fraction: float = 0.01) -> tuple[list[Surface], float]:
    """Peaks of the z histogram whose prominence reaches `min_fraction` of the strongest one, or
    `min_small_fraction` of it when the peak rises at least `min_contrast` times above the counts
    around it (its base): a level covering a small part of the plan (a split-level wing, a
    mezzanine) is a peak far below the largest floor's, yet it stands out of the walls passing its
    height. A plateau wider than the 1 m window has no prominence and is no surface.

    Each surface's z band reaches down and up to where its peak has fallen by `spread_rel_height`
    of its prominence (a real floor or ceiling is not a perfect plane: a slight sag or a
    range-dependent scanner error spreads it over several centimetres), at least `half_width_m` and
    at most `max_half_width_m` from the peak, and never into the band of the next surface. Two
    neighbouring peaks with no real valley between them (the valley stays above
    `merge_valley_ratio` of the lower peak) are one surface. A surface's z here is its peak's bin
    centre; `SurfaceRasters` refines it to the mean z of the points of its band. Returns
    (surfaces ordered by z, the prominence threshold used).
    """
    counts = hist.counts.astype(np.float64)
    if counts.sum() == 0:
        return [], 0.0
    wlen = max(3, int(round(1.0 / hist.bin_m)))
    # zeros around: a floor in the first bin (nothing scanned below it) is a peak too
    padded = np.concatenate([[0.0], counts, [0.0]])
    with warnings.catch_warnings():   # zero prominences (wide plateaus) are dropped just below
        warnings.filterwarnings("ignore", "some peaks have a prominence of 0")   # scipy's PeakPropertyWarning
        peaks, props = signal.find_peaks(padded, prominence=0, wlen=wlen)
    prominences = props["prominences"]
    if len(peaks) == 0 or prominences.max() <= 0:
        return [], 0.0
    threshold = float(min_fraction * prominences.max())
    standing_out = (prominences >= min_small_fraction * prominences.max()) & \
        (prominences >= min_contrast * (padded[peaks] - prominences))
    strong = ((prominences >= threshold) | standing_out) & (prominences > 0)
    peaks, prominences = peaks[strong], prominences[strong]
    _, _, left, right = signal.peak_widths(padded, peaks, rel_height=spread_rel_height, wlen=wlen)
    # the surface's own spread (noise, drift): its tails reach NOISE_TAIL_SIGMAS standard deviations
    # out, a Gaussian's full width at half its prominence being 2.355 of them
    half_widths = signal.peak_widths(padded, peaks, rel_height=0.5, wlen=wlen)[0]
    tails = NOISE_TAIL_SIGMAS * half_widths / 2.355
    groups: list[list[int]] = []
    for k in range(len(peaks)):
        if groups:
            prev = groups[-1][-1]
            valley = padded[peaks[prev]:peaks[k] + 1].min()
            if valley >= merge_valley_ratio * min(padded[peaks[prev]], padded[peaks[k]]):
                groups[-1].append(k)
                continue
        groups.append([k])
    half, max_half = half_width_m / hist.bin_m, max_half_width_m / hist.bin_m
    bands = []   # (peak, lo, hi) in padded-bin units, lo/hi as bin edges
    for g in groups:
        top = g[int(np.argmax(padded[peaks[g]]))]
        # as far as the strongest peak's fall too: a lesser peak of the group (a sagging ceiling's
        # near part) has a small prominence of its own and so a narrow width
        reach = max(half, tails[top])
        lo = max(min(left[g[0]], left[top], peaks[top] - reach), peaks[top] - max_half)
        hi = min(max(right[g[-1]], right[top], peaks[top] + reach), peaks[top] + max_half)
        bands.append([peaks[top], lo, hi, float(prominences[g].max())])
    for a, b in zip(bands[:-1], bands[1:]):
        if a[2] > b[1]:  # overlapping bands: split at the lowest bin between the two peaks
            cut = a[0] + int(np.argmin(padded[a[0]:b[0] + 1])) + 0.5
            a[2], b[1] = min(a[2], cut), max(b[1], cut)
    surfaces = []
    for peak, lo, hi, prominence in bands:
        z = float(hist.centres[peak - 1])
        z_lo, z_hi = hist.z0 + (lo - 1 + 0.5) * hist.bin_m, hist.z0 + (hi - 1 + 0.5) * hist.bin_m
        inside = (hist.centres >= z_lo) & (hist.centres <= z_hi)
        surfaces.append(Surface(z=z, half_width_m=max(z - z_lo, z_hi - z), count=int(counts[inside].sum()),
                                prominence=prominence, z_lo=z_lo, z_hi=z_hi))
    return surfaces, threshold


@dataclass
class SurfaceRasters:
    """Per surface i: plan counts of its own points (`on[i]`), of the points in the probe band just
    above (`above[i]`) and just below (`below[i]`), which stop short of the neighbouring surfaces'
    bands, and in the whole probe reach above and below (`above_full[i]`, `below_full[i]`, through
    the neighbours' bands), all (n_surfaces, rows, cols) on `grid`, and the summed z of its own
    points (`sum_z[i]`, for its mean height).

    `add` holds the raster indices of up to `max_held_indices` points and counts them together
    (a chunk reaches rows across the whole site, so a count per chunk would cost the site's area
    each time): call `flush` (or `refine`, which does) after the last chunk."""

    grid: Grid
    hist: ZHistogram
    tables: list[np.ndarray]   # z-bin label tables, one per role: own, above, below, then the full probes' layers
    on: np.ndarray
    above: np.ndarray
    below: np.ndarray
    above_full: np.ndarray
    below_full: np.ndarray
    sum_z: np.ndarray
    bands: list[list[tuple[float, float]]]
    role_output: list[int]     # per table, which of (on, above, below, above_full, below_full) it counts into
    max_held_indices: int = 32_000_000
    held: list[HeldCounts] = field(init=False)

    def __post_init__(self) -> None:
        outputs = (self.on, self.above, self.below, self.above_full, self.below_full)
        self.held = [HeldCounts(out, self.max_held_indices // len(outputs)) for out in outputs]

    @classmethod
    def empty(cls, surfaces: list[Surface], hist: ZHistogram, grid: Grid, probe_m: float = 0.5,
              margin_m: float = 0.01, gap_m: float = 0.05) -> "SurfaceRasters":
        """Rasters for `surfaces` (ordered by z); the probe bands start `gap_m` beyond a surface's
        band (sloping ground crossing the band goes on just past it in the next cells: no sign of a
        room on either side) and reach `probe_m` from it; the near probes stop `margin_m` short of
        the neighbouring surface's band, the full ones do not (they overlap: `_layered_tables`)."""
        n = len(surfaces)
        bands: list[list[tuple[float, float]]] = [[], [], [], [], []]
        for i, s in enumerate(surfaces):
            top = surfaces[i + 1].z_lo - margin_m if i + 1 < n else np.inf
            bottom = surfaces[i - 1].z_hi + margin_m if i > 0 else -np.inf
            bands[0].append((s.z_lo, s.z_hi))
            bands[1].append((s.z_hi + gap_m, min(s.z_hi + probe_m, top)))
            bands[2].append((max(s.z_lo - probe_m, bottom), s.z_lo - gap_m))
            bands[3].append((s.z_hi + gap_m, s.z_hi + probe_m))
            bands[4].append((s.z_lo - probe_m, s.z_lo - gap_m))
        full_above, full_below = _layered_tables(hist, bands[3]), _layered_tables(hist, bands[4])
        tables = [hist.table(b) for b in bands[:3]] + full_above + full_below
        role_output = [0, 1, 2] + [3] * len(full_above) + [4] * len(full_below)
        shape = (n, grid.rows, grid.cols)   # int32 counts: half the memory traffic of every sum
        return cls(grid, hist, tables, *(np.zeros(shape, np.int32) for _ in range(5)), np.zeros(n), bands,
                   role_output)

    def add(self, xyz: np.ndarray) -> None:
        """Add a chunk of (n, 3) points."""
        self.hold(self.indices(xyz))

    def indices(self, xyz: np.ndarray) -> tuple[list[np.ndarray], np.ndarray] | None:
        """What a chunk of (n, 3) points adds, for `hold`: (per role (one per table), the flat
        raster index of each point in that role's bands; summed z per surface), None for nothing.
        Reads only the rasters' constants: chunks can be prepared on several threads."""
        n = len(self.bands[0])
        if n == 0 or len(xyz) == 0:
            return None
        tables = [padded_table(t) for t in self.tables]
        bins = z_bins(xyz[:, 2], self.hist.z0, self.hist.bin_m, len(self.hist.counts))
        near = np.flatnonzero(np.max(tables, axis=0)[bins] >= 0)
        if len(near) == 0:
            return None
        bins, z = bins[near], xyz[near, 2]
        flat = clipped_cell_index(self.grid, xyz[near, 0], xyz[near, 1])
        cells = self.grid.rows * self.grid.cols
        index_type = np.int32 if n * cells < 2**31 else np.int64
        flat = flat.astype(index_type)
        per_role, sum_z = [], None
        for role in range(len(tables)):
            label = tables[role][bins]
            hit = np.flatnonzero(label >= 0)
            index = label[hit].astype(index_type)
            index *= cells
            index += flat[hit]
            per_role.append(index)
            if role == 0:
                sum_z = np.bincount(label[hit], z[hit], n)
        return per_role, sum_z

    def hold(self, prepared: tuple[list[np.ndarray], np.ndarray] | None) -> None:
        """Take what `indices` computed for a chunk (chunks in order: the sums of z then do not
        depend on the threads)."""
        if prepared is None:
            return
        per_role, sum_z = prepared
        for output, index in zip(self.role_output, per_role):
            self.held[output].add(index)
        self.sum_z += sum_z

    def flush(self) -> None:
        """Count the raster indices held by `add`."""
        for held in self.held:
            held.flush()

    def refine(self, surfaces: list[Surface], min_probe_m: float = 0.05, min_layer_gap_m: float = 0.05) -> None:
        """Count what `add` holds, set each surface's z to the mean z of its points and its count to
        their number, then bridge the near probes a neighbouring band cut short (`bridge_cut_probes`)."""
        self.flush()
        counts = self.on.reshape(len(surfaces), -1).sum(axis=1)
        for s, n, total in zip(surfaces, counts, self.sum_z):
            if n:
                s.z, s.count = float(total / n), int(n)
        self.bridge_cut_probes(surfaces, min_probe_m, min_layer_gap_m)

    def slab_faces(self, lower: int, upper: int, gap_m: float, min_slab_gap_m: float = 0.08,
                   slab_overlap: float = 0.5, min_room_share: float = 0.05) -> bool:
        """Whether bands `lower` and `upper`, `gap_m` apart, are the two faces of one slab (a ceiling
        and the floor on it): at least a slab's thinnest apart, of comparable extent (the smaller
        covers `slab_overlap` of the larger's cells), lying over each other (the smaller within
        `slab_overlap` on the larger), and the upper one with a room on it (points just above it in
        `min_room_share` of its cells: walls and furniture). Extent and overlap leave out the cells
        that walls pass through (points in both full probes): every band holds the walls. Lamps a few centimetres under a
        ceiling may cover as much of the plan, but nothing stands on the ceiling over them; desks
        beside a split level's ceiling lie elsewhere in plan."""
        if gap_m < min_slab_gap_m:
            return False
        a, b = ((self.on[i] > 0) & ~((self.above_full[i] > 0) & (self.below_full[i] > 0)) for i in (lower, upper))
        small, large = sorted((int(a.sum()), int(b.sum())))
        band = self.on[upper] > 0
        return (small >= slab_overlap * large and int((a & b).sum()) >= slab_overlap * small
                and int((band & (self.above[upper] > 0)).sum()) >= min_room_share * int(band.sum()))

    def bridge_cut_probes(self, surfaces: list[Surface], min_probe_m: float = 0.05,
                          min_layer_gap_m: float = 0.05, min_slab_gap_m: float = 0.08,
                          slab_overlap: float = 0.5) -> None:
        """Where the next band lies so close that a surface's near probe towards it is shorter than
        `min_probe_m` (judged on it, the surface would always look empty on that side), the probe
        on that side becomes the neighbour's near probe beyond it. A neighbour at least
        `min_layer_gap_m` away is another layer (lamps or wall tops under a ceiling, desks beside a
        wing's ceiling): its points count in too, so plan cell by plan cell, where both bands hold
        points the higher one has points under it (the ceiling over its lamps) and the lower one
        points above it (no ceiling), and where only one does each is judged as if the other were
        not there. A nearer neighbour is the same surface spread by the registration or a slight
        tilt: its points do not count (they would make each half furniture on the other). One
        neighbour is bridged, from the near probes as counted (a chain of close bands does not
        add up). The two faces of a slab (`slab_faces`) are not bridged: the short probe between
        them is the slab's inside, empty (wide, noisy bands of a thin slab leave it short)."""
        n = len(surfaces)
        faces = [i + 1 < n and self.slab_faces(i, i + 1, surfaces[i + 1].z - surfaces[i].z, min_slab_gap_m,
                                               slab_overlap) for i in range(n)]
        cut_above = [i + 1 < n and hi - lo < min_probe_m and not faces[i] for i, (lo, hi) in enumerate(self.bands[1])]
        cut_below = [i > 0 and hi - lo < min_probe_m and not faces[i - 1] for i, (lo, hi) in enumerate(self.bands[2])]

        def through(j: int, beyond: np.ndarray, gap_m: float) -> np.ndarray:
            return beyond + self.on[j] if gap_m >= min_layer_gap_m else beyond.copy()

        bridged_above = [through(i + 1, self.above[i + 1], surfaces[i + 1].z - surfaces[i].z) if cut_above[i]
                         else None for i in range(n)]
        bridged_below = [through(i - 1, self.below[i - 1], surfaces[i].z - surfaces[i - 1].z) if cut_below[i]
                         else None for i in range(n)]
        for i in range(n):
            if bridged_above[i] is not None:
                self.above[i] += bridged_above[i]
            if bridged_below[i] is not None:
                self.below[i] += bridged_below[i]


def _layered_tables(hist: ZHistogram, ranges: list[tuple[float, float]]) -> list[np.ndarray]:
    """`ZHistogram.table`s for z ranges that may overlap: a bin inside m of the ranges carries the
    label of each of them in one of m tables (layers)."""
    centres = hist.centres
    inside = np.array([(centres >= lo) & (centres <= hi) for lo, hi in ranges]).reshape(len(ranges), -1)
    layer = np.cumsum(inside, axis=0) - 1      # how many earlier ranges hold the bin
    tables = []
    for k in range(int(inside.sum(axis=0).max(initial=0))):
        table = np.full(len(centres), -1, np.int16)
        for i in range(len(ranges)):
            table[inside[i] & (layer[i] == k)] = i
        tables.append(table)
    return tables


def classify_surfaces(surfaces: list[Surface], rasters: SurfaceRasters, min_area_m2: float = 4.0,
                      min_side_ratio: float = 0.01, dominance: float = 5.0, wall_reach_cells: int = 2,
                      region_gap_cells: int = 1, min_presence: float = 0.3, same_level_m: float = 0.08,
                      storey_height_m: tuple[float, float] = (2.0, 8.0),
                      min_overlap: float = 0.5, small_floor_share: float = 0.25,
                      unpaired: list[Surface] | None = None) -> tuple[list[Surface], list[int]]:
    """Set each surface's role (floor / ceiling / other), area and evidence, and split off the parts
    of a band that are another level (a split-level wing's ceiling at the height of the desks in
    the main building). Returns (the surfaces, ordered by z, the index of each one's rasters).

    The evidence is judged per plan cell over the cells a surface covers (grown by one cell, to
    reach the walls standing on it or hanging under it). A cell with points both just above and just
    below the surface is vertical structure passing through its level (a facade seen from outside,
    the edge of a stair hole, a shaft): it says nothing about which side the room is on and is left
    out. Of the other cells, those with points only above vote "floor" (walls and furniture of the
    room on it), those with points only below vote "ceiling". A floor needs `dominance` times more
    floor votes than ceiling votes and, above it, at least `min_side_ratio` of its own point count
    (a lone plane with a few stray points is not a room); a ceiling the opposite. Surfaces smaller
    than `min_area_m2`, counted over the cells not passed through by vertical structure, are "other".
    Sets Surface.area_m2 (that area), above / below (points in the voting cells),
    cells_above / cells_below (the votes), cells_through (the cells left out) and walled: the
    fraction of the outer edge of its footprint (`footprint_mask`) with points above it within
    `wall_reach_cells` (walls standing along it; the terrain's outer edge is where the scan ends).

    The whole band is judged on the near probes (which stop short of the neighbouring bands). Then
    each part of it (its cells off the walls, more than `region_gap_cells` apart; walls cross every
    band and would join a wing's floor with every wall of the main building) of at least `min_area_m2` is
    judged alone, on the full probes on a side where no neighbouring surface within the probe
    reaches `min_presence` of the part's inner cells (a neighbour elsewhere in plan must not cut its
    probe short); a part found to be a floor or a ceiling the band as a whole is not becomes a
    surface of its own (the band keeps the rest) when it has a partner (`_has_partner`: a floor part
    a ceiling a storey's height, `storey_height_m`, above it over `min_overlap` of it; a ceiling
    part likewise a floor) and no band within `same_level_m` already plays
    that role (`_twin`). A part whose cells vote both ways on the near probes (neither side
    `dominance` times the other) is first parted by the nearest votes (`_vote_regions`), each side
    judged on its own cells: the terrain and a basement's ceiling in one band, a thin wall apart.
    A floor part down to `small_floor_share` of `min_area_m2` is kept under a ceiling part of at
    least `min_area_m2` (furniture hides most of a small wing's floor; its ceiling, split off its
    band, shows the room is there); a desk under a whole band's ceiling is not kept. Ceiling parts
    of at least `min_area_m2` with no floor partner are appended to `unpaired` when given
    (`hidden_floors` looks under them).
    """
    cell_m = rasters.grid.cell_m
    min_part_m2 = small_floor_share * min_area_m2
    for i, s in enumerate(surfaces):
        _judge(s, rasters.on[i] > 0, rasters.above[i], rasters.below[i], cell_m, min_area_m2, min_side_ratio,
               dominance, wall_reach_cells)
    candidates: list[tuple[int, Surface]] = []
    small: set[int] = set()   # ids of the floor parts smaller than min_area_m2
    for i, s in enumerate(surfaces):
        occupied = rasters.on[i] > 0
        near = [t for j, t in enumerate(surfaces) if j != i and abs(t.z - s.z) < same_level_m]
        flat = occupied & ~((rasters.above[i] > 0) & (rasters.below[i] > 0))   # not walls passing through
        for region in _regions(flat, occupied, region_gap_cells, min_part_m2 / cell_m ** 2):
            if (region & flat).sum() * cell_m ** 2 < min_part_m2:
                continue
            # count 0: the cells' votes alone decide whether the region is one side or mixed
            whole = Surface(z=s.z, half_width_m=s.half_width_m, count=0, prominence=s.prominence)
            _judge(whole, region, rasters.above[i], rasters.below[i], cell_m, min_area_m2, min_side_ratio, dominance,
                   wall_reach_cells)
            # votes for both sides: a thin wall alone may part the terrain outside from a basement's
            # ceiling inside, each side is judged alone
            mixed = whole.cells_above > 0 and whole.cells_below > 0 and whole.role == OTHER
            for part in (_vote_regions(region, rasters.above[i], rasters.below[i], min_part_m2 / cell_m ** 2)
                         if mixed else [region]):
                part_m2 = (part & flat).sum() * cell_m ** 2
                if part_m2 < min_part_m2:
                    continue
                above, below = _part_probes(surfaces, rasters, i, part, min_presence)
                piece = Surface(z=s.z, half_width_m=s.half_width_m, count=int(rasters.on[i][part].sum()),
                                prominence=s.prominence, z_lo=s.z_lo, z_hi=s.z_hi)
                # a side's cells hold its votes already: grown, they would reach the other side's
                _judge(piece, part, above, below, cell_m, min_area_m2 if part_m2 >= min_area_m2 else min_part_m2,
                       min_side_ratio, dominance, wall_reach_cells, grow_cells=0 if mixed else 1,
                       point_dominance=dominance ** 2)
                if part_m2 < min_area_m2 and piece.role != FLOOR:
                    continue
                if piece.role not in (s.role, OTHER) and not _twin(piece, near, surfaces, storey_height_m,
                                                                   min_overlap):
                    candidates.append((i, piece))
                    if part_m2 < min_area_m2:
                        small.add(id(piece))
    levels = surfaces + [q for _, q in candidates]
    ceiling_parts = [q for _, q in candidates if q.role == CEILING]
    parts: dict[int, list[Surface]] = {}
    for i, q in candidates:
        if id(q) in small and not _has_partner(q, ceiling_parts, storey_height_m, min_overlap):
            continue
        if _has_partner(q, levels, storey_height_m, min_overlap):
            q.reason += " (a part of its band judged alone)"
            parts.setdefault(i, []).append(q)
        elif unpaired is not None and q.role == CEILING:
            unpaired.append(q)
    out: list[Surface] = []
    index: list[int] = []
    for i, s in enumerate(surfaces):
        occupied = rasters.on[i] > 0
        mine = parts.get(i, [])
        rest = occupied & ~np.any([q.mask for q in mine], axis=0) if mine else occupied
        if mine and rest.any():
            s.count = int(rasters.on[i][rest].sum())
            _judge(s, rest, rasters.above[i], rasters.below[i], cell_m, min_area_m2, min_side_ratio, dominance,
                   wall_reach_cells)
        for q in ([s] if rest.any() else []) + mine:
            out.append(q)
            index.append(i)
    return out, index


def _twin(part: Surface, near: list[Surface], surfaces: list[Surface], storey_height_m: tuple[float, float],
          min_overlap: float) -> bool:
    """Whether one of the bands `near` (within a slab's thinnest of `part`) plays `part`'s role
    already: for a floor any of them with a ceiling over it among `surfaces` (`_has_partner`: one
    floor whose rooms the stations' registration put a few centimetres apart: the two would
    compete for one ceiling; the terrain a few centimetres below the ground floor has none), for a
    ceiling one over `min_overlap` of it (terrain a few centimetres below a basement's ceiling is
    no twin of it)."""
    if part.role == FLOOR:
        return any(t.role == FLOOR and (_has_partner(t, surfaces, storey_height_m, min_overlap)
                                        or _shares_ceiling(part, t, surfaces, storey_height_m, min_overlap))
                   for t in near)
    return any(t.role == part.role and overlap_fraction(_flat(part), _flat(t)) >= min_overlap for t in near)


def _shares_ceiling(part: Surface, other: Surface, surfaces: list[Surface], storey_height_m: tuple[float, float],
                    min_overlap: float) -> bool:
    """Whether floor `other` lies under a ceiling among `surfaces` that covers `min_overlap` of floor
    `part`, over at least `min_overlap` of `part`'s area: a ground floor whose band takes in the level
    terrain around it has a ceiling over only a small share of itself, but over as much of it as the
    rooms the registration lifted a few centimetres (terrain beside the building meets the ceiling
    only along its edge)."""
    lo, hi = storey_height_m
    part_cells = _flat(part).sum()
    return any(c.role == CEILING and lo <= c.z - part.z <= hi and overlap_fraction(_flat(part), _flat(c)) >= min_overlap
               and _area_under(other, c) >= min_overlap * part_cells for c in surfaces)


def _has_partner(part: Surface, surfaces: list[Surface], storey_height_m: tuple[float, float],
                 min_overlap: float) -> bool:
    """Whether a floor `part` has a ceiling among `surfaces` a storey's height (`storey_height_m`,
    (min, max)) above it, or a ceiling part a floor as far below it, with `min_overlap` of the floor
    lying under the ceiling: a split level's floor and ceiling, not the terrain beside the building."""
    lo, hi = storey_height_m
    if part.role == FLOOR:
        return any(t.role == CEILING and lo <= t.z - part.z <= hi
                   and overlap_fraction(_flat(part), _flat(t)) >= min_overlap for t in surfaces)
    return any(t.role == FLOOR and lo <= part.z - t.z <= hi
               and overlap_fraction(_flat(t), _flat(part)) >= min_overlap for t in surfaces)


def _judge(s: Surface, occupied: np.ndarray, above: np.ndarray, below: np.ndarray, cell_m: float,
           min_area_m2: float, min_side_ratio: float, dominance: float, wall_reach_cells: int,
           grow_cells: int = 1, point_dominance: float | None = None) -> None:
    """The votes of `classify_surfaces` over the cells `occupied` of surface `s` grown by
    `grow_cells` (to the walls standing on it), with the probe counts `above` and `below`: sets
    its mask, area, evidence, walled, role and reason. With `point_dominance`, a ceiling also wins
    with fewer than `dominance` times the cells above it when it has more cells and
    `point_dominance` times the points: a wing's roof seen from raised stations outside leaves a
    point or two over many cells of its ceiling, where the lamps and walls below it leave dozens
    (a floor gets no such allowance: a lamp plate's full probe reaches the dense ceiling above)."""
    s.mask = occupied
    cover = _dilate(occupied, grow_cells)
    up, down = cover & (above > 0), cover & (below > 0)
    through = up & down
    up, down = up & ~through, down & ~through
    # a band through the walls (door and window heads) is no surface: only its cells off them count
    s.flat = occupied & ~through
    s.area_m2 = float(s.flat.sum() * cell_m ** 2)
    s.above, s.below = int(above[up].sum()), int(below[down].sum())
    s.cells_above, s.cells_below, s.cells_through = int(up.sum()), int(down.sum()), int(through.sum())
    edge = _outer_edge(footprint_mask(occupied))
    standing = _dilate(cover & (above > 0), wall_reach_cells)
    s.walled = float((edge & standing).sum() / edge.sum()) if edge.any() else 0.0
    room_above = s.above >= min_side_ratio * s.count
    room_below = s.below >= min_side_ratio * s.count
    votes = f"{s.cells_above} cells with points above only, {s.cells_below} below only"
    if s.area_m2 < min_area_m2:
        s.role, s.reason = OTHER, f"area {s.area_m2:.1f} m2 below {min_area_m2} m2"
    elif room_above and _dominates(s.cells_above, s.cells_below, s.above, s.below, dominance, None):
        s.role, s.reason = FLOOR, f"room above, empty below ({votes})"
    elif room_below and _dominates(s.cells_below, s.cells_above, s.below, s.above, dominance, point_dominance):
        s.role, s.reason = CEILING, f"room below, empty above ({votes})"
    elif not room_above and not room_below:
        s.role, s.reason = OTHER, "nothing above or below it (a lone plane, not a room)"
    else:
        s.role, s.reason = OTHER, f"points on both sides (a furniture level: {votes})"


def _dominates(cells: int, other_cells: int, points: int, other_points: int, dominance: float,
               point_dominance: float | None) -> bool:
    """Whether a side's votes (`cells` holding `points`) outweigh the other side's: `dominance`
    times its cells, or, with `point_dominance`, more cells and `point_dominance` times its points."""
    if cells >= dominance * other_cells:
        return True
    return point_dominance is not None and cells > other_cells and points >= point_dominance * other_points


def _regions(seeds: np.ndarray, mask: np.ndarray, gap_cells: int, min_seed_cells: float = 0.0) -> list[np.ndarray]:
    """The parts of `seeds` whose cells lie more than `gap_cells` apart, each as the cells of `mask`
    within `gap_cells` of it (a floor with the foot of the walls around it); parts with fewer than
    `min_seed_cells` cells of `seeds` are left out."""
    n, labels = cv2.connectedComponents(_dilate(seeds, gap_cells).astype(np.uint8))
    # a speckled band parts into thousands: a full-size mask for each would cost gigabytes
    seeds_per_part = np.bincount(labels[seeds], minlength=n)
    return [(labels == k) & mask for k in np.flatnonzero(seeds_per_part >= max(min_seed_cells, 1)) if k > 0]


def _vote_regions(part: np.ndarray, above: np.ndarray, below: np.ndarray, min_cells: float = 0.0) -> list[np.ndarray]:
    """The connected parts of `part` grown by a cell (to the walls on it) nearest to a cell voting
    floor (points above it only) and nearest to one voting ceiling (points below it only), each
    side alone, those of fewer than `min_cells` cells left out: in one band, the terrain outside
    meets a basement's ceiling inside across no more than the wall between them. [part] when only
    one side has votes."""
    rows, cols = np.nonzero(_dilate(part, 1))
    box = slice(rows.min(), rows.max() + 1), slice(cols.min(), cols.max() + 1)
    cover, up, down = _dilate(part, 1)[box], above[box] > 0, below[box] > 0
    floor_votes, ceiling_votes = cover & up & ~down, cover & down & ~up
    if not floor_votes.any() or not ceiling_votes.any():
        return [part]
    _, (r, c) = ndimage.distance_transform_edt(~(floor_votes | ceiling_votes), return_indices=True)
    nearer_floor = floor_votes[r, c]
    out = []
    for side in (nearer_floor, ~nearer_floor):
        n, labels, stats, _ = cv2.connectedComponentsWithStats((cover & side).astype(np.uint8))
        # a noisy band parts into thousands of specks: a full-size mask for each would cost gigabytes
        for k in np.flatnonzero(stats[:, cv2.CC_STAT_AREA] >= min_cells):
            if k == 0:
                continue
            region = np.zeros_like(part)
            region[box] = labels == k
            out.append(region)
    return out


def _part_probes(surfaces: list[Surface], rasters: SurfaceRasters, i: int, part: np.ndarray,
                 min_presence: float, rim_cells: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """The (above, below) probe counts for `part` of surface i: on each side the full probe when no
    neighbouring surface starting within its reach covers `min_presence` of the part's inner cells
    (its footprint less a rim of `rim_cells`, where the walls stand: walls cross every band),
    else the near probe."""
    kernel = np.ones((2 * rim_cells + 1, 2 * rim_cells + 1), np.uint8)
    inner = cv2.erode(footprint_mask(part).astype(np.uint8), kernel, borderValue=0).astype(bool)
    if not inner.any():
        inner = part
    reach_above, reach_below = rasters.bands[3][i][1], rasters.bands[4][i][0]

    def present(j: int) -> bool:
        return bool((rasters.on[j][inner] > 0).sum() >= min_presence * inner.sum())

    blocked_above = any(present(j) for j, t in enumerate(surfaces) if j > i and t.z_lo < reach_above)
    blocked_below = any(present(j) for j, t in enumerate(surfaces) if j < i and t.z_hi > reach_below)
    return (rasters.above[i] if blocked_above else rasters.above_full[i],
            rasters.below[i] if blocked_below else rasters.below_full[i])


def overlap_fraction(a: np.ndarray, b: np.ndarray, grow_cells: int = 3) -> float:
    """Fraction of the cells of mask `a` that lie under mask `b` (b grown by `grow_cells`)."""
    n = a.sum()
    if n == 0:
        return 0.0
    grown = _dilate(b, grow_cells)
    return float((a & grown).sum() / n)


def shared_overlap(a: np.ndarray, b: np.ndarray, grow_cells: int = 3) -> float:
    """The larger of `overlap_fraction(a, b)` and `overlap_fraction(b, a)`: how much of the smaller
    of two surfaces lies over the other. A ground floor flush with the terrain around it covers far
    more than its ceiling, yet the whole ceiling lies over it."""
    return max(overlap_fraction(a, b, grow_cells), overlap_fraction(b, a, grow_cells))


def footprint_mask(mask: np.ndarray, close_cells: int = 3) -> np.ndarray:
    """A surface's plan occupancy closed over wall footprints and furniture shadows, holes filled.
    Computed on the mask's bounding box with a margin the closing cannot cross (the same cells as on
    the whole raster): a band's parts are small against the site, and filling holes costs the area."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    out = np.zeros(mask.shape, bool)
    if rows.size == 0:
        return out
    margin = 2 * close_cells + 2
    box = (slice(max(rows[0] - margin, 0), rows[-1] + margin + 1), slice(max(cols[0] - margin, 0), cols[-1] + margin + 1))
    part = mask[box]
    closed = _dilate(part, close_cells)
    if close_cells > 0:
        kernel = np.ones((2 * close_cells + 1, 2 * close_cells + 1), np.uint8)
        closed = cv2.erode(closed.astype(np.uint8), kernel, borderValue=0).astype(bool)
    out[box] = ndimage.binary_fill_holes(closed | part)
    return out


def storey_cover(level: "Level", grow_cells: int = 3) -> np.ndarray:
    """The plan cells a storey covers: its floor and ceiling cells, and when it has a ceiling only
    those under it (grown by `grow_cells`): a terrace or the terrain beside an L-shaped building at
    floor level has open sky above, so it is not part of the storey. Parts of the ceiling's band that
    reach no floor cell (within `grow_cells`) are left out: the terrain a few cm under a basement's
    ceiling lies in that band, far from the basement's floor."""
    if level.ceiling is None:
        return level.floor.mask
    ceiling = _parts_touching(level.ceiling.mask, _dilate(level.floor.mask, grow_cells))
    return (level.floor.mask | ceiling) & _dilate(ceiling, grow_cells)


def storey_plan(level: "Level", cell_m: float, reach_m: float = 1.0, min_area_m2: float = 4.0,
                others: np.ndarray | None = None) -> np.ndarray:
    """The plan cells a storey stands on, off its walls and furniture bands: its floor cells (off
    the walls, closed, holes filled) within `reach_m` of its ceiling, and the parts of its ceiling
    reaching over its floor (furniture hides much of a floor from the stations; the terrain beside
    the building has no ceiling), its parts smaller than `min_area_m2` left out; its floor alone
    when it has no ceiling. Unlike `storey_cover` it leaves out whatever else lies in the ceiling's
    band (a split-level wing's ceiling is at the height of the desks in the main building).
    `others`: the cells of the storeys beside a split level (`levels_beside`), left out before and
    after the holes are filled (the cupboard tops and desks in its bands ring the main building:
    filled, they made the wing's plan the whole house). `cell_m`: the masks' cell size."""
    free = ~others if others is not None else np.ones(level.floor.mask.shape, bool)
    floor = footprint_mask(_flat(level.floor) & free) & free
    if level.ceiling is None:
        return floor
    ceiling = _flat(level.ceiling) & free   # not closed: the walls keep a wing's ceiling apart from the desks beside it
    reach = max(1, int(np.ceil(reach_m / cell_m)))
    plan = footprint_mask((floor & _dilate(ceiling, reach)) | _parts_touching(ceiling, _dilate(floor, reach))) & free
    # window sills and heads in the two bands meet along the facades: small parts are no plan
    n, labels, stats, _ = cv2.connectedComponentsWithStats(plan.astype(np.uint8))
    large = np.flatnonzero(stats[:, cv2.CC_STAT_AREA] * cell_m ** 2 >= min_area_m2)
    return np.isin(labels, large[large > 0])


#: How far out of a storey's plan its walls may stand (m): past their outer faces.
STOREY_WALL_REACH_M = 1.0


def _parts_touching(mask: np.ndarray, other: np.ndarray) -> np.ndarray:
    """The connected parts of `mask` that share a cell with `other`."""
    n, labels = cv2.connectedComponents(mask.astype(np.uint8))
    touching = np.unique(labels[mask & other])
    return np.isin(labels, touching[touching > 0])


def levels_beside(levels: list["Level"]) -> list[list[int]]:
    """Per level, the levels it is a split level beside: those whose z span (floor to ceiling, the
    floor alone without one) overlaps its own (a wing half a storey up from the hall has its floor
    under the hall's ceiling; a mezzanine shares the ceiling of the double-height room it looks
    into) and that cover more plan (`storey_cover`): the main storeys; of two under one ceiling (a
    gallery and its hall, whose covers both take in that ceiling), the lower. Stacked storeys never
    overlap."""
    spans = [(level.floor.z, level.ceiling.z if level.ceiling is not None else level.floor.z) for level in levels]
    covers = [float(storey_cover(level).sum()) for level in levels]

    def main_beside(j: int, k: int) -> bool:
        return spans[j][0] < spans[k][0] if same_ceiling(levels[j], levels[k]) else covers[j] > covers[k]

    return [[j for j, (lo, hi) in enumerate(spans) if j != k and lo < spans[k][1] and spans[k][0] < hi
             and main_beside(j, k)] for k in range(len(levels))]


def same_ceiling(a: "Level", b: "Level") -> bool:
    """Whether two levels (not the same one) lie under one ceiling (a gallery and its hall), by
    the ceiling's height: a project read back holds a copy per level."""
    return a is not b and a.ceiling is not None and b.ceiling is not None and a.ceiling.z == b.ceiling.z


def split_levels(levels: list["Level"]) -> list[bool]:
    """Per level, whether it is a split level (beside a main storey, `levels_beside`)."""
    return [bool(beside) for beside in levels_beside(levels)]


def storey_regions(surfaces: SlabSurfaces, margin_m: float, facade_reach_m: float = 0.4) -> list[np.ndarray]:
    """Per level, the plan cells (on the surfaces' grid) its walls may stand on: a split level's
    plan (`storey_plan`, off the storeys beside it) grown by `margin_m` (out past the walls' outer
    faces); for the other storeys everywhere (their floors and ceilings are what a real scan sees
    least well) but that grown plan of a split level beside them, outside their own plan
    (`storey_plan`) grown by `facade_reach_m` (a wing's walls cross the heights of the storeys
    below and above it: seen from there, they were taken for theirs, and the wing's own went as
    their copies; the facade the wing stands against, out to its outer face, stays the main
    storey's; their covers are no guide: the wing's walls cross their ceiling's or floor's band)."""
    grow = max(1, int(np.ceil(margin_m / surfaces.grid.cell_m)))
    levels = surfaces.levels
    beside = levels_beside(levels)
    covers = [storey_cover(level) for level in levels]
    wings = [_dilate(storey_plan(level, surfaces.grid.cell_m, others=np.any([covers[j] for j in mine], axis=0)), grow)
             if mine else None for level, mine in zip(levels, beside)]
    regions = []
    for j in range(len(levels)):
        if wings[j] is not None:
            regions.append(wings[j])
            continue
        region = np.ones((surfaces.grid.rows, surfaces.grid.cols), bool)
        own = [k for k, mine in enumerate(beside) if j in mine]
        if own:
            claim = _dilate(storey_plan(levels[j], surfaces.grid.cell_m),
                            max(1, int(np.ceil(facade_reach_m / surfaces.grid.cell_m))))
            for k in own:
                region &= ~(wings[k] & ~claim)
        regions.append(region)
    return regions


def building_extent(footprint: np.ndarray, wall_cells: np.ndarray, reach_cells: int = 6,
                    close_cells: int = 2) -> np.ndarray:
    """A storey's plan extent out to the outer face of its walls: the scanned `footprint` (floor or
    ceiling cells, closed) joined with the `wall_cells` (cells holding points just above a floor or
    just below a ceiling: the walls standing on it) within `reach_cells` of it, closed by
    `close_cells` and holes filled. Wall cells farther out (a room seen through a door, the terrain)
    are left out. Returns a bool mask on the footprint's grid."""
    base = footprint_mask(footprint)
    near = wall_cells & _dilate(base, reach_cells)
    return footprint_mask(base | near, close_cells)


def _outer_edge(mask: np.ndarray) -> np.ndarray:
    """The cells of `mask` next to a cell outside it (the raster's border counts as outside)."""
    outside = np.pad(~mask, 1, constant_values=True)
    return mask & _dilate(outside, 1)[1:-1, 1:-1]


def _dilate(mask: np.ndarray, cells: int) -> np.ndarray:
    """Binary dilation by a (2 cells + 1) square."""
    if cells <= 0:
        return mask
    kernel = np.ones((2 * cells + 1, 2 * cells + 1), np.uint8)
    return cv2.dilate(mask.astype(np.uint8), kernel).astype(bool)


def mask_outline(mask: np.ndarray, grid: Grid, simplify_m: float = 0.1) -> list[list[float]]:
    """The outline of the largest connected region of `mask` as a counter-clockwise polygon
    [[x, y], ...] in metres (non-convex shapes kept), simplified with tolerance `simplify_m`."""
    if not mask.any():
        return []
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    contour = max(contours, key=cv2.contourArea)[:, 0, :].astype(np.float64)
    if len(contour) < 3:
        return []
    # contour points are pixel centres of the boundary cells: grow by half a cell to the cell edges
    xy = np.column_stack([grid.x0 + (contour[:, 0] + 0.5) * grid.cell_m,
                          grid.y0 + (contour[:, 1] + 0.5) * grid.cell_m])
    poly = Polygon(xy).buffer(grid.cell_m / 2, join_style="mitre").simplify(simplify_m)
    if poly.geom_type != "Polygon":
        poly = max(poly.geoms, key=lambda g: g.area)
    poly = shapely.geometry.polygon.orient(poly, sign=1.0)
    return [[float(x), float(y)] for x, y in np.asarray(poly.exterior.coords)[:-1]]


def pair_levels(surfaces: list[Surface], min_storey_height_m: float = 2.0, max_storey_height_m: float = 8.0,
                min_thickness_m: float = 0.08, max_thickness_m: float = 0.8,
                min_overlap: float = 0.5, min_walled: float = 0.5,
                same_surface_m: float = 0.05) -> tuple[list[Level], list[str]]:
    """Group floors and ceilings into storeys by geometry (never by index parity), each level by what
    it is, so that one odd level never takes the others with it.

    The ceiling over a floor is the lowest ceiling above it that overlaps it in plan
    (`shared_overlap`: at least `min_overlap` of the smaller of the two lies over the other) and is
    not more than `max_storey_height_m` above it. Nearer than `min_storey_height_m`, that ceiling
    makes the floor a low level (a crawl space under the ground floor) when it covers most of the
    floor and is about as large (see `_ceiling_over`): reported, not a storey; a low ceiling over
    a small part of the floor (a bulkhead, a table) is passed over. When several floors share one ceiling (a table
    level, a raised platform, terrain seen beside the building), the one with the most area under
    it is the storey's floor; two of them less than `same_surface_m` apart are one floor split in two
    peaks (the registration or a slight tilt put its rooms a few centimetres apart): the one with
    more area under the ceiling takes in the other (`_absorb`). A floor without a ceiling is a storey when it lies inside the building
    (overlaps a storey's footprint), not within a storey's height above a storey floor nor less
    than `min_thickness_m` above a ceiling over `min_overlap` of it (no slab is that thin:
    that ceiling's band, seen a few cm higher from a station the registration lifted); with no
    ceiling anywhere, the largest floor bounded by walls (`Surface.walled` >= `min_walled`: walls
    stand along its outer edge) is the one open storey. A floor with another floor a slab's thickness
    (`min_thickness_m` to `max_thickness_m`) over `min_overlap` of it has no room above: it is that
    slab's underside, left out (`_floor_over`). Every other floor (the terrain outside the
    walls, a crawl space, a level inside a storey) is left out with a note saying which and why.
    A ceiling pairs with the floor above it within the thickness limits (the two faces of one
    slab). Returns (levels ordered by elevation, notes on the floors left out).
    """
    notes: list[str] = []
    floors = [s for s in surfaces if s.role == FLOOR]
    ceilings = [s for s in surfaces if s.role == CEILING]
    chosen: dict[int, Surface] = {}     # id(ceiling) -> its floor
    no_ceiling: list[Surface] = []
    low: list[tuple[Surface, Surface]] = []   # floors under a ceiling nearer than a storey's height
    galleries: list[tuple[Surface, Surface]] = []   # (floor, the ceiling it shares with a storey's floor)
    for f in floors:
        slab_top = _floor_over(f, floors, min_thickness_m, max_thickness_m, min_overlap)
        if slab_top is not None:
            notes.append(f"level at z={f.z:.2f} m left out: the floor at z={slab_top.z:.2f} m lies "
                         f"{slab_top.z - f.z:.2f} m over most of it, a slab's thickness (no room between: "
                         f"that slab's underside)")
            continue
        ceiling = _ceiling_over(f, ceilings, min_storey_height_m, max_storey_height_m, min_overlap,
                                (min_thickness_m, max_thickness_m), floors)
        if ceiling is None:
            no_ceiling.append(f)
        elif ceiling.z - f.z < min_storey_height_m:
            low.append((f, ceiling))
        else:
            rival = chosen.get(id(ceiling))
            if rival is not None and abs(f.z - rival.z) < same_surface_m:
                winner, other = (f, rival) if _area_under(f, ceiling) > _area_under(rival, ceiling) else (rival, f)
                one_band = (other.z_lo, other.z_hi) == (winner.z_lo, winner.z_hi)
                notes.append(f"parts of the floor at z={winner.z:.2f} m taken as one (furniture between them)"
                             if one_band else f"levels at z={other.z:.2f} m and z={winner.z:.2f} m taken as one floor "
                             f"({abs(f.z - rival.z) * 100:.0f} cm apart: the registration or a slight tilt)")
                _absorb(winner, other)
                chosen[id(ceiling)] = winner
                continue
            if rival is not None and abs(f.z - rival.z) >= min_storey_height_m and \
                    ceiling.z - max(f.z, rival.z) >= min_storey_height_m:
                # a storey's height over the other and under the ceiling: a gallery in a double-height room
                chosen[id(ceiling)], gallery = (f, rival) if f.z < rival.z else (rival, f)
                galleries.append((gallery, ceiling))
                notes.append(f"level at z={gallery.z:.2f} m: a mezzanine, {gallery.z - chosen[id(ceiling)].z:.2f} m over "
                             f"the floor at z={chosen[id(ceiling)].z:.2f} m under the same ceiling at z={ceiling.z:.2f} m "
                             f"(a storey of its own, named as a split level)")
                continue
            if rival is None or _area_under(f, ceiling) > _area_under(rival, ceiling):
                chosen[id(ceiling)], f = f, rival
            if f is not None:
                winner = chosen[id(ceiling)]
                what = (f"{f.z - winner.z:.2f} m above that floor (a platform or furniture level)" if f.z > winner.z
                        else f"{winner.z - f.z:.2f} m below that floor, with less of its plan under that ceiling")
                notes.append(f"level at z={f.z:.2f} m left out: under the ceiling at z={ceiling.z:.2f} m of the floor "
                             f"at z={winner.z:.2f} m, {what}")
    ceiling_of = {id(f): c for c in ceilings for f in [chosen.get(id(c))] if f is not None}
    notes += [_low_level_note(f, c, chosen.values(), ceiling_of, min_storey_height_m, min_overlap) for f, c in low]
    storey_floors = sorted(chosen.values(), key=lambda f: f.z)
    footprints = [footprint_mask(f.mask | ceiling_of[id(f)].mask) for f in storey_floors]
    for gallery, ceiling in galleries:   # its own floor's footprint: the hall's ceiling is the hall's
        ceiling_of[id(gallery)] = ceiling
        storey_floors.append(gallery)
        footprints.append(footprint_mask(gallery.mask))
    building = np.any(footprints, axis=0) if footprints else None
    open_floors = []
    for f in no_ceiling:
        below = [g for g in storey_floors if 0 < f.z - g.z < min_storey_height_m]
        # no slab is thinner: the ceiling's band seen a few cm higher by a station the registration lifted
        on_ceiling = [c for c in ceilings if 0 < f.z - c.z < min_thickness_m
                      and overlap_fraction(_flat(f), _flat(c)) >= min_overlap]
        if building is not None and overlap_fraction(f.mask, building) < min_overlap:
            notes.append(f"level at z={f.z:.2f} m left out: terrain (no ceiling over it, outside the building's "
                         f"walls)")
        elif on_ceiling:
            notes.append(f"level at z={f.z:.2f} m left out: {f.z - on_ceiling[0].z:.2f} m over the ceiling at "
                         f"z={on_ceiling[0].z:.2f} m it lies on, less than a slab's {min_thickness_m} m (that ceiling, "
                         f"seen higher by a station the registration lifted)")
        elif below:
            notes.append(f"level at z={f.z:.2f} m left out: no ceiling over it, {f.z - below[-1].z:.2f} m above the "
                         f"floor at z={below[-1].z:.2f} m, less than a storey (furniture or a platform)")
        elif building is not None:
            storey_floors.append(f)
            footprints.append(footprint_mask(f.mask))
        elif f.walled >= min_walled:
            open_floors.append(f)
        else:
            notes.append(f"level at z={f.z:.2f} m left out: terrain (no ceiling over it and no walls along "
                         f"{1 - f.walled:.0%} of its edge)")
    if open_floors:
        # no ceiling anywhere: the largest floor bounded by walls is the one open storey
        keep = max(open_floors, key=lambda f: f.area_m2)
        storey_floors.append(keep)
        footprints.append(footprint_mask(keep.mask))
        notes += [f"level at z={f.z:.2f} m left out: no ceiling anywhere, and smaller than the open floor at "
                  f"z={keep.z:.2f} m" for f in open_floors if f is not keep]
    order = np.argsort([f.z for f in storey_floors])
    levels = []
    for k in order:
        f = storey_floors[k]
        underside = [c for c in ceilings if min_thickness_m <= f.z - c.z <= max_thickness_m
                     and shared_overlap(f.mask, c.mask) >= min_overlap * 0.5]
        levels.append(Level(floor=f, ceiling=ceiling_of.get(id(f)),
                            floor_underside=max(underside, key=lambda c: c.z) if underside else None,
                            footprint=footprints[k]))
    return levels, notes


def _absorb(surface: Surface, other: Surface) -> None:
    """Make `surface` the one surface it and `other` (the same level split in two z peaks) are:
    masks joined, z the mean of both bands' points, counts and votes added."""
    total = surface.count + other.count
    surface.z = (surface.z * surface.count + other.z * other.count) / max(total, 1)
    surface.z_lo, surface.z_hi = min(surface.z_lo, other.z_lo), max(surface.z_hi, other.z_hi)
    surface.half_width_m = max(surface.z - surface.z_lo, surface.z_hi - surface.z)
    cell_m2 = surface.area_m2 / max(int(_flat(surface).sum()), 1)
    surface.mask = surface.mask | other.mask
    surface.flat = _flat(surface) | _flat(other)
    surface.area_m2 = float(surface.flat.sum() * cell_m2)
    surface.count = total
    for name in ("above", "below", "cells_above", "cells_below", "cells_through"):
        setattr(surface, name, getattr(surface, name) + getattr(other, name))
    surface.reason += f"; with the band at z={other.z:.2f} m, the same level"


def _low_level_note(floor: Surface, ceiling: Surface, storey_floors, ceiling_of: dict[int, Surface],
                    min_storey_height_m: float, min_overlap: float) -> str:
    """Why a floor under a ceiling nearer than `min_storey_height_m` is left out: inside a storey
    (above one of `storey_floors` and under its ceiling, `ceiling_of` by id, over `min_overlap` of
    it) it is a level in that room (the tops of its walls, a platform: a crawl space lies under a
    storey, not inside one), else a crawl space."""
    head = f"level at z={floor.z:.2f} m left out: only {ceiling.z - floor.z:.2f} m under its ceiling at z={ceiling.z:.2f} m"
    inside = [g for g in storey_floors if g.z < floor.z < ceiling_of[id(g)].z
              and overlap_fraction(_flat(floor), _flat(ceiling_of[id(g)])) >= min_overlap]
    if inside:
        g = inside[0]
        return (f"{head}, inside the storey on the floor at z={g.z:.2f} m under its ceiling at "
                f"z={ceiling_of[id(g)].z:.2f} m (wall tops or a platform)")
    return f"{head}, less than a storey's {min_storey_height_m} m (a crawl space)"


def _floor_over(floor: Surface, floors: list[Surface], min_thickness_m: float, max_thickness_m: float,
                min_overlap: float) -> Surface | None:
    """The floor a slab's thickness (`min_thickness_m` to `max_thickness_m`) over `floor` covering
    at least `min_overlap` of it, or None. With no room between, `floor` is that slab's underside
    judged a floor (the floor above lies within the probe over it)."""
    over = [g for g in floors if min_thickness_m <= g.z - floor.z <= max_thickness_m
            and overlap_fraction(_flat(floor), _flat(g)) >= min_overlap]
    return min(over, key=lambda g: g.z) if over else None


def _ceiling_over(floor: Surface, ceilings: list[Surface], min_storey_height_m: float, max_storey_height_m: float,
                  min_overlap: float, thickness_m: tuple[float, float] = (0.08, 0.8),
                  floors: list[Surface] = ()) -> Surface | None:
    """The lowest ceiling above `floor`, at most `max_storey_height_m` above it, overlapping it in
    plan (`shared_overlap` >= `min_overlap`), passing over a ceiling lower than
    `min_storey_height_m` unless it covers at least `min_overlap` of the floor, is at least
    `min_overlap` of its area and is the underside of a slab (one of `floors` a slab's thickness,
    `thickness_m` (min, max), above it lies over `min_overlap` of the floor) or no ceiling a
    storey's height up covers that much of the floor (a bulkhead, a table or a worktop is not the
    ceiling of a crawl space, nor the sills in a split-level wing's band of the main building's
    lamps, under the wing's own ceiling); None when there is none."""
    above = sorted((c for c in ceilings if 0 < c.z - floor.z <= max_storey_height_m
                    and shared_overlap(floor.mask, c.mask) >= min_overlap), key=lambda c: c.z)
    for c in above:
        if c.z - floor.z >= min_storey_height_m:
            if not _under_a_wider_ceiling(c, floor, above, min_overlap):
                return c
        # judged on the cells off the walls: a low ceiling's walls hem in a small floor beside it
        elif overlap_fraction(_flat(floor), _flat(c)) >= min_overlap and c.area_m2 >= min_overlap * floor.area_m2 \
                and (any(thickness_m[0] <= f.z - c.z <= thickness_m[1]
                         and overlap_fraction(_flat(floor), _flat(f)) >= min_overlap for f in floors)
                     or not any(h.z - floor.z >= min_storey_height_m
                                and overlap_fraction(_flat(floor), _flat(h)) >= min_overlap for h in above)):
            return c
    return None


def _under_a_wider_ceiling(c: Surface, floor: Surface, ceilings: list[Surface], min_overlap: float,
                           hanging_m: tuple[float, float] = (0.08, 0.5)) -> bool:
    """Whether ceiling `c` lies under a higher one of `ceilings`: one `hanging_m` (min, max) above
    it (nearer, it is the same ceiling in two z peaks) that covers `min_overlap` of `floor` too (the lamps hanging in a small room, a split-level
    wing's, judged a ceiling over its floor), or, when `c` covers less than `min_overlap` of
    `floor`, one over at least `min_overlap` of `c` that covers the floor or is larger than `c` by
    1 / `min_overlap`: the top of a tall cupboard, the lamps or a bulkhead in the room under that
    ceiling, not the room's ceiling."""
    if any(hanging_m[0] <= h.z - c.z <= hanging_m[1] and overlap_fraction(_flat(floor), _flat(h)) >= min_overlap for h in ceilings):
        return True
    if overlap_fraction(_flat(floor), _flat(c)) >= min_overlap:
        return False
    return any(h.z > c.z and overlap_fraction(_flat(c), _flat(h)) >= min_overlap
               and (overlap_fraction(_flat(floor), _flat(h)) >= min_overlap or c.area_m2 < min_overlap * h.area_m2)
               for h in ceilings)


def _flat(s: Surface) -> np.ndarray:
    """A surface's cells off the walls (`Surface.flat`), its whole mask when not judged."""
    return s.flat if s.flat is not None else s.mask


def _area_under(floor: Surface, ceiling: Surface, grow_cells: int = 3) -> float:
    """How many plan cells of `floor` lie under `ceiling` (grown by `grow_cells`)."""
    return float((floor.mask & _dilate(ceiling.mask, grow_cells)).sum())


def wall_top_z(hist: ZHistogram, floor_z: float, top_limit_z: float | None = None,
               min_fraction: float = 0.05) -> float:
    """The top of the walls above a floor that has no ceiling: the highest z (below `top_limit_z`)
    whose histogram count reaches `min_fraction` of the median count of the occupied bins above the floor."""
    c = hist.centres
    sel = (c > floor_z + 0.1) & (c < (top_limit_z if top_limit_z is not None else np.inf))
    counts = hist.counts[sel]
    if not np.any(counts > 0):
        return floor_z
    level = min_fraction * np.median(counts[counts > 0])
    return float(c[sel][np.nonzero(counts >= level)[0].max()] + hist.bin_m / 2)


def hidden_floors(points: PointCloud, ceilings: list[Surface], surfaces: list[Surface], hist: ZHistogram,
                  grid: Grid, storey_height_m: tuple[float, float], chunk_points: int,
                  peak_args: tuple = (), rim_cells: int = 3) -> list[tuple[Surface, Surface]]:
    """Floors too faint to be peaks of the whole scan's z histogram (`find_surfaces` with
    `peak_args`) found as peaks of the histogram of the points under `ceilings` (ceiling parts with
    no floor a storey below them, their footprints less a rim of `rim_cells` where the walls stand):
    a split-level wing's floor, its furniture hiding all but a few thousand points, beside the main
    building's floors. Kept: a peak a storey's height (`storey_height_m`, (min, max)) under one of
    those ceilings whose band meets no band of `surfaces`. One more pass over the points.
    Returns [(floor, the ceiling part over it)] for the notes."""
    kernel = np.ones((2 * rim_cells + 1, 2 * rim_cells + 1), np.uint8)
    under = np.zeros((grid.rows, grid.cols), bool)
    for c in ceilings:
        under |= cv2.erode(footprint_mask(c.mask).astype(np.uint8), kernel, borderValue=0).astype(bool)
    if not under.any():
        return []
    local = ZHistogram(hist.bin_m)
    x0, y0, x1, y1 = grid.extent
    for chunk in points.chunks(chunk_points):
        x, y = chunk[:, 0], chunk[:, 1]
        inside = (x >= x0) & (x < x1) & (y >= y0) & (y < y1)
        keep = np.flatnonzero(inside)
        keep = keep[under.ravel()[clipped_cell_index(grid, x[keep], y[keep])]]
        if len(keep):
            local.add(chunk[keep])
    if local.counts.sum() == 0:
        return []
    lo, hi = storey_height_m
    found = []
    for f in find_surfaces(local, *peak_args)[0]:
        over = [c for c in ceilings if lo <= c.z - f.z <= hi]
        if over and not any(f.z_lo < s.z_hi and s.z_lo < f.z_hi for s in surfaces + [g for g, _ in found]):
            found.append((f, over[0]))
    return found


#: Peak bytes per plan cell and surface of `SurfaceRasters`: five int32 counts, the int64 counts of
#: held indices, the surface's mask and the masks classify_surfaces grows from it.
SURFACE_BYTES_PER_CELL = 5 * 4 + 8 + 4
#: Bytes per point of a chunk being binned (z bins, plan index, three roles' indices, temporaries).
SURFACE_BYTES_PER_POINT = 48


def surface_grid(hist: ZHistogram, n_surfaces: int, cell_m: float, max_cell_m: float, budget: MemoryBudget,
                 points_in_flight: int, source: str = "") -> tuple[Grid, str | None]:
    """The plan grid of the surface rasters over the points' plan bounds (far points are out by
    now): cells of `cell_m`, or the finest whole multiple up to `max_cell_m` that fits in the
    memory `budget` with `points_in_flight` points being binned. Returns (grid, the warning when
    the cell was raised); MemoryBudgetError when not even `max_cell_m` fits."""
    held = SurfaceRasters.max_held_indices * 8   # 4-byte indices, joined once to be counted

    def need(cell: float) -> int:
        g = Grid.covering(*hist.xy_min, *hist.xy_max, cell)
        return g.rows * g.cols * max(n_surfaces, 1) * SURFACE_BYTES_PER_CELL + held + \
            points_in_flight * SURFACE_BYTES_PER_POINT

    cell, note = fit_cell(budget, "slabs: surface rasters", need, cell_m, max(cell_m, max_cell_m),
                          tuple(hist.xy_max - hist.xy_min), source, "slabs.max_plan_cell_m")
    return Grid.covering(*hist.xy_min, *hist.xy_max, cell), note


def run(points: PointCloud, params: Params, ctx: StageContext) -> StageResult:
    """Horizontal surfaces -> floors and ceilings -> levels and slabs (parameters `slabs`, and the storey
    height limits of `storeys` that decide which floor pairs with which ceiling).

    Returns products {"surfaces": SlabSurfaces, "slabs": [Slab]}; diagnostics for the z-histogram view:
    z_hist_counts, z_hist_z0_m, z_bin_m, threshold (peak prominence), surfaces (summaries), notes
    (rejected surfaces)."""
    from cloud2ifc.engine.stages.stairwells import add_floor_voids
    from cloud2ifc.engine.stages.storeys import build_storeys
    p = params.slabs
    n = params.io.chunk_points
    hist = ZHistogram(p.z_bin_m)
    for chunk in points.chunks(n):
        hist.add(chunk)
        ctx.report(0.2)
    if hist.counts.sum() == 0:
        raise InputError(points.source, "the cloud has no points")
    peak_args = (p.min_surface_fraction, p.surface_half_width_m, p.max_surface_half_width_m)
    surfaces, threshold = find_surfaces(hist, *peak_args)
    storey_height = (params.storeys.min_height_m, params.storeys.max_height_m)
    threads = default_jobs(max_jobs=2)

    def judged(found: list[Surface], unpaired: list[Surface] | None):
        grid, budget_note = surface_grid(hist, len(found), p.plan_cell_m, p.max_plan_cell_m,
                                         MemoryBudget.of(params.io.memory_budget_gb), n * (threads + 1), points.source)
        rasters = SurfaceRasters.empty(found, hist, grid, p.probe_m)
        for _, prepared in in_order(rasters.indices, points.chunks(n), threads):
            rasters.hold(prepared)
            ctx.report(0.6)
        rasters.refine(found)
        judged_surfaces, raster_index = classify_surfaces(found, rasters, p.min_surface_area_m2,
                                                          same_level_m=p.min_thickness_m,
                                                          storey_height_m=storey_height, unpaired=unpaired)
        return judged_surfaces, raster_index, rasters, grid, budget_note

    unpaired: list[Surface] = []
    judged_surfaces, raster_index, rasters, grid, budget_note = judged(surfaces, unpaired)
    hidden = hidden_floors(points, unpaired, surfaces, hist, grid, storey_height, n, peak_args) if unpaired else []
    if hidden:   # judged again with them, from fresh surfaces (judging splits and marks them)
        fresh = find_surfaces(hist, *peak_args)[0] + [f for f, _ in hidden]
        judged_surfaces, raster_index, rasters, grid, budget_note = judged(sorted(fresh, key=lambda s: s.z), None)
    surfaces = judged_surfaces
    levels, notes = pair_levels(surfaces, *storey_height, p.min_thickness_m, p.max_thickness_m)
    notes = [f"level at z={f.z:.2f} m: too few points for a peak of the whole scan, found under the ceiling part "
             f"at z={c.z:.2f} m" for f, c in hidden] + notes
    reach = max(1, int(round(p.outline_reach_m / grid.cell_m)))
    index = {id(s): i for s, i in zip(surfaces, raster_index)}
    for level in levels:
        # a gallery's slab is its floor off the walls, not the hall's ceiling it shares nor the hall's
        # walls its band crosses (closed, they would span the whole storey)
        gallery = any(same_ceiling(g, level) and g.floor.z < level.floor.z for g in levels)
        level.extent = building_extent(footprint_mask(_flat(level.floor)) if gallery else storey_cover(level),
                                       rasters.above[index[id(level.floor)]] > 0, reach)
        if level.ceiling is not None:
            level.ceiling_extent = building_extent(level.ceiling.mask, rasters.below[index[id(level.ceiling)]] > 0,
                                                   reach)
    warnings = ([budget_note] if budget_note else []) + list(notes)   # and the floors left out, and why
    if not levels:
        largest = sorted(surfaces, key=lambda s: -s.count)[:5]
        found = "; ".join(f"z={s.z:.2f} m: {s.reason}" for s in largest) or "none"
        more = f" and {len(surfaces) - len(largest)} smaller ones" if len(surfaces) > len(largest) else ""
        raise NoBuildingError(points.source, f"no building here: {extent_summary(points.xyz)}; no floor found, "
                                             f"0 levels (horizontal surfaces: {found}{more})")
    slabs = build_storeys(levels, hist, grid, default_slab_thickness_m=p.default_thickness_m,
                          outline_simplify_m=p.outline_simplify_m)[1]
    warnings += add_floor_voids(slabs, levels, [rasters.below[index[id(level.floor)]] > 0 for level in levels], grid,
                                p.void_min_width_m, p.void_min_area_m2, p.void_max_area_m2, p.outline_simplify_m)
    diagnostics = {"z_hist_counts": hist.counts, "z_hist_z0_m": hist.z0, "z_bin_m": hist.bin_m,
                   "threshold": threshold, "surfaces": [s.summary() for s in surfaces], "notes": notes}
    return StageResult({"surfaces": SlabSurfaces(hist, grid, surfaces, levels), "slabs": slabs}, diagnostics, warnings)
