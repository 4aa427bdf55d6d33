"""Gold trajectories: an expert's reference segments, to score annotators against."""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy import delete, func, select
from sqlalchemy.orm import Session

from app.models import GoldSegment, SegmentLabel, Trajectory
from app.services.errors import NotFound
from app.services.labels import checked_segments, frame_grid
from app.settings import Settings
from planit.segments import Segment


def set_gold(
    session: Session, trajectory_id: str, segments: Sequence[Segment], settings: Settings
) -> list[Segment]:
    """Replace the trajectory's gold segments; returns them as stored (snapped to frames).

    They are checked like an annotator's labels, against the trajectory's video,
    or against the video it will get at the configured fps if it has none yet.
    """
    if session.get(Trajectory, trajectory_id) is None:
        raise NotFound(f"trajectory {trajectory_id!r} does not exist")
    fps, n_frames = frame_grid(session, trajectory_id, settings.video_fps)
    snapped = checked_segments(segments, fps, n_frames, settings.crowd_max_segments)
    session.execute(delete(GoldSegment).where(GoldSegment.trajectory_id == trajectory_id))
    session.add_all(
        GoldSegment(
            trajectory_id=trajectory_id,
            start_s=s.start_s,
            end_s=s.end_s,
            label=SegmentLabel(s.label),
        )
        for s in snapped
    )
    session.flush()
    return snapped


def remove_gold(session: Session, trajectory_id: str) -> int:
    """Make a trajectory regular again; returns how many gold segments were removed."""
    result = session.execute(delete(GoldSegment).where(GoldSegment.trajectory_id == trajectory_id))
    return result.rowcount or 0  # type: ignore[attr-defined]


def gold_summary(session: Session) -> list[tuple[str, int]]:
    """(trajectory id, number of gold segments) for every gold trajectory, by id."""
    rows = session.execute(
        select(GoldSegment.trajectory_id, func.count())
        .group_by(GoldSegment.trajectory_id)
        .order_by(GoldSegment.trajectory_id)
    )
    return [(tid, int(n)) for tid, n in rows]
