"""KRL checker on real programs: acceptance of the valid files, deliberate breakages, and the
time for a 300-module tree.

Run `python benches/krl_corpus.py` first (it fills benches/.krl-corpus/). Each repository is
checked as one tree (`remanu krl check DIR`); a file counts as valid unless
tests/data/krl/verdicts.csv, the hand classification, says it is genuinely invalid. Prints the
acceptance rate of the valid files, whether every invalid one is rejected at its line, how many
breakages of valid programs are caught at the right line (a block's closing word removed: the
error is at its opener; a line's last ')' removed: the error is on that line), truncations that
raise (there must be none), and the time to check the largest 300 modules as one tree.
"""
from __future__ import annotations

import csv
import random
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from RemanuWorkbench.engine.krl import check, syntax  # noqa: E402

CORPUS = Path(__file__).with_name(".krl-corpus")
VERDICTS = ROOT / "tests" / "data" / "krl" / "verdicts.csv"


def verdicts() -> dict[str, tuple[str, int]]:
    with open(VERDICTS, newline="", encoding="utf-8") as handle:
        rows = csv.DictReader(line for line in handle if not line.startswith("#"))
        return {row["path"]: (row["expected"], int(row["line"])) for row in rows}


_CLOSER = re.compile(r"^\s*(ENDIF|ENDFOR|ENDWHILE|ENDLOOP|ENDSWITCH)\b", re.I)
_OPENER = {"ENDIF": "IF", "ENDFOR": "FOR", "ENDWHILE": "WHILE", "ENDLOOP": "LOOP", "ENDSWITCH": "SWITCH"}


def _opener_lines(lines: list[str], closer_index: int) -> set[int]:
    """Lines (from 1) of the block word that the closer at ``closer_index`` closes and of the
    blocks of the same word around it (with one closer gone, which of them lacks it cannot be
    told from the text), found with a stack of first words, independently of the checker."""
    word = _OPENER[_CLOSER.match(lines[closer_index]).group(1).upper()]
    depth, found = 0, set()
    for i in range(closer_index - 1, -1, -1):
        first = re.split(r"[\s(;]", lines[i].strip().upper() + " ", maxsplit=1)[0]
        if first == "END" + word:
            depth += 1
        elif first == word:
            if depth == 0:
                found.add(i + 1)
            else:
                depth -= 1
    return found


def breakages(valid_sources: list[Path], rounds: int = 1, seed: int = 12, verbose: bool = False) -> None:
    """Break valid programs on purpose and count the breakages caught at the right line."""
    rng = random.Random(seed)
    caught = {"closer": [0, 0], "parenthesis": [0, 0]}
    crashes = truncations = 0
    with tempfile.TemporaryDirectory() as tmp:
        for source in valid_sources:
            text = source.read_bytes().decode("latin-1")
            lines = re.split(r"\r\n|\r|\n", text)        # as the checker counts lines
            target = Path(tmp) / source.name               # alone: no module beside it
            closers = [i for i, line in enumerate(lines) if _CLOSER.match(line)]
            parens = [i for i, line in enumerate(lines) if ")" in line.split(";")[0] and '"' not in line]
            for kind, candidates in (("closer", closers), ("parenthesis", parens)):
                for index in rng.sample(candidates, min(rounds, len(candidates))):
                    broken = list(lines)
                    if kind == "closer":
                        expected = _opener_lines(lines, index)
                        broken[index] = ""
                    else:
                        code = broken[index].split(";")[0]
                        cut = code.rindex(")")
                        broken[index] = code[:cut] + code[cut + 1:]
                        expected = {index + 1}
                    if not expected:
                        continue
                    target.write_text("\n".join(broken) + "\n", encoding="latin-1")
                    report = check.check_path(target)
                    errors = {p[0] for f in report.files if f.path == str(target)
                              for p in f.problems if p[3] == "error"}
                    caught[kind][0] += bool(expected & errors)
                    caught[kind][1] += 1
                    if not expected & errors and verbose:
                        print(f"not caught: {kind} {source}:{index + 1} expected {sorted(expected)}, "
                              f"errors at {sorted(errors)}")
            for cut in rng.sample(range(len(text) + 1), min(5, len(text) + 1)):
                target.write_text(text[:cut], encoding="latin-1")
                truncations += 1
                try:
                    check.check_path(target)
                except Exception as exc:   # noqa: BLE001 - counted: there must be none
                    crashes += 1
                    print(f"crash on {source} cut at {cut}: {exc!r}")
            target.unlink()
    for kind, (hit, total) in caught.items():
        print(f"breakage '{kind}': {hit}/{total} caught at the right line")
    print(f"truncated files: {truncations}, tracebacks: {crashes}")


def undefined_names(trees: list[Path], per_tree: int = 10, seed: int = 12) -> None:
    """In each complete tree (one with its $config.dat), rename one use of a declared variable in
    user programs to a name declared nowhere; the error must be at that line and column."""
    rng = random.Random(seed)
    hit = total = 0
    for tree in trees:
        files = check.module_files(tree)
        if not any(p.name.lower() == "$config.dat" for p in files):
            continue
        paths = [p for p in files if p.suffix.lower() == ".src" and not check.is_kuka_module(p)]
        modules = {p: check.read_module(p) for p in files}
        scope = check.Scope(complete=True)
        for module in modules.values():
            scope.add_module(module)
        for path in rng.sample(paths, min(per_tree, len(paths))):
            module = modules[path]
            uses = [r for routine in module.routines for r in routine.references
                    if not r.routine and not r.name.startswith("$") and r.name in routine.local_names]
            if not uses:
                continue
            use = rng.choice(uses)
            text = path.read_bytes().decode("latin-1")
            lines = re.split(r"\r\n|\r|\n", text)
            line = lines[use.line - 1]
            lines[use.line - 1] = line[:use.column - 1] + "ZZ_NOWHERE_7" + line[use.column - 1 + len(use.text):]
            with tempfile.TemporaryDirectory() as tmp:
                broken = Path(tmp) / path.name
                broken.write_text("\n".join(lines), encoding="latin-1")
                dat = path.with_suffix(".dat")
                checker = check.ModuleChecker(check.read_module(broken),
                                              modules.get(dat) if dat in modules else None, scope, 3.0)
                checker.run()
            errors = {(p[1], p[2]) for p in checker.problems if p[4] == "error"}
            hit += (use.line, use.column) in errors
            total += 1
    print(f"breakage 'undefined variable' (complete trees): {hit}/{total} caught at the right line:col")


def main() -> int:
    if not CORPUS.is_dir():
        print("no corpus: run benches/krl_corpus.py first", file=sys.stderr)
        return 2
    truth = verdicts()
    valid = accepted = invalid = caught = 0
    start = time.perf_counter()
    for repo in sorted(p for p in CORPUS.iterdir() if p.is_dir()):
        report = check.check_tree(repo)
        for result in report.files:
            key = str(Path(result.path).relative_to(CORPUS))
            expected = truth.get(key)
            if expected is None:
                valid += 1
                accepted += result.ok
                if not result.ok:
                    print(f"false rejection: {key}: {next(p for p in result.problems if p[3] == 'error')}")
            else:
                invalid += 1
                lines = {p[0] for p in result.problems if p[3] == "error"}
                caught += expected[1] in lines
                if expected[1] not in lines:
                    print(f"missed: {key} line {expected[1]}")
    elapsed = time.perf_counter() - start
    valid_sources = [p for p in sorted(CORPUS.rglob("*")) if p.suffix.lower() in (".src", ".sub")
                     and str(p.relative_to(CORPUS)) not in truth]
    print(f"valid files accepted: {accepted}/{valid} = {100.0 * accepted / max(valid, 1):.1f} %")
    print(f"invalid files rejected at their line: {caught}/{invalid}")
    print(f"whole corpus ({valid + invalid} files, {len(list(CORPUS.iterdir()))} trees): {elapsed:.1f} s")

    breakages(valid_sources, verbose="-v" in sys.argv)
    undefined_names(sorted(p for p in CORPUS.iterdir() if p.is_dir()))

    # a 300-module tree: the 300 largest .src of the corpus with their .dat, in one folder tree
    sources = sorted((p for p in CORPUS.rglob("*") if p.suffix.lower() in (".src", ".sub")),
                     key=lambda p: -p.stat().st_size)[:300]
    with tempfile.TemporaryDirectory() as tmp:
        for i, src in enumerate(sources):
            folder = Path(tmp) / f"M{i:03d}"
            folder.mkdir()
            shutil.copy(src, folder / src.name)
            dat = src.with_suffix(".dat")
            if dat.is_file():
                shutil.copy(dat, folder / dat.name)
        syntax._parse_line.cache_clear()
        start = time.perf_counter()
        report = check.check_tree(tmp)
        elapsed = time.perf_counter() - start
        lines = sum(len(p.read_bytes().splitlines()) for p in Path(tmp).rglob("*") if p.is_file())
    print(f"300-module tree ({len(report.files)} files, {lines} lines): {elapsed:.2f} s (cold parse cache)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
