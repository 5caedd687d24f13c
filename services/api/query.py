"""Unknown query parameters are refused (422 naming them), as unknown body fields are.

FastAPI ignores a query parameter a route does not declare, so ``?limt=5`` would silently answer
the default page; the OpenAPI schema states each route's parameters, and the contract test holds
the API to it. An app-wide dependency, checking the ``/v1`` routes.
"""

from __future__ import annotations

from fastapi import Request
from fastapi.dependencies.models import Dependant
from fastapi.exceptions import RequestValidationError
from fastapi.routing import APIRoute


def _declared(route: APIRoute) -> frozenset[str]:
    cached = getattr(route, "_prism_query_names", None)
    if cached is None:
        cached = frozenset(_names(route.dependant))
        route._prism_query_names = cached  # type: ignore[attr-defined]
    return cached


def _names(dep: Dependant) -> set[str]:
    """Query parameter names of a dependant and its sub-dependencies."""
    out = {p.alias for p in dep.query_params}
    for sub in dep.dependencies:
        out |= _names(sub)
    return out


async def reject_unknown_query(request: Request) -> None:
    route = request.scope.get("route")
    if not isinstance(route, APIRoute) or not request.query_params or not request.url.path.startswith("/v1/"):
        return  # the /v1 API only: the dashboard's pages are not held to the OpenAPI schema
    unknown = [k for k in request.query_params if k not in _declared(route)]
    if unknown:
        raise RequestValidationError(
            [
                {
                    "type": "extra_forbidden",
                    "loc": ("query", k),
                    "msg": "unknown query parameter",
                    "input": None,
                }
                for k in dict.fromkeys(unknown)
            ]
        )
