"""``read_mcap``: an MCAP robot log -> a RobotLog on a uniform grid, joints in the wanted order."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from prism_core.logs import decode
from prism_core.logs.container import read_contents
from prism_core.logs.errors import LogFormatError
from prism_core.logs.model import LogSummary, PhaseMarker, RobotLog, RobotStates
from prism_core.logs.resample import finite_difference, lerp, slerp, uniform_grid

Source = str | os.PathLike[str] | bytes | bytearray | memoryview

DEFAULT_MIN_DURATION = 0.5  # s of overlapping joint and base data
MAX_SAMPLES = 5_000_000  # resampled states per log: ~1 GB of G1 rows, far beyond any real run
DEFAULT_MAX_GAP = 1.0  # s between two messages of a stream: longer holes are not interpolated


def read_mcap(
    source: Source,
    *,
    joint_names: Sequence[str] | None = None,
    rate_hz: float | None = None,
    require_base: bool = False,
    min_duration: float = DEFAULT_MIN_DURATION,
    max_gap: float | None = DEFAULT_MAX_GAP,
) -> RobotLog:
    """Read a robot log (path or bytes). Raises LogFormatError, and only that, for a bad file.

    ``joint_names``: the scenario's joint order; every name must be in the log (extra joints are
    ignored and reported). Without it, all logged joints in first-seen order.
    ``rate_hz``: the grid rate; without it, the median message rate of the joint states.
    ``require_base``: reject a log without odometry (a floating-base robot needs its base pose).
    """
    if rate_hz is not None and not (np.isfinite(rate_hz) and rate_hz > 0):
        raise LogFormatError(f"rate_hz must be a positive number, got {rate_hz}")
    contents = read_contents(source)
    st = decode.streams(contents.channels)
    found = "; ".join(c.describe() for c in st.found) or "no channels at all"
    if not st.joints:
        raise LogFormatError(
            f"no usable channel: the log has no joint-state messages ({decode.usable_hint()}); found: {found}"
        )
    if require_base and st.odom is None:
        raise LogFormatError(
            f"no usable channel: the log has no odometry for the robot base "
            f"({decode.usable_hint()}); found: {found}"
        )

    cols = _joint_columns(st.joints)
    order = list(joint_names) if joint_names is not None else list(cols)
    if not order:
        raise LogFormatError("no joints to read: joint_names is empty")
    missing = [n for n in order if n not in cols]
    if missing:
        raise LogFormatError(
            f"missing joints: the log lacks {', '.join(missing)} "
            f"(it has {len(cols)} joints: {', '.join(cols)})"
        )
    extra = [n for n in cols if n not in set(order)]
    groups = [g for g in st.joints if any(n in set(order) for n in g.names)]
    for g in groups:
        _check_stream(
            g.topic if len(st.joints) == 1 else f"{g.topic} ({', '.join(g.names[:3])}...)", g.t_ns, max_gap
        )
    if st.odom is not None:
        _check_stream(st.odom.topic, st.odom.t_ns, max_gap)

    starts = [int(g.t_ns[0]) for g in groups] + ([int(st.odom.t_ns[0])] if st.odom is not None else [])
    ends = [int(g.t_ns[-1]) for g in groups] + ([int(st.odom.t_ns[-1])] if st.odom is not None else [])
    t0, t1 = max(starts), min(ends)
    duration = (t1 - t0) * 1e-9
    if duration < min_duration:
        raise LogFormatError(
            f"log too short: joint states and base data overlap for {max(duration, 0.0):.3f} s, "
            f"at least {min_duration} s needed"
        )

    main = groups[0]
    rate = float(rate_hz) if rate_hz is not None else _median_rate(main.t_ns)
    if duration * rate > MAX_SAMPLES:
        raise LogFormatError(
            f"log too long: {duration:.1f} s at {rate:g} Hz would be {duration * rate:.0f} samples "
            f"(at most {MAX_SAMPLES}); give a lower rate or split the log"
        )
    grid = uniform_grid(0.0, duration, rate)
    notes = list(st.notes)

    jpos = np.zeros((len(grid), len(order)))
    jvel = np.zeros((len(grid), len(order)))
    for g in groups:
        ts = (g.t_ns - t0) * 1e-9
        vel = g.vel
        if vel is None:
            vel = finite_difference(ts, g.pos)
            notes.append(
                f"{g.topic}: no velocities logged for {len(g.names)} joints; finite differences used"
            )
        pos_r, vel_r = lerp(ts, g.pos, grid), lerp(ts, vel, grid)
        for j, n in enumerate(g.names):
            if n in order:
                k = order.index(n)
                jpos[:, k], jvel[:, k] = pos_r[:, j], vel_r[:, j]

    if st.odom is not None:
        od = st.odom
        ts = (od.t_ns - t0) * 1e-9
        states = RobotStates(
            grid,
            jpos,
            jvel,
            lerp(ts, od.pos, grid),
            slerp(ts, od.quat, grid),
            lerp(ts, od.linvel, grid),
            lerp(ts, od.angvel, grid),
        )
        frame_id, child = od.frame_id, od.child_frame_id
    else:
        states = RobotStates.fixed_base(grid, jpos, jvel)
        frame_id, child = "world", "base"
        notes.append("no odometry: base pose is the identity and its twist zero")

    phases = _phases(st.phases, t0, grid[-1])
    rates = {g.topic: _median_rate(g.t_ns) for g in groups}
    if st.odom is not None:
        rates[st.odom.topic] = _median_rate(st.odom.t_ns)
    summary = LogSummary(
        duration_s=float(grid[-1]),
        rate_hz=rate,
        samples=len(grid),
        joints_matched=order,
        extra_joints=extra,
        channels_used=st.used,
        channels_found=st.found,
        encoding="+".join(sorted(st.encodings)),
        source_rates_hz=rates,
        has_base=st.odom is not None,
        phases=list(dict.fromkeys(p.name for p in phases)),  # in order of first occurrence
        notes=notes,
    )
    return RobotLog(order, states, phases, rate, st.odom is not None, frame_id, child, summary)


def _joint_columns(groups: list[decode.JointGroup]) -> list[str]:
    return [n for g in groups for n in g.names]


def _check_stream(topic: str, t_ns: np.ndarray, max_gap: float | None) -> None:
    if len(t_ns) < 2:
        raise LogFormatError(f"log too short: {topic} has {len(t_ns)} message; at least 2 are needed")
    if max_gap is not None:
        gaps = np.diff(t_ns) * 1e-9
        k = int(np.argmax(gaps))
        if gaps[k] > max_gap:
            raise LogFormatError(
                f"{topic} has a {gaps[k]:.3f} s gap after message {k} (at most {max_gap} s is interpolated)"
            )


def _median_rate(t_ns: np.ndarray) -> float:
    return float(round(1e9 / float(np.median(np.diff(t_ns))), 6))


def _phases(markers: list[tuple[int, str]], t0: int, t_end: float) -> list[PhaseMarker]:
    """Markers on the grid clock; the phase in force at the start is moved to time 0."""
    out: list[PhaseMarker] = []
    for t_ns, name in markers:
        t = round((t_ns - t0) * 1e-9, 9)  # the file's resolution is 1 ns
        if t > t_end:
            break
        if t <= 0.0 and out and out[-1].time == 0.0:
            out[-1] = PhaseMarker(0.0, name)
        else:
            out.append(PhaseMarker(max(t, 0.0), name))
    return out
