"""/v1/whoami: the scopes of the caller's key (the dashboard hides what the key may not do)."""

from __future__ import annotations

import hmac
from typing import Annotated

from fastapi import APIRouter, Depends, Request
from fastapi.security import HTTPAuthorizationCredentials
from pydantic import BaseModel

from services.api.deps import ReadKey, bearer
from services.api.errors import responses

router = APIRouter(prefix="/v1", tags=["health"])


class WhoAmI(BaseModel):
    scopes: list[str]


@router.get("/whoami", response_model=WhoAmI, dependencies=[ReadKey], responses=responses())
def whoami(request: Request, cred: Annotated[HTTPAuthorizationCredentials, Depends(bearer)]) -> WhoAmI:
    keys: dict[str, frozenset[str]] = request.app.state.api_keys
    given = cred.credentials.encode("utf-8", "surrogateescape")
    scopes = next((s for k, s in keys.items() if hmac.compare_digest(k.encode(), given)), frozenset())
    return WhoAmI(scopes=sorted(scopes))
