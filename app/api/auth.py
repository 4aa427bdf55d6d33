"""Who may call the research API: API keys, open reads and rate limits.

INTERFACE ONLY (being implemented on the ``keys`` branch): routes depend on
``ReadAccess`` (open by default, a key is optional) or ``KeyRequired`` (401
without a valid key). Both apply the caller's rate limit (429 + Retry-After).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Request


@dataclass(frozen=True)
class ApiCaller:
    """A caller that presented a valid, unrevoked key."""

    key_id: int
    name: str


async def read_access(request: Request) -> ApiCaller | None:
    """The caller of a read route: a key holder, or ``None`` when reads are open."""
    raise NotImplementedError


async def key_required(request: Request) -> ApiCaller:
    """The caller of a keyed route; 401 without a valid key."""
    raise NotImplementedError


ReadAccess = Annotated[ApiCaller | None, Depends(read_access)]
KeyRequired = Annotated[ApiCaller, Depends(key_required)]
