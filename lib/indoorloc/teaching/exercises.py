"""The checks, one per implementation exercise. Each compares with the library's code."""

from __future__ import annotations

import numpy as np

from ..estimators.odometry import odometry_from_ticks
from ..geometry import angle_diff
from ..robot import PIONEER_3DX
from .checks import CheckResult, call_student, exercise

COUNTER_MODULUS = 65536  # the P3-DX reports 16-bit encoder counts


def _pose_error(got, want) -> tuple[float, float]:
    got = np.asarray(got, dtype=float)
    want = np.asarray(want, dtype=float)
    return float(np.abs(got[..., :2] - want[..., :2]).max()), float(
        np.abs(angle_diff(got[..., 2], want[..., 2])).max()
    )


@exercise(
    "odometry-ticks",
    function="my_odometry",
    chapter="odometry",
    label="ex-odometry-3",
    summary="poses from cumulative 16-bit encoder counts (Eq. 1, 2, exact arc)",
)
def check_odometry_ticks(func, rng: np.random.Generator, result: CheckResult) -> None:
    p = PIONEER_3DX
    per_m = 1.0 / p.metres_per_tick
    # Targeted cases first: each isolates one mistake and says which.
    cases = {
        "straight 1 m": (np.linspace(0, per_m, 11), np.linspace(0, per_m, 11)),
        "spin on the spot": (np.linspace(0, -5000, 11), np.linspace(0, 5000, 11)),
    }
    for _ in range(5):
        n = int(rng.integers(20, 200))
        left = np.cumsum(rng.integers(0, 400, n)) + int(rng.integers(0, 60000))
        right = np.cumsum(rng.integers(0, 400, n)) + int(rng.integers(0, 60000))
        cases[f"random drive ({n} samples)"] = (left, right)
    for name, (left, right) in cases.items():
        tl, tr = np.round(left).astype(np.int64), np.round(right).astype(np.int64)
        want = odometry_from_ticks(tl, tr, p)
        wrapped = name.startswith("random")
        args = (tl % COUNTER_MODULUS, tr % COUNTER_MODULUS) if wrapped else (tl, tr)
        got = np.asarray(call_student(func, *args, p, case=name), dtype=float)
        result.cases += 1
        if got.shape != want.shape:
            result.problems.append(
                f"{name}: returned shape {got.shape}, expected {want.shape} (one pose per sample)"
            )
            continue
        dpos, dth = _pose_error(got, want)
        if dpos < 1e-6 and dth < 1e-9:
            continue
        # Known mistakes, each computed the wrong way on purpose: a match names the cause.
        mistakes = {
            "the 16-bit counter roll-over is not unwrapped": odometry_from_ticks(*args, p),
            "C_m uses the wheel radius instead of the diameter (Eq. 1)": odometry_from_ticks(
                tl, tr, p.with_(wheel_diameter_m=p.wheel_radius_m)
            ),
            "C_m leaves out the gear ratio (Eq. 1)": odometry_from_ticks(
                tl, tr, p.with_(gear_ratio=1.0)
            ),
            "the heading at the start of each step is used, not the exact arc": (
                odometry_from_ticks(tl, tr, p, method="euler")
            ),
        }
        cause = next((m for m, w in mistakes.items() if max(_pose_error(got, w)) < 1e-6), None)
        hint = f": it looks like {cause}" if cause else ""
        result.problems.append(
            f"{name}: position off by {dpos:.3g} m, heading by {np.degrees(dth):.3g} deg{hint}"
        )


@exercise(
    "gyro-settle",
    function="settle",
    chapter="calibration",
    label="ex-calibration-3",
    summary="stop standing still once three Allan standard errors meet the bias accuracy",
)
def check_gyro_settle(func, rng: np.random.Generator, result: CheckResult) -> None:
    import math

    from ..calibration import AllanNoise, stand_still_time
    from ..calibration.procedures import gyro_at_rest

    white = AllanNoise(math.radians(0.05), 0.0, 0.0)
    floored = AllanNoise(math.radians(0.05), math.radians(25.0 / 3600.0), 0.0)
    cases = []
    for _ in range(4):
        acc = math.radians(float(rng.uniform(0.01, 0.05)))
        cases.append((f"white noise, accuracy {math.degrees(acc):.3f} deg/s", white, acc))
    cases.append(
        ("25 deg/h bias-instability floor, accuracy 0.01 deg/s", floored, math.radians(0.01))
    )
    for name, noise, acc in cases:
        t, w, _ = gyro_at_rest(300.0, seed=int(rng.integers(1 << 31)))
        dt = t[1] - t[0]
        # the library's answer: the shortest standing time, rounded up to whole samples
        need = stand_still_time(acc / 3.0, noise)
        want = None
        if need <= t.size * dt:
            k = max(0, math.ceil(need / dt - 1e-9) - 1)
            want = (t[k], float(w[: k + 1].mean()))
        got = call_student(func, t, w, acc, noise, case=name)
        result.cases += 1
        if want is None or got is None:
            if (want is None) != (got is None):
                result.problems.append(
                    f"{name}: returned {got!r}, expected "
                    + ("None (no standing time is long enough)" if want is None else repr(want))
                )
            continue
        t_got, b_got = (float(v) for v in got)
        if abs(t_got - want[0]) < 0.5 * dt and abs(b_got - want[1]) < 1e-12:
            continue
        one_sigma = stand_still_time(acc, noise)
        hint = ""
        if abs(t_got - t[0] - (one_sigma - dt)) < 1.5 * dt:
            hint = ": it looks like one standard error is used, not three"
        elif abs(t_got - want[0] - dt) < 0.5 * dt:
            hint = ": it looks like T counts from 0 at the first sample (T = k dt)"
        result.problems.append(
            f"{name}: stopped at t = {t_got:.2f} s with bias {math.degrees(b_got):.5f} deg/s; "
            f"expected t = {want[0]:.2f} s, {math.degrees(want[1]):.5f} deg/s{hint}"
        )
