"""pybullet renders decoded back with opencv: frame count, size, the robot where it should be."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pybullet
import pytest

from planit.render.pr2 import pr2_urdf_path
from planit.render.video import VideoSettings, frame_count, frame_time, render_frames, render_video
from planit.world.spec import EnvironmentSpec
from tests.world_fixtures import base_spec

SMALL = VideoSettings(width=240, height=180, fps=10.0)


def _straight_path(
    start: tuple[float, float], end: tuple[float, float], duration: float
) -> np.ndarray:
    t = np.linspace(0.0, duration, int(duration * 10) + 1)
    x = np.interp(t, [0, duration], [start[0], end[0]])
    y = np.interp(t, [0, duration], [start[1], end[1]])
    theta = np.full_like(t, np.arctan2(end[1] - start[1], end[0] - start[0]))
    return np.column_stack([x, y, theta, t])


def _decode(path: Path) -> list[np.ndarray]:
    capture = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        frames.append(frame)
    capture.release()
    return frames


@pytest.fixture(scope="module")
def room() -> EnvironmentSpec:
    return EnvironmentSpec.model_validate(base_spec())


def test_time_mapping() -> None:
    assert frame_count(2.0, 10.0) == 21
    assert frame_count(11.96, 10.0) == 121
    assert frame_time(15, 10.0) == 1.5


def test_rendered_video_decodes_and_shows_the_robot(room: EnvironmentSpec, tmp_path: Path) -> None:
    waypoints = _straight_path((1.0, 3.2), (4.4, 2.9), 2.0)
    info = render_video(room, waypoints, tmp_path / "v.webm", tmp_path / "p.jpg", SMALL)
    frames = _decode(tmp_path / "v.webm")
    assert abs(len(frames) - 2.0 * SMALL.fps) <= 1  # duration x fps, +1 for the frame at t = 0
    assert len(frames) == info.n_frames == 21
    assert info.duration_s == pytest.approx(2.1)
    assert frames[0].shape == (SMALL.height, SMALL.width, 3)
    poster = cv2.imread(str(tmp_path / "p.jpg"))
    assert poster is not None
    assert poster.shape == frames[0].shape

    camera = info.camera
    assert camera.width == SMALL.width
    empty_first, empty_last = render_frames(
        room, waypoints, [0.0, 2.0], camera, include_robot=False
    )
    for frame, empty, t in ((frames[0], empty_first, 0.0), (frames[-1], empty_last, 2.0)):
        x, y = (
            np.interp(t, waypoints[:, 3], waypoints[:, 0]),
            np.interp(t, waypoints[:, 3], waypoints[:, 1]),
        )
        u, v = camera.project(np.array([[x, y, 0.6]]))[0].round().astype(int)
        assert 0 <= u < SMALL.width
        assert 0 <= v < SMALL.height
        window = (slice(v - 4, v + 5), slice(u - 4, u + 5))
        at_robot = np.abs(frame[window].astype(int) - empty[window].astype(int)).mean()
        assert at_robot > 30, f"no robot at its projected position at t={t}"
        # Away from the robot (and the time stamp) the frame is the robot-less scene.
        corner = (
            slice(SMALL.height - 30, SMALL.height - 5),
            slice(SMALL.width - 40, SMALL.width - 5),
        )
        elsewhere = np.abs(frame[corner].astype(int) - empty[corner].astype(int)).mean()
        assert elsewhere < 12


def test_pr2_has_the_real_proportions() -> None:
    client = pybullet.connect(pybullet.DIRECT)
    try:
        robot = pybullet.loadURDF(str(pr2_urdf_path()), useFixedBase=True, physicsClientId=client)
        n = pybullet.getNumJoints(robot, physicsClientId=client)
        assert n >= 25
        lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
        for shape in pybullet.getVisualShapeData(robot, physicsClientId=client):
            kind, dims, centre = shape[2], np.array(shape[3]), np.array(shape[5])
            if kind == pybullet.GEOM_BOX:
                half = dims / 2
            elif kind == pybullet.GEOM_SPHERE:
                half = np.full(3, dims[0])
            else:  # cylinders are turned limbs: they stay inside the boxes' bounds sideways
                continue
            lo, hi = np.minimum(lo, centre - half), np.maximum(hi, centre + half)
    finally:
        pybullet.disconnect(client)
    assert hi[2] == pytest.approx(1.33, abs=0.05)  # torso down
    assert hi[1] - lo[1] == pytest.approx(0.668, abs=0.01)  # the square base is the widest part
    assert hi[0] > 0.6  # grippers reach forward past the base


def test_codecs(room: EnvironmentSpec, tmp_path: Path) -> None:
    waypoints = _straight_path((1.0, 3.2), (2.0, 3.2), 0.5)
    for codec in ("vp9", "vp8"):
        settings = VideoSettings(width=160, height=120, codec=codec)
        info = render_video(
            room, waypoints, tmp_path / f"{codec}.webm", tmp_path / f"{codec}.jpg", settings
        )
        assert len(_decode(tmp_path / f"{codec}.webm")) == info.n_frames
    with pytest.raises(ValueError, match="unknown codec 'h264'"):
        render_video(
            room, waypoints, tmp_path / "x.webm", tmp_path / "x.jpg", VideoSettings(codec="h264")
        )


@pytest.mark.parametrize("prefer_egl", [False, True])
def test_either_renderer_draws_the_room(room: EnvironmentSpec, prefer_egl: bool) -> None:
    """EGL where it loads (Mesa's llvmpipe counts), TinyRenderer otherwise: a frame either way."""
    from planit.render.camera import room_camera
    from planit.render.scene import Scene

    with Scene(room, prefer_egl=prefer_egl) as scene:
        assert scene.renderer.name in ({"egl", "tiny"} if prefer_egl else {"tiny"})
        frame = scene.render(room_camera(room, 160, 120))
    assert frame.shape == (120, 160, 3)
    assert frame.std() > 20  # not a blank image
