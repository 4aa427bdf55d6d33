"""The evaluation report: a Markdown table laid out like the paper's Table I, and charts.

Charts are drawn with opencv (bars with standard-error whiskers, a line with
a band), so the report needs nothing beyond what rendering already uses.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import cv2
import numpy as np

from planit.evaluation.metrics import NDCG_CUTOFFS, Summary
from planit.world.draw import write_png

FONT = cv2.FONT_HERSHEY_SIMPLEX
INK = (40, 40, 40)
PALETTE = [
    (180, 119, 31), (14, 127, 255), (44, 160, 44), (40, 39, 214), (189, 103, 148),
    (75, 86, 140), (194, 119, 227), (127, 127, 127), (34, 189, 188), (207, 190, 23),
]  # fmt: skip

Results = Mapping[str, Mapping[str, Summary]]  # method -> metric -> summary


def cell(summary: Summary | None) -> str:
    if summary is None or summary.n == 0:
        return "n/a"
    se = "" if math.isnan(summary.se) else f" ({summary.se:.3f})"
    return f"{summary.mean:.3f}{se}"


def table_one(
    rows: Sequence[tuple[str, Mapping[str, Summary | None]]], categories: Sequence[str]
) -> str:
    """Markdown rows: a method per row, a category per column, misclassification (se)."""
    head = "| method | " + " | ".join(c.replace("_", " ") for c in categories) + " |"
    rule = "|---|" + "---|" * len(categories)
    body = [
        f"| {name} | " + " | ".join(cell(r.get(c)) for c in categories) + " |" for name, r in rows
    ]
    return "\n".join([head, rule, *body])


def bar_chart(title: str, results: Results, *, width: int = 900, height: int = 360) -> np.ndarray:
    """nDCG@1, @3, @5, full: a group of bars per cut-off, a bar per method, se whiskers."""
    methods = list(results)
    left, right, top, bottom = 60, 170, 50, 50
    image = np.full((height, width, 3), 255, dtype=np.uint8)
    plot_w, plot_h = width - left - right, height - top - bottom
    cv2.putText(image, title, (left, 30), FONT, 0.6, INK, 1, cv2.LINE_AA)
    for frac in (0.0, 0.25, 0.5, 0.75, 1.0):
        y = int(top + plot_h * (1 - frac))
        cv2.line(image, (left, y), (left + plot_w, y), (225, 225, 225), 1)
        cv2.putText(image, f"{frac:.2f}", (12, y + 4), FONT, 0.4, INK, 1, cv2.LINE_AA)
    group_w = plot_w / len(NDCG_CUTOFFS)
    bar_w = group_w * 0.8 / max(len(methods), 1)
    for g, k in enumerate(NDCG_CUTOFFS):
        key = f"ndcg@{k or 'all'}"
        x0 = left + g * group_w + group_w * 0.1
        label = f"nDCG@{k}" if k else "nDCG (all)"
        cv2.putText(image, label, (int(x0), height - 20), FONT, 0.45, INK, 1, cv2.LINE_AA)
        for m, method in enumerate(methods):
            s = results[method].get(key)
            if s is None or s.n == 0:
                continue
            colour = PALETTE[m % len(PALETTE)]
            xa, xb = int(x0 + m * bar_w), int(x0 + (m + 1) * bar_w) - 2
            y = int(top + plot_h * (1 - max(0.0, min(1.0, s.mean))))
            cv2.rectangle(image, (xa, y), (xb, top + plot_h), colour, -1)
            if not math.isnan(s.se):
                ya = int(top + plot_h * (1 - min(1.0, s.mean + s.se)))
                yb = int(top + plot_h * (1 - max(0.0, s.mean - s.se)))
                xc = (xa + xb) // 2
                cv2.line(image, (xc, ya), (xc, yb), INK, 1)
    for m, method in enumerate(methods):
        y = top + 14 + 18 * m
        cv2.rectangle(
            image,
            (width - right + 16, y - 10),
            (width - right + 28, y),
            PALETTE[m % len(PALETTE)],
            -1,
        )
        cv2.putText(image, method, (width - right + 34, y), FONT, 0.42, INK, 1, cv2.LINE_AA)
    return image


def curve_chart(title: str, curves: Mapping[str, Sequence[tuple[int, float, float]]]) -> np.ndarray:
    """Misclassification against annotators used per trajectory, a line per category."""
    width, height, left, right, top, bottom = 700, 360, 60, 150, 50, 50
    image = np.full((height, width, 3), 255, dtype=np.uint8)
    plot_w, plot_h = width - left - right, height - top - bottom
    cv2.putText(image, title, (left, 30), FONT, 0.55, INK, 1, cv2.LINE_AA)
    xs = sorted({m for c in curves.values() for m, _, _ in c}) or [1]
    lo, hi = 0.0, 0.6

    def px(m: float, v: float) -> tuple[int, int]:
        span = max(xs[-1] - xs[0], 1)
        x = left + (m - xs[0]) / span * plot_w
        return int(x), int(top + plot_h * (1 - (v - lo) / (hi - lo)))

    for v in np.linspace(lo, hi, 7):
        _, y = px(xs[0], v)
        cv2.line(image, (left, y), (left + plot_w, y), (225, 225, 225), 1)
        cv2.putText(image, f"{v:.1f}", (18, y + 4), FONT, 0.4, INK, 1, cv2.LINE_AA)
    for m in xs:
        x, _ = px(m, lo)
        cv2.putText(image, str(m), (x - 4, height - 28), FONT, 0.45, INK, 1, cv2.LINE_AA)
    cv2.putText(
        image, "annotators per trajectory used for training", (left, height - 8), FONT, 0.42, INK, 1
    )
    for i, (name, full) in enumerate(curves.items()):
        colour = PALETTE[i % len(PALETTE)]
        curve = [(m, v, sd) for m, v, sd in full if math.isfinite(v)]  # n/a points are not drawn
        points = [px(m, v) for m, v, _ in curve]
        for (m, v, sd), p in zip(curve, points, strict=True):
            cv2.circle(image, p, 4, colour, -1, cv2.LINE_AA)
            if math.isfinite(sd) and sd > 0:
                cv2.line(image, px(m, v - sd), px(m, v + sd), colour, 1)
        if len(points) > 1:
            cv2.polylines(image, [np.array(points, dtype=np.int32)], False, colour, 2, cv2.LINE_AA)
        y = top + 14 + 18 * i
        cv2.rectangle(image, (width - right + 16, y - 10), (width - right + 28, y), colour, -1)
        cv2.putText(image, name.replace("_", " "), (width - right + 34, y), FONT, 0.42, INK, 1)
    return image


def save(image: np.ndarray, directory: Path, name: str) -> str:
    write_png(image, directory / name)
    return name
