"""A pybullet scene built from an environment spec: room, furniture, people and the PR2.

The scene is visual only (no collision shapes, no physics steps). ``set_time``
moves the robot to where its trajectory is at that time and walks the walkers
along their route; ``render`` draws one frame.
"""

from __future__ import annotations

import importlib.util
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pybullet

from planit.render.camera import Camera
from planit.render.furniture import SEAT_HEIGHTS, object_parts
from planit.render.humans import Look, placed_mannequin
from planit.render.pr2 import pr2_urdf_path
from planit.render.shapes import Part, box, place
from planit.world.geometry import FloatArray
from planit.world.spec import EnvironmentSpec, Human
from planit.world.vocabulary import ActivityType, ObjectType, Posture

log = logging.getLogger("planit.render")

WALL_HEIGHT_M = 0.35
WALL_THICKNESS_M = 0.08
WALL_COLOUR = (0.82, 0.8, 0.76, 1.0)
FLOOR_COLOUR = (0.78, 0.68, 0.55, 1.0)
GROUND_COLOUR = (0.93, 0.93, 0.95, 1.0)
#: How fast walkers walk towards their door, m/s, and how far from it they stop.
WALKER_SPEED_MPS = 0.35
WALKER_STOP_M = 0.75
STRIDE_M = 1.1


@dataclass
class _Walker:
    human: Human
    activity: ActivityType | None
    look: Look
    direction: FloatArray
    route_m: float
    bodies: list[int] = field(default_factory=list)


class Renderer:
    """Which pybullet renderer draws the frames: TinyRenderer (CPU) or EGL (GPU)."""

    def __init__(self, client: int, *, prefer_egl: bool | None = None) -> None:
        self.client = client
        self.name = "tiny"
        self.flag = pybullet.ER_TINY_RENDERER
        want = egl_wanted() if prefer_egl is None else prefer_egl
        if want:
            self._try_egl()

    def _try_egl(self) -> None:
        try:
            egl = importlib.util.find_spec("eglRenderer")
            plugin = -1
            if egl is not None and egl.origin:
                plugin = pybullet.loadPlugin(
                    egl.origin, "_eglRendererPlugin", physicsClientId=self.client
                )
            if plugin < 0:
                plugin = pybullet.loadPlugin("eglRendererPlugin", physicsClientId=self.client)
        except pybullet.error as exc:
            log.info("EGL renderer unavailable (%s); using TinyRenderer", exc)
            return
        if plugin < 0:
            log.info("EGL renderer plugin did not load; using TinyRenderer")
            return
        self.name = "egl"
        self.flag = pybullet.ER_BULLET_HARDWARE_OPENGL
        log.info("rendering with pybullet's EGL plugin")


def egl_wanted(choice: str = "auto") -> bool:
    """Whether to try EGL: always for "egl", never for "tiny", where a GPU is visible for "auto"."""
    if choice == "tiny":
        return False
    if choice == "egl":
        return True
    return Path("/dev/nvidia0").exists() or Path("/dev/dri/renderD128").exists()


class Scene:
    """One room in its own pybullet client."""

    def __init__(
        self,
        spec: EnvironmentSpec,
        *,
        include_robot: bool = True,
        robot_urdf: Path | None = None,
        prefer_egl: bool | None = None,
    ) -> None:
        self.spec = spec
        self.client = pybullet.connect(pybullet.DIRECT)
        self.renderer = Renderer(self.client, prefer_egl=prefer_egl)
        self._shape_cache: dict[tuple[object, ...], int] = {}
        self.walkers: list[_Walker] = []
        self.people_bodies: list[int] = []
        self._build_room()
        self._build_people()
        self.robot: int | None = None
        if include_robot:
            urdf = robot_urdf or pr2_urdf_path()
            self.robot = pybullet.loadURDF(
                str(urdf), useFixedBase=True, physicsClientId=self.client
            )

    # -- building ---------------------------------------------------------------

    def _shape(self, part: Part) -> int:
        key = (part.kind, part.size, part.rgba)
        if key not in self._shape_cache:
            if part.kind == "box":
                shape = pybullet.createVisualShape(
                    pybullet.GEOM_BOX,
                    halfExtents=list(part.size),
                    rgbaColor=list(part.rgba),
                    physicsClientId=self.client,
                )
            elif part.kind == "sphere":
                shape = pybullet.createVisualShape(
                    pybullet.GEOM_SPHERE,
                    radius=part.size[0],
                    rgbaColor=list(part.rgba),
                    physicsClientId=self.client,
                )
            else:
                shape = pybullet.createVisualShape(
                    pybullet.GEOM_CYLINDER,
                    radius=part.size[0],
                    length=part.size[1],
                    rgbaColor=list(part.rgba),
                    physicsClientId=self.client,
                )
            self._shape_cache[key] = shape
        return self._shape_cache[key]

    def _add(self, part: Part) -> int:
        return int(
            pybullet.createMultiBody(
                baseMass=0,
                baseVisualShapeIndex=self._shape(part),
                basePosition=list(part.position),
                baseOrientation=list(part.orientation),
                physicsClientId=self.client,
            )
        )

    def _build_room(self) -> None:
        x0, y0, x1, y1 = self.spec.room.bounds
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        self._add(box(cx, cy, -0.06, x1 - x0 + 6, y1 - y0 + 6, 0.1, GROUND_COLOUR))
        self._add(box(cx, cy, -0.005, x1 - x0, y1 - y0, 0.01, FLOOR_COLOUR))
        for part in self._wall_parts():
            self._add(part)
        for obj in self.spec.objects:
            for part in object_parts(obj, self.spec):
                self._add(part)

    def _wall_parts(self) -> list[Part]:
        polygon = self.spec.room.polygon
        doors = [o for o in self.spec.objects if o.type is ObjectType.door]
        parts: list[Part] = []
        for a, b in zip(polygon, np.roll(polygon, -1, axis=0), strict=True):
            length = float(np.linalg.norm(b - a))
            along = (b - a) / length
            gaps: list[tuple[float, float]] = []
            for door in doors:
                u = float(np.dot(door.pose.xy - a, along))
                rel = door.pose.xy - a
                off = abs(float(along[0] * rel[1] - along[1] * rel[0]))
                if off < 0.1 and 0 <= u <= length:
                    gaps.append((u - door.width / 2 - 0.04, u + door.width / 2 + 0.04))
            start = -WALL_THICKNESS_M / 2
            pieces = []
            for g0, g1 in sorted(gaps):
                pieces.append((start, g0))
                start = g1
            pieces.append((start, length + WALL_THICKNESS_M / 2))
            outward = np.array([along[1], -along[0]]) * WALL_THICKNESS_M / 2
            yaw = math.atan2(along[1], along[0])
            for s0, s1 in pieces:
                if s1 - s0 < 0.02:
                    continue
                mid = a + along * (s0 + s1) / 2 + outward
                local = box(
                    0, 0, WALL_HEIGHT_M / 2, s1 - s0, WALL_THICKNESS_M, WALL_HEIGHT_M, WALL_COLOUR
                )
                parts.append(place(local, float(mid[0]), float(mid[1]), yaw))
        return parts

    def _build_people(self) -> None:
        activity_of = {a.human: a for a in self.spec.activities}
        for index, human in enumerate(self.spec.humans):
            activity = activity_of.get(human.id)
            kind = activity.type if activity else None
            look = Look.for_index(index)
            seat_height = 0.5
            if human.seat:
                seat_height = SEAT_HEIGHTS.get(self.spec.objects_by_id[human.seat].type, 0.5)
            if human.posture is Posture.walking and activity is not None:
                target = self.spec.target_position(activity)
                to_target = target - human.pose.xy
                distance = float(np.linalg.norm(to_target))
                walker = _Walker(
                    human,
                    kind,
                    look,
                    to_target / max(distance, 1e-9),
                    max(0.0, distance - WALKER_STOP_M),
                )
                walker.bodies = [self._add(p) for p in self._walker_parts(walker, 0.0)]
                self.walkers.append(walker)
                self.people_bodies.extend(walker.bodies)
                continue
            for part in placed_mannequin(
                human.pose.x,
                human.pose.y,
                human.pose.theta,
                human.posture,
                kind,
                look,
                seat_height=seat_height,
            ):
                self.people_bodies.append(self._add(part))

    def _walker_parts(self, walker: _Walker, t: float) -> list[Part]:
        s = min(WALKER_SPEED_MPS * t, walker.route_m)
        xy = walker.human.pose.xy + walker.direction * s
        moving = s < walker.route_m
        phase = 2 * math.pi * s / STRIDE_M if moving else None
        return placed_mannequin(
            float(xy[0]),
            float(xy[1]),
            walker.human.pose.theta,
            Posture.standing,
            walker.activity,
            walker.look,
            gait_phase=phase,
        )

    # -- animating and drawing ---------------------------------------------------

    def set_time(self, t: float, waypoints: FloatArray | None) -> None:
        """Put the robot where ``waypoints`` (T, 4) has it at ``t`` seconds; move walkers."""
        if self.robot is not None and waypoints is not None:
            x, y, theta = pose_at(waypoints, t)
            pybullet.resetBasePositionAndOrientation(
                self.robot,
                [x, y, 0.0],
                [0.0, 0.0, math.sin(theta / 2), math.cos(theta / 2)],
                physicsClientId=self.client,
            )
        for walker in self.walkers:
            for body, part in zip(walker.bodies, self._walker_parts(walker, t), strict=True):
                pybullet.resetBasePositionAndOrientation(
                    body, list(part.position), list(part.orientation), physicsClientId=self.client
                )

    def render(self, camera: Camera) -> np.ndarray:
        """One frame as a BGR image (H, W, 3) uint8."""
        return capture(self.client, self.renderer, camera)

    def visible_share(self, camera: Camera, bodies: list[int]) -> float:
        """Share of the image (segmentation render) in which ``bodies`` are seen."""
        if not bodies:
            return 0.0
        view, projection = camera.gl_matrices()
        _, _, _, _, mask = pybullet.getCameraImage(
            camera.width,
            camera.height,
            view,
            projection,
            renderer=self.renderer.flag,
            physicsClientId=self.client,
        )
        seen = np.isin(np.asarray(mask).reshape(-1), bodies).sum()
        return float(seen) / (camera.width * camera.height)

    def close(self) -> None:
        if pybullet.isConnected(self.client):
            pybullet.disconnect(self.client)

    def __enter__(self) -> Scene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def pose_at(waypoints: FloatArray, t: float) -> tuple[float, float, float]:
    """(x, y, theta) of a (T, 4) trajectory at time ``t`` (held at the ends)."""
    times = waypoints[:, 3]
    x = float(np.interp(t, times, waypoints[:, 0]))
    y = float(np.interp(t, times, waypoints[:, 1]))
    theta = float(np.interp(t, times, np.unwrap(waypoints[:, 2])))
    return x, y, theta


def capture(client: int, renderer: Renderer, camera: Camera) -> np.ndarray:
    """One frame of ``client``'s scene through ``camera``, as a BGR image (H, W, 3) uint8."""
    view, projection = camera.gl_matrices()
    _, _, rgba, _, _ = pybullet.getCameraImage(
        camera.width,
        camera.height,
        view,
        projection,
        renderer=renderer.flag,
        lightDirection=[-0.4, -0.6, 1.0],
        shadow=0,
        flags=pybullet.ER_NO_SEGMENTATION_MASK,
        physicsClientId=client,
    )
    image = np.asarray(rgba, dtype=np.uint8).reshape(camera.height, camera.width, 4)
    return np.ascontiguousarray(image[..., 2::-1])
