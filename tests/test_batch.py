"""`remanu batch`: job files on a Dask cluster. Each job's folder holds what `remanu run` of the
same job file writes (summary.json equal but for its timings), index.json lists every job in the
order given, a bad job is exit 2 in the index while the others complete, an internal failure is
exit 1 for its job only. Four small generated jobs on a local cluster of 2 workers, run beside
the same jobs one by one with `remanu run` (about a minute on 2 cores)."""
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from RemanuWorkbench.cli import main
from RemanuWorkbench.engine import batch, cloud, job
from RemanuWorkbench.engine.errors import RemanuError
from RemanuWorkbench.engine.frames import Frame
from RemanuWorkbench.engine.sample import FlatPocket, scan_plate

# Given in this order (relative to the batch's folder); "other/a" repeats the stem of "a".
JOBS = {"a": "jobs/a.toml", "missing": "jobs/missing.toml", "b": "jobs/b.toml", "a-2": "jobs/other/a.toml"}
PLANNED = ("a", "b", "a-2")


def _pocket_scan(path, size, seed):
    """A 80 x 60 mm plate with one pocket of ``size`` (mm), 20 000 points in a random pose."""
    pocket = FlatPocket((0.0, 0.0), size, corner_radius=3.0, depth=1.2)
    pts, _ = scan_plate((pocket,), (80.0, 60.0), 20_000, 0.02, 0.0, np.random.default_rng(seed))
    pose = Frame.from_rt(Rotation.random(random_state=seed).as_matrix(), [200.0, -50.0, 400.0])
    cloud.write_ply(path, pose.apply(pts))


def _write_jobs(root: Path) -> None:
    (root / "jobs" / "other").mkdir(parents=True)
    _pocket_scan(root / "jobs" / "a.ply", (30.0, 16.0), seed=3)
    _pocket_scan(root / "jobs" / "b.ply", (24.0, 20.0), seed=5)
    # `out` in a job file is not used by the batch (as with `run --out`).
    (root / JOBS["a"]).write_text('scan = "a.ply"\nnominal = "plane"\nout = "elsewhere"\n')
    (root / JOBS["b"]).write_text('scan = "b.ply"\nnominal = "plane"\npattern = "one_way"\nname = "PART_B"\n')
    (root / JOBS["a-2"]).write_text('scan = "../a.ply"\nnominal = "plane"\nbase = "5000,0,0,0,0,0"\n')  # out of reach
    (root / JOBS["missing"]).write_text('scan = "nowhere.ply"\n')


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """The batch by the CLI in its own process, and meanwhile (the two share the cores) each
    planned job file by `remanu run` here, one after the other."""
    root = tmp_path_factory.mktemp("batch")
    _write_jobs(root)
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "RemanuWorkbench.cli", "batch", *JOBS.values(),
                             "--workers", "2", "--out", "out"], cwd=root, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    single = {name: main(["run", str(root / JOBS[name]), "--out", str(root / "single" / name)]) for name in PLANNED}
    stdout, stderr = proc.communicate(timeout=600)
    index = json.loads((root / "out" / "index.json").read_text())
    return SimpleNamespace(root=root, status=proc.returncode, stdout=stdout, stderr=stderr, single=single,
                           index=dict(zip(JOBS, index)), entries=index, seconds=time.perf_counter() - t0)


def _summary(folder: Path) -> dict:
    s = json.loads((folder / "summary.json").read_text())
    assert s.pop("timings_s")
    return s


def test_index_lists_every_job_in_the_order_given(run):
    assert [e["job"] for e in run.entries] == list(JOBS.values())
    for name, entry in run.index.items():
        assert set(entry) == set(batch.INDEX_KEYS) | ({"error"} if name == "missing" else set())
        assert entry["out"] == f"out/{name}"         # the stem, and "a-2" for the second "a"
    assert [run.index[n]["exit_status"] for n in JOBS] == [0, 2, 0, 3]
    assert run.status == 2                           # a bad input beats an unsafe plan
    # Two worker processes shared the four jobs.
    assert len({e["worker"] for e in run.entries}) == 2
    assert all(e["worker"].startswith("tcp://127.0.0.1:") for e in run.entries)


def test_each_job_writes_what_run_writes(run):
    for name in PLANNED:
        entry, folder, alone = run.index[name], run.root / "out" / name, run.root / "single" / name
        assert entry["exit_status"] == run.single[name]
        summary = _summary(folder)
        assert summary == _summary(alone)
        assert sorted(p.name for p in folder.iterdir()) == sorted(p.name for p in alone.iterdir())
        assert sorted(summary["files"]) == sorted(p.name for p in folder.iterdir())
        # The FreeCAD document too: FreeCAD works inside the worker processes.
        assert "repair.FCStd" in summary["files"] and (folder / "repair.FCStd").read_bytes()[:2] == b"PK"
        assert entry["defects"] == len(summary["defects"]) == 1
        assert entry["flatness_mm"] == summary["prediction"]["flatness_mm"] > 0
        assert 0 < entry["seconds"] < run.seconds
    for name, program in (("a", "REPAIR"), ("b", "PART_B")):
        for ext in (".src", ".dat"):
            assert (run.root / "out" / name / (program + ext)).read_bytes() == \
                (run.root / "single" / name / (program + ext)).read_bytes()
    assert not list((run.root / "out" / "a-2").glob("*.src"))       # not safe: no program
    assert run.index["a-2"]["exit_status"] == 3 and _summary(run.root / "out" / "a-2")["robot"]["reachable"] is False
    assert _summary(run.root / "out" / "a") != _summary(run.root / "out" / "b")
    assert not (run.root / "jobs" / "elsewhere").exists()


def test_a_bad_job_is_exit_2_in_the_index_and_writes_nothing(run):
    entry = run.index["missing"]
    missing = run.root / "jobs" / "nowhere.ply"
    assert entry["exit_status"] == 2 and entry["error"] == f"{missing}: no such file"
    assert entry["defects"] is None and entry["flatness_mm"] is None
    assert not (run.root / "out" / "missing").exists()


def test_one_line_a_job_as_it_ends_and_no_traceback(run):
    lines = run.stdout.splitlines()
    assert len(lines) == len(JOBS) + 1
    assert sorted(line.split(":")[0] for line in lines[:-1]) == sorted(JOBS.values())
    assert lines[-1].startswith("4 job(s): 2 planned, 1 not safe to run, 1 bad input; index out/index.json")
    assert f"{run.root / 'jobs' / 'nowhere.ply'}: no such file" in next(li for li in lines if "missing" in li)
    assert run.stderr == ""


def test_batch_exit_status_is_the_gravest():
    assert batch.batch_exit_status([0, 0, 0]) == 0
    assert batch.batch_exit_status([0, 3, 0]) == 3
    assert batch.batch_exit_status([3, 2, 0]) == 2
    assert batch.batch_exit_status([2, 1, 3, 0]) == 1


def test_job_folders_are_unique():
    folders = batch.job_folders(["x/a.toml", "y/a.toml", "a-2.toml", "b.toml", "z/a.toml"], Path("D"))
    assert folders[:2] == [Path("D/a"), Path("D/a-2")]
    assert len(set(folders)) == 5 and all(f.parent == Path("D") for f in folders)


@pytest.fixture
def thread_cluster():
    """A cluster of one in-process worker of 2 threads (they share this process, and its
    monkeypatches)."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None) as cluster:
        yield cluster.scheduler_address


def test_one_job_at_a_time_in_a_worker_process(tmp_path, monkeypatch, capsys, thread_cluster):
    """FreeCAD and pyplot are not thread-safe: a worker started with more threads still runs its
    jobs one after the other."""
    spans = []

    def run_job(spec, **options):
        t0 = time.monotonic()
        time.sleep(0.3)
        spans.append((t0, time.monotonic()))
        raise RemanuError(f"{spec.scan}: stopped here")

    monkeypatch.setattr(job, "run_job", run_job)
    jobs = []
    for name in ("one", "two", "three"):
        jobs.append(tmp_path / f"{name}.toml")
        jobs[-1].write_text(f'scan = "{name}.ply"\n')
    assert main(["batch", *map(str, jobs), "--scheduler", thread_cluster, "--out", str(tmp_path / "out")]) == 2
    spans.sort()
    assert len(spans) == 3 and all(end <= start for (_, end), (start, _) in zip(spans, spans[1:]))
    assert capsys.readouterr().err == ""


_REAL_RUN_ONE = batch.run_one


def _run_one_on_a_lost_worker(job_file, out, debug=False, *faces):
    """batch.run_one, but the worker is lost under "lost.toml" (the job's future fails). At module
    level: Dask pickles it by name. ``faces``: the document writer and B-rep reader, passed on."""
    if job_file.endswith("lost.toml"):
        raise RuntimeError("worker lost")
    return _REAL_RUN_ONE(job_file, out, debug, *faces)


def test_an_internal_failure_is_exit_1_for_its_job_only(tmp_path, monkeypatch, capsys, thread_cluster):
    for name in ("boom", "lost", "missing"):
        (tmp_path / f"{name}.toml").write_text(f'scan = "{name}.ply"\n')
    real_run_job = job.run_job

    def run_job(spec, **options):                  # a bug inside the engine, on one job
        if spec.scan.name == "boom.ply":
            raise ZeroDivisionError("float division by zero")
        return real_run_job(spec, **options)

    monkeypatch.setattr(job, "run_job", run_job)
    monkeypatch.setattr(batch, "run_one", _run_one_on_a_lost_worker)
    jobs = [str(tmp_path / f"{name}.toml") for name in ("boom", "lost", "missing")]
    assert main(["batch", *jobs, "--scheduler", thread_cluster, "--out", str(tmp_path / "out")]) == 1
    boom, lost, missing = json.loads((tmp_path / "out" / "index.json").read_text())
    assert boom["exit_status"] == 1 and boom["error"] == (f"internal error in stage 'run' on {jobs[0]}: "
                                                          "ZeroDivisionError: float division by zero")
    assert lost["exit_status"] == 1 and "RuntimeError: worker lost" in lost["error"] and lost["worker"] == ""
    assert missing["exit_status"] == 2 and missing["error"] == f"{tmp_path / 'missing.ply'}: no such file"
    captured = capsys.readouterr()
    assert captured.err == "" and len(captured.out.splitlines()) == 4
    # --debug: each failed job's traceback on stderr.
    assert main(["batch", jobs[0], "--scheduler", thread_cluster, "--out", str(tmp_path / "out"), "--debug"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("Traceback") and "ZeroDivisionError: float division by zero" in err
    assert "InternalError: internal error in stage 'run'" in err


def test_a_running_dask_scheduler_and_worker(tmp_path, capsys):
    """The README's cluster: `dask scheduler` and `dask worker ADDRESS` started by hand."""
    dask = Path(sys.executable).with_name("dask")
    scheduler_file = tmp_path / "scheduler.json"
    started = [subprocess.Popen([str(dask), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                 "--scheduler-file", str(scheduler_file)],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 60
        while not scheduler_file.is_file() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(scheduler_file.read_text())["address"]
        started.append(subprocess.Popen([str(dask), "worker", address, "--nthreads", "1", "--no-dashboard"],
                                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        job_file = tmp_path / "job.toml"
        job_file.write_text('scan = "gone.ply"\n')
        status = main(["batch", str(job_file), "--scheduler", address, "--out", str(tmp_path / "out")])
    finally:
        for p in started:
            p.terminate()
            p.wait(timeout=30)
    captured = capsys.readouterr()
    assert status == 2, captured.out + captured.err
    (entry,) = json.loads((tmp_path / "out" / "index.json").read_text())
    assert entry["exit_status"] == 2 and entry["error"] == f"{tmp_path / 'gone.ply'}: no such file"
    assert entry["worker"].startswith("tcp://127.0.0.1:") and entry["worker"] != address
    assert captured.err == "" and len(captured.out.splitlines()) == 2


def test_no_scheduler_at_the_address_is_exit_2_with_one_line(tmp_path):
    job_file = tmp_path / "job.toml"
    job_file.write_text('scan = "part.ply"\n')
    env = dict(os.environ, DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT="1s")
    proc = subprocess.run([sys.executable, "-m", "RemanuWorkbench.cli", "batch", str(job_file),
                           "--scheduler", "tcp://127.0.0.1:9", "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 2
    assert proc.stderr.startswith("remanu: --scheduler tcp://127.0.0.1:9: no Dask scheduler there")
    assert len(proc.stderr.splitlines()) == 1 and proc.stdout == ""
    assert not (tmp_path / "out").exists()


def test_workers_is_for_the_local_cluster(tmp_path, capsys):
    job_file = tmp_path / "job.toml"
    job_file.write_text('scan = "part.ply"\n')
    assert main(["batch", str(job_file), "--scheduler", "tcp://127.0.0.1:9", "--workers", "2"]) == 2
    assert "--workers is for the local cluster" in capsys.readouterr().err
    assert main(["batch", str(job_file), "--workers", "0", "--out", str(tmp_path / "out")]) == 2
    assert "--workers: expected at least 1" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
