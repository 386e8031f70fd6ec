"""What every localization method shares: an online interface and a batch runner.

The thesis's client consumed sensor streams live (Sec. 3.2), so every method here is
*online*: :meth:`Estimator.process` takes one :class:`~indoorloc.logs.Message` at a
time, in time order. :func:`localize` replays a log through that same method, so a batch
run and a live run give identical results by construction.

Late messages (time stamp before the last one processed, beyond
:data:`LATE_TOLERANCE_S`) are not applied: they are kept in ``Estimator.late`` and
skipped, because every method here integrates forward in time and re-running it from a
stored past state would make a live run depend on how late a message came. A message
before the start time counts as late too. Non-finite measurements are rejected with a
:class:`RuntimeWarning` and never reach the state (``Estimator.rejected``).

Messages that share a time stamp are applied in the order the log lists its streams,
unless the method asks otherwise with :attr:`Estimator.stream_order` (a method that
reads the gyro between wheel samples wants the gyro sample of an instant before the
wheel sample of the same instant).
"""

from __future__ import annotations

import math
import warnings
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import ClassVar

import numpy as np
import pandas as pd

from ..logs import STREAMS, Log, Message
from ..logs.sensors import sensor_mount
from ..robot import PIONEER_3DX, DiffDriveParams
from .health import HEALTH_CODES

__all__ = [
    "COV_COLUMNS",
    "LATE_TOLERANCE_S",
    "MOTION",
    "Estimator",
    "estimate_frame",
    "localize",
    "make",
    "method_class",
    "method_names",
    "method_summary",
    "register_method",
    "replay_order",
    "sensor_mount",
    "start_pose",
]

LATE_TOLERANCE_S = 1e-9
"""A message this much older than the last one processed counts as late."""

MOTION = ("wheels", "odometry")
"""A :attr:`Estimator.requires_streams` group: the robot's own motion, either stream."""

COV_COLUMNS = ("cov_xx", "cov_xy", "cov_xt", "cov_yy", "cov_yt", "cov_tt")
ROW_COLUMNS = ("x", "y", "theta", *COV_COLUMNS)
"""The entries of :meth:`Estimator.estimate_row`."""

HEALTH_RANK = {code: i for i, code in enumerate(HEALTH_CODES)}

MIN_RUN = 3
"""Consecutive messages of an estimator's run stream that :func:`localize` hands it at
once (:meth:`Estimator.runs`); fewer go one at a time, which costs less for one or two
(a wheel log interleaved with a gyro at the same rate)."""


class Estimator(ABC):
    """An online pose estimator for a differential-drive robot.

    Subclasses implement ``on_<stream>(t_s, data)`` for the streams they use
    (``on_wheels``, ``on_odometry``, ``on_gyro``, ``on_beacon``, ``on_landmark_obs``) and
    the :attr:`pose` / :attr:`cov` properties. Streams without a handler are ignored.
    """

    name: ClassVar[str] = "estimator"
    stream_order: ClassVar[tuple[str, ...] | None] = None
    """Order of streams for messages with equal time stamps (None: the log's order)."""
    requires_streams: ClassVar[tuple[tuple[str, ...], ...]] = ()
    """Streams the method cannot run without, as groups of alternatives: the log must
    hold one stream of every group (:func:`make` checks, naming the missing one)."""

    def __init__(self, robot: DiffDriveParams | None = None, meta: dict | None = None):
        self.robot = robot or PIONEER_3DX
        self.meta = meta or {}
        self.t_s: float | None = None
        self.late: list[Message] = []
        self.rejected: list[Message] = []
        self.streams_available: frozenset[str] | None = None
        """Streams the log holds, when built from one by :func:`make` (None when live)."""

    # --- lifecycle -------------------------------------------------------------------
    @abstractmethod
    def start(self, t_s: float, pose0, cov0=None) -> None:
        """Initialise at time ``t_s`` with pose ``pose0`` (x_m, y_m, theta_rad)."""

    @property
    @abstractmethod
    def pose(self) -> np.ndarray:
        """Current pose estimate (3,), standard convention."""

    @property
    def cov(self) -> np.ndarray:
        """Pose covariance (3, 3); NaN where a method keeps none (e.g. plain odometry)."""
        return np.full((3, 3), np.nan)

    def estimate_row(self) -> tuple[float, ...]:
        """:attr:`pose` and the distinct entries of :attr:`cov` (:data:`COV_COLUMNS`) as
        floats: one row of :func:`localize`'s table. A method may give them faster."""
        (a, b, c), (_, d, e), (_, _, f) = self.cov.tolist()
        return (*self.pose.tolist(), a, b, c, d, e, f)

    def handles(self, stream: str) -> bool:
        """Whether :meth:`process` can use a message of ``stream``; :func:`localize`
        replays only those. An estimator with its own :meth:`process` (a wrapper)
        gets every stream unless it says otherwise."""
        if type(self).process is not Estimator.process:
            return True
        return self._handler(stream) is not None

    def run_stream(self) -> str | None:
        """A stream whose consecutive messages :meth:`runs` applies at once
        (:func:`localize` hands it every run of them); None: one message at a time."""
        return None

    def runs(self, stream: str, data: dict):
        """For :meth:`run_stream` (columns ``data``, with ``t``, rows in time order): a
        function ``run(first, end, message)`` that applies rows ``first`` to ``end`` - 1
        as :meth:`process` would one by one (``message(k)`` builds row k as a
        :class:`Message`), returning (used, rows): a bool per message, and the
        :meth:`estimate_row` after each (n, 9)."""
        raise NotImplementedError(f"{self.name}: no runs of messages (run_stream is None)")

    def result(self, frame: pd.DataFrame) -> pd.DataFrame:
        """The estimate table :func:`localize` returns, given the online rows ``frame``.

        The online rows themselves; an offline method (a smoother that needs the whole
        log, :mod:`~indoorloc.fusion.factor_graph`) replaces them with its solution.
        """
        return frame

    def process(self, msg: Message) -> bool:
        """Apply one message; return whether it was used."""
        t_s, last = msg.t_s, self.t_s
        if last is not None and t_s < last - LATE_TOLERANCE_S:
            self.late.append(msg)
            return False
        handler = self._handler(msg.stream)
        if handler is None:
            return False
        data = msg.data
        if not _all_finite(data.values()):
            self.rejected.append(msg)
            warnings.warn(
                f"{self.name}: rejected non-finite {msg.stream} message at t={t_s!r}",
                RuntimeWarning,
                stacklevel=2,
            )
            return False
        used = handler(t_s, data)
        if last is None or t_s > last:
            self.t_s = t_s
        return used is not False

    def _handler(self, stream: str) -> Callable | None:
        # The hot path: look each stream's handler up once, not per message.
        try:
            return self.__dict__["_handlers"][stream]
        except KeyError:
            cache = self.__dict__.setdefault("_handlers", {})
            cache[stream] = getattr(self, f"on_{stream}", None)
            return cache[stream]


def _all_finite(values) -> bool:
    # One sum is finite exactly when every term is (barring overflow, which falls back to
    # the per-value test); non-numeric extra columns also take the per-value path.
    try:
        if math.isfinite(sum(values)):
            return True
    except TypeError:
        pass
    return all(_finite(v) for v in values)


def _finite(v) -> bool:
    return not isinstance(v, float) or math.isfinite(v)


_METHODS: dict[str, Callable[..., Estimator]] = {}


def register_method(name: str):
    """Class decorator: make an estimator available as ``make(name, ...)`` and on the CLI."""

    def wrap(cls):
        cls.name = name
        _METHODS[name] = cls
        return cls

    return wrap


def method_names() -> list[str]:
    return sorted(_METHODS)


def method_class(name: str) -> Callable[..., Estimator]:
    """The class registered as ``name``."""
    try:
        return _METHODS[name]
    except KeyError:
        raise KeyError(f"no method {name!r}; known: {', '.join(method_names())}") from None


def method_summary(name: str) -> str:
    """First line of a registered method's docstring (for ``indoorloc localize --list``)."""
    lines = (_METHODS[name].__doc__ or "").strip().splitlines()
    return lines[0] if lines else ""


def make(name: str, log: Log | None = None, **kwargs) -> Estimator:
    """Build method ``name`` for ``log`` (robot parameters and mounts from its meta)."""
    cls = method_class(name)
    if log is not None:
        _check_streams(name, cls.requires_streams, log)
    robot = (log.robot if log is not None else None) or PIONEER_3DX
    if log is not None and log.landmarks is not None and getattr(cls, "uses_landmark_map", False):
        kwargs.setdefault("landmarks", log.landmarks)  # landmarks.csv: the map, not a stream
    from .noise import with_sample_rates  # a stated per-sample noise needs the stream's rate

    for_log = getattr(cls, "for_log", None)  # a method configured from the log's streams
    if log is not None and for_log is not None:
        est = for_log(log, **kwargs)
    else:
        est = cls(robot=robot, meta=(with_sample_rates(log) if log is not None else None), **kwargs)
    if log is not None:
        est.streams_available = frozenset(log.streams)
    return est


def _check_streams(name: str, groups, log: Log) -> None:
    for group in groups:
        if not any(s in log.streams for s in group):
            files = " or ".join(STREAMS[s].file for s in group)
            where = f"{log.path}: " if getattr(log, "path", None) else ""
            raise ValueError(f"{where}method {name!r} needs {files}, which the log lacks")


def start_pose(log: Log) -> tuple[float, np.ndarray]:
    """Start time and pose: the first ground-truth pose if any, else the origin.

    The thesis starts every run at a surveyed home pose (0, 0, 0) (Sec. 4.9.3); a
    reference's first sample plays that role for logs that have one.
    """
    t0 = min(float(f["t"].iloc[0]) for n, f in log.streams.items() if "t" in f and len(f))
    gt = log.ground_truth
    if gt is not None and len(gt):
        return t0, gt[["x", "y", "theta"]].iloc[0].to_numpy(dtype=float)
    return t0, np.zeros(3)


def localize(
    log: Log,
    method: str | Estimator,
    pose0=None,
    cov0=None,
    streams: tuple[str, ...] | None = None,
    **kwargs,
) -> pd.DataFrame:
    """Replay ``log`` through an estimator, one message at a time.

    Returns one row per instant at which a message was used (the estimate after all
    messages of that instant): t, x, y, theta and the six distinct entries of the pose
    covariance (:data:`COV_COLUMNS`). An estimator that watches its own health
    (``take_health()``, :mod:`indoorloc.fusion.health`) adds a ``health`` column: the
    worst of ``ok``, ``inflated``, ``reset`` at that instant.
    """
    est = make(method, log, **kwargs) if isinstance(method, str) else method
    t0, p0 = start_pose(log)
    est.start(t0, p0 if pose0 is None else np.asarray(pose0, dtype=float), cov0)
    take_health = getattr(est, "take_health", None)
    order = streams or replay_order(est) or tuple(STREAMS)
    names, t, which, where = log.message_order(tuple(s for s in order if est.handles(s)))
    n = len(t)
    out = np.empty((n, 1 + len(ROW_COLUMNS)))  # t and the estimate row after each message
    out[:, 0] = t
    used = np.zeros(n, dtype=bool)
    rank = np.zeros(n, dtype=np.int8)  # health code after each used message
    records: dict[int, list[dict]] = {}
    columns: dict[str, np.ndarray] = {}  # of the run stream, whose records are not built

    def message(k: int) -> Message:
        i, r = which_l[k], where_l[k]
        if names[i] == stream:  # one message out of a run
            return Message(t_l[k], stream, {c: v[r].item() for c, v in columns.items()})
        if i not in records:
            records[i] = log.records(names[i])
        return Message(t_l[k], names[i], records[i][r])

    t_l, which_l, where_l = t.tolist(), which.tolist(), where.tolist()
    stream = est.run_stream()
    run_end, run = {}, None  # first message of each run of the run stream -> one past its last
    if stream in names and bool(np.all(np.diff(log.streams[stream]["t"].to_numpy()) >= 0)):
        edges = np.diff(np.r_[0, (which == names.index(stream)).astype(np.int8), 0])
        starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        long = ends - starts >= MIN_RUN  # a shorter run costs less message by message
        run_end = dict(zip(starts[long].tolist(), ends[long].tolist(), strict=True))
        frame = log.streams[stream]
        columns.update((c, frame[c].to_numpy()) for c in frame.columns)
        run = est.runs(stream, columns)
    process, estimate_row = est.process, est.estimate_row
    k = 0
    while k < n:
        j = run_end.get(k)
        if j is not None:  # rows where[k] .. where[j - 1] of the run stream, in order
            shift = k - where_l[k]
            u, est_rows = run(where_l[k], where_l[j - 1] + 1, lambda r, d=shift: message(r + d))
            out[k:j, 1:], used[k:j] = est_rows, u
            if take_health and u.any():  # the run's last used message
                rank[k + len(u) - 1 - int(np.argmax(u[::-1]))] = HEALTH_RANK[take_health()]
            k = j
            continue
        if process(message(k)):
            out[k, 1:], used[k] = estimate_row(), True
            if take_health:
                rank[k] = HEALTH_RANK[take_health()]
        k += 1
    # one row per instant: the estimate once every message of that instant is in
    kept = np.flatnonzero(used)
    t_used = out[kept, 0]
    first = np.r_[True, t_used[1:] != t_used[:-1]]
    frame = estimate_frame(out[kept[np.r_[first[1:], True]]])
    if take_health:
        worst = np.zeros(int(first.sum()), dtype=np.int8)
        np.maximum.at(worst, np.cumsum(first) - 1, rank[kept])
        frame["health"] = [HEALTH_CODES[i] for i in worst.tolist()]
    return est.result(frame)


def replay_order(est: Estimator) -> tuple[str, ...] | None:
    """Stream order for replaying a log through ``est`` (its preference first)."""
    if est.stream_order is None:
        return None
    return (*est.stream_order, *(s for s in STREAMS if s not in est.stream_order))


def estimate_frame(rows) -> pd.DataFrame:
    """An estimate table: t, x, y, theta and the covariance entries :data:`COV_COLUMNS`."""
    return pd.DataFrame(rows, columns=["t", *ROW_COLUMNS])
