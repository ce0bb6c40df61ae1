"""Collision and clearance of the robot arm, its torch and the cell along a sampled motion.

In: a :class:`~.model.RobotModel` (collision solids in link frames), the tool (TCP frame in flange
coordinates) and the torch's shape, obstacles in robot base coordinates (:class:`Obstacle`), and
the link poses (n, L, 4, 4) of n samples of the motion (:func:`~.kinematics.link_poses_many`).
Out: a :class:`MotionCheck`: every (sample, body, body) in contact and the minimum clearance (mm)
of the torch and of the arm's links to the obstacles, with the sample and the bodies where it is.

Bodies: one per collision solid of a link (named by the link), the torch ("torch", plus "torch
neck" when the torch axis misses the flange centre), the obstacles (by their names). Pairs
checked: torch and links against every obstacle; robot body against robot body except on the same
or adjacent links (joined by one moving joint, fixed joints looked through) and except pairs in
contact at the home position (solids that overlap by construction, as coarse collision meshes do
at the joints: ``CollisionScene.allowed_pairs``).

Broad phase, vectorised over all samples: the world-aligned bounding box of every body (its own
box's corners, posed); pairs whose boxes are apart cannot touch, and the gap between the boxes is a
lower bound on their distance. Narrow phase, FCL (python-fcl): a collision query for each pair
whose boxes overlap, and exact distances taken in increasing order of that lower bound until no
remaining pair can beat the nearest found, which makes the minimum clearance exact with few
distance queries. Convex meshes (most coarse collision meshes, the torch) are FCL convex solids
(GJK: fast, and a body inside another is a contact); other meshes are triangle sets (slower),
whose convex hull's distance is tried first as a second, closer lower bound.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import fcl
import numpy as np
import trimesh

from ..frames import Frame
from .kinematics import link_poses_many
from .model import LinkShape, RobotModel, TorchShape, capsule_shape

#: Sides of the polygons standing in for the torch's circles (circumscribed: never smaller).
TORCH_SIDES = 24


@dataclass(frozen=True, eq=False)
class Obstacle:
    """A fixed solid of the cell in robot base coordinates (mm): the part, the table, a fixture.

    A ``trimesh.primitives.Box`` is checked as an exact box, a convex mesh as a convex solid; any
    other mesh as its triangles (a body wholly inside such a mesh, touching none of its triangles,
    is not seen: give solid obstacles as boxes or convex pieces).
    """

    name: str
    mesh: trimesh.Trimesh

    @classmethod
    def box(cls, name: str, size_mm, pose: Frame) -> "Obstacle":
        """A box of edge lengths ``size_mm`` (3,) centred at ``pose`` (robot base coordinates)."""
        return cls(name, trimesh.primitives.Box(extents=np.asarray(size_mm, float),
                                                transform=pose.matrix))


def plate_environment(surface_in_base: Frame, extent_min_mm, extent_max_mm, thickness_mm: float = 20.0,
                      table_margin_mm: float = 100.0, table_thickness_mm: float = 40.0) -> tuple[Obstacle, ...]:
    """The part as a plate under its nominal surface, and a table top under the plate.

    ``surface_in_base``: the part frame in robot base coordinates (Z = outward surface normal, the
    surface at Z = 0); ``extent_min_mm``, ``extent_max_mm``: (u, v) corners of the plate in that
    frame. The plate is ``thickness_mm`` thick; the table, parallel to it, reaches
    ``table_margin_mm`` beyond the plate on every side and is ``table_thickness_mm`` thick.
    """
    low, high = np.asarray(extent_min_mm, float), np.asarray(extent_max_mm, float)
    centre, size = (low + high) / 2.0, high - low
    plate_centre = surface_in_base @ Frame.from_rt(np.eye(3), [*centre, -thickness_mm / 2.0])
    table_centre = surface_in_base @ Frame.from_rt(
        np.eye(3), [*centre, -thickness_mm - table_thickness_mm / 2.0])
    return (Obstacle.box("part", [*size, thickness_mm], plate_centre),
            Obstacle.box("table", [*(size + 2.0 * table_margin_mm), table_thickness_mm], table_centre))


# bodies ---------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Body:
    """One solid: ``geometry`` (FCL) at ``local`` (4, 4) in the frame of link ``link`` (an index
    into ``model.link_names``; -1 for an obstacle, whose ``local`` is in robot base coordinates);
    ``corners`` (8, 3) of its bounding box in its own frame (mm). A non-convex mesh also carries
    its convex hull, ``hull``, whose distance (fast) bounds the mesh's (slow) from below."""

    name: str
    link: int
    local: np.ndarray
    corners: np.ndarray
    geometry: object
    hull: object = None

    def collision_object(self) -> fcl.CollisionObject:
        return fcl.CollisionObject(self.geometry)

    def hull_object(self) -> fcl.CollisionObject | None:
        return None if self.hull is None else fcl.CollisionObject(self.hull)


def _box_corners(low, high) -> np.ndarray:
    low, high = np.asarray(low, float), np.asarray(high, float)
    pick = np.array(np.meshgrid([0, 1], [0, 1], [0, 1], indexing="ij")).reshape(3, -1).T
    return np.where(pick, high, low)


def _mesh_geometry(mesh: trimesh.Trimesh) -> fcl.BVHModel:
    bvh = fcl.BVHModel()
    bvh.beginModel(len(mesh.vertices), len(mesh.faces))
    bvh.addSubModel(np.ascontiguousarray(mesh.vertices, float), np.ascontiguousarray(mesh.faces, np.int32))
    bvh.endModel()
    return bvh


def _convex_geometry(mesh: trimesh.Trimesh) -> fcl.Convex:
    faces = np.column_stack([np.full(len(mesh.faces), 3), mesh.faces]).ravel()
    return fcl.Convex(np.ascontiguousarray(mesh.vertices, float), len(mesh.faces), faces)


def _mesh_body(name: str, link: int, local: np.ndarray, mesh: trimesh.Trimesh) -> Body:
    """A mesh as a body: an exact box for a box primitive; a convex solid (fast) for a convex
    mesh; else its triangles, with its convex hull for lower bounds on distances."""
    if isinstance(mesh, trimesh.primitives.Box):
        half = np.asarray(mesh.primitive.extents, float) / 2.0
        return Body(name, link, local @ mesh.primitive.transform, _box_corners(-half, half),
                    fcl.Box(*(2.0 * half)))
    corners = _box_corners(*mesh.bounds)
    if mesh.is_convex:
        return Body(name, link, local, corners, _convex_geometry(mesh))
    return Body(name, link, local, corners, _mesh_geometry(mesh), _convex_geometry(mesh.convex_hull))


@lru_cache(maxsize=64)
def _read_mesh(path: Path, scale: tuple[float, float, float]) -> trimesh.Trimesh:
    mesh = trimesh.load(path, force="mesh")
    return trimesh.Trimesh(mesh.vertices * np.asarray(scale), mesh.faces, process=False)


def _shape_body(shape: LinkShape, link: int) -> Body:
    local = shape.origin.matrix
    if shape.kind == "mesh":
        return _mesh_body(shape.link, link, local, _read_mesh(shape.mesh_path, shape.mesh_scale_to_mm))
    size = shape.size_mm
    if shape.kind == "box":
        half = np.asarray(size) / 2.0
        return Body(shape.link, link, local, _box_corners(-half, half), fcl.Box(*size))
    if shape.kind == "sphere":
        r = size[0]
        return Body(shape.link, link, local, _box_corners([-r] * 3, [r] * 3), fcl.Sphere(r))
    radius, length = size
    if shape.kind == "cylinder":
        half = [radius, radius, length / 2.0]
        return Body(shape.link, link, local, _box_corners(np.negative(half), half), fcl.Cylinder(radius, length))
    half = [radius, radius, length / 2.0 + radius]
    return Body(shape.link, link, local, _box_corners(np.negative(half), half), fcl.Capsule(radius, length))


def _cut_at_tip(mesh: trimesh.Trimesh, tool: Frame, tip_exclusion_mm: float) -> trimesh.Trimesh | None:
    """The part of a torch mesh (flange coordinates) more than ``tip_exclusion_mm`` before the
    TCP along tool Z, closed at the cut; None when nothing is left."""
    kept = trimesh.intersections.slice_mesh_plane(mesh, -tool.rotation[:, 2],
                                                  tool.apply([0.0, 0.0, -tip_exclusion_mm]), cap=True)
    return kept if len(kept.faces) else None


def _flange_foot(tool: Frame) -> float:
    """Tool Z (mm, negative) of the point of the torch axis nearest the flange centre."""
    return float(tool.inverse().apply(np.zeros(3))[2])


def torch_mesh(tool: Frame, torch: TorchShape) -> trimesh.Trimesh | None:
    """The checked part of the torch in flange coordinates (mm), or None when the torch is no
    longer than its excluded tip.

    Without a mesh: the convex solid of revolution about tool Z from the flange's foot on the
    torch axis to ``tip_exclusion_mm`` before the TCP -- a cylinder of the body radius down to
    ``nozzle_length_mm`` before the TCP, then the cone towards the nozzle radius at the TCP, cut.
    With a mesh: the mesh cut by the same plane, keeping the flange side.
    """
    if torch.mesh_path is not None:
        return _cut_at_tip(_read_mesh(Path(torch.mesh_path), (1.0, 1.0, 1.0)), tool, torch.tip_exclusion_mm)
    start = _flange_foot(tool)
    if start >= -torch.tip_exclusion_mm:
        return None
    taper = (torch.body_radius_mm - torch.nozzle_radius_mm) / torch.nozzle_length_mm
    cut_radius = min(torch.nozzle_radius_mm + taper * torch.tip_exclusion_mm, torch.body_radius_mm)
    waist = -torch.nozzle_length_mm
    rings = [(start, torch.body_radius_mm)]
    if start < waist < -torch.tip_exclusion_mm:
        rings.append((waist, torch.body_radius_mm))
    rings.append((-torch.tip_exclusion_mm, cut_radius))
    angle = np.linspace(0.0, 2.0 * np.pi, TORCH_SIDES, endpoint=False)
    circle = np.column_stack([np.cos(angle), np.sin(angle)]) / np.cos(np.pi / TORCH_SIDES)
    points = np.vstack([np.column_stack([r * circle, np.full(TORCH_SIDES, z)]) for z, r in rings])
    return trimesh.convex.convex_hull(tool.apply(points))


def _torch_bodies(model: RobotModel, tool: Frame, torch) -> list[Body]:
    """Bodies of a TorchShape, or of a torch mesh (flange coordinates) cut at the model's tip
    exclusion; a bent torch (axis missing the flange centre) gets a neck from the flange centre
    to the axis."""
    flange_link = len(model.link_names) - 1
    if isinstance(torch, trimesh.Trimesh):
        mesh = _cut_at_tip(torch, tool, model.torch.tip_exclusion_mm)
    else:
        mesh = torch_mesh(tool, torch)
    bodies = [] if mesh is None else [_mesh_body("torch", flange_link, np.eye(4), mesh)]
    foot = tool.apply([0.0, 0.0, _flange_foot(tool)])
    if isinstance(torch, TorchShape) and torch.mesh_path is None and np.linalg.norm(foot) > torch.body_radius_mm:
        bodies.append(_shape_body(capsule_shape("torch neck", np.zeros(3), foot, torch.body_radius_mm),
                                  flange_link))
    return bodies


@lru_cache(maxsize=16)
def _link_bodies(model: RobotModel) -> tuple[Body, ...]:
    index = {name: k for k, name in enumerate(model.link_names)}
    return tuple(_shape_body(s, index[s.link]) for s in model.link_shapes)


def _adjacent_links(model: RobotModel) -> np.ndarray:
    """(L, L) True for links that are the same rigid body or joined by one moving joint."""
    names = model.link_names
    index = {name: k for k, name in enumerate(names)}
    group = np.arange(len(names))
    for joint in model.chain:                      # fixed joints merge links into one rigid body
        if joint.kind == "fixed":
            group[group == group[index[joint.child]]] = group[index[joint.parent]]
    same = group[:, None] == group[None, :]
    adjacent = same.copy()
    for joint in model.chain:
        if joint.kind != "fixed":
            a, b = group[index[joint.parent]], group[index[joint.child]]
            adjacent |= ((group[:, None] == a) & (group[None, :] == b)) | ((group[:, None] == b) & (group[None, :] == a))
    return adjacent


# the scene ------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class CollisionScene:
    """Everything checked for one robot, tool and cell. ``self_pairs`` (k, 2) index ``robot``;
    ``allowed_pairs``: robot body names never checked against each other (same or adjacent
    links, or in contact at home)."""

    model: RobotModel
    robot: tuple[Body, ...]
    obstacles: tuple[Body, ...]
    self_pairs: np.ndarray
    allowed_pairs: tuple[tuple[str, str], ...]
    torch_bodies: np.ndarray          # indices into robot of the torch's bodies
    link_bodies: np.ndarray           # indices into robot of the links' bodies


def collision_scene(model: RobotModel, tool: Frame, torch: TorchShape | trimesh.Trimesh | None = None,
                    environment=()) -> CollisionScene:
    """The scene of ``model`` carrying ``tool`` (TCP in flange coordinates) with ``torch`` (the
    model's torch by default; a TorchShape, or a trimesh mesh in flange coordinates, mm, cut at the
    model's tip exclusion) among ``environment`` (Obstacle objects, or (name, mesh) pairs, in
    robot base coordinates)."""
    torch_bodies = _torch_bodies(model, tool, model.torch if torch is None else torch)
    links = list(_link_bodies(model))
    robot = tuple(links + torch_bodies)
    obstacles = tuple(_mesh_body(o.name, -1, np.eye(4), o.mesh)
                      for o in (o if isinstance(o, Obstacle) else Obstacle(*o) for o in environment))

    adjacent = _adjacent_links(model)
    i, j = np.triu_indices(len(robot), 1)
    link_of = np.array([b.link for b in robot], int)
    candidate = ~adjacent[link_of[i], link_of[j]]
    pairs = np.column_stack([i[candidate], j[candidate]])
    home = link_poses_many(model, model.home_axes_deg)
    world = _posed(robot, home[None])[0]
    objects = [b.collision_object() for b in robot]
    touching = np.array([_collide(objects[a], world[a], objects[b], world[b]) for a, b in pairs], bool)
    allowed = [(robot[a].name, robot[b].name) for a, b in zip(i[~candidate], j[~candidate])]
    allowed += [(robot[a].name, robot[b].name) for a, b in pairs[touching]]
    n_links = len(links)
    return CollisionScene(model=model, robot=robot, obstacles=obstacles,
                          self_pairs=pairs[~touching].reshape(-1, 2),
                          allowed_pairs=tuple(dict.fromkeys(allowed)),
                          torch_bodies=np.arange(n_links, len(robot)),
                          link_bodies=np.arange(n_links))


# checking -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Clearance:
    """Nearest approach of a group of robot bodies to the obstacles: ``distance_mm`` (0 in
    contact, inf without obstacles) at motion sample ``sample`` (-1: none) between ``bodies``."""

    distance_mm: float
    sample: int
    bodies: tuple[str, str]


@dataclass(frozen=True, eq=False)
class MotionCheck:
    """Result of :func:`check_motion`. ``contact_samples`` (m,) and ``contact_bodies`` (m pairs
    of names): every body pair in contact at every sample, in sample order. ``clearance``:
    "torch" and "robot" (the links) against the obstacles."""

    contact_samples: np.ndarray
    contact_bodies: tuple[tuple[str, str], ...]
    clearance: dict
    distance_queries: int

    @property
    def collision_free(self) -> bool:
        return len(self.contact_samples) == 0


def _posed(bodies, link_poses: np.ndarray) -> np.ndarray:
    """(n, B, 4, 4) world poses of the bodies at n samples of (n, L, 4, 4) link poses."""
    links = np.array([max(b.link, 0) for b in bodies], int)
    local = np.array([b.local for b in bodies])
    world = link_poses[:, links] @ local
    fixed = np.array([b.link < 0 for b in bodies])
    world[:, fixed] = local[fixed]
    return world


def _boxes(bodies, world: np.ndarray) -> np.ndarray:
    """(n, B, 2, 3) world-aligned bounding boxes (min, max corner) of posed bodies."""
    corners = np.array([b.corners for b in bodies])                          # (B, 8, 3)
    points = np.einsum("nbij,bkj->nbki", world[..., :3, :3], corners) + world[..., None, :3, 3]
    return np.stack([points.min(axis=2), points.max(axis=2)], axis=2)


def _box_gap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance (mm) between boxes (..., 2, 3): 0 where they overlap; a lower bound on the
    distance of anything inside them."""
    per_axis = np.maximum(0.0, np.maximum(b[..., 0, :] - a[..., 1, :], a[..., 0, :] - b[..., 1, :]))
    return np.linalg.norm(per_axis, axis=-1)


def _transform(matrix: np.ndarray) -> fcl.Transform:
    return fcl.Transform(matrix[:3, :3], matrix[:3, 3])


def _collide(obj_a, pose_a, obj_b, pose_b) -> bool:
    obj_a.setTransform(_transform(pose_a))
    obj_b.setTransform(_transform(pose_b))
    return fcl.collide(obj_a, obj_b, fcl.CollisionRequest(), fcl.CollisionResult()) > 0


def _distance(obj_a, pose_a, obj_b, pose_b) -> float:
    obj_a.setTransform(_transform(pose_a))
    obj_b.setTransform(_transform(pose_b))
    return max(0.0, float(fcl.distance(obj_a, obj_b, fcl.DistanceRequest(), fcl.DistanceResult())))


def check_motion(scene: CollisionScene, link_poses: np.ndarray) -> MotionCheck:
    """Contacts and clearances at n samples of link poses (n, L, 4, 4) (robot base, mm); samples
    with NaN poses (no solution) are skipped."""
    robot_world = _posed(scene.robot, link_poses)
    robot_boxes = _boxes(scene.robot, robot_world)
    valid = np.isfinite(robot_boxes).all(axis=(1, 2, 3))
    robot_objects = [b.collision_object() for b in scene.robot]
    hull_objects = [b.hull_object() for b in scene.robot]
    contacts: list[tuple[int, str, str]] = []

    first, second = scene.self_pairs.T
    with np.errstate(invalid="ignore"):
        overlap = (_box_gap(robot_boxes[:, first], robot_boxes[:, second]) == 0.0) & valid[:, None]
    for s, k in zip(*np.nonzero(overlap)):
        a, b = first[k], second[k]
        if _collide(robot_objects[a], robot_world[s, a], robot_objects[b], robot_world[s, b]):
            contacts.append((int(s), scene.robot[a].name, scene.robot[b].name))

    clearance = {"torch": Clearance(np.inf, -1, ("", "")), "robot": Clearance(np.inf, -1, ("", ""))}
    queries = 0
    if scene.obstacles:
        obstacle_world = np.array([b.local for b in scene.obstacles])
        obstacle_boxes = _boxes(scene.obstacles, obstacle_world[None])[0]
        obstacle_objects = [b.collision_object() for b in scene.obstacles]
        gap = _box_gap(robot_boxes[:, :, None], obstacle_boxes[None, None])           # (n, B, O)
        gap[~valid] = np.inf
        for s, b, o in zip(*np.nonzero(gap == 0.0)):
            if _collide(robot_objects[b], robot_world[s, b], obstacle_objects[o], obstacle_world[o]):
                contacts.append((int(s), scene.robot[b].name, scene.obstacles[o].name))
        for group, members in (("torch", scene.torch_bodies), ("robot", scene.link_bodies)):
            if not len(members):
                continue
            bound = gap[:, members].ravel()
            best = Clearance(np.inf, -1, ("", ""))
            for flat in np.argsort(bound, kind="stable"):
                if not bound[flat] < best.distance_mm:
                    break
                s, m, o = np.unravel_index(flat, (len(gap), len(members), len(scene.obstacles)))
                b = members[m]
                if hull_objects[b] is not None:            # the hull is nearer than the mesh
                    queries += 1
                    if _distance(hull_objects[b], robot_world[s, b], obstacle_objects[o],
                                 obstacle_world[o]) >= best.distance_mm:
                        continue
                d = _distance(robot_objects[b], robot_world[s, b], obstacle_objects[o], obstacle_world[o])
                queries += 1
                if d < best.distance_mm:
                    best = Clearance(d, int(s), (scene.robot[b].name, scene.obstacles[o].name))
            clearance[group] = best
    contacts.sort(key=lambda c: c[0])
    return MotionCheck(contact_samples=np.array([c[0] for c in contacts], int),
                       contact_bodies=tuple((c[1], c[2]) for c in contacts),
                       clearance=clearance, distance_queries=queries)
