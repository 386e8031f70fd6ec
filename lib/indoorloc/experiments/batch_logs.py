"""Many logs at once: one method over every log found, one summary row per log.

``indoorloc batch LOGS... --out DIR`` is :func:`run_batch`. For every log it does what
``indoorloc localize`` and ``indoorloc evaluate`` do for one, and writes

- ``DIR/<log name>/estimate.csv``: the estimate (the columns of ``indoorloc localize``);
- ``DIR/<log name>/evaluation.json``, where the log has a reference (``ground_truth.csv``):
  the numbers of ``indoorloc evaluate --json`` (:func:`~indoorloc.evaluation.evaluate`)
  and the RPE over :data:`RPE_LAG_S` (:func:`~indoorloc.evaluation.rpe`);
- ``DIR/<log name>/result.json``: the log's summary row and the library's
  :func:`~indoorloc.experiments.montecarlo.code_version`, written last (its presence
  means the log is done);
- ``DIR/summary.csv``: one row per log (:data:`SUMMARY_COLUMNS`), in log-name order.

A log that cannot be read or localized gets the row ``status = failed`` with a one-line
``error`` (for a damaged log, the reader's :class:`~indoorloc.logs.LogFormatError`:
file, line, field and problem), and the others go on. A rerun skips every log whose
``result.json`` is ``ok``, is for the same method and the same library source, and is
newer than every file of the log; failed logs are tried again.

Each log is one trial of :func:`~indoorloc.experiments.montecarlo.run_trials`, so any
executor runs a batch (a process pool by default, a Dask cluster with
:func:`~indoorloc.experiments.montecarlo.dask_executor`), the rows are the same whichever
ran them, and a progress bar shows on a terminal only. Workers read the logs and write
the outputs at the paths given, so a remote cluster needs them on a shared filesystem.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Sequence
from concurrent.futures import Executor
from pathlib import Path

import numpy as np
import pandas as pd

from .. import fusion
from ..evaluation import associate, evaluate, json_safe, rpe
from ..logs import STREAMS, LogFormatError, read_log
from .montecarlo import code_version, run_trials

__all__ = [
    "RPE_LAG_S",
    "SUMMARY_COLUMNS",
    "find_logs",
    "is_fresh",
    "is_log_dir",
    "localize_log",
    "read_summary",
    "run_batch",
]

RPE_LAG_S = 1.0
"""Lag of the summary's relative pose error (s): the report's RPE over 1 s."""

SUMMARY_COLUMNS = (
    "log",
    "method",
    "status",
    "error",
    "duration_s",
    "distance_m",
    "ate_m",
    "rpe_m",
    "rpe_deg",
    "nees_mean",
    "final_error_m",
    "path",
)
"""Columns of ``summary.csv``. ``duration_s``: time spanned by the log's streams;
``distance_m``: length of the reference path, or of the estimated path where the log has
no reference; ``ate_m``, ``rpe_m`` / ``rpe_deg`` (over :data:`RPE_LAG_S`), ``nees_mean``,
``final_error_m``: against the reference (empty without one); ``path``: the log directory."""

LOG_FILES = frozenset(["meta.toml", *(s.file for s in STREAMS.values())])

MAX_PROBLEMS = 3
"""Problems of a damaged log quoted in its one-line error (the count of the rest follows)."""


def is_log_dir(path: Path) -> bool:
    """A directory holding ``meta.toml`` or a stream file of the log format."""
    return path.is_dir() and any((path / name).is_file() for name in LOG_FILES)


def find_logs(paths: Iterable[str | Path]) -> list[Path]:
    """The log directories among ``paths`` and below them, absolute, sorted by name.

    A path that is a log is taken as it is; any other directory is searched (a log's own
    subdirectories are not). Raises ValueError for a path that holds no log, and for two
    logs of the same name (their outputs would share ``DIR/<log name>``).
    """
    found: dict[Path, None] = {}
    for given in paths:
        root = Path(os.path.abspath(given))  # symlinked logs keep the names given
        if not root.is_dir():
            raise ValueError(f"{given}: not a directory")
        logs = [root] if is_log_dir(root) else _logs_below(root)
        if not logs:
            raise ValueError(f"{given}: no log found (a log is a directory with meta.toml)")
        found.update(dict.fromkeys(logs))
    by_name: dict[str, list[Path]] = {}
    for log in found:
        by_name.setdefault(log.name, []).append(log)
    twice = {n: ps for n, ps in by_name.items() if len(ps) > 1}
    if twice:
        name, ps = sorted(twice.items())[0]
        raise ValueError(f"two logs named {name!r}: {ps[0]} and {ps[1]}; rename one")
    return sorted(found, key=lambda p: p.name)


def _logs_below(root: Path) -> list[Path]:
    logs = []
    for sub in sorted(p for p in root.iterdir() if p.is_dir()):
        logs += [sub] if is_log_dir(sub) else _logs_below(sub)
    return logs


def localize_log(log_dir: str, out_dir: str, method: str) -> dict:
    """Localize one log with ``method``, score it, write its outputs; its summary row.

    Never raises for a bad log: any error becomes ``status = failed`` and a one-line
    ``error`` (the module docstring). The trial function of :func:`run_batch`.
    """
    out = Path(out_dir)
    for stale in ("estimate.csv", "evaluation.json"):  # a log that fails now has none
        (out / stale).unlink(missing_ok=True)
    row = dict.fromkeys(SUMMARY_COLUMNS, math.nan)
    row.update(log=Path(log_dir).name, method=method, status="ok", error="", path=log_dir)
    try:
        row.update(_localize_and_score(Path(log_dir), out, method))
    except Exception as exc:  # one bad log must not stop a batch: its row says why
        row.update(status="failed", error=_one_line(exc))
    out.mkdir(parents=True, exist_ok=True)
    saved = {**row, "code_version": code_version()}
    _write_atomic(out / "result.json", json.dumps(json_safe(saved), indent=1))
    return row


def _localize_and_score(log_dir: Path, out: Path, method: str) -> dict:
    log = read_log(log_dir)
    estimate = fusion.localize(log, fusion.make(method, log))
    out.mkdir(parents=True, exist_ok=True)
    _write_atomic(out / "estimate.csv", estimate.to_csv(index=False, float_format="%.15g"))
    t = np.concatenate([f["t"].to_numpy(dtype=float) for f in _timed(log)])
    scores = {"duration_s": float(t.max() - t.min())}
    gt = log.ground_truth
    if gt is None:
        xy = estimate[["x", "y"]].to_numpy(dtype=float)
        scores["distance_m"] = float(np.hypot(*np.diff(xy, axis=0).T).sum())
        return scores
    result = evaluate(gt, estimate)
    result["rpe"] = {"lag_s": RPE_LAG_S, **rpe(associate(gt, estimate), RPE_LAG_S)}
    _write_atomic(out / "evaluation.json", json.dumps(json_safe(result), indent=1))
    return {
        **scores,
        "distance_m": result["distance_m"],
        "ate_m": result["ate_rmse_m"],
        "rpe_m": result["rpe"]["trans_rmse_m"],
        "rpe_deg": math.degrees(result["rpe"]["rot_rmse_rad"]),
        "nees_mean": result["nees_mean"],
        "final_error_m": result["final_error_m"],
    }


def _timed(log) -> list[pd.DataFrame]:
    return [f for name, f in log.streams.items() if STREAMS[name].timed and len(f)]


def _one_line(exc: Exception) -> str:
    if isinstance(exc, LogFormatError):
        shown = "; ".join(str(p) for p in exc.problems[:MAX_PROBLEMS])
        more = len(exc.problems) - MAX_PROBLEMS
        return f"{shown} (and {more} more)" if more > 0 else shown
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)  # a reader (or an interrupted run) never sees half a file


def is_fresh(log_dir: Path, out_dir: Path, method: str) -> bool:
    """True when ``out_dir`` holds an ``ok`` result of ``method``, made by this version of
    the library, newer than every file of the log."""
    result = out_dir / "result.json"
    if not result.is_file():
        return False
    try:
        row = json.loads(result.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError):
        return False
    if (row.get("status"), row.get("method")) != ("ok", method):
        return False
    if row.get("code_version") != code_version():
        return False
    newest_input = max(p.stat().st_mtime_ns for p in [log_dir, *log_dir.iterdir()])
    return result.stat().st_mtime_ns > newest_input


def run_batch(
    paths: Sequence[str | Path],
    out: str | Path,
    method: str | None = None,
    executor: Executor | None = None,
    force: bool = False,
    progress: bool | None = None,
) -> pd.DataFrame:
    """Run ``method`` (default :data:`indoorloc.fusion.DEFAULT_METHOD`) on every log of
    ``paths`` (:func:`find_logs`); write the outputs under ``out`` and ``out/summary.csv``.

    ``executor``: as for :func:`~indoorloc.experiments.montecarlo.run_trials`. ``force``:
    rerun logs whose outputs are fresh too. Returns the summary (:data:`SUMMARY_COLUMNS`).
    """
    method = method or fusion.DEFAULT_METHOD
    if method not in fusion.method_names():
        raise KeyError(f"no method {method!r}; known: {', '.join(fusion.method_names())}")
    out = Path(os.path.abspath(out))
    logs = find_logs(paths)
    inside = [log for log in logs if out.is_relative_to(log)]
    if inside:
        raise ValueError(f"output directory {out} is inside the log {inside[0]}")
    configs = [
        {"log_dir": str(log), "out_dir": str(out / log.name), "method": method} for log in logs
    ]
    todo = [
        c for c in configs if force or not is_fresh(Path(c["log_dir"]), Path(c["out_dir"]), method)
    ]
    run_trials(localize_log, todo, executor=executor, cache=False, progress=progress, desc="batch")
    # Fresh and skipped logs alike: the row is the one result.json holds.
    rows = [json.loads((Path(c["out_dir"]) / "result.json").read_text()) for c in configs]
    summary = pd.DataFrame(rows, columns=list(SUMMARY_COLUMNS))
    out.mkdir(parents=True, exist_ok=True)
    _write_atomic(out / "summary.csv", summary.to_csv(index=False, float_format="%.15g"))
    return read_summary(out)


def read_summary(out: str | Path) -> pd.DataFrame:
    """``out/summary.csv`` as :func:`run_batch` wrote it (``error`` empty, not NaN, when ok)."""
    path = Path(out) / "summary.csv"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no batch summary (run `indoorloc batch ... --out {out}`)")
    frame = pd.read_csv(path, keep_default_na=False, na_values=[""], dtype={"error": str})
    missing = [c for c in SUMMARY_COLUMNS if c not in frame.columns]
    if missing:
        raise ValueError(f"{path}: missing column(s) {', '.join(missing)}")
    frame["error"] = frame["error"].fillna("")
    return frame
