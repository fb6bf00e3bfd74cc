"""Pieces of one straight wall merged across doors, windows and clutter (never across a crossing wall
or a gap seen open), and pieces that are not walls dropped (reveals, returns, doubtful stubs).
"""
from __future__ import annotations

import numpy as np
from cloud2ifc.engine.stages.walls.accumulate import FamilyArrays, FamilyFrame
from cloud2ifc.engine.stages.walls.pairing import WallPiece
from shapely.geometry import LineString, Polygon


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


def drop_doubtful(pieces: list[WallPiece], min_length_m: float = 0.4, min_unseen_side_length_m: float = 1.0) -> list[WallPiece]:
    """Pieces worth a wall: at least `min_length_m` long, and one-sided pieces whose open side was
    never seen (no floor, ceiling or terrain beside either face: corners, clutter) at least
    `min_unseen_side_length_m` long."""
    return [q for q in pieces if q.u1 - q.u0 >= min_length_m
            and (q.side_seen or (q.seen_lo and q.seen_hi) or q.u1 - q.u0 >= min_unseen_side_length_m)]


def extend_along_outline(pieces: list[WallPiece], frame: FamilyFrame, outline: Polygon | None,
                         probe_m: float = 0.2, step_m: float = 0.1, max_extend_m: float = 12.0,
                         max_angle_deg: float | None = None) -> list[WallPiece]:
    """Pieces of one family with their ends moved along their line as far as the storey's floor
    `outline` (plan polygon of the scanned floor and ceiling) keeps running beside them: a point
    `probe_m` beyond one face inside it, one `probe_m` beyond the other face outside it. The
    building's edge is a wall even where the wall band shows none (a glazed façade, the low ends
    of a gable under a pitched roof). Only pieces showing that pattern at their middle are moved,
    in `step_m` steps, at most `max_extend_m`, never onto another piece of the same line (bodies
    overlapping across it), and only halfway to one that moves towards it too; and, given
    `max_angle_deg` (a family other than the building's main directions), only where the
    outline's edge within `probe_m` of the piece's body runs within it of the piece (the principal
    direction of its vertices: a raster outline steps along a slanted wall): a piece at an angle
    to the edge (furniture, a stub of a stray direction) keeps the pattern for as long as the edge
    takes to cross its band, which is no façade."""
    if outline is None or outline.is_empty:
        return pieces
    from shapely import contains_xy

    boundary = outline.boundary
    direction = frame.xy(1.0, 0.0) - frame.xy(0.0, 0.0)

    def along_edge(p: WallPiece) -> bool:
        near = WallPiece(p.family, p.v_lo - probe_m, p.v_hi + probe_m, p.u0, p.u1, True, True, 0).body(frame)
        return max_angle_deg is None or _edge_angle_deg(boundary, near, direction) <= max_angle_deg

    def pattern(p: WallPiece, u: np.ndarray) -> np.ndarray:
        """Per u: +1 when the room lies beyond the high face and the outside beyond the low face, -1 the reverse, 0 neither."""
        out = np.zeros(len(u), np.int8)
        for sign, v_in, v_out in ((1, p.v_hi + probe_m, p.v_lo - probe_m), (-1, p.v_lo - probe_m, p.v_hi + probe_m)):
            a, b = frame.xy(u, np.full(len(u), v_in)), frame.xy(u, np.full(len(u), v_out))
            out[contains_xy(outline, a[0], a[1]) & ~contains_xy(outline, b[0], b[1])] = sign
        return out

    out = []
    signs = [int(pattern(p, np.array([0.5 * (p.u0 + p.u1)]))[0]) if along_edge(p) else 0 for p in pieces]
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


def _edge_angle_deg(boundary, region: Polygon, direction: np.ndarray) -> float:
    """Angle (deg, 0..90) between `direction` and the principal direction of the vertices of
    `boundary` (an outline's rings) inside `region`; 90 when fewer than two lie inside."""
    import shapely
    xy = shapely.get_coordinates(boundary.intersection(region))
    if len(xy) < 2:
        return 90.0
    _, _, vt = np.linalg.svd(xy - xy.mean(axis=0), full_matrices=False)
    cos = abs(float(vt[0] @ direction)) / max(float(np.linalg.norm(direction)), 1e-12)
    return float(np.degrees(np.arccos(min(cos, 1.0))))
