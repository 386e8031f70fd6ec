"""The batch factor graph's solve time beside the EKF over the same log.

The log is a matched log (the EKF's own noise model) with beacon fixes and landmark
sightings, long enough for a graph of about 70k factors (``quick``: a tenth). Reported:
the number of factors, the seconds to build and solve the graph (its calibration rounds
included; the graph's target: 70k factors in 10 s), the seconds to compute every
keyframe's marginal covariance and carry the output, the EKF's seconds over the whole
log, and the ratio of the solve to the EKF.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from . import register_bench


@register_bench("factor_graph")
def factor_graph_times(quick: bool = False) -> dict:
    from ..experiments import consistent_filter as cf
    from ..fusion import localize, make

    duration_s = 450.0 if quick else 4500.0  # about 16 factors per second of this log
    cfg = replace(cf.STOPS, duration_s=duration_s, landmark_period_s=0.2)
    log = cf.matched_log(np.random.default_rng(0), cfg)
    tic = time.perf_counter()
    localize(log, "ekf")
    ekf_s = time.perf_counter() - tic
    smoother = make("smoother", log)
    localize(log, smoother)
    return {
        "smoother_factors": smoother.factors,
        "smoother_solve_s": smoother.solve_s,
        "smoother_marginals_s": smoother.marginals_s,
        "smoother_rounds": smoother.rounds,
        "smoother_ekf_s": ekf_s,
        "smoother_solve_over_ekf": smoother.solve_s / ekf_s,
    }
