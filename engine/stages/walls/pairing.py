"""Faces into walls: two faces seen from opposite sides within the thickness limits make a wall; a
face left alone is a one-sided wall with an assumed thickness on its unseen side.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from cloud2ifc.engine.stages.walls.accumulate import FamilyFrame
from cloud2ifc.engine.stages.walls.faces import Face, _trimmed_mean
from shapely.geometry import Polygon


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
    """True when the cells between two faces (beyond each face's own spread, `Face.clear_bins`, at
    least `clear_bins`) hold less than `max_ratio` of the sparser face's points per metre (per
    column, the densest quarter of the columns left out: reveals at an opening's edge)."""
    r0, r1 = frame.row(lo.v) + lo.clear_bins(clear_bins), frame.row(hi.v) - hi.clear_bins(clear_bins) + 1
    if r1 <= r0:
        return True
    c0, c1 = frame.col(u0), frame.col(u1)
    per_column = _trimmed_mean(counts[r0:r1, c0:c1].sum(axis=0)) / frame.u_bin_m if c1 > c0 else 0.0
    density = min(lo.support / max(lo.u1 - lo.u0, 1e-6), hi.support / max(hi.u1 - hi.u0, 1e-6))
    return per_column <= max_ratio * density


def _room_between(room: np.ndarray, frame: FamilyFrame, lo: Face, hi: Face, u0: float, u1: float,
                  max_ratio: float = 0.25, clear_bins: int = 3) -> bool:
    """True when floor/ceiling points lie between two faces: their density per v bin there is more
    than `max_ratio` of the density on the open side(s) beside the pair (as wide as the gap). The
    rows each face's own points reach (its spread, at least `clear_bins`) are left out: the wall's
    foot and head below and above the band are no floor."""
    r_lo, r_hi = frame.row(lo.v), frame.row(hi.v)
    width = r_hi - r_lo
    c0, c1 = frame.col(u0), frame.col(u1)
    clear_lo, clear_hi = lo.clear_bins(clear_bins), hi.clear_bins(clear_bins)
    inner = room[r_lo + clear_lo:r_hi - clear_hi + 1, c0:c1]
    if inner.size == 0:
        return False
    beside = [room[max(0, r_lo - clear_lo - width):max(0, r_lo - clear_lo + 1), c0:c1],
              room[r_hi + clear_hi:r_hi + clear_hi + width + 1, c0:c1]]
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
