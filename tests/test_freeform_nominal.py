"""Closed free-form mesh nominals (a turbine blade: no single (u, v) chart holds it), each defect
measured in a local chart of its own; the fit guard that refuses a nominal which does not explain
the scan (plane on a shaft, cylinder on a plate, plane on a blade); overbuild reported, not
planned. Truth: the generated parts' exact geometry (tests/freeform_parts.py, sample.py)."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from freeform_parts import dented_scan, turbine_blade
from RemanuWorkbench import cli
from RemanuWorkbench.engine import defect, job, nominal, sample
from RemanuWorkbench.engine.cloud import write_ply
from RemanuWorkbench.engine.errors import RemanuError

EYES = [[-40.0, -250.0, 60.0], [-220.0, -90.0, 70.0], [60.0, 240.0, 150.0]]   # pressure side, leading edge, suction side
DENT_AT = [20.0, -10.0, 60.0]       # mid-span, on the pressure side
DENT_DEPTH = 0.5


@pytest.fixture(scope="module")
def blade(tmp_path_factory):
    """The blade mesh (STL), a dented scan of it and the same scan undented, in another pose."""
    folder = tmp_path_factory.mktemp("blade")
    mesh = turbine_blade()
    mesh.export(folder / "blade.stl")
    dented, pose, volume, centre = dented_scan(mesh, DENT_AT, depth=DENT_DEPTH, eyes=EYES)
    sound, *_ = dented_scan(mesh, DENT_AT, depth=0.0, eyes=EYES)
    write_ply(folder / "dented.ply", dented)
    write_ply(folder / "sound.ply", sound)
    return {"folder": folder, "mesh": mesh, "pose": pose, "volume": volume, "centre": centre}


def _inspect(path, kind):
    return job.inspect(job.JobSpec.from_options(scan=path, nominal=str(kind)))


def test_blade_is_a_closed_free_form_nominal_of_200k_triangles(blade):
    mesh = blade["mesh"]
    assert mesh.is_watertight and len(mesh.faces) >= 100_000


def test_dent_on_a_closed_blade_is_found_in_its_own_chart(blade):
    folder = blade["folder"]
    ins = _inspect(folder / "dented.ply", folder / "blade.stl")
    assert ins.nominal.atlas, "the scan covers both flanks and the leading edge: no single chart"
    assert isinstance(ins.deviation, defect.AtlasMap)
    # The scan was put on the blade in its true pose (to a few µm at every vertex).
    error = np.linalg.norm(ins.nominal.registration.nominal_to_scan.apply(blade["mesh"].vertices)
                           - blade["pose"].apply(blade["mesh"].vertices), axis=1)
    assert error.max() < 0.01
    assert len(ins.defects) == 1
    (d,) = ins.defects
    print(f"blade dent: depth {d.max_depth_mm:.4f} mm (true {DENT_DEPTH}), volume {d.volume_mm3:.2f} mm3 "
          f"(true {blade['volume']:.2f}), {ins.timings}")
    assert abs(d.max_depth_mm - DENT_DEPTH) < 0.05
    assert d.volume_mm3 == pytest.approx(blade["volume"], rel=0.10)
    assert np.linalg.norm(d.centroid - blade["centre"]) < 1.0
    assert d.chart is not None and ins.map_of(d) is d.chart
    # The chart's frame: Z along the blade's outward normal at the dent, origin on the blade.
    assert ins.fit.warning is None
    assert len(ins.to_json()["defects"][0]["frame"]) == 4


def test_undented_blade_has_no_phantom(blade):
    folder = blade["folder"]
    ins = _inspect(folder / "sound.ply", folder / "blade.stl")
    assert ins.defects == [] and ins.overbuild == []
    assert ins.fit.warning is None and ins.fit.explained_share > 0.95


def test_blade_repair_is_planned_and_written_from_the_command_line(blade, tmp_path, capsys):
    folder = blade["folder"]
    out = tmp_path / "out"
    status = cli.main(["plan", str(folder / "dented.ply"), "--nominal", str(folder / "blade.stl"),
                       "--out", str(out)])
    assert status == 0, capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["safe"] and (out / "REPAIR.src").is_file()
    assert summary["prediction"]["underfill_area_mm2"] == 0
    # Every bead lies on the blade's pressure side over the dent (scan frame), not in the air.
    starts = np.array([b["start"] for layer in summary["layers"] for b in layer["beads"]])
    assert np.linalg.norm(starts - blade["centre"], axis=1).max() < 20.0


def test_plane_forced_on_a_blade_is_refused(blade, tmp_path, capsys):
    folder = blade["folder"]
    ins = _inspect(folder / "sound.ply", "plane")
    assert ins.fit.warning and "plane" in ins.fit.warning
    assert cli.main(["plan", str(folder / "sound.ply"), "--nominal", "plane", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "explains only" in err[0]
    assert not (tmp_path / "o").exists()


# --------------------------------------------------------------------------- the fit guard on primitives

R = 40.0
BAND = sample.WearBand(centre_deg=0.0, centre_z=-40.0, arc_deg=120.0, length=30.0, depth=0.8)


def _band_volume(radius, band):
    """∫∫ (R·d − d²/2) dθ dz of the band's depth profile (see test_defect_curved)."""
    arc, ramp = math.radians(band.arc_deg), band.ramp / radius
    around1, around2 = arc - ramp, arc - 1.25 * ramp
    axial1, axial2 = band.length - band.ramp, band.length - 1.25 * band.ramp
    return radius * band.depth * around1 * axial1 - band.depth ** 2 / 2 * around2 * axial2


@pytest.fixture(scope="module")
def shaft(tmp_path_factory):
    points = sample.scan_shaft(R, 200.0, (BAND,), views_deg=(0.0,), n_points=200_000, noise_mm=0.03,
                               rng=np.random.default_rng(5))
    path = tmp_path_factory.mktemp("shaft") / "shaft.ply"
    write_ply(path, points)
    return path


def test_defaults_on_a_worn_shaft_find_the_cylinder_and_the_wear(shaft):
    ins = job.inspect(job.JobSpec.from_options(scan=shaft))
    assert ins.nominal.kind == "cylinder"
    assert abs(ins.nominal.radius_mm - R) < 0.05
    assert len(ins.defects) == 1
    assert ins.defects[0].volume_mm3 == pytest.approx(_band_volume(R, BAND), rel=0.05)
    assert ins.fit.warning is None and ins.fit.explained_share > 0.6


def test_plane_forced_on_a_shaft_warns_and_plan_refuses(shaft, tmp_path, capsys):
    assert cli.main(["inspect", str(shaft), "--nominal", "plane", "--json"]) == 0
    captured = capsys.readouterr()
    report = json.loads(captured.out)
    assert "warning" in report["nominal"] and report["nominal"]["fit"]["explained_share"] < 0.5
    assert "warning" in captured.err
    assert cli.main(["plan", str(shaft), "--nominal", "plane", "--out", str(tmp_path / "o")]) == 2
    assert not (tmp_path / "o").exists()


def test_cylinder_forced_on_a_plate_is_refused(tmp_path, capsys):
    """A cylinder on a flat plate: either no cylinder fits (one line, exit 2) or the one that
    fits must not explain less of the plate than the plane, else plan refuses it: never a plan."""
    rng = np.random.default_rng(2)
    xy = rng.uniform([-100, -60], [100, 60], (150_000, 2))
    path = tmp_path / "plate.ply"
    write_ply(path, np.column_stack([xy, rng.normal(0.0, 0.03, len(xy))]))
    assert cli.main(["plan", str(path), "--nominal", "cylinder", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "plate.ply" in err[0] and ("cylinder" in err[0])
    assert not (tmp_path / "o").exists()
    assert _inspect(path, "plane").fit.warning is None


def test_scan_noise_is_measured_without_a_nominal():
    rng = np.random.default_rng(4)
    xy = rng.uniform(-50, 50, (100_000, 2))
    for sigma in (0.01, 0.05):
        points = np.column_stack([xy, 0.001 * xy[:, 0] ** 2 + rng.normal(0.0, sigma, len(xy))])
        # A local plane through 16 neighbours takes a share of the noise (3 of 16 degrees of freedom).
        assert nominal.scan_noise_mm(points) == pytest.approx(sigma * math.sqrt(13 / 16), rel=0.15)


# --------------------------------------------------------------------------- overbuild

def test_spatter_above_the_plate_is_overbuild_not_a_defect(tmp_path):
    """A plate with a groove and a bump 1.2 mm high (a spatter ball, a cap of radius 4 mm):
    the bump is reported as overbuild with its height and volume, and never planned."""
    rng = np.random.default_rng(8)
    xy = rng.uniform([-80, -50], [80, 50], (300_000, 2))
    z = rng.normal(0.0, 0.02, len(xy))
    groove = (np.abs(xy[:, 0] + 30) < 15) & (np.abs(xy[:, 1]) < 8)
    z[groove] -= 1.5
    r = np.linalg.norm(xy - [40.0, 10.0], axis=1)
    height, radius = 1.2, 4.0
    z += np.where(r < radius, height * (1 - (r / radius) ** 2), 0.0)
    path = tmp_path / "plate.ply"
    write_ply(path, np.column_stack([xy, z]))
    ins = _inspect(path, "plane")
    assert len(ins.defects) == 1 and len(ins.overbuild) == 1
    (bump,) = ins.overbuild
    assert abs(bump.max_depth_mm - height) < 0.05
    assert bump.volume_mm3 == pytest.approx(math.pi * height * radius ** 2 / 2, rel=0.10)
    assert bump.centroid[2] > 0 and np.linalg.norm(bump.centroid[:2] - [40.0, 10.0]) < 0.5
    report = ins.to_json()["overbuild"][0]
    assert set(report) == {"id", "volume_mm3", "max_height_mm", "area_mm2", "centroid", "bbox_min", "bbox_max"}
    assert report["bbox_max"][2] >= height - 0.05


# --------------------------------------------------------------------------- a real blade (tests/data)

REAL_BLADE = Path(__file__).parent / "data" / "meshes" / "turbine_blade_100k.ply"
FLANK = np.array([5.28, -0.55, 139.45])         # a point on its pressure flank, found flat within 4 mm
FLANK_NORMAL = np.array([-0.48, -0.88, 0.03])


@pytest.mark.parametrize("depth", [0.5, 0.0])
def test_dent_on_a_real_scanned_turbine_blade(tmp_path, depth):
    """The real laser-scanned blade (closed, 100 k triangles, mm; SOURCES.md) as the nominal,
    a scan of part of it (three views) with a 0.5 mm dent 3 mm across pressed into its flank,
    in another pose. Truth: the dent's paraboloid volume π·h·r²/2 and depth; none when undented."""
    from RemanuWorkbench.engine.cloud import read_mesh

    mesh = read_mesh(REAL_BLADE)
    assert mesh.is_watertight and len(mesh.faces) >= 100_000
    eyes = [FLANK + 150 * FLANK_NORMAL, FLANK - 150 * FLANK_NORMAL + [0, 0, 30], mesh.bounds.mean(axis=0) + [150, -60, 10]]
    scan, pose, volume, centre = dented_scan(mesh, FLANK + 2 * FLANK_NORMAL, radius=3.0, depth=depth, eyes=eyes,
                                             spacing=0.1, noise=0.01)
    write_ply(tmp_path / "scan.ply", scan)
    ins = _inspect(tmp_path / "scan.ply", REAL_BLADE)
    assert ins.nominal.atlas
    error = np.linalg.norm(ins.nominal.registration.nominal_to_scan.apply(mesh.vertices) - pose.apply(mesh.vertices), axis=1)
    assert error.max() < 0.01
    if depth == 0:
        assert ins.defects == [] and ins.overbuild == []
        return
    assert len(ins.defects) == 1
    (d,) = ins.defects
    print(f"real blade dent: depth {d.max_depth_mm:.4f} mm (true {depth}), volume {d.volume_mm3:.3f} mm3 "
          f"(true {volume:.3f}), {ins.timings}")
    assert abs(d.max_depth_mm - depth) < 0.05
    assert d.volume_mm3 == pytest.approx(volume, rel=0.10)
    assert np.linalg.norm(d.centroid - centre) < 0.5
