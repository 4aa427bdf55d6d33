"""Heat clouds: a scene's waypoint cost over its 3-D workspace for one fixed held-object axis.

- :func:`cost_grid`: c(t | E) on the workspace grid, (nx, ny, nz), with the
  reachable cells marked;
- :func:`slices_image`: horizontal slices at a few heights, side by side,
  top views with the surface, objects, people (head circles), the robot and
  the held axis drawn; one colour scale for all slices, unreachable cells
  greyed;
- :func:`cloud_image`: the cells whose cost is above a quantile as a point
  cloud, projected by a pinhole camera behind and above the robot, far points
  drawn first, coloured by cost.

BGR uint8 images, opencv only (as :mod:`planit.affordance.heatmaps`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from planit.affordance.densities import FloatArray
from planit.manipulation.model import cost, instances_of
from planit.manipulation.params import PairParams
from planit.manipulation.spec import ManipulationScene
from planit.manipulation.trajectories import reachable_mask, shoulder_reach

FONT = cv2.FONT_HERSHEY_SIMPLEX
INK = (40, 40, 40)
COLOURMAP = cv2.COLORMAP_INFERNO
#: Cell side of the heat cloud's grid, metres.
CLOUD_CELL_M = 0.04
PX_PER_M = 260
MARGIN = 34
#: The camera: this far behind the robot (m), this high, looking at the workspace centre.
CAMERA_BACK_M = 1.6
CAMERA_HEIGHT_M = 2.3
FOCAL_PX = 700
CLOUD_SIZE = (640, 520)


@dataclass(frozen=True)
class CostGrid:
    """c on the workspace grid: cell centres along each axis and the values (nx, ny, nz)."""

    ticks: tuple[FloatArray, FloatArray, FloatArray]
    values: FloatArray
    reachable: np.ndarray

    def points(self) -> FloatArray:
        """Every cell centre, (nx * ny * nz, 3), in the values' C order."""
        return np.stack(np.meshgrid(*self.ticks, indexing="ij"), axis=-1).reshape(-1, 3)


def cost_grid(
    scene: ManipulationScene,
    params: PairParams,
    axis: Sequence[float],
    cell_m: float = CLOUD_CELL_M,
) -> CostGrid:
    """c(t | E) over the workspace with the held axis fixed to ``axis`` (3,) (normalised)."""
    lo, hi = (np.asarray(c, dtype=float) for c in scene.workspace)
    ticks = tuple(np.arange(a + cell_m / 2, b, cell_m) for a, b in zip(lo, hi, strict=True))
    shape = tuple(len(t) for t in ticks)
    points = np.stack(np.meshgrid(*ticks, indexing="ij"), axis=-1).reshape(-1, 3)
    a = np.asarray(axis, dtype=float)
    axes = np.broadcast_to(a / np.linalg.norm(a), points.shape)
    values = cost(points, np.ascontiguousarray(axes), instances_of(scene), params)
    reach = reachable_mask(points, shoulder_reach(scene.robot))
    return CostGrid(ticks, values.reshape(shape), reach.reshape(shape))  # type: ignore[arg-type]


def _colours(values: FloatArray, top: float) -> np.ndarray:
    grey = np.clip(np.nan_to_num(values / top if top > 0 else values * 0) * 255, 0, 255)
    return cv2.applyColorMap(grey.astype(np.uint8).reshape(-1, 1), COLOURMAP).reshape(-1, 3)


def _slice(
    scene: ManipulationScene, grid: CostGrid, k: int, top: float, axis: FloatArray
) -> np.ndarray:
    _xs, _ys, zs = grid.ticks
    lo, hi = scene.workspace
    w = int((hi[0] - lo[0]) * PX_PER_M)
    h = int((hi[1] - lo[1]) * PX_PER_M)
    values = grid.values[:, :, k].T[::-1]  # rows from +y down, columns along +x
    reach = grid.reachable[:, :, k].T[::-1]
    colours = _colours(values.ravel(), top).reshape(*values.shape, 3)
    colours[~reach] = (colours[~reach] * 0.35 + 150).astype(np.uint8)
    panel = cv2.resize(colours, (w, h), interpolation=cv2.INTER_NEAREST)

    def px(x: float, y: float) -> tuple[int, int]:
        return int((x - lo[0]) * PX_PER_M), int((hi[1] - y) * PX_PER_M)

    s = scene.surface
    cx, cy = s.center
    cv2.rectangle(
        panel,
        px(cx - s.size[0] / 2, cy + s.size[1] / 2),
        px(cx + s.size[0] / 2, cy - s.size[1] / 2),
        (255, 255, 255),
        1,
    )
    for o in scene.objects:
        x, y, _ = o.position
        cv2.rectangle(
            panel,
            px(x - o.size[0] / 2, y + o.size[1] / 2),
            px(x + o.size[0] / 2, y - o.size[1] / 2),
            (120, 220, 120),
            1,
        )
    z = float(zs[k])
    for person in scene.people:
        head = person.head
        cv2.circle(panel, px(head[0], head[1]), int(0.1 * PX_PER_M), (255, 255, 0), 2, cv2.LINE_AA)
    r = scene.robot
    cv2.drawMarker(panel, px(r.x, r.y), (255, 255, 255), cv2.MARKER_TRIANGLE_UP, 12, 2)
    centre = (w // 2, h // 2)
    tip = (int(centre[0] + axis[0] * 40), int(centre[1] - axis[1] * 40))
    cv2.arrowedLine(panel, centre, tip, (80, 255, 80), 2, cv2.LINE_AA, tipLength=0.3)
    out = np.full((h + MARGIN, w + 8, 3), 255, dtype=np.uint8)
    out[MARGIN:, 4 : 4 + w] = panel
    cv2.putText(out, f"z = {z:.2f} m", (6, 22), FONT, 0.5, INK, 1, cv2.LINE_AA)
    return out


def slices_image(
    scene: ManipulationScene,
    grid: CostGrid,
    axis: Sequence[float],
    heights: Sequence[float],
    *,
    top: float | None = None,
    title: str = "",
) -> np.ndarray:
    """Horizontal slices of ``grid`` nearest to ``heights`` (m), side by side, one colour scale
    (``top``, by default the largest value over the slices); the axis drawn as an arrow."""
    zs = grid.ticks[2]
    ks = [int(np.argmin(np.abs(zs - z))) for z in heights]
    top = float(max(grid.values[:, :, k].max() for k in ks)) if top is None else top
    a = np.asarray(axis, dtype=float)
    panels = [_slice(scene, grid, k, top, a / max(np.linalg.norm(a[:2]), 1e-9)) for k in ks]
    row = np.concatenate(panels, axis=1)
    out = np.full((row.shape[0] + 30, row.shape[1] + 70, 3), 255, dtype=np.uint8)
    out[30:, : row.shape[1]] = row
    cv2.putText(out, title, (6, 20), FONT, 0.55, INK, 1, cv2.LINE_AA)
    _colour_bar(out, row.shape[1] + 10, 30 + MARGIN, out.shape[0] - 8, top)
    return out


def _colour_bar(image: np.ndarray, x: int, y0: int, y1: int, top: float) -> None:
    ramp = np.linspace(255, 0, y1 - y0).astype(np.uint8)[:, None].repeat(14, axis=1)
    image[y0:y1, x : x + 14] = cv2.applyColorMap(ramp, COLOURMAP)
    cv2.rectangle(image, (x, y0), (x + 14, y1), INK, 1)
    for frac in (0.0, 0.5, 1.0):
        yy = int(y1 - frac * (y1 - y0))
        cv2.putText(image, f"{frac * top:.2g}", (x + 17, yy + 4), FONT, 0.36, INK, 1, cv2.LINE_AA)


def _camera(scene: ManipulationScene) -> tuple[FloatArray, FloatArray]:
    """Camera centre (3,) and world-to-camera rotation (3, 3): x right, y down, z forward."""
    lo, hi = (np.asarray(c, dtype=float) for c in scene.workspace)
    look = (lo + hi) / 2
    r = scene.robot
    heading = np.array([np.cos(r.theta), np.sin(r.theta), 0.0])
    eye = np.array([r.x, r.y, 0.0]) - CAMERA_BACK_M * heading + np.array([0, 0, CAMERA_HEIGHT_M])
    forward = (look - eye) / np.linalg.norm(look - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    return eye, np.stack([right, down, forward])


def project(scene: ManipulationScene, points: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Pixel coordinates (N, 2) and depths (N,) of world ``points`` (N, 3) in the cloud's view."""
    eye, rot = _camera(scene)
    cam = (np.asarray(points, dtype=float) - eye) @ rot.T
    depth = cam[:, 2]
    w, h = CLOUD_SIZE
    uv = FOCAL_PX * cam[:, :2] / np.maximum(depth, 1e-6)[:, None] + np.array([w / 2, h / 2])
    return uv, depth


def cloud_image(
    scene: ManipulationScene, grid: CostGrid, *, quantile: float = 0.9, title: str = ""
) -> np.ndarray:
    """The reachable cells whose cost is above its ``quantile`` as a perspective point cloud."""
    w, h = CLOUD_SIZE
    image = np.full((h, w, 3), 255, dtype=np.uint8)
    s = scene.surface
    cx, cy = s.center
    hx, hy = s.size[0] / 2, s.size[1] / 2
    corners = np.array(
        [[cx - hx, cy - hy], [cx + hx, cy - hy], [cx + hx, cy + hy], [cx - hx, cy + hy]]
    )
    uv, _ = project(scene, np.column_stack([corners, np.full(4, s.height)]))
    cv2.polylines(image, [uv.astype(np.int32)], True, (150, 150, 150), 2, cv2.LINE_AA)
    values = grid.values.ravel()
    keep = grid.reachable.ravel() & (
        values >= np.quantile(values[grid.reachable.ravel()], quantile)
    )
    points, v = grid.points()[keep], values[keep]
    uv, depth = project(scene, points)
    top = float(v.max()) if len(v) else 0.0
    colours = _colours(v, top)
    for i in np.argsort(-depth):
        radius = max(2, int(FOCAL_PX * CLOUD_CELL_M * 0.45 / depth[i]))
        colour = tuple(int(c) for c in colours[i])
        cv2.circle(image, (int(uv[i, 0]), int(uv[i, 1])), radius, colour, -1, cv2.LINE_AA)
    for person in scene.people:
        for point, size in ((person.head, 0.1), (person.body, 0.16)):
            at, d = project(scene, point[None])
            centre = (int(at[0, 0]), int(at[0, 1]))
            radius = max(3, int(FOCAL_PX * size / d[0]))
            cv2.circle(image, centre, radius, (200, 160, 40), 2, cv2.LINE_AA)
    cv2.putText(image, title, (8, 22), FONT, 0.55, INK, 1, cv2.LINE_AA)
    return image
