"""`prism bench logs`: importing a long G1 log through POST /v1/trajectories/mcap, against the
``mcap`` library iterating the same file, and the API's peak memory against the file's size.

The log is a simulated g1_conveyor run (seed 0) looped and interpolated to ``seconds`` at ``rate``
Hz (29 joints + odometry, as a robot's drivers publish them), written once per encoding with PRISM's
writer and cached. A real ``prism api`` process (its own child, on the given database) imports it
as a client uploads it (``prism upload``: streamed multipart); the time is the request's wall time,
the memory the API process's peak RSS during the request (``VmHWM`` after resetting it through
``/proc/<pid>/clear_refs``) beside its RSS before. Each encoding is imported by an API process of
its own (started, warmed up with a short log of that encoding, measured, stopped), so the second
encoding never inherits the first one's high-water mark, and the growth is reported over that
process's warmed-up baseline, not as a ratio that includes the API's own memory. In the same
run, alternating with the imports, the parent iterates the file with
``mcap.reader.make_reader(f).iter_messages()`` (its default, log time order) and in file order:
the machine is shared, so the ratio is the figure to compare. The rows an import wrote are
deleted before the next one, so every import reads and stores the file.
"""

from __future__ import annotations

import json
import statistics
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import httpx
import numpy as np

from prism_core.errors import PrismError
from prism_core.logs import RobotLog, RobotStates
from services.procs import ServiceProc, child_env, free_port
from services.store.db import make_engine, session_factory
from services.store.logs import forget_log_imports

KEY = "bench-logs-key"
SCENARIO = "g1_conveyor"


@dataclass
class LogFigure:
    encoding: str
    file_bytes: int
    messages: int
    samples: int
    iterate_s: list[float] = field(default_factory=list)  # make_reader(...).iter_messages()
    iterate_file_order_s: list[float] = field(default_factory=list)  # log_time_order=False
    import_s: list[float] = field(default_factory=list)  # the upload request, end to end
    rss_before: list[int] = field(default_factory=list)  # bytes, the API process before the request
    rss_peak: list[int] = field(default_factory=list)  # bytes, its peak during the request
    #: bytes, the encoding's own API process after its warm-up import, before the measured ones
    baseline: int = 0
    api_pid: int = 0  # the API process that imported this encoding (one per encoding)

    @property
    def time_ratio(self) -> float:
        return statistics.median(i / m for i, m in zip(self.import_s, self.iterate_s, strict=True))

    @property
    def time_ratio_file_order(self) -> float:
        return statistics.median(i / m for i, m in zip(self.import_s, self.iterate_file_order_s, strict=True))

    @property
    def peak_ratio(self) -> float:
        """Peak RSS of the API process during the import, over the file's size."""
        return max(self.rss_peak) / self.file_bytes

    @property
    def growth(self) -> int:
        """Bytes the import added to the process's RSS at its peak (over its RSS just before)."""
        return max(p - b for p, b in zip(self.rss_peak, self.rss_before, strict=True))

    @property
    def growth_ratio(self) -> float:
        """What the import added to the process's RSS at its peak, over the file's size."""
        return self.growth / self.file_bytes

    @property
    def growth_over_baseline(self) -> int:
        """Bytes the peak rose above the process's warmed-up baseline (the API's own ~225 MB
        excluded, and no earlier import of another encoding in the same process)."""
        return max(self.rss_peak) - self.baseline


def as_dict(f: LogFigure) -> dict[str, object]:
    return {
        **asdict(f),
        "time_ratio": f.time_ratio,
        "time_ratio_file_order": f.time_ratio_file_order,
        "peak_ratio": f.peak_ratio,
        "growth_ratio": f.growth_ratio,
        "growth_bytes": f.growth,
        "growth_over_baseline_bytes": f.growth_over_baseline,
        "growth_over_baseline_ratio": f.growth_over_baseline / f.file_bytes,
    }


# ---------------------------------------------------------------- the log


def bench_log(workdir: Path, encoding: str, seconds: float, rate: float) -> tuple[Path, Path]:
    """(the .mcap, its scene .json): written once per (duration, rate, encoding), then reused."""
    stem = f"g1_{seconds:g}s_{rate:g}hz"
    path, scene = workdir / f"{stem}_{encoding}.mcap", workdir / f"{stem}.scene.json"
    if path.is_file() and scene.is_file():
        return path, scene
    from prism_core.logs import write_mcap
    from prism_core.logs.convert import trajectory_to_log
    from prism_core.scenarios import get_scenario

    sc = get_scenario(SCENARIO)
    traj = sc.nominal(0)
    workdir.mkdir(parents=True, exist_ok=True)
    scene.write_text(json.dumps(sc.log_adapter().log_scene(traj)))
    write_mcap(_looped(trajectory_to_log(traj, sc), seconds, rate), path, encoding)
    return path, scene


def _looped(log: RobotLog, seconds: float, rate: float) -> RobotLog:
    """The run repeated end to end for ``seconds`` and sampled at ``rate`` Hz."""
    from prism_core.logs.resample import lerp, slerp

    st = log.states
    t = np.arange(round(seconds * rate) + 1) / rate
    tl = t % st.time[-1]
    states = RobotStates(
        t,
        lerp(st.time, st.joint_pos, tl),
        lerp(st.time, st.joint_vel, tl),
        lerp(st.time, st.base_pos, tl),
        slerp(st.time, st.base_quat, tl),
        lerp(st.time, st.base_linvel, tl),
        lerp(st.time, st.base_angvel, tl),
    )
    return RobotLog(log.joint_names, states, [], rate, True)


# ---------------------------------------------------------------- the API process


class _Api:
    def __init__(self, database_url: str, data_dir: Path, max_upload: int) -> None:
        self.port = free_port()
        env = child_env(
            keep=("PRISM_ASSETS", "PRISM_REDIS_URL"),
            PRISM_DATABASE_URL=database_url,
            PRISM_DATA_DIR=str(data_dir),
            PRISM_API_KEYS=f"{KEY}:write",
            PRISM_SCENARIOS=SCENARIO,
            PRISM_MAX_UPLOAD_BYTES=str(max_upload),
        )
        argv = ["api", "--host", "127.0.0.1", "--port", str(self.port)]
        self.proc = ServiceProc(argv, env, data_dir / "api.log")
        self.url = f"http://127.0.0.1:{self.port}"
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            if not self.proc.running():
                code = self.proc.popen.returncode
                raise PrismError(f"prism api exited ({code}); see {data_dir / 'api.log'}")
            try:
                if httpx.get(self.url + "/healthz", timeout=2).status_code == 200:
                    return
            except httpx.TransportError:
                pass
            time.sleep(0.3)
        self.stop()
        raise PrismError("prism api did not answer within 120 s")

    def _status(self, field_name: str) -> int:
        for line in Path(f"/proc/{self.proc.pid}/status").read_text().splitlines():
            if line.startswith(field_name + ":"):
                return int(line.split()[1]) * 1024
        raise PrismError(f"no {field_name} in /proc/{self.proc.pid}/status")

    def rss(self) -> int:
        return self._status("VmRSS")

    def reset_peak(self) -> None:
        Path(f"/proc/{self.proc.pid}/clear_refs").write_text("5")  # VmHWM := VmRSS

    def peak(self) -> int:
        return self._status("VmHWM")

    def stop(self) -> None:
        self.proc.stop(grace=20)


# ---------------------------------------------------------------- the measurement


def _iterate(path: Path, log_time_order: bool) -> tuple[float, int]:
    from mcap.reader import make_reader

    t0 = time.perf_counter()
    n = 0
    with path.open("rb") as fh:
        for _ in make_reader(fh).iter_messages(log_time_order=log_time_order):
            n += 1
    return time.perf_counter() - t0, n


def _clear(database_url: str) -> None:
    """Forget what the imports stored, so that the next one reads and stores the file again."""
    engine = make_engine(database_url)
    with session_factory(engine)() as s:
        forget_log_imports(s)
        s.commit()
    engine.dispose()


def run(
    *,
    encodings: list[str],
    seconds: float,
    rate: float,
    repeats: int,
    workdir: Path,
    database_url: str | None,
    progress: Callable[[str], object] = lambda message: None,
) -> list[LogFigure]:
    files = {}
    for enc in encodings:
        progress(f"writing the {seconds:g} s {rate:g} Hz {enc} log (once, cached in {workdir}) ...")
        files[enc] = bench_log(workdir, enc, seconds, rate)
    figures: list[LogFigure] = []
    with tempfile.TemporaryDirectory() as tmp:
        for enc in encodings:
            figures.append(
                _measure(enc, files[enc], rate, repeats, workdir, database_url, Path(tmp), progress)
            )
    return figures


def _measure(
    enc: str,
    log: tuple[Path, Path],
    rate: float,
    repeats: int,
    workdir: Path,
    database_url: str | None,
    tmp: Path,
    progress: Callable[[str], object],
) -> LogFigure:
    """One encoding in an API process of its own: nothing another import left in the process
    (allocator arenas, a raised high-water mark) counts for this one."""
    from services.upload_cli import upload

    path, scene = log
    warm_path, warm_scene = bench_log(workdir, enc, 5.0, rate)
    run_dir = tmp / enc
    run_dir.mkdir()
    url = database_url or f"sqlite:///{run_dir / 'bench.db'}"
    progress(f"{enc}: starting a prism api of its own ...")
    api = _Api(url, run_dir, max(256 << 20, 2 * path.stat().st_size))
    try:
        progress(f"{enc}: warming up (the G1 model and policy load on the first upload) ...")
        upload(warm_path, api.url, SCENARIO, scene=warm_scene, key=KEY, timeout=600)
        _clear(url)
        fig = LogFigure(enc, path.stat().st_size, 0, 0, baseline=api.rss(), api_pid=api.proc.pid)
        for r in range(repeats):
            order = (0, 1) if r % 2 == 0 else (1, 0)
            for step in order:
                if step == 0:
                    progress(f"{enc}: the mcap library iterates the file ({r + 1}/{repeats}) ...")
                    t, fig.messages = _iterate(path, True)
                    fig.iterate_s.append(t)
                    fig.iterate_file_order_s.append(_iterate(path, False)[0])
                else:
                    progress(f"{enc}: importing through the API ({r + 1}/{repeats}) ...")
                    fig.rss_before.append(api.rss())
                    api.reset_peak()
                    t0 = time.perf_counter()
                    body = upload(path, api.url, SCENARIO, scene=scene, key=KEY, timeout=3600)
                    fig.import_s.append(time.perf_counter() - t0)
                    fig.rss_peak.append(api.peak())
                    fig.samples = int(body["n_states"])
                    _clear(url)
    finally:
        api.stop()
    return fig
