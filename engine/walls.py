"""Walls: plan mask -> direction families -> face lines from the points -> paired faces -> wall axes.

1. `orientations`: the line direction of every mask pixel (structure tensor) and how clear it is.
2. `direction_families`: the building's two dominant directions plus every other direction with
   enough face length (a wall at 65 deg is a family of its own).
3. `FaceAccumulator`: per family, the band points of the pixels of that direction in the family's own
   frame (u along, v across), binned finely across (v) and coarsely along (u), with the summed v, so
   a face's position is the mean of its points (sub-centimetre), not a pixel centre. Chunks add up.
4. `extract_faces`: peaks of the v profile, and along each peak the runs of occupied u bins.
5. `pair_faces`: faces facing each other within the thickness limits become two-sided walls; what is
   left is one-sided, with the default thickness placed on the unseen side (assumed).
6. `merge_collinear`, `join_walls`, `mark_exterior`: one wall per straight wall, axes meeting at
   corners and T-junctions, exterior from the building outline.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy import signal
from shapely.geometry import LineString, Point, Polygon
from shapely.ops import unary_union

from engine.model import Wall
from engine.rasters import Grid
from engine.slabs import ZHistogram, _cell_of, bin_labels


def orientations(mask: np.ndarray, sigma_px: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel: (line direction in degrees [0, 180), coherence in [0, 1]) of the mask's structure.

    The structure tensor of the smoothed mask gives the gradient direction; the line runs across
    it. Coherence near 1 means one clear direction, near 0 a corner or a blob."""
    img = cv2.GaussianBlur(mask.astype(np.float32), (0, 0), sigma_px)
    gx = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=3)
    jxx = cv2.GaussianBlur(gx * gx, (0, 0), 2 * sigma_px)
    jyy = cv2.GaussianBlur(gy * gy, (0, 0), 2 * sigma_px)
    jxy = cv2.GaussianBlur(gx * gy, (0, 0), 2 * sigma_px)
    gradient_deg = 0.5 * np.degrees(np.arctan2(2 * jxy, jxx - jyy))
    line_deg = (gradient_deg + 90.0) % 180.0
    trace = jxx + jyy
    coherence = np.sqrt((jxx - jyy) ** 2 + 4 * jxy ** 2) / np.maximum(trace, 1e-12)
    return line_deg, coherence


def direction_families(line_deg: np.ndarray, coherence: np.ndarray, mask: np.ndarray, cell_m: float,
                       dominant_deg: float, min_support_m: float = 1.0, tolerance_deg: float = 3.0,
                       min_coherence: float = 0.7) -> tuple[list[float], np.ndarray]:
    """Wall directions (degrees in [0, 180)) of one storey: the dominant pair (dominant_deg and
    dominant_deg + 90) refined on this storey's mask, then every other histogram peak farther than
    2 x `tolerance_deg` from the families found so far whose clear pixels add up to `min_support_m`
    of face length. Returns (families, histogram of clear mask pixels per 0.5 deg)."""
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
    peaks, _ = signal.find_peaks(np.concatenate([smooth[-10:], smooth, smooth[:10]]), height=min_px / 4)
    for p in peaks - 10:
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
    best = np.full(mask.shape, np.inf, np.float32)
    usable = mask & (coherence >= min_coherence)
    for k, f in enumerate(families):
        d = _angle_diff(line_deg, f)
        take = usable & (d <= tolerance_deg) & (d < best)
        labels[take], best[take] = k, d[take]
    return labels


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


class FaceAccumulator:
    """Per storey and family: counts and summed v of the band points in (v bin, u bin) cells."""

    def __init__(self, grid: Grid, hist: ZHistogram, bands: list[tuple[float, float]],
                 labels: list[np.ndarray], families: list[list[float]], u_bin_m: float = 0.1,
                 v_bin_m: float = 0.01, margin_m: float = 0.3):
        self.grid, self.hist = grid, hist
        self.table = hist.table(bands, dtype=np.int32)
        self.labels = [lab.ravel() for lab in labels]
        self.frames: list[list[FamilyFrame]] = []
        self.counts: list[list[np.ndarray]] = []
        self.sum_v: list[list[np.ndarray]] = []
        for lab, fams in zip(labels, families):
            frames, counts, sums = [], [], []
            for k, angle in enumerate(fams):
                rows, cols = np.nonzero(lab == k)
                x, y = grid.centres(rows, cols)
                frame = FamilyFrame(angle, 0, 0, 1, 1, u_bin_m, v_bin_m)
                u, v = frame.uv(x.astype(np.float32), y.astype(np.float32))
                frame.u0, frame.v0 = float(u.min()) - margin_m, float(v.min()) - margin_m
                frame.nu = int((u.max() - frame.u0 + margin_m) / u_bin_m) + 1
                frame.nv = int((v.max() - frame.v0 + margin_m) / v_bin_m) + 1
                frames.append(frame)
                counts.append(np.zeros((frame.nv, frame.nu), np.int64))
                sums.append(np.zeros((frame.nv, frame.nu), np.float64))
            self.frames.append(frames)
            self.counts.append(counts)
            self.sum_v.append(sums)

    def add(self, xyz: np.ndarray) -> None:
        """Add a chunk of (n, 3) points."""
        band = bin_labels(xyz[:, 2], self.hist.z0, self.hist.bin_m, self.table)
        x0, y0, x1, y1 = self.grid.extent
        for s, labels in enumerate(self.labels):
            pick = np.nonzero(band == s)[0]
            if len(pick) == 0:
                continue
            x, y = xyz[pick, 0], xyz[pick, 1]
            inside = (x >= x0) & (x < x1) & (y >= y0) & (y < y1)
            fam = np.where(inside, labels[_cell_of(self.grid, x, y)], -1)
            for k, frame in enumerate(self.frames[s]):
                sel = fam == k
                u, v = frame.uv(x[sel], y[sel])
                iu = ((u - np.float32(frame.u0)) / np.float32(frame.u_bin_m)).astype(np.intp)
                fv = (v - np.float32(frame.v0)) / np.float32(frame.v_bin_m)
                iv = fv.astype(np.intp)
                ok = (iu >= 0) & (iu < frame.nu) & (iv >= 0) & (iv < frame.nv)
                flat = iv[ok] * frame.nu + iu[ok]
                size = frame.nv * frame.nu
                self.counts[s][k] += np.bincount(flat, minlength=size).reshape(frame.nv, frame.nu)
                # v within its bin, in metres: the face position to well below a bin
                frac = (fv[ok] - iv[ok]).astype(np.float64) * frame.v_bin_m
                self.sum_v[s][k] += np.bincount(flat, frac, size).reshape(frame.nv, frame.nu)


@dataclass
class Face:
    """A straight face segment in a family frame: v (m, mean of its points), u0..u1 (m), support points."""

    family: int
    v: float
    u0: float
    u1: float
    support: int

    def as_dict(self, frame: FamilyFrame) -> dict:
        return {"family": self.family, "v": self.v, "u0": self.u0, "u1": self.u1, "support": self.support,
                "start": frame.xy(self.u0, self.v).tolist(), "end": frame.xy(self.u1, self.v).tolist()}


def extract_faces(counts: np.ndarray, sum_v: np.ndarray, frame: FamilyFrame, family: int,
                  min_face_length_m: float = 0.3, strip_bins: int = 1, bridge_m: float = 0.2,
                  min_points_per_bin: int = 2) -> list[Face]:
    """Face segments of one family: peaks of the v profile, then along each peak (+- `strip_bins`
    v bins) the runs of u bins holding at least `min_points_per_bin` points, gaps up to `bridge_m`
    bridged, at least `min_face_length_m` long. Each run's v is the mean v of its points."""
    profile = counts.sum(axis=1).astype(np.float64)
    min_points = min_face_length_m / frame.u_bin_m * min_points_per_bin
    peaks, _ = signal.find_peaks(np.concatenate([[0], profile, [0]]), height=min_points)
    peaks -= 1
    faces = []
    bridge = int(round(bridge_m / frame.u_bin_m))
    min_bins = int(np.ceil(min_face_length_m / frame.u_bin_m))
    for p in peaks:
        lo, hi = max(0, p - strip_bins), min(frame.nv, p + strip_bins + 1)
        strip = counts[lo:hi]
        along = strip.sum(axis=0)
        for a, b in _runs(along >= min_points_per_bin, bridge):
            if b - a < min_bins:
                continue
            n = strip[:, a:b].sum()
            rows = np.arange(lo, hi)[:, None]
            v_sum = (sum_v[lo:hi, a:b] + strip[:, a:b] * (frame.v0 + rows * frame.v_bin_m)).sum()
            faces.append(Face(family, float(v_sum / n), frame.u0 + a * frame.u_bin_m,
                              frame.u0 + b * frame.u_bin_m, int(n)))
    return faces


def _runs(occupied: np.ndarray, bridge: int) -> list[tuple[int, int]]:
    """[start, end) index runs of True, joining runs separated by at most `bridge` False entries."""
    idx = np.nonzero(occupied)[0]
    if len(idx) == 0:
        return []
    breaks = np.nonzero(np.diff(idx) > bridge + 1)[0]
    starts = np.concatenate([[idx[0]], idx[breaks + 1]])
    ends = np.concatenate([idx[breaks], [idx[-1]]]) + 1
    return list(zip(starts.tolist(), ends.tolist()))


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

    @property
    def thickness(self) -> float:
        return self.v_hi - self.v_lo

    @property
    def axis_v(self) -> float:
        return 0.5 * (self.v_lo + self.v_hi)


def pair_faces(faces: list[Face], min_thickness_m: float = 0.06, max_thickness_m: float = 0.6,
               min_overlap_m: float = 0.3, empty_between: np.ndarray | None = None,
               frame: FamilyFrame | None = None) -> tuple[list[WallPiece], list[tuple[Face, float, float]]]:
    """Pair faces of one family into two-sided wall pieces, nearest partners first.

    Two faces pair over the u range they share (at least `min_overlap_m`) when their distance lies
    within the thickness limits and (when `empty_between`, the family's count histogram, is given)
    the space between them holds few points: a wall's inside is never scanned. Each face's u range
    is claimed piece by piece, so one long face can pair with several shorter ones. Returns
    (two-sided pieces, the unclaimed parts of faces as (face, u0, u1))."""
    free = {id(f): [(f.u0, f.u1)] for f in faces}
    candidates = []
    for i, a in enumerate(faces):
        for b in faces[i + 1:]:
            lo, hi = (a, b) if a.v < b.v else (b, a)
            gap = hi.v - lo.v
            if min_thickness_m <= gap <= max_thickness_m and min(a.u1, b.u1) - max(a.u0, b.u0) >= min_overlap_m:
                candidates.append((gap, lo, hi))
    candidates.sort(key=lambda c: c[0])
    pieces = []
    for gap, lo, hi in candidates:
        for a0, a1 in list(free[id(lo)]):
            for b0, b1 in list(free[id(hi)]):
                u0, u1 = max(a0, b0), min(a1, b1)
                if u1 - u0 < min_overlap_m:
                    continue
                if empty_between is not None and frame is not None and not _empty_between(
                        empty_between, frame, lo.v, hi.v, u0, u1, lo.support / max(lo.u1 - lo.u0, 1e-6),
                        hi.support / max(hi.u1 - hi.u0, 1e-6)):
                    continue
                share = (u1 - u0)
                support = int(lo.support * share / max(lo.u1 - lo.u0, 1e-6) + hi.support * share / max(hi.u1 - hi.u0, 1e-6))
                pieces.append(WallPiece(lo.family, lo.v, hi.v, u0, u1, True, True, support))
                free[id(lo)] = _subtract(free[id(lo)], u0, u1)
                free[id(hi)] = _subtract(free[id(hi)], u0, u1)
                break
    leftovers = [(f, a, b) for f in faces for a, b in free[id(f)]]
    return pieces, leftovers


def _empty_between(counts, frame, v_lo, v_hi, u0, u1, density_lo, density_hi, max_ratio=0.2) -> bool:
    """True when the cells strictly between two faces hold less than `max_ratio` of a face's points per metre."""
    r0 = int((v_lo - frame.v0) / frame.v_bin_m) + 2
    r1 = int((v_hi - frame.v0) / frame.v_bin_m) - 1
    c0, c1 = int((u0 - frame.u0) / frame.u_bin_m), int(np.ceil((u1 - frame.u0) / frame.u_bin_m))
    if r1 <= r0:
        return True
    per_m = counts[r0:r1, c0:c1].sum() / max(u1 - u0, 1e-6)
    return per_m <= max_ratio * min(density_lo, density_hi)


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


def merge_collinear(pieces: list[WallPiece], merge_gap_m: float = 1.6, face_tolerance_m: float = 0.03,
                    blocked=None) -> list[WallPiece]:
    """Merge pieces of one family that lie on the same face lines (a measured face of one within
    `face_tolerance_m` of the same face of the other, seen faces agreeing) and are at most
    `merge_gap_m` apart along u, unless `blocked(piece_a, piece_b)` says a crossing wall lies in the gap.
    Measured faces are averaged weighted by support; unmeasured ones keep the thickness measured."""
    pieces = sorted(pieces, key=lambda p: p.u0)
    merged = True
    while merged:
        merged = False
        for i in range(len(pieces)):
            for j in range(i + 1, len(pieces)):
                a, b = pieces[i], pieces[j]
                if _same_line(a, b, face_tolerance_m) and max(a.u0, b.u0) - min(a.u1, b.u1) <= merge_gap_m \
                        and not (blocked is not None and blocked(a, b)):
                    pieces[i] = _combine(a, b)
                    del pieces[j]
                    merged = True
                    break
            if merged:
                break
    return pieces


def _same_line(a: WallPiece, b: WallPiece, tol: float) -> bool:
    for one, two in ((a, b), (b, a)):
        # a one-sided piece whose seen face lies on either face of a two-sided one is part of it
        # (its side may have been misjudged where the other face was hidden)
        if one.seen_lo != one.seen_hi and two.seen_lo and two.seen_hi:
            seen = one.v_lo if one.seen_lo else one.v_hi
            return min(abs(seen - two.v_lo), abs(seen - two.v_hi)) <= tol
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


def _combine(a: WallPiece, b: WallPiece) -> WallPiece:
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
                     a.external if a.external is not None else b.external, a.side_evidence or b.side_evidence)


def drop_enclosed(pieces: list[WallPiece], tolerance_m: float = 0.03) -> list[WallPiece]:
    """Drop one-sided pieces whose seen face lies inside the body of a two-sided piece of the same
    family over most of their length: glass panes and reveals inside a wall's window openings."""
    two_sided = [q for q in pieces if q.seen_lo and q.seen_hi]
    keep = []
    for p in pieces:
        if not (p.seen_lo and p.seen_hi):
            face = p.v_lo if p.seen_lo else p.v_hi
            inside = [q for q in two_sided if q.v_lo - tolerance_m <= face <= q.v_hi + tolerance_m
                      and min(p.u1, q.u1) - max(p.u0, q.u0) >= 0.5 * (p.u1 - p.u0)]
            if inside:
                continue
        keep.append(p)
    return keep


def seen_side(face_v: float, u0: float, u1: float, frame: FamilyFrame, room_mask: np.ndarray, room_grid: Grid,
              centre_xy: np.ndarray, probe_m: tuple[float, float] = (0.03, 0.25)) -> tuple[int, str]:
    """Which side of a one-sided face the scanner saw it from: +1 (towards +v) or -1.

    The seen side is the room: its floor and ceiling were scanned (`room_mask`, on `room_grid`); the
    wall's body is on the other side. Counted on strips `probe_m` away on both sides; when neither
    side shows a room (a façade seen from outside, an unscanned room behind), the wall is taken to
    lie towards the building's centre `centre_xy`. Returns (side, evidence text)."""
    us = np.linspace(u0, u1, max(3, int((u1 - u0) / 0.2)))
    ds = np.linspace(probe_m[0], probe_m[1], 6)
    score = []
    for sign in (1, -1):
        uu, dd = np.meshgrid(us, face_v + sign * ds)
        xy = np.array([frame.xy(u, v) for u, v in zip(uu.ravel(), dd.ravel())])
        col = np.floor((xy[:, 0] - room_grid.x0) / room_grid.cell_m).astype(int)
        row = np.floor((xy[:, 1] - room_grid.y0) / room_grid.cell_m).astype(int)
        ok = (col >= 0) & (col < room_grid.cols) & (row >= 0) & (row < room_grid.rows)
        score.append(room_mask[row[ok], col[ok]].mean() if ok.any() else 0.0)
    if max(score) >= 0.3 and max(score) >= 2 * min(score):
        return (1 if score[0] > score[1] else -1), "room seen on this side"
    mid = frame.xy(0.5 * (u0 + u1), face_v)
    normal = frame.xy(0.0, 1.0) - frame.xy(0.0, 0.0)
    towards_centre = float(np.dot(centre_xy - mid, normal))
    return (-1 if towards_centre > 0 else 1), "no room on either side: wall placed towards the building centre"


def one_sided_pieces(leftovers, frame: FamilyFrame, room_mask, room_grid, centre_xy, default_thickness,
                     min_length_m: float = 0.4) -> list[WallPiece]:
    """One-sided wall pieces from unpaired face parts at least `min_length_m` long; the body (of
    `default_thickness(face)` metres) lies on the unseen side."""
    pieces = []
    for face, u0, u1 in leftovers:
        if u1 - u0 < min_length_m:
            continue
        side, evidence = seen_side(face.v, u0, u1, frame, room_mask, room_grid, centre_xy)
        t = default_thickness
        share = int(face.support * (u1 - u0) / max(face.u1 - face.u0, 1e-6))
        if side > 0:   # room towards +v: body towards -v, the seen face is the high one
            pieces.append(WallPiece(face.family, face.v - t, face.v, u0, u1, False, True, share, None, evidence))
        else:
            pieces.append(WallPiece(face.family, face.v, face.v + t, u0, u1, True, False, share, None, evidence))
    return pieces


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
            for b in drafts:
                if b is a or abs(float(a.direction @ b.direction)) > cos_parallel:
                    continue
                hit = _line_intersection(a.start, a.direction, b.start, b.direction)
                if hit is None:
                    continue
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


def make_walls(drafts: list[WallDraft], storey_id: str, base_z: float, height: float, start_index: int = 0,
               min_length_m: float = 0.4) -> list[Wall]:
    """Model walls from joined drafts at least `min_length_m` long; confidence grows with the seen faces
    and the point support per metre."""
    walls = []
    for w in drafts:
        if w.length < min_length_m:
            continue
        p = w.piece
        assumed = [] if (p.seen_lo and p.seen_hi) else ["thickness"]
        confidence = (0.9 if not assumed else 0.6) * min(1.0, p.support / max(w.length, 1e-6) / 500.0) ** 0.25
        walls.append(Wall(id=f"W{storey_id[1:] if storey_id.startswith('S') else storey_id}-{start_index + len(walls)}",
                          storey_id=storey_id, start=[float(v) for v in w.start], end=[float(v) for v in w.end],
                          thickness=float(w.thickness), base_z=float(base_z), height=float(height),
                          is_external=w.external, confidence=float(round(confidence, 3)),
                          point_support=int(p.support), assumed=assumed))
    return walls
