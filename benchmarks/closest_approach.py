"""How close sampled trajectories come to each activity's human, without and with close passes.

    python benchmarks/closest_approach.py [--rooms 20] [--per-room 20] [--seed 0]
        [--figure docs/img/closest-approach.png]

Rooms are generated (half bedrooms, half living rooms) and each is sampled twice
with the dataset's settings, ``SamplerConfig(close_passes=False)`` (the sampler
as it was) and ``close_passes=True``. A trajectory's closest approach to an
activity is the least distance from the robot's centre to the activity's human
over its waypoints; every (trajectory, activity instance) pair of a room counts
once. Prints, per activity type, quantiles of it and the share within 0.6, 0.8
and 1.0 m (as a Markdown table), the share of activity instances passed within
1 m by at least one of their room's trajectories, how many of the four sides
of the human (front, left, behind, right: quadrants of their own frame) some
trajectory passes within 1 m, for at-a-distance types the share of
trajectories crossing the human-target segment, and the sampler's
seconds per room (wall and CPU) in both modes. Writes a histogram per type,
before against after.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from planit.dataset import generate_rooms, sample_room
from planit.planning.sampler import SamplerConfig
from planit.world import geometry
from planit.world.draw import write_png
from planit.world.spec import EnvironmentSpec
from planit.world.vocabulary import ActivityType

MODES = {"before": False, "after": True}
WITHIN_M = (0.6, 0.8, 1.0)
QUANTILES = (0.0, 0.1, 0.25, 0.5)
#: Histogram bins, metres; the last bin holds everything farther.
BIN_EDGES_M = np.arange(0.0, 3.01, 0.1)
FONT = cv2.FONT_HERSHEY_SIMPLEX
INK = (40, 40, 40)
COLOURS = {"before": (170, 170, 170), "after": (180, 110, 30)}  # BGR: grey, blue


@dataclass
class Approaches:
    """One mode's measurements, per activity type."""

    #: Closest approach of each (trajectory, instance) pair, metres.
    distance: dict[ActivityType, list[float]] = field(default_factory=dict)
    #: Per instance: whether some trajectory of its room passes within 1 m.
    instance_passed: dict[ActivityType, list[bool]] = field(default_factory=dict)
    #: Per instance: of the human's four sides, how many some trajectory passes within 1 m.
    sides_passed: dict[ActivityType, list[int]] = field(default_factory=dict)
    #: Per (trajectory, at-a-distance instance) pair: whether it crosses the segment.
    crossed: dict[ActivityType, list[bool]] = field(default_factory=dict)
    wall_s: float = 0.0
    cpu_s: float = 0.0


def closest_approaches(waypoints: list[np.ndarray], spec: EnvironmentSpec) -> np.ndarray:
    """Least distance of each trajectory to each activity's human -> (N, A), metres."""
    humans = np.array([spec.humans_by_id[a.human].pose.xy for a in spec.activities])  # (A, 2)
    return np.array(
        [np.linalg.norm(w[:, None, :2] - humans[None], axis=-1).min(axis=0) for w in waypoints]
    ).reshape(len(waypoints), len(humans))


def sides_within(
    waypoints: list[np.ndarray], spec: EnvironmentSpec, radius_m: float = 1.0
) -> np.ndarray:
    """Which sides of each activity's human some trajectory passes within ``radius_m``
    -> (A, 4) bool: front, left, behind, right (quadrants of the human's frame)."""
    points = np.concatenate([w[:, :2] for w in waypoints])  # (sum T, 2)
    sides = np.zeros((len(spec.activities), 4), dtype=bool)
    for a, activity in enumerate(spec.activities):
        pose = spec.humans_by_id[activity.human].pose
        rel = points - pose.xy
        near = np.linalg.norm(rel, axis=1) < radius_m
        bearing = np.arctan2(rel[near, 1], rel[near, 0]) - pose.theta
        quadrant = np.round(bearing / (np.pi / 2)).astype(int) % 4
        sides[a, np.unique(quadrant)] = True
    return sides


def crossings(waypoints: list[np.ndarray], spec: EnvironmentSpec) -> np.ndarray:
    """Whether each trajectory crosses each activity's human-target segment -> (N, A)."""
    h = np.array([spec.humans_by_id[a.human].pose.xy for a in spec.activities]).reshape(-1, 2)
    o = np.array([spec.target_position(a) for a in spec.activities]).reshape(-1, 2)
    return np.array(
        [geometry.segments_cross(w[:-1, :2], w[1:, :2], h, o).any(axis=0) for w in waypoints]
    ).reshape(len(waypoints), len(h))


def measure(
    rooms: list[EnvironmentSpec], per_room: int, seed: int, close_passes: bool
) -> Approaches:
    """Sample every room in one mode and collect its closest approaches."""
    config = SamplerConfig(n_trajectories=per_room, close_passes=close_passes)
    out = Approaches()
    for spec in rooms:
        wall, cpu = time.perf_counter(), time.process_time()
        records = sample_room(spec, seed, config)
        out.wall_s += time.perf_counter() - wall
        out.cpu_s += time.process_time() - cpu
        waypoints = [np.asarray(r.waypoints, dtype=float) for r in records]
        if not waypoints or not spec.activities:
            continue
        distance = closest_approaches(waypoints, spec)
        crossed = crossings(waypoints, spec)
        sides = sides_within(waypoints, spec)
        for a, activity in enumerate(spec.activities):
            kind = activity.type
            out.distance.setdefault(kind, []).extend(distance[:, a].tolist())
            out.instance_passed.setdefault(kind, []).append(bool((distance[:, a] < 1.0).any()))
            out.sides_passed.setdefault(kind, []).append(int(sides[a].sum()))
            if kind.at_a_distance:
                out.crossed.setdefault(kind, []).extend(crossed[:, a].tolist())
    return out


def table(results: dict[str, Approaches]) -> str:
    """Markdown: a row per activity type and mode."""
    quantile_heads = " | ".join(f"q{int(q * 100):02d}" if q else "min" for q in QUANTILES)
    within_heads = " | ".join(f"≤ {m:.1f} m" for m in WITHIN_M)
    head = (
        f"| type | sampler | pairs | {quantile_heads} | {within_heads} "
        "| instances passed ≤ 1 m | sides passed ≤ 1 m | crossing the line |"
    )
    rule = "|---|---|" + "---|" * (len(QUANTILES) + len(WITHIN_M) + 4)
    rows = [head, rule]
    for kind in ActivityType:
        for mode, res in results.items():
            d = np.array(res.distance.get(kind, []))
            if len(d) == 0:
                continue
            quantiles = " | ".join(f"{np.quantile(d, q):.2f}" for q in QUANTILES)
            within = " | ".join(f"{(d <= m).mean():.0%}" for m in WITHIN_M)
            passed = res.instance_passed[kind]
            crossed = res.crossed.get(kind)
            crossing = f"{np.mean(crossed):.0%}" if crossed else "n/a"
            rows.append(
                f"| {kind.value} | {mode} | {len(d)} | {quantiles} | {within} "
                f"| {sum(passed)}/{len(passed)} | {np.mean(res.sides_passed[kind]):.1f} of 4 "
                f"| {crossing} |"
            )
    return "\n".join(rows)


def histogram_panel(kind: ActivityType, results: dict[str, Approaches]) -> np.ndarray:
    """One type's closest-approach histogram, a bar per mode per bin -> (H, W, 3) BGR."""
    width, height, left, right, top, bottom = 460, 250, 44, 12, 40, 36
    image = np.full((height, width, 3), 255, dtype=np.uint8)
    plot_w, plot_h = width - left - right, height - top - bottom
    shares = {}
    for mode, res in results.items():
        d = np.minimum(np.array(res.distance.get(kind, [])), BIN_EDGES_M[-1] - 1e-9)
        counts, _ = np.histogram(d, bins=BIN_EDGES_M)
        shares[mode] = counts / max(len(d), 1)
    top_share = max(0.05, max(float(s.max()) for s in shares.values()))
    within = {
        m: np.mean(np.array(r.distance.get(kind, [np.inf])) <= 1.0) for m, r in results.items()
    }
    title = f"{kind.value}: within 1 m " + " -> ".join(f"{within[m]:.0%}" for m in results)
    if not any(res.distance.get(kind) for res in results.values()):
        title = f"{kind.value}: no instances"
    cv2.putText(image, title, (left, 24), FONT, 0.5, INK, 1, cv2.LINE_AA)
    for frac in (0.0, 0.5, 1.0):
        y = int(top + plot_h * (1 - frac))
        cv2.line(image, (left, y), (left + plot_w, y), (225, 225, 225), 1)
        label = f"{frac * top_share:.0%}"
        cv2.putText(image, label, (4, y + 4), FONT, 0.35, INK, 1, cv2.LINE_AA)
    n_bins = len(BIN_EDGES_M) - 1
    bin_w = plot_w / n_bins
    for m, (mode, share) in enumerate(shares.items()):
        for b, s in enumerate(share):
            xa = int(left + b * bin_w + m * bin_w / 2)
            y = int(top + plot_h * (1 - s / top_share))
            cv2.rectangle(
                image, (xa, y), (int(xa + bin_w / 2) - 1, top + plot_h), COLOURS[mode], -1
            )
    for metres in range(4):
        x = int(left + metres / BIN_EDGES_M[-1] * plot_w)
        cv2.line(image, (x, top + plot_h), (x, top + plot_h + 4), INK, 1)
        text = f"{metres} m" if metres < 3 else "3+ m"
        x_text = x - 10 if metres < 3 else x - 30
        cv2.putText(image, text, (x_text, height - 14), FONT, 0.38, INK, 1, cv2.LINE_AA)
    one_metre = int(left + 1.0 / BIN_EDGES_M[-1] * plot_w)
    for y in range(top, top + plot_h, 8):
        cv2.line(image, (one_metre, y), (one_metre, y + 4), (60, 60, 200), 1)
    return image


def figure(results: dict[str, Approaches]) -> np.ndarray:
    """The six panels in two rows, with a legend strip on top -> (H, W, 3) BGR."""
    panels = [histogram_panel(kind, results) for kind in ActivityType]
    rows = [np.hstack(panels[:3]), np.hstack(panels[3:])]
    legend = np.full((30, rows[0].shape[1], 3), 255, dtype=np.uint8)
    x = 44
    for mode, colour in COLOURS.items():
        cv2.rectangle(legend, (x, 10), (x + 12, 22), colour, -1)
        words = "without close passes" if mode == "before" else "with close passes"
        cv2.putText(legend, words, (x + 18, 21), FONT, 0.45, INK, 1, cv2.LINE_AA)
        x += 230
    caption = "share of (trajectory, activity) pairs by closest approach to the human"
    cv2.putText(legend, caption, (x + 20, 21), FONT, 0.45, INK, 1, cv2.LINE_AA)
    return np.vstack([legend, *rows])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rooms", type=int, default=20)
    parser.add_argument("--per-room", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--figure", type=Path, default=Path("docs/img/closest-approach.png"))
    args = parser.parse_args()
    rooms = [
        r.spec for r in generate_rooms(args.rooms // 2, args.rooms - args.rooms // 2, args.seed)
    ]
    results = {
        mode: measure(rooms, args.per_room, args.seed, close) for mode, close in MODES.items()
    }
    print(f"{len(rooms)} rooms (seed {args.seed}), {args.per_room} trajectories per room\n")
    print(table(results))
    print()
    for mode, res in results.items():
        print(
            f"sampler {mode}: {res.wall_s / len(rooms):.2f} s per room wall, "
            f"{res.cpu_s / len(rooms):.2f} s CPU"
        )
    write_png(figure(results), args.figure)
    print(f"wrote {args.figure}")


if __name__ == "__main__":
    main()
