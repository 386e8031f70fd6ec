"""Issue 6's targets, through the registered experiments the CLI and the chapter run."""

import json
import math

import numpy as np
import pandas as pd
import pytest

from indoorloc.calibration.realdata import (
    data_dir,
    load_real_log,
    real_gyro_bias,
    still_allan_deviation,
    still_stretches,
)
from indoorloc.cli.main import main
from indoorloc.logs import Log


def test_odometry_calibration_meets_the_targets(capsys):
    assert main(["run", "odometry-calibration", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["true"] == {"Ed": 1.005, "Eb": 1.03}
    # UMBmark: at least ten times better E_max,syst on the robot
    assert out["emax_syst_mm"]["before"] > 1000.0
    assert out["emax_syst_mm"]["before"] / out["emax_syst_mm"]["after"] >= 10.0
    # the exact fit finds both ratios to within the scatter of 5 + 5 runs (~0.05 %)
    assert out["estimated"]["Ed"] == pytest.approx(1.005, abs=5e-4)
    assert out["estimated"]["Eb"] == pytest.approx(1.03, abs=5e-4)
    # the paper's first-order formulas under-correct a 3 % wheelbase error by about a fifth
    assert out["estimated_paper_formulas"]["Eb"] - 1 == pytest.approx(0.03 * 0.8, rel=0.1)
    # the thesis's epsilon within 1 %, and within three of its own sigmas
    eps = out["epsilon"]
    assert abs(eps["estimated"] / eps["true"] - 1) < 0.01
    assert abs(eps["estimated"] - eps["true"]) < 3 * eps["std"]


def test_gyro_calibration_meets_the_targets(capsys):
    assert main(["run", "gyro-calibration", "--json", "--quick"]) == 0
    out = json.loads(capsys.readouterr().out)
    b, s = out["bias_deg_s"], out["scale"]
    assert b["rest_s"] == 60.0
    assert abs(b["estimated"] - b["true"]) < 0.02
    # the stated sigma is N / sqrt(60 s) for the ADXRS150-class noise, 0.0065 deg/s
    assert b["std"] == pytest.approx(0.05 / math.sqrt(60.0), rel=0.05)
    assert abs(s["estimated"] - s["true"]) < 3 * s["std"] + 1e-4
    assert out["allan"]["arw_deg_s_sqrt_hz"] == pytest.approx(0.05, rel=0.03)


def _log(t_wheels, ticks, t_gyro, omega):
    wheels = pd.DataFrame({"t": t_wheels, "ticks_left": ticks, "ticks_right": ticks})
    return Log(streams={"wheels": wheels, "gyro": pd.DataFrame({"t": t_gyro, "omega_z": omega})})


def test_still_stretches_from_encoder_counts():
    t_w = np.arange(0.0, 30.0, 0.025)
    # 10 counts in each of (10.0, 10.025] .. (19.95, 19.975]: 6.5 mm/s on the Pioneer's wheels
    ticks = 10 * np.cumsum((t_w > 10.0) & (t_w < 20.0))
    t_g = np.arange(0.0, 30.0, 0.01)
    got = still_stretches(_log(t_w, ticks, t_g, np.zeros_like(t_g)), min_s=3.0, margin_s=0.5)
    spans = [(t_g[a], t_g[b - 1]) for a, b in got]
    assert len(spans) == 2
    # half a second clear of the first encoder sample (it ends no interval), of the
    # first and of the last moving one
    assert spans[0][0] == pytest.approx(0.5, abs=0.011)
    assert spans[0][1] == pytest.approx(10.0 - 0.5, abs=0.011)
    assert spans[1][0] == pytest.approx(19.975 + 0.5, abs=0.011)


@pytest.mark.skipif(data_dir() is None, reason="real datasets not available")
def test_real_gyro_biases():
    """UCSD runs stand still at both ends; the Husky once; the Jackal never."""
    table = real_gyro_bias()
    ucsd = table[table["log"].str.startswith("ucsd")]
    assert len(ucsd) == 6
    assert ucsd["duration_s"].min() >= 3.0
    # a MEMS IMU at room temperature: a few hundredths of a deg/s, far below the
    # thesis gyro's 0.3 deg/s
    assert ucsd["bias_deg_s"].abs().max() < 0.1
    # the 1 s Allan deviation exceeds white noise's N / sqrt(1 s): correlated noise
    white_1s = ucsd["noise_deg_s"] / np.sqrt(ucsd["rate_hz"])
    assert np.all(ucsd["adev_1s_deg_s"] > 1.5 * white_1s)
    assert table.loc[table["log"] == "rl-test2", "duration_s"].tolist() == [0.0]
    assert still_allan_deviation(load_real_log("rl-test2")) is None
    # the UCSD IMU's noise is correlated: over 0.1-1 s its Allan deviation stays at
    # about twice that of uncorrelated samples (it rises before it falls)
    tau, adev, white = still_allan_deviation(load_real_log("ucsd-21"))
    band = (tau > 0.1) & (tau < 1.0)
    assert np.all(adev[band] > 1.8 * white[band])
    assert adev[0] < white[0]  # at one sample: smoothed, below white


def test_real_data_experiment_says_when_the_data_is_missing(monkeypatch, tmp_path, capsys):
    monkeypatch.setenv("INDOORLOC_DATA_DIR", str(tmp_path / "absent"))
    assert data_dir() is None
    assert main(["run", "gyro-bias-real", "--json"]) == 2
    assert "set INDOORLOC_DATA_DIR" in capsys.readouterr().err
