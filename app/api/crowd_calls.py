"""One dependency per hot crowd route: its rate limits, forgery check, settings and token.

Every label takes a hand-out, a submission and a fifth of a session start
(docs/load.md). FastAPI solves each dependency of a route on every request,
and a few small ones cost more than one doing their work in a row, so these
routes take a single dependency each. It applies what the separate ones did,
in the same order: the rate limits (429), then for posts the forgery check of
:func:`app.api.csrf.check_json_post` (403, 415); the body is validated after.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Request

from app.api.csrf import check_json_post
from app.api.deps import session_token
from app.api.limits import limit_handouts, limit_starts, limit_submissions
from app.settings import Settings


@dataclass(frozen=True)
class CrowdCall:
    """A crowd API call past its limits: the settings and the caller's session token
    (unchecked; ``annotators.authenticate`` checks it)."""

    settings: Settings
    token: str | None


def _settings(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


async def handout_call(request: Request) -> CrowdCall:
    """``GET /api/v1/crowd/progress``: the hand-out limits, then the call."""
    await limit_handouts(request)
    return CrowdCall(_settings(request), await session_token(request))


async def submission_call(request: Request) -> CrowdCall:
    """``POST /api/v1/labels``: the submission limits and the forgery check, then the call."""
    await limit_submissions(request)
    settings = _settings(request)
    await check_json_post(request, settings)
    return CrowdCall(settings, await session_token(request))


async def start_call(request: Request) -> Settings:
    """``POST /api/v1/crowd/sessions``: the start limit and the forgery check; the settings."""
    await limit_starts(request)
    settings = _settings(request)
    await check_json_post(request, settings)
    return settings


HandoutCallDep = Annotated[CrowdCall, Depends(handout_call)]
SubmissionCallDep = Annotated[CrowdCall, Depends(submission_call)]
StartCallDep = Annotated[Settings, Depends(start_call)]
