"""Remanu tests that run inside FreeCAD: `freecadcmd -t TestRemanu` (registered in Init.py).

A small generated plate (two grooves) is planned once by the engine (``job.plan``); the tests build
the same job as RepairJob objects, recompute, save, reopen and change parameters, and check the
objects' numbers against the engine's and which objects FreeCAD recomputed.
"""
import json
import math
import os
import shutil
import tempfile
import unittest

import FreeCAD


BUMP = (-45.0, -30.0, 6.0, 0.8)     # a spherical cap on the plate: centre x, y, radius, height (mm)


def _plate_scan(folder):
    """A plate with two grooves (a ball groove along y = 10, a pocket round (40, -30)) and a bump
    (:data:`BUMP`, material above the nominal), scanned with noise and outliers; plate frame, mm."""
    import numpy as np

    from RemanuWorkbench.engine import cloud
    from RemanuWorkbench.engine.sample import BallGroove, FlatPocket, scan_plate

    grooves = (BallGroove((-30.0, 10.0), (20.0, 10.0), radius=9.0, depth=2.0),
               FlatPocket((40.0, -30.0), (25.0, 15.0), corner_radius=3.0, depth=1.5))
    pts, _ = scan_plate(grooves, (160.0, 120.0), 150_000, 0.03, 0.002, np.random.default_rng(11))
    x, y, a, h = BUMP
    sphere = (a * a + h * h) / (2 * h)
    r = np.hypot(pts[:, 0] - x, pts[:, 1] - y)
    on_cap = r < a
    pts[on_cap, 2] += np.sqrt(sphere ** 2 - r[on_cap] ** 2) - (sphere - h)
    path = os.path.join(folder, "plate.ply")
    cloud.write_ply(path, pts)
    return path


def load_post(name):
    """The post module ``<name>_post.py`` as CAM loads it: from one of CAM's post search paths
    (the macro folder, where make install links Remanu's)."""
    import importlib.util

    from RemanuWorkbench.cad import compat

    preferences = compat.cam_module("Path.Preferences")
    folders = preferences.searchPathsPost() if hasattr(preferences, "searchPathsPost") else \
        [preferences.macroFilePath()]
    for folder in folders:
        path = os.path.join(folder, f"{name}_post.py")
        if os.path.isfile(path):
            spec = importlib.util.spec_from_file_location(f"{name}_post", path)
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
            return module
    raise AssertionError(f"{name}_post.py is in none of CAM's post folders {folders}")


def compat_fixture(label):
    from types import SimpleNamespace

    return SimpleNamespace(Label=label, Path=None, InList=[])


def _executions(doc):
    return {o.Name: o.Proxy.executions for o in doc.Objects if hasattr(o.Proxy, "executions")}


class PlanChecks:
    """Checks of a job's objects against an engine plan (mixed into the cases)."""

    def assertMatchesPlan(self, doc, the_plan):
        """The objects' numbers are the plan's (same engine calls, same parameters)."""
        from RemanuWorkbench.engine.post import krl

        defects = doc.getObject("Defects")
        self.assertEqual(defects.Count, len(the_plan.inspection.defects))
        for d in the_plan.inspection.defects:
            solid = doc.getObject(f"Defect{d.id}")
            self.assertAlmostEqual(solid.Volume.Value, d.volume_mm3, places=6)
            self.assertAlmostEqual(solid.MaxDepth.Value, d.max_depth_mm, places=9)
            self.assertTrue(solid.Shape.isValid())
            self.assertAlmostEqual(solid.Shape.Volume / d.volume_mm3, 1.0, delta=0.08)
        totals, prediction = the_plan.totals(), the_plan.prediction_json()
        self.assertEqual(doc.getObject("Layers").LayerCount, totals["layers"])
        beads = doc.getObject("Beads")
        self.assertEqual(beads.BeadCount, totals["beads"])
        self.assertAlmostEqual(beads.PathLength.Value, totals["path_length_mm"], places=2)
        self.assertAlmostEqual(beads.Flatness.Value, prediction["flatness_mm"], places=4)
        self.assertAlmostEqual(beads.MinOverbuild.Value, prediction["min_overbuild_mm"], places=4)
        self.assertAlmostEqual(beads.DepositVolume.Value, totals["deposit_volume_mm3"], places=1)
        sim = doc.getObject("Simulation")
        self.assertEqual(sim.Safe, the_plan.safe)
        self.assertEqual(sim.Passes, len(the_plan.program.passes))
        self.assertAlmostEqual(sim.CycleTime, the_plan.simulation.cycle_time_s, places=6)
        self.assertAlmostEqual(sim.MinJointMargin.Value, the_plan.simulation.min_joint_margin_deg, places=6)
        self.assertEqual(sim.CollisionFree, the_plan.simulation.collision_free)
        if math.isfinite(the_plan.simulation.min_clearance_mm):
            self.assertAlmostEqual(sim.Clearance.Value, the_plan.simulation.min_clearance_mm, places=6)
        program = doc.getObject("Program")
        src, _ = krl.render_program(the_plan.program)
        self.assertEqual(program.Source, src)
        self.assertEqual(program.Files, [f"{the_plan.program.name}.src", f"{the_plan.program.name}.dat"])


class RepairJobCase(PlanChecks, unittest.TestCase):
    """The job as objects against ``job.plan``; one engine plan for the whole class."""

    @classmethod
    def setUpClass(cls):
        from RemanuWorkbench.engine.frames import Frame
        from RemanuWorkbench.engine.job import JobSpec, plan

        cls.tmp = tempfile.mkdtemp(prefix="remanu-fc-")
        cls.scan = _plate_scan(cls.tmp)
        # A base frame as a calibration would give: the plate 900 mm in front of the robot.
        cls.base = Frame.from_kuka(900.0, 0.0, 250.0, 0.0, 0.0, 0.0)
        cls.spec = JobSpec(scan=cls.scan, base=cls.base, out=os.path.join(cls.tmp, "out"))
        cls.plan = plan(cls.spec)

    @classmethod
    def tearDownClass(cls):
        for doc in list(FreeCAD.listDocuments().values()):
            FreeCAD.closeDocument(doc.Name)
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def new_job(self, plan=None, spec=None):
        from RemanuWorkbench.gui.objects import build_job

        doc = FreeCAD.newDocument("RemanuTest")
        name = doc.Name
        self.addCleanup(lambda: FreeCAD.closeDocument(name) if name in FreeCAD.listDocuments() else None)
        build_job(doc, spec or self.spec, plan=plan)
        doc.recompute()
        self.assertEqual([o.Name for o in doc.Objects if "Invalid" in o.State], [])
        return doc

    def reopen(self, doc, name: str):
        """Save ``doc`` as ``name`` in the test folder, close it and open the file again."""
        path = os.path.join(self.tmp, name)
        doc.saveAs(path)
        FreeCAD.closeDocument(doc.Name)
        doc = FreeCAD.openDocument(path)
        self.addCleanup(lambda: FreeCAD.closeDocument(doc.Name))
        return doc

    def assertRobotOnPath(self, doc):
        """At the first weld point of the first pass, the robot's TCP as the document shows it
        (robot base placement, flange link, tool) is that point of the Beads path (scanner frame)."""
        sim = doc.getObject("Simulation")
        samples = self.engine_samples(sim)
        weld_start = next(k for k in range(len(samples)) if samples.moves[samples.move[k]].kind == "LIN"
                          and samples.moves[samples.move[k]].pass_index == 0 and samples.place[k] == 1.0)
        sim.Step = weld_start
        self.assertIn("layer 1 bead 1", sim.Where)
        tcp = sim.RobotPlacement.multiply(sim.LinkPlacements[-1]).multiply(sim.ToolFrame)
        first_weld_point = doc.getObject("Beads").Path.Commands[1].Placement   # G0 approach, G0 weld start
        self.assertLess((tcp.Base - first_weld_point.Base).Length, 1e-4)
        torch_axis = [r.multVec(FreeCAD.Vector(0, 0, 1)) for r in (tcp.Rotation, first_weld_point.Rotation)]
        self.assertLess((torch_axis[0] - torch_axis[1]).Length, 1e-6)
        return samples

    @staticmethod
    def engine_samples(sim):
        """The motion samples of the engine's simulation behind ``sim`` (what it checked)."""
        from RemanuWorkbench.engine.robot.model import load_robot
        from RemanuWorkbench.engine.robot.motion import sample_motion

        engine = sim.Proxy.result(sim).plan.simulation
        return sample_motion(load_robot(sim.Robot), engine.program,
                             [m.branch if m.reachable else None for m in engine.passes], engine.trajectories)

    def test_robot_is_posed_by_forward_kinematics(self):
        import numpy as np

        from RemanuWorkbench.engine.robot import kinematics
        from RemanuWorkbench.engine.robot.model import load_robot

        def matrix(placement):
            return np.array(placement.toMatrix().A).reshape(4, 4)

        doc = self.new_job(plan=self.plan)
        sim = doc.getObject("Simulation")
        model = load_robot(sim.Robot)
        self.assertEqual(sim.Steps, self.plan.simulation.samples)      # every sample the simulation checked
        self.assertEqual(list(sim.LinkNames), list(model.link_names))
        self.assertEqual(sim.Step, 0)
        np.testing.assert_allclose(sim.Axes, model.home_axes_deg, atol=1e-9)
        # With a calibrated base the document's frame is the program's: the robot base sits at base^-1.
        np.testing.assert_allclose(matrix(sim.RobotPlacement), self.base.inverse().matrix, atol=1e-9)
        np.testing.assert_allclose(matrix(sim.ToolFrame), self.plan.program.tool.matrix, atol=1e-12)

        samples = self.assertRobotOnPath(doc)
        for step in (1, sim.Steps // 3, sim.Steps // 2, sim.Steps - 1):
            sim.Step = step
            np.testing.assert_allclose(sim.Axes, samples.axes_deg[step], atol=1e-9)
            np.testing.assert_allclose(matrix(sim.LinkPlacements[-1]), kinematics.forward(model, sim.Axes).matrix,
                                       atol=1e-6)
            links = kinematics.link_poses_many(model, sim.Axes)
            for placement, pose in zip(sim.LinkPlacements, links):
                np.testing.assert_allclose(matrix(placement), pose, atol=1e-6)
        self.assertNotIn("Touched", sim.State)          # a pose is display state: nothing to recompute
        self.assertEqual(sim.Proxy.computations, 0)      # and the engine ran for none of them

        sim.Step = 10 ** 6                               # brought into the motion
        self.assertEqual(sim.Step, sim.Steps - 1)
        self.assertEqual(sim.Where, f"PTP from layer {self.plan.program.passes[-1].layer} bead "
                                    f"{self.plan.program.passes[-1].bead} retract to home")

        # The pose is saved with the document (TestRemanuGui poses a reopened one).
        sim.Step = sim.Steps // 2
        kept = [matrix(p) for p in sim.LinkPlacements]
        doc = self.reopen(doc, "robot.FCStd")
        sim = doc.getObject("Simulation")
        self.assertEqual(sim.Step, len(samples) // 2)
        for placement, pose in zip(sim.LinkPlacements, kept):
            np.testing.assert_allclose(matrix(placement), pose, atol=1e-9)

    def test_robot_without_a_base_stands_at_its_work_position(self):
        from RemanuWorkbench.engine.job import JobSpec

        doc = self.new_job(spec=JobSpec(scan=self.scan, out=os.path.join(self.tmp, "no-base")))
        self.assertIn("assumed", doc.getObject("Simulation").FramePlacement)
        self.assertRobotOnPath(doc)

    def test_cam_post_menu_runs_the_installed_krl_post(self):
        from RemanuWorkbench.cad import compat
        from RemanuWorkbench.engine.errors import RemanuError
        from RemanuWorkbench.engine.post import krl_check

        self.assertIn("remanu_krl", compat.available_posts(),
                      "make install links remanu_krl_post.py into FreeCAD's macro folder")
        post = load_post("remanu_krl")                   # as CAM's post command loads it
        self.assertIn("KRL", post.TOOLTIP)
        self.assertIn("--tool-direction", post.TOOLTIP_ARGS)
        doc = self.new_job(plan=self.plan)
        program = doc.getObject("Program")
        out = os.path.join(self.tmp, "cam-post")
        os.makedirs(out)
        target = os.path.join(out, f"{program.ProgramName}.src")
        for label in ("G54", "Fixture"):                 # CAM's work-offset placeholder: 0.20's label, 1.x's
            text = post.export([compat_fixture(label), program, doc.getObject("Beads")], target, "")
            self.assertEqual(text, program.Source)       # the Program's own rendering, written
        report = krl_check.check_file(target)
        self.assertTrue(report.ok, report.errors)
        self.assertEqual(sorted(os.listdir(out)), [f"{program.ProgramName}.dat", f"{program.ProgramName}.src"])
        # The repair job posts its program too, under the file's name; a Scan is nothing to post.
        renamed = os.path.join(out, "CELL7.src")
        post.export([doc.getObject("RepairJob")], renamed, "--frames explicit")
        self.assertTrue(krl_check.check_file(renamed).ok)
        with self.assertRaises(RemanuError):
            post.export([doc.getObject("Scan")], os.path.join(out, "SCAN.src"), "")

    def test_cam_job_posts_the_program_through_cams_own_processor(self):
        """A CAM Job made for the repair program (Remanu > CAM Job for the program) is posted by
        CAM's own machinery: 1.x's post processor factory (the post returns the .src for "-", CAM
        writes it where its file name generator says; the .dat is already beside it), 0.20's post
        loader with the Job's output file. The pair passes the checker, and equals the Program's."""
        from RemanuWorkbench.cad import compat
        from RemanuWorkbench.engine.post import krl_check
        from RemanuWorkbench.gui import cam

        doc = self.new_job(plan=self.plan)
        program = doc.getObject("Program")
        program.OutputFolder = os.path.join(self.tmp, "cam-job")
        program.ProgramName = "CAMREPAIR"
        doc.recompute()
        job = cam.make_cam_job(doc.getObject("RepairJob"))
        doc.recompute()
        self.assertEqual(job.PostProcessor, "remanu_krl")
        operation = job.Operations.Group[0]
        self.assertEqual(operation.Program, program)
        beads = doc.getObject("Beads").Path.Commands                # the beads' path, for CAM to show
        self.assertEqual([c.Name for c in operation.Path.Commands], [c.Name for c in beads])
        self.assertGreater(len(beads), 10)
        target = os.path.join(program.OutputFolder, "CAMREPAIR.src")
        self.assertEqual(job.PostProcessorOutputFile, target)
        try:
            from Path.Post.Processor import PostProcessorFactory     # 1.x
        except ImportError:
            PostProcessorFactory = None
        if PostProcessorFactory is not None:
            self.assertEqual(str(compat.cam_output_file(job)), target)
            sections = PostProcessorFactory.get_post_processor(job, "remanu_krl").export()
            self.assertEqual(len(sections), 1)
            self.assertEqual(sorted(os.listdir(program.OutputFolder)), ["CAMREPAIR.dat"])
            with open(target, "w") as fh:                            # what CAM's command does with it
                fh.write(sections[0][1])
        else:
            postlist = [compat_fixture("G54"), *job.Operations.Group]
            load_post("remanu_krl").export(postlist, job.PostProcessorOutputFile, job.PostProcessorArgs)
        report = krl_check.check_file(target)
        self.assertTrue(report.ok, report.errors)
        self.assertEqual(sorted(os.listdir(program.OutputFolder)), ["CAMREPAIR.dat", "CAMREPAIR.src"])
        with open(target, newline="") as fh:                        # KRL's CRLF lines, as rendered
            self.assertEqual(fh.read(), program.Source)

    def test_finish_milling_job_mills_the_predicted_deposit_to_the_nominal(self):
        """Remanu > Finish milling (CAM Job): a CAM Job in the repair's document, in the machining
        frame, whose stock minus model is the plan's predicted overbuild (FreeCAD's own B-rep
        volumes against the engine's deposited minus missing metal) and whose G-code, from CAM's
        linuxcnc post, cuts nowhere below the nominal (read from the G-code's Z words)."""
        import re

        from RemanuWorkbench.cad import compat
        from RemanuWorkbench.gui import machining

        doc = self.new_job(plan=self.plan)
        doc.getObject("Program").OutputFolder = os.path.join(self.tmp, "milling")
        doc.recompute()
        job = machining.make_machining_job(doc.getObject("RepairJob"))
        self.assertEqual([o.Label for o in doc.Objects if "Invalid" in o.State], [])
        operations = job.Operations.Group
        self.assertEqual(len(operations), 2 * len(self.plan.defect_plans))
        self.assertTrue(all(len(op.Path.Commands) > 5 for op in operations))
        overbuild = sum(dp.prediction.deposited_mm3 - dp.prediction.missing_mm3 for dp in self.plan.defect_plans)
        removed = job.Stock.Shape.Volume - job.Model.Group[0].Shape.Volume
        self.assertAlmostEqual(removed / overbuild, 1.0, delta=0.05)
        gcode = compat.cam_post(job)
        zs = [float(z) for line in gcode.splitlines() if re.match(r"G[123]\b", line)
              for z in re.findall(r"Z([-+]?\d*\.?\d+)", line)]
        self.assertGreater(len(zs), 10)
        self.assertGreaterEqual(min(zs), -1e-3)

    def test_job_as_objects_gives_the_engines_numbers(self):
        doc = self.new_job()
        self.assertTrue(self.plan.safe, self.plan.problems)
        self.assertMatchesPlan(doc, self.plan)
        scan = doc.getObject("Scan")
        self.assertEqual(scan.PointsRead, self.plan.inspection.points_read)
        self.assertEqual(scan.PointsKept, len(self.plan.inspection.cloud))
        self.assertAlmostEqual(doc.getObject("Nominal").Rms.Value, self.plan.inspection.nominal.rms_mm, places=9)
        deviation = doc.getObject("Deviation")
        self.assertEqual(len(deviation.Colors), deviation.Points.CountPoints)
        self.assertEqual(doc.getObject("Defects").FitWarning, "")
        overbuild = doc.getObject("Overbuild")
        self.assertEqual(overbuild.Count, len(self.plan.inspection.overbuild))
        self.assertAlmostEqual(overbuild.TotalVolume.Value, sum(o.volume_mm3 for o in self.plan.inspection.overbuild),
                               places=6)
        surface = doc.getObject("Surface")        # the scan as a mesh, as the plan made it (Poisson runs in threads:
        self.assertAlmostEqual(surface.Triangles / len(self.plan.surface.faces), 1.0, delta=1e-3)   # to a few)
        self.assertEqual(surface.Mesh.CountFacets, surface.Triangles)
        self.assertAlmostEqual(surface.Area.Value / self.plan.surface.area, 1.0, delta=1e-3)
        # A bead path carries the torch orientation: A, B, C of the engine's weld pass poses.
        first_weld = next(c for c in doc.getObject("Beads").Path.Commands if c.Name == "G1")
        self.assertEqual(sorted(first_weld.Parameters), ["A", "B", "C", "F", "X", "Y", "Z"])

    def test_saved_job_reopens_and_recomputes_only_downstream(self):
        from RemanuWorkbench.engine.job import JobSpec, plan

        doc = self.new_job()
        doc = self.reopen(doc, "job.FCStd")
        self.assertEqual(doc.getObject("Beads").BeadCount, self.plan.totals()["beads"])
        self.assertGreater(doc.getObject("Beads").Path.Size, 0)

        doc.getObject("Layers").LayerHeight = 0.7
        recomputed = doc.recompute()
        ran = {name for name, count in _executions(doc).items() if count}
        self.assertEqual(ran, {"Layers", "Beads", "Simulation", "Program"})
        self.assertEqual(recomputed, len(ran) + 1)   # and the RepairJob group
        self.assertEqual([o.Name for o in doc.Objects if "Invalid" in o.State], [])

        # The engine with the same change: a preset file that differs in the layer height only.
        from RemanuWorkbench import RESOURCES

        preset = json.loads((RESOURCES / "presets" / "paw-a3.json").read_text())
        preset["layer_height_mm"] = 0.7
        preset_path = os.path.join(self.tmp, "paw-a3-0.7.json")
        with open(preset_path, "w") as fh:
            json.dump(preset, fh)
        expected = plan(JobSpec(scan=self.scan, base=self.base, process=preset_path, out=self.spec.out))
        self.assertNotEqual(expected.totals()["layers"], self.plan.totals()["layers"])
        self.assertMatchesPlan(doc, expected)

    def test_document_from_a_plan_computes_nothing_again(self):
        doc = self.new_job(plan=self.plan)
        self.assertMatchesPlan(doc, self.plan)
        computed = {o.Name for o in doc.Objects if getattr(o.Proxy, "computations", 0)}
        # Only what the plan does not hold: the defect and overbuild solids and the rendered program.
        self.assertEqual(computed, {f"Defect{d.id}" for d in self.plan.inspection.defects} | {"Overbuild", "Program"})

    def test_write_repair_document_and_reopen(self):
        from RemanuWorkbench.gui.document import write_repair_document

        path = os.path.join(self.tmp, "repair.FCStd")
        self.assertEqual(write_repair_document(self.plan, path), "repair.FCStd")
        doc = FreeCAD.openDocument(path)
        self.addCleanup(lambda: FreeCAD.closeDocument(doc.Name))
        self.assertEqual(doc.getObject("RepairJob").Proxy.__class__.__name__, "RepairJob")
        self.assertGreater(doc.getObject("Scan").Points.CountPoints, 10000)
        self.assertEqual(doc.getObject("Base").X.Value, self.base.to_kuka()[0])
        self.assertEqual(doc.getObject("Simulation").Base, doc.getObject("Base"))
        for d in self.plan.inspection.defects:
            self.assertTrue(doc.getObject(f"Defect{d.id}").Shape.isValid())
        self.assertEqual(doc.getObject("Program").Source.splitlines()[0], "&ACCESS RVP")

    def test_a_document_prepared_ahead_is_the_one_written_without(self):
        """prepare_repair_document (replan's document process, while the rest is tuned) makes the
        defect solids and defects.step of the inspection; the document then takes them, and holds
        what it holds without (the same solids, the same STEP volumes). Prepared for another
        inspection (one defect fewer), nothing of it is taken and the STEP holds every defect."""
        from dataclasses import replace
        from pathlib import Path

        import Part

        from RemanuWorkbench.cad import shapes
        from RemanuWorkbench.gui import document

        made = []
        self.addCleanup(shapes.make_ahead, [])

        def written(name, prepared=None):
            if prepared is not None:
                document.prepare_repair_document(prepared)
                (path,) = document._STEP_AHEAD.values()
                made.append(path)
            path, step = (os.path.join(self.tmp, f"{name}.{ext}") for ext in ("FCStd", "step"))
            document.write_repair_document(self.plan, path, defects_step=Path(step))
            doc = FreeCAD.openDocument(path)
            self.addCleanup(lambda: FreeCAD.closeDocument(doc.Name))
            solids = [round(doc.getObject(f"Defect{d.id}").Shape.Volume, 6) for d in self.plan.inspection.defects]
            read = Part.Shape()
            read.read(step)
            return solids, sorted(round(s.Volume, 3) for s in read.Solids)

        plain = written("plain")
        self.assertGreater(len(plain[1]), 0)
        ahead = written("ahead", self.plan.inspection)
        self.assertEqual(ahead, plain)
        self.assertEqual(len(shapes._AHEAD), len(self.plan.inspection.defects) + len(self.plan.inspection.overbuild))
        self.assertEqual(document._STEP_AHEAD, {})              # taken, and its temporary folder removed
        self.assertFalse(made[0].parent.exists())
        fewer = replace(self.plan.inspection, defects=self.plan.inspection.defects[:-1])
        self.assertEqual(written("other", fewer), plain)
        self.assertFalse(made[1].parent.exists())

    def test_defect_solids_are_compact_and_hold_the_engines_volume(self):
        """Each defect's document solid: per connected solid one face on the (plane) nominal, a
        planar wall per straight run of the outline, the scanned floor in fewer triangles than the
        engine's mesh has cells; its volume the engine's mesh's to the drawing tolerance times the
        floor's area; defects.step a fifth of what two triangles a cell made of it."""
        import numpy as np
        import Part

        from RemanuWorkbench.cad import shapes
        from RemanuWorkbench.gui.document import write_repair_document
        from RemanuWorkbench.engine.defect import solid_grid

        ins = self.plan.inspection
        normal = FreeCAD.Vector(*map(float, ins.nominal.normal))
        for d in ins.defects:
            dmap = ins.map_of(d)
            grid = solid_grid(dmap, d)
            solid, mesh = shapes.defect_shape(grid), grid.mesh()
            self.assertTrue(solid.isValid())
            for part in solid.Solids:
                on_nominal = [f for f in part.Faces if abs(f.normalAt(0, 0).dot(normal)) > 1 - 1e-12 and np.abs(
                    ins.nominal.signed_deviation(np.array([tuple(v.Point) for v in f.Vertexes]))).max() < 1e-6]
                self.assertEqual(len(on_nominal), 1)
            walls = [f for f in solid.Faces if abs(f.normalAt(0, 0).dot(normal)) < 1e-9]
            self.assertTrue(all(isinstance(f.Surface, Part.Plane) and len(f.Edges) >= 4 for f in walls))
            cells = int(grid.cell.sum())
            self.assertLess(len(solid.Faces), 1.5 * cells)        # the mesh: 4 triangles a cell and its walls
            floor_mm2 = cells * dmap.cell_mm ** 2
            self.assertLess(abs(solid.Volume - mesh.volume), shapes.SURFACE_TOLERANCE_MM * floor_mm2)
            self.assertLess(abs(solid.Volume / mesh.volume - 1.0), 0.002)
        step = os.path.join(self.tmp, "compact", "defects.step")
        write_repair_document(self.plan, os.path.join(self.tmp, "compact", "repair.FCStd"), defects_step=step)
        self.assertLess(os.path.getsize(step), 5e6)      # 16.4 MB with the engine's triangles as faces

    def test_older_file_gains_missing_properties(self):
        doc = self.new_job(plan=self.plan)
        beads = doc.getObject("Beads")
        beads.removeProperty("OverlapRatio")
        for name in ("Segment", "UseCrop", "CropMin", "CropMax", "LeftOut"):   # a Scan from before the crop box
            doc.getObject("Scan").removeProperty(name)
        nominal = doc.getObject("Nominal")                        # a Nominal from before model nominals
        nominal.removeProperty("Model")
        nominal.Kind = ["plane", "cylinder", "sphere", "cone", "freeform", "auto"]
        nominal.Kind = "plane"
        for name in ("Step", "LinkNames", "LinkPlacements"):      # a Simulation from before the robot was shown
            doc.getObject("Simulation").removeProperty(name)
        doc = self.reopen(doc, "old.FCStd")
        self.assertAlmostEqual(doc.getObject("Beads").OverlapRatio, self.plan.process.overlap_ratio)
        nominal = doc.getObject("Nominal")
        self.assertEqual((nominal.Kind, nominal.Model), ("plane", ""))
        self.assertEqual(nominal.getEnumerationsOfProperty("Kind")[-1], "model")
        scan = doc.getObject("Scan")
        self.assertEqual((scan.Segment, scan.UseCrop, scan.CropMin, list(scan.LeftOut)),
                         ("auto", False, FreeCAD.Vector(), []))
        sim = doc.getObject("Simulation")
        self.assertEqual((sim.Step, list(sim.LinkPlacements)), (0, []))
        sim.Step = 3                                                 # poses the robot (the plan computed first)
        self.assertEqual(sim.Status, "")
        self.assertEqual((sim.Step, len(sim.LinkPlacements)), (3, len(sim.LinkNames)))
        self.assertGreater(len(sim.LinkNames), 6)

    def test_moved_job_folder_finds_its_files(self):
        """Scan, preset file and output folder are stored relative to the document's folder: the
        whole job folder moved elsewhere recomputes to the same plan and writes into its new place."""
        from RemanuWorkbench import RESOURCES
        from RemanuWorkbench.engine.job import JobSpec
        from RemanuWorkbench.gui.objects import build_job

        folder = os.path.join(self.tmp, "job-folder")
        for sub in ("scans", "presets", "out"):
            os.makedirs(os.path.join(folder, sub))
        scan = shutil.copy(self.scan, os.path.join(folder, "scans", "plate.ply"))
        preset = shutil.copy(RESOURCES / "presets" / "paw-a3.json", os.path.join(folder, "presets", "paw.json"))
        doc = FreeCAD.newDocument("RemanuMoved")
        # (the plan's results stand for this job's: the preset file is a copy of the plan's preset)
        build_job(doc, JobSpec(scan=scan, base=self.base, process=preset, out=os.path.join(folder, "out")),
                  plan=self.plan)
        doc.recompute()
        self.assertEqual(doc.getObject("Scan").File, scan)            # absolute until the document has a folder
        path = os.path.join(folder, "out", "job.FCStd")
        doc.saveAs(path)
        stored = [doc.getObject(n).getPropertyByName(p) for n, p in
                  (("Scan", "File"), ("Layers", "Preset"), ("Program", "OutputFolder"))]
        self.assertEqual(stored, [os.path.join("..", "scans", "plate.ply"), os.path.join("..", "presets", "paw.json"),
                                  "."])
        self.assertEqual([o.Name for o in doc.Objects if "Touched" in o.State], [])   # saving changed nothing
        FreeCAD.closeDocument(doc.Name)

        moved = os.path.join(self.tmp, "elsewhere", "renamed-job")
        shutil.move(folder, moved)
        doc = FreeCAD.openDocument(os.path.join(moved, "out", "job.FCStd"))
        self.addCleanup(lambda: FreeCAD.closeDocument(doc.Name))
        self.assertEqual(doc.getObject("Scan").Proxy.path(doc.getObject("Scan")),
                         os.path.join(moved, "scans", "plate.ply"))
        doc.getObject("Scan").touch()
        doc.recompute()
        self.assertEqual([o.Name for o in doc.Objects if "Invalid" in o.State], [])
        self.assertMatchesPlan(doc, self.plan)
        program = doc.getObject("Program")
        self.assertEqual(program.Proxy.write(program), [os.path.join(moved, "out", f"{program.ProgramName}.{x}")
                                                        for x in ("src", "dat")])

        # Save As elsewhere: the names follow (relative to the new folder); a copy leaves them alone.
        other = os.path.join(self.tmp, "elsewhere", "saved-as.FCStd")
        doc.saveCopy(os.path.join(self.tmp, "copy.FCStd"))
        self.assertEqual(doc.getObject("Scan").File, os.path.join("..", "scans", "plate.ply"))
        doc.saveAs(other)
        self.assertEqual(doc.getObject("Scan").File, os.path.join("renamed-job", "scans", "plate.ply"))
        self.assertEqual(doc.getObject("Program").OutputFolder, os.path.join("renamed-job", "out"))
        copy = FreeCAD.openDocument(os.path.join(self.tmp, "copy.FCStd"))
        self.addCleanup(lambda: FreeCAD.closeDocument(copy.Name))
        self.assertEqual(copy.getObject("Scan").File,
                         os.path.relpath(os.path.join(moved, "scans", "plate.ply"), self.tmp))
        self.assertEqual(copy.getObject("Scan").Proxy.signature(copy.getObject("Scan")),
                         doc.getObject("Scan").Proxy.signature(doc.getObject("Scan")))

    def test_old_absolute_path_falls_back_beside_the_document(self):
        doc = self.new_job(plan=self.plan)
        folder = os.path.join(self.tmp, "beside")
        os.makedirs(folder)
        shutil.copy(self.scan, folder)
        doc.saveAs(os.path.join(folder, "beside.FCStd"))
        scan = doc.getObject("Scan")
        scan.File = os.path.join(self.tmp, "gone", "plate.ply")     # as a file of an older version keeps it
        self.assertEqual(scan.Proxy.path(scan), os.path.join(folder, "plate.ply"))

    def test_model_kind_needs_a_model(self):
        doc = self.new_job(plan=self.plan)
        nominal = doc.getObject("Nominal")
        nominal.Kind = "model"
        doc.recompute()
        self.assertIn("no model file is given (property Model)", nominal.Status)

    def test_overbuild_is_shown_not_planned(self):
        import numpy as np

        x, y, a, h = BUMP
        (region,) = self.plan.inspection.overbuild
        sphere = (a * a + h * h) / (2 * h)
        self.assertAlmostEqual(region.volume_mm3, math.pi * h * h * (3 * sphere - h) / 3, delta=5.0)
        doc = self.new_job(plan=self.plan)
        overbuild = doc.getObject("Overbuild")
        self.assertEqual((overbuild.Count, overbuild.Status), (1, ""))
        self.assertAlmostEqual(overbuild.TotalVolume.Value, region.volume_mm3, places=9)
        self.assertAlmostEqual(overbuild.MaxHeight.Value, region.max_depth_mm, places=9)
        self.assertEqual(len(overbuild.Summary), 1)
        solid = overbuild.Shape
        self.assertTrue(solid.isValid())
        self.assertAlmostEqual(solid.Volume / region.volume_mm3, 1.0, delta=0.1)
        box = solid.BoundBox                                 # standing on the nominal (z = 0), round the bump
        self.assertGreater(box.ZMin, -0.1)
        self.assertAlmostEqual(box.ZMax, h, delta=0.15)
        self.assertLess(math.hypot(box.Center.x - x, box.Center.y - y), 1.0)
        # never planned: no weld pass comes near it
        weld = np.array([tuple(c.Placement.Base) for c in doc.getObject("Beads").Path.Commands if c.Name == "G1"])
        self.assertGreater(np.hypot(weld[:, 0] - x, weld[:, 1] - y).min(), a + 5.0)

    def test_crop_box_leaves_one_groove(self):
        """A crop box typed into the Scan that cuts off the pocket (and the bump) leaves one defect,
        the groove, as the engine finds it with the same box."""
        from RemanuWorkbench.engine.job import JobSpec, inspect
        from RemanuWorkbench.gui.objects import build_job

        crop = ((-81.0, -15.0, -10.0), (81.0, 61.0, 10.0))
        doc = self.new_job(plan=self.plan)
        scan, deviation = doc.getObject("Scan"), doc.getObject("Deviation")
        drawn = deviation.Points.CountPoints
        scan.CropMin, scan.CropMax = FreeCAD.Vector(*crop[0]), FreeCAD.Vector(*crop[1])
        scan.UseCrop = True
        doc.recompute()
        defects = doc.getObject("Defects")
        defects.Proxy.sync(defects)            # the solid of the defect no longer found goes (the GUI does it)
        self.assertEqual([o.Name for o in defects.Proxy.solids(defects)], ["Defect1"])
        doc.recompute()
        self.assertEqual([o.Name for o in doc.Objects if "Invalid" in o.State], [])
        expected = inspect(JobSpec(scan=self.scan, crop=crop))
        self.assertEqual(len(expected.defects), 1)
        self.assertEqual(defects.Count, 1)
        self.assertAlmostEqual(defects.TotalVolume.Value, expected.defects[0].volume_mm3, places=6)
        self.assertAlmostEqual(expected.defects[0].volume_mm3, self.plan.inspection.defects[0].volume_mm3,
                               delta=0.05 * self.plan.inspection.defects[0].volume_mm3)   # the groove
        self.assertEqual(doc.getObject("Overbuild").Count, 0)
        self.assertEqual(scan.PointsKept, len(expected.cloud))
        self.assertTrue(any("outside the crop box" in line for line in scan.LeftOut), scan.LeftOut)
        self.assertLess(deviation.Points.CountPoints, drawn)            # the colours are the cropped scan's
        self.assertEqual(len(deviation.Colors), deviation.Points.CountPoints)
        self.assertGreater(deviation.Points.BoundBox.YMin, crop[0][1] - 1e-9)

        # A job's crop box becomes the Scan's.
        other = FreeCAD.newDocument("RemanuCrop")
        self.addCleanup(lambda: FreeCAD.closeDocument(other.Name))
        build_job(other, JobSpec(scan=self.scan, crop=crop, segment="none"))
        scan = other.getObject("Scan")
        self.assertEqual((scan.UseCrop, tuple(scan.CropMin), tuple(scan.CropMax), scan.Segment),
                         (True, crop[0], crop[1], "none"))
        self.assertEqual(scan.Proxy.arguments(scan)["crop"], crop)

    def test_bead_patterns_are_the_planners(self):
        from dataclasses import replace

        from RemanuWorkbench.engine import toolpath
        from RemanuWorkbench.gui.objects import build_job

        doc = self.new_job(plan=self.plan)
        beads = doc.getObject("Beads")
        self.assertEqual(beads.getEnumerationsOfProperty("Pattern"), list(toolpath.PATTERNS))
        self.assertEqual(beads.getEnumerationsOfProperty("Alternate"), list(toolpath.ALTERNATIONS))
        # a file saved when there were fewer choices opens with all of them, its value kept
        beads.Pattern = ["zigzag", "one_way"]
        beads.Pattern = "one_way"
        doc = self.reopen(doc, "fewer-patterns.FCStd")
        beads = doc.getObject("Beads")
        self.assertEqual(beads.getEnumerationsOfProperty("Pattern"), list(toolpath.PATTERNS))
        self.assertEqual(beads.Pattern, "one_way")
        # a job's bead options become the Beads object's
        other = FreeCAD.newDocument("RemanuPatterns")
        self.addCleanup(lambda: FreeCAD.closeDocument(other.Name))
        build_job(other, replace(self.spec, pattern="contour", alternate="offset", raster_angle_deg=30.0))
        beads = other.getObject("Beads")
        self.assertEqual((beads.Pattern, beads.Alternate, beads.AutoAngle), ("contour", "offset", False))
        self.assertAlmostEqual(beads.RasterAngle.Value, 30.0)

    def test_errors_show_on_the_object(self):
        from RemanuWorkbench.gui import importer

        missing = os.path.join(self.tmp, "no-such-scan.ply")
        doc = FreeCAD.newDocument("RemanuBroken")
        self.addCleanup(lambda: FreeCAD.closeDocument(doc.Name))
        scan = importer.insert(missing, doc.Name)
        self.assertIn("Invalid", scan.State)
        self.assertIn("no such file", scan.Status)
        self.assertEqual(scan.InList[0].Proxy.__class__.__name__, "RepairJob")

    def test_import_scan_file(self):
        from RemanuWorkbench.gui import importer

        self.assertIn("RemanuWorkbench.gui.importer", FreeCAD.getImportType("ply"))
        scan = importer.open(self.scan)
        self.addCleanup(lambda: FreeCAD.closeDocument(scan.Document.Name))
        self.assertEqual(scan.PointsRead, self.plan.inspection.points_read)
        self.assertEqual(scan.Points.CountPoints, len(self.plan.inspection.cloud))

    def test_job_file_runs_headless(self):
        from RemanuWorkbench.gui.document import run_job_file

        out = os.path.join(self.tmp, "from-job-file")
        job_file = os.path.join(self.tmp, "job.toml")
        x, y, z, a, b, c = self.base.to_kuka()
        with open(job_file, "w") as fh:
            fh.write(f'scan = "plate.ply"\nbase = "{x},{y},{z},{a},{b},{c}"\nname = "PLATE"\nout = "{out}"\n')
        path = run_job_file(job_file)
        self.assertEqual(str(path), os.path.join(out, "repair.FCStd"))
        for name in ("repair.FCStd", "summary.json", "PLATE.src", "PLATE.dat", "report.html"):
            self.assertTrue(os.path.isfile(os.path.join(out, name)), name)
        summary = json.load(open(os.path.join(out, "summary.json")))
        self.assertEqual(summary["totals"]["beads"], self.plan.totals()["beads"])


def _freeform_parts():
    """tests/freeform_parts.py (the generated free-form parts of the engine's tests), by its path."""
    import importlib.util
    from pathlib import Path

    import RemanuWorkbench

    path = Path(RemanuWorkbench.__file__).resolve().parent.parent / "tests" / "freeform_parts.py"
    spec = importlib.util.spec_from_file_location("remanu_freeform_parts", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class ModelNominalCase(PlanChecks, unittest.TestCase):
    """A mesh of the sound part as the nominal: a dented turbine blade, whose scan wraps round
    its leading edge (no single (u, v) chart: the defect is measured in a local chart of its own),
    planned by the engine, written as a document (``remanu plan --nominal blade.stl``), moved and
    recomputed."""

    @classmethod
    def setUpClass(cls):
        from RemanuWorkbench.gui.document import write_repair_document
        from RemanuWorkbench.engine.cloud import write_ply
        from RemanuWorkbench.engine.job import JobSpec, plan

        parts = _freeform_parts()
        cls.tmp = tempfile.mkdtemp(prefix="remanu-fc-model-")
        cls.folder = os.path.join(cls.tmp, "blade-job")
        os.makedirs(cls.folder)
        blade = parts.turbine_blade()
        model = os.path.join(cls.folder, "blade.stl")
        blade.export(model)
        scan, *_ = parts.dented_scan(blade, [20.0, -10.0, 60.0],
                                     eyes=[[-40.0, -250.0, 60.0], [-220.0, -90.0, 70.0], [60, 240, 150]])
        write_ply(os.path.join(cls.folder, "blade_scan.ply"), scan)
        out = os.path.join(cls.folder, "out")
        cls.plan = plan(JobSpec(scan=os.path.join(cls.folder, "blade_scan.ply"), nominal=model, out=out))
        write_repair_document(cls.plan, os.path.join(out, "repair.FCStd"))

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def test_model_nominal_document_moves_and_recomputes(self):
        import numpy as np

        ins = self.plan.inspection
        self.assertTrue(ins.nominal.atlas)                  # the case this covers: a chart per defect
        self.assertEqual(len(ins.defects), 1)
        self.assertAlmostEqual(ins.defects[0].volume_mm3, 38.6, delta=1.0)
        moved = os.path.join(self.tmp, "archive", "blade-job")
        shutil.move(self.folder, moved)
        doc = FreeCAD.openDocument(os.path.join(moved, "out", "repair.FCStd"))
        self.addCleanup(lambda: FreeCAD.closeDocument(doc.Name))
        nominal = doc.getObject("Nominal")
        self.assertEqual((nominal.Kind, nominal.Model), ("model", os.path.join("..", "blade.stl")))
        self.assertEqual(doc.getObject("Scan").File, os.path.join("..", "blade_scan.ply"))
        doc.getObject("Scan").touch()
        doc.recompute()
        self.assertEqual({o.Name: o.Status for o in doc.Objects if "Invalid" in o.State}, {})
        self.assertEqual({o.Name for o in doc.Objects if getattr(o.Proxy, "computations", 0)},
                         {"Scan", "Nominal", "Deviation", "Surface", "Defects", "Defect1", "Overbuild", "Layers",
                          "Beads", "Simulation", "Program"})
        self.assertMatchesPlan(doc, self.plan)
        self.assertAlmostEqual(nominal.Rms.Value, ins.nominal.rms_mm, places=9)
        self.assertGreater(len(nominal.Shape.Edges), 100)          # the mesh drawn as sections
        deviation = doc.getObject("Deviation")
        self.assertEqual(len(deviation.Colors), deviation.Points.CountPoints)
        self.assertAlmostEqual(deviation.MinDeviation.Value, float(np.nanmin(ins.deviation.deviation)), places=9)
        outline = doc.getObject("Defects").Shape
        self.assertEqual(len(outline.Wires), 1)
        self.assertTrue(outline.Wires[0].isClosed())
        # the outline lies on the blade round the defect
        self.assertLess(outline.BoundBox.Center.distanceToPoint(FreeCAD.Vector(*ins.defects[0].centroid)), 10.0)
        self.assertGreater(doc.getObject("Layers").Path.Size, 0)


class RescanCase(unittest.TestCase):
    """The closed loop in the document (Remanu: Re-scan): the demo job (the paper's plate, tooling
    balls, calibrated cell) as objects, two of its layers welded by the sample's true process
    (a bead 10 % narrower and 20 % taller than the planner's model, tests/test_replan.py), the
    part scanned again in another pose; the AsBuilt registers that scan, measures what was laid
    and the job's Layers, Beads, Simulation and Program plan the rest."""

    @classmethod
    def setUpClass(cls):
        from RemanuWorkbench.engine import beads, cloud, job, sample

        cls.tmp = tempfile.mkdtemp(prefix="remanu-fc-rescan-")
        cls.case = sample.make_sample(n_points=300_000, with_cell=True)
        cls.scan = os.path.join(cls.tmp, "sample_scan.ply")
        cloud.write_ply(cls.scan, cls.case.points)
        calibration = job.calibrate_sample_cell(cls.case)
        cls.spec = job.JobSpec(scan=cls.scan, tool=calibration["tool_frame"], base=calibration["base_frame"],
                               out=os.path.join(cls.tmp, "out"), marker_diameter_mm=cls.case.cell.ball_diameter_mm)
        cls.plan = job.plan(cls.spec)
        model = beads.process_bead(cls.plan.process)
        cls.true_process = sample.TrueProcess(width_mm=0.9 * model.width_mm, height_mm=1.2 * model.height_mm,
                                              kind="parabola", drift=0.03)

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def new_job(self):
        from RemanuWorkbench.gui.objects import build_job

        doc = FreeCAD.newDocument("RemanuRescan")
        name = doc.Name
        self.addCleanup(lambda: FreeCAD.closeDocument(name) if name in FreeCAD.listDocuments() else None)
        job = build_job(doc, self.spec, plan=self.plan)
        doc.recompute()
        self.assertEqual({o.Name: o.Status for o in doc.Objects if "Invalid" in o.State}, {})
        return doc, job

    def as_built_scan(self, name, levels=2, balls=True):
        """The plate after the first ``levels`` layers of the plan (the documents' plan: they are
        built from it), welded by the true process, scanned from another pose (with the cell's
        tooling balls unless ``balls`` is False)."""
        from RemanuWorkbench.engine import cloud, sample

        tracks = sample.plan_tracks(self.plan, levels=range(levels))
        field = sample.PlateField.of(self.case.grooves, (-115.0, -70.0), (100.0, 60.0))
        sample.lay_tracks(field, tracks, self.case.plate_in_scanner, self.true_process)
        view = sample.scanner_at([-80.0, 120.0, 420.0], roll_deg=40.0)
        path = os.path.join(self.tmp, name)
        cloud.write_ply(path, sample.scan_as_built(field, view, balls=self.case.cell.ball_centres_plate
                                                   if balls else None))
        return path

    def test_rescan_plans_the_rest_and_removing_it_the_whole(self):
        from RemanuWorkbench.gui.objects import add_as_built

        doc, job = self.new_job()
        layers, beads = doc.getObject("Layers"), doc.getObject("Beads")
        simulation, program = doc.getObject("Simulation"), doc.getObject("Program")
        full = (layers.LayerCount, beads.BeadCount)
        self.assertEqual(full, (self.plan.totals()["layers"], self.plan.totals()["beads"]))
        scan = self.as_built_scan("as_built.ply")

        as_built = add_as_built(job, scan)
        self.assertEqual((layers.AsBuilt, beads.AsBuilt), (as_built, as_built))
        self.assertIn(as_built, job.Group)
        folder = as_built.JobFolder
        self.assertRegex(os.path.basename(folder), r"^as-planned-\d+$")      # in the job's output folder
        self.assertEqual(os.path.dirname(folder), str(self.spec.out))
        self.assertEqual(sorted(os.listdir(folder)), ["deviation.npz", "process.json", "summary.json", "surface.ply"])
        doc.recompute()
        self.assertEqual({o.Name: o.Status for o in doc.Objects if "Invalid" in o.State}, {})
        self.assertEqual(as_built.Status, "")
        self.assertLess(as_built.RegistrationRms.Value, 0.1)
        self.assertIn("markers", as_built.Registration)
        self.assertEqual(as_built.LayersDone, 2)
        # The bead measured is the true process's: narrower and taller than the model's.
        self.assertLess(as_built.MeasuredBeadWidth.Value, 0.96 * as_built.ModelBeadWidth.Value)
        self.assertGreater(as_built.MeasuredBeadHeight.Value, 1.08 * as_built.ModelBeadHeight.Value)
        self.assertEqual(sorted(as_built.DefectIds), sorted(d.id for d in self.plan.inspection.defects))
        for measured, predicted in zip(as_built.MeasuredHeights, as_built.PredictedHeights):
            self.assertGreater(predicted, 1.0)          # two planned layers, about 0.85 mm each
            self.assertLess(abs(measured - predicted), 0.4)
        self.assertEqual(len(as_built.Progress), len(as_built.DefectIds))
        self.assertIn("2 of", as_built.Progress[0])
        self.assertEqual(as_built.Points.CountPoints, len(as_built.Colors))

        # The rest: fewer layers and beads, the engine's re-plan, checked on the robot and posted.
        rest = as_built.Proxy.result(as_built).plan
        self.assertLess(layers.LayerCount, full[0])
        self.assertLess(beads.BeadCount, full[1])
        self.assertEqual((layers.LayerCount, beads.BeadCount), (rest.totals()["layers"], rest.totals()["beads"]))
        self.assertAlmostEqual(as_built.RemainingVolume.Value, rest.totals()["defect_volume_mm3"], places=0)
        self.assertTrue(simulation.Safe, list(simulation.Problems))
        self.assertTrue(simulation.Reachable and simulation.CollisionFree)
        self.assertTrue(program.Safe)
        self.assertEqual(program.Files, [f"{program.ProgramName}.src", f"{program.ProgramName}.dat"])
        self.assertEqual(simulation.Passes, len(rest.program.passes))

        # Saved, the scan and the frozen plan are named relative to the document's folder.
        doc.saveAs(os.path.join(self.tmp, "rescan.FCStd"))
        self.assertEqual(as_built.JobFolder, os.path.join("out", os.path.basename(folder)))
        self.assertEqual(as_built.File, "as_built.ply")

        # Removed: the job plans the whole defect again.
        doc.removeObject(as_built.Name)
        self.assertIsNone(layers.AsBuilt)
        doc.recompute()
        self.assertEqual({o.Name: o.Status for o in doc.Objects if "Invalid" in o.State}, {})
        self.assertEqual((layers.LayerCount, beads.BeadCount), full)
        self.assertTrue(program.Safe)

    def test_bad_rescan_is_invalid_with_one_line(self):
        from RemanuWorkbench.engine.errors import RemanuError
        from RemanuWorkbench.gui.objects import add_as_built

        doc, job = self.new_job()
        missing = os.path.join(self.tmp, "no-such-scan.ply")
        as_built = add_as_built(job, missing)
        doc.recompute()
        self.assertIn("Invalid", as_built.State)
        self.assertIn("no-such-scan.ply", as_built.Status)
        self.assertEqual(len(as_built.Status.splitlines()), 1)
        # Nothing downstream is recomputed (FreeCAD skips the dependents of a failed object), and
        # the Program of the whole defect it still shows cannot be written or posted.
        for name in ("Layers", "Beads"):
            self.assertTrue({"Invalid", "Touched"} & set(doc.getObject(name).State), name)
        program = doc.getObject("Program")
        with self.assertRaises(RemanuError):
            program.Proxy.write(program)
        with self.assertRaises(RemanuError):
            program.Proxy.robot_program(program)
        # A scan without the tooling balls cannot be registered safely: said as such.
        as_built.File = self.as_built_scan("no_balls.ply", balls=False)
        doc.recompute()
        self.assertIn("Invalid", as_built.State)
        self.assertIn("tooling balls", as_built.Status)
        self.assertIn("no_balls.ply", as_built.Status)
        self.assertEqual(len(as_built.Status.splitlines()), 1)
        # A second re-scan while one plans the rest is refused (change the first one's file instead).
        with self.assertRaises(RemanuError) as raised:
            add_as_built(job, missing)
        self.assertIn("already", str(raised.exception))
        doc.removeObject(as_built.Name)
        doc.recompute()
        self.assertEqual({o.Name: o.Status for o in doc.Objects if "Invalid" in o.State}, {})


class DrawnPointsCase(unittest.TestCase):
    """The scan's points and their deviation colours as the document draws them (cad.shapes)."""

    def test_deviation_colours_are_the_colours_meant_and_points_are_drawn_once(self):
        """Packed integers (cad.shapes.deviation_colors) read back from a colour list as the RGB
        the colour scale gives (to 8 bits): blue at the limit below, grey within the band, red at
        the limit above, half way between grey and blue half way down. The same points give a
        copy of one kernel (its points are theirs), other points another kernel."""
        import numpy as np

        from RemanuWorkbench.cad import shapes

        doc = FreeCAD.newDocument("Colours")
        self.addCleanup(lambda: FreeCAD.closeDocument(doc.Name))
        holder = doc.addObject("App::FeaturePython", "Holder")
        holder.addProperty("App::PropertyColorList", "Colors")
        holder.Colors = shapes.deviation_colors(np.array([-2.0, -1.0, 0.05, 2.0]), 2.0, 0.1)
        grey, blue, red = np.array([0.82, 0.84, 0.86]), np.array([0.05, 0.2, 0.95]), np.array([0.9, 0.15, 0.1])
        expected = [blue, (grey + blue) / 2, grey, red]
        for got, want in zip(holder.Colors, expected):
            np.testing.assert_allclose(got[:3], want, atol=0.5 / 255 + 1e-6)
        points = np.random.default_rng(0).normal(size=(1000, 3))
        first, again = shapes.point_kernel(points), shapes.point_kernel(points.copy())
        self.assertIsNot(first, again)
        self.assertEqual([tuple(p) for p in again.Points], [tuple(p) for p in first.Points])
        np.testing.assert_allclose(np.array([tuple(p) for p in first.Points]), points)
        other = shapes.point_kernel(points[:-1])
        self.assertEqual(other.CountPoints, 999)

    def test_a_mesh_is_drawn_with_its_own_points_and_facets(self):
        """cad.shapes.mesh_kernel (read through a PLY file) of a sphere far from the origin with a
        point no facet uses among its points: the points the facets use, in their order, at single
        precision (what Mesh keeps), and every facet over the same three of them; the area is the
        mesh's. A mesh of no facet gives an empty kernel."""
        import numpy as np
        import trimesh

        from RemanuWorkbench.cad import shapes

        sphere = trimesh.creation.icosphere(subdivisions=3, radius=12.5)
        vertices = np.insert(sphere.vertices + [100.123456789, -50.5, 300.0], 5, [7.0, 8.0, 9.0], axis=0)
        faces = np.where(sphere.faces >= 5, sphere.faces + 1, sphere.faces)
        kernel = shapes.mesh_kernel(trimesh.Trimesh(vertices, faces, process=False))
        used = np.delete(vertices, 5, axis=0)
        drawn = np.array([(p.x, p.y, p.z) for p in kernel.Points])
        np.testing.assert_array_equal(drawn, used.astype(np.float32).astype(float))
        corners = np.array([f.PointIndices for f in kernel.Facets])
        np.testing.assert_array_equal(corners, np.where(faces > 5, faces - 1, faces))
        self.assertAlmostEqual(kernel.Area / sphere.area, 1.0, delta=1e-5)      # summed in single precision
        empty = shapes.mesh_kernel(trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), int), process=False))
        self.assertEqual((empty.CountPoints, empty.CountFacets), (0, 0))


class DefectShapeCase(unittest.TestCase):
    """Defect solids (cad.shapes.defect_shape) of exactly known deviation maps, on a plane and all
    round a shaft, and the thinning of a scanned surface (cad.shapes.thin_out)."""

    @staticmethod
    def grid(depth, nominal=None, closed=False, cell=1.0):
        """The solid grid of the one defect of the depth field (ny, nx) mm (no rim)."""
        import numpy as np

        from RemanuWorkbench.engine import defect
        from RemanuWorkbench.engine.frames import Frame
        from RemanuWorkbench.engine.nominal import PlaneNominal

        nominal = nominal or PlaneNominal(Frame.identity(), 0.0, 1.0)
        deviation = -np.asarray(depth, float)
        dmap = defect.DeviationMap(nominal.part_frame, 0.0, 0.0, cell, deviation, np.full(deviation.shape, 10),
                                   deviation.copy(), nominal, deviation.shape[1] * cell if closed else None)
        (found,) = defect.find_defects(dmap, rim_mm=0.0)
        return defect.solid_grid(dmap, found)

    def test_flat_pocket_with_an_island_is_ten_planar_faces(self):
        import numpy as np
        import Part

        from RemanuWorkbench.cad import shapes

        depth = np.zeros((60, 60))
        depth[20:40, 20:40] = 1.5
        depth[27:33, 27:33] = 0.0                   # an island left standing in the pocket
        solid = shapes.defect_shape(self.grid(depth))
        self.assertTrue(solid.isValid())
        self.assertEqual(len(solid.Solids), 1)
        self.assertTrue(all(isinstance(f.Surface, Part.Plane) for f in solid.Faces))
        self.assertEqual(len(solid.Faces), 10)     # nominal and floor (each with a hole), 4 + 4 walls
        self.assertEqual(sorted(len(f.Wires) for f in solid.Faces), [1] * 8 + [2, 2])
        self.assertAlmostEqual(solid.Volume, (400 - 36) * 1.5, places=9)

    def test_band_all_round_a_shaft_is_one_closed_ring(self):
        import math

        import numpy as np

        from RemanuWorkbench.cad import shapes
        from RemanuWorkbench.engine.frames import Frame
        from RemanuWorkbench.engine.nominal import CylinderNominal

        radius, nx = 20.0, 126
        depth = np.zeros((40, nx))
        depth[10:30, :] = 1.2
        depth[15:20, 40:50] = 2.0                    # a deeper pit in the band
        cell = 2 * math.pi * radius / nx
        grid = self.grid(depth, CylinderNominal(Frame.identity(), radius, 0.0, 1, 0.0, 1.0), closed=True, cell=cell)
        self.assertTrue(grid.ring)
        solid, mesh = shapes.defect_shape(grid), grid.mesh()
        self.assertTrue(solid.isValid())
        self.assertEqual(len(solid.Solids), 1)
        self.assertEqual(len(solid.Shells[0].Faces), len(solid.Faces))
        # both the shaft's side and the floor thinned: within the tolerance times their areas
        sheets_mm2 = 2 * grid.cell.sum() * cell * cell
        self.assertLess(abs(solid.Volume - mesh.volume), shapes.SURFACE_TOLERANCE_MM * sheets_mm2)
        self.assertAlmostEqual(solid.Volume / mesh.volume, 1.0, delta=1e-3)
        self.assertLess(len(solid.Faces), len(mesh.faces) / 2)
        # the side walls round the shaft are planar (z = const), half a turn each
        self.assertEqual(sum(len(f.Edges) > 3 for f in solid.Faces), 4)

    def test_thinned_surface_keeps_every_point_within_the_tolerance(self):
        import numpy as np

        from RemanuWorkbench.cad import shapes

        rng = np.random.default_rng(3)
        ny, nx = 30, 40
        rows, cols = np.divmod(np.arange((ny + 1) * (nx + 1)), nx + 1)
        uv = np.column_stack([cols, rows]).astype(float)
        floor = -2.0 - 0.002 * (cols - 20.0) ** 2 + rng.normal(0.0, 0.004, len(cols))   # a groove, scanned
        points = np.column_stack([uv, floor])
        index = np.arange(len(uv)).reshape(ny + 1, nx + 1)
        a, b, c, d = index[:-1, :-1].ravel(), index[:-1, 1:].ravel(), index[1:, 1:].ravel(), index[1:, :-1].ravel()
        triangles = np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
        border = (rows == 0) | (rows == ny) | (cols == 0) | (cols == nx)
        corner = np.isin(rows, (0, ny)) & np.isin(cols, (0, nx))
        thin = shapes.thin_out(uv, points, triangles, corner, 0.01, slides=border & ~corner)
        self.assertLess(len(thin), len(triangles) / 3)
        corners = uv[thin]
        area = 0.5 * ((corners[:, 1, 0] - corners[:, 0, 0]) * (corners[:, 2, 1] - corners[:, 0, 1])
                      - (corners[:, 1, 1] - corners[:, 0, 1]) * (corners[:, 2, 0] - corners[:, 0, 0]))
        self.assertTrue((area > 0).all())                          # none folded over
        self.assertAlmostEqual(area.sum(), nx * ny, places=9)       # the same area
        # every point of the surface, in the triangle that holds it: within 0.01 mm of it
        p = uv[:, None, :]
        e0, e1, e2 = (corners[None, :, k] for k in range(3))
        def cross(o, s, t):
            return (s[..., 0] - o[..., 0]) * (t[..., 1] - o[..., 1]) - (s[..., 1] - o[..., 1]) * (t[..., 0] - o[..., 0])

        w0, w1 = cross(p, e1, e2) / (2 * area), cross(e0, p, e2) / (2 * area)
        w2 = 1.0 - w0 - w1
        holds = (w0 > -1e-9) & (w1 > -1e-9) & (w2 > -1e-9)
        self.assertTrue(holds.any(axis=1).all())
        k = holds.argmax(axis=1)
        n = np.arange(len(uv))
        fit = (w0[n, k, None] * points[thin[k, 0]] + w1[n, k, None] * points[thin[k, 1]]
               + w2[n, k, None] * points[thin[k, 2]])
        self.assertLessEqual(np.linalg.norm(fit - points, axis=1).max(), 0.01)


class RobotDrawingCase(unittest.TestCase):
    """The robot as the Simulation draws it (cad.shapes.robot_meshes), for every bundled robot."""

    def test_every_bundled_robot_is_drawn_to_size_with_its_torch(self):
        import numpy as np

        from RemanuWorkbench.cad import shapes
        from RemanuWorkbench.engine.robot.model import bundled_robots, load_robot

        for name in bundled_robots():
            model = load_robot(name)
            bodies = shapes.robot_meshes(model, model.default_tool)
            self.assertEqual([(body, link) for body, link, _ in bodies],
                             [(s.link, model.link_names.index(s.link)) for s in model.link_shapes]
                             + [("torch", len(model.link_names) - 1)], name)
            for shape, (_, _, mesh) in zip(model.link_shapes, bodies):
                self.assertGreater(mesh.CountFacets, 100, name)
                if shape.kind in ("sphere", "capsule"):     # in the solid's own frame: 2r across, length + 2r long
                    own = mesh.copy()
                    own.transform(shapes.placement(shape.origin.inverse().matrix).toMatrix())
                    r, length = shape.size_mm[0], shape.size_mm[1] if shape.kind == "capsule" else 0.0
                    box = own.BoundBox
                    np.testing.assert_allclose([box.XLength, box.YLength, box.ZLength], [2 * r, 2 * r, length + 2 * r],
                                               rtol=0.02, err_msg=f"{name} {shape.link}")
            torch = np.array([tuple(p) for p in bodies[-1][2].Topology[0]])
            tcp = model.default_tool.translation
            self.assertLess(np.linalg.norm(torch - tcp, axis=1).min(), model.torch.nozzle_radius_mm + 1.0, name)


class TranslationCase(unittest.TestCase):
    """What the workbench shows is translatable: every property help and every message goes
    through QT_TRANSLATE_NOOP / translate with literal strings, all found in
    resources/translations/Remanu.ts (regenerate it with pylupdate5, see its README)."""

    @classmethod
    def setUpClass(cls):
        import xml.etree.ElementTree as ET

        from RemanuWorkbench import RESOURCES

        root = ET.parse(RESOURCES / "translations" / "Remanu.ts").getroot()
        cls.catalogue = {(context.findtext("name"), message.findtext("source"))
                         for context in root.iter("context") for message in context.iter("message")}

    def test_property_help_is_in_the_catalogue(self):
        from RemanuWorkbench.gui.base import STATUS
        from RemanuWorkbench.gui.objects import STAGES

        docs = {STATUS.doc} | {p.doc for cls in STAGES for p in cls.PROPERTIES + cls.INPUTS}
        self.assertEqual(sorted(d for d in docs if ("App::Property", d) not in self.catalogue), [])

    def test_every_translated_string_is_literal_and_in_the_catalogue(self):
        import ast
        from pathlib import Path

        import RemanuWorkbench

        root = Path(RemanuWorkbench.__file__).resolve().parent.parent
        problems, calls = [], 0
        for path in [root / "InitGui.py", *sorted((root / "RemanuWorkbench" / "gui").glob("*.py"))]:
            for node in ast.walk(ast.parse(path.read_text())):
                name = getattr(node, "func", None)
                name = getattr(name, "id", None) or getattr(name, "attr", None)
                if not isinstance(node, ast.Call) or name not in ("translate", "QT_TRANSLATE_NOOP"):
                    continue
                calls += 1
                where = f"{path.name}:{node.lineno}"
                args = [a.value if isinstance(a, ast.Constant) and isinstance(a.value, str) else None
                        for a in node.args]
                if len(args) != 2 or None in args:
                    problems.append(f"{where}: {name} needs a literal context and text")
                elif tuple(args) not in self.catalogue:
                    problems.append(f"{where}: {args[1]!r} is not in Remanu.ts")
        self.assertGreater(calls, 150)
        self.assertEqual(problems, [])
