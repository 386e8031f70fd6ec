"""Exercise checks: reference solutions pass, stubs fail, mistakes get a useful message."""

from __future__ import annotations

import numpy as np
import pytest

from indoorloc.teaching import check_file, exercise_names, get_exercise

NAMES = exercise_names()


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_reference_solution_passes(name, seed):
    result = check_file(name, get_exercise(name).solution_path, seed=seed)
    assert result.passed, result.report()


@pytest.mark.parametrize("name", NAMES)
def test_student_stub_fails_and_says_why(name):
    result = check_file(name, get_exercise(name).stub_path, seed=0)
    assert not result.passed
    assert "not implemented" in result.report()


@pytest.mark.parametrize("name", NAMES)
def test_exercise_is_in_its_chapter(name):
    ex = get_exercise(name)
    chapter = (ex.stub_path.parents[1] / f"{ex.chapter}.md").read_text()
    assert f":label: {ex.label}" in chapter
    assert ex.stub_path.name in chapter or name in chapter


def test_a_common_mistake_gets_a_specific_hint(tmp_path):
    solution = get_exercise("odometry-ticks").solution_path.read_text()
    no_unwrap = solution.replace(" + half) % (2 * half) - half", ")")
    assert no_unwrap != solution
    path = tmp_path / "mine.py"
    path.write_text(no_unwrap)
    report = check_file("odometry-ticks", path, seed=3).report()
    assert "16-bit counter roll-over is not unwrapped" in report


def test_euler_instead_of_the_arc_is_named(tmp_path):
    solution = get_exercise("odometry-ticks").solution_path.read_text()
    euler = solution.replace("mid = theta[:-1] + dth / 2.0", "mid = theta[:-1]").replace(
        "chord = dp * np.sinc(dth / (2.0 * np.pi))", "chord = dp"
    )
    path = tmp_path / "euler.py"
    path.write_text(euler)
    assert "exact arc" in check_file("odometry-ticks", path, seed=4).report()


def test_broken_files_are_reported_not_raised(tmp_path, cli):
    bad = tmp_path / "bad.py"
    bad.write_text("def my_odometry(:\n")
    code, out, _ = cli("check", "odometry-ticks", bad)
    assert code == 1 and "does not import: SyntaxError" in out
    other = tmp_path / "other.py"
    other.write_text("def something_else():\n    pass\n")
    code, out, _ = cli("check", "odometry-ticks", other)
    assert code == 1 and "defines no function my_odometry()" in out
    raises = tmp_path / "raises.py"
    raises.write_text("def my_odometry(a, b, p):\n    return 1 / 0\n")
    code, out, _ = cli("check", "odometry-ticks", raises)
    assert code == 1 and "ZeroDivisionError" in out and "raises.py:2" in out


MISTAKES = [
    (
        "mt-revolution",
        ("newest - counts_per_rev)", "newest - counts_per_rev + 1)"),
        "whole revolution",
    ),
    (
        "mt-revolution",
        ("(te[m[ok]] - te[j[ok]])", "(np.asarray(t_eval_s)[ok] - te[j[ok]])"),
        "evaluation time",
    ),
    (
        "northstar-rooms",
        ("compose(room_pose, local)", "compose(local, room_pose)"),
        "wrong way round",
    ),
    (
        "northstar-rooms",
        ("frames[int(r)] for r", "projectors[0].pose_xyt for r"),
        "first projector",
    ),
    ("switching-hold", ("left = hold_cycles", "left = hold_cycles - 1"), "triggering cycle"),
    (
        "switching-hold",
        ("if have_gyro and abs", "if left == 0 and have_gyro and abs"),
        "does not start it again",
    ),
    ("adaptive-beacon", ("mx, my, _ = mount_xyt", "mx, my = 0.0, 0.0"), "lever arm"),
    (
        "adaptive-beacon",
        ("if r @ np.linalg.solve(S, r) > gate", "if r @ np.linalg.solve(R, r) > gate"),
        "R alone",
    ),
    ("landmark-offset", ("0.0, dr[0], dr[1]],", "0.0, -dr[0], -dr[1]],"), "dx, dy"),
    ("thesis-offsets", ("goal[1] - 0.025", "goal[1] + 0.025"), "raised by 25 mm"),
    (
        "thesis-offsets",
        ("pose[0] + 0.065, pose[1] + 0.065", "pose[0] + 65, pose[1] + 65"),
        "millimetres",
    ),
    ("twin-slip", ("dv_max = mu * g_m_s2 * dt_s", "dv_max = mu * g_m_s2"), "not mu g dt"),
    (
        "twin-slip",
        ("np.clip(cmd[k] - v, -dv_max, dv_max)", "np.clip(cmd[k] - v, -np.inf, dv_max)"),
        "braking is not",
    ),
]


@pytest.mark.parametrize(("name", "edit", "phrase"), MISTAKES)
def test_known_mistakes_are_named(tmp_path, name, edit, phrase):
    solution = get_exercise(name).solution_path.read_text()
    assert edit[0] in solution
    path = tmp_path / "mine.py"
    path.write_text(solution.replace(edit[0], edit[1]))
    with np.errstate(all="ignore"):
        result = check_file(name, path, seed=5)
    assert not result.passed
    assert phrase in result.report()


def test_checks_run_without_the_reference_solutions(monkeypatch, tmp_path):
    """A pip-installed package has no solutions/: the checks still run, the path says why."""
    from indoorloc.teaching import checks

    ex = get_exercise("odometry-ticks")
    student = tmp_path / "mine.py"
    student.write_text(ex.solution_path.read_text())
    monkeypatch.setattr(checks, "REPO", tmp_path)
    with pytest.raises(FileNotFoundError, match=r"solutions/ folder, not in the installed"):
        ex.solution_path  # noqa: B018
    assert check_file("odometry-ticks", student, seed=0).passed
