"""Tables for people: headers in words with units, three significant figures.

Every chapter formats its tables with :func:`table`; a chapter passes the library's
results as a DataFrame and the headers it wants the reader to see.
"""

from __future__ import annotations

import math
from numbers import Integral, Real

import numpy as np
import pandas as pd
from pandas.io.formats.style import Styler

__all__ = ["METHOD_NAMES", "method_name", "significant", "table"]

METHOD_NAMES = {
    "odometry": "odometry",
    "calibrated_odometry": "calibrated odometry",
    "gyrodometry": "gyrodometry (thesis's filter)",
    "gyrodometry_switching": "gyrodometry (switching rule)",
    "northstar": "Northstar",
    "northstar_within_2m": "Northstar within 2 m",
    "northstar_at_3m": "Northstar at 3 m",
    "method1": "method 1",
    "method2": "method 2",
    "ekf": "EKF",
    "ekf+rts": "EKF + RTS smoother",
    "ekf_coloured": "EKF, coloured beacon errors",
    "ekf_coloured_thinned": "EKF, coloured errors, thinned fixes",
    "ukf": "UKF",
    "pf": "particle filter",
    "recommended": "recommended estimator",
    "smoother": "factor graph, batch",
    "isam2": "factor graph, iSAM2",
    "ekf_scale": "EKF with odometry scales",
    "t_method": "T method",
    "mt_method": "M/T method",
    "least_squares": "least squares",
    "kalman": "Kalman filter",
}
"""Registered method and estimator names as a reader should see them in a table or legend."""


def method_name(key: str) -> str:
    """The reader's name of a registered method (:data:`METHOD_NAMES`), else ``key``."""
    return METHOD_NAMES.get(key, key)


def significant(value, digits: int = 3) -> str:
    """``value`` to ``digits`` significant figures, without an exponent where one is not needed.

    1234.5 -> "1230", 0.012345 -> "0.0123", 2.0 -> "2.00"; integers and text are printed
    as they are; NaN is a dash; booleans are "yes" and "no". Magnitudes below 1e-3 or
    from 1e6 up use an exponent.
    """
    if isinstance(value, bool | np.bool_):
        return "yes" if value else "no"
    if not isinstance(value, Real):
        return str(value)
    if isinstance(value, Integral):
        return str(value)
    if math.isnan(value):
        return "–"
    if value == 0 or math.isinf(value):
        return f"{value:g}"
    magnitude = math.floor(math.log10(abs(value)))
    if magnitude < -3 or magnitude >= 6:
        return f"{value:.{digits - 1}e}"
    rounded = round(value, digits - 1 - magnitude)
    # Rounding can carry into the next decade (9.996 -> 10.0).
    magnitude = math.floor(math.log10(abs(rounded))) if rounded else magnitude
    return f"{rounded:.{max(digits - 1 - magnitude, 0)}f}"


def table(
    df: pd.DataFrame | pd.Series,
    columns: dict[str, str] | None = None,
    *,
    index: str | bool | None = None,
    digits: int = 3,
) -> Styler:
    """A styled table: chosen columns, readable headers, ``digits`` significant figures.

    Parameters
    ----------
    df
        The results; a Series becomes a one-column table.
    columns
        ``{column: header}``: the columns to show, in this order, under these headers
        (a header carries its unit, "ATE (m)"). None shows every column as named.
    index
        A header for the index, shown as the first column; False hides the index; None
        keeps it as it is.
    digits
        Significant figures of every real number.

    Returns
    -------
    pandas.io.formats.style.Styler
    """
    frame = df.to_frame() if isinstance(df, pd.Series) else df
    if columns is not None:
        missing = [c for c in columns if c not in frame.columns]
        if missing:
            raise KeyError(f"table: no column(s) {missing} in {list(frame.columns)}")
        frame = frame[list(columns)].rename(columns=columns)
    if isinstance(index, str):
        # The index becomes the first column: one header row, not two.
        frame = frame.rename_axis(index).reset_index()
    styler = frame.style.format(lambda v: significant(v, digits))
    if index is not None:
        styler = styler.hide(axis="index")
    return styler
