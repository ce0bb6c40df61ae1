"""The B-rep kernel of this process, for a CAD face nominal (``--nominal part.step#Face6``):
FreeCAD's Part when FreeCAD is loaded (the workbench, ``freecadcmd``, or a command line that has
written a document), OCP otherwise (the standalone command line), never both in one process.

In: a STEP / IGES / BREP file and a face number (1-based, FreeCAD's order). Out: a
:class:`~RemanuWorkbench.engine.mesh_nominal.CadFace`. The engine never picks a kernel: the faces
hand :func:`read_face` to it (``brep_reader=`` of ``job.inspect``, ``job.plan``, ``job.run_job``,
``batch.run_batch``), and :mod:`.stages` passes it for the document's Nominal object.
"""
from __future__ import annotations

import sys


def read_face(path, number: int, deflection_mm: float = 0.005):
    """Face ``number`` of the part in ``path`` and the whole part, tessellated within
    ``deflection_mm`` by this process's kernel (chosen at the call: FreeCAD may be loaded later)."""
    if "FreeCAD" in sys.modules:
        from . import brep_freecad as kernel
    else:
        from . import brep_ocp as kernel
    return kernel.read_face(path, number, deflection_mm=deflection_mm)
