"""The real-KRL corpus: every .src/.sub/.dat of these public repositories at these commits,
copied into benches/.krl-corpus/OWNER+NAME/ (ignored by git) for bench_krl.py.

Needs a bare git mirror of each repository at /work/.mirror/OWNER+NAME/repo (or pass --mirrors
DIR with the same layout; `git clone --mirror https://github.com/OWNER/NAME DIR/OWNER+NAME/repo`
makes one). The files are read with `git show COMMIT:PATH`, so the copy is exactly that commit.
Licences: ros-industrial/kuka_experimental (repository Apache-2.0, files BSD-3-Clause headers) and
fzi-forschungszentrum-informatik/kuka_rsi_driver (BSD-3-Clause) are permissive; rawpython/
kukaKRLmagic is GPL-3.0; the controller backups and the other two state none. So nothing but the
kuka_experimental files is committed (tests/data/krl, see tests/data/SOURCES.md).
"""
from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

CORPUS = Path(__file__).with_name(".krl-corpus")
SUFFIXES = (".src", ".sub", ".dat")
# repository -> commit (HEAD of the snapshot read on 2026-12-17); number of KRL files
REPOSITORIES = {
    "Aleynikovich/Zinkerreka": "415730cd7dac90192520f5c1b54b3d51d3f4a435",          # 79, KR C4 backup
    "Aleynikovich/errekaSmartPal": "b1bf3f7a6b27a2d14ad41040c4e0e1cdeed39958",      # 66, KR C2/C4 backup
    "HugoDanielson/ChinaMilling": "04c963fece86c21dd117b7228a9f8dfd7158cfa2",       # 156, KR C4 milling cell
    "Naqiu06/KUKA-Robotics": "66cb2cd074c801bf5b5f12a127d944412192c607",            # 41, KR C4 backup
    "khrzysio/KRC4_test": "e8042ab5a504678183de1a983b8cf0e6c7b576c6",               # 158, KR C4 backup
    "luciagumbau228/TFG": "b840b128b3555da435b4f065513155c678fb7a91",               # 72, KR C4 backup
    "rawpython/kukaKRLmagic": "e4688741a7fe66fd22a0f3db7814e7813081b8a3",           # 35, backup + samples
    "ros-industrial/kuka_experimental": "e78bbd15edb2b39c9053ff3b963ef2947e10a531",  # 4, RSI/EKI drivers
    "fzi-forschungszentrum-informatik/kuka_rsi_driver": "c47d86f2b05ae6a88e149fbf10b54b10b028f703",  # 2, RSI
    "itk-thrivaldi/kuka_kvp_hw_interface": "9d9db82a77c2688f943939506e09be403d569fcd",  # 2, KukaVarProxy
    "Aleksey-Kostov/kuka-krl-examples": "64c5622ccf67350f61d983cda5ad4cd56061ba1e",  # 2, .dat examples
}


def fetch(mirrors: Path, target: Path = CORPUS) -> int:
    """Copy every KRL file of every repository; returns how many were written."""
    written = 0
    for repo, commit in REPOSITORIES.items():
        git_dir = mirrors / repo.replace("/", "+") / "repo"
        if not git_dir.is_dir():
            print(f"missing mirror {git_dir}: skipped {repo}", file=sys.stderr)
            continue
        names = subprocess.run(["git", f"--git-dir={git_dir}", "ls-tree", "-r", "--name-only", commit],
                               check=True, capture_output=True, text=True).stdout.splitlines()
        for name in names:
            if not name.lower().endswith(SUFFIXES):
                continue
            data = subprocess.run(["git", f"--git-dir={git_dir}", "show", f"{commit}:{name}"],
                                  check=True, capture_output=True).stdout
            out = target / repo.replace("/", "+") / name
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_bytes(data)
            written += 1
    return written


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mirrors", type=Path, default=Path("/work/.mirror"))
    args = parser.parse_args()
    print(f"{fetch(args.mirrors)} files in {CORPUS}")
