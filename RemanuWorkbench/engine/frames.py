"""Rigid frames and the KUKA A, B, C convention.

KUKA: R = Rz(A) * Ry(B) * Rx(C), angles in degrees (intrinsic Z, Y', X''). scipy's Rotation does the
trigonometry (its intrinsic "ZYX" sequence is exactly this), including the gimbal case B = +-90 deg,
where only A -+ C is defined and scipy sets C = 0.

A :class:`Frame` is a 4x4 homogeneous transform ``T`` with ``p_parent = T @ p_child``; positions in
mm. Names say which frame maps to which: ``scanner_to_base`` maps scanner coordinates to robot base
coordinates.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation


def kuka_abc_to_matrix(a: float, b: float, c: float) -> np.ndarray:
    """(3, 3) rotation matrix of KUKA angles A, B, C in degrees."""
    return Rotation.from_euler("ZYX", [a, b, c], degrees=True).as_matrix()


def matrix_to_kuka_abc(rotation: np.ndarray) -> tuple[float, float, float]:
    """KUKA A, B, C in degrees of a (3, 3) rotation matrix; at B = +-90 deg, C is set to 0."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # scipy's gimbal-lock notice: handled (C = 0)
        a, b, c = Rotation.from_matrix(np.asarray(rotation, float)).as_euler("ZYX", degrees=True)
    return float(a), float(b), float(c)


@dataclass(frozen=True, eq=False)
class Frame:
    """A rigid transform (4, 4); ``matrix @ [p, 1]`` maps child coordinates to parent coordinates."""

    matrix: np.ndarray = field(default_factory=lambda: np.eye(4))

    def __post_init__(self):
        m = np.array(self.matrix, dtype=float)
        if m.shape != (4, 4):
            raise ValueError(f"a frame is a 4x4 matrix, got shape {m.shape}")
        m.setflags(write=False)
        object.__setattr__(self, "matrix", m)

    # construction -----------------------------------------------------------------------------
    @classmethod
    def identity(cls) -> "Frame":
        return cls(np.eye(4))

    @classmethod
    def from_rt(cls, rotation, translation) -> "Frame":
        m = np.eye(4)
        m[:3, :3] = rotation
        m[:3, 3] = translation
        return cls(m)

    @classmethod
    def from_kuka(cls, x, y, z, a, b, c) -> "Frame":
        """Frame of a KUKA FRAME {X, Y, Z, A, B, C} (mm, degrees)."""
        return cls.from_rt(kuka_abc_to_matrix(a, b, c), [x, y, z])

    # access -----------------------------------------------------------------------------------
    @property
    def rotation(self) -> np.ndarray:
        return self.matrix[:3, :3]

    @property
    def translation(self) -> np.ndarray:
        return self.matrix[:3, 3]

    def to_kuka(self) -> tuple[float, float, float, float, float, float]:
        """(X, Y, Z, A, B, C) in mm and degrees."""
        x, y, z = (float(v) for v in self.translation)
        return (x, y, z) + matrix_to_kuka_abc(self.rotation)

    def to_dict(self) -> dict:
        """{"x","y","z","a","b","c"}: the JSON form used in summary.json and calibration records."""
        return dict(zip("xyzabc", self.to_kuka()))

    @classmethod
    def from_dict(cls, d: dict) -> "Frame":
        return cls.from_kuka(*(float(d[k]) for k in "xyzabc"))

    # algebra ----------------------------------------------------------------------------------
    def inverse(self) -> "Frame":
        r = self.rotation
        return Frame.from_rt(r.T, -r.T @ self.translation)

    def __matmul__(self, other: "Frame") -> "Frame":
        return Frame(self.matrix @ other.matrix)

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Map (n, 3) points (or one (3,) point) from child to parent coordinates."""
        p = np.asarray(points, float)
        return p @ self.rotation.T + self.translation

    def apply_vector(self, vectors: np.ndarray) -> np.ndarray:
        """Rotate (n, 3) directions (no translation)."""
        return np.asarray(vectors, float) @ self.rotation.T

    def is_close(self, other: "Frame", tol_mm: float = 1e-6, tol_deg: float = 1e-6) -> bool:
        """Same transform within a position and an angle tolerance (compares matrices, not angles)."""
        d_pos = np.linalg.norm(self.translation - other.translation)
        d_rot = np.degrees(Rotation.from_matrix(self.rotation.T @ other.rotation).magnitude())
        return bool(d_pos <= tol_mm and d_rot <= tol_deg)

    def __repr__(self):
        x, y, z, a, b, c = self.to_kuka()
        return f"Frame(X {x:.4f}, Y {y:.4f}, Z {z:.4f}, A {a:.4f}, B {b:.4f}, C {c:.4f})"


def parse_kuka_frame(text: str, what: str = "frame") -> Frame:
    """Frame from "X,Y,Z,A,B,C" as given on the command line."""
    from .errors import RemanuError

    parts = [p for p in text.replace(";", ",").split(",") if p.strip()]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != 6 or not np.all(np.isfinite(values)):
        raise RemanuError(f"{what}: expected X,Y,Z,A,B,C (six numbers, mm and degrees), got {text!r}")
    return Frame.from_kuka(*values)


def plane_frame(origin, normal, x_hint=None) -> Frame:
    """A right-handed frame with its Z axis along ``normal`` at ``origin`` (X along ``x_hint``
    projected onto the plane, or any perpendicular direction)."""
    n = np.asarray(normal, float)
    n = n / np.linalg.norm(n)
    if x_hint is None:
        x_hint = np.array([1.0, 0, 0]) if abs(n[0]) < 0.9 else np.array([0, 1.0, 0])
    x = np.asarray(x_hint, float) - n * np.dot(x_hint, n)
    x /= np.linalg.norm(x)
    y = np.cross(n, x)
    return Frame.from_rt(np.column_stack([x, y, n]), origin)


#: The controller's tool direction -> the turn from this project's tool frame (Z along the torch)
#: to the tool frame written for the controller: with tool direction X (KUKA's default) the
#: written X axis is the torch axis, Y is kept (written = ours @ Ry(-90 deg)).
TOOL_DIRECTIONS = {"Z": Frame.identity(),
                   "X": Frame.from_rt([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]], np.zeros(3))}


def tool_direction_turn(direction: str) -> Frame:
    """The turn of :data:`TOOL_DIRECTIONS` for ``direction`` ("X" or "Z", any case)."""
    from .errors import RemanuError

    key = str(direction).upper()
    if key not in TOOL_DIRECTIONS:
        raise RemanuError(f"tool direction must be X or Z, got {direction!r}")
    return TOOL_DIRECTIONS[key]
