"""File > Open and File > Import of scan files (registered in Init.py with FreeCAD.addImportType).

Every format the engine reads (engine/cloud.py) becomes a RepairJob with a Scan object: ``open``
makes a new document for it, ``insert`` adds it to an existing one. The file is read when the
Scan recomputes; a file it cannot read leaves the Scan in error with the reason.
"""
from __future__ import annotations

import os

import FreeCAD

from .objects import RepairJob, Scan


def insert(filename, docname):
    """Add a RepairJob with a Scan of ``filename`` to the document ``docname`` (made if missing)."""
    try:
        doc = FreeCAD.getDocument(docname)
    except NameError:
        doc = FreeCAD.newDocument(docname)
    return _import(doc, filename)


def open(filename):  # noqa: A001 (FreeCAD's importer interface)
    """A new document named after ``filename`` holding its RepairJob and Scan."""
    doc = FreeCAD.newDocument(_document_name(filename))
    return _import(doc, filename)


def _import(doc, filename):
    name = os.path.basename(filename)
    job = RepairJob.create(doc, label=f"Repair {os.path.splitext(name)[0]}")
    scan = Scan.create(job, File=os.path.abspath(filename))
    scan.Label = f"Scan {name}"
    doc.recompute()
    if "Invalid" in scan.State:
        FreeCAD.Console.PrintError(f"Remanu: {name}: {scan.Status}\n")
    return scan


def _document_name(filename) -> str:
    stem = os.path.splitext(os.path.basename(filename))[0]
    return "".join(c if c.isalnum() else "_" for c in stem) or "Repair"
