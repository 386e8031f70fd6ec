"""The reproduction scorecard: every thesis table, figure group and claim beside ours.

One function, :func:`scorecard`, runs the registered experiments that hold the book's
numbers (through the Monte Carlo runner, so a result computed for a chapter is the same
cached result here) and turns them into one row per thesis item with a verdict:

``reproduced``
    our value (or its 95 % interval) meets the thesis's number or range;
``disagrees``
    it does not; the row gives the reason;
``fitted``
    a model parameter was chosen to land on this very number, so agreement is an input
    to the simulation, not evidence;
``built``
    a feature, method or piece of future work the thesis describes without a number,
    rebuilt and measured here.

Chapters quote their verdicts from this module's :data:`FITTED` and :func:`scorecard`,
so two chapters cannot give the thesis two verdicts.
"""

from __future__ import annotations

import pandas as pd

from . import register

__all__ = [
    "FITTED",
    "VERDICTS",
    "northstar_rows",
    "scorecard",
    "table2_rows",
    "table3_claims",
    "table3_rows",
]

VERDICTS = ("reproduced", "disagrees", "fitted", "built")

FITTED = {
    ("Table 3", "experiment 1", "gyrodometry"): (
        "the lab robot's tyre scale was set to this band's centre"
    ),
    ("Table 2", "low", "classical"): "the rig's sampling jitter was chosen to land this row",
    ("Table 2", "high", "classical"): "the rig's sampling jitter was chosen to land this row",
    ("Sec. 4.5", "linear law", "convergence"): "the motor's inertia was fitted to it",
    ("Sec. 4.7", "Northstar"): (
        "the Northstar model's nine parameters were fitted to these figures"
    ),
}
"""Items whose agreement with the thesis was put into the simulation, with why."""

_NORTHSTAR_FITTED = ("Sec. 4.7", "Northstar")

_DISAGREE_REASONS = {
    "experiment 2": (
        "our stand-in for the undescribed Fig. 41 path ends inside Northstar's good disc"
    ),
    "northstar_at_3m": "the Northstar model's far field is too pessimistic at 3 m",
    "Table 2": "the thesis's 1 ms counting window cannot reach this; see the speed chapter",
}


def _verdict(key, lo: float, hi: float, thesis_lo: float, thesis_hi: float) -> str:
    if key in FITTED:
        return "fitted"
    return "reproduced" if lo <= thesis_hi and hi >= thesis_lo else "disagrees"


def _fmt_range(lo: float, hi: float) -> str:
    return f"{lo:.3g}" if lo == hi else f"{lo:.3g}–{hi:.3g}"


def _row(item, case, what, thesis, ours, verdict, why="") -> dict:
    """One row of the scorecard."""
    return {"item": item, "case": case, "what": what, "thesis": thesis, "ours": ours,
            "verdict": verdict, "why": why}  # fmt: skip


def table3_rows(table: dict) -> list[dict]:
    """Table 3's cells, each with our mean and 95 % interval over seeds (thesis reading)."""
    from ..plots.tables import method_name
    from .fusion_thesis import THESIS_TABLE3_PCT

    cells = {
        "experiment1": {
            "odometry": "odometry",
            "gyrodometry": "gyrodometry",
            "northstar_within_2m": "northstar",
            "northstar_at_3m": None,
            "method1": "method1",
            "method2": "method2",
        },
        "experiment2": {m: m for m in THESIS_TABLE3_PCT["experiment2"]},
    }
    rows = []
    for exp, methods in cells.items():
        label = f"experiment {exp[-1]}"
        for ours_key, thesis_key in methods.items():
            if ours_key not in table.get(exp, {}):
                continue
            lo_t, hi_t = (10.0, 10.0) if thesis_key is None else THESIS_TABLE3_PCT[exp][thesis_key]
            e = table[exp][ours_key]["error_pct"]
            ci = e["ci95"]
            lo, hi = (e["mean"], e["mean"]) if ci[0] is None else (ci[0], ci[1])
            key = ("Table 3", label, ours_key.replace("_within_2m", ""))
            verdict = _verdict(key, lo, hi, lo_t, hi_t)
            reason = FITTED.get(key, "")
            if verdict == "disagrees":
                reason = _DISAGREE_REASONS.get(ours_key) or _DISAGREE_REASONS.get(label, "")
            rows.append(
                _row(
                    "Table 3",
                    label,
                    method_name(ours_key),
                    f"{_fmt_range(lo_t, hi_t)} %",
                    f"{e['mean']:.3g} % [{lo:.3g}, {hi:.3g}]",
                    verdict,
                    reason,
                )
            )
    return rows


def table3_claims(table: dict) -> list[dict]:
    """The thesis's ranking claims from Table 3, checked on the means over seeds."""
    from .table3 import targets

    rows = []
    for name, (ok, _) in targets(table).items():
        exp, claim = name.split(": ", 1)
        if "ekf" in claim:
            continue  # our filters' targets, not the thesis's claims
        rows.append(
            _row(
                "Table 3, ranking",
                f"experiment {exp[-1]}",
                claim,
                "claimed",
                "holds" if ok else "does not hold",
                "reproduced" if ok else "disagrees",
                "" if ok else _DISAGREE_REASONS.get(f"experiment {exp[-1]}", ""),
            )
        )
    return rows


def table2_rows(speed: dict) -> list[dict]:
    """Table 2's cells: the thesis's four estimators at the two speeds (Eq. 18, %)."""
    from .speed_estimation import THESIS_TABLE2

    rows = []
    for case, per_estimator in THESIS_TABLE2.items():
        for name, (lo_t, hi_t) in per_estimator.items():
            e = speed[case][name]
            key = ("Table 2", case, name)
            verdict = _verdict(key, e["min"], e["max"], lo_t, hi_t)
            reason = FITTED.get(key, _DISAGREE_REASONS["Table 2"] if verdict == "disagrees" else "")
            rows.append(
                _row(
                    "Table 2",
                    f"{case} speed",
                    name,
                    f"{_fmt_range(lo_t, hi_t)} %",
                    f"{_fmt_range(e['min'], e['max'])} %",
                    verdict,
                    reason,
                )
            )
    return rows


def northstar_rows(comparison: list[dict]) -> list[dict]:
    """The thesis's Northstar figures (Sec. 4.7) beside the model's, every one fitted.

    ``comparison`` is :func:`indoorloc.experiments.northstar.thesis_comparison`, the
    table the sensors chapter shows, so the two pages quote the same numbers.
    """
    rows = []
    for r in comparison:
        if r["thesis"] is None:
            thesis = "from 1.5 m, no rate given"
            why = "the model was fitted to a rate we chose, 2 % at 1.5 m"
        else:
            thesis, why = f"{r['thesis']:.3g} {r['unit']}", FITTED[_NORTHSTAR_FITTED]
        rows.append(
            _row(
                "Sec. 4.7, Northstar",
                "position" if r["unit"] == "cm" else "heading",
                r["quantity"],
                thesis,
                f"{r['model']:.3g} {r['unit']}",
                "fitted",
                why,
            )
        )
    return rows


def scorecard(seeds: int = 8, executor=None) -> pd.DataFrame:
    """One row per thesis item: the thesis's number, ours, and a verdict (:data:`VERDICTS`).

    Runs the registered experiments ``table3`` (``seeds`` seeds), ``speed-estimation``
    and ``navigation`` through :func:`~indoorloc.experiments.montecarlo.run_trials`, so
    each is computed once per version of the library, and takes the Northstar figures
    from :func:`~indoorloc.experiments.northstar.thesis_comparison`, as the sensors
    chapter does.
    """
    from .montecarlo import run_trials
    from .table3 import aggregate, table3_configs, table3_trial

    configs = table3_configs(seed=0, seeds=seeds)
    table = aggregate(run_trials(table3_trial, configs, executor=executor), configs)
    from .northstar import thesis_comparison

    names = ("speed-estimation", "navigation")
    speed, nav = run_trials(_experiment, [{"name": n} for n in names], executor=executor)
    rows = [*table2_rows(speed), *northstar_rows(thesis_comparison()), *table3_rows(table),
            *table3_claims(table)]  # fmt: skip
    rows.append(
        _row(
            "Eq. 25-26, go to pose",
            "",
            "random goals reached within 1 cm and 2°",
            "reaches its goals (no figure)",
            f"{nav['converged_fraction']:.0%} of {nav['trials']}",
            "reproduced" if nav["converged_fraction"] == 1.0 else "disagrees",
        )
    )
    frame = pd.DataFrame(rows, columns=["item", "case", "what", "thesis", "ours", "verdict", "why"])
    if not frame["verdict"].isin(VERDICTS).all():
        raise ValueError(f"unknown verdicts: {set(frame['verdict']) - set(VERDICTS)}")
    return frame


def _experiment(name: str) -> dict:
    from . import run

    return run(name)


@register("reproduction", "the reproduction scorecard: every thesis item, ours, and a verdict")
def reproduction(seed: int = 0, seeds: int = 1, quick: bool = False) -> dict:
    frame = scorecard(seeds=2 if quick else max(seeds, 8))
    counts = frame["verdict"].value_counts().to_dict()
    return {"rows": frame.to_dict(orient="records"), "verdicts": counts, "items": len(frame)}
