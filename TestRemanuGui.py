"""Remanu GUI test: the real FreeCAD under Xvfb (tests/test_gui.py runs it; registered in InitGui.py).

    xvfb-run -a freecad -u <user.cfg> -t TestRemanuGui

Activates the workbench and runs the demo job (the paper's plate, fewer scan points) through the
commands and task panels, driven from here as a user would fill them: import the scan, fit the
nominal, map the deviation, detect defects with a live preview, layers and beads with the
predicted flatness, TCP calibration from pasted poses, frame calibration from marker files (one
wrong marker), simulation, the robot animated along it, and the KRL post. Saves, reopens, and
writes screenshots to docs/images/ (or $REMANU_SCREENSHOTS).
"""
import os
import shutil
import tempfile
import time
import unittest

import FreeCAD
import FreeCADGui as Gui

SCAN_POINTS = 300_000


def settle(rounds=5):
    from PySide import QtGui

    for _ in range(rounds):
        QtGui.QApplication.processEvents()
        Gui.updateGui()


def screenshot_folder():
    import RemanuWorkbench

    folder = os.environ.get("REMANU_SCREENSHOTS") or str(RemanuWorkbench.RESOURCES.parent / "docs" / "images")
    os.makedirs(folder, exist_ok=True)
    return folder


def tcp_poses(tool, tip, noise_mm, rng):
    """Flange poses (KUKA x, y, z, a, b, c) whose TCP ``tool`` touches ``tip`` (robot base), torch
    tilted 25-35 deg in different directions, and the plane pose (torch perpendicular to base XY)."""
    import numpy as np
    from scipy.spatial.transform import Rotation

    from RemanuWorkbench.engine.frames import Frame

    down = np.diag([1.0, -1.0, -1.0])            # tool Z pointing down
    rows = []
    for k, (tilt_x, tilt_y, spin) in enumerate([(30, 0, 0), (-25, 10, 40), (0, 30, 90), (15, -30, 150),
                                                 (-30, -20, 220), (20, 25, 300)]):
        tool_in_base = Rotation.from_euler("zxy", [spin, tilt_x, tilt_y], degrees=True).as_matrix() @ down
        flange = tool_in_base @ tool.rotation.T
        position = tip - flange @ tool.translation + rng.normal(0, noise_mm, 3)
        rows.append(Frame.from_rt(flange, position).to_kuka())
    plane = Frame.from_rt(down @ tool.rotation.T, tip + np.array([0, 0, 40.0]) - down @ tool.rotation.T @ tool.translation)
    return rows, plane.to_kuka()


class RemanuGuiCase(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        import numpy as np

        from RemanuWorkbench.engine import cloud, sample

        cls.tmp = tempfile.mkdtemp(prefix="remanu-gui-")
        cls.case = sample.make_sample(n_points=SCAN_POINTS)
        cls.scan = os.path.join(cls.tmp, "sample_scan.ply")
        cloud.write_ply(cls.scan, cls.case.points)
        rng = np.random.default_rng(7)
        # Markers on the plate's top face, measured by the scanner and touched by the robot; M6 is
        # touched 2.5 mm off (the panel must single it out).
        plate = np.array([[-140, -90, 0], [140, -90, 0], [140, 90, 0], [-140, 90, 0], [0, 95, 0], [10, -95, 0]], float)
        scanner = cls.case.plate_in_scanner.apply(plate) + rng.normal(0, 0.02, plate.shape)
        robot = cls.case.plate_in_base.apply(plate) + rng.normal(0, 0.02, plate.shape)
        robot[5] += [2.5, 0.0, 0.0]
        for name, points in (("scanner", scanner), ("robot", robot)):
            with open(os.path.join(cls.tmp, f"{name}_markers.csv"), "w") as fh:
                fh.write("id,x,y,z\n" + "".join(f"M{i + 1},{x:.4f},{y:.4f},{z:.4f}\n" for i, (x, y, z) in enumerate(points)))
        from RemanuWorkbench.engine.robot.model import load_robot

        cls.tool = load_robot("kr5_arc").default_tool
        cls.poses, cls.plane_pose = tcp_poses(cls.tool, np.array([850.0, 150.0, 320.0]), 0.02, rng)
        cls.images = screenshot_folder()
        Gui.activateWorkbench("RemanuWorkbench")
        settle()

    @classmethod
    def tearDownClass(cls):
        for doc in list(FreeCAD.listDocuments().values()):
            FreeCAD.closeDocument(doc.Name)
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def show_only(self, visible, tilt_deg=35.0, zoom=1.0, orientation=None):
        """Only ``visible`` shown, looking at the plate from above, tilted by ``tilt_deg`` (or with
        the camera at ``orientation``)."""
        import numpy as np
        from scipy.spatial.transform import Rotation

        doc = FreeCAD.ActiveDocument
        for obj in doc.Objects:
            if obj.ViewObject is not None:
                obj.ViewObject.Visibility = obj.Name in visible
        if orientation is None:
            nominal = doc.getObject("Nominal")
            frame = nominal.Proxy.result(nominal).nominal.part_frame
            r = frame.rotation @ Rotation.from_euler("x", tilt_deg, degrees=True).as_matrix()
            orientation = FreeCAD.Rotation(FreeCAD.Matrix(*np.r_[r[0], 0, r[1], 0, r[2], 0, 0, 0, 0, 1]))
        view3d = Gui.ActiveDocument.ActiveView
        view3d.setCameraOrientation(orientation)
        settle()
        view3d.fitAll()
        camera = view3d.getCameraNode()
        if hasattr(camera, "height"):
            camera.height.setValue(camera.height.getValue() / zoom)
        settle()
        return view3d

    def save_view(self, name, visible, tilt_deg=35.0, zoom=1.0, orientation=None):
        view3d = self.show_only(visible, tilt_deg, zoom, orientation)
        path = os.path.join(self.images, name)
        view3d.saveImage(path, 1200, 800, "White")
        self.assertGreater(os.path.getsize(path), 10000)
        return path

    def test_demo_job_through_commands_and_panels(self):
        from PySide import QtCore, QtGui

        from RemanuWorkbench.gui import panels

        self.assertEqual(Gui.activeWorkbench().name(), "RemanuWorkbench")
        doc = FreeCAD.newDocument("Demo")
        settle()

        # New job: the scan only; the stages follow with the toolbar.
        Gui.runCommand("Remanu_Job")
        panel = panels.active()
        self.assertIsInstance(panel, panels.JobPanel)
        panel.w("scanFile").setText(self.scan)
        panel.w("planAll").setChecked(False)
        panel.w("outputFolder").setText(self.tmp)
        self.assertTrue(panel.accept())
        job = next(o for o in doc.Objects if o.Name.startswith("RepairJob"))
        self.assertEqual(doc.getObject("Scan").PointsRead, len(self.case.points))

        for command in ("Remanu_Nominal", "Remanu_Deviation"):
            Gui.runCommand(command)
            settle()
        deviation = doc.getObject("Deviation")
        self.assertEqual(deviation.ViewObject.DisplayMode, "Color")
        self.save_view("deviation.png", {"Deviation"}, zoom=1.6)

        # Defects: the live preview follows the threshold.
        Gui.runCommand("Remanu_Defects")
        panel = panels.active()
        self.assertIsInstance(panel, panels.DefectsPanel)
        self.assertEqual(panel.w("defects").rowCount(), 2)
        panel.w("threshold").setValue(6.0)          # deeper than both grooves: none left
        panel.preview()
        self.assertEqual(panel.w("defects").rowCount(), 0)
        panel.w("threshold").setValue(0.2)
        panel.preview()
        self.assertEqual(panel.w("defects").rowCount(), 2)
        self.assertTrue(panel.accept())
        self.assertEqual(sorted(o.Name for o in doc.Objects if o.Name.startswith("Defect") and o.Name != "Defects"),
                         ["Defect1", "Defect2"])

        # Layers and beads: predicted flatness before OK.
        Gui.runCommand("Remanu_Layers")
        panel = panels.active()
        self.assertIsInstance(panel, panels.LayersPanel)
        from RemanuWorkbench.engine import toolpath

        for widget, choices in (("pattern", toolpath.PATTERNS), ("alternate", toolpath.ALTERNATIONS)):
            combo = panel.w(widget)
            self.assertEqual([combo.itemText(i) for i in range(combo.count())], list(choices))
        # the raster direction: along each defect's long axis, or a typed angle (enabled only then)
        self.assertTrue(panel.w("autoAngle").isChecked())
        self.assertFalse(panel.w("rasterAngle").isEnabled())
        panel.w("autoAngle").setChecked(False)
        self.assertTrue(panel.w("rasterAngle").isEnabled())
        panel.w("rasterAngle").setValue(90.0)
        panel.w("layerHeight").setValue(1.0)
        panel.predict()
        self.assertIn("predicted flatness", panel.w("prediction").text())
        beads = doc.getObject("Beads")
        self.assertEqual((beads.AutoAngle, beads.RasterAngle.Value), (False, 90.0))
        across = beads.BeadCount                   # the grooves' short way: more, shorter passes
        panel.w("autoAngle").setChecked(True)
        panel.w("layerHeight").setValue(0.9)
        self.assertTrue(panel.accept())
        self.assertTrue(beads.AutoAngle)
        self.assertGreater(beads.BeadCount, 10)
        self.assertGreater(across, beads.BeadCount)

        # TCP: poses pasted, residuals shown as they come, the TCP found, a Tool made.
        Gui.runCommand("Remanu_CalibrateTcp")
        panel = panels.active()
        self.assertIsInstance(panel, panels.TcpPanel)
        panel.paste("x\ty\tz\ta\tb\tc\n" + "\n".join("\t".join(f"{v:.4f}" for v in row) for row in self.poses))
        panel.w("planePose").setText(", ".join(f"{v:.4f}" for v in self.plane_pose))
        residuals = [panel.w("poses").item(r, 6).text() for r in range(panel.w("poses").rowCount())]
        self.assertTrue(all(residuals), residuals)
        self.assertIn("TCP X 350.0", panel.w("result").text())
        window = Gui.getMainWindow()
        dock = panel.form                               # the dock showing the task panel: the Combo View
        while dock is not None and not isinstance(dock, QtGui.QDockWidget):     # in 0.20, its own in 1.x
            dock = dock.parentWidget()
        self.assertIsNotNone(dock, "the task panel is in no dock")
        window.resizeDocks([dock], [640], QtCore.Qt.Orientation.Horizontal)
        panel.w("poses").resizeColumnsToContents()
        settle()
        dock.grab().save(os.path.join(self.images, "tcp_panel.png"))
        self.assertTrue(panel.accept())
        tool = doc.getObject("Tool")
        self.assertAlmostEqual(tool.X.Value, 350.0, delta=0.1)
        self.assertAlmostEqual(tool.B.Value, 90.0, delta=0.05)

        # Frame: markers from the scanner's and the robot's files; the wrong one is singled out.
        Gui.runCommand("Remanu_CalibrateFrame")
        panel = panels.active()
        self.assertIsInstance(panel, panels.FramePanel)
        panel.read_csv(os.path.join(self.tmp, "scanner_markers.csv"), robot=False)
        panel.read_csv(os.path.join(self.tmp, "robot_markers.csv"), robot=True)
        self.assertIn("left out as wrong: M6", panel.w("result").text())
        self.assertIn("expected error at defect 1", panel.w("result").text())
        self.assertEqual(panel.w("markers").item(5, 0).background().color().name(), panels.OUTLIER.name())
        self.assertTrue(panel.accept())
        base = doc.getObject("Base")
        self.assertEqual(list(base.Outliers), ["M6"])
        self.assertTrue(self.case.scanner_to_base.is_close(base.Proxy.result(base)[0], tol_mm=0.2, tol_deg=0.05))

        # Simulation (linked to the Tool and the Base made above) and the post.
        Gui.runCommand("Remanu_Simulate")
        simulation = doc.getObject("Simulation")
        self.assertEqual((simulation.Tool, simulation.Base), (tool, base))
        self.assertTrue(simulation.Safe, list(simulation.Problems))
        Gui.runCommand("Remanu_Post")
        panel = panels.active()
        self.assertIsInstance(panel, panels.PostPanel)
        panel.w("programName").setText("PLATE")
        panel.w("outputFolder").setText(self.tmp)
        panel.preview()
        self.assertTrue(panel.w("source").toPlainText().startswith("&ACCESS"))
        self.assertTrue(panel.accept())
        for name in ("PLATE.src", "PLATE.dat"):
            self.assertTrue(os.path.isfile(os.path.join(self.tmp, name)), name)
        self.assertIsNone(panels.active())
        self.assertEqual([o.Name for o in doc.Objects if "Invalid" in o.State], [])

        self.check_cam_post(doc)
        self.check_rescan_cancelled(doc)
        self.check_finish_milling(doc)

        self.save_view("beads.png", {"Beads", "Defect1", "Defect2"}, tilt_deg=25.0, zoom=1.5)
        self.check_robot(simulation)

        # Save, reopen: same objects, same looks, numbers kept.
        path = os.path.join(self.tmp, "demo.FCStd")
        doc.saveAs(path)
        beads_count, cycle_time = doc.getObject("Beads").BeadCount, simulation.CycleTime
        FreeCAD.closeDocument(doc.Name)
        settle()
        doc = FreeCAD.openDocument(path)
        settle()
        self.assertEqual(doc.getObject("Beads").BeadCount, beads_count)
        self.assertEqual(doc.getObject("Simulation").CycleTime, cycle_time)
        self.assertEqual(type(doc.getObject("Beads").ViewObject.Proxy).__name__, "TorchPathView")
        self.assertEqual(doc.getObject("Beads").ViewObject.DisplayMode, "Torch")
        self.assertEqual(doc.getObject("Deviation").ViewObject.DisplayMode, "Color")
        job = next(o for o in doc.Objects if o.Name.startswith("RepairJob"))
        children = job.ViewObject.Proxy.claimChildren()
        self.assertNotIn(doc.getObject("Defect1"), children)
        self.assertIn(doc.getObject("Defect1"), doc.getObject("Defects").ViewObject.Proxy.claimChildren())
        self.save_view("reopened.png", {"Layers", "Deviation", "Defects"}, tilt_deg=0.0, zoom=1.5)

        # A Step set on the reopened document poses the robot from its recomputed plan.
        simulation = doc.getObject("Simulation")
        simulation.Step = 2
        self.assertEqual(simulation.Status, "")
        self.assertEqual(len(simulation.Axes), 6)
        self.assertViewFollows(simulation)
        self.check_crop_box(doc)

    def check_cam_post(self, doc):
        """Remanu > CAM Job for the program, then CAM's own Post Process command, as a CAM user
        presses it with the Job selected: the KRL pair is written (0.20: by the post, given the
        file name; 1.x: the .src by CAM from the text the post returns, the .dat by the post) and
        passes the checker; it is the Program's own rendering."""
        from RemanuWorkbench.cad import compat
        from RemanuWorkbench.engine.post import krl_check

        program = doc.getObject("Program")
        folder = os.path.join(self.tmp, "cam")
        program.OutputFolder = folder
        doc.recompute()
        Gui.runCommand("Remanu_CamJob")
        settle()
        job = Gui.Selection.getSelection()[0]
        self.assertEqual((job.PostProcessor, job.PostProcessorOutputFile),
                         ("remanu_krl", os.path.join(folder, "PLATE.src")))
        Gui.activateWorkbench(compat.cam_workbench())    # registers CAM's commands
        settle()
        Gui.Selection.clearSelection()
        Gui.Selection.addSelection(job)
        Gui.runCommand(compat.cam_post_command())
        settle()
        self.assertEqual(sorted(os.listdir(folder)), ["PLATE.dat", "PLATE.src"])
        report = krl_check.check_file(os.path.join(folder, "PLATE.src"))
        self.assertTrue(report.ok, report.errors)
        with open(os.path.join(folder, "PLATE.src"), newline="") as fh:
            self.assertEqual(fh.read(), program.Source)
        Gui.activateWorkbench("RemanuWorkbench")
        settle()

    def check_rescan_cancelled(self, doc):
        """Remanu > Re-scan: the panel takes the Scan's tooling balls (none here); Measure freezes
        the job's plan into a job folder and adds the AsBuilt, linked by the Layers and Beads; a
        scan without tooling balls is refused in one line in the panel; Cancel removes the
        AsBuilt and the folder, and the job is its whole plan again (TestRemanu.RescanCase
        welds two layers and re-plans the rest)."""
        from RemanuWorkbench.gui import panels

        layers, beads = doc.getObject("Layers"), doc.getObject("Beads")
        before = (layers.LayerCount, beads.BeadCount)
        Gui.runCommand("Remanu_Rescan")
        panel = panels.active()
        self.assertIsInstance(panel, panels.RescanPanel)
        self.assertEqual(panel.w("markerDiameter").value(), 0.0)
        self.assertIn("Measure", panel.w("message").text())
        panel.w("scanFile").setText(self.scan)
        panel.w("markerDiameter").setValue(20.0)
        panel.measure()
        as_built = panel.objects["AsBuilt"]
        name = as_built.Name
        self.assertEqual((layers.AsBuilt, beads.AsBuilt), (as_built, as_built))
        folder = as_built.JobFolder
        self.assertTrue(os.path.isfile(os.path.join(folder, "summary.json")))
        self.assertIn("Invalid", as_built.State)
        message = panel.w("message").text()
        self.assertIn("tooling balls", message)
        self.assertEqual(len(message.splitlines()), 1)
        self.assertEqual(panel.w("heights").rowCount(), 0)
        self.assertTrue(panel.reject())
        settle()
        self.assertIsNone(doc.getObject(name))
        self.assertFalse(os.path.exists(folder))
        self.assertIsNone(layers.AsBuilt)
        self.assertEqual((layers.LayerCount, beads.BeadCount), before)
        self.assertEqual([o.Name for o in doc.Objects if "Invalid" in o.State], [])

    def check_finish_milling(self, doc):
        """Remanu > Finish milling (CAM Job), then CAM's own Post Process with the Job selected:
        the Job (roughing and finish pockets per defect) recomputes, and the G-code CAM writes cuts
        nowhere below the nominal (its Z words read here)."""
        import re

        from RemanuWorkbench.cad import compat

        Gui.runCommand("Remanu_Machining")
        settle()
        job = Gui.Selection.getSelection()[0]
        self.assertEqual(len(job.Operations.Group), 4)
        self.assertEqual([o.Name for o in doc.Objects if "Invalid" in o.State], [])
        self.assertTrue(job.PostProcessorOutputFile.endswith(os.path.join("machining", "PLATE.ngc")))
        Gui.activateWorkbench(compat.cam_workbench())
        settle()
        Gui.Selection.clearSelection()
        Gui.Selection.addSelection(job)
        Gui.runCommand(compat.cam_post_command())
        settle()
        with open(job.PostProcessorOutputFile) as fh:
            gcode = fh.read()
        zs = [float(z) for line in gcode.splitlines() if re.match(r"G[123]\b", line)
              for z in re.findall(r"Z([-+]?\d*\.?\d+)", line)]
        self.assertGreater(len(zs), 10)
        self.assertGreaterEqual(min(zs), -1e-3)
        Gui.activateWorkbench("RemanuWorkbench")
        settle()

    def check_crop_box(self, doc):
        """The Scan's crop box: typed in, drawn as a wireframe while UseCrop is on (also with the
        points hidden behind the Deviation's colours); a box that cuts off one groove leaves one
        defect, and the colours follow (crop.png)."""
        import numpy as np

        from RemanuWorkbench.cad import shapes

        scan, deviation, defects = (doc.getObject(n) for n in ("Scan", "Deviation", "Defects"))
        view = scan.ViewObject.Proxy
        self.assertEqual(type(view).__name__, "ScanView")
        self.assertEqual(view.box.whichChild.getValue(), -1)
        centroids = np.array([d.centroid for d in defects.Proxy.result(defects).inspection.defects])
        self.assertEqual(len(centroids), 2)
        scan.UseCrop = True                              # the box starts round the points drawn
        points = scan.Points.BoundBox
        self.assertAlmostEqual(scan.CropMin.x, points.XMin - 1.0, places=6)
        self.assertAlmostEqual(scan.CropMax.z, points.ZMax + 1.0, places=6)
        self.assertEqual(view.box.whichChild.getValue(), 0)
        # the box cut half way between the two grooves, along the axis that parts them most
        axis = int(np.argmax(np.abs(centroids[0] - centroids[1])))
        cut = float(centroids[:, axis].mean())
        low, high = list(scan.CropMin), list(scan.CropMax)
        if centroids[0, axis] < cut:
            high[axis] = cut
        else:
            low[axis] = cut
        scan.CropMin, scan.CropMax = FreeCAD.Vector(*low), FreeCAD.Vector(*high)
        drawn = [tuple(p) for p in view.box_coords.point.getValues()]
        np.testing.assert_allclose(drawn, shapes.box_corners(tuple(low), tuple(high)), atol=1e-4)
        kept = scan.PointsKept
        for name in ("Scan", "Nominal", "Deviation", "Defects"):
            doc.getObject(name).recompute()
        settle()
        self.assertEqual(defects.Count, 1)
        self.assertLess(scan.PointsKept, kept)
        self.assertEqual(len(deviation.Colors), deviation.Points.CountPoints)   # the colours: the points in the box
        drawn_box = deviation.Points.BoundBox
        self.assertLessEqual((drawn_box.XMax, drawn_box.YMax, drawn_box.ZMax)[axis], high[axis] + 1e-6)
        self.assertGreaterEqual((drawn_box.XMin, drawn_box.YMin, drawn_box.ZMin)[axis], low[axis] - 1e-6)
        scan.ViewObject.Visibility = False               # the Deviation shows the points; the box stays
        self.assertEqual(view.box.whichChild.getValue(), 0)
        self.save_view("crop.png", {"Deviation", "Defects"}, tilt_deg=20.0, zoom=1.0)
        scan.UseCrop = False
        self.assertEqual(view.box.whichChild.getValue(), -1)

    def assertViewFollows(self, simulation):
        """The robot drawn is the robot posed: each link's Coin transform is its link placement."""
        view = simulation.ViewObject.Proxy
        self.assertEqual(type(view).__name__, "RobotView")
        self.assertEqual(len(view.link_transforms), len(simulation.LinkNames))
        for transform, placement in zip([view.base, *view.link_transforms],
                                        [simulation.RobotPlacement, *simulation.LinkPlacements]):
            self.assertLess((FreeCAD.Vector(*transform.translation.getValue()) - placement.Base).Length, 1e-3)

    def check_robot(self, simulation):
        """Animate (without blocking; the command again stops it), then the robot over the plate
        in the middle of a weld pass (robot.png)."""
        from RemanuWorkbench.gui import animation

        self.assertViewFollows(simulation)
        Gui.runCommand("Remanu_Animate")
        self.assertTrue(animation.running(simulation))
        for _ in range(25):
            time.sleep(0.02)
            settle(1)
        moved = simulation.Step
        self.assertGreater(moved, 0)
        self.assertViewFollows(simulation)
        Gui.runCommand("Remanu_Animate")
        self.assertFalse(animation.running(simulation))
        time.sleep(0.1)
        settle()
        self.assertEqual(simulation.Step, moved)

        samples = simulation.Proxy.motion(simulation).samples
        middle = len(simulation.Proxy.result(simulation).plan.program.passes) // 2
        simulation.Step = next(k for k in range(len(samples)) if samples.moves[samples.move[k]].pass_index == middle
                               and samples.place[k] >= 2.0)
        self.assertIn("point", simulation.Where)
        self.assertViewFollows(simulation)
        # Looking at the robot from its front left, its base Z up on the screen.
        look = FreeCAD.Rotation(FreeCAD.Vector(0, 0, 1), -30).multiply(FreeCAD.Rotation(FreeCAD.Vector(1, 0, 0), 62))
        self.save_view("robot.png", {"Simulation", "Deviation", "Beads", "Defect1", "Defect2"}, zoom=1.7,
                       orientation=simulation.RobotPlacement.Rotation.multiply(look))

    def test_preference_page_keeps_the_defaults(self):
        from RemanuWorkbench.gui.base import PREFERENCES, Defaults
        from RemanuWorkbench.gui.preferences import PreferencePage

        page = PreferencePage()
        page.loadSettings()
        self.assertEqual(page.w("preset").currentText(), Defaults.from_preferences().preset)
        page.w("outputFolder").setText(self.tmp)
        page.saveSettings()
        self.assertEqual(FreeCAD.ParamGet(PREFERENCES).GetString("OutputFolder"), self.tmp)
        self.assertEqual(Defaults.from_preferences().output_folder, self.tmp)
        FreeCAD.ParamGet(PREFERENCES).RemString("OutputFolder")
