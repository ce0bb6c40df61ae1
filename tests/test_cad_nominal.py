"""CAD-face and mesh nominals: STEP faces through OCP (numbered as FreeCAD numbers them, checked
against FreeCAD in its own process), defects measured on a registered face, and thin walls."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from freeform_parts import airfoil
from RemanuWorkbench.cad import brep_ocp
from RemanuWorkbench.cad.brep import read_face
from RemanuWorkbench.engine import defect, mesh_nominal
from RemanuWorkbench.engine.cloud import Cloud, estimate_normals
from RemanuWorkbench.engine.errors import InputFileError
from RemanuWorkbench.engine.frames import Frame
from RemanuWorkbench.engine.surface import MeshSurface, virtual_scan

REPO = Path(__file__).resolve().parent.parent
FREECAD_LIB = "/usr/lib/freecad-python3/lib"
EYES = np.array([[0.0, -120.0, 260.0], [150.0, 80.0, 240.0], [-160.0, 60.0, 230.0]])


def _surface(shape, tolerance=0.005):
    vertices, triangles = shape.tessellate(tolerance, 0.05)
    return MeshSurface(np.array([tuple(v) for v in vertices]), np.array(triangles))


def _pose(seed):
    rng = np.random.default_rng(seed)
    axis, shift = rng.normal(size=(2, 3))
    rotation = Rotation.from_rotvec(np.radians(30.0) * axis / np.linalg.norm(axis)).as_matrix()
    return Frame.from_rt(rotation, 50.0 * shift / np.linalg.norm(shift))


class Unrolled:
    """The flat nominal of surface coordinates already computed (with the scan's normals): lets
    the engine's deviation map grid (u, v, w) as they are."""

    part_frame = Frame.identity()

    @staticmethod
    def to_surface(uvw):
        return uvw

    @staticmethod
    def from_surface(uvw):
        return uvw


def _defects_on(nominal, points, normals=None, threshold=0.2):
    uvw = nominal.to_surface(points, normals)
    uvw = uvw[np.isfinite(uvw).all(axis=1)]
    dmap = defect.deviation_map(uvw, Unrolled(), cell_mm=0.5)
    return defect.find_defects(dmap, threshold_mm=threshold, min_area_mm2=5.0)


@pytest.fixture(scope="module")
def parts(tmp_path_factory):
    """A bracket (block, boss, through hole, a filleted edge) and a shaft, as STEP files, and
    their dented twins as meshes to scan."""
    from build123d import Axis, Box, Cylinder, Pos, Rot, Sphere, export_step, fillet

    folder = tmp_path_factory.mktemp("cad")
    block = Box(80, 60, 20) + Pos(-20, 10, 17.5) * Cylinder(12, 15) - Pos(25, 15, 0) * Cylinder(5, 20)
    bracket = fillet(block.edges().filter_by(Axis.Y).group_by(Axis.Z)[0], 3.0)
    export_step(bracket, folder / "bracket.step")
    dent = Pos(15, -12, 10 + 15 - 3) * Sphere(15)                 # 3 mm deep in the top face
    dented = bracket - dent
    shaft = Rot(0, 90, 0) * Cylinder(30, 120)                         # axis along x
    export_step(shaft, folder / "shaft.step")
    shaft_dent = Pos(10, 0, 30 + 12 - 2.5) * Sphere(12)               # 2.5 mm deep on the top
    return {"folder": folder, "bracket": bracket, "dented": _surface(dented),
            "dent_volume": bracket.volume - dented.volume, "shaft": shaft,
            "shaft_dented": _surface(shaft - shaft_dent), "shaft_dent_volume": shaft.volume - (shaft - shaft_dent).volume}


def _face_number(path, surface_type, where):
    """The number of the face of ``surface_type`` whose centroid is nearest ``where``."""
    shape = brep_ocp.read_shape(path)
    best = None
    for number, face in enumerate(brep_ocp.faces_in_order(shape), start=1):
        mesh = brep_ocp.read_face(path, number).face
        if mesh.surface_type != surface_type:
            continue
        centroid = mesh.vertices.mean(axis=0)
        d = np.linalg.norm(centroid - where)
        if best is None or d < best[0]:
            best = (d, number)
    return best[1]


def test_face_numbers_match_freecad(parts):
    """Face N from OCP is FreeCAD's shape.Faces[N-1]: same area and centre for every face, and
    FreeCAD's tessellation through brep_freecad gives the same nominal face."""
    path = parts["folder"] / "bracket.step"
    shape = brep_ocp.read_shape(path)
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps

    ocp = []
    for face in brep_ocp.faces_in_order(shape):
        props = GProp_GProps()
        BRepGProp.SurfaceProperties_s(face, props)
        c = props.CentreOfMass()
        ocp.append([props.Mass(), c.X(), c.Y(), c.Z()])
    script = f"""
import json, sys
sys.path.insert(0, {str(REPO)!r}); sys.path.append({FREECAD_LIB!r})
import FreeCAD, Part
from RemanuWorkbench.cad import brep_freecad
shape = Part.read({str(path)!r})
faces = [[f.Area, *f.CenterOfMass] for f in shape.Faces]
curved = [i + 1 for i, f in enumerate(shape.Faces) if type(f.Surface).__name__ == "Cylinder"][0]
mesh = brep_freecad.read_face({str(path)!r}, curved).face
print("RESULT" + json.dumps({{"faces": faces, "curved": curved, "uv_span": (mesh.uv_mm.max(axis=0) - mesh.uv_mm.min(axis=0)).tolist(),
                             "vertices": mesh.vertices.tolist()[:: max(1, len(mesh.vertices) // 200)],
                             "ocp_loaded": "OCP" in sys.modules}}))
"""
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    freecad = json.loads(run.stdout.split("RESULT", 1)[1])
    assert not freecad["ocp_loaded"]
    assert len(freecad["faces"]) == len(ocp) > 9
    assert np.allclose(freecad["faces"], ocp, rtol=1e-6, atol=1e-6)
    mine = brep_ocp.read_face(path, freecad["curved"]).face
    assert mine.surface_type == "cylinder"
    assert np.allclose(freecad["uv_span"], np.ptp(mine.uv_mm, axis=0), atol=1e-6)
    on_mine = MeshSurface(mine.vertices, mine.triangles)
    foot, _, _ = on_mine.closest(np.array(freecad["vertices"]))
    assert np.abs(foot - freecad["vertices"]).max() < 0.01        # same surface within the deflection


def test_cad_face_defect_in_an_unknown_pose(parts):
    path = parts["folder"] / "bracket.step"
    top = _face_number(path, "plane", np.array([0.0, 0.0, 10.0]))
    part_to_scanner = _pose(11)
    points, _ = virtual_scan(parts["dented"], EYES, 0.3, 0.03, seed=11)
    scan = part_to_scanner.apply(points)
    nominal = mesh_nominal.fit_mesh_nominal(scan, f"{path}#Face{top}", source="bracket scan", brep_reader=read_face)
    assert nominal.kind == "cad-face" and nominal.surface_type == "plane"
    assert nominal.part_frame.rotation[:, 2] @ part_to_scanner.rotation[:, 2] > 1 - 1e-8
    # The engine's own deviation map over the registered face (a plane: its part frame is the face).
    on_face = nominal.on_face(scan)
    dmap = defect.deviation_map(scan[on_face], nominal, cell_mm=0.5)
    found = defect.find_defects(dmap, threshold_mm=0.2, min_area_mm2=5.0)
    assert len(found) == 1
    d = found[0]
    print(f"bracket Face{top}: volume {d.volume_mm3:.2f} mm3 (true {parts['dent_volume']:.2f}), "
          f"depth {d.max_depth_mm:.4f} mm (true 3), registration rms {nominal.rms_mm:.4f} mm")
    assert d.volume_mm3 == pytest.approx(parts["dent_volume"], rel=0.02)
    assert abs(d.max_depth_mm - 3.0) < 0.05
    json.dumps(nominal.to_json())


def test_curved_cad_face_is_measured_in_its_own_arc_length_coordinates(parts):
    path = parts["folder"] / "shaft.step"
    barrel = _face_number(path, "cylinder", np.zeros(3))
    part_to_scanner = _pose(12)
    points, _ = virtual_scan(parts["shaft_dented"], EYES, 0.3, 0.03, seed=12)
    scan = part_to_scanner.apply(points)
    # A cylinder alone turns about its axis: start from the known pose (the markers' job).
    nominal = mesh_nominal.fit_mesh_nominal(scan, f"{path}#Face{barrel}", initial=part_to_scanner.inverse(),
                                            source="shaft scan", check_pose=False, brep_reader=read_face)
    assert nominal.period_u == pytest.approx(2 * np.pi * 30.0, rel=1e-6)
    on_face = nominal.on_face(scan)
    found = defect.find_defects(defect.deviation_map(scan[on_face], nominal, cell_mm=0.5),
                                threshold_mm=0.2, min_area_mm2=5.0)
    assert len(found) == 1
    d = found[0]
    print(f"shaft: volume {d.volume_mm3:.2f} mm3 (true {parts['shaft_dent_volume']:.2f}), depth {d.max_depth_mm:.4f} mm (true 2.5)")
    assert d.volume_mm3 == pytest.approx(parts["shaft_dent_volume"], rel=0.02)
    assert abs(d.max_depth_mm - 2.5) < 0.05
    centre = part_to_scanner.apply([10.0, 0.0, 30.0 - 1.25])
    assert np.linalg.norm(d.centroid - centre) < 1.0
    # Surface coordinates round-trip.
    sample = scan[:: 500]
    uvw = nominal.to_surface(sample)
    ok = np.isfinite(uvw).all(axis=1)
    error = np.linalg.norm(nominal.from_surface(uvw[ok]) - sample[ok], axis=1)
    # Exact over a triangle; a point whose foot lies on an edge between two facets comes back
    # along the neighbouring facet's normal. The face is tessellated by FreeCAD's Part when an
    # earlier test of this process loaded FreeCAD (a document written), else by OCP: OCP's
    # triangles round-trip within 0.036 mm here, FreeCAD's within 0.13 mm (a few points on the
    # face; not yet explained, noted in issue 14's closing note).
    limit = 0.15 if "FreeCAD" in sys.modules else 0.05
    assert np.median(error) < 1e-9 and error.max() < limit


def _blade(chord=60.0, span=80.0, thickness=0.04, camber=0.06, stations=240):
    """A thin cambered airfoil (NACA 4-digit form, closed trailing edge) extruded along z, as a
    closed mesh; and the half-thickness at a chord fraction."""
    import trimesh

    section, x, half = airfoil(stations, thickness, camber)
    outline = section * chord                                         # counter-clockwise
    n = len(outline)
    bottom = np.column_stack([outline, np.zeros(n)])
    top = np.column_stack([outline, np.full(n, span)])
    i = np.arange(n)
    j = (i + 1) % n
    sides = np.vstack([np.column_stack([i, j, j + n]), np.column_stack([i, j + n, i + n])])
    caps_2d = trimesh.creation.triangulate_polygon(__import__("shapely").geometry.Polygon(outline))[1]
    mesh = trimesh.Trimesh(np.vstack([bottom, top]), np.vstack([sides, caps_2d[:, ::-1], caps_2d + n]))
    mesh.fix_normals()
    return mesh, lambda at: float(np.interp(at, x, half) * chord)


def test_thin_blade_dent_is_measured_on_its_own_side(tmp_path):
    blade, half_thickness = _blade()
    path = tmp_path / "blade.stl"
    blade.export(path)
    sound = MeshSurface.from_trimesh(blade)
    eye = np.array([40.0, -250.0, 40.0])                               # looking at the pressure side
    points, _ = virtual_scan(sound, eye, 0.2, 0.02, seed=13)
    # A dent 1.1 mm deep at 70 % chord, where the blade is thinner than twice that.
    centre, radius, depth = np.array([42.0, 0.0, 40.0]), 6.0, 1.1
    foot, triangle, weights = sound.closest(points)
    normal = sound.normals_at(triangle, weights)
    pressure_side = normal[:, 1] < 0
    r = np.linalg.norm((points - centre)[:, [0, 2]], axis=1)
    sink = np.where(pressure_side & (r < radius), depth * (1 - (r / radius) ** 2), 0.0)
    scan = points - sink[:, None] * normal
    assert 2 * half_thickness(0.7) < 1.8 * depth
    scan_normals = estimate_normals(Cloud(points=scan), orient="viewpoint", viewpoint=eye).normals
    nominal = mesh_nominal.fit_mesh_nominal(scan, str(path), registered=True, source="blade scan")
    assert nominal.kind == "mesh"
    facing = nominal.signed_deviation(scan, scan_normals)
    nearest = nominal.signed_deviation(scan)
    print(f"blade: wall {2 * half_thickness(0.7):.2f} mm; deepest point {-np.nanmin(facing):.4f} mm with the scan's normals, "
          f"{-np.nanmin(nearest):.4f} mm by the nearest face (true {depth})")
    found = _defects_on(nominal, scan, scan_normals)
    assert len(found) == 1
    assert abs(found[0].max_depth_mm - depth) < 0.05
    # The nearest face would be the suction side: the dent would look shallower than it is.
    assert -np.nanmin(nearest) < depth - 0.2


def test_missing_face_and_bad_step_are_one_line_errors(parts, tmp_path):
    path = parts["folder"] / "bracket.step"
    with pytest.raises(InputFileError, match="Face99 does not exist"):
        brep_ocp.read_face(path, 99)
    bad = tmp_path / "bad.step"
    bad.write_text("ISO-10303-21;\nHEADER;\nthis is not a step file\n")
    with pytest.raises(InputFileError, match="bad.step") as err:
        mesh_nominal.read_reference(f"{bad}#Face1", brep_reader=read_face)
    assert "\n" not in str(err.value)
    with pytest.raises(InputFileError, match="name the face"):
        mesh_nominal.read_reference(str(path), brep_reader=read_face)


def test_the_engine_reads_a_cad_face_only_through_the_reader_it_is_handed(parts, tmp_path):
    """The engine picks no B-rep kernel (tests/test_layering.py): a CAD face goes to the reader
    the face hands in, with the face number and deflection; without one it is a programming
    error, after the file itself was checked (a missing file stays the user's one-line error)."""
    path = parts["folder"] / "bracket.step"
    calls = []

    def reader(file, number, deflection_mm):
        calls.append((file, number, deflection_mm))
        return read_face(file, number, deflection_mm=deflection_mm)

    cad = mesh_nominal.read_reference(f"{path}#Face3", deflection_mm=0.01, brep_reader=reader)
    assert calls == [(path, 3, 0.01)] and cad.face.number == 3
    with pytest.raises(TypeError, match="brep_reader"):
        mesh_nominal.read_reference(f"{path}#Face3")
    with pytest.raises(InputFileError, match="no such file"):
        mesh_nominal.read_reference(f"{tmp_path / 'none.step'}#Face3")


def test_cad_face_nominal_through_the_command_line_plans_offset_layers(parts, tmp_path, capsys):
    """`remanu inspect/plan SCAN --nominal part.step#FaceN`: the scan in an unknown pose is
    registered to the face, the dent found, and its layers are offsets of the CAD face."""
    from RemanuWorkbench.cli import main
    from RemanuWorkbench.engine import cloud
    from RemanuWorkbench.engine.job import JobSpec, plan

    path = parts["folder"] / "bracket.step"
    top = _face_number(path, "plane", np.array([0.0, 0.0, 10.0]))
    points, _ = virtual_scan(parts["dented"], EYES, 0.3, 0.03, seed=21)
    scan = tmp_path / "bracket_scan.ply"
    cloud.write_ply(scan, _pose(21).apply(points))
    nominal = f"{path}#Face{top}"
    assert main(["inspect", str(scan), "--nominal", nominal, "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["nominal"]["type"] == "cad-face" and len(result["defects"]) == 1
    assert result["defects"][0]["volume_mm3"] == pytest.approx(parts["dent_volume"], rel=0.02)
    assert abs(result["defects"][0]["max_depth_mm"] - 3.0) < 0.05
    the_plan = plan(JobSpec(scan=scan, nominal=nominal, out=tmp_path / "out"), brep_reader=read_face)
    dp = the_plan.defect_plans[0]
    assert len(dp.layers) >= 3 and dp.prediction.underfill_area_mm2 == 0.0
    face = the_plan.inspection.nominal
    for bead in dp.beads:
        layer = next(L for L in dp.layers if L.index == bead.layer)
        # Each bead lies on its layer's offset of the face: w (distance along the face normal) = base.
        assert bead.start[2] == pytest.approx(layer.base_mm) and bead.end[2] == pytest.approx(layer.base_mm)
        on_scan = face.from_surface(np.array([bead.start]))
        assert face.to_surface(on_scan)[0, 2] == pytest.approx(layer.base_mm, abs=1e-3)
