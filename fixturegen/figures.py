"""Matplotlib figures laid out by fixed margins, for the PNGs of `fixturegen paper` and `metrics --plot`.

Why fixed margins: matplotlib's constrained layout measures every tick label, title and legend of
every axes before each draw; for the paper's five figures that was about half their CPU. Each figure states
its margins in inches (a figure of one row and one of two rows keep the same spacing), chosen for its
own labels. `save_png` checks the drawn figure (`layout_problems`: something past the figure's edge, two
axes' labels running into each other, the figure title on an axes) and only then falls back to the
constrained layout, so labels longer than the margins were chosen for (a user's sweep in arcseconds,
another seed) are never cut off; the check reads extents the draw computed (~5 ms a figure).

matplotlib is imported inside the functions: importing it costs ~0.3 s of CPU, which only the
commands that draw should pay.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from itertools import combinations
from pathlib import Path


@dataclass(frozen=True)
class Margins:
    """Space in inches between the figure's edges and its grid of axes, and between the axes."""
    left: float
    right: float
    bottom: float
    top: float
    between_columns: float = 0.0
    between_rows: float = 0.0

    def subplot_parameters(self, width: float, height: float, rows: int, columns: int) -> dict:
        """These margins as the fractions of `Figure.subplots_adjust` for a `width` x `height` inch figure;
        wspace and hspace are fractions of one axes' width and height."""
        axes_width = (width - self.left - self.right - (columns - 1) * self.between_columns) / columns
        axes_height = (height - self.bottom - self.top - (rows - 1) * self.between_rows) / rows
        if axes_width <= 0 or axes_height <= 0:
            raise ValueError(f"margins {self} leave no room for {rows} x {columns} axes in a "
                             f"{width} x {height} inch figure")
        return {"left": self.left / width, "right": 1 - self.right / width, "bottom": self.bottom / height,
                "top": 1 - self.top / height, "wspace": self.between_columns / axes_width,
                "hspace": self.between_rows / axes_height}


def new_figure(width: float, height: float, margins: Margins, rows: int = 1, columns: int = 1, dpi: int = 120):
    """(figure, 2-D array of axes) of `rows` x `columns`, placed by `margins`. A plain `Figure` on an Agg
    canvas, no pyplot: nothing global to close, freed with its last reference."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width, height), dpi=dpi)
    FigureCanvasAgg(figure)  # drawn in the figure's own dpi: the PNG and layout_problems measure the same
    figure.subplots_adjust(**margins.subplot_parameters(width, height, rows, columns))
    return figure, figure.subplots(rows, columns, squeeze=False)


def _name(axes) -> str:
    return repr(axes.get_title() or axes.get_ylabel() or "untitled axes")


def _footprint(axes, renderer):
    """The box of what an axes drew: frame, axis labels, title, legend, texts and annotations. Tick labels
    are left out: the draw placed each axis label beyond its tick labels, so where those do not fit, the
    axis label is what leaves the figure or runs into the next axes (and measuring them again would cost
    as much as the draw's own tick work)."""
    from matplotlib.transforms import Bbox

    texts = [axes.xaxis.label, axes.yaxis.label, axes.title, *axes.texts]  # annotations are among the texts
    boxes = [axes.bbox] + [text.get_window_extent(renderer) for text in texts if text.get_visible() and text.get_text()]
    if axes.legend_ is not None:
        boxes.append(axes.legend_.get_window_extent(renderer))
    return Bbox.union(boxes)


def layout_problems(figure, tolerance_px: float = 0.5) -> list[str]:
    """What of the drawn `figure` is cut off or runs into something else, in words (empty: nothing): each
    axes' footprint (frame, axis labels, titles, legend, annotations) inside the figure, no two overlapping,
    and the figure's texts (its title) inside and clear of every axes. Cheap: extents the draw computed."""
    renderer = figure.canvas.get_renderer()
    edge = figure.bbox
    boxes = [(_name(axes), _footprint(axes, renderer)) for axes in figure.axes]
    boxes += [(f"figure text {text.get_text()!r}", text.get_window_extent(renderer))
              for text in figure.texts if text.get_visible() and text.get_text()]  # the title among them
    problems = []
    for name, box in boxes:
        past = {"left": edge.x0 - box.x0, "right": box.x1 - edge.x1, "bottom": edge.y0 - box.y0, "top": box.y1 - edge.y1}
        problems += [f"{name} reaches {amount:.1f} px past the figure's {side} edge"
                     for side, amount in past.items() if amount > tolerance_px]
    for (name, box), (other, other_box) in combinations(boxes, 2):
        overlap = (min(box.x1, other_box.x1) - max(box.x0, other_box.x0),
                   min(box.y1, other_box.y1) - max(box.y0, other_box.y0))
        if min(overlap) > tolerance_px:
            problems.append(f"{name} and {other} overlap by {overlap[0]:.1f} x {overlap[1]:.1f} px")
    return problems


#: zlib level of the PNGs: 1 encodes in two thirds of the time of the default 6 for files 7 % larger.
PNG_COMPRESSION = 1


def save_png(figure, path: str | Path) -> None:
    """Write `figure` as PNG at its dpi, the metadata as matplotlib writes it (the Software key, no date: the
    same bytes on every run). Where its fixed margins do not fit (`layout_problems`), drawn again with the
    constrained layout."""
    def draw() -> bytes:
        png = io.BytesIO()
        figure.savefig(png, format="png", pil_kwargs={"compress_level": PNG_COMPRESSION})
        return png.getvalue()

    data = draw()
    if figure.get_layout_engine() is None and layout_problems(figure):
        figure.set_layout_engine("constrained")
        data = draw()
    Path(path).write_bytes(data)


__all__ = ["Margins", "new_figure", "layout_problems", "save_png"]
