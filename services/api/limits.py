"""Request size limit as plain ASGI middleware: rejects with 413 before the body is parsed.

Paths in ``overrides`` (the MCAP uploads) get their own, larger limit; a key ``*SUFFIX`` covers
every path ending in SUFFIX (``*/score/mcap`` for any campaign).
"""

from __future__ import annotations

import json
from typing import Any

from fastapi import HTTPException

Scope = dict[str, Any]


class BodyLimit:
    def __init__(self, app: Any, max_bytes: int, overrides: dict[str, int] | None = None) -> None:
        self.app = app
        self.max_bytes = max_bytes
        self.overrides = dict(overrides or {})

    def _limit(self, path: str) -> int:
        if path in self.overrides:
            return self.overrides[path]
        for key, limit in self.overrides.items():
            if key.startswith("*") and path.endswith(key[1:]):
                return limit
        return self.max_bytes

    async def __call__(self, scope: Scope, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit = self._limit(scope.get("path", ""))
        headers = dict(scope.get("headers") or [])
        declared = headers.get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > limit:
            await self._reject(send, limit)
            return
        seen = 0

        async def counted() -> dict[str, Any]:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > limit:
                    raise _TooLarge(limit)
            return message

        try:
            await self.app(scope, counted, send)
        except _TooLarge:
            await self._reject(send, limit)

    async def _reject(self, send: Any, limit: int) -> None:
        body = json.dumps({"detail": too_large(limit)}).encode()
        await send(
            {
                "type": "http.response.start",
                "status": 413,
                "headers": [
                    (b"content-type", b"application/json"),
                    (b"content-length", str(len(body)).encode()),
                ],
            }
        )
        await send({"type": "http.response.body", "body": body})


def too_large(limit: int) -> str:
    return f"request body exceeds the limit of {limit} bytes"


class _TooLarge(HTTPException):
    # an HTTPException, so FastAPI's body parsing (JSON or multipart) re-raises it as a 413
    # instead of turning it into a 400 "error parsing the body"
    def __init__(self, limit: int) -> None:
        super().__init__(413, too_large(limit))
