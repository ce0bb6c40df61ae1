<?xml version="1.0" encoding="UTF-8" standalone="no" ?>
<package format="1" xmlns="https://wiki.freecad.org/Package_Metadata">
  <name>Remanu</name>
  <description>Robotic weld repair of damaged metal parts: scan import, nominal fit, defect solids, deposition layers and beads, KUKA robot simulation and KRL programs.</description>
  <version>0.1.0</version>
  <date>2026-12-14</date>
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
  <!-- FreeCAD's own workbenches the objects are made of -->
  <depend>Part</depend>
  <depend>Path</depend>
  <depend>Points</depend>
  <depend>Mesh</depend>
  <!-- Python packages (pip names; `make install` puts them in the checkout's .venv) -->
  <depend>numpy</depend>
  <depend>scipy</depend>
  <depend>shapely</depend>
  <depend>trimesh</depend>
  <depend>matplotlib</depend>
  <depend>open3d</depend>
  <depend>plyfile</depend>
  <depend>pyyaml</depend>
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
