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
