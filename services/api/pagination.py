"""Paging shared by the list routes: limit/offset, and keyset (``after_id``) for labels.

Keyset paging is the fast path: a page is the next ``limit`` rows of an index after the last id
seen, so page 1000 costs what page 1 costs. ``offset`` still works, but the database walks past
every skipped row.

The largest ``limit`` is ``PRISM_PAGE_LIMIT_MAX``: a larger one is a 422 naming it, and the OpenAPI
schema states it (``state_page_limit``), so clients and the contract test see the same bound.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import Depends, FastAPI, Query, Request
from fastapi.exceptions import RequestValidationError
from pydantic import BaseModel


class PageParams(BaseModel):
    limit: int
    offset: int


# async: a dependency this small runs on the event loop instead of costing a threadpool hop
async def page_params(
    request: Request,
    # no `le`: the bound is a setting, checked below and written into the schema by state_page_limit
    limit: Annotated[int, Query(ge=1, description="items per page")] = 100,
    offset: Annotated[int, Query(ge=0, le=2**62, description="items to skip")] = 0,
) -> PageParams:
    most: int = request.app.state.settings.page_limit_max
    if limit > most:
        raise RequestValidationError(
            [
                {
                    "type": "less_than_equal",
                    "loc": ("query", "limit"),
                    "msg": f"Input should be less than or equal to {most} (PRISM_PAGE_LIMIT_MAX)",
                    "input": limit,
                    "ctx": {"le": most},
                }
            ]
        )
    return PageParams(limit=limit, offset=offset)


PageDep = Annotated[PageParams, Depends(page_params)]


def state_page_limit(app: FastAPI, most: int) -> None:
    """Write ``most`` as the maximum of every page's ``limit`` into the app's OpenAPI schema."""
    build = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is not None:  # built once, then cached by FastAPI
            return app.openapi_schema
        schema = build()
        for item in schema.get("paths", {}).values():
            for op in item.values():
                for param in op.get("parameters", []) if isinstance(op, dict) else []:
                    if param.get("in") == "query" and param.get("name") == "limit":
                        param["schema"]["maximum"] = most
        return schema

    app.openapi = openapi  # type: ignore[method-assign]


AfterId = Annotated[
    int | None,
    Query(
        ge=0,
        le=2**31 - 1,
        description="keyset paging: only items with a larger id (pass the previous page's next_after_id)",
    ),
]
