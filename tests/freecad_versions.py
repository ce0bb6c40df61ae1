"""The FreeCADs the workbench is tested in: the machine's (Debian 12's 0.20) and 1.0 in a Debian 13
root (tests/freecad1/root.sh; `make test` builds it and installs the workbench inside). A test
runs a command in either through :meth:`FreeCADVersion.command`."""
from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
ROOT_SCRIPT = REPO / "tests" / "freecad1" / "root.sh"
ROOT = REPO / ".freecad1" / "root"


@dataclass(frozen=True)
class FreeCADVersion:
    name: str
    root: Path | None = None          # None: this machine's FreeCAD

    def command(self, args: list[str], cwd: str) -> list[str]:
        """``args`` run in ``cwd`` (a path as this FreeCAD sees it) under this FreeCAD."""
        if self.root is None:
            return args
        return [str(ROOT_SCRIPT), "run", "bash", "-c", 'cd "$0" && exec "$@"', cwd, *args]

    def host_path(self, path: str) -> Path:
        """Where a path this FreeCAD sees lies on this machine."""
        return Path(path) if self.root is None else self.root / str(path).lstrip("/")

    def missing(self) -> str | None:
        """Why this FreeCAD cannot run here, or None."""
        if self.root is None:
            return None if shutil.which("freecadcmd") else "freecadcmd is not installed (make test installs it)"
        if not (self.root / ".remanu-ready").is_file():
            return f"no FreeCAD 1.0 root in {self.root}: make test builds it (tests/freecad1/root.sh build)"
        return None


VERSIONS = (FreeCADVersion("0.20"), FreeCADVersion("1.0", ROOT))
FREECAD1 = VERSIONS[1]

#: Tests that run in the FreeCAD 1.0 root carry this mark: `make test` runs them beside the others
#: (they spend their time in the root's FreeCAD processes).
IN_ROOT = pytest.mark.freecad1


def parametrized():
    """VERSIONS as pytest parameters ``freecad-0.20``, ``freecad-1.0``, the latter marked :data:`IN_ROOT`."""
    return [pytest.param(v, id=f"freecad-{v.name}", marks=IN_ROOT if v.root is not None else ()) for v in VERSIONS]
