"""Remanu tests that run inside FreeCAD: `freecadcmd -t TestRemanu` (registered in Init.py).

They build a repair job with the engine inside FreeCAD's own Python, write it as a FreeCAD
document, reopen it and check its objects against the engine's numbers.
"""
import os
import tempfile
import unittest

import FreeCAD


class TestRepairDocument(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        import numpy as np

        from RemanuWorkbench.engine import cloud
        from RemanuWorkbench.engine.job import JobSpec, plan
        from RemanuWorkbench.engine.sample import BallGroove, FlatPocket, scan_plate

        cls.tmp = tempfile.mkdtemp(prefix="remanu-fc-")
        grooves = (BallGroove((-30.0, 10.0), (20.0, 10.0), radius=9.0, depth=2.0),
                   FlatPocket((40.0, -30.0), (25.0, 15.0), corner_radius=3.0, depth=1.5))
        pts, _ = scan_plate(grooves, (160.0, 120.0), 150_000, 0.03, 0.002, np.random.default_rng(11))
        scan = os.path.join(cls.tmp, "plate.ply")
        cloud.write_ply(scan, pts)
        cls.plan = plan(JobSpec(scan=scan, out=cls.tmp))

    def test_document_holds_scan_defects_and_toolpaths(self):
        from RemanuWorkbench.cad.document import write_repair_document

        path = os.path.join(self.tmp, "repair.FCStd")
        self.assertEqual(write_repair_document(self.plan, path), "repair.FCStd")
        doc = FreeCAD.openDocument(path)
        try:
            names = {o.Name for o in doc.Objects}
            self.assertIn("Scan", names)
            self.assertGreater(doc.getObject("Scan").Points.CountPoints, 10000)
            for dp in self.plan.defect_plans:
                mesh = doc.getObject(f"Defect{dp.defect.id}").Mesh
                self.assertTrue(mesh.isSolid())
                self.assertAlmostEqual(mesh.Volume / dp.defect.volume_mm3, 1.0, delta=0.08)
            layer_objects = [o for o in doc.Objects if o.Name.startswith("Layer")]
            self.assertEqual(len(layer_objects), sum(len(dp.layers) for dp in self.plan.defect_plans))
            n_edges = sum(len(o.Shape.Edges) for o in layer_objects)
            self.assertEqual(n_edges, sum(len(dp.beads) for dp in self.plan.defect_plans))
        finally:
            FreeCAD.closeDocument(doc.Name)
