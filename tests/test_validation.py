"""``indoorloc validate`` against damaged logs (property-based, hypothesis).

A random but valid log is written, then damaged in one way the issue lists (truncated,
swapped or misspelled columns, NaN/Inf, text in numbers, times backwards or repeated,
ms/ns times, degrees, empty files, unknown landmark ids, broken ``meta.toml``). Every
time, ``validate`` must exit non-zero with one ``file[:line]: [field: ]message`` line
per problem, no traceback, and a line naming the damaged file, line and field. Every
undamaged log must pass.
"""

from __future__ import annotations

import contextlib
import io
import math
import re
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from indoorloc.cli.main import main
from indoorloc.estimators.odometry import integrate
from indoorloc.logs import Log, write_log
from indoorloc.logs.schema import STREAMS
from indoorloc.logs.validate import MAX_BEARING_RAD, MAX_HEADING_RAD, MAX_RATE_RAD_S

FUZZ = settings(
    max_examples=int(__import__("os").environ.get("FUZZ_N", 60)),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
LINE = re.compile(r"^(?P<file>[\w.()]+)(?::(?P<line>\d+))?: (?:(?P<field>[\w.]+): )?(?P<msg>.+)$")


def random_log(seed: int) -> Log:
    """A valid log of a robot wandering for a few seconds (every stream present)."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(30, 80))
    t0 = float(rng.choice([0.0, 1.7e9]))  # relative or epoch seconds
    t = t0 + np.cumsum(rng.uniform(0.02, 0.2, n))
    v = rng.uniform(0.05, 0.5, n)
    omega = rng.uniform(-1.5, 1.5, n)
    dt = np.diff(t, append=t[-1] + 0.1)
    pose = integrate(v * dt, omega * dt, (0.0, 0.0, rng.uniform(-3, 3)))[:-1]
    k = np.sort(rng.choice(n, size=8, replace=False))
    obs_t = np.repeat(t[k], 2)  # two landmarks seen at each instant
    return Log(
        meta={
            "format_version": 1,
            "robot": {"wheel_diameter_m": 0.195, "wheelbase_m": float(rng.uniform(0.2, 0.5))},
            "sensors": {
                "beacon": {"mount": {"x_m": 0.1, "y_m": 0.0, "theta_rad": rng.uniform(0.2, 3)}}
            },
            "source": {"name": f"random log {seed}"},
        },
        streams={
            "odometry": pd.DataFrame({"t": t, "v": v, "omega": omega}),
            "gyro": pd.DataFrame({"t": t + 0.01, "omega_z": omega + rng.normal(0, 0.01, n)}),
            "beacon": pd.DataFrame(
                {"t": t[k], "x": pose[k, 0], "y": pose[k, 1], "theta": pose[k, 2], "room": 1}
            ),
            "landmarks": pd.DataFrame(
                {"landmark_id": [6, 7, 8], "x": [1.0, 2.0, -1.0], "y": [0.5, -0.5, 2.0]}
            ),
            "landmark_obs": pd.DataFrame(
                {
                    "t": obs_t,
                    "landmark_id": np.tile([6, 8], len(k)),
                    "range": rng.uniform(0.3, 4.0, 2 * len(k)),
                    "bearing": rng.uniform(-3.1, 3.1, 2 * len(k)),
                }
            ),
            "ground_truth": pd.DataFrame(
                {"t": t, "x": pose[:, 0], "y": pose[:, 1], "theta": pose[:, 2]}
            ),
        },
    )


def validate(path: Path) -> tuple[int, list[str], str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["validate", str(path)])
    prefix = f"{path}/"
    lines = err.getvalue().splitlines()
    assert all(line.startswith(prefix) for line in lines), lines
    return code, [line[len(prefix) :] for line in lines], err.getvalue() + out.getvalue()


def assert_reported(path: Path, file: str, line: int | None, field: str | None):
    code, lines, text = validate(path)
    assert code != 0 and lines, text
    assert "Traceback" not in text
    parsed = [LINE.match(p) for p in lines]
    assert all(parsed), lines  # every line: file[:line]: [field: ]message
    hits = [
        m
        for m in parsed
        if m["file"] == file
        and (line is None or m["line"] == str(line))
        and (field is None or m["field"] == field)
    ]
    assert hits, (file, line, field, lines)


# --------------------------------------------------------------------------- damages
# Each takes (log directory, hypothesis draw) and returns the (file, line, field) that
# a problem line must name; line 1 is the header, data row i is line i + 2.


def _rows(path: Path) -> list[str]:
    return path.read_text().splitlines()


def _write(path: Path, rows: list[str]) -> None:
    path.write_text("\n".join(rows) + "\n")


def _stream_file(d: Path, draw, timed=None, strict=None) -> tuple[str, str]:
    names = [
        s
        for s, spec in STREAMS.items()
        if (d / spec.file).exists()
        and (timed is None or spec.timed == timed)
        and (strict is None or spec.strictly_increasing == strict)
    ]
    name = draw(st.sampled_from(sorted(names)))
    return name, STREAMS[name].file


def truncate(d: Path, draw):
    _, file = _stream_file(d, draw)
    text = (d / file).read_bytes()
    # Cut strictly inside a line (a cut on a line end leaves a shorter, valid file).
    cuts = [i for i in range(len(text) // 2, len(text) - 1) if text[i - 1 : i] != b"\n"]
    cut = draw(st.sampled_from(cuts))
    (d / file).write_bytes(text[:cut])
    return file, text[:cut].count(b"\n") + 1, None


def misspell_column(d: Path, draw):
    name, file = _stream_file(d, draw)
    rows = _rows(d / file)
    header = rows[0].split(",")
    required = [c for c in STREAMS[name].required_columns if c in header] or header
    col = draw(st.sampled_from(required))
    i = draw(st.integers(0, len(col) - 1))
    how = draw(st.sampled_from(["drop", "double", "swap", "upper"]))
    typo = {
        "drop": col[:i] + col[i + 1 :],
        "double": col[:i] + col[i] + col[i:],
        "swap": col[:i] + col[i + 1 : i + 2] + col[i : i + 1] + col[i + 2 :],
        "upper": col.upper(),
    }[how]
    assume(typo and typo != col and typo not in header)
    rows[0] = ",".join(typo if h == col else h for h in header)
    _write(d / file, rows)
    if name == "wheels":
        return file, 1, None
    return file, 1, col


def swap_time_column(d: Path, draw):
    _, file = _stream_file(d, draw, timed=True, strict=True)
    frame = pd.read_csv(d / file)
    other = draw(st.sampled_from([c for c in frame.columns if c != "t"]))
    moved = frame[other].to_numpy(dtype=float)
    assume(not (np.diff(moved) > 0).all())  # swapping in an increasing column is invisible
    header = [other if c == "t" else "t" if c == other else c for c in frame.columns]
    rows = _rows(d / file)
    rows[0] = ",".join(header)
    _write(d / file, rows)
    return file, None, "t"


def bad_value(d: Path, draw):
    name, file = _stream_file(d, draw)
    rows = _rows(d / file)
    header = rows[0].split(",")
    required = [c for c in STREAMS[name].required_columns if c in header]
    col = draw(st.sampled_from(required))
    i = draw(st.integers(1, len(rows) - 1))
    value = draw(st.sampled_from(["nan", "NaN", "inf", "-inf", "", "abc", "1,5", "0x1f", "--"]))
    cells = rows[i].split(",")
    cells[header.index(col)] = value
    rows[i] = ",".join(cells)
    _write(d / file, rows)
    return file, i + 1, None if value == "1,5" else col


def time_backwards(d: Path, draw):
    _, file = _stream_file(d, draw, timed=True)
    rows = _rows(d / file)
    header = rows[0].split(",")
    j = header.index("t")
    times = [float(r.split(",")[j]) for r in rows[1:]]
    i = draw(st.integers(1, len(rows) - 2))
    assume(times[i - 1] != times[i])
    a, b = rows[i].split(","), rows[i + 1].split(",")
    a[j], b[j] = b[j], a[j]
    rows[i], rows[i + 1] = ",".join(a), ",".join(b)
    _write(d / file, rows)
    return file, i + 2, "t"


def time_repeats(d: Path, draw):
    _, file = _stream_file(d, draw, timed=True, strict=True)
    rows = _rows(d / file)
    i = draw(st.integers(1, len(rows) - 2))
    a, b = rows[i].split(","), rows[i + 1].split(",")
    b[0] = a[0]
    rows[i + 1] = ",".join(b)
    _write(d / file, rows)
    return file, i + 2, "t"


def time_unit(d: Path, draw):
    _, file = _stream_file(d, draw, timed=True)
    frame = pd.read_csv(d / file)
    scale = draw(st.sampled_from([1e3, 1e6, 1e9]))
    frame["t"] = frame["t"] * scale
    frame.to_csv(d / file, index=False, float_format="%.17g")
    return file, None, "t"


def degrees(d: Path, draw):
    candidates = [
        (s, c.name) for s, spec in STREAMS.items() for c in spec.columns if c.angle or c.rate
    ]
    name, col = draw(st.sampled_from([c for c in candidates if (d / STREAMS[c[0]].file).exists()]))
    file = STREAMS[name].file
    frame = pd.read_csv(d / file)
    limit = (
        MAX_RATE_RAD_S
        if STREAMS[name].column(col).rate
        else MAX_BEARING_RAD
        if col == "bearing"
        else MAX_HEADING_RAD
    )
    converted = np.degrees(frame[col].to_numpy(dtype=float))
    assume(np.abs(converted).max() > limit)  # a log that never turns far is ambiguous
    frame[col] = converted
    frame.to_csv(d / file, index=False, float_format="%.17g")
    return file, None, col


def empty_file(d: Path, draw):
    _, file = _stream_file(d, draw)
    keep_header = draw(st.booleans())
    (d / file).write_text(_rows(d / file)[0] + "\n" if keep_header else "")
    return file, None, None


def unknown_landmark(d: Path, draw):
    rows = _rows(d / "landmark_obs.csv")
    i = draw(st.integers(1, len(rows) - 1))
    cells = rows[i].split(",")
    cells[1] = str(draw(st.integers(-5, 200).filter(lambda v: v not in (6, 7, 8))))
    rows[i] = ",".join(cells)
    _write(d / "landmark_obs.csv", rows)
    return "landmark_obs.csv", i + 1, "landmark_id"


def broken_meta(d: Path, draw):
    path = d / "meta.toml"
    lines = path.read_text().splitlines()
    how = draw(
        st.sampled_from(["syntax", "no_version", "mm", "misspelled", "degrees", "not_table"])
    )
    if how == "syntax":
        i = draw(st.integers(0, len(lines)))
        junk = draw(st.sampled_from(["x = = 1", "[robot", "wheelbase_m = ", "= 3", '"a" "b"']))
        lines.insert(i, junk)
        field = None
    elif how == "no_version":
        lines = [ln for ln in lines if not ln.startswith("format_version")]
        field = "format_version"
    elif how == "mm":
        lines = [
            re.sub(r"^wheelbase_m = (.*)$", lambda m: f"wheelbase_m = {float(m[1]) * 1000}", ln)
            for ln in lines
        ]
        field = "robot.wheelbase_m"
    elif how == "misspelled":
        lines = [ln.replace("wheelbase_m =", "wheel_base_m =") for ln in lines]
        field = "robot.wheel_base_m"
    elif how == "degrees":
        lines = [
            re.sub(r"^theta_rad = (.*)$", lambda m: f"theta_rad = {math.degrees(float(m[1]))}", ln)
            for ln in lines
        ]
        field = "sensors.beacon.mount.theta_rad"
    else:
        lines = [ln for ln in lines if not ln.startswith("[robot]")]
        lines = ["robot = 3", *lines]
        field = None
    path.write_text("\n".join(lines) + "\n")
    return "meta.toml", None, field


DAMAGES = [
    truncate,
    misspell_column,
    swap_time_column,
    bad_value,
    time_backwards,
    time_repeats,
    time_unit,
    degrees,
    empty_file,
    unknown_landmark,
    broken_meta,
]


@FUZZ
@given(seed=st.integers(0, 2**32 - 1))
def test_a_valid_log_passes(seed):
    with tempfile.TemporaryDirectory() as tmp:
        path = write_log(random_log(seed), Path(tmp) / "log")
        code, lines, text = validate(path)
        assert code == 0 and not lines, text


@FUZZ
@given(seed=st.integers(0, 2**32 - 1), damage=st.sampled_from(DAMAGES), data=st.data())
def test_every_damage_is_reported_cleanly(seed, damage, data):
    with tempfile.TemporaryDirectory() as tmp:
        path = write_log(random_log(seed), Path(tmp) / "log")
        file, line, field = damage(path, data.draw)
        assert_reported(path, file, line, field)


@FUZZ
@given(seed=st.integers(0, 2**32 - 1), data=st.data())
def test_damage_in_several_files_is_all_reported(seed, data):
    with tempfile.TemporaryDirectory() as tmp:
        path = write_log(random_log(seed), Path(tmp) / "log")
        expected = [bad_value(path, data.draw), broken_meta(path, data.draw)]
        code, lines, _ = validate(path)
        assert code != 0
        for file, _, _ in expected:
            assert any(p.startswith(file) for p in lines), (file, lines)


@FUZZ
@given(
    seed=st.integers(0, 2**32 - 1),
    target=st.sampled_from(["meta.toml", *(s.file for s in STREAMS.values())]),
    junk=st.one_of(
        st.binary(max_size=200),
        st.text(max_size=200),
        st.lists(st.text(alphabet='0123456789.,-+eEnaif"\r\n ', max_size=30), max_size=8).map(
            "\n".join
        ),
    ),
)
def test_arbitrary_bytes_never_crash_the_checks(seed, target, junk):
    """Whatever a file holds, the answer is problem lines (or ok), never a traceback."""
    with tempfile.TemporaryDirectory() as tmp:
        path = write_log(random_log(seed), Path(tmp) / "log")
        data = junk if isinstance(junk, bytes) else junk.encode()
        (path / target).write_bytes(data)
        code, lines, text = validate(path)
        assert "Traceback" not in text
        assert code in (0, 1) and (code == 0) == (not lines), text
        assert all(LINE.match(p) for p in lines), lines


# --------------------------------------------------------------------------- regressions


def test_checks_added_for_the_real_logs(tmp_path):
    """Cases the fuzzing found or the real logs need, pinned to their exact message."""
    path = write_log(random_log(1), tmp_path / "log")
    beacon = (path / "beacon.csv").read_bytes()
    (path / "beacon.csv").write_bytes(beacon[:-3])  # cut inside the last row
    n = beacon.count(b"\n")
    _, lines, _ = validate(path)
    assert f"beacon.csv:{n}: no line end after the last row: truncated file?" in lines

    path = write_log(random_log(1), tmp_path / "log2")
    frame = pd.read_csv(path / "beacon.csv")
    frame["t"] *= 1000.0  # relative milliseconds: no give-away step at 2 Hz
    frame.to_csv(path / "beacon.csv", index=False)
    _, lines, _ = validate(path)
    assert any(p.startswith("beacon.csv:2: t: times ") and "another unit" in p for p in lines)

    path = write_log(random_log(1), tmp_path / "log3")
    rows = _rows(path / "landmark_obs.csv")
    rows[1] = rows[1].replace(",6,", ",inf,", 1).replace(",8,", ",inf,", 1)
    _write(path / "landmark_obs.csv", rows)
    _, lines, _ = validate(path)
    assert "landmark_obs.csv:2: landmark_id: infinite value 'inf'" in lines

    path = write_log(random_log(1), tmp_path / "log4")
    (path / "gyro.csv").write_bytes(b"\xef\xbb\xbf" + (path / "gyro.csv").read_bytes())
    assert validate(path)[0] == 0  # a byte-order mark is not part of the first column name


def test_slow_turns_in_degrees_are_caught_by_the_other_stream(tmp_path):
    """0.2 rad/s in deg/s (11.5) is a plausible rate; the odometry gives it away."""
    log = random_log(3)
    for frame, col in ((log.odometry, "omega"), (log.gyro, "omega_z")):
        frame[col] = frame[col] * 0.13  # slow robot: |omega| <= 0.2 rad/s
    assert validate(write_log(log, tmp_path / "slow"))[0] == 0
    log.gyro["omega_z"] = np.degrees(log.gyro["omega_z"])
    assert log.gyro["omega_z"].abs().max() < MAX_RATE_RAD_S
    _, lines, _ = validate(write_log(log, tmp_path / "deg"))
    hits = [p for p in lines if p.startswith("gyro.csv:") and ": omega_z: " in p]
    assert hits and "times odometry.csv's omega" in hits[0] and "deg/s" in hits[0], lines
    scale = float(hits[0].split(": omega_z: ")[1].split(" ")[0])
    assert 40 < scale < 75  # 57.3, blurred by the gyro's noise on a slow robot
