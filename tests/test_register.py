"""Registration of a scan to a nominal mesh from an unknown pose, with a defect that must not pull
the fit; refusal when nothing fits; the real, cluttered SICK scan as a robustness case."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from RemanuWorkbench.engine import cloud, register
from RemanuWorkbench.engine.errors import DegenerateInputError
from RemanuWorkbench.engine.frames import Frame
from RemanuWorkbench.engine.surface import MeshSurface, virtual_scan

DENT = {"centre": (15.0, -12.0, 10.0 + 15.0 - 3.0), "radius": 15.0}   # 3 mm deep in the top face


def _surface(shape, tolerance=0.005):
    vertices, triangles = shape.tessellate(tolerance, 0.05)
    return MeshSurface(np.array([tuple(v) for v in vertices]), np.array(triangles))


@pytest.fixture(scope="module")
def bracket():
    """An 80 x 60 x 20 mm block with a boss and a through hole (part frame: centre of the block),
    and the same block with a spherical dent 3 mm deep in its top face."""
    from build123d import Box, Cylinder, Pos, Sphere

    sound = Box(80, 60, 20) + Pos(-20, 10, 17.5) * Cylinder(12, 15) - Pos(25, 15, 0) * Cylinder(5, 20)
    dented = sound - Pos(*DENT["centre"]) * Sphere(DENT["radius"])
    return _surface(sound), _surface(dented)


def _scan(part: MeshSurface, noise=0.03, seed=0, spacing=0.35):
    eyes = np.array([[0.0, -150.0, 250.0], [180.0, 60.0, 220.0], [-170.0, 40.0, 200.0]])
    points, _ = virtual_scan(part, eyes, spacing, noise, seed)
    return points


def _pose(seed, angle_deg=30.0, shift_mm=50.0):
    """Part -> scanner: a rotation of ``angle_deg`` about a random axis and a shift of ``shift_mm``."""
    rng = np.random.default_rng(seed)
    axis, direction = rng.normal(size=(2, 3))
    rotation = Rotation.from_rotvec(np.radians(angle_deg) * axis / np.linalg.norm(axis)).as_matrix()
    return Frame.from_rt(rotation, shift_mm * direction / np.linalg.norm(direction))


def _errors(found: Frame, truth: Frame, at: np.ndarray):
    """Angle (deg) between two rotations and the largest displacement (mm) of the points ``at``."""
    angle = np.degrees(Rotation.from_matrix(found.rotation.T @ truth.rotation).magnitude())
    shift = np.linalg.norm(found.apply(at) - truth.apply(at), axis=1).max()
    return angle, shift


@pytest.mark.parametrize("seed", [1, 2])
def test_unknown_pose_is_recovered_and_the_dent_does_not_pull(bracket, seed):
    sound, dented = bracket
    part_to_scanner = _pose(seed)
    scan = part_to_scanner.apply(_scan(dented, seed=seed))
    fit = register.register(scan, sound, source="generated scan")
    angle, shift = _errors(fit.scan_to_nominal, part_to_scanner.inverse(), sound.vertices)
    print(f"seed {seed}: {len(scan)} points, rotation error {angle:.4f} deg, largest displacement "
          f"{shift:.4f} mm over the part, rms {fit.rms_mm:.4f} mm, fitness {fit.fitness:.3f}, {fit.coarse}")
    assert angle < 0.05 and shift < 0.05
    assert 0.01 < fit.rms_mm < 0.03   # noise 0.03 along the rays, less along the normals
    assert fit.fitness > 0.9


def test_plain_icp_would_be_pulled_by_the_dent(bracket):
    """Without trimming (a band wider than the dent is deep) the fit tilts into the dent: the
    trimming is what keeps the defect out."""
    sound, dented = bracket
    truth = _pose(3).inverse()
    scan = truth.inverse().apply(_scan(dented, seed=3))
    wide = register.register(scan, sound, initial=truth, k_sigma=1000.0, source="scan")
    trimmed = register.register(scan, sound, initial=truth, source="scan")
    wide_err, trimmed_err = (_errors(f.scan_to_nominal, truth, sound.vertices)[1] for f in (wide, trimmed))
    assert trimmed_err < 0.02 < wide_err


def test_a_scan_of_something_else_is_refused(bracket):
    sound, _ = bracket
    rng = np.random.default_rng(4)
    blob = rng.normal(0, 25, (30000, 3))
    with pytest.raises(DegenerateInputError, match="registration to the nominal failed") as err:
        register.register(blob, sound, source="noise.ply")
    assert "\n" not in str(err.value) and "noise.ply" in str(err.value)


def test_a_plane_alone_does_not_fix_the_pose():
    from build123d import Box

    slab = _surface(Box(100, 100, 1))
    top = np.random.default_rng(5).uniform([-40, -40, 0.5], [40, 40, 0.5], (20000, 3))
    with pytest.raises(DegenerateInputError, match="does not fix"):
        register.register(top, slab, initial=Frame.identity(), source="plate.xyz")


def test_sick_scan_to_its_cad_model(shared_data):
    """The real 3D-camera scan of a cluttered table (about 300 points on the part) registered to
    its CAD mesh from no start: the scene cropped to the work area and the table plane removed,
    as the SICK sample does, then the global search and the trimmed fit. A robustness case: there
    is no true pose to compare with; the RMS is the camera's noise on the part."""
    scan = cloud.read_cloud(shared_data / "scans" / "sick_V2D63x_scan_data.ply")
    model = cloud.read_mesh(shared_data / "scans" / "sick_V2D63x_cad_model.ply")
    work_area = cloud.crop_box(scan, [-130, -60, 300], [130, 300, 500])
    objects = cloud.remove_dominant_plane(work_area, 15.0)
    fit = register.register(objects.points, model, voxel_mm=4.0, min_fitness=0.3, source="sick scan")
    spacing = cloud.mean_spacing(scan.points)
    print(f"SICK: {len(objects)} points left of {len(scan)}; rms {fit.rms_mm:.3f} mm on {fit.kept_points} "
          f"points (fitness {fit.fitness:.2f}, band {fit.band_mm:.2f} mm, {fit.coarse}); spacing {spacing:.2f} mm")
    assert fit.kept_points > 150
    assert fit.rms_mm < spacing
