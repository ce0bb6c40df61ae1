"""B-rep adapters and FreeCAD geometry: FreeCAD's Part inside FreeCAD, OCP (cadquery / build123d)
in the standalone command line (:mod:`.brep` picks the kernel of the process), the shapes the
document objects show (:mod:`.shapes`) and the engine's pipeline cut at the document's stage
boundaries (:mod:`.stages`).

Layers import downwards only: the faces (cli.py, Init*.py, freecadcmd) -> gui/ -> cad/ -> engine/.
cad/ imports the engine and FreeCAD or OCP, never gui/; the engine never imports cad/ (a face
hands it :func:`.brep.read_face`). tests/test_layering.py checks both.
"""
