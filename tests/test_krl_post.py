"""The KRL post-processor: every program written here is parsed back with krl_check and its points
compared with the planned TCP poses (0.001 mm, 0.001 deg, rotation matrices compared)."""
import os
from dataclasses import replace

import numpy as np
import pytest

from RemanuWorkbench.engine.errors import RemanuError
from RemanuWorkbench.engine.frames import Frame
from RemanuWorkbench.engine.krl import syntax
from RemanuWorkbench.engine.post import krl, krl_check
from RemanuWorkbench.engine.program import Configuration, RobotProgram, WeldIO, WeldPass

TOL_MM = 1e-3
TOL_DEG = 1e-3
# torch orientations (KUKA A, B, C in degrees) including both gimbal cases B = +-90
ORIENTATIONS = [(0.0, 180.0, 0.0), (30.0, 45.0, 60.0), (20.0, 90.0, 0.0), (-45.0, -90.0, 10.0),
                (170.0, 5.0, -175.0), (0.0, 0.0, 0.0), (-120.5, 33.3, 179.9)]
X_TOOL_DIRECTION = Frame.from_kuka(0, 0, 0, 0, -90, 0)   # written tool = program tool @ this


def weld_pass(layer, bead, n_points, *, y=0.0, label="", configured=True, speed_mm_s=5.0, defect=1):
    """A bead along X at height Z 400 mm in the base frame, orientations cycling through
    ORIENTATIONS; configurations made up by hand (the kinematics is not needed here)."""
    points = tuple(Frame.from_kuka(800.0 + 4.25 * i, y + 0.1234 * i, 400.0 - 0.5 * i,
                                   *ORIENTATIONS[(i + bead) % len(ORIENTATIONS)]) for i in range(n_points))
    approach = Frame.from_kuka(800.0, y, 450.0, 0.0, 180.0, 0.0)
    retract = Frame.from_rt(points[-1].rotation, points[-1].translation + [0.0, 0.0, 50.0])
    configurations = None
    if configured:
        configurations = tuple(Configuration(status=(2 + 4 * (i % 2)), turn=(i * 7) % 64,
                                             axes_deg=(10.0 * i, -80.0, 95.0, 0.0, 30.0, -5.0))
                               for i in range(n_points + 2))
    return WeldPass(layer=layer, bead=bead, defect=defect, approach=approach, points=points,
                    retract=retract, weld_speed_mm_s=speed_mm_s, label=label, configurations=configurations)


def repair_program(name="REPAIR", passes=None, **kwargs):
    passes = passes if passes is not None else (weld_pass(1, 1, 7, label="groove A"),
                                                weld_pass(1, 2, 5, y=8.0, label="groove A"),
                                                weld_pass(2, 1, 4, y=4.0, label="groove A"))
    return RobotProgram(name=name, tool=Frame.from_kuka(1.5, -2.0, 312.25, 0.0, 15.0, 0.0),
                        base=Frame.from_kuka(450.0, -120.0, 35.5, 90.0, 0.0, 0.0),
                        passes=tuple(passes), **kwargs)


def write_and_check(program, out_dir, options=None):
    """Write the program, parse it back, demand a clean check; returns (paths, report). The
    checker's grammar must read every line the post wrote (one KRL model for both), and the
    program must resolve without a warning: every name it uses is declared or KUKA's."""
    paths = krl.write_program(program, out_dir, options)
    for path in paths:
        module = syntax.parse_module(path.read_text(encoding="latin-1"), str(path))
        unread = [line.text for line in module.lines if line.kind != "header" and line.tree is None]
        assert unread == [] and module.problems == [], (unread, module.problems)
    report = krl_check.check_file(paths[0])
    assert report.ok, "\n".join(report.errors)
    assert report.warnings == [], "\n".join(report.warnings)
    return paths, report


def planned_motions(program, rotation=Frame.identity()):
    """(kind, TCP pose or None for home) in the order the program must move."""
    expected = [("PTP", None)]
    for wp in program.passes:
        expected.append(("PTP", wp.approach @ rotation))
        expected.extend(("LIN", p @ rotation) for p in wp.points)
        expected.append(("LIN", wp.retract @ rotation))
    expected.append(("PTP", None))
    return expected


def assert_motions_match(report, program, rotation=Frame.identity()):
    motions = report.motions()
    expected = planned_motions(program, rotation)
    assert [m.kind for m in motions] == [kind for kind, _ in expected]
    for motion, (kind, pose) in zip(motions, expected):
        if pose is None:
            assert motion.target_type == "E6AXIS"
            continue
        assert motion.target_type == "E6POS"
        assert motion.frame.is_close(pose, tol_mm=TOL_MM, tol_deg=TOL_DEG), (motion, pose)


# --- text pieces -----------------------------------------------------------------------------------
@pytest.mark.parametrize("value, decimals, text", [
    (800, 4, "800.0"), (-12.34567, 4, "-12.3457"), (-0.0, 4, "0.0"), (-0.00001, 4, "0.0"),
    (1e20, 4, "100000000000000000000.0"), (1e-9, 6, "0.0"), (0.0033333, 6, "0.003333"),
    (2.5, 3, "2.5"), (-7, 3, "-7.0"),
])
def test_krl_real_has_a_decimal_point_and_no_exponent(value, decimals, text):
    assert krl.krl_real(value, decimals) == text
    assert "e" not in text.lower()


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf"), 1e39])
def test_krl_real_refuses_what_krl_cannot_hold(value):
    with pytest.raises(RemanuError):
        krl.krl_real(value)


@pytest.mark.parametrize("text, name", [("REPAIR", "REPAIR"), ("repair plate #2", "repair_plate_2"),
                                        ("Réparation", "Reparation"), ("_x1", "_x1")])
def test_program_names_are_sanitised(text, name):
    assert krl.krl_name(text) == name


@pytest.mark.parametrize("text", ["", "!!!", "2nd_repair", "END", "lin", "BAS", "XHOME", "XP12",
                                  "A_NAME_LONGER_THAN_24_CHARS"])
def test_unusable_program_names_are_refused(text):
    with pytest.raises(RemanuError):
        krl.krl_name(text)


def test_comments_from_labels_are_one_safe_line():
    label = "bead 3\r\nEND\nDEF X()\x00\t; $OUT[1]=TRUE \u2028 ;ENDFOLD \x85 é"
    comment = krl.krl_comment(label)
    assert comment == "bead 3 END DEF X() , $OUT[1]=TRUE ,ENDFOLD e"
    assert all(" " <= ch <= "~" for ch in comment) and ";" not in comment
    assert len(krl.krl_comment("x" * 500)) == 100


# --- written programs ------------------------------------------------------------------------------
def test_written_points_equal_the_planned_tcp_poses(tmp_path):
    program = repair_program()
    paths, report = write_and_check(program, tmp_path)
    assert [p.name for p in paths] == ["REPAIR.src", "REPAIR.dat"]
    assert_motions_match(report, program)
    # S and T from the configurations, pose by pose
    pass_motions = [m for m in report.motions() if m.target.startswith("XP")]
    configurations = [c for wp in program.passes for c in wp.configurations]
    assert [(m.status, m.turn) for m in pass_motions] == [(c.status, c.turn) for c in configurations]
    home = report.program.declarations["XREMANU_HOME"].value
    assert [home[f"A{i}"] for i in range(1, 7)] == list(program.home_axes_deg)


def test_files_are_ascii_with_crlf_headers_and_matching_names(tmp_path):
    paths, report = write_and_check(repair_program(name="plate 7"), tmp_path)
    assert [p.name for p in paths] == ["plate_7.src", "plate_7.dat"]
    src, dat = (p.read_bytes() for p in paths)
    for data in (src, dat):
        data.decode("ascii")
        assert data.startswith(b"&ACCESS RVP\r\n&REL 1\r\n")
        assert data.count(b"\n") == data.count(b"\r\n")
    assert b"DEF plate_7( )\r\n" in src and src.endswith(b"END\r\n")
    assert b"DEFDAT plate_7 PUBLIC\r\n" in dat and dat.endswith(b"ENDDAT\r\n")
    assert report.program.headers == ("&ACCESS RVP", "&REL 1")


def test_tool_direction_x_keeps_the_physical_tcp_poses(tmp_path):
    program = repair_program()
    options = krl.KrlOptions(frames="explicit", tool_direction="X")
    _, report = write_and_check(program, tmp_path, options)
    assert_motions_match(report, program, rotation=X_TOOL_DIRECTION)
    assignments = {a.target: a.value for a in report.program.assignments}
    tool = Frame.from_kuka(*(assignments["$TOOL"][k] for k in "XYZABC"))
    base = Frame.from_kuka(*(assignments["$BASE"][k] for k in "XYZABC"))
    assert tool.is_close(program.tool @ X_TOOL_DIRECTION, TOL_MM, TOL_DEG)
    assert base.is_close(program.base, TOL_MM, TOL_DEG)
    # the flange poses the controller computes (base * tcp * tool^-1) are the planned ones,
    # and the written tool X axis is the planned torch axis (tool Z)
    for motion, (_, planned) in zip(report.motions()[1:-1], planned_motions(program)[1:-1]):
        flange = base @ motion.frame @ tool.inverse()
        assert flange.is_close(program.base @ planned @ program.tool.inverse(), TOL_MM, TOL_DEG)
        assert np.allclose(motion.frame.rotation[:, 0], planned.rotation[:, 2], atol=1e-5)


def test_tool_and_base_by_number_or_as_explicit_frames(tmp_path):
    program = repair_program(tool_number=3, base_number=2)
    _, by_number = write_and_check(program, tmp_path / "bas")
    texts = [s.text for s in by_number.program.statements]
    assert "BAS(#TOOL,3)" in texts and "BAS(#BASE,2)" in texts
    assert not any(a.target in ("$TOOL", "$BASE") for a in by_number.program.assignments)
    _, explicit = write_and_check(program, tmp_path / "explicit", krl.KrlOptions(frames="explicit"))
    assignments = {a.target: a.value for a in explicit.program.assignments}
    for target, frame in (("$TOOL", program.tool), ("$BASE", program.base)):
        assert Frame.from_kuka(*(assignments[target][k] for k in "XYZABC")).is_close(frame, TOL_MM, TOL_DEG)
    assert not any(t.startswith("BAS(#TOOL") for t in (s.text for s in explicit.program.statements))


def test_one_pass_is_approach_arc_on_weld_arc_off_retract(tmp_path):
    io = WeldIO(arc_on_output=7, arc_ok_input=9, arc_on_delay_s=0.25, arc_off_delay_s=0.75)
    program = repair_program(passes=(weld_pass(1, 1, 4, speed_mm_s=3.333),), weld_io=io, air_speed_mm_s=150.0)
    _, report = write_and_check(program, tmp_path)
    texts = [s.text for s in report.program.statements]
    start = texts.index("BAS(#INITMOV,0)")
    assert texts[start:] == [
        "BAS(#INITMOV,0)", "BAS(#TOOL,1)", "BAS(#BASE,1)", "BAS(#VEL_PTP,20.0)", "$APO.CDIS=0.5",
        "PTP XREMANU_HOME",
        "PTP XP1", "$VEL.CP=0.15", "LIN XP2",
        "WAIT SEC 0.0",
        # arc on; no arc-ok within 5 s: arc off and halt, and on resume the arc is tried again
        "REPEAT", "$OUT[7]=TRUE", "$TIMER[1]=-5000", "$TIMER_STOP[1]=FALSE",
        "WAIT FOR $IN[9] OR $TIMER_FLAG[1]", "$TIMER_STOP[1]=TRUE",
        "IF NOT $IN[9] THEN", "$OUT[7]=FALSE", "HALT", "ENDIF", "UNTIL $IN[9]",
        "WAIT SEC 0.25",
        "$VEL.CP=0.003333", "LIN XP3 C_DIS", "LIN XP4 C_DIS", "LIN XP5",
        "WAIT SEC 0.75", "$OUT[7]=FALSE",
        "$VEL.CP=0.15", "LIN XP6",
        "PTP XREMANU_HOME", "END"]


def test_arc_ok_timeout_is_a_setting_and_zero_waits_without_limit(tmp_path):
    io = WeldIO(arc_on_output=7, arc_ok_input=9, arc_ok_timeout_s=2.5, arc_ok_timer=4)
    _, report = write_and_check(repair_program(weld_io=io), tmp_path / "timed")
    texts = [s.text for s in report.program.statements]
    assert "$TIMER[4]=-2500" in texts and "WAIT FOR $IN[9] OR $TIMER_FLAG[4]" in texts
    _, report = write_and_check(repair_program(weld_io=replace(io, arc_ok_timeout_s=0.0)), tmp_path / "untimed")
    texts = [s.text for s in report.program.statements]
    assert "WAIT FOR $IN[9]" in texts and not any("TIMER" in t or t == "HALT" for t in texts)
    for bad in (dict(arc_ok_timeout_s=-1.0), dict(arc_ok_timeout_s=float("nan")), dict(arc_ok_timer=0),
                dict(arc_ok_timer=krl.MAX_TIMER_INDEX + 1)):
        with pytest.raises(RemanuError, match="arc-ok t"):
            krl.write_program(repair_program(weld_io=replace(io, **bad)), tmp_path / "bad")
        assert not (tmp_path / "bad").exists() or not any((tmp_path / "bad").iterdir())


def test_no_arc_ok_input_means_no_wait_for(tmp_path):
    program = repair_program(weld_io=WeldIO(arc_ok_input=None))
    _, report = write_and_check(program, tmp_path)
    assert not any(s.kind == "WAIT FOR" for s in report.program.statements)


def test_interpass_dwell_comes_between_passes_only(tmp_path):
    program = repair_program(interpass_dwell_s=12.5)
    _, report = write_and_check(program, tmp_path)
    texts = [s.text for s in report.program.statements]
    assert texts.count("WAIT SEC 12.5") == 2          # three passes, two gaps
    last_retract = f"LIN XP{sum(len(wp.all_poses) for wp in program.passes)}"
    assert texts[texts.index(last_retract) + 1] == "PTP XREMANU_HOME"   # no dwell after the last pass


def test_zero_approximation_writes_exact_stops(tmp_path):
    _, report = write_and_check(repair_program(), tmp_path, krl.KrlOptions(approximation_mm=0.0))
    assert all(m.approximation == () for m in report.motions())
    assert not any(s.text.startswith("$APO.CDIS") for s in report.program.statements)


def test_c_dis_inside_a_bead_only(tmp_path):
    program = repair_program()
    _, report = write_and_check(program, tmp_path)
    lins = [m for m in report.motions() if m.kind == "LIN"]
    blended = [m.target for m in lins if m.approximation == ("C_DIS",)]
    expected = []
    number = 1
    for wp in program.passes:
        # approach number, weld start (number + 1) exact, then points 2..n-1 blended, end exact
        expected.extend(f"XP{number + i}" for i in range(2, len(wp.points)))
        number += len(wp.points) + 2
    assert blended == expected


def test_program_without_configurations_writes_no_status_turn(tmp_path):
    program = repair_program(passes=(weld_pass(1, 1, 3, configured=False),))
    _, report = write_and_check(program, tmp_path)
    assert all(m.status is None and m.turn is None for m in report.motions() if m.target.startswith("XP"))
    assert_motions_match(report, program)


def test_controller_home_uses_the_global_xhome(tmp_path):
    paths, report = write_and_check(repair_program(), tmp_path, krl.KrlOptions(home="controller"))
    assert report.motions()[0].target == "XHOME" and report.motions()[-1].target == "XHOME"
    assert "XREMANU_HOME" not in paths[1].read_text()


def test_arctech_mode_wraps_the_first_and_last_weld_moves(tmp_path):
    program = repair_program(weld_io=WeldIO(mode="arctech"))
    paths, report = write_and_check(program, tmp_path)
    texts = [s.text for s in report.program.statements]
    first = texts.index("ArcMainNG(#ArcOnBeforeMoveStd,WDAT1,WP2)")
    assert texts[first:first + 3] == ["ArcMainNG(#ArcOnBeforeMoveStd,WDAT1,WP2)", "LIN XP2",
                                      "ArcMainNG(#ArcOnAfterMoveStd,WDAT1,WP2)"]
    last = texts.index("ArcMainNG(#ArcOffBeforeMoveStd,WDAT2,WP8)")
    assert texts[last - 1] == "LIN XP7 C_DIS"
    assert texts[last:last + 3] == ["ArcMainNG(#ArcOffBeforeMoveStd,WDAT2,WP8)", "LIN XP8",
                                    "ArcMainNG(#ArcOffAfterMoveStd,WDAT2,WP8)"]
    assert not any(t.startswith("$OUT[") for t in texts)
    assert "check on your controller" in paths[0].read_text()
    declared = report.program.declarations
    assert declared["WDAT1"].type_name == "STARCDAT_T" and declared["WP8"].type_name == "STARCDAT_T"
    assert_motions_match(report, program)
    # the option overrides the program's WeldIO
    _, digital = write_and_check(program, tmp_path / "digital", krl.KrlOptions(arc_mode="digital"))
    assert "$OUT[1]=TRUE" in [s.text for s in digital.program.statements]


@pytest.mark.parametrize("frames", ["bas", "explicit"])
@pytest.mark.parametrize("tool_direction", ["Z", "X"])
@pytest.mark.parametrize("arc_mode", ["digital", "arctech"])
@pytest.mark.parametrize("home", ["program", "controller"])
def test_every_option_combination_checks_and_keeps_the_poses(tmp_path, frames, tool_direction, arc_mode, home):
    program = repair_program()
    options = krl.KrlOptions(frames=frames, tool_direction=tool_direction, arc_mode=arc_mode, home=home)
    _, report = write_and_check(program, tmp_path, options)
    rotation = X_TOOL_DIRECTION if tool_direction == "X" else Frame.identity()
    assert_motions_match(report, program, rotation)


@pytest.mark.parametrize("arc_mode", ["digital", "arctech"])
def test_a_single_point_pass_is_a_spot(tmp_path, arc_mode):
    program = repair_program(passes=(weld_pass(1, 1, 1), weld_pass(1, 2, 2)))
    _, report = write_and_check(program, tmp_path, krl.KrlOptions(arc_mode=arc_mode))
    kinds = [m.kind for m in report.motions()]
    if arc_mode == "digital":
        assert kinds == ["PTP", "PTP", "LIN", "LIN", "PTP", "LIN", "LIN", "LIN", "PTP"]
        assert_motions_match(report, program)
    else:   # ArcTech switches off with a move: the spot's arc-off move repeats the start point
        assert [m.target for m in report.motions()][1:4] == ["XP1", "XP2", "XP2"]


def test_a_label_cannot_change_the_program(tmp_path):
    hostile = "groove\nEND\r\nDEF X()\n; $OUT[1]=TRUE\rHALT ;ENDFOLD\x00\u2028PTP XHOME"
    plain = replace(repair_program(), passes=tuple(replace(wp, label="groove") for wp in repair_program().passes),
                    comment="plate")
    attacked = replace(plain, passes=tuple(replace(wp, label=hostile) for wp in plain.passes), comment=hostile)
    paths_plain, plain_report = write_and_check(plain, tmp_path / "plain")
    paths_attacked, attacked_report = write_and_check(attacked, tmp_path / "attacked")
    assert plain_report.program.statements == attacked_report.program.statements
    assert plain_report.program.declarations.keys() == attacked_report.program.declarations.keys()
    assert [d.value for d in plain_report.program.declarations.values()] == \
           [d.value for d in attacked_report.program.declarations.values()]
    for a, b in zip(paths_plain, paths_attacked):
        assert len(a.read_text().splitlines()) == len(b.read_text().splitlines())


def test_weld_speed_is_written_in_metres_per_second(tmp_path):
    program = repair_program(passes=(weld_pass(1, 1, 3, speed_mm_s=3.3333333),
                                     weld_pass(1, 2, 3, speed_mm_s=12.0)), air_speed_mm_s=250.0)
    _, report = write_and_check(program, tmp_path)
    speeds = [a.value for a in report.program.assignments if a.target == "$VEL.CP"]
    assert speeds == [0.25, 0.003333, 0.25, 0.25, 0.012, 0.25]


# --- atomic writing --------------------------------------------------------------------------------
def _fail_on(suffix, real_replace=os.replace):
    def replace_or_fail(src, dst, *args, **kwargs):
        if str(dst).endswith(suffix):
            raise OSError(28, "No space left on device")
        return real_replace(src, dst, *args, **kwargs)
    return replace_or_fail


def test_a_failed_write_leaves_no_file_behind(tmp_path, monkeypatch):
    out = tmp_path / "new"
    monkeypatch.setattr(os, "replace", _fail_on(".dat"))
    with pytest.raises(RemanuError, match="cannot write the KRL program"):
        krl.write_program(repair_program(), out)
    assert not out.exists()                        # not even the directory it created


def test_a_failed_rewrite_keeps_the_previous_program(tmp_path, monkeypatch):
    old_paths, _ = write_and_check(repair_program(air_speed_mm_s=80.0), tmp_path)
    before = {p.name: p.read_bytes() for p in old_paths}
    monkeypatch.setattr(os, "replace", _fail_on("REPAIR_2.src"))
    with pytest.raises(RemanuError):
        krl.write_program(repair_program(), tmp_path, krl.KrlOptions(max_points_per_module=10))
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


def test_a_failing_renderer_writes_nothing(tmp_path, monkeypatch):
    real = krl._render_dat

    def render_dat_or_fail(plan, module):
        if module.name.endswith("_2"):
            raise RemanuError("simulated failure while rendering a .dat")
        return real(plan, module)

    monkeypatch.setattr(krl, "_render_dat", render_dat_or_fail)
    with pytest.raises(RemanuError, match="simulated"):
        krl.write_program(repair_program(), tmp_path / "out", krl.KrlOptions(max_points_per_module=10))
    assert not (tmp_path / "out").exists()


# --- module split ----------------------------------------------------------------------------------
def test_long_programs_split_into_modules_called_from_the_main(tmp_path):
    program = repair_program(passes=tuple(weld_pass(layer, bead, 6, y=3.0 * bead)
                                          for layer in (1, 2) for bead in (1, 2, 3)),
                             interpass_dwell_s=1.0)
    paths, report = write_and_check(program, tmp_path, krl.KrlOptions(max_points_per_module=20))
    # 6 passes of 8 points, at most 20 a module, whole passes only: 2 passes a module
    assert [p.name for p in paths] == ["REPAIR.src", "REPAIR.dat", "REPAIR_1.src", "REPAIR_1.dat",
                                       "REPAIR_2.src", "REPAIR_2.dat", "REPAIR_3.src", "REPAIR_3.dat"]
    assert [c.name for c in report.program.calls if c.name.startswith("REPAIR")] == ["REPAIR_1", "REPAIR_2", "REPAIR_3"]
    assert set(report.modules) == {"REPAIR_1", "REPAIR_2", "REPAIR_3"}
    for module in ("REPAIR_1", "REPAIR_2", "REPAIR_3"):
        alone = krl_check.check_file(tmp_path / f"{module}.src")
        assert alone.ok, alone.errors
        assert len(alone.program.points) == 16
    assert_motions_match(report, program)
    # the dwell follows every pass but the last, across module boundaries too
    dwells = sum(s.text == "WAIT SEC 1.0" for m in report.modules.values() for s in m.statements)
    assert dwells == 5
    # 6 passes x 8 poses + 2 home moves; 48 points + the home
    assert report.lines() == ["OK REPAIR.src: 50 moves (8 PTP, 42 LIN, 0 CIRC), 49 points, 3 modules called"]
    main_src, main_dat = krl.render_program(program, krl.KrlOptions(max_points_per_module=20))
    assert main_src == paths[0].read_bytes().decode("ascii") and main_dat == paths[1].read_bytes().decode("ascii")
    assert "REPAIR_3( )" in main_src and "DECL E6POS" not in main_dat


def test_a_pass_longer_than_a_module_is_refused(tmp_path):
    with pytest.raises(RemanuError, match="max_points_per_module"):
        krl.write_program(repair_program(), tmp_path, krl.KrlOptions(max_points_per_module=6))
    assert list(tmp_path.iterdir()) == []


def test_a_split_needs_room_for_the_module_suffix(tmp_path):
    with pytest.raises(RemanuError, match="too long to split"):
        krl.write_program(repair_program(name="A" * 23), tmp_path, krl.KrlOptions(max_points_per_module=10))


# --- bad input -------------------------------------------------------------------------------------
def _bad_programs():
    good = repair_program()
    wp = good.passes[0]
    yield "configurations", good.with_passes([replace(wp, configurations=wp.configurations[:-1])])
    yield "zero weld speed", good.with_passes([replace(wp, weld_speed_mm_s=0.0)])
    yield "weld speed above 3 m/s", good.with_passes([replace(wp, weld_speed_mm_s=3500.0)])
    yield "no weld points", good.with_passes([replace(wp, points=(), configurations=None)])
    yield "no passes", good.with_passes([])
    yield "nan pose", good.with_passes([replace(wp, approach=Frame.from_kuka(np.nan, 0, 0, 0, 0, 0))])
    yield "home", replace(good, home_axes_deg=(0.0, -90.0, 90.0))
    yield "tool number", replace(good, tool_number=0)
    yield "air speed", replace(good, air_speed_mm_s=-1.0)
    yield "output", replace(good, weld_io=WeldIO(arc_on_output=0))
    yield "mode", replace(good, weld_io=WeldIO(mode="laser"))
    yield "name", replace(good, name="1st")


@pytest.mark.parametrize("what, program", list(_bad_programs()), ids=[w for w, _ in _bad_programs()])
def test_unusable_programs_raise_remanu_error_and_write_nothing(tmp_path, what, program):
    with pytest.raises(RemanuError):
        krl.write_program(program, tmp_path)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("kwargs", [dict(frames="teach"), dict(max_points_per_module=2),
                                    dict(tool_direction="Y"), dict(approximation_mm=-1.0),
                                    dict(ptp_velocity_percent=150.0), dict(decimals=1), dict(home="here")])
def test_bad_options_raise_remanu_error(kwargs):
    with pytest.raises(RemanuError):
        krl.KrlOptions(**kwargs)


# --- FreeCAD CAM post shape ------------------------------------------------------------------------
def test_export_works_like_a_freecad_post(tmp_path):
    assert "KRL" in krl.TOOLTIP and "--tool-direction" in krl.TOOLTIP_ARGS
    program = repair_program()
    target = tmp_path / "CELL7.src"
    text = krl.export([program], str(target), "--frames explicit --tool-direction X --decimals 5")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["CELL7.dat", "CELL7.src"]
    assert text == target.read_bytes().decode("ascii")
    report = krl_check.check_file(target)
    assert report.ok, report.errors
    assert report.program.name == "CELL7"
    assert_motions_match(report, program, rotation=X_TOOL_DIRECTION)
    # "-" renders without writing
    assert krl.export([program], "-", "").startswith("&ACCESS RVP")


@pytest.mark.parametrize("objects", [[], [object()], [repair_program(), repair_program()]])
def test_export_refuses_what_it_cannot_post(tmp_path, objects):
    with pytest.raises(RemanuError):
        krl.export(objects, str(tmp_path / "X.src"), "")
    assert list(tmp_path.iterdir()) == []


def test_bad_post_arguments_raise_instead_of_exiting():
    with pytest.raises(RemanuError, match="KRL post options"):
        krl.parse_arguments("--tool-direction sideways")
    assert krl.parse_arguments("--arc arctech --max-points-per-module 50") == \
        krl.KrlOptions(arc_mode="arctech", max_points_per_module=50)
