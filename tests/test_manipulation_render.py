"""Manipulation videos rendered with pybullet and decoded back with opencv: frames, poster,
and the held object where the path says (its projection differs from an empty render)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from planit.manipulation.reach import UnreachableError
from planit.manipulation.spec import HeldPath, ManipulationScene
from planit.render.camera import Camera
from planit.render.manipulation import (
    HANDLE_M,
    arm_along,
    frame_times,
    render_manipulation_frames,
    render_manipulation_video,
    resample,
)
from planit.render.pr2_arm import REST_ANGLES
from planit.render.video import VideoSettings, frame_count

SMALL = VideoSettings(width=240, height=180, fps=10.0)
#: The time stamp's corner, left out of "elsewhere".
STAMP = (slice(0, 30), slice(0, 70))


def _scene(kind: str) -> ManipulationScene:
    return ManipulationScene.model_validate(
        {
            "id": "render",
            "surface": {"center": (1.0, 0.0), "size": (0.8, 1.4), "height": 0.75},
            "objects": [
                {
                    "id": "laptop",
                    "kind": "laptop",
                    "position": (1.1, 0.35, 0.75),
                    "size": (0.3, 0.35, 0.25),
                    "attributes": ["electronic", "fragile"],
                },
                {
                    "id": "vase",
                    "kind": "vase",
                    "position": (1.2, -0.45, 0.75),
                    "size": (0.12, 0.12, 0.25),
                    "attributes": ["fragile"],
                },
            ],
            "people": [
                {"id": "seated", "posture": "seated", "position": (1.75, 0.2), "yaw": 3.1416},
                {"id": "standing", "posture": "standing", "position": (1.2, 1.1), "yaw": -1.5708},
            ],
            "robot": {"x": 0.2, "y": 0.0, "theta": 0.0},
            "held": {
                "kind": kind,
                "attributes": ["sharp" if kind == "knife" else "liquid"],
                "length": 0.2 if kind == "knife" else 0.12,
            },
            "workspace": ((0.5, -0.7, 0.8), (1.3, 0.5, 1.4)),
        }
    )


#: A straight carry over the table, the axis turning from ahead to the left.
PATH = HeldPath(
    positions=[(0.65, -0.45, 0.95), (0.95, 0.05, 1.1)],
    axes=[(1.0, 0.0, 0.0), (0.6, 0.8, 0.0)],
    times=[0.0, 1.0],
)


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


def _difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-pixel largest channel difference (H, W)."""
    difference: np.ndarray = np.abs(a.astype(int) - b.astype(int)).max(axis=2)
    return difference


def test_video_decodes_and_the_arm_carries_the_object_along_the_path(tmp_path: Path) -> None:
    scene = _scene("knife")
    info = render_manipulation_video(scene, PATH, tmp_path / "m.webm", tmp_path / "m.jpg", SMALL)
    frames = _decode(tmp_path / "m.webm")
    assert len(frames) == info.n_frames == frame_count(1.0, SMALL.fps) == 11
    assert info.duration_s == pytest.approx(1.1)
    assert frames[0].shape == (SMALL.height, SMALL.width, 3)
    poster = cv2.imread(str(tmp_path / "m.jpg"))
    assert poster is not None
    assert poster.shape == frames[0].shape

    camera = info.camera
    times = frame_times(1.0, SMALL.fps)
    positions, _ = resample(PATH, times)
    rest = np.tile(REST_ANGLES, (2, 1))
    empty_first, empty_last = render_manipulation_frames(scene, rest, camera, include_held=False)
    for frame, empty, point in (
        (frames[0], empty_first, positions[0]),
        (frames[-1], empty_last, positions[-1]),
    ):
        u, v = camera.project(point[None])[0].round().astype(int)
        assert 4 <= u < SMALL.width - 4
        assert 4 <= v < SMALL.height - 4
        window = (slice(v - 3, v + 4), slice(u - 3, u + 4))
        assert np.abs(frame[window].astype(int) - empty[window].astype(int)).mean() > 30, (
            f"nothing held at the path's projected position {u, v}"
        )
        # Far from the arm and the object the frame is the empty scene: the gripper and
        # object are within 0.25 m of the path point, the elbow within 0.75 m of it, and the
        # arm's far end is its shoulder.
        far = _far_mask(camera, point, radius_px=_pixels_per_metre(camera, point) * 0.9)
        far[STAMP] = False
        changed = _difference(frame, empty) > 60
        assert changed[far].mean() < 0.01


def _pixels_per_metre(camera: Camera, point: np.ndarray) -> float:
    uv = camera.project(np.array([point, point + np.array([0.0, 0.0, 1.0])]))
    return float(np.linalg.norm(uv[1] - uv[0]))


def _far_mask(camera: Camera, point: np.ndarray, radius_px: float) -> np.ndarray:
    """Pixels (H, W) farther than ``radius_px`` from ``point``'s projection."""
    u, v = camera.project(point[None])[0]
    vv, uu = np.mgrid[0 : camera.height, 0 : camera.width]
    far: np.ndarray = np.hypot(uu - u, vv - v) > radius_px
    return far


@pytest.mark.parametrize("kind", ["knife", "glass"])
def test_the_held_object_is_drawn_where_the_path_is(kind: str, tmp_path: Path) -> None:
    """With the arm as in the video, adding the held object changes the image at the
    path's projected points and nowhere beyond the object's own projected size."""
    scene = _scene(kind)
    times = frame_times(1.0, SMALL.fps)
    arm = arm_along(scene, PATH, times)
    positions, axes = resample(PATH, times)
    info = render_manipulation_video(scene, PATH, tmp_path / "v.webm", tmp_path / "v.jpg", SMALL)
    camera = info.camera
    picked = [0, len(times) // 2, len(times) - 1]
    with_held = render_manipulation_frames(scene, arm.angles[picked], camera)
    without = render_manipulation_frames(scene, arm.angles[picked], camera, include_held=False)
    for i, a, b in zip(picked, with_held, without, strict=True):
        point, axis = positions[i], axes[i]
        if kind == "knife":  # the handle's back end to the blade's tip
            ends = [point - axis * HANDLE_M / 2, point + axis * scene.held.length]
        else:  # a glass stands across the axis: its rim is at most its height away
            ends = [point + axis * scene.held.length, point - axis * scene.held.length]
        uv = camera.project(np.array([point, *ends]))
        reach_px = float(np.linalg.norm(uv[1:] - uv[0], axis=1).max()) + 6
        changed = _difference(a, b) > 40
        assert changed.sum() >= 8, f"the {kind} is not drawn at frame {i}"
        vv, uu = np.nonzero(changed)
        distance = np.hypot(uu - uv[0, 0], vv - uv[0, 1])
        assert distance.min() <= 3, f"the {kind} misses the path point at frame {i}"
        assert distance.max() <= reach_px, f"the {kind} is drawn away from the path at frame {i}"
        # And the object moves: its pixels follow the path's projection.
        centre = np.array([uu.mean(), vv.mean()])
        assert np.linalg.norm(centre - uv[0]) <= reach_px


def test_an_unreachable_path_is_refused_before_anything_is_written(tmp_path: Path) -> None:
    far = HeldPath(
        positions=[(0.65, -0.45, 0.95), (2.95, 0.05, 1.1)],
        axes=[(1.0, 0.0, 0.0), (1.0, 0.0, 0.0)],
        times=[0.0, 1.0],
    )
    with pytest.raises(UnreachableError) as caught:
        render_manipulation_video(_scene("knife"), far, tmp_path / "x.webm", tmp_path / "x.jpg")
    assert caught.value.waypoints
    assert caught.value.waypoints[-1] == 10  # the last frame
    assert list(tmp_path.iterdir()) == []
