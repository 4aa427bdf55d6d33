"""``/admin/trajectories``: the list, one trajectory's stacked timeline, and setting its gold.

A trajectory's page shows its video over every annotator's segments on one
time axis, with the ground-truth score, and an editor on the same axis whose
segments, posted as JSON in a form, become the trajectory's gold
(``app.services.gold.set_gold``, which rescores its annotators). See
docs/admin-pages.md.
"""

from __future__ import annotations

import math
from typing import Annotated
from urllib.parse import quote, unquote, urlencode

from fastapi import APIRouter, Depends, Form, Query, Request, status
from fastapi.responses import HTMLResponse, RedirectResponse
from pydantic import BeforeValidator, StringConstraints, TypeAdapter, ValidationError
from sqlalchemy.orm import Session

from app.api import admin_auth
from app.api.admin_auth import AdminDep, check_csrf
from app.api.deps import SessionDep, SettingsDep
from app.api.errors import field_path
from app.api.params import DATASET_ID_MAX, DATASET_ID_PATTERN, DatasetIdPath
from app.models import Trajectory
from app.pages.admin import FLASH_COOKIE, set_flash
from app.schemas.crowd import SegmentIn
from app.services import admin_trajectories, gold
from app.services.admin_trajectories import TrajectoryDetail, YesNo
from app.services.errors import Invalid, NotFound
from app.settings import Settings
from app.web import templates
from planit.segments import Segment

router = APIRouter(prefix="/admin/trajectories", include_in_schema=False)

PER_PAGE = 50
MAX_PAGE = 100_000
#: Longest segments field the gold form accepts: 1000 segments (the most
#: ``PLANIT_CROWD_MAX_SEGMENTS`` allows) of about 60 characters each, with room to spare.
MAX_SEGMENTS_CHARS = 100_000
#: Most ticks on the timeline's time axis.
MAX_TICKS = 12

SEGMENT_LIST = TypeAdapter(list[SegmentIn])


def _blank_is_none(value: object) -> object:
    # The filter form's "any" option sends an empty value: no filter, not a 422.
    return None if value == "" else value


EnvironmentQuery = Annotated[
    Annotated[
        str,
        StringConstraints(min_length=1, max_length=DATASET_ID_MAX, pattern=DATASET_ID_PATTERN),
    ]
    | None,
    BeforeValidator(_blank_is_none),
    Query(),
]
YesNoQuery = Annotated[YesNo | None, BeforeValidator(_blank_is_none), Query()]
PageQuery = Annotated[int, Query(ge=1, le=MAX_PAGE)]


def _context(request: Request, admin: admin_auth.AdminUser, **values: object) -> dict[str, object]:
    return {"admin": admin, "csrf_token": admin_auth.csrf_token(request), **values}


@router.get("", response_class=HTMLResponse)
def trajectories_page(
    request: Request,
    admin: AdminDep,
    session: SessionDep,
    environment: EnvironmentQuery = None,
    labelled: YesNoQuery = None,
    gold_filter: Annotated[
        YesNo | None, BeforeValidator(_blank_is_none), Query(alias="gold")
    ] = None,
    rendered: YesNoQuery = None,
    page: PageQuery = 1,
) -> HTMLResponse:
    """Trajectories by id, ``PER_PAGE`` a page, filtered by room, labels, gold and video."""
    listing = admin_trajectories.list_trajectories(
        session,
        environment_id=environment,
        labelled=labelled,
        gold=gold_filter,
        rendered=rendered,
        page=page,
        per_page=PER_PAGE,
    )
    filters = {
        k: v
        for k, v in (
            ("environment", environment),
            ("labelled", labelled),
            ("gold", gold_filter),
            ("rendered", rendered),
        )
        if v is not None
    }
    return templates.TemplateResponse(
        request,
        "admin/trajectories.html",
        _context(
            request,
            admin,
            nav="trajectories",
            listing=listing,
            filters=filters,
            environments=admin_trajectories.environment_ids(session),
            query=lambda **extra: urlencode({**filters, **extra}),
        ),
    )


def _ticks(duration_s: float) -> list[float]:
    """Round times from 0 to ``duration_s``, at most ``MAX_TICKS`` of them."""
    raw = duration_s / MAX_TICKS
    magnitude = 10 ** math.floor(math.log10(raw)) if raw > 0 else 1.0
    step = next(m * magnitude for m in (1, 2, 5, 10) if m * magnitude >= raw)
    return [i * step for i in range(int(duration_s / step + 1e-9) + 1)]


def _detail_page(
    request: Request,
    admin: admin_auth.AdminUser,
    session: Session,
    settings: Settings,
    trajectory_id: str,
    *,
    error: str | None = None,
    status_code: int = status.HTTP_200_OK,
) -> HTMLResponse:
    detail: TrajectoryDetail = admin_trajectories.trajectory_detail(
        session, trajectory_id, fallback_fps=settings.video_fps
    )
    flash = request.cookies.get(FLASH_COOKIE)
    config = {
        "fps": detail.fps,
        "n_frames": detail.n_frames,
        "gold": [
            {"start_s": s.start_s, "end_s": s.end_s, "label": s.label} for s in detail.gold_segments
        ],
        "max_segments": settings.crowd_max_segments,
    }
    response = templates.TemplateResponse(
        request,
        "admin/trajectory.html",
        _context(
            request,
            admin,
            nav="trajectories",
            d=detail,
            config=config,
            ticks=_ticks(detail.duration_s),
            max_chars=MAX_SEGMENTS_CHARS,
            error=error,
            flash=unquote(flash)[:500] if flash else None,
        ),
        status_code=status_code,
    )
    if flash:
        response.delete_cookie(FLASH_COOKIE, path="/admin")
    return response


@router.get("/{trajectory_id}", response_class=HTMLResponse)
def trajectory_page(
    request: Request,
    trajectory_id: DatasetIdPath,
    admin: AdminDep,
    session: SessionDep,
    settings: SettingsDep,
) -> HTMLResponse:
    """The video, every submission's segments stacked under it, the scores and the gold editor."""
    return _detail_page(request, admin, session, settings, trajectory_id)


def parse_segments(text: str) -> list[Segment]:
    """The gold form's JSON (``[{"start_s", "end_s", "label"}, …]``) as segments.

    Invalid, naming the place (``segments[1].label``), if it is not such a list.
    """
    if not text.strip():
        raise Invalid("no segments were sent: mark at least one stretch", field="segments")
    try:
        parsed = SEGMENT_LIST.validate_json(text)
    except ValidationError as exc:
        first = exc.errors()[0]
        if first["type"] == "json_invalid":
            raise Invalid(
                f"the segments are not valid JSON: {first['msg']}", field="segments"
            ) from None
        where = field_path(("segments", *first["loc"]))
        raise Invalid(f"{where}: {first['msg']}", field=where) from None
    return [Segment(s.start_s, s.end_s, s.label.value) for s in parsed]


@router.post("/{trajectory_id}/gold", response_model=None, dependencies=[Depends(check_csrf)])
def set_gold(
    request: Request,
    trajectory_id: DatasetIdPath,
    admin: AdminDep,
    session: SessionDep,
    settings: SettingsDep,
    segments: Annotated[str, Form(max_length=MAX_SEGMENTS_CHARS)] = "",
) -> HTMLResponse | RedirectResponse:
    """The posted segments become the trajectory's gold, its annotators are rescored; 303 back.

    Segments the services refuse answer 422 with the page and the reason; 404 unknown.
    """
    if session.get(Trajectory, trajectory_id) is None:
        raise NotFound(f"trajectory {trajectory_id!r} does not exist")
    try:
        stored = gold.set_gold(
            session, trajectory_id, parse_segments(segments), settings, created_by=admin.name
        )
    except Invalid as exc:
        return _detail_page(
            request,
            admin,
            session,
            settings,
            trajectory_id,
            error=f"Not saved: {exc}",
            status_code=status.HTTP_422_UNPROCESSABLE_CONTENT,
        )
    return _back(
        trajectory_id,
        f"{trajectory_id} is gold with {len(stored)} segment(s) by {admin.name}; "
        "its annotators were rescored.",
        settings,
    )


@router.post("/{trajectory_id}/gold/remove", dependencies=[Depends(check_csrf)])
def remove_gold(
    trajectory_id: DatasetIdPath, admin: AdminDep, session: SessionDep, settings: SettingsDep
) -> RedirectResponse:
    """The trajectory is regular again, its annotators rescored without it; 303 back."""
    if session.get(Trajectory, trajectory_id) is None:
        raise NotFound(f"trajectory {trajectory_id!r} does not exist")
    removed = gold.remove_gold(session, trajectory_id)
    message = (
        f"{trajectory_id} is no longer gold ({removed} segment(s) removed by {admin.name}); "
        "its annotators were rescored."
        if removed
        else f"{trajectory_id} was not gold."
    )
    return _back(trajectory_id, message, settings)


def _back(trajectory_id: str, message: str, settings: Settings) -> RedirectResponse:
    response = RedirectResponse(
        f"/admin/trajectories/{quote(trajectory_id)}", status_code=status.HTTP_303_SEE_OTHER
    )
    set_flash(response, message, settings)
    return response
