"""Gold trajectories: an expert's reference segments, to score annotators against.

Setting or removing a trajectory's gold rescores it (:func:`rescore_trajectory`):
every submission of that trajectory gets its agreement with the new reference
(None without one), and each of its annotators' reliability becomes the mean of
all their submissions' gold agreements again. The CLI (``planit gold``) and the
admin page (``/admin/trajectories/{id}``) both come through here.
"""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy import delete, func, select
from sqlalchemy.orm import Session, selectinload

from app.models import Annotator, GoldSegment, LabelSubmission, SegmentLabel, Trajectory
from app.services.errors import NotFound
from app.services.labels import checked_segments, frame_grid
from app.settings import Settings
from planit.segments import Segment, agreement


def set_gold(
    session: Session,
    trajectory_id: str,
    segments: Sequence[Segment],
    settings: Settings,
    *,
    created_by: str | None = None,
) -> list[Segment]:
    """Replace the trajectory's gold segments and rescore it; returns them as stored (snapped).

    They are checked like an annotator's labels, against the trajectory's video,
    or against the video it will get at the configured fps if it has none yet
    (Invalid names the offending segment). ``created_by`` is the admin who
    labelled them (None from the CLI).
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
            created_by=created_by,
        )
        for s in snapped
    )
    session.flush()
    rescore_trajectory(session, trajectory_id, fallback_fps=settings.video_fps)
    return snapped


def remove_gold(session: Session, trajectory_id: str) -> int:
    """Make a trajectory regular again and rescore it; returns how many segments were removed
    (:class:`NotFound` for an unknown trajectory, as :func:`set_gold`)."""
    if session.get(Trajectory, trajectory_id) is None:
        raise NotFound(f"trajectory {trajectory_id!r} does not exist")
    result = session.execute(delete(GoldSegment).where(GoldSegment.trajectory_id == trajectory_id))
    removed: int = result.rowcount or 0  # type: ignore[attr-defined]
    rescore_trajectory(session, trajectory_id)
    return removed


def gold_of(session: Session, trajectory_id: str) -> list[GoldSegment]:
    """The trajectory's gold segments in time order (empty: it is not gold)."""
    return list(
        session.scalars(
            select(GoldSegment)
            .where(GoldSegment.trajectory_id == trajectory_id)
            .order_by(GoldSegment.start_s)
        )
    )


def rescore_trajectory(
    session: Session, trajectory_id: str, *, fallback_fps: float | None = None
) -> list[int]:
    """Score every submission of the trajectory against its gold, then its annotators again.

    Each submission's ``gold_agreement`` becomes ``agreement(its segments, gold,
    fps)`` on the trajectory's frame grid (its video's fps, else ``fallback_fps``),
    or None when the trajectory has no gold. Then every annotator of those
    submissions gets ``reliability`` = the mean and ``n_gold_scored`` = the
    number of all their submissions' non-null gold agreements (None and 0 if
    none), the value the running mean of app.services.labels keeps. The
    annotator rows are locked first (``FOR UPDATE`` on PostgreSQL), so a gold
    submission stored meanwhile waits and adds its score to the new mean.
    Returns the annotators' ids, ascending.
    """
    reference = [
        Segment(g.start_s, g.end_s, g.label.value) for g in gold_of(session, trajectory_id)
    ]
    fps = frame_grid(session, trajectory_id, fallback_fps)[0] if reference else 0.0
    submissions = session.scalars(
        select(LabelSubmission)
        .where(LabelSubmission.trajectory_id == trajectory_id)
        .options(selectinload(LabelSubmission.segments))
    ).all()
    annotator_ids = sorted({s.annotator_id for s in submissions})
    if not annotator_ids:
        return []
    # Lock before reading any mean, in id order (one order for every writer: no deadlock).
    annotators = session.scalars(
        select(Annotator)
        .where(Annotator.id.in_(annotator_ids))
        .order_by(Annotator.id)
        .with_for_update()
    ).all()
    for sub in submissions:
        answer = [Segment(s.start_s, s.end_s, s.label.value) for s in sub.segments]
        sub.gold_agreement = agreement(answer, reference, fps=fps) if reference else None
    session.flush()
    means = {
        annotator_id: (mean, int(n))
        for annotator_id, mean, n in session.execute(
            select(
                LabelSubmission.annotator_id,
                func.avg(LabelSubmission.gold_agreement),
                func.count(LabelSubmission.gold_agreement),
            )
            .where(
                LabelSubmission.annotator_id.in_(annotator_ids),
                LabelSubmission.gold_agreement.is_not(None),
            )
            .group_by(LabelSubmission.annotator_id)
        )
    }
    for annotator in annotators:
        mean, n = means.get(annotator.id, (None, 0))
        annotator.reliability = None if mean is None else float(mean)
        annotator.n_gold_scored = n
    session.flush()
    return annotator_ids


def gold_summary(session: Session) -> list[tuple[str, int]]:
    """(trajectory id, number of gold segments) for every gold trajectory, by id."""
    rows = session.execute(
        select(GoldSegment.trajectory_id, func.count())
        .group_by(GoldSegment.trajectory_id)
        .order_by(GoldSegment.trajectory_id)
    )
    return [(tid, int(n)) for tid, n in rows]
