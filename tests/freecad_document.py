"""Run inside freecadcmd by tests/test_documents_across_versions.py, in either FreeCAD:

    REMANU_DOC=write:FOLDER  plans TestRemanu's plate (scan written to FOLDER) and saves its repair
                             document as FOLDER/repair.FCStd, with a CAM Job for the program
    REMANU_DOC=open:FOLDER   opens FOLDER/repair.FCStd, recomputes every object

and prints ``REMANU_DOCUMENT=`` and what the document holds as JSON (its objects' numbers)."""
import json
import os

import FreeCAD

mode, folder = os.environ["REMANU_DOC"].split(":", 1)
path = os.path.join(folder, "repair.FCStd")
if mode == "write":
    import TestRemanu
    from RemanuWorkbench.engine.job import JobSpec, plan
    from RemanuWorkbench.engine.frames import Frame
    from RemanuWorkbench.gui import cam
    from RemanuWorkbench.gui.objects import build_job

    os.makedirs(folder, exist_ok=True)
    scan = TestRemanu._plate_scan(folder)
    spec = JobSpec(scan=scan, base=Frame.from_kuka(900.0, 0.0, 250.0, 0.0, 0.0, 0.0), out=folder)
    doc = FreeCAD.newDocument("Repair")
    build_job(doc, spec, plan=plan(spec))
    doc.recompute()
    cam.make_cam_job(doc.getObject("RepairJob"))
    doc.recompute()
    doc.saveAs(path)
else:
    doc = FreeCAD.openDocument(path)
    for obj in doc.Objects:
        obj.touch()
    doc.recompute()
defects = sorted((o for o in doc.Objects if o.Name.startswith("Defect") and hasattr(o, "Volume")), key=lambda o: o.Name)
cam_job = next(o for o in doc.Objects if hasattr(o, "PostProcessorOutputFile"))
print("REMANU_DOCUMENT=" + json.dumps({
    "freecad": ".".join(FreeCAD.Version()[:2]),
    "invalid": [o.Name for o in doc.Objects if "Invalid" in o.State],
    "defect_volumes_mm3": [round(o.Volume.Value, 3) for o in defects],
    "beads": doc.getObject("Beads").BeadCount,
    "safe": doc.getObject("Simulation").Safe,
    "program_lines": len(doc.getObject("Program").Source.splitlines()),
    "cam_post": cam_job.PostProcessor,
    "cam_operation_program": cam_job.Operations.Group[0].Program.Name,
}))
