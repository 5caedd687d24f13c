"""Helpers every repository module shares: the dialect's INSERT and JSON-safe values."""

from __future__ import annotations

import math
from typing import Any

from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.orm import Session


def dialect_insert(session: Session, table: Any) -> Any:
    """The INSERT of the session's dialect: both spell ON CONFLICT, generic SQL does not."""
    dialect = session.get_bind().dialect.name
    return (postgresql if dialect == "postgresql" else sqlite).insert(table)


def json_safe(obj: Any) -> Any:
    """NaN / inf -> None, tuples -> lists: PostgreSQL's JSON rejects non-finite numbers."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if hasattr(obj, "item") and callable(obj.item):  # numpy scalars
        return json_safe(obj.item())
    return obj
