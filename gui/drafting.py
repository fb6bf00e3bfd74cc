"""Drafting helpers for the plan (Qt-free geometry, metres): snapping a point to the walls of a storey,
reading a typed length and angle, and finding the wall ends joined to a moved one.

    point, kind = snap_point(walls, (x, y), tolerance_m, anchor=first_point)
    length_m, angle_deg = parse_length_angle("3,20<90")
    ends = joined_ends(walls, "W0-3", "end")          # [("W0-4", "start"), ...]
    tees = t_junction_ends(walls, "W0-3")              # [("W0-7", "end", 0.1), ...]: ends on its faces
    follow_t_junctions(walls, tees, new_start, new_end)   # where those ends go when W0-3 moves
"""
from __future__ import annotations

import math
import re

import numpy as np

#: Within this angle (deg) of the storey's wall directions a drawn wall is made exactly parallel.
ORTHO_SNAP_DEG = 4.0
#: Wall ends closer than this (m) are one joint: moving one moves the others.
JOINT_TOLERANCE_M = 0.05
#: A wall end on another wall's body is a T-junction when the two meet at more than this angle (deg);
#: a wall continuing the other one nearly in line is not.
T_JUNCTION_MIN_ANGLE_DEG = 30.0


def wall_directions_deg(walls) -> tuple[float, float]:
    """The storey's two main directions (deg, modulo 180): the length-weighted mean wall direction
    modulo 90 and the one square to it; (0, 90) without walls."""
    if not walls:
        return 0.0, 90.0
    angles = np.array([math.atan2(w.direction[1], w.direction[0]) for w in walls]) * 4    # modulo 90 deg
    lengths = np.array([w.length for w in walls])
    base = math.degrees(math.atan2(float(lengths @ np.sin(angles)), float(lengths @ np.cos(angles)))) / 4
    return base % 180, (base + 90) % 180


def snap_point(walls, point, tolerance_m: float, anchor=None, exclude=(),
               ortho_deg: float = ORTHO_SNAP_DEG) -> tuple[np.ndarray, str]:
    """`point` moved to what it is within `tolerance_m` (m) of, first found in this order: a wall end
    ("end"), the nearest wall face or axis ("face", "axis"); else, drawing from `anchor`, the
    direction within `ortho_deg` of the storey's wall directions ("parallel"). Walls whose id is in
    `exclude` are left out. Returns (the point, the kind of snap, "" for none)."""
    p = np.asarray(point, float)
    walls = [w for w in walls if w.id not in exclude]
    if walls:
        ends = np.array([e for w in walls for e in (w.start, w.end)], float)
        distance = np.hypot(*(ends - p).T)
        nearest = int(np.argmin(distance))
        if distance[nearest] <= tolerance_m:
            return ends[nearest], "end"
    best = None
    for w in walls:
        start, d, n, length = np.asarray(w.start, float), w.direction, w.normal, w.length
        for offset, kind in ((w.thickness / 2, "face"), (-w.thickness / 2, "face"), (0.0, "axis")):
            origin = start + n * offset
            u = float((p - origin) @ d)
            if -tolerance_m <= u <= length + tolerance_m:
                q = origin + d * min(max(u, 0.0), length)
                gap = float(np.hypot(*(p - q)))
                if gap <= tolerance_m and (best is None or gap < best[0]):
                    best = (gap, q, kind)
    if best is not None:
        return best[1], best[2]
    if anchor is not None:
        a = np.asarray(anchor, float)
        v = p - a
        r = float(np.hypot(*v))
        if r > 1e-9:
            angle = math.degrees(math.atan2(v[1], v[0]))
            for base in wall_directions_deg(walls):
                for target in (base, base + 180, base - 180):
                    if abs((angle - target + 180) % 360 - 180) <= ortho_deg:
                        t = math.radians(target)
                        return a + r * np.array([math.cos(t), math.sin(t)]), "parallel"
    return p, ""


_TYPED = re.compile(r"^\s*(\d+(?:[.,]\d*)?|[.,]\d+)\s*(?:(?:<|\s)\s*(-?\d+(?:[.,]\d*)?))?\s*$")


def parse_length_angle(text: str) -> tuple[float, float | None]:
    """Read "length" or "length<angle" (also "length angle"): metres and degrees counter-clockwise
    from +x, with a decimal point or comma. Raises ValueError with a message for the status bar."""
    match = _TYPED.match(text)
    if not match:
        raise ValueError(f"{text!r} is not a length: type e.g. 3.2 or 3,2<90 (length in m, angle in deg)")
    length = float(match.group(1).replace(",", "."))
    if length <= 0:
        raise ValueError("the length must be more than 0 m")
    angle = match.group(2)
    return length, (float(angle.replace(",", ".")) if angle is not None else None)


def joined_ends(walls, wall_id: str, which: str, tolerance_m: float = JOINT_TOLERANCE_M) -> list[tuple[str, str]]:
    """The other walls' ends ((id, "start" | "end")) within `tolerance_m` (m) of wall `wall_id`'s
    `which` end: a corner or a joint that should move with it."""
    wall = next(w for w in walls if w.id == wall_id)
    p = np.asarray(getattr(wall, which), float)
    return [(w.id, end) for w in walls if w.id != wall_id for end in ("start", "end")
            if float(np.hypot(*(np.asarray(getattr(w, end), float) - p))) <= tolerance_m]


def t_junction_ends(walls, wall_id: str, tolerance_m: float = JOINT_TOLERANCE_M,
                    min_angle_deg: float = T_JUNCTION_MIN_ANGLE_DEG) -> list[tuple[str, str, float]]:
    """The other walls' ends that stop on wall `wall_id` away from its end points (T-junctions): an
    end within the wall's footprint grown by `tolerance_m` (m), of a wall meeting it at more than
    `min_angle_deg`, and not joined to one of its ends (`joined_ends`). Each is (id, "start" | "end",
    offset across in m along the wall's normal: +-thickness/2 on a face, 0 on the axis)."""
    wall = next(w for w in walls if w.id == wall_id)
    start, d, n = np.asarray(wall.start, float), wall.direction, wall.normal
    corners = set(joined_ends(walls, wall_id, "start", tolerance_m) + joined_ends(walls, wall_id, "end", tolerance_m))
    out = []
    for other in walls:
        if other.id == wall_id or abs(float(other.direction @ d)) > math.cos(math.radians(min_angle_deg)):
            continue
        for end in ("start", "end"):
            p = np.asarray(getattr(other, end), float) - start
            u, v = float(p @ d), float(p @ n)
            if (other.id, end) not in corners and -tolerance_m <= u <= wall.length + tolerance_m \
                    and abs(v) <= wall.thickness / 2 + tolerance_m:
                out.append((other.id, end, v))
    return out


def follow_t_junctions(walls, tees: list[tuple[str, str, float]], new_start, new_end) -> list[tuple[str, str, list]]:
    """Where the T-junction ends `tees` (`t_junction_ends` of a wall, before it moved) go when that
    wall's axis moves to `new_start`-`new_end`: each wall keeps its other end and its direction,
    and its end slides along its own axis to the same offset from the moved wall's axis (so an end
    on a face stays on that face). Returns [(id, "start" | "end", [x, y])]; an end whose wall runs
    parallel to the moved one is left where it is (it cannot reach the line)."""
    a, b = np.asarray(new_start, float), np.asarray(new_end, float)
    length = float(np.hypot(*(b - a)))
    if length < 1e-9:
        return []
    d = (b - a) / length
    n = np.array([-d[1], d[0]])
    by_id = {w.id: w for w in walls}
    out = []
    for wall_id, end, offset in tees:
        wall = by_id[wall_id]
        fixed = np.asarray(wall.end if end == "start" else wall.start, float)
        along = np.asarray(getattr(wall, end), float) - fixed
        # the end is fixed + t * along where it meets the line a + offset * n + s * d
        rate = float(along @ n)
        if abs(rate) < 1e-9 * max(float(np.hypot(*along)), 1e-9):
            continue
        t = float((a + offset * n - fixed) @ n) / rate
        out.append((wall_id, end, [float(v) for v in fixed + t * along]))
    return out
