"""The bundled sample: the paper's experiment (PAPER.md §3) as a deterministic, generated case.

An A3 (Q235) steel plate, 300 x 200 x 20 mm, with two milled grooves on its top face:

* groove 1, ball-end milled, round bottom: 80 x 15 mm, 3 mm deep. Cut by a ball of radius
  R = (7.5² + 3²) / (2·3) = 10.875 mm whose centre runs 65 mm along the plate's X axis,
  7.875 mm above the groove bottom (so the cut is 15 mm wide and 3 mm deep, with half-spherical ends).
* groove 2, flat-bottomed: 60 x 25 mm, 5 mm deep, vertical walls, 5 mm corner radii in plan
  (a flat end mill's pocket).

What the cell would measure is generated with it: a handheld-scanner point cloud of the grooved
face (about 1 M points, noise sigma 0.03 mm, uneven density from overlapping scan passes, a few
per-mille outliers, sparse points on steep walls), expressed in the scanner's own frame, and the
exact ground truth of each groove computed analytically.

Frames: the *plate* frame has its origin at the centre of the top face, X along the 300 mm side,
Z up out of the material. ``plate_in_base`` places it in the robot cell; ``plate_in_scanner`` is
where the scanner saw it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .frames import Frame

PLATE_SIZE_MM = (300.0, 200.0, 20.0)


@dataclass(frozen=True)
class BallGroove:
    """A ball-end-milled groove along X: ball radius ``radius``, centre path from ``start`` to
    ``end`` (plate XY, mm), ``depth`` below the top face."""

    start: tuple[float, float]
    end: tuple[float, float]
    radius: float
    depth: float

    def depth_at(self, xy: np.ndarray) -> np.ndarray:
        r = _distance_to_segment(xy, np.array(self.start), np.array(self.end))
        inside = r < self.radius
        z_bottom = np.full(len(xy), np.inf)
        z_bottom[inside] = (self.radius - self.depth) - np.sqrt(self.radius ** 2 - r[inside] ** 2)
        return np.clip(-z_bottom, 0.0, None)

    @property
    def half_width(self) -> float:
        return math.sqrt(self.radius ** 2 - (self.radius - self.depth) ** 2)

    def truth(self) -> dict:
        R, d, c = self.radius, self.depth, self.half_width
        path = float(np.hypot(*(np.array(self.end) - self.start)))
        segment_area = R * R * math.acos((R - d) / R) - (R - d) * c
        cap_volume = math.pi * d * d * (3 * R - d) / 3.0
        return {"kind": "ball-end groove", "length_mm": path + 2 * c, "width_mm": 2 * c,
                "volume_mm3": path * segment_area + cap_volume,
                "area_mm2": path * 2 * c + math.pi * c * c, "max_depth_mm": d,
                "centre_xy": [float(v) for v in (np.array(self.start) + self.end) / 2]}


@dataclass(frozen=True)
class FlatPocket:
    """A flat-bottomed pocket with vertical walls: ``size`` (x, y) mm, plan corner radius
    ``corner_radius``, centred at ``centre`` (plate XY), ``depth`` below the top face."""

    centre: tuple[float, float]
    size: tuple[float, float]
    corner_radius: float
    depth: float

    def inside(self, xy: np.ndarray) -> np.ndarray:
        q = np.abs(xy - np.array(self.centre)) - (np.array(self.size) / 2 - self.corner_radius)
        outside = np.linalg.norm(np.clip(q, 0, None), axis=1) + np.minimum(q.max(axis=1), 0)
        return outside < self.corner_radius

    def depth_at(self, xy: np.ndarray) -> np.ndarray:
        return np.where(self.inside(xy), self.depth, 0.0)

    def plan_area(self) -> float:
        a, b = self.size
        return a * b - (4 - math.pi) * self.corner_radius ** 2

    def boundary(self, n: int) -> np.ndarray:
        """(n, 2) points evenly spaced along the pocket's outline."""
        from shapely.geometry import box

        a, b = np.array(self.size) / 2 - self.corner_radius
        outline = box(-a, -b, a, b).buffer(self.corner_radius, quad_segs=32).exterior
        s = np.linspace(0, outline.length, n, endpoint=False)
        return np.array([outline.interpolate(t).coords[0] for t in s]) + self.centre

    def truth(self) -> dict:
        return {"kind": "flat-bottomed pocket", "length_mm": self.size[0], "width_mm": self.size[1],
                "volume_mm3": self.plan_area() * self.depth, "area_mm2": self.plan_area(),
                "max_depth_mm": self.depth, "centre_xy": list(self.centre)}


def _distance_to_segment(xy, a, b):
    ab = b - a
    length2 = float(ab @ ab)
    t = np.clip(((xy - a) @ ab) / length2, 0.0, 1.0) if length2 > 0 else np.zeros(len(xy))
    return np.linalg.norm(xy - (a + np.outer(t, ab)), axis=1)


@dataclass(frozen=True, eq=False)
class SampleCase:
    """The generated case: scan points (scanner frame) and everything known about them."""

    points: np.ndarray
    grooves: tuple
    plate_in_scanner: Frame
    plate_in_base: Frame
    noise_mm: float
    outlier_count: int
    truth: list = field(default_factory=list)
    cell: "CellRecording | None" = None

    @property
    def scanner_to_base(self) -> Frame:
        """Maps scanner coordinates to robot base coordinates (the true KUKA BASE of the scan)."""
        return self.plate_in_base @ self.plate_in_scanner.inverse()

    def truth_in_scanner(self) -> list[dict]:
        """Ground truth per groove with its centre in the scanner frame."""
        out = []
        for g in self.truth:
            t = dict(g)
            t["centre_scanner"] = list(self.plate_in_scanner.apply([*g["centre_xy"], 0.0]))
            out.append(t)
        return out


def paper_grooves() -> tuple:
    """The two grooves of the sample (plate frame, mm)."""
    ball = BallGroove(start=(-92.5, 45.0), end=(-27.5, 45.0), radius=10.875, depth=3.0)
    pocket = FlatPocket(centre=(55.0, -35.0), size=(60.0, 25.0), corner_radius=5.0, depth=5.0)
    return ball, pocket


def make_sample(n_points: int = 1_000_000, noise_mm: float = 0.03, outlier_fraction: float = 0.003,
                seed: int = 20141, plate_in_base: Frame | None = None,
                with_cell: bool = False) -> SampleCase:
    """Generate the sample deterministically (same ``seed``, same points). ``with_cell`` adds what
    the cell records for its calibration (:class:`CellRecording`): tooling balls on the plate,
    seen in the scan, and the taught robot poses."""
    grooves = paper_grooves()
    plate_in_scanner = scanner_view()
    points, n_out = scan_plate(grooves, PLATE_SIZE_MM[:2], n_points, noise_mm, outlier_fraction,
                               np.random.default_rng(seed))
    if plate_in_base is None:
        plate_in_base = Frame.from_kuka(900.0, 0.0, 250.0, 0.0, 0.0, 0.0)
    cell = None
    if with_cell:
        cell_rng = np.random.default_rng(seed + 1)
        cell = record_cell(plate_in_base, cell_rng)
        balls = scan_tooling_balls(cell.ball_centres_plate, cell.ball_diameter_mm / 2, noise_mm, cell_rng)
        points = np.vstack([points, balls])[cell_rng.permutation(len(points) + len(balls))]
    return SampleCase(points=plate_in_scanner.apply(points), grooves=grooves,
                      plate_in_scanner=plate_in_scanner, plate_in_base=plate_in_base,
                      noise_mm=noise_mm, outlier_count=n_out, truth=[g.truth() for g in grooves],
                      cell=cell)


# --- the cell's calibration data ---------------------------------------------------------------------
#: The torch as actually mounted: a straight 350 mm torch along flange X, a little off its
#: drawing (the robot model's default tool), as torches are after a crash or a nozzle change.
TRUE_TOOL = Frame.from_kuka(351.2, -0.8, 1.6, 0.3, 89.2, -0.5)
#: The calibration cone's apex, fixed on the table beside the plate (robot base, mm).
CONE_APEX_BASE = np.array([700.0, -380.0, 180.0])


@dataclass(frozen=True, eq=False)
class CellRecording:
    """What the cell records for the paper's calibration (PAPER.md §2), with the truth behind it.

    ``pivot_poses``: taught flange poses (robot base) with the torch tip on the cone apex, in
    different orientations; ``plane_pose``: the flange pose with the torch perpendicular to the
    table (parallel to base XY); ``ball_touch_poses``: for each tooling ball, the flange pose with
    the torch tip on the top of the ball, torch vertical. Recorded values carry the robot's
    repeatability (``pose_noise_mm``, ``angle_noise_deg``).
    """

    true_tool: Frame
    cone_apex_base: np.ndarray
    pivot_poses: tuple
    plane_pose: Frame
    ball_diameter_mm: float
    ball_centres_plate: np.ndarray
    ball_centres_base: np.ndarray
    ball_touch_poses: tuple
    pose_noise_mm: float
    angle_noise_deg: float


def record_cell(plate_in_base: Frame, rng: np.random.Generator, pose_noise_mm: float = 0.03,
                angle_noise_deg: float = 0.01, ball_diameter_mm: float = 20.0) -> CellRecording:
    """Generate the taught poses for the TCP and frame calibrations of the sample's cell."""
    from scipy.spatial.transform import Rotation

    def recorded(tcp_pose: Frame) -> Frame:
        flange = tcp_pose @ TRUE_TOOL.inverse()
        noise = Rotation.from_rotvec(np.radians(rng.normal(0, angle_noise_deg, 3))).as_matrix()
        return Frame.from_rt(flange.rotation @ noise, flange.translation + rng.normal(0, pose_noise_mm, 3))

    down = np.diag([1.0, -1.0, -1.0])  # tool Z pointing down (the paper's R_0T)
    # Six orientations about the apex: tilted 25-40 deg towards different sides, turned about the torch.
    tilts = [(30, 0, 0), (35, 90, 60), (25, 180, -45), (40, 270, 120), (30, 45, -100), (35, 225, 20)]
    pivots = []
    for tilt, azimuth, spin in tilts:
        r = (Rotation.from_euler("z", azimuth, degrees=True) * Rotation.from_euler("y", tilt, degrees=True)
             * Rotation.from_euler("z", -azimuth + spin, degrees=True)).as_matrix() @ down
        pivots.append(recorded(Frame.from_rt(r, CONE_APEX_BASE)))
    # The paper's orientation step: the torch perpendicular to the table with its X jogged
    # parallel to base X, so R_0T = diag(1, -1, -1).
    plane_pose = recorded(Frame.from_rt(down, [760.0, -300.0, 200.0]))
    radius = ball_diameter_mm / 2
    # Five tooling balls on magnetic posts at the plate's margins, centres 30 mm above its top face.
    ball_centres_plate = np.array([[-135.0, -85.0, 30.0], [135.0, -85.0, 30.0], [135.0, 85.0, 30.0],
                                   [-135.0, 85.0, 30.0], [10.0, 88.0, 30.0]])
    ball_centres_base = plate_in_base.apply(ball_centres_plate)
    touches = tuple(recorded(Frame.from_rt(down, c + [0.0, 0.0, radius])) for c in ball_centres_base)
    return CellRecording(true_tool=TRUE_TOOL, cone_apex_base=CONE_APEX_BASE, pivot_poses=tuple(pivots),
                         plane_pose=plane_pose, ball_diameter_mm=ball_diameter_mm,
                         ball_centres_plate=ball_centres_plate, ball_centres_base=ball_centres_base,
                         ball_touch_poses=touches, pose_noise_mm=pose_noise_mm, angle_noise_deg=angle_noise_deg)


def scan_tooling_balls(centres: np.ndarray, radius: float, noise_mm: float, rng: np.random.Generator,
                       density_per_mm2: float = 14.0, visible_below_deg: float = 70.0) -> np.ndarray:
    """Scanner points on the upper caps of tooling balls (plate frame): the part of each sphere
    within ``visible_below_deg`` of straight up (a handheld scanner sees a ball from above)."""
    cap_cos = np.cos(np.radians(visible_below_deg))
    area = 2 * np.pi * radius ** 2 * (1 - cap_cos)
    n = int(area * density_per_mm2)
    out = []
    for c in centres:
        z = rng.uniform(cap_cos, 1.0, n)              # uniform on the cap's area (Archimedes)
        phi = rng.uniform(0, 2 * np.pi, n)
        rho = np.sqrt(1 - z * z)
        unit = np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])
        out.append(c + radius * unit + rng.normal(0, noise_mm, (n, 3)))
    return np.vstack(out)


def scan_plate(grooves, size_xy, n_points: int, noise_mm: float, outlier_fraction: float,
               rng: np.random.Generator) -> tuple[np.ndarray, int]:
    """What a handheld scanner records of a plate's top face with ``grooves`` (plate frame, mm):
    uneven density from overlapping passes, fewer points on slopes, sparse points on vertical
    pocket walls, Gaussian noise ``noise_mm`` on every coordinate and a fraction of outliers.
    Returns the (n, 3) points and the number of outliers among them."""
    lx, ly = size_xy
    margin = 0.5  # the scanner loses the last half millimetre at the plate's edges
    n_candidates = int(n_points * 2.2)
    xy = rng.uniform([-lx / 2 + margin, -ly / 2 + margin], [lx / 2 - margin, ly / 2 - margin],
                     size=(n_candidates, 2))
    passes = 0.55 + 0.45 * np.sin(xy[:, 0] / 23.0 + 0.7) ** 2 + 0.35 * np.cos(xy[:, 1] / 17.0) ** 2
    slope_cos = np.ones(len(xy))
    for g in grooves:
        if isinstance(g, BallGroove):
            slope_cos = np.minimum(slope_cos, _ball_slope_cos(g, xy))
    keep = rng.uniform(0, passes.max(), n_candidates) < passes * slope_cos ** 2
    xy = xy[keep]
    depth = np.max([g.depth_at(xy) for g in grooves], axis=0) if grooves else np.zeros(len(xy))
    parts = [np.column_stack([xy, -depth])]
    # Vertical pocket walls: seen at a grazing angle, so sparsely (about 1 point/mm²).
    for g in grooves:
        if isinstance(g, FlatPocket):
            outline = g.boundary(max(1, int(_outline_length(g) * g.depth)))
            parts.append(np.column_stack([outline, -rng.uniform(0, g.depth, len(outline))]))
    surface = np.vstack(parts)
    if len(surface) > n_points:
        surface = surface[rng.choice(len(surface), n_points, replace=False)]
    surface = surface + rng.normal(0.0, noise_mm, surface.shape)
    n_out = int(round(outlier_fraction * len(surface)))
    outliers = rng.uniform([-lx / 2, -ly / 2, -10.0], [lx / 2, ly / 2, 10.0], size=(n_out, 3))
    points = np.vstack([surface, outliers])
    return points[rng.permutation(len(points))], n_out


def scanner_view() -> Frame:
    """The plate's pose in the handheld scanner's measuring frame: the scanner about 400 mm above
    the plate, looking down at it obliquely (its Z axis is the viewing direction)."""
    from scipy.spatial.transform import Rotation

    eye = np.array([60.0, -140.0, 380.0])          # scanner position, plate frame
    look = np.array([0.0, 0.0, 0.0]) - eye
    z = look / np.linalg.norm(look)
    x = np.cross(z, [0.3, 1.0, 0.2])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    scanner_in_plate = Frame.from_rt(np.column_stack([x, y, z]) @
                                     Rotation.from_euler("z", 17.0, degrees=True).as_matrix(), eye)
    return scanner_in_plate.inverse()


def _ball_slope_cos(ball: BallGroove, xy: np.ndarray) -> np.ndarray:
    """Cosine of the surface slope inside the ball groove (1 on flat areas)."""
    r = _distance_to_segment(xy, np.array(ball.start), np.array(ball.end))
    inside = r < ball.half_width
    cos = np.ones(len(xy))
    cos[inside] = np.sqrt(1.0 - (r[inside] / ball.radius) ** 2)
    return cos


def _outline_length(pocket: FlatPocket) -> float:
    a, b = pocket.size
    return 2 * (a + b) - (8 - 2 * math.pi) * pocket.corner_radius


# --- curved parts: shafts, tapers, ball seats, free-form sheets ------------------------------------
# Generated like the plate: points on the nominal surface, moved into the material where a defect
# removed it, thinned by what the scanner's views see (fewer points where a view grazes the
# surface), with Gaussian noise on every coordinate and optional outliers. Each generator returns
# (n, 3) points in the part's own frame (mm); ``scanner_at`` places them in a scanner's frame.

GRAZING_COS = math.cos(math.radians(80.0))   # a view sees no surface it meets at more than 80 deg


@dataclass(frozen=True)
class BallPit:
    """A pit cut by a ball (a corrosion pit, a ball-end mill's plunge): the material inside the
    ball of radius ``radius`` (mm) about ``centre`` (part frame, mm) is gone."""

    centre: tuple[float, float, float]
    radius: float

    def depth_along(self, points: np.ndarray, inward: np.ndarray) -> np.ndarray:
        """(n,) how far (mm) the ray from each nominal surface point into the material along
        ``inward`` (unit vectors) runs through the pit before it meets material; 0 outside it."""
        f = np.asarray(points, float) - np.asarray(self.centre, float)
        b = np.einsum("ij,ij->i", f, inward)
        c = np.einsum("ij,ij->i", f, f) - self.radius ** 2
        inside = c < 0
        depth = np.zeros(len(f))
        depth[inside] = -b[inside] + np.sqrt(b[inside] ** 2 - c[inside])
        return depth


@dataclass(frozen=True)
class WearBand:
    """Wear on a surface of revolution about Z (part frame): ``depth`` mm deep along the normal
    on its floor, over ``arc_deg`` of the circumference about ``centre_deg`` (angle about Z from
    X; 360 or more: all round) and ``length`` mm axially about ``centre_z``. Both spans are
    measured between the band's edges, where its depth runs out; inside each edge a cosine ramp
    ``ramp`` mm wide (arc length on the nominal surface, or axial) leads down to the floor."""

    centre_deg: float
    centre_z: float
    arc_deg: float
    length: float
    depth: float
    ramp: float = 3.0

    def depth_along(self, points: np.ndarray, inward: np.ndarray) -> np.ndarray:
        """(n,) depth (mm) of the band under each nominal surface point (along its normal)."""
        p = np.asarray(points, float)
        axial = _plateau(p[:, 2] - self.centre_z, self.length, self.ramp)
        if self.arc_deg >= 360.0:
            return self.depth * axial
        radius = np.hypot(p[:, 0], p[:, 1])
        off = np.angle(np.exp(1j * (np.arctan2(p[:, 1], p[:, 0]) - math.radians(self.centre_deg))))
        around = _plateau(off * radius, math.radians(self.arc_deg) * radius, self.ramp)
        return self.depth * axial * around


def _plateau(x: np.ndarray, length, ramp: float) -> np.ndarray:
    """1 on |x| <= length/2 − ramp, 0 beyond length/2, a half cosine between (a step if ramp 0)."""
    edge = np.asarray(length) / 2.0 - np.abs(x)
    if ramp <= 0:
        return (edge > 0).astype(float)
    return np.where(edge >= ramp, 1.0, np.where(edge > 0, 0.5 - 0.5 * np.cos(np.pi * edge / ramp), 0.0))


def scan_shaft(radius: float, length: float, defects=(), views_deg=(0.0,), n_points: int = 300_000,
               noise_mm: float = 0.03, rng: np.random.Generator | None = None,
               half_angle_deg: float = 0.0, outlier_fraction: float = 0.0) -> np.ndarray:
    """What a scanner records of a shaft (``half_angle_deg`` 0) or a taper: the surface of
    revolution about Z of radius ``radius`` at z = 0, growing by z·tan(half angle), for z in
    [−length/2, length/2] (part frame, mm), material inside; with ``defects`` (:class:`WearBand`,
    :class:`BallPit`), seen by views from the azimuths ``views_deg`` (about Z from X, each looking
    at the axis across it). One view sees about 160 deg of the circumference, three see it all."""
    rng = rng or np.random.default_rng(0)
    a = math.radians(half_angle_deg)
    r_max = radius + length / 2.0 * abs(math.tan(a))

    def sample_surface(count):
        theta = rng.uniform(-np.pi, np.pi, count)
        z = rng.uniform(-length / 2.0, length / 2.0, count)
        r = radius + z * math.tan(a)
        keep = rng.uniform(0.0, r_max, count) < r            # uniform per area: density ∝ radius
        theta, z, r = theta[keep], z[keep], r[keep]
        nominal = np.column_stack([r * np.cos(theta), r * np.sin(theta), z])
        outward = np.column_stack([math.cos(a) * np.cos(theta), math.cos(a) * np.sin(theta),
                                   np.full(len(z), -math.sin(a))])
        return nominal, outward

    views = [(math.cos(math.radians(d)), math.sin(math.radians(d)), 0.0) for d in views_deg]
    return _scan_surface(sample_surface, defects, views, n_points, noise_mm, outlier_fraction, rng)


def scan_ball_seat(radius: float, cap_deg: float = 60.0, defects=(), n_points: int = 300_000,
                   noise_mm: float = 0.03, rng: np.random.Generator | None = None,
                   outlier_fraction: float = 0.0) -> np.ndarray:
    """What a scanner above it records of a ball seat: the concave spherical cap of radius
    ``radius`` about the origin (part frame, mm), its bottom at (0, 0, −radius), reaching
    ``cap_deg`` from the bottom; the material lies outside the sphere. ``defects``: e.g. a
    :class:`BallPit` dent beyond the cap's surface."""
    rng = rng or np.random.default_rng(0)
    lowest = math.cos(math.radians(cap_deg))

    def sample_surface(count):
        polar = np.arccos(rng.uniform(lowest, 1.0, count))    # uniform per area on the cap
        azimuth = rng.uniform(-np.pi, np.pi, count)
        direction = np.column_stack([np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth),
                                     -np.cos(polar)])
        return radius * direction, -direction

    return _scan_surface(sample_surface, defects, [(0.0, 0.0, 1.0)], n_points, noise_mm,
                         outlier_fraction, rng)


def scan_sheet(height, size_xy, defects=(), n_points: int = 300_000, noise_mm: float = 0.03,
               rng: np.random.Generator | None = None, outlier_fraction: float = 0.0) -> np.ndarray:
    """What a scanner above it records of a free-form sheet: the surface z = height(xy) ((n, 2)
    -> (n,), mm) over a rectangle ``size_xy`` centred on the origin (part frame), material below,
    with ``defects`` (e.g. :class:`BallPit`)."""
    rng = rng or np.random.default_rng(0)
    lx, ly = size_xy
    step = 1e-3

    def sample_surface(count):
        xy = rng.uniform([-lx / 2, -ly / 2], [lx / 2, ly / 2], size=(count, 2))
        fx = (height(xy + [step, 0.0]) - height(xy - [step, 0.0])) / (2 * step)
        fy = (height(xy + [0.0, step]) - height(xy - [0.0, step])) / (2 * step)
        outward = np.column_stack([-fx, -fy, np.ones(count)])
        return np.column_stack([xy, height(xy)]), outward / np.linalg.norm(outward, axis=1)[:, None]

    return _scan_surface(sample_surface, defects, [(0.0, 0.0, 1.0)], n_points, noise_mm,
                         outlier_fraction, rng)


def _scan_surface(sample_surface, defects, views, n_points: int, noise_mm: float,
                  outlier_fraction: float, rng: np.random.Generator) -> np.ndarray:
    """The common part of the curved-part scans: ``sample_surface(count)`` draws nominal points
    uniformly per area with their outward normals; each is kept with the probability that its
    best view sees it (the cosine of the angle between its normal and the view direction, none
    beyond 80 deg), moved into the material by the deepest of ``defects`` under it, and given
    noise; a fraction of outliers is spread over the bounding box."""
    views = np.asarray(views, float)
    views = views / np.linalg.norm(views, axis=1)[:, None]
    kept, count = [], 0
    while count < n_points:
        nominal, outward = sample_surface(n_points)
        facing = np.max(outward @ views.T, axis=1)
        keep = (facing > GRAZING_COS) & (rng.uniform(0.0, 1.0, len(facing)) < facing)
        kept.append((nominal[keep], outward[keep]))
        count += int(keep.sum())
    nominal = np.vstack([k[0] for k in kept])[:n_points]
    inward = -np.vstack([k[1] for k in kept])[:n_points]
    depth = np.max([d.depth_along(nominal, inward) for d in defects], axis=0) if defects else 0.0
    surface = nominal + inward * np.reshape(depth, (-1, 1)) + rng.normal(0.0, noise_mm, nominal.shape)
    n_out = int(round(outlier_fraction * len(surface)))
    lo, hi = surface.min(axis=0) - 10.0, surface.max(axis=0) + 10.0
    points = np.vstack([surface, rng.uniform(lo, hi, size=(n_out, 3))])
    return points[rng.permutation(len(points))]


def scanner_at(eye, target=(0.0, 0.0, 0.0), roll_deg: float = 0.0) -> Frame:
    """The part's pose in the frame of a scanner at ``eye`` looking at ``target`` (part frame,
    mm), turned ``roll_deg`` about its viewing direction (its Z): maps part coordinates to
    scanner coordinates, so the scanner sits at the origin of the points it records."""
    from scipy.spatial.transform import Rotation

    eye = np.asarray(eye, float)
    z = np.asarray(target, float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0] if abs(z[2]) < 0.9 else [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    axes = np.column_stack([x, np.cross(z, x), z]) @ Rotation.from_euler("z", roll_deg, degrees=True).as_matrix()
    return Frame.from_rt(axes, eye).inverse()


# --- as-built scans: beads of a "true" process laid on the planned tracks -----------------------------
# For testing the closed loop (engine/replan.py) against a process that is NOT the planner's: a
# bead of its own height, width and cross-section shape, growing by ``drift`` per layer (heat
# build-up), each cross-section of the track filling what lies under it on its own (a level per
# station along the track that holds the bead's area: a short pool, round at the ends), laid on a fine
# height field of the plate (plate frame). Its surface, scanned with noise in another pose, is the
# as-built scan.

@dataclass(frozen=True)
class TrueProcess:
    """The process as it really welds: beads ``width_mm`` wide and ``height_mm`` high on the first
    layer of a defect, of cross-section ``kind`` (a :data:`beads.PROFILES` name), ``drift`` the
    relative growth of the height per layer above the first."""

    width_mm: float
    height_mm: float
    kind: str = "cosine"
    drift: float = 0.0
    pool_mm: float | None = None

    @property
    def pool_length_mm(self) -> float:
        """``pool_mm``, else one bead width (a round pool)."""
        return self.pool_mm or self.width_mm

    def height_at(self, level: int) -> float:
        return self.height_mm * (1.0 + self.drift * level)

    def area_at(self, level: int) -> float:
        from .beads import bead_area

        return bead_area(self.kind, self.width_mm, self.height_at(level))


@dataclass(eq=False)
class PlateField:
    """The plate's top face as a height field (plate frame, mm; 0 = the top face, negative below):
    cell centres ``x`` (nx,), ``y`` (ny,), heights ``z`` (ny, nx), changed in place as beads are
    laid; ``grooves``: what lies outside the field."""

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    cell_mm: float
    grooves: tuple

    @classmethod
    def of(cls, grooves, lower, upper, cell_mm: float = 0.25) -> "PlateField":
        x = np.arange(lower[0], upper[0], cell_mm) + cell_mm / 2
        y = np.arange(lower[1], upper[1], cell_mm) + cell_mm / 2
        xx, yy = np.meshgrid(x, y)
        xy = np.column_stack([xx.ravel(), yy.ravel()])
        depth = np.max([g.depth_at(xy) for g in grooves], axis=0) if grooves else np.zeros(len(xy))
        return cls(x, y, -depth.reshape(xx.shape), cell_mm, tuple(grooves))

    def heights_at(self, xy: np.ndarray) -> np.ndarray:
        """(n,) the surface height under plate points ``xy`` (n, 2): the field's (bilinear) where
        it reaches, else the grooves'."""
        from scipy.interpolate import RegularGridInterpolator

        xy = np.asarray(xy, float)
        inside = ((xy[:, 0] >= self.x[0]) & (xy[:, 0] <= self.x[-1]) & (xy[:, 1] >= self.y[0])
                  & (xy[:, 1] <= self.y[-1]))
        out = -(np.max([g.depth_at(xy) for g in self.grooves], axis=0) if self.grooves else np.zeros(len(xy)))
        out[inside] = RegularGridInterpolator((self.y, self.x), self.z)(xy[inside][:, ::-1])
        return out

    def lay(self, path_xy: np.ndarray, process: TrueProcess, level: int, area_scale: float = 1.0) -> float:
        """Lay one bead of ``process`` (its ``level``-th layer) along the polyline ``path_xy``
        ((k, 2) plate mm), round at its ends, ``area_scale`` times its area (welded slower or
        faster). Each station of the track (about
        ``process.pool_length_mm`` long) holds the bead's area times its length: its level b solves sum over the station's
        cells of max(0, b + y(r) − z) = area·length (r a cell's distance from the centre line;
        bisection, all stations at once); the level then runs linearly between the stations'
        middles (moved as a whole to keep the volume), and z becomes max(z, b + y(r)). Returns
        the volume laid (mm³)."""
        from .beads import profile

        area, height = process.area_at(level) * area_scale, process.height_at(level) * area_scale
        half = process.width_mm / 2.0
        cell = self.cell_mm
        laid = 0.0
        for a, b in zip(path_xy[:-1], path_xy[1:]):
            length = float(np.hypot(*(b - a)))
            if length <= 0:
                continue
            along = (b - a) / length
            j0, j1 = np.searchsorted(self.x, [min(a[0], b[0]) - half - cell, max(a[0], b[0]) + half + cell])
            i0, i1 = np.searchsorted(self.y, [min(a[1], b[1]) - half - cell, max(a[1], b[1]) + half + cell])
            xx, yy = np.meshgrid(self.x[j0:j1], self.y[i0:i1])
            du, dv = xx - a[0], yy - a[1]
            s = du * along[0] + dv * along[1]
            r = np.hypot(dv * along[0] - du * along[1], s - np.clip(s, 0.0, length))
            near = r < half
            if not near.any():
                continue
            rows, cols = np.nonzero(near)
            stations = max(1, int(round(length / process.pool_length_mm)))
            station = np.clip((s[near] / length * stations).astype(np.int64), 0, stations - 1)
            crown = profile(process.kind, r[near], process.width_mm, height)
            below = self.z[i0:i1, j0:j1][rows, cols]
            target = area * length / stations
            lo = np.full(stations, below.min() - height)
            hi = np.full(stations, below.max() + target / cell ** 2)
            for _ in range(40):
                mid = (lo + hi) / 2
                held = np.bincount(station, np.maximum(mid[station] + crown - below, 0.0), stations) * cell * cell
                low = held < target
                lo, hi = np.where(low, mid, lo), np.where(low, hi, mid)
            # The pool's level runs smoothly along the track between the stations' middles, moved
            # as a whole so that the bead still holds its area times its length.
            along_s = np.clip(s[near], 0.0, length)
            level = np.interp(along_s, (np.arange(stations) + 0.5) * length / stations, (lo + hi) / 2)
            lo1, hi1 = np.array(-height - area), np.array(height + area)
            for _ in range(40):
                mid = (lo1 + hi1) / 2
                low = np.sum(np.maximum(level + mid + crown - below, 0.0)) * cell * cell < area * length
                lo1, hi1 = (mid, hi1) if low else (lo1, mid)
            new = np.maximum(below, level + (lo1 + hi1) / 2 + crown)
            laid += float(np.sum(new - below)) * cell * cell
            self.z[i0 + rows, j0 + cols] = new
        return laid


def plan_tracks(the_plan, levels=None, level_offset: int = 0) -> list:
    """The bead tracks of ``the_plan`` (a :class:`job.Plan`) as the true process welds them:
    [(centre line (k, 3) scanner mm, level, area scale)], in welding order; ``level`` the bead's
    layer within its defect (bottom first, plus ``level_offset``: the layers welded before the
    plan), ``area scale`` the metal it lays relative to the plan's bead (a bead with its own
    ``area_mm2`` is welded slower or faster with the same wire feed); only the layers whose level
    (before the offset) is in ``levels`` (default all)."""
    from .beads import centre_line, process_bead

    nominal_area = process_bead(the_plan.process).area_mm2
    tracks = []
    for dp in the_plan.defect_plans:
        nominal = the_plan.inspection.map_of(dp.defect).nominal
        level_of = {layer.index: layer.level for layer in dp.layers}
        for bead in dp.beads:
            level = level_of[bead.layer]
            if levels is None or level in levels:
                scale = 1.0 if bead.area_mm2 is None else bead.area_mm2 / nominal_area
                tracks.append((nominal.from_surface(centre_line(bead)), level + level_offset, scale))
    return tracks


def lay_tracks(field: PlateField, tracks, plate_in_scanner: Frame, process: TrueProcess) -> float:
    """Lay ``tracks`` (:func:`plan_tracks`) in order with ``process`` onto ``field``. Returns the
    volume laid (mm³)."""
    to_plate = plate_in_scanner.inverse()
    return sum(field.lay(to_plate.apply(points)[:, :2], process, level, scale) for points, level, scale in tracks)


def scan_as_built(field: PlateField, scanner_pose: Frame, n_points: int = 300_000, noise_mm: float = 0.03,
                  seed: int = 7, balls=None, ball_diameter_mm: float = 20.0) -> np.ndarray:
    """What the scanner records of the plate with ``field``'s surface: points uniform over the top
    face (plate frame) at its height, Gaussian noise ``noise_mm``, tooling balls at ``balls``
    ((k, 3) plate-frame centres, e.g. the cell's) when given; in the frame of a scanner whose view
    of the plate is ``scanner_pose`` (plate -> scanner)."""
    rng = np.random.default_rng(seed)
    lx, ly = PLATE_SIZE_MM[:2]
    xy = rng.uniform([-lx / 2 + 0.5, -ly / 2 + 0.5], [lx / 2 - 0.5, ly / 2 - 0.5], size=(n_points, 2))
    points = np.column_stack([xy, field.heights_at(xy)]) + rng.normal(0.0, noise_mm, (n_points, 3))
    if balls is not None:
        points = np.vstack([points, scan_tooling_balls(np.asarray(balls, float), ball_diameter_mm / 2, noise_mm, rng)])
    return scanner_pose.apply(points[rng.permutation(len(points))])
