"""Speed from encoder pulses (thesis Sec. 2.1.3, 4.4, 4.5; Table 1-2, Fig. 20-25).

Every number of the chapter "Speed from encoder pulses" and of
``indoorloc run speed-estimation`` comes from here: the simulated rig of
``simulation.motor_rig`` at 3 V and 5 V, each estimator of ``estimators.speed`` on the
same pulses, the relative error of Eq. 18 against the tachometer, the delay of each
estimator on a speed ramp, its convergence time and its error over the whole speed range.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..estimators.speed import (
    LAWS,
    RPM,
    TABLE1_HIGH,
    TABLE1_LOW,
    AdaptiveParams,
    KalmanSpeedParams,
    adaptive_speed,
    classical_speed,
    kalman_speed,
    least_squares_speed,
    mt_speed,
    relative_error_percent,
    sampling_time_exponential,
    sampling_time_linear,
    sampling_time_nonlinear,
    t_method_speed,
)
from ..sensors.encoder import EncoderParams, IncrementalEncoder
from ..simulation.motor_rig import RIG_ENCODER, DaqCounter, RigParams, RigRun, run_rig
from . import register

__all__ = [
    "CASES",
    "ESTIMATORS",
    "READINGS",
    "THESIS_TABLE2",
    "case",
    "convergence_time",
    "encoder_characterisation",
    "error_stats",
    "estimate_all",
    "ramp_delays",
    "readings_table",
    "speed_sweep",
    "tradeoff",
    "window_sweep",
]

ESTIMATORS = (
    "classical",
    "linear",
    "nonlinear",
    "exponential",
    "t_method",
    "mt_method",
    "least_squares",
    "kalman",
)
"""Estimator names, the thesis's four first (the keys of the command line's JSON)."""

CASES = {"low": (3.0, TABLE1_LOW), "high": (5.0, TABLE1_HIGH)}
"""The thesis's two speeds: supply voltage and Table 1 row."""

THESIS_TABLE2 = {
    "low": {"classical": (3.5, 5.0), "linear": (1.0, 1.2), "nonlinear": (1.2, 1.5),
            "exponential": (2.5, 3.0)},
    "high": {"classical": (4.0, 5.5), "linear": (1.0, 1.1), "nonlinear": (1.1, 1.4),
             "exponential": (2.8, 3.0)},
}  # fmt: skip
"""Thesis Table 2: relative speed error (%), min to max."""


def _table_for(speed_rad_s: float) -> AdaptiveParams:
    """The Table 1 row whose w0 is nearer (for speeds between or beyond the two)."""
    return min((TABLE1_LOW, TABLE1_HIGH), key=lambda p: abs(p.w0_rad_s - speed_rad_s))


def estimate_all(
    new_counter,
    edge_times_s,
    edge_counts,
    duration_s: float,
    rad_per_count: float,
    counts_per_rev: int,
    table1: AdaptiveParams,
    capture_clock_hz: float,
    period_s: float = 1e-3,
    kalman: KalmanSpeedParams | None = None,
) -> dict:
    """Every estimator on one record: ``{name: (t_s, speed_rad_s)}``.

    Each window method latches its own counter read-out from ``new_counter()`` (the
    same jitter stream for each, as if each had the rig to itself); edge methods run at
    the base period from the edges captured so far. The least-squares fit spans one
    revolution of edges.
    """
    out = {"classical": classical_speed(new_counter(), duration_s, period_s, rad_per_count)}
    for law in LAWS:
        t, w, _ = adaptive_speed(law, new_counter(), duration_s, rad_per_count, table1)
        out[law] = (t, w)
    tk = np.arange(1, round(duration_s / period_s) + 1) * period_s
    te, ce = edge_times_s, edge_counts
    out["t_method"] = (tk, t_method_speed(te, ce, tk, rad_per_count))
    out["mt_method"] = (tk, mt_speed(te, ce, tk, rad_per_count))
    out["least_squares"] = (tk, least_squares_speed(te, ce, tk, rad_per_count, counts_per_rev))
    out["kalman"] = (tk, kalman_speed(te, ce, tk, rad_per_count, capture_clock_hz, kalman))
    return {name: out[name] for name in ESTIMATORS}


def _estimate_run(run: RigRun, table1: AdaptiveParams) -> dict:
    enc = run.params.encoder
    return estimate_all(
        run.counter,
        run.edge_times_s,
        run.edge_counts,
        run.duration_s,
        run.rad_per_count,
        enc.counts_per_rev,
        table1,
        enc.capture_clock_hz,
        run.params.sample_period_s,
    )


def error_stats(run: RigRun, t_s, speed_rad_s, t_from_s: float) -> dict:
    """Eq. 18 against the tachometer, summarised the way Table 2 reads.

    Each tachometer reading (gate) wholly after ``t_from_s`` is compared with the
    estimates made during its gate: the gate's value is their mean absolute relative
    error. Returns min, max and mean over the gates (percent).
    """
    t = np.asarray(t_s)
    gate = run.params.tachometer.gate_s
    starts = run.tach_gate_start_s[run.tach_gate_start_s >= t_from_s - 1e-9]
    ref = run.tach_reference_at(t)
    err = np.abs(relative_error_percent(speed_rad_s, ref))
    per_gate = []
    for s in starts:
        sel = (t >= s) & (t < s + gate) & np.isfinite(err)
        if sel.any():
            per_gate.append(float(err[sel].mean()))
    if not per_gate:
        raise ValueError(f"no tachometer gate after t = {t_from_s} s in a {run.duration_s} s run")
    g = np.array(per_gate)
    return {"min": float(g.min()), "max": float(g.max()), "mean": float(g.mean())}


def convergence_time(
    t_s, speed_rad_s, final_rad_s: float, band: float = 0.02, window_s: float = 0.05
) -> float:
    """First time after which the ``window_s`` running mean of the estimate stays within
    ``band`` (relative) of the final speed. The running mean keeps an estimator's noise,
    which Eq. 18 already charges, from counting as not having converged."""
    t = np.asarray(t_s)
    w = np.nan_to_num(np.asarray(speed_rad_s, float))
    c = np.concatenate([[0.0], np.cumsum(w)])
    i0 = np.searchsorted(t, t - window_s, side="left")
    mean = (c[1:] - c[i0]) / (np.arange(1, t.size + 1) - i0)
    outside = np.flatnonzero(np.abs(mean - final_rad_s) > band * final_rad_s)
    if outside.size == 0:
        return float(t[0])
    if outside[-1] == t.size - 1:
        return math.nan
    return float(t[outside[-1] + 1])


def case(
    name: str,
    duration_s: float = 2.0,
    seed: int = 0,
    t_from_s: float = 1.0,
    params: RigParams | None = None,
) -> dict:
    """One of the thesis's two runs (``"low"`` or ``"high"``), from switch-on.

    Returns the run, every estimate, Table-2-style errors after ``t_from_s``, and each
    estimator's convergence time to within 2 % of the final tachometer reading.
    """
    voltage, table1 = CASES[name]
    run = run_rig(voltage, duration_s, seed=seed, params=params)
    est = _estimate_run(run, table1)
    final = float(np.mean(run.tach_rpm[run.tach_gate_start_s >= t_from_s])) * RPM
    return {
        "run": run,
        "table1": table1,
        "estimates": est,
        "errors": {k: error_stats(run, t, w, t_from_s) for k, (t, w) in est.items()},
        "convergence_s": {k: convergence_time(t, w, final) for k, (t, w) in est.items()},
        "motor_settling_s": convergence_time(run.t_s, run.omega_rad_s, final, window_s=0.0),
    }


def _ramp_record(speed_rad_s: float, accel_rad_s2: float, duration_s: float, p: RigParams):
    """An ideal encoder of the rig's resolution on a ramp centred on ``speed_rad_s``."""
    dt = 1.0 / p.sim_rate_hz
    t = np.arange(round(duration_s / dt) + 1) * dt
    w_start = speed_rad_s - accel_rad_s2 * duration_s / 2
    theta = w_start * t + 0.5 * accel_rad_s2 * t**2
    enc_p = p.encoder.ideal()
    enc = IncrementalEncoder(enc_p, np.random.default_rng(0))
    start = int(enc.counts(theta[:1])[0])
    te, ce = enc.edges(t, theta)

    def new_counter():
        return DaqCounter(te, ce, start, 0.0, np.random.default_rng(0))

    return new_counter, te, ce, enc_p, w_start


def _delay(tk, w, w_start, accel_rad_s2, t_from_s) -> float:
    sel = (tk >= t_from_s) & np.isfinite(w)
    return float(np.mean((w_start + accel_rad_s2 * tk[sel] - w[sel]) / accel_rad_s2))


def ramp_delays(
    speed_rad_s: float,
    accel_rad_s2: float = 200.0,
    duration_s: float = 0.6,
    params: RigParams | None = None,
    t_from_s: float = 0.1,
) -> dict:
    """Each estimator's delay (s) on a speed ramp through ``speed_rad_s``.

    An ideal encoder of the rig's resolution on a shaft accelerating at ``accel_rad_s2``
    (the ramp is centred on ``speed_rad_s``), read without sampling jitter; the delay is
    the mean of ``(true speed - estimate) / acceleration`` at the estimates' times.
    """
    p = params or RigParams()
    new_counter, te, ce, enc_p, w_start = _ramp_record(speed_rad_s, accel_rad_s2, duration_s, p)
    est = estimate_all(
        new_counter,
        te,
        ce,
        duration_s,
        enc_p.rad_per_count,
        enc_p.counts_per_rev,
        _table_for(speed_rad_s),
        enc_p.capture_clock_hz,
        p.sample_period_s,
    )
    return {k: _delay(tk, w, w_start, accel_rad_s2, t_from_s) for k, (tk, w) in est.items()}


def tradeoff(
    case_result: dict,
    ls_edges=(16, 64, 256, 512),
    kalman_psd=(10.0, 100.0, 1e3, 1e4, 1e5),
    accel_rad_s2: float = 200.0,
    t_from_s: float = 1.0,
) -> dict:
    """Error against delay for the least-squares window and the Kalman bandwidth.

    Errors (mean Eq. 18, %) on the run of ``case_result`` (from :func:`case`), delays on
    the ramp of :func:`ramp_delays` at the same speed. Returns ``{"least_squares":
    [(n_edges, delay_s, error), ...], "kalman": [(psd, delay_s, error), ...]}``.
    """
    run = case_result["run"]
    enc = run.params.encoder
    speed = float(np.mean(run.tach_rpm[run.tach_gate_start_s >= t_from_s])) * RPM
    _, te_r, ce_r, _, w_start = _ramp_record(speed, accel_rad_s2, 0.6, run.params)
    tk = np.arange(1, round(run.duration_s / run.params.sample_period_s) + 1) * 1e-3
    tr = np.arange(1, 601) * 1e-3

    def point(f):
        err = error_stats(run, tk, f(run.edge_times_s, run.edge_counts, tk), t_from_s)["mean"]
        return _delay(tr, f(te_r, ce_r, tr), w_start, accel_rad_s2, 0.1), err

    out = {"least_squares": [], "kalman": []}
    for n in ls_edges:
        d, e = point(lambda te, ce, t, n=n: least_squares_speed(te, ce, t, run.rad_per_count, n))
        out["least_squares"].append((int(n), d, e))
    for q in kalman_psd:
        kp = KalmanSpeedParams(accel_psd_rad2_s3=float(q))
        d, e = point(
            lambda te, ce, t, kp=kp: kalman_speed(
                te, ce, t, run.rad_per_count, enc.capture_clock_hz, kp
            )
        )
        out["kalman"].append((float(q), d, e))
    return out


def window_sweep(
    case_result: dict, periods_s=(0.5e-3, 1e-3, 2e-3, 4e-3, 8e-3), t_from_s: float = 1.0
) -> list[float]:
    """Mean Eq. 18 error (%) of counts over a fixed window, for several windows.

    The classical method (Eq. 13) with ``period_s`` in place of 1 ms, on the same run:
    how long a window the error figures of Table 2 would take.
    """
    run = case_result["run"]
    return [
        error_stats(
            run,
            *classical_speed(run.counter(), run.duration_s, float(T), run.rad_per_count),
            t_from_s,
        )["mean"]
        for T in periods_s
    ]


READINGS = {
    "exponential": {
        "w and w0 in the same unit (ours)": lambda w, wb, p: sampling_time_exponential(w, p),
        "w in rad/s over w0 in rpm": lambda w, wb, p: sampling_time_exponential(
            w, p, mixed_units=True
        ),
    },
    "linear": {
        "w in rad/s (ours)": lambda w, wb, p: sampling_time_linear(w, p),
        "w in rpm": lambda w, wb, p: sampling_time_linear(w, p, speed_in_rpm=True),
    },
    "nonlinear": {
        "ratio of the last two estimates (ours)": sampling_time_nonlinear,
    },
}
"""The readings of Table 1 the chapter compares: ``law(w_last, w_before, params)``."""


def readings_table(cases: dict, t_from_s: float = 1.0) -> list[dict]:
    """Sampling time at the steady speed and error of each reading, at both speeds.

    ``cases`` maps ``"low"``/``"high"`` to :func:`case` results. A reading whose
    sampling time is not positive at a speed gets no error (NaN): no program can wait a
    negative time.
    """
    rows = []
    for law, readings in READINGS.items():
        for reading, f in readings.items():
            row = {"law": law, "reading": reading}
            for name, c in cases.items():
                run, table1 = c["run"], c["table1"]
                w = float(np.mean(run.tach_rpm[run.tach_gate_start_s >= t_from_s])) * RPM
                tn = float(f(w, w, table1))
                row[f"T_N {name} (ms)"] = tn * 1e3
                err = math.nan
                if tn > 0:
                    t, est, _ = adaptive_speed(
                        f, run.counter(), run.duration_s, run.rad_per_count, table1
                    )
                    err = error_stats(run, t, est, t_from_s)["mean"]
                row[f"error {name} (%)"] = err
            rows.append(row)
    return rows


def speed_sweep(
    volts=None,
    duration_s: float = 0.6,
    seed: int = 0,
    params: RigParams | None = None,
    t_from_s: float = 0.2,
) -> dict:
    """Mean Eq. 18 error of every estimator over the speed range, from steady state.

    The adaptive laws use the Table 1 row nearer in w0. Returns ``{"rpm": [...],
    "error_percent": {name: [...]}}`` (rpm: the mean tachometer reading).
    """
    volts = np.linspace(1.0, 6.0, 11) if volts is None else np.asarray(volts, float)
    rpm, errs = [], {k: [] for k in ESTIMATORS}
    for v in volts:
        run = run_rig(float(v), duration_s, seed=seed, params=params, from_rest=False)
        speed = float(np.mean(run.tach_rpm)) * RPM
        est = _estimate_run(run, _table_for(speed))
        rpm.append(speed / RPM)
        for k, (t, w) in est.items():
            # t_from_s lets the one-revolution window fill (0.16 s at 1 V)
            errs[k].append(error_stats(run, t, w, t_from_s)["mean"])
    return {"volts": [float(v) for v in volts], "rpm": rpm, "error_percent": errs}


def encoder_characterisation(
    params: EncoderParams = RIG_ENCODER, speed_rad_s: float = 100.0, seed: int = 0
) -> dict:
    """The encoder model's imperfections, measured on its own edges.

    One unit (drawn from ``seed``) turns at a constant speed for two revolutions. Returns
    the angle error of each edge (true shaft angle at the edge minus its nominal line
    angle, rad) against the shaft angle; each edge interval relative to one nominal
    pitch; the capture clock's rounding of each time stamp (s); and, for edge rates
    from 0.9 to 1.1 of ``max_count_rate_hz``, the fraction of edges lost.
    """
    fine = replace(params, capture_clock_hz=1e12)
    t = np.arange(0.0, 2 * 2 * math.pi / speed_rad_s, 2e-5)
    enc = IncrementalEncoder(fine, np.random.default_rng(seed))
    te, ce = enc.edges(t, speed_rad_s * t)
    theta = speed_rad_s * te
    nominal = (ce + enc.zero_edge) * params.rad_per_count
    captured, _ = IncrementalEncoder(params, np.random.default_rng(seed)).edges(t, speed_rad_s * t)
    ratios = np.linspace(0.9, 1.1, 21)
    lost = []
    for r in ratios:
        w = r * params.max_count_rate_hz * params.rad_per_count
        t_r = np.arange(0.0, 2 * 2 * math.pi / w, 0.05 * params.rad_per_count / w)
        unit = IncrementalEncoder(params, np.random.default_rng(seed))
        unlimited = replace(params, max_count_rate_hz=math.inf)
        n_physical = IncrementalEncoder(unlimited, np.random.default_rng(seed)).counts(w * t_r)
        lost.append(1.0 - unit.counts(w * t_r, t_r)[-1] / n_physical[-1])
    return {
        "shaft_angle_rad": theta,
        "angle_error_rad": theta - nominal,
        "interval_ratio": np.diff(te) * speed_rad_s / params.rad_per_count,
        "capture_rounding_s": te - captured,
        "rate_ratio": ratios,
        "fraction_lost": np.array(lost),
    }


@register("speed-estimation", "speed from encoder pulses: Table 2 and better estimators")
def speed_estimation(seed: int = 0, seeds: int = 1, quick: bool = False) -> dict:
    """Eq. 18 error (%) after convergence, per speed and estimator: min, max, mean."""
    duration, t_from = (1.2, 0.8) if quick else (2.0, 1.0)
    out = {}
    for name in CASES:
        per_seed = [case(name, duration, s, t_from)["errors"] for s in range(seed, seed + seeds)]
        out[name] = {
            k: {
                "min": min(e[k]["min"] for e in per_seed),
                "max": max(e[k]["max"] for e in per_seed),
                "mean": float(np.mean([e[k]["mean"] for e in per_seed])),
            }
            for k in ESTIMATORS
        }
    return out
