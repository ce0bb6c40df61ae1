"""Cell calibration: the torch TCP, the scanner-to-robot frame, and the record that keeps them.

In: flange poses touching one fixed tip (KUKA {X,Y,Z,A,B,C} in the robot base frame), markers
measured in the scanner frame and touched in the robot base frame. Out: the tool frame (TCP in
the flange frame, KUKA $TOOL / TOOL_DATA) and the scanner frame in robot base coordinates (KUKA
$BASE / BASE_DATA), each with residuals, its conditioning in words, and the one bad pose or wrong
marker it found and left out. Marker centres from a scan are found in :mod:`.markers` (re-exported
here). Lengths mm, angles degrees.

Frames: ``tool`` maps tool coordinates to flange coordinates (p_flange = R_6T p_tool + t); the
tool frame has Z along the torch, pointing to the work (the paper's convention, as in
:mod:`.program`). ``frame`` maps scanner coordinates to robot base coordinates (q = R p + t).
"""
from __future__ import annotations

import csv
import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from .errors import DegenerateInputError, InputFileError, RemanuError
from .frames import Frame, tool_direction_turn
from .markers import (BallCriteria, Marker, find_markers, find_markers_in_file,  # noqa: F401
                      fit_sphere, markers_summary_lines, markers_to_json)

#: R_0T of the paper's orientation step: the torch perpendicular to a plane parallel to base XY,
#: tool Z pointing down (a 180 deg turn about base X).
TOOL_DOWN_IN_BASE = np.diag([1.0, -1.0, -1.0])



# --- input files ---------------------------------------------------------------------------------
def _read_numeric_csv(path, columns: tuple[str, ...], label: str | None = None):
    """Rows of a CSV file whose header names ``columns`` (and ``label``), case-insensitive.

    Blank lines and lines starting with ``#`` are skipped; extra columns are ignored; ``,`` or
    ``;`` separate fields. Returns (labels or None, values (n, len(columns)) float, line numbers).
    Every problem raises :class:`InputFileError` naming the file, the line and the column.
    """
    path = Path(path)
    if not path.is_file():
        raise InputFileError(path, "no such file")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise InputFileError(path, "not a text (CSV) file") from None
    lines = [(no, line) for no, line in enumerate(text.splitlines(), 1)
             if line.strip() and not line.lstrip().startswith("#")]
    wanted = ((label,) if label else ()) + tuple(columns)
    if not lines:
        raise InputFileError(path, f"the file is empty (expected a header {','.join(wanted)})")
    header_no, header_line = lines[0]
    delimiter = ";" if header_line.count(";") > header_line.count(",") else ","
    rows = list(csv.reader([line for _, line in lines], delimiter=delimiter))
    header = [h.strip().lower() for h in rows[0]]
    missing = [c for c in wanted if c not in header]
    if missing:
        raise InputFileError(path, f"line {header_no}: the header must name the columns "
                                   f"{','.join(wanted)}; {','.join(missing)} missing "
                                   f"(found {header_line.strip()!r})")
    index = [header.index(c) for c in wanted]
    labels, values, line_numbers = [], [], []
    for (no, _), fields in zip(lines[1:], rows[1:]):
        if len(fields) <= max(index):
            raise InputFileError(path, f"line {no}: {len(fields)} fields, expected {len(header)} "
                                       f"({','.join(header)})")
        if label:
            name = fields[index[0]].strip()
            if not name:
                raise InputFileError(path, f"line {no}: empty {label}")
            labels.append(name)
        row = []
        for column, i in zip(columns, index[1:] if label else index):
            try:
                value = float(fields[i])
            except ValueError:
                raise InputFileError(path, f"line {no}, column {column}: {fields[i].strip()!r} "
                                           "is not a number") from None
            if not np.isfinite(value):
                raise InputFileError(path, f"line {no}, column {column}: {fields[i].strip()} is "
                                           "not a finite number")
            row.append(value)
        values.append(row)
        line_numbers.append(no)
    if not values:
        raise InputFileError(path, "no data rows after the header")
    return (labels if label else None), np.array(values, dtype=float), line_numbers


def read_poses_csv(path) -> list[Frame]:
    """Flange poses from a CSV with header ``x,y,z,a,b,c`` (mm, KUKA degrees, robot base frame)."""
    _, values, _ = _read_numeric_csv(path, ("x", "y", "z", "a", "b", "c"))
    return [Frame.from_kuka(*row) for row in values]


def read_markers_csv(path) -> dict[str, np.ndarray]:
    """Marker centres from a CSV with header ``id,x,y,z`` (mm): {id: (3,) array}, in file order.
    An id given twice is an error (rows are matched by id between files)."""
    ids, values, line_numbers = _read_numeric_csv(path, ("x", "y", "z"), label="id")
    first_line: dict[str, int] = {}
    for marker_id, no in zip(ids, line_numbers):
        if marker_id in first_line:
            raise InputFileError(path, f"line {no}: marker id {marker_id!r} appears twice "
                                       f"(first on line {first_line[marker_id]})")
        first_line[marker_id] = no
    return {marker_id: row for marker_id, row in zip(ids, values)}


# --- one wrong item among many: leave one out -----------------------------------------------------
@dataclass(frozen=True)
class OutlierTest:
    """When leaving one item (pose, marker) out counts as finding a wrong one.

    The candidate is the item whose removal lowers the RMS residual most. It is wrong when that
    RMS drops at least ``rms_ratio`` times, and its own residual against the others' solution is
    too large to be noise: |e|^2 / (3 sigma^2 k) > F(3, dof) at ``significance`` / n (Bonferroni
    over the n candidates), sigma^2 the others' residual variance per coordinate, k how much the
    others' solution inflates the expected residual at that item (an externally studentised
    residual), and at least ``floor_mm``. Tested from ``min_count`` items on.
    """

    min_count: int = 5
    rms_ratio: float = 1.5
    significance: float = 0.001
    floor_mm: float = 0.05


@dataclass(frozen=True)
class Outlier:
    """The item left out: its index, its residual against the others' solution (mm), the RMS
    residual of the solution with all items and without it (mm), and the test statistic with its
    critical value (F distribution, 3 and dof degrees of freedom)."""

    index: int
    residual_mm: float
    rms_with_mm: float
    rms_without_mm: float
    statistic: float
    critical: float


def _rms(values) -> float:
    values = np.asarray(values, float)
    return float(np.sqrt(np.mean(values ** 2))) if values.size else 0.0


def find_one_outlier(residuals_mm, fit_without, unknowns: int,
                     test: OutlierTest = OutlierTest()) -> Outlier | None:
    """Leave-one-out search for one wrong item among items of 3 equations each.

    ``residuals_mm`` (n,): residual norms of all items under the solution from all of them;
    ``unknowns``: parameters of the solution. ``fit_without(keep)`` solves from the items where
    the (n,) mask ``keep`` is True and returns ((n,) residual norms of all items under that
    solution, (n,) inflation k_i >= 1 of the expected squared residual of a left-out item i), or
    None when the kept items cannot determine a solution. A plain residual threshold would miss a
    wrong item that pulls the solution towards itself; leaving it out shows it.
    """
    # The F distribution's quantile from scipy.special (fdtri, what scipy.stats.f.ppf calls):
    # importing scipy.stats takes 0.26 s, a fifth of a re-plan's registration on the command line.
    from scipy.special import fdtri

    residuals_mm = np.asarray(residuals_mm, float)
    n = len(residuals_mm)
    dof = 3 * (n - 1) - unknowns
    if n < test.min_count or dof < 1:
        return None
    best = None
    for i in range(n):
        keep = np.arange(n) != i
        fitted = fit_without(keep)
        if fitted is None:
            continue
        rms_without = _rms(fitted[0][keep])
        if best is None or rms_without < best[1]:
            best = (i, rms_without, fitted)
    if best is None:
        return None
    i, rms_without, (residuals, inflation) = best
    sigma2 = float(np.sum(np.delete(residuals, i) ** 2)) / dof
    with np.errstate(divide="ignore"):
        statistic = float(residuals[i] ** 2 / (3.0 * sigma2 * inflation[i]))
    critical = float(fdtri(3, dof, 1.0 - test.significance / n))
    outlier = Outlier(i, float(residuals[i]), _rms(residuals_mm), rms_without, statistic, critical)
    if (outlier.rms_with_mm >= test.rms_ratio * rms_without and statistic > critical
            and outlier.residual_mm >= test.floor_mm):
        return outlier
    return None


# --- TCP: position from a pivot, orientation from a reference plane --------------------------------
@dataclass(frozen=True)
class PivotConditioning:
    """How well a set of flange orientations determines the tip offset.

    ``axes`` (3, 3): orthonormal flange-frame directions as rows, weakest first; ``tilt_deg`` (3,):
    how much the poses tilt each (twice the arcsine of the RMS scatter of that flange direction
    in base; 0 when the poses rotate about it only); ``information`` (3,): eigenvalues of the
    tip offset's normal matrix after eliminating the apex, n (I - R_mean^T R_mean).
    """

    axes: np.ndarray
    tilt_deg: np.ndarray
    information: np.ndarray

    @property
    def weak_axis(self) -> np.ndarray:
        return self.axes[0]

    @property
    def weak_axis_name(self) -> str:
        return flange_direction_name(self.axes[0])


def flange_direction_name(direction) -> str:
    """"flange X" (Y, Z) for a unit vector within 10 deg of that axis, else the vector itself."""
    u = np.asarray(direction, float)
    k = int(np.argmax(np.abs(u)))
    if abs(u[k]) >= np.cos(np.radians(10.0)):
        return f"flange {'XYZ'[k]} axis"
    u = u * np.sign(u[k])
    return f"flange direction ({u[0]:.2f}, {u[1]:.2f}, {u[2]:.2f})"


def pivot_conditioning(rotations: np.ndarray) -> PivotConditioning:
    """Conditioning of the tip offset from (n, 3, 3) flange rotations (flange -> base).

    Eliminating the apex q from [R_i  -I][t; q] = -p_i leaves sum_i (R_i - R_mean)^T (R_i - R_mean)
    = n (I - R_mean^T R_mean) as the normal matrix of t, so the right singular vectors of the mean
    rotation matrix are the principal directions, the one with the largest singular value (the
    direction the poses leave most nearly fixed in base) the weakest.
    """
    rotations = np.asarray(rotations, float)
    n = len(rotations)
    _, s, vt = np.linalg.svd(rotations.mean(axis=0))
    scatter = np.sqrt(np.clip(1.0 - s ** 2, 0.0, 1.0))  # RMS |R_i u - mean_j R_j u| per direction
    return PivotConditioning(axes=vt, tilt_deg=np.degrees(2.0 * np.arcsin(scatter)),
                             information=n * scatter ** 2)


def _refuse_degenerate_pivot(conditioning: PivotConditioning, n: int, min_tilt_deg: float) -> None:
    tilt = conditioning.tilt_deg
    if tilt[-1] < min_tilt_deg:
        raise DegenerateInputError(
            f"the {n} flange poses all have nearly the same orientation (they vary by "
            f"{tilt[-1]:.3f} deg): the TCP cannot be found; touch the tip with the torch tilted "
            "20 to 45 deg in different directions")
    if tilt[0] < min_tilt_deg:
        raise DegenerateInputError(
            f"the flange poses rotate only about the {conditioning.weak_axis_name} (its "
            f"direction varies by {tilt[0]:.3f} deg), so the TCP along it is undetermined; add "
            "poses with the torch tilted about another axis")


def _pivot_system(rotations: np.ndarray) -> np.ndarray:
    """(n, 3, 6) blocks [R_i  -I] of the pivot equations [R_i  -I][t; q] = -p_i."""
    return np.concatenate([rotations, np.broadcast_to(-np.eye(3), (len(rotations), 3, 3))], axis=2)


@dataclass(frozen=True)
class _PivotSolution:
    tip_offset: np.ndarray       # t (3,), flange frame, mm
    tip_in_base: np.ndarray      # q (3,), base frame, mm
    singular_values: np.ndarray  # (6,) of the stacked system [R_i  -I]
    unit_covariance: np.ndarray  # (6, 6) (A^T A)^-1: covariance of [t; q] per unit noise variance


def _solve_pivot(rotations: np.ndarray, positions: np.ndarray) -> _PivotSolution:
    """Least squares of [R_i  -I][t; q] = -p_i over all poses, by SVD of the (3n, 6) system."""
    u, s, vt = np.linalg.svd(_pivot_system(rotations).reshape(-1, 6), full_matrices=False)
    x = vt.T @ ((u.T @ -positions.reshape(-1)) / s)
    return _PivotSolution(x[:3], x[3:], s, (vt.T / s ** 2) @ vt)


def _pivot_residuals(rotations, positions, tip_offset, tip_in_base) -> np.ndarray:
    """(n,) distances (mm, base frame) from each pose's tip R_i t + p_i to the apex q."""
    return np.linalg.norm(rotations @ tip_offset + positions - tip_in_base, axis=1)


@dataclass(frozen=True, eq=False)
class TcpCalibration:
    """Result of :func:`calibrate_tcp`.

    ``tool``: the tool frame in the flange frame (translation: the TCP, mm; rotation: R_6T, the
    identity when the orientation was not calibrated). ``tip_in_base``: the fixed tip (base frame,
    mm). ``residuals_mm`` (n,): per input pose, the distance of its tip from ``tip_in_base``;
    ``used`` (n,) marks the poses the solution is from (all but a bad pose).
    """

    tool: Frame
    tip_in_base: np.ndarray
    residuals_mm: np.ndarray
    used: np.ndarray
    singular_values: np.ndarray
    conditioning: PivotConditioning
    tcp_std_mm: np.ndarray
    weak_std_mm: float
    orientation: str | None = None
    bad_pose: Outlier | None = None
    notes: tuple[str, ...] = ()

    @property
    def poses(self) -> int:
        return len(self.residuals_mm)

    @property
    def rms_mm(self) -> float:
        return _rms(self.residuals_mm[self.used])

    @property
    def max_residual_mm(self) -> float:
        return float(self.residuals_mm[self.used].max())

    @property
    def condition_number(self) -> float:
        """Of the stacked system [R_i  -I] (singular values: largest over smallest)."""
        return float(self.singular_values[0] / self.singular_values[-1])

    @property
    def orientation_known(self) -> bool:
        return self.orientation is not None

    @property
    def suspect_pose(self) -> int | None:
        """1-based number (CSV row order) of the bad pose left out, or None."""
        return None if self.bad_pose is None else self.bad_pose.index + 1

    def tool_data(self, tool_direction: str = "z") -> Frame:
        """The frame for KUKA TOOL_DATA: ``tool`` itself for tool direction Z (this project's
        $TOOL convention), or turned so that tool X is the torch axis for a controller whose tool
        direction is X (its default). Without a calibrated orientation, A, B, C stay 0."""
        turn = tool_direction_turn(tool_direction)
        if not self.orientation_known:
            return self.tool
        return self.tool @ turn

    def conditioning_words(self) -> str:
        c = self.conditioning
        quality = ("well conditioned" if self.condition_number < 10 else
                   "fair" if self.condition_number < 50 else "poorly conditioned")
        return (f"condition number {self.condition_number:.1f} ({quality}): the weakest direction "
                f"is the {c.weak_axis_name}, which the poses tilt by {c.tilt_deg[0]:.1f} deg; "
                f"TCP along it +-{self.weak_std_mm:.3f} mm (1 sigma from the residuals)")

    def to_json(self) -> dict:
        x, y, z, a, b, c = self.tool.to_kuka()
        tcp = {"x": x, "y": y, "z": z, "a": None, "b": None, "c": None}
        if self.orientation_known:
            tcp.update(a=a, b=b, c=c)
        return {
            "tcp": tcp,
            "tip_in_base": self.tip_in_base.tolist(),
            "rms_mm": self.rms_mm,
            "max_residual_mm": self.max_residual_mm,
            "residuals_mm": self.residuals_mm.tolist(),
            "poses": self.poses,
            "poses_used": int(self.used.sum()),
            "suspect_pose": self.suspect_pose,
            "suspect_residual_mm": None if self.bad_pose is None else self.bad_pose.residual_mm,
            "rms_with_suspect_mm": None if self.bad_pose is None else self.bad_pose.rms_with_mm,
            "condition_number": self.condition_number,
            "weak_direction_in_flange": self.conditioning.weak_axis.tolist(),
            "weak_direction": self.conditioning.weak_axis_name,
            "tilt_deg": self.conditioning.tilt_deg.tolist(),
            "tcp_std_mm": self.tcp_std_mm.tolist(),
            "conditioning": self.conditioning_words(),
            "orientation": self.orientation,
            "tool_matrix": self.tool.matrix.tolist(),
            "notes": list(self.notes),
        }

    def summary_lines(self, tool_number: int = 1, tool_direction: str = "z") -> list[str]:
        x, y, z, a, b, c = self.tool.to_kuka()
        used = int(self.used.sum())
        lines = [f"TCP from {self.poses} flange poses"
                 + (f" ({used} used)" if used < self.poses else ""),
                 f"  TCP in the flange frame: X {x:.4f}  Y {y:.4f}  Z {z:.4f} mm",
                 (f"  tool orientation in the flange frame: A {a:.4f}  B {b:.4f}  C {c:.4f} deg "
                  f"({self.orientation})") if self.orientation_known else
                 "  tool orientation: not calibrated (give --plane-pose); A, B, C kept 0",
                 "  tip in base: X {:.4f}  Y {:.4f}  Z {:.4f} mm".format(*self.tip_in_base),
                 f"  residuals: RMS {self.rms_mm:.4f} mm, max {self.max_residual_mm:.4f} mm; "
                 "per pose: " + " ".join(f"{r:.4f}" for r in self.residuals_mm),
                 "  " + self.conditioning_words()]
        if self.bad_pose is not None:
            bad = self.bad_pose
            lines.append(f"  pose {self.suspect_pose} looks bad (recorded without touching the "
                         f"tip?): {bad.residual_mm:.3f} mm from the others' tip; RMS "
                         f"{bad.rms_with_mm:.3f} mm with it, {bad.rms_without_mm:.4f} mm without: "
                         "solved without it")
        lines += [f"  note: {note}" for note in self.notes]
        kx, ky, kz, ka, kb, kc = self.tool_data(tool_direction).to_kuka()
        lines.append(f"TOOL_DATA[{tool_number}]={{X {kx:.4f},Y {ky:.4f},Z {kz:.4f},"
                     f"A {ka:.4f},B {kb:.4f},C {kc:.4f}}}   ; $config.dat, tool direction "
                     f"{tool_direction.upper()}")
        return lines


def tool_orientation(plane_pose: Frame, plane_normal=None) -> tuple[np.ndarray, str]:
    """R_6T (3, 3) from the flange pose with the torch perpendicular to a reference plane.

    Plane parallel to base XY (``plane_normal`` None or +Z): R_6T = R_06^T diag(1, -1, -1) exactly
    (tool Z pointing down). Any other plane: tool Z = -normal (base frame, normal pointing away
    from the table, towards the robot); the turn about the torch axis is not determined by the
    plane, so R_0T is the rotation with that Z closest to the parallel case (the smallest turn
    taking -Z to -normal, applied to diag(1, -1, -1)). Returns R_6T and a description.
    """
    parallel = (plane_pose.rotation.T @ TOOL_DOWN_IN_BASE,
                "torch perpendicular to a plane parallel to base XY")
    if plane_normal is None:
        return parallel
    normal = np.asarray(plane_normal, float).reshape(3)
    length = np.linalg.norm(normal)
    if not np.isfinite(length) or length < 1e-9:
        raise RemanuError("the reference plane normal must be a non-zero vector, "
                          f"got {normal.tolist()}")
    normal = normal / length
    down = TOOL_DOWN_IN_BASE[:, 2]
    axis = np.cross(down, -normal)
    angle = np.arctan2(np.linalg.norm(axis), np.dot(down, -normal))
    if angle < 1e-12:
        return parallel
    if np.pi - angle < 1e-9:  # tool Z up: any axis in base XY is as close; turn about base X
        axis = np.array([1.0, 0.0, 0.0])
    turn = Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle).as_matrix()
    return (plane_pose.rotation.T @ turn @ TOOL_DOWN_IN_BASE,
            f"torch perpendicular to the plane with normal ({normal[0]:.4f}, {normal[1]:.4f}, "
            f"{normal[2]:.4f}); the turn about the torch axis is not measured: chosen closest to "
            "the parallel-plane case")


def calibrate_tcp(flange_poses, plane_pose: Frame | None = None, plane_normal=None, *,
                  min_tilt_deg: float = 1.0,
                  outlier_test: OutlierTest = OutlierTest()) -> TcpCalibration:
    """The torch TCP from >= 3 flange poses (base frame) touching one fixed tip.

    Position: t (flange frame) and the apex q (base frame) together in least squares,
    [R_i  -I][t; q] = -p_i. Among >= 5 poses one bad pose (not touching the tip) is found by
    leaving one out and the TCP is solved without it. Orientation (optional): from ``plane_pose``,
    the flange pose with the torch perpendicular to the reference plane, see
    :func:`tool_orientation`. Raises :class:`DegenerateInputError` for sets that cannot determine
    the TCP (fewer than 3 poses, orientations alike or differing by turns about one axis only,
    i.e. tilting no flange direction by ``min_tilt_deg``).
    """
    flange_poses = list(flange_poses)
    n = len(flange_poses)
    if n < 3:
        raise DegenerateInputError(f"TCP calibration needs at least 3 flange poses touching the "
                                   f"fixed tip, got {n}")
    if plane_normal is not None and plane_pose is None:
        raise RemanuError("a reference plane normal needs the plane pose too (the flange pose "
                          "with the torch perpendicular to that plane)")
    rotations = np.stack([f.rotation for f in flange_poses])
    positions = np.stack([f.translation for f in flange_poses])
    _refuse_degenerate_pivot(pivot_conditioning(rotations), n, min_tilt_deg)

    blocks = _pivot_system(rotations)

    def residuals_without(keep):
        if pivot_conditioning(rotations[keep]).tilt_deg[0] < min_tilt_deg:
            return None
        s = _solve_pivot(rotations[keep], positions[keep])
        # a left-out pose's residual has covariance sigma^2 (I + A_i C A_i^T)
        inflation = 1.0 + np.einsum("nij,jk,nik->n", blocks, s.unit_covariance, blocks) / 3.0
        return _pivot_residuals(rotations, positions, s.tip_offset, s.tip_in_base), inflation

    used = np.ones(n, bool)
    bad_pose = find_one_outlier(residuals_without(used)[0], residuals_without, 6, outlier_test)
    if bad_pose is not None:
        used[bad_pose.index] = False
    conditioning = pivot_conditioning(rotations[used])
    solution = _solve_pivot(rotations[used], positions[used])
    residuals = _pivot_residuals(rotations, positions, solution.tip_offset, solution.tip_in_base)

    # covariance of t: sigma^2 N^-1, sigma^2 per coordinate from the residuals (3m - 6 dof)
    m = int(used.sum())
    sigma2 = float(np.sum(residuals[used] ** 2)) / (3 * m - 6)
    information = np.maximum(conditioning.information, np.finfo(float).tiny)
    covariance = (conditioning.axes.T / information) @ conditioning.axes * sigma2
    notes = []
    if conditioning.tilt_deg[0] < 10.0:
        notes.append(f"the poses tilt the {conditioning.weak_axis_name} by "
                     f"{conditioning.tilt_deg[0]:.1f} deg only; tilt the torch more about other "
                     "axes for an accurate TCP")

    rotation, orientation = np.eye(3), None
    if plane_pose is not None:
        rotation, orientation = tool_orientation(plane_pose, plane_normal)
        tool_axis_in_base = plane_pose.rotation @ rotation[:, 2]
        reach_in_base = plane_pose.rotation @ solution.tip_offset
        if np.dot(tool_axis_in_base, reach_in_base) < 0:
            notes.append("at the plane pose the tool Z axis points from the tip back towards the "
                         "flange: check the plane normal's sign (it points away from the table)")
    return TcpCalibration(
        tool=Frame.from_rt(rotation, solution.tip_offset), tip_in_base=solution.tip_in_base,
        residuals_mm=residuals, used=used, singular_values=solution.singular_values,
        conditioning=conditioning, tcp_std_mm=np.sqrt(np.diag(covariance)),
        weak_std_mm=float(np.sqrt(sigma2 / information[0])), orientation=orientation,
        bad_pose=bad_pose, notes=tuple(notes))


# --- scanner-to-robot frame --------------------------------------------------------------------------
def fit_rigid_transform(source: np.ndarray, target: np.ndarray) -> Frame:
    """The rigid transform (R, t) minimising sum |R p_i + t - q_i|^2 over matched (n, 3) points
    ``source`` p and ``target`` q: SVD of the cross-covariance (Kabsch/Arun) with Umeyama's
    reflection guard diag(1, 1, det), so R is a rotation even for noisy, nearly planar sets."""
    p = np.asarray(source, float)
    q = np.asarray(target, float)
    p_mean, q_mean = p.mean(axis=0), q.mean(axis=0)
    u, _, vt = np.linalg.svd((q - q_mean).T @ (p - p_mean))
    guard = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt)) or 1.0])
    rotation = u @ guard @ vt
    return Frame.from_rt(rotation, q_mean - rotation @ p_mean)


def similarity_scale(source: np.ndarray, target: np.ndarray) -> float:
    """Umeyama's least-squares scale s of q = s R p + t: a check for units or scanner scale."""
    p = np.asarray(source, float) - np.mean(source, axis=0)
    q = np.asarray(target, float) - np.mean(target, axis=0)
    u, singular, vt = np.linalg.svd(q.T @ p)
    d = np.array([1.0, 1.0, np.sign(np.linalg.det(u @ vt)) or 1.0])
    return float(np.sum(singular * d) / np.sum(p ** 2))


def expected_fre(fle_mm: float, markers: int) -> float:
    """RMS fiducial registration error expected for localisation error ``fle_mm`` (RMS, 3D):
    <FRE^2> = (1 - 2/N) FLE^2 (Fitzpatrick, West & Maurer 1998)."""
    return float(fle_mm * np.sqrt(max(1.0 - 2.0 / markers, 0.0)))


def fle_from_fre(fre_mm: float, markers: int) -> float:
    """FLE (RMS, 3D) estimated from an observed RMS FRE by inverting :func:`expected_fre`."""
    return float(fre_mm / np.sqrt(1.0 - 2.0 / markers)) if markers > 2 else float("inf")


def expected_tre(fiducials: np.ndarray, targets, fle_mm: float) -> np.ndarray | float:
    """RMS target registration error (mm) at ``targets`` ((3,) or (m, 3), the fiducials' frame).

    <TRE^2(r)> = (FLE^2 / N) (1 + 1/3 sum_k d_k^2 / f_k^2), d_k the target's distance from the
    fiducials' principal axis k (through their centroid), f_k the fiducials' RMS distance from it
    (Fitzpatrick, West & Maurer 1998). Infinite for collinear fiducials.
    """
    fiducials = np.asarray(fiducials, float)
    targets = np.asarray(targets, float)
    centroid = fiducials.mean(axis=0)
    _, _, axes = np.linalg.svd(fiducials - centroid)

    def squared_axis_distances(points):  # (..., 3): squared distance from each principal axis
        local = (points - centroid) @ axes.T
        return np.sum(local ** 2, axis=-1, keepdims=True) - local ** 2

    f2 = squared_axis_distances(fiducials).mean(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = squared_axis_distances(targets) / f2
    tre = fle_mm * np.sqrt((1.0 + ratio.sum(axis=-1) / 3.0) / len(fiducials))
    return float(tre) if tre.ndim == 0 else tre


def _refuse_degenerate_markers(ids, points: np.ndarray, where: str, min_spread_mm: float) -> None:
    """Coincident or collinear markers cannot fix the rotation: one actionable line."""
    gaps = np.linalg.norm(points[:, None] - points[None], axis=2)
    gaps[np.diag_indices(len(points))] = np.inf
    i, j = np.unravel_index(np.argmin(gaps), gaps.shape)
    if gaps[i, j] < min_spread_mm:
        raise DegenerateInputError(f"markers {ids[i]} and {ids[j]} coincide in the {where} "
                                   f"({gaps[i, j]:.3g} mm apart): check the ids and coordinates")
    singular = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
    off_line = float(np.sqrt(np.sum(singular[1:] ** 2) / len(points)))
    if off_line < min_spread_mm:
        raise DegenerateInputError(
            f"markers {', '.join(ids)} are collinear in the {where} ({off_line:.3g} mm RMS off "
            "their common line): the rotation about that line is undetermined; use >= 3 markers "
            "not on one line, spread around the defect")


def _marker_dict(markers) -> dict[str, np.ndarray]:
    if isinstance(markers, dict):
        return {str(k): np.asarray(v, float).reshape(3) for k, v in markers.items()}
    return {m.id: np.asarray(m.centre, float) for m in markers}


@dataclass(frozen=True, eq=False)
class FrameCalibration:
    """Result of :func:`calibrate_frame`.

    ``frame`` maps scanner coordinates to robot base coordinates (q = R p + t; KUKA BASE).
    ``ids`` the markers found in both files, ``scanner_points`` (n, 3) their scanner coordinates,
    ``residuals_mm`` (n,) |R p + t - q| per marker, ``inliers`` (n,) the ones solved from.
    ``fle_mm`` the fiducial localisation error (RMS, 3D), given or estimated from the FRE;
    ``tre_mm`` the expected RMS target registration error at ``tre_target`` (scanner frame).
    """

    frame: Frame
    ids: tuple[str, ...]
    scanner_points: np.ndarray
    residuals_mm: np.ndarray
    inliers: np.ndarray
    fle_mm: float
    fle_given: bool
    tre_mm: float
    tre_target: np.ndarray
    tre_at_what: str
    scale: float
    outlier: Outlier | None = None
    scanner_only: tuple[str, ...] = ()
    robot_only: tuple[str, ...] = ()
    notes: tuple[str, ...] = field(default=())

    @property
    def rms_mm(self) -> float:
        """RMS fiducial registration error over the inliers (mm)."""
        return _rms(self.residuals_mm[self.inliers])

    @property
    def outliers(self) -> list[str]:
        return [self.ids[i] for i in np.flatnonzero(~self.inliers)]

    def tre_at(self, targets) -> np.ndarray | float:
        """Expected RMS TRE (mm) at (3,) or (m, 3) points given in the scanner frame."""
        return expected_tre(self.scanner_points[self.inliers], targets, self.fle_mm)

    def to_json(self) -> dict:
        return {
            "base": self.frame.to_dict(),
            "matrix": self.frame.matrix.tolist(),
            "rms_mm": self.rms_mm,
            "residuals_mm": {i: float(r) for i, r in zip(self.ids, self.residuals_mm)},
            "outliers": self.outliers,
            "tre_mm": self.tre_mm,
            "tre_target": self.tre_target.tolist(),
            "tre_at": self.tre_at_what,
            "fle_mm": self.fle_mm,
            "fle_source": "given" if self.fle_given else "estimated from the FRE",
            "markers_used": int(self.inliers.sum()),
            "outlier_residual_mm": None if self.outlier is None else self.outlier.residual_mm,
            "rms_with_outlier_mm": None if self.outlier is None else self.outlier.rms_with_mm,
            "scale": self.scale,
            "unmatched": {"scanner_only": list(self.scanner_only),
                          "robot_only": list(self.robot_only)},
            "notes": list(self.notes),
        }

    def summary_lines(self, base_number: int = 1) -> list[str]:
        used = [i for i, keep in zip(self.ids, self.inliers) if keep]
        x, y, z, a, b, c = self.frame.to_kuka()
        lines = [f"scanner -> robot base from {len(used)} markers ({', '.join(used)})",
                 f"  origin of the scanner frame in base: X {x:.4f}  Y {y:.4f}  Z {z:.4f} mm; "
                 f"A {a:.4f}  B {b:.4f}  C {c:.4f} deg",
                 "  residuals (mm): "
                 + "  ".join(f"{i} {r:.4f}" for i, r in zip(self.ids, self.residuals_mm)),
                 f"  FRE {self.rms_mm:.4f} mm RMS; FLE {self.fle_mm:.4f} mm "
                 f"({'given' if self.fle_given else 'estimated from the FRE'})",
                 f"  expected error at {self.tre_at_what} "
                 f"({', '.join(f'{v:.1f}' for v in self.tre_target)} in the scanner frame): "
                 f"TRE {self.tre_mm:.4f} mm RMS (Fitzpatrick, West & Maurer 1998)"]
        if self.outlier is not None:
            wrong = self.outlier
            lines.append(f"  marker {self.ids[wrong.index]} looks wrong: {wrong.residual_mm:.3f} mm "
                         f"off the others' transform; RMS {wrong.rms_with_mm:.3f} mm with it, "
                         f"{wrong.rms_without_mm:.4f} mm without: solved without it")
        if self.scanner_only:
            lines.append(f"  only in the scanner file (not used): {', '.join(self.scanner_only)}")
        if self.robot_only:
            lines.append(f"  only in the robot file (not used): {', '.join(self.robot_only)}")
        lines += [f"  note: {note}" for note in self.notes]
        lines.append(f"BASE_DATA[{base_number}]={{X {x:.4f},Y {y:.4f},Z {z:.4f},A {a:.4f},"
                     f"B {b:.4f},C {c:.4f}}}   ; $config.dat, relative to $WORLD (= the robot "
                     "base on a default cell)")
        return lines


def calibrate_frame(scanner_markers, robot_markers, target=None, *, fle_mm: float | None = None,
                    min_spread_mm: float = 1.0,
                    outlier_test: OutlierTest = OutlierTest()) -> FrameCalibration:
    """Scanner frame -> robot base frame from >= 3 markers measured in both (matched by id).

    ``scanner_markers``, ``robot_markers``: {id: (3,) mm} (or lists of :class:`Marker`). Closed
    form SVD fit (:func:`fit_rigid_transform`); among >= 5 markers one wrong marker is found by
    leaving one out and the fit is made without it. ``target`` (3,) in the scanner frame, e.g.
    the defect, is where the expected TRE is reported (default: the markers' centroid); ``fle_mm``
    the marker localisation error if known (else estimated from the FRE). Raises
    :class:`DegenerateInputError` for fewer than 3 shared markers, coincident or collinear ones.
    """
    scanner = _marker_dict(scanner_markers)
    robot = _marker_dict(robot_markers)
    ids = tuple(i for i in scanner if i in robot)
    scanner_only = tuple(i for i in scanner if i not in robot)
    robot_only = tuple(i for i in robot if i not in scanner)
    if len(ids) < 3:
        unmatched = "; ".join(f"{what}: {', '.join(only)}" for what, only in
                              (("only in the scanner file", scanner_only),
                               ("only in the robot file", robot_only)) if only)
        raise DegenerateInputError(f"the frame needs >= 3 markers measured in both the scanner "
                                   f"and the robot file, got {len(ids)}"
                                   + (f" ({unmatched})" if unmatched else ""))
    p = np.stack([scanner[i] for i in ids])
    q = np.stack([robot[i] for i in ids])
    spread_p, spread_q = (np.sum((m - m.mean(axis=0)) ** 2) for m in (p, q))
    size_ratio = np.sqrt(spread_q / max(spread_p, 1e-300))
    if not 0.5 < size_ratio < 2.0:
        raise DegenerateInputError(f"the robot markers spread {size_ratio:.4g} times as far as the "
                                   "scanner markers: are the two files in different units? give "
                                   "both in mm")
    _refuse_degenerate_markers(ids, p, "scanner file", min_spread_mm)
    _refuse_degenerate_markers(ids, q, "robot file", min_spread_mm)

    def residuals_of(frame: Frame):
        return np.linalg.norm(frame.apply(p) - q, axis=1)

    def residuals_without(keep):
        singular = np.linalg.svd(p[keep] - p[keep].mean(axis=0), compute_uv=False)
        if np.sqrt(np.sum(singular[1:] ** 2) / keep.sum()) < min_spread_mm:
            return None
        # a left-out marker's residual: its own FLE plus the others' TRE there
        inflation = 1.0 + expected_tre(p[keep], p, 1.0) ** 2
        return residuals_of(fit_rigid_transform(p[keep], q[keep])), inflation

    inliers = np.ones(len(ids), bool)
    outlier = find_one_outlier(residuals_of(fit_rigid_transform(p, q)), residuals_without, 6,
                               outlier_test)
    if outlier is not None:
        inliers[outlier.index] = False
    frame = fit_rigid_transform(p[inliers], q[inliers])
    residuals = residuals_of(frame)
    scale = similarity_scale(p[inliers], q[inliers])
    notes = []
    if abs(scale - 1.0) > 0.01:
        notes.append(f"the robot markers are {scale:.4f} times as far apart as the scanner markers: "
                     "check the scanner's scale and the marker ids")
    m = int(inliers.sum())
    fle_given = fle_mm is not None
    if not fle_given:
        fle_mm = fle_from_fre(_rms(residuals[inliers]), m)
        if m == 3:
            notes.append("with 3 markers the FLE is poorly estimated from the FRE: give it if known")
    tre_target = p[inliers].mean(axis=0) if target is None else np.asarray(target, float).reshape(3)
    tre = expected_tre(p[inliers], tre_target, fle_mm)
    return FrameCalibration(
        frame=frame, ids=ids, scanner_points=p, residuals_mm=residuals, inliers=inliers,
        fle_mm=float(fle_mm), fle_given=fle_given, tre_mm=float(tre), tre_target=tre_target,
        tre_at_what="the marker centroid" if target is None else "the target", scale=scale,
        outlier=outlier, scanner_only=scanner_only, robot_only=robot_only, notes=tuple(notes))


# --- calibration record ------------------------------------------------------------------------------
RECORD_FORMAT = "remanu-calibration"


def write_calibration_record(path, tcp: TcpCalibration | Frame | None = None,
                             frame: FrameCalibration | Frame | None = None,
                             update: bool = True) -> None:
    """Write (atomically) a JSON calibration record: ``"tool"`` (TCP in the flange frame) and/or
    ``"base"`` (scanner frame in robot base), each {x, y, z, a, b, c} mm / deg, with the full
    calibration result beside it (``"tcp_calibration"``, ``"frame_calibration"``). With
    ``update``, an entry not given is kept from an existing record at ``path``. A tool whose
    orientation was not calibrated has a, b, c null."""
    path = Path(path)
    if tcp is None and frame is None:
        raise RemanuError("a calibration record needs a tool or a base frame")
    record = {"format": RECORD_FORMAT, "version": 1}
    if update and path.exists():
        old = _load_record(path)
        record.update({k: v for k, v in old.items() if k not in ("format", "version")})
    if tcp is not None:
        if isinstance(tcp, TcpCalibration):
            record["tcp_calibration"] = tcp.to_json()
            record["tool"] = record["tcp_calibration"]["tcp"]
        else:
            record.pop("tcp_calibration", None)
            record["tool"] = tcp.to_dict()
    if frame is not None:
        if isinstance(frame, FrameCalibration):
            record["frame_calibration"] = frame.to_json()
            record["base"] = record["frame_calibration"]["base"]
        else:
            record.pop("frame_calibration", None)
            record["base"] = frame.to_dict()
    text = json.dumps(record, indent=2) + "\n"
    fd, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def _load_record(path: Path) -> dict:
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputFileError(path, "no such file") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputFileError(path, f"not a JSON calibration record: {exc}") from None
    if not isinstance(record, dict) or ("tool" not in record and "base" not in record):
        raise InputFileError(path, "a calibration record holds \"tool\" and/or \"base\" "
                                   "({x, y, z, a, b, c})")
    return record


def _record_frame(path: Path, record: dict, key: str) -> Frame | None:
    entry = record.get(key)
    if entry is None:
        return None
    try:
        values = [entry[k] for k in "xyzabc"]
        values = [0.0 if v is None and k in "abc" else float(v) for k, v in zip("xyzabc", values)]
    except (KeyError, TypeError, ValueError):
        raise InputFileError(path, f"\"{key}\" must be {{x, y, z, a, b, c}} numbers (mm, deg), "
                                   f"got {entry!r}") from None
    if not np.all(np.isfinite(values)):
        raise InputFileError(path, f"\"{key}\" holds a non-finite number: {entry!r}")
    return Frame.from_kuka(*values)


def read_calibration_record(path) -> tuple[Frame | None, Frame | None]:
    """(tool, base) from a calibration record; either is None when absent. A tool with a, b, c
    null (orientation not calibrated) gets the flange's orientation (identity rotation)."""
    path = Path(path)
    record = _load_record(path)
    return _record_frame(path, record, "tool"), _record_frame(path, record, "base")


def match_markers(scanner_markers, robot_points: np.ndarray, max_markers: int = 8) -> dict[str, np.ndarray]:
    """Name touched points after the scanned markers they are: the assignment (a permutation of
    ``robot_points``, (n, 3) robot base mm) whose rigid fit to the scanner markers has the least
    RMS. Distances between markers do not change under a rigid motion, so the search compares
    distance matrices first and fits only the few best candidates. Exhaustive over permutations
    (n <= ``max_markers``), which is what a technician with five or six balls has."""
    from itertools import permutations

    scanner = _marker_dict(scanner_markers)
    ids = list(scanner)
    p = np.array([scanner[i] for i in ids])
    q = np.asarray(robot_points, float)
    if len(q) != len(p):
        raise DegenerateInputError(f"{len(p)} markers found in the scan but {len(q)} touched by the robot")
    if len(p) > max_markers:
        raise DegenerateInputError(f"{len(p)} markers are too many to match by geometry; name them by id")
    dp = np.linalg.norm(p[:, None] - p[None], axis=2)
    dq = np.linalg.norm(q[:, None] - q[None], axis=2)
    scored = sorted((float(np.abs(dp - dq[np.ix_(perm, perm)]).max()), perm)
                    for perm in permutations(range(len(q))))
    best = min(scored[:5], key=lambda sp: _rms(np.linalg.norm(
        fit_rigid_transform(p, q[list(sp[1])]).apply(p) - q[list(sp[1])], axis=1)))
    perm = list(best[1])
    return {i: q[j] for i, j in zip(ids, perm)}
