"""Surface reconstruction and mesh queries against known answers."""
import numpy as np
import pytest

from RemanuWorkbench.engine import cloud, surface
from RemanuWorkbench.engine.surface import MeshSurface


def _sphere_cloud(n=120_000, radius=40.0, noise=0.0, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return cloud.Cloud(points=d * (radius + rng.normal(0, noise, (n, 1))) + [20.0, -30.0, 500.0]), radius


def test_poisson_mesh_of_a_sphere_has_its_area():
    c, r = _sphere_cloud(noise=0.02)
    mesh = surface.poisson_mesh(c, depth=8)          # normals estimated and oriented outward
    assert mesh.area == pytest.approx(4 * np.pi * r ** 2, rel=0.02)
    assert mesh.is_watertight
    assert mesh.volume == pytest.approx(4 / 3 * np.pi * r ** 3, rel=0.03)   # positive: normals out


def test_poisson_trims_what_it_invents_past_an_open_border():
    rng = np.random.default_rng(1)
    xy = rng.uniform(-50, 50, (80_000, 2))
    patch = cloud.Cloud(points=np.column_stack([xy, 0.3 * np.sin(xy[:, 0] / 15) + rng.normal(0, 0.02, len(xy))]))
    patch = cloud.estimate_normals(patch, orient="viewpoint", viewpoint=(0, 0, 500))
    mesh = surface.poisson_mesh(patch, depth=8)
    assert mesh.area == pytest.approx(100 * 100, rel=0.04)
    assert np.all(np.abs(mesh.vertices[:, :2]).max(axis=0) < 53)


def test_poisson_gives_the_same_surface_every_time():
    """The same scan gives the same surface, vertex for vertex (Open3D's threaded Poisson does not:
    its vertices moved between runs, and a re-plan fitted to them changed its layer count)."""
    c, _ = _sphere_cloud(n=60_000, noise=0.05, seed=3)
    c = cloud.estimate_normals(c, orient="viewpoint", viewpoint=(20.0, -30.0, 500.0))
    c = cloud.Cloud(points=c.points, normals=-c.normals)        # from the centre: point outward
    first, again = surface.poisson_mesh(c, depth=8), surface.poisson_mesh(c, depth=8)
    assert len(first.vertices) == len(again.vertices) > 1000
    assert np.array_equal(first.vertices, again.vertices) and np.array_equal(first.faces, again.faces)


def test_ball_pivoting_interpolates_the_points():
    c, r = _sphere_cloud(n=60_000)
    c = cloud.estimate_normals(c, orient="outward")
    mesh = surface.ball_pivoting_mesh(c)
    assert mesh.area == pytest.approx(4 * np.pi * r ** 2, rel=0.03)
    # Its vertices are the measured points themselves.
    assert np.abs(np.linalg.norm(mesh.vertices - [20.0, -30.0, 500.0], axis=1) - r).max() < 1e-9


def test_closest_points_are_exact_against_brute_force():
    rng = np.random.default_rng(2)
    corners = rng.uniform(-10, 10, (1, 3, 3)) * [[[12.0, 0.05, 1.0]]]     # long and thin
    mesh = MeshSurface(corners[0], np.array([[0, 1, 2]]))
    points = rng.uniform(-150, 150, (5000, 3)) * [1, 0.01, 0.1]
    foot, triangle, weights = mesh.closest(points)
    # Brute force: the best of a dense barycentric grid, refined on the plane.
    a, b = np.meshgrid(np.linspace(0, 1, 801), np.linspace(0, 1, 801))
    keep = a + b <= 1
    grid = corners[0][0] + np.outer(a[keep], corners[0][1] - corners[0][0]) + np.outer(b[keep], corners[0][2] - corners[0][0])
    from scipy.spatial import cKDTree

    best, _ = cKDTree(grid).query(points)
    mine = np.linalg.norm(points - foot, axis=1)
    assert np.all(mine <= best + 1e-9)
    assert np.all(weights >= -1e-12) and np.allclose(weights.sum(axis=1), 1)


def test_virtual_scan_sees_only_what_faces_the_scanner():
    import trimesh

    box = MeshSurface.from_trimesh(trimesh.creation.box(extents=(40, 40, 40)))
    points, views = virtual_scan_of(box, np.array([[0.0, 0.0, 300.0]]))
    assert np.allclose(points[:, 2], 20.0, atol=0.15)                  # the top face only
    assert len(points) > 0.9 * (40 / 0.5) ** 2 and np.all(views == 0)


def virtual_scan_of(mesh, eyes):
    return surface.virtual_scan(mesh, eyes, spacing_mm=0.5, noise_mm=0.03, seed=3)


def test_open_border_is_found_and_a_closed_seam_is_not():
    import trimesh

    cylinder = trimesh.creation.cylinder(radius=10, height=30, sections=64)
    barrel = cylinder.faces[np.abs(cylinder.face_normals[:, 2]) < 0.5]
    open_tube = MeshSurface(cylinder.vertices, barrel)
    closed = MeshSurface.from_trimesh(cylinder)
    assert not closed.border.any()
    assert open_tube.border.sum() == 2 * 64                            # the two rims


@pytest.mark.parametrize("kind", ["plane", "mesh"])
def test_the_surface_built_beside_in_the_helper_process_is_the_one_built_here(kind):
    """`plan` and `replan` build the surface in a helper process while they plan (Open3D's Poisson
    holds Python's lock, so a thread would stop the planning): the same mesh comes back, vertex for
    vertex, and its time is counted under "surface". With a mesh or CAD face nominal too, whose ray
    caster cannot be handed to another process (only the hinted points are)."""
    from RemanuWorkbench.engine import job
    from RemanuWorkbench.engine.frames import Frame
    from RemanuWorkbench.engine.mesh_nominal import MeshNominal
    from RemanuWorkbench.engine.nominal import PlaneNominal

    rng = np.random.default_rng(5)
    xy = rng.uniform(-40, 40, (40_000, 2))
    scan = cloud.Cloud(points=np.column_stack([xy, 0.2 * np.cos(xy[:, 1] / 9) + rng.normal(0, 0.02, len(xy))]))
    if kind == "plane":
        nominal = PlaneNominal(Frame(np.eye(4)), 0.0, 1.0)
    else:
        corners = np.array([[-50.0, -50.0, 0.0], [50.0, -50.0, 0.0], [50.0, 50.0, 0.0], [-50.0, 50.0, 0.0]])
        nominal = MeshNominal(surface=MeshSurface(corners, np.array([[0, 1, 2], [0, 2, 3]])), uv_mm=None,
                              part_frame=Frame(np.eye(4)), rms_mm=0.0)
    job.allow_helper_process()                           # as the command line does (pytest's main is guarded)
    assert job._helper_pool() is not None                # a Python interpreter, not a daemonic worker
    timings = {}
    beside = job.surface_beside(timings, scan, nominal, 1.0).result()
    here = job.reconstruct_surface(scan, nominal, 1.0)
    assert len(here.faces) > 1000
    assert np.array_equal(beside.vertices, here.vertices) and np.array_equal(beside.faces, here.faces)
    assert timings["surface"] > 0


def test_a_refusal_in_the_helper_process_comes_back_as_one_line():
    from RemanuWorkbench.engine import job
    from RemanuWorkbench.engine.errors import RemanuError
    from RemanuWorkbench.engine.frames import Frame
    from RemanuWorkbench.engine.nominal import PlaneNominal

    too_few = cloud.Cloud(points=np.random.default_rng(0).uniform(-1.0, 1.0, (2, 3)))
    job.allow_helper_process()
    assert job._helper_pool() is not None
    future = job._beside_process({}, "surface", job.reconstruct_surface, too_few,
                                 PlaneNominal(Frame(np.eye(4)), 0.0, 1.0), 1.0)
    with pytest.raises(RemanuError, match="the reconstruction produced no surface"):
        future.result()


def test_a_helper_that_dies_is_one_line_and_the_next_surface_gets_a_new_one():
    """The helper process killed under its work (out of memory, a signal): the stage fails as one
    internal error naming it, and the next surface is built by a fresh helper."""
    import os

    from RemanuWorkbench.engine import job
    from RemanuWorkbench.engine.errors import InternalError
    from RemanuWorkbench.engine.frames import Frame
    from RemanuWorkbench.engine.nominal import PlaneNominal

    job.allow_helper_process()
    first = job._helper_pool()
    with pytest.raises(InternalError, match="internal error in stage 'surface'"):
        job._beside_process({}, "surface", os._exit, 3).result()      # the helper exits under its work
    assert job._helper_pool() is not first
    xy = np.random.default_rng(2).uniform(-30, 30, (20_000, 2))
    scan = cloud.Cloud(points=np.column_stack([xy, np.zeros(len(xy))]))
    mesh = job.surface_beside({}, scan, PlaneNominal(Frame(np.eye(4)), 0.0, 1.0), 1.0).result()
    assert len(mesh.faces) > 100


def test_a_script_without_a_main_guard_builds_its_surface_in_a_thread(tmp_path):
    """Outside the command line no helper process is started: a fresh Python imports the main
    module again, and a user's script that plans at its top level would then run twice."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    script = tmp_path / "my_batch.py"
    script.write_text(
        "import numpy as np\n"
        "from RemanuWorkbench.engine import cloud, job\n"
        "from RemanuWorkbench.engine.frames import Frame\n"
        "from RemanuWorkbench.engine.nominal import PlaneNominal\n"
        "xy = np.random.default_rng(1).uniform(-30, 30, (20000, 2))\n"
        "scan = cloud.Cloud(points=np.column_stack([xy, np.zeros(len(xy))]))\n"
        "assert job._helper_pool() is None\n"
        "mesh = job._beside_process({}, 'surface', job.reconstruct_surface, scan,\n"
        "                           PlaneNominal(Frame(np.eye(4)), 0.0, 1.0), 1.0).result()\n"
        "print('surface', len(mesh.faces) > 100)\n")
    root = Path(__file__).resolve().parents[1]
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, cwd=root, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(root)})
    assert done.returncode == 0, done.stderr
    assert done.stdout.count("surface True") == 1


def test_the_map_mesh_is_the_maps_own_cells_on_a_plate_and_round_a_shaft():
    """surface.map_mesh (a re-plan's surface.ply): the truth is the sampled surface itself. On a
    plane, a dimple w = -(1 - r²/100) sampled on the grid: every vertex lies at its cell centre at
    the cell's mean (no smoothing: the deepest vertex is the deepest cell), the normals point to
    the outside (+w), and a corner the scan did not see is left open. Round a shaft (a closed map), the mesh
    closes over the seam: no open border, and its area is the cylinder's to the grid's chord error."""
    from RemanuWorkbench.engine.defect import deviation_map
    from RemanuWorkbench.engine.frames import Frame
    from RemanuWorkbench.engine.nominal import CylinderNominal, PlaneNominal

    rng = np.random.default_rng(0)
    plane = PlaneNominal(Frame.identity(), 0.0, 1.0)
    uv = rng.uniform(-20, 20, (200_000, 2))
    uv = uv[(uv[:, 0] < 15) | (uv[:, 1] < 15)]                          # a 5 x 5 mm corner not scanned
    r2 = (uv ** 2).sum(axis=1)
    w = np.where(r2 < 100, -(1 - r2 / 100), 0.0)
    dmap = deviation_map(np.column_stack([uv, w]), plane, 0.5)
    mesh = surface.map_mesh(dmap)
    seen = np.isfinite(dmap.raw)
    assert len(mesh.vertices) == seen.sum()
    rows, cols = dmap.cell_index(np.asarray(mesh.vertices)[:, :2])
    assert (rows >= 0).all()
    np.testing.assert_allclose(np.asarray(mesh.vertices)[:, 2], dmap.raw[rows, cols], atol=1e-12)
    assert np.asarray(mesh.vertices)[:, 2].min() == pytest.approx(np.nanmin(dmap.raw), abs=1e-12)
    assert (np.asarray(mesh.face_normals)[:, 2] > 0.97).all()            # the dimple's steepest slope is 0.2
    row, col = dmap.cell_index(np.array([[18.25, 18.25]]))
    assert not seen[row[0], col[0]]
    # no surface is made up over the corner the scan did not see: its middle is 3 mm from the mesh
    foot, _, _ = MeshSurface.from_trimesh(mesh).closest(np.array([[18.0, 18.0, 0.0]]))
    assert np.linalg.norm(foot[0] - [18.0, 18.0, 0.0]) > 2.5

    shaft = CylinderNominal(Frame.identity(), 30.0, 0.0, 1, 0.0, 1.0)
    theta = rng.uniform(0, 2 * np.pi, 300_000)
    z = rng.uniform(0, 40, len(theta))
    points = np.column_stack([30 * np.cos(theta), 30 * np.sin(theta), z])
    ring = deviation_map(points, shaft, 1.0)
    assert ring.closed
    mesh = surface.map_mesh(ring)
    edges = mesh.edges_sorted
    _, uses = np.unique(edges, axis=0, return_counts=True)
    open_edges = (uses == 1).sum()
    assert open_edges == 2 * ring.shape[1]                            # only the two ends of the shaft
    centres = 39 * ring.cell_mm                     # first to last row of cell centres (the cell fits the period)
    assert mesh.area == pytest.approx(2 * np.pi * 30 * centres, rel=2e-4)
