"""Pictures of true preferences: each one's cost over a room's floor, side by side.

    python -m planit.preference_map docs/img/preference-proxemic.png

draws, for generated rooms (one row each), the cost of every preference of
:mod:`planit.preferences` (one column each) over the room's top-down drawing.
Each panel is scaled to its own 98th percentile (``TOP_QUANTILE``): the PlanIt
density has needle-like peaks at people that would otherwise leave the rest of
the map black; costs above it saturate. Colours follow the square root of the
cost (``GAMMA``), so that mild costs (the proxemic egg of personal space) show
beside the steep ones; the colour bar is labelled in costs. The costs are those
of the robot's centre standing there. BGR uint8 images; opencv only.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from planit.affordance.densities import FloatArray
from planit.preferences import PREFERENCE_NAMES, get_preference
from planit.world.draw import draw_environment, metres_of_pixels
from planit.world.spec import EnvironmentSpec

#: Each panel's colours run from 0 to this quantile of its costs over the floor.
TOP_QUANTILE = 0.98
#: Colour is (cost / top) ** GAMMA.
GAMMA = 0.5
COLOURMAP = cv2.COLORMAP_INFERNO
FONT = cv2.FONT_HERSHEY_SIMPLEX
INK = (40, 40, 40)
BAR_PX = 80
#: The rooms of the committed picture: one with watching, interacting and walking, one
#: with working, reaching, sitting and walking (generator seed, room id).
DOC_ROOMS: tuple[tuple[int, str], ...] = ((7, "living-room-s7-001"), (3, "bedroom-s3-001"))


def _colourise(values: FloatArray, top: float) -> np.ndarray:
    """Values (H, W) from 0 to ``top`` as colours (H, W, 3)."""
    scaled = np.clip(values / top, 0.0, 1.0) ** GAMMA if top > 0 else np.zeros(values.shape)
    return cv2.applyColorMap((scaled * 255).astype(np.uint8), COLOURMAP)


def _colour_bar(canvas: np.ndarray, x: int, y0: int, y1: int, top: float) -> None:
    """A vertical colour bar from 0 (bottom) to ``top`` at column ``x`` of ``canvas``,
    labelled in costs."""
    ramp = np.linspace(255, 0, y1 - y0).astype(np.uint8)[:, None].repeat(14, axis=1)
    canvas[y0:y1, x : x + 14] = cv2.applyColorMap(ramp, COLOURMAP)
    cv2.rectangle(canvas, (x, y0), (x + 14, y1), INK, 1)
    for frac in (0.0, 0.5, 1.0):
        y = int(y1 - frac * (y1 - y0))
        cost = frac ** (1 / GAMMA) * top
        cv2.putText(canvas, f"{cost:.2g}", (x + 18, y + 4), FONT, 0.38, INK, 1, cv2.LINE_AA)


def preference_map(spec: EnvironmentSpec, name: str, *, px_per_m: float = 80) -> np.ndarray:
    """The room's drawing with the cost of the preference ``name`` over its floor."""
    image = draw_environment(spec, px_per_m=px_per_m, title=f"{spec.id}: {name} preference")
    coords, inside = metres_of_pixels(spec, image.shape[:2], px_per_m)
    values = np.zeros(image.shape[:2])
    values[inside] = get_preference(name)(coords[inside], spec)
    top = float(np.quantile(values[inside], TOP_QUANTILE))
    blend = cv2.addWeighted(image, 0.45, _colourise(values, top), 0.55, 0.0)
    image[inside] = blend[inside]
    canvas = np.full((image.shape[0], image.shape[1] + BAR_PX, 3), 255, dtype=np.uint8)
    canvas[:, : image.shape[1]] = image
    _colour_bar(canvas, image.shape[1] + 10, 70, image.shape[0] - 30, top)
    return canvas


def side_by_side(
    specs: Sequence[EnvironmentSpec],
    names: Sequence[str] = PREFERENCE_NAMES,
    *,
    px_per_m: float = 80,
) -> np.ndarray:
    """One row per room, one column per preference, on a white background."""
    panels = [[preference_map(spec, name, px_per_m=px_per_m) for name in names] for spec in specs]
    height = max(p.shape[0] for row in panels for p in row)
    width = max(p.shape[1] for row in panels for p in row)
    out = np.full((height * len(specs), width * len(names), 3), 255, dtype=np.uint8)
    for i, row in enumerate(panels):
        for j, panel in enumerate(row):
            top, left = i * height, j * width
            out[top : top + panel.shape[0], left : left + panel.shape[1]] = panel
    return out


def doc_rooms() -> list[EnvironmentSpec]:
    """The generated rooms of :data:`DOC_ROOMS`."""
    from planit.dataset import generate_rooms

    specs = []
    for seed, room_id in DOC_ROOMS:
        rooms = generate_rooms(3, 3, seed=seed)
        specs.append(next(r.spec for r in rooms if r.id == room_id))
    return specs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="PNG to write.")
    args = parser.parse_args()
    image = side_by_side(doc_rooms())
    if not cv2.imwrite(str(args.out), image, [cv2.IMWRITE_PNG_COMPRESSION, 9]):
        raise SystemExit(f"could not write {args.out}")
    print(f"wrote {args.out} ({image.shape[1]} x {image.shape[0]})")


if __name__ == "__main__":
    main()
