"""Fuzzing the MCAP log reader: on any input it returns a valid RobotLog or raises LogFormatError."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from logs_fixtures import (
    NAMES,
    T0_NS,
    joint_msgs,
    json_mcap,
    make_log,
    mcap_bytes,
    odom_msgs,
    ros_joint_state,
    ros_mcap,
)
from mcap.writer import CompressionType

from prism_core.logs import LogFormatError, RobotLog, read_mcap
from prism_core.logs import schema as S
from prism_core.logs.container import MAGIC


def _plain_files() -> dict[str, bytes]:
    """Uncompressed files without checksums: flipped bytes reach the JSON and CDR decoders."""
    t = [T0_NS + i * 20_000_000 for i in range(30)]
    js = json_mcap(
        {"/joint_states": (S.JOINT_STATE, joint_msgs(n=30)), "/odom": (S.ODOMETRY, odom_msgs(n=30))},
        compression=CompressionType.NONE,
        crcs=False,
    )
    ros = ros_mcap(
        [
            ("/joint_states", S.ROS_JOINT_STATE, ti, ros_joint_state(ti, list(NAMES), [0.1] * 3, [0.0] * 3))
            for ti in t
        ],
        compression=CompressionType.NONE,
        crcs=False,
    )
    return {"json-plain": js, "ros2-plain": ros}


VALID = {enc: mcap_bytes(make_log(n=60, rate=50.0), enc) for enc in ("json", "ros2")} | _plain_files()
FUZZ = settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)


def parse(data: bytes) -> RobotLog | None:
    """Read as an upload would (scenario joints and rate) and check whatever comes out."""
    try:
        read_mcap(data)  # all joints, the file's own rate
    except LogFormatError as exc:
        assert str(exc)
    try:
        log = read_mcap(data, joint_names=list(NAMES), rate_hz=50.0, min_duration=0.2)
    except LogFormatError as exc:
        assert str(exc)  # a message, never an empty error
        return None
    s = log.states
    for arr in (s.time, s.joint_pos, s.joint_vel, s.base_pos, s.base_quat, s.base_linvel, s.base_angvel):
        assert np.isfinite(arr).all()
    assert len(s) >= 2 and np.all(np.diff(s.time) > 0)
    assert s.joint_pos.shape == (len(s), len(NAMES))
    np.testing.assert_allclose(np.linalg.norm(s.base_quat, axis=1), 1.0, atol=1e-9)
    return log


@FUZZ
@given(st.binary(max_size=4096))
def test_random_bytes(data: bytes) -> None:
    assert parse(data) is None


@FUZZ
@given(st.binary(max_size=4096))
def test_random_bytes_after_the_magic(tail: bytes) -> None:
    parse(MAGIC + tail)


@FUZZ
@given(st.sampled_from(sorted(VALID)), st.data())
def test_truncations(encoding: str, data: st.DataObject) -> None:
    valid = VALID[encoding]
    cut = data.draw(st.integers(0, len(valid) - 1))
    log = parse(valid[:cut])  # a proper prefix lacks the footer: read up to its last message, or refused
    if log is not None:
        assert log.summary is not None and any("without" in n and "footer" in n for n in log.summary.notes)


@FUZZ
@given(st.sampled_from(sorted(VALID)), st.data())
def test_byte_flips(encoding: str, data: st.DataObject) -> None:
    buf = bytearray(VALID[encoding])
    flips = data.draw(
        st.lists(st.tuples(st.integers(0, len(buf) - 1), st.integers(1, 255)), min_size=1, max_size=8)
    )
    for i, x in flips:
        buf[i] ^= x
    parse(bytes(buf))


@FUZZ
@given(st.sampled_from(sorted(VALID)), st.data())
def test_spliced_bytes(encoding: str, data: st.DataObject) -> None:
    valid = VALID[encoding]
    i = data.draw(st.integers(0, len(valid)))
    j = data.draw(st.integers(i, min(len(valid), i + 64)))
    junk = data.draw(st.binary(max_size=64))
    parse(valid[:i] + junk + valid[j:])


def test_the_unmodified_files_parse() -> None:
    for enc, valid in VALID.items():
        assert parse(valid) is not None, enc
