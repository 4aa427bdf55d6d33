"""Render a trajectory to a WebM video and a poster JPEG.

**Time mapping** (used by labeling and learning alike): a video of a
trajectory lasting ``D`` seconds at ``fps`` frames per second has
``round(D * fps) + 1`` frames; frame ``i`` shows the trajectory at time
``t = i / fps`` (the last frame at the trajectory's end) and is on screen from
``i / fps`` to ``(i + 1) / fps``. The stored duration is ``n_frames / fps``,
what a browser reports.

Files are written to a temporary name beside the target, unique to the render
(:func:`temporary_path`), and renamed into place: two renders of one trajectory
at once (a worker and a foreground command, say) never write the same file.
"""

from __future__ import annotations

import hashlib
import logging
import os
import re
import secrets
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from planit.render.camera import AZIMUTHS_DEG, Camera, default_azimuth, room_camera
from planit.render.scene import Scene, egl_wanted
from planit.world.geometry import FloatArray
from planit.world.spec import EnvironmentSpec

log = logging.getLogger("planit.render")

#: Codecs opencv's bundled FFmpeg can write into WebM, by our name.
CODECS = {"vp9": "VP90", "vp8": "VP80"}
POSTER_QUALITY = 88


@dataclass(frozen=True)
class VideoSettings:
    width: int = 480
    height: int = 360
    fps: float = 10.0
    codec: str = "vp8"
    overlay: bool = True
    #: "tiny" (CPU), "egl" (GPU) or "auto": EGL where a GPU is visible.
    renderer: str = "auto"
    #: Render this URDF instead of our PR2.
    robot_urdf: Path | None = None


@dataclass(frozen=True)
class VideoInfo:
    """What is stored with a video."""

    path: Path
    poster_path: Path
    fps: float
    n_frames: int
    duration_s: float
    width: int
    height: int
    codec: str
    size_bytes: int
    sha256: str
    renderer: str
    seconds: float
    camera: Camera


def frame_count(duration_s: float, fps: float) -> int:
    """Frames in the video of a trajectory lasting ``duration_s``."""
    return round(duration_s * fps) + 1


def frame_time(index: int, fps: float) -> float:
    """The trajectory time shown by frame ``index``."""
    return index / fps


def draw_overlay(frame: np.ndarray, t: float) -> None:
    """A small time stamp in the top-left corner, in place."""
    text = f"{t:4.1f} s"
    scale = max(0.4, frame.shape[0] / 720)
    (w, h), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    cv2.rectangle(frame, (6, 6), (14 + w, 14 + h + 4), (40, 40, 40), -1)
    cv2.putText(
        frame, text, (10, 10 + h), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1, cv2.LINE_AA
    )


def temporary_path(target: Path) -> Path:
    """A hidden name beside ``target``, unique to this call: ``.<stem>.<random>.tmp<suffix>``."""
    return target.with_name(f".{target.stem}.{secrets.token_hex(8)}.tmp{target.suffix}")


#: What opencv's FFmpeg writer prints for every WebM file (see :func:`open_writer`).
WEBM_TAG_NOTICE = re.compile(
    rb"^OpenCV: FFMPEG: tag 0x[0-9a-f]{8}/'.{4}' is not supported with codec id \d+ "
    rb"and format 'webm / WebM'\r?\n?$"
)
_STDERR_LOCK = threading.Lock()


@contextmanager
def _without_webm_tag_notice() -> Iterator[None]:
    """Hold back the one line opencv prints to file descriptor 2 while a WebM writer opens.

    The line comes from C ``fprintf(stderr)``: no opencv or FFmpeg log level
    reaches it. Descriptor 2 points at a temporary file for the few milliseconds
    the writer takes to open; whatever else was written meanwhile (another
    thread's log line) is copied back to the real stderr afterwards.
    """
    with _STDERR_LOCK, tempfile.TemporaryFile() as captured:
        sys.stderr.flush()
        saved = os.dup(2)
        os.dup2(captured.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            captured.seek(0)
            for line in captured.read().splitlines(keepends=True):
                if not WEBM_TAG_NOTICE.match(line):
                    os.write(2, line)


def open_writer(path: Path, settings: VideoSettings) -> cv2.VideoWriter:
    """An opencv writer of ``settings.codec`` into the WebM file ``path``."""
    if settings.codec not in CODECS:
        raise ValueError(f"unknown codec {settings.codec!r}; use one of {', '.join(CODECS)}")
    # WebM has no codec tags: whatever fourcc we pass (VP80, vp80, VP90, vp09; 0 and -1
    # open nothing), opencv prints that it "is not supported with codec id …" and then
    # writes that codec all the same. The line is held back deliberately.
    fourcc = cv2.VideoWriter.fourcc(*CODECS[settings.codec])
    with _without_webm_tag_notice():
        writer = cv2.VideoWriter(str(path), fourcc, settings.fps, (settings.width, settings.height))
    if not writer.isOpened():
        raise RuntimeError(f"opencv cannot write {settings.codec} to {path}")
    return writer


def render_video(
    spec: EnvironmentSpec,
    waypoints: FloatArray,
    video_path: Path,
    poster_path: Path,
    settings: VideoSettings | None = None,
    *,
    include_robot: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> VideoInfo:
    """Render ``waypoints`` (T, 4) through ``spec`` to ``video_path`` (WebM) and a poster."""
    settings = settings or VideoSettings()
    started = time.perf_counter()
    duration = float(waypoints[-1, 3])
    n_frames = frame_count(duration, settings.fps)
    video_path.parent.mkdir(parents=True, exist_ok=True)
    poster_path.parent.mkdir(parents=True, exist_ok=True)
    tmp_video = temporary_path(video_path)
    try:
        return _render_to(
            spec,
            waypoints,
            tmp_video,
            video_path,
            poster_path,
            settings,
            include_robot=include_robot,
            progress=progress,
            started=started,
            n_frames=n_frames,
            duration=duration,
        )
    finally:
        tmp_video.unlink(missing_ok=True)


def _render_to(
    spec: EnvironmentSpec,
    waypoints: FloatArray,
    tmp_video: Path,
    video_path: Path,
    poster_path: Path,
    settings: VideoSettings,
    *,
    include_robot: bool,
    progress: Callable[[int, int], None] | None,
    started: float,
    n_frames: int,
    duration: float,
) -> VideoInfo:
    writer = open_writer(tmp_video, settings)
    poster: np.ndarray | None = None
    with Scene(
        spec,
        include_robot=include_robot,
        robot_urdf=settings.robot_urdf,
        prefer_egl=egl_wanted(settings.renderer),
    ) as scene:
        renderer = scene.renderer.name
        camera = best_camera(scene, settings.width, settings.height)
        try:
            for i in range(n_frames):
                t = min(frame_time(i, settings.fps), duration)
                scene.set_time(t, waypoints)
                frame = scene.render(camera)
                if poster is None:
                    poster = frame.copy()
                if settings.overlay:
                    draw_overlay(frame, t)
                writer.write(frame)
                if progress:
                    progress(i + 1, n_frames)
        finally:
            writer.release()
    assert poster is not None
    write_poster(poster, poster_path)
    tmp_video.replace(video_path)
    return video_info(
        video_path,
        poster_path,
        settings,
        n_frames,
        renderer,
        time.perf_counter() - started,
        camera,
    )


def write_poster(frame: np.ndarray, poster_path: Path) -> None:
    """``frame`` (BGR) as the poster JPEG, written to a temporary name and renamed."""
    ok, jpeg = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, POSTER_QUALITY])
    if not ok:
        raise RuntimeError("JPEG encoding of the poster failed")
    tmp_poster = temporary_path(poster_path)
    try:
        tmp_poster.write_bytes(jpeg.tobytes())
        tmp_poster.replace(poster_path)
    finally:
        tmp_poster.unlink(missing_ok=True)


def video_info(
    video_path: Path,
    poster_path: Path,
    settings: VideoSettings,
    n_frames: int,
    renderer: str,
    seconds: float,
    camera: Camera,
) -> VideoInfo:
    """What is stored with a finished video (its size and hash read from the file)."""
    data = video_path.read_bytes()
    return VideoInfo(
        path=video_path,
        poster_path=poster_path,
        fps=settings.fps,
        n_frames=n_frames,
        duration_s=n_frames / settings.fps,
        width=settings.width,
        height=settings.height,
        codec=settings.codec,
        size_bytes=len(data),
        sha256=hashlib.sha256(data).hexdigest(),
        renderer=renderer,
        seconds=seconds,
        camera=camera,
    )


#: Size of the test renders that choose the camera.
PROBE_WIDTH, PROBE_HEIGHT = 160, 120
#: Another view must show this much more of the people to replace the default one.
VIEW_GAIN = 1.15


def best_camera(scene: Scene, width: int, height: int) -> Camera:
    """Of the four three-quarter views, the one that shows most of the people (least
    hidden behind furniture), judged on small segmentation renders."""
    default = default_azimuth(scene.spec)
    shares = {
        azimuth: scene.visible_share(
            room_camera(scene.spec, PROBE_WIDTH, PROBE_HEIGHT, azimuth_deg=azimuth),
            scene.people_bodies,
        )
        for azimuth in AZIMUTHS_DEG
    }
    best = max(shares, key=lambda a: shares[a])
    chosen = best if shares[best] > shares[default] * VIEW_GAIN else default
    return room_camera(scene.spec, width, height, azimuth_deg=chosen)


def render_frames(
    spec: EnvironmentSpec,
    waypoints: FloatArray,
    times: list[float],
    camera: Camera,
    *,
    include_robot: bool = True,
) -> list[np.ndarray]:
    """Frames (BGR, no overlay) of the scene at the given times; for tests and posters."""
    with Scene(spec, include_robot=include_robot) as scene:
        frames = []
        for t in times:
            scene.set_time(t, waypoints)
            frames.append(scene.render(camera))
    return frames
