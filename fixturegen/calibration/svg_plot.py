"""Error-bar charts as SVG text: the residual plots of `fixturegen calibrate` without matplotlib.

Why our own writer: matplotlib costs ~0.45 s of CPU to import and ~0.1 s per PNG, more than the whole
estimate (issue 15). Of the light libraries, pygal 3.1 costs ~50 ms to import and ~12 ms per chart of
90 points, puts a random uuid into every chart (output not byte-identical), embeds a script by default,
and its XY chart fails on confidence intervals (its error bars); leather has no error bars and no shaded
spans. Jinja2 would add ~25 ms of import for a template of a few loops. So this module builds the SVG
from strings: no import beyond the standard library, a few hundred elements per chart.

Determinism: every number in the output comes from arithmetic on the inputs and Python's own correctly
rounded float formatting and parsing (no libm log/pow, no ids, no dates), so the same inputs give the same
bytes on any machine. The output is plain SVG 1.1 (no scripts, no external fonts or links), shown by
browsers and by GitHub's Markdown as an image; `<title>` elements give each point's value on hover.
"""

from __future__ import annotations

from dataclasses import dataclass
from html import escape
from typing import Sequence

WIDTH, HEIGHT = 900, 400
#: matplotlib's first three default colours (tab10), so the SVG and the PNG plots look alike.
COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c")
FONT = "DejaVu Sans, Helvetica, Arial, sans-serif"
FONT_SIZE = 12
TICK_FONT_SIZE = 11
CHAR_WIDTH = 0.62 * TICK_FONT_SIZE  # a generous average glyph width: labels are placed without measuring text
#: Ticks aim at this many intervals on the value axis (1, 2 or 5 times a power of ten each).
TICK_INTERVALS = 6
MARKER_RADIUS = 2.5
CAP_HALF_WIDTH = 2.5


@dataclass(frozen=True)
class Series:
    """One sensor axis: its values and 1-sigma per category, drawn `offset` categories beside the category."""

    label: str
    values: Sequence[float]
    sigmas: Sequence[float]
    offset: float = 0.0


def nice_ticks(low: float, high: float, intervals: int = TICK_INTERVALS) -> tuple[float, list[float], int]:
    """(step, tick values covering [low, high] from one tick at or below `low` to one at or above `high`,
    decimals to print them with). The step is 1, 2 or 5 times a power of ten, found from the decimal
    representation of the raw step, not from log10 (whose last bit may differ between C libraries)."""
    if not high > low:
        raise ValueError(f"nice_ticks needs low < high, got {low!r}, {high!r}")
    mantissa, exponent = f"{(high - low) / intervals:.6e}".split("e")
    power = int(exponent)
    multiple = next(m for m in (1, 2, 5, 10) if m >= float(mantissa))
    if multiple == 10:
        multiple, power = 1, power + 1
    step = multiple * float(f"1e{power}")
    first, last = _floor_div(low, step), -_floor_div(-high, step)
    decimals = max(0, -power)
    return step, [k * step for k in range(first, last + 1)], decimals


def _floor_div(value: float, step: float) -> int:
    quotient = int(value // step)
    return quotient + 1 if (quotient + 1) * step <= value else quotient  # value // step may round down once too far


def tick_label(value: float, decimals: int) -> str:
    text = f"{value:.{decimals}f}"
    return text.lstrip("-") if text.strip("-0.") == "" else text  # "0.00", never "-0.00"


def _number(value: float) -> str:
    """A coordinate with two decimals: finer than a screen pixel, and short."""
    text = f"{value:.2f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def error_bar_chart(categories: Sequence[int], series: Sequence[Series], title: str, x_label: str, y_label: str,
                    shaded: Sequence[int] = (), unit: str = "") -> str:
    """An SVG document: per category (an integer, e.g. a test id, placed at its value on the x axis) each
    series' value as a marker with a +-1-sigma error bar, categories in `shaded` on a grey band, a line
    at zero, nice ticks, axis labels, title and legend. Values must be finite; all-zero data or a single
    category give a unit range around zero / one category wide, not an error."""
    if not categories:
        raise ValueError("error_bar_chart needs at least one category")
    for s in series:
        if len(s.values) != len(categories) or len(s.sigmas) != len(categories):
            raise ValueError(f"series {s.label!r}: {len(s.values)} values and {len(s.sigmas)} sigmas for "
                             f"{len(categories)} categories")
    tops = [v + abs(e) for s in series for v, e in zip(s.values, s.sigmas)]
    bottoms = [v - abs(e) for s in series for v, e in zip(s.values, s.sigmas)]
    low, high = min(bottoms + [0.0]), max(tops + [0.0])  # the zero line is always in view
    if high == low:
        low, high = -1.0, 1.0
    margin = 0.04 * (high - low)  # markers at the extremes stay off the frame
    step, ticks, decimals = nice_ticks(low - margin, high + margin)
    y_low, y_high = ticks[0], ticks[-1]
    labels = [tick_label(t, decimals) for t in ticks]

    left = 34 + CHAR_WIDTH * max(len(t) for t in labels)
    right, top, bottom = WIDTH - 14, 56, HEIGHT - 48
    x_low, x_high = min(categories) - 0.5, max(categories) + 0.5

    def x_of(value: float) -> float:
        return left + (value - x_low) * (right - left) / (x_high - x_low)

    def y_of(value: float) -> float:
        return bottom - (value - y_low) * (bottom - top) / (y_high - y_low)

    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           f'<svg xmlns="http://www.w3.org/2000/svg" version="1.1" width="{WIDTH}" height="{HEIGHT}" '
           f'viewBox="0 0 {WIDTH} {HEIGHT}" font-family="{FONT}" font-size="{FONT_SIZE}">',
           f"<title>{escape(title)}</title>",
           f'<rect width="{WIDTH}" height="{HEIGHT}" fill="#ffffff"/>']
    out.append('<g class="shaded" fill="#ebebeb">')
    out += [f'<rect x="{_number(x_of(first - 0.5))}" y="{top}" width="{_number(x_of(last + 0.5) - x_of(first - 0.5))}" '
            f'height="{bottom - top}"/>' for first, last in _runs(shaded)]
    out.append("</g>")
    out.append('<g class="grid" stroke="#dddddd" stroke-width="0.6">')
    out += [f'<line x1="{_number(left)}" y1="{_number(y_of(t))}" x2="{right}" y2="{_number(y_of(t))}"/>'
            for t in ticks[1:-1]]
    out.append("</g>")
    out.append(f'<line class="zero" x1="{_number(left)}" y1="{_number(y_of(0.0))}" x2="{right}" '
               f'y2="{_number(y_of(0.0))}" stroke="#808080" stroke-width="1"/>')
    suffix = f" {unit}" if unit else ""
    for index, s in enumerate(series):
        colour = COLOURS[index % len(COLOURS)]
        out.append(f'<g class="series" stroke="{colour}" fill="{colour}" stroke-width="1">')
        for category, value, sigma in zip(categories, s.values, s.sigmas):
            x, y = x_of(category + s.offset), y_of(value)
            upper, lower = _number(y_of(value + abs(sigma))), _number(y_of(value - abs(sigma)))
            cx = _number(x)
            hover = f"{s.label}, {category}: {value:+.4g} +- {abs(sigma):.3g}{suffix}"
            out.append(f"<g><title>{escape(hover)}</title>"
                       f'<line class="error" x1="{cx}" y1="{upper}" x2="{cx}" y2="{lower}"/>'
                       f'<path d="M{_number(x - CAP_HALF_WIDTH)} {upper}h{2 * CAP_HALF_WIDTH}'
                       f'M{_number(x - CAP_HALF_WIDTH)} {lower}h{2 * CAP_HALF_WIDTH}"/>'
                       f'<circle class="marker" cx="{cx}" cy="{_number(y)}" r="{MARKER_RADIUS}"/></g>')
        out.append("</g>")
    out.append(f'<rect class="frame" x="{_number(left)}" y="{top}" width="{_number(right - left)}" '
               f'height="{bottom - top}" fill="none" stroke="#000000" stroke-width="1"/>')
    out += _x_ticks(categories, x_of, bottom, right - left)
    out.append(f'<g class="y-ticks" font-size="{TICK_FONT_SIZE}" text-anchor="end">')
    for value, label in zip(ticks, labels):
        y = _number(y_of(value))
        out.append(f'<line x1="{_number(left - 4)}" y1="{y}" x2="{_number(left)}" y2="{y}" stroke="#000000"/>'
                   f'<text x="{_number(left - 7)}" y="{y}" dy="0.35em">{escape(label)}</text>')
    out.append("</g>")
    middle_x, middle_y = _number((left + right) / 2), _number((top + bottom) / 2)
    out.append(f'<text class="x-label" x="{middle_x}" y="{HEIGHT - 12}" text-anchor="middle">{escape(x_label)}</text>')
    out.append(f'<text class="y-label" x="16" y="{middle_y}" text-anchor="middle" '
               f'transform="rotate(-90 16 {middle_y})">{escape(y_label)}</text>')
    out.append(f'<text class="title" x="{_number(WIDTH / 2)}" y="20" text-anchor="middle" '
               f'font-size="{FONT_SIZE + 2}">{escape(title)}</text>')
    out += _legend(series, left, 40)
    out.append("</svg>")
    return "\n".join(out) + "\n"


def _runs(categories: Sequence[int]) -> list[tuple[int, int]]:
    """(first, last) of each run of consecutive integers: one band per run (abutting bands show seams)."""
    runs: list[list[int]] = []
    for c in sorted(set(categories)):
        if runs and c == runs[-1][1] + 1:
            runs[-1][1] = c
        else:
            runs.append([c, c])
    return [(first, last) for first, last in runs]


def _x_ticks(categories: Sequence[int], x_of, baseline: float, width: float) -> list[str]:
    """A tick at every category; labels at every one, or at multiples of 2, 5, 10, ... when they would crowd."""
    ordered = sorted(set(categories))
    span = max(ordered) - min(ordered) + 1
    widest = CHAR_WIDTH * max(len(str(c)) for c in ordered) + 6
    every = next(k for k in (1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 10 ** 9) if k * width / span >= widest)
    out = [f'<g class="x-ticks" font-size="{TICK_FONT_SIZE}" text-anchor="middle">']
    for c in ordered:
        x = _number(x_of(c))
        out.append(f'<line x1="{x}" y1="{baseline}" x2="{x}" y2="{baseline + 4}" stroke="#000000"/>')
        if c % every == 0 or every == 1:
            out.append(f'<text x="{x}" y="{baseline + 16}">{c}</text>')
    out.append("</g>")
    return out


def _legend(series: Sequence[Series], x: float, y: float) -> list[str]:
    """One row above the plot: a marker and the label of each series."""
    out = ['<g class="legend">']
    for index, s in enumerate(series):
        colour = COLOURS[index % len(COLOURS)]
        out.append(f'<circle cx="{_number(x + 4)}" cy="{_number(y - 4)}" r="{MARKER_RADIUS + 0.5}" fill="{colour}"/>'
                   f'<text x="{_number(x + 12)}" y="{_number(y)}">{escape(s.label)}</text>')
        x += 24 + 0.62 * FONT_SIZE * len(s.label)
    out.append("</g>")
    return out
