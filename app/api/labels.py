"""``POST /api/v1/labels``: an annotator's segments for one task."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response, status
from sqlalchemy.orm import Session

from app.api.crowd_calls import SubmissionCallDep
from app.api.deps import in_transaction
from app.api.limits import RATE_LIMIT_RESPONSES
from app.api.responses import model_response
from app.models import SegmentLabel, utcnow
from app.schemas.crowd import LabelSubmissionIn, LabelSubmissionOut, SegmentOut
from app.services import annotators, labels, learning
from planit.segments import Segment

router = APIRouter(prefix="/api/v1", tags=["labels"])

#: Header set on the answer to a repeated ``client_submission_id``.
REPLAYED_HEADER = "Idempotent-Replayed"


@router.post(
    "/labels",
    status_code=status.HTTP_201_CREATED,
    response_model=LabelSubmissionOut,
    responses=RATE_LIMIT_RESPONSES,
)
async def submit_labels(
    body: LabelSubmissionIn, request: Request, call: SubmissionCallDep
) -> Response:
    """Store the segments of one task: all of them or none.

    Times are snapped to the video's frame boundaries; the answer holds them as
    stored. Sending the same ``client_submission_id`` again returns the first
    answer (with ``Idempotent-Replayed: true``) and stores nothing new.

    The assignment must be held by this very labeling session (another session's,
    even the same annotator's, is a 404 naming nothing of it), and a completed
    session takes no more labels (409). Authorised by the session cookie, the
    request must be ``application/json`` from this site (:mod:`app.api.csrf`).
    """

    settings = call.settings

    def store(session: Session) -> Response:
        outcome = labels.submit_labels(
            session,
            annotators.authenticate(session, call.token),
            client_submission_id=body.client_submission_id,
            assignment_id=body.assignment_id,
            trajectory_id=body.trajectory_id,
            segments=[Segment(s.start_s, s.end_s, s.label.value) for s in body.segments],
            max_segments=settings.crowd_max_segments,
            now=utcnow(),
        )
        if not outcome.replayed:
            learning.request_relearn(session, settings)  # same transaction as the label
        stored = outcome.submission
        answer = LabelSubmissionOut(
            id=stored.id,
            client_submission_id=stored.client_submission_id,
            assignment_id=stored.assignment_id,
            trajectory_id=stored.trajectory_id,
            created_at=stored.created_at,
            segments=[
                SegmentOut(start_s=s.start_s, end_s=s.end_s, label=SegmentLabel(s.label))
                for s in stored.segments
            ],
        )
        response = model_response(answer, status.HTTP_201_CREATED)
        response.headers[REPLAYED_HEADER] = "true" if outcome.replayed else "false"
        return response

    return await in_transaction(request, store)
