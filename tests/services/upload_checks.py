"""What every log upload test checks of the database: rows counted, and the invariant that no
trajectory from a log exists without its file (and no file or link without a trajectory)."""

from __future__ import annotations

import hashlib

from sqlalchemy import func, select

from services.store.db import make_engine, session_factory
from services.store.models import LogFilePartRow, LogFileRow, LogImportRow, TrajectoryRow


def counts(db_url: str) -> tuple[int, int, int, int]:
    """(trajectories, log files, log imports, file parts)."""
    engine = make_engine(db_url)
    with session_factory(engine)() as s:
        out = tuple(
            int(s.scalar(select(func.count()).select_from(m)) or 0)
            for m in (TrajectoryRow, LogFileRow, LogImportRow, LogFilePartRow)
        )
    engine.dispose()
    return out  # type: ignore[return-value]


def stored_file(db_url: str, sha256: str) -> bytes:
    engine = make_engine(db_url)
    with session_factory(engine)() as s:
        file_id = s.scalar(select(LogFileRow.id).where(LogFileRow.sha256 == sha256))
        assert file_id is not None, "no log_files row for this upload"
        parts = s.scalars(
            select(LogFilePartRow.data)
            .where(LogFilePartRow.log_file_id == file_id)
            .order_by(LogFilePartRow.part)
        )
        data = b"".join(parts)
    engine.dispose()
    return data


def check_log_invariant(db_url: str) -> None:
    """Every trajectory made from a log has exactly one import row, whose file is stored whole
    (its parts hash to its sha256); every file and import row belongs to a trajectory."""
    engine = make_engine(db_url)
    with session_factory(engine)() as s:
        # a trajectory made from a log carries the log's summary (its key is an upload key like any)
        rows = s.execute(select(TrajectoryRow.id, TrajectoryRow.meta)).all()
        logs = [t for t, meta in rows if "log" in ((meta or {}).get("extra") or {})]
        imports = s.execute(select(LogImportRow.trajectory_id, LogImportRow.log_file_id)).all()
        by_traj: dict[int, list[int]] = {}
        for t, f in imports:
            by_traj.setdefault(t, []).append(f)
        for t in logs:
            assert len(by_traj.get(t, [])) == 1, (
                f"trajectory {t} from a log has {len(by_traj.get(t, []))} import rows"
            )
        trajectories = set(s.scalars(select(TrajectoryRow.id)).all())
        assert set(by_traj) <= trajectories, "an import row without its trajectory"
        files = s.execute(select(LogFileRow.id, LogFileRow.sha256, LogFileRow.size)).all()
        used = {f for fs in by_traj.values() for f in fs}
        for file_id, sha, size in files:
            assert file_id in used, f"log file {file_id} belongs to no trajectory"
            parts = s.scalars(
                select(LogFilePartRow.data)
                .where(LogFilePartRow.log_file_id == file_id)
                .order_by(LogFilePartRow.part)
            )
            data = b"".join(parts)
            assert len(data) == size and hashlib.sha256(data).hexdigest() == sha, (
                f"log file {file_id} is not whole"
            )
        assert used <= {f for f, _, _ in files}, "an import row without its file"
    engine.dispose()
