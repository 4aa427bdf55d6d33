"""``/admin/models``: learned model versions: list, one version, two compared, make current,
evaluate (issue 13; docs/admin-pages.md, "Model versions").

Every route needs a logged-in admin (``AdminDep``); the two actions are form
posts checked for the session's CSRF token, answered with a 303 back to the
version's page and a one-shot flash message. Errors are the app's JSON errors
(404 unknown version, 409 a version never published).
"""

from __future__ import annotations

from typing import Annotated
from urllib.parse import unquote

from fastapi import APIRouter, Depends, Query, Request, status
from fastapi.responses import HTMLResponse, RedirectResponse
from sqlalchemy import select
from sqlalchemy.orm import Session

from app.api import admin_auth
from app.api.admin_auth import AdminDep, check_csrf
from app.api.deps import SessionDep, SettingsDep
from app.api.heatmaps import heatmap_out
from app.api.models import version_out
from app.api.params import MAX_ROW_ID, RowIdPath
from app.models import Job, JobStatus, ModelVersion
from app.pages.admin import FLASH_COOKIE, MAX_PAGE, set_flash
from app.pages.charts import trace_svg
from app.pages.models import MAX_GALLERY_ROOMS
from app.schemas.models import HeatmapOut
from app.services import model_versions, room_maps
from app.services.model_evaluation import SPLITS
from app.services.model_versions import EVALUATE_KIND, PARAMETER_FIELDS
from app.settings import Settings
from app.web import templates

router = APIRouter(prefix="/admin/models", include_in_schema=False)

VERSIONS_PER_PAGE = 50
#: Versions offered by the compare form's selects (newest first).
COMPARE_CHOICES = 200
#: The published pictures, in the order and with the titles of /models.
HEATMAP_KINDS: tuple[tuple[str, str], ...] = (
    ("activity_heatmap", "Each activity, seen from above"),
    ("edge_curve", "Edge preferences"),
    ("cost_map", "Rooms"),
)

PageQuery = Annotated[int, Query(ge=1, le=MAX_PAGE)]
VersionQuery = Annotated[int, Query(ge=1, le=MAX_ROW_ID)]


def _render(
    request: Request, admin: admin_auth.AdminUser, template: str, **values: object
) -> HTMLResponse:
    flash = request.cookies.get(FLASH_COOKIE)
    response = templates.TemplateResponse(
        request,
        template,
        {
            "admin": admin,
            "csrf_token": admin_auth.csrf_token(request),
            "nav": "models",
            "flash": unquote(flash)[:500] if flash else None,
            "fields": PARAMETER_FIELDS,
            "splits": SPLITS,
            "heatmap_kinds": HEATMAP_KINDS,
            **values,
        },
    )
    if flash:
        response.delete_cookie(FLASH_COOKIE, path="/admin")
    return response


def _redirect(version_id: int, message: str, settings: Settings) -> RedirectResponse:
    response = RedirectResponse(
        f"/admin/models/{version_id}", status_code=status.HTTP_303_SEE_OTHER
    )
    set_flash(response, message, settings)
    return response


def _pictures(session: Session, version: ModelVersion) -> list[HeatmapOut]:
    """The version's own pictures and the cost maps of the rooms /models shows."""
    rooms = room_maps.gallery(session, version, MAX_GALLERY_ROOMS)
    return version_out(session, version).heatmaps + [heatmap_out(p) for p in rooms]


def _side_by_side(
    session: Session, versions: dict[str, ModelVersion]
) -> dict[str, dict[tuple[str, str], HeatmapOut]]:
    """Per side, its pictures by (kind, key): its own, and the cost maps of the same rooms
    for both (a's gallery first, then b's, at most the gallery's size), so each room's row
    has both sides' maps wherever a version is published."""
    rooms: list[str] = []
    for version in versions.values():
        for _, key, _ in room_maps.gallery(session, version, MAX_GALLERY_ROOMS):
            if key not in rooms:
                rooms.append(key)
    rooms = rooms[:MAX_GALLERY_ROOMS]
    sides = {}
    for side, version in versions.items():
        pictures = {(h.kind, h.key): h for h in version_out(session, version).heatmaps}
        if version.published_at is not None:
            for key in rooms:
                picture = room_maps.cost_map_picture(version.id, key)
                pictures[picture[:2]] = heatmap_out(picture)
        sides[side] = pictures
    return sides


def _pending_evaluation(session: Session, version_id: int) -> Job | None:
    return session.scalars(
        select(Job).where(
            Job.kind == EVALUATE_KIND,
            Job.lock_key == f"{EVALUATE_KIND}:{version_id}",
            Job.status.in_([JobStatus.queued, JobStatus.running]),
        )
    ).first()


@router.get("", response_class=HTMLResponse)
def models_page(
    request: Request, admin: AdminDep, session: SessionDep, page: PageQuery = 1
) -> HTMLResponse:
    """Every version, newest first, ``VERSIONS_PER_PAGE`` a page, and the compare form."""
    listing = model_versions.list_versions(session, page=page, per_page=VERSIONS_PER_PAGE)
    choices = model_versions.version_ids(session, limit=COMPARE_CHOICES)
    return _render(
        request,
        admin,
        "admin/models.html",
        listing=listing,
        choices=choices,
        default_a=choices[1] if len(choices) > 1 else None,
        default_b=choices[0] if choices else None,
    )


@router.get("/compare", response_class=HTMLResponse)
def compare_page(
    request: Request, admin: AdminDep, session: SessionDep, a: VersionQuery, b: VersionQuery
) -> HTMLResponse:
    """Versions ``a`` and ``b`` side by side; 404 if either does not exist."""
    versions = {
        "a": model_versions.get_version(session, a),
        "b": model_versions.get_version(session, b),
    }
    params = {k: model_versions.read_params(v) for k, v in versions.items()}
    tables = {k: model_versions.parameter_table(p) if p else None for k, p in params.items()}
    diffs = (
        model_versions.compare_parameters(tables["a"], tables["b"])
        if tables["a"] is not None and tables["b"] is not None
        else None
    )
    heatmaps = _side_by_side(session, versions)
    keys = {
        kind: sorted({key for h in heatmaps.values() for (k, key) in h if k == kind})
        for kind, _ in HEATMAP_KINDS
    }
    trace = trace_svg(
        [(f"version {v.id} ({k})", v.log_likelihood_trace) for k, v in versions.items()],
        title=f"Log-likelihood traces of versions {a} and {b}",
    )
    return _render(
        request,
        admin,
        "admin/model_compare.html",
        versions=versions,
        diffs=diffs,
        trace=trace,
        heatmaps=heatmaps,
        heatmap_keys=keys,
        only_a=model_versions.annotators_used(session, a, not_in=b),
        only_b=model_versions.annotators_used(session, b, not_in=a),
        both=model_versions.annotators_in_both(session, a, b),
    )


@router.get("/{version_id}", response_class=HTMLResponse)
def model_page(
    request: Request, admin: AdminDep, session: SessionDep, version_id: RowIdPath
) -> HTMLResponse:
    """One version: parameters, trace plot, heatmaps, settings, metrics, labels and annotators."""
    version = model_versions.get_version(session, version_id)
    params = model_versions.read_params(version)
    return _render(
        request,
        admin,
        "admin/model.html",
        version=version,
        table=model_versions.parameter_table(params) if params else None,
        trace=trace_svg(
            [(f"version {version.id}", version.log_likelihood_trace)],
            title=f"Log-likelihood trace of version {version.id}",
        ),
        heatmaps=_pictures(session, version),
        annotators=model_versions.annotators_used(session, version.id),
        pending=_pending_evaluation(session, version.id),
    )


@router.post("/{version_id}/make-current", dependencies=[Depends(check_csrf)])
def make_current(
    version_id: RowIdPath, admin: AdminDep, session: SessionDep, settings: SettingsDep
) -> RedirectResponse:
    """Switch the current version to this one; 404 unknown, 409 never published."""
    was_current = session.scalar(
        select(ModelVersion.is_current).where(ModelVersion.id == version_id)
    )
    version = model_versions.make_current(session, version_id)
    if was_current:
        return _redirect(
            version.id, f"Version {version.id} is already the current model.", settings
        )
    return _redirect(
        version.id, f"Version {version.id} made the current model by {admin.name}.", settings
    )


@router.post("/{version_id}/evaluate", dependencies=[Depends(check_csrf)])
def evaluate(
    version_id: RowIdPath, admin: AdminDep, session: SessionDep, settings: SettingsDep
) -> RedirectResponse:
    """Queue an ``evaluate_model`` job for this version; 404 unknown."""
    job_id = model_versions.request_evaluation(session, version_id)
    if job_id is None:
        return _redirect(
            version_id, f"An evaluation of version {version_id} is already queued.", settings
        )
    return _redirect(
        version_id, f"Evaluation of version {version_id} queued as job {job_id}.", settings
    )
