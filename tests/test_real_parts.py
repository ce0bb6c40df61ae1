"""Real measured scans (tests/data, SOURCES.md) through `remanu inspect` as a user runs it:
metres detected, the part separated from its fixture and strays, the material side decided by the
scene, overbuild reported, a real groove measured. Each truth is derived independently of the
product: the published numbers of the file's own project (PCL's tutorial), or a hand fit recorded
in SOURCES.md (numpy least squares on hand-picked regions), never from our own pipeline."""
import json
from pathlib import Path

import numpy as np
import pytest

from RemanuWorkbench import cli
from RemanuWorkbench.engine import cloud, job

DATA = Path(__file__).parent / "data" / "scans"
WALLS = DATA / "openlmd_proper_lmd_walls_fixture_m.xyz"
STRIPS = DATA / "openlmd_proper_plate_strips_m.pcd"
MUG = DATA / "pcl_table_scene_mug_m.pcd"
GROOVE = DATA / "sick_strip_groove_mm.ply"


def _inspect_json(capsys, *args):
    assert cli.main(["inspect", *map(str, args), "--json"]) == 0, capsys.readouterr().err
    return json.loads(capsys.readouterr().out)


def test_deposition_cell_scan_in_metres_walls_are_overbuild_on_the_substrate(capsys):
    """openlmd/proper: a substrate plate on a fixture plate, two deposited walls on it, 44 stray
    returns 9 cm below, in metres. Hand fit (SOURCES.md): the substrate's top at z = 79.4 mm with
    normal (-0.0235, -0.0044, 0.9997), 11.0 mm above the fixture plate; walls 6.3-6.8 mm high
    (ends up to ~14 mm). Before: the fixture plate was the nominal, outward pointing down, and the
    walls a 62,500 mm3 defect 24 mm deep."""
    report = _inspect_json(capsys, WALLS)
    nominal = report["nominal"]
    assert nominal["type"] == "plane" and "warning" not in nominal
    normal = np.array(nominal["material_side"]["outward_normal"])
    assert normal @ [-0.0235, -0.0044, 0.9997] > np.cos(np.radians(2.0))       # up, out of the substrate
    assert "support plane" in nominal["material_side"]["evidence"]
    origin = np.array(nominal["params"]["origin"])
    assert abs((origin - [120.30, 52.94, 79.42]) @ normal) < 0.5                  # on the substrate's top
    seg = report["segmentation"]
    assert seg["points_kept"] + seg["points_dropped"] == report["points"] == 74983
    assert any("support" in p["why"] for p in seg["parts"])
    # The walls stand on the substrate: overbuild, 6-15 mm high; no phantom defect.
    heights = sorted((o["max_height_mm"] for o in report["overbuild"]), reverse=True)
    assert len(heights) >= 1 and 6.0 < heights[0] < 15.0
    assert sum(d["volume_mm3"] for d in report["defects"]) < 0.05 * sum(o["volume_mm3"] for o in report["overbuild"])


def test_plate_strips_in_metres_are_read_in_mm_and_flat():
    """openlmd/proper plane_cloud.pcd: laser strips over flat plates, robot frame in metres.
    Hand fit: the strip at x < 1.58 m is a plane with rms 0.12 mm, centroid z 1016.8 mm."""
    scan = cloud.read_cloud(STRIPS)
    assert "metres" in scan.units_note and np.ptp(scan.points, axis=0).max() > 200     # detected, scaled to mm
    spec = job.JobSpec.from_options(scan=STRIPS, nominal="plane", crop="1500,-1000,900,1580,1000,1100")
    ins = job.inspect(spec)
    assert ins.nominal.rms_mm < 0.2
    assert abs(ins.nominal.origin[2] - 1016.8) < 1.0
    assert ins.defects == [] and ins.fit.warning is None


def test_pcl_mug_scene_table_and_mug_against_pcl_published_fits():
    """PCL's table_scene_mug_stereo_textured.pcd (organised, NaN slots, metres). PCL's cylinder
    segmentation tutorial publishes, after keeping 0 < z < 1.5 m, 139,897 points, the table plane
    (-0.0161854, 0.837724, 0.545855, -0.528787) and the mug's radius 0.0396354 m."""
    scan = cloud.read_cloud(MUG)
    assert np.isfinite(scan.points).all()
    kept = (scan.points[:, 2] > 0) & (scan.points[:, 2] < 1500)
    assert kept.sum() == 139_897
    table = job.inspect(job.JobSpec.from_options(scan=MUG, nominal="plane", segment="none",
                                                 crop="-1e4,-1e4,0,1e4,1e4,1500"))
    published = np.array([-0.0161854, 0.837724, 0.545855])
    assert abs(table.nominal.normal @ published) > np.cos(np.radians(1.0))
    assert abs(table.nominal.origin @ published - 528.787) < 2.0                  # mm from the camera


def test_real_groove_depth_against_a_hand_fit(capsys):
    """SICK StripGroove heightmap of a block with a slot (mm). Hand fit (SOURCES.md): top face
    z = 75.06 mm (rms 0.19), groove floor 62.71 mm (rms 0.05): 12.35 mm deep, running along y
    over 0..55 mm."""
    report = _inspect_json(capsys, GROOVE, "--nominal", "plane")
    deepest = max(report["defects"], key=lambda d: d["max_depth_mm"])
    assert abs(deepest["max_depth_mm"] - 12.35) < 0.3
    assert deepest["bbox_max"][1] - deepest["bbox_min"][1] > 45.0


def test_deposition_cell_scan_without_crop_gives_what_the_cropped_scan_gives(capsys):
    """The same scan with its 44 stray returns (about 9 cm below the plate, z = -24.7 mm)
    cropped off by hand and automatic segmentation off: the defaults find the same nominal and
    the same overbuild. (A box cut down to the substrate alone leaves no evidence of the material
    side in this file, which has no normals and no scanner position: see the closing note.)"""
    auto = _inspect_json(capsys, WALLS)
    cropped = _inspect_json(capsys, WALLS, "--crop=-1e4,-1e4,50,1e4,1e4,150")
    assert len(auto["overbuild"]) == len(cropped["overbuild"]) >= 1
    a, c = auto["overbuild"][0], cropped["overbuild"][0]
    assert a["volume_mm3"] == pytest.approx(c["volume_mm3"], rel=0.05)
    assert abs(a["max_height_mm"] - c["max_height_mm"]) < 0.3
    na = np.array(auto["nominal"]["material_side"]["outward_normal"])
    assert na @ np.array(cropped["nominal"]["params"]["normal"]) > np.cos(np.radians(0.5))
    assert auto["defects"] == cropped["defects"] == []
