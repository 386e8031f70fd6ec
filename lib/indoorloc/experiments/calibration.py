"""Calibration chapter (thesis Sec. 4.2-4.3; UMBmark): odometry and gyro on the simulated lab.

The simulated robot has the issue's systematic errors: a 0.5 % wheel-diameter mismatch
(``D_R / D_L = 1.005`` about the nominal mean) and a 3 % wheelbase error. UMBmark (5 runs
each way on 4 m squares) estimates them; the same squares driven with the calibrated
odometry measure what is left. The thesis's epsilon comes from ten protractor turns;
the gyro's bias from 60 s at rest and its scale from four turns of two revolutions.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np

from ..calibration import (
    allan_deviation,
    bias_from_stationary,
    calibrated_robot,
    epsilon_least_squares,
    epsilon_trial_and_error,
    fit_allan_noise,
    from_umbmark,
    scale_from_turns,
    stand_still_time,
    umbmark,
    umbmark_exact,
)
from ..calibration.procedures import (
    SlipParams,
    gyro_at_rest,
    gyro_turns,
    protractor_turns,
    umbmark_runs,
)
from ..calibration.realdata import data_dir, real_gyro_bias
from ..robot import PIONEER_3DX, DiffDriveParams
from . import register

WHEEL_RATIO_TRUE = 1.005
"""True D_R / D_L: a 0.5 % wheel-diameter mismatch (issue 6)."""
WHEELBASE_RATIO_TRUE = 1.03
"""True b / b_nominal: a 3 % wheelbase error (issue 6)."""
PROTRACTOR_STD_RAD = math.radians(1.0)
"""Reading error of a plastic protractor on the floor (a stated choice: 1 deg)."""
GYRO_REST_S = 60.0
"""Standing time for the bias (issue 6 target: within 0.02 deg/s after 60 s)."""
GYRO_TURNS_RAD = np.array([1, -1, 1, -1]) * 4 * math.pi
"""Known turns for the gyro scale: two revolutions each way (against a floor mark)."""


def true_robot(
    wheel_ratio: float = WHEEL_RATIO_TRUE,
    wheelbase_ratio: float = WHEELBASE_RATIO_TRUE,
    nominal: DiffDriveParams = PIONEER_3DX,
) -> DiffDriveParams:
    """The robot as it is: ``D_R / D_L = wheel_ratio`` about the nominal mean diameter
    (so UMBmark's mean-preserving c_L, c_R can correct it fully) and a wheelbase of
    ``wheelbase_ratio`` times the nominal."""
    d = nominal.wheel_diameter_m
    return nominal.with_(
        wheel_diameter_left_m=2.0 * d / (1.0 + wheel_ratio),
        wheel_diameter_right_m=2.0 * d * wheel_ratio / (1.0 + wheel_ratio),
        wheelbase_m=nominal.wheelbase_m * wheelbase_ratio,
    )


@dataclass(frozen=True)
class OdometryStudy:
    """Everything the chapter plots: return errors before and after, the estimates."""

    before_cw: np.ndarray
    before_ccw: np.ndarray
    after_cw: np.ndarray
    after_ccw: np.ndarray
    after_linear_cw: np.ndarray
    after_linear_ccw: np.ndarray
    linear: object  # UmbmarkResult, paper's formulas
    exact: object  # UmbmarkResult, exact square fit
    odo_turns_rad: np.ndarray
    protractor_rad: np.ndarray
    epsilon: object  # EpsilonEstimate
    epsilon_trial: float


def odometry_study(seed: int = 0, runs: int = 5) -> OdometryStudy:
    """UMBmark before/after and the thesis's epsilon on the simulated robot."""
    nominal, true = PIONEER_3DX, true_robot()
    b = nominal.wheelbase_m
    seeds = iter(range(seed * 1000, seed * 1000 + 1000, 2 * runs))
    cw, ccw = umbmark_runs(true, nominal, runs=runs, seed=next(seeds))
    lin, ex = umbmark(cw, ccw, 4.0, b), umbmark_exact(cw, ccw, 4.0, b)
    after = {}
    for name, res in (("exact", ex), ("linear", lin)):
        believed = calibrated_robot(nominal, from_umbmark(res))
        after[name] = umbmark_runs(true, nominal, believed, runs=runs, seed=next(seeds))
    rng = np.random.default_rng([seed, 8])
    angles = rng.uniform(math.pi / 2, 2 * math.pi, 10) * rng.choice([-1.0, 1.0], 10)
    odo, ref = protractor_turns(true, nominal, angles, PROTRACTOR_STD_RAD, seed=next(seeds))
    return OdometryStudy(
        cw,
        ccw,
        *after["exact"],
        *after["linear"],
        lin,
        ex,
        odo,
        ref,
        epsilon_least_squares(odo, ref),
        epsilon_trial_and_error(odo, ref),
    )


def engine_check(study: OdometryStudy) -> dict:
    """One square each way on both engines, before and after the exact calibration.

    The kinematic twin runs without slip, so the two columns differ only by what the
    physics engine adds (tyre contact, caster, motor torque): return errors in mm.
    """
    nominal, true = PIONEER_3DX, true_robot()
    believed = {"before": nominal, "after": calibrated_robot(nominal, from_umbmark(study.exact))}
    out = {}
    for engine, slip in (("kinematic", SlipParams(0.0)), ("pybullet", None)):
        for when, robot in believed.items():
            cw, ccw = umbmark_runs(true, nominal, robot, runs=1, slip=slip, engine=engine)
            out[(engine, when)] = {"cw": 1e3 * cw[0], "ccw": 1e3 * ccw[0]}
    return out


def _emax(cw, ccw) -> float:
    return float(max(np.hypot(*cw.mean(axis=0)), np.hypot(*ccw.mean(axis=0))))


def odometry_summary(s: OdometryStudy) -> dict:
    before = _emax(s.before_cw, s.before_ccw)
    after, after_lin = _emax(s.after_cw, s.after_ccw), _emax(s.after_linear_cw, s.after_linear_ccw)
    return {
        "true": {"Ed": WHEEL_RATIO_TRUE, "Eb": WHEELBASE_RATIO_TRUE},
        "estimated": {"Ed": s.exact.e_d, "Eb": s.exact.e_b},
        "estimated_paper_formulas": {"Ed": s.linear.e_d, "Eb": s.linear.e_b},
        "emax_syst_mm": {
            "before": 1e3 * before,
            "after": 1e3 * after,
            "after_paper_formulas": 1e3 * after_lin,
        },
        "improvement": {"exact": before / after, "paper_formulas": before / after_lin},
        "epsilon": {
            "true": WHEELBASE_RATIO_TRUE,
            "estimated": s.epsilon.epsilon,
            "std": s.epsilon.std,
            "trial_and_error": s.epsilon_trial,
        },
    }


@register("odometry-calibration", "UMBmark E_d, E_b and the thesis's epsilon (Sec. 4.2)")
def odometry_calibration(seed: int = 0, seeds: int = 1, quick: bool = False) -> dict:
    runs = 3 if quick else 5
    rows = [odometry_summary(odometry_study(s, runs)) for s in range(seed, seed + seeds)]
    out = dict(rows[0])
    if seeds > 1:
        imp = [r["improvement"]["exact"] for r in rows]
        eps = [abs(r["epsilon"]["estimated"] / WHEELBASE_RATIO_TRUE - 1) for r in rows]
        out["over_seeds"] = {
            "seeds": seeds,
            "improvement_min": min(imp),
            "improvement_median": float(np.median(imp)),
            "improvement_paper_formulas_median": float(
                np.median([r["improvement"]["paper_formulas"] for r in rows])
            ),
            "epsilon_rel_error_max": max(eps),
        }
    return out


@dataclass(frozen=True)
class GyroStudy:
    t_rest_s: np.ndarray
    omega_rest: np.ndarray
    true_bias_rad_s: float
    bias: object  # BiasEstimate over the first GYRO_REST_S
    true_scale: float
    scale: object  # ScaleEstimate
    tau_s: np.ndarray
    adev_rad_s: np.ndarray
    noise: object  # AllanNoise


def gyro_study(seed: int = 0, allan_s: float = 7200.0) -> GyroStudy:
    """Bias at rest, scale from known turns, and the Allan deviation of a long rest."""
    d = gyro_turns(GYRO_TURNS_RAD, rest_s=GYRO_REST_S, seed=seed)
    bias = bias_from_stationary(d["t_rest_s"], d["omega_rest"])
    scale = scale_from_turns(d["integral_rad"], d["duration_s"], d["angle_rad"], bias.bias_rad_s)
    t, w, _ = gyro_at_rest(allan_s, seed=seed + 10_000)
    tau, adev = allan_deviation(w, t[1] - t[0])
    noise = fit_allan_noise(tau, adev, duration_s=allan_s)
    return GyroStudy(
        d["t_rest_s"],
        d["omega_rest"],
        d["true_bias_rad_s"],
        bias,
        d["true_scale"],
        scale,
        tau,
        adev,
        noise,
    )


@register("gyro-calibration", "gyro bias at rest, Allan deviation and scale factor (Sec. 4.3)")
def gyro_calibration(seed: int = 0, seeds: int = 1, quick: bool = False) -> dict:
    s = gyro_study(seed, allan_s=1800.0 if quick else 7200.0)
    target = math.radians(0.02)
    out = {
        "bias_deg_s": {
            "true": math.degrees(s.true_bias_rad_s),
            "estimated": math.degrees(s.bias.bias_rad_s),
            "std": math.degrees(s.bias.std_rad_s),
            "rest_s": GYRO_REST_S,
        },
        "scale": {"true": s.true_scale, "estimated": s.scale.scale, "std": s.scale.std},
        "allan": {
            "arw_deg_s_sqrt_hz": math.degrees(s.noise.arw_rad_s_sqrt_hz),
            "bias_instability_deg_s": math.degrees(s.noise.bias_instability_rad_s),
            "stand_still_s_for_0.02_deg_s_3sigma": stand_still_time(target / 3.0, s.noise),
        },
    }
    if seeds > 1:
        errs = []
        for k in range(seed, seed + seeds):
            t, w, b = gyro_at_rest(GYRO_REST_S, seed=k)
            errs.append(abs(bias_from_stationary(t, w).bias_rad_s - b))
        out["over_seeds"] = {
            "seeds": seeds,
            "bias_abs_error_max_deg_s": math.degrees(max(errs)),
            "bias_abs_error_rms_deg_s": math.degrees(math.sqrt(np.mean(np.square(errs)))),
            "fraction_within_0.02_deg_s": float(np.mean(np.array(errs) < target)),
        }
    return out


@register("gyro-bias-real", "gyro bias in the still stretches of real robot logs (Sec. 4.3)")
def gyro_bias_real(seed: int = 0, seeds: int = 1, quick: bool = False) -> dict:
    root = data_dir()
    if root is None:
        raise FileNotFoundError(
            "the real datasets are not here: set INDOORLOC_DATA_DIR to their directory"
        )
    table = real_gyro_bias(root)
    return {"stretches": json.loads(table.to_json(orient="records"))}
