"""Progress on long work: the engine announces its stages (engine.progress); the command line
shows them on stderr only when stderr is a terminal and --quiet is not given."""
import json
import os
import pty
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from RemanuWorkbench.engine import cloud, job, progress
from RemanuWorkbench.engine.sample import FlatPocket, scan_plate


@pytest.fixture(scope="module")
def scan(tmp_path_factory):
    points, _ = scan_plate((FlatPocket((10.0, 0.0), (20.0, 10.0), corner_radius=2.0, depth=1.0),),
                           (80.0, 60.0), 60_000, 0.02, 0.002, np.random.default_rng(2))
    path = tmp_path_factory.mktemp("progress") / "plate.ply"
    cloud.write_ply(path, points)
    return path


class Heard:
    def __init__(self):
        self.events = []

    def started(self, stage):
        self.events.append(("start", stage))

    def finished(self, stage, seconds):
        assert seconds >= 0
        self.events.append(("end", stage))


def test_a_listener_hears_every_stage_start_and_end_in_order(scan):
    heard = Heard()
    with progress.shown_by(heard):
        inspection = job.inspect(job.JobSpec(scan=scan))
    stages = [s for kind, s in heard.events if kind == "start"]
    assert [s for s in dict.fromkeys(stages)] == ["read", "segment", "reduce", "clean", "nominal", "defects"]
    assert set(inspection.timings) == set(stages)
    # Every start is followed by its own end before the next stage starts.
    assert all(a == ("start", s) and b == ("end", s)
               for (a, b), s in zip(zip(heard.events[::2], heard.events[1::2]), stages))
    # Gone once the block ends: nobody hears the next run.
    job.inspect(job.JobSpec(scan=scan))
    assert len([e for e in heard.events if e[0] == "start"]) == len(stages)


def _remanu(args, terminal: bool):
    """Run the command line in a fresh process with stderr a pseudo-terminal (or a pipe):
    (exit status, stdout, stderr)."""
    command = [sys.executable, "-m", "RemanuWorkbench.cli", *args]
    env = dict(os.environ, COLUMNS="100", TERM="xterm")
    if not terminal:
        out = subprocess.run(command, capture_output=True, text=True, env=env, timeout=300)
        return out.returncode, out.stdout, out.stderr
    leader, follower = pty.openpty()
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=follower, env=env, text=True)
    os.close(follower)
    chunks = []
    while True:
        try:
            data = os.read(leader, 65536)
        except OSError:         # the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    stdout = proc.stdout.read()
    proc.wait(timeout=300)
    os.close(leader)
    return proc.returncode, stdout, b"".join(chunks).decode("utf-8", "replace")


def test_the_command_line_shows_stages_on_a_terminal_only(scan):
    status, out, err = _remanu(["inspect", str(scan), "--json"], terminal=True)
    assert status == 0
    assert json.loads(out)["nominal"]["type"] == "plane"        # stdout stays clean JSON
    assert "fitting the nominal" in err and "reading the scan" in err
    status, out, err = _remanu(["inspect", str(scan), "--json", "--quiet"], terminal=True)
    assert status == 0 and "fitting the nominal" not in err
    status, out, err = _remanu(["inspect", str(scan), "--json"], terminal=False)
    assert status == 0 and err == ""
    assert Path(scan).exists()
