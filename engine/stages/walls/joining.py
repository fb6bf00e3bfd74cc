"""Wall drafts joined at corners and T-junctions, carried across doorways, told exterior from
interior, and turned into Building walls.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from cloud2ifc.engine.model import Wall
from cloud2ifc.engine.stages.walls.accumulate import FamilyFrame
from cloud2ifc.engine.stages.walls.pairing import WallPiece
from shapely.geometry import LineString, Point, Polygon
from shapely.ops import unary_union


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
    assumed: tuple[str, ...] = ()   # what was assumed besides a thickness of one face seen (Wall.assumed)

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
    seen = band_seen_samples(density, grid, p0, p1, half_width_m)
    return float(seen.mean()) if len(seen) else 0.0


def band_seen_samples(density: np.ndarray, grid, p0: np.ndarray, p1: np.ndarray, half_width_m: float) -> np.ndarray:
    """(n,) bool: for samples one plan cell apart along p0 -> p1, whether the plan density holds
    points within `half_width_m` across the line there (empty for a zero-length stretch)."""
    along = p1 - p0
    length = float(np.hypot(*along))
    if length <= 0:
        return np.zeros(0, bool)
    n = max(int(np.ceil(length / grid.cell_m)), 1)
    normal = np.array([-along[1], along[0]]) / length
    across = np.arange(-half_width_m, half_width_m + 1e-9, grid.cell_m)
    t = (np.arange(n) + 0.5) / n
    pts = p0[None, None, :] + t[:, None, None] * along[None, None, :] + across[None, :, None] * normal[None, None, :]
    flat, inside = grid.cell_index(pts[..., 0].ravel(), pts[..., 1].ravel())
    hit = np.zeros(flat.shape, dtype=bool)
    hit[inside] = density.ravel()[flat[inside]] > 0
    return hit.reshape(n, len(across)).any(axis=1)


def reach_across_doorways(drafts: list[WallDraft], density: np.ndarray, grid, reach_m: float = 1.6,
                          min_fraction: float = 0.5, parallel_deg: float = 10.0) -> None:
    """Carry wall ends over a doorway that lies right beside a junction, in place (before join_walls).

    A door next to the wall a partition meets leaves a stub too short to be a face, so the partition
    seems to stop up to `reach_m` short of that wall. An end is carried to the nearest non-parallel
    wall ahead of it within `reach_m` (to its near face) when the wall band shows points on the
    partition's line over at least `min_fraction` of the gap (`band_seen_fraction`): the lintel above
    a door lies in the band, an open passage leaves it empty. Ends move one wall after the other, so
    a later wall sees where the earlier ones went."""
    axes = _Axes(drafts)
    cos_parallel = np.cos(np.radians(parallel_deg))
    for i, a in enumerate(drafts):
        for e in (0, 1):
            point, outward = (a.start, -a.direction) if e == 0 else (a.end, a.direction)
            _, gap = walls_ahead(axes, i, point, outward, cos_parallel)
            ok = (gap > 0.05) & (gap <= reach_m)
            if not ok.any():
                continue
            moved = point + outward * float(gap[ok].min())
            if band_seen_fraction(density, grid, point, moved, 0.5 * a.thickness) >= min_fraction:
                if e == 0:
                    a.start = moved
                else:
                    a.end = moved
                axes.update(i, a)


def walls_ahead(axes: "_Axes", i: int, point: np.ndarray, outward: np.ndarray, cos_parallel: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """(the indices of the walls not parallel to wall i whose axis i's line meets within their
    extent, how far each one's near face lies from `point` along `outward`: m, negative behind)."""
    others, hit = axes.crossing(i, cos_parallel)
    sin_angle = np.abs(axes.cross(i)[others])
    gap = (hit - point) @ outward - 0.5 * axes.thickness[others] / np.maximum(sin_angle, 0.2)
    tb = axes.along(others, hit)
    within = (tb >= 0) & (tb <= axes.length[others])
    return others[within], gap[within]


def join_walls(drafts: list[WallDraft], tolerance_m: float = 0.5, parallel_deg: float = 10.0) -> None:
    """Move wall ends onto the axis of the wall they meet (corners and T-junctions), in place.

    An end within `tolerance_m` (plus both half thicknesses) of another, non-parallel wall's axis
    line, at a point within that wall's extent (same margin), moves to the intersection of the two
    axis lines; the nearest such wall wins. Corners thus close without overlap or gap."""
    axes = _Axes(drafts)
    cos_parallel = np.cos(np.radians(parallel_deg))
    new_ends = []
    for i, a in enumerate(drafts):
        ends = [a.start.copy(), a.end.copy()]
        others, hit = axes.crossing(i, cos_parallel)
        margin = tolerance_m + 0.5 * (a.thickness + axes.thickness[others])
        tb = axes.along(others, hit)
        for e, (point, other) in enumerate(((a.start, a.end), (a.end, a.start))):
            d = np.hypot(hit[:, 0] - point[0], hit[:, 1] - point[1])
            # the move must keep the wall's direction (not flip it)
            ok = ((d <= margin) & (tb >= -margin) & (tb <= axes.length[others] + margin)
                  & ((other - hit) @ (other - point) > 0))
            if ok.any():
                ends[e] = hit[np.flatnonzero(ok)[np.argmin(d[ok])]]
        new_ends.append(ends)
    for a, (s, e) in zip(drafts, new_ends):
        a.start, a.end = s, e


class _Axes:
    """The drafts' axis lines as arrays (start, unit direction, length, thickness), for testing one
    wall against all others at once; `update` after a wall's end moved."""

    def __init__(self, drafts: list[WallDraft]):
        self.start = np.array([d.start for d in drafts], dtype=np.float64).reshape(-1, 2)
        end = np.array([d.end for d in drafts], dtype=np.float64).reshape(-1, 2)
        self.thickness = np.array([d.thickness for d in drafts], dtype=np.float64)
        along = end - self.start
        self.length = np.hypot(along[:, 0], along[:, 1])
        self.direction = along / np.maximum(self.length, 1e-12)[:, None]

    def update(self, i: int, draft: WallDraft) -> None:
        self.start[i] = draft.start
        self.direction[i] = draft.direction
        self.length[i] = draft.length

    def cross(self, i: int) -> np.ndarray:
        """z of the cross product of wall i's direction with every wall's."""
        d = self.direction
        return d[i, 0] * d[:, 1] - d[i, 1] * d[:, 0]

    def crossing(self, i: int, cos_parallel: float) -> tuple[np.ndarray, np.ndarray]:
        """(indices of the other walls not parallel to wall i, where each one's axis line meets i's)."""
        den = self.cross(i)
        others = np.flatnonzero((np.abs(self.direction @ self.direction[i]) <= cos_parallel) & (np.abs(den) >= 1e-9))
        others = others[others != i]
        q = self.start[others] - self.start[i]
        e = self.direction[others]
        t = (q[:, 0] * e[:, 1] - q[:, 1] * e[:, 0]) / den[others]
        return others, self.start[i] + t[:, None] * self.direction[i]

    def along(self, others: np.ndarray, hit: np.ndarray) -> np.ndarray:
        """Position of each point `hit` along the axis of the wall in `others` it lies on."""
        return np.einsum("ij,ij->i", hit - self.start[others], self.direction[others])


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
    """Model walls from joined drafts at least `min_length_m` long (confidence 0: the walls stage sets
    it with engine.confidence, judging the storey's walls together). Walls are ordered and oriented
    the same way whatever the order the directions were found in (by direction to the degree, then
    position across and along), so a denser or re-run scan numbers its walls alike."""
    walls = []
    for w, start, end in _canonical(drafts):
        if w.length < min_length_m:
            continue
        p = w.piece
        assumed = ([] if (p.seen_lo and p.seen_hi) else ["thickness"]) + list(w.assumed)
        walls.append(Wall(id=f"W{storey_id[1:] if storey_id.startswith('S') else storey_id}-{start_index + len(walls)}",
                          storey_id=storey_id, start=[float(v) for v in start], end=[float(v) for v in end],
                          thickness=float(w.thickness), base_z=float(base_z), height=float(height),
                          is_external=w.external, confidence=0.0,
                          point_support=int(p.support), assumed=assumed))
    return walls
