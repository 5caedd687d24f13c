"""upload keys: every uploaded trajectory is named ``up:<sha40>``; campaign configs list uploads by key

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-16 20:40:00

Data only, no schema change. Log imports were keyed ``log:<sha256 of file + options>``; they
become upload keys, ``up:`` + the first 40 hex digits of that same hash, so
``TrajectoryKey.parse`` reads every upload. A campaign config's ``uploaded`` list held row ids as
text ("17"); it now holds the trajectories' keys. DR seeds hash the key, so a campaign that was
still running on uploads asks for its upload labels again under the new seeds (the old labels stay
stored); simulated trajectories and finished campaigns' rows are untouched. The downgrade restores
both spellings (a log key is recomputed from its ``log_imports`` row).
"""

import hashlib
import json
import re
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0007"
down_revision: str | None = "0006"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

_LOG_PREFIX, _UPLOAD_PREFIX, _DIGITS = "log:", "up:", 40


def _configs(conn: sa.Connection) -> list[tuple[int, dict]]:
    rows = conn.execute(sa.text("SELECT id, config FROM campaigns")).all()
    return [(cid, json.loads(cfg) if isinstance(cfg, str) else dict(cfg)) for cid, cfg in rows]


def _set_config(conn: sa.Connection, cid: int, config: dict) -> None:
    stmt = sa.text("UPDATE campaigns SET config = :c WHERE id = :i")
    conn.execute(stmt.bindparams(sa.bindparam("c", type_=sa.JSON)), {"c": config, "i": cid})


def upgrade() -> None:
    conn = op.get_bind()
    for tid, key in conn.execute(sa.text("SELECT id, key FROM trajectories WHERE key LIKE 'log:%'")).all():
        new = _UPLOAD_PREFIX + key[len(_LOG_PREFIX) : len(_LOG_PREFIX) + _DIGITS]
        conn.execute(sa.text("UPDATE trajectories SET key = :k WHERE id = :i"), {"k": new, "i": tid})
    keys = dict(conn.execute(sa.text("SELECT id, key FROM trajectories")).all())
    for cid, config in _configs(conn):
        uploaded = config.get("uploaded") or []
        if any(re.fullmatch(r"[0-9]+", u) for u in uploaded):
            config["uploaded"] = [keys.get(int(u), u) if u.isdigit() else u for u in uploaded]
            _set_config(conn, cid, config)


def downgrade() -> None:
    conn = op.get_bind()
    ids = {key: tid for tid, key in conn.execute(sa.text("SELECT id, key FROM trajectories")).all()}
    for cid, config in _configs(conn):
        uploaded = config.get("uploaded") or []
        if any(u in ids for u in uploaded):
            config["uploaded"] = [str(ids[u]) if u in ids else u for u in uploaded]
            _set_config(conn, cid, config)
    imports = conn.execute(
        sa.text(
            "SELECT i.trajectory_id, i.options, f.sha256 FROM log_imports i "
            "JOIN log_files f ON f.id = i.log_file_id"
        )
    ).all()
    for tid, options, sha in imports:
        opts = json.loads(options) if isinstance(options, str) else dict(options)
        text = json.dumps({"file": sha, **opts}, sort_keys=True, separators=(",", ":"))
        key = _LOG_PREFIX + hashlib.sha256(text.encode()).hexdigest()
        conn.execute(sa.text("UPDATE trajectories SET key = :k WHERE id = :i"), {"k": key, "i": tid})
