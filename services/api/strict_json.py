"""Request bodies are RFC 8259 JSON: NaN and Infinity are refused where the body is parsed.

Python's json module accepts the tokens NaN, Infinity and -Infinity (and reads 1e999 as inf), so
without this a number the database cannot store (PostgreSQL's JSON has no NaN) or a training
setting that poisons a monitor would travel all the way to a 500. (Strings that end up in text
columns say in their schema that they hold no NUL character, which PostgreSQL's text refuses.)
Every router uses ``StrictJsonRoute``; a refused body answers 422 naming the problem, and a body
that is not UTF-8 answers 400.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Coroutine
from typing import Any

from fastapi import HTTPException, Request, Response
from fastapi.routing import APIRoute


def _refuse_constant(token: str) -> Any:
    # json passes only the token; FastAPI turns a JSONDecodeError into a 422 "json_invalid"
    raise json.JSONDecodeError(f"{token} is not a JSON number (JSON has no NaN or Infinity)", token, 0)


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):  # 1e999 parses to inf
        raise json.JSONDecodeError(f"{text} overflows a 64-bit float", text, 0)
    return value


def loads_strict(body: bytes) -> Any:
    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError as exc:
        where = f"{exc.reason} at byte {exc.start}"
        raise HTTPException(400, f"the request body is not UTF-8 encoded JSON: {where}") from None
    return json.loads(text, parse_constant=_refuse_constant, parse_float=_finite_float)


class StrictJsonRequest(Request):
    async def json(self) -> Any:
        if not hasattr(self, "_json"):
            self._json = loads_strict(await self.body())
        return self._json


class StrictJsonRoute(APIRoute):
    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()

        async def strict(request: Request) -> Response:
            return await handler(StrictJsonRequest(request.scope, request.receive))

        return strict
