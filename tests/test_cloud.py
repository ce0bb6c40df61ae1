"""Scan import: every format the issue names, units, and malformed files (one clear error)."""
import numpy as np
import pytest

from RemanuWorkbench.engine import cloud
from RemanuWorkbench.engine.errors import InputFileError

POINTS = np.random.default_rng(1).uniform(-50, 50, (500, 3))


def test_binary_and_ascii_ply_round_trip(tmp_path):
    for binary in (True, False):
        p = tmp_path / f"scan_{binary}.ply"
        cloud.write_ply(p, POINTS, binary=binary)
        got = cloud.read_cloud(p).points
        assert got.shape == POINTS.shape
        assert np.allclose(got, POINTS, atol=1e-4)  # float32 storage


@pytest.mark.parametrize("sep,suffix,header", [(" ", ".xyz", ""), (",", ".csv", "x,y,z\n"),
                                               (";", ".txt", "# exported\nX;Y;Z\n"), ("\t", ".asc", "")])
def test_text_formats(tmp_path, sep, suffix, header):
    p = tmp_path / f"scan{suffix}"
    body = "\n".join(sep.join(f"{v:.6f}" for v in row) + f"{sep}255" for row in POINTS)
    p.write_text(header + body + "\n")
    assert np.allclose(cloud.read_cloud(p).points, POINTS, atol=1e-6)


def test_units_given_and_detected(tmp_path):
    p = tmp_path / "m.xyz"
    np.savetxt(p, POINTS / 1000.0)
    assert np.allclose(cloud.read_cloud(p, units="m").points, POINTS, atol=1e-9)
    detected = cloud.read_cloud(p)
    assert np.allclose(detected.points, POINTS, atol=1e-9) and "metres" in detected.units_note
    assert np.allclose(cloud.read_cloud(p, units="mm").points, POINTS / 1000.0)


def _truncated_ply(tmp_path):
    p = tmp_path / "trunc.ply"
    cloud.write_ply(p, POINTS, binary=True)
    data = p.read_bytes()
    p.write_bytes(data[: len(data) - 100])
    return p


def _file(name, text):
    def make(folder):
        (folder / name).write_text(text)
        return folder / name
    return make


@pytest.mark.parametrize("make,problem", [
    (_file("empty.ply", ""), "empty"),
    (_truncated_ply, "truncated"),
    (_file("text.ply", "hello, this is not a scan\n"), "not a PLY"),
    (_file("nan.xyz", "1 2 3\nnan 2 3\n4 5 6\n"), "non-finite"),
    (_file("words.csv", "a,b,c\nd,e,f\n"), "no line of numbers"),
    (lambda d: d / "missing.ply", "no such file"),
    (_file("scan.docx", "x"), "unknown scan format"),
])
def test_malformed_files_raise_one_line_naming_the_file(tmp_path, make, problem):
    path = make(tmp_path)
    with pytest.raises(InputFileError) as err:
        cloud.read_cloud(path)
    message = str(err.value)
    assert str(path) in message and problem in message and "\n" not in message


def test_statistical_outlier_removal_drops_isolated_points():
    rng = np.random.default_rng(2)
    plane = np.column_stack([rng.uniform(0, 100, (20000, 2)), rng.normal(0, 0.03, 20000)])
    far = np.column_stack([rng.uniform(0, 100, (40, 2)), rng.choice([-8, 8], 40)])
    c = cloud.Cloud(points=np.vstack([plane, far]))
    kept = cloud.remove_statistical_outliers(c).points
    assert np.abs(kept[:, 2]).max() < 1.0
    assert len(kept) > 0.97 * len(plane)


# --- every format, with what it carries ----------------------------------------------------------
NORMALS = POINTS / np.linalg.norm(POINTS, axis=1, keepdims=True)
COLOURS = np.random.default_rng(3).integers(0, 256, (len(POINTS), 3))


def _ply_with_attributes(path, text, byte_order):
    from plyfile import PlyData, PlyElement

    names = ["x", "y", "z", "nx", "ny", "nz"]
    vertex = np.empty(len(POINTS), dtype=[(n, "f8") for n in names] + [(c, "u1") for c in ("red", "green", "blue")])
    for name, column in zip(names, np.hstack([POINTS, NORMALS]).T):
        vertex[name] = column
    for name, column in zip(("red", "green", "blue"), COLOURS.T):
        vertex[name] = column
    PlyData([PlyElement.describe(vertex, "vertex")], text=text, byte_order=byte_order).write(str(path))


@pytest.mark.parametrize("text,byte_order", [(True, "="), (False, "<"), (False, ">")])
def test_ply_ascii_little_and_big_endian_with_normals_and_colours(tmp_path, text, byte_order):
    p = tmp_path / "attributed.ply"
    _ply_with_attributes(p, text, byte_order)
    c = cloud.read_cloud(p)
    assert np.allclose(c.points, POINTS, atol=1e-9)
    assert np.allclose(c.normals, NORMALS, atol=1e-9)
    assert np.allclose(c.colors * 255, COLOURS)


@pytest.mark.parametrize("ascii_data,compressed", [(True, False), (False, False), (False, True)])
def test_pcd_ascii_binary_and_compressed(tmp_path, ascii_data, compressed):
    import open3d as o3d

    p = tmp_path / "scan.pcd"
    pcd = cloud.to_open3d(POINTS, NORMALS)
    pcd.colors = o3d.utility.Vector3dVector(COLOURS / 255.0)
    assert o3d.io.write_point_cloud(str(p), pcd, write_ascii=ascii_data, compressed=compressed)
    c = cloud.read_cloud(p)
    assert np.allclose(c.points, POINTS, atol=1e-4)
    assert np.allclose(c.normals, NORMALS, atol=1e-4)
    assert np.allclose(c.colors * 255, COLOURS, atol=1e-3)


def test_pts_count_and_colours(tmp_path):
    p = tmp_path / "scan.pts"
    rows = np.hstack([POINTS, np.full((len(POINTS), 1), -120), COLOURS])
    p.write_text(f"{len(POINTS)}\n" + "\n".join(" ".join(f"{v:.6f}" for v in r) for r in rows) + "\n")
    c = cloud.read_cloud(p)
    assert np.allclose(c.points, POINTS, atol=1e-6)
    assert np.allclose(c.colors * 255, COLOURS)


def test_text_header_names_the_columns(tmp_path):
    p = tmp_path / "named.csv"
    rows = np.hstack([NORMALS, POINTS[:, [2, 0, 1]]])
    p.write_text("nx,ny,nz,z,x,y\n" + "\n".join(",".join(f"{v:.9f}" for v in r) for r in rows) + "\n")
    c = cloud.read_cloud(p)
    assert np.allclose(c.points, POINTS, atol=1e-6)
    assert np.allclose(c.normals, NORMALS, atol=1e-6)


def _box_mesh():
    import trimesh

    return trimesh.creation.box(extents=(40.0, 30.0, 20.0))


@pytest.mark.parametrize("suffix", [".stl", ".obj", ".ply", ".off"])
def test_meshes_give_vertices_or_surface_samples(tmp_path, suffix):
    box = _box_mesh()
    p = tmp_path / f"part{suffix}"
    box.export(p)
    vertices = cloud.read_cloud(p)
    assert {tuple(v) for v in np.round(vertices.points, 6)} == {tuple(v) for v in np.round(box.vertices, 6)}
    sampled = cloud.read_cloud(p, mesh_sample_points=20000)
    assert len(sampled) == 20000
    # Every sample lies on a face of the box, with that face's outward normal.
    on_face = np.isclose(np.abs(sampled.points), [20.0, 15.0, 10.0], atol=1e-6)
    assert on_face.any(axis=1).all()
    assert np.all(np.einsum("ij,ij->i", sampled.normals, sampled.points) > 0)


def test_ascii_stl_is_read(tmp_path):
    p = tmp_path / "part.stl"
    p.write_bytes(_box_mesh().export(file_type="stl_ascii").encode())
    assert len(cloud.read_mesh(p).faces) == 12


def test_e57_scans_are_read_in_metres(tmp_path):
    import pye57

    p = tmp_path / "scan.e57"
    e57 = pye57.E57(str(p), mode="w")
    e57.write_scan_raw({"cartesianX": POINTS[:, 0] / 1000, "cartesianY": POINTS[:, 1] / 1000,
                        "cartesianZ": POINTS[:, 2] / 1000})
    e57.close()
    assert np.allclose(cloud.read_cloud(p).points, POINTS, atol=1e-6)


def _binary_pcd_truncated(folder):
    import open3d as o3d

    p = folder / "cut.pcd"
    o3d.io.write_point_cloud(str(p), cloud.to_open3d(POINTS), write_ascii=False)
    p.write_bytes(p.read_bytes()[:-400])
    return p


def _truncated_stl(folder):
    p = folder / "cut.stl"
    p.write_bytes(_box_mesh().export(file_type="stl")[:-30])
    return p


def _ascii_ply_truncated(folder):
    p = folder / "cut_ascii.ply"
    cloud.write_ply(p, POINTS, binary=False)
    p.write_text("\n".join(p.read_text().splitlines()[:-50]) + "\n")
    return p


def _ply_nan(folder):
    p = folder / "nan.ply"
    bad = POINTS.copy()
    bad[7, 1] = np.nan
    cloud.write_ply(p, bad)
    return p


@pytest.mark.parametrize("make,problem", [
    (_file("badheader.ply", "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty wobble y\n"
                            "end_header\n1\n2\n"), "bad PLY header line"),
    (_file("noend.ply", "ply\nformat ascii 1.0\nelement vertex 2\n"), "no 'end_header'"),
    (_ascii_ply_truncated, "truncated"),
    (_ply_nan, "non-finite"),
    (_file("empty.pcd", "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                        "WIDTH 0\nHEIGHT 1\nPOINTS 0\nDATA ascii\n"), "no points"),
    (_file("noxyz.pcd", "VERSION 0.7\nFIELDS a b c\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                        "WIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n1 2 3\n"), "no x, y, z"),
    (_file("garbage.pcd", "hello\nworld\n"), "bad PCD header"),
    (_file("short.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                        "WIDTH 3\nHEIGHT 1\nPOINTS 3\nDATA ascii\n1 2 3\n4 5 6\n"), "truncated"),
    (_file("nan.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                      "WIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n1 2 3\nnan 5 6\n"), "non-finite"),
    (_binary_pcd_truncated, "truncated"),
    (_file("short.pts", "5\n1 2 3\n4 5 6\n"), "announces 5 points"),
    (_file("nan.pts", "2\n1 2 3\nnan 5 6\n"), "non-finite"),
    (_file("ragged.xyz", "1 2 3\n4 5\n"), "not a point list"),
    (_file("empty.stl", ""), "empty"),
    (_truncated_stl, "truncated"),
    (_file("cut.stl", "solid part\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n"), "truncated"),
    (_file("badindex.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n"), "mesh"),
    (_file("nofaces.obj", "# nothing\n"), "no faces"),
    (_file("garbage.e57", "this is not an E57 file" * 100), "cannot read E57"),
])
def test_every_reader_rejects_malformed_files_in_one_line(tmp_path, make, problem):
    path = make(tmp_path)
    with pytest.raises(InputFileError) as err:
        cloud.read_cloud(path)
    message = str(err.value)
    assert str(path) in message and problem in message and "\n" not in message


def test_large_binary_ply_is_read_exactly_from_the_mapped_file(tmp_path):
    # (How fast: benches/bench_scale.py, stage "read".)
    big = np.random.default_rng(4).uniform(-100, 100, (2_000_000, 3))
    p = tmp_path / "big.ply"
    cloud.write_ply(p, big)
    got = cloud.read_cloud(p)
    assert got.points.flags.c_contiguous and got.points.dtype == np.float64
    assert np.array_equal(got.points, big.astype(np.float32).astype(np.float64))


# --- clean-up ------------------------------------------------------------------------------------
def test_crop_box_in_its_own_frame():
    from scipy.spatial.transform import Rotation

    from RemanuWorkbench.engine.frames import Frame

    box = Frame.from_rt(Rotation.from_euler("z", 30, degrees=True).as_matrix(), [5.0, -3.0, 0.0])
    c = cloud.Cloud(points=POINTS)
    kept = cloud.crop_box(c, [-20, -10, -50], [20, 10, 50], box_frame=box)
    local = box.inverse().apply(kept.points)
    assert np.all(np.abs(local[:, 0]) <= 20) and np.all(np.abs(local[:, 1]) <= 10)
    expected = np.sum((np.abs(box.inverse().apply(POINTS)[:, :2]) <= [20, 10]).all(axis=1))
    assert len(kept) == expected > 0


def test_radius_outliers_are_dropped():
    rng = np.random.default_rng(5)
    plane = np.column_stack([rng.uniform(0, 50, (20000, 2)), rng.normal(0, 0.02, 20000)])
    spatter = rng.uniform([0, 0, 2], [50, 50, 30], (50, 3))
    kept = cloud.remove_radius_outliers(cloud.Cloud(points=np.vstack([plane, spatter])), 1.0, 5)
    assert np.abs(kept.points[:, 2]).max() < 0.5 and len(kept) > 0.99 * len(plane)


def _sphere(n, radius=30.0, noise=0.0, seed=6):
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return d * (radius + rng.normal(0, noise, (n, 1))) + [100.0, -40.0, 250.0], d


def test_sphere_normals_point_out():
    points, outward = _sphere(100_000, noise=0.02)
    c = cloud.estimate_normals(cloud.Cloud(points=points), orient="outward")
    agreement = np.einsum("ij,ij->i", c.normals, outward)
    assert np.all(agreement > 0) and np.median(agreement) > 0.999


def test_open_patch_normals_face_the_scanner():
    rng = np.random.default_rng(7)
    patch = np.column_stack([rng.uniform(-50, 50, (50000, 2)), 400 + rng.normal(0, 0.02, 50000)])
    c = cloud.estimate_normals(cloud.Cloud(points=patch))  # auto: an open patch -> the scanner side
    assert np.all(c.normals[:, 2] < -0.99)


def test_bilateral_smoothing_removes_noise_and_keeps_a_step():
    rng = np.random.default_rng(8)
    xy = rng.uniform(-30, 30, (150_000, 2))
    true_z = np.where(xy[:, 0] > 0, 1.0, 0.0)       # a 1 mm step along x = 0
    noisy = np.column_stack([xy, true_z + rng.normal(0, 0.05, len(xy))])
    c = cloud.estimate_normals(cloud.Cloud(points=noisy), orient="viewpoint", viewpoint=(0, 0, 1000))
    smooth = cloud.smooth_bilateral(c, radius_mm=1.5, sigma_height_mm=0.1).points
    away = np.abs(xy[:, 0]) > 2.0
    before = np.std(noisy[away, 2] - true_z[away])
    after = np.std(smooth[away, 2] - true_z[away])
    assert after < before / 2.5
    # Near the step the points stay on their own level: no ramp across the edge.
    near = (np.abs(xy[:, 0]) < 0.5) & (np.abs(xy[:, 0]) > 0.1)
    assert np.percentile(np.abs(smooth[near, 2] - true_z[near]), 95) < 0.15
