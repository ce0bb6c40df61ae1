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
    (the paper's result), with the metal laid close to the metal missing plus the overbuild."""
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
    assert prediction.missing_mm3 < prediction.deposited_mm3 < prediction.missing_mm3 + footprint * 1.0
    # the prediction is the planner's own simulation: the metal is the beads' length times A
    laid = sum(b.length_mm for b in planned) * beads.process_bead(process).area_mm2
    assert prediction.deposited_mm3 == pytest.approx(laid, rel=0.01)
