"""Paging shared by the list routes: limit/offset, and keyset (``after_id``) for labels.

Keyset paging is the fast path: a page is the next ``limit`` rows of an index after the last id
seen, so page 1000 costs what page 1 costs. ``offset`` still works, but the database walks past
every skipped row.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Query
from pydantic import BaseModel


class PageParams(BaseModel):
    limit: int
    offset: int


# async: a dependency this small runs on the event loop instead of costing a threadpool hop
async def page_params(
    limit: Annotated[int, Query(ge=1, le=1000, description="items per page")] = 100,
    offset: Annotated[int, Query(ge=0, le=2**62, description="items to skip")] = 0,
) -> PageParams:
    return PageParams(limit=limit, offset=offset)


PageDep = Annotated[PageParams, Depends(page_params)]


AfterId = Annotated[
    int | None,
    Query(
        ge=0,
        le=2**31 - 1,
        description="keyset paging: only items with a larger id (pass the previous page's next_after_id)",
    ),
]
