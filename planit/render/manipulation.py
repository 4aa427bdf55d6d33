"""Render a manipulation scene: the PR2 carrying the held object along its path.

The table or counter and the objects on it (coloured boxes and cylinders; a
laptop and a plant keep their furniture shapes), the people (the navigation
mannequins; a seated person on a chair), and the PR2 of
:mod:`planit.render.pr2_arm` at its pose, its right arm moved by
:func:`planit.manipulation.reach.solve_poses` so that the held object (a knife:
handle and blade; a glass: a cylinder with its water showing at the open top)
sits in the gripper along the path. One fixed camera frames the workspace from
the robot's right front, where the right arm is nearest. The time mapping,
writer and poster are the navigation videos' (:mod:`planit.render.video`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pybullet

from planit.manipulation.reach import ArmPath, grip_axis, kind_words, solve_poses
from planit.manipulation.spec import HeldObject, HeldPath, ManipulationScene, Posture
from planit.render.camera import Camera
from planit.render.furniture import BUILDERS, DARK_WOOD, WOOD
from planit.render.humans import Look, placed_mannequin
from planit.render.pr2_arm import JOINT_NAMES, REST_ANGLES, TOOL_LINK, pr2_arm_urdf_path
from planit.render.scene import FLOOR_COLOUR, GROUND_COLOUR, Renderer, capture, egl_wanted
from planit.render.shapes import RGBA, Part, box, place, yaw_quaternion
from planit.render.video import (
    VideoInfo,
    VideoSettings,
    draw_overlay,
    frame_count,
    frame_time,
    open_writer,
    temporary_path,
    video_info,
    write_poster,
)
from planit.world.vocabulary import ObjectType
from planit.world.vocabulary import Posture as WorldPosture

FloatArray = np.ndarray

#: Chair seat height: a seated mannequin's head is 0.8 m above its seat, and the spec
#: puts a seated head at 1.20 m.
SEAT_HEIGHT_M = 0.40
#: Colours of objects by their first attribute (alphabetically), so kinds read alike.
ATTRIBUTE_COLOURS: dict[str, RGBA] = {
    "electronic": (0.15, 0.15, 0.18, 1.0),
    "fragile": (0.95, 0.75, 0.8, 1.0),
    "hot": (0.85, 0.3, 0.15, 1.0),
    "liquid": (0.3, 0.55, 0.9, 1.0),
    "sharp": (0.7, 0.72, 0.76, 1.0),
    "soft": (0.95, 0.85, 0.45, 1.0),
}
ROUND_KINDS = frozenset({"glass", "cup", "mug", "vase", "bottle", "pot", "bowl"})
BLADE: RGBA = (0.86, 0.88, 0.92, 1.0)
HANDLE: RGBA = (0.25, 0.14, 0.08, 1.0)
GLASS: RGBA = (0.72, 0.86, 0.96, 1.0)
WATER: RGBA = (0.2, 0.45, 0.85, 1.0)
#: Knife handle length, m; the gripper holds its middle, the blade is the rest.
HANDLE_M = 0.1
GLASS_RADIUS_M = 0.035
#: Camera: elevation, azimuth from the robot's heading (the right side is -90), fill.
ELEVATION_DEG = 38.0
AZIMUTH_FROM_HEADING_DEG = -70.0
FILL = 0.92


def held_parts(held: HeldObject) -> list[Part]:
    """The held object's parts in the gripper's tool frame (x out of the fingers)."""
    if grip_axis(held) == 2:  # a glass: standing along the gripper's z, centred between fingers
        h = held.length
        return [
            Part("cylinder", (GLASS_RADIUS_M, h), GLASS, (0.0, 0.0, 0.0)),
            Part("cylinder", (GLASS_RADIUS_M * 0.85, 0.01), WATER, (0.0, 0.0, h / 2 - 0.015)),
        ]
    blade = max(held.length - HANDLE_M / 2, 0.02)
    return [
        box(0.0, 0.0, 0.0, HANDLE_M, 0.03, 0.025, HANDLE),
        # Flat side up when the gripper is level, so it shows from above.
        box(HANDLE_M / 2 + blade / 2, 0.0, 0.0, blade, 0.03, 0.005, BLADE),
    ]


def _object_parts(kind: str, attributes: list[str], size: tuple[float, float, float]) -> list[Part]:
    """One object in its own frame (centre of its base at the origin)."""
    sx, sy, sz = size
    if kind == "laptop":
        return BUILDERS[ObjectType.laptop](sx, sy, sz)
    if kind == "plant":
        return BUILDERS[ObjectType.plant](sx, sy, sz)
    colour = ATTRIBUTE_COLOURS.get(attributes[0], (0.6, 0.6, 0.6, 1.0))
    if kind_words(kind) & ROUND_KINDS:
        return [Part("cylinder", (min(sx, sy) / 2, sz), colour, (0.0, 0.0, sz / 2))]
    return [box(0.0, 0.0, sz / 2, sx, sy, sz, colour)]


def _chair(seat: float) -> list[Part]:
    """A chair under a seated mannequin (its pelvis at the origin, facing +x)."""
    legs = [
        Part("cylinder", (0.02, seat - 0.04), DARK_WOOD, (x, y, (seat - 0.04) / 2))
        for x in (-0.18, 0.22)
        for y in (-0.19, 0.19)
    ]
    return [
        box(0.02, 0.0, seat - 0.02, 0.46, 0.44, 0.04, WOOD),
        *legs,
        box(-0.2, 0.0, seat + 0.22, 0.04, 0.44, 0.44, WOOD),
    ]


class ManipulationStage:
    """One manipulation scene in its own pybullet client (visual only, no physics)."""

    def __init__(
        self,
        scene: ManipulationScene,
        *,
        include_held: bool = True,
        prefer_egl: bool | None = None,
    ) -> None:
        self.scene = scene
        self.client = pybullet.connect(pybullet.DIRECT)
        self.renderer = Renderer(self.client, prefer_egl=prefer_egl)
        self._shapes: dict[tuple[object, ...], int] = {}
        self._build_static()
        robot = scene.robot
        self.robot = pybullet.loadURDF(
            str(pr2_arm_urdf_path()),
            [robot.x, robot.y, 0.0],
            list(yaw_quaternion(robot.theta)),
            useFixedBase=True,
            physicsClientId=self.client,
        )
        by_name, self.tool = {}, -1
        for i in range(pybullet.getNumJoints(self.robot, physicsClientId=self.client)):
            info = pybullet.getJointInfo(self.robot, i, physicsClientId=self.client)
            by_name[info[1].decode()] = i
            if info[12].decode() == TOOL_LINK:
                self.tool = i
        self.joints = [by_name[name] for name in JOINT_NAMES]
        self.held = held_parts(scene.held) if include_held else []
        self.held_bodies = [self._add(part) for part in self.held]
        self.set_arm(REST_ANGLES)

    def _add(self, part: Part) -> int:
        key = (part.kind, part.size, part.rgba)
        if key not in self._shapes:
            c = self.client
            if part.kind == "box":
                shape = pybullet.createVisualShape(
                    pybullet.GEOM_BOX,
                    halfExtents=list(part.size),
                    rgbaColor=list(part.rgba),
                    physicsClientId=c,
                )
            elif part.kind == "sphere":
                shape = pybullet.createVisualShape(
                    pybullet.GEOM_SPHERE,
                    radius=part.size[0],
                    rgbaColor=list(part.rgba),
                    physicsClientId=c,
                )
            else:
                shape = pybullet.createVisualShape(
                    pybullet.GEOM_CYLINDER,
                    radius=part.size[0],
                    length=part.size[1],
                    rgbaColor=list(part.rgba),
                    physicsClientId=c,
                )
            self._shapes[key] = shape
        return int(
            pybullet.createMultiBody(
                baseMass=0,
                baseVisualShapeIndex=self._shapes[key],
                basePosition=list(part.position),
                baseOrientation=list(part.orientation),
                physicsClientId=self.client,
            )
        )

    def _build_static(self) -> None:
        s = self.scene
        (cx, cy), (sx, sy) = s.surface.center, s.surface.size
        self._add(box(cx, cy, -0.06, 8.0, 8.0, 0.1, GROUND_COLOUR))
        self._add(box(cx, cy, -0.005, 5.0, 5.0, 0.01, FLOOR_COLOUR))
        builder = BUILDERS[ObjectType.table if s.surface.kind == "table" else ObjectType.dresser]
        for part in builder(sx, sy, s.surface.height):
            self._add(place(part, cx, cy, 0.0))
        for obj in s.objects:
            x, y, z = obj.position
            for part in _object_parts(obj.kind, sorted(obj.attributes), obj.size):
                self._add(place(part, x, y, 0.0, z))
        for index, person in enumerate(s.people):
            x, y = person.position
            seated = person.posture is Posture.seated
            posture = WorldPosture.sitting if seated else WorldPosture.standing
            parts = placed_mannequin(
                x, y, person.yaw, posture, None, Look.for_index(index), seat_height=SEAT_HEIGHT_M
            )
            if seated:
                parts += [place(p, x, y, person.yaw) for p in _chair(SEAT_HEIGHT_M)]
            for part in parts:
                self._add(part)

    def set_arm(self, angles: FloatArray) -> None:
        """Put the right arm at ``angles`` (7,) and the held object in its gripper."""
        for joint, angle in zip(self.joints, angles, strict=True):
            pybullet.resetJointState(self.robot, joint, float(angle), physicsClientId=self.client)
        if not self.held_bodies:
            return
        state = pybullet.getLinkState(
            self.robot, self.tool, computeForwardKinematics=True, physicsClientId=self.client
        )
        for body, part in zip(self.held_bodies, self.held, strict=True):
            position, orientation = pybullet.multiplyTransforms(
                state[4], state[5], part.position, part.orientation
            )
            pybullet.resetBasePositionAndOrientation(
                body, position, orientation, physicsClientId=self.client
            )

    def render(self, camera: Camera) -> np.ndarray:
        """One frame as a BGR image (H, W, 3) uint8."""
        return capture(self.client, self.renderer, camera)

    def close(self) -> None:
        if pybullet.isConnected(self.client):
            pybullet.disconnect(self.client)

    def __enter__(self) -> ManipulationStage:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def framed_points(scene: ManipulationScene) -> FloatArray:
    """Points (N, 3) the camera keeps in frame: workspace, surface, people, robot."""
    (lo, hi), s = scene.workspace, scene.surface
    points = [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    (cx, cy), (sx, sy) = s.center, s.size
    points += [[cx + a * sx / 2, cy + b * sy / 2, s.height] for a in (-1, 1) for b in (-1, 1)]
    for person in scene.people:
        x, y = person.position
        points += [[x, y, float(person.head[2]) + 0.15], [x, y, 0.3]]
    r = scene.robot
    points += [[r.x, r.y, 1.35], [r.x, r.y, 0.3]]
    return np.array(points, dtype=float)


def workspace_camera(scene: ManipulationScene, width: int, height: int) -> Camera:
    """Look at the workspace from the robot's right front, as close as keeps
    :func:`framed_points` inside the frame."""
    (lo, hi) = scene.workspace
    centre = (np.array(lo) + np.array(hi)) / 2
    azimuth = scene.robot.theta + math.radians(AZIMUTH_FROM_HEADING_DEG)
    elevation = math.radians(ELEVATION_DEG)
    direction = np.array(
        [
            math.cos(elevation) * math.cos(azimuth),
            math.cos(elevation) * math.sin(azimuth),
            math.sin(elevation),
        ]
    )
    points = framed_points(scene)
    margin = np.array([width, height]) * (1 - FILL) / 2
    distance = 1.0
    while True:
        eye = centre + direction * distance
        camera = Camera(tuple(eye.tolist()), tuple(centre.tolist()), width, height)
        uv = camera.project(points)
        inside = (uv >= margin).all() and (uv <= np.array([width, height]) - margin).all()
        if inside or distance >= 15.0:
            return camera
        distance += 0.05


def resample(path: HeldPath, times: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The path's positions (N, 3) and unit axes (N, 3) at ``times`` (N,), linearly
    (axes normalised after interpolating, so they turn the short way)."""
    positions, axes, t = path.arrays()
    p = np.column_stack([np.interp(times, t, positions[:, k]) for k in range(3)])
    a = np.column_stack([np.interp(times, t, axes[:, k]) for k in range(3)])
    return p, a / np.linalg.norm(a, axis=1, keepdims=True)


def frame_times(duration: float, fps: float) -> FloatArray:
    """The path time of each frame (the video time mapping), the last at the end."""
    n = frame_count(duration, fps)
    return np.array([min(frame_time(i, fps), duration) for i in range(n)])


def arm_along(scene: ManipulationScene, path: HeldPath, times: FloatArray) -> ArmPath:
    """Joint angles (N, 7) at ``times``: inverse kinematics of the resampled path.

    Raises :class:`planit.manipulation.reach.UnreachableError` (indices are frames).
    """
    positions, axes = resample(path, times)
    return solve_poses(scene.robot, scene.held, positions, axes)


def render_manipulation_video(
    scene: ManipulationScene,
    path: HeldPath,
    video_path: Path,
    poster_path: Path,
    settings: VideoSettings | None = None,
    *,
    progress: Callable[[int, int], None] | None = None,
) -> VideoInfo:
    """Render the held object carried along ``path`` to ``video_path`` (WebM) and a poster."""
    settings = settings or VideoSettings()
    started = time.perf_counter()
    duration = float(path.times[-1])
    times = frame_times(duration, settings.fps)
    arm = arm_along(scene, path, times)
    video_path.parent.mkdir(parents=True, exist_ok=True)
    poster_path.parent.mkdir(parents=True, exist_ok=True)
    tmp_video = temporary_path(video_path)
    poster: np.ndarray | None = None
    try:
        writer = open_writer(tmp_video, settings)
        with ManipulationStage(scene, prefer_egl=egl_wanted(settings.renderer)) as stage:
            renderer = stage.renderer.name
            camera = workspace_camera(scene, settings.width, settings.height)
            try:
                for i, t in enumerate(times):
                    stage.set_arm(arm.angles[i])
                    frame = stage.render(camera)
                    if poster is None:
                        poster = frame.copy()
                    if settings.overlay:
                        draw_overlay(frame, float(t))
                    writer.write(frame)
                    if progress:
                        progress(i + 1, len(times))
            finally:
                writer.release()
        assert poster is not None
        write_poster(poster, poster_path)
        tmp_video.replace(video_path)
    finally:
        tmp_video.unlink(missing_ok=True)
    return video_info(
        video_path,
        poster_path,
        settings,
        len(times),
        renderer,
        time.perf_counter() - started,
        camera,
    )


def render_manipulation_frames(
    scene: ManipulationScene,
    arm_angles: FloatArray,
    camera: Camera,
    *,
    include_held: bool = True,
) -> list[np.ndarray]:
    """Frames (BGR, no overlay) with the arm at each row of ``arm_angles`` (N, 7)."""
    with ManipulationStage(scene, include_held=include_held) as stage:
        frames = []
        for angles in arm_angles:
            stage.set_arm(angles)
            frames.append(stage.render(camera))
    return frames
