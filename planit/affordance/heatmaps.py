"""Pictures of a learned model: per-activity heatmaps, edge curves, a room's cost map.

- :func:`activity_heatmap`: Ψ_a over a 2 m x 2 m top view, the human at the
  centre facing +x, the target 1 m to the right for at-a-distance types
  (0.5 m for close-proximity ones), as in the paper's figures.
- :func:`edge_curve`: the Beta edge preference from the human (0) to the target (1).
- :func:`room_cost_map`: c(t | E) over the room's top-down drawing.

BGR uint8 images with axes in metres and a colour bar; opencv only.
"""

from __future__ import annotations

import cv2
import numpy as np

from planit.affordance.densities import FloatArray, log_beta
from planit.affordance.features import Instances, grid_features
from planit.affordance.model import cost_map, log_psi
from planit.affordance.params import AT_A_DISTANCE, TYPES, AffordanceParams
from planit.world.draw import draw_environment, metres_of_pixels
from planit.world.spec import EnvironmentSpec

FONT = cv2.FONT_HERSHEY_SIMPLEX
INK = (40, 40, 40)
COLOURMAP = cv2.COLORMAP_INFERNO
#: Half the side of the canonical view, metres.
VIEW_HALF_M = 1.0
VIEW_PX = 360
MARGIN = 56


def _colourise(values: FloatArray) -> tuple[np.ndarray, float]:
    """Values (H, W) scaled by their maximum to a colour image; and that maximum."""
    top = float(np.nanmax(values)) if np.isfinite(values).any() else 0.0
    scaled = np.zeros(values.shape) if top <= 0 else np.nan_to_num(values / top)
    grey = np.clip(scaled * 255.0, 0, 255).astype(np.uint8)
    return cv2.applyColorMap(grey, COLOURMAP), top


def _colour_bar(image: np.ndarray, x: int, y0: int, y1: int, top: float, label: str) -> None:
    ramp = np.linspace(255, 0, y1 - y0).astype(np.uint8)[:, None].repeat(14, axis=1)
    image[y0:y1, x : x + 14] = cv2.applyColorMap(ramp, COLOURMAP)
    cv2.rectangle(image, (x, y0), (x + 14, y1), INK, 1)
    for frac in (0.0, 0.5, 1.0):
        yy = int(y1 - frac * (y1 - y0))
        cv2.putText(image, f"{frac * top:.2g}", (x + 18, yy + 4), FONT, 0.38, INK, 1, cv2.LINE_AA)
    cv2.putText(image, label, (x - 6, y0 - 8), FONT, 0.4, INK, 1, cv2.LINE_AA)


def canonical_instances(type_index: int) -> Instances:
    """One instance of a type: human at the origin facing +x, target on +x."""
    distance = 1.0 if AT_A_DISTANCE[type_index] else 0.5
    return Instances(
        np.array([type_index], dtype=np.int64),
        np.zeros((1, 2)),
        np.array([[distance, 0.0]]),
        np.zeros(1),
    )


def psi_grid(params: AffordanceParams, type_index: int, n: int = VIEW_PX) -> FloatArray:
    """Ψ_a on an n x n grid over [-1, 1] m squared (row 0 at +y), shape (n, n)."""
    ticks = np.linspace(-VIEW_HALF_M, VIEW_HALF_M, n)
    xs, ys = np.meshgrid(ticks, ticks[::-1])
    points = np.stack([xs.ravel(), ys.ravel()], axis=1)
    f = grid_features(points, canonical_instances(type_index))
    return np.exp(log_psi(f, params)).reshape(n, n)


def activity_heatmap(params: AffordanceParams, type_index: int) -> np.ndarray:
    """The planning affordance of one activity type in its canonical top view."""
    values = psi_grid(params, type_index)
    colours, top = _colourise(values)
    h = w = VIEW_PX
    image = np.full((h + 2 * MARGIN, w + 2 * MARGIN + 70, 3), 255, dtype=np.uint8)
    image[MARGIN : MARGIN + h, MARGIN : MARGIN + w] = colours
    cv2.rectangle(image, (MARGIN, MARGIN), (MARGIN + w, MARGIN + h), INK, 1)

    def px(x: float, y: float) -> tuple[int, int]:
        return (
            int(MARGIN + (x + VIEW_HALF_M) / (2 * VIEW_HALF_M) * w),
            int(MARGIN + (VIEW_HALF_M - y) / (2 * VIEW_HALF_M) * h),
        )

    for m in (-1.0, -0.5, 0.0, 0.5, 1.0):
        u, _ = px(m, 0)
        _, v = px(0, m)
        cv2.putText(image, f"{m:g}", (u - 10, MARGIN + h + 18), FONT, 0.4, INK, 1, cv2.LINE_AA)
        cv2.putText(image, f"{m:g}", (MARGIN - 34, v + 4), FONT, 0.4, INK, 1, cv2.LINE_AA)
    cv2.putText(image, "x (m)", (MARGIN + w // 2 - 16, MARGIN + h + 40), FONT, 0.45, INK, 1)
    target = canonical_instances(type_index).target[0]
    cv2.circle(image, px(0, 0), 9, (255, 255, 255), 2, cv2.LINE_AA)
    cv2.arrowedLine(image, px(0, 0), px(0.3, 0), (255, 255, 255), 2, cv2.LINE_AA, tipLength=0.3)
    cv2.drawMarker(image, px(*target), (80, 220, 80), cv2.MARKER_SQUARE, 14, 2)
    kind = TYPES[type_index].value
    cv2.putText(
        image,
        f"{kind}: human (circle) facing the target (square)",
        (MARGIN, 32),
        FONT,
        0.5,
        INK,
        1,
        cv2.LINE_AA,
    )
    _colour_bar(image, MARGIN + w + 16, MARGIN, MARGIN + h, top, "cost")
    return image


def edge_curve(params: AffordanceParams, type_index: int) -> np.ndarray:
    """The Beta edge density of an at-a-distance type, human at 0, target at 1."""
    if not AT_A_DISTANCE[type_index]:
        raise ValueError(f"{TYPES[type_index].value} is a close-proximity activity: no edge term")
    d = np.linspace(0.005, 0.995, 400)
    density = np.exp(log_beta(d, params.alpha[type_index], params.beta[type_index]))
    w, h = 420, 220
    image = np.full((h + 2 * MARGIN, w + 2 * MARGIN, 3), 255, dtype=np.uint8)
    top = max(float(density.max()), 1e-9) * 1.1
    pts = np.stack([MARGIN + d * w, MARGIN + h - density / top * h], axis=1).astype(np.int32)
    cv2.polylines(image, [pts], False, (180, 80, 30), 2, cv2.LINE_AA)
    cv2.rectangle(image, (MARGIN, MARGIN), (MARGIN + w, MARGIN + h), INK, 1)
    for frac in (0.0, 0.25, 0.5, 0.75, 1.0):
        u = int(MARGIN + frac * w)
        cv2.putText(image, f"{frac:g}", (u - 10, MARGIN + h + 18), FONT, 0.4, INK, 1, cv2.LINE_AA)
        v = int(MARGIN + h - frac * h)
        cv2.putText(image, f"{frac * top:.2g}", (8, v + 4), FONT, 0.4, INK, 1, cv2.LINE_AA)
    cv2.putText(image, "human", (MARGIN - 20, MARGIN + h + 38), FONT, 0.45, INK, 1, cv2.LINE_AA)
    cv2.putText(image, "target", (MARGIN + w - 26, MARGIN + h + 38), FONT, 0.45, INK, 1)
    a, b = params.alpha[type_index], params.beta[type_index]
    title = f"{TYPES[type_index].value}: edge preference Beta({a:.2f}, {b:.2f})"
    cv2.putText(image, title, (MARGIN, 32), FONT, 0.5, INK, 1, cv2.LINE_AA)
    return image


def room_cost_map(
    spec: EnvironmentSpec, instances: Instances, params: AffordanceParams, *, px_per_m: float = 80
) -> np.ndarray:
    """The room's drawing with its planning affordance map c(t | E) laid over the floor."""
    image = draw_environment(spec, px_per_m=px_per_m, title=f"{spec.id}: planning affordance map")
    coords, inside = metres_of_pixels(spec, image.shape[:2], px_per_m)
    values = np.zeros(image.shape[:2])
    values[inside] = cost_map(coords[inside], instances, params)
    colours, top = _colourise(values)
    blend = cv2.addWeighted(image, 0.45, colours, 0.55, 0.0)
    image[inside] = blend[inside]
    canvas = np.full((image.shape[0], image.shape[1] + 80, 3), 255, dtype=np.uint8)
    canvas[:, : image.shape[1]] = image
    _colour_bar(canvas, image.shape[1] + 10, 70, image.shape[0] - 30, top, "cost")
    return canvas
