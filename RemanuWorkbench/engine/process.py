"""Process presets: welding parameters as data (resources/presets/*.json), not constants in code.

In: a preset name (``paw-a3``, the paper's Table 1) or a path to a JSON file of the same form.
Out: a :class:`Process`. Units: mm, mm², degrees, seconds; speeds in the file are in m/min (as
welding data sheets give them) and exposed in mm/s.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, fields
from pathlib import Path

from .. import RESOURCES
from .errors import InputFileError, RemanuError

PRESETS = RESOURCES / "presets"


@dataclass(frozen=True)
class Process:
    name: str
    travel_speed_m_min: float
    wire_feed_speed_m_min: float
    centre_spacing_mm: float
    layer_height_mm: float
    overlap_ratio: float
    bead_profile: str = "parabola"
    wire_diameter_mm: float = 1.2
    overbuild_mm: float = 0.3
    defect_threshold_mm: float = 0.2
    min_defect_area_mm2: float = 5.0
    map_cell_mm: float = 1.0
    min_bead_length_mm: float = 5.0
    run_on_mm: float = 0.0
    run_off_mm: float = 0.0
    approach_height_mm: float = 25.0
    air_speed_mm_s: float = 150.0
    interpass_dwell_s: float = 20.0
    arc_on_delay_s: float = 0.8
    arc_off_delay_s: float = 0.5
    travel_angle_deg: float = 0.0
    work_angle_deg: float = 0.0
    description: str = ""
    source: str = ""
    # Bead model inputs (0 = not given): a measured single bead (width, height, mm) overrides the
    # width from the overlap ratio and the area from L*h; a deposition efficiency (0..1) gives the
    # area from the wire (beads.process_bead). Pool length (mm) behind the arc, 0 = one bead width.
    measured_bead_width_mm: float = 0.0
    measured_bead_height_mm: float = 0.0
    deposition_efficiency: float = 0.0
    pool_length_mm: float = 0.0
    # Process window for tuning (0 = the nominal value only): travel speed range (m/min) and
    # centre spacing range (mm) within which beads.tune / toolpath may choose.
    min_travel_speed_m_min: float = 0.0
    max_travel_speed_m_min: float = 0.0
    min_centre_spacing_mm: float = 0.0
    max_centre_spacing_mm: float = 0.0

    @property
    def travel_speed_mm_s(self) -> float:
        return self.travel_speed_m_min * 1000.0 / 60.0

    @property
    def bead_width_mm(self) -> float:
        """w = L / (1 - eta), from the overlap ratio eta = (w - L) / w."""
        return self.centre_spacing_mm / (1.0 - self.overlap_ratio)

    @property
    def bead_area_mm2(self) -> float:
        """Cross-section of one bead that builds a flat layer: A = L * h."""
        return self.centre_spacing_mm * self.layer_height_mm

    @property
    def wire_deposit_area_mm2(self) -> float:
        """Wire delivered per mm of travel: (pi d^2 / 4) * WFS / TS (before deposition losses)."""
        return math.pi * self.wire_diameter_mm ** 2 / 4.0 * self.wire_feed_speed_m_min / self.travel_speed_m_min

    def to_json(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


_REQUIRED = ("name", "travel_speed_m_min", "wire_feed_speed_m_min", "centre_spacing_mm",
             "layer_height_mm", "overlap_ratio")
_POSITIVE = ("travel_speed_m_min", "wire_feed_speed_m_min", "centre_spacing_mm", "layer_height_mm",
             "map_cell_mm", "air_speed_mm_s", "wire_diameter_mm")


def read_preset(name_or_path, folder: Path, what: str, option: str) -> tuple[Path, dict]:
    """A bundled preset by name (``folder``/<name>.json) or a JSON file given by path: (its path,
    its JSON object). ``what`` names the kind in errors ("process preset"), ``option`` the option
    that named it ("--process")."""
    text = str(name_or_path)
    path = Path(text)
    if not path.suffix and (folder / f"{text}.json").is_file():
        path = folder / f"{text}.json"
    elif not path.is_file():
        known = ", ".join(sorted(p.stem for p in folder.glob("*.json")))
        raise RemanuError(f"{option} {text}: no such preset or file (presets: {known})")
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputFileError(path, f"not a {what} (JSON): {exc}") from None
    if not isinstance(data, dict):
        raise InputFileError(path, f"a {what} is a JSON object")
    return path, data


def load_process(name_or_path) -> Process:
    """A bundled preset by name, or a preset JSON file."""
    path, data = read_preset(name_or_path, PRESETS, "process preset", "--process")
    missing = [k for k in _REQUIRED if k not in data]
    if missing:
        raise InputFileError(path, f"missing {', '.join(missing)}")
    known_fields = {f.name: f.type for f in fields(Process)}
    values = {k: v for k, v in data.items() if k in known_fields}
    for k, v in values.items():
        if k not in ("name", "bead_profile", "description", "source"):
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
                raise InputFileError(path, f"{k} must be a number, got {v!r}")
            values[k] = float(v)
    for k in _POSITIVE:
        if k in values and values[k] <= 0:
            raise InputFileError(path, f"{k} must be positive, got {values[k]}")
    if not 0.0 <= values["overlap_ratio"] < 1.0:
        raise InputFileError(path, f"overlap_ratio must be in [0, 1), got {values['overlap_ratio']}")
    return Process(**values)
