"""Benchmark (not a test): `plan` and `inspect` at scanner resolution, stage by stage, with peak
memory, beside baselines measured in the same run on the same files.

Scans: the sample plate (two grooves) generated at each size (default 0.5, 1, 2, 5, 10 M points,
binary PLY). For each size:

* ``remanu plan`` (job.run_job: everything plan writes, FreeCAD document included), seconds per
  stage (summary.json's ``timings_s``), wall time and peak resident memory.
* ``remanu inspect`` (job.inspect) beside **the Open3D chain** a user would write by hand: read,
  voxel grid 0.25 mm, statistical outlier removal (16, 3.0), normals (16 neighbours), RANSAC
  plane, point-to-plane distances.
* cloud-to-mesh distance (C2M) of every scan point to the plate's top face (a 1 mm triangle
  grid): ours (``MeshNominal.signed_deviation``), Open3D's ``RaycastingScene.compute_distance``,
  and CloudCompare's command line (``CloudCompare -SILENT -AUTO_SAVE OFF -O scan -O mesh
  -c2m_dist``; Debian package ``cloudcompare``; its own distance time and its whole run).
* ``--before DIR``: ``plan`` and ``inspect`` also run with the engine of another checkout (e.g.
  ``git worktree add /tmp/before <commit>``), and the ratios after/before are printed.

Each measured run is its own process, so its peak memory (``ru_maxrss``) is its own.

    .venv/bin/python benches/bench_scale.py [--points 500000 1000000 ...] [--before DIR] [--no-c2m]
"""
from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve()
CHECKOUT = HERE.parent.parent


def peak_mb(who=resource.RUSAGE_SELF) -> float:
    return resource.getrusage(who).ru_maxrss / 1024.0


# --- workers (each runs in a fresh process) ---------------------------------------------------------
def work_plan(scan: str, out: str) -> dict:
    from RemanuWorkbench.engine import job
    from RemanuWorkbench.gui.document import write_repair_document

    t0 = time.perf_counter()
    outcome = job.run_job(job.JobSpec.from_options(scan=Path(scan), out=Path(out)),
                          document_writer=write_repair_document)
    wall = time.perf_counter() - t0
    summary = json.loads((Path(out) / "summary.json").read_text())
    return {"stages": summary.get("timings_s", {}), "total": wall, "peak_mb": peak_mb(),
            "exit": outcome.exit_status, "defects": [(d["volume_mm3"], d["max_depth_mm"]) for d in summary["defects"]],
            "krl": (Path(out) / "REPAIR.src").exists()}


def work_inspect(scan: str) -> dict:
    from RemanuWorkbench.engine import job

    timings: dict = {}
    t0 = time.perf_counter()
    inspection = job.inspect(job.JobSpec(scan=Path(scan)), timings=timings)
    total = time.perf_counter() - t0
    return {"stages": timings, "total": total, "peak_mb": peak_mb(),
            "defects": [(round(d.volume_mm3, 1), round(d.max_depth_mm, 3)) for d in inspection.defects]}


def work_open3d(scan: str) -> dict:
    import open3d as o3d

    stages = {}
    t0 = time.perf_counter()
    pcd = o3d.io.read_point_cloud(scan)
    stages["read"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    pcd = pcd.voxel_down_sample(0.25)
    stages["reduce"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    pcd, _ = pcd.remove_statistical_outlier(16, 3.0)
    stages["clean"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(16))
    model, _ = pcd.segment_plane(distance_threshold=0.2, ransac_n=3, num_iterations=2000)
    stages["nominal"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    distance = np.asarray(pcd.points) @ np.asarray(model[:3]) + model[3]
    stages["defects"] = time.perf_counter() - t0
    return {"stages": stages, "total": sum(stages.values()), "peak_mb": peak_mb(),
            "check": float(np.abs(distance).mean())}


def work_c2m_ours(scan: str, mesh: str) -> dict:
    from RemanuWorkbench.engine import cloud, mesh_nominal

    stages = {}
    t0 = time.perf_counter()
    points = cloud.read_cloud(scan).points
    stages["read"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    nominal = mesh_nominal.fit_mesh_nominal(points, mesh, registered=True, source=scan)
    stages["nominal"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    w = nominal.signed_deviation(points)
    stages["distance"] = time.perf_counter() - t0
    return {"stages": stages, "total": sum(stages.values()), "peak_mb": peak_mb(),
            "mean_abs": float(np.nanmean(np.abs(w)))}


def work_c2m_open3d(scan: str, mesh: str) -> dict:
    import open3d as o3d

    stages = {}
    t0 = time.perf_counter()
    points = np.asarray(o3d.io.read_point_cloud(scan).points, np.float32)
    triangles = o3d.t.geometry.TriangleMesh.from_legacy(o3d.io.read_triangle_mesh(mesh))
    stages["read"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(triangles)
    d = scene.compute_distance(o3d.core.Tensor(points)).numpy()
    stages["distance"] = time.perf_counter() - t0
    return {"stages": stages, "total": sum(stages.values()), "peak_mb": peak_mb(), "mean_abs": float(np.mean(d))}


def work_cloudcompare(scan: str, mesh: str) -> dict:
    """CloudCompare's C2M run from this (fresh) process, so its peak memory is its own."""
    exe = shutil.which("CloudCompare")
    if exe is None:
        return {"missing": True}
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    t0 = time.perf_counter()
    out = subprocess.run([exe, "-SILENT", "-AUTO_SAVE", "OFF", "-O", scan, "-O", mesh, "-c2m_dist"],
                         capture_output=True, text=True, env=env, timeout=3600)
    wall = time.perf_counter() - t0
    log = out.stdout + out.stderr
    distance = sum(float(t) for t in re.findall(r"\[ComputeDistances\] Time: ([0-9.]+) s", log))
    approx = sum(float(t) for t in re.findall(r"\[computeApproxDistances\] Time: ([0-9.]+) s", log))
    mean = re.findall(r"Mean distance = ([-0-9.e]+)", log)
    return {"wall": wall, "distance": distance + approx, "peak_mb": peak_mb(resource.RUSAGE_CHILDREN),
            "mean": float(mean[-1]) if mean else float("nan"), "status": out.returncode}


def plate_mesh(case, spacing_mm: float = 1.0):
    """The sample plate's top face as a triangle grid (scanner frame), ``spacing_mm`` apart."""
    import trimesh

    from RemanuWorkbench.engine.sample import PLATE_SIZE_MM

    lx, ly = PLATE_SIZE_MM[:2]
    nx, ny = int(lx / spacing_mm) + 1, int(ly / spacing_mm) + 1
    x, y = np.meshgrid(np.linspace(-lx / 2, lx / 2, nx), np.linspace(-ly / 2, ly / 2, ny))
    vertices = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    index = np.arange(nx * ny).reshape(ny, nx)
    a, b, c, d = index[:-1, :-1].ravel(), index[:-1, 1:].ravel(), index[1:, 1:].ravel(), index[1:, :-1].ravel()
    faces = np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return trimesh.Trimesh(case.plate_in_scanner.apply(vertices), faces, process=False)


def work_make(n_points: str, scan: str, mesh: str) -> dict:
    """The sample plate's scan (binary PLY) and its top face as a mesh, written to the paths."""
    from RemanuWorkbench.engine import cloud, sample

    case = sample.make_sample(n_points=int(n_points))
    cloud.write_ply(scan, case.points)
    plate_mesh(case).export(mesh)
    return {"points": len(case.points)}


WORKERS = {"plan": work_plan, "inspect": work_inspect, "open3d": work_open3d, "c2m_ours": work_c2m_ours,
           "c2m_open3d": work_c2m_open3d, "cloudcompare": work_cloudcompare, "make": work_make}


def run_worker(name: str, *args, engine: Path = CHECKOUT) -> dict:
    """``name`` in a fresh process, importing RemanuWorkbench from the checkout ``engine``."""
    env = dict(os.environ, PYTHONPATH=str(engine))
    out = subprocess.run([sys.executable, str(HERE), "--worker", name, *args], capture_output=True, text=True,
                         env=env, cwd=str(engine))
    if out.returncode != 0:
        raise RuntimeError(f"{name} ({engine}) failed: {out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


# --- driver ------------------------------------------------------------------------------------------
PLAN_STAGES = ("read", "markers", "segment", "reduce", "clean", "nominal", "defects", "layers_beads_prediction",
               "robot", "surface", "post", "report", "document")


def _ratio(a: float, b: float) -> str:
    return f"{a / b:.2f}" if b else "-"


def bench(n_points: int, folder: Path, before: Path | None, c2m: bool) -> dict:
    # Linux keeps a process's peak memory across exec: the driver stays small (the data are made
    # in a worker), so each worker's peak is its own.
    scan, mesh = folder / f"scan_{n_points}.ply", folder / "plate_top.ply"
    made = run_worker("make", str(n_points), str(scan), str(mesh))
    runs = {"after": CHECKOUT} | ({"before": before} if before else {})
    plans = {k: run_worker("plan", str(scan), str(folder / f"plan_{k}_{n_points}"), engine=e) for k, e in runs.items()}
    inspects = {k: run_worker("inspect", str(scan), engine=e) for k, e in runs.items()}
    chain = run_worker("open3d", str(scan))

    print(f"\n== {made['points']:,} points ({scan.stat().st_size / 2**20:.0f} MB binary PLY) ==")
    head = "".join(f"{k + ' s':>10}" for k in plans)
    print(f"{'plan stage':<26}{head}{'after/before' if before else '':>14}")
    for stage in PLAN_STAGES:
        values = [plans[k]["stages"].get(stage) for k in plans]
        if all(v is None for v in values):
            continue
        cells = "".join(f"{v if v is not None else 0.0:>10.2f}" for v in values)
        tail = _ratio(values[0] or 0.0, values[1] or 0.0) if before else ""
        print(f"{stage:<26}{cells}{tail:>14}")
    cells = "".join(f"{plans[k]['total']:>10.2f}" for k in plans)
    tail = _ratio(plans["after"]["total"], plans["before"]["total"]) if before else ""
    print(f"{'plan wall (target < 20 s at 5 M)':<26}{cells}{tail:>14}")
    print("peak memory MB: " + ", ".join(f"{k} {plans[k]['peak_mb']:.0f}" for k in plans) + " (target <= 1024 at 5 M)")
    for k in plans:
        print(f"  {k}: exit {plans[k]['exit']}, KRL written: {plans[k]['krl']}, defects (volume mm3, depth mm): "
              f"{plans[k]['defects']}")

    ours = inspects["after"]
    print(f"{'inspect stage':<14}{'remanu s':>10}{'open3d chain s':>16}{'ratio':>8}")
    for stage in ("read", "segment", "reduce", "clean", "nominal", "defects"):
        a, b = ours["stages"].get(stage, 0.0), chain["stages"].get(stage, 0.0)
        print(f"{stage:<14}{a:>10.3f}{b:>16.3f}{_ratio(a, b):>8}")
    print(f"{'total':<14}{ours['total']:>10.3f}{chain['total']:>16.3f}{_ratio(ours['total'], chain['total']):>8}"
          "   (target <= 1.0)")
    if before:
        print(f"inspect before {inspects['before']['total']:.2f} s, after/before "
              f"{_ratio(ours['total'], inspects['before']['total'])}")
    print(f"peak memory: inspect {ours['peak_mb']:.0f} MB, open3d chain {chain['peak_mb']:.0f} MB")
    row = {"points": made["points"], "plan": plans, "inspect": inspects, "chain": chain}
    if not c2m:
        return row
    c2m_ours = run_worker("c2m_ours", str(scan), str(mesh))
    c2m_o3d = run_worker("c2m_open3d", str(scan), str(mesh))
    cc = run_worker("cloudcompare", str(scan), str(mesh))
    print(f"{'C2M distance':<26}{'distance s':>11}{'whole run s':>12}{'peak MB':>9}{'mean |d| mm':>13}")
    print(f"{'remanu MeshNominal':<26}{c2m_ours['stages']['distance']:>11.3f}{c2m_ours['total']:>12.3f}"
          f"{c2m_ours['peak_mb']:>9.0f}{c2m_ours['mean_abs']:>13.4f}")
    print(f"{'open3d RaycastingScene':<26}{c2m_o3d['stages']['distance']:>11.3f}{c2m_o3d['total']:>12.3f}"
          f"{c2m_o3d['peak_mb']:>9.0f}{c2m_o3d['mean_abs']:>13.4f}")
    if cc.get("missing"):
        print("CloudCompare: not installed (apt-get install cloudcompare)")
    else:
        print(f"{'CloudCompare -c2m_dist':<26}{cc['distance']:>11.3f}{cc['wall']:>12.3f}{cc['peak_mb']:>9.0f}"
              f"{cc['mean']:>13.4f}   (exit {cc['status']}; its mean is of signed distances)")
        print(f"ratio remanu / CloudCompare: distance {_ratio(c2m_ours['stages']['distance'], cc['distance'])}, "
              f"whole run {_ratio(c2m_ours['total'], cc['wall'])}")
    row.update(c2m={"ours": c2m_ours, "open3d": c2m_o3d, "cloudcompare": cc})
    return row


def table(rows: list[dict], before: bool) -> None:
    print("\n== summary ==")
    head = f"{'points':>11}{'plan s':>9}{'plan MB':>9}"
    if before:
        head += f"{'before s':>10}{'before MB':>10}{'speed-up':>9}"
    head += f"{'inspect s':>11}{'o3d chain s':>13}{'ratio':>7}"
    print(head)
    for r in rows:
        after = r["plan"]["after"]
        line = f"{r['points']:>11,}{after['total']:>9.1f}{after['peak_mb']:>9.0f}"
        if before:
            b = r["plan"]["before"]
            line += f"{b['total']:>10.1f}{b['peak_mb']:>10.0f}{b['total'] / after['total']:>9.1f}"
        i, c = r["inspect"]["after"]["total"], r["chain"]["total"]
        line += f"{i:>11.2f}{c:>13.2f}{i / c:>7.2f}"
        print(line)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, nargs="+", default=[500_000, 1_000_000, 2_000_000, 5_000_000, 10_000_000])
    ap.add_argument("--before", type=Path, help="a checkout whose engine to measure beside this one")
    ap.add_argument("--no-c2m", action="store_true", help="leave out the cloud-to-mesh comparison")
    ap.add_argument("--keep", type=Path, help="write the scans and outputs here and keep them")
    ap.add_argument("--worker")
    ap.add_argument("args", nargs="*")
    a = ap.parse_args()
    if a.worker:
        print(json.dumps(WORKERS[a.worker](*a.args)))
        return
    folder = a.keep or Path(tempfile.mkdtemp(prefix="remanu-bench-scale-"))
    folder.mkdir(parents=True, exist_ok=True)
    before = a.before.resolve() if a.before else None
    try:
        rows = [bench(n, folder, before, not a.no_c2m) for n in a.points]
        table(rows, before is not None)
    finally:
        if not a.keep:
            shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
