"""Scan import and clean-up: point cloud files -> :class:`Cloud` (points in mm, scanner frame).

In: a file path (PLY ascii/binary, XYZ/ASC/CSV/TXT text, PCD via Open3D, STL/OBJ meshes by their
vertices). Out: a ``Cloud`` whose ``points`` are an (n, 3) float64 array in millimetres, in the frame
the file was written in (for a handheld scanner: the scanner's measuring frame).

Every reader is strict: a file that is empty, truncated, not what its name says, or holds
non-finite coordinates raises :class:`InputFileError` naming the file and the problem, so the faces
can print one line and write nothing. (Open3D's own readers print a warning and return an empty or
partial cloud on such files, which is why PLY and text are parsed here with plyfile / numpy.)
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .errors import InputFileError

UNIT_SCALE = {"mm": 1.0, "m": 1000.0, "in": 25.4}
TEXT_SUFFIXES = {".xyz", ".asc", ".csv", ".txt", ".pts"}
MESH_SUFFIXES = {".stl", ".obj"}


@dataclass(frozen=True, eq=False)
class Cloud:
    """A point cloud: ``points`` (n, 3) mm, optional ``normals`` (n, 3) unit vectors; ``frame``
    names the coordinate frame the points are in; ``source`` the file it came from."""

    points: np.ndarray
    normals: np.ndarray | None = None
    frame: str = "scanner"
    source: str = ""
    units_note: str = ""

    def __len__(self):
        return len(self.points)

    def subset(self, mask_or_index) -> "Cloud":
        n = None if self.normals is None else self.normals[mask_or_index]
        return replace(self, points=self.points[mask_or_index], normals=n)


def read_cloud(path, units: str | None = None) -> Cloud:
    """Read a scan file. ``units`` is the file's length unit; None means mm unless the extent makes
    that implausible (a part under 2 mm across is taken to be in metres, with a note)."""
    path = Path(path)
    if not path.is_file():
        raise InputFileError(path, "no such file")
    if path.stat().st_size == 0:
        raise InputFileError(path, "the file is empty")
    suffix = path.suffix.lower()
    normals = None
    if suffix == ".ply":
        points, normals = _read_ply(path)
    elif suffix in TEXT_SUFFIXES:
        points = _read_text(path)
    elif suffix == ".pcd":
        points = _read_with_open3d(path)
    elif suffix in MESH_SUFFIXES:
        points = _read_mesh_vertices(path)
    else:
        raise InputFileError(path, f"unknown scan format {suffix or '(no extension)'}; "
                                   "use PLY, PCD, XYZ/ASC/CSV/TXT, STL or OBJ")
    if len(points) == 0:
        raise InputFileError(path, "the file holds no points")
    bad = ~np.isfinite(points).all(axis=1)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise InputFileError(path, f"{int(bad.sum())} points have non-finite coordinates "
                                   f"(NaN or infinity), the first is point {first + 1}")
    note = ""
    if units is None:
        extent = float(np.ptp(points, axis=0).max())
        if extent < 2.0:
            units, note = "m", f"extent {extent:.3g} is implausible in mm: read as metres"
        else:
            units = "mm"
    scale = UNIT_SCALE[units]
    points = np.ascontiguousarray(points, dtype=np.float64) * scale
    return Cloud(points=points, normals=normals, source=str(path), units_note=note)


def write_ply(path, points: np.ndarray, binary: bool = True) -> None:
    """Write (n, 3) points as a PLY file (float32 binary little endian, or ascii)."""
    from plyfile import PlyData, PlyElement

    vertex = np.empty(len(points), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4")])
    vertex["x"], vertex["y"], vertex["z"] = np.asarray(points, float).T
    PlyData([PlyElement.describe(vertex, "vertex")], text=not binary).write(str(path))


def _read_ply(path: Path):
    from plyfile import PlyData, PlyHeaderParseError, PlyElementParseError

    with open(path, "rb") as fh:
        if fh.read(4) != b"ply\n" and not _starts_with_ply_crlf(path):
            raise InputFileError(path, "not a PLY file (it does not start with 'ply')")
    try:
        ply = PlyData.read(str(path))
    except PlyHeaderParseError as exc:
        raise InputFileError(path, f"bad PLY header: {exc}") from None
    except PlyElementParseError as exc:
        raise InputFileError(path, f"PLY data is truncated or malformed: {exc}") from None
    except (ValueError, EOFError, OSError, UnicodeDecodeError) as exc:
        raise InputFileError(path, f"cannot read PLY: {exc}") from None
    if "vertex" not in ply:
        raise InputFileError(path, "PLY has no 'vertex' element")
    v = ply["vertex"].data
    names = v.dtype.names or ()
    if not {"x", "y", "z"} <= set(names):
        raise InputFileError(path, "PLY vertices have no x, y, z properties")
    points = np.column_stack([v["x"], v["y"], v["z"]]).astype(np.float64)
    normals = None
    if {"nx", "ny", "nz"} <= set(names):
        normals = np.column_stack([v["nx"], v["ny"], v["nz"]]).astype(np.float64)
    return points, normals


def _starts_with_ply_crlf(path: Path) -> bool:
    with open(path, "rb") as fh:
        return fh.read(5) == b"ply\r\n"


def _read_text(path: Path) -> np.ndarray:
    """XYZ-like text: x y z [more columns], separated by spaces, commas, semicolons or tabs;
    leading lines that are not numbers (headers) are skipped."""
    with open(path, "rb") as fh:
        head = fh.read(65536)
    if b"\0" in head:
        raise InputFileError(path, "binary data in a text point file")
    text_head = head.decode("utf-8", errors="replace")
    lines = text_head.splitlines()
    skip = 0
    for line in lines:
        if _numbers(line) is not None:
            break
        skip += 1
    else:
        raise InputFileError(path, "no line of numbers x y z found")
    delimiter = ";" if ";" in lines[skip] else ("," if "," in lines[skip] else None)
    try:
        data = np.loadtxt(path, delimiter=delimiter, skiprows=skip, usecols=(0, 1, 2),
                          ndmin=2, comments=("#", "//"))
    except ValueError as exc:
        raise InputFileError(path, f"not a point list x y z: {exc}") from None
    return data


def _numbers(line: str):
    parts = line.replace(";", " ").replace(",", " ").split()
    if len(parts) < 3:
        return None
    try:
        return [float(p) for p in parts[:3]]
    except ValueError:
        return None


def _read_with_open3d(path: Path) -> np.ndarray:
    import open3d as o3d

    pcd = o3d.io.read_point_cloud(str(path))
    return np.asarray(pcd.points, dtype=np.float64)


def _read_mesh_vertices(path: Path) -> np.ndarray:
    import trimesh

    try:
        mesh = trimesh.load(str(path), force="mesh")
    except Exception as exc:  # trimesh raises many types for malformed meshes
        raise InputFileError(path, f"cannot read mesh: {exc}") from None
    return np.asarray(mesh.vertices, dtype=np.float64)


# --- clean-up --------------------------------------------------------------------------------------
def to_open3d(points: np.ndarray):
    import open3d as o3d

    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, np.float64)))


def remove_statistical_outliers(cloud: Cloud, nb_neighbors: int = 16, std_ratio: float = 3.0) -> Cloud:
    """Drop points whose mean distance to their ``nb_neighbors`` nearest neighbours is more than
    ``std_ratio`` standard deviations above the average (Open3D)."""
    _, index = to_open3d(cloud.points).remove_statistical_outlier(nb_neighbors, std_ratio)
    return cloud.subset(np.asarray(index, dtype=np.int64))


def voxel_down_sample(points: np.ndarray, voxel_size: float) -> np.ndarray:
    """(m, 3) centroids of the occupied voxels of edge ``voxel_size`` mm (Open3D)."""
    return np.asarray(to_open3d(points).voxel_down_sample(voxel_size).points)
