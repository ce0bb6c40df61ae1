"""HTML report and its figures: a computed plan -> report.html and PNG figures in the output folder.

Figures: the deviation map of the scan with the defects outlined; per defect, the bead paths of
every layer and a cross-section of the scanned, nominal and predicted surfaces; the predicted
deviation map; and the layer plan, one panel a layer (its region, its height, its beads numbered
in welding order). Pure matplotlib (Agg), no display needed.
"""
from __future__ import annotations

import html
from pathlib import Path

import numpy as np


def _pyplot():
    import warnings

    import matplotlib

    matplotlib.use("Agg")
    with warnings.catch_warnings():
        # Debian's system mpl_toolkits sits beside the venv's matplotlib; we draw no 3D axes.
        warnings.filterwarnings("ignore", message="Unable to import Axes3D")
        import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path, dpi: int) -> None:
    """Lay ``fig`` out tight, write it to ``path`` and close it. The layout is done once: a figure
    ``tight_layout`` laid out keeps a placeholder layout engine, for which ``savefig`` would draw
    the whole figure once more before the drawing it writes (the same pixels either way; the
    re-plan report's six figures take 1.7 s instead of 2.1)."""
    fig.tight_layout()
    fig.set_layout_engine(None)
    fig.savefig(path, dpi=dpi)
    _pyplot().close(fig)


def deviation_figure(the_plan, path: Path) -> None:
    plt = _pyplot()
    dmap = the_plan.inspection.deviation
    if not hasattr(dmap, "u0"):         # no single chart (a closed free-form nominal): per point
        return point_deviation_figure(the_plan, path)
    extent = [dmap.u0, dmap.u0 + dmap.shape[1] * dmap.cell_mm, dmap.v0, dmap.v0 + dmap.shape[0] * dmap.cell_mm]
    fig, ax = plt.subplots(figsize=(8, 5.5))
    lim = max(0.5, float(np.nanmax(np.abs(dmap.deviation))) if np.isfinite(dmap.deviation).any() else 1.0)
    im = ax.imshow(dmap.deviation, origin="lower", extent=extent, cmap="RdBu", vmin=-lim, vmax=lim)
    fig.colorbar(im, ax=ax, label="deviation from nominal (mm)")
    for d in the_plan.inspection.defects:
        uv = dmap.cell_centres(d.rows[d.core], d.cols[d.core])
        ax.annotate(f"defect {d.id}\n{d.volume_mm3:.0f} mm³, {d.max_depth_mm:.2f} mm",
                    uv.mean(axis=0), ha="center", fontsize=8,
                    bbox=dict(boxstyle="round", fc="white", alpha=0.8))
    for o in the_plan.inspection.overbuild:       # above the nominal: reported, not planned
        uv = dmap.cell_centres(o.rows[o.core], o.cols[o.core])
        ax.annotate(f"overbuild {o.id}\n+{o.max_depth_mm:.2f} mm, {o.volume_mm3:.0f} mm³",
                    uv.mean(axis=0), ha="center", fontsize=8, color="darkred",
                    bbox=dict(boxstyle="round", fc="mistyrose", alpha=0.8))
    ax.set_xlabel("u (mm, part frame)")
    ax.set_ylabel("v (mm, part frame)")
    ax.set_title("Scan deviation map")
    _save(fig, path, dpi=110)


def point_deviation_figure(the_plan, path: Path, max_points: int = 60_000) -> None:
    """The scan points coloured by their deviation from a nominal that has no single (u, v)
    chart, seen along the scan's thinnest principal direction, each defect labelled."""
    plt = _pyplot()
    atlas = the_plan.inspection.deviation
    step = max(1, len(atlas.points) // max_points)
    points, w = atlas.points[::step], atlas.w[::step]
    centre = points.mean(axis=0)
    _, _, axes = np.linalg.svd(points - centre, full_matrices=False)
    xy = (points - centre) @ axes[:2].T
    lim = max(0.5, float(np.nanmax(np.abs(w))) if np.isfinite(w).any() else 1.0)
    fig, ax = plt.subplots(figsize=(8, 5.5))
    order = np.argsort(-np.abs(np.nan_to_num(w)))[::-1]          # the largest deviations on top
    im = ax.scatter(xy[order, 0], xy[order, 1], c=w[order], s=1.0, cmap="RdBu", vmin=-lim, vmax=lim)
    fig.colorbar(im, ax=ax, label="deviation from nominal (mm)")
    for d in the_plan.inspection.defects:
        at = (d.centroid - centre) @ axes[:2].T
        ax.annotate(f"defect {d.id}\n{d.volume_mm3:.0f} mm³, {d.max_depth_mm:.2f} mm", at, ha="center",
                    fontsize=8, bbox=dict(boxstyle="round", fc="white", alpha=0.8))
    ax.set_aspect("equal")
    ax.set_xlabel("mm (scan's first principal direction)")
    ax.set_ylabel("mm (second)")
    ax.set_title("Scan deviation from the nominal mesh")
    _save(fig, path, dpi=110)


def surface_figure(the_plan, path: Path, max_triangles: int = 40_000) -> None:
    """The reconstructed scan surface in 3D, shaded and coloured by its deviation from the
    nominal (the colours of the deviation map), seen from the air side of the nominal, 30°
    off its normal. Drawn with 2D matplotlib (triangles projected and painted far to near):
    Debian's mpl_toolkits beside the venv's matplotlib gives no working 3D axes."""
    import open3d as o3d
    from matplotlib.collections import PolyCollection

    plt = _pyplot()
    mesh = the_plan.surface
    vertices, faces = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    if len(faces) > max_triangles:
        # Vertices merged on a grid of about max_triangles / 2 cells over the area: far quicker
        # than a quadric decimation, and the same picture at this size.
        simple = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(vertices), o3d.utility.Vector3iVector(faces))
        simple = simple.simplify_vertex_clustering(float(np.sqrt(2.0 * mesh.area / max_triangles)))
        vertices, faces = np.asarray(simple.vertices), np.asarray(simple.triangles)
    nominal = the_plan.inspection.nominal
    deviation = nominal.signed_deviation(vertices)
    corners = vertices[faces]
    w = np.nanmean(deviation[faces], axis=1)
    # Look at the largest defect along its own chart's normal; else along the plane's normal, else
    # along the reconstructed surface's mean normal.
    ins = the_plan.inspection
    if ins.defects:         # a plane's map is over the plane: its Z is the plane's normal
        normal = ins.map_of(ins.defects[0]).part_frame.rotation[:, 2]
    elif nominal.kind == "plane":
        normal = nominal.normal
    else:
        normal = np.asarray(mesh.face_normals).mean(axis=0)
    if not np.isfinite(normal).all() or np.linalg.norm(normal) < 1e-6:
        normal = np.array([0.0, 0.0, 1.0])
    view = normal / np.linalg.norm(normal)
    side = np.cross(view, [1.0, 0.0, 0.0] if abs(view[0]) < 0.9 else [0.0, 1.0, 0.0])
    side /= np.linalg.norm(side)
    eye = np.cos(np.radians(30)) * view + np.sin(np.radians(30)) * side       # towards the viewer
    right = np.cross([0.0, 0.0, 1.0] if abs(eye[2]) < 0.9 else [0.0, 1.0, 0.0], eye)
    right /= np.linalg.norm(right)
    up = np.cross(eye, right)
    centre = vertices.mean(axis=0)
    xy = np.stack([(corners - centre) @ right, (corners - centre) @ up], axis=-1)
    order = np.argsort(((corners.mean(axis=1) - centre) @ eye))              # far first
    face_normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    face_normal /= np.maximum(np.linalg.norm(face_normal, axis=1, keepdims=True), 1e-12)
    light = np.abs(face_normal @ eye)
    # Full colour at the deepest defect or the highest overbuild (not at Poisson's trimmed rim).
    lim = max([0.5] + [d.max_depth_mm for d in ins.defects] + [o.max_depth_mm for o in ins.overbuild])
    colours = plt.get_cmap("RdBu")(0.5 + 0.5 * np.clip(np.nan_to_num(w) / lim, -1, 1))
    colours[:, :3] *= (0.35 + 0.65 * light)[:, None]
    fig, ax = plt.subplots(figsize=(8, 6))
    ax.add_collection(PolyCollection(xy[order], facecolors=colours[order], edgecolors="none"), autolim=False)
    flat_xy = xy.reshape(-1, 2)
    ax.update_datalim([flat_xy.min(axis=0), flat_xy.max(axis=0)])   # what autolim finds path by path
    ax.autoscale_view()
    ax.set_aspect("equal")
    ax.axis("off")
    mappable = plt.cm.ScalarMappable(cmap="RdBu", norm=plt.Normalize(-lim, lim))
    fig.colorbar(mappable, ax=ax, label="deviation from nominal (mm)", shrink=0.7)
    ax.set_title(f"Scanned surface ({len(mesh.faces)} triangles, surface.ply)")
    _save(fig, path, dpi=110)


def defect_figure(dp, path: Path) -> None:
    plt = _pyplot()
    pred = dp.prediction
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.8))
    ax = axes[0]
    for L in dp.layers:
        polys = getattr(L.region, "geoms", [L.region])
        for poly in polys:
            x, y = poly.exterior.xy
            ax.plot(x, y, color="0.7", lw=0.6)
    draw_bead_paths(ax, dp.layers, dp.beads, plt.get_cmap("viridis"))
    ax.set_aspect("equal")
    ax.autoscale()
    ax.set_title(f"defect {dp.defect.id}: {len(dp.layers)} layers, {len(dp.beads)} beads")
    ax.set_xlabel("u (mm)")
    ax.set_ylabel("v (mm)")
    # Cross-section through the deepest point, across the defect's long side (across the raster)
    ax = axes[1]
    i = np.unravel_index(np.argmin(np.where(pred.inside, pred.scanned, np.inf)), pred.scanned.shape)
    rows, cols = np.nonzero(pred.inside)
    along_u = len(rows) > 0 and np.ptp(pred.u[cols]) < np.ptp(pred.v[rows])
    if along_u:
        x, s, p = pred.u, pred.scanned[i[0], :], pred.predicted[i[0], :]
    else:
        x, s, p = pred.v, pred.scanned[:, i[1]], pred.predicted[:, i[1]]
    ax.fill_between(x, s.min() - 1, s, color="0.8", label="scanned part")
    ax.fill_between(x, s, p, where=p > s, color="tab:orange", alpha=0.6, label="predicted deposit")
    ax.axhline(0.0, color="k", lw=0.8, ls="--", label="nominal")
    ax.set_xlabel("u (mm)" if along_u else "v (mm)")
    ax.set_ylabel("height (mm)")
    ax.set_title("cross-section through the deepest point")
    ax.legend(fontsize=8, loc="lower right")
    ax = axes[2]
    shown = np.where(pred.inside, pred.predicted, np.nan)
    im = ax.imshow(shown, origin="lower", cmap="viridis",
                   extent=[pred.u[0], pred.u[-1], pred.v[0], pred.v[-1]])
    fig.colorbar(im, ax=ax, label="predicted height over nominal (mm)")
    ax.set_title(f"predicted: flatness {pred.flatness_mm:.2f} mm, underfill {pred.underfill_area_mm2:.1f} mm²",
                 fontsize=10)
    _save(fig, path, dpi=100)


def draw_bead_paths(ax, layers, beads, cmap) -> list:
    """Draw every bead along its centre line (u, v of its ``points``: the polyline of a contour
    ring, else start -> end), coloured by its layer's level, with an arrowhead at its end along its
    last segment (a ring's marks where it starts and closes). Returns the centre lines (Line2D)."""
    levels = {L.index: L.level for L in layers}
    top = max(1, len(layers) - 1)
    lines = []
    for b in beads:
        colour = cmap(levels[b.layer] / top)
        uv = b.points[:, :2]
        (line,) = ax.plot(uv[:, 0], uv[:, 1], color=colour, lw=1.2)
        lines.append(line)
        moved = np.flatnonzero(np.linalg.norm(uv - uv[-1], axis=1) > 1e-9)
        if len(moved):     # a bead of some length: its head along the last segment
            ax.annotate("", uv[-1], uv[moved[-1]],
                        arrowprops=dict(arrowstyle="-|>", color=colour, lw=1.2, shrinkA=0, shrinkB=0))
    return lines


def layer_plan_figure(dp, path: Path) -> None:
    """The layer plan of one defect: a panel a layer, bottom first, with the layer's region,
    the outline of the whole footprint for reference, its base and top above the nominal, and its
    beads along their centre lines, numbered in welding order at their starts."""
    plt = _pyplot()
    count = max(1, len(dp.layers))
    columns = min(3, count)
    rows = -(-count // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(5.2 * columns, 3.6 * rows), squeeze=False)
    cmap = plt.get_cmap("viridis")
    # the footprint is the top layer's region (the layers below shrink towards the deepest point)
    footprint = [poly.exterior.xy for L in dp.layers[-1:] for poly in getattr(L.region, "geoms", [L.region])]
    for ax, layer in zip(axes.ravel(), dp.layers):
        for x, y in footprint:
            ax.plot(x, y, color="0.8", lw=0.6, ls="--")
        for poly in getattr(layer.region, "geoms", [layer.region]):
            x, y = poly.exterior.xy
            ax.fill(x, y, color="0.92", zorder=0)
            ax.plot(x, y, color="0.5", lw=0.8)
        beads = [b for b in dp.beads if b.layer == layer.index]
        draw_bead_paths(ax, dp.layers, beads, cmap)
        for b in beads:
            ax.annotate(str(b.index), b.points[0, :2], fontsize=7, ha="right", va="bottom", color="0.15")
        ax.set_title(f"layer {layer.index}: {layer.base_mm:+.2f} to {layer.top_mm:+.2f} mm, {len(beads)} beads",
                     fontsize=9)
        ax.set_aspect("equal")
        ax.autoscale()
        ax.tick_params(labelsize=7)
    for ax in axes.ravel()[len(dp.layers):]:
        ax.set_visible(False)
    fig.suptitle(f"defect {dp.defect.id}: layer plan (u, v mm; heights from the nominal)")
    _save(fig, path, dpi=90)


def write_report(the_plan, out: Path) -> list[str]:
    """Write report.html and its figures into ``out``; return the file names written."""
    out = Path(out)
    files = []
    deviation_figure(the_plan, out / "deviation_map.png")
    files.append("deviation_map.png")
    if the_plan.surface is not None:
        surface_figure(the_plan, out / "surface_3d.png")
        files.append("surface_3d.png")
    for dp in the_plan.defect_plans:
        name = f"defect_{dp.defect.id}.png"
        defect_figure(dp, out / name)
        files.append(name)
        name = f"defect_{dp.defect.id}_layers.png"
        layer_plan_figure(dp, out / name)
        files.append(name)
    totals = the_plan.totals()
    pred = the_plan.prediction_json()
    esc = html.escape
    rows = "".join(
        f"<tr><td>{d.id}</td><td>{d.volume_mm3:.1f}</td><td>{d.area_mm2:.1f}</td><td>{d.max_depth_mm:.3f}</td>"
        f"<td>{esc(str(np.round(d.centroid, 2).tolist()))}</td></tr>" for d in the_plan.inspection.defects)
    problems = "".join(f"<li>{esc(p)}</li>" for p in the_plan.problems) or "<li>none</li>"
    sim = the_plan.simulation.to_json() if the_plan.simulation is not None else {}
    figures = "".join(f'<p><img src="{f}" style="max-width:100%"></p>' for f in files)
    nominal = the_plan.inspection.nominal
    margin = sim.get("min_joint_margin_deg")
    margin_text = "n/a" if margin is None else f"{margin:.1f}°"
    status = "safe to run: KRL program written" if the_plan.safe else "NOT safe to run: no KRL program written"
    text = f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>Remanu repair report: {esc(Path(the_plan.spec.scan).name)}</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:auto}} td,th{{padding:2px 10px;text-align:right}}
table{{border-collapse:collapse}} tr:nth-child(even){{background:#eee}}</style></head><body>
<h1>Repair report</h1>
<p>Scan <code>{esc(str(the_plan.spec.scan))}</code>: {the_plan.inspection.points_read} points;
process <b>{esc(the_plan.process.name)}</b>; robot <b>{esc(str(sim.get('model', '')))}</b>.</p>
<p><b>{status}</b></p>
<h2>Nominal</h2><p>{esc(nominal.kind)}, RMS {nominal.rms_mm:.4f} mm over {100 * nominal.inlier_fraction:.1f} % of the points.</p>
<h2>Defects</h2><table><tr><th>id</th><th>volume mm³</th><th>area mm²</th><th>max depth mm</th><th>centroid (scan frame)</th></tr>{rows}</table>
<h2>Plan</h2><p>{totals['layers']} layers, {totals['beads']} beads, path {totals['path_length_mm']:.0f} mm,
arc time {totals['arc_time_s']:.0f} s, cycle time {totals['cycle_time_s']:.0f} s;
deposit {totals['deposit_volume_mm3']:.0f} mm³ for {totals['defect_volume_mm3']:.0f} mm³ missing.</p>
<h2>Prediction</h2><p>flatness {pred['flatness_mm']:.3f} mm, minimum overbuild {pred['min_overbuild_mm']:.3f} mm,
underfill {pred['underfill_area_mm2']:.1f} mm².</p>
<h2>Robot</h2><p>reachable: {sim.get('reachable')}, minimum joint margin {margin_text};
placement: {esc(the_plan.placement)}.</p>
<h2>Problems</h2><ul>{problems}</ul>
<h2>Figures</h2>{figures}
</body></html>
"""
    (out / "report.html").write_text(text)
    return ["report.html"] + files


# --- finish milling ---------------------------------------------------------------------------------
def machining_figure(plan, moves, path: Path) -> None:
    """The stock's height over the nominal (the deposit: predicted or measured) around each defect,
    the regions to cut, the defects' footprints and the tool centre's cutting moves from the
    G-code, in the machining frame."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 6))
    top = max(plan.stock_top_mm, 1e-3)
    image = None
    for d in plan.deposits:
        c = d.cell_mm / 2
        image = ax.imshow(np.ma.masked_less_equal(d.heights, 0.0), origin="lower", cmap="viridis", vmin=0, vmax=top,
                          extent=[d.x[0] - c, d.x[-1] + c, d.y[0] - c, d.y[-1] + c])
        foot = d.footprint
        for g in getattr(foot, "geoms", [foot]):
            ax.plot(*g.exterior.xy, color="white", lw=1.0, ls="--")
    for r in plan.regions:
        ax.plot(*r.polygon.exterior.xy, color="tab:red", lw=1.5)
    cut = moves.cutting & (np.minimum(moves.start[:, 2], moves.end[:, 2]) < plan.stock_top_mm)
    for a, b in zip(moves.start[cut], moves.end[cut]):
        ax.plot([a[0], b[0]], [a[1], b[1]], color="black", lw=0.4, alpha=0.6)
    if image is not None:
        fig.colorbar(image, ax=ax, label=f"stock over the nominal, mm ({plan.stock})")
    x0, y0, x1, y1 = (min(r.polygon.bounds[i] for r in plan.regions) if i < 2 else
                      max(r.polygon.bounds[i] for r in plan.regions) for i in range(4))
    pad = 2 * plan.tool.diameter_mm
    ax.set_xlim(x0 - pad, x1 + pad)
    ax.set_ylim(y0 - pad, y1 + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("G-code X (mm)")
    ax.set_ylabel("G-code Y (mm)")
    ax.set_title("Finish milling: regions (red), defect footprints (dashed), tool centre's cuts (black)")
    _save(fig, path, dpi=110)


def write_machining_report(plan, moves, record: dict, out: Path) -> list[str]:
    """``out``/machining.html and machining.png: the stock, the cut, the volumes and the checks."""
    out = Path(out)
    machining_figure(plan, moves, out / "machining.png")
    esc = html.escape
    check = record["gcode_check"]
    ops = "".join(f"<tr><td style='text-align:left'>{esc(o['name'])}</td><td>{o['start_depth_mm']:.3f}</td>"
                  f"<td>{o['final_depth_mm']:.3f}</td><td>{o['step_down_mm']:.3f}</td><td>{o['step_over_percent']}</td>"
                  f"<td>{o['commands']}</td></tr>" for o in record["operations"])
    margins = ", ".join(f"defect {k}: {v:+.3f} mm" for k, v in record["deposit_margin_mm"].items())
    tool = record["tool"]
    problems = "".join(f"<li>{esc(p)}</li>" for p in check["problems"]) or "<li>none</li>"
    text = f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>Remanu finish milling: {esc(plan.program)}</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:auto}} td,th{{padding:2px 10px;text-align:right}}
table{{border-collapse:collapse}} tr:nth-child(even){{background:#eee}}</style></head><body>
<h1>Finish milling</h1>
<p>Job <code>{esc(str(plan.job))}</code>; stock: the {esc(plan.stock)} deposit; post <b>{esc(record['post'])}</b>;
tool {esc(tool['name'])}: flat end mill {tool['diameter_mm']:g} mm, {tool['spindle_rpm']:g} rpm, feed
{tool['feed_mm_min']:g} mm/min.</p>
<h2>Volumes</h2><p>deposit over the nominal (stock minus nominal) {record['stock_volume_mm3']:.0f} mm³;
<b>removed {record['removed_volume_mm3']:.0f} mm³</b> (down to Z = {record['allowance_mm']:g} mm; the G-code's
own moves remove {record['removed_volume_gcode_mm3']:.0f} mm³ of the stock).</p>
<p>Deposit over the allowance on each footprint (negative: underfill): {esc(margins)}.</p>
<h2>Operations</h2><table><tr><th>operation</th><th>start mm</th><th>final mm</th><th>step-down mm</th>
<th>step-over %</th><th>commands</th></tr>{ops}</table>
<h2>G-code check</h2><p>lowest cutting Z {check['min_cut_z_mm']:.3f} mm; rapids travel at Z ≥ {check['rapid_min_z_mm']:.1f} mm;
footprints swept: {esc(', '.join(f'defect {k} {100 * v:.1f} %' for k, v in check['footprint_covered'].items()))}.</p>
<ul>{problems}</ul>
<h2>Probing</h2><p>{esc(record['probing']['note'])}: Z at {esc(str(record['probing']['z_touch_off_mm']))}.</p>
<p><img src="machining.png" style="max-width:100%"></p>
</body></html>
"""
    tmp = out / ".machining.tmp.html"
    tmp.write_text(text)
    tmp.replace(out / "machining.html")
    return ["machining.html", "machining.png"]
