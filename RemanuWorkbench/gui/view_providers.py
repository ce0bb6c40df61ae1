"""View providers of the Remanu objects: icons, tree nesting, looks, double-click to edit.

One class serves every object: the icon comes from the object's proxy (``ICON``), the task panel
opened by a double-click from :data:`panels.EDITORS`, the looks from :data:`LOOKS`. The bead
path has its own drawing (:class:`TorchPathView`): Path's view provider reads A, B, C as the
angles of a rotary table and would turn the points, whereas here they are the torch's
orientation. The Simulation draws the robot (:class:`RobotView`) at the pose its object holds.
Persisted state: none (JSON-safe ``None``).
"""
from __future__ import annotations

import FreeCAD
import FreeCADGui

from .. import RESOURCES
from .base import translate

#: Default looks per proxy class name: view properties set when the view provider is attached.
LOOKS = {
    "Scan": {"PointSize": 1.0, "ShapeColor": (0.55, 0.57, 0.6)},
    "Nominal": {"ShapeColor": (0.75, 0.8, 0.85), "Transparency": 75, "DisplayMode": "Flat Lines"},
    "Deviation": {"PointSize": 2.0},
    "Defects": {"LineColor": (0.1, 0.1, 0.1), "LineWidth": 2.0},
    "Defect": {"ShapeColor": (0.95, 0.55, 0.1), "Transparency": 60, "DisplayMode": "Shaded"},
    "Overbuild": {"ShapeColor": (0.85, 0.2, 0.15), "Transparency": 40, "DisplayMode": "Shaded"},
    # the scanned surface would cover the Deviation's coloured points: shown on demand
    "Surface": {"ShapeColor": (0.7, 0.72, 0.75), "DisplayMode": "Shaded", "Visibility": False},
    "Layers": {"LineWidth": 1.0},
    "AsBuilt": {"PointSize": 2.0},     # the as-built points, coloured by their height over the nominal
}

#: Torch drawn at the start of each weld pass (mm along the torch axis, from the TCP back).
TORCH_LENGTH_MM = 15.0


def icon(name: str) -> str:
    return str(RESOURCES / "icons" / name)


def attach(obj) -> None:
    """Give ``obj`` its Remanu view provider unless it has it (a document written headless, or by a
    version that drew the object otherwise)."""
    vobj = getattr(obj, "ViewObject", None)
    view = VIEWS.get(type(obj.Proxy).__name__, ViewProvider)
    if vobj is None or type(vobj.Proxy) is view:
        return
    view(vobj)
    for prop, value in LOOKS.get(type(obj.Proxy).__name__, {}).items():
        if prop in vobj.PropertiesList:
            try:
                setattr(vobj, prop, value)
            except (ValueError, TypeError):   # a display mode this FreeCAD lacks
                pass


class ViewProvider:
    def __init__(self, vobj):
        vobj.Proxy = self
        self.ViewObject = vobj

    def attach(self, vobj):
        self.ViewObject = vobj

    def getIcon(self):
        return icon(getattr(self.ViewObject.Object.Proxy, "ICON", "remanu.svg"))

    def claimChildren(self):
        from .objects import Defects, is_job

        obj = self.ViewObject.Object
        if is_job(obj):
            # Objects shown under another member (the defect solids under Defects) are not repeated.
            nested = {c.Name for o in obj.Group if o.ViewObject and o.ViewObject.Proxy is not self
                      and hasattr(o.ViewObject.Proxy, "claimChildren") for c in o.ViewObject.Proxy.claimChildren()}
            return [o for o in obj.Group if o.Name not in nested]
        if isinstance(obj.Proxy, Defects):
            return obj.Proxy.solids(obj)
        return []

    def updateData(self, obj, prop):
        if prop == "Path" and obj.Path.Commands and "StartPosition" in self.ViewObject.PropertiesList:
            # Path draws from StartPosition (the origin) to the first point: start at the first point
            self.ViewObject.StartPosition = obj.Path.Commands[0].Placement.Base
        elif prop == "Colors" and len(obj.Colors) == obj.Points.CountPoints and obj.Colors:
            # the scan coloured by its deviation replaces the plain scan in the view
            self.ViewObject.DisplayMode = "Color"
            scan = getattr(getattr(obj, "Nominal", None), "Scan", None)
            if scan is not None and scan.ViewObject is not None:
                scan.ViewObject.Visibility = False
        elif prop == "Count" and hasattr(obj.Proxy, "sync"):
            schedule_sync(obj)

    def onChanged(self, vobj, prop):
        pass

    def setEdit(self, vobj, mode=0):
        if mode != 0:
            return None
        from . import panels

        return panels.edit(vobj.Object)

    def unsetEdit(self, vobj, mode=0):
        if mode != 0:
            return None
        FreeCADGui.Control.closeDialog()
        return True

    def doubleClicked(self, vobj):
        from . import panels

        if panels.editor_for(vobj.Object) is None:
            return False
        FreeCADGui.ActiveDocument.setEdit(vobj.Object.Name, 0)
        return True

    def __getstate__(self):
        return None

    def __setstate__(self, state):
        return None

    def dumps(self):
        return None

    def loads(self, state):
        return None


class OwnDisplayView(ViewProvider):
    """A view provider that draws its object in one display mode of its own, ``MODE``."""

    MODE = ""

    def getDisplayModes(self, vobj):
        return [self.MODE]

    def getDefaultDisplayMode(self):
        return self.MODE

    def setDisplayMode(self, mode):
        return mode


class TorchPathView(OwnDisplayView):
    """The weld path as the torch moves: welds thick, air moves thin, and the torch (its axis
    from A, B, C) at the start of every weld."""

    MODE = "Torch"
    STYLE = {"weld": ((0.1, 0.6, 0.15), 3.0), "air": ((0.85, 0.3, 0.25), 1.0), "torch": ((0.15, 0.15, 0.2), 4.0)}

    def attach(self, vobj):
        from pivy import coin

        self.ViewObject = vobj
        self.root = coin.SoSeparator()
        self.parts = {}
        for key, (color, width) in self.STYLE.items():
            sep, style, base, coords, lines = (coin.SoSeparator(), coin.SoDrawStyle(), coin.SoBaseColor(),
                                               coin.SoCoordinate3(), coin.SoLineSet())
            style.lineWidth = width
            base.rgb = color
            for node in (style, base, coords, lines):
                sep.addChild(node)
            self.root.addChild(sep)
            self.parts[key] = (coords, lines)
        vobj.addDisplayMode(self.root, self.MODE)
        if vobj.Object.Path.Commands:
            self.updateData(vobj.Object, "Path")

    def updateData(self, obj, prop):
        if prop != "Path" or not hasattr(self, "parts"):
            return
        segments = {key: [] for key in self.STYLE}
        last, last_name = None, None
        for cmd in obj.Path.Commands:
            if cmd.Name not in ("G0", "G1"):
                continue
            placement = cmd.Placement
            here = placement.Base
            if last is not None:
                segments["weld" if cmd.Name == "G1" else "air"].append((last, here))
            if cmd.Name == "G1" and last_name == "G0":   # the weld starts at the last air move's end
                axis = placement.Rotation.multVec(FreeCAD.Vector(0, 0, 1))
                segments["torch"].append((last, last - axis * TORCH_LENGTH_MM))
            last, last_name = here, cmd.Name
        for key, (coords, lines) in self.parts.items():
            points = [tuple(p) for pair in segments[key] for p in pair]
            coords.point.setValues(0, len(points), points)
            coords.point.setNum(len(points))
            lines.numVertices.setValues(0, len(segments[key]), [2] * len(segments[key]))
            lines.numVertices.setNum(len(segments[key]))


class RobotView(OwnDisplayView):
    """The robot of a Simulation: every collision solid of the robot model and the torch, each
    under the transform of its link (``LinkPlacements``: forward kinematics at the object's Step),
    the whole under the robot base's placement in the document (``RobotPlacement``). Setting the
    Step moves the transforms only; the meshes are built again when the robot or the tool change."""

    MODE = "Robot"
    COLORS = {"base_link": (0.3, 0.3, 0.32), "torch": (0.35, 0.4, 0.5)}
    LINK_COLOR = (0.96, 0.45, 0.05)          # KUKA orange

    def attach(self, vobj):
        from pivy import coin

        self.ViewObject = vobj
        self.root = coin.SoSeparator()
        self.base = coin.SoTransform()
        self.bodies = coin.SoSeparator()
        self.root.addChild(self.base)
        self.root.addChild(self.bodies)
        self.link_transforms = []            # one SoTransform per link of the robot model
        self.built = None                    # (robot, tool) the meshes were made for
        vobj.addDisplayMode(self.root, self.MODE)
        self.place(vobj.Object)

    def updateData(self, obj, prop):
        if prop in ("RobotPlacement", "LinkPlacements", "ToolFrame", "LinkNames") and hasattr(self, "root"):
            self.place(obj)

    def place(self, obj) -> None:
        """Move the links to the object's link placements (building the meshes first if needed)."""
        if not obj.LinkNames or len(obj.LinkPlacements) != len(obj.LinkNames):
            return
        key = (obj.Robot, tuple(obj.ToolFrame.toMatrix().A))
        if key != self.built and not self.build(obj, key):
            return
        for transform, placement in zip([self.base, *self.link_transforms],
                                        [obj.RobotPlacement, *obj.LinkPlacements]):
            transform.translation.setValue(tuple(placement.Base))
            transform.rotation.setValue(placement.Rotation.Q)   # (x, y, z, w) in both

    def build(self, obj, key) -> bool:
        from pivy import coin

        from ..cad import shapes
        from ..engine.robot.model import load_robot

        self.bodies.removeAllChildren()
        self.link_transforms, self.built = [], key
        try:
            model = load_robot(obj.Robot)
            meshes = shapes.robot_meshes(model, shapes.frame_of(obj.ToolFrame))
        except Exception as exc:   # a robot model that cannot be drawn: say so, leave the rest of the view
            FreeCAD.Console.PrintError(translate("Remanu", "Remanu: {label}: the robot cannot be drawn: {error}")
                                       .format(label=obj.Label, error=exc) + "\n")
            return False
        links = []
        for _ in model.link_names:
            separator, transform = coin.SoSeparator(), coin.SoTransform()
            separator.addChild(transform)
            self.bodies.addChild(separator)
            links.append(separator)
            self.link_transforms.append(transform)
        for name, link, mesh in meshes:
            links[link].addChild(_mesh_node(mesh, self.COLORS.get(name, self.LINK_COLOR)))
        return True


class ScanView(ViewProvider):
    """The scan's points (the Points view's own display modes) and, while UseCrop is on, its crop
    box as a dashed wireframe: drawn in every display mode, also while the points are hidden (the
    Deviation shows them coloured), so the box stays in sight while it is typed in."""

    BOX_COLOR = (0.95, 0.45, 0.05)

    def attach(self, vobj):
        from pivy import coin

        from ..cad import shapes

        self.ViewObject = vobj
        self.box = coin.SoSwitch()
        separator, style, color = coin.SoSeparator(), coin.SoDrawStyle(), coin.SoBaseColor()
        self.box_coords, lines = coin.SoCoordinate3(), coin.SoIndexedLineSet()
        style.lineWidth = 2.0
        style.linePattern = 0xF0F0
        color.rgb = self.BOX_COLOR
        lines.coordIndex.setValues(0, len(shapes.BOX_EDGES), shapes.BOX_EDGES)
        for node in (style, color, self.box_coords, lines):
            separator.addChild(node)
        self.box.addChild(separator)
        vobj.RootNode.addChild(self.box)
        self.draw_box(vobj.Object)

    def updateData(self, obj, prop):
        if prop in ("UseCrop", "CropMin", "CropMax"):
            self.draw_box(obj)
        else:
            super().updateData(obj, prop)

    def draw_box(self, obj) -> None:
        from ..cad import shapes

        if not hasattr(self, "box"):
            return
        if not getattr(obj, "UseCrop", False) or "CropMax" not in obj.PropertiesList:
            self.box.whichChild = -1
            return
        corners = shapes.box_corners(tuple(obj.CropMin), tuple(obj.CropMax))
        self.box_coords.point.setValues(0, len(corners), corners)
        self.box.whichChild = 0


def _mesh_node(mesh, color):
    """A Mesh.Mesh as a Coin shape (smooth shaded, both sides lit)."""
    from pivy import coin

    separator, material, hints = coin.SoSeparator(), coin.SoMaterial(), coin.SoShapeHints()
    material.diffuseColor = color
    material.specularColor = (0.2, 0.2, 0.2)
    hints.vertexOrdering = coin.SoShapeHints.COUNTERCLOCKWISE
    hints.creaseAngle = 0.5
    points, facets = mesh.Topology
    coords, faces = coin.SoCoordinate3(), coin.SoIndexedFaceSet()
    coords.point.setValues(0, len(points), [tuple(p) for p in points])
    index = [i for facet in facets for i in (*facet, -1)]
    faces.coordIndex.setValues(0, len(index), index)
    for node in (material, hints, coords, faces):
        separator.addChild(node)
    return separator


VIEWS = {"Beads": TorchPathView, "Simulation": RobotView, "Scan": ScanView}

_pending_sync: set[str] = set()


def schedule_sync(obj) -> None:
    """Make or remove Defect solids after the recompute that changed the defect count (objects
    cannot be added while FreeCAD recomputes)."""
    from PySide import QtCore

    key = f"{obj.Document.Name}/{obj.Name}"
    if key in _pending_sync:
        return
    _pending_sync.add(key)

    def run():
        _pending_sync.discard(key)
        doc = FreeCAD.listDocuments().get(obj.Document.Name) if obj.Document else None
        if doc is None or doc.getObject(obj.Name) is None or "Invalid" in obj.State:
            return
        try:
            before = {o.Name for o in obj.Proxy.solids(obj)}
            after = {o.Name for o in obj.Proxy.sync(obj)}
        except Exception as exc:   # a failed upstream object: its error is on it already
            FreeCAD.Console.PrintLog(f"Remanu: defect solids not updated: {exc}\n")
            return
        if before != after:
            doc.recompute()

    QtCore.QTimer.singleShot(0, run)
