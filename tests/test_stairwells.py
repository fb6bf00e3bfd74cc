"""Stairwells (issue 13): a hole through a floor, seen from both storeys, becomes a void of its slab."""
from __future__ import annotations

import pytest
import shapely

from cloud2ifc.engine import pipeline
from cloud2ifc.engine.sim.scanner import BuildingSpec, ScanSpec, simulate


def _void_overlap(found: list, truth: list) -> float:
    """Intersection over union of two lists of polygons."""
    a = shapely.union_all([shapely.Polygon(v) for v in found])
    b = shapely.union_all([shapely.Polygon(v) for v in truth])
    return a.intersection(b).area / a.union(b).area


@pytest.fixture(scope="module")
def stairwell_scan():
    """A two-storey building with a stairwell (steps and balustrade in the scan), coarsely scanned."""
    return simulate(BuildingSpec(storeys=2, seed=3, stairwell=True, furniture=True),
                    ScanSpec(seed=3, angular_step_deg=1.2))


def test_a_stairwell_becomes_the_void_of_its_slab_and_nothing_else_does(stairwell_scan):
    cloud, truth = stairwell_scan
    state = pipeline.run(cloud, stop_after="storeys")
    found = {s.storey_id: s for s in state.building.slabs if s.kind != "roof"}
    expected = next(s for s in truth.slabs if s.voids)
    slab = found[expected.storey_id]
    assert len(slab.voids) == 1
    assert _void_overlap(slab.voids, expected.voids) >= 0.6
    assert len(slab.voids[0]) == 4  # a rectangle, as stairwells are
    assert all(not s.voids for s in state.building.slabs if s is not slab)
    assert any("stairwell" in w and slab.id in w for w in state.building.warnings)
