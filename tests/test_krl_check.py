"""The KRL checker: hand-made programs, good and broken, with the errors' exact line:column, and
real driver programs (tests/data/krl, read by hand: valid) broken on purpose. The real-backup
corpus and its hand classification (tests/data/krl/verdicts.csv) are measured by
benches/bench_krl.py, as the corpus itself may not be redistributed."""
import re
from pathlib import Path

import pytest

from RemanuWorkbench import cli
from RemanuWorkbench.engine.frames import Frame
from RemanuWorkbench.engine.krl import model, syntax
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


def parsed(text, path="P.src"):
    """The program model of one file's text (the grammar, then the model builder)."""
    return model.build_module(syntax.parse_module(text, path))


def test_expressions_follow_kukas_operator_priorities():
    src = parsed("DEF P( )\nDECL REAL R\nR=1+2*3\nR=(1+2)*3\nR=-2*3+10/4\nR=-2*3+10.0/4\nR=7/2\nEND\n")
    assert src.problems == []
    values = [krl_check.constant_value(value) for _, value, _ in src.assignments]
    assert values == [7, 9, -6 + 2, -6 + 2.5, 3]     # INT / INT is an INT in KRL
    # comparisons bind loosest: "A AND B == C" is "(A AND B) == C"
    (_, value, _), = parsed("DEF P( )\nX=A AND B==C\nEND\n").assignments
    assert value.kind == "binary" and value.value == "==" and value.args[0].value == "AND"


# --- broken programs -------------------------------------------------------------------------------
CASES = [
    # id, (old, new) in .src, (old, new) in .dat, file with the error, marker, message
    ("warning: undeclared point", ("LIN XP2 C_DIS", "LIN XP9 C_DIS"), None, "src", "XP9",
     "motion target XP9 is not declared"),
    ("unterminated IF", ("PTP XP1\n", "IF $IN[1] THEN\nPTP XP1\n"), None, "src", "IF $IN",
     "IF without ENDIF (reached 'END' at 13:1)"),
    ("bad number", None, ("X 810.0,", "X 810.0.5,"), "dat", "810.0.5", "bad number '810.0.5'"),
    ("bad exponent", None, ("Z 400.0,A 20.0", "Z 4E,A 20.0"), "dat", "4E", "bad number '4E'"),
    ("name too long", ("PTP XP1", "PTP XP1_WITH_A_NAME_MUCH_TOO_LONG"),
     ("E6POS XP1=", "E6POS XP1_WITH_A_NAME_MUCH_TOO_LONG="), "dat", "XP1_WITH",
     "has 29 characters; KRL allows at most 24"),
    ("warning: DEF name", ("DEF CELL( )", "DEF CELL2( )"), None, "src", "CELL2",
     "DEF CELL2 does not match the file name CELL.src"),
    ("warning: DEFDAT name", None, ("DEFDAT CELL", "DEFDAT CELL2"), "dat", "CELL2",
     "DEFDAT CELL2 does not match the program name CELL"),
    ("declaration after a statement", ("$VEL.CP=0.2\n", "$VEL.CP=0.2\nDECL REAL R\n"), None, "src",
     "DECL REAL", "declaration after the first statement"),
    ("initial value in the .src", ("DECL INT I", "DECL INT I=3"), None, "src", "=3",
     "a .src declaration cannot give an initial value"),
    ("warning: incomplete E6POS", None, ("C 0.0,E1 0.0,E2 0.0,E3 0.0,E4 0.0,E5 0.0,E6 0.0}\nDECL POS",
                                "C 0.0,E1 0.0,E2 0.0,E3 0.0,E4 0.0,E5 0.0}\nDECL POS"), "dat", "XP2",
     "XP2: E6POS value lacks E6"),
    ("warning: S without T", None, (",S 6,T 'H2A'", ",S 6"), "dat", "XP3", "gives S or T alone"),
    ("warning: unknown field", None, ("A 0.0,B -90.0", "Q 0.0,B -90.0"), "dat", "XP3", "POS has no field Q"),
    ("speed too high", ("$VEL.CP=0.2", "$VEL.CP=5.0"), None, "src", "$VEL.CP=|5.0",
     "$VEL.CP = 5 m/s is outside (0, 3]"),
    ("C_PTP on LIN", ("LIN XP2 C_DIS", "LIN XP2 C_PTP"), None, "src", "C_PTP", "LIN takes C_DIS"),
    ("LIN to axis values", ("LIN XP3", "LIN XAX"),
     ("ENDDAT", "DECL E6AXIS XAX={A1 0.0,A2 -90.0,A3 90.0,A4 0.0,A5 0.0,A6 0.0," + E6POS_TAIL + "}\nENDDAT"),
     "src", "XAX", "LIN needs a Cartesian target"),
    ("not a position", ("PTP XP1", "PTP I"), None, "src", "PTP |I", "is INT, not a position"),
    ("warning: unbalanced fold", (";ENDFOLD\n", ""), None, "src", ";FOLD INI", ";FOLD without ;ENDFOLD"),
    ("warning: missing module", ("LIN XP3\n", "LIN XP3\nCELL_1( )\n"), None, "src", "CELL_1",
     "subprogram or function CELL_1 is not defined here"),
    ("stray ENDIF", ("LIN XP3\n", "LIN XP3\nENDIF\n"), None, "src", "ENDIF", "ENDIF without IF"),
    ("missing THEN", ("PTP XP1\n", "IF $IN[1]\nPTP XP1\nENDIF\n"), None, "src", "IF $IN[1]|",
     "expected THEN after the IF condition, found end of line"),
    ("unexpected character", ("PTP XP1", "PTP XP1 @"), None, "src", "@", "unexpected character '@'"),
    ("unterminated string", None, ("DECL POS", 'DECL CHAR TXT[4]="abc\nDECL POS'), "dat", '"abc',
     "unterminated string"),
    ("keyword as a name", ("DECL INT I", "DECL INT LIN"), None, "src", "INT |LIN",
     "is a KRL keyword"),
    ("INT out of range", ("$VEL.CP=0.2\n", "$VEL.CP=0.2\nI=99999999999\n"), None, "src", "99999999999",
     "INT 99999999999 is out of range"),
    ("REAL out of range", None, ("X 810.0", "X 1.0E99"), "dat", "1.0E99", "is not finite or out of range"),
    ("negative wait", ("LIN XP3\n", "LIN XP3\nWAIT SEC -1.5\n"), None, "src", "-1.5", "a wait cannot be negative"),
    ("duplicate declaration", None, ("DECL POS XP3", "DECL POS XP2"), "dat", "DECL POS |XP2", "already declared"),
    ("GLOBAL outside PUBLIC", None, ("DEFDAT CELL PUBLIC", "DEFDAT CELL\nDECL GLOBAL INT N=1"), "dat",
     "DECL GLOBAL", "GLOBAL declarations need DEFDAT ... PUBLIC"),
    ("statement in the .dat", None, ("ENDDAT", "PTP XP1\nENDDAT"), "dat", "PTP XP1",
     "only declarations and array elements"),
    ("bit literal", None, ("'B010'", "'B012'"), "dat", "'B012'", "bad bit literal"),
]


def _case_params():
    # "warning: ..." cases: a single file cannot know the rest of the tree, or KRL compiles it
    for case in CASES:
        yield pytest.param(*case[1:], case[0].startswith("warning:"), id=case[0])


@pytest.mark.parametrize("src_edit, dat_edit, where, marker, message, warning", list(_case_params()))
def test_broken_programs_are_reported_at_the_right_place(tmp_path, src_edit, dat_edit, where, marker, message, warning):
    src, dat = SRC, DAT
    if src_edit:
        assert src_edit[0] in src
        src = src.replace(src_edit[0], src_edit[1], 1)
    if dat_edit:
        assert dat_edit[0] in dat
        dat = dat.replace(dat_edit[0], dat_edit[1], 1)
    path = write_program(tmp_path, src, dat)
    report = krl_check.check_file(path)
    line, column = position(src if where == "src" else dat, marker)
    file = path if where == "src" else path.with_suffix(".dat")
    expected = f"{file}:{line}:{column}: {message}"
    found = report.warnings if warning else report.errors
    assert any(e.startswith(f"{file}:{line}:{column}: ") and message in e for e in found), \
        f"expected {expected!r} in {found}"
    assert report.ok == warning
    if not warning:
        assert report.lines() == report.errors


def test_missing_enddat_is_reported_at_the_end_of_the_file(tmp_path):
    dat = DAT.replace("ENDDAT\n", "")
    report = krl_check.check_file(write_program(tmp_path, dat=dat))
    last_line = len(dat.splitlines()) + 1          # the file ends with a newline
    assert report.errors == [f"{tmp_path / 'CELL.dat'}:2:1: DEFDAT without ENDDAT "
                             f"(reached end of file at {last_line}:1)"]


def test_missing_end_is_reported_at_def(tmp_path):
    report = krl_check.check_file(write_program(tmp_path, src=SRC.replace("END\n", "")))
    assert report.errors == [f"{tmp_path / 'CELL.src'}:3:1: DEF without END (reached end of file at 12:1)"]


def test_one_broken_line_does_not_hide_the_next(tmp_path):
    src = SRC.replace("PTP XP1\n", "PTP XP1 @\nLIN XP7\nWAIT FOR\n")
    report = krl_check.check_file(write_program(tmp_path, src=src))
    assert [e.split(": ", 1)[0].rsplit(":", 2)[1:] for e in report.errors] == [["9", "9"], ["11", "9"]]
    # XP7 may be GLOBAL in a module we were not given: a warning at its place
    assert any(w.split(": ", 1)[0].endswith(":10:5") for w in report.warnings)


# --- files -----------------------------------------------------------------------------------------
def test_missing_and_unreadable_files_are_errors_not_tracebacks(tmp_path):
    missing = krl_check.check_file(tmp_path / "NOPE.src")
    assert not missing.ok and missing.errors[0].startswith(f"{tmp_path / 'NOPE.src'}: cannot read")
    (tmp_path / "DIR.src").mkdir()
    assert not krl_check.check_file(tmp_path / "DIR.src").ok
    assert krl_check.check_file(tmp_path / "CELL.txt").errors == [f"{tmp_path / 'CELL.txt'}: expected a KRL .src file"]
    no_dat = krl_check.check_file(write_program(tmp_path / "nodat", dat=None))
    assert f"{tmp_path / 'nodat' / 'CELL.src'}: CELL.dat not found beside it" in no_dat.warnings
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
    dat = parsed(DAT, "CELL.dat")
    assert dat.problems == [] and dat.name == "CELL" and dat.public
    values = {d.name: d.value for d in dat.declarations}
    assert values["XP3"] == {"X": 820.0, "Y": 0.0, "Z": 400.0, "A": 0.0, "B": -90.0, "C": 0.0, "S": 6, "T": 42}
    src = parsed(SRC, "CELL.src")
    assert src.problems == [] and src.name == "CELL"
    assert [m[0] for m in src.motions] == ["PTP", "LIN", "LIN"]
    assert [(p.line, p.column, p.message) for p in syntax.parse_module("DEF X( )\nPTP P 1\nEND\n").problems] == [
        (2, 7, "unexpected '1': expected an operator or an approximation (C_PTP, C_DIS, ...) or an enum value (#NAME) or the end of the line")]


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
    bad = write_program(tmp_path / "bad", src=SRC.replace("LIN XP3", "LIN XP3 C_PTP"))
    assert cli.main(["krl", "check", str(bad)]) == 2
    assert "LIN takes C_DIS, C_ORI or C_VEL, not C_PTP" in capsys.readouterr().out


# --- real files (tests/data/krl, from ros-industrial/kuka_experimental, Apache-2.0) ----------------
DATA = Path(__file__).parent / "data" / "krl"
REAL = ["ros_rsi.src", "kuka_eki_hw_interface.src"]


@pytest.mark.parametrize("name", REAL)
def test_real_driver_programs_pass(name):
    # truth: KUKA driver programs that run on controllers (read by hand: valid KRL)
    report = krl_check.check_file(DATA / name)
    assert report.ok, report.errors


@pytest.mark.parametrize("name", REAL)
def test_truncated_real_files_never_raise(tmp_path, name):
    text = (DATA / name).read_text(encoding="latin-1")
    heads = re.compile(r"^\s*(GLOBAL\s+)?DEF(FCT)?\s", re.I | re.M)
    ends = re.compile(r"^\s*END(FCT)?\s*(;.*)?$", re.I | re.M)
    for cut in range(0, len(text), max(1, len(text) // 80)):
        target = tmp_path / name
        target.write_text(text[:cut], encoding="latin-1")
        report = krl_check.check_path(target)        # must not raise, whatever the cut
        assert report.as_json()["total"] >= 1
        # truth: a cut that leaves a routine open (more DEF lines than END lines, counted with
        # two regular expressions) has lost that routine's END: always rejected
        if len(heads.findall(text[:cut])) > len(ends.findall(text[:cut])):
            assert not report.ok, cut


def _break(directory, name, old, new, *, last=False, config=False):
    """A copy of a real file with ``old`` replaced by ``new`` once (the last time with ``last``);
    with ``config`` the copy lies in a complete tree (a $config.dat beside it)."""
    text = (DATA / name).read_text(encoding="latin-1")
    assert old in text
    if last:
        head, _, tail = text.rpartition(old)
        broken = head + new + tail
    else:
        broken = text.replace(old, new, 1)
    directory.mkdir(parents=True, exist_ok=True)
    (directory / name).write_text(broken, encoding="latin-1")
    if config:
        (directory / "$config.dat").write_text("DEFDAT $CONFIG\nDECL INT CELL_COUNT=0\nENDDAT\n")
    return directory / name, broken


def _errors(report):
    """(line, column) of every error of the report (all files)."""
    return {(p[0], p[1]) for f in report.files for p in f.problems if p[3] == "error"}


def test_breakages_of_a_real_file_are_caught_at_the_right_place(tmp_path):
    # truth: each edit below breaks the (valid) driver program in exactly one place, found by hand
    # missing END: reported once, at the DEF line
    target, text = _break(tmp_path / "end", "ros_rsi.src", "\nEND", "\n", last=True)
    assert _errors(krl_check.check_path(target)) == {position(text, "DEF RSI_AxisCorr")}
    # removed ENDIF: the IF is reported, once, and nothing after it
    target, text = _break(tmp_path / "endif", "ros_rsi.src", "ENDIF\n", "\n")
    report = krl_check.check_path(target)
    assert _errors(report) == {position(text, "IF (ret <> RSIOK)")}
    assert [p[2].split(" (")[0] for f in report.files for p in f.problems if p[3] == "error"] == ["IF without ENDIF"]
    # unbalanced parenthesis: at the end of the line that lost its ')'
    target, text = _break(tmp_path / "paren", "ros_rsi.src", "RSI_ON(#ABSOLUTE)", "RSI_ON(#ABSOLUTE")
    line, column = position(text, "ret = RSI_ON(#ABSOLUTE")
    assert _errors(krl_check.check_path(target)) == {(line, column + len("ret = RSI_ON(#ABSOLUTE"))}
    # motion to an undeclared point, in a complete tree
    target, text = _break(tmp_path / "point", "ros_rsi.src", "PTP {A1 0, A2 -90, A3 90, A4 0, A5 90, A6 0}",
                          "PTP XNOWHERE", last=True, config=True)
    report = krl_check.check_path(target.parent)
    assert _errors(report) == {position(text, "PTP |XNOWHERE")}
    assert report.complete
    # use of an undefined variable, in a complete tree
    target, text = _break(tmp_path / "variable", "ros_rsi.src", "IF (ret <> RSIOK) THEN", "IF (ret <> RSI_STATUS) THEN",
                          config=True)
    assert _errors(krl_check.check_path(target.parent)) == {position(text, "ret <> |RSI_STATUS")}


def test_undefined_names_are_errors_in_a_complete_tree(tmp_path):
    # a tree with its $config.dat is complete: an unknown variable and an undeclared point are errors
    tree = tmp_path / "KRC" / "R1"
    write_program(tree / "Program", SRC.replace("LIN XP3\n", "LIN XP3\nLIN XP9\n$OUT[1]=MISSING_FLAG\n"))
    (tree / "System").mkdir(parents=True)
    (tree / "System" / "$config.dat").write_text("DEFDAT $CONFIG\nDECL INT CELL_COUNT=0\nENDDAT\n")
    report = krl_check.check_path(tmp_path)
    src = next(f for f in report.files if f.path.endswith("CELL.src"))
    errors = {(p[0], p[1], p[2].split(" ")[0]) for p in src.problems if p[3] == "error"}
    assert (12, 5, "motion") in errors and (13, 9, "MISSING_FLAG") in errors
    assert not report.ok and report.complete
    # the same program alone: warnings, the program is accepted
    alone = krl_check.check_file(tree / "Program" / "CELL.src")
    assert alone.ok and any("MISSING_FLAG" in w for w in alone.warnings)


def test_cli_krl_check_json_and_bad_path(tmp_path, capsys):
    import json
    good = write_program(tmp_path / "good")
    assert cli.main(["krl", "check", str(tmp_path / "good"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["accepted"] == out["total"] == 2 and all(f["ok"] for f in out["files"])
    del good
    (tmp_path / "empty").mkdir()
    (tmp_path / "notes.txt").write_text("DEF X( )\nEND\n")
    for bad, message in ((tmp_path / "nope", "no such file or folder"), (tmp_path / "empty", "no KRL module"),
                         (tmp_path / "notes.txt", "expected a KRL .src, .sub or .dat file or a folder")):
        assert cli.main(["krl", "check", str(bad)]) == 2
        captured = capsys.readouterr()
        assert captured.out == "" and captured.err.count("\n") == 1 and message in captured.err, captured


def test_the_constructs_real_cells_use_are_accepted():
    # truth: tests/data/krl/constructs/CONS.src/.dat, written by hand from the KSS 8.x syntax of
    # each construct that the old checker rejected in real files (issue 12's list)
    path = DATA / "constructs" / "CONS.src"
    assert path.read_bytes().startswith(b"\xef\xbb\xbf")                  # a UTF-8 BOM
    report = krl_check.check_file(path)
    assert report.ok, report.errors
    # the fold the editor left open is a warning, and the only one
    assert [w.split(": ", 1)[1] for w in report.warnings] == [";FOLD without ;ENDFOLD"]
    program = report.program
    assert [m.kind for m in program.motions] == [
        "PTP", "PTP", "LIN", "LIN_REL", "LIN_REL", "PTP_REL", "CIRC", "SPTP", "SLIN", "SCIRC",
        "SPL", "SLIN", "SCIRC", "LIN", "LIN"]
    approximations = {m.line: m.approximation for m in program.motions}
    assert approximations[19] == ("C_DIS",) and approximations[21] == ("C_DIS", "C_DIS")
    assert program.motions[0].frame.is_close(Frame.from_kuka(800, 0, 400, 0, 90, 0))
    assert program.routines == ("CONS", "HELPER", "FILL", "NAME_OF")
    # locals of the same name in several routines are not duplicates
    assert {d.name for d in program.declarations.values()} >= {"I", "COUNTS", "VALUES", "ROW", "TEXT", "TABLE"}
    kinds = {s.kind for s in program.statements}
    for kind in ("ON_ERROR_PROCEED", "CONFIRM", "ANIN", "ANOUT", "SWITCH", "CASE", "DEFAULT", "GOTO",
                 "label", "BRAKE", "SPLINE", "ENDSPLINE", "TRIGGER", "INTERRUPT DECL", "INTERRUPT", "RETURN"):
        assert kind in kinds, kind
    texts = [s.text for s in program.statements]
    assert "HELPER(COUNTS[],,N)" in texts and "FILL(GRID[1,],GRID[,])" in texts
    assert "BAS(#TOOL,N)" in texts             # a tool number in a variable is not an error


def test_omitted_arguments_and_open_arrays_in_the_model():
    module = parsed("DEF P( )\nHELPER(A[], , 3)\nX = F(B[1,], C[,])\nEND\n")
    (name, line, column), = module.calls
    assert (name, line, column) == ("HELPER", 2, 1)
    _, value, _ = module.assignments[0]
    assert value.kind == "call" and [a.kind for a in value.args] == ["index", "index"]
    assert [a.kind for a in value.args[0].args[1:]] == ["number", "empty"]
    assert [a.kind for a in value.args[1].args[1:]] == ["empty", "empty"]


@pytest.mark.parametrize("text, message, line, column", [
    ("DEFFCT INT F( )\nRETURN 1\nEND\n", "END closes the DEFFCT at 1:1: expected ENDFCT", 3, 1),
    ("DEF P( )\nENDFCT\n", "ENDFCT closes the DEF at 1:1: expected END", 2, 1),
    ("DEF P( )\nTODO\nEND\n", "'TODO' alone is not a statement", 2, 1),
    ("DEF P( )\nX = (1 + 2\nEND\n", "unexpected end of line: expected an operator or ')'", 2, 11),
    ("DEF P( )\nGOTO NOWHERE\nEND\n", "GOTO NOWHERE: no label NOWHERE: in P", 2, 6),
    ("DEF P( )\nPTP P1 C_SPL\nEND\n", "C_SPL approximates spline motions, not PTP", 2, 8),
    ("DEF P( )\nPTP P1 #BASE\nEND\n", "only a _REL motion takes #BASE or #TOOL", 2, 8),
    ("DEF P( )\nX = THEN + 1\nEND\n", "THEN is a keyword, not a name", 2, 5),
    ("DEF P( )\nDECL INT END_OF\nEND_OF = 1\nHALT\nEND\nDEF Q( )\nEND\nHALT\n", "expected DEF, found 'HALT'", 8, 1),
    ("DEF P( )\nX = " + "(" * 200 + "1" + ")" * 200 + "\nEND\n", "nested more than 150 levels", 2, 1),
])
def test_syntax_and_structure_errors(tmp_path, text, message, line, column):
    # truth: each text has exactly one error, at the place given (read by hand)
    path = tmp_path / "P.src"
    if "DEFFCT INT F" in text:
        path = tmp_path / "F.src"
    path.write_text(text)
    errors = [p for f in krl_check.check_path(path).files for p in f.problems if p[3] == "error"]
    assert [(e[0], e[1]) for e in errors] == [(line, column)] and message in errors[0][2], errors


def test_a_broken_declaration_does_not_cascade(tmp_path):
    # the DECL line does not parse: it is the one error; the uses of what it declared are not
    tree = tmp_path / "R1"
    broken = SRC.replace("DECL INT I", "DECL INT I,, J").replace("LIN XP3\n", "LIN XP3\nI = J + 1\n")
    write_program(tree, broken)
    (tree / "$config.dat").write_text("DEFDAT $CONFIG\nENDDAT\n")
    report = krl_check.check_path(tmp_path)
    errors = [(p[0], p[1]) for f in report.files for p in f.problems if p[3] == "error"]
    assert errors == [position(broken, "DECL INT I,|, J")] and report.complete


def test_many_warnings_do_not_hide_an_error(tmp_path):
    # 60 names from modules we were not given (60 warnings), then one real error at the end
    body = "".join(f"  VALUE_{i} = 1\n" for i in range(60))
    path = tmp_path / "MANY.src"
    path.write_text("DEF MANY( )\n" + body + "  PTP P1 @\nEND\n")
    report = krl_check.check_path(path)
    result = next(f for f in report.files if f.path == str(path))
    assert not result.ok and not report.ok
    errors = [p for p in result.problems if p[3] == "error"]
    assert [(e[0], e[1]) for e in errors] == [(62, 10)]
    assert sum(p[3] == "warning" for p in result.problems) >= 60
    assert report.lines()[0].startswith(f"{path}:62:10: error: ")


@pytest.mark.parametrize("broken_opener", ["IF $IN[1] AND THEN", "FOR I = 1 TO", "WHILE (", "SWITCH",
                                           "DEF CELL2(X:", "LOOP X"])
def test_a_block_whose_head_does_not_parse_is_one_error(tmp_path, broken_opener):
    # the head line is the one error: its block still opens, so its closing word pairs with it
    closers = {"IF": "ENDIF", "FOR": "ENDFOR", "WHILE": "ENDWHILE", "SWITCH": "ENDSWITCH", "LOOP": "ENDLOOP"}
    word = broken_opener.split()[0]
    if word == "DEF":
        src = SRC + f"\n{broken_opener}\nLIN XP1\nEND\n"
    else:
        src = SRC.replace("PTP XP1\n", f"{broken_opener}\nPTP XP1\n{closers[word]}\n")
    report = krl_check.check_file(write_program(tmp_path, src))
    assert len(report.errors) == 1, report.errors
    line = src.splitlines().index(broken_opener) + 1
    assert report.errors[0].split(": ", 1)[0].rsplit(":", 2)[1] == str(line)


def test_line_ends_dos_end_mark_and_submit_files(tmp_path):
    # CRLF lines and a trailing Ctrl-Z (old KR C files), and a .sub submit program (SPS.SUB style)
    (tmp_path / "OLD.src").write_bytes(b"DEF OLD( )\r\nDECL INT N\r\nN = 1\r\nEND\r\n\x1a")
    report = krl_check.check_file(tmp_path / "OLD.src")
    assert report.ok, report.errors
    (tmp_path / "SPS.sub").write_text("DEF SPS( )\nDECL INT TICKS\nLOOP\n  WAIT FOR NOT $IN[1]\n"
                                      "  TICKS = TICKS + 1\nENDLOOP\nEND\n")
    assert krl_check.check_file(tmp_path / "SPS.sub").ok
    # a .dat alone is checked as a data list
    (tmp_path / "ALONE.dat").write_text("DEFDAT ALONE PUBLIC\nDECL GLOBAL INT COUNT[2]\nCOUNT[1]=1\nENDDAT\n")
    report = krl_check.check_path(tmp_path / "ALONE.dat")
    assert report.ok and report.as_json()["total"] == 1
    for line in ("WAIT SEC 1", "COUNT=1"):
        (tmp_path / "ALONE.dat").write_text(f"DEFDAT ALONE PUBLIC\nDECL GLOBAL INT COUNT[2]\n{line}\nENDDAT\n")
        problems = krl_check.check_path(tmp_path / "ALONE.dat").files[0].problems
        assert [(p[0], p[1]) for p in problems] == [(3, 1)] and "only declarations" in problems[0][2]


@pytest.mark.parametrize("statement", [
    "TIME_BLOCK START", "TIME_BLOCK PART = 22.9", "TIME_BLOCK END = 9.0",
    "CONST_VEL START = +100 ONSTART", "CONST_VEL END = -20",
    "STOP WHEN PATH = -30 ONSTART IF $IN[77] == FALSE",
    "ASYPTP {E1 45.0}", "ASYCONT", "ASYSTOP", "ASYCANCEL 1",
    "RESUME", "BRAKE", "INTERRUPT OFF 3", "INTERRUPT DISABLE", "INTERRUPT ENABLE 21",
    "LIN XP1:{X 10.0}", "CIRC_REL {X 10.0}, {Y 10.0}", "SPTP_REL {A3 45.0} C_SPL",
    "$OUT_C[1] = TRUE", "$TIMER_STOP[1] = FALSE", "X = 5 B_AND 'B0011' B_OR 'H0F'",
    "WAIT FOR $IN[1] AND ($TIMER[1] > 100)", "PULSE($OUT[1], TRUE, 0.5)",
    "FOR I = 10 TO 1 STEP -1\nENDFOR", "REPEAT\nUNTIL NOT $IN[2]",
])
def test_statements_of_kss8_parse(statement):
    # truth: the statement forms of KSS 8.x KRL, written by hand
    module = syntax.parse_module(f"DEF P( )\n{statement}\nEND\n", "P.src")
    assert module.problems == []
    assert all(line.tree is not None for line in module.lines)


def test_the_hand_classification_names_corpus_files():
    # verdicts.csv is read by benches/bench_krl.py: each row names a file of a pinned repository,
    # a verdict, a line and the reason (the corpus itself is fetched, not committed)
    import csv
    import importlib.util
    spec = importlib.util.spec_from_file_location("krl_corpus", Path(__file__).parents[1] / "benches" / "krl_corpus.py")
    corpus = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(corpus)
    folders = {repo.replace("/", "+") for repo in corpus.REPOSITORIES}
    with open(DATA / "verdicts.csv", newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(line for line in handle if not line.startswith("#")))
    assert len(rows) >= 20
    for row in rows:
        assert row["path"].split("/", 1)[0] in folders, row
        assert row["path"].lower().endswith((".src", ".sub", ".dat")) and row["expected"] == "error"
        assert int(row["line"]) >= 1 and len(row["why"]) > 10
    assert len(corpus.REPOSITORIES) >= 5 and all(len(commit) == 40 for commit in corpus.REPOSITORIES.values())


def test_declared_types_resolve_like_names(tmp_path):
    # truth: E6PSO is a typo of E6POS (declared nowhere); DECL is a keyword; MODE_T is declared
    # GLOBAL in another module's .dat; FDAT comes from $config.dat
    tree = tmp_path / "R1"
    src = SRC.replace("DECL INT I", "DECL INT I\nDECL E6PSO TYPO\nDECL MODE_T M\nDECL FDAT F")
    write_program(tree / "Program", src)
    (tree / "Program" / "OTHER.dat").write_text("DEFDAT OTHER PUBLIC\nGLOBAL ENUM MODE_T FAST, SLOW\n"
                                                "GLOBAL DECL S_ROBOT[2]\nENDDAT\n")
    (tree / "System").mkdir(parents=True)
    (tree / "System" / "$config.dat").write_text("DEFDAT $CONFIG\nSTRUC FDAT INT TOOL_NO, BASE_NO\nENDDAT\n")
    report = krl_check.check_path(tmp_path)
    errors = sorted((Path(f.path).name, p[0], p[1], p[2]) for f in report.files for p in f.problems if p[3] == "error")
    assert errors == [("CELL.src", *position(src, "DECL |E6PSO"), "type E6PSO is not declared (STRUC or ENUM here, "
                       "GLOBAL in the tree, or KUKA's)"),
                      ("OTHER.dat", 3, 8, "DECL is a keyword, not a type")]
    # alone, the program cannot know the tree: the typo is a warning, and KUKA's FDAT is known
    alone = krl_check.check_file(tree / "Program" / "CELL.src")
    assert [w for w in alone.warnings if "type" in w] == [
        f"{tree / 'Program' / 'CELL.src'}:{position(src, 'DECL |E6PSO')[0]}:6: type E6PSO is not declared "
        f"(STRUC or ENUM here, GLOBAL in the tree, or KUKA's)",
        f"{tree / 'Program' / 'CELL.src'}:{position(src, 'DECL |MODE_T')[0]}:6: type MODE_T is not declared "
        f"(STRUC or ENUM here, GLOBAL in the tree, or KUKA's)"]
