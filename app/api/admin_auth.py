"""Who may use ``/admin``: logged-in admins, and forms that carry their CSRF token.

INTERFACE ONLY (being implemented on the ``admin-auth`` branch). Pages depend on
``AdminDep`` (the logged-in admin; an anonymous request is redirected to
``/admin/login?next=…``, or gets a 401 if it does not accept HTML), and every
state-changing form route adds ``dependencies=[Depends(check_csrf)]``; templates
put ``csrf_token(request)`` in a hidden ``csrf_token`` field.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Request


@dataclass(frozen=True)
class AdminUser:
    """A logged-in admin."""

    name: str


async def require_admin(request: Request) -> AdminUser:
    """The logged-in admin of this request; redirect to the login page (or 401) otherwise."""
    raise NotImplementedError


def csrf_token(request: Request) -> str:
    """The CSRF token of this request's admin session, for a form's hidden field."""
    raise NotImplementedError


async def check_csrf(request: Request) -> None:
    """Refuse (403) a form post whose ``csrf_token`` field is not this session's."""
    raise NotImplementedError


AdminDep = Annotated[AdminUser, Depends(require_admin)]
