"""Benchmark (not a test): `remanu replan` on the demo after 2 layers welded by a "true" process.

The demo is planned (`remanu demo`), its first 2 layers are welded by the true process of
tests/test_replan.py (a bead 20 % taller and 10 % narrower than the model, growing 3 % a layer),
the part is re-scanned in another pose, and the rest is re-planned three ways, all writing what
the command writes (the FreeCAD document too, when FreeCAD is there):

- baseline, the path before issue 15's speed work, in this process: the markers found with the
  old vote sample (a twelfth of the radius), the rest tuned over the planner's full window, the
  as-built surface a Poisson reconstruction (beside the tuning, in a thread as from a script), the
  document written after the report;
- new, in this process: the defaults (votes at a sixth of the radius, the tuning "seeded": every
  layer count of the window at its fast speed only, the surface the as-built map's grid, the
  document written by a process of its own, started before the re-plan, which makes the defect
  solids while the rest is tuned); all defects tuned here, as from a script (no helper process);
- new, as a user runs it: `remanu replan` in a fresh interpreter (its start and imports counted),
  the defects after the first tuned in the helper process beside the first.

Printed: the seconds per stage of baseline and new (summary.json's ``timings_s``; the baseline's
"surface" runs beside the tuning, "document" beside the report in the new path, so stages overlap and do
not add up to the wall time), the wall times, the CPU seconds of the command-line run (its helper
and document processes included: on 2 cores the wall time is at least half of it), the KRL check
of each program written, and the
flatness the true process ends with when it welds each re-plan, against open loop, and for the
new re-plan where that surface peaks and dips (:func:`peaks_and_dips`). The machine's
load is printed with them: the numbers are only comparable within one run.

``--candidates``: also every setting the default tuning tried, welded by the true process after
the 2 layers: its predicted flatness, the expected one the choice is made on (predicted plus the
measured model's error per layer times its layers) and the true one, to see how well the
prediction ranks what the true process does.

``--true model|taller|taller_drifting`` (default the test's, taller_drifting): the true process is
the planner's own bead (what is left is the gap between the two deposition models), 20 % taller
and 10 % narrower, or that growing 3 % a layer. ``--exact-bead``: the re-plan is given the true
bead instead of the one it fits (what a perfect fit would buy). ``--twice``: the rest of the new
re-plan welded but for each defect's last layer, the part scanned again (a third pose), the
re-plan's folder re-planned (as `remanu replan DEMO/new --scan ...`, in this process) and that
welded: its flatness against one re-scan's. ``--job test``: tests/test_replan.py's job (the
sample planned in the calibrated cell, tests/sample_jobs.py) instead of the demo's.

``--layer-variants``: for each rest planned in one layer, every variant of that layer the planner's
search lays (:meth:`toolpath._LayerPlanner.search`), each fine-tuned as the planner fine-tunes its
choice, welded by the true process: the predicted flatness against the true one, and how well the
first ranks the second (Spearman's rho) over all of them and over those predicted within 0.1 mm of
the best: whether the model can still choose between plans that it finds about as flat.
With ``--twice``, the same for the re-plan after the second re-scan (each rest's last layer).
``--repeat N``: the command-line re-plan run N times (its wall times and their median printed):
on this 2-core machine one run's wall time moves by 1-2 s from run to run.

    .venv/bin/python benches/bench_replan.py [--points N] [--candidates] [--true KIND] [--exact-bead] [--twice]
                                             [--job demo|test] [--layer-variants] [--repeat N]
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=400_000, help="points of the as-built scan")
    ap.add_argument("--candidates", action="store_true", help="weld every setting the default tuning tried")
    ap.add_argument("--true", choices=["model", "taller", "taller_drifting"], default="taller_drifting",
                    help="the true process")
    ap.add_argument("--exact-bead", action="store_true", help="re-plan with the true bead, not the fitted one")
    ap.add_argument("--twice", action="store_true",
                    help="re-scan again before each rest's last layer, re-plan the re-plan's folder, weld that")
    ap.add_argument("--job", choices=["demo", "test"], default="demo",
                    help="the job welded: the demo's, or tests/test_replan.py's (the sample planned in the cell)")
    ap.add_argument("--layer-variants", action="store_true",
                    help="weld every variant of the layer of each one-layer rest: predicted against true flatness")
    ap.add_argument("--repeat", type=int, default=1, help="run the command-line re-plan this many times")
    args = ap.parse_args()

    from RemanuWorkbench.engine import beads, cloud, job, markers, replan, sample
    from RemanuWorkbench.engine.post import krl_check

    try:
        from RemanuWorkbench.gui.document import import_freecad, write_repair_document

        writer = write_repair_document if import_freecad() is not None else None
    except ImportError:
        writer = None

    root = Path(tempfile.mkdtemp(prefix="remanu-bench-replan-"))
    demo_dir = root / "demo"
    t0 = time.perf_counter()
    if args.job == "demo":
        first = job.run_demo(demo_dir).plan
        case = sample.make_sample(n_points=1000, with_cell=True)      # the demo's plate, cell and poses
    else:
        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
        from sample_jobs import plan_sample_job

        case, first = plan_sample_job(demo_dir)
    t_demo = time.perf_counter() - t0
    model = beads.process_bead(first.process)
    if args.true == "model":
        true = sample.TrueProcess(width_mm=model.width_mm, height_mm=model.height_mm, kind=model.kind)
    else:
        true = sample.TrueProcess(width_mm=0.9 * model.width_mm, height_mm=1.2 * model.height_mm, kind="parabola",
                                  drift=0.03 if args.true == "taller_drifting" else 0.0)
    if args.exact_bead:
        def exact_bead(record, after, progress, process, **_):
            area = (true.area_at(0) + true.area_at(1)) / 2          # the 2 layers done, as a fit measures them
            return replan.BeadFit(kind=true.kind, area_mm2=area, width_mm=true.width_mm, rms_mm=0.0,
                                  height_mm=beads.bead_height_for_area(true.kind, true.width_mm, area))
        replan.fit_bead = exact_bead
    box = ((-115.0, -70.0), (100.0, 60.0))
    tracks = sample.plan_tracks(first)
    field = sample.PlateField.of(case.grooves, *box)
    sample.lay_tracks(field, [t for t in tracks if t[1] < 2], case.plate_in_scanner, true)
    scan = root / "as_built.ply"
    cloud.write_ply(scan, sample.scan_as_built(field, sample.scanner_at([-80.0, 120.0, 420.0], roll_deg=40.0),
                                               n_points=args.points, balls=case.cell.ball_centres_plate))

    runs = {}
    new_share = markers.VOTE_SPACING_SHARE
    seen_as_built, map_mesh = replan.register_as_built, replan.map_mesh

    def poisson_beside(*args, **keywords):
        """The baseline's surface: the registered as-built cloud's Poisson, started after the registration."""
        seen = seen_as_built(*args, **keywords)
        record, timings = args[0], args[4] if len(args) > 4 else keywords.get("timings", {})
        future = job.surface_beside(timings, seen.cloud, record.nominal, first.process.map_cell_mm)
        replan.map_mesh = lambda _map: future.result()
        return seen

    for name, share, options in (("baseline", 1 / 12, {"tuning": "full", "document_beside": False}),
                                 ("new", new_share, {"tuning": "seeded", "document_beside": True})):
        markers.VOTE_SPACING_SHARE = share
        replan.register_as_built = poisson_beside if name == "baseline" else seen_as_built
        load = os.getloadavg()[0]
        t0 = time.perf_counter()
        outcome = replan.run_replan(demo_dir, scan, out=root / name, document_writer=writer, **options)
        replan.map_mesh = map_mesh
        runs[name] = {"wall": time.perf_counter() - t0, "load": load, "plan": outcome.plan, "out": root / name,
                      "status": outcome.exit_status}
    markers.VOTE_SPACING_SHARE = new_share

    load = os.getloadavg()[0]
    walls, cpus = [], []
    for repeat in range(max(1, args.repeat)):
        out_cli = root / ("cli" if repeat == 0 else f"cli{repeat}")
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        cli = subprocess.run([sys.executable, "-m", "RemanuWorkbench.cli", "replan", str(demo_dir), "--scan",
                              str(scan), "--out", str(out_cli), "--quiet"], capture_output=True, text=True)
        walls.append(time.perf_counter() - t0)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)    # the command and the processes it waited for
        cpus.append((after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime))
        if cli.returncode != 0:
            print(cli.stderr.strip())
            break
    runs["new (CLI)"] = {"wall": walls[0], "load": load, "plan": None, "out": root / "cli", "status": cli.returncode}
    cli_cpu = cpus[0]

    for r in runs.values():
        written = r["out"] / "summary.json"
        r["summary"] = json.loads(written.read_text()) if written.is_file() else {}
        src = r["out"] / "REPAIR.src"
        r["krl"] = src.is_file() and krl_check.check_file(src).ok

    a = runs["new"]["summary"]["as_built"]
    print(f"{args.job} job (plan + outputs): {t_demo:.1f} s; as-built scan {args.points} points; FreeCAD document: "
          f"{'written' if writer else 'not written (no FreeCAD)'}")
    print(f"registration {a['registration']['method']}: RMS {a['registration_rms_mm']:.4f} mm; layers done "
          f"{[p['layers_done'] for p in a['per_defect']]}")
    true_height = np.mean([true.area_at(0), true.area_at(1)]) / first.process.centre_spacing_mm
    print(f"measured layer height {a['measured_layer_height_mm']:.4f} mm, true {true_height:.4f} mm "
          f"(ratio {a['measured_layer_height_mm'] / true_height:.3f}); bead width {a['measured_bead_width_mm']:.3f} "
          f"mm, true {true.width_mm:.3f} mm")
    names = list(runs)
    stages = []
    for r in runs.values():
        stages += [s for s in r["summary"].get("timings_s", {}) if s not in stages]
    print(f"{'seconds':<26}" + "".join(f"{n:>12}" for n in names))
    for stage in stages:
        print(f"{stage:<26}" + "".join(f"{r['summary'].get('timings_s', {}).get(stage, float('nan')):>12.3f}"
                                       for r in runs.values()))
    print(f"{'re-plan (before writing)':<26}" + "".join(
        f"{r['summary'].get('as_built', {}).get('seconds', float('nan')):>12.3f}" for r in runs.values()))
    print(f"{'wall':<26}" + "".join(f"{r['wall']:>12.3f}" for r in runs.values()))
    print(f"{'load average at start':<26}" + "".join(f"{r['load']:>12.2f}" for r in runs.values()))
    print(f"{'exit status':<26}" + "".join(f"{r['status']:>12d}" for r in runs.values()))
    print(f"{'KRL pair accepted':<26}" + "".join(f"{str(r['krl']):>12}" for r in runs.values()))
    print(f"new / baseline wall: {runs['new']['wall'] / runs['baseline']['wall']:.2f} (in process), "
          f"{runs['new (CLI)']['wall'] / runs['baseline']['wall']:.2f} (CLI)")
    print(f"CPU of the CLI run, its helper and document processes included: {cli_cpu:.1f} s "
          f"({cli_cpu / runs['new (CLI)']['wall']:.2f} of the {os.cpu_count()} cores busy on average)")
    if len(walls) > 1:
        print(f"command-line re-plan run {len(walls)} times: wall {', '.join(f'{w:.2f}' for w in walls)} s, "
              f"median {np.median(walls):.2f} s ({sum(w < 10.0 for w in walls)} under 10 s); "
              f"CPU median {np.median(cpus):.1f} s")
    for name in ("baseline", "new"):
        tuning = runs[name]["summary"].get("tuning", [])
        print(f"tuning {name}: " + "; ".join(f"defect {t['defect']}: {t['settings_tried']} settings, "
                                             f"{t.get('layers')} layers at {t.get('travel_speed_m_min')} m/min, "
                                             f"predicted flatness {t.get('flatness_mm')} mm" for t in tuning))

    open_loop = sample.PlateField.of(case.grooves, *box)
    sample.lay_tracks(open_loop, tracks, case.plate_in_scanner, true)
    xx, yy = np.meshgrid(field.x, field.y)
    xy = np.column_stack([xx.ravel(), yy.ravel()])

    def true_flatness(welded, defect):
        """Flatness over the footprint of the groove ``defect`` (of a plan) lies in."""
        groove, inside = groove_footprint(case, defect, xy, xx.shape)
        return type(groove).__name__, beads.flatness(welded.x, welded.y, welded.z, inside)

    for name in ("baseline", "new"):
        final = sample.PlateField.of(case.grooves, *box)
        final.z[:] = field.z
        sample.lay_tracks(final, sample.plan_tracks(runs[name]["plan"], level_offset=2), case.plate_in_scanner, true)
        print(f"the rest of {name} welded by the true process:")
        for groove in case.grooves:
            inside = (groove.depth_at(xy) > 0.2).reshape(xx.shape)
            closed, opened = final.z[inside], open_loop.z[inside]
            print(f"  {type(groove).__name__:<11} closed loop flatness "
                  f"{beads.flatness(final.x, final.y, final.z, inside):.3f} mm ({closed.min():+.3f} to "
                  f"{closed.max():+.3f}), open loop {beads.flatness(final.x, final.y, open_loop.z, inside):.3f} mm "
                  f"({opened.min():+.3f} to {opened.max():+.3f})")
            if name == "new":
                print("    " + peaks_and_dips(final, inside))

    if args.twice:
        rest = runs["new"]["plan"]
        again = sample.PlateField.of(case.grooves, *box)
        again.z[:] = field.z
        done = {}
        for dp in rest.defect_plans:
            done[dp.defect.id] = len(dp.layers) - 1
            welded = sample.plan_tracks(replace(rest, defect_plans=[dp]), levels=range(done[dp.defect.id]),
                                        level_offset=2)
            sample.lay_tracks(again, welded, case.plate_in_scanner, true)
        scan2 = root / "before_last.ply"
        cloud.write_ply(scan2, sample.scan_as_built(again, sample.scanner_at([60.0, -90.0, 400.0], roll_deg=-25.0),
                                                    n_points=args.points, seed=9, balls=case.cell.ball_centres_plate))
        second = replan.run_replan(runs["new"]["out"], scan2, out=root / "twice", document_writer=writer).plan
        before_last = sample.PlateField.of(case.grooves, *box)
        before_last.z[:] = again.z
        for dp in second.defect_plans:
            sample.lay_tracks(again, sample.plan_tracks(replace(second, defect_plans=[dp]),
                                                        level_offset=2 + done[dp.defect.id]),
                              case.plate_in_scanner, true)
        a2 = json.loads((root / "twice" / "summary.json").read_text())["as_built"]
        print(f"re-scanned again before each rest's last layer: layers done "
              f"{[p['layers_done'] for p in a2['per_defect']]}, bead {a2['measured_bead']}")
        for groove in case.grooves:
            inside = (groove.depth_at(xy) > 0.2).reshape(xx.shape)
            print(f"  {type(groove).__name__:<11} twice re-scanned flatness "
                  f"{beads.flatness(again.x, again.y, again.z, inside):.3f} mm ({again.z[inside].min():+.3f} to "
                  f"{again.z[inside].max():+.3f})")
        if args.layer_variants:
            print("(the re-plan after the second re-scan)")
            layer_variants(second, case, before_last, box, true, xy, xx.shape, lambda d: 2 + done[d.id])

    if args.candidates:
        rest = runs["new"]["plan"]
        error = runs["new"]["summary"]["as_built"]["measured_bead"]["error_per_layer_mm"]
        plan_area = beads.process_bead(rest.process).area_mm2
        print(f"every setting the default tuning tried, welded by the true process (model error {error:.3f} mm "
              "per layer):")
        for dp in rest.defect_plans:
            nominal = rest.inspection.map_of(dp.defect).nominal
            for c, (variant, layers, laid) in zip(dp.tuning.candidates, dp.tuning.candidate_plans):
                level_of = {layer.index: layer.level for layer in layers}
                scale = beads.process_bead(variant).area_mm2 / plan_area
                welded = sample.PlateField.of(case.grooves, *box)
                welded.z[:] = field.z
                sample.lay_tracks(welded, [(nominal.from_surface(beads.centre_line(b)), level_of[b.layer] + 2, scale)
                                           for b in laid], case.plate_in_scanner, true)
                kind, flat = true_flatness(welded, dp.defect)
                chosen = "  <- chosen" if c is dp.tuning.choice else ""
                print(f"  {kind:<11} {c.described} at {c.travel_speed_m_min:g} m/min: predicted "
                      f"{c.flatness_mm:.3f} mm, expected {c.flatness_mm + error * c.layers:.3f} mm, "
                      f"true {flat:.3f} mm{chosen}")

    if args.layer_variants:
        layer_variants(runs["new"]["plan"], case, field, box, true, xy, xx.shape)


def groove_footprint(case, defect, xy, shape):
    """(the groove of ``case`` the planned ``defect`` lies in, its footprint on the plate field of
    cell centres ``xy``, a ``shape`` mask): where the true flatness is measured."""
    centre = case.plate_in_scanner.inverse().apply(np.asarray(defect.centroid, float)[None])[0, :2]
    (groove,) = [g for g in case.grooves if g.depth_at(centre[None])[0] > 0.2]
    return groove, (groove.depth_at(xy) > 0.2).reshape(shape)


def layer_variants(rest, case, field, box, true, xy, shape, welded_before=lambda defect: 2) -> None:
    """``--layer-variants`` (module docstring): each one-layer rest's layer variants, fine-tuned,
    predicted and welded by ``true`` on ``field`` (the part before the rest) as
    :func:`sample.plan_tracks` welds the rest, after ``welded_before(defect)`` layers (2 before a
    first re-plan's rest)."""
    from scipy.stats import spearmanr

    from RemanuWorkbench.engine import beads, sample, toolpath

    print("every variant of the layer of each rest planned in one layer, fine-tuned, welded by the true process:")
    for dp in rest.defect_plans:
        if len(dp.layers) != 1:
            continue
        variant = dp.tuning.process
        dmap = rest.inspection.map_of(dp.defect)
        planner = toolpath._LayerPlanner.of(dp.layers, variant, rest.spec.pattern, rest.spec.raster_angle_deg,
                                            rest.spec.alternate, None, 0.2)
        surface = planner.grid.scanned.copy()
        area = beads.process_bead(variant).area_mm2
        groove, inside = groove_footprint(case, dp.defect, xy, shape)
        # the search's best fine-tuned is what plan_beads lays: the planner's choice
        tuned = [planner.refine(surface, 0, t) for t in planner.search(surface, 0) if t.surface is not None]
        rows = []
        for i, trial in enumerate(tuned):
            laid = [replace(toolpath._bead(dp.layers[0], k + 1, path), area_mm2=area)
                    for k, path in enumerate(trial.passes)]
            predicted = beads.predict_deposition(dmap, dp.defect, laid, variant)
            welded = sample.PlateField.of(case.grooves, *box)
            welded.z[:] = field.z
            sample.lay_tracks(welded, sample.plan_tracks(replace(rest, defect_plans=[replace(dp, beads=laid)]),
                                                         level_offset=welded_before(dp.defect)),
                              case.plate_in_scanner, true)
            rows.append((predicted.flatness_mm, beads.flatness(welded.x, welded.y, welded.z, inside), len(laid),
                         i == 0, predicted.underfill_area_mm2))
        rows.sort()
        for predicted, flat, count, chosen, underfill in rows:
            print(f"  {type(groove).__name__:<11} {count:2d} passes: predicted {predicted:.3f} mm"
                  + (f" with {underfill:.1f} mm2 underfilled" if underfill > 0 else "") + f", true {flat:.3f} mm"
                  + ("  <- the planner's" if chosen else ""))
        sound = [r for r in rows if r[4] == 0]
        if not sound:
            print(f"  {type(groove).__name__:<11} every variant underfills in the prediction")
            continue
        near = [r for r in sound if r[0] <= sound[0][0] + 0.1]

        def rho(of):
            return spearmanr([r[0] for r in of], [r[1] for r in of]).correlation if len(of) > 2 else float("nan")

        print(f"  {type(groove).__name__:<11} Spearman's rho of predicted and true flatness over the variants "
              f"predicted sound: {rho(sound):+.2f} over {len(sound)}, {rho(near):+.2f} over the {len(near)} predicted "
              f"within 0.1 mm of the best (true {min(r[1] for r in near):.3f} to {max(r[1] for r in near):.3f} mm)")


def peaks_and_dips(field, inside) -> str:
    """Where the welded surface over the footprint ``inside`` lies farthest above and below its
    best-fit plane (what its flatness is made of): the residual, the height over the nominal, the
    place (plate mm) and how far inside the footprint's outline (mm)."""
    from scipy import ndimage

    from RemanuWorkbench.engine import beads

    gauge = beads.FlatnessGauge(field.x, field.y, inside)
    z = field.z[inside]
    residual = z - gauge.basis @ (gauge.basis.T @ z)
    rows, cols = np.nonzero(inside)
    depth_in = ndimage.distance_transform_edt(inside)[rows, cols] * field.cell_mm

    def at(i, what):
        return (f"{what} {residual[i]:+.3f} mm ({z[i]:+.3f} over the nominal) at ({field.x[cols[i]]:.1f}, "
                f"{field.y[rows[i]]:.1f}), {depth_in[i]:.1f} mm inside the outline")

    inner = depth_in > 3.0
    return (at(int(np.argmax(residual)), "peak") + "; " + at(int(np.argmin(residual)), "dip")
            + f"; more than 3 mm inside the outline: {np.ptp(residual[inner]):.3f} mm")


if __name__ == "__main__":
    main()
