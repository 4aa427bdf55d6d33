"""A fence around a Playwright page: every request off the server is aborted and recorded."""

from __future__ import annotations

from typing import TYPE_CHECKING
from urllib.parse import urlsplit

if TYPE_CHECKING:
    from playwright.sync_api import Page, Request, Route


class Fence:
    """Aborts and records every request whose origin is not the server's."""

    def __init__(self, page: Page, base_url: str) -> None:
        self.origin = _origin(base_url)
        self.blocked: list[str] = []
        self.errors: list[str] = []
        page.route("**/*", self._route)
        page.on("pageerror", lambda error: self.errors.append(str(error)))
        # Requests that routing does not see (workers, prefetches) are recorded too.
        page.on("request", self._seen)

    def _route(self, route: Route) -> None:
        url = route.request.url
        if _origin(url) == self.origin:
            route.continue_()
        else:
            self.blocked.append(url)
            route.abort()

    def _seen(self, request: Request) -> None:
        url = request.url
        outside = urlsplit(url).scheme in ("http", "https", "ws", "wss") and (
            _origin(url) != self.origin
        )
        if outside and url not in self.blocked:
            self.blocked.append(url)


def _origin(url: str) -> str:
    parts = urlsplit(url)
    return f"{parts.scheme}://{parts.netloc}"
