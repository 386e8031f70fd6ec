"""The batch factor graph's solve time beside the EKF over the same log, per target.

``smoother_*``: a matched log (the EKF's own noise model) with beacon fixes and landmark
sightings, long enough for a graph of about 70k factors (the graph's target: solved in
10 s; ``quick``: a tenth, so that ``indoorloc bench --quick`` stays short). Reported:
the number of factors, the seconds to build and solve the graph (its calibration rounds
included), the seconds to compute every keyframe's marginal covariance and carry the
output, the EKF's seconds over the whole log, and the ratio of the solve to the EKF.

``smoother_exp2_*`` and, where the logs are available (``INDOORLOC_DATA_DIR``) and not
``quick``, ``smoother_mrclam_*`` and ``smoother_enmt482_*``: the same figures on the
logs of the accuracy targets, with the configurations the tests score.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from . import register_bench


def _times(log, key: str, params=None, ekf_params=None) -> dict:
    from ..fusion import localize, make

    tic = time.perf_counter()
    localize(log, "ekf", **({} if ekf_params is None else {"params": ekf_params}))
    ekf_s = time.perf_counter() - tic
    smoother = make("smoother", log, **({} if params is None else {"params": params}))
    localize(log, smoother)
    return {
        f"{key}_factors": smoother.factors,
        f"{key}_solve_s": smoother.solve_s,
        f"{key}_marginals_s": smoother.marginals_s,
        f"{key}_rounds": smoother.rounds,
        f"{key}_iterations": smoother.iterations,
        f"{key}_ekf_s": ekf_s,
        f"{key}_solve_over_ekf": smoother.solve_s / ekf_s,
    }


@register_bench("factor_graph")
def factor_graph_times(quick: bool = False) -> dict:
    from .. import datasets
    from ..experiments import consistent_filter as cf
    from ..experiments.fusion_thesis import simulated_run
    from ..fusion.ekf import SCALE_EKF_PARAMS
    from ..fusion.factor_graph import GraphParams
    from ..report import prepare

    duration_s = 400.0 if quick else 4000.0  # about 18 factors per second of this log
    cfg = replace(cf.STOPS, duration_s=duration_s, landmark_period_s=0.2)
    out = _times(cf.matched_log(np.random.default_rng(0), cfg), "smoother")
    out.update(_times(simulated_run("exp2", seed=1), "smoother_exp2"))
    if quick:
        return out
    real = GraphParams(ekf_params=SCALE_EKF_PARAMS)  # the real-robots chapter's configuration
    for name, key in (("mrclam-ds4-robot3", "smoother_mrclam"), ("enmt482", "smoother_enmt482")):
        if datasets.available(name):
            log, _ = prepare(datasets.load_log(name))
            out.update(_times(log, key, real, SCALE_EKF_PARAMS))
    return out
