"""Top-down drawings of a room: furniture, people with facing arrows, activity links, paths.

For docs, the dashboard and debugging. Pure opencv; returns or writes PNG.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from planit.world import geometry
from planit.world.spec import EnvironmentSpec, SceneObject
from planit.world.vocabulary import ActivityType, ObjectType, Posture

BGR = tuple[int, int, int]

#: Fill colours by object type (BGR).
OBJECT_COLOURS: dict[ObjectType, BGR] = {
    ObjectType.bed: (190, 160, 120),
    ObjectType.nightstand: (90, 120, 160),
    ObjectType.wardrobe: (70, 100, 140),
    ObjectType.dresser: (80, 110, 150),
    ObjectType.sofa: (150, 110, 90),
    ObjectType.armchair: (160, 120, 100),
    ObjectType.chair: (60, 90, 130),
    ObjectType.tv: (40, 40, 40),
    ObjectType.tv_stand: (100, 100, 100),
    ObjectType.table: (80, 130, 170),
    ObjectType.coffee_table: (100, 150, 190),
    ObjectType.desk: (70, 120, 170),
    ObjectType.laptop: (200, 200, 200),
    ObjectType.lamp: (80, 210, 240),
    ObjectType.bookshelf: (50, 80, 120),
    ObjectType.door: (40, 120, 200),
    ObjectType.window: (230, 200, 120),
    ObjectType.plant: (70, 160, 70),
    ObjectType.rug: (200, 210, 220),
}
ACTIVITY_COLOURS: dict[ActivityType, BGR] = {
    ActivityType.walking: (0, 140, 255),
    ActivityType.watching: (200, 0, 200),
    ActivityType.interacting: (0, 0, 220),
    ActivityType.sitting: (160, 110, 0),
    ActivityType.working: (0, 150, 0),
    ActivityType.reaching: (0, 200, 200),
}
TRAJECTORY_COLOURS: list[BGR] = [
    (180, 80, 30),
    (40, 160, 40),
    (30, 30, 200),
    (160, 40, 160),
    (20, 140, 200),
    (120, 120, 0),
]
FONT = cv2.FONT_HERSHEY_SIMPLEX


#: Blank border around the room and the title band above it, pixels.
MARGIN_PX = 50
HEADER_PX = 40


#: Most pixels of a room's floor box in a drawing: a 25 m x 25 m room at 80 px/m. A larger
#: room is drawn at a smaller scale (:func:`drawing_scale`), so no drawing, and no per-pixel
#: cost laid over one, grows past a few million pixels whatever the room.
MAX_DRAWING_PIXELS = 4_000_000


def drawing_scale(spec: EnvironmentSpec, px_per_m: float) -> float:
    """The scale a drawing of ``spec`` asked at ``px_per_m`` is made at: that, or less where
    the room's floor box would take more than :data:`MAX_DRAWING_PIXELS` pixels."""
    x0, y0, x1, y1 = spec.room.bounds
    area = max((x1 - x0) * (y1 - y0), 1e-9)
    return min(px_per_m, math.sqrt(MAX_DRAWING_PIXELS / area))


class _Canvas:
    def __init__(self, spec: EnvironmentSpec, px_per_m: float, margin_px: int) -> None:
        x0, y0, x1, y1 = spec.room.bounds
        self.x0, self.y1 = x0, y1
        self.scale = drawing_scale(spec, px_per_m)
        self.margin = margin_px
        width = math.ceil((x1 - x0) * self.scale) + 2 * margin_px
        height = math.ceil((y1 - y0) * self.scale) + 2 * margin_px + HEADER_PX
        self.image = np.full((height, width, 3), 255, dtype=np.uint8)

    def px(self, xy: np.ndarray) -> np.ndarray:
        """Metres (..., 2) to integer pixels, y up."""
        xy = np.asarray(xy, dtype=float)
        u = (xy[..., 0] - self.x0) * self.scale + self.margin
        v = (self.y1 - xy[..., 1]) * self.scale + self.margin + HEADER_PX
        return np.stack([u, v], axis=-1).round().astype(np.int32)


def metres_of_pixels(
    spec: EnvironmentSpec, shape: tuple[int, int], px_per_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """For a drawing of ``spec`` (:func:`draw_environment` at ``px_per_m``) of ``shape`` (H, W):
    the floor position of every pixel centre (H, W, 2), and which pixels lie inside the room
    (at the drawing's own scale, :func:`drawing_scale`)."""
    px_per_m = drawing_scale(spec, px_per_m)
    x0, _, _, y1 = spec.room.bounds
    rows, cols = np.mgrid[0 : shape[0], 0 : shape[1]]
    x = x0 + (cols - MARGIN_PX) / px_per_m
    y = y1 - (rows - MARGIN_PX - HEADER_PX) / px_per_m
    coords = np.stack([x, y], axis=-1)
    inside = geometry.points_in_polygon(coords.reshape(-1, 2), spec.room.polygon).reshape(shape)
    return coords, inside


def draw_environment(
    spec: EnvironmentSpec,
    trajectories: Sequence[np.ndarray] = (),
    *,
    px_per_m: float = 110.0,
    title: str | None = None,
) -> np.ndarray:
    """Render ``spec`` from above as a BGR image (H, W, 3) uint8.

    ``trajectories`` are (T, >=2) arrays of waypoints (x, y, …), drawn on top.
    """
    canvas = _Canvas(spec, px_per_m, margin_px=MARGIN_PX)
    img = canvas.image
    cv2.fillPoly(img, [canvas.px(spec.room.polygon)], (245, 245, 240))
    cv2.polylines(img, [canvas.px(spec.room.polygon)], True, (60, 60, 60), 4, cv2.LINE_AA)
    _draw_grid(canvas, spec)

    floor_first = sorted(
        spec.objects, key=lambda o: (o.type is not ObjectType.rug, o.on is not None)
    )
    for obj in floor_first:
        _draw_object(canvas, obj)
    for activity in spec.activities:
        human = spec.humans_by_id[activity.human]
        colour = ACTIVITY_COLOURS[activity.type]
        a, b = canvas.px(human.pose.xy), canvas.px(spec.target_position(activity))
        _dashed_line(img, a, b, colour)
    for i, path in enumerate(trajectories):
        _draw_trajectory(canvas, np.asarray(path), TRAJECTORY_COLOURS[i % len(TRAJECTORY_COLOURS)])
    labelled: dict[str, str] = {}
    for activity in spec.activities:
        labelled.setdefault(activity.human, activity.type.value)
    for human in spec.humans:
        _draw_human(canvas, human.pose.xy, human.pose.theta, human.posture, labelled.get(human.id))
    header = title if title is not None else f"{spec.id}  ({spec.category.replace('_', ' ')})"
    cv2.putText(img, header, (12, 30), FONT, 0.7, (30, 30, 30), 2, cv2.LINE_AA)
    return img


def _draw_grid(canvas: _Canvas, spec: EnvironmentSpec) -> None:
    x0, y0, x1, y1 = spec.room.bounds
    for x in range(math.ceil(x0), math.floor(x1) + 1):
        u = canvas.px(np.array([x, y0]))
        cv2.putText(
            canvas.image,
            f"{x}m",
            (int(u[0]) - 8, int(u[1]) + 22),
            FONT,
            0.4,
            (120, 120, 120),
            1,
            cv2.LINE_AA,
        )
    for y in range(math.ceil(y0), math.floor(y1) + 1):
        v = canvas.px(np.array([x0, y]))
        cv2.putText(
            canvas.image,
            f"{y}m",
            (int(v[0]) - 40, int(v[1]) + 4),
            FONT,
            0.4,
            (120, 120, 120),
            1,
            cv2.LINE_AA,
        )


def _draw_object(canvas: _Canvas, obj: SceneObject) -> None:
    img = canvas.image
    corners = canvas.px(obj.corners())
    colour = OBJECT_COLOURS[obj.type]
    if obj.type in (ObjectType.door, ObjectType.window):
        a, b = _front_edge(obj)
        cv2.line(img, tuple(canvas.px(a)), tuple(canvas.px(b)), colour, 7, cv2.LINE_AA)
        if obj.type is ObjectType.door:
            hinge, tip = canvas.px(a), canvas.px(b)
            radius = int(np.linalg.norm(tip - hinge))
            start = math.degrees(math.atan2(-(tip[1] - hinge[1]), tip[0] - hinge[0]))
            sweep = math.degrees(obj.pose.theta) - start
            cv2.ellipse(
                img,
                tuple(hinge),
                (radius, radius),
                0,
                -start,
                -(start + sweep),
                (150, 150, 150),
                1,
                cv2.LINE_AA,
            )
        _label(canvas, obj.type.value, obj.pose.xy)
        return
    cv2.fillPoly(img, [corners], colour)
    cv2.polylines(img, [corners], True, (40, 40, 40), 1, cv2.LINE_AA)
    a, b = _front_edge(obj)
    cv2.line(img, tuple(canvas.px(a)), tuple(canvas.px(b)), (255, 255, 255), 2, cv2.LINE_AA)
    if obj.type is ObjectType.bed:  # pillows at the head end
        back = -np.array([math.cos(obj.pose.theta), math.sin(obj.pose.theta)])
        side = np.array([-back[1], back[0]])
        for s in (-0.3, 0.3):
            centre = obj.pose.xy + back * (obj.depth / 2 - 0.22) + side * s * obj.width / 1.6
            cv2.ellipse(
                img,
                tuple(canvas.px(centre)),
                (int(0.25 * canvas.scale), int(0.12 * canvas.scale)),
                -math.degrees(obj.pose.theta) + 90,
                0,
                360,
                (250, 250, 250),
                -1,
                cv2.LINE_AA,
            )
    unlabelled = (
        ObjectType.laptop,
        ObjectType.tv,
        ObjectType.chair,
        ObjectType.nightstand,
        ObjectType.tv_stand,
    )
    if obj.type not in unlabelled:
        _label(canvas, obj.type.value.replace("_", " "), obj.pose.xy)
    elif obj.type is ObjectType.tv:
        _label(canvas, "TV", obj.pose.xy + np.array([0, 0.18]))


def _front_edge(obj: SceneObject) -> tuple[np.ndarray, np.ndarray]:
    facing = np.array([math.cos(obj.pose.theta), math.sin(obj.pose.theta)])
    side = np.array([-facing[1], facing[0]])
    mid = obj.pose.xy + facing * obj.depth / 2
    return mid - side * obj.width / 2, mid + side * obj.width / 2


def _label(canvas: _Canvas, text: str, xy: np.ndarray) -> None:
    (w, h), _ = cv2.getTextSize(text, FONT, 0.42, 1)
    u, v = canvas.px(xy)
    cv2.putText(
        canvas.image,
        text,
        (int(u - w / 2), int(v + h / 2)),
        FONT,
        0.42,
        (20, 20, 20),
        1,
        cv2.LINE_AA,
    )


def _draw_human(
    canvas: _Canvas, xy: np.ndarray, theta: float, posture: Posture, activity: str | None
) -> None:
    img = canvas.image
    centre = canvas.px(xy)
    radius = int(0.2 * canvas.scale)
    fill = {
        Posture.sitting: (60, 60, 200),
        Posture.standing: (40, 40, 230),
        Posture.walking: (30, 120, 240),
    }[posture]
    tip = canvas.px(xy + 0.45 * np.array([math.cos(theta), math.sin(theta)]))
    cv2.arrowedLine(img, tuple(centre), tuple(tip), (20, 20, 20), 3, cv2.LINE_AA, tipLength=0.35)
    cv2.circle(img, tuple(centre), radius, fill, -1, cv2.LINE_AA)
    cv2.circle(img, tuple(centre), radius, (255, 255, 255), 2, cv2.LINE_AA)
    if activity:
        cv2.putText(
            img,
            activity,
            (int(centre[0]) + radius + 2, int(centre[1]) - radius),
            FONT,
            0.45,
            ACTIVITY_COLOURS[ActivityType(activity)],
            2,
            cv2.LINE_AA,
        )


def _dashed_line(img: np.ndarray, a: np.ndarray, b: np.ndarray, colour: BGR) -> None:
    length = float(np.linalg.norm(b - a))
    n = max(1, int(length / 12))
    for i in range(0, n, 2):
        p = a + (b - a) * (i / n)
        q = a + (b - a) * (min(i + 1, n) / n)
        cv2.line(img, tuple(p.astype(int)), tuple(q.astype(int)), colour, 2, cv2.LINE_AA)


def _draw_trajectory(canvas: _Canvas, path: np.ndarray, colour: BGR) -> None:
    pts = canvas.px(path[:, :2])
    cv2.polylines(canvas.image, [pts], False, colour, 2, cv2.LINE_AA)
    cv2.circle(canvas.image, tuple(pts[0]), 6, colour, -1, cv2.LINE_AA)
    if len(pts) > 3:
        cv2.arrowedLine(
            canvas.image, tuple(pts[-4]), tuple(pts[-1]), colour, 2, cv2.LINE_AA, tipLength=1.0
        )


def encode_png(image: np.ndarray) -> bytes:
    """``image`` (H, W, 3) BGR uint8 as the bytes of a PNG file."""
    ok, data = cv2.imencode(".png", image)
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return bytes(data.tobytes())


def write_png(image: np.ndarray, path: Path) -> None:
    """Write ``image`` atomically (temporary file, then rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    data = encode_png(image)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(data)
    tmp.replace(path)
