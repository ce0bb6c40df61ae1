"""The KRL checker as the post-processor and the faces call it: ``check_file`` (a program with
its .dat) and ``check_path`` (a file or a controller backup folder). The checker itself lives in
:mod:`RemanuWorkbench.engine.krl` (grammar, model, checks); this module keeps its names here.
"""
from ..krl.check import (FileResult, KrlReport, TreeReport, check_file, check_path,
                         check_tree, known_names)
from ..krl.language import (BUILTIN_TYPES, CARTESIAN_TYPES, CONTEXT_WORDS, INT_MAX,
                            KEYWORDS, KNOWN_GLOBAL_POSITIONS, MAX_IO_INDEX, MAX_NAME_LENGTH,
                            MAX_TIMER_INDEX, MAX_VEL_CP_M_S, POSITION_FIELDS, REAL_MAX,
                            SYSTEM_POSITIONS, SYSTEM_SUBPROGRAMS, Assignment, Call, Declaration,
                            Expr, KrlProgram, Motion, Statement, constant_value, name_problem)
from ..krl.syntax import parse_module

__all__ = ["FileResult", "KrlReport", "TreeReport", "check_file", "check_path", "check_tree", "known_names",
           "BUILTIN_TYPES", "CARTESIAN_TYPES", "CONTEXT_WORDS", "INT_MAX", "KEYWORDS", "KNOWN_GLOBAL_POSITIONS",
           "MAX_IO_INDEX", "MAX_NAME_LENGTH", "MAX_TIMER_INDEX", "MAX_VEL_CP_M_S", "POSITION_FIELDS", "REAL_MAX",
           "SYSTEM_POSITIONS", "SYSTEM_SUBPROGRAMS", "Assignment", "Call", "Declaration", "Expr", "KrlProgram",
           "Motion", "Statement", "constant_value", "name_problem", "parse_module"]
