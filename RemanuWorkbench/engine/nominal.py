"""Nominal surfaces: cleaned scan points -> the surface the part should have.

In: (n, 3) points in mm (scanner frame), optionally their normals. Out: a :class:`Nominal` (a
plane, cylinder, cone, sphere or a smooth free-form height field) with one interface, so that the
stages after it (defect, layers, beads) do not care which surface it is:

* ``to_surface(points) -> (n, 3) u, v, w``: surface coordinates. u, v run in the surface (mm of
  arc length on the nominal), w is the signed distance from it along the outward normal: w > 0
  in the air, w < 0 inside the material (missing material shows as w < 0). ``from_surface``
  inverts it. Plane: the part frame's x, y, z. Cylinder: u = R·θ, v axial, w radial. Cone:
  u = r0·θ (r0 the radius at the part frame's origin), v along the generator, w along the normal.
  Sphere: u, v the azimuthal equidistant map about the pole (|(u, v)| = R × polar angle), w radial.
  Free-form: u, v the height-field frame's x, y; w the height above the spline along its Z.
* ``signed_deviation(points)``: distance along the outward normal at the point's own foot point
  on the surface, so a point on the far wall of a shaft or a seat is measured against that wall,
  never through the material against the near one.
* ``normal_at(uv)``: outward unit normals (scanner frame) at surface points (u, v).
* ``area_element(uv)`` and ``volume_element(uv, w)``: the true area of the nominal per mm² of
  (u, v), and the true volume per mm³ of (u, v, w) (a cylinder's element at depth d is
  (R − d)/R of the unrolled one); ``column_volume(uv, w)`` integrates the latter exactly from w up
  to the nominal. They turn sums over a (u, v) grid into true areas and volumes.
* ``part_frame`` (part -> scanner): plane: Z the outward normal; cylinder and cone: Z the axis
  (cone: towards its wide end), origin on it half-way along the scanned length, X opposite the
  unscanned side (so θ = ±π, the seam of u, lies where the scan saw least); sphere: origin at the
  centre, Z through the middle of the scanned cap; free-form: the height field's frame.
* ``period_u``: the arc length after which u repeats (2π·r0 on a cylinder or cone), else None.

Robust fit: RANSAC for a first model, then least squares on its inliers, repeated with the
inlier band re-estimated from the residuals (3 robust sigma), so that a defect (material missing
below the surface) drops out of the fit. Plane: Open3D's RANSAC, then principal axes. Cylinder,
sphere, cone: Open3D segments planes only, and the one PyPI package for primitive RANSAC
(pyransac3d) tests hypotheses one by one in Python, without normals and without cones; so their
RANSAC is written here with numpy: minimal sets of points with normals (Schnabel, Wahl and Klein
2007: two oriented points give a sphere or a cylinder, three a cone), hundreds of hypotheses
scored at once; then Levenberg–Marquardt (scipy.optimize.least_squares) on the inliers in the
model's own frame. Free-form: a penalised tensor-product cubic B-spline (a P-spline) over the
points' principal plane, fitted to the sound surface only; its penalty bridges the defect.
``auto`` fits them all to a sample of the points, keeps the simplest whose robust residual no
more complex one beats by more than ``AUTO_IMPROVEMENT``, and fits that kind to all the points.
With the scan's normals, points on the far face of a thin wall are told apart (``own_side``).
CAD faces and meshes as nominals are not yet here (another stage's work).
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from .cloud import open3d_quiet, to_open3d, voxel_down_sample
from .errors import DegenerateInputError, RemanuError
from .frames import Frame, plane_frame

MIN_POINTS = 100
MIN_PLANE_POINTS = MIN_POINTS
MIN_BAND_MM = 0.02              # the inlier band is never narrower than what a scanner resolves
MIN_INLIER_FRACTION = 0.25      # a primitive must explain at least this share of the points
FLAT_RADIUS_RATIO = 50.0        # a radius this many scan diagonals long is a flat surface
RANSAC_SEED = 20070501
RANSAC_SAMPLE = 20000           # thinned, oriented points the hypotheses are drawn from
RANSAC_SCORE_POINTS = 2000      # of those, the points each hypothesis is scored on
RANSAC_BATCH = 256              # hypotheses scored at once
RANSAC_ROUNDS = 4
RANSAC_NORMAL_DEG = 20.0        # an inlier's normal is within this angle of the model's
MIN_NORMAL_ANGLE_DEG = 5.0      # two normals closer than this define no axis or centre
LSQ_POINTS = 30000              # points (at most) the least-squares passes work on
FREEFORM_POINTS = 60000         # points (at most) the free-form spline is fitted to
ROBUST_ITERATIONS = 8
LSQ_EVALUATIONS = 100           # residual evaluations per least-squares pass, at most
AUTO_KINDS = ("plane", "sphere", "cylinder", "cone", "freeform")     # by number of parameters
AUTO_IMPROVEMENT = 0.2
AUTO_POINTS = 20000             # points (at most) the kinds are told apart on
PLANE_POINTS = 200_000          # points (at most) a plane is refined and its material side decided on
BACK_FACE_COS = -0.5            # a scan normal turned more than 120 deg away: the wall's far face
MODEL_SUFFIXES = {".step", ".stp", ".iges", ".igs", ".brep", ".stl", ".ply", ".obj", ".off"}


# --------------------------------------------------------------------------- the interface

class Nominal(ABC):
    """A nominal surface (see the module docstring). Subclasses are frozen dataclasses with
    ``part_frame`` (part -> scanner), ``rms_mm`` (RMS distance of the inliers, mm),
    ``inlier_fraction`` (of the points used in the final fit) and ``kind``."""

    kind: str
    part_frame: Frame
    rms_mm: float
    inlier_fraction: float

    @property
    def period_u(self) -> float | None:
        """Arc length (mm) after which u repeats, or None for an open surface."""
        return None

    @property
    def normal(self) -> np.ndarray:
        """(3,) the part frame's Z in the scanner frame: a plane's outward normal, the axis of a
        cylinder or cone, the pole direction of a sphere or free-form patch."""
        return self.part_frame.rotation[:, 2]

    @property
    def origin(self) -> np.ndarray:
        return self.part_frame.translation

    @abstractmethod
    def to_surface(self, points: np.ndarray) -> np.ndarray:
        """(n, 3) scanner-frame points -> (n, 3) surface coordinates u, v, w (mm)."""

    @abstractmethod
    def from_surface(self, uvw: np.ndarray) -> np.ndarray:
        """(n, 3) surface coordinates u, v, w (mm) -> (n, 3) scanner-frame points."""

    @abstractmethod
    def normal_at(self, uv: np.ndarray) -> np.ndarray:
        """(n, 2) surface coordinates u, v -> (n, 3) outward unit normals, scanner frame."""

    @abstractmethod
    def area_element(self, uv: np.ndarray) -> np.ndarray:
        """(n,) true area of the nominal surface per mm² of (u, v) at the given points."""

    @abstractmethod
    def volume_element(self, uv: np.ndarray, w: np.ndarray) -> np.ndarray:
        """(n,) true volume per mm³ of (u, v, w) at surface coordinates (u, v) and offset w."""

    @abstractmethod
    def params(self) -> dict:
        """The fitted shape, JSON-safe (scanner frame, mm, degrees)."""

    @abstractmethod
    def describe(self) -> str:
        """One line for people: the kind and its main dimensions."""

    def signed_deviation(self, points: np.ndarray, normals: np.ndarray | None = None) -> np.ndarray:
        """(n,) signed distance (mm) along the outward normal: negative inside the material.
        With the scan's ``normals`` (n, 3), points on the far face of a thin wall (see
        :meth:`own_side`) get NaN: they are not on this surface."""
        uvw = self.to_surface(points)
        return self._on_own_side(uvw[:, 2], uvw, normals)

    def own_side(self, uvw: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """(n,) bool: the points at surface coordinates ``uvw`` whose scan ``normals`` (n, 3,
        scanner frame) face the air side of the nominal, i.e. turn less than 120 deg from its
        outward normal there. The others are the far face of a thin wall (a plate or a tube
        scanned from both sides), whose own side is not this surface."""
        return _dot(np.asarray(normals, float), self.normal_at(uvw)) > BACK_FACE_COS

    def _on_own_side(self, w, uvw, normals):
        return w if normals is None else np.where(self.own_side(uvw, normals), w, np.nan)

    def column_volume(self, uv: np.ndarray, w: np.ndarray) -> np.ndarray:
        """(n,) volume (mm³ per mm² of (u, v)) between the offset surface w and the nominal:
        the integral of ``volume_element`` over [w, 0], positive for w < 0 (material missing).
        Two-point Gauss–Legendre: exact, as every element here is at most quadratic in w."""
        uv = np.atleast_2d(np.asarray(uv, float))
        w = np.asarray(w, float)
        half = w / 2.0
        step = half / math.sqrt(3.0)
        j = self.volume_element(uv, half + step) + self.volume_element(uv, half - step)
        return -half * j

    def to_json(self) -> dict:
        return {"type": self.kind, "rms_mm": round(self.rms_mm, 5),
                "params": {**self.params(), "inlier_fraction": round(self.inlier_fraction, 4)}}

    def _local(self, points) -> np.ndarray:
        return _into(self.part_frame, np.atleast_2d(np.asarray(points, float)))


@dataclass(frozen=True, eq=False)
class PlaneNominal(Nominal):
    """A fitted plane: ``part_frame`` Z is the outward normal, origin the inliers' centroid, X
    along the surface's long extent. u, v, w are the part frame's x, y, z."""

    part_frame: Frame
    rms_mm: float
    inlier_fraction: float
    kind: str = "plane"

    def signed_deviation(self, points: np.ndarray, normals: np.ndarray | None = None) -> np.ndarray:
        """(n,) signed distance along the outward normal, mm: negative below (material missing);
        NaN for points on the far face of a thin wall when ``normals`` are given."""
        d = (np.asarray(points) - self.origin) @ self.normal
        return d if normals is None else np.where(np.asarray(normals) @ self.normal > BACK_FACE_COS, d, np.nan)

    def to_surface(self, points):
        return self._local(points)

    def from_surface(self, uvw):
        return self.part_frame.apply(np.atleast_2d(np.asarray(uvw, float)))

    def normal_at(self, uv):
        return np.tile(self.normal, (len(np.atleast_2d(uv)), 1))

    def area_element(self, uv):
        return np.ones(len(np.atleast_2d(uv)))

    def volume_element(self, uv, w):
        return np.ones(np.broadcast(np.atleast_2d(uv)[:, 0], w).shape)

    def params(self):
        return {"origin": _r(self.origin), "normal": _r(self.normal, 8)}

    def describe(self):
        return f"plane, normal {_r(self.normal, 5)}"


@dataclass(frozen=True, eq=False)
class ConeNominal(Nominal):
    """A cone about the part frame's Z: radius ``radius_mm`` (r0) at the frame's origin, growing
    with z at ``half_angle_deg``. ``sense`` +1: the material lies inside (a taper, a shaft);
    −1: outside (a conical bore or seat). u = r0·θ (θ about Z from X), v along the generator
    from the origin's circle, w along the outward normal."""

    part_frame: Frame
    radius_mm: float
    half_angle_deg: float
    sense: int
    rms_mm: float
    inlier_fraction: float
    kind: str = "cone"

    @property
    def period_u(self) -> float:
        return 2.0 * math.pi * self.radius_mm

    @property
    def axis(self) -> np.ndarray:
        return self.part_frame.rotation[:, 2]

    def _cs(self):
        a = math.radians(self.half_angle_deg)
        return math.cos(a), math.sin(a)

    def to_surface(self, points):
        q = self._local(points)
        c, s = self._cs()
        rho = np.hypot(q[:, 0], q[:, 1])
        dr = rho - self.radius_mm
        return np.column_stack([self.radius_mm * np.arctan2(q[:, 1], q[:, 0]),
                                dr * s + q[:, 2] * c, self.sense * (dr * c - q[:, 2] * s)])

    def from_surface(self, uvw):
        u, v, w = np.atleast_2d(np.asarray(uvw, float)).T
        c, s = self._cs()
        across = self.sense * w
        rho = self.radius_mm + v * s + across * c
        theta = u / self.radius_mm
        return self.part_frame.apply(np.column_stack([rho * np.cos(theta), rho * np.sin(theta),
                                                      v * c - across * s]))

    def normal_at(self, uv):
        theta = np.atleast_2d(np.asarray(uv, float))[:, 0] / self.radius_mm
        c, s = self._cs()
        local = self.sense * np.column_stack([c * np.cos(theta), c * np.sin(theta),
                                              np.full(len(theta), -s)])
        return self.part_frame.apply_vector(local)

    def area_element(self, uv):
        _, s = self._cs()
        return 1.0 + np.atleast_2d(np.asarray(uv, float))[:, 1] * s / self.radius_mm

    def volume_element(self, uv, w):
        c, s = self._cs()
        v = np.atleast_2d(np.asarray(uv, float))[:, 1]
        return 1.0 + (v * s + self.sense * np.asarray(w, float) * c) / self.radius_mm

    def params(self):
        a = math.radians(self.half_angle_deg)
        apex = self.origin - self.axis * self.radius_mm / math.tan(a) if a > 0 else None
        return {"apex": None if apex is None else _r(apex), "axis_point": _r(self.origin),
                "axis_direction": _r(self.axis, 8), "radius_mm": round(self.radius_mm, 5),
                "half_angle_deg": round(self.half_angle_deg, 5), "material": _material(self.sense)}

    def describe(self):
        return (f"cone, half-angle {self.half_angle_deg:.4f} deg, radius {self.radius_mm:.4f} mm at "
                f"{_r(self.origin, 3)}, axis {_r(self.axis, 5)}, material {_material(self.sense)}")


@dataclass(frozen=True, eq=False)
class CylinderNominal(ConeNominal):
    """A cylinder about the part frame's Z (a cone of half-angle 0): radius ``radius_mm``;
    u = R·θ, v = z, w radial (outward). ``sense`` +1: a shaft (material inside), −1: a bore."""

    kind: str = "cylinder"

    def params(self):
        return {"axis_point": _r(self.origin), "axis_direction": _r(self.axis, 8),
                "radius_mm": round(self.radius_mm, 5), "material": _material(self.sense)}

    def describe(self):
        return (f"cylinder, radius {self.radius_mm:.4f} mm, axis {_r(self.axis, 5)} through "
                f"{_r(self.origin, 3)}, material {_material(self.sense)}")


@dataclass(frozen=True, eq=False)
class SphereNominal(Nominal):
    """A sphere of radius ``radius_mm`` centred at the part frame's origin; Z points through the
    middle of the scanned cap (the pole). ``sense`` +1: a ball (material inside), −1: a ball seat
    or socket. u, v: azimuthal equidistant map about the pole (geodesic distance from it is
    |(u, v)|); w radial, outward. Meant for caps up to a hemisphere or so: the map stretches
    towards the antipode, where it is singular."""

    part_frame: Frame
    radius_mm: float
    sense: int
    rms_mm: float
    inlier_fraction: float
    kind: str = "sphere"

    @property
    def centre(self) -> np.ndarray:
        return self.part_frame.translation

    def to_surface(self, points):
        q = self._local(points)
        across = np.hypot(q[:, 0], q[:, 1])
        rho = np.linalg.norm(q, axis=1)
        polar = np.arctan2(across, q[:, 2])
        # R·polar/across, with its limit R/rho on the pole itself
        scale = self.radius_mm * np.where(across > 1e-12, polar / np.maximum(across, 1e-12),
                                          1.0 / np.maximum(rho, 1e-12))
        return np.column_stack([q[:, 0] * scale, q[:, 1] * scale,
                                self.sense * (rho - self.radius_mm)])

    def _directions(self, uv):
        u, v = np.atleast_2d(np.asarray(uv, float))[:, :2].T
        polar = np.hypot(u, v) / self.radius_mm
        k = np.sinc(polar / np.pi) / self.radius_mm        # sin(polar) / |(u, v)|
        return np.column_stack([u * k, v * k, np.cos(polar)]), polar

    def from_surface(self, uvw):
        uvw = np.atleast_2d(np.asarray(uvw, float))
        directions, _ = self._directions(uvw)
        rho = self.radius_mm + self.sense * uvw[:, 2]
        return self.part_frame.apply(directions * rho[:, None])

    def normal_at(self, uv):
        directions, _ = self._directions(uv)
        return self.part_frame.apply_vector(self.sense * directions)

    def area_element(self, uv):
        _, polar = self._directions(uv)
        return np.sinc(polar / np.pi)

    def volume_element(self, uv, w):
        _, polar = self._directions(uv)
        return (1.0 + self.sense * np.asarray(w, float) / self.radius_mm) ** 2 * np.sinc(polar / np.pi)

    def params(self):
        return {"centre": _r(self.centre), "radius_mm": round(self.radius_mm, 5),
                "pole": _r(self.normal, 8), "material": _material(self.sense)}

    def describe(self):
        return (f"sphere, radius {self.radius_mm:.4f} mm, centre {_r(self.centre, 3)}, "
                f"material {_material(self.sense)}")


@dataclass(frozen=True, eq=False)
class FreeformNominal(Nominal):
    """A smooth height field z = f(x, y) in ``part_frame`` (Z out of the material): a cubic
    tensor-product B-spline with knot vectors ``knots_u``, ``knots_v`` and ``coefficients``
    (mu, mv), all mm. u, v are the frame's x, y and w = z − f(u, v), the height above the
    surface along Z: columns along Z tile the space, so volumes summed over (u, v) are exact,
    while ``signed_deviation`` is the distance along the normal (w times the cosine of the slope,
    exact where the surface is locally flat)."""

    part_frame: Frame
    knots_u: np.ndarray
    knots_v: np.ndarray
    coefficients: np.ndarray
    rms_mm: float
    inlier_fraction: float
    kind: str = "freeform"
    spline: object = field(init=False, repr=False)

    def __post_init__(self):
        from scipy.interpolate import NdBSpline

        object.__setattr__(self, "spline", NdBSpline((np.asarray(self.knots_u, float),
                                                      np.asarray(self.knots_v, float)),
                                                     np.asarray(self.coefficients, float), 3))

    def height(self, uv: np.ndarray) -> np.ndarray:
        """(n,) the surface's height f(u, v) in the part frame, mm."""
        return self.spline(np.atleast_2d(np.asarray(uv, float))[:, :2])

    def _slopes(self, uv):
        uv = np.atleast_2d(np.asarray(uv, float))[:, :2]
        return self.spline(uv, nu=(1, 0)), self.spline(uv, nu=(0, 1))

    def to_surface(self, points):
        q = self._local(points)
        return np.column_stack([q[:, 0], q[:, 1], q[:, 2] - self.height(q)])

    def from_surface(self, uvw):
        uvw = np.atleast_2d(np.asarray(uvw, float))
        return self.part_frame.apply(np.column_stack([uvw[:, 0], uvw[:, 1],
                                                      uvw[:, 2] + self.height(uvw)]))

    def signed_deviation(self, points, normals=None):
        uvw = self.to_surface(points)
        return self._on_own_side(uvw[:, 2] / self.area_element(uvw), uvw, normals)

    def normal_at(self, uv):
        fu, fv = self._slopes(uv)
        local = np.column_stack([-fu, -fv, np.ones_like(fu)])
        return self.part_frame.apply_vector(local / np.linalg.norm(local, axis=1)[:, None])

    def area_element(self, uv):
        fu, fv = self._slopes(uv)
        return np.sqrt(1.0 + fu * fu + fv * fv)

    def volume_element(self, uv, w):
        return np.ones(np.broadcast(np.atleast_2d(uv)[:, 0], w).shape)

    def params(self):
        return {"origin": _r(self.origin), "normal": _r(self.normal, 8),
                "x_axis": _r(self.part_frame.rotation[:, 0], 8),
                "knots_u": _r(self.knots_u), "knots_v": _r(self.knots_v),
                "coefficients": [_r(row, 5) for row in np.asarray(self.coefficients)]}

    def describe(self):
        mu, mv = np.shape(self.coefficients)
        span = float(self.knots_u[-1] - self.knots_u[0]), float(self.knots_v[-1] - self.knots_v[0])
        return (f"free-form, {mu} x {mv} cubic B-spline over {span[0]:.1f} x {span[1]:.1f} mm, "
                f"normal {_r(self.normal, 5)}")


def _r(v, nd=4):
    return [round(float(x), nd) for x in v]


def _material(sense: int) -> str:
    return "inside" if sense > 0 else "outside"


# --------------------------------------------------------------------------- choosing a fit

def fit_nominal(points: np.ndarray, kind: str = "plane", source: str = "scan",
                normals: np.ndarray | None = None, brep_reader=None) -> Nominal:
    """Fit the nominal surface ``kind`` (one of :data:`FITTERS`: plane, cylinder, sphere, cone,
    freeform, auto) to (n, 3) points (mm, scanner frame), or register a model (a mesh file, or a
    CAD face read with ``brep_reader``: :func:`mesh_nominal.read_reference`); ``normals`` (n, 3),
    when the scan has them, only decide which side is the material."""
    key = str(kind).strip().lower()
    if key in FITTERS:
        return FITTERS[key](points, source=source, normals=normals)
    if "#" in key or Path(key).suffix in MODEL_SUFFIXES:
        from .mesh_nominal import fit_mesh_nominal

        # The kind is a file path: pass it as given, not lower-cased.
        return fit_mesh_nominal(points, str(kind), normals=normals, source=source, brep_reader=brep_reader)
    raise RemanuError(f"--nominal {kind}: unknown kind (known: {', '.join(FITTERS)}, a CAD face "
                      "part.step#Face6 or a mesh good.stl)")


def rank_nominals(points: np.ndarray, source: str = "scan", normals: np.ndarray | None = None,
                  kinds=AUTO_KINDS, sample: int = AUTO_POINTS) -> list:
    """[(nominal, scale_mm)] for each of ``kinds`` that fits at all, in the order given, each
    fitted to one random sample of at most ``sample`` of the points (telling the kinds apart
    needs no more); ``scale_mm`` is the robust spread 1.4826·median|deviation| over that sample,
    all of it (a defect on less than half of the surface does not move it)."""
    points = _checked(points, "surface", source)
    rng = np.random.default_rng(RANSAC_SEED)
    index = rng.choice(len(points), min(sample, len(points)), replace=False)
    subset = points[index]
    subset_normals = None if normals is None or len(normals) != len(points) else np.asarray(normals)[index]
    ranked, oriented = [], None
    for kind in kinds:
        try:
            if kind in SHAPES:
                oriented = oriented or _oriented_sample(subset)
                fitted = _fit_primitive(subset, kind, source, subset_normals, oriented)
            else:
                fitted = FITTERS[kind](subset, source=source, normals=subset_normals)
        except DegenerateInputError:
            continue
        ranked.append((fitted, float(1.4826 * np.median(np.abs(fitted.signed_deviation(subset))))))
    return ranked


def fit_auto(points: np.ndarray, source: str = "scan", normals: np.ndarray | None = None,
             improvement: float = AUTO_IMPROVEMENT) -> Nominal:
    """The simplest nominal that fits: each kind of :data:`AUTO_KINDS` (fewest parameters first)
    replaces the one kept so far only if it lowers the robust residual spread by more than
    ``improvement`` (a fraction), as :func:`rank_nominals` measures it, and, when the kept one
    is a plane that explains the scan (:func:`explained_share` at least
    :data:`MIN_EXPLAINED_SHARE` within :func:`explained_band_mm`), explains at least
    :data:`AUTO_SHARE_GAIN` more of it;
    the kind kept is then fitted to all the points. So a plate stays a plane (also one bowed by
    welding heat, which a cylinder of 1.5 m radius or a flat cone fits a little better), a shaft
    becomes a cylinder, not a cone of zero angle, a wavy sheet a free-form surface."""
    sample = np.asarray(points, float)[:: max(1, len(points) // AUTO_POINTS)]
    noise = scan_noise_mm(sample)
    band = explained_band_mm(sample, noise)
    ranked = rank_nominals(points, source=source, normals=normals, kinds=AUTO_KINDS[:1])
    # A plane as close to the points as the scanner's own noise leaves nothing for another kind
    # to take: no surface lies closer to the points than their noise, so none could lower the
    # spread by ``improvement``. (On a plate, the curved fits' least squares are most of the time.)
    if not ranked or ranked[0][1] > noise / (1.0 - improvement):
        ranked += rank_nominals(points, source=source, normals=normals, kinds=AUTO_KINDS[1:])
    if not ranked:
        raise DegenerateInputError(f"{source}: no plane, sphere, cylinder, cone or free-form surface "
                                   "fits the points")
    best, best_scale = ranked[0]
    best_share = explained_share(best, sample, band)
    for fitted, scale in ranked[1:]:
        share = explained_share(fitted, sample, band)
        if best.kind == "plane" and best_share >= MIN_EXPLAINED_SHARE and share < best_share + AUTO_SHARE_GAIN:
            continue            # a plane explains the scan about as well: a heat-bowed plate is a plate
        if scale < (1.0 - improvement) * best_scale:
            best, best_scale, best_share = fitted, scale, share
    if len(points) <= AUTO_POINTS:
        return best
    return FITTERS[best.kind](points, source=source, normals=normals)


def _checked(points, what: str, source: str) -> np.ndarray:
    """The points as an (n, 3) float array, or DegenerateInputError if they are too few or lie
    on a line (nothing of ``what`` is defined then)."""
    points = np.asarray(points, float)
    if points.ndim != 2 or points.shape[1] != 3:
        raise RemanuError(f"{source}: expected (n, 3) points, got an array of shape {points.shape}")
    if len(points) < MIN_POINTS:
        raise DegenerateInputError(f"{source}: {len(points)} points are too few to fit a {what} "
                                   f"(at least {MIN_POINTS} needed)")
    thinned = points[:: max(1, len(points) // 20000)]
    spread = np.sqrt(np.clip(np.linalg.eigvalsh(np.cov(thinned.T)), 0, None))[::-1]
    if spread[1] < 1e-6 * max(spread[0], 1e-12):
        raise DegenerateInputError(f"{source}: the points lie on a line; no {what} is defined")
    return points


# --------------------------------------------------------------------------- plane

def fit_plane(points: np.ndarray, source: str = "scan", normals: np.ndarray | None = None,
              ransac_threshold_mm: float | None = None, iterations: int = 5) -> PlaneNominal:
    """Robust plane through (n, 3) points; see the module docstring."""
    points = _checked(points, "plane", source)
    extent = np.ptp(points, axis=0)
    # RANSAC on a thinned copy: the plane is found from a few thousand points as well as from a million.
    diag = float(np.linalg.norm(extent))
    voxel = diag / 400.0
    # The refinement and the side of the material on at most PLANE_POINTS of them (three
    # parameters and a few shares: as well decided as on all); the residuals on all.
    step = max(1, len(points) // PLANE_POINTS)
    work = points[::step]
    coarse = voxel_down_sample(work, voxel) if len(work) > 50000 else work
    threshold = ransac_threshold_mm or max(0.05, voxel * 0.5)
    open3d_quiet().utility.random.seed(RANSAC_SEED)         # the same plane every run
    model, _ = to_open3d(coarse).segment_plane(distance_threshold=threshold, ransac_n=3,
                                               num_iterations=2000, probability=0.99999)
    normal = np.asarray(model[:3], float)
    normal /= np.linalg.norm(normal)
    origin = -model[3] * normal
    band = 3.0 * threshold
    inliers = np.abs((work - origin) @ normal) < band
    for _ in range(iterations):
        if inliers.sum() < MIN_PLANE_POINTS:
            raise DegenerateInputError(f"{source}: no plane fits enough of the points")
        centroid, axes = _principal_axes(work[inliers])
        normal = axes[2] if axes[2] @ normal >= 0 else -axes[2]
        d = (work - centroid) @ normal
        band = _inlier_band(d, inliers)
        inliers = np.abs(d) < band
        origin = centroid
    d_all = (points - origin) @ normal
    all_inliers = np.abs(d_all) < band
    rms = float(np.sqrt(np.mean(d_all[all_inliers] ** 2)))
    scan_dot = (normals[::step][inliers] @ normal if normals is not None and len(normals) == len(points)
                else None)
    # Points off the plane beside its face (the part's own edges, the table it stands on) hang on
    # the material side; over the face they may be missing material or deposits standing on it
    # (welded walls, spatter), so they decide only when those beside do not.
    towards_viewer = np.array([(np.zeros(3) - origin) @ normal])
    beside = None if scan_dot is not None else _beside_face(work, inliers, origin, normal)
    if beside is not None and np.sum(beside & ~inliers & (np.abs(d) > 2 * band)) > 0.001 * len(d):
        sense = _material_side(d[beside], inliers[beside], band, towards_viewer)
    else:
        sense = _material_side(d, inliers, band, towards_viewer, scan_dot)
    normal = normal * sense
    # Part frame: origin at the inliers' centroid, X along the surface's long extent.
    _, axes = _principal_axes(work[inliers])
    frame = plane_frame(origin, normal, x_hint=axes[0])
    return PlaneNominal(part_frame=frame, rms_mm=rms, inlier_fraction=float(all_inliers.mean()))


def _beside_face(points: np.ndarray, inliers: np.ndarray, origin: np.ndarray, normal: np.ndarray,
                 sample: int = 20000) -> np.ndarray:
    """(n,) bool: the points whose foot on the plane lies outside the convex outline of its
    inliers (the face), in the plane's own coordinates."""
    from scipy.spatial import ConvexHull, QhullError

    frame = plane_frame(origin, normal)
    flat = frame.inverse().apply(points)[:, :2]
    face = flat[inliers][:: max(1, int(inliers.sum()) // sample)]
    try:
        hull = ConvexHull(face)
    except QhullError:          # a face with no area in the plane: nothing is beside it
        return np.zeros(len(points), bool)
    # Outside the outline: in front of one of its edges' lines (Qhull's outward half-planes;
    # a few dozen edges, so far cheaper than locating every point in a triangulation).
    return np.any(flat @ hull.equations[:, :2].T + hull.equations[:, 2] > 1e-9, axis=1)


def _principal_axes(points: np.ndarray):
    """Centroid and principal directions (rows, largest spread first) of (n, 3) points, from the
    3x3 covariance (as exact as an SVD of the centred points, at a fraction of its cost)."""
    centroid = points.mean(axis=0)
    centred = points - centroid
    _, vectors = np.linalg.eigh(centred.T @ centred)
    return centroid, vectors[:, ::-1].T


def _inlier_band(d: np.ndarray, inliers: np.ndarray) -> float:
    """Half-width (mm) of the next inlier band: 3 robust sigma of the inliers' residuals ``d``,
    never narrower than :data:`MIN_BAND_MM`."""
    sel = d[inliers]
    sigma = 1.4826 * np.median(np.abs(sel - np.median(sel)))
    return max(3.0 * sigma, MIN_BAND_MM)


def _material_side(d, inliers, band, towards_viewer, scan_normal_dot=None, viewer_outside=True) -> int:
    """+1 if the material lies on the side d < 0 of a provisional outward normal, −1 if on the
    other. ``d`` (n,) residuals along the provisional normal; ``towards_viewer`` the provisional
    normals dotted with the direction to the scanner (the origin of the scan's frame) at inliers;
    ``scan_normal_dot`` the scan's own normals dotted with them (decides alone when given).
    Else the off-surface points decide (they lie mostly in the material: missing material); else
    the scanner, which sees the air side; if it sees the surface from all round (a shaft scanned
    from every side), ``viewer_outside`` (the scanner is outside the surface) decides."""
    if scan_normal_dot is not None:
        return 1 if np.median(scan_normal_dot) >= 0 else -1
    off = ~inliers & (np.abs(d) > 2 * band)
    below, above = np.sum(d[off] < 0), np.sum(d[off] > 0)
    if below + above > 0.001 * len(d) and max(below, above) > 2 * min(below, above):
        return 1 if below > above else -1
    facing = float(np.mean(np.asarray(towards_viewer) >= 0))
    if facing > 0.6:
        return 1
    if facing < 0.4:
        return -1
    return 1 if viewer_outside else -1


# --------------------------------------------------------------------------- primitives: RANSAC + LM

def _tilt(x) -> np.ndarray:
    """Rotation matrix of a small tilt of the Z axis: rotation vector (x[0], x[1], 0)."""
    return Rotation.from_rotvec([x[0], x[1], 0.0]).as_matrix()


def _dot(a, b):
    return np.einsum("...i,...i->...", a, b)


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _closest_points(p1, n1, p2, n2):
    """Closest points of the lines p1 + s·n1 and p2 + t·n2 ((K, 3) each, unit directions), and
    whether the lines are far enough from parallel to define them."""
    w0 = p1 - p2
    b, d, e = _dot(n1, n2), _dot(n1, w0), _dot(n2, w0)
    denom = 1.0 - b * b
    ok = denom > math.sin(math.radians(MIN_NORMAL_ANGLE_DEG)) ** 2
    denom = np.where(ok, denom, 1.0)
    return p1 + ((b * e - d) / denom)[:, None] * n1, p2 + ((e - b * d) / denom)[:, None] * n2, ok


class _Sphere:
    """Sphere: hypothesis (K, 4) centre, radius; least-squares parameters (cx, cy, cz, R) in a
    frame at the centre."""

    kind, sample_size = "sphere", 2

    @staticmethod
    def hypotheses(p, n):
        a, b, ok = _closest_points(p[:, 0], n[:, 0], p[:, 1], n[:, 1])
        centre = (a + b) / 2.0
        radius = (np.linalg.norm(p[:, 0] - centre, axis=1) + np.linalg.norm(p[:, 1] - centre, axis=1)) / 2
        ok &= np.linalg.norm(a - b, axis=1) < 0.1 * radius        # the two normal lines nearly meet
        return np.column_stack([centre, radius]), ok

    @staticmethod
    def distances(h, pts, nrm):
        rel = pts[None] - h[:, None, :3]
        dist = np.linalg.norm(rel, axis=2)
        return np.abs(dist - h[:, 3:4]), np.abs(_dot(rel, nrm[None])) / np.maximum(dist, 1e-12)

    @staticmethod
    def start(seed, h, near):
        pole = _unit((near - h[:3]).mean(axis=0))
        return plane_frame(h[:3], pole), np.array([0.0, 0.0, 0.0, h[3]])

    @staticmethod
    def residual(x, q):
        return np.linalg.norm(q - x[:3], axis=1) - x[3]

    @staticmethod
    def outward(x, q):
        return _unit(q - x[:3])

    @staticmethod
    def rebase(frame, x):
        return frame @ Frame.from_rt(np.eye(3), x[:3]), np.r_[0.0, 0.0, 0.0, x[3]]

    @staticmethod
    def flatness(x, diag):
        return _too_large_radius(x[3], diag)

    @staticmethod
    def build(frame, x, q_in, sense, rms, fraction, source):
        radius = float(x[3])
        pole = (q_in / np.linalg.norm(q_in, axis=1)[:, None]).mean(axis=0)
        pole = pole / np.linalg.norm(pole) if np.linalg.norm(pole) > 1e-6 else np.array([0.0, 0.0, 1.0])
        local = plane_frame(np.zeros(3), pole)
        return SphereNominal(part_frame=frame @ local, radius_mm=radius, sense=sense, rms_mm=rms,
                             inlier_fraction=fraction)


class _Cylinder:
    """Cylinder: hypothesis (K, 7) axis point, axis direction, radius; least-squares parameters
    (tilt x, tilt y, shift x, shift y, R) of the axis in a frame whose Z is the axis."""

    kind, sample_size = "cylinder", 2

    @staticmethod
    def hypotheses(p, n):
        axis = np.cross(n[:, 0], n[:, 1])
        length = np.linalg.norm(axis, axis=1)
        ok = length > math.sin(math.radians(MIN_NORMAL_ANGLE_DEG))
        axis = axis / np.where(ok, length, 1.0)[:, None]
        # In the plane across the axis the two normal lines meet on the axis.
        flat_p = p - _dot(p, axis[:, None])[..., None] * axis[:, None]
        flat_n = n - _dot(n, axis[:, None])[..., None] * axis[:, None]
        flat_n = flat_n / np.maximum(np.linalg.norm(flat_n, axis=2, keepdims=True), 1e-12)
        a, b, meet = _closest_points(flat_p[:, 0], flat_n[:, 0], flat_p[:, 1], flat_n[:, 1])
        centre = (a + b) / 2.0
        radius = (np.linalg.norm(flat_p[:, 0] - centre, axis=1) + np.linalg.norm(flat_p[:, 1] - centre, axis=1)) / 2
        return np.column_stack([centre, axis, radius]), ok & meet

    @staticmethod
    def distances(h, pts, nrm):
        rel = pts[None] - h[:, None, :3]
        axis = h[:, None, 3:6]
        radial = rel - _dot(rel, axis)[..., None] * axis
        rho = np.linalg.norm(radial, axis=2)
        return np.abs(rho - h[:, 6:7]), np.abs(_dot(radial, nrm[None])) / np.maximum(rho, 1e-12)

    @staticmethod
    def start(seed, h, near):
        return plane_frame(h[:3], h[3:6]), np.array([0.0, 0.0, 0.0, 0.0, h[6]])

    @staticmethod
    def _axial(x, q):
        return np.einsum("ij,jk->ik", q - np.array([x[2], x[3], 0.0]), _tilt(x))

    @classmethod
    def residual(cls, x, q):
        a = cls._axial(x, q)
        return np.hypot(a[:, 0], a[:, 1]) - x[4]

    @staticmethod
    def outward(x, q):
        return _unit(np.column_stack([q[:, 0], q[:, 1], np.zeros(len(q))]))

    @staticmethod
    def rebase(frame, x):
        return frame @ Frame.from_rt(_tilt(x), [x[2], x[3], 0.0]), np.r_[0.0, 0.0, 0.0, 0.0, x[4:]]

    @staticmethod
    def flatness(x, diag):
        return _too_large_radius(x[4], diag)

    @staticmethod
    def build(frame, x, q_in, sense, rms, fraction, source):
        radius = float(x[4])
        # A deterministic axis sign: its largest component positive.
        z = frame.rotation[:, 2]
        if z[np.argmax(np.abs(z))] < 0:
            frame, q_in = _turn_over(frame, q_in)
        frame = _revolved_frame(frame, q_in)
        return CylinderNominal(part_frame=frame, radius_mm=radius, half_angle_deg=0.0, sense=sense,
                               rms_mm=rms, inlier_fraction=fraction)


class _Cone(_Cylinder):
    """Cone: hypothesis (K, 7) apex, axis direction (towards the wide end), half-angle (rad);
    least-squares parameters (tilt x, tilt y, shift x, shift y, r0, half-angle) in a frame whose
    Z is the axis, r0 the radius at its origin. Also seeded from the best cylinder: a taper of a
    few degrees has its apex far away, where three tangent planes meet badly."""

    kind, sample_size = "cone", 3
    seeds = ("cone", "cylinder")

    @staticmethod
    def hypotheses(p, n):
        # The three tangent planes meet at the apex.
        det = np.linalg.det(n)
        ok = np.abs(det) > 1e-3
        system = np.where(ok[:, None, None], n, np.eye(3))
        apex = np.linalg.solve(system, _dot(n, p)[..., None])[..., 0]
        # The unit directions from the apex to the points lie on a circle about the axis.
        e = _unit(p - apex[:, None])
        axis = _unit(np.cross(e[:, 1] - e[:, 0], e[:, 2] - e[:, 0]))
        axis = axis * np.where(_dot(axis, e.sum(axis=1)) < 0, -1.0, 1.0)[:, None]
        angles = np.arccos(np.clip(_dot(e, axis[:, None]), -1.0, 1.0))
        half = angles.mean(axis=1)
        ok &= (half > math.radians(0.5)) & (half < math.radians(80.0))
        return np.column_stack([apex, axis, half]), ok & np.isfinite(half)

    @staticmethod
    def distances(h, pts, nrm):
        rel = pts[None] - h[:, None, :3]
        axis = h[:, None, 3:6]
        z = _dot(rel, axis)
        radial = rel - z[..., None] * axis
        rho = np.maximum(np.linalg.norm(radial, axis=2), 1e-12)
        c, s = np.cos(h[:, 6:7]), np.sin(h[:, 6:7])
        normal_dot = c * _dot(radial, nrm[None]) / rho - s * _dot(axis, nrm[None])
        return np.abs(rho * c - z * s), np.abs(normal_dot)

    @staticmethod
    def start(seed, h, near):
        if seed == "cylinder":
            frame, x = _Cylinder.start(seed, h, near)
            return frame, np.r_[x, 0.0]
        height = float(np.mean((near - h[:3]) @ h[3:6]))
        frame = plane_frame(h[:3] + height * h[3:6], h[3:6])
        return frame, np.array([0.0, 0.0, 0.0, 0.0, height * math.tan(h[6]), h[6]])

    @classmethod
    def residual(cls, x, q):
        a = cls._axial(x, q)
        return (np.hypot(a[:, 0], a[:, 1]) - x[4]) * math.cos(x[5]) - a[:, 2] * math.sin(x[5])

    @staticmethod
    def outward(x, q):
        radial = _Cylinder.outward(x, q)
        return radial * math.cos(x[5]) - np.array([0.0, 0.0, math.sin(x[5])])

    @staticmethod
    def flatness(x, diag):
        if abs(x[5]) > math.radians(85.0):
            return f"has opened to a half-angle of {math.degrees(abs(x[5])):.1f} deg"
        # Across its generators the cone curves with radius r / cos(half-angle).
        return _too_large_radius(x[4] / math.cos(x[5]), diag)

    @staticmethod
    def build(frame, x, q_in, sense, rms, fraction, source):
        radius, half = float(x[4]), float(x[5])
        if half < 0:            # the radius shrinks along +Z: turn the frame so that it grows
            frame, q_in = _turn_over(frame, q_in)
            half = -half
        if radius <= 0:
            raise DegenerateInputError(f"{source}: no cone fits the points (its apex lies inside the scan)")
        mid = 0.5 * float(np.sum(np.percentile(q_in[:, 2], [0.5, 99.5])))
        radius += mid * math.tan(half)
        frame = _revolved_frame(frame, q_in)
        return ConeNominal(part_frame=frame, radius_mm=radius, half_angle_deg=math.degrees(half),
                           sense=sense, rms_mm=rms, inlier_fraction=fraction)


def _too_large_radius(radius, diag) -> str | None:
    if abs(radius) > FLAT_RADIUS_RATIO * diag:
        return f"has a radius of {abs(radius):.0f} mm, far larger than the scan"
    return None


def _turn_over(frame: Frame, q: np.ndarray):
    """The frame turned half a turn about its X (Z reversed), and the points' coordinates in it."""
    flip = np.diag([1.0, -1.0, -1.0])
    return frame @ Frame.from_rt(flip, np.zeros(3)), q @ flip


def _revolved_frame(frame: Frame, q_in: np.ndarray) -> Frame:
    """The axis frame moved along Z to the middle of the inliers' axial extent and turned about Z
    so that X points away from the middle of the widest unscanned sector: the seam of u (θ = ±π)
    lies where the scan saw least."""
    step = max(1, len(q_in) // 100000)
    theta = np.sort(np.arctan2(q_in[::step, 1], q_in[::step, 0]))
    gaps = np.diff(np.r_[theta, theta[0] + 2 * np.pi])
    k = int(np.argmax(gaps))
    seam = theta[k] + gaps[k] / 2.0
    mid = 0.5 * float(np.sum(np.percentile(q_in[:, 2], [0.5, 99.5])))
    turn = Rotation.from_euler("z", seam + np.pi).as_matrix()
    return frame @ Frame.from_rt(turn, [0.0, 0.0, mid])


SHAPES = {"sphere": _Sphere, "cylinder": _Cylinder, "cone": _Cone}


def _oriented_sample(points: np.ndarray):
    """A thinned copy of the points with unoriented unit normals, for RANSAC: voxel centroids
    (edge 1/250 of the scan's diagonal), normals from their 16 nearest neighbours (Open3D), at
    most :data:`RANSAC_SAMPLE` of them. Returns the points, normals and the voxel edge (mm)."""
    o3d = open3d_quiet()

    rng = np.random.default_rng(RANSAC_SEED)

    diag = float(np.linalg.norm(np.ptp(points, axis=0)))
    voxel = diag / 250.0
    coarse = voxel_down_sample(points, voxel) if len(points) > 50000 else points
    cloud = to_open3d(coarse)
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(knn=16))
    normals = np.asarray(cloud.normals)
    keep = rng.choice(len(coarse), min(len(coarse), RANSAC_SAMPLE), replace=False)
    return coarse[keep], normals[keep], voxel


def _ransac(seed: str, sample, normals, threshold, rng):
    """The best hypothesis of shape ``seed`` over ``RANSAC_ROUNDS`` batches of minimal sets, and
    its support (points within ``threshold`` mm whose normals agree) among the scored points."""
    shape = SHAPES[seed]
    score_index = rng.choice(len(sample), min(len(sample), RANSAC_SCORE_POINTS), replace=False)
    pts, nrm = sample[score_index], normals[score_index]
    cos_tol = math.cos(math.radians(RANSAC_NORMAL_DEG))
    best, best_support = None, 0
    for _ in range(RANSAC_ROUNDS):
        index = rng.integers(0, len(sample), (RANSAC_BATCH, shape.sample_size))
        h, ok = shape.hypotheses(sample[index], normals[index])
        h = h[ok & np.isfinite(h).all(axis=1)]
        if not len(h):
            continue
        dist, cos = shape.distances(h, pts, nrm)
        support = np.count_nonzero((dist < threshold) & (cos > cos_tol), axis=1)
        k = int(np.argmax(support))
        if support[k] > best_support:
            best, best_support = h[k], int(support[k])
    return best, best_support / len(pts)


def _fit_primitive(points, kind: str, source: str, normals, oriented=None) -> Nominal:
    """RANSAC (see the module docstring), then :func:`_robust_least_squares`, then the side of
    the material and the part frame. ``oriented``: the points' :func:`_oriented_sample`, when
    the caller has it already (:func:`rank_nominals` fits several shapes to one scan)."""
    points = _checked(points, kind, source)
    shape = SHAPES[kind]
    rng = np.random.default_rng(RANSAC_SEED + 1)
    sample, sample_normals, voxel = oriented or _oriented_sample(points)
    threshold = max(0.05, voxel * 0.5)
    seeds = [(seed, *_ransac(seed, sample, sample_normals, threshold, rng))
             for seed in getattr(shape, "seeds", (kind,))]
    seed, h, support = max(seeds, key=lambda s: s[2])
    if h is None or support < 0.05:
        raise DegenerateInputError(f"{source}: no {kind} fits the points (RANSAC found none through "
                                   "5 % of them)")
    dist, _ = SHAPES[seed].distances(h[None], sample, sample_normals)
    frame, x = shape.start(seed, h, sample[dist[0] < threshold])
    frame, x, q, d, inliers, band = _robust_least_squares(points, shape, frame, x, 3.0 * threshold,
                                                          rng, source)
    fraction = float(inliers.mean())
    if fraction < MIN_INLIER_FRACTION:
        raise DegenerateInputError(f"{source}: the best {kind} fits only {100 * fraction:.0f} % of the "
                                   "points")
    rms = float(np.sqrt(np.mean(d[inliers] ** 2)))
    step = max(1, int(inliers.sum()) // 50000)
    q_in = q[inliers][::step]
    out = shape.outward(x, q_in)
    viewer = frame.inverse().apply(np.zeros(3))
    scan_dot = None
    if normals is not None and len(normals) == len(points):
        scan_dot = _dot(np.asarray(normals, float)[inliers][::step] @ frame.rotation, out)
    sense = _material_side(d, inliers, band, _dot(viewer - q_in, out), scan_dot,
                           viewer_outside=bool(shape.residual(x, viewer[None])[0] > 0))
    return shape.build(frame, x, q[inliers], sense, rms, fraction, source)


def _robust_least_squares(points, shape, frame, x, band, rng, source, iterations=ROBUST_ITERATIONS):
    """Levenberg–Marquardt on the points within ``band`` of the model, repeated with the band
    re-estimated from the residuals until the inliers settle (a pass that does not converge
    after the first means the shape does not fit: DegenerateInputError); on a random working set of at most
    :data:`LSQ_POINTS` points (as good as all of them for a handful of parameters), the final
    residuals and inliers on all. The model lives in ``frame`` (parameters ``x``: small
    corrections and the sizes), which is moved onto the correction after every pass so that the
    corrections stay small. Returns the frame, parameters, all points in the frame, their
    residuals (mm, positive away from the axis or centre), the inlier mask and the final band."""
    work = points if len(points) <= LSQ_POINTS else points[rng.choice(len(points), LSQ_POINTS, replace=False)]
    diag = float(np.linalg.norm(np.ptp(work, axis=0)))
    q = _into(frame, work)
    inliers = np.abs(shape.residual(x, q)) < band
    for n_pass in range(iterations):
        if inliers.sum() < min(MIN_POINTS, len(work)):
            raise DegenerateInputError(f"{source}: no {shape.kind} fits enough of the points")
        fit = least_squares(shape.residual, x, args=(q[inliers],), method="lm", x_scale="jac",
                            max_nfev=LSQ_EVALUATIONS)
        # A good model settles in a few evaluations from RANSAC's start and in fewer on every
        # later pass; one that keeps drifting (a cone opening on a plate) is no fit at all.
        if fit.status == 0 and n_pass > 0:
            raise DegenerateInputError(f"{source}: no {shape.kind} fits the points (its least-squares fit "
                                       "does not settle)")
        x = fit.x
        flat = shape.flatness(x, diag)
        if flat:
            raise DegenerateInputError(f"{source}: the best {shape.kind} {flat}: the surface is flat "
                                       "(use --nominal plane)")
        frame, x = shape.rebase(frame, x)
        q = _into(frame, work)
        d = shape.residual(x, q)
        band = _inlier_band(d, inliers)
        settled = np.abs(d) < band
        changed = np.count_nonzero(settled != inliers)
        inliers = settled
        if changed <= 1e-3 * len(work):
            break
    q = _into(frame, points)
    d = shape.residual(x, q)
    return frame, x, q, d, np.abs(d) < band, band


def _into(frame: Frame, points: np.ndarray) -> np.ndarray:
    """(n, 3) scanner-frame points in ``frame``'s coordinates. Written out with einsum: for
    tall (n, 3) arrays it beats a threaded BLAS product on a busy machine many times over."""
    return np.einsum("ij,jk->ik", np.asarray(points, float) - frame.translation, frame.rotation)


def fit_sphere(points: np.ndarray, source: str = "scan", normals: np.ndarray | None = None) -> SphereNominal:
    """Robust sphere through (n, 3) points (a ball or a ball seat); see the module docstring."""
    return _fit_primitive(points, "sphere", source, normals)


def fit_cylinder(points: np.ndarray, source: str = "scan", normals: np.ndarray | None = None) -> CylinderNominal:
    """Robust cylinder through (n, 3) points (a shaft or a bore); see the module docstring."""
    return _fit_primitive(points, "cylinder", source, normals)


def fit_cone(points: np.ndarray, source: str = "scan", normals: np.ndarray | None = None) -> ConeNominal:
    """Robust cone through (n, 3) points (a taper or a conical seat); see the module docstring."""
    return _fit_primitive(points, "cone", source, normals)


# --------------------------------------------------------------------------- which side is the material?

@dataclass(frozen=True)
class MaterialSide:
    """Which side of the nominal is the material, and the evidence that decided it."""

    evidence: str
    outward: tuple | None = None        # a plane's outward normal (scanner frame), after the decision

    def to_json(self) -> dict:
        out = {"evidence": self.evidence}
        if self.outward is not None:
            out["outward_normal"] = [round(float(x), 6) for x in self.outward]
        return out


def orient_material(fitted: Nominal, scan_normals: bool, air_direction=None) -> tuple[Nominal, MaterialSide]:
    """Decide which side of ``fitted`` is the material from what the scan tells, strongest first:
    the scanner's own normals in the file (``scan_normals``: they point to the air, the side the
    surface was seen from; the fit already used them); the support the part stands on
    (``air_direction``: a unit vector from the table or fixture plate towards the part, found by
    segmentation: a face turned towards the support is the part's underside, so a plane whose
    outward normal points at the support is turned over); a model nominal's own outward normals;
    else the fit's own guess (the points off the surface, then the scanner's position).
    Returns the (possibly turned over) nominal and the evidence."""
    if scan_normals:
        return fitted, MaterialSide("the scan's own normals (the side each point was seen from)", _outward(fitted))
    if getattr(fitted, "surface", None) is not None:
        return fitted, MaterialSide("the nominal model's outward normals", None)
    if air_direction is not None and fitted.kind == "plane":
        air = np.asarray(air_direction, float) / np.linalg.norm(air_direction)
        if fitted.normal @ air < 0:
            frame = plane_frame(fitted.origin, -fitted.normal, x_hint=fitted.part_frame.rotation[:, 0])
            fitted = PlaneNominal(part_frame=frame, rms_mm=fitted.rms_mm, inlier_fraction=fitted.inlier_fraction)
        return fitted, MaterialSide("the support plane under the part (its air side faces away from the "
                                    "table or fixture it stands on)", _outward(fitted))
    return fitted, MaterialSide("the points off the surface (missing material lies below it), else the scanner's "
                                "position: the scan has no normals and no support plane was found", _outward(fitted))


def _outward(fitted: Nominal):
    return tuple(fitted.normal) if fitted.kind == "plane" else None


# --------------------------------------------------------------------------- does the fit explain the scan?

EXPLAINED_SIGMAS = 4.0          # a point within this many scan-noise sigmas (or the defect threshold) is explained
MIN_EXPLAINED_SHARE = 0.5       # a nominal must explain at least this share of the scanned surface
EXPLAINED_EXTENT_SHARE = 0.005  # ... within 0.5 % of the scan's extent (or 4 noise sigmas, or the threshold)
AUTO_SHARE_GAIN = 0.2           # auto takes a curved kind over a plane that explains the scan only for this much more
NOISE_NEIGHBOURS = 16


def scan_noise_mm(points: np.ndarray, sample: int = 3000, seed: int = 0) -> float:
    """The scanner's own noise (mm), independent of any nominal: the median RMS distance of a
    point's ``NOISE_NEIGHBOURS`` nearest neighbours to their least-squares plane, over a random
    ``sample`` of the points (local patches a fraction of a mm across: curvature adds nothing
    measurable; an edge or a wall adds to few of them, and the median ignores those)."""
    from scipy.spatial import cKDTree

    points = np.asarray(points, float)
    rng = np.random.default_rng(seed)
    centres = points[rng.choice(len(points), min(sample, len(points)), replace=False)]
    _, index = cKDTree(points).query(centres, k=min(NOISE_NEIGHBOURS, len(points)))
    patches = points[index] - points[index].mean(axis=1, keepdims=True)
    # The smallest eigenvalue of each patch's scatter is its mean squared distance to its plane.
    smallest = np.linalg.eigvalsh(np.einsum("kni,knj->kij", patches, patches) / patches.shape[1])[:, 0]
    return float(np.median(np.sqrt(np.clip(smallest, 0.0, None))))


def explained_band_mm(points: np.ndarray, noise_mm: float | None = None) -> float:
    """How near the nominal a scan point must lie to be explained by it (mm): ``EXPLAINED_SIGMAS``
    times the scan's own noise, and at least ``EXPLAINED_EXTENT_SHARE`` of the scan's extent (a
    form tolerance: a real plate is warped by welding heat by a few tenths over 100 mm, and is
    still a plate; a plane on a shaft leaves most of it millimetres away)."""
    points = np.asarray(points, float)
    noise = scan_noise_mm(points) if noise_mm is None else noise_mm
    return max(EXPLAINED_SIGMAS * noise, EXPLAINED_EXTENT_SHARE * float(np.linalg.norm(np.ptp(points, axis=0))))


def explained_share(fitted: Nominal, points: np.ndarray, band_mm: float) -> float:
    """Share of ``points`` (those on the nominal) within ``band_mm`` of ``fitted``."""
    w = fitted.signed_deviation(points)
    w = w[np.isfinite(w)]
    return float(np.mean(np.abs(w) < band_mm)) if len(w) else 0.0


@dataclass(frozen=True)
class FitCheck:
    """How well a nominal explains the scanned surface: ``explained_share`` of the surface
    points within ``band_mm`` of it (:func:`explained_band_mm`, at least the defect threshold);
    ``warning`` (None when the share is at least ``MIN_EXPLAINED_SHARE``):
    the nominal leaves much of the sound surface far from it (a plane forced on a shaft), so
    what it calls defects would be phantoms."""

    explained_share: float
    band_mm: float
    scan_noise_mm: float
    warning: str | None

    def to_json(self) -> dict:
        return {"explained_share": round(self.explained_share, 4), "band_mm": round(self.band_mm, 4),
                "scan_noise_mm": round(self.scan_noise_mm, 5)}


def check_fit(nominal: Nominal, points: np.ndarray, deviation: np.ndarray, threshold_mm: float) -> FitCheck:
    """:class:`FitCheck` of ``nominal`` over the surface ``points`` (n, 3) and their signed
    ``deviation`` from it (n,, NaN: off the nominal). A real defect covers a minority of the
    surface (a worn band a third of a shaft, grooves a few percent of a plate); a wrong kind of
    surface leaves most of it outside the band (a plane on a shaft: 20-40 % inside)."""
    noise = scan_noise_mm(points)
    band = max(explained_band_mm(points, noise), threshold_mm)
    w = np.asarray(deviation, float)
    w = w[np.isfinite(w)]
    share = float(np.mean(np.abs(w) < band)) if len(w) else 0.0
    warning = None
    if share < MIN_EXPLAINED_SHARE:
        warning = (f"the {nominal.kind} nominal explains only {100 * share:.0f} % of the scanned surface "
                   f"(within {band:.2f} mm; at least {100 * MIN_EXPLAINED_SHARE:.0f} % expected): it is not "
                   "the part's surface (try --nominal auto or the part's CAD/mesh)")
    return FitCheck(share, band, noise, warning)


# --------------------------------------------------------------------------- free-form

def fit_freeform(points: np.ndarray, source: str = "scan", normals: np.ndarray | None = None,
                 knot_spacing_mm: float | None = None, smoothing: float = 1e-3,
                 iterations: int = ROBUST_ITERATIONS, max_fit_points: int = FREEFORM_POINTS) -> FreeformNominal:
    """A smooth height field over the points' principal plane (the part frame), fitted to the
    sound surface: a cubic B-spline with knots every ``knot_spacing_mm`` (default: a tenth of
    the larger extent) and a second-difference penalty of relative weight ``smoothing`` on its
    coefficients (a P-spline), refitted with the points beyond 3 robust sigma left out, so a
    defect does not pull it down; over the hole it leaves, the penalty bridges the surface
    smoothly from the sound rim. Suits surfaces that are height fields over that plane (slopes
    well under 90°)."""
    from scipy.interpolate import NdBSpline
    from scipy.sparse import csr_array

    points = _checked(points, "free-form surface", source)
    centroid, axes = _principal_axes(points)
    frame = plane_frame(centroid, axes[2], x_hint=axes[0])
    q = _into(frame, points)
    lo, hi = q[:, :2].min(axis=0), q[:, :2].max(axis=0)
    spacing = knot_spacing_mm or float(max(hi - lo)) / 10.0
    knots = tuple(_clamped_knots(lo[i], hi[i], spacing) for i in (0, 1))
    shape = (len(knots[0]) - 4, len(knots[1]) - 4)
    rng = np.random.default_rng(RANSAC_SEED)
    fit = rng.choice(len(q), min(len(q), max_fit_points), replace=False)
    design = NdBSpline.design_matrix(q[fit, :2], knots, 3)
    # scipy sizes the matrix by the last basis function that has data: give it all of them.
    design = csr_array((design.data, design.indices, design.indptr), shape=(len(fit), shape[0] * shape[1]))
    height = q[fit, 2]
    penalty = _difference_penalty(*shape)
    inliers = np.ones(len(fit), bool)
    weight = None
    for _ in range(iterations):
        rows = design[np.flatnonzero(inliers)]
        normal_matrix = (rows.T @ rows).toarray()
        if weight is None:
            weight = smoothing * np.trace(normal_matrix) / np.trace(penalty)
        coefficients = np.linalg.solve(normal_matrix + weight * penalty, rows.T @ height[inliers])
        residual = height - design @ coefficients
        band = _inlier_band(residual, inliers)
        settled = np.abs(residual) < band
        changed = np.count_nonzero(settled != inliers)
        inliers = settled
        if inliers.sum() < MIN_POINTS:
            raise DegenerateInputError(f"{source}: no smooth surface fits enough of the points")
        if changed <= 1e-4 * len(fit):
            break
    coefficients = coefficients.reshape(shape)
    nominal = FreeformNominal(frame, knots[0], knots[1], coefficients, 0.0, 1.0)
    d = q[:, 2] - nominal.height(q)
    inliers = np.abs(d) < band
    step = max(1, int(inliers.sum()) // 50000)
    q_in = q[inliers][::step]
    out = frame.inverse().apply_vector(nominal.normal_at(q_in))
    viewer = frame.inverse().apply(np.zeros(3))
    scan_dot = None
    if normals is not None and len(normals) == len(points):
        scan_dot = _dot(np.asarray(normals, float)[inliers][::step] @ frame.rotation, out)
    sense = _material_side(d, inliers, band, _dot(viewer - q_in, out), scan_dot,
                           viewer_outside=bool(viewer[2] > nominal.height(viewer[None])[0]))
    if sense < 0:           # the material is above: turn the frame over (v and z reversed)
        frame = frame @ Frame.from_rt(np.diag([1.0, -1.0, -1.0]), np.zeros(3))
        knots = (knots[0], -knots[1][::-1])
        coefficients = -coefficients[:, ::-1]
        d = -d
    rms = float(np.sqrt(np.mean(d[inliers] ** 2)))
    return FreeformNominal(frame, knots[0], knots[1], coefficients, rms, float(inliers.mean()))


def _clamped_knots(lo: float, hi: float, spacing: float) -> np.ndarray:
    """Knot vector of a clamped cubic B-spline over [lo, hi] with intervals of about ``spacing``."""
    count = max(1, int(math.ceil((hi - lo) / spacing)))
    return np.r_[[lo] * 3, np.linspace(lo, hi, count + 1), [hi] * 3]


def _difference_penalty(mu: int, mv: int) -> np.ndarray:
    """(mu·mv, mu·mv) sum of squared second differences of a coefficient grid along u and v."""
    du, dv = np.diff(np.eye(mu), 2, axis=0), np.diff(np.eye(mv), 2, axis=0)
    return np.kron(du.T @ du, np.eye(mv)) + np.kron(np.eye(mu), dv.T @ dv)


FITTERS = {"plane": fit_plane, "cylinder": fit_cylinder, "sphere": fit_sphere, "cone": fit_cone,
           "freeform": fit_freeform, "auto": fit_auto}
