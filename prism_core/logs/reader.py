"""``read_mcap``: an MCAP robot log -> a RobotLog on a uniform grid, joints in the wanted order."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from prism_core.logs import clock
from prism_core.logs.clock import ReadAgain
from prism_core.logs.container import Source, scan, source_name
from prism_core.logs.decode import JointGroup, Streams, usable_hint
from prism_core.logs.errors import LogFormatError
from prism_core.logs.grid import Grid
from prism_core.logs.limits import DEFAULT_LIMITS, DEFAULT_ROW_BYTES, MAX_RATE_HZ, ReadLimits, max_samples
from prism_core.logs.model import LogSummary, PhaseMarker, RobotLog, RobotStates
from prism_core.logs.resample import finite_difference, lerp, slerp
from prism_core.logs.sink import StreamSink

__all__ = ["DEFAULT_MAX_GAP", "DEFAULT_MIN_DURATION", "Source", "check_rate", "read_mcap"]

DEFAULT_MIN_DURATION = 0.5  # s of overlapping joint and base data
DEFAULT_MAX_GAP = 1.0  # s between two messages of a stream: longer holes are not interpolated
_LISTED = 30  # channels named in a message, at most


def check_rate(rate_hz: float | None, max_rate_hz: float) -> None:
    if rate_hz is None:
        return
    if isinstance(rate_hz, bool) or not isinstance(rate_hz, int | float) or not np.isfinite(rate_hz):
        raise LogFormatError(f"rate_hz must be a positive number, got {rate_hz!r}")
    if rate_hz <= 0:
        raise LogFormatError(f"rate_hz must be a positive number, got {rate_hz}")
    if rate_hz > max_rate_hz:
        raise LogFormatError(f"rate_hz must be at most {max_rate_hz:g} Hz, got {rate_hz:g}")


def read_mcap(
    source: Source,
    *,
    joint_names: Sequence[str] | None = None,
    rate_hz: float | None = None,
    require_base: bool = False,
    min_duration: float = DEFAULT_MIN_DURATION,
    max_gap: float | None = DEFAULT_MAX_GAP,
    max_rate_hz: float = MAX_RATE_HZ,
    sample_limit: int | None = None,
    limits: ReadLimits = DEFAULT_LIMITS,
    name: str | None = None,
) -> RobotLog:
    """Read a robot log (path, bytes or seekable file). Raises LogFormatError, and only that, for
    a bad file; messages call it ``name`` (default: its path).

    ``joint_names``: the scenario's joint order; every name must be in the log (extra joints are
    ignored and reported). Without it, all logged joints in first-seen order.
    ``rate_hz``: the grid rate (at most ``max_rate_hz``); without it, the median message rate of
    the joint states. ``sample_limit``: resampled states at most (default from a small row size).
    ``require_base``: reject a log without odometry (a floating-base robot needs its base pose).
    """
    check_rate(rate_hz, max_rate_hz)
    args = _Args(joint_names, rate_hz, require_base, min_duration, max_gap, sample_limit, limits, name)
    try:
        # with the rate known, JSON messages the grid does not read are checked, not parsed
        return _read(source, args, Grid(rate_hz) if rate_hz is not None else None)
    except ReadAgain:
        return _read(source, args, None)


@dataclass(frozen=True)
class _Args:
    joint_names: Sequence[str] | None
    rate_hz: float | None
    require_base: bool
    min_duration: float
    max_gap: float | None
    sample_limit: int | None
    limits: ReadLimits
    name: str | None = None


def _read(source: Source, a: _Args, lazy: Grid | None) -> RobotLog:
    sink = StreamSink(lazy)
    result = scan(source, sink, a.limits, a.name)
    st = sink.streams(result.channels)
    found = _listing(st)
    if not st.joints:
        raise LogFormatError(
            f"no usable channel: the log has no joint-state messages ({usable_hint()}); found: {found}"
        )
    if a.require_base and st.odom is None:
        raise LogFormatError(
            f"no usable channel: the log has no odometry for the robot base ({usable_hint()}); found: {found}"
        )

    cols = [n for g in st.joints for n in g.names]
    order = list(a.joint_names) if a.joint_names is not None else list(cols)
    if not order:
        raise LogFormatError("no joints to read: joint_names is empty")
    have = set(cols)
    missing = [n for n in order if n not in have]
    if missing:
        raise LogFormatError(
            f"missing joints: the log lacks {', '.join(missing)} "
            f"(it has {len(cols)} joints: {', '.join(cols)})"
        )
    wanted = set(order)
    extra = [n for n in cols if n not in wanted]
    groups = [g for g in st.joints if any(n in wanted for n in g.names)]
    notes = list(st.notes)
    if result.truncation is not None:
        notes.append(result.truncation.note(a.name or source_name(source)))

    sources = [clock.Source(_label(g, len(st.joints) > 1), g.times, g.all_times) for g in groups]
    if st.odom is not None:
        sources.append(clock.Source(st.odom.topic, st.odom.times, st.odom.all_times))
    for src in sources:
        if len(src.all_times) < 2:
            raise LogFormatError(
                f"log too short: {src.label} has {len(src.all_times)} message; at least 2 are needed"
            )
    if st.incomplete:
        raise ReadAgain
    aligned = clock.align(sources, st.phase.times if st.phase is not None else None, notes)
    streams = aligned.streams
    t0 = max(int(s.t_all[0]) for s in streams)
    t1 = min(int(s.t_all[-1]) for s in streams)
    overlap = (t1 - t0) * 1e-9
    if overlap < a.min_duration:
        raise LogFormatError(
            f"log too short: joint states and base data overlap for {max(overlap, 0.0):.3f} s, "
            f"at least {a.min_duration} s needed"
            + (" (the file was cut short)" if result.truncation is not None else "")
        )
    if a.max_gap is not None:
        for s in streams:
            s.check_gap(t0, t1, a.max_gap)

    rate = float(a.rate_hz) if a.rate_hz is not None else _median_rate(streams[0].t_all)
    clock_grid = Grid(rate)
    start = clock_grid.start(t0)  # the first grid instant (ns): time 0 of the trajectory
    duration = max(float(t1 - start) * 1e-9, 0.0)
    limit = a.sample_limit if a.sample_limit is not None else max_samples(DEFAULT_ROW_BYTES)
    if duration * rate + 1 > limit:
        raise LogFormatError(
            f"log too long: {duration:.1f} s at {rate:g} Hz would be {duration * rate + 1:.0f} samples "
            f"(at most {limit}); give a lower rate or split the log"
        )
    grid = clock_grid.times(start, t1)

    def since_start(t_ns: np.ndarray) -> np.ndarray:
        return clock_grid.seconds(t_ns, start)

    jpos = np.zeros((len(grid), len(order)))
    jvel = np.zeros((len(grid), len(order)))
    column = {n: k for k, n in enumerate(order)}
    for g, s in zip(groups, streams, strict=False):
        ts = since_start(s.t)
        pos = _rows(g.pos, s.rows)
        if g.vel is None:
            vel = finite_difference(ts, pos)
            notes.append(
                f"{g.topic}: no velocities logged for {len(g.names)} joints; finite differences used"
            )
        else:
            vel = _rows(g.vel, s.rows)
        pos_r, vel_r = lerp(ts, pos, grid), lerp(ts, vel, grid)
        for j, n in enumerate(g.names):
            k = column.get(n)
            if k is not None:
                jpos[:, k], jvel[:, k] = pos_r[:, j], vel_r[:, j]

    od = st.odom
    if od is not None:
        s = streams[-1]
        ts = since_start(s.t)
        states = RobotStates(
            grid,
            jpos,
            jvel,
            lerp(ts, _rows(od.pos, s.rows), grid),
            slerp(ts, _rows(od.quat, s.rows), grid),
            lerp(ts, _rows(od.linvel, s.rows), grid),
            lerp(ts, _rows(od.angvel, s.rows), grid),
        )
        frame_id, child = od.frame_id, od.child_frame_id
    else:
        states = RobotStates.fixed_base(grid, jpos, jvel)
        frame_id, child = "world", "base"
        notes.append("no odometry: base pose is the identity and its twist zero")

    names = [st.phase.names[int(i)] for i in aligned.phase_rows] if st.phase is not None else []
    phases = _phases(since_start(aligned.phase_t), names, float(grid[-1]))
    rates = {g.topic: _median_rate(s.t_all) for g, s in zip(groups, streams, strict=False)}
    if od is not None:
        rates[od.topic] = _median_rate(streams[-1].t_all)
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
        has_base=od is not None,
        phases=list(dict.fromkeys(p.name for p in phases)),  # in order of first occurrence
        notes=notes,
        clock=aligned.clock,
        truncated=result.truncation is not None and not result.truncation.data_complete,
        t0_ns=round(start),
        log_time_offset_ns=_log_time_offset(aligned.clock, sources),
    )
    return RobotLog(order, states, phases, rate, od is not None, frame_id, child, summary)


def _log_time_offset(mode: str, sources: list[clock.Source]) -> int:
    if mode != "stamp":
        return 0
    ref = next(s.all_times for s in sources if clock.is_stamped(s.all_times))
    return int(np.median(ref.log_time - ref.stamp))


def _rows(arr: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """``arr[rows]``, without a copy when the rows are all of them in order (the usual case)."""
    if len(rows) == len(arr) and (len(rows) == 0 or (rows[0] == 0 and np.all(np.diff(rows) == 1))):
        return arr
    picked: np.ndarray = arr[rows]
    return picked


def _label(g: JointGroup, several: bool) -> str:
    return f"{g.topic} ({', '.join(g.names[:3])}...)" if several else g.topic


def _listing(st: Streams) -> str:
    names = [c.describe() for c in st.found[:_LISTED]]
    if len(st.found) > _LISTED:
        names.append(f"and {len(st.found) - _LISTED} more channels")
    return "; ".join(names) or "no channels at all"


def _median_rate(t_ns: np.ndarray) -> float:
    return float(round(1e9 / float(np.median(np.diff(t_ns))), 6))


def _phases(t_s: np.ndarray, names: list[str], t_end: float) -> list[PhaseMarker]:
    """Markers on the grid clock (s); the phase in force at the start is moved to time 0."""
    out: list[PhaseMarker] = []
    for t_raw, name in zip(t_s.tolist(), names, strict=True):
        t = round(t_raw, 9)  # the file's resolution is 1 ns
        if t > t_end:
            break
        if t <= 0.0 and out and out[-1].time == 0.0:
            out[-1] = PhaseMarker(0.0, name)
        else:
            out.append(PhaseMarker(max(t, 0.0), name))
    return out
