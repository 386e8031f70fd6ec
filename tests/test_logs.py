"""The log format: round trips, and errors that name the file, the line and the field."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from log_fixtures import make_valid_log

from indoorloc.logs import LogFormatError, read_log, write_csv, write_log
from indoorloc.logs.io import check_log


def problems_of(path):
    _, problems = check_log(path)
    return [str(p) for p in problems]


def test_round_trip_keeps_every_value(valid_log_dir):
    original = make_valid_log()
    log = read_log(valid_log_dir)
    assert set(log.streams) == set(original.streams)
    for name, frame in original.streams.items():
        back = log.streams[name][frame.columns]
        assert np.array_equal(back.to_numpy(dtype=float), frame.to_numpy(dtype=float)), name
    assert log.robot.wheelbase_m == 0.33
    assert log.mount("northstar").x_m == 0.1
    assert log.mount("gyro").x_m == 0.0  # not given: identity


def test_epoch_time_stamps_round_trip_to_the_microsecond(tmp_path):
    log = make_valid_log()
    t0 = 1_288_971_842.049
    for frame in log.streams.values():
        if "t" in frame:
            frame["t"] += t0
    back = read_log(write_log(log, tmp_path / "epoch"))
    assert np.abs(back.odometry["t"].to_numpy() - log.odometry["t"].to_numpy()).max() < 1e-6


def test_extra_columns_are_kept(tmp_path):
    log = make_valid_log()
    log.streams["beacon"]["n_spots"] = 2
    back = read_log(write_log(log, tmp_path / "extra"))
    assert (back.beacon["n_spots"] == 2).all()


def test_messages_come_in_time_order_with_stable_ties(valid_log_dir):
    log = read_log(valid_log_dir)
    msgs = list(log.messages())
    t = [m.t_s for m in msgs]
    assert t == sorted(t)
    assert len(msgs) == sum(len(f) for n, f in log.streams.items() if n != "landmarks")
    at_one = [m for m in msgs if m.t_s == 1.0]
    # Same instant: schema order (odometry, beacon, landmark_obs, ground_truth), file order.
    assert [m.stream for m in at_one] == [
        "odometry",
        "beacon",
        "landmark_obs",
        "landmark_obs",
        "ground_truth",
    ]
    assert [m.data["landmark_id"] for m in at_one if m.stream == "landmark_obs"] == [6, 7]


def test_a_message_holds_its_row_as_pandas_gives_it(valid_log_dir):
    """Every column, as the Python scalar ``to_dict("records")`` gives (ints stay ints)."""
    log = read_log(valid_log_dir)
    want = {n: f.to_dict("records") for n, f in log.streams.items() if n != "landmarks"}
    got = {n: [] for n in want}
    for m in log.messages():
        got[m.stream].append(m.data)
    assert got == want

    def kinds(tables):
        return {n: [[type(v) for v in r.values()] for r in rows] for n, rows in tables.items()}

    assert kinds(got) == kinds(want)
    assert list(log.messages(())) == []


def edit_line(path, line_no, new_text):
    lines = path.read_text().splitlines()
    lines[line_no - 1] = new_text
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize(
    ("file", "line", "text", "expected"),
    [
        (
            "odometry.csv",
            1,
            "t,v,omgea",
            "odometry.csv:1: omgea: unknown column: did you mean 'omega'?",
        ),
        ("odometry.csv", 5, "0.3,abc,0", "odometry.csv:5: v: not a number: 'abc'"),
        ("odometry.csv", 5, "0.3,nan,0", "odometry.csv:5: v: NaN in a required column"),
        ("odometry.csv", 5, "0.3,inf,0", "odometry.csv:5: v: infinite value 'inf'"),
        ("odometry.csv", 5, "0.3,0.1", "odometry.csv:5: expected 3 fields, found 2"),
        ("odometry.csv", 5, "0.2,0.1,0", "odometry.csv:5: t: time repeats (0.2)"),
        ("odometry.csv", 5, "0.05,0.1,0", "odometry.csv:5: t: time goes backwards"),
        ("gyro.csv", 3, "0.15,45", "gyro.csv:3: omega_z: |value| up to 45 exceeds"),
        ("ground_truth.csv", 4, "0.3,0.03,0,90", "ground_truth.csv:4: theta: |value| up to 90"),
        (
            "landmark_obs.csv",
            3,
            "1.0,99,2.1,-0.2",
            "landmark_obs.csv:3: landmark_id: no landmark 99",
        ),
    ],
)
def test_bad_rows_are_reported_with_file_line_field(valid_log_dir, file, line, text, expected):
    edit_line(valid_log_dir / file, line, text)
    found = problems_of(valid_log_dir)
    assert any(p.startswith(expected) for p in found), found
    with pytest.raises(LogFormatError) as info:
        read_log(valid_log_dir)
    assert expected.split(":")[0] in str(info.value)


def test_every_problem_is_reported_not_only_the_first(valid_log_dir):
    edit_line(valid_log_dir / "odometry.csv", 3, "0.1,x,0")
    edit_line(valid_log_dir / "gyro.csv", 4, "0.25,nan")
    found = problems_of(valid_log_dir)
    assert any(p.startswith("odometry.csv:3: v:") for p in found)
    assert any(p.startswith("gyro.csv:4: omega_z:") for p in found)


@pytest.mark.parametrize(("scale", "unit"), [(1e3, "milliseconds"), (1e9, "nanoseconds")])
def test_time_units_other_than_seconds(tmp_path, scale, unit):
    log = make_valid_log()
    log.streams["gyro"]["t"] = (log.gyro["t"] + 1.7e9) * scale
    found = problems_of(write_log(log, tmp_path / "units"))
    assert any(p.startswith("gyro.csv:2: t:") and unit in p for p in found), found


def test_relative_milliseconds_are_caught_by_the_step(tmp_path):
    log = make_valid_log()
    log.streams["odometry"]["t"] = log.odometry["t"] * 1e3
    found = problems_of(write_log(log, tmp_path / "ms"))
    assert any("odometry.csv:3: t: median time step 100 s" in p for p in found), found


def test_missing_motion_missing_columns_and_empty_files(valid_log_dir):
    (valid_log_dir / "odometry.csv").unlink()
    (valid_log_dir / "gyro.csv").write_text("")
    edit_line(valid_log_dir / "beacon.csv", 1, "t,x,y,room")
    found = problems_of(valid_log_dir)
    assert any("no source of motion" in p for p in found)
    assert "gyro.csv: empty file (no header, no data)" in found
    assert any(p.startswith("beacon.csv:1: theta: missing column") for p in found)


def test_header_only_file(valid_log_dir):
    (valid_log_dir / "gyro.csv").write_text("t,omega_z\n")
    assert "gyro.csv: no data rows after the header" in problems_of(valid_log_dir)


@pytest.mark.parametrize(
    ("meta", "expected"),
    [
        ("robot = 3\n", "meta.toml: format_version: missing field"),
        ("format_version = 'one'\n", "meta.toml:1: format_version: must be an integer"),
        (
            "format_version = 1\n[robot]\nwheelbase_mm = 330\n",
            "meta.toml:3: robot.wheelbase_mm: unknown",
        ),
        ("format_version = 1\n[robot]\nwheelbase_m = 330\n", "meta.toml:3: robot.wheelbase_m: 330"),
        (
            "format_version = 1\n[sensors.gyro]\nmount = {x_m = 0, y_m = 0, theta_rad = 90}\n",
            "meta.toml:3: sensors.gyro.mount.theta_rad: 90 rad: degrees?",
        ),
        (
            "format_version = 1\n[sensors.gyro]\nmount = {x_m = 0, y_m = 0}\n",
            "meta.toml:3: sensors.gyro.mount.theta_rad: missing field",
        ),
        ("format_version = 1\nrobot = [\n", "meta.toml:2: not valid TOML"),
    ],
)
def test_meta_problems(valid_log_dir, meta, expected):
    (valid_log_dir / "meta.toml").write_text(meta)
    found = problems_of(valid_log_dir)
    assert any(p.startswith(expected) for p in found), found


def test_missing_meta_and_not_a_directory(valid_log_dir, tmp_path):
    (valid_log_dir / "meta.toml").unlink()
    assert "meta.toml: missing (every log needs meta.toml)" in problems_of(valid_log_dir)
    assert "not a directory" in problems_of(tmp_path / "nope")[0]


def test_wheels_accepts_either_layout(tmp_path):
    log = make_valid_log()
    del log.streams["odometry"]
    log.streams["wheels"] = pd.DataFrame(
        {"t": [0.0, 0.1], "v_left": [0.1, 0.1], "v_right": [0.1, 0.1]}
    )
    assert problems_of(write_log(log, tmp_path / "speeds")) == []
    log.streams["wheels"] = pd.DataFrame(
        {"t": [0.0, 0.1], "ticks_left": [0, 5], "ticks_right": [0, 5]}
    )
    back = read_log(write_log(log, tmp_path / "ticks"))
    assert back.wheels["ticks_left"].dtype == np.int64
    log.streams["wheels"] = pd.DataFrame({"t": [0.0, 0.1], "left": [0, 5], "right": [0, 5]})
    found = problems_of(write_log(log, tmp_path / "neither"))
    assert any(p.startswith("wheels.csv:1: ticks_left: missing column") for p in found)


@pytest.mark.parametrize("float_format", ["%.15g", "%.6f"])
def test_write_csv_writes_what_pandas_writes(tmp_path, float_format):
    """The estimate CSV's writer against pandas's to_csv, byte for byte: NaN, infinities,
    -0, tiny and huge floats, integers, booleans, text needing quotes, missing text."""
    rng = np.random.default_rng(0)
    x = rng.normal(size=200) * 10.0 ** rng.integers(-30, 30, 200)
    x[:6] = [np.nan, np.inf, -np.inf, -0.0, 5e-324, 1.0]
    frame = pd.DataFrame(
        {
            "t": np.arange(200) * 0.02,
            "x": x,
            "n": np.arange(200) - 100,
            "ok": np.arange(200) % 3 == 0,
            "health": (["ok", "a,b", 'say "hi"', None, "inflated"] * 40),
        }
    )
    ours, theirs = tmp_path / "ours.csv", tmp_path / "theirs.csv"
    write_csv(frame, ours, float_format)
    frame.to_csv(theirs, index=False, float_format=float_format)
    assert ours.read_bytes() == theirs.read_bytes()
    back = pd.read_csv(ours, keep_default_na=False, na_values=[""])
    assert back["health"].isna().sum() == 40 and back["x"].isna().sum() == 1
