"""The reproduction scorecard's verdicts follow from the numbers, one rule for every row."""

from indoorloc.experiments import reproduction as rep
from indoorloc.experiments.fusion_thesis import THESIS_TABLE3_PCT
from indoorloc.experiments.speed_estimation import THESIS_TABLE2


def _cell(mean, lo, hi):
    return {"error_pct": {"mean": mean, "min": lo, "max": hi, "ci95": [lo, hi]}}


def _table(exp2_pct=None):
    exp1 = {m: _cell(*(3 * [sum(r) / 2])) for m, r in THESIS_TABLE3_PCT["experiment1"].items()}
    exp1["northstar_within_2m"] = exp1["northstar"]
    exp1["northstar_at_3m"] = _cell(15.0, 14.0, 16.0)
    exp2 = {
        m: _cell(*(3 * [sum(r) / 2 if exp2_pct is None else exp2_pct]))
        for m, r in THESIS_TABLE3_PCT["experiment2"].items()
    }
    return {"experiment1": exp1, "experiment2": exp2}


def _by_what(rows, case):
    return {r["what"]: r for r in rows if r["case"] == case}


def test_a_value_inside_the_thesis_range_is_reproduced_unless_it_was_fitted():
    rows = _by_what(rep.table3_rows(_table()), "experiment 1")
    assert rows["method 2"]["verdict"] == "reproduced"
    assert rows["gyrodometry (thesis's filter)"]["verdict"] == "fitted"
    assert "tyre" in rows["gyrodometry (thesis's filter)"]["why"]


def test_an_interval_apart_from_the_thesis_disagrees_and_says_why():
    rows = rep.table3_rows(_table(exp2_pct=0.5))  # below every range
    exp2 = _by_what(rows, "experiment 2")
    assert {r["verdict"] for r in exp2.values()} == {"disagrees"}
    assert all(r["why"] for r in exp2.values())
    far = _by_what(rows, "experiment 1")["Northstar at 3 m"]
    assert far["verdict"] == "disagrees" and "far field" in far["why"]


def test_an_interval_that_touches_the_range_counts_as_reproduced():
    table = _table()
    hi = THESIS_TABLE3_PCT["experiment2"]["method2"][1]
    table["experiment2"]["method2"] = _cell(hi + 0.5, hi - 0.01, hi + 1.0)
    assert _by_what(rep.table3_rows(table), "experiment 2")["method 2"]["verdict"] == "reproduced"
    table["experiment2"]["method2"] = _cell(hi + 0.5, hi + 0.01, hi + 1.0)
    assert _by_what(rep.table3_rows(table), "experiment 2")["method 2"]["verdict"] == "disagrees"


def test_the_thesis_ranking_claims_are_checked_on_the_means():
    table = _table()
    claims = {(r["case"], r["what"]): r["verdict"] for r in rep.table3_claims(table)}
    # at the centres of the thesis's ranges odometry is worst in both experiments
    assert claims[("experiment 1", "odometry worst")] == "reproduced"
    table["experiment2"]["odometry"] = _cell(0.1, 0.1, 0.1)
    claims = {(r["case"], r["what"]): r["verdict"] for r in rep.table3_claims(table)}
    assert claims[("experiment 2", "odometry worst")] == "disagrees"


def test_table2_classical_rows_are_marked_fitted():
    speed = {
        case: {n: {"min": lo, "max": hi, "mean": (lo + hi) / 2} for n, (lo, hi) in row.items()}
        for case, row in THESIS_TABLE2.items()
    }
    rows = rep.table2_rows(speed)
    verdicts = {(r["case"], r["what"]): r["verdict"] for r in rows}
    assert verdicts[("low speed", "classical")] == "fitted"
    assert verdicts[("high speed", "linear")] == "reproduced"


def test_northstar_rows_quote_the_sensors_chapter_comparison_and_are_all_fitted():
    comparison = [
        {"key": "mean position within 2 m", "quantity": "mean position within 2 m",
         "unit": "cm", "model": 6.01, "thesis": 6.0},
        {"key": "sign-flip rate at 1.5 m", "quantity": "sign-flip rate at 1.5 m",
         "unit": "%", "model": 1.77, "thesis": None},
    ]  # fmt: skip
    rows = rep.northstar_rows(comparison)
    assert [r["ours"] for r in rows] == ["6.01 cm", "1.77 %"]
    assert {r["verdict"] for r in rows} == {"fitted"}
    assert all(r["why"] for r in rows)
