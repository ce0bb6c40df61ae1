"""Many jobs at once (``remanu batch``): job files -> one ``run`` each on a Dask cluster -> index.

In: job files (``remanu run`` keys) and an output folder DIR. Out: each job's ``run`` outputs in
DIR/<job file stem> (``<stem>-2``, ``<stem>-3``, ... for a stem met again; the job file's own
``out`` is not used, as with ``run --out``), written by the worker that ran it, and DIR/index.json
with one entry a job, in the order given (:data:`INDEX_KEYS`, and ``error`` for a job that failed).
A job is :func:`job.run_job` of :meth:`job.JobSpec.from_toml`, so its folder holds exactly what
``remanu run`` writes, and its exit status and error line are the ones ``run`` gives
(:func:`errors.stage_error`); one job's failure never stops the others. The document writer and
the B-rep reader ``run`` uses are the caller's (the command line hands in its own, as for
``run``): they go to the workers with each job, as references to their modules, so a worker
imports them itself; this module, in the engine, imports neither.

The jobs go to the workers as job file paths (absolute, as this machine sees them): on a real
cluster every worker must see the job files, the scans they name and DIR at the same paths (a
shared filesystem) and have the same RemanuWorkbench installed.

The default cluster is a Dask LocalCluster on this machine: worker processes with one thread
each, one per core (at most one per job). A job is CPU-bound, mostly single-threaded Python and
numpy, so jobs side by side in processes use the cores where threads would queue on the GIL; the
document (FreeCAD) and the report (pyplot) are not thread-safe, so one job at a time in a process
(:data:`_one_job_at_a_time` keeps to that on workers started with more threads); and a crash in a
native library ends only the job it hit (exit 1 for that job).
"""
from __future__ import annotations

import contextlib
import logging
import os
import threading
import time
import traceback
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Sequence

from . import job
from .errors import RemanuError, library_notices, one_line, stage_error

#: What index.json gives for every job (INTERFACE.md).
INDEX_KEYS = ("job", "exit_status", "out", "defects", "flatness_mm", "seconds", "worker")
#: A job's exit status in words, gravest last.
OUTCOMES = {0: "planned", 3: "not safe to run", 2: "bad input", 1: "internal failure"}

#: The jobs of one worker process run one after the other, whatever its thread count.
_one_job_at_a_time = threading.Lock()


@dataclass(frozen=True)
class JobResult:
    """One job as it ended. ``job``: the job file; ``exit_status``: what ``remanu run`` of it exits
    with; ``out``: its folder; ``defects``: how many it found and ``flatness_mm``: the predicted
    flatness after repair (summary.json's ``prediction.flatness_mm``), both None for a job that
    ended before its plan; ``seconds``: its wall time on ``worker`` (the Dask worker's address);
    ``error``: the one line ``remanu run`` prints for a failure (None otherwise); ``trace``: its
    traceback, only when asked for (never in the index)."""

    job: str
    exit_status: int
    out: str
    defects: int | None = None
    flatness_mm: float | None = None
    seconds: float = 0.0
    worker: str = ""
    error: str | None = None
    trace: str | None = None

    def to_json(self) -> dict:
        entry = {key: getattr(self, key) for key in INDEX_KEYS}
        if self.error is not None:
            entry["error"] = self.error
        return entry

    def summary_line(self) -> str:
        where = f"{self.seconds:.1f} s on {self.worker or 'no worker'}"
        if self.error is not None:
            return f"{self.job}: exit {self.exit_status}: {self.error} ({where})"
        return (f"{self.job}: exit {self.exit_status}, {OUTCOMES[self.exit_status]}: {self.defects} defect(s), "
                f"predicted flatness "
                f"{self.flatness_mm:.3f} mm ({where}) -> {self.out}")


@dataclass(frozen=True)
class BatchOutcome:
    results: list          # JobResult, in the order the job files were given
    index: Path

    @property
    def exit_status(self) -> int:
        return batch_exit_status([r.exit_status for r in self.results])


def batch_exit_status(statuses: Sequence[int]) -> int:
    """The batch's exit status from its jobs': 0 when every job exits 0, else the gravest one
    present: 1 (an internal failure), then 2 (bad input), then 3 (a plan not safe to run)."""
    return next((status for status in (1, 2, 3) if status in statuses), 0)


def job_folders(job_files: Sequence, out: Path) -> list[Path]:
    """Each job's output folder: ``out``/<job file stem>; a stem met again gets ``-2``, ``-3``, ..."""
    taken, folders = set(), []
    for job_file in job_files:
        stem = Path(job_file).stem
        name, k = stem, 2
        while name in taken:
            name, k = f"{stem}-{k}", k + 1
        taken.add(name)
        folders.append(Path(out) / name)
    return folders


def local_worker_count(jobs: int) -> int:
    """Worker processes of the default local cluster: one per core this process may use, at most
    one per job."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, min(jobs, cores))


def run_batch(job_files: Sequence, out: Path = Path("remanu-batch"), scheduler: str = "local",
              workers: int | None = None, debug: bool = False,
              report: Callable[[str], None] = lambda s: None,
              document_writer: job.DocumentWriter | None = None,
              brep_reader: job.BrepReader | None = None) -> BatchOutcome:
    """Run every job file on a Dask cluster and write ``out``/index.json when all have ended.

    ``scheduler``: "local" (a LocalCluster of ``workers`` processes, default
    :func:`local_worker_count`) or the address of a running ``dask scheduler`` ("tcp://host:8786";
    how long to wait for it is Dask's ``distributed.comm.timeouts.connect``). ``report`` gets one
    line a job as each ends, then one for the batch. ``debug``: library warnings and Dask's logs
    shown, and each failed job's traceback in its ``trace``. ``document_writer``, ``brep_reader``:
    as :func:`job.run_job` takes them, for every job (module-level functions: a worker imports them)."""
    job_files = [str(j) for j in job_files]
    if not job_files:
        raise RemanuError("batch: no job file given")
    out = Path(out)
    folders = job_folders(job_files, out)
    sources = [str(Path(j).resolve()) for j in job_files]     # the paths the workers read
    results: list = [None] * len(job_files)
    with _client(scheduler, workers, len(job_files), debug) as client:
        from distributed import as_completed

        out.mkdir(parents=True, exist_ok=True)     # once there is a cluster to write into it
        futures = {client.submit(run_one, source, str(folder.resolve()), debug, document_writer, brep_reader,
                                 pure=False): i
                   for i, (source, folder) in enumerate(zip(sources, folders))}
        for future in as_completed(futures):
            i = futures[future]
            try:
                result = future.result()
            except Exception as exc:    # the worker died under the job, or its result did not come back
                result = _failed(sources[i], exc, 0.0, "", debug)
            results[i] = replace(result, job=job_files[i], out=str(folders[i]))
            report(results[i].summary_line())
    index = out / "index.json"
    job.write_json_atomic(index, [r.to_json() for r in results])
    outcome = BatchOutcome(results=results, index=index)
    counts = {status: sum(r.exit_status == status for r in results) for status in OUTCOMES}
    report(f"{len(results)} job(s): " + ", ".join(f"{n} {OUTCOMES[s]}" for s, n in counts.items() if n)
           + f"; index {index} (exit {outcome.exit_status})")
    return outcome


def run_one(job_file: str, out: str, debug: bool = False, document_writer: job.DocumentWriter | None = None,
            brep_reader: job.BrepReader | None = None) -> JobResult:
    """``remanu run JOB_FILE --out OUT`` in this process (a Dask worker), with ``document_writer``
    and ``brep_reader`` as :func:`job.run_job` takes them: never raises; a failure is a JobResult
    with the exit status and the line ``run`` gives for it."""
    with _one_job_at_a_time:
        t0 = time.perf_counter()
        try:
            with library_notices(shown=debug):
                spec = job.JobSpec.from_toml(Path(job_file)).with_out(Path(out))
                outcome = job.run_job(spec, document_writer=document_writer, brep_reader=brep_reader)
        except Exception as exc:
            return _failed(job_file, exc, time.perf_counter() - t0, _worker_address(), debug)
        seconds = time.perf_counter() - t0
    the_plan = outcome.plan
    return JobResult(job=job_file, exit_status=outcome.exit_status, out=out,
                     defects=len(the_plan.inspection.defects),
                     flatness_mm=the_plan.prediction_json()["flatness_mm"],
                     seconds=round(seconds, 3), worker=_worker_address())


def _failed(job_file: str, error: Exception, seconds: float, worker: str, debug: bool) -> JobResult:
    """The JobResult of ``error`` escaping the job, as ``remanu run`` reports it (stage "run", on
    the job file)."""
    failure = stage_error("run", error, job_file)
    return JobResult(job=job_file, exit_status=failure.exit_status, out="", seconds=round(seconds, 3),
                     worker=worker, error=one_line(failure),
                     trace="".join(traceback.format_exception(failure)) if debug else None)


def _worker_address() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except ValueError:      # not in a worker (run_one called directly)
        return "this process"


@contextlib.contextmanager
def _client(scheduler: str, workers: int | None, jobs: int, debug: bool):
    """A Dask client of a local cluster (started here, closed on leaving) or of the scheduler at
    ``scheduler``."""
    from distributed import Client, LocalCluster

    if workers is not None and workers < 1:
        raise RemanuError(f"--workers: expected at least 1 worker, got {workers}")
    if scheduler in (None, "", "local"):
        # Dask's nanny starts each worker with OMP_NUM_THREADS=1 (and the BLAS ones): one core each.
        # No memory limit: a job takes what it takes under `run`; a worker the nanny stopped at a
        # share of the memory would be retried, then reported failed, where `run` succeeds.
        with LocalCluster(n_workers=workers or local_worker_count(jobs), threads_per_worker=1, processes=True,
                          memory_limit=0, dashboard_address=None,
                          silence_logs=logging.WARNING if debug else logging.CRITICAL) as cluster, \
                Client(cluster) as client:
            yield client
        return
    if workers is not None:
        raise RemanuError(f"--workers is for the local cluster; the workers of {scheduler} are the "
                          "`dask worker` processes started for it")
    try:
        client = Client(scheduler)
    except (OSError, ValueError) as exc:
        raise RemanuError(f"--scheduler {scheduler}: no Dask scheduler there ({one_line(exc)})") from None
    with client:
        yield client
