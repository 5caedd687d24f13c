"""Error bodies: every 4xx is JSON {"detail": ...} naming the problem; declared on each route."""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from prism_core.errors import PrismError
from services.api.schemas import ErrorBody

_TEXT = {
    400: "malformed request",
    401: "missing or unknown API key",
    403: "the API key lacks the scope",
    404: "no such resource",
    409: "the resource is not in a state that allows this",
    413: "request body larger than the configured limit",
    422: "the body or a parameter failed validation",
}


def responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI entries for the error codes a route can answer (401/403/413/422 always can)."""
    every = {401, 403, 413, 422, *codes}
    return {
        c: {
            "model": ErrorBody,
            "description": _TEXT[c],
            "content": {"application/json": {"example": {"detail": _TEXT[c]}}},
        }
        for c in sorted(every)
    }


class NotFound(PrismError):
    pass


class Conflict(PrismError):
    pass


def install(app: FastAPI) -> None:
    @app.exception_handler(NotFound)
    async def _nf(_: Request, exc: NotFound) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=404)

    @app.exception_handler(Conflict)
    async def _cf(_: Request, exc: Conflict) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=409)

    @app.exception_handler(PrismError)
    async def _pe(_: Request, exc: PrismError) -> JSONResponse:
        # InputError and friends: the user's data is wrong, never a server fault
        return JSONResponse({"detail": str(exc)}, status_code=422)

    @app.exception_handler(RequestValidationError)
    async def _rv(_: Request, exc: RequestValidationError) -> JSONResponse:
        errs = [
            {"loc": list(e.get("loc", ())), "msg": e.get("msg", ""), "type": e.get("type", "")}
            for e in exc.errors()
        ]
        return JSONResponse({"detail": errs}, status_code=422)
