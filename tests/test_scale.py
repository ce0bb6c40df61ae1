"""Working at the resolution the result needs: a dense scan is reduced to a grid of a quarter of
the deviation map's cell before segmentation, outlier removal and the fit (job.read_part). Its
effect on volume and depth is measured here against the analytic truth of generated grooves
(sample.BallGroove / FlatPocket: exact volume, depth and area), and against the same chain on
every point. Speed is measured by benches/bench_scale.py, not here."""
import numpy as np
import pytest

from RemanuWorkbench.engine import cloud, job
from RemanuWorkbench.engine.sample import BallGroove, FlatPocket, scan_plate

GROOVES = (BallGroove((-30.0, 15.0), (10.0, 25.0), radius=9.0, depth=2.0),
           FlatPocket((30.0, -15.0), (30.0, 14.0), corner_radius=3.0, depth=2.5))


def test_grid_reduction_keeps_the_points_near_and_the_counts():
    rng = np.random.default_rng(3)
    points = rng.uniform(0, 10, (200_000, 3)) * [1, 1, 0.05]
    normals = np.tile([0.0, 0.0, 1.0], (len(points), 1)) + rng.normal(0, 0.05, points.shape)
    scan = cloud.Cloud(points=points, normals=normals)
    reduced = cloud.reduce_to_grid(scan, 0.25)
    assert len(reduced) < len(points) / 10
    assert reduced.counts.sum() == len(points) == reduced.points_measured
    grid = cloud.voxel_grid(points, 0.25)
    moved = np.linalg.norm(points - reduced.points[grid.cell_of], axis=1)
    assert moved.max() <= 0.25 * np.sqrt(3) + 1e-12       # never farther than the cell's diagonal
    assert np.allclose(np.linalg.norm(reduced.normals, axis=1), 1.0)
    assert reduced.normals[:, 2].min() > 0.9
    # A subset keeps the counts of what it keeps.
    kept = reduced.points[:, 0] < 5
    some = reduced.subset(kept)
    assert some.points_measured == np.isin(grid.cell_of, np.flatnonzero(kept)).sum() > 0


def test_a_cloud_sparser_than_the_grid_is_left_as_it_is():
    rng = np.random.default_rng(4)
    scan = cloud.Cloud(points=rng.uniform(0, 100, (20_000, 3)))
    assert cloud.reduce_to_grid(scan, 0.25) is scan


def test_a_stray_return_stays_alone_and_outlier_removal_still_finds_it():
    rng = np.random.default_rng(5)
    surface = np.column_stack([rng.uniform(0, 20, (100_000, 2)), rng.normal(0, 0.02, 100_000)])
    stray = np.array([[10.0, 10.0, 4.0]])
    reduced = cloud.reduce_to_grid(cloud.Cloud(points=np.vstack([surface, stray])), 0.25)
    assert np.any(np.all(np.isclose(reduced.points, stray), axis=1))
    cleaned = cloud.remove_statistical_outliers(reduced)
    assert np.abs(cleaned.points[:, 2]).max() < 0.5
    assert 0.99 * len(surface) <= cleaned.points_measured <= len(surface)


@pytest.fixture(scope="module")
def dense_scan(tmp_path_factory):
    """A 120 x 90 mm plate face scanned at about 190 points/mm² (a scanner's resolution: some
    12 points in each 0.25 mm grid cell), a pit-and-slot groove and a pocket in it."""
    rng = np.random.default_rng(11)
    points, _ = scan_plate(GROOVES, (120.0, 90.0), 2_000_000, 0.03, 0.002, rng)
    path = tmp_path_factory.mktemp("dense") / "dense.ply"
    cloud.write_ply(path, points)
    return path, len(points)


def _findings(path, resolution_mm):
    cleaned, read, _, _ = job.read_part(path, segment="none", resolution_mm=resolution_mm)
    nominal, _, cleaned, _ = job.fit_part_nominal(cleaned, "plane", segment="none")
    dmap = job.map_part(nominal, cleaned, 1.0)
    defects, _, _ = job.findings(dmap, nominal, cleaned, 0.2, 5.0)
    return cleaned, read, defects


def test_reduction_leaves_volume_and_depth_as_the_full_scan_and_the_truth_give(dense_scan):
    path, n = dense_scan
    reduced, read, on_grid = _findings(path, job.GRID_MM)
    full, _, on_all = _findings(path, None)
    assert read == n
    assert len(reduced) < n / 5 and len(full) > 0.99 * n
    assert reduced.points_measured > 0.99 * n
    assert len(on_grid) == len(on_all) == len(GROOVES)
    for g in GROOVES:
        t = g.truth()
        centre = np.array([*t["centre_xy"], 0.0])

        def nearest(found):
            return min(found, key=lambda d: np.linalg.norm(d.centroid[:2] - centre[:2]))

        a, b = nearest(on_grid), nearest(on_all)
        # Against the analytic truth, as tests/test_inspect.py asks of every scan ...
        assert a.volume_mm3 == pytest.approx(t["volume_mm3"], rel=0.02), t["kind"]
        assert abs(a.max_depth_mm - t["max_depth_mm"]) < 0.05, t["kind"]
        assert a.area_mm2 == pytest.approx(t["area_mm2"], rel=0.12), t["kind"]
        # ... and against every point: the reduction moves the numbers by far less than that.
        assert a.volume_mm3 == pytest.approx(b.volume_mm3, rel=0.005), t["kind"]
        assert abs(a.max_depth_mm - b.max_depth_mm) < 0.02, t["kind"]
        assert a.area_mm2 == pytest.approx(b.area_mm2, rel=0.03), t["kind"]


def test_the_grid_of_a_scene_kilometres_across_groups_as_its_cells_do():
    # Cell numbers past 63 bits (a stray return 9 km off, a 1 µm grid): the cells' rows are the keys.
    rng = np.random.default_rng(6)
    points = np.vstack([rng.uniform(0, 10, (2000, 3)), [[9e6, 9e6, 9e6], [-9e6, -9e6, -9e6]]])
    for size in (0.001, 0.25):
        grid = cloud.voxel_grid(points, size)
        cells = np.floor((points - points.min(axis=0)) / size)
        rows, of_row = np.unique(cells, axis=0, return_inverse=True)
        assert len(grid.counts) == len(rows)
        # The same partition of the points: each of our cells is one of numpy's.
        assert len(np.unique(np.column_stack([of_row.ravel(), grid.cell_of]), axis=0)) == len(rows)
