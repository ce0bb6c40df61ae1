"""The KRL checker: hand-made programs, good and broken, with the errors' exact line:column."""
from pathlib import Path

import pytest

from RemanuWorkbench import cli
from RemanuWorkbench.engine.frames import Frame
from RemanuWorkbench.engine.post import krl_check

E6POS_TAIL = "E1 0.0,E2 0.0,E3 0.0,E4 0.0,E5 0.0,E6 0.0"
SRC = """\
&ACCESS RVP
&REL 1
DEF CELL( )
DECL INT I
;FOLD INI
BAS(#INITMOV,0)
;ENDFOLD
$VEL.CP=0.2
PTP XP1
LIN XP2 C_DIS
LIN XP3
END
"""
DAT = f"""\
&ACCESS RVP
DEFDAT CELL PUBLIC
DECL E6POS XP1={{X 800.0,Y 0.0,Z 400.0,A 0.0,B 90.0,C 0.0,S 'B010',T 'B000011',{E6POS_TAIL}}}
DECL E6POS XP2={{X 810.0,Y -5.5,Z 400.0,A 20.0,B 90.0,C 0.0,{E6POS_TAIL}}}
DECL POS XP3={{X 820.0,Y 0.0,Z 400.0,A 0.0,B -90.0,C 0.0,S 6,T 'H2A'}}
ENDDAT
"""


def write_program(directory: Path, src=SRC, dat=DAT, name="CELL") -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    (directory / f"{name}.src").write_text(src)
    if dat is not None:
        (directory / f"{name}.dat").write_text(dat)
    return directory / f"{name}.src"


def position(text: str, marker: str) -> tuple[int, int]:
    """(line, column) from 1 of the first occurrence of ``marker`` in ``text``; "PTP |I" finds
    the line with "PTP I" and gives the column of the part after the bar."""
    context, _, token = marker.rpartition("|")
    for number, line in enumerate(text.splitlines(), start=1):
        if context + token in line:
            return number, line.index(context + token) + len(context) + 1
    raise AssertionError(f"{marker!r} not in the program")


def test_the_reference_program_checks_ok(tmp_path):
    report = krl_check.check_file(write_program(tmp_path))
    assert report.ok, report.errors
    assert report.lines() == ["OK CELL.src: 3 moves (1 PTP, 2 LIN, 0 CIRC), 3 points"]
    program = report.program
    assert program.name == "CELL" and program.headers == ("&ACCESS RVP", "&REL 1")
    assert [(m.kind, m.target, m.target_type, m.approximation) for m in program.motions] == [
        ("PTP", "XP1", "E6POS", ()), ("LIN", "XP2", "E6POS", ("C_DIS",)), ("LIN", "XP3", "POS", ())]
    first, second, third = program.motions
    assert (first.status, first.turn) == (2, 3) and (third.status, third.turn) == (6, 42)
    assert second.frame.is_close(Frame.from_kuka(810, -5.5, 400, 20, 90, 0))
    assert [s.text for s in program.statements] == ["BAS(#INITMOV,0)", "$VEL.CP=0.2", "PTP XP1",
                                                    "LIN XP2 C_DIS", "LIN XP3", "END"]


def test_common_krl_constructs_parse(tmp_path):
    src = """\
&ACCESS RVP
&REL 3
&PARAM TEMPLATE = C:\\KRC\\Roboter\\Template\\vorgabe
DEF cell( )
  DECL INT I, COUNTS[10]
  REAL SPEED
  DECL AXIS JOINTS
  DECL E6POS LOCAL_P
  EXT HELPER_EXT(REAL:IN, INT:OUT)
  SIGNAL GRIPPER $OUT[10] TO $OUT[12]
  ENUM MODE_T fast, slow
  STRUC PAIR_T INT LOW, HIGH, REAL SCALE
  ;FOLD INI
    GLOBAL INTERRUPT DECL 3 WHEN $STOPMESS==TRUE DO IR_STOPM ( )
    INTERRUPT ON 3
    BAS (#INITMOV,0 )
  ;ENDFOLD (INI)
  $VEL_AXIS[1]=50
  $APO.CDIS=2.0
  $TOOL={X 0.0,Y 0.0,Z 200.0,A 0.0,B 0.0,C 0.0}
  ptp xhome
  PTP XP1 C_PTP C_DIS
  CIRC XP2, XP3 C_ORI
  CIRC XP2, XP3, CA 90.0
  LIN {X 100.0, Y -20.5, Z 3.0}
  PTP {A1 0.0, A2 -90.0}
  LIN_REL {Z 10.0} C_VEL
  LOCAL_P = XP1
  LOCAL_P.Z = LOCAL_P.Z + 25.0
  LIN LOCAL_P
  IF ($IN[1] AND NOT $IN[2]) OR $IN[3] == FALSE THEN
    $OUT[1]=TRUE
  ELSE
    HALT
  ENDIF
  FOR I = 1 TO 10 STEP 2
    COUNTS[I] = I * 2 - 1
    WAIT SEC 0.1
  ENDFOR
  WHILE $IN[4] EXOR B_NOT 3 == 0
    WAIT FOR $IN[5] OR ($IN[6] AND $TIMER_FLAG[1])
  ENDWHILE
  LOOP
    EXIT
  ENDLOOP
  REPEAT
    I = I + 1
  UNTIL I >= 3
  SWITCH I
    CASE 1, 2
      SPEED = 0.5
    DEFAULT
      SPEED = 1.0
  ENDSWITCH
  TRIGGER WHEN DISTANCE=0 DELAY=-20 DO $OUT[2]=TRUE PRIO=-1
  TRIGGER WHEN PATH=-5.0 DELAY=0 DO HELPER_SUB( ) PRIO=-1
  LIN XP3
  HELPER_SUB( )
  GOTO DONE
  DONE:
  CONTINUE
END

DEF HELPER_SUB( )
  BRAKE F
  RETURN
END
"""
    dat = f"""\
DEFDAT CELL PUBLIC
  ;FOLD EXTERNAL DECLARATIONS
  DECL GLOBAL INT RUNS=0
  DECL CONST REAL GAIN=1.5
  ;ENDFOLD
  DECL E6POS XP1={{X 800.0,Y 0.0,Z 400.0,A 0.0,B 90.0,C 0.0,{E6POS_TAIL}}}
  DECL FRAME XP2={{X 1.0,Y 2.0,Z 3.0,A 0.0,B 0.0,C 0.0}}
  DECL POS XP3={{X 1.0,Y 2.0,Z 4.0,A 0.0,B 0.0,C 0.0,S 'B110',T 'B000000'}}
  DECL E6POS TABLE[3]
  TABLE[1]={{X 5.0,Y 6.0,Z 7.0,A 0.0,B 0.0,C 0.0,{E6POS_TAIL}}}
  DECL FDAT FP1={{TOOL_NO 1,BASE_NO 1,IPO_FRAME #BASE,POINT2[] " ",TQ_STATE FALSE}}
  DECL CHAR LABEL[8]
  DECL BOOL DONE_FLAG=TRUE
ENDDAT
"""
    report = krl_check.check_file(write_program(tmp_path, src, dat))
    assert report.ok, report.errors
    program = report.program
    assert program.routines == ("cell", "HELPER_SUB")
    kinds = [m.kind for m in program.motions]
    assert kinds == ["PTP", "PTP", "CIRC", "CIRC", "LIN", "PTP", "LIN_REL", "LIN", "LIN"]
    assert program.motions[2].auxiliary == "XP2" and program.motions[2].target_type == "POS"
    assert program.motions[4].values == {"X": 100.0, "Y": -20.5, "Z": 3.0}
    assert program.motions[5].target_type == "AXIS"
    statement_kinds = [s.kind for s in program.statements]
    for kind in ("INTERRUPT DECL", "IF", "ELSE", "ENDIF", "FOR", "ENDFOR", "WHILE", "ENDWHILE", "LOOP",
                 "EXIT", "ENDLOOP", "REPEAT", "UNTIL", "SWITCH", "CASE", "DEFAULT", "ENDSWITCH",
                 "TRIGGER", "HALT", "GOTO", "label", "CONTINUE", "BRAKE", "RETURN"):
        assert kind in statement_kinds, kind
    assert "UNTIL I>=3" in [s.text for s in program.statements]
    assert program.declarations["GAIN"].is_const and program.declarations["RUNS"].is_global
    assert program.declarations["FP1"].value["IPO_FRAME"] == "#BASE"


def test_parameters_and_array_targets(tmp_path):
    src = """\
DEF CELL( )
  DECL INT K
  K=2
  MOVE_TO(XP1)
  LIN TABLE[1]
  LIN TABLE[K]
  LIN TABLE[3]
END

DEF MOVE_TO(GOAL:IN)
  DECL E6POS GOAL
  PTP GOAL
END
"""
    dat = f"""\
DEFDAT CELL
DECL E6POS XP1={{X 800.0,Y 0.0,Z 400.0,A 0.0,B 90.0,C 0.0,{E6POS_TAIL}}}
DECL E6POS TABLE[3]
TABLE[1]={{X 5.0,Y 6.0,Z 7.0,A 0.0,B 0.0,C 0.0,{E6POS_TAIL}}}
DECL INT COUNTER
ENDDAT
"""
    report = krl_check.check_file(write_program(tmp_path, src, dat))
    assert report.ok, report.errors
    first, by_variable, third = (m for m in report.program.motions if m.target.startswith("TABLE"))
    assert first.frame.is_close(Frame.from_kuka(5, 6, 7, 0, 0, 0)) and first.target == "TABLE[1]"
    assert by_variable.values is None and third.values is None and third.target_type == "E6POS"
    bad = krl_check.check_file(write_program(tmp_path / "bad", src.replace("LIN TABLE[3]", "LIN COUNTER[3]"), dat))
    assert bad.errors == [f"{tmp_path / 'bad' / 'CELL.src'}:7:7: motion target COUNTER[3] is INT, "
                          f"not a position (FRAME, POS, E6POS, AXIS or E6AXIS)"]


def test_expressions_follow_kukas_operator_priorities():
    src = krl_check.parse_src_text("DEF P( )\nDECL REAL R\nR=1+2*3\nR=(1+2)*3\nR=-2*3+10/4\nR=-2*3+10.0/4\nR=7/2\nEND\n", "P.src")
    assert src.errors == []
    values = [krl_check.constant_value(value) for _, value, _ in src.assignments]
    assert values == [7, 9, -6 + 2, -6 + 2.5, 3]     # INT / INT is an INT in KRL
    # comparisons bind loosest: "A AND B == C" is "(A AND B) == C"
    (_, value, _), = krl_check.parse_src_text("DEF P( )\nX=A AND B==C\nEND\n").assignments
    assert value.kind == "binary" and value.value == "==" and value.args[0].value == "AND"


# --- broken programs -------------------------------------------------------------------------------
CASES = [
    # id, (old, new) in .src, (old, new) in .dat, file with the error, marker, message
    ("undeclared point", ("LIN XP2 C_DIS", "LIN XP9 C_DIS"), None, "src", "XP9",
     "motion target XP9 is not declared"),
    ("unterminated IF", ("PTP XP1\n", "IF $IN[1] THEN\nPTP XP1\n"), None, "src", "IF $IN",
     "IF without ENDIF (reached 'END' at 13:1)"),
    ("bad number", None, ("X 810.0,", "X 810.0.5,"), "dat", "810.0.5", "bad number '810.0.5'"),
    ("bad exponent", None, ("Z 400.0,A 20.0", "Z 4E,A 20.0"), "dat", "4E", "bad number '4E'"),
    ("name too long", ("PTP XP1", "PTP XP1_WITH_A_NAME_MUCH_TOO_LONG"),
     ("E6POS XP1=", "E6POS XP1_WITH_A_NAME_MUCH_TOO_LONG="), "dat", "XP1_WITH",
     "has 29 characters; KRL allows at most 24"),
    ("DEF name", ("DEF CELL( )", "DEF CELL2( )"), None, "src", "CELL2",
     "DEF CELL2 does not match the file name CELL.src"),
    ("DEFDAT name", None, ("DEFDAT CELL", "DEFDAT CELL2"), "dat", "CELL2",
     "DEFDAT CELL2 does not match the program name CELL"),
    ("declaration after a statement", ("$VEL.CP=0.2\n", "$VEL.CP=0.2\nDECL REAL R\n"), None, "src",
     "DECL REAL", "declaration after the first statement"),
    ("initial value in the .src", ("DECL INT I", "DECL INT I=3"), None, "src", "=3",
     "a .src declaration cannot give an initial value"),
    ("incomplete E6POS", None, ("C 0.0,E1 0.0,E2 0.0,E3 0.0,E4 0.0,E5 0.0,E6 0.0}\nDECL POS",
                                "C 0.0,E1 0.0,E2 0.0,E3 0.0,E4 0.0,E5 0.0}\nDECL POS"), "dat", "XP2",
     "XP2: E6POS value lacks E6"),
    ("S without T", None, (",S 6,T 'H2A'", ",S 6"), "dat", "XP3", "gives S or T alone"),
    ("unknown field", None, ("A 0.0,B -90.0", "Q 0.0,B -90.0"), "dat", "XP3", "POS has no field Q"),
    ("speed too high", ("$VEL.CP=0.2", "$VEL.CP=5.0"), None, "src", "$VEL.CP=|5.0",
     "$VEL.CP = 5 m/s is outside (0, 3]"),
    ("C_PTP on LIN", ("LIN XP2 C_DIS", "LIN XP2 C_PTP"), None, "src", "C_PTP", "LIN takes C_DIS"),
    ("LIN to axis values", ("LIN XP3", "LIN XAX"),
     ("ENDDAT", "DECL E6AXIS XAX={A1 0.0,A2 -90.0,A3 90.0,A4 0.0,A5 0.0,A6 0.0," + E6POS_TAIL + "}\nENDDAT"),
     "src", "XAX", "LIN needs a Cartesian target"),
    ("not a position", ("PTP XP1", "PTP I"), None, "src", "PTP |I", "is INT, not a position"),
    ("unbalanced fold", (";ENDFOLD\n", ""), None, "src", ";FOLD INI", ";FOLD without ;ENDFOLD"),
    ("missing module", ("LIN XP3\n", "LIN XP3\nCELL_1( )\n"), None, "src", "CELL_1",
     "subprogram CELL_1 is not defined here"),
    ("stray ENDIF", ("LIN XP3\n", "LIN XP3\nENDIF\n"), None, "src", "ENDIF", "ENDIF without IF"),
    ("missing THEN", ("PTP XP1\n", "IF $IN[1]\nPTP XP1\nENDIF\n"), None, "src", "IF $IN[1]|",
     "expected THEN after the IF condition, found end of line"),
    ("unexpected character", ("PTP XP1", "PTP XP1 @"), None, "src", "@", "unexpected character '@'"),
    ("unterminated string", None, ("DECL POS", 'DECL CHAR TXT[4]="abc\nDECL POS'), "dat", '"abc',
     "unterminated string"),
    ("keyword as a name", ("DECL INT I", "DECL INT LIN"), None, "src", "INT |LIN",
     "expected a variable name, found the keyword LIN"),
    ("INT out of range", ("$VEL.CP=0.2\n", "$VEL.CP=0.2\nI=99999999999\n"), None, "src", "99999999999",
     "INT 99999999999 is out of range"),
    ("REAL out of range", None, ("X 810.0", "X 1.0E99"), "dat", "1.0E99", "is not finite or out of range"),
    ("negative wait", ("LIN XP3\n", "LIN XP3\nWAIT SEC -1.5\n"), None, "src", "-1.5", "a wait cannot be negative"),
    ("duplicate declaration", None, ("DECL POS XP3", "DECL POS XP2"), "dat", "DECL POS |XP2", "already declared"),
    ("GLOBAL outside PUBLIC", None, ("DEFDAT CELL PUBLIC", "DEFDAT CELL\nDECL GLOBAL INT N=1"), "dat",
     "DECL GLOBAL", "GLOBAL declarations need DEFDAT ... PUBLIC"),
    ("statement in the .dat", None, ("ENDDAT", "PTP XP1\nENDDAT"), "dat", "PTP XP1",
     "only declarations belong in a .dat"),
    ("bit literal", None, ("'B010'", "'B012'"), "dat", "'B012'", "bad bit literal"),
]


def _case_params():
    for case in CASES:
        yield pytest.param(*case[1:], id=case[0])


@pytest.mark.parametrize("src_edit, dat_edit, where, marker, message", list(_case_params()))
def test_broken_programs_are_reported_at_the_right_place(tmp_path, src_edit, dat_edit, where, marker, message):
    src, dat = SRC, DAT
    if src_edit:
        assert src_edit[0] in src
        src = src.replace(src_edit[0], src_edit[1], 1)
    if dat_edit:
        assert dat_edit[0] in dat
        dat = dat.replace(dat_edit[0], dat_edit[1], 1)
    path = write_program(tmp_path, src, dat)
    report = krl_check.check_file(path)
    assert not report.ok
    line, column = position(src if where == "src" else dat, marker)
    file = path if where == "src" else path.with_suffix(".dat")
    expected = f"{file}:{line}:{column}: {message}"
    assert any(e.startswith(f"{file}:{line}:{column}: ") and message in e for e in report.errors), \
        f"expected {expected!r} in {report.errors}"
    assert report.lines() == report.errors


def test_missing_enddat_is_reported_at_the_end_of_the_file(tmp_path):
    dat = DAT.replace("ENDDAT\n", "")
    report = krl_check.check_file(write_program(tmp_path, dat=dat))
    last_line = len(dat.splitlines()) + 1          # the file ends with a newline
    assert report.errors == [f"{tmp_path / 'CELL.dat'}:{last_line}:1: end of file before ENDDAT "
                             f"(DEFDAT CELL at 2:1)"]


def test_missing_end_is_reported_at_def(tmp_path):
    report = krl_check.check_file(write_program(tmp_path, src=SRC.replace("END\n", "")))
    assert report.errors == [f"{tmp_path / 'CELL.src'}:3:1: DEF without END (reached end of file at 12:1)"]


def test_one_broken_line_does_not_hide_the_next(tmp_path):
    src = SRC.replace("PTP XP1\n", "PTP XP1 @\nLIN XP7\nWAIT FOR\n")
    report = krl_check.check_file(write_program(tmp_path, src=src))
    assert [e.split(": ", 1)[0].rsplit(":", 2)[1:] for e in report.errors] == [["9", "9"], ["10", "5"], ["11", "9"]]


# --- files -----------------------------------------------------------------------------------------
def test_missing_and_unreadable_files_are_errors_not_tracebacks(tmp_path):
    missing = krl_check.check_file(tmp_path / "NOPE.src")
    assert not missing.ok and missing.errors[0].startswith(f"{tmp_path / 'NOPE.src'}: cannot read")
    (tmp_path / "DIR.src").mkdir()
    assert not krl_check.check_file(tmp_path / "DIR.src").ok
    assert krl_check.check_file(tmp_path / "CELL.txt").errors == [f"{tmp_path / 'CELL.txt'}: expected a KRL .src file"]
    no_dat = krl_check.check_file(write_program(tmp_path / "nodat", dat=None))
    assert f"{tmp_path / 'nodat' / 'CELL.src'}: CELL.dat not found beside it" in no_dat.errors
    binary = tmp_path / "bin" / "CELL.src"
    binary.parent.mkdir()
    binary.write_bytes(b"\x00\xff\xfe DEF")
    (binary.parent / "CELL.dat").write_text(DAT)
    assert not krl_check.check_file(binary).ok


def test_called_modules_beside_the_file_are_checked_and_expanded(tmp_path):
    main = SRC.replace("LIN XP3\n", "LIN XP3\nCELL_1( )\n")
    write_program(tmp_path, main)
    module_src = "DEF cell_1( )\nLIN XP4\nEND\n"
    module_dat = f"DEFDAT CELL_1\nDECL E6POS XP4={{X 1.0,Y 2.0,Z 3.0,A 0.0,B 0.0,C 0.0,{E6POS_TAIL}}}\nENDDAT\n"
    (tmp_path / "cell_1.SRC").write_text(module_src)        # the controller ignores case
    (tmp_path / "cell_1.dat").write_text(module_dat)
    report = krl_check.check_file(tmp_path / "CELL.src")
    assert report.ok, report.errors
    assert [m.target for m in report.motions()] == ["XP1", "XP2", "XP3", "XP4"]
    assert report.lines() == ["OK CELL.src: 4 moves (1 PTP, 3 LIN, 0 CIRC), 4 points, 1 module called"]
    # an error inside the module is reported against the module's file
    (tmp_path / "cell_1.dat").write_text(module_dat.replace("ENDDAT\n", ""))
    broken = krl_check.check_file(tmp_path / "CELL.src")
    assert [e.split(":")[0] for e in broken.errors] == [str(tmp_path / "cell_1.dat")]
    # not following calls: the module is not opened
    assert krl_check.check_file(tmp_path / "CELL.src", follow_calls=False).ok


def test_parse_helpers_work_on_text():
    dat = krl_check.parse_dat_text(DAT, "CELL.dat")
    assert dat.errors == [] and dat.name == "CELL" and dat.public
    values = {d.name: d.value for d in dat.declarations}
    assert values["XP3"] == {"X": 820.0, "Y": 0.0, "Z": 400.0, "A": 0.0, "B": -90.0, "C": 0.0, "S": 6, "T": 42}
    src = krl_check.parse_src_text(SRC, "CELL.src")
    assert src.errors == [] and src.name == "CELL"
    assert [m[0] for m in src.motions] == ["PTP", "LIN", "LIN"]
    assert krl_check.parse_src_text("DEF X( )\nPTP P 1\nEND\n").errors == [
        (2, 7, "unexpected '1': expected the end of the line")]


def test_name_rules():
    assert krl_check.name_problem("XP1") is None
    assert "24" in krl_check.name_problem("A" * 25)
    assert "keyword" in krl_check.name_problem("Endfor")
    assert "$" in krl_check.name_problem("$MY_VAR")
    assert "digit" in krl_check.name_problem("1ST")


def test_cli_krl_check_exit_status(tmp_path, capsys):
    good = write_program(tmp_path / "good")
    assert cli.main(["krl", "check", str(good)]) == 0
    assert capsys.readouterr().out.startswith("OK CELL.src: 3 moves")
    bad = write_program(tmp_path / "bad", src=SRC.replace("LIN XP3", "LIN XP33"))
    assert cli.main(["krl", "check", str(bad)]) == 2
    assert "motion target XP33 is not declared" in capsys.readouterr().out
