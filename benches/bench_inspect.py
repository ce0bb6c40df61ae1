"""Benchmark (not a test): `inspect` on generated 1 M and 5 M point scans, stage by stage, with
peak memory, beside two baselines measured in the same run on the same files.

* "open3d primitives": the bare library calls that read / clean / nominal wrap (Open3D's PLY
  reader, statistical outlier removal, RANSAC plane) plus the point-to-plane distances in numpy.
* cloud-to-mesh distance (C2M) of every scan point to the nominal mesh (the plate's top face,
  tessellated at 1 mm): ours (``MeshNominal.signed_deviation``: exact closest point, float64
  refinement, sign, face-border test), Open3D's ``RaycastingScene.compute_distance``, and
  CloudCompare's command line (``CloudCompare -SILENT -O scan.ply -O mesh.ply -c2m_dist``,
  its own reported distance time and the whole run including its file reading; run with
  ``-AUTO_SAVE OFF`` so no result file is written).

Each measured run is its own process, so the peak resident memory (``ru_maxrss``) is that run's.

    .venv/bin/python benches/bench_inspect.py [--points 1000000 5000000]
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


def peak_mb(who=resource.RUSAGE_SELF) -> float:
    return resource.getrusage(who).ru_maxrss / 1024.0


# --- workers (each runs in a fresh process) ---------------------------------------------------------
def work_inspect(scan: str) -> dict:
    from RemanuWorkbench.engine import job

    timings: dict = {}
    t0 = time.perf_counter()
    inspection = job.inspect(job.JobSpec(scan=Path(scan)), timings=timings)
    total = time.perf_counter() - t0
    return {"stages": timings, "total": total, "defects": len(inspection.defects), "peak_mb": peak_mb()}


def work_open3d(scan: str) -> dict:
    import open3d as o3d

    stages = {}
    t0 = time.perf_counter()
    pcd = o3d.io.read_point_cloud(scan)
    stages["read"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    pcd, _ = pcd.remove_statistical_outlier(16, 3.0)
    stages["clean"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    model, _ = pcd.segment_plane(distance_threshold=0.2, ransac_n=3, num_iterations=2000)
    stages["nominal"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    distance = np.asarray(pcd.points) @ np.asarray(model[:3]) + model[3]
    stages["defects"] = time.perf_counter() - t0
    return {"stages": stages, "total": sum(stages.values()), "peak_mb": peak_mb(), "check": float(np.abs(distance).mean())}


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


WORKERS = {"inspect": work_inspect, "open3d": work_open3d, "c2m_ours": work_c2m_ours, "c2m_open3d": work_c2m_open3d}


def run_worker(name: str, *args) -> dict:
    out = subprocess.run([sys.executable, str(HERE), "--worker", name, *args], capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"{name} failed: {out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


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


WORKERS["cloudcompare"] = work_cloudcompare


# --- driver ------------------------------------------------------------------------------------------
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


WORKERS["make"] = work_make


def bench(n_points: int, folder: Path) -> None:
    # Linux keeps a process's peak memory across exec: the driver stays small (the data are made
    # in a worker), so each worker's peak is its own.
    scan, mesh = folder / f"scan_{n_points}.ply", folder / "plate_top.ply"
    made = run_worker("make", str(n_points), str(scan), str(mesh))
    ours = run_worker("inspect", str(scan))
    o3d = run_worker("open3d", str(scan))
    c2m = run_worker("c2m_ours", str(scan), str(mesh))
    c2m_o3d = run_worker("c2m_open3d", str(scan), str(mesh))
    cc = run_worker("cloudcompare", str(scan), str(mesh))

    print(f"\n== {made['points']:,} points ({scan.stat().st_size / 2**20:.0f} MB binary PLY) ==")
    print(f"{'inspect stage':<12}{'remanu s':>10}{'open3d s':>10}{'ratio':>8}")
    for stage in ("read", "clean", "nominal", "defects"):
        a, b = ours["stages"].get(stage, 0.0), o3d["stages"].get(stage, 0.0)
        print(f"{stage:<12}{a:>10.3f}{b:>10.3f}{a / b if b else float('nan'):>8.2f}")
    print(f"{'total':<12}{ours['total']:>10.3f}{o3d['total']:>10.3f}{ours['total'] / o3d['total']:>8.2f}"
          f"   (target <= 1.5)")
    print(f"peak memory: remanu inspect {ours['peak_mb']:.0f} MB (target < 2048), open3d primitives {o3d['peak_mb']:.0f} MB;"
          f" {ours['defects']} defects")
    print(f"{'C2M distance':<26}{'distance s':>11}{'whole run s':>12}{'peak MB':>9}{'mean |d| mm':>13}")
    print(f"{'remanu MeshNominal':<26}{c2m['stages']['distance']:>11.3f}{c2m['total']:>12.3f}{c2m['peak_mb']:>9.0f}{c2m['mean_abs']:>13.4f}")
    print(f"{'open3d RaycastingScene':<26}{c2m_o3d['stages']['distance']:>11.3f}{c2m_o3d['total']:>12.3f}{c2m_o3d['peak_mb']:>9.0f}{c2m_o3d['mean_abs']:>13.4f}")
    if cc.get("missing"):
        print("CloudCompare: not installed (apt-get install cloudcompare)")
    else:
        print(f"{'CloudCompare -c2m_dist':<26}{cc['distance']:>11.3f}{cc['wall']:>12.3f}{cc['peak_mb']:>9.0f}{cc['mean']:>13.4f}"
              f"   (exit {cc['status']}; its mean is of signed distances)")
        print(f"ratio remanu / CloudCompare: distance {c2m['stages']['distance'] / max(cc['distance'], 1e-9):.2f}, "
              f"whole run {c2m['total'] / cc['wall']:.2f}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, nargs="+", default=[1_000_000, 5_000_000])
    ap.add_argument("--worker")
    ap.add_argument("args", nargs="*")
    a = ap.parse_args()
    if a.worker:
        print(json.dumps(WORKERS[a.worker](*a.args)))
        return
    folder = Path(tempfile.mkdtemp(prefix="remanu-bench-inspect-"))
    try:
        for n in a.points:
            bench(n, folder)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
