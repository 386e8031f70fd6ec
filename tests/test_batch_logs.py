"""``indoorloc batch``: many logs, one row each; the same rows on every executor."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from log_fixtures import make_valid_log

from indoorloc import fusion
from indoorloc.evaluation import evaluate
from indoorloc.experiments import batch_logs, montecarlo
from indoorloc.experiments.batch_logs import find_logs, localize_log, read_summary, run_batch
from indoorloc.experiments.montecarlo import dask_executor, default_executor, run_trials
from indoorloc.experiments.odometry import odometry_drift_trial
from indoorloc.logs import write_log

DATA = Path(__file__).resolve().parents[1] / "data" / "demo_pybullet_seed0"


def _damage(log_dir: Path, file: str = "gyro.csv", line: int = 5) -> None:
    """Replace the time stamp on ``line`` (1-based, header is 1) by text."""
    lines = (log_dir / file).read_text().splitlines()
    lines[line - 1] = "abc," + lines[line - 1].split(",", 1)[1]
    (log_dir / file).write_text("\n".join(lines) + "\n")


@pytest.fixture
def logs(tmp_path):
    """Three good logs of different lengths, one damaged, in two nested folders."""
    root = tmp_path / "logs"
    for i, n in enumerate((40, 50, 60)):
        write_log(make_valid_log(n), root / ("week1" if i < 2 else "week2") / f"run{i}")
    write_log(make_valid_log(), root / "week2" / "broken")
    _damage(root / "week2" / "broken")
    return root


def test_find_logs_searches_folders_and_rejects_clashing_names(logs, tmp_path):
    found = find_logs([logs])
    assert [p.name for p in found] == ["broken", "run0", "run1", "run2"]
    assert find_logs([logs / "week1" / "run0", logs / "week1"]) == found[1:3]  # no duplicates
    write_log(make_valid_log(), tmp_path / "other" / "run0")
    with pytest.raises(ValueError, match="two logs named 'run0'"):
        find_logs([logs, tmp_path / "other"])
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="empty: no log found"):
        find_logs([tmp_path / "empty"])


def test_exact_odometry_scores_zero_error_over_the_true_distance(tmp_path):
    # The fixture's odometry is exact (0.1 m/s straight, as its reference), so dead
    # reckoning must reproduce the reference: zero error over 0.1 m/s x 4.9 s of travel.
    log_dir = write_log(make_valid_log(50), tmp_path / "straight")
    row = run_batch([log_dir], tmp_path / "out", method="odometry").iloc[0]
    assert row["status"] == "ok" and row["error"] == ""
    assert row["ate_m"] < 1e-12 and row["final_error_m"] < 1e-12 and row["rpe_m"] < 1e-12
    assert row["distance_m"] == pytest.approx(0.49, abs=1e-12)
    assert row["duration_s"] == pytest.approx(4.95, abs=1e-12)  # gyro runs 0.05 s later
    assert np.isnan(row["nees_mean"])  # dead reckoning keeps no covariance


def test_summary_numbers_are_those_of_evaluate(tmp_path):
    out = tmp_path / "out"
    row = run_batch([DATA], out).iloc[0]
    estimate = pd.read_csv(out / DATA.name / "estimate.csv")
    expected = evaluate(pd.read_csv(DATA / "ground_truth.csv"), estimate)
    assert row["method"] == fusion.DEFAULT_METHOD
    assert row["ate_m"] == pytest.approx(expected["ate_rmse_m"], rel=1e-12)
    assert row["nees_mean"] == pytest.approx(expected["nees_mean"], rel=1e-12)
    saved = json.loads((out / DATA.name / "evaluation.json").read_text())
    assert saved["final_error_m"] == pytest.approx(row["final_error_m"], rel=1e-12)
    assert saved["rpe"]["lag_s"] == 1.0


def test_a_damaged_log_fails_alone_and_its_row_names_file_line_and_field(cli, logs, tmp_path):
    out = tmp_path / "out"
    code, stdout, err = cli("batch", logs, "--out", out, "--method", "ekf")
    assert code == 0
    assert err.splitlines() == [f"3 ok, 1 failed -> {out}/summary.csv"]  # no bar off a terminal
    summary = read_summary(out)
    ok = summary[summary["status"] == "ok"]
    assert list(ok["log"]) == ["run0", "run1", "run2"]
    assert np.isfinite(ok[["ate_m", "rpe_m", "nees_mean", "final_error_m"]]).all(axis=None)
    broken = summary.set_index("log").loc["broken"]
    assert broken["status"] == "failed"
    assert broken["error"] == f"{logs / 'week2' / 'broken' / 'gyro.csv'}:5: t: not a number: 'abc'"
    assert np.isnan(broken["ate_m"])
    assert "broken: failed:" in stdout
    code, _, _ = cli("batch", logs, "--out", out, "--strict")
    assert code == 1


def test_a_rerun_skips_fresh_logs_and_redoes_changed_ones(logs, tmp_path, monkeypatch):
    out = tmp_path / "out"
    run_batch([logs], out, method="odometry")
    names = ("run0", "run1", "run2")

    def stamps():
        return {n: (out / n / "result.json").stat().st_mtime_ns for n in (*names, "broken")}

    first = stamps()
    later = time.time() + 5
    os.utime(logs / "week1" / "run1" / "odometry.csv", (later, later))
    again = run_batch([logs], out, method="odometry")
    second = stamps()
    assert second["run0"] == first["run0"] and second["run2"] == first["run2"]
    assert second["run1"] > first["run1"]  # its input changed
    assert second["broken"] > first["broken"]  # failed logs are retried
    assert list(again["status"]) == ["failed", "ok", "ok", "ok"]
    run_batch([logs / "week1" / "run0"], out, method="ekf")  # another method: not fresh
    assert json.loads((out / "run0" / "result.json").read_text())["method"] == "ekf"
    monkeypatch.setattr(batch_logs, "code_version", lambda: "another library")
    run_batch([logs / "week2" / "run2"], out, method="odometry")  # another library: not fresh
    assert stamps()["run2"] > first["run2"]
    _damage(logs / "week2" / "run2", "odometry.csv")
    row = run_batch([logs / "week2" / "run2"], out, method="odometry").iloc[0]
    assert row["status"] == "failed" and "odometry.csv:5: t" in row["error"]
    assert not (out / "run2" / "estimate.csv").exists()  # no stale estimate of a failed log


@pytest.fixture(scope="module")
def scheduler_address(tmp_path_factory):
    """A Dask scheduler and two single-threaded workers on 127.0.0.1, as a user starts them."""
    pytest.importorskip("distributed")
    from distributed import Client

    file = tmp_path_factory.mktemp("dask") / "scheduler.json"
    scheduler = ["distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0"]
    scheduler += ["--dashboard-address", ":0", "--scheduler-file", str(file)]
    worker = ["distributed.cli.dask_worker", "--scheduler-file", str(file), "--nthreads", "1"]
    worker += ["--no-nanny", "--no-dashboard", "--host", "127.0.0.1"]
    procs = [subprocess.Popen([sys.executable, "-m", *scheduler], stderr=subprocess.DEVNULL)]
    try:
        for _ in range(2):
            procs.append(
                subprocess.Popen([sys.executable, "-m", *worker], stderr=subprocess.DEVNULL)
            )
        deadline, address = time.monotonic() + 60, None
        while address is None and time.monotonic() < deadline:
            try:
                address = json.loads(file.read_text())["address"]
            except (FileNotFoundError, json.JSONDecodeError):  # not yet written, or half
                time.sleep(0.1)
        if address is None:
            pytest.fail("the Dask scheduler did not start within 60 s")
        with Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for p in reversed(procs):  # workers first: they say goodbye to a live scheduler
            p.terminate()
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def test_same_summary_serial_process_pool_local_cluster_and_cluster_by_address(
    logs, tmp_path, scheduler_address
):
    found = find_logs([logs])
    serial = tmp_path / "serial"
    for log in found:  # one after the other, in this process
        localize_log(str(log), str(serial / log.name), "ekf")
    runs = {"serial": run_batch([logs], serial, method="ekf")}  # all fresh: summary only
    with ProcessPoolExecutor(2) as ex:
        runs["pool"] = run_batch([logs], tmp_path / "pool", method="ekf", executor=ex)
    with dask_executor(workers=2) as ex:
        runs["local"] = run_batch([logs], tmp_path / "local", method="ekf", executor=ex)
    with dask_executor(scheduler=scheduler_address) as ex:
        runs["address"] = run_batch([logs], tmp_path / "address", method="ekf", executor=ex)
    for name, summary in runs.items():
        pd.testing.assert_frame_equal(summary, runs["serial"], check_exact=True, obj=name)
        for log in found[1:]:  # the estimates of the good logs too, byte for byte
            mine, first = (d / log.name / "estimate.csv" for d in (tmp_path / name, serial))
            assert mine.read_bytes() == first.read_bytes()


def test_run_with_workers_or_scheduler_gives_the_default_result(
    cli, tmp_path, monkeypatch, scheduler_address
):
    results = []
    for i, extra in enumerate(([], ["--scheduler", scheduler_address])):
        monkeypatch.setenv("INDOORLOC_CACHE_DIR", str(tmp_path / f"cache{i}"))  # no cache hits
        code, stdout, _ = cli("run", "coverage", "--quick", "--seeds", "2", "--json", *extra)
        assert code == 0
        results.append(json.loads(stdout))
    assert results[0] == results[1]


def test_default_executor_reaches_run_trials_inside_the_block_only():
    configs = [{"seed": s, "distance_m": 2.0} for s in range(4)]
    submitted = []

    class Counting(ThreadPoolExecutor):
        def submit(self, fn, /, *args, **kwargs):
            submitted.append(kwargs["seed"])
            return super().submit(fn, *args, **kwargs)

    with Counting(2) as ex, default_executor(ex):
        inside = run_trials(odometry_drift_trial, configs, cache=False)
    assert sorted(submitted) == [0, 1, 2, 3]
    outside = run_trials(odometry_drift_trial, configs, cache=False)
    assert len(submitted) == 4 and inside == outside


def test_cluster_options_fail_clearly(cli, monkeypatch, logs, tmp_path):
    monkeypatch.setattr(montecarlo, "SCHEDULER_TIMEOUT_S", 1)
    code, _, err = cli("batch", logs, "--out", tmp_path, "--scheduler", "tcp://127.0.0.1:9")
    assert code == 2 and "no Dask scheduler reachable at tcp://127.0.0.1:9" in err
    assert len(err.strip().splitlines()) == 1
    code, _, err = cli("run", "coverage", "--workers", "0")
    assert code == 2 and "--workers must be at least 1" in err
    code, _, err = cli("batch", logs, "--out", tmp_path, "--method", "nope")
    assert code == 2 and "no method 'nope'" in err


def test_summary_page_shows_every_log_the_figures_and_why_a_log_failed(cli, logs, tmp_path):
    out = tmp_path / "out"
    run_batch([logs], out, method="ekf")
    code, _, _ = cli("report", "--summary", out)
    assert code == 0
    page = (out / "summary.html").read_text()
    cells = re.findall(r"<td[^>]*>([^<]*)</td>", page)
    assert {"run0", "run1", "run2", "broken"} <= {c.strip() for c in cells}
    assert page.count("<svg") == 2  # error per log, NEES per log
    assert "Failed logs" in page and "gyro.csv:5: t: not a number: 'abc'" in page
    assert "<script" not in page and 'src="http' not in page
    code, _, err = cli("report", "--summary", tmp_path / "nothing")
    assert code == 2 and "no batch summary" in err


def test_outputs_inside_a_log_are_refused(logs):
    with pytest.raises(ValueError, match="inside the log"):
        run_batch([logs], logs / "week1" / "run0" / "batch")
    assert batch_logs.is_log_dir(logs / "week1" / "run0")
