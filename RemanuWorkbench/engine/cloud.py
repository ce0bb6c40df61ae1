"""Scan import and clean-up: point cloud files -> :class:`Cloud` (points in mm, scanner frame).

In: a file path: PLY (ascii, binary little / big endian; normals and colours read when present),
PCD (ascii, binary, binary_compressed), XYZ / ASC / CSV / TXT text (space, tab, comma or semicolon
separated; header lines skipped, named columns honoured), PTS (first line the point count), E57
(through pye57; E57 stores metres), STL / OBJ / PLY meshes (their vertices, or points sampled on
their surface). Out: a ``Cloud`` whose ``points`` are an (n, 3) float64 array in millimetres, in the
frame the file was written in (for a handheld scanner: the scanner's measuring frame).

Every reader is strict: a file that is empty, truncated, not what its name says, or holds
non-finite coordinates raises :class:`InputFileError` naming the file and the problem, so the faces
can print one line and write nothing. (Open3D's own readers print a warning and return an empty or
partial cloud on such files, so headers are parsed and sizes checked here; the bulk data is read
with numpy, never a Python loop over points.)

Clean-up, all returning new clouds in the same frame: :func:`crop_box`,
:func:`remove_statistical_outliers`, :func:`remove_radius_outliers`, :func:`voxel_down_sample`,
:func:`estimate_normals` (oriented consistently outward) and :func:`smooth_bilateral`
(edge-preserving smoothing of the heights along the normals).
"""
from __future__ import annotations

import re
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .errors import InputFileError, one_line, require_file

UNIT_SCALE = {"mm": 1.0, "m": 1000.0, "cm": 10.0, "in": 25.4}
TEXT_SUFFIXES = {".xyz", ".asc", ".csv", ".txt", ".pts"}
MESH_SUFFIXES = {".stl", ".obj", ".off"}
SCAN_FORMATS = "PLY, PCD, XYZ/ASC/CSV/TXT, PTS, E57, STL or OBJ"
# A part in a cell spans metres: a coordinate beyond 10 km is a corrupted number, not a measurement
# (and would only overflow the grids of the later stages).
MAX_COORDINATE_MM = 1e7



def open3d_quiet():
    """Open3D with its console messages limited to errors: it prints warnings on stdout, where
    they would corrupt the JSON that ``--json`` prints."""
    import open3d as o3d

    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    return o3d

@dataclass(frozen=True, eq=False)
class Cloud:
    """A point cloud: ``points`` (n, 3) mm, optional ``normals`` (n, 3) unit vectors and
    ``colors`` (n, 3) in [0, 1]; ``frame`` names the coordinate frame the points are in;
    ``source`` the file it came from; ``units_note`` says how the length unit was decided when
    it was not given."""

    points: np.ndarray
    normals: np.ndarray | None = None
    frame: str = "scanner"
    source: str = ""
    units_note: str = ""
    colors: np.ndarray | None = None
    counts: np.ndarray | None = None

    def __len__(self):
        return len(self.points)

    @property
    def points_measured(self) -> int:
        """How many measured points the cloud stands for: its own count, or for a cloud reduced
        to a grid (:func:`reduce_to_grid`) the points its cells averaged."""
        return len(self.points) if self.counts is None else int(self.counts.sum())

    def measured(self, mask) -> int:
        """How many measured points the points of boolean ``mask`` stand for."""
        return int(np.count_nonzero(mask)) if self.counts is None else int(self.counts[mask].sum())

    def subset(self, mask_or_index) -> "Cloud":
        def pick(a):
            return None if a is None else a[mask_or_index]

        return replace(self, points=self.points[mask_or_index], normals=pick(self.normals),
                       colors=pick(self.colors), counts=pick(self.counts))


# --- reading ---------------------------------------------------------------------------------------
def read_cloud(path, units: str | None = None, mesh_sample_points: int | None = None,
               seed: int = 0) -> Cloud:
    """Read a scan file into a :class:`Cloud` (mm, the file's own frame).

    ``units`` is the file's length unit (``mm``, ``m``, ``cm``, ``in``); None means mm unless the
    format says otherwise (E57: metres) or the extent makes mm implausible (a part under 2 mm
    across is taken to be in metres, with a note). Meshes (STL, OBJ, OFF, PLY with faces) give
    their vertices with area-weighted vertex normals, or, with ``mesh_sample_points``, that many
    points sampled uniformly over their surface (with the faces' normals; ``seed`` fixes them).
    """
    path = require_file(path)
    if units is not None and units not in UNIT_SCALE:
        raise InputFileError(path, f"unknown length unit {units!r} (use {', '.join(UNIT_SCALE)})")
    suffix = path.suffix.lower()
    normals = colors = None
    file_units = None
    if suffix == ".ply":
        header = _ply_header(path)
        if mesh_sample_points and header.has_faces:
            points, normals = _sample_mesh(read_mesh(path, units="mm"), mesh_sample_points, seed)
        else:
            points, normals, colors = _read_ply(path, header)
    elif suffix in TEXT_SUFFIXES:
        points, normals, colors = _read_text(path)
    elif suffix == ".pcd":
        points, normals, colors = _read_pcd(path)
    elif suffix == ".e57":
        points, colors = _read_e57(path)
        file_units = "m"
    elif suffix in MESH_SUFFIXES:
        mesh = read_mesh(path, units="mm")
        if mesh_sample_points:
            points, normals = _sample_mesh(mesh, mesh_sample_points, seed)
        else:
            points, normals = np.asarray(mesh.vertices, float), np.asarray(mesh.vertex_normals, float)
    else:
        raise InputFileError(path, f"unknown scan format {suffix or '(no extension)'}; use {SCAN_FORMATS}")
    points, note = _in_mm(path, points, units or file_units)
    if normals is not None:
        normals = _unit_or_none(normals)
    return Cloud(points=points, normals=normals, source=str(path), units_note=note, colors=colors)


def read_mesh(path, units: str | None = None):
    """Read a triangle mesh (STL ascii/binary, OBJ, OFF, PLY with faces) as a ``trimesh.Trimesh``
    in mm, validated: faces present, indices in range, coordinates finite. ``units`` as for
    :func:`read_cloud`."""
    import trimesh

    path = require_file(path)
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES | {".ply"}:
        raise InputFileError(path, f"unknown mesh format {suffix or '(no extension)'}; use STL, OBJ, OFF or PLY")
    if suffix == ".stl":
        _check_stl(path)
    elif suffix == ".off":
        _check_off(path)
    elif suffix == ".ply":
        header = _ply_header(path)
        if not header.has_faces:
            raise InputFileError(path, "the PLY file holds points only, no faces: not a mesh")
        _check_ply_size(path, header)
    try:
        mesh = trimesh.load(str(path), force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for malformed meshes
        raise InputFileError(path, f"cannot read mesh: {one_line(exc)}") from None
    vertices = np.asarray(getattr(mesh, "vertices", np.empty((0, 3))), float)
    faces = np.asarray(getattr(mesh, "faces", np.empty((0, 3))), np.int64)
    if len(faces) == 0:
        raise InputFileError(path, "the mesh has no faces (empty, truncated or not a mesh)")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise InputFileError(path, "faces refer to vertices that are not in the file")
    vertices, _ = _in_mm(path, vertices, units)
    mesh = trimesh.Trimesh(vertices, faces, process=True)
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) == 0:
        raise InputFileError(path, "the mesh has only degenerate faces")
    return mesh


def write_ply(path, points: np.ndarray, binary: bool = True, normals: np.ndarray | None = None,
              byte_order: str = "<") -> None:
    """Write (n, 3) points (and (n, 3) normals) as a PLY file: float32 binary (``byte_order``
    '<' little or '>' big endian) or ascii."""
    from plyfile import PlyData, PlyElement

    names = ["x", "y", "z"] + (["nx", "ny", "nz"] if normals is not None else [])
    vertex = np.empty(len(points), dtype=[(n, "f4") for n in names])
    columns = np.asarray(points, float) if normals is None else np.hstack([points, normals])
    for name, column in zip(names, columns.T):
        vertex[name] = column
    PlyData([PlyElement.describe(vertex, "vertex")], text=not binary, byte_order=byte_order).write(str(path))


def _in_mm(path, points: np.ndarray, units: str | None) -> tuple[np.ndarray, str]:
    """The points read from ``path`` as an (n, 3) float64 array in mm and the note on how their
    unit was decided (``units``: see :func:`_decide_units`), once it is sure they can be a scan:
    some points, three coordinates each, all finite and within ``MAX_COORDINATE_MM``, not all
    in one place."""
    if len(points) == 0:
        raise InputFileError(path, "the file holds no points")
    if points.ndim != 2 or points.shape[1] != 3:
        raise InputFileError(path, f"the points have {points.shape[1] if points.ndim == 2 else 1} "
                                   "coordinates each, not 3 (x, y, z)")
    # One pass for the bounds; the point-by-point checks only when the bounds show a bad point.
    lo, hi = points.min(axis=0), points.max(axis=0)
    if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
        _refuse_points(path, ~np.isfinite(points).all(axis=1), "non-finite coordinates (NaN or infinity)")
    if len(points) == 1:
        raise InputFileError(path, "the file holds a single point")
    if not (hi > lo).any():
        raise InputFileError(path, f"all {len(points)} points coincide")
    units, note = _decide_units(float((hi - lo).max()), units)
    scale = UNIT_SCALE[units]
    points = np.ascontiguousarray(points, dtype=np.float64)
    if scale != 1.0:
        points = points * scale
    if np.maximum(np.abs(lo), np.abs(hi)).max() * scale > MAX_COORDINATE_MM:
        _refuse_points(path, (np.abs(points) > MAX_COORDINATE_MM).any(axis=1),
                       f"coordinates beyond {MAX_COORDINATE_MM / 1e6:g} km (corrupted numbers)")
    return points, note


def _refuse_points(path, bad: np.ndarray, what: str) -> None:
    """An :class:`InputFileError` when any point is ``bad`` ((n,) bool), counting them."""
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise InputFileError(path, f"{int(bad.sum())} points have {what}, the first is point {first + 1}")


def _decide_units(extent: float, units: str | None) -> tuple[str, str]:
    """The unit of points whose largest extent is ``extent`` (in the file's numbers)."""
    if units is not None:
        return units, ""
    if extent < 2.0:
        return "m", f"extent {extent:.3g} is implausible in mm: read as metres"
    return "mm", ""


def _unit_or_none(normals: np.ndarray) -> np.ndarray | None:
    """Unit normals; None when they are absent in substance (all zero or non-finite)."""
    normals = np.asarray(normals, np.float64)
    length = np.linalg.norm(normals, axis=1)
    ok = np.isfinite(length) & (length > 1e-12)
    if not ok.any():
        return None
    return np.where(ok[:, None], normals / np.where(ok, length, 1.0)[:, None], 0.0)


def _check_unique(path: Path, kind: str, names: list[str], what: str) -> None:
    """A header that names a column twice is damaged (numpy could not even lay the rows out)."""
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise InputFileError(path, f"bad {kind} header: {what} name {', '.join(map(repr, twice))} more than once")


# --- PLY -------------------------------------------------------------------------------------------
PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
             "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
             "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}
PLY_FORMATS = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}


@dataclass(frozen=True)
class _PlyHeader:
    """``elements``: [(name, count, [(property, type) | (property, 'list', count_type, type)])]."""

    fmt: str
    elements: list
    length_bytes: int
    length_lines: int

    @property
    def has_faces(self) -> bool:
        return any(name == "face" and count > 0 for name, count, _ in self.elements)


def _ply_header(path: Path) -> _PlyHeader:
    with open(path, "rb") as fh:
        head = fh.read(1 << 16)
    if not head.startswith((b"ply\n", b"ply\r\n")):
        raise InputFileError(path, "not a PLY file (it does not start with 'ply')")
    end = re.search(rb"end_header\r?\n", head)
    if end is None:
        raise InputFileError(path, "bad PLY header: no 'end_header' line")
    lines = head[: end.start()].decode("ascii", errors="replace").splitlines()
    fmt, elements = None, []
    for number, line in enumerate(lines[1:], start=2):
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format" and len(words) >= 2 and words[1] in PLY_FORMATS:
            fmt = words[1]
        elif words[0] == "element" and len(words) == 3 and words[2].isdigit():
            elements.append((words[1], int(words[2]), []))
        elif (words[0] == "property" and elements and len(words) == 3 and words[1] in PLY_TYPES):
            elements[-1][2].append((words[2], PLY_TYPES[words[1]]))
        elif (words[0] == "property" and elements and len(words) == 5 and words[1] == "list"
              and words[2] in PLY_TYPES and words[3] in PLY_TYPES):
            elements[-1][2].append((words[4], "list", PLY_TYPES[words[2]], PLY_TYPES[words[3]]))
        else:
            raise InputFileError(path, f"bad PLY header line {number}: {line.strip()!r}")
    if fmt is None:
        raise InputFileError(path, "bad PLY header: no valid 'format' line")
    for name, _, props in elements:
        _check_unique(path, "PLY", [p[0] for p in props], f"properties of element {name!r}")
    return _PlyHeader(fmt, elements, end.end(), len(lines) + 1)


def _check_ply_size(path: Path, header: _PlyHeader) -> None:
    """A binary PLY whose fixed-size elements need more bytes than the file has is truncated."""
    order = PLY_FORMATS[header.fmt]
    if order is None:
        return
    need = header.length_bytes
    for _, count, props in header.elements:
        if any(p[1] == "list" for p in props):
            # Lists: at least the count byte(s) of each row.
            need += count * sum(np.dtype(p[2]).itemsize if p[1] == "list" else np.dtype(p[1]).itemsize
                                for p in props)
        else:
            need += count * sum(np.dtype(p[1]).itemsize for p in props)
    if path.stat().st_size < need:
        raise InputFileError(path, f"PLY data is truncated: {path.stat().st_size} bytes, "
                                   f"the header announces at least {need}")


def _read_ply(path: Path, header: _PlyHeader):
    """Vertices of a PLY file: (points, normals or None, colours or None). The vertex element is
    read with numpy (np.fromfile / np.loadtxt); it must come first, as every scanner writes it."""
    if not header.elements or header.elements[0][0] != "vertex":
        raise InputFileError(path, "PLY has no 'vertex' element first")
    _, count, props = header.elements[0]
    if any(p[1] == "list" for p in props):
        raise InputFileError(path, "PLY vertices have list properties: not a point cloud")
    names = [p[0] for p in props]
    if not {"x", "y", "z"} <= set(names):
        raise InputFileError(path, "PLY vertices have no x, y, z properties")
    if count == 0:
        raise InputFileError(path, "the file holds no points")
    order = PLY_FORMATS[header.fmt]
    if order is None:
        columns = _ply_ascii_columns(path, header, count, names)
    else:
        _check_ply_size(path, header)
        dtype = np.dtype([(name, order + kind) for name, kind in props])
        data = _mapped(path, dtype, count, header.length_bytes)
        columns = {name: data[name] for name in names}
    points = _stacked(columns, "xyz")
    normals = None
    if {"nx", "ny", "nz"} <= set(names):
        normals = _stacked(columns, ("nx", "ny", "nz"))
    colors = None
    for rgb in (("red", "green", "blue"), ("r", "g", "b"), ("diffuse_red", "diffuse_green", "diffuse_blue")):
        if set(rgb) <= set(names):
            kind = dict(props)[rgb[0]]
            colors = _stacked(columns, rgb)
            if kind.startswith(("u", "i")):
                colors /= float(np.iinfo(np.dtype(kind)).max)
            break
    return points, normals, colors


def _stacked(columns: dict, keys) -> np.ndarray:
    """(n, len(keys)) float64 of the named columns, each converted straight into its place."""
    keys = list(keys)
    out = np.empty((len(columns[keys[0]]), len(keys)), np.float64)
    for i, key in enumerate(keys):
        out[:, i] = columns[key]
    return out


def _mapped(path: Path, dtype: np.dtype, count: int, offset: int) -> np.ndarray:
    """``count`` records of ``dtype`` at ``offset`` of the file, memory-mapped (read-only): the
    columns are read from the page cache as they are copied out, never the whole file into a
    second buffer first (a 20 M point scan is 240 MB of records)."""
    return np.memmap(path, dtype=dtype, mode="r", offset=offset, shape=(count,))


def _ply_ascii_columns(path: Path, header: _PlyHeader, count: int, names: list[str]) -> dict:
    return _ascii_columns(path, header.length_lines, count, names, "PLY", "vertex", "vertices")


def _ascii_columns(path: Path, skip_lines: int, count: int, names: list[str], kind: str, row: str,
                   rows: str) -> dict:
    """The ``count`` text rows after ``skip_lines`` header lines of a ``kind`` file (PLY, PCD), one
    column per name of the header's ``names``: a missing row or a row of another length is an
    error naming the file (``row``/``rows``: what a row is, for the message)."""
    data = _loadtxt(path, f"{kind} data is malformed", skiprows=skip_lines, max_rows=count)
    if len(data) < count:
        raise InputFileError(path, f"{kind} data is truncated: {len(data)} of {count} {rows}")
    if data.shape[1] != len(names):
        raise InputFileError(path, f"{kind} data is malformed: {data.shape[1]} values per {row}, "
                                   f"the header names {len(names)}")
    return dict(zip(names, data.T))


def _loadtxt(path: Path, problem: str, **options) -> np.ndarray:
    """``np.loadtxt(path, **options)`` as a 2-d float64 array; text it cannot read is an
    :class:`InputFileError` "``problem``: why"."""
    try:
        return np.loadtxt(path, ndmin=2, dtype=np.float64, **options)
    except UnicodeDecodeError:
        raise InputFileError(path, f"{problem}: binary bytes in the text") from None
    except ValueError as exc:
        why = one_line(exc).split("; use `usecols`")[0]  # numpy's advice is for programmers
        raise InputFileError(path, f"{problem}: {why}") from None


# --- PCD -------------------------------------------------------------------------------------------
def _read_pcd(path: Path):
    """PCD (Point Cloud Library) files: ascii and binary read with numpy against the header (a
    missing row is an error, not a zero); binary_compressed (LZF) by Open3D after its block size
    is checked. An organised cloud (HEIGHT > 1) marks missing returns with NaN: those are dropped."""
    fields, sizes, counts, types, n_points, height, data_kind, header_len, header_lines = _pcd_header(path)
    size = path.stat().st_size
    # One column per field component (a field of COUNT c takes c columns).
    names = [f if c == 1 else f"{f}_{i}" for f, c in zip(fields, counts) for i in range(c)]
    kinds = [f"<{t.lower()}{n}" for t, n, c in zip(types, sizes, counts) for _ in range(c)]
    dtype = np.dtype(list(zip(names, kinds)))
    if data_kind == "ascii":
        columns = _ascii_columns(path, header_lines, n_points, names, "PCD", "point", "points")
    elif data_kind == "binary":
        need = header_len + n_points * dtype.itemsize
        if size < need:
            raise InputFileError(path, f"PCD data is truncated: {size} bytes, the header announces {need}")
        data = _mapped(path, dtype, n_points, header_len)
        columns = {n: data[n] for n in names}
    else:
        columns = _read_pcd_compressed(path, header_len, n_points * dtype.itemsize, n_points, size)
    points = _stacked(columns, "xyz")
    normals = colors = None
    if {"normal_x", "normal_y", "normal_z"} <= set(columns):
        normals = _stacked(columns, ("normal_x", "normal_y", "normal_z"))
    for packed in ("rgb", "rgba"):
        if packed in columns:
            raw = np.ascontiguousarray(columns[packed])
            # PCL packs 0x00RRGGBB into the bits of a float (TYPE F) or an integer (TYPE U).
            declared = dict(zip(fields, types))[packed]
            value = raw.astype(np.float32).view(np.uint32) if declared == "F" else raw.astype(np.uint32)
            colors = np.column_stack([(value >> 16) & 255, (value >> 8) & 255, value & 255]) / 255.0
    if "rgb_colors" in columns:
        colors = columns["rgb_colors"]
    if height > 1:
        keep = np.isfinite(points).all(axis=1)
        points = points[keep]
        normals = None if normals is None else normals[keep]
        colors = None if colors is None else colors[keep]
    return points, normals, colors


def _read_pcd_compressed(path: Path, header_len: int, data_bytes: int, n_points: int, size: int) -> dict:
    """Decoded by Open3D, once the block's two sizes agree with the header (``data_bytes``: the
    points' size uncompressed) and with the file."""
    o3d = open3d_quiet()

    if size < header_len + 8:
        raise InputFileError(path, "PCD data is truncated (no compressed block)")
    compressed, uncompressed = (int(n) for n in np.fromfile(path, dtype="<u4", count=2, offset=header_len))
    if uncompressed != data_bytes:
        raise InputFileError(path, f"PCD data is malformed: the compressed block holds {uncompressed} bytes, "
                                   f"the header's {n_points} points take {data_bytes}")
    if size < header_len + 8 + compressed:
        raise InputFileError(path, "PCD data is truncated (compressed block cut short)")
    pcd = o3d.io.read_point_cloud(str(path), format="pcd", remove_nan_points=False,
                                  remove_infinite_points=False)
    points = np.asarray(pcd.points, np.float64)
    if len(points) != n_points:
        raise InputFileError(path, f"PCD data is malformed: {len(points)} of {n_points} points decoded")
    columns = dict(zip("xyz", points.T))
    if pcd.has_normals():
        columns.update(zip(("normal_x", "normal_y", "normal_z"), np.asarray(pcd.normals).T))
    if pcd.has_colors():
        columns["rgb_colors"] = np.asarray(pcd.colors, np.float64)
    return columns


PCD_SIZES = {"F": (4, 8), "U": (1, 2, 4, 8), "I": (1, 2, 4, 8)}  # TYPE: its possible SIZEs (bytes)


def _pcd_header(path: Path):
    with open(path, "rb") as fh:
        head = fh.read(1 << 16)
    entries, header_len, header_lines = {}, 0, 0
    for raw in head.splitlines(keepends=True):
        header_len += len(raw)
        header_lines += 1
        line = raw.decode("ascii", errors="replace").strip()
        if not line or line.startswith("#"):
            continue
        key, _, value = line.partition(" ")
        entries[key.upper()] = value.split()
        if key.upper() == "DATA":
            break
    else:
        raise InputFileError(path, "bad PCD header: no DATA line (not a PCD file?)")
    try:
        fields = entries["FIELDS"]
        sizes = [int(s) for s in entries["SIZE"]]
        counts = [int(c) for c in entries.get("COUNT", ["1"] * len(fields))]
        types = [t.upper() for t in entries.get("TYPE", ["F"] * len(fields))]
        width, height = int(entries["WIDTH"][0]), int(entries.get("HEIGHT", ["1"])[0])
        n_points = int(entries.get("POINTS", [width * height])[0])
        data_kind = entries["DATA"][0].lower()
    except (KeyError, ValueError, IndexError) as exc:
        raise InputFileError(path, f"bad PCD header: missing or malformed {one_line(exc)}") from None
    if not {"x", "y", "z"} <= set(fields):
        raise InputFileError(path, "PCD has no x, y, z fields")
    _check_unique(path, "PCD", fields, "FIELDS")
    if not (len(sizes) == len(counts) == len(types) == len(fields)) or not set(types) <= {"F", "U", "I"}:
        raise InputFileError(path, "bad PCD header: FIELDS, SIZE, TYPE and COUNT do not match")
    for field_name, kind, size, count in zip(fields, types, sizes, counts):
        if size not in PCD_SIZES[kind] or count < 1:
            raise InputFileError(path, f"bad PCD header: field {field_name!r} has TYPE {kind}, SIZE {size}, "
                                       f"COUNT {count}")
    if data_kind not in ("ascii", "binary", "binary_compressed"):
        raise InputFileError(path, f"bad PCD header: DATA {data_kind!r}")
    if n_points == 0:
        raise InputFileError(path, "the file holds no points")
    if width < 1 or height < 1 or n_points != width * height:
        raise InputFileError(path, f"bad PCD header: POINTS {n_points} is not WIDTH {width} x HEIGHT {height}")
    return fields, sizes, counts, types, n_points, height, data_kind, header_len, header_lines


# --- text ------------------------------------------------------------------------------------------
def _read_text(path: Path):
    """XYZ-like text: x y z [more columns], separated by spaces, tabs, commas or semicolons.
    Leading lines that are not numbers (headers) are skipped; a header naming the columns
    (x, y, z, nx, ny, nz, r/red, g/green, b/blue) is honoured. PTS files start with the point
    count, and their 7-column rows are x y z intensity r g b (colours 0..255)."""
    with open(path, "rb") as fh:
        head = fh.read(1 << 16)
    if b"\0" in head:
        raise InputFileError(path, "binary data in a text point file")
    lines = head.decode("utf-8", errors="replace").splitlines()
    skip = 0
    for line in lines:
        if _numbers(line) is not None:
            break
        skip += 1
    else:
        raise InputFileError(path, "no line of numbers x y z found")
    announced = None
    if path.suffix.lower() == ".pts" and re.fullmatch(r"\s*\d+\s*", lines[0]):
        announced = int(lines[0])
    first_data = lines[skip]
    delimiter = ";" if ";" in first_data else ("," if "," in first_data else None)
    names = _column_names(lines[skip - 1], delimiter) if skip else []
    data = _loadtxt(path, "not a point list x y z", delimiter=delimiter, skiprows=skip, comments=("#", "//"))
    if data.shape[1] < 3:
        raise InputFileError(path, f"not a point list x y z: {data.shape[1]} columns")
    if announced is not None and len(data) != announced:
        raise InputFileError(path, f"PTS file announces {announced} points but holds {len(data)} (truncated?)")
    index = {n: i for i, n in enumerate(names)} if {"x", "y", "z"} <= set(names) else {}
    if index and len(names) > data.shape[1]:
        raise InputFileError(path, f"the header names columns {', '.join(names)} but the rows hold "
                                   f"{data.shape[1]} values")
    cols = [index.get(k, i) for i, k in enumerate("xyz")]
    points = data[:, cols]
    normals = colors = None
    if {"nx", "ny", "nz"} <= set(index):
        normals = data[:, [index["nx"], index["ny"], index["nz"]]]
    for rgb in (("r", "g", "b"), ("red", "green", "blue")):
        if set(rgb) <= set(index):
            colors = data[:, [index[k] for k in rgb]]
    if colors is None and announced is not None and data.shape[1] == 7:
        colors = data[:, 4:7]
    if colors is not None and colors.max() > 1.0:
        colors = colors / 255.0
    return points, normals, colors


def _column_names(line: str, delimiter: str | None) -> list[str]:
    text = line.lstrip("#/ ").lower()
    parts = text.split(delimiter) if delimiter else text.split()
    names = [p.strip().strip('"') for p in parts]
    while names and not names[-1]:  # a trailing delimiter
        names.pop()
    return names


def _numbers(line: str):
    parts = line.replace(";", " ").replace(",", " ").split()
    if len(parts) < 3:
        return None
    try:
        return [float(p) for p in parts[:3]]
    except ValueError:
        return None


# --- E57 -------------------------------------------------------------------------------------------
def _read_e57(path: Path):
    """All scans of an E57 file, each placed by its pose (E57 stores metres). Needs ``pye57``."""
    try:
        import pye57
    except ImportError:
        raise InputFileError(path, "reading E57 needs the pye57 package (pip install pye57)") from None
    try:
        e57 = pye57.E57(str(path))
        clouds, colours = [], []
        for index in range(e57.scan_count):
            header = e57.get_header(index)
            fields = set(header.point_fields)
            with_colour = {"colorRed", "colorGreen", "colorBlue"} <= fields
            scan = e57.read_scan(index, ignore_missing_fields=True, colors=with_colour,
                                 intensity=False, transform=True)
            clouds.append(np.column_stack([scan["cartesianX"], scan["cartesianY"], scan["cartesianZ"]]))
            if with_colour:
                colours.append(np.column_stack([scan["colorRed"], scan["colorGreen"], scan["colorBlue"]]) / 255.0)
    except Exception as exc:  # libE57Format raises its own exception types
        # libE57Format appends its debug context (source lines) after '****'.
        raise InputFileError(path, f"cannot read E57: {one_line(exc).split(' ****')[0]}") from None
    if not clouds:
        raise InputFileError(path, "the E57 file holds no scans")
    points = np.vstack(clouds).astype(np.float64)
    colors = np.vstack(colours) if len(colours) == len(clouds) else None
    return points, colors


# --- meshes ----------------------------------------------------------------------------------------
def _check_stl(path: Path) -> None:
    """Binary STL: 80-byte header, face count, 50 bytes a face; ascii STL ends in 'endsolid'."""
    size = path.stat().st_size
    with open(path, "rb") as fh:
        head = fh.read(84)
    if head[:5].lower() == b"solid":
        with open(path, "rb") as fh:
            fh.seek(max(0, size - 512))
            tail = fh.read().lower()
        if b"endsolid" in tail:
            return
        if b"facet" not in tail:  # a binary STL whose header starts with 'solid'
            if size >= 84 and size == 84 + 50 * int(np.frombuffer(head[80:84], "<u4")[0]):
                return
        raise InputFileError(path, "ascii STL is truncated (no 'endsolid' line)")
    if size < 84:
        raise InputFileError(path, "binary STL is truncated (shorter than its 84-byte header)")
    faces = int(np.frombuffer(head[80:84], "<u4")[0])
    if size < 84 + 50 * faces:
        raise InputFileError(path, f"binary STL is truncated: {faces} faces need {84 + 50 * faces} bytes, "
                                   f"the file has {size}")


def _check_off(path: Path) -> None:
    """OFF: an 'OFF' keyword, the vertex and face counts, then a line per vertex and face."""
    data = path.read_bytes()
    words = re.sub(rb"#[^\n]*", b"", data[:4096]).split()
    if not words or not words[0].endswith(b"OFF"):
        raise InputFileError(path, "not an OFF file (it does not start with 'OFF')")
    counts = words[1:3]
    if len(counts) < 2 or not all(c.isdigit() for c in counts):
        raise InputFileError(path, "bad OFF header: no vertex and face counts after 'OFF'")
    vertices, faces = int(counts[0]), int(counts[1])
    lines = data.count(b"\n") + 1
    if lines < vertices + faces + 1:
        raise InputFileError(path, f"OFF data is truncated: {vertices} vertices and {faces} faces announced, "
                                   f"the file has {lines} lines")


def _sample_mesh(mesh, count: int, seed: int):
    """(count, 3) points uniform over the mesh's area and their faces' unit normals."""
    import trimesh

    points, face_index = trimesh.sample.sample_surface(mesh, int(count), seed=seed)
    return np.asarray(points, float), np.asarray(mesh.face_normals[face_index], float)


# --- clean-up --------------------------------------------------------------------------------------
def to_open3d(points: np.ndarray, normals: np.ndarray | None = None):
    """An ``open3d.geometry.PointCloud`` of (n, 3) points (and normals)."""
    o3d = open3d_quiet()

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, np.float64)))
    if normals is not None:
        pcd.normals = o3d.utility.Vector3dVector(np.asarray(normals, np.float64))
    return pcd


def crop_box(cloud: Cloud, lower, upper, box_frame=None) -> Cloud:
    """The points inside the box ``lower`` <= p <= ``upper`` (mm, each (3,)), the box given in
    ``box_frame`` (a :class:`Frame` mapping box coordinates to the cloud's frame; None: the
    cloud's own axes)."""
    p = cloud.points if box_frame is None else box_frame.inverse().apply(cloud.points)
    inside = np.all((p >= np.asarray(lower, float)) & (p <= np.asarray(upper, float)), axis=1)
    return cloud.subset(inside)


def remove_statistical_outliers(cloud: Cloud, nb_neighbors: int = 16, std_ratio: float = 3.0) -> Cloud:
    """Drop points whose mean distance to their ``nb_neighbors`` nearest neighbours is more than
    ``std_ratio`` standard deviations above the average (Open3D)."""
    _, index = to_open3d(cloud.points).remove_statistical_outlier(nb_neighbors, std_ratio)
    return cloud.subset(np.asarray(index, dtype=np.int64))


def remove_radius_outliers(cloud: Cloud, radius_mm: float, min_neighbors: int = 5) -> Cloud:
    """Drop points with fewer than ``min_neighbors`` other points within ``radius_mm`` (Open3D):
    isolated returns (spatter, dust, multipath) that are not part of any surface."""
    _, index = to_open3d(cloud.points).remove_radius_outlier(int(min_neighbors) + 1, float(radius_mm))
    return cloud.subset(np.asarray(index, dtype=np.int64))


@dataclass(frozen=True, eq=False)
class VoxelGrid:
    """The occupied cells of a cubic grid over (n, 3) points: ``centres`` (m, 3) the centroids of
    their points, ``counts`` (m,) how many points each holds, ``cell_of`` (n,) each point's cell."""

    centres: np.ndarray
    counts: np.ndarray
    cell_of: np.ndarray

    def mean_of(self, values: np.ndarray) -> np.ndarray:
        """(m, k) per-cell means of per-point (n, k) ``values``."""
        return np.column_stack([np.bincount(self.cell_of, weights=values[:, k], minlength=len(self.counts))
                                for k in range(values.shape[1])]) / self.counts[:, None]


def voxel_grid(points: np.ndarray, size: float) -> VoxelGrid:
    """The :class:`VoxelGrid` of edge ``size`` (mm) over ``points``, cells counted from their
    lower corner. One integer key per point, the point's index packed into its low bits, and one
    plain sort of those (numpy's vectorised sort: several times faster than an argsort, and 3×
    Open3D's hash-map voxel_down_sample here; it also gives each point's cell, which that does
    not). A scene too large for the packing (a stray return kilometres off) takes the slower
    argsort of np.unique, of the cell numbers, or of the cells' rows when even the cell number
    would not fit in 63 bits."""
    points = np.asarray(points, np.float64)
    n = len(points)
    lo = np.array([points[:, k].min() for k in range(3)])
    hi = np.array([points[:, k].max() for k in range(3)])
    span = np.floor((hi - lo) / size).astype(np.int64) + 1
    index_bits = max(1, int(n - 1).bit_length())
    cell_bits = sum(int(s - 1).bit_length() for s in span)

    def column(k):
        return np.minimum(((points[:, k] - lo[k]) * (1.0 / size)).astype(np.int64), span[k] - 1)

    if cell_bits > 63:
        _, cell_of, counts = np.unique(np.column_stack([column(k) for k in range(3)]), axis=0,
                                       return_inverse=True, return_counts=True)
        grid = VoxelGrid(np.empty((len(counts), 3)), counts, cell_of.ravel())
        return replace(grid, centres=grid.mean_of(points))
    key = np.zeros(n, np.int64)
    for k in range(3):                       # row-major cell number, one column at a time
        key *= span[k]
        key += column(k)
    if cell_bits + index_bits <= 63:
        packed = np.sort((key << index_bits) | np.arange(n, dtype=np.int64))
        del key
        order = packed & ((1 << index_bits) - 1)
        packed >>= index_bits
        first = np.empty(n, bool)
        first[0] = True
        np.not_equal(packed[1:], packed[:-1], out=first[1:])
        del packed
        cell_of = np.empty(n, np.int64)
        cell_of[order] = np.cumsum(first) - 1
        counts = np.diff(np.append(np.flatnonzero(first), n))
    else:
        _, cell_of, counts = np.unique(key, return_inverse=True, return_counts=True)
    grid = VoxelGrid(np.empty((len(counts), 3)), counts, cell_of.ravel())
    return replace(grid, centres=grid.mean_of(points))


def reduce_to_grid(cloud: Cloud, size_mm: float, min_gain: float = 0.1) -> Cloud:
    """The cloud at the resolution the results need: one point per occupied cell of a
    ``size_mm`` grid, at the centroid of the points in it, with their mean normal (made unit
    again) and colour, and ``counts`` the points it stands for. A point moves by less than the
    cell's diagonal, and a stray return far from the surface stays alone in its cell, so
    outlier removal after the reduction finds it as before. A cloud no denser than the grid
    (the reduction would merge fewer than ``min_gain`` of its points) is returned as it is."""
    if size_mm is None or size_mm <= 0 or len(cloud) < 2:
        return cloud
    grid = voxel_grid(cloud.points, size_mm)
    if len(grid.counts) > (1.0 - min_gain) * len(cloud):
        return cloud
    normals = colors = None
    if cloud.normals is not None:
        normals = _unit_or_none(grid.mean_of(cloud.normals))
    if cloud.colors is not None:
        colors = grid.mean_of(cloud.colors)
    counts = grid.counts if cloud.counts is None else np.bincount(grid.cell_of, weights=cloud.counts).astype(np.int64)
    return replace(cloud, points=grid.centres, normals=normals, colors=colors, counts=counts)


def voxel_down_sample(points: np.ndarray, voxel_size: float) -> np.ndarray:
    """(m, 3) centroids of the occupied voxels of edge ``voxel_size`` mm (Open3D)."""
    return np.asarray(to_open3d(points).voxel_down_sample(voxel_size).points)


def mean_spacing(points: np.ndarray, sample: int = 20000, seed: int = 0) -> float:
    """Median distance (mm) from a point to its nearest neighbour, from a random sample."""
    from scipy.spatial import cKDTree

    points = np.asarray(points, float)
    rng = np.random.default_rng(seed)
    probe = points[rng.choice(len(points), min(sample, len(points)), replace=False)]
    d, _ = cKDTree(points).query(probe, k=2, workers=-1)
    return float(np.median(d[:, 1]))


def estimate_normals(cloud: Cloud, k: int = 24, radius_mm: float | None = None, orient: str = "auto",
                     viewpoint=(0.0, 0.0, 0.0), recompute: bool = False) -> Cloud:
    """The cloud with unit normals (scanner frame) from a local plane fit (Open3D; ``k``
    neighbours, within ``radius_mm`` when given), oriented consistently:

    * ``"viewpoint"``: towards ``viewpoint`` (mm, the scanner's position: a single-view scan's
      outward side is the one the scanner saw);
    * ``"outward"``: consistent over the surface (minimum spanning tree propagation, Open3D, on a
      thinned copy of at most 40 000 points, carried to every point by its nearest neighbour),
      then turned as a whole to point away from the centroid (right for closed parts);
    * ``"auto"``: normals read from the file are kept when present; otherwise ``"outward"`` when
      that decides (most normals clearly away from or towards the centroid), else
      ``"viewpoint"`` (an open patch, e.g. one face of a plate).
    """
    if cloud.normals is not None and not recompute and orient == "auto":
        return cloud
    pcd = to_open3d(cloud.points)
    o3d = open3d_quiet()

    search = (o3d.geometry.KDTreeSearchParamHybrid(radius=radius_mm, max_nn=k) if radius_mm
              else o3d.geometry.KDTreeSearchParamKNN(k))
    pcd.estimate_normals(search)
    normals = np.asarray(pcd.normals, np.float64).copy()
    if orient not in ("auto", "outward", "viewpoint"):
        raise ValueError(f"orient must be 'auto', 'outward' or 'viewpoint', got {orient!r}")
    if cloud.normals is not None and orient == "auto":
        normals *= np.where(np.einsum("ij,ij->i", normals, cloud.normals) < 0, -1.0, 1.0)[:, None]
    elif orient == "viewpoint":
        normals = _towards(normals, np.asarray(viewpoint, float) - cloud.points)
    else:
        normals = _orient_consistently(cloud.points, normals, k)
        away = np.einsum("ij,ij->i", normals, cloud.points - cloud.points.mean(axis=0))
        decisive = np.mean(np.sign(away)) if len(away) else 0.0
        if orient == "outward" or abs(decisive) > 0.5:
            normals = normals if decisive >= 0 else -normals
        else:
            normals = _towards(normals, np.asarray(viewpoint, float) - cloud.points)
    return replace(cloud, normals=normals)


def _towards(normals: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Each normal flipped to make a non-negative angle with its direction."""
    return normals * np.where(np.einsum("ij,ij->i", normals, directions) < 0, -1.0, 1.0)[:, None]


def _orient_consistently(points: np.ndarray, normals: np.ndarray, k: int, max_points: int = 40000):
    """Normals flipped to agree with their neighbours over the whole surface (Open3D's
    tangent-plane MST on a thinned copy; each point follows its nearest thinned point)."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(0)
    index = np.arange(len(points)) if len(points) <= max_points else np.sort(
        rng.choice(len(points), max_points, replace=False))
    # A whisker of jitter: Open3D builds the graph with Qhull, which refuses exactly cospherical
    # or coplanar input (a generated sphere, a perfect plate).
    extent = float(np.ptp(points, axis=0).max()) or 1.0
    jitter = rng.normal(0.0, 1e-7 * extent, (len(index), 3))
    thin = to_open3d(points[index] + jitter, normals[index])
    thin.orient_normals_consistent_tangent_plane(max(k, 10))
    thin_normals = np.asarray(thin.normals)
    if len(index) == len(points):
        return thin_normals.copy()
    _, nearest = cKDTree(points[index]).query(points, k=1, workers=-1)
    return _towards(normals, thin_normals[nearest])


def smooth_bilateral(cloud: Cloud, radius_mm: float, sigma_height_mm: float | None = None,
                     sigma_angle_deg: float = 20.0, k: int = 32, iterations: int = 1,
                     chunk: int = 200_000) -> Cloud:
    """Edge-preserving smoothing: each point moves along its normal by the weighted mean height of
    its neighbours above its tangent plane (bilateral filter on heights, Fleishman et al. 2003).
    Weights: Gaussian in distance (sigma ``radius_mm``/2, neighbours beyond ``radius_mm``
    ignored), in height (sigma ``sigma_height_mm``: about the scanner noise; None: 1.5 times the
    robust spread of the heights) and in normal angle (sigma ``sigma_angle_deg``), so points
    across an edge or a step do not pull. Scanner frame, mm; normals are estimated when missing."""
    from scipy.spatial import cKDTree

    cloud = estimate_normals(cloud) if cloud.normals is None else cloud
    points, normals = cloud.points.copy(), cloud.normals
    sigma_c2 = 2.0 * (radius_mm / 2.0) ** 2
    cos_sigma = 1.0 - np.cos(np.radians(sigma_angle_deg))
    k = min(k, len(points))
    for _ in range(iterations):
        tree = cKDTree(points)
        moved = np.empty_like(points)
        for start in range(0, len(points), chunk):
            p, n = points[start:start + chunk], normals[start:start + chunk]
            dist, nb = tree.query(p, k=k, distance_upper_bound=radius_mm, workers=-1)
            valid = np.isfinite(dist)
            nb = np.where(valid, nb, 0)
            offset = points[nb] - p[:, None, :]
            height = np.einsum("ijk,ik->ij", offset, n)
            if sigma_height_mm is None:
                sigma_h = 1.5 * 1.4826 * np.median(np.abs(height[valid])) + 1e-9
            else:
                sigma_h = sigma_height_mm
            agreement = 1.0 - np.abs(np.einsum("ijk,ik->ij", normals[nb], n))
            weight = (np.exp(-np.where(valid, dist, 0.0) ** 2 / sigma_c2)
                      * np.exp(-height ** 2 / (2 * sigma_h ** 2))
                      * np.exp(-(agreement / cos_sigma) ** 2) * valid)
            shift = (weight * height).sum(axis=1) / np.maximum(weight.sum(axis=1), 1e-12)
            moved[start:start + chunk] = p + shift[:, None] * n
        points = moved
    return replace(cloud, points=points)


def remove_dominant_plane(cloud: Cloud, distance_mm: float, iterations: int = 2000, seed: int = 0) -> Cloud:
    """Drop the points within ``distance_mm`` of the plane that holds the most points (RANSAC,
    Open3D): the table or fixture plate a part stands on, before the part is registered."""
    o3d = open3d_quiet()

    o3d.utility.random.seed(seed)
    _, index = to_open3d(cloud.points).segment_plane(distance_threshold=float(distance_mm), ransac_n=3,
                                                     num_iterations=iterations)
    keep = np.ones(len(cloud), bool)
    keep[np.asarray(index, np.int64)] = False
    return cloud.subset(keep)
