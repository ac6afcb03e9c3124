"""fixturegen.figures: margins in inches land where they say, and a figure whose margins do not fit its
labels is caught and laid out again rather than written cut off."""

import io

import numpy as np
import pytest
from PIL import Image

from fixturegen.figures import Margins, layout_problems, new_figure, save_png


def white_border(png: bytes, width_px: int = 3) -> bool:
    """Whether the outer `width_px` pixels of a PNG are all the white background (nothing drawn reaches
    the edge, so nothing is cut off there)."""
    pixels = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
    ring = np.concatenate([pixels[:width_px].reshape(-1, 3), pixels[-width_px:].reshape(-1, 3),
                           pixels[:, :width_px].reshape(-1, 3), pixels[:, -width_px:].reshape(-1, 3)])
    return bool((ring == 255).all())


def test_margins_place_the_axes_at_those_inches():
    margins = Margins(left=0.8, right=0.2, bottom=0.5, top=0.6, between_columns=0.7, between_rows=0.9)
    figure, axes = new_figure(10, 7, margins, rows=2, columns=3)
    assert axes.shape == (2, 3)
    inches = [[(a.get_position().x0 * 10, a.get_position().x1 * 10, a.get_position().y0 * 7, a.get_position().y1 * 7)
               for a in row] for row in axes]
    width = (10 - 0.8 - 0.2 - 2 * 0.7) / 3  # each of three columns
    height = (7 - 0.5 - 0.6 - 0.9) / 2
    for r, row in enumerate(inches):
        for c, (x0, x1, y0, y1) in enumerate(row):
            assert x0 == pytest.approx(0.8 + c * (width + 0.7))
            assert x1 - x0 == pytest.approx(width)
            assert y1 == pytest.approx(7 - 0.6 - r * (height + 0.9))  # row 0 on top
            assert y1 - y0 == pytest.approx(height)


def test_margins_wider_than_the_figure_are_refused():
    with pytest.raises(ValueError, match=r"leave no room for 1 x 3 axes in a 4 x 3 inch figure"):
        Margins(left=1.5, right=1.5, bottom=0.5, top=0.5, between_columns=0.5).subplot_parameters(4, 3, 1, 3)


def labelled(margins: Margins, values=(0.0, 12345.678)):
    figure, ((left, right),) = new_figure(8, 3, margins, columns=2)
    for axes in (left, right):
        axes.plot([0, 1], values)
        axes.ticklabel_format(axis="y", useOffset=False)
        axes.set_ylabel("position error (m)")
        axes.set_title("a title")
    figure.suptitle("the figure's title")
    return figure


def test_fitting_margins_draw_clear_of_the_edge_and_of_each_other():
    figure = labelled(Margins(left=1.0, right=0.2, bottom=0.5, top=0.6, between_columns=1.1))
    out = io.BytesIO()
    figure.savefig(out, format="png")
    assert layout_problems(figure) == []
    assert white_border(out.getvalue())


def test_what_is_cut_off_or_overlaps_is_named():
    figure = labelled(Margins(left=0.1, right=0.2, bottom=0.5, top=0.6, between_columns=0.1))
    figure.axes[1].annotate("a note far right", (1, 0), xytext=(60, 0), textcoords="offset points")
    figure.savefig(io.BytesIO(), format="png")
    problems = layout_problems(figure)
    assert any(p.startswith("'a title' reaches") and p.endswith("past the figure's left edge") for p in problems)
    assert any(p.startswith("'a title' and 'a title' overlap by") for p in problems)  # the right ylabel on the left axes
    assert any("past the figure's right edge" in p for p in problems)  # the annotation


def test_save_png_lays_out_again_where_the_margins_do_not_fit(tmp_path):
    # tick labels of 13 characters (2.99999999998) where the margins were chosen for 6, as in a sweep
    # over arcseconds of `fixturegen metrics --plot`
    margins = Margins(left=0.8, right=0.2, bottom=0.5, top=0.6, between_columns=0.8)
    figure = labelled(margins, values=(3.0, 3.0 - 1e-10))
    figure.savefig(io.BytesIO(), format="png")
    assert layout_problems(figure)
    figure = labelled(margins, values=(3.0, 3.0 - 1e-10))
    save_png(figure, tmp_path / "plot.png")
    png = (tmp_path / "plot.png").read_bytes()
    assert figure.get_layout_engine() is not None  # the constrained layout took over
    assert layout_problems(figure) == []
    assert white_border(png)
    assert Image.open(tmp_path / "plot.png").size == (8 * 120, 3 * 120)  # size and dpi kept


def test_save_png_writes_the_same_bytes_every_time(tmp_path):
    for name in ("a.png", "b.png"):
        save_png(labelled(Margins(left=1.0, right=0.2, bottom=0.5, top=0.6, between_columns=1.1)), tmp_path / name)
    assert (tmp_path / "a.png").read_bytes() == (tmp_path / "b.png").read_bytes()
    info = Image.open(tmp_path / "a.png").info
    assert info["Software"].startswith("Matplotlib version") and not {"Creation Time", "date"} & set(info)
