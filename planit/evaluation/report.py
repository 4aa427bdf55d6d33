"""The evaluation report: a Markdown table laid out like the paper's Table I, and charts.

Methods keep their ids in code (``hicmcc``, ``planit-max``); the report shows
the paper's names (:data:`DISPLAY_NAMES`). Charts are drawn with opencv (bars
with standard-error whiskers, lines with sd whiskers), so the report needs
nothing beyond what rendering already uses.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import cv2
import numpy as np

from planit.evaluation.learned import AGGREGATIONS
from planit.evaluation.metrics import NDCG_CUTOFFS, Summary, paired_difference
from planit.evaluation.protocol import BASELINES, BEYOND_PAPER, LEARNED, CurvePoint
from planit.world.draw import write_png

FONT = cv2.FONT_HERSHEY_SIMPLEX
INK = (40, 40, 40)
PALETTE = [
    (180, 119, 31), (14, 127, 255), (44, 160, 44), (40, 39, 214), (189, 103, 148),
    (75, 86, 140), (194, 119, 227), (127, 127, 127), (34, 189, 188), (207, 190, 23),
]  # fmt: skip

Results = Mapping[str, Mapping[str, Summary]]  # method -> metric -> summary
ByCategory = Mapping[str, Results]  # category -> method -> metric -> summary

#: What the report calls each method: the paper's names, then ours.
DISPLAY_NAMES: dict[str, str] = {
    "chance": "Chance",
    "mcp": "MCP",
    "mcc": "MCC",
    "hic": "HIC",
    "hicmcc": "HICMCC",
    "tpp": "TPP",
    "gbm": "GBM",
    **{f"planit-{how}": f"PlanIt ({how})" for how in AGGREGATIONS},
}


def display(method: str) -> str:
    return DISPLAY_NAMES.get(method, method)


def plural(category: str) -> str:
    return category.replace("_", " ") + "s"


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


def _rate(results: ByCategory, category: str, method: str) -> Summary | None:
    return results.get(category, {}).get(method, {}).get("misclassification")


def table_rows(
    within: ByCategory, cross: ByCategory, categories: Sequence[str]
) -> list[tuple[str, dict[str, Summary | None]]]:
    """Table I's rows: the paper's baselines, GBM, then PlanIt within and cross category."""
    rows = [
        (display(m), {c: _rate(within, c, m) for c in categories})
        for m in (*BASELINES, *BEYOND_PAPER)
    ]
    for kind, results in (("within", within), ("cross", cross)):
        rows += [
            (f"{display(m)}, {kind} category", {c: _rate(results, c, m) for c in categories})
            for m in LEARNED
        ]
    return rows


def _defined_rates(within: ByCategory, category: str) -> dict[str, Summary]:
    """The misclassification of each method with a defined one in ``category``."""
    rates = {}
    for m in within.get(category, {}):
        s = _rate(within, category, m)
        if s is not None and s.n > 0 and math.isfinite(s.mean):
            rates[m] = s
    return rates


#: Below this a paired se is rounding: the two methods differ by the same amount in every room.
_SE_FLOOR = 1e-12


def _paired(ours: str, other: str, rates: Mapping[str, Summary]) -> str:
    """ "margin (paired se), margin/se" of ``ours`` below ``other``; positive: ours is better."""
    d = paired_difference(rates[other], rates[ours])
    if d.n == 0:
        return "n/a (no room where both are defined)"
    rooms = f"{d.n} room" + ("s" if d.n != 1 else "")
    if not math.isfinite(d.se) or d.se < _SE_FLOOR:
        return f"{d.mean:+.3f} (paired se n/a), margin/se n/a, {rooms}"
    return f"{d.mean:+.3f} (paired se {d.se:.3f}), margin/se {d.mean / d.se:.1f}, {rooms}"


def margin_lines(within: ByCategory, categories: Sequence[str]) -> list[str]:
    """Per category: PlanIt's best aggregation against the best of the paper's baselines and
    against GBM, each as a per-room paired difference of misclassification rates."""
    lines = []
    for c in categories:
        rates = _defined_rates(within, c)
        learned = [m for m in LEARNED if m in rates]
        paper = [m for m in BASELINES if m in rates]
        if not learned or not paper:
            lines.append(f"- {plural(c)}: n/a (PlanIt or every baseline undefined).")
            continue
        ours = min(learned, key=lambda m: rates[m].mean)
        best = min(paper, key=lambda m: rates[m].mean)
        line = (
            f"- {plural(c)}: {display(ours)} {cell(rates[ours])} against the best baseline, "
            f"{display(best)} {cell(rates[best])}: {_paired(ours, best, rates)}"
        )
        if "gbm" in rates:
            line += f"; against GBM {cell(rates['gbm'])}: {_paired(ours, 'gbm', rates)}"
        lines.append(line + ".")
    return lines


def _signed(d: Summary) -> str:
    """A paired difference as "+0.012 (0.004)"; "n/a" with no room, "(se n/a)" with one."""
    if d.n == 0:
        return "n/a"
    se = f"{d.se:.3f}" if math.isfinite(d.se) else "se n/a"
    return f"{d.mean:+.3f} ({se})"


def true_cost_lines(
    truths: Mapping[str, Mapping[str, Mapping[str, Summary]]],
    learned: Mapping[str, ByCategory],
    categories: Sequence[str],
) -> list[str]:
    """Why the product trails max: the true cost's aggregations on each simulated crowd
    (``truths``: crowd -> category -> aggregation -> misclassification,
    :func:`planit.evaluation.true_cost.true_cost_rates`), beside PlanIt (product) minus
    PlanIt (max) on each of Table I's crowds (``learned``: crowd -> its within results);
    then, for each crowd in both, Table I's ceiling: the true cost (max) over TPP and
    PlanIt (max) minus it, paired over the same rooms."""
    head = "| crowd | category | max | mean | sum | product | product - max (paired) |"
    rows = [head, "|---|---|---|---|---|---|---|"]
    for crowd, by_category in truths.items():
        for c in categories:
            r = by_category.get(c)
            if r is None:
                continue
            gap = paired_difference(r["product"], r["max"])
            rows.append(
                f"| {crowd} | {c.replace('_', ' ')} | {cell(r['max'])} | {cell(r['mean'])} | "
                f"{cell(r['sum'])} | {cell(r['product'])} | {_signed(gap)} |"
            )
    gaps, ceilings = [], []
    for crowd, within in learned.items():
        for c in categories:
            rates = _defined_rates(within, c)
            if "planit-product" in rates and "planit-max" in rates:
                d = paired_difference(rates["planit-product"], rates["planit-max"])
                gaps.append(f"{crowd}, {plural(c)}: {_signed(d)}")
            true_max = truths.get(crowd, {}).get(c, {}).get("max")
            if true_max is None or "tpp" not in rates or "planit-max" not in rates:
                continue
            rates = {**rates, "truth": true_max}
            ceilings.append(
                f"- `{crowd}` crowd, {plural(c)}: the true cost (max) {cell(true_max)}; over "
                f"TPP {_paired('truth', 'tpp', rates)}; PlanIt (max) minus it "
                f"{_paired('truth', 'planit-max', rates)}."
            )
    ceiling_lines = [
        "Table I's margins have a ceiling: the crowd's own true cost (max), scored on the "
        "same rooms in the same folds, paired:",
        "",
        *ceilings,
        "",
    ]
    return [
        "## Why the paper-form (product) aggregation trails max",
        "",
        "A simulated annotator scores a trajectory by its worst segment, so the labels say "
        "how bad its worst moment was, not how long it stayed near people. Handed each "
        "simulated crowd's own true waypoint cost (no annotator noise), the aggregations "
        "rank the same labels as below (misclassification, se over rooms; `product` is "
        "Σ log(1 + c / c_bad), c_bad the crowd's bad threshold, the learned product's "
        "shape; `planit.evaluation.true_cost`). What the truth loses by adding waypoints "
        "up, the learned product cannot be expected to win back.",
        "",
        *rows,
        "",
        "PlanIt (product) minus PlanIt (max), within category, paired over rooms (Table I): "
        + ("; ".join(gaps) if gaps else "n/a")
        + ".",
        "",
        *(ceiling_lines if ceilings else []),
    ]


def curve_table(curves: Mapping[str, Mapping[str, Sequence[CurvePoint]]]) -> list[str]:
    """Markdown, a table per category: a row per method, a column per training size."""
    lines: list[str] = []
    for c, by_method in curves.items():
        sizes = next(iter(by_method.values()), [])
        head = [*(str(n) for n, _, _ in sizes[:-1]), f"all ({sizes[-1][0]})" if sizes else ""]
        lines += [
            f"{plural(c).capitalize()}, labels used per fold:",
            "",
            "| method | " + " | ".join(head) + " |",
            "|---|" + "---|" * len(head),
        ]
        for m, curve in by_method.items():
            cells = [f"{v:.3f} (sd {sd:.3f})" if math.isfinite(v) else "n/a" for _, v, sd in curve]
            lines.append(f"| {display(m)} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def options_table(
    compared: Mapping[float, Mapping[str, Mapping[str, Summary]]],
    categories: Sequence[str],
    *,
    crowd: str = "planit",
) -> list[str]:
    """The beyond-the-paper options against the plain model, per spammer share, on crowds
    judging by the preference ``crowd``; with each option's paired margin over plain."""
    head = "| spammers | variant | " + " | ".join(c.replace("_", " ") for c in categories) + " |"
    rows = [head, "|---|---|" + "---|" * len(categories)]
    mean_by_variant: dict[str, list[float]] = {}
    margins: list[str] = []
    for share, variants in compared.items():
        for variant, by_category in variants.items():
            cells = " | ".join(cell(by_category.get(c)) for c in categories)
            rows.append(f"| {share:.0%} | {variant} | {cells} |")
            mean_by_variant.setdefault(variant, []).extend(
                by_category[c].mean
                for c in categories
                if c in by_category and math.isfinite(by_category[c].mean)  # n/a is left out
            )
        plain = variants.get("plain", {})
        for variant, by_category in variants.items():
            if variant == "plain":
                continue
            parts = [
                f"{c.replace('_', ' ')} "
                + _paired(variant, "plain", {variant: by_category[c], "plain": plain[c]})
                for c in categories
                if c in by_category and c in plain
            ]
            margins.append(f"- {share:.0%} spammers, {variant}: " + "; ".join(parts) + ".")
    means = {v: float(np.mean(m)) if m else math.nan for v, m in mean_by_variant.items()}
    best = min((v for v in means if math.isfinite(means[v])), key=means.__getitem__, default="n/a")
    summary = ", ".join(f"{v} {m:.3f}" for v, m in means.items())
    return [
        f"## Beyond the paper: background component and reliability weights ({crowd} crowd)",
        "",
        "Misclassification rate (standard error) of PlanIt (max), within category, on the "
        "same trajectories labelled again by simulated crowds judging by the "
        f"`{crowd}` preference with 0 %, 10 % and 30 % spammers (30 annotators, 3 labels "
        "per trajectory, 10 % label noise). Reliability weights are the service's "
        "`PLANIT_LEARN_RELIABILITY_WEIGHTS` (`planit.reliability`; simulated crowds have "
        "no gold, so each annotator's weight is their agreement with the others).",
        "",
        *rows,
        "",
        f"Mean over spammer shares and categories: {summary}; best: **{best}**.",
        "",
        "Margins over plain (plain's misclassification minus the option's, positive when "
        "the option is better), paired over the same test rooms:",
        "",
        *margins,
        "",
    ]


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
        cv2.putText(
            image, display(method), (width - right + 34, y), FONT, 0.42, INK, 1, cv2.LINE_AA
        )
    return image


def curve_chart(
    title: str,
    curves: Mapping[str, Sequence[CurvePoint]],
    *,
    x_label: str = "labels used for training (log scale)",
) -> np.ndarray:
    """Misclassification (y) against training size (x, log scale), a line per curve."""
    width, height, left, right, top, bottom = 760, 360, 60, 210, 50, 50
    image = np.full((height, width, 3), 255, dtype=np.uint8)
    plot_w, plot_h = width - left - right, height - top - bottom
    cv2.putText(image, title, (left, 30), FONT, 0.55, INK, 1, cv2.LINE_AA)
    xs = sorted({m for c in curves.values() for m, _, _ in c if m > 0}) or [1]
    lo, hi = 0.0, 0.6
    span = max(math.log(xs[-1] / xs[0]), 1e-9)

    def px(m: float, v: float) -> tuple[int, int]:
        x = left + math.log(max(m, xs[0]) / xs[0]) / span * plot_w if len(xs) > 1 else left
        return int(x), int(top + plot_h * (1 - (v - lo) / (hi - lo)))

    for v in np.linspace(lo, hi, 7):
        _, y = px(xs[0], v)
        cv2.line(image, (left, y), (left + plot_w, y), (225, 225, 225), 1)
        cv2.putText(image, f"{v:.1f}", (18, y + 4), FONT, 0.4, INK, 1, cv2.LINE_AA)
    for m in xs:
        x, _ = px(m, lo)
        cv2.putText(image, str(m), (x - 8, height - 28), FONT, 0.4, INK, 1, cv2.LINE_AA)
    cv2.putText(image, x_label, (left, height - 8), FONT, 0.42, INK, 1)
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
        cv2.putText(image, name, (width - right + 34, y), FONT, 0.42, INK, 1)
    return image


def save(image: np.ndarray, directory: Path, name: str) -> str:
    write_png(image, directory / name)
    return name
