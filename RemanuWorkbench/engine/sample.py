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
