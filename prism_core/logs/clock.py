"""One clock for every stream of a log, and each stream in time order on it.

A message carries up to two times: its own stamp (``header.stamp``, ``stamp_ns``), when the value
was measured, and the MCAP log time, when the recorder received it. Streams are aligned on the
stamps when they have them; a stream without stamps (a publisher that leaves its header at zero,
JSON without ``stamp_ns``, ``std_msgs/String`` phases) is moved onto the stamp clock through the
log times of a stamped stream. If the stamped streams have no interval in common, their stamps
come from different clocks (sim and wall time, two computers): the log times, one recorder's
clock, are used for all instead. If those do not overlap either, the log is rejected.

Per stream, messages are ordered by time as MCAP readers order them (a recorder may write them out
of order); of messages with the same time the last one written is kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from prism_core.logs.decode import Timing
from prism_core.logs.errors import LogFormatError


class ReadAgain(Exception):
    """Messages the grid was not expected to read are needed after all: decode every message."""


@dataclass
class Stream:
    """One stream on the chosen clock: the decoded rows in time order, and every message's time."""

    label: str
    t: np.ndarray  # ns, increasing: times of the decoded rows used
    rows: np.ndarray  # which decoded rows, in that order
    t_all: np.ndarray  # ns, increasing: every message (decoded or not)
    index_all: np.ndarray  # file-order message index of each of those

    def check_gap(self, t0: int, t1: int, max_gap: float) -> None:
        """No hole longer than ``max_gap`` where the log is used (between the overlap's ends)."""
        t = self.t_all
        lo = max(int(np.searchsorted(t, t0, side="right")) - 1, 0)
        hi = min(int(np.searchsorted(t, t1, side="left")), len(t) - 1)
        if hi <= lo:
            return
        gaps = np.diff(t[lo : hi + 1]) * 1e-9
        k = int(np.argmax(gaps))
        if gaps[k] > max_gap:
            raise LogFormatError(
                f"{self.label} has a {gaps[k]:.3f} s gap after message {int(self.index_all[lo + k])} "
                f"(at most {max_gap} s is interpolated)"
            )


@dataclass
class Source:
    """A stream as decoded: ``times`` of its decoded rows, ``all_times`` of all its messages."""

    label: str
    times: Timing
    all_times: Timing

    @property
    def lazy(self) -> bool:
        return len(self.all_times) != len(self.times)


@dataclass
class Aligned:
    clock: str  # "stamp" | "log_time"
    streams: list[Stream]
    phase_t: np.ndarray  # ns, increasing
    phase_rows: np.ndarray  # which phase markers, in that order


def is_stamped(t: Timing) -> bool:
    """Every message has a stamp, and the stamps move (all-zero headers are no clock)."""
    return bool(len(t) and t.has_stamp.all() and t.stamp.max() > t.stamp.min())


def on_stamp_clock(t: Timing, reference: Timing) -> np.ndarray:
    """Log times of ``t`` mapped onto the stamp clock of ``reference`` (a stamped stream), by
    interpolating the reference's (log time, stamp) pairs; a constant offset beyond their ends."""
    order = np.argsort(reference.log_time, kind="stable")
    lt, st = reference.log_time[order], reference.stamp[order]
    l0, s0 = int(lt[0]), int(st[0])  # relative times: float64 is exact to well under 1 ns for days
    ltf, stf = (lt - l0).astype(np.float64), (st - s0).astype(np.float64)
    x = (t.log_time - l0).astype(np.float64)
    y = np.interp(x, ltf, stf)
    before, after = x < ltf[0], x > ltf[-1]
    y[before] = x[before] + (stf[0] - ltf[0])
    y[after] = x[after] + (stf[-1] - ltf[-1])
    return np.round(y).astype(np.int64) + s0


@dataclass
class Ordered:
    t_ns: np.ndarray
    rows: np.ndarray
    out_of_order: int  # messages stamped earlier than one written before them
    duplicates: int  # messages dropped because a later one has the same time


def ordered(t_ns: np.ndarray, index: np.ndarray) -> Ordered:
    """Rows in time order (ties in file order), keeping the last written of equal times."""
    order = np.lexsort((index, t_ns))
    t = t_ns[order]
    keep = np.ones(len(t), dtype=bool)
    keep[:-1] = t[1:] != t[:-1]
    in_file = t_ns[np.argsort(index, kind="stable")]
    moved = int(np.count_nonzero(in_file[1:] < np.maximum.accumulate(in_file)[:-1])) if len(t) > 1 else 0
    return Ordered(t[keep], order[keep], moved, int(len(t) - keep.sum()))


def align(sources: list[Source], phase: Timing | None, notes: list[str]) -> Aligned:
    """The streams (joint groups, odometry) and phase markers on one clock, in time order."""
    stamped = [is_stamped(s.all_times) for s in sources]
    if any(stamped):
        ref = next(s.all_times for s, ok in zip(sources, stamped, strict=True) if ok)
        times = [
            s.all_times.stamp if ok else on_stamp_clock(s.all_times, ref)
            for s, ok in zip(sources, stamped, strict=True)
        ]
        if _overlap(times):
            for s, ok in zip(sources, stamped, strict=True):
                if not ok:
                    if s.lazy:
                        raise ReadAgain  # the grid decided on log times that are now moved
                    notes.append(
                        f"{s.label}: its messages carry no usable stamps; their log times were "
                        "moved onto the stamp clock of the other streams"
                    )
            rows = [
                s.times.stamp if ok else on_stamp_clock(s.times, ref)
                for s, ok in zip(sources, stamped, strict=True)
            ]
            ph = None
            if phase is not None and len(phase):
                ph = phase.stamp if is_stamped(phase) else on_stamp_clock(phase, ref)
            return _build("stamp", sources, rows, times, phase, ph, notes)
        logged = [s.all_times.log_time for s in sources]
        if not _overlap(logged):
            raise LogFormatError(_no_overlap(sources, times, "stamps"))
        notes.append(
            "the streams' stamps have no interval in common, so their clocks differ (sim and wall "
            "time? two computers?): the recorder's log times were used for all streams"
        )
    else:
        logged = [s.all_times.log_time for s in sources]
        if not _overlap(logged):
            raise LogFormatError(_no_overlap(sources, logged, "log times"))
    rows = [s.times.log_time for s in sources]
    ph = phase.log_time if phase is not None else None
    return _build("log_time", sources, rows, logged, phase, ph, notes)


def _overlap(times: list[np.ndarray]) -> bool:
    return max(int(t.min()) for t in times) < min(int(t.max()) for t in times)


def _no_overlap(sources: list[Source], times: list[np.ndarray], what: str) -> str:
    spans = ", ".join(
        f"{s.label} {t.min() * 1e-9:.3f}–{t.max() * 1e-9:.3f} s" for s, t in zip(sources, times, strict=True)
    )
    return (
        f"log too short: joint states and base data do not overlap in time ({spans}, by their {what}): "
        "their clocks differ, or they were not recorded together"
    )


def _build(
    mode: str,
    sources: list[Source],
    rows: list[np.ndarray],
    alls: list[np.ndarray],
    phase: Timing | None,
    phase_t: np.ndarray | None,
    notes: list[str],
) -> Aligned:
    out: list[Stream] = []
    for s, t_rows, t_all in zip(sources, rows, alls, strict=True):
        every = ordered(t_all, s.all_times.index)
        if every.out_of_order:
            notes.append(
                f"{s.label}: {every.out_of_order} messages were out of time order in the file; sorted"
            )
        if every.duplicates:
            notes.append(
                f"{s.label}: {every.duplicates} messages repeat an earlier message's time; the last is used"
            )
        used = ordered(t_rows, s.times.index)
        out.append(Stream(s.label, used.t_ns, used.rows, every.t_ns, s.all_times.index[every.rows]))
    if phase is None or phase_t is None:
        return Aligned(mode, out, np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))
    order = np.lexsort((phase.index, phase_t))  # markers in time order too; equal times all kept
    return Aligned(mode, out, phase_t[order], order)
