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


def _same_shape(result: CheckResult, case: str, got, want, per: str) -> bool:
    """Record a problem when the student's array has the wrong shape; say what one row is."""
    if got.shape == want.shape:
        return True
    result.problems.append(f"{case}: returned shape {got.shape}, expected {want.shape} ({per})")
    return False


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
        if not _same_shape(result, name, got, want, "one pose per sample"):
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


def _nan_mismatch(got, want) -> tuple[int, int]:
    """Counts of (number where NaN expected, NaN where a number expected)."""
    got_nan, want_nan = np.isnan(got), np.isnan(want)
    return int(np.sum(~got_nan & want_nan)), int(np.sum(got_nan & ~want_nan))


def _revolution_speed(te, ce, t_eval, rad_per_count, n, newest_time=False):
    """The intended estimator, and (``n`` or ``newest_time`` changed) known mistakes."""
    m = np.searchsorted(te, t_eval, side="right") - 1
    j = m - n
    ok = (m >= 0) & (j >= 0)
    out = np.full(np.shape(t_eval), np.nan)
    end = np.asarray(t_eval, float)[ok] if newest_time else te[m[ok]]
    out[ok] = (ce[m[ok]] - ce[j[ok]]) * rad_per_count / (end - te[j[ok]])
    return out


def _disc_edges(rng, lines, duration_s, w0, accel, clock_s=1e-6):
    """Edges of a disc with fixed line errors turning at w0 + accel t (quantised stamps)."""
    pitch = 2.0 * np.pi / lines
    line_error = rng.normal(0.0, 0.05, lines)  # fraction of a pitch, repeats every turn
    n = int((w0 * duration_s + 0.5 * accel * duration_s**2) / pitch)
    k = np.arange(1, n)
    theta = (k + line_error[k % lines]) * pitch
    t = (
        theta / w0
        if accel == 0
        else (-w0 + np.sqrt(w0**2 + 2 * accel * theta)) / accel  # theta = w0 t + a t^2 / 2
    )
    start = int(rng.integers(0, 10_000))
    return np.round(t / clock_s) * clock_s, start + k, pitch


@exercise(
    "mt-revolution",
    function="mt_revolution_speed",
    chapter="speed_estimation",
    label="ex-speed_estimation-3",
    summary="speed over the last whole revolution of encoder edges (M/T, one turn)",
)
def check_mt_revolution(func, rng: np.random.Generator, result: CheckResult) -> None:
    from ..estimators.speed import t_method_speed

    cases = []
    for _ in range(4):
        lines = int(rng.choice([64, 128, 512]))
        w0 = float(rng.uniform(50.0, 200.0))
        accel = float(rng.choice([0.0, rng.uniform(-20.0, 50.0)]))
        te, ce, pitch = _disc_edges(rng, lines, 0.5, w0, accel)
        t_eval = np.sort(rng.uniform(0.0, 0.5, 200))
        name = f"{lines} lines, {w0:.0f} rad/s, {accel:+.0f} rad/s^2"
        cases.append((name, te, ce, t_eval, pitch, lines))
    # one count per "revolution" is the T method: the library's estimator must agree
    te, ce, pitch = _disc_edges(rng, 512, 0.2, 170.0, 0.0)
    t_eval = np.arange(1, 200) * 1e-3
    cases.append(("one count per revolution (the T method)", te, ce, t_eval, pitch, 1))
    for name, te, ce, t_eval, pitch, n in cases:
        if n == 1:
            want = t_method_speed(te, ce, t_eval, pitch)
        else:
            want = _revolution_speed(te, ce, t_eval, pitch, n)
        got = np.asarray(call_student(func, te, ce, t_eval, pitch, n, case=name), dtype=float)
        result.cases += 1
        if not _same_shape(result, name, got, want, "one per t_eval"):
            continue
        extra, missing = _nan_mismatch(got, want)
        if extra or missing:
            result.problems.append(
                f"{name}: {extra} value(s) where no whole revolution of edges exists yet "
                f"(expected NaN), {missing} NaN where one does"
                + (": return NaN, not 0, before the first revolution" if extra else "")
            )
            continue
        ok = ~np.isnan(want)
        rel = np.abs(got[ok] / want[ok] - 1.0)
        if rel.size == 0 or rel.max() < 1e-9:
            continue
        mistakes = {
            "the window spans counts_per_rev - 1 counts, not a whole revolution": (
                _revolution_speed(te, ce, t_eval, pitch, n - 1) if n > 1 else want
            ),
            "the time runs to the evaluation time, not to the newest edge": (
                _revolution_speed(te, ce, t_eval, pitch, n, newest_time=True)
            ),
        }
        cause = None
        for m, w in mistakes.items():
            if (
                np.array_equal(np.isnan(w), np.isnan(got))
                and np.nanmax(np.abs(got[~np.isnan(w)] / w[~np.isnan(w)] - 1.0), initial=0.0) < 1e-9
            ):
                cause = m
                break
        hint = f": it looks like {cause}" if cause else ""
        result.problems.append(f"{name}: speed off by up to {100 * rel.max():.3g} %{hint}")


@exercise(
    "northstar-rooms",
    function="fixes_to_world",
    chapter="sensors",
    label="ex-sensors-3",
    summary="Northstar fixes of several rooms into the world frame (compose with the room)",
)
def check_northstar_rooms(func, rng: np.random.Generator, result: CheckResult) -> None:
    import pandas as pd

    from ..geometry import compose, inverse
    from ..sensors.northstar import Projector

    def fixes_in(rooms, n):
        return pd.DataFrame(
            {
                "t": np.arange(n) * 0.1,
                "x": rng.uniform(-2.0, 2.0, n),
                "y": rng.uniform(-2.0, 2.0, n),
                "theta": rng.uniform(-np.pi, np.pi, n),
                "room": rng.choice(rooms, n),
            }
        )

    cases = {
        "one projector at the world origin": (
            [Projector(1, (0.0, 0.0, 0.0))],
            fixes_in([1], 20),
        ),
        "the chapter's two rooms (3.5 m apart, turned by 90 deg)": (
            [Projector(1, (0.0, 0.0, 0.0)), Projector(3, (3.5, 0.0, np.pi / 2))],
            fixes_in([1, 3], 40),
        ),
    }
    for i in range(3):
        ids = [int(r) for r in rng.choice(np.arange(10), 3, replace=False)]
        projs = [
            Projector(r, (*rng.uniform(-5.0, 5.0, 2), float(rng.uniform(-np.pi, np.pi))))
            for r in ids
        ]
        cases[f"random rooms {ids} ({i + 1})"] = (projs, fixes_in(ids, 50))
    for name, (projs, fixes) in cases.items():
        frames = {p.room_id: np.array(p.pose_xyt) for p in projs}
        room_pose = np.array([frames[r] for r in fixes["room"]])
        local = fixes[["x", "y", "theta"]].to_numpy()
        want = compose(room_pose, local)
        got = np.asarray(call_student(func, fixes.copy(), list(projs), case=name), dtype=float)
        result.cases += 1
        if not _same_shape(result, name, got, want, "one pose per fix"):
            continue
        dpos, dth = _pose_error(got, want)
        if dpos < 1e-9 and dth < 1e-9:
            if np.any(got[:, 2] >= np.pi) or np.any(got[:, 2] < -np.pi):
                result.problems.append(f"{name}: theta is right but not wrapped to [-pi, pi)")
            continue
        first = np.broadcast_to(frames[projs[0].room_id], room_pose.shape)
        mistakes = {
            "the fix and the room are composed the wrong way round (fix first)": compose(
                local, room_pose
            ),
            "the room frame's rotation is not applied to the fix's x, y (only added)": (
                local + room_pose
            ),
            "every fix uses the first projector, whatever its room": compose(first, local),
            "the room's pose is inverted (world in the room), not composed": compose(
                inverse(room_pose), local
            ),
        }
        cause = next((m for m, w in mistakes.items() if max(_pose_error(got, w)) < 1e-9), None)
        hint = f": it looks like {cause}" if cause else ""
        result.problems.append(
            f"{name}: position off by up to {dpos:.3g} m, heading by {np.degrees(dth):.3g} deg"
            + hint
        )


def _switch_variant(odo, gyro, threshold, hold, count_trigger=False, restart=True):
    """Hold rule written out, and (flags set) two ways of getting it wrong."""
    out = odo.copy()
    left = 0
    for k in range(odo.size):
        have = not np.isnan(gyro[k])
        if have and abs(gyro[k] - odo[k]) > threshold and (restart or left == 0):
            out[k] = gyro[k]
            left = hold - 1 if count_trigger else hold
        elif left > 0:
            left -= 1
            if have:
                out[k] = gyro[k]
    return out


@exercise(
    "switching-hold",
    function="hold_switch",
    chapter="gyrodometry",
    label="ex-gyrodometry-3",
    summary="Borenstein and Feng's switching rule that keeps the gyro for a few more cycles",
)
def check_switching_hold(func, rng: np.random.Generator, result: CheckResult) -> None:
    from types import SimpleNamespace

    from ..fusion.gyrodometry import SWITCH_THRESHOLD_RAD_S, GyrodometrySwitching

    thr = SWITCH_THRESHOLD_RAD_S
    # a steady 0.1 rad/s turn; the gyro reads 0.01 rad/s more (under the threshold), so
    # every cycle shows which of the two rates was used
    odo = np.full(12, 0.1)
    gyro = odo + 0.01
    slip = np.zeros(12)
    slip[[4, 5, 6]] = [0.02, 0.3, 0.02]  # a slip spread over three cycles
    cases = {
        "a slip over three cycles, hold 2": (odo, gyro - slip, 2),
        "two triggers two cycles apart, hold 2 (the second restarts the hold)": (
            odo,
            gyro - np.where(np.isin(np.arange(12), [2, 4]), 0.3, 0.0),
            2,
        ),
        "a cycle without a gyro sample inside the hold": (
            odo,
            np.where(np.arange(12) == 6, np.nan, gyro - slip),
            3,
        ),
    }
    for i in range(4):
        n = int(rng.integers(50, 300))
        odo = rng.normal(0.0, 0.3, n)
        gyro = odo + rng.normal(0.0, 0.01, n)
        bumps = rng.choice(n, max(1, n // 25), replace=False)
        gyro[bumps] += rng.choice([-1, 1], bumps.size) * rng.uniform(0.05, 0.5, bumps.size)
        gyro[rng.choice(n, n // 20, replace=False)] = np.nan
        hold = int(rng.integers(0, 5))
        cases[f"random drive {i + 1} ({n} cycles, hold {hold})"] = (odo, gyro, hold)
    # hold 0 must be the library's rule: ask GyrodometrySwitching.rates itself, cycle by cycle
    lib = GyrodometrySwitching(threshold_rad_s=thr)
    lib.motion = SimpleNamespace(turn=lambda du_l, du_r: du_r - du_l, travel=lambda a, b: 0.0)
    odo, gyro, _ = next(v for k, v in cases.items() if k.startswith("random drive 1"))
    cases["hold 0 (GyrodometrySwitching's rule)"] = (odo, gyro, 0)
    for name, (odo, gyro, hold) in cases.items():
        if hold == 0:
            want = np.array(
                [
                    lib.rates(0.0, 1.0, 0.0, o, None if np.isnan(g) else g)[1]
                    for o, g in zip(odo, gyro, strict=True)
                ]
            )
        else:
            want = _switch_variant(odo, gyro, thr, hold)
        got = np.asarray(call_student(func, odo.copy(), gyro.copy(), thr, hold, case=name))
        result.cases += 1
        if not _same_shape(result, name, got, want, "one per cycle"):
            continue
        got = got.astype(float)
        if np.any(np.isnan(got)):
            result.problems.append(
                f"{name}: NaN in the output: a cycle without a gyro sample must use odometry"
            )
            continue
        wrong = np.flatnonzero(np.abs(got - want) > 1e-12)
        if wrong.size == 0:
            continue
        mistakes = {
            "the hold counts the triggering cycle as one of its hold_cycles": _switch_variant(
                odo, gyro, thr, hold, count_trigger=True
            ),
            "a trigger during a hold does not start it again": _switch_variant(
                odo, gyro, thr, hold, restart=False
            ),
            "there is no hold at all (hold_cycles ignored)": _switch_variant(odo, gyro, thr, 0),
        }
        cause = next((m for m, w in mistakes.items() if np.allclose(got, w, 0, 1e-12)), None)
        hint = f": it looks like {cause}" if cause else ""
        used_gyro = np.abs(want - odo) > 0
        k = int(wrong[0])
        result.problems.append(
            f"{name}: {wrong.size} cycle(s) differ, first at cycle {k} where "
            f"{'the gyro' if used_gyro[k] else 'odometry'} should be used{hint}"
        )


@exercise(
    "adaptive-beacon",
    function="adaptive_update",
    chapter="northstar_fusion",
    label="ex-northstar-fusion-3",
    summary="method two's beacon update with the fix's reported variances and a chi-square gate",
)
def check_adaptive_beacon(func, rng: np.random.Generator, result: CheckResult) -> None:
    import math

    from ..fusion.methods import Method2, Method2Params

    def library_update(pose, P, fix, mount, sigma):
        """Method2.on_beacon itself, for a fix whose two variances are sigma^2."""
        m2 = Method2(params=Method2Params(northstar_sigma_m=sigma, radius_m=1e9))
        m2.start(0.0, np.array(pose, float))  # a started filter: its motion input is current
        m2._pose, m2.P, m2.mount = np.array(pose, float), np.array(P, float), np.array(mount)
        m2.home_xy_m = np.zeros(2)
        m2.on_beacon(0.0, fix)
        return m2._pose, m2.P

    def update(pose, P, fix, mount, gate=9.21, mahalanobis="S", use_mount=True, r_power=1):
        """The intended update, or (arguments changed) a known mistake."""
        mx, my = (mount[0], mount[1]) if use_mount else (0.0, 0.0)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        H = np.array([[1.0, 0.0, -s * mx - c * my], [0.0, 1.0, c * mx - s * my]])
        R = np.diag(np.array([fix["var_x"], fix["var_y"]]) ** r_power)
        S = H @ P @ H.T + R
        lever = np.array([c * mx - s * my, s * mx + c * my])
        r = np.array([fix["x"], fix["y"]]) - (pose[:2] + lever)
        d2 = r @ np.linalg.solve(R if mahalanobis == "R" else S, r)
        if mahalanobis == "sqrt":
            d2 = math.sqrt(d2)
        if d2 > gate:
            return pose.copy(), P.copy(), False
        K = np.linalg.solve(S, H @ P).T
        new = pose + K @ r
        new[2] = (new[2] + math.pi) % (2 * math.pi) - math.pi
        A = np.eye(3) - K @ H
        return new, A @ P @ A.T + K @ R @ K.T, True

    def random_case(sigma_xy=None, outlier=False):
        pose = np.array([*rng.uniform(-2, 2, 2), rng.uniform(-np.pi, np.pi)])
        L = rng.normal(0.0, 1.0, (3, 3)) * np.array([0.05, 0.05, 0.05])
        P = L @ L.T + np.diag([1e-4, 1e-4, 1e-4])
        mount = (float(rng.uniform(-0.2, 0.2)), float(rng.uniform(-0.1, 0.1)), 0.0)
        var = np.square(sigma_xy if sigma_xy else rng.uniform(0.02, 0.3, 2))
        c, s = math.cos(pose[2]), math.sin(pose[2])
        det = pose[:2] + np.array([c * mount[0] - s * mount[1], s * mount[0] + c * mount[1]])
        spread = math.sqrt(var.max() + P[0, 0] + P[1, 1])
        z = det + rng.normal(0.0, 1.0, 2) * spread * (4.0 if outlier else 0.7)
        fix = {"x": float(z[0]), "y": float(z[1]), "var_x": var[0], "var_y": var[1]}
        return pose, P, fix, mount

    cases = []
    for i in range(3):
        sigma = float(rng.uniform(0.03, 0.2))
        pose, P, fix, mount = random_case((sigma, sigma))
        if update(pose, P, fix, mount)[2]:
            case = (pose, P, fix, mount)
            cases.append((f"equal variances, as method two ({i + 1})", case, sigma))
    for i in range(5):
        cases.append((f"reported variances ({i + 1})", random_case(), None))
    for i in range(3):
        cases.append((f"a fix far off ({i + 1})", random_case(outlier=True), None))
    pose, P, fix, mount = random_case()
    cases.append(("a fix 3 m off (rejected)", (pose, P, {**fix, "x": fix["x"] + 3.0}, mount), None))
    pose, P, fix, mount = random_case()
    pose[2] = math.pi - 1e-3
    cases.append(("heading near +-180 deg", (pose, P, fix, mount), None))
    for name, (pose, P, fix, mount), sigma in cases:
        want = update(pose, P, fix, mount)
        if sigma is not None:
            want = (*library_update(pose, P, fix, mount, sigma), True)
        got = call_student(func, pose.copy(), P.copy(), dict(fix), mount, 9.21, case=name)
        result.cases += 1
        try:
            g_pose, g_P, g_ok = np.asarray(got[0], float), np.asarray(got[1], float), got[2]
        except (TypeError, IndexError, ValueError):
            result.problems.append(f"{name}: expected (pose, P, accepted), got {got!r:.80}")
            continue
        if bool(g_ok) != want[2]:
            if g_ok:
                hint = (
                    ": compare the squared distance r^T S^-1 r (not its square root) with"
                    " the gate, and leave the state alone when it is larger"
                )
            elif not update(pose, P, fix, mount, mahalanobis="R")[2]:
                hint = ": it looks like the distance uses R alone, not S = H P H^T + R"
            else:
                hint = ""
            result.problems.append(
                f"{name}: the fix was {'accepted' if g_ok else 'rejected'}, expected "
                f"{'accepted' if want[2] else 'rejected'}{hint}"
            )
            continue
        if g_pose.shape != (3,) or g_P.shape != (3, 3):
            result.problems.append(
                f"{name}: pose {g_pose.shape} and P {g_P.shape}, expected (3,) and (3, 3)"
            )
            continue
        dpos, dth = _pose_error(g_pose, want[0])
        dP = float(np.abs(g_P - want[1]).max())
        if dpos < 1e-9 and dth < 1e-9 and dP < 1e-12:
            continue
        if not want[2]:
            result.problems.append(f"{name}: a rejected fix must leave the pose and P unchanged")
            continue
        mistakes = {
            "the lever arm (the mount's x, y) is left out": update(
                pose, P, fix, mount, use_mount=False
            ),
            "R holds the standard deviations, not the variances": update(
                pose, P, fix, mount, r_power=0.5
            ),
            "R holds the squares of the variances": update(pose, P, fix, mount, r_power=2),
        }
        cause = next(
            (m for m, w in mistakes.items() if w[2] and max(_pose_error(g_pose, w[0])) < 1e-9),
            None,
        )
        if cause is None and dpos < 1e-9 and dth < 1e-9:
            cause = "the covariance is not updated as (I - KH) P (I - KH)^T + K R K^T"
        hint = f": it looks like {cause}" if cause else ""
        result.problems.append(
            f"{name}: position off by {dpos:.3g} m, heading by {np.degrees(dth):.3g} deg, "
            f"P by {dP:.3g}{hint}"
        )


@exercise(
    "landmark-offset",
    function="offset_landmark_model",
    chapter="consistent_filter",
    label="ex-consistent_filter-3",
    summary="range, bearing and Jacobian to a landmark with two offset states",
)
def check_landmark_offset(func, rng: np.random.Generator, result: CheckResult) -> None:
    from ..fusion.ekf import landmark_model

    def model(x, mount, lm, off, sign=1.0, off_cols=-1.0):
        """The library's model at the shifted landmark, offset columns = -position columns;
        ``sign`` and ``off_cols`` changed give two known mistakes."""
        (r, b), H4 = landmark_model(x[:4], mount, np.asarray(lm) + sign * np.asarray(off))
        return (r, b), np.hstack([H4, off_cols * H4[:, :2]])

    cases = []
    for i in range(8):
        x = np.array([*rng.uniform(-3, 3, 2), rng.uniform(-np.pi, np.pi), 0.0, 0.0, 0.0])
        x[3] = rng.normal(0.0, 0.005)
        x[4:6] = rng.normal(0.0, 0.2, 2)
        mount = (float(rng.uniform(-0.2, 0.2)), float(rng.uniform(-0.1, 0.1)), 0.0)
        if i >= 4:
            mount = (*mount[:2], float(rng.uniform(-np.pi, np.pi)))
        bearing = rng.uniform(-np.pi, np.pi)
        lm = x[:2] + rng.uniform(0.5, 4.0) * np.array([np.cos(bearing), np.sin(bearing)])
        kind = "turned" if i >= 4 else "forward"
        cases.append((f"random pose, {kind} mount ({i + 1})", x, mount, tuple(lm)))
    x = np.array([0.0, 0.0, np.pi - 0.01, 0.0, 0.0, 0.05])
    cases.append(("landmark behind, bearing near +-180 deg", x, (0.0, 0.0, 0.0), (2.0, -0.03)))
    x = np.array([1.0, 1.0, 0.3, 0.0, 0.0, 0.0])
    cases.append(("zero offset: the plain EKF's model", x, (0.1, 0.0, 0.0), (3.0, 2.0)))
    for name, x, mount, lm in cases:
        off = (float(x[4]), float(x[5]))
        (r, b), H = model(x, mount, lm, off)
        got = call_student(func, x.copy(), mount, lm, off, case=name)
        result.cases += 1
        try:
            (g_r, g_b), g_H = got
            g_r, g_b, g_H = float(g_r), float(g_b), np.asarray(g_H, dtype=float)
        except (TypeError, ValueError):
            result.problems.append(f"{name}: expected ((range, bearing), H), got {got!r:.80}")
            continue
        if g_H.shape != (2, 6):
            result.problems.append(
                f"{name}: H has shape {g_H.shape}, expected (2, 6): range and bearing against"
                " x, y, theta, bias and the two offsets"
            )
            continue
        db = abs(float(angle_diff(g_b, b)))
        dH = float(np.abs(g_H - H).max())
        if abs(g_r - r) < 1e-9 and db < 1e-9 and dH < 1e-9:
            if not -np.pi <= g_b < np.pi:
                result.problems.append(f"{name}: the bearing is right but not wrapped to [-pi, pi)")
            continue
        if abs(g_r - r) > 1e-9 or db > 1e-9:
            (wr, wb), _ = model(x, mount, lm, off, sign=-1.0)
            hint = ""
            if abs(g_r - wr) < 1e-9 and abs(float(angle_diff(g_b, wb))) < 1e-9:
                hint = ": it looks like the offset is subtracted from the landmark, not added"
            result.problems.append(
                f"{name}: range off by {abs(g_r - r):.3g} m, bearing by {np.degrees(db):.3g} deg"
                + hint
            )
            continue
        cols = [k for k in range(6) if np.abs(g_H[:, k] - H[:, k]).max() > 1e-9]
        hint = ""
        if cols == [4, 5] and np.allclose(g_H, model(x, mount, lm, off, off_cols=1.0)[1]):
            hint = (
                ": the offset columns have the sign of the position columns; moving the"
                " landmark is the opposite of moving the robot"
            )
        elif cols == [4, 5] and np.allclose(g_H[:, 4:], 0.0):
            hint = ": the offset columns are zero, so the filter can never learn the offset"
        result.problems.append(
            f"{name}: H differs by up to {dH:.3g} in column(s) "
            f"{', '.join(['x', 'y', 'theta', 'bias', 'dx', 'dy'][k] for k in cols)}{hint}"
        )


@exercise(
    "thesis-offsets",
    function="thesis_polar_errors",
    chapter="navigation",
    label="ex-navigation-3",
    summary="the controller's rho, gamma, delta with the thesis code's fixed offsets",
)
def check_thesis_offsets(func, rng: np.random.Generator, result: CheckResult) -> None:
    from ..navigation.controller import polar_errors

    def errors(pose, goal, robot=(0.065, 0.065), dest_y=-0.025, rotate=False):
        """The library's polar_errors at the offset points, or (changed) a known mistake."""
        off = np.array(robot)
        if rotate:
            c, s = np.cos(pose[2]), np.sin(pose[2])
            off = np.array([c * off[0] - s * off[1], s * off[0] + c * off[1]])
        return np.array(
            polar_errors(
                (pose[0] + off[0], pose[1] + off[1], pose[2]),
                (goal[0], goal[1] + dest_y, goal[2]),
            )
        )

    cases = {
        "robot at the origin facing +x, goal 1 m ahead": ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0)),
        "robot facing +y, goal to its left": ((0.0, 0.0, np.pi / 2), (-1.0, 0.5, np.pi)),
        "goal behind the robot": ((0.5, 0.2, 0.3), (-1.0, -0.4, -2.0)),
    }
    for i in range(6):
        pose = (*rng.uniform(-2.0, 2.0, 2), float(rng.uniform(-np.pi, np.pi)))
        goal = (*rng.uniform(-2.0, 2.0, 2), float(rng.uniform(-np.pi, np.pi)))
        cases[f"random pose and goal ({i + 1})"] = (pose, goal)
    for name, (pose, goal) in cases.items():
        want = errors(pose, goal)
        got = np.asarray(call_student(func, pose, goal, case=name), dtype=float)
        result.cases += 1
        if got.shape != (3,):
            result.problems.append(
                f"{name}: returned shape {got.shape}, expected (rho, gamma, delta)"
            )
            continue
        d_rho = abs(got[0] - want[0])
        d_ang = np.abs(angle_diff(got[1:], want[1:])).max()
        if d_rho < 1e-9 and d_ang < 1e-9:
            continue
        mistakes = {
            "the offsets are in millimetres (65, 25), not metres": errors(
                pose, goal, (65.0, 65.0), -25.0
            ),
            "the offsets are rotated with the heading; the thesis adds them in the room frame": (
                errors(pose, goal, rotate=True)
            ),
            "the destination's y is raised by 25 mm, not lowered": errors(pose, goal, dest_y=0.025),
            "the offsets are left out": errors(pose, goal, (0.0, 0.0), 0.0),
            "the offsets are subtracted from the robot's position, not added": errors(
                pose, goal, (-0.065, -0.065)
            ),
        }
        cause = next(
            (
                m
                for m, w in mistakes.items()
                if abs(got[0] - w[0]) < 1e-9 and np.abs(angle_diff(got[1:], w[1:])).max() < 1e-9
            ),
            None,
        )
        hint = f": it looks like {cause}" if cause else ""
        if not cause and d_rho > 1.0:
            hint = ": an error of metres: are some offsets in millimetres?"
        result.problems.append(
            f"{name}: rho off by {d_rho:.3g} m, angles by up to {np.degrees(d_ang):.3g} deg{hint}"
        )


def _slip_variant(cmd, patch, dv_max, brake=True, track_command=False):
    """The slip rule written out, and (flags changed) two ways of getting it wrong."""
    out = np.empty_like(cmd)
    v = cmd[0]
    for k in range(cmd.size):
        if not patch[k]:
            v = cmd[k]
        elif track_command:
            v = v + np.clip(cmd[k] - cmd[k - 1] if k else 0.0, -dv_max, dv_max)
        else:
            v = v + np.clip(cmd[k] - v, -dv_max if brake else -np.inf, dv_max)
        out[k] = v
    return out


@exercise(
    "twin-slip",
    function="slipping_ground_speed",
    chapter="simulated_lab",
    label="ex-simulated_lab-3",
    summary="a wheel's ground speed on a slippery patch: friction limits its change to mu g dt",
)
def check_twin_slip(func, rng: np.random.Generator, result: CheckResult) -> None:
    from ..simulation.world import SLIPPERY_FRICTION

    g = 9.81
    dt = 0.01

    def ramp(n_up, top, n_hold, n_down):
        return np.concatenate(
            [np.linspace(0, top, n_up), np.full(n_hold, top), np.linspace(top, 0, n_down)]
        )

    stop_go = ramp(30, 0.3, 20, 30)  # 0.3 m/s^2 up and down: more than mu g on the patch
    cases = {
        "stop and go, all on the patch": (stop_go, np.ones(stop_go.size, bool), SLIPPERY_FRICTION),
        "stop and go, off the patch (no slip)": (stop_go, np.zeros(stop_go.size, bool), 0.035),
        "leaving the patch mid-ramp": (stop_go, np.arange(stop_go.size) < 15, SLIPPERY_FRICTION),
        "braking on the patch": (ramp(1, 0.3, 10, 20)[1:], np.ones(30, bool), SLIPPERY_FRICTION),
    }
    for i in range(4):
        n = int(rng.integers(100, 400))
        cmd = np.clip(np.cumsum(rng.normal(0.0, 0.01, n)), -0.5, 0.5)
        start = int(rng.integers(0, n // 2))
        patch = (np.arange(n) >= start) & (np.arange(n) < start + int(rng.integers(20, n // 2)))
        mu = float(rng.uniform(0.02, 0.2))
        cases[f"random drive {i + 1} (mu = {mu:.3f})"] = (cmd, patch, mu)
    for name, (cmd, patch, mu) in cases.items():
        want = _slip_variant(cmd, patch, mu * g * dt)
        got = np.asarray(call_student(func, cmd.copy(), patch.copy(), mu, dt, g, case=name))
        result.cases += 1
        if not _same_shape(result, name, got, want, "one per step"):
            continue
        got = got.astype(float)
        err = np.abs(got - want)
        if err.max() < 1e-12:
            continue
        mistakes = {
            "only speeding up is limited, braking is not": _slip_variant(
                cmd, patch, mu * g * dt, brake=False
            ),
            "the change per step is limited to mu g, not mu g dt": _slip_variant(
                cmd, patch, mu * g
            ),
            "the ground speed follows the command's changes, not the gap to the command": (
                _slip_variant(cmd, patch, mu * g * dt, track_command=True)
            ),
            "the wheel slips off the patch too": _slip_variant(
                cmd, np.ones_like(patch), mu * g * dt
            ),
        }
        cause = next((m for m, w in mistakes.items() if np.abs(got - w).max() < 1e-12), None)
        hint = f": it looks like {cause}" if cause else ""
        k = int(np.argmax(err > 1e-12))
        result.problems.append(
            f"{name}: ground speed off by up to {err.max():.3g} m/s, first at step {k} "
            f"({'on' if patch[k] else 'off'} the patch){hint}"
        )


def _motion_variant(x, dt, dP, w, midpoint=True, bias_sign=-1.0, half=0.5):
    """The motion Jacobians computed right, or with one known mistake."""
    dth = (w - x[3]) * dt
    m = x[2] + (0.5 * dth if midpoint else 0.0)
    dx, dy = dP * np.cos(m), dP * np.sin(m)
    g = np.array([-half * dy, half * dx, 1.0, 0.0])
    F = np.eye(4)
    F[0, 2], F[1, 2] = -dy, dx
    F[:, 3] += g * bias_sign * dt
    return F, g


@exercise(
    "motion-jacobian",
    function="motion_jacobians",
    chapter="filtering",
    label="ex-filtering-2",
    summary="F and the heading-noise Jacobian of the EKF's mid-point motion model",
)
def check_motion_jacobian(func, rng: np.random.Generator, result: CheckResult) -> None:
    from ..fusion.ekf import unicycle_step

    cases = [
        ("standing still", np.array([1.0, 2.0, 0.4, 0.005]), 0.02, 0.0, 0.3),
        ("straight ahead along x", np.array([0.0, 0.0, 0.0, 0.0]), 0.02, 0.01, 0.0),
    ]
    for i in range(8):
        x = np.array([*rng.uniform(-3, 3, 2), rng.uniform(-np.pi, np.pi), rng.normal(0, 0.01)])
        dt = float(rng.uniform(0.01, 0.5))
        cases.append((f"random step ({i + 1})", x, dt, float(rng.uniform(-0.1, 0.3)),
                      float(rng.uniform(-2.0, 2.0))))  # fmt: skip
    for name, x, dt, dP, w in cases:
        _, F, g = unicycle_step(x, dt, dP, w, True)
        got = call_student(func, x.copy(), dt, dP, w, case=name)
        result.cases += 1
        try:
            g_F, g_g = (np.asarray(v, dtype=float) for v in got)
        except (TypeError, ValueError):
            result.problems.append(f"{name}: expected (F, g), got {got!r:.80}")
            continue
        if g_F.shape != (4, 4) or g_g.shape != (4,):
            result.problems.append(
                f"{name}: F has shape {g_F.shape} and g {g_g.shape}, expected (4, 4) and (4,)"
            )
            continue
        dF, dg = float(np.abs(g_F - F).max()), float(np.abs(g_g - g).max())
        if dF < 1e-12 and dg < 1e-12:
            continue
        mistakes = {
            "the heading at the start of the step is used, not the mid-point heading": (
                _motion_variant(x, dt, dP, w, midpoint=False)
            ),
            "the model moves along the heading at the start of the step (Euler), so the"
            " heading increment never moves x and y": _motion_variant(
                x, dt, dP, w, midpoint=False, half=0.0
            ),
            "the bias column has the wrong sign (dth = (w - b) dt falls as b grows)": (
                _motion_variant(x, dt, dP, w, bias_sign=1.0)
            ),
            "the heading noise moves x and y by the whole step, not half of it": (
                _motion_variant(x, dt, dP, w, half=1.0)
            ),
        }
        cause = next(
            (
                m
                for m, (mF, mg) in mistakes.items()
                if np.abs(g_F - mF).max() < 1e-12 and np.abs(g_g - mg).max() < 1e-12
            ),
            None,
        )
        where = [f"F[{r}, {c}]" for r, c in zip(*np.nonzero(np.abs(g_F - F) > 1e-12), strict=True)]
        where += [f"g[{k}]" for k in np.flatnonzero(np.abs(g_g - g) > 1e-12)]
        hint = f": it looks like {cause}" if cause else ""
        result.problems.append(
            f"{name}: off by up to {max(dF, dg):.3g} in {', '.join(where[:6])}{hint}"
        )
