"""Read and write logs; iterate over their messages in time order."""

from __future__ import annotations

import csv
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd
import tomli_w

from ..geometry import Pose
from ..robot import DiffDriveParams
from .errors import LogFormatError, LogProblem
from .schema import FORMAT_VERSION, STREAMS
from .sensors import check_sensor_streams, sensor_mount
from .validate import (
    check_across_streams,
    check_motion_present,
    read_csv_checked,
    read_meta_checked,
)

__all__ = ["Log", "Message", "check_log", "read_log", "write_csv", "write_log"]


class Message(NamedTuple):
    """One row of one stream: what an online estimator consumes."""

    t_s: float
    stream: str
    data: dict


@dataclass
class Log:
    """A log in memory: ``meta`` (the parsed ``meta.toml``) and one frame per stream."""

    meta: dict = field(default_factory=lambda: {"format_version": FORMAT_VERSION})
    streams: dict[str, pd.DataFrame] = field(default_factory=dict)
    path: Path | None = None

    def __getattr__(self, name: str) -> pd.DataFrame | None:
        # log.gyro, log.beacon, ...: the stream's frame, or None when the log lacks it.
        if name in STREAMS:
            return self.__dict__.get("streams", {}).get(name)
        raise AttributeError(name)

    @property
    def robot(self) -> DiffDriveParams | None:
        robot = self.meta.get("robot")
        return DiffDriveParams.from_dict(robot) if robot else None

    def mount(self, sensor: str) -> Pose:
        """Mounting pose of the sensor behind stream ``sensor`` (or of the sensor so
        named, e.g. ``northstar``) in the base frame; the identity when not given."""
        return Pose(*sensor_mount(self.meta, sensor))

    def messages(self, streams: tuple[str, ...] | None = None) -> Iterator[Message]:
        """Every timed row of the chosen streams, in time order.

        Ties keep the order of ``streams`` (by default the schema's order: motion
        before gyro before absolute fixes), then file order, so replays are repeatable.
        An empty ``streams`` yields nothing.
        """
        names, t, which, row = self.message_order(streams)
        if not names:
            return
        records = [self.records(s) for s in names]
        for t_s, i, r in zip(t.tolist(), which.tolist(), row.tolist(), strict=True):
            yield Message(t_s, names[i], records[i][r])

    def records(self, stream: str) -> list[dict]:
        """The rows of ``stream`` as dicts of Python scalars: the data of its messages."""
        return _records(self.streams[stream])

    def message_order(self, streams: tuple[str, ...] | None = None):
        """The order of :meth:`messages` as arrays: ``(names, t_s, which, row)``, the
        timed streams chosen and, for each message in time order, its time, the index
        of its stream in ``names`` and its row in that stream's frame."""
        chosen = tuple(STREAMS) if streams is None else streams
        names = [s for s in chosen if s in self.streams and STREAMS[s].timed]
        frames = [self.streams[s] for s in names]
        if not frames:
            return names, np.empty(0), np.empty(0, dtype=int), np.empty(0, dtype=int)
        t = np.concatenate([f["t"].to_numpy(dtype=float) for f in frames])
        which = np.concatenate([np.full(len(f), i) for i, f in enumerate(frames)])
        row = np.concatenate([np.arange(len(f)) for f in frames])
        order = np.lexsort((row, which, t))
        return names, t[order], which[order], row[order]


def _records(frame: pd.DataFrame) -> list[dict]:
    """The rows of ``frame`` as dicts of Python scalars (``to_dict("records")``, faster)."""
    cols = list(frame.columns)
    columns = (frame[c].tolist() for c in cols)
    return [dict(zip(cols, vals, strict=True)) for vals in zip(*columns, strict=True)]


def check_log(path: str | Path) -> tuple[Log | None, list[LogProblem]]:
    """Read a log directory and return it with every problem found (never raises on content).

    The problems include warnings (:attr:`LogProblem.warning`), which :func:`read_log`
    lets through.
    """
    path = Path(path)
    if not path.is_dir():
        return None, [LogProblem(str(path), None, None, "not a directory (a log is a directory)")]
    meta, problems = read_meta_checked(path / "meta.toml")
    streams: dict[str, pd.DataFrame] = {}
    for name, stream in STREAMS.items():
        f = path / stream.file
        if not f.exists():
            continue
        frame, stream_problems = read_csv_checked(f, stream)
        problems += stream_problems
        if frame is not None:
            streams[name] = frame
    present = {s for s in STREAMS if (path / STREAMS[s].file).exists()}
    problems += check_motion_present(present)
    problems += check_across_streams(streams)
    problems += check_sensor_streams(meta or {}, present)
    if "landmark_obs" in present:
        problems += _check_landmark_ids(streams)
    return Log(meta or {}, streams, path), problems


def _check_landmark_ids(streams) -> list[LogProblem]:
    obs = streams.get("landmark_obs")
    if obs is None:
        return []
    if "landmarks" not in streams:
        return [LogProblem("landmark_obs.csv", None, "landmark_id", "landmarks.csv is missing")]
    known = set(streams["landmarks"]["landmark_id"].tolist())
    ids = obs["landmark_id"].to_numpy()
    unknown = [i for i, v in enumerate(ids) if v not in known]
    return [
        LogProblem(
            "landmark_obs.csv", i + 2, "landmark_id", f"no landmark {ids[i]} in landmarks.csv"
        )
        for i in unknown[:20]
    ]


def read_log(path: str | Path) -> Log:
    """Read a log directory, raising :class:`LogFormatError` listing every problem."""
    log, problems = check_log(path)
    if any(not p.warning for p in problems):
        raise LogFormatError([_prefixed(p, Path(path)) for p in problems])
    return log


def _prefixed(p: LogProblem, root: Path) -> LogProblem:
    file = p.file if p.file.startswith("(") or "/" in p.file else str(root / p.file)
    return LogProblem(file, p.line, p.field, p.message, p.warning)


def write_log(log: Log, path: str | Path) -> Path:
    """Write ``log`` as a directory (created if needed); returns the path."""
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    meta = {"format_version": FORMAT_VERSION, **log.meta}
    (path / "meta.toml").write_text(tomli_w.dumps(meta), encoding="utf-8")
    for name, frame in log.streams.items():
        if name not in STREAMS:
            raise ValueError(f"unknown stream {name!r}; known: {', '.join(STREAMS)}")
        # pandas writes the shortest repr that round-trips each float exactly.
        frame.to_csv(path / STREAMS[name].file, index=False)
    return path


def write_csv(frame: pd.DataFrame, path: str | Path, float_format: str = "%.15g") -> Path:
    """Write ``frame`` (no index) as ``frame.to_csv(path, index=False,
    float_format=float_format)`` does, to the byte, in a fraction of its time.

    pandas formats each float through a per-value Python call that also tests it for
    NaN; here each float column is one list comprehension (NaN and None written empty,
    as pandas writes them) and the rows are joined as text, unless a field needs
    quoting: then the csv module quotes it as pandas's writer does (minimal quoting,
    newline line ends). Columns other than floats, integers, booleans and objects
    (dates, categories) are left to pandas.
    """
    path = Path(path)
    if any(dt.kind not in "fiubO" for dt in frame.dtypes):
        frame.to_csv(path, index=False, float_format=float_format)
        return path
    cols = []
    for name in frame.columns:
        col = frame[name]
        if col.dtype.kind == "f":
            values = col.to_numpy()
            text = [float_format % v for v in values.tolist()]
            for i in np.flatnonzero(np.isnan(values)).tolist():
                text[i] = ""
        elif col.dtype.kind == "O":
            missing = col.isna().tolist()
            text = ["" if m else str(v) for v, m in zip(col.tolist(), missing, strict=True)]
        else:
            text = col.to_numpy().astype(str).tolist()
        cols.append(text)
    body = "\n".join(map(",".join, zip(*cols, strict=True)))
    n_rows, n_cols = len(frame), len(cols)
    plain = n_cols > 1 and body.count(",") == (n_cols - 1) * n_rows
    plain = plain and body.count("\n") == max(n_rows - 1, 0) and not {'"', "\r"} & set(body)
    with path.open("w", newline="", encoding="utf-8") as f:
        out = csv.writer(f, lineterminator="\n")
        out.writerow([str(c) for c in frame.columns])
        if not plain:  # a field to quote (or a lone empty one): the csv module's rules
            out.writerows(zip(*cols, strict=True))
        elif n_rows:
            f.write(body + "\n")
    return path
