"""The walls stage: plan mask -> direction families -> face lines from the points -> paired faces -> wall axes.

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
   Face tests are relative to the density the scan shows around the line (a far wall is sparse)
   and to the scan's measured noise (`core.noise.surface_noise`): a face's neighbourhood is read
   beyond its own points' tails, the slice just below the ceiling lies below the ceiling's own
   points, and on a noisy (handheld) scan a smear across a line wider than the noise allows (a wall
   crossing at an angle) is no face, one surface doubled by drift is one face, and on a walked
   scan the open side of a face is the one under the ceiling (the walk also stands outside).
5. `pair_faces`: a face seen from -v and one seen from +v within the thickness limits, with nothing
   between them, make a two-sided wall (a thicker solid too when both look onto open space and no
   thinner wall shows inside it); what is left is one-sided, with the default thickness of its
   kind on the unseen side (assumed).
6. `merge_collinear` (across doors, windows and clutter, never across a crossing wall or a gap
   seen open; beyond the longest opening only where the wall runs on enclosed by other faces),
   `drop_enclosed`, `join_walls`, `is_exterior`: one wall per straight wall, axes meeting at corners
   and T-junctions.
7. `free_space_walls` (freespace.py, with walls.select_by_rooms): a wall that returned no face (seen
   through a doorway at a grazing angle, behind clutter, from far) still ends the storey's free
   space: along each main direction, the envelope of the free space between two found walls,
   with nothing free beyond it where a station would have seen beyond (not the edge of its range
   or of what it scanned), is a one-sided candidate of assumed thickness, judged like the others.
8. `decide_walls` (walls.select_by_rooms): the storey decided at once. The scanner stations (the
   file's, else estimated from the floor density) and their rays (evidence.py) tell free space;
   the candidates' axis lines cut the plan into cells, labelled room / outside by a minimum cut
   on that evidence, and a candidate stays where it bounds a room (room on one side, outside on
   the other, or a partition between two rooms); of two that cannot both stand (crossing, at a
   sliver of an angle, on one another) the weaker goes or both faces make one wall; the kept
   walls run on along the rooms' boundary, so every scanned room is closed.

Modules, in the order the stage uses them: directions (1-2), accumulate (3), faces (4), pairing (5),
merging and joining (6), freespace (7), evidence and selection (8); building holds the stage's entry point `run`, which applies
them storey by storey.
"""
from cloud2ifc.engine.stages.walls.building import run

__all__ = ["run"]
