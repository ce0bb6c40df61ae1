"""The repair as a FreeCAD document: scan points, defect solids and tool paths as objects.

In: a computed plan (engine/job.py). Out: ``repair.FCStd`` (scanner frame, mm). Written through
FreeCAD's own modules (Points, Mesh, Part), so the file opens in any FreeCAD; returns None without
writing when FreeCAD is not installed. The workbench's parametric objects build on the same data.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .freecad_env import import_freecad

MAX_DISPLAY_POINTS = 200_000


def write_repair_document(the_plan, path: Path) -> str | None:
    App = import_freecad()
    if App is None:
        return None
    import Mesh
    import Part
    import Points

    from ..engine.defect import defect_solid

    path = Path(path)
    doc = App.newDocument("Repair")
    try:
        pts = the_plan.inspection.cloud.points
        step = max(1, len(pts) // MAX_DISPLAY_POINTS)
        scan = doc.addObject("Points::Feature", "Scan")
        scan.Points = Points.Points([tuple(p) for p in pts[::step].tolist()])
        scan.Label = f"Scan ({len(pts)} points, every {step}. shown)"
        defects = doc.addObject("App::DocumentObjectGroup", "Defects")
        paths = doc.addObject("App::DocumentObjectGroup", "Toolpaths")
        part_frame = the_plan.inspection.nominal.part_frame
        for dp in the_plan.defect_plans:
            d = dp.defect
            solid = defect_solid(the_plan.inspection.deviation, d)
            mesh_obj = doc.addObject("Mesh::Feature", f"Defect{d.id}")
            mesh_obj.Mesh = Mesh.Mesh([[tuple(solid.vertices[i]) for i in f] for f in solid.faces])
            mesh_obj.Label = f"Defect {d.id}: {d.volume_mm3:.0f} mm3, depth {d.max_depth_mm:.2f} mm"
            defects.addObject(mesh_obj)
            for layer in dp.layers:
                edges = []
                for b in dp.beads:
                    if b.layer == layer.index:
                        a, c = part_frame.apply(b.start), part_frame.apply(b.end)
                        edges.append(Part.LineSegment(App.Vector(*a), App.Vector(*c)).toShape())
                if edges:
                    obj = doc.addObject("Part::Feature", f"Layer{layer.index}")
                    obj.Shape = Part.Compound(edges)
                    obj.Label = f"Defect {d.id} layer {layer.level + 1} ({len(edges)} beads)"
                    paths.addObject(obj)
        doc.recompute()
        tmp = path.with_name(f".{path.name}.tmp.FCStd")
        doc.saveAs(str(tmp))
        os.replace(tmp, path)
    finally:
        App.closeDocument(doc.Name)
    return path.name
