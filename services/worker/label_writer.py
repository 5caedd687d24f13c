"""Writing a chunk's labels on PostgreSQL as one JSON document.

``repo.insert_labels`` sends 13 typed arrays; psycopg builds those element by element in Python,
which cost ~0.1 s per 512-label chunk, as much as a block_brake chunk's labeling. Here the rows
are one ``json.dumps`` (C speed) that the server unpacks with ``json_to_recordset``. Same
insert-or-ignore on (state_id, dr_seed), same rowcount = labels that were new.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence

from sqlalchemy import text
from sqlalchemy.orm import Session

from prism_core.labels import Label
from services.store.models import utcnow
from services.store.repo import insert_labels, json_safe

_COLUMNS = (
    ("state_id", "int"),
    ("dr_seed", "bigint"),
    ("campaign_id", "int"),
    ("iteration", "int"),
    ("chunk_id", "int"),
    ("safe", "bool"),
    ("reason", "text"),
    ("decision_time", "float8"),
    ("steps", "int"),
    ("contact", "json"),
    ("margins", "json"),
    ("dr_factors", "json"),
    ("created_at", "timestamptz"),
)
_NAMES = ", ".join(c for c, _ in _COLUMNS)
_INSERT = text(
    f"INSERT INTO labels ({_NAMES}) SELECT {_NAMES} FROM json_to_recordset(CAST(:rows AS json)) "
    f"AS r({', '.join(f'{c} {t}' for c, t in _COLUMNS)}) ON CONFLICT (state_id, dr_seed) DO NOTHING"
)


def _float(x: float) -> float | str:
    # JSON has no NaN / inf; float8's input accepts them as text, as the array path stored them
    x = float(x)
    return x if math.isfinite(x) else str(x).replace("inf", "Infinity").replace("nan", "NaN")


def write_labels(
    session: Session, campaign_id: int, iteration: int, chunk_id: int, pairs: Sequence[tuple[int, Label]]
) -> int:
    """Insert-or-ignore the chunk's labels; returns how many were new (any dialect)."""
    if not pairs or session.get_bind().dialect.name != "postgresql":
        return insert_labels(session, campaign_id, iteration, chunk_id, pairs)
    now = utcnow().isoformat()
    rows = [
        {
            "state_id": state_id,
            "dr_seed": lab.dr_seed,
            "campaign_id": campaign_id,
            "iteration": iteration,
            "chunk_id": chunk_id,
            "safe": bool(lab.safe),
            "reason": str(lab.reason),
            "decision_time": _float(lab.decision_time),
            "steps": int(lab.steps),
            "contact": json_safe(list(lab.contact)) if lab.contact else None,
            "margins": json_safe({k: float(v) for k, v in lab.margins.items()}),
            "dr_factors": {k: float(v) for k, v in lab.dr_factors.items()},
            "created_at": now,
        }
        for state_id, lab in pairs
    ]
    return int(session.connection().execute(_INSERT, {"rows": json.dumps(rows)}).rowcount)
