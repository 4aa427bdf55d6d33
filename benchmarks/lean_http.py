"""A minimal HTTP/1.1 keep-alive client for the load generator, on asyncio streams.

httpx costs the load generator about 5 ms of CPU per request on this machine,
about half of what the server spends on a whole label, and the generator
shares the server's two cores: it measured itself as much as the server. This
client does only what the annotator sequence needs (GET and POST with a JSON
body over one keep-alive connection, ``Content-Length`` or chunked answers)
and costs a fraction of that (``load_crowd.py --client httpx`` compares).
"""

from __future__ import annotations

import asyncio
import json
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlsplit


class LeanHTTPError(Exception):
    """The connection failed or the answer was not HTTP/1.1 as expected."""


@dataclass
class LeanResponse:
    status_code: int
    headers: dict[str, str]  # names lower-cased
    content: bytes

    def json(self) -> Any:
        return json.loads(self.content)


class LeanConnection:
    """One keep-alive connection to ``base_url`` (``http://host:port``); one request at a time."""

    def __init__(self, base_url: str, timeout: float) -> None:
        parts = urlsplit(base_url)
        if parts.scheme != "http" or parts.hostname is None:
            raise ValueError(f"only http://host:port URLs are supported, not {base_url!r}")
        self.host = parts.hostname
        self.port = parts.port or 80
        self.timeout = timeout
        self._host_header = f"{self.host}:{self.port}"
        self._reader: asyncio.StreamReader | None = None
        self._writer: asyncio.StreamWriter | None = None

    async def _connect(self) -> tuple[asyncio.StreamReader, asyncio.StreamWriter]:
        if self._reader is None or self._writer is None or self._writer.is_closing():
            self._reader, self._writer = await asyncio.open_connection(self.host, self.port)
        return self._reader, self._writer

    async def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._reader = self._writer = None

    async def request(
        self,
        method: str,
        path: str,
        *,
        json_body: object = None,
        headers: dict[str, str] | None = None,
    ) -> LeanResponse:
        """Send one request and read its whole answer; LeanHTTPError on any failure."""
        try:
            return await asyncio.wait_for(
                self._request(method, path, json_body, headers), self.timeout
            )
        except (OSError, asyncio.IncompleteReadError, TimeoutError, ValueError) as exc:
            await self.close()
            raise LeanHTTPError(f"{type(exc).__name__}: {exc}") from exc

    async def _request(
        self, method: str, path: str, json_body: object, headers: dict[str, str] | None
    ) -> LeanResponse:
        reader, writer = await self._connect()
        body = b"" if json_body is None else json.dumps(json_body).encode()
        lines = [f"{method} {path} HTTP/1.1", f"Host: {self._host_header}"]
        if json_body is not None:
            lines += ["Content-Type: application/json", f"Content-Length: {len(body)}"]
        lines += [f"{k}: {v}" for k, v in (headers or {}).items()]
        writer.write(("\r\n".join(lines) + "\r\n\r\n").encode("latin-1") + body)
        await writer.drain()
        head = await reader.readuntil(b"\r\n\r\n")
        status_line, *header_lines = head.decode("latin-1").split("\r\n")
        version, code, *_ = status_line.split(" ", 2)
        if not version.startswith("HTTP/1."):
            raise ValueError(f"not an HTTP/1.x answer: {status_line!r}")
        answer_headers: dict[str, str] = {}
        for line in header_lines:
            if line:
                name, _, value = line.partition(":")
                answer_headers[name.strip().lower()] = value.strip()
        if answer_headers.get("transfer-encoding", "").lower() == "chunked":
            content = await _read_chunked(reader)
        else:
            content = await reader.readexactly(int(answer_headers.get("content-length", "0")))
        if answer_headers.get("connection", "").lower() == "close":
            await self.close()
        return LeanResponse(int(code), answer_headers, content)


async def _read_chunked(reader: asyncio.StreamReader) -> bytes:
    chunks: list[bytes] = []
    while True:
        size = int((await reader.readuntil(b"\r\n")).split(b";")[0], 16)
        if size == 0:
            await reader.readuntil(b"\r\n")  # no trailers expected
            return b"".join(chunks)
        chunks.append(await reader.readexactly(size))
        await reader.readexactly(2)
