"""Charts drawn on the server as inline SVG, so the pages need no script and no library."""

from __future__ import annotations

import math
from collections.abc import Sequence

from markupsafe import Markup, escape

WIDTH, HEIGHT = 480, 240
LEFT, RIGHT, TOP, BOTTOM = 72, 14, 14, 44


def _ticks(lo: float, hi: float, n: int = 3) -> list[float]:
    if hi == lo:
        return [lo]
    return [lo + (hi - lo) * i / (n - 1) for i in range(n)]


def _label(x: float) -> str:
    return f"{x:.4g}"


def trace_svg(
    series: Sequence[tuple[str, Sequence[float]]],
    *,
    title: str,
    x_label: str = "EM iteration (0: the start)",
    y_label: str = "log-likelihood per waypoint",
) -> Markup:
    """A line per ``(name, values)`` over index 0, 1, …, on shared axes; non-finite values skipped.

    Each line has the class ``series-K`` (K its position) and a ``<title>`` with its name
    and last value; the axes carry their labels and the extreme values as ticks.
    """
    points = [
        (name, [(i, float(v)) for i, v in enumerate(values) if math.isfinite(float(v))])
        for name, values in series
    ]
    ys = [y for _, ps in points for _, y in ps]
    if not ys:
        return Markup(f'<p class="chart-empty">{escape(title)}: no finite values to plot.</p>')
    n = max(i for _, ps in points for i, _ in ps)
    lo, hi = min(ys), max(ys)
    pad = (hi - lo) * 0.05 or max(abs(hi) * 0.01, 1e-9)
    y0, y1 = lo - pad, hi + pad
    plot_w, plot_h = WIDTH - LEFT - RIGHT, HEIGHT - TOP - BOTTOM

    def sx(i: float) -> float:
        return LEFT + (plot_w * i / n if n else plot_w / 2)

    def sy(y: float) -> float:
        return TOP + plot_h * (y1 - y) / (y1 - y0)

    parts = [
        f'<svg class="trace" viewBox="0 0 {WIDTH} {HEIGHT}" role="img" '
        f'aria-label="{escape(title)}"><title>{escape(title)}</title>',
        f'<line class="frame" x1="{LEFT}" y1="{TOP}" x2="{LEFT}" y2="{TOP + plot_h}"/>',
        f'<line class="frame" x1="{LEFT}" y1="{TOP + plot_h}" x2="{LEFT + plot_w}" '
        f'y2="{TOP + plot_h}"/>',
    ]
    for y in _ticks(lo, hi):
        parts.append(
            f'<line class="grid" x1="{LEFT}" y1="{sy(y):.1f}" x2="{LEFT + plot_w}" '
            f'y2="{sy(y):.1f}"/>'
            f'<text class="axis" x="{LEFT - 6}" y="{sy(y) + 4:.1f}" text-anchor="end">'
            f"{_label(y)}</text>"
        )
    for i in sorted({0, n // 2, n}):
        parts.append(
            f'<text class="axis" x="{sx(i):.1f}" y="{TOP + plot_h + 16}" '
            f'text-anchor="middle">{i}</text>'
        )
    parts.append(
        f'<text class="axis axis-label" x="{LEFT + plot_w / 2:.1f}" y="{HEIGHT - 6}" '
        f'text-anchor="middle">{escape(x_label)}</text>'
        f'<text class="axis axis-label" transform="translate(14 {TOP + plot_h / 2:.1f}) '
        f'rotate(-90)" text-anchor="middle">{escape(y_label)}</text>'
    )
    for k, (name, ps) in enumerate(points):
        if not ps:
            continue
        coords = " ".join(f"{sx(i):.1f},{sy(y):.1f}" for i, y in ps)
        last = f"{escape(name)}: {len(ps) - 1} iterations, last {_label(ps[-1][1])}"
        parts.append(
            f'<g class="series-{k}"><title>{last}</title>'
            f'<polyline points="{coords}" fill="none"/>'
            + "".join(f'<circle cx="{sx(i):.1f}" cy="{sy(y):.1f}" r="2.5"/>' for i, y in ps)
            + "</g>"
        )
    parts.append("</svg>")
    return Markup("".join(parts))
