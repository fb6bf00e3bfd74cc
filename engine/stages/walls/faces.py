"""Face lines from a family's arrays: peaks of the across profile, and the stretches along each line
covered over most of the wall band's height, with the side each was seen from.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from cloud2ifc.engine.core.rasters import true_runs
from cloud2ifc.engine.stages.walls.accumulate import FamilyArrays, FamilyFrame
from scipy import ndimage, signal

#: number of set bits of every uint8 value (slice coverage counts)
_POPCOUNT = np.array([bin(i).count("1") for i in range(256)], np.uint8)


@dataclass
class Face:
    """A straight face segment in a family frame: v (m, mean of its points), u0..u1 (m), support
    points; side: +1 when it was seen from +v (open space there), -1 from -v, 0 unknown;
    top_slice: the highest band slice it typically reaches; row: its v bin; top_fraction: the share
    of its length seen in the slice just below the ceiling; spread_bins: the standard deviation of
    its points across (v bins, `face_spread_bins`: range noise, drift); reach_bins: how far its own
    points reach from its line (v bins: the scan's noise tails, and a doubled face's copies), which
    its neighbourhood tests keep clear of (a face's own points are neither the room beside it nor
    a wall's inside)."""

    family: int
    v: float
    u0: float
    u1: float
    support: int
    side: int = 0
    top_slice: int = 0
    row: int = 0
    top_fraction: float = 1.0
    spread_bins: float = 0.0
    reach_bins: float = 0.0

    def clear_bins(self, least: int = 3) -> int:
        """Bins beside the face's line its own points reach (`reach_bins`), at least `least` (a
        tripod scanner's few millimetres)."""
        return max(least, int(np.ceil(self.reach_bins)))

    def as_dict(self, frame: FamilyFrame) -> dict:
        return {"family": self.family, "v": self.v, "u0": self.u0, "u1": self.u1, "support": self.support,
                "side": self.side, "top_slice": self.top_slice, "top_fraction": self.top_fraction,
                "spread_bins": self.spread_bins, "start": frame.xy(self.u0, self.v).tolist(),
                "end": frame.xy(self.u1, self.v).tolist()}


def face_lines(labelled: np.ndarray, min_points: float, min_separation_bins: int = 4,
               background_bins: int = 31, contrast: float = 3.0, strip_half_bins: int = 2) -> np.ndarray:
    """Rows (v bins) of candidate face lines: peaks of the across profile of `labelled` whose strip
    (the peak +- `strip_half_bins` rows, as extract_faces reads it: a sparse, noisy face spreads
    over several rows) holds at least `min_points`, and `contrast` times the profile's running
    median over `background_bins` (crossing walls and clutter add a smooth background); peaks
    closer than `min_separation_bins` keep the stronger."""
    profile = labelled.sum(axis=1).astype(np.float64)
    if len(profile) < 3:
        return np.zeros(0, np.intp)
    background = ndimage.median_filter(profile, size=background_bins, mode="constant")
    strip = np.convolve(profile, np.ones(2 * strip_half_bins + 1), mode="same")
    peaks, _ = signal.find_peaks(np.concatenate([[0], profile, [0]]), distance=min_separation_bins)
    peaks -= 1
    keep = (strip[peaks] >= min_points) & (profile[peaks] >= contrast * background[peaks])
    return peaks[keep]


def _strip(arr: FamilyArrays, row: int, half_bins: int) -> tuple[slice, np.ndarray, np.ndarray]:
    rows = slice(max(0, row - half_bins), min(arr.counts.shape[0], row + half_bins + 1))
    bits = np.bitwise_or.reduce(arr.bits[rows], axis=0)
    return rows, bits, arr.counts[rows].sum(axis=0)


def extract_faces(arr: FamilyArrays, frame: FamilyFrame, family: int, rows: np.ndarray,
                  min_face_length_m: float = 0.3, min_height_fraction: float = 0.6, bridge_m: float = 0.2,
                  strip_half_bins: int = 2, probe_bins: tuple[int, int] = (3, 25),
                  min_top_fraction: float = 0.5, min_solid_fraction: float = 0.7,
                  max_strip_half_bins: int = 4, points_per_slice: float = 2.0, max_pool_m: float = 0.6,
                  reach_m: float = 0.0, spread_sigmas: float = 0.0) -> list[Face]:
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
    `max_pool_m` wide): a solid face seen that sparsely still fills the band's slices.
    `reach_m`: how far a face's own points reach from its line (the scan's noise tails), or
    `spread_sigmas` times its own measured spread when farther (drift widens a face beyond the
    scan's noise; 0 on a scan whose noise is below the histogram's bins): the side probe starts
    beyond them."""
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
            spread = face_spread_bins(arr.counts, frame.row(v), a, b)
            face = Face(family, v, frame.u0 + a * frame.u_bin_m, frame.u0 + b * frame.u_bin_m, n, 0,
                        int(np.median(_top_slice(bits[a:b][solid[a:b]]))), frame.row(v), top_fraction,
                        spread, max(reach_m / frame.v_bin_m, spread_sigmas * spread))
            # the wall's own foot and head (below and above the band) are "room" points spread
            # as its face is: the probe starts beyond them
            face.side = _seen_side(arr.room, face.row, a, b, (face.clear_bins(probe_bins[0]), probe_bins[1]),
                                   arr.counts)
            faces.append(face)
    return faces


def face_spread_bins(counts: np.ndarray, row: int, c0: int, c1: int, reach_bins: int = 12) -> float:
    """The standard deviation (v bins) of a face's points across its line at `row` (columns
    c0..c1 of the band histogram `counts`), from the half width at half maximum of its across
    profile within `reach_bins` (a Gaussian's HWHM is 1.18 sigma): a neighbouring face a few
    centimetres away (a thin wall's other face) does not widen it, as a variance would."""
    lo, hi = max(0, row - reach_bins), min(counts.shape[0], row + reach_bins + 1)
    profile = counts[lo:hi, c0:c1].sum(axis=1).astype(np.float64)
    if row < lo or row >= hi or profile[row - lo] <= 0:
        return 0.0
    centre = row - lo
    half = profile >= 0.5 * profile[centre]
    left, right = half[:centre][::-1], half[centre + 1:]
    reach_left = len(left) if left.all() else int(np.argmin(left))
    reach_right = len(right) if right.all() else int(np.argmin(right))
    return (0.5 * (reach_left + reach_right) + 0.5) / 1.1774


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


def merge_doubled_faces(faces: list[Face], frame: FamilyFrame, max_gap_m: float, min_overlap: float = 0.5) -> list[Face]:
    """Faces of one family less the copies of one surface: two faces at most `max_gap_m` apart
    across (a few noise sigmas: a trajectory's drift puts a surface seen at two times of a walk a
    few cm beside itself), overlapping along over `min_overlap` of the shorter and not seen from
    opposite sides (a thin wall's two faces are), are one face: their points' mean, their
    union along, the side either showed. Closest pairs first."""
    faces = list(faces)
    while len(faces) > 1:
        v, u0, u1, side = (np.array([getattr(f, name) for f in faces], float) for name in ("v", "u0", "u1", "side"))
        gap = np.abs(v[:, None] - v[None, :])
        overlap = np.minimum(u1[:, None], u1[None, :]) - np.maximum(u0[:, None], u0[None, :])
        shorter = np.minimum((u1 - u0)[:, None], (u1 - u0)[None, :])
        doubled = ((gap <= max_gap_m) & (side[:, None] * side[None, :] >= 0) & (overlap >= min_overlap * shorter)
                   & np.triu(np.ones(gap.shape, bool), 1))
        if not doubled.any():
            break
        i, j = np.unravel_index(np.argmin(np.where(doubled, gap, np.inf)), gap.shape)   # closest, first in order
        a, b = faces[i], faces[j]
        n = a.support + b.support
        v = (a.v * a.support + b.v * b.support) / max(n, 1)
        length_a, length_b = a.u1 - a.u0, b.u1 - b.u0
        merged = Face(a.family, v, min(a.u0, b.u0), max(a.u1, b.u1), n, a.side or b.side,
                      max(a.top_slice, b.top_slice), frame.row(v),
                      (a.top_fraction * length_a + b.top_fraction * length_b) / max(length_a + length_b, 1e-9),
                      # the two copies' spread about their common mean; their points reach as far as either's
                      float(np.sqrt((a.support * (a.spread_bins ** 2 + ((a.v - v) / frame.v_bin_m) ** 2)
                                     + b.support * (b.spread_bins ** 2 + ((b.v - v) / frame.v_bin_m) ** 2)) / max(n, 1))),
                      max(a.reach_bins + abs(a.v - v) / frame.v_bin_m, b.reach_bins + abs(b.v - v) / frame.v_bin_m))
        faces = [f for k, f in enumerate(faces) if k not in (i, j)] + [merged]
    return faces


def drop_smeared_faces(candidates: list[list[tuple[np.ndarray, list[Face]]]], v_bin_m: float, noise_m: float,
                       sigmas: float = 3.5) -> list[list[tuple[np.ndarray, list[Face]]]]:
    """A storey's candidates (per family, per region: (lines, faces)) less the faces spread across
    their line (`Face.spread_bins`) more than `sigmas` times the scan's measured noise `noise_m`
    (core.noise.surface_noise: the spread of its floors and ceilings): drift and range widen a
    wall's face beyond its floor's spread, but a wall of another direction crossing the line at an
    angle, or clutter, makes a wider smear along it, which is no face of this direction. For noisy
    scans only: on a tripod's few mm a face's spread is the histogram's bins and its sampling, not
    the scanner's."""
    limit = sigmas * noise_m / v_bin_m
    return [[(lines, [f for f in found if f.spread_bins <= limit]) for lines, found in per_region]
            for per_region in candidates]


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
                        _seen_side(arr.room, int(r), c0, c1, (f.clear_bins(probe_bins[0]), probe_bins[1]),
                                   arr.counts) == side:
                    furniture = True
                    break
        if not furniture:
            keep.append(f)
    return keep
