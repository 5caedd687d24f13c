"""POST /v1/trajectories/mcap: a robot log (MCAP) becomes an uploaded trajectory.

The body is spooled to a temporary file on disk (never held whole in memory while it arrives),
capped by PRISM_MAX_UPLOAD_BYTES in the BodyLimit middleware; reading and storing run in a worker
thread so a large log does not stall the event loop. The trajectory and the raw file commit in
one transaction: a rejected log leaves nothing behind.
"""

from __future__ import annotations

import hashlib
import json
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Annotated, Any

from fastapi import APIRouter, File, Form, Request, Response, UploadFile, status
from fastapi.concurrency import run_in_threadpool
from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from prism_core.errors import InputError
from prism_core.logs.convert import import_log
from prism_core.logs.errors import LogFormatError
from prism_core.scenarios import get_scenario
from prism_core.trajectory import Trajectory
from services.api.deps import SessionDep, WriteKey
from services.api.errors import responses
from services.api.mcap_schemas import LogSummaryOut, McapCreated
from services.api.strict_json import loads_strict
from services.api.views import trajectory_out
from services.store.models import LogFileRow, TrajectoryRow
from services.store.repo import add_trajectory

PATH = "/v1/trajectories/mcap"
router = APIRouter(tags=["trajectories"])
_COPY = 1 << 20

_ERRORS = responses()
_ERRORS[422]["content"]["application/json"].pop("example")  # OpenAPI: "example" or "examples"
_ERRORS[422]["content"]["application/json"]["examples"] = {
    "not_mcap": {"value": {"detail": "not an MCAP file: it does not start with the MCAP magic bytes"}},
    "no_channel": {
        "value": {"detail": "no usable channel: the log has no joint-state messages (…); found: …"}
    },
    "missing_joints": {"value": {"detail": "the log misses joints of the scenario: …"}},
}
_ERRORS[413]["content"]["application/json"]["example"] = {
    "detail": "request body exceeds the limit of 268435456 bytes"
}


@dataclass
class _Spooled:
    path: Path
    sha256: str
    size: int


@router.post(
    PATH,
    status_code=status.HTTP_201_CREATED,
    response_model=McapCreated,
    dependencies=[WriteKey],
    responses={**_ERRORS, 200: {"model": McapCreated, "description": "this trajectory was already stored"}},
    summary="Upload a robot log (MCAP, JSON or ROS 2 CDR) as a nominal trajectory",
)
async def upload_mcap(
    request: Request,
    session: SessionDep,
    response: Response,
    file: Annotated[UploadFile, File(description="the .mcap robot log")],
    scenario: Annotated[
        str, Form(min_length=1, max_length=64, description="scenario name, e.g. block_brake")
    ],
    scene: Annotated[
        str | None,
        Form(max_length=1_000_000, description="JSON object: the scene (non-robot state) of the run"),
    ] = None,
    rate_hz: Annotated[
        float | None, Form(description="resampling rate; default: the scenario's control rate")
    ] = None,
) -> McapCreated:
    tmp_dir = Path(request.app.state.settings.data_dir) / "tmp"
    spooled = await run_in_threadpool(_spool, file.file, tmp_dir)
    try:
        created, out = await run_in_threadpool(
            _ingest, session, spooled, _display_name(file.filename), scenario, scene, rate_hz
        )
    finally:
        spooled.path.unlink(missing_ok=True)
        await file.close()
    if not created:
        response.status_code = status.HTTP_200_OK
    return out


def _spool(src: IO[bytes], tmp_dir: Path) -> _Spooled:
    """Copy the upload to our own file (a path the MCAP reader can seek) while hashing it."""
    tmp_dir.mkdir(parents=True, exist_ok=True)
    digest = hashlib.sha256()
    size = 0
    with tempfile.NamedTemporaryFile("wb", dir=tmp_dir, suffix=".mcap", delete=False) as dst:
        try:
            while block := src.read(_COPY):
                digest.update(block)
                size += len(block)
                dst.write(block)
        except BaseException:
            Path(dst.name).unlink(missing_ok=True)  # e.g. disk full: leave no partial file
            raise
    return _Spooled(Path(dst.name), digest.hexdigest(), size)


def _ingest(
    session: Session,
    up: _Spooled,
    filename: str,
    scenario_name: str,
    scene_text: str | None,
    rate_hz: float | None,
) -> tuple[bool, McapCreated]:
    sc = get_scenario(scenario_name)  # unknown -> InputError naming the available ones
    scene = _scene(scene_text)
    try:
        traj, summary = import_log(up.path, sc, scene, rate_hz=rate_hz)
    except LogFormatError as exc:
        # name the client's file, not the server's temporary path
        raise LogFormatError(str(exc).replace(str(up.path), f"the upload '{filename}'")) from None
    sc.check_trajectory(traj)
    summary_dict = summary.to_dict()
    try:
        row, created = _store(session, traj, summary_dict, up, filename)
    except IntegrityError:
        # a concurrent upload of the same log committed first: answer as for a repeat
        session.rollback()
        row, created = _store(session, traj, summary_dict, up, filename)
    base = trajectory_out(session, row).model_dump()
    log = LogSummaryOut.from_summary(summary_dict, up.sha256, up.size)
    return created, McapCreated(**base, created=created, log=log)


def _store(
    session: Session, traj: Trajectory, summary: dict[str, Any], up: _Spooled, filename: str
) -> tuple[TrajectoryRow, bool]:
    """The trajectory and the raw file, committed together (or neither)."""
    row, created = add_trajectory(session, traj)
    known = session.scalar(select(LogFileRow.id).where(LogFileRow.sha256 == up.sha256))
    if known is None:
        session.add(
            LogFileRow(
                trajectory_id=row.id,
                sha256=up.sha256,
                filename=filename[:255],
                size=up.size,
                encoding=str(summary["encoding"]),
                summary=summary,
                data=up.path.read_bytes(),
            )
        )
    session.commit()
    return row, created


def _display_name(filename: str | None) -> str:
    """The client's file name as stored and shown: printable, at most 255 characters (a text
    column cannot hold NUL, and a name is only a label: the content hash identifies the file)."""
    name = "".join(ch for ch in (filename or "") if ch.isprintable())[:255]
    return name or "upload.mcap"


def _scene(text: str | None) -> dict[str, Any]:
    if text is None or not text.strip():
        return {}
    try:
        scene = loads_strict(text.encode())  # NaN / Infinity refused, as in every JSON body
    except json.JSONDecodeError as exc:
        raise InputError(f"scene is not valid JSON: {exc}") from None
    if not isinstance(scene, dict):
        raise InputError(f"scene must be a JSON object, got {type(scene).__name__}")
    return scene
