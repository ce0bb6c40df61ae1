"""Separating the part from what else the scanner saw (engine/segment.py, inspect --crop and
--segment): the demo plate on a table beside a clamp, with far stray returns, against the
generator's truth; real scans (a substrate on a fixture plate with stray returns, a groove whose
floor is cut off from the face, the cluttered SICK scene); parts that must never be cut away;
the crop box; the report in inspect --json."""
import json
import time
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from RemanuWorkbench.cli import main
from RemanuWorkbench.engine import cloud, job, register, sample, segment
from RemanuWorkbench.engine.frames import Frame
from RemanuWorkbench.engine.sample import BallGroove, FlatPocket, scan_plate

SCANS = Path(__file__).parent / "data" / "scans"   # real scans, tests/data/SOURCES.md
TABLE, CLAMP, STRAYS = 1, 2, 3          # truth labels of the generated scene (0: the demo plate)
CLAMP_BOX = ((165.0, -20.0, -20.0), (225.0, 20.0, 15.0))   # plate frame, mm: 15 mm beside the plate


def _box_faces(lower, upper, density, rng):
    """Points (plate frame) on the top and the four sides of a box standing on the table,
    ``density`` points per mm²."""
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    faces = []
    for axis, at in ((2, upper[2]), (0, lower[0]), (0, upper[0]), (1, lower[1]), (1, upper[1])):
        face = rng.uniform(lower, upper, (int(density * np.prod(np.delete(upper - lower, axis))), 3))
        face[:, axis] = at
        faces.append(face)
    return np.vstack(faces)


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """The demo plate (its scan with the five tooling balls) 20 mm above a 500 x 400 mm table that
    shows around it, a 60 x 40 x 35 mm clamp block on the table 15 mm beside it, and 200 stray
    returns 60-300 mm above the table; written in the scanner's frame (as the demo writes its
    scan) and in the plate's frame (as a robot-base scan would be), with the plate alone."""
    folder = tmp_path_factory.mktemp("scene")
    case = sample.make_sample(n_points=250_000, with_cell=True)
    rng = np.random.default_rng(7)
    plate = case.plate_in_scanner.inverse().apply(case.points)
    table = np.column_stack([rng.uniform(-250, 250, 200_000), rng.uniform(-200, 200, 200_000),
                             rng.normal(-20.0, 0.03, 200_000)])
    under = (np.all(np.abs(table[:, :2]) <= [150.0, 100.0], axis=1)
             | np.all((table[:, :2] >= CLAMP_BOX[0][:2]) & (table[:, :2] <= CLAMP_BOX[1][:2]), axis=1))
    table = table[~under]
    clamp = _box_faces(*CLAMP_BOX, 4.0, rng)
    clamp += rng.normal(0.0, 0.03, clamp.shape)
    strays = rng.uniform([-600, -600, 60], [600, 600, 300], (200, 3))
    pieces = [plate, table, clamp, strays]
    truth = np.concatenate([np.full(len(p), k) for k, p in enumerate(pieces)])
    in_plate_frame = np.vstack(pieces)
    balls = np.zeros(len(truth), bool)   # the generator's tooling balls, on the plate
    for centre in case.cell.ball_centres_plate:
        balls |= np.linalg.norm(in_plate_frame - centre, axis=1) < case.cell.ball_diameter_mm / 2 + 1.0
    files = {"alone": case.points, "scene": case.plate_in_scanner.apply(in_plate_frame),
             "plate_frame": in_plate_frame}
    for name, points in files.items():
        cloud.write_ply(folder / f"{name}.ply", points)
    return {"folder": folder, "truth": truth, "balls": balls, "points": files["scene"], "inspected": {}}


def _inspect(capsys, path, *options, cache=None):
    """``remanu inspect PATH --json OPTIONS`` as a dict (once per file and options with ``cache``)."""
    key = (str(path), options)
    if cache is not None and key in cache:
        return cache[key]
    assert main(["inspect", str(path), "--json", *options]) == 0
    result = json.loads(capsys.readouterr().out)
    if cache is not None:
        cache[key] = result
    return result


def _same_defects(found, expected):
    """Same count; each defect's volume within 1 % and depth within 0.02 mm of the expected one."""
    assert len(found["defects"]) == len(expected["defects"]) == 2
    for d, e in zip(sorted(found["defects"], key=lambda d: d["volume_mm3"]),
                    sorted(expected["defects"], key=lambda d: d["volume_mm3"])):
        assert d["volume_mm3"] == pytest.approx(e["volume_mm3"], rel=0.01)
        assert abs(d["max_depth_mm"] - e["max_depth_mm"]) < 0.02


def _why(result, text):
    """The points of the groups whose reason contains ``text``."""
    return sum(p["points"] for p in result["segmentation"]["parts"] if text in p["why"])


# --- generated ground truth ------------------------------------------------------------------------
def test_table_clamp_balls_and_strays_are_left_out_against_the_truth(scene):
    truth, balls = scene["truth"], scene["balls"]
    t0 = time.perf_counter()
    found = segment.label_part(scene["points"])
    seconds = time.perf_counter() - t0
    why = np.array(found.reasons + ("kept",))[found.labels]
    plate = (truth == 0) & ~balls
    print(f"{len(truth)} points in {seconds:.2f} s: " + "; ".join(
        f"{np.sum(why == w)} {w}" for w in dict.fromkeys(why.tolist())))
    assert np.mean(found.labels[plate] < 0) > 0.998           # the plate (its outliers may go)
    assert np.all(why[truth == TABLE] == segment.SUPPORT)
    # The clamp goes, its sides' lowest few mm with the table (they lie in the plane's band).
    assert np.all(found.labels[truth == CLAMP] >= 0)
    assert np.mean([w.startswith("separate object") for w in why[truth == CLAMP]]) > 0.85
    assert np.all([w.startswith("separate object") for w in why[balls]])
    assert np.all(why[truth == STRAYS] == segment.STRAY)
    # The table's normal, towards the plate: the plate's Z axis in the scanner frame.
    plate_z = sample.scanner_view().rotation[:, 2]
    assert np.degrees(np.arccos(np.dot(found.up, plate_z))) < 0.5


def test_inspect_finds_the_defects_of_the_scan_alone(scene, capsys):
    folder = scene["folder"]
    alone = _inspect(capsys, folder / "alone.ply", cache=scene["inspected"])
    found = _inspect(capsys, folder / "scene.ply", cache=scene["inspected"])
    _same_defects(found, alone)
    seg = found["segmentation"]
    assert seg["points_kept"] + seg["points_dropped"] == found["points"] == len(scene["truth"])
    assert sum(p["points"] for p in seg["parts"]) == seg["points_dropped"]
    table, clamp = np.sum(scene["truth"] == TABLE), np.sum(scene["truth"] == CLAMP)
    assert table <= _why(found, "support plane below the part") <= table + 0.15 * clamp
    assert _why(found, "separate object") >= np.sum(scene["truth"] == CLAMP) * 0.85 + np.sum(scene["balls"])
    assert _why(found, "stray returns") >= 200
    print("alone:", [(d["volume_mm3"], d["max_depth_mm"]) for d in alone["defects"]],
          "scene:", [(d["volume_mm3"], d["max_depth_mm"]) for d in found["defects"]],
          "left out:", [(p["points"], p["why"]) for p in seg["parts"]])


def test_without_segmentation_the_scene_gives_a_wrong_result(scene, capsys):
    """The check above can fail: with every point kept, the table and the clamp spoil the fit."""
    alone = _inspect(capsys, scene["folder"] / "alone.ply", cache=scene["inspected"])
    everything = _inspect(capsys, scene["folder"] / "scene.ply", "--segment", "none")
    assert everything["segmentation"] == {"points_kept": len(scene["truth"]), "points_dropped": 0, "parts": []}
    with pytest.raises(AssertionError):
        _same_defects(everything, alone)


def test_crop_box_cutting_the_clamp_off_gives_the_same_result(scene, capsys):
    """In the plate's frame (a robot-base scan: X along the plate, Z up) a box over the plate
    leaves the clamp out; automatic segmentation still runs inside it."""
    path = scene["folder"] / "plate_frame.ply"
    whole = _inspect(capsys, path, cache=scene["inspected"])
    cropped = _inspect(capsys, path, "--crop=-160,-110,-30,160,110,60")
    _same_defects(whole, _inspect(capsys, scene["folder"] / "alone.ply", cache=scene["inspected"]))
    _same_defects(cropped, whole)
    assert _why(cropped, "outside the crop box") >= np.sum(scene["truth"] == CLAMP)
    assert _why(cropped, "separate object (clamp/fixture), 60 x 40") == 0
    seg = cropped["segmentation"]
    assert seg["points_kept"] + seg["points_dropped"] == cropped["points"]


def test_crop_box_without_points_and_malformed_crop_exit_2(scene, tmp_path, capsys):
    path = scene["folder"] / "plate_frame.ply"
    assert main(["inspect", str(path), "--crop", "1000,1000,1000,1100,1100,1100"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--crop" in err and str(path) in err
    for bad in ("1,2,3", "a,b,c,d,e,f", "0,0,0,0,10,10"):
        assert main(["inspect", str(path), "--crop", bad]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "--crop" in err
    out = tmp_path / "out"
    assert main(["plan", str(path), "--crop", "1,2,3", "--out", str(out)]) == 2
    assert "--crop" in capsys.readouterr().err and not out.exists()
    job_file = tmp_path / "job.toml"
    job_file.write_text(f'scan = "{path}"\ncrop = [1, 2, 3]\n')
    assert main(["run", str(job_file)]) == 2
    err = capsys.readouterr().err
    assert "crop" in err and str(job_file) in err


def test_job_keys_crop_and_segment(scene, tmp_path):
    job_file = tmp_path / "job.toml"
    job_file.write_text(f'scan = "{scene["folder"] / "plate_frame.ply"}"\ncrop = [160, 110, 60, -160, -110, -30]\n'
                        'segment = "none"\n')
    spec = job.JobSpec.from_toml(job_file)
    assert spec.crop == ((-160.0, -110.0, -30.0), (160.0, 110.0, 60.0)) and spec.segment == "none"
    with pytest.raises(Exception, match="segment"):
        job.JobSpec.from_options(scan="x.ply", segment="maybe")


def test_tooling_balls_found_first_are_listed_in_the_report(scene):
    """With --marker-diameter the balls are found in the whole scan, then left out; the report
    lists them first and still adds up to the points read."""
    inspection = job.inspect(job.JobSpec(scan=scene["folder"] / "alone.ply", marker_diameter_mm=20.0))
    seg = inspection.to_json()["segmentation"]
    assert seg["parts"][0]["why"] == "tooling balls (5 markers)"
    assert seg["points_kept"] + seg["points_dropped"] == inspection.points_read
    assert not any("separate object" in p["why"] for p in seg["parts"])


# --- parts that must never be cut away -------------------------------------------------------------
def _posed(points, seed):
    rng = np.random.default_rng(seed)
    return Frame.from_rt(Rotation.random(random_state=seed).as_matrix(), rng.uniform(-800, 800, 3)).apply(points)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_plate_with_a_deep_central_pocket_is_kept_in_any_pose(seed):
    """The plate's face is the dominant plane and the pocket floor stands 12 mm off it in a
    hole of it, as a part stands on a table: the face must stay (with and without the pocket's
    walls, whose points would join floor and face)."""
    pocket = FlatPocket((0.0, 0.0), (60.0, 40.0), corner_radius=5.0, depth=12.0)
    points, _ = scan_plate((pocket,), (200.0, 150.0), 200_000, 0.03, 0.0, np.random.default_rng(seed))
    walls = (points[:, 2] < -0.5) & (points[:, 2] > -11.5)
    for kept in (np.ones(len(points), bool), ~walls):
        found = segment.label_part(_posed(points[kept], seed))
        assert np.mean(found.labels < 0) > 0.999, found.reasons


@pytest.mark.parametrize("case", ["shaft one side", "shaft all round", "ball seat", "grooved plate"])
def test_curved_and_grooved_parts_are_kept_whole(case):
    rng = np.random.default_rng(3)
    if case == "shaft one side":
        points = sample.scan_shaft(40.0, 200.0, (sample.WearBand(0.0, -40.0, 120.0, 30.0, 0.8),),
                                   views_deg=(0.0,), n_points=200_000, rng=rng)
    elif case == "shaft all round":
        points = sample.scan_shaft(40.0, 200.0, (), views_deg=(10.0, 130.0, 250.0), n_points=200_000, rng=rng)
    elif case == "ball seat":
        points = sample.scan_ball_seat(60.0, 60.0, (), n_points=200_000, rng=rng)
    else:
        grooves = (BallGroove((-30.0, 10.0), (20.0, 10.0), radius=9.0, depth=2.0),
                   FlatPocket((40.0, -30.0), (25.0, 15.0), corner_radius=3.0, depth=1.5))
        points, _ = scan_plate(grooves, (160.0, 120.0), 200_000, 0.03, 0.0, rng)
    found = segment.label_part(_posed(points, 5))
    assert np.all(found.labels < 0), found.reasons


# --- real scans ------------------------------------------------------------------------------------
def test_substrate_on_a_fixture_plate_with_stray_returns():
    """openlmd/proper: a 50 x 100 mm substrate carrying two deposited walls, lying on a fixture
    plate, 44 stray returns 9 cm below (robot base frame, metres). Truth from tests/data/SOURCES.md's
    own fits, not from segmentation: the fixture plate is the points within 1 mm of its fitted
    plane outside the substrate's x/y range, the substrate (walls included) the points more than
    3 mm above that plane inside it, the strays the points more than 20 mm below it."""
    points = cloud.read_cloud(SCANS / "openlmd_proper_lmd_walls_fixture_m.xyz", units="m").points
    normal = np.array([-0.02768, -0.00564, 0.99960])
    height = (points - [113.30, 57.44, 68.26]) @ (normal / np.linalg.norm(normal))
    footprint = np.all((points[:, :2] > [97.0, 2.0]) & (points[:, :2] < [147.0, 104.0]), axis=1)
    found = segment.label_part(points)
    why = np.array(found.reasons + ("kept",))[found.labels]
    assert np.all(why[footprint & (height > 3.0)] == "kept")
    assert np.mean(why[~footprint & (np.abs(height) < 1.0)] == segment.SUPPORT) > 0.99
    assert np.sum(height < -20.0) == 44 and np.all(why[height < -20.0] == segment.STRAY)
    assert np.degrees(np.arccos(np.dot(found.up, normal / np.linalg.norm(normal)))) < 0.5


def test_groove_floor_cut_off_from_the_face_stays():
    """SICK StripGroove: a block's face with a 12.35 mm deep groove whose left wall is shadowed,
    so the floor is a cluster of its own; it is seen through the gap in the face and kept.
    Truth from tests/data/SOURCES.md: face z = 75.06 mm, floor z = 62.71 mm for x 6.1..13.7."""
    points = cloud.read_cloud(SCANS / "sick_strip_groove_mm.ply").points
    found = segment.label_part(points)
    floor = (np.abs(points[:, 2] - 62.71) < 0.3) & (points[:, 0] > 6.5) & (points[:, 0] < 13.3)
    face = np.abs(points[:, 2] - 75.06) < 1.0
    assert floor.sum() > 30_000 and np.mean(found.labels[floor] < 0) > 0.999
    assert np.all(found.labels[face] < 0)
    assert np.mean(found.labels[points[:, 2] < 55.0] >= 0) > 0.8   # stray returns far under the floor


def test_sick_scene_keeps_the_part(shared_data):
    """The real SICK 3D-camera scene: a part among other objects in a bin on a warped floor.
    Truth, independent of segmentation: the points within 5 mm of the CAD model placed the way
    tests/test_register.py does it (work-area crop and dominant plane by hand, then registration).
    Every one of them is kept; the wall behind the bin goes."""
    scan = cloud.read_cloud(shared_data / "scans" / "sick_V2D63x_scan_data.ply")
    model = cloud.read_mesh(shared_data / "scans" / "sick_V2D63x_cad_model.ply")
    by_hand = cloud.remove_dominant_plane(cloud.crop_box(scan, [-130, -60, 300], [130, 300, 500]), 15.0)
    fit = register.register(by_hand.points, model, voxel_mm=4.0, min_fitness=0.3, source="sick scan")
    on_part = _distance_to(model, fit.scan_to_nominal.apply(scan.points)) < 5.0
    kept, report = segment.separate_part(scan)
    found = segment.label_part(scan.points)
    print(f"SICK: {on_part.sum()} points on the part; kept {report.points_kept} of {len(scan)}: "
          + "; ".join(f"{p.points} {p.why}" for p in report.parts))
    assert on_part.sum() > 150 and np.all(found.labels[on_part] < 0)
    assert report.points_kept + report.points_dropped == len(scan) == len(kept) + report.points_dropped
    assert any(p.why == segment.WALL and p.points > 1000 for p in report.parts)


@pytest.mark.xfail(strict=True, reason="the SICK floor is a 60 mm bowl (not a plane within the band) and the "
                   "bin floor under the part is met by the scene's axis and sags 30 mm: both stay in, and the kept "
                   "cloud is the bin with all its objects")
def test_sick_scene_drops_the_table_and_keeps_little_else(shared_data):
    scan = cloud.read_cloud(shared_data / "scans" / "sick_V2D63x_scan_data.ply")
    kept, _ = segment.separate_part(scan)
    assert len(kept) < 0.1 * len(scan)


def _distance_to(mesh, points):
    """(n,) distances (mm) from ``points`` to the mesh, through 200 000 points sampled on it."""
    import trimesh
    from scipy.spatial import cKDTree

    surface, _ = trimesh.sample.sample_surface(mesh, 200_000, seed=0)
    return cKDTree(surface).query(points)[0]


# --- speed -----------------------------------------------------------------------------------------
def test_a_million_points_are_separated_on_a_bounded_number_of_voxels():
    # What keeps segmentation's time flat at any scan size: it works on at most about
    # max_voxels voxels, whatever the number of points (its time: benches/bench_scale.py).
    points = sample.make_sample(with_cell=True).points
    found = segment.label_part(points, max_voxels=60_000)
    occupied = len(np.unique(np.floor((points - points.min(axis=0)) / found.voxel_size), axis=0))
    assert occupied <= 1.5 * 60_000
    assert np.mean(found.labels == -1) > 0.95        # the plate is kept, its tooling balls are not
    assert any(why.startswith("separate object") for why in found.reasons)
