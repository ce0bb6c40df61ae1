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
  <depend>numpy</depend>
  <depend>scipy</depend>
  <depend>shapely</depend>
  <depend>trimesh</depend>
  <depend>matplotlib</depend>
  <depend>open3d</depend>
  <depend>plyfile</depend>
  <content>
    <workbench>
      <name>Remanu</name>
      <classname>RemanuWorkbench</classname>
      <subdirectory>./</subdirectory>
      <icon>resources/icons/remanu.svg</icon>
    </workbench>
  </content>
</package>
