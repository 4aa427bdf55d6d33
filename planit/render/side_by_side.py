"""Two trajectories through one room, side by side in one WebM, each half captioned.

The paper's demonstration (issue 12): the shortest path on the left, the path
planned with the learned cost on the right. Both halves are rendered from the
same camera (:func:`planit.render.video.best_camera`) in one scene, the robot
moved from one trajectory's pose to the other's between the two renders of a
frame. The video lasts as long as the longer trajectory; the robot of the
shorter one waits at its goal. The poster is the frame at half the first
trajectory's duration (where a shortest path through a room is usually in
the middle of it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from planit.render.scene import Scene, egl_wanted
from planit.render.video import (
    POSTER_QUALITY,
    VideoSettings,
    best_camera,
    draw_overlay,
    frame_count,
    frame_time,
    open_writer,
)
from planit.world.geometry import FloatArray
from planit.world.spec import EnvironmentSpec

CAPTION_FONT = cv2.FONT_HERSHEY_SIMPLEX


@dataclass(frozen=True)
class SideBySideInfo:
    video_path: Path
    poster_path: Path
    n_frames: int
    fps: float
    width: int  # of the whole frame: two halves
    height: int
    size_bytes: int


def timed(path: FloatArray, speed_mps: float) -> FloatArray:
    """(K, 3) x, y, theta -> (K, 4) with t = arc length / ``speed_mps``."""
    steps = np.linalg.norm(np.diff(path[:, :2], axis=0), axis=1)
    t = np.concatenate([[0.0], np.cumsum(steps)]) / speed_mps
    return np.column_stack([path[:, :3], t])


def draw_caption(frame: np.ndarray, text: str) -> None:
    """A dark band along the bottom of ``frame`` with ``text`` in it, in place."""
    h, w = frame.shape[:2]
    scale = max(0.4, h / 600)
    (tw, th), _ = cv2.getTextSize(text, CAPTION_FONT, scale, 1)
    band = th + 14
    frame[h - band :, :] = (frame[h - band :, :] * 0.35).astype(frame.dtype)
    x = max(6, (w - tw) // 2)
    cv2.putText(frame, text, (x, h - 7), CAPTION_FONT, scale, (255, 255, 255), 1, cv2.LINE_AA)


def render_side_by_side(
    spec: EnvironmentSpec,
    left: FloatArray,
    right: FloatArray,
    captions: tuple[str, str],
    video_path: Path,
    poster_path: Path,
    settings: VideoSettings | None = None,
) -> SideBySideInfo:
    """Render ``left`` and ``right`` (each (T, 4) x, y, theta, t) through ``spec`` into one
    WebM of frames (height, 2·width) and a JPEG poster; ``settings`` are per half."""
    settings = settings or VideoSettings()
    duration = max(float(left[-1, 3]), float(right[-1, 3]))
    n_frames = frame_count(duration, settings.fps)
    poster_index = min(n_frames - 1, math.floor(float(left[-1, 3]) / 2 * settings.fps))
    whole = VideoSettings(
        width=2 * settings.width,
        height=settings.height,
        fps=settings.fps,
        codec=settings.codec,
        overlay=settings.overlay,
        renderer=settings.renderer,
    )
    video_path.parent.mkdir(parents=True, exist_ok=True)
    poster_path.parent.mkdir(parents=True, exist_ok=True)
    tmp_video = video_path.with_name(f".{video_path.stem}.tmp{video_path.suffix}")
    writer = open_writer(tmp_video, whole)
    poster: np.ndarray | None = None
    with Scene(spec, prefer_egl=egl_wanted(settings.renderer)) as scene:
        camera = best_camera(scene, settings.width, settings.height)
        try:
            for i in range(n_frames):
                t = min(frame_time(i, settings.fps), duration)
                halves = []
                for trajectory, caption in zip((left, right), captions, strict=True):
                    scene.set_time(t, trajectory)  # held at its goal once there
                    half = scene.render(camera)
                    draw_caption(half, caption)
                    halves.append(half)
                frame = np.ascontiguousarray(np.hstack(halves))
                if i == poster_index:
                    poster = frame.copy()
                if settings.overlay:
                    draw_overlay(frame, t)
                writer.write(frame)
        finally:
            writer.release()
    assert poster is not None
    ok, jpeg = cv2.imencode(".jpg", poster, [cv2.IMWRITE_JPEG_QUALITY, POSTER_QUALITY])
    if not ok:
        raise RuntimeError("JPEG encoding of the poster failed")
    poster_path.write_bytes(jpeg.tobytes())
    tmp_video.replace(video_path)
    return SideBySideInfo(
        video_path,
        poster_path,
        n_frames,
        settings.fps,
        whole.width,
        whole.height,
        video_path.stat().st_size,
    )
