<?xml version="1.0" encoding="UTF-8" standalone="no" ?>
<package format="1" xmlns="https://wiki.freecad.org/Package_Metadata">
  <name>Remanu</name>
  <description>Robotic weld repair of damaged metal parts: scan import, nominal fit, defect solids, deposition layers and beads, KUKA robot simulation and KRL programs.</description>
  <version>0.1.0</version>
  <date>2026-12-17</date>
  <maintainer email="dev@remanu.invalid">Remanu developers</maintainer>
  <license file="LICENSE">LGPL-2.1-or-later</license>
  <icon>resources/icons/remanu.svg</icon>
  <freecadmin>0.20.0</freecadmin>
  <pythonmin>3.10</pythonmin>
  <tag>CAM</tag>
  <tag>welding</tag>
  <tag>robot</tag>
  <tag>KUKA</tag>
  <tag>point cloud</tag>
  <url type="repository" branch="main">https://git.remanu.invalid/remanu/remanu</url>
  <url type="bugtracker">https://git.remanu.invalid/remanu/remanu/issues</url>
  <url type="readme">https://git.remanu.invalid/remanu/remanu/raw/branch/main/README.md</url>
  <!-- FreeCAD's own modules the objects are made of (CAM, 0.20's Path, is always built: not listed,
       since 0.20 knows it as Path and 1.x as CAM) -->
  <depend type="internal">Part</depend>
  <depend type="internal">Points</depend>
  <depend type="internal">Mesh</depend>
  <!-- Python packages (pip names). The Addon Manager installs the allow-listed ones; the workbench's
       Remanu > Install Python dependencies installs the rest with FreeCAD's own Python
       (RemanuWorkbench/gui/dependencies.py lists the same packages; tests/test_packaging.py checks) -->
  <depend type="python">numpy</depend>
  <depend type="python">scipy</depend>
  <depend type="python">open3d</depend>
  <depend type="python">trimesh</depend>
  <depend type="python">manifold3d</depend>
  <depend type="python">shapely</depend>
  <depend type="python">matplotlib</depend>
  <depend type="python">plyfile</depend>
  <depend type="python">python-fcl</depend>
  <depend type="python">lark</depend>
  <depend type="python" optional="true">pye57</depend>
  <content>
    <workbench>
      <name>Remanu</name>
      <classname>RemanuWorkbench</classname>
      <subdirectory>./</subdirectory>
      <icon>resources/icons/remanu.svg</icon>
      <freecadmin>0.20.0</freecadmin>
    </workbench>
  </content>
</package>
