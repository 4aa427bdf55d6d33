"""Rendering trajectories to videos under the media root, and finding what is left to render.

Files are named by trajectory id: ``videos/<trajectory id>.webm`` and
``videos/<trajectory id>.jpg``. A render writes to temporary files and renames
them into place; the ``videos`` row is written once the files exist (by the
worker, in the transaction that completes the job, under its lease). A render
of a trajectory whose video row and file agree (size and sha256) does nothing.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from app.db import SessionFactory, transaction
from app.models import Environment, EnvironmentCategory, Trajectory, Video
from app.services import jobs, manipulation, world
from app.services.jobs import Effects
from app.settings import Settings

if TYPE_CHECKING:
    from planit.render.video import VideoSettings

VIDEO_DIR = "videos"


def video_settings(settings: Settings) -> VideoSettings:
    from planit.render.video import VideoSettings

    return VideoSettings(
        width=settings.video_width,
        height=settings.video_height,
        fps=settings.video_fps,
        codec=settings.video_codec,
        renderer=settings.renderer,
        robot_urdf=settings.robot_urdf,
    )


def media_paths(settings: Settings, trajectory_id: str) -> tuple[Path, Path]:
    """(video, poster) absolute paths of a trajectory's media."""
    base = settings.media_root / VIDEO_DIR
    return base / f"{trajectory_id}.webm", base / f"{trajectory_id}.jpg"


@dataclass(frozen=True)
class RenderOutcome:
    trajectory_id: str
    rendered: bool
    seconds: float = 0.0
    renderer: str = ""

    def as_result(self) -> dict[str, Any]:
        return {
            "trajectory_id": self.trajectory_id,
            "rendered": self.rendered,
            "seconds": round(self.seconds, 3),
            "renderer": self.renderer,
        }


class UnknownTrajectory(LookupError):
    pass


def is_rendered(video: Video | None, settings: Settings) -> bool:
    """Whether ``video``'s file exists and is the one the row describes."""
    if video is None:
        return False
    path = settings.media_root / video.path
    if not path.exists() or path.stat().st_size != video.size_bytes:
        return False
    return hashlib.sha256(path.read_bytes()).hexdigest() == video.sha256


def render_trajectory(
    factory: SessionFactory, settings: Settings, trajectory_id: str
) -> RenderOutcome:
    """Render one trajectory's video and poster unless a good one exists; record it."""
    outcome, effects = render(factory, settings, trajectory_id)
    if effects is not None:
        with transaction(factory) as session:
            effects(session)
    return outcome


def render(
    factory: SessionFactory, settings: Settings, trajectory_id: str
) -> tuple[RenderOutcome, Effects | None]:
    """Render one trajectory's video and poster unless a good one exists.

    Returns what happened and the write of its ``videos`` row, left to the
    caller's transaction (``None`` when nothing was rendered).
    """
    with transaction(factory) as session:
        trajectory = session.get(Trajectory, trajectory_id)
        if trajectory is None:
            raise UnknownTrajectory(f"no trajectory {trajectory_id!r}")
        if is_rendered(
            session.scalar(select(Video).where(Video.trajectory_id == trajectory_id)), settings
        ):
            return RenderOutcome(trajectory_id, rendered=False), None
        environment = session.get_one(Environment, trajectory.environment_id)
        if environment.category is EnvironmentCategory.manipulation:
            scene = manipulation.scene_of(environment)
            path = manipulation.held_path(trajectory.waypoints)
        else:
            spec = world.environment_spec(environment)
            waypoints = np.asarray(trajectory.waypoints, dtype=float)
    # Rendering takes seconds: no transaction is held open meanwhile. pybullet is
    # imported here, not at start-up: it prints a banner and every CLI command would show it.
    video_path, poster_path = media_paths(settings, trajectory_id)
    if environment.category is EnvironmentCategory.manipulation:
        from planit.render.manipulation import render_manipulation_video

        info = render_manipulation_video(
            scene, path, video_path, poster_path, video_settings(settings)
        )
    else:
        from planit.render.video import render_video

        info = render_video(spec, waypoints, video_path, poster_path, video_settings(settings))
    values = {
        "path": str(video_path.relative_to(settings.media_root)),
        "poster_path": str(poster_path.relative_to(settings.media_root)),
        "fps": info.fps,
        "duration_s": info.duration_s,
        "n_frames": info.n_frames,
        "width": info.width,
        "height": info.height,
        "codec": info.codec,
        "size_bytes": info.size_bytes,
        "sha256": info.sha256,
    }

    def record(session: Session) -> None:
        row = session.scalar(select(Video).where(Video.trajectory_id == trajectory_id))
        if row is None:
            session.add(Video(trajectory_id=trajectory_id, **values))
        else:
            for key, value in values.items():
                setattr(row, key, value)
        session.flush()

    outcome = RenderOutcome(
        trajectory_id, rendered=True, seconds=info.seconds, renderer=info.renderer
    )
    return outcome, record


def trajectories_without_video(session: Session) -> list[str]:
    """Ids of trajectories with no video row, in id order."""
    has = select(Video.trajectory_id)
    return list(
        session.scalars(
            select(Trajectory.id).where(Trajectory.id.not_in(has)).order_by(Trajectory.id)
        )
    )


def enqueue_missing(session: Session) -> int:
    """Queue a ``render_video`` job for every trajectory without a video; returns how many."""
    queued = 0
    for trajectory_id in trajectories_without_video(session):
        if jobs.enqueue(session, "render_video", {"trajectory_id": trajectory_id}) is not None:
            queued += 1
    return queued
