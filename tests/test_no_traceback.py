"""No input of any kind ends in a Python traceback (INTERFACE.md): a corrupted scan is exit 2 with
one line naming the file; an internal failure is exit 1 with one line naming the stage and the
input (``--debug``: the traceback); KeyboardInterrupt is 130.

The fuzz test writes several hundred damaged variants of real scans (tests/data, ../shared/data,
subsampled to a few thousand points) and of small files in every supported format, and runs
``remanu inspect`` on each in this process. The seeds are fixed, so a failure reproduces.
"""
import zlib
from pathlib import Path

import numpy as np
import pytest

from RemanuWorkbench.cli import main
from RemanuWorkbench.engine import calibration, cloud, nominal
from RemanuWorkbench.engine.errors import DegenerateInputError, InternalError, RemanuError, stage_error

DATA = Path(__file__).resolve().parent / "data"
SCAN_SUFFIXES = {".ply", ".pcd", ".xyz", ".asc", ".csv", ".txt", ".pts", ".stl", ".obj", ".off", ".e57"}
SUBSAMPLE = 2000           # points kept of a real scan before its variants are written
RAW_BYTES = 256 * 1024     # real files up to this size are also damaged as they are


def run(capsys, *args):
    """(exit status, stdout, stderr) of ``remanu args`` run in this process."""
    status = main([str(a) for a in args])
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def plate(n=1500, seed=0):
    """(n, 3) points of an 80 x 60 mm plate (mm) with a 3 mm deep round pit: a scan inspect accepts."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform([-40, -30], [40, 30], (n, 2))
    z = -np.clip(3 - np.hypot(xy[:, 0] - 5, xy[:, 1]) / 4, 0, None) + rng.normal(0, 0.02, n)
    return np.column_stack([xy, z])


def plate_mesh():
    """The plate as a trimesh grid of 30 x 20 vertices."""
    import trimesh

    gx, gy = np.meshgrid(np.linspace(-40, 40, 30), np.linspace(-30, 30, 20))
    gz = -np.clip(3 - np.hypot(gx - 5, gy) / 4, 0, None)
    index = np.arange(gx.size).reshape(gx.shape)
    a, b, c, d = index[:-1, :-1].ravel(), index[:-1, 1:].ravel(), index[1:, :-1].ravel(), index[1:, 1:].ravel()
    faces = np.vstack([np.column_stack([a, b, d]), np.column_stack([a, d, c])])
    return trimesh.Trimesh(np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()]), faces, process=False)


def write_formats(folder: Path, points: np.ndarray, stem: str, mesh=None) -> list[Path]:
    """``points`` written as PLY (binary little / big endian, ascii), PCD (ascii, binary,
    binary_compressed), XYZ, CSV with a header, TXT (;), ASC (tab), PTS and E57 (when pye57 is
    installed); ``mesh`` as STL (binary, ascii), OBJ, OFF and PLY with faces."""
    import open3d as o3d

    paths = []

    def path(name):
        paths.append(folder / f"{stem}{name}")
        return paths[-1]

    cloud.write_ply(path("_le.ply"), points)
    cloud.write_ply(path("_be.ply"), points, byte_order=">")
    cloud.write_ply(path("_ascii.ply"), points, binary=False)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    for kind, options in (("ascii", {"write_ascii": True}), ("binary", {}), ("compressed", {"compressed": True})):
        o3d.io.write_point_cloud(str(path(f"_{kind}.pcd")), pcd, **options)
    np.savetxt(path(".xyz"), points, fmt="%.4f")
    np.savetxt(path(".csv"), points, fmt="%.4f", delimiter=",", header="x,y,z", comments="")
    np.savetxt(path(".txt"), points, fmt="%.4f", delimiter=";", header="exported", comments="# ")
    np.savetxt(path(".asc"), points, fmt="%.4f", delimiter="\t")
    rows = "\n".join(f"{x:.4f} {y:.4f} {z:.4f} 0 10 20 30" for x, y, z in points)
    path(".pts").write_text(f"{len(points)}\n{rows}\n")
    try:
        import pye57
    except ImportError:
        pass
    else:
        e57 = pye57.E57(str(path(".e57")), mode="w")
        e57.write_scan_raw({"cartesian" + axis: points[:, i] / 1000.0 for i, axis in enumerate("XYZ")})
        e57.close()
    if mesh is not None:
        path("_bin.stl").write_bytes(mesh.export(file_type="stl"))
        path("_ascii.stl").write_text(mesh.export(file_type="stl_ascii"))
        path(".obj").write_text(mesh.export(file_type="obj"))
        path(".off").write_text(mesh.export(file_type="off"))
        path("_mesh.ply").write_bytes(mesh.export(file_type="ply"))
    return paths


def header_end(data: bytes) -> int:
    """Where a file's header ends (PLY end_header, PCD DATA line), else its first 200 bytes."""
    for mark in (b"end_header\n", b"end_header\r\n", b"\nDATA "):
        at = data.find(mark)
        if at >= 0:
            return data.find(b"\n", at + 1) + 1
    return min(len(data), 200)


def damaged(data: bytes, rng) -> list[tuple[str, bytes]]:
    """Variants of a file's bytes: cut in its header and at two random offsets, 1-16 random bytes
    overwritten (in the header, anywhere, and four bytes of one number in the body: a float
    exponent gone wild), a header line replaced by garbage, deleted, or with its numbers changed."""
    end = header_end(data)
    out = [(f"cut{at}", data[:at]) for at in (int(rng.integers(1, max(2, end))),
                                            *(int(a) for a in rng.integers(end, max(end + 1, len(data)), 2)))]
    for where, (lo, hi) in (("head", (0, end)), ("any", (0, len(data))), ("body", (end, len(data)))):
        b = bytearray(data)
        k = 4 if where == "body" else int(rng.integers(1, 17))
        start = int(rng.integers(lo, max(lo + 1, hi - k)))
        spots = range(start, min(start + k, len(b))) if where == "body" else rng.integers(lo, max(lo + 1, hi), k)
        for at in spots:
            b[at] = int(rng.integers(0, 256))
        out.append((f"flip{where}", bytes(b)))
    lines = data[:end].split(b"\n")
    for op in ("garbage", "delete", "numbers"):
        changed = list(lines)
        i = int(rng.integers(0, max(1, len(lines) - 1)))
        if op == "garbage":
            changed[i] = bytes(rng.integers(32, 127, int(rng.integers(1, 30))).astype(np.uint8))
        elif op == "delete":
            del changed[i]
        else:
            changed[i] = changed[i].translate(bytes.maketrans(b"0123456789", b"7390264815"))
        out.append((f"line{op}", b"\n".join(changed) + data[end:]))
    return out


def degenerate_files(folder: Path) -> list[Path]:
    """Well-formed files that are no scan: a point, coincident points, a line, too few points,
    NaN / infinite / absurd coordinates; and garbage, blank and empty files of every extension."""
    p = plate(300, seed=3)
    t = np.linspace(0, 1, 400)[:, None]
    paths = []
    for name, points in (("single", p[:1]), ("coincident", np.repeat(p[:1], 500, axis=0)), ("line", t * [10, 20, 5]),
                         ("few", p[:20]), ("nan", np.where(np.arange(300)[:, None] == 7, np.nan, p)),
                         ("inf", np.where(np.arange(300)[:, None] == 9, np.inf, p)),
                         ("absurd", np.where(np.arange(300)[:, None] == 11, 3e30, p))):
        for suffix in (".ply", ".xyz"):
            paths.append(folder / f"{name}{suffix}")
            if suffix == ".ply":
                cloud.write_ply(paths[-1], points)
            else:
                np.savetxt(paths[-1], points)
    rng = np.random.default_rng(11)
    for suffix in sorted(SCAN_SUFFIXES):
        for name, data in (("garbage", rng.integers(0, 256, int(rng.integers(10, 5000))).astype(np.uint8).tobytes()),
                           ("blank", b"  \n\n \t\n"), ("empty", b"")):
            paths.append(folder / f"{name}{suffix}")
            paths[-1].write_bytes(data)
    return paths


def real_scans(shared_data: Path) -> list[Path]:
    """The real scans and meshes of tests/data and ../shared/data/scans (not the licence texts, nor
    the KRL corpus's verdict table)."""
    return sorted(p for folder in (DATA, shared_data / "scans") if folder.is_dir()
                  for p in folder.rglob("*") if p.suffix.lower() in SCAN_SUFFIXES
                  and not {"licenses", "krl"} & set(p.relative_to(folder).parts))


@pytest.fixture(scope="module")
def corpus(tmp_path_factory, shared_data):
    """[(path, must_pass)]: every file the fuzz test inspects; ``must_pass`` for the undamaged
    seeds written here (they must inspect with exit 0)."""
    folder = tmp_path_factory.mktemp("fuzz")
    seeds = write_formats(folder, plate(), "plate", mesh=plate_mesh())
    corpus = [(p, True) for p in seeds]
    for real in real_scans(shared_data):
        points = cloud.read_cloud(real).points
        keep = np.random.default_rng(0).choice(len(points), min(SUBSAMPLE, len(points)), replace=False)
        stem = f"{real.parent.name}_{real.stem}"
        small = [folder / f"{stem}_le.ply", folder / f"{stem}_ascii.ply"]
        cloud.write_ply(small[0], points[keep])
        cloud.write_ply(small[1], points[keep], binary=False)
        if real.suffix.lower() in (".xyz", ".pcd"):  # also in its own format
            small += [p for p in write_formats(folder, points[keep], stem) if p.suffix == real.suffix.lower()]
        seeds += small
        corpus += [(p, False) for p in small]
        if real.stat().st_size <= RAW_BYTES:
            seeds.append(real)
        else:  # cut in its header and in its body (damage that leaves it valid is slow to inspect)
            data = real.read_bytes()
            for name, variant in damaged(data, np.random.default_rng(zlib.crc32(real.name.encode())))[:2]:
                corpus.append((folder / f"{stem}_{name}{real.suffix}", False))
                corpus[-1][0].write_bytes(variant)
    for seed in seeds:
        rng = np.random.default_rng(zlib.crc32(seed.name.encode()))
        for name, variant in damaged(seed.read_bytes(), rng):
            corpus.append((folder / f"{seed.stem}_{name}{seed.suffix}", False))
            corpus[-1][0].write_bytes(variant)
    corpus += [(p, False) for p in degenerate_files(folder)]
    return corpus


def test_no_corrupted_scan_ends_in_a_traceback(corpus, capsys):
    """Exit 0 (still valid data) or 2 with one line naming the file; never 1, never a traceback.
    (``--nominal plane``: the cheapest fit, so that the few hundred runs stay quick.)"""
    assert len(corpus) >= 200
    statuses, failures = {}, []
    for path, must_pass in corpus:
        status, out, err = run(capsys, "inspect", path, "--nominal", "plane")
        statuses[status] = statuses.get(status, 0) + 1
        lines = err.strip().splitlines()
        if (status not in (0, 2) or "Traceback" in out + err or (must_pass and status != 0)
                or (status == 2 and not (len(lines) == 1 and lines[0].startswith("remanu:") and str(path) in lines[0]))):
            failures.append(f"{path.name}: exit {status}: {err.strip()[-300:]}")
    assert not failures, f"{len(failures)} of {len(corpus)} files:\n" + "\n".join(failures)
    assert statuses.get(0, 0) > 20 and statuses.get(2, 0) > 100, statuses


@pytest.mark.parametrize("kind", ["plane", "auto", "cylinder", "sphere", "cone"])
def test_degenerate_clouds_are_bad_input_for_every_nominal(tmp_path, capsys, kind):
    """Too few points, or all on a line: refused by the nominal fit, whatever the kind."""
    t = np.linspace(0, 1, 300)[:, None]
    for name, points in (("line", t * [10, 20, 5] + np.random.default_rng(5).normal(0, 1e-9, (300, 3))),
                         ("few", plate(40))):
        path = tmp_path / f"{name}.xyz"
        np.savetxt(path, points)
        status, _, err = run(capsys, "inspect", path, "--nominal", kind)
        assert status == 2 and len(err.strip().splitlines()) == 1 and str(path) in err, (name, err)


@pytest.mark.parametrize("spots", [2, 10])
def test_clusters_of_repeated_points_are_bad_input(tmp_path, capsys, spots):
    centres = np.column_stack([np.random.default_rng(5).uniform(0, 50, (spots, 2)), np.zeros(spots)])
    path = tmp_path / "spots.xyz"
    np.savetxt(path, np.repeat(centres, 600 // spots, axis=0))
    status, _, err = run(capsys, "inspect", path, "--nominal", "plane")
    assert status == 2 and len(err.strip().splitlines()) == 1 and str(path) in err, err


@pytest.fixture
def scan(tmp_path):
    path = tmp_path / "scan.ply"
    cloud.write_ply(path, plate())
    return path


def _fails(exc):
    def fit(*args, **kwargs):
        raise exc

    return fit


def test_internal_error_is_exit_1_naming_stage_and_input(scan, capsys, monkeypatch):
    monkeypatch.setattr(nominal, "fit_nominal", _fails(ValueError("Triangulation is invalid\nat vertex 3")))
    status, out, err = run(capsys, "inspect", scan)
    assert status == 1 and out == ""
    assert err == (f"remanu: internal error in stage 'nominal' on {scan}: ValueError: Triangulation is invalid "
                   "at vertex 3 (run with --debug for the traceback)\n")


@pytest.mark.parametrize("where", ["before", "after"])
def test_debug_prints_the_traceback(scan, capsys, monkeypatch, where):
    monkeypatch.setattr(nominal, "fit_nominal", _fails(ValueError("Triangulation is invalid")))
    args = ["--debug", "inspect", scan] if where == "before" else ["inspect", scan, "--debug"]
    status, _, err = run(capsys, *args)
    assert status == 1
    assert "Traceback (most recent call last)" in err and "in fit" in err and "ValueError: Triangulation is invalid" in err
    assert err.strip().splitlines()[-1].endswith(f"InternalError: internal error in stage 'nominal' on {scan}: "
                                                 "ValueError: Triangulation is invalid")


def test_bad_input_inside_a_stage_passes_unchanged(scan, capsys, monkeypatch):
    monkeypatch.setattr(nominal, "fit_nominal", _fails(DegenerateInputError(f"{scan}: 3 points are too few")))
    assert run(capsys, "inspect", scan) == (2, "", f"remanu: {scan}: 3 points are too few\n")


def test_interrupt_is_130(scan, capsys, monkeypatch):
    monkeypatch.setattr(nominal, "fit_nominal", _fails(KeyboardInterrupt()))
    assert run(capsys, "inspect", scan) == (130, "", "remanu: interrupted\n")


def test_command_outside_the_pipeline_is_its_own_stage(tmp_path, capsys, monkeypatch):
    poses = tmp_path / "poses.csv"
    poses.write_text("x,y,z,a,b,c\n0,0,0,0,0,0\n")
    monkeypatch.setattr(calibration, "read_poses_csv", _fails(ZeroDivisionError("float division by zero")))
    status, _, err = run(capsys, "calibrate", "tcp", poses)
    assert status == 1
    assert err.startswith(f"remanu: internal error in stage 'calibrate tcp' on {poses}: ZeroDivisionError: ")


def test_library_logs_are_hidden_unless_debug(tmp_path, capsys, caplog):
    """trimesh logs a traceback when it works around a damaged normal, then reads the mesh: on the
    console that is a traceback after all (pytest catches log records in ``caplog`` instead)."""
    path = tmp_path / "normal.stl"
    path.write_text(plate_mesh().export(file_type="stl_ascii").replace("facet normal 0.0 0.0 1.0",
                                                                       "facet normal 0.0 0.0 x.0", 1))
    assert run(capsys, "inspect", path, "--nominal", "plane")[::2] == (0, "") and not caplog.records
    assert run(capsys, "inspect", path, "--nominal", "plane", "--debug")[0] == 0
    assert any(record.exc_info for record in caplog.records)


def test_usage_error_is_one_line(capsys):
    status, out, err = run(capsys, "inspect")
    assert status == 2 and out == "" and len(err.strip().splitlines()) == 1 and err.startswith("remanu: inspect: ")


def test_stage_error_keeps_bad_input_and_names_unwritable_files():
    bad = RemanuError("scan.ply: no points")
    assert stage_error("read", bad, "scan.ply") is bad
    denied = stage_error("report", PermissionError(13, "Permission denied", "/out/report.html"))
    assert type(denied) is RemanuError and str(denied) == "/out/report.html: Permission denied"
    inner = stage_error("nominal", ValueError("x"))
    assert isinstance(inner, InternalError) and inner.__cause__ is not None and inner.source == ""
    assert stage_error("inspect", inner, "scan.ply") is inner and inner.source == "scan.ply"
