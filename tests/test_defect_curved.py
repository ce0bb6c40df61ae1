"""Defects on curved nominals against exact ground truth: a worn shaft scanned from one side and
from all round (its map wraps across the seam), a dented ball seat, a pitted taper and a pitted
free-form sheet, in arbitrary poses; volumes are true volumes (the area element shrinks with
depth on a shaft and grows in a seat). Then the options of find_defects (closing, bevel), the
far face of a thin wall, and the seam of a map all round on an exactly known field."""
import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.spatial.transform import Rotation

from RemanuWorkbench.engine import defect, nominal, sample
from RemanuWorkbench.engine.frames import Frame
from RemanuWorkbench.engine.nominal import CylinderNominal, PlaneNominal

NOISE_MM = 0.03


# --------------------------------------------------------------------------- exact volumes

def _lens_area(r1, r2, d):
    """Area (mm²) common to two discs of radii r1, r2 whose centres are d apart."""
    if d >= r1 + r2:
        return 0.0
    if d <= abs(r1 - r2):
        return math.pi * min(r1, r2) ** 2
    k = (-d + r1 + r2) * (d + r1 - r2) * (d - r1 + r2) * (d + r1 + r2)
    return (r1 * r1 * math.acos((d * d + r1 * r1 - r2 * r2) / (2 * d * r1))
            + r2 * r2 * math.acos((d * d + r2 * r2 - r1 * r1) / (2 * d * r2)) - 0.5 * math.sqrt(max(k, 0.0)))


def _ball_in_solid_of_revolution(radius_at, pit: sample.BallPit):
    """Volume (mm³) of a ball pit inside a solid of revolution about Z of radius radius_at(z):
    slices across the axis are discs meeting the ball's discs in lenses (quadrature to 1e-12)."""
    cx, cy, cz = pit.centre
    off_axis, r = math.hypot(cx, cy), pit.radius
    lens = lambda t: _lens_area(radius_at(cz + t), math.sqrt(max(r * r - t * t, 0.0)), off_axis)
    return quad(lens, -r, r, epsabs=1e-10, epsrel=1e-12, limit=200)[0]


def _band_volume(radius, band: sample.WearBand):
    """Volume (mm³) of a wear band on a shaft: ∫∫ (R·d − d²/2) dθ dz over d = D·a(θ)·b(z), a and
    b plateaus with cosine ramps (∫ plateau = L − r, ∫ plateau² = L − 5r/4)."""
    if band.arc_deg >= 360.0:
        around1 = around2 = 2 * math.pi
    else:
        arc, ramp = math.radians(band.arc_deg), band.ramp / radius
        around1, around2 = arc - ramp, arc - 1.25 * ramp
    axial1, axial2 = band.length - band.ramp, band.length - 1.25 * band.ramp
    return radius * band.depth * around1 * axial1 - band.depth ** 2 / 2 * around2 * axial2


def _dent_in_seat(radius, pit: sample.BallPit):
    """Volume (mm³) of a ball dent in the material outside a seat sphere about the origin: the
    ball less its lens with the sphere, π(R + r − d)²(d² + 2dr − 3r² + 2dR + 6rR − 3R²)/(12d)."""
    R, r, d = radius, pit.radius, float(np.linalg.norm(pit.centre))
    lens = math.pi * (R + r - d) ** 2 * (d * d + 2 * d * r - 3 * r * r + 2 * d * R + 6 * r * R - 3 * R * R) / (12 * d)
    return 4.0 / 3.0 * math.pi * r ** 3 - lens


def _wavy(xy):
    return 4.0 * np.sin(xy[:, 0] / 45.0) * np.cos(xy[:, 1] / 60.0) + 0.0008 * xy[:, 0] ** 2


def _pit_under_sheet(pit: sample.BallPit, step=0.01):
    """Volume (mm³) of a ball pit under the sheet z = _wavy(x, y): the ball's columns cut off at
    the sheet, summed on a ``step`` mm grid (converged to 1e-4 relative)."""
    cx, cy, cz = pit.centre
    g = np.arange(-pit.radius, pit.radius, step) + step / 2
    x, y = np.meshgrid(g, g)
    inside = x * x + y * y < pit.radius ** 2
    half = np.sqrt(pit.radius ** 2 - x[inside] ** 2 - y[inside] ** 2)
    top = np.minimum(_wavy(np.column_stack([x[inside] + cx, y[inside] + cy])), cz + half)
    return float(np.clip(top - (cz - half), 0.0, None).sum() * step * step)


# --------------------------------------------------------------------------- scanned cases

def _seen_from(eye, seed) -> Frame:
    rng = np.random.default_rng(seed)
    return sample.scanner_at(np.asarray(eye, float) + rng.normal(0.0, 20.0, 3), roll_deg=rng.uniform(-180, 180))


def _pit_on_shaft(radius, angle_deg, z, depth, ball=8.0):
    c = radius - depth + ball
    return sample.BallPit((c * math.cos(math.radians(angle_deg)), c * math.sin(math.radians(angle_deg)), z), ball)


def _inspect(points, kind, threshold=0.2):
    fit = nominal.fit_nominal(points, kind)
    dmap = defect.deviation_map(points, fit, cell_mm=1.0)
    return fit, dmap, defect.find_defects(dmap, threshold_mm=threshold, min_area_mm2=5.0)


def _check(found, pose, truths, depth_mm=0.05):
    """Each truth (volume, max depth, a point inside the defect in the part frame) matches the
    defect whose centroid is nearest, within 3 % in volume and ``depth_mm`` in depth."""
    assert len(found) == len(truths)
    for volume, depth, inside in truths:
        centre = pose.apply(inside)
        d = min(found, key=lambda d: np.linalg.norm(d.centroid - centre))
        assert d.volume_mm3 == pytest.approx(volume, rel=0.03)
        assert abs(d.max_depth_mm - depth) < depth_mm
        assert np.all(d.bbox_min <= centre + 1e-6) and np.all(d.bbox_max >= centre - 1e-6)


R = 40.0
BAND = sample.WearBand(centre_deg=0.0, centre_z=-40.0, arc_deg=120.0, length=30.0, depth=0.8)


def test_worn_shaft_seen_from_one_side():
    """In a random pose: which side is the material follows from the defects, not the scanner."""
    pit = _pit_on_shaft(R, 35.0, 50.0, 2.0)
    points = sample.scan_shaft(R, 200.0, (BAND, pit), views_deg=(0.0,), n_points=300_000,
                               noise_mm=NOISE_MM, rng=np.random.default_rng(11))
    pose = Frame.from_rt(Rotation.random(random_state=11).as_matrix(), [310.0, -420.0, 95.0])
    fit, dmap, found = _inspect(pose.apply(points), "cylinder")
    assert abs(fit.radius_mm - R) < 0.02
    assert not dmap.closed
    truths = [(_band_volume(R, BAND), BAND.depth, [R - 0.4, 0.0, -40.0]),
              (_ball_in_solid_of_revolution(lambda z: R, pit), 2.0,
               [(R - 1.0) * math.cos(math.radians(35.0)), (R - 1.0) * math.sin(math.radians(35.0)), 50.0])]
    _check(found, pose, truths)
    for d in found:
        solid = defect.defect_solid(dmap, d)
        assert solid.is_watertight and solid.volume == pytest.approx(d.volume_mm3, rel=0.05)


def test_shaft_scanned_all_round_wraps_the_seam():
    """Three views see the whole circumference: u wraps, a band worn all round is one defect (a
    closed ring solid), and the map's cell fits the circumference a whole number of times."""
    ring = sample.WearBand(centre_deg=0.0, centre_z=-40.0, arc_deg=360.0, length=30.0, depth=0.8)
    pit = _pit_on_shaft(R, 150.0, 50.0, 2.0)
    points = sample.scan_shaft(R, 200.0, (ring, pit), views_deg=(10.0, 130.0, 250.0), n_points=400_000,
                               noise_mm=NOISE_MM, rng=np.random.default_rng(12))
    pose = _seen_from([400.0, 60.0, 0.0], 12)
    fit, dmap, found = _inspect(pose.apply(points), "cylinder")
    assert dmap.closed and dmap.period_u == pytest.approx(2 * math.pi * fit.radius_mm)
    assert dmap.shape[1] * dmap.cell_mm == pytest.approx(dmap.period_u)
    truths = [(_band_volume(R, ring), ring.depth, [R - 0.4, 0.0, -40.0]),
              (_ball_in_solid_of_revolution(lambda z: R, pit), 2.0,
               [(R - 1.0) * math.cos(math.radians(150.0)), (R - 1.0) * math.sin(math.radians(150.0)), 50.0])]
    _check(found, pose, truths)
    band = max(found, key=lambda d: d.volume_mm3)
    assert np.unique(band.cols[band.core]).size == dmap.shape[1]       # all round, not split at the seam
    solid = defect.defect_solid(dmap, band)
    assert solid.is_watertight and solid.euler_number == 0             # a ring
    assert solid.volume == pytest.approx(band.volume_mm3, rel=0.03)


def test_sound_cylinder_has_no_defects():
    points = sample.scan_shaft(R, 200.0, (), views_deg=(0.0, 120.0, 240.0), n_points=300_000, noise_mm=0.05,
                               rng=np.random.default_rng(13))
    fit, _, found = _inspect(_seen_from([400.0, 0.0, 30.0], 13).apply(points), "cylinder")
    assert found == []
    assert fit.rms_mm == pytest.approx(0.05, rel=0.1)


def test_dented_ball_seat():
    seat_radius, ball, depth, polar = 30.0, 6.0, 1.5, math.radians(28.0)
    centre = (seat_radius - ball + depth) * np.array([math.sin(polar), 0.0, -math.cos(polar)])
    dent = sample.BallPit(tuple(centre), ball)
    points = sample.scan_ball_seat(seat_radius, 60.0, (dent,), n_points=300_000, noise_mm=NOISE_MM,
                                   rng=np.random.default_rng(14))
    pose = _seen_from([0.0, 0.0, 250.0], 14)
    fit, _, found = _inspect(pose.apply(points), "sphere")
    assert abs(fit.radius_mm - seat_radius) < 0.02
    inside = (seat_radius + depth / 2) * centre / np.linalg.norm(centre)
    _check(found, pose, [(_dent_in_seat(seat_radius, dent), depth, inside)])


def test_pitted_taper():
    r0, half_angle, ball, depth, z = 40.0, math.radians(10.0), 8.0, 2.0, 20.0
    radius_at = lambda t: r0 + t * math.tan(half_angle)
    normal = np.array([math.cos(half_angle), 0.0, -math.sin(half_angle)])
    on_surface = np.array([radius_at(z), 0.0, z])
    pit = sample.BallPit(tuple(on_surface + (ball - depth) * normal), ball)
    points = sample.scan_shaft(r0, 150.0, (pit,), views_deg=(0.0,), half_angle_deg=10.0, n_points=300_000,
                               noise_mm=NOISE_MM, rng=np.random.default_rng(15))
    pose = _seen_from([400.0, 0.0, 0.0], 15)
    fit, _, found = _inspect(pose.apply(points), "cone")
    assert abs(fit.half_angle_deg - 10.0) < 0.02
    _check(found, pose, [(_ball_in_solid_of_revolution(radius_at, pit), depth, on_surface - depth / 2 * normal)])


def test_pitted_free_form_sheet():
    x, y = 20.0, -15.0
    pit = sample.BallPit((x, y, _wavy(np.array([[x, y]]))[0] + 8.0), 10.0)
    points = sample.scan_sheet(_wavy, (200.0, 150.0), (pit,), n_points=300_000, noise_mm=NOISE_MM,
                               rng=np.random.default_rng(16))
    pose = _seen_from([30.0, -60.0, 380.0], 16)
    _, _, found = _inspect(pose.apply(points), "freeform")
    # The pit was cut 2 mm deep along the sheet's Z; the free-form nominal measures depth along
    # its own frame's Z, a few degrees off on this sheet.
    _check(found, pose, [(_pit_under_sheet(pit), 2.0, [x, y, pit.centre[2] - pit.radius + 1.0])], depth_mm=0.1)


def test_far_face_of_a_thin_wall_is_left_out_with_normals():
    """A 3 mm plate scanned from both faces: without normals the far face's points fall into the
    near face's cells (a false 'defect'); with the scan's normals they are not on this side."""
    rng = np.random.default_rng(17)
    top, _ = sample.scan_plate((), (150.0, 100.0), 60_000, NOISE_MM, 0.0, rng)
    bottom, _ = sample.scan_plate((), (150.0, 100.0), 40_000, NOISE_MM, 0.0, rng)
    bottom = bottom * [1.0, -1.0, -1.0] - [0.0, 0.0, 3.0]
    normals = np.vstack([np.tile([0.0, 0.0, 1.0], (len(top), 1)), np.tile([0.0, 0.0, -1.0], (len(bottom), 1))])
    pose = _seen_from([30.0, -40.0, 400.0], 17)
    points, normals = pose.apply(np.vstack([top, bottom])), pose.apply_vector(normals)
    fit = nominal.fit_nominal(points, "plane", normals=normals)
    assert fit.normal @ pose.rotation[:, 2] > 0.9999
    with_normals = defect.deviation_map(points, fit, 1.0, normals=normals)
    assert defect.find_defects(with_normals) == []
    assert np.isnan(fit.signed_deviation(points[len(top):], normals[len(top):])).all()
    assert len(defect.find_defects(defect.deviation_map(points, fit, 1.0))) >= 1


# --------------------------------------------------------------------------- exactly known maps

def _map(depth, nominal_surface=None, closed=False, cell=1.0):
    """A deviation map of the given depth field (ny, nx) mm, noise-free, with 10 points a cell."""
    surface = nominal_surface or PlaneNominal(Frame.identity(), 0.0, 1.0)
    deviation = -np.asarray(depth, float)
    counts = np.full(deviation.shape, 10)
    period = deviation.shape[1] * cell if closed else None
    return defect.DeviationMap(surface.part_frame, 0.0, 0.0, cell, deviation, counts, deviation.copy(),
                               surface, period)


def _pocket(shape=(60, 60), rows=slice(20, 40), cols=slice(20, 40), depth=1.0):
    field = np.zeros(shape)
    field[rows, cols] = depth
    return field


def test_closing_joins_a_defect_split_by_a_thin_ridge():
    field = _pocket()
    field[:, 30] = 0.0                  # a one-cell ridge of sound material (or of noise) across it
    dmap = _map(field)
    assert len(defect.find_defects(dmap)) == 2
    (joined,) = defect.find_defects(dmap, closing_mm=1.5)
    assert joined.core.sum() == 20 * 20
    assert joined.volume_mm3 == pytest.approx(20 * 19 * 1.0)


def test_bevel_widens_the_core_by_the_margin():
    dmap = _map(_pocket())
    (plain,) = defect.find_defects(dmap)
    (bevelled,) = defect.find_defects(dmap, bevel_mm=2.0)
    assert plain.core.sum() == 400
    # 20 x 20 mm widened by 2 mm: area + perimeter * 2 + (rounded corners), in whole cells.
    assert bevelled.core.sum() == pytest.approx(400 + 80 * 2 + math.pi * 4, abs=10)
    inner = set(zip(plain.rows[plain.core], plain.cols[plain.core]))
    assert inner <= set(zip(bevelled.rows[bevelled.core], bevelled.cols[bevelled.core]))
    assert bevelled.volume_mm3 == pytest.approx(plain.volume_mm3)


def test_defect_across_the_seam_is_one_with_the_true_volume():
    """A closed map round a shaft R 20 (126 cells of 2πR/126): a pocket over the last 4 and first
    5 columns is one defect, its columns contiguous, its volume the annular one."""
    radius, nx, d = 20.0, 126, 1.2
    shaft = CylinderNominal(Frame.identity(), radius, 0.0, 1, 0.0, 1.0)
    cell = 2 * math.pi * radius / nx
    field = np.zeros((40, nx))
    field[10:30, :5] = d
    field[10:30, -4:] = d
    dmap = _map(field, shaft, closed=True, cell=cell)
    (found,) = defect.find_defects(dmap, rim_mm=0.0)
    run = np.unique(dmap.contiguous_cols(found.cols))
    assert np.array_equal(run, np.arange(run[0], run[0] + 9))
    # Cell centres past the seam, and whole turns away, are the same cells.
    centres = dmap.cell_centres(found.rows, dmap.contiguous_cols(found.cols))
    for turns in (0, 1, -2):
        rows, cols = dmap.cell_index(centres + [turns * dmap.period_u, 0.0])
        assert np.array_equal(rows, found.rows) and np.array_equal(cols, found.cols)
    assert dmap.cell_index([[0.5, -3.0]])[0][0] == -1
    annular = (radius ** 2 - (radius - d) ** 2) / (2 * radius)       # per mm² of (u, v)
    assert found.volume_mm3 == pytest.approx(20 * 9 * cell * cell * annular, rel=1e-9)
    assert found.area_mm2 == pytest.approx(20 * 9 * cell * cell, rel=1e-9)
    solid = defect.defect_solid(dmap, found)
    assert solid.is_watertight
    # Facets are chords of the arcs: a cell of 1 mm on R 20 loses a sliver to them.
    assert solid.volume == pytest.approx(found.volume_mm3, rel=0.02)
    # The centroid lies at the seam (u = 0 or 2πR), half the depth down.
    assert np.hypot(*found.centroid[:2]) == pytest.approx(radius - d / 2, abs=1e-6)
    assert math.atan2(found.centroid[1], found.centroid[0]) == pytest.approx(0.5 * cell / radius, abs=1e-9)
