"""The report's figures are laid out and drawn once (engine/report.py)."""
import numpy as np
from PIL import Image

from RemanuWorkbench.engine import report


def _figure():
    plt = report._pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(8, 3))
    image = axes[0].imshow(np.arange(120.0).reshape(10, 12), origin="lower")
    fig.colorbar(image, ax=axes[0], label="deviation from nominal (mm)")
    axes[1].plot([0, 1, 2], [2, 0, 1])
    axes[1].set_title("a title long enough to need the layout")
    return fig


def test_a_figure_is_drawn_once_and_as_a_tight_layout_draws_it(tmp_path, monkeypatch):
    """report._save writes the pixels tight_layout + savefig write, with one drawing of the figure
    where savefig after tight_layout alone draws it twice."""
    report._pyplot()                  # matplotlib as the report imports it (Debian's mpl_toolkits beside it)
    from matplotlib.figure import Figure

    draws = []
    original = Figure.draw
    monkeypatch.setattr(Figure, "draw", lambda self, renderer: draws.append(1) or original(self, renderer))

    plain = _figure()
    plain.tight_layout()
    plain.savefig(tmp_path / "plain.png", dpi=90)
    report._pyplot().close(plain)
    assert len(draws) == 2            # what _save saves: the draw before the one written

    draws.clear()
    report._save(_figure(), tmp_path / "saved.png", dpi=90)
    assert len(draws) == 1
    np.testing.assert_array_equal(np.asarray(Image.open(tmp_path / "saved.png")),
                                  np.asarray(Image.open(tmp_path / "plain.png")))
