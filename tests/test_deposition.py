"""The deposition model (molten pool filling what lies below, volume conserved) and the whole
layers -> beads -> prediction chain on the paper's two grooves, built exactly (no scan noise)."""
import numpy as np
import pytest

from RemanuWorkbench.engine import beads, layers, toolpath
from RemanuWorkbench.engine.process import load_process
from RemanuWorkbench.engine.sample import paper_grooves
from test_layers import depth_map

BEAD = beads.BeadShape.from_area("parabola", 7.3, 4.5)      # Table 1's bead
POOL = 7.3


def flat_grid(size=(80.0, 50.0), cell=0.2, floor=None):
    u = np.arange(-size[0] / 2, size[0] / 2, cell) + cell / 2
    v = np.arange(-size[1] / 2, size[1] / 2, cell) + cell / 2
    uu, vv = np.meshgrid(u, v)
    scanned = np.zeros(uu.shape) if floor is None else floor(uu, vv)
    return beads.SurfaceGrid(u=u, v=v, scanned=scanned, inside=np.ones(uu.shape, bool), cell_mm=cell)


def cross_section(grid, surface, u):
    """Height (mm) across v at the column nearest ``u``."""
    return surface[:, np.searchsorted(grid.u, u)]


def test_single_bead_on_a_flat_plate_is_its_profile_and_area():
    grid = flat_grid()
    surface = grid.scanned.copy()
    laid = beads.deposit(surface, grid, (-30.0, 0.0), (30.0, 0.0), BEAD, POOL)
    assert laid == pytest.approx(60.0 * BEAD.area_mm2)
    assert surface.sum() * grid.cell_mm ** 2 == pytest.approx(laid, rel=1e-9)     # volume conserved
    section = cross_section(grid, surface, 0.0)
    assert section.sum() * grid.cell_mm == pytest.approx(BEAD.area_mm2, rel=1e-2)
    assert np.allclose(section, BEAD.y(grid.v), atol=0.02)        # nothing below to fill: the profile
    assert np.allclose(cross_section(grid, surface, -29.0), section, atol=0.02)   # even start to end


def test_row_of_beads_on_a_flat_plate_builds_a_layer_of_height_a_over_l():
    grid = flat_grid()
    surface = grid.scanned.copy()
    spacing = 5.0
    for i in range(8):
        beads.deposit(surface, grid, (-30.0, -20 + i * spacing), (30.0, -20 + i * spacing), BEAD, POOL)
    assert surface.sum() * grid.cell_mm ** 2 == pytest.approx(8 * 60 * BEAD.area_mm2, rel=1e-9)
    section = cross_section(grid, surface, 0.0)
    middle = (grid.v > -20 + 2 * spacing) & (grid.v < -20 + 6 * spacing)
    assert section[middle].mean() == pytest.approx(BEAD.area_mm2 / spacing, rel=0.02)
    # each bead runs into its neighbour's flank: the ripple lies between the additive
    # superposition's (no flow) and the bead's own height
    ripple = np.ptp(section[middle])
    assert beads.ripple(BEAD, spacing)[0] < ripple < BEAD.height_mm


def test_bead_in_a_slot_narrower_than_itself_fills_it_from_the_bottom():
    grid = flat_grid(floor=lambda u, v: np.where(np.abs(v) < 2.0, -2.0, 0.0))
    surface = grid.scanned.copy()
    beads.deposit(surface, grid, (-30.0, 0.0), (30.0, 0.0), BEAD, POOL)
    section = cross_section(grid, surface, 0.0)
    slot_cells = np.abs(grid.v) < 2.0
    # 4.5 mm² in a 4 mm wide slot 2 mm deep: the metal stays in the slot, about 1.1 mm thick
    assert np.all(section[~slot_cells] == 0.0)
    assert (section[slot_cells] + 2.0).mean() == pytest.approx(BEAD.area_mm2 / 4.0, rel=0.05)


def test_bead_ending_on_a_ramp_levels_out_instead_of_piling_up():
    # the floor rises from -3 to 0 over the last 2 mm of the bead (a scanned wall)
    grid = flat_grid(floor=lambda u, v: -3.0 + 3.0 * np.clip((u - 18.0) / 2.0, 0.0, 1.0))
    surface = grid.scanned.copy()
    beads.deposit(surface, grid, (-20.0, 0.0), (20.0, 0.0), BEAD, POOL)
    row = np.searchsorted(grid.v, 0.0)
    along, added = surface[row], (surface - grid.scanned)[row]
    plateau = along[(grid.u > -10) & (grid.u < 10)].mean()
    # where metal went it is nearly level: the last pool, cut short by the ramp, stands a little
    # higher (a slice-by-slice fill would put 0.9 mm on every ramp cell: -0.45 mm at the top)
    assert along[added > 0].max() < plateau + 0.25
    assert added[(grid.u > 18.0) & (grid.u < 18.4)].min() > 0.3    # and it ran up the ramp
    assert (surface - grid.scanned).sum() * grid.cell_mm ** 2 == pytest.approx(40 * BEAD.area_mm2, rel=1e-9)


def test_no_metal_lands_off_the_part():
    grid = flat_grid(floor=lambda u, v: np.where(u > 10.0, np.nan, 0.0))
    surface = grid.scanned.copy()
    beads.deposit(surface, grid, (-20.0, 0.0), (10.0, 0.0), BEAD, POOL)
    assert np.isnan(surface[:, grid.u > 10.0]).all()
    assert np.nansum(surface) * grid.cell_mm ** 2 == pytest.approx(30 * BEAD.area_mm2, rel=1e-9)


def groove_map(groove, centre, size):
    """The exact map of one of the sample's grooves, recentred on the origin."""
    depth = lambda u, v: groove.depth_at(np.column_stack([u.ravel() + centre[0], v.ravel() + centre[1]])).reshape(u.shape)
    return depth_map(depth, size_mm=size)


@pytest.mark.parametrize("which", ["pocket", "ball"])
def test_paper_grooves_refill_flat_with_no_underfill(which):
    """Table 1's parameters on the paper's two grooves: no underfill and flatness below 0.5 mm
    (the paper's result), with no more metal than the overbuild and one layer's height over the
    footprint beyond what is missing (no layer too many; the beads' flanks past the rim count)."""
    ball, pocket = paper_grooves()
    if which == "pocket":
        dmap, (defect,) = groove_map(pocket, pocket.centre, (90.0, 50.0))
    else:
        dmap, (defect,) = groove_map(ball, ((ball.start[0] + ball.end[0]) / 2, ball.start[1]), (110.0, 40.0))
    process = load_process("paw-a3")
    sliced = layers.slice_defect(dmap, defect, process.layer_height_mm, process.overbuild_mm)
    planned = toolpath.plan_beads(sliced, process)
    prediction = beads.predict_deposition(dmap, defect, planned, process)
    assert prediction.underfill_area_mm2 == 0.0
    assert prediction.min_overbuild_mm >= 0.0
    assert prediction.flatness_mm < 0.5
    footprint = prediction.inside.sum() * prediction.cell_mm ** 2
    spare = footprint * (process.overbuild_mm + process.layer_height_mm)
    assert prediction.missing_mm3 < prediction.deposited_mm3 < prediction.missing_mm3 + spare
    # the prediction is the planner's own simulation: the metal is the beads' length times A
    laid = sum(b.length_mm for b in planned) * beads.process_bead(process).area_mm2
    assert prediction.deposited_mm3 == pytest.approx(laid, rel=0.01)


# ------------------------------------------------------------------ the model's own definition

def fill_stop_by_stop(track, surface):
    """The pool model as beads.py defines it, one stop after the other: at each stop the pool's
    level from its sorted floors holds what was delivered less what froze before; the pool's
    tail freezes as the arc moves on. The heights (ny, nx) after the bead."""
    order = np.argsort(track.s, kind="stable")
    s, cells, crown = track.s[order], track.cells[order], track.crown[order]
    old = surface.reshape(-1)[cells]
    height = old.copy()
    half = track.cell_mm / 2
    count = max(1, int(np.ceil(track.length_mm / track.step_mm)))
    stops = np.linspace(0.0, track.length_mm, count + 1)[1:] if track.length_mm > 0 else np.zeros(1)
    fronts = np.searchsorted(s, stops + half, side="right")
    fronts[-1] = len(s)
    backs = np.minimum(np.searchsorted(s, stops - track.pool_length_mm, side="right"), fronts)
    next_backs = np.minimum(np.r_[backs[1:], len(s)], fronts)
    delivered = track.bead.area_mm2 / track.cell_mm ** 2 * np.maximum(stops, half)
    frozen = 0.0
    for front, back, next_back, metal in zip(fronts, backs, next_backs, delivered):
        if front == back:
            continue
        floor = np.sort(old[back:front] - crown[back:front])
        filled = np.arange(1, len(floor) + 1) * floor - np.cumsum(floor)   # held at each floor's level
        j = int(np.searchsorted(filled, metal - frozen, side="left"))
        level = (metal - frozen + np.cumsum(floor)[j - 1]) / j
        height[back:front] = np.maximum(old[back:front], level + crown[back:front])
        frozen += float((height[back:next_back] - old[back:next_back]).sum())
    result = surface.copy()
    result.reshape(-1)[cells] = height
    return result


def bumpy(u, v):
    """A rough, tilted floor with a step: many cells wet at one stop and dry at the next."""
    return -1.5 + 0.3 * np.sin(u * 1.7) * np.cos(v * 2.3) + 0.02 * u + np.where(v > 2.0, 0.8, 0.0)


@pytest.mark.parametrize("floor, start, end", [
    (None, (-30.0, 0.0), (30.0, 0.0)),                                           # flat plate
    (lambda u, v: np.where(np.abs(v) < 2.0, -2.0, 0.0), (-30.0, 0.0), (30.0, 0.0)),   # narrow slot
    (lambda u, v: -3.0 + 3.0 * np.clip((u - 18.0) / 2.0, 0.0, 1.0), (-20.0, 0.0), (20.0, 0.0)),  # end ramp
    (bumpy, (-25.0, -6.0), (28.0, 9.0)),                                         # diagonal, rough
    (lambda u, v: np.where(u > 10.0, np.nan, bumpy(u, v)), (-20.0, 1.0), (15.0, 1.0)),   # off the plate
    (bumpy, (3.0, 1.0), (3.4, 1.1)),                                             # shorter than a step
    (bumpy, (3.0, 1.0), (3.0, 1.0)),                                             # no length at all
])
def test_pool_levels_are_the_stop_by_stop_fill(floor, start, end):
    """BeadTrack.levels (Newton's method over all the arc's stops at once) gives the heights of
    the model's definition, filled stop after stop."""
    grid = flat_grid(floor=floor)
    track = beads.bead_track(grid, np.array([start, end]), BEAD, POOL)
    expected = fill_stop_by_stop(track, grid.scanned)
    surface = grid.scanned.copy()
    beads.lay_track(surface, track)
    assert np.array_equal(np.isnan(surface), np.isnan(grid.scanned))
    assert np.nanmax(np.abs(surface - expected)) < 1e-9
    # laid again on what it left (a surface a little changed), from its last order and levels
    again = fill_stop_by_stop(track, surface)
    beads.lay_track(surface, track)
    assert np.nanmax(np.abs(surface - again)) < 1e-9


def test_a_straight_bead_reaches_the_cells_within_its_support():
    grid = flat_grid()
    start, end = np.array([-12.3, -4.1]), np.array([17.9, 6.6])
    along = (end - start) / np.linalg.norm(end - start)
    rel = grid.points - start
    s, x = rel @ along, rel @ np.array([-along[1], along[0]])
    within = (np.abs(x) < BEAD.half_support_mm) & (s >= -0.1) & (s <= np.linalg.norm(end - start) + 0.1)
    track = beads.bead_track(grid, np.array([start, end]), BEAD, POOL)
    assert set(track.cells) == set(np.flatnonzero(within))
    assert np.allclose(np.sort(track.distance), np.sort(np.abs(x[within])))
    cache = beads.TrackCache(grid)                 # and through a band of cells along its direction
    banded = [cache.track(np.array([start, end]) + [0.0, dv], BEAD, POOL) for dv in (0.0, 1.0, 2.0, 3.0, 0.4)]
    assert set(banded[-1].cells) == set(beads.bead_track(grid, np.array([start, end]) + [0.0, 0.4], BEAD, POOL).cells)


def test_bead_along_a_polyline_lays_its_length_and_follows_it():
    grid = flat_grid()
    path = np.array([[-25.0, -12.0], [15.0, -12.0], [15.0, 14.0]])            # an L, turning left
    surface = grid.scanned.copy()
    laid = beads.deposit_along(surface, grid, path, BEAD, POOL)
    assert laid == pytest.approx((40.0 + 26.0) * BEAD.area_mm2)
    assert surface.sum() * grid.cell_mm ** 2 == pytest.approx(laid, rel=1e-9)     # volume conserved
    along_first = cross_section(grid, surface, -5.0)                           # across the first leg
    assert np.allclose(along_first, BEAD.y(grid.v + 12.0), atol=0.02)
    row = np.searchsorted(grid.v, 0.0)                                        # across the second leg
    assert np.allclose(surface[row], BEAD.y(grid.u - 15.0), atol=0.02)
    assert np.all(surface[:, grid.u < -25.2] == 0.0)                        # nothing before its start


def test_closed_ring_closes_on_its_start():
    grid = flat_grid()
    ring = np.array([[-20.0, -10.0], [20.0, -10.0], [20.0, 10.0], [-20.0, 10.0], [-20.0, -10.0]])
    surface = grid.scanned.copy()
    laid = beads.deposit_along(surface, grid, ring, BEAD, POOL)
    assert laid == pytest.approx(120.0 * BEAD.area_mm2)
    assert surface.sum() * grid.cell_mm ** 2 == pytest.approx(laid, rel=1e-9)
    for u in (-10.0, 0.0, 10.0):                                               # the long sides' middles
        section = cross_section(grid, surface, u)
        assert np.allclose(section, BEAD.y(grid.v + 10.0) + BEAD.y(grid.v - 10.0), atol=0.02)
    assert np.all(surface[np.abs(grid.v) < 6.0][:, np.abs(grid.u) < 16.0] == 0.0)   # nothing inside


def test_unlay_takes_the_surface_back_exactly():
    grid = flat_grid(floor=bumpy)
    cache = beads.TrackCache(grid)
    passes = [np.array([[-30.0, y], [30.0, y]]) for y in (-8.0, -3.0, 2.0, 7.0)]
    tracks = [cache.track(p, BEAD, POOL) for p in passes]
    surface, journal = grid.scanned.copy(), []
    for track in tracks[:2]:
        beads.lay_track(surface, track, journal)
    two = surface.copy()
    for track in tracks[2:]:
        beads.lay_track(surface, track, journal)
    assert not np.array_equal(surface, two)
    beads.unlay(surface, journal[2:])
    assert np.array_equal(surface, two)
    assert cache.track(passes[1].copy(), BEAD, POOL) is tracks[1]            # the same bead: its track


def test_contour_raster_refills_the_paper_pocket_with_no_underfill():
    """One ring against the pocket's walls, then raster passes inside it, every layer."""
    _, pocket = paper_grooves()
    dmap, (defect,) = groove_map(pocket, pocket.centre, (90.0, 50.0))
    process = load_process("paw-a3")
    sliced = layers.slice_defect(dmap, defect, process.layer_height_mm, process.overbuild_mm)
    planned = toolpath.plan_beads(sliced, process, pattern="contour_raster")
    for layer in sliced:
        rings = [b for b in planned if b.layer == layer.index and b.closed]
        assert len(rings) == 1 and rings[0] is next(b for b in planned if b.layer == layer.index)
    prediction = beads.predict_deposition(dmap, defect, planned, process)
    assert prediction.underfill_area_mm2 == 0.0
    assert prediction.min_overbuild_mm >= 0.0
    laid = sum(b.length_mm for b in planned) * beads.process_bead(process).area_mm2
    assert prediction.deposited_mm3 == pytest.approx(laid, rel=0.01)
