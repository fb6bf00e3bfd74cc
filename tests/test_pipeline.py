"""The stage table: "Re-run from here" equals a full run, and a reopened project re-runs from any stage.

The building is a small simulated one written to a LAS file, so that a reopened project (which holds
no points) reads its scan again as a user's would.
"""
from __future__ import annotations

import functools

import pytest

from cloud2ifc.engine import pipeline
from cloud2ifc.engine.io import write_las
from cloud2ifc.engine.params import Params
from cloud2ifc.engine.project import Project


def _result(state) -> dict:
    """What a user gets from a run: the Building as saved, warnings and the stages' params included
    (the project group is the IFC's identity, which no stage reads: a new Project draws its own uid)."""
    result = state.building.to_dict()
    result["params"].pop("project")
    return result


@pytest.fixture(scope="module")
def scan(tmp_path_factory, request):
    from cloud2ifc.engine.sim.scanner import simple_building
    cloud, _ = simple_building(3, storeys=2)
    path = tmp_path_factory.mktemp("scan") / "house.las"
    write_las(str(path), cloud)
    return str(path)


@pytest.fixture(scope="module")
def full_run(scan):
    @functools.lru_cache(maxsize=None)
    def run(changes: tuple = ()):
        return pipeline.run(scan, _params(changes))
    return run


def _params(changes: tuple) -> Params:
    params = Params()
    for group, name, value in changes:
        setattr(getattr(params, group), name, value)
    return params


def test_the_table_lists_every_stage_once_in_run_order_and_each_product_is_made_before_it_is_needed():
    made = {"sources", "given_cloud"}
    for stage in pipeline.STAGE_TABLE:
        assert set(stage.needs) <= made, (stage.name, set(stage.needs) - made)
        made |= set(stage.makes)
    assert pipeline.STAGES == ("read", "preprocess", "slabs", "storeys", "plan", "walls", "elevation",
                               "openings", "reveals", "spaces")
    read = {group for stage in pipeline.STAGE_TABLE for group in stage.reads}
    assert set(Params().to_dict()) == read | set(pipeline.EXPORT_GROUPS) and not read & set(pipeline.EXPORT_GROUPS)


def test_a_stage_cannot_read_a_parameter_group_the_table_does_not_declare():
    stage = next(s for s in pipeline.STAGE_TABLE if s.name == "openings")
    view = pipeline.DeclaredParams(Params(), stage)
    assert view.openings.min_width_m == Params().openings.min_width_m
    with pytest.raises(AttributeError, match="STAGE_TABLE"):
        view.walls


def test_first_stage_for_is_the_earliest_stage_reading_a_changed_group():
    old = Params()
    assert pipeline.first_stage_for(old, Params()) is None
    assert pipeline.first_stage_for(old, _params((("storeys", "max_height_m", 2.5),))) == "slabs"
    assert pipeline.first_stage_for(old, _params((("walls", "min_height_fraction", 0.3),))) == "plan"
    assert pipeline.first_stage_for(old, _params((("openings", "min_width_m", 0.5),
                                                  ("spaces", "min_area_m2", 2.0)))) == "openings"


# the two settings that re-ran too late before the table (slabs read storeys, plan reads walls), and
# one per later stage
CHANGES = [("storeys", "max_height_m", 2.5), ("walls", "min_height_fraction", 0.3),
           ("openings", "min_width_m", 1.0), ("spaces", "min_area_m2", 12.0)]


@pytest.mark.parametrize("group,name,value", CHANGES)
def test_rerun_from_the_changed_group_equals_a_full_run(full_run, group, name, value):
    project = Project()
    project.state = full_run()
    setattr(getattr(project.params, group), name, value)
    start = project.restart_stage(group)
    assert pipeline.STAGES.index(start) <= pipeline.STAGES.index(pipeline.first_stage_reading(group))
    rerun = pipeline.run(state=project.state, params=project.params, start_stage=start)
    full = full_run(((group, name, value),))
    assert _result(rerun) == _result(full)
    assert _result(full) != _result(full_run()), "the change should matter on this building"


def test_a_reopened_project_reruns_from_every_stage_like_a_full_run(full_run, tmp_path):
    reference = full_run()
    project = Project()
    project.state = reference
    project.save(str(tmp_path / "house.c2i"))
    reopened = Project.load(str(tmp_path / "house.c2i"))
    assert reopened.needs_points() and reopened.state.completed == list(pipeline.STAGES)
    assert type(reopened.products["surfaces"]) is type(reference.products["surfaces"])
    assert set(reopened.products["plan_rasters"]) == set(reference.products["plan_rasters"])
    for stage in pipeline.STAGES[1:]:
        again = pipeline.run(state=reopened.state, params=reopened.params, start_stage=stage)
        assert _result(again) == _result(reference), f"re-run from {stage} after reopening"
    assert reopened.needs_points(), "a re-run never changes the state it started from"
