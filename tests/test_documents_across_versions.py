"""A repair document saved by FreeCAD 0.20 opens and recomputes in 1.0, and one saved by 1.0 in
0.20 (the RepairJob objects, their results, a CAM Job for the program): tests/freecad_document.py
writes it in one FreeCAD and reopens it in the other, recomputing every object there. The truth is
the writer's own numbers: the same engine recomputes them from the same scan."""
import json
import shutil
import subprocess

import pytest

from freecad_versions import IN_ROOT, REPO, VERSIONS

pytestmark = IN_ROOT

EXCHANGE = REPO / ".freecad1" / "documents"      # in the checkout: both FreeCADs see it at this path


def document(freecad, mode: str, folder) -> dict:
    script = f"exec(open('{REPO / 'tests' / 'freecad_document.py'}').read())"
    proc = subprocess.run(freecad.command(["env", f"REMANU_DOC={mode}:{folder}", "freecadcmd", "-c", script], "/tmp"),
                          capture_output=True, text=True, timeout=600)
    out = proc.stdout + proc.stderr
    assert "REMANU_DOCUMENT=" in out, out[-3000:]
    return json.loads(out.split("REMANU_DOCUMENT=")[1].splitlines()[0])


@pytest.mark.parametrize("writer,reader", [(0, 1), (1, 0)], ids=["0.20-to-1.0", "1.0-to-0.20"])
def test_a_document_saved_by_one_freecad_opens_in_the_other(writer, reader):
    writer, reader = VERSIONS[writer], VERSIONS[reader]
    for version in (writer, reader):
        assert version.missing() is None, version.missing()
    folder = EXCHANGE / f"from-{writer.name}"
    shutil.rmtree(folder, ignore_errors=True)
    try:
        written = document(writer, "write", folder)
        assert written["freecad"] == writer.name and written["invalid"] == [] and written["safe"]
        opened = document(reader, "open", folder)
        assert opened["freecad"] == reader.name
        assert opened["invalid"] == []
        for key in ("beads", "safe", "cam_post", "cam_operation_program"):
            assert opened[key] == written[key], key
        assert opened["defect_volumes_mm3"] == pytest.approx(written["defect_volumes_mm3"], rel=0.01)
        assert abs(opened["program_lines"] - written["program_lines"]) <= 0.01 * written["program_lines"]
    finally:
        shutil.rmtree(folder, ignore_errors=True)
