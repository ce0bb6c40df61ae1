"""Generated closed free-form parts with exact ground truth, for the mesh-nominal tests: a
twisted, tapered turbine blade (a closed mesh of ~200 k triangles), a dent of known depth and
volume pressed into it, and what a scanner sees of it from a few viewpoints, in another pose."""
import numpy as np
from scipy.spatial.transform import Rotation

from RemanuWorkbench.engine.frames import Frame
from RemanuWorkbench.engine.surface import MeshSurface, virtual_scan


def airfoil(stations: int, thickness=0.10, camber=0.05):
    """A NACA 4-digit section of unit chord (round leading edge, closed trailing edge): its
    outline (2 * stations - 2, 2), counter-clockwise from the trailing edge, and the chord
    stations x (stations,) with the half-thickness there."""
    beta = np.linspace(0.0, np.pi, stations)
    x = (1 - np.cos(beta)) / 2
    half = 5 * thickness * (0.2969 * np.sqrt(x) - 0.1260 * x - 0.3516 * x ** 2 + 0.2843 * x ** 3 - 0.1036 * x ** 4)
    p = 0.4
    mean = np.where(x < p, camber / p ** 2 * (2 * p * x - x ** 2), camber / (1 - p) ** 2 * (1 - 2 * p + 2 * p * x - x ** 2))
    slope = np.where(x < p, 2 * camber / p ** 2 * (p - x), 2 * camber / (1 - p) ** 2 * (p - x))
    theta = np.arctan(slope)
    upper = np.column_stack([x - half * np.sin(theta), mean + half * np.cos(theta)])
    lower = np.column_stack([x + half * np.sin(theta), mean - half * np.cos(theta)])
    return np.vstack([upper[::-1], lower[1:-1]]), x, half


def turbine_blade(span=120.0, root_chord=70.0, tip_chord=50.0, twist_deg=35.0, stations=220, sections=240,
                  platform=True):
    """A closed blade mesh (trimesh.Trimesh, mm): airfoil sections stacked along z, tapered and
    twisted about the quarter chord, capped at root and tip. ~ 4 * stations * sections triangles."""
    import shapely
    import trimesh

    section, _, _ = airfoil(stations)
    n = len(section)
    z = np.linspace(0.0, span, sections)
    t = z / span
    chord = root_chord + (tip_chord - root_chord) * t
    angle = np.radians(twist_deg) * t
    local = (section - [0.25, 0.0])[None] * chord[:, None, None]
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    x = c * local[..., 0] - s * local[..., 1]
    y = s * local[..., 0] + c * local[..., 1]
    vertices = np.column_stack([x.ravel(), y.ravel(), np.repeat(z, n)])
    i = np.arange(n)
    j = (i + 1) % n
    rings = []
    for k in range(sections - 1):
        a, b = k * n + i, k * n + j
        rings += [np.column_stack([a, b, b + n]), np.column_stack([a, b + n, a + n])]
    cap_vertices, cap = trimesh.creation.triangulate_polygon(shapely.geometry.Polygon(section))[:2]
    # Caps on the root and tip rings (triangulate_polygon keeps the outline's vertices first).
    assert np.allclose(cap_vertices[:n], section)
    faces = np.vstack(rings + [cap[:, ::-1], cap + (sections - 1) * n])
    airfoil_mesh = trimesh.Trimesh(vertices, faces, process=True)
    airfoil_mesh.fix_normals()
    assert airfoil_mesh.is_watertight
    if not platform:
        return airfoil_mesh
    # The platform the airfoil stands on (a real blade's, which also fixes its pose): a slab
    # under the root, joined by a boolean union so the part stays one closed surface.
    slab = trimesh.creation.box(extents=[1.5 * root_chord, 0.9 * root_chord, 10.0])
    slab.apply_translation([0.15 * root_chord, -0.05 * root_chord, -4.0])
    mesh = trimesh.boolean.union([airfoil_mesh, slab], engine="manifold")
    assert mesh.is_watertight
    return mesh


def dented_scan(mesh, centre_hint, radius=7.0, depth=0.5, eyes=None, spacing=0.25, noise=0.02, seed=3,
                pose_seed=11):
    """A scan of ``mesh`` from ``eyes`` with a spherical-cap dent (``depth`` mm deep, ``radius``
    mm across on the surface) pressed in along the normal at the surface point nearest
    ``centre_hint``, then moved into another pose. Returns (scan points in the scanner frame,
    the pose scanner <- part, the dent's exact volume in mm³, the dent's centre on the part)."""
    surface = MeshSurface(mesh.vertices, mesh.faces)
    eyes = np.atleast_2d(eyes if eyes is not None else [[-40.0, -250.0, 60.0], [-220.0, -90.0, 70.0]])
    points, _ = virtual_scan(surface, eyes, spacing, noise, seed=seed)
    centre, tri, weights = surface.closest(np.atleast_2d(centre_hint))
    normal = surface.normals_at(tri, weights)[0]
    foot, triangle, w = surface.closest(points)
    r = np.linalg.norm(foot - centre[0], axis=1)
    facing = surface.normals_at(triangle, w) @ normal > 0.5
    sink = np.where(facing & (r < radius), depth * (1 - (r / radius) ** 2), 0.0)
    points = points - sink[:, None] * surface.normals_at(triangle, w)
    volume = np.pi * depth * radius ** 2 / 2          # paraboloid cap (flat to first order)
    rng = np.random.default_rng(pose_seed)
    axis = rng.normal(size=3)
    pose = Frame.from_rt(Rotation.from_rotvec(np.radians(40.0) * axis / np.linalg.norm(axis)).as_matrix(),
                         rng.normal(size=3) * 80.0)
    return pose.apply(points), pose, volume, pose.apply(centre[0])
