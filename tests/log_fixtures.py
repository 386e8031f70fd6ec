"""A small valid log that tests damage in one place at a time."""

from __future__ import annotations

import numpy as np
import pandas as pd

from indoorloc.logs import Log


def make_valid_log(n: int = 50) -> Log:
    t = np.arange(n) * 0.1
    return Log(
        meta={
            "format_version": 1,
            "robot": {"wheel_diameter_m": 0.195, "wheelbase_m": 0.33},
            "sensors": {"northstar": {"mount": {"x_m": 0.1, "y_m": 0.0, "theta_rad": 0.0}}},
            "source": {"name": "test fixture"},
        },
        streams={
            "odometry": pd.DataFrame({"t": t, "v": np.full(n, 0.1), "omega": np.zeros(n)}),
            "gyro": pd.DataFrame({"t": t + 0.05, "omega_z": np.full(n, 0.005)}),
            "beacon": pd.DataFrame(
                {"t": t[::10], "x": t[::10] * 0.1, "y": 0.0, "theta": 0.0, "room": 0}
            ),
            "landmarks": pd.DataFrame({"landmark_id": [6, 7], "x": [1.0, 2.0], "y": [0.5, -0.5]}),
            "landmark_obs": pd.DataFrame(
                {
                    "t": [1.0, 1.0, 2.0],
                    "landmark_id": [6, 7, 6],
                    "range": [1.2, 2.1, 0.9],
                    "bearing": [0.4, -0.2, 0.6],
                }
            ),
            "ground_truth": pd.DataFrame(
                {"t": t, "x": t * 0.1, "y": np.zeros(n), "theta": np.zeros(n)}
            ),
        },
    )
