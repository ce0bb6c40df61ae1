"""package.xml as the Addon Manager reads it, and the three lists of the workbench's Python
packages agreeing: package.xml's (the Addon Manager), gui/dependencies.py's (the workbench's own
installer and its "missing" message) and pyproject.toml's (pip, make install)."""
import json
import re
import subprocess
import tomllib
import xml.etree.ElementTree as ET

from freecad_versions import FREECAD1, IN_ROOT, REPO
from RemanuWorkbench.gui import dependencies

NS = "{https://wiki.freecad.org/Package_Metadata}"


def depends():
    root = ET.parse(REPO / "package.xml").getroot()
    return [(d.text, d.get("type"), d.get("optional") == "true") for d in root.findall(f"{NS}depend")]


def test_every_dependency_is_typed_and_freecad_modules_are_internal():
    found = depends()
    assert all(kind in ("internal", "python") for _, kind, _ in found), found
    internal = {name for name, kind, _ in found if kind == "internal"}
    assert internal == {"Part", "Points", "Mesh"}          # not Path: 1.x knows CAM, an untyped Path is a pip name
    root = ET.parse(REPO / "package.xml").getroot()
    urls = {u.get("type"): u for u in root.findall(f"{NS}url")}
    assert {"repository", "bugtracker", "readme"} <= set(urls) and urls["repository"].get("branch") == "main"


def test_package_xml_gui_installer_and_pyproject_list_the_same_python_packages():
    python = {(name, optional) for name, kind, optional in depends() if kind == "python"}
    assert python == {(p.pip, p.optional) for p in dependencies.PACKAGES}
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["dependencies"]
    pip_names = {re.split(r"[<>=\[ ]", d)[0].lower() for d in project}
    assert {p.pip.lower() for p in dependencies.PACKAGES} <= pip_names



READ = """
import json, addonmanager_metadata as m
md = m.MetadataReader.from_file("{path}")
print("METADATA=" + json.dumps({{"name": md.name, "python": sorted(d.package for d in md.depend
    if str(d.dependency_type) == "python"), "optional": sorted(d.package for d in md.depend if d.optional),
    "internal": sorted(d.package for d in md.depend if str(d.dependency_type) == "internal"),
    "workbench": [w.classname for w in md.content["workbench"]],
    "repository": [u.branch for u in md.url if str(u.type) == "repository"]}}))
"""


@IN_ROOT
def test_freecad1_addon_manager_reads_the_metadata():
    """FreeCAD 1.0's own Addon Manager metadata reader (in the Debian 13 root) on package.xml."""
    assert FREECAD1.missing() is None, FREECAD1.missing()
    proc = subprocess.run(FREECAD1.command(["freecadcmd", "-c", READ.format(path=REPO / "package.xml")], "/tmp"),
                          capture_output=True, text=True, timeout=300)
    out = proc.stdout + proc.stderr
    assert "METADATA=" in out, out[-3000:]
    md = json.loads(out.split("METADATA=")[1].splitlines()[0])
    assert md["name"] == "Remanu" and md["workbench"] == ["RemanuWorkbench"] and md["repository"] == ["main"]
    assert md["internal"] == ["Mesh", "Part", "Points"]
    assert md["python"] == sorted(p.pip for p in dependencies.PACKAGES)
    assert md["optional"] == ["pye57"]
