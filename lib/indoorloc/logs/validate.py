"""Checks a log must pass before anything reads it.

Every problem names the file, the line and the field (:class:`LogProblem`). The
checks never stop at the first problem and never drop data: a stream that fails is
reported, not repaired. Heuristics that catch common unit mistakes (ms or ns for s,
degrees for radians, millimetres for metres) report what they saw so the user can
decide.
"""

from __future__ import annotations

import csv
import difflib
import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd

from ..robot import DiffDriveParams
from .errors import LogProblem
from .schema import (
    FORMAT_VERSION,
    MOTION_STREAMS,
    MOUNT_FIELDS,
    STREAMS,
    WHEEL_LAYOUTS,
    Stream,
)
from .sensors import check_sensor_keys

# Streams sampled fast enough that a median step above this means "not seconds".
HIGH_RATE_STREAMS = ("odometry", "wheels", "gyro", "ground_truth")
MAX_MEDIAN_DT_S = 2.0
EPOCH_MS_MIN = 1e11  # seconds since 1970 stay below this until the year 5138
EPOCH_NS_MIN = 1e14
MAX_HEADING_RAD = 2.0 * math.pi + 1e-6  # headings are wrapped, or at most one turn
MAX_BEARING_RAD = math.pi + 1e-6
MAX_RATE_RAD_S = 15.0  # no ground robot of this kind turns faster than ~860 deg/s
ROBOT_LENGTH_LIMITS_M = (0.01, 3.0)
# A stream lying more than max(10 s, 10 motion spans) from the motion stream's times, or
# spanning that much longer, is on another clock or in another unit (ms: x1000): drivers
# start and stop streams seconds apart, never orders of magnitude.
OVERLAP_SLACK_S = 10.0
MAX_SPAN_RATIO = 10.0
DEG_PER_RAD = 180.0 / math.pi
DEG_RATIO_BAND = 3.0  # gyro/odometry rate scale within 57.3 / 3 .. 57.3 x 3: one is in deg/s
MIN_RATE_PAIRS = 10  # odometry rows inside the gyro's time span needed to compare scales
MIN_RATE_CORRELATION = 0.5  # below this the two rates share too little turning to compare


def read_csv_checked(path: Path, stream: Stream) -> tuple[pd.DataFrame | None, list[LogProblem]]:
    """Parse one stream file; return the frame (None if unusable) and its problems."""
    name = path.name
    problems: list[LogProblem] = []
    try:
        # utf-8-sig: a byte-order mark (spreadsheet exports) is not part of the header
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        return None, [LogProblem(name, None, None, f"not UTF-8 text ({exc.reason})")]
    if not text.strip():
        return None, [LogProblem(name, None, None, "empty file (no header, no data)")]
    if not text.endswith(("\n", "\r")):
        # Every writer ends its last row with a line end; a file cut short does not.
        n_lines = len(text.splitlines())
        problems.append(
            LogProblem(name, n_lines, None, "no line end after the last row: truncated file?")
        )
    rows = list(csv.reader(text.splitlines()))
    header = [h.strip() for h in rows[0]]
    problems += _check_header(name, header, stream)
    if any(p.line == 1 and "missing" in p.message for p in problems):
        return None, problems
    data = rows[1:]
    if not data:
        return None, [*problems, LogProblem(name, None, None, "no data rows after the header")]
    good: list[list[str]] = []
    for i, row in enumerate(data, start=2):
        if not row or (len(row) == 1 and not row[0].strip()):
            problems.append(LogProblem(name, i, None, "blank line"))
            continue
        if len(row) != len(header):
            last = " (truncated file?)" if i == len(rows) else ""
            problems.append(
                LogProblem(name, i, None, f"expected {len(header)} fields, found {len(row)}{last}")
            )
            continue
        good.append([v.strip() for v in row])
    frame = pd.DataFrame(good, columns=header)
    lines = np.array([i for i, r in enumerate(data, start=2) if r and len(r) == len(header)])
    lines = lines[: len(frame)]
    out = {}
    for col in header:
        spec = stream.column(col)
        raw = frame[col]
        if spec is None:
            # Not in the schema: kept, as numbers when every value is one, else as text.
            numeric = pd.to_numeric(raw, errors="coerce")
            out[col] = raw if numeric.isna().any() else numeric
            continue
        values, col_problems = _parse_numeric(name, col, raw, lines, spec.kind, spec.required)
        problems += col_problems
        out[col] = values
    parsed = pd.DataFrame(out)
    problems += _check_values(name, stream, parsed, lines)
    return parsed, problems


def _check_header(name: str, header: list[str], stream: Stream) -> list[LogProblem]:
    problems = []
    known = [c.name for c in stream.columns]
    if len(set(header)) != len(header):
        dup = sorted({h for h in header if header.count(h) > 1})
        problems.append(LogProblem(name, 1, dup[0], "column appears more than once"))
    for col in header:
        if col in known:
            continue
        close = difflib.get_close_matches(col, known, n=1, cutoff=0.75)
        if close and close[0] not in header:
            problems.append(LogProblem(name, 1, col, f"unknown column: did you mean {close[0]!r}?"))
    required = list(stream.required_columns)
    if stream.name == "wheels" and not any(all(c in header for c in lay) for lay in WHEEL_LAYOUTS):
        required += [c for c in WHEEL_LAYOUTS[0] if c not in header]
    for col in required:
        if col not in header:
            problems.append(
                LogProblem(name, 1, col, f"missing column (header: {','.join(header)})")
            )
    return problems


def _parse_numeric(name, col, raw: pd.Series, lines, kind: str, required: bool):
    problems = []
    empty = raw.eq("")
    values = pd.to_numeric(raw.where(~empty), errors="coerce").to_numpy(dtype=float)
    bad_text = np.isnan(values) & ~empty.to_numpy() & ~raw.str.lower().isin(["nan"]).to_numpy()
    for i in np.flatnonzero(bad_text)[:20]:
        problems.append(LogProblem(name, int(lines[i]), col, f"not a number: {raw.iloc[i]!r}"))
    nan = np.isnan(values) & ~bad_text & (~empty.to_numpy() | required)
    for i in np.flatnonzero(nan)[:20]:
        what = "empty value" if raw.iloc[i] == "" else "NaN"
        problems.append(LogProblem(name, int(lines[i]), col, f"{what} in a required column"))
    inf = np.isinf(values)
    for i in np.flatnonzero(inf)[:20]:
        problems.append(LogProblem(name, int(lines[i]), col, f"infinite value {raw.iloc[i]!r}"))
    if kind == "int":
        frac = np.isfinite(values) & (values != np.round(values))
        for i in np.flatnonzero(frac)[:20]:
            problems.append(
                LogProblem(name, int(lines[i]), col, f"expected an integer, found {raw.iloc[i]!r}")
            )
        if not frac.any() and np.isfinite(values).all():  # inf cannot be cast to int
            return pd.Series(values.astype(np.int64)), problems
    return pd.Series(values), problems


def _check_values(name: str, stream: Stream, frame: pd.DataFrame, lines) -> list[LogProblem]:
    problems = []
    if stream.timed and "t" in frame:
        t = frame["t"].to_numpy(dtype=float)
        finite = np.isfinite(t)
        if finite.any():
            problems += _check_time(name, stream, t, finite, lines)
    for col in frame.columns:
        spec = stream.column(col)
        if spec is None or not (spec.angle or spec.rate):
            continue
        v = np.abs(frame[col].to_numpy(dtype=float))
        v = v[np.isfinite(v)]
        if not v.size:
            continue
        limit = (
            MAX_RATE_RAD_S
            if spec.rate
            else MAX_BEARING_RAD
            if col == "bearing"
            else MAX_HEADING_RAD
        )
        if v.max() > limit:
            i = int(np.flatnonzero(np.abs(frame[col].to_numpy(dtype=float)) > limit)[0])
            unit = "deg/s" if spec.rate else "degrees"
            problems.append(
                LogProblem(
                    name,
                    int(lines[i]),
                    col,
                    f"|value| up to {v.max():.4g} exceeds {limit:.4g} {spec.unit}: "
                    f"is this column in {unit}? It must be in {spec.unit}",
                )
            )
    return problems


def _check_time(name, stream, t, finite, lines) -> list[LogProblem]:
    problems = []
    tf = t[finite]
    if np.nanmax(np.abs(tf)) >= EPOCH_NS_MIN:
        problems.append(
            LogProblem(
                name, int(lines[0]), "t", f"time {tf[0]:.6g} looks like nanoseconds; use seconds"
            )
        )
        return problems
    if np.nanmax(np.abs(tf)) >= EPOCH_MS_MIN:
        problems.append(
            LogProblem(
                name, int(lines[0]), "t", f"time {tf[0]:.6g} looks like milliseconds; use seconds"
            )
        )
        return problems
    dt = np.diff(t)
    back = np.flatnonzero(dt < 0)
    for i in back[:20]:
        problems.append(
            LogProblem(
                name, int(lines[i + 1]), "t", f"time goes backwards ({t[i]:.9g} -> {t[i + 1]:.9g})"
            )
        )
    if stream.strictly_increasing:
        for i in np.flatnonzero(dt == 0)[:20]:
            problems.append(LogProblem(name, int(lines[i + 1]), "t", f"time repeats ({t[i]:.9g})"))
    if stream.name in HIGH_RATE_STREAMS and dt.size >= 3:
        med = float(np.median(dt[dt > 0])) if (dt > 0).any() else 0.0
        if med > MAX_MEDIAN_DT_S:
            problems.append(
                LogProblem(
                    name,
                    int(lines[1]),
                    "t",
                    f"median time step {med:.4g} s is too long for this stream: "
                    "are the times in milliseconds?",
                )
            )
    return problems


# --------------------------------------------------------------------------- meta.toml


def read_meta_checked(path: Path) -> tuple[dict | None, list[LogProblem]]:
    name = path.name
    if not path.exists():
        return None, [LogProblem(name, None, None, "missing (every log needs meta.toml)")]
    text = path.read_text(encoding="utf-8", errors="replace")
    try:
        meta = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"line (\d+)", str(exc))
        # tomllib reports an unfinished document "at end of document": its last line.
        line = int(m.group(1)) if m else max(1, len(text.splitlines()))
        return None, [LogProblem(name, line, None, f"not valid TOML: {exc}")]
    problems = []
    version = meta.get("format_version")
    if version is None:
        problems.append(LogProblem(name, None, "format_version", "missing field"))
    elif not isinstance(version, int) or isinstance(version, bool):
        problems.append(
            LogProblem(
                name,
                _toml_line(text, None, "format_version"),
                "format_version",
                f"must be an integer, found {version!r}",
            )
        )
    elif version > FORMAT_VERSION:
        problems.append(
            LogProblem(
                name,
                _toml_line(text, None, "format_version"),
                "format_version",
                f"version {version} is newer than this reader ({FORMAT_VERSION})",
            )
        )
    robot = meta.get("robot", {})
    if not isinstance(robot, dict):
        problems.append(
            LogProblem(name, _toml_line(text, None, "robot"), "robot", "must be a table")
        )
        robot = {}
    problems += _check_robot(name, text, robot)
    sensors = meta.get("sensors", {})
    if not isinstance(sensors, dict):
        problems.append(LogProblem(name, None, "sensors", "must be a table of sensor tables"))
        sensors = {}
    for sensor, spec in sensors.items():
        problems += _check_sensor(name, text, sensor, spec)
    problems += check_sensor_keys(meta, name, lambda section, key: _toml_line(text, section, key))
    return meta, problems


def _check_robot(name: str, text: str, robot: dict) -> list[LogProblem]:
    problems = []
    fields = DiffDriveParams.__dataclass_fields__
    for key, value in robot.items():
        line = _toml_line(text, "robot", key)
        field = f"robot.{key}"
        if key not in fields or key == "extras":
            close = difflib.get_close_matches(key, list(fields), n=1, cutoff=0.6)
            hint = f" (did you mean {close[0]!r}? units go in the name)" if close else ""
            problems.append(LogProblem(name, line, field, f"unknown robot parameter{hint}"))
            continue
        if not isinstance(value, int | float) or isinstance(value, bool):
            problems.append(LogProblem(name, line, field, f"must be a number, found {value!r}"))
            continue
        if key.endswith("_m") and not (
            ROBOT_LENGTH_LIMITS_M[0] <= value <= ROBOT_LENGTH_LIMITS_M[1]
        ):
            unit = " (millimetres?)" if value > ROBOT_LENGTH_LIMITS_M[1] else ""
            problems.append(
                LogProblem(
                    name, line, field, f"{value!r} m is not a plausible length{unit}; use metres"
                )
            )
        elif value <= 0:
            problems.append(LogProblem(name, line, field, f"must be positive, found {value!r}"))
    return problems


def _check_sensor(name: str, text: str, sensor: str, spec) -> list[LogProblem]:
    section = f"sensors.{sensor}"
    if not isinstance(spec, dict):
        return [LogProblem(name, None, section, "must be a table")]
    mount = spec.get("mount")
    if mount is None:
        return []  # on the base frame
    if not isinstance(mount, dict):
        return [
            LogProblem(
                name, _toml_line(text, section, "mount"), f"{section}.mount", "must be a table"
            )
        ]
    problems = []
    for key in MOUNT_FIELDS:
        if key not in mount:
            problems.append(
                LogProblem(
                    name,
                    _toml_line(text, section, "mount"),
                    f"{section}.mount.{key}",
                    "missing field",
                )
            )
    for key, value in mount.items():
        field = f"{section}.mount.{key}"
        line = _toml_line(text, section, "mount") or _toml_line(text, f"{section}.mount", key)
        if key not in MOUNT_FIELDS:
            close = difflib.get_close_matches(key, MOUNT_FIELDS, n=1, cutoff=0.5)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            problems.append(LogProblem(name, line, field, f"unknown field{hint}"))
        elif not isinstance(value, int | float) or isinstance(value, bool):
            problems.append(LogProblem(name, line, field, f"must be a number, found {value!r}"))
        elif key == "theta_rad" and abs(value) > MAX_HEADING_RAD:
            problems.append(LogProblem(name, line, field, f"{value!r} rad: degrees? use radians"))
        elif key != "theta_rad" and abs(value) > ROBOT_LENGTH_LIMITS_M[1]:
            problems.append(LogProblem(name, line, field, f"{value!r} m: millimetres? use metres"))
    return problems


def _toml_line(text: str, section: str | None, key: str | None) -> int | None:
    """1-based line of ``key`` in ``[section]`` (or the section header); None if unsure."""
    current = None
    header_line = None
    for i, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        m = re.match(r"^\[+\s*([^\]]+?)\s*\]+", s)
        if m:
            current = m.group(1)
            if current == section:
                header_line = i
            continue
        if key is None:
            continue
        if current == section and re.match(rf"^{re.escape(key)}\s*=", s):
            return i
        if (
            section
            and current is None
            and re.match(rf"^{re.escape(section)}\.{re.escape(key)}\s*=", s)
        ):
            return i
    return header_line


def check_motion_present(present: set[str]) -> list[LogProblem]:
    if present.isdisjoint(MOTION_STREAMS):
        files = " or ".join(STREAMS[s].file for s in MOTION_STREAMS)
        return [LogProblem("(log)", None, None, f"no source of motion: need {files}")]
    return []


def check_time_overlap(streams: dict[str, pd.DataFrame]) -> list[LogProblem]:
    """Every timed stream must cover about the same time as the motion stream.

    Catches a stream in another time unit or on another clock where its own numbers
    look plausible (relative milliseconds of a 2 Hz beacon have no telling step).
    """
    motion = next((s for s in MOTION_STREAMS if s in streams and "t" in streams[s]), None)
    if motion is None:
        return []
    tm = streams[motion]["t"].to_numpy(dtype=float)
    tm = tm[np.isfinite(tm)]
    if not tm.size:
        return []
    a, b = float(tm.min()), float(tm.max())
    span = b - a
    margin = max(OVERLAP_SLACK_S, MAX_SPAN_RATIO * span)
    lo, hi = a - margin, b + margin
    problems = []
    for name, frame in streams.items():
        if name == motion or not STREAMS[name].timed or "t" not in frame:
            continue
        t = frame["t"].to_numpy(dtype=float)
        ok = np.isfinite(t)
        if not ok.any():
            continue
        c, d = float(t[ok].min()), float(t[ok].max())
        outside = ok & ((t < lo) | (t > hi))
        if outside.any() or d - c > span + margin:
            i = int(np.flatnonzero(outside)[0]) if outside.any() else int(np.argmax(t == d))
            problems.append(
                LogProblem(
                    STREAMS[name].file,
                    i + 2,
                    "t",
                    f"times {c:.9g}..{d:.9g} do not match {STREAMS[motion].file}'s "
                    f"{a:.9g}..{b:.9g} s: another unit (ms, ns) or another clock?",
                )
            )
    return problems


def check_rate_units(streams: dict[str, pd.DataFrame]) -> list[LogProblem]:
    """Gyro and odometry yaw rates must agree in scale: a ratio near 57.3 means deg/s.

    Catches degrees per second on a robot that never turns fast enough to exceed
    :data:`MAX_RATE_RAD_S`. The scale is the least-squares slope of the gyro against
    the odometry (noise and bias average out), compared only where the two are
    correlated. Real pairs differ far less (robot_localization bags: Husky 0.99, the
    skid-steering Jackal, whose wheels overstate its turns, 0.17).
    """
    g, o = streams.get("gyro"), streams.get("odometry")
    if g is None or o is None or not {"t", "omega_z"} <= set(g) or not {"t", "omega"} <= set(o):
        return []
    tg, wg = g["t"].to_numpy(dtype=float), g["omega_z"].to_numpy(dtype=float)
    to, wo = o["t"].to_numpy(dtype=float), o["omega"].to_numpy(dtype=float)
    okg, oko = np.isfinite(tg) & np.isfinite(wg), np.isfinite(to) & np.isfinite(wo)
    tg, wg, to, wo = tg[okg], wg[okg], to[oko], wo[oko]
    if tg.size < 2 or to.size < 2 or (np.diff(tg) <= 0).any():
        return []  # too short, or times already reported
    inside = (to >= tg[0]) & (to <= tg[-1])
    if inside.sum() < MIN_RATE_PAIRS:
        return []
    x, y = wo[inside], np.interp(to[inside], tg, wg)
    if x.std() == 0 or y.std() == 0 or np.corrcoef(x, y)[0, 1] < MIN_RATE_CORRELATION:
        return []
    slope = float(np.dot(x, y) / np.dot(x, x))
    for name, col, r in (("gyro", "omega_z", slope), ("odometry", "omega", 1.0 / slope)):
        if DEG_PER_RAD / DEG_RATIO_BAND < r < DEG_PER_RAD * DEG_RATIO_BAND:
            other = "odometry.csv's omega" if name == "gyro" else "gyro.csv's omega_z"
            w = np.abs(streams[name][col].to_numpy(dtype=float))
            return [
                LogProblem(
                    STREAMS[name].file,
                    int(np.nanargmax(w)) + 2,
                    col,
                    f"{r:.3g} times {other} (least-squares scale): is it in deg/s? "
                    "It must be in rad/s",
                )
            ]
    return []


def check_across_streams(streams: dict[str, pd.DataFrame]) -> list[LogProblem]:
    """Checks that need more than one stream: time overlap and rate units."""
    return check_time_overlap(streams) + check_rate_units(streams)
