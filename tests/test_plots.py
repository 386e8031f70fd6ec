"""The book's figure and table helpers: what a reader sees in a table, figures built once."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from matplotlib import pyplot as plt

from indoorloc.experiments import odometry as odo_exp
from indoorloc.plots import figures, odometry, sensors, tables


@pytest.mark.parametrize(
    ("value", "text"),
    [
        (1234.5, "1230"),
        (0.012345, "0.0123"),
        (2.0, "2.00"),
        (9.996, "10.0"),
        (-0.5, "-0.500"),
        (1.0324538669514596, "1.03"),
        (123.4, "123"),
        (1e-5, "1.00e-05"),
        (2.5e7, "2.50e+07"),
        (np.float64(0.1234), "0.123"),
        (3, "3"),
        (np.int64(512), "512"),
        (math.nan, "–"),
        (0.0, "0"),
        (True, "yes"),
        (np.bool_(False), "no"),
        ("exp2", "exp2"),
    ],
)
def test_significant_figures(value, text):
    assert tables.significant(value) == text


def test_significant_keeps_every_digit_asked_for():
    assert tables.significant(1.0364, digits=5) == "1.0364"
    assert tables.significant(97.21, digits=4) == "97.21"


def test_table_shows_chosen_columns_under_their_headers():
    df = pd.DataFrame({"nees_mean": [1.0324538669514596], "raw": [2.0]}, index=["ekf"])
    html = tables.table(df, columns={"nees_mean": "mean NEES (1)"}, index="method").to_html()
    assert "mean NEES (1)" in html and ">1.03<" in html and "method" in html
    assert "nees_mean" not in html and "raw" not in html and "1.0324" not in html


def test_table_names_a_missing_column():
    with pytest.raises(KeyError, match="ate_m"):
        tables.table(pd.DataFrame({"x": [1.0]}), columns={"ate_m": "ATE (m)"})


def test_figures_are_not_left_open_in_pyplot():
    # a glued figure must not be shown a second time at the end of its cell
    before = plt.get_fignums()
    fig, ax = figures.figure(1, 2)
    assert len(ax) == 2 and plt.get_fignums() == before
    assert fig.get_layout_engine() is not None


def test_integration_figure_keeps_every_scheme_visible():
    fig = odometry.integration_error(odo_exp.odometry_integration(quick=True))
    ax = fig.axes[0]
    assert ax.get_xlabel().endswith("(s)") and ax.get_ylabel().endswith("(m)")
    lines = {line.get_label(): line for line in ax.get_lines()}
    assert len(lines) == 4
    # Euler's and the thesis's errors coincide: one of them must be dashed over the other
    euler = next(v for k, v in lines.items() if k.startswith("Euler"))
    thesis = next(v for k, v in lines.items() if k.startswith("thesis"))
    np.testing.assert_allclose(euler.get_ydata(), thesis.get_ydata(), rtol=1e-9)
    assert thesis.get_linestyle() != euler.get_linestyle()


def test_northstar_light_has_labelled_axes():
    from indoorloc.sensors.northstar import NorthstarParams

    ax = sensors.northstar_light(NorthstarParams()).axes[0]
    assert ax.get_xlabel() and ax.get_ylabel()
    assert len(ax.get_legend().get_texts()) == 4


def test_animation_html_needs_nothing_from_a_cdn():
    from matplotlib.animation import FuncAnimation

    fig, ax = figures.figure()
    (line,) = ax.plot([0, 1], [0, 1])
    html = figures.animation_html(FuncAnimation(fig, lambda i: (line,), frames=2))
    assert "https://" not in html.split("<script", 1)[0]
    assert "font-awesome" not in html and "fa-play" in html
