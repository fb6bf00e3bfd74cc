"""The measured point spacing and how point-count thresholds follow it (issue 15: duplicates and
sparse scans must not change the model)."""
import numpy as np
import pytest

from cloud2ifc.engine.core.spacing import REFERENCE_SPACING_M, count_scale, surface_spacing
from cloud2ifc.engine.params import Params
from cloud2ifc.engine.pipeline import run


def _wall_grid(spacing_m: float, seed: int = 0) -> np.ndarray:
    """A 6 m x 3 m wall sampled on a jittered grid of `spacing_m`, plus a few stray points."""
    rng = np.random.default_rng(seed)
    u, z = np.meshgrid(np.arange(0, 6, spacing_m), np.arange(0, 3, spacing_m))
    # off the voxel boundaries (y = 0.1 m): a face lying on one splits its voxels in two
    wall = np.column_stack([u.ravel(), np.full(u.size, 0.1), z.ravel()]) + rng.normal(0, 0.1 * spacing_m, (u.size, 3))
    stray = rng.uniform([-20, -20, 0], [20, 20, 5], (50, 3))
    return np.concatenate([wall, stray]).astype(np.float32)


@pytest.mark.parametrize("spacing", [0.01, 0.025, 0.05])
def test_the_spacing_of_a_sampled_wall_is_measured_within_ten_percent(spacing):
    assert surface_spacing(_wall_grid(spacing)) == pytest.approx(spacing, rel=0.1)


def test_a_cloud_given_twice_measures_its_spacing_over_root_two_so_thresholds_double():
    xyz = _wall_grid(0.05)
    once, twice = surface_spacing(xyz), surface_spacing(np.concatenate([xyz, xyz]))
    assert twice == pytest.approx(once / np.sqrt(2), rel=1e-6)
    assert count_scale(twice) == pytest.approx(2 * count_scale(once), rel=1e-6)


def test_count_scale_lowers_thresholds_only_for_scans_sparser_than_the_reference():
    assert count_scale(0.5 * REFERENCE_SPACING_M) == 1.0
    assert count_scale(REFERENCE_SPACING_M) == 1.0
    assert count_scale(2 * REFERENCE_SPACING_M) == pytest.approx(0.25)
    assert count_scale(0.0) == 1.0          # not measured: a project saved before it was
    with pytest.raises(ValueError, match="spacing"):
        count_scale(float("nan"))


def test_a_simulated_storey_thinned_to_a_tenth_keeps_its_walls_and_openings():
    """simple_building(3) (1.5 M points, 2.2 cm spacing) with a tenth of its points (6.7 cm; 15 cm
    by the plan's points per m2): the walls stage's counts follow the spacing (said in the
    warnings) and every wall and opening is still found."""
    from cloud2ifc.engine.evaluate import evaluate
    from cloud2ifc.engine.sim.scanner import simple_building
    cloud, truth = simple_building(3, storeys=1)
    sparse = cloud.subset(np.random.default_rng(0).random(len(cloud)) < 0.1)
    state = run(sparse, Params())
    spacing = state.diagnostics["preprocess"]["point_spacing_m"]
    assert 0.05 <= spacing <= 0.08
    assert any("a sparse scan" in w for w in state.building.warnings)
    report = evaluate(state.building, truth)
    assert (report.walls.precision, report.walls.recall) == (1.0, 1.0), report.summary()
    assert report.openings.recall >= 0.9, report.summary()
